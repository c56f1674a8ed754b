"""Small helpers the readers share (not a reader itself)."""

from __future__ import annotations

import datetime as dt
from pathlib import Path

import numpy as np

#: Column/variable names taken as the time axis (compared case-insensitively).
TIME_NAMES = ("time", "t", "time_s")


def is_time_name(name: str) -> bool:
    """Whether a channel/column name denotes the time axis."""
    return name.strip().lower() in TIME_NAMES


def head(path: Path, n: int = 4096) -> bytes:
    """The first ``n`` bytes of a file (``b""`` if it cannot be opened)."""
    try:
        with path.open("rb") as fh:
            return fh.read(n)
    except OSError:
        return b""


def to_datetime(value: object) -> dt.datetime | None:
    """A timezone-aware UTC datetime from numpy datetime64 / datetime, else None."""
    if value is None:
        return None
    if isinstance(value, dt.datetime):
        return value if value.tzinfo else value.replace(tzinfo=dt.UTC)
    if isinstance(value, np.datetime64):
        if np.isnat(value):
            return None
        us = value.astype("datetime64[us]").astype(np.int64)
        return dt.datetime(1970, 1, 1, tzinfo=dt.UTC) + dt.timedelta(microseconds=int(us))
    return None
