"""Run-ups and coast-downs (issue 12): maps, order tracks, the sweep beside the ladder.

Per sweep run the rpm–order and rpm–frequency maps and the order tracks; per rig and
configuration the 1× against speed of the sweeps beside the ladder's.

Everything is read from what ``reduce`` wrote for the sweep runs (docs/sweeps.md):
``order_tracks.csv`` (amplitude and phase of each order against speed, ``method`` = ``cot`` or
``vold_kalman``), the rows with ``source = sweep`` of ``harmonics.csv`` and
``critical_speeds.csv`` (the sweep-rate corrected critical speed beside the uncompensated one),
and the maps and speed profile in the run's result ``spectra/<run_id>``. A campaign without
sweep runs gets no figure here at all (not a "missing" one): the report has no sweep section.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib.colors import LogNorm

from mvtest.report.data import ReducedResults
from mvtest.report.figures.campbell import ORDER_COLORS, ORDER_OTHER
from mvtest.report.figures.common import (
    FigureResult,
    ReportOptions,
    _missing,
    _num_or_nan,
    is_rigid,
    usable_limit_hz,
)
from mvtest.report.modelctx import SYSTEM_OF_RIG, ModelContext, ModelUnavailable
from mvtest.report.style import COLORS, figure_legend, new_figure, style_axes

#: The report section of every sweep figure and table.
SECTION = "sweeps"
#: The lateral loads of each plane, as reduce names them: force first, then moment.
PLANE_LOADS: dict[str, tuple[str, str]] = {"xz": ("Fx", "My"), "yz": ("Fy", "Mx")}
#: Words of the methods of ``order_tracks.csv``.
METHOD_WORDS: dict[str, str] = {
    "cot": "computed order tracking (8-rev Hann blocks in the angle domain)",
    "vold_kalman": "Vold–Kalman filtering (1 Hz bandwidth, 2nd order)",
}


def sweep_run_ids(r: ReducedResults) -> list[str]:
    """The sweep runs of the campaign (runs.csv ``kind = sweep``, or with order tracks).

    Sorted naturally (``r2`` before ``r10``); empty for a campaign without sweeps.
    """
    from mvtest.report.summary import natural_key

    ids: set[str] = set()
    runs = r.table("runs")
    if runs is not None and "kind" in runs.columns:
        ids |= {str(x) for x in runs.loc[runs["kind"].astype(str) == "sweep", "run_id"]}
    ot = r.table("order_tracks")
    if ot is not None:
        ids |= {str(x) for x in ot["run_id"]}
    return sorted(ids, key=natural_key)


def _run_row(r: ReducedResults, run_id: str) -> pd.Series | None:
    runs = r.table("runs")
    if runs is None:
        return None
    sel = runs[runs["run_id"].astype(str) == run_id]
    return None if sel.empty else sel.iloc[0]


def _source(df: pd.DataFrame, default: str = "ladder") -> pd.Series:
    """The ``source`` column (``ladder``/``sweep``); rows of an older reduce: ``default``."""
    if "source" not in df.columns:
        return pd.Series(default, index=df.index)
    return df["source"].fillna(default).astype(str)


def _profile_words(row: pd.Series | None) -> str:
    """``coast-down 4999 → 2008 rpm at −300 rpm/s, speed from the tacho`` (runs.csv)."""
    if row is None:
        return "speed profile unknown (runs.csv has no row)"
    a = _num_or_nan(row, "speed_start_measured_rpm")
    b = _num_or_nan(row, "speed_end_measured_rpm")
    rate = _num_or_nan(row, "sweep_rate_rpm_s")
    src = str(row.get("speed_source", "") or "").strip() or "unknown"
    kind = "sweep"
    if np.isfinite(rate) and rate != 0:
        kind = "coast-down" if rate < 0 else "run-up"
    span = f" {a:.0f} → {b:.0f} rpm" if np.isfinite(a) and np.isfinite(b) else ""
    at = f" at {rate:+.0f} rpm/s" if np.isfinite(rate) else ""
    how = {"tacho": "the tacho", "vibration": "the vibration (ridge of the 1×)"}.get(src, src)
    return f"{kind}{span}{at}, speed from {how}"


def _order_colour(o: float) -> str:
    return ORDER_COLORS.get(float(o), ORDER_OTHER)


# ---- maps ---------------------------------------------------------------------------------


def _map_quantities(arrays: dict, row: pd.Series | None) -> list[str]:
    """Quantities with a map, the run's lateral force then its moment first."""
    have = [k[len("sweep_order_ms_") :] for k in sorted(arrays) if k.startswith("sweep_order_ms_")]
    first = []
    if row is not None:
        first = [str(row.get(c, "")) for c in ("force_quantity", "moment_quantity")]
    return [q for q in first if q in have] + [q for q in have if q not in first]


def _model_campbell(
    model: ModelContext | None, conf: str, system: str, speeds: np.ndarray
) -> tuple[object | None, str]:
    """The model's natural frequencies on ``speeds`` (rpm) for the rig, or why not."""
    if model is None:
        return None, "no model config given (--model)"
    if is_rigid(conf):
        return None, "the model config describes the soft suspension, not the rigid one"
    try:
        return model.campbell(speeds, SYSTEM_OF_RIG.get(system, "coupled")), ""
    except ModelUnavailable as exc:
        return None, str(exc)


def fig_sweep_maps(
    r: ReducedResults, model: ModelContext | None, opts: ReportOptions
) -> list[FigureResult]:
    """Per sweep run: the rpm–order and rpm–frequency maps of its lateral loads.

    Left: the rms of each order bin (1/8 order wide) against speed (``sweep_order_ms_<Q>``),
    with the model's natural frequencies as order curves ``60 fₙ / speed``; right: the
    amplitude spectral density (``sweep_frequency_psd_<Q>``) with the order lines
    ``f = o·speed/60`` and the model's natural frequencies. Horizontal dotted line: the run's
    corrected critical speed. The CSV holds the cells drawn (``kind`` = ``order_map`` /
    ``frequency_map``, mean square or PSD in ``value``) and the model curves.
    """
    out: list[FigureResult] = []
    ot = r.table("order_tracks")
    cs = r.table("critical_speeds")
    for rid in sweep_run_ids(r):
        fid, title = f"fig_sweep_map_{rid}", f"Sweep maps, run {rid}"
        res = r.result(f"spectra/{rid}")
        arrays = res[0] if res is not None else {}
        if "sweep_map_speed_edges_rpm" not in arrays:
            out.append(
                _missing(fid, SECTION, title, f"the result spectra/{rid} holds no sweep maps")
            )
            continue
        row = _run_row(r, rid)
        conf = str(row["configuration"]) if row is not None else ""
        system = str(row["system"]) if row is not None else "seismic"
        plane = str(row["plane"]) if row is not None else ""
        units = dict(res[1].get("units", {})) if res is not None else {}
        edges = np.asarray(arrays["sweep_map_speed_edges_rpm"], dtype=float)
        centre = 0.5 * (edges[:-1] + edges[1:])
        orders = np.asarray(arrays["sweep_map_orders"], dtype=float)
        freqs = np.asarray(arrays["sweep_map_frequency_hz"], dtype=float)
        n_ord = np.asarray(arrays.get("sweep_map_order_count", np.ones(centre.size)), dtype=float)
        n_frq = np.asarray(
            arrays.get("sweep_map_frequency_count", np.ones(centre.size)), dtype=float
        )
        tracked = []
        if ot is not None:
            tracked = sorted({float(o) for o in ot.loc[ot["run_id"] == rid, "order"]})
        o_top = min(float(orders[-1]), (max(tracked) if tracked else 5.0) + 1.0)
        f_top = min(float(freqs[-1]), usable_limit_hz(r, opts, run_ids=[rid]))
        ko, kf = orders <= o_top + 1e-9, freqs <= f_top + 1e-9
        qs = _map_quantities(arrays, row)[:2]
        camp, why_model = _model_campbell(
            model, conf, system, np.linspace(edges[0], edges[-1], 121)
        )
        crit = np.nan
        if cs is not None and "run_id" in cs.columns:
            c = cs[(cs["run_id"].astype(str) == rid) & cs["quantity"].isin(qs[:1])]
            if not c.empty:
                crit = float(pd.to_numeric(c["critical_speed_rpm"], errors="coerce").iloc[0])
        fig = new_figure(9.6, 3.6 * len(qs) + 0.6)
        axes = np.atleast_2d(fig.subplots(len(qs), 2, squeeze=False))
        tidy: list[pd.DataFrame] = []
        for i, q in enumerate(qs):
            unit = str(units.get(q, "N" if q.startswith("F") else "N·m"))
            ms = np.asarray(arrays[f"sweep_order_ms_{q}"], dtype=float)
            psd = np.asarray(arrays.get(f"sweep_frequency_psd_{q}", np.full(ms.shape, np.nan)))
            ms = np.where(n_ord[:, None] > 0, ms, np.nan)[:, ko]
            psd = np.where(n_frq[:, None] > 0, psd, np.nan)[:, kf]
            for j, (z, x, xl, zl, kind) in enumerate(
                (
                    (
                        np.sqrt(ms),
                        orders[ko],
                        "Order",
                        f"rms per order bin of {q} ({unit})",
                        "order",
                    ),
                    (
                        np.sqrt(psd),
                        freqs[kf],
                        "Frequency (Hz)",
                        f"ASD of {q} ({unit}/√Hz)",
                        "frequency",
                    ),
                )
            ):
                ax = axes[i, j]
                good = z[np.isfinite(z) & (z > 0)]
                if good.size:
                    hi = float(good.max())
                    lo = max(float(good.min()), hi * 1e-4)  # 80 dB of range: the noise floor
                    mesh = ax.pcolormesh(
                        x,
                        centre,
                        np.clip(z, lo, None),
                        shading="nearest",
                        norm=LogNorm(vmin=lo, vmax=max(hi, lo * 10)),
                        cmap="viridis",
                        rasterized=True,
                    )
                    mesh.mvtest_grid = (x, centre, z)
                    cb = fig.colorbar(mesh, ax=ax)
                    cb.set_label(zl, fontsize=8)
                if kind == "frequency":
                    for o in tracked:
                        ax.plot(o * centre / 60.0, centre, "--", color="white", lw=0.7)
                    if tracked:
                        ax.plot([], [], "--", color="grey", label="order lines (tracked orders)")
                else:
                    for o in tracked:
                        ax.axvline(o, color="white", lw=0.5, ls=":", alpha=0.6)
                labelled = False
                if camp is not None:
                    f = np.asarray(camp.frequencies_hz, dtype=float)
                    sp = np.asarray(camp.speeds_rpm, dtype=float)
                    names = list(getattr(camp, "mode_names", range(f.shape[1])))
                    for m in range(f.shape[1]):
                        xm = (
                            60.0 * f[:, m] / np.where(sp > 0, sp, np.nan)
                            if kind == "order"
                            else f[:, m]
                        )
                        inside = np.isfinite(xm) & (xm <= (o_top if kind == "order" else f_top))
                        if not inside.any():
                            continue
                        ax.plot(
                            np.where(inside, xm, np.nan),
                            sp,
                            "-",
                            color="#00FFFF",
                            lw=0.9,
                            label=None if labelled else "model natural frequencies",
                        )
                        labelled = True
                        if i == 0:
                            tidy.append(
                                pd.DataFrame(
                                    {
                                        "kind": f"model_mode_{kind}",
                                        "quantity": "",
                                        "mode": str(names[m]),
                                        "speed_rpm": sp[inside],
                                        "order": xm[inside] if kind == "order" else np.nan,
                                        "frequency_hz": xm[inside] if kind != "order" else np.nan,
                                    }
                                )
                            )
                if np.isfinite(crit):
                    ax.axhline(crit, color="white", lw=0.9, ls=":")
                ax.set_xlim(float(x[0]), float(x[-1]))
                ax.set_ylim(float(edges[0]), float(edges[-1]))
                style_axes(ax, xl, "Spin speed (rpm)", f"{'abcd'[2 * i + j]}) {q}, rpm–{kind} map")
                ax.grid(False)
            n_sp = centre.size
            tidy.append(
                pd.DataFrame(
                    {
                        "kind": "order_map",
                        "quantity": q,
                        "speed_rpm": np.repeat(centre, ko.sum()),
                        "speed_lo_rpm": np.repeat(edges[:-1], ko.sum()),
                        "speed_hi_rpm": np.repeat(edges[1:], ko.sum()),
                        "order": np.tile(orders[ko], n_sp),
                        "value": ms.reshape(-1),
                        "value_unit": f"{unit}^2",
                    }
                )
            )
            tidy.append(
                pd.DataFrame(
                    {
                        "kind": "frequency_map",
                        "quantity": q,
                        "speed_rpm": np.repeat(centre, kf.sum()),
                        "speed_lo_rpm": np.repeat(edges[:-1], kf.sum()),
                        "speed_hi_rpm": np.repeat(edges[1:], kf.sum()),
                        "frequency_hz": np.tile(freqs[kf], n_sp),
                        "value": psd.reshape(-1),
                        "value_unit": f"{unit}^2/Hz",
                    }
                )
            )
        _dedupe_legend(fig)
        data = pd.concat(tidy, ignore_index=True).assign(
            run_id=rid, system=system, configuration=conf, plane=plane
        )
        cap = (
            f"Run {rid} ({_profile_words(row)}), configuration '{conf}', plane {plane}: "
            f"left, the rms of each 1/8-order bin of the order spectra (computed order "
            f"tracking, 8-rev Hann blocks) averaged in {edges[1] - edges[0]:.0f} rpm speed bins; "
            f"right, the amplitude spectral density of ~0.5 s Hann frames in the same bins "
            f"(log colour scales, 80 dB). A fixed order is a vertical line on the left, a fixed "
            f"frequency (a natural frequency) a hyperbola; on the right, the reverse."
        )
        if np.isfinite(crit):
            cap += f" Dotted: the sweep-rate corrected critical speed ({crit:.0f} rpm)."
        cap += (
            f" Cyan: the model's natural frequencies ({SYSTEM_OF_RIG.get(system, 'coupled')})."
            if camp is not None
            else f" Model curves not drawn: {why_model}."
        )
        if np.isfinite(f_top) and f_top < float(freqs[-1]):
            cap += f" Frequencies above the usable band ({f_top:.0f} Hz) are left out."
        out.append(FigureResult(fid, SECTION, title, cap, "ok", fig, data))
    return out


def _dedupe_legend(fig) -> None:  # noqa: ANN001
    """One legend below the panels, each label once."""
    figure_legend(fig, ncol=3)


# ---- order tracks ---------------------------------------------------------------------------


def fig_sweep_orders(
    r: ReducedResults, model: ModelContext | None, opts: ReportOptions
) -> list[FigureResult]:
    """Per sweep run: amplitude and phase of every tracked order against speed, both methods.

    Columns: the run's lateral force and moment; rows: amplitude (peak, log scale) and phase
    (of ``A cos(oθ + φ)``, wrapped to ±180°). Markers: computed order tracking (``cot``);
    lines: Vold–Kalman (``vold_kalman``); colour by order. The CSV is the run's rows of
    ``order_tracks.csv`` as they are.
    """
    ot = r.table("order_tracks")
    out: list[FigureResult] = []
    cs = r.table("critical_speeds")
    for rid in sweep_run_ids(r):
        fid, title = f"fig_sweep_orders_{rid}", f"Order tracks, run {rid}"
        t = ot[ot["run_id"].astype(str) == rid] if ot is not None else None
        if t is None or t.empty:
            out.append(_missing(fid, SECTION, title, f"order_tracks.csv has no rows of run {rid}"))
            continue
        row = _run_row(r, rid)
        qs = [q for q in PLANE_LOADS.get(str(t["plane"].iloc[0]), ()) if q in set(t["quantity"])]
        qs += sorted(set(t["quantity"].astype(str)) - set(qs))
        qs = qs[:2]
        fig = new_figure(9.6, 6.4)
        axes = fig.subplots(2, len(qs), squeeze=False, sharex=True)
        methods = [m for m in ("cot", "vold_kalman") if m in set(t["method"])]
        methods += sorted(set(t["method"].astype(str)) - set(methods))
        for k, q in enumerate(qs):
            tq = t[t["quantity"] == q]
            unit = str(tq["unit"].iloc[0]) if "unit" in tq.columns and len(tq) else ""
            a_ax, p_ax = axes[0, k], axes[1, k]
            for o in sorted({float(x) for x in tq["order"]}):
                for m in methods:
                    g = tq[(tq["order"].astype(float) == o) & (tq["method"] == m)]
                    if g.empty:
                        continue
                    g = g.sort_values("speed_rpm")
                    cot = m == "cot"
                    style = {"marker": "o", "ms": 2.2, "ls": "none"} if cot else {"lw": 1.0}
                    a_ax.plot(
                        g["speed_rpm"],
                        g["amplitude"],
                        color=_order_colour(o),
                        label=f"{o:g}×" if cot or len(methods) == 1 else None,
                        **style,
                    )
                    p_ax.plot(
                        g["speed_rpm"],
                        (g["phase_deg"].astype(float) + 180.0) % 360.0 - 180.0,
                        color=_order_colour(o),
                        **style,
                    )
            if cs is not None and "run_id" in cs.columns:
                c = cs[(cs["run_id"].astype(str) == rid) & (cs["quantity"] == q)]
                for _, crow in c.iterrows():
                    v = _num_or_nan(crow, "critical_speed_rpm")
                    u = _num_or_nan(crow, "uncompensated_critical_speed_rpm")
                    if np.isfinite(v):
                        a_ax.axvline(v, color=COLORS["critical"], lw=1.0, ls="--")
                    if np.isfinite(u):
                        a_ax.axvline(u, color=COLORS["critical"], lw=1.0, ls=":")
            a_ax.set_yscale("log")
            style_axes(a_ax, "", f"Amplitude of {q} ({unit})", f"{'ab'[k]}) {q}, amplitude")
            style_axes(p_ax, "Spin speed (rpm)", f"Phase of {q} (°)", f"{'cd'[k]}) {q}, phase")
            p_ax.set_ylim(-180.0, 180.0)
            p_ax.set_yticks([-180, -90, 0, 90, 180])
        for m in methods:
            style = {"marker": "o", "ms": 3, "ls": "none"} if m == "cot" else {"lw": 1.0}
            axes[0, 0].plot([], [], color="grey", label=f"{m}", **style)
        axes[0, 0].plot(
            [], [], color=COLORS["critical"], ls="--", label="critical speed (corrected)"
        )
        axes[0, 0].plot(
            [], [], color=COLORS["critical"], ls=":", label="critical speed (uncompensated)"
        )
        figure_legend(fig, ncol=6)
        ref = (
            "the tacho's angle 0"
            if row is not None and row.get("speed_source") == "tacho"
            else ("the followed 1×'s own phase")
        )
        cap = (
            f"Run {rid} ({_profile_words(row)}), configuration "
            f"'{t['configuration'].iloc[0]}': amplitude (peak) and phase of orders "
            f"{', '.join(f'{o:g}×' for o in sorted({float(x) for x in t['order']}))} of "
            f"{' and '.join(qs)} against the speed (order_tracks.csv), by "
            + "; ".join(
                f"{METHOD_WORDS.get(m, m)} [{m}, {'markers' if m == 'cot' else 'lines'}]"
                for m in methods
            )
            + f". Phase of A·cos(oθ + φ), θ from {ref}. Green: the 1× critical speed corrected for "
            "the sweep rate (dashed) and as the sweep shows it (dotted)."
        )
        out.append(FigureResult(fid, SECTION, title, cap, "ok", fig, t.reset_index(drop=True)))
    return out


# ---- sweep against ladder -----------------------------------------------------------------


def _lateral_1x(h: pd.DataFrame, system: str, conf: str, plane: str, q: str) -> pd.DataFrame:
    """The 1× rows of ``q`` of a rig and configuration; a seismic run measures its own plane."""
    sel = h[
        (h["system"].astype(str) == system)
        & (h["configuration"].astype(str) == conf)
        & (h["quantity"].astype(str) == q)
        & (h["order"].astype(float) == 1.0)
    ]
    if system != "kistler":  # a Kistler run gives Fx and Fy at once whatever its plane label
        sel = sel[sel["plane"].astype(str) == plane]
    return sel


def sweep_ladder_rows(
    r: ReducedResults, system: str, conf: str, plane: str, q: str
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The ladder's and the sweeps' 1× rows of ``harmonics.csv`` drawn on one overlay panel.

    Ladder: ``source = ladder`` rows of spin runs (every repeat, as measured); sweep:
    ``source = sweep`` rows (the COT 1× per 8-rev block), both of the rig ``system``,
    configuration ``conf``, the plane's load ``q``.
    """
    h = r.table("harmonics")
    if h is None:
        return pd.DataFrame(), pd.DataFrame()
    sel = _lateral_1x(h, system, conf, plane, q)
    src = _source(sel)
    ladder = sel[src == "ladder"]
    if "kind" in ladder.columns:
        ladder = ladder[ladder["kind"].astype(str) == "spin"]
    return ladder, sel[src == "sweep"]


def fig_sweep_ladder(
    r: ReducedResults, model: ModelContext | None, opts: ReportOptions
) -> list[FigureResult]:
    """The 1× load against speed from the ladder and from the sweeps, per rig and configuration.

    One panel per plane and load (force above, moment below): the ladder's 1× lines (circles,
    every run), each sweep's COT 1× track (line), the ladder critical speed (dashed, ± 1σ
    shaded), the sweep's corrected critical speed (solid, ± 1σ shaded) and its uncompensated
    peak (dotted line and a triangle at the fitted peak amplitude). Drawn where a rig and
    configuration has a sweep; the ladder part says so when there is no ladder.
    """
    h = r.table("harmonics")
    if h is None or not sweep_run_ids(r):
        return []
    sw = h[_source(h) == "sweep"]
    if sw.empty:
        return []
    cs = r.table("critical_speeds")
    out: list[FigureResult] = []
    pairs = sorted(
        {(str(s), str(c)) for s, c in zip(sw["system"], sw["configuration"], strict=True)}
    )
    for system, conf in pairs:
        suffix = "" if system == "seismic" else f"_{SYSTEM_OF_RIG.get(system, system)}"
        fid = f"fig_sweep_ladder_{conf}{suffix}"
        title = f"Sweep against ladder, 1× against speed, {conf} ({system})"
        sc = sw[(sw["system"].astype(str) == system) & (sw["configuration"].astype(str) == conf)]
        planes = [p for p in ("xz", "yz") if p in set(sc["plane"].astype(str))]
        if system == "kistler":
            planes = [p for p in ("xz", "yz") if PLANE_LOADS[p][0] in set(sc["quantity"])]
        rows_q = [0, 1] if any(PLANE_LOADS[p][1] in set(sc["quantity"]) for p in planes) else [0]
        fig = new_figure(4.6 * len(planes) + 0.6, 3.4 * len(rows_q) + 1.0)
        axes = fig.subplots(len(rows_q), len(planes), squeeze=False)
        tidy: list[pd.DataFrame] = []
        words: list[str] = []
        no_ladder: list[str] = []
        for j, plane in enumerate(planes):
            for i, kq in enumerate(rows_q):
                q = PLANE_LOADS[plane][kq]
                ax = axes[i, j]
                ladder, sweep = sweep_ladder_rows(r, system, conf, plane, q)
                unit = ""
                for df in (ladder, sweep):
                    if len(df) and "unit" in df.columns:
                        unit = str(df["unit"].iloc[0])
                style_axes(
                    ax,
                    "Spin speed (rpm)",
                    f"1× amplitude of {q} ({unit})",
                    f"{'abcd'[i * len(planes) + j]}) {plane} plane, {q}",
                )
                if len(ladder):
                    ax.plot(
                        ladder["speed_rpm"].astype(float),
                        ladder["amplitude"].astype(float),
                        "o",
                        ms=3.5,
                        mfc="none",
                        ls="none",
                        color=COLORS["test"],
                        label="ladder 1× (every spin run)",
                    )
                    tidy.append(_tidy(ladder, "ladder", plane, q))
                else:
                    no_ladder.append(f"{plane} {q}")
                for k, (rid, g) in enumerate(sweep.groupby(sweep["run_id"].astype(str), sort=True)):
                    g = g.sort_values("speed_rpm")
                    ax.plot(
                        g["speed_rpm"].astype(float),
                        g["amplitude"].astype(float),
                        "-",
                        lw=1.1,
                        color=COLORS["model"] if k == 0 else COLORS["model2"],
                        label=f"sweep 1× (cot), {rid}",
                    )
                    tidy.append(_tidy(g, "sweep", plane, q))
                if cs is not None:
                    tidy.extend(_critical_marks(ax, cs, system, conf, plane, q, words))
        figure_legend(fig, ncol=2)
        data = pd.concat(tidy, ignore_index=True) if tidy else pd.DataFrame()
        data = data.assign(system=system, configuration=conf)
        runs = sorted(set(sc["run_id"].astype(str)))
        cap = (
            f"The 1× lateral loads against speed, configuration '{conf}' on the "
            f"{system} rig: circles, the constant-speed ladder (harmonics.csv, source ladder, "
            f"every spin run); lines, the sweep run(s) {', '.join(runs)} by computed order "
            "tracking (harmonics.csv, source sweep, method cot: one point per 8-rev block). "
            "Critical speeds (critical_speeds.csv): ladder dashed, sweep corrected for the "
            "sweep rate solid (method sdof-fit-1x+sweep-rate), each ± 1σ shaded; dotted and "
            "triangle: the sweep's uncompensated peak (the single-mode fit to the track as "
            "measured). "
        )
        if words:
            cap += "The sweep-rate correction: " + "; ".join(words) + "."
        if no_ladder:
            cap += f" No ladder for {', '.join(no_ladder)}."
        out.append(FigureResult(fid, SECTION, title, cap, "ok", fig, data))
    return out


def _tidy(df: pd.DataFrame, source: str, plane: str, q: str) -> pd.DataFrame:
    return pd.DataFrame(
        {
            "source": source,
            "run_id": df["run_id"].astype(str).to_numpy(),
            "plane": plane,
            "quantity": q,
            "speed_rpm": df["speed_rpm"].astype(float).to_numpy(),
            "amplitude": df["amplitude"].astype(float).to_numpy(),
            "unit": df["unit"].astype(str).to_numpy() if "unit" in df.columns else "",
            "sigma_rpm": np.nan,
        }
    )


def _critical_marks(
    ax, cs: pd.DataFrame, system: str, conf: str, plane: str, q: str, words: list[str]
) -> list[pd.DataFrame]:  # noqa: ANN001
    """The ladder's and the sweeps' critical speeds of one panel; their tidy rows.

    The marks are a few rpm apart on a range of thousands: they are drawn on the panel and,
    with their values, on a zoomed inset (upper right, where the 1× has fallen off).
    """
    c = cs[
        (cs["system"].astype(str) == system)
        & (cs["configuration"].astype(str) == conf)
        & (cs["plane"].astype(str) == plane)
        & (cs["quantity"].astype(str) == q)
    ]
    rows: list[dict] = []
    for (_, row), s in zip(c.iterrows(), _source(c), strict=True):
        v = _num_or_nan(row, "critical_speed_rpm")
        if not np.isfinite(v):
            continue
        if s == "ladder" and str(row.get("main_ladder", True)).lower() in ("false", "0", "0.0"):
            continue  # an auxiliary ladder (the added mass) is not the wheel's
        sweep = s == "sweep"
        base = {
            "run_id": str(row.get("run_id", "") or "") if sweep else "",
            "plane": plane,
            "quantity": q,
            "unit": str(row.get("unit", "")),
        }
        rows.append(
            {
                **base,
                "source": "critical_sweep" if sweep else "critical_ladder",
                "speed_rpm": v,
                "amplitude": np.nan,
                "sigma_rpm": _num_or_nan(row, "critical_speed_sigma_rpm"),
            }
        )
        u = _num_or_nan(row, "uncompensated_critical_speed_rpm") if sweep else np.nan
        if np.isfinite(u):
            rows.append(
                {
                    **base,
                    "source": "uncompensated_sweep",
                    "speed_rpm": u,
                    "amplitude": _num_or_nan(row, "peak_amplitude"),
                    "sigma_rpm": _num_or_nan(row, "uncompensated_sigma_rpm"),
                }
            )
            words.append(_correction_words(row, q, base["run_id"]))
    if not rows:
        return []
    lo = min(d["speed_rpm"] for d in rows)
    hi = max(d["speed_rpm"] for d in rows)
    sig = max([d["sigma_rpm"] for d in rows if np.isfinite(d["sigma_rpm"])] or [0.0])
    half = max(15.0, 3.0 * sig, 0.3 * (hi - lo))
    inset = ax.inset_axes((0.64, 0.56, 0.34, 0.4))
    text = []
    for target in (ax, inset):
        for d in rows:
            kind, v, sg = d["source"], d["speed_rpm"], d["sigma_rpm"]
            colour = COLORS["critical"] if kind == "critical_ladder" else COLORS["model"]
            ls = {"critical_ladder": "--", "critical_sweep": "-", "uncompensated_sweep": ":"}[kind]
            label = None
            if target is ax:
                label = {
                    "critical_ladder": "ladder critical speed ± 1σ",
                    "critical_sweep": "sweep critical speed, corrected for the rate ± 1σ",
                    "uncompensated_sweep": "sweep peak as measured (uncompensated)",
                }[kind]
            target.axvline(v, color=colour, lw=1.0, ls=ls, label=label)
            if kind != "uncompensated_sweep" and np.isfinite(sg) and sg > 0:
                target.axvspan(v - sg, v + sg, color=colour, alpha=0.15, lw=0)
            if kind == "uncompensated_sweep" and np.isfinite(d["amplitude"]):
                target.plot([v], [d["amplitude"]], "v", ms=5, color=colour, ls="none")
            if target is inset:
                pm = f" ± {sg:.1f}" if np.isfinite(sg) and kind != "uncompensated_sweep" else ""
                name = {"critical_ladder": "ladder", "critical_sweep": "sweep, corr."}.get(
                    kind, "sweep, as meas."
                )
                text.append(f"{name} {v:.1f}{pm}")
    near: list[float] = [d["amplitude"] for d in rows if np.isfinite(d["amplitude"])]
    mid = 0.5 * (lo + hi)
    for ln in ax.get_lines():  # the measured points near the peak, on the inset too
        if ln.get_label().startswith(("ladder 1×", "sweep 1×")):
            x, y = np.asarray(ln.get_xdata(), float), np.asarray(ln.get_ydata(), float)
            inset.plot(
                x,
                y,
                color=ln.get_color(),
                marker=ln.get_marker(),
                ms=ln.get_markersize(),
                mfc=ln.get_markerfacecolor(),
                ls=ln.get_linestyle(),
                lw=ln.get_linewidth(),
            )
            k = (np.abs(x - mid) <= 3 * half) & np.isfinite(y)
            near.extend(y[k].tolist())
    inset.set_xlim(mid - half, mid + half)
    if near:  # room below the points for the values
        top, bottom = max(near), min(near)
        inset.set_ylim(bottom - 1.2 * (top - bottom) - 0.02 * top, top + 0.05 * (top - bottom))
    inset.tick_params(labelsize=6)
    inset.text(0.03, 0.04, "\n".join(text), transform=inset.transAxes, fontsize=6, va="bottom")
    inset.grid(True, alpha=0.3, lw=0.5)
    return [pd.DataFrame([{k: d[k] for k in _TIDY_COLUMNS}]) for d in rows]


_TIDY_COLUMNS = (
    "source",
    "run_id",
    "plane",
    "quantity",
    "speed_rpm",
    "amplitude",
    "unit",
    "sigma_rpm",
)


def _correction_words(row: pd.Series, q: str, rid: str) -> str:
    """What the sweep-rate correction did to one critical speed, in words."""
    v = _num_or_nan(row, "critical_speed_rpm")
    sig = _num_or_nan(row, "critical_speed_sigma_rpm")
    u = _num_or_nan(row, "uncompensated_critical_speed_rpm")
    shift = _num_or_nan(row, "sweep_shift_rpm")
    gamma = _num_or_nan(row, "sweep_rate_parameter")
    ratio = _num_or_nan(row, "sweep_peak_ratio")
    ok = str(row.get("sweep_correction_reliable", "")).lower() in ("true", "1", "1.0")
    note = str(row.get("fit_note", "") or "")
    note = "" if note == "nan" else note
    pm = f" ± {sig:.1f}" if np.isfinite(sig) else ""
    where = "below" if shift < 0 else "above"
    return (
        f"{q} ({rid}) as measured {u:.1f} → corrected {v:.1f}{pm} rpm (the sweep put the "
        f"peak {abs(shift):.1f} rpm {where} the steady one, at {100 * ratio:.1f} % of its "
        f"height; γ = {gamma:.3g}" + (")" if ok else f"; FLAGGED: {note or 'not reliable'})")
    )


#: The figure builders of this module, in the report's order.
SWEEP_BUILDERS = (fig_sweep_ladder, fig_sweep_orders, fig_sweep_maps)
