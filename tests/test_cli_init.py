"""`mvtest init DIR`: scan a folder of DAQ files, draft a manifest and run table to edit.

The reference is the simulator: `mvtest simulate` writes raw files (TDMS, UFF, MAT, CSV) and
the manifest that describes them. `init` on the raw folder alone must find the same channels
and, from the file names, the same run kind, system, plane, speed and repeat; once the values
it cannot know (the rig, the calibrations: "TODO") are copied from the simulator's manifest,
the draft ingests with no failure.
"""

from __future__ import annotations

import csv
import json
import shutil
import tomllib
from pathlib import Path

import pytest
from typer.testing import CliRunner

from mvtest.cli import app
from mvtest.errors import ManifestError
from mvtest.ingest import ingest_campaign
from mvtest.init import TODO, draft_campaign, render_manifest, scan_folder
from mvtest.io.manifest import load_manifest
from mvtest.simulate import simulate_campaign

runner = CliRunner()


@pytest.fixture(scope="module")
def simulated(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("sim") / "campaign"
    simulate_campaign(out, seed=3, preset="small")
    return out


@pytest.fixture
def raw_only(simulated: Path, tmp_path: Path) -> Path:
    """A campaign folder that holds only the DAQ files (as a lab has before its manifest)."""
    folder = tmp_path / "new-campaign"
    shutil.copytree(simulated / "raw", folder / "raw")
    return folder


def _truth(simulated: Path, what: str = "meta") -> dict[str, object]:
    """The simulator's run metadata (or run specs), by file (relative to the campaign folder)."""
    runs = load_manifest(simulated / "campaign.toml").runs
    return {s.meta.source: (s.meta if what == "meta" else s) for s in runs}


def test_init_guesses_every_run_of_a_simulated_campaign_from_its_file_names(simulated, raw_only):
    res = runner.invoke(app, ["init", str(raw_only)])
    assert res.exit_code == 0, res.output
    truth = _truth(simulated)
    rows = list(csv.DictReader((raw_only / "runs.csv").open(encoding="utf-8")))
    assert sorted(r["file"] for r in rows) == sorted(truth)  # one run per file, none missed
    for r in rows:
        m = truth[r["file"]]
        if m.kind == "sweep":  # no single speed: its two, from the name
            got = (
                r["kind"],
                r["speed_rpm"],
                float(r["speed_start_rpm"]),
                float(r["speed_end_rpm"]),
            )
            assert got == (m.kind, "", m.speed_start_rpm, m.speed_end_rpm), r["file"]
            r["speed_rpm"] = "0"
        got = (r["kind"], r["system"], r["plane"], float(r["speed_rpm"]), int(r["repeat"]))
        want = (m.kind, m.system, m.plane or "", m.speed_rpm, m.repeat)
        assert got == want, r["file"]
    assert f"{len(rows)} runs drafted" in res.stdout and "TODOs to fill in" in res.stdout
    # the channel listing names each file's channels with their units
    assert "raw/kistler-noise-r1.tdms (tdms, 1024 Hz, " in res.stdout
    assert "Fx12 [pC]" in res.stdout


def test_the_filled_draft_ingests(simulated, raw_only, tmp_path):
    """Fill the TODOs from the simulator's manifest programmatically, then ingest: 0 failed."""
    draft_campaign(raw_only)
    draft = tomllib.loads((raw_only / "campaign.toml").read_text(encoding="utf-8"))
    sim = tomllib.loads((simulated / "campaign.toml").read_text(encoding="utf-8"))
    # an unfilled draft is refused, naming the first TODO
    with pytest.raises(ManifestError, match=r'rig\.kistler\.a_m is still "TODO"'):
        load_manifest(raw_only / "campaign.toml")
    assert set(draft["rig"]) == set(sim["rig"]) == {"seismic", "kistler"}
    draft["rig"] = sim["rig"]
    for system, table in draft["channels"].items():
        assert set(table) == set(sim["channels"][system]), system
        for sensor, entry in table.items():
            want = sim["channels"][system][sensor]
            for key in ("source", "quantity", "axis", "raw_unit"):  # what init found itself
                assert entry.get(key) == want.get(key), (system, sensor, key)
            entry.update({k: v for k, v in want.items() if k not in ("source", "quantity", "axis")})
    (raw_only / "campaign.toml").write_text(render_manifest(draft), encoding="utf-8")
    # runs.csv: the sample rate of CSV files without a time column is a TODO too
    truth = _truth(simulated, "spec")
    rows = list(csv.DictReader((raw_only / "runs.csv").open(encoding="utf-8")))
    todo = [r for r in rows if r["fs_hz"] == TODO]
    assert todo and all(r["file"].endswith(".csv") for r in todo)
    for r in todo:
        r["fs_hz"] = f"{truth[r['file']].fs_hz:g}"
    with (raw_only / "runs.csv").open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    summary = ingest_campaign(raw_only / "campaign.toml", tmp_path / "store")
    assert summary.failed == [] and len(summary.ingested) == len(truth)


def test_init_never_overwrites_a_manifest_without_force(raw_only):
    (raw_only / "campaign.toml").write_text("# mine\n", encoding="utf-8")
    res = runner.invoke(app, ["init", str(raw_only)])
    assert res.exit_code == 2
    assert "campaign.toml exists: mvtest init never overwrites" in res.stderr
    assert "--force" in res.stderr
    assert (raw_only / "campaign.toml").read_text(encoding="utf-8") == "# mine\n"
    with pytest.raises(ManifestError, match=r"runs\.csv exists"):
        (raw_only / "campaign.toml").unlink()
        (raw_only / "runs.csv").write_text("id\n", encoding="utf-8")
        draft_campaign(raw_only)
    res = runner.invoke(app, ["init", str(raw_only), "--force", "-q"])
    assert res.exit_code == 0 and res.stdout == ""
    assert "[channels.seismic]" in (raw_only / "campaign.toml").read_text(encoding="utf-8")


def test_init_json_lists_files_channels_and_runs(raw_only):
    res = runner.invoke(app, ["init", str(raw_only), "--json", "--name", "wheel-7"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert list(out) == ["folder", "manifest", "run_table", "files", "runs", "channels", "todo"]
    assert len(out["files"]) == len(out["runs"]) == len(scan_folder(raw_only))
    f = next(x for x in out["files"] if x["path"] == "raw/kistler-noise-r1.tdms")
    assert f["format"] == "tdms" and f["fs_hz"] == 1024.0 and f["error"] == ""
    assert {c["name"] for c in f["channels"]} >= {"Fx12", "Fz4"}
    assert all(c["unit"] == "pC" and c["n_samples"] > 0 for c in f["channels"])
    assert "[rig.seismic] Ms_kg" in out["todo"]
    assert tomllib.loads((raw_only / "campaign.toml").read_text())["campaign"]["name"] == "wheel-7"


def test_an_unreadable_file_is_listed_and_an_empty_folder_refused(tmp_path):
    (tmp_path / "broken.tdms").write_bytes(b"not a tdms file at all")
    files = scan_folder(tmp_path)
    assert [f.path for f in files] == ["broken.tdms"] and files[0].error
    with pytest.raises(ManifestError, match=r"no readable DAQ file .*1 unreadable"):
        draft_campaign(tmp_path)
    with pytest.raises(ManifestError, match=r"not a directory"):
        scan_folder(tmp_path / "nowhere")


@pytest.mark.parametrize(
    ("name", "channels", "want"),
    [
        ("flex-xz-1500rpm-r2.tdms", ["a1", "a2"], ("spin", "seismic", 1500.0, "xz", 2, "flex")),
        ("run_yz_2400.5_rpm.csv", ["acc1", "ACC_2"], ("spin", "seismic", 2400.5, "yz", 1)),
        ("noise_kistler.mat", ["Fx12", "fy14"], ("noise", "kistler", 0.0, "", 1, "default")),
        ("mystery.uff", ["ch1"], (TODO, TODO, TODO, TODO, 1, "mystery")),
        (
            "mount2-yz-standstill-rep3.csv",
            ["a1"],
            ("standstill", "seismic", 0.0, "yz", 3, "mount2"),
        ),
    ],
)
def test_the_file_name_and_channel_guesses(name, channels, want):
    from mvtest.init import ChannelInfo, FileInfo, _guess_run

    info = FileInfo(name, "x", 1000.0, 1.0, tuple(ChannelInfo(c, "V", 10) for c in channels))
    r = _guess_run(info)
    got = (r["kind"], r["system"], r["speed_rpm"], r["plane"], r["repeat"], r["configuration"])
    assert got[: len(want)] == want
