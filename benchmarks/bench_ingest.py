"""``mvtest ingest`` beside its bare baseline, as whole processes, on the same files in one run.

Run by hand (not by pytest)::

    PYTHONPATH=src .venv/bin/python benchmarks/bench_ingest.py [--runs 12] [--seconds 20]
        [--long-s 600] [--repeat 3] [--formats tdms,csv,uff,mat,long]

It writes, in a temporary directory, one campaign per format (TDMS, CSV, UFF58, MAT: the same
seismic runs, 4 channels at 10 kHz, through the writers ``mvtest simulate`` uses) and one long
TDMS run (``--long-s`` seconds, 10 kHz, 4 channels), then times, alternately and best of
``--repeat``, two processes per case:

* the **bare baseline**: a fresh ``python`` that imports only numpy, h5py and the format's library
  (npTDMS, pandas, scipy.io, pyuff) — nothing of mvtest —, reads each file, stacks the channels
  and writes one h5py dataset per run (one file per run, as the store does), then makes the files
  durable the cheapest way (one fsync per file and one of the directory, at the end);
* ``mvtest ingest MANIFEST --store S --quiet``: the console command (``python -m mvtest``).

Both times include interpreter start-up and imports (from compiled bytecode, as installed
packages are: ``use_bytecode_cache``; one untimed warm-up run of each first). Printed per case:
source MB/s of each, the ratio mvtest / baseline (issue 9 target ≤ 1.5×), each process' peak
RSS (``os.wait4``) against the calibrated size of the largest run (target ≤ 1.5× one run's
calibrated data), and the CPU seconds of each (user + system, best of the repeats: steadier
than the wall time on a loaded machine; threads count, so CPU can exceed wall). Finally the
imports of a real ``mvtest ingest`` (``-X importtime``): the cumulative time of the heavy
modules it pulled in, and of ``mvtest ingest --help``.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from _bytecode import bytecode_env  # noqa: E402

from _campaign_factory import RIG  # noqa: E402
from mvtest.simulate.writers import write_csv, write_mat, write_tdms, write_uff58  # noqa: E402

FS_HZ = 10_000.0
CHANNELS = ("a1", "a2", "a3", "a4")
START = dt.datetime(2024, 1, 1, tzinfo=dt.UTC)
HEAVY = (
    "pandas",
    "scipy.signal",
    "scipy.stats",
    "scipy.ndimage",
    "scipy.optimize",
    "scipy.io",
    "matplotlib",
    "pyuff",
    "nptdms",
    "h5py",
    "typer",
    "rich",
)

#: The bare baseline: imports nothing of mvtest. argv: format, output dir, source files...
BASELINE = r"""
import os, sys
import numpy as np
import h5py
fmt, out, files = sys.argv[1], sys.argv[2], sys.argv[3:]
if fmt == "tdms":
    from nptdms import TdmsFile
    def read(p):
        f = TdmsFile.read(p)
        return np.vstack([c[:] for g in f.groups() for c in g.channels()])
elif fmt == "csv":
    import pandas as pd
    def read(p):
        with open(p) as fh:
            skip = next(i for i, line in enumerate(fh) if not line.startswith("#"))
        df = pd.read_csv(p, engine="c", skiprows=skip, dtype=np.float64)
        return df[[c for c in df.columns if c != "time_s"]].to_numpy().T
elif fmt == "mat":
    import scipy.io
    def read(p):
        d = scipy.io.loadmat(p, simplify_cells=True)
        return np.vstack([v for k, v in d.items() if isinstance(v, np.ndarray) and v.ndim == 1])
elif fmt == "uff":
    import pyuff
    def read(p):
        return np.vstack([s["data"] for s in pyuff.UFF(p).read_sets()])
written = []
for i, p in enumerate(files):
    x = read(p)
    path = os.path.join(out, f"{i}.h5")
    with h5py.File(path, "w") as h:
        h.create_dataset("data", data=np.ascontiguousarray(x, dtype=np.float64))
    written.append(path)
for path in written:
    fd = os.open(path, os.O_RDONLY); os.fsync(fd); os.close(fd)
fd = os.open(out, os.O_RDONLY); os.fsync(fd); os.close(fd)
"""


_IDLE_MVTEST = "import mvtest.cli, mvtest.ingest, mvtest.io.validate, mvtest.io.readers, h5py, "
#: A process importing what ``mvtest ingest`` of each format imports, then exiting.
IDLE = {
    "tdms": _IDLE_MVTEST + "nptdms",
    "csv": _IDLE_MVTEST + "pandas",
    "mat": _IDLE_MVTEST + "scipy.io",
    "uff": _IDLE_MVTEST + "pyuff",
}


def signals(n: int, speed_rpm: float, seed: int) -> dict[str, np.ndarray]:
    """Four accelerometer channels in volts: spin sine + its 3rd order + noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FS_HZ
    f = speed_rpm / 60.0
    return {
        name: 0.02 * np.sin(2 * np.pi * f * t + k)
        + 0.004 * np.sin(2 * np.pi * 3 * f * t)
        + 0.002 * rng.standard_normal(n)
        for k, name in enumerate(CHANNELS)
    }


def write_file(fmt: str, path: Path, x: dict[str, np.ndarray], rid: str) -> None:
    units = dict.fromkeys(CHANNELS, "V")
    if fmt == "tdms":
        write_tdms(path, "seismic", x, units, FS_HZ, START, {})
    elif fmt == "csv":
        write_csv(path, x, units, FS_HZ, time_column=True, header_fs=False)
    elif fmt == "mat":
        write_mat(path, x, FS_HZ, {})
    elif fmt == "uff":
        axes = {"a1": "y", "a2": "y", "a3": "z", "a4": "z"}
        write_uff58(path, x, units, axes, FS_HZ, START, rid, "bench")
    else:  # pragma: no cover - programming error
        raise ValueError(fmt)


def run_block(rid: str, file: str, speed_rpm: float) -> str:
    return (
        f'[[runs]]\nid = "{rid}"\nfile = "{file}"\nkind = "spin"\nsystem = "seismic"\n'
        f'speed_rpm = {speed_rpm:g}\nplane = "yz"\nconfiguration = "flexible"\n'
        f"added_mass_kg = 0.0\nadded_mass_radius_m = 0.0\nrepeat = 1\nfs_hz = {FS_HZ:g}\n"
    )


def make_campaign(root: Path, fmt: str, runs: int, n: int) -> tuple[Path, list[Path]]:
    """``root/<fmt>/`` with the raw files and ``manifest.toml``."""
    d = root / fmt
    (d / "raw").mkdir(parents=True)
    ext = "tdms" if fmt == "long" else fmt
    files, blocks = [], []
    for i in range(runs):
        speed = 1200.0 + 240.0 * i
        rid = f"r{i:03d}"
        path = d / "raw" / f"{rid}.{ext}"
        write_file(ext, path, signals(n, speed, i), rid)
        files.append(path)
        blocks.append(run_block(rid, f"raw/{path.name}", speed))
    manifest = d / "manifest.toml"
    manifest.write_text(f'[campaign]\nname = "bench-{fmt}"\n\n{RIG}\n' + "\n".join(blocks))
    return manifest, files


#: Prefix run in every measured process: print its own peak RSS (VmHWM) at exit. ``ru_maxrss``
#: of a child would not do: it starts from this (big) benchmark process' RSS at fork.
_HWM = (
    "import atexit, sys\n"
    "def _hwm():\n"
    "    for line in open('/proc/self/status'):\n"
    "        if line.startswith('VmHWM:'):\n"
    "            sys.stderr.write('\\nVMHWM_KB ' + line.split()[1] + '\\n')\n"
    "atexit.register(_hwm)\n"
)
_MVTEST = _HWM + "import runpy\nrunpy.run_module('mvtest', run_name='__main__', alter_sys=True)\n"


#: Environment of every measured process, set by :func:`use_bytecode_cache`.
ENV: dict[str, str] | None = None


def use_bytecode_cache(root: Path) -> None:
    """Let the measured processes read compiled bytecode, as an installed mvtest does.

    With ``PYTHONDONTWRITEBYTECODE`` set (as in some CI and sandbox shells) nothing under
    ``src/`` is ever compiled to ``.pyc``: each ``mvtest`` process would compile every module it
    imports (~0.15 s) while numpy, h5py and the format libraries, installed with their bytecode,
    do not — an overhead of the benchmark's setup, not of mvtest. Bytecode goes to a cache
    under ``root`` (``PYTHONPYCACHEPREFIX``), never into the source tree; warmed up before any
    timing by :func:`warm_up`.
    """
    global ENV
    ENV = bytecode_env(root / "pycache")


def warm_up(root: Path, manifest: Path, files: list[Path], fmt: str) -> None:
    """One untimed run of each process of a case: compiles what it imports into the cache."""
    out = root / f"warm-bare-{fmt}"
    out.mkdir()
    timed([sys.executable, "-c", BASELINE, fmt, str(out), *map(str, files[:1])])
    timed([*mvtest_cmd(), "ingest", str(manifest), "--store", str(root / f"warm-{fmt}"), "-q"])
    shutil.rmtree(out)
    shutil.rmtree(root / f"warm-{fmt}")


#: CPU seconds (user + system) of the last :func:`timed` process: steadier than its wall time
#: on a loaded machine, where the wall time is mostly waiting for a core.
LAST_CPU = [0.0]


def timed(cmd: list[str], env: dict[str, str] | None = None) -> tuple[float, float, str]:
    """(wall s, peak RSS MB, stderr) of one process (in :data:`ENV` by default)."""
    env = ENV if env is None else env
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
    assert proc.stderr is not None
    err = proc.stderr.read().decode()
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    LAST_CPU[0] = usage.ru_utime + usage.ru_stime
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise RuntimeError(f"{cmd[:4]} failed ({proc.returncode}): {err[-2000:]}")
    hwm = re.findall(r"VMHWM_KB (\d+)", err)
    return wall, (int(hwm[-1]) if hwm else usage.ru_maxrss) / 1024.0, err


def mvtest_cmd() -> list[str]:
    """``python -m mvtest`` (the console command), reporting its peak RSS at exit."""
    return [sys.executable, "-c", _MVTEST]


def bench_case(root: Path, fmt: str, manifest: Path, files: list[Path], n: int, repeat: int):
    lib_fmt = "tdms" if fmt == "long" else fmt
    warm_up(root, manifest, files, lib_fmt)
    base_t, base_rss, ing_t, ing_rss, base_cpu, ing_cpu = [], [], [], [], [], []
    for k in range(repeat):
        out = root / f"bare-{fmt}-{k}"
        out.mkdir()
        w, r, _ = timed(
            [sys.executable, "-c", _HWM + BASELINE, lib_fmt, str(out), *map(str, files)]
        )
        base_t.append(w)
        base_rss.append(r)
        base_cpu.append(LAST_CPU[0])
        store = root / f"store-{fmt}-{k}"
        w, r, _ = timed([*mvtest_cmd(), "ingest", str(manifest), "--store", str(store), "-q"])
        ing_t.append(w)
        ing_rss.append(r)
        ing_cpu.append(LAST_CPU[0])
        shutil.rmtree(out)
        if k < repeat - 1:
            shutil.rmtree(store)
    # RSS of a process that imports what this ingest imports and does nothing: the excess over
    # it is what the data cost.
    idle = timed([sys.executable, "-c", _HWM + IDLE[lib_fmt]])[1]
    size = sum(p.stat().st_size for p in files) / 1e6
    calibrated = len(CHANNELS) * n * 8 / 1e6  # one run, float64
    tb, ti = min(base_t), min(ing_t)
    print(
        f"{fmt:5s} {len(files):3d} runs {size:8.1f} MB | bare {size / tb:7.1f} MB/s "
        f"{tb:6.2f} s | mvtest {size / ti:7.1f} MB/s {ti:6.2f} s | mvtest/bare {ti / tb:5.2f}x | "
        f"peak RSS bare {min(base_rss):4.0f} MB, mvtest {min(ing_rss):4.0f} MB, mvtest over idle "
        f"{min(ing_rss) - idle:4.0f} MB = {(min(ing_rss) - idle) / calibrated:4.2f}x one run's "
        f"calibrated {calibrated:.1f} MB | CPU s bare {min(base_cpu):.2f}, mvtest "
        f"{min(ing_cpu):.2f} = {min(ing_cpu) / min(base_cpu):.2f}x"
    )
    return ti / tb


def import_report(manifest: Path, root: Path) -> None:
    """Heavy modules (cumulative import µs) in a real ingest, and ``ingest --help``."""
    for label, args in (
        ("ingest --help", ["ingest", "--help"]),
        ("ingest (1st run)", ["ingest", str(manifest), "--store", str(root / "imp"), "-q"]),
        ("ingest (re-run)", ["ingest", str(manifest), "--store", str(root / "imp"), "-q"]),
    ):
        wall, _, err = timed([sys.executable, "-X", "importtime", "-m", "mvtest", *args])
        cum: dict[str, int] = {}
        total = 0
        for line in err.splitlines():
            m = re.match(r"import time:\s+\d+ \|\s+(\d+) \| (\s*)(\S+)", line)
            if not m:
                continue
            us, indent, mod = int(m.group(1)), len(m.group(2)), m.group(3)
            if indent == 0:
                total += us
            if mod in HEAVY:
                cum[mod] = max(cum.get(mod, 0), us)
        ranked = sorted(cum.items(), key=lambda kv: -kv[1])
        heavy = ", ".join(f"{k} {v / 1e3:.0f}" for k, v in ranked)
        print(f"  {label:17s} wall {wall:5.2f} s, imports {total / 1e3:5.0f} ms; heavy ms: {heavy}")
    bare, _, _ = timed([sys.executable, "-c", "import numpy, h5py, nptdms"])
    print(f"  bare `import numpy, h5py, nptdms` process: {bare:5.2f} s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=12, help="runs per format campaign")
    ap.add_argument("--seconds", type=float, default=20.0, help="record length per run, s")
    ap.add_argument("--long-s", type=float, default=600.0, help="length of the long run, s")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--formats", default="tdms,csv,uff,mat,long")
    args = ap.parse_args()
    root = Path(tempfile.mkdtemp(prefix="mvtest-bench-ingest-"))
    use_bytecode_cache(root)
    try:
        n = int(args.seconds * FS_HZ)
        print(
            f"{args.runs} runs x 4 channels x {n} samples ({args.seconds:g} s at 10 kHz) per "
            f"format; long run {args.long_s:g} s; best of {args.repeat}; "
            f"{os.cpu_count()} cores"
        )
        ratios = {}
        for fmt in args.formats.split(","):
            if fmt == "long":
                nl = int(args.long_s * FS_HZ)
                manifest, files = make_campaign(root, fmt, 1, nl)
                ratios[fmt] = bench_case(root, fmt, manifest, files, nl, args.repeat)
            else:
                manifest, files = make_campaign(root, fmt, args.runs, n)
                ratios[fmt] = bench_case(root, fmt, manifest, files, n, args.repeat)
        print("ratios: " + ", ".join(f"{k} {v:.2f}x" for k, v in ratios.items()))
        formats = ("tdms", "csv", "uff", "mat", "long")
        first = next(root / f for f in formats if (root / f).exists())
        print("imports:")
        import_report(first / "manifest.toml", root)
    finally:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
