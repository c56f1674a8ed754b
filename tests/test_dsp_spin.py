"""mvtest.dsp.spin: the spin from the vibration (comb + joint fit), against synthetic lines."""

from __future__ import annotations

import numpy as np
import pytest

from mvtest.dsp import DspError, StreamingSpin, estimate_spin, harmonic_amplitudes
from mvtest.dsp.spin import MIN_REVOLUTIONS, hann_dtft

FS = 1024.0
N = 8 * 1024 + 37  # 8.04 s: 300 rpm is 40.2 revolutions, and no line sits on a bin
SPIN = 5.0 * 1.0123456789  # 303.7 rpm: 0.69 bins off the nearest bin
ORDERS = (0.5, 1.0, 2.0, 3.0, 5.4)
# (order, amplitude, phase rad): the 0.5× twice the 1×, and a non-integer 5.4× order
LINES = ((0.5, 2.0, 0.4), (1.0, 1.0, -1.2), (2.0, 0.5, 2.0), (3.0, 0.3, -2.9), (5.4, 0.2, 1.1))


def _signal(spin, lines, n=N, offset=3.0):
    t = np.arange(n) / FS
    return offset + sum(a * np.cos(2 * np.pi * o * spin * t + p) for o, a, p in lines)


def test_hann_dtft_equals_the_direct_sum():
    # closed form (three Dirichlet kernels) against the defining sum: rounding only
    n = 1001
    k = np.arange(n)
    w = 0.5 - 0.5 * np.cos(2 * np.pi * k / (n - 1))
    nu = np.array([0.0, 0.37, 12.5, 300.1, -7.3, 511.9])
    for p in (1, 2):
        direct = np.array([np.sum(w**p * np.exp(-2j * np.pi * v * k / FS)) for v in nu])
        np.testing.assert_allclose(hann_dtft(nu, FS, n, power=p), direct, rtol=0, atol=1e-10)


def test_off_bin_multi_order_with_a_strong_subharmonic_is_exact():
    # noise-free: the model (windowed-sinusoid kernels + mean) is exact, so the fit is exact to
    # rounding; 1e-7 relative is the target (the 1× peak alone missed it by ~1e-4)
    x = np.vstack([_signal(SPIN, LINES), -0.6 * _signal(SPIN, LINES, offset=-9.0)])
    est = estimate_spin(x, FS, 5.0, ORDERS)
    assert est.spin_hz == pytest.approx(SPIN, rel=1e-7)
    assert est.extra_lines_hz == () and est.sigma_hz < 1e-9
    # every line's phase at the estimated spin: within 0.02° (time-domain LS, exact lines)
    hs = harmonic_amplitudes(x[0], FS, est.spin_hz, ORDERS)
    for h, (o, a, p) in zip(hs, LINES, strict=True):
        assert h.order == o and h.amplitude == pytest.approx(a, rel=1e-6)
        assert abs((h.phase_deg - np.rad2deg(p) + 180) % 360 - 180) < 0.02


@pytest.mark.parametrize("side", [1.5, -1.5])
def test_equal_amplitude_line_one_and_a_half_bins_from_the_1x_is_resolved(side):
    # a motor line as strong as the 1×, 1.5 record bins away (inside the Hann main lobe): the
    # largest bin sits between the two; the fit includes it as a line of its own
    df = FS / N
    motor = SPIN + side * df
    lines = ((1.0, 1.0, 0.3), (2.0, 0.5, 0.0), (3.0, 0.3, 2.0))
    t = np.arange(N) / FS
    x = _signal(SPIN, lines) + np.cos(2 * np.pi * motor * t + 1.1)
    est = estimate_spin(x, FS, 5.0, ORDERS)
    assert est.spin_hz == pytest.approx(SPIN, rel=1e-4)  # the 0.01 %
    assert est.extra_lines_hz == pytest.approx((motor,), rel=1e-6)
    h1 = harmonic_amplitudes(x, FS, est.spin_hz, ORDERS, extra_hz=est.extra_lines_hz)[1]
    assert h1.amplitude == pytest.approx(1.0, rel=0.01)  # the 1 %
    # without the extra line the least-squares 1× absorbs part of the motor line
    bad = harmonic_amplitudes(x, FS, est.spin_hz, ORDERS)[1]
    assert abs(bad.amplitude - 1.0) > 0.05


def test_stated_uncertainty_matches_the_scatter_over_seeds():
    # white noise of 0.3 (lines 1 … 0.2): over 40 seeds the rms error and the mean stated σ
    # agree; a ratio within 0.7–1.4 (the rms of 40 draws scatters by ±11 %, 1σ)
    rng = np.random.default_rng(7)
    clean = _signal(SPIN, LINES)
    err, sig = [], []
    for _ in range(40):
        x = np.vstack([clean, 0.5 * clean]) + 0.3 * rng.standard_normal((2, N))
        est = estimate_spin(x, FS, 5.0, ORDERS)
        err.append(est.spin_hz - SPIN)
        sig.append(est.sigma_hz)
    ratio = np.sqrt(np.mean(np.square(err))) / np.mean(sig)
    assert 0.7 < ratio < 1.4, ratio


@pytest.mark.parametrize(
    "orders, lines",
    [
        ((1.0,), ((1.0, 1.0),)),
        ((0.5, 1.0, 2.0, 3.0), ((0.5, 0.5), (1.0, 1.0), (2.0, 0.7), (3.0, 0.3))),
    ],
)
def test_error_is_a_fixed_multiple_of_the_cramer_rao_bound(orders, lines):
    # a pure sine, and a harmonic comb, of known frequency in white noise σ: the Cramér–Rao
    # bound of a real sinusoid's frequency, var(f) ≥ 24 σ² fs² / (4π² A² N (N² − 1)), with
    # the Fisher information of a comb's lines adding as Σ o² A_o² (f shared, F = o f).
    # Closed-form reference of the Hann window's loss: the Hann-weighted estimator's rms is
    # 1.53 × the bound at N = 4096; the grid fit (unweighted least squares of correlated
    # half-bin values) measures 2.17–2.18 × over 150 seeds (the rms of 150 draws scatters by
    # ±6 %, 1σ): it must stay within 1–2.6 × (a fit that beat the bound would be wrong; 2.6
    # is 3σ above the measured) and unbiased, its stated σ within 15 % of the scatter.
    fs, n, f, sig = 1024.0, 4096, 10.3217, 0.05
    t = np.arange(n) / fs
    info = sum(o * o * a * a for o, a in lines)
    crb = np.sqrt(24 * sig**2 / (4 * np.pi**2 * info * n * (n * n - 1))) * fs
    err, stated = [], []
    for seed in range(150):
        rng = np.random.default_rng(seed)
        x = sum(a * np.cos(2 * np.pi * o * f * t + 0.7 * o) for o, a in lines)
        est = estimate_spin(x + sig * rng.standard_normal(n), fs, 10.0, orders)
        err.append(est.spin_hz - f)
        stated.append(est.sigma_hz)
    rms = float(np.sqrt(np.mean(np.square(err))))
    assert 1.0 < rms / crb < 2.6, rms / crb
    assert abs(np.mean(err)) < 4 * rms / np.sqrt(len(err))  # no bias beyond 4σ of the mean
    assert 0.85 < np.mean(stated) / rms < 1.15, np.mean(stated) / rms


@pytest.mark.parametrize("chunk", [1, 777, 4096, N])
def test_streaming_equals_in_memory(chunk):
    rng = np.random.default_rng(3)
    x = np.vstack([_signal(SPIN, LINES), _signal(SPIN, LINES[1:])]) + 0.1 * rng.normal(size=(2, N))
    ref = estimate_spin(x, FS, 5.0, ORDERS)
    acc = StreamingSpin(FS, N, 5.0, ORDERS)
    if chunk == 1:
        for s in range(0, 64):  # a few one-sample chunks, then the rest
            acc.update(x[:, s : s + 1])
        acc.update(x[:, 64:])
    else:
        for s in range(0, N, chunk):
            acc.update(x[:, s : s + chunk])
    got = acc.result()
    # the DTFT sums are the same sums reordered: rounding only
    assert got.spin_hz == pytest.approx(ref.spin_hz, rel=1e-12)
    assert got.sigma_hz == pytest.approx(ref.sigma_hz, rel=1e-6)


def test_the_record_must_span_eight_revolutions():
    # the exact condition under which reduce falls back to the nominal speed (docs/reduced.md)
    n_ok = int(np.ceil(MIN_REVOLUTIONS * FS / 5.0))
    x = _signal(5.0 * 1.003, LINES, n=n_ok)
    assert estimate_spin(x, FS, 5.0, ORDERS).spin_hz == pytest.approx(5.015, rel=1e-6)
    with pytest.raises(DspError, match=r"record spans 7\.9\d revolutions .* needs 8"):
        estimate_spin(x[: n_ok - 2], FS, 5.0, ORDERS)


def test_errors():
    x = _signal(SPIN, LINES)
    with pytest.raises(DspError, match=r"search must be a fraction in \(0, 1/3\)"):
        StreamingSpin(FS, N, 5.0, search=0.4)
    with pytest.raises(DspError, match="nominal_hz must be a positive number, got 0"):
        StreamingSpin(FS, N, 0.0)
    with pytest.raises(DspError, match="n_total must be an integer >= 8, got 1.5"):
        StreamingSpin(FS, 1.5, 5.0)
    with pytest.raises(DspError, match=r"orders must be positive numbers, got \(0.0,\)"):
        StreamingSpin(FS, N, 5.0, (0.0,))
    with pytest.raises(DspError, match="every order's band of nominal 480 Hz"):
        StreamingSpin(FS, N, 480.0, (1.0, 2.0))
    with pytest.raises(DspError, match=r"extra_hz \(600.0,\) reaches the Nyquist frequency 512"):
        harmonic_amplitudes(x, FS, SPIN, ORDERS, extra_hz=(600.0,))
    noise = np.random.default_rng(0).normal(size=N)
    with pytest.raises(DspError, match="no line of orders 0.5, 1, 2, 3, 5.4 stands 15 dB"):
        estimate_spin(noise, FS, 5.0, ORDERS)
    with pytest.raises(DspError, match="identically constant"):
        estimate_spin(np.full(N, 2.0), FS, 5.0, ORDERS)
    acc = StreamingSpin(FS, N, 5.0)
    acc.update(np.vstack([x[:100], x[:100]]))
    with pytest.raises(DspError, match="chunk has 1 channels, earlier chunks 2"):
        acc.update(x[:100])
    with pytest.raises(DspError, match=f"chunks add up to {N + 100} samples"):
        acc.update(np.vstack([x, x]))
    with pytest.raises(DspError, match=f"spin estimate has seen 100 of n_total={N} samples"):
        acc.result()


# --- long records: the core fit refined by the lines' phases across segments ----------------
LONG_N = 1 << 18  # 256 s at 1024 Hz
LONG_CORE = 1 << 15  # the core fit on the first 32 s; segments of 8 s (lines 16 bins apart)


def _long_estimate(x, chunk=None, core=LONG_CORE):
    acc = StreamingSpin(FS, LONG_N, 5.0, ORDERS, core_samples=core)
    # the refinement is what is under test (not the exact whole-record fit)
    assert (acc._long is not None) == (core < LONG_N)
    for s in range(0, LONG_N, chunk or LONG_N):
        acc.update(x[..., s : s + (chunk or LONG_N)])
    return acc.result()


def test_long_record_refinement_is_exact_for_noise_free_lines():
    # the segment phasors' model is exact but for Hann leakage between lines >= 16 segment
    # bins apart (below -80 dB): 1e-8 relative (measured 8e-10), the target being 1e-7
    x = np.vstack([_signal(SPIN, LINES, n=LONG_N), -0.6 * _signal(SPIN, LINES, n=LONG_N)])
    est = _long_estimate(x)
    assert est.spin_hz == pytest.approx(SPIN, rel=1e-8)
    assert est.extra_lines_hz == () and est.sigma_hz < 1e-7
    assert est.n_revolutions == pytest.approx(5.0 * LONG_N / FS)


@pytest.mark.parametrize("chunk", [777, 65536])
def test_long_record_streaming_equals_whole(chunk):
    rng = np.random.default_rng(3)
    x = _signal(SPIN, LINES, n=LONG_N) + 0.5 * rng.normal(size=LONG_N)
    ref, got = _long_estimate(x), _long_estimate(x, chunk)
    # the same half-segment products whatever the chunking: rounding only
    assert got.spin_hz == pytest.approx(ref.spin_hz, rel=1e-12)
    assert got.sigma_hz == pytest.approx(ref.sigma_hz, rel=1e-6)


def test_long_record_uncertainty_matches_scatter_and_beats_the_whole_record_fit():
    # white noise 10x the 1x line: over 20 seeds the stated sigma matches the rms error
    # (0.6-1.6: the rms of 20 draws scatters by +-16 %, 1 sigma), and the error is no larger
    # than the exact fit's on the whole record (one Hann window over it wastes its ends;
    # half-overlapping segments do not): accuracy does not regress (measured 0.44x)
    rng = np.random.default_rng(11)
    clean = _signal(SPIN, LINES, n=LONG_N)
    err, sig, err_exact = [], [], []
    for _ in range(20):
        x = np.vstack([clean, 0.5 * clean]) + 3.0 * rng.standard_normal((2, LONG_N))
        est = _long_estimate(x)
        err.append(est.spin_hz - SPIN)
        sig.append(est.sigma_hz)
        err_exact.append(_long_estimate(x, core=1 << 30).spin_hz - SPIN)
    rms = np.sqrt(np.mean(np.square(err)))
    assert 0.6 < rms / np.mean(sig) < 1.6, rms / np.mean(sig)
    assert rms < 1.2 * np.sqrt(np.mean(np.square(err_exact)))


@pytest.mark.parametrize("side", [1.5, -1.5])
def test_long_record_motor_line_near_the_1x_is_a_nuisance_line(side):
    # a motor line as strong as the 1x, 1.5 core bins away (inside one segment's main lobe):
    # the core resolves it, the refinement fits it beside the 1x, the amplitudes stay exact
    motor = SPIN + side * FS / LONG_CORE
    t = np.arange(LONG_N) / FS
    lines = ((1.0, 1.0, 0.3), (2.0, 0.5, 0.0), (3.0, 0.3, 2.0))
    x = _signal(SPIN, lines, n=LONG_N) + np.cos(2 * np.pi * motor * t + 1.1)
    est = _long_estimate(x)
    assert est.spin_hz == pytest.approx(SPIN, rel=1e-8)  # measured 5e-11
    assert est.extra_lines_hz == pytest.approx((motor,), rel=1e-8)
    h1 = harmonic_amplitudes(x, FS, est.spin_hz, ORDERS, extra_hz=est.extra_lines_hz)[1]
    assert h1.amplitude == pytest.approx(1.0, rel=1e-6)


def test_long_record_errors_come_from_the_core():
    noise = np.random.default_rng(0).normal(size=LONG_N)
    with pytest.raises(DspError, match="no line of orders 0.5, 1, 2, 3, 5.4 stands 15 dB"):
        _long_estimate(noise)
    with pytest.raises(DspError, match="identically constant"):
        _long_estimate(np.full(LONG_N, 2.0))


@pytest.mark.parametrize("n", [4096, 1 << 20])
def test_grid_kernels_match_the_closed_form_dtft(n):
    # the fit's fast kernels on the half-bin grid against hann_dtft (the closed-form DTFT,
    # itself tested against direct sums): ν = (j − x) δ and (j + x) δ for lines x anywhere,
    # including within the near-singular steps. Tolerance 1e-15 of the peak n/2: both are
    # rounding of O(1) terms times n (measured ≤ 2e-16).
    from mvtest.dsp.spin import _hann_on_grid

    fs = 1024.0
    delta = fs / (2 * n)
    rng = np.random.default_rng(3)
    j = np.arange(n // 5, n // 5 + 300)
    x = np.concatenate([rng.uniform(n // 5 + 20, n // 5 + 280, 10), [n // 5 + 100.0]])
    for sign in (1.0, -1.0):
        w, near = _hann_on_grid(j[:, None], sign * x[None, :], n)
        ref = hann_dtft(j[:, None] * delta - sign * x[None, :] * delta, fs, n)
        assert near.any() == (sign > 0)
        assert np.all(w[near] == 0)
        far = ~near
        assert np.max(np.abs(w[far] - ref[far])) <= 1e-15 * n / 2


def test_the_comb_alone_is_within_a_bin_of_the_fit_and_keeps_its_guards():
    # coarse_hz is the fit's starting point: it lies within one record bin (df) of the
    # fitted spin (the fit moves it by a fraction of a bin), and refuses what result refuses
    rng = np.random.default_rng(4)
    x = _signal(SPIN, LINES) + 0.1 * rng.normal(size=N)
    acc = StreamingSpin(FS, N, 5.0, ORDERS)
    with pytest.raises(DspError, match="has seen 0 of n_total"):
        acc.coarse_hz()
    acc.update(x)
    assert abs(acc.coarse_hz() - acc.result().spin_hz) <= acc.df
    flat = StreamingSpin(FS, N, 5.0, ORDERS)
    flat.update(np.full(N, 3.0))
    with pytest.raises(DspError, match="identically constant"):
        flat.coarse_hz()


def test_band_floor_leaves_its_cached_bands_whole():
    # _band_floor excludes lines by a keep mask; the masks it caches for every later call (the
    # comb's peaks, the next fit's floors) must stay the whole bands: one excluded point on the
    # first call must not be missing from the next call's median.
    rng = np.random.default_rng(5)
    x = _signal(SPIN, LINES) + 0.1 * rng.normal(size=N)
    acc = StreamingSpin(FS, N, 5.0, ORDERS)
    acc.update(x[None, :])
    acc.result()
    whole = [s.copy() for s in acc._band_sel]
    power = np.arange(acc.idx.size, dtype=float)  # the median of a ramp shows any lost point
    drop = np.ones(acc.idx.size, bool)
    drop[np.flatnonzero(whole[0])[0]] = False  # exclude the first band's lowest point
    first = acc._band_floor(power, drop)
    assert all(np.array_equal(a, b) for a, b in zip(acc._band_sel, whole, strict=True))
    # exact: medians of integer ramps; without the exclusion the first band's median is lower
    assert np.array_equal(acc._band_floor(power), [np.median(power[s]) for s in whole])
    assert first[0] > np.median(power[whole[0]])


@pytest.mark.parametrize("noise", [0.0, 1e-3, 0.3])
def test_the_unevaluated_last_step_keeps_the_fully_evaluated_fit(monkeypatch, noise):
    # reference: the same solve evaluating every step (_UNEVALUATED_STEP = 0, the former
    # behaviour). The fitted spin must agree to 1e-10 record bins (the unevaluated step is
    # < 1e-8 bins and the damped steps shrink ≥ 10³-fold per iteration: what it could leave
    # is < 1e-11 bins, the solve's own stopping size) and σ to 1e-6 relative (σ is taken at
    # the last evaluated point, < 1e-8 bins from the optimum: ~1e-8 relative measured).
    from mvtest.dsp import spin as dsp_spin

    rng = np.random.default_rng(3)
    x = np.vstack([_signal(SPIN, LINES), 0.5 * _signal(SPIN, LINES)])
    x = x + noise * rng.standard_normal(x.shape)
    calls = []
    evaluate = dsp_spin._Fit._evaluate
    monkeypatch.setattr(
        dsp_spin._Fit, "_evaluate", lambda self, theta: calls.append(1) or evaluate(self, theta)
    )
    fast = estimate_spin(x, FS, 5.0, ORDERS)
    n_fast = len(calls)
    monkeypatch.setattr(dsp_spin._Fit, "_UNEVALUATED_STEP", 0.0)
    full = estimate_spin(x, FS, 5.0, ORDERS)
    assert n_fast < len(calls) - n_fast  # the shortcut was taken (the test is not vacuous)
    df = FS / N
    assert abs(fast.spin_hz - full.spin_hz) <= 1e-10 * df
    assert fast.sigma_hz == pytest.approx(full.sigma_hz, rel=1e-6)
    assert fast.extra_lines_hz == pytest.approx(full.extra_lines_hz, abs=1e-10 * df)


def test_the_mean_table_is_hann_dtft_on_the_grid():
    # the fit's mean column W(j δ), tabled once per record length, against the defining sum
    # Σ w[k] e^{−2πi j δ k / fs} (tolerance 1e-10 absolute of a peak n/2 ≈ 2e3: rounding of
    # n terms, as test_hann_dtft_equals_the_direct_sum) and, element by element, against
    # hann_dtft at the grid's frequencies (the same computation: exactly equal)
    from mvtest.dsp.spin import _mean_table

    n = 1001
    delta = FS / (2 * n)
    table = _mean_table(FS, n, delta)
    assert table.shape == (n,)
    j = np.array([0, 1, 2, 3, 7, 40, 333, 999, 1000])
    k = np.arange(n)
    w = 0.5 - 0.5 * np.cos(2 * np.pi * k / (n - 1))
    direct = np.array([np.sum(w * np.exp(-2j * np.pi * v * delta * k / FS)) for v in j])
    np.testing.assert_allclose(table[j], direct, rtol=0, atol=1e-10)
    grid = np.arange(n // 3, n // 2)
    assert np.array_equal(table[grid], hann_dtft(grid * delta, FS, n))
    assert _mean_table(FS, (1 << 16) + 1, FS / (2 * ((1 << 16) + 1))) is None  # long: untabled


def test_the_band_slices_are_the_bands_points():
    # each order's band as a slice of the sorted grid must hold exactly its points a ≤ j ≤ b
    # (the bands overlap at slow spins; every point once, in the grid's order)
    acc = StreamingSpin(FS, N, 5.0, ORDERS)
    for (a, b), band in zip(acc.bands, acc._band_slices(), strict=True):
        assert np.array_equal(acc.idx[band], acc.idx[(acc.idx >= a) & (acc.idx <= b)])
        assert acc.idx[band].size == b - a + 1


def test_the_blocked_design_is_the_single_block_design(monkeypatch):
    # the fit's designs are evaluated in blocks of points (cache-sized temporaries): every
    # value is elementwise, so the matrix must be the single block's exactly, for the fit's
    # batches and for a whole grid (blocks of one point at the extreme)
    import mvtest.dsp.spin as spin_mod

    rng = np.random.default_rng(11)
    x = _signal(SPIN, LINES) + 0.01 * rng.normal(size=N)
    acc = StreamingSpin(FS, N, 5.0, ORDERS)
    acc.update(x)
    fit = spin_mod._Fit(acc, acc.coarse_hz(), solve=False)
    theta = np.array([fit.theta[0], fit.theta[0] * 1.000001, fit.theta[0] * 0.999999])[:, None]
    cases = [(theta, fit._nu_pts, fit._j_pts), (theta[:1], acc.nu, acc.idx)]
    whole = []
    monkeypatch.setattr(spin_mod, "_DESIGN_BLOCK", 1 << 40)
    for th, nu, j in cases:
        whole.append(fit._design_batch(th, nu, j))
    for block in (1, 97, 8192):
        monkeypatch.setattr(spin_mod, "_DESIGN_BLOCK", block)
        for (th, nu, j), ref in zip(cases, whole, strict=True):
            assert np.array_equal(fit._design_batch(th, nu, j), ref)


def test_the_record_window_is_the_symmetric_hann():
    # the whole-record window kept per record length against numpy's symmetric Hann (the
    # same formula: rounding only, 1e-15 of its peak 1), read-only (a campaign's runs share
    # it), and none for a record too long to keep
    from mvtest.dsp.spin import _HALF_ANGLE_MAX_N, _record_window

    w = _record_window(4096)
    np.testing.assert_allclose(w, np.hanning(4096), rtol=0, atol=1e-15)
    assert not w.flags.writeable and _record_window(4096) is w
    assert _record_window(_HALF_ANGLE_MAX_N + 1) is None


def test_the_w2_kernels_with_a_given_span_are_hann_dtfts():
    # sigma passes the range of jp_i ∓ jp_j from jp's ends instead of reducing the (2P)²
    # matrix: the values must be hann_dtft(m δ, power=2)'s exactly, with or without the span
    from mvtest.dsp.spin import _W2_TABLES, _w2_on_grid

    n, fs = 3001, 512.0
    delta = fs / (2 * n)
    jp = np.sort(np.random.default_rng(4).choice(np.arange(40, 900), 60, replace=False))
    for m, span in (
        (jp[:, None] - jp[None, :], (jp[0] - jp[-1], jp[-1] - jp[0])),
        (jp[:, None] + jp[None, :], (2 * jp[0], 2 * jp[-1])),
    ):
        assert span == (m.min(), m.max())
        ref = hann_dtft(m * delta, fs, n, power=2)
        _W2_TABLES.clear()
        assert np.array_equal(_w2_on_grid(fs, n, delta, m, span), ref)
        _W2_TABLES.clear()
        assert np.array_equal(_w2_on_grid(fs, n, delta, m), ref)
