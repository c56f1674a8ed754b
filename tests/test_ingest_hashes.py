"""The provenance hashes of an ingest, now taken in threads while a run is read and checked.

Every hash is compared with ``hashlib`` on the same bytes obtained independently (the source
file read whole, the stored samples read back with h5py), for the serial ingest (one hashing
thread for both hashes, the samples' future handed to the writer) and for worker processes
(``-j 2``: the worker hashes, the parent writes). Hashes are exact: no tolerance applies.
"""

from __future__ import annotations

import hashlib
import json
import threading
from pathlib import Path

import h5py
import numpy as np
import pytest

from _campaign_factory import make_campaign
from mvtest.ingest import ingest_campaign
from mvtest.io import build, validate
from mvtest.io import store as store_mod
from mvtest.io.run import ChannelInfo


def stored(store: Path, rid: str) -> tuple[dict, np.ndarray]:
    """A run file's JSON record and its samples, read with h5py alone."""
    with h5py.File(store / "runs" / f"{rid}.h5", "r") as f:
        return json.loads(f.attrs["run_json"]), f["data"][()]


# -- the hash functions against hashlib ---------------------------------------------------------
@pytest.mark.parametrize("size", [0, 1, 4095, 4096, 4097, 3 * 4096 + 17])
def test_source_sha256_in_blocks_is_hashlib_of_the_whole_file(tmp_path, monkeypatch, size):
    monkeypatch.setattr(build, "_BLOCK", 4096)  # several blocks and a partial last one
    p = tmp_path / "f.bin"
    p.write_bytes(np.random.default_rng(size).integers(0, 256, size, dtype=np.uint8).tobytes())
    assert build.source_sha256(p) == hashlib.sha256(p.read_bytes()).hexdigest()


@pytest.mark.parametrize("shape", [(4, 0), (1, 1), (4, 1000), (3, 12_345)])
def test_samples_sha256_is_hashlib_of_the_c_order_bytes(monkeypatch, shape):
    monkeypatch.setattr(build, "_HASH_SLICE", 1000)  # slices that cut float64 values apart
    x = np.random.default_rng(1).standard_normal(shape)
    x.flags.writeable = False  # as build_run hands it over
    assert build.samples_sha256(x) == hashlib.sha256(x.tobytes(order="C")).hexdigest()


def test_samples_sha256_stops_when_cancelled_and_refuses_a_strided_array():
    x = np.ones((2, 1000))
    cancel = threading.Event()
    cancel.set()
    assert build.samples_sha256(x, cancel) == ""
    with pytest.raises(ValueError, match="needs a C-contiguous array"):
        build.samples_sha256(x[:, ::2])


# -- an ingest's stored hashes against hashlib on the stored and the source bytes --------------
@pytest.mark.parametrize("jobs", [1, 2])
@pytest.mark.parametrize("threshold", [0, 1 << 62])  # hashed in build's thread / by the store
def test_ingest_stores_hashlib_hashes_of_the_source_and_the_samples(
    tmp_path, monkeypatch, jobs, threshold
):
    monkeypatch.setattr(build, "HASH_IN_THREAD_BYTES", threshold)
    by_store = []  # samples the store hashed itself (this process)
    real = store_mod._sha256_hex
    monkeypatch.setattr(store_mod, "_sha256_hex", lambda d: (by_store.append(d.size), real(d))[1])
    manifest = make_campaign(tmp_path / "camp", 3, n_samples=6000)
    summary = ingest_campaign(manifest, tmp_path / "store", jobs=jobs)
    assert summary.ingested == ["run-00", "run-01", "run-02"] and not summary.failed
    # threshold 0: build's hash (thread or worker) is the one stored; else the store's
    assert len(by_store) == (0 if threshold == 0 else 3)
    for rid in summary.ingested:
        rec, data = stored(tmp_path / "store", rid)
        src = tmp_path / "camp" / "raw" / f"{rid}.csv"
        assert rec["provenance"]["source_sha256"] == hashlib.sha256(src.read_bytes()).hexdigest()
        expect = hashlib.sha256(np.ascontiguousarray(data, dtype=np.float64).tobytes()).hexdigest()
        assert rec["data_sha256"] == expect
        fp = hashlib.sha256((rec["meta_sha256"] + expect).encode()).hexdigest()
        assert rec["fingerprint"] == fp


def test_hashing_in_build_changes_no_byte_of_the_record(tmp_path, monkeypatch):
    # the same campaign, samples hashed in build's thread (threshold 0) or by the store
    # (threshold above any run): the run records are equal but for the ingest time
    manifest = make_campaign(tmp_path / "camp", 2, n_samples=6000)
    records = {}
    for label, threshold in (("build", 0), ("store", 1 << 62)):
        monkeypatch.setattr(build, "HASH_IN_THREAD_BYTES", threshold)
        ingest_campaign(manifest, tmp_path / label)
        for rid in ("run-00", "run-01"):
            rec, data = stored(tmp_path / label, rid)
            rec["provenance"].pop("ingested_at")
            records[label, rid] = (rec, data.tobytes())
    for rid in ("run-00", "run-01"):
        assert records["build", rid] == records["store", rid]


def test_a_run_failing_its_checks_stops_its_samples_hash(tmp_path, monkeypatch):
    # the record is too short for min_resolution_hz: the check fails after the samples' hash
    # was started; the hash sees the cancel flag and ends early
    manifest = make_campaign(tmp_path / "camp", 1, n_samples=6000)
    text = manifest.read_text().replace(
        'description = "generated for tests"',
        'description = "generated for tests"\nmin_resolution_hz = 0.01',
    )
    manifest.write_text(text)
    monkeypatch.setattr(build, "HASH_IN_THREAD_BYTES", 0)
    seen = []
    real = build.samples_sha256

    def spy(data, cancel=None):
        assert cancel is not None
        cancel.wait(5.0)  # hold the hash until the run has failed
        seen.append(cancel.is_set())
        return real(data, cancel)

    monkeypatch.setattr(build, "samples_sha256", spy)
    summary = ingest_campaign(manifest, tmp_path / "store")
    assert [r for r, _ in summary.failed] == ["run-00"]
    assert "too short for min_resolution_hz" in summary.failed[0][1]
    assert seen == [True]


# -- the clipping check, block by block, against whole-channel passes ---------------------------
def clipping_reference(data: np.ndarray, channels) -> list[str]:
    """The check as whole-channel passes (the form before the blocks): the reference."""
    out = []
    for x, info in zip(data, channels, strict=True):
        if info.quantity == "tacho":
            continue
        n = x.size
        hi, lo = float(x.max()), float(x.min())
        if hi == lo:
            out.append(f"channel {info.name} is constant at {hi:g} {info.unit} (stuck sensor?)")
            continue
        for label, value in (("maximum", hi), ("minimum", lo)):
            mask = x == value
            count = int(mask.sum())
            if count < 2:
                continue
            longest, cur = 0, 0
            for m in mask:  # a plain scan: the longest stretch of True
                cur = cur + 1 if m else 0
                longest = max(longest, cur)
            if count < validate.CLIP_RUN:
                longest = 1  # as the check has always said: under CLIP_RUN samples, no scan
            if count >= validate.CLIP_FRACTION * n or longest >= validate.CLIP_RUN:
                out.append(
                    f"channel {info.name} may be clipped: {count} samples "
                    f"({100 * count / n:.2g} %, {longest} in a row) at its {label} "
                    f"{value:.6g} {info.unit}"
                )
    return out


def test_clipping_by_blocks_gives_the_whole_channel_warnings(monkeypatch):
    monkeypatch.setattr(validate, "CLIP_BLOCK", 64)  # many blocks, runs across their edges
    rng = np.random.default_rng(7)
    chans = tuple(
        ChannelInfo(name=f"a{i}", quantity="acceleration", unit="m/s^2", axis="x", source=f"a{i}")
        for i in range(6)
    )
    for _trial in range(40):
        n = int(rng.integers(200, 2000))
        data = rng.standard_normal((6, n))
        # clip row 0 at both ends; row 1: a run of 10 across a block edge; row 2: two equal
        # maxima far apart (no warning); row 3 constant; row 4: 9 in a row (under CLIP_RUN)
        np.clip(data[0], -1.0, 1.0, out=data[0])
        a = 64 * int(rng.integers(1, n // 64)) - 5
        data[1, a : a + 10] = data[1].max() + 1.0
        data[2, [3, n - 3]] = 9.0
        data[3] = 0.25
        b = int(rng.integers(0, n - 9))
        data[4, b : b + 9] = -7.0
        assert validate.clipping_warnings(data, chans) == clipping_reference(data, chans)
    warn = validate.clipping_warnings(data, chans)
    assert any(w.startswith("channel a0 may be clipped") for w in warn)  # the cases happened
    assert any(w.startswith("channel a1 may be clipped") and "10 in a row" in w for w in warn)
    assert any(w.startswith("channel a3 is constant") for w in warn)
