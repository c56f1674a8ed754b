"""Checks on a run's data: errors stop the run, warnings are kept with it.

Errors (:class:`ValidationError`, one line naming the manifest, the run and the file): missing
channels, channels of different length, a time column that is not increasing or not uniform,
no sample rate or one that disagrees with the manifest by more than :data:`FS_TOLERANCE`,
NaN/Inf samples (count and first time), and a record too short for the campaign's
``min_resolution_hz``. Unknown units are caught by :mod:`mvtest.io.calibrate`.

Warnings (plain strings): channels in the file that the map does not use, clipping (samples
stuck at a channel's extreme), a spin peak far from the nominal speed and a sweep whose
tacho starts or ends far from its nominal speeds.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

from mvtest.dsp.harmonics import tacho_pulse_times, tacho_reference
from mvtest.dsp.spin import DEFAULT_SPIN_ORDERS, StreamingSpin
from mvtest.errors import ValidationError
from mvtest.io.calibrate import find_source
from mvtest.io.run import ChannelInfo, RawRecording, RunMeta
from mvtest.io.systems import REQUIRED_CHANNELS
from mvtest.units import hz_to_rpm

if TYPE_CHECKING:  # pragma: no cover
    from mvtest.io.manifest import ChannelSpec

#: Largest relative difference between the file's and the manifest's sample rate.
FS_TOLERANCE = 1e-3
#: Largest relative deviation of one time step from the mean step. 1 % admits times written
#: with 6 decimals at 10 kHz (±5e-7 s on a 1e-4 s step) yet catches one dropped sample (100 %).
TIME_STEP_TOLERANCE = 1e-2
#: Clipping: this fraction of samples at the channel's max (or min) ...
CLIP_FRACTION = 0.005
#: ... or this many consecutive samples there.
CLIP_RUN = 10
#: Samples per channel in one block of the chunked checks (the spin estimate's chunks): the
#: checks' temporaries stay a few MB whatever the record length.
CHECK_BLOCK = 1 << 15
#: Budget of the spin estimate's per-block FFT buffers (bytes).
SPIN_BLOCK_BYTES = 64 << 20


def _where(run_id: str, manifest: str, raw_name: str) -> str:
    return f"run {run_id} in {manifest} ({raw_name})"


def check_recording(
    raw: RawRecording,
    specs: Mapping[str, ChannelSpec],
    *,
    run_id: str,
    manifest: str,
    fs_expected_hz: float | None,
    system: str | None = None,
) -> tuple[float, list[str]]:
    """Check a raw recording against its channel map and the manifest's sample rate.

    Parameters
    ----------
    raw : RawRecording
        What the reader found.
    specs : Mapping[str, ChannelSpec]
        The system's channel map.
    run_id, manifest : str
        For messages.
    fs_expected_hz : float or None
        The manifest's ``fs_hz`` for this run, Hz.
    system : str, optional
        The run's measurement system: its loads' channels
        (:data:`mvtest.io.systems.REQUIRED_CHANNELS`, what reduce will read) must be in the
        file whatever the map says; other sensors are required unless marked ``optional``.

    Returns
    -------
    fs_hz : float
        The sample rate to use, Hz (the file's, else the time column's, else the manifest's).
    warnings : list of str
        Extra channels in the file.

    Raises
    ------
    ValidationError
        See the module docstring.
    """
    where = _where(run_id, manifest, raw.path.name)
    used: dict[str, str] = {}  # sensor name -> key in raw.channels
    missing = []
    needed = REQUIRED_CHANNELS.get(system, ()) if system is not None else ()
    for name in needed:
        if name not in specs:
            missing.append(f"{name} (not in the channel map; the {system} loads need it)")
    for name, spec in specs.items():
        key = find_source(raw, spec.source)
        if key is None:
            if not spec.optional or name in needed:
                missing.append(f"{name} (source {spec.source!r})")
        else:
            used[name] = key
    if missing:
        raise ValidationError(
            f"{where}: missing channel{'s' if len(missing) > 1 else ''} {', '.join(missing)}; "
            f"the file has {', '.join(raw.channels) or 'no channels'}"
        )
    warnings: list[str] = []
    extra = [k for k in raw.channels if k not in used.values()]
    if extra:
        warnings.append(
            f"channels in the file not in the channel map (ignored): {', '.join(extra)}"
        )

    lengths = {name: len(raw.channels[key]) for name, key in used.items()}
    if raw.time_s is not None:
        lengths["time"] = len(raw.time_s)
    if len(set(lengths.values())) > 1:
        desc = ", ".join(f"{k} {v}" for k, v in lengths.items())
        raise ValidationError(f"{where}: channels differ in length (samples: {desc})")
    n = next(iter(lengths.values()))
    if n < 2:
        raise ValidationError(f"{where}: only {n} sample(s) per channel")

    fs_time = None
    if raw.time_s is not None:
        t = np.asarray(raw.time_s, dtype=np.float64)
        if not np.all(np.isfinite(t)):
            i = int(np.flatnonzero(~np.isfinite(t))[0])
            raise ValidationError(f"{where}: time column has a non-finite value at sample {i}")
        dt = np.diff(t)
        bad = np.flatnonzero(dt <= 0)
        if bad.size:
            i = int(bad[0]) + 1
            raise ValidationError(
                f"{where}: time column is not increasing at sample {i} "
                f"(t = {t[i - 1]:.6g} s then {t[i]:.6g} s)"
            )
        step = (t[-1] - t[0]) / (n - 1)
        dev = np.abs(dt - step)
        j = int(np.argmax(dev))
        if dev[j] > TIME_STEP_TOLERANCE * step:
            raise ValidationError(
                f"{where}: time column is not uniform: step {dt[j]:.6g} s at t = {t[j]:.6g} s "
                f"vs mean step {step:.6g} s"
            )
        fs_time = 1.0 / step

    fs = raw.fs_hz
    if fs is not None and fs_time is not None and abs(fs_time - fs) > FS_TOLERANCE * fs:
        raise ValidationError(
            f"{where}: the file declares {fs:g} Hz but its time column gives {fs_time:.6g} Hz"
        )
    if fs is None:
        fs = fs_time
    if fs is None:
        if fs_expected_hz is None:
            raise ValidationError(
                f"{where}: no sample rate: the file has no time column or "
                "rate, and the manifest gives no fs_hz"
            )
        fs = fs_expected_hz
    elif fs_expected_hz is not None and abs(fs - fs_expected_hz) > FS_TOLERANCE * fs_expected_hz:
        raise ValidationError(
            f"{where}: sample rate {fs:.6g} Hz differs from the manifest's fs_hz = "
            f"{fs_expected_hz:g} by {100 * abs(fs - fs_expected_hz) / fs_expected_hz:.2g} % "
            f"(tolerance {100 * FS_TOLERANCE:g} %)"
        )

    problems = []
    for name, key in used.items():
        x = np.asarray(raw.channels[key])
        if x.dtype.kind != "f":
            continue
        with np.errstate(over="ignore", invalid="ignore"):
            total = np.add.reduce(x, axis=None)
        if np.isfinite(total):
            # A sum is NaN or infinite whenever a sample is (one pass, no temporary); only a
            # sum that overflowed, or a bad channel, takes the sample-by-sample count below.
            continue
        for label, count, i in _nonfinite_counts(x):
            t0 = raw.time_s[i] - raw.time_s[0] if raw.time_s is not None else i / fs
            problems.append(f"channel {name} has {count} {label} samples from {t0:.2f} s")
    if problems:
        raise ValidationError(f"{where}: {'; '.join(problems)}")
    return float(fs), warnings


def _nonfinite_counts(x: np.ndarray) -> list[tuple[str, int, int]]:
    """``(label, count, first index)`` of the NaN and the infinite samples of ``x``, if any.

    Counted block by block (:data:`CHECK_BLOCK`): no full-size mask of a long record.
    """
    out = []
    for label, test in (("NaN", np.isnan), ("infinite", np.isinf)):
        count, first = 0, -1
        for a in range(0, x.size, CHECK_BLOCK):
            mask = test(x[a : a + CHECK_BLOCK])
            c = int(np.count_nonzero(mask))
            if c and first < 0:
                first = a + int(np.argmax(mask))
            count += c
        if count:
            out.append((label, count, first))
    return out


def check_duration(
    n_samples: int, fs_hz: float, *, min_resolution_hz: float | None, where: str
) -> None:
    """Error if a record is shorter than ``1 / min_resolution_hz`` s.

    Raises
    ------
    ValidationError
        The record is too short for the requested frequency resolution.
    """
    if min_resolution_hz is None:
        return
    duration = n_samples / fs_hz
    needed = 1.0 / min_resolution_hz
    if duration < needed * (1 - 1e-9):
        raise ValidationError(
            f"{where}: record is {duration:.3g} s long, too short for min_resolution_hz = "
            f"{min_resolution_hz:g} (needs at least {needed:.3g} s)"
        )


def _longest_run(idx: np.ndarray) -> int:
    """Longest stretch of consecutive values in the sorted sample indices ``idx``.

    From the indices (as many as the samples at the extreme), not from a mask: no temporary of
    the record's length.
    """
    if idx.size == 0:
        return 0
    edges = np.concatenate(([-1], np.flatnonzero(np.diff(idx) != 1), [idx.size - 1]))
    return int(np.diff(edges).max())


def clipping_warnings(data: np.ndarray, channels: Sequence[ChannelInfo]) -> list[str]:
    """Warn for channels stuck at their extreme: ≥ 0.5 % of samples or ≥ 10 in a row.

    Tacho channels are skipped: a once-per-revolution pulse sits at its extremes by design.
    """
    out = []
    for x, info in zip(data, channels, strict=True):
        if info.quantity == "tacho":
            continue
        n = x.size
        hi, lo = float(x.max()), float(x.min())
        if hi == lo:
            out.append(f"channel {info.name} is constant at {hi:g} {info.unit} (stuck sensor?)")
            continue
        for label, value in (("maximum", hi), ("minimum", lo)):
            idx = np.flatnonzero(x == value)
            count = int(idx.size)
            if count < 2:
                continue
            longest = _longest_run(idx) if count >= CLIP_RUN else 1
            if count >= CLIP_FRACTION * n or longest >= CLIP_RUN:
                out.append(
                    f"channel {info.name} may be clipped: {count} samples "
                    f"({100 * count / n:.2g} %, {longest} in a row) at its {label} "
                    f"{value:.6g} {info.unit}"
                )
    return out


def spin_warnings(
    data: np.ndarray,
    channels: Sequence[ChannelInfo],
    fs_hz: float,
    meta: RunMeta,
    *,
    tolerance: float,
    orders: Sequence[float] = DEFAULT_SPIN_ORDERS,
) -> list[str]:
    """Warn when the measured spin is further than ``tolerance`` from the nominal speed.

    The spin is measured as reduce measures it: from the tacho when the run has a usable one
    (:func:`mvtest.dsp.harmonics.tacho_reference`), else with the estimator of
    :func:`mvtest.dsp.spin.estimate_spin` (a harmonic comb over ``orders`` and a joint fit; fed
    in blocks, see :func:`_spin_in_blocks`) on every measured channel but the tacho — so a
    strong non-harmonic line near the nominal speed is no spin, and ingest and reduce do not
    contradict each other. The search band is wider than reduce's
    (``min(max(3 × tolerance, 0.25), 0.3)``), so that a speed outside the tolerance is found and
    reported rather than clamped to the band's edge.
    """
    if meta.kind != "spin" or meta.speed_rpm <= 0:
        return []
    nominal = meta.speed_hz
    search = min(max(3 * tolerance, 0.25), 0.3)  # < 1/3: the comb's octave guard
    if nominal * (1 + search) >= fs_hz / 2:
        return [
            f"cannot check the spin speed: {meta.speed_rpm:g} rpm is near or above the "
            f"Nyquist frequency ({fs_hz / 2:g} Hz)"
        ]
    rows = [i for i, c in enumerate(channels) if c.quantity != "tacho"]
    tacho = [i for i, c in enumerate(channels) if c.quantity == "tacho"]
    measured = None
    if tacho:
        try:
            measured = tacho_reference(data[tacho[0]], fs_hz).spin_hz
        except ValueError:  # dsp's DspError: no usable pulses; the spectrum decides
            measured = None
    if measured is None:
        if not rows:
            return []
        try:
            measured = _spin_in_blocks(data, rows, fs_hz, nominal, orders, search)
        except ValueError as exc:  # dsp's DspError: too short, no line above the floor …
            return [f"cannot check the spin speed: {exc}"]
    off = abs(measured - nominal) / nominal
    if off > tolerance:
        return [
            f"spin peak at {hz_to_rpm(measured):.0f} rpm ({measured:.3f} Hz) is "
            f"{100 * off:.1f} % from the nominal {meta.speed_rpm:g} rpm "
            f"(tolerance {100 * tolerance:g} %)"
        ]
    return []


def sweep_warnings(
    data: np.ndarray,
    channels: Sequence[ChannelInfo],
    fs_hz: float,
    meta: RunMeta,
    *,
    tolerance: float,
) -> list[str]:
    """Warn when a sweep's tacho does not start and end near its nominal speeds.

    A sweep's speed law need not be linear (a coast-down slows under friction), so only its
    ends are checked: the mean speed over the first and over the last (up to 10) pulse
    intervals, rpm, against the linear law between ``speed_start_rpm`` and ``speed_end_rpm``
    there, as a fraction of the larger of the two. Without a tacho nothing is checked here
    (reduce finds the profile from the vibration). The spin-speed check
    (:func:`spin_warnings`) does not apply to a sweep: there is no one speed to find.

    Parameters
    ----------
    data : numpy.ndarray
        (channels, samples) SI samples.
    channels : sequence of ChannelInfo
        One per row of ``data``.
    fs_hz : float
        Sample rate, Hz.
    meta : RunMeta
        The run's metadata (only a ``sweep`` is checked).
    tolerance : float
        Largest accepted deviation, fraction of the sweep's top speed.

    Returns
    -------
    list of str
        Warnings (empty when the ends agree or nothing can be checked).
    """
    if meta.kind != "sweep":
        return []
    tacho = [i for i, c in enumerate(channels) if c.quantity == "tacho"]
    if not tacho:
        return []
    try:
        times = tacho_pulse_times(data[tacho[0]], fs_hz)
    except ValueError as exc:  # dsp's DspError: a flat channel …
        return [f"cannot check the sweep's speeds from the tacho: {exc}"]
    if times.size < 3:
        return [
            f"cannot check the sweep's speeds: the tacho has {times.size} once-per-rev "
            "pulse(s), need at least 3"
        ]
    top = max(meta.speed_start_rpm, meta.speed_end_rpm)
    duration = data.shape[1] / fs_hz
    out = []
    # the mean speed over m revolutions at each end (a square tacho's edges are quantised to
    # a sample: one interval of 14 samples is off by up to 7 %, m of them by 7/m %); for a
    # linear law it is the speed at the middle of those revolutions' time span
    m = min(10, (times.size - 1) // 2)
    for label, k in (("start", 0), ("end", times.size - 1 - m)):
        measured = 60.0 * m / (times[k + m] - times[k])
        # nominal there: the linear law between the nominal ends
        mid = 0.5 * (times[k] + times[k + m])
        nominal = meta.speed_start_rpm + (meta.speed_end_rpm - meta.speed_start_rpm) * (
            mid / duration
        )
        if abs(measured - nominal) > tolerance * top:
            out.append(
                f"sweep tacho at the {label} reads {measured:.0f} rpm at {mid:.2f} s, "
                f"{100 * abs(measured - nominal) / top:.1f} % of {top:g} rpm from the "
                f"{nominal:.0f} rpm of the nominal {meta.speed_start_rpm:g} -> "
                f"{meta.speed_end_rpm:g} rpm sweep (tolerance {100 * tolerance:g} %)"
            )
    return out


def _spin_in_blocks(
    data: np.ndarray,
    rows: Sequence[int],
    fs_hz: float,
    nominal_hz: float,
    orders: Sequence[float],
    search: float,
) -> float:
    """:func:`~mvtest.dsp.spin.estimate_spin` of ``data[rows]``, fed block by block.

    :class:`~mvtest.dsp.spin.StreamingSpin` sums the same transform over contiguous blocks as
    over the whole record (one computation), but a block's temporaries are a few MB where the
    whole record's are ~10 × its size (complex FFT buffers per channel). A block costs one
    FFT of its length plus its longest contiguous band (``k`` grid points), so blocks are at
    least :data:`CHECK_BLOCK` samples and grow with the grid (the power of two ≥ k, measured
    the fastest: 0.16 s for a 20 s, 4-channel, 10 kHz record against 0.41 s in one piece),
    within :data:`SPIN_BLOCK_BYTES`.
    """
    est = StreamingSpin(fs_hz, data.shape[1], nominal_hz, orders, search=search)
    k = max((e - s for s, e in _contiguous(est.idx)), default=1)
    # ~4 complex buffers of (block + k) per channel: keep them within SPIN_BLOCK_BYTES
    cap = SPIN_BLOCK_BYTES // (4 * 16 * len(rows)) - k
    block = max(CHECK_BLOCK, min(1 << int(k - 1).bit_length(), cap))
    sel = list(rows)
    # slices, not a fancy index, when the rows are contiguous: no copy of the channels at all
    take = slice(sel[0], sel[-1] + 1) if sel == list(range(sel[0], sel[-1] + 1)) else sel
    for a in range(0, data.shape[1], block):
        est.update(data[take, a : a + block])
    return est.result().spin_hz


def _contiguous(idx: np.ndarray) -> list[tuple[int, int]]:
    """``(start, end)`` positions of the runs of consecutive values in sorted ``idx``."""
    breaks = np.flatnonzero(np.diff(idx) != 1) + 1
    starts = [0, *breaks.tolist()]
    ends = [*breaks.tolist(), int(idx.size)]
    return list(zip(starts, ends, strict=True))
