"""The Dask path's client helper: a forked child from a fresh process, a thread otherwise.

The helper (``pipeline._DaskSession``) holds the ``distributed`` client outside the reducing
process when that process can fork (no other thread, ``distributed`` not loaded), so the
import and the connection run on another core beside the listing of the runs. The tests
check that both ways give the serial run's bytes, leave no process or thread behind, and
carry a task's exception and a connection failure back as they were.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import threading
from pathlib import Path

import pytest

import mvtest.reduce.pipeline as P
from mvtest.errors import ReduceError
from mvtest.reduce import ReduceSettings, reduce_store
from test_reduce_support import make_store, seismic_run

SYSTEM = ReduceSettings(inertia="system")
SRC = Path(P.__file__).resolve().parents[2]  # the mvtest sources under test

pytest.importorskip("distributed")


def _csvs(store: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted((store / "reduced").glob("*.csv"))}


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    """(pristine store, the same reduced serially in this process)."""
    base = tmp_path_factory.mktemp("dask")
    runs = [
        seismic_run(f"s{i:02d}", speed_rpm=700.0 + 55.0 * i, seed=i, duration_s=2.0)
        for i in range(10)
    ]
    pristine = make_store(base / "pristine", runs)
    serial = base / "serial"
    shutil.copytree(pristine, serial)
    reduce_store(serial, settings=SYSTEM)
    return pristine, serial


@pytest.fixture(scope="module")
def cluster():
    from distributed import LocalCluster

    with LocalCluster(
        n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None
    ) as cl:
        yield cl


# a fresh interpreter (no `distributed` loaded, one thread): the helper is a forked child
_FRESH = """
import json, multiprocessing, sys, threading
import mvtest.reduce.pipeline as P
from mvtest.reduce import ReduceSettings, reduce_store
forked = P._fork_is_safe()
s = reduce_store(sys.argv[1], settings=ReduceSettings(inertia="system"), scheduler=sys.argv[2])
print(json.dumps({
    "forked": forked,
    "reduced": s.runs_reduced,
    "failed": s.failed,
    "distributed_here": "distributed" in sys.modules,
    "children": [p.name for p in multiprocessing.active_children()],
    "threads": [t.name for t in threading.enumerate()],
}))
"""


def _fresh_process(script: str, *args: object, timeout: float) -> subprocess.CompletedProcess:
    """``script`` run by a fresh interpreter (no ``distributed`` imported, one thread), with
    the sources under test first on its path."""
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(SRC), os.environ.get("PYTHONPATH", "")]),
    }
    return subprocess.run(
        [sys.executable, "-c", script, *map(str, args)],
        capture_output=True,
        text=True,
        env=env,
        timeout=timeout,
    )


@pytest.mark.slow
def test_forked_helper_from_a_fresh_process_gives_the_serial_bytes(campaign, cluster, tmp_path):
    pristine, serial = campaign
    dst = tmp_path / "fresh"
    shutil.copytree(pristine, dst)
    proc = _fresh_process(_FRESH, dst, cluster.scheduler_address, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["forked"] is True
    # the client lived in the child: this process never imported distributed
    assert out["distributed_here"] is False
    assert out["reduced"] == 10 and out["failed"] == []
    assert out["children"] == [] and out["threads"] == ["MainThread"]
    assert _csvs(dst) == _csvs(serial)


@pytest.mark.slow
def test_thread_helper_beside_a_loaded_distributed_gives_the_serial_bytes(
    campaign, cluster, tmp_path
):
    # this process has `distributed` loaded (and its threads): no fork, the helper is a thread
    pristine, serial = campaign
    dst = tmp_path / "thread"
    shutil.copytree(pristine, dst)
    assert not P._fork_is_safe()
    before = {t.name for t in threading.enumerate()}
    s = reduce_store(dst, settings=SYSTEM, scheduler=cluster.scheduler_address)
    assert s.runs_reduced == 10 and not s.failed
    assert _csvs(dst) == _csvs(serial)
    assert "mvtest-dask" not in {t.name for t in threading.enumerate()} - before


@pytest.mark.slow
def test_a_task_exception_reaches_the_caller_as_raised(campaign, cluster):
    # a failure that is not a user-facing MvtestError (here: no settings object) is not a
    # "failed run": it propagates, as it does from --jobs, with its own type and message
    pristine, _serial = campaign
    session = P._DaskSession(cluster.scheduler_address)
    try:
        session.client()
        assert session.n_workers == 2
        batches = session.map(
            ["mvtest-test-bad-1"],
            str(pristine),
            [[("s00", None, None)]],
            {"settings": None, "rig": {}, "run_hash": None},
        )
        with pytest.raises(AttributeError, match="NoneType"):
            list(batches)
    finally:
        session.close()
    session.close()  # idempotent


def test_fork_is_safe_only_alone_and_without_distributed(monkeypatch):
    import sys as _sys

    monkeypatch.setattr(_sys, "platform", "linux")
    monkeypatch.setitem(_sys.modules, "distributed", object())
    assert not P._fork_is_safe()
    monkeypatch.delitem(_sys.modules, "distributed")
    monkeypatch.setattr(threading, "active_count", lambda: 1)
    assert P._fork_is_safe()
    monkeypatch.setattr(threading, "active_count", lambda: 2)
    assert not P._fork_is_safe()
    monkeypatch.setattr(threading, "active_count", lambda: 1)
    monkeypatch.setattr(_sys, "platform", "darwin")
    assert not P._fork_is_safe()


_UNREACHABLE = """
import sys, time
import mvtest.reduce.pipeline as P
from mvtest.errors import ReduceError
P.DASK_CONNECT_TIMEOUT_S = 5.0
assert P._fork_is_safe()
try:
    P.reduce_store(sys.argv[1], scheduler="tcp://127.0.0.1:9")
except ReduceError as exc:
    print("ReduceError:", exc)
# every run cached: the scheduler is never needed, so neither waited for nor an error
P.reduce_store(sys.argv[1])
t = time.perf_counter()
s = P.reduce_store(sys.argv[1], scheduler="tcp://127.0.0.1:9")
print("no-op", s.runs_reduced, s.runs_unchanged, time.perf_counter() - t < P.DASK_CONNECT_TIMEOUT_S)
"""


def test_an_unreachable_scheduler_is_one_line_from_either_helper(campaign, tmp_path, monkeypatch):
    pristine, _serial = campaign
    dst = tmp_path / "unreachable"
    shutil.copytree(pristine, dst)
    proc = _fresh_process(_UNREACHABLE, dst, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    lines = proc.stdout.splitlines()
    assert lines[0].startswith("ReduceError: cannot reach the Dask scheduler tcp://127.0.0.1:9")
    assert lines[1] == "no-op 0 10 True"
    # the same from the helper thread, asked twice: the same error
    monkeypatch.setattr(P, "DASK_CONNECT_TIMEOUT_S", 1.0)
    monkeypatch.setattr(P, "_fork_is_safe", lambda: False)
    session = P._DaskSession("tcp://127.0.0.1:9")
    try:
        for _ in range(2):
            with pytest.raises(ReduceError, match="cannot reach the Dask scheduler"):
                session.client()
    finally:
        session.close()


@pytest.mark.slow
def test_a_helper_gone_before_the_batches_is_one_line(campaign, cluster, monkeypatch):
    # the helper ended (here: told to close before any batch): the reduce says so, it does
    # not hang on the pipe nor raise a bare EOFError
    pristine, _serial = campaign
    monkeypatch.setattr(P, "_fork_is_safe", lambda: False)
    session = P._DaskSession(cluster.scheduler_address)
    try:
        session.client()
        session.finish()
        session._proc.join(30)
        assert not session._proc.is_alive()
        with pytest.raises(ReduceError, match="ended before the batches did"):
            list(
                session.map(
                    ["mvtest-test-gone-1"],
                    str(pristine),
                    [[("s00", None, None)]],
                    {"settings": SYSTEM, "rig": {}, "run_hash": None},
                )
            )
    finally:
        session.close()


def test_a_cancelled_task_is_a_reduce_error_not_a_result(monkeypatch):
    # a batch whose worker or scheduler was lost is cancelled: it has no rows to give, and
    # the helper says which one instead of passing its (empty) outcome on as results
    import multiprocessing as mp

    import distributed

    class Fut:
        key, status = "mvtest-reduce-s00-1-1", "cancelled"

        def release(self):
            raise AssertionError("a cancelled batch is not consumed as a result")

    class Client:
        def map(self, *a, **k):
            return [Fut()]

    monkeypatch.setattr(distributed, "as_completed", lambda futs, **kw: [(f, None) for f in futs])
    ours, theirs = mp.Pipe()
    ours.send(("map", ["mvtest-reduce-s00-1-1"], "/store", [[("s00", None, None)]], {}))
    P._dask_serve(Client(), theirs)
    kind, exc = ours.recv()
    assert kind == "raise" and isinstance(exc, ReduceError)
    with pytest.raises(ReduceError, match="Dask task mvtest-reduce-s00-1-1 cancelled: no result"):
        raise exc
