"""End to end on a simulated campaign: `mvtest simulate` → ingest → reduce, against truth.json."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from mvtest.io.store import Store
from mvtest.reduce import ReduceSettings, reduce_run, reduce_store


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    from mvtest.ingest import ingest_campaign
    from mvtest.simulate import simulate_campaign

    base = tmp_path_factory.mktemp("sim")
    simulate_campaign(base / "campaign", seed=1, preset="small")
    summary = ingest_campaign(base / "campaign" / "campaign.toml", base / "store")
    assert not summary.failed
    # Eq. 28 as published: the truth's "system" reading is what these tests compare with (the
    # paper's levels); the body variant is checked on its own below
    reduced = reduce_store(base / "store", settings=ReduceSettings(inertia="system"), jobs=2)
    truth = json.loads((base / "campaign" / "truth.json").read_text())
    return base / "store", truth, reduced


def _rows(root, name):
    with (root / "reduced" / f"{name}.csv").open(newline="") as fh:
        return list(csv.DictReader(fh))


def test_every_run_reduced(sim):
    root, truth, reduced = sim
    assert not reduced.failed
    # every run, the coast-downs included (order analysis, mvtest.reduce.sweeps)
    assert sum(t["kind"] == "sweep" for t in truth["runs"].values()) == 2
    assert reduced.runs_reduced == len(truth["runs"])


def test_fundamental_matches_truth_eq28_system(sim):
    # tacho-referenced complex 1× amplitude vs truth's Eq. 28 (system) expectation; lines at
    # ≥ 500 rpm stand 40+ dB above the noise, so 2 % covers amplitude and phase errors
    root, truth, _ = sim
    h = {(r["run_id"], r["quantity"]): r for r in _rows(root, "harmonics") if r["order"] == "1.0"}
    checked = 0
    for rid, tr in truth["runs"].items():
        if tr["system"] != "seismic" or tr["kind"] != "spin" or tr["speed_rpm"] < 500:
            continue
        t1 = tr["harmonics"][0]
        assert t1["order"] == 1.0
        z_true = complex(*t1["eq28"]["system"]["F"])
        q = "Fy" if tr["plane"] == "yz" else "Fx"
        r = h[(rid, q)]
        z = float(r["amplitude"]) * np.exp(1j * np.deg2rad(float(r["phase_deg"])))
        assert abs(z - z_true) <= 0.02 * abs(z_true), rid
        checked += 1
    assert checked > 20


def test_body_inertia_recovers_the_true_interface_load(sim):
    # NOTES 15: with the seismic body's mass and inertia Eq. 28 is exact on this rig
    root, truth, _ = sim
    st = Store.open(root)
    res = reduce_run(st, "flex-yz-3000-r1", ReduceSettings(inertia="body"))
    assert res.row["load_method"] == "eq28-body"
    (h,) = [r for r in res.harmonics if r["quantity"] == "Fy" and r["order"] == 1.0]
    z_true = complex(*truth["runs"]["flex-yz-3000-r1"]["harmonics"][0]["loads"]["Fy"])
    z = h["amplitude"] * np.exp(1j * np.deg2rad(h["phase_deg"]))
    assert abs(z - z_true) <= 0.02 * abs(z_true)  # 40 dB line: 2 % covers the noise


def test_critical_speeds_within_one_speed_step(sim):
    root, truth, _ = sim
    rows = _rows(root, "critical_speeds")
    checked = 0
    for system, models in truth["models"].items():
        model = models["flexible"]
        for plane, q in (("xz", "Fx"), ("yz", "Fy")):
            (r,) = [
                r
                for r in rows
                if r["system"] == system
                and r["configuration"] == "flexible"
                and r["quantity"] == q
                and r["main_ladder"] == "true"
            ]
            step = float(r["speed_step_rpm"])
            err = float(r["critical_speed_rpm"]) - model["critical_speed_rpm"][plane]
            sigma = float(r["critical_speed_sigma_rpm"])
            assert r["method"] == "sdof-fit-1x" and 0 < sigma < 10.0, r
            # 3σ of the lines' noise + 5 rpm: the single-mode fit's own bias on this wheel on a
            # 500 rpm ladder (<= 4 rpm noise-free). Seed 1: -4.0 ± 2.0, -0.5 ± 2.6 (seismic),
            # -4.4 ± 1.5, +0.2 ± 1.4 rpm (Kistler); the parabola was +19 to +104 rpm off.
            assert abs(err) <= min(step, 3 * sigma + 5.0), (system, plane, r)
            checked += 1
    assert checked == 4
    # the rigid wheel's first critical speed (~17000 rpm) lies beyond its 7000 rpm ladder
    rigid = [r for r in rows if r["configuration"] == "rigid"]
    assert rigid and all(r["critical_speed_rpm"] == "" for r in rigid)


def test_minimum_detectable_force_step(sim):
    root, truth, _ = sim
    sweep = truth["min_detectable_sweep"]
    (r,) = [
        r
        for r in _rows(root, "min_detectable")
        if r["configuration"] == sweep["configuration"] and r["quantity"] == "Fy"
    ]
    # expected from the truth: Eq. 28 (system) reads the line as imbalance × Ω² (truth
    # harmonic_model read_as), against the Eq. 28 force-noise ASD at the line over the run's T
    runs = {
        (t["configuration"], t["speed_rpm"]): t
        for t in truth["runs"].values()
        if t["kind"] == "spin"
    }
    expected, snr_true = None, {}
    for sp in sweep["speeds"]:
        if not sp["force_noise_asd_at_line_N_rtHz"]:
            continue
        t = runs[(sweep["configuration"], sp["speed_rpm"])]["duration_s"]
        line = sweep["imbalance_kg_m"] * (2 * math.pi * sp["spin_hz"]) ** 2
        noise = math.sqrt(2 * sp["force_noise_asd_at_line_N_rtHz"] ** 2 / t)
        snr_true[sp["speed_rpm"]] = 20 * math.log10(line / noise)
        if expected is None and snr_true[sp["speed_rpm"]] >= 10.0:
            expected = sp["speed_rpm"]
    assert expected is not None
    step = float(r["speed_step_rpm"])
    assert step == 10.0
    assert r["method"] == "omega2-fit" and "background noise" in r["criterion"]
    # Exact step, unless the truth's SNR at a neighbouring step lies within the estimate's
    # scatter of the threshold: the pooled background noise (n_runs x 4 s, 5 bins of 0.5 Hz,
    # ~2 n T B degrees of freedom) sets sigma = 4.34 sqrt(2 / dof) dB on 10 log10 N0.
    dof = 2 * int(r["noise_runs"]) * 4.0 * 2.5
    sigma_db = 10 / math.log(10) * math.sqrt(2 / dof)
    margin = min(10.0 - snr_true[expected - step], snr_true[expected] - 10.0)
    # seed 1: the truth's SNR is 9.7 dB at 130 rpm and 11.5 dB at 140 rpm (1.8 dB per step);
    # 0.3 dB of margin against sigma = 0.9 dB (3 noise runs): either neighbour is as likely
    tolerance = 0.0 if margin > 2 * sigma_db else step
    assert abs(float(r["speed_rpm"]) - expected) <= tolerance, (r["speed_rpm"], expected, margin)
    assert float(r["snr_db"]) >= 10.0


def test_harmonic_model_coefficients_within_5_percent(sim):
    root, truth, _ = sim
    rows = _rows(root, "harmonic_model")
    checked = []
    for cfg, model in truth["models"]["seismic"].items():
        for term in model["harmonic_model"]:
            for r in rows:
                if (r["configuration"], r["system"], float(r["order"])) != (
                    cfg,
                    "seismic",
                    term["order"],
                ):
                    continue
                if r["quantity"] not in ("Fx", "Fy"):
                    continue
                # a coefficient is comparable where the truth says the Ω² law holds and the
                # fit has at least 3 speeds; other rows are listed as known gaps in the report
                if int(r["n_points"]) < 3 or float(r["max_speed_rpm"]) > term["applies_below_rpm"]:
                    continue
                assert float(r["C"]) == pytest.approx(term["C_N_s2"], rel=0.05), (cfg, r)
                checked.append((cfg, term["order"], r["quantity"]))
    assert len(checked) >= 5, checked


def test_noise_rms_matches_the_expected_eq28_noise(sim):
    root, truth, _ = sim
    expected = truth["noise"]["eq28"]["system"]["force_rms_N"]
    rows = [
        r
        for r in _rows(root, "noise")
        if r["system"] == "seismic" and r["quantity"] in ("Fx", "Fy") and r["band"] == "all"
    ]
    assert rows
    for r in rows:
        # one 4 s noise run: the variance estimate of coloured noise scatters by a few %
        assert float(r["rms"]) == pytest.approx(expected, rel=0.1), r


def test_campbell_points_match_model_modes(sim, tmp_path):
    import shutil

    root, truth, _ = sim
    dst = tmp_path / "store"
    shutil.copytree(root, dst)
    from pathlib import Path

    import mvtest

    cfg = Path(mvtest.__file__).parents[2] / "configs" / "paper-wheel-cables.toml"
    summary = reduce_store(dst, settings=ReduceSettings(inertia="system"), model_config=cfg)
    assert summary.runs_reduced == 0 and summary.tables_rebuilt  # per-run results reused
    rows = [
        r
        for r in _rows(dst, "campbell_test")
        if r["kind"] == "standstill" and r["configuration"] == "flexible"
    ]
    assert rows and all(r["model_mode"] for r in rows)
    for r in rows:
        assert float(r["diff_hz"]) == pytest.approx(
            float(r["frequency_hz"]) - float(r["model_frequency_hz"]), abs=1e-9
        )
    # the flexible wheel's standstill modes (truth, coupled) show as peaks near them
    modes = truth["models"]["seismic"]["flexible"]["standstill_hz"]
    lateral = [f for plane in ("xz", "yz") for f in np.ravel(modes[plane])]
    near = [r for r in rows if min(abs(float(r["frequency_hz"]) - f) for f in lateral) < 2.0]
    assert near  # a 4 s standstill run resolves 0.5 Hz; 2 Hz allows for damping and leakage


@pytest.fixture(scope="module")
def sim_model(sim, tmp_path_factory):
    """The sample campaign reduced with the flexible wheel's model (per-run results reused)."""
    import shutil
    from pathlib import Path

    import mvtest

    root, truth, _ = sim
    dst = tmp_path_factory.mktemp("sim-model") / "store"
    shutil.copytree(root, dst)
    cfg = Path(mvtest.__file__).parents[2] / "configs" / "paper-wheel-cables.toml"
    reduce_store(dst, model_config=cfg)
    return dst, truth, cfg


def test_table1_attributes_standstill_peaks_by_quantity(sim_model):
    """Table 1 on the sample campaign: the axial cell holds Fz peaks only, the lateral cells
    lateral peaks only, and the test frequencies agree with the simulator's modes.

    Tolerance: a standstill run is 4 s, i.e. 3 Welch segments of 2 s (0.5 Hz bins), smoothed
    over 5 bins — ~30 degrees of freedom, ±25 % per smoothed bin. The top of a damped mode's
    hump is flat to that level over about half its half-power half-width ζ f either side, so a
    peak read there scatters by ~0.5 ζ f (1σ): ~1.2 Hz for the axial mode (ζ = 0.05 at 46 Hz),
    ~1.6 Hz for the lower lateral pair (ζ ≈ 0.12 at 28 Hz). The 0.5 Hz resolution is not
    what limits a standstill peak; one half-power half-width ζ f (2σ) is the bound used.
    """
    from mvtest.model import campbell, load_wheel_config
    from mvtest.report.data import load_reduced
    from mvtest.report.modelctx import ModelContext
    from mvtest.report.tables import table_standstill

    root, truth, cfg = sim_model
    t = table_standstill(load_reduced(root), ModelContext.load(cfg))
    assert t.ok, t.status
    df = t.data
    ct = [
        r
        for r in _rows(root, "campbell_test")
        if r["kind"] == "standstill" and r["configuration"] == "flexible"
    ]
    zeta = {}
    p = load_wheel_config(cfg)
    for system in ("grounded", "coupled"):
        c = campbell(p, [0.0], system)
        zeta[system] = dict(zip(c.mode_names, c.damping_ratio[0], strict=True))
    checked = 0
    for rig, system in (("kistler", "grounded"), ("seismic", "coupled")):
        modes = truth["models"][rig]["flexible"]["standstill_hz"]
        mine = df[(df["system"] == system) & (df["configuration"] == "flexible")]
        assert len(mine) == 3, mine
        ax = mine[mine["mode"] == "axial"].iloc[0]
        fz = [float(r["frequency_hz"]) for r in ct if r["system"] == rig and r["quantity"] == "Fz"]
        if rig == "kistler":
            # every Fz peak of the run lies within 20 % of the axial mode: all of them, and
            # nothing else, are the axial cell
            assert fz and ax["n_test_peaks"] == len(fz) and ax["test_quantities"] == "Fz"
            assert ax["test_hz"] == pytest.approx(np.mean(fz), rel=1e-12)
            tol = zeta[system]["omega_z"] * modes["axial"][0]
            assert abs(ax["test_hz"] - modes["axial"][0]) <= tol, (ax["test_hz"], tol)
            checked += 1
        else:  # a seismic run measures no Fz: the axial cell stays empty
            assert not fz and ax["n_test_peaks"] == 0 and np.isnan(ax["test_hz"])
        for row in mine[mine["mode"] != "axial"].itertuples():
            assert set(str(row.test_quantities).split(", ")) <= {"Fx", "Fy", "Mx", "My", ""}
            # each lateral peak of the cell against the truth's mode of its plane
            lo_hi = 0 if "lower" in row.mode else 1
            z = zeta[system]["omega2" if lo_hi == 0 else "omega1"]
            got = [
                r
                for r in ct
                if r["system"] == rig
                and r["quantity"] in ("Fx", "Fy", "Mx", "My")
                and abs(float(r["frequency_hz"]) - row.model_hz) <= 0.2 * row.model_hz
            ]
            assert row.n_test_peaks == len(got), (row, got)
            for r in got:
                f_true = modes[r["plane"]][lo_hi]
                assert abs(float(r["frequency_hz"]) - f_true) <= z * f_true, (r, f_true)
                checked += 1
    assert checked >= 3


def test_mdf_figure_and_table_show_the_fitted_law_amplitude(sim):
    """Fig. 9's marker (read back from its artists) is table_min_detectable's number, the
    fitted law's amplitude at the first detectable speed; the run's own line is beside it."""
    from mvtest.report.data import load_reduced
    from mvtest.report.figures import ReportOptions, _unit_scale, fig_min_detectable
    from mvtest.report.tables import table_min_detectable

    root, _, _ = sim
    r = load_reduced(root)
    (row,) = [x for x in _rows(root, "min_detectable") if x["configuration"] == "rigid-mdf"]
    amp, fitted, run_amp = (
        float(row[k]) for k in ("amplitude", "fitted_amplitude", "run_amplitude")
    )
    assert row["method"] == "omega2-fit" and amp == fitted and run_amp != amp
    # the SNR the criterion judged is that amplitude's (CSV repr round trip: 1e-12)
    snr = 20 * math.log10(amp / float(row["noise_amplitude"]))
    assert float(row["snr_db"]) == pytest.approx(snr, rel=1e-12)
    assert float(row["snr_db"]) >= float(row["threshold_db"]) == 10.0
    # T = 4 s, Hann 2048 samples at 1024 Hz: B = 0.75 Hz, T B = 3, 10 dB <-> 5.23 dB
    assert float(row["threshold_welch_db"]) == pytest.approx(10 - 10 * math.log10(3), rel=1e-12)
    assert "5.23 dB in the run's Welch PSD" in row["criterion"]
    st = Store.open(root)
    _, attrs = st.read_result("spectra/mdf-yz-130-r1")
    assert float(attrs["enbw_hz"]) == 0.75  # the B of the criterion is the stored spectra's

    tab = table_min_detectable(r, None).data
    tab = tab[tab["configuration"] == "rigid-mdf"].iloc[0]
    (fig,) = fig_min_detectable(r, None, ReportOptions())
    scale, _ = _unit_scale(row["unit"])
    ax1, ax2 = fig.figure.axes[:2]
    (det,) = [ln for ln in ax1.get_lines() if ln.get_label().startswith("detected:")]
    (mdf,) = [ln for ln in ax2.get_lines() if ln.get_label().startswith("minimum detectable")]
    for ln, x in ((det, float(row["spin_hz"])), (mdf, float(row["speed_rpm"]))):
        (xy,) = ln.get_xydata()
        assert xy[0] == pytest.approx(x, rel=1e-12)
        assert xy[1] / scale == pytest.approx(float(tab["amplitude"]), rel=1e-12)
    assert float(tab["run_amplitude"]) == run_amp
    (thr,) = [ln for ln in ax2.get_lines() if ln.get_label().startswith("threshold: SNR 10 dB")]
    assert thr.get_xydata()[0, 1] / scale == pytest.approx(
        float(row["noise_amplitude"]) * 10**0.5, rel=1e-12
    )
