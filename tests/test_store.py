"""The HDF5 run store: round trips, atomicity, locking, idempotence and its error messages."""

from __future__ import annotations

import datetime as dt
import hashlib
import json
import os
import re
from pathlib import Path

import h5py
import numpy as np
import pytest

import mvtest.io.store as store_mod
from mvtest.errors import StoreError, StoreLockedError
from mvtest.io.run import ChannelInfo, Run, RunMeta
from mvtest.io.store import (
    CHUNK_SAMPLES,
    COMPRESSION,
    Store,
    chunk_length,
    entry_sha256,
    meta_sha256,
)


def make_run(
    run_id: str = "flex-yz-3400-r1",
    *,
    n: int = 5000,
    n_ch: int = 4,
    seed: int = 0,
    source_sha: str = "a" * 64,
    speed_rpm: float = 3400.0,
    warnings: tuple[str, ...] = ("a1: clipped 0.6 % of samples",),
    ingested_at: str = "2026-01-01T00:00:00+00:00",
) -> Run:
    rng = np.random.default_rng(seed)
    data = rng.standard_normal((n_ch, n)) * 3.0
    names = ["a1", "a2", "a3", "a4", "tacho", "fx12"][:n_ch]
    channels = tuple(
        ChannelInfo(
            name=nm,
            quantity="acceleration",
            unit="m/s^2",
            axis="yyzz"[i % 4],
            source=nm.upper(),
            sensitivity=1000.0 + i,
            sensitivity_unit="mV/g",
            sign=-1 if i == 1 else 1,
        )
        for i, nm in enumerate(names)
    )
    meta = RunMeta(
        run_id=run_id,
        kind="spin",
        system="seismic",
        speed_rpm=speed_rpm,
        plane="yz",
        configuration="flexible",
        added_mass_kg=0.01,
        added_mass_radius_m=0.08,
        repeat=2,
        source=f"raw/{run_id}.csv",
        extra={"operator": "jz", "temp_C": 21.5},
    )
    prov = {
        "source_path": f"/lab/raw/{run_id}.csv",
        "source_sha256": source_sha,
        "manifest_path": "/lab/campaign.toml",
        "manifest_sha256": "b" * 64,
        "mvtest_version": "0.1.0",
        "reader": "csv",
        "ingested_at": ingested_at,
    }
    return Run(
        meta=meta,
        data=data,
        fs_hz=2048.0,
        channels=channels,
        provenance=prov,
        warnings=warnings,
        start_time=dt.datetime(2025, 3, 4, 10, 11, 12, tzinfo=dt.UTC),
    )


@pytest.fixture()
def store(tmp_path: Path):
    with Store.create_or_open(tmp_path / "store") as s:
        yield s


def _digest(path: Path) -> tuple[int, str]:
    return path.stat().st_mtime_ns, hashlib.sha256(path.read_bytes()).hexdigest()


# -- round trips ---------------------------------------------------------------------------------
def test_write_then_read_gives_back_the_same_run(store: Store):
    run = make_run()
    assert store.write_run(run) == "ingested"
    back = store.read_run(run.run_id)
    # Exact: float64 stored losslessly (no filter or a lossless one), so any difference is a bug.
    assert back.data.dtype == np.float64
    assert np.array_equal(back.data, run.data)
    assert back.meta == run.meta
    assert back.channels == run.channels
    assert back.fs_hz == run.fs_hz
    assert back.warnings == run.warnings
    assert back.start_time == run.start_time
    for k, v in run.provenance.items():
        assert back.provenance[k] == v
    assert back.provenance["hdf5_version"] == h5py.version.hdf5_version
    assert store.run_ids() == [run.run_id]


def test_the_low_level_run_read_equals_h5pys_objects_and_falls_back(store: Store):
    # read_run's fast path (h5py's low-level API) must give exactly what the high-level
    # objects give; anything it does not read (a run_json dataset, the 0.1 layout, a damaged
    # file) is None, so read_run takes the high-level path and its errors.
    run = make_run(n=3000)
    store.write_run(run)
    path = store.root / "runs" / f"{run.run_id}.h5"
    info, data = store_mod._read_run_file(path)
    with h5py.File(path, "r") as f:
        ref = Store._info_from_file(f)
        ref_data = f["data"][()]
    assert np.array_equal(data, ref_data) and data.dtype == np.float64
    assert {k: ref[k] for k in info} == info
    with h5py.File(path, "a") as f:  # the record as a dataset (a record > 60 kB is one)
        text = f.attrs["run_json"]
        del f.attrs["run_json"]
        f.create_dataset("run_json", data=text, dtype=h5py.string_dtype())
    assert store_mod._read_run_file(path) is None
    back = store.read_run(run.run_id)
    assert np.array_equal(back.data, run.data) and back.meta == run.meta
    path.write_bytes(path.read_bytes()[:1000])  # truncated: the high-level path's error
    assert store_mod._read_run_file(path) is None
    with pytest.raises(StoreError, match=r"is unreadable: damaged"):
        store.read_run(run.run_id)
    assert store_mod._read_run_file(store.root / "runs" / "absent.h5") is None


def test_run_info_has_everything_but_the_samples(store: Store):
    run = make_run(n=3000)
    store.write_run(run)
    info = store.run_info(run.run_id)
    assert info["n_samples"] == 3000 and info["n_channels"] == 4
    assert info["duration_s"] == pytest.approx(3000 / 2048.0, rel=1e-15)  # one division
    assert info["speed_rpm"] == 3400.0 and info["plane"] == "yz" and info["repeat"] == 2
    assert info["extra"] == {"operator": "jz", "temp_C": 21.5}
    assert [c["name"] for c in info["channels"]] == ["a1", "a2", "a3", "a4"]
    assert info["channels"][1]["sign"] == -1
    assert info["warnings"] == list(run.warnings)
    assert info["provenance"]["source_sha256"] == "a" * 64
    assert info["start_time"] == "2025-03-04T10:11:12+00:00"
    assert "data" not in info


def test_run_without_warnings_start_time_or_samples_round_trips(store: Store):
    run = make_run("empty", n=0, warnings=())
    run = Run(
        meta=run.meta,
        data=run.data,
        fs_hz=run.fs_hz,
        channels=run.channels,
        provenance=run.provenance,
    )
    store.write_run(run)
    back = store.read_run("empty")
    assert back.data.shape == (4, 0) and back.warnings == () and back.start_time is None


@pytest.mark.parametrize("run_id", ["a/b c", ".hidden", "ü-3400%", "x.h5"])
def test_any_run_id_is_a_safe_file_name_and_round_trips(store: Store, run_id: str):
    store.write_run(make_run(run_id, n=10))
    assert store.run_ids() == [run_id]
    assert store.read_run(run_id).run_id == run_id
    (only,) = list((store.root / "runs").iterdir())
    assert not only.name.startswith(".") and "/" not in only.name


@pytest.mark.parametrize("chunk", [1000, CHUNK_SAMPLES, 7, 12345, 10**6])
def test_iter_chunks_concatenates_to_read_run(tmp_path: Path, chunk: int):
    n = 70_000 if chunk >= 1000 else 100  # 70 000 > one HDF5 chunk, so chunk borders are crossed
    with Store.create_or_open(tmp_path / "s") as s:
        run = make_run(n=n, n_ch=5)
        s.write_run(run)
        starts, blocks = zip(*s.iter_chunks(run.run_id, chunk), strict=True)
    assert list(starts) == list(range(0, n, chunk))
    assert all(b.shape[1] <= chunk for b in blocks)
    assert np.array_equal(np.concatenate(blocks, axis=1), run.data)  # exact: same bytes


def test_iter_chunks_selects_and_orders_channels(store: Store):
    run = make_run(n=2500)
    store.write_run(run)
    got = np.concatenate(
        [b for _, b in store.iter_chunks(run.run_id, 1000, ["a3", "a1", "a3"])], axis=1
    )
    assert np.array_equal(got, run.data[[2, 0, 2]])


def test_iter_chunks_errors(store: Store):
    store.write_run(make_run(n=10))
    with pytest.raises(StoreError, match=r"run flex-yz-3400-r1 has no channel 'zz'; it has a1"):
        list(store.iter_chunks("flex-yz-3400-r1", 5, ["zz"]))
    with pytest.raises(StoreError, match=r"chunk_samples must be >= 1, got 0"):
        list(store.iter_chunks("flex-yz-3400-r1", 0))


def test_unknown_run_is_named_with_the_runs_there_are(store: Store):
    with pytest.raises(StoreError, match=r"has no run 'nope'; it has no runs"):
        store.read_run("nope")
    store.write_run(make_run("r1", n=10))
    with pytest.raises(StoreError, match=r"has no run 'nope'; it has r1"):
        store.run_info("nope")


@pytest.mark.parametrize(
    ("n", "chunk"), [(100_000, 50_000), (65_536, 65_536), (65_537, 32_769), (10, 10), (1, 1)]
)
def test_data_is_chunked_along_samples_in_equal_chunks(store: Store, n: int, chunk: int):
    assert chunk_length(n) == chunk
    store.write_run(make_run(n=n, n_ch=4))
    with h5py.File(store.root / "runs" / "flex-yz-3400-r1.h5", "r") as f:
        assert f["data"].chunks == (4, chunk)
        assert f["data"].compression == COMPRESSION[0]
    # waste of the last chunk: under one sample per chunk
    n_chunks = -(-n // chunk)
    assert n_chunks * chunk - n < n_chunks and chunk <= CHUNK_SAMPLES


@pytest.mark.parametrize("codec", [("lzf", False), ("gzip", True)])
def test_the_compressed_layouts_round_trip_too(tmp_path: Path, monkeypatch, codec):
    monkeypatch.setattr(store_mod, "COMPRESSION", codec)
    with Store.create_or_open(tmp_path / "s") as s:
        run = make_run(n=70_000)
        s.write_run(run)
        with h5py.File(s.root / "runs" / "flex-yz-3400-r1.h5", "r") as f:
            assert f["data"].compression == codec[0] and f["data"].shuffle == codec[1]
        assert np.array_equal(s.read_run(run.run_id).data, run.data)  # lossless codecs


# -- idempotence, replacement, fingerprints ------------------------------------------------------
def test_rewriting_the_same_run_is_skipped_and_leaves_the_file_alone(store: Store):
    store.write_run(make_run())
    path = store.root / "runs" / "flex-yz-3400-r1.h5"
    before = _digest(path)
    # Another ingest of the same source later: only the ingest time differs.
    assert store.write_run(make_run(ingested_at="2027-01-01T00:00:00+00:00")) == "skipped"
    assert _digest(path) == before


def test_changed_source_under_an_existing_id_is_an_error_unless_replace(store: Store):
    store.write_run(make_run())
    changed = make_run(seed=1, source_sha="c" * 64)
    with pytest.raises(
        StoreError,
        match=r"run flex-yz-3400-r1 is already stored from a different source "
        r"\(stored sha256 aaaaaaaaaaaa, new cccccccccccc\); use --replace",
    ):
        store.write_run(changed)
    assert np.array_equal(store.read_run("flex-yz-3400-r1").data, make_run().data)
    assert store.write_run(changed, replace=True) == "ingested"
    assert np.array_equal(store.read_run("flex-yz-3400-r1").data, changed.data)


def test_changed_metadata_with_the_same_source_is_an_error_unless_replace(store: Store):
    store.write_run(make_run())
    with pytest.raises(
        StoreError,
        match=r"run flex-yz-3400-r1 is already stored with different "
        r"metadata .*source sha256 aaaaaaaaaaaa unchanged",
    ):
        store.write_run(make_run(speed_rpm=3500.0))
    assert store.write_run(make_run(speed_rpm=3500.0), replace=True) == "ingested"
    assert store.run_info("flex-yz-3400-r1")["speed_rpm"] == 3500.0


def test_fingerprint_follows_data_and_metadata_not_ingest_time(tmp_path: Path):
    fps = {}
    for label, run in {
        "base": make_run(),
        "later": make_run(ingested_at="2030-01-01T00:00:00+00:00"),
        "data": make_run(seed=5),
        "meta": make_run(speed_rpm=3000.0),
        "warn": make_run(warnings=()),
    }.items():
        with Store.create_or_open(tmp_path / label) as s:
            s.write_run(run)
            fps[label] = s.fingerprint(run.run_id)
    assert fps["base"] == fps["later"]
    assert len({fps[k] for k in ("base", "data", "meta", "warn")}) == 4


@pytest.mark.parametrize("n", [5000, 40_000])
def test_data_sha256_is_the_samples_bytes_hashed_inline_or_in_a_thread(store: Store, n: int):
    # 4 x 5000 float64 = 160 kB is hashed inline, 4 x 40 000 = 1.28 MB in a thread during the
    # HDF5 write: both must store sha256 of the samples' C-order float64 bytes (hashlib here).
    run = make_run(n=n)
    in_thread = run.data.nbytes >= store_mod._HASH_IN_THREAD_BYTES
    assert in_thread == (n == 40_000)
    store.write_run(run)
    with h5py.File(store.root / "runs" / f"{run.run_id}.h5", "r") as f:
        assert f.attrs["mvtest_run_format"] == 2
        a = json.loads(f.attrs["run_json"])  # the one metadata attribute of the layout
    expect = hashlib.sha256(np.ascontiguousarray(run.data, dtype=np.float64).tobytes()).hexdigest()
    assert a["data_sha256"] == expect
    fp = hashlib.sha256((a["meta_sha256"] + expect).encode()).hexdigest()
    assert a["fingerprint"] == fp == store.fingerprint(run.run_id)


def test_meta_and_entry_hashes_are_order_independent():
    assert entry_sha256({"a": 1, "b": [1, 2]}) == entry_sha256({"b": [1, 2], "a": 1})
    assert entry_sha256({"a": 1}) != entry_sha256({"a": 2})
    assert meta_sha256(make_run()) == meta_sha256(make_run(ingested_at="x"))


# -- read-only use, locking ----------------------------------------------------------------------
def test_a_reader_cannot_write(tmp_path: Path):
    Store.create_or_open(tmp_path / "s").close()
    with Store.open(tmp_path / "s") as s:
        with pytest.raises(StoreError, match=r"is open read-only; writing run r1 needs"):
            s.write_run(make_run("r1", n=10))
        with pytest.raises(StoreError, match=r"is open read-only; writing campaign.json needs"):
            s.write_campaign({"name": "x"})


def test_second_writer_gets_the_lock_error_naming_the_holder(tmp_path: Path):
    root = tmp_path / "s"
    with Store.create_or_open(root):
        with pytest.raises(
            StoreLockedError,
            match=rf"store {root} is locked by another mvtest process \(pid {os.getpid()}\); "
            rf"wait for it or remove {root}/.lock if no such process runs",
        ) as info:
            Store.open(root, mode="a")
        assert info.value.exit_code == 3
        with pytest.raises(StoreLockedError, match="is locked"):
            Store.create_or_open(root)
        with Store.open(root, mode="r") as reader:  # readers need no lock
            assert reader.run_ids() == []
    with Store.open(root, mode="a") as again:  # released on close
        assert again.mode == "a"


def test_a_stale_lock_file_of_a_dead_process_does_not_block(tmp_path: Path):
    Store.create_or_open(tmp_path / "s").close()
    (tmp_path / "s" / ".lock").write_text("999999\n")  # flock is gone with its process
    with Store.open(tmp_path / "s", mode="a") as s:
        assert (s.root / ".lock").read_text().strip() == str(os.getpid())


def test_stale_temp_files_are_ignored_by_readers_and_removed_by_writers(tmp_path: Path):
    root = tmp_path / "s"
    with Store.create_or_open(root) as s:
        s.write_run(make_run("r1", n=10))
    stale = [root / "runs" / ".r2.h5.tmp-4242", root / ".campaign.json.tmp-77"]
    for p in stale:
        p.write_bytes(b"half a file")
    with Store.open(root) as reader:
        assert reader.run_ids() == ["r1"]
        assert all(p.exists() for p in stale)
    with Store.open(root, mode="a"):
        assert not any(p.exists() for p in stale)


# -- opening errors ------------------------------------------------------------------------------
def test_opening_something_that_is_not_a_store(tmp_path: Path):
    with pytest.raises(StoreError, match=r"store .*nothing does not exist \(run `mvtest ingest`"):
        Store.open(tmp_path / "nothing")
    (tmp_path / "plain").mkdir()
    with pytest.raises(StoreError, match=r"plain is not an mvtest store \(no mvtest-store.json\)"):
        Store.open(tmp_path / "plain")
    (tmp_path / "plain" / "notes.txt").write_text("mine")
    with pytest.raises(
        StoreError,
        match=r"plain is not an mvtest store .*not empty \(it holds "
        r"notes.txt\); choose a new directory",
    ):
        Store.create_or_open(tmp_path / "plain")
    (tmp_path / "afile").write_text("x")
    with pytest.raises(StoreError, match=r"afile exists and is not a directory"):
        Store.create_or_open(tmp_path / "afile")
    with pytest.raises(StoreError, match=r"mode must be 'r' or 'a', got 'w'"):
        Store.open(tmp_path / "plain", mode="w")


def test_wrong_format_or_version_is_refused(tmp_path: Path):
    root = tmp_path / "s"
    Store.create_or_open(root).close()
    marker = root / "mvtest-store.json"
    info = json.loads(marker.read_text())
    assert info["format"] == "mvtest-store" and info["version"] == 2
    marker.write_text(json.dumps({**info, "version": 3}))
    with pytest.raises(
        StoreError, match=r"has format version 3; this mvtest .* reads versions 1, 2"
    ):
        Store.open(root)
    marker.write_text(json.dumps({"format": "other"}))
    with pytest.raises(StoreError, match=r"not an mvtest store \(mvtest-store.json has no format"):
        Store.open(root)
    marker.write_text("{truncated")
    with pytest.raises(StoreError, match=r"mvtest-store.json is unreadable"):
        Store.open(root)


def test_a_store_whose_creation_was_killed_before_its_marker_can_be_created(tmp_path: Path):
    root = tmp_path / "s"
    root.mkdir()
    (root / ".lock").write_text("123\n")
    (root / ".mvtest-store.json.tmp-123").write_text("{")
    with Store.create_or_open(root) as s:
        assert s.run_ids() == []
    assert not (root / ".mvtest-store.json.tmp-123").exists()


def test_an_unreadable_run_file_is_reported(store: Store):
    (store.root / "runs" / "bad.h5").write_bytes(b"not hdf5")
    with pytest.raises(StoreError, match=r"run bad \(bad.h5\) is unreadable"):
        store.read_run("bad")


# -- campaign and results ------------------------------------------------------------------------
def test_campaign_round_trip(store: Store):
    assert store.campaign() == {}
    info = {"name": "sample", "rig": {"seismic": {"Ms_kg": 31.2, "d1_m": 0.1}}, "x": None}
    store.write_campaign(info)
    assert store.campaign() == info
    assert not [p for p in store.root.iterdir() if ".tmp-" in p.name]
    (store.root / "campaign.json").write_text("{")
    with pytest.raises(StoreError, match=r"campaign.json is unreadable"):
        store.campaign()


def test_results_round_trip_and_keys(tmp_path: Path):
    root = tmp_path / "s"
    Store.create_or_open(root).close()
    with Store.open(root) as s:  # reduce writes results without the lock
        arrays = {
            "f_hz": np.linspace(0, 1024, 513),
            "n": np.arange(3, dtype=np.int32),
            "labels": np.array(["Fx", "Fy", "Mz"]),
        }
        attrs = {
            "unit": "N^2/Hz",
            "fs_hz": 2048.0,
            "nested": {"a": [1, 2]},
            "none": None,
            "ok": True,
        }
        s.write_result("spectra/flex-yz-3400-r1", arrays, attrs)
        s.write_result("spectra/noise-1", {"x": np.zeros(2)}, {})
        s.write_result("campbell", {"x": np.ones(1)}, {})
        got, got_attrs = s.read_result("spectra/flex-yz-3400-r1")
        assert set(got) == set(arrays)
        for k, v in arrays.items():
            assert np.array_equal(got[k], v) and got[k].dtype.kind == v.dtype.kind
        assert got_attrs == attrs
        assert s.result_keys() == ["campbell", "spectra/flex-yz-3400-r1", "spectra/noise-1"]
        assert s.result_keys("spectra/") == ["spectra/flex-yz-3400-r1", "spectra/noise-1"]
        assert (s.reduced_dir / "results" / "campbell.h5").is_file()


@pytest.mark.parametrize("key", ["runs/a b", "runs/.hidden", "x.h5/y", "ü/%41", "a/b/c.d"])
def test_result_keys_may_hold_any_run_id(store: Store, key: str):
    store.write_result(key, {"x": np.arange(3)}, {"k": key})
    assert store.result_keys() == [key]
    arrays, attrs = store.read_result(key)
    assert attrs == {"k": key} and np.array_equal(arrays["x"], np.arange(3))
    files = [p for p in (store.reduced_dir / "results").rglob("*") if p.is_file()]
    assert len(files) == 1 and not any(part.startswith(".") for part in files[0].parts[-3:])


def test_result_errors(store: Store):
    with pytest.raises(StoreError, match=r"has no result 'x'; run `mvtest reduce` first"):
        store.read_result("x")
    store.write_result("a", {}, {})
    with pytest.raises(StoreError, match=r"has no result 'x'; it has a"):
        store.read_result("x")
    for bad in ("", "../up", "a//b", "./a", "a/"):
        with pytest.raises(StoreError, match=r"bad result key .*non-empty names, none of them"):
            store.write_result(bad, {}, {})
    with pytest.raises(StoreError, match=r"result b: bad array name 'x/y'"):
        store.write_result("b", {"x/y": np.zeros(1)}, {})
    assert store.result_keys() == ["a"]
    assert not list((store.reduced_dir / "results").glob(".*"))


def test_write_result_durable_fsyncs_and_non_durable_is_atomic_only(store: Store, monkeypatch):
    import mvtest.io.store as store_mod

    calls: list[int] = []
    real = store_mod.os.fsync
    monkeypatch.setattr(store_mod.os, "fsync", lambda fd: (calls.append(fd), real(fd))[1])
    store.write_result("d/durable", {"x": np.arange(4)}, {"k": 1})
    assert len(calls) >= 2  # the file and its directory entry
    calls.clear()
    store.write_result("d/fast", {"x": np.arange(4)}, {"k": 2}, durable=False)
    store.write_result("d/fast", {"x": np.arange(5)}, {"k": 3}, durable=False)  # replaced
    assert calls == []
    arrays, attrs = store.read_result("d/fast")
    assert attrs == {"k": 3} and arrays["x"].tolist() == [0, 1, 2, 3, 4]
    assert not list((store.reduced_dir / "results").rglob(".*"))  # no temp file left behind


# -- the 0.1 layout, the index, staged commits ---------------------------------------------------
V1_STORE = Path(__file__).parent / "data" / "store_v1"
V1_EXPECTED = Path(__file__).parent / "data" / "store_v1_expected.json"


def _summaries_from_files(root: Path) -> dict[str, dict]:
    """Every run's summary read from its HDF5 file (no index): the reference for the index."""
    with Store.open(root) as s:
        return {rid: store_mod._summary(rid, s.run_info(rid)) for rid in s.run_ids()}


def test_a_store_written_by_0_1_reads_as_it_did(tmp_path: Path):
    # tests/data/store_v1 was written by mvtest 0.1 (26 attributes, a channels table and a
    # provenance group per run file); its run_info was recorded then, with its JSON.
    root = tmp_path / "old"
    import shutil

    shutil.copytree(V1_STORE, root)
    expected = json.loads(V1_EXPECTED.read_text())
    # the sweep speeds came later (issue 12): a 0.1 run is no sweep, it reads them as 0
    for info in expected["run_info"].values():
        assert "speed_start_rpm" not in info
        info.update(speed_start_rpm=0.0, speed_end_rpm=0.0)
    with Store.open(root) as s:
        assert json.loads((root / "mvtest-store.json").read_text())["version"] == 1
        for rid, info in expected["run_info"].items():
            assert json.loads(json.dumps(s.run_info(rid))) == info
            run = s.read_run(rid)
            # the samples are the bytes that were hashed when 0.1 wrote them
            assert hashlib.sha256(run.data.tobytes()).hexdigest() == info["data_sha256"]
            assert s.fingerprint(rid) == info["fingerprint"]
            assert run.channel_names == ("a1", "a2", "a3", "a4")
        assert s.fingerprints() == {r: i["fingerprint"] for r, i in expected["run_info"].items()}
    # a writer marks it version 2 first (0.1 then refuses it by version), old runs stay as they are
    before = _digest(root / "runs" / "run-00.h5")
    with Store.open(root, mode="a") as s:
        s.write_run(make_run("new-run"))
        assert s.run_info("run-00") == expected["run_info"]["run-00"]
    marker = json.loads((root / "mvtest-store.json").read_text())
    assert marker["version"] == 2 and marker["upgraded_from"] == 1
    assert _digest(root / "runs" / "run-00.h5") == before
    with h5py.File(root / "runs" / "new-run.h5", "r") as f:
        assert f.attrs["mvtest_run_format"] == 2 and set(f) == {"data"}
    assert _summaries_from_files(root) == Store.open(root).run_summaries()


def test_the_json_layout_keeps_every_field_of_the_0_1_layout(store: Store):
    run = make_run()
    store.write_run(run)
    info = store.run_info(run.run_id)
    expected = json.loads(V1_EXPECTED.read_text())["run_info"]["run-00"]
    assert set(info) == set(expected) | {"speed_start_rpm", "speed_end_rpm"}
    prov = {**run.provenance, "h5py_version": h5py.version.version}
    prov["hdf5_version"] = h5py.version.hdf5_version
    assert info["provenance"] == prov  # content kept, layout changed
    assert info["extra"] == {"operator": "jz", "temp_C": 21.5} and info["repeat"] == 2
    assert info["start_time"] == "2025-03-04T10:11:12+00:00"


def test_the_index_follows_the_run_files_whatever_a_crash_left(tmp_path: Path):
    root = tmp_path / "s"
    with Store.create_or_open(root) as s:
        for i in range(5):
            s.write_run(make_run(f"r{i}", n=100, seed=i))
    index = root / "index.jsonl"
    assert len(index.read_text().splitlines()) == 1 + 5
    assert Store.open(root).run_summaries() == _summaries_from_files(root)
    # a run written by a process killed before it appended to the index, one replaced behind
    # the index's back, one removed, and a last index line cut in half
    other = tmp_path / "other"
    with Store.create_or_open(other) as s:
        s.write_run(make_run("r9", n=100, seed=9))
        s.write_run(make_run("r1", n=100, seed=1, speed_rpm=1234.0))
    os.replace(other / "runs" / "r9.h5", root / "runs" / "r9.h5")
    os.replace(other / "runs" / "r1.h5", root / "runs" / "r1.h5")
    (root / "runs" / "r2.h5").unlink()
    text = index.read_text()
    index.write_text(text[: len(text) - 40])
    reader = Store.open(root)
    got = reader.run_summaries()
    assert got == _summaries_from_files(root)
    assert sorted(got) == ["r0", "r1", "r3", "r4", "r9"] and got["r1"]["speed_rpm"] == 1234.0
    assert reader.fingerprints() == {r: reader.fingerprint(r) for r in reader.run_ids()}
    assert index.read_text() == text[: len(text) - 40]  # a reader never writes
    # a writer appends what it had to re-read (after a newline: the cut line stays dead)
    with Store.open(root, mode="a") as s:
        assert s.run_summaries() == got
        assert index.read_text() == text[: len(text) - 40]  # saved by compact_index only
        s.compact_index()
    lines = index.read_text().splitlines()
    assert len(lines) == 1 + 5 + 3  # r9, r1 and the cut r4 re-read
    with Store.open(root) as s, open(index, "rb") as fh:
        fh.readline()
        parsed = [json.loads(ln) for ln in fh if ln.strip() and ln.endswith(b"}\n")]
        assert {e["file"] for e in parsed} >= {"r9.h5", "r1.h5", "r4.h5"}
        assert s.run_summaries() == got
    # a foreign or broken header: ignored by readers, rewritten by the next writer
    index.write_text('{"format": "something else"}\n')
    assert Store.open(root).run_summaries() == got
    with Store.open(root, mode="a") as s:
        s.write_run(make_run("r5", n=100, seed=5))
        s.compact_index()
    lines = index.read_text().splitlines()
    assert json.loads(lines[0]) == {"format": "mvtest-store-index", "version": 1}
    assert Store.open(root).run_summaries() == _summaries_from_files(root)


def test_compaction_rewrites_an_index_of_dead_lines_to_one_line_per_run(tmp_path: Path):
    root = tmp_path / "s"
    with Store.create_or_open(root) as s:
        for k in range(80):  # the same run replaced 80 times: 79 dead lines
            s.write_run(make_run("r", n=10, speed_rpm=1000.0 + k), replace=True)
        assert len((root / "index.jsonl").read_text().splitlines()) == 81
        s.compact_index()
    assert len((root / "index.jsonl").read_text().splitlines()) == 2
    assert Store.open(root).run_summaries()["r"]["speed_rpm"] == 1079.0


def test_staged_runs_are_invisible_until_one_commit_makes_them_durable(tmp_path: Path, monkeypatch):
    root = tmp_path / "s"
    synced, dir_synced = [], []
    real_file, real_dir = store_mod._fsync_file, store_mod._fsync_dir
    monkeypatch.setattr(store_mod, "_fsync_file", lambda p: (synced.append(p), real_file(p)))
    monkeypatch.setattr(store_mod, "_fsync_dir", lambda p: (dir_synced.append(p), real_dir(p)))
    with Store.create_or_open(root) as s:
        synced.clear()
        dir_synced.clear()
        runs = [make_run(f"r{i}", n=100, seed=i) for i in range(6)]
        assert [s.write_run(r, commit=False) for r in runs] == ["ingested"] * 6
        assert s.staged == [f"r{i}" for i in range(6)]
        assert synced == [] and dir_synced == []
        with Store.open(root) as reader:  # staged runs are temp files: no reader sees them
            assert reader.run_ids() == [] and reader.run_summaries() == {}
        assert s.commit_staged() == [f"r{i}" for i in range(6)]
        # one sync pass: each temp file fsync'ed once (before its rename), runs/ once
        synced = [p for p in synced if p.parent.name == "runs"]  # not the index's first write
        dir_synced = [p for p in dir_synced if p.name == "runs"]
        # temp names: .<name>.tmp-<pid>-<token> (docs/store.md), one per staged run
        names = sorted(p.name for p in synced)
        assert [n.rsplit("-", 1)[0] for n in names] == [
            f".r{i}.h5.tmp-{os.getpid()}" for i in range(6)
        ]
        assert all(re.fullmatch(r"[0-9a-f]{8}", n.rsplit("-", 1)[1]) for n in names)
        assert dir_synced == [root / "runs"]
        assert s.staged == [] and s.commit_staged() == []
        # staged and never committed: discarded on close
        s.write_run(make_run("lost", n=10), commit=False)
    assert Store.open(root).run_ids() == [f"r{i}" for i in range(6)]
    assert not [p for p in (root / "runs").iterdir() if p.name.startswith(".")]
    for r in runs:
        assert np.array_equal(Store.open(root).read_run(r.run_id).data, r.data)
