"""Rigid-body prediction of the four seismic-mass accelerometers for a point mass (Eqs. 21–26).

Done as NOTES item 14 says the paper should have: the whole suspended system (wheel + seismic
mass) is one rigid, non-spinning body of mass Ms and inertia Isxx, Isyy about its c.m., carrying
a rotor of angular momentum h = Iz·Ω along +z. A point mass me at radius re on the flywheel,
at spin angle 0 at t = 0 and ``height`` above the system c.m., spins with it; its centrifugal
force acts on the rest of the system:

    F = me·re·Ω²·(−sin Ωt, cos Ωt, 0)      → A_Fx = i·me·re·Ω², A_Fy = me·re·Ω²
    M = (−height·F_y, +height·F_x)          (moment about the system c.m.)

Newton: a = F/Ms (the translational mass term is the whole system; me ≪ Ms). Euler for a
non-spinning body carrying the rotor (linear):

    M_x = Isxx·ω̇_x + h·ω_y,     M_y = Isyy·ω̇_y − h·ω_x

Rig geometry (the manifest's [rig.seismic]): a1 lateral (y) at d1 BELOW the system c.m., a2
lateral at d2 ABOVE it, a3/a4 axial (z) at y = +d3 / −d3. A point at height z has lateral
acceleration ÿ − z·θ̈; an axial sensor at offset y has z̈ + y·θ̈ (θ about x). Centripetal terms
of the slow body rotation are second order and dropped (as Eq. 27 does).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mvtest.errors import ConfigError
from mvtest.units import rpm_to_rad_s

__all__ = ["RigidSeismicRig", "accelerometer_prediction"]


@dataclass(frozen=True)
class RigidSeismicRig:
    """The suspended seismic-mass system as one rigid body, SI.

    Attributes
    ----------
    Ms : float
        Mass of wheel + seismic mass, kg.
    Isxx, Isyy, Iszz : float
        Inertia about the system c.m., kg·m² (Iszz is not needed by the linear model).
    d1, d2, d3 : float
        a1 lies d1 below, a2 d2 above the system c.m. (m); a3/a4 at y = ±d3 (m).
    """

    Ms: float
    Isxx: float
    Isyy: float
    Iszz: float
    d1: float
    d2: float
    d3: float

    def __post_init__(self) -> None:
        for k in ("Ms", "Isxx", "Isyy"):
            v = getattr(self, k)
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"rig: {k} must be > 0, got {v!r}")


def accelerometer_prediction(
    rig: RigidSeismicRig, me_kg: float, radius_m: float, height_m: float, speeds_rpm, Iz: float
) -> np.ndarray:
    """1× complex accelerations of a1..a4 (m/s²) for a spinning point mass, rigid system.

    Parameters
    ----------
    rig : RigidSeismicRig
        Whole-system mass, inertia and accelerometer positions.
    me_kg, radius_m : float
        The point mass (kg) and its radius on the flywheel (m).
    height_m : float
        Height of the point mass (flywheel mid-plane) above the system c.m., m.
    speeds_rpm : array_like
        Spin speeds, rpm.
    Iz : float
        Polar inertia of the rotor, kg·m² (its momentum Iz·Ω couples the two tilts).

    Returns
    -------
    numpy.ndarray
        (n, 4) complex amplitudes A of a1, a2, a3, a4: signal = Re(A·e^{iΩt}).
    """
    if me_kg < 0 or radius_m < 0 or Iz < 0:
        raise ConfigError("me_kg, radius_m and Iz must be >= 0")
    om = rpm_to_rad_s(np.atleast_1d(np.asarray(speeds_rpm, dtype=float)))
    u = me_kg * radius_m
    fx, fy = 1j * u * om**2, u * om**2
    mx, my = -height_m * fy, height_m * fx
    h = Iz * om
    # [iΩ Isxx, h; −h, iΩ Isyy] (ωx, ωy) = (Mx, My)
    a11, a12, a21, a22 = 1j * om * rig.Isxx, h, -h, 1j * om * rig.Isyy
    det = a11 * a22 - a12 * a21
    with np.errstate(invalid="ignore", divide="ignore"):
        wx = np.where(om > 0, (mx * a22 - a12 * my) / det, 0.0)
    alpha_x = 1j * om * wx  # θ̈
    ay = fy / rig.Ms
    out = np.empty((om.size, 4), dtype=complex)
    out[:, 0] = ay + rig.d1 * alpha_x  # z = −d1
    out[:, 1] = ay - rig.d2 * alpha_x  # z = +d2
    out[:, 2] = rig.d3 * alpha_x  # y = +d3
    out[:, 3] = -rig.d3 * alpha_x  # y = −d3
    return out
