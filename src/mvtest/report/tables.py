"""The report's tables: Table 1/2 equivalents (model against test) and the campaign tables.

Each builder returns a :class:`TableResult` whose ``data`` is tidy (SI, rpm only in ``*_rpm``
columns) and is written as ``<id>.csv``; the HTML shows it with display units.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from mvtest.report.data import ReducedResults
from mvtest.report.figures import is_rigid
from mvtest.report.modelctx import SYSTEM_OF_RIG, ModelContext, ModelUnavailable

#: Relative distance within which a test standstill peak is attributed to a model mode.
STANDSTILL_MATCH_REL = 0.2


@dataclass
class TableResult:
    """One report table.

    Attributes
    ----------
    id : str
        Stable identifier (file stem), e.g. ``"table1_standstill"``.
    section : str
        The report section it belongs to.
    title : str
        Caption title.
    caption : str
        What the columns are and where they come from.
    status : str
        ``"ok"`` or ``"missing: <why>"``.
    data : pandas.DataFrame or None
        The table.
    files : list[str]
        Paths written (filled in by the report builder).
    """

    id: str
    section: str
    title: str
    caption: str = ""
    status: str = "ok"
    data: pd.DataFrame | None = None
    files: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """Whether the table was produced."""
        return self.status == "ok"


def _missing(tid: str, section: str, title: str, why: str) -> TableResult:
    return TableResult(tid, section, title, status=f"missing: {why}")


def _pct(test: float, model: float) -> float:
    return 100.0 * (test - model) / model if model else float("nan")


#: Which model modes a test load's standstill peaks may be attributed to (as reduce's
#: ``mvtest.reduce.campaign.MODE_KIND_OF``): the axial force only to the axial mode, the lateral
#: loads only to the lateral (whirl) modes; other quantities to none.
MODE_KIND_OF: dict[str, str] = {
    "Fz": "axial",
    "Fx": "lateral",
    "Fy": "lateral",
    "Mx": "lateral",
    "My": "lateral",
}


def _configurations(pts: pd.DataFrame | None, rig: str) -> list[str]:
    """The configurations with standstill peaks on ``rig`` (sorted), or ``[""]`` if none."""
    if pts is None:
        return [""]
    cfgs = sorted({str(c) for c in pts.loc[pts["system"] == rig, "configuration"]})
    return cfgs or [""]


def _attribute(
    peaks: pd.DataFrame | None, modes: list[tuple[str, float, str]]
) -> dict[int, list[tuple[float, str]]]:
    """Test peaks → model mode index, by quantity: a peak goes to the nearest mode of its kind.

    ``modes`` are ``(name, frequency_hz, kind)``; a peak whose quantity has no kind, or whose
    nearest mode of that kind is further than :data:`STANDSTILL_MATCH_REL` (relative to the
    mode), is left out. Returns ``{mode index: [(frequency_hz, quantity), ...]}``.
    """
    out: dict[int, list[tuple[float, str]]] = {i: [] for i in range(len(modes))}
    if peaks is None:
        return out
    for f, q in zip(
        peaks["frequency_hz"].astype(float), peaks["quantity"].astype(str), strict=True
    ):
        kind = MODE_KIND_OF.get(q)
        cand = [i for i, m in enumerate(modes) if m[2] == kind]
        if not cand:
            continue
        i = min(cand, key=lambda j: abs(modes[j][1] - f))
        if abs(f - modes[i][1]) <= STANDSTILL_MATCH_REL * modes[i][1]:
            out[i].append((float(f), q))
    return out


def _standstill_row(system, name, fm, got, configuration) -> dict:
    ft = float(np.mean([f for f, _ in got])) if got else float("nan")
    return {
        "system": system,
        "mode": name,
        "model_hz": fm,
        "test_hz": ft,
        "n_test_peaks": len(got),
        "diff_hz": ft - fm,
        "diff_pct": _pct(ft, fm),
        "configuration": configuration,
        "test_quantities": ", ".join(sorted({q for _, q in got})),
    }


def table_standstill(r: ReducedResults, model: ModelContext | None) -> TableResult:
    """Table 1: standstill frequencies, model against test, difference in Hz and %.

    Test peaks (campbell_test.csv, kind ``standstill``) are attributed **by quantity**, per
    rig and configuration: an axial force peak (``Fz``) only to the axial mode, a lateral one
    (``Fx, Fy, Mx, My``) only to the nearest lateral mode — each within
    :data:`STANDSTILL_MATCH_REL` of it; the test value is the mean of the peaks attributed.
    Without a model config, the model match that ``reduce --model`` stored (made by the same
    rule) is used.
    """
    tid, title = "table1_standstill", "Standstill natural frequencies, model against test"
    ct = r.table("campbell_test")
    pts = None
    if ct is not None:  # the model is the soft suspension: rigid-suspension peaks stay out
        pts = ct[(ct["kind"] == "standstill") & ~ct["configuration"].astype(str).map(is_rigid)]
        pts = pts.assign(configuration=pts["configuration"].fillna("").astype(str))
        pts = pts if not pts.empty else None
    rows = []
    notes = []
    if model is not None:
        for rig, system in (("kistler", "grounded"), ("seismic", "coupled")):
            try:
                ss = model.standstill(system)
            except ModelUnavailable as exc:
                notes.append(f"{system}: {exc}")
                continue
            lat = sorted(float(x) for x in ss["lateral"])
            # at standstill the forward/backward pairs coincide: one row per pair
            modes = [
                ("lateral, lower pair (backward + forward)", 0.5 * (lat[0] + lat[1]), "lateral"),
                ("lateral, upper pair (backward + forward)", 0.5 * (lat[2] + lat[3]), "lateral"),
                ("axial", float(ss["axial"]), "axial"),
            ]
            for cfg in _configurations(pts, rig):
                sp = None
                if pts is not None:
                    sp = pts[(pts["system"] == rig) & (pts["configuration"] == cfg)]
                assigned = _attribute(sp, modes)
                for i, (name, fm, _kind) in enumerate(modes):
                    rows.append(_standstill_row(system, name, fm, assigned[i], cfg))
    elif (
        pts is not None
        and "model_frequency_hz" in pts.columns
        and pts["model_frequency_hz"].notna().any()
    ):
        p = pts[pts["model_frequency_hz"].notna()]
        for (rig, cfg, mode), g in p.groupby(["system", "configuration", "model_mode"]):
            fm = float(g["model_frequency_hz"].astype(float).mean())
            got = list(zip(g["frequency_hz"].astype(float), g["quantity"].astype(str), strict=True))
            rows.append(
                _standstill_row(SYSTEM_OF_RIG.get(str(rig), str(rig)), str(mode), fm, got, cfg)
            )
        notes.append("model values: the match stored by `mvtest reduce --model`")
    else:
        why = "no model config given (--model) and campbell_test.csv has no model match"
        if pts is None:
            why = (
                "no model config given (--model) and campbell_test.csv has no standstill "
                "peaks of a soft-suspension configuration"
            )
        return _missing(tid, "campbell", title, why)
    _identified_standstill(rows, model, notes)
    if not rows:
        return _missing(tid, "campbell", title, "; ".join(notes) or "no model frequencies")
    if pts is None:
        notes.append(
            "campbell_test.csv has no standstill peaks of a soft-suspension "
            "configuration: test column empty"
        )
    cap = (
        "Model standstill frequencies (the forward/backward pairs coincide at 0 rpm) and the "
        "mean of the test standstill peaks attributed to each, per rig and configuration, by "
        "quantity: axial force (Fz) peaks to the axial mode only, lateral (Fx, Fy, Mx, My) "
        f"peaks to the nearest lateral mode only, within {STANDSTILL_MATCH_REL:.0%} of it; "
        "difference = test − model."
    )
    if notes:
        cap += " " + "; ".join(notes) + "."
    return TableResult(tid, "campbell", title, cap, "ok", pd.DataFrame(rows))


def _pm(value: float, sigma: float) -> str:
    """``3598 ± 3`` (rpm, whole numbers; the σ alone when the value has none)."""
    if not np.isfinite(value):
        return ""
    return f"{value:.0f} ± {sigma:.0f}" if np.isfinite(sigma) else f"{value:.0f}"


def table_critical(r: ReducedResults, model: ModelContext | None) -> TableResult:
    """Table 2: synchronous critical speeds per axis, model against test (rpm, Hz, %).

    One row per system (grounded: Kistler table, coupled: seismic mass), configuration and axis
    (x = Fx in the xz plane, y = Fy in the yz plane), as the paper lays Table 2 out. The test
    value is the peak of the single-mode fit of ``critical_speeds.csv`` with its 1σ
    (``test_sigma_rpm``; ``test`` shows ``value ± σ``). The model value of a test row is the
    model's 1× critical speed nearest to it — of the row's axis when the model gives one per axis
    (an ``axis`` attribute), else any (an isotropic model has the same for both).
    """
    tid, title = "table2_critical_speeds", "Synchronous critical speeds, model against test"
    cs = r.table("critical_speeds")
    if cs is not None:
        cs = cs[~cs["configuration"].astype(str).map(is_rigid) & cs["quantity"].isin(["Fx", "Fy"])]
        # the axis of a row is its force: Fx is the x axis (xz plane), Fy the y axis (yz plane)
        cs = cs[(cs["quantity"] == "Fx") == (cs["plane"] == "xz")]
        if cs.empty:
            cs = None
    if cs is None and model is None:
        return _missing(
            tid,
            "fundamental",
            title,
            "no critical_speeds.csv rows for a soft suspension and no model config",
        )
    rows = []
    notes = []
    model_cs: dict[str, list[Any]] = {}
    if model is not None:
        for system in ("grounded", "coupled"):
            try:
                model_cs[system] = sorted(
                    model.critical_speeds(system), key=lambda c: float(c.speed_rpm)
                )
            except ModelUnavailable as exc:
                notes.append(f"{system}: {exc}")
    seen = set()
    if cs is not None:
        for _, row in cs.iterrows():
            system = SYSTEM_OF_RIG.get(str(row["system"]), str(row["system"]))
            axis = "x" if row["plane"] == "xz" else "y"
            t = float(row["critical_speed_rpm"])
            sig = float(row.get("critical_speed_sigma_rpm", np.nan))
            cands = model_cs.get(system, [])
            per_axis = [c for c in cands if getattr(c, "axis", None) == axis]
            mlist = [float(c.speed_rpm) for c in (per_axis or cands)]
            m = min(mlist, key=lambda v: abs(v - t)) if mlist and np.isfinite(t) else np.nan
            rows.append(
                {
                    "system": system,
                    "configuration": str(row["configuration"]),
                    "axis": axis,
                    "plane": str(row["plane"]),
                    "quantity": str(row["quantity"]),
                    "model_rpm": m,
                    "test_rpm": t,
                    "test_sigma_rpm": sig,
                    "test": _pm(t, sig),
                    "diff_rpm": t - m,
                    "diff_hz": (t - m) / 60.0,
                    "diff_pct": _pct(t, m),
                    "test_method": str(row.get("method", "")),
                    "_source": _row_source(row),
                    "_run_id": str(row.get("run_id", "") or "")
                    if _row_source(row) == "sweep"
                    else "",
                    "_uncompensated": _num(row, "uncompensated_critical_speed_rpm"),
                }
            )
            seen.add(system)
    for system, mlist in model_cs.items():
        if system in seen:
            continue
        for c in mlist:  # a model with no test counterpart is still listed (Table 2's theory)
            rows.append(
                {
                    "system": system,
                    "configuration": "",
                    "axis": getattr(c, "axis", None) or "x and y",
                    "plane": "",
                    "quantity": "",
                    "model_rpm": float(c.speed_rpm),
                    "test_rpm": np.nan,
                    "test_sigma_rpm": np.nan,
                    "test": "",
                    "diff_rpm": np.nan,
                    "diff_hz": np.nan,
                    "diff_pct": np.nan,
                    "test_method": "",
                }
            )
    _damped_critical(rows, model, notes)
    if not rows:
        return _missing(tid, "fundamental", title, "; ".join(notes) or "no critical speeds")
    for d in rows:  # the source columns after every other one (the contract only grows)
        d["source"] = d.pop("_source", "")
        d["test_run_id"] = d.pop("_run_id", "")
        d["test_uncompensated_rpm"] = d.pop("_uncompensated", np.nan)
    order = {"grounded": 0, "coupled": 1}  # the paper's order: grounded, then coupled
    # a sweep's row right after the ladder's of the same axis ("ladder" < "sweep")
    rows.sort(
        key=lambda d: (
            order.get(d["system"], 2),
            d["system"],
            d["configuration"],
            d["axis"],
            d["source"],
            d["test_run_id"],
        )
    )
    cap = (
        "Test critical speed per axis (x: Fx, xz plane; y: Fy, yz plane): the peak of a "
        "single-mode imbalance response fitted to the 1× force against speed, ± 1σ from the "
        "lines' noise (critical_speeds.csv; method 'parabolic-peak-1x' = too few speeds to fit, "
        "no σ), and the nearest 1× critical speed of the model; difference = test − model "
        "(its 1σ is the test's)."
    )
    if any(d["source"] == "sweep" for d in rows):
        cap += (
            " Rows of source 'sweep' come from a run-up or coast-down (test_run_id; method "
            "'sdof-fit-1x+sweep-rate'): the fitted peak corrected for the sweep rate, the "
            "peak as the sweep showed it in test_uncompensated_rpm; source 'ladder': the "
            "constant-speed runs."
        )
    if model is None:
        cap += " Model column empty: no model config given (--model)."
    if notes:
        cap += " " + "; ".join(notes) + "."
    return TableResult(tid, "fundamental", title, cap, "ok", pd.DataFrame(rows))


def _row_source(row: pd.Series) -> str:
    """``ladder`` or ``sweep`` (critical_speeds.csv ``source``; an older reduce: ladder)."""
    v = row.get("source", "ladder")
    return "ladder" if pd.isna(v) or str(v) == "" else str(v)


def _num(row: pd.Series, key: str) -> float:
    """A numeric field of a row, NaN when absent or empty."""
    try:
        return float(row[key]) if key in row.index else float("nan")
    except (TypeError, ValueError):
        return float("nan")


def _standstill_modes(ss: dict) -> dict[str, float]:
    lat = sorted(float(x) for x in ss["lateral"])
    return {
        "lateral, lower pair (backward + forward)": 0.5 * (lat[0] + lat[1]),
        "lateral, upper pair (backward + forward)": 0.5 * (lat[2] + lat[3]),
        "axial": float(ss["axial"]),
    }


def _identified_standstill(rows: list[dict], model: ModelContext | None, notes: list) -> None:
    """Model column of Table 1 for the identified model (``identified_hz``, after the rest)."""
    ident = getattr(model, "identified", None)
    if ident is None or not rows:
        return
    values: dict[str, dict[str, float]] = {}
    for system in {str(row["system"]) for row in rows}:
        try:
            values[system] = _standstill_modes(ident.standstill(system))
        except ModelUnavailable as exc:
            notes.append(f"identified model, {system}: {exc}")
    for row in rows:
        row["identified_hz"] = values.get(str(row["system"]), {}).get(row["mode"], np.nan)
    notes.append(f"identified_hz: the model identified from this test ({ident.path.name})")


def _damped_critical(rows: list[dict], model: ModelContext | None, notes: list) -> None:
    """Model columns of Table 2 per axis, after the others.

    ``model_damped_rpm``: the peak of the a-priori model's damped 1× force on the row's axis;
    ``identified_rpm``: the same of the identified model.
    """
    if model is None or not rows:
        return
    ident = getattr(model, "identified", None)
    if not hasattr(model, "damped_critical_speeds"):
        return
    for col, ctx in (("model_damped_rpm", model), ("identified_rpm", ident)):
        if ctx is None:
            continue
        peaks: dict[str, dict] = {}
        for system in {str(row["system"]) for row in rows}:
            try:
                peaks[system] = ctx.damped_critical_speeds(system)
            except ModelUnavailable as exc:
                notes.append(f"{col}, {system}: {exc}")
        for row in rows:
            pk = peaks.get(str(row["system"]), {})
            v = pk.get(str(row["axis"])) if str(row["axis"]) in ("x", "y") else None
            row[col] = float(v) if v is not None else np.nan
    notes.append(
        "model_damped_rpm: peak of the a-priori model's damped 1× force on that axis"
        + (
            f"; identified_rpm: the same of the model identified from this test ({ident.path.name})"
            if ident is not None
            else ""
        )
    )


def _copy_table(
    r: ReducedResults, name: str, tid: str, section: str, title: str, caption: str, why: str
) -> TableResult:
    df = r.table(name)
    if df is None:
        return _missing(tid, section, title, why)
    return TableResult(tid, section, title, caption, "ok", df.reset_index(drop=True))


def table_noise(r: ReducedResults, model: ModelContext | None) -> TableResult:
    """Background-noise rms per configuration, plane and quantity (noise.csv)."""
    return _copy_table(
        r,
        "noise",
        "table_noise_rms",
        "noise",
        "Background noise rms",
        "rms of the noise runs over the stated band (noise.csv).",
        "noise.csv is missing (the campaign has no noise runs?)",
    )


def table_min_detectable(r: ReducedResults, model: ModelContext | None) -> TableResult:
    """Minimum detectable load per configuration, plane and quantity (min_detectable.csv).

    ``amplitude`` is the minimum detectable load — the fitted law's ``|C| Ω²`` at the first
    detectable speed (``method = omega2-fit``), the number Fig. 9 marks — and ``run_amplitude``
    the single run's measured 1× line there; ``criterion`` says the test in words.
    """
    t = _copy_table(
        r,
        "min_detectable",
        "table_min_detectable",
        "min_detectable",
        "Minimum detectable load",
        "First sweep speed whose 1× line stands above the background noise and the minimum "
        "detectable load there: amplitude = the amplitude the criterion judged (the sweep's "
        "fitted law |C|·Ω² with method omega2-fit, as Fig. 9 marks it), run_amplitude = that "
        "run's own measured 1× line; criterion in words, threshold_db the SNR threshold "
        "20·log10(A/σ), σ = sqrt(2·N0/T), and threshold_welch_db the same threshold as a "
        "line-to-floor ratio (A²/2)/(N0·B) in the run's Welch PSD, = threshold_db − "
        "10·log10(T·B) (min_detectable.csv).",
        "min_detectable.csv is missing (no fine low-speed sweep reduced)",
    )
    if t.ok and t.data is not None and "criterion" in t.data.columns and len(t.data):
        crit = sorted({str(c) for c in t.data["criterion"]})
        t.caption += " Criterion: " + " | ".join(crit) + "."
    return t


def table_compare(r: ReducedResults, model: ModelContext | None) -> TableResult:
    """Band rms of the runs compared at one speed (compare.csv), beside Figs. 16-17."""
    return _copy_table(
        r,
        "compare",
        "table_compare_band_rms",
        "suspension",
        "Flexible against rigid: band rms at the comparison speed",
        "rms of the lateral loads of the runs nearest the comparison speed, per "
        "band, as reduce computed them (compare.csv).",
        "compare.csv is missing (reduce wrote no flexible-vs-rigid comparison)",
    )


def table_harmonic_model(r: ReducedResults, model: ModelContext | None) -> TableResult:
    """The empirical harmonic model F = C Ω² per order (harmonic_model.csv)."""
    return _copy_table(
        r,
        "harmonic_model",
        "table_harmonic_model",
        "harmonic_model",
        "Empirical harmonic model",
        "Coefficients C of F = C·Ω² (Ω in rad/s) at each harmonic order, fitted "
        "below the first critical speed (harmonic_model.csv).",
        "harmonic_model.csv is missing",
    )


def table_qa(r: ReducedResults, model: ModelContext | None) -> TableResult:
    """Per-run QA: every warning of every run, and the moment consistency figure."""
    from mvtest.report.summary import split_warnings

    tid, title = "table_qa_warnings", "Per-run QA warnings"
    runs = r.table("runs")
    if runs is None:
        return _missing(tid, "qa", title, "runs.csv is missing")
    rows = []
    for _, run in runs.iterrows():
        w = run.get("warnings", "")
        ws = split_warnings(w)  # split between warnings, never inside one's brackets
        mc = run.get("moment_consistency", np.nan)
        for s in ws:
            rows.append(
                {
                    "run_id": run["run_id"],
                    "kind": run["kind"],
                    "configuration": run["configuration"],
                    "plane": run["plane"],
                    "speed_rpm": run["speed_rpm"],
                    "moment_consistency": mc,
                    "warning": s,
                }
            )
    df = pd.DataFrame(
        rows,
        columns=[
            "run_id",
            "kind",
            "configuration",
            "plane",
            "speed_rpm",
            "moment_consistency",
            "warning",
        ],
    )
    cap = (
        f"{len(df)} warning(s) over {len(runs)} run(s) (runs.csv); moment_consistency is "
        f"the relative rms difference between the a3/a4 moment and Eq. 28's."
    )
    if df.empty:
        cap = f"No run of the {len(runs)} reduced carries a warning."
    return TableResult(tid, "qa", title, cap, "ok", df)


def table_sweeps(r: ReducedResults, model: ModelContext | None) -> TableResult | None:
    """The sweep runs: speed range, rate, speed source, critical speed as measured → corrected.

    One row per sweep run and lateral load with a sweep critical speed (critical_speeds.csv,
    ``source = sweep``; a run without one gets a row with its profile alone), beside the
    ladder's critical speed of the same rig, configuration, plane and load. ``flagged`` is
    ``yes`` when reduce judged the sweep-rate correction unreliable (``fit_note`` says why).
    None for a campaign without sweep runs: no table, no section.
    """
    from mvtest.report.figures.sweeps import SECTION, sweep_run_ids
    from mvtest.report.summary import natural_key

    ids = sweep_run_ids(r)
    if not ids:
        return None
    tid, title = "table_sweeps", "Sweep runs: speed profile and critical speeds"
    runs = r.table("runs")
    cs = r.table("critical_speeds")
    src = cs["source"].fillna("ladder").astype(str) if cs is not None and "source" in cs else None
    sweep_cs = cs[src == "sweep"] if src is not None else None
    ladder_cs = cs[src == "ladder"] if src is not None else cs
    if ladder_cs is not None and "main_ladder" in ladder_cs.columns:
        aux = ladder_cs["main_ladder"].astype(str).str.lower().isin(["false", "0", "0.0"])
        ladder_cs = ladder_cs[~aux]
    rows = []
    for rid in ids:
        run = None
        if runs is not None:
            sel = runs[runs["run_id"].astype(str) == rid]
            run = sel.iloc[0] if len(sel) else None
        rate = _num(run, "sweep_rate_rpm_s") if run is not None else np.nan
        base = {
            "run_id": rid,
            "system": str(run["system"]) if run is not None else "",
            "configuration": str(run["configuration"]) if run is not None else "",
            "plane": str(run["plane"]) if run is not None else "",
            "direction": ""
            if not np.isfinite(rate) or rate == 0
            else ("coast-down" if rate < 0 else "run-up"),
            "speed_start_rpm": _num(run, "speed_start_measured_rpm") if run is not None else np.nan,
            "speed_end_rpm": _num(run, "speed_end_measured_rpm") if run is not None else np.nan,
            "sweep_rate_rpm_s": rate,
            "speed_source": str(run.get("speed_source", "") or "") if run is not None else "",
            "speed_sigma_rpm": _num(run, "speed_sigma_rpm") if run is not None else np.nan,
        }
        mine = (
            sweep_cs[sweep_cs["run_id"].astype(str) == rid]
            if sweep_cs is not None and "run_id" in sweep_cs.columns
            else None
        )
        if mine is None or mine.empty:
            rows.append({**base, "quantity": "", "flagged": ""})
            continue
        for _, c in mine.iterrows():
            lad = np.nan, np.nan
            if ladder_cs is not None:
                m = ladder_cs[
                    (ladder_cs["system"].astype(str) == str(c["system"]))
                    & (ladder_cs["configuration"].astype(str) == str(c["configuration"]))
                    & (ladder_cs["plane"].astype(str) == str(c["plane"]))
                    & (ladder_cs["quantity"].astype(str) == str(c["quantity"]))
                ]
                if len(m):
                    lad = (
                        _num(m.iloc[0], "critical_speed_rpm"),
                        _num(m.iloc[0], "critical_speed_sigma_rpm"),
                    )
            v = _num(c, "critical_speed_rpm")
            reliable = str(c.get("sweep_correction_reliable", "")).lower() in ("true", "1", "1.0")
            note = c.get("fit_note", "")
            rows.append(
                {
                    **base,
                    "quantity": str(c["quantity"]),
                    "uncompensated_rpm": _num(c, "uncompensated_critical_speed_rpm"),
                    "uncompensated_sigma_rpm": _num(c, "uncompensated_sigma_rpm"),
                    "corrected_rpm": v,
                    "corrected_sigma_rpm": _num(c, "critical_speed_sigma_rpm"),
                    "shift_rpm": _num(c, "sweep_shift_rpm"),
                    "peak_ratio": _num(c, "sweep_peak_ratio"),
                    "rate_parameter": _num(c, "sweep_rate_parameter"),
                    "flagged": "no" if reliable else "yes",
                    "ladder_rpm": lad[0],
                    "ladder_sigma_rpm": lad[1],
                    "corrected_minus_ladder_rpm": v - lad[0],
                    "method": str(c.get("method", "")),
                    "fit_note": "" if pd.isna(note) else str(note),
                }
            )
    df = pd.DataFrame(rows)
    df = df.iloc[sorted(range(len(df)), key=lambda i: natural_key(str(df["run_id"].iloc[i])))]
    cap = (
        "Per sweep run (runs.csv): direction, the measured speed at start and end and the mean "
        "rate (rpm/s; < 0 a coast-down), where the speed came from (tacho, or the vibration's "
        "1× ridge) and its median 1σ; per lateral load (critical_speeds.csv, source sweep): the "
        "critical speed as the sweep shows it (uncompensated, the single-mode fit to the 1× "
        "track) and corrected for the sweep rate with the wheel's single-mode model (a "
        "coast-down shows the peak low, a run-up high), shift = uncompensated − corrected, "
        "peak ratio = the sweep's peak over the steady one, rate parameter γ = |dΩ/dt|/(ζωn)² "
        "(flagged: γ > 1 or no convergence, the correction then unreliable), beside the "
        "ladder's critical speed of the same rig, configuration and load."
    )
    return TableResult(tid, SECTION, title, cap, "ok", df.reset_index(drop=True))


BUILDERS = (
    table_standstill,
    table_critical,
    table_sweeps,
    table_noise,
    table_min_detectable,
    table_compare,
    table_harmonic_model,
    table_qa,
)


def build_tables(r: ReducedResults, model: ModelContext | None) -> list[TableResult]:
    """Every table, in the paper's order (a builder with nothing to say returns None)."""
    return [t for t in (b(r, model) for b in BUILDERS) if t is not None]


# ---- display: the tables as an engineer reads them (HTML and PDF; the CSVs stay SI) --------

#: Columns whose value is in the row's ``unit`` (N or N·m), shown in mN or mN·m.
ROW_UNIT_VALUES: tuple[str, ...] = (
    "amplitude",
    "rms",
    "noise_amplitude",
    "peak_amplitude",
    "run_amplitude",
    "fitted_amplitude",
    "rms_psd",
)
#: Display scale of an SI load unit: N -> mN, N·m -> mN·m.
ENGINEERING: dict[str, tuple[float, str]] = {
    "N": (1e3, "mN"),
    "N·m": (1e3, "mN·m"),
    "N m": (1e3, "mN·m"),
    "Nm": (1e3, "mN·m"),
}
#: Headers in words, by CSV column (others: the name's words, its unit suffix in brackets).
HEADERS: dict[str, str] = {
    "run_id": "Run",
    "kind": "Kind",
    "system": "System",
    "configuration": "Configuration",
    "plane": "Plane",
    "quantity": "Quantity",
    "unit": "Unit",
    "mode": "Mode",
    "model_hz": "Model (Hz)",
    "test_hz": "Test (Hz)",
    "identified_hz": "Identified model (Hz)",
    "n_test_peaks": "Test peaks",
    "diff_hz": "Test − model (Hz)",
    "diff_pct": "Test − model (%)",
    "diff_rpm": "Test − model (rpm)",
    "test_quantities": "Test quantities",
    "axis": "Axis",
    "model_rpm": "Model (rpm)",
    "test_rpm": "Test (rpm)",
    "test_sigma_rpm": "Test 1σ (rpm)",
    "test": "Test ± 1σ (rpm)",
    "test_method": "Test method",
    "model_damped_rpm": "Model, damped (rpm)",
    "identified_rpm": "Identified model (rpm)",
    "speed_rpm": "Speed (rpm)",
    "spin_hz": "Spin (Hz)",
    "amplitude": "Amplitude",
    "rms": "rms",
    "rms_psd": "rms from PSD",
    "noise_amplitude": "Noise amplitude",
    "run_amplitude": "Run's own line",
    "fitted_amplitude": "Fitted law",
    "snr_db": "SNR (dB)",
    "criterion": "Criterion",
    "band": "Band",
    "band_lo_hz": "Band from (Hz)",
    "band_hi_hz": "Band to (Hz)",
    "n_runs": "Runs",
    "order": "Order",
    "C": "C",
    "C_unit": "Unit of C",
    "max_speed_rpm": "Fitted up to (rpm)",
    "min_speed_rpm": "Fitted from (rpm)",
    "r2": "R²",
    "n_points": "Points",
    "moment_consistency": "Moment consistency",
    "warning": "Warning",
    "added_mass_kg": "Added mass (kg)",
    "threshold_db": "Threshold (dB)",
    "threshold_welch_db": "Threshold, Welch PSD (dB)",
    "law_chi2_per_dof": "Law χ²/dof",
    "speed_step_rpm": "Speed step (rpm)",
    "noise_runs": "Noise runs",
    "method": "Method",
    "median_snr_db": "Median SNR (dB)",
    "source": "Source",
    "test_run_id": "Test run",
    "test_uncompensated_rpm": "Sweep peak as measured (rpm)",
    "direction": "Direction",
    "speed_start_rpm": "Speed from (rpm)",
    "speed_end_rpm": "Speed to (rpm)",
    "sweep_rate_rpm_s": "Rate (rpm/s)",
    "speed_source": "Speed from",
    "speed_sigma_rpm": "Speed 1σ (rpm)",
    "uncompensated_rpm": "As measured (rpm)",
    "uncompensated_sigma_rpm": "As measured 1σ (rpm)",
    "corrected_rpm": "Corrected (rpm)",
    "corrected_sigma_rpm": "Corrected 1σ (rpm)",
    "shift_rpm": "Shift (rpm)",
    "peak_ratio": "Peak ratio",
    "rate_parameter": "Rate parameter γ",
    "flagged": "Flagged",
    "ladder_rpm": "Ladder (rpm)",
    "ladder_sigma_rpm": "Ladder 1σ (rpm)",
    "corrected_minus_ladder_rpm": "Corrected − ladder (rpm)",
    "bound": "Bound",
}
_SUFFIX_UNITS = (
    ("_rpm", "rpm"),
    ("_hz", "Hz"),
    ("_pct", "%"),
    ("_db", "dB"),
    ("_kg", "kg"),
    ("_deg", "°"),
    ("_s", "s"),
)
#: A text column this long, the same in every row, is said once under the table instead.
LONG_TEXT = 40


def header_words(col: str) -> str:
    """A CSV column's header in words, with its unit: ``speed_rpm`` -> ``Speed (rpm)``."""
    if col in HEADERS:
        return HEADERS[col]
    for suffix, unit in _SUFFIX_UNITS:
        if col.endswith(suffix) and len(col) > len(suffix):
            words = col[: -len(suffix)].replace("_", " ")
            return f"{words[:1].upper()}{words[1:]} ({unit})"
    words = col.replace("_", " ")
    return words[:1].upper() + words[1:]


def format_number(v: float) -> str:
    """A number for a table cell: 4 significant digits, whole numbers from 1000 on."""
    if not np.isfinite(v):
        return ""
    if v != 0 and abs(v) >= 1000:
        return f"{v:.0f}"
    return f"{v:.4g}"


@dataclass
class DisplayTable:
    """A table ready to show: header words, cell strings, alignment and notes.

    Attributes
    ----------
    headers : list of str
    rows : list of list of str
    numeric : list of bool
        Per column: right-aligned numbers (True) or left-aligned text.
    notes : list of str
        What is the same in every row (said once), and the unit conversion.
    """

    headers: list[str]
    rows: list[list[str]]
    numeric: list[bool]
    notes: list[str] = field(default_factory=list)


def display_table(df: pd.DataFrame) -> DisplayTable:
    """The SI table ``df`` in engineering units (mN, mN·m) with headers in words.

    Rows are sorted naturally by ``run_id`` when there is one (``run-2`` before ``run-10``);
    empty columns are left out; a long text column with one value in every row becomes a
    note; loads in N or N·m (columns of :data:`ROW_UNIT_VALUES` with a ``unit`` column) are
    shown in mN or mN·m.
    """
    from mvtest.report.summary import natural_key

    d = df.copy()
    if "run_id" in d.columns and len(d):
        order = sorted(range(len(d)), key=lambda i: natural_key(str(d["run_id"].iloc[i])))
        d = d.iloc[order].reset_index(drop=True)
    notes: list[str] = []
    if "unit" in d.columns:
        units = d["unit"].astype(str)
        scale = units.map(lambda u: ENGINEERING.get(u, (1.0, u))[0]).astype(float)
        for c in ROW_UNIT_VALUES:
            if c in d.columns:
                d[c] = pd.to_numeric(d[c], errors="coerce") * scale
        d["unit"] = units.map(lambda u: ENGINEERING.get(u, (1.0, u))[1])
        if any(u in ENGINEERING for u in set(units)):
            notes.append("Loads shown in mN and mN·m (the CSV is in N and N·m).")
    cols = []
    for c in d.columns:
        s = d[c]
        text = not pd.api.types.is_numeric_dtype(s)
        if len(d) and (s.isna().all() or (text and (s.fillna("").astype(str) == "").all())):
            continue
        if text and len(d) > 1:
            vals = set(s.fillna("").astype(str))
            if len(vals) == 1 and len(next(iter(vals))) >= LONG_TEXT:
                notes.append(f"{header_words(c)}, every row: {next(iter(vals))}")
                continue
        cols.append(c)
    numeric = [pd.api.types.is_numeric_dtype(d[c]) and d[c].dtype != bool for c in cols]
    rows = []
    for i in range(len(d)):
        cells = []
        for c, num in zip(cols, numeric, strict=True):
            v = d[c].iloc[i]
            if num:
                cells.append(format_number(float(v)) if pd.notna(v) else "")
            else:
                cells.append("" if pd.isna(v) else str(v))
        rows.append(cells)
    return DisplayTable([header_words(c) for c in cols], rows, numeric, notes)
