"""Ingest orchestration and the `mvtest ingest` / `mvtest ls` commands.

Campaigns are generated per test by tests/_campaign_factory.py (CSV + manifest in tmp_path).
The crash and concurrency tests run the real console script in subprocesses.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from _campaign_factory import make_campaign, run_block, write_csv
from mvtest.cli import app
from mvtest.errors import ManifestError, StoreError, StoreLockedError
from mvtest.ingest import ingest_campaign, list_runs
from mvtest.io.store import Store
from mvtest.units import STANDARD_GRAVITY

MVTEST = str(Path(sys.executable).with_name("mvtest"))
SIGNS = np.array([1.0, -1.0, 1.0, 1.0])  # a2 is mounted reversed in the factory's channel map


def runs_snapshot(store: Path) -> dict[str, tuple[int, str]]:
    """Every file under runs/ → (mtime_ns, sha256): 'untouched' means equal snapshots."""
    return {
        p.name: (p.stat().st_mtime_ns, hashlib.sha256(p.read_bytes()).hexdigest())
        for p in sorted((store / "runs").iterdir())
    }


def expected_si(csv: Path) -> np.ndarray:
    """Independent calibration of a factory CSV: volts at 1000 mV/g → m/s², with a2's sign."""
    raw = np.loadtxt(csv, delimiter=",", skiprows=1)
    return (raw[:, 1:] * STANDARD_GRAVITY).T * SIGNS[:, None]


def comparable(info: dict) -> dict:
    """run_info without what legitimately differs between two ingests (time, store path)."""
    out = dict(info)
    out["provenance"] = {k: v for k, v in info["provenance"].items() if k != "ingested_at"}
    return out


@pytest.fixture()
def campaign(tmp_path: Path) -> Path:
    return make_campaign(tmp_path / "camp", 3)


# -- the library ---------------------------------------------------------------------------------
def test_ingest_stores_calibrated_runs_with_provenance(campaign: Path, tmp_path: Path):
    events = []
    summary = ingest_campaign(campaign, tmp_path / "store", progress=lambda *a: events.append(a))
    assert summary.ingested == ["run-00", "run-01", "run-02"]
    assert summary.skipped == [] and summary.failed == [] and summary.ok
    assert summary.store == (tmp_path / "store").absolute()
    assert [e for e in events if e[3] != "reading"] == [
        (1, 3, "run-00", "ingested"),
        (2, 3, "run-01", "ingested"),
        (3, 3, "run-02", "ingested"),
    ]
    assert [e[2] for e in events if e[3] == "reading"] == ["run-00", "run-01", "run-02"]
    with Store.open(tmp_path / "store") as s:
        for rid in s.run_ids():
            src = campaign.parent / "raw" / f"{rid}.csv"
            run = s.read_run(rid)
            # A few ulps: the unit algebra multiplies by at most three factors.
            np.testing.assert_allclose(run.data, expected_si(src), rtol=1e-12, atol=0)
            assert run.fs_hz == 2048.0
            prov = run.provenance
            assert prov["source_sha256"] == hashlib.sha256(src.read_bytes()).hexdigest()
            assert prov["manifest_sha256"] == hashlib.sha256(campaign.read_bytes()).hexdigest()
            assert Path(prov["source_path"]) == src.resolve()
            assert Path(prov["manifest_path"]) == campaign.resolve()
            assert prov["reader"] == "csv"
            assert prov["ingested_at"].endswith("+00:00")
        camp = s.campaign()
    assert camp["name"] == "gen" and camp["manifest_sha256"] == prov["manifest_sha256"]
    assert camp["rig"]["seismic"]["Ms_kg"] == 31.2 and camp["rig"]["seismic"]["d3_m"] == 0.15


def test_serial_ingest_writes_in_one_thread_and_reports_a_run_only_once_committed(
    campaign: Path, tmp_path: Path, monkeypatch
):
    # jobs=1 overlaps the write of run k with reading run k+1: the writes run in the writer
    # thread, one at a time, and "ingested" is reported only when the run's final file exists
    # (a crash after the report cannot lose it) and no temp file of it is left. (A later run
    # may be staged by then: its batch's sync pass runs on the writer while the next is read.)
    store = tmp_path / "store"
    writes: list[str] = []
    in_flight = [0, 0]  # now, max
    real_write = Store.write_run

    def write_run(self, run, **kw):
        writes.append(threading.current_thread().name)
        in_flight[0] += 1
        in_flight[1] = max(in_flight)
        try:
            return real_write(self, run, **kw)
        finally:
            in_flight[0] -= 1

    monkeypatch.setattr(Store, "write_run", write_run)
    seen = []

    def progress(done, total, rid, status):
        if status == "ingested":
            names = [p.name for p in (store / "runs").iterdir()]
            seen.append((rid, f"{rid}.h5" in names, any(f".{rid}.h5.tmp-" in n for n in names)))

    summary = ingest_campaign(campaign, store, progress=progress)
    ids = ["run-00", "run-01", "run-02"]
    assert summary.ingested == ids
    assert seen == [(rid, True, False) for rid in ids]
    assert not [p for p in (store / "runs").iterdir() if ".tmp-" in p.name]
    assert len(writes) == 3 and all(w.startswith("mvtest-write") for w in writes)
    assert in_flight[1] == 1


def test_serial_ingest_commits_full_batches_on_the_writer_and_reports_them_in_order(
    campaign: Path, tmp_path: Path, monkeypatch
):
    # Batches of 1, 2, ...: run-00's batch is committed on the writer thread (the reading goes
    # on meanwhile), the last one by ingest_campaign itself; every run is reported once, in
    # the manifest's order, only after the commit that holds it has returned.
    store = tmp_path / "store"
    commits: list[tuple[str, list[str]]] = []
    committed: set[str] = set()
    real_commit = Store.commit_staged

    def commit_staged(self):
        ids = real_commit(self)
        commits.append((threading.current_thread().name, ids))
        committed.update(ids)
        return ids

    monkeypatch.setattr(Store, "commit_staged", commit_staged)
    reported: list[tuple[str, bool]] = []

    def progress(done, total, rid, status):
        if status == "ingested":
            reported.append((rid, rid in committed))

    summary = ingest_campaign(campaign, store, progress=progress)
    ids = ["run-00", "run-01", "run-02"]
    assert summary.ingested == ids
    assert reported == [(rid, True) for rid in ids]
    assert [c[1] for c in commits] == [["run-00"], ["run-01", "run-02"]]
    assert commits[0][0].startswith("mvtest-write")


def test_a_commit_failing_on_the_writer_ends_the_ingest_and_reports_none_of_its_runs(
    campaign: Path, tmp_path: Path, monkeypatch
):
    # The first batch's sync pass fails on the writer thread (an OSError, not a StoreError:
    # the disk): the ingest raises it, no run is reported, no temp file is left.
    store = tmp_path / "store"
    real_commit = Store.commit_staged

    def commit_staged(self):
        if threading.current_thread().name.startswith("mvtest-write"):
            for tmp, _final, _summary in self._staged:
                tmp.unlink()  # as the real one cleans up when its sync fails
            self._staged = []
            raise OSError(28, "No space left on device (test)")
        return real_commit(self)

    monkeypatch.setattr(Store, "commit_staged", commit_staged)
    reported: list[str] = []
    with pytest.raises(OSError, match="No space left on device"):
        ingest_campaign(campaign, store, progress=lambda d, t, rid, st: reported.append(st))
    assert "ingested" not in reported
    assert not [p for p in (store / "runs").iterdir() if ".tmp-" in p.name]
    with Store.open(store) as s:
        assert s.run_ids() == []


def test_reingesting_an_unchanged_campaign_skips_everything_and_touches_nothing(
    campaign: Path, tmp_path: Path
):
    store = tmp_path / "store"
    ingest_campaign(campaign, store)
    before = runs_snapshot(store)
    camp_before = (store / "campaign.json").stat().st_mtime_ns
    summary = ingest_campaign(campaign, store)
    assert summary.ingested == [] and summary.skipped == ["run-00", "run-01", "run-02"]
    assert runs_snapshot(store) == before
    assert (store / "campaign.json").stat().st_mtime_ns == camp_before


def test_changed_source_fails_that_run_unless_replace(campaign: Path, tmp_path: Path):
    store = tmp_path / "store"
    ingest_campaign(campaign, store)
    src = campaign.parent / "raw" / "run-01.csv"
    old_sha = hashlib.sha256(src.read_bytes()).hexdigest()
    write_csv(src, n=4096, speed_rpm=720.0, seed=99)
    new_sha = hashlib.sha256(src.read_bytes()).hexdigest()
    before = runs_snapshot(store)
    summary = ingest_campaign(campaign, store)
    assert summary.skipped == ["run-00", "run-02"] and summary.ingested == []
    ((rid, msg),) = summary.failed
    assert rid == "run-01"
    assert msg == (
        f"run run-01 in manifest.toml: source raw/run-01.csv changed since it was "
        f"ingested (stored sha256 {old_sha[:12]}, now {new_sha[:12]}); use --replace "
        "to overwrite it"
    )
    assert runs_snapshot(store) == before
    summary = ingest_campaign(campaign, store, replace=True)
    assert summary.ingested == ["run-01"] and summary.failed == []
    with Store.open(store) as s:
        np.testing.assert_allclose(s.read_run("run-01").data, expected_si(src), rtol=1e-12)


def test_changed_manifest_entry_fails_that_run_unless_replace(campaign: Path, tmp_path: Path):
    store = tmp_path / "store"
    ingest_campaign(campaign, store)
    text = campaign.read_text()
    campaign.write_text(text.replace("speed_rpm = 840", "speed_rpm = 850"))
    summary = ingest_campaign(campaign, store)
    ((rid, msg),) = summary.failed
    assert rid == "run-02" and "already stored with different metadata" in msg
    assert "use --replace" in msg
    summary = ingest_campaign(campaign, store, replace=True)
    assert summary.ingested == ["run-02"]
    assert list_runs(store)[2]["speed_rpm"] == 850.0


def test_an_entry_change_that_builds_the_same_run_is_read_once_then_skipped(
    campaign: Path, tmp_path: Path
):
    # min_resolution_hz is part of every run's entry hash, but 0.5 Hz (needs 2 s; the records
    # are 4096 / 2048 Hz = 2 s) changes nothing stored: the runs are re-read once, found
    # identical, and their new entry is remembered so that the next ingest does not read them.
    store = tmp_path / "store"
    ingest_campaign(campaign, store)
    before = runs_snapshot(store)
    campaign.write_text(
        campaign.read_text().replace(
            'description = "generated for tests"',
            'description = "generated for tests"\nmin_resolution_hz = 0.5',
        )
    )
    ids = ["run-00", "run-01", "run-02"]
    for expect_reads in (ids, []):
        events: list[tuple] = []
        summary = ingest_campaign(campaign, store, progress=lambda *a, ev=events: ev.append(a))
        assert summary.skipped == ids and summary.ingested == [] and summary.failed == []
        assert [e[2] for e in events if e[3] == "reading"] == expect_reads
        assert runs_snapshot(store) == before
    # a real change of the entry afterwards is still caught
    campaign.write_text(campaign.read_text().replace("speed_rpm = 840", "speed_rpm = 850"))
    summary = ingest_campaign(campaign, store)
    assert [r for r, _ in summary.failed] == ["run-02"] and summary.skipped == ids[:2]
    # and a replaced run forgets its remembered entry
    assert ingest_campaign(campaign, store, replace=True).ingested == ["run-02"]
    assert sorted(Store.open(store).campaign()["equivalent_entry_sha256"]) == ids[:2]


def test_a_corrected_rig_updates_campaign_json_and_keeps_the_runs(campaign: Path, tmp_path: Path):
    store = tmp_path / "store"
    ingest_campaign(campaign, store)
    before = runs_snapshot(store)
    campaign.write_text(campaign.read_text().replace("d1_m = 0.10", "d1_m = 0.11"))
    summary = ingest_campaign(campaign, store)
    assert summary.skipped == ["run-00", "run-01", "run-02"] and summary.failed == []
    assert runs_snapshot(store) == before
    camp = Store.open(store).campaign()
    assert camp["rig"]["seismic"]["d1_m"] == 0.11
    assert camp["manifest_sha256"] == hashlib.sha256(campaign.read_bytes()).hexdigest()


def test_a_moved_campaign_folder_is_still_unchanged(campaign: Path, tmp_path: Path):
    store = tmp_path / "store"
    ingest_campaign(campaign, store)
    before = runs_snapshot(store)
    moved = campaign.parent.rename(tmp_path / "moved")
    summary = ingest_campaign(moved / "manifest.toml", store)
    assert summary.skipped == ["run-00", "run-01", "run-02"]
    assert runs_snapshot(store) == before


def test_a_bad_manifest_writes_nothing_and_creates_no_store(tmp_path: Path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[campaign]\nname = "x"\nbogus = 1\n')
    with pytest.raises(ManifestError, match=r"bad.toml"):
        ingest_campaign(bad, tmp_path / "store")
    assert not (tmp_path / "store").exists()


def test_a_bad_run_fails_alone_and_the_others_are_ingested(tmp_path: Path):
    root = tmp_path / "camp"
    root.mkdir()
    bad_csv = root / "raw" / "nan.csv"
    write_csv(bad_csv, n=4096, speed_rpm=1200.0, seed=7)
    lines = bad_csv.read_text().splitlines()
    lines[101] = ",".join(lines[101].split(",")[:2] + ["nan"] * 3)
    bad_csv.write_text("\n".join(lines) + "\n")
    manifest = make_campaign(root, 2, extra_blocks="\n" + run_block("nan-run", "raw/nan.csv", 1200))
    summary = ingest_campaign(manifest, tmp_path / "store")
    assert summary.ingested == ["run-00", "run-01"]
    ((rid, msg),) = summary.failed
    assert rid == "nan-run" and "NaN" in msg and "\n" not in msg
    assert Store.open(tmp_path / "store").run_ids() == ["run-00", "run-01"]


def test_ingesting_into_a_locked_store_is_refused(campaign: Path, tmp_path: Path):
    with Store.create_or_open(tmp_path / "store"):
        with pytest.raises(
            StoreLockedError,
            match=rf"is locked by another mvtest process "
            rf"\(pid {os.getpid()}\)",
        ):
            ingest_campaign(campaign, tmp_path / "store")


def test_a_store_holds_one_campaign(campaign: Path, tmp_path: Path):
    ingest_campaign(campaign, tmp_path / "store")
    other = make_campaign(tmp_path / "other", 1, name="another")
    with pytest.raises(
        StoreError,
        match=r"holds campaign 'gen' \(from .*manifest.toml\); "
        r".*other/manifest.toml is campaign 'another'",
    ):
        ingest_campaign(other, tmp_path / "store")


def test_parallel_readers_give_the_same_store_as_serial(campaign: Path, tmp_path: Path):
    serial = ingest_campaign(campaign, tmp_path / "s1", jobs=1)
    parallel = ingest_campaign(campaign, tmp_path / "s2", jobs=2)
    assert sorted(parallel.ingested) == serial.ingested
    with Store.open(tmp_path / "s1") as a, Store.open(tmp_path / "s2") as b:
        for rid in a.run_ids():
            assert a.fingerprint(rid) == b.fingerprint(rid)
            assert comparable(a.run_info(rid)) == comparable(b.run_info(rid))
    with pytest.raises(ValueError, match="jobs must be >= 1, got 0"):
        ingest_campaign(campaign, tmp_path / "s3", jobs=0)


# -- the CLI -------------------------------------------------------------------------------------
runner = CliRunner()


def test_cli_ingest_summary_json_and_ls(campaign: Path, tmp_path: Path):
    store = tmp_path / "store"
    res = runner.invoke(app, ["ingest", str(campaign), "--store", str(store)])
    assert res.exit_code == 0, res.output
    assert f"3 runs ingested, 0 skipped (unchanged), 0 failed, 0 warnings; store {store}" in (
        res.stdout
    )
    res = runner.invoke(app, ["ingest", str(campaign), "--store", str(store), "--json"])
    assert res.exit_code == 0
    assert json.loads(res.stdout) == {
        "ingested": 0,
        "skipped": 3,
        "failed": [],
        "store": str(store),
        "warnings": [],  # issue 11: added after the counts, one entry per warning
    }
    res = runner.invoke(app, ["ls", str(store), "--json"])
    assert res.exit_code == 0
    rows = json.loads(res.stdout)
    assert [r["run_id"] for r in rows] == ["run-00", "run-01", "run-02"]
    assert set(rows[0]) == {
        "run_id",
        "kind",
        "system",
        "speed_rpm",
        "plane",
        "configuration",
        "fs_hz",
        "duration_s",
        "n_channels",
        "warnings",
        "source_sha256",
        "speed_start_rpm",  # a sweep's speeds (issue 12), 0 for the other kinds
        "speed_end_rpm",
    }
    assert (rows[1]["speed_start_rpm"], rows[1]["speed_end_rpm"]) == (0.0, 0.0)
    assert rows[1]["speed_rpm"] == 720.0 and rows[1]["fs_hz"] == 2048.0
    assert rows[1]["duration_s"] == 2.0 and rows[1]["n_channels"] == 4  # 4096 / 2048 Hz
    res = runner.invoke(app, ["ls", str(store)])
    assert res.exit_code == 0 and "run-02" in res.stdout and "flexible" in res.stdout
    with Store.open(store, mode="a"):  # ls reads without the lock, even during an ingest
        res = runner.invoke(app, ["ls", str(store), "--json"])
    assert res.exit_code == 0 and len(json.loads(res.stdout)) == 3


def test_ls_lists_runs_in_natural_order(tmp_path: Path):
    from test_store import make_run

    ids = ["yz-1000-r1", "yz-900-r2", "yz-900-r10", "noise", "yz-900-r1"]
    with Store.create_or_open(tmp_path / "s") as s:
        for rid in ids:
            s.write_run(make_run(rid, n=10))
    assert [r["run_id"] for r in list_runs(tmp_path / "s")] == [
        "noise",
        "yz-900-r1",
        "yz-900-r2",
        "yz-900-r10",
        "yz-1000-r1",
    ]


def test_cli_ls_shows_warnings_and_refuses_a_non_store(tmp_path: Path):
    with Store.create_or_open(tmp_path / "s") as s:
        from test_store import make_run

        s.write_run(make_run("w1", n=100, warnings=("a1: clipped 0.6 % of samples",)))
    res = runner.invoke(app, ["ls", str(tmp_path / "s")])
    assert res.exit_code == 0
    assert "warning: run w1: a1: clipped 0.6 % of samples" in res.stdout
    assert json.loads(runner.invoke(app, ["ls", str(tmp_path / "s"), "--json"]).stdout)[0][
        "warnings"
    ] == ["a1: clipped 0.6 % of samples"]
    (tmp_path / "empty").mkdir()
    Store.create_or_open(tmp_path / "empty").close()
    assert "has no runs" in runner.invoke(app, ["ls", str(tmp_path / "empty")]).stdout
    res = runner.invoke(app, ["ls", str(tmp_path / "nowhere")])
    assert res.exit_code == 2
    assert "mvtest: error: store" in res.stderr and "does not exist" in res.stderr


def test_cli_exit_codes_and_failure_lines(campaign: Path, tmp_path: Path):
    store = tmp_path / "store"
    runner.invoke(app, ["ingest", str(campaign), "--store", str(store)])
    write_csv(campaign.parent / "raw" / "run-00.csv", n=4096, speed_rpm=600.0, seed=50)
    res = runner.invoke(app, ["ingest", str(campaign), "--store", str(store), "--quiet"])
    assert res.exit_code == 1
    assert res.stdout == ""
    (line,) = res.stderr.splitlines()
    assert line.startswith("run run-00 in manifest.toml: source raw/run-00.csv changed")
    res = runner.invoke(app, ["ingest", str(campaign), "--store", str(store), "--json"])
    assert res.exit_code == 1
    out = json.loads(res.stdout)
    assert out["failed"][0]["run_id"] == "run-00" and "changed since" in out["failed"][0]["error"]
    res = runner.invoke(app, ["ingest", str(campaign), "--store", str(store), "--replace"])
    assert res.exit_code == 0 and "1 runs ingested, 2 skipped" in res.stdout
    bad = tmp_path / "bad.toml"
    bad.write_text("[campaign\n")
    res = runner.invoke(app, ["ingest", str(bad), "--store", str(tmp_path / "s2")])
    assert res.exit_code == 2 and res.stderr.startswith("mvtest: error: ")
    assert "bad.toml" in res.stderr and not (tmp_path / "s2").exists()
    with Store.create_or_open(store):
        res = runner.invoke(app, ["ingest", str(campaign), "--store", str(store)])
    assert res.exit_code == 3
    assert res.stderr == (
        f"mvtest: error: store {store} is locked by another mvtest process "
        f"(pid {os.getpid()}); wait for it or remove {store}/.lock if no such "
        "process runs\n"
    )


# -- crash and concurrency (real processes) ------------------------------------------------------
N_BIG = 40


@pytest.fixture(scope="module")
def big_campaign(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """40 small runs, and a reference store ingested without interruption."""
    root = tmp_path_factory.mktemp("big")
    manifest = make_campaign(root / "camp", N_BIG, n_samples=2048)
    ingest_campaign(manifest, root / "reference")
    return manifest, root / "reference"


def _n_runs(store: Path) -> int:
    runs = store / "runs"
    return (
        sum(1 for p in runs.iterdir() if p.suffix == ".h5" and not p.name.startswith("."))
        if runs.is_dir()
        else 0
    )


def _start_ingest(manifest: Path, store: Path) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [MVTEST, "ingest", str(manifest), "--store", str(store), "--quiet"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _stop_after_runs_land(proc: subprocess.Popen[str], store: Path, n: int) -> int:
    """Poll until ``n`` runs are in the store, then SIGSTOP the ingest; return runs landed."""
    deadline = time.monotonic() + 60
    while _n_runs(store) < n:
        assert proc.poll() is None, f"ingest ended early: {proc.communicate()}"
        assert time.monotonic() < deadline, "no run landed within 60 s"
        time.sleep(0.002)
    proc.send_signal(signal.SIGSTOP)
    landed = _n_runs(store)
    assert landed < N_BIG, "the ingest finished before it could be interrupted"
    return landed


def _assert_same_as_reference(store: Path, reference: Path) -> None:
    with Store.open(store) as s, Store.open(reference) as ref:
        assert s.run_ids() == ref.run_ids() and len(s.run_ids()) == N_BIG
        for rid in ref.run_ids():
            assert np.array_equal(s.read_run(rid).data, ref.read_run(rid).data)
            assert comparable(s.run_info(rid)) == comparable(ref.run_info(rid))
        assert s.campaign() == ref.campaign()
    assert not [p for p in (store / "runs").iterdir() if ".tmp-" in p.name]


def test_kill_9_mid_campaign_loses_nothing_and_a_rerun_finishes(big_campaign, tmp_path: Path):
    manifest, reference = big_campaign
    store = tmp_path / "store"
    proc = _start_ingest(manifest, store)
    landed = _stop_after_runs_land(proc, store, 3)
    proc.kill()  # SIGKILL, while stopped mid-campaign
    proc.communicate()
    assert proc.returncode == -signal.SIGKILL
    with Store.open(store) as s:  # opens fine; every complete run is readable
        ids = s.run_ids()
        assert len(ids) >= landed
        for rid in ids:
            assert s.read_run(rid).n_samples == 2048
    # The same command again (in-process: a second interpreter start-up adds nothing here).
    rerun = runner.invoke(app, ["ingest", str(manifest), "--store", str(store), "--json"])
    assert rerun.exit_code == 0, rerun.output
    out = json.loads(rerun.stdout)
    assert out["failed"] == [] and out["skipped"] == len(ids)
    assert out["ingested"] == N_BIG - len(ids)
    _assert_same_as_reference(store, reference)


def test_two_ingests_at_once_one_wins_the_other_is_told_and_exits_3(big_campaign, tmp_path: Path):
    manifest, reference = big_campaign
    store = tmp_path / "store"
    first = _start_ingest(manifest, store)
    _stop_after_runs_land(first, store, 1)  # the first holds the lock, mid-campaign
    try:  # the second ingest is this test's own process
        second = runner.invoke(app, ["ingest", str(manifest), "--store", str(store)])
    finally:
        first.send_signal(signal.SIGCONT)
    out, err = first.communicate(timeout=120)
    assert second.exit_code == 3
    assert second.stderr == (
        f"mvtest: error: store {store} is locked by another mvtest process (pid {first.pid}); "
        f"wait for it or remove {store}/.lock if no such process runs\n"
    )
    assert first.returncode == 0, err
    _assert_same_as_reference(store, reference)


def _children(pid: int) -> list[int]:
    path = Path(f"/proc/{pid}/task/{pid}/children")
    return [int(c) for c in path.read_text().split()] if path.exists() else []


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state != "Z"  # a zombie has ended; whoever adopted it may not have reaped it yet


def test_killed_parallel_ingest_leaves_no_worker_behind(big_campaign, tmp_path: Path):
    manifest, _ = big_campaign
    store = tmp_path / "store"
    proc = subprocess.Popen(
        [MVTEST, "ingest", str(manifest), "--store", str(store), "--quiet", "--jobs", "2"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    workers: list[int] = []
    try:
        _stop_after_runs_land(proc, store, 2)
        workers = _children(proc.pid)
        assert len(workers) == 2, f"expected 2 worker processes, found {workers}"
        proc.kill()
        proc.wait(timeout=30)
        with Store.open(store, mode="a") as s:  # the lock went with the parent
            assert len(s.run_ids()) >= 2
        deadline = time.monotonic() + 10
        while any(_alive(w) for w in workers) and time.monotonic() < deadline:
            time.sleep(0.01)
        assert not [w for w in workers if _alive(w)], "workers outlived the killed ingest"
    finally:
        if proc.poll() is None:
            proc.kill()
        for pid in workers:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)


def test_compression_option_writes_that_filter_and_reads_back_the_same(
    campaign: Path, tmp_path: Path
):
    import h5py

    plain, packed = tmp_path / "plain", tmp_path / "packed"
    assert runner.invoke(app, ["ingest", str(campaign), "--store", str(plain), "-q"]).exit_code == 0
    res = runner.invoke(
        app, ["ingest", str(campaign), "--store", str(packed), "-q", "--compression", "gzip"]
    )
    assert res.exit_code == 0, res.output
    with Store.open(plain) as a, Store.open(packed) as b:
        assert a.run_ids() == b.run_ids()
        for rid in a.run_ids():
            assert np.array_equal(a.read_run(rid).data, b.read_run(rid).data)  # lossless
            with h5py.File(next((packed / "runs").glob("*.h5")), "r") as f:
                assert f["data"].compression == "gzip" and f["data"].shuffle


def test_unknown_compression_is_one_line_and_writes_nothing(campaign: Path, tmp_path: Path):
    res = runner.invoke(
        app, ["ingest", str(campaign), "--store", str(tmp_path / "s"), "--compression", "zip"]
    )
    assert res.exit_code == 2
    assert "unknown compression 'zip' (known: none, lzf, lzf-shuffle, gzip)" in res.output
    assert not (tmp_path / "s").exists()


def _list_runs_from_files(store: Path) -> list[dict]:
    """What `mvtest ls` listed in 0.1: every run file opened (the reference for the index)."""
    from mvtest.ingest import _natural_key

    out = []
    with Store.open(store) as s:
        for rid in sorted(s.run_ids(), key=_natural_key):
            info = s.run_info(rid)
            prov = info["provenance"]
            row = {k: info[k] for k in ("kind", "system", "speed_rpm", "plane", "configuration")}
            row = {"run_id": rid, **row}
            for k in ("added_mass_kg", "repeat", "fs_hz", "duration_s", "n_samples"):
                row[k] = info[k]
            row["n_channels"] = info["n_channels"]
            row["channels"] = [c["name"] for c in info["channels"]]
            row["warnings"] = info["warnings"]
            row["source"] = info["source"]
            row["source_sha256"] = prov.get("source_sha256", "")
            row["ingested_at"] = prov.get("ingested_at", "")
            row["speed_start_rpm"] = info["speed_start_rpm"]  # added after 0.1 (sweep runs)
            row["speed_end_rpm"] = info["speed_end_rpm"]
            out.append(row)
    return out


def test_ls_from_the_index_is_what_opening_every_run_gives(big_campaign, tmp_path: Path):
    _manifest, reference = big_campaign
    expected = _list_runs_from_files(reference)
    assert list_runs(reference) == expected
    assert [list(r) for r in list_runs(reference)] == [list(r) for r in expected]  # key order
    store = tmp_path / "copy"
    import shutil

    shutil.copytree(reference, store)
    (store / "index.jsonl").unlink()  # e.g. a 0.1 store: every file is opened
    assert list_runs(store) == expected
    res = runner.invoke(app, ["ls", str(store), "--json"])
    keys = ("run_id", "kind", "system", "speed_rpm", "plane", "configuration", "fs_hz")
    keys += ("duration_s", "n_channels", "warnings", "source_sha256")
    keys += ("speed_start_rpm", "speed_end_rpm")  # added last (sweep runs)
    assert res.exit_code == 0 and json.loads(res.stdout) == [
        {k: r[k] for k in keys} for r in expected
    ]


_REPORTING_INGEST = """
import sys
import mvtest.ingest as ingest
ingest.BATCH_RUNS = 4          # small batches: many commits in a 40-run campaign
ingest.BATCH_SECONDS = 60.0    # commits by count only
def progress(done, total, rid, status):
    if status == "ingested":
        print(rid, flush=True)
ingest.ingest_campaign(sys.argv[1], sys.argv[2], progress=progress)
"""


def test_kill_9_never_loses_a_run_reported_ingested_by_the_batched_commit(
    big_campaign, tmp_path: Path
):
    manifest, reference = big_campaign
    store = tmp_path / "store"
    proc = subprocess.Popen(
        [sys.executable, "-c", _REPORTING_INGEST, str(manifest), str(store)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None
    reported = []
    while len(reported) < 6:
        line = proc.stdout.readline()
        assert line, f"ingest ended early: {proc.communicate()}"
        reported.append(line.strip())
    proc.kill()  # at once, probably mid-batch: staged runs are not reported, so may be lost
    proc.communicate()
    assert proc.returncode == -signal.SIGKILL
    with Store.open(store) as s, Store.open(reference) as ref:
        ids = s.run_ids()
        assert set(reported) <= set(ids)  # every run reported ingested is there, complete
        assert len(reported) < N_BIG
        for rid in ids:
            assert np.array_equal(s.read_run(rid).data, ref.read_run(rid).data)
            assert comparable(s.run_info(rid)) == comparable(ref.run_info(rid))
    # the index agrees with the run files whatever the kill left
    assert list_runs(store) == _list_runs_from_files(store)
    # batches of 1, 2, 4, 4, ...: the reported runs are a prefix, committed in order
    assert reported == [f"run-{i:02d}" for i in range(len(reported))]
    out = ingest_campaign(manifest, store)
    assert out.failed == [] and len(out.skipped) == len(ids)
    _assert_same_as_reference(store, reference)
    assert list_runs(store) == _list_runs_from_files(store)


def test_the_fast_entry_hash_is_the_entry_sha256_of_the_whole_entry():
    # Every run of the sample campaign (both systems, all four formats, tables and patterns):
    # the hash assembled from per-system JSON must be the old one byte for byte, or every run
    # of every existing store would look changed.
    from mvtest.ingest import _entry_hash, _EntryHasher
    from mvtest.io.manifest import load_manifest

    campaign = load_manifest(Path(__file__).parents[1] / "sample_data" / "campaign.toml")
    fast = _EntryHasher(campaign)
    assert len(campaign.runs) > 100
    assert [fast(s) for s in campaign.runs] == [_entry_hash(campaign, s) for s in campaign.runs]
