"""Numpy versions of the few scipy.signal / scipy.ndimage / scipy.stats helpers dsp and reduce use.

Importing scipy.signal costs ~1 s of start-up (it pulls scipy.stats, scipy.interpolate …), and
every ingest and reduce process paid it for a window, a peak search and a running median. These
functions compute the same numbers with the same floating-point operations (so results are
identical to scipy's, not merely close; tests/test_dsp_numeric.py compares them exactly), and
fall back to a lazy scipy import only for what they do not implement (an exotic window name,
a linear detrend). The Kaiser window's Bessel function and the χ² median are numpy / pure Python
(scipy.special alone costs ~0.2 s of import): equal to scipy's to a few ulp, not bit for bit.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np

# cosine-sum coefficients of scipy.signal.windows' general_cosine windows (Hamming as scipy's
# general_hamming writes it: 1 − 0.54 is not the double nearest 0.46)
_COSINE_WINDOWS: dict[str, tuple[float, ...]] = {
    "hann": (0.5, 0.5),
    "hanning": (0.5, 0.5),
    "han": (0.5, 0.5),
    "hamming": (0.54, 1.0 - 0.54),
    "hamm": (0.54, 1.0 - 0.54),
    "ham": (0.54, 1.0 - 0.54),
    "blackman": (0.42, 0.50, 0.08),
    "black": (0.42, 0.50, 0.08),
    "blk": (0.42, 0.50, 0.08),
}
_BOXCAR = ("boxcar", "box", "ones", "rect", "rectangular")


def _cosine_window(m: int, a: tuple[float, ...]) -> np.ndarray:
    # scipy's _general_cosine_impl, periodic (sym=False): M + 1 points, the last dropped
    if m <= 1:
        return np.ones(m)
    fac = np.linspace(-np.pi, np.pi, m + 1, dtype=np.float64)
    w = np.zeros(m + 1, dtype=np.float64)
    for k in range(len(a)):
        w += a[k] * np.cos(k * fac)
    return w[:-1]


def _kaiser_window(m: int, beta: float) -> np.ndarray:
    # scipy.signal.windows.kaiser, periodic. Its i0 is numpy's (Cephes' Chebyshev coefficients,
    # as scipy.special's): importing scipy.special costs ~0.2 s of start-up, more than the rest
    # of a small run's reduction; the two agree to a few ulp (tests/test_dsp_numeric.py)
    if m <= 1:
        return np.ones(m)
    mm = m + 1
    n = np.arange(0, mm, dtype=np.float64)
    alpha = (mm - 1) / 2.0
    w = np.i0(beta * np.sqrt(1 - ((n - alpha) / alpha) ** 2.0)) / np.i0(
        np.asarray(beta, dtype=np.float64)
    )
    return w[:-1]


@functools.lru_cache(maxsize=32)
def _window_cached(window: Any, nperseg: int) -> np.ndarray:
    name, args = (window, ()) if isinstance(window, str) else (window[0], tuple(window[1:]))
    key = str(name).lower() if isinstance(name, str) else None
    if key in _COSINE_WINDOWS and not args:
        w = _cosine_window(nperseg, _COSINE_WINDOWS[key])
    elif key in _BOXCAR and not args:
        w = np.ones(nperseg)
    elif key in ("kaiser", "ksr") and len(args) == 1:
        w = _kaiser_window(nperseg, float(args[0]))
    else:
        from scipy import signal as sps  # rare windows only: ~1 s of import

        w = np.asarray(sps.get_window(window, nperseg), dtype=float)
    w.flags.writeable = False
    return w


def get_window(window: Any, nperseg: int) -> np.ndarray:
    """Periodic (DFT-even) window of ``nperseg`` samples, as :func:`scipy.signal.get_window`.

    ``window`` is a name (``"hann"``) or a tuple (``("kaiser", 14.0)``). Hann, Hamming,
    Blackman, boxcar and Kaiser are computed here with scipy's formulas; any other name is
    passed to scipy.signal (imported on that first use). The array is read-only (cached).
    """
    if isinstance(window, list):
        window = tuple(window)
    return _window_cached(window, int(nperseg))


def detrend_linear(seg: np.ndarray) -> np.ndarray:
    """Least-squares line removed along the last axis (:func:`scipy.signal.detrend` "linear")."""
    from scipy import signal as sps  # only for detrend="linear", never the default

    return sps.detrend(seg, type="linear", axis=-1)


def local_maxima(x: np.ndarray) -> np.ndarray:
    """Indices of the local maxima of 1-D ``x``, as scipy.signal's ``_local_maxima_1d``.

    A maximum is a sample (or a plateau of equal samples) with a smaller neighbour each side;
    a plateau's index is its middle (rounded down). The end samples are never maxima.
    """
    x = np.asarray(x, dtype=float)
    n = x.size
    if n < 3:
        return np.zeros(0, dtype=np.intp)
    # runs of equal samples: start index and value
    change = np.flatnonzero(x[1:] != x[:-1]) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change - 1, [n - 1]])
    v = x[starts]
    if v.size < 3:
        return np.zeros(0, dtype=np.intp)
    inner = slice(1, v.size - 1)
    is_max = (v[:-2] < v[inner]) & (v[2:] < v[inner])
    k = np.flatnonzero(is_max) + 1
    return ((starts[k] + ends[k]) // 2).astype(np.intp)


def peaks_with_distance(x: np.ndarray, distance: float) -> np.ndarray:
    """``scipy.signal.find_peaks(x, distance=distance)[0]``: maxima, weaker neighbours dropped.

    Peaks are visited from the highest (ties: numpy's argsort order, as scipy); each removes
    the not-yet-removed peaks closer than ``ceil(distance)`` samples.
    """
    peaks = local_maxima(x)
    if distance < 1:
        raise ValueError("distance must be >= 1")
    if peaks.size < 2:
        return peaks
    dist = math.ceil(distance)
    if np.min(np.diff(peaks)) >= dist:
        return peaks
    priority = np.asarray(x, dtype=float)[peaks]
    order = np.argsort(priority).tolist()
    # Python lists, not numpy element access, in the loop: a PSD has hundreds of maxima
    keep = [True] * peaks.size
    pk = peaks.tolist()
    for i in range(peaks.size - 1, -1, -1):
        j = order[i]
        if not keep[j]:
            continue
        k = j - 1
        while k >= 0 and pk[j] - pk[k] < dist:
            keep[k] = False
            k -= 1
        k = j + 1
        while k < peaks.size and pk[k] - pk[j] < dist:
            keep[k] = False
            k += 1
    return peaks[np.array(keep, dtype=bool)]


def median_last(a: np.ndarray) -> np.ndarray | float:
    """``np.median(a, axis=-1)`` with its arithmetic, without its wrapper's overhead.

    The same partition, the middle value (odd count) or the mean of the two middle ones
    (``(lo + hi) / 2``, as numpy's mean of two), NaN where the row holds a NaN: equal to
    numpy's median bit for bit (tests/test_dsp_numeric.py); ~4× cheaper on the short rows
    (tens of bins) the noise floors take it of, a few hundred times per run.
    """
    a = np.asarray(a, dtype=float)
    n = a.shape[-1]
    if n == 0:
        return np.median(a, axis=-1)  # numpy's warning and NaN
    h = n // 2
    # numpy's kth: the middle one(s) and the last (where a NaN sorts)
    if n % 2:
        part = np.partition(a, (h, -1), axis=-1)
        out = part[..., h]
    else:
        part = np.partition(a, (h - 1, h, -1), axis=-1)
        out = (part[..., h - 1] + part[..., h]) / 2.0
    nan = np.isnan(part[..., -1])
    if np.any(nan):
        out = np.where(nan, np.nan, out)
    return out[()] if out.ndim == 0 else out


def running_median(p: np.ndarray, width: int) -> np.ndarray:
    """Median over ``width`` (odd) samples centred on each, edges repeated.

    ``scipy.ndimage.median_filter(p, size=width, mode="nearest")`` for odd widths: each output
    is one of the inputs, so the two agree exactly.
    """
    p = np.asarray(p, dtype=float)
    width = int(width)
    if width < 1 or width % 2 == 0:
        raise ValueError(f"running median width must be odd and >= 1, got {width}")
    if width == 1:
        return p.copy()
    h = width // 2
    padded = np.pad(p, h, mode="edge")
    out = np.empty_like(p)
    views = np.lib.stride_tricks.sliding_window_view(padded, width)
    block = max(1, (1 << 21) // width)  # bounded temporary (~16 MiB)
    for s in range(0, p.size, block):
        out[s : s + block] = np.median(views[s : s + block], axis=-1)
    return out


def edge_padded(p: np.ndarray, h: int) -> np.ndarray:
    """``np.pad(p, h, mode="edge")`` of a non-empty 1-D array, without np.pad's overhead."""
    return np.concatenate([np.full(h, p[0]), p, np.full(h, p[-1])])


def running_median_at(p: np.ndarray, width: int, idx: np.ndarray) -> np.ndarray:
    """:func:`running_median` evaluated at the indices ``idx`` only (the same values)."""
    p = np.asarray(p, dtype=float)
    width = int(width)
    if width < 1 or width % 2 == 0:
        raise ValueError(f"running median width must be odd and >= 1, got {width}")
    idx = np.asarray(idx, dtype=np.intp)
    if width == 1:
        return p[idx].copy()
    h = width // 2
    if p.size == 0:
        raise ValueError("running median of an empty array")
    # the edge-padded windows at idx gathered directly (the rows np.pad + sliding_window_view
    # would give, without those wrappers' overhead: two short PSDs per run)
    padded = edge_padded(p, h)
    # the median of an odd count is its middle order statistic: a partition, no mean
    return np.partition(padded[idx[..., None] + np.arange(width)], h, axis=-1)[..., h]


def _log_gamma_prefactor(a: float, x: float) -> float:
    """``ln(x^a e^{-x} / Γ(a + 1))`` without the cancellation of its large terms near x ≈ a.

    For a ≥ 30 the terms (each ~ a ln a) are regrouped as ``a (log1p(u) − u)`` (u = x/a − 1,
    accurate by log1p) minus Stirling's ``½ ln(2πa) + 1/(12a) − 1/(360a³) + 1/(1260a⁵) −
    1/(1680a⁷)`` (truncation < 1e-16 there), so the result keeps ~1e-16 of absolute accuracy
    where the direct sum would lose ``log10(a ln a)`` digits.
    """
    if a < 30.0:
        return a * math.log(x) - x - math.lgamma(a + 1.0)
    u = x / a - 1.0
    inv = 1.0 / a
    inv2 = inv * inv
    stirling = inv * (1 / 12 - inv2 * (1 / 360 - inv2 * (1 / 1260 - inv2 / 1680)))
    return a * (math.log1p(u) - u) - 0.5 * math.log(2.0 * math.pi * a) - stirling


def _gamma_p(a: float, x: float) -> float:
    """Regularised lower incomplete gamma ``P(a, x)`` (Numerical Recipes' gser / gcf)."""
    if x <= 0.0:
        return 0.0
    pref = math.exp(_log_gamma_prefactor(a, x))
    if x < a + 1.0:
        # P = x^a e^{-x}/Γ(a+1) Σ_n x^n / ((a+1)…(a+n)): terms fall since x < a + 1
        term, total, k = 1.0, 1.0, a
        while True:
            k += 1.0
            term *= x / k
            total += term
            if term < total * 1e-17:
                return pref * total
    # Q = x^a e^{-x}/Γ(a) · 1/(x + 1 − a − 1·(1−a)/(x + 3 − a − …)) by Lentz's method
    tiny = 1e-300
    b = x + 1.0 - a
    c, d = 1.0 / tiny, 1.0 / b
    h = d
    for i in range(1, 10_000):
        an = -i * (i - a)
        b += 2.0
        d = an * d + b
        d = tiny if abs(d) < tiny else d
        c = b + an / c
        c = tiny if abs(c) < tiny else c
        d = 1.0 / d
        delta = d * c
        h *= delta
        if abs(delta - 1.0) < 1e-16:
            break
    return 1.0 - pref * a * h  # x^a e^{-x}/Γ(a) = a · pref


@functools.lru_cache(maxsize=256)
def chi2_median(nu: float) -> float:
    """Median of a χ² distribution of ``nu`` degrees of freedom (``scipy.stats.chi2.median``).

    ``2 x`` with ``P(ν/2, x) = ½`` (χ²_ν is 2 × Gamma(ν/2)), solved by Halley's method from
    the Wilson–Hilferty median ``a (1 − 1/(9a))³`` (a = ν/2; for a < 1 the small-x asymptote
    ``(Γ(a+1)/2)^{1/a}``): pure Python, since importing scipy.special (its gammaincinv) cost
    ~0.2 s of every reduce's start-up. Agrees with scipy to ~1e-15 relative
    (tests/test_dsp_numeric.py).
    """
    a = float(nu) / 2.0
    if not (math.isfinite(a) and a > 0.0):
        raise ValueError(f"chi2 degrees of freedom must be positive and finite, got {nu!r}")
    if a >= 1.0:
        x = a * (1.0 - 1.0 / (9.0 * a)) ** 3
    else:
        x = math.exp((math.lgamma(a + 1.0) - math.log(2.0)) / a)
    for _ in range(100):
        f = _gamma_p(a, x) - 0.5
        # P'(x) = x^(a−1) e^{−x} / Γ(a) = a · pref / x; P''/P' = (a − 1)/x − 1
        d1 = a * math.exp(_log_gamma_prefactor(a, x)) / x
        r = f / d1
        step = r / (1.0 - 0.5 * r * ((a - 1.0) / x - 1.0))
        x_new = x - step if x - step > 0.0 else 0.5 * x
        if abs(x_new - x) <= 4e-16 * x:
            x = x_new
            break
        x = x_new
    return 2.0 * x


def solveh_banded_upper(ab: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve ``A x = b`` for a symmetric positive definite banded ``A`` (banded LDLᵀ).

    :func:`scipy.linalg.solveh_banded` (upper form) without its import: scipy.linalg costs
    ~0.1 s of start-up (it pulls scipy._lib's array-API layer), more than the solve it does
    here — a Vold–Kalman system of a few thousand rows, half-bandwidth 2 or 3.

    Parameters
    ----------
    ab : numpy.ndarray
        ``A`` in upper banded storage, shape (p + 1, n): ``ab[p + i − j, j] = A[i, j]`` for
        ``i ≤ j`` (the layout of solveh_banded's ``lower=False``).
    b : numpy.ndarray
        Right-hand sides, shape (n,) or (n, k); real or complex (a complex ``b`` is solved as
        its real and imaginary parts, with the one real factorisation).

    Returns
    -------
    numpy.ndarray
        ``x``, the shape and kind of ``b``.

    Raises
    ------
    numpy.linalg.LinAlgError
        If ``A`` is not positive definite (a pivot ``≤ 0``).

    Notes
    -----
    ``A = L D Lᵀ``, ``L`` unit lower triangular with ``p`` sub-diagonals: the factorisation
    is a scalar loop over the rows (``O(n p²)`` flops in plain Python floats, cheaper than
    numpy calls on scalars); the two substitutions are ``O(n p)`` vector operations over the
    right-hand sides. Backward stable as Cholesky is for SPD matrices (no pivoting needed):
    the error is ``~ cond(A) · ε`` relative (tests/test_dsp_numeric.py).
    """
    ab = np.asarray(ab, dtype=float)
    p = ab.shape[0] - 1
    n = ab.shape[1]
    bb = np.asarray(b)
    if bb.shape[0] != n:
        raise ValueError(f"b has {bb.shape[0]} rows, the matrix {n}")
    # band[k][j] = A[j - k, j]: the k-th super-diagonal, as lists of Python floats
    band = [ab[p - k].tolist() for k in range(p + 1)]
    d = [0.0] * n
    # low[k][i] = L[i, i - k] (k = 1 … p); low[0] unused
    low = [[0.0] * n for _ in range(p + 1)]
    for j in range(n):
        s = band[0][j]
        for k in range(1, min(p, j) + 1):
            lk = low[k][j]
            s -= lk * lk * d[j - k]
        if not s > 0.0:
            raise np.linalg.LinAlgError(f"matrix not positive definite (pivot {j}: {s!r})")
        d[j] = s
        for i in range(j + 1, min(j + p, n - 1) + 1):
            # L[i, j] = (A[j, i] − Σ_{k<j} L[i, k] L[j, k] d_k) / d_j over the shared band
            t = band[i - j][i]
            for k in range(max(i - p, 0), j):
                t -= low[i - k][i] * low[j - k][j] * d[k]
            low[i - j][i] = t / d[j]
    x = np.array(bb, dtype=np.result_type(bb.dtype, float), order="C", copy=True)
    if n == 0:
        return x
    out = x
    if np.iscomplexobj(x):  # real and imaginary parts side by side: real products only
        x = x.reshape(n, -1).view(float)
    # forward: L y = b, rows in order; the p sub-diagonal factors of row j as one small vector
    lr = np.zeros((n, p))  # lr[j, p − k] = L[j, j − k]
    for k in range(1, p + 1):
        lr[k:, p - k] = low[k][k:]
    for j in range(1, n):
        k0 = max(0, j - p)
        x[j] -= lr[j, p - (j - k0) :] @ x[k0:j]
    x /= np.asarray(d).reshape((n,) + (1,) * (x.ndim - 1))
    # backward: Lᵀ x = y, rows in reverse; row j needs L[j + k, j] = low[k][j + k]
    ur = np.zeros((n, p))  # ur[j, k − 1] = L[j + k, j]
    for k in range(1, p + 1):
        ur[: n - k, k - 1] = low[k][k:]
    for j in range(n - 2, -1, -1):
        k1 = min(n, j + p + 1)
        x[j] -= ur[j, : k1 - j - 1] @ x[j + 1 : k1]
    return out


def next_fast_len(target: int) -> int:
    """Smallest 11-smooth integer ``≥ target`` (a length pocketfft transforms fast).

    :func:`scipy.fft.next_fast_len` of a complex transform (``real=False``: pocketfft's
    ``good_size`` over the factors 2, 3, 5, 7, 11), without importing scipy.fft (~60 ms of
    start-up: it pulls scipy.special). numpy's FFT is pocketfft too (numpy ≥ 1.17), fast on
    the same lengths.
    """
    n = int(target)
    if n < 0:
        raise ValueError(f"target must be >= 0, got {target!r}")
    if n <= 6:  # 0 … 6 are all 11-smooth (scipy returns them as they are)
        return n
    best = 2 * n
    f11 = 1
    while f11 < best:
        f7 = f11
        while f7 < best:
            f5 = f7
            while f5 < best:
                f3 = f5
                while f3 < best:
                    f2 = f3
                    while f2 < n:
                        f2 *= 2
                    if f2 == n:
                        return n
                    best = min(best, f2)
                    f3 *= 3
                f5 *= 5
            f7 *= 7
        f11 *= 11
    return best
