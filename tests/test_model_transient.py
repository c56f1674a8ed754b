"""Time integration of the wheel model through a speed sweep (mvtest.model.transient).

References: the steady-state harmonic response (closed form, mvtest.model.imbalance_response)
at constant speed and, for a slow sweep, at the instantaneous speed; conservation of energy
(undamped, unforced: the time-varying gyroscopic term does no work) and of linear momentum
(the free–free seismic system: the imbalance's momentum, Ω̇ term included); an independent
adaptive integrator (scipy's DOP853) for a fast sweep; the known sweep effect (a fast
coast-down's peak comes later, at a lower speed, and lower).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mvtest.errors import ConfigError
from mvtest.model import imbalance_response, load_wheel_config
from mvtest.model.matrices import system_parts
from mvtest.model.transient import sweep_response

RPM = math.pi / 30.0  # rad/s per rpm


@pytest.fixture(scope="module")
def wheel():
    from pathlib import Path

    return load_wheel_config(
        Path(__file__).resolve().parents[1] / "configs" / "paper-wheel-cables.toml"
    )


def _light(p, scale=0.1):
    """The wheel with its damping scaled (a lightly damped resonance shows the sweep effect)."""
    return p.with_(
        ct_x=p.ct_x * scale,
        ct_y=p.ct_y * scale,
        cr_x=p.cr_x * scale,
        cr_y=p.cr_y * scale,
        cz=p.cz * scale,
    )


def _quasi_steady(p, system, r):
    """Re(Q(Ω(t)) e^{iψ(t)}) of the interface loads: the steady state at the instantaneous speed."""
    ss = imbalance_response(p, r.speed_rad_s / RPM, system=system)
    loads = np.concatenate([ss.interface_force, ss.interface_moment], axis=1)
    return np.real(loads * np.exp(1j * r.angle_rad)[:, None]), np.max(np.abs(loads))


def _envelope(r, comp, fs, revs=4):
    """Amplitude of the 1× of one load against speed: least squares on cos ψ, sin ψ per window."""
    F, psi = r.interface_loads[:, comp], r.angle_rad
    W = int(fs * 2 * math.pi / np.mean(r.speed_rad_s) * revs)
    speeds, amps = [], []
    for i in range(0, F.size - W, W // 4):
        s = slice(i, i + W)
        A = np.stack([np.cos(psi[s]), np.sin(psi[s])], axis=1)
        c, *_ = np.linalg.lstsq(A, F[s], rcond=None)
        speeds.append(np.mean(r.speed_rad_s[s]) / RPM)
        amps.append(math.hypot(*c))
    return np.array(speeds), np.array(amps)


@pytest.mark.parametrize("system", ["grounded", "coupled"])
def test_at_constant_speed_the_integration_stays_on_the_steady_state(wheel, system):
    fs, n = 1024.0, 2048
    t = np.arange(n) / fs
    r = sweep_response(wheel, system, t, 3500 * RPM, 0.0, psi0=-1.0)
    ss = imbalance_response(wheel, [3500.0], system=system)
    want = np.real(ss.dof[0][None, :] * np.exp(1j * r.angle_rad)[:, None])
    err = np.max(np.abs(r.q - want)) / np.max(np.abs(want))
    # RK4's global error (|λ|h ≤ 0.25 on the fastest mode): measured 5e-6 (coupled)
    assert err < 2e-5
    loads, top = _quasi_steady(wheel, system, r)
    assert np.max(np.abs(r.interface_loads - loads)) / top < 2e-5
    # accelerations: −ω² q of the steady state
    assert (
        np.max(np.abs(r.qdd + (3500 * RPM) ** 2 * want)) / np.max(np.abs((3500 * RPM) ** 2 * want))
        < 2e-5
    )
    assert r.dof_names[0] == "x_w" and r.q.shape == (n, 5 if system == "grounded" else 10)


def test_the_error_falls_as_the_fourth_power_of_the_step(wheel):
    fs, n = 1024.0, 1024
    t = np.arange(n) / fs
    ss = imbalance_response(wheel, [3500.0], system="coupled")
    errs = []
    for m in (2, 4):
        r = sweep_response(wheel, "coupled", t, 3500 * RPM, 0.0, substeps=m)
        want = np.real(ss.dof[0][None, :] * np.exp(1j * r.angle_rad)[:, None])
        errs.append(np.max(np.abs(r.q - want)))
    # halving the step divides a 4th-order method's error by 16 (measured 16.0)
    assert 12 < errs[0] / errs[1] < 20


def test_a_slow_sweep_follows_the_steady_state_at_the_instantaneous_speed(wheel):
    """Through both critical speeds at 5 rpm/s: quasi-steady; the residual grows with the rate."""
    fs = 512.0
    out = []
    for rate in (10.0, 40.0):
        hi, lo = 3750.0, 3350.0
        n = int((hi - lo) / rate * fs)
        t = np.arange(n) / fs
        r = sweep_response(wheel, "coupled", t, hi * RPM, -rate * RPM, psi0=-0.5)
        want, top = _quasi_steady(wheel, "coupled", r)
        out.append(np.max(np.abs(r.interface_loads - want)) / top)
    # at 10 rpm/s the transient differs from the steady state by ~5e-4 of the peak load
    # (2.4e-4 at 5 rpm/s): the sweep effect, O(rate) — 4× the rate gives about 4× the residual
    assert out[0] < 1e-3
    assert 2.5 < out[1] / out[0] < 5.5


def test_undamped_unforced_energy_is_conserved_while_the_speed_changes(wheel):
    p = _light(wheel, 0.0)
    M, C, G1, K = system_parts(p, "coupled")
    assert not C.any()
    rng = np.random.default_rng(4)
    x0 = np.concatenate([rng.standard_normal(10) * 1e-5, rng.standard_normal(10) * 1e-3])
    fs, n = 1024.0, 4096
    t = np.arange(n) / fs
    r = sweep_response(p, "coupled", t, 6000 * RPM, -1000 * RPM, imbalance=None, initial=x0)

    def energy(q, qd):
        return 0.5 * np.einsum("ni,ij,nj->n", qd, M, qd) + 0.5 * np.einsum("ni,ij,nj->n", q, K, q)

    E = energy(r.q, r.qd)
    # q̇ᵀ G q̇ = 0: the gyroscopic term does no work at any speed. RK4 dissipates about
    # (λh)⁶/72 of a mode's energy per step (the random start excites the fastest modes):
    # measured drift 1.8e-6 over 4 s
    assert np.max(np.abs(E - E[0])) / E[0] < 1e-5


def test_linear_momentum_of_the_free_system_includes_the_imbalances_omega_dot_term(wheel):
    """P = Mw ẋ_w + Mc ẋ_c − us Ω (cos ψ, sin ψ) is constant (external force: none)."""
    p = wheel
    fs, n = 1024.0, 2048
    t = np.arange(n) / fs
    alpha = -2000 * RPM  # fast: the Ω̇ term is 2000 rpm/s · us, not negligible here
    r = sweep_response(p, "coupled", t, 6000 * RPM, alpha, psi0=0.3, imbalance="static")
    us = p.static_unbalance
    Mw, Mc = p.Mw, p.seismic.Mc
    Px = Mw * r.qd[:, 0] + Mc * r.qd[:, 5] - us * r.speed_rad_s * np.cos(r.angle_rad)
    Py = Mw * r.qd[:, 1] + Mc * r.qd[:, 6] - us * r.speed_rad_s * np.sin(r.angle_rad)
    scale = us * 6000 * RPM  # the imbalance's momentum
    assert np.max(np.abs(Px - Px[0])) / scale < 1e-5  # measured ~1e-7
    assert np.max(np.abs(Py - Py[0])) / scale < 1e-5
    # without the Ω̇ term the momentum would drift by ∫ us Ω̇ cos ψ dt: 100× the tolerance
    f = us * alpha * np.cos(r.angle_rad)
    missing = np.concatenate([[0.0], np.cumsum(0.5 * (f[1:] + f[:-1]) / fs)])
    assert np.max(np.abs(missing)) / scale > 1e-3


def test_a_fast_sweep_matches_an_independent_adaptive_integrator(wheel):
    from scipy.integrate import solve_ivp

    p = _light(wheel)
    M, C, G1, K = system_parts(p, "grounded")
    fs, n = 1024.0, 1024
    t = np.arange(n) / fs
    om0, alpha, psi0 = 4000 * RPM, -1000 * RPM, 0.2
    r = sweep_response(p, "grounded", t, om0, alpha, psi0=psi0, imbalance="both", initial="rest")
    from mvtest.model.response import imbalance_forcing

    f0 = imbalance_forcing(p, np.array([1.0]), 5, "both")[0]
    Minv = np.linalg.inv(M)

    def rhs(tt, x):
        om = om0 + alpha * tt
        psi = psi0 + om0 * tt + 0.5 * alpha * tt**2
        f = np.real(f0 * (om**2 - 1j * alpha) * np.exp(1j * psi))
        q, qd = x[:5], x[5:]
        return np.concatenate([qd, Minv @ (f - (C + om * G1) @ qd - K @ q)])

    ref = solve_ivp(
        rhs, (0, t[-1]), np.zeros(10), t_eval=t, method="DOP853", rtol=1e-10, atol=1e-14
    )
    q_ref = ref.y[:5].T
    # two different methods agree to 1e-4 of the largest displacement (measured 2.5e-5: RK4's
    # error on the fast modes the start from rest excites) ...
    err = np.max(np.abs(r.q - q_ref)) / np.max(np.abs(q_ref))
    assert err < 1e-4
    # ... and RK4 converges to the reference: half the step, about 1/16 of the error
    r8 = sweep_response(p, "grounded", t, om0, alpha, psi0=psi0, initial="rest", substeps=8)
    assert np.max(np.abs(r8.q - q_ref)) / np.max(np.abs(q_ref)) < err / 8


def test_a_fast_coast_down_shows_the_peak_delayed_and_lowered(wheel):
    p = _light(wheel)
    fs = 1024.0
    steady = imbalance_response(p, np.arange(3000.0, 4000.0), system="coupled")
    amp = np.abs(steady.interface_force[:, 1])
    crit, top = 3000.0 + np.argmax(amp), amp.max()
    # the envelope estimator itself, at constant speed: the steady-state amplitude
    t = np.arange(2048) / fs
    r = sweep_response(p, "coupled", t, crit * RPM, 0.0)
    _, a = _envelope(r, 1, fs)
    assert np.max(np.abs(a / top - 1)) < 1e-4
    n = int(1000 / 200.0 * fs)
    r = sweep_response(p, "coupled", np.arange(n) / fs, 4000 * RPM, -200.0 * RPM)
    sp, a = _envelope(r, 1, fs)
    k = int(np.argmax(a))
    # 200 rpm/s through a resonance of ζ ≈ 1.5 %: measured 51 rpm late and 10 % low (a
    # coast-down meets the resonance at a lower speed, with the peak lowered)
    assert crit - sp[k] > 30
    assert 0.8 < a[k] / top < 0.95


def test_bad_arguments_are_refused(wheel):
    t = np.arange(100) / 100.0
    with pytest.raises(ConfigError, match=r"t_s must be a 1-D array of at least 2 times"):
        sweep_response(wheel, "grounded", t[:1], 100.0, 0.0)
    with pytest.raises(ConfigError, match=r"t_s must be increasing and uniformly spaced"):
        sweep_response(wheel, "grounded", t**2, 100.0, 0.0)
    with pytest.raises(ConfigError, match=r"the speed must stay >= 0 \(from 100 rad/s"):
        sweep_response(wheel, "grounded", t, 100.0, -200.0)
    with pytest.raises(ConfigError, match=r"initial must be 'steady' or 'rest', got 'calm'"):
        sweep_response(wheel, "grounded", t, 100.0, 0.0, initial="calm")
    with pytest.raises(ConfigError, match=r"an initial state must be \(10,\), got \(3,\)"):
        sweep_response(wheel, "grounded", t, 100.0, 0.0, initial=np.zeros(3))
    with pytest.raises(ConfigError, match=r"force must be \(100, 5\), got \(100, 2\)"):
        sweep_response(wheel, "grounded", t, 100.0, 0.0, force=np.zeros((100, 2)))
