"""mvtest.dsp.campaign against hand-built ellipses, analytic resonance curves and exact models."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mvtest.dsp import (
    DspError,
    cascade_matrix,
    critical_speed_from_peak,
    first_detectable,
    fit_harmonic_model,
    force_orbit,
    welch_psd,
)

# --- force orbit ------------------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(
    a=st.floats(0.1, 10.0),
    ratio=st.floats(0.0, 0.95),
    alpha=st.floats(-89.0, 89.0),
    theta0=st.floats(-3.0, 3.0),
    sense=st.sampled_from([1, -1]),
)
def test_force_orbit_of_a_parametric_ellipse(a, ratio, alpha, theta0, sense):
    # ellipse by hand: semi-axes a ≥ b, major axis at α from x, travelled with sense ±1 from an
    # arbitrary start θ0: F(θ) = R(α) [a cos(sθ + θ0), b sin(sθ + θ0)]
    b = ratio * a
    al = np.deg2rad(alpha)

    def F(theta):
        u, v = a * np.cos(sense * theta + theta0), b * np.sin(sense * theta + theta0)
        return np.cos(al) * u - np.sin(al) * v, np.sin(al) * u + np.cos(al) * v

    # complex amplitudes from Fx = Re(X e^{iθ}): X = Fx(0) − i Fx(π/2)
    fx0, fy0 = F(0.0)
    fx1, fy1 = F(np.pi / 2)
    orbit = force_orbit(fx0 - 1j * fx1, fy0 - 1j * fy1)
    assert orbit.semi_major == pytest.approx(a, rel=1e-9)
    assert orbit.semi_minor == pytest.approx(b, abs=1e-9 * a)
    if ratio > 0.01:  # orientation is defined when the ellipse is not a circle
        assert orbit.orientation_deg == pytest.approx(alpha, abs=1e-6)
    if ratio > 1e-6:
        assert orbit.direction == ("forward" if sense == 1 else "backward")
    # brute force over the period: the extreme radii are the semi-axes (grid of 20000 points:
    # radius error ≤ a (1 − cos(π/20000)) ≈ 1.2e-8 a)
    th = np.linspace(0, 2 * np.pi, 20001)
    r = np.hypot(*F(th))
    assert r.max() == pytest.approx(orbit.semi_major, rel=1e-7)


def test_force_orbit_special_cases():
    circle = force_orbit(1.0, -1j)  # Fx = cos, Fy = sin: forward circle
    assert circle.semi_major == pytest.approx(1.0) and circle.semi_minor == pytest.approx(1.0)
    assert circle.direction == "forward"
    assert circle.forward == pytest.approx(1.0) and circle.backward == pytest.approx(0.0)
    line = force_orbit(2.0, 2.0)  # in phase: a line at 45°
    assert line.direction == "linear"
    assert line.semi_major == pytest.approx(2 * np.sqrt(2))
    assert line.semi_minor == pytest.approx(0.0, abs=1e-15)
    assert line.orientation_deg == pytest.approx(45.0)
    zero = force_orbit(0.0, 0.0)
    assert (zero.semi_major, zero.direction) == (0.0, "linear")


# --- critical speed ---------------------------------------------------------------------------


def _resonance(speed, crit, zeta):
    """Imbalance response |r² / (1 − r² + 2iζr)|, r = speed / crit (rotating unbalance)."""
    r = speed / crit
    return np.abs(r**2 / (1 - r**2 + 2j * zeta * r))


def _true_peak(crit, zeta):
    # d/dr of the unbalance response vanishes at r = 1 / sqrt(1 − 2ζ²); peak 1 / (2ζ sqrt(1 − ζ²))
    return crit / np.sqrt(1 - 2 * zeta**2), 1 / (2 * zeta * np.sqrt(1 - zeta**2))


@pytest.mark.parametrize(
    "zeta, step, tol_speed, tol_amp",
    [
        # sharp peak (half-power width 2ζ·3450 = 69 rpm < the 100 rpm step): within one step
        (0.01, 100.0, 100.0, 0.6),
        # smooth peak (half-power width 1380 rpm ≫ 50 rpm step): a parabola is nearly exact —
        # the cubic term of the curve leaves ~1 % of a step and 1e-3 relative amplitude
        (0.2, 50.0, 1.0, 2e-3),
    ],
)
def test_critical_speed_of_a_sampled_resonance(zeta, step, tol_speed, tol_amp):
    crit = 3450.0
    speeds = np.arange(2000.0, 5000.0 + step / 2, step) + 17.0  # peak off the grid
    est = critical_speed_from_peak(speeds, _resonance(speeds, crit, zeta))
    s_true, a_true = _true_peak(crit, zeta)
    assert abs(est.speed - s_true) <= tol_speed
    assert est.amplitude == pytest.approx(a_true, rel=tol_amp)
    # sampled maximum is a lower bound of the parabola vertex for a concave peak
    assert est.amplitude >= _resonance(speeds, crit, zeta).max()


def test_critical_speed_parabola_is_exact_on_a_parabola_with_uneven_steps():
    speeds = np.array([3000.0, 3300.0, 3350.0, 3600.0, 3900.0])
    amps = 5.0 - 1e-5 * (speeds - 3412.5) ** 2
    est = critical_speed_from_peak(speeds[::-1], amps[::-1])  # order does not matter
    assert est.speed == pytest.approx(3412.5, rel=1e-12)
    assert est.amplitude == pytest.approx(5.0, rel=1e-12)


def test_critical_speed_errors():
    with pytest.raises(DspError, match=r"largest amplitude is at the last speed \(7000\)"):
        critical_speed_from_peak([5000, 6000, 7000], [1, 2, 3])
    with pytest.raises(DspError, match="largest amplitude is at the first speed"):
        critical_speed_from_peak([5000, 6000, 7000], [3, 2, 1])
    with pytest.raises(DspError, match="need at least 3 speeds to locate a peak, got 2"):
        critical_speed_from_peak([1, 2], [1, 2])
    with pytest.raises(DspError, match="speed 2 appears more than once"):
        critical_speed_from_peak([1, 2, 2, 3], [1, 2, 2, 1])
    with pytest.raises(DspError, match="must be 1-D of equal length"):
        critical_speed_from_peak([1, 2, 3], [1, 2])
    with pytest.raises(DspError, match="must be finite"):
        critical_speed_from_peak([1, 2, 3], [1, np.nan, 2])
    with pytest.raises(DspError, match="no speeds given"):
        critical_speed_from_peak([], [])


# --- first detectable -------------------------------------------------------------------------


def test_first_detectable_by_levels_and_by_snr():
    speeds = np.arange(0, 200, 10.0)
    # a line growing as speed² above a flat noise of 1 mN: SNR crosses 10 dB (3.162×) at
    # amplitude 3.162e-3, i.e. speed² · 1e-7 ≥ 3.162e-3 → speed ≥ 177.8: first step 180
    amp = 1e-7 * speeds**2
    noise = np.full_like(speeds, 1e-3)
    assert first_detectable(speeds, amp, noise, threshold_db=10.0) == 180.0
    # the same through SNR values, shuffled
    snr = 20 * np.log10(np.maximum(amp, 1e-30) / noise)
    perm = np.random.default_rng(0).permutation(speeds.size)
    assert first_detectable(speeds[perm], snr_db=snr[perm], threshold_db=10.0) == 180.0
    assert first_detectable(speeds, amp, noise, threshold_db=40.0) is None


def test_first_detectable_consecutive_skips_isolated_spikes():
    speeds = np.arange(100, 200, 10.0)
    snr = np.array([0, 12, 0, 0, 11, 13, 9, 12, 12, 12], dtype=float)
    assert first_detectable(speeds, snr_db=snr, threshold_db=10.0) == 110.0
    assert first_detectable(speeds, snr_db=snr, threshold_db=10.0, consecutive=2) == 140.0
    assert first_detectable(speeds, snr_db=snr, threshold_db=10.0, consecutive=3) == 170.0
    assert first_detectable(speeds, snr_db=snr, threshold_db=10.0, consecutive=4) is None


def test_first_detectable_errors():
    with pytest.raises(DspError, match="give either amplitudes and noise_levels, or snr_db"):
        first_detectable([1, 2], [1, 2], [1, 1], snr_db=[1, 2])
    with pytest.raises(DspError, match="give either amplitudes and noise_levels, or snr_db"):
        first_detectable([1, 2])
    with pytest.raises(DspError, match="amplitudes and noise_levels must be given together"):
        first_detectable([1, 2], [1, 2])
    with pytest.raises(DspError, match="noise_levels must be positive"):
        first_detectable([1, 2], [1, 2], [0, 1])
    with pytest.raises(DspError, match="differ in shape"):
        first_detectable([1, 2], [1, 2], [1, 1, 1])
    with pytest.raises(DspError, match=r"snr has 1 NaN value\(s\)"):
        first_detectable([1, 2], snr_db=[1, np.nan])
    with pytest.raises(DspError, match="consecutive must be a positive integer, got 0"):
        first_detectable([1, 2], snr_db=[1, 2], consecutive=0)


# --- harmonic model ---------------------------------------------------------------------------


def test_fit_harmonic_model_recovers_exact_coefficients_below_the_bound():
    # F = C Ω² exactly below the critical speed, a resonance hump above it: the bound must keep
    # the hump out, and the fit is then exact (r² = 1 to rounding)
    omega = np.linspace(10, 700, 70)
    c = np.array([2.0e-6, 3.0e-7])
    amps = np.outer(c, omega**2)
    amps[:, omega > 360] *= 3.0
    terms = fit_harmonic_model(omega, amps, (1.0, 2.0), max_speed_rad_s=360.0)
    for term, ci in zip(terms, c, strict=True):
        assert term.coefficient == pytest.approx(ci, rel=1e-12)
        assert term.r_squared == pytest.approx(1.0, abs=1e-12)
        assert term.n_points == int(np.count_nonzero(omega <= 360))
        assert term.max_speed_rad_s == 360.0
    # without the bound the hump spoils the fit
    (bad,) = fit_harmonic_model(omega, amps[0], (1.0,))
    assert bad.coefficient > 1.5 * c[0] and bad.r_squared < 0.99
    assert bad.max_speed_rad_s == pytest.approx(700.0)


def test_fit_harmonic_model_r2_with_noise():
    # least squares through the origin of a noisy C Ω²: C within 4 standard errors,
    # standard error = σ / sqrt(Σ Ω⁴) for independent noise of σ
    rng = np.random.default_rng(3)
    omega = np.linspace(20, 300, 40)
    sigma = 0.01
    y = 1e-5 * omega**2 + rng.normal(0, sigma, omega.size)
    (t,) = fit_harmonic_model(omega, y)
    assert t.coefficient == pytest.approx(1e-5, abs=4 * sigma / np.sqrt(np.sum(omega**4)))
    ref_r2 = 1 - np.sum((y - t.coefficient * omega**2) ** 2) / np.sum((y - y.mean()) ** 2)
    assert t.r_squared == pytest.approx(ref_r2, rel=1e-12) and 0.9 < t.r_squared < 1.0


def test_fit_harmonic_model_errors():
    with pytest.raises(
        DspError, match=r"1 speed\(s\) at or below the bound 15 rad/s: need at least 2"
    ):
        fit_harmonic_model([10, 20, 30], [1, 2, 3], max_speed_rad_s=15)
    with pytest.raises(DspError, match=r"amplitudes must have shape \(orders=2, speeds=3\)"):
        fit_harmonic_model([10, 20, 30], [1, 2, 3], (1.0, 2.0))
    with pytest.raises(DspError, match="order 1: amplitudes must be finite"):
        fit_harmonic_model([10, 20, 30], [1, np.nan, 3])


# --- cascade ------------------------------------------------------------------------------------


def test_cascade_on_common_and_differing_grids():
    fs = 1024.0
    rng = np.random.default_rng(0)
    t = np.arange(8192) / fs
    speeds = [1200.0, 600.0, 1800.0]
    spectra = [
        welch_psd(
            np.cos(2 * np.pi * s / 60 * t) + 0.01 * rng.normal(size=t.size), fs, nperseg=1024
        ).amplitude()
        for s in speeds
    ]
    cas = cascade_matrix(speeds, spectra)
    assert cas.values.shape == (3, 513) and cas.kind == "amplitude" and cas.unit == "N"
    np.testing.assert_array_equal(cas.speed, [600.0, 1200.0, 1800.0])
    # each row peaks at its spin frequency (sorted by speed)
    np.testing.assert_allclose(cas.frequency_hz[np.argmax(cas.values, axis=1)], [10, 20, 30])
    # a coarser spectrum joins on the finest grid by linear interpolation: on shared bins the
    # interpolated values are the coarse spectrum's own values
    coarse = welch_psd(np.cos(2 * np.pi * 40 * t), fs, nperseg=512).amplitude()
    cas2 = cascade_matrix([600.0, 2400.0], [spectra[1], coarse])
    assert cas2.frequency_hz.size == 513
    np.testing.assert_allclose(cas2.values[1, ::2], coarse.values, rtol=1e-12)
    mid = cas2.values[1, 1::2][:10]
    np.testing.assert_allclose(mid, 0.5 * (coarse.values[:10] + coarse.values[1:11]), rtol=1e-12)


def test_cascade_errors():
    fs = 1024.0
    x = np.random.default_rng(0).normal(size=4096)
    p = welch_psd(x, fs, nperseg=512)
    with pytest.raises(DspError, match="need one speed per spectrum, got 1 speeds for 2 spectra"):
        cascade_matrix([1.0], [p, p])
    with pytest.raises(DspError, match=r"spectra mix kinds \['amplitude', 'psd'\]"):
        cascade_matrix([1.0, 2.0], [p, p.amplitude()])
    with pytest.raises(DspError, match="spectrum 0 has 2 channels; give one channel each"):
        cascade_matrix([1.0], [welch_psd(np.vstack([x, x]), fs, nperseg=512)])


# --- line law over a sweep -----------------------------------------------------------------


def test_fit_line_law_recovers_an_exact_imbalance_law():
    from mvtest.dsp import fit_line_law

    omega = np.linspace(5.0, 30.0, 12)
    c = 3.7e-6 * np.exp(0.4j)
    law = fit_line_law(omega, c * omega**2, np.full(12, 1e-4))
    # noise-free data: the weighted normal equation is solved exactly (rounding only)
    assert law.coefficient == pytest.approx(c, rel=1e-12)
    assert law.chi2_per_dof == pytest.approx(0.0, abs=1e-20)
    assert law.amplitude([10.0])[0] == pytest.approx(abs(c) * 100.0, rel=1e-12)


def test_fit_line_law_is_unbiased_in_noise_coherent_and_by_power():
    from mvtest.dsp import fit_line_law

    rng = np.random.default_rng(7)
    omega = np.linspace(5.0, 30.0, 20)
    sig = np.full(20, 2e-4)
    c = 1e-6
    coh, pw, chi = [], [], []
    for _ in range(400):
        n = sig * (rng.standard_normal(20) + 1j * rng.standard_normal(20)) / np.sqrt(2)
        z = c * omega**2 + n
        law = fit_line_law(omega, z, sig)
        coh.append(abs(law.coefficient))
        chi.append(law.chi2_per_dof)
        pw.append(abs(fit_line_law(omega, np.abs(z), sig, coherent=False).coefficient))
    # 400 fits: the mean's standard error is < 0.3 % of C here; 1 % is ~3 standard errors
    assert np.mean(coh) == pytest.approx(c, rel=0.01)
    assert np.mean(pw) == pytest.approx(c, rel=0.01)
    # chi²/dof of a right law and right noise levels averages 1 (E Σ|r|²/σ² = n − 1 after one
    # complex coefficient); 400 fits of 19 dof: standard error 1.2 %, 5 % is 4 of them
    assert np.mean(chi) == pytest.approx(1.0, rel=0.05)


def test_fit_line_law_errors():
    from mvtest.dsp import fit_line_law

    with pytest.raises(DspError, match="must be equal 1-D shapes"):
        fit_line_law([1.0, 2.0], [1.0], [1.0, 1.0])
    with pytest.raises(DspError, match="1 usable point"):
        fit_line_law([1.0, 2.0], [1.0, 2.0], [1.0, 0.0])
