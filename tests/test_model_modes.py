"""Natural frequencies, whirl labels, tracking and critical speeds against closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from mvtest.errors import ConfigError
from mvtest.model import (
    SeismicMass,
    WheelParams,
    campbell,
    critical_speeds,
    standstill_frequencies,
)
from mvtest.units import rpm_to_rad_s

TWO_PI = 2.0 * np.pi


def wheel(**kw) -> WheelParams:
    base = dict(
        Mw=1.0,
        Ir=1.6e-3,
        Iz=3.2e-3,
        d=0.005,
        kt_x=1.1e5,
        kt_y=1.1e5,
        kr_x=50.0,
        kr_y=50.0,
        kz=8.3e4,
        seismic=SeismicMass(Mc=19.0, Icxx=0.12, Icyy=0.12, l=0.15),
    )
    base.update(kw)
    return WheelParams(**base)


def eq18_roots_hz(p: WheelParams, omega: float) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 18 (grounded, isotropic, undamped): (forward, backward) frequencies, Hz, ascending."""
    kt, kr, Mw, Ir, Iz, d = p.kt, p.kr, p.Mw, p.Ir, p.Iz, p.d
    coeffs = [
        1.0,
        -omega * Iz / Ir,
        -(kt / Mw + (kr + kt * d**2) / Ir),
        omega * kt * Iz / (Mw * Ir),
        kt * kr / (Mw * Ir),
    ]
    r = np.roots(coeffs).real
    return np.sort(r[r > 0]) / TWO_PI, np.sort(-r[r < 0]) / TWO_PI


@pytest.mark.parametrize("speed_rpm", [0.0, 700.0, 3000.0, 9000.0])
def test_grounded_campbell_matches_eq18(speed_rpm):
    p = wheel(d=0.02)  # a longer shaft: stronger translation/rocking coupling
    c = campbell(p, [speed_rpm], "grounded")
    fwd, bwd = eq18_roots_hz(p, rpm_to_rad_s(speed_rpm))
    # both are double-precision solutions of a well-conditioned quartic: 1e-9 relative
    np.testing.assert_allclose(c.frequencies_hz[0, [2, 3]], fwd, rtol=1e-9)
    np.testing.assert_allclose(c.frequencies_hz[0, [1, 0]], bwd, rtol=1e-9)
    # Eq. 19
    assert c.frequencies_hz[0, 4] == pytest.approx(np.sqrt(p.kz / p.Mw) / TWO_PI, rel=1e-12)
    if speed_rpm > 0:
        assert list(c.whirl[0]) == ["backward", "backward", "forward", "forward", "axial"]


def two_dof_hz(kt, kr, Mw, Ir, d):
    """Standstill closed form of the planar 2-DOF (translation + rocking) problem."""
    a = Mw * Ir
    b = -(kt * Ir + Mw * (kr + kt * d**2))
    c = kt * kr
    disc = np.sqrt(b * b - 4 * a * c)
    return np.sqrt([(-b - disc) / (2 * a), (-b + disc) / (2 * a)]) / TWO_PI


def test_standstill_closed_forms_with_anisotropy():
    p = wheel(kt_x=1.2e5, kt_y=1.0e5, kr_x=55.0, kr_y=45.0, d=0.01)
    st = standstill_frequencies(p, "grounded")
    expected = np.sort(
        np.concatenate(
            [
                two_dof_hz(p.kt_x, p.kr_x, p.Mw, p.Ir, p.d),
                two_dof_hz(p.kt_y, p.kr_y, p.Mw, p.Ir, p.d),
            ]
        )
    )
    np.testing.assert_allclose(st["lateral"], expected, rtol=1e-10)  # eig vs quadratic formula
    assert st["axial"] == pytest.approx(np.sqrt(p.kz / p.Mw) / TWO_PI, rel=1e-12)
    co = standstill_frequencies(p, "coupled")  # NOTES item 7: two masses on the axial spring
    assert co["axial"] == pytest.approx(
        np.sqrt(p.kz * (1 / p.Mw + 1 / p.seismic.Mc)) / TWO_PI, rel=1e-10
    )


@pytest.mark.parametrize("system", ["grounded", "coupled"])
def test_forward_and_backward_coincide_at_standstill_and_split_with_speed(system):
    c = campbell(wheel(), [0.0, 500.0, 2000.0], system)
    f = c.frequencies_hz
    # 0 rpm is solved at 1e-7 rad/s to resolve the pairs: they differ by ~1e-9 relative
    assert f[0, 1] == pytest.approx(f[0, 2], rel=1e-8)  # omega2 = omega3
    assert f[0, 0] == pytest.approx(f[0, 3], rel=1e-8)  # omega1 = omega4
    assert np.all(np.diff(f[:, 3]) > 0) and np.all(np.diff(f[:, 0]) < 0)  # gyroscopic split
    assert np.all(f[1:, 2] > f[1:, 1])
    assert list(c.whirl[0]) == ["backward", "backward", "forward", "forward", "axial"]
    assert c.character[0, 4] == "axial"
    assert set(c.character[:, :4].ravel()) <= {"translation", "rocking", "mixed"}


def test_coupled_tends_to_grounded_as_seismic_mass_grows():
    speeds = [0.0, 2000.0, 6000.0]
    g = campbell(wheel(), speeds, "grounded").frequencies_hz
    errs = []
    for scale in (1e2, 1e4, 1e6):
        s = SeismicMass(Mc=19.0 * scale, Icxx=0.12 * scale, Icyy=0.12 * scale, l=0.15)
        c = campbell(wheel(seismic=s), speeds, "coupled").frequencies_hz
        errs.append(np.max(np.abs(c / g - 1)))
    # the seismic body's compliance enters as Mw/Mc: the error falls ~100x per 100x of mass
    assert errs[2] < 1e-6
    assert errs[0] > errs[1] > errs[2]
    assert errs[0] / errs[1] == pytest.approx(100, rel=0.2)


def test_rigid_body_and_nutation_roots_are_kept_apart():
    p = wheel()
    c = campbell(p, [0.0, 500.0], "coupled")
    assert c.rigid_body_hz.shape == (2, 5)
    assert np.all(c.rigid_body_hz[0] < 1e-3)  # free-free: five zero roots at standstill
    # nutation of the whole system carrying rotor momentum h = Iz·Ω: ω_n ≈ h / I_sys while the
    # system tilts as one body, i.e. while the gyroscopic stiffness h²/I_sys (0.19 N m/rad at
    # 500 rpm) is small against kr (50 N m/rad): ~0.4 % here, tolerance 1 %
    s = p.seismic
    h = p.d + s.l
    e = p.Mw * h / (p.Mw + s.Mc)
    I_sys = s.Icxx + s.Mc * e**2 + p.Ir + p.Mw * (h - e) ** 2
    nut = p.Iz * rpm_to_rad_s(500.0) / I_sys / TWO_PI
    assert c.rigid_body_hz[1, -1] == pytest.approx(nut, rel=0.01)
    assert np.all(c.rigid_body_hz[1, :-1] < 1e-3)
    assert np.all(c.frequencies_hz > 20.0)  # no rigid root among the flexural modes
    assert campbell(p, [0.0], "grounded").rigid_body_hz.shape == (1, 0)


def test_tracking_follows_the_axial_mode_through_a_crossing():
    """omega3 rises through the (speed-independent) axial mode: sorting by frequency would swap
    them; MAC tracking keeps the axial curve exactly flat."""
    p = wheel()
    speeds = np.arange(0.0, 3001.0, 25.0)
    c = campbell(p, speeds, "grounded")
    fz = np.sqrt(p.kz / p.Mw) / TWO_PI
    np.testing.assert_allclose(c.curve("omega_z"), fz, rtol=1e-10)
    f3 = c.curve("omega3")
    assert f3[0] < fz < f3[-1]  # it really crosses
    assert np.all(np.diff(f3) > 0)
    assert np.all(c.whirl[:, 4] == "axial")


def test_tracking_is_grid_independent_for_an_anisotropic_wheel():
    p = wheel(kt_x=1.25e5, kr_x=60.0, d=0.015)
    fine = campbell(p, np.arange(0.0, 8001.0, 10.0), "coupled")
    coarse = campbell(p, np.arange(0.0, 8001.0, 100.0), "coupled")
    np.testing.assert_allclose(fine.frequencies_hz[::10], coarse.frequencies_hz, rtol=1e-9)
    # continuity along each named curve: no jump bigger than the largest slope times the step
    assert np.max(np.abs(np.diff(fine.frequencies_hz, axis=0))) < 0.5


def test_grounded_critical_speed_matches_eq18_with_omega_equal_spin():
    """Substituting ω = nΩ in Eq. 18 gives a quadratic in Ω² whose positive roots are the
    forward n× crossings (positive roots of Eq. 18 are forward whirls)."""
    p = wheel(d=0.02)
    kt, kr, Mw, Ir, Iz, d = p.kt, p.kr, p.Mw, p.Ir, p.Iz, p.d
    S, P = kt / Mw + (kr + kt * d**2) / Ir, kt * kr / (Mw * Ir)
    for n in (1.0, 2.0, 3.0):
        a, b = n**4 - n**3 * Iz / Ir, n * kt * Iz / (Mw * Ir) - S * n**2
        roots = np.roots([a, b, P])
        om = np.sqrt(np.sort(roots[(np.abs(roots.imag) < 1e-9) & (roots.real > 0)].real))
        expected = om * 60.0 / TWO_PI
        got = [c.speed_rpm for c in critical_speeds(p, "grounded", (n,), 1e5)]
        np.testing.assert_allclose(got, expected, rtol=1e-9)  # both exact in double precision
    cs = critical_speeds(p, "grounded")
    assert [(c.mode, c.whirl, c.order) for c in cs] == [("omega3", "forward", 1.0)]
    assert cs[0].frequency_hz == pytest.approx(cs[0].speed_rpm / 60.0, rel=1e-12)


def test_coupled_critical_speed_is_the_campbell_crossing():
    p = wheel(ct_x=10.0, ct_y=10.0)  # light damping: crossing of damped vs undamped, < 0.1 %
    cs = critical_speeds(p, "coupled")
    assert len(cs) == 1 and cs[0].mode == "omega3"
    speeds = np.arange(2000.0, 5000.0, 1.0)
    c = campbell(p, speeds, "coupled")
    g = c.curve("omega3") - speeds / 60.0
    i = int(np.nonzero(np.diff(np.sign(g)))[0][0])
    assert cs[0].speed_rpm == pytest.approx(speeds[i], rel=1e-3)  # 1 rpm grid + damping shift
    assert c.whirl[i, 2] == "forward"


def test_bad_speed_grids_and_orders():
    with pytest.raises(ConfigError, match="strictly increasing"):
        campbell(wheel(), [100.0, 50.0])
    with pytest.raises(ConfigError, match="non-empty 1-D array of finite speeds >= 0"):
        campbell(wheel(), [])
    with pytest.raises(ConfigError, match="engine orders must be positive"):
        critical_speeds(wheel(), orders=(0.0,))
    with pytest.raises(ConfigError, match="max_speed_rpm must be > 0"):
        critical_speeds(wheel(), max_speed_rpm=-1.0)


def test_tidy_frame():
    c = campbell(wheel(), [0.0, 100.0], "grounded")
    df = c.to_frame()
    assert list(df.columns) == ["speed_rpm", "mode", "whirl", "frequency_hz"]
    assert len(df) == 10
    row = df[(df.speed_rpm == 100.0) & (df["mode"] == "omega4")].iloc[0]
    assert row.frequency_hz == c.frequencies_hz[1, 3] and row.whirl == "forward"
    assert "character" in c.to_frame(extra=True).columns
