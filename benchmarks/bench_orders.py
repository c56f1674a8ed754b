"""Computed order tracking of a long sweep record: mvtest beside a bare baseline, whole processes.

Run by hand (not by pytest)::

    PYTHONPATH=src .venv/bin/python benchmarks/bench_orders.py [--seconds 600] [--repeat 3]

It writes, in a temporary directory, one coast-down record (``--seconds`` s at 10 kHz: four
channels carrying orders 1-5 of known amplitudes plus noise, and a once-per-rev tacho;
7000 → 600 rpm) as a raw channel-major float64 file, then times, alternately and best of
``--repeat``, two processes that each read it in chunks (``--chunk`` samples: memory flat):

* the **bare baseline** (imports only numpy): tacho rising edges by linear interpolation at
  the 50 % level, the spin angle at every sample by ``numpy.interp`` between pulses, each
  channel resampled at 64 points per revolution by ``numpy.interp``, blocks of 8 revolutions
  Hann-windowed and ``numpy.fft.rfft``-transformed, the orders' amplitude and phase kept;
* **mvtest**: :func:`mvtest.dsp.orders.speed_from_tacho` (smoothed profile, uncertainty) then
  :func:`mvtest.dsp.orders.computed_order_tracking` (the same resampling and FFTs, plus the
  interpolation-loss correction and the rpm–order map).

Printed: each process' wall time (start-up and imports included) and peak RSS (VmHWM), the
ratio mvtest / baseline (issue 12 target ≤ 1.5×), the record's size in memory (what a
non-chunked process would hold), and how far the two processes' 1× amplitudes differ.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _bytecode import use_bytecode_cache

FS_HZ = 10_000.0
N_CH = 4
ORDERS = (0.5, 1.0, 2.0, 3.0, 4.0, 5.0)
F_START, F_END = 7000.0 / 60.0, 600.0 / 60.0
REVS, PER_REV = 8, 64

_HWM = (
    "import atexit, sys\n"
    "def _hwm():\n"
    "    for line in open('/proc/self/status'):\n"
    "        if line.startswith('VmHWM:'):\n"
    "            sys.stderr.write('\\nVMHWM_KB ' + line.split()[1] + '\\n')\n"
    "atexit.register(_hwm)\n"
)


class Raw:
    """A channel-major float64 file read by slices (``x[..., a:b]`` or ``x[a:b]``)."""

    def __init__(self, path: str, n: int, rows: tuple[int, ...]):
        self.path, self.n, self.rows = path, n, rows
        self.shape = (len(rows), n) if len(rows) > 1 else (n,)
        self.ndim = len(self.shape)

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, key):
        sl = key[-1] if isinstance(key, tuple) else key
        a, b, _ = sl.indices(self.n)
        out = np.empty((len(self.rows), max(b - a, 0)))
        with open(self.path, "rb") as f:
            for i, r in enumerate(self.rows):
                f.seek((r * self.n + a) * 8)
                out[i] = np.fromfile(f, dtype=np.float64, count=b - a)
        return out if self.ndim == 2 else out[0]


def _phase_law(t: np.ndarray, duration: float):
    al = (F_END - F_START) / duration
    return 2 * np.pi * (F_START * t + 0.5 * al * t * t), F_START + al * t


def write_record(path: Path, seconds: float, chunk: int) -> int:
    """Four channels + tacho, channel-major, written chunk by chunk (flat memory here too)."""
    n = int(seconds * FS_HZ)
    rng = np.random.default_rng(12)
    amps = [[1.0, 0.5, 0.2, 0.1, 0.05, 0.02][::-1] for _ in range(N_CH)]
    with open(path, "wb") as f:
        f.truncate(n * (N_CH + 1) * 8)
        for a in range(0, n, chunk):
            t = np.arange(a, min(n, a + chunk)) / FS_HZ
            th, _ = _phase_law(t, seconds)
            for c in range(N_CH):
                x = 0.01 * rng.standard_normal(t.size)
                for o, amp in zip(ORDERS, amps[c], strict=True):
                    x += amp * np.cos(o * th + 0.3 * c + o)
                f.seek((c * n + a) * 8)
                x.tofile(f)
            frac = np.mod(th / (2 * np.pi) + 0.5, 1.0) - 0.5
            ramp = np.clip(frac / (4 * F_START / FS_HZ) + 0.5, 0.0, 1.0)
            f.seek((N_CH * n + a) * 8)
            np.where(frac < 0.3, 5.0 * ramp, 0.0).tofile(f)
    return n


def child_baseline(path: str, n: int, chunk: int, out: str) -> None:
    """The bare baseline: numpy only (see the module docstring)."""
    tacho = Raw(path, n, (N_CH,))
    times, prev = [], None
    for a in range(0, n, chunk):
        y = tacho[a : a + chunk]
        x = y if prev is None else np.concatenate([[prev], y])
        base = a - (0 if prev is None else 1)
        i = np.flatnonzero((x[:-1] < 2.5) & (x[1:] >= 2.5)) + 1
        times.append((base + i - 1 + (2.5 - x[i - 1]) / (x[i] - x[i - 1])) / FS_HZ)
        prev = float(y[-1])
    edges = np.concatenate(times)
    angles = 2 * np.pi * np.arange(edges.size)
    data = Raw(path, n, tuple(range(N_CH)))
    N = REVS * PER_REV
    win = 0.5 - 0.5 * np.cos(2 * np.pi * np.arange(N) / N)
    kb = np.rint(np.array(ORDERS) * REVS).astype(int)
    amps, next_rev, a = [], 0, 0
    while a < n - 1:
        b = min(n, a + chunk)
        t = np.arange(a, b) / FS_HZ
        theta = np.interp(t, edges, angles)
        nb = int((theta[-1] / (2 * np.pi) - next_rev) // REVS)
        if nb > 0:
            grid = 2 * np.pi * (next_rev + np.arange(nb * N) / PER_REV)
            blk = data[..., a:b]
            ang = np.stack([np.interp(grid, theta, blk[c]) for c in range(N_CH)])
            spec = np.fft.rfft(ang.reshape(N_CH, nb, N) * win, axis=-1)[:, :, kb]
            amps.append(np.abs(spec) * 2 / win.sum())
            next_rev += nb * REVS
        if b >= n:
            break
        a = max(a + 1, int(np.searchsorted(theta, 2 * np.pi * next_rev, side="right")) - 2 + a)
    np.save(out, np.concatenate(amps, axis=1)[:, :, 1])


def child_mvtest(path: str, n: int, chunk: int, out: str) -> None:
    from mvtest.dsp import orders as O

    # the tacho's levels are known (0-5 V), as the baseline's are: no first pass for them
    prof = O.speed_from_tacho(Raw(path, n, (N_CH,)), FS_HZ, threshold=2.5, chunk_samples=chunk)
    tr = O.computed_order_tracking(
        Raw(path, n, tuple(range(N_CH))),
        FS_HZ,
        prof,
        ORDERS,
        revs_per_block=REVS,
        samples_per_rev=PER_REV,
        chunk_samples=chunk,
    )
    np.save(out, tr.amplitude[:, 1, :])


def timed(cmd: list[str]) -> tuple[float, float]:
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    assert proc.stderr is not None
    err = proc.stderr.read().decode()
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    if os.waitstatus_to_exitcode(status) != 0:
        raise RuntimeError(f"{cmd[-5:]} failed: {err[-2000:]}")
    hwm = re.findall(r"VMHWM_KB (\d+)", err)
    return wall, (int(hwm[-1]) if hwm else usage.ru_maxrss) / 1024.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=600.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--chunk", type=int, default=1 << 19)
    ap.add_argument("--child", choices=("baseline", "mvtest"))
    ap.add_argument("--path")
    ap.add_argument("--n", type=int)
    ap.add_argument("--out")
    args = ap.parse_args()
    if args.child:
        run = child_baseline if args.child == "baseline" else child_mvtest
        run(args.path, args.n, args.chunk, args.out)
        return
    with tempfile.TemporaryDirectory() as d:
        use_bytecode_cache(Path(d) / "pycache", Path(__file__).resolve().parents[1] / "src")
        path = Path(d) / "sweep.f64"
        n = write_record(path, args.seconds, args.chunk)
        best = {"baseline": (math.inf, 0.0), "mvtest": (math.inf, 0.0)}
        for _ in range(args.repeat):
            for who in ("baseline", "mvtest"):
                cmd = [
                    sys.executable,
                    "-c",
                    _HWM + f"import runpy, sys; sys.argv = {[__file__]!r} + sys.argv[1:]\n"
                    f"runpy.run_path({__file__!r}, run_name='__main__')",
                    "--child", who, "--path", str(path), "--n", str(n),
                    "--chunk", str(args.chunk), "--out", str(Path(d) / f"{who}.npy"),
                ]  # fmt: skip
                wall, rss = timed(cmd)
                if wall < best[who][0]:
                    best[who] = (wall, rss)
        a_b = np.load(Path(d) / "baseline.npy")
        a_m = np.load(Path(d) / "mvtest.npy")
    record_mb = n * N_CH * 8 / 2**20
    print(f"record: {args.seconds:g} s, {FS_HZ:g} Hz, {N_CH} channels ({record_mb:.0f} MB)")
    for who, (wall, rss) in best.items():
        print(f"  {who:8s}: {wall:7.2f} s   peak RSS {rss:7.1f} MB")
    ratio = best["mvtest"][0] / best["baseline"][0]
    print(f"  ratio mvtest / baseline: {ratio:.2f}x (target <= 1.5x)")
    m = min(a_b.shape[1], a_m.shape[1])
    lo = m // 10  # both track the same blocks; compare the middle 80 %
    diff = np.max(np.abs(a_m[:, lo : m - lo] / a_b[:, lo : m - lo] - 1))
    print(f"  1x amplitude, mvtest vs baseline: max relative difference {diff:.2e}")


if __name__ == "__main__":
    main()
