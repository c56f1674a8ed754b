"""Ingest a campaign: every run of a manifest, read, calibrated, validated, into the store.

:func:`ingest_campaign` is what ``mvtest ingest`` calls. It loads the manifest first (a bad
manifest fails before anything is written), takes the store's writer lock, then handles one run
at a time, writing the previous run in a thread meanwhile, so memory stays bounded by two runs: a
run whose source and manifest entry are unchanged is skipped without parsing its file, a bad
run fails alone (its one-line message is kept) and the others go on. The library never prints;
progress goes to a callback.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import dataclasses
import datetime as dt
import hashlib
import json
import os
import re
import signal
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mvtest import __version__
from mvtest.errors import MvtestError, StoreError
from mvtest.io.build import build_run_hashed, source_sha256
from mvtest.io.manifest import load_manifest
from mvtest.io.run import Run, RunMeta
from mvtest.io.store import Store, _canonical, _dataclass_to_dict, codec_of, entry_sha256

#: Runs are made durable in batches (write N temp files, one sync pass, N renames, one fsync of
#: ``runs/``) and reported only then. A batch is committed once it holds ``limit`` runs — 1 for
#: the first batch, doubling after each commit up to this — or :data:`BATCH_BYTES` of samples,
#: or its oldest run has waited :data:`BATCH_SECONDS`: the first runs land at once, a long
#: campaign pays one sync per 64 runs, and a run is never held back long.
BATCH_RUNS = 64
#: Sample bytes (float64) after which a batch is committed whatever its count.
BATCH_BYTES = 256 << 20
#: Longest wait (s) of a written run for its batch's commit.
BATCH_SECONDS = 0.5
#: A run of more sample bytes (float64) than this is written before the next run is read, not
#: while it is: memory then stays one large run (plus at most this much) instead of two.
OVERLAP_BYTES = 64 << 20

__all__ = ["IngestSummary", "ProgressCallback", "ingest_campaign", "list_runs"]

#: ``progress(done, total, run_id, status)``: called with status ``"reading"`` before a run is
#: read and with ``"ingested"``, ``"skipped"`` or ``"failed"`` once it is settled, in manifest
#: order (a run's ``"reading"`` may come before the previous run's settlement).
ProgressCallback = Callable[[int, int, str, str], None]


@dataclass(frozen=True)
class IngestSummary:
    """What an ingest did.

    Attributes
    ----------
    ingested : list of str
        Ids of the runs written (new, or replaced with ``replace=True``).
    skipped : list of str
        Ids of the runs already in the store unchanged.
    failed : list of (str, str)
        ``(run_id, message)`` for every run that could not be ingested.
    store : Path
        The store directory.
    warnings : list of (str, str)
        ``(run_id, warning)`` for every validation warning of the runs ingested or skipped
        (as stored: a re-ingest reports the same), in manifest order.
    """

    ingested: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    failed: list[tuple[str, str]] = field(default_factory=list)
    store: Path = Path()
    warnings: list[tuple[str, str]] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """No run failed."""
        return not self.failed

    def to_dict(self) -> dict[str, Any]:
        """The ``--json`` form: counts, the failures, and the store path."""
        return {
            "ingested": len(self.ingested),
            "skipped": len(self.skipped),
            "failed": [{"run_id": r, "error": m} for r, m in self.failed],
            "store": str(self.store),
            # added beside the counts: one entry per warning, never a joined string
            "warnings": [{"run_id": r, "warning": w} for r, w in self.warnings],
        }


def _campaign_info(campaign: Any, failed: Sequence[tuple[str, str]] = ()) -> dict[str, Any]:
    info = {
        "name": campaign.name,
        "description": campaign.description,
        "manifest_path": str(campaign.path),
        "manifest_sha256": campaign.sha256,
        "rig": campaign.rig_dict(),
        "min_resolution_hz": campaign.min_resolution_hz,
        "spin_tolerance": campaign.spin_tolerance,
        "mvtest_version": __version__,
        # what the report needs to say which runs never reached the store, and why
        "manifest_runs": [_run_entry(spec.meta) for spec in campaign.runs],
        "ingest_failed": dict(sorted(failed)),
    }
    if getattr(campaign, "requirements", None) is not None:
        info["requirements"] = campaign.requirements.to_dict()
    return info


def _run_entry(meta: Any) -> dict[str, Any]:
    """A manifest run as campaign.json lists it (``manifest_runs``, docs/store.md)."""
    return {
        "run_id": meta.run_id,
        "kind": meta.kind,
        "system": meta.system,
        "configuration": meta.configuration,
        "plane": meta.plane,
        "speed_rpm": float(meta.speed_rpm),
        "added_mass_kg": float(meta.added_mass_kg),
        "speed_start_rpm": float(meta.speed_start_rpm),
        "speed_end_rpm": float(meta.speed_end_rpm),
    }


def _entry_hash(campaign: Any, spec: Any) -> str:
    """Hash of everything in the manifest that shapes this run's stored content."""
    return entry_sha256(
        {
            "meta": spec.meta,
            "fs_hz": spec.fs_hz,  # the file is meta.source (relative): a moved campaign still skips
            "channels": dict(campaign.channels.get(spec.meta.system, {})),
            "min_resolution_hz": campaign.min_resolution_hz,
            "spin_tolerance": campaign.spin_tolerance,
        }
    )


class _EntryHasher:
    """:func:`_entry_hash` for every run of a campaign, the shared parts serialised once.

    The channel map is the same for every run of a system and is most of an entry: its JSON is
    made once per system and the entry's canonical JSON (keys sorted, as
    :func:`~mvtest.io.store.entry_sha256` writes it) assembled around it, so the hash is the
    same bytes' hash, at a fraction of the cost (10,000 runs: ~1 s less on a re-ingest).
    """

    def __init__(self, campaign: Any) -> None:
        self.campaign = campaign
        self.channels: dict[str, str] = {}
        self.tail = (
            f',"min_resolution_hz":{_json(campaign.min_resolution_hz)}'
            f',"spin_tolerance":{_json(campaign.spin_tolerance)}}}'
        )

    def __call__(self, spec: Any) -> str:
        system = spec.meta.system
        ch = self.channels.get(system)
        if ch is None:
            ch = self.channels[system] = _json(dict(self.campaign.channels.get(system, {})))
        text = f'{{"channels":{ch},"fs_hz":{_json(spec.fs_hz)},"meta":{_json(spec.meta)}{self.tail}'
        return hashlib.sha256(text.encode("utf-8")).hexdigest()


_PLAIN = (str, int, float, bool, type(None))
_RUNMETA_FIELDS = dataclasses.fields(RunMeta)


def _json(obj: Any) -> str:
    """One value as :func:`~mvtest.io.store.entry_sha256` serialises it."""
    if isinstance(obj, _PLAIN):
        return json.dumps(obj, default=str)
    if isinstance(obj, RunMeta):
        fields = {f.name: getattr(obj, f.name) for f in _RUNMETA_FIELDS if f.name != "extra"}
        if all(isinstance(v, _PLAIN) for v in fields.values()):
            # RunMeta's plain fields need no canonical pass; its free-form extra does.
            fields["extra"] = _canonical(_dataclass_to_dict(obj.extra))
            return json.dumps(fields, sort_keys=True, separators=(",", ":"), default=str)
    return json.dumps(
        _canonical(_dataclass_to_dict(obj)), sort_keys=True, separators=(",", ":"), default=str
    )


def _check_same_campaign(store: Store, campaign: Any) -> None:
    held = store.campaign()
    if store.run_ids() and held.get("name") not in (None, campaign.name):
        raise StoreError(
            f"store {store.root} holds campaign {held.get('name')!r} (from "
            f"{held.get('manifest_path', '?')}); {campaign.path} is campaign {campaign.name!r}: "
            "ingest it into another store"
        )


class _Batches:
    """The settling of runs in manifest order, each only once its batch is committed.

    ``settle_later`` queues a run's outcome; outcomes wait while any run written before them
    is still staged in the store, so the callbacks keep the manifest's order and a run is
    reported ("ingested", or counted in ``--json``) only after its sync.

    With a ``committer`` (the serial ingest's writer thread, set by :func:`_ingest_serial`) a
    full batch's sync pass runs there, behind the writes already queued and before the next
    ones, while this thread reads the next run: its outcomes are settled once that pass has
    returned (checked at every :meth:`add`; :meth:`flush` waits for it). A commit's error is
    raised here at that check, before any later run is settled.
    """

    def __init__(
        self, store: Store, settle: Callable[[str, str], None], written: Callable[..., None]
    ) -> None:
        self.store = store
        self.settle = settle
        self.written = written
        # (run id, status, its manifest entry hash when it was rebuilt): never the Run itself,
        # so a batch holds no samples in memory.
        self.queue: list[tuple[str, str, str | None]] = []
        self.limit = 1
        self.bytes = 0
        self.since: float | None = None
        #: Where a full batch is committed without waiting (None: here, at once).
        self.committer: cf.Executor | None = None
        #: The commit in flight on the committer and the outcomes that wait for it.
        self.committing: tuple[cf.Future[list[str]], list[tuple[str, str, str | None]]] | None
        self.committing = None

    def add(self, rid: str, status: str, run: Run | None = None, nbytes: int = 0) -> None:
        if self.committing is not None and self.committing[0].done():
            self._settle_committed()
        entry = None if run is None else str(run.provenance.get("manifest_entry_sha256", ""))
        self.queue.append((rid, status, entry))
        if not self.store.staged:
            if self.committing is None:
                self.flush()  # nothing waits for a sync: report at once
            return  # else settled after the commit in flight, in order
        if nbytes:
            self.bytes += nbytes
            if self.since is None:
                self.since = time.monotonic()
        if (
            len(self.store.staged) >= self.limit
            or self.bytes >= BATCH_BYTES
            or time.monotonic() - (self.since or 0.0) >= BATCH_SECONDS
        ):
            self.flush(wait=False)

    def _settle_committed(self) -> None:
        """Wait for the commit in flight (raising its error), then settle the runs it held."""
        assert self.committing is not None
        fut, queue = self.committing
        self.committing = None
        fut.result()
        self._settle(queue)

    def flush(self, wait: bool = True) -> None:
        """Commit the staged runs (one sync pass), then settle everything queued, in order.

        With ``wait=False`` and a :attr:`committer`, the sync pass is handed to the committer
        and the queued runs are settled once it has returned (:class:`_Batches`).
        """
        if self.committing is not None:
            self._settle_committed()  # an earlier batch first: the order of the reports
        self.bytes, self.since = 0, None
        queue, self.queue = self.queue, []
        if self.store.staged:
            self.limit = min(2 * self.limit, BATCH_RUNS)
            if not wait and self.committer is not None:
                self.committing = (self.committer.submit(self.store.commit_staged), queue)
                return
            self.store.commit_staged()
        self._settle(queue)

    def _settle(self, queue: list[tuple[str, str, str | None]]) -> None:
        for rid, status, entry in queue:
            if entry is None:
                self.settle(rid, status)
            else:
                self.written(rid, entry, status)


@dataclass(frozen=True)
class _Job:
    """One run to read: what a worker needs (picklable)."""

    run_id: str
    spec: Any
    provenance: dict[str, Any]


#: A built run and its samples' SHA-256 (hex, a future still hashing, or None: the store hashes).
_Built = tuple[Run, "str | cf.Future[str] | None"]


def _build(campaign: Any, job: _Job, hasher: cf.Executor | None = None) -> _Built | str:
    """Read one run; a user-facing failure comes back as its message.

    With ``hasher``, both hashes of the run (source file, samples) run there, the samples'
    one still going on return (:func:`~mvtest.io.build.build_run_hashed`).
    """
    try:
        return build_run_hashed(campaign, job.spec, provenance=job.provenance, hasher=hasher)
    except MvtestError as exc:
        return str(exc)


_WORKER_CAMPAIGN: Any = None


def _die_with_parent(parent_pid: int) -> None:
    """Make this worker end when the ingest process ends, even by ``kill -9``.

    A pool worker inherits both ends of its task queue, so it never sees end-of-file when the
    parent dies and would linger forever. Linux: ask the kernel for SIGKILL on the parent's
    death; elsewhere: a daemon thread that watches the parent pid.
    """
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        pr_set_pdeathsig = 1
        if libc.prctl(pr_set_pdeathsig, signal.SIGKILL, 0, 0, 0) != 0:
            raise OSError(ctypes.get_errno(), "prctl failed")
    except (OSError, AttributeError):

        def watch() -> None:
            while os.getppid() == parent_pid:
                time.sleep(0.5)
            os._exit(1)

        threading.Thread(target=watch, daemon=True).start()
    if os.getppid() != parent_pid:  # the parent died before we asked
        os._exit(1)


def _init_worker(campaign: Any, lock_fd: int | None, parent_pid: int) -> None:
    """Worker start-up (forked): die with the parent, drop the lock fd, keep the campaign.

    A forked worker shares the parent's open lock file; closing its descriptor (not unlocking,
    which would release the parent's lock too) makes sure only the parent holds the lock, so a
    killed ingest never leaves workers that keep the store locked.
    """
    global _WORKER_CAMPAIGN
    _die_with_parent(parent_pid)
    if lock_fd is not None:
        with contextlib.suppress(OSError):
            os.close(lock_fd)
    _WORKER_CAMPAIGN = campaign


def _build_in_worker(run_id: str, provenance: dict[str, Any]) -> tuple[Any, ...] | str:
    """Process-pool form of :func:`_build`; sends back the Run's parts (they pickle)."""
    campaign = _WORKER_CAMPAIGN
    built = _build(campaign, _Job(run_id, campaign.run(run_id), provenance))
    if isinstance(built, str):
        return built
    # the samples were hashed here, in the worker, while they were checked: the parent
    # (the only writer) writes them without hashing them again
    run, data_sha256 = built
    meta = dataclasses.replace(run.meta, extra=dict(run.meta.extra))  # proxies do not pickle
    return (
        meta,
        run.data,
        run.fs_hz,
        run.channels,
        dict(run.provenance),
        run.warnings,
        run.start_time,
        data_sha256,
    )


#: campaign.json key: run id -> hash of a manifest entry that differs from the one in the run's
#: provenance yet was found, by rebuilding the run, to give exactly the stored run (e.g. a new
#: ``spin_tolerance`` that changes no warning). Lets the next ingest skip it without parsing.
EQUIVALENT_ENTRIES = "equivalent_entry_sha256"


def _plan(
    campaign: Any,
    replace: bool,
    equivalent: dict[str, str],
    held: dict[str, dict[str, Any]],
) -> Iterator[tuple[str, str | None, _Job | None]]:
    """Per run: ``(run_id, settled_status_or_message, job)``: skip/fail early or a job to read.

    ``equivalent`` is :data:`EQUIVALENT_ENTRIES` of campaign.json; ``held`` the store's
    :meth:`~mvtest.io.store.Store.run_summaries` (the index: no run file is opened).
    """
    entry_hash = _EntryHasher(campaign)
    for spec in campaign.runs:
        rid = spec.meta.run_id
        entry = entry_hash(spec)
        provenance = {
            "source_path": str(spec.path),
            "manifest_path": str(campaign.path),
            "manifest_sha256": campaign.sha256,
            "manifest_entry_sha256": entry,
            "mvtest_version": __version__,
            "ingested_at": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        }
        old = held.get(rid)
        if old is None:
            # A new run: build_run hashes the source while it parses it (one pass of wall time).
            yield rid, None, _Job(rid, spec, provenance)
            continue
        try:
            src_sha = source_sha256(spec.path)
        except MvtestError as exc:
            yield rid, f"failed:run {rid} in {campaign.path.name}: {exc}", None
            continue
        old_src = str(old.get("source_sha256", ""))
        same_entry = entry in (old.get("manifest_entry_sha256"), equivalent.get(rid))
        if old_src == src_sha and same_entry:
            yield rid, "skipped", None
            continue
        if old_src != src_sha and not replace:
            # Fail before parsing: the store would refuse this run anyway.
            yield (
                rid,
                (
                    f"failed:run {rid} in {campaign.path.name}: source {spec.meta.source} changed "
                    f"since it was ingested (stored sha256 {old_src[:12]}, now {src_sha[:12]}); "
                    "use --replace to overwrite it"
                ),
                None,
            )
            continue
        yield rid, None, _Job(rid, spec, {**provenance, "source_sha256": src_sha})


def ingest_campaign(
    manifest_path: str | os.PathLike[str],
    store_path: str | os.PathLike[str],
    *,
    replace: bool = False,
    progress: ProgressCallback | None = None,
    jobs: int = 1,
    compression: str | None = None,
    allow_outside: bool = False,
) -> IngestSummary:
    """Ingest every run of a campaign manifest into a store.

    Parameters
    ----------
    manifest_path : path-like
        The campaign manifest (docs/manifest.md).
    store_path : path-like
        The store directory; created if it does not exist (only once the manifest is valid).
    replace : bool
        Overwrite stored runs whose source file or manifest entry changed; without it such a
        run fails with a message naming both source hashes.
    progress : ProgressCallback, optional
        ``progress(done, total, run_id, status)``, see :data:`ProgressCallback`.
    jobs : int
        Worker processes that read and calibrate runs (the store is written by this process
        alone). ``1`` reads in-process, one run at a time, while a thread writes the previous
        run (at most two runs in memory); memory grows with ``jobs``.
    compression : str, optional
        HDF5 filter for the samples, a name of :data:`mvtest.io.store.CODECS` (``none``,
        ``lzf``, ``lzf-shuffle``, ``gzip``); default none (docs/store.md has the measurements).
    allow_outside : bool
        Read run files and run tables outside the manifest's folder and its ``[campaign]
        data_roots`` (refused by default, :func:`mvtest.io.manifest.load_manifest`).

    Returns
    -------
    IngestSummary
        Runs ingested, skipped and failed (with their messages).

    Raises
    ------
    ManifestError
        The manifest is bad: nothing is written, the store is not created.
    StoreLockedError
        Another process is writing the store.
    StoreError
        The store is not a store, or holds another campaign.
    """
    if jobs < 1:
        raise ValueError(f"jobs must be >= 1, got {jobs}")
    codec_of(compression)  # an unknown name fails before anything is read or written
    campaign = load_manifest(manifest_path, allow_outside=allow_outside)
    summary = IngestSummary(store=Path(store_path).absolute())
    total = len(campaign.runs)
    done = 0
    equivalent: dict[str, str] = {}  # EQUIVALENT_ENTRIES, loaded from the store below

    def settle(rid: str, status: str) -> None:
        nonlocal done
        done += 1
        if status == "ingested":
            summary.ingested.append(rid)
        elif status == "skipped":
            summary.skipped.append(rid)
        else:
            summary.failed.append((rid, status.removeprefix("failed:")))
        if progress is not None:
            progress(done, total, rid, status if status in ("ingested", "skipped") else "failed")

    def written(rid: str, entry: str, status: str) -> None:
        # "skipped" here means the rebuilt run equals the stored one although the plan saw a
        # changed entry: remember the new entry so the next ingest skips it without reading.
        if status == "skipped":
            equivalent[rid] = entry
        else:
            equivalent.pop(rid, None)
        settle(rid, status)

    with Store.create_or_open(store_path) as store:
        _check_same_campaign(store, campaign)
        held = store.run_summaries()
        equivalent.update(
            (rid, str(h))
            for rid, h in store.campaign().get(EQUIVALENT_ENTRIES, {}).items()
            if rid in held
        )
        batches = _Batches(store, settle, written)
        plan = _plan(campaign, replace, equivalent, held)
        if jobs == 1:
            _ingest_serial(
                store, campaign, plan, replace, compression, progress, batches, lambda: done, total
            )
        else:
            _ingest_parallel(
                store,
                campaign,
                plan,
                replace,
                compression,
                jobs,
                progress,
                batches,
                lambda: done,
                total,
            )
        batches.flush()
        # manifest order, whatever order the workers finished in: the failure lines, --json
        # and campaign.json are the same with -j 1 and -j 2
        order = {spec.meta.run_id: i for i, spec in enumerate(campaign.runs)}
        summary.ingested.sort(key=lambda rid: order.get(rid, len(order)))
        summary.skipped.sort(key=lambda rid: order.get(rid, len(order)))
        summary.failed.sort(key=lambda f: order.get(f[0], len(order)))
        if summary.ingested or summary.skipped:
            store.compact_index()
            settled = set(summary.ingested) | set(summary.skipped)
            now = store.run_summaries()  # the index: one stat per run, no run file opened
            summary.warnings.extend(
                (rid, str(w))
                for spec in campaign.runs
                if (rid := spec.meta.run_id) in settled and rid in now
                for w in now[rid].get("warnings", [])
            )
        if summary.ingested or summary.skipped:
            info = _campaign_info(campaign, summary.failed)
            if equivalent:
                info[EQUIVALENT_ENTRIES] = dict(sorted(equivalent.items()))
            if store.campaign() != info:
                store.write_campaign(info)
    return summary


def _write(
    store: Store,
    batches: _Batches,
    rid: str,
    run: Run | str,
    replace: bool,
    compression: Any,
    data_sha256: str | None = None,
) -> None:
    """Stage one built run (or queue its failure) and commit the batch when it is full."""
    if isinstance(run, str):
        batches.add(rid, "failed:" + run)
        return
    try:
        status = store.write_run(
            run, replace=replace, compression=compression, commit=False, data_sha256=data_sha256
        )
    except StoreError as exc:
        batches.add(rid, f"failed:{exc}")
        return
    batches.add(rid, status, run, run.data.nbytes if status == "ingested" else 0)


def _ingest_serial(
    store: Store,
    campaign: Any,
    plan: Iterator[tuple[str, str | None, _Job | None]],
    replace: bool,
    compression: str | None,
    progress: ProgressCallback | None,
    batches: _Batches,
    done: Callable[[], int],
    total: int,
) -> None:
    """Read runs one at a time here while one writer thread stores the previous run.

    Writing run k (HDF5 write to its temp file) overlaps reading and validating run k + 1, and
    one hashing thread takes both hashes of each run: the source file's while it is parsed,
    the calibrated samples' (from their own buffer, no copy) while they are checked and
    written — hashlib releases the GIL, so on two cores the hashes cost little wall time. At
    most one write is in flight, so at most two runs are in memory — one when run k is larger
    than :data:`OVERLAP_BYTES` (it is written first).
    Written runs are committed in batches (:class:`_Batches`: one sync pass for many runs, made
    on the writer thread while the next run is read) and settled — "ingested", with the
    progress callback — only once committed, in the manifest's order, so a run reported
    ingested survives a crash. The writer is this process, under its lock; an exception other
    than a StoreError (disk full, a bug) ends the ingest after the write in flight has
    finished (runs staged but not committed are discarded).
    """
    pending: tuple[str, Run, cf.Future[str]] | None = None

    def finish() -> None:
        """Wait for the write in flight, then queue its run's outcome."""
        nonlocal pending
        if pending is None:
            return
        rid, run, fut = pending
        pending = None
        try:
            status = fut.result()
        except StoreError as exc:
            batches.add(rid, f"failed:{exc}")
            return
        batches.add(rid, status, run, run.data.nbytes if status == "ingested" else 0)

    def stage(run: Run, data_sha256: str | cf.Future[str] | None) -> str:
        return store.write_run(
            run, replace=replace, compression=compression, commit=False, data_sha256=data_sha256
        )

    # The hasher outlives the writer (entered first, left last): a write awaits its hash.
    with (
        cf.ThreadPoolExecutor(max_workers=1, thread_name_prefix="mvtest-hash") as hasher,
        cf.ThreadPoolExecutor(max_workers=1, thread_name_prefix="mvtest-write") as writer,
    ):
        # Full batches are committed on the writer, in its order (after the writes staged,
        # before the next), while this thread reads on: the sync pass (mostly waiting for the
        # disk) no longer stalls the reading. Settled only once it has returned.
        batches.committer = writer
        try:
            for rid, early, job in plan:
                if job is None:
                    finish()
                    batches.add(rid, early or "failed:")
                    continue
                if pending is not None and pending[1].data.nbytes > OVERLAP_BYTES:
                    finish()
                if progress is not None:
                    progress(done(), total, rid, "reading")
                built = _build(campaign, job, hasher)
                finish()
                if isinstance(built, str):
                    batches.add(rid, "failed:" + built)
                    continue
                run, data_sha256 = built
                pending = (rid, run, writer.submit(stage, run, data_sha256))
                # the writer's (and the hasher's) references are the only ones needed: two runs in
                # memory at most
                del run, built, data_sha256
            finish()
        finally:
            batches.committer = None  # the last batch: committed by the caller, waited for


def _ingest_parallel(
    store: Store,
    campaign: Any,
    plan: Iterator[tuple[str, str | None, _Job | None]],
    replace: bool,
    compression: str | None,
    jobs: int,
    progress: ProgressCallback | None,
    batches: _Batches,
    done: Callable[[], int],
    total: int,
) -> None:
    """Read runs in ``jobs`` worker processes, at most ``jobs`` in flight; write them here."""
    import multiprocessing as mp  # here: a serial ingest does not pay for its import

    # fork: workers start without re-importing scipy & co and get the campaign without pickling.
    with cf.ProcessPoolExecutor(
        max_workers=jobs,
        mp_context=mp.get_context("fork"),
        initializer=_init_worker,
        initargs=(campaign, store._lock_fd, os.getpid()),
    ) as pool:
        pending: dict[cf.Future[Any], str] = {}

        def drain(block_until: int) -> None:
            while len(pending) > block_until:
                finished, _ = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
                for fut in finished:
                    rid = pending.pop(fut)
                    parts = fut.result()
                    data_sha256 = None if isinstance(parts, str) else parts[7]
                    run = (
                        parts
                        if isinstance(parts, str)
                        else Run(
                            meta=parts[0],
                            data=parts[1],
                            fs_hz=parts[2],
                            channels=parts[3],
                            provenance=parts[4],
                            warnings=parts[5],
                            start_time=parts[6],
                        )
                    )
                    _write(store, batches, rid, run, replace, compression, data_sha256)

        for rid, early, job in plan:
            if job is None:
                batches.add(rid, early or "failed:")
                continue
            drain(jobs - 1)
            if progress is not None:
                progress(done(), total, rid, "reading")
            pending[pool.submit(_build_in_worker, job.run_id, job.provenance)] = rid
        drain(0)


def _natural_key(text: str) -> list[tuple[int, int | str]]:
    return [(0, int(p)) if p.isdigit() else (1, p) for p in re.split(r"(\d+)", text) if p]


def list_runs(
    store_path: str | os.PathLike[str], *, damaged: dict[str, str] | None = None
) -> list[dict[str, Any]]:
    """What ``mvtest ls`` shows: one dict per run of a store, in natural run-id order.

    Natural order compares digit runs as numbers (``accel-900`` before ``accel-1000``).

    Opens the store read-only (no lock), so it works while an ingest is running.

    Returns
    -------
    list of dict
        ``run_id, kind, system, speed_rpm, plane, configuration, added_mass_kg, repeat,
        fs_hz`` (Hz), ``duration_s`` (s), ``n_samples``, ``n_channels``, ``channels`` (names),
        ``warnings`` (list of str), ``source`` (as in the manifest), ``source_sha256``,
        ``ingested_at``, ``speed_start_rpm``, ``speed_end_rpm`` (a sweep's speeds, 0 for
        other kinds).

    A damaged entry of ``runs/`` (a stray file, a broken symlink, a file that is not an
    mvtest run) is not listed; with ``damaged`` (a dict), each is put into it: name -> its
    one-line message (:meth:`~mvtest.io.store.Store.damaged_runs`).

    Raises
    ------
    StoreError
        ``store_path`` is not a store.
    """
    keys = (
        "run_id",
        "kind",
        "system",
        "speed_rpm",
        "plane",
        "configuration",
        "added_mass_kg",
        "repeat",
        "fs_hz",
        "duration_s",
        "n_samples",
        "n_channels",
        "channels",
        "warnings",
        "source",
        "source_sha256",
        "ingested_at",
        "speed_start_rpm",
        "speed_end_rpm",
    )
    with Store.open(store_path, mode="r") as store:
        # The index (checked against every run file's stat), not 10,000 HDF5 opens.
        held = store.run_summaries()
        if damaged is not None:
            damaged.update(store.damaged_runs())
        return [{k: held[rid][k] for k in keys} for rid in sorted(held, key=_natural_key)]
