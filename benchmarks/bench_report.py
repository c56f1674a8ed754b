"""Benchmark `mvtest pipeline` and `mvtest report` on the sample campaign (run by hand).

    .venv/bin/python benchmarks/bench_report.py [--work DIR] [--repeat N] [--jobs N] [--against SRC]

Everything is timed as a whole process (interpreter start and imports included), in one run:

1. ``mvtest pipeline sample_data/campaign.toml --store S --out R --model configs/paper-wheel.toml``
   (the README's command) on a fresh store: its wall time, and the time of each stage
   (ingest, reduce, identify, report) from a second fresh run that records the pipeline's
   progress events.
2. ``mvtest report S --out R --model ...`` alone on the reduced store (report.pdf's figure
   pages drawn as vectors, the default), and again with ``--raster-pdf`` (those pages the
   PNGs' pixels).
3. The bare baseline: a process that imports only matplotlib (Agg), numpy and pandas, reads
   the same reduced CSVs, draws as many simple line figures as the report drew (one line of
   200 points each, labelled axes) and saves each once to PNG.

``--against SRC`` also runs the pipeline (1.) with another source tree first on the path (e.g.
``git archive OLD src | tar -x -C /tmp/old``, then ``--against /tmp/old/src``), alternating
with this one in the same run: before / after on the same, possibly loaded, machine.

Prints the wall times (median of ``--repeat``) and report / baseline. The issue's target is
the pipeline ≤ 8 s on 2 cores; the ratio says what the report costs beyond drawing its figures.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _bytecode import use_bytecode_cache

ROOT = Path(__file__).resolve().parents[1]
MANIFEST = ROOT / "sample_data" / "campaign.toml"
MODEL = ROOT / "configs" / "paper-wheel.toml"

# the pipeline with its stages timed: one process, the library's progress events
_STAGES = r"""
import json, sys, time
t0 = time.perf_counter()
marks = []
def progress(stage, detail):
    if not marks or marks[-1][0] != stage:
        marks.append((stage, time.perf_counter()))
from mvtest.pipeline import run_pipeline
run_pipeline(sys.argv[1], sys.argv[2], sys.argv[3], model_config=sys.argv[4], progress=progress)
end = time.perf_counter()
stages = {"startup": marks[0][1] - t0 if marks else 0.0}
for (a, ta), (_b, tb) in zip(marks, marks[1:] + [("end", end)]):
    stages[a] = stages.get(a, 0.0) + tb - ta
print(json.dumps(stages))
"""

# the bare baseline: read the same CSVs, draw N plain line figures, one PNG each
_BASELINE = r"""
import sys
from pathlib import Path
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
reduced, out, n = Path(sys.argv[1]), Path(sys.argv[2]), int(sys.argv[3])
tables = [pd.read_csv(p) for p in sorted(reduced.glob("*.csv"))]
out.mkdir(parents=True, exist_ok=True)
x = np.linspace(0.0, 1.0, 200)
for i in range(n):
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    ax.plot(x, np.sin(2 * np.pi * (i + 1) * x), label=f"line {i}")
    ax.set_xlabel("x (s)")
    ax.set_ylabel("y (N)")
    ax.legend()
    fig.savefig(out / f"f{i:02d}.png", dpi=150)
    plt.close(fig)
"""


def _mvtest() -> list[str]:
    exe = Path(sys.executable).with_name("mvtest")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "mvtest.cli"]


#: CPU seconds (user + system) of every process run so far, drawing workers included
CPU: list[float] = []


def _children_cpu() -> float:
    import resource

    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _run(cmd: list[str], src: Path | None = None) -> tuple[float, str]:
    """Run ``cmd``; its wall time and stdout (its CPU time, workers included, into CPU).

    On a loaded machine the wall time says little; the CPU time, and wall / CPU (how much of
    the work ran in parallel), still compare runs.
    """
    c = _children_cpu()
    t = time.perf_counter()
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=_env(src))
    dt = time.perf_counter() - t
    CPU.append(_children_cpu() - c)
    if res.returncode != 0:
        sys.exit(f"failed ({res.returncode}): {' '.join(cmd)}\n{res.stderr}")
    return dt, res.stdout


def _env(src: Path | None = None) -> dict[str, str]:
    env = dict(os.environ)
    first = str(src or ROOT / "src")
    env["PYTHONPATH"] = first + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", type=Path, default=None, help="scratch directory (default: temp)")
    ap.add_argument("--repeat", type=int, default=3, help="runs of each timing (median)")
    ap.add_argument("--jobs", type=int, default=None, help="report --jobs (default: its own)")
    ap.add_argument(
        "--against", type=Path, default=None, help="another src tree: its pipeline, alternated"
    )
    args = ap.parse_args()
    work = args.work or Path(tempfile.mkdtemp(prefix="bench-report-"))
    work.mkdir(parents=True, exist_ok=True)
    use_bytecode_cache(work / "pycache", ROOT / "src", *([args.against] if args.against else []))
    print(f"work: {work}; cpus: {os.cpu_count()}")
    jobs = [] if args.jobs is None else ["--jobs", str(args.jobs)]

    walls, stage_runs, pipe_cpu, other, other_cpu = [], [], [], [], []
    for k in range(args.repeat):
        if args.against is not None:
            d = work / f"against{k}"
            shutil.rmtree(d, ignore_errors=True)
            cmd = [*_mvtest(), "pipeline", str(MANIFEST), "--store", str(d / "store")]
            other.append(
                _run([*cmd, "--out", str(d / "report"), "--model", str(MODEL)], args.against)[0]
            )
            other_cpu.append(CPU[-1])
            shutil.rmtree(d, ignore_errors=True)
        d = work / f"pipe{k}"
        shutil.rmtree(d, ignore_errors=True)
        cmd = [*_mvtest(), "pipeline", str(MANIFEST), "--store", str(d / "store")]
        walls.append(_run([*cmd, "--out", str(d / "report"), "--model", str(MODEL)])[0])
        pipe_cpu.append(CPU[-1])
        shutil.rmtree(d, ignore_errors=True)
        _, out = _run(
            [
                sys.executable,
                "-c",
                _STAGES,
                str(MANIFEST),
                str(d / "store"),
                str(d / "r"),
                str(MODEL),
            ]
        )
        stage_runs.append(json.loads(out))
    print(
        f"pipeline (whole process, fresh store): {statistics.median(walls):.2f} s wall, "
        f"{statistics.median(pipe_cpu):.2f} s CPU (all processes)"
    )
    if other:
        print(
            f"pipeline with {args.against}: {statistics.median(other):.2f} s wall, "
            f"{statistics.median(other_cpu):.2f} s CPU; this / that: "
            f"{statistics.median(walls) / statistics.median(other):.2f}x wall, "
            f"{statistics.median(pipe_cpu) / statistics.median(other_cpu):.2f}x CPU"
        )
    for stage in stage_runs[0]:
        vals = [s.get(stage, 0.0) for s in stage_runs]
        print(f"  {stage:9s} {statistics.median(vals):6.2f} s")

    store = work / f"pipe{args.repeat - 1}" / "store"
    rep, base, n_fig, rep_cpu, vec, vec_cpu = [], [], 0, [], [], []
    for k in range(args.repeat):
        out = work / f"report{k}"
        shutil.rmtree(out, ignore_errors=True)
        cmd = [*_mvtest(), "report", str(store), "--out", str(out), "--model", str(MODEL)]
        dt, text = _run([*cmd, *jobs, "--json"])
        rep.append(dt)
        rep_cpu.append(CPU[-1])
        n_fig = sum(f["status"] == "ok" for f in json.loads(text)["figures"])
        shutil.rmtree(out, ignore_errors=True)
        vec.append(_run([*cmd, *jobs, "--raster-pdf", "-q"])[0])
        vec_cpu.append(CPU[-1])
        bdir = work / f"baseline{k}"
        shutil.rmtree(bdir, ignore_errors=True)
        base.append(
            _run([sys.executable, "-c", _BASELINE, str(store / "reduced"), str(bdir), str(n_fig)])[
                0
            ]
        )
    r, b = statistics.median(rep), statistics.median(base)
    print(
        f"report (whole process): {r:.2f} s wall, {statistics.median(rep_cpu):.2f} s CPU, "
        f"{n_fig} figures"
    )
    print(
        f"report --raster-pdf: {statistics.median(vec):.2f} s wall, "
        f"{statistics.median(vec_cpu):.2f} s CPU"
    )
    print(f"bare baseline (read CSVs, {n_fig} line figures, one PNG each): {b:.2f} s wall")
    print(f"report / baseline: {r / b:.2f}x")
    if args.work is None:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
