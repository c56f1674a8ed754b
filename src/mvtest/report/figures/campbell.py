"""Fig. 4: Campbell diagrams, the model's natural frequencies with the test peaks on top."""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from mvtest.report.data import ReducedResults
from mvtest.report.figures.common import (
    FigureResult,
    ReportOptions,
    _missing,
    is_rigid,
    usable_limit_hz,
)
from mvtest.report.modelctx import ModelContext, ModelUnavailable
from mvtest.report.style import COLORS, legend, new_figure, style_axes


def _campbell_speed_range(r: ReducedResults, pts: pd.DataFrame | None) -> np.ndarray:
    top = 0.0
    runs = r.table("runs")
    if runs is not None:
        top = float(runs["speed_rpm"].astype(float).max())
    if pts is not None and not pts.empty:
        top = max(top, float(pts["speed_rpm"].astype(float).max()))
    top = max(1000.0, 1.1 * top) if top > 0 else 6000.0
    return np.linspace(0.0, top, 241)


def fig_campbell(
    r: ReducedResults, model: ModelContext | None, opts: ReportOptions
) -> list[FigureResult]:
    """Fig. 4: model natural frequencies against speed with test peaks on top."""
    out: list[FigureResult] = []
    ct = r.table("campbell_test")
    if ct is not None:  # the model is the soft suspension: rigid-suspension peaks stay out
        ct = ct[~ct["configuration"].astype(str).map(is_rigid)]
    for rig, system in (("kistler", "grounded"), ("seismic", "coupled")):
        fid = f"fig04_campbell_{system}"
        title = f"Campbell diagram, {system} wheel assembly"
        pts = ct[ct["system"] == rig] if ct is not None else None
        if pts is not None and pts.empty:
            pts = None
        speeds = _campbell_speed_range(r, pts)
        camp = None
        why_no_model = "no model config given (--model)"
        if model is not None:
            try:
                camp = model.campbell(speeds, system)
            except ModelUnavailable as exc:
                why_no_model = str(exc)
        if camp is None and pts is None:
            out.append(
                _missing(
                    fid,
                    "campbell",
                    title,
                    f"no {rig} test peaks in campbell_test.csv and {why_no_model}",
                )
            )
            continue
        rows: list[pd.DataFrame] = []
        if camp is not None:
            fig = _model_campbell_figure(camp, model, system, title)
            fig.set_size_inches(8.4, 4.6)  # room for the legend beside the axes
            ax = fig.axes[0]
            frame = camp.to_frame() if hasattr(camp, "to_frame") else _campbell_frame(camp)
            rows.append(
                frame.assign(source="model")[
                    ["source", "mode", "whirl", "speed_rpm", "frequency_hz"]
                ]
            )
        else:
            fig = new_figure(8.4, 4.6)
            ax = fig.add_subplot()
        ident = getattr(model, "identified", None)
        if camp is not None and ident is not None:
            try:
                icamp = ident.campbell(speeds, system)
                for j in range(np.asarray(icamp.frequencies_hz).shape[1]):
                    ax.plot(
                        icamp.speeds_rpm,
                        np.asarray(icamp.frequencies_hz)[:, j],
                        "-",
                        color=COLORS["order"],
                        lw=0.8,
                        alpha=0.9,
                        label="identified model" if j == 0 else None,
                    )
                iframe = icamp.to_frame() if hasattr(icamp, "to_frame") else _campbell_frame(icamp)
                rows.append(
                    iframe.assign(source="identified")[
                        ["source", "mode", "whirl", "speed_rpm", "frequency_hz"]
                    ]
                )
            except ModelUnavailable:
                ident = None
        if camp is None:  # model_plots draws the 1× line with the model curves
            # the synchronous (1x) excitation line: f = speed/60
            ax.plot(speeds, speeds / 60.0, "-", color=COLORS["onex"], lw=0.9, label="1× spin")
        n_cut = 0
        limit = usable_limit_hz(r, opts, run_ids=pts["run_id"]) if pts is not None else np.inf
        if pts is not None:
            keep = pts["frequency_hz"].astype(float) <= limit
            n_cut = int((~keep).sum())
            pts = pts[keep] if keep.any() else None
        sweep_pts = None
        if pts is not None and "source" in pts.columns:  # a sweep's points: marked apart
            is_sweep = pts["source"].astype(str) == "sweep"
            sweep_pts = pts[is_sweep] if is_sweep.any() else None
            pts = pts[~is_sweep] if (~is_sweep).any() else None
        if pts is not None:
            rows.append(_draw_test_peaks(ax, pts, rig))
        if sweep_pts is not None:
            rows.append(_draw_sweep_points(ax, sweep_pts, rig))
        crit_rows = _draw_critical_speeds(ax, r, rig)
        if crit_rows is not None:
            rows.append(crit_rows)
        ftop = _frequency_top(camp, pts, limit)
        ax.set_xlim(0.0, float(speeds[-1]))
        ax.set_ylim(0.0, ftop)
        style_axes(ax, "Spin speed (rpm)", "Frequency (Hz)", title)
        legend(ax)
        n_above = 0 if pts is None else int((pts["frequency_hz"].astype(float) > ftop).sum())
        caption = (
            "Natural frequencies from the model config against spin speed "
            "(solid forward, dashed backward, dotted axial whirl; dots: forward 1× "
            "critical speeds), the 1× line, and the spectral peaks found in the test "
            "runs of the soft-suspension configurations (campbell_test.csv): marker by "
            "quantity, colour by the harmonic order the peak sits on (grey: on no order "
            "line, a natural frequency); vertical lines: the test critical speeds "
            "(critical_speeds.csv) ± 1σ shaded. The frequency axis spans the modes' range."
        )
        if np.isfinite(limit):
            caption += (
                f" Peaks above the usable band ({limit:.0f} Hz, the anti-alias limit) are "
                f"left out{f' ({n_cut})' if n_cut else ''}."
            )
        if n_above:
            caption += f" {n_above} peak(s) above {ftop:.0f} Hz lie outside the axis (in the CSV)."
        if camp is not None and ident is not None:
            caption += f" Thin pink: the model identified from this test ({ident.path.name})."
        if sweep_pts is not None:
            caption += (
                " Stars: the Campbell points of the sweep runs "
                f"({', '.join(sorted(set(sweep_pts['run_id'].astype(str))))}; each critical "
                "speed, corrected for the sweep rate, on the 1× line); dash-dotted: the "
                "sweeps' critical speeds."
            )
        if camp is None:
            caption += f" Model curves missing: {why_no_model}."
        if pts is None and sweep_pts is None:
            caption += f" No {rig} test peaks in campbell_test.csv."
        out.append(
            FigureResult(
                fid, "campbell", title, caption, "ok", fig, pd.concat(rows, ignore_index=True)
            )
        )
    return out


def _model_campbell_figure(camp: Any, model: ModelContext, system: str, title: str) -> Figure:
    """The model engineer's Campbell figure (report.model_plots), test points go on top."""
    from mvtest.report.model_plots import campbell_figure

    try:
        crit = model.critical_speeds(system, max_speed_rpm=float(camp.speeds_rpm[-1]))
    except ModelUnavailable:
        crit = []
    fig = campbell_figure(camp, crit, title=title)
    fig.axes[0].set_ylim(auto=True)
    return fig


def _campbell_frame(camp: Any) -> pd.DataFrame:
    f = np.asarray(camp.frequencies_hz, dtype=float)
    n, m = f.shape
    return pd.DataFrame(
        {
            "speed_rpm": np.repeat(camp.speeds_rpm, m),
            "mode": np.tile(np.asarray(camp.mode_names, dtype=object), n),
            "whirl": np.asarray(camp.whirl).reshape(-1),
            "frequency_hz": f.reshape(-1),
        }
    )


#: Marker of each measured quantity's peaks on the Campbell diagram.
QUANTITY_MARKERS: dict[str, str] = {
    "Fx": "x",
    "Fy": "+",
    "Fz": "^",
    "Mx": "s",
    "My": "D",
    "Mz": "v",
}
#: Colours of the harmonic orders a peak sits on (order -> colour); others: ORDER_OTHER.
#: (not the model curves' blue, orange and green: a peak's colour is never a model curve's)
ORDER_COLORS: dict[float, str] = {
    0.5: "#9467BD",
    1.0: "#D62728",
    2.0: "#8C564B",
    3.0: "#E377C2",
    4.0: "#7F7F7F",
    5.0: "#BCBD22",
}
ORDER_OTHER = "#17BECF"
NO_ORDER = "#000000"


def _order_of(v: Any) -> float:
    try:
        o = float(v)
    except (TypeError, ValueError):
        return float("nan")
    return o


def _draw_test_peaks(ax, pts: pd.DataFrame, rig: str) -> pd.DataFrame:  # noqa: ANN001
    """The test peaks, marker by quantity and colour by harmonic order; their tidy rows."""
    q = pts["quantity"].astype(str) if "quantity" in pts.columns else pd.Series("", pts.index)
    order = (
        pts["harmonic_order"].map(_order_of)
        if "harmonic_order" in pts.columns
        else pd.Series(np.nan, index=pts.index)
    )
    colour = order.map(
        lambda o: NO_ORDER if not np.isfinite(o) else ORDER_COLORS.get(float(o), ORDER_OTHER)
    )
    for (qq, cc), g in pts.groupby([q, colour], sort=True):
        filled = QUANTITY_MARKERS.get(qq, "o") in ("x", "+")
        ax.plot(
            g["speed_rpm"].astype(float),
            g["frequency_hz"].astype(float),
            QUANTITY_MARKERS.get(qq, "o"),
            ms=4.0,
            mew=0.9,
            color=cc,
            mfc=cc if filled else "none",
            ls="none",
            label=f"_test peaks {qq} {cc}",  # hidden: the legend has one entry per shape/colour
        )
    # the legend: one entry per quantity (shape), one per order (colour)
    for qq in sorted(set(q)):
        n = int((q == qq).sum())
        ax.plot(
            [],
            [],
            QUANTITY_MARKERS.get(qq, "o"),
            color=NO_ORDER,
            mfc="none",
            ls="none",
            label=f"{qq} peaks ({rig}, {n})",
        )
    seen = sorted({float(o) for o in order if np.isfinite(o)})
    named = [o for o in seen if o in ORDER_COLORS]
    for o in named:
        ax.plot([], [], "o", color=ORDER_COLORS[o], ls="none", label=f"on the {o:g}× line")
    if len(named) < len(seen):
        ax.plot([], [], "o", color=ORDER_OTHER, ls="none", label="on another order line")
    if (~np.isfinite(order.to_numpy(dtype=float))).any():
        ax.plot([], [], "o", color=NO_ORDER, ls="none", label="on no order line")
    empty = pd.Series([""] * len(pts), index=pts.index)
    return pd.DataFrame(
        {
            "source": "test",
            "mode": pts.get("model_mode", empty),
            "whirl": pts.get("model_whirl", empty),
            "speed_rpm": pts["speed_rpm"].astype(float),
            "frequency_hz": pts["frequency_hz"].astype(float),
            "quantity": q,
            "harmonic_order": order,
        }
    )


def _draw_sweep_points(ax, pts: pd.DataFrame, rig: str) -> pd.DataFrame:  # noqa: ANN001
    """The sweep runs' Campbell points (campbell_test.csv, source sweep): stars; tidy rows."""
    ax.plot(
        pts["speed_rpm"].astype(float),
        pts["frequency_hz"].astype(float),
        "*",
        ms=9,
        mew=0.8,
        color="#F0E442",
        mec="#000000",
        ls="none",
        label=f"sweep points ({rig}, {len(pts)})",
    )
    empty = pd.Series([""] * len(pts), index=pts.index)
    return pd.DataFrame(
        {
            "source": "sweep",
            "mode": pts.get("model_mode", empty),
            "whirl": pts.get("model_whirl", empty),
            "speed_rpm": pts["speed_rpm"].astype(float),
            "frequency_hz": pts["frequency_hz"].astype(float),
            "quantity": pts["quantity"].astype(str) if "quantity" in pts.columns else empty,
            "harmonic_order": pts["harmonic_order"].map(_order_of)
            if "harmonic_order" in pts.columns
            else np.nan,
            "run_id": pts["run_id"].astype(str),
        }
    )


def _draw_critical_speeds(ax, r: ReducedResults, rig: str) -> pd.DataFrame | None:  # noqa: ANN001
    """The test critical speeds of ``rig`` (soft configurations), ± 1σ, on the 1× line."""
    cs = r.table("critical_speeds")
    if cs is None:
        return None
    cs = cs[(cs["system"].astype(str) == rig) & ~cs["configuration"].astype(str).map(is_rigid)]
    v = pd.to_numeric(cs["critical_speed_rpm"], errors="coerce")
    cs = cs[np.isfinite(v)]
    if cs.empty:
        return None
    rows = []
    for _, row in cs.sort_values(["configuration", "quantity"]).iterrows():
        v = float(row["critical_speed_rpm"])
        sig = float(pd.to_numeric(row.get("critical_speed_sigma_rpm", np.nan), errors="coerce"))
        pm = f" ± {sig:.0f}" if np.isfinite(sig) else ""
        q = str(row["quantity"])
        sweep = str(row.get("source", "ladder")) == "sweep"
        ax.axvline(v, color=COLORS["critical"], lw=0.8, ls="-." if sweep else "--", alpha=0.8)
        if np.isfinite(sig) and sig > 0:
            ax.axvspan(v - sig, v + sig, color=COLORS["critical"], alpha=0.15, lw=0)
        ax.plot(
            [v],
            [v / 60.0],
            QUANTITY_MARKERS.get(q, "o"),
            color=COLORS["critical"],
            ms=7,
            mew=1.4,
            mfc="none",
            ls="none",
            label=f"{'sweep' if sweep else 'test'} critical speed {q} ({row['configuration']}): "
            f"{v:.0f}{pm} rpm",
        )
        rows.append(
            {
                "source": "critical",
                "mode": "",
                "whirl": "",
                "speed_rpm": v,
                "frequency_hz": v / 60.0,
                "quantity": q,
                "harmonic_order": 1.0,
                "critical_speed_sigma_rpm": sig,
                "critical_source": "sweep" if sweep else "ladder",
            }
        )
    return pd.DataFrame(rows)


def _frequency_top(camp: Any, pts: pd.DataFrame | None, limit: float) -> float:
    """Top of the Campbell frequency axis: the modes' range, with room above.

    With a model, 1.25 × the highest model natural frequency over the speeds drawn; without,
    1.25 × the highest test peak that is a natural frequency (matched to a model mode, or on
    no order line), else the highest peak. Never above the usable band.
    """
    top = 0.0
    if camp is not None:
        f = np.asarray(camp.frequencies_hz, dtype=float)
        if np.isfinite(f).any():
            top = float(np.nanmax(f))
    elif pts is not None and not pts.empty:
        f = pts["frequency_hz"].astype(float)
        natural = pd.Series(False, index=pts.index)
        if "model_mode" in pts.columns:
            natural |= pts["model_mode"].fillna("").astype(str) != ""
        if "harmonic_order" in pts.columns:
            natural |= ~np.isfinite(pts["harmonic_order"].map(_order_of).astype(float))
        top = float((f[natural] if natural.any() else f).max())
    top = 1.25 * max(top, 8.0)
    return float(min(top, limit)) if np.isfinite(limit) else top
