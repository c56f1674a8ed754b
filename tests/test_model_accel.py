"""Rigid seismic-mass accelerometer prediction (Eqs. 21–26 done right) and its cross-check."""

from __future__ import annotations

import numpy as np
import pytest

from mvtest.errors import ConfigError
from mvtest.model import (
    RigidSeismicRig,
    SeismicMass,
    WheelParams,
    accelerometer_prediction,
    imbalance_response,
)
from mvtest.units import rpm_to_rad_s


def stiff_wheel() -> WheelParams:
    # the paper-like flywheel on a suspension 1e4 times stiffer: modes ~100x higher (~3 kHz)
    return WheelParams(
        Mw=1.0,
        Ir=1.6e-3,
        Iz=3.2e-3,
        d=0.005,
        kt_x=1.1e9,
        kt_y=1.1e9,
        kr_x=5.0e5,
        kr_y=5.0e5,
        kz=8.3e8,
        me=1.0e-3,
        re=0.08,
        seismic=SeismicMass(Mc=19.0, Icxx=0.12, Icyy=0.12, l=0.15),
    )


def rig_of(p: WheelParams, d1: float = 0.10, d3: float = 0.12):
    s = p.seismic
    hw = p.d + s.l  # flywheel c.m. above C
    e = p.Mw * hw / (p.Mw + s.Mc)  # system c.m. above C
    Isxx = s.Icxx + s.Mc * e**2 + p.Ir + p.Mw * (hw - e) ** 2
    Isyy = s.Icyy + s.Mc * e**2 + p.Ir + p.Mw * (hw - e) ** 2
    return (
        RigidSeismicRig(Ms=p.Mw + s.Mc, Isxx=Isxx, Isyy=Isyy, Iszz=0.2, d1=d1, d2=s.l - e, d3=d3),
        e,
        hw,
    )


def test_stiff_coupled_model_agrees_with_rigid_prediction():
    p = stiff_wheel()
    rig, e, hw = rig_of(p)
    speeds = np.array([100.0, 600.0, 1200.0, 2000.0])
    pred = accelerometer_prediction(rig, p.me, p.re, hw - e, speeds, p.Iz)
    r = imbalance_response(p, speeds, "coupled", "static")
    om = rpm_to_rad_s(speeds)
    yc, zc, thc = r.dof[:, 6], r.dof[:, 7], r.dof[:, 8]
    acc = -(om**2)[:, None] * np.stack(
        [
            yc - (e - rig.d1) * thc,  # a1 at z_C = e − d1
            yc - (e + rig.d2) * thc,  # a2 at z_C = e + d2 (the interface level)
            zc + rig.d3 * thc,
            zc - rig.d3 * thc,
        ],
        axis=1,
    )
    # residual flexibility ~ (Ω/ω_flex)² ≤ (33 Hz / 2.8 kHz)² ≈ 1.4e-4: tolerance 1e-3 of the
    # largest signal at each speed
    scale = np.abs(pred).max(axis=1, keepdims=True)
    assert np.max(np.abs(acc - pred) / scale) < 1e-3
    # and the gyroscopic term matters at these speeds (h ω vs I ω̇ ~ Iz/Isxx ~ 2 %): without it
    # the agreement would be worse than the tolerance at 2000 rpm
    no_gyro = accelerometer_prediction(rig, p.me, p.re, hw - e, speeds, 0.0)
    assert np.max(np.abs(no_gyro - pred) / scale) > 2e-3


def test_closed_form_without_rotor_and_symmetry():
    rig = RigidSeismicRig(Ms=20.0, Isxx=0.5, Isyy=0.6, Iszz=0.7, d1=0.1, d2=0.05, d3=0.15)
    om = rpm_to_rad_s(1000.0)
    a = accelerometer_prediction(rig, 1e-3, 0.08, 0.2, [1000.0], 0.0)[0]
    u = 1e-3 * 0.08 * om**2
    thdd = -0.2 * u / 0.5  # Mx = −height·Fy, θ̈ = Mx/Isxx
    np.testing.assert_allclose(
        a, [u / 20 + 0.1 * thdd, u / 20 - 0.05 * thdd, 0.15 * thdd, -0.15 * thdd], rtol=1e-12
    )
    assert accelerometer_prediction(rig, 1e-3, 0.08, 0.2, [0.0], 3e-3)[0].tolist() == [0] * 4


def test_rig_and_argument_errors():
    with pytest.raises(ConfigError, match="rig: Isxx must be > 0"):
        RigidSeismicRig(Ms=20.0, Isxx=0.0, Isyy=0.6, Iszz=0.7, d1=0.1, d2=0.05, d3=0.15)
    rig = RigidSeismicRig(Ms=20.0, Isxx=0.5, Isyy=0.6, Iszz=0.7, d1=0.1, d2=0.05, d3=0.15)
    with pytest.raises(ConfigError, match="me_kg, radius_m and Iz must be >= 0"):
        accelerometer_prediction(rig, -1.0, 0.08, 0.2, [100.0], 0.0)
