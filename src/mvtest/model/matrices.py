"""Mass, damping, gyroscopic and stiffness matrices of the wheel models (Eqs. 5–17, derived).

Equation of motion: ``M q̈ + (C + G(Ω)) q̇ + K q = F``, with ``G(Ω) = Ω·G₁`` skew-symmetric.

Derivation (small displacements, rotation sequence φ about Y, then θ about x′, then spin ψ,
NOTES items 1–6):

* Kinetic energy of the flywheel (Eq. 5 linearised):
  ``T = ½[Mw(ẋ²+ẏ²+ż²) + Ir(θ̇²+φ̇²)] − Iz Ω φ̇ θ`` (+ const), so Lagrange's equations give
  ``Ir θ̈ + Iz Ω φ̇`` and ``Ir φ̈ − Iz Ω θ̇``: ``G[θ, φ] = +Iz Ω``, ``G[φ, θ] = −Iz Ω``.
* The suspension is five springs (and dashpots, through a Rayleigh dissipation function of the
  same form) acting on the relative motion of the wheel's support point, which lies ``d`` below
  the flywheel c.m., and the interface point, ``l`` above the seismic-mass c.m. C (Eq. 16). A
  point at height z moves by ``+zφ`` in x and ``−zθ`` in y, so the five spring elongations are::

      s_x = (x_w − d φ_w) − (x_c + l φ_c)        k = kt_x, c = ct_x
      s_y = (y_w + d θ_w) − (y_c − l θ_c)        k = kt_y, c = ct_y
      s_z =  z_w − z_c                           k = kz,   c = cz
      r_θ =  θ_w − θ_c                           k = kr_y, c = cr_y
      r_φ =  φ_w − φ_c                           k = kr_x, c = cr_x

  and ``K = Σ kᵢ bᵢ bᵢᵀ`` with ``bᵢ = ∂sᵢ/∂q`` (grounded: the seismic DOF are dropped).
  This reproduces Eq. 14's K (reordered) and Eq. 17's K_s with K_s(θc, θc) = kt l² + kr.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mvtest.errors import ConfigError
from mvtest.model.params import WheelParams

__all__ = [
    "GROUNDED_DOF",
    "COUPLED_DOF",
    "SystemMatrices",
    "grounded_matrices",
    "coupled_matrices",
    "system_matrices",
    "interface_operators",
]

#: Grounded DOF order q = (x_w, y_w, z_w, θ_w, φ_w) — m, m, m, rad, rad.
GROUNDED_DOF: tuple[str, ...] = ("x_w", "y_w", "z_w", "theta_w", "phi_w")
#: Coupled DOF order (Eq. 17) — wheel then seismic mass.
COUPLED_DOF: tuple[str, ...] = GROUNDED_DOF + ("x_c", "y_c", "z_c", "theta_c", "phi_c")


@dataclass(frozen=True)
class SystemMatrices:
    """The linear model ``M q̈ + (C + G) q̇ + K q = F`` at one spin speed.

    Attributes
    ----------
    M, C, G, K : numpy.ndarray
        (ndof, ndof) mass (kg, kg·m²), damping, gyroscopic (at ``speed_rad_s``) and stiffness
        matrices, SI, in the order of ``dof_names``.
    dof_names : tuple of str
        DOF names (``GROUNDED_DOF`` or ``COUPLED_DOF``).
    speed_rad_s : float
        Spin speed Ω at which ``G`` was formed, rad/s.
    """

    M: np.ndarray
    C: np.ndarray
    G: np.ndarray
    K: np.ndarray
    dof_names: tuple[str, ...]
    speed_rad_s: float = 0.0


def _check_system(p: WheelParams, system: str) -> None:
    if system not in ("grounded", "coupled"):
        raise ConfigError(f"system must be 'grounded' or 'coupled', got {system!r}")
    if system == "coupled" and p.seismic is None:
        raise ConfigError(
            f"wheel {p.name or '<params>'}: the coupled model needs a [seismic] table "
            "(Mc, Icxx, Icyy, l)"
        )


def interface_operators(p: WheelParams, system: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Spring-elongation operator and the element stiffness/damping values.

    Returns
    -------
    B : numpy.ndarray
        (5, ndof): rows give ``(s_x, s_y, s_z, r_θ, r_φ) = B q`` (m, m, m, rad, rad).
    k, c : numpy.ndarray
        (5,) stiffness (N/m, N·m/rad) and damping of those elements.

    Notes
    -----
    The load the wheel assembly applies on the ground / seismic mass at the interface is
    ``(Fx, Fy, Fz, Mx, My) = (k + iΩc)·B q`` for a harmonic ``q``; the moments are about the
    interface point (the translational springs act through it).
    """
    _check_system(p, system)
    n = 5 if system == "grounded" else 10
    B = np.zeros((5, n))
    # wheel side: support point d below the flywheel c.m.
    B[0, 0], B[0, 4] = 1.0, -p.d
    B[1, 1], B[1, 3] = 1.0, p.d
    B[2, 2] = 1.0
    B[3, 3] = 1.0
    B[4, 4] = 1.0
    if system == "coupled":
        assert p.seismic is not None
        lc = p.seismic.l
        # seismic side: interface point l above C, entering with a minus sign
        B[0, 5], B[0, 9] = -1.0, -lc
        B[1, 6], B[1, 8] = -1.0, lc
        B[2, 7] = -1.0
        B[3, 8] = -1.0
        B[4, 9] = -1.0
    k = np.array([p.kt_x, p.kt_y, p.kz, p.kr_y, p.kr_x])
    c = np.array([p.ct_x, p.ct_y, p.cz, p.cr_y, p.cr_x])
    return B, k, c


def _mass(p: WheelParams, system: str) -> np.ndarray:
    diag = [p.Mw, p.Mw, p.Mw, p.Ir, p.Ir]
    if system == "coupled":
        assert p.seismic is not None
        s = p.seismic
        diag += [s.Mc, s.Mc, s.Mc, s.Icxx, s.Icyy]
    return np.diag(np.asarray(diag, dtype=float))


def _gyro_unit(p: WheelParams, system: str) -> np.ndarray:
    """G per unit spin speed (kg·m²): only the flywheel's θ_w, φ_w carry angular momentum."""
    n = 5 if system == "grounded" else 10
    G1 = np.zeros((n, n))
    G1[3, 4] = p.Iz
    G1[4, 3] = -p.Iz
    return G1


def system_parts(p: WheelParams, system: str) -> tuple[np.ndarray, ...]:
    """``(M, C, G1, K)`` with ``G = Ω·G1`` — the speed-independent parts, for vectorised use."""
    B, k, c = interface_operators(p, system)
    K = (B.T * k) @ B
    C = (B.T * c) @ B
    return _mass(p, system), C, _gyro_unit(p, system), K


def system_matrices(p: WheelParams, speed_rad_s: float, system: str) -> SystemMatrices:
    """Matrices of the ``system`` ('grounded' | 'coupled') at spin speed Ω (rad/s)."""
    M, C, G1, K = system_parts(p, system)
    names = GROUNDED_DOF if system == "grounded" else COUPLED_DOF
    omega = float(speed_rad_s)
    return SystemMatrices(M=M, C=C, G=omega * G1, K=K, dof_names=names, speed_rad_s=omega)


def grounded_matrices(p: WheelParams, speed_rad_s: float) -> SystemMatrices:
    """Grounded wheel, 5 DOF (Eq. 14 reordered to q = (x_w, y_w, z_w, θ_w, φ_w)).

    Parameters
    ----------
    p : WheelParams
        Wheel parameters (SI).
    speed_rad_s : float
        Spin speed Ω, rad/s (positive about +z); G is formed at this speed.
    """
    return system_matrices(p, speed_rad_s, "grounded")


def coupled_matrices(p: WheelParams, speed_rad_s: float) -> SystemMatrices:
    """Wheel on the free–free seismic mass, 10 DOF (Eq. 17's order).

    Raises
    ------
    ConfigError
        If ``p`` has no seismic mass.
    """
    return system_matrices(p, speed_rad_s, "coupled")
