"""The coupled matrices against the paper's energy expressions, differentiated numerically.

Independent reference: T (Eqs. 9 and 15, the imbalance-free part), U (Eq. 16) and the
dissipation function D (U with dashpots for springs) are written out here term by term, as
printed, and Lagrange's equations give M = ∂²T/∂q̇², G = N − Nᵀ with N = ∂²T/∂q̇∂q,
K = ∂²U/∂q², C = ∂²D/∂q̇². The functions are quadratic, so central differences are exact up to
rounding (steps of 1: no truncation error, and the constant ½IzΩ² term does not swamp the
quadratic ones): tolerance 1e-9 relative to the largest entry.
"""

from __future__ import annotations

import numpy as np
import pytest

from _wheels import wheel
from mvtest.model import COUPLED_DOF, coupled_matrices

P = wheel()
OMEGA = 420.0  # rad/s
INDEX = {name: i for i, name in enumerate(COUPLED_DOF)}


def _unpack(q):
    return {name: q[i] for name, i in INDEX.items()}


def kinetic(q, qd, p=P, omega=OMEGA):
    """Eq. 9 without imbalance (small angles) plus Eq. 15: the seismic mass."""
    s, v, c = _unpack(q), _unpack(qd), p.seismic
    wheel = 0.5 * (
        p.Mw * (v["x_w"] ** 2 + v["y_w"] ** 2 + v["z_w"] ** 2)
        + p.Ir * (v["theta_w"] ** 2 + v["phi_w"] ** 2)
        + p.Iz * omega**2
        - 2.0 * v["phi_w"] * omega * s["theta_w"] * p.Iz
    )
    seismic = 0.5 * (
        c.Mc * (v["x_c"] ** 2 + v["y_c"] ** 2 + v["z_c"] ** 2)
        + c.Icxx * v["theta_c"] ** 2
        + c.Icyy * v["phi_c"] ** 2
    )
    return wheel + seismic


def _springs(q, kt_x, kt_y, kr_x, kr_y, kz, p=P):
    """Eq. 16 with per-axis constants (x with φ: the xz plane; y with θ: the yz plane)."""
    s, d, ell = _unpack(q), p.d, p.seismic.l
    return 0.5 * (
        kz * (s["z_w"] - s["z_c"]) ** 2
        + kr_y * (s["theta_w"] - s["theta_c"]) ** 2
        + kt_y * ((s["y_w"] - s["y_c"]) + (d * s["theta_w"] + ell * s["theta_c"])) ** 2
        + kr_x * (s["phi_w"] - s["phi_c"]) ** 2
        + kt_x * ((s["x_w"] - s["x_c"]) - (d * s["phi_w"] + ell * s["phi_c"])) ** 2
    )


def potential(q, p=P):
    return _springs(q, p.kt_x, p.kt_y, p.kr_x, p.kr_y, p.kz)


def dissipation(qd, p=P):
    return _springs(qd, p.ct_x, p.ct_y, p.cr_x, p.cr_y, p.cz)


def _hessian(f, n, h=1.0):
    H = np.zeros((n, n))
    e = np.eye(n) * h
    for i in range(n):
        for j in range(n):
            H[i, j] = (f(e[i] + e[j]) - f(e[i] - e[j]) - f(-e[i] + e[j]) + f(-e[i] - e[j])) / (
                4 * h * h
            )
    return H


def _mixed(f, n, h=1.0):
    """N[i, j] = ∂²f/∂q̇_i ∂q_j of f(q, q̇)."""
    N = np.zeros((n, n))
    e = np.eye(n) * h
    z = np.zeros(n)
    for i in range(n):
        for j in range(n):
            N[i, j] = (
                f(z + e[j], z + e[i])
                - f(z - e[j], z + e[i])
                - f(z + e[j], z - e[i])
                + f(z - e[j], z - e[i])
            ) / (4 * h * h)
    return N


@pytest.fixture(scope="module")
def reference():
    n = len(COUPLED_DOF)
    z = np.zeros(n)
    M = _hessian(lambda v: kinetic(z, v), n)
    N = _mixed(kinetic, n)
    return {"M": M, "G": N - N.T, "K": _hessian(potential, n), "C": _hessian(dissipation, n)}


@pytest.mark.parametrize("name", ["M", "G", "K", "C"])
def test_coupled_matrices_are_the_lagrangian_of_eqs_9_15_16(reference, name):
    sm = coupled_matrices(P, OMEGA)
    assert sm.dof_names == COUPLED_DOF
    got, want = getattr(sm, name), reference[name]
    scale = np.abs(want).max()
    assert scale > 0
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9 * scale)
