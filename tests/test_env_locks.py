"""The store's locks: ingest exclusive; reduce and report shared; reduce alone on reduced/.

What is guaranteed: no process deletes another live process's temp files; an ingest started
during a reduce (the race of issue 10: it deleted the reduce's temp files as stale and the
reduce crashed) and every other pair either both finish correctly or one exits 3 with its
one line. Holders are frozen with SIGSTOP at a moment they hold their lock, found in
/proc/locks, so each case is deterministic.
"""

from __future__ import annotations

import os
import random
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest

from _env import MVTEST, RUNS, mvtest, one_line, reduced_tables, reference, temp_files
from mvtest.errors import StoreLockedError
from mvtest.io import tempfiles
from mvtest.io.store import Store


@pytest.fixture(scope="module")
def ref(tmp_path_factory) -> dict[str, Path]:
    return reference(tmp_path_factory.mktemp("env-locks"))


def _lock_holders(path: Path) -> dict[int, str]:
    """pid -> "READ"/"WRITE" of the flock locks on ``path`` (from /proc/locks)."""
    st = path.stat()
    dev = f"{os.major(st.st_dev):02x}:{os.minor(st.st_dev):02x}:{st.st_ino}"
    out = {}
    for line in Path("/proc/locks").read_text().splitlines():
        f = line.split()
        if len(f) >= 6 and f[1] == "FLOCK" and f[5] == dev:
            out[int(f[4])] = f[3]
        elif len(f) >= 7 and f[1] == "->" and f[2] == "FLOCK" and f[6] == dev:
            pass  # a waiter (we never block)
    return out


def _start(*args) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [MVTEST, *map(str, args)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def _freeze_when_holding(proc: subprocess.Popen[str], path: Path, mode: str) -> None:
    """SIGSTOP ``proc`` as soon as it holds the lock ``path`` in ``mode`` (READ/WRITE)."""
    deadline = time.monotonic() + 60
    while True:
        assert proc.poll() is None, f"ended before it was caught: {proc.communicate()}"
        assert time.monotonic() < deadline, "the lock was never taken"
        if path.exists() and _lock_holders(path).get(proc.pid) == mode:
            proc.send_signal(signal.SIGSTOP)
            return
        time.sleep(0.001)


def _finish(proc: subprocess.Popen[str]) -> tuple[int, str, str]:
    proc.send_signal(signal.SIGCONT)
    out, err = proc.communicate(timeout=300)
    return proc.returncode, out, err


def _unreduced(ref, tmp_path: Path) -> Path:
    store = tmp_path / "store"
    shutil.copytree(ref["store"], store, ignore=shutil.ignore_patterns("reduced"))
    return store


# -- the race of issue 10 ------------------------------------------------------------------------
def test_an_ingest_started_during_a_reduce_exits_3_and_the_reduce_finishes(ref, tmp_path):
    store = _unreduced(ref, tmp_path)
    red = _start("reduce", store, "--quiet")
    try:
        _freeze_when_holding(red, store / ".lock", "READ")
        live_tmp = sorted(temp_files(store))
        ing = mvtest("ingest", ref["manifest"], "--store", store, "--quiet")
        assert ing.returncode == 3
        assert one_line(ing.stderr) == (
            f"mvtest: error: store {store} is locked: another mvtest process is reading it "
            "(a reduce or a report); wait for it to finish"
        )
        assert all(p.exists() for p in live_tmp)  # the reduce's temp files are untouched
        rep = mvtest("report", store, "--out", tmp_path / "rep", "--quiet")
        assert rep.returncode == 3
        assert one_line(rep.stderr) == (
            f"mvtest: error: the reduced results of store {store} are locked by another "
            f"mvtest process (pid {red.pid}, a reduce); wait for it or remove "
            f"{store}/.lock-reduced if no such process runs"
        )
        second = mvtest("reduce", store, "--quiet")
        assert second.returncode == 3 and "locked" in one_line(second.stderr)
    finally:
        code, _out, err = _finish(red)
    assert code == 0, err
    assert reduced_tables(store / "reduced") == reduced_tables(ref["store"] / "reduced")
    again = mvtest("ingest", ref["manifest"], "--store", store, "--quiet")
    assert again.returncode == 0, again.stderr


def test_a_report_started_during_a_reduce_exits_3_naming_the_reduce(ref, tmp_path):
    store = _unreduced(ref, tmp_path)
    red = _start("reduce", store, "--quiet")
    try:
        _freeze_when_holding(red, store / ".lock-reduced", "WRITE")
        rep = mvtest("report", store, "--out", tmp_path / "rep", "--quiet")
        assert rep.returncode == 3
        assert one_line(rep.stderr) == (
            f"mvtest: error: the reduced results of store {store} are locked by another "
            f"mvtest process (pid {red.pid}, a reduce); wait for it or remove "
            f"{store}/.lock-reduced if no such process runs"
        )
    finally:
        code, _out, err = _finish(red)
    assert code == 0, err


def test_a_reduce_started_during_a_report_exits_3_and_the_report_finishes(ref, tmp_path):
    store = tmp_path / "store"
    shutil.copytree(ref["store"], store)
    rep = _start("report", store, "--out", tmp_path / "rep", "--quiet")
    try:
        _freeze_when_holding(rep, store / ".lock-reduced", "READ")
        red = mvtest("reduce", store, "--quiet", "--resolution-hz", "1")
        assert red.returncode == 3
        assert one_line(red.stderr) == (
            f"mvtest: error: the reduced results of store {store} are locked: another mvtest "
            "process is reading them (a report); wait for it to finish"
        )
    finally:
        code, _out, err = _finish(rep)
    assert code == 0, err


def test_reduce_report_and_ls_during_an_ingest(ref, tmp_path):
    store = tmp_path / "store"
    ing = _start("ingest", ref["manifest"], "--store", store, "--quiet")
    try:
        _freeze_when_holding(ing, store / ".lock", "WRITE")
        red = mvtest("reduce", store, "--quiet")
        assert red.returncode in (2, 3)  # 2: frozen before the store's marker was written
        if red.returncode == 3:
            assert one_line(red.stderr) == (
                f"mvtest: error: store {store} is locked by another mvtest process "
                f"(pid {ing.pid}); wait for it or remove {store}/.lock if no such process runs"
            )
        else:
            assert "not an mvtest store" in one_line(red.stderr)
    finally:
        code, _out, err = _finish(ing)
    assert code == 0, err
    ls = mvtest("ls", store, "--json")
    assert ls.returncode == 0 and ls.stderr == ""


def test_unsynchronised_ingests_and_reduces_never_crash(ref, tmp_path):
    # the race as a user meets it: both started together, at random offsets. Each finishes
    # correctly or is told it is locked (3); neither ever crashes.
    store = _unreduced(ref, tmp_path)
    rng = random.Random(10)
    for trial in range(6):
        if trial % 2:
            shutil.rmtree(store / "reduced", ignore_errors=True)
        red = _start("reduce", store, "--quiet")
        time.sleep(rng.uniform(0.0, 0.8))
        ing = mvtest("ingest", ref["manifest"], "--store", store, "--quiet")
        out, err = red.communicate(timeout=300)
        for code, stderr in ((red.returncode, err), (ing.returncode, ing.stderr)):
            assert code in (0, 3), (trial, code, stderr)
            if code == 3:
                assert "locked" in one_line(stderr)
            else:
                assert stderr == "", stderr
        if red.returncode == 0:
            assert reduced_tables(store / "reduced") == reduced_tables(ref["store"] / "reduced")
    final = mvtest("reduce", store, "--quiet")
    assert final.returncode == 0, final.stderr
    assert reduced_tables(store / "reduced") == reduced_tables(ref["store"] / "reduced")
    assert temp_files(store) == []


# -- the locks in-process --------------------------------------------------------------------------
def test_shared_holders_coexist_and_keep_a_writer_out(ref, tmp_path):
    store = tmp_path / "store"
    shutil.copytree(ref["store"], store)
    with Store.open(store, shared=True, results="shared"), Store.open(store, shared=True):
        with pytest.raises(StoreLockedError, match="is locked: another mvtest process is reading"):
            Store.open(store, mode="a")
        with pytest.raises(StoreLockedError, match=r"reduced results .* reading them \(a report\)"):
            Store.open(store, results="exclusive")
    with Store.open(store, results="exclusive"):
        with pytest.raises(StoreLockedError, match=r"pid \d+, a reduce"):
            Store.open(store, results="shared")
        with Store.open(store, mode="a"):  # the runs' lock is another: an ingest may run
            pass
    with Store.open(store, mode="a"):
        with pytest.raises(StoreLockedError, match=rf"pid {os.getpid()}\)"):
            Store.open(store, shared=True)


def test_a_bad_results_lock_mode_is_refused(ref):
    with pytest.raises(Exception, match="results lock must be 'shared' or 'exclusive'"):
        Store.open(ref["store"], results="both")


def test_a_forked_child_never_keeps_the_parents_lock(ref, tmp_path):
    # a pool worker outliving a killed reduce must not keep ingests out
    store = tmp_path / "store"
    shutil.copytree(ref["store"], store)
    held = Store.open(store, shared=True, results="exclusive")
    ready_r, ready_w = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: says it runs (its at-fork hooks have run), then only sleeps
        os.write(ready_w, b"1")
        time.sleep(5)
        os._exit(0)
    try:
        assert os.read(ready_r, 1) == b"1"
        held.close()
        with Store.open(store, mode="a"), Store.open(store, results="exclusive"):
            pass  # free although the child still lives
        assert os.waitpid(pid, os.WNOHANG) == (0, 0), "the child ended too early"
    finally:
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        os.close(ready_r)
        os.close(ready_w)


# -- temp files ------------------------------------------------------------------------------------
def _dead_pid() -> int:
    p = subprocess.Popen(["true"])
    p.wait()
    return p.pid


def test_temp_names_carry_pid_and_token_and_only_dead_writers_files_are_stale(tmp_path):
    final = tmp_path / "sub" / "x.h5"
    a, b = tempfiles.temp_name(final), tempfiles.temp_name(final)
    assert a != b and a.parent == final.parent
    assert tempfiles.temp_owner(a.name) == os.getpid() and tempfiles.is_temp(a.name)
    assert tempfiles.temp_owner("x.h5") is None and not tempfiles.is_temp(".x.h5")
    sleeper = subprocess.Popen(["sleep", "30"])
    try:
        dead = _dead_pid()
        (tmp_path / "sub").mkdir()
        files = {
            "mine": tmp_path / f".a.h5.tmp-{os.getpid()}-0123abcd",
            "live": tmp_path / "sub" / f".b.csv.tmp-{sleeper.pid}-89ab",
            "dead": tmp_path / "sub" / f".c.csv.tmp-{dead}-cdef0123",
            "old-style dead": tmp_path / f".d.json.tmp-{dead}",
            "not a temp": tmp_path / f"e.tmp-{dead}",
        }
        for p in files.values():
            p.write_text("x")
        assert tempfiles.clean_stale(tmp_path) == [files["old-style dead"]]
        assert tempfiles.clean_stale(tmp_path, recursive=True) == [files["dead"]]
        assert all(files[k].exists() for k in ("mine", "live", "not a temp"))
    finally:
        sleeper.kill()
        sleeper.wait()
    assert tempfiles.pid_alive(os.getpid()) and not tempfiles.pid_alive(dead)
    assert not tempfiles.pid_alive(0) and not tempfiles.pid_alive(-1)


def test_a_zombie_or_killed_writer_counts_as_gone(tmp_path):
    # A kill -9'ed reduce's pool workers are adopted by init, which may reap them seconds
    # later (about 1.6 s on the CI VM): their temp files are stale from the kill on, and the
    # re-run's cleaning must remove them (it kept them once: a flaky kill test).
    writer = subprocess.Popen(["sleep", "60"])  # a "writer" that will never rename its file
    pid = writer.pid
    try:
        assert tempfiles.pid_alive(pid)
        stale = tmp_path / f".x.h5.tmp-{pid}-0123abcd"
        stale.write_text("half")
        os.kill(pid, signal.SIGKILL)  # and not reaped (no wait) until the end: a zombie
        deadline = time.monotonic() + 10
        while Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z":
            assert time.monotonic() < deadline, "the killed child never became a zombie"
            time.sleep(0.005)
        os.kill(pid, 0)  # the pid still exists ...
        assert not tempfiles.pid_alive(pid)  # ... but the writer is gone
        assert tempfiles.clean_stale(tmp_path) == [stale]
    finally:
        writer.kill()
        writer.wait()


def test_a_stopped_writer_is_alive(tmp_path):
    # stopped (SIGSTOP, a debugger) is not dying: it may resume and rename its file
    sleeper = subprocess.Popen(["sleep", "30"])
    try:
        os.kill(sleeper.pid, signal.SIGSTOP)
        live = tmp_path / f".y.csv.tmp-{sleeper.pid}-89ab"
        live.write_text("x")
        assert tempfiles.pid_alive(sleeper.pid)
        assert tempfiles.clean_stale(tmp_path) == [] and live.exists()
    finally:
        sleeper.kill()
        sleeper.wait()


def test_each_command_cleans_its_own_stale_temp_files(ref, tmp_path):
    store = tmp_path / "store"
    shutil.copytree(ref["store"], store)
    dead = _dead_pid()
    stale = {
        "ingest": [store / "runs" / f".x.h5.tmp-{dead}-aa", store / f".campaign.json.tmp-{dead}"],
        "reduce": [
            store / "reduced" / "results" / "spectra" / f".x.h5.tmp-{dead}-bb",
            store / "reduced" / f".noise.csv.tmp-{dead}",
            store / "reduced" / f".reduce-state.json.tmp-{dead}-cc",
            tmp_path / "tables" / f".noise.csv.tmp-{dead}-dd",
        ],
        "report": [tmp_path / "rep" / "figures" / f".fig.png.tmp-{dead}-ee"],
    }
    for paths in stale.values():
        for p in paths:
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_text("half")
    assert mvtest("reduce", store, "--quiet").returncode == 0
    assert mvtest("reduce", store, "--quiet", "--out", tmp_path / "tables").returncode == 0
    assert not any(p.exists() for p in stale["reduce"])
    assert all(p.exists() for p in stale["ingest"])  # not reduce's to clean: the ingest's
    assert mvtest("ingest", ref["manifest"], "--store", store, "--quiet").returncode == 0
    assert not any(p.exists() for p in stale["ingest"])
    assert mvtest("report", store, "--out", tmp_path / "rep", "--quiet").returncode == 0
    assert not any(p.exists() for p in stale["report"])
    assert len(RUNS) == len(Store.open(store).run_ids())
