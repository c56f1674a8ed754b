"""Ingest throughput beside the bare readers on the same files, and the store's codec choice.

Run by hand (not by pytest)::

    .venv/bin/python benchmarks/bench_ingest.py [--runs 6] [--samples 200000]

It writes a generated campaign (CSV and TDMS copies of the same seismic runs) in a temporary
directory and prints, in one run on the same files:

* bare readers: ``pandas.read_csv`` (C engine) and ``nptdms.TdmsFile.read``, MB/s of source;
* ``mvtest ingest`` (hash + read + calibrate + validate + HDF5 write), MB/s and the ratio to the
  bare reader (the target is ≤ 1.5×), and the cost of each stage per run, each timed alone.
  Serial ingest overlaps the store write of run k (in a writer thread) with ``build_run`` of
  run k + 1, so its time per run is less than "build_run" + "store write" (it tends to the
  larger of the two when GIL and cores allow);
* for each candidate HDF5 codec: write and whole-run read throughput and the compression ratio.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
from nptdms import ChannelObject, TdmsFile, TdmsWriter

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import mvtest.io.store as store_mod  # noqa: E402
from _campaign_factory import FS_HZ, RIG, run_block, speed_of  # noqa: E402
from mvtest.ingest import ingest_campaign  # noqa: E402
from mvtest.io.build import build_run, source_sha256  # noqa: E402
from mvtest.io.calibrate import calibrate  # noqa: E402
from mvtest.io.manifest import load_manifest  # noqa: E402
from mvtest.io.readers import read_raw  # noqa: E402
from mvtest.io.store import Store  # noqa: E402
from mvtest.io.validate import check_recording, clipping_warnings, spin_warnings  # noqa: E402


def signals(n: int, speed_rpm: float, seed: int) -> np.ndarray:
    """(4, n) volts: a spin sine + noise + a slow drift, like a real accelerometer record."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FS_HZ
    f = speed_rpm / 60.0
    return np.vstack(
        [
            0.02 * np.sin(2 * np.pi * f * t + k)
            + 0.004 * np.sin(2 * np.pi * 3 * f * t)
            + 0.002 * rng.standard_normal(n)
            for k in range(4)
        ]
    )


def make(root: Path, runs: int, n: int) -> tuple[Path, Path, list[Path], list[Path]]:
    csvs, tdmss, blocks_c, blocks_t = [], [], [], []
    for i in range(runs):
        x = signals(n, speed_of(i), i)
        c = root / "csv" / f"r{i}.csv"
        c.parent.mkdir(parents=True, exist_ok=True)
        df = pd.DataFrame({"time": np.arange(n) / FS_HZ, **{f"a{k + 1}": x[k] for k in range(4)}})
        df.to_csv(c, index=False, float_format="%.9g")  # ~24-bit ADC resolution in volts
        csvs.append(c)
        t = root / "tdms" / f"r{i}.tdms"
        t.parent.mkdir(parents=True, exist_ok=True)
        with TdmsWriter(t) as w:
            w.write_segment(
                [
                    ChannelObject(
                        "seismic",
                        f"a{k + 1}",
                        x[k],
                        properties={"wf_increment": 1 / FS_HZ, "unit_string": "V"},
                    )
                    for k in range(4)
                ]
            )
        tdmss.append(t)
        blocks_c.append(run_block(f"r{i}", f"csv/r{i}.csv", speed_of(i)))
        blocks_t.append(run_block(f"r{i}", f"tdms/r{i}.tdms", speed_of(i)))
    head = '[campaign]\nname = "bench"\n\n' + RIG + "\n"
    (root / "csv.toml").write_text(head + "\n".join(blocks_c))
    (root / "tdms.toml").write_text(head + "\n".join(blocks_t))
    return root / "csv.toml", root / "tdms.toml", csvs, tdmss


def mb(paths: list[Path]) -> float:
    return sum(p.stat().st_size for p in paths) / 1e6


def best_of(k: int, fn) -> float:
    times = []
    for _ in range(k):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def stage_times(campaign, files: list[Path], store_dir: Path, repeat: int) -> dict[str, float]:
    """Seconds for all runs, per stage of ingest, each timed alone (best of ``repeat``).

    ``build_run`` hashes the source in a thread while it parses, so "build_run" is less than
    "read" + "checks" + "spin" + "hash"; "store write" is ``Store.write_run`` of built runs
    (the samples' SHA-256 in a thread while HDF5 writes them, then fsync + rename + dir fsync).
    """
    specs = campaign.runs
    raws = [read_raw(s.path) for s in specs]
    sysmaps = [campaign.channels[s.meta.system] for s in specs]
    checked = [
        calibrate(r, m, run_id="b", manifest="b") for r, m in zip(raws, sysmaps, strict=True)
    ]
    fss = [
        check_recording(r, m, run_id="b", manifest="b", fs_expected_hz=s.fs_hz)[0]
        for r, m, s in zip(raws, sysmaps, specs, strict=True)
    ]

    def checks():
        for r, m, s in zip(raws, sysmaps, specs, strict=True):
            check_recording(r, m, run_id="b", manifest="b", fs_expected_hz=s.fs_hz)
            data, chans = calibrate(r, m, run_id="b", manifest="b")
            clipping_warnings(data, chans)

    def spin():
        for (data, chans), fs, s in zip(checked, fss, specs, strict=True):
            spin_warnings(data, chans, fs, s.meta, tolerance=campaign.spin_tolerance)

    runs = [build_run(campaign, s, provenance={}) for s in specs]
    counter = iter(range(1000))

    def write():
        with Store.create_or_open(store_dir / str(next(counter))) as st:
            for r in runs:
                st.write_run(r)

    return {
        "read": best_of(repeat, lambda: [read_raw(s.path) for s in specs]),
        "hash": best_of(repeat, lambda: [source_sha256(f) for f in files]),
        "checks+calibrate": best_of(repeat, checks),
        "spin check": best_of(repeat, spin),
        "build_run": best_of(
            repeat, lambda: [build_run(campaign, s, provenance={}) for s in specs]
        ),
        "store write": best_of(repeat, write),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=6)
    ap.add_argument("--samples", type=int, default=200_000)
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    root = Path(tempfile.mkdtemp(prefix="mvtest-bench-"))
    try:
        csv_m, tdms_m, csvs, tdmss = make(root, args.runs, args.samples)
        print(
            f"{args.runs} runs x 4 channels x {args.samples} samples; "
            f"CSV {mb(csvs):.1f} MB, TDMS {mb(tdmss):.1f} MB"
        )
        print(f"store codec: {store_mod.COMPRESSION}")
        print(
            "ingest (jobs=1) writes run k in a thread while it builds run k+1: its time per run "
            "is below build_run + store write (stages timed alone), at best the larger of them"
        )
        # warm the imports and page cache once
        ingest_campaign(csv_m, root / "warm")
        for label, manifest, files, bare in (
            ("csv", csv_m, csvs, lambda fs: [pd.read_csv(f, engine="c") for f in fs]),
            ("tdms", tdms_m, tdmss, lambda fs: [TdmsFile.read(f) for f in fs]),
        ):
            t_bare = best_of(args.repeat, lambda b=bare, fs=files: b(fs))
            counter = iter(range(1000))

            def ingest(m=manifest, lab=label, cnt=counter):
                ingest_campaign(m, root / f"store-{lab}-{next(cnt)}")

            t_ing = best_of(args.repeat, ingest)
            size = mb(files)
            print(
                f"{label:5s} bare reader {size / t_bare:8.1f} MB/s | ingest {size / t_ing:8.1f} "
                f"MB/s | ingest / bare = {t_ing / t_bare:.2f}x"
            )
            stages = stage_times(
                load_manifest(manifest), files, root / f"stages-{label}", args.repeat
            )
            per_run = 1e3 / len(files)
            print(
                "      per run, ms (x bare): "
                + ", ".join(f"{k} {v * per_run:.1f} ({v / t_bare:.2f}x)" for k, v in stages.items())
                + f"; bare {t_bare * per_run:.1f}, ingest {t_ing * per_run:.1f} (build_run + "
                f"store write {(stages['build_run'] + stages['store write']) * per_run:.1f})"
            )

        # codec comparison on the calibrated runs of the CSV campaign
        with Store.open(root / "warm") as s:
            runs = [s.read_run(r) for r in s.run_ids()]
        raw_mb = sum(r.data.nbytes for r in runs) / 1e6
        print(f"codecs on {raw_mb:.1f} MB of float64 samples:")
        saved = store_mod.COMPRESSION
        try:
            for codec in ((None, False), ("lzf", False), ("lzf", True), ("gzip", True)):
                store_mod.COMPRESSION = codec
                d = root / f"codec-{codec[0]}-{codec[1]}"
                if d.exists():
                    shutil.rmtree(d)
                st = Store.create_or_open(d)
                t_w = best_of(1, lambda st=st: [st.write_run(r) for r in runs])
                t_r = best_of(args.repeat, lambda st=st: [st.read_run(r.run_id) for r in runs])
                st.close()
                disk = mb(list((d / "runs").iterdir()))
                print(
                    f"  {str(codec):16s} write {raw_mb / t_w:8.1f} MB/s  read {raw_mb / t_r:8.1f}"
                    f" MB/s  ratio {raw_mb / disk:5.2f}"
                )
                # raw numpy baseline for reading: a copy of the same bytes
            t_np = best_of(args.repeat, lambda: [np.array(r.data, copy=True) for r in runs])
            print(f"  numpy copy baseline {raw_mb / t_np:8.1f} MB/s")
        finally:
            store_mod.COMPRESSION = saved
    finally:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
