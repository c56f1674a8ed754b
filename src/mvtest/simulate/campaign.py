"""`simulate_campaign`: a whole campaign folder — raw files, manifest, run table, truth.

Layout written (docs/simulator.md)::

    OUT/campaign.toml     the manifest (docs/manifest.md schema; all three run forms)
    OUT/runs.csv          the run table the manifest points to
    OUT/raw/*             TDMS, UFF58, MATLAB and CSV files
    OUT/truth.json        the ground truth (SI; complex amplitudes as [re, im])

Determinism: each run draws from its own generator seeded by ``(seed, crc32(run_id))``, and its
acquisition time comes from its place in the preset, so a run is the same bytes whether it is
simulated alone or with the whole campaign.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import functools
import json
import math
import shutil
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import mvtest
from mvtest.errors import ConfigError
from mvtest.io.manifest import RUN_KEYS, SWEEP_KEYS
from mvtest.model import WheelParams, harmonic_response, imbalance_response, load_wheel_config
from mvtest.simulate import physics as ph
from mvtest.simulate.plan import RunPlan, campaign_plan
from mvtest.simulate.rig import RigConfig, load_rig_config
from mvtest.units import STANDARD_GRAVITY, rpm_to_rad_s

__all__ = ["SimulationSummary", "default_rig_path", "simulate_campaign", "TRUTH_FORMAT"]

#: Marker in truth.json; a folder holding it may be overwritten by a new simulation.
TRUTH_FORMAT = "mvtest-simulate-truth/1"
#: Significant digits of the floats in truth.json and campaign.toml (stable under last-bit
#: differences of the linear algebra, far finer than any check needs).
_DIGITS = 12

#: runs.csv columns: the run keys but a sweep's (sweeps are [[runs]] blocks), so the table of a
#: campaign without sweeps is what it was before sweep runs existed
_TABLE_COLUMNS = tuple(k for k in RUN_KEYS if k not in SWEEP_KEYS)

_KISTLER_SOURCES = {
    "fx12": "Fx12",
    "fx34": "Fx34",
    "fy14": "Fy14",
    "fy23": "Fy23",
    "fz1": "Fz1",
    "fz2": "Fz2",
    "fz3": "Fz3",
    "fz4": "Fz4",
}


@dataclass(frozen=True)
class SimulationSummary:
    """What :func:`simulate_campaign` wrote.

    Attributes
    ----------
    out_dir : Path
        Campaign folder.
    manifest : Path
        ``campaign.toml``.
    truth : Path
        ``truth.json``.
    n_runs : int
        Runs written.
    bytes_written : int
        Total size of the folder's files, bytes.
    kinds : dict
        Run count per ``kind/system/configuration``.
    """

    out_dir: Path
    manifest: Path
    truth: Path
    n_runs: int
    bytes_written: int
    kinds: dict[str, int]


def default_rig_path() -> Path:
    """``configs/rig-paper.toml`` in the current directory, else in the source checkout."""
    here = Path.cwd() / "configs" / "rig-paper.toml"
    if here.is_file():
        return here
    return Path(__file__).resolve().parents[3] / "configs" / "rig-paper.toml"


def _r(x: float) -> float:
    """Round to _DIGITS significant digits (see _DIGITS)."""
    x = float(x)
    if x == 0 or not math.isfinite(x):
        return x
    return float(f"{x:.{_DIGITS}g}")


def _c(z: complex) -> list[float]:
    return [_r(np.real(z)), _r(np.imag(z))]


def _rdict(d: dict[str, Any]) -> dict[str, Any]:
    return {k: (_r(v) if isinstance(v, float) else v) for k, v in d.items()}


# ---- wheels --------------------------------------------------------------------------------


def _wheels(flex: WheelParams, rig: RigConfig) -> dict[str, WheelParams]:
    """The wheel as run in each configuration."""
    rigid = ph.derive_rigid_wheel(
        flex, rig.rigid.lateral_mode_hz, rig.rigid.axial_mode_hz, rig.rigid.damping_ratio
    )
    rigid = rigid.with_(
        ms=flex.ms * rig.rigid.imbalance_scale, md=flex.md * rig.rigid.imbalance_scale
    )
    # point-mass sweeps: the flywheel is balanced first, so the point mass is the imbalance
    balanced = rigid.with_(ms=0.0, md=0.0)
    return {
        "flexible": flex.with_(me=0.0, re=0.0),
        "rigid": rigid.with_(me=0.0, re=0.0),
        "rigid-mdf": balanced.with_(me=rig.mdf_sweep.added_mass_kg, re=rig.mdf_sweep.radius_m),
        "rigid-accel": balanced.with_(
            me=rig.accel_sweep.added_mass_kg, re=rig.accel_sweep.radius_m
        ),
    }


@functools.lru_cache(maxsize=32)
def _critical_speeds(
    p: WheelParams, system: str, max_rpm: float = 30000.0
) -> tuple[float | None, float | None]:
    """Speeds of the peak 1× interface force, (Fx → xz, Fy → yz), rpm.

    A 10 rpm grid, refined by a parabola through the peak and its neighbours; None when the
    amplitude only grows up to ``max_rpm`` (no resonance in reach). Cached: WheelParams is
    frozen and hashable.
    """
    step = 10.0
    speeds = np.arange(step, max_rpm + 1e-9, step)
    force = imbalance_response(p, speeds, system=system).interface_force
    out = []
    for comp in (0, 1):
        amp = np.abs(force[:, comp])
        k = int(np.argmax(amp))
        if k == 0 or k == speeds.size - 1:
            out.append(None)
            continue
        y0, y1, y2 = amp[k - 1], amp[k], amp[k + 1]
        den = y0 - 2 * y1 + y2
        shift = 0.5 * (y0 - y2) / den if den != 0 else 0.0
        out.append(float(speeds[k] + shift * step))
    return out[0], out[1]


@functools.lru_cache(maxsize=64)
def _transmissibility_limit(
    p: WheelParams,
    system: str,
    order: float,
    geom: ph.Geometry | None,
    tol: float = 0.05,
    max_rpm: float = 7000.0,
) -> float:
    """Highest speed up to which an order's flywheel force is read as ``C Ω²``.

    Highest speed (rpm, 10 rpm grid) up to which a forward-rotating flywheel force
    ``C Ω²`` at ``order`` × spin is *read* as ``C Ω²`` within ``tol`` in both planes.

    The reading is what the pipeline measures: on the seismic rig, Eq. 28 with whole-system
    inertia applied to the noise-free accelerations (for a rigid body that is the external
    force itself; the force on the free–free seismic body alone is smaller); on the Kistler
    table, the interface force. 0 when even the lowest speed is off by more than ``tol``.
    """
    speeds = np.arange(10.0, max_rpm + 1e-9, 10.0)
    om = rpm_to_rad_s(speeds)
    ndof = 10 if system == "coupled" else 5
    F = np.zeros((speeds.size, ndof), dtype=complex)
    F[:, 0], F[:, 1] = 1j, 1.0
    q = harmonic_response(p, om, order * om, F, system)
    if system == "coupled":
        body_acc = -((order * om) ** 2)[:, None] * q[:, 5:10]
        reads = []
        for plane, Ixx in (("xz", geom.Isyy), ("yz", geom.Isxx)):
            a = ph.accel_from_body(body_acc, plane, geom)
            reads.append(_eq28(a[:, 0], a[:, 1], geom.Ms, Ixx, geom.d1, geom.d2)[0])
        got = np.abs(np.stack(reads, axis=1))
    else:
        got = np.abs(ph.interface_loads(p, system, q, order * om)[:, :2])
    dev = np.max(np.abs(got - 1.0), axis=1)
    bad = np.nonzero(dev > tol)[0]
    if bad.size == 0:
        return float(max_rpm)
    return float(speeds[bad[0] - 1]) if bad[0] > 0 else 0.0


# ---- noise expectations --------------------------------------------------------------------


def _eq28_gains(Ms: float, Ixx: float, d1: float, d2: float) -> tuple[float, float]:
    """Rms gains from independent, equal a1/a2 noise to Eq. 28's force and moment."""
    s = d1 + d2
    gF = Ms * math.hypot(d2, d1) / s
    gM = math.hypot(Ms * d2**2 + Ixx, Ms * d2 * d1 - Ixx) / s
    return gF, gM


def _noise_truth(rig: RigConfig, geom: ph.Geometry) -> dict[str, Any]:
    nz = rig.noise
    f = np.linspace(0.0, rig.fs_hz / 2, 200001)
    asd = ph.accel_asd(f, nz.accel_asd_m_s2_rtHz, nz.corner_hz, nz.highpass_hz)
    acc_rms = math.sqrt(float(np.trapezoid(asd**2, f)))
    out: dict[str, Any] = {
        "accel_asd_m_s2_rtHz": nz.accel_asd_m_s2_rtHz,
        "accel_corner_hz": nz.corner_hz,
        "accel_highpass_hz": nz.highpass_hz,
        "accel_asd_formula": "n0*sqrt(1+(fc/f)^2)*r/(1+r), r=(f/f_hp)^2, "
        "each accelerometer independent",
        "accel_rms_m_s2": acc_rms,
        "band_hz": [0.0, rig.fs_hz / 2],
        "tacho_rms_V": nz.tacho_rms_V,
        "kistler_channel_asd_N_rtHz": nz.kistler_asd_N_rtHz,
        "kistler_Fx_rms_N": nz.kistler_asd_N_rtHz * math.sqrt(2.0 * rig.fs_hz / 2),
        "eq28": {},
    }
    body_d1, body_d2 = geom.d1 - geom.e, geom.d2 + geom.e
    for variant, (Ms, Ixx, d1, d2) in {
        "system": (geom.Ms, geom.Isxx, geom.d1, geom.d2),
        "body": (geom.body_mass, geom.body_Ixx, body_d1, body_d2),
    }.items():
        gF, gM = _eq28_gains(Ms, Ixx, d1, d2)
        out["eq28"][variant] = {
            "force_gain_kg": gF,
            "moment_gain_kg_m": gM,
            "force_asd_white_N_rtHz": gF * nz.accel_asd_m_s2_rtHz,
            "force_rms_N": gF * acc_rms,
            "moment_rms_Nm": gM * acc_rms,
        }
    out["eq28"] = {k: _rdict(v) for k, v in out["eq28"].items()}
    return _rdict(out) | {"eq28": out["eq28"]}


# ---- one run -------------------------------------------------------------------------------


def _run_rng(seed: int, run_id: str) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([seed, zlib.crc32(run_id.encode())]))


def _speed_error(rig: RigConfig, rng: np.random.Generator) -> float:
    """The drive's relative speed error: true speed = nominal × (1 + eps)."""
    return float(
        np.clip(
            rng.standard_normal() * rig.speed_error_sd, -rig.speed_error_max, rig.speed_error_max
        )
    )


def _spin_hz(plan: RunPlan, rig: RigConfig, rng: np.random.Generator) -> float:
    eps = _speed_error(rig, rng)
    return plan.speed_rpm / 60.0 * (1.0 + eps) if plan.kind == "spin" else 0.0


def _write_run(
    out: Path, plan: RunPlan, sig: ph.RunSignals, rig: RigConfig, start: dt.datetime, seed: int
) -> None:
    path = out / plan.file
    fs = rig.fs_hz
    if plan.system == "seismic":
        raw = {
            k: ph.volts_from_accel(
                sig.channels[k],
                rig.accelerometers[k].sensitivity_mV_per_g,
                rig.accelerometers[k].sign,
            )
            for k in ph.ACCEL_NAMES
        }
        if "tacho" in sig.channels:
            raw["tacho"] = sig.channels["tacho"]
        units = {k: "V" for k in raw}
        axes = {"a1": "y", "a2": "y", "a3": "z", "a4": "z", "tacho": ""}
        group = "seismic"
    else:
        kis = rig.kistler
        raw = {}
        for k in ph.KISTLER_NAMES:
            sens = kis.sensitivity_z_pC_per_N if k.startswith("fz") else kis.sensitivity_xy_pC_per_N
            raw[_KISTLER_SOURCES[k]] = sens * sig.channels[k]
        units = {k: "pC" for k in raw}
        axes = {s: k[1] for k, s in _KISTLER_SOURCES.items()}
        group = "kistler"
    note = f"mvtest simulate --seed {seed}"
    if plan.fmt == "tdms":
        ph_props = {
            "name": plan.run_id,
            "description": f"simulated run {plan.run_id}",
            "author": note,
        }
        from mvtest.simulate.writers import write_tdms

        write_tdms(path, group, raw, units, fs, start, ph_props)
    elif plan.fmt == "uff":
        from mvtest.simulate.writers import write_uff58

        write_uff58(path, raw, units, axes, fs, start, plan.run_id, note)
    elif plan.fmt == "mat":
        from mvtest.simulate.writers import write_mat

        write_mat(path, raw, fs, {"run_id": plan.run_id, "start_time": start.isoformat()})
    elif plan.fmt in ("csv", "csv-notime"):
        from mvtest.simulate.writers import write_csv

        timed = plan.fmt == "csv"
        write_csv(path, raw, units, fs, time_column=timed, header_fs=False)
    else:  # pragma: no cover - the plan only uses the formats above
        raise AssertionError(plan.fmt)


def _eq28(
    a1: complex, a2: complex, Ms: float, Ixx: float, d1: float, d2: float
) -> tuple[complex, complex]:
    """Eq. 28 as published: (F, M) at the interface from lateral accelerations a1, a2."""
    s = d1 + d2
    M = ((Ms * d2**2 + Ixx) * a1 + (Ms * d2 * d1 - Ixx) * a2) / s
    return Ms * (d2 * a1 + d1 * a2) / s, M


def _eq28_expected(acc: np.ndarray, plane: str, g: ph.Geometry) -> dict[str, tuple]:
    """What Eq. 28 returns from noise-free accelerations.

    Both variants: whole-system and seismic-body inertia (NOTES item 15).
    yz: (Fy, Mx); xz: (Fx, −My).
    """
    I_sys, I_body = (g.Isxx, g.body_Ixx) if plane == "yz" else (g.Isyy, g.body_Iyy)
    return {
        "system": _eq28(acc[0], acc[1], g.Ms, I_sys, g.d1, g.d2),
        "body": _eq28(acc[0], acc[1], g.body_mass, I_body, g.d1 - g.e, g.d2 + g.e),
    }


def _run_truth(
    plan: RunPlan, sig: ph.RunSignals, rig: RigConfig, geom: ph.Geometry | None
) -> dict[str, Any]:
    n = int(round(plan.duration_s * rig.fs_hz))
    entry: dict[str, Any] = {
        "kind": plan.kind,
        "system": plan.system,
        "configuration": plan.configuration,
        "plane": plan.plane,
        "speed_rpm": plan.speed_rpm,
        "file": plan.file,
        "format": plan.fmt,
        "fs_hz": rig.fs_hz,
        "n_samples": n,
        "duration_s": plan.duration_s,
        "added_mass_kg": plan.added_mass_kg,
        "added_mass_radius_m": plan.added_mass_radius_m,
        "spin_hz": _r(sig.spin_hz),
        "spin_rpm": _r(sig.spin_hz * 60.0),
        "spin_angle_at_t0_rad": _r(sig.psi0),
        "first_tacho_edge_s": _r(-sig.psi0 / (2 * math.pi * sig.spin_hz)) if sig.spin_hz else None,
        "harmonics": [],
    }
    for h in sig.harmonics:
        item: dict[str, Any] = {
            "order": h["order"],
            "frequency_hz": _r(h["frequency_hz"]),
            "in_band": h["in_band"],
            "loads": {name: _c(v) for name, v in zip(ph.LOAD_NAMES, h["loads"], strict=True)},
        }
        if "accelerations" in h:
            acc = h["accelerations"]
            item["accelerations"] = {
                name: _c(v) for name, v in zip(ph.ACCEL_NAMES, acc, strict=True)
            }
            item["eq28"] = {
                variant: {"F": _c(F), "M": _c(M)}
                for variant, (F, M) in _eq28_expected(acc, plan.plane, geom).items()
            }
        entry["harmonics"].append(item)
    return entry


# ---- sweep runs ----------------------------------------------------------------------------

#: Speed step of the steady-state 1× table in a sweep's truth, rpm.
_SWEEP_TRUTH_STEP_RPM = 50.0


def _simulate_sweep(
    plan: RunPlan,
    wheel: WheelParams,
    rig: RigConfig,
    geom: ph.Geometry | None,
    rng: np.random.Generator,
) -> ph.SweepSignals:
    """One sweep run; the drive's speed error scales the whole profile (as a spin run's)."""
    eps = _speed_error(rig, rng)  # drawn first, as a spin run's
    return ph.synthesize_sweep(
        wheel,
        "coupled" if plan.system == "seismic" else "grounded",
        plan.plane,
        plan.speed_start_rpm / 60.0 * (1.0 + eps),
        plan.speed_end_rpm / 60.0 * (1.0 + eps),
        rig,
        "flexible" if plan.configuration == "flexible" else "rigid",
        geom,
        plan.duration_s,
        rng,
    )


def _sweep_truth(
    plan: RunPlan,
    sig: ph.SweepSignals,
    wheel: WheelParams,
    rig: RigConfig,
    geom: ph.Geometry,
) -> dict[str, Any]:
    """A sweep run's truth: its speed law, the tacho and the steady-state 1× at each speed."""
    n = int(round(plan.duration_s * rig.fs_hz))
    seismic = plan.system == "seismic"
    system = "coupled" if seismic else "grounded"
    lo, hi = sorted((sig.speed_start_hz * 60.0, sig.speed_end_hz * 60.0))
    step = _SWEEP_TRUTH_STEP_RPM
    grid = np.arange(math.ceil(lo / step) * step, hi + 1e-9, step)
    grid = grid[grid > 0]
    resp = imbalance_response(wheel, grid, system=system, imbalance="both")
    loads = np.concatenate([resp.interface_force, resp.interface_moment], axis=1)
    steady: dict[str, Any] = {
        "speeds_rpm": [_r(v) for v in grid],
        "loads": {nm: [_c(v) for v in loads[:, k]] for k, nm in enumerate(ph.LOAD_NAMES)},
    }
    if seismic:
        acc = ph.accel_from_body(
            -((2 * np.pi * grid / 60.0) ** 2)[:, None] * resp.dof[:, 5:10], plan.plane, geom
        )
        eq = _eq28_expected(acc.T, plan.plane, geom)
        steady["eq28"] = {
            variant: {"F": [_c(v) for v in F], "M": [_c(v) for v in M]}
            for variant, (F, M) in eq.items()
        }
    crit = dict(zip(("xz", "yz"), _critical_speeds(wheel, system), strict=True))
    span = (n - 1) / rig.fs_hz
    return {
        "kind": plan.kind,
        "system": plan.system,
        "configuration": plan.configuration,
        "plane": plan.plane,
        "speed_rpm": plan.speed_rpm,
        "speed_start_rpm": plan.speed_start_rpm,
        "speed_end_rpm": plan.speed_end_rpm,
        "sweep_rate_rpm_s": _r(plan.sweep_rate_rpm_s),
        "file": plan.file,
        "format": plan.fmt,
        "fs_hz": rig.fs_hz,
        "n_samples": n,
        "duration_s": plan.duration_s,
        "added_mass_kg": plan.added_mass_kg,
        "added_mass_radius_m": plan.added_mass_radius_m,
        "speed_law": "linear: spin_hz(t) = true_start_hz + accel_hz_s * t, t = i / fs_hz; the "
        "last sample (t = (n_samples - 1) / fs_hz) at true_end_hz",
        "true_start_hz": _r(sig.speed_start_hz),
        "true_end_hz": _r(sig.speed_end_hz),
        "true_start_rpm": _r(sig.speed_start_hz * 60.0),
        "true_end_rpm": _r(sig.speed_end_hz * 60.0),
        "accel_hz_s": _r(sig.accel_hz_s),
        "accel_rpm_s": _r(sig.accel_hz_s * 60.0),
        "record_span_s": _r(span),
        "spin_angle_at_t0_rad": _r(sig.psi0),
        "spin_angle_law": "psi(t) = psi0 + 2 pi (true_start_hz t + accel_hz_s t^2 / 2)",
        "first_tacho_edge_s": _r(sig.pulse_times_s[0]) if sig.pulse_times_s.size else None,
        "n_tacho_pulses": int(sig.pulse_times_s.size),
        "integration": {
            "method": "RK4 on the first-order form of the wheel model, Omega(t) exact at each "
            "stage, started from the steady state at the first speed "
            "(mvtest.model.transient.sweep_response)",
            "substeps_per_sample": sig.substeps,
        },
        "steady_critical_speed_rpm": {k: _opt(v) for k, v in crit.items()},
        "steady_state_1x": steady,
    }


# ---- manifest ------------------------------------------------------------------------------


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(_r(v))
    return json.dumps(str(v))


def _inline(d: dict[str, Any]) -> str:
    return "{ " + ", ".join(f"{k} = {_toml_value(v)}" for k, v in d.items()) + " }"


def _manifest(
    plans: Sequence[RunPlan], rig: RigConfig, geom: ph.Geometry, name: str, description: str
) -> tuple[str, str | None]:
    """Text of campaign.toml and of runs.csv (None when no run is in the table)."""
    L = [
        "# Simulated microvibration campaign written by `mvtest simulate` (docs/simulator.md).",
        "# Ground truth: truth.json. Schema: docs/manifest.md.",
        "",
        "[campaign]",
        f"name = {_toml_value(name)}",
        f"description = {_toml_value(description)}",
        "min_resolution_hz = 0.5",
        "spin_tolerance = 0.05",
        "",
        "[rig.seismic]",
    ]
    L += [f"{k} = {_toml_value(float(v))}" for k, v in geom.manifest_dict().items()]
    k = rig.kistler
    L += [
        "",
        "[rig.kistler]",
        'type = "9253B12"',
        f"a_m = {_toml_value(k.a_m)}",
        f"b_m = {_toml_value(k.b_m)}",
        f"az0_m = {_toml_value(k.az0_m)}  # Kistler's sign: z down, the top surface above the "
        "force plane",
        "",
        "[channels.seismic]",
    ]
    for nm in ph.ACCEL_NAMES:
        a = rig.accelerometers[nm]
        spec: dict[str, Any] = {
            "source": nm,
            "quantity": "acceleration",
            "axis": "y" if nm in ("a1", "a2") else "z",
            "sensitivity": a.sensitivity_mV_per_g,
            "sensitivity_unit": "mV/g",
            "raw_unit": "V",
        }
        if a.sign == -1:
            spec["sign"] = -1
        L.append(f"{nm} = {_inline(spec)}")
    L.append(
        "tacho = "
        + _inline(
            {
                "source": "tacho",
                "quantity": "tacho",
                "sensitivity": 1.0,
                "sensitivity_unit": "V/V",
                "raw_unit": "V",
                "optional": True,
            }
        )
    )
    L += ["", "[channels.kistler]"]
    for nm, src in _KISTLER_SOURCES.items():
        sens = k.sensitivity_z_pC_per_N if nm.startswith("fz") else k.sensitivity_xy_pC_per_N
        L.append(
            f"{nm} = "
            + _inline(
                {
                    "source": src,
                    "quantity": "force",
                    "axis": nm[1],
                    "sensitivity": sens,
                    "sensitivity_unit": "pC/N",
                    "raw_unit": "pC",
                }
            )
        )
    blocks = [p for p in plans if p.form == "block"]
    table = [p for p in plans if p.form == "table"]
    pattern = [p for p in plans if p.form == "pattern"]
    for p in blocks:
        L += [
            "",
            "[[runs]]",
            f"id = {_toml_value(p.run_id)}",
            f"file = {_toml_value(p.file)}",
            f"kind = {_toml_value(p.kind)}",
            f"system = {_toml_value(p.system)}",
        ]
        if p.kind == "sweep":  # no single speed: the record's start and end speeds
            L += [
                f"speed_start_rpm = {_toml_value(p.speed_start_rpm)}",
                f"speed_end_rpm = {_toml_value(p.speed_end_rpm)}",
            ]
        else:
            L.append(f"speed_rpm = {_toml_value(p.speed_rpm)}")
        if p.plane:
            L.append(f"plane = {_toml_value(p.plane)}")
        L += [
            f"configuration = {_toml_value(p.configuration)}",
            f"added_mass_kg = {_toml_value(p.added_mass_kg)}",
            f"added_mass_radius_m = {_toml_value(p.added_mass_radius_m)}",
            f"repeat = {p.repeat}",
            f"fs_hz = {_toml_value(rig.fs_hz)}",
        ]
    csv_text = None
    if table:
        L += ["", "[[run_tables]]", 'file = "runs.csv"']
        rows = [",".join(_TABLE_COLUMNS)]
        for p in table:
            vals = (
                p.run_id,
                p.file,
                p.kind,
                p.system,
                f"{p.speed_rpm:g}",
                p.plane,
                p.configuration,
                repr(_r(p.added_mass_kg)),
                repr(_r(p.added_mass_radius_m)),
                str(p.repeat),
                f"{rig.fs_hz:g}",
            )
            rows.append(",".join(vals))
        csv_text = "\n".join(rows) + "\n"
    if pattern:
        L += [
            "",
            "[[run_patterns]]",
            'glob = "raw/flex-{plane}-{speed_rpm}rpm-r{repeat}.tdms"',
            'id = "flex-{plane}-{speed_rpm}-r{repeat}"',
            'kind = "spin"',
            'system = "seismic"',
            'configuration = "flexible"',
            "added_mass_kg = 0.0",
            "added_mass_radius_m = 0.0",
            f"fs_hz = {_toml_value(rig.fs_hz)}",
        ]
    return "\n".join(L) + "\n", csv_text


# ---- the campaign --------------------------------------------------------------------------


def _prepare_out(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{out}: exists and is not a folder")
    if out.is_dir() and any(out.iterdir()):
        truth = out / "truth.json"
        try:
            ours = json.loads(truth.read_text(encoding="utf-8")).get("format") == TRUTH_FORMAT
        except (OSError, ValueError, AttributeError):
            ours = False
        if not ours:
            raise ConfigError(
                f"{out}: folder is not empty and holds no simulated campaign (no truth.json "
                "of mvtest simulate); choose a new or empty folder"
            )
        # a previous simulation: replace it entirely, so no stale raw file survives
        for child in ("raw",):
            shutil.rmtree(out / child, ignore_errors=True)
        for child in ("campaign.toml", "runs.csv", "truth.json"):
            (out / child).unlink(missing_ok=True)
    (out / "raw").mkdir(parents=True, exist_ok=True)


def simulate_campaign(
    out_dir: str | Path,
    *,
    seed: int = 1,
    preset: str = "small",
    model_config: str | Path | None = None,
    rig_config: str | Path | None = None,
    only: Sequence[str] | None = None,
    progress: Callable[[int, int, str], None] | None = None,
    sweep: str = "coast-down",
    sweep_rate_rpm_s: float | None = None,
) -> SimulationSummary:
    """Simulate a campaign into ``out_dir``.

    Parameters
    ----------
    out_dir : path
        Target folder: new, empty, or a previous simulation (replaced entirely).
    seed : int
        Seed; the same seed, preset and configs give byte-identical files.
    preset : {'small', 'full'}
        See :func:`mvtest.simulate.plan.campaign_plan`.
    model_config : path, optional
        Wheel model config of the flexible wheel (default: the rig description's
        ``flexible_wheel``). It needs a ``[seismic]`` table.
    rig_config : path, optional
        Rig description (default: :func:`default_rig_path`).
    only : sequence of str, optional
        Simulate only these run ids of the preset (tests); the manifest lists only them.
    progress : callable, optional
        ``progress(done, total, run_id)`` after each run.
    sweep : {'coast-down', 'run-up', 'none'}
        The speed sweeps' direction (one per plane, flexible wheel on the seismic mass), or no
        sweep runs (:func:`mvtest.simulate.plan.campaign_plan`).
    sweep_rate_rpm_s : float, optional
        Their rate, rpm/s (default: the preset's).

    Returns
    -------
    SimulationSummary

    Raises
    ------
    ConfigError
        Unreadable configs, a wheel without seismic mass, an unknown preset or run id, or an
        output folder that is neither empty nor a previous simulation.
    """
    rig = load_rig_config(rig_config if rig_config is not None else default_rig_path())
    wheel_path = Path(model_config) if model_config is not None else rig.flexible_wheel
    flex = load_wheel_config(wheel_path)
    if flex.seismic is None:
        raise ConfigError(
            f"{wheel_path}: the simulator needs a [seismic] table (Mc, Icxx, Icyy, l)"
        )
    wheels = _wheels(flex, rig)
    geom = ph.rig_geometry(flex, rig)
    plans = campaign_plan(
        preset,
        mdf_mass_kg=rig.mdf_sweep.added_mass_kg,
        mdf_radius_m=rig.mdf_sweep.radius_m,
        accel_mass_kg=rig.accel_sweep.added_mass_kg,
        accel_radius_m=rig.accel_sweep.radius_m,
        sweep=sweep,
        sweep_rate_rpm_s=sweep_rate_rpm_s,
    )
    if only is not None:
        known = {p.run_id for p in plans}
        missing = [r for r in only if r not in known]
        if missing:
            raise ConfigError(f"preset {preset}: no run(s) {', '.join(missing)}")
        wanted = set(only)
        plans = [p for p in plans if p.run_id in wanted]
    out = Path(out_dir)
    _prepare_out(out)

    t_start = dt.datetime.fromisoformat(rig.start_time)
    truth_runs: dict[str, Any] = {}
    kinds: dict[str, int] = {}
    for i, plan in enumerate(plans):
        rng = _run_rng(seed, plan.run_id)
        seismic = plan.system == "seismic"
        start = t_start + dt.timedelta(seconds=plan.index * rig.run_interval_s)
        if plan.kind == "sweep":
            wheel = wheels[plan.configuration]
            sw = _simulate_sweep(plan, wheel, rig, geom if seismic else None, rng)
            _write_run(out, plan, sw, rig, start, seed)
            truth_runs[plan.run_id] = _sweep_truth(plan, sw, wheel, rig, geom)
            key = f"{plan.kind}/{plan.system}/{plan.configuration}"
            kinds[key] = kinds.get(key, 0) + 1
            if progress is not None:
                progress(i + 1, len(plans), plan.run_id)
            continue
        spin = _spin_hz(plan, rig, rng)
        sig = ph.synthesize_run(
            wheels[plan.configuration],
            "coupled" if seismic else "grounded",
            plan.kind,
            plan.plane,
            spin,
            rig,
            "flexible" if plan.configuration == "flexible" else "rigid",
            geom if seismic else None,
            plan.duration_s,
            rng,
        )
        _write_run(out, plan, sig, rig, start, seed)
        truth_runs[plan.run_id] = _run_truth(plan, sig, rig, geom if seismic else None)
        key = f"{plan.kind}/{plan.system}/{plan.configuration}"
        kinds[key] = kinds.get(key, 0) + 1
        if progress is not None:
            progress(i + 1, len(plans), plan.run_id)

    name = f"simulated-{preset}-seed{seed}"
    description = (
        f"mvtest simulate --seed {seed} --preset {preset}: {flex.name} on the "
        f"seismic mass and on a Kistler 9253B12 table (rig {rig.name})"
    )
    manifest, table = _manifest(plans, rig, geom, name, description)
    (out / "campaign.toml").write_text(manifest, encoding="utf-8")
    if table is not None:
        (out / "runs.csv").write_text(table, encoding="utf-8")
    truth = _truth(flex, wheel_path, rig, wheels, geom, seed, preset, truth_runs)
    (out / "truth.json").write_text(json.dumps(truth, indent=1) + "\n", encoding="utf-8")
    size = sum(f.stat().st_size for f in out.rglob("*") if f.is_file())
    return SimulationSummary(
        out_dir=out,
        manifest=out / "campaign.toml",
        truth=out / "truth.json",
        n_runs=len(plans),
        bytes_written=size,
        kinds=dict(sorted(kinds.items())),
    )


def _truth(
    flex: WheelParams,
    wheel_path: Path,
    rig: RigConfig,
    wheels: dict[str, WheelParams],
    geom: ph.Geometry,
    seed: int,
    preset: str,
    runs: dict[str, Any],
) -> dict[str, Any]:
    models: dict[str, Any] = {"seismic": {}, "kistler": {}}
    for cfg, p in wheels.items():
        for system, label in (("coupled", "seismic"), ("grounded", "kistler")):
            if system == "grounded" and cfg != "flexible":
                continue  # only the flexible wheel is on the Kistler table
            hs = rig.harmonics["flexible" if cfg == "flexible" else "rigid"]
            g_or_none = geom if system == "coupled" else None
            entry = {
                "wheel": _rdict(p.to_dict(per_axis=True)),
                "model_system": system,
                "critical_speed_rpm": dict(
                    zip(("xz", "yz"), map(_opt, _critical_speeds(p, system)), strict=True)
                ),
                "standstill_hz": {
                    k: [_r(v) for v in vs]
                    for k, vs in ph.flywheel_plane_frequencies(p, system).items()
                },
                "harmonic_model": [
                    {
                        "order": 1.0,
                        "C_N_s2": _r(p.static_unbalance),
                        "source": "static imbalance ms*rs + me*re (kg m)",
                        "read_as": "Eq. 28 whole-system (seismic) / interface force (Kistler)",
                        "applies_below_rpm": _transmissibility_limit(p, system, 1.0, g_or_none),
                    }
                ]
                + [
                    {
                        "order": h,
                        "C_N_s2": _r(C),
                        "phase_deg": phd,
                        "source": "motor/bearing force on the flywheel, forward-rotating",
                        "read_as": "Eq. 28 whole-system (seismic) / interface force (Kistler)",
                        "applies_below_rpm": _transmissibility_limit(p, system, h, g_or_none),
                    }
                    for h, C, phd in zip(hs.orders, hs.C_N_s2, hs.phase_deg, strict=True)
                ],
            }
            models[label][cfg] = entry
    mdf = rig.mdf_sweep
    mdf_runs = sorted(
        (r for r in runs.values() if r["configuration"] == "rigid-mdf"),
        key=lambda r: r["speed_rpm"],
    )
    noise = _noise_truth(rig, geom)
    gF_sys = noise["eq28"]["system"]["force_gain_kg"]
    nz = rig.noise
    sweep = []
    for r in mdf_runs:
        f = r["spin_hz"]
        asd = (
            float(
                ph.accel_asd(np.array([f]), nz.accel_asd_m_s2_rtHz, nz.corner_hz, nz.highpass_hz)[0]
            )
            if f > 0
            else None
        )
        fy = next((h["loads"]["Fy"] for h in r["harmonics"] if h["order"] == 1.0), [0.0, 0.0])
        sweep.append(
            {
                "speed_rpm": r["speed_rpm"],
                "spin_hz": f,
                "line_Fy_N": _r(math.hypot(*fy)),
                "force_noise_asd_at_line_N_rtHz": _r(gF_sys * asd) if asd else None,
            }
        )
    return {
        "format": TRUTH_FORMAT,
        "generator": {
            "command": f"mvtest simulate OUT --seed {seed} --preset {preset}",
            "seed": seed,
            "preset": preset,
            "mvtest_version": mvtest.__version__,
        },
        "conventions": {
            "units": "SI (N, N m, m/s^2, Hz, rad/s, kg, m); rpm only in *_rpm keys",
            "complex": "[re, im] of A in Re(A exp(i h psi(t))); psi = spin angle, 0 at the "
            "tacho's rising edge (50 % crossing); psi(t) = psi0 + 2 pi spin_hz t",
            "loads": "Fx, Fy, Fz, Mx, My: load the wheel applies on the seismic mass (or the "
            "Kistler top surface) at the interface point, wheel frame",
            "planes": "yz run: rig lateral = wheel y, Eq. 28 gives (Fy, Mx); xz run: wheel "
            "turned 90 deg, rig lateral = wheel x, Eq. 28 gives (Fx, -My)",
            "kistler": "raw channels in Kistler's frame (z down into the table; x_K = x, "
            "y_K = -y, z_K = -z of the wheel frame); az0_m signed as Kistler prints it "
            "(negative: the top surface lies above the force plane); the loads above are at "
            "the top surface, wheel frame",
            "accelerations": "a1..a4 physical accelerations along the sensors' axes (rig y, "
            "z), before sign and sensitivity",
        },
        "models_used": {
            "flexible_wheel_config": wheel_path.name,
            "rig_config": rig.path.name if rig.path else None,
            "rigid_wheel": "derived in code from the flexible wheel "
            "(mvtest.simulate.physics.derive_rigid_wheel)",
            "rigid_derivation": _rdict(dataclasses.asdict(rig.rigid)),
        },
        "rig": {
            "seismic": _rdict(geom.manifest_dict()),
            "accelerometer_heights_above_body_cm_m": {
                "a1": _r(geom.z1),
                "a2": _r(geom.z2),
                "a3": _r(geom.z2),
                "a4": _r(geom.z2),
            },
            "sensitivities_mV_per_g": {
                k: v.sensitivity_mV_per_g for k, v in rig.accelerometers.items()
            },
            "signs": {k: v.sign for k, v in rig.accelerometers.items()},
            "kistler": {
                "type": "9253B12",
                "a_m": rig.kistler.a_m,
                "b_m": rig.kistler.b_m,
                "az0_m": rig.kistler.az0_m,
                "sensitivity_xy_pC_per_N": rig.kistler.sensitivity_xy_pC_per_N,
                "sensitivity_z_pC_per_N": rig.kistler.sensitivity_z_pC_per_N,
            },
            "fs_hz": rig.fs_hz,
            "anti_alias_edge_hz": ph.AA_FRACTION * rig.fs_hz,
            "tacho_high_V": rig.tacho_high_V,
            "standard_gravity_m_s2": STANDARD_GRAVITY,
        },
        "models": models,
        "speed_sweeps": _sweeps_summary(runs),
        "noise": noise,
        "min_detectable_sweep": {
            "configuration": "rigid-mdf",
            "plane": "yz",
            "added_mass_kg": mdf.added_mass_kg,
            "radius_m": mdf.radius_m,
            "imbalance_kg_m": _r(mdf.added_mass_kg * mdf.radius_m),
            "residual_imbalance_kg_m": 0.0,
            "note": "flywheel balanced before the sweep; line force = imbalance * (2 pi spin_hz)^2",
            "speeds": sweep,
        },
        "acceleration_sweep": {
            "configuration": "rigid-accel",
            "plane": "yz",
            "added_mass_kg": rig.accel_sweep.added_mass_kg,
            "radius_m": rig.accel_sweep.radius_m,
            "height_above_system_cm_m": _r(flex.seismic.l + flex.d - geom.e),
            "residual_imbalance_kg_m": 0.0,
        },
        "runs": runs,
    }


def _sweeps_summary(runs: dict[str, Any]) -> dict[str, Any]:
    """The sweep runs in one place: ids, speed law, rates and the steady-state critical speeds."""
    sweeps = {rid: r for rid, r in runs.items() if r["kind"] == "sweep"}
    return {
        "runs": sorted(sweeps),
        "speed_law": "linear in speed (constant rate); per run: speed_law, true_start_hz, "
        "accel_hz_s, spin_angle_at_t0_rad",
        "response": "transient, by time integration of the wheel model (RK4; "
        "mvtest.model.transient.sweep_response), imbalance with its dOmega/dt term; "
        "steady_state_1x per run: the steady-state 1x at the run's speeds (the quasi-steady "
        "reference; a fast sweep's peak comes later and lower)",
        "per_run": {
            rid: {
                "plane": r["plane"],
                "configuration": r["configuration"],
                "speed_start_rpm": r["speed_start_rpm"],
                "speed_end_rpm": r["speed_end_rpm"],
                "sweep_rate_rpm_s": r["sweep_rate_rpm_s"],
                "steady_critical_speed_rpm": r["steady_critical_speed_rpm"],
            }
            for rid, r in sorted(sweeps.items())
        },
    }


def _opt(v: float | None) -> float | None:
    return None if v is None else _r(v)
