"""Per-run reduction: loads round trips (Eq. 28, Kistler), harmonics, streaming == in-memory."""

from __future__ import annotations

import numpy as np
import pytest

from mvtest.errors import ReduceError
from mvtest.io.store import Store
from mvtest.reduce.loads import make_recipe, run_loads
from mvtest.reduce.per_run import reduce_run
from mvtest.reduce.settings import ReduceSettings, parse_band, parse_orders
from test_reduce_support import FS, RIG, kistler_run, make_store, seismic_run


def _known_loads(n, seed=3):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FS
    F = 0.7 * np.cos(2 * np.pi * 13.1 * t + 0.2) + 0.01 * rng.normal(size=n)
    M = 0.03 * np.sin(2 * np.pi * 13.1 * t) + 0.001 * rng.normal(size=n)
    return F, M


# --- loads on Run objects ---------------------------------------------------------------------
@pytest.mark.parametrize("plane", ["yz", "xz"])
def test_eq28_round_trips_known_loads_through_forward_kinematics(plane):
    # forward Eq. 27 (rigid body) then Eq. 28 back: exact algebra, so only rounding remains
    run = seismic_run("r", plane=plane, duration_s=2.0, noise=0.01)
    F = run_loads(run, RIG, "system").values  # Eq. 28 as published: the data's own rig model
    s = RIG["seismic"]
    # rebuild the loads that made the run from its own accelerations' definition
    from mvtest.dsp.loads import seismic_accelerations

    Fq, Mq = ("Fy", "Mx") if plane == "yz" else ("Fx", "My")
    m_rig = F[Mq] if plane == "yz" else -F[Mq]
    a = seismic_accelerations(
        F[Fq], m_rig, s["Ms_kg"], s["Isxx_kg_m2"], s["d1_m"], s["d2_m"], s["d3_m"]
    )
    for i, name in enumerate(("a1", "a2", "a3", "a4")):
        np.testing.assert_allclose(a[i], run.channel(name), rtol=1e-10, atol=1e-14)


def test_eq28_recovers_the_loads_that_made_the_accelerations():
    n = 4096
    F, M = _known_loads(n)
    s = RIG["seismic"]
    from mvtest.dsp.loads import seismic_accelerations
    from mvtest.io.run import ChannelInfo, Run, RunMeta

    a = seismic_accelerations(F, -M, s["Ms_kg"], s["Isxx_kg_m2"], s["d1_m"], s["d2_m"], s["d3_m"])
    chans = tuple(ChannelInfo(f"a{i}", "acceleration", "m/s^2") for i in range(1, 5))
    run = Run(RunMeta("xz-run", "spin", "seismic", 786.0, "xz"), np.vstack(a), FS, chans)
    out = run_loads(run, RIG, "system")  # the accelerations were made with the system inertia
    # tolerance: pure linear algebra in float64, errors ~1e-15 relative
    np.testing.assert_allclose(out.values["Fx"], F, rtol=0, atol=1e-12)
    np.testing.assert_allclose(out.values["My"], M, rtol=0, atol=1e-12)  # xz: My = −(Eq. 28 M)
    assert out.method == "eq28-system"
    assert out.moment_consistency == pytest.approx(0.0, abs=1e-9)  # rigid body: a3/a4 agree


def test_body_inertia_variant_is_recorded_and_differs_by_the_mass_ratio():
    run = seismic_run("r", duration_s=2.0)
    sys_ = run_loads(run, RIG, "system")
    body = run_loads(run, RIG, "body")
    assert body.method == "eq28-body"
    # data made with the system inertia: the body variant reads lower by about Mb/Ms (NOTES 15)
    ratio = np.std(body.values["Fy"]) / np.std(sys_.values["Fy"])
    s = RIG["seismic"]
    assert ratio == pytest.approx(s["body_mass_kg"] / s["Ms_kg"], rel=0.02)  # lever-arm shift


def test_kistler_round_trips_six_known_loads():
    n = 2048
    rng = np.random.default_rng(5)
    loads = {q: rng.normal(size=n) for q in ("Fx", "Fy", "Fz", "Mx", "My", "Mz")}
    run = kistler_run("k", loads)
    out = run_loads(run, RIG)
    assert out.method == "kistler-eq20"
    for q, v in loads.items():
        np.testing.assert_allclose(out.values[q], v, rtol=0, atol=1e-12)  # exact algebra


def test_missing_channel_and_rig_key_errors_name_the_run():
    run = seismic_run("yz-3400", duration_s=1.0)
    with pytest.raises(ReduceError, match=r"run yz-3400: seismic run lacks channel\(s\) a2 "):
        make_recipe("yz-3400", "seismic", "yz", ["a1", "a3", "a4"], RIG)
    with pytest.raises(ReduceError, match="run yz-3400: the store's rig.seismic has no d2_m"):
        rig = {"seismic": {k: v for k, v in RIG["seismic"].items() if k != "d2_m"}}
        run_loads(run, rig)
    with pytest.raises(ReduceError, match="rig.seismic has no body_mass_kg"):
        rig = {"seismic": {k: v for k, v in RIG["seismic"].items() if not k.startswith("body")}}
        run_loads(run, rig, "body")
    with pytest.raises(ReduceError, match="needs plane xz or yz"):
        make_recipe("r", "seismic", "", ["a1", "a2", "a3", "a4"], RIG)
    with pytest.raises(ReduceError, match="unknown measurement system 'laser'"):
        make_recipe("r", "laser", "yz", [], RIG)
    with pytest.raises(ReduceError, match="kistler run lacks channel"):
        make_recipe("r", "kistler", "", ["fx12"], RIG)
    with pytest.raises(ReduceError, match="has no rig.kistler section"):
        make_recipe(
            "r",
            "kistler",
            "",
            list(("fx12", "fx34", "fy14", "fy23", "fz1", "fz2", "fz3", "fz4")),
            {"seismic": RIG["seismic"]},
        )


def test_settings_parsing_errors():
    assert parse_orders("0.5, 1,2") == (0.5, 1.0, 2.0)
    with pytest.raises(ReduceError, match="--orders: 'x' is not a number"):
        parse_orders("1,x")
    with pytest.raises(ReduceError, match="orders must be > 0"):
        parse_orders("0")
    assert parse_band("hf:100:700") == ("hf", 100.0, 700.0)
    with pytest.raises(ReduceError, match="is not name:lo:hi"):
        parse_band("hf:100")
    with pytest.raises(ReduceError, match="needs 0 <= lo < hi"):
        parse_band("hf:700:100")
    with pytest.raises(ReduceError, match="inertia must be one of auto, system, body"):
        ReduceSettings(inertia="wheel")
    with pytest.raises(ReduceError, match="band name 'all' is reserved"):
        ReduceSettings(bands=(("all", 0.0, 10.0),))
    with pytest.raises(ReduceError, match="band names must be unique"):
        ReduceSettings(bands=(("a", 0.0, 10.0), ("a", 1.0, 2.0)))
    with pytest.raises(ReduceError, match="overlap must be in"):
        ReduceSettings(overlap=1.0)
    with pytest.raises(ReduceError, match="detect_consecutive must be >= 1"):
        ReduceSettings(detect_consecutive=0)
    with pytest.raises(ReduceError, match="detect_method must be one of omega2-fit, per-step"):
        ReduceSettings(detect_method="best")
    with pytest.raises(ReduceError, match="campbell_match_rel must be > 0"):
        ReduceSettings(campbell_match_rel=0.0)
    with pytest.raises(ReduceError, match="--band: 'a:x:1' has a non-numeric limit"):
        parse_band("a:x:1")
    with pytest.raises(ReduceError, match="--orders: no orders given"):
        parse_orders(" , ")
    assert ReduceSettings(orders=(2.0,)).orders == (1.0, 2.0)  # 1× always included
    assert ReduceSettings().run_hash() == ReduceSettings(compare_speed_rpm=1000).run_hash()
    assert ReduceSettings().run_hash() != ReduceSettings(window="flattop").run_hash()


# --- reduce_run on a real store --------------------------------------------------------------
@pytest.fixture(scope="module")
def store(tmp_path_factory):
    root = tmp_path_factory.mktemp("reduce-run") / "store"
    runs = [
        seismic_run("yz-1207", speed_rpm=1200.0, spin_hz=20.13, seed=1),
        seismic_run("xz-1207", plane="xz", speed_rpm=1200.0, spin_hz=20.13, tacho=False, seed=2),
        seismic_run("noise-1", kind="noise", seed=3),
    ]
    make_store(root, runs)
    return Store.open(root)


def test_harmonics_recover_known_lines_with_tacho_phase(store):
    # the run's accelerations were made from known loads with the whole-system rig: Eq. 28 as
    # published gives them back
    res = reduce_run(store, "yz-1207", ReduceSettings(inertia="system"))
    assert res.row["spin_method"] == "tacho"
    # spin from an exact ramp tacho: only rounding of the crossing interpolation
    assert res.row["spin_hz"] == pytest.approx(20.13, rel=1e-9)
    h = {(r["quantity"], r["order"]): r for r in res.harmonics}
    # white noise 1e-3 N over 8 s: amplitude error ~ sqrt(2 N0/T) ≈ 1e-5 N, i.e. 2e-5 relative
    assert h[("Fy", 1.0)]["amplitude"] == pytest.approx(0.5, rel=1e-3)
    assert h[("Fy", 1.0)]["phase_deg"] == pytest.approx(np.rad2deg(0.3), abs=0.05)
    assert h[("Fy", 2.0)]["amplitude"] == pytest.approx(0.05, rel=1e-2)
    assert h[("Mx", 1.0)]["amplitude"] == pytest.approx(0.02, rel=1e-3)
    assert h[("Fy", 1.0)]["snr_db"] > 40 and h[("Fy", 3.0)]["snr_db"] < 10
    assert res.row["load_method"] == "eq28-system"


def test_spectra_parseval_and_rms_columns(store):
    res = reduce_run(store, "noise-1", ReduceSettings())
    run = store.read_run("noise-1")
    F = run_loads(run, RIG).values["Fy"]
    # rms_N is the record's rms about its mean (rounding only); the PSD integral (rms_psd_N):
    # Welch PSD with 50 % overlap Hann estimates the variance within ~3 % for 8 s of white
    # noise in 2 s segments (7 segments, each ±~20 % but averaged)
    assert res.row["rms_N"] == pytest.approx(np.std(F), rel=1e-12)
    assert res.row["rms_psd_N"] == pytest.approx(np.std(F), rel=0.05)
    cum = res.spectra["cumrms_Fy"]
    assert cum[-1] == pytest.approx(res.row["rms_psd_N"], rel=1e-12)  # cumulative ends there
    assert res.harmonics == [] and np.isnan(res.row["spin_hz"])
    bands = {r["band"]: r["rms"] for r in res.band_rms if r["quantity"] == "Fy"}
    # the default bands lf 0-100 and hf 100-512 (clipped at Nyquist) tile the band
    assert np.hypot(bands["lf"], bands["hf"]) == pytest.approx(res.row["rms_psd_N"], rel=1e-9)


@pytest.mark.parametrize("run_id", ["yz-1207", "xz-1207", "noise-1"])
@pytest.mark.parametrize("chunk", [777, 4096])
def test_streaming_equals_in_memory(store, run_id, chunk):
    s = ReduceSettings()
    a = reduce_run(store, run_id, s)
    b = reduce_run(store, run_id, s, chunk_samples=chunk)
    for k, v in a.spectra.items():
        np.testing.assert_allclose(b.spectra[k], v, rtol=1e-9, atol=1e-300)  # same sums, reordered
    np.testing.assert_allclose(b.row["spin_hz"], a.row["spin_hz"], rtol=1e-9)
    assert len(a.harmonics) == len(b.harmonics)
    for ha, hb in zip(a.harmonics, b.harmonics, strict=True):
        assert hb["amplitude"] == pytest.approx(ha["amplitude"], rel=1e-7, abs=1e-12)
        assert hb["phase_deg"] == pytest.approx(ha["phase_deg"], abs=1e-5)
    assert a.row["rms_N"] == pytest.approx(b.row["rms_N"], rel=1e-9)


@pytest.mark.parametrize("plane", ["yz", "xz"])
def test_linear_map_of_the_loads_reproduces_the_recipe(plane):
    # streaming pass 3 fits the channels and combines (issue 9): the map must be the recipe's
    # own loads (Eq. 28 is linear; only rounding differs, 1e-12 of the largest value), be used
    # only where the channels are fewer than the quantities, and refuse a recipe that is not
    # linear (here: one whose loads carry an offset)
    from mvtest.reduce.per_run import _linear_map

    run = seismic_run("r", plane=plane, duration_s=2.0, noise=0.01, tacho=False)
    names = ["a1", "a2", "a3", "a4"]
    recipe = make_recipe("r", "seismic", plane, names, RIG)
    block = np.vstack([run.channel(c) for c in names])
    values, _ = recipe.apply(block)
    mat = _linear_map(recipe, block, values)
    assert mat.shape == (6, 4)
    np.testing.assert_allclose(mat @ block, values, rtol=0, atol=1e-12 * np.abs(values).max())
    np.testing.assert_array_equal(mat[2:], np.eye(4))  # the accelerations pass as they are
    assert _linear_map(recipe, block, values[:4]) is None  # no fewer channels than quantities

    class Offset:
        def apply(self, x):
            v, m = recipe.apply(x)
            return v + 1e-3, m

    assert _linear_map(Offset(), block, Offset().apply(block)[0]) is None


@pytest.mark.parametrize("tacho", [True, False])
def test_long_run_streaming_equals_in_memory_with_the_long_noise_plan(tmp_path, tacho):
    # a run long enough for the non-overlapping noise Welch (issue 9): both paths take the same
    # plan, and the streamed one fits the channels and combines them (the loads' linear map);
    # amplitudes, phases, SNR and noise amplitudes agree to rounding
    from mvtest.dsp.harmonics import noise_welch_plan

    run = seismic_run("long", speed_rpm=1200.0, duration_s=160.0, tacho=tacho, seed=3)
    assert noise_welch_plan(FS, 10.0, run.n_samples)[1] == 0.0
    st = Store.open(make_store(tmp_path / "st", [run]))
    s = ReduceSettings()
    a = reduce_run(st, "long", s)
    b = reduce_run(st, "long", s, chunk_samples=8192)
    assert a.row["spin_method"] == b.row["spin_method"] == ("tacho" if tacho else "spectrum")
    assert len(a.harmonics) == len(b.harmonics) == 36
    for ha, hb in zip(a.harmonics, b.harmonics, strict=True):
        assert hb["amplitude"] == pytest.approx(ha["amplitude"], rel=1e-7, abs=1e-12)
        assert hb["phase_deg"] == pytest.approx(ha["phase_deg"], abs=1e-5)
        assert hb["noise_amplitude"] == pytest.approx(ha["noise_amplitude"], rel=1e-9)
        assert hb["snr_db"] == pytest.approx(ha["snr_db"], abs=1e-6)


def test_more_recipe_and_settings_errors():
    rig = {"seismic": {**RIG["seismic"], "d1_m": float("nan")}}
    with pytest.raises(ReduceError, match=r"run r: rig.seismic.d1_m = nan is not finite"):
        make_recipe("r", "seismic", "yz", ["a1", "a2", "a3", "a4"], rig)
    with pytest.raises(ReduceError, match="run r: the store's campaign has no rig.seismic"):
        make_recipe("r", "seismic", "yz", ["a1", "a2", "a3", "a4"], {})
    with pytest.raises(ReduceError, match="run r: inertia must be auto, system or body, got 'x'"):
        make_recipe("r", "seismic", "yz", ["a1", "a2", "a3", "a4"], RIG, "x")
    with pytest.raises(ReduceError, match="harmonic orders must be > 0"):
        ReduceSettings(orders=(-1.0,))
    with pytest.raises(ReduceError, match="resolution_hz must be > 0"):
        ReduceSettings(resolution_hz=0.0)
    with pytest.raises(ReduceError, match="nperseg must be >= 8"):
        ReduceSettings(nperseg=4)
    with pytest.raises(ReduceError, match="band hf must have 0 <= lo < hi"):
        ReduceSettings(bands=(("hf", 700.0, 100.0),))


def _one_run_store(tmp_path, run):
    make_store(tmp_path / "st", [run])
    return Store.open(tmp_path / "st")


def test_too_short_and_too_fast_runs_name_the_run(tmp_path):
    from mvtest.io.run import ChannelInfo, Run, RunMeta

    chans = tuple(ChannelInfo(f"a{i}", "acceleration", "m/s^2") for i in range(1, 5))
    short = Run(
        RunMeta("tiny", "noise", "seismic", 0.0, "yz"),
        np.zeros((4, 6)),
        FS,
        chans,
        provenance={"source_sha256": "a"},
    )
    st = _one_run_store(tmp_path, short)
    with pytest.raises(ReduceError, match="run tiny: only 6 samples, too short to reduce"):
        reduce_run(st, "tiny", ReduceSettings())
    fast = seismic_run("fast", speed_rpm=0.46 * FS * 60, tacho=False, duration_s=1.0)
    st2 = Store.open(make_store(tmp_path / "st2", [fast]))
    # not fatal: the run keeps its spectra, and says why it has no lines
    res = reduce_run(st2, "fast", ReduceSettings(orders=(1.0,), search_fraction=0.01))
    assert "no harmonics (run fast: spin" in res.row["warnings"]
    assert "too close to Nyquist" in res.row["warnings"] and res.harmonics == []
    from mvtest.reduce.per_run import _line_setup

    with pytest.raises(ReduceError, match="run fast: spin 480 Hz is too close to Nyquist"):
        _line_setup(FS, 1024, 480.0, ReduceSettings(orders=(1.0,)), "fast")


@pytest.mark.parametrize("chunk", [None, 500])
def test_unusable_tacho_falls_back_with_a_warning(tmp_path, chunk):
    run = seismic_run("flat", speed_rpm=1200.0, duration_s=4.0)
    data = np.array(run.data)
    data[4] = 1.0  # constant tacho
    from mvtest.io.run import Run

    run = Run(run.meta, data, run.fs_hz, run.channels, provenance={"source_sha256": "b"})
    st = _one_run_store(tmp_path, run)
    res = reduce_run(st, "flat", ReduceSettings(), chunk_samples=chunk)
    assert res.row["spin_method"] == "spectrum"
    assert "tacho unusable" in res.row["warnings"] and "constant" in res.row["warnings"]
    assert res.row["spin_hz"] == pytest.approx(20.0, rel=1e-4)  # line 50 dB above the noise


@pytest.mark.parametrize("chunk", [None, 500])
def test_run_shorter_than_two_revolutions_uses_the_nominal_speed(tmp_path, chunk):
    run = seismic_run("slow", speed_rpm=10.0, duration_s=8.0)  # 1.3 revolutions
    st = _one_run_store(tmp_path, run)
    res = reduce_run(st, "slow", ReduceSettings(), chunk_samples=chunk)
    assert res.row["spin_method"] == "nominal" and res.row["spin_hz"] == pytest.approx(10 / 60)
    assert "lines taken at the nominal speed" in res.row["warnings"]
    assert "pulse" in res.row["warnings"]  # says why the tacho could not be used
    assert res.harmonics  # lines still fitted (at the nominal frequency)


def _peak_bytes(store, run_id, chunk):
    import tracemalloc

    tracemalloc.start()
    try:
        reduce_run(store, run_id, ReduceSettings(), chunk_samples=chunk)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_chunked_memory_does_not_grow_with_run_length(tmp_path):
    runs = [
        seismic_run(f"long-{k}", speed_rpm=1200.0, duration_s=d, seed=k)
        for k, d in ((1, 64.0), (4, 256.0))
    ]
    st = Store.open(make_store(tmp_path / "st", runs))
    short = _peak_bytes(st, "long-1", 8192)
    long_ = _peak_bytes(st, "long-4", 8192)
    data_long = 5 * 256 * 1024 * 8  # 10 MB of samples in the long run
    # same chunk, 4× the samples: the accumulators are the same size; 25 % allows for the
    # few small per-revolution tacho times (one float per revolution) and allocator noise
    assert long_ < 1.25 * short
    assert long_ < 0.5 * data_long
    assert _peak_bytes(st, "long-4", None) > data_long  # the in-memory path does hold it all


# --- issue 8 item 4: a1/a2 are enough; a3/a4 only feed the Eq. 27 cross-check ----------------
def _without_axial(run):
    from mvtest.io.run import Run

    keep = [i for i, c in enumerate(run.channels) if c.name not in ("a3", "a4")]
    chans = tuple(run.channels[i] for i in keep)
    return Run(run.meta, run.data[keep], run.fs_hz, chans, provenance=dict(run.provenance))


def test_a1_a2_alone_give_the_eq28_loads_and_an_unavailable_consistency(tmp_path):
    full = seismic_run("r", duration_s=2.0, tacho=False)
    bare = _without_axial(full)
    assert bare.channel_names == ("a1", "a2")
    a, b = run_loads(full, RIG, "system"), run_loads(bare, RIG, "system")
    # same Eq. 28 inputs: identical loads (bit for bit: the same float operations)
    np.testing.assert_array_equal(b.values["Fy"], a.values["Fy"])
    np.testing.assert_array_equal(b.values["Mx"], a.values["Mx"])
    assert "a3" not in b.values and a.moment_consistency == pytest.approx(0.0, abs=1e-9)
    assert np.isnan(b.moment_consistency)
    assert b.moment_consistency_note == (
        "unavailable: no a3 or a4 channel (the Eq. 27 cross-check needs both axial accelerometers)"
    )
    assert a.moment_consistency_note == ""
    # one axial sensor is not enough either; a rig without d3_m likewise (old stores)
    assert (
        "no a4 channel"
        in make_recipe("r", "seismic", "yz", ["a1", "a2", "a3"], RIG).consistency_note
    )
    no_d3 = {"seismic": {k: v for k, v in RIG["seismic"].items() if k != "d3_m"}}
    rec = make_recipe("r", "seismic", "yz", ["a1", "a2", "a3", "a4"], no_d3)
    assert rec.channels == ("a1", "a2") and "has no d3_m" in rec.consistency_note
    # through the store: the run reduces, runs.csv gets an empty figure and the note
    root = make_store(tmp_path / "s", [bare])
    with Store.open(root) as st:
        res = reduce_run(st, "r", ReduceSettings(inertia="system"))
    assert np.isnan(res.row["moment_consistency"])
    assert res.row["moment_consistency_note"].startswith("unavailable: no a3 or a4")
    assert {r["quantity"] for r in res.band_rms} == {"Fy", "Mx", "a1", "a2"}
    assert res.row["rms_N"] == pytest.approx(np.std(a.values["Fy"]), rel=0.05)


def test_inertia_auto_is_body_when_the_rig_gives_the_body_else_system():
    from mvtest.io.systems import inertia_note, resolve_inertia

    run = seismic_run("r", duration_s=2.0)
    no_body = {"seismic": {k: v for k, v in RIG["seismic"].items() if not k.startswith("body")}}
    assert resolve_inertia("auto", RIG) == "body" and resolve_inertia("auto", no_body) == "system"
    assert resolve_inertia("system", RIG) == "system"
    assert ReduceSettings().inertia == "auto"
    auto, body = run_loads(run, RIG), run_loads(run, RIG, "body")
    assert auto.method == "eq28-body"
    np.testing.assert_array_equal(auto.values["Fy"], body.values["Fy"])  # same recipe
    assert run_loads(run, no_body).method == "eq28-system"
    assert "default: the manifest gives the seismic body" in inertia_note("auto", RIG)
    assert "default because the manifest gives no seismic body" in inertia_note("auto", no_body)
    assert "--inertia" in inertia_note("system", RIG)
    assert inertia_note("auto", {"kistler": RIG["kistler"]}) == ""  # no seismic rig: nothing
    # a body variant asked for explicitly without the body keys is still an error
    with pytest.raises(ReduceError, match="run r: the store's rig.seismic has no body_mass_kg"):
        run_loads(run, no_body, "body")


def test_line_setup_widens_the_noise_band_to_the_first_that_leaves_ten_bins():
    # the contract, checked from its definition: the band is the first of spin/2 × 1.5^k whose
    # noise Welch leaves every line ≥ 10 bins outside the excluded main lobes and DC (or one
    # above fs/4), with that band's own plan; the one before it fails (where it was widened)
    from mvtest.dsp import harmonics as dsp_harm
    from mvtest.reduce.per_run import _line_setup

    def free_min(fs, n, spin, band, orders):
        nn, _ = dsp_harm.noise_welch_plan(fs, band, n)
        df = fs / nn
        f = np.arange(nn // 2 + 1) * df
        lines = np.array(orders) * spin
        lobe = np.abs(f[:, None] - lines[None, :]) <= dsp_harm.NOISE_EXCLUDE_BINS * df
        excluded = (f < 2.0 * df) | np.any(lobe, axis=1)
        return min(int(np.count_nonzero((np.abs(f - g) <= band / 2) & ~excluded)) for g in lines)

    s = ReduceSettings()
    widened = 0
    for fs, n, spin in [
        (1024.0, 2048, 2.0),
        (1024.0, 2048, 5.0),
        (1024.0, 4096, 3.3),
        (1024.0, 1024, 8.0),
        (1024.0, 8192, 20.0),
        (1024.0, 4096, 60.0),
    ]:
        orders, band, nn, _ = _line_setup(fs, n, spin, s, "r")
        bands = [spin / 2.0]
        while bands[-1] < band:
            bands.append(bands[-1] * 1.5)
        k = bands.index(band)  # exactly one of the sequence
        assert nn == dsp_harm.noise_welch_plan(fs, band, n)[0]
        assert free_min(fs, n, spin, band, orders) >= 10 or band > fs / 4
        if k:
            widened += 1
            assert free_min(fs, n, spin, bands[k - 1], orders) < 10
    assert 0 < widened < 6  # both cases met: widened, and not
