"""Full and read-only disks, and a file size limit, under ingest, reduce and report.

Each case asserts the exit code (4), the one line naming the path and the errno name, no
traceback (nor a segfault), that what was there before is intact, and that the same command
converges to a clean run once the disk has room again. The disk is a small tmpfs (the tests
run as root); where it cannot be mounted the full-disk cases use ``ulimit -f`` (RLIMIT_FSIZE)
instead, which always works, and say so.
"""

from __future__ import annotations

import shutil
import signal
from pathlib import Path

import pytest

from _env import (
    ENV_LINE,
    RUNS,
    file_size_limit,
    fill,
    mvtest,
    one_line,
    reduced_tables,
    reference,
    remount,
    report_tables,
    same_runs,
    small_disk,
    store_files,
    temp_files,
)


@pytest.fixture(scope="module")
def ref(tmp_path_factory) -> dict[str, Path]:
    return reference(tmp_path_factory.mktemp("env-disk"))


def _env_failure(res, errno_name: str, under: Path) -> str:
    """Assert ``res`` is an environment failure (4) of ``errno_name`` on a path under ``under``."""
    assert res.returncode == 4, (res.returncode, res.stderr)
    assert res.returncode not in (-signal.SIGSEGV, -signal.SIGXFSZ, 139)
    line = one_line(res.stderr)
    m = ENV_LINE.fullmatch(line)
    assert m is not None, line
    assert m["errno"] == errno_name, line
    assert Path(m["path"]).absolute().is_relative_to(under.absolute()), line
    assert ".tmp-" not in m["path"], "the line names the file, not its temp name"
    return line


def _limit_or_disk(why: str | None) -> None:
    if why is not None:
        print(f"no tmpfs ({why}): the full disk is emulated with ulimit -f (RLIMIT_FSIZE)")


# -- ingest ------------------------------------------------------------------------------------
def test_ingest_on_a_full_disk_stops_with_one_line_keeps_what_it_had_and_converges(
    ref, tmp_path: Path
):
    with small_disk(tmp_path / "disk") as why:
        _limit_or_disk(why)
        disk = tmp_path / "disk"
        store = disk / "store"
        limit = file_size_limit(40_000) if why else None  # a run file is ~100 kB
        filler = fill(disk, 350_000) if why is None else None
        first = mvtest("ingest", ref["manifest"], "--store", store, "--quiet", preexec_fn=limit)
        _env_failure(first, "EFBIG" if why else "ENOSPC", store)
        landed = same_runs(store, ref["store"])  # every run there is complete and right
        assert len(landed) < len(RUNS)
        assert temp_files(store) == []
        before = store_files(store)
        again = mvtest("ingest", ref["manifest"], "--store", store, "--quiet", preexec_fn=limit)
        _env_failure(again, "EFBIG" if why else "ENOSPC", store)
        after = store_files(store)  # the previous store's files byte for byte (a run that
        assert {k: after.get(k) for k in before} == before  # fits now may have landed)
        same_runs(store, ref["store"])
        assert temp_files(store) == []
        if filler is not None:
            filler.unlink()
        done = mvtest("ingest", ref["manifest"], "--store", store, "--json")
        assert done.returncode == 0, done.stderr
        assert same_runs(store, ref["store"]) == sorted(RUNS)


def test_ingest_past_ulimit_f_is_efbig_not_a_crash(ref, tmp_path: Path):
    # SIGXFSZ would kill the process mid-write (exit -25, a core); ignored, the write fails
    store = tmp_path / "store"
    res = mvtest("ingest", ref["manifest"], "--store", store, preexec_fn=file_size_limit(40_000))
    line = _env_failure(res, "EFBIG", store)
    assert "File too large" in line
    assert list((store / "runs").iterdir()) == []  # no partial run file, no temp file
    done = mvtest("ingest", ref["manifest"], "--store", store, "--quiet")
    assert done.returncode == 0, done.stderr
    assert same_runs(store, ref["store"]) == sorted(RUNS)


# -- reduce ------------------------------------------------------------------------------------
@pytest.mark.parametrize("jobs", ["1", "2"])
def test_reduce_on_a_full_disk_keeps_the_previous_tables_and_converges(ref, tmp_path: Path, jobs):
    with small_disk(tmp_path / "disk", "6m") as why:
        _limit_or_disk(why)
        disk = tmp_path / "disk"
        store = disk / "store"
        shutil.copytree(ref["store"], store, ignore=shutil.ignore_patterns("reduced"))
        assert mvtest("reduce", store, "--quiet", "--resolution-hz", "1").returncode == 0
        before_tables = reduced_tables(store / "reduced")
        before_state = (store / "reduced" / "reduce-state.json").read_bytes()
        # the default resolution: every run's spectra are rewritten (~190 kB each)
        if why is None:
            filler = fill(disk, 250_000)
            res = mvtest("reduce", store, "--quiet", "--jobs", jobs)
            _env_failure(res, "ENOSPC", store)
        else:
            filler = None
            res = mvtest(
                "reduce", store, "--quiet", "--jobs", jobs, preexec_fn=file_size_limit(50_000)
            )
            _env_failure(res, "EFBIG", store)
        assert reduced_tables(store / "reduced") == before_tables  # the previous tables
        assert (store / "reduced" / "reduce-state.json").read_bytes() == before_state
        assert same_runs(store, ref["store"]) == sorted(RUNS)  # the runs untouched
        assert temp_files(store) == []
        if filler is not None:
            filler.unlink()
        done = mvtest("reduce", store, "--quiet", "--jobs", jobs)
        assert done.returncode == 0, done.stderr
        assert reduced_tables(store / "reduced") == reduced_tables(ref["store"] / "reduced")
        assert temp_files(store) == []


def test_reduce_past_ulimit_f_is_efbig(ref, tmp_path: Path):
    store = tmp_path / "store"
    shutil.copytree(ref["store"], store, ignore=shutil.ignore_patterns("reduced"))
    res = mvtest("reduce", store, "--quiet", preexec_fn=file_size_limit(50_000))
    _env_failure(res, "EFBIG", store)
    assert not (store / "reduced" / "reduce-state.json").exists()
    done = mvtest("reduce", store, "--quiet")
    assert done.returncode == 0, done.stderr
    assert reduced_tables(store / "reduced") == reduced_tables(ref["store"] / "reduced")


# -- report ------------------------------------------------------------------------------------
def test_report_on_a_full_disk_stops_with_one_line_and_converges(ref, tmp_path: Path):
    # 40 MB: room for a whole report (the HTML embeds plotly.js, ~5 MB) once the filler goes
    with small_disk(tmp_path / "disk", "40m") as why:
        _limit_or_disk(why)
        disk = tmp_path / "disk"
        out = disk / "report"
        if why is None:
            filler = fill(disk, 300_000)
            res = mvtest("report", ref["store"], "--out", out, "--quiet", "--formats", "png,svg")
            _env_failure(res, "ENOSPC", out)
            filler.unlink()
        else:
            res = mvtest(
                "report", ref["store"], "--out", out, "--quiet", preexec_fn=file_size_limit(20_000)
            )
            _env_failure(res, "EFBIG", out)
        assert temp_files(out) == [] if out.exists() else True
        done = mvtest("report", ref["store"], "--out", out, "--quiet")
        assert done.returncode == 0, done.stderr
        assert report_tables(out) == report_tables(ref["report"])


def test_report_on_a_full_disk_leaves_the_previous_report_intact(ref, tmp_path: Path):
    with small_disk(tmp_path / "disk", "40m") as why:
        if why is not None:
            pytest.skip(f"no tmpfs: {why}")
        disk = tmp_path / "disk"
        out = disk / "report"
        assert mvtest("report", ref["store"], "--out", out, "--quiet").returncode == 0
        from _env import snapshot

        before = snapshot(out)
        filler = fill(disk, 300_000)
        res = mvtest("report", ref["store"], "--out", out, "--quiet", "--formats", "png,svg")
        _env_failure(res, "ENOSPC", disk)
        filler.unlink()
        assert snapshot(out) == before


# -- read-only ---------------------------------------------------------------------------------
def test_a_read_only_store_is_an_environment_error_for_writers_and_fine_for_readers(
    ref, tmp_path: Path
):
    with small_disk(tmp_path / "disk", "8m") as why:
        if why is not None:
            pytest.skip(f"a read-only disk needs a tmpfs mount (as root): {why}")
        disk = tmp_path / "disk"
        store = disk / "store"
        shutil.copytree(ref["store"], store)
        before = store_files(store)
        remount(disk, "ro")
        try:
            ing = mvtest("ingest", ref["manifest"], "--store", store, "--quiet")
            _env_failure(ing, "EROFS", store)
            red = mvtest("reduce", store, "--quiet")
            _env_failure(red, "EROFS", store)
            red_out = mvtest("reduce", ref["store"], "--quiet", "--out", disk / "tables")
            _env_failure(red_out, "EROFS", disk)
            rep_into = mvtest("report", ref["store"], "--out", disk / "rep", "--quiet")
            _env_failure(rep_into, "EROFS", disk)
            # reading an archived store on read-only media works: ls, and a report elsewhere
            ls = mvtest("ls", store, "--json")
            assert ls.returncode == 0 and ls.stderr == "", ls.stderr
            rep = mvtest("report", store, "--out", tmp_path / "rep", "--quiet")
            assert rep.returncode == 0, rep.stderr
            assert report_tables(tmp_path / "rep") == report_tables(ref["report"])
        finally:
            remount(disk, "rw")
        assert store_files(store) == before
