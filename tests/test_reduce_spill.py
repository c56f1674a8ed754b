"""Reduce's campaign rows spilled to disk (issue 9: peak memory flat in the number of runs).

The spilled path must write the very bytes of the in-memory path (every table), hold a few
bytes per run instead of the rows, and leave no temporary file behind, whether it ends well,
fails or is killed.
"""

from __future__ import annotations

import math
import shutil
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from mvtest.reduce import ReduceSettings, reduce_store
from mvtest.reduce import pipeline as P
from mvtest.reduce.campaign import _ladder_key, _line, _Lines
from mvtest.reduce.per_run import RunResult
from mvtest.reduce.spill import RowStream, RunSpill
from test_reduce_support import make_store, seismic_run

ROOT = Path(__file__).resolve().parents[1]
SYSTEM = ReduceSettings(inertia="system")


def _all_csv(reduced: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(reduced.glob("*.csv"))}


def _leftovers(store: Path) -> list[str]:
    return sorted(p.name for p in (store / "reduced").rglob(".*") if "spill" in p.name)


def test_spilled_tables_are_the_in_memory_tables_on_the_sample_campaign(
    sample_reduced, tmp_path, monkeypatch
):
    # sample_data (111 runs: spin ladders, detection sweep, noise, Kistler, speed sweeps)
    # was reduced in memory (below SPILL_MIN_RUNS); rebuilt from its cached results with
    # every run spilled, each table is byte for byte the same, with and without a model
    # (Campbell matching); the temporary file is gone
    ref = _all_csv(sample_reduced)
    assert len(ref) >= 12 and P.SPILL_MIN_RUNS > 111
    dst = tmp_path / "store"
    shutil.copytree(sample_reduced.parent, dst)
    for name in ref:
        (dst / "reduced" / name).unlink()  # written again, not left alone as unchanged
    (dst / "reduced" / "reduce-state.json").unlink()
    monkeypatch.setattr(P, "SPILL_MIN_RUNS", 0)
    summary = reduce_store(dst)
    assert summary.runs_reduced == 0 and summary.tables_rebuilt  # from the cached results
    assert _all_csv(dst / "reduced") == ref
    assert _leftovers(dst) == []
    # the summary's streamed tables read the CSVs back once the spill is gone
    n_rows = sum(1 for _ in summary.tables.tables["harmonics"])
    assert n_rows == ref["harmonics.csv"].count(b"\n") - 1
    assert summary.to_json()["noise_rms"]
    cfg = ROOT / "configs" / "paper-wheel-cables.toml"
    inmem = tmp_path / "inmem"
    shutil.copytree(dst, inmem)
    reduce_store(dst, model_config=cfg)
    monkeypatch.setattr(P, "SPILL_MIN_RUNS", 10**9)
    reduce_store(inmem, model_config=cfg)
    spilled, memory = _all_csv(dst / "reduced"), _all_csv(inmem / "reduced")
    assert spilled == memory
    assert spilled["campbell_test.csv"].count(b"omega") > 10  # matched to model modes


def _small_campaign(n_spin: int, step_rpm: float = 37.0) -> list:
    runs = [
        seismic_run(f"s{i:04d}", speed_rpm=600.0 + step_rpm * i, seed=i, duration_s=2.0)
        for i in range(n_spin)
    ]
    runs += [
        seismic_run(f"rep{i}", speed_rpm=600.0 + step_rpm * 3, seed=500 + i, duration_s=2.0)
        for i in range(2)
    ]  # repeats at one speed: the averaged lines
    runs += [seismic_run(f"noise{i}", kind="noise", seed=900 + i, duration_s=2.0) for i in (0, 1)]
    return runs


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    base = tmp_path_factory.mktemp("spill")
    return make_store(base / "pristine", _small_campaign(24))


def _in_memory_reference_and_a_spilling_copy(small, tmp_path, monkeypatch):
    """(reference store reduced in memory, a fresh copy to reduce with every run spilled)."""
    ref = tmp_path / "ref"
    shutil.copytree(small, ref)
    monkeypatch.setattr(P, "SPILL_MIN_RUNS", 10**9)
    reduce_store(ref, settings=SYSTEM)
    spl = tmp_path / "spill"
    shutil.copytree(small, spl)
    monkeypatch.setattr(P, "SPILL_MIN_RUNS", 0)
    return ref, spl


@pytest.mark.parametrize("jobs", [1, 2])
def test_spilled_equals_in_memory_from_fresh_reductions(small, tmp_path, monkeypatch, jobs):
    # every run reduced (not cached): in memory, serially, against spilled with 1 and 2 jobs
    mem, spl = _in_memory_reference_and_a_spilling_copy(small, tmp_path, monkeypatch)
    reduce_store(spl, settings=SYSTEM, jobs=jobs)
    assert _all_csv(spl / "reduced") == _all_csv(mem / "reduced")
    assert _leftovers(spl) == []


def test_spill_is_removed_on_error_and_a_killed_ones_is_stale(small, tmp_path, monkeypatch):
    dst = tmp_path / "store"
    shutil.copytree(small, dst)
    monkeypatch.setattr(P, "SPILL_MIN_RUNS", 0)
    seen = []

    def boom(results, *a, **k):
        seen.append(_leftovers(dst))
        raise KeyboardInterrupt  # an interrupt while the tables are built

    monkeypatch.setattr(P, "build_tables", boom)
    with pytest.raises(KeyboardInterrupt):
        reduce_store(dst, settings=SYSTEM)
    assert len(seen[0]) == 1 and seen[0][0].startswith(".campaign-rows.spill.tmp-")
    assert _leftovers(dst) == []
    # a spill left by a killed reduce (its pid gone) is removed when reduced/ is next locked
    monkeypatch.undo()
    dead = _dead_pid()
    stale = dst / "reduced" / f".campaign-rows.spill.tmp-{dead}-abcd1234"
    stale.write_bytes(b"rows of a killed reduce")
    reduce_store(dst, settings=SYSTEM)
    assert not stale.exists()


def _dead_pid() -> int:
    import subprocess
    import sys

    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_run_spill_reads_back_the_rows_exactly(tmp_path):
    # floats (NaN, ±inf, subnormal, numpy scalars), strings and flags come back equal
    res = RunResult(
        "r1",
        "fp",
        {"run_id": "r1", "kind": "spin"},
        harmonics=[{"run_id": "r1", "amplitude": np.float64(0.1), "snr_db": math.nan}],
        band_rms=[{"rms": 5e-324, "ok": True, "band": "hf"}],
        peaks=[{"frequency_hz": math.inf, "quantity": "Fy"}],
        record_rms={"Fy": 1.0 / 3.0},
        sweep={},
    )
    with RunSpill(tmp_path) as spill:
        light = spill.add(res)
        other = spill.add(RunResult("r2", "fp2", {"run_id": "r2"}, sweep={"harmonics": [{}]}))
        assert light.row is res.row and light.spectra == {}
        assert light.harmonics[0]["amplitude"] == 0.1 and math.isnan(light.harmonics[0]["snr_db"])
        assert light.band_rms == res.band_rms and light.peaks == res.peaks
        assert light.record_rms == res.record_rms and light.sweep == {}
        assert other.sweep == {"harmonics": [{}]} and other.harmonics == []
        assert repr(light.tables()) == repr(res.tables())  # (NaN: compared as text)
        path = spill.path
        assert path.exists() and path.parent == tmp_path
    assert not path.exists()


def test_row_stream_is_made_anew_each_time_then_read_from_its_csv(tmp_path):
    made = []

    def rows():
        made.append(1)
        return iter([{"a": 1.5, "b": "x"}, {"a": math.nan, "b": "y"}])

    s = RowStream(rows)
    first = list(s)
    assert first[0] == {"a": 1.5, "b": "x"} and math.isnan(first[1]["a"])
    assert s[1]["b"] == "y" and len(made) == 2  # made again for the second look
    csv_path = tmp_path / "t.csv"
    csv_path.write_text("a,b\n1.5,x\n,y\n")
    s.detach(csv_path)
    got = list(s)
    assert got[0] == {"a": 1.5, "b": "x"} and math.isnan(got[1]["a"]) and len(got) == 2


def _reference_lines(results):
    """The averaged lines as reduce made them before they were packed (a dict of dicts)."""
    acc: dict = {}
    for r in results:
        for h in r.harmonics:
            k = (_ladder_key(h), h["quantity"], float(h["order"]))
            acc.setdefault(k, {}).setdefault(float(h["speed_rpm"]), []).append(h)
    return {k: {sp: _line(sp, hs) for sp, hs in sorted(v.items())} for k, v in acc.items()}


def test_packed_lines_equal_the_lines_of_the_rows():
    # repeats (tacho: coherent mean; first-sample: mean magnitude), a missing noise amplitude,
    # a quantity the tables do not use (left out): every field of every line identical
    rng = np.random.default_rng(3)
    results = []
    for i in range(12):
        harm = []
        for q in ("Fy", "Mx", "a1"):
            for order in (0.5, 1.0, 2.0):
                h = {
                    "run_id": f"r{i}",
                    "system": "seismic",
                    "configuration": "flex",
                    "added_mass_kg": 0.0,
                    "quantity": q,
                    "order": order,
                    "speed_rpm": 600.0 + 100.0 * (i // 3),
                    "amplitude": float(rng.uniform(0.1, 1.0)),
                    "phase_deg": float(rng.uniform(-180, 180)),
                    "snr_db": float(rng.uniform(10, 40)),
                    "spin_hz": 10.0 + 1e-3 * i,
                    "frequency_hz": order * (10.0 + 1e-3 * i),
                    "phase_ref": "tacho" if i % 2 else "first-sample",
                }
                if i != 5:
                    h["noise_amplitude"] = float(rng.uniform(1e-4, 1e-3))
                harm.append(h)
        results.append(RunResult(f"r{i}", "fp", {}, harmonics=harm))
    ref = _reference_lines(results)
    got = _Lines(results)
    assert set(got) == {k for k in ref if k[1] != "a1"}
    for k in got:
        assert repr(got[k]) == repr(ref[k])  # every float exactly (repr: NaN equals NaN)
    assert any(ln.n == 3 for v in ref.values() for ln in v.values())


def _peak_traced(fn) -> int:
    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


@pytest.mark.slow
def test_held_memory_per_run_is_small_when_spilled(tmp_path, monkeypatch):
    # tables rebuilt from cached results (a campaign-level setting changed) for 50 and 130
    # runs of a detection sweep (5 rpm steps, as benchmarks/bench_reduce.py's scale case: no
    # cascade, whose matrices are output that grows with the speeds): spilled, the peak of
    # traced memory grows by under 6 KiB per extra run (the row of runs.csv, the packed
    # lines, a few keys); in memory by the rows (> 4x that). The CSV blocks are made small
    # (CSV_BLOCK_ROWS): memory of a fixed size that both campaigns fill.
    monkeypatch.setattr(P, "CSV_BLOCK_ROWS", 100)
    stores = {}
    for n in (50, 130):
        stores[n] = make_store(tmp_path / f"s{n}", _small_campaign(n, step_rpm=5.0))
        reduce_store(stores[n], settings=SYSTEM)
    growth = {}
    for spill in (0, 10**9):
        monkeypatch.setattr(P, "SPILL_MIN_RUNS", spill)
        peak = {}
        for n, st in stores.items():
            snr = 6.0 + (spill > 0) + n / 1000  # a changed setting: the tables are rebuilt
            peak[n] = _peak_traced(
                lambda st=st, snr=snr: reduce_store(
                    st, settings=ReduceSettings(inertia="system", detect_snr_db=snr)
                )
            )
        growth[spill] = (peak[130] - peak[50]) / 80
    assert growth[0] < 6 * 1024, growth
    assert growth[10**9] > 4 * growth[0], growth


@pytest.mark.slow
def test_dask_spilled_equals_serial_in_memory_and_resumes_the_profiler(
    small, tmp_path, monkeypatch
):
    # a local 2-worker cluster, every run's rows spilled, against --jobs 1 in memory: the
    # same bytes; the workers' profiler (paused while reduce's tasks run) runs again after
    from distributed import Client, LocalCluster

    ref, dst = _in_memory_reference_and_a_spilling_copy(small, tmp_path, monkeypatch)

    def state(dask_worker):
        cb = dask_worker.periodic_callbacks
        return {n: cb[n].is_running() for n in ("profile", "profile-cycle") if n in cb}

    with (
        LocalCluster(
            n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None
        ) as cl,
        Client(cl) as client,
    ):
        before = client.run(state)
        summary = reduce_store(dst, settings=SYSTEM, scheduler=cl.scheduler_address)
        after = client.run(state)
    assert summary.runs_reduced == len(_small_campaign(24)) and not summary.failed
    assert _all_csv(dst / "reduced") == _all_csv(ref / "reduced")
    assert _leftovers(dst) == []
    assert before == after and all(v for s in after.values() for v in s.values())


def test_dask_session_pauses_and_resumes_only_what_ran():
    # _prepare_worker on a stand-in worker: pauses the running profiler callbacks, resumes
    # exactly those (a callback the user had stopped stays stopped)
    class CB:
        def __init__(self, running):
            self.running = running

        def is_running(self):
            return self.running

        def stop(self):
            self.running = False

        def start(self):
            self.running = True

    class W:
        periodic_callbacks = {"profile": CB(True), "profile-cycle": CB(False), "other": CB(True)}

    w = W()
    assert P._prepare_worker(True, dask_worker=w) == ["profile"]
    assert not w.periodic_callbacks["profile"].running and w.periodic_callbacks["other"].running
    assert P._prepare_worker(False, dask_worker=w) == ["profile"]
    assert w.periodic_callbacks["profile"].running
    assert not w.periodic_callbacks["profile-cycle"].running
    assert P._prepare_worker(True) == []  # not on a worker: nothing


def test_heap_thresholds_for_a_batch_then_the_processs_own(monkeypatch):
    # a Dask nanny's MALLOC_TRIM_THRESHOLD_ fixes glibc's thresholds: a batch runs with the
    # adaptive ceiling (32 MiB mmap, 64 MiB trim), then the process' own values and a trim;
    # without the variable nothing is touched
    calls = []

    class FakeLibc:
        def mallopt(self, param, value):
            calls.append((param, value))
            return 1

        def malloc_trim(self, pad):
            calls.append(("trim", pad))
            return 1

    monkeypatch.setattr(P, "_glibc", lambda: FakeLibc())
    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)
    with P._heap_for_batch():
        pass
    assert calls == []
    monkeypatch.setenv("MALLOC_TRIM_THRESHOLD_", "65536")
    with pytest.raises(RuntimeError), P._heap_for_batch():
        assert calls == [(-3, 32 << 20), (-1, 64 << 20)]
        raise RuntimeError  # restored on error too
    assert calls[2:] == [(-1, 65536), (-3, 128 << 10), ("trim", 0)]


def test_heap_thresholds_with_the_real_c_library(monkeypatch):
    # on glibc the calls succeed (mallopt returns 1) and a batch still reduces normally
    libc = P._glibc()
    if libc is None:
        pytest.skip("not glibc: _heap_for_batch does nothing")  # (macOS, musl)
    monkeypatch.setenv("MALLOC_TRIM_THRESHOLD_", "65536")
    with P._heap_for_batch():
        x = np.ones(1 << 20).sum()  # an 8 MiB array from the heap
    assert x == float(1 << 20)
    assert libc.mallopt(-3, P._ADAPTIVE_MMAP_MAX) == 1 and libc.mallopt(-3, 128 << 10) == 1
