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
