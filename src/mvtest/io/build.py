"""One run from manifest entry to :class:`~mvtest.io.run.Run`: read, validate, calibrate."""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import datetime as dt
import hashlib
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mvtest.errors import ReaderError
from mvtest.io.run import Run

if TYPE_CHECKING:  # pragma: no cover
    from mvtest.io.manifest import Campaign, RunSpec

_BLOCK = 1 << 20


def source_sha256(path: str | Path) -> str:
    """Hex SHA-256 of a file, read in 1 MiB blocks (bounded memory for any file size).

    Raises
    ------
    ReaderError
        If the file cannot be read.
    """
    h = hashlib.sha256()
    try:
        with open(path, "rb") as fh:
            while block := fh.read(_BLOCK):
                h.update(block)
    except OSError as exc:
        raise ReaderError(f"{path}: cannot read: {exc.strerror}") from None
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
    # Hash while the file is parsed and checked: hashlib, file reads and numpy's and the FFT's
    # loops release the GIL, so on a second core the hash costs little wall time; it is
    # awaited last. A pool per call starts no thread when the caller gave the hash, and is
    # safe in forked ingest workers.
    with cf.ThreadPoolExecutor(max_workers=1, thread_name_prefix="mvtest-hash") as pool:
        hashing = None if "source_sha256" in provenance else pool.submit(source_sha256, spec.path)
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
    # Read-only before Run sees it: Run copies a writeable array (a second whole record).
    data.flags.writeable = False
    return Run(
        meta=spec.meta,
        data=data,
        fs_hz=fs_hz,
        channels=channels,
        provenance=prov,
        warnings=tuple(warnings),
        start_time=start_time,
    )
