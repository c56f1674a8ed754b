"""`mvtest model fit --from-store`: the wheel identified from the shipped sample campaign.

The sample campaign (sample_data/, `mvtest simulate --seed 1 --preset small`) is simulated from
configs/paper-wheel-cables.toml: the flexible wheel on the seismic mass (coupled model,
tacho-phased 1× loads) and on the Kistler table (grounded model, amplitude only). The fit
starts from configs/paper-wheel.toml — isotropic, 5 % damping, whose 1× peak is 2–3× the
measured one — and must find the simulator's wheel (truth.json).
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from mvtest.cli import app
from mvtest.errors import ConfigError, StoreError
from mvtest.identify import identify_from_store, measured_from_reduced
from mvtest.model import imbalance_response, load_wheel_config

ROOT = Path(__file__).resolve().parents[1]
A_PRIORI = ROOT / "configs" / "paper-wheel.toml"
runner = CliRunner()


@pytest.fixture(scope="module")
def sample(tmp_path_factory):
    """sample_data ingested and reduced once (loads with the seismic body's inertia)."""
    from mvtest.ingest import ingest_campaign
    from mvtest.reduce import ReduceSettings, reduce_store

    base = tmp_path_factory.mktemp("ident")
    assert not ingest_campaign(ROOT / "sample_data" / "campaign.toml", base / "store").failed
    reduce_store(base / "store", settings=ReduceSettings(inertia="body"), jobs=2)
    truth = json.loads((ROOT / "sample_data" / "truth.json").read_text())
    return base / "store", truth


@pytest.fixture(scope="module")
def identified(sample, tmp_path_factory):
    store, _ = sample
    out = tmp_path_factory.mktemp("ident-out") / "identified.toml"
    return identify_from_store(store, A_PRIORI, out=out)


def _truth_wheel(truth):
    return truth["models"]["kistler"]["flexible"]["wheel"]


def _zeta(c, k, m):
    return c / (2.0 * math.sqrt(k * m))


def test_identified_stiffness_and_damping_meet_the_targets(sample, identified):
    _, truth = sample
    w = _truth_wheel(truth)
    fit = identified.fit
    assert fit.success and not fit.unidentifiable
    for k in ("kt_x", "kt_y"):  # target: within 1 % of the simulator's
        assert fit.fitted[k] == pytest.approx(w[k], rel=0.01), k
        # ... and the stated 1σ is honest about it (a 4σ miss would be a wrong σ)
        assert abs(fit.fitted[k] - w[k]) < 4 * fit.sigma[k], k
    d = fit.derived()
    for ax in ("x", "y"):  # target: damping ratios within 10 %
        want_t = _zeta(w[f"ct_{ax}"], w[f"kt_{ax}"], w["Mw"])
        want_r = _zeta(w[f"cr_{ax}"], w[f"kr_{ax}"], w["Ir"])
        assert d[f"zeta_t_{ax}"][0] == pytest.approx(want_t, rel=0.10)
        assert d[f"zeta_r_{ax}"][0] == pytest.approx(want_r, rel=0.10)
    # the imbalance, static and dynamic (kg m, kg m^2): within 2 %
    assert d["static_unbalance_kg_m"][0] == pytest.approx(w["ms"] * w["rs"], rel=0.02)
    assert d["dynamic_unbalance_kg_m2"][0] == pytest.approx(
        2 * w["md"] * w["rd"] * w["h"], rel=0.02
    )


def _test_curve(store):
    """(system, quantity, spin speed rpm, amplitude) of the 1× force of the flexible wheel."""
    with (store / "reduced" / "harmonics.csv").open(newline="") as fh:
        rows = [
            r
            for r in csv.DictReader(fh)
            if r["configuration"] == "flexible"
            and r["order"] == "1.0"
            and r["kind"] == "spin"
            and r["quantity"] in ("Fx", "Fy")
        ]
    return [
        (
            "coupled" if r["system"] == "seismic" else "grounded",
            r["quantity"],
            float(r["spin_hz"]) * 60,
            float(r["amplitude"]),
        )
        for r in rows
        if (r["system"] == "kistler" or r["plane"] == ("xz" if r["quantity"] == "Fx" else "yz"))
    ]


def _worst_1x_error(p, curve) -> float:
    worst = 0.0
    for system, q, rpm, amp in curve:
        if rpm < 1000.0:
            continue
        f = imbalance_response(p, [rpm], system).interface_force[0, "xy".index(q[1].lower())]
        worst = max(worst, abs(abs(f) / amp - 1.0))
    return worst


def test_identified_1x_curve_is_within_5_percent_of_the_test(sample, identified):
    store, _ = sample
    curve = _test_curve(store)
    assert len(curve) >= 50  # both planes on the seismic mass and on the Kistler table
    assert _worst_1x_error(identified.identified, curve) < 0.05
    # the a-priori model (5 % damping) is far off at resonance: the check can fail
    assert _worst_1x_error(load_wheel_config(A_PRIORI), curve) > 0.5


def test_identified_config_reads_back_and_says_what_it_is(identified):
    text = identified.out.read_text()
    assert "identified by" in text and "all free parameters identified" in text
    assert "# identified +- " in text and "Mw = 1.0  # a priori" in text
    back = load_wheel_config(identified.out)
    assert back.kt_x == pytest.approx(identified.fit.fitted["kt_x"], rel=1e-15)
    assert back.name == "paper-wheel (identified)"


def test_system_inertia_loads_are_left_out_with_a_note(sample, tmp_path):
    """Whole-system Eq. 28 loads are not the interface load: skipped by default, and fitting
    them anyway visibly misfits (imbalance ~15 % high, rocking damping ~20 % low)."""
    from mvtest.reduce import ReduceSettings, reduce_store

    store, truth = sample
    reduce_store(store, settings=ReduceSettings(inertia="system"), out_dir=tmp_path / "sys")
    res = identify_from_store(tmp_path / "sys", A_PRIORI)
    assert res.counts["skipped_system_inertia"] > 40 and "--inertia body" in res.notes[0]
    w = _truth_wheel(truth)
    assert res.fit.fitted["kt_x"] == pytest.approx(w["kt_x"], rel=0.01)  # Kistler alone
    used = identify_from_store(tmp_path / "sys", A_PRIORI, system_inertia="use")
    assert used.fit.fitted["ms"] / w["ms"] - 1 > 0.08
    assert max(g["scale"] for g in used.fit.groups.values()) > 5  # residuals say: misfit


def test_model_fit_from_store_command(sample, tmp_path):
    store, _ = sample
    out = tmp_path / "new.toml"
    res = runner.invoke(
        app, ["model", "fit", str(A_PRIORI), "--from-store", str(store), "--out", str(out)]
    )
    assert res.exit_code == 0, res.output
    assert "kt_x = " in res.stdout and "+- " in res.stdout and "rank 11 of 11" in res.stdout
    js = runner.invoke(
        app,
        ["model", "fit", str(A_PRIORI), "--from-store", str(store), "--out", str(out), "--json"],
    )
    d = json.loads(js.stdout)
    assert d["out"] == str(out) and d["counts"]["response_phased"] > 0
    assert set(d["sigma"]) == set(d["free"]) and d["identifiable"] is True
    assert out.read_text() == (tmp_path / "new.toml").read_text()
    # same input, same bytes
    first = out.read_bytes()
    runner.invoke(
        app, ["model", "fit", str(A_PRIORI), "--from-store", str(store), "--out", str(out)]
    )
    assert out.read_bytes() == first


def test_from_store_errors(sample, tmp_path):
    store, _ = sample
    cases = [
        (["--out", str(tmp_path / "o.toml")], "give exactly one of --measured M.toml or"),
        (
            ["--from-store", str(tmp_path / "nope"), "--out", str(tmp_path / "o.toml")],
            "store does not exist",
        ),
        (
            ["--from-store", str(tmp_path), "--out", str(tmp_path / "o.toml")],
            "no reduced results",
        ),
        (
            ["--from-store", str(store), "--out", str(tmp_path / "o.toml"), "--configuration", "x"],
            "no 1x response of configuration",
        ),
    ]
    for extra, match in cases:
        res = runner.invoke(app, ["model", "fit", str(A_PRIORI), *extra])
        assert res.exit_code == 2 and match in res.output, res.output
    m = tmp_path / "m.toml"
    m.write_text("[grounded]\nstandstill_axial_hz = 46\n")
    res = runner.invoke(app, ["model", "fit", str(A_PRIORI), "--measured", str(m), "--out", "o"])
    assert res.exit_code == 2 and "--measured needs --free" in res.output
    with pytest.raises(StoreError, match="no reduced results"):
        measured_from_reduced(tmp_path, load_wheel_config(A_PRIORI))
    with pytest.raises(ConfigError, match="system_inertia must be 'skip' or 'use'"):
        measured_from_reduced(store, load_wheel_config(A_PRIORI), system_inertia="maybe")
    p = load_wheel_config(A_PRIORI)
    with pytest.raises(ConfigError, match="rs must be > 0 to identify the static imbalance"):
        identify_from_store(store, p.with_(ms=0.0, rs=0.0))
    with pytest.raises(ConfigError, match="rd and h must be > 0 to identify the dynamic"):
        identify_from_store(store, p.with_(md=0.0, h=0.0))
    # a wheel without damping or imbalance still starts (5 % damping, imbalance from data)
    bare = p.with_(ct=0.0, cr=0.0, ms=0.0, md=0.0)
    assert np.isfinite(identify_from_store(store, bare).fit.fitted["ct_x"])


def test_report_overlays_the_identified_model(sample, identified):
    """Figs. 4 and 12 carry the identified curves beside the a-priori ones; Tables 1-2 get
    the identified model's columns (per-axis damped 1× peaks: the simulator's truth)."""
    from mvtest.report.data import load_reduced
    from mvtest.report.figures import ReportOptions, fig_amplitude, fig_campbell
    from mvtest.report.modelctx import ModelContext
    from mvtest.report.tables import table_critical, table_standstill

    store, truth = sample
    red = load_reduced(store)
    ctx = ModelContext.load(A_PRIORI).with_identified(identified.out)
    amp = {f.id: f for f in fig_amplitude(red, ctx, ReportOptions())}["fig12_amplitude_flexible"]
    ident = amp.data[amp.data["source"] == "identified"]
    assert set(ident["system"]) == {"seismic", "kistler"} and "identified from this" in amp.caption
    # the drawn curve is the identified model's response
    g = ident[(ident["system"] == "kistler") & (ident["quantity"] == "Fx")]
    want = np.abs(
        imbalance_response(
            identified.identified, g["speed_rpm"].to_numpy(), "grounded"
        ).interface_force[:, 0]
    )
    np.testing.assert_allclose(g["amplitude"].to_numpy(), want, rtol=1e-12)
    camp = fig_campbell(red, ctx, ReportOptions())
    assert all((f.data["source"] == "identified").any() for f in camp)
    t2 = table_critical(red, ctx).data
    # the model columns right after Table 2's test columns (the sweep's source columns,
    # issue 12, are appended after them)
    cols = list(t2.columns)
    at = cols.index("test_method") + 1
    assert cols[at : at + 2] == ["model_damped_rpm", "identified_rpm"]
    assert cols[at + 2 :] == ["source", "test_run_id", "test_uncompensated_rpm"]
    for _, row in t2.iterrows():
        plane = "xz" if row["axis"] == "x" else "yz"
        label = "seismic" if row["system"] == "coupled" else "kistler"
        want = truth["models"][label]["flexible"]["critical_speed_rpm"][plane]
        # truth: 10 rpm grid + parabola; identified within 0.2 % of it
        assert row["identified_rpm"] == pytest.approx(want, rel=2e-3)
    t1 = table_standstill(red, ctx).data
    assert list(t1.columns)[-1] == "identified_hz" and t1["identified_hz"].notna().all()
    # without an identified model the tables keep their columns
    plain = ModelContext.load(A_PRIORI)
    assert "identified_rpm" not in table_critical(red, plain).data.columns


def test_pipeline_identify_step(sample, tmp_path):
    """The step itself (the pipeline command runs it after reduce): writes the config into
    the store, records it for --json; --no-identify removes a stale one; a failure is kept."""
    from mvtest.pipeline import _identify

    store, _ = sample
    seen = []
    FLEX = ("flexible",)
    entry, out = _identify(store, None, A_PRIORI, True, FLEX, lambda s, d: seen.append(s))
    assert entry["status"] == "ok" and out == store / "reduced" / "identified-wheel.toml"
    assert out.is_file() and entry["out"] == str(out) and "kt_x" in entry["sigma"]
    assert seen == ["identify"]
    json.dumps(entry)  # JSON-able as it stands
    skipped, none = _identify(store, None, A_PRIORI, False, FLEX, lambda s, d: None)
    assert skipped["status"] == "skipped" and none is None and not out.exists()
    bad, none = _identify(tmp_path, None, A_PRIORI, True, FLEX, lambda s, d: None)
    assert bad["status"] == "failed" and "no reduced results" in bad["message"]


def test_identification_waits_for_no_reduce_it_reads_under_the_shared_results_lock(sample):
    """A reduce rewriting reduced/ (exclusive results lock) keeps identify out (exit 3 class),
    and while identify reads, no reduce can start (its shared lock is held)."""
    from mvtest.errors import StoreLockedError
    from mvtest.io.store import Store

    store, _ = sample
    p = load_wheel_config(A_PRIORI)
    with Store.open(store, results="exclusive"):
        with pytest.raises(StoreLockedError, match=r"reduced results .* \(pid \d+, a reduce\)"):
            measured_from_reduced(store, p)
    got = measured_from_reduced(store, p)  # free again: it reads
    assert got.counts["response"] > 0
    from mvtest.io.store import reading_results

    with reading_results(store):
        with pytest.raises(StoreLockedError, match=r"reading them \(a report\)"):
            Store.open(store, results="exclusive")
    # a bare reduced/ folder (no store around it) is still readable without a lock
    assert measured_from_reduced(store / "reduced", p).counts == got.counts
