"""A store of many runs: an unchanged re-ingest and ``mvtest ls --json``, timed as processes.

Run by hand (not by pytest)::

    PYTHONPATH=src .venv/bin/python benchmarks/bench_store_scale.py [--runs 10000] [--jobs 2]

It writes ``--runs`` tiny CSV runs (4 channels × 256 samples at 256 Hz, noise runs: no spin
check) listed in one run table (``runs.csv``), ingests them once with ``mvtest ingest`` (timed,
for the record), then times, best of ``--repeat``, whole processes:

* ``mvtest ingest`` again, nothing changed (issue 9 target ≤ 2 s at 10,000 runs);
* ``mvtest ls STORE --json`` (target ≤ 1 s at 10,000 runs);
* the same ``ls`` after ``index.jsonl`` is deleted (a 0.1 store, or the worst case after a
  crash: every run file opened), to show what the index saves.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _bytecode import use_bytecode_cache

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from _campaign_factory import RIG  # noqa: E402

FS_HZ = 256.0
N = 256


def make(root: Path, runs: int) -> Path:
    rng = np.random.default_rng(0)
    raw = root / "raw"
    raw.mkdir(parents=True)
    rows = ["id,file,kind,system,speed_rpm,plane,configuration,repeat,fs_hz"]
    t = np.arange(N) / FS_HZ
    for i in range(runs):
        table = np.column_stack([t, 0.01 * rng.standard_normal((N, 4))])
        body = "\n".join(",".join(f"{v:.6g}" for v in row) for row in table)
        (raw / f"n{i:05d}.csv").write_text("time,a1,a2,a3,a4\n" + body + "\n")
        rows.append(f"n{i:05d},raw/n{i:05d}.csv,noise,seismic,0,yz,rigid,1,{FS_HZ:g}")
    (root / "runs.csv").write_text("\n".join(rows) + "\n")
    manifest = root / "campaign.toml"
    manifest.write_text(
        '[campaign]\nname = "scale"\n\n' + RIG + '\n[[run_tables]]\nfile = "runs.csv"\n'
    )
    return manifest


def timed(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10_000)
    ap.add_argument("--jobs", type=int, default=1, help="--jobs of the first ingest")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    root = Path(tempfile.mkdtemp(prefix="mvtest-bench-scale-"))
    use_bytecode_cache(root / "pycache", ROOT / "src")
    mv = [sys.executable, "-m", "mvtest"]
    try:
        t0 = time.perf_counter()
        manifest = make(root / "camp", args.runs)
        print(f"{args.runs} tiny runs written in {time.perf_counter() - t0:.1f} s")
        store = root / "store"
        first = timed(
            [*mv, "ingest", str(manifest), "--store", str(store), "-q", "-j", str(args.jobs)]
        )
        print(f"first ingest: {first:.1f} s ({1e3 * first / args.runs:.2f} ms per run)")
        again = min(
            timed([*mv, "ingest", str(manifest), "--store", str(store), "-q"])
            for _ in range(args.repeat)
        )
        ls = min(timed([*mv, "ls", str(store), "--json"]) for _ in range(args.repeat))
        print(f"re-ingest, nothing changed: {again:.2f} s (target <= 2 s at 10,000 runs)")
        print(f"ls --json:                  {ls:.2f} s (target <= 1 s at 10,000 runs)")
        (store / "index.jsonl").unlink(missing_ok=True)
        no_index = timed([*mv, "ls", str(store), "--json"])
        print(f"ls --json without index:    {no_index:.2f} s (every run file opened)")
        bare = min(timed([sys.executable, "-c", "import numpy, h5py"]) for _ in range(args.repeat))
        print(f"bare `import numpy, h5py` process: {bare:.2f} s")
    finally:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
