"""``mvtest reduce`` beside its bare baseline, as whole processes, on the same stores in one run.

Run by hand (not by pytest)::

    PYTHONPATH=src .venv/bin/python benchmarks/bench_reduce.py [--work DIR] [--repeat 3]
        [--cases sample,full,long600,long3600,scale,jobs]

Stores are prepared once under ``--work`` (kept between invocations; delete it to regenerate):
``sample`` (sample_data ingested: 111 runs), ``full`` (``mvtest simulate --preset full``: 345
runs), ``long600`` / ``long3600`` (one seismic spin run of 600 s / 3,600 s at 10 kHz, 4
accelerometers, no tacho: the spin comes from the spectrum; with both, a 10 s one too, whose
time is taken as the process' fixed cost for the net linearity line), ``scale`` (50 and 1,000
synthetic 4 s runs) and ``jobs`` (300 synthetic 10 s runs).

Measured, alternately and best of ``--repeat``, each a fresh process (start-up and imports
included), page cache warm, ``STORE/reduced`` deleted before every mvtest repeat (cold result
cache):

* the **bare baseline**: ``python -c BASELINE`` importing only numpy, scipy and h5py — nothing of
  mvtest —: lists ``runs/`` once, and for each run file reads its metadata attribute and its
  samples (blocks of 2^20 samples), Eq. 28 (seismic) or Eq. 20 (Kistler) inline, one
  ``scipy.signal.welch`` of F and M per block, a one-bin DFT at the nominal spin, and writes
  one CSV;
* ``python -m mvtest reduce STORE`` (the console command) and
  ``python -c "from mvtest.reduce import reduce_store; reduce_store(STORE)"`` (the library alone,
  without the CLI's start-up).

Printed per case: wall times, the ratios to the baseline (issue 9: ≤ 1.0× on the campaigns,
≤ 1.5× on the long records) and each process' peak RSS (its own VmHWM). Then the time per sample
of the long records (linear ±15 %), the peak RSS at 50 and 1,000 runs (flat ±10 %), ``--jobs 2``
against ``--jobs 1`` and a local 2-worker Dask cluster against ``--jobs 2`` (if
dask.distributed is installed), and the per-run fixed cost (library time per run of the 1,000
run store minus that of the 50 run store, per extra run).
"""

from __future__ import annotations

import argparse
import hashlib
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from _bytecode import use_bytecode_cache

ROOT = Path(__file__).resolve().parents[1]

#: The bare baseline: numpy, scipy.signal and h5py only.
BASELINE = r"""
import csv, json, os, sys
import h5py
import numpy as np
from scipy import signal

root, out = sys.argv[1], sys.argv[2]
with open(os.path.join(root, "campaign.json")) as fh:
    rig = json.load(fh).get("rig", {})
rows = []
runs = os.path.join(root, "runs")
for name in sorted(os.listdir(runs)):
    if not name.endswith(".h5") or name.startswith("."):
        continue
    with h5py.File(os.path.join(runs, name), "r", locking=False) as f:
        meta = json.loads(f.attrs["run_json"])
        names = [c["name"] for c in meta["channels"]]
        fs, spin = float(meta["fs_hz"]), float(meta["speed_rpm"]) / 60.0
        d = f["data"]
        n = d.shape[1]
        nper = int(min(n, 1 << max(3, round(np.log2(fs / 0.5)))))
        psd, nseg, dft = 0.0, 0, np.zeros(2, complex)
        for s in range(0, n, 1 << 20):
            x = d[:, s : s + (1 << 20)]
            ch = {k: x[i] for i, k in enumerate(names)}
            if meta["system"] == "kistler":
                g = rig["kistler"]
                F = ch["fy14"] + ch["fy23"]
                M = g["b_m"] * (ch["fz1"] + ch["fz2"] - ch["fz3"] - ch["fz4"])
            else:
                g = rig["seismic"]
                ms, i_, d1, d2 = g["Ms_kg"], g["Isxx_kg_m2"], g["d1_m"], g["d2_m"]
                a1, a2 = ch["a1"], ch["a2"]
                F = (ms * d2 * a1 + ms * d1 * a2) / (d1 + d2)
                M = ((ms * d2**2 + i_) * a1 + (ms * d2 * d1 - i_) * a2) / (d1 + d2)
            fm = np.vstack([F, M])
            if fm.shape[1] >= nper:
                fr, p = signal.welch(fm, fs=fs, nperseg=nper, noverlap=nper // 2, axis=-1)
                k = (fm.shape[1] - nper) // (nper // 2) + 1
                psd, nseg = psd + p * k, nseg + k
            t = (s + np.arange(fm.shape[1])) / fs
            dft += fm @ np.exp(-2j * np.pi * spin * t)
        p = psd / max(nseg, 1)
        rms = np.sqrt(np.sum(p, axis=-1) * fs / nper)
        amp = 2.0 * np.abs(dft) / n
        rows.append([meta["run_id"], *map(repr, rms.tolist()), *map(repr, amp.tolist())])
with open(out, "w", newline="") as fh:
    w = csv.writer(fh)
    w.writerow(["run_id", "rms_F", "rms_M", "amp_F", "amp_M"])
    w.writerows(rows)
"""

#: Prefix of every measured process: print its own peak RSS (VmHWM) at exit (ru_maxrss of a
#: child starts at this benchmark process' RSS at fork).
_HWM = (
    "import atexit, sys\n"
    "def _hwm():\n"
    "    for line in open('/proc/self/status'):\n"
    "        if line.startswith('VmHWM:'):\n"
    "            sys.stderr.write('\\nVMHWM_KB ' + line.split()[1] + '\\n')\n"
    "atexit.register(_hwm)\n"
)
_CLI = _HWM + "import runpy\nrunpy.run_module('mvtest', run_name='__main__', alter_sys=True)\n"
_LIB = _HWM + (
    "import sys\nfrom mvtest.reduce import reduce_store\n"
    "kw = eval(sys.argv[2]) if len(sys.argv) > 2 else {}\n"
    "s = reduce_store(sys.argv[1], **kw)\n"
    "assert not s.failed, s.failed[:3]\n"
)


#: The mvtest sources measured (``--src``: e.g. an older checkout's, for before/after numbers).
SRC = ROOT / "src"


def timed(cmd: list[str]) -> tuple[float, float]:
    """(wall s, peak RSS MB) of one process; raises if it fails."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(SRC)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    if proc.returncode:
        raise SystemExit(f"{cmd[:3]} failed ({proc.returncode}):\n{proc.stderr[-2000:]}")
    kb = [int(x.split()[1]) for x in proc.stderr.splitlines() if x.startswith("VMHWM_KB")]
    return wall, (kb[-1] / 1024 if kb else float("nan"))


def baseline_cmd(store: Path, work: Path) -> list[str]:
    return [sys.executable, "-c", _HWM + BASELINE, str(store), str(work / "baseline.csv")]


def cli_cmd(store: Path, *args: str) -> list[str]:
    return [sys.executable, "-c", _CLI, "reduce", str(store), "--quiet", *args]


def lib_cmd(store: Path, **kw) -> list[str]:
    return [sys.executable, "-c", _LIB, str(store), repr(kw)]


def best(cmds: dict[str, list[str]], store: Path, repeat: int) -> dict[str, tuple[float, float]]:
    """Best wall (and the RSS of that repeat) of each command, run alternately."""
    res: dict[str, tuple[float, float]] = {}
    for _ in range(repeat):
        for label, cmd in cmds.items():
            shutil.rmtree(store / "reduced", ignore_errors=True)
            w, m = timed(cmd)
            if label not in res or w < res[label][0]:
                res[label] = (w, m)
    return res


# --- stores -----------------------------------------------------------------------------------
RIG = {
    "seismic": {
        "Ms_kg": 31.2,
        "Isxx_kg_m2": 0.92,
        "Isyy_kg_m2": 0.92,
        "d1_m": 0.1,
        "d2_m": 0.06,
        "d3_m": 0.15,
    }
}


def _synthetic_run(rid: str, fs: float, seconds: float, rpm: float, seed: int):
    from mvtest.io.run import ChannelInfo, Run, RunMeta

    n = int(fs * seconds)
    rng = np.random.default_rng(seed)
    t = np.arange(n) / fs
    f = rpm / 60.0 * (1.0 + 0.003 * np.sin(seed))
    lines = sum(
        a * np.cos(2 * np.pi * o * f * t + o) for o, a in ((0.5, 0.002), (1, 0.01), (2, 0.004))
    )
    rows = [(1.0 + 0.1 * k) * lines + 1e-4 * rng.standard_normal(n) for k in range(4)]
    data = np.vstack(rows)
    del rows, lines, t
    chans = tuple(ChannelInfo(f"a{i}", "acceleration", "m/s^2") for i in range(1, 5))
    return Run(
        RunMeta(rid, "spin", "seismic", rpm, "yz", "flexible"),
        data,
        fs,
        chans,
        provenance={"source_sha256": hashlib.sha256(data[:, :4096].tobytes()).hexdigest()},
    )


def synthetic_store(root: Path, n_runs: int, fs: float, seconds: float) -> Path:
    """``n_runs`` seismic spin runs (4 accelerometers, no tacho) at 600-6000 rpm."""
    from mvtest.io.store import Store

    if (root / "mvtest-store.json").exists():
        return root
    shutil.rmtree(root, ignore_errors=True)
    t = time.perf_counter()
    with Store.create_or_open(root) as st:
        st.write_campaign({"rig": RIG})
        for i in range(n_runs):
            rpm = 600.0 + (5400.0 * i) / max(1, n_runs - 1)
            st.write_run(_synthetic_run(f"run-{i:05d}", fs, seconds, rpm, i))
        if hasattr(st, "commit_staged"):
            st.commit_staged()
        if hasattr(st, "compact_index"):
            st.compact_index()
    print(f"  prepared {root.name}: {n_runs} runs in {time.perf_counter() - t:.1f} s")
    return root


def campaign_store(work: Path, preset: str) -> Path:
    store = work / f"store-{preset}"
    if (store / "mvtest-store.json").exists():
        return store
    if preset == "sample":
        manifest = ROOT / "sample_data" / "campaign.toml"
    else:
        camp = work / f"campaign-{preset}"
        if not (camp / "campaign.toml").exists():
            subprocess.run(
                [sys.executable, "-m", "mvtest", "simulate", str(camp), "--seed", "1"]
                + ["--preset", preset],
                check=True,
                env={**os.environ, "PYTHONPATH": str(ROOT / "src")},
                capture_output=True,
            )
        manifest = camp / "campaign.toml"
    subprocess.run(
        [sys.executable, "-m", "mvtest", "ingest", str(manifest), "--store", str(store)],
        check=True,
        env={**os.environ, "PYTHONPATH": str(ROOT / "src")},
        capture_output=True,
    )
    return store


# --- cases ------------------------------------------------------------------------------------
def case_campaign(label: str, store: Path, work: Path, repeat: int, target: float) -> None:
    r = best(
        {
            "baseline": baseline_cmd(store, work),
            "cli": cli_cmd(store),
            "lib": lib_cmd(store),
        },
        store,
        repeat,
    )
    b = r["baseline"][0]
    n = len(os.listdir(store / "runs"))
    print(f"{label} ({n} runs):")
    print(f"  bare baseline           {b:7.2f} s  peak {r['baseline'][1]:7.0f} MB")
    for k, name in (("cli", "mvtest reduce (CLI)"), ("lib", "reduce_store (library)")):
        w, m = r[k]
        print(f"  {name:<23} {w:7.2f} s  peak {m:7.0f} MB  ratio {w / b:5.2f}x (target ≤ {target})")


def case_long(work: Path, repeat: int, lengths: list[int]) -> None:
    per_sample: dict[int, float] = {}
    walls: dict[int, tuple[float, float]] = {}
    for seconds in lengths:
        store = synthetic_store(work / f"store-long{seconds}", 1, 10_000.0, seconds)
        r = best(
            {
                "baseline": baseline_cmd(store, work),
                "cli": cli_cmd(store),
                "lib": lib_cmd(store),
            },
            store,
            repeat,
        )
        b = r["baseline"][0]
        print(f"one {seconds} s record (10 kHz, 4 channels):")
        print(f"  bare baseline           {b:7.2f} s  peak {r['baseline'][1]:7.0f} MB")
        for k, name in (("cli", "mvtest reduce (CLI)"), ("lib", "reduce_store (library)")):
            w, m = r[k]
            print(
                f"  {name:<23} {w:7.2f} s  peak {m:7.0f} MB  ratio {w / b:5.2f}x (target ≤ 1.5; "
                "peak ≤ 500 MB)"
            )
        per_sample[seconds] = r["lib"][0] / (seconds * 10_000.0)
        walls[seconds] = (r["lib"][0], b)
    if len(per_sample) == 2:
        ratio = per_sample[3600] / per_sample[600]
        print(f"  time per sample, 3600 s / 600 s: {ratio:5.2f} (target 1 ± 0.15)")
        # What a process pays whatever the length (interpreter, imports, the store, the spin's
        # fixed-size core fit) makes any whole-process time affine, not proportional: the
        # baseline's own ratio shows it. Net of a 10 s record's time, the ratio is the growth
        # of the work itself (superlinear growth was the complaint).
        store = synthetic_store(work / "store-long10", 1, 10_000.0, 10)
        r10 = best({"baseline": baseline_cmd(store, work), "lib": lib_cmd(store)}, store, repeat)
        f_lib, f_base = r10["lib"][0], r10["baseline"][0]
        net = ((walls[3600][0] - f_lib) / 3590.0) / ((walls[600][0] - f_lib) / 590.0)
        net_b = ((walls[3600][1] - f_base) / 3590.0) / ((walls[600][1] - f_base) / 590.0)
        raw_b = (walls[3600][1] / 3600.0) / (walls[600][1] / 600.0)
        print(
            f"  the same, net of a 10 s record's time ({f_lib:.2f} s): {net:5.2f}; "
            f"bare baseline {raw_b:5.2f} raw, {net_b:5.2f} net"
        )


def case_scale(work: Path, repeat: int) -> None:
    res = {}
    for n_runs in (50, 1000):
        store = synthetic_store(work / f"store-scale{n_runs}", n_runs, 1024.0, 4.0)
        res[n_runs] = best({"lib": lib_cmd(store)}, store, repeat)["lib"]
    (w50, m50), (w1k, m1k) = res[50], res[1000]
    print("peak RSS, 4 s runs at 1024 Hz (library process):")
    print(f"  50 runs {m50:7.0f} MB, 1000 runs {m1k:7.0f} MB: {m1k / m50:5.2f}x (target ≤ 1.10)")
    print(f"  per-run cost (1000 − 50 runs) / 950: {(w1k - w50) / 950 * 1e3:6.2f} ms")


def case_jobs(work: Path, repeat: int) -> None:
    store = synthetic_store(work / "store-jobs", 300, 1024.0, 10.0)
    cmds = {"j1": lib_cmd(store, jobs=1), "j2": lib_cmd(store, jobs=2)}
    r = best(cmds, store, repeat)
    print("300 runs of 10 s (library process):")
    print(
        f"  --jobs 1 {r['j1'][0]:7.2f} s   --jobs 2 {r['j2'][0]:7.2f} s   speed-up "
        f"{r['j1'][0] / r['j2'][0]:5.2f}x (target ≥ 1.7)"
    )
    try:
        import distributed  # noqa: F401
    except ImportError:
        print("  dask.distributed not installed: Dask case skipped")
        return
    from distributed import Client, LocalCluster

    # the workers are spawned with this process' sys.path: the measured sources (--src) first,
    # or they would run whatever mvtest this benchmark itself imported
    sys.path.insert(0, str(SRC))
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True) as cl, Client(cl):
        addr = cl.scheduler_address
        d = best({"dask": lib_cmd(store, scheduler=addr)}, store, repeat)["dask"]
    print(
        f"  Dask (local, 2 workers) {d[0]:7.2f} s: {d[0] / r['j2'][0]:5.2f}x --jobs 2 "
        "(target ≤ 1.10)"
    )


def main(argv: list[str] | None = None) -> int:
    global SRC
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", type=Path, default=Path("/tmp/mvtest-bench-reduce"))
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--cases", default="sample,full,long600,long3600,scale,jobs")
    ap.add_argument("--src", type=Path, default=SRC, help="mvtest sources to measure")
    a = ap.parse_args(argv)
    SRC = a.src.resolve()
    a.work.mkdir(parents=True, exist_ok=True)
    use_bytecode_cache(a.work / "pycache", SRC)
    cases = a.cases.split(",")
    if "sample" in cases:
        case_campaign("sample_data", campaign_store(a.work, "sample"), a.work, a.repeat, 1.0)
    if "full" in cases:
        case_campaign(
            "simulate --preset full", campaign_store(a.work, "full"), a.work, a.repeat, 1.0
        )
    lengths = [s for s in (600, 3600) if f"long{s}" in cases]
    if lengths:
        case_long(a.work, a.repeat, lengths)
    if "scale" in cases:
        case_scale(a.work, a.repeat)
    if "jobs" in cases:
        case_jobs(a.work, a.repeat)
    return 0


if __name__ == "__main__":
    sys.exit(main())
