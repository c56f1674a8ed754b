"""Harmonics: the spin frequency from a tacho, and line amplitudes and phases at exact frequencies.

Phase convention: a line is ``x(t) = A cos(2π f t + phase)`` with ``t = 0`` at the first sample
(or at ``t0_s`` when the caller gives the absolute time of the first sample). With a tacho,
``reference_time_s`` (a once-per-rev pulse time, same time base) is the phase origin instead:
``x(t) = A cos(2π f (t − t_ref) + phase)``.

Amplitudes and phases come from one linear least-squares fit of a constant and a cosine/sine pair
at each requested order's exact frequency ``order × spin_hz`` (the normal equations are sums over
samples, so they accumulate chunk by chunk). The signal-to-noise figure compares the line with the
noise the same fit would see: the local noise floor ``N0`` (unit²/Hz) is the median of a Welch PSD
(Kaiser β = 14, sidelobes < −117 dB; half-overlapping segments, or on a long record
non-overlapping ones of the cheapest length, :func:`noise_welch_plan`) over a band around the
line with ±6 bins around every requested line excluded, corrected for the median's
bias (χ² with 2 × segments degrees of freedom); noise alone gives a fitted amplitude of rms
``A_noise = sqrt(2 N0 / T)`` over a record of T seconds, and ``snr_db = 20 log10(A / A_noise)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mvtest.dsp._common import DspError, as_signal, check_fs, check_positive
from mvtest.dsp._numeric import chi2_median, median_last
from mvtest.dsp.spectra import Spectrum, StreamingWelch, WelchWorkspace


@dataclass(frozen=True)
class Harmonic:
    """One spectral line at an exact multiple of the spin frequency.

    Parameters
    ----------
    order : float
        Multiple of the spin frequency (0.5, 1, 2 …).
    frequency_hz : float
        ``order × spin_hz`` (Hz).
    amplitude : float or numpy.ndarray
        Peak amplitude (signal unit); an array (channels,) for 2-D input.
    phase_deg : float or numpy.ndarray
        Phase (deg, in (−180, 180]) in ``A cos(2π f t + phase)``; see the module's convention.
    snr_db : float or numpy.ndarray
        ``20 log10(amplitude / noise_amplitude)`` (dB).
    noise_amplitude : float or numpy.ndarray
        rms amplitude that noise alone would give in this fit, ``sqrt(2 N0 / T)`` (signal unit).
    noise_psd : float or numpy.ndarray
        Local noise floor N0 (unit²/Hz).
    unit : str
        Signal unit.
    """

    order: float
    frequency_hz: float
    amplitude: float | np.ndarray
    phase_deg: float | np.ndarray
    snr_db: float | np.ndarray
    noise_amplitude: float | np.ndarray = math.nan
    noise_psd: float | np.ndarray = math.nan
    unit: str = ""

    @property
    def complex_amplitude(self) -> complex | np.ndarray:
        """``A e^{i phase}``, so that the line is ``Re(A e^{i phase} e^{2πi f t})``."""
        return self.amplitude * np.exp(1j * np.deg2rad(self.phase_deg))


# ---------------------------------------------------------------------------------------------
# spin frequency from a tacho (from the vibration itself: mvtest.dsp.spin)


def tacho_pulse_times(
    tacho, fs_hz: float, *, threshold: float | None = None, edge: str = "rising", t0_s: float = 0.0
) -> np.ndarray:
    """Times (s) of the once-per-rev pulses of a tacho channel, interpolated between samples.

    Parameters
    ----------
    tacho : array_like
        Tacho samples, shape (n,).
    fs_hz : float
        Sample rate (Hz).
    threshold : float, optional
        Crossing level; default halfway between the channel's minimum and maximum. A crossing
        counts only after the signal has been back below a level 20 % of the range under the
        threshold (hysteresis against noise on the edge).
    edge : {"rising", "falling"}
        Which edge marks the pulse.
    t0_s : float
        Time of the first sample (s).

    Returns
    -------
    numpy.ndarray
        Pulse times (s), increasing; linear interpolation of the crossing between two samples.
    """
    fs = check_fs(fs_hz)
    x = as_signal(tacho, "tacho")
    if x.ndim != 1:
        raise DspError(f"tacho must be one channel (n,), got shape {x.shape}")
    if edge not in ("rising", "falling"):
        raise DspError(f"edge must be 'rising' or 'falling', got {edge!r}")
    if edge == "falling":
        x = -x
        threshold = None if threshold is None else -float(threshold)
    lo_v, hi_v = float(np.min(x)), float(np.max(x))
    if hi_v - lo_v <= 0.0:
        raise DspError("tacho channel is constant: no once-per-rev pulses")
    thr = 0.5 * (lo_v + hi_v) if threshold is None else float(threshold)
    rearm = thr - 0.2 * (hi_v - lo_v)
    det = StreamingTacho(fs, thr, rearm, t0_s=t0_s)  # x already turned rising-edge
    det.update(x)
    return det.pulse_times_s


class StreamingTacho:
    """Once-per-rev pulse detection over successive chunks (Schmitt trigger with hysteresis).

    A pulse is the first crossing of ``threshold`` in the pulse direction after the signal has
    been beyond ``rearm_level`` on the other side; its time is interpolated linearly between the
    two samples around the crossing. The state carried across chunks is the last sample and
    whether the trigger is armed, so results equal :func:`tacho_pulse_times` on the whole record
    when given the same levels (the in-memory defaults come from the whole record's range, which
    a stream does not know in advance: pass them, e.g. from a first pass or the rig's levels).

    Parameters
    ----------
    fs_hz : float
        Sample rate (Hz).
    threshold : float
        Crossing level (signal unit, e.g. V).
    rearm_level : float
        Level the signal must pass (below it for rising edges, above for falling) before the
        next pulse counts.
    edge : {"rising", "falling"}
        Pulse direction.
    t0_s : float
        Time of the first sample (s).
    """

    def __init__(
        self,
        fs_hz: float,
        threshold: float,
        rearm_level: float,
        *,
        edge: str = "rising",
        t0_s: float = 0.0,
    ) -> None:
        self.fs_hz = check_fs(fs_hz)
        if edge not in ("rising", "falling"):
            raise DspError(f"edge must be 'rising' or 'falling', got {edge!r}")
        self._sign = 1.0 if edge == "rising" else -1.0
        self._thr = self._sign * float(threshold)
        self._rearm = self._sign * float(rearm_level)
        if not self._rearm < self._thr:
            raise DspError(
                f"rearm_level {rearm_level!r} must lie on the far side of threshold "
                f"{threshold!r} from the {edge} pulse (below it for rising edges)"
            )
        self.t0_s = float(t0_s)
        self._prev: float | None = None
        self._armed = False
        self._times: list[float] = []
        self.n_samples = 0

    def update(self, chunk) -> None:
        """Add the next chunk of the tacho channel, shape (m,)."""
        if np.size(chunk) == 0:
            return
        y = as_signal(chunk, "tacho")
        if y.ndim != 1:
            raise DspError(f"tacho must be one channel (n,), got shape {y.shape}")
        y = self._sign * y
        # prepend the previous chunk's last sample so a crossing on the boundary is seen
        x = y if self._prev is None else np.concatenate([[self._prev], y])
        base = self.n_samples - (0 if self._prev is None else 1)  # record index of x[0]
        up = np.flatnonzero((x[:-1] < self._thr) & (x[1:] >= self._thr)) + 1
        below = np.flatnonzero(x < self._rearm)
        # A crossing counts when the signal went below the rearm level since the last crossing
        # that counted. If the previous crossing did not count, nothing was below since the
        # last that did (else it would have), so the test is against the previous crossing,
        # counted or not: all crossings at once (the first one also counts when armed).
        pos = np.searchsorted(below, up)  # below samples before each crossing
        prev_below = np.concatenate([[-2], below])[pos]  # -2: none
        prev_up = np.concatenate([[-1], up[:-1]])
        ok = prev_below > prev_up
        if self._armed and up.size:
            ok[0] = True
        i = up[ok]
        if i.size:
            frac = (self._thr - x[i - 1]) / (x[i] - x[i - 1])
            self._times.extend((self.t0_s + (base + i - 1 + frac) / self.fs_hz).tolist())
            self._armed = False
        last = int(i[-1]) if i.size else -1
        self._armed = self._armed or bool(np.any(below > last))
        self._prev = float(x[-1])
        self.n_samples += y.size

    @property
    def pulse_times_s(self) -> np.ndarray:
        """Pulse times found so far (s)."""
        return np.asarray(self._times, dtype=float)

    def result(self, *, max_jitter: float = 0.25) -> TachoReference:
        """Spin frequency and phase origin from the pulses so far (see :func:`tacho_reference`)."""
        return _reference_from_times(self.pulse_times_s, max_jitter)


@dataclass(frozen=True)
class TachoReference:
    """Spin rate and phase origin from a once-per-rev tacho.

    Parameters
    ----------
    spin_hz : float
        Spin frequency (Hz): inverse slope of the pulse times against the pulse count.
    reference_time_s : float
        Fitted time of the first pulse (s), the intercept of that line: the phase origin to pass
        as ``reference_time_s``. Fitting averages the ±half-sample quantisation of each edge.
    pulse_times_s : numpy.ndarray
        The detected pulse times (s).
    sigma_hz : float
        1σ of ``spin_hz`` from the scatter of the pulse times about the line (Hz); NaN with
        only two pulses.
    """

    spin_hz: float
    reference_time_s: float
    pulse_times_s: np.ndarray
    sigma_hz: float = math.nan


def tacho_reference(
    tacho,
    fs_hz: float,
    *,
    threshold: float | None = None,
    edge: str = "rising",
    max_jitter: float = 0.25,
    t0_s: float = 0.0,
) -> TachoReference:
    """Spin frequency and phase origin from a once-per-rev tacho channel.

    The pulse times are fitted with a straight line against the pulse count (least squares).

    Parameters
    ----------
    tacho, fs_hz, threshold, edge, t0_s
        As in :func:`tacho_pulse_times`.
    max_jitter : float
        Largest accepted deviation of one pulse interval from the median interval, as a fraction
        (a larger one means missing or extra pulses).
    """
    times = tacho_pulse_times(tacho, fs_hz, threshold=threshold, edge=edge, t0_s=t0_s)
    return _reference_from_times(times, max_jitter)


def _reference_from_times(times: np.ndarray, max_jitter: float) -> TachoReference:
    if times.size < 2:
        raise DspError(
            f"tacho channel has {times.size} once-per-rev pulse(s); need at least 2 to measure "
            "the spin frequency"
        )
    dt = np.diff(times)
    med = float(np.median(dt))
    dev = float(np.max(np.abs(dt - med)) / med)
    if dev > max_jitter:
        raise DspError(
            f"tacho pulse intervals range from {dt.min():.4g} s to {dt.max():.4g} s "
            f"(median {med:.4g} s): missing or extra pulses; check the tacho channel or threshold"
        )
    k = np.arange(times.size, dtype=float)
    slope, intercept = np.polyfit(k, times, 1)
    sigma = math.nan
    if times.size > 2:
        resid = times - (slope * k + intercept)
        var_slope = float(resid @ resid) / (times.size - 2) / float(np.sum((k - k.mean()) ** 2))
        sigma = math.sqrt(var_slope) / slope**2  # d(1/slope) = d(slope) / slope²
    return TachoReference(float(1.0 / slope), float(intercept), times, float(sigma))


def spin_frequency_from_tacho(
    tacho,
    fs_hz: float,
    *,
    threshold: float | None = None,
    edge: str = "rising",
    max_jitter: float = 0.25,
) -> float:
    """Spin frequency (Hz) from a once-per-rev tacho channel (see :func:`tacho_reference`)."""
    return tacho_reference(
        tacho, fs_hz, threshold=threshold, edge=edge, max_jitter=max_jitter
    ).spin_hz


# ---------------------------------------------------------------------------------------------
# line amplitudes by least squares at exact frequencies


#: Window of the noise-floor PSD: Kaiser β = 14 has sidelobes below −117 dB, so a line 110 dB
#: above the floor does not leak into it; its main lobe reaches the first null at 4.6 bins.
NOISE_WINDOW = ("kaiser", 14.0)
#: Bins excluded on each side of every requested line when taking the noise floor.
NOISE_EXCLUDE_BINS = 6


#: Non-overlapping noise segments a record must hold for the long-record noise floor
#: (:func:`noise_welch_plan`): 32 give every bin ν = 64 degrees of freedom, so the median's
#: relative scatter stays at a few % (shorter records keep the half-overlapping Welch, whose
#: degrees of freedom they need).
LONG_NOISE_SEGMENTS = 32


def _default_noise_nperseg(fs: float, noise_band_hz: float) -> int:
    """Power of two giving at least 40 Welch bins across the noise band."""
    return 1 << max(3, math.ceil(math.log2(40.0 * fs / noise_band_hz)))


def noise_welch_plan(fs_hz: float, noise_band_hz: float, n_samples: int) -> tuple[int, float]:
    """Segment length and overlap of the noise-floor Welch for a record of ``n_samples``.

    Every record gets at least 40 Welch bins across the noise band. A record that holds at least
    :data:`LONG_NOISE_SEGMENTS` non-overlapping segments of the cheapest such FFT length — the
    smaller of the power of two and ``5 × 2^k`` at or above ``40 fs / noise_band_hz`` — uses
    those, without overlap; any other keeps the power of two with half overlap, capped at the
    record.

    Why: with Kaiser β = 14 (a window of effective width about a third of the segment)
    half-overlapping segments are uncorrelated (periodogram correlation 5e-4 for white noise),
    so dropping the overlap halves both the FFTs and the degrees of freedom (ν = 2 × segments,
    exact without overlap), and a long record has plenty of them. ``5 × 2^k`` is at most 1.25
    times the needed length where the power of two can be twice it, and a long transform costs
    more per sample (2^17 points: 1.7 times 5 × 2^14 per sample here, out of cache). The
    window, the bins excluded and the median are the same, so the estimate has the same
    expectation. Its scatter grows by √2 from the overlap (bins × degrees of freedom do not
    depend on the length), and a little more where the excluded main lobes (a fixed number of
    bins) take a larger share of the shorter segment's band: 1.6 times the standard deviation
    on benchmarks/bench_reduce.py's 600 s record (1.9 % of the noise amplitude instead of
    1.2 %, about 0.16 dB of ``snr_db``).

    Returns
    -------
    (int, float)
        ``nperseg`` (samples) and ``overlap`` (fraction) for the noise Welch.
    """
    target = 40.0 * check_fs(fs_hz) / check_positive("noise_band_hz", noise_band_hz)
    pow2 = _default_noise_nperseg(fs_hz, noise_band_hz)
    five = 5 << max(1, math.ceil(math.log2(target / 5.0)))
    cheap = min(pow2, five)
    if int(n_samples) >= LONG_NOISE_SEGMENTS * cheap:
        return cheap, 0.0
    return int(min(int(n_samples), pow2)), 0.5


class StreamingHarmonics:
    """Least-squares line amplitudes accumulated over successive chunks.

    The normal equations ``G c = b`` of the fit (a constant plus a cosine/sine pair per order)
    are sums over samples with the absolute time of each sample, so they accumulate chunk by
    chunk; a :class:`~mvtest.dsp.spectra.StreamingWelch` alongside gives the noise floor. Memory
    is a (2J+1)² matrix and one Welch spectrum per channel, whatever the record length.

    Parameters
    ----------
    fs_hz : float
        Sample rate (Hz).
    spin_hz : float
        Spin frequency (Hz), measured (:func:`mvtest.dsp.spin.estimate_spin`,
        :func:`spin_frequency_from_tacho`).
    orders : sequence of float
        Orders to fit (positive multiples of the spin frequency, below Nyquist).
    t0_s : float
        Absolute time of the first sample of the first chunk (s).
    reference_time_s : float, optional
        Phase origin (a tacho pulse time in the same time base); default t = 0.
    noise_band_hz : float, optional
        Width of the band centred on each line in which the noise floor is taken (Hz);
        default ``spin_hz / 2`` (the band stays between neighbouring half-orders).
    noise_nperseg : int, optional
        Welch segment length for the noise floor; default the power of two giving ≥ 40 bins
        across the noise band.
    noise_overlap : float
        Overlap of the noise Welch's segments (fraction); default 0.5 (:func:`noise_welch_plan`
        gives 0 for long records).
    unit : str
        Signal unit, carried to the results.
    extra_hz : sequence of float
        Non-harmonic lines (Hz) fitted beside the orders as nuisance terms and not reported
        (:attr:`mvtest.dsp.spin.SpinEstimate.extra_lines_hz`): a line 1–2 bins from an order
        would otherwise leak into its amplitude. Their main lobes are excluded from the noise
        floor like the orders'.
    welch_workspace : mvtest.dsp.spectra.WelchWorkspace, optional
        Scratch memory of the noise Welch, e.g. shared with other Welch accumulators updated in
        turn (:class:`~mvtest.dsp.spectra.StreamingWelch`).
    mix : array_like, optional
        Real matrix (outputs, channels): the lines are fitted to the rows of ``mix @ chunk``
        while the chunks are the (channels, m) channels. The fit's sums ``b = Aᵀ x`` and the
        noise Welch's transforms are taken per channel and combined (both are linear), so
        outputs that are linear combinations of fewer channels (loads from accelerations)
        cost no sums or FFTs of their own; equal to fitting the combined rows, to rounding.
    """

    #: Samples per block of the design matrix: bounds the temporary memory of an update.
    _BLOCK = 1 << 16

    def __init__(
        self,
        fs_hz: float,
        spin_hz: float,
        orders: Sequence[float] = (1.0,),
        *,
        t0_s: float = 0.0,
        reference_time_s: float | None = None,
        noise_band_hz: float | None = None,
        noise_nperseg: int | None = None,
        noise_overlap: float = 0.5,
        unit: str = "N",
        extra_hz: Sequence[float] = (),
        welch_workspace: WelchWorkspace | None = None,
        mix=None,
    ) -> None:
        self.fs_hz = check_fs(fs_hz)
        self.spin_hz = check_positive("spin_hz", spin_hz)
        try:
            self.orders = tuple(float(o) for o in orders)
        except TypeError:
            raise DspError(f"orders must be a sequence of numbers, got {orders!r}") from None
        if not self.orders:
            raise DspError("orders is empty: give at least one order, e.g. (1.0,)")
        for o in self.orders:
            if not math.isfinite(o) or o <= 0.0:
                raise DspError(f"orders must be positive multiples of the spin, got {o!r}")
            if o * self.spin_hz >= self.fs_hz / 2.0:
                raise DspError(
                    f"order {o:g} of spin {self.spin_hz:.4g} Hz is at {o * self.spin_hz:.4g} Hz, "
                    f"at or above the Nyquist frequency {self.fs_hz / 2:.4g} Hz"
                )
        if len(set(self.orders)) != len(self.orders):
            raise DspError(f"orders contain duplicates: {self.orders}")
        self.freqs_hz = np.array(self.orders) * self.spin_hz
        self.extra_hz = np.array([check_positive("extra_hz", g) for g in extra_hz], dtype=float)
        if np.any(self.extra_hz >= self.fs_hz / 2.0):
            raise DspError(
                f"extra_hz {tuple(float(g) for g in self.extra_hz)} reaches the Nyquist frequency "
                f"{self.fs_hz / 2:.4g} Hz"
            )
        self._fit_hz = np.concatenate([self.freqs_hz, self.extra_hz])
        self.t0_s = float(t0_s)
        self.reference_time_s = None if reference_time_s is None else float(reference_time_s)
        self.noise_band_hz = (
            self.spin_hz / 2.0
            if noise_band_hz is None
            else check_positive("noise_band_hz", noise_band_hz)
        )
        if noise_nperseg is None:
            noise_nperseg = _default_noise_nperseg(self.fs_hz, self.noise_band_hz)
        self.unit = unit
        self._welch = StreamingWelch(
            self.fs_hz,
            nperseg=noise_nperseg,
            unit=unit,
            window=NOISE_WINDOW,
            overlap=noise_overlap,
            workspace=welch_workspace,
            mix=mix,
        )
        self._mix = None if mix is None else np.asarray(mix, dtype=float)
        ncol = 1 + 2 * self._fit_hz.size
        self._G = np.zeros((ncol, ncol))
        self._b: np.ndarray | None = None
        self._one_d: bool | None = None
        self.n_samples = 0

    def _design(self, i0: int, m: int) -> np.ndarray:
        """The mean, then ``cos`` and ``sin`` of every line at samples i0 … i0 + m − 1.

        Each line's phasor ``e^{2πi f t}`` at sample i0 + qB + r is the product of three
        evaluated ones — at i0, at qB and at r samples (B ≈ √m) —, the phases taken in cycles
        reduced to [0, 1): 2√m complex exponentials per line instead of 2m trigonometric
        evaluations, to a few ulps (and as precise late in a long record as at its start).
        """
        f = self._fit_hz
        fs = self.fs_hz
        a = np.empty((m, 1 + 2 * f.size))
        a[:, 0] = 1.0
        if m == 0:
            return a
        b = max(1, math.isqrt(m - 1) + 1)  # ceil(√m)
        nq = -(-m // b)
        start = (f * self.t0_s) % 1.0 + (f * (i0 / fs)) % 1.0
        fine = np.exp(2j * np.pi * (np.outer(np.arange(b), f / fs) % 1.0))  # (B, lines)
        coarse = np.exp(2j * np.pi * (np.outer(np.arange(nq) * b, f / fs) % 1.0))  # (nq, lines)
        coarse *= np.exp(2j * np.pi * start)
        ph = (coarse[:, None, :] * fine[None, :, :]).reshape(nq * b, f.size)[:m]
        a[:, 1::2] = ph.real
        a[:, 2::2] = ph.imag
        return a

    def _accept(self, chunk) -> np.ndarray | None:
        """The chunk as (channels, m), checked and added to the Welch sums (``None``: empty)."""
        if np.size(chunk) == 0:
            return None
        arr = as_signal(chunk, "chunk")
        one_d = arr.ndim == 1
        arr2 = np.atleast_2d(arr)
        if self._one_d is None:
            self._one_d = one_d
            self._b = np.zeros((self._G.shape[0], arr2.shape[0]))
        elif one_d != self._one_d or arr2.shape[0] != self._b.shape[1]:
            raise DspError(f"chunk has shape {arr.shape}, unlike the earlier chunks")
        self._welch.update(arr)  # checks the shape against the mix
        return arr2

    def update(self, chunk) -> None:
        """Add the next chunk, shape (m,) or (channels, m), contiguous with the previous one."""
        arr2 = self._accept(chunk)
        if arr2 is None:
            return
        m = arr2.shape[1]
        for s in range(0, m, self._BLOCK):
            e = min(m, s + self._BLOCK)
            a = self._design(self.n_samples + s, e - s)
            self._G += a.T @ a
            self._b += a.T @ arr2[:, s:e].T
        self.n_samples += m

    def _noise_psd(self, psd: Spectrum) -> np.ndarray:
        """Noise floor N0 (unit²/Hz) per line and channel: shape (orders, channels)."""
        f, df = psd.frequency_hz, psd.resolution_hz
        p = np.atleast_2d(psd.values)
        nu = 2.0 * psd.n_segments
        median_bias = chi2_median(nu) / nu  # median / mean of a χ²_ν / ν ordinate
        excluded = np.zeros(f.size, dtype=bool)
        for fl in self._fit_hz:
            excluded |= np.abs(f - fl) <= NOISE_EXCLUDE_BINS * df  # the line's main lobe
        excluded |= f < 2.0 * df  # DC and its leakage after mean removal
        out = np.empty((self.freqs_hz.size, p.shape[0]))
        for j, (o, fl) in enumerate(zip(self.orders, self.freqs_hz, strict=True)):
            band = (np.abs(f - fl) <= self.noise_band_hz / 2.0) & ~excluded
            nb = int(np.count_nonzero(band))
            if nb < 5:
                raise DspError(
                    f"noise band {self.noise_band_hz:.3g} Hz around the {o:g}× line at {fl:.4g} Hz "
                    f"holds {nb} PSD bins (resolution {df:.3g} Hz) once the lines are excluded; "
                    "need 5: widen noise_band_hz or use a longer record"
                )
            out[j] = median_last(p[:, band]) / median_bias
        return out

    def result(self) -> list[Harmonic]:
        """The fitted lines, one :class:`Harmonic` per order (array fields for 2-D input)."""
        if self._b is None:
            raise DspError("streaming harmonics have seen no samples")
        n_ls = self.n_samples
        if n_ls < self._G.shape[0]:
            raise DspError(f"{n_ls} samples cannot fit {len(self.orders)} orders")
        scale = np.sqrt(np.diag(self._G))
        gn = self._G / np.outer(scale, scale)
        cond = np.linalg.cond(gn)
        if not np.isfinite(cond) or cond > 1e8:
            duration = n_ls / self.fs_hz
            raise DspError(
                f"orders {self.orders} at spin {self.spin_hz:.4g} Hz cannot be separated in "
                f"{duration:.3g} s (lines closer than the resolution {1 / duration:.3g} Hz)"
            )
        b = self._b if self._mix is None else self._b @ self._mix.T  # the outputs' sums
        c = np.linalg.solve(gn, b / scale[:, None]) / scale[:, None]
        no = len(self.orders)
        a_cos, a_sin = c[1 : 1 + 2 * no : 2], c[2 : 2 + 2 * no : 2]  # (orders, channels)
        amp = np.hypot(a_cos, a_sin)
        phase = np.arctan2(-a_sin, a_cos)
        if self.reference_time_s is not None:
            phase = phase + 2.0 * np.pi * self.freqs_hz[:, None] * self.reference_time_s
        phase_deg = np.rad2deg(np.angle(np.exp(1j * phase)))  # wrapped to (-180, 180]
        n0 = self._noise_psd(self._welch.result())
        noise_amp = np.sqrt(2.0 * n0 * self.fs_hz / n_ls)
        with np.errstate(divide="ignore", invalid="ignore"):
            snr = 20.0 * np.log10(amp / noise_amp)
        out = []
        for j, o in enumerate(self.orders):

            def pick(v: np.ndarray, j: int = j):
                return float(v[j, 0]) if self._one_d else v[j].copy()

            out.append(
                Harmonic(
                    o,
                    float(self.freqs_hz[j]),
                    pick(amp),
                    pick(phase_deg),
                    pick(snr),
                    pick(noise_amp),
                    pick(n0),
                    self.unit,
                )
            )
        return out


def harmonic_amplitudes(
    x,
    fs_hz: float,
    spin_hz: float,
    orders: Sequence[float] = (1.0,),
    *,
    t0_s: float = 0.0,
    noise_band_hz: float | None = None,
    reference_time_s: float | None = None,
    noise_nperseg: int | None = None,
    noise_overlap: float | None = None,
    unit: str = "N",
    extra_hz: Sequence[float] = (),
) -> list[Harmonic]:
    """Amplitude, phase and SNR of lines at exact multiples of the spin frequency.

    Parameters
    ----------
    x : array_like
        Signal (n,) or channels (ch, n) in ``unit``.
    fs_hz : float
        Sample rate (Hz).
    spin_hz : float
        Spin frequency (Hz).
    orders : sequence of float
        Orders (0.5, 1, 2, 3 …); lines at ``order × spin_hz``.
    t0_s : float
        Time of the first sample (s); phases refer to t = 0.
    noise_band_hz : float, optional
        Width of the noise band around each line (Hz); default ``spin_hz / 2``.
    reference_time_s : float, optional
        Phase origin, e.g. a tacho pulse time from :func:`tacho_pulse_times`.
    noise_nperseg : int, optional
        Welch segment for the noise floor (half-overlapping); default
        :func:`noise_welch_plan`: ≥ 40 bins across the noise band, at most the record length,
        and non-overlapping segments of the cheapest such length on a long record.
    noise_overlap : float, optional
        Overlap of the noise segments (fraction); default the plan's, or 0.5 with a given
        ``noise_nperseg``.
    unit : str
        Signal unit.
    extra_hz : sequence of float
        Non-harmonic lines (Hz) fitted as nuisance terms, not reported (see
        :class:`StreamingHarmonics`).

    Returns
    -------
    list of Harmonic
        One per order, in the order given.

    Examples
    --------
    >>> import numpy as np
    >>> fs = 1000.0
    >>> t = np.arange(10_000) / fs
    >>> x = 2.0 * np.cos(2 * np.pi * 12.34 * t + 0.5) + 0.3 * np.cos(2 * np.pi * 24.68 * t)
    >>> h1, h2 = harmonic_amplitudes(x, fs, 12.34, (1.0, 2.0))
    >>> round(h1.amplitude, 9), round(h1.phase_deg, 6), round(h2.amplitude, 9)
    (2.0, 28.64789, 0.3)
    """
    arr = as_signal(x)
    fs = check_fs(fs_hz)
    spin_hz = check_positive("spin_hz", spin_hz)
    band = spin_hz / 2.0 if noise_band_hz is None else noise_band_hz
    overlap = 0.5
    if noise_nperseg is None:
        noise_nperseg, overlap = noise_welch_plan(
            fs, check_positive("noise_band_hz", band), arr.shape[-1]
        )
    if noise_overlap is not None:
        overlap = float(noise_overlap)
    acc = StreamingHarmonics(
        fs,
        spin_hz,
        orders,
        t0_s=t0_s,
        reference_time_s=reference_time_s,
        noise_band_hz=noise_band_hz,
        noise_nperseg=noise_nperseg,
        noise_overlap=overlap,
        unit=unit,
        extra_hz=extra_hz,
    )
    acc.update(arr)
    return acc.result()
