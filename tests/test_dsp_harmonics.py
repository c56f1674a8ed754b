"""mvtest.dsp.harmonics against synthetic sines of known amplitude, phase and frequency."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mvtest.dsp import (
    DspError,
    StreamingHarmonics,
    StreamingTacho,
    harmonic_amplitudes,
    spin_frequency_from_tacho,
    tacho_pulse_times,
    tacho_reference,
)

FS = 2048.0


def _lines(t, spin, lines):
    """Sum of A cos(2π h f t + φ) for (h, A, φ) in lines."""
    return sum(a * np.cos(2 * np.pi * h * spin * t + ph) for h, a, ph in lines)


def _tacho(t, spin, t_first, width=0.004, rise=0.002):
    """Once-per-rev 5 V pulse train with linear rising edges crossing 2.5 V at t_first + k/spin."""
    phase = np.mod(t - t_first + rise / 2, 1.0 / spin)
    return np.where(phase < width, 5.0 * np.clip(phase / rise, 0.0, 1.0), 0.0)


def _square_tacho(t, spin, t_first, width=0.002):
    """Once-per-rev pulse with a step edge (the edge time is known to ±half a sample only)."""
    phase = np.mod(t - t_first, 1.0 / spin)
    return np.where(phase < width, 5.0, 0.0)


# --- amplitudes and phases at exact frequencies -----------------------------------------------


@settings(max_examples=30, deadline=None)
@given(
    spin=st.floats(3.0, 60.0),
    a1=st.floats(0.01, 10.0),
    p1=st.floats(-3.1, 3.1),
    a2=st.floats(0.01, 10.0),
    p2=st.floats(-3.1, 3.1),
    a05=st.floats(0.01, 10.0),
    p05=st.floats(-3.1, 3.1),
    n=st.integers(4000, 12000),
)
def test_off_bin_sines_recovered_to_a_tenth_of_a_percent(spin, a1, p1, a2, p2, a05, p05, n):
    # noise-free lines at arbitrary (off-bin) frequencies: the joint least-squares fit is exact
    # up to rounding, far inside the 0.1 % of the brief (phase checked to 0.06° = 1e-3 rad)
    t = np.arange(n) / FS
    x = _lines(t, spin, [(1.0, a1, p1), (2.0, a2, p2), (0.5, a05, p05)]) + 0.7
    hs = harmonic_amplitudes(x, FS, spin, (0.5, 1.0, 2.0), noise_band_hz=40.0, noise_nperseg=n)
    for h, (a, p) in zip(hs, [(a05, p05), (a1, p1), (a2, p2)], strict=True):
        assert h.frequency_hz == pytest.approx(h.order * spin, rel=1e-15)
        assert h.amplitude == pytest.approx(a, rel=1e-3)
        assert np.angle(np.exp(1j * (np.deg2rad(h.phase_deg) - p))) == pytest.approx(0.0, abs=1e-3)


def test_phase_convention_is_cosine_with_t0_at_first_sample():
    # x = A cos(2π f t + φ) with t = 0 at the first sample; a sine is a cosine at −90°
    t = np.arange(8192) / FS
    (h,) = harmonic_amplitudes(np.sin(2 * np.pi * 17.3 * t), FS, 17.3)
    assert h.phase_deg == pytest.approx(-90.0, abs=1e-6)
    # the same samples said to start at t0 = 0.25 s: phase refers to absolute t = 0
    (h0,) = harmonic_amplitudes(np.sin(2 * np.pi * 17.3 * t), FS, 17.3, t0_s=0.25)
    expected = np.rad2deg(np.angle(np.exp(1j * (-np.pi / 2 - 2 * np.pi * 17.3 * 0.25))))
    assert h0.phase_deg == pytest.approx(expected, abs=1e-6)
    assert h.complex_amplitude == pytest.approx(-1j, abs=1e-9)


def test_phase_relative_to_tacho_pulse():
    # line = A cos(2π h f (t − t_p) + φ_rel): the tacho-referenced phase is φ_rel, for each order
    spin, tp = 23.7, 0.0123
    t = np.arange(20480) / FS
    x = 2.0 * np.cos(2 * np.pi * spin * (t - tp) + 0.4) + 0.5 * np.cos(
        4 * np.pi * spin * (t - tp) - 1.2
    )
    pulses = tacho_pulse_times(_tacho(t, spin, tp), FS)
    hs = harmonic_amplitudes(x, FS, spin, (1.0, 2.0), reference_time_s=pulses[0])
    # the crossing of a linear edge is interpolated exactly: reference to 1e-9 s, phase to 1e-5°
    assert pulses[0] == pytest.approx(tp, abs=1e-9)
    assert hs[0].phase_deg == pytest.approx(np.rad2deg(0.4), abs=1e-5)
    assert hs[1].phase_deg == pytest.approx(np.rad2deg(-1.2), abs=1e-5)


def test_tacho_reference_averages_step_edge_quantisation():
    # a step edge is known to ±half a sample (0.24 ms, i.e. 2° at 24 Hz) per pulse; the fitted
    # intercept over ~240 pulses averages it: std ≈ 2 · (1/fs/√12) / √N ≈ 1.2e-5 s; 5e-5 s bound
    spin, tp = 23.7, 0.0123
    t = np.arange(20480) / FS
    ref = tacho_reference(_square_tacho(t, spin, tp), FS)
    assert ref.reference_time_s == pytest.approx(tp, abs=5e-5)
    assert ref.spin_hz == pytest.approx(spin, rel=1e-5)
    assert ref.pulse_times_s.size == int((t[-1] - tp) * spin) + 1
    assert tacho_reference(_tacho(t, spin, tp), FS, t0_s=10.0).reference_time_s == pytest.approx(
        10.0 + tp, abs=1e-9
    )


def test_multichannel_fields_are_arrays_per_channel():
    t = np.arange(10000) / FS
    x = np.vstack([3.0 * np.cos(2 * np.pi * 11.0 * t), 1.5 * np.cos(2 * np.pi * 11.0 * t + 1.0)])
    (h,) = harmonic_amplitudes(x, FS, 11.0, unit="m/s^2")
    np.testing.assert_allclose(h.amplitude, [3.0, 1.5], rtol=1e-9)
    np.testing.assert_allclose(h.phase_deg, [0.0, np.rad2deg(1.0)], atol=1e-7)
    assert h.unit == "m/s^2"


def test_snr_matches_white_noise_theory():
    # line A in white noise σ over n samples: noise PSD 2σ²/fs, noise amplitude sqrt(2 N0 fs/n),
    # SNR = 10 log10(A² n / (4 σ²)). The noise floor is a median over ~80 Welch bins of 4
    # segments: its spread is ~0.3 dB, so ±1 dB is a 3-sigma bound
    rng = np.random.default_rng(12)
    n, sigma, a, spin = 1 << 16, 0.5, 0.05, 9.77
    t = np.arange(n) / FS
    x = a * np.cos(2 * np.pi * spin * t) + rng.normal(0, sigma, n)
    (h,) = harmonic_amplitudes(x, FS, spin, noise_band_hz=5.0)
    assert h.noise_psd == pytest.approx(2 * sigma**2 / FS, rel=0.25)
    assert h.noise_amplitude == pytest.approx(np.sqrt(4 * sigma**2 / n), rel=0.13)
    assert h.snr_db == pytest.approx(10 * np.log10(a**2 * n / (4 * sigma**2)), abs=1.0)
    # and the amplitude itself is within 4 noise amplitudes (4-sigma of the LS estimate)
    assert abs(h.amplitude - a) < 4 * np.sqrt(4 * sigma**2 / n) / np.sqrt(2)


def test_noise_floor_excludes_the_lines():
    # a strong line and a noise floor: the floor must not be raised by the line's own bins
    rng = np.random.default_rng(1)
    n = 1 << 15
    t = np.arange(n) / FS
    x = 100.0 * np.cos(2 * np.pi * 30.1 * t) + rng.normal(0, 0.01, n)
    (h,) = harmonic_amplitudes(x, FS, 30.1)
    # Hann leakage of a 100-amplitude line is > 2σ²/fs within ±3 bins only; 2× covers the
    # median's spread with one segment
    assert h.noise_psd < 2.0 * 2 * 0.01**2 / FS


# --- streaming ----------------------------------------------------------------------------------


@pytest.mark.parametrize("chunk", [1000, 4096, 17_777])
def test_streaming_harmonics_equal_in_memory(chunk):
    rng = np.random.default_rng(9)
    n, spin = 60_000, 14.2
    t = np.arange(n) / FS + 3.0
    x = np.vstack(
        [
            _lines(t, spin, [(1, 1.0, 0.2), (3, 0.2, -1.0)]) + rng.normal(0, 0.1, n),
            rng.normal(0, 0.1, n),
        ]
    )
    ref = harmonic_amplitudes(x, FS, spin, (1.0, 3.0), t0_s=3.0, noise_nperseg=8192)
    acc = StreamingHarmonics(FS, spin, (1.0, 3.0), t0_s=3.0, noise_nperseg=8192)
    for i in range(0, n, chunk):
        acc.update(x[:, i : i + chunk])
    got = acc.result()
    # same sums in a different order: agreement to rounding (1e-9 relative)
    for g, r in zip(got, ref, strict=True):
        for field in ("amplitude", "phase_deg", "snr_db", "noise_psd", "noise_amplitude"):
            np.testing.assert_allclose(getattr(g, field), getattr(r, field), rtol=1e-9, atol=1e-9)
    # and both recover the absolute-time phase of the first channel's lines (noise 0.1 over
    # 60000 samples: amplitude error ~1e-3, phase ~1e-3 rad; 0.5° is > 5 sigma)
    assert got[0].phase_deg[0] == pytest.approx(np.rad2deg(0.2), abs=0.5)
    assert got[1].amplitude[0] == pytest.approx(0.2, abs=0.005)


def test_spin_frequency_from_tacho():
    # step edges (±half-sample quantisation, 0.24 ms) and noise, over ~760 revolutions: the slope
    # of the fit is good to ~1e-7 relative; 1e-5 is a safe bound
    spin = 37.91
    t = np.arange(40960) / FS
    tacho = _square_tacho(t, spin, 0.0071) + 0.05 * np.random.default_rng(0).normal(size=t.size)
    assert spin_frequency_from_tacho(tacho, FS) == pytest.approx(spin, rel=1e-5)
    assert spin_frequency_from_tacho(-tacho, FS, edge="falling") == pytest.approx(spin, rel=1e-5)


@pytest.mark.parametrize("chunk", [1, 37, 5000])
def test_streaming_tacho_equals_in_memory(chunk):
    # chunk boundaries anywhere, including on an edge: same pulses as the whole-record detector
    spin = 29.3
    t = np.arange(12_000) / FS
    tacho = _tacho(t, spin, 0.004) + 0.2 * np.random.default_rng(2).normal(size=t.size)
    ref = tacho_pulse_times(tacho, FS, threshold=2.5, t0_s=1.0)
    lo, hi = tacho.min(), tacho.max()
    det = StreamingTacho(FS, 2.5, 2.5 - 0.2 * (hi - lo), t0_s=1.0)
    for i in range(0, t.size, chunk):
        det.update(tacho[i : i + chunk])
    np.testing.assert_allclose(det.pulse_times_s, ref, rtol=0, atol=1e-12)
    assert det.result().spin_hz == pytest.approx(spin, rel=1e-5)
    # a falling-edge stream of the inverted channel finds the same pulses
    inv = StreamingTacho(FS, -2.5, -2.5 + 0.2 * (hi - lo), edge="falling", t0_s=1.0)
    inv.update(-tacho)
    np.testing.assert_allclose(inv.pulse_times_s, ref, rtol=0, atol=1e-12)


def _schmitt_reference(x, fs, thr, rearm, t0):
    """Sample-by-sample Schmitt trigger: arm below ``rearm``, fire on the next up-crossing."""
    times, armed = [], False
    for k in range(x.size):
        if k and armed and x[k - 1] < thr <= x[k]:
            times.append(t0 + (k - 1 + (thr - x[k - 1]) / (x[k] - x[k - 1])) / fs)
            armed = False
        if x[k] < rearm:
            armed = True
    return np.array(times)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(3, 3000),
    levels=st.tuples(st.floats(0.2, 0.8), st.floats(0.01, 0.6)),
    cuts=st.lists(st.integers(0, 3000), max_size=6),
)
def test_streaming_tacho_equals_a_sample_by_sample_trigger(seed, n, levels, cuts):
    # the detector works on whole chunks (crossings and rearm samples as index arrays); the
    # reference walks the samples one by one: the same pulses, in any chunking, to rounding
    # of the interpolated fraction (1e-12 s: the same formula, summed in another order)
    rng = np.random.default_rng(seed)
    x = np.cumsum(rng.standard_normal(n)) if seed % 2 else np.sin(0.3 * np.arange(n))
    x = x + 0.3 * rng.standard_normal(n)
    lo, hi = float(x.min()), float(x.max())
    thr = lo + levels[0] * (hi - lo)
    rearm = thr - levels[1] * (hi - lo)
    det = StreamingTacho(FS, thr, rearm, t0_s=0.5)
    for seg in np.split(x, sorted(c for c in cuts if c < n)):
        det.update(seg)
    ref = _schmitt_reference(x, FS, thr, rearm, 0.5)
    assert det.pulse_times_s.shape == ref.shape
    np.testing.assert_allclose(det.pulse_times_s, ref, rtol=0, atol=1e-12)


def test_streaming_tacho_errors():
    with pytest.raises(DspError, match="rearm_level 3.0 must lie on the far side of threshold"):
        StreamingTacho(FS, 2.5, 3.0)
    with pytest.raises(DspError, match="edge must be 'rising' or 'falling'"):
        StreamingTacho(FS, 2.5, 1.0, edge="both")
    with pytest.raises(DspError, match=r"tacho must be one channel \(n,\)"):
        StreamingTacho(FS, 2.5, 1.0).update(np.zeros((2, 5)))


# --- tacho ------------------------------------------------------------------------------------


def test_tacho_spin_uncertainty_matches_the_edge_quantisation():
    spin = 37.91
    t = np.arange(40960) / FS
    tacho = _square_tacho(t, spin, 0.0071) + 0.05 * np.random.default_rng(0).normal(size=t.size)
    # the stated 1σ: edge times scatter uniformly by ±half a sample, σ_t = 1/(fs √12) per pulse;
    # a straight line through m pulses has σ_slope = σ_t √(12 / m³), so σ_f = f² σ_slope
    ref = tacho_reference(tacho, FS)
    m = ref.pulse_times_s.size
    expected = spin**2 * (1 / (FS * np.sqrt(12))) * np.sqrt(12 / m**3)
    assert ref.sigma_hz == pytest.approx(expected, rel=0.3)  # the scatter's own ±~5 %, noise


# --- errors -----------------------------------------------------------------------------------


def test_tacho_errors():
    t = np.arange(4096) / FS
    with pytest.raises(DspError, match=r"tacho channel has 1 once-per-rev pulse\(s\)"):
        spin_frequency_from_tacho(_tacho(t, 0.3, 0.1), FS)
    tacho = _tacho(t, 10.0, 0.0)
    tacho[(t > 0.25) & (t < 0.35)] = 0.0  # one pulse lost
    with pytest.raises(DspError, match="missing or extra pulses"):
        spin_frequency_from_tacho(tacho, FS)
    with pytest.raises(DspError, match="tacho channel is constant"):
        tacho_pulse_times(np.ones(100), FS)
    with pytest.raises(DspError, match="edge must be 'rising' or 'falling'"):
        tacho_pulse_times(tacho, FS, edge="up")
    with pytest.raises(DspError, match=r"tacho must be one channel \(n,\)"):
        tacho_pulse_times(np.zeros((2, 10)), FS)


def test_harmonic_errors():
    t = np.arange(8192) / FS
    x = np.cos(2 * np.pi * 30.0 * t)
    with pytest.raises(DspError, match="order 40 of spin 30 Hz is at 1200 Hz, at or above"):
        harmonic_amplitudes(x, FS, 30.0, (1.0, 40.0))
    with pytest.raises(DspError, match="orders must be positive multiples of the spin, got 0"):
        harmonic_amplitudes(x, FS, 30.0, (0.0,))
    with pytest.raises(DspError, match="orders is empty"):
        harmonic_amplitudes(x, FS, 30.0, ())
    with pytest.raises(DspError, match="orders contain duplicates"):
        harmonic_amplitudes(x, FS, 30.0, (1.0, 1.0))
    with pytest.raises(DspError, match="orders must be a sequence of numbers"):
        harmonic_amplitudes(x, FS, 30.0, 1.0)
    with pytest.raises(DspError, match="cannot be separated in 4 s"):
        harmonic_amplitudes(x, FS, 30.0, (1.0, 1.0 + 1e-9))
    with pytest.raises(DspError, match="holds 0 PSD bins .* need 5: widen noise_band_hz"):
        harmonic_amplitudes(x[:1024], FS, 30.0, noise_band_hz=1.0)
    with pytest.raises(DspError, match="spin_hz must be a positive number"):
        harmonic_amplitudes(x, FS, -3.0)
    acc = StreamingHarmonics(FS, 30.0)
    with pytest.raises(DspError, match="have seen no samples"):
        acc.result()
    acc.update(x[:5])
    acc.update(np.zeros(0))  # empty chunks are ignored
    with pytest.raises(DspError, match=r"chunk has shape \(2, 5\), unlike the earlier chunks"):
        acc.update(np.zeros((2, 5)))
    acc3 = StreamingHarmonics(FS, 30.0, (1.0, 2.0, 3.0))
    acc3.update(x[:5])
    with pytest.raises(DspError, match="5 samples cannot fit 3 orders"):
        acc3.result()


def test_design_phasors_match_direct_trigonometry():
    # the design's phasors (products of three evaluated ones, phases in cycles mod 1) against
    # cos/sin of 2π f t with the phase f t in extended precision (np.longdouble, reduced mod
    # 1 cycle): tolerance 1e-14 absolute on values of modulus 1 (a few ulps of the three
    # products) plus the rounding of a double phase f t itself (2π eps × cycles: any float64
    # evaluation has it; measured ≤ 1.2e-14 with 100 cycles at t0).
    from mvtest.dsp.harmonics import StreamingHarmonics

    h = StreamingHarmonics(1024.0, 50.0986, (0.5, 1.0, 2.0, 3.0, 5.4), t0_s=0.37)
    f = h._fit_hz.astype(np.longdouble)
    for i0, m in ((0, 1), (0, 7), (0, 4096), (123_456, 5000)):
        a = h._design(i0, m)
        t = np.longdouble(0.37) + (i0 + np.arange(m, dtype=np.longdouble)) / np.longdouble(1024)
        cyc = np.outer(t, f) % 1
        ref_c = np.cos(2 * np.pi * cyc.astype(float))
        ref_s = np.sin(2 * np.pi * cyc.astype(float))
        tol = 1e-14 + 2 * np.pi * np.finfo(float).eps * float(np.max(np.outer(t, f)))
        assert np.all(a[:, 0] == 1.0)
        assert np.max(np.abs(a[:, 1::2] - ref_c)) < tol
        assert np.max(np.abs(a[:, 2::2] - ref_s)) < tol


# --- the long-record noise floor (issue 9: non-overlapping segments of the cheapest length) ------


def test_noise_welch_plan_lengths_and_threshold():
    from mvtest.dsp.harmonics import LONG_NOISE_SEGMENTS, noise_welch_plan

    # 10 kHz, 5 Hz band: 40 bins need 80,000 samples -> 2^17 (half overlap) or 5 × 2^14 = 81,920
    assert noise_welch_plan(10_000.0, 5.0, 6_000_000) == (81_920, 0.0)
    assert noise_welch_plan(10_000.0, 5.0, 1_000_000) == (131_072, 0.5)
    edge = LONG_NOISE_SEGMENTS * 81_920
    assert noise_welch_plan(10_000.0, 5.0, edge) == (81_920, 0.0)
    assert noise_welch_plan(10_000.0, 5.0, edge - 1) == (131_072, 0.5)
    # where the power of two is the cheaper length it is kept; short records are capped
    assert noise_welch_plan(FS, 5.0, 1 << 20) == (16_384, 0.0)
    assert noise_welch_plan(FS, 5.0, 5000) == (5000, 0.5)
    # every plan keeps >= 40 bins across the band
    for band in (0.7, 3.3, 5.0, 17.0, 101.0):
        nper, _ = noise_welch_plan(FS, band, 1 << 26)
        assert band / (FS / nper) >= 40.0


def _long_noise(seed, n, channels, sigma):
    return np.random.default_rng(seed).normal(0.0, sigma, (channels, n))


def test_long_record_noise_floor_matches_white_noise_theory():
    # white noise σ: one-sided PSD N0 = 2σ²/fs and noise amplitude sqrt(2 N0 / T), T = n/fs.
    # 700,000 samples at 2048 Hz, spin 9.77 Hz (band 4.885 Hz): the plan takes 34
    # non-overlapping Kaiser segments of 20,480 (ν = 68 per bin), ~48 bins across the band of
    # which 13 are the line's excluded main lobe. The median of nb bins of χ²_ν/ν has relative
    # sd sqrt(π/2) sqrt(2/ν) / sqrt(nb_eff), nb_eff = nb / ENBW (2.16 bins: neighbours are
    # correlated): ~0.065; six channels average it to ~0.027. Tolerances: 4 sd.
    from mvtest.dsp.harmonics import noise_welch_plan
    from mvtest.dsp.spectra import enbw_hz

    n, sigma, spin, ch = 700_000, 0.3, 9.77, 6
    nper, overlap = noise_welch_plan(FS, spin / 2, n)
    assert (nper, overlap) == (20_480, 0.0)
    x = _long_noise(5, n, ch, sigma)
    (h,) = harmonic_amplitudes(x, FS, spin)
    n0 = 2 * sigma**2 / FS
    nu = 2 * (n // nper)
    df = FS / nper
    nb = int(spin / 2 / df) - 13
    enbw_bins = enbw_hz(("kaiser", 14.0), nper, FS) / df
    sd = np.sqrt(np.pi / 2) * np.sqrt(2 / nu) / np.sqrt(nb / enbw_bins)
    np.testing.assert_allclose(h.noise_psd, n0, rtol=4 * sd)
    assert np.mean(h.noise_psd) == pytest.approx(n0, rel=4 * sd / np.sqrt(ch))
    np.testing.assert_allclose(h.noise_amplitude, np.sqrt(2 * n0 * FS / n), rtol=2 * sd)
    # the streaming accumulator with the same plan gives the same floor (same sums, rounding)
    acc = StreamingHarmonics(FS, spin, noise_nperseg=nper, noise_overlap=overlap)
    for i in range(0, n, 65_536):
        acc.update(x[:, i : i + 65_536])
    (hs,) = acc.result()
    np.testing.assert_allclose(hs.noise_psd, h.noise_psd, rtol=1e-9)


def test_long_record_noise_floor_is_not_raised_by_a_strong_sine_beside_the_band():
    # A sine 10 bins past the band's edge, ~88 dB above the floor bins, not a fitted line (so not
    # excluded). Its Kaiser leakage into the band (measured alone through the same Welch) is
    # below -117 dB of its peak; and whatever it is, each band bin of the averaged PSD of
    # noise + sine differs from the noise alone's by at most 2 sqrt(r) + r relative (Cauchy-
    # Schwarz on the segment-averaged cross term), r the largest ratio of the sine's to the
    # noise's power over the band bins; a median of values each moved by at most that moves by
    # at most that: the bound on the floor's change.
    from mvtest.dsp.harmonics import NOISE_WINDOW, noise_welch_plan
    from mvtest.dsp.spectra import StreamingWelch

    n, sigma, spin = 700_000, 1e-4, 9.77
    nper, overlap = noise_welch_plan(FS, spin / 2, n)
    t = np.arange(n) / FS
    df = FS / nper
    f_sine = spin + spin / 4 + 10 * df
    sine = 0.05 * np.cos(2 * np.pi * f_sine * t + 0.4)
    noise = _long_noise(8, n, 1, sigma)[0]
    (h0,) = harmonic_amplitudes(noise, FS, spin)
    (h1,) = harmonic_amplitudes(noise + sine, FS, spin)

    def welch(v):
        acc = StreamingWelch(FS, nperseg=nper, window=NOISE_WINDOW, overlap=overlap)
        acc.update(v)
        return acc.result()

    ps, pn = welch(sine), welch(noise)
    f = ps.frequency_hz
    band = (np.abs(f - spin) <= spin / 4) & (np.abs(f - spin) > 6 * df)
    assert 10 * np.log10(ps.values.max() / np.median(pn.values[band])) > 85.0
    assert ps.values[band].max() < 10 ** (-11.7) * ps.values.max()
    r = float(np.max(ps.values[band] / pn.values[band]))
    assert abs(h1.noise_psd / h0.noise_psd - 1.0) <= 2 * np.sqrt(r) + r
    assert 2 * np.sqrt(r) + r < 0.05  # the bound itself: the sine moves the floor < 5 %


def test_streaming_harmonics_mix_equals_fitting_the_combined_rows():
    # lines fitted to L @ channels from the channels' own sums and transforms (all linear):
    # the same amplitudes, phases and noise floors as fitting the combined rows, to rounding
    # (1e-9 relative: the solve of the normal equations)
    rng = np.random.default_rng(21)
    n, spin = 80_000, 12.3
    t = np.arange(n) / FS
    ch = np.vstack(
        [
            _lines(t, spin, [(1, 1.0, 0.3), (2, 0.2, 1.0)]) + rng.normal(0, 0.05, n),
            _lines(t, spin, [(1, 0.4, -0.5)]) + rng.normal(0, 0.05, n),
        ]
    )
    mix = np.array([[0.6, 0.4], [2.0, -1.0], [1.0, 0.0], [0.0, 1.0]])
    kw = dict(noise_nperseg=8192, noise_overlap=0.0)
    a = StreamingHarmonics(FS, spin, (1.0, 2.0), mix=mix, **kw)
    b = StreamingHarmonics(FS, spin, (1.0, 2.0), **kw)
    for i in range(0, n, 10_000):
        a.update(ch[:, i : i + 10_000])
        b.update((mix @ ch)[:, i : i + 10_000])
    for ha, hb in zip(a.result(), b.result(), strict=True):
        for field in ("amplitude", "snr_db", "noise_psd", "noise_amplitude"):
            np.testing.assert_allclose(getattr(ha, field), getattr(hb, field), rtol=1e-9)
        np.testing.assert_allclose(ha.phase_deg, hb.phase_deg, atol=1e-7)
    with pytest.raises(DspError, match=r"the mix needs \(2, m\) chunks"):
        StreamingHarmonics(FS, spin, mix=mix).update(ch[0])
