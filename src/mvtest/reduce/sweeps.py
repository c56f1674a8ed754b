"""Reduction of sweep runs (run-ups and coast-downs): loads first, then orders.

A ``sweep`` run's channels are a spin run's plus an optional ``tacho``. Its interface loads are
computed as for any run (Eq. 28 / Eq. 20, :func:`mvtest.reduce.loads.run_loads`); then

* the speed profile: from the tacho when the run has one, else from the lead lateral force's
  1× ridge (:mod:`mvtest.dsp.orders`), inside the manifest's ``speed_start_rpm`` →
  ``speed_end_rpm`` widened by :data:`SPEED_RANGE_MARGIN`;
* order tracks of every load for the reduce orders by computed order tracking (``cot``) and by
  Vold–Kalman filtering (``vold_kalman``), the method written on every row
  (``order_tracks.csv``); the COT rows are also the sweep's lines in ``harmonics.csv``;
* rpm–order and rpm–frequency maps (``sweep_maps.csv`` at half orders; the full maps as arrays
  in the run's ``spectra/<run_id>`` result);
* critical speeds of the lateral loads from the 1× track, uncompensated and corrected for the
  sweep rate (:func:`mvtest.dsp.orders.sweep_critical_speed`), in ``critical_speeds.csv``; their
  crossings (1× at the critical speed) are the sweep's Campbell test points.

Rows made from sweeps carry ``source = "sweep"``, the ladder's ``source = "ladder"``
(docs/sweeps.md, docs/reduced.md).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np

from mvtest.dsp import orders as dsp_orders
from mvtest.dsp._common import DspError
from mvtest.errors import ReduceError
from mvtest.reduce.loads import PLANE_OF, TACHO, make_recipe, run_loads
from mvtest.tables_schema import SCHEMAS

#: Revolutions per COT block (order resolution 1/8) and angle samples per revolution.
REVS_PER_BLOCK = 8
SAMPLES_PER_REV = 64
#: Vold–Kalman −3 dB half-bandwidth (Hz) and difference order.
VK_BANDWIDTH_HZ = 1.0
VK_DIFFERENCE_ORDER = 2
#: Speed bins of the maps (rpm).
MAP_SPEED_STEP_RPM = 100.0
#: Without a tacho the 1× ridge is searched within the manifest's speeds ± this fraction.
SPEED_RANGE_MARGIN = 0.15
#: The quantities order-tracked: the loads (not the raw accelerations).
_ACCEL = ("a1", "a2", "a3", "a4")
#: ``method`` of a sweep's critical speed (the ladder's is ``sdof-fit-1x``).
METHOD_SWEEP = "sdof-fit-1x+sweep-rate"

SOURCE_LADDER = "ladder"
SOURCE_SWEEP = "sweep"


def speed_profile(run: Any, force: np.ndarray) -> dsp_orders.SpeedProfile:
    """The sweep's speed profile: its tacho, else the 1× ridge of ``force``.

    Raises
    ------
    ReduceError
        No tacho pulses and no ``speed_start_rpm``/``speed_end_rpm`` to search the ridge in, or
        the profile cannot be made (the message names the run).
    """
    tacho = run.channel(TACHO) if run.has_channel(TACHO) else None
    return _profile(run.run_id, run.meta, float(run.fs_hz), tacho, lambda: force)


def _profile(rid: str, m: Any, fs: float, tacho, force, chunk: int | None = None):
    """:func:`speed_profile` on a tacho (array or sliceable, None without one) and ``force()``.

    ``chunk``: samples read at a time (the kernels' defaults when None).
    """
    kw = {} if chunk is None else {"chunk_samples": int(chunk)}
    try:
        if tacho is not None and _span(tacho, chunk) > 0:
            return dsp_orders.speed_from_tacho(tacho, fs, **kw)
        lo, hi = sorted((float(m.speed_start_rpm) / 60.0, float(m.speed_end_rpm) / 60.0))
        if not lo > 0:
            raise ReduceError(
                f"run {rid}: sweep without a tacho needs speed_start_rpm and "
                f"speed_end_rpm > 0 to find its speed from the vibration (got "
                f"{m.speed_start_rpm:g} and {m.speed_end_rpm:g})"
            )
        return dsp_orders.speed_from_vibration(
            force(),
            fs,
            order=1.0,
            speed_range_hz=(lo * (1 - SPEED_RANGE_MARGIN), hi * (1 + SPEED_RANGE_MARGIN)),
        )
    except DspError as exc:
        raise ReduceError(f"run {rid}: sweep speed profile: {exc}") from None


def _span(x, chunk: int | None) -> float:
    """Max − min of a channel (array or sliceable), read ``chunk`` samples at a time."""
    if isinstance(x, np.ndarray):
        return float(np.ptp(x)) if x.size else 0.0
    lo, hi = math.inf, -math.inf
    step = int(chunk or 1 << 20)
    for a in range(0, len(x), step):
        c = np.asarray(x[a : a + step])
        lo, hi = min(lo, float(c.min())), max(hi, float(c.max()))
    return hi - lo if hi >= lo else 0.0


class ChunkedChannels:
    """Rows computed from a stored run's channels, sliceable, read in chunks (bounded memory).

    ``x[..., a:b]`` (or ``x[a:b]`` when 1-D) reads forward through
    :meth:`mvtest.io.store.Store.iter_chunks` and keeps only the samples from the last
    request's start on (the kernels read forward, stepping back at most a frame); a request
    before them restarts the read. ``transform`` maps a raw ``(channels, m)`` block to the rows
    (per sample: chunking does not change a value).

    Parameters
    ----------
    store : mvtest.io.store.Store
    run_id : str
    channels : sequence of str
        The stored channels read.
    n_samples, chunk_samples : int
    transform : callable, optional
        Block → rows; identity when None.
    n_rows : int
        Rows ``transform`` returns.
    one : bool
        1-D: the single row (``x[a:b]``, ``len(x)``).
    """

    def __init__(
        self, store, run_id, channels, n_samples, chunk_samples, transform=None, n_rows=1, one=False
    ):
        self._store, self._rid, self._channels = store, run_id, list(channels)
        self._n, self._chunk = int(n_samples), int(chunk_samples)
        self._transform = transform or (lambda blk: blk)
        self._rows = int(n_rows)
        self.ndim = 1 if one else 2
        self.shape = (self._n,) if one else (self._rows, self._n)
        self._it = None
        self._buf = np.empty((self._rows, 0))
        self._start = 0  # sample index of the buffer's first column
        self._next = 0  # sample index of the iterator's next block
        self.restarts = 0  # reads from the start (a kernel's new pass)
        self.peak_samples = 0  # the most samples ever held: the memory bound, for tests

    def __len__(self) -> int:
        return self._n

    def _restart(self) -> None:
        self._it = self._store.iter_chunks(self._rid, self._chunk, self._channels)
        self._buf = np.empty((self._rows, 0))
        self._start = self._next = 0
        self.restarts += 1

    def __getitem__(self, key):
        sl = key[-1] if isinstance(key, tuple) else key
        a, b, step = sl.indices(self._n)
        if step != 1:
            raise ReduceError(f"run {self._rid}: chunked read needs a unit step, got {step}")
        if self._it is None or a < self._start:
            self._restart()
        drop = min(max(a - self._start, 0), self._buf.shape[1])
        if drop:
            self._buf = self._buf[:, drop:]
            self._start += drop
        while self._start + self._buf.shape[1] < b and self._next < self._n:
            first, blk = next(self._it)
            self._next = first + blk.shape[1]
            if self._next <= a:  # wholly before the request: not even transformed
                self._start = self._next
                continue
            rows = np.asarray(self._transform(blk), dtype=float)
            if first < a:
                rows, first = rows[:, a - first :], a
            if not self._buf.shape[1]:
                self._start = first
            self._buf = np.concatenate([self._buf, rows], axis=1) if self._buf.size else rows
            self.peak_samples = max(self.peak_samples, self._buf.shape[1])
        out = self._buf[:, a - self._start : b - self._start]
        return out[0] if self.ndim == 1 else out

    def row(self, i: int) -> np.ndarray:
        """The whole row ``i`` in memory (one row of the record: the vibration profile's)."""
        parts = [
            np.asarray(self._transform(blk), dtype=float)[i]
            for _, blk in self._store.iter_chunks(self._rid, self._chunk, self._channels)
        ]
        return np.concatenate(parts) if parts else np.empty(0)


#: Noise bins of an order's block spectrum: ±1/4 and ±3/4 order off it (bins ±2 and ±6 at 8
#: revolutions a block) — two bins from every half order, where a Hann-windowed steady line
#: (leaking only into the bins ±1 beside it) puts nothing.
_NOISE_OFFSETS = (-6, -2, 2, 6)
#: Hann window's equivalent noise bandwidth (bins), periodic window: N Σw² / (Σw)² = 3/2.
_HANN_ENBW_BINS = 1.5


def line_noise(tr: dsp_orders.OrderTracks, orders: Sequence[float]) -> np.ndarray:
    """Noise amplitude of each COT line estimate, from the rpm–order map beside the order.

    The noise alone would give an amplitude estimate ``Â = 2|X|/Σw`` of mean square
    ``2 · ENBW · m`` (``m`` the map's mean square per bin of broadband noise there, ENBW = 1.5
    bins for Hann): the same "amplitude a line of noise would show" as a ladder line's
    ``noise_amplitude``. ``m`` is the mean of the map's bins ±1/4 and ±3/4 order off the
    order, in the speed bin of each block.

    Returns
    -------
    numpy.ndarray
        Shape (loads, orders, blocks), the load's unit.
    """
    B = tr.revs_per_block
    nq = tr.map_orders.size
    sbin = np.clip(
        np.searchsorted(tr.map_speed_edges_hz, tr.speed_hz, side="right") - 1,
        0,
        tr.map_count.size - 1,
    )
    out = np.full((tr.amplitude.shape[0], len(orders), tr.time_s.size), math.nan)
    for k, o in enumerate(orders):
        c = int(round(o * B))
        bins = [c + d for d in _NOISE_OFFSETS if 0 < c + d < nq]
        ms = np.mean(tr.map_mean_square[:, :, bins], axis=-1)  # (loads, speed bins)
        out[:, k] = np.sqrt(2.0 * _HANN_ENBW_BINS * ms[:, sbin])
    return out


def _orders(settings: Any, prof: dsp_orders.SpeedProfile, fs: float) -> list[float]:
    top = float(np.max(prof.speed_hz))
    out = []
    for o in sorted({float(v) for v in settings.orders} | {1.0}):
        on_bin = abs(o * REVS_PER_BLOCK - round(o * REVS_PER_BLOCK)) < 1e-9
        if on_bin and o < SAMPLES_PER_REV / 2 and o * top < 0.45 * fs:
            out.append(o)
    return out


def reduce_sweep(
    run: Any, rig: Mapping[str, Any], settings: Any, *, packed: bool = False
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Order analysis of one sweep run.

    Parameters
    ----------
    run : mvtest.io.run.Run
        A ``sweep`` run.
    rig : mapping
        ``store.campaign()["rig"]``.
    settings : mvtest.reduce.settings.ReduceSettings
        ``orders`` and ``inertia`` are used.
    packed : bool
        ``order_tracks``, ``harmonics`` and ``sweep_maps`` by columns (:func:`sweep_table`
        reads them), as :func:`attach` keeps them; else lists of row dicts.

    Returns
    -------
    payload : dict
        Rows: ``order_tracks``, ``harmonics``, ``critical_speeds``, ``sweep_maps``,
        ``peaks`` (Campbell crossings) and ``profile`` (speed source and summary).
    arrays : dict
        The maps, for the run's ``spectra/<run_id>`` result (docs/sweeps.md).
    """
    loads = run_loads(run, rig, settings.inertia)  # Eq. 28 / Eq. 20 first
    qs = [q for q in loads.values if q not in _ACCEL]
    x = np.vstack([loads.values[q] for q in qs])
    tacho = run.channel(TACHO) if run.has_channel(TACHO) else None
    src = _Source(run.run_id, run.meta, float(run.fs_hz), x, qs, loads.units, loads.method)
    out = _reduce(src, tacho, lambda: loads.values[qs[0]], settings, None)
    return out if packed else _rows(out)


def reduce_sweep_streamed(
    store: Any,
    run_id: str,
    rig: Mapping[str, Any],
    settings: Any,
    chunk_samples: int,
    *,
    packed: bool = False,
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """:func:`reduce_sweep` of a stored run read ``chunk_samples`` at a time (bounded memory).

    The loads are computed chunk by chunk (:class:`ChunkedChannels`) and every kernel reads
    them in chunks: the tacho's edges, the COT blocks, the rpm–frequency frames, the
    Vold–Kalman demodulation and decimation (one pass for all loads and orders). Only a chunk,
    the per-block results and the decimated envelopes are in memory — except without a tacho,
    where the lead force is held whole for the ridge (one row of the record). Same results as
    :func:`reduce_sweep` to rounding (tests/test_reduce_sweep_model.py).
    """
    info = store.run_info(run_id)
    names = [c["name"] for c in info["channels"]]
    recipe = make_recipe(run_id, info["system"], info["plane"], names, rig, settings.inertia)
    qs = [q for q in recipe.quantities if q not in _ACCEL]
    idx = [recipe.quantities.index(q) for q in qs]
    n = int(info["n_samples"])

    def loads_of(blk):
        return recipe.apply(blk)[0][idx]

    x = ChunkedChannels(store, run_id, recipe.channels, n, chunk_samples, loads_of, len(qs))
    tacho = (
        ChunkedChannels(store, run_id, [TACHO], n, chunk_samples, one=True)
        if TACHO in names
        else None
    )
    meta = SimpleNamespace(
        **{
            k: info.get(k, d)
            for k, d in (
                ("system", ""),
                ("configuration", ""),
                ("plane", ""),
                ("kind", "sweep"),
                ("speed_start_rpm", 0.0),
                ("speed_end_rpm", 0.0),
                ("added_mass_kg", 0.0),
                ("repeat", 1),
            )
        }
    )
    src = _Source(run_id, meta, float(info["fs_hz"]), x, qs, recipe.units(), recipe.method)
    out = _reduce(src, tacho, lambda: x.row(0), settings, int(chunk_samples))
    return out if packed else _rows(out)


@dataclass(frozen=True)
class _Source:
    run_id: str
    meta: Any
    fs_hz: float
    x: Any  # (loads, n) array or ChunkedChannels
    quantities: list[str]
    units: Mapping[str, str]
    load_method: str


def _reduce(src: _Source, tacho, lead, settings: Any, chunk: int | None):
    rid, m, fs, x, qs = src.run_id, src.meta, src.fs_hz, src.x, src.quantities
    kw = {} if chunk is None else {"chunk_samples": chunk}
    prof = _profile(rid, m, fs, tacho, lead, chunk)
    orders = _orders(settings, prof, fs)
    n = int(np.shape(x)[-1])
    step_hz = MAP_SPEED_STEP_RPM / 60.0
    lo_hz = math.floor(float(np.min(prof.speed_hz)) / step_hz) * step_hz
    hi_hz = math.ceil(float(np.max(prof.speed_hz)) / step_hz) * step_hz
    edges = np.arange(lo_hz, hi_hz + 0.5 * step_hz, step_hz)
    if edges.size < 2:
        edges = np.array([lo_hz, lo_hz + step_hz])
    try:
        tr = dsp_orders.computed_order_tracking(
            x,
            fs,
            prof,
            orders,
            revs_per_block=REVS_PER_BLOCK,
            samples_per_rev=SAMPLES_PER_REV,
            speed_edges_hz=edges,
            **kw,
        )
        nperseg = int(2 ** round(math.log2(max(fs * 0.5, 64.0))))
        nperseg = min(nperseg, n)
        frames = {} if chunk is None else {"chunk_frames": max(1, 2 * chunk // nperseg)}
        fmap = dsp_orders.rpm_frequency_map(
            x, fs, prof, nperseg=nperseg, speed_edges_hz=edges, **frames
        )
        vk = dsp_orders.vold_kalman_orders(
            x,
            fs,
            prof,
            orders,
            bandwidth_hz=VK_BANDWIDTH_HZ,
            difference_order=VK_DIFFERENCE_ORDER,
            **kw,
        )
        envs = {
            (q, o): vk[i][k].at(tr.time_s) for i, q in enumerate(qs) for k, o in enumerate(orders)
        }
    except DspError as exc:
        raise ReduceError(f"run {rid}: sweep order analysis: {exc}") from None
    units = src.units
    speed_rpm = tr.speed_hz * 60.0
    sigma_rpm = tr.speed_sigma_hz * 60.0
    noise_amp = line_noise(tr, orders)
    tracks, harm = _track_tables(src, prof, orders, tr, envs, speed_rpm, sigma_rpm, noise_amp)
    k1 = orders.index(1.0)
    crit_rows, peaks = [], []
    step = float(np.median(np.abs(np.diff(speed_rpm)))) if speed_rpm.size > 1 else math.nan
    for i, q in enumerate(qs):
        if q not in PLANE_OF:
            continue
        row = {
            "configuration": m.configuration,
            "plane": PLANE_OF[q],
            "system": m.system,
            "quantity": q,
            "unit": units[q],
            "speed_step_rpm": step,
            "added_mass_kg": float(m.added_mass_kg),
            "n_speeds": int(speed_rpm.size),
            "run_id": rid,
        }
        try:
            r = dsp_orders.sweep_critical_speed(
                prof, tr.time_s, tr.speed_hz, tr.amplitude[i, k1], REVS_PER_BLOCK
            )
        except DspError as exc:
            crit_rows.append(
                {
                    **row,
                    "critical_speed_rpm": math.nan,
                    "peak_amplitude": float(np.max(tr.amplitude[i, k1])),
                    "method": f"none: {exc}",
                    "critical_speed_sigma_rpm": math.nan,
                }
            )
            continue
        crit_rows.append(
            {
                **row,
                "critical_speed_rpm": 60.0 * r.speed_hz,
                "peak_amplitude": float(r.fit.amplitude),
                "method": METHOD_SWEEP if math.isfinite(r.shift_hz) else r.fit.method,
                "critical_speed_sigma_rpm": 60.0 * r.speed_sigma_hz,
                "natural_speed_rpm": 60.0 * r.natural_hz,
                "damping_ratio": r.damping_ratio,
                "fit_chi2_per_dof": r.fit.chi2_per_dof,
                "fit_n_speeds": r.fit.n_points,
                "fit_note": r.note,
                "uncompensated_critical_speed_rpm": 60.0 * r.uncompensated_hz,
                "uncompensated_sigma_rpm": 60.0 * r.uncompensated_sigma_hz,
                "sweep_shift_rpm": 60.0 * r.shift_hz,
                "sweep_peak_ratio": r.peak_ratio,
                "sweep_rate_rpm_s": 60.0 * r.rate_hz_s,
                "sweep_rate_parameter": r.rate_parameter,
                "sweep_correction_reliable": bool(r.reliable),
            }
        )
        if math.isfinite(r.speed_hz):
            peaks.append(
                {
                    "run_id": rid,
                    "quantity": q,
                    "frequency_hz": r.speed_hz,
                    "amplitude": float(r.fit.amplitude),
                    "snr_db": math.nan,
                    "speed_rpm": 60.0 * r.speed_hz,
                    "spin_hz": r.speed_hz,
                }
            )
    common = {"run_id": rid, "system": m.system, "configuration": m.configuration}
    maps: list[dict[str, Any]] = []
    half = np.flatnonzero(
        (np.abs(tr.map_orders * 2 - np.rint(tr.map_orders * 2)) < 1e-9)
        & (tr.map_orders <= max(orders))
    )
    centres = 0.5 * (edges[:-1] + edges[1:]) * 60.0
    for i, q in enumerate(qs):
        for s in np.flatnonzero(tr.map_count):
            for j in half:
                # a Hann-windowed order fills its bin and the two beside it (2/3, 1/6, 1/6)
                ms = float(np.sum(tr.map_mean_square[i, s, max(j - 1, 0) : j + 2]))
                maps.append(
                    {
                        **common,
                        "plane": PLANE_OF.get(q, m.plane),
                        "quantity": q,
                        "speed_rpm": float(centres[s]),
                        "speed_lo_rpm": float(edges[s] * 60.0),
                        "speed_hi_rpm": float(edges[s + 1] * 60.0),
                        "order": float(tr.map_orders[j]),
                        # a line's peak amplitude from its mean square (√2 rms)
                        "amplitude": math.sqrt(2.0 * ms) if j > 0 else math.sqrt(ms),
                        "unit": units[q],
                        "n_blocks": int(tr.map_count[s]),
                    }
                )
    arrays: dict[str, np.ndarray] = {
        "sweep_map_speed_edges_rpm": edges * 60.0,
        "sweep_map_orders": tr.map_orders,
        "sweep_map_frequency_hz": fmap.frequency_hz,
        "sweep_map_order_count": tr.map_count,
        "sweep_map_frequency_count": fmap.count,
        "sweep_profile_time_s": prof.time_s,
        "sweep_profile_speed_rpm": prof.speed_hz * 60.0,
        "sweep_profile_sigma_rpm": prof.speed_sigma_hz * 60.0,
    }
    for i, q in enumerate(qs):
        arrays[f"sweep_order_ms_{q}"] = tr.map_mean_square[i]
        arrays[f"sweep_frequency_psd_{q}"] = fmap.psd[i]
    profile = {
        "speed_source": prof.source,
        "speed_start_measured_rpm": float(prof.speed_hz[0] * 60.0),
        "speed_end_measured_rpm": float(prof.speed_hz[-1] * 60.0),
        "sweep_rate_rpm_s": float(prof.rate_hz_s * 60.0),
        "speed_sigma_rpm": float(np.median(prof.speed_sigma_hz) * 60.0),
    }
    payload = {
        "order_tracks": tracks,
        "harmonics": harm,
        "critical_speeds": crit_rows,
        "sweep_maps": _pack(maps),
        "peaks": peaks,
        "profile": profile,
    }
    return payload, arrays


def _track_tables(src, prof, orders, tr, envs, speed_rpm, sigma_rpm, noise_amp):
    """``order_tracks`` and ``harmonics`` of a sweep, packed by columns (:func:`_packed`).

    The same rows, in the same order and key order, as one dict per (load, order, [method,]
    block) would give (``float(...)`` of each value: a float64 array's elements are those
    floats); made as arrays, never as ~10^5 dicts. Float columns are float64 arrays, the
    others lists.
    """
    rid, m, qs, units = src.run_id, src.meta, src.quantities, src.units
    nb = int(tr.time_s.size)
    nk = len(orders)
    planes = [PLANE_OF.get(q, m.plane) for q in qs]
    # order_tracks: (load, order, method) segments of nb blocks, cot then vold_kalman
    amp_seg, ph_seg, freq_seg, order_seg = [], [], [], []
    for i, q in enumerate(qs):
        for k, o in enumerate(orders):
            env = envs[(q, o)]
            f = o * tr.speed_hz
            amp_seg += [tr.amplitude[i, k], np.abs(env)]
            ph_seg += [tr.phase_deg[i, k], np.angle(env, deg=True)]
            freq_seg += [f, f]
            order_seg += [o, o]
    nseg = len(qs) * nk * 2

    def per_load(vals, per):  # one value per load, each repeated over ``per`` rows
        return [v for v in vals for _ in range(per)]

    tracks = _packed(
        {
            "run_id": [rid] * (nseg * nb),
            "system": [m.system] * (nseg * nb),
            "configuration": [m.configuration] * (nseg * nb),
            "plane": per_load(planes, 2 * nk * nb),
            "quantity": per_load(qs, 2 * nk * nb),
            "method": [
                meth for _ in range(len(qs) * nk) for meth in ("cot",) * nb + ("vold_kalman",) * nb
            ],
            "order": np.repeat(np.array(order_seg, dtype=float), nb),
            "time_s": np.tile(np.asarray(tr.time_s, dtype=float), nseg),
            "speed_rpm": np.tile(speed_rpm, nseg),
            "speed_sigma_rpm": np.tile(sigma_rpm, nseg),
            "frequency_hz": np.concatenate(freq_seg),
            "amplitude": np.concatenate(amp_seg),
            "unit": per_load([units[q] for q in qs], 2 * nk * nb),
            "phase_deg": np.concatenate(ph_seg),
        },
        nseg * nb,
    )
    # harmonics: the COT rows, (load, order) segments of nb blocks
    nh = len(qs) * nk * nb
    with np.errstate(divide="ignore", invalid="ignore"):
        snr = 20.0 * np.log10(tr.amplitude / noise_amp)  # (loads, orders, blocks)
    snr = np.where(np.isfinite(snr), snr, math.nan)
    harm = _packed(
        {
            "run_id": [rid] * nh,
            "system": [m.system] * nh,
            "configuration": [m.configuration] * nh,
            "plane": per_load(planes, nk * nb),
            "speed_rpm": np.tile(speed_rpm, len(qs) * nk),
            "spin_hz": np.tile(np.asarray(tr.speed_hz, dtype=float), len(qs) * nk),
            "order": np.repeat(np.array([o for _ in qs for o in orders], dtype=float), nb),
            "frequency_hz": np.concatenate([o * tr.speed_hz for _ in qs for o in orders]),
            "quantity": per_load(qs, nk * nb),
            "amplitude": np.asarray(tr.amplitude, dtype=float).reshape(-1),
            "unit": per_load([units[q] for q in qs], nk * nb),
            "phase_deg": np.asarray(tr.phase_deg, dtype=float).reshape(-1),
            "snr_db": snr.reshape(-1),
            "noise_amplitude": np.asarray(noise_amp, dtype=float).reshape(-1),
            "phase_ref": [prof.source] * nh,
            "added_mass_kg": [float(m.added_mass_kg)] * nh,
            "repeat": [int(m.repeat)] * nh,
            "kind": [m.kind] * nh,
            "load_method": [src.load_method] * nh,
            "method": ["cot"] * nh,
            "time_s": np.tile(np.asarray(tr.time_s, dtype=float), len(qs) * nk),
        },
        nh,
    )
    return tracks, harm


def _packed(columns: dict[str, Any], n: int) -> dict[str, Any] | list:
    """``n`` rows given by columns, in :func:`_pack`'s form (``[]`` when ``n`` is 0)."""
    if n == 0:
        return []
    return {_PACKED: list(columns), "values": list(columns.values())}


#: Key of a table stored by columns in a sweep's payload (:func:`_pack`).
_PACKED = "packed_columns"
#: The payload's tables :func:`attach` keeps by columns in ``res.sweep``.
_PACKED_TABLES = ("order_tracks", "harmonics", "sweep_maps")


def _pack(rows: list[dict[str, Any]]) -> list[dict[str, Any]] | dict[str, Any]:
    """Rows of one key set as ``{"packed_columns": keys, "values": [column, …]}``.

    A sweep's tables are thousands of rows of the same keys: stored as rows, the result
    record's JSON repeats every key per row (1.3 MB and ~55 ms of canonicalising and encoding
    per sample coast-down); by columns it is half of that. Rows of differing keys stay rows.
    :func:`sweep_table` gives the rows back, equal and in the same key order.
    """
    if not rows:
        return rows
    keys = list(rows[0])
    if any(list(r) != keys for r in rows):
        return rows
    return {_PACKED: keys, "values": [[r[k] for r in rows] for k in keys]}


def _some_columns(sweep: Mapping[str, Any] | None, name: str, keys: Sequence[str]):
    """Rows of the table ``name`` holding only those of ``keys`` they have.

    A lighter :func:`sweep_table` (~10 of a harmonics row's 22 keys) for what reads only those.
    """
    t = sweep.get(name, []) if sweep else []
    if isinstance(t, Mapping) and _PACKED in t:
        have = dict(zip(t[_PACKED], t["values"], strict=True))
        ks = [k for k in keys if k in have]
        cols = [have[k].tolist() if isinstance(have[k], np.ndarray) else have[k] for k in ks]
        return [dict(zip(ks, vals, strict=True)) for vals in zip(*cols, strict=True)]
    return [{k: row[k] for k in keys if k in row} for row in t]


def _rows(out):
    """``(payload, arrays)`` with the packed tables as lists of row dicts."""
    payload, arrays = out
    return {
        k: sweep_table(payload, k) if k in _PACKED_TABLES else v for k, v in payload.items()
    }, arrays


def sweep_table(
    sweep: Mapping[str, Any] | None, name: str, source: str | None = None
) -> list[dict[str, Any]]:
    """Rows of the table ``name`` of a sweep's payload (``res.sweep``), packed or not.

    New dicts (the payload is not changed); with ``source``, each ends with that ``source``
    key (as ``{**row, "source": source}``).
    """
    t = sweep.get(name, []) if sweep else []
    if isinstance(t, Mapping) and _PACKED in t:
        keys = list(t[_PACKED])
        # a float64 array's elements as the Python floats a row holds
        cols = [c.tolist() if isinstance(c, np.ndarray) else c for c in t["values"]]
        if source is not None:
            keys.append("source")
            cols.append(itertools.repeat(source))
        return [dict(zip(keys, vals)) for vals in zip(*cols)]  # noqa: B905 (a repeat)
    if source is not None:
        return [{**row, "source": source} for row in t]
    return [dict(row) for row in t]


#: Prefix of the result arrays that hold a sweep's float columns in its cache record
#: (:func:`cache_encode`), beside the maps in ``spectra/<run_id>``.
CACHE_ARRAY_PREFIX = "sweep_rows_"


def cache_encode(sweep: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """A sweep's payload (``res.sweep``) as a JSON-able dict and float64 arrays, for the cache.

    Every float column of a packed table goes to an array (``sweep_rows_<table>_<j>``: its
    exact bits, where JSON would spell ~10^5 floats in text, most of a coast-down's cost to
    encode and decode), every other column is run-length encoded (``[[value, count], …]``:
    the run id, units, methods … repeat over thousands of rows). :func:`cache_decode` gives
    the payload back, equal value for value. Tables not packed stay as they are.
    """
    out = dict(sweep)
    arrays: dict[str, np.ndarray] = {}
    for name in _PACKED_TABLES:
        t = sweep.get(name)
        if not (isinstance(t, Mapping) and _PACKED in t):
            continue
        cols: list[dict[str, Any]] = []
        for j, c in enumerate(t["values"]):
            if isinstance(c, np.ndarray) and c.dtype == np.float64 and c.ndim == 1:
                a = c
            elif isinstance(c, list) and c and all(type(v) is float for v in c):
                a = np.array(c, dtype=np.float64)  # Python floats are float64: exact
            else:
                cols.append({"runs": [[v, len(list(g))] for v, g in itertools.groupby(c)]})
                continue
            key = f"{CACHE_ARRAY_PREFIX}{name}_{j}"
            arrays[key] = a
            cols.append({"array": key})
        out[name] = {_PACKED: list(t[_PACKED]), "columns": cols}
    return out, arrays


def cache_needs_arrays(sweep: Mapping[str, Any] | None) -> bool:
    """Whether a cached sweep payload refers to arrays (:func:`cache_encode`)."""
    return bool(sweep) and any(
        isinstance(sweep.get(n), Mapping) and "columns" in sweep[n] for n in _PACKED_TABLES
    )


def cache_decode(sweep: Mapping[str, Any], arrays: Mapping[str, np.ndarray]) -> dict[str, Any]:
    """The payload :func:`cache_encode` stored, from its JSON part and the result's arrays.

    Raises
    ------
    KeyError
        An array it names is not in ``arrays`` (the record is not this payload's).
    """
    out = dict(sweep)
    for name in _PACKED_TABLES:
        t = sweep.get(name)
        if not (isinstance(t, Mapping) and "columns" in t):
            continue
        vals: list[Any] = []
        for c in t["columns"]:
            if "array" in c:
                vals.append(np.asarray(arrays[c["array"]], dtype=np.float64))
            else:
                vals.append([v for v, k in c["runs"] for _ in range(int(k))])
        out[name] = {_PACKED: list(t[_PACKED]), "values": vals}
    return out


def attach(
    res: Any,
    run: Any,
    rig: Mapping[str, Any],
    settings: Any,
    *,
    store: Any = None,
    run_id: str | None = None,
    chunk_samples: int | None = None,
) -> None:
    """Add a sweep run's order analysis to its :class:`~mvtest.reduce.per_run.RunResult`.

    ``run`` in memory, or None with ``store`` and ``run_id``: then read whole, or in chunks of
    ``chunk_samples`` when that is shorter than the run (:func:`reduce_sweep_streamed`).
    The sweep's Campbell points are its resonance crossings (the whole-record PSD's peaks are
    lines smeared over the sweep, not modes): ``res.peaks`` is replaced by them.
    """
    if run is not None:
        payload, arrays = reduce_sweep(run, rig, settings, packed=True)
    elif chunk_samples is not None and chunk_samples < int(store.run_info(run_id)["n_samples"]):
        payload, arrays = reduce_sweep_streamed(
            store, run_id, rig, settings, int(chunk_samples), packed=True
        )
    else:
        payload, arrays = reduce_sweep(store.read_run(run_id), rig, settings, packed=True)
    # the result keeps the big tables by columns (float64 arrays in its cache record, the
    # rest JSON: :func:`cache_encode`); sweep_table reads them
    res.sweep = payload
    res.peaks = list(payload["peaks"])
    res.row.update(payload["profile"])
    res.spectra.update(arrays)


#: The harmonics keys :func:`harmonic_model` and :func:`orbits` read.
_MODEL_KEYS = (
    "quantity", "order", "speed_rpm", "amplitude", "snr_db", "noise_amplitude", "system",
    "configuration", "added_mass_kg",
)  # fmt: skip
_ORBIT_KEYS = (
    "quantity", "order", "speed_rpm", "amplitude", "phase_deg", "phase_ref", "unit", "system",
    "configuration", "added_mass_kg",
)  # fmt: skip


def harmonic_model(
    sweeps: Sequence[Any], ladder_crit: Sequence[Mapping[str, Any]], settings: Any
) -> list[dict[str, Any]]:
    """``harmonic_model.csv`` rows from the sweeps' COT tracks: C Ω² per order and lateral load.

    The ladder's conventions exactly (:func:`mvtest.reduce.campaign.omega2_law_fit`): the
    blocks whose line stands ``detect_snr_db`` above its noise (:func:`line_noise`), below
    ``model_speed_fraction × (first critical speed) / max(h, 1)`` — the sweep's own critical
    speed of the plane's force, else the ladder's of the same configuration — and the lowest
    speeds on which the Ω² law holds (``model_tolerance`` + 2 × the line's noise). One row per
    sweep run, load and order with at least two such blocks; ``run_id`` says which run.
    A sweep that starts above the bound (e.g. a coast-down from above the critical speed
    ending at 0.5 × it) gives no row, as a ladder without speeds that low.
    """
    from mvtest.reduce.campaign import (  # campaign imports this module
        FORCES,
        harmonic_model_row,
        omega2_law_fit,
    )

    lad: dict[tuple, float] = {}
    for r in ladder_crit:
        if r["quantity"] in FORCES and math.isfinite(r["critical_speed_rpm"]):
            k = (r["system"], r["configuration"], r["added_mass_kg"], r["plane"])
            lad[k] = min(lad.get(k, math.inf), r["critical_speed_rpm"])
    rows: list[dict[str, Any]] = []
    for res in sorted(sweeps, key=lambda r: r.run_id):
        own: dict[str, float] = {}
        for r in sweep_table(res.sweep, "critical_speeds"):
            if r["quantity"] in FORCES and math.isfinite(r["critical_speed_rpm"]):
                own[r["plane"]] = min(own.get(r["plane"], math.inf), r["critical_speed_rpm"])
        lines: dict[tuple, list[dict[str, Any]]] = {}
        for h in _some_columns(res.sweep, "harmonics", _MODEL_KEYS):
            if h["quantity"] in PLANE_OF:
                lines.setdefault((h["quantity"], float(h["order"])), []).append(h)
        for (q, order), hs in sorted(lines.items()):
            hs = sorted(hs, key=lambda h: h["speed_rpm"])
            h0 = hs[0]
            plane = PLANE_OF[q]
            key = (h0["system"], h0["configuration"], h0["added_mass_kg"], plane)
            crit = own.get(plane, lad.get(key))
            fit = omega2_law_fit(
                np.array([h["speed_rpm"] for h in hs]),
                np.array([h["amplitude"] for h in hs]),
                np.array([h.get("snr_db", math.nan) for h in hs], dtype=float),
                np.array([h.get("noise_amplitude", math.nan) for h in hs], dtype=float),
                crit,
                order,
                settings,
            )
            if fit is None:
                continue
            row = harmonic_model_row(
                h0["configuration"], q, order, h0["system"], h0["added_mass_kg"], fit
            )
            rows.append(row | {"source": SOURCE_SWEEP, "run_id": res.run_id})
    return rows


#: The lateral pairs of an orbit: x and y load of each kind.
_ORBIT_PAIRS = {"force": ("Fx", "Fy"), "moment": ("Mx", "My")}


def orbits(sweeps: Sequence[Any]) -> list[dict[str, Any]]:
    """``orbits.csv`` rows from the sweeps' COT 1× tracks: the 1× ellipse against speed.

    The x and y loads of a kind (``Fx``/``Fy``, ``Mx``/``My``) of one system, configuration
    and added mass: from one run (a Kistler sweep: block by block), or from two runs (a
    seismic sweep per plane) with the y track's complex amplitude interpolated (real and
    imaginary parts, linear in speed) at the x track's block speeds inside both runs' range.
    The ellipse (:func:`mvtest.dsp.campaign.force_orbit`) needs both phases on one origin:
    one run, or both tacho-referenced (``phase_ref``); else its axes are NaN, as the
    ladder's. ``run_id`` names the run(s) (``x run + y run``).
    """
    from mvtest.dsp import campaign as dsp_camp

    tracks: dict[tuple, dict[str, list]] = {}
    for res in sorted(sweeps, key=lambda r: r.run_id):
        for h in _some_columns(res.sweep, "harmonics", _ORBIT_KEYS):
            if float(h["order"]) != 1.0 or h["quantity"] not in PLANE_OF:
                continue
            k = (h["system"], h["configuration"], h["added_mass_kg"], h["quantity"])
            tracks.setdefault(k, {}).setdefault(res.run_id, []).append(h)
    rows: list[dict[str, Any]] = []
    for sysconf in sorted({k[:3] for k in tracks}, key=str):
        for kind, (qx, qy) in _ORBIT_PAIRS.items():
            bx, by = tracks.get((*sysconf, qx), {}), tracks.get((*sysconf, qy), {})
            same = sorted(set(bx) & set(by))
            pairs = [(r, r) for r in same] or list(zip(sorted(bx), sorted(by), strict=False))
            for rx, ry in pairs:
                hx = sorted(bx[rx], key=lambda h: h["speed_rpm"])
                hy = sorted(by[ry], key=lambda h: h["speed_rpm"])
                sx = np.array([h["speed_rpm"] for h in hx])
                zx = np.array(
                    [h["amplitude"] * np.exp(1j * np.deg2rad(h["phase_deg"])) for h in hx]
                )
                sy = np.array([h["speed_rpm"] for h in hy])
                zy = np.array(
                    [h["amplitude"] * np.exp(1j * np.deg2rad(h["phase_deg"])) for h in hy]
                )
                if rx == ry:
                    phase_ref = "same run"
                else:
                    inside = (sx >= sy[0]) & (sx <= sy[-1])
                    sx, zx = sx[inside], zx[inside]
                    zy = np.interp(sx, sy, zy.real) + 1j * np.interp(sx, sy, zy.imag)
                    both = all(h["phase_ref"] == "tacho" for h in (hx[0], hy[0]))
                    phase_ref = "tacho" if both else "none (orientation and direction meaningless)"
                shared = not phase_ref.startswith("none")
                for sp, x, y in zip(sx, zx, zy, strict=True):
                    ob = dsp_camp.force_orbit(x, y)
                    rows.append(
                        {
                            "configuration": sysconf[1],
                            "speed_rpm": float(sp),
                            "order": 1.0,
                            "quantity": kind,
                            "x_amplitude": float(abs(x)),
                            "x_phase_deg": float(np.angle(x, deg=True)),
                            "y_amplitude": float(abs(y)),
                            "y_phase_deg": float(np.angle(y, deg=True)),
                            "semi_major": ob.semi_major if shared else math.nan,
                            "semi_minor": ob.semi_minor if shared else math.nan,
                            "orientation_deg": ob.orientation_deg if shared else math.nan,
                            "direction": ob.direction if shared else "",
                            "system": sysconf[0],
                            "added_mass_kg": sysconf[2],
                            "phase_ref": phase_ref,
                            "unit": hx[0]["unit"],
                            "source": SOURCE_SWEEP,
                            "run_id": rx if rx == ry else f"{rx} + {ry}",
                        }
                    )
    return rows


def _key_sorted(rows: list[dict[str, Any]], keys: Sequence[str]) -> list[dict[str, Any]]:
    """Stable sort by ``keys``: numbers as numbers (speeds), the rest as text."""

    def key(r):
        out = []
        for k in keys:
            v = r.get(k, "")
            num = isinstance(v, int | float | np.integer | np.floating) and not isinstance(v, bool)
            out.append((0, float(v), "") if num else (1, 0.0, str(v)))
        return tuple(out)

    return sorted(rows, key=key)


def add_to_tables(
    tables: dict[str, list[dict[str, Any]]], results: Sequence[Any], settings: Any = None
) -> None:
    """Label the ladder's rows ``source = ladder`` and add the sweeps' rows and tables.

    ``harmonics``, ``critical_speeds``, ``campbell_test`` and ``harmonic_model`` get the
    sweeps' rows beside the ladder's (``source`` says which); ``order_tracks`` and
    ``sweep_maps`` are the sweeps' own. ``settings`` (the harmonic model's bounds) defaults
    to :class:`~mvtest.reduce.settings.ReduceSettings`'s.
    """
    sweeps = [r for r in results if getattr(r, "sweep", None)]
    if settings is None:
        from mvtest.reduce.settings import ReduceSettings

        settings = ReduceSettings()
    # (a streamed table, reduce.spill.RowStream, is made with its source column and the
    # sweeps' rows in place: harmonics_rows, campbell_source)
    for name in ("harmonics", "critical_speeds", "harmonic_model", "orbits"):
        if isinstance(tables.get(name, []), list):
            for row in tables.get(name, []):
                row["source"] = SOURCE_LADDER
    if isinstance(tables["campbell_test"], list):
        for row in tables["campbell_test"]:
            row["source"] = campbell_source(row)
    ladder_crit = list(tables.get("critical_speeds", []))
    # in the tables' key order (the ladder's rows are in it already: a stable sort keeps them
    # where they are; a sweep's row comes after the ladder's of equal keys)
    for name, add in (
        ("harmonic_model", lambda: harmonic_model(sweeps, ladder_crit, settings)),
        ("orbits", lambda: orbits(sweeps)),
    ):
        if name in tables and sweeps:
            tables[name] = _key_sorted(tables[name] + add(), SCHEMAS[name].sort_keys)
    tables["order_tracks"] = []
    tables["sweep_maps"] = []
    if not sweeps:
        return
    streamed = not isinstance(tables["harmonics"], list)
    for r in sweeps:
        for name in ("harmonics", "critical_speeds", "order_tracks", "sweep_maps"):
            if name == "harmonics" and streamed:
                continue
            tables[name].extend(sweep_table(r.sweep, name, SOURCE_SWEEP))
    # every table in its declared key order (stable: the ladder's rows keep their order); a
    # sweep's critical speed comes right after the ladder's of the same load (source sorts)
    for name in ("critical_speeds",) if streamed else ("harmonics", "critical_speeds"):
        tables[name] = _key_sorted(tables[name], SCHEMAS[name].sort_keys)


def campbell_source(row: Mapping[str, Any]) -> str:
    """A ``campbell_test.csv`` row's ``source``: ``sweep`` for a sweep run's peak."""
    return SOURCE_SWEEP if row.get("kind") == "sweep" else SOURCE_LADDER


def harmonics_rows(results: Sequence[Any]) -> Iterator[dict[str, Any]]:
    """``harmonics.csv``'s rows, with their ``source``, in the table's order, run by run.

    ``results`` in run-id order: each run's ladder rows, then its sweep's. That is the
    order :func:`add_to_tables` gives a list of them (a stable sort by ``run_id`` of the
    ladder's rows followed by the sweeps'), made without holding the table.
    """
    # (every row names its own run: per_run makes a run's rows, _sweep_rows sets run_id)
    for r in results:
        for h in r.harmonics:
            h["source"] = SOURCE_LADDER
            yield h
        yield from sweep_table(getattr(r, "sweep", None), "harmonics", SOURCE_SWEEP)
