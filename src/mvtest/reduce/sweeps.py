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

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from mvtest.dsp import orders as dsp_orders
from mvtest.dsp._common import DspError
from mvtest.errors import ReduceError
from mvtest.reduce.loads import PLANE_OF, TACHO, run_loads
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
    m = run.meta
    try:
        if run.has_channel(TACHO) and np.ptp(run.channel(TACHO)) > 0:
            return dsp_orders.speed_from_tacho(run.channel(TACHO), run.fs_hz)
        lo, hi = sorted((float(m.speed_start_rpm) / 60.0, float(m.speed_end_rpm) / 60.0))
        if not lo > 0:
            raise ReduceError(
                f"run {run.run_id}: sweep without a tacho needs speed_start_rpm and "
                f"speed_end_rpm > 0 to find its speed from the vibration (got "
                f"{m.speed_start_rpm:g} and {m.speed_end_rpm:g})"
            )
        return dsp_orders.speed_from_vibration(
            force,
            run.fs_hz,
            order=1.0,
            speed_range_hz=(lo * (1 - SPEED_RANGE_MARGIN), hi * (1 + SPEED_RANGE_MARGIN)),
        )
    except DspError as exc:
        raise ReduceError(f"run {run.run_id}: sweep speed profile: {exc}") from None


def _orders(settings: Any, prof: dsp_orders.SpeedProfile, fs: float) -> list[float]:
    top = float(np.max(prof.speed_hz))
    out = []
    for o in sorted({float(v) for v in settings.orders} | {1.0}):
        on_bin = abs(o * REVS_PER_BLOCK - round(o * REVS_PER_BLOCK)) < 1e-9
        if on_bin and o < SAMPLES_PER_REV / 2 and o * top < 0.45 * fs:
            out.append(o)
    return out


def reduce_sweep(
    run: Any, rig: Mapping[str, Any], settings: Any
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

    Returns
    -------
    payload : dict
        JSON-able rows: ``order_tracks``, ``harmonics``, ``critical_speeds``, ``sweep_maps``,
        ``peaks`` (Campbell crossings) and ``profile`` (speed source and summary).
    arrays : dict
        The maps, for the run's ``spectra/<run_id>`` result (docs/sweeps.md).
    """
    rid = run.run_id
    m = run.meta
    loads = run_loads(run, rig, settings.inertia)  # Eq. 28 / Eq. 20 first
    qs = [q for q in loads.values if q not in _ACCEL]
    lead = qs[0]
    prof = speed_profile(run, loads.values[lead])
    fs = float(run.fs_hz)
    orders = _orders(settings, prof, fs)
    x = np.vstack([loads.values[q] for q in qs])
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
        )
        nperseg = int(2 ** round(math.log2(max(fs * 0.5, 64.0))))
        fmap = dsp_orders.rpm_frequency_map(
            x, fs, prof, nperseg=min(nperseg, x.shape[1]), speed_edges_hz=edges
        )
        envs = {
            (q, o): dsp_orders.vold_kalman_order(
                x[i],
                fs,
                prof,
                o,
                bandwidth_hz=VK_BANDWIDTH_HZ,
                difference_order=VK_DIFFERENCE_ORDER,
            ).at(tr.time_s)
            for i, q in enumerate(qs)
            for o in orders
        }
    except DspError as exc:
        raise ReduceError(f"run {rid}: sweep order analysis: {exc}") from None
    units = loads.units
    common = {
        "run_id": rid,
        "system": m.system,
        "configuration": m.configuration,
    }
    speed_rpm = tr.speed_hz * 60.0
    sigma_rpm = tr.speed_sigma_hz * 60.0
    tracks: list[dict[str, Any]] = []
    harm: list[dict[str, Any]] = []
    for i, q in enumerate(qs):
        plane = PLANE_OF.get(q, m.plane)
        for k, o in enumerate(orders):
            amp, ph = tr.amplitude[i, k], tr.phase_deg[i, k]
            env = envs[(q, o)]
            for method, a_row, p_row in (
                ("cot", amp, ph),
                ("vold_kalman", np.abs(env), np.angle(env, deg=True)),
            ):
                for b in range(tr.time_s.size):
                    tracks.append(
                        {
                            **common,
                            "plane": plane,
                            "quantity": q,
                            "method": method,
                            "order": o,
                            "time_s": float(tr.time_s[b]),
                            "speed_rpm": float(speed_rpm[b]),
                            "speed_sigma_rpm": float(sigma_rpm[b]),
                            "frequency_hz": float(o * tr.speed_hz[b]),
                            "amplitude": float(a_row[b]),
                            "unit": units[q],
                            "phase_deg": float(p_row[b]),
                        }
                    )
            for b in range(tr.time_s.size):
                harm.append(
                    {
                        **common,
                        "plane": plane,
                        "speed_rpm": float(speed_rpm[b]),
                        "spin_hz": float(tr.speed_hz[b]),
                        "order": o,
                        "frequency_hz": float(o * tr.speed_hz[b]),
                        "quantity": q,
                        "amplitude": float(amp[b]),
                        "unit": units[q],
                        "phase_deg": float(ph[b]),
                        "snr_db": math.nan,
                        "phase_ref": prof.source,
                        "added_mass_kg": float(m.added_mass_kg),
                        "repeat": int(m.repeat),
                        "kind": m.kind,
                        "load_method": loads.method,
                        "method": "cot",
                        "time_s": float(tr.time_s[b]),
                    }
                )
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
        "sweep_maps": maps,
        "peaks": peaks,
        "profile": profile,
    }
    return payload, arrays


def attach(res: Any, run: Any, rig: Mapping[str, Any], settings: Any) -> None:
    """Add a sweep run's order analysis to its :class:`~mvtest.reduce.per_run.RunResult`.

    The sweep's Campbell points are its resonance crossings (the whole-record PSD's peaks are
    lines smeared over the sweep, not modes): ``res.peaks`` is replaced by them.
    """
    payload, arrays = reduce_sweep(run, rig, settings)
    res.sweep = payload
    res.peaks = list(payload["peaks"])
    res.row.update(payload["profile"])
    res.spectra.update(arrays)


def _sorted(rows: list[dict[str, Any]], keys: Sequence[str]) -> list[dict[str, Any]]:
    return sorted(rows, key=lambda r: tuple(str(r.get(k, "")) for k in keys))


def add_to_tables(tables: dict[str, list[dict[str, Any]]], results: Sequence[Any]) -> None:
    """Label the ladder's rows ``source = ladder`` and add the sweeps' rows and tables.

    ``harmonics``, ``critical_speeds`` and ``campbell_test`` get the sweeps' rows beside the
    ladder's (``source`` says which); ``order_tracks`` and ``sweep_maps`` are the sweeps' own.
    """
    sweeps = [r for r in results if getattr(r, "sweep", None)]
    for name in ("harmonics", "critical_speeds"):
        for row in tables[name]:
            row["source"] = SOURCE_LADDER
    for row in tables["campbell_test"]:
        row["source"] = SOURCE_SWEEP if row.get("kind") == "sweep" else SOURCE_LADDER
    tables["order_tracks"] = []
    tables["sweep_maps"] = []
    if not sweeps:
        return
    for r in sweeps:
        for name in ("harmonics", "critical_speeds", "order_tracks", "sweep_maps"):
            add = [{**row, "source": SOURCE_SWEEP} for row in r.sweep.get(name, [])]
            tables[name].extend(add)
    # every table in its declared key order (stable: the ladder's rows keep their order); a
    # sweep's critical speed comes right after the ladder's of the same load (source sorts)
    for name in ("harmonics", "critical_speeds"):
        tables[name] = _sorted(tables[name], SCHEMAS[name].sort_keys)
