"""Critical speed from a resonance fit, against a closed-form SDOF and the wheel model.

Truth is always the peak of the continuous response curve, found by a fine search (0.1 rpm
grid + parabola through the grid's top three points: its bias is far below 0.01 rpm).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mvtest.dsp import DspError, critical_speed_from_fit, critical_speed_from_peak
from mvtest.dsp.campaign import METHOD_PARABOLA, METHOD_SDOF_FIT, transmitted_imbalance_response
from mvtest.model import imbalance_response, load_wheel_config

CABLES = Path(__file__).resolve().parents[1] / "configs" / "paper-wheel-cables.toml"


def _fine_peak(curve, lo: float, hi: float) -> float:
    g = np.arange(lo, hi, 0.1)
    y = curve(g)
    k = int(np.argmax(y))
    assert 0 < k < g.size - 1, "the truth's peak must lie inside the search range"
    y0, y1, y2 = y[k - 1 : k + 2]
    return float(g[k] + 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2) * 0.1)


def _sdof(c: float, wn: float, zeta: float):
    """Closed form, independent of the kernel's: mass m on spring k and damper c, driven by
    m e Ω²; the transmitted force is (k + iΩc) x with x = m e Ω² / (k − m Ω² + iΩc)."""
    m = 1.0
    k = m * wn**2
    cd = 2.0 * zeta * math.sqrt(k * m)

    def curve(s):
        s = np.asarray(s, dtype=float)
        x = c * s**2 / (k - m * s**2 + 1j * s * cd)
        return np.abs((k + 1j * s * cd) * x)

    return curve


@pytest.fixture(scope="module")
def wheel_curves():
    """|interface Fx|, |Fy| of the anisotropic cables wheel, grounded and coupled."""
    p = load_wheel_config(CABLES)
    out = {}
    for system in ("grounded", "coupled"):
        for comp, q in ((0, "Fx"), (1, "Fy")):

            def curve(s, system=system, comp=comp):
                return np.abs(imbalance_response(p, s, system).interface_force[:, comp])

            out[(system, q)] = (curve, _fine_peak(curve, 2500.0, 4500.0))
    return out


def test_transmitted_response_is_the_closed_form_sdof():
    s = np.linspace(100.0, 9000.0, 301)
    got = transmitted_imbalance_response(s, 2e-6, 3300.0, 0.13)
    np.testing.assert_allclose(got, _sdof(2e-6, 3300.0, 0.13)(s), rtol=1e-12)


@pytest.mark.parametrize("zeta", [0.03, 0.12, 0.3])
@pytest.mark.parametrize("step", [100.0, 300.0])
def test_noise_free_sdof_ladder_recovers_the_peak(zeta, step):
    curve = _sdof(1e-6, 3500.0, zeta)
    truth = _fine_peak(curve, 2000.0, 5500.0)
    for off in (0.0, step / 3, 2 * step / 3):
        lad = np.arange(500.0, 7001.0, step) + off
        fit = critical_speed_from_fit(lad, curve(lad))
        # the model is exact: only the LM's convergence and the truth's grid are left (0.05 rpm)
        assert fit.method == METHOD_SDOF_FIT and fit.note == ""
        assert fit.speed == pytest.approx(truth, abs=0.05)
        assert fit.natural_speed == pytest.approx(3500.0, rel=1e-6)
        assert fit.damping_ratio == pytest.approx(zeta, rel=1e-5)
        assert fit.amplitude == pytest.approx(float(curve(truth)), rel=1e-6)
        assert fit.speed_lo <= fit.speed <= fit.speed_hi


@pytest.mark.parametrize(
    "key", [("grounded", "Fx"), ("grounded", "Fy"), ("coupled", "Fx"), ("coupled", "Fy")]
)
def test_wheel_model_ladders_meet_the_issue_targets(wheel_curves, key):
    # issue 8 item 2: <= 3 rpm on a 100 rpm ladder, <= 8 rpm on 300 rpm, noise-free (measured:
    # worst 2.6 / 2.9 rpm, grounded Fy — the single mode does not carry the rocking mode and the
    # other plane's gyroscopic coupling). The parabola it replaces is 10+ rpm off on 300 rpm.
    curve, truth = wheel_curves[key]
    worst_parabola = 0.0
    for step, tol in ((100.0, 3.0), (300.0, 8.0)):
        for off in np.linspace(0.0, step, 5)[:-1]:
            lad = np.arange(500.0, 7001.0, step) + off
            amp = curve(lad)
            fit = critical_speed_from_fit(lad, amp)
            assert fit.method == METHOD_SDOF_FIT
            assert abs(fit.speed - truth) <= tol, (key, step, off, fit.speed - truth)
            if step == 300.0:
                worst_parabola = max(
                    worst_parabola, abs(critical_speed_from_peak(lad, amp).speed - truth)
                )
    assert worst_parabola > 10.0


def _pulls(curve, truth, lad, snr_db, seeds):
    """(estimate − truth) / stated σ over seeds: complex noise E|n|² = σ² on each line, σ the
    line's amplitude × 10^(−snr/20) (the simulator's flexible 1× lines stand 45–50 dB above
    their local floor; the per-line noise scales with the line, as the wheel's broadband does)."""
    a0 = curve(lad)
    sig = a0 * 10 ** (-snr_db / 20)
    out = []
    for seed in range(seeds):
        rng = np.random.default_rng(seed)
        n = sig / math.sqrt(2) * (rng.standard_normal(a0.size) + 1j * rng.standard_normal(a0.size))
        fit = critical_speed_from_fit(lad, np.abs(a0 + n), sig)
        assert fit.method == METHOD_SDOF_FIT and fit.speed_sigma > 0
        out.append((fit.speed - truth) / fit.speed_sigma)
    return np.array(out)


# Why [0.6, 1.6] per case: over N = 40 seeds the rms of N unit normals scatters by 1/sqrt(2N) =
# 11 %, so a right σ gives 0.67–1.33 at 3 sigma; the max(1, χ²/ν) scaling inflates σ by a few %
# on average and the linearised covariance is approximate on 5–9 points (measured 0.85–1.10).
# The pooled 80 SDOF pulls scatter by 8 %: [0.76, 1.24] at 3 sigma, which a σ off by √2 (the
# amplitude noise taken as σ instead of σ/√2: rms 0.7 or 1.4) fails.
PULL_BAND = (0.6, 1.6)


def test_sigma_matches_the_scatter_on_an_sdof():
    curve = _sdof(1e-6, 3500.0, 0.12)
    truth = _fine_peak(curve, 2000.0, 5500.0)
    pooled = []
    for step in (100.0, 300.0):
        pulls = _pulls(curve, truth, np.arange(500.0, 7001.0, step) + 37.0, 40.0, 40)
        rms = float(np.sqrt(np.mean(pulls**2)))
        assert PULL_BAND[0] <= rms <= PULL_BAND[1], (step, rms)
        assert abs(np.mean(pulls)) <= 3 / math.sqrt(pulls.size) * max(rms, 1.0)  # unbiased
        pooled.append(pulls)
    rms = float(np.sqrt(np.mean(np.concatenate(pooled) ** 2)))
    assert 0.76 <= rms <= 1.24, rms


@pytest.mark.parametrize("key", [("grounded", "Fy"), ("coupled", "Fx")])
def test_sigma_matches_the_scatter_on_the_wheel_model(wheel_curves, key):
    # 30 dB: the stated σ (5–10 rpm) is well above the fit's model bias (<= 3 rpm), which the
    # noise-only σ does not contain; at the simulator's 45–50 dB the bias dominates — docs say so
    curve, truth = wheel_curves[key]
    pulls = _pulls(curve, truth, np.arange(500.0, 7001.0, 300.0) + 37.0, 30.0, 40)
    rms = float(np.sqrt(np.mean(pulls**2)))
    assert PULL_BAND[0] <= rms <= PULL_BAND[1], rms


def test_without_noise_levels_the_residuals_set_the_scale():
    curve = _sdof(1e-6, 3500.0, 0.12)
    lad = np.arange(500.0, 7001.0, 300.0)
    rng = np.random.default_rng(3)
    amp = curve(lad) * (1 + 0.01 * rng.standard_normal(lad.size))
    weighted = critical_speed_from_fit(lad, amp, 0.01 * math.sqrt(2) * curve(lad))
    unweighted = critical_speed_from_fit(lad, amp)
    assert math.isfinite(unweighted.speed_sigma) and unweighted.speed_sigma > 0
    # the same 1 % scatter: equal weights give a σ of the same size (within a factor 3)
    assert 1 / 3 < unweighted.speed_sigma / weighted.speed_sigma < 3
    assert unweighted.speed == pytest.approx(weighted.speed, abs=3 * weighted.speed_sigma)
    # a noise level that is NaN (no floor measured) falls back to the residual scale too
    nan_noise = np.full(lad.size, np.nan)
    assert critical_speed_from_fit(lad, amp, nan_noise).speed == pytest.approx(unweighted.speed)


def test_a_short_ladder_falls_back_to_the_parabola():
    curve = _sdof(1e-6, 3500.0, 0.12)
    lad = np.array([2500.0, 3000.0, 3500.0, 4000.0])
    fit = critical_speed_from_fit(lad, curve(lad))
    pk = critical_speed_from_peak(lad, curve(lad))
    assert fit.method == METHOD_PARABOLA and "needs 5" in fit.note
    assert (fit.speed, fit.amplitude) == (pk.speed, pk.amplitude)
    assert math.isnan(fit.speed_sigma) and math.isnan(fit.natural_speed)


def test_fit_errors():
    lad = np.arange(500.0, 7001.0, 500.0)
    amp = transmitted_imbalance_response(lad, 1e-6, 3500.0, 0.12)
    with pytest.raises(DspError, match=r"largest amplitude is at the last speed \(7000\)"):
        critical_speed_from_fit(lad, lad**2)
    with pytest.raises(DspError, match="need at least 3 speeds"):
        critical_speed_from_fit([1.0, 2.0], [1.0, 2.0])
    with pytest.raises(DspError, match="min_points must be an integer >= 4, got 3"):
        critical_speed_from_fit(lad, amp, min_points=3)
    with pytest.raises(DspError, match="window must be a positive number, got 0"):
        critical_speed_from_fit(lad, amp, window=0)
    with pytest.raises(DspError, match="speeds must be > 0, got -500"):
        critical_speed_from_fit(lad - 1000.0, amp)
    with pytest.raises(DspError, match=r"noise_levels \(3,\) and speeds \(14,\) differ in shape"):
        critical_speed_from_fit(lad, amp, [1.0, 2.0, 3.0])


def test_unsorted_input_and_its_noise_stay_paired():
    lad = np.arange(500.0, 7001.0, 300.0)
    amp = transmitted_imbalance_response(lad, 1e-6, 3500.0, 0.12)
    noise = 1e-3 * amp
    order = np.random.default_rng(0).permutation(lad.size)
    a = critical_speed_from_fit(lad, amp, noise)
    b = critical_speed_from_fit(lad[order], amp[order], noise[order])
    assert b.speed == pytest.approx(a.speed, rel=1e-12)
    assert b.speed_sigma == pytest.approx(a.speed_sigma, rel=1e-9)


@pytest.mark.parametrize("zeta", [1e-4, 0.01, 0.05, 0.2, 0.3])
def test_peak_ratio_is_the_maximum_of_the_transmitted_force_curve(zeta):
    # independent reference: the curve's local maximum on a dense grid of r refined by a parabola
    # through the top three samples; a grid step of 1e-5 r leaves ~1e-9 relative error at the
    # peak of even the sharpest curve (ζ = 1e-4: curvature ~1/ζ² only affects the parabola's
    # third-order error), so 1e-7 relative is a comfortable bound.
    from mvtest.dsp.campaign import _peak_ratio

    r = np.arange(0.5, 3.0, 1e-5)
    c = transmitted_imbalance_response(r, 1.0, 1.0, zeta)
    k = int(np.flatnonzero(np.diff(c) < 0)[0])  # the first local maximum (the curve rises
    # again as r² beyond the resonance)
    y0, y1, y2 = np.log(c[k - 1 : k + 2])
    ref = r[k] + 1e-5 * 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2)
    assert _peak_ratio(zeta) == pytest.approx(ref, rel=1e-7)


def test_peak_ratio_is_nan_without_a_peak_and_matches_the_polynomial_cubic():
    # the cubic written out by hand against numpy.polynomial's own arithmetic (the form it
    # replaced): the same coefficients, so the same roots (1e-14 relative: a few ulps)
    from mvtest.dsp.campaign import _peak_ratio

    assert math.isnan(_peak_ratio(0.5))  # heavy damping: the force curve only rises
    P = np.polynomial.Polynomial
    u = P([0.0, 1.0])
    for zeta in (1e-3, 0.03, 0.1, 0.3):
        a = 4.0 * zeta * zeta
        n_, d_ = 1.0 + a * u, (1.0 - u) ** 2 + a * u
        cubic = 2.0 * n_ * d_ + a * u * d_ - (2.0 * u + (a - 2.0)) * u * n_
        roots = cubic.roots()
        real = roots[(np.abs(roots.imag) <= 1e-9 * np.abs(roots)) & (roots.real > 0)].real
        ref = math.sqrt(real[int(np.argmax(real**2 * n_(real) / d_(real)))])
        assert _peak_ratio(zeta) == pytest.approx(ref, rel=1e-14)
