"""Identify the wheel model from a reduced campaign (``mvtest model fit --from-store``).

This module sits above both :mod:`mvtest.model` (physics, which knows nothing of files) and the
reduce stage (which wrote the tables): it reads ``STORE/reduced/*.csv`` with the :mod:`csv`
module, turns them into the measured-data set of :func:`mvtest.model.fit_parameters`, fits,
and writes the identified wheel config.

What is read (configurations the model describes, default ``flexible``):

* ``harmonics.csv``, order 1, spin runs, quantities Fx, Fy, Mx, My with ``snr_db`` ≥
  ``min_snr_db``: the 1× interface load against the measured spin speed (``spin_hz``·60).
  Seismic runs are scored against the coupled model (wheel on the seismic mass), Kistler runs
  against the grounded one. σ = √(noise_amplitude² + (``rel_floor``·amplitude)²); the complex
  amplitude is used where ``phase_ref = tacho`` (the model's spin angle 0 is the tacho edge),
  the amplitude alone otherwise (a Kistler run's first-sample phase is arbitrary).
* ``campbell_test.csv``: standstill and spin-run spectral peaks that are not on a harmonic line
  and lie within ``campbell_match_rel`` of an a-priori model frequency of their kind (Fz →
  axial, lateral loads → the whirl modes) — the others are noise peaks. σ =
  ``campbell_rel_sigma`` × frequency (a PSD peak of a well-damped mode is broad).

Seismic loads computed with ``--inertia system`` are not the interface load (on a soft
suspension they read ~25 % high, docs/reduced.md); they are left out of the fit (with a note)
unless ``system_inertia="use"``.
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mvtest.errors import ConfigError, StoreError
from mvtest.io.tempfiles import temp_name

__all__ = [
    "IDENTIFIED_CONFIG_NAME",
    "IdentifyResult",
    "identify_from_store",
    "measured_from_reduced",
]

#: Where ``mvtest pipeline`` writes the identified wheel config (under ``STORE/reduced/``).
IDENTIFIED_CONFIG_NAME = "identified-wheel.toml"
_SYSTEM_MODEL = {"seismic": "coupled", "kistler": "grounded"}
_LATERAL = ("Fx", "Fy", "Mx", "My")


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _float(v: str | None) -> float:
    try:
        return float(v) if v not in (None, "") else math.nan
    except ValueError:
        return math.nan


def _reduced_dir(store: str | os.PathLike[str]) -> Path:
    """``STORE/reduced`` (or ``store`` itself when it already holds the tables)."""
    root = Path(store)
    if not root.exists():
        raise StoreError(f"{root}: store does not exist")
    red = root if (root / "harmonics.csv").is_file() else root / "reduced"
    if not (red / "harmonics.csv").is_file():
        raise StoreError(f"{root}: no reduced results (harmonics.csv); run `mvtest reduce` first")
    return red


@dataclass
class _Collected:
    measured: dict[str, dict[str, Any]]
    counts: dict[str, int]
    notes: list[str] = field(default_factory=list)
    load_methods: list[str] = field(default_factory=list)


def measured_from_reduced(
    store: str | os.PathLike[str],
    a_priori: Any,
    *,
    configurations: tuple[str, ...] = ("flexible",),
    min_snr_db: float = 10.0,
    rel_floor: float = 0.01,
    campbell_match_rel: float = 0.10,
    campbell_rel_sigma: float = 0.03,
    system_inertia: str = "skip",
) -> _Collected:
    """Build the measured-data set of :func:`mvtest.model.fit_parameters` from reduced tables.

    Parameters
    ----------
    store : path-like
        Store directory (its ``reduced/``) or the reduced directory itself.
    a_priori : WheelParams
        The model used to tell mode peaks from noise peaks in ``campbell_test.csv``.
    configurations : tuple of str
        Configurations the model describes.
    min_snr_db : float
        Smallest 1× line SNR used, dB.
    rel_floor : float
        Relative σ added to the line's noise (model and calibration error), 1 = 100 %.
    campbell_match_rel : float
        A peak is used when within this fraction of a model frequency of its kind.
    campbell_rel_sigma : float
        Prior σ of a peak frequency, relative.
    system_inertia : {'skip', 'use'}
        What to do with seismic loads reduced with ``--inertia system``.

    Returns
    -------
    _Collected
        ``measured`` (the fit's input), ``counts`` per kind, ``notes``, ``load_methods``.

    Raises
    ------
    StoreError
        No reduced results.
    ConfigError
        Nothing of the configurations to fit, or a bad option.
    """
    if system_inertia not in ("skip", "use"):
        raise ConfigError(f"system_inertia must be 'skip' or 'use', got {system_inertia!r}")
    from mvtest.io.store import reading_results

    with reading_results(store):
        return _measured(
            store,
            a_priori,
            configurations=configurations,
            min_snr_db=min_snr_db,
            rel_floor=rel_floor,
            campbell_match_rel=campbell_match_rel,
            campbell_rel_sigma=campbell_rel_sigma,
            system_inertia=system_inertia,
        )


def _measured(
    store: str | os.PathLike[str],
    a_priori: Any,
    *,
    configurations: tuple[str, ...],
    min_snr_db: float,
    rel_floor: float,
    campbell_match_rel: float,
    campbell_rel_sigma: float,
    system_inertia: str,
) -> _Collected:
    """:func:`measured_from_reduced` with the locks held."""
    from mvtest.model import campbell
    from mvtest.model.fit import measured_from_dict

    red = _reduced_dir(store)
    cfgs = set(configurations)
    per: dict[str, dict[str, list]] = {}
    counts = {"response": 0, "response_phased": 0, "campbell": 0, "skipped_system_inertia": 0}
    notes: list[str] = []
    methods: set[str] = set()
    for r in _rows(red / "harmonics.csv"):
        if r.get("configuration") not in cfgs or r.get("kind", "spin") != "spin":
            continue
        if _float(r.get("order")) != 1.0 or r.get("quantity") not in _LATERAL:
            continue
        system = _SYSTEM_MODEL.get(r.get("system", ""))
        amp, snr = _float(r.get("amplitude")), _float(r.get("snr_db"))
        spin = _float(r.get("spin_hz"))
        if system is None or not (amp > 0 and spin > 0) or not (snr >= min_snr_db):
            continue
        method = r.get("load_method", "")
        methods.add(method)
        if method == "eq28-system" and system_inertia == "skip":
            counts["skipped_system_inertia"] += 1
            continue
        noise = _float(r.get("noise_amplitude"))
        sigma = math.hypot(noise if math.isfinite(noise) else 0.0, rel_floor * amp)
        phased = r.get("phase_ref") == "tacho" and math.isfinite(_float(r.get("phase_deg")))
        item = {
            "speed_rpm": spin * 60.0,
            "quantity": r["quantity"],
            "amplitude": amp,
            "phase_deg": _float(r.get("phase_deg")) if phased else None,
            "sigma": sigma,
            "label": f"{system}.{r['quantity']}@{r.get('run_id', '')}",
        }
        per.setdefault(system, {"response": [], "campbell": []})["response"].append(item)
        counts["response"] += 1
        counts["response_phased"] += int(phased)
    if counts["skipped_system_inertia"]:
        notes.append(
            f"{counts['skipped_system_inertia']} seismic 1x loads reduced with --inertia system"
            " (whole-system Eq. 28, ~25 % above the interface load on a soft suspension) left out;"
            " reduce with --inertia body to fit them"
        )
    camp_path = red / "campbell_test.csv"
    peaks = [
        r
        for r in (_rows(camp_path) if camp_path.is_file() else [])
        if r.get("configuration") in cfgs
        and r.get("harmonic_order", "") == ""
        and r.get("system") in _SYSTEM_MODEL
        and r.get("quantity") in (*_LATERAL, "Fz")
        and _float(r.get("frequency_hz")) > 0
        and _float(r.get("speed_rpm")) >= 0
    ]
    by_sys: dict[str, list[dict[str, str]]] = {}
    for r in peaks:
        by_sys.setdefault(_SYSTEM_MODEL[r["system"]], []).append(r)
    for system, rows in by_sys.items():
        if system == "coupled" and a_priori.seismic is None:
            continue
        speeds = sorted({_float(r["speed_rpm"]) for r in rows})
        cr = campbell(a_priori, speeds, system)
        for r in rows:
            kind = "axial" if r["quantity"] == "Fz" else "lateral"
            f = _float(r["frequency_hz"])
            model = cr.frequencies_hz[speeds.index(_float(r["speed_rpm"]))]
            cand = model[4:] if kind == "axial" else model[:4]
            if np.min(np.abs(cand - f)) > campbell_match_rel * f:
                continue
            per.setdefault(system, {"response": [], "campbell": []})["campbell"].append(
                {
                    "speed_rpm": _float(r["speed_rpm"]),
                    "frequency_hz": f,
                    "kind": kind,
                    "sigma_hz": campbell_rel_sigma * f,
                }
            )
            counts["campbell"] += 1
    measured = {s: {k: v for k, v in e.items() if v} for s, e in per.items()}
    measured = {s: e for s, e in measured.items() if e}
    if not any(e.get("response") for e in measured.values()):
        raise ConfigError(
            f"{red}: no 1x response of configuration(s) {', '.join(sorted(cfgs))} to fit"
            f" (order-1 Fx/Fy/Mx/My lines with snr_db >= {min_snr_db:g} of spin runs)"
        )
    return _Collected(
        measured=measured_from_dict(measured, source=str(red)),
        counts=counts,
        notes=notes,
        load_methods=sorted(m for m in methods if m),
    )


@dataclass
class IdentifyResult:
    """What :func:`identify_from_store` did.

    Attributes
    ----------
    fit : mvtest.model.FitResult
        The fit (parameters, ±1σ, identifiability, residuals).
    a_priori : WheelParams
        The starting model.
    counts : dict
        Items used per kind.
    notes : list of str
        What was left out and why.
    out : Path or None
        The identified config written.
    """

    fit: Any
    a_priori: Any
    counts: dict[str, int]
    notes: list[str]
    out: Path | None = None

    @property
    def identified(self) -> Any:
        """The identified :class:`~mvtest.model.WheelParams`."""
        return self.fit.params

    def to_dict(self) -> dict[str, Any]:
        """JSON-able summary (``mvtest model fit --from-store --json``; pipeline's ``identify``)."""
        return {
            "out": None if self.out is None else str(self.out),
            "counts": self.counts,
            "notes": self.notes,
            **self.fit.to_dict(),
        }


def _start_values(p: Any, free: tuple[str, ...], measured: dict[str, Any]) -> Any:
    """A start every free parameter can move from in log space (zeros are replaced).

    Zero damping starts at 5 % of critical, a zero imbalance from the slowest measured 1×
    force (F ≈ U Ω² well below resonance), the dynamic one at that times 1 cm.
    """
    changes: dict[str, float] = {}
    for ax in ("x", "y"):
        if f"ct_{ax}" in free and getattr(p, f"ct_{ax}") <= 0:
            changes[f"ct_{ax}"] = 0.1 * math.sqrt(getattr(p, f"kt_{ax}") * p.Mw)
        if f"cr_{ax}" in free and getattr(p, f"cr_{ax}") <= 0:
            changes[f"cr_{ax}"] = 0.1 * math.sqrt(getattr(p, f"kr_{ax}") * p.Ir)
    if "cz" in free and p.cz <= 0:
        changes["cz"] = 0.1 * math.sqrt(p.kz * p.Mw)
    forces = [
        it for e in measured.values() for it in e.get("response", []) if it["quantity"][0] == "F"
    ]
    slow = min(forces, key=lambda it: it["speed_rpm"]) if forces else None
    u0 = 1e-5
    if slow is not None:
        u0 = slow["amplitude"] / (slow["speed_rpm"] * math.pi / 30.0) ** 2
    if "ms" in free and p.ms <= 0:
        if p.rs <= 0:
            raise ConfigError(f"wheel {p.name}: rs must be > 0 to identify the static imbalance ms")
        changes["ms"] = u0 / p.rs
    if "md" in free and p.md <= 0:
        if p.rd <= 0 or p.h <= 0:
            raise ConfigError(
                f"wheel {p.name}: rd and h must be > 0 to identify the dynamic imbalance md"
            )
        changes["md"] = 0.01 * u0 / (2.0 * p.rd * p.h)
    return p.with_(**changes) if changes else p


def identify_from_store(
    store: str | os.PathLike[str],
    config: Any,
    *,
    out: str | os.PathLike[str] | None = None,
    free: tuple[str, ...] | None = None,
    configurations: tuple[str, ...] = ("flexible",),
    system_inertia: str = "skip",
    command: str = "",
) -> IdentifyResult:
    """Identify the wheel from a reduced store and (optionally) write the identified config.

    Parameters
    ----------
    store : path-like
        Store directory (``reduced/`` inside) or the reduced directory.
    config : path-like or WheelParams
        The a-priori wheel config: starting point, and every parameter not identified.
    out : path-like, optional
        Where to write the identified config (TOML, readable by ``load_wheel_config``).
    free : tuple of str, optional
        Parameters to identify (default :data:`mvtest.model.fit.DEFAULT_FREE_FROM_TEST`).
    configurations : tuple of str
        Configurations the model describes.
    system_inertia : {'skip', 'use'}
        Seismic loads reduced with ``--inertia system``: leave out (default) or fit as if
        they were the interface load.
    command : str
        The command line, for the config's header.

    Returns
    -------
    IdentifyResult
    """
    from mvtest.model import fit_parameters, load_wheel_config
    from mvtest.model.fit import DEFAULT_FREE_FROM_TEST

    p = config if not isinstance(config, str | os.PathLike) else load_wheel_config(config)
    free = tuple(free) if free else DEFAULT_FREE_FROM_TEST
    got = measured_from_reduced(
        store, p, configurations=configurations, system_inertia=system_inertia
    )
    start = _start_values(p, free, got.measured)
    fit = fit_parameters(start, got.measured, free=free)
    res = IdentifyResult(fit=fit, a_priori=p, counts=got.counts, notes=list(got.notes))
    if fit.unidentifiable:
        res.notes.append("not identifiable from these data: " + ", ".join(fit.unidentifiable))
    if fit.poorly_determined:
        res.notes.append("poorly determined (1 sigma > 50 %): " + ", ".join(fit.poorly_determined))
    if out is not None:
        out = Path(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        # through a temporary name: a reader (the report of `mvtest pipeline`, which may run
        # beside this) or a kill never sees half a config
        tmp = temp_name(out)
        try:
            tmp.write_text(_config_text(res, command), encoding="utf-8")
            os.replace(tmp, out)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        res.out = out
    return res


def _config_text(res: IdentifyResult, command: str) -> str:
    from dataclasses import replace

    from mvtest.model import wheel_config_toml

    fit = res.fit
    d = fit.derived()
    lines = [
        f"identified by `{command}`" if command else "identified by mvtest model fit --from-store",
        f"from {res.counts['response']} 1x loads ({res.counts['response_phased']} phased) and"
        f" {res.counts['campbell']} spectral peaks; a priori: {res.a_priori.name}",
        f"rank {fit.rank} of {len(fit.free)}"
        + (
            ": all free parameters identified"
            if not fit.unidentifiable
            else ": NOT identifiable: " + ", ".join(fit.unidentifiable)
        ),
        "damping ratios: "
        + ", ".join(
            f"{k[5:]} {v:.4f} +- {e:.1g}" for k, (v, e) in d.items() if k.startswith("zeta_")
        ),
        f"static unbalance {d['static_unbalance_kg_m'][0]:.4g} +- "
        f"{d['static_unbalance_kg_m'][1]:.2g} kg m, dynamic {d['dynamic_unbalance_kg_m2'][0]:.4g}"
        f" +- {d['dynamic_unbalance_kg_m2'][1]:.2g} kg m^2",
        *res.notes,
    ]
    notes: dict[str, str] = {}
    for f in fit.free:
        sg = fit.sigma[f]
        tag = "identified" if math.isfinite(sg) else "NOT identifiable (left at start)"
        keys = (f, f"{f}_x", f"{f}_y") if f in ("kt", "kr", "ct", "cr") else (f,)
        for k in keys:
            notes[k] = f"{tag} +- {sg:.3g}" if math.isfinite(sg) else tag
    for k in ("Mw", "Ir", "Iz", "d", "cz", "rs", "rd", "h", "me", "re"):
        notes.setdefault(k, "a priori")
    name = f"{res.a_priori.name} (identified)" if res.a_priori.name else "identified"
    return wheel_config_toml(replace(fit.params, name=name), header="\n".join(lines), notes=notes)
