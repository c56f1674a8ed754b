"""MATLAB .mat files (v4–v7; not v7.3, which is HDF5), via ``scipy.io.loadmat``.

Channels are the 1-D numeric variables — top level, or the fields of a single struct when the
file holds one struct. The sample rate is a scalar ``fs``, ``fs_hz`` or ``Fs``; otherwise a
``time``/``t``/``time_s`` vector gives the timing. An optional struct ``units`` maps channel
names to unit strings. Other scalars and strings are kept as metadata; matrices are ignored
(listed in ``metadata["ignored"]``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from mvtest.errors import ReaderError
from mvtest.io.readers._common import head, is_time_name, shown
from mvtest.io.readers._mat5_check import Mat5Damage, check_mat5
from mvtest.io.run import RawRecording

NAME = "mat"
EXTENSIONS = (".mat",)

_FS_NAMES = ("fs", "fs_hz", "Fs")


def sniff(path: Path) -> bool:
    """Level 5 MAT files start with a text header ``MATLAB 5.0 MAT-file`` (or 7.3)."""
    return head(path, 19).startswith(b"MATLAB ") and b"MAT-file" in head(path, 128)


def read(path: Path) -> RawRecording:
    """Read a .mat file.

    Raises
    ------
    ReaderError
        A v7.3 (HDF5) file, an unreadable, truncated or damaged file (an element structure
        scipy's reader would crash on is refused before it is read: :mod:`._mat5_check`), a
        non-numeric or non-positive ``fs``, or no 1-D numeric variables.
    """
    from scipy.io import loadmat

    path = Path(path)
    if path.stat().st_size == 0:
        raise ReaderError(f"{path}: file is empty (0 bytes)")
    if b"MATLAB 7.3 MAT-file" in head(path, 128):
        raise ReaderError(
            f"{path}: MATLAB v7.3 (HDF5) files are not supported; save with save(..., '-v7')"
        )
    # scipy's v5 reader segfaults on some damaged element headers: refuse those first
    try:
        with path.open("rb") as fh:
            check_mat5(fh, path.stat().st_size)
    except Mat5Damage as exc:
        raise ReaderError(f"{path}: damaged .mat file: {exc}") from None
    except OSError as exc:
        raise ReaderError(
            f"{path}: cannot be read ({exc.strerror or type(exc).__name__})"
        ) from None
    try:
        doc = loadmat(str(path), simplify_cells=True)
    except Exception as exc:  # scipy raises ValueError/TypeError/OSError on cut or bad bytes
        # scipy's message may quote the file's bytes: only the kind of failure is kept
        raise ReaderError(
            f"{path}: not a readable (or a truncated) .mat file ({type(exc).__name__})"
        ) from None
    variables: dict[str, Any] = {k: v for k, v in doc.items() if not k.startswith("__")}
    structs = [k for k, v in variables.items() if isinstance(v, dict) and k != "units"]
    vectors = [k for k, v in variables.items() if isinstance(v, np.ndarray) and v.ndim == 1]
    if len(structs) == 1 and not vectors:
        outer_units = variables.get("units")
        variables = dict(variables[structs[0]])
        if isinstance(outer_units, dict) and "units" not in variables:
            variables["units"] = outer_units

    fs_hz = None
    for name in _FS_NAMES:
        if name in variables:
            value = variables.pop(name)
            try:
                fs_hz = float(np.asarray(value, dtype=np.float64).reshape(()))
            except (TypeError, ValueError):
                raise ReaderError(
                    f"{path}: variable {name} must be a scalar number, got {shown(value)}"
                ) from None
            if not 0 < fs_hz < float("inf"):
                raise ReaderError(f"{path}: variable {name} must be > 0, got {fs_hz:g}")
            break
    units_var = variables.pop("units", {})
    units_in = {str(k): str(v) for k, v in units_var.items()} if isinstance(units_var, dict) else {}

    channels: dict[str, np.ndarray] = {}
    time_s = None
    meta: dict[str, Any] = {}
    ignored: list[str] = []
    for name, value in variables.items():
        if (
            isinstance(value, np.ndarray)
            and value.ndim == 1
            and value.dtype.kind in "fiu"
            and value.size > 1
        ):
            if is_time_name(name):
                time_s = np.asarray(value, dtype=np.float64)  # no copy of a float64 one
            else:
                channels[name] = value
        elif isinstance(value, str):
            meta[name] = value
        elif isinstance(value, int | float | np.integer | np.floating) and not isinstance(
            value, bool
        ):
            meta[name] = float(value)
        else:
            ignored.append(name)
    if not channels:
        raise ReaderError(f"{path}: no 1-D numeric variables (channels) in the .mat file")
    if ignored:
        meta["ignored"] = ignored
    return RawRecording(
        path=path,
        channels=channels,
        fs_hz=fs_hz,
        time_s=time_s,
        units={c: units_in.get(c, "") for c in channels},
        metadata=meta,
    )
