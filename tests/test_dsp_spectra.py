"""mvtest.dsp.spectra against closed forms, Parseval, and scipy's independent Welch."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy import signal as sps

from mvtest.dsp import (
    DspError,
    Spectrum,
    StreamingWelch,
    amplitude_spectrum,
    band_rms,
    cumulative_rms,
    default_nperseg,
    enbw_hz,
    rms,
    welch_psd,
)
from mvtest.errors import ReduceError

FS = 1024.0


def _t(n: int, fs: float = FS) -> np.ndarray:
    return np.arange(n) / fs


# --- Parseval ----------------------------------------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(arrays(np.float64, st.integers(16, 600), elements=st.floats(-1e3, 1e3)))
def test_parseval_exact_for_one_rectangular_segment(x):
    # one boxcar segment over the whole record: Σ PSD df = variance exactly (rounding only)
    s = welch_psd(x, FS, nperseg=x.size, window="boxcar")
    var = float(np.var(x))
    assert rms(s) ** 2 == pytest.approx(var, rel=1e-9, abs=1e-9 * (1.0 + float(np.mean(x**2))))


@settings(max_examples=25, deadline=None)
@given(
    arrays(np.float64, st.integers(256, 2000), elements=st.floats(-10, 10)),
    st.sampled_from([64, 100, 128]),
    st.sampled_from(["hann", "hamming", "flattop"]),
)
def test_parseval_equals_time_domain_window_weighted_mean_square(x, nperseg, window):
    # independent reference: the mean over segments of Σ (w (x - mean))² / Σ w², by hand
    s = welch_psd(x, FS, nperseg=nperseg, window=window)
    w = sps.get_window(window, nperseg)
    step = nperseg - nperseg // 2
    starts = range(0, x.size - nperseg + 1, step)
    ref = np.mean(
        [
            np.sum((w * (x[i : i + nperseg] - x[i : i + nperseg].mean())) ** 2) / np.sum(w**2)
            for i in starts
        ]
    )
    assert rms(s) ** 2 == pytest.approx(ref, rel=1e-9, abs=1e-12)


def test_parseval_white_noise_variance_within_one_percent():
    # 2^17 samples of unit white noise: the window-weighted mean square has a relative spread of
    # about 0.45 %, so 1 % is > 2 sigma; the seed is fixed, so this is reproducible
    x = np.random.default_rng(7).normal(0.0, 2.0, size=1 << 17)
    s = welch_psd(x, FS, nperseg=1024)
    assert rms(s) ** 2 == pytest.approx(np.var(x), rel=0.01)


def test_parseval_sum_of_sines_within_one_percent():
    # deterministic: two sines far from DC and Nyquist carry A²/2 each; leakage outside the band
    # is below 1e-6 for Hann, so the 1 % of the brief is met with a wide margin (checked to 1e-4)
    t = _t(1 << 15)
    x = 3.0 * np.sin(2 * np.pi * 101.3 * t) + 0.5 * np.cos(2 * np.pi * 333.3 * t + 1.0)
    s = welch_psd(x, FS, nperseg=2048)
    assert rms(s) ** 2 == pytest.approx(9.0 / 2 + 0.25 / 2, rel=1e-4)


# --- scaling, units, object -------------------------------------------------------------------


def test_psd_of_white_noise_is_two_sigma2_over_fs():
    # one-sided density of white noise is 2σ²/fs; averaged over ~1000 segments x 513 bins the
    # mean of the estimate has a spread ~ 0.1 %, so 1 % is safe
    sigma = 0.3
    x = np.random.default_rng(3).normal(0.0, sigma, size=1 << 19)
    s = welch_psd(x, FS, nperseg=1024)
    assert np.mean(s.values[1:-1]) == pytest.approx(2 * sigma**2 / FS, rel=0.01)


def test_spectrum_records_its_processing_and_units():
    x = np.random.default_rng(0).normal(size=(2, 5000))
    s = welch_psd(x, FS, unit="N·m", nperseg=512, overlap=0.25)
    assert s.values.shape == (2, 257)
    assert (s.kind, s.unit, s.window, s.nperseg, s.noverlap, s.fs_hz) == (
        "psd",
        "(N·m)^2/Hz",
        "hann",
        512,
        128,
        FS,
    )
    assert s.resolution_hz == FS / 512
    assert s.n_segments == (5000 - 128) // 384
    # Hann ENBW is exactly 1.5 bins (Σw² / (Σw)² = 3/8 / (1/2)² / N for the periodic window)
    assert s.enbw_hz == pytest.approx(1.5 * FS / 512, rel=1e-12)
    assert welch_psd(x[0], FS, unit="m/s^2", nperseg=256).unit == "(m/s^2)^2/Hz"
    assert s.asd().unit == "(N·m)/Hz^0.5"
    assert amplitude_spectrum(x, FS, unit="N", nperseg=512).unit == "N"
    with pytest.raises(ValueError):
        s.values[0, 0] = 1.0  # frozen arrays


def test_enbw_of_boxcar_is_one_bin():
    # closed form: a rectangular window passes exactly one bin of white noise
    assert enbw_hz("boxcar", 1000, 2000.0) == pytest.approx(2.0, rel=1e-12)


def test_default_nperseg_gives_sub_hertz_bins_capped_at_record():
    assert default_nperseg(100_000, 1024.0) == 1024
    assert default_nperseg(100_000, 5000.0) == 8192
    assert default_nperseg(300, 1024.0) == 300
    assert welch_psd(np.ones(3000) + np.arange(3000) % 3, 1024.0).nperseg == 1024


@pytest.mark.parametrize(
    "window, f0, tol",
    [
        # on a bin every window reads A exactly (rounding)
        ("hann", 100.0, 1e-12),
        ("flattop", 100.0, 1e-12),
        # flat-top's worst-case scalloping (half a bin off) is 0.11 %: tolerance 0.12 %
        ("flattop", 100.5, 1.2e-3),
        ("flattop", 100.37, 1.2e-3),
    ],
)
def test_amplitude_spectrum_peak_reads_sine_amplitude(window, f0, tol):
    x = 2.5 * np.cos(2 * np.pi * f0 * _t(16384) + 0.3)
    a = amplitude_spectrum(x, FS, nperseg=1024, window=window)
    assert a.kind == "amplitude"
    assert a.values.max() == pytest.approx(2.5, rel=tol)


def test_amplitude_spectrum_hann_off_bin_shows_known_scalloping_loss():
    # Hann at half a bin: |W(1/2)| / W(0) = sinc(1/2) / (1 - 1/4) = (2/π) / (3/4) = 0.8488
    x = np.cos(2 * np.pi * 100.5 * _t(16384))
    a = amplitude_spectrum(x, FS, nperseg=1024, window="hann")
    assert a.values.max() == pytest.approx(8.0 / (3.0 * np.pi), rel=1e-3)


def test_amplitude_spectrum_dc_is_not_doubled():
    # no detrend: a constant 4 shows 4 at DC (one-sided, DC holds one frequency only)
    a = amplitude_spectrum(np.full(4096, 4.0), FS, nperseg=1024, detrend="none", window="hann")
    assert a.values[0] == pytest.approx(4.0, rel=1e-12)


def test_kind_conversions_round_trip():
    x = np.random.default_rng(5).normal(size=8192) + np.cos(2 * np.pi * 200 * _t(8192))
    p = welch_psd(x, FS, nperseg=1000)  # even: has a Nyquist bin
    for other in (p.asd(), p.amplitude(), cumulative_rms(p)):
        np.testing.assert_allclose(other.psd().values, p.values, rtol=1e-9, atol=1e-15)
        # rms is the same whatever kind it is computed from
        assert rms(other) == pytest.approx(rms(p), rel=1e-12)


def test_cumulative_rms_ends_at_total_and_is_monotone():
    x = np.random.default_rng(1).normal(size=(2, 20000))
    c = cumulative_rms(welch_psd(x, FS, unit="N", nperseg=512))
    assert c.kind == "rms" and c.unit == "N"
    np.testing.assert_allclose(c.values[:, -1], rms(welch_psd(x, FS, nperseg=512)), rtol=1e-12)
    assert np.all(np.diff(c.values, axis=-1) >= 0)


def test_band_rms_of_two_sines_separates_them():
    # a sine's power stays within ±3 Hann bins (leakage < 1e-5 of its power beyond): each band
    # holds one sine's A/√2 to 1e-4
    t = _t(1 << 15)
    x = 2.0 * np.sin(2 * np.pi * 50.0 * t) + 1.0 * np.sin(2 * np.pi * 300.0 * t)
    s = welch_psd(x, FS, nperseg=1024)
    b = band_rms(s, {"low": (0.0, 100.0), "high": (100.0, 512.0)})
    assert b["low"] == pytest.approx(2.0 / np.sqrt(2), rel=1e-4)
    assert b["high"] == pytest.approx(1.0 / np.sqrt(2), rel=1e-4)


@settings(max_examples=30, deadline=None)
@given(st.floats(0.0, 511.0), st.floats(0.0, 1.0))
def test_adjacent_bands_add_in_quadrature(split, frac):
    # the fractional-bin weights make [0, f] ∪ [f, fs/2] exactly the whole band
    x = np.random.default_rng(11).normal(size=4000)
    s = welch_psd(x, FS, nperseg=250)
    lo_split = split * frac
    a = band_rms(s, (0.0, max(lo_split, 1e-9)))
    b = band_rms(s, (max(lo_split, 1e-9), 512.0))
    assert a**2 + b**2 == pytest.approx(rms(s) ** 2, rel=1e-12)


@settings(max_examples=20, deadline=None)
@given(
    arrays(np.float64, 512, elements=st.floats(-100, 100)),
    arrays(np.float64, 512, elements=st.floats(-100, 100)),
    st.floats(-5, 5),
)
def test_psd_is_quadratic_amplitude_linear(x, y, c):
    # linearity of the FFT: amplitude spectrum of c·x is |c| times that of x; PSD of x+y and x−y
    # sum to twice the PSDs of x and y (parallelogram law per bin)
    ax = amplitude_spectrum(x, FS, nperseg=128).values
    acx = amplitude_spectrum(c * x, FS, nperseg=128).values
    np.testing.assert_allclose(acx, abs(c) * ax, rtol=1e-9, atol=1e-9 * (1 + ax.max()))
    p = lambda v: welch_psd(v, FS, nperseg=128).values  # noqa: E731
    np.testing.assert_allclose(
        p(x + y) + p(x - y),
        2 * p(x) + 2 * p(y),
        rtol=1e-9,
        atol=1e-9 * (1 + p(x).max() + p(y).max()),
    )


# --- streaming ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "nperseg, overlap, chunk, window, detrend",
    [
        (512, 0.5, 777, "hann", "constant"),
        (500, 0.25, 100, "flattop", "linear"),  # chunks shorter than a segment
        (256, 0.0, 4096, "boxcar", "none"),
        (1000, 0.75, 1, "hann", "constant"),  # sample-by-sample on a short record
    ],
)
def test_streaming_welch_equals_scipy_welch_on_the_whole_record(
    nperseg, overlap, chunk, window, detrend
):
    n = 12_345 if chunk > 1 else 3_100
    x = np.random.default_rng(2).normal(size=(3, n)) + 5.0
    acc = StreamingWelch(
        FS, nperseg=nperseg, overlap=overlap, window=window, detrend=detrend, unit="m/s^2"
    )
    for i in range(0, n, chunk):
        acc.update(x[:, i : i + chunk])
    got = acc.result()
    f, ref = sps.welch(
        x,
        FS,
        window=window,
        nperseg=nperseg,
        noverlap=int(nperseg * overlap),
        detrend=False if detrend == "none" else detrend,
    )
    np.testing.assert_array_equal(got.frequency_hz, f)
    # 1e-10 relative to the spectrum's peak: only summation order differs (bins that detrending
    # zeroes are ~1e-30 and would make a bin-wise relative test meaningless)
    np.testing.assert_allclose(got.values, ref, rtol=1e-10, atol=1e-10 * ref.max())
    assert got.unit == "(m/s^2)^2/Hz"
    assert got.n_segments == (n - int(nperseg * overlap)) // (nperseg - int(nperseg * overlap))


@pytest.mark.parametrize("shape", [(5000,), (3, 7001)])
@pytest.mark.parametrize(
    "window, overlap, detrend",
    [("hann", 0.5, "constant"), (("kaiser", 8.0), 0.3, "linear"), ("flattop", 0.0, "none")],
)
def test_welch_psd_equals_scipy_welch(shape, window, overlap, detrend):
    # scipy.signal.welch is the independent implementation; 1e-10 of the peak (rounding only)
    x = np.random.default_rng(8).normal(size=shape) + 2.0
    s = welch_psd(x, FS, nperseg=600, window=window, overlap=overlap, detrend=detrend)
    f, ref = sps.welch(
        x,
        FS,
        window=window,
        nperseg=600,
        noverlap=int(600 * overlap),
        detrend=False if detrend == "none" else detrend,
    )
    np.testing.assert_array_equal(s.frequency_hz, f)
    np.testing.assert_allclose(s.values, ref, rtol=1e-10, atol=1e-10 * ref.max())
    assert s.window == (window if isinstance(window, str) else "(kaiser, 8.0)")


def test_streaming_welch_buffers_reused_across_uneven_chunks():
    # chunks of very different lengths (blocks smaller, then larger than the buffers built for
    # the first one, then several blocks per update): the reused buffers must give what
    # scipy.signal.welch gives on the whole record (1e-10 of the peak: rounding only), for each
    # detrend, and what one update of the whole record gives
    x = np.random.default_rng(3).normal(size=(2, 60_000)) + 3.0
    cuts = [0, 700, 1900, 30_000, 30_001, 52_000, 60_000]
    for detrend in ("constant", "linear", "none"):
        acc = StreamingWelch(FS, nperseg=512, detrend=detrend)
        acc._BLOCK_SAMPLES = 512 * 2 * 16  # 16 segments a block: several blocks per update
        for a, b in zip(cuts[:-1], cuts[1:], strict=True):
            acc.update(x[:, a:b])
        f, ref = sps.welch(
            x, FS, nperseg=512, noverlap=256, detrend=False if detrend == "none" else detrend
        )
        np.testing.assert_allclose(acc.result().values, ref, rtol=1e-10, atol=1e-10 * ref.max())
        one = welch_psd(x, FS, nperseg=512, detrend=detrend)
        np.testing.assert_allclose(acc.result().values, one.values, rtol=1e-10)


def test_streaming_welch_one_d_and_other_kinds():
    x = np.random.default_rng(4).normal(size=9000)
    acc = StreamingWelch(FS, nperseg=512)
    for i in range(0, 9000, 2000):
        acc.update(x[i : i + 2000])
    ref = welch_psd(x, FS, nperseg=512)
    assert acc.result().values.shape == (257,)
    np.testing.assert_allclose(acc.result("amplitude").values, ref.amplitude().values, rtol=1e-9)
    np.testing.assert_allclose(acc.result("rms").values, cumulative_rms(ref).values, rtol=1e-9)
    np.testing.assert_allclose(acc.result("asd").values ** 2, ref.values, rtol=1e-9)


def test_streaming_welch_memory_does_not_grow_with_record_length():
    # peak traced allocation while streaming 10× more chunks stays within 1.5× (it is set by the
    # chunk and the segment, not by the number of chunks)
    chunk = np.random.default_rng(0).normal(size=(2, 4096))

    def peak(n_chunks: int) -> int:
        acc = StreamingWelch(FS, nperseg=1024)
        tracemalloc.start()
        for _ in range(n_chunks):
            acc.update(chunk)
        _, top = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        assert acc._buffer.shape[1] < acc.nperseg  # carry-over shorter than one segment
        return top

    assert peak(200) < 1.5 * peak(20)


# --- errors ---------------------------------------------------------------------------------------


def test_spectrum_rejects_an_unknown_kind():
    with pytest.raises(DspError, match="kind must be one of psd, asd, amplitude, rms; got 'power'"):
        Spectrum(np.arange(3.0), np.ones(3), "power", "N", "hann", 4, 2, 8.0, 3.0)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"nperseg": 5000}, "nperseg=5000 is longer than the record"),
        ({"nperseg": 1}, "nperseg must be an integer >= 2"),
        ({"overlap": 1.0}, r"overlap must be a fraction in \[0, 1\)"),
        ({"window": "nosuchwindow"}, "unknown window 'nosuchwindow'"),
        ({"detrend": "quadratic"}, "detrend must be 'constant', 'linear' or 'none'"),
    ],
)
def test_welch_psd_rejects_bad_parameters(kwargs, match):
    with pytest.raises(DspError, match=match):
        welch_psd(np.zeros(1000), FS, **kwargs)


def test_welch_psd_rejects_bad_signals_and_rates():
    x = np.zeros(1000)
    x[300:312] = np.nan
    with pytest.raises(DspError, match=r"x has 12 non-finite samples \(first at sample 300\)"):
        welch_psd(x, FS)
    with pytest.raises(DspError, match="must be 1-D .* got shape"):
        welch_psd(np.zeros((2, 2, 10)), FS)
    with pytest.raises(DspError, match="sample rate fs_hz must be a positive number, got -1"):
        welch_psd(np.zeros(100), -1.0)
    with pytest.raises(DspError, match="sample rate fs_hz must be a positive number"):
        welch_psd(np.zeros(100), "fast")
    with pytest.raises(DspError, match="x has no samples"):
        welch_psd(np.zeros(0), FS)
    # a DspError is a ReduceError (the CLI prints it) and a ValueError
    assert issubclass(DspError, ReduceError) and issubclass(DspError, ValueError)


def test_spectrum_rejects_inconsistent_arrays():
    with pytest.raises(DspError, match="values must have shape"):
        Spectrum(np.arange(3.0), np.ones(4), "psd", "N^2/Hz", "hann", 4, 2, 8.0, 3.0)
    with pytest.raises(DspError, match="strictly increasing"):
        Spectrum(np.array([0.0, 2.0, 1.0]), np.ones(3), "psd", "N^2/Hz", "hann", 4, 2, 8.0, 3.0)
    with pytest.raises(DspError, match="at least 2 bins"):
        Spectrum(np.array([0.0]), np.ones(1), "psd", "N^2/Hz", "hann", 4, 2, 8.0, 3.0)
    with pytest.raises(DspError, match="0 <= noverlap < nperseg"):
        Spectrum(np.arange(3.0), np.ones(3), "psd", "N^2/Hz", "hann", 4, 4, 8.0, 3.0)
    with pytest.raises(DspError, match="detrend must be one of"):
        Spectrum(
            np.arange(3.0), np.ones(3), "psd", "N^2/Hz", "hann", 4, 2, 8.0, 3.0, detrend="cubic"
        )


def test_band_rms_rejects_bad_bands():
    s = welch_psd(np.random.default_rng(0).normal(size=4096), FS, nperseg=512)
    with pytest.raises(DspError, match=r"band 'hf' 100–700 Hz extends above the Nyquist .*512 Hz"):
        band_rms(s, {"hf": (100.0, 700.0)})
    with pytest.raises(DspError, match="band 'band' needs 0 <= lo < hi, got 50–20 Hz"):
        band_rms(s, (50.0, 20.0))
    with pytest.raises(DspError, match=r"band 'x' must be \(lo_hz, hi_hz\)"):
        band_rms(s, {"x": 5.0})
    with pytest.raises(DspError, match="expected a Spectrum, got ndarray"):
        rms(np.ones(10))


def test_streaming_welch_errors():
    with pytest.raises(DspError, match="nperseg must be given for a streaming spectrum"):
        StreamingWelch(FS, nperseg=None)
    acc = StreamingWelch(FS, nperseg=256)
    acc.update(np.zeros((2, 100)))
    with pytest.raises(DspError, match="fewer than one segment"):
        acc.result()
    with pytest.raises(DspError, match="chunk has shape \\(3, 10\\), but earlier chunks had 2"):
        acc.update(np.zeros((3, 10)))
    acc.update(np.zeros((2, 300)))
    with pytest.raises(DspError, match="spectrum kind must be one of"):
        acc.result("power")


def test_streaming_welch_mix_equals_the_welch_of_the_combined_rows():
    # outputs = L @ channels from the channels' transforms (the FFT is linear): equal to the
    # Welch of the combined signals to rounding (1e-12 of the peak); an output that is one
    # channel with weight 1 is that channel's spectrum bit for bit; parts smaller than a block
    x = np.random.default_rng(6).normal(size=(3, 40_000)) + 1.5
    mix = np.array([[0.7, 0.3, 0.0], [1.0, 0.0, 0.0], [0.0, -2.5, 1.25], [0.0, 0.0, 0.0]])
    acc = StreamingWelch(FS, nperseg=1024, mix=mix)
    acc._PART_SAMPLES = 1024 * 4  # several parts a block
    plain = StreamingWelch(FS, nperseg=1024)
    for i in range(0, 40_000, 6_001):
        acc.update(x[:, i : i + 6_001])
        plain.update(x[:, i : i + 6_001])
    got = acc.result().values
    ref = welch_psd(mix @ x, FS, nperseg=1024).values
    assert got.shape == (4, 513)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12 * ref.max())
    np.testing.assert_array_equal(got[1], plain.result().values[0])
    assert np.all(got[3] == 0.0)
    with pytest.raises(DspError, match=r"the mix needs \(3, m\) chunks"):
        acc.update(x[:2, :100])
    with pytest.raises(DspError, match="mix must be a finite"):
        StreamingWelch(FS, nperseg=64, mix=[[np.nan, 1.0]])
