"""System matrices: structure, the paper's printed matrices (misprints fixed), invariants."""

from __future__ import annotations

import numpy as np
import pytest

from _wheels import wheel
from mvtest.errors import ConfigError
from mvtest.model import (
    COUPLED_DOF,
    GROUNDED_DOF,
    coupled_matrices,
    grounded_matrices,
)


def test_grounded_matches_eq14_reordered():
    """Eq. 14 (printed order x, φ, y, θ, z; its K and C are right) against our q order."""
    p = wheel()
    om = 321.0
    m = grounded_matrices(p, om)
    assert m.dof_names == GROUNDED_DOF
    d = p.d
    # Eq. 14 written out in its own DOF order (x, φ, y, θ, z), per-axis values
    K14 = np.array(
        [
            [p.kt_x, -p.kt_x * d, 0, 0, 0],
            [-p.kt_x * d, p.kr_x + p.kt_x * d**2, 0, 0, 0],
            [0, 0, p.kt_y, p.kt_y * d, 0],
            [0, 0, p.kt_y * d, p.kr_y + p.kt_y * d**2, 0],
            [0, 0, 0, 0, p.kz],
        ]
    )
    G14 = np.zeros((5, 5))
    G14[1, 3], G14[3, 1] = -om * p.Iz, om * p.Iz
    M14 = np.diag([p.Mw, p.Ir, p.Mw, p.Ir, p.Mw])
    perm = [0, 2, 4, 3, 1]  # our (x, y, z, θ, φ) in Eq. 14's order
    P = np.eye(5)[perm]
    np.testing.assert_allclose(m.K, P @ K14 @ P.T, rtol=1e-14, atol=0)
    np.testing.assert_allclose(m.G, P @ G14 @ P.T, rtol=1e-14, atol=0)
    np.testing.assert_allclose(m.M, P @ M14 @ P.T, rtol=1e-14, atol=0)


def test_coupled_k_matches_eq17_with_misprint_fixed():
    p = wheel(kt_x=3.0e4, kt_y=3.0e4, kr_x=100.0, kr_y=100.0)
    kt, kr, kz, d, l = p.kt, p.kr, p.kz, p.d, p.seismic.l  # noqa: E741
    # Eq. 17's K_s as printed, with K_s(θc, θc) = kt l² + kr (NOTES item 6)
    Ks = np.array(
        [
            [kt, 0, 0, 0, -d * kt, -kt, 0, 0, 0, -l * kt],
            [0, kt, 0, d * kt, 0, 0, -kt, 0, l * kt, 0],
            [0, 0, kz, 0, 0, 0, 0, -kz, 0, 0],
            [0, d * kt, 0, d**2 * kt + kr, 0, 0, -d * kt, 0, l * d * kt - kr, 0],
            [-d * kt, 0, 0, 0, d**2 * kt + kr, d * kt, 0, 0, 0, d * l * kt - kr],
            [-kt, 0, 0, 0, d * kt, kt, 0, 0, 0, l * kt],
            [0, -kt, 0, -d * kt, 0, 0, kt, 0, -l * kt, 0],
            [0, 0, -kz, 0, 0, 0, 0, kz, 0, 0],
            [0, l * kt, 0, l * d * kt - kr, 0, 0, -l * kt, 0, l**2 * kt + kr, 0],
            [-l * kt, 0, 0, 0, l * d * kt - kr, l * kt, 0, 0, 0, l**2 * kt + kr],
        ]
    )
    m = coupled_matrices(p, 0.0)
    assert m.dof_names == COUPLED_DOF
    np.testing.assert_allclose(m.K, Ks, rtol=1e-14, atol=1e-12)


@pytest.mark.parametrize("maker", [grounded_matrices, coupled_matrices])
def test_symmetry_skewness_and_speed_proportional_gyroscopics(maker):
    p = wheel()
    a, b = maker(p, 100.0), maker(p, 250.0)
    for A in (a.M, a.C, a.K):
        np.testing.assert_array_equal(A, A.T)  # exact: built as B^T diag(k) B
    np.testing.assert_array_equal(a.G, -a.G.T)
    np.testing.assert_allclose(b.G, 2.5 * a.G, rtol=1e-15)
    np.testing.assert_array_equal(maker(p, 0.0).G, 0.0)
    # positive semi-definite stiffness; grounded: definite
    ev = np.linalg.eigvalsh(a.K)
    assert ev.min() > -1e-9 * ev.max()
    assert (ev.min() > 0) == (maker is grounded_matrices)


def test_coupled_stiffness_has_five_rigid_body_modes():
    """Free–free: K annihilates the 5 rigid motions of the whole system (conservation)."""
    p = wheel()
    K = coupled_matrices(p, 0.0).K
    d, l = p.d, p.seismic.l  # noqa: E741
    h = d + l  # flywheel c.m. height above C
    rigid = np.array(
        [
            [1, 0, 0, 0, 0, 1, 0, 0, 0, 0],  # x translation
            [0, 1, 0, 0, 0, 0, 1, 0, 0, 0],  # y
            [0, 0, 1, 0, 0, 0, 0, 1, 0, 0],  # z
            [0, -h, 0, 1, 0, 0, 0, 0, 1, 0],  # rotation θ about C: wheel moves -hθ in y
            [h, 0, 0, 0, 1, 0, 0, 0, 0, 1],  # rotation φ about C: wheel moves +hφ in x
        ],
        dtype=float,
    )
    np.testing.assert_allclose(K @ rigid.T, 0.0, atol=1e-9 * np.abs(K).max())
    assert np.linalg.matrix_rank(K, tol=1e-9 * np.abs(K).max()) == 5


def test_coupled_without_seismic_mass_is_an_error():
    with pytest.raises(ConfigError, match=r"coupled model needs a \[seismic\] table"):
        coupled_matrices(wheel(seismic=None, name="bare"), 10.0)
