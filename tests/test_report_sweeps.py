"""The report's sweep part (issue 12): the sweep figures and table on the shipped sample
campaign (one seismic coast-down per plane, 5000 → 2000 rpm at 300 rpm/s), and none of it for
a campaign without sweeps.

References: sample_data/truth.json (the simulator's steady-state critical speed of each
plane, the wheel model's closed form) for the corrected critical speed; the reduced CSV
tables, read here with pandas independently of the report, for what the figures and tables
show; the COT 1× track for the rpm–order map (Parseval: a line's power is in its bin and
the two beside it under a Hann window).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mvtest.report import build_report
from mvtest.report.data import load_reduced
from mvtest.report.figures import BUILDERS, ReportOptions
from mvtest.report.figures.sweeps import (
    SECTION,
    fig_sweep_ladder,
    fig_sweep_maps,
    fig_sweep_orders,
    sweep_ladder_rows,
    sweep_run_ids,
)
from mvtest.report.html import document_plan
from mvtest.report.modelctx import ModelContext
from mvtest.report.style import save_figure
from mvtest.report.tables import build_tables, table_critical, table_sweeps

sys.path.insert(0, str(Path(__file__).parent))
import test_report_fixture as fx  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RUNS = {"coastdown-flex-xz-r1": ("xz", "Fx"), "coastdown-flex-yz-r1": ("yz", "Fy")}


@pytest.fixture(scope="module")
def reduced(sample_reduced):
    return load_reduced(sample_reduced.parent)


@pytest.fixture(scope="module")
def model():
    return ModelContext.load(ROOT / "configs" / "paper-wheel.toml")


@pytest.fixture(scope="module")
def csv(sample_reduced):
    """The reduced tables as pandas reads them, not through the report."""
    return {
        n: pd.read_csv(sample_reduced / f"{n}.csv", dtype={"run_id": str})
        for n in ("runs", "harmonics", "critical_speeds", "order_tracks", "campbell_test")
    }


@pytest.fixture(scope="module")
def figures(reduced, model):
    opts = ReportOptions()
    out = {}
    for b in (fig_sweep_ladder, fig_sweep_orders, fig_sweep_maps):
        out.update({f.id: f for f in b(reduced, model, opts)})
    return out


def _sweep_cs(csv, run_id, q):
    cs = csv["critical_speeds"]
    row = cs[(cs["source"] == "sweep") & (cs["run_id"] == run_id) & (cs["quantity"] == q)]
    assert len(row) == 1, (run_id, q)
    return row.iloc[0]


def test_coastdown_critical_speed_is_within_10_rpm_of_truth_and_its_shift_is_reported(csv):
    truth = json.loads((ROOT / "sample_data" / "truth.json").read_text())
    per_run = truth["speed_sweeps"]["per_run"]
    assert set(per_run) == set(RUNS)
    for rid, (plane, q) in RUNS.items():
        want = float(per_run[rid]["steady_critical_speed_rpm"][plane])
        row = _sweep_cs(csv, rid, q)
        assert row["method"] == "sdof-fit-1x+sweep-rate"
        # the target: within 10 rpm of the steady-state truth after the correction
        # (measured 3696.9 vs 3697.7 for xz Fx, 3564.4 vs 3560.9 for yz Fy)
        assert abs(float(row["critical_speed_rpm"]) - want) <= 10.0, (
            rid,
            row["critical_speed_rpm"],
        )
        assert float(row["sweep_rate_rpm_s"]) < 0  # a coast-down
        unc, shift = float(row["uncompensated_critical_speed_rpm"]), float(row["sweep_shift_rpm"])
        # the shift is reported, and a coast-down shows the peak late, i.e. below the steady one
        assert shift < 0 and abs(shift) > 0.5
        assert unc < float(row["critical_speed_rpm"])
        assert shift == pytest.approx(unc - float(row["critical_speed_rpm"]), abs=1e-6)
        assert str(row["sweep_correction_reliable"]).lower() == "true"


def test_campaign_with_sweeps_has_the_sweep_figures_and_they_render(figures, tmp_path):
    want = {"fig_sweep_ladder_flexible"} | {
        f"fig_sweep_{k}_{rid}" for rid in RUNS for k in ("orders", "map")
    }
    assert set(figures) == want
    for fid, f in figures.items():
        assert f.ok, (fid, f.status)
        assert f.section == SECTION
        assert f.data is not None and len(f.data) > 0
        (png,) = save_figure(f.figure, tmp_path / fid, ("png",))
        data = png.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000, fid
        assert "coastdown" in f.caption  # the caption names the source run(s)
    cap = figures["fig_sweep_ladder_flexible"].caption
    assert "sdof-fit-1x+sweep-rate" in cap and "as measured" in cap and "→ corrected" in cap
    assert "cot" in figures["fig_sweep_orders_coastdown-flex-xz-r1"].caption
    assert "vold_kalman" in figures["fig_sweep_orders_coastdown-flex-xz-r1"].caption


def _points(ax, prefix):
    return sum(len(ln.get_xdata()) for ln in ax.get_lines() if ln.get_label().startswith(prefix))


def test_overlay_draws_every_ladder_and_sweep_row_and_both_critical_speeds(figures, reduced, csv):
    f = figures["fig_sweep_ladder_flexible"]
    h = csv["harmonics"]
    cs = csv["critical_speeds"]
    axes = [ax for ax in f.figure.axes if ax.get_title()]  # the panels, not the insets
    assert len(axes) == 4
    for ax in axes:
        plane, q = ax.get_title().split(") ")[1].replace(" plane", "").split(", ")
        sel = h[
            (h["system"] == "seismic")
            & (h["configuration"] == "flexible")
            & (h["plane"] == plane)
            & (h["quantity"] == q)
            & (h["order"] == 1.0)
        ]
        ladder = sel[(sel["source"] == "ladder") & (sel["kind"] == "spin")]
        sweep = sel[sel["source"] == "sweep"]
        assert len(ladder) >= 10 and len(sweep) >= 50
        assert _points(ax, "ladder 1×") == len(ladder), (plane, q)
        assert _points(ax, "sweep 1×") == len(sweep), (plane, q)
        lad_rows, sw_rows = sweep_ladder_rows(reduced, "seismic", "flexible", plane, q)
        assert len(lad_rows) == len(ladder) and len(sw_rows) == len(sweep)
        d = f.data[(f.data["plane"] == plane) & (f.data["quantity"] == q)]
        assert (d["source"] == "ladder").sum() == len(ladder)
        assert (d["source"] == "sweep").sum() == len(sweep)
        # both critical speeds and the uncompensated peak, with the CSV's values
        c = cs[(cs["configuration"] == "flexible") & (cs["plane"] == plane) & (cs["quantity"] == q)]
        c = c[c["system"] == "seismic"]
        lad_v = float(c.loc[c["source"] == "ladder", "critical_speed_rpm"].iloc[0])
        sw = c[c["source"] == "sweep"].iloc[0]
        drawn = {
            s: float(d.loc[d["source"] == s, "speed_rpm"].iloc[0])
            for s in ("critical_ladder", "critical_sweep", "uncompensated_sweep")
        }
        assert drawn["critical_ladder"] == lad_v
        assert drawn["critical_sweep"] == float(sw["critical_speed_rpm"])
        assert drawn["uncompensated_sweep"] == float(sw["uncompensated_critical_speed_rpm"])
        vlines = {
            round(float(ln.get_xdata()[0]), 6)
            for ln in ax.get_lines()
            if len(ln.get_xdata()) == 2 and ln.get_xdata()[0] == ln.get_xdata()[1]
        }
        assert {round(v, 6) for v in drawn.values()} <= vlines


def test_order_tracks_figure_plots_the_runs_rows_of_both_methods(figures, csv):
    ot = csv["order_tracks"]
    for rid, (_plane, q) in RUNS.items():
        f = figures[f"fig_sweep_orders_{rid}"]
        mine = ot[ot["run_id"] == rid]
        assert len(f.data) == len(mine)
        assert np.array_equal(f.data["amplitude"].to_numpy(), mine["amplitude"].to_numpy())
        amp_ax = next(ax for ax in f.figure.axes if ax.get_title() == f"a) {q}, amplitude")
        n_cot = len(mine[(mine["quantity"] == q) & (mine["method"] == "cot")])
        n_vk = len(mine[(mine["quantity"] == q) & (mine["method"] == "vold_kalman")])
        assert n_cot > 0 and n_vk > 0
        marks = sum(len(ln.get_xdata()) for ln in amp_ax.get_lines() if ln.get_marker() == "o")
        lines = sum(
            len(ln.get_xdata())
            for ln in amp_ax.get_lines()
            if ln.get_marker() in ("None", None, "") and ln.get_linestyle() == "-"
        )
        assert marks == n_cot and lines == n_vk


def test_rpm_order_map_holds_the_1x_track_power(figures, csv):
    """Σ of the map's mean square over the 1× bin and its two neighbours = A²/2 (Hann, Parseval)."""
    ot = csv["order_tracks"]
    for rid, (_plane, q) in RUNS.items():
        d = figures[f"fig_sweep_map_{rid}"].data
        m = d[(d["kind"] == "order_map") & (d["quantity"] == q)]
        near = m[(m["order"] - 1.0).abs() <= 0.126]
        track = ot[
            (ot["run_id"] == rid)
            & (ot["quantity"] == q)
            & (ot["method"] == "cot")
            & (ot["order"] == 1.0)
        ]
        n = 0
        for (lo, hi), g in near.groupby(["speed_lo_rpm", "speed_hi_rpm"]):
            blocks = track[(track["speed_rpm"] >= lo) & (track["speed_rpm"] < hi)]
            if blocks.empty or not np.isfinite(g["value"]).all():
                continue
            assert len(g) == 3
            amp = np.sqrt(2.0 * g["value"].sum())
            ref = np.sqrt(np.mean(blocks["amplitude"] ** 2))
            # 2 %: measured ≤ 0.7 %; the noise in the two side bins and the 1× changing within
            # a 100 rpm bin near the resonance are what is left
            assert amp == pytest.approx(ref, rel=0.02), (rid, lo)
            n += 1
        assert n >= 20


def test_sweep_table_numbers_are_the_csvs(reduced, model, csv):
    t = table_sweeps(reduced, model)
    assert t is not None and t.ok and t.section == SECTION
    df = t.data
    assert set(df["run_id"]) == set(RUNS)
    runs = csv["runs"].set_index("run_id")
    for _, row in df.iterrows():
        rid, q = row["run_id"], row["quantity"]
        run = runs.loc[rid]
        assert row["sweep_rate_rpm_s"] == float(run["sweep_rate_rpm_s"])
        assert row["speed_start_rpm"] == float(run["speed_start_measured_rpm"])
        assert row["speed_end_rpm"] == float(run["speed_end_measured_rpm"])
        assert row["speed_source"] == run["speed_source"] == "tacho"
        assert row["direction"] == "coast-down"
        c = _sweep_cs(csv, rid, q)
        assert row["corrected_rpm"] == float(c["critical_speed_rpm"])
        assert row["uncompensated_rpm"] == float(c["uncompensated_critical_speed_rpm"])
        assert row["shift_rpm"] == float(c["sweep_shift_rpm"])
        assert row["flagged"] == "no"
        cs = csv["critical_speeds"]
        lad = cs[
            (cs["source"] == "ladder")
            & (cs["system"] == "seismic")
            & (cs["configuration"] == "flexible")
            & (cs["plane"] == run["plane"])
            & (cs["quantity"] == q)
        ]
        assert row["ladder_rpm"] == float(lad["critical_speed_rpm"].iloc[0])
    # every lateral load of both runs (Fx, My; Fy, Mx)
    assert sorted(df["quantity"]) == ["Fx", "Fy", "Mx", "My"]


def test_table2_shows_the_sweep_rows_beside_the_ladder_rows(reduced, model, csv):
    t = table_critical(reduced, model)
    df = t.data
    assert list(df.columns[-3:]) == ["source", "test_run_id", "test_uncompensated_rpm"]
    coupled = df[df["system"] == "coupled"]
    for rid, (plane, q) in RUNS.items():
        rows = coupled[(coupled["plane"] == plane) & (coupled["quantity"] == q)]
        assert list(rows["source"]) == ["ladder", "sweep"]  # the sweep's row right after
        sw = rows[rows["source"] == "sweep"].iloc[0]
        c = _sweep_cs(csv, rid, q)
        assert sw["test_run_id"] == rid
        assert sw["test_rpm"] == float(c["critical_speed_rpm"])
        assert sw["test_uncompensated_rpm"] == float(c["uncompensated_critical_speed_rpm"])
        assert sw["test_method"] == "sdof-fit-1x+sweep-rate"
    assert "sweep" in t.caption


def test_campbell_marks_the_sweep_points_apart(reduced, model, csv):
    from mvtest.report.figures import fig_campbell

    f = {x.id: x for x in fig_campbell(reduced, model, ReportOptions())}["fig04_campbell_coupled"]
    ct = csv["campbell_test"]
    want = ct[(ct["source"] == "sweep") & (ct["system"] == "seismic")]
    assert len(want) == 4
    stars = [ln for ln in f.figure.axes[0].get_lines() if ln.get_marker() == "*"]
    assert len(stars) == 1 and len(stars[0].get_xdata()) == len(want)
    got = f.data[f.data["source"] == "sweep"]
    assert sorted(got["speed_rpm"]) == sorted(want["speed_rpm"].astype(float))
    assert "sweep" in f.caption


def test_sweep_figures_and_table_are_registered_in_their_section(reduced, model, figures):
    assert {fig_sweep_ladder, fig_sweep_orders, fig_sweep_maps} <= set(BUILDERS)
    tables = build_tables(reduced, model)
    assert "table_sweeps" in {t.id for t in tables}
    plan = document_plan(list(figures.values()), tables, {})
    sec = next(s for s in plan if s.id == SECTION)
    ids = {it.id for it in sec.items}
    assert set(figures) | {"table_sweeps"} <= ids
    assert all(it.number for it in sec.items)


def test_campaign_without_sweeps_has_no_sweep_figure_table_or_section(tmp_path):
    st = fx.make_store(tmp_path / "store").store
    r = load_reduced(st)
    assert sweep_run_ids(r) == []
    assert table_sweeps(r, None) is None
    for b in (fig_sweep_ladder, fig_sweep_orders, fig_sweep_maps):
        assert b(r, None, ReportOptions()) == []
    rep = build_report(st, tmp_path / "out", interactive=False)
    assert not [f.id for f in rep.figures if "sweep_" in f.id]
    assert "table_sweeps" not in {t.id for t in rep.tables}
    html = rep.html.read_text(encoding="utf-8")
    assert 'id="sec-sweeps"' not in html and "coast-downs" not in html
    assert 'id="sec-fundamental"' in html  # the other sections stay, empty or not


def test_the_ladder_orbit_figures_leave_the_sweeps_orbits_out(reduced):
    """orbits.csv carries the coast-downs' dense 1× orbits (source = sweep); Fig. 11's orbit
    axes and force tube are the ladder's: every plotted speed is a ladder row's."""
    from mvtest.report.figures.orbits import fig_force_tubes
    from mvtest.report.figures.trends import fig_orbit_axes

    orb = reduced.table("orbits")
    assert (orb["source"] == "sweep").any() and (orb["source"] == "ladder").any()
    ladder = orb[(orb["source"] == "ladder") & (orb["order"].astype(float) == 1.0)]
    checked = 0
    for f in fig_orbit_axes(reduced, None, ReportOptions()):
        if not f.ok:
            continue
        conf = f.id.removeprefix("fig11_orbit_axes_")
        system = "kistler" if conf.endswith("_grounded") else "seismic"
        conf = conf.removesuffix("_grounded")
        want = ladder[(ladder["configuration"] == conf) & (ladder["system"] == system)]
        if "added_mass_kg" in want.columns:
            want = want[~(want["added_mass_kg"].astype(float) > 0)]
        got = f.data[f.data["axis"] == "semi_major"]
        assert len(got) == len(want) > 0, f.id
        checked += conf == "flexible" and system == "seismic"  # the sweeps' configuration
    assert checked == 1
    tubes = [f for f in fig_force_tubes(reduced, None, ReportOptions()) if f.ok]
    assert tubes
