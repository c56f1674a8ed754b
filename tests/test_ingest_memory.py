"""Ingest's memory: raw channels freed as they are calibrated, checks without whole-record
temporaries, and the spin check on a bounded excerpt of the record."""

from __future__ import annotations

import datetime as dt
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from _campaign_factory import RIG
from mvtest.errors import ValidationError
from mvtest.io import validate
from mvtest.io.build import build_run
from mvtest.io.calibrate import calibrate
from mvtest.io.manifest import ChannelSpec, load_manifest
from mvtest.io.readers import tdms_reader
from mvtest.io.run import ChannelInfo, RawRecording, RunMeta
from mvtest.io.validate import (
    CHECK_BLOCK,
    SPIN_EXCERPT_REVOLUTIONS,
    SPIN_EXCERPT_SAMPLES,
    _longest_run,
    check_recording,
    spin_excerpt,
    spin_warnings,
)
from mvtest.simulate.writers import write_tdms


def _spec(name: str, source: str | None = None, sign: int = 1) -> ChannelSpec:
    return ChannelSpec(
        name=name,
        source=source or name,
        quantity="acceleration",
        axis="y",
        sensitivity=100.0,
        sensitivity_unit="mV/g",
        raw_unit="V",
        sign=sign,
    )


def test_calibrate_release_gives_the_same_rows_and_empties_the_recording():
    rng = np.random.default_rng(3)
    chans = {k: rng.standard_normal(1000).astype(np.float32) for k in ("a1", "a2", "x")}
    # a3 reads the same column as a1: a channel used twice is dropped only after its last use
    specs = {"a1": _spec("a1"), "a2": _spec("a2", sign=-1), "a3": _spec("a3", source="a1")}
    keep, _ = calibrate(RawRecording(Path("r.tdms"), dict(chans)), specs, run_id="r", manifest="m")
    raw = RawRecording(Path("r.tdms"), dict(chans))
    data, infos = calibrate(raw, specs, run_id="r", manifest="m", release=True)
    assert raw.channels == {}  # the unused "x" too
    assert [i.name for i in infos] == ["a1", "a2", "a3"]
    # the same multiplication either way: bit for bit
    assert data.tobytes() == keep.tobytes()
    np.testing.assert_array_equal(data[2], data[0])


def test_calibrate_scales_a_reader_block_in_place_to_the_same_bits():
    """Rows of one float64 block (the TDMS reader's), in another order than the map's and with
    an unused row: the same SI rows as from separate arrays, bit for bit, in the block itself."""
    rng = np.random.default_rng(8)
    block = rng.standard_normal((4, 5000))
    chans = {"x": block[0], "a2": block[1], "a1": block[2], "a3": block[3]}  # x unused
    specs = {"a1": _spec("a1"), "a2": _spec("a2", sign=-1), "a3": _spec("a3")}
    copies = {k: v.copy() for k, v in chans.items()}
    want, _ = calibrate(RawRecording(Path("r.tdms"), copies), specs, run_id="r", manifest="m")
    raw = RawRecording(Path("r.tdms"), dict(chans))
    data, infos = calibrate(raw, specs, run_id="r", manifest="m", release=True)
    assert [i.name for i in infos] == ["a1", "a2", "a3"]
    assert data.tobytes() == want.tobytes()
    assert np.shares_memory(data, block) and data.flags.c_contiguous  # no second record
    assert raw.channels == {}
    # a column used twice cannot be scaled in place twice: the copying path, same result
    block = rng.standard_normal((2, 300))
    specs2 = {"a1": _spec("a1"), "a3": _spec("a3", source="a1"), "a2": _spec("a2")}
    chans = {"a1": block[0], "a2": block[1]}
    want, _ = calibrate(
        RawRecording(Path("r.tdms"), {k: v.copy() for k, v in chans.items()}),
        specs2,
        run_id="r",
        manifest="m",
    )
    data, _ = calibrate(
        RawRecording(Path("r.tdms"), dict(chans)), specs2, run_id="r", manifest="m", release=True
    )
    assert data.tobytes() == want.tobytes() and not np.shares_memory(data, block)


def test_tdms_reader_reads_equal_channels_into_one_block(tmp_path):
    """The values as written (the writer stores float32; the block holds them as float64,
    exactly), every channel a row of one array."""
    rng = np.random.default_rng(9)
    x = {k: rng.standard_normal(4321) for k in ("a1", "a2", "a3")}
    start = dt.datetime(2024, 1, 1, tzinfo=dt.UTC)
    write_tdms(tmp_path / "r.tdms", "seismic", x, dict.fromkeys(x, "V"), 2048.0, start, {})
    raw = tdms_reader.read(tmp_path / "r.tdms")
    rows = list(raw.channels.values())
    assert rows[0].base is not None and all(r.base is rows[0].base for r in rows)
    for k, v in x.items():
        np.testing.assert_array_equal(raw.channels[f"seismic/{k}"], v.astype(np.float32))


def test_longest_run_from_indices_matches_a_mask_scan():
    rng = np.random.default_rng(7)
    for _ in range(200):
        mask = rng.random(int(rng.integers(1, 60))) < rng.random()
        best = cur = 0
        for v in mask:  # reference: the plain scan
            cur = cur + 1 if v else 0
            best = max(best, cur)
        assert _longest_run(np.flatnonzero(mask)) == best


def test_nan_count_across_blocks_and_a_sum_that_overflows():
    n = 3 * CHECK_BLOCK + 100
    fs = 1000.0
    bad = np.zeros(n, dtype=np.float32)
    bad[[CHECK_BLOCK - 1, CHECK_BLOCK, 3 * CHECK_BLOCK + 5]] = np.nan
    bad[2 * CHECK_BLOCK + 1] = np.inf
    raw = RawRecording(Path("x.tdms"), {"a1": bad}, fs_hz=fs)
    first = (CHECK_BLOCK - 1) / fs
    with pytest.raises(
        ValidationError,
        match=rf"channel a1 has 3 NaN samples from {first:.2f} s; channel a1 has 1 infinite "
        rf"samples from {(2 * CHECK_BLOCK + 1) / fs:.2f} s",
    ):
        check_recording(raw, {"a1": _spec("a1")}, run_id="r", manifest="m", fs_expected_hz=None)
    # finite samples whose float32 sum overflows to inf: the exact count finds nothing
    huge = np.full(n, 3e38, dtype=np.float32)
    with np.errstate(over="ignore"):
        assert not np.isfinite(np.add.reduce(huge))
    raw = RawRecording(Path("x.tdms"), {"a1": huge}, fs_hz=fs)
    fs_got, _ = check_recording(
        raw, {"a1": _spec("a1")}, run_id="r", manifest="m", fs_expected_hz=None
    )
    assert fs_got == fs


def test_spin_excerpt_is_the_bounded_middle_of_the_record():
    fs = 10_000.0
    # 64 revolutions at 20 Hz are 32,000 samples: 32,768 (a power of two) the next fast length
    assert spin_excerpt(6_000_000, fs, 20.0) == slice(2_983_616, 3_016_384)
    # at 2 Hz 320,000 samples: 327,680 = 5/4 × 2^18
    assert spin_excerpt(6_000_000, fs, 2.0) == slice(2_836_160, 3_163_840)
    # at 200 Hz 64 revolutions are 3,200 samples: the floor decides
    assert spin_excerpt(6_000_000, fs, 200.0) == slice(2_991_808, 3_008_192)
    assert SPIN_EXCERPT_SAMPLES == 1 << 14
    assert spin_excerpt(10_000, fs, 20.0) == slice(0, 10_000)  # shorter: the whole record
    # bounded: the length does not grow with the record
    for n in (100_000, 1_000_000, 50_000_000):
        part = spin_excerpt(n, fs, 20.0)
        assert part.stop - part.start == 32_768
    assert SPIN_EXCERPT_REVOLUTIONS >= 8 * 8  # far above the estimator's 8 revolutions


def test_spin_check_on_a_long_record_is_the_excerpt_s_and_finds_the_spin(monkeypatch):
    """A steady off-nominal spin over 40 excerpts' worth of record: the warning is the one of
    the middle excerpt alone (same computation: equal strings), it names the true speed (to the
    rpm printed; the fit's error here is ~1e-5 Hz), and the estimator saw only the excerpt."""
    fs, f, nominal_rpm = 2000.0, 21.37, 1200.0  # 6.8 % fast
    n = 40 * SPIN_EXCERPT_SAMPLES
    t = np.arange(n) / fs
    rng = np.random.default_rng(4)
    lines = np.sin(2 * np.pi * f * t) + 0.3 * np.sin(2 * np.pi * 3 * f * t + 1.0)
    data = np.vstack([lines + 0.1 * rng.standard_normal(n), -0.5 * lines])
    chans = [ChannelInfo(name=c, quantity="acceleration", unit="m/s^2") for c in ("a1", "a2")]
    meta = RunMeta(run_id="r", kind="spin", system="seismic", speed_rpm=nominal_rpm)
    seen = []

    class Spy(validate.StreamingSpin):
        def update(self, chunk):
            seen.append(np.shape(chunk))
            super().update(chunk)

    monkeypatch.setattr(validate, "StreamingSpin", Spy)
    (msg,) = spin_warnings(data, chans, fs, meta, tolerance=0.05)
    assert f"spin peak at {f * 60:.0f} rpm ({f:.3f} Hz)" in msg
    assert seen == [(2, SPIN_EXCERPT_SAMPLES)]  # 64 revolutions: 6,400 samples, under the floor
    part = spin_excerpt(n, fs, nominal_rpm / 60)
    assert spin_warnings(data[:, part], chans, fs, meta, tolerance=0.05) == [msg]


@pytest.mark.parametrize("kind", ["noise", "spin"])
def test_build_run_holds_one_calibrated_record_and_one_raw_channel(tmp_path, kind):
    """Peak traced memory of build_run: the float64 block, scaled in place (1), plus one raw
    channel as npTDMS reads it (float32, 1/8) and its read buffers (~1/8), at most.

    Before, the raw record (float32, ½) and the calibrated array (1) were both allocated (1.5×;
    2.0× before that, when Run copied), and the spin check's transforms over the whole record
    took it to 3.6×. tracemalloc counts numpy's buffers when allocated, so 1.25× is the
    expectation; 1.4× leaves room for the checks' blocks (the spin excerpt's FFT: 16,384
    samples) and the hash thread's 1 MiB reads.
    """
    n = 1 << 20
    rng = np.random.default_rng(5)
    x = {k: rng.standard_normal(n) for k in ("a1", "a2", "a3", "a4")}
    units = dict.fromkeys(x, "V")
    start = dt.datetime(2024, 1, 1, tzinfo=dt.UTC)
    write_tdms(tmp_path / "r.tdms", "seismic", x, units, 2048.0, start, {})
    speed = "speed_rpm = 1200\n" if kind == "spin" else ""
    (tmp_path / "m.toml").write_text(
        f'[campaign]\nname = "mem"\n\n{RIG}\n[[runs]]\nid = "r"\nfile = "r.tdms"\n'
        f'kind = "{kind}"\nsystem = "seismic"\nplane = "yz"\n{speed}'
    )
    campaign = load_manifest(tmp_path / "m.toml")
    spec = campaign.runs[0]
    build_run(campaign, spec, provenance={})  # imports and first-call caches outside the trace
    tracemalloc.start()
    try:
        run = build_run(campaign, spec, provenance={})
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    calibrated = run.data.nbytes
    assert calibrated == 4 * n * 8
    assert peak <= 1.4 * calibrated, f"peak {peak / calibrated:.2f}x the calibrated record"
    assert not run.data.flags.writeable


def test_run_file_paths_resolve_as_path_resolve(tmp_path):
    """The manifest resolves each run folder once: the paths must be ``Path.resolve``'s."""
    from mvtest.io.manifest import _Ctx

    (tmp_path / "real").mkdir()
    (tmp_path / "real" / "a.csv").write_text("x")
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "b.csv").write_text("x")
    (tmp_path / "link").symlink_to(tmp_path / "real")  # a folder symlink
    (tmp_path / "real" / "c.csv").symlink_to(tmp_path / "other" / "b.csv")  # a file symlink
    ctx = _Ctx(tmp_path / "m.toml", tmp_path)
    for rel in (
        "real/a.csv",
        "link/a.csv",
        "link/c.csv",
        "link/../other/b.csv",
        "./real/./a.csv",
        "a.csv",
        "missing/x.csv",
        str(tmp_path / "link" / "a.csv"),
        "real/..",
    ):
        for _ in range(2):  # the second time from the folder cache
            assert ctx._resolve(rel) == (tmp_path / rel).resolve(), rel


def test_spin_screen_gives_the_warnings_of_the_whole_estimate(monkeypatch):
    """The comb screen (:func:`validate._surely_within`) against the estimate with its fit, on
    random runs: spin 0–3 % or 0–12 % off nominal, noise, random order amplitudes, half of them
    with a strong non-harmonic line in the search band. The warnings must be the same strings."""
    fs, n = 2000.0, 6000
    chans = [ChannelInfo(name=c, quantity="acceleration", unit="m/s^2") for c in ("a1", "a2")]
    meta = RunMeta(run_id="r", kind="spin", system="seismic", speed_rpm=1200.0)
    rng = np.random.default_rng(2024)
    t = np.arange(n) / fs
    real = validate._surely_within
    screened = warned = 0
    took: list[bool] = []

    def spy(*args):
        took.append(real(*args))
        return took[-1]

    for case in range(60):
        # half the runs near nominal (the screen's side), half anywhere up to 12 % off
        off = 0.03 if case % 4 < 2 else 0.12
        f = 20.0 * (1 + rng.uniform(-off, off))
        amps = rng.uniform(0.05, 1.0, size=4) * (rng.random(4) < 0.8)
        amps[rng.integers(0, 4)] = 1.0  # at least one order carries a line
        lines = sum(
            a * np.cos(2 * np.pi * o * f * t + rng.uniform(0, 6.3))
            for o, a in zip((0.5, 1.0, 2.0, 3.0), amps, strict=True)
        )
        if case % 2:
            lines = lines + 2.0 * np.cos(2 * np.pi * 20.0 * rng.uniform(0.8, 1.2) * t)
        noise = 10.0 ** rng.uniform(-3, -0.5)
        data = np.vstack(
            [lines + noise * rng.standard_normal(n), -0.6 * lines + noise * rng.standard_normal(n)]
        )
        took.clear()
        monkeypatch.setattr(validate, "_surely_within", spy)
        got = spin_warnings(data, chans, fs, meta, tolerance=0.05)
        monkeypatch.setattr(validate, "_surely_within", lambda *a: False)
        want = spin_warnings(data, chans, fs, meta, tolerance=0.05)
        assert got == want, (case, f)
        screened += bool(took and took[0])
        warned += bool(want)
    # both sides of the decision are exercised
    assert screened >= 15 and warned >= 10, (screened, warned)
