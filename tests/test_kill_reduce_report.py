"""kill -9 of reduce (serial and ``--jobs 2``) and report at random moments.

After each kill the store opens with every run intact, and the same command converges to a
clean run byte for byte: the reduced CSVs, and the report's tables and figure CSVs, equal
those of a reduce/report that was never interrupted; no temp file is left behind. The pool
workers of a killed ``reduce --jobs 2`` must end with it (within a few seconds).
(kill -9 of ingest: tests/test_ingest.py.)
"""

from __future__ import annotations

import contextlib
import os
import random
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest

from _env import (
    MVTEST,
    RUNS,
    mvtest,
    reduced_tables,
    reference,
    report_tables,
    same_runs,
    temp_files,
)


@pytest.fixture(scope="module")
def ref(tmp_path_factory) -> dict[str, Path]:
    return reference(tmp_path_factory.mktemp("kill"))


def _children(pid: int) -> list[int]:
    path = Path(f"/proc/{pid}/task/{pid}/children")
    try:
        return [int(c) for c in path.read_text().split()]
    except (FileNotFoundError, ProcessLookupError):
        return []


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state != "Z"


def _kill_at(args: list[str], delay_s: float) -> tuple[int | None, list[int]]:
    """Start ``mvtest ARGS``, SIGKILL it after ``delay_s``; (its return code, its children)."""
    proc = subprocess.Popen([MVTEST, *args], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + delay_s
    kids: set[int] = set()
    while time.monotonic() < deadline and proc.poll() is None:
        kids.update(_children(proc.pid))
        time.sleep(0.005)
    kids.update(_children(proc.pid))
    if proc.poll() is None:
        proc.kill()
    proc.wait(timeout=60)
    return proc.returncode, sorted(kids)


def _reap(pids: list[int]) -> None:
    for pid in pids:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_reduce_killed_at_random_moments_converges_byte_for_byte(ref, tmp_path, jobs):
    store = tmp_path / "store"
    shutil.copytree(ref["store"], store, ignore=shutil.ignore_patterns("reduced"))
    rng = random.Random(int(jobs))
    # the kill moments are fractions of a whole cold reduce of this store on this machine,
    # so they land mid-reduce however fast the machine (or mvtest) is
    scratch = tmp_path / "timing"
    shutil.copytree(ref["store"], scratch, ignore=shutil.ignore_patterns("reduced"))
    t0 = time.monotonic()
    assert mvtest("reduce", str(scratch), "--quiet", "--jobs", jobs).returncode == 0
    whole_s = time.monotonic() - t0
    killed = 0
    for trial in range(5):
        if trial >= 3:  # from nothing again: the kill may fall before any result
            shutil.rmtree(store / "reduced", ignore_errors=True)
        code, kids = _kill_at(
            ["reduce", str(store), "--quiet", "--jobs", jobs], rng.uniform(0.15, 0.85) * whole_s
        )
        _reap(kids)
        killed += code == -signal.SIGKILL
        assert code in (0, -signal.SIGKILL), code
        assert same_runs(store, ref["store"]) == sorted(RUNS)  # runs untouched
        for csv in (store / "reduced").glob("*.csv"):  # a table is old or new, never torn
            assert csv.read_text().endswith("\n")
        done = mvtest("reduce", str(store), "--quiet", "--jobs", jobs)
        assert done.returncode == 0, done.stderr
        assert reduced_tables(store / "reduced") == reduced_tables(ref["store"] / "reduced")
        left = [p.relative_to(store).as_posix() for p in temp_files(store)]
        assert left == [], f"trial {trial}: the rerun left temp files behind: {left}"
    assert killed >= 2, "too few kills landed mid-reduce to mean anything"


def test_reduce_killed_while_a_worker_writes_its_result_leaves_no_temp_file(ref, tmp_path):
    # The moment that once left a file (a flaky run of the test above): a pool worker is
    # writing reduced/results/spectra/.<run>.h5.tmp-<worker pid>-... when the reduce is
    # killed. The worker dies with it but init reaps it only seconds later; the re-run must
    # take the zombie's (or dying worker's) file for stale and remove it.
    store = tmp_path / "store"
    hits = 0
    for _attempt in range(8):
        shutil.rmtree(store, ignore_errors=True)
        shutil.copytree(ref["store"], store, ignore=shutil.ignore_patterns("reduced"))
        proc = subprocess.Popen(
            [MVTEST, "reduce", str(store), "--quiet", "--jobs", "2"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        spectra = store / "reduced" / "results" / "spectra"
        caught: list[str] = []
        deadline = time.monotonic() + 120
        while proc.poll() is None and time.monotonic() < deadline:
            with contextlib.suppress(OSError):
                caught = [
                    e.name
                    for e in os.scandir(spectra)
                    if ".tmp-" in e.name and not e.name.split(".tmp-")[1].startswith(f"{proc.pid}-")
                ]
            if caught:
                proc.kill()
                break
        if proc.poll() is None:
            proc.kill()
        proc.wait(timeout=60)
        if not caught:
            continue  # the whole reduce ran between two looks: try again
        hits += 1
        done = mvtest("reduce", str(store), "--quiet", "--jobs", "2")
        assert done.returncode == 0, done.stderr
        left = [p.relative_to(store).as_posix() for p in temp_files(store)]
        assert left == [], f"killed while a worker wrote {caught}; the rerun left {left}"
        assert reduced_tables(store / "reduced") == reduced_tables(ref["store"] / "reduced")
        if hits >= 3:
            break
    assert hits >= 1, "no kill landed while a worker wrote its result file"


def test_killed_parallel_reduce_leaves_no_worker_behind(ref, tmp_path):
    store = tmp_path / "store"
    shutil.copytree(ref["store"], store, ignore=shutil.ignore_patterns("reduced"))
    proc = subprocess.Popen(
        [MVTEST, "reduce", str(store), "--quiet", "--jobs", "2", "--chunk-samples", "4096"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    workers: list[int] = []
    try:
        deadline = time.monotonic() + 60
        while len(workers) < 2:
            assert proc.poll() is None, "the reduce ended before its workers were seen"
            assert time.monotonic() < deadline
            workers = _children(proc.pid)
            time.sleep(0.002)
        proc.kill()
        proc.wait(timeout=30)
        # the lock went with the parent even while orphaned workers live (they dropped it)
        ing = mvtest("ingest", ref["manifest"], "--store", store, "--quiet")
        assert ing.returncode == 0, ing.stderr
        deadline = time.monotonic() + 5
        while any(_alive(w) for w in workers) and time.monotonic() < deadline:
            time.sleep(0.01)
        alive = [w for w in workers if _alive(w)]
        assert alive == [], "reduce's pool workers outlive a killed parent"
    finally:
        if proc.poll() is None:
            proc.kill()
        _reap(workers)


def _report_files(out: Path) -> list[str]:
    return sorted(p.relative_to(out).as_posix() for p in out.rglob("*"))


def _leftovers(parent: Path) -> list[str]:
    """Staging folders and renamed-aside reports (``.<name>.staging-...``, ``.old-``)."""
    return sorted(p.name for p in parent.iterdir() if ".staging-" in p.name or ".old-" in p.name)


def test_report_killed_at_random_moments_converges_byte_for_byte(ref, tmp_path):
    out = tmp_path / "rep"
    rng = random.Random(7)
    killed = 0
    complete = _report_files(ref["report"])
    for trial in range(4):
        code, kids = _kill_at(
            ["report", str(ref["store"]), "--out", str(out), "--quiet"], rng.uniform(1.0, 4.0)
        )
        _reap(kids)
        killed += code == -signal.SIGKILL
        assert code in (0, -signal.SIGKILL), code
        # the report is swapped in whole: after a kill at any moment OUT is the previous
        # report or the new one, complete (no report at all only before the first one)
        if out.exists() or trial > 0:
            assert _report_files(out) == complete
            assert report_tables(out) == report_tables(ref["report"])
            assert temp_files(out) == []
        done = mvtest("report", ref["store"], "--out", out, "--quiet")
        assert done.returncode == 0, done.stderr
        assert report_tables(out) == report_tables(ref["report"])
        assert _report_files(out) == complete
        assert temp_files(out) == []
        assert _leftovers(tmp_path) == [], "the next report cleans what a killed one left"
    assert killed >= 2, "too few kills landed mid-report to mean anything"
    assert temp_files(ref["store"]) == []  # a report never writes into the store
