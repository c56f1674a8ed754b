"""Imbalance response: closed-form limits and the balance laws of each body."""

from __future__ import annotations

import numpy as np
import pytest

from _wheels import IMBALANCE
from _wheels import wheel as _wheel
from mvtest.errors import ConfigError
from mvtest.model import WheelParams, imbalance_response
from mvtest.units import rpm_to_rad_s


def wheel(**kw) -> WheelParams:
    return _wheel(**{**IMBALANCE, **kw})


def test_static_force_grows_as_omega_squared_well_below_resonance():
    p = wheel(md=0.0)
    # 20 rpm is 1/80 of the lowest mode (~27 Hz): quasi-static, error ~ (Ω/ω1)² ≈ 2e-4
    r = imbalance_response(p, [20.0, 40.0], "grounded", "static")
    om = rpm_to_rad_s(np.array([20.0, 40.0]))
    u = p.static_unbalance
    np.testing.assert_allclose(r.interface_force[:, 0], 1j * u * om**2, rtol=2e-3)
    np.testing.assert_allclose(r.interface_force[:, 1], u * om**2, rtol=2e-3)
    assert abs(r.interface_force[1, 1]) / abs(r.interface_force[0, 1]) == pytest.approx(4, rel=2e-3)


def test_self_centring_well_above_resonance():
    """Far above every mode the flywheel spins about its c.m.: Mw·x_w = −(imbalance offset)."""
    p = wheel(md=0.0, ct_x=0.0, ct_y=0.0, cr_x=0.0, cr_y=0.0, cz=0.0)
    r = imbalance_response(p, [2.0e5], "grounded", "static")  # 3.3 kHz, 60x the top mode
    u = p.static_unbalance
    # imbalance at (−sin Ωt, cos Ωt)·u → c.m. on the axis needs x_w = −i u/Mw, y_w = −u/Mw;
    # residual ~ (ω_n/Ω)² ≈ 3e-4 relative
    np.testing.assert_allclose(r.dof[0, 0], -1j * u / p.Mw, rtol=1e-3)
    np.testing.assert_allclose(r.dof[0, 1], -u / p.Mw, rtol=1e-3)
    # so the transmitted force saturates at kt·u/Mw instead of growing as Ω²
    np.testing.assert_allclose(abs(r.interface_force[0, 1]), p.kt_y * u / p.Mw, rtol=2e-3)


@pytest.mark.parametrize("imb", ["static", "dynamic", "both"])
def test_grounded_flywheel_obeys_newton_euler(imb):
    """Interface load = imbalance load + inertia of the flywheel (independent balance law)."""
    p = wheel()
    speeds = np.array([500.0, 1700.0, 3100.0, 6000.0])
    r = imbalance_response(p, speeds, "grounded", imb)
    om = rpm_to_rad_s(speeds)
    us = p.static_unbalance if imb != "dynamic" else 0.0
    ud = p.dynamic_unbalance if imb != "static" else 0.0
    x, y, z, th, ph = r.dof.T
    fx, fy, fz = r.interface_force.T
    mx, my = r.interface_moment.T
    # translation: Mw a = F_imb − F_interface
    np.testing.assert_allclose(fx, 1j * us * om**2 + p.Mw * om**2 * x, rtol=1e-9)
    np.testing.assert_allclose(fy, us * om**2 + p.Mw * om**2 * y, rtol=1e-9)
    np.testing.assert_allclose(fz, 0.0, atol=1e-15)
    # rotation about the flywheel c.m.: Ir θ̈ + Iz Ω φ̇ = M_imb − (M_int + moment of F_int about
    # c.m.); the interface point is d below the c.m., so its force F gives (d·Fy, −d·Fx).
    np.testing.assert_allclose(
        -p.Ir * om**2 * th + 1j * p.Iz * om**2 * ph,
        ud * om**2 - (mx + p.d * fy),
        rtol=1e-9,
        atol=1e-12,
    )
    np.testing.assert_allclose(
        -p.Ir * om**2 * ph - 1j * p.Iz * om**2 * th,
        -1j * ud * om**2 - (my - p.d * fx),
        rtol=1e-9,
        atol=1e-12,
    )


def test_coupled_seismic_mass_obeys_newton_euler():
    p = wheel()
    speeds = np.array([300.0, 2500.0, 3500.0, 8000.0])
    r = imbalance_response(p, speeds, "coupled", "both")
    om = rpm_to_rad_s(speeds)
    s = p.seismic
    xc, yc, zc, thc, phc = r.dof[:, 5:].T
    fx, fy, fz = r.interface_force.T
    mx, my = r.interface_moment.T
    np.testing.assert_allclose(fx, -s.Mc * om**2 * xc, rtol=1e-9)
    np.testing.assert_allclose(fy, -s.Mc * om**2 * yc, rtol=1e-9)
    # force applied at the interface, l above C: moment about C = (−l·Fy, +l·Fx) + M_int
    np.testing.assert_allclose(-s.Icxx * om**2 * thc, -s.l * fy + mx, rtol=1e-9)
    np.testing.assert_allclose(-s.Icyy * om**2 * phc, s.l * fx + my, rtol=1e-9)
    # total momentum: the imbalance force is shared by the two bodies' inertia
    us = p.static_unbalance
    np.testing.assert_allclose(-(om**2) * (p.Mw * r.dof[:, 1] + s.Mc * yc), us * om**2, rtol=1e-9)


def test_dynamic_imbalance_gives_no_force_on_a_point_suspension_without_offset():
    """With d = 0 the couple cannot make a net force at low speed (forcing is pure moment)."""
    p = wheel(d=0.0, ms=0.0, me=0.0)
    r = imbalance_response(p, [30.0], "grounded", "dynamic")
    om = rpm_to_rad_s(30.0)
    # quasi-static: the interface moment equals the imbalance couple (within (Ω/ω)² ~ 1e-4)
    np.testing.assert_allclose(
        r.interface_moment[0],
        [p.dynamic_unbalance * om**2, -1j * p.dynamic_unbalance * om**2],
        rtol=1e-3,
    )
    assert np.abs(r.interface_force[0]).max() < 1e-6 * p.dynamic_unbalance * om**2


def test_tidy_frame_and_zero_speed():
    r = imbalance_response(wheel(), [0.0, 1000.0], "coupled")
    assert np.all(r.dof[0] == 0)
    df = r.to_frame()
    assert list(df.columns) == ["speed_rpm", "quantity", "amplitude", "phase_deg"]
    row = df[(df.quantity == "Fy") & (df.speed_rpm == 1000.0)].iloc[0]
    assert row.amplitude == pytest.approx(abs(r.interface_force[1, 1]), rel=1e-12)
    assert row.phase_deg == pytest.approx(np.degrees(np.angle(r.interface_force[1, 1])), abs=1e-9)


def test_bad_arguments():
    with pytest.raises(ConfigError, match="imbalance must be one of static, dynamic, both"):
        imbalance_response(wheel(), [100.0], "grounded", "couple")
    with pytest.raises(ConfigError, match=r"system must be 'grounded' or 'coupled', got 'free'"):
        imbalance_response(wheel(), [100.0], "free")
    with pytest.raises(ConfigError, match="speeds_rpm must be a 1-D array of finite speeds"):
        imbalance_response(wheel(), [-5.0], "grounded")
