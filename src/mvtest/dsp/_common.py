"""Shared helpers of the dsp kernels: the error type, argument checks and unit strings."""

from __future__ import annotations

import math

import numpy as np

from mvtest.errors import ReduceError


class DspError(ReduceError, ValueError):
    """A dsp kernel cannot work on the arrays or parameters it was given.

    The kernels do not know which file or run the arrays came from, so the message names the
    parameter and the value received; :mod:`mvtest.reduce` re-raises it with the run's context.
    It is also a :class:`ValueError`, so generic callers can catch it as one.
    """


def check_positive(name: str, value: float) -> float:
    """Return ``value`` as a float, or raise :class:`DspError` naming ``name`` if not > 0."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise DspError(f"{name} must be a positive number, got {value!r}") from None
    if not math.isfinite(v) or v <= 0.0:
        raise DspError(f"{name} must be a positive number, got {value!r}")
    return v


def check_fs(fs_hz: float) -> float:
    """Return ``fs_hz`` as a float, or raise :class:`DspError` if it is not a positive number."""
    try:
        fs = float(fs_hz)
    except (TypeError, ValueError):
        raise DspError(f"sample rate fs_hz must be a positive number, got {fs_hz!r}") from None
    if not math.isfinite(fs) or fs <= 0.0:
        raise DspError(f"sample rate fs_hz must be a positive number, got {fs_hz!r}")
    return fs


def as_signal(x, name: str = "x") -> np.ndarray:
    """Return ``x`` as a float array of shape (n,) or (channels, n), checking it is finite."""
    arr = np.asarray(x, dtype=float)
    if arr.ndim not in (1, 2):
        raise DspError(
            f"{name} must be 1-D (samples) or 2-D (channels × samples), got shape {arr.shape}"
        )
    if arr.shape[-1] == 0:
        raise DspError(f"{name} has no samples")
    if not np.all(np.isfinite(arr)):
        bad = np.count_nonzero(~np.isfinite(arr))
        first = int(np.argwhere(~np.isfinite(arr))[0][-1])
        raise DspError(f"{name} has {bad} non-finite samples (first at sample {first})")
    return arr


def _wrap(unit: str) -> str:
    """Parenthesise a compound unit before raising it to a power."""
    unit = unit.strip()
    if not unit:
        return "1"
    if any(c in unit for c in "/·* ^"):
        return f"({unit})"
    return unit


def power_unit(unit: str) -> str:
    """``"N"`` → ``"N^2"``, ``"m/s^2"`` → ``"(m/s^2)^2"``."""
    return f"{_wrap(unit)}^2"


def density_unit(unit: str) -> str:
    """PSD unit of a signal in ``unit``: ``"N"`` → ``"N^2/Hz"``."""
    return f"{power_unit(unit)}/Hz"


def asd_unit(unit: str) -> str:
    """ASD unit of a signal in ``unit``: ``"N"`` → ``"N/Hz^0.5"``."""
    return f"{_wrap(unit)}/Hz^0.5"
