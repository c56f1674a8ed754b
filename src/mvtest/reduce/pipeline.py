"""``reduce_store``: every run of a store reduced (cached, in parallel if asked), then the tables.

Caching: each run's result is one file, ``spectra/<run_id>`` (arrays; attrs: the rows as
``tables_json``, ``fingerprint``, ``settings_hash``), written atomically without fsync. A run
whose store fingerprint and per-run settings hash match its cached result is not read again;
a new or changed run is reduced alone.
The campaign tables are rebuilt from the per-run results (no samples read) unless nothing at all
changed since the last reduction (same runs, fingerprints, full settings hash and model), in
which case nothing is written.

Execution: ``jobs=1`` reduces in this process; ``jobs>1`` sends batches of consecutive runs
(:func:`_batches`) to a process pool; ``scheduler`` sends the same batches as tasks to a Dask
distributed scheduler (workers must see the store's path), through a client held by a helper
process (:class:`_DaskSession`). The results are the same in every mode: a run's reduction
depends on nothing but its data, the rig and the settings. Each task
writes its runs' result files (atomically) and returns the rows only; this process writes the
campaign tables (above :data:`SPILL_MIN_RUNS` runs, from rows spilled to a temporary file).
Pool workers die with this process. Runs above :data:`STREAM_THRESHOLD_BYTES` are streamed by
default (docs/reduced.md).
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import functools
import hashlib
import io
import itertools
import json
import math
import os
import signal
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import mvtest
from mvtest.errors import MvtestError, ReduceError, StoreError
from mvtest.io.store import Store
from mvtest.io.systems import inertia_note, resolve_inertia
from mvtest.io.tempfiles import clean_stale, temp_name
from mvtest.reduce import sweeps
from mvtest.reduce.campaign import CampaignTables, build_tables, model_matcher
from mvtest.reduce.per_run import RunResult, reduce_run
from mvtest.reduce.settings import ReduceSettings
from mvtest.reduce.spill import RowStream, RunSpill
from mvtest.tables_schema import APPENDED, COLUMNS  # the tables' one declaration

_STATE = "reduce-state.json"

#: A run whose samples (float64, all channels) exceed this is streamed by default: read in
#: blocks of :data:`AUTO_CHUNK_SAMPLES` (the in-memory path needs several times the record in
#: RAM: loads, windowed segments, the spin grid's FFT). 32 MiB is e.g. 4 channels × 100 s at
#: 10 kHz; the results are the same to rounding (docs/reduced.md).
STREAM_THRESHOLD_BYTES = 32 << 20
#: Samples per block of a run streamed by default (4 channels: 8 MiB per block).
AUTO_CHUNK_SAMPLES = 1 << 18


def _chunk_for(summary: Mapping[str, Any], chunk_samples: int | None) -> int | None:
    """Block length for a run: the one asked for, else streaming above the size threshold."""
    if chunk_samples is not None:
        return int(chunk_samples)
    n = int(summary.get("n_samples", 0))
    ch = int(summary.get("n_channels", len(summary.get("channels", ())) or 1))
    return AUTO_CHUNK_SAMPLES if 8 * n * ch > STREAM_THRESHOLD_BYTES else None


#: Version of the campaign-table code; bump to rebuild every store's tables once.
TABLES_VERSION = 2  # 2: issue 8 (Table 1 by quantity, record rms, MDF = the law)

#: From this many runs on, reduce keeps the runs' rows on disk until the tables are written
#: (:mod:`mvtest.reduce.spill`; below, ~40 KiB per run in memory costs less than the file).
SPILL_MIN_RUNS = 200

#: Seconds to wait for a Dask scheduler before giving up.
DASK_CONNECT_TIMEOUT_S = 20.0

#: progress(event, done, total, run_id): event is "cached", "reduced", "failed" or "tables".
ProgressFn = Callable[[str, int, int, str], None]


@dataclass
class ReduceSummary:
    """What :func:`reduce_store` did.

    Attributes
    ----------
    runs_reduced, runs_unchanged : int
    failed : list of (run_id, message)
    out : Path
        Where the CSVs are.
    tables : CampaignTables or None
        The campaign tables (``None`` when nothing changed and nothing was rebuilt).
    tables_rebuilt : bool
    inertia : str
        The Eq. 28 inertia variant used (``system`` or ``body``; ``auto`` resolved).
    inertia_note : str
        One sentence saying which variant produced the seismic loads and why (empty for a
        campaign without a seismic rig).
    """

    runs_reduced: int
    runs_unchanged: int
    failed: list[tuple[str, str]]
    out: Path
    tables_rebuilt: bool
    tables: CampaignTables | None = None
    settings_hash: str = ""
    reduced_ids: list[str] = field(default_factory=list)
    inertia: str = ""
    inertia_note: str = ""

    def to_json(self) -> dict[str, Any]:
        """The ``mvtest reduce --json`` object (docs/reduced.md)."""
        t = self.tables.tables if self.tables else _read_back(self.out)
        return {
            "runs_reduced": self.runs_reduced,
            "runs_unchanged": self.runs_unchanged,
            "critical_speeds": [
                {
                    **{
                        k: r[k]
                        for k in ("configuration", "plane", "quantity", "critical_speed_rpm")
                    },
                    # added beside the contract's keys (a CSV of an older reduce lacks it: null)
                    "critical_speed_sigma_rpm": r.get("critical_speed_sigma_rpm", math.nan),
                    "system": r.get("system", ""),
                }
                for r in t.get("critical_speeds", [])
            ],
            "min_detectable": [
                {k: r[k] for k in ("configuration", "plane", "quantity", "speed_rpm", "amplitude")}
                | {"system": r.get("system", "")}  # added beside the contract's keys
                for r in t.get("min_detectable", [])
            ],
            "noise_rms": [
                {k: r[k] for k in ("configuration", "plane", "quantity", "rms", "unit")}
                | {"system": r.get("system", "")}
                for r in t.get("noise", [])
                if r.get("band", "all") == "all"
            ],
            "failed": [{"run_id": rid, "error": msg} for rid, msg in self.failed],
            "out": str(self.out),
            "inertia": self.inertia,
            "inertia_note": self.inertia_note,
            "warnings": [{"run_id": r, "warning": w} for r, w in self.warnings(t)],
        }

    def warnings(
        self, tables: dict[str, list[dict[str, Any]]] | None = None
    ) -> list[tuple[str, str]]:
        """``(run_id, warning)`` of every run in runs.csv (its ``warnings`` column, split).

        The stored validation warnings and reduce's own (e.g. a run's moment cross-check),
        in runs.csv order; ``tables`` are the rows already at hand (else read back).
        """
        t = (
            tables
            if tables is not None
            else (self.tables.tables if self.tables else _read_back(self.out))
        )
        return [
            (str(r["run_id"]), w)
            for r in t.get("runs", [])
            if isinstance(r.get("warnings"), str)
            for w in split_warnings(r["warnings"])
        ]


def split_warnings(text: str) -> list[str]:
    """The warnings of a runs.csv ``warnings`` cell (joined by ``;``), never split in brackets.

    >>> split_warnings("clipped (a1; a2) at 3 samples; spin 2 % off")
    ['clipped (a1; a2) at 3 samples', 'spin 2 % off']
    """
    out, depth, start = [], 0, 0
    for i, ch in enumerate(text):
        if ch in "([{":
            depth += 1
        elif ch in ")]}":
            depth = max(depth - 1, 0)
        elif ch == ";" and depth == 0:
            out.append(text[start:i])
            start = i + 1
    out.append(text[start:])
    return [w.strip() for w in out if w.strip()]


def _read_back(out: Path) -> dict[str, list[dict[str, Any]]]:
    """Rows of the CSVs already on disk (for the summary of a no-op reduction)."""
    res: dict[str, list[dict[str, Any]]] = {}
    for name in ("critical_speeds", "min_detectable", "noise", "runs"):
        path = out / f"{name}.csv"
        if path.is_file():
            with path.open(newline="", encoding="utf-8") as fh:
                res[name] = [{k: _num(v) for k, v in row.items()} for row in csv.DictReader(fh)]
    return res


def _num(v: str) -> Any:
    if v == "":
        return math.nan  # how the CSVs spell "not available"; JSON prints null
    try:
        return float(v)
    except ValueError:
        return v


# ---------------------------------------------------------------------------------------------
_WORKER_STORES: dict[str, Store] = {}  # a worker's open stores (one open per process, not task)


def _die_with_parent(parent_pid: int) -> None:
    """Make a pool worker end when the reducing process ends, even by ``kill -9``.

    A pool worker holds both ends of its task queue, so it never sees end-of-file when the
    parent dies and would linger, reducing runs nobody waits for. Linux: ask the kernel for
    SIGKILL on the parent's death (``prctl(PR_SET_PDEATHSIG)``); elsewhere: a daemon thread
    watching the parent pid. (As ingest's workers do.)
    """
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(1, signal.SIGKILL, 0, 0, 0) != 0:  # 1 = PR_SET_PDEATHSIG
            raise OSError(ctypes.get_errno(), "prctl failed")
    except (OSError, AttributeError):

        def watch() -> None:
            while os.getppid() == parent_pid:
                time.sleep(0.5)
            os._exit(1)

        threading.Thread(target=watch, daemon=True).start()
    if os.getppid() != parent_pid:  # the parent died before we asked
        os._exit(1)


def _worker_init(parent_pid: int) -> None:
    _die_with_parent(parent_pid)
    _WORKER_STORES.clear()  # a forked worker must not share the parent's open HDF5 handles


def _task(
    root: str,
    run_id: str,
    settings: ReduceSettings,
    rig: Mapping[str, Any],
    chunk_samples: int | None,
    fingerprint: str | None = None,
    run_hash: str | None = None,
) -> RunResult | tuple[str, str]:
    """One run: a result, or ``(run_id, message)`` for a user-facing failure.

    With ``run_hash`` the result is also saved here (``spectra/<run_id>``: workers write their
    own result files, atomically, so the calling process only receives the rows) and returned
    without its spectra.
    """
    try:
        store = _WORKER_STORES.get(root)
        if store is None:
            store = _WORKER_STORES[root] = Store.open(root, mode="r")
        res = reduce_run(
            store, run_id, settings, rig, chunk_samples=chunk_samples, fingerprint=fingerprint
        )
    except MvtestError as exc:
        return (run_id, str(exc))
    if run_hash is not None and (fingerprint is None or res.fingerprint == fingerprint):
        # (a run that changed while it was read is not cached: the caller reports it)
        _save(store, res, run_hash)
        # the spectra are on disk: the tables read them back when they need them, so neither
        # the pipe nor the caller's memory carries them
        res.spectra = {}
    return res


def _task_batch(
    root: str,
    items: list[tuple[str, int | None, str | None]],
    settings: ReduceSettings,
    rig: Mapping[str, Any],
    run_hash: str | None = None,
) -> list[RunResult | tuple[str, str]]:
    """:func:`_task` for several runs ``(run_id, chunk_samples, fingerprint)``: one round trip.

    A pool future or a Dask task costs a fixed few hundred microseconds to a few milliseconds
    of (mostly serial) scheduling, pickling and messaging; a short run's reduction is of the
    same order, so runs travel in small batches (:func:`_batches`). Each run's result file is
    still written as soon as that run is reduced.
    """
    with _heap_for_batch():
        return [_task(root, rid, settings, rig, ch, fp, run_hash) for rid, ch, fp in items]


#: glibc ``mallopt`` parameters (malloc.h).
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
#: glibc's own ceiling of its adaptive mmap threshold on 64-bit (DEFAULT_MMAP_THRESHOLD_MAX).
_ADAPTIVE_MMAP_MAX = 32 << 20


@contextlib.contextmanager
def _heap_for_batch() -> Iterator[None]:
    """The adaptive heap of glibc while a batch runs in a process with fixed thresholds.

    A Dask nanny starts its workers with ``MALLOC_TRIM_THRESHOLD_=65536`` (to hand memory
    back to the OS). A fixed threshold also turns off glibc's adaptive mmap threshold, so
    every array above 128 KiB is a fresh ``mmap`` and its pages are faulted in again each
    time: reduce's per-run temporaries (segments, spectra, design matrices) then cost ~30 %
    more CPU (benchmarks/bench_reduce.py ``--cases jobs``: ``--jobs 2`` with that variable
    set, 4.9 s against 3.8 s). For the batch the thresholds are those glibc adapts up to
    (32 MiB); after it, the process' own ones again and a ``malloc_trim``, so between
    batches the worker holds no more than before. Elsewhere (no such variable, not glibc)
    nothing is done.
    """
    trim = os.environ.get("MALLOC_TRIM_THRESHOLD_")
    libc = _glibc() if trim else None
    if libc is None:
        yield
        return
    mmap_default = int(os.environ.get("MALLOC_MMAP_THRESHOLD_", 128 << 10))
    libc.mallopt(_M_MMAP_THRESHOLD, _ADAPTIVE_MMAP_MAX)
    libc.mallopt(_M_TRIM_THRESHOLD, 2 * _ADAPTIVE_MMAP_MAX)
    try:
        yield
    finally:
        with contextlib.suppress(ValueError):
            libc.mallopt(_M_TRIM_THRESHOLD, int(trim))
        libc.mallopt(_M_MMAP_THRESHOLD, mmap_default)
        libc.malloc_trim(0)


def _glibc() -> Any:
    """The C library if it is glibc (has ``mallopt`` and ``malloc_trim``), else None."""
    try:
        import ctypes

        libc = ctypes.CDLL(None)
        libc.mallopt, libc.malloc_trim  # noqa: B018 (glibc only)
    except (OSError, AttributeError):
        return None
    return libc


#: At most this many runs per pool or Dask task; fewer when there are few runs per worker.
MAX_BATCH_RUNS = 8


def _batches(todo: list[str], workers: int) -> list[list[str]]:
    """``todo`` cut into consecutive batches of runs for ``workers`` workers.

    At least 4 batches per worker (load balance) and at most :data:`MAX_BATCH_RUNS` runs in
    each (an interrupt cancels the batches still queued; a batch under way finishes its run).
    """
    size = max(1, min(MAX_BATCH_RUNS, len(todo) // (4 * max(1, workers))))
    return [todo[i : i + size] for i in range(0, len(todo), size)]


#: Pause the Dask workers' statistical profiler while reduce's tasks run (then resume it):
#: sampling every thread's stack every 10 ms cost ~8 % of the workers' CPU on these tasks of
#: a few tens of milliseconds per run (benchmarks/bench_reduce.py; docs/reduced.md).
DASK_PAUSE_PROFILER = True

_PROFILER_CALLBACKS = ("profile", "profile-cycle")


def _prepare_worker(pause: bool, dask_worker: Any = None) -> list[str]:
    """On a Dask worker (``Client.run``): pause or resume its profiler; what was paused.

    Being called imports this module there, so a worker's first batch does not also pay for
    importing mvtest's reduction (numpy, h5py, the dsp): the session runs it at connection,
    while the client still lists the runs.
    """
    if dask_worker is None:
        return []
    callbacks = getattr(dask_worker, "periodic_callbacks", {})
    if pause:
        paused = [n for n in _PROFILER_CALLBACKS if n in callbacks and callbacks[n].is_running()]
        for n in paused:
            callbacks[n].stop()
        dask_worker._mvtest_paused_profiler = paused
        return paused
    paused = getattr(dask_worker, "_mvtest_paused_profiler", [])
    for n in paused:
        if n in callbacks and not callbacks[n].is_running():
            callbacks[n].start()
    dask_worker._mvtest_paused_profiler = []
    return paused


class _DaskSession:
    """A Dask client to ``address``, held by a helper process started with the reduce.

    The client lives in a child process (:func:`_dask_client_process`; forked where the
    platform can): importing ``distributed`` (~0.25 s of CPU) and connecting then run on
    another core, beside this process' listing of the runs, instead of taking turns with it
    for the GIL as a thread of this process did; its event loop and, at the end, the
    interpreter's teardown of ``distributed`` stay off this process as well (a local 2-worker
    cluster, 300 runs of 10 s: 4.24 s -> 3.64 s per reduce, docs/reduced.md). The
    batches go to it over a pipe and their results come back as the tasks finish.
    :meth:`client` waits for the connection and raises its error (``ReduceError``: no
    ``distributed``, scheduler not reached); a reduction with nothing to reduce never asks,
    so never fails for it. :meth:`close` has the workers' profilers resumed and the client
    closed; the helper dies with this process.
    """

    def __init__(self, address: str):
        import multiprocessing as mp

        self.address = address
        self.n_workers = 0
        self._error: BaseException | None = None
        self._ready = self._finished = False
        self._conn, child = mp.Pipe()
        args = (address, child, os.getpid(), DASK_CONNECT_TIMEOUT_S, DASK_PAUSE_PROFILER)
        self._proc: Any
        if _fork_is_safe():
            self._proc = mp.get_context("fork").Process(
                target=_dask_client_process, args=(*args, True), name="mvtest-dask", daemon=True
            )
            self._proc.start()
            child.close()
        else:  # the same helper as a thread of this process (``distributed`` imported already)
            self._proc = threading.Thread(
                target=_dask_client_process, args=(*args, False), name="mvtest-dask", daemon=True
            )
            self._proc.start()

    def client(self) -> _DaskSession:
        """The session, once connected (waits for the connection); raises its error."""
        if not self._ready and self._error is None:
            try:
                msg = self._conn.recv()
            except (EOFError, OSError):
                msg = ("error", ReduceError(f"Dask client for {self.address} ended unexpectedly"))
            if msg[0] == "ready":
                self._ready, self.n_workers = True, int(msg[1])
            else:
                self._error = msg[1]
        if self._error is not None:
            raise self._error
        return self

    def map(
        self, keys: list[str], root: str, items: list[Any], kwargs: dict[str, Any]
    ) -> Iterator[Any]:
        """The results of ``_task_batch(root, batch, **kwargs)``, batch by batch as they end.

        Each batch of ``items`` is a task named by its ``keys`` entry.
        """
        try:
            self._conn.send(("map", keys, root, items, kwargs))
        except OSError:
            raise ReduceError(
                f"the Dask client for {self.address} ended before the batches did"
            ) from None
        for _ in keys:  # one message per batch
            try:
                kind, value = self._conn.recv()
            except (EOFError, OSError):
                raise ReduceError(
                    f"the Dask client for {self.address} ended before the batches did"
                ) from None
            if kind == "raise":
                raise value
            yield value

    def finish(self) -> None:
        """Ask the helper to resume the profilers and close the client; do not wait."""
        if not self._finished:
            self._finished = True
            with contextlib.suppress(OSError, ValueError):
                self._conn.send(("close",))  # a batch under way: the helper stops after it

    def close(self) -> None:
        """:meth:`finish`, and wait for the helper to end (idempotent).

        A helper still connecting (the session was never asked for its client: nothing to
        reduce) is not waited for: it ends by itself once connected (the closed pipe), with
        the profilers resumed and its client closed.
        """
        proc, self._proc = self._proc, None
        if proc is None:
            return
        try:
            self.finish()
            if self._ready:
                proc.join(DASK_CLOSE_TIMEOUT_S)
                if proc.is_alive() and hasattr(proc, "kill"):
                    # e.g. a long batch under way: the scheduler drops a lost client's tasks
                    proc.kill()
                    proc.join()
        finally:
            self._conn.close()


def _fork_is_safe() -> bool:
    """Whether the Dask client's helper can be a forked child of this process.

    Linux only (fork is the platform's way there), and only from a process without other
    threads and without ``distributed`` loaded: a fork copies its event loops and pools
    without their threads. Otherwise the helper is a thread (``distributed`` imported
    already costs nothing to import again).
    """
    import sys

    return (
        sys.platform.startswith("linux")
        and threading.active_count() == 1
        and "distributed" not in sys.modules
    )


#: Seconds :meth:`_DaskSession.close` waits for the client's helper to finish (after that it
#: is killed: the scheduler releases its queued tasks; a paused profiler stays paused).
DASK_CLOSE_TIMEOUT_S = 10.0


def _send_exc(conn: Any, tag: str, exc: BaseException) -> None:
    """Send ``(tag, exc)``; an exception that does not pickle goes as a ReduceError."""
    import pickle

    try:
        conn.send((tag, exc))
    except (pickle.PicklingError, TypeError, AttributeError):
        conn.send((tag, ReduceError(f"Dask: {type(exc).__name__}: {exc}")))


def _dask_client_process(
    address: str, conn: Any, parent_pid: int, timeout_s: float, pause: bool, child: bool
) -> None:
    """The client's helper (:class:`_DaskSession`): connect, then run the batches it is sent.

    ``child``: a forked process (dies with ``parent_pid``, ignores Ctrl-C: the reducing
    process handles it and closes the session); else a thread of the reducing process.
    """
    if child:
        _die_with_parent(parent_pid)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        client = _dask_connect(address, timeout_s)
    except BaseException as exc:  # e.g. a malformed address: raised where it is used
        _send_exc(conn, "error", exc)
        if not child:
            conn.close()
        return
    try:
        with contextlib.suppress(Exception):  # an unprepared worker still runs the tasks
            client.run(_prepare_worker, pause)
        try:
            conn.send(("ready", len(client.scheduler_info().get("workers", {}))))
        except OSError:
            return  # the reduce ended meanwhile
        try:
            _dask_serve(client, conn)
        except Exception as exc:  # e.g. the scheduler lost: the reduce raises it
            with contextlib.suppress(OSError):
                _send_exc(conn, "raise", exc)
    finally:
        try:
            if pause:
                with contextlib.suppress(Exception):
                    client.run(_prepare_worker, False)
        finally:
            client.close()
            if not child:
                conn.close()


def _dask_connect(address: str, timeout_s: float) -> Any:
    try:
        from distributed import Client
    except ImportError:
        raise ReduceError(
            "--scheduler needs dask.distributed (pip install 'mvtest[dask]')"
        ) from None
    try:
        return Client(address, timeout=f"{timeout_s}s")
    except (OSError, TimeoutError) as exc:
        raise ReduceError(f"cannot reach the Dask scheduler {address}: {exc}") from None


def _dask_serve(client: Any, conn: Any) -> None:
    """Run each ``("map", keys, root, items, kwargs)`` received; send each batch's results."""
    from distributed import as_completed

    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return  # the reducing process is gone
        if msg[0] != "map":
            return  # "close"
        _, keys, root, items, shared = msg
        # one graph for all the batches (Client.map): one message and one scheduler update
        # instead of one per batch; the shared arguments ride once in the function
        futures = client.map(
            functools.partial(_task_batch, root, **shared), items, key=keys, pure=False
        )
        done = as_completed(futures, with_results=True, raise_errors=False)
        del futures
        for fut, res in done:
            if fut.status != "finished":
                # an error: res is the task's (type, exception, traceback); a cancelled task
                # (its worker or the scheduler lost) has no result to give
                exc = res[1] if fut.status == "error" and isinstance(res, tuple) else None
                _send_exc(
                    conn,
                    "raise",
                    exc or ReduceError(f"Dask task {fut.key} {fut.status}: no result"),
                )
                return
            fut.release()  # a batch consumed is released: the workers do not hold every result
            conn.send(("result", res))
            if conn.poll():  # closed meanwhile (an interrupt): the batches left are dropped
                return


def _cached(
    store: Store, run_id: str, fingerprint: str, run_hash: str, have: set[str]
) -> RunResult | None:
    key = f"spectra/{run_id}"
    if key not in have:
        return None
    try:
        attrs = store.read_result_attrs(key)  # the attribute alone: no array is read
    except (StoreError, OSError, ValueError, KeyError):
        return None
    if attrs.get("fingerprint") != fingerprint or attrs.get("settings_hash") != run_hash:
        return None
    try:
        tables = json.loads(attrs["tables_json"])
    except (KeyError, TypeError, ValueError):
        return None
    if sweeps.cache_needs_arrays(tables.get("sweep")):  # a sweep's float columns: arrays
        try:
            arrays, _ = store.read_result(key)
            tables["sweep"] = sweeps.cache_decode(tables["sweep"], arrays)
        except (StoreError, OSError, ValueError, KeyError, TypeError):
            return None
    return RunResult.from_cache(run_id, fingerprint, tables)


def _share_strings(res: RunResult, strings: dict[str, str]) -> RunResult:
    """``res`` with every string value of its rows replaced by one shared object per value.

    The rows are what reduce holds of every run until the tables are written; decoded from
    JSON or unpickled, each row carries its own copies of the run id, system, configuration,
    plane, quantity, unit … (about 40 % of a seismic spin run's ~60 KiB of rows). The values,
    and so the tables, are unchanged.
    """

    def share(d: dict[str, Any]) -> dict[str, Any]:
        return {k: strings.setdefault(v, v) if type(v) is str else v for k, v in d.items()}

    res.row = share(res.row)
    res.harmonics = [share(h) for h in res.harmonics]
    res.band_rms = [share(b) for b in res.band_rms]
    res.peaks = [share(p) for p in res.peaks]
    return res


def _save(store: Store, res: RunResult, run_hash: str) -> None:
    # One file per run, replaced atomically (a crash leaves the old result or the new one).
    # Not fsync'd: a derived result lost to a power cut is simply reduced again, and two
    # fsyncs per run were most of reduce's cost (benchmarks/bench_reduce.py). The rows go in
    # as one JSON string: thousands of small values would each be an attribute.
    # A sweep's float columns go in as arrays (sweeps.cache_encode): ~10^5 floats spelled in
    # JSON were most of its cost.
    tables, arrays = res.tables(), res.spectra
    if res.sweep:
        tables["sweep"], extra = sweeps.cache_encode(res.sweep)
        arrays = {**arrays, **extra}
    store.write_result(
        f"spectra/{res.run_id}",
        arrays,
        {
            **res.spectra_attrs,
            "fingerprint": res.fingerprint,
            "settings_hash": run_hash,
            "tables_json": json.dumps(tables, allow_nan=True),
        },
        durable=False,
    )


def _execute(
    root: Path,
    todo: list[str],
    settings: ReduceSettings,
    rig: Mapping[str, Any],
    chunks: Mapping[str, int | None],
    jobs: int,
    scheduler: _DaskSession | None,
    fps: Mapping[str, str],
    run_hash: str,
) -> Iterator[RunResult | tuple[str, str]]:
    if not todo:
        return
    if scheduler is not None:
        session = scheduler.client()  # the connection (made meanwhile), or its error
        batches = _batches(todo, max(1, session.n_workers))
        # results as the batches finish; a batch consumed is released on the cluster
        for batch_results in session.map(
            [f"mvtest-reduce-{b[0]}-{len(b)}-{os.getpid()}" for b in batches],
            str(root),
            [[(rid, chunks[rid], fps[rid]) for rid in batch] for batch in batches],
            {"settings": settings, "rig": dict(rig), "run_hash": run_hash},
        ):
            yield from batch_results
        session.finish()  # the helper closes the client while this process writes the tables
        return
    if jobs <= 1 or len(todo) == 1:
        try:
            for rid in todo:
                yield _task(str(root), rid, settings, rig, chunks[rid], fps[rid], run_hash)
        finally:
            for st in _WORKER_STORES.values():
                st.close()
            _WORKER_STORES.clear()
        return
    workers = min(jobs, len(todo))
    pool = ProcessPoolExecutor(
        max_workers=workers, initializer=_worker_init, initargs=(os.getpid(),)
    )
    try:
        futs = [
            pool.submit(
                _task_batch,
                str(root),
                [(rid, chunks[rid], fps[rid]) for rid in batch],
                settings,
                dict(rig),
                run_hash,
            )
            for batch in _batches(todo, workers)
        ]
        for fut in as_completed(futs):
            yield from fut.result()
    finally:
        # an error or an interrupt: drop the queued runs instead of reducing them all first
        pool.shutdown(wait=True, cancel_futures=True)


def reduce_store(
    store_path: str | os.PathLike[str],
    *,
    settings: ReduceSettings | None = None,
    out_dir: str | os.PathLike[str] | None = None,
    model_config: str | os.PathLike[str] | None = None,
    jobs: int = 1,
    scheduler: str | None = None,
    chunk_samples: int | None = None,
    progress: ProgressFn | None = None,
) -> ReduceSummary:
    """Reduce every run of a store and write the campaign tables.

    Parameters
    ----------
    store_path : path-like
        An mvtest store (``mvtest ingest``).
    settings : ReduceSettings, optional
        What to compute (defaults: :class:`ReduceSettings`).
    out_dir : path-like, optional
        Where the CSVs go; default ``STORE/reduced``. Arrays always go to the store's results.
    model_config : path-like, optional
        A wheel config: Campbell test points are matched to its modes.
    jobs : int
        Worker processes for the per-run reductions (1: this process).
    scheduler : str, optional
        Address of a Dask distributed scheduler (``tcp://host:8786``); overrides ``jobs``.
    chunk_samples : int, optional
        Read runs in blocks of this many samples (bounded memory); default: whole runs,
        except runs above :data:`STREAM_THRESHOLD_BYTES`, read in blocks of
        :data:`AUTO_CHUNK_SAMPLES`.
    progress : callable, optional
        ``progress(event, done, total, run_id)``.

    Returns
    -------
    ReduceSummary

    Raises
    ------
    StoreError
        Not a store.
    ReduceError
        Bad options, no runs, every run failed, or the model cannot be used.
    """
    settings = settings or ReduceSettings()
    if jobs < 1:
        raise ReduceError(f"--jobs must be >= 1, got {jobs}")
    if chunk_samples is not None and chunk_samples < 1:
        raise ReduceError(f"--chunk-samples must be >= 1, got {chunk_samples}")
    # the Dask client (import of distributed, connection, workers' warm-up) is made in a
    # thread while this process checks the options and lists the runs: it was serial before
    session = _DaskSession(scheduler) if scheduler else None
    try:
        return _reduce_store(
            store_path, settings, out_dir, model_config, jobs, session, chunk_samples, progress
        )
    finally:
        if session is not None:
            session.close()


def _reduce_store(
    store_path, settings, out_dir, model_config, jobs, scheduler, chunk_samples, progress
):
    if model_config is not None:
        _file_hash(model_config)  # fail before any run is read
        model_matcher(str(model_config))  # a config that does not load: nothing written
    # The store lock shared (no ingest writes the runs meanwhile, none starts: exit code 3),
    # reduced/ exclusive (one reduce at a time; no report reads half-rewritten results).
    store = Store.open(store_path, mode="r", shared=True, results="exclusive")
    try:
        _check_out(store, out_dir)
        return _reduce(
            store,
            settings,
            out_dir,
            model_config,
            jobs,
            scheduler,
            chunk_samples,
            progress or (lambda *a: None),
        )
    finally:
        store.close()


def _check_out(store: Store, out_dir: str | os.PathLike[str] | None) -> None:
    """Refuse an unusable ``--out`` and an unwritable store before any run is read.

    Creates ``reduced/`` (and ``out_dir``) now, so a read-only store or a full disk fails
    here, as one line with nothing written; removes the stale temp files of killed reduces in
    ``out_dir`` (``reduced/`` is cleaned when its lock is taken).
    """
    out = Path(out_dir) if out_dir is not None else store.reduced_dir
    for d in (store.reduced_dir, out):
        if d.exists() and not d.is_dir():
            raise ReduceError(f"--out {d} exists and is not a directory")
    for d in (store.reduced_dir, out):
        try:
            d.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            from mvtest.errors import environment_failure

            env = environment_failure(exc, d)
            if env is not None:
                raise env from None
            raise ReduceError(f"--out {d}: cannot create the directory ({exc.strerror})") from None
        if not os.access(d, os.W_OK):
            import errno

            from mvtest.errors import EnvironmentFailure

            ro = os.statvfs(d).f_flag & os.ST_RDONLY
            raise EnvironmentFailure(d, errno.EROFS if ro else errno.EACCES)
    clean_stale(out)


def _reduce(store, settings, out_dir, model_config, jobs, scheduler, chunk_samples, progress):
    # a damaged entry of runs/ (stray file, broken symlink, foreign or truncated HDF5) fails
    # alone; the other runs are reduced. The readable runs come from the store index (one stat
    # per run), not by opening every run file; the index leaves damaged files out, and each
    # of those is asked for its fingerprint once, for its own message.
    damaged = store.damaged_runs(open_files=False)
    summaries = store.run_summaries()
    fingerprints = {rid: str(sm["fingerprint"]) for rid, sm in summaries.items()}
    for rid in store.run_ids():
        if rid in fingerprints or rid in damaged:
            continue
        try:
            fingerprints[rid] = store.fingerprint(rid)
        except StoreError as exc:
            damaged[rid] = str(exc)
    run_ids = sorted(fingerprints)
    # a run the index could not summarise but whose file reads: its summary from the file
    infos = {rid: summaries[rid] if rid in summaries else store.run_info(rid) for rid in run_ids}
    chunks = {rid: _chunk_for(infos[rid], chunk_samples) for rid in run_ids}
    del summaries, infos  # ~1-4 KiB per run, not needed further (nor the store's copy)
    store.forget_index()
    if not run_ids:
        raise ReduceError(
            f"store {store.root} holds no runs (run `mvtest ingest` first)"
            if not damaged
            else f"store {store.root} holds no readable run; first: {next(iter(damaged.values()))}"
        )
    rig = store.campaign().get("rig", {})
    # "auto" becomes the campaign's variant before anything is hashed: a cached result always
    # names the variant that made it, and the settings result records the one used.
    note = inertia_note(settings.inertia, rig)
    settings = dataclasses.replace(settings, inertia=resolve_inertia(settings.inertia, rig))
    out = Path(out_dir) if out_dir is not None else store.reduced_dir
    run_hash = settings.run_hash()
    total = len(run_ids)
    # above SPILL_MIN_RUNS runs, each run's rows go to a temporary file as the run finishes
    # (reduce.spill): what is held per run is its runs.csv row (flat memory)
    with (
        RunSpill(store.reduced_dir)
        if total >= SPILL_MIN_RUNS
        else contextlib.nullcontext() as spill
    ):
        return _reduce_runs(
            store,
            settings,
            out,
            model_config,
            jobs,
            scheduler,
            progress,
            run_ids,
            fingerprints,
            damaged,
            chunks,
            rig,
            note,
            run_hash,
            spill,
        )


def _reduce_runs(
    store,
    settings,
    out,
    model_config,
    jobs,
    scheduler,
    progress,
    run_ids,
    fingerprints,
    damaged,
    chunks,
    rig,
    note,
    run_hash,
    spill,
):
    total = len(run_ids)

    def keep(res: RunResult) -> Any:
        if spill is None:
            return _share_strings(res, strings)
        res.row = {k: strings.setdefault(v, v) if type(v) is str else v for k, v in res.row.items()}
        return spill.add(res)

    results: dict[str, Any] = {}
    strings: dict[str, str] = {}  # one object per distinct string of the rows
    todo = []
    have = set(store.result_keys("spectra/"))
    for rid in run_ids:
        cached = _cached(store, rid, fingerprints[rid], run_hash, have)
        if cached is None:
            todo.append(rid)
        else:
            results[rid] = keep(cached)
            progress("cached", len(results), total, rid)
    failed: list[tuple[str, str]] = sorted(damaged.items())
    reduced: list[str] = []
    for res in _execute(
        store.root, todo, settings, rig, chunks, jobs, scheduler, fingerprints, run_hash
    ):
        if isinstance(res, tuple):
            failed.append(res)
            progress("failed", len(results) + len(failed), total, res[0])
            continue
        if res.fingerprint != fingerprints[res.run_id]:
            # the run changed while we read it: keep this result out of the cache
            failed.append(
                (res.run_id, f"run {res.run_id} changed during the reduction; reduce again")
            )
            continue
        # saved by the task, spectra dropped; the rows' strings shared (memory per run)
        results[res.run_id] = keep(res)
        reduced.append(res.run_id)
        progress("reduced", len(results) + len(failed), total, res.run_id)
    if not results:
        raise ReduceError(
            f"store {store.root}: no run could be reduced; first failure: "
            f"{failed[0][1] if failed else 'none'}"
        )
    model_hash = _file_hash(model_config) if model_config else ""
    state = {
        "mvtest_version": mvtest.__version__,
        "tables_version": TABLES_VERSION,
        "settings_hash": settings.full_hash(),
        "model": model_hash,
        "runs": {rid: fingerprints[rid] for rid in sorted(results)},
        "out": _out_label(out, store.root),
        # the runs that failed, with their messages: the report lists them (docs/reduced.md)
        "failed": dict(sorted(failed)),
    }
    state_path = store.reduced_dir / _STATE
    outputs_exist = all((out / f"{n}.csv").is_file() for n in COLUMNS)
    if not reduced and outputs_exist and _read_state(state_path) == state:
        return ReduceSummary(
            0,
            len(results),
            failed,
            out,
            False,
            None,
            run_hash,
            inertia=settings.inertia,
            inertia_note=note,
        )
    model = model_matcher(str(model_config)) if model_config else None

    def spectra(rid: str) -> tuple[dict, dict]:
        # read back on demand, never kept: flat memory whatever the number of runs
        return store.read_result(f"spectra/{rid}")

    tables = build_tables(list(results.values()), spectra, settings, model)
    progress("tables", total, total, "")
    out.mkdir(parents=True, exist_ok=True)
    for name, rows in tables.tables.items():
        _write_csv_if_changed(
            out / f"{name}.csv", rows, COLUMNS.get(name, ()), APPENDED.get(name, ())
        )
        if isinstance(rows, RowStream):  # its source (the spill) goes: read the CSV from now on
            rows.detach(out / f"{name}.csv")
    # the campaign arrays: written, then made durable together (one batched fsync pass)
    store.write_results(tables.arrays.items())
    store.write_result(
        "settings",
        {},
        {
            **settings.as_dict(),
            "settings_hash": run_hash,
            "full_hash": settings.full_hash(),
            "run_dict": settings.run_dict(),
            "model_config": str(model_config or ""),
        },
    )
    _write_state(state_path, state)
    return ReduceSummary(
        len(reduced),
        len(results) - len(reduced),
        failed,
        out,
        True,
        tables,
        run_hash,
        reduced,
        inertia=settings.inertia,
        inertia_note=note,
    )


# ---------------------------------------------------------------------------------------------
def _out_label(out: Path, root: Path) -> str:
    """The CSV directory, relative to the store when inside it (a moved store stays a no-op)."""
    out_abs = out.absolute()
    try:
        return "STORE/" + out_abs.relative_to(root.absolute()).as_posix()
    except ValueError:
        return str(out_abs)


def _file_hash(path: str | os.PathLike[str]) -> str:
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError as exc:
        raise ReduceError(f"model config {path}: cannot be read ({exc.strerror})") from None


def _read_state(path: Path) -> dict[str, Any] | None:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def _write_state(path: Path, state: Mapping[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    _replace_text(path, json.dumps(state, sort_keys=True, indent=1))


def _replace_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically; the temp file is removed if the write fails."""
    tmp = temp_name(path)
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def _fmt(v: Any) -> str:
    t = type(v)
    if t is str:  # fast paths of the two common cells (thousands of rows): same text
        return v
    if t is float:
        return repr(v) if v - v == 0.0 else ""  # v − v is nan for nan and ±inf
    if isinstance(v, bool | np.bool_):
        return "true" if v else "false"
    if isinstance(v, float | np.floating):
        return "" if not math.isfinite(float(v)) else repr(float(v))
    if v is None:
        return ""
    return str(v)


def _keys(rows: Iterable[Mapping[str, Any]]) -> set[str]:
    """Every key of the rows (a set updated row by row: its keys at C speed, no row held)."""
    out: set[str] = set()
    for r in rows:
        out.update(r)
    return out


def csv_text(
    rows: list[Mapping[str, Any]], columns: tuple[str, ...], appended: tuple[str, ...] = ()
) -> str:
    """Rows as CSV text: the contract's columns, further keys (sorted), then ``appended``.

    ``appended`` (:data:`APPENDED`) are the columns added to a contract after its existing
    ones; only those present in the rows are written.
    """
    present = _keys(rows)
    last = [c for c in appended if c in present and c not in columns]
    extra = sorted(present - set(columns) - set(last))
    cols = list(columns) + extra + last
    return _csv_lines(rows, cols, header=True)


def _csv_lines(
    rows: Iterable[Mapping[str, Any]],
    cols: list[str] | tuple[str, ...],
    *,
    header: bool,
    memo: dict[str, dict[float, str] | None] | None = None,
) -> str:
    r"""The CSV text of ``rows`` (the ``cols`` header line first if ``header``), as csv.writer.

    The two common cells (str, float) are formatted inline, as :func:`_fmt` does (a call per
    cell was most of the time of the campaign tables, ~10^5 cells). A line none of whose cells
    needs quoting (no comma, quote or line break: what the checks on its joined text show)
    is joined directly; any other line goes through ``csv.writer`` (excel dialect, ``\n``
    line ends): the same text, without the writer's per-cell work on the ~10^5 plain cells.
    ``memo`` (column → float → text, kept by the caller from block to block): the texts of
    a column's repeated floats (:func:`_column_text`).
    """
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    out: list[str] = []
    ncomma = len(cols) - 1

    def emit(cells: Sequence[str]) -> None:
        line = ",".join(cells)
        if (
            ncomma > 0  # a lone empty field is written as ""
            and line.count(",") == ncomma
            and '"' not in line
            and "\n" not in line
            and "\r" not in line
        ):
            out.append(line)
        else:  # a cell to quote: the writer's own text
            w.writerow(cells)
            out.append(buf.getvalue()[:-1])
            buf.seek(0)
            buf.truncate()

    if header:
        emit(list(cols))
    rows = rows if isinstance(rows, list) else list(rows)
    if rows:
        # column by column: each cell's value and text by C-level maps where a column is all
        # str or all finite float (a sweep's tables: ~10^6 cells), per cell otherwise
        get = (
            (lambda c: list(map(dict.get, rows, itertools.repeat(c))))
            if all(type(r) is dict for r in rows)
            else (lambda c: [r.get(c) for r in rows])
        )
        memo = {} if memo is None else memo
        texts = [_column_text(get(c), memo, c) for c in cols]
        if ncomma > 0 and not any(_needs_quoting(t) for t in texts):
            out.extend(map(",".join, zip(*texts, strict=True)))  # no cell to quote: joined
        else:
            for cells in zip(*texts, strict=True):
                emit(cells)
        if not cols:  # (no column: an empty line per row, as the writer gives)
            for _ in rows:
                emit(())
    out.append("")
    return "\n".join(out)


def _needs_quoting(texts: list[str]) -> bool:
    """Whether a cell of the column holds a comma, quote or line break (csv.writer quotes it)."""
    joined = "".join(texts)
    return "," in joined or '"' in joined or "\n" in joined or "\r" in joined


#: Distinct floats a column's text memo holds at most (its strings: a few MB).
CSV_MEMO_VALUES = 10_000


def _column_text(col: list[Any], memo: dict[str, dict[float, str] | None], name: str) -> list[str]:
    """:func:`_fmt` of every cell of one column (the same text), a column of one type at once.

    An all-float column whose values repeat (a sweep's block times and speeds, once per load,
    order and method) has each value's text made once: ``memo[name]``, carried from block to
    block, until it would hold :data:`CSV_MEMO_VALUES` values or a block after the first
    brings mostly new ones (then ``None``: that column's values are new each time, e.g.
    amplitudes). Never with a zero in the column: 0.0 and −0.0 are one key but two texts.
    """
    types = set(map(type, col))
    if types == {str}:
        return col
    if types == {float} and all(map(math.isfinite, col)):
        text = memo.get(name, {})
        if text is not None:
            distinct = set(col)
            new = distinct.difference(text)
            if (
                (not text or 2 * len(new) < len(col))  # (the first block seeds it)
                and len(text) + len(new) <= CSV_MEMO_VALUES
                and 0.0 not in distinct
            ):
                text.update((v, float.__repr__(v)) for v in new)
                memo[name] = text
                return list(map(text.__getitem__, col))
            memo[name] = None
        return list(map(float.__repr__, col))
    return [
        v
        if (t := type(v)) is str
        else ((repr(v) if v - v == 0.0 else "") if t is float else _fmt(v))
        for v in col
    ]


#: Rows formatted and written at a time: the CSV text of a large table is never held whole.
CSV_BLOCK_ROWS = 2000


def _write_csv_if_changed(
    path: Path,
    rows: Iterable[Mapping[str, Any]],
    columns: tuple[str, ...],
    appended: tuple[str, ...] = (),
) -> bool:
    """Write :func:`csv_text` of ``rows`` to ``path`` (atomically) unless it is already there.

    Written and compared block by block (:data:`CSV_BLOCK_ROWS` rows): the same bytes as
    ``csv_text(rows, …)`` in one piece, without holding a 36,000-row table's text (tens of MB
    at a thousand runs) in memory. The columns are fixed first from all rows, as csv_text does
    (``rows`` is iterated twice: a list, or a :class:`~mvtest.reduce.spill.RowStream` that
    makes its rows anew each time and is never held whole).
    """
    present = _keys(rows)
    last = [c for c in appended if c in present and c not in columns]
    cols = tuple(columns) + tuple(sorted(present - set(columns) - set(last))) + tuple(last)
    # text mode both ways, as Path.write_text / read_text: the platform's line ends on disk
    old = path.open(encoding="utf-8") if path.is_file() else None
    same = old is not None
    tmp = temp_name(path)
    try:
        with tmp.open("w", encoding="utf-8") as fh:
            it = iter(rows)
            first = True
            memo: dict[str, dict[float, str] | None] = {}  # repeated floats' texts
            while True:
                block = list(itertools.islice(it, CSV_BLOCK_ROWS))
                if not block and not first:
                    break
                # the header once; the columns are fixed (no second pass over the block's keys)
                text = _csv_lines(block, cols, header=first, memo=memo)
                first = False
                fh.write(text)
                if same:
                    same = old.read(len(text)) == text
        if same and old.read(1) == "":
            tmp.unlink()
            return False
        os.replace(tmp, path)
        return True
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    finally:
        if old is not None:
            old.close()
