"""The report folder is replaced as a whole (issue 10): built in a staging folder beside OUT,
swapped into place; paths name the final folder; leftovers of killed reports are cleaned; a
folder holding a user's other files is refused, never deleted.
(kill -9 and full disk: tests/test_kill_reduce_report.py, tests/test_env_disk.py.)"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from mvtest.errors import ReportError
from mvtest.report import build_report
from mvtest.report import staging as stg

sys.path.insert(0, str(Path(__file__).parent))
import test_report_fixture as fx  # noqa: E402

FIG = "fig12_amplitude_flexible"


@pytest.fixture(scope="module")
def store(tmp_path_factory) -> Path:
    return fx.make_store(tmp_path_factory.mktemp("stg") / "store", kinds="spin-flexible").store


def _dead_pid() -> int:
    """The pid of a process that has ended (and been reaped)."""
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def _files(out: Path) -> dict[str, bytes]:
    return {p.relative_to(out).as_posix(): p.read_bytes() for p in out.rglob("*") if p.is_file()}


def _leftovers(parent: Path) -> list[str]:
    return sorted(p.name for p in parent.iterdir() if ".staging-" in p.name or ".old-" in p.name)


def test_paths_name_the_final_folder_and_nothing_is_left_beside_it(store, tmp_path):
    out = tmp_path / "rep"
    rep = build_report(store, out, formats="png,svg", thumbnails=(FIG,), jobs=1)
    d = rep.to_dict()
    text = json.dumps(d)
    assert ".staging-" not in text and ".old-" not in text
    assert Path(d["html"]) == out / "report.html" and Path(d["pdf"]).parent == out
    assert Path(d["document_pdf"]) == out / "report.pdf"
    assert rep.out_dir == out
    listed = [Path(p) for item in d["figures"] + d["tables"] for p in item["files"]]
    assert listed and all(p.is_file() and p.is_relative_to(out) for p in listed)
    assert [Path(p) for p in d["thumbnails"]] == [out / "thumbnails" / f"{FIG}.png"]
    assert all(Path(p).is_file() for p in d["thumbnails"])
    html = (out / "report.html").read_text(encoding="utf-8")
    assert ".staging-" not in html and str(tmp_path) not in html.split("Provenance")[0]
    assert 'href="figures/' in html  # the SVG and CSV links are relative: valid after the swap
    assert ".staging-" not in (out / "summary.json").read_text(encoding="utf-8")
    assert _leftovers(tmp_path) == []


def test_a_second_report_replaces_the_first_whole(store, tmp_path):
    out = tmp_path / "rep"
    build_report(store, out, formats="png,svg", jobs=1)
    assert (out / "figures" / "fig12_amplitude_flexible.svg").is_file()
    build_report(store, out, formats="png", jobs=1)
    # the folder is the new report exactly: no SVG of the previous one lingers beside it
    assert not list((out / "figures").glob("*.svg"))
    assert _leftovers(tmp_path) == []


def test_the_two_rename_scheme_where_the_os_cannot_exchange(store, tmp_path, monkeypatch):
    out = tmp_path / "rep"
    build_report(store, out, formats="png,svg", jobs=1)
    monkeypatch.setattr(stg, "_exchange", lambda a, b: False)
    build_report(store, out, formats="png", jobs=1)
    assert (out / "report.html").is_file() and not list((out / "figures").glob("*.svg"))
    assert _leftovers(tmp_path) == []


def test_exchange_swaps_two_folders_atomically(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    (a / "x").write_text("a")
    (b / "x").write_text("b")
    if not stg._exchange(a, b):
        pytest.skip("this file system has no renameat2(RENAME_EXCHANGE)")
    assert (a / "x").read_text() == "b" and (b / "x").read_text() == "a"


def test_a_killed_reports_leftovers_are_cleaned_and_a_report_set_aside_is_put_back(store, tmp_path):
    out = tmp_path / "rep"
    build_report(store, out, formats="png", jobs=1)
    before = _files(out)
    dead = _dead_pid()
    # a kill between the two renames of the fallback: OUT gone, the previous report aside
    aside = tmp_path / f".rep.old-{dead}-0a1b2c3d"
    out.rename(aside)
    half = tmp_path / f".rep.staging-{dead}-deadbeef"
    (half / "figures").mkdir(parents=True)
    (half / "figures" / "torn.png").write_bytes(b"\x89PNG")
    other = tmp_path / f".other.staging-{dead}-00ff"  # another OUT's: not ours to judge
    other.mkdir()
    live = tmp_path / f".rep.staging-{__import__('os').getpid()}-feedf00d"  # a live writer's
    live.mkdir()
    done = stg.clean_stale_staging(out)
    assert sorted(done) == sorted([aside, half])
    assert _files(out) == before  # put back as it was
    assert not half.exists() and other.exists() and live.exists()
    live.rmdir()
    build_report(store, out, formats="png", jobs=1)
    assert _leftovers(tmp_path) == [".other.staging-" + other.name.split(".staging-")[1]]


def test_a_folder_with_other_files_is_refused_and_left_alone(store, tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("my notes")
    (out / "figures").mkdir()
    with pytest.raises(ReportError, match=r"holds files a report does not write \('notes.txt'\)"):
        build_report(store, out, formats="png", jobs=1)
    assert _files(out) == {"notes.txt": b"my notes"}
    assert _leftovers(tmp_path) == []


def test_a_previous_report_with_a_stale_temp_file_is_replaced(store, tmp_path):
    out = tmp_path / "rep"
    build_report(store, out, formats="png", jobs=1)
    (out / f".report.html.tmp-{_dead_pid()}-0badf00d").write_text("torn")
    build_report(store, out, formats="png", jobs=1)
    assert not [p for p in out.iterdir() if ".tmp-" in p.name]


def test_a_store_as_the_output_is_refused(store, tmp_path):
    with pytest.raises(ReportError, match=r"holds files a report does not write"):
        build_report(store, store, formats="png", jobs=1)


def test_the_current_directory_as_the_output_is_refused(store, tmp_path, monkeypatch):
    out = tmp_path / "here"
    out.mkdir()
    monkeypatch.chdir(out)
    with pytest.raises(ReportError, match=r"is the current directory or contains it"):
        build_report(store, Path("."), formats="png", jobs=1)
    with pytest.raises(ReportError, match=r"is the current directory or contains it"):
        build_report(store, tmp_path, formats="png", jobs=1)


def test_a_root_cannot_be_the_output():
    with pytest.raises(ReportError, match=r"is a file system root"):
        stg.final_folder("/")


def test_thumbnails_dir_inside_and_outside_the_report(store, tmp_path):
    out = tmp_path / "rep"
    rep = build_report(store, out, thumbnails=(FIG,), thumbnails_dir=out / "thumbs", jobs=1)
    assert rep.thumbnails == [out / "thumbs" / f"{FIG}.png"]
    assert rep.thumbnails[0].is_file()
    # the next report may replace a folder holding that thumbnails folder
    build_report(store, out, thumbnails=(FIG,), thumbnails_dir=out / "thumbs")
    readme = tmp_path / "readme-img"
    rep = build_report(store, out, thumbnails=(FIG,), thumbnails_dir=readme)
    assert rep.thumbnails == [readme / f"{FIG}.png"] and rep.thumbnails[0].is_file()
    with pytest.raises(ReportError, match=r"--thumbnails-dir .* is the report folder itself"):
        build_report(store, out, thumbnails=(FIG,), thumbnails_dir=out)


def test_a_failed_report_leaves_the_previous_one_and_no_staging(store, tmp_path, monkeypatch):
    out = tmp_path / "rep"
    build_report(store, out, formats="png", jobs=1)
    before = _files(out)
    import mvtest.report.build as b

    def boom(*a, **k):
        raise OSError(28, "No space left on device", str(a[0]))

    monkeypatch.setattr(b, "write_thumbnails", boom)
    monkeypatch.setattr("mvtest.report.rasterpdf.write_raster_pdf", boom)
    from mvtest.errors import EnvironmentFailure

    with pytest.raises(EnvironmentFailure, match=r"rep/report_figures.pdf: No space left"):
        build_report(store, out, formats="png", jobs=1)
    assert _files(out) == before
    assert _leftovers(tmp_path) == []


def test_pipeline_refuses_such_a_folder_before_ingesting(tmp_path):
    from mvtest.pipeline import run_pipeline

    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("my notes")
    manifest = Path(__file__).resolve().parents[1] / "sample_data" / "campaign.toml"
    with pytest.raises(ReportError, match=r"holds files a report does not write"):
        run_pipeline(manifest, tmp_path / "store", out)
    assert not (tmp_path / "store").exists()  # nothing ingested
    assert _files(out) == {"notes.txt": b"my notes"}
