"""One run from manifest entry to :class:`~mvtest.io.run.Run`: read, validate, calibrate."""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import dataclasses
import datetime as dt
import hashlib
import threading
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mvtest.errors import ReaderError
from mvtest.io.run import Run

if TYPE_CHECKING:  # pragma: no cover
    from mvtest.io.manifest import Campaign, RunSpec

#: Bytes read (and hashed) at once: large reads into one reused buffer cost fewer calls than
#: 1 MiB ``read``\ s, and memory stays bounded for any file size.
_BLOCK = 4 << 20
#: Bytes hashed between two looks at a cancel flag in :func:`samples_sha256`.
_HASH_SLICE = 16 << 20
#: Calibrated records at least this large (bytes) are hashed in a thread while they are
#: checked (and then written); below it a thread costs more than it saves.
HASH_IN_THREAD_BYTES = 1 << 20


def source_sha256(path: str | Path) -> str:
    """Hex SHA-256 of a file, read in :data:`_BLOCK` pieces into one buffer (bounded memory).

    hashlib releases the GIL on these buffers, so another thread's parsing goes on meanwhile.

    Raises
    ------
    ReaderError
        If the file cannot be read.
    """
    h = hashlib.sha256()
    try:
        with open(path, "rb", buffering=0) as fh:
            buf = memoryview(bytearray(_BLOCK))
            while n := fh.readinto(buf):
                h.update(buf[:n])
    except OSError as exc:
        raise ReaderError(f"{path}: cannot read: {exc.strerror}") from None
    return h.hexdigest()


def samples_sha256(data: np.ndarray, cancel: threading.Event | None = None) -> str:
    """Hex SHA-256 of a C-contiguous array's bytes, hashed from its own buffer (no copy).

    The value of the store's ``data_sha256`` (:meth:`mvtest.io.store.Store.write_run`). Fed in
    :data:`_HASH_SLICE` pieces (the same digest as one update): between two, a set ``cancel``
    stops it early (returns ``""``), so a run that fails its checks is not hashed to the end.
    """
    if not data.flags.c_contiguous:
        raise ValueError("samples_sha256 needs a C-contiguous array")
    flat = memoryview(data.reshape(-1).view(np.uint8))  # views: the same buffer, as bytes
    h = hashlib.sha256()
    for a in range(0, flat.nbytes, _HASH_SLICE):
        if cancel is not None and cancel.is_set():
            return ""
        h.update(flat[a : a + _HASH_SLICE])
    return h.hexdigest()


def build_run(campaign: Campaign, spec: RunSpec, *, provenance: Mapping[str, Any]) -> Run:
    """Read, validate and calibrate one run of a campaign.

    Parameters
    ----------
    campaign : Campaign
        The loaded manifest.
    spec : RunSpec
        One of ``campaign.runs``.
    provenance : Mapping
        Keys the caller adds (e.g. h5py versions). ``source_sha256`` and ``ingested_at`` are
        used as given when present (the store may have hashed the file already), else computed
        (the hash in a thread while the file is parsed).

    Returns
    -------
    Run
        SI data in the channel map's order, with provenance ``source_path``,
        ``source_sha256``, ``manifest_path``, ``manifest_sha256``, ``mvtest_version``,
        ``reader`` and ``ingested_at`` (ISO 8601 UTC), and the validation warnings.

    Raises
    ------
    ReaderError
        Unknown format, empty, truncated or unreadable file (message prefixed with the run).
    ValidationError
        The data fail a check (see :mod:`mvtest.io.validate`).
    """
    return _build_run(campaign, spec, provenance, None, hash_samples=False)[0]


def build_run_hashed(
    campaign: Campaign,
    spec: RunSpec,
    *,
    provenance: Mapping[str, Any],
    hasher: cf.Executor | None = None,
) -> tuple[Run, str | cf.Future[str] | None]:
    """:func:`build_run`, and the SHA-256 of the calibrated samples, hashed while they are checked.

    The samples' hash (the store's ``data_sha256``, :func:`samples_sha256` of ``run.data``)
    starts in a thread as soon as the record is calibrated, so on a second core it overlaps the
    checks (and, given ``hasher``, the HDF5 write) instead of following them; it reads the
    record's own buffer, made read-only first, so no copy is held and nothing can change it.

    Parameters
    ----------
    campaign, spec, provenance
        As :func:`build_run`.
    hasher : concurrent.futures.Executor, optional
        Where both hashes run (the source file's and the samples'). Given, the samples' hash
        is returned still running, to hand to :meth:`~mvtest.io.store.Store.write_run`
        (``data_sha256``), which awaits it only before the attributes that need it. Without
        it, a thread of this call hashes and the hash is awaited before returning.

    Returns
    -------
    run : Run
        As :func:`build_run`.
    data_sha256 : str, Future or None
        The hex hash of ``run.data``'s bytes (or its future); None when the record is below
        :data:`HASH_IN_THREAD_BYTES` (the store hashes it as it writes it).

    Raises
    ------
    ReaderError, ValidationError
        As :func:`build_run`; a hash in flight is then stopped (no cycles spent on a failed run).
    """
    return _build_run(campaign, spec, provenance, hasher, hash_samples=True)


def _build_run(
    campaign: Campaign,
    spec: RunSpec,
    provenance: Mapping[str, Any],
    hasher: cf.Executor | None,
    *,
    hash_samples: bool,
) -> tuple[Run, str | cf.Future[str] | None]:
    # Imported here, not at the top: a re-ingest that skips every run (source_sha256 only)
    # must not pay for the readers' and the checks' imports (the spin check pulls in dsp).
    from mvtest import __version__
    from mvtest.io.calibrate import calibrate
    from mvtest.io.readers import READERS, detect_format
    from mvtest.io.validate import (
        check_duration,
        check_recording,
        clipping_warnings,
        spin_warnings,
        sweep_warnings,
    )

    manifest = str(campaign.path.name)
    run_id = spec.meta.run_id
    specs = campaign.channels[spec.meta.system]
    cancel = threading.Event()
    data_hash: cf.Future[str] | None = None
    # Hash while the file is parsed and checked: hashlib, file reads and numpy's and the FFT's
    # loops release the GIL, so on a second core the hash costs little wall time; it is
    # awaited last. A pool per call (no ``hasher``) starts no thread when the caller gave the
    # source hash and the record is small, and is safe in forked ingest workers.
    with contextlib.ExitStack() as stack:
        pool = hasher
        if pool is None:
            pool = stack.enter_context(
                cf.ThreadPoolExecutor(max_workers=1, thread_name_prefix="mvtest-hash")
            )
        try:
            hashing = (
                None if "source_sha256" in provenance else pool.submit(source_sha256, spec.path)
            )
            try:
                fmt = detect_format(spec.path)
                raw = READERS[fmt].read(spec.path)
            except ReaderError as exc:
                raise ReaderError(f"run {run_id} in {manifest}: {exc}") from None
            fs_hz, warnings = check_recording(
                raw,
                specs,
                run_id=run_id,
                manifest=manifest,
                fs_expected_hz=spec.fs_hz,
                system=spec.meta.system,
            )
            start_time = raw.start_time
            # The checks above were the last use of the time column; calibrate hands each raw
            # channel back as soon as its SI row is made (release=True empties our own copy of
            # the channel dict), so the raw and the calibrated record are never both whole.
            raw = dataclasses.replace(raw, channels=dict(raw.channels), time_s=None)
            data, channels = calibrate(raw, specs, run_id=run_id, manifest=manifest, release=True)
            del raw
            # Read-only from here: the samples are final, their hash starts now (over the
            # buffer itself), and Run would copy a writeable array (a second whole record).
            data.flags.writeable = False
            if (
                hash_samples
                and data.dtype == np.float64
                and data.flags.c_contiguous
                and data.nbytes >= HASH_IN_THREAD_BYTES
            ):
                data_hash = pool.submit(samples_sha256, data, cancel)
            where = f"run {run_id} in {manifest} ({spec.path.name})"
            check_duration(
                data.shape[1], fs_hz, min_resolution_hz=campaign.min_resolution_hz, where=where
            )
            warnings += clipping_warnings(data, channels)
            warnings += spin_warnings(
                data, channels, fs_hz, spec.meta, tolerance=campaign.spin_tolerance
            )
            warnings += sweep_warnings(
                data, channels, fs_hz, spec.meta, tolerance=campaign.spin_tolerance
            )
            try:
                src_sha = None if hashing is None else hashing.result()
            except ReaderError as exc:
                raise ReaderError(f"run {run_id} in {manifest}: {exc}") from None
        except BaseException:
            cancel.set()  # a failed run: stop hashing its samples
            raise
        done: str | cf.Future[str] | None = data_hash
        if data_hash is not None and hasher is None:
            done = data_hash.result()  # our own thread ends with this call

    prov: dict[str, Any] = {
        "source_path": str(spec.path),
        "manifest_path": str(campaign.path),
        "manifest_sha256": campaign.sha256,
        "mvtest_version": __version__,
        "reader": fmt,
    }
    prov.update(provenance)
    if src_sha is not None:
        prov["source_sha256"] = src_sha
    if "ingested_at" not in prov:
        prov["ingested_at"] = dt.datetime.now(dt.UTC).isoformat(timespec="seconds")
    run = Run(
        meta=spec.meta,
        data=data,
        fs_hz=fs_hz,
        channels=channels,
        provenance=prov,
        warnings=tuple(warnings),
        start_time=start_time,
    )
    return run, done
