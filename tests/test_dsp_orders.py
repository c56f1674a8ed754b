"""Order analysis of sweeps (mvtest.dsp.orders) against closed forms and synthetic chirps.

The reference record is a coast-down with a known phase law: the spin decays exponentially,
``f(t) = f0 e^{−t/τ}``, so ``θ(t) = 2π f0 τ (1 − e^{−t/τ})`` in closed form; its orders are
``A cos(o θ + φ)`` with known A and φ. The issue's targets are the tolerances: order amplitude
within 1 %, phase within 1°, speed within 0.05 % (tacho) and 0.1 % (vibration).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mvtest.dsp import orders as O
from mvtest.dsp._common import DspError

FS = 10_000.0
F0 = 110.0  # Hz (6600 rpm)
TAU = 60.0  # s
T = 40.0  # s: 110 → 56 Hz


def _theta(t):
    return 2 * np.pi * F0 * TAU * (1 - np.exp(-t / TAU))


def _speed(t):
    return F0 * np.exp(-t / TAU)


def _tacho(theta, rise_rev=0.004):
    """Pulse 0.3 rev wide; rising edge (50 % level) at θ = 0 mod 2π; tanh edges.

    (SNR of the record: lines of 0.5-2 against white noise of 0.01 rms; in a Hann block of
    N = 512 samples the noise on an amplitude is 0.01 √(3/N) ≈ 8e-4, 0.15 % of the 3× line.)
    """
    ph = (theta / (2 * np.pi) + 0.5) % 1.0 - 0.5

    def sig(u):
        return 0.5 * (1 + np.tanh(u))

    return sig(ph / rise_rev) - sig((ph - 0.3) / rise_rev)


@pytest.fixture(scope="module")
def record():
    t = np.arange(int(FS * T)) / FS
    th = _theta(t)
    rng = np.random.default_rng(12)
    x = np.vstack(
        [
            2.0 * np.cos(th + 0.3)
            + 0.5 * np.cos(3 * th - 1.0)
            + 0.01 * rng.standard_normal(t.size),
            1.0 * np.cos(2 * th + 2.0) + 0.01 * rng.standard_normal(t.size),
        ]
    )
    return t, th, x


def _exact_profile():
    tk = np.arange(0.0, T + 0.01, 0.01)
    return O.SpeedProfile(tk, _theta(tk), _speed(tk), np.zeros(tk.size), "exact")


def _wrap_deg(d):
    return (np.asarray(d) + 180.0) % 360.0 - 180.0


def test_profile_hermite_reproduces_the_closed_form_phase_law():
    # knots every 10 ms on an exponential: cubic Hermite error ~ h⁴ θ''''/384 ≪ 1e-6 rad
    p = _exact_profile()
    t = np.linspace(0.0, T, 10_001)
    assert np.max(np.abs(p.angle_at(t) - _theta(t))) < 1e-6
    assert np.max(np.abs(p.speed_at(t) / _speed(t) - 1)) < 1e-7
    # mean rate = least-squares slope of the knots' speeds (closed form checked by polyfit)
    assert p.rate_hz_s == pytest.approx(np.polyfit(p.time_s, p.speed_hz, 1)[0], rel=1e-9)


@pytest.mark.parametrize("rise_rev", [0.0005, 0.004])
def test_speed_from_tacho_within_0_05_percent(record, rise_rev):
    # 0.0005 rev: edges far sharper than a sample (worst case: ±½-sample timing of each edge)
    t, th, _ = record
    prof = O.speed_from_tacho(_tacho(th, rise_rev), FS)
    tt = np.linspace(1.0, T - 1.0, 2000)
    err = prof.speed_at(tt) / _speed(tt) - 1
    assert np.max(np.abs(err)) < 5e-4  # the tacho target
    assert prof.source == "tacho"
    # angle origin: the first detected rising edge is at a whole revolution of the truth
    d = prof.angle_at(tt) - _theta(tt)
    assert np.max(np.abs(d - 2 * np.pi * np.round(np.median(d) / (2 * np.pi)))) < math.radians(1)
    # the quoted 1σ is the right size: the errors are within 5σ nearly everywhere
    sig = prof.sigma_at(tt)
    assert np.mean(np.abs(err * _speed(tt)) < 5 * sig) > 0.95


def test_speed_from_tacho_two_pulses_per_rev(record):
    t, th, _ = record
    tacho = np.maximum(_tacho(th), _tacho(th + np.pi))  # edges at 0 and π
    prof = O.speed_from_tacho(tacho, FS, pulses_per_rev=2)
    tt = np.linspace(1.0, T - 1.0, 500)
    assert np.max(np.abs(prof.speed_at(tt) / _speed(tt) - 1)) < 5e-4


def test_speed_from_tacho_chunked_equals_whole(record):
    t, th, _ = record
    tacho = _tacho(th)
    a = O.speed_from_tacho(tacho, FS)
    b = O.speed_from_tacho(tacho, FS, chunk_samples=7919)
    np.testing.assert_allclose(a.speed_hz, b.speed_hz, rtol=1e-12)


def test_rising_edges_equal_the_streaming_schmitt_trigger(record):
    # the vectorised trigger against mvtest.dsp.harmonics' pulse-by-pulse one, on a noisy
    # tacho whose edges chatter about the threshold (the hysteresis must drop the chatter)
    from mvtest.dsp.harmonics import StreamingTacho

    t, th, _ = record
    rng = np.random.default_rng(5)
    tacho = _tacho(th, 0.02) + 0.03 * rng.standard_normal(t.size)
    det = StreamingTacho(FS, 0.5, 0.3)
    det.update(tacho)
    for chunk in (1 << 20, 4099, 97):
        got = O._rising_edges(tacho, FS, 0.5, 0.3, chunk)
        np.testing.assert_array_equal(got, det.pulse_times_s)
    assert det.pulse_times_s.size == pytest.approx(_theta(T) / (2 * np.pi), abs=2)


def test_speed_from_tacho_refuses_a_missed_pulse(record):
    t, th, _ = record
    tacho = _tacho(th)
    k = int(20.0 * FS)
    tacho[k : k + int(FS / _speed(20.0))] = 0.0  # one revolution without its pulse
    with pytest.raises(DspError, match="missed or spurious pulse"):
        O.speed_from_tacho(tacho, FS)


def test_speed_from_tacho_bad_input():
    with pytest.raises(DspError, match="constant"):
        O.speed_from_tacho(np.zeros(1000), FS)
    with pytest.raises(DspError, match="pulses; the speed fit needs"):
        O.speed_from_tacho(_tacho(_theta(np.arange(2000) / FS)), FS)
    with pytest.raises(DspError, match="pulses_per_rev"):
        O.speed_from_tacho(np.zeros(10), FS, pulses_per_rev=0)
    with pytest.raises(DspError, match="smoothing_pulses"):
        O.speed_from_tacho(np.zeros(10), FS, smoothing_pulses=3)


def test_speed_from_vibration_within_0_1_percent(record):
    # the 1× line (2.0) is the strongest; 2× and 3× and noise are present on the channel
    t, th, x = record
    y = x[0] + 0.8 * np.cos(2 * th + 1.0)
    prof = O.speed_from_vibration(y, FS, order=1, speed_range_hz=(40.0, 120.0))
    tt = np.linspace(2.0, T - 2.0, 1000)
    err = prof.speed_at(tt) / _speed(tt) - 1
    assert np.max(np.abs(err)) < 1e-3  # the vibration-only target
    assert prof.source == "vibration"
    # following the 2× line gives the same spin
    p2 = O.speed_from_vibration(x[1], FS, order=2, speed_range_hz=(40.0, 120.0))
    assert np.max(np.abs(p2.speed_at(tt) / _speed(tt) - 1)) < 1e-3


def test_speed_from_vibration_bad_input(record):
    t, th, x = record
    with pytest.raises(DspError, match="low < high"):
        O.speed_from_vibration(x[0], FS, speed_range_hz=(50.0, 40.0))
    with pytest.raises(DspError, match="Nyquist"):
        O.speed_from_vibration(x[0], FS, order=100, speed_range_hz=(40.0, 120.0))
    with pytest.raises(DspError, match="leaves the speed range"):
        O.speed_from_vibration(x[0], FS, speed_range_hz=(80.0, 120.0))
    with pytest.raises(DspError, match="frames of"):
        O.speed_from_vibration(x[0, :8000], FS, speed_range_hz=(40.0, 120.0))


def test_cot_amplitude_and_phase_of_a_known_chirp(record):
    t, th, x = record
    prof = O.speed_from_tacho(_tacho(th), FS)
    tr = O.computed_order_tracking(x, FS, prof, [1, 2, 3])
    keep = (tr.time_s > 1) & (tr.time_s < T - 1)
    # amplitude: 1 % (issue); phase: 1° (issue) for 1× and 2×; the tacho's angle error
    # (≈0.3° at 110 Hz from ±½-sample edges) grows with the order: 3× within 1.5°
    for ch, k, amp, ph, tol in (
        (0, 0, 2.0, 0.3, 1.0),
        (1, 1, 1.0, 2.0, 1.0),
        (0, 2, 0.5, -1.0, 1.5),
    ):
        a = tr.amplitude[ch, k, keep]
        assert np.max(np.abs(a / amp - 1)) < 0.01
        assert np.max(np.abs(_wrap_deg(tr.phase_deg[ch, k, keep] - math.degrees(ph)))) < tol
    # block speed: the profile at the block centre
    np.testing.assert_allclose(tr.speed_hz[keep], _speed(tr.time_s[keep]), rtol=5e-4)
    # an order absent from a channel reads ~ noise only
    assert np.max(tr.amplitude[1, 0, keep]) < 0.01


def test_cot_chunking_does_not_change_results(record):
    t, th, x = record
    p = _exact_profile()
    a = O.computed_order_tracking(x, FS, p, [1, 3])
    b = O.computed_order_tracking(x, FS, p, [1, 3], chunk_samples=3001)
    np.testing.assert_allclose(a.amplitude, b.amplitude, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a.time_s, b.time_s, rtol=1e-12)


def test_cot_batches_of_blocks_do_not_change_results(record, monkeypatch):
    # the 400 blocks of the record are resampled and transformed in batches (256 by default:
    # the closed-form tests above span two); batches of 7 give the same tracks and map
    # (1e-14 relative: the same arithmetic per block, FFT batching aside)
    t, th, x = record
    p = _exact_profile()
    a = O.computed_order_tracking(x, FS, p, [1, 3])
    monkeypatch.setattr(O, "_COT_BATCH_BLOCKS", 7)
    b = O.computed_order_tracking(x, FS, p, [1, 3])
    assert a.time_s.size > 256
    for f in ("amplitude", "phase_deg", "map_mean_square"):
        np.testing.assert_allclose(getattr(a, f), getattr(b, f), rtol=1e-14, atol=1e-14)


def test_order_map_parseval(record):
    # noise-free orders: each block's order bins sum to the block's mean square, Σ A²/2
    t, th, _ = record
    x = 2.0 * np.cos(th + 0.3) + 0.5 * np.cos(3 * th - 1.0)
    tr = O.computed_order_tracking(x, FS, _exact_profile(), [1])
    total = np.nansum(tr.map_mean_square[0], axis=-1)[tr.map_count > 0]
    # (linear interpolation's sinc² loss undone; what is left: its images, ≤ (f/fs)⁴-small,
    # and the Hann-weighted mean square of a block of a slowly chirping line)
    np.testing.assert_allclose(total, 2.0**2 / 2 + 0.5**2 / 2, rtol=2e-4)
    assert tr.map_orders[8] == 1.0 and tr.map_count.sum() == tr.time_s.size


def test_cot_bad_orders(record):
    t, th, x = record
    p = _exact_profile()
    with pytest.raises(DspError, match="multiples of 1/revs_per_block"):
        O.computed_order_tracking(x, FS, p, [1.1])
    with pytest.raises(DspError, match="samples_per_rev"):
        O.computed_order_tracking(x, FS, p, [40])
    with pytest.raises(DspError, match="positive numbers"):
        O.computed_order_tracking(x, FS, p, [-1])
    with pytest.raises(DspError, match="fewer than 8 revolutions"):
        O.computed_order_tracking(x[:, :100], FS, p, [1])


def test_rpm_frequency_map_parseval(record):
    # Σ PSD Δf of each bin = mean over its frames of Σ(w x)²/Σw² (computed here frame by frame)
    t, th, x = record
    p = _exact_profile()
    m = O.rpm_frequency_map(x[0], FS, p, nperseg=2048, chunk_frames=7)
    df = m.frequency_hz[1]
    hop, w = 1024, O._hann(2048)
    starts = np.arange((x.shape[1] - 2048) // hop + 1) * hop
    spd = p.speed_at((starts + 1024) / FS)
    idx = np.searchsorted(m.speed_edges_hz, spd, side="right") - 1
    ms = np.array([np.sum((w * x[0, s : s + 2048]) ** 2) / np.sum(w * w) for s in starts])
    for j in np.flatnonzero(m.count)[:10]:
        assert np.sum(m.psd[0, j]) * df == pytest.approx(ms[idx == j].mean(), rel=1e-10)
    assert m.count.sum() == starts.size


def test_vold_kalman_response_closed_form():
    # constant speed: a line Δ off the order comes out scaled by vold_kalman_response(Δ)
    fs, f, bw = 2000.0, 30.0, 0.5
    t = np.arange(int(fs * 200)) / fs
    tk = np.array([0.0, 100.0, 200.0])
    prof = O.SpeedProfile(tk, 2 * np.pi * f * tk, np.full(3, f), np.zeros(3), "exact")
    for p in (2, 3):
        for delta in (0.0, 0.25, 0.5, 1.0):
            x = np.cos(2 * np.pi * (f + delta) * t)
            env = O.vold_kalman_order(x, fs, prof, 1.0, bandwidth_hz=bw, difference_order=p)
            mid = (env.time_s > 50) & (env.time_s < 150)
            want = float(O.vold_kalman_response(delta, bw, fs, p))
            assert np.median(np.abs(env.envelope[mid])) == pytest.approx(want, abs=2e-3)
    # the bandwidth is the −3 dB point of the banded part; the decimator (3 boxcars at
    # fs/q = 40 B) adds a droop of 3 (π/40)²/6 = 0.31 % there
    assert float(O.vold_kalman_response(bw, bw, fs)) == pytest.approx(2**-0.5, rel=5e-3)


def test_vold_kalman_amplitude_and_phase_of_a_known_chirp(record):
    t, th, x = record
    prof = O.speed_from_tacho(_tacho(th, 0.002), FS)
    for ch, o, amp, ph in ((0, 1.0, 2.0, 0.3), (1, 2.0, 1.0, 2.0), (0, 3.0, 0.5, -1.0)):
        for p in (2, 3):
            env = O.vold_kalman_order(x[ch], FS, prof, o, bandwidth_hz=1.0, difference_order=p)
            e = env.at(np.linspace(2.0, T - 2.0, 500))
            assert np.max(np.abs(np.abs(e) / amp - 1)) < 0.01
            assert np.max(np.abs(_wrap_deg(np.degrees(np.angle(e)) - math.degrees(ph)))) < 1.0


def test_vold_kalman_bad_input(record):
    t, th, x = record
    p = _exact_profile()
    with pytest.raises(DspError, match="difference_order"):
        O.vold_kalman_order(x[0], FS, p, 1.0, difference_order=4)
    with pytest.raises(DspError, match="bandwidth_hz"):
        O.vold_kalman_order(x[0], FS, p, 1.0, bandwidth_hz=-1)
    with pytest.raises(DspError, match="Vold-Kalman at"):
        O.vold_kalman_order(x[0, :1000], FS, p, 1.0)
    with pytest.raises(DspError, match="one channel"):
        O.vold_kalman_order(x, FS, p, 1.0)
    with pytest.raises(DspError, match="quarter of the rate"):
        O.vold_kalman_weight(300.0, 1000.0, 2)


# -- the sweep rate's effect on a resonance ----------------------------------------------------

FN, ZETA, C_IMB = 50.0, 0.03, 1e-3  # mode at 3000 rpm, 3 % damping; force C f² (N, f in Hz)


def _sdof_sweep(f_start, f_end, duration, fs=10_000.0):
    """1× track of an SDOF mount's transmitted force through a linear sweep, time-stepped.

    Independent of the FFT convolution under test: the transmissibility is discretised by the
    bilinear transform (scipy.signal, test-only) and run as a recursive filter on the real
    forcing ``C f² cos θ``, after 5 s at the start speed. At 10 kHz the bilinear warping moves
    the 50 Hz mode by (π fn/fs)²/3 = 8e-5 (0.25 rpm), far inside the 10 rpm target.
    """
    from scipy import signal

    al = (f_end - f_start) / duration
    t = np.arange(int(fs * duration)) / fs
    th = 2 * np.pi * (f_start * t + 0.5 * al * t * t)
    wn = 2 * np.pi * FN
    b, a = signal.bilinear([2 * ZETA * wn, wn * wn], [1, 2 * ZETA * wn, wn * wn], fs)
    tp = np.arange(int(fs * 5)) / fs - 5
    u = np.concatenate(
        [
            C_IMB * f_start**2 * np.cos(2 * np.pi * f_start * tp),
            C_IMB * (f_start + al * t) ** 2 * np.cos(th),
        ]
    )
    y = signal.lfilter(b, a, u)[tp.size :]
    tk = np.arange(0.0, duration + 0.005, 0.005)
    prof = O.SpeedProfile(
        tk,
        2 * np.pi * (f_start * tk + 0.5 * al * tk * tk),
        f_start + al * tk,
        np.zeros(tk.size),
        "x",
    )
    tr = O.computed_order_tracking(y, fs, prof, [1])
    return prof, tr


def _steady_peak_rpm():
    from mvtest.dsp.campaign import _peak_ratio

    # closed form: the transmitted-force curve's maximum, fn r*(ζ) (a cubic's root)
    return 60.0 * FN * _peak_ratio(ZETA)


@pytest.mark.parametrize(
    ("f_start", "f_end", "duration", "min_shift_rpm"),
    [(80.0, 20.0, 120.0, 0.0), (80.0, 20.0, 8.0, 30.0), (20.0, 80.0, 8.0, 30.0)],
)
def test_sweep_critical_speed_corrected_within_10_rpm(f_start, f_end, duration, min_shift_rpm):
    prof, tr = _sdof_sweep(f_start, f_end, duration)
    r = O.sweep_critical_speed(prof, tr.time_s, tr.speed_hz, tr.amplitude[0, 0], 8)
    truth = _steady_peak_rpm()
    assert abs(60 * r.speed_hz - truth) < 10.0  # the target
    assert r.reliable and r.note == ""
    shift = 60 * r.uncompensated_hz - truth
    assert abs(shift) >= min_shift_rpm  # a fast sweep moves the peak …
    if min_shift_rpm:
        # … late: below the critical speed coasting down, above it running up; and lower
        assert np.sign(shift) == np.sign(f_end - f_start)
        assert r.shift_hz == pytest.approx(r.uncompensated_hz - r.speed_hz)
        assert r.peak_ratio < 0.97
    # the corrected value's 1σ covers the error (with the model term, 10 % of the shift)
    assert abs(60 * r.speed_hz - truth) < 3 * 60 * r.speed_sigma_hz + 1.0
    assert r.damping_ratio == pytest.approx(ZETA, rel=0.05)


def test_sweep_critical_speed_flags_a_too_fast_sweep():
    prof, tr = _sdof_sweep(80.0, 20.0, 2.0)
    r = O.sweep_critical_speed(prof, tr.time_s, tr.speed_hz, tr.amplitude[0, 0], 8)
    assert not r.reliable
    assert r.rate_parameter > O.SWEEP_RATE_LIMIT
    assert "sweep too fast for a reliable correction" in r.note


def test_imbalance_sweep_track_is_the_steady_curve_when_slow():
    # closed form: at a very slow sweep the tracked amplitude is C f² |H(f)|
    from mvtest.dsp.campaign import transmitted_imbalance_response

    tk = np.arange(0.0, 2000.0, 1.0)
    prof = O.SpeedProfile(tk, 2 * np.pi * (80 * tk - 0.015 * tk * tk), 80 - 0.03 * tk, 0 * tk, "x")
    tc = np.linspace(10.0, 1900.0, 300)
    got = O.imbalance_sweep_track(prof, tc, 8, C_IMB, FN, ZETA)
    want = transmitted_imbalance_response(prof.speed_at(tc), C_IMB, FN, ZETA)
    np.testing.assert_allclose(got, want, rtol=5e-3)


def test_vold_kalman_long_record_solver_agrees_with_the_numpy_one(record, monkeypatch):
    """Above _VK_NUMPY_ROWS envelope samples the banded system goes to scipy.linalg (LAPACK's
    Cholesky): forced here on a short record, the envelopes equal the numpy LDLᵀ's to
    ~cond(A)·ε. cond(A) ≤ 1 + 16 r² (the 2nd difference's DᵀD has norm ≤ 16); the tolerance is
    16 × cond · ε relative to the envelope's peak."""
    t, th, x = record
    prof = O.speed_from_tacho(_tacho(th, 0.002), FS)
    fast = O.vold_kalman_orders(x, FS, prof, (1.0, 2.0))
    monkeypatch.setattr(O, "_VK_NUMPY_ROWS", 0)

    def not_here(*a, **k):
        raise AssertionError("the numpy solver was used above the row limit")

    monkeypatch.setattr(O, "solveh_banded_upper", not_here)
    slow = O.vold_kalman_orders(x, FS, prof, (1.0, 2.0))
    q = O._vk_decimation(FS, 1.0)
    cond = 1.0 + 16.0 * O.vold_kalman_weight(1.0, FS / q, 2)
    for ch_f, ch_s in zip(fast, slow, strict=True):
        for a, b in zip(ch_f, ch_s, strict=True):
            peak = np.max(np.abs(b.envelope))
            assert np.max(np.abs(a.envelope - b.envelope)) <= 16 * cond * 2.2e-16 * peak


def test_angle_at_outside_the_knots_is_the_end_speeds_line():
    """Outside its knots the profile's angle is the end knot's angle + 2π f_end (t − t_end)
    (closed form), at those times only; inside, the Hermite values; any shape of ``t`` is kept
    (scalar, 1-D, 2-D). Tolerance 1e-12 rad: one product and sum of O(10) rad."""
    p = O.SpeedProfile(
        np.array([0.0, 1.0, 2.0]),
        np.array([0.0, 6.5, 13.5]),
        np.array([1.0, 1.1, 1.2]),
        np.zeros(3),
        O.SOURCE_TACHO,
    )
    t = np.array([[-1.5, 0.25], [2.75, 1.5]])
    got = p.angle_at(t)
    assert got.shape == t.shape
    assert abs(got[0, 0] - (0.0 + 2 * np.pi * 1.0 * -1.5)) < 1e-12
    assert abs(got[1, 0] - (13.5 + 2 * np.pi * 1.2 * 0.75)) < 1e-12
    inside = p.angle_at(np.array([0.25, 1.5]))
    assert np.array_equal(got[:, 1], inside)
    assert np.shape(p.angle_at(-1.0)) == () and abs(float(p.angle_at(-1.0)) + 2 * np.pi) < 1e-12
    assert abs(float(p.angle_at(3.0)) - (13.5 + 2 * np.pi * 1.2)) < 1e-12
