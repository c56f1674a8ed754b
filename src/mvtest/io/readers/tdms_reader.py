"""NI TDMS files (LabVIEW, NI DAQ), via npTDMS.

Every channel is named ``group/channel``; a channel name that is unique across groups is also
accepted alone (``metadata["aliases"]``). The sample rate comes from the waveform property
``wf_increment`` (s), the start time from ``wf_start_time``, units from ``unit_string``. A channel
named ``time``/``t``/``time_s`` without ``wf_increment`` is taken as the time axis. The file is
read channel by channel (streaming mode), into the rows of one float64 block when the channels
have one length (calibration scales them in place), else each into an array of its own (which
calibration frees as soon as it has scaled it).
"""

from __future__ import annotations

import contextlib
import logging
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from mvtest.errors import ReaderError
from mvtest.io.readers._common import head, is_time_name, shown, to_datetime
from mvtest.io.run import RawRecording

NAME = "tdms"
EXTENSIONS = (".tdms",)


def sniff(path: Path) -> bool:
    """A TDMS segment starts with the tag ``TDSm``."""
    return head(path, 4) == b"TDSm"


class _Capture(logging.Filter):
    """Takes npTDMS's log records away from threads that are inside :func:`read`.

    npTDMS reports a truncated last segment only through logging, and each of its loggers has
    its own console handler that prints to stderr. A library never prints, so while a thread
    reads, this filter (installed on every npTDMS logger) keeps that thread's records for the
    reader and drops them before any handler — the console one, or the application's through
    propagation. Records from other threads pass untouched, so nothing global is switched off
    or back on, and concurrent reads each see only their own warnings.
    """

    def __init__(self) -> None:
        super().__init__()
        self.active: dict[int, list[str]] = {}  # thread id -> messages (GIL-atomic dict ops)

    def filter(self, record: logging.LogRecord) -> bool:
        messages = self.active.get(record.thread) if record.thread is not None else None
        if messages is None:
            return True
        messages.append(record.getMessage())
        return False


_CAPTURE = _Capture()
_INSTALL_LOCK = threading.Lock()


@contextlib.contextmanager
def _nptdms_messages() -> Iterator[list[str]]:
    """The messages npTDMS logs in this thread inside the block; none of them is printed."""
    loggers = [
        lg
        for name, lg in logging.root.manager.loggerDict.items()
        if isinstance(lg, logging.Logger) and (name + ".").startswith("nptdms.")
    ]
    with _INSTALL_LOCK:  # once per logger, never removed: no list changes while others log
        for logger in loggers:
            if _CAPTURE not in logger.filters:
                logger.addFilter(_CAPTURE)
    me = threading.get_ident()
    messages: list[str] = []
    _CAPTURE.active[me] = messages
    try:
        yield messages
    finally:
        del _CAPTURE.active[me]


def _increment(path: Path, key: str, value: object) -> float:
    """A channel's ``wf_increment`` (s) as a finite number > 0, or a one-line ReaderError."""
    try:
        inc = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError, OverflowError):
        raise ReaderError(
            f"{path}: channel {shown(key)}: wf_increment must be a number of seconds, "
            f"got {shown(value)}"
        ) from None
    if not 0 < inc < float("inf"):
        raise ReaderError(f"{path}: channel {shown(key)}: wf_increment must be > 0, got {inc:g}")
    return inc


def _read_one(ch: Any, key: str, path: Path, offset: int = 0, length: int | None = None) -> Any:
    """``ch.read_data(offset, length)``, a failure as a one-line ReaderError naming the channel."""
    try:
        return ch.read_data(offset, length)  # a fresh array: ours alone, freed when we drop it
    except Exception as exc:  # npTDMS: ValueError/EOFError/struct.error on cut bytes
        raise ReaderError(
            f"{path}: channel {shown(key)}: cannot read its samples "
            f"(corrupt or truncated: {type(exc).__name__})"
        ) from None


def _into_row(ch: Any, key: str, path: Path, row: np.ndarray) -> bool:
    """Read a channel into ``row`` (float64); False, leaving it, if it is not that long.

    One ``read_data`` of the whole channel (npTDMS reads a segment's whole channel for any
    slice of it: pieces would cost a read each), copied into the row and dropped: memory is
    the block plus one channel in the file's type. The float64 cast is the one calibration
    would make (``np.multiply(..., dtype=float64)``): the same samples either way.
    """
    data = _read_one(ch, key, path)
    if data.shape != row.shape:
        return False  # fewer samples than the header says: kept as read
    row[:] = data
    return True


def _read_channels(tdms: Any, path: Path) -> tuple[Any, ...]:
    """The numeric channels of an open TDMS file, each read on its own, and their properties.

    Streaming mode (``TdmsFile.open``, ``read_data`` per channel), not ``TdmsFile.read``: that
    one keeps every channel in the file object, whose reference cycles hold all the samples
    until the garbage collector runs. When the sample channels all have one length, they are
    read into the rows of one float64 block (:func:`_into_row`): calibration then
    scales them in place (:func:`mvtest.io.calibrate.calibrate`, ``release=True``) instead of
    copying them into a new array — one record in memory, not a raw and a calibrated one.
    """
    channels: dict[str, np.ndarray] = {}
    units: dict[str, str] = {}
    increments: dict[str, float] = {}
    starts = []
    plain: dict[str, list[str]] = {}
    time_s = None
    props_kept: dict[str, dict[str, str]] = {}
    found = []  # (channel, key, properties) of the numeric channels, in file order
    for group in tdms.groups():
        for ch in group.channels():
            if ch.dtype is None or np.dtype(ch.dtype).kind not in "fiu":
                continue  # strings, timestamps: not samples (and not read)
            found.append((ch, f"{group.name}/{ch.name}", dict(ch.properties)))
    samples = [ch for ch, _, _ in found if not is_time_name(ch.name)]
    lengths = {len(ch) for ch in samples}
    block = None
    if len(lengths) == 1 and (n := lengths.pop()) > 0:
        block = np.empty((len(samples), n))  # pages are touched as rows are filled
    row = 0
    for ch, key, props in found:
        if is_time_name(ch.name):
            time_s = np.asarray(_read_one(ch, key, path), dtype=np.float64)
            continue
        if block is not None and _into_row(ch, key, path, block[row]):
            data = block[row]
            row += 1
        else:
            block = None  # this one and the rest each in an array of its own, as read
            data = np.asarray(_read_one(ch, key, path))
        channels[key] = data
        units[key] = str(props.get("unit_string", ""))
        if "wf_increment" in props:
            increments[key] = _increment(path, key, props["wf_increment"])
        if "wf_start_time" in props:
            starts.append(to_datetime(props["wf_start_time"]))
        plain.setdefault(ch.name, []).append(key)
        props_kept[key] = {
            k: str(v)
            for k, v in props.items()
            if k not in ("wf_increment", "wf_start_time", "unit_string")
        }
    return channels, units, increments, starts, plain, time_s, props_kept


def read(path: Path) -> RawRecording:
    """Read a TDMS file.

    Raises
    ------
    ReaderError
        Not a TDMS file, truncated (last segment shorter than its header says), no channels,
        or channels whose ``wf_increment`` differ.
    """
    from nptdms import TdmsFile

    path = Path(path)
    if path.stat().st_size == 0:
        raise ReaderError(f"{path}: file is empty (0 bytes)")
    with _nptdms_messages() as messages:
        try:
            tdms = TdmsFile.open(path)
        except Exception as exc:  # npTDMS raises ValueError/KeyError/struct.error on bad bytes
            # npTDMS's message may quote the file's bytes: only the kind of failure is kept
            raise ReaderError(
                f"{path}: not a readable TDMS file (corrupt or not TDMS: {type(exc).__name__})"
            ) from None
        with tdms:
            found = _read_channels(tdms, path)
            file_properties = {k: str(v) for k, v in tdms.properties.items()}
    if any("less data than expected" in m or "not a multiple" in m for m in messages):
        raise ReaderError(
            f"{path}: truncated: the last TDMS segment holds less data than its header declares"
        )
    channels, units, increments, starts, plain, time_s, props_kept = found
    if not channels:
        raise ReaderError(f"{path}: no numeric channels in the TDMS file")
    fs_hz = None
    if increments:
        values = sorted(set(increments.values()))
        if values[-1] - values[0] > 1e-9 * values[0]:
            desc = ", ".join(f"{shown(k)} {1 / v:g} Hz" for k, v in list(increments.items())[:8])
            raise ReaderError(f"{path}: channels have different sample rates ({desc})")
        if not values[0] > 0:
            raise ReaderError(f"{path}: wf_increment must be > 0, got {values[0]}")
        fs_hz = 1.0 / values[0]
    aliases = {name: keys[0] for name, keys in plain.items() if len(keys) == 1}
    starts = [s for s in starts if s is not None]
    return RawRecording(
        path=path,
        channels=channels,
        fs_hz=fs_hz,
        time_s=time_s,
        units=units,
        start_time=min(starts) if starts else None,
        metadata={
            "aliases": aliases,
            "file_properties": file_properties,
            "channel_properties": props_kept,
        },
    )
