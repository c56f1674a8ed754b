"""The per-run rows of a campaign on disk while reduce runs: memory flat in the number of runs.

Reduce used to hold every run's rows (harmonics, band rms, spectral peaks …: ~60 rows,
~40 KiB of Python objects per run) until the campaign tables were written. A
:class:`RunSpill` appends each run's rows, as the run finishes, to one temporary file beside
the results (``STORE/reduced/.campaign-rows.spill.tmp-<pid>-<token>``, the
:mod:`mvtest.io.tempfiles` naming: a killed reduce's file is stale and removed by the next
command that takes ``reduced/``), and keeps in memory only the run's ``runs.csv`` row and
where its rows are in the file. :class:`SpilledResult` reads them back on demand, one run at
a time; the campaign tables stream them in run order (:class:`RowStream`). The rows read back
are the rows written (pickle: every float, string and flag exactly), so the tables are
byte-identical to the in-memory path's.
"""

from __future__ import annotations

import contextlib
import csv
import math
import os
import pickle
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

from mvtest.io.tempfiles import temp_name
from mvtest.reduce.per_run import RunResult

__all__ = ["RowStream", "RunSpill", "SpilledResult"]

#: The spilled fields of a result (everything of :meth:`RunResult.tables` but the row).
_FIELDS = ("harmonics", "band_rms", "peaks", "record_rms", "sweep")


class RunSpill:
    """Append-only file of per-run rows; ``run_id -> (offset, length)`` held in memory.

    Use as a context manager: the file is removed on exit, error and interrupt alike.

    Parameters
    ----------
    directory : path-like
        Where the temporary file goes (``STORE/reduced``).
    """

    def __init__(self, directory: str | os.PathLike[str]):
        self.path = temp_name(Path(directory) / "campaign-rows.spill")
        self._fh = open(self.path, "w+b")  # noqa: SIM115 (closed by close())
        # run_id -> (offset, length) of each field, in _FIELDS order: a pass over one table
        # unpickles that table's rows only
        self._where: dict[str, tuple[tuple[int, int], ...]] = {}
        self._end = 0
        self._last: dict[str, tuple[str, Any]] = {}  # field -> the last run's, read back

    def __enter__(self) -> RunSpill:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close and delete the file (idempotent)."""
        with contextlib.suppress(OSError):
            self._fh.close()
        with contextlib.suppress(OSError):
            self.path.unlink()
        self._last = {}

    def add(self, res: RunResult) -> SpilledResult:
        """Write ``res``'s rows to the file; the light result that reads them back."""
        blobs = [pickle.dumps(getattr(res, k), protocol=pickle.HIGHEST_PROTOCOL) for k in _FIELDS]
        self._fh.seek(self._end)
        self._fh.write(b"".join(blobs))
        where = []
        for b in blobs:
            where.append((self._end, len(b)))
            self._end += len(b)
        self._where[res.run_id] = tuple(where)
        return SpilledResult(self, res)

    def load(self, run_id: str, name: str) -> Any:
        """The spilled field ``name`` of ``run_id`` (the last run's is kept: loops ask twice)."""
        last = self._last.get(name)
        if last is not None and last[0] == run_id:
            return last[1]
        off, n = self._where[run_id][_FIELDS.index(name)]
        self._fh.seek(off)
        value = pickle.loads(self._fh.read(n))
        self._last[name] = (run_id, value)
        return value


class SpilledResult:
    """A :class:`~mvtest.reduce.per_run.RunResult` whose rows are read from a :class:`RunSpill`.

    ``run_id``, ``fingerprint`` and ``row`` (the ``runs.csv`` row, which the campaign tables
    consult for every run) stay in memory; ``harmonics``, ``band_rms``, ``peaks``,
    ``record_rms`` and ``sweep`` are read back when asked for. ``spectra`` are never held
    (the tables read them from ``spectra/<run_id>``).
    """

    __slots__ = ("_has_sweep", "_spill", "fingerprint", "row", "run_id")

    def __init__(self, spill: RunSpill, res: RunResult):
        self._spill = spill
        self.run_id = res.run_id
        self.fingerprint = res.fingerprint
        self.row = res.row
        self._has_sweep = bool(res.sweep)

    spectra: dict[str, Any] = {}  # noqa: RUF012 (read-only: never held)
    spectra_attrs: dict[str, Any] = {}  # noqa: RUF012

    @property
    def harmonics(self) -> list[dict[str, Any]]:
        """``harmonics.csv`` rows (read back)."""
        return self._spill.load(self.run_id, "harmonics")

    @property
    def band_rms(self) -> list[dict[str, Any]]:
        """``band_rms.csv`` rows (read back)."""
        return self._spill.load(self.run_id, "band_rms")

    @property
    def peaks(self) -> list[dict[str, Any]]:
        """Spectral peaks (read back)."""
        return self._spill.load(self.run_id, "peaks")

    @property
    def record_rms(self) -> dict[str, float]:
        """Quantity → the record's rms (read back)."""
        return self._spill.load(self.run_id, "record_rms")

    @property
    def sweep(self) -> dict[str, Any]:
        """A sweep run's order analysis rows (read back; ``{}`` for other runs)."""
        # most runs are no sweep: answered without reading the file
        return self._spill.load(self.run_id, "sweep") if self._has_sweep else {}

    def tables(self) -> dict[str, Any]:
        """As :meth:`RunResult.tables`."""
        out = {"row": self.row, **{k: self._spill.load(self.run_id, k) for k in _FIELDS[:-1]}}
        if self._has_sweep:
            out["sweep"] = self.sweep
        return out


class RowStream:
    """A table's rows made on demand, each time it is iterated (never held as a list).

    ``make()`` returns a fresh iterator of the rows. No ``len()`` (``list()`` would make the
    rows twice to size itself): count by iterating. After :meth:`detach` (the spill it reads
    from is gone) the rows are read back from the CSV written from them, numbers as floats,
    empty cells as NaN (as ``ReduceSummary`` reads the tables of a no-op reduction).
    """

    def __init__(self, make: Callable[[], Iterable[dict[str, Any]]]):
        self._make = make
        self._csv: Path | None = None

    def __iter__(self) -> Iterator[dict[str, Any]]:
        if self._csv is None:
            return iter(self._make())
        return _csv_rows(self._csv)

    def __getitem__(self, i: int) -> dict[str, Any]:
        for k, row in enumerate(self):
            if k == i:
                return row
        raise IndexError(i)

    def detach(self, csv_path: Path) -> None:
        """From now on read the rows from ``csv_path`` (the table as written)."""
        self._csv = Path(csv_path)


def _csv_rows(path: Path) -> Iterator[dict[str, Any]]:
    with path.open(newline="", encoding="utf-8") as fh:
        for row in csv.DictReader(fh):
            yield {k: _num(v) for k, v in row.items()}


def _num(v: str) -> Any:
    if v == "":
        return math.nan
    try:
        return float(v)
    except ValueError:
        return v
