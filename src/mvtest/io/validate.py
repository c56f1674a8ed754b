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

import math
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
#: Samples per channel in one block of the chunked checks: the checks' temporaries stay small
#: whatever the record length.
CHECK_BLOCK = 1 << 15
#: The spin check looks at this many revolutions at the nominal speed (:func:`spin_excerpt`):
#: one record bin is then 1/64 of the spin (1.6 %), and the fit resolves the line far inside a
#: bin (``sigma_hz``), while the warnings are about deviations of a few percent.
SPIN_EXCERPT_REVOLUTIONS = 64
#: ... and at least this many samples (1.6 s at 10 kHz): at high speeds 64 revolutions are a
#: short excerpt whose lines would stand little above the noise floor.
SPIN_EXCERPT_SAMPLES = 1 << 14
#: The spin check skips the estimate's fit when the comb's pick is this many record bins (of the
#: excerpt) inside the tolerance (:func:`_surely_within`).
SCREEN_BINS = 2.0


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


#: Samples per block of the clipping check: a block (512 kB) stays in the cache between its
#: maximum and its minimum, so the record is read from memory once, not four times.
CLIP_BLOCK = 1 << 16


def _at_extreme(x: np.ndarray, value: float, block_extremes: np.ndarray) -> np.ndarray:
    """Sorted indices of the samples of ``x`` equal to ``value`` (one of its extremes).

    Only the blocks (:data:`CLIP_BLOCK`) whose own extreme is ``value`` can hold one: the
    others are not looked at (an unclipped channel reaches its maximum in one block).
    """
    parts = [
        a + np.flatnonzero(x[a : a + CLIP_BLOCK] == value)
        for a in (np.flatnonzero(block_extremes == value) * CLIP_BLOCK).tolist()
    ]
    return np.concatenate(parts) if parts else np.zeros(0, dtype=np.intp)


def clipping_warnings(data: np.ndarray, channels: Sequence[ChannelInfo]) -> list[str]:
    """Warn for channels stuck at their extreme: ≥ 0.5 % of samples or ≥ 10 in a row.

    Tacho channels are skipped: a once-per-revolution pulse sits at its extremes by design.
    Block by block (:data:`CLIP_BLOCK`): each block's maximum and minimum while it is in the
    cache, then the samples at the channel's extremes only in the blocks that reach them —
    the same extremes, counts and runs as whole-channel passes, at a quarter of the reads.
    """
    out = []
    for x, info in zip(data, channels, strict=True):
        if info.quantity == "tacho":
            continue
        n = x.size
        if n == 0:
            continue
        starts = range(0, n, CLIP_BLOCK)
        block_hi = np.empty(len(starts))
        block_lo = np.empty(len(starts))
        for k, a in enumerate(starts):
            b = x[a : a + CLIP_BLOCK]
            block_hi[k] = b.max()
            block_lo[k] = b.min()
        hi, lo = float(block_hi.max()), float(block_lo.min())
        if hi == lo:
            out.append(f"channel {info.name} is constant at {hi:g} {info.unit} (stuck sensor?)")
            continue
        for label, value, extremes in (("maximum", hi, block_hi), ("minimum", lo, block_lo)):
            idx = _at_extreme(x, value, extremes)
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
    :func:`mvtest.dsp.spin.estimate_spin` (a harmonic comb over ``orders`` and a joint fit) on
    every measured channel but the tacho — so a strong non-harmonic line near the nominal speed
    is no spin, and ingest and reduce do not contradict each other. Unlike reduce, the check
    looks at the middle :func:`spin_excerpt` of the record only (bounded work per run,
    whatever its length: a steady run's spin is the same there). The search band is wider than
    reduce's (``min(max(3 × tolerance, 0.25), 0.3)``), so that a speed outside the tolerance is
    found and reported rather than clamped to the band's edge.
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
    part = spin_excerpt(data.shape[1], fs_hz, nominal)
    measured = None
    if tacho:
        try:
            measured = tacho_reference(data[tacho[0], part], fs_hz).spin_hz
        except ValueError:  # dsp's DspError: no usable pulses; the spectrum decides
            measured = None
    if measured is None:
        if not rows:
            return []
        # slices, not a fancy index, when the rows are contiguous: no copy of the channels
        take = slice(rows[0], rows[-1] + 1) if rows == list(range(rows[0], rows[-1] + 1)) else rows
        try:
            est = StreamingSpin(fs_hz, part.stop - part.start, nominal, orders, search=search)
            est.update(data[take, part])
            if _surely_within(est, nominal, tolerance):
                return []
            measured = est.result().spin_hz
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


def _surely_within(est: StreamingSpin, nominal_hz: float, tolerance: float) -> bool:
    """Whether the estimate's harmonic comb alone shows the spin is within ``tolerance``.

    The estimate's fit starts at the comb's fundamental and moves it by a fraction of a
    record bin (its windows are ±6 bins around the comb's lines): a comb pick more than
    :data:`SCREEN_BINS` bins inside the tolerance cannot give a warning, so the fit (most of the
    estimate's cost, a fixed ~30 ms a run) is made only near or beyond the tolerance, or when
    the comb fails (the fit then gives the same message). ``tests/test_ingest_memory.py``
    checks the screen against the whole estimate over random runs.
    """
    try:
        f0 = est.coarse_hz()
    except ValueError:  # dsp's DspError: constant, no line … — the whole estimate says why
        return False
    return abs(f0 - nominal_hz) <= tolerance * nominal_hz - SCREEN_BINS * est.df


def spin_excerpt(n_samples: int, fs_hz: float, nominal_hz: float) -> slice:
    """The samples the spin check looks at: the middle of the record, of bounded length.

    :data:`SPIN_EXCERPT_REVOLUTIONS` revolutions at the nominal speed, at least
    :data:`SPIN_EXCERPT_SAMPLES` samples (rounded up to a fast FFT length), the whole record
    when it is shorter. The work and the
    temporaries of the check are then fixed for a given speed and rate whatever the record's
    length (a 600 s record costs what a 20 s one does), and it runs as one real FFT per channel
    in numpy (:func:`~mvtest.dsp.spin.estimate_spin`'s whole-record path), no chunked transform.
    The middle, not the start: a run's first seconds may still carry the wheel settling.
    """
    want = max(SPIN_EXCERPT_SAMPLES, math.ceil(SPIN_EXCERPT_REVOLUTIONS * fs_hz / nominal_hz))
    # up to a length whose FFT is fast (2^k × 1, 5/4, 3/2, 7/4 or 2): at most 1.25 × longer
    top = 1 << (want.bit_length() - 1)
    want = next(c * top // 4 for c in range(4, 9) if c * top // 4 >= want)
    if want >= n_samples:
        return slice(0, n_samples)
    start = (n_samples - want) // 2
    return slice(start, start + want)
