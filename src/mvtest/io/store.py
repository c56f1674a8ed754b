"""The run store: a directory of per-run HDF5 files that survives crashes and concurrent use.

Layout (see ``docs/store.md``)::

    STORE/
      mvtest-store.json        format marker {"format": "mvtest-store", "version": 2, ...}
      campaign.json            rig, campaign name, manifest path + sha256 (atomic rewrite)
      runs/<run_id>.h5         one HDF5 file per run (written to a temp file, then renamed)
      index.jsonl              a cache of every run's summary, checked against the run files
      .lock                    fcntl.flock lock file; the holder's pid is written inside
      reduced/                 owned by ``mvtest reduce``; results/<key>.h5 through this API

Crash safety comes from one rule: a file under a final name is always complete. Every file is
written under a temporary name (``.<name>.tmp-<pid>``), flushed and fsync'ed, renamed with
:func:`os.replace` (atomic on POSIX) and the directory is fsync'ed so the rename itself is
durable. A ``kill -9`` at any moment therefore leaves either the old state or the new one, plus
perhaps a stale temp file, which readers ignore and the next writer removes.

Many runs can be written with one sync pass (``write_run(..., commit=False)`` then
:meth:`Store.commit_staged`): their temp files are fsync'ed together, renamed, and ``runs/`` is
fsync'ed once; a run is in the store (and may be reported) only after that.

The index (``index.jsonl``) lets ``ls`` and a re-ingest read every run's summary without opening
10,000 HDF5 files. It is only a cache: each entry carries the ``(inode, size, mtime, ctime)`` of
the run file it was read from, every read compares those with the run files on disk, and a file
without a matching entry is opened. So the index never disagrees with the runs, whatever a crash
left behind.

Only one writer at a time: writers take an exclusive, non-blocking :func:`fcntl.flock` on
``STORE/.lock`` (released by the kernel when the process dies, so a crash never leaves a stale
lock). Readers take no lock: they only ever open complete, immutable files.

This is the only module of mvtest that imports :mod:`h5py`.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import datetime as dt
import errno
import fcntl
import hashlib
import json
import math
import os
import stat as stat_mod
import urllib.parse
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import h5py
import numpy as np

from mvtest import __version__
from mvtest.errors import (
    EnvironmentFailure,
    MvtestError,
    StoreError,
    StoreLockedError,
    did_you_mean,
    environment_failure,
)
from mvtest.io.run import ChannelInfo, Run, RunMeta
from mvtest.io.tempfiles import clean_stale, is_temp, temp_name
from mvtest.io.tempfiles import fsync_dir as _fsync_dir

__all__ = [
    "CHUNK_SAMPLES",
    "CODECS",
    "COMPRESSION",
    "FORMAT",
    "FORMAT_VERSION",
    "Store",
    "chunk_length",
    "codec_of",
    "entry_sha256",
    "meta_sha256",
]

#: Value of ``format`` in ``mvtest-store.json``.
FORMAT = "mvtest-store"
#: Store layout version this code writes (``mvtest-store.json``). Version 2: run metadata in one
#: JSON attribute (``run_json``) and ``index.jsonl``; version 1 (mvtest 0.1): ~26 attributes, a
#: ``channels`` table and ``provenance`` group per run file. Both are read (docs/store.md).
FORMAT_VERSION = 2
#: Store versions this code reads; a writer opening a version-1 store marks it version 2 first.
READ_VERSIONS = (1, 2)
#: ``mvtest_run_format`` of the run files written now (1 = the 0.1 layout, still read).
RUN_FORMAT = 2
#: Layout of reduced result files (:meth:`Store.write_result`): 2 = one dataset + one JSON
#: attribute (issue 9); 1 = a dataset per array and ``attrs_json`` (still read).
RESULT_FORMAT = 2
#: Largest number of samples per HDF5 chunk along the time axis.
CHUNK_SAMPLES = 65536
#: HDF5 filter for ``/data``: ``(compression, shuffle)``, e.g. ``("lzf", False)`` or
#: ``("gzip", True)``. None by default: measured (benchmarks/bench_ingest.py, docs/store.md),
#: calibrated float64 accelerometer records compress 0.99× (lzf) to 1.18× (gzip 1 + shuffle)
#: while writing 5-9× and reading 2-3× slower than no filter.
COMPRESSION: tuple[str | None, bool] = (None, False)
#: The filters a lab may choose per ingest (``mvtest ingest --compression NAME``):
#: name → ``(compression, shuffle)``; ``None`` for the name means :data:`COMPRESSION`.
CODECS: dict[str, tuple[str | None, bool]] = {
    "none": (None, False),
    "lzf": ("lzf", False),
    "lzf-shuffle": ("lzf", True),
    "gzip": ("gzip", True),
}


def codec_of(name: str | None) -> tuple[str | None, bool]:
    """The ``(compression, shuffle)`` pair of a codec name (``None``: :data:`COMPRESSION`).

    Raises
    ------
    StoreError
        Unknown name (the message lists the known ones).
    """
    if name is None:
        return COMPRESSION
    try:
        return CODECS[name]
    except KeyError:
        raise StoreError(
            f"unknown compression {name!r} (known: {', '.join(CODECS)}){did_you_mean(name, CODECS)}"
        ) from None


_MARKER = "mvtest-store.json"
_CAMPAIGN = "campaign.json"
_LOCK = ".lock"
#: lock of ``reduced/`` (the results and reduce's state): reduce exclusive, report shared
_RESULTS_LOCK = ".lock-reduced"
_RUNS = "runs"
_REDUCED = "reduced"
_RESULTS = "results"
_INDEX = "index.jsonl"
_INDEX_HEADER = {"format": "mvtest-store-index", "version": 1}
_META_FIELDS = (
    "run_id",
    "kind",
    "system",
    "speed_rpm",
    "plane",
    "configuration",
    "added_mass_kg",
    "added_mass_radius_m",
    "repeat",
    "source",
    "speed_start_rpm",
    "speed_end_rpm",
)
#: Fields added to the run metadata after run format 2 was first written: a run file (or an
#: index line) without them reads them as these defaults (a run that is not a sweep).
_META_DEFAULTS: dict[str, Any] = {"speed_start_rpm": 0.0, "speed_end_rpm": 0.0}
#: The run metadata fields of the first stores (:data:`SUMMARY_KEYS` keeps their positions).
_META_FIELDS_0 = tuple(k for k in _META_FIELDS if k not in _META_DEFAULTS)


#: What :meth:`Store.run_summaries` gives per run (and ``index.jsonl`` keeps): what ``mvtest ls``
#: shows, what a re-ingest compares, and the fingerprint reduce keys its results by.
#: The sweep speeds were added after the others (at the end, so existing columns keep their
#: positions).
SUMMARY_KEYS = (
    _META_FIELDS_0
    + (
        "fs_hz",
        "duration_s",
        "n_samples",
        "n_channels",
        "channels",
        "warnings",
        "source_sha256",
        "manifest_entry_sha256",
        "ingested_at",
        "meta_sha256",
        "fingerprint",
    )
    + tuple(_META_DEFAULTS)
)
#: The summary keys taken from :meth:`Store.run_info` as they are.
_INFO_SUMMARY_KEYS = (*_META_FIELDS[1:], "fs_hz", "duration_s", "n_samples", "n_channels")


def _summary(run_id: str, info: Mapping[str, Any]) -> dict[str, Any]:
    """The :data:`SUMMARY_KEYS` of a run from its :meth:`Store.run_info`."""
    prov = info["provenance"]
    out = {k: info[k] for k in _INFO_SUMMARY_KEYS}
    out["run_id"] = run_id
    out["channels"] = [c["name"] for c in info["channels"]]
    out["warnings"] = list(info["warnings"])
    for k in ("source_sha256", "manifest_entry_sha256", "ingested_at"):
        out[k] = str(prov.get(k, ""))
    out["meta_sha256"] = info["meta_sha256"]
    out["fingerprint"] = info["fingerprint"]
    return {k: out[k] for k in SUMMARY_KEYS}


def _stat_key(st: os.stat_result) -> list[int]:
    """What identifies one version of a run file: a rename gives a new inode and ctime."""
    return [st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns]


#: Staged temp files are fsync'ed by this many threads at once: concurrent fsyncs share the
#: file system's journal commits, so N files cost little more than one.
_SYNC_THREADS = 8


def _fsync_many(paths: Sequence[Path]) -> None:
    if len(paths) <= 1:
        for p in paths:
            _fsync_file(p)
        return
    with cf.ThreadPoolExecutor(
        max_workers=min(_SYNC_THREADS, len(paths)), thread_name_prefix="mvtest-fsync"
    ) as pool:
        for fut in [pool.submit(_fsync_file, p) for p in paths]:
            fut.result()


#: Sample arrays at least this large (bytes) are hashed in a thread while HDF5 writes them;
#: below it a thread costs more than it saves.
_HASH_IN_THREAD_BYTES = 1 << 20


def _sha256_hex(data: np.ndarray) -> str:
    """SHA-256 of a C-contiguous array's bytes (hashlib releases the GIL on large buffers)."""
    return hashlib.sha256(memoryview(data)).hexdigest()


def chunk_length(n_samples: int) -> int:
    """Samples per chunk for a record: at most :data:`CHUNK_SAMPLES`, chunks of equal length.

    HDF5 allocates whole chunks, so a record of 200 000 samples in chunks of 65 536 would
    carry a 31 % empty last chunk; 4 chunks of 50 000 carry none. The waste is under one
    sample per chunk.
    """
    n_chunks = -(-n_samples // CHUNK_SAMPLES)
    return max(1, -(-n_samples // max(1, n_chunks)))


# ---------------------------------------------------------------------------------------------
# small durable-file helpers
# ---------------------------------------------------------------------------------------------
def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _tmp_name(final: Path) -> Path:
    """``.<name>.tmp-<pid>-<token>``: deleted by others only once this process is gone."""
    return temp_name(final)


@contextlib.contextmanager
def _writing(path: Path) -> Iterator[None]:
    """Turn a disk-full/read-only/permission/size-limit error into an environment failure.

    :class:`EnvironmentFailure` naming ``path`` (h5py's ``RuntimeError``/``OSError`` too).
    """
    try:
        yield
    except (OSError, RuntimeError, MemoryError) as exc:
        env = environment_failure(exc, path)
        if env is None:
            raise
        if env.path and is_temp(os.path.basename(env.path)):
            # name the file being written, not its temporary name
            env = EnvironmentFailure(path, env.errno, env.detail)
        raise env from None


#: Lock descriptors this process holds: a forked child (a pool worker) drops its copies at
#: once, so that a worker outliving a killed parent never keeps the store locked.
_HELD_LOCKS: set[int] = set()


def _drop_inherited_locks() -> None:
    # dup2 over the descriptor, not close: the number stays valid, so code that closes it later
    # (ingest's worker start-up) closes /dev/null, never a file opened since.
    if not _HELD_LOCKS:
        return
    try:
        null = os.open(os.devnull, os.O_RDONLY)
    except OSError:
        return
    for fd in _HELD_LOCKS:
        with contextlib.suppress(OSError):
            os.dup2(null, fd)
    os.close(null)
    _HELD_LOCKS.clear()


os.register_at_fork(after_in_child=_drop_inherited_locks)


def _lock_holder(path: Path) -> str:
    try:
        return path.read_text().strip() or "unknown"
    except (OSError, UnicodeDecodeError):
        return "unknown"


def _take_lock(root: Path, name: str, *, exclusive: bool, what: str) -> int | None:
    """A non-blocking ``flock`` on ``root/name``: the descriptor (None: nothing to lock).

    ``exclusive``: the holder writes its pid into the file. A shared holder writes nothing
    (there may be many); on read-only media a shared lock uses the existing file read-only,
    and without one (none can be created there, so no writer can exist) takes none.

    Raises
    ------
    StoreLockedError
        A conflicting holder: the message says whether a writer (its pid) or readers hold it.
    EnvironmentFailure
        The lock file cannot be created or opened (read-only store, permission).
    """
    path = root / name
    try:
        # O_CREAT without O_TRUNC: truncating before we hold the lock would erase the pid.
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
    except OSError as exc:
        if exclusive or exc.errno not in (errno.EROFS, errno.EACCES, errno.EPERM):
            raise EnvironmentFailure(path, exc.errno) from None
        try:
            fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC)
        except FileNotFoundError:
            return None
        except OSError as exc2:
            raise EnvironmentFailure(path, exc2.errno) from None
    try:
        fcntl.flock(fd, (fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH) | fcntl.LOCK_NB)
    except OSError as exc:
        if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
            os.close(fd)
            raise StoreError(f"store {root}: cannot lock {path} ({exc.strerror})") from None
        readers = False
        if exclusive:  # blocked by readers (a shared lock is free) or by a writer?
            try:
                fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
                readers = True
            except OSError:
                readers = False
        os.close(fd)
        results = name == _RESULTS_LOCK
        are, them = ("are", "them") if results else ("is", "it")
        if readers:
            raise StoreLockedError(
                f"{what} {are} locked: another mvtest process is reading {them} "
                f"({'a report' if results else 'a reduce or a report'}); "
                "wait for it to finish"
            ) from None
        raise StoreLockedError(
            f"{what} {are} locked by another mvtest process (pid {_lock_holder(path)}"
            f"{', a reduce' if name == _RESULTS_LOCK else ''}); wait for it or remove "
            f"{path} if no such process runs"
        ) from None
    if exclusive:
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        except OSError as exc:
            os.close(fd)
            raise EnvironmentFailure(path, exc.errno) from None
    _HELD_LOCKS.add(fd)
    return fd


def _release_lock(fd: int, *, exclusive: bool) -> None:
    _HELD_LOCKS.discard(fd)
    if exclusive:  # empty the pid first so a later reader of the file names no ended process
        with contextlib.suppress(OSError):
            os.ftruncate(fd, 0)
    with contextlib.suppress(OSError):
        os.close(fd)


def _commit(tmp: Path, final: Path) -> None:
    """Fsync ``tmp``, rename it over ``final`` and fsync the directory."""
    _fsync_file(tmp)
    os.replace(tmp, final)
    _fsync_dir(final.parent)


def _write_json_atomic(path: Path, obj: Any) -> None:
    tmp = _tmp_name(path)
    try:
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump(obj, fh, indent=2, sort_keys=True)
            fh.write("\n")
        _commit(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def _canonical(obj: Any) -> Any:
    """JSON-ready, key-sorted form used for hashing (numpy scalars and tuples normalised)."""
    if isinstance(obj, Mapping):
        return {str(k): _canonical(v) for k, v in sorted(obj.items(), key=lambda kv: str(kv[0]))}
    if isinstance(obj, list | tuple):
        return [_canonical(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, dt.datetime):
        return obj.isoformat()
    return obj


def _sha256_json(obj: Any) -> str:
    text = json.dumps(_canonical(obj), sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def meta_sha256(run: Run) -> str:
    """Hash of everything the store keeps about a run except its samples and ingest time.

    Covers the manifest metadata, the sample rate, the channel descriptions (calibration), the
    validation warnings, the acquisition start and the source hash, so that two ingests of the
    same source under the same manifest entry give the same value.

    Parameters
    ----------
    run : Run
        The run.

    Returns
    -------
    str
        64 hex digits.
    """
    meta = {f: getattr(run.meta, f) for f in _META_FIELDS}
    for f, default in _META_DEFAULTS.items():  # a field at its default is hashed as before it
        if meta[f] == default:  # existed: a store of older runs needs no re-ingest
            del meta[f]
    meta["extra"] = dict(run.meta.extra)
    return _sha256_json(
        {
            "meta": meta,
            "fs_hz": float(run.fs_hz),
            "channels": [_channel_dict(c) for c in run.channels],
            "warnings": list(run.warnings),
            "start_time": run.start_time.isoformat() if run.start_time else "",
            "source_sha256": str(run.provenance.get("source_sha256", "")),
            "shape": list(run.data.shape),
        }
    )


def entry_sha256(entry: Any) -> str:
    """Hash of a manifest entry (any JSON-able structure, dataclasses allowed).

    ``mvtest.ingest`` hashes a run's manifest entry (metadata, expected rate, channel map,
    validation settings) with this before reading the source, so that an unchanged run can be
    skipped without parsing its file.
    """
    return _sha256_json(_dataclass_to_dict(entry))


def _dataclass_to_dict(obj: Any) -> Any:
    import dataclasses

    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: _dataclass_to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, Mapping):
        return {str(k): _dataclass_to_dict(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_dataclass_to_dict(v) for v in obj]
    return obj


def _channel_dict(c: ChannelInfo) -> dict[str, Any]:
    return {
        "name": c.name,
        "quantity": c.quantity,
        "unit": c.unit,
        "axis": c.axis,
        "source": c.source,
        "sensitivity": float(c.sensitivity),
        "sensitivity_unit": c.sensitivity_unit,
        "sign": int(c.sign),
    }


def _safe_name(text: str) -> str:
    """Percent-encode ``text`` into one safe path component (no '/', no leading '.')."""
    name = urllib.parse.quote(text, safe="-_.+=@,")
    if name.startswith("."):
        name = "%2E" + name[1:]  # a leading dot would make it look like a temp/hidden file
    return name


def _run_filename(run_id: str) -> str:
    """File name for a run id: percent-encoded so any id is a safe single path component."""
    return _safe_name(run_id) + ".h5"


def _run_id_from_filename(name: str) -> str:
    return urllib.parse.unquote(name[: -len(".h5")])


def _attr_value(v: Any) -> Any:
    """HDF5 attributes come back as numpy scalars / bytes: give plain Python values."""
    if isinstance(v, bytes):
        return v.decode("utf-8")
    if isinstance(v, np.ndarray):
        return [_attr_value(x) for x in v.tolist()] if v.dtype.kind in "OSU" else v
    if isinstance(v, np.generic):
        return v.item()
    return v


def _to_str(v: Any) -> str:
    return v.decode("utf-8") if isinstance(v, bytes) else str(v)


#: Longest ``run_json`` kept as an attribute (HDF5's compact attributes end near 64 kB).
_ATTR_MAX = 60_000


def _channel_names(f: h5py.File) -> list[str]:
    """Channel names of a run file, row order, either layout."""
    if int(f.attrs.get("mvtest_run_format", 1)) == RUN_FORMAT:
        return [c["name"] for c in _run_record(f)["channels"]]
    return [_to_str(n) for n in f["channels"]["name"]]


def _run_record(f: h5py.File) -> dict[str, Any]:
    """The ``run_json`` record of a run file of :data:`RUN_FORMAT`."""
    if "run_json" in f.attrs:
        return dict(json.loads(_to_str(f.attrs["run_json"])))
    return dict(json.loads(_to_str(f["run_json"][()])))


# ---------------------------------------------------------------------------------------------
# the store
# ---------------------------------------------------------------------------------------------
class Store:
    """A directory of per-run HDF5 files plus campaign metadata and reduced results.

    Do not instantiate directly: use :meth:`create_or_open` (writers, creates the store if
    needed) or :meth:`open` (readers with ``mode="r"``, writers with ``mode="a"``). A store is
    a context manager; leaving the ``with`` block releases the lock.

    Attributes
    ----------
    root : Path
        The store directory.
    reduced_dir : Path
        ``root / "reduced"``, owned by ``mvtest reduce``.
    mode : str
        ``"r"`` (runs and campaign are read-only; perhaps a shared lock) or ``"a"`` (holds the
        exclusive lock).
    """

    def __init__(self, root: Path, mode: str, lock_fd: int | None) -> None:
        self.root = root
        self.reduced_dir = root / _REDUCED
        self.mode = mode
        self._lock_fd = lock_fd
        self._lock_exclusive = mode == "a"
        #: the lock of reduced/ (:meth:`open` ``results=``) and whether it is exclusive
        self._results_fd: int | None = None
        self._results_exclusive = False
        #: runs/ entries that are no readable run (:meth:`damaged_runs`), from the last scan
        self._damaged: dict[str, str] = {}
        self._owner_pid = os.getpid()  # a forked child must never touch the parent's lock
        #: (temp file, final file, summary) of runs written with commit=False, not yet committed.
        self._staged: list[tuple[Path, Path, dict[str, Any]]] = []
        #: index.jsonl as parsed: file name -> (stat key, summary); None until first needed.
        self._index: dict[str, tuple[list[int], dict[str, Any]]] | None = None
        self._index_lines = 0
        #: Entries a writer re-read from run files, appended with its next index write.
        self._unsaved: list[tuple[str, list[int], dict[str, Any]]] = []

    # -- opening ---------------------------------------------------------------------------
    @classmethod
    def create_or_open(cls, path: str | os.PathLike[str], *, lock: bool = True) -> Store:
        """Open the store at ``path`` for writing, creating it if it does not exist.

        Parameters
        ----------
        path : path-like
            Store directory. Its parents are created as needed.
        lock : bool
            Take the writer lock (default). ``False`` is for tests and single-process tools
            that know no other writer exists.

        Raises
        ------
        StoreLockedError
            Another process holds the lock.
        StoreError
            ``path`` is a file, or a non-empty directory that is not an mvtest store, or a
            store of another format version.
        """
        root = Path(path).absolute()
        if root.exists() and not root.is_dir():
            raise StoreError(f"store {root} exists and is not a directory")
        with _writing(root):
            return cls._create_or_open(root, lock)

    @classmethod
    def _create_or_open(cls, root: Path, lock: bool) -> Store:
        if root.is_dir() and not (root / _MARKER).exists():
            foreign = [p.name for p in root.iterdir() if not cls._is_own_leftover(p)]
            if foreign:
                raise StoreError(
                    f"store {root} is not an mvtest store (no {_MARKER}) and is not empty "
                    f"(it holds {', '.join(sorted(foreign)[:3])}); choose a new directory"
                )
        try:
            root.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            env = environment_failure(exc, root)
            if env is not None:
                raise env from None
            msg = f"store {root}: cannot create the directory ({exc.strerror})"
            raise StoreError(msg) from None
        fd = cls._acquire_lock(root) if lock else None
        try:
            if (root / _MARKER).exists():
                cls._check_marker(root, upgrade=True)
            else:
                _write_json_atomic(
                    root / _MARKER,
                    {
                        "format": FORMAT,
                        "version": FORMAT_VERSION,
                        "created": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
                        "mvtest_version": __version__,
                    },
                )
            if not (root / _RUNS).is_dir():
                (root / _RUNS).mkdir()
                _fsync_dir(root)  # the new directory entry must survive a crash too
            store = cls(root, "a", fd)
            store._clean_stale_tmp()
        except BaseException:
            if fd is not None:
                _release_lock(fd, exclusive=True)
            raise
        return store

    @classmethod
    def open(
        cls,
        path: str | os.PathLike[str],
        *,
        mode: str = "r",
        shared: bool = False,
        results: str | None = None,
    ) -> Store:
        """Open an existing store.

        Parameters
        ----------
        path : path-like
            Store directory.
        mode : {"r", "a"}
            ``"r"``: read (``ls``, ``reduce``, ``report``); ``"a"``: take the writer lock
            (exclusive) and allow :meth:`write_run` / :meth:`write_campaign`.
        shared : bool
            With ``mode="r"``: hold the store lock shared (``reduce``, ``report``), so no
            ingest writes the store meanwhile, and none starts (it gets exit code 3).
        results : {None, "shared", "exclusive"}
            Also lock ``reduced/`` (``STORE/.lock-reduced``): ``"exclusive"`` for reduce (one
            at a time; its stale temp files under ``reduced/`` are removed), ``"shared"`` for
            a report (no reduce rewrites the results it is reading).

        Raises
        ------
        StoreError
            ``path`` is not an mvtest store, or of another version, or ``mode`` is unknown.
        StoreLockedError
            A lock asked for is held by another process in a conflicting way.
        EnvironmentFailure
            A lock file cannot be created (read-only store) where a lock is needed to write.
        """
        if mode not in ("r", "a"):
            raise StoreError(f"store {path}: mode must be 'r' or 'a', got {mode!r}")
        if results not in (None, "shared", "exclusive"):
            raise StoreError(f"store {path}: results lock must be 'shared' or 'exclusive'")
        root = Path(path).absolute()
        if not root.is_dir():
            raise StoreError(f"store {root} does not exist (run `mvtest ingest` first)")
        if not (root / _MARKER).exists():
            raise StoreError(f"{root} is not an mvtest store (no {_MARKER})")
        cls._check_marker(root)
        store = cls(root, mode, None)
        try:
            with _writing(root):
                if mode == "a":
                    store._lock_fd = cls._acquire_lock(root)
                    cls._check_marker(root, upgrade=True)
                    store._clean_stale_tmp()
                elif shared:
                    store._lock_fd = _take_lock(root, _LOCK, exclusive=False, what=f"store {root}")
                if results is not None:
                    store._results_exclusive = results == "exclusive"
                    store._results_fd = _take_lock(
                        root,
                        _RESULTS_LOCK,
                        exclusive=store._results_exclusive,
                        what=f"the reduced results of store {root}",
                    )
                    if store._results_exclusive:
                        clean_stale(store.reduced_dir, recursive=True)
        except BaseException:
            store.close()
            raise
        return store

    @staticmethod
    def _is_own_leftover(p: Path) -> bool:
        """What a store creation killed before its marker was written may leave behind."""
        if p.name in (_LOCK, _RESULTS_LOCK):
            return True
        if p.name == _RUNS and not any(p.iterdir()):
            return True
        return is_temp(p.name)

    @staticmethod
    def _check_marker(root: Path, *, upgrade: bool = False) -> None:
        """Refuse what is not a store of a version we read; ``upgrade``: mark a v1 store v2.

        A writer (holding the lock) upgrades before it writes any run of the new layout, so an
        older mvtest refuses the store with its version message instead of misreading a run.
        Run files of the old layout stay as they are and are read as before.
        """
        try:
            marker = json.loads((root / _MARKER).read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise StoreError(f"store {root}: {_MARKER} is unreadable ({exc})") from None
        if not isinstance(marker, dict) or marker.get("format") != FORMAT:
            raise StoreError(f"{root} is not an mvtest store ({_MARKER} has no format {FORMAT!r})")
        if marker.get("version") not in READ_VERSIONS:
            raise StoreError(
                f"store {root} has format version {marker.get('version')}; this mvtest "
                f"({__version__}) reads versions {', '.join(map(str, READ_VERSIONS))}"
            )
        if upgrade and marker["version"] != FORMAT_VERSION:
            new = {**marker, "version": FORMAT_VERSION, "upgraded_from": marker["version"]}
            _write_json_atomic(root / _MARKER, new)

    @staticmethod
    def _acquire_lock(root: Path) -> int:
        fd = _take_lock(root, _LOCK, exclusive=True, what=f"store {root}")
        assert fd is not None  # an exclusive lock always has its file
        return fd

    def close(self) -> None:
        """Release the locks (if held). The store object must not write afterwards.

        Runs staged with ``write_run(..., commit=False)`` and not committed are discarded (their
        temp files removed): only :meth:`commit_staged` puts a run in the store.
        """
        if os.getpid() != self._owner_pid:
            return  # a forked child: its copies of the locks were dropped at the fork
        if self._lock_fd is not None:
            for tmp, _final, _summary in self._staged:
                with contextlib.suppress(OSError):
                    tmp.unlink()
            self._staged = []
            _release_lock(self._lock_fd, exclusive=self._lock_exclusive)
            self._lock_fd = None
            self.mode = "r"
        if self._results_fd is not None:
            _release_lock(self._results_fd, exclusive=self._results_exclusive)
            self._results_fd = None

    def __enter__(self) -> Store:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def __del__(self) -> None:  # a forgotten close() must not keep the lock for the process' life
        with contextlib.suppress(Exception):
            self.close()

    def __repr__(self) -> str:
        return f"Store({str(self.root)!r}, mode={self.mode!r})"

    def _require_writable(self, what: str) -> None:
        if self.mode != "a":
            raise StoreError(
                f"store {self.root} is open read-only; {what} needs Store.open(path, mode='a')"
            )

    def _clean_stale_tmp(self) -> None:
        """Remove the writer's stale temp files: the store's top level and ``runs/``.

        Only files whose writer is gone (:mod:`mvtest.io.tempfiles`); ``reduced/`` is reduce's
        to clean (:meth:`open` with ``results="exclusive"``).
        """
        clean_stale(self.root)
        clean_stale(self.root / _RUNS)

    # -- runs: reading ---------------------------------------------------------------------
    def _run_path(self, run_id: str) -> Path:
        return self.root / _RUNS / _run_filename(run_id)

    def run_ids(self) -> list[str]:
        """Ids of the complete runs in the store, sorted (temp files are ignored).

        Only ``runs/*.h5`` entries that are files: a broken symlink, a directory or a stray
        file of another name is no run but a damaged entry (:meth:`damaged_runs`). A file that
        is there but unreadable is listed; reading it raises :class:`StoreError`.
        """
        runs = self.root / _RUNS
        if not runs.is_dir():
            return []
        return sorted(
            _run_id_from_filename(p.name)
            for p in runs.iterdir()
            if p.name.endswith(".h5") and not p.name.startswith(".") and p.is_file()
        )

    def damaged_runs(self, *, open_files: bool = True) -> dict[str, str]:
        """Every entry of ``runs/`` that is no readable run: name -> its one-line message.

        The name is the run id of a ``*.h5`` entry, else the entry's file name. Damaged are: a
        broken symlink, a directory, a stray file that is not ``*.h5``, a file that is not
        HDF5, is truncated, or is HDF5 without mvtest's attributes. Each is that entry's
        failure, not the store's: ``mvtest ls`` lists the other runs and says which entries
        are damaged, ``mvtest reduce`` reduces the other runs and fails these (exit code 1).
        Temp files (``.<name>.tmp-...``) and hidden files are no entries.

        Parameters
        ----------
        open_files : bool
            Also find the files that cannot be read: reads the index and opens the files it
            does not vouch for (as :meth:`run_summaries`, which it calls). False: only the
            entries that are no file (one ``scandir``), for a caller that opens every run
            anyway (reduce, at each run's fingerprint).
        """
        runs = self.root / _RUNS
        if not runs.is_dir():
            return {}
        if open_files:
            self.run_summaries()
        out: dict[str, str] = {}
        with os.scandir(runs) as it:
            entries = sorted((de for de in it if not de.name.startswith(".")), key=lambda d: d.name)
        for de in entries:
            rel = f"{_RUNS}/{de.name}"
            if not de.name.endswith(".h5"):
                out[de.name] = f"{rel} is not a run file (a stray entry in the store's {_RUNS}/)"
                continue
            rid = _run_id_from_filename(de.name)
            if de.is_symlink() and not os.path.exists(de.path):
                out[rid] = f"run {rid} ({de.name}) is unreadable: damaged (a broken symlink)"
            elif de.is_dir():
                out[rid] = f"run {rid} ({de.name}) is unreadable: damaged (a directory, not a file)"
            elif not de.is_file():
                out[rid] = f"run {rid} ({de.name}) is unreadable: damaged (not a regular file)"
            elif rid in self._damaged:
                out[rid] = self._damaged[rid]
        return out

    def has_run(self, run_id: str) -> bool:
        """Whether a complete run of that id is in the store."""
        return self._run_path(run_id).is_file()

    @contextlib.contextmanager
    def _open_run(self, run_id: str) -> Iterator[h5py.File]:
        path = self._run_path(run_id)
        if not path.is_file():
            have = self.run_ids()
            hint = (
                f"; it has {', '.join(have[:5])}{' ...' if len(have) > 5 else ''}"
                if have
                else ("; it has no runs")
            )
            raise StoreError(f"store {self.root} has no run {run_id!r}{hint}")
        try:
            # HDF5's own file locking is off: the files are immutable once renamed into place,
            # and the store's .lock already serialises writers.
            f = h5py.File(path, "r", locking=False)
        except OSError as exc:
            raise self._damage(run_id, exc, "not a readable HDF5 file") from None
        try:
            yield f
        except (OSError, RuntimeError, KeyError, ValueError, TypeError) as exc:
            # a truncated file opens but fails in a read; a foreign HDF5 file lacks mvtest's
            # attributes or datasets: that run's failure, not the store's
            raise self._damage(run_id, exc, "truncated or not an mvtest run file") from None
        finally:
            f.close()

    def _damage(self, run_id: str, exc: BaseException, what: str) -> MvtestError:
        """The error of an unreadable run file: the disk's (EIO ...) or the file's damage."""
        path = self._run_path(run_id)
        env = environment_failure(exc, path) if isinstance(exc, OSError | RuntimeError) else None
        if env is not None and env.errno != errno.ENOENT:
            return env
        if isinstance(exc, KeyError):
            # which entry is missing first depends on what was read: name none, so ls, reduce
            # and ingest say the same of one file
            what, detail = "not an mvtest run file", "mvtest's datasets or attributes missing"
        else:
            detail = type(exc).__name__
        return StoreError(
            f"run {run_id} ({path.name}) is unreadable: damaged ({what}: {detail}); "
            "re-ingest it with `mvtest ingest --replace`"
        )

    def run_info(self, run_id: str) -> dict[str, Any]:
        """Everything about a run except its samples.

        Returns
        -------
        dict
            ``run_id, kind, system, speed_rpm, plane, configuration, added_mass_kg,
            added_mass_radius_m, repeat, source, extra`` (the manifest metadata),
            ``fs_hz`` (Hz), ``n_samples``, ``n_channels``, ``duration_s`` (s),
            ``start_time`` (ISO 8601 or ``None``), ``channels`` (list of dicts with name,
            quantity, unit, axis, source, sensitivity, sensitivity_unit, sign),
            ``provenance`` (dict), ``warnings`` (list of str), ``fingerprint``.
        """
        with self._open_run(run_id) as f:
            return self._info_from_file(f)

    @staticmethod
    def _info_from_file(f: h5py.File) -> dict[str, Any]:
        a = f.attrs
        n_ch, n = f["data"].shape
        fmt = int(a.get("mvtest_run_format", 1))
        if fmt == RUN_FORMAT:
            rec = _run_record(f)
            info = {k: rec.get(k, _META_DEFAULTS.get(k)) for k in _META_FIELDS}
            info["extra"] = rec["extra"]
            info["fs_hz"] = float(rec["fs_hz"])
            info["n_samples"] = int(n)
            info["n_channels"] = int(n_ch)
            info["duration_s"] = n / info["fs_hz"]
            info["start_time"] = rec["start_time"] or None
            for k in ("channels", "provenance", "warnings"):
                info[k] = rec[k]
            for k in ("meta_sha256", "data_sha256", "fingerprint"):
                info[k] = rec[k]
            return info
        if fmt != 1:
            raise StoreError(
                f"{Path(f.filename).name}: run format {fmt} is newer than this mvtest "
                f"({__version__}) reads (1, {RUN_FORMAT})"
            )
        # The 0.1 layout: one attribute per field, a channels table, a provenance group.
        info = {k: _attr_value(a[k]) for k in _META_FIELDS_0}
        info.update(_META_DEFAULTS)  # the 0.1 layout predates sweep runs
        info["extra"] = json.loads(_to_str(a["extra"]))
        info["fs_hz"] = float(a["fs_hz"])
        info["n_samples"] = int(n)
        info["n_channels"] = int(n_ch)
        info["duration_s"] = n / info["fs_hz"]
        start = _to_str(a["start_time"])
        info["start_time"] = start or None
        info["channels"] = [
            {
                "name": _to_str(row["name"]),
                "quantity": _to_str(row["quantity"]),
                "unit": _to_str(row["unit"]),
                "axis": _to_str(row["axis"]),
                "source": _to_str(row["source"]),
                "sensitivity": float(row["sensitivity"]),
                "sensitivity_unit": _to_str(row["sensitivity_unit"]),
                "sign": int(row["sign"]),
            }
            for row in f["channels"][()]
        ]
        info["provenance"] = {k: _attr_value(v) for k, v in f["provenance"].attrs.items()}
        info["warnings"] = [_to_str(w) for w in f["warnings"][()]]
        info["meta_sha256"] = _to_str(a["meta_sha256"])
        info["data_sha256"] = _to_str(a["data_sha256"])
        info["fingerprint"] = _to_str(a["fingerprint"])
        return info

    # -- the index ---------------------------------------------------------------------------
    def _load_index(self) -> dict[str, tuple[list[int], dict[str, Any]]]:
        """``index.jsonl`` parsed (later lines win); a torn or foreign line is ignored."""
        if self._index is not None:
            return self._index
        index: dict[str, tuple[list[int], dict[str, Any]]] = {}
        lines = 0
        try:
            with open(self.root / _INDEX, "rb") as fh:
                head = fh.readline()
                if json.loads(head) == _INDEX_HEADER:
                    for line in fh:
                        lines += 1
                        try:
                            e = json.loads(line)
                            index[e["file"]] = (e["stat"], e["run"])
                        except (ValueError, KeyError, TypeError):
                            continue  # a line cut by a crash: that run is re-read from its file
        except (OSError, ValueError):
            index = {}
        self._index = index
        self._index_lines = lines
        return index

    def _append_index(self, entries: Sequence[tuple[str, list[int], dict[str, Any]]]) -> None:
        """Append entries to ``index.jsonl`` (a writer only; no fsync: it is a checked cache)."""
        index = self._load_index()
        entries = [*self._unsaved, *entries]
        self._unsaved = []
        path = self.root / _INDEX
        fresh = not path.is_file() or path.stat().st_size == 0
        if not fresh:
            with open(path, "rb") as fh:  # a header cut by a crash: start the index anew
                try:
                    fresh = json.loads(fh.readline()) != _INDEX_HEADER
                except ValueError:
                    fresh = True
        if fresh:
            self._rewrite_index(index)
        with open(path, "r+b") as fh:
            fh.seek(0, os.SEEK_END)
            if fh.tell() > 0:
                fh.seek(-1, os.SEEK_END)
                if fh.read(1) != b"\n":
                    fh.write(b"\n")  # never glue a new entry to a line cut by a crash
            fh.write(
                b"".join(
                    json.dumps({"file": n, "stat": k, "run": r}, sort_keys=True).encode() + b"\n"
                    for n, k, r in entries
                )
            )
        for n, k, r in entries:
            index[n] = (k, r)
        self._index_lines += len(entries)

    def _append_index_quietly(
        self, entries: Sequence[tuple[str, list[int], dict[str, Any]]]
    ) -> None:
        """:meth:`_append_index` after a commit: a full disk leaves the cache stale, not wrong.

        The runs are durable already; an index line that cannot be written (or is cut) only
        makes the next reader open those run files (the index is checked against them).
        """
        try:
            self._append_index(entries)
        except (OSError, RuntimeError) as exc:
            if environment_failure(exc) is None:
                raise
            self._index = None  # re-read (and re-checked) next time

    def _rewrite_index(self, index: Mapping[str, tuple[list[int], dict[str, Any]]]) -> None:
        """Write the index anew: renamed into place (readers see the old or the new one whole).

        Not fsync'ed, like the appends: the index is a cache checked against the run files, so
        one lost, empty or torn by a crash only makes the next reader open those files (a bad
        header is a fresh index, a bad line is ignored) — two fsyncs less per ingest.
        """
        path = self.root / _INDEX
        tmp = _tmp_name(path)
        try:
            with open(tmp, "wb") as fh:
                fh.write(json.dumps(_INDEX_HEADER, sort_keys=True).encode() + b"\n")
                for name in sorted(index):
                    k, r = index[name]
                    line = json.dumps({"file": name, "stat": k, "run": r}, sort_keys=True)
                    fh.write(line.encode() + b"\n")
            os.replace(tmp, path)
        except BaseException:
            with contextlib.suppress(OSError):
                tmp.unlink()
            raise
        self._index_lines = len(index)

    def forget_index(self) -> None:
        """Drop the parsed index of a read-only store (its summaries: ~1-4 KiB per run).

        For a reader done with the summaries (reduce, before it reduces: its memory stays
        flat in the number of runs); the index is read again if asked for. A writer keeps it
        (it holds the entries not yet saved).
        """
        if self.mode == "r":
            self._index = None

    def run_summaries(self) -> dict[str, dict[str, Any]]:
        """Every complete run's summary (:data:`SUMMARY_KEYS`), by run id, sorted.

        Read from ``index.jsonl`` where an entry matches its run file's inode, size, mtime and
        ctime; every other run file (new, replaced, or written by a process killed before it
        updated the index) is opened, and a writer appends what it read to the index. So the
        result is always what the run files hold, at the cost of one ``stat`` per run when the
        index is current. Entries of files that no longer exist are ignored.

        A run file that is damaged (unreadable, truncated, foreign HDF5) is left out;
        :meth:`damaged_runs` names it.
        """
        index = self._load_index()
        runs = self.root / _RUNS
        out: dict[str, dict[str, Any]] = {}
        fresh: list[tuple[str, list[int], dict[str, Any]]] = []
        if not runs.is_dir():
            return out
        with os.scandir(runs) as it:
            entries = [de for de in it if de.name.endswith(".h5") and not de.name.startswith(".")]
        for de in entries:
            try:
                st = de.stat()
            except FileNotFoundError:  # replaced or removed meanwhile
                continue
            if not stat_mod.S_ISREG(st.st_mode):
                continue
            key = _stat_key(st)
            rid = _run_id_from_filename(de.name)
            held = index.get(de.name)
            if held is not None and held[0] == key:
                out[rid] = held[1]
                if _META_DEFAULTS.keys() - held[1].keys():  # a line of an older mvtest
                    out[rid] = {**_META_DEFAULTS, **held[1]}
                continue
            try:
                key, summary = self._summary_from_file(rid, key)
            except StoreError as exc:  # a damaged entry: :meth:`damaged_runs` names it
                self._damaged[rid] = str(exc)
                continue
            self._damaged.pop(rid, None)
            out[rid] = summary
            fresh.append((de.name, key, summary))
        if fresh:
            index.update((n, (k, r)) for n, k, r in fresh)
            if self.mode == "a":  # saved with the next commit or compact_index, never by readers
                self._unsaved.extend(fresh)
        return dict(sorted(out.items()))

    def _summary_from_file(self, run_id: str, key: list[int]) -> tuple[list[int], dict[str, Any]]:
        """Open a run file for its summary; the stat key is the file's before and after."""
        path = self._run_path(run_id)
        for _ in range(3):
            with self._open_run(run_id) as f:
                summary = _summary(run_id, self._info_from_file(f))
            after = _stat_key(path.stat())
            if after == key:
                return key, summary
            key = after  # replaced while we read it: read the new one
        return key, summary

    def fingerprints(self) -> dict[str, str]:
        """:meth:`fingerprint` of every run, by run id (from the index: :meth:`run_summaries`)."""
        return {rid: s["fingerprint"] for rid, s in self.run_summaries().items()}

    def compact_index(self) -> None:
        """Save the index: rewritten from the runs' summaries if it holds many dead lines.

        A writer calls this at the end of an ingest that ingested or found unchanged runs
        (not after one that only failed: that leaves the store as it was). Appends make the
        index grow by one line per written run, so after replacements it is rewritten
        (atomically) to one line per run; entries re-read from run files are appended.
        """
        self._require_writable("compacting the index")
        summaries = self.run_summaries()
        index = self._load_index()
        live = {_run_filename(r) for r in summaries}
        dead = self._index_lines - len(live)
        try:
            if dead > max(64, len(live) // 4) or not (self.root / _INDEX).is_file():
                self._unsaved = []
                self._rewrite_index({n: index[n] for n in live})
                self._index = {n: index[n] for n in live}
            elif self._unsaved:
                self._append_index([])
        except (OSError, RuntimeError) as exc:  # a full disk: the cache stays stale, not wrong
            if environment_failure(exc) is None:
                raise
            self._index = None

    def read_run(self, run_id: str) -> Run:
        """Load a whole run (samples as float64, SI) into memory."""
        fast = _read_run_file(self._run_path(run_id))
        if fast is not None:
            info, data = fast
        else:  # the 0.1 layout, a run_json dataset, a damaged file: h5py's objects and errors
            with self._open_run(run_id) as f:
                info = self._info_from_file(f)
                data = f["data"][()]
        # read-only before Run sees it: Run copies a writeable array (the caller's), and
        # this one is ours alone
        data.flags.writeable = False
        meta = RunMeta(**{k: info[k] for k in _META_FIELDS}, extra=info["extra"])
        start = dt.datetime.fromisoformat(info["start_time"]) if info["start_time"] else None
        return Run(
            meta=meta,
            data=data,
            fs_hz=info["fs_hz"],
            channels=tuple(ChannelInfo(**c) for c in info["channels"]),
            provenance=info["provenance"],
            warnings=tuple(info["warnings"]),
            start_time=start,
        )

    def iter_chunks(
        self, run_id: str, chunk_samples: int, channels: Sequence[str] | None = None
    ) -> Iterator[tuple[int, np.ndarray]]:
        """Read a run block by block with bounded memory.

        Parameters
        ----------
        run_id : str
            The run.
        chunk_samples : int
            Samples per block (the last block may be shorter). A multiple of
            :data:`CHUNK_SAMPLES` reads fastest.
        channels : sequence of str, optional
            Channel names, in the order wanted; all channels if ``None``.

        Yields
        ------
        (int, numpy.ndarray)
            Index of the block's first sample and a ``(n_channels, m)`` float64 block.

        Raises
        ------
        StoreError
            Unknown run or channel, or ``chunk_samples`` < 1.
        """
        if int(chunk_samples) < 1:
            raise StoreError(
                f"store {self.root}: run {run_id}: chunk_samples must be >= 1, got {chunk_samples}"
            )
        step = int(chunk_samples)
        with self._open_run(run_id) as f:
            names = _channel_names(f)
            if channels is None:
                rows = list(range(len(names)))
            else:
                rows = []
                for name in channels:
                    if name not in names:
                        raise StoreError(
                            f"store {self.root}: run {run_id} has no channel {name!r}; "
                            f"it has {', '.join(names)}"
                        )
                    rows.append(names.index(name))
            dset = f["data"]
            n = dset.shape[1]
            # h5py point selection needs increasing unique rows: read those, then reorder.
            uniq = sorted(set(rows))
            order = [uniq.index(r) for r in rows]
            whole = uniq == list(range(len(names)))
            for start in range(0, n, step):
                stop = min(start + step, n)
                block = dset[:, start:stop] if whole else dset[uniq, start:stop]
                if order != list(range(len(uniq))):
                    block = block[order]
                yield start, block

    def fingerprint(self, run_id: str) -> str:
        """A hash that changes if and only if the run's samples or metadata change.

        It is ``sha256(meta_sha256 + data_sha256)``, computed when the run was written
        (metadata, channels, warnings, source hash; and the samples' bytes), and does not
        depend on when the run was ingested.
        """
        with self._open_run(run_id) as f:
            if int(f.attrs.get("mvtest_run_format", 1)) == RUN_FORMAT:
                return str(_run_record(f)["fingerprint"])
            return _to_str(f.attrs["fingerprint"])

    # -- runs: writing ---------------------------------------------------------------------
    def write_run(
        self,
        run: Run,
        *,
        replace: bool = False,
        compression: str | None = None,
        commit: bool = True,
        data_sha256: str | cf.Future[str] | None = None,
    ) -> str:
        """Write a run atomically.

        Parameters
        ----------
        run : Run
            The calibrated, validated run; ``run.provenance["source_sha256"]`` identifies
            its source file.
        replace : bool
            Overwrite a stored run of the same id whose source or metadata differ.
        compression : str, optional
            A name of :data:`CODECS` for ``/data``; default :data:`COMPRESSION` (none).
        commit : bool
            True: the run is durable in the store on return (fsync, rename, directory fsync).
            False: it is written to its temp file only ("staged", invisible to readers) and
            enters the store with the next :meth:`commit_staged`, which makes many runs
            durable with one sync pass; :meth:`close` discards what is still staged.
        data_sha256 : str or Future, optional
            The hex SHA-256 of ``run.data``'s bytes, :func:`mvtest.io.build.samples_sha256`
            (or its future, still running in another thread: awaited only after the samples
            are written), when the caller has hashed them already
            (:func:`mvtest.io.build.build_run_hashed`); stored as ``data_sha256``. Used only
            when ``run.data`` is the C-contiguous float64 array written as is, else the
            samples are hashed here as without it.

        Returns
        -------
        str
            ``"ingested"`` (staged, with ``commit=False``), or ``"skipped"`` when the store
            already holds the same run (same id, same source hash and same metadata).

        Raises
        ------
        StoreError
            The store is read-only, or it holds a different run under that id and
            ``replace`` is false (the message names the run and both hashes).
        """
        self._require_writable(f"writing run {run.run_id}")
        codec = codec_of(compression)
        final = self._run_path(run.run_id)
        new_meta = meta_sha256(run)
        new_src = str(run.provenance.get("source_sha256", ""))
        if final.is_file():
            try:
                with self._open_run(run.run_id) as f:
                    old = self._info_from_file(f)
            except StoreError:
                if not replace:
                    raise  # "run X (runs/x.h5) is damaged: ...; re-ingest it with --replace"
                old = {"meta_sha256": "", "provenance": {}}  # damaged: replaced below
            old_meta = old["meta_sha256"]
            old_src = str(old["provenance"].get("source_sha256", ""))
            if old_meta == new_meta:
                return "skipped"
            if not replace:
                if old_src != new_src:
                    raise StoreError(
                        f"store {self.root}: run {run.run_id} is already stored from a different "
                        f"source (stored sha256 {old_src[:12]}, new {new_src[:12]}); "
                        "use --replace to overwrite it"
                    )
                raise StoreError(
                    f"store {self.root}: run {run.run_id} is already stored with different "
                    f"metadata (stored meta sha256 {old_meta[:12]}, new {new_meta[:12]}; "
                    f"source sha256 {new_src[:12]} unchanged); use --replace to overwrite it"
                )
        tmp = _tmp_name(final)
        try:
            with _writing(final):
                summary = self._write_run_file(tmp, run, new_meta, codec, data_sha256)
                if commit:
                    _commit(tmp, final)
        except BaseException:
            with contextlib.suppress(OSError):
                tmp.unlink()
            raise
        if commit:
            self._append_index_quietly([(final.name, _stat_key(final.stat()), summary)])
        else:
            self._staged.append((tmp, final, summary))
        return "ingested"

    @property
    def staged(self) -> list[str]:
        """Ids of the runs written with ``commit=False`` and not committed yet, in order."""
        return [summary["run_id"] for _tmp, _final, summary in self._staged]

    def commit_staged(self) -> list[str]:
        """Put every staged run in the store durably, with one sync pass; return their ids.

        The temp files are fsync'ed together, then each is renamed to its final name, then
        ``runs/`` is fsync'ed once and the index updated. A crash before the renames leaves
        only temp files (no run); after them, the complete runs. Only once this returns may a
        caller report the runs as written.
        """
        self._require_writable("committing staged runs")
        staged, self._staged = self._staged, []
        if not staged:
            return []
        try:
            with _writing(self.root / _RUNS):
                _fsync_many([tmp for tmp, _final, _summary in staged])
                for tmp, final, _summary in staged:
                    os.replace(tmp, final)
                _fsync_dir(self.root / _RUNS)
        except BaseException:
            for tmp, _final, _summary in staged:
                with contextlib.suppress(OSError):
                    tmp.unlink()
            raise
        self._append_index_quietly(
            [(final.name, _stat_key(final.stat()), summary) for _tmp, final, summary in staged]
        )
        return [summary["run_id"] for _tmp, _final, summary in staged]

    @staticmethod
    def _write_run_file(
        path: Path,
        run: Run,
        meta_hash: str,
        codec: tuple[str | None, bool] = COMPRESSION,
        data_sha256: str | cf.Future[str] | None = None,
    ) -> dict[str, Any]:
        """Write the run file at ``path``; return the run's summary (:data:`SUMMARY_KEYS`)."""
        data = np.ascontiguousarray(run.data, dtype=np.float64)
        with contextlib.ExitStack() as stack:
            hashing: str | cf.Future[str] | None
            if data_sha256 is not None and data is run.data:
                hashing = data_sha256  # the caller's hash of these very bytes
            elif data.nbytes >= _HASH_IN_THREAD_BYTES:
                # hashlib releases the GIL, h5py's write does not: hash on another core while
                # HDF5 copies the samples (a 6.4 MB run: ~5 ms each). Awaited before the
                # attributes that need it are written, so the file is complete as before.
                pool = stack.enter_context(
                    cf.ThreadPoolExecutor(max_workers=1, thread_name_prefix="mvtest-datahash")
                )
                hashing = pool.submit(_sha256_hex, data)
            else:
                hashing = None
            return Store._write_run_h5(path, run, meta_hash, codec, data, hashing)

    @staticmethod
    def _write_run_h5(
        path: Path,
        run: Run,
        meta_hash: str,
        codec: tuple[str | None, bool],
        data: np.ndarray,
        hashing: str | cf.Future[str] | None,
    ) -> dict[str, Any]:
        n_ch, n = data.shape
        with h5py.File(path, "w", locking=False, libver=("earliest", "v110")) as f:
            if n > 0 and n_ch > 0:
                f.create_dataset(
                    "data",
                    data=data,
                    chunks=(n_ch, chunk_length(n)),
                    compression=codec[0],
                    shuffle=codec[1],
                )
            else:  # HDF5 cannot chunk an empty extent
                f.create_dataset("data", data=data)
            full = dict(run.provenance)
            full.setdefault("mvtest_version", __version__)
            full.setdefault("ingested_at", dt.datetime.now(dt.UTC).isoformat(timespec="seconds"))
            full["h5py_version"] = h5py.version.version
            full["hdf5_version"] = h5py.version.hdf5_version
            if hashing is None:
                data_hash = _sha256_hex(data)
            elif isinstance(hashing, str):
                data_hash = hashing
            else:
                data_hash = hashing.result()
            if len(data_hash) != 64:  # a caller's hash that was stopped: hash the bytes here
                data_hash = _sha256_hex(data)
            rec: dict[str, Any] = {k: _canonical(getattr(run.meta, k)) for k in _META_FIELDS}
            rec["extra"] = _canonical(dict(run.meta.extra))
            rec["fs_hz"] = float(run.fs_hz)
            rec["start_time"] = run.start_time.isoformat() if run.start_time else ""
            rec["channels"] = [_channel_dict(c) for c in run.channels]
            rec["provenance"] = {str(k): _provenance_value(v) for k, v in full.items()}
            rec["warnings"] = [str(w) for w in run.warnings]
            rec["meta_sha256"] = meta_hash
            rec["data_sha256"] = data_hash
            rec["fingerprint"] = hashlib.sha256((meta_hash + data_hash).encode()).hexdigest()
            # One JSON attribute instead of ~26 attributes, a table and a group: an HDF5 object
            # costs far more to write and to read than its bytes. default=str as 0.1's "extra".
            text = json.dumps(rec, sort_keys=True, default=str)
            f.attrs["mvtest_run_format"] = RUN_FORMAT
            if len(text) < _ATTR_MAX:
                f.attrs["run_json"] = text
            else:  # an attribute must fit the object header (64 kB): a dataset instead
                f.create_dataset("run_json", data=text, dtype=h5py.string_dtype())
        rec = json.loads(text)  # exactly what a reader of the file gets
        info = {k: rec[k] for k in _META_FIELDS}
        info.update(
            fs_hz=rec["fs_hz"],
            duration_s=n / rec["fs_hz"],
            n_samples=int(n),
            n_channels=int(n_ch),
            channels=rec["channels"],
            warnings=rec["warnings"],
            provenance=rec["provenance"],
            meta_sha256=meta_hash,
            fingerprint=rec["fingerprint"],
        )
        return _summary(run.run_id, info)

    # -- campaign ---------------------------------------------------------------------------
    def campaign(self) -> dict[str, Any]:
        """Contents of ``campaign.json`` (``{}`` before the first ingest).

        Keys written by ``mvtest ingest``: ``name``, ``description``, ``manifest_path``,
        ``manifest_sha256``, ``rig`` (``{"seismic": {...}, "kistler": {...}}`` as in the
        manifest, SI), ``min_resolution_hz``, ``spin_tolerance``.
        """
        path = self.root / _CAMPAIGN
        if not path.exists():
            return {}
        try:
            return dict(json.loads(path.read_text(encoding="utf-8")))
        except (OSError, ValueError) as exc:
            raise StoreError(f"store {self.root}: {_CAMPAIGN} is unreadable ({exc})") from None

    def write_campaign(self, info: Mapping[str, Any]) -> None:
        """Replace ``campaign.json`` atomically with ``info`` (JSON-able)."""
        self._require_writable("writing campaign.json")
        with _writing(self.root / _CAMPAIGN):
            _write_json_atomic(self.root / _CAMPAIGN, _canonical(dict(info)))

    # -- reduced results --------------------------------------------------------------------
    def _result_path(self, key: str) -> Path:
        parts = key.split("/")
        if not key or any(p in ("", ".", "..") for p in parts):
            raise StoreError(
                f"store {self.root}: bad result key {key!r} (use '/'-separated, non-empty names, "
                "none of them '.' or '..')"
            )
        # Percent-encoded like run files, so that a key may hold any run id.
        names = [_safe_name(p) for p in parts]
        return self.reduced_dir / _RESULTS / Path(*names[:-1]) / f"{names[-1]}.h5"

    def write_result(
        self,
        key: str,
        arrays: Mapping[str, np.ndarray],
        attrs: Mapping[str, Any],
        *,
        durable: bool = True,
    ) -> None:
        """Write one reduced result atomically to ``reduced/results/<key>.h5``.

        Allowed in read mode too: a result file is replaced atomically and touches no run, so
        ``reduce`` may write results without blocking ingests.

        Layout (:data:`RESULT_FORMAT` 2): one dataset ``arrays`` holding every numeric array
        raveled end to end (float64 when they all are, else their raw bytes as uint8), and one
        attribute ``result_json``: ``{"format": 2, "attrs": {...}, "arrays": [{"name", "dtype",
        "shape", "offset"} ...]}`` (offset in elements of the dataset; a string array's values
        are in its entry, ``"values"``). One dataset and one attribute, whatever the number of
        arrays: writing HDF5 objects, not bytes, was the cost of many small results.

        Parameters
        ----------
        key : str
            ``/``-separated name, e.g. ``spectra/flex-yz-3400-r1``; any characters (each part
            is percent-encoded into a file or directory name), no empty, ``.`` or ``..`` part.
        arrays : Mapping[str, numpy.ndarray]
            Name (no ``/``) → array (numeric or string).
        attrs : Mapping[str, Any]
            JSON-able values (str, numbers, bools, None, lists, dicts); read back as Python
            values by :meth:`read_result`.
        durable : bool
            fsync the file and its directory before returning (survives a power cut). False:
            atomic only (temp file + ``os.replace``: a reader sees the old or the new file,
            never a torn one), for results that can be recomputed — an fsync per file is most
            of the cost of writing many small results.
        """
        final = self._result_path(key)
        entries: list[dict[str, Any]] = []
        numeric: list[np.ndarray] = []
        for name, arr in arrays.items():
            if "/" in name or not name:
                raise StoreError(f"store {self.root}: result {key}: bad array name {name!r}")
            a = np.asarray(arr)
            if a.dtype.kind in "UOS":
                entries.append(
                    {"name": name, "dtype": "str", "shape": list(a.shape), "values": a.tolist()}
                )
            else:
                entries.append({"name": name, "dtype": a.dtype.str, "shape": list(a.shape)})
                numeric.append(np.ascontiguousarray(a))
        as_float = all(a.dtype == np.float64 for a in numeric)
        parts = [a.ravel() if as_float else a.ravel().view(np.uint8) for a in numeric]
        offset = 0
        it = iter(parts)
        for e in entries:
            if e["dtype"] != "str":
                e["offset"] = offset
                offset += next(it).size
        blob = np.concatenate(parts) if parts else np.zeros(0)
        if not as_float:
            blob = blob.astype(np.uint8, copy=False)
        record = {"format": RESULT_FORMAT, "attrs": _canonical(dict(attrs)), "arrays": entries}
        with _writing(final.parent):
            final.parent.mkdir(parents=True, exist_ok=True)
        tmp = _tmp_name(final)
        try:
            with _writing(final):
                _write_result_file(tmp, blob, json.dumps(record, default=_json_default))
            with _writing(final):
                if durable:
                    _commit(tmp, final)
                else:
                    os.replace(tmp, final)
        except BaseException:
            with contextlib.suppress(OSError):
                tmp.unlink()
            raise

    def write_results(
        self, items: Iterable[tuple[str, tuple[Mapping[str, np.ndarray], Mapping[str, Any]]]]
    ) -> None:
        """:meth:`write_result` of many results, durable together.

        Each file is written and renamed into place atomically (a reader sees the old or the
        new one); then the files and their directories are fsync'ed in one threaded pass, as
        ingest does for runs, instead of two fsyncs per file one after the other. On return
        every result is durable.
        """
        paths = []
        for key, (arrays, attrs) in items:
            self.write_result(key, arrays, attrs, durable=False)
            paths.append(self._result_path(key))
        if paths:
            _fsync_many(paths)
            _fsync_many(sorted({p.parent for p in paths}))

    def read_result(self, key: str) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Read a result written by :meth:`write_result`: ``(arrays, attrs)``.

        Reads both layouts: format 2 (one dataset, one attribute) and the 0.x one (a dataset
        per array, attributes in ``attrs_json``).

        Raises
        ------
        StoreError
            No such result (the message lists a few keys that exist), or a result of a newer
            format.
        """
        path = self._result_path(key)
        if not path.is_file():
            have = self.result_keys()
            raise StoreError(
                f"store {self.root} has no result {key!r}"
                + (
                    f"; it has {', '.join(have[:5])}{' ...' if len(have) > 5 else ''}"
                    if have
                    else "; run `mvtest reduce` first"
                )
            )
        arrays: dict[str, np.ndarray] = {}
        try:
            text, blob = _read_result_file(path, with_arrays=True)
            if text is not None:  # format 2: one dataset, one JSON attribute
                record = json.loads(text)
                if int(record.get("format", 0)) > RESULT_FORMAT:
                    raise StoreError(
                        f"store {self.root}: result {key} has format {record['format']}, "
                        f"newer than this mvtest ({__version__}) reads ({RESULT_FORMAT})"
                    )
                for e in record["arrays"]:
                    shape = tuple(e["shape"])
                    if e["dtype"] == "str":
                        arrays[e["name"]] = np.asarray(e["values"], dtype=str).reshape(shape)
                        continue
                    dt = np.dtype(e["dtype"])
                    count = math.prod(shape)
                    off = int(e["offset"])
                    if blob.dtype == np.uint8:
                        raw = blob[off : off + count * dt.itemsize]
                        arrays[e["name"]] = raw.view(dt).reshape(shape).copy()
                    else:
                        arrays[e["name"]] = blob[off : off + count].reshape(shape).copy()
                attrs = record["attrs"]
            else:
                with h5py.File(path, "r", locking=False) as f:
                    # the 0.x layout: a dataset per array, attributes in attrs_json
                    for name, dset in f.items():
                        if h5py.check_string_dtype(dset.dtype) is not None:
                            arrays[name] = np.asarray(dset.asstr()[()], dtype=str)
                        else:
                            arrays[name] = dset[()]
                    attrs = json.loads(_to_str(f.attrs["attrs_json"]))
        except StoreError:
            raise
        except (OSError, RuntimeError, KeyError, ValueError, TypeError, AttributeError) as exc:
            env = environment_failure(exc, path) if not isinstance(exc, KeyError) else None
            if env is not None and env.errno != errno.ENOENT:
                raise env from None
            raise self._damaged_result(key, path, type(exc).__name__) from None
        if not isinstance(attrs, dict):
            raise self._damaged_result(key, path, "attrs_json is no object")
        return arrays, attrs

    def _damaged_result(self, key: str, path: Path, why: str) -> StoreError:
        # deleting reduce's state makes the next reduce rewrite every result (the per-run
        # spectra come from its cache, or are recomputed where damaged)
        return StoreError(
            f"store {self.root}: result {key!r} ({path.relative_to(self.root)}) is damaged "
            f"({why}); delete {self.reduced_dir / 'reduce-state.json'} and run `mvtest reduce`"
        )

    def read_result_attrs(self, key: str) -> dict[str, Any]:
        """The ``attrs`` of a result alone (:meth:`read_result` without reading its arrays).

        Raises
        ------
        StoreError
            No such result, or a result of a newer format.
        """
        path = self._result_path(key)
        if not path.is_file():
            raise StoreError(f"store {self.root} has no result {key!r}")
        try:
            text, _ = _read_result_file(path, with_arrays=False)
            if text is None:
                with h5py.File(path, "r", locking=False) as f:
                    return json.loads(_to_str(f.attrs["attrs_json"]))
            record = json.loads(text)
        except (OSError, RuntimeError, KeyError, ValueError, TypeError, AttributeError) as exc:
            env = environment_failure(exc, path) if not isinstance(exc, KeyError) else None
            if env is not None and env.errno != errno.ENOENT:
                raise env from None
            raise self._damaged_result(key, path, type(exc).__name__) from None
        if int(record.get("format", 0)) > RESULT_FORMAT:
            raise StoreError(
                f"store {self.root}: result {key} has format {record['format']}, newer than "
                f"this mvtest ({__version__}) reads ({RESULT_FORMAT})"
            )
        return record["attrs"]

    def result_keys(self, prefix: str = "") -> list[str]:
        """Keys of the stored results starting with ``prefix``, sorted."""
        base = self.reduced_dir / _RESULTS
        if not base.is_dir():
            return []
        keys = []
        for p in base.rglob("*.h5"):
            rel = p.relative_to(base)
            if not p.is_file() or any(part.startswith(".") for part in rel.parts):
                continue  # temp files (and directories that happen to end in .h5)
            key = "/".join(urllib.parse.unquote(part) for part in rel.with_suffix("").parts)
            if key.startswith(prefix):
                keys.append(key)
        return sorted(keys)


#: The ``result_json`` attribute's type: a variable-length UTF-8 string (as h5py writes a str).
_RESULT_JSON_TYPE = h5py.h5t.py_create(h5py.string_dtype("utf-8"), logical=True)


def _write_result_file(path: Path, blob: np.ndarray, text: str) -> None:
    """A result file: dataset ``arrays`` = ``blob``, attribute ``result_json`` = ``text``.

    The same file as ``h5py.File(path, "w")`` + ``create_dataset("arrays", data=blob)`` +
    ``attrs["result_json"] = text`` (earliest-format file, contiguous dataset, no object
    timestamps, no file lock), written through h5py's low-level API: the high-level
    objects' set-up was about a third of writing a small result, once per run.
    """
    fapl = h5py.h5p.create(h5py.h5p.FILE_ACCESS)
    fapl.set_libver_bounds(h5py.h5f.LIBVER_EARLIEST, h5py.h5f.LIBVER_LATEST)
    fapl.set_file_locking(False, ignore_when_disabled=False)
    fcpl = h5py.h5p.create(h5py.h5p.FILE_CREATE)
    fcpl.set_obj_track_times(False)
    fid = h5py.h5f.create(os.fsencode(path), h5py.h5f.ACC_TRUNC, fapl=fapl, fcpl=fcpl)
    try:
        dcpl = h5py.h5p.create(h5py.h5p.DATASET_CREATE)
        dcpl.set_obj_track_times(False)
        dset = h5py.h5d.create(
            fid,
            b"arrays",
            h5py.h5t.py_create(blob.dtype),
            h5py.h5s.create_simple(blob.shape),
            dcpl=dcpl,
        )
        if blob.size:
            dset.write(h5py.h5s.ALL, h5py.h5s.ALL, np.ascontiguousarray(blob))
        dset.close()
        attr = h5py.h5a.create(
            fid, b"result_json", _RESULT_JSON_TYPE, h5py.h5s.create(h5py.h5s.SCALAR)
        )
        attr.write(np.array(text, dtype=h5py.string_dtype("utf-8")))
        attr.close()
    finally:
        fid.close()


def _read_run_file(path: Path) -> tuple[dict[str, Any], np.ndarray] | None:
    """``(info, data)`` of a :data:`RUN_FORMAT` run file through h5py's low-level API, or None.

    The same values as :meth:`Store._info_from_file` and ``f["data"][()]`` (the ``run_json``
    attribute parsed, the float64 samples), without the high-level objects' set-up: those
    (the file, its attribute manager, each attribute and the dataset) were most of reading a
    short run's few hundred kB, once per run. None for anything else — the 0.1 layout, a
    record whose ``run_json`` is a dataset, another dtype, any error (a missing or damaged
    file): the caller reads it through :meth:`Store._open_run`, whose errors name the run.
    """
    try:
        fapl = h5py.h5p.create(h5py.h5p.FILE_ACCESS)
        fapl.set_file_locking(False, ignore_when_disabled=False)
        fid = h5py.h5f.open(os.fsencode(path), h5py.h5f.ACC_RDONLY, fapl=fapl)
    except (OSError, RuntimeError, ValueError, TypeError):
        return None
    try:
        if not (h5py.h5a.exists(fid, b"mvtest_run_format") and h5py.h5a.exists(fid, b"run_json")):
            return None
        attr = h5py.h5a.open(fid, b"mvtest_run_format")
        fmt = np.zeros(attr.shape, dtype=attr.dtype)
        attr.read(fmt)
        attr.close()
        if fmt.size != 1 or fmt.dtype.kind not in "iu" or int(fmt.flat[0]) != RUN_FORMAT:
            return None
        attr = h5py.h5a.open(fid, b"run_json")
        if not attr.get_type().is_variable_str() or attr.shape != ():
            attr.close()
            return None
        dtype = attr.dtype  # as h5py's attrs[...] reads it: memory type from the dtype
        value = np.zeros(attr.shape, dtype=dtype)
        attr.read(value, mtype=h5py.h5t.py_create(dtype))
        attr.close()
        dset = h5py.h5d.open(fid, b"data")
        space = dset.get_space()
        if dset.dtype != np.float64 or len(space.shape) != 2:
            dset.close()
            return None
        data = np.empty(space.shape, dtype=np.float64)
        if data.size:
            dset.read(h5py.h5s.ALL, h5py.h5s.ALL, data)
        dset.close()
        rec = dict(json.loads(_to_str(value.flat[0])))
    except (OSError, RuntimeError, KeyError, ValueError, TypeError):
        return None
    finally:
        fid.close()
    try:
        info = {k: rec.get(k, _META_DEFAULTS.get(k)) for k in _META_FIELDS}
        info["extra"] = rec["extra"]
        info["fs_hz"] = float(rec["fs_hz"])
        info["start_time"] = rec["start_time"] or None
        for k in ("channels", "provenance", "warnings"):
            info[k] = rec[k]
    except (KeyError, TypeError, ValueError):
        return None
    return info, data


def _read_result_file(path: Path, *, with_arrays: bool) -> tuple[str | None, np.ndarray | None]:
    """``(result_json, arrays)`` of a format-2 result file; ``(None, None)`` for the 0.x layout.

    h5py's low-level API (what ``h5py.File(path)``, ``attrs["result_json"]`` and
    ``["arrays"][()]`` do, without the high-level objects' set-up, which was most of reading a
    small result). Errors are h5py's (OSError for a file that is no HDF5, KeyError for a
    missing dataset), as through the high-level API.
    """
    fapl = h5py.h5p.create(h5py.h5p.FILE_ACCESS)
    fapl.set_file_locking(False, ignore_when_disabled=False)
    fid = h5py.h5f.open(os.fsencode(path), h5py.h5f.ACC_RDONLY, fapl=fapl)
    try:
        if not h5py.h5a.exists(fid, b"result_json"):
            return None, None
        attr = h5py.h5a.open(fid, b"result_json")
        if not attr.get_type().is_variable_str():  # not as mvtest writes it: h5py's reading
            attr.close()
            with h5py.File(path, "r", locking=False) as f:
                return _to_str(f.attrs["result_json"]), f["arrays"][()] if with_arrays else None
        dtype = attr.dtype  # as h5py's attrs[...] reads it: memory type from the dtype
        value = np.zeros(attr.shape, dtype=dtype)
        attr.read(value, mtype=h5py.h5t.py_create(dtype))
        attr.close()
        text = _to_str(value.flat[0])
        blob = None
        if with_arrays:
            dset = h5py.h5d.open(fid, b"arrays")
            space = dset.get_space()
            blob = np.empty(space.shape, dtype=dset.dtype)
            if blob.size:
                dset.read(h5py.h5s.ALL, h5py.h5s.ALL, blob)
            dset.close()
        return text, blob
    finally:
        fid.close()


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    return str(obj)


def _provenance_value(v: Any) -> Any:
    if isinstance(v, str | bool | int | float):
        return v
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, Path):
        return str(v)
    if v is None:
        return ""
    return json.dumps(_canonical(v), sort_keys=True, default=str)


@contextlib.contextmanager
def reading_results(path: str | os.PathLike[str]) -> Iterator[None]:
    """Hold a store's shared store and results locks while its reduced tables are read.

    What a report and an identification do: a reduce started meanwhile gets exit code 3
    instead of rewriting the tables under the reader, and an ingest waits likewise. A path that
    is not a store (a bare ``reduced/`` folder) is read without a lock: the reader's own checks
    say what is wrong with it.

    Raises
    ------
    StoreLockedError
        A reduce holds the results (or an ingest the store) exclusively.
    """
    try:
        held = Store.open(path, mode="r", shared=True, results="shared")
    except StoreLockedError:
        raise
    except StoreError:
        yield
        return
    try:
        yield
    finally:
        held.close()
