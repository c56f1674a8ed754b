"""Benchmark `mvtest model campbell` as a whole process against a bare numpy eig loop.

Run by hand:  .venv/bin/python benchmarks/bench_campbell.py [--speeds N] [--repeat R]

Everything is timed as a separate process (interpreter start, imports, work, CSV), best of R,
the two sides interleaved so that load on the machine hits both alike:

* baseline: ``python -c BASELINE`` importing only numpy (and tomllib, stdlib): reads the same
  TOML, builds the coupled M, C, G1, K inline with numpy (the spring-elongation form of
  mvtest.model.matrices), loops ``numpy.linalg.eig`` over the 2N×2N state matrix at each speed
  and writes the frequencies (Im λ / 2π, Im λ ≥ 0) to a CSV with ``numpy.savetxt``. It imports
  nothing of mvtest.
* mvtest: ``python -m mvtest model campbell CONFIG --coupled --speeds 0:10000:STEP --out DIR -q``
  (tracked, named modes, critical speeds, the two CSVs; no plot), and the same with ``--plot``.
* startup: ``mvtest model summary CONFIG --json`` and ``mvtest --help`` against
  ``python -c "import numpy"`` and ``python -c pass``.

Prints the wall times, the throughput (speeds/s) and the ratios, all from the same run.
Target (issue 9): campbell (no plot) / baseline ≤ 1.3 at 2,001 speeds.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _bytecode import use_bytecode_cache

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "paper-wheel.toml"

# The bare baseline: numpy only, the coupled matrices written out inline (DOF order
# x_w, y_w, z_w, θ_w, φ_w, x_c, y_c, z_c, θ_c, φ_c; springs s_x, s_y, s_z, r_θ, r_φ).
BASELINE = r"""
import sys, tomllib
import numpy as np
cfg_path, n, out = sys.argv[1], int(sys.argv[2]), sys.argv[3]
with open(cfg_path, "rb") as fh:
    cfg = tomllib.load(fh)
fw, su, se = cfg["flywheel"], cfg["suspension"], cfg["seismic"]
d, lc = fw["d"], se["l"]
B = np.zeros((5, 10))
B[0, 0], B[0, 4], B[0, 5], B[0, 9] = 1.0, -d, -1.0, -lc
B[1, 1], B[1, 3], B[1, 6], B[1, 8] = 1.0, d, -1.0, lc
B[2, 2], B[2, 7] = 1.0, -1.0
B[3, 3], B[3, 8] = 1.0, -1.0
B[4, 4], B[4, 9] = 1.0, -1.0
k = np.array([su["kt"], su["kt"], su["kz"], su["kr"], su["kr"]])
c = np.array([su["ct"], su["ct"], su["cz"], su["cr"], su["cr"]])
K = (B.T * k) @ B
C = (B.T * c) @ B
m = np.array([fw["Mw"]] * 3 + [fw["Ir"]] * 2 + [se["Mc"]] * 3 + [se["Icxx"], se["Icyy"]])
G1 = np.zeros((10, 10))
G1[3, 4], G1[4, 3] = fw["Iz"], -fw["Iz"]
speeds = np.linspace(0.0, 10000.0, n)
omega = speeds * (2 * np.pi / 60)
A = np.zeros((20, 20))
A[:10, 10:] = np.eye(10)
A[10:, :10] = -K / m[:, None]
freq = np.empty((n, 10))
for i, w in enumerate(omega):
    A[10:, 10:] = -(C + w * G1) / m[:, None]
    lam = np.linalg.eig(A)[0]
    freq[i] = np.sort(lam.imag)[10:] / (2 * np.pi)
np.savetxt(out, np.column_stack([speeds, freq]), delimiter=",", fmt="%.6g",
           header="speed_rpm," + ",".join(f"f{j}_hz" for j in range(10)), comments="")
"""


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _run(cmd: list[str]) -> tuple[float, float]:
    """(wall, CPU) seconds of one process; CPU (user + system) is what load does not inflate."""
    c, t = _cpu(), time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, env=os.environ.copy())
    return time.perf_counter() - t, _cpu() - c


def _best(cmds: dict[str, list[str]], repeat: int) -> dict[str, tuple[float, float]]:
    """Best-of-``repeat`` (wall, CPU) per command, the commands interleaved in each round."""
    best = {k: (float("inf"), float("inf")) for k in cmds}
    for cmd in cmds.values():  # one warm-up round (page cache, .pyc)
        _run(cmd)
    for _ in range(repeat):
        for k, cmd in cmds.items():
            wall, cpu = _run(cmd)
            best[k] = (min(best[k][0], wall), min(best[k][1], cpu))
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speeds", type=int, default=2001, help="number of speeds over 0-10000 rpm")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    n = args.speeds
    step = 10000.0 / (n - 1)
    py = sys.executable
    with tempfile.TemporaryDirectory() as tmp:
        use_bytecode_cache(Path(tmp) / "pycache", ROOT / "src")
        mv = [py, "-m", "mvtest"]
        camp = [*mv, "model", "campbell", str(CONFIG), "--coupled", "-q"]
        camp += ["--speeds", f"0:10000:{step:.10g}"]
        cmds = {
            "baseline": [py, "-c", BASELINE, str(CONFIG), str(n), f"{tmp}/base.csv"],
            "campbell": [*camp, "--out", f"{tmp}/a"],
            "campbell --plot": [*camp, "--out", f"{tmp}/b", "--plot"],
            "python -c pass": [py, "-c", "pass"],
            "import numpy": [py, "-c", "import numpy"],
            "model summary --json": [*mv, "model", "summary", str(CONFIG), "--json"],
            "mvtest --help": [*mv, "--help"],
        }
        try:
            t = _best(cmds, args.repeat)
        except subprocess.CalledProcessError:
            # an mvtest without --plot (before issue 9) always draws: time it without the flag
            cmds["campbell --plot"] = cmds["campbell"]
            t = _best(cmds, args.repeat)
    base = t["baseline"]
    print(f"{n} coupled speeds, best of {args.repeat} whole processes ({py})")
    print(f"  {'':22s} {'wall':>8s} {'CPU':>8s}  {'speeds/s':>8s}  ratio to baseline wall, CPU")
    for k in ("baseline", "campbell", "campbell --plot"):
        wall, cpu = t[k]
        print(
            f"  {k:22s} {wall * 1e3:6.0f} ms {cpu * 1e3:5.0f} ms  {n / wall:8.0f}  "
            f"{wall / base[0]:5.2f}, {cpu / base[1]:5.2f}"
        )
    print("startup                   wall      CPU   ratio to `import numpy` wall, CPU")
    num = t["import numpy"]
    for k in ("python -c pass", "import numpy", "model summary --json", "mvtest --help"):
        wall, cpu = t[k]
        print(
            f"  {k:22s} {wall * 1e3:6.0f} ms {cpu * 1e3:5.0f} ms  "
            f"{wall / num[0]:5.2f}, {cpu / num[1]:5.2f}"
        )
    ratio = t["campbell"][0] / base[0]
    verdict = "OK" if ratio <= 1.3 else "OVER"
    print(f"campbell / bare eig loop = {ratio:.2f} wall (target <= 1.3): {verdict}")


if __name__ == "__main__":
    main()
