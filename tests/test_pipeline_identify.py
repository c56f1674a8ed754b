"""`mvtest pipeline`'s identify step in a forked child beside the report (issue 9).

The overlapped order must give what the serial one gives (identify, then report): the same
bytes in every output, the same ``identify`` JSON entry and progress messages, the same
failures. A child that dies is one clear error in the parent, never a hang, and no child
outlives :func:`mvtest.pipeline.run_pipeline`. The serial order is forced with
``mvtest.pipeline.OVERLAP_IDENTIFY = False`` (the path taken where ``fork`` is unavailable).
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import shutil
import signal
from contextlib import contextmanager
from pathlib import Path

import pytest

import mvtest.identify
import mvtest.pipeline as pl
from mvtest.errors import ConfigError, ReportError
from mvtest.simulate import simulate_campaign

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "configs" / "paper-wheel.toml"
# Kistler runs of the flexible wheel: enough 1x lines for the fit to run (status "ok")
RUNS = [
    "kistler-1000-r1",
    "kistler-2000-r1",
    "kistler-3000-r1",
    "kistler-4000-r1",
    "kistler-standstill-r1",
    "kistler-noise-r1",
]
NAME = "identified-wheel.toml"
REAL_IDENTIFY = mvtest.identify.identify_from_store


@pytest.fixture(scope="module")
def reduced(tmp_path_factory) -> tuple[Path, Path]:
    """(manifest, store) of a small campaign, ingested and reduced once."""
    from mvtest.ingest import ingest_campaign
    from mvtest.reduce import reduce_store

    base = tmp_path_factory.mktemp("pipe-ident")
    simulate_campaign(
        base / "c",
        seed=3,
        preset="small",
        only=RUNS,
        rig_config=ROOT / "configs" / "rig-paper.toml",
    )
    manifest = base / "c" / "campaign.toml"
    assert not ingest_campaign(manifest, base / "store").failed
    assert not reduce_store(base / "store", model_config=MODEL).failed
    return manifest, base / "store"


@pytest.fixture
def work(reduced, tmp_path) -> tuple[Path, Path]:
    """(manifest, a copy of the reduced store of its own)."""
    manifest, store = reduced
    shutil.copytree(store, tmp_path / "store")
    return manifest, tmp_path / "store"


@contextmanager
def _deadline(seconds: int):
    """Fail (instead of hanging the suite) when the block takes longer than ``seconds``."""

    def boom(signum, frame):
        raise TimeoutError(f"no result within {seconds} s: the pipeline hangs")

    old = signal.signal(signal.SIGALRM, boom)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def _all_children() -> set[str]:
    """This process' child pids, from /proc (no process library), and multiprocessing's."""
    kids = {str(p.pid) for p in mp.active_children()}  # (also reaps the finished ones)
    for task in Path(f"/proc/{os.getpid()}/task").iterdir():
        with open(task / "children") as fh:
            kids.update(fh.read().split())
    return kids


_BEFORE: set[str] = set()


@pytest.fixture(autouse=True)
def _children_before():
    """The children other tests left (a resource tracker, a Dask nanny): not the pipeline's."""
    _BEFORE.clear()
    _BEFORE.update(_all_children())


def _children() -> list[str]:
    """The child processes started since the test began and still there (alive or zombie)."""
    return sorted(_all_children() - _BEFORE)


def _run(manifest: Path, store: Path, out: Path, *, overlap: bool, monkeypatch, **kw):
    monkeypatch.setattr(pl, "OVERLAP_IDENTIFY", overlap)
    seen: list[tuple[str, str]] = []
    with _deadline(120):
        summary = pl.run_pipeline(
            manifest,
            store,
            out,
            model_config=MODEL,
            progress=lambda stage, detail: seen.append((stage, detail)),
            **kw,
        )
    assert _children() == []  # reaped: no zombie, nothing still writing
    return summary, seen


def _snapshot(store: Path, out: Path) -> dict[str, bytes]:
    """Every output's bytes: the identified config, and the report but its date line."""
    files = {NAME: (store / "reduced" / NAME).read_bytes()}
    for p in sorted(out.rglob("*")):
        rel = p.relative_to(out).as_posix()
        if not p.is_file() or rel == "report.pdf":
            continue  # report.pdf: its provenance page carries the date (the HTML's is cut)
        data = p.read_bytes()
        if rel == "report.html":
            lines = data.decode("utf-8").splitlines(keepends=True)
            dated = [ln for ln in lines if "date (UTC)" in ln]
            assert len(dated) == 1, "the HTML has one date line"
            data = "".join(ln for ln in lines if "date (UTC)" not in ln).encode("utf-8")
        files[rel] = data
    return files


def test_overlapped_outputs_are_the_serial_bytes(work, tmp_path, monkeypatch):
    manifest, store = work
    out = tmp_path / "rep"
    where = tmp_path / "where.json"

    def identify_here(*a, **k):  # records the process it runs in and what it inherited
        import h5py

        fds = []
        for fd in os.listdir("/proc/self/fd"):
            try:
                fds.append(os.readlink(f"/proc/self/fd/{fd}"))
            except FileNotFoundError:  # the listing's own descriptor, closed since
                pass
        state = {
            "pid": os.getpid(),
            "locks": [f for f in fds if f.endswith(".lock")],
            "h5": len(h5py.h5f.get_obj_ids(types=h5py.h5f.OBJ_FILE)),  # open files
        }
        where.write_text(json.dumps(state))
        return REAL_IDENTIFY(*a, **k)

    monkeypatch.setattr(mvtest.identify, "identify_from_store", identify_here)
    serial, said_serial = _run(manifest, store, out, overlap=False, monkeypatch=monkeypatch)
    assert json.loads(where.read_text())["pid"] == os.getpid()
    before = _snapshot(store, out)
    (store / "reduced" / NAME).write_text("stale: must be replaced before the report reads it")
    overlapped, said = _run(manifest, store, out, overlap=True, monkeypatch=monkeypatch)
    child = json.loads(where.read_text())
    assert child["pid"] != os.getpid()  # identified in a child process
    # forked with no store lock and no HDF5 file open (the child would keep them)
    assert child["locks"] == [] and child["h5"] == 0
    assert overlapped.identify["status"] == "ok"
    assert overlapped.identify == serial.identify
    assert json.dumps(overlapped.to_json()) == json.dumps(serial.to_json())
    assert said == said_serial and ("identify", str(MODEL)) in said
    after = _snapshot(store, out)
    assert sorted(after) == sorted(before)
    for rel in before:
        assert after[rel] == before[rel], f"{rel} differs from the serial order's"
    # the report drew the identified model (and hashed reduced/ with its config in it)
    prov = overlapped.report.provenance
    assert prov["identified model config"].startswith(str((store / "reduced" / NAME).absolute()))
    assert not list((store / "reduced").glob(f".{NAME}.tmp-*"))


def test_a_failed_identification_is_reported_and_the_report_made_without_it(
    work, tmp_path, monkeypatch
):
    manifest, store = work

    def cannot(*a, **k):
        raise ConfigError("no 1x response of configuration(s) flexible to fit")

    monkeypatch.setattr(mvtest.identify, "identify_from_store", cannot)
    got = {}
    for overlap in (False, True):
        (store / "reduced" / NAME).write_text("stale")  # an earlier run's: removed
        out = tmp_path / f"rep-{overlap}"
        summary, said = _run(manifest, store, out, overlap=overlap, monkeypatch=monkeypatch)
        assert summary.identify == {
            "status": "failed",
            "out": None,
            "message": "no 1x response of configuration(s) flexible to fit",
        }
        assert not (store / "reduced" / NAME).exists()
        assert summary.report.provenance["identified model config"] == "(none)"
        got[overlap] = (summary.to_json()["identify"], said)
    assert got[True] == got[False]


def test_skipped_and_given_identifications_fork_nothing(work, tmp_path, monkeypatch):
    manifest, store = work
    monkeypatch.setattr(pl, "_IdentifyChild", None)  # would raise if called
    (store / "reduced" / NAME).write_text("stale")
    skipped, _ = _run(
        manifest, store, tmp_path / "a", overlap=True, monkeypatch=monkeypatch, identify=False
    )
    assert skipped.identify == {"status": "skipped", "out": None, "message": "--no-identify"}
    assert not (store / "reduced" / NAME).exists()
    given = tmp_path / "given.toml"
    REAL_IDENTIFY(store, MODEL, out=given)
    summary, _ = _run(
        manifest,
        store,
        tmp_path / "b",
        overlap=True,
        monkeypatch=monkeypatch,
        identified_config=given,
    )
    assert summary.identify == {"status": "given", "out": str(given), "message": "--identified"}
    assert summary.report.provenance["identified model config"].startswith(str(given))


def test_a_killed_child_is_one_clear_error_not_a_hang(work, tmp_path, monkeypatch):
    manifest, store = work

    def killed(*a, **k):
        os.kill(os.getpid(), signal.SIGKILL)

    monkeypatch.setattr(mvtest.identify, "identify_from_store", killed)
    monkeypatch.setattr(pl, "OVERLAP_IDENTIFY", True)
    with _deadline(120), pytest.raises(pl.IdentifyProcessError, match=r"killed by SIGKILL"):
        pl.run_pipeline(manifest, store, tmp_path / "rep", model_config=MODEL, interactive=False)
    assert _children() == []
    assert not (tmp_path / "rep").exists()  # the report needed it: nothing written
    assert not list((store / "reduced").glob(f".{NAME}.tmp-*"))


def test_a_bug_in_the_child_raises_in_the_parent_with_its_traceback(work, tmp_path, monkeypatch):
    manifest, store = work

    def buggy(*a, **k):
        raise ValueError("a bug in the fit")

    monkeypatch.setattr(mvtest.identify, "identify_from_store", buggy)
    # serial: the bug itself propagates, before any report
    monkeypatch.setattr(pl, "OVERLAP_IDENTIFY", False)
    with pytest.raises(ValueError, match="a bug in the fit"):
        pl.run_pipeline(manifest, store, tmp_path / "rep", model_config=MODEL)
    monkeypatch.setattr(pl, "OVERLAP_IDENTIFY", True)
    with _deadline(120), pytest.raises(pl.IdentifyProcessError) as info:
        pl.run_pipeline(manifest, store, tmp_path / "rep", model_config=MODEL, interactive=False)
    msg = str(info.value)
    assert "raised ValueError: a bug in the fit" in msg
    assert "Traceback (most recent call last)" in msg and "in buggy" in msg
    assert _children() == []
    assert not (tmp_path / "rep").exists()


def test_a_report_that_fails_first_still_reaps_the_child(work, tmp_path, monkeypatch):
    """The report fails before it needs the identified model: run_pipeline waits for the child
    (the config then written whole, as the serial order would have) and none is left."""
    import time

    import mvtest.report
    from mvtest.model import load_wheel_config

    manifest, store = work

    def slow(*a, **k):
        time.sleep(0.5)  # still running when the report fails
        return REAL_IDENTIFY(*a, **k)

    def bad_report(*a, **k):
        assert callable(k["identified_config"])  # the pending child's
        raise ReportError("cannot create report directory rep: not a directory")

    monkeypatch.setattr(mvtest.identify, "identify_from_store", slow)
    monkeypatch.setattr(mvtest.report, "build_report", bad_report)
    monkeypatch.setattr(pl, "OVERLAP_IDENTIFY", True)
    with _deadline(120), pytest.raises(ReportError, match="cannot create report directory"):
        pl.run_pipeline(manifest, store, tmp_path / "rep", model_config=MODEL)
    assert _children() == []
    assert load_wheel_config(store / "reduced" / NAME).name.endswith("(identified)")
    assert not list((store / "reduced").glob(f".{NAME}.tmp-*"))


def test_an_interrupted_pipeline_stops_the_child_at_once(work, tmp_path, monkeypatch):
    """Ctrl-C (KeyboardInterrupt) while the child fits: killed and reaped, no waiting."""
    import time

    manifest, store = work

    def long_fit(*a, **k):
        time.sleep(60)

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    monkeypatch.setattr(mvtest.identify, "identify_from_store", long_fit)
    monkeypatch.setattr(pl, "OVERLAP_IDENTIFY", True)
    old = signal.signal(signal.SIGALRM, interrupt)
    t0 = time.monotonic()
    signal.setitimer(signal.ITIMER_REAL, 1.0)
    try:
        with pytest.raises(KeyboardInterrupt):
            pl.run_pipeline(manifest, store, tmp_path / "rep", model_config=MODEL)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    assert time.monotonic() - t0 < 30  # not the child's 60 s
    assert _children() == []
    assert not list((store / "reduced").glob(f".{NAME}.tmp-*"))


def test_without_fork_the_step_runs_before_the_report(work, tmp_path, monkeypatch):
    manifest, store = work
    monkeypatch.setattr(pl.mp, "get_all_start_methods", lambda: ["spawn"])  # as on Windows
    monkeypatch.setattr(pl, "_IdentifyChild", None)
    summary, said = _run(
        manifest, store, tmp_path / "rep", overlap=True, monkeypatch=monkeypatch, interactive=False
    )
    assert summary.identify["status"] == "ok"
    assert said.index(("identify", str(MODEL))) < said.index(("report", "figures"))


def test_the_lazy_identified_model_resolves_once(work):
    from mvtest.report.modelctx import ModelContext

    _, store = work
    path = store / "reduced" / NAME
    REAL_IDENTIFY(store, MODEL, out=path)
    calls = []

    def source():
        calls.append(1)
        return path

    ctx = ModelContext.load(MODEL).with_identified(source)
    assert calls == []  # not before the first read
    first = ctx.identified
    assert calls == [1] and first is ctx.identified and calls == [1]
    assert first.path == path and first.params.name.endswith("(identified)")
    none = ModelContext.load(MODEL).with_identified(lambda: calls.append(2))
    assert none.identified is None and none.identified is None and calls == [1, 2]
    # a source that fails raises on the read, and again on the next one (never a silent None)
    broken = ModelContext.load(MODEL).with_identified(lambda: 1 / 0)
    for _ in range(2):
        with pytest.raises(ZeroDivisionError):
            broken.identified  # noqa: B018
    # a path as before: loaded at once
    assert ModelContext.load(MODEL).with_identified(path)._pending is None


def test_build_report_calls_the_identified_callable_once(work, tmp_path):
    from mvtest.report import build_report

    _, store = work
    path = store / "reduced" / NAME
    REAL_IDENTIFY(store, MODEL, out=path)
    calls = []
    summary = build_report(
        store,
        tmp_path / "rep",
        model_config=MODEL,
        identified_config=lambda: calls.append(1) or path,
        interactive=False,
    )
    assert calls == [1]
    assert summary.provenance["identified model config"].startswith(str(path.absolute()))
    assert (summary.figure("fig04_campbell_grounded").data["source"] == "identified").any()
