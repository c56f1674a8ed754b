"""Campbell-diagram speed: mvtest.model.campbell vs a bare numpy loop over the same matrices.

Run by hand:  .venv/bin/python benchmarks/bench_campbell.py [n_speeds]
Prints the wall time, the per-speed cost and the ratio to a plain Python loop of
numpy.linalg.eig over the same (2N×2N) state matrices (the unavoidable core of the work).
"""

from __future__ import annotations

import pathlib
import sys
import time

import numpy as np

from mvtest.model import campbell, load_wheel_config
from mvtest.model.matrices import system_parts
from mvtest.units import rpm_to_rad_s

CONFIG = pathlib.Path(__file__).resolve().parents[1] / "configs" / "paper-wheel.toml"


def state_matrices(p, speeds_rpm, system):
    M, C, G1, K = system_parts(p, system)
    N = M.shape[0]
    minv = 1.0 / np.diag(M)
    om = rpm_to_rad_s(speeds_rpm)
    A = np.zeros((om.size, 2 * N, 2 * N))
    A[:, :N, N:] = np.eye(N)
    A[:, N:, :N] = -minv[:, None] * K
    A[:, N:, N:] = -minv[None, :, None] * (C[None] + om[:, None, None] * G1[None])
    return A


def best_of(fn, repeat=3):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def main(n: int = 2000) -> None:
    p = load_wheel_config(CONFIG)
    speeds = np.linspace(0.0, 10000.0, n)
    for system in ("grounded", "coupled"):
        A = state_matrices(p, speeds, system)
        t_model = best_of(lambda system=system: campbell(p, speeds, system))
        t_loop = best_of(lambda A=A: [np.linalg.eig(a) for a in A])
        t_batch = best_of(lambda A=A: np.linalg.eig(A))
        print(
            f"{system:9s} {n} speeds: campbell {t_model * 1e3:7.1f} ms "
            f"({t_model / n * 1e6:6.1f} us/speed, {n / t_model:8.0f} speeds/s) | "
            f"numpy loop of eig {t_loop * 1e3:7.1f} ms | batched eig {t_batch * 1e3:7.1f} ms | "
            f"campbell / loop = {t_model / t_loop:.2f}"
        )


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 2000)
