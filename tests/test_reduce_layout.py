"""Issue 9 behaviour of reduce: result layout, default streaming, workers, long-record spin.

No timing here (benchmarks/bench_reduce.py measures); these pin what the performance work must
not change: results read back as written, the old layout still read, streaming by default
equal to in memory, pool workers that die with their parent, the streamed spin equal to the
one-FFT spin.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import h5py
import numpy as np
import pytest

from mvtest.dsp import StreamingSpin, _numeric, estimate_spin
from mvtest.errors import StoreError
from mvtest.io.store import RESULT_FORMAT, Store
from mvtest.reduce import ReduceSettings, pipeline, reduce_store
from test_reduce_support import make_store, seismic_run

SYSTEM = ReduceSettings(inertia="system")


@pytest.fixture
def store(tmp_path):
    runs = [
        seismic_run(f"flex-yz-{sp}", speed_rpm=float(sp), seed=i, duration_s=4.0, tacho=i % 2 == 0)
        for i, sp in enumerate((900, 1200, 1500))
    ]
    runs.append(seismic_run("noise-yz", kind="noise", speed_rpm=0.0, duration_s=4.0, seed=9))
    return make_store(tmp_path / "store", runs)


def test_result_is_one_dataset_and_one_attribute_and_reads_back(tmp_path):
    st = Store.create_or_open(tmp_path / "s")
    arrays = {
        "frequency_hz": np.linspace(0.0, 10.0, 11),
        "matrix": np.arange(12.0).reshape(3, 4),
        "empty": np.zeros(0),
        "labels": np.array(["a", "bé", ""]),
    }
    attrs = {"unit": "N", "n": 3, "nested": {"x": [1.0, None]}, "flag": True}
    st.write_result("spectra/r 1", arrays, attrs)
    got, got_attrs = st.read_result("spectra/r 1")
    assert got_attrs == attrs and st.read_result_attrs("spectra/r 1") == attrs
    assert set(got) == set(arrays)
    for k, v in arrays.items():  # a round trip: the same values, shapes and kinds
        assert got[k].shape == v.shape and got[k].dtype.kind == v.dtype.kind
        np.testing.assert_array_equal(got[k], v)
    path = next((tmp_path / "s" / "reduced" / "results").rglob("*.h5"))
    with h5py.File(path, "r") as f:
        assert list(f) == ["arrays"] and list(f.attrs) == ["result_json"]
        assert f["arrays"].dtype == np.float64  # every numeric array float64: readable as is
        assert json.loads(f.attrs["result_json"])["format"] == RESULT_FORMAT
    # mixed dtypes: raw bytes, each array back with its own dtype
    mixed = {"i": np.arange(5, dtype=np.int32), "f": np.array([0.5, -1.0]), "s": np.int64(7)}
    st.write_result("mixed", mixed, {})
    got, _ = st.read_result("mixed")
    for k, v in mixed.items():
        assert got[k].dtype == np.asarray(v).dtype
        np.testing.assert_array_equal(got[k], v)
    # many at once, durable together
    st.write_results([(f"many/{i}", ({"x": np.full(3, float(i))}, {"i": i})) for i in range(5)])
    assert st.result_keys("many/") == [f"many/{i}" for i in range(5)]
    assert st.read_result("many/3")[0]["x"].tolist() == [3.0, 3.0, 3.0]
    st.close()


def test_a_result_written_by_h5py_itself_reads_back(tmp_path):
    # results are written and read through h5py's low-level API; a file another writer made
    # with h5py.File (the attribute as a variable- or a fixed-length string) reads the same
    st = Store.create_or_open(tmp_path / "s")
    st.write_result("k", {"x": np.arange(3.0)}, {"unit": "N"})
    path = next((tmp_path / "s" / "reduced" / "results").rglob("k.h5"))
    with h5py.File(path, "r") as f:
        record = f.attrs["result_json"]
        blob = f["arrays"][()]
    for value in (record, np.bytes_(record.encode())):
        with h5py.File(path, "w") as f:
            f.create_dataset("arrays", data=blob)
            f.attrs["result_json"] = value
        arrays, attrs = st.read_result("k")
        assert attrs == {"unit": "N"} and st.read_result_attrs("k") == {"unit": "N"}
        assert arrays["x"].tolist() == [0.0, 1.0, 2.0]
    with h5py.File(path, "w") as f:  # the attribute without the dataset: damaged, one line
        f.attrs["result_json"] = record
    with pytest.raises(StoreError, match=r"result 'k' .* is damaged \(KeyError\)"):
        st.read_result("k")
    st.close()


def test_the_old_result_layout_is_still_read_and_a_newer_one_refused(tmp_path):
    st = Store.create_or_open(tmp_path / "s")
    st.write_result("k", {"x": np.zeros(1)}, {})
    path = next((tmp_path / "s" / "reduced" / "results").rglob("k.h5"))
    with h5py.File(path, "w") as f:  # the 0.x layout: a dataset per array, attrs_json
        f.create_dataset("psd_Fy", data=np.array([1.0, 2.0]))
        f.create_dataset(
            "names", data=np.array(["a", "b"], dtype=object), dtype=h5py.string_dtype()
        )
        f.attrs["attrs_json"] = json.dumps({"unit": "N"})
    arrays, attrs = st.read_result("k")
    assert attrs == {"unit": "N"} and st.read_result_attrs("k") == {"unit": "N"}
    assert arrays["psd_Fy"].tolist() == [1.0, 2.0] and arrays["names"].tolist() == ["a", "b"]
    with h5py.File(path, "w") as f:
        f.create_dataset("arrays", data=np.zeros(0))
        f.attrs["result_json"] = json.dumps({"format": RESULT_FORMAT + 1, "attrs": {}})
    with pytest.raises(StoreError, match=r"result k has format 3, newer than this mvtest"):
        st.read_result("k")
    with pytest.raises(StoreError, match=r"result k has format 3, newer than this mvtest"):
        st.read_result_attrs("k")
    with pytest.raises(StoreError, match=r"has no result 'nope'"):
        st.read_result_attrs("nope")
    st.close()


def test_streaming_by_default_above_the_threshold_equals_in_memory(store, tmp_path, monkeypatch):
    ref = reduce_store(store, settings=SYSTEM, out_dir=tmp_path / "mem")
    assert ref.runs_reduced == 4
    seen = []
    real = pipeline.reduce_run

    def spy(*a, chunk_samples=None, **k):
        seen.append(chunk_samples)
        return real(*a, chunk_samples=chunk_samples, **k)

    # a tiny threshold: every run (4096 samples × 5 channels) is above it and is streamed
    monkeypatch.setattr(pipeline, "STREAM_THRESHOLD_BYTES", 1000)
    monkeypatch.setattr(pipeline, "AUTO_CHUNK_SAMPLES", 1500)
    monkeypatch.setattr(pipeline, "reduce_run", spy)
    other = tmp_path / "store2"
    os.rename(store, other)
    for p in (other / "reduced").rglob("*"):  # a cold cache
        if p.is_file():
            p.unlink()
    got = reduce_store(other, settings=SYSTEM, out_dir=tmp_path / "stream")
    assert got.runs_reduced == 4 and seen == [1500] * 4
    a = _rows(tmp_path / "mem" / "harmonics.csv")
    b = _rows(tmp_path / "stream" / "harmonics.csv")
    assert [r["order"] for r in a] == [r["order"] for r in b]
    for ra, rb in zip(a, b, strict=True):
        # chunked sums reorder float additions only: far below the lines' noise (~1e-5 rel)
        assert float(rb["amplitude"]) == pytest.approx(float(ra["amplitude"]), rel=1e-7, abs=1e-12)
        assert float(rb["spin_hz"]) == pytest.approx(float(ra["spin_hz"]), rel=1e-9)


def test_results_are_kept_out_of_memory_and_cached_by_attribute(store, monkeypatch):
    reduce_store(store, settings=SYSTEM)
    reads = []
    real = Store.read_result

    def spy(self, key):
        reads.append(key)
        return real(self, key)

    monkeypatch.setattr(Store, "read_result", spy)
    # a campaign-level setting: the per-run results are cache hits (their attribute alone is
    # read), the tables read the spectra they need back from the files
    again = reduce_store(store, settings=ReduceSettings(inertia="system", detect_snr_db=6.0))
    assert again.runs_reduced == 0 and again.tables_rebuilt
    assert reads and all(k.startswith("spectra/") for k in reads)
    assert "spectra/noise-yz" in reads


def _rows(path):
    import csv

    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def test_pool_workers_die_with_their_parent(store, tmp_path):
    # a reduce with --jobs 2 whose per-run work hangs: kill -9 the parent, the workers follow
    pids = tmp_path / "pids"
    script = textwrap.dedent(
        f"""
        import os, time
        from mvtest.reduce import pipeline

        def hang(*a, **k):
            with open({str(pids)!r}, "a") as fh:
                fh.write(f"{{os.getpid()}}\\n")
            time.sleep(120)

        pipeline.reduce_run = hang
        pipeline.reduce_store({str(store)!r}, jobs=2)
        """
    )
    proc = subprocess.Popen([sys.executable, "-c", script])
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if pids.is_file() and len(pids.read_text().split()) >= 2:
                break
            time.sleep(0.1)
        workers = [int(p) for p in pids.read_text().split()]
        assert len(workers) >= 2 and proc.pid not in workers
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and any(_alive(p) for p in workers):
        time.sleep(0.1)
    left = [p for p in workers if _alive(p)]
    for p in left:  # do not leave them behind when the check fails
        os.kill(p, signal.SIGKILL)
    assert not left


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/status") as fh:
            state = next(line for line in fh if line.startswith("State:"))
    except (FileNotFoundError, ProcessLookupError, StopIteration):
        return False
    return "Z" not in state.split()[1]  # a zombie has ended (its parent is gone)


def test_streamed_spin_over_many_blocks_equals_the_one_fft_spin():
    # 300 000 samples: the streamed grid is summed over blocks of 65 536 (Bluestein over the
    # bands' span), the whole record is one 2N-point rfft: the same sums reordered, so the
    # spin agrees to rounding (1e-11 relative: the fit's optimum moves with the last digits of
    # the grid; the noise-limited σ is 1e-6 relative)
    fs, n, spin = 1024.0, 300_000, 5.0 * 1.0123456789
    rng = np.random.default_rng(5)
    t = np.arange(n) / fs
    x = np.vstack(
        [
            sum(a * np.cos(2 * np.pi * o * spin * t + o) for o, a in ((0.5, 0.5), (1, 1), (2, 0.3)))
            + 0.05 * rng.standard_normal(n)
            for _ in range(2)
        ]
    )
    orders = (0.5, 1.0, 2.0, 3.0)
    ref = estimate_spin(x, fs, 5.0, orders)
    acc = StreamingSpin(fs, n, 5.0, orders)
    assert acc._block < n  # several blocks
    for s in range(0, n, 10_000):
        acc.update(x[:, s : s + 10_000])
    got = acc.result()
    assert got.spin_hz == pytest.approx(ref.spin_hz, rel=1e-11)
    assert got.sigma_hz == pytest.approx(ref.sigma_hz, rel=1e-6)
    assert ref.spin_hz == pytest.approx(spin, abs=5 * ref.sigma_hz)


def test_running_median_at_equals_the_whole_running_median():
    p = np.random.default_rng(2).exponential(size=777)
    idx = np.array([0, 5, 64, 400, 776])
    for w in (1, 5, 129):
        np.testing.assert_array_equal(
            _numeric.running_median_at(p, w, idx), _numeric.running_median(p, w)[idx]
        )
    with pytest.raises(ValueError, match="odd"):
        _numeric.running_median_at(p, 2, idx)
    # the windows are gathered from the edge-padded record: no index, and a short record whose
    # every window reaches both edges, give the whole running median's values too
    assert _numeric.running_median_at(p, 129, np.zeros(0, dtype=int)).shape == (0,)
    short = p[:7]
    np.testing.assert_array_equal(
        _numeric.running_median_at(short, 13, np.arange(7)), _numeric.running_median(short, 13)
    )
