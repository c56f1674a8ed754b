"""Against speed: rms of every load, each harmonic order with its law, the 1× orbit's axes.

The rms and band rms of every load, each harmonic order with its C·Ω² law, and the 1× orbit's
semi-axes (the 2-D companion of the Fig. 11 tube).

None of these is a figure of the paper; they are what a lab reads beside it: how the broadband
level grows with speed in every measured component (Fz and Mz included, from the Kistler
table), whether each harmonic follows the imbalance law ``F = C Ω²`` the empirical model
(harmonic_model.csv) fitted, and how round the 1× orbit is at each speed.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from mvtest.report.data import ReducedResults
from mvtest.report.figures.common import (
    FigureResult,
    ReportOptions,
    _missing,
    _unit_scale,
    is_rigid,
)
from mvtest.report.modelctx import SYSTEM_OF_RIG, ModelContext
from mvtest.report.style import COLORS, figure_legend, new_figure, style_axes

#: The loads, in the order of their panels.
LOADS: tuple[str, ...] = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")
#: Line colour of each band (``all`` = whole band) and of each harmonic order.
_BAND_COLORS = ("#000000", "#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00")
_ORDER_COLORS = {0.5: "#9467BD", 1.0: "#D62728", 2.0: "#8C564B", 3.0: "#E377C2",
                 4.0: "#7F7F7F", 5.0: "#BCBD22"}  # fmt: skip


def _system_of_runs(r: ReducedResults, df: pd.DataFrame) -> pd.Series:
    """The ``system`` of each row of a table keyed by run_id (seismic when unknown)."""
    runs = r.table("runs")
    if runs is None:
        return pd.Series("seismic", index=df.index)
    m = dict(zip(runs["run_id"].astype(str), runs["system"].astype(str), strict=True))
    return df["run_id"].astype(str).map(m).fillna("seismic")


def _spin_only(r: ReducedResults, df: pd.DataFrame) -> pd.DataFrame:
    runs = r.table("runs")
    if runs is None:
        return df[df["speed_rpm"].astype(float) > 0]
    spin = set(runs.loc[runs["kind"].astype(str) == "spin", "run_id"].astype(str))
    return df[df["run_id"].astype(str).isin(spin)]


def _num(row: pd.Series, key: str) -> float:
    try:
        return float(row[key]) if key in row.index else float("nan")
    except (TypeError, ValueError):
        return float("nan")


def _grid(n: int) -> tuple[int, int]:
    return (1, n) if n <= 3 else (2, (n + 1) // 2)


def fig_rms_speed(
    r: ReducedResults, model: ModelContext | None, opts: ReportOptions
) -> list[FigureResult]:
    """The rms and band rms (band_rms.csv) against speed of every load, per configuration.

    One panel per measured load (Fx, Fy, Fz, Mx, My, Mz: what the runs measured), one line per
    band (``all`` = the whole band), the mean over repeats and planes' runs at each speed.
    """
    b = r.table("band_rms")
    if b is None:
        return [
            _missing("fig_rms_speed", "suspension", "rms against speed", "band_rms.csv is missing")
        ]
    b = _spin_only(r, b[b["quantity"].astype(str).isin(LOADS)])
    if b.empty:
        return [
            _missing(
                "fig_rms_speed",
                "suspension",
                "rms against speed",
                "band_rms.csv has no force or moment rows of spin runs",
            )
        ]
    b = b.assign(system=_system_of_runs(r, b))
    out = []
    groups = b.groupby([b["configuration"].astype(str), b["system"]])
    keys = sorted(groups.groups, key=lambda cs: (cs[1] != "seismic", is_rigid(cs[0]), cs))
    for conf, system in keys:
        g = groups.get_group((conf, system))
        suffix = "" if system == "seismic" else f"_{SYSTEM_OF_RIG.get(system, system)}"
        fid = f"fig_rms_speed_{conf}{suffix}"
        title = f"rms against speed, {conf} wheel assembly" + (
            f", {SYSTEM_OF_RIG.get(system, system)}" if suffix else ""
        )
        loads = [q for q in LOADS if q in set(g["quantity"].astype(str))]
        nr, nc = _grid(len(loads))
        fig = new_figure(3.2 * nc + 1.0, 2.6 * nr + 1.0)
        axes = np.atleast_1d(fig.subplots(nr, nc, squeeze=False)).ravel()
        for ax in axes[len(loads) :]:
            ax.set_visible(False)
        bands = (
            g[["band", "band_lo_hz", "band_hi_hz"]]
            .drop_duplicates("band")
            .assign(_all=lambda d: d["band"].astype(str) != "all")
            .sort_values(["_all", "band_lo_hz", "band"])
        )
        rows = []
        for ax, q in zip(axes, loads, strict=False):
            gq = g[g["quantity"].astype(str) == q]
            unit = str(gq["unit"].iloc[0])
            scale, sunit = _unit_scale(unit)
            for k, (_, band) in enumerate(bands.iterrows()):
                gb = gq[gq["band"].astype(str) == str(band["band"])]
                if gb.empty:
                    continue
                t = (
                    gb.groupby(gb["speed_rpm"].astype(float))["rms"]
                    .agg(["mean", "count"])
                    .reset_index()
                )
                lo, hi = float(band["band_lo_hz"]), float(band["band_hi_hz"])
                name = "whole band" if str(band["band"]) == "all" else str(band["band"])
                ax.plot(
                    t["speed_rpm"],
                    t["mean"] * scale,
                    "o-",
                    ms=2.5,
                    lw=0.9,
                    color=_BAND_COLORS[k % len(_BAND_COLORS)],
                    label=f"{name} ({lo:g}–{hi:g} Hz)",
                )
                rows.append(
                    pd.DataFrame(
                        {
                            "quantity": q,
                            "band": str(band["band"]),
                            "band_lo_hz": lo,
                            "band_hi_hz": hi,
                            "speed_rpm": t["speed_rpm"],
                            "rms": t["mean"],
                            "unit": unit,
                            "n_runs": t["count"],
                        }
                    )
                )
            ax.set_yscale("log")
            style_axes(ax, "Spin speed (rpm)", f"rms of {q} ({sunit})", q)
        figure_legend(fig, ncol=3)
        caption = (
            f"rms of every measured load against spin speed, configuration '{conf}' "
            f"({system}): one line per band of band_rms.csv (whole band and the named bands), "
            f"mean over the runs at each speed."
        )
        out.append(
            FigureResult(
                fid, "suspension", title, caption, "ok", fig, pd.concat(rows, ignore_index=True)
            )
        )
    return out


def harmonic_law(c: float, speed_rpm: np.ndarray) -> np.ndarray:
    """The empirical harmonic model's amplitude ``|C| Ω²`` (Ω in rad/s) at ``speed_rpm``."""
    omega = np.asarray(speed_rpm, dtype=float) * (np.pi / 30.0)
    return abs(float(c)) * omega**2


def fig_harmonic_orders(
    r: ReducedResults, model: ModelContext | None, opts: ReportOptions
) -> list[FigureResult]:
    """Each harmonic order's amplitude against speed with its fitted ``C Ω²`` law.

    Per (configuration, system), one panel per load of harmonic_model.csv; per order, the test
    amplitudes (mean over repeats, harmonics.csv) and the law: solid up to the fit's
    ``max_speed_rpm`` (the speeds it was fitted on), dotted beyond (extrapolated).
    """
    hm, h = r.table("harmonic_model"), r.table("harmonics")
    fid0, t0 = "fig_harmonic_orders", "Harmonic amplitudes against speed"
    if hm is None or h is None:
        return [
            _missing(fid0, "harmonic_model", t0, "harmonic_model.csv or harmonics.csv is missing")
        ]
    if "system" not in hm.columns:
        hm = hm.assign(system="seismic")
    if "added_mass_kg" in hm.columns:  # the imbalance of a test mass is another experiment
        hm = hm[~(hm["added_mass_kg"].astype(float) > 0)]
    h = _spin_only(r, h)
    if "added_mass_kg" in h.columns:
        h = h[~(h["added_mass_kg"].astype(float) > 0)]
    out = []
    groups = hm.groupby([hm["configuration"].astype(str), hm["system"].astype(str)])
    keys = sorted(groups.groups, key=lambda cs: (cs[1] != "seismic", is_rigid(cs[0]), cs))
    for conf, system in keys:
        g = groups.get_group((conf, system))
        suffix = "" if system == "seismic" else f"_{SYSTEM_OF_RIG.get(system, system)}"
        fid = f"fig_harmonic_orders_{conf}{suffix}"
        title = f"Harmonic amplitudes against speed, {conf} wheel assembly" + (
            f", {SYSTEM_OF_RIG.get(system, system)}" if suffix else ""
        )
        panels = sorted(
            {(str(p), str(q)) for p, q in zip(g["plane"], g["quantity"], strict=True)},
            key=lambda pq: (LOADS.index(pq[1]) if pq[1] in LOADS else 99, pq),
        )
        nr, nc = _grid(len(panels))
        fig = new_figure(3.4 * nc + 1.0, 2.8 * nr + 1.2)
        axes = np.atleast_1d(fig.subplots(nr, nc, squeeze=False)).ravel()
        for ax in axes[len(panels) :]:
            ax.set_visible(False)
        ht = h[(h["configuration"].astype(str) == conf) & (h["system"].astype(str) == system)]
        rows = []
        for ax, (plane, q) in zip(axes, panels, strict=False):
            gp = g[(g["plane"].astype(str) == plane) & (g["quantity"].astype(str) == q)]
            unit = "N" if q.startswith("F") else "N·m"
            scale, sunit = _unit_scale(unit)
            # a Kistler run measures every load whatever its plane label: match by quantity
            hq = ht[ht["quantity"].astype(str) == q]
            if system == "seismic":
                hq = hq[hq["plane"].astype(str) == plane]
            top = float(hq["speed_rpm"].astype(float).max()) if not hq.empty else 0.0
            low = hq["speed_rpm"].astype(float)
            low = float(low[low > 0].min()) if (low > 0).any() else np.nan
            for _, m in gp.sort_values("order").iterrows():
                o = float(m["order"])
                c = _ORDER_COLORS.get(o, "#17BECF")
                ho = hq[np.isclose(hq["order"].astype(float), o)]
                if not ho.empty:
                    t = ho.groupby(ho["speed_rpm"].astype(float))["amplitude"].mean()
                    ax.plot(
                        t.index,
                        t.to_numpy() * scale,
                        "o",
                        ms=3,
                        mfc="none",
                        color=c,
                        ls="none",
                        label=f"{o:g}× test (mean over repeats)",
                    )
                    rows.append(
                        pd.DataFrame(
                            {
                                "trace": "test",
                                "plane": plane,
                                "quantity": q,
                                "order": o,
                                "speed_rpm": t.index.to_numpy(),
                                "amplitude": t.to_numpy(),
                                "C": np.nan,
                            }
                        )
                    )
                vmax = float(m["max_speed_rpm"])
                vmin = _num(m, "min_speed_rpm")
                vmin = min(v for v in (vmin, low, vmax) if np.isfinite(v) and v > 0)
                # log-log: the law is a line of slope 2 from the slowest speed drawn
                fit = np.geomspace(vmin, vmax, 41) if vmax > vmin else np.array([vmax])
                ax.plot(
                    fit,
                    harmonic_law(m["C"], fit) * scale,
                    "-",
                    lw=1.1,
                    color=c,
                    label=f"{o:g}× law C·Ω²",
                )
                beyond = np.geomspace(vmax, max(top, vmax), 31)
                if top > vmax:
                    ax.plot(beyond, harmonic_law(m["C"], beyond) * scale, ":", lw=1.0, color=c)
                law = np.concatenate([fit, beyond[1:] if top > vmax else []])
                rows.append(
                    pd.DataFrame(
                        {
                            "trace": "law",
                            "plane": plane,
                            "quantity": q,
                            "order": o,
                            "speed_rpm": law,
                            "amplitude": harmonic_law(m["C"], law),
                            "C": float(m["C"]),
                        }
                    )
                )
            ax.set_xscale("log")
            ax.set_yscale("log")
            from matplotlib.ticker import LogLocator, NullFormatter, ScalarFormatter

            ax.xaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
            ax.xaxis.set_major_formatter(ScalarFormatter())
            ax.xaxis.set_minor_formatter(NullFormatter())
            style_axes(ax, "Spin speed (rpm)", f"Amplitude of {q} ({sunit})", f"{q} ({plane})")
        figure_legend(fig, ncol=3)
        caption = (
            f"Amplitude of each harmonic order against spin speed, configuration '{conf}' "
            f"({system}, harmonics.csv, mean over repeats), with the empirical model's law "
            f"F = C·Ω² (harmonic_model.csv, Ω in rad/s; a line of slope 2 on these log-log "
            f"axes): solid over the speeds it was fitted on (up to max_speed_rpm), dotted "
            f"beyond (extrapolated); the coefficients C are in the figure's CSV and the "
            f"harmonic-model table."
        )
        out.append(
            FigureResult(
                fid,
                "harmonic_model",
                title,
                caption,
                "ok",
                fig,
                pd.concat(rows, ignore_index=True) if rows else None,
            )
        )
    return out


def fig_orbit_axes(
    r: ReducedResults, model: ModelContext | None, opts: ReportOptions
) -> list[FigureResult]:
    """The 1× orbit's semi-major and semi-minor axes against speed (orbits.csv), 2-D.

    Per (configuration, system): force and moment panels; the x and y amplitudes beside the
    semi-axes (the only numbers when the two planes share no phase reference).
    """
    orb = r.table("orbits")
    fid0, t0 = "fig11_orbit_axes", "Orbit semi-axes against speed"
    if orb is None:
        return [_missing(fid0, "fundamental", t0, "orbits.csv is missing")]
    orb = orb[orb["order"].astype(float) == 1.0]
    if "source" in orb.columns:  # the ladder's orbits: a sweep's dense rows are its own
        orb = orb[orb["source"] != "sweep"]
    if "added_mass_kg" in orb.columns:
        orb = orb[~(orb["added_mass_kg"].astype(float) > 0)]
    if orb.empty:
        return [_missing(fid0, "fundamental", t0, "orbits.csv has no 1× orbit")]
    if "system" not in orb.columns:
        orb = orb.assign(system="seismic")
    out = []
    groups = orb.groupby([orb["configuration"].astype(str), orb["system"].astype(str)])
    keys = sorted(groups.groups, key=lambda cs: (cs[1] != "seismic", is_rigid(cs[0]), cs))
    for conf, system in keys:
        g = groups.get_group((conf, system))
        suffix = "" if system == "seismic" else f"_{SYSTEM_OF_RIG.get(system, system)}"
        fid = f"fig11_orbit_axes_{conf}{suffix}"
        title = f"1× orbit semi-axes, {conf} wheel assembly" + (
            f", {SYSTEM_OF_RIG.get(system, system)}" if suffix else ""
        )
        kinds = [k for k in ("force", "moment") if k in set(g["quantity"].astype(str))]
        fig = new_figure(4.2 * len(kinds) + 1.0, 4.2)
        axes = np.atleast_1d(fig.subplots(1, len(kinds), squeeze=False)).ravel()
        rows = []
        for ax, kind in zip(axes, kinds, strict=True):
            gk = g[g["quantity"].astype(str) == kind].sort_values("speed_rpm")
            unit = "N" if kind == "force" else "N·m"
            scale, sunit = _unit_scale(unit)
            sp = gk["speed_rpm"].astype(float).to_numpy()
            for col, style, color, lab in (
                ("semi_major", "o-", COLORS["flexible"], "semi-major axis"),
                ("semi_minor", "s-", COLORS["rigid"], "semi-minor axis"),
                ("x_amplitude", ":", COLORS["noise"], "x amplitude"),
                ("y_amplitude", "--", COLORS["noise"], "y amplitude"),
            ):
                v = pd.to_numeric(gk[col], errors="coerce").to_numpy(dtype=float)
                if not np.isfinite(v).any():
                    continue
                ax.plot(sp, v * scale, style, ms=3, lw=0.9, color=color, label=lab)
                rows.append(
                    pd.DataFrame(
                        {"quantity": kind, "axis": col, "speed_rpm": sp, "value": v, "unit": unit}
                    )
                )
            style_axes(ax, "Spin speed (rpm)", f"1× {kind} ({sunit})", kind)
        figure_legend(fig, ncol=4)
        caption = (
            f"Semi-major and semi-minor axes of the 1× {' and '.join(kinds)} orbit against spin "
            f"speed, configuration '{conf}' ({system}, orbits.csv), with the x and y "
            f"amplitudes: a circular orbit has equal axes, a line orbit a zero minor axis."
        )
        out.append(
            FigureResult(
                fid, "fundamental", title, caption, "ok", fig, pd.concat(rows, ignore_index=True)
            )
        )
    return out
