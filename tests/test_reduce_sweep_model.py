"""Issue 12: the harmonic model from sweeps; sweeps reduced in bounded memory; no tacho.

The sweep here is a slow coast-down with no mode in range: its interface loads are exact
``C_h Ω² cos(h θ + φ_h)`` laws (plus white noise), written down first, then turned into the
seismic accelerations by the forward kinematics (Eq. 27), so that what reduce fits can be
compared with the ``C_h`` that made the record.
"""

from __future__ import annotations

import csv
import hashlib
import math

import numpy as np
import pytest

from mvtest.dsp import loads as dsp_loads
from mvtest.io.run import ChannelInfo, Run, RunMeta
from mvtest.reduce import ReduceSettings, reduce_store
from test_reduce_support import RIG, make_store, seismic_run

FS = 2048.0
RPM_START, RPM_END, DURATION = 1500.0, 300.0, 40.0  # 30 rpm/s: an 8-rev block at 300 rpm
# spans ±6 % of its speed, so the Hann-weighted Ω² of a block is its centre's × (1 + 1e-4)
C_FORCE = {1.0: (5e-6, 0.3), 2.0: (1e-6, -1.0), 3.0: (5e-7, 2.0)}  # N s², rad
C_MOMENT = {1.0: (2e-7, 1.1)}  # N m s²
NOISE = 5e-4  # N rms white (moment: 0.1 × in N m)
SET = ReduceSettings(inertia="system", orders=(1.0, 2.0, 3.0))


def _theta(t):
    f0, f1 = RPM_START / 60.0, RPM_END / 60.0
    al = (f1 - f0) / DURATION
    return 2 * np.pi * (f0 * t + 0.5 * al * t * t), f0 + al * t


def _tacho(th, f_top):
    frac = np.mod(th / (2 * np.pi) + 0.5, 1.0) - 0.5
    ramp = np.clip(frac / (4 * f_top / FS) + 0.5, 0.0, 1.0)
    return np.where(frac < 0.3, 5.0 * ramp, 0.0)


def law_sweep(
    run_id="law-coast",
    *,
    tacho=True,
    seed=5,
    configuration="law",
    noise=NOISE,
    plane="yz",
    scale=1.0,
    shift=0.0,
) -> Run:
    """The coast-down of exact C Ω² laws, as a stored seismic run of ``plane``; the plane's
    lateral loads are ``scale`` × the laws, their phases ``shift`` (rad) later per order."""
    n = int(DURATION * FS)
    t = np.arange(n) / FS
    th, f = _theta(t)
    w2 = (2 * np.pi * f) ** 2
    rng = np.random.default_rng(seed)
    F = scale * sum(c * w2 * np.cos(h * th + p + h * shift) for h, (c, p) in C_FORCE.items())
    F = F + noise * rng.normal(size=n)
    M = scale * sum(c * w2 * np.cos(h * th + p + h * shift) for h, (c, p) in C_MOMENT.items())
    M = M + 0.1 * noise * rng.normal(size=n)
    s = RIG["seismic"]
    m_rig = M if plane == "yz" else -M  # the xz plane's Eq. 28 moment is −My
    acc = dsp_loads.seismic_accelerations(
        F, m_rig, s["Ms_kg"], s["Isxx_kg_m2"], s["d1_m"], s["d2_m"], s["d3_m"]
    )
    rows = list(acc)
    chans = [
        ChannelInfo(f"a{i}", "acceleration", "m/s^2", "y" if i < 3 else "z") for i in range(1, 5)
    ]
    if tacho:
        rows.append(_tacho(th, RPM_START / 60.0))
        chans.append(ChannelInfo("tacho", "tacho", "V"))
    meta = RunMeta(
        run_id,
        "sweep",
        "seismic",
        0.0,
        plane,
        configuration,
        speed_start_rpm=RPM_START,
        speed_end_rpm=RPM_END,
    )
    data = np.vstack(rows)
    sha = hashlib.sha256(data.tobytes()).hexdigest()
    return Run(meta, data, FS, tuple(chans), provenance={"source_sha256": sha})


def _ladder(speeds=(300.0, 450.0, 600.0, 750.0)):
    out = []
    for k, sp in enumerate(speeds):
        w2 = (2 * np.pi * sp / 60.0) ** 2
        out.append(
            seismic_run(
                f"law-yz-{sp:g}",
                speed_rpm=sp,
                configuration="law",
                force_lines={h: (c * w2, p) for h, (c, p) in C_FORCE.items()},
                moment_lines={h: (c * w2, p) for h, (c, p) in C_MOMENT.items()},
                noise=NOISE,
                seed=10 + k,
                fs=FS,
            )
        )
    return out


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def reduced(tmp_path_factory):
    root = tmp_path_factory.mktemp("law") / "store"
    make_store(root, [law_sweep(), *_ladder()])
    reduce_store(root, settings=SET)
    return root


def test_sweep_harmonic_model_recovers_c_per_order(reduced):
    rows = _rows(reduced / "reduced" / "harmonic_model.csv")
    sweep = {
        (r["quantity"], float(r["order"])): r
        for r in rows
        if r["source"] == "sweep" and r["run_id"] == "law-coast"
    }
    truth = {("Fy", h): c for h, (c, _) in C_FORCE.items()}
    truth.update({("Mx", h): c for h, (c, _) in C_MOMENT.items()})
    assert set(truth) <= set(sweep)
    for key, c in truth.items():
        r = sweep[key]
        # COT amplitude: within 0.1-0.4 % per block (docs/sweeps.md) and the fit averages
        # tens of blocks; the 3× at 300 rpm is 5e-4 N, 30 dB over its noise: 0.5 %
        assert float(r["C"]) == pytest.approx(c, rel=5e-3), key
        assert int(r["n_points"]) >= 10, key  # the law holds over the whole sweep
        assert float(r["r2"]) > 0.999, key
        assert r["C_unit"] == ("N s^2" if key[0] == "Fy" else "N m s^2")


def test_sweep_harmonic_model_agrees_with_the_ladder(reduced):
    rows = _rows(reduced / "reduced" / "harmonic_model.csv")
    header = (reduced / "reduced" / "harmonic_model.csv").read_text().splitlines()[0]
    assert header.endswith(",source,run_id")
    lad = {(r["quantity"], float(r["order"])): r for r in rows if r["source"] == "ladder"}
    swp = {(r["quantity"], float(r["order"])): r for r in rows if r["source"] == "sweep"}
    assert all(r["run_id"] == "" for r in lad.values())
    for key in (("Fy", 1.0), ("Fy", 2.0), ("Mx", 1.0)):
        a, b = float(lad[key]["C"]), float(swp[key]["C"])
        # both exact laws of the same C: each within ~0.2 % of it (the 2× at 300 rpm on the
        # ladder is 1e-4 N over 8 s of 5e-4 N noise: 0.4 % scatter), so within 1 % of each other
        assert b == pytest.approx(a, rel=1e-2), key
    # the sweep's row right after the ladder's of the same load and order
    keys = [(r["quantity"], r["order"], r["source"]) for r in rows]
    i = keys.index(("Fy", "1.0", "ladder"))
    assert keys[i + 1] == ("Fy", "1.0", "sweep")


def test_sweep_harmonics_carry_noise_and_snr():
    from mvtest.reduce import sweeps

    # noise 10× the fixture's: at 5e-4 N the bins beside a line also hold its own leakage
    # (its amplitude changes by ~±10 % within a block, and a Hann window's transform of
    # that ramp is not zero two bins off): the estimate is then conservative, up to 1.4×
    payload, _ = sweeps.reduce_sweep(law_sweep(noise=10 * NOISE), RIG, SET)
    rows = [r for r in payload["harmonics"] if r["quantity"] == "Fy" and r["order"] == 1.0]
    noise = np.array([r["noise_amplitude"] for r in rows])
    # white noise σ, resampled linearly to 64 angle samples a rev (no anti-alias filter: the
    # whole band folds in; an interpolated sample at fraction u has variance
    # ((1-u)² + u²) σ², 2/3 σ² on average), in a Hann block of N = 8 × 64 angle samples:
    # an amplitude estimate of mean square 4 σ_a² Σw² / (Σw)² = 6 σ_a² / N — closed form,
    # within 35 % (4 bins × a few blocks per speed bin: a χ² of ~16 dof, ±35 % at 2σ;
    # measured 0.77-1.14)
    pred = 10 * NOISE * math.sqrt(6.0 * (2.0 / 3.0) / (8 * 64))
    np.testing.assert_allclose(noise / pred, 1.0, atol=0.35)
    snr = np.array([r["snr_db"] for r in rows])
    amp = np.array([r["amplitude"] for r in rows])
    np.testing.assert_allclose(snr, 20 * np.log10(amp / noise), rtol=1e-9)


def test_sweep_starting_above_the_bound_gives_no_row():
    # a coast-down whose slowest speed is above model_speed_fraction × its critical speed
    # gives no harmonic-model row (the ladder's rule): the sample campaign's 5000 → 2000 rpm
    # coast-downs through ~3600 rpm, bound 900 rpm
    from types import SimpleNamespace

    from mvtest.reduce import sweeps

    hs = [
        {
            "quantity": "Fy",
            "order": 1.0,
            "speed_rpm": sp,
            "amplitude": 1e-6 * (2 * math.pi * sp / 60) ** 2,
            "snr_db": 40.0,
            "noise_amplitude": 1e-4,
            "system": "seismic",
            "configuration": "c",
            "added_mass_kg": 0.0,
        }
        for sp in np.linspace(2000.0, 5000.0, 40)
    ]
    crit = [
        {"quantity": "Fy", "plane": "yz", "critical_speed_rpm": 3600.0},
    ]
    res = SimpleNamespace(run_id="c", sweep={"harmonics": hs, "critical_speeds": crit})
    assert sweeps.harmonic_model([res], [], ReduceSettings()) == []
    crit[0]["critical_speed_rpm"] = math.nan  # no critical speed: no bound, the law fits
    (row,) = sweeps.harmonic_model([res], [], ReduceSettings())
    assert float(row["C"]) == pytest.approx(1e-6, rel=1e-12)
    assert row["n_points"] == 40 and row["source"] == "sweep"


def _assert_same(a, b, path=""):
    """Nested rows/arrays equal: numbers to 1e-12 relative (rounding of a sum's order)."""
    if isinstance(a, dict):
        assert set(a) == set(b), path
        for k in a:
            _assert_same(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list | tuple):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _assert_same(x, y, f"{path}[{i}]")
    elif isinstance(a, np.ndarray):
        np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-300, equal_nan=True, err_msg=path)
    elif isinstance(a, float):
        assert (math.isnan(a) and math.isnan(b)) or b == pytest.approx(a, rel=1e-12, abs=1e-300), (
            path,
            a,
            b,
        )
    else:
        assert a == b, path


@pytest.mark.parametrize("tacho", [True, False])
def test_streamed_sweep_equals_in_memory(tmp_path, tacho):
    from mvtest.io.store import Store
    from mvtest.reduce import sweeps

    run = law_sweep("law-stream", tacho=tacho)
    root = make_store(tmp_path / "st", [run])
    chunk = 5000  # 2.4 s of an 40 s record; a block of 8 revs at 300 rpm is 1.6 s
    with Store.open(root) as st:
        mem = sweeps.reduce_sweep(st.read_run("law-stream"), RIG, SET)
        seen = []
        real = sweeps.ChunkedChannels

        class Spy(real):
            def __init__(self, *a, **k):
                super().__init__(*a, **k)
                seen.append(self)

        sweeps.ChunkedChannels = Spy
        try:
            streamed = sweeps.reduce_sweep_streamed(st, "law-stream", RIG, SET, chunk)
        finally:
            sweeps.ChunkedChannels = real
    assert streamed[0]["profile"]["speed_source"] == ("tacho" if tacho else "vibration")
    _assert_same(mem, streamed)
    # memory: never more than a few chunks of the 81920-sample record held (the kernels'
    # requests are a chunk, doubled when a block is longer; plus the store block read)
    assert seen and max(s.peak_samples for s in seen) <= 3 * chunk


def test_streamed_sweep_through_reduce_store(tmp_path, monkeypatch):
    # reduce with --chunk-samples: the sweep takes the streamed path, same tables
    from mvtest.reduce import sweeps

    runs = [law_sweep("law-cs")]
    a = make_store(tmp_path / "a", runs)
    b = make_store(tmp_path / "b", runs)
    reduce_store(a, settings=SET)
    calls = []
    real = sweeps.reduce_sweep_streamed

    def spy(*args, **kw):
        calls.append(args[1])
        return real(*args, **kw)

    monkeypatch.setattr(sweeps, "reduce_sweep_streamed", spy)
    reduce_store(b, settings=SET, chunk_samples=4096)
    assert calls == ["law-cs"]
    for name in ("order_tracks", "harmonic_model", "critical_speeds", "sweep_maps"):
        ra, rb = _rows(a / "reduced" / f"{name}.csv"), _rows(b / "reduced" / f"{name}.csv")
        assert len(ra) == len(rb) > 0 or name == "critical_speeds", name
        for x, y in zip(ra, rb, strict=True):
            assert x.keys() == y.keys()
            for k in x:
                try:
                    fx, fy = float(x[k]), float(y[k])
                except ValueError:
                    assert x[k] == y[k], (name, k)
                    continue
                assert (math.isnan(fx) and math.isnan(fy)) or fy == pytest.approx(
                    fx, rel=1e-12, abs=1e-300
                ), (name, k)


def test_sweep_orbits_from_two_planes(tmp_path):
    # a coast-down per plane, both tacho-referenced: Fx = A cos(θ + φ), Fy = B cos(θ + φ − π/2)
    # (B = 0.6 A) is a forward ellipse of semi-axes A and B along x (force_orbit's closed form:
    # F₊ = (A + B)/2 e^{iφ}, F₋ = (A − B)/2 e^{iφ}); the y track interpolated at the x blocks
    runs = [
        law_sweep("orb-xz", plane="xz", seed=7),
        law_sweep("orb-yz", plane="yz", seed=8, scale=0.6, shift=-math.pi / 2),
    ]
    root = make_store(tmp_path / "st", runs)
    reduce_store(root, settings=SET)
    rows = [r for r in _rows(root / "reduced" / "orbits.csv") if r["source"] == "sweep"]
    force = [r for r in rows if r["quantity"] == "force"]
    assert force and {r["run_id"] for r in force} == {"orb-xz + orb-yz"}
    assert {r["phase_ref"] for r in force} == {"tacho"}
    sp = np.array([float(r["speed_rpm"]) for r in force])
    law = C_FORCE[1.0][0] * (2 * np.pi * sp / 60.0) ** 2
    # the COT 1× within 0.1 % a block, the interpolation between blocks ~40 rpm apart of a
    # smooth Ω² law: (Δ/Ω)²/8 < 1e-4 — plus the noise on a block's amplitude,
    # σ_n = σ √(4/512) (test_sweep_harmonics_carry_noise_and_snr): 2e-3 + 4 σ_n
    sig = NOISE * math.sqrt(4.0 / 512)
    for key, frac in (("semi_major", 1.0), ("semi_minor", 0.6)):
        got = np.array([float(r[key]) for r in force])
        assert np.all(np.abs(got - frac * law) <= 2e-3 * frac * law + 4 * sig), key
    assert np.max(np.abs([float(r["orientation_deg"]) for r in force])) < 1.0
    assert {r["direction"] for r in force} == {"forward"}
    moment = [r for r in rows if r["quantity"] == "moment"]
    sp = np.array([float(r["speed_rpm"]) for r in moment])
    law = C_MOMENT[1.0][0] * (2 * np.pi * sp / 60.0) ** 2
    for key, frac in (("semi_major", 1.0), ("semi_minor", 0.6)):
        got = np.array([float(r[key]) for r in moment])
        assert np.all(np.abs(got - frac * law) <= 2e-3 * frac * law + 0.4 * sig), key
