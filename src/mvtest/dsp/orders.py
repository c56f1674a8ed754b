"""Order analysis of records whose spin speed varies (run-ups and coast-downs).

Everything here works on arrays with an explicit sample rate and a :class:`SpeedProfile`
(spin angle and speed against time) — from a tacho (:func:`speed_from_tacho`) or from the
vibration itself (:func:`speed_from_vibration`). On top of a profile:

* :func:`computed_order_tracking` — resample the record to uniform spin-angle increments
  (numpy linear interpolation), Fourier-transform blocks of whole revolutions: order amplitude
  and phase per block against speed, and the rpm–order map (mean-square per order bin and speed
  bin). Chunked: the record may be any sliceable ``(channels, n)`` object (array, memmap,
  HDF5 dataset) and only a chunk is in memory at a time.
* :func:`vold_kalman_order` — 2nd-generation Vold–Kalman extraction of one order's complex
  envelope, phase-referenced to the profile's angle (banded least squares: a numpy banded
  LDLᵀ, :func:`mvtest.dsp._numeric.solveh_banded_upper`).
* :func:`rpm_frequency_map` — short-time PSDs binned by speed (a cascade from one record).

Conventions: the spin angle θ is 0 at the tacho's rising edge (a profile from the vibration
has an arbitrary origin: the reference order's own phase); an order ``o`` of a channel is
``A cos(o θ(t) + φ)``, amplitude ``A`` (peak, signal unit) and phase ``φ`` (deg). docs/sweeps.md
describes the methods, their smoothing, their uncertainties and their accuracy.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mvtest.dsp._common import DspError, as_signal, check_fs, check_positive
from mvtest.dsp._numeric import next_fast_len, solveh_banded_upper

#: Profile sources (``SpeedProfile.source``).
SOURCE_TACHO = "tacho"
SOURCE_VIBRATION = "vibration"

_TWO_PI = 2.0 * math.pi


# ---------------------------------------------------------------------------------------------
# the speed profile


@dataclass(frozen=True)
class SpeedProfile:
    """Spin angle and speed against time, at knots, with a smooth interpolant between them.

    Parameters
    ----------
    time_s : numpy.ndarray
        Knot times (s), increasing (tacho: the pulse times; vibration: frame centres).
    angle_rad : numpy.ndarray
        Smoothed spin angle at the knots (rad), increasing.
    speed_hz : numpy.ndarray
        Smoothed spin frequency at the knots (Hz, > 0): the slope of the angle / 2π.
    speed_sigma_hz : numpy.ndarray
        1σ of ``speed_hz`` from the scatter of the angle samples about the local fit (Hz).
    source : str
        :data:`SOURCE_TACHO` or :data:`SOURCE_VIBRATION`.

    Notes
    -----
    Between knots the angle is the cubic Hermite interpolant of (angle, 2π·speed), the speed
    the linear interpolant of the knots' speeds; outside the knots both are extended at the
    end speed.
    """

    time_s: np.ndarray
    angle_rad: np.ndarray
    speed_hz: np.ndarray
    speed_sigma_hz: np.ndarray
    source: str

    def _cubic(self):
        """Per-interval coefficients of the Hermite cubic in ``s ∈ [0, 1]`` (cached)."""
        c = self.__dict__.get("_coef")
        if c is None:
            tk, y = self.time_s, self.angle_rad
            h = np.diff(tk)
            m0 = _TWO_PI * self.speed_hz[:-1] * h
            m1 = _TWO_PI * self.speed_hz[1:] * h
            d = np.diff(y)
            # y(s) = y0 + m0 s + (3d − 2m0 − m1) s² + (m0 + m1 − 2d) s³
            c = (y[:-1], m0, 3 * d - 2 * m0 - m1, m0 + m1 - 2 * d, np.arange(tk.size, dtype=float))
            object.__setattr__(self, "_coef", c)
        return c

    def angle_at(self, t) -> np.ndarray:
        """Spin angle (rad) at times ``t`` (s)."""
        t = np.asarray(t, dtype=float)
        c0, c1, c2, c3, knots = self._cubic()
        # the knot index and the fraction of its interval in one pass: the index interpolated
        u = np.interp(t, self.time_s, knots)
        i = np.minimum(u.astype(np.intp), c0.size - 1)
        s = u - i
        out = c3[i]
        out *= s
        out += c2[i]
        out *= s
        out += c1[i]
        out *= s
        out += c0[i]
        if t.size and (np.min(t) < self.time_s[0] or np.max(t) > self.time_s[-1]):
            # outside the knots: the end speed's line, evaluated at those times only
            out = np.array(out, dtype=float, ndmin=1)
            tf = t.reshape(out.shape)
            for lo, k in ((tf < self.time_s[0], 0), (tf > self.time_s[-1], -1)):
                if np.any(lo):
                    out[lo] = self.angle_rad[k] + _TWO_PI * self.speed_hz[k] * (
                        tf[lo] - self.time_s[k]
                    )
            return out.reshape(t.shape)
        return out

    def speed_at(self, t) -> np.ndarray:
        """Spin frequency (Hz) at times ``t`` (s): the knots' speeds, linearly interpolated.

        (Not the derivative of :meth:`angle_at`: the knots' angles come from separate local
        fits, and their differences over one knot interval are noisier than the fitted slopes.)
        """
        return np.interp(np.asarray(t, dtype=float), self.time_s, self.speed_hz)

    def sigma_at(self, t) -> np.ndarray:
        """1σ of the speed (Hz) at times ``t``, interpolated linearly between knots."""
        return np.interp(t, self.time_s, self.speed_sigma_hz)

    @property
    def rate_hz_s(self) -> float:
        """Mean sweep rate dΩ/dt / 2π (Hz/s): least-squares slope of speed against time."""
        t = self.time_s - self.time_s.mean()
        return float(np.sum(t * (self.speed_hz - self.speed_hz.mean())) / np.sum(t * t))


def _local_quadratic(t: np.ndarray, y: np.ndarray, width: int, at: np.ndarray):
    """Local least-squares quadratic of ``y(t)`` at the points ``at`` over ``width`` neighbours.

    Returns the fitted value, slope and the slope's 1σ (from the window's residuals) at each
    of those points; windows are centred, shifted inwards at the ends.
    """
    n = t.size
    w = min(int(width), n)
    half = w // 2
    start = np.clip(at - half, 0, n - w)
    win_t = np.lib.stride_tricks.sliding_window_view(t, w)[start]
    win_y = np.lib.stride_tricks.sliding_window_view(y, w)[start]
    scale = win_t[:, -1] - win_t[:, 0]
    u = (win_t - t[at][:, None]) / scale[:, None]  # conditioned abscissa, O(1)
    v = win_y - y[at][:, None]
    n = at.size
    u2 = u * u
    s1, s2, s3, s4 = u.sum(1), u2.sum(1), (u2 * u).sum(1), (u2 * u2).sum(1)
    a = np.empty((n, 3, 3))
    a[:, 0, 0] = w
    a[:, 0, 1] = a[:, 1, 0] = s1
    a[:, 0, 2] = a[:, 2, 0] = a[:, 1, 1] = s2
    a[:, 1, 2] = a[:, 2, 1] = s3
    a[:, 2, 2] = s4
    b = np.stack([v.sum(1), (u * v).sum(1), (u2 * v).sum(1)], axis=1)
    inv = np.linalg.inv(a)
    coef = np.einsum("nij,nj->ni", inv, b)
    res = v - coef[:, :1] - coef[:, 1:2] * u - coef[:, 2:3] * u2
    dof = max(w - 3, 1)
    var = np.sum(res * res, axis=1) / dof
    return y[at] + coef[:, 0], coef[:, 1] / scale, np.sqrt(var * inv[:, 1, 1]) / scale


def _profile_from_angles(t, angle, width: int, source: str, step: int = 1) -> SpeedProfile:
    at = np.arange(0, t.size, step)
    if at[-1] != t.size - 1:
        at = np.append(at, t.size - 1)  # the last pulse is a knot too
    value, slope, sigma = _local_quadratic(t, angle, width, at)
    t = t[at]
    speed = slope / _TWO_PI
    if not np.all(speed > 0):
        raise DspError(
            f"{source} speed profile is not positive everywhere (min {speed.min():.4g} Hz): "
            "the spin angle must increase through the record"
        )
    return SpeedProfile(t, value, speed, sigma / _TWO_PI, source)


def speed_from_tacho(
    tacho,
    fs_hz: float,
    *,
    pulses_per_rev: int = 1,
    smoothing_pulses: int = 33,
    threshold: float | None = None,
    chunk_samples: int = 1 << 20,
) -> SpeedProfile:
    """Speed profile from a once-per-rev (or ``pulses_per_rev``) tacho.

    Parameters
    ----------
    tacho : array_like or sliceable
        Tacho samples, shape (n,) (any object with ``len`` and slicing: read in chunks).
    fs_hz : float
        Sample rate (Hz).
    pulses_per_rev : int
        Pulses per revolution (equally spaced in angle).
    smoothing_pulses : int
        Pulses in each local quadratic fit of angle against time (odd; ≥ 5).
    threshold : float, optional
        Crossing level; default halfway between the channel's extremes (a first pass).
    chunk_samples : int
        Samples read at a time.

    Returns
    -------
    SpeedProfile
        Knots at the pulse times; angle 0 at the first rising edge.

    Raises
    ------
    DspError
        Fewer than ``smoothing_pulses`` pulses, a pulse interval more than 40 % off its
        neighbours' (a missed or spurious pulse), or bad parameters.

    Notes
    -----
    Each rising edge is timed where the signal crosses ``threshold`` (linear interpolation
    between the two samples around it; a Schmitt trigger rearmed 20 % of the range below:
    :class:`~mvtest.dsp.harmonics.StreamingTacho`'s rule, vectorised). Pulse ``k`` is at
    angle ``2πk/p``; at each pulse a quadratic of angle against time is fitted to the
    ``smoothing_pulses`` around it: its slope is the speed, exact for a constant-rate sweep
    and averaging the edges' timing jitter; its 1σ is the slope's standard error from that
    window's residuals, with a floor for edges timed to ±½ sample.
    """
    fs = check_fs(fs_hz)
    if not (isinstance(pulses_per_rev, int | np.integer) and pulses_per_rev >= 1):
        raise DspError(f"pulses_per_rev must be an integer >= 1, got {pulses_per_rev!r}")
    if not (isinstance(smoothing_pulses, int | np.integer) and smoothing_pulses >= 5):
        raise DspError(f"smoothing_pulses must be an integer >= 5, got {smoothing_pulses!r}")
    n = len(tacho)
    if threshold is None:
        lo_v, hi_v = math.inf, -math.inf
        for a in range(0, n, chunk_samples):
            c = np.asarray(tacho[a : a + chunk_samples], dtype=float)
            lo_v, hi_v = min(lo_v, float(c.min())), max(hi_v, float(c.max()))
        if not hi_v > lo_v:
            raise DspError("tacho channel is constant: no pulses")
        thr, rearm = 0.5 * (lo_v + hi_v), 0.5 * (lo_v + hi_v) - 0.2 * (hi_v - lo_v)
    else:
        thr = float(threshold)
        c = np.asarray(tacho[: min(n, chunk_samples)], dtype=float)
        rearm = thr - 0.2 * (float(c.max()) - float(c.min()))
    times = _rising_edges(tacho, fs, thr, rearm, chunk_samples)
    if times.size < smoothing_pulses:
        raise DspError(
            f"tacho has {times.size} pulses; the speed fit needs at least {smoothing_pulses}"
        )
    dt = np.diff(times)
    ref = np.convolve(np.pad(dt, 2, mode="edge"), np.ones(5) / 5.0, mode="valid")
    bad = np.flatnonzero(np.abs(dt / ref - 1.0) > 0.4)
    if bad.size:
        raise DspError(
            f"tacho pulse interval at t = {times[bad[0]]:.6g} s is {dt[bad[0]]:.4g} s, "
            f"{dt[bad[0]] / ref[bad[0]]:.2f}× its neighbours' (missed or spurious pulse)"
        )
    angle = _TWO_PI * np.arange(times.size) / pulses_per_rev
    # knots at every few pulses (each fit still uses all the pulses of its window): the
    # Hermite between knots 4 pulses apart errs by ~h⁴θ''''/384, far below the edges' jitter
    step = max(1, smoothing_pulses // 8)
    prof = _profile_from_angles(times, angle, smoothing_pulses, SOURCE_TACHO, step)
    # floor: edges timed to ±half a sample, independent, σ_t = 1/(fs √12), through the
    # slope of a w-point fit (σ_f / f = σ_t f √(12 / (w (w² − 1))) for one pulse per rev)
    w = min(smoothing_pulses, times.size)
    floor = prof.speed_hz**2 / (fs * math.sqrt(12.0)) * math.sqrt(12.0 / (w * (w * w - 1.0)))
    floor *= pulses_per_rev
    sigma = np.hypot(prof.speed_sigma_hz, floor)
    return SpeedProfile(prof.time_s, prof.angle_rad, prof.speed_hz, sigma, SOURCE_TACHO)


def _rising_edges(tacho, fs: float, thr: float, rearm: float, chunk: int) -> np.ndarray:
    """Pulse times (s): :class:`~mvtest.dsp.harmonics.StreamingTacho`'s rule, vectorised.

    A crossing of ``thr`` counts when a sample below ``rearm`` lies between it and the
    previous crossing (whether that one counted or not: if it did not, no sample was below
    ``rearm`` since the last that did) — so each chunk is decided at once, with no loop over
    pulses; the state carried is the last sample and whether the trigger is armed.
    """
    n = len(tacho)
    out: list[np.ndarray] = []
    prev: float | None = None
    armed = False
    for a in range(0, n, chunk):
        y = as_signal(np.asarray(tacho[a : a + chunk], dtype=float), "tacho")
        x = y if prev is None else np.concatenate([[prev], y])
        base = a - (0 if prev is None else 1)  # record index of x[0]
        up = np.flatnonzero((x[:-1] < thr) & (x[1:] >= thr)) + 1
        below = np.flatnonzero(x < rearm)
        if up.size:
            before = np.searchsorted(below, up)  # below samples ahead of each crossing
            ok = np.empty(up.size, dtype=bool)
            ok[0] = armed or before[0] > 0
            ok[1:] = np.diff(before) > 0
            i = up[ok]
            frac = (thr - x[i - 1]) / (x[i] - x[i - 1])
            out.append((base + i - 1 + frac) / fs)
            armed = bool(below.size and below[-1] > up[-1])
        else:
            armed = armed or bool(below.size)
        prev = float(x[-1])
    return np.concatenate(out) if out else np.zeros(0)


def _hann(m: int) -> np.ndarray:
    return 0.5 - 0.5 * np.cos(_TWO_PI * np.arange(m) / m)


def speed_from_vibration(
    x,
    fs_hz: float,
    *,
    order: float = 1.0,
    speed_range_hz: tuple[float, float],
    frame_revs: float = 8.0,
    smoothing_frames: int = 9,
) -> SpeedProfile:
    """Speed profile from the vibration alone: the ridge of one order, refined by its phase.

    Parameters
    ----------
    x : array_like
        One channel, shape (n,), in which the order ``order`` is the strongest line in
        ``order × speed_range_hz`` through the record.
    fs_hz : float
        Sample rate (Hz).
    order : float
        The order followed (1: the imbalance line).
    speed_range_hz : (float, float)
        Lowest and highest spin frequency of the record (Hz).
    frame_revs : float
        Frame length in revolutions at the lowest speed (frequency resolution of the ridge and
        length of each phase estimate).
    smoothing_frames : int
        Phase estimates in each local quadratic fit (odd, ≥ 5).

    Returns
    -------
    SpeedProfile
        Knots at the frame centres (frames overlap by half); the angle's origin is the
        order's own phase (angle = order phase / order).

    Raises
    ------
    DspError
        Bad range, a record shorter than ``smoothing_frames`` frames, or a ridge that leaves
        the range.

    Notes
    -----
    1. Ridge: Hann-windowed short-time spectra; in each frame the largest bin within the
       order's band, refined by a parabola through the log magnitudes, gives a coarse speed.
    2. Phase: the record is demodulated by the coarse phase ``exp(−i o φ_c(t))``
       (``φ_c`` the integral of the coarse speed) and each Hann frame's mean gives the
       residual phase; coarse phase + unwrapped residual = the order's phase at the frame
       centre. This is done twice, the second time about the refined speed.
    3. Smoothing: a local quadratic of angle against time over ``smoothing_frames`` frames
       gives speed and its 1σ (from the residuals), as for the tacho.
    """
    fs = check_fs(fs_hz)
    y = as_signal(x, "x")
    if y.ndim != 1:
        raise DspError(f"x must be one channel (n,), got shape {y.shape}")
    o = check_positive("order", order)
    lo = check_positive("speed_range_hz[0]", speed_range_hz[0])
    hi = check_positive("speed_range_hz[1]", speed_range_hz[1])
    if not hi > lo:
        raise DspError(f"speed_range_hz must be (low, high) with low < high, got {speed_range_hz}")
    if o * hi >= fs / 2:
        raise DspError(f"order {o:g} at {hi:g} Hz is above the Nyquist frequency {fs / 2:g} Hz")
    if not (isinstance(smoothing_frames, int | np.integer) and smoothing_frames >= 5):
        raise DspError(f"smoothing_frames must be an integer >= 5, got {smoothing_frames!r}")
    m = int(2 ** math.ceil(math.log2(check_positive("frame_revs", frame_revs) * fs / lo)))
    hop = m // 2
    n = y.size
    n_frames = (n - m) // hop + 1
    if n_frames < smoothing_frames:
        raise DspError(
            f"record of {n} samples has {max(n_frames, 0)} frames of {m} samples; the speed "
            f"fit needs {smoothing_frames} (shorten frame_revs or record longer)"
        )
    win = _hann(m)
    centres = (np.arange(n_frames) * hop + m / 2) / fs
    freqs = np.fft.rfftfreq(m, 1.0 / fs)
    df = fs / m  # two bins beyond each end: a ridge on a bin there has left the range
    band = np.flatnonzero((freqs >= o * lo - 2 * df) & (freqs <= o * hi + 2 * df))
    coarse = np.empty(n_frames)
    frames = np.lib.stride_tricks.sliding_window_view(y, m)[::hop][:n_frames]
    for a in range(0, n_frames, 256):
        spec = np.abs(np.fft.rfft(frames[a : a + 256] * win, axis=1))[:, band]
        k = np.argmax(spec, axis=1)
        edge = np.flatnonzero((k == 0) | (k == band.size - 1))
        if edge.size:
            f_edge = (band[0] + k[edge[0]]) * fs / m / o
            raise DspError(
                f"the order-{o:g} ridge leaves the speed range {lo:g}-{hi:g} Hz at "
                f"t = {centres[a + edge[0]]:.4g} s (peak at the range's edge, {f_edge:.4g} Hz)"
            )
        lg = np.log(np.maximum(spec, 1e-300))
        km, kp = np.clip(k - 1, 0, band.size - 1), np.clip(k + 1, 0, band.size - 1)
        r = np.arange(k.size)
        den = lg[r, km] - 2 * lg[r, k] + lg[r, kp]
        delta = np.where(den < 0, 0.5 * (lg[r, km] - lg[r, kp]) / np.where(den < 0, den, 1), 0)
        coarse[a : a + 256] = (band[0] + k + delta) * fs / m / o
    coarse = _median5(coarse)
    if coarse.min() < lo * 0.98 or coarse.max() > hi * 1.02:
        raise DspError(
            f"the order-{o:g} ridge leaves the speed range {lo:g}-{hi:g} Hz "
            f"({coarse.min():.4g}-{coarse.max():.4g} Hz)"
        )
    speed_c = coarse
    t_all = None
    for _ in range(2):
        # coarse phase of the order at every sample: trapezoid integral of the speed
        t_all = np.arange(n) / fs if t_all is None else t_all
        f_s = np.interp(t_all, centres, speed_c) * o
        phase_c = _TWO_PI * np.concatenate([[0.0], np.cumsum(0.5 * (f_s[1:] + f_s[:-1]) / fs)])
        resid = np.empty(n_frames)
        for a in range(0, n_frames, 256):
            idx = (np.arange(a, min(a + 256, n_frames)) * hop)[:, None] + np.arange(m)
            z = np.sum(y[idx] * win * np.exp(-1j * phase_c[idx]), axis=1)
            resid[a : a + 256] = np.angle(z)
        phase = np.interp(centres, t_all, phase_c) + np.unwrap(resid)
        prof = _profile_from_angles(centres, phase / o, smoothing_frames, SOURCE_VIBRATION)
        speed_c = prof.speed_hz
    return prof


def _median5(v: np.ndarray) -> np.ndarray:
    if v.size < 5:
        return v
    p = np.pad(v, 2, mode="edge")
    return np.median(np.lib.stride_tricks.sliding_window_view(p, 5), axis=1)


# ---------------------------------------------------------------------------------------------
# computed order tracking


@dataclass(frozen=True)
class OrderTracks:
    """Order amplitudes and phases per block of revolutions, and the rpm–order map.

    Parameters
    ----------
    time_s : numpy.ndarray
        Block centre times (s), shape (b,).
    speed_hz : numpy.ndarray
        Spin frequency at each block centre (Hz), shape (b,).
    speed_sigma_hz : numpy.ndarray
        Its 1σ from the profile (Hz).
    orders : numpy.ndarray
        The tracked orders, shape (k,).
    amplitude : numpy.ndarray
        Peak amplitude, shape (channels, k, b), signal unit.
    phase_deg : numpy.ndarray
        Phase (deg, in (−180, 180]) of ``A cos(o θ + φ)``, shape (channels, k, b).
    map_orders : numpy.ndarray
        Order axis of the map (``0, 1/B, 2/B …``), shape (q,).
    map_speed_edges_hz : numpy.ndarray
        Speed bin edges of the map (Hz), shape (s + 1,).
    map_mean_square : numpy.ndarray
        Mean over the blocks of each speed bin of each order bin's mean square (signal unit²;
        the bins of one block sum to its Hann-weighted mean square, Parseval), shape
        (channels, s, q); NaN
        where a speed bin has no block.
    map_count : numpy.ndarray
        Blocks in each speed bin, shape (s,).
    revs_per_block : int
    samples_per_rev : int
    """

    time_s: np.ndarray
    speed_hz: np.ndarray
    speed_sigma_hz: np.ndarray
    orders: np.ndarray
    amplitude: np.ndarray
    phase_deg: np.ndarray
    map_orders: np.ndarray
    map_speed_edges_hz: np.ndarray
    map_mean_square: np.ndarray
    map_count: np.ndarray
    revs_per_block: int
    samples_per_rev: int


def _order_bins(orders, revs_per_block: int, samples_per_rev: int) -> np.ndarray:
    o = np.atleast_1d(np.asarray(orders, dtype=float))
    if o.size == 0 or not np.all(np.isfinite(o)) or np.any(o <= 0):
        raise DspError(f"orders must be positive numbers, got {orders!r}")
    k = np.rint(o * revs_per_block).astype(int)
    if np.any(np.abs(k - o * revs_per_block) > 1e-9):
        raise DspError(
            f"orders {orders!r} must be multiples of 1/revs_per_block = 1/{revs_per_block}"
        )
    if np.any(o >= samples_per_rev / 2):
        raise DspError(
            f"order {o.max():g} needs samples_per_rev > {2 * o.max():g}, got {samples_per_rev}"
        )
    return k


def computed_order_tracking(
    x,
    fs_hz: float,
    profile: SpeedProfile,
    orders: Sequence[float],
    *,
    revs_per_block: int = 8,
    samples_per_rev: int = 64,
    speed_edges_hz=None,
    chunk_samples: int = 1 << 19,
) -> OrderTracks:
    """Computed order tracking: angle-domain resampling, then one FFT per block of revolutions.

    Parameters
    ----------
    x : array_like or sliceable
        ``(channels, n)`` or ``(n,)`` samples (read ``chunk_samples`` at a time).
    fs_hz : float
        Sample rate (Hz).
    profile : SpeedProfile
        Spin angle against time of this record (time 0 = first sample).
    orders : sequence of float
        Orders to track; multiples of ``1/revs_per_block``, below ``samples_per_rev/2``.
    revs_per_block : int
        Whole revolutions per block (order resolution ``1/revs_per_block``).
    samples_per_rev : int
        Angle-domain samples per revolution (the highest order resolved is half of it).
    speed_edges_hz : array_like, optional
        Speed bins of the rpm–order map (Hz); default 50 bins over the profile's speed range.
    chunk_samples : int
        Samples read at a time (memory bound).

    Returns
    -------
    OrderTracks

    Notes
    -----
    Blocks start at whole revolutions (θ = 2πj·B), so an order's phase refers to the
    profile's angle origin. Each channel is interpolated linearly at the uniform angles
    ``θ_m = 2π m / S`` (``numpy.interp`` of the samples against the sample times' angles):
    a triangle kernel, which scales a line at ``f`` by ``sinc²(f/fs)`` — the amplitudes and
    the map are divided by it at each block's ``order × speed`` (2 % at fs/13). A block
    of whole revolutions puts every order on a bin; the block is Hann-windowed
    (``A = 2|X_k|/Σw``: exact for an order of steady amplitude, which leaks only into the
    bins ±1/B beside it), because near a resonance the 1× amplitude changes within a block
    and a rectangular window would spread it, falling only as 1/k, over the other orders.
    Orders at least ``2/B`` apart are resolved. The map's bins are ``2|X_k|²/(N Σw²)``
    (DC not doubled): they sum to the block's Hann-weighted mean square. Content above
    ``S/2`` orders (e.g. structural modes at low speed) aliases into the order axis:
    choose ``samples_per_rev`` for the highest frequency of the record at the lowest speed
    when it matters.
    """
    fs = check_fs(fs_hz)
    B, S = int(revs_per_block), int(samples_per_rev)
    if B < 1 or S < 4:
        raise DspError(f"revs_per_block must be >= 1 and samples_per_rev >= 4, got {B}, {S}")
    kbins = _order_bins(orders, B, S)
    one = np.ndim(x) == 1
    n = int(np.shape(x)[-1])
    nch = 1 if one else int(np.shape(x)[0])
    N = B * S
    win = _hann(N)
    wsum, wsq = float(np.sum(win)), float(np.sum(win * win))
    rev0 = math.ceil(float(profile.angle_at(0.0)) / _TWO_PI)
    # the map's speed bins from the profile (known before any block: memory stays flat)
    edges = _speed_edges(profile.speed_hz, speed_edges_hz)
    n_bins = edges.size - 1
    q_axis = np.arange(N // 2 + 1) / B
    ms_sum = np.zeros((nch, n_bins, q_axis.size))
    count = np.zeros(n_bins, dtype=np.int64)
    speed_sum = np.zeros(n_bins)
    t_list, amp_list, ph_list = [], [], []
    t_lo, t_hi = float(profile.time_s[0]), float(profile.time_s[-1])
    next_rev = rev0  # first revolution of the next block
    a = 0
    span = max(int(chunk_samples), 2)
    while a < n - 1:
        b = min(n, a + span)
        samples = np.arange(a, b, dtype=float)
        theta = _angle_fine(profile, samples, fs)
        rev_hi = theta[-1] / _TWO_PI
        nb = int(math.floor((rev_hi - next_rev) / B))
        if nb <= 0 and b < n:
            span *= 2  # a block longer than the chunk: read more
            continue
        span = max(int(chunk_samples), 2)
        if nb > 0:
            start = next_rev + B * np.arange(nb)
            tc = np.interp(_TWO_PI * (start + B / 2.0), theta, samples) / fs
            # blocks centred outside the profile's knots have an extrapolated speed: dropped
            keep = (tc >= t_lo) & (tc <= t_hi)
            if np.any(keep):
                start, tc = start[keep], tc[keep]
                chunk = np.asarray(x[..., a:b], dtype=float)
                chunk = chunk[None, :] if one else chunk
                # the angle grid, its samples and their spectra for a batch of blocks at a
                # time (each block's values as from all at once: memory, not arithmetic)
                spec = np.empty((nch, start.size, N // 2 + 1), dtype=complex)
                rev_frac = np.arange(N)[None, :] / S
                for g0 in range(0, start.size, _COT_BATCH_BLOCKS):
                    g1 = min(start.size, g0 + _COT_BATCH_BLOCKS)
                    grid = (_TWO_PI * (start[g0:g1, None] + rev_frac)).reshape(-1)
                    for c in range(nch):
                        ang = np.interp(grid, theta, chunk[c]).reshape(g1 - g0, N)
                        ang *= win
                        spec[c, g0:g1] = np.fft.rfft(ang, axis=-1)
                spd = profile.speed_at(tc)
                # linear interpolation is a triangle kernel: a line at f comes out
                # × sinc²(f/fs); undone (the phase is untouched: the kernel is symmetric)
                gain = np.sinc(np.outer(spd, kbins / B) / fs) ** 2  # (blocks, k)
                # phase of order o referred to θ = 0: remove the block start's 2π o r_b
                corr = np.exp(-1j * _TWO_PI * np.outer(start, kbins / B))
                sel = spec[:, :, kbins] * corr[None]  # (ch, blocks, k)
                amp_list.append(np.abs(sel) * (2.0 / wsum) / gain[None])
                ph_list.append(np.angle(sel, deg=True))
                t_list.append(tc)
                p = np.square(spec.real)
                p += np.square(spec.imag)
                # the map: the blocks' power summed per speed bin, by runs of consecutive
                # blocks in the same bin (a sweep's blocks come bin after bin)
                idx = np.searchsorted(edges, spd, side="right") - 1
                runs = np.concatenate([[0], np.flatnonzero(np.diff(idx)) + 1])
                sums = np.add.reduceat(p, runs, axis=1)  # (ch, runs, q)
                lens = np.diff(np.append(runs, idx.size))
                spd_sums = np.add.reduceat(spd, runs)
                for r, j in enumerate(idx[runs]):
                    if 0 <= j < n_bins:
                        ms_sum[:, j] += sums[:, r]
                        count[j] += int(lens[r])
                        speed_sum[j] += spd_sums[r]
            next_rev += nb * B
        if b >= n:
            break
        # restart at the sample just before the next block's first angle
        a_next = int(np.searchsorted(theta, _TWO_PI * next_rev, side="right")) - 2 + a
        a = max(a + 1, a_next)
    if not t_list:
        raise DspError(
            f"record of {n} samples spans fewer than {B} revolutions within the speed "
            "profile: no order block"
        )
    tc = np.concatenate(t_list)
    amp = np.concatenate(amp_list, axis=1).transpose(0, 2, 1)
    ph = np.concatenate(ph_list, axis=1).transpose(0, 2, 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        mmap = ms_sum * (2.0 / (N * wsq)) / count[None, :, None]
        bin_speed = speed_sum / count
    mmap[..., 0] /= 2.0
    if N % 2 == 0:
        mmap[..., -1] /= 2.0
    # linear interpolation's sinc⁴ on the power, at each bin's mean block speed (its spread of
    # speeds within a bin changes the factor by < 1e-4); only below fs/4, where the gain is
    # ≥ 0.81 — above, the interpolation's images alias into the same bins: left as they are
    f_bins = np.outer(np.nan_to_num(bin_speed), q_axis)
    mmap /= np.where(f_bins < fs / 4, np.sinc(f_bins / fs) ** 4, 1.0)[None]
    mmap[:, count == 0] = np.nan
    return OrderTracks(
        tc,
        profile.speed_at(tc),
        profile.sigma_at(tc),
        np.asarray(orders, dtype=float).reshape(-1),
        amp,
        ph,
        q_axis,
        edges,
        mmap,
        count,
        B,
        S,
    )


#: Blocks of :func:`computed_order_tracking` resampled and transformed at a time.
_COT_BATCH_BLOCKS = 256

#: Samples between the points where :func:`_angle_fine` evaluates the Hermite angle.
_ANGLE_STEP = 16


def _angle_fine(profile: SpeedProfile, samples: np.ndarray, fs: float) -> np.ndarray:
    """The profile's angle at consecutive ``samples`` (indices): Hermite every 16th, linear between.

    Linear interpolation over ``h = 16/fs`` errs by at most ``|θ''| h² / 8`` — 2e-4 rad
    (0.01°) at 10 kHz for a sweep of 100 Hz/s — and costs what ``numpy.interp`` costs, where
    the Hermite at every sample costs four times as much. The coarse points are every 16th
    sample of the record (not of the chunk), so chunking does not change a value.
    """
    a, last = int(samples[0]), int(samples[-1])
    k0 = (a // _ANGLE_STEP) * _ANGLE_STEP
    k1 = -(-last // _ANGLE_STEP) * _ANGLE_STEP
    kc = np.arange(k0, k1 + 1, _ANGLE_STEP, dtype=float)
    return np.interp(samples, kc, profile.angle_at(kc / fs))


def _speed_edges(speeds: np.ndarray, edges) -> np.ndarray:
    if edges is not None:
        e = np.asarray(edges, dtype=float)
        if e.ndim != 1 or e.size < 2 or np.any(np.diff(e) <= 0):
            raise DspError("speed_edges_hz must be an increasing 1-D array of >= 2 edges")
        return e
    lo, hi = float(speeds.min()), float(speeds.max())
    if hi <= lo:
        hi = lo * (1 + 1e-6) + 1e-9
    return np.linspace(lo, hi * (1 + 1e-12), 51)


# ---------------------------------------------------------------------------------------------
# Vold–Kalman


def vold_kalman_weight(bandwidth_hz: float, fs_hz: float, difference_order: int) -> float:
    """Smoothness weight ``r²`` giving a −3 dB half-bandwidth of ``bandwidth_hz`` at rate ``fs_hz``.

    The filter's response to a line ``Δf`` from the order (long record, interior) is
    ``H = 1 / (1 + r² (2 sin(π Δf/fs))^(2p))``; ``|H(B)| = 1/√2`` gives
    ``r² = (√2 − 1) / (2 sin(π B/fs))^(2p)``.
    """
    fs = check_fs(fs_hz)
    bw = check_positive("bandwidth_hz", bandwidth_hz)
    if bw >= fs / 4:
        raise DspError(f"bandwidth_hz {bw:g} must be below a quarter of the rate {fs:g} Hz")
    return (math.sqrt(2.0) - 1.0) / (2.0 * math.sin(math.pi * bw / fs)) ** (2 * difference_order)


#: Envelope samples per bandwidth after decimation: the envelope rate is ``≥ 40 × bandwidth``.
_VK_RATE_PER_BW = 40.0
#: Boxcar stages of the decimator (a CIC filter): aliases into the passband are ≤ −90 dB.
_VK_CIC_STAGES = 3


#: Envelope samples up to which the Vold–Kalman system is solved in numpy (a row loop, ~4 µs
#: a row); above, scipy.linalg.solveh_banded (~100 ms of import, then ~0.4 µs a row): the two
#: cost the same near 25,000 rows — a 10 min record at 1 Hz bandwidth.
_VK_NUMPY_ROWS = 25_000


def _vk_decimation(fs: float, bandwidth_hz: float) -> int:
    return max(1, int(fs // (_VK_RATE_PER_BW * bandwidth_hz)))


def vold_kalman_response(delta_hz, bandwidth_hz: float, fs_hz: float, difference_order: int = 2):
    """Amplitude response of :func:`vold_kalman_order` to a line ``delta_hz`` off the order.

    The product of the decimator's (``sinc^3`` of the boxcar of ``q`` samples) and the banded
    filter's at the envelope rate ``fs/q`` (:func:`vold_kalman_weight`).
    """
    fs = check_fs(fs_hz)
    q = _vk_decimation(fs, bandwidth_hz)
    fd = fs / q
    r2 = vold_kalman_weight(bandwidth_hz, fd, difference_order)
    d = np.asarray(delta_hz, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        cic = (
            np.where(d == 0, 1.0, np.sin(np.pi * d * q / fs) / (q * np.sin(np.pi * d / fs)))
            ** _VK_CIC_STAGES
        )
    return np.abs(cic) / (1.0 + r2 * (2.0 * np.sin(np.pi * d / fd)) ** (2 * difference_order))


@dataclass(frozen=True)
class OrderEnvelope:
    """One order's complex envelope from :func:`vold_kalman_order`.

    Parameters
    ----------
    time_s : numpy.ndarray
        Envelope times (s), uniform at ``fs_hz``.
    envelope : numpy.ndarray
        Complex envelope ``a``: the order is ``|a| cos(o θ(t) + arg a)`` (peak amplitude,
        phase referred to the profile's angle).
    fs_hz : float
        Envelope rate (Hz): the record's rate over the decimation factor.
    bandwidth_hz : float
        −3 dB half-bandwidth (Hz).
    """

    time_s: np.ndarray
    envelope: np.ndarray
    fs_hz: float
    bandwidth_hz: float

    def at(self, t) -> np.ndarray:
        """Envelope at times ``t`` (s), linear interpolation of its real and imaginary parts."""
        return np.interp(t, self.time_s, self.envelope.real) + 1j * np.interp(
            t, self.time_s, self.envelope.imag
        )


def vold_kalman_order(
    x,
    fs_hz: float,
    profile: SpeedProfile,
    order: float,
    *,
    bandwidth_hz: float = 1.0,
    difference_order: int = 2,
) -> OrderEnvelope:
    """Complex envelope of one order by 2nd-generation Vold–Kalman filtering.

    Parameters
    ----------
    x : array_like
        One channel, shape (n,).
    fs_hz : float
        Sample rate (Hz).
    profile : SpeedProfile
        Spin angle against time (time 0 = first sample): the phase reference.
    order : float
        The order extracted.
    bandwidth_hz : float
        −3 dB half-bandwidth of the filter about the order (Hz): lines farther than this from
        the order are attenuated; the envelope follows amplitude changes slower than it.
    difference_order : int
        2 or 3: the envelope's ``p``-th differences are penalised (a steeper roll-off with 3).

    Returns
    -------
    OrderEnvelope

    Notes
    -----
    With ``x ≈ Re(a e^{i o θ}) = ½ a e^{i o θ} + c.c.``, the envelope minimises
    ``‖y − a/2‖² + r² ‖D_p a/2‖²`` (the data and structural equations of the 2nd-generation
    filter, single order — not coupled with other orders), ``y = x e^{−i o θ}`` the record
    demodulated by the profile's angle and ``D_p`` the p-th difference. The conjugate term
    (at ``−2 o`` × speed) and the other orders are rejected by the smoothness. Before the
    solve ``y`` is decimated to ``fs/q ≥ 40 × bandwidth`` by a 3-stage boxcar (CIC: its
    nulls fall on every alias of the passband): at the full rate the weight ``r²`` would reach
    10¹²–10¹⁹ and the banded Cholesky lose all digits. The normal equations
    ``(I + r² D_pᵀ D_p) (a/2) = y`` are banded (half-bandwidth ``p``), solved by a banded
    LDLᵀ (:func:`mvtest.dsp._numeric.solveh_banded_upper`, scipy.linalg.solveh_banded's
    arithmetic without its ~0.1 s import); ``r²`` from ``bandwidth_hz`` at the envelope rate,
    :func:`vold_kalman_weight`. Response to a line ``Δf`` off the order:
    :func:`vold_kalman_response`.
    """
    y = as_signal(x, "x")
    if y.ndim != 1:
        raise DspError(f"x must be one channel (n,), got shape {y.shape}")
    ((env,),) = vold_kalman_orders(
        y, fs_hz, profile, (order,), bandwidth_hz=bandwidth_hz, difference_order=difference_order
    )
    return env


def vold_kalman_orders(
    x,
    fs_hz: float,
    profile: SpeedProfile,
    orders: Sequence[float],
    *,
    bandwidth_hz: float = 1.0,
    difference_order: int = 2,
    chunk_samples: int = 1 << 19,
) -> list[list[OrderEnvelope]]:
    """:func:`vold_kalman_order` of several channels and orders in one pass over the record.

    Parameters
    ----------
    x : array_like or sliceable
        ``(channels, n)`` or ``(n,)`` samples, read ``chunk_samples`` at a time (only a chunk
        and the decimated envelopes are in memory).
    fs_hz, profile, bandwidth_hz, difference_order
        As :func:`vold_kalman_order`.
    orders : sequence of float
        The orders extracted (each alone, as :func:`vold_kalman_order`).
    chunk_samples : int
        Samples read at a time (memory bound; the result does not depend on it beyond
        rounding).

    Returns
    -------
    list of list of OrderEnvelope
        ``[channel][order]``.

    Notes
    -----
    The 3-stage boxcar decimator is applied as the one FIR it is (the boxcar convolved with
    itself three times, ``3q − 2`` taps) evaluated at the kept samples only: output ``j`` is
    ``Σ_k Z[j + k] · h_k`` with ``Z`` the demodulated record in rows of ``q`` samples and
    ``h_k`` the taps ``kq … kq + q − 1`` — so a chunk needs the two rows after it, no state.
    All channels and orders share one banded factorisation (one solve, many right-hand sides).
    """
    fs = check_fs(fs_hz)
    one = np.ndim(x) == 1
    n = int(np.shape(x)[-1])
    nch = 1 if one else int(np.shape(x)[0])
    ords = np.array([check_positive("order", o) for o in orders], dtype=float)
    bw = check_positive("bandwidth_hz", bandwidth_hz)
    if difference_order not in (2, 3):
        raise DspError(f"difference_order must be 2 or 3, got {difference_order!r}")
    p = int(difference_order)
    q = _vk_decimation(fs, bw)
    nd = (n - _VK_CIC_STAGES * (q - 1)) // q
    if nd <= 4 * p:
        raise DspError(
            f"x has {n} samples; Vold-Kalman at {bw:g} Hz needs more than "
            f"{4 * p * q + _VK_CIC_STAGES * (q - 1)}"
        )
    taps = np.ones(1)
    for _ in range(_VK_CIC_STAGES if q > 1 else 0):
        taps = np.convolve(taps, np.ones(q) / q)
    h = np.zeros(_VK_CIC_STAGES * q)
    h[: taps.size] = taps
    hk = h.reshape(_VK_CIC_STAGES, q)
    extra = _VK_CIC_STAGES - 1  # rows of q samples each output needs after its own
    z = np.empty((nch, ords.size, nd), dtype=complex)
    zr = z.view(float).reshape(nch, ords.size, nd, 2)  # (real, imaginary) of z, in place
    per = max(1, int(chunk_samples) // q)  # outputs per chunk
    for j0 in range(0, nd, per):
        j1 = min(nd, j0 + per)
        a, b = j0 * q, (j1 + extra) * q
        blk = np.asarray(x[..., a : min(b, n)], dtype=float)
        blk = blk[None, :] if one else blk
        theta = profile.angle_at(np.arange(a, a + blk.shape[-1]) / fs)
        for o in range(ords.size):  # an order at a time: one order's share of the temporaries
            zz = blk[:, None, :] * np.exp(-1j * ords[o : o + 1, None] * theta[None, :])
            if zz.shape[-1] < b - a:  # the taps past the record are zero: pad with anything
                zz = np.concatenate(
                    [zz, np.zeros(zz.shape[:-1] + (b - a - zz.shape[-1],), dtype=complex)],
                    axis=-1,
                )
            # the taps are real: filter the real and imaginary parts as one real array (a
            # view). A complex @ real product goes to a complex BLAS gemv, whose threads cost
            # 30-150 ms to wake on a loaded 2-core machine — ~100x the arithmetic
            rows = zz.view(float).reshape(nch, 1, j1 - j0 + extra, q, 2).swapaxes(-1, -2)
            acc = rows[:, :, : j1 - j0] @ hk[0]
            for k in range(1, _VK_CIC_STAGES):
                acc += rows[:, :, k : k + j1 - j0] @ hk[k]
            zr[:, o : o + 1, j0:j1] = acc
            del zz, rows, acc
    t = (np.arange(nd) * q + (_VK_CIC_STAGES * (q - 1) / 2.0 if q > 1 else 0.0)) / fs
    r2 = vold_kalman_weight(bw, fs / q, p)
    # DᵀD of the p-th difference operator ((nd − p) × nd), upper banded form
    coef = np.array([1.0, -2.0, 1.0]) if p == 2 else np.array([-1.0, 3.0, -3.0, 1.0])
    ab = np.zeros((p + 1, nd))
    nrow = nd - p
    for i in range(p + 1):  # diagonal offset i: Σ_j c_j c_{j+i} over the rows touching both
        sd = np.zeros(nd - i)
        for j in range(p + 1 - i):
            sd[j : j + nrow] += coef[j] * coef[j + i]
        ab[p - i, i:] = r2 * sd
    ab[p] += 1.0
    # one factorisation, every channel and order a (complex) right-hand side: (nd, ch × orders)
    rhs = z.reshape(-1, nd).T
    if nd <= _VK_NUMPY_ROWS:
        half = solveh_banded_upper(ab, rhs)
    else:  # a long record: LAPACK's banded Cholesky repays scipy.linalg's import
        from scipy.linalg import solveh_banded

        m = rhs.shape[1]  # real and imaginary parts side by side, as before issue 9
        sol = solveh_banded(ab, np.concatenate([rhs.real, rhs.imag], axis=1), check_finite=False)
        half = sol[:, :m] + 1j * sol[:, m:]
    env = 2.0 * half.T.reshape(nch, ords.size, nd)
    return [[OrderEnvelope(t, env[c, k], fs / q, bw) for k in range(ords.size)] for c in range(nch)]


# ---------------------------------------------------------------------------------------------
# rpm–frequency map


@dataclass(frozen=True)
class SpeedFrequencyMap:
    """Short-time PSDs of one record averaged in speed bins (a cascade from one record).

    Parameters
    ----------
    frequency_hz : numpy.ndarray
        Frequency axis (Hz), shape (f,).
    speed_edges_hz : numpy.ndarray
        Speed bin edges (Hz), shape (s + 1,).
    psd : numpy.ndarray
        One-sided PSD (signal unit²/Hz), mean over the frames of each speed bin, shape
        (channels, s, f); NaN where a bin has no frame.
    count : numpy.ndarray
        Frames per speed bin, shape (s,).
    nperseg : int
        Frame length (samples), Hann window, half overlap.
    """

    frequency_hz: np.ndarray
    speed_edges_hz: np.ndarray
    psd: np.ndarray
    count: np.ndarray
    nperseg: int


def rpm_frequency_map(
    x,
    fs_hz: float,
    profile: SpeedProfile,
    *,
    nperseg: int = 4096,
    speed_edges_hz=None,
    chunk_frames: int = 128,
) -> SpeedFrequencyMap:
    """rpm–frequency map: Hann-windowed short-time PSDs binned by the frame's speed.

    Each frame's PSD is ``2 |X_k|² / (fs Σw²)`` (DC and Nyquist not doubled), so that
    ``Σ_k PSD_k Δf = Σ (w x)² / Σ w²`` — the frame's window-weighted mean square (Parseval).
    The frame's speed is the profile's at the frame centre.
    """
    fs = check_fs(fs_hz)
    m = int(nperseg)
    if m < 8:
        raise DspError(f"nperseg must be >= 8, got {nperseg!r}")
    one = np.ndim(x) == 1
    n = int(np.shape(x)[-1])
    if n < m:
        raise DspError(f"record of {n} samples is shorter than one frame ({m})")
    hop = m // 2
    nf = (n - m) // hop + 1
    win = _hann(m)
    scale = 2.0 / (fs * float(np.sum(win * win)))
    centres = (np.arange(nf) * hop + m / 2.0) / fs
    spd = profile.speed_at(centres)
    edges = _speed_edges(spd, speed_edges_hz)
    idx = np.searchsorted(edges, spd, side="right") - 1
    nb = edges.size - 1
    nch = 1 if one else int(np.shape(x)[0])
    acc = np.zeros((nch, nb, m // 2 + 1))
    count = np.zeros(nb, dtype=int)
    for a in range(0, nf, chunk_frames):
        f_hi = min(nf, a + chunk_frames)
        s0, s1 = a * hop, (f_hi - 1) * hop + m
        blk = np.asarray(x[..., s0:s1], dtype=float)
        blk = blk[None, :] if one else blk
        fr = np.lib.stride_tricks.sliding_window_view(blk, m, axis=-1)[:, ::hop][:, : f_hi - a]
        p = np.abs(np.fft.rfft(fr * win, axis=-1)) ** 2 * scale
        p[..., 0] /= 2.0
        if m % 2 == 0:
            p[..., -1] /= 2.0
        for j in range(a, f_hi):
            if 0 <= idx[j] < nb:
                acc[:, idx[j]] += p[:, j - a]
                count[idx[j]] += 1
    with np.errstate(invalid="ignore", divide="ignore"):
        psd = acc / count[None, :, None]
    psd[:, count == 0] = np.nan
    return SpeedFrequencyMap(np.fft.rfftfreq(m, 1.0 / fs), edges, psd, count, m)


# ---------------------------------------------------------------------------------------------
# the sweep rate's effect on a resonance peak


#: Above this sweep-rate parameter γ = |dΩ/dt| / (ζ ωn)² the correction is flagged unreliable:
#: the mode then rings for longer than the sweep takes to cross its half-power band, the peak
#: is lowered by more than ~10 % and its shift depends on the damping model beyond the
#: single-mode fit's reach (docs/sweeps.md).
SWEEP_RATE_LIMIT = 1.0
#: Single-mode model error assumed in the correction, as a fraction of the shift (1σ).
CORRECTION_MODEL_FRACTION = 0.1


def imbalance_sweep_track(
    profile: SpeedProfile,
    time_s,
    block_revs: float,
    coefficient: float,
    natural_hz: float,
    damping_ratio: float,
) -> np.ndarray:
    """1× amplitude of the force a single-mode mount transmits during a sweep (time domain).

    Parameters
    ----------
    profile : SpeedProfile
        The sweep's spin angle against time.
    time_s : array_like
        Block centre times (s) at which the tracked amplitude is wanted.
    block_revs : float
        Revolutions per block (the tracked amplitude is the mean 1× envelope over a block).
    coefficient, natural_hz, damping_ratio : float
        The mode: ``C`` (signal unit per Hz²), ``fn`` (Hz), ``ζ`` — as fitted by
        :func:`mvtest.dsp.campaign.critical_speed_from_fit` on speeds in Hz.

    Returns
    -------
    numpy.ndarray
        Amplitude at ``time_s`` (signal unit).

    Notes
    -----
    The imbalance force ``C f(t)² e^{iθ(t)}`` (a rotating vector: one lateral axis is its real
    part) drives the transmissibility ``H(ν) = (1 + 2iζν/fn) / (1 − (ν/fn)² + 2iζν/fn)``; the
    response is the exact convolution of the two (an LTI system), computed by FFT on a grid of
    ``≥ 16`` samples per period of the highest frequency, after ``10/(ζ ωn)`` s at the
    initial speed (the steady state the sweep starts from) and with as much zero padding (no
    wrap-around). The 1× envelope ``F e^{−iθ}`` is averaged over each block.
    """
    c = float(coefficient)
    fn = check_positive("natural_hz", natural_hz)
    z = check_positive("damping_ratio", damping_ratio)
    tc = np.asarray(time_s, dtype=float)
    f_top = float(max(np.max(profile.speed_hz), fn))
    fs = 16.0 * f_top
    settle = 10.0 / (z * _TWO_PI * fn)
    t0, t1 = (
        float(profile.time_s[0]) - settle,
        float(tc.max()) + 2.0 * block_revs / float(np.min(profile.speed_hz)),
    )
    n = int(math.ceil((t1 - t0) * fs))
    t = t0 + np.arange(n) / fs
    spd = profile.speed_at(t)
    rot = np.exp(1j * profile.angle_at(t))  # e^{iθ}
    force = c * spd**2 * rot
    # numpy's FFT (pocketfft, as scipy.fft) on scipy.fft.next_fast_len's length: the same
    # padding, so the same circular wrap of the response tail — results equal to rounding
    m = next_fast_len(n + int(settle * fs))
    nu = np.fft.fftfreq(m, 1.0 / fs)
    r = nu / fn
    # H = (1 + 2iζr) / (1 − r² + 2iζr), the 2iζr term made once and the rest in place: the
    # same operations on the same values as the expression written out (the same bits)
    w = 2j * z * r
    den = np.add(1.0 - r * r, w)
    w += 1.0
    w /= den
    spec = np.fft.fft(force, m)
    del force
    spec *= w
    del w
    # × e^{−iθ} as the conjugate of e^{iθ}: cos and sin are even and odd to the bit. Written
    # as this one expression on purpose: numpy picks the complex product's loop (SIMD with
    # FMA, or not) by the operands' layout and overlap, and an in-place form of it changed
    # the critical speeds in their last digits (~1e-12) on some records
    env = np.fft.ifft(spec)[:n] * np.conj(rot)
    del spec, rot
    cs = np.empty(n + 1, dtype=complex)  # [0, cumsum(env)]
    cs[0] = 0.0
    np.cumsum(env, out=cs[1:])
    half = 0.5 * block_revs / profile.speed_at(tc)
    i0 = np.clip(np.rint((tc - half - t0) * fs).astype(int), 0, n)
    i1 = np.clip(np.rint((tc + half - t0) * fs).astype(int), 1, n)
    return np.abs((cs[i1] - cs[i0]) / np.maximum(i1 - i0, 1))


@dataclass(frozen=True)
class SweepCriticalSpeed:
    """Critical speed from one sweep's 1× track, before and after the sweep-rate correction.

    All speeds in Hz (spin frequency); sigmas 1σ.

    Parameters
    ----------
    speed_hz, speed_sigma_hz : float
        Corrected critical speed: the steady-state peak of the mode whose simulated sweep
        reproduces the measured track's fit.
    uncompensated_hz, uncompensated_sigma_hz : float
        Peak of the single-mode fit to the sweep's track as measured.
    shift_hz : float
        ``uncompensated_hz − speed_hz`` (negative for a coast-down: the peak lags).
    peak_ratio : float
        Sweep peak over steady-state peak of the corrected mode (< 1: the sweep lowers it).
    natural_hz, damping_ratio, coefficient : float
        The corrected mode.
    rate_hz_s : float
        Sweep rate at the critical speed (Hz/s; negative for a coast-down).
    rate_parameter : float
        γ = |dΩ/dt| / (ζ ωn)² (dimensionless; ≪ 1 quasi-steady).
    reliable : bool
        False when γ > :data:`SWEEP_RATE_LIMIT`, the iteration did not converge or the fit
        fell back to a parabola; ``note`` says why.
    iterations : int
    note : str
    fit : ResonanceFit
        The fit of the measured track (uncompensated).
    """

    speed_hz: float
    speed_sigma_hz: float
    uncompensated_hz: float
    uncompensated_sigma_hz: float
    shift_hz: float
    peak_ratio: float
    natural_hz: float
    damping_ratio: float
    coefficient: float
    rate_hz_s: float
    rate_parameter: float
    reliable: bool
    iterations: int
    note: str
    fit: object


def sweep_critical_speed(
    profile: SpeedProfile,
    time_s,
    speed_hz,
    amplitude,
    block_revs: float,
    *,
    max_iter: int = 16,
) -> SweepCriticalSpeed:
    """Critical speed of a sweep's 1× track, corrected for the sweep rate with a single-mode model.

    Parameters
    ----------
    profile : SpeedProfile
        The sweep's speed profile.
    time_s, speed_hz, amplitude : array_like
        The 1× track: block centre times (s), speeds (Hz), amplitudes (signal unit).
    block_revs : float
        Revolutions per block of the track.
    max_iter : int
        Fixed-point iterations of the correction.

    Returns
    -------
    SweepCriticalSpeed

    Raises
    ------
    DspError
        As :func:`mvtest.dsp.campaign.critical_speed_from_fit` (no peak inside the track …).

    Notes
    -----
    A mode crossed at a finite rate has no time to reach its steady amplitude: the tracked peak
    is lower and comes late (below the steady-state critical speed in a coast-down, above it
    in a run-up) — the classic passage-through-resonance result (F. M. Lewis 1932; ISO 7626-2
    on swept-sine rates), governed by γ = |dΩ/dt| / (ζ ωn)². The correction is model based:
    the single-mode fit of the measured track gives ``(C, fn, ζ)``; the same sweep is
    simulated for a mode (:func:`imbalance_sweep_track`, exact convolution) and the simulated
    track fitted the same way; ``fn``, ``ζ``, ``C`` are updated until the simulated fit
    reproduces the measured one (``fn += fn_meas − fn_sim``, ``ζ *= ζ_meas/ζ_sim``,
    ``C *= C_meas/C_sim``). The corrected critical speed is that mode's steady-state peak,
    ``fn r*(ζ)``. Its 1σ: the measured fit's, the last iteration's residual and
    :data:`CORRECTION_MODEL_FRACTION` of the shift (the single-mode model's error), in
    quadrature.
    """
    from mvtest.dsp.campaign import METHOD_SDOF_FIT, _peak_ratio, critical_speed_from_fit

    tc = np.asarray(time_s, dtype=float)
    sp = np.asarray(speed_hz, dtype=float)
    amp = np.asarray(amplitude, dtype=float)
    meas = critical_speed_from_fit(sp, amp)
    nan = math.nan
    k = int(np.argmin(np.abs(profile.speed_hz - meas.speed)))
    lo, hi = max(k - 8, 0), min(k + 9, profile.speed_hz.size)
    tk = profile.time_s[lo:hi]
    rate = float(np.polyfit(tk - tk.mean(), profile.speed_hz[lo:hi], 1)[0])
    if meas.method != METHOD_SDOF_FIT:
        return SweepCriticalSpeed(
            meas.speed, nan, meas.speed, nan, nan, nan, nan, nan, nan, rate, nan, False, 0,
            f"no correction: {meas.note}", meas,
        )  # fmt: skip
    c, fn, z = meas.coefficient, meas.natural_speed, meas.damping_ratio
    converged, iterations, resid = False, 0, nan
    last = fn * _peak_ratio(z)
    note = ""
    for it in range(1, max_iter + 1):
        iterations = it
        sim = imbalance_sweep_track(profile, tc, block_revs, c, fn, z)
        try:
            f = critical_speed_from_fit(sp, sim)
        except DspError as exc:
            note = f"simulated sweep has no peak ({exc})"
            break
        if f.method != METHOD_SDOF_FIT:
            note = f"simulated sweep could not be fitted ({f.note})"
            break
        resid = abs(f.speed - meas.speed)
        dfn, rz = meas.natural_speed - f.natural_speed, meas.damping_ratio / f.damping_ratio
        fn, z, c = fn + dfn, z * rz, c * meas.coefficient / f.coefficient
        now = fn * _peak_ratio(z)
        # converged: the corrected peak moves by < 2e-5 of itself (0.06 rpm at 3000 rpm)
        if abs(now - last) < 2e-5 * now and abs(dfn) < 1e-4 * fn:
            converged = True
            break
        last = now
    # γ of the corrected mode (the measured fit's ζ is widened by the sweep itself)
    gamma = abs(rate) / (_TWO_PI * (z * fn) ** 2)
    rp = _peak_ratio(z)
    corrected = fn * rp
    shift = meas.speed - corrected
    steady = float(
        np.max(np.abs(c * corrected**2 * (1 + 2j * z * rp) / (1 - rp * rp + 2j * z * rp)))
    )
    ratio = meas.amplitude / steady if steady > 0 else nan
    sigma = math.sqrt(
        meas.speed_sigma**2
        + (resid if math.isfinite(resid) else 0.0) ** 2
        + (CORRECTION_MODEL_FRACTION * shift) ** 2
    )
    reasons = [note] if note else []
    if not converged and not note:
        reasons.append(f"correction did not converge in {max_iter} iterations")
    if gamma > SWEEP_RATE_LIMIT:
        reasons.append(
            f"sweep too fast for a reliable correction: rate parameter {gamma:.3g} > "
            f"{SWEEP_RATE_LIMIT:g}"
        )
    return SweepCriticalSpeed(
        corrected, sigma, meas.speed, meas.speed_sigma, shift, ratio, fn, z, c, rate, gamma,
        not reasons, iterations, "; ".join(reasons), meas,
    )  # fmt: skip
