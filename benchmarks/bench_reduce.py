"""Benchmark `mvtest reduce` against a bare h5py + scipy.signal.welch baseline (run by hand).

    .venv/bin/python benchmarks/bench_reduce.py [--preset full|small] [--work DIR] [--jobs N]

1. Simulates a campaign (`--preset full`: ~350 runs, the paper's 0–7000 rpm ladders) and ingests
   it into a store under --work (kept between invocations; delete it to regenerate).
2. Baseline, same process, same data: for every run, h5py reads /data and scipy.signal.welch
   computes the PSD of the same channels with the same segment — nothing else.
3. `reduce_run` alone on every run (the per-run science: read, loads, spectra, lines), then
   `reduce_store` (fresh reduced/ each time: + atomic result files, campaign tables, CSVs):
   serial in memory, serial chunked, and --jobs N. Prints samples/s (samples per channel ×
   runs / wall time) and the ratio to the baseline.
4. Peak memory (tracemalloc) of `reduce_run` on one long synthetic run at 1×, 4× and 16×
   length, in memory and chunked: chunked must stay flat.
"""

from __future__ import annotations

import argparse
import hashlib
import shutil
import sys
import time
import tracemalloc
from pathlib import Path

import h5py
import numpy as np
from scipy import signal as sps

from mvtest.io.run import ChannelInfo, Run, RunMeta
from mvtest.io.store import Store
from mvtest.reduce import ReduceSettings, reduce_run, reduce_store
from mvtest.reduce.per_run import choose_nperseg


def _prepare(work: Path, preset: str) -> Path:
    from mvtest.ingest import ingest_campaign
    from mvtest.simulate import simulate_campaign

    store = work / f"store-{preset}"
    if (store / "mvtest-store.json").exists():
        return store
    camp = work / f"campaign-{preset}"
    t = time.perf_counter()
    simulate_campaign(camp, seed=1, preset=preset)
    ingest_campaign(camp / "campaign.toml", store)
    print(f"prepared {store} in {time.perf_counter() - t:.1f} s")
    return store


def _baseline(store_path: Path, settings: ReduceSettings) -> tuple[float, int]:
    st = Store.open(store_path)
    total = 0
    t = time.perf_counter()
    for rid in st.run_ids():
        info = st.run_info(rid)
        names = [c["name"] for c in info["channels"]]
        rows = [i for i, n in enumerate(names) if n != "tacho"]
        path = next((st.root / "runs").glob(f"{rid}.h5"), None) or _find(st, rid)
        with h5py.File(path, "r") as f:
            data = f["data"][()]
        nper = choose_nperseg(info["fs_hz"], data.shape[1], settings)
        sps.welch(
            data[rows], fs=info["fs_hz"], window="hann", nperseg=nper, noverlap=nper // 2, axis=-1
        )
        total += data.shape[1]
    return time.perf_counter() - t, total


def _find(st: Store, rid: str) -> Path:
    for p in (st.root / "runs").glob("*.h5"):
        with h5py.File(p, "r") as f:
            if str(f.attrs["run_id"]) == rid:
                return p
    raise SystemExit(f"run {rid} not found")


def _timed_reduce(store_path: Path, **kw) -> float:
    shutil.rmtree(store_path / "reduced", ignore_errors=True)
    t = time.perf_counter()
    s = reduce_store(store_path, **kw)
    dt = time.perf_counter() - t
    assert not s.failed, s.failed[:3]
    return dt


def _long_run_store(work: Path, factor: int) -> Path:
    fs, base_s = 1024.0, 16.0
    n = int(fs * base_s * factor)
    rng = np.random.default_rng(factor)
    t = np.arange(n) / fs
    spin = 50.0
    rows = [0.01 * np.cos(2 * np.pi * spin * t + k) + 1e-4 * rng.normal(size=n) for k in range(4)]
    frac = np.mod(spin * t + 0.5, 1.0) - 0.5
    rows.append(np.where(frac < 0.05, 5.0 * np.clip(frac / (4 * spin / fs) + 0.5, 0, 1), 0.0))
    chans = tuple(ChannelInfo(f"a{i}", "acceleration", "m/s^2") for i in range(1, 5)) + (
        ChannelInfo("tacho", "tacho", "V"),
    )
    data = np.vstack(rows)
    run = Run(
        RunMeta("long", "spin", "seismic", 3000.0, "yz", "flexible"),
        data,
        fs,
        chans,
        provenance={"source_sha256": hashlib.sha256(data.tobytes()).hexdigest()},
    )
    root = work / f"long-{factor}"
    shutil.rmtree(root, ignore_errors=True)
    from mvtest.io.store import Store as S

    with S.create_or_open(root) as st:
        st.write_campaign(
            {
                "rig": {
                    "seismic": {
                        "Ms_kg": 31.2,
                        "Isxx_kg_m2": 0.92,
                        "d1_m": 0.1,
                        "d2_m": 0.06,
                        "d3_m": 0.15,
                    }
                }
            }
        )
        st.write_run(run)
    return root


def _peak_mb(root: Path, chunk: int | None) -> float:
    st = Store.open(root)
    tracemalloc.start()
    reduce_run(st, "long", ReduceSettings(), chunk_samples=chunk)
    _cur, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak / 2**20


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="full", choices=("full", "small"))
    ap.add_argument("--work", type=Path, default=Path("/tmp/mvtest-bench-reduce"))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--chunk-samples", type=int, default=65536)
    a = ap.parse_args(argv)
    a.work.mkdir(parents=True, exist_ok=True)
    store = _prepare(a.work, a.preset)
    settings = ReduceSettings()
    n_runs = len(Store.open(store).run_ids())
    _baseline(store, settings)  # warm the page cache for both
    t_base, samples = _baseline(store, settings)
    print(f"{n_runs} runs, {samples:,} samples per channel")
    print(
        f"baseline h5py + scipy.signal.welch : {t_base:7.2f} s  {samples / t_base:12,.0f} samples/s"
    )
    st = Store.open(store)
    rig = st.campaign()["rig"]
    t = time.perf_counter()
    for rid in st.run_ids():
        reduce_run(st, rid, settings, rig)
    dt = time.perf_counter() - t
    print(
        f"reduce_run only (read + loads + spectra + lines, no writes, no tables): {dt:7.2f} s "
        f" ratio {dt / t_base:5.2f}x"
    )
    for label, kw in (
        ("reduce, in memory      ", {}),
        ("reduce, chunked        ", {"chunk_samples": a.chunk_samples}),
        (f"reduce, --jobs {a.jobs}       ", {"jobs": a.jobs}),
    ):
        dt = _timed_reduce(store, **kw)
        print(
            f"{label}            : {dt:7.2f} s  {samples / dt:12,.0f} samples/s  "
            f"ratio to baseline {dt / t_base:5.2f}x"
        )
    t = time.perf_counter()
    reduce_store(store)
    print(f"reduce again (nothing changed)     : {time.perf_counter() - t:7.2f} s")
    print("peak memory of one run (tracemalloc), 16 s × factor at 1024 Hz, 5 channels:")
    for factor in (1, 4, 16):
        root = _long_run_store(a.work, factor)
        mem_in = _peak_mb(root, None)
        mem_ch = _peak_mb(root, a.chunk_samples)
        print(
            f"  ×{factor:<3d} in memory {mem_in:8.1f} MB   chunked ({a.chunk_samples}) "
            f"{mem_ch:8.1f} MB"
        )
        shutil.rmtree(root, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
