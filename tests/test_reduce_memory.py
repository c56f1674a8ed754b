"""Reduce's memory: cascades built speed by speed equal the stacked ones (issue 9)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mvtest.dsp import campaign as dsp_camp
from mvtest.dsp.spectra import welch_psd
from mvtest.reduce.campaign import _CascadeRows


def _amp(seed: int, fs: float, n: int, nperseg: int):
    x = np.random.default_rng(seed).standard_normal(n)
    return welch_psd(x, fs, nperseg=nperseg, unit="N").amplitude()


@pytest.mark.parametrize("mixed", [False, True])
def test_cascade_rows_equal_cascade_matrix(mixed):
    # the rows copied into a matrix allocated once are cascade_matrix's stacked rows exactly;
    # a spectrum on another grid (here the 5th, 2x the resolution) falls back to the general
    # path (common grid, interpolation) with the rows seen so far: again exactly its result
    specs = [_amp(k, 256.0, 4096, 1024 if (mixed and k == 4) else 512) for k in range(7)]
    speeds = [600.0 + 100.0 * k for k in range(7)]
    rows = _CascadeRows(capacity=8)  # one speed without this quantity: the matrix is trimmed
    for sp, a in zip(speeds, specs, strict=True):
        rows.add(sp, a)
    got = rows.cascade()
    ref = dsp_camp.cascade_matrix(np.array(speeds), specs)
    assert (rows.specs is not None) == mixed
    np.testing.assert_array_equal(got.values, ref.values)
    np.testing.assert_array_equal(got.frequency_hz, ref.frequency_hz)
    np.testing.assert_array_equal(got.speed, ref.speed)
    assert (got.kind, got.unit) == (ref.kind, ref.unit)


def test_runs_travel_in_batches_that_cover_them_once_in_order():
    from mvtest.reduce.pipeline import MAX_BATCH_RUNS, _batches

    runs = [f"r{i:03d}" for i in range(301)]
    for workers in (1, 2, 8):
        b = _batches(runs, workers)
        assert [r for x in b for r in x] == runs
        assert max(map(len, b)) <= MAX_BATCH_RUNS
        assert len(b) >= min(len(runs), 4 * workers)
    assert _batches(runs[:3], 2) == [["r000"], ["r001"], ["r002"]]  # few runs: one per task


@pytest.mark.parametrize("n_rows", [0, 1, 1999, 2000, 4001])
def test_csv_written_block_by_block_is_csv_text(tmp_path, n_rows):
    # the block writer's bytes are csv_text's in one piece (header once, the columns of all
    # rows: a key only the last block has still gets its column); a second write of the same
    # rows leaves the file alone, a change replaces it
    from mvtest.reduce.pipeline import _write_csv_if_changed, csv_text

    # "t" repeats from block to block (a sweep's block times: the text memo), with a −0.0 and
    # a 0.0 in the last rows (one memo key, two texts)
    rows = [
        {"run_id": f"r{i}", "a": i * 0.1, "b": "x;y" if i % 7 else math.nan, "t": (i % 300) / 7}
        for i in range(n_rows)
    ]
    for r, z in zip(rows[-2:], (-0.0, 0.0), strict=False):
        r["t"] = z
    if rows:
        rows[-1]["late"] = 1.5
    path = tmp_path / "t.csv"
    assert _write_csv_if_changed(path, rows, ("run_id", "a"), ("b",))
    assert path.read_text(encoding="utf-8") == csv_text(rows, ("run_id", "a"), ("b",))
    assert not _write_csv_if_changed(path, rows, ("run_id", "a"), ("b",))
    if rows:
        rows[0]["a"] = -1.0
        assert _write_csv_if_changed(path, rows, ("run_id", "a"), ("b",))
        assert path.read_text(encoding="utf-8") == csv_text(rows, ("run_id", "a"), ("b",))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv"]  # no temp file left


def test_csv_text_is_the_csv_writers_text_for_awkward_cells():
    # reference: the csv module writing every cell formatted by _fmt (the former csv_text).
    # Cells and column names with commas, quotes, line breaks, a lone empty field, nan/inf,
    # -0.0, bools, None, ints and tuples (str() with a comma): the plain-row shortcut must
    # give the same text, quoting included
    import csv
    import io
    import random

    from mvtest.reduce.pipeline import _fmt, csv_text

    def reference(rows, cols):
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(cols)
        w.writerows([[_fmt(r.get(c)) for c in cols] for r in rows])
        return buf.getvalue()

    pool = ["a", "", "x,y", 'q"q', "a\nb", "c\rd", " s ", "é", 1.5, math.nan, math.inf, -0.0]
    pool += [3, True, None, (1, 2), 1e300, np.float64(2.5), np.bool_(False)]
    rng = random.Random(5)
    for _ in range(2000):
        cols = tuple(
            rng.choice(["c", "d,e", 'f"', "g", "h\n", "i"]) + str(k)
            for k in range(rng.randint(1, 4))
        )
        rows = [
            {c: rng.choice(pool) for c in cols if rng.random() < 0.9}
            for _ in range(rng.randint(0, 4))
        ]
        assert csv_text(rows, cols) == reference(rows, cols), (rows, cols)
    # columns of one type (formatted a column at a time): all str, all finite float, floats
    # with a nan or an inf among them, numpy floats; more rows; no column at all
    for _ in range(300):
        cols = tuple(f"c{k}" for k in range(rng.randint(1, 4)))
        kind = [
            rng.choice(["str", "float", "repeated", "zeros", "nonfinite", "np", "mixed"])
            for _ in cols
        ]
        cell = {
            "str": lambda: rng.choice(["a", "", "x,y", 'q"q', "é"]),
            "float": lambda: rng.choice([1.5, -0.0, 1e300, 5e-324, 0.1 * rng.random()]),
            "repeated": lambda: rng.choice([1.5, 2.25, 1e300, 5e-324, -7.0]),
            "zeros": lambda: rng.choice([0.0, -0.0, 3.5]),
            "nonfinite": lambda: rng.choice([1.5, math.nan, math.inf, -math.inf]),
            "np": lambda: np.float64(rng.random()),
            "mixed": lambda: rng.choice(pool),
        }
        rows = [
            {c: cell[k]() for c, k in zip(cols, kind, strict=True)}
            for _ in range(rng.randint(0, 12))
        ]
        assert csv_text(rows, cols) == reference(rows, cols), (rows, cols)
    assert csv_text([{}, {}], ()) == reference([{}, {}], ())
    # a long column of repeats, with and without signed zeros (one key, two texts)
    for vals in ([0.5, 1.0] * 20, [0.0, -0.0] * 20, [-0.0, 0.25] * 20, [2.5] * 40):
        rows = [{"a": v} for v in vals]
        assert csv_text(rows, ("a",)) == reference(rows, ("a",))
