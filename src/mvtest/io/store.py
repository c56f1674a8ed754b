"""The run store: a directory of per-run HDF5 files that survives crashes and concurrent use.

Layout (see ``docs/store.md``)::

    STORE/
      mvtest-store.json        format marker {"format": "mvtest-store", "version": 1, ...}
      campaign.json            rig, campaign name, manifest path + sha256 (atomic rewrite)
      runs/<run_id>.h5         one HDF5 file per run (written to a temp file, then renamed)
      .lock                    fcntl.flock lock file; the holder's pid is written inside
      reduced/                 owned by ``mvtest reduce``; results/<key>.h5 through this API

Crash safety comes from one rule: a file under a final name is always complete. Every file is
written under a temporary name (``.<name>.tmp-<pid>``), flushed and fsync'ed, renamed with
:func:`os.replace` (atomic on POSIX) and the directory is fsync'ed so the rename itself is
durable. A ``kill -9`` at any moment therefore leaves either the old state or the new one, plus
perhaps a stale temp file, which readers ignore and the next writer removes.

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
import os
import re
import urllib.parse
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import h5py
import numpy as np

from mvtest import __version__
from mvtest.errors import StoreError, StoreLockedError
from mvtest.io.run import ChannelInfo, Run, RunMeta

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
#: Store layout version this code reads and writes.
FORMAT_VERSION = 1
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
        raise StoreError(f"unknown compression {name!r} (known: {', '.join(CODECS)})") from None


_MARKER = "mvtest-store.json"
_CAMPAIGN = "campaign.json"
_LOCK = ".lock"
_RUNS = "runs"
_REDUCED = "reduced"
_RESULTS = "results"
_TMP_RE = re.compile(r"^\..*\.tmp-\d+$")
_CHANNEL_DTYPE = np.dtype(
    [
        ("name", h5py.string_dtype()),
        ("quantity", h5py.string_dtype()),
        ("unit", h5py.string_dtype()),
        ("axis", h5py.string_dtype()),
        ("source", h5py.string_dtype()),
        ("sensitivity", np.float64),
        ("sensitivity_unit", h5py.string_dtype()),
        ("sign", np.int8),
    ]
)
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
)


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
def _fsync_dir(path: Path) -> None:
    """Make a rename or unlink in ``path`` durable (the directory entry itself is data)."""
    fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _tmp_name(final: Path) -> Path:
    return final.with_name(f".{final.name}.tmp-{os.getpid()}")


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
        ``"r"`` (no lock; runs and campaign are read-only) or ``"a"`` (holds the lock).
    """

    def __init__(self, root: Path, mode: str, lock_fd: int | None) -> None:
        self.root = root
        self.reduced_dir = root / _REDUCED
        self.mode = mode
        self._lock_fd = lock_fd
        self._owner_pid = os.getpid()  # a forked child must never touch the parent's lock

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
            msg = f"store {root}: cannot create the directory ({exc.strerror})"
            raise StoreError(msg) from None
        fd = cls._acquire_lock(root) if lock else None
        try:
            if (root / _MARKER).exists():
                cls._check_marker(root)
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
                os.close(fd)
            raise
        return store

    @classmethod
    def open(cls, path: str | os.PathLike[str], *, mode: str = "r") -> Store:
        """Open an existing store.

        Parameters
        ----------
        path : path-like
            Store directory.
        mode : {"r", "a"}
            ``"r"``: read without a lock (``ls``, ``reduce``, ``report``); ``"a"``: take the
            writer lock and allow :meth:`write_run` / :meth:`write_campaign`.

        Raises
        ------
        StoreError
            ``path`` is not an mvtest store, or of another version, or ``mode`` is unknown.
        StoreLockedError
            ``mode="a"`` and another process holds the lock.
        """
        if mode not in ("r", "a"):
            raise StoreError(f"store {path}: mode must be 'r' or 'a', got {mode!r}")
        root = Path(path).absolute()
        if not root.is_dir():
            raise StoreError(f"store {root} does not exist (run `mvtest ingest` first)")
        if not (root / _MARKER).exists():
            raise StoreError(f"{root} is not an mvtest store (no {_MARKER})")
        cls._check_marker(root)
        fd = cls._acquire_lock(root) if mode == "a" else None
        store = cls(root, mode, fd)
        if fd is not None:
            store._clean_stale_tmp()
        return store

    @staticmethod
    def _is_own_leftover(p: Path) -> bool:
        """What a store creation killed before its marker was written may leave behind."""
        if p.name in (_LOCK, _RUNS) and (p.name == _LOCK or not any(p.iterdir())):
            return True
        return bool(_TMP_RE.match(p.name))

    @staticmethod
    def _check_marker(root: Path) -> None:
        try:
            marker = json.loads((root / _MARKER).read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise StoreError(f"store {root}: {_MARKER} is unreadable ({exc})") from None
        if not isinstance(marker, dict) or marker.get("format") != FORMAT:
            raise StoreError(f"{root} is not an mvtest store ({_MARKER} has no format {FORMAT!r})")
        if marker.get("version") != FORMAT_VERSION:
            raise StoreError(
                f"store {root} has format version {marker.get('version')}; this mvtest "
                f"({__version__}) reads version {FORMAT_VERSION}"
            )

    @staticmethod
    def _acquire_lock(root: Path) -> int:
        lock_path = root / _LOCK
        # O_CREAT without O_TRUNC: truncating before we hold the lock would erase the holder's pid.
        fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                msg = f"store {root}: cannot lock {lock_path} ({exc.strerror})"
                raise StoreError(msg) from None
            try:
                pid = lock_path.read_text().strip() or "unknown"
            except OSError:
                pid = "unknown"
            raise StoreLockedError(
                f"store {root} is locked by another mvtest process (pid {pid}); wait for it "
                f"or remove {lock_path} if no such process runs"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        return fd

    def close(self) -> None:
        """Release the writer lock (if held). The store object must not write afterwards."""
        if self._lock_fd is not None and os.getpid() == self._owner_pid:
            # Empty the pid first so a later reader of .lock does not name a finished process.
            with contextlib.suppress(OSError):
                os.ftruncate(self._lock_fd, 0)
            os.close(self._lock_fd)
            self._lock_fd = None
            self.mode = "r"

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
        """Remove temp files left by killed writers (we hold the lock, so none is live)."""
        dirs = [self.root, self.root / _RUNS]
        results = self.reduced_dir / _RESULTS
        if results.is_dir():
            dirs.extend(p for p in results.rglob("*") if p.is_dir())
            dirs.append(results)
        for d in dirs:
            if not d.is_dir():
                continue
            removed = False
            for p in d.iterdir():
                if _TMP_RE.match(p.name) and p.is_file():
                    with contextlib.suppress(OSError):
                        p.unlink()
                        removed = True
            if removed:
                _fsync_dir(d)

    # -- runs: reading ---------------------------------------------------------------------
    def _run_path(self, run_id: str) -> Path:
        return self.root / _RUNS / _run_filename(run_id)

    def run_ids(self) -> list[str]:
        """Ids of the complete runs in the store, sorted (temp files are ignored)."""
        runs = self.root / _RUNS
        if not runs.is_dir():
            return []
        return sorted(
            _run_id_from_filename(p.name)
            for p in runs.iterdir()
            if p.name.endswith(".h5") and not p.name.startswith(".")
        )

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
            msg = f"store {self.root}: run {run_id} ({path.name}) is unreadable ({exc})"
            raise StoreError(msg) from None
        try:
            yield f
        finally:
            f.close()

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
        info: dict[str, Any] = {k: _attr_value(a[k]) for k in _META_FIELDS}
        info["extra"] = json.loads(_to_str(a["extra"]))
        info["fs_hz"] = float(a["fs_hz"])
        n_ch, n = f["data"].shape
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

    def read_run(self, run_id: str) -> Run:
        """Load a whole run (samples as float64, SI) into memory."""
        with self._open_run(run_id) as f:
            info = self._info_from_file(f)
            data = f["data"][()]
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
            names = [_to_str(n) for n in f["channels"]["name"]]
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
            return _to_str(f.attrs["fingerprint"])

    # -- runs: writing ---------------------------------------------------------------------
    def write_run(self, run: Run, *, replace: bool = False, compression: str | None = None) -> str:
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

        Returns
        -------
        str
            ``"ingested"``, or ``"skipped"`` when the store already holds the same run (same
            id, same source hash and same metadata).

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
            with self._open_run(run.run_id) as f:
                old_meta = _to_str(f.attrs["meta_sha256"])
                old_src = _to_str(f["provenance"].attrs.get("source_sha256", ""))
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
            self._write_run_file(tmp, run, new_meta, codec)
            _commit(tmp, final)
        except BaseException:
            with contextlib.suppress(OSError):
                tmp.unlink()
            raise
        return "ingested"

    @staticmethod
    def _write_run_file(
        path: Path, run: Run, meta_hash: str, codec: tuple[str | None, bool] = COMPRESSION
    ) -> None:
        data = np.ascontiguousarray(run.data, dtype=np.float64)
        with contextlib.ExitStack() as stack:
            if data.nbytes >= _HASH_IN_THREAD_BYTES:
                # hashlib releases the GIL, h5py's write does not: hash on another core while
                # HDF5 copies the samples (a 6.4 MB run: ~5 ms each). Awaited before the
                # attributes that need it are written, so the file is complete as before.
                pool = stack.enter_context(
                    cf.ThreadPoolExecutor(max_workers=1, thread_name_prefix="mvtest-datahash")
                )
                hashing = pool.submit(_sha256_hex, data)
            else:
                hashing = None
            Store._write_run_h5(path, run, meta_hash, codec, data, hashing)

    @staticmethod
    def _write_run_h5(
        path: Path,
        run: Run,
        meta_hash: str,
        codec: tuple[str | None, bool],
        data: np.ndarray,
        hashing: cf.Future[str] | None,
    ) -> None:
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
            a = f.attrs
            a["mvtest_run_format"] = FORMAT_VERSION
            for k in _META_FIELDS:
                a[k] = getattr(run.meta, k)
            a["extra"] = json.dumps(_canonical(dict(run.meta.extra)), sort_keys=True, default=str)
            a["fs_hz"] = float(run.fs_hz)
            a["start_time"] = run.start_time.isoformat() if run.start_time else ""
            a["meta_sha256"] = meta_hash
            data_hash = _sha256_hex(data) if hashing is None else hashing.result()
            a["data_sha256"] = data_hash
            a["fingerprint"] = hashlib.sha256((meta_hash + data_hash).encode()).hexdigest()
            ch = np.array(
                [
                    (
                        c.name,
                        c.quantity,
                        c.unit,
                        c.axis,
                        c.source,
                        float(c.sensitivity),
                        c.sensitivity_unit,
                        int(c.sign),
                    )
                    for c in run.channels
                ],
                dtype=_CHANNEL_DTYPE,
            )
            f.create_dataset("channels", data=ch)
            prov = f.create_group("provenance")
            full = dict(run.provenance)
            full.setdefault("mvtest_version", __version__)
            full.setdefault("ingested_at", dt.datetime.now(dt.UTC).isoformat(timespec="seconds"))
            full["h5py_version"] = h5py.version.version
            full["hdf5_version"] = h5py.version.hdf5_version
            for k, v in full.items():
                prov.attrs[str(k)] = _provenance_value(v)
            f.create_dataset(
                "warnings",
                data=np.array(list(run.warnings), dtype=object),
                dtype=h5py.string_dtype(),
            )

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
        final.parent.mkdir(parents=True, exist_ok=True)
        tmp = _tmp_name(final)
        try:
            with h5py.File(tmp, "w", locking=False) as f:
                for name, arr in arrays.items():
                    if "/" in name or not name:
                        msg = f"store {self.root}: result {key}: bad array name {name!r}"
                        raise StoreError(msg)
                    a = np.asarray(arr)
                    if a.dtype.kind in "UO":
                        f.create_dataset(name, data=a.astype(object), dtype=h5py.string_dtype())
                    else:
                        f.create_dataset(name, data=a)
                f.attrs["attrs_json"] = json.dumps(_canonical(dict(attrs)), default=_json_default)
            if durable:
                _commit(tmp, final)
            else:
                os.replace(tmp, final)
        except BaseException:
            with contextlib.suppress(OSError):
                tmp.unlink()
            raise

    def read_result(self, key: str) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Read a result written by :meth:`write_result`: ``(arrays, attrs)``.

        Raises
        ------
        StoreError
            No such result (the message lists a few keys that exist).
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
        with h5py.File(path, "r", locking=False) as f:
            arrays: dict[str, np.ndarray] = {}
            for name, dset in f.items():
                if h5py.check_string_dtype(dset.dtype) is not None:
                    arrays[name] = dset.asstr()[()]
                    arrays[name] = np.asarray(arrays[name], dtype=str)
                else:
                    arrays[name] = dset[()]
            attrs = json.loads(_to_str(f.attrs["attrs_json"]))
        return arrays, attrs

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
