"""Raw-file readers: one module per format behind a sniff-then-read registry.

Each reader module exposes ``NAME``, ``EXTENSIONS``, ``sniff(path) -> bool`` (cheap, from the
file's first bytes) and ``read(path) -> RawRecording``. :func:`read_raw` picks a reader by the
file's extension, confirming it by sniffing, and falls back to sniffing every reader. Adding a
format is adding one module and one line in :data:`_READERS`.
"""

from __future__ import annotations

import dataclasses
import difflib
from pathlib import Path
from types import ModuleType

from mvtest.errors import ReaderError
from mvtest.io.readers import csv_reader, mat_reader, tdms_reader, uff_reader
from mvtest.io.run import RawRecording

_READERS: tuple[ModuleType, ...] = (
    csv_reader,
    tdms_reader,
    uff_reader,
    mat_reader,
)

#: Format name → reader module.
READERS: dict[str, ModuleType] = {m.NAME: m for m in _READERS}
#: The format names, for messages and ``--format`` choices.
KNOWN_FORMATS: tuple[str, ...] = tuple(READERS)


def _unknown(what: str, path: Path | None = None) -> ReaderError:
    choices = [*KNOWN_FORMATS, *(e.lstrip(".") for m in _READERS for e in m.EXTENSIONS)]
    close = difflib.get_close_matches(what.lower().lstrip("."), choices, n=1, cutoff=0.4)
    hint = ""
    if close:
        name = (
            close[0]
            if close[0] in READERS
            else next(m.NAME for m in _READERS if "." + close[0] in m.EXTENSIONS)
        )
        hint = f"; closest: {name!r}"
    where = f"{path}: " if path is not None else ""
    return ReaderError(
        f"{where}unknown format {what!r} (known formats: {', '.join(KNOWN_FORMATS)}{hint})"
    )


def detect_format(path: str | Path, fmt: str | None = None) -> str:
    """The format name a file will be read as.

    Parameters
    ----------
    path : str or Path
        The raw file.
    fmt : str, optional
        Force a format (one of :data:`KNOWN_FORMATS`).

    Raises
    ------
    ReaderError
        Unknown ``fmt``, a missing or empty file, or a file no reader recognises (the message
        lists the known formats and suggests the closest).
    """
    path = Path(path)
    if fmt is not None:
        if fmt not in READERS:
            raise _unknown(fmt, path)
        return fmt
    if not path.is_file():
        raise ReaderError(f"{path}: no such file")
    if path.stat().st_size == 0:
        raise ReaderError(f"{path}: file is empty (0 bytes)")
    ext = path.suffix.lower()
    by_ext = [m for m in _READERS if ext in m.EXTENSIONS]
    for m in by_ext:
        if m.sniff(path):
            return m.NAME
    for m in _READERS:
        if m not in by_ext and m.sniff(path):
            return m.NAME
    if by_ext:
        # The extension says what it should be: let that reader say what is wrong with it.
        return by_ext[0].NAME
    raise _unknown(ext or path.name, path)


def read_raw(path: str | Path, fmt: str | None = None) -> RawRecording:
    """Read one raw acquisition file.

    Parameters
    ----------
    path : str or Path
        The file.
    fmt : str, optional
        Force a format instead of choosing by extension, then by content.

    Returns
    -------
    RawRecording
        With ``metadata["format"]`` set to the reader's name.

    Raises
    ------
    ReaderError
        Unknown format, empty, truncated or unreadable file (one line naming the file).
    """
    path = Path(path)
    name = detect_format(path, fmt)
    raw = READERS[name].read(path)
    return dataclasses.replace(raw, metadata={**raw.metadata, "format": name})


__all__ = ["KNOWN_FORMATS", "READERS", "detect_format", "read_raw"]
