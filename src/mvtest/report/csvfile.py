"""The report's CSV files (each figure's data, each table): ``DataFrame.to_csv``'s text, faster.

A report writes ~50 CSVs (~12 MB, ~2×10⁵ rows on sample_data); pandas' writer formats and
quotes them cell by cell (~0.6 s of CPU). :func:`frame_csv` writes the same text, byte for
byte, in half the time, by formatting whole columns at once: a float64 column by Python's
float ``repr`` (the shortest round trip, which is what pandas writes; NaN as the empty
field), integers and flags by numpy's ``astype(str)``, text as it is. Quoting is the ``csv``
module's minimal quoting, which pandas uses: a field holding a comma, a quote or a line
break is quoted (its quotes doubled; a carriage return alone is not), and a row of one empty
field is written ``""``. A frame with any other kind of column (dates, categories, complex,
float32 …) or a non-default index is written by pandas itself.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

#: What makes ``csv.QUOTE_MINIMAL`` quote a field (excel dialect with ``\n`` line ends, as
#: pandas writes: a lone ``\r`` is not quoted).
_SPECIAL = (",", '"', "\n")


def _column_text(col: Any, na: Any) -> list[str] | None:
    """The CSV fields of one column (unquoted), or None if pandas must write it.

    ``na`` is ``pandas.NA`` (a missing value of a text column, as None and NaN are).
    """
    kind = col.dtype.kind
    if kind == "f" and col.dtype.itemsize == 8:
        a = col.to_numpy()
        out = list(map(repr, a.tolist()))  # inf, -0.0, 1e+16 … as pandas writes them
        for i in np.flatnonzero(np.isnan(a)).tolist():
            out[i] = ""
        return out
    if kind in "iub" and not hasattr(col.dtype, "na_value"):  # numpy ints and flags only
        return col.to_numpy().astype(str).tolist()
    if kind == "O" and str(col.dtype) in ("str", "string"):  # text or missing, nothing else
        out = col.tolist()
        for i in np.flatnonzero(col.isna().to_numpy()).tolist():
            out[i] = ""
        return out
    if kind == "O" and str(col.dtype) == "object":
        out = []
        for v in col.tolist():
            if v is None or v is na or (isinstance(v, float) and v != v):
                out.append("")
            elif isinstance(v, str):
                out.append(v)
            else:
                return None  # an object that is not text: pandas' own str() and rules
        return out
    return None


def _quoted(fields: list[str]) -> list[str]:
    """``fields`` with those that need it quoted as ``csv.QUOTE_MINIMAL`` does."""
    joined = "\x00".join(fields)
    if not any(c in joined for c in _SPECIAL):
        return fields
    return [
        '"' + f.replace('"', '""') + '"' if any(c in f for c in _SPECIAL) else f for f in fields
    ]


def frame_csv(frame: Any) -> str:
    r"""``frame.to_csv(index=False)``'s text (``\n`` line ends), formatted by column.

    Parameters
    ----------
    frame : pandas.DataFrame
        The table; any column kind but float64, integer, bool and text, or an index that
        is not the default range, is written by pandas.

    Returns
    -------
    str
        The CSV text, header first, every line ending in ``\n``.
    """
    import pandas as pd

    cols = [str(c) for c in frame.columns]
    plain = (
        bool(cols)
        and isinstance(frame.index, pd.RangeIndex)
        and frame.columns.is_unique
        and all(type(c) is str for c in frame.columns)
    )
    fields = [_column_text(frame.iloc[:, j], pd.NA) for j in range(len(cols))] if plain else [None]
    if any(f is None for f in fields):
        return frame.to_csv(index=False)
    columns = [_quoted(f) for f in fields]  # type: ignore[arg-type]
    if len(cols) == 1:  # csv.writer writes a lone empty field as ""
        columns = [['""' if f == "" else f for f in columns[0]]]
        header = _quoted(cols)[0] or '""'
    else:
        header = ",".join(_quoted(cols))
    lines = [header, *map(",".join, zip(*columns, strict=True)), ""]
    return "\n".join(lines)


def write_frame_csv(frame: Any, path: Path | str) -> None:
    """Write :func:`frame_csv` of ``frame`` to ``path`` (UTF-8, as ``to_csv`` does)."""
    Path(path).write_text(frame_csv(frame), encoding="utf-8", newline="")
