"""`mvtest pipeline`: ingest → reduce → report in one command, on a small simulated campaign."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from mvtest.cli import app
from mvtest.simulate import simulate_campaign

ROOT = Path(__file__).resolve().parents[1]
MODEL = str(ROOT / "configs" / "paper-wheel.toml")
RUNS = [
    "rigid-yz-1000-r1",
    "rigid-yz-2000-r1",
    "rigid-yz-3000-r1",
    "rigid-xz-1000-r1",
    "rigid-xz-2000-r1",
    "rigid-xz-3000-r1",
    "noise-rigid-yz-r1",
    "standstill-rigid-yz-r1",
]
runner = CliRunner()


@pytest.fixture(scope="module")
def campaign(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("pipe") / "campaign"
    simulate_campaign(
        out, seed=3, preset="small", only=RUNS, rig_config=ROOT / "configs" / "rig-paper.toml"
    )
    return out / "campaign.toml"


def _pipeline(manifest, tmp: Path, *extra: str):
    args = [
        "pipeline",
        str(manifest),
        "--store",
        str(tmp / "store"),
        "--out",
        str(tmp / "rep"),
        "--model",
        MODEL,
        *extra,
    ]
    return runner.invoke(app, args)


def test_three_stages_then_a_rerun_that_changes_nothing(campaign, tmp_path):
    res = _pipeline(campaign, tmp_path, "--json")
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["ingest"]["ingested"] == len(RUNS) and out["ingest"]["failed"] == []
    assert out["reduce"]["runs_reduced"] == len(RUNS)
    assert out["failed"] == []
    html = Path(out["report"]["html"])
    assert html == tmp_path / "rep" / "report.html" and html.stat().st_size > 10_000
    assert (tmp_path / "store" / "reduced" / "harmonics.csv").exists()
    # identify runs by default with --model; this campaign has only rigid-wheel runs, which
    # the (flexible) model does not describe: reported, not a failure
    assert out["identify"]["status"] == "failed" and out["identify"]["out"] is None
    assert "no 1x response of configuration(s) flexible" in out["identify"]["message"]
    again = json.loads(_pipeline(campaign, tmp_path, "--json", "--no-identify").stdout)
    assert again["identify"] == {"status": "skipped", "out": None, "message": "--no-identify"}
    assert again["ingest"]["skipped"] == len(RUNS) and again["ingest"]["ingested"] == 0
    assert again["reduce"]["runs_unchanged"] == len(RUNS) and again["reduce"]["runs_reduced"] == 0


def test_a_bad_run_fails_alone_and_the_report_is_still_written(campaign, tmp_path):
    import shutil

    folder = tmp_path / "c"
    shutil.copytree(campaign.parent, folder)
    noise = folder / "raw" / "noise-rigid-yz-r1.csv"
    lines = noise.read_text().splitlines()
    fields = lines[40].split(",")
    lines[40] = ",".join([fields[0]] + ["nan"] * (len(fields) - 1))  # NaN samples, time kept
    noise.write_text("\n".join(lines) + "\n")
    res = _pipeline(folder / "campaign.toml", tmp_path)
    assert res.exit_code == 1
    assert "ingest: run noise-rigid-yz-r1" in res.output and "NaN" in res.output
    assert (tmp_path / "rep" / "report.html").exists()


def test_a_bad_manifest_is_one_line_and_writes_nothing(tmp_path):
    bad = tmp_path / "campaign.toml"
    bad.write_text("[campaign]\nname = 'x'\n[[runs]]\nid = 'a'\n")
    res = _pipeline(bad, tmp_path)
    assert res.exit_code == 2
    assert res.output.startswith("mvtest: error: ") and len(res.output.strip().splitlines()) == 1
    assert not (tmp_path / "store").exists() and not (tmp_path / "rep").exists()


# --- issue 8 item 5: every reduce and report option reaches the library ----------------------
def _options(name: str) -> set[str]:
    import typer.main

    cmd = typer.main.get_command(app).commands[name]
    return {o for p in cmd.params for o in p.opts if o.startswith("--")}


def test_pipeline_has_every_reduce_and_report_option():
    # reduce --out (the CSV directory) is pipeline's --reduced-dir, as report names it; pipeline's
    # own --out is the report directory, as report's is
    want = (_options("reduce") - {"--out"}) | _options("report")
    assert want - _options("pipeline") == set()


class _Stage:
    def __init__(self, **kw):
        self.__dict__.update(kw)

    def to_dict(self):
        return {}

    def to_json(self):
        return {}


def test_pipeline_cli_passes_every_option_through(monkeypatch, tmp_path):
    import mvtest.ingest
    import mvtest.reduce
    import mvtest.report

    seen: dict[str, dict] = {}

    def fake_ingest(manifest, store, **kw):
        seen["ingest"] = kw
        return _Stage(ingested=[], skipped=[], failed=[])

    def fake_reduce(store, **kw):
        seen["reduce"] = kw
        return _Stage(runs_reduced=0, runs_unchanged=0, failed=[], inertia_note="")

    def fake_report(store, out, **kw):
        seen["report"] = kw
        return _Stage(html=Path(out) / "report.html")

    monkeypatch.setattr(mvtest.ingest, "ingest_campaign", fake_ingest)
    monkeypatch.setattr(mvtest.reduce, "reduce_store", fake_reduce)
    monkeypatch.setattr(mvtest.report, "build_report", fake_report)
    args = [
        "pipeline",
        str(tmp_path / "m.toml"),
        "--store",
        str(tmp_path / "s"),
        "--out",
        str(tmp_path / "rep"),
        "--model",
        MODEL,
        "--replace",
        "--jobs",
        "3",
        "--compare-speed-rpm",
        "1800",
        "--orders",
        "0.5,1,2",
        "--inertia",
        "system",
        "--scheduler",
        "tcp://h:1",
        "--chunk-samples",
        "4096",
        "--detect-snr-db",
        "12",
        "--detect-consecutive",
        "3",
        "--detect-method",
        "per-step",
        "--model-configuration",
        "soft",
        "--band",
        "mid:50:150",
        "--resolution-hz",
        "0.25",
        "--reduced-dir",
        str(tmp_path / "csv"),
        "--formats",
        "png",
        "--thumbnails",
        "fig04_campbell_coupled, fig09_min_detectable",
        "--thumbnails-dir",
        str(tmp_path / "th"),
        "--thumbnail-width",
        "320",
        "--usable-band-hz",
        "380",
        "--detection-floors",
        "floors.toml",
        "--no-interactive",
        "--quiet",
    ]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    assert seen["ingest"]["replace"] is True and seen["ingest"]["jobs"] == 3
    r = seen["reduce"]
    s = r["settings"]
    assert (s.inertia, s.orders, s.detect_method) == ("system", (0.5, 1.0, 2.0), "per-step")
    assert (s.detect_snr_db, s.detect_consecutive, s.resolution_hz) == (12.0, 3, 0.25)
    assert s.compare_speed_rpm == 1800.0 and s.model_configurations == ("soft",)
    assert ("mid", 50.0, 150.0) in s.bands and ("hf", 100.0, 700.0) in s.bands
    assert (r["scheduler"], r["chunk_samples"], r["jobs"]) == ("tcp://h:1", 4096, 3)
    assert str(r["out_dir"]) == str(tmp_path / "csv") and str(r["model_config"]) == MODEL
    p = seen["report"]
    assert str(p["reduced_dir"]) == str(tmp_path / "csv") and str(p["model_config"]) == MODEL
    assert p["compare_speed_rpm"] == 1800.0 and p["formats"] == "png"
    assert p["thumbnails"] == ("fig04_campbell_coupled", "fig09_min_detectable")
    assert str(p["thumbnails_dir"]) == str(tmp_path / "th") and p["thumbnail_width_px"] == 320
    assert p["usable_band_hz"] == 380.0 and p["interactive"] is False
    assert str(p["detection_floors"]) == "floors.toml"
    # and the defaults: inertia auto, resolved per campaign by reduce_store; ingest in this
    # process, reduce with workers on both cores (one on a single core)
    monkeypatch.setattr("os.cpu_count", lambda: 2)
    res = runner.invoke(app, args[:8] + ["--quiet"])
    assert res.exit_code == 0, res.output
    assert seen["reduce"]["settings"].inertia == "auto"
    assert (seen["ingest"]["jobs"], seen["reduce"]["jobs"]) == (1, 2)
    monkeypatch.setattr("os.cpu_count", lambda: 1)
    assert runner.invoke(app, args[:8] + ["--quiet"]).exit_code == 0
    assert (seen["ingest"]["jobs"], seen["reduce"]["jobs"]) == (1, 1)


def test_run_pipeline_gives_reduce_the_comparison_speed_without_settings(monkeypatch, tmp_path):
    import mvtest.ingest
    import mvtest.reduce
    import mvtest.report
    from mvtest.pipeline import run_pipeline

    seen = {}
    monkeypatch.setattr(
        mvtest.ingest, "ingest_campaign", lambda *a, **k: _Stage(ingested=[], failed=[])
    )
    monkeypatch.setattr(
        mvtest.reduce, "reduce_store", lambda *a, **k: seen.update(k) or _Stage(failed=[])
    )
    monkeypatch.setattr(mvtest.report, "build_report", lambda *a, **k: _Stage())
    run_pipeline(tmp_path / "m.toml", tmp_path / "s", tmp_path / "r", compare_speed_rpm=1500.0)
    assert seen["settings"].compare_speed_rpm == 1500.0 and seen["settings"].inertia == "auto"


def test_pipeline_identified_is_drawn_instead_of_identifying(monkeypatch, tmp_path):
    # --identified reaches the report as the identified config, and no identification is made
    import mvtest.pipeline as pl

    seen = {}

    def fake_identify(*a, **k):
        raise AssertionError("identification must not run when --identified is given")

    import mvtest.ingest
    import mvtest.reduce
    import mvtest.report

    def fake_report(*a, **k):
        seen.update(k)
        return _Stage()

    monkeypatch.setattr(pl, "_identify", fake_identify)
    monkeypatch.setattr(mvtest.ingest, "ingest_campaign", lambda *a, **k: _Stage(failed=[]))
    monkeypatch.setattr(mvtest.reduce, "reduce_store", lambda *a, **k: _Stage(failed=[]))
    monkeypatch.setattr(mvtest.report, "build_report", fake_report)
    ident = tmp_path / "ident.toml"
    summary = pl.run_pipeline(
        tmp_path / "campaign.toml",
        tmp_path / "store",
        tmp_path / "rep",
        model_config=tmp_path / "wheel.toml",
        identified_config=ident,
    )
    assert seen["identified_config"] == ident
    assert summary.identify == {"status": "given", "out": str(ident), "message": "--identified"}
