"""Sweep runs through reduce: loads by Eq. 28 first, then orders, critical speeds, tables.

The sweep runs are built here, not simulated by ``mvtest simulate``: a coast-down whose lateral
interface force is a single-mode mount's response to imbalance (time-stepped by a recursive
filter, independent of the convolution the sweep-rate correction uses) plus a constant 2× line
of known amplitude and phase; the moment is a fixed fraction of the force. The accelerations
are the rig's forward kinematics (Eq. 27, the inverse of Eq. 28), so reduce must undo them.
"""

from __future__ import annotations

import csv
import hashlib
import math

import numpy as np
import pytest

from mvtest.dsp import loads as dsp_loads
from mvtest.dsp.campaign import _peak_ratio
from mvtest.errors import ReduceError
from mvtest.io.run import ChannelInfo, Run, RunMeta
from mvtest.reduce import ReduceSettings, reduce_store
from mvtest.reduce.pipeline import COLUMNS
from mvtest.tables_schema import APPENDED
from test_reduce_support import RIG, make_store, seismic_run

FS = 2048.0
FN, ZETA, C_IMB = 50.0, 0.03, 2e-4  # mode at 3000 rpm; imbalance force C f² (N, f in Hz)
F_START, F_END, DURATION = 80.0, 20.0, 30.0  # 4800 → 1200 rpm in 30 s (2 Hz/s)
TWO = (0.05, -1.0)  # 2× force line: amplitude (N), phase (rad)
M_RATIO = 0.04  # interface moment = 0.04 m × force


def _theta(t):
    al = (F_END - F_START) / DURATION
    return 2 * np.pi * (F_START * t + 0.5 * al * t * t), F_START + al * t


def _sdof_force(t):
    """Transmitted imbalance force, time-stepped at 8× the record rate (bilinear warping at
    16 kHz: (π fn/fs)²/3 = 3e-5, 0.1 rpm), then every 8th sample."""
    from scipy import signal

    up = 8
    fs = FS * up
    tt = np.arange(t.size * up) / fs
    th, f = _theta(tt)
    wn = 2 * np.pi * FN
    b, a = signal.bilinear([2 * ZETA * wn, wn * wn], [1, 2 * ZETA * wn, wn * wn], fs)
    tp = np.arange(int(fs * 5)) / fs - 5
    u = np.concatenate(
        [C_IMB * F_START**2 * np.cos(2 * np.pi * F_START * tp), C_IMB * f**2 * np.cos(th)]
    )
    return signal.lfilter(b, a, u)[tp.size :][::up]


def _tacho(th):
    """0-5 V pulse 0.3 rev wide, rising through 2.5 V at θ = 0 mod 2π on a ramp 4 samples
    long at the top speed (shorter in samples at lower speeds: the edge is in angle)."""
    frac = np.mod(th / (2 * np.pi) + 0.5, 1.0) - 0.5
    ramp = np.clip(frac / (4 * F_START / FS) + 0.5, 0.0, 1.0)
    return np.where(frac < 0.3, 5.0 * ramp, 0.0)


def sweep_run(run_id="coast-yz", *, tacho=True, plane="yz", noise=5e-4, seed=3) -> Run:
    """The coast-down as a stored run. ``noise``: white force noise (N rms) — on a 2× of
    0.05 N in an 8-rev Hann block (≥ 200 samples) it scatters the amplitude by
    noise √(3/200)/0.05 = 0.12 % (1σ), so that the 1 % checks test the method."""
    n = int(DURATION * FS)
    t = np.arange(n) / FS
    th, _ = _theta(t)
    rng = np.random.default_rng(seed)
    F = _sdof_force(t) + TWO[0] * np.cos(2 * th + TWO[1]) + noise * rng.normal(size=n)
    M = M_RATIO * F
    s = RIG["seismic"]
    m_rig = M if plane == "yz" else -M
    acc = dsp_loads.seismic_accelerations(
        F, m_rig, s["Ms_kg"], s["Isxx_kg_m2"], s["d1_m"], s["d2_m"], s["d3_m"]
    )
    rows = list(acc)
    chans = [
        ChannelInfo(f"a{i}", "acceleration", "m/s^2", "y" if i < 3 else "z") for i in range(1, 5)
    ]
    if tacho:
        rows.append(_tacho(th))
        chans.append(ChannelInfo("tacho", "tacho", "V"))
    meta = RunMeta(
        run_id,
        "sweep",
        "seismic",
        0.0,
        plane,
        "flex",
        speed_start_rpm=60 * F_START,
        speed_end_rpm=60 * F_END,
    )
    data = np.vstack(rows)
    sha = hashlib.sha256(data.tobytes()).hexdigest()
    return Run(meta, data, FS, tuple(chans), provenance={"source_sha256": sha})


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _truth_rpm():
    return 60.0 * FN * _peak_ratio(ZETA)  # closed form: the transmitted force's steady peak


SET = ReduceSettings(inertia="system", orders=(1.0, 2.0))


@pytest.fixture(scope="module")
def reduced(tmp_path_factory):
    root = tmp_path_factory.mktemp("sweep") / "store"
    # (the tacho-less sweep through the store: test_sweep_without_tacho_through_the_store)
    runs = [sweep_run(), seismic_run("flex-yz-1200", speed_rpm=1200.0, configuration="flex")]
    make_store(root, runs)
    summary = reduce_store(root, settings=SET)
    return root, summary


def test_sweep_order_tracks_amplitude_and_phase(reduced):
    root, summary = reduced
    assert not summary.failed
    rows = _rows(root / "reduced" / "order_tracks.csv")
    assert rows and {r["source"] for r in rows} == {"sweep"}
    assert {r["method"] for r in rows} == {"cot", "vold_kalman"}
    for method in ("cot", "vold_kalman"):
        two = [
            r
            for r in rows
            if r["run_id"] == "coast-yz"
            and r["quantity"] == "Fy"
            and r["method"] == method
            and float(r["order"]) == 2.0
            and 1.0 < float(r["time_s"]) < DURATION - 1.0
        ]
        amp = np.array([float(r["amplitude"]) for r in two])
        ph = np.array([float(r["phase_deg"]) for r in two])
        sp = np.array([float(r["speed_rpm"]) for r in two])
        # the 2× line's true amplitude and phase: 1 % and 1° (issue targets). Through the
        # resonance the 1× is 170 × the 2× (8.4 N) and changes within a block: its leakage
        # (Hann, one order away) is a few % of the 2× there — 5 % and 3° within ±300 rpm
        off = np.abs(sp - 3000.0) > 300.0
        d = (ph - math.degrees(TWO[1]) + 180) % 360 - 180
        assert np.max(np.abs(amp[off] / TWO[0] - 1)) < 0.01, method
        assert np.max(np.abs(d[off])) < 1.0, method
        assert np.max(np.abs(amp / TWO[0] - 1)) < 0.05, method
        assert np.max(np.abs(d)) < 3.0, method
        # the moment's 2× is M_RATIO × the force's (Eq. 28 undone exactly)
        mx = [
            float(r["amplitude"])
            for r in rows
            if r["run_id"] == "coast-yz"
            and r["quantity"] == "Mx"
            and r["method"] == method
            and float(r["order"]) == 2.0
            and 1.0 < float(r["time_s"]) < DURATION - 1.0
        ]
        np.testing.assert_allclose(np.array(mx) / amp, M_RATIO, rtol=0.01)
    # block speeds: the true speed at the block time, 0.05 %
    cot = [r for r in rows if r["run_id"] == "coast-yz" and r["method"] == "cot"]
    t = np.array([float(r["time_s"]) for r in cot])
    sp = np.array([float(r["speed_rpm"]) for r in cot])
    np.testing.assert_allclose(sp, 60 * _theta(t)[1], rtol=5e-4)


def test_sweep_critical_speed_in_the_ladder_table(reduced):
    root, _ = reduced
    rows = _rows(root / "reduced" / "critical_speeds.csv")
    sweep = {r["run_id"]: r for r in rows if r["source"] == "sweep" and r["quantity"] == "Fy"}
    truth = _truth_rpm()
    for rid in ("coast-yz",):
        r = sweep[rid]
        assert r["method"] == "sdof-fit-1x+sweep-rate"
        assert abs(float(r["critical_speed_rpm"]) - truth) < 10.0  # the target
        # the uncompensated peak lags (coast-down: below), and the shift is reported
        unc = float(r["uncompensated_critical_speed_rpm"])
        assert unc < truth - 10.0
        assert float(r["sweep_shift_rpm"]) == pytest.approx(
            unc - float(r["critical_speed_rpm"]), rel=1e-9
        )
        assert r["sweep_correction_reliable"] == "true"
        assert float(r["critical_speed_sigma_rpm"]) > 0
    # a ladder row of the same table says it is one
    assert all(r["source"] in ("ladder", "sweep") for r in rows)


def test_sweep_campbell_points_and_harmonics(reduced):
    root, _ = reduced
    camp = [r for r in _rows(root / "reduced" / "campbell_test.csv") if r["source"] == "sweep"]
    assert {r["run_id"] for r in camp} == {"coast-yz"}
    for r in camp:  # the 1× crossing of the mode: frequency = speed / 60
        assert float(r["frequency_hz"]) == pytest.approx(float(r["speed_rpm"]) / 60.0)
        assert r["kind"] == "sweep"
    harm = _rows(root / "reduced" / "harmonics.csv")
    assert {r["source"] for r in harm if r["run_id"] == "flex-yz-1200"} == {"ladder"}
    sw = [r for r in harm if r["run_id"] == "coast-yz"]
    assert sw and {r["source"] for r in sw} == {"sweep"}
    # harmonics stay ordered by run id
    ids = [r["run_id"] for r in harm]
    assert ids == sorted(ids)
    runs = {r["run_id"]: r for r in _rows(root / "reduced" / "runs.csv")}
    assert runs["coast-yz"]["speed_source"] == "tacho"
    assert float(runs["coast-yz"]["sweep_rate_rpm_s"]) == pytest.approx(
        60 * (F_END - F_START) / DURATION, rel=1e-3
    )


def test_sweep_maps_parseval_and_arrays(reduced):
    from mvtest.io.store import Store

    root, _ = reduced
    rows = [
        r
        for r in _rows(root / "reduced" / "sweep_maps.csv")
        if r["run_id"] == "coast-yz" and r["quantity"] == "Fy"
    ]
    assert rows
    # far from the mode (≥ 4000 rpm) the 2× bin holds the 2× line's amplitude
    two = [float(r["amplitude"]) for r in rows if float(r["order"]) == 2.0]
    assert two and np.median(two) == pytest.approx(TWO[0], rel=0.02)
    with Store.open(root) as st:
        arrays, _ = st.read_result("spectra/coast-yz")
    ms = arrays["sweep_order_ms_Fy"]
    psd = arrays["sweep_frequency_psd_Fy"]
    edges = arrays["sweep_map_speed_edges_rpm"]
    assert ms.shape[0] == psd.shape[0] == edges.size - 1
    # conservation: each map's bins, weighted by their blocks/frames, hold the record's mean
    # square (Parseval in angle and in time; the maps leave out only the record's ends and
    # the order map the content above 32× — noise). Within 3 %: the two maps' blocks and
    # frames tile the record differently where the power changes fast (near the mode).
    from mvtest.reduce.loads import run_loads

    fy = run_loads(sweep_run(), RIG, "system").values["Fy"]
    want = float(np.mean((fy - fy.mean()) ** 2))
    f = arrays["sweep_map_frequency_hz"]
    co, cf = arrays["sweep_map_order_count"], arrays["sweep_map_frequency_count"]
    ok_o, ok_f = co > 0, cf > 0
    # (an 8-rev block lasts 8/speed: blocks weigh by their time, frames all last the same)
    wo = co / (0.5 * (edges[:-1] + edges[1:]))
    tot_o = np.sum(wo[ok_o] * np.sum(ms[ok_o], axis=1)) / wo.sum()
    tot_f = np.sum(cf[ok_f] * np.sum(psd[ok_f], axis=1) * f[1]) / cf.sum()
    assert tot_o == pytest.approx(want, rel=0.03)
    assert tot_f == pytest.approx(want, rel=0.03)


def test_ladder_tables_only_gain_the_source_column(tmp_path):
    # the accepted change for a ladder-only campaign: `source` appended, the new sweep tables
    # empty (header only), nothing else
    root = make_store(tmp_path / "st", [seismic_run("a", speed_rpm=1200.0)])
    reduce_store(root, settings=SET)
    for name in ("harmonics", "campbell_test"):
        header = (root / "reduced" / f"{name}.csv").read_text().splitlines()[0].split(",")
        assert header[-1] == "source"
        assert header[: len(COLUMNS[name])] == list(COLUMNS[name])
    assert APPENDED["critical_speeds"] == ("source",)
    for name in ("order_tracks", "sweep_maps"):
        text = (root / "reduced" / f"{name}.csv").read_text()
        assert text.splitlines() == [",".join(COLUMNS[name])]


def test_sweep_without_tacho_or_speeds_is_refused(tmp_path):
    from mvtest.reduce.per_run import reduce_run

    run = sweep_run("bare", tacho=False)
    meta = RunMeta("bare", "sweep", "seismic", 0.0, "yz", "flex")
    bare = Run(meta, run.data, run.fs_hz, run.channels, provenance=run.provenance)
    root = make_store(tmp_path / "st", [bare])
    from mvtest.io.store import Store

    with (
        Store.open(root) as st,
        pytest.raises(ReduceError, match="run bare: sweep without a tacho needs speed_start_rpm"),
    ):
        reduce_run(st, "bare", SET)


def test_sweep_without_tacho_speed_from_the_vibration():
    # in memory (the Run carries speed_start_rpm/speed_end_rpm): the 1× ridge of Fy
    from mvtest.reduce import sweeps

    payload, arrays = sweeps.reduce_sweep(sweep_run("coast-notacho", tacho=False), RIG, SET)
    assert payload["profile"]["speed_source"] == "vibration"
    t = arrays["sweep_profile_time_s"]
    keep = (t > 2.0) & (t < DURATION - 2.0)
    # issue: 0.1 %, away from the mode: through it the 1× phase (the angle followed) turns
    # by the mode's phase, ~π in 2ζ fn / rate = 1.5 s, a speed bias of up to
    # rate / (2π ζ fn) = 0.2 Hz (docs/sweeps.md)
    keep &= np.abs(60 * _theta(t)[1] - 3000) > 600
    sp = arrays["sweep_profile_speed_rpm"][keep]
    np.testing.assert_allclose(sp, 60 * _theta(t[keep])[1], rtol=1e-3)
    crit = {r["quantity"]: r for r in payload["critical_speeds"]}
    assert abs(crit["Fy"]["critical_speed_rpm"] - _truth_rpm()) < 10.0
    # without a tacho the phase origin is the 1× line's own: amplitudes still within 1 %
    # (1 % off the mode, where the profile is unbiased; 5 % through it)
    two = [
        (r["amplitude"], r["speed_rpm"])
        for r in payload["order_tracks"]
        if r["quantity"] == "Fy" and r["order"] == 2.0 and 1.0 < r["time_s"] < DURATION - 1
    ]
    amp, sp = np.array(two).T
    off = np.abs(sp - 3000.0) > 600.0
    assert np.max(np.abs(amp[off] / TWO[0] - 1)) < 0.01
    assert np.max(np.abs(amp / TWO[0] - 1)) < 0.05


@pytest.mark.parametrize("chunk", [None, 8192])
def test_sweep_without_tacho_through_the_store(tmp_path, chunk):
    # the store keeps speed_start_rpm/speed_end_rpm: a tacho-less sweep is reduced from it,
    # in memory and streamed (chunk of 4 s of the 30 s record), speed from the 1× ridge
    root = make_store(tmp_path / "st", [sweep_run("coast-bare", tacho=False)])
    summary = reduce_store(root, settings=SET, chunk_samples=chunk)
    assert summary.failed == []
    (run,) = [r for r in _rows(root / "reduced" / "runs.csv") if r["run_id"] == "coast-bare"]
    assert run["speed_source"] == "vibration"
    # the profile's first knot: the first ridge frame's centre (8 revs, then 9 frames'
    # smoothing), within the sweep's first 0.8 s (2 Hz/s: 96 rpm)
    assert 60 * F_START - 96 < float(run["speed_start_measured_rpm"]) <= 60 * F_START
    rows = _rows(root / "reduced" / "critical_speeds.csv")
    (r,) = [r for r in rows if r["run_id"] == "coast-bare" and r["quantity"] == "Fy"]
    assert r["source"] == "sweep" and r["method"] == "sdof-fit-1x+sweep-rate"
    truth = _truth_rpm()
    assert abs(float(r["critical_speed_rpm"]) - truth) < 10.0  # the target
    # the coast-down's lag reported (without a tacho the ridge's phase through the mode
    # biases the speed there, docs/sweeps.md: measured 2996 rpm uncompensated, 3009 corrected)
    unc, crit = float(r["uncompensated_critical_speed_rpm"]), float(r["critical_speed_rpm"])
    assert float(r["sweep_shift_rpm"]) == pytest.approx(unc - crit, rel=1e-9)
    assert float(r["sweep_shift_rpm"]) < 0
    assert r["sweep_correction_reliable"] == "true"


def test_tables_rebuilt_from_the_cache_are_identical(reduced, tmp_path):
    # a campaign-level setting rebuilds the tables from the cached per-run rows (the sweep
    # payload travels in the cache): the sweep tables come out byte-identical
    import shutil

    root, _ = reduced
    copy = tmp_path / "store"
    shutil.copytree(root, copy)
    before = {
        n: (copy / "reduced" / f"{n}.csv").read_text() for n in ("order_tracks", "sweep_maps")
    }
    again = reduce_store(
        copy, settings=ReduceSettings(inertia="system", orders=(1.0, 2.0), detect_snr_db=7.0)
    )
    assert again.runs_reduced == 0 and again.tables_rebuilt
    for name, text in before.items():
        assert (copy / "reduced" / f"{name}.csv").read_text() == text
    crit = [r for r in _rows(copy / "reduced" / "critical_speeds.csv") if r["source"] == "sweep"]
    assert crit and abs(float(crit[0]["critical_speed_rpm"]) - _truth_rpm()) < 10.0


def test_kistler_sweep_gives_both_planes():
    # a Kistler coast-down: Eq. 20 and the moment equations first; Fx and Fy both see the mode
    from mvtest.reduce import sweeps

    n = int(DURATION * FS)
    t = np.arange(n) / FS
    th, _ = _theta(t)
    f = _sdof_force(t)
    loads = {"Fx": f, "Fy": 0.5 * f, "Fz": 0 * f, "Mx": 0.02 * f, "My": 0.01 * f, "Mz": 0 * f}
    k = RIG["kistler"]
    ch = dsp_loads.kistler_channels_from_interface(
        *(loads[q] for q in ("Fx", "Fy", "Fz", "Mx", "My", "Mz")), k["a_m"], k["b_m"], k["az0_m"]
    )
    names = ("fx12", "fx34", "fy14", "fy23", "fz1", "fz2", "fz3", "fz4")
    data = np.vstack([np.asarray(ch[c], dtype=float) for c in names] + [_tacho(th)])
    chans = tuple(ChannelInfo(c, "force", "N", c[1]) for c in names) + (
        ChannelInfo("tacho", "tacho", "V"),
    )
    meta = RunMeta("k-coast", "sweep", "kistler", 0.0, "", "grounded")
    run = Run(meta, data, FS, chans, provenance={"source_sha256": "k"})
    payload, _ = sweeps.reduce_sweep(run, RIG, SET)
    crit = {r["quantity"]: r for r in payload["critical_speeds"]}
    assert set(crit) == {"Fx", "Fy", "Mx", "My"}
    for q in ("Fx", "Fy"):
        assert abs(crit[q]["critical_speed_rpm"] - _truth_rpm()) < 10.0, q
    assert {r["plane"] for r in payload["critical_speeds"]} == {"xz", "yz"}


def test_sweep_payload_packed_by_columns_round_trips():
    """A sweep's big tables travel by columns; sweep_table gives back equal rows in the same
    key order, from the packed form, its JSON round trip (the cache) and the row form an older
    cache holds. Rows of differing keys stay rows."""
    import json

    from mvtest.reduce.sweeps import _pack, _some_columns, sweep_table

    rows = [
        {"run_id": "a", "order": 1.0, "amplitude": 0.5 * k, "phase_deg": math.nan, "n": k}
        for k in range(5)
    ]
    packed = _pack(rows)
    assert isinstance(packed, dict) and len(json.dumps(packed)) < len(json.dumps(rows))
    cached = json.loads(json.dumps({"h": packed}))
    for payload in ({"h": packed}, cached, {"h": rows}):
        got = sweep_table(payload, "h")
        assert [list(r) for r in got] == [list(r) for r in rows]
        assert json.dumps(got) == json.dumps(rows)  # equal values (NaN included)
        # the lighter reader: each row with only the keys asked for (and present)
        assert _some_columns(payload, "h", ("n", "amplitude", "absent")) == [
            {"n": r["n"], "amplitude": r["amplitude"]} for r in rows
        ]
    mixed = [{"a": 1.0}, {"a": 2.0, "b": 3.0}]
    assert _pack(mixed) is mixed and sweep_table({"m": mixed}, "m") == mixed
    assert _some_columns({"m": mixed}, "m", ("b",)) == [{}, {"b": 3.0}]
    assert _pack([]) == [] and sweep_table({}, "h") == [] and sweep_table(None, "h") == []


def test_sweep_rows_made_by_columns_follow_the_row_layout():
    """order_tracks / harmonics, made as columns: every row's values agree with each other by
    their definitions (f = order × speed, rpm = 60 × spin, SNR = 20 log10(A / noise)), the rows
    run load by load, order by order, COT then Vold–Kalman, block by block, and the COT rows
    of order_tracks are the harmonics rows. Relative 1e-12: one product or quotient apart."""
    from mvtest.reduce import sweeps

    payload, _ = sweeps.reduce_sweep(sweep_run(), RIG, SET)
    packed, _ = sweeps.reduce_sweep(sweep_run(), RIG, SET, packed=True)
    tracks, harm = payload["order_tracks"], payload["harmonics"]
    assert sweeps.sweep_table(packed, "order_tracks") == tracks
    assert sweeps.sweep_table(packed, "harmonics") == harm
    assert all(type(r["amplitude"]) is float and type(r["repeat"]) is int for r in harm)
    key = [(r["quantity"], r["order"], r["method"]) for r in tracks]
    segments = list(dict.fromkeys(key))
    nb = len(tracks) // len(segments)
    assert key == [s for s in segments for _ in range(nb)]  # contiguous segments of nb blocks
    assert [s[2] for s in segments[:2]] == ["cot", "vold_kalman"]
    cot = [r for r in tracks if r["method"] == "cot"]
    assert len(cot) == len(harm)
    for t, h in zip(cot, harm, strict=True):
        for k in ("quantity", "order", "time_s", "speed_rpm", "amplitude", "phase_deg", "unit"):
            assert t[k] == h[k], k
        assert math.isclose(h["speed_rpm"], 60.0 * h["spin_hz"], rel_tol=1e-12)
        assert math.isclose(h["frequency_hz"], h["order"] * h["spin_hz"], rel_tol=1e-12)
        snr = 20.0 * math.log10(h["amplitude"] / h["noise_amplitude"])
        assert math.isclose(h["snr_db"], snr, rel_tol=1e-12, abs_tol=1e-12)
    for r in tracks:
        assert math.isclose(r["frequency_hz"], r["order"] * r["speed_rpm"] / 60.0, rel_tol=1e-12)


def test_sweep_cache_record_round_trips():
    """The cache record of a sweep: float columns as float64 arrays, the rest run-length
    encoded in a small JSON; decoded, the same rows (equal values and types, NaN included,
    same key order). A record whose array is missing is refused (the run is reduced again)."""
    import json

    from mvtest.reduce import sweeps

    packed, _ = sweeps.reduce_sweep(sweep_run(), RIG, SET, packed=True)
    packed["sweep_maps"]["values"][0] = list(packed["sweep_maps"]["values"][0])
    enc, arrays = sweeps.cache_encode(packed)
    text = json.dumps(enc, allow_nan=True)
    rows_text = json.dumps(sweeps._rows((packed, {}))[0], allow_nan=True)
    assert len(text) < 0.02 * len(rows_text)  # no float spelled in text
    assert arrays and all(
        k.startswith(sweeps.CACHE_ARRAY_PREFIX) and a.dtype == np.float64 for k, a in arrays.items()
    )
    assert sweeps.cache_needs_arrays(json.loads(text)) and not sweeps.cache_needs_arrays(packed)
    back = sweeps.cache_decode(json.loads(text), {k: a.copy() for k, a in arrays.items()})
    for name in ("order_tracks", "harmonics", "sweep_maps"):
        a, b = sweeps.sweep_table(packed, name), sweeps.sweep_table(back, name)
        assert [list(r) for r in a] == [list(r) for r in b]
        assert json.dumps(a, allow_nan=True) == json.dumps(b, allow_nan=True)
        assert [[type(v) for v in r.values()] for r in a] == [
            [type(v) for v in r.values()] for r in b
        ]
    assert json.dumps(back["critical_speeds"]) == json.dumps(packed["critical_speeds"])
    missing = dict(arrays)
    missing.pop(next(iter(missing)))
    with pytest.raises(KeyError, match=sweeps.CACHE_ARRAY_PREFIX):
        sweeps.cache_decode(json.loads(text), missing)
