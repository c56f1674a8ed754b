"""Spin frequency from vibration: one joint fit of the fundamental over all the run's orders.

A spinning wheel's vibration carries lines at exact multiples ``o × f`` of its spin frequency f
(the configured orders: 0.5, 1, 2 …, also non-integer ones such as 5.4). Taking the largest bin
near the nominal speed fails when a sub-harmonic or another order is stronger than the 1×, or a
non-harmonic line (a motor's electrical frequency, a mains harmonic) sits 1–2 bins from it. This
estimator instead

1. accumulates the Hann-windowed DTFT of every channel on a fixed grid of half-bin spacing
   ``δ = fs / (2 N)`` covering each order's search band ``o × nominal × (1 ± search)`` (plus a
   margin of 8 bins each side): sums over samples with their absolute index, so chunks add up
   exactly (the streaming and in-memory paths are one computation);
2. picks the fundamental with a **harmonic comb**: for every candidate f in
   ``nominal × (1 ± search)`` (step ``δ / (2 o_max)``) the score is the sum over orders of
   ``ln(P(o f) / floor_o)`` for the teeth whose channel-summed power stands ``DETECT_DB`` above
   its band's median — so a single strong line (an order or a non-harmonic one) cannot outscore
   the comb whose teeth all land on lines, and the search band (narrower than ±1/3) keeps f/2
   and 2f out (the octave guard is the nominal speed);
3. refines f by **nonlinear least squares in the frequency domain**: the grid values within
   ±6 bins of each line are fitted with the exact DTFT of a windowed sinusoid at each line
   (``β W(ν − F) + β̄ W(ν + F)``, W the Hann window's closed-form DTFT) plus the mean
   (``μ W(ν)``), amplitudes per channel, F = o f shared. The model is exact for noise-free data,
   so the fit is too, whatever the chunking. A residual peak standing ``DETECT_DB`` above the
   floor within a line's fit window is a **non-harmonic line**: it joins the model with its own
   frequency and the fit is repeated (at most ``MAX_EXTRA_LINES``), which resolves it from the
   harmonic instead of letting it pull f.

The uncertainty ``sigma_hz`` is the first-order (sandwich) covariance of that least-squares fit
for white noise at each band's floor (median power over the band, lines excluded), with the
exact correlation of Hann-windowed DTFT values (the DTFT of w²).

A record longer than :data:`CORE_SAMPLES` is one fixed-size problem instead (its grid would
grow with the record): the steps above on its first ``CORE_SAMPLES`` samples give the spin f0
and the lines; the windowed DFT of every half-overlapping segment of the whole record at each
line ``o × f0`` then gives the lines' phases, whose drift across the record is the correction
to f0 (one parameter, least squares over orders and channels; ``sigma_hz`` from the phases'
scatter).

Pure numpy; nothing of scipy.signal.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from mvtest.dsp._common import DspError, as_signal, check_fs, check_positive
from mvtest.dsp._numeric import median_last

#: Orders the comb uses when the caller configures none (ingest): reduce's default orders.
DEFAULT_SPIN_ORDERS: tuple[float, ...] = (0.5, 1.0, 2.0, 3.0, 4.0, 5.0)
#: Fewest revolutions at the nominal speed the record must span: the 0.5× and 1× lines are then
#: 4 record bins apart, twice the Hann main lobe's half width, so every order is separable.
MIN_REVOLUTIONS = 8.0
#: A comb tooth counts, and a residual peak becomes a non-harmonic line, when its power stands
#: this far above the band's median (dB). Noise alone exceeds 15 dB with probability
#: exp(−ln 2 · 10^1.5) ≈ 3e-10 per grid point.
DETECT_DB = 15.0
#: Grid power below this fraction of the strongest is never a line (−100 dB): the Hann
#: sidelobes of a line reach it some 20 bins away, so exact data's leakage is not taken for one.
LINE_FLOOR = 1e-10
#: At most this many non-harmonic lines are added to the fit.
MAX_EXTRA_LINES = 3
#: Highest line frequency used, as a fraction of the sample rate (as reduce's line fit).
MAX_LINE_FRACTION = 0.45

_MARGIN_BINS = 8  # grid beyond each band edge (record bins): the floor and the fit windows
_FIT_BINS = 6  # fit window half width around each line (record bins)
_FLOOR_EXCLUDE_BINS = 3  # points this close to a fitted line are not floor
_RFFT_MAX = 1 << 24  # a whole record up to 2^23 samples takes the one-FFT path (≤ 128 MiB/row)
_MIN_BLOCK = 1 << 16  # streaming: samples per transformed block, at least
#: A longer record is estimated from a fixed-size problem (:class:`_PhaseRefinement`): the
#: joint fit on its first ``CORE_SAMPLES`` samples, refined by the lines' phases across
#: segments of the whole record, so the cost per sample does not grow with the record.
CORE_SAMPLES = 1 << 20
_SEGMENT_SEPARATION_BINS = 16  # refinement segments: lines at least this many segment bins apart


@dataclass(frozen=True)
class SpinEstimate:
    """Result of :class:`StreamingSpin` / :func:`estimate_spin`.

    Parameters
    ----------
    spin_hz : float
        Spin frequency (Hz).
    sigma_hz : float
        Its 1σ uncertainty from the fit (Hz); 0 for noise-free data.
    orders : tuple of float
        The orders in the fit (those of the configured ones below ``0.45 fs``).
    extra_lines_hz : tuple of float
        Non-harmonic lines resolved beside the harmonics (Hz), to be fitted as nuisance lines
        by the amplitude fit (:func:`mvtest.dsp.harmonics.harmonic_amplitudes` ``extra_hz``).
    n_revolutions : float
        Revolutions the record spans at the nominal speed.
    """

    spin_hz: float
    sigma_hz: float
    orders: tuple[float, ...]
    extra_lines_hz: tuple[float, ...]
    n_revolutions: float


def _dirichlet(theta: np.ndarray, n: int) -> np.ndarray:
    """``Σ_{k=0}^{n-1} e^{-iθk}`` in closed form (n where θ is a multiple of 2π)."""
    half = 0.5 * theta
    s = np.sin(half)
    small = np.abs(s) < 1e-15
    d = np.exp(-1j * half * (n - 1)) * (np.sin(n * half) / np.where(small, 1.0, s))
    return np.where(small, float(n), d)


_HANN_COEF = {1: (0.5, -0.5), 2: (0.375, -0.5, 0.125)}  # cosine-sum coefficients of w, w²


def hann_dtft(nu_hz, fs_hz: float, n: int, *, power: int = 1) -> np.ndarray:
    """DTFT ``Σ_k w[k]^power e^{−2πi ν k / fs}`` of the symmetric Hann window of n samples.

    Parameters
    ----------
    nu_hz : array_like
        Frequencies (Hz).
    fs_hz : float
        Sample rate (Hz).
    n : int
        Window length.
    power : {1, 2}
        1: the window ``w = ½ − ½ cos(2πk/(n−1))``; 2: its square (the noise correlation of
        windowed DTFT values).
    """
    theta = 2.0 * np.pi * np.asarray(nu_hz, dtype=float) / fs_hz
    a = 2.0 * np.pi / (n - 1)
    coef = _HANN_COEF[power]
    # every shifted kernel in one call (θ, θ ∓ a, θ ∓ 2a): one pass of ufuncs over a stacked
    # array instead of 3 or 5 passes over small ones (the fit calls this hundreds of times)
    m = len(coef) - 1
    shifts = np.array([0.0] + [s * k * a for k in range(1, m + 1) for s in (-1.0, 1.0)])
    d = _dirichlet(theta[None, ...] - shifts.reshape((-1,) + (1,) * theta.ndim), n)
    out = coef[0] * d[0]
    for k in range(1, m + 1):
        out = out + 0.5 * coef[k] * (d[2 * k - 1] + d[2 * k])
    return out


_EXP4 = np.array([1.0, -1j, -1.0, 1j])  # e^{−iπk/2} for k mod 4
#: Grid kernels this close to a singular point of the Dirichlet kernels (half-bin steps; the
#: singular points are at 0 and ±2n/(n−1)) are taken from :func:`hann_dtft` itself.
_NEAR_STEPS = 4.0
#: Kernel values per block of :meth:`_Fit._design_batch` (points × 2 × batch × lines): the
#: temporaries of a block stay within a core's cache.
_DESIGN_BLOCK = 8192


#: ``e^{iπk/(2n)}`` for k = −2n … 2n, by record length n (:func:`_hann_on_grid`): a campaign's
#: runs share a length, so one table serves all their fits (bounded: short records only).
_HALF_ANGLE_TABLES: dict[int, np.ndarray] = {}
_HALF_ANGLE_MAX_N = 1 << 16  # longer records: sin and cos per value (a table would be > 4 MiB)


def _kept(cache: dict, key: Any, make: Callable[[], np.ndarray]) -> np.ndarray:
    """``cache[key]``, made by ``make()`` the first time it is asked for.

    The per-record-length tables: a campaign's runs share a length, so the cache holds a few
    keys at a time (cleared when a fifth comes).
    """
    value = cache.get(key)
    if value is None:
        if len(cache) >= 4:
            cache.clear()
        value = cache[key] = make()
    return value


def _half_angle_table(n: int) -> np.ndarray | None:
    """``e^{iπk/(2n)}``, k = −2n … 2n (index k + 2n), or None for a record too long to table."""
    if n > _HALF_ANGLE_MAX_N:
        return None
    return _kept(
        _HALF_ANGLE_TABLES, n, lambda: np.exp(1j * (np.pi / (2 * n)) * np.arange(-2 * n, 2 * n + 1))
    )


def _grid_tabled(j: np.ndarray, xk: np.ndarray, n: int) -> bool:
    """Whether :func:`_hann_on_grid` takes ``e^{iθ/2}`` from the table for these operands.

    ``xk`` are the lines' integer positions (``rint`` of x, as integers). The table serves
    records up to :data:`_HALF_ANGLE_MAX_N` samples when every ``j − xk`` lies in
    ``[−2n, 2n]``: that range from its operands' (exact integers), two reductions of j and
    xk, not of the broadcast difference.
    """
    return bool(
        n <= _HALF_ANGLE_MAX_N
        and np.size(j)
        and np.size(xk)
        and -2 * n <= np.min(j) - np.max(xk)
        and np.max(j) - np.min(xk) <= 2 * n
    )


def _hann_on_grid(
    j: np.ndarray, x: np.ndarray, n: int, *, tabled: bool | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """``hann_dtft((j − x) δ, fs, n)`` on the half-bin grid δ = fs / (2n), to rounding.

    ``j`` (integer grid indices) and ``x`` (real positions in grid steps) broadcast together.
    With u = j − x: θ/2 = πu / (2n) and nθ/2 = πu / 2, so the three Dirichlet kernels of the
    Hann window share one phase factor and their numerators follow from sin(πu/2), cos(πu/2)
    — exact from u's integer part mod 4 and the per-line ``sin/cos(π x_frac / 2)`` — and the
    sine and cosine of θ/2 (the fit's cost). For records up to :data:`_HALF_ANGLE_MAX_N`
    samples those come from a table of ``e^{iπk/(2n)}`` at the integer part k = j − rint(x)
    turned by the per-line ``e^{−iπ x_frac/(2n)}``: one gather and one product per value
    instead of two transcendental functions, each part with its own relative precision, so
    sin(θ/2) keeps its relative precision wherever |u| ≥ :data:`_NEAR_STEPS` (|k| exceeds
    |x_frac| ≤ ½ there). The absolute error is that of :func:`hann_dtft`, a few ulps of the
    peak n/2. Within :data:`_NEAR_STEPS` of the kernels' singular points, where the ratio
    of two small sines needs both from one argument, the values are left 0 and flagged in the
    returned mask: the caller takes them from :func:`hann_dtft` (its own frequencies).

    ``tabled`` (default: decided here from ``j`` and ``x``) says whether the table serves, as
    :func:`_grid_tabled` decides it: a caller that evaluates one set of points in blocks
    passes the whole set's decision, so every block takes the path the whole would.

    Returns
    -------
    w : ndarray of complex
        The kernel values (0 where ``near``).
    near : ndarray of bool
        Where the caller must supply the value.
    """
    xi = np.rint(x)
    xf = x - xi  # in [-1/2, 1/2]: sin(πu/2), cos(πu/2) keep relative precision near zeros
    xk = xi.astype(np.int64)
    kk = j - xk
    u = kk - xf
    if tabled is None:
        tabled = _grid_tabled(j, xk, n)
    if tabled and kk.size:
        table = _half_angle_table(n)
        half = table[kk + 2 * n] * np.exp(-1j * (np.pi / (2 * n)) * xf)  # e^{iθ/2}
        c0, s0 = half.real, half.imag
    else:
        h = (np.pi / (2 * n)) * u  # θ/2
        s0, c0 = np.sin(h), np.cos(h)
        half = c0 + 1j * s0
    e = _EXP4[kk & 3] * np.exp(0.5j * np.pi * xf)  # e^{−iπu/2} = cos(nθ/2) − i sin(nθ/2)
    cn, msn = e.real, e.imag  # cos(nθ/2), −sin(nθ/2)
    # ½ D(θ) − ¼ (D(θ − a) + D(θ + a)), D the Dirichlet kernels, a = 2π/(n−1): they share the
    # phase e^{−i(n−1)θ/2} (a shift by a turns it by π, as it turns their numerators), and
    # with s = sin(a/2) the real factor reduces to ½ s² cos(θ/2) sin(θ/2 − nθ/2) /
    # (sin(θ/2) (sin²(θ/2) − s²))
    s2 = math.sin(math.pi / (n - 1)) ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        # cn s0 − sn c0 as cn s0 + (−sn) c0: the same bits (negation is exact), one pass less
        amp = (0.5 * s2) * c0 * (cn * s0 + msn * c0) / (s0 * (s0 * s0 - s2))
    near = np.abs(u) < _NEAR_STEPS
    amp[near] = 0.0
    out = e * half  # e^{−i(n−1)θ/2}
    out *= amp
    return out, near


#: w² kernels on the half-bin grid, by (fs, n): a campaign's runs share a record length, so
#: the table of one run's sigma serves the next (bounded: short records only, a few lengths).
_W2_TABLES: dict[tuple[float, int], tuple[int, np.ndarray]] = {}
_W2_TABLE_MAX = 1 << 18  # entries of one table (4 MiB)


def _w2_on_grid(
    fs_hz: float, n: int, delta: float, m: np.ndarray, span: tuple[int, int] | None = None
) -> np.ndarray:
    """``hann_dtft(m δ, fs, n, power=2)`` for integer grid steps m (any shape).

    Each distinct m is evaluated once (a presence table over their range instead of a sort of
    all of them), and kept per (fs, n) for the next call while the range is short; the values
    are :func:`hann_dtft`'s own, element by element. ``span``: m's (min, max) when the caller
    knows them (from the operands of a difference or sum), else reduced from m.
    """
    lo, hi = (int(m.min()), int(m.max())) if span is None else (int(span[0]), int(span[1]))
    key = (float(fs_hz), int(n))
    cached = _W2_TABLES.get(key)
    if cached is not None and cached[0] <= lo and hi < cached[0] + cached[1].size:
        return cached[1][m - cached[0]]
    if cached is not None:  # widen the cached range to cover this one too
        lo, hi = min(lo, cached[0]), max(hi, cached[0] + cached[1].size - 1)
    # every step two grid indices (1 … n − 1) can differ or add up to: one table per record
    # length serves every run of a campaign whatever its speed (a table widened run after run
    # was recomputed for most of them)
    if 3 * n <= _W2_TABLE_MAX:
        lo, hi = min(lo, -(n - 1)), max(hi, 2 * (n - 1))
    if hi - lo + 1 <= _W2_TABLE_MAX:
        table = hann_dtft(np.arange(lo, hi + 1) * delta, fs_hz, n, power=2)
        if len(_W2_TABLES) >= 4:  # a few record lengths at a time
            _W2_TABLES.clear()
        _W2_TABLES[key] = (lo, table)
        return table[m - lo]
    present = np.zeros(hi - lo + 1, dtype=bool)
    present[m - lo] = True
    uniq = np.flatnonzero(present)
    slot = np.cumsum(present) - 1  # value − lo → its position in uniq
    return hann_dtft((uniq + lo) * delta, fs_hz, n, power=2)[slot[m - lo]]


#: The mean's column ``W(j δ)`` at every grid index j = 0 … n − 1, by (fs, n): the grid of
#: every run of a campaign's record length is a subset, so one table serves all their fits
#: (bounded: short records only, a few lengths).
_MEAN_TABLES: dict[tuple[float, int], np.ndarray] = {}


def _mean_table(fs_hz: float, n: int, delta: float) -> np.ndarray | None:
    """``hann_dtft(j δ, fs, n)`` for j = 0 … n − 1 (index j), or None for a long record.

    The values are :func:`hann_dtft`'s own, element by element (``j δ`` the grid's
    frequencies as :class:`StreamingSpin` forms them), computed once per record length
    instead of once per run over its grid.
    """
    if n > _HALF_ANGLE_MAX_N:
        return None
    return _kept(
        _MEAN_TABLES, (float(fs_hz), int(n)), lambda: hann_dtft(np.arange(n) * delta, fs_hz, n)
    )


#: The whole-record Hann window by record length (short records: a campaign's runs share one).
_RECORD_WINDOWS: dict[int, np.ndarray] = {}


def _record_window(n: int) -> np.ndarray | None:
    """``0.5 − 0.5 cos(2πk/(n−1))``, k = 0 … n − 1 (read-only), or None for a long record.

    The values :meth:`StreamingSpin._transform` computes for a whole record, once per length.
    """
    if n > _HALF_ANGLE_MAX_N:
        return None

    def make() -> np.ndarray:
        w = 0.5 - 0.5 * np.cos(2.0 * np.pi * np.arange(n) / (n - 1))
        w.flags.writeable = False
        return w

    return _kept(_RECORD_WINDOWS, n, make)


class _Czt:
    """``Σ_s y[s] e^{−2πi (j0 + j) s / two_n}``, j = 0..k−1, for blocks of m samples (Bluestein).

    Phases are reduced modulo the period in integers, so they are exact whatever the record
    length. The chirps and the filter's FFT depend on (m, j0, k, two_n) only: computed once and
    reused for every block of that length (a streamed record's blocks all have one length but
    the last), so a block costs two FFTs and two products per channel.
    """

    def __init__(self, m: int, j0: int, k: int, two_n: int):
        from scipy import fft as spfft  # lazy: only when a long record is streamed

        self._fft = spfft
        s = np.arange(m, dtype=np.int64)
        # e^{-2πi j0 s/2N} · e^{-πi s²/2N}: js = (j² + s² − (j − s)²)/2
        ph = (j0 * s + (s * s % (2 * two_n)) * 0.5) % two_n
        self.chirp_in = np.exp(-2j * np.pi * ph / two_n)
        self.size = size = spfft.next_fast_len(m + k - 1)
        lag = np.concatenate([np.arange(k), np.arange(-(m - 1), 0)]).astype(np.int64)
        v = np.exp(1j * np.pi * ((lag * lag) % (2 * two_n)) / two_n)
        vv = np.zeros(size, dtype=complex)
        vv[:k] = v[:k]
        if m > 1:
            vv[size - (m - 1) :] = v[k:]
        self.filter = spfft.fft(vv)
        jj = np.arange(k, dtype=np.int64)
        self.chirp_out = np.exp(-1j * np.pi * ((jj * jj) % (2 * two_n)) / two_n)
        self.k = k

    def __call__(self, y: np.ndarray) -> np.ndarray:
        """The k sums for each row of ``y`` (channels, m): one channel at a time (memory)."""
        out = np.empty((y.shape[0], self.k), dtype=complex)
        for c in range(y.shape[0]):
            f = self._fft.fft(y[c] * self.chirp_in, self.size)
            f *= self.filter
            out[c] = self._fft.ifft(f)[: self.k] * self.chirp_out
        return out


def _czt_block(y: np.ndarray, j0: int, k: int, two_n: int) -> np.ndarray:
    """``Σ_s y[s] e^{−2πi (j0 + j) s / two_n}`` for j = 0..k−1 (Bluestein, exact phases)."""
    return _Czt(y.shape[-1], j0, k, two_n)(np.atleast_2d(y))


class StreamingSpin:
    """The spin estimate accumulated over successive chunks (equal to one chunk of the whole).

    Parameters
    ----------
    fs_hz : float
        Sample rate (Hz).
    n_total : int
        Samples of the whole record (the Hann window spans it).
    nominal_hz : float
        Nominal spin frequency (Hz).
    orders : sequence of float
        The orders the run carries (the comb's teeth); those above ``0.45 fs`` are dropped.
    search : float
        Half-width of the search band for f, as a fraction of the nominal (0 < search < 1/3:
        a wider band would admit f/2 or 2f).
    core_samples : int, optional
        A record longer than this (default :data:`CORE_SAMPLES`) is estimated as a fixed-size
        problem: the fit on its first ``core_samples`` samples, refined by the lines' phases
        across half-overlapping segments of the whole record (see :class:`_PhaseRefinement`).
        The exact whole-record fit is kept for shorter records, and for spins too slow for
        segments of at most ``core_samples / 4`` samples to separate the lines.

    Raises
    ------
    DspError
        Bad arguments; the record spans fewer than :data:`MIN_REVOLUTIONS` revolutions at the
        nominal speed; no order's band lies below ``0.45 fs``.

    Notes
    -----
    Memory: one complex value per channel and grid point; the grid has
    ``Σ_o (4 o × search × nominal × T + 32)`` points (T the record's duration), e.g. 1200 for
    six orders at 300 rpm, ±10 %, 10 s. The whole record given at once (up to 2^23 samples)
    costs one real FFT of 2N points per channel (the grid is that DFT's bins); streamed chunks
    are gathered into blocks of at least twice the grid's span, each costing two FFTs of
    (block + span) points per channel (Bluestein), so the time is linear in the record length
    and the memory bounded by a few blocks — but the grid, and so each block, grows with the
    record: above ``core_samples`` the fixed-size problem takes over (the core's samples kept
    once, a few values per segment; one small matrix product per sample and channel). On a
    stationary record its error is at most that of the whole-record fit (tests/test_dsp_spin.py).
    """

    def __init__(
        self,
        fs_hz: float,
        n_total: int,
        nominal_hz: float,
        orders: Sequence[float] = DEFAULT_SPIN_ORDERS,
        *,
        search: float = 0.1,
        core_samples: int | None = None,
    ) -> None:
        fs = check_fs(fs_hz)
        nominal = check_positive("nominal_hz", nominal_hz)
        if not 0.0 < float(search) < 1.0 / 3.0:
            raise DspError(f"search must be a fraction in (0, 1/3), got {search!r}")
        if isinstance(n_total, bool) or int(n_total) != n_total or int(n_total) < 8:
            raise DspError(f"n_total must be an integer >= 8, got {n_total!r}")
        try:
            all_orders = sorted({float(o) for o in orders})
        except TypeError:
            raise DspError(f"orders must be a sequence of numbers, got {orders!r}") from None
        if not all_orders or any(not math.isfinite(o) or o <= 0 for o in all_orders):
            raise DspError(f"orders must be positive numbers, got {tuple(orders)!r}")
        n = int(n_total)
        self.fs_hz, self.n_total, self.nominal_hz, self.search = fs, n, nominal, float(search)
        self.n_revolutions = nominal * n / fs
        if self.n_revolutions < MIN_REVOLUTIONS:
            raise DspError(
                f"record spans {self.n_revolutions:.3g} revolutions at the nominal "
                f"{nominal:.4g} Hz ({n / fs:.3g} s); the spin estimate needs "
                f"{MIN_REVOLUTIONS:g}"
            )
        self.orders = tuple(
            o for o in all_orders if o * nominal * (1 + search) < MAX_LINE_FRACTION * fs
        )
        if not self.orders:
            raise DspError(
                f"every order's band of nominal {nominal:.4g} Hz ± {search:.0%} reaches "
                f"{MAX_LINE_FRACTION:g} × fs = {MAX_LINE_FRACTION * fs:.4g} Hz"
            )
        self.df = fs / n
        self.delta = fs / (2 * n)  # grid step: half a record bin
        self.two_n = 2 * n
        bands = []
        jmax = int(math.floor(0.5 * fs / self.delta)) - 1
        for o in self.orders:
            lo = int(math.floor(o * nominal * (1 - search) / self.delta)) - 2 * _MARGIN_BINS
            hi = int(math.ceil(o * nominal * (1 + search) / self.delta)) + 2 * _MARGIN_BINS
            bands.append((max(lo, 1), min(hi, jmax)))
        self.bands = bands
        # the bands' points, sorted, each once (np.unique's values: it would import numpy.ma,
        # ~6 ms of every ingest's start-up)
        idx = np.sort(np.concatenate([np.arange(a, b + 1) for a, b in bands]))
        idx = idx[np.concatenate(([True], idx[1:] != idx[:-1]))]
        self.idx = idx
        self.nu = idx * self.delta
        self._y: np.ndarray | None = None
        self._mean_grid: np.ndarray | None = None  # the fit's mean column (W(ν), whole grid)
        self._band_slice: list[slice] | None = None  # the bands' points: slices of the grid
        self._band_of: np.ndarray | None = None  # each grid point's band (the last it lies in)
        self._power_ch: np.ndarray | None = None  # |y|² per channel and grid point
        self._power: np.ndarray | None = None  # its channel sum
        self._wsum2: float | None = None  # Σ w² of the record's window
        self._sum: np.ndarray | None = None
        self._sum2: np.ndarray | None = None
        self.n_samples = 0
        # streaming blocks: at least 4 × the longest band, so a block's Bluestein transforms
        # ((block + band) points) cost at most 1.25 × the block per band: linear in the record
        # a streamed block is transformed over the span of all bands at once (one transform
        # instead of one per band); blocks of at least 4 × the span keep a block's FFTs
        # ((block + span) points) within 1.25 × the block: time linear in the record
        self._span = int(idx[-1] - idx[0] + 1)
        self._block = min(n, max(4 * self._span, _MIN_BLOCK))
        self._plans: dict[int, _Czt] = {}
        self._buf: np.ndarray | None = None
        self._filled = 0
        core = CORE_SAMPLES if core_samples is None else int(core_samples)
        self._long = _PhaseRefinement.plan(self, core)

    def update(self, chunk) -> None:
        """Add the next chunk, shape (m,) or (channels, m), contiguous with the previous one."""
        if np.size(chunk) == 0:
            return
        x = np.atleast_2d(as_signal(chunk, "chunk"))
        if self._y is None:
            self._y = np.zeros((x.shape[0], self.idx.size), dtype=complex)
            self._sum = np.zeros(x.shape[0])
            self._sum2 = np.zeros(x.shape[0])
        elif x.shape[0] != self._y.shape[0]:
            raise DspError(f"chunk has {x.shape[0]} channels, earlier chunks {self._y.shape[0]}")
        m = x.shape[1]
        if self.n_samples + m > self.n_total:
            raise DspError(
                f"chunks add up to {self.n_samples + m} samples, more than n_total={self.n_total}"
            )
        self._sum += x.sum(axis=1)
        self._sum2 += np.sum(x * x, axis=1)
        self.n_samples += m
        if self._long is not None:
            self._long.update(x)
            return
        if self._filled == 0 and (m >= self._block or self.n_samples == self.n_total):
            self._transform(x, self.n_samples - m)
            return
        # short chunks are gathered into blocks of _block samples (one buffer, reused): a block
        # costs FFTs of (block + span) points, so blocks shorter than the span would make the
        # work grow with the square of the record length
        if self._buf is None:
            self._buf = np.empty((x.shape[0], self._block))
        pos = 0
        while pos < m:
            take = min(m - pos, self._block - self._filled)
            self._buf[:, self._filled : self._filled + take] = x[:, pos : pos + take]
            self._filled += take
            pos += take
            if self._filled == self._block:
                self._flush(self.n_samples - m + pos)
        if self.n_samples == self.n_total:
            self._flush(self.n_samples)

    def _flush(self, end: int) -> None:
        """Transform the gathered samples, which end at sample ``end``."""
        if not self._filled:
            return
        y = self._buf[:, : self._filled]
        first, self._filled = end - y.shape[1], 0
        self._transform(y, first, in_place=True)

    def _transform(self, x: np.ndarray, first: int, *, in_place: bool = False) -> None:
        """Add the grid DTFT of the block ``x`` whose first sample is ``first``."""
        m = x.shape[1]
        w = _record_window(self.n_total) if first == 0 and m == self.n_total else None
        if w is None:
            k = first + np.arange(m)
            w = 0.5 - 0.5 * np.cos(2.0 * np.pi * k / (self.n_total - 1))
        if in_place:  # our own buffer: windowed where it lies
            x *= w
            y = x
        else:
            y = x * w
        if first == 0 and m == self.n_total and 2 * m <= _RFFT_MAX:
            # the whole record at once: the half-bin grid is the 2N-point DFT of the windowed
            # record zero-padded to 2N, one real FFT per channel for every band
            self._y += np.fft.rfft(y, 2 * m, axis=-1)[:, self.idx]
            self._power_ch = self._power = None
            return
        plan = self._plans.get(m)
        if plan is None:
            if len(self._plans) > 2:  # block lengths seen: the regular one and the last
                self._plans.clear()
            plan = self._plans[m] = _Czt(m, int(self.idx[0]), self._span, self.two_n)
        part = plan(y)[:, self.idx - self.idx[0]]
        # shift to the block's absolute start: e^{-2πi j first / 2N}, phase exact in integers
        jj = self.idx.astype(np.int64)
        part *= np.exp(-2j * np.pi * ((jj * first) % self.two_n) / self.two_n)
        self._y += part
        self._power_ch = self._power = None

    # -----------------------------------------------------------------------------------------
    def result(self) -> SpinEstimate:
        """The spin estimate; all ``n_total`` samples must have been given.

        Raises
        ------
        DspError
            Not all samples seen; the signal is constant; no line of the orders stands
            :data:`DETECT_DB` above the floor in the search band.
        """
        self._check_complete()
        if self._long is not None:
            return self._in_band(self._long.result())
        f0 = self._comb()
        # an order whose window a single line cannot explain carries something the harmonic
        # model lacks (a close non-harmonic line): fit f on the other orders' windows first, so
        # the intruder does not pull it, then look for the intruder at that f in every window
        fit = _Fit(self, f0)
        with_line = [o for o, ok in zip(self.orders, self._has_line, strict=True) if ok]
        if len(with_line) > 1 and fit.contaminated(with_line):
            bad = [o for o in with_line if _Fit(self, f0, use_orders=[o]).contaminated([o])]
            clean = [o for o in with_line if o not in bad]
            if bad and clean:
                fit = _Fit(self, _Fit(self, f0, use_orders=clean).f, solve=False)
        for _ in range(MAX_EXTRA_LINES):
            g = fit.residual_line()
            if g is None:
                break
            trial = _Fit(self, fit.f, (*fit.extra, g))
            if not trial.ok:
                break
            fit = trial
        return self._in_band(
            SpinEstimate(
                float(fit.f),
                float(fit.sigma()),
                self.orders,
                tuple(float(g) for g in fit.extra),
                float(self.n_revolutions),
            )
        )

    def _in_band(self, est: SpinEstimate) -> SpinEstimate:
        """``est``, unless the fitted spin left the search band (then a DspError)."""
        lo = self.nominal_hz * (1 - self.search) - self.df
        hi = self.nominal_hz * (1 + self.search) + self.df
        if not lo <= est.spin_hz <= hi:
            raise DspError(
                f"the fitted spin {est.spin_hz:.6g} Hz left the search band {lo:.4g}–{hi:.4g} "
                f"Hz (nominal {self.nominal_hz:.4g} Hz ± {self.search:.0%})"
            )
        return est

    def _grid_power(self) -> tuple[np.ndarray, np.ndarray]:
        """``|y|²`` per channel (channels, points) and its channel sum (points).

        Computed once per estimate: the comb, every fit's floors and residual ratios ask.
        """
        if self._power is None:
            self._power_ch = np.abs(self._y) ** 2
            self._power = np.sum(self._power_ch, axis=0)
        return self._power_ch, self._power

    def _grid_band_of(self) -> np.ndarray:
        """Each grid point's band: the index of the last band whose lower edge it reaches."""
        if self._band_of is None:
            band_of = np.zeros(self.nu.size, dtype=int)
            for k, (a, _b) in enumerate(self.bands):
                band_of[self.idx >= a] = k
            self._band_of = band_of
        return self._band_of

    def _band_floor(self, power: np.ndarray, keep: np.ndarray | None = None) -> np.ndarray:
        """Median of ``power`` (..., points) over each order's band → (..., orders)."""
        out = []
        # a band's points are a slice of the sorted grid: its values (and the kept ones among
        # them) in the grid's order, as a mask over the whole grid would select them
        for sel in self._band_slices():
            band = power[..., sel]
            if keep is not None:
                k = keep[sel]
                if np.count_nonzero(k) >= 8:
                    band = band[..., k]
            out.append(median_last(band))
        return np.stack(out, axis=-1)

    def _band_slices(self) -> list[slice]:
        """Each order's band as a slice of the grid (its points ``a ≤ idx ≤ b``, computed once)."""
        if self._band_slice is None:
            lo = np.searchsorted(self.idx, [a for a, _b in self.bands], side="left")
            hi = np.searchsorted(self.idx, [b for _a, b in self.bands], side="right")
            self._band_slice = [slice(int(a), int(b)) for a, b in zip(lo, hi, strict=True)]
        return self._band_slice

    @property
    def _band_sel(self) -> list[np.ndarray]:
        """The bands' points as masks over the grid (made from :meth:`_band_slices`)."""
        sel = []
        for band in self._band_slices():
            mask = np.zeros(self.idx.size, dtype=bool)
            mask[band] = True
            sel.append(mask)
        return sel

    def _check_complete(self) -> None:
        """Raise DspError unless every sample was seen and the signal is not constant."""
        if self.n_samples != self.n_total:
            raise DspError(
                f"spin estimate has seen {self.n_samples} of n_total={self.n_total} samples"
            )
        mean = self._sum / self.n_total
        var = self._sum2 / self.n_total - mean**2
        if np.all(var <= 1e-24 * np.maximum(mean**2, 1e-300)):
            raise DspError("signal is identically constant: no spin line to measure")

    def coarse_hz(self) -> float:
        """The harmonic comb's spin, Hz: the fit's starting point, without the fit.

        The fit (most of the estimate's cost) moves it by a fraction of a record bin
        (:attr:`df`): a screen that needs the spin only to a few bins can stop here.

        Raises
        ------
        DspError
            As :meth:`result`: not all samples seen, a constant signal, no line.
        """
        self._check_complete()
        return self._comb()

    def _comb(self) -> float:
        power = self._grid_power()[1]
        floor = np.maximum(self._band_floor(power), LINE_FLOOR * power.max())
        o = np.array(self.orders)
        step = self.delta / (2.0 * o.max())
        lo, hi = self.nominal_hz * (1 - self.search), self.nominal_hz * (1 + self.search)
        cand = lo + np.arange(int(math.ceil((hi - lo) / step)) + 1) * step
        teeth = np.rint(np.outer(cand, o) / self.delta).astype(np.int64)
        # np.clip(np.searchsorted(idx, teeth), 0, size − 1) by a table over idx's span: the
        # same positions (below and above the span the clipped ends are the table's ends), a
        # gather instead of a binary search per tooth
        span = np.searchsorted(self.idx, np.arange(self.idx[0], self.idx[-1] + 1))
        tooth = power[span[np.clip(teeth - self.idx[0], 0, span.size - 1)]]
        # each band with a line worth the name scores the fraction of its strongest power
        # that the tooth lands on: ≤ 1 per order, so no single line outweighs the comb
        peak = np.stack([power[sel].max() for sel in self._band_slices()])
        has_line = peak > 10.0 ** (DETECT_DB / 10.0) * floor
        self._has_line = tuple(bool(v) for v in has_line)
        score = np.sum(np.where(has_line, tooth / peak, 0.0), axis=1)
        best = float(score.max())
        if not has_line.any():
            raise DspError(
                f"no line of orders {', '.join(f'{v:g}' for v in self.orders)} stands "
                f"{DETECT_DB:g} dB above the noise floor within ±{self.search:.0%} of the "
                f"nominal {self.nominal_hz:.4g} Hz"
            )
        top = np.flatnonzero(score == best)
        return float(cand[top[top.size // 2]])  # the middle of the flat top


class _PhaseRefinement:
    """The spin of a long record as a fixed-size problem: a core fit refined by line phases.

    1. The first ``core`` samples are kept and, complete, given to an exact
       :class:`StreamingSpin` of that length (one real FFT per channel): its comb and joint fit
       give f0, the orders that carry a line and the non-harmonic lines.
    2. The whole record is cut into periodic-Hann segments of ``seg`` samples overlapping by
       half. For every segment (first sample a), channel and order o with a line, the windowed
       DFT at that line's frequency F = o f0,
       ``Z = Σ_k w_k x[a + k] e^{−2πi F (a + k) / fs}``, is the sum of two half-segment
       products: each half of ``seg / 2`` samples is multiplied once by a precomputed
       (half × 4 lines) matrix of window × phasor values (its first-half and second-half
       weights), and the phase of the absolute start is taken modulo one cycle. The work is
       one small matrix product per sample and channel: linear in the record; the memory a
       few values per segment.
    3. A line at o f, f = f0 + Δ, gives ``Z = β e^{2πi o Δ a / fs}`` in every segment (the
       window's response at o Δ is the same in all and joins β); a non-harmonic line within
       8 segment bins of F joins as a column of its own known frequency. Δ is the one-parameter
       variable-projection least squares over all orders and channels (Gauss–Newton from 0:
       the core's f0 is far closer to f than the ``fs / (2 o seg)`` the segments can alias).
       The lines are at least ``_SEGMENT_SEPARATION_BINS`` segment bins from each other and from
       DC, where the Hann leakage is below −80 dB.

    ``sigma_hz`` is the sandwich variance of that fit for each (order, channel)'s residual
    power, with the exact correlation of half-overlapping Hann segments (ρ = 1/6 between
    neighbours, none further): phase noise across the record, not a white-noise model.
    """

    def __init__(self, est: StreamingSpin, core: int, seg: int):
        self.e, self.core, self.seg, self.hop = est, core, seg, seg // 2
        k = np.arange(seg)
        self._w = 0.5 - 0.5 * np.cos(2.0 * np.pi * k / seg)
        self._core_buf: np.ndarray | None = None
        self._core_filled = 0
        self._core_est: SpinEstimate | None = None
        self._err: DspError | None = None
        self._pending: np.ndarray | None = None  # samples after the last whole half-segment
        self._done = 0  # samples split into half-segments so far
        self._halves: list[np.ndarray] = []  # (halves, channels, 2 × lines) complex blocks

    @classmethod
    def plan(cls, est: StreamingSpin, core: int) -> _PhaseRefinement | None:
        """The refinement for ``est``, or None where the exact fit is used (short, slow)."""
        if est.n_total <= core:
            return None
        o = np.array(est.orders)
        gap = float(np.diff(np.concatenate([[0.0], o])).min())  # orders apart, and from DC
        sep_hz = gap * est.nominal_hz * (1.0 - est.search)
        seg = 1 << max(4, math.ceil(math.log2(_SEGMENT_SEPARATION_BINS * est.fs_hz / sep_hz)))
        revolutions = est.nominal_hz * core / est.fs_hz
        if seg > core // 4 or revolutions < 4 * MIN_REVOLUTIONS:
            return None  # too slow a spin for segments that separate its lines: exact fit
        return cls(est, core, seg)

    def update(self, x: np.ndarray) -> None:
        m, pos = x.shape[1], 0
        if self._core_est is None and self._err is None:
            if self._core_buf is None:
                self._core_buf = np.empty((x.shape[0], self.core))
            take = min(m, self.core - self._core_filled)
            self._core_buf[:, self._core_filled : self._core_filled + take] = x[:, :take]
            self._core_filled += take
            pos = take
            if self._core_filled < self.core:
                return
            self._fit_core()
            if self._err is None:
                self._split(self._core_buf)
            self._core_buf = None
        if pos < m and self._err is None:
            self._split(x[:, pos:])

    def _fit_core(self) -> None:
        e = self.e
        est = StreamingSpin(
            e.fs_hz, self.core, e.nominal_hz, e.orders, search=e.search, core_samples=self.core
        )
        try:
            est.update(self._core_buf)
            self._core_est = core = est.result()
        except DspError as exc:
            self._err = exc
            return
        self.o = np.array([o for o, ok in zip(e.orders, est._has_line, strict=True) if ok])
        self.f0 = core.spin_hz
        lines = self.o * self.f0 / e.fs_hz  # cycles per sample
        k = np.arange(self.hop)
        cols = []
        for first in (0, self.hop):  # first and second half of a segment
            ph = np.exp(-2j * np.pi * ((np.outer(k + first, lines)) % 1.0))
            cols.append(self._w[first : first + self.hop, None] * ph)
        p = np.concatenate(cols, axis=1)  # (hop, 2 × lines)
        self._p = np.concatenate([p.real, p.imag], axis=1)  # real matrix: one BLAS product

    def _split(self, x: np.ndarray) -> None:
        """Half-segment products of the samples ``x`` (contiguous with what came before)."""
        buf = x if self._pending is None else np.concatenate([self._pending, x], axis=1)
        nh = buf.shape[1] // self.hop
        if nh:
            whole = np.ascontiguousarray(buf[:, : nh * self.hop]).reshape(
                buf.shape[0], nh, self.hop
            )
            r = whole @ self._p  # (channels, halves, 4 × lines)
            nl = self.o.size
            z = r[..., : 2 * nl] + 1j * r[..., 2 * nl :]
            self._halves.append(np.swapaxes(z, 0, 1))  # (halves, channels, 2 × lines)
            self._done += nh * self.hop
        self._pending = buf[:, nh * self.hop :].copy()

    def result(self) -> SpinEstimate:
        if self._err is not None:
            raise self._err
        e, core = self.e, self._core_est
        halves = np.concatenate(self._halves, axis=0)
        nl = self.o.size
        fs = e.fs_hz
        a = self.hop * np.arange(halves.shape[0] - 1)  # segment starts (samples)
        t = a / fs
        big_f = self.o * self.f0
        rot = np.exp(-2j * np.pi * ((np.outer(a, big_f / fs)) % 1.0))  # (segments, lines)
        z = (halves[:-1, :, :nl] + halves[1:, :, nl:]) * rot[:, None, :]  # (K, channels, lines)
        n_seg = z.shape[0]
        # nuisance columns: the non-harmonic lines close to each order's line
        nuis = []
        for j in range(nl):
            nu = np.array([g - big_f[j] for g in core.extra_lines_hz])
            nu = nu[np.abs(nu) * self.seg / fs < 8.0]
            nuis.append(np.exp(2j * np.pi * np.outer(t, nu)))

        def project(delta: float):
            """Residuals, their Δ-derivatives (Kaufman) and the cost at f0 + Δ."""
            res, jac, cost = [], [], 0.0
            for j in range(nl):
                own = np.exp(2j * np.pi * self.o[j] * delta * t)[:, None]
                basis = np.concatenate([own, nuis[j]], axis=1)
                q, _ = np.linalg.qr(basis)
                zj = z[:, :, j]
                coef, *_ = np.linalg.lstsq(basis, zj, rcond=None)
                r = zj - q @ (q.conj().T @ zj)
                d_own = (2j * np.pi * self.o[j] * t)[:, None] * own * coef[0][None, :]
                jj = -(d_own - q @ (q.conj().T @ d_own))
                res.append(r)
                jac.append(jj)
                cost += float(np.sum(np.abs(r) ** 2))
            return res, jac, cost

        delta = 0.0
        res, jac, cost = project(delta)
        for _ in range(30):
            g = sum(float(np.real(np.vdot(jj, r))) for jj, r in zip(jac, res, strict=True))
            h = sum(float(np.real(np.vdot(jj, jj))) for jj in jac)
            if not h > 0:
                break
            step = -g / h
            for _ in range(20):
                trial = project(delta + step)
                if trial[2] <= cost:
                    break
                step *= 0.5
            else:
                break
            delta += step
            res, jac, cost = trial
            if abs(step) <= 1e-13 * self.f0:
                break
        # sandwich variance: each (order, channel)'s residual power per segment, neighbours
        # correlated by ρ (half-overlapping windows), the Jacobian of the fit
        w = self._w
        rho = float(np.dot(w[: self.hop], w[self.hop :]) / np.dot(w, w))
        num, den = 0.0, 0.0
        for j in range(nl):
            dof = max(n_seg - 1 - nuis[j].shape[1], 1)
            v = np.sum(np.abs(res[j]) ** 2, axis=0) / dof  # (channels,)
            jj = jac[j]
            cjj = np.sum(np.abs(jj) ** 2, axis=0) + 2.0 * rho * np.real(
                np.sum(np.conj(jj[:-1]) * jj[1:], axis=0)
            )
            num += float(np.sum(0.5 * v * cjj))
            den += float(np.sum(np.abs(jj) ** 2))
        sigma = math.sqrt(num) / den if den > 0 else math.inf
        return SpinEstimate(
            float(self.f0 + delta),
            float(sigma),
            e.orders,
            core.extra_lines_hz,
            float(e.n_revolutions),
        )


class _Fit:
    """Variable-projection least squares of the grid values around the lines (see module)."""

    _H = 1e-4  # finite-difference step of the nonlinear parameters (record bins)
    #: A step of the solve below this (record bins) is taken without evaluating the model
    #: there when the steps shrink fast enough that the next one, extrapolated geometrically
    #: (step² / previous step), would be below the 1e-11 bins at which the solve stops anyway:
    #: the fitted parameters are then those the evaluated step would have given, and the
    #: projection, residual and sigma those of the last evaluated point, within this of the
    #: optimum (sigma moves by ~1e-8 relative). It saves one of the ~4 evaluations of a fit.
    _UNEVALUATED_STEP = 1e-8

    def __init__(
        self,
        est: StreamingSpin,
        f0: float,
        extra: tuple[float, ...] = (),
        *,
        use_orders: Sequence[float] | None = None,
        solve: bool = True,
    ):
        self.e = est
        self.o = np.array(est.orders)
        self.nx = len(extra)
        # fit points: within ±_FIT_BINS of the starting lines (of use_orders, default all);
        # fixed for the whole fit
        win = self.o if use_orders is None else np.asarray(use_orders, dtype=float)
        lines0 = np.concatenate([win * f0, np.asarray(extra, dtype=float)])
        near = np.min(np.abs(est.nu[:, None] - lines0[None, :]), axis=1)
        self.pts = np.flatnonzero(near <= _FIT_BINS * est.df)
        self._residual_cache: np.ndarray | None = None
        self._keep_cache: np.ndarray | None = None
        self._dist_cache: np.ndarray | None = None
        self._ratio_cache: np.ndarray | None = None
        self._medians_cache: tuple[np.ndarray, np.ndarray] | None = None
        self._mean_pts: np.ndarray | None = None  # the mean's column at the fit's points
        self._nu_pts = est.nu[self.pts]
        self._j_pts = est.idx[self.pts]
        z = est._y[:, self.pts]  # (channels, P)
        self.z = np.concatenate([z.real, z.imag], axis=1).T  # (2P, channels)
        theta = np.concatenate([[f0], np.asarray(extra, dtype=float)]) / est.df
        self.ok = True
        self._final = None
        self._final_theta: np.ndarray | None = None  # where _final was evaluated
        if solve:
            theta = self._solve(theta)
        self.theta = theta
        self.f = float(theta[0] * est.df)
        self.extra = tuple(float(v) for v in theta[1:] * est.df)
        lines = self._lines(theta)
        sep = np.abs(lines[:, None] - lines[None, :]) + np.eye(lines.size) * 1e9
        if self.nx and sep.min() < 0.5 * est.df:
            self.ok = False  # a non-harmonic line merged into another: not resolvable

    def _lines(self, theta: np.ndarray) -> np.ndarray:
        return np.concatenate([self.o * theta[0], theta[1:]]) * self.e.df

    def _mean_col(self, j: np.ndarray) -> np.ndarray:
        """The mean's column ``W(ν)`` at grid indices ``j``.

        Independent of the lines: the whole grid's is computed once per estimator and shared
        by its fits.
        """
        e = self.e
        if j is self._j_pts:  # the fit's own points: every evaluation asks
            if self._mean_pts is None:
                self._mean_pts = self._mean_col(j.copy())
            return self._mean_pts
        table = _mean_table(e.fs_hz, e.n_total, e.delta)
        if table is not None:
            return table[j]
        if e._mean_grid is None:
            e._mean_grid = hann_dtft(e.nu, e.fs_hz, e.n_total)
        return e._mean_grid[np.searchsorted(e.idx, j)]

    def _design_batch(self, thetas: np.ndarray, nu: np.ndarray, j: np.ndarray) -> np.ndarray:
        """Design matrices (B, 2 × points, 1 + 2 lines) for a batch of parameter vectors.

        ``nu`` are grid frequencies (Hz) and ``j`` their grid indices (``nu = j δ``). All
        kernels of the batch in one :func:`_hann_on_grid` call per block of points (the fit
        evaluates the model for the parameters, their finite-difference neighbours and trial
        steps, each a small array, so the cost was the number of numpy calls rather than
        arithmetic; a whole grid's points go in blocks of :data:`_DESIGN_BLOCK` values); the
        few next to a line from :func:`hann_dtft`.
        """
        e = self.e
        # the lines of every parameter vector at once: (o θ₀, extra θ) δf, as _lines
        lines = np.concatenate([thetas[:, :1] * self.o[None, :], thetas[:, 1:]], axis=1) * e.df
        x = lines / e.delta  # the lines' positions in grid steps
        both = np.stack([x, -x])[:, :, None, :]  # W(ν − F), W(ν + F): (2, B, 1, L)
        tabled = _grid_tabled(j, np.rint(both).astype(np.int64), e.n_total)  # for all blocks
        # columns [W(ν), W(ν − F) + W(ν + F), i (W(ν − F) − W(ν + F))], rows [Re; Im], written
        # in place (the same values as building the complex matrix and splitting it)
        p, nl = nu.size, lines.shape[1]
        out = np.empty((thetas.shape[0], 2 * p, 1 + 2 * nl))
        mean = self._mean_col(j)
        out[:, :p, 0] = mean.real
        out[:, p:, 0] = mean.imag
        # the kernels in blocks of points whose temporaries stay in the CPU's cache (a whole
        # grid's, 10^4 values × a dozen temporaries, took twice the time per value); every
        # value is elementwise, so the matrix is the one of a single call
        step = max(1, _DESIGN_BLOCK // (2 * thetas.shape[0] * max(nl, 1)))
        for a in range(0, p, step):
            b = min(a + step, p)
            w, near = _hann_on_grid(j[None, None, a:b, None], both, e.n_total, tabled=tabled)
            flat = np.flatnonzero(near)  # (with unravel_index: np.nonzero's order, 4× cheaper)
            if flat.size:
                s, bt, pt, li = np.unravel_index(flat, near.shape)
                sign = np.where(s == 0, -1.0, 1.0)
                w[s, bt, pt, li] = hann_dtft(nu[a + pt] + sign * lines[bt, li], e.fs_hz, e.n_total)
            wm, wp = w[0], w[1]  # (B, points, L)
            both_sum, diff = wm + wp, wm - wp
            out[:, a:b, 1 : 1 + nl] = both_sum.real
            out[:, p + a : p + b, 1 : 1 + nl] = both_sum.imag
            np.negative(diff.imag, out=out[:, a:b, 1 + nl :])  # Re(i d) = −Im d
            out[:, p + a : p + b, 1 + nl :] = diff.real  # Im(i d) = Re d
        return out

    def _design(self, theta: np.ndarray, nu: np.ndarray, j: np.ndarray) -> np.ndarray:
        return self._design_batch(theta[None, :], nu, j)[0]

    def _evaluate(self, theta: np.ndarray):
        """Residual, Jacobian and (coef, Q, designs at θ ± h) at ``theta``.

        One batch of designs: the parameters and their central finite-difference neighbours;
        the projection at θ alone. The Jacobian is Kaufman's, ``−(I − QQᵀ) (∂A/∂θ) c`` with
        ``∂A/∂θ`` by central differences: it drops the term of the exact variable-projection
        Jacobian that is orthogonal to the residual, so the fixed point (``Jᵀ r = 0``) and so
        the fitted parameters are the exact Jacobian's, for one QR factorisation per
        evaluation instead of 1 + 2k. A trial step of the solve is evaluated with its
        neighbours, so an accepted step brings the next Jacobian along, and the last one the
        projection and the designs :meth:`_residual_all` and :meth:`sigma` need.
        """
        k = theta.size
        steps = np.eye(k) * self._H
        batch = np.concatenate([theta[None, :], theta[None, :] + steps, theta[None, :] - steps])
        a = self._design_batch(batch, self._nu_pts, self._j_pts)
        scale = np.linalg.norm(a[0], axis=0)
        scale[scale == 0] = 1.0
        q, r = np.linalg.qr(a[0] / scale)
        qtz = q.T @ self.z  # (cols, channels)
        coef = np.linalg.solve(r, qtz) / scale[:, None]
        res = self.z - q @ qtz
        # ∂A/∂θ_i c for every i at once: (k, 2P, channels), projected off the design's range
        dm = (a[1 : 1 + k] - a[1 + k :]) @ coef / (-2.0 * self._H)
        dm -= q @ (q.T @ dm)
        jac = np.moveaxis(dm.reshape(k, -1), 0, 1)  # (2P × channels, k), as res.ravel()
        return res, jac, (coef, q, a[1:])

    def _at_theta(self):
        """(coef, Q, designs at θ ± h) at the fitted parameters (from the solve if it ran)."""
        if self._final is None:
            self._final = self._evaluate(self.theta)[2]
            self._final_theta = self.theta
        return self._final

    def _solve(self, theta: np.ndarray) -> np.ndarray:
        r, j, final = self._evaluate(theta)
        final_theta = theta
        cost = float(np.sum(r * r))
        lam = 1e-3
        converged = False
        prev = math.inf  # the last accepted step's size (bins)
        for _ in range(60):
            g = j.T @ r.ravel()
            h = j.T @ j
            improved = False
            for _ in range(12):
                step = -np.linalg.solve(h + lam * np.diag(np.diag(h) + 1e-300), g)
                step = np.clip(step, -0.5, 0.5)  # at most half a bin per iteration
                size = np.max(np.abs(step))
                if size < 1e-11:
                    # converged: a step this small is not worth its evaluation (at the
                    # rounding floor of the cost, trials were rejected again and again until
                    # the damping had grown a millionfold: half the fit's work)
                    converged = True
                    break
                if size < self._UNEVALUATED_STEP and size * size < 1e-11 * prev:
                    # the last step: taken, not evaluated (the next would be below 1e-11)
                    final_theta = theta
                    theta = theta + step
                    converged = True
                    break
                r_new, j_new, f_new = self._evaluate(theta + step)
                c_new = float(np.sum(r_new * r_new))
                if c_new <= cost:
                    theta, r, cost, improved = theta + step, r_new, c_new, True
                    j, final, final_theta, prev = j_new, f_new, theta, size
                    lam = max(lam / 10.0, 1e-12)
                    break
                lam *= 10.0
            if converged or not improved:
                break
        self._final, self._final_theta = final, final_theta
        return theta

    # --- after the fit ------------------------------------------------------------------------
    def _residual_all(self):
        """Complex residual (channels, points) of the whole grid (computed once per fit)."""
        if self._residual_cache is None:
            e = self.e
            coef = self._at_theta()[0]
            theta = self._final_theta  # the model where coef was fitted
            res = e._y.copy()
            # the model over the whole grid in blocks of points: the kernels of a long
            # record's grid (10^5 points × lines × shifts) would be hundreds of MB at once
            step = 8192
            for a in range(0, e.nu.size, step):
                nu = e.nu[a : a + step]
                m = self._design(theta, nu, e.idx[a : a + step]) @ coef  # (2 × points, channels)
                p = nu.size
                res[:, a : a + step] -= (m[:p] + 1j * m[p:]).T
            self._residual_cache = res
        return self._residual_cache

    def _line_distance(self) -> np.ndarray:
        """Each grid point's distance to the nearest fitted line (Hz; computed once per fit).

        The floor's exclusions (:meth:`_keep`) and the residual line's search window
        (:meth:`residual_line`) both ask.
        """
        if self._dist_cache is None:
            lines = self._lines(self.theta)
            self._dist_cache = np.min(np.abs(self.e.nu[:, None] - lines[None, :]), axis=1)
        return self._dist_cache

    def _keep(self) -> np.ndarray:
        if self._keep_cache is None:
            self._keep_cache = self._line_distance() > _FLOOR_EXCLUDE_BINS * self.e.df
        return self._keep_cache

    def _floored(self, medians: np.ndarray, rel: float, *, summed: bool = False) -> np.ndarray:
        """Band medians (..., bands) bounded below by ``rel`` times the peak grid power.

        The peak of the channel, or of the channel sum for rows of channel sums (``summed``):
        the rounding floor of exact data is no noise floor.
        """
        peak = np.max(self.e._grid_power()[0], axis=-1, keepdims=True)
        if summed:
            peak = np.sum(peak, axis=0, keepdims=True)
        return np.maximum(medians, rel * peak)

    def _band_medians(self) -> tuple[np.ndarray, np.ndarray]:
        """(channel-summed residual power, band medians), lines excluded.

        The medians are rows (2 + channels, bands): of the channel-summed residual power, of
        the data's channel-summed power (the residual ratio's two floors) and of each
        channel's residual power (sigma's floors), from one pass over the bands (a row's
        median is its own: the values each set of rows would give alone).
        """
        if self._medians_cache is None:
            e = self.e
            res_ch = np.abs(self._residual_all()) ** 2
            res = np.sum(res_ch, axis=0)
            rows = np.concatenate([res[None], e._grid_power()[1][None], res_ch])
            self._medians_cache = (res, e._band_floor(rows, self._keep()))
        return self._medians_cache

    def _residual_ratio(self) -> np.ndarray:
        """Channel-summed residual power over the floor, at every grid point.

        Computed once per fit: :meth:`contaminated` and :meth:`residual_line` both ask.
        """
        if self._ratio_cache is None:
            self._ratio_cache = self._residual_ratio_uncached()
        return self._ratio_cache

    def _residual_ratio_uncached(self) -> np.ndarray:
        e = self.e
        res, med = self._band_medians()
        # the lower of the residual's and the data's floor: a poor fit raises the first, the
        # sidelobes of a very strong line the second
        fl = self._floored(med[:2], LINE_FLOOR, summed=True)
        floor = np.minimum(fl[0], fl[1])
        return res / np.maximum(floor[e._grid_band_of()], 1e-300)

    def contaminated(self, orders: Sequence[float]) -> bool:
        """Whether the window of any of ``orders`` holds a residual line (above ``DETECT_DB``)."""
        ratio = self._residual_ratio()
        thr = 10.0 ** (DETECT_DB / 10.0)
        for o in orders:
            near = np.abs(self.e.nu - o * self.f) <= _FIT_BINS * self.e.df
            if near.any() and ratio[near].max() > thr:
                return True
        return False

    def residual_line(self) -> float | None:
        """Frequency of the strongest residual peak near a line, if it is a line itself."""
        e = self.e
        ratio = self._residual_ratio()
        near = self._line_distance() <= _FIT_BINS * e.df
        ratio = np.where(near, ratio, 0.0)
        k = int(np.argmax(ratio))
        if ratio[k] <= 10.0 ** (DETECT_DB / 10.0):
            return None
        return float(e.nu[k])

    def sigma(self) -> float:
        """1σ of f (Hz): sandwich covariance for white noise at each band's floor."""
        e = self.e
        if e._wsum2 is None:
            e._wsum2 = float(np.real(hann_dtft(0.0, e.fs_hz, e.n_total, power=2)))
        wsum2 = e._wsum2
        # per channel and band: noise variance of one sample, from the median residual power
        # (from the medians the residual ratio took)
        floor = self._floored(self._band_medians()[1][2:], 1e-24) / (math.log(2.0) * wsum2)
        nu = e.nu[self.pts]
        band_of = e._grid_band_of()[self.pts]
        # the correlations depend on ν_i ∓ ν_j only: evaluate the kernel once per distinct
        # value (the points sit on the half-bin grid, so most values repeat)
        # — integers of grid steps, so the distinct values come from a presence table over
        # their range instead of a sort of all (2P)² of them
        jp = self._j_pts  # sorted: the differences' and sums' ranges from its ends
        lo, hi = int(jp[0]), int(jp[-1])
        cm = _w2_on_grid(e.fs_hz, e.n_total, e.delta, jp[:, None] - jp[None, :], (lo - hi, hi - lo))
        cp = _w2_on_grid(e.fs_hz, e.n_total, e.delta, jp[:, None] + jp[None, :], (2 * lo, 2 * hi))
        rm, im, rp, ip = cm.real, cm.imag, cp.real, cp.imag
        p = nu.size
        # twice the correlation: [[Re(cm+cp), Im(cp−cm)], [Im(cm+cp), Re(cm−cp)]]; its half
        # is taken of b (scaling by ½ is exact: the same bits as halving every entry first)
        base = np.empty((2 * p, 2 * p))
        np.add(rm, rp, out=base[:p, :p])
        np.subtract(ip, im, out=base[:p, p:])
        np.add(im, ip, out=base[p:, :p])
        np.subtract(rm, rp, out=base[p:, p:])
        coef, q, designs = self._at_theta()
        nch = self.z.shape[1]
        # projected Jacobian of each channel's model with respect to the nonlinear parameters
        jc = np.zeros((nch, self.z.shape[0], self.theta.size))
        k = self.theta.size
        for i in range(k):
            mp = designs[i] @ coef
            mm = designs[k + i] @ coef
            dm = (mp - mm) / (2 * self._H)  # (2P, channels)
            dm -= q @ (q.T @ dm)
            jc[:, :, i] = dm.T
        a = np.einsum("cpi,cpj->ij", jc, jc)
        # Σ_c J_cᵀ S_c C S_c J_c with S_c = diag(√floor): the scaling applied to J (2P × k),
        # not to the (2P)² correlation matrix, and every channel in one product
        s = np.sqrt(np.concatenate([floor[:, band_of], floor[:, band_of]], axis=1))  # (c, 2P)
        sj = s[:, :, None] * jc  # (c, 2P, k)
        b = np.einsum("cpi,cpj->ij", sj, base @ sj) * 0.5
        try:
            ainv = np.linalg.inv(a)
        except np.linalg.LinAlgError:
            return math.inf
        cov = ainv @ b @ ainv
        return float(math.sqrt(max(cov[0, 0], 0.0)) * e.df)


def estimate_spin(
    x,
    fs_hz: float,
    nominal_hz: float,
    orders: Sequence[float] = DEFAULT_SPIN_ORDERS,
    *,
    search: float = 0.1,
) -> SpinEstimate:
    """Spin frequency from the lines of a record (see the module docstring for the method).

    Parameters
    ----------
    x : array_like
        Signal (n,) or channels (ch, n): the measured accelerations or raw force channels.
    fs_hz : float
        Sample rate (Hz).
    nominal_hz : float
        Nominal spin frequency (Hz).
    orders : sequence of float
        Orders the run carries.
    search : float
        f is sought in ``nominal × (1 ± search)``, ``0 < search < 1/3``.

    Returns
    -------
    SpinEstimate

    Raises
    ------
    DspError
        See :class:`StreamingSpin` and :meth:`StreamingSpin.result`.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(8192) / 1024.0
    >>> x = 0.3 * np.cos(2 * np.pi * 5.1234 * t) + np.cos(2 * np.pi * 2.5617 * t)
    >>> round(estimate_spin(x, 1024.0, 5.0, (0.5, 1.0)).spin_hz, 6)
    5.1234
    """
    arr = as_signal(x)
    est = StreamingSpin(fs_hz, arr.shape[-1], nominal_hz, orders, search=search)
    est.update(arr)
    return est.result()
