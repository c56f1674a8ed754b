"""Spectra: one-sided Welch PSD, window-corrected amplitude spectrum, rms, band and cumulative rms.

Conventions (they are also the README text of the spectra):

* **One-sided.** Frequencies run from 0 to fs/2 (``nperseg // 2 + 1`` bins, spacing
  ``df = fs / nperseg``); every bin except DC and (for even ``nperseg``) Nyquist carries the
  power of its positive and negative frequency.
* **PSD** (``kind="psd"``, unit²/Hz): mean over segments of ``2 |FFT(w·x_seg)|² / (fs Σw²)``,
  exactly :func:`scipy.signal.welch` with ``scaling="density"``. Parseval: ``Σ PSD · df`` equals
  the window-weighted mean square of the detrended segments — the signal's variance for a
  stationary signal, exactly for one rectangular segment.
* **Amplitude** (``kind="amplitude"``, unit, peak): ``sqrt(2 · |FFT(w·x)|² / (Σw)²)``, power
  averaged over segments, DC and Nyquist not doubled. A sine of amplitude A exactly on a bin reads
  A with any window; off-bin it reads low by the window's scalloping loss (Hann up to 15 %,
  flat-top about 0.1 %), which is why :func:`amplitude_spectrum` defaults to ``"flattop"``. For a
  line's amplitude at its exact frequency use :func:`mvtest.dsp.harmonics.harmonic_amplitudes`.
* **ASD** (``kind="asd"``, unit/Hz^0.5) is √PSD.
* **Cumulative rms** (``kind="rms"``, unit): ``sqrt(Σ_{j≤k} PSD_j · df)``; its last value is the
  whole-band rms.
* **ENBW** (``enbw_hz``) = ``fs Σw² / (Σw)²``: the bandwidth of the ideal filter that passes the
  same white-noise power as the window. It links the two scalings: ``PSD = (A²/2) / ENBW`` for a
  line. Hann: 1.5 bins; flat-top: 3.77 bins; rectangular: 1 bin.
* **Windows** are periodic (DFT-even) as in :func:`scipy.signal.get_window`; the default overlap
  is 50 %; each segment has its mean removed (``detrend="constant"``) unless told otherwise;
  trailing samples that do not fill a segment are dropped (as scipy does).
* **Band rms** integrates the PSD over [lo, hi] with each bin taken as covering
  [f − df/2, f + df/2] (clipped to [0, fs/2]) and partly covered edge bins weighted by the covered
  fraction, so adjacent bands add in quadrature to the whole-band rms.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from mvtest.dsp._common import DspError, as_signal, asd_unit, check_fs, density_unit
from mvtest.dsp._numeric import detrend_linear, get_window

#: The kinds of spectrum a :class:`Spectrum` can hold.
SPECTRUM_KINDS = ("psd", "asd", "amplitude", "rms")

_DETRENDS = ("constant", "linear", "none")


def _freeze(a: Any) -> np.ndarray:
    arr = np.array(a, dtype=float, copy=True)
    arr.setflags(write=False)
    return arr


def _window_name(window: Any) -> str:
    if isinstance(window, str):
        return window
    if isinstance(window, tuple):
        return "(" + ", ".join(str(w) for w in window) + ")"
    return "custom"


def _unit_for(kind: str, signal_unit: str) -> str:
    if kind == "psd":
        return density_unit(signal_unit)
    if kind == "asd":
        return asd_unit(signal_unit)
    return signal_unit


@dataclass(frozen=True)
class Spectrum:
    """A one-sided spectrum that says what it is.

    Parameters
    ----------
    frequency_hz : numpy.ndarray
        Bin frequencies (Hz), shape (nfreq,), increasing from 0.
    values : numpy.ndarray
        Shape (nfreq,) or (channels, nfreq); meaning given by ``kind``.
    kind : {"psd", "asd", "amplitude", "rms"}
        ``psd``: power spectral density (unit²/Hz); ``asd``: its square root (unit/Hz^0.5);
        ``amplitude``: window-corrected peak amplitude (unit); ``rms``: cumulative rms from 0 Hz to
        each bin (unit).
    unit : str
        Unit of ``values`` (e.g. ``"N^2/Hz"``), derived from ``signal_unit`` by the constructors.
    window : str
        Window used (scipy name).
    nperseg, noverlap : int
        Segment length and overlap (samples).
    fs_hz : float
        Sample rate of the signal (Hz).
    enbw_hz : float
        Equivalent noise bandwidth of the window (Hz), ``fs Σw² / (Σw)²``.
    signal_unit : str
        Unit of the time signal (``"N"``, ``"N·m"``, ``"m/s^2"``).
    n_segments : int
        Number of segments averaged.
    detrend : str
        ``"constant"``, ``"linear"`` or ``"none"``.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(4096) / 1024.0
    >>> s = welch_psd(np.cos(2 * np.pi * 64.0 * t), 1024.0, nperseg=1024)
    >>> s.kind, s.unit, s.resolution_hz
    ('psd', 'N^2/Hz', 1.0)
    >>> round(float(rms(s)), 6)  # a unit cosine: rms 1/sqrt(2)
    0.707107
    """

    frequency_hz: np.ndarray
    values: np.ndarray
    kind: str
    unit: str
    window: str
    nperseg: int
    noverlap: int
    fs_hz: float
    enbw_hz: float
    signal_unit: str = ""
    n_segments: int = 1
    detrend: str = "constant"

    def __post_init__(self) -> None:
        if self.kind not in SPECTRUM_KINDS:
            raise DspError(
                f"spectrum kind must be one of {', '.join(SPECTRUM_KINDS)}; got {self.kind!r}"
            )
        freq = _freeze(self.frequency_hz)
        vals = _freeze(self.values)
        if freq.ndim != 1 or freq.size < 2:
            raise DspError(f"frequency_hz must be 1-D with at least 2 bins, got shape {freq.shape}")
        if np.any(np.diff(freq) <= 0):
            raise DspError("frequency_hz must be strictly increasing")
        if vals.ndim not in (1, 2) or vals.shape[-1] != freq.size:
            raise DspError(
                f"values must have shape (nfreq,) or (channels, nfreq) with nfreq={freq.size}, "
                f"got {vals.shape}"
            )
        if int(self.nperseg) < 1 or not 0 <= int(self.noverlap) < int(self.nperseg):
            raise DspError(
                f"need nperseg >= 1 and 0 <= noverlap < nperseg, got {self.nperseg}, "
                f"{self.noverlap}"
            )
        if self.detrend not in _DETRENDS:
            raise DspError(f"detrend must be one of {', '.join(_DETRENDS)}; got {self.detrend!r}")
        check_fs(self.fs_hz)
        object.__setattr__(self, "frequency_hz", freq)
        object.__setattr__(self, "values", vals)
        object.__setattr__(self, "nperseg", int(self.nperseg))
        object.__setattr__(self, "noverlap", int(self.noverlap))
        object.__setattr__(self, "fs_hz", float(self.fs_hz))
        object.__setattr__(self, "enbw_hz", float(self.enbw_hz))

    @property
    def resolution_hz(self) -> float:
        """Bin spacing ``fs / nperseg`` (Hz)."""
        return self.fs_hz / self.nperseg

    @property
    def duration_s(self) -> float:
        """Length of one segment (s)."""
        return self.nperseg / self.fs_hz

    def _replace(self, values: np.ndarray, kind: str) -> Spectrum:
        return Spectrum(
            self.frequency_hz,
            values,
            kind,
            _unit_for(kind, self.signal_unit),
            self.window,
            self.nperseg,
            self.noverlap,
            self.fs_hz,
            self.enbw_hz,
            self.signal_unit,
            self.n_segments,
            self.detrend,
        )

    def _edge_mask(self) -> np.ndarray:
        """True at bins that hold one frequency only (DC and, for even nperseg, Nyquist)."""
        mask = np.zeros(self.frequency_hz.size, dtype=bool)
        mask[0] = True
        if self.nperseg % 2 == 0 and math.isclose(self.frequency_hz[-1], self.fs_hz / 2):
            mask[-1] = True
        return mask

    def psd(self) -> Spectrum:
        """The same spectrum as a PSD (unit²/Hz); exact inverse of the other kinds' scaling."""
        v = self.values
        if self.kind == "psd":
            return self
        if self.kind == "asd":
            return self._replace(v**2, "psd")
        if self.kind == "amplitude":
            power = np.where(self._edge_mask(), v**2, v**2 / 2.0)
            return self._replace(power / self.enbw_hz, "psd")
        # cumulative rms: difference of the cumulative power
        cum = v**2
        power = np.diff(cum, axis=-1, prepend=0.0)
        return self._replace(power / self.resolution_hz, "psd")

    def asd(self) -> Spectrum:
        """The same spectrum as an amplitude spectral density (unit/Hz^0.5)."""
        return self._replace(np.sqrt(self.psd().values), "asd")

    def amplitude(self) -> Spectrum:
        """The same spectrum as a window-corrected peak-amplitude spectrum (unit)."""
        if self.kind == "amplitude":
            return self
        power = self.psd().values * self.enbw_hz
        return self._replace(np.sqrt(np.where(self._edge_mask(), power, 2.0 * power)), "amplitude")


def default_nperseg(n: int, fs_hz: float) -> int:
    """Default segment length: the power of two at or above ``fs_hz`` (0.5–1 Hz bins), at most n."""
    target = 1 << max(0, math.ceil(math.log2(max(fs_hz, 1.0))))
    return int(min(n, target))


def _segment_params(
    n: int | None, fs: float, nperseg: int | None, overlap: float
) -> tuple[int, int]:
    if nperseg is None:
        if n is None:
            raise DspError("nperseg must be given for a streaming spectrum")
        nperseg = default_nperseg(n, fs)
    if isinstance(nperseg, bool) or int(nperseg) != nperseg or int(nperseg) < 2:
        raise DspError(f"nperseg must be an integer >= 2, got {nperseg!r}")
    nperseg = int(nperseg)
    if n is not None and nperseg > n:
        raise DspError(f"nperseg={nperseg} is longer than the record ({n} samples)")
    if not 0.0 <= float(overlap) < 1.0:
        raise DspError(f"overlap must be a fraction in [0, 1), got {overlap!r}")
    noverlap = int(nperseg * float(overlap))
    return nperseg, noverlap


def _window_array(window: Any, nperseg: int) -> np.ndarray:
    try:
        w = get_window(window, nperseg) if not isinstance(window, np.ndarray) else window
    except (ValueError, TypeError) as exc:
        raise DspError(f"unknown window {window!r}: {exc}") from None
    w = np.asarray(w, dtype=float)
    if w.shape != (nperseg,):
        raise DspError(f"window array must have nperseg={nperseg} samples, got shape {w.shape}")
    return w


def _detrend_arg(detrend: str | None | bool) -> tuple[str, Any]:
    if detrend in (None, False, "none"):
        return "none", False
    if detrend in ("constant", "linear"):
        return str(detrend), detrend
    raise DspError(f"detrend must be 'constant', 'linear' or 'none'; got {detrend!r}")


def enbw_hz(window: Any, nperseg: int, fs_hz: float) -> float:
    """Equivalent noise bandwidth ``fs Σw² / (Σw)²`` (Hz) of a window of ``nperseg`` samples."""
    w = _window_array(window, nperseg)
    return float(check_fs(fs_hz) * np.sum(w**2) / np.sum(w) ** 2)


def _welch(x, fs_hz, unit, nperseg, window, overlap, detrend) -> Spectrum:
    # one pass of the streaming accumulator: the same numbers as scipy.signal.welch (tested to
    # 1e-10) in blocks of segments, so the temporary memory stays bounded for long records
    fs = check_fs(fs_hz)
    arr = as_signal(x)
    nperseg, _ = _segment_params(arr.shape[-1], fs, nperseg, overlap)
    acc = StreamingWelch(
        fs, nperseg=nperseg, unit=unit, window=window, overlap=overlap, detrend=detrend
    )
    acc.update(arr)
    return acc.result()


def welch_psd(
    x,
    fs_hz: float,
    *,
    unit: str = "N",
    nperseg: int | None = None,
    window: Any = "hann",
    overlap: float = 0.5,
    detrend: str | None = "constant",
) -> Spectrum:
    """One-sided Welch power spectral density.

    Parameters
    ----------
    x : array_like
        Signal, shape (n,) or (channels, n), in ``unit``.
    fs_hz : float
        Sample rate (Hz).
    unit : str
        Unit of the signal (``"N"``, ``"N·m"``, ``"m/s^2"``); the PSD is in unit²/Hz.
    nperseg : int, optional
        Segment length (samples). Default :func:`default_nperseg`: the power of two at or above
        ``fs_hz`` (bins of 0.5–1 Hz), capped at the record length.
    window : str or tuple
        Any :func:`scipy.signal.get_window` window (periodic). Default Hann.
    overlap : float
        Fraction of a segment shared with the next, in [0, 1). Default 0.5.
    detrend : {"constant", "linear", "none"}
        What is removed from each segment before the FFT.

    Returns
    -------
    Spectrum
        ``kind="psd"``, values in unit²/Hz with shape (nfreq,) or (channels, nfreq).

    Notes
    -----
    ``PSD_k = c_k · mean_seg |Σ_n w_n x_n e^{-2πikn/N}|² / (fs Σ w_n²)``, ``c_k = 2`` except at DC
    and Nyquist (Welch 1967; equal to :func:`scipy.signal.welch` to rounding, computed in blocks of
    segments so that temporary memory stays bounded). ``Σ_k PSD_k · fs/N`` is the
    window-weighted mean square of the detrended segments (Parseval).
    """
    return _welch(x, fs_hz, unit, nperseg, window, overlap, detrend)


def amplitude_spectrum(
    x,
    fs_hz: float,
    *,
    unit: str = "N",
    nperseg: int | None = None,
    window: Any = "flattop",
    overlap: float = 0.5,
    detrend: str | None = "constant",
) -> Spectrum:
    """Window-corrected peak-amplitude spectrum (a sine of amplitude A shows a peak A).

    Parameters are those of :func:`welch_psd`; the default window is ``"flattop"`` because its
    scalloping loss is at most about 0.11 %, so an off-bin sine still reads its amplitude. With
    ``"hann"`` the peak of an off-bin sine reads low by up to 15 % (1.42 dB).

    Returns
    -------
    Spectrum
        ``kind="amplitude"``, values in ``unit`` (peak): ``sqrt(2 · mean_seg |FFT(w·x)|²) / Σw``,
        DC and Nyquist not doubled (power averaging over segments).
    """
    return _welch(x, fs_hz, unit, nperseg, window, overlap, detrend).amplitude()


def _as_psd(spectrum: Spectrum) -> Spectrum:
    if not isinstance(spectrum, Spectrum):
        raise DspError(f"expected a Spectrum, got {type(spectrum).__name__}")
    return spectrum.psd()


def rms(spectrum: Spectrum):
    """Whole-band rms (signal unit) of a spectrum of any kind: ``sqrt(Σ PSD · df)``.

    Returns a float for a single channel, an array (channels,) otherwise.
    """
    p = _as_psd(spectrum)
    out = np.sqrt(np.sum(p.values, axis=-1) * p.resolution_hz)
    return float(out) if out.ndim == 0 else out


def _band_weights(p: Spectrum, lo: float, hi: float) -> np.ndarray:
    f, df = p.frequency_hz, p.resolution_hz
    nyq = p.fs_hz / 2.0
    b_lo = np.clip(f - df / 2.0, 0.0, nyq)
    b_hi = np.clip(f + df / 2.0, 0.0, nyq)
    covered = np.clip(np.minimum(b_hi, hi) - np.maximum(b_lo, lo), 0.0, None)
    return covered / (b_hi - b_lo)


def _check_band(name: str, band, nyq: float) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in band)
    except (TypeError, ValueError):
        raise DspError(f"band {name!r} must be (lo_hz, hi_hz), got {band!r}") from None
    if not (0.0 <= lo < hi):
        raise DspError(f"band {name!r} needs 0 <= lo < hi, got {lo:g}–{hi:g} Hz")
    if hi > nyq * (1 + 1e-12):
        raise DspError(
            f"band {name!r} {lo:g}–{hi:g} Hz extends above the Nyquist frequency {nyq:g} Hz"
        )
    return lo, hi


def band_rms(spectrum: Spectrum, bands):
    """Rms (signal unit) of a spectrum over one band or over named bands.

    Parameters
    ----------
    spectrum : Spectrum
        Any kind; converted to PSD exactly.
    bands : (float, float) or Mapping[str, (float, float)]
        One band ``(lo_hz, hi_hz)`` or named bands ``{"hf": (100.0, 700.0), ...}``.

    Returns
    -------
    float or numpy.ndarray or dict
        The band rms (per channel for 2-D spectra); a dict name → rms for named bands.

    Notes
    -----
    ``sqrt(Σ_k w_k PSD_k df)`` with ``w_k`` the fraction of bin k's interval
    [f_k − df/2, f_k + df/2] ∩ [0, fs/2] inside the band, so the band [0, fs/2] gives :func:`rms`
    exactly and adjacent bands add in quadrature.
    """
    p = _as_psd(spectrum)
    nyq = p.fs_hz / 2.0

    def one(name: str, band) -> Any:
        lo, hi = _check_band(name, band, nyq)
        w = _band_weights(p, lo, hi)
        out = np.sqrt(np.sum(p.values * w, axis=-1) * p.resolution_hz)
        return float(out) if out.ndim == 0 else out

    if isinstance(bands, Mapping):
        return {str(k): one(str(k), v) for k, v in bands.items()}
    return one("band", bands)


def cumulative_rms(spectrum: Spectrum) -> Spectrum:
    """Cumulative rms against frequency (Fig. 17): ``sqrt(Σ_{j≤k} PSD_j df)`` (signal unit).

    The value at bin k includes the whole of bins 0…k; the last value is :func:`rms`.
    """
    p = _as_psd(spectrum)
    cum = np.sqrt(np.cumsum(p.values, axis=-1) * p.resolution_hz)
    return p._replace(cum, "rms")


class WelchWorkspace:
    """Scratch memory for :class:`StreamingWelch` updates, reusable by several accumulators.

    Three flat buffers, grown to the largest size asked for and kept, so successive blocks and
    updates write into the same memory instead of fresh arrays: the power of one block of
    segments, and the detrended, windowed segments and their spectra of one cache-sized part
    of it. Accumulators that are updated one after the other (never concurrently, e.g. from
    one thread) can share one workspace: the memory kept is then that of the largest block of
    any of them, not their sum.
    """

    def __init__(self) -> None:
        self.release()

    def _buffer(self, name: str, n: int, dtype: type = float) -> np.ndarray:
        """The flat buffer ``name``, at least ``n`` elements (grown, never shrunk)."""
        buf = self._bufs.get(name)
        if buf is None or buf.size < n:
            buf = self._bufs[name] = np.empty(n, dtype=dtype)
        return buf

    def take(self, n_power: int, n_seg: int, n_spec: int) -> tuple[np.ndarray, ...]:
        """Flat buffers: float of ``n_power`` and ``n_seg``, complex of ``n_spec`` elements."""
        return (
            self._buffer("power", n_power),
            self._buffer("seg", n_seg),
            self._buffer("spec", n_spec, complex),
        )

    def scratch(self, n_float: int, n_complex: int) -> tuple[np.ndarray, np.ndarray]:
        """Two more flat buffers (float, complex) for combining spectra (``mix``)."""
        return self._buffer("f", n_float), self._buffer("c", n_complex, complex)

    def release(self) -> None:
        """Drop the buffers (they are rebuilt if an accumulator is updated again)."""
        self._bufs: dict[str, np.ndarray] = {}


class StreamingWelch:
    """Welch PSD accumulated over successive chunks, equal to :func:`welch_psd` on the whole record.

    Segments straddling chunk boundaries are handled with a carry-over buffer shorter than one
    segment, and the accumulator is one spectrum per channel, so memory does not grow with the
    record length.

    Parameters
    ----------
    fs_hz : float
        Sample rate (Hz).
    nperseg : int
        Segment length (samples); must be given (the record length is unknown).
    unit, window, overlap, detrend
        As in :func:`welch_psd`.
    workspace : WelchWorkspace, optional
        Scratch memory to use (shared with other accumulators updated in turn); default a
        private one.
    mix : array_like, optional
        Real matrix (outputs, channels): the spectra are those of the rows of ``mix @ chunk``
        (linear combinations of the channels, e.g. loads from accelerations), computed from
        the channels' transforms — one FFT per channel, not per output. A row that is one
        channel with weight 1 gives exactly that channel's spectrum; another row equals the
        spectrum of the combined signal to rounding (the FFT is linear). Chunks are then
        (channels, m) and the result has one row per output.

    Examples
    --------
    >>> import numpy as np
    >>> x = np.random.default_rng(0).normal(size=(2, 10_000))
    >>> acc = StreamingWelch(1000.0, nperseg=512)
    >>> for start in range(0, 10_000, 3_000):
    ...     acc.update(x[:, start:start + 3_000])
    >>> bool(np.allclose(acc.result().values, welch_psd(x, 1000.0, nperseg=512).values, rtol=1e-10))
    True
    """

    #: Samples of the segments summed per block: bounds the memory of one update.
    _BLOCK_SAMPLES = 1 << 21
    #: Samples of the segments transformed in one go within a block (about 1 MiB: in cache).
    _PART_SAMPLES = 1 << 17

    def __init__(
        self,
        fs_hz: float,
        *,
        nperseg: int,
        unit: str = "N",
        window: Any = "hann",
        overlap: float = 0.5,
        detrend: str | None = "constant",
        workspace: WelchWorkspace | None = None,
        mix=None,
    ) -> None:
        self.fs_hz = check_fs(fs_hz)
        self.nperseg, self.noverlap = _segment_params(None, self.fs_hz, nperseg, overlap)
        self.step = self.nperseg - self.noverlap
        self.unit = unit
        self.window_name = _window_name(window)
        self._w = _window_array(window, self.nperseg)
        self.detrend, _ = _detrend_arg(detrend)
        self._buffer: np.ndarray | None = None
        self._acc: np.ndarray | None = None
        self._one_d: bool | None = None
        self.n_segments = 0
        self.n_samples = 0
        self._work = WelchWorkspace() if workspace is None else workspace
        self._mix: list[list[tuple[int, float]]] | None = None
        self._mix_shape: tuple[int, int] | None = None
        if mix is not None:
            mat = np.asarray(mix, dtype=float)
            if mat.ndim != 2 or mat.size == 0 or not np.all(np.isfinite(mat)):
                raise DspError(f"mix must be a finite (outputs, channels) matrix, got {mat!r}")
            # each output: its (channel, weight) terms; an all-zero row keeps one zero term
            self._mix = [
                [(int(j), float(row[j])) for j in np.flatnonzero(row)] or [(0, 0.0)] for row in mat
            ]
            self._mix_shape = (int(mat.shape[0]), int(mat.shape[1]))

    def update(self, chunk) -> None:
        """Add the next chunk, shape (m,) or (channels, m), contiguous with the previous one."""
        if np.size(chunk) == 0:
            return
        arr = as_signal(chunk, "chunk")
        one_d = arr.ndim == 1
        arr2 = np.atleast_2d(arr)
        if self._mix_shape is not None and (one_d or arr2.shape[0] != self._mix_shape[1]):
            raise DspError(
                f"chunk has shape {arr.shape}; the mix needs ({self._mix_shape[1]}, m) chunks"
            )
        if self._one_d is None:
            self._one_d = one_d
            self._buffer = np.empty((arr2.shape[0], 0))
            out_rows = arr2.shape[0] if self._mix_shape is None else self._mix_shape[0]
            self._acc = np.zeros((out_rows, self.nperseg // 2 + 1))
        elif one_d != self._one_d or arr2.shape[0] != self._buffer.shape[0]:
            raise DspError(
                f"chunk has shape {arr.shape}, but earlier chunks had "
                f"{'1-D' if self._one_d else f'{self._buffer.shape[0]} channels'}"
            )
        self.n_samples += arr2.shape[1]
        data = np.concatenate([self._buffer, arr2], axis=1) if self._buffer.size else arr2
        n = data.shape[1]
        if n < self.nperseg:
            self._buffer = data.copy()
            return
        nseg = (n - self.nperseg) // self.step + 1
        rows = data.shape[0]
        per_block = max(1, self._BLOCK_SAMPLES // (self.nperseg * rows))
        # the segments as a read-only strided view (sliding_window_view[:, ::step] without its
        # checks, which cost more than a short record's FFTs)
        views = np.lib.stride_tricks.as_strided(
            data,
            shape=(rows, nseg, self.nperseg),
            strides=(data.strides[0], data.strides[1] * self.step, data.strides[1]),
            writeable=False,
        )
        nb = self.nperseg // 2 + 1
        # a part: the segments transformed in one go, small enough to stay in cache from the
        # detrend to the power (the whole block when it is that small: short records)
        part = max(1, self._PART_SAMPLES // self.nperseg)
        for s0 in range(0, nseg, per_block):
            seg = views[:, s0 : min(nseg, s0 + per_block)]
            m = seg.shape[1]
            if self._mix is not None:
                self._acc += np.sum(self._mixed_power(seg, part), axis=1)
                continue
            pbuf, sbuf, cbuf = self._work.take(
                rows * m * nb, min(rows * m, part) * self.nperseg, min(rows * m, part) * nb
            )
            power = pbuf[: rows * m * nb].reshape(rows, m, nb)
            if rows * m <= part:
                self._power_into(seg, power, sbuf, cbuf)
            else:
                for r in range(rows):
                    for j0 in range(0, m, part):
                        j1 = min(m, j0 + part)
                        self._power_into(seg[r, j0:j1], power[r, j0:j1], sbuf, cbuf)
            # the sum over the block's segments as before parts existed: the same floats
            self._acc += np.sum(power, axis=1)
        self.n_segments += nseg
        self._buffer = data[:, nseg * self.step :].copy()

    def _mixed_power(self, seg: np.ndarray, part: int) -> np.ndarray:
        """Power of the mixed outputs of a block ``seg`` (channels, m, nperseg): (outputs, m, nb).

        Parts of whole segments across all channels: the channels' spectra, then each output
        as ``re² + im²`` of its channel (weight 1) or of the weighted sum of its channels.
        """
        nb = self.nperseg // 2 + 1
        rows, m = seg.shape[0], seg.shape[1]
        outs = self._mix_shape[0]
        k = max(1, part // rows)  # segments per part
        kk = min(m, k)
        pbuf, sbuf, cbuf = self._work.take(outs * m * nb, rows * kk * self.nperseg, rows * kk * nb)
        fbuf, ybuf = self._work.scratch(kk * nb, 2 * kk * nb)
        power = pbuf[: outs * m * nb].reshape(outs, m, nb)
        for j0 in range(0, m, k):
            j1 = min(m, j0 + k)
            size = rows * (j1 - j0)
            out = sbuf[: size * self.nperseg].reshape(rows, j1 - j0, self.nperseg)
            spec = self._spectra_into(seg[:, j0:j1], out, cbuf)
            tmp = fbuf[: (j1 - j0) * nb].reshape(j1 - j0, nb)
            y = ybuf[: (j1 - j0) * nb].reshape(j1 - j0, nb)
            y2 = ybuf[(j1 - j0) * nb : 2 * (j1 - j0) * nb].reshape(j1 - j0, nb)
            for q, terms in enumerate(self._mix):
                if len(terms) == 1 and terms[0][1] == 1.0:
                    src = spec[terms[0][0]]
                else:
                    np.multiply(spec[terms[0][0]], terms[0][1], out=y)
                    for j, c in terms[1:]:
                        np.multiply(spec[j], c, out=y2)
                        y += y2
                    src = y
                pq = power[q, j0:j1]
                np.square(src.real, out=pq)
                np.square(src.imag, out=tmp)
                pq += tmp
        return power

    def _spectra_into(self, seg: np.ndarray, out: np.ndarray, cbuf: np.ndarray) -> np.ndarray:
        """``rfft(w · detrend(seg))`` of segments ``seg`` (..., nperseg), windowed in ``out``."""
        nb = self.nperseg // 2 + 1
        shape = seg.shape[:-1]
        if self.detrend == "constant":
            np.subtract(seg, seg.mean(axis=-1, keepdims=True), out=out)
            out *= self._w
        elif self.detrend == "linear":
            np.multiply(detrend_linear(seg), self._w, out=out)
        else:
            np.multiply(seg, self._w, out=out)
        return np.fft.rfft(out, axis=-1, out=cbuf[: math.prod(shape) * nb].reshape(*shape, nb))

    def _power_into(
        self, seg: np.ndarray, power: np.ndarray, sbuf: np.ndarray, cbuf: np.ndarray
    ) -> None:
        """``|rfft(w · detrend(seg))|²`` of segments ``seg`` (..., nperseg) into ``power``.

        The same floating-point operations as the plain expressions ``(x - mean) * w``, rfft,
        ``re² + im²``, written into the workspace's buffers (no fresh array, and its page
        faults, per step); each segment's result does not depend on how many are done at once.
        """
        shape = seg.shape[:-1]
        size = math.prod(shape)
        out = sbuf[: size * self.nperseg].reshape(*shape, self.nperseg)
        spec = self._spectra_into(seg, out, cbuf)
        sq = spec.view(np.float64)  # (re, im) pairs: squared in place
        np.square(sq, out=sq)
        np.add(sq[..., 0::2], sq[..., 1::2], out=power)

    def result(self, kind: str = "psd") -> Spectrum:
        """The spectrum of everything seen so far (``kind`` "psd", "asd", "amplitude" or "rms")."""
        if self.n_segments == 0:
            raise DspError(
                f"streaming Welch has seen {self.n_samples} samples, fewer than one segment "
                f"(nperseg={self.nperseg})"
            )
        scale = 1.0 / (self.fs_hz * np.sum(self._w**2))
        p = self._acc / self.n_segments * scale
        p[:, 1 : -1 if self.nperseg % 2 == 0 else None] *= 2.0
        f = np.fft.rfftfreq(self.nperseg, 1.0 / self.fs_hz)
        enbw = float(self.fs_hz * np.sum(self._w**2) / np.sum(self._w) ** 2)
        spec = Spectrum(
            f,
            p[0] if self._one_d else p,
            "psd",
            density_unit(self.unit),
            self.window_name,
            self.nperseg,
            self.noverlap,
            self.fs_hz,
            enbw,
            self.unit,
            self.n_segments,
            self.detrend,
        )
        if kind == "psd":
            return spec
        if kind == "asd":
            return spec.asd()
        if kind == "amplitude":
            return spec.amplitude()
        if kind == "rms":
            return cumulative_rms(spec)
        raise DspError(f"spectrum kind must be one of {', '.join(SPECTRUM_KINDS)}; got {kind!r}")
