"""Fig. 11: force tubes, the 1× force orbit at each speed stacked along the speed axis."""

from __future__ import annotations

import numpy as np
import pandas as pd

from mvtest.report.data import ReducedResults
from mvtest.report.figures.common import (
    FigureResult,
    ReportOptions,
    _missing,
    is_rigid,
)
from mvtest.report.modelctx import SYSTEM_OF_RIG, ModelContext
from mvtest.report.style import COLORS, legend, new_figure, style_axes


def orbit_points(
    x_amp: float, x_phase_deg: float, y_amp: float, y_phase_deg: float, n: int = 73
) -> tuple[np.ndarray, np.ndarray]:
    """Points of the orbit ``x = X cos(t + φx), y = Y cos(t + φy)`` over one revolution."""
    t = np.linspace(0.0, 2.0 * np.pi, n)
    return (
        x_amp * np.cos(t + np.deg2rad(x_phase_deg)),
        y_amp * np.cos(t + np.deg2rad(y_phase_deg)),
    )


def fig_force_tubes(
    r: ReducedResults, model: ModelContext | None, opts: ReportOptions
) -> list[FigureResult]:
    """Fig. 11: the 1× force orbit at each speed stacked into a tube, one per configuration."""
    orb = r.table("orbits")
    title0 = "Force tube"
    if orb is None:
        return [
            _missing(
                "fig11_force_tube",
                "fundamental",
                title0,
                "orbits.csv is missing (needs spin runs in both planes xz and yz)",
            )
        ]
    if "source" in orb.columns:  # the ladder's orbits: a sweep's dense rows are its own
        orb = orb[orb["source"] != "sweep"]
    sel = orb[(orb["quantity"] == "force") & (orb["order"].astype(float) == 1.0)]
    if sel.empty:
        return [
            _missing("fig11_force_tube", "fundamental", title0, "orbits.csv has no 1× force orbits")
        ]
    if "phase_ref" in sel.columns:
        # An orbit's shape needs the x and y phases on one time origin (tacho or one run).
        timed = ~sel["phase_ref"].fillna("").astype(str).str.startswith("none")
        if not timed.any():
            return [
                _missing(
                    "fig11_force_tube",
                    "fundamental",
                    title0,
                    "the xz and yz runs share no phase reference (no tacho channel): "
                    "orbit shapes are unknown",
                )
            ]
        sel = sel[timed]
    out = []
    if "system" not in sel.columns:
        sel = sel.assign(system="seismic")
    groups = sel.groupby([sel["configuration"].astype(str), sel["system"].astype(str)])
    pairs = sorted(groups.groups, key=lambda cs: (cs[1] != "seismic", is_rigid(cs[0]), cs))
    for conf, system in pairs:
        s = groups.get_group((conf, system)).sort_values("speed_rpm")
        # the paper's tubes are on the seismic mass; a Kistler (grounded) tube gets a suffix
        suffix = "" if system == "seismic" else f"_{SYSTEM_OF_RIG.get(system, system)}"
        fid = f"fig11_force_tube_{conf}{suffix}"
        title = (
            f"Force tube, {conf} wheel assembly"
            f"{'' if not suffix else ', ' + SYSTEM_OF_RIG.get(system, system)}"
        )
        color = COLORS["rigid" if is_rigid(conf) else "flexible"]
        fig = new_figure(8.0, 5.0)
        ax = fig.add_subplot(projection="3d")
        rows = []
        for _, o in s.iterrows():
            x, y = orbit_points(
                float(o["x_amplitude"]),
                float(o["x_phase_deg"]),
                float(o["y_amplitude"]),
                float(o["y_phase_deg"]),
            )
            sp = float(o["speed_rpm"])
            ax.plot(np.full_like(x, sp), x, y, color=color, lw=0.7)
            rows.append(
                pd.DataFrame({"speed_rpm": sp, "point": np.arange(x.size), "Fx": x, "Fy": y})
            )
        ax.plot(
            [], [], color=color, label=f"1× force orbit at each speed ({len(s)} speeds, {system})"
        )
        style_axes(ax, "Spin speed (rpm)", "Fx (N)", title)
        ax.set_zlabel("Fy (N)", fontsize=9)
        legend(ax)
        caption = (
            f"Orbit of the 1× interface force (Fx, Fy) over one revolution at each test "
            f"speed, configuration '{conf}', combined from the xz and yz runs' amplitudes "
            f"and phases (orbits.csv)."
        )
        out.append(
            FigureResult(
                fid, "fundamental", title, caption, "ok", fig, pd.concat(rows, ignore_index=True)
            )
        )
    return out
