"""The numpy helpers that keep scipy.signal/stats/ndimage off the dsp import path.

Reference: scipy itself (imported here, in the test only). Each helper replays scipy's own
floating-point operations, so the comparisons are exact (``array_equal``), not approximate: a
mismatch means the formula drifted from scipy's, which would change reduced tables' last digits.
Two exceptions compute the same function another way (scipy.special's import alone cost ~0.2 s
of every reduce): the Kaiser window's Bessel I0 (numpy's ``i0``: the same Cephes coefficients,
evaluated in another order) and the χ² median (Halley's method on the incomplete gamma); those
are compared with a stated tolerance and against closed forms.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from scipy import ndimage, signal, stats

from mvtest.dsp import _numeric


@pytest.mark.parametrize("window", ["hann", "hamming", "blackman", "boxcar"])
@pytest.mark.parametrize("n", [1, 2, 7, 256, 1001])
def test_windows_equal_scipy(window, n):
    assert np.array_equal(_numeric.get_window(window, n), signal.get_window(window, n))


@pytest.mark.parametrize("beta", [0.5, 8.6, 14.0, 40.0])
@pytest.mark.parametrize("n", [1, 2, 7, 256, 1001, 65536])
def test_kaiser_window_matches_scipy_and_bessel_series(beta, n):
    """numpy's i0 against scipy.special's: the same Chebyshev expansion, summed in another
    order, so a few ulp apart (measured ≤ 7e-16 relative up to 2^20 points): 4e-15 is ~20 ulp,
    far below anything a PSD or a noise floor resolves, and a wrong coefficient or formula
    would be off by orders of magnitude more."""
    w = _numeric.get_window(("kaiser", beta), n)
    ref = signal.get_window(("kaiser", beta), n)
    assert w.shape == ref.shape
    np.testing.assert_allclose(w, ref, rtol=4e-15, atol=0.0)
    # independent reference: I0(z) = Σ_k ((z/2)^k / k!)², summed exactly enough in fsum
    # (all terms positive) at a few points; the periodic window is w[k] = I0(β√(1−r²))/I0(β)
    if n >= 7:
        m = n + 1
        alpha = (m - 1) / 2.0

        def i0(z: float) -> float:
            terms, t, k = [1.0], 1.0, 0
            while t > 1e-18 * sum(terms):
                k += 1
                t *= (z / 2.0) ** 2 / (k * k)
                terms.append(t)
            return math.fsum(terms)

        for k in (0, 1, n // 3, n // 2):
            z = beta * math.sqrt(1.0 - ((k - alpha) / alpha) ** 2)
            assert w[k] == pytest.approx(i0(z) / i0(beta), rel=1e-14)


def test_other_windows_fall_back_to_scipy():
    w = _numeric.get_window(("tukey", 0.3), 64)
    assert np.array_equal(w, signal.get_window(("tukey", 0.3), 64))
    with pytest.raises(ValueError, match="window"):
        _numeric.get_window("no-such-window", 64)


def test_local_maxima_and_distance_equal_scipy():
    rng = np.random.default_rng(3)
    x = rng.standard_normal(4000).cumsum()
    x[100:110] = x[99] + 5.0  # a plateau (even length): scipy takes its middle, rounded down
    x[500:503] = x[499] + 5.0  # odd plateau
    x[-5:] = x[-6] + 10.0  # a plateau touching the end is no peak
    for d in (1, 2, 3.5, 17, 200):
        ref, _ = signal.find_peaks(x, distance=d)
        assert np.array_equal(_numeric.peaks_with_distance(x, d), ref)
    q = np.round(rng.standard_normal(3000), 1)  # many ties among the heights
    for d in (1, 4, 40):
        assert np.array_equal(
            _numeric.peaks_with_distance(q, d), signal.find_peaks(q, distance=d)[0]
        )
    assert _numeric.peaks_with_distance(np.ones(5), 3).size == 0
    with pytest.raises(ValueError, match="distance"):
        _numeric.peaks_with_distance(x, 0.5)


@pytest.mark.parametrize("width", [1, 3, 129])
def test_running_median_equals_ndimage(width):
    p = np.random.default_rng(5).exponential(size=3001)
    ref = ndimage.median_filter(p, size=width, mode="nearest")
    assert np.array_equal(_numeric.running_median(p, width), ref)
    with pytest.raises(ValueError, match="odd"):
        _numeric.running_median(p, 4)


@pytest.mark.parametrize("shape", [(1,), (2,), (7,), (8,), (3, 5), (3, 6), (4, 101), (2, 3, 40)])
def test_median_last_equals_numpy_median(shape):
    # the same partition and the same mean of the two middle values: bit for bit, ties and
    # NaN rows included
    rng = np.random.default_rng(11)
    for t in range(40):
        a = rng.exponential(size=shape)
        if t % 4 == 0:
            a = np.round(a, 1)  # ties
        if t % 5 == 0:
            a.flat[rng.integers(a.size)] = np.nan
        ref = np.median(a, axis=-1)
        assert np.array_equal(np.asarray(_numeric.median_last(a)), np.asarray(ref), equal_nan=True)


@pytest.mark.parametrize("nu", [0.5, 1.0, 2.0, 6.0, 31.0, 59.0, 60.0, 61.0, 2000.0, 2e6])
def test_chi2_median_matches_scipy_stats(nu):
    """scipy's gammaincinv and this Halley solve are different algorithms; measured ≤ 4e-15
    relative for ν ≥ 2 (ν = 2 × segments in reduce) and ~1e-14 down to ν = 0.2. 5e-14 is a
    few times that: a bias error that would matter (1e-6 of an SNR in dB) is 1e8 times more."""
    assert _numeric.chi2_median(nu) == pytest.approx(stats.chi2.median(nu), rel=5e-14)


def test_chi2_median_closed_forms():
    # ν = 2: an exponential of mean 2, median 2 ln 2
    assert _numeric.chi2_median(2.0) == pytest.approx(2.0 * math.log(2.0), rel=1e-15)
    # even ν = 2k: P(k, x) = 1 − e^{−x} Σ_{j<k} x^j / j!, so at the median x = m/2 the Poisson
    # sum is ½ (summed with fsum: every term positive), to the rounding of m (rel 1e-15 of x
    # moves the sum by ~x × density ≈ 1e-15 · sqrt(k))
    for k in (1, 2, 3, 10, 29, 30, 31, 250):
        x = _numeric.chi2_median(2.0 * k) / 2.0
        terms = [math.exp(j * math.log(x) - x - math.lgamma(j + 1.0)) for j in range(k)]
        assert math.fsum(terms) == pytest.approx(0.5, abs=1e-13)
    with pytest.raises(ValueError, match="degrees of freedom"):
        _numeric.chi2_median(0.0)


def test_dsp_and_reduce_import_no_heavy_scipy():
    """Importing the dsp and reduce layers loads none of scipy.signal/stats/ndimage/optimize."""
    code = (
        "import sys, json, mvtest.dsp, mvtest.io.validate, mvtest.reduce;"
        # a line fit uses the Kaiser noise window and the χ² median: neither loads scipy.special
        "import numpy as np; from mvtest.dsp.harmonics import harmonic_amplitudes;"
        "t = np.arange(4096) / 1024.0;"
        "harmonic_amplitudes(np.cos(2 * np.pi * 10.0 * t), 1024.0, 10.0, (1.0, 2.0));"
        "print(json.dumps(sorted(sys.modules)))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    mods = set(json.loads(out.stdout))
    heavy = {"scipy.signal", "scipy.stats", "scipy.ndimage", "scipy.optimize", "pandas"}
    heavy |= {"matplotlib", "scipy.special"}
    assert not heavy & mods, heavy & mods


def _vk_band(nd: int, p: int, r2: float) -> np.ndarray:
    """Upper banded ``I + r² D_pᵀ D_p`` (the Vold–Kalman normal equations), built densely."""
    coef = {1: [1.0, -1.0], 2: [1.0, -2.0, 1.0], 3: [-1.0, 3.0, -3.0, 1.0]}[p]
    dmat = np.zeros((nd - p, nd))
    for i in range(nd - p):
        dmat[i, i : i + p + 1] = coef
    a = np.eye(nd) + r2 * dmat.T @ dmat
    ab = np.zeros((p + 1, nd))
    for k in range(p + 1):
        ab[p - k, k:] = np.diagonal(a, k)
    return a, ab


@pytest.mark.parametrize("p", [1, 2, 3])
@pytest.mark.parametrize("extra", [1, 2, 7, 403])  # rows beyond the band: nd = p + extra
@pytest.mark.parametrize("r2", [0.0, 1.0, 751.0, 1e6])
def test_solveh_banded_upper_against_dense_and_scipy(p, extra, r2):
    """Banded LDLᵀ against numpy.linalg.solve (dense LU) and scipy.linalg.solveh_banded
    (LAPACK pbsv). Three backward-stable solvers of one system differ by ≲ cond(A) · ε · n^½
    relative (normwise, per right-hand side): the tolerance is 16 × that. A wrong band index
    or factor is off by O(1), not by a multiple of ε."""
    from scipy.linalg import solveh_banded

    nd = p + extra  # r² 751: the sample coast-downs (1 Hz at 40.96 Hz, p = 2)
    a, ab = _vk_band(nd, p, r2)
    rng = np.random.default_rng(nd + 10 * p)
    b = rng.standard_normal((nd, 5)) + 1j * rng.standard_normal((nd, 5))
    x = _numeric.solveh_banded_upper(ab, b)
    assert x.shape == b.shape and x.dtype == complex
    tol = 16.0 * np.linalg.cond(a) * np.finfo(float).eps * math.sqrt(nd)
    ref = np.linalg.solve(a, b)
    scale = np.linalg.norm(ref, axis=0)
    assert np.all(np.linalg.norm(x - ref, axis=0) <= tol * scale)
    sp = solveh_banded(ab, np.concatenate([b.real, b.imag], axis=1))
    sp = sp[:, :5] + 1j * sp[:, 5:]
    assert np.all(np.linalg.norm(x - sp, axis=0) <= tol * scale)
    # a real vector right-hand side keeps its shape and kind; the residual is ~ε small
    xr = _numeric.solveh_banded_upper(ab, b[:, 0].real)
    assert xr.shape == (nd,) and xr.dtype == float
    assert np.linalg.norm(a @ xr - b[:, 0].real) <= tol * np.linalg.norm(a) * np.linalg.norm(xr)


def test_solveh_banded_upper_random_spd_band():
    """A random SPD band (not Toeplitz): the same dense reference and tolerance."""
    rng = np.random.default_rng(3)
    nd, p = 60, 3
    m = np.zeros((nd, nd))
    for k in range(p + 1):
        m += np.diag(rng.standard_normal(nd - k), -k)
    a = m @ m.T + 0.1 * np.eye(nd)  # SPD, half-bandwidth 2p
    q = 2 * p
    ab = np.zeros((q + 1, nd))
    for k in range(q + 1):
        ab[q - k, k:] = np.diagonal(a, k)
    b = rng.standard_normal((nd, 3))
    x = _numeric.solveh_banded_upper(ab, b)
    tol = 16.0 * np.linalg.cond(a) * np.finfo(float).eps * math.sqrt(nd)
    ref = np.linalg.solve(a, b)
    assert np.all(np.linalg.norm(x - ref, axis=0) <= tol * np.linalg.norm(ref, axis=0))


def test_solveh_banded_upper_bad_input():
    ab = np.array([[0.0, 2.0], [1.0, 1.0]])  # [[1, 2], [2, 1]]: indefinite
    with pytest.raises(np.linalg.LinAlgError, match="not positive definite"):
        _numeric.solveh_banded_upper(ab, np.ones(2))
    with pytest.raises(ValueError, match="b has 3 rows, the matrix 2"):
        _numeric.solveh_banded_upper(np.ones((2, 2)), np.ones(3))


def test_next_fast_len_equals_scipy():
    """The 11-smooth length search equals scipy.fft.next_fast_len (complex) exactly."""
    from scipy import fft as sfft

    for n in list(range(0, 5000)) + [10**6 + 1, 2**31 + 1, 3 * 7**9 + 1, 123456789]:
        assert _numeric.next_fast_len(n) == sfft.next_fast_len(n), n
    with pytest.raises(ValueError, match="target must be >= 0"):
        _numeric.next_fast_len(-1)


def test_sweep_order_analysis_imports_no_scipy():
    """A coast-down's Vold–Kalman envelopes and the sweep-rate simulation load no scipy at all
    (scipy.linalg alone cost ~0.1 s, scipy.fft ~60 ms of every reduce of a sweep)."""
    code = (
        "import sys, json, numpy as np, mvtest.reduce;"
        "from mvtest.dsp import orders as O;"
        "fs = 1024.0; t = np.arange(10240) / fs; f = 80.0 - 3.0 * t;"
        "th = 2 * np.pi * (80.0 * t - 1.5 * t * t);"
        "k = slice(None, None, 64);"
        "prof = O.SpeedProfile(t[k], th[k], f[k], 0 * f[k], O.SOURCE_TACHO);"
        "O.vold_kalman_orders(np.cos(th)[None], fs, prof, (1.0, 2.0));"
        "O.imbalance_sweep_track(prof, t[100::500], 8, 1e-3, 50.0, 0.05);"
        "print(json.dumps(sorted(sys.modules)))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    mods = json.loads(out.stdout)
    assert not [m for m in mods if m == "scipy" or m.startswith("scipy.")]


def test_edge_padded_is_numpys_edge_pad():
    rng = np.random.default_rng(3)
    for n, h in [(1, 1), (1, 3), (7, 2), (50, 0), (50, 9)]:
        p = rng.standard_normal(n)
        # exact: copies of the same values
        assert np.array_equal(_numeric.edge_padded(p, h), np.pad(p, h, mode="edge")), (n, h)
