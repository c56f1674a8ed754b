"""Figs. 12-13: the 1× force amplitude against speed, critical speeds and the model."""

from __future__ import annotations

import numpy as np
import pandas as pd

from mvtest.report.data import ReducedResults
from mvtest.report.figures.common import (
    FigureResult,
    ReportOptions,
    _mean_by,
    _missing,
    _preferred,
    is_rigid,
)
from mvtest.report.modelctx import SYSTEM_OF_RIG, ModelContext, ModelUnavailable
from mvtest.report.style import COLORS, figure_legend, new_figure, style_axes


def fig_amplitude(
    r: ReducedResults, model: ModelContext | None, opts: ReportOptions
) -> list[FigureResult]:
    """Figs. 12-13: 1× force amplitude against speed per plane, critical speeds, model."""
    h = r.table("harmonics")
    if h is None:
        return [
            _missing(
                "fig12_amplitude",
                "fundamental",
                "Imbalance amplitude against speed",
                "harmonics.csv is missing",
            )
        ]
    spin_ids = None
    runs = r.table("runs")
    if runs is not None:
        spin_ids = set(runs.loc[runs["kind"] == "spin", "run_id"])
    # seismic runs measure one plane each (xz: Fx, yz: Fy); a Kistler run gives Fx and Fy at
    # once whatever its plane label, so the panel is chosen by the quantity
    kist = h["system"] == "kistler"
    lat = h[
        (h["order"].astype(float) == 1.0)
        & (
            ((h["quantity"] == "Fx") & ((h["plane"] == "xz") | kist))
            | ((h["quantity"] == "Fy") & ((h["plane"] == "yz") | kist))
        )
    ]
    if spin_ids is not None:
        lat = lat[lat["run_id"].isin(spin_ids)]
    if lat.empty:
        return [
            _missing(
                "fig12_amplitude",
                "fundamental",
                "Imbalance amplitude against speed",
                "harmonics.csv has no 1× lateral force of spin runs",
            )
        ]
    cs = r.table("critical_speeds")
    out = []
    for conf in _preferred(list(lat["configuration"].astype(str)), ("flexible", "rigid")):
        num = "13" if is_rigid(conf) else "12"
        fid = f"fig{num}_amplitude_{conf}"
        title = f"Imbalance amplitude, {conf} wheel assembly"
        sc = lat[lat["configuration"].astype(str) == conf]
        fig = new_figure(9.0, 4.6)
        axes = fig.subplots(1, 2, sharey=True)
        rows = []
        why_model = "no model config given (--model)" if model is None else ""
        if is_rigid(conf) and model is not None:
            why_model = "the model config describes the soft suspension, not the rigid one"
        for ax, plane, q, k in zip(axes, ("xz", "yz"), ("Fx", "Fy"), (0, 1), strict=True):
            sp = sc[sc["quantity"] == q]
            style_axes(
                ax, "Spin speed (rpm)", f"1× amplitude of {q} (N)", f"{'ab'[k]}) {plane} plane"
            )
            if sp.empty:
                ax.text(0.5, 0.5, f"no {plane} runs", transform=ax.transAxes, ha="center")
                continue
            for system in _preferred(list(sp["system"].astype(str)), ("seismic", "kistler")):
                t = _mean_by(sp[sp["system"] == system], ["speed_rpm"])
                second = system != "seismic"
                ax.plot(
                    t["speed_rpm"],
                    t["amplitude"],
                    "s" if second else "o",
                    ms=3.5,
                    mfc="none",
                    ls="none",
                    color=COLORS["test2" if second else "test"],
                    label=f"test ({system}, mean over repeats)",
                )
                rows.append(t.assign(source="test", plane=plane, quantity=q, system=system))
                msys = SYSTEM_OF_RIG.get(system, "coupled")
                if model is not None and not is_rigid(conf):
                    grid = np.linspace(0.0, float(t["speed_rpm"].max()), 241)
                    try:
                        resp = model.response(grid, msys)
                        amp = np.abs(np.asarray(resp.interface_force)[:, k])
                        ax.plot(
                            grid,
                            amp,
                            "--" if second else "-",
                            lw=1.2,
                            color=COLORS["model2" if second else "model"],
                            label=f"model imbalance response ({msys})",
                        )
                        rows.append(
                            pd.DataFrame(
                                {
                                    "speed_rpm": grid,
                                    "amplitude": amp,
                                    "n_repeats": 0,
                                    "source": "model",
                                    "plane": plane,
                                    "quantity": q,
                                    "system": system,
                                }
                            )
                        )
                    except ModelUnavailable as exc:
                        why_model = str(exc)
                    ident = getattr(model, "identified", None)
                    if ident is not None:
                        try:
                            resp = ident.response(grid, msys)
                            amp = np.abs(np.asarray(resp.interface_force)[:, k])
                            ax.plot(
                                grid,
                                amp,
                                "-." if second else ":",
                                lw=1.6,
                                color=COLORS["order"],
                                label=f"identified model ({msys})",
                            )
                            rows.append(
                                pd.DataFrame(
                                    {
                                        "speed_rpm": grid,
                                        "amplitude": amp,
                                        "n_repeats": 0,
                                        "source": "identified",
                                        "plane": plane,
                                        "quantity": q,
                                        "system": system,
                                    }
                                )
                            )
                        except ModelUnavailable as exc:
                            why_model = str(exc)
            if cs is not None:
                c = cs[
                    (cs["configuration"].astype(str) == conf)
                    & (cs["plane"] == plane)
                    & (cs["quantity"] == q)
                ]
                for _, row in c.iterrows():
                    v = float(row["critical_speed_rpm"])
                    sig = float(row.get("critical_speed_sigma_rpm", np.nan))
                    if np.isfinite(v):
                        pm = f" ± {sig:.0f}" if np.isfinite(sig) else ""
                        sweep = str(row.get("source", "ladder")) == "sweep"
                        ax.axvline(
                            v,
                            color=COLORS["critical"],
                            lw=1.0,
                            ls="-." if sweep else (":" if row["system"] != "seismic" else "--"),
                            label=f"{'sweep' if sweep else 'test'} critical speed {v:.0f}{pm} "
                            f"rpm ({row['system']}{', ' + str(row['run_id']) if sweep else ''})",
                        )
                        if np.isfinite(sig) and sig > 0:  # the 1σ band of the fitted peak
                            ax.axvspan(v - sig, v + sig, color=COLORS["critical"], alpha=0.15, lw=0)
                        rows.append(
                            pd.DataFrame(
                                {
                                    "speed_rpm": [v],
                                    "amplitude": [np.nan],
                                    "n_repeats": [0],
                                    "source": ["critical"],
                                    "plane": [plane],
                                    "quantity": [q],
                                    "system": [row["system"]],
                                }
                            )
                        )
        figure_legend(fig)
        caption = (
            f"Peak amplitude of the 1× lateral interface force against spin speed, "
            f"configuration '{conf}' (xz plane: Fx, yz plane: Fy), mean over repeats; "
            f"dashed: the experimental critical speeds (critical_speeds.csv: peak of the fitted "
            f"single-mode response), shaded ± 1σ."
        )
        if (
            cs is not None
            and "source" in cs.columns
            and (
                (cs["configuration"].astype(str) == conf) & (cs["source"].astype(str) == "sweep")
            ).any()
        ):
            caption += (
                " Dash-dotted: the sweep runs' critical speeds (corrected for the sweep rate; "
                "their 1× tracks are in the sweep section)."
            )
        ident_ctx = getattr(model, "identified", None)
        if ident_ctx is not None and not is_rigid(conf):
            caption += (
                " Solid/dashed: the a-priori model config; dotted/dash-dotted (pink): the model"
                f" identified from this test ({ident_ctx.path.name})."
            )
        if why_model:
            caption += f" Model curve not drawn: {why_model}."
        out.append(
            FigureResult(
                fid, "fundamental", title, caption, "ok", fig, pd.concat(rows, ignore_index=True)
            )
        )
    return out
