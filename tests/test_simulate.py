"""The rig simulator: determinism, file formats, physics of the signals, errors, CLI.

Each test simulates only the few runs it needs (``simulate_campaign(..., only=[...])``), so the
whole file stays fast; the full small preset is checked against sample_data/ in
tests/test_simulate_golden.py.
"""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from mvtest.errors import ConfigError
from mvtest.model import imbalance_response, load_wheel_config
from mvtest.simulate import campaign_plan, load_rig_config, rig_config_from_dict, simulate_campaign
from mvtest.simulate import physics as ph
from mvtest.units import STANDARD_GRAVITY

ROOT = Path(__file__).resolve().parents[1]
RIG = ROOT / "configs" / "rig-paper.toml"
FS = 1024.0


@pytest.fixture(scope="module")
def rig():
    return load_rig_config(RIG)


def _sim(tmp_path: Path, name: str, ids: list[str], seed: int = 1, preset: str = "small"):
    out = tmp_path / name
    simulate_campaign(out, seed=seed, preset=preset, rig_config=RIG, only=ids)
    return out, json.loads((out / "truth.json").read_text())


def _ls_amplitude(x: np.ndarray, fs: float, f0: float, psi0: float) -> complex:
    """Least-squares A of x ≈ Re(A e^{i(psi0 + 2π f0 t)}) + c (an independent little fit)."""
    t = np.arange(x.size) / fs
    ph_ = psi0 + 2 * np.pi * f0 * t
    A = np.column_stack([np.cos(ph_), -np.sin(ph_), np.ones_like(t)])
    co, *_ = np.linalg.lstsq(A, x, rcond=None)
    return complex(co[0], co[1])


def _tdms_channels(path: Path) -> dict[str, np.ndarray]:
    from nptdms import TdmsFile

    f = TdmsFile.read(str(path))
    return {ch.name: ch[:].astype(float) for g in f.groups() for ch in g.channels()}


def _accel_si(volts: np.ndarray, sens_mV_per_g: float, sign: int) -> np.ndarray:
    return sign * volts / (sens_mV_per_g * 1e-3) * STANDARD_GRAVITY


# ---- determinism ---------------------------------------------------------------------------

ONE_OF_EACH_FORMAT = [
    "flex-yz-500-r1",
    "rigid-xz-1000-r1",
    "mdf-yz-140-r1",
    "noise-rigid-yz-r1",
    "standstill-flexible-yz-r1",
    "kistler-1000-r1",
    "kistler-standstill-r1",
]


def _tree(folder: Path) -> dict[str, bytes]:
    return {
        p.relative_to(folder).as_posix(): p.read_bytes()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def test_same_seed_gives_identical_bytes_and_another_seed_does_not(tmp_path):
    a, _ = _sim(tmp_path, "a", ONE_OF_EACH_FORMAT, seed=7)
    b, _ = _sim(tmp_path, "b", ONE_OF_EACH_FORMAT, seed=7)
    c, _ = _sim(tmp_path, "c", ONE_OF_EACH_FORMAT, seed=8)
    ta, tb, tc = _tree(a), _tree(b), _tree(c)
    assert set(ta) == set(tb) and len(ta) == len(ONE_OF_EACH_FORMAT) + 3  # + toml, csv, json
    assert ta == tb
    raw = [k for k in ta if k.startswith("raw/")]
    assert all(ta[k] != tc[k] for k in raw), "another seed must change every raw file"


def test_a_run_is_the_same_alone_or_with_others(tmp_path):
    # per-run generators: simulating a subset reproduces exactly those runs of the campaign
    alone, _ = _sim(tmp_path, "alone", ["flex-yz-500-r1"])
    many, _ = _sim(tmp_path, "many", ONE_OF_EACH_FORMAT)
    f = "raw/flex-yz-500rpm-r1.tdms"
    assert (alone / f).read_bytes() == (many / f).read_bytes()


def test_regenerating_into_a_previous_simulation_replaces_it(tmp_path):
    out, _ = _sim(tmp_path, "x", ["flex-yz-500-r1", "kistler-500-r1"])
    simulate_campaign(out, seed=1, rig_config=RIG, only=["kistler-500-r1"])
    assert sorted(p.name for p in (out / "raw").iterdir()) == ["kistler-500-r1.tdms"]


# ---- coverage of the small preset ----------------------------------------------------------


def test_small_preset_covers_every_run_kind_format_and_manifest_form(rig):
    plans = campaign_plan(
        "small", mdf_mass_kg=2e-4, mdf_radius_m=0.0186, accel_mass_kg=1e-3, accel_radius_m=0.08
    )
    combos = {(p.kind, p.system) for p in plans}
    assert combos == {
        (k, s) for k in ("spin", "noise", "standstill") for s in ("seismic", "kistler")
    } | {("sweep", "seismic")}
    # one coast-down per plane, the flexible wheel on the seismic mass, last in the night
    sweeps = [p for p in plans if p.kind == "sweep"]
    assert sorted(p.plane for p in sweeps) == ["xz", "yz"]
    assert all(
        p.speed_start_rpm > p.speed_end_rpm and p.configuration == "flexible" for p in sweeps
    )
    assert [p.index for p in plans[-2:]] == [p.index for p in sweeps]
    assert {p.configuration for p in plans if p.system == "seismic"} == {
        "flexible",
        "rigid",
        "rigid-mdf",
        "rigid-accel",
    }
    assert {(p.configuration, p.plane) for p in plans if p.kind == "spin"} >= {
        ("flexible", "yz"),
        ("flexible", "xz"),
        ("rigid", "yz"),
        ("rigid", "xz"),
    }
    assert {p.fmt for p in plans} == {"tdms", "uff", "mat", "csv", "csv-notime"}
    assert {p.form for p in plans} == {"block", "table", "pattern"}
    mdf = sorted(p.speed_rpm for p in plans if p.configuration == "rigid-mdf")
    assert mdf[0] == 0 and np.allclose(np.diff(mdf), 10.0)  # 10 rpm steps from 0 rpm
    acc = sorted(p.speed_rpm for p in plans if p.configuration == "rigid-accel")
    assert acc[-1] == 2000 and np.allclose(np.diff(acc), 100.0)
    full = campaign_plan(
        "full", mdf_mass_kg=2e-4, mdf_radius_m=0.0186, accel_mass_kg=1e-3, accel_radius_m=0.08
    )
    ladder = [
        p
        for p in full
        if p.configuration in ("flexible", "rigid") and p.kind == "spin" and p.system == "seismic"
    ]
    assert len(ladder) == 280 and max(p.speed_rpm for p in ladder) == 7000
    assert len({p.run_id for p in full}) == len(full)
    # the committed sample stays small; its runs are about 41-164 kB each (see the golden test)
    assert len(plans) < 130


# ---- the files open with their own libraries ------------------------------------------------


def test_files_open_with_their_format_libraries(tmp_path, rig):
    import pandas as pd
    import pyuff
    import scipy.io

    out, truth = _sim(tmp_path, "fmt", ONE_OF_EACH_FORMAT)
    n_spin, n_long = int(2 * FS), int(4 * FS)
    # TDMS: waveform properties and units
    from nptdms import TdmsFile

    f = TdmsFile.read(str(out / "raw/flex-yz-500rpm-r1.tdms"))
    chans = f["seismic"].channels()
    assert [c.name for c in chans] == ["a1", "a2", "a3", "a4", "tacho"]
    for c in chans:
        assert c.properties["wf_increment"] == pytest.approx(1 / FS, rel=1e-15)
        assert c.properties["unit_string"] == "V"
        assert len(c) == n_spin and c[:].dtype == np.float32
    k = TdmsFile.read(str(out / "raw/kistler-1000-r1.tdms"))
    assert [c.name for c in k["kistler"].channels()] == [
        "Fx12",
        "Fx34",
        "Fy14",
        "Fy23",
        "Fz1",
        "Fz2",
        "Fz3",
        "Fz4",
    ]
    assert k["kistler"]["Fz1"].properties["unit_string"] == "pC"
    # UFF58 (binary): one dataset per channel, named in id1, time responses at fs
    sets = pyuff.UFF(str(out / "raw/rigid-xz-1000-r1.uff")).read_sets()
    assert [s["id1"] for s in sets] == ["a1", "a2", "a3", "a4", "tacho"]
    assert all(s["func_type"] == 1 and s["binary"] == 1 and len(s["data"]) == n_spin for s in sets)
    assert 1 / sets[0]["abscissa_inc"] == pytest.approx(FS, rel=1e-5)  # pyuff's %13.5e field
    # MATLAB: float32 columns plus fs_hz, and our fixed header (no creation time)
    m = scipy.io.loadmat(str(out / "raw/mdf-yz-140-r1.mat"))
    assert float(m["fs_hz"].squeeze()) == FS
    assert m["a1"].shape == (n_long, 1) and m["a1"].dtype == np.float32
    assert (out / "raw/mdf-yz-140-r1.mat").read_bytes()[:19] == b"MATLAB 5.0 MAT-file"
    # CSV with a time column, and without one (rate in the manifest)
    df = pd.read_csv(out / "raw/noise-rigid-yz-r1.csv", comment="#")
    assert list(df.columns) == ["time_s", "a1", "a2", "a3", "a4"]
    assert np.allclose(np.diff(df["time_s"]), 1 / FS, rtol=0, atol=1e-12)
    df2 = pd.read_csv(out / "raw/standstill-flexible-yz-r1.csv", comment="#")
    assert list(df2.columns) == ["a1", "a2", "a3", "a4"] and len(df2) == n_long
    # manifest (TOML) and run table
    man = tomllib.loads((out / "campaign.toml").read_text())
    assert {r["id"] for r in man["runs"]} == {
        "noise-rigid-yz-r1",
        "standstill-flexible-yz-r1",
        "kistler-1000-r1",
        "kistler-standstill-r1",
    }
    assert next(r for r in man["runs"] if r["id"] == "standstill-flexible-yz-r1")["fs_hz"] == FS
    table = pd.read_csv(out / "runs.csv")
    assert set(table["id"]) == {"rigid-xz-1000-r1", "mdf-yz-140-r1"}
    assert man["run_patterns"][0]["glob"] == "raw/flex-{plane}-{speed_rpm}rpm-r{repeat}.tdms"
    assert set(truth["runs"]) == set(ONE_OF_EACH_FORMAT)


def test_manifest_rig_section_follows_the_stated_geometry(tmp_path, rig):
    # e = Mw(l+d)/(Mw+Mc), Isxx = Icxx + Mc e² + Ir + Mw(l+d−e)², d2 = l − e: recomputed here
    out, _ = _sim(tmp_path, "geo", ["noise-rigid-yz-r1"])
    man = tomllib.loads((out / "campaign.toml").read_text())["rig"]["seismic"]
    p = load_wheel_config(rig.flexible_wheel)
    s = p.seismic
    e = p.Mw * (s.l + p.d) / (p.Mw + s.Mc)
    assert man["Ms_kg"] == pytest.approx(p.Mw + s.Mc, rel=1e-11)
    assert man["Isxx_kg_m2"] == pytest.approx(
        s.Icxx + s.Mc * e**2 + p.Ir + p.Mw * (s.l + p.d - e) ** 2, rel=1e-11
    )
    assert man["d2_m"] == pytest.approx(s.l - e, rel=1e-11)
    assert man["body_cm_below_system_cm_m"] == pytest.approx(e, rel=1e-11)
    assert man["d1_m"] == rig.d1_m and man["d3_m"] == rig.d3_m
    assert man["body_mass_kg"] == s.Mc and man["body_Ixx_kg_m2"] == s.Icxx


# ---- the signals carry the model's amplitudes ----------------------------------------------


@pytest.mark.parametrize("plane", ["yz", "xz"])
def test_1x_in_a_simulated_run_has_the_models_amplitude(tmp_path, rig, plane):
    rid = f"flex-{plane}-2000-r1"
    out, truth = _sim(tmp_path, plane, [rid])
    tr = truth["runs"][rid]
    raw = _tdms_channels(out / f"raw/flex-{plane}-2000rpm-r1.tdms")
    acc = {
        k: _accel_si(raw[k], rig.accelerometers[k].sensitivity_mV_per_g, rig.accelerometers[k].sign)
        for k in ("a1", "a2", "a3", "a4")
    }
    fit = {
        k: _ls_amplitude(v, FS, tr["spin_hz"], tr["spin_angle_at_t0_rad"]) for k, v in acc.items()
    }
    # independent prediction: the model's seismic-body DOF and rigid-body kinematics by hand
    p = load_wheel_config(rig.flexible_wheel)
    s = p.seismic
    resp = imbalance_response(p, [tr["spin_rpm"]], system="coupled")
    W2 = (2 * np.pi * tr["spin_hz"]) ** 2
    xc, yc, zc, th, phi = (-W2 * resp.dof[0, k] for k in range(5, 10))
    e = p.Mw * (s.l + p.d) / (p.Mw + s.Mc)
    z1, z2, d3 = e - rig.d1_m, s.l, rig.d3_m
    if plane == "yz":
        want = {"a1": yc - z1 * th, "a2": yc - z2 * th, "a3": zc + d3 * th, "a4": zc - d3 * th}
    else:
        want = {"a1": xc + z1 * phi, "a2": xc + z2 * phi, "a3": zc - d3 * phi, "a4": zc + d3 * phi}
    for k in want:
        # 1 %: broadband and sensor noise near the line are ~1e-3 of this 1x line over 2 s
        assert abs(fit[k] - want[k]) <= 0.01 * abs(want[k]), k
    # Eq. 28 with the seismic body's inertia turns them into the model's interface load
    Mb = s.Mc
    d1b, d2b = rig.d1_m - e, s.l
    F = Mb * (d2b * fit["a1"] + d1b * fit["a2"]) / (d1b + d2b)
    F_model = resp.interface_force[0, 1 if plane == "yz" else 0]
    assert abs(F - F_model) <= 0.01 * abs(F_model)
    # (the interface moment is a near-cancellation of a1 and a2 terms, ~1e-3 of each, so it
    # is checked noise-free in test_truth_eq28_body_variant_equals_the_interface_load)


def test_truth_eq28_body_variant_equals_the_interface_load(tmp_path):
    # kinematics consistency: the body obeys Mc ÿ = F, Ic θ̈ = M − l F exactly (no noise here)
    ids = ["flex-yz-3000-r1", "flex-xz-3000-r1", "rigid-yz-7000-r1"]
    _, truth = _sim(tmp_path, "eq28", ids)
    for rid in ids:
        plane = truth["runs"][rid]["plane"]
        for h in truth["runs"][rid]["harmonics"]:
            L = {k: complex(*v) for k, v in h["loads"].items()}
            F = complex(*h["eq28"]["body"]["F"])
            M = complex(*h["eq28"]["body"]["M"])
            Fw, Mw = (L["Fy"], L["Mx"]) if plane == "yz" else (L["Fx"], -L["My"])
            # 1e-9: truth.json keeps 12 significant digits
            assert abs(F - Fw) <= 1e-9 * abs(Fw) and abs(M - Mw) <= 1e-9 * abs(Mw)


def test_kistler_run_carries_the_grounded_models_1x(tmp_path, rig):
    rid = "kistler-2000-r1"
    out, truth = _sim(tmp_path, "k", [rid])
    tr = truth["runs"][rid]
    raw = _tdms_channels(out / "raw/kistler-2000-r1.tdms")
    kis = rig.kistler
    N = {
        k: v / (kis.sensitivity_z_pC_per_N if k.startswith("Fz") else kis.sensitivity_xy_pC_per_N)
        for k, v in raw.items()
    }
    Fx = N["Fx12"] + N["Fx34"]  # Eq. 20, Kistler's frame (z down) ...
    Fy = -(N["Fy14"] + N["Fy23"])  # ... turned into the wheel frame: y = −y_K
    p = load_wheel_config(rig.flexible_wheel)
    resp = imbalance_response(p, [tr["spin_rpm"]], system="grounded")
    for sig, want in ((Fx, resp.interface_force[0, 0]), (Fy, resp.interface_force[0, 1])):
        got = _ls_amplitude(sig, FS, tr["spin_hz"], tr["spin_angle_at_t0_rad"])
        assert abs(got - want) <= 0.01 * abs(want)  # 1 %: as for the seismic runs


def test_kistler_channels_give_the_loads_back_through_the_table_equations():
    rng = np.random.default_rng(0)
    loads = rng.standard_normal((50, 6))  # wheel frame, moments about the top surface
    a, b, az0 = 0.12, 0.09, -0.05  # az0 as Kistler prints it
    fx12, fx34, fy14, fy23, fz1, fz2, fz3, fz4 = ph.kistler_channels(loads, a, b, az0).T
    # Kistler's published equations, in Kistler's frame (z down)
    Fx, Fy, Fz = fx12 + fx34, fy14 + fy23, fz1 + fz2 + fz3 + fz4  # Eq. 20
    Mx = b * (fz1 + fz2 - fz3 - fz4)
    My = a * (-fz1 + fz2 + fz3 - fz4)
    Mz = b * (-fx12 + fx34) + a * (fy14 - fy23)
    Mxp, Myp = Mx + Fy * az0, My - Fx * az0  # about the top surface
    back = np.column_stack([Fx, -Fy, -Fz, Mxp, -Myp, -Mz])  # to the wheel frame (z up)
    np.testing.assert_allclose(back, loads, rtol=0, atol=1e-13)  # exact up to rounding


def test_tacho_rises_at_spin_angle_zero(tmp_path):
    rid = "flex-yz-1500-r1"
    out, truth = _sim(tmp_path, "tacho", [rid])
    tr = truth["runs"][rid]
    v = _tdms_channels(out / "raw/flex-yz-1500rpm-r1.tdms")["tacho"]
    k = np.nonzero((v[:-1] < 2.5) & (v[1:] >= 2.5))[0]
    edges = (k + (2.5 - v[k]) / (v[k + 1] - v[k])) / FS  # linear interpolation on the ramp
    T = 1 / tr["spin_hz"]
    expect = tr["first_tacho_edge_s"] + T * np.arange(edges.size)
    assert edges.size == int((2.0 - tr["first_tacho_edge_s"]) / T) + 1
    # 20 µs: the 2 mV tacho noise on a 5 V ramp of 2 samples moves the crossing by ~1 µs
    np.testing.assert_allclose(edges, expect, rtol=0, atol=2e-5)


def test_spin_is_a_little_off_nominal_but_within_the_configured_bound(tmp_path, rig):
    ids = [f"flex-yz-{s}-r1" for s in range(500, 7001, 500)]
    _, truth = _sim(tmp_path, "spin", ids)
    err = np.array([truth["runs"][r]["spin_rpm"] / truth["runs"][r]["speed_rpm"] - 1 for r in ids])
    assert np.all(np.abs(err) <= rig.speed_error_max + 1e-12)
    assert np.all(err != 0.0) and np.std(err) > 0.2 * rig.speed_error_sd


def test_noise_synthesis_has_the_requested_psd():
    from scipy.signal import welch

    rng = np.random.default_rng(3)
    n, fs = 1 << 16, 1024.0
    f = np.fft.rfftfreq(n, 1 / fs)
    asd = ph.accel_asd(f, 1e-5, 6.5, 0.5)
    x = np.fft.irfft(ph._colored(rng, asd, n, fs, 1), n)[0]
    fw, P = welch(x, fs, nperseg=1024)
    band = (fw > 50) & (fw < 450)
    want = ph.accel_asd(fw[band], 1e-5, 6.5, 0.5) ** 2
    # 3 %: 127 Welch averages x ~ 200 bins; the mean ratio's scatter is ~0.3 %
    assert np.mean(P[band] / want) == pytest.approx(1.0, rel=0.03)


def test_xz_and_yz_critical_speeds_differ_as_the_cables_make_them(tmp_path, rig):
    p = load_wheel_config(rig.flexible_wheel)
    ids = [f"flex-{pl}-{s}-r1" for pl in ("yz", "xz") for s in range(3300, 3801, 100)]
    out, truth = _sim(tmp_path, "crit", ids, preset="full")
    crit = truth["models"]["seismic"]["flexible"]["critical_speed_rpm"]
    # the truth is the peak of the model's 1x interface force: a dense 1 rpm scan agrees
    # within 1 rpm (the truth refines a 10 rpm grid with a parabola)
    speeds = np.arange(3300.0, 3800.0, 1.0)
    force = np.abs(imbalance_response(p, speeds, system="coupled").interface_force)
    assert crit["xz"] == pytest.approx(speeds[np.argmax(force[:, 0])], abs=1.0)
    assert crit["yz"] == pytest.approx(speeds[np.argmax(force[:, 1])], abs=1.0)
    # x is stiffer: scaling one plane's k by s at a fixed damping ratio would move its critical
    # speed by √s exactly if the planes were independent single-DOF oscillators; the planes'
    # damping ratios differ (cables config), and the peak of an imbalance-driven transmitted
    # force F/(m e ωn²) = r² √(1+(2ζr)²) / √((1−r²)²+(2ζr)²) sits at r_pk(ζ), so the split is
    # √s r_pk(ζx)/r_pk(ζy) − 1. The mixed mode is not one DOF and the gyroscopic coupling
    # between the planes moves the split by ~4 % here, hence 5 %
    from scipy.optimize import minimize_scalar

    def r_peak(zeta: float) -> float:
        def neg(r: float) -> float:
            return -(r**2) * math.hypot(1.0, 2 * zeta * r) / math.hypot(1 - r**2, 2 * zeta * r)

        return minimize_scalar(neg, bounds=(0.5, 2.0), method="bounded", options={"xatol": 1e-9}).x

    def zeta(c: float, k: float) -> float:
        return c / (2.0 * math.sqrt(k * p.Mw))

    split = crit["xz"] / crit["yz"] - 1.0
    want = math.sqrt(p.kt_x / p.kt_y) * r_peak(zeta(p.ct_x, p.kt_x)) / r_peak(zeta(p.ct_y, p.kt_y))
    assert split == pytest.approx(want - 1.0, rel=0.05)
    # and the data show it: the 1x interface force (Eq. 28, body inertia) peaks one step apart
    peaks = {}
    s = p.seismic
    e = p.Mw * (s.l + p.d) / (p.Mw + s.Mc)
    d1b, d2b = rig.d1_m - e, s.l
    for pl in ("yz", "xz"):
        amps = []
        for sp in range(3300, 3801, 100):
            rid = f"flex-{pl}-{sp}-r1"
            tr = truth["runs"][rid]
            raw = _tdms_channels(out / f"raw/flex-{pl}-{sp}rpm-r1.tdms")
            a1 = _accel_si(raw["a1"], rig.accelerometers["a1"].sensitivity_mV_per_g, 1)
            a2 = _accel_si(raw["a2"], rig.accelerometers["a2"].sensitivity_mV_per_g, -1)
            F = s.Mc * (d2b * a1 + d1b * a2) / (d1b + d2b)
            amps.append(abs(_ls_amplitude(F, FS, tr["spin_hz"], tr["spin_angle_at_t0_rad"])))
        peaks[pl] = 3300 + 100 * int(np.argmax(amps))
    # the ladder point nearest the model's critical speed, one step apart between the planes
    assert peaks == {pl: 100 * round(crit[pl] / 100) for pl in ("yz", "xz")}
    assert peaks["xz"] - peaks["yz"] == 100


def test_standstill_run_shows_the_axial_mode(tmp_path):
    from scipy.signal import welch

    rid = "standstill-flexible-yz-r1"
    out, truth = _sim(tmp_path, "st", [rid])
    import pandas as pd

    df = pd.read_csv(out / f"raw/{rid}.csv", comment="#")
    axial = df["a3"].to_numpy() + df["a4"].to_numpy()  # rocking cancels, axial adds
    f, P = welch(axial, FS, nperseg=2048)
    fz = truth["models"]["seismic"]["flexible"]["standstill_hz"]["axial"][0]
    # 1 Hz: two bins of the 0.5 Hz grid; the damped peak sits within that of the mode
    assert abs(f[np.argmax(P)] - fz) <= 1.0


def test_rigid_wheel_is_derived_with_its_modes_where_asked(rig):
    p = load_wheel_config(rig.flexible_wheel)
    r = ph.derive_rigid_wheel(p, 280.0, 350.0, 0.15)
    f = ph.flywheel_plane_frequencies(r, "coupled")
    assert f["yz"][-1] == pytest.approx(280.0, rel=1e-9)
    assert f["axial"][0] == pytest.approx(350.0, rel=1e-9)
    # the axial mode is 2-DOF: √(kz(1/Mw + 1/Mc)) (NOTES item 7) — independent closed form
    assert f["axial"][0] == pytest.approx(
        math.sqrt(r.kz * (1 / r.Mw + 1 / r.seismic.Mc)) / (2 * math.pi), rel=1e-12
    )
    assert r.kt_x / r.kt_y == pytest.approx(p.kt_x / p.kt_y, rel=1e-12)  # cables kept


# ---- realism (the paper's Sec. III–IV levels; wide bands: the paper's figures are read by eye)


def test_truth_meets_the_papers_levels(tmp_path):
    ids = ["flex-yz-3000-r1", "rigid-yz-7000-r1", "rigid-xz-7000-r1", "mdf-yz-140-r1"]
    _, truth = _sim(tmp_path, "lvl", ids)
    one = {r: next(h for h in truth["runs"][r]["harmonics"] if h["order"] == 1.0) for r in ids}
    # the paper's ~4 N at 3000 rpm was measured on the seismic mass, i.e. read with Eq. 28
    # whole-system inertia, as the 0.8 mN line below
    assert 3.5 <= abs(complex(*one["flex-yz-3000-r1"]["eq28"]["system"]["F"])) <= 4.5
    assert 5.5 <= abs(complex(*one["rigid-yz-7000-r1"]["loads"]["Fy"])) <= 7.0
    assert 5.5 <= abs(complex(*one["rigid-xz-7000-r1"]["loads"]["Fx"])) <= 7.0
    assert 0.7e-3 <= abs(complex(*one["mdf-yz-140-r1"]["eq28"]["system"]["F"])) <= 0.9e-3
    assert 2.2e-3 <= truth["noise"]["eq28"]["system"]["force_rms_N"] <= 2.8e-3
    crit = truth["models"]["seismic"]["flexible"]["critical_speed_rpm"]
    assert 3400 <= crit["yz"] < crit["xz"] <= 3700


# ---- errors --------------------------------------------------------------------------------


def _rig_dict() -> dict:
    return tomllib.loads(RIG.read_text())


def test_rig_config_errors_name_the_key_and_file(tmp_path):
    d = _rig_dict()
    del d["seismic"]["d1_m"]
    with pytest.raises(ConfigError, match=r"rig\.toml \[seismic\]: missing key d1_m"):
        rig_config_from_dict(d, source="rig.toml", base_dir=tmp_path)
    d = _rig_dict()
    d["noise"]["colour"] = 1
    with pytest.raises(ConfigError, match=r"\[noise\]: unknown key\(s\) colour"):
        rig_config_from_dict(d, source="rig.toml")
    d = _rig_dict()
    d["accelerometers"]["a2"]["sign"] = 2
    with pytest.raises(ConfigError, match=r"a2: sign must be 1 or -1, got 2"):
        rig_config_from_dict(d, source="rig.toml")
    d = _rig_dict()
    d["harmonics"]["rigid"]["C_N_s2"] = [1.0]
    with pytest.raises(
        ConfigError,
        match=r"harmonics\.rigid\]: orders, C_N_s2 and phase_deg "
        r"must have the same length",
    ):
        rig_config_from_dict(d, source="rig.toml")
    d = _rig_dict()
    d["harmonics"]["rigid"]["orders"][0] = 1.0
    with pytest.raises(ConfigError, match=r"orders must be > 0 and not 1"):
        rig_config_from_dict(d, source="rig.toml")
    d = _rig_dict()
    d["daq"]["fs_hz"] = -1.0
    with pytest.raises(ConfigError, match=r"\[daq\]: fs_hz must be > 0, got -1"):
        rig_config_from_dict(d, source="rig.toml")
    d = _rig_dict()
    d["daq"]["fs_hz"] = "fast"
    with pytest.raises(ConfigError, match=r"fs_hz must be a finite number, got 'fast'"):
        rig_config_from_dict(d, source="rig.toml")
    d = _rig_dict()
    d["extra"] = {"x": 1}
    with pytest.raises(ConfigError, match=r"rig\.toml: unknown table\(s\) extra"):
        rig_config_from_dict(d, source="rig.toml")
    d = _rig_dict()
    d["colour"] = "red"
    with pytest.raises(ConfigError, match=r"rig\.toml: unknown key\(s\) colour"):
        rig_config_from_dict(d, source="rig.toml")
    d = _rig_dict()
    del d["flexible_wheel"]
    with pytest.raises(ConfigError, match=r"missing key flexible_wheel"):
        rig_config_from_dict(d, source="rig.toml")
    d = _rig_dict()
    del d["kistler"]
    with pytest.raises(ConfigError, match=r"rig\.toml: missing table \[kistler\]"):
        rig_config_from_dict(d, source="rig.toml")
    d = _rig_dict()
    d["kistler"]["az0_m"] = 0.05
    with pytest.raises(
        ConfigError,
        match=r"rig\.toml \[kistler\]: az0_m = 0\.05 puts the top surface below the force "
        r"plane; Kistler datasheets print az0 negative \(z down\): did you mean az0_m = -0\.05\?",
    ):
        rig_config_from_dict(d, source="rig.toml")
    d = _rig_dict()
    d["kistler"] = 3
    with pytest.raises(ConfigError, match=r"kistler must be a table \[kistler\]"):
        rig_config_from_dict(d, source="rig.toml")
    d = _rig_dict()
    del d["accelerometers"]["a4"]
    with pytest.raises(ConfigError, match=r"\[accelerometers\]: missing a4"):
        rig_config_from_dict(d, source="rig.toml")
    d = _rig_dict()
    del d["harmonics"]["flexible"]
    with pytest.raises(ConfigError, match=r"missing table \[harmonics\.flexible\]"):
        rig_config_from_dict(d, source="rig.toml")
    d = _rig_dict()
    d["harmonics"]["flexible"]["orders"] = "2,3"
    with pytest.raises(ConfigError, match=r"orders must be a list of numbers"):
        rig_config_from_dict(d, source="rig.toml")
    d = _rig_dict()
    d["harmonics"]["flexible"]["C_N_s2"] = [-1.0, 0.0, 0.0]
    with pytest.raises(ConfigError, match=r"C_N_s2 must be >= 0"):
        rig_config_from_dict(d, source="rig.toml")


def test_rig_file_errors(tmp_path):
    with pytest.raises(ConfigError, match=r"nope\.toml: rig description not found"):
        load_rig_config(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n")
    with pytest.raises(ConfigError, match=r"bad\.toml: not valid TOML"):
        load_rig_config(bad)


def test_simulate_refuses_a_foreign_folder_and_unknown_runs(tmp_path):
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep me")
    with pytest.raises(ConfigError, match=r"mine: folder is not empty and holds no simulated"):
        simulate_campaign(tmp_path / "mine", rig_config=RIG, only=["kistler-500-r1"])
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep me"
    (tmp_path / "afile").write_text("")
    with pytest.raises(ConfigError, match=r"afile: exists and is not a folder"):
        simulate_campaign(tmp_path / "afile", rig_config=RIG, only=["kistler-500-r1"])
    with pytest.raises(ConfigError, match=r"preset small: no run\(s\) flex-yz-123-r1"):
        simulate_campaign(tmp_path / "o", rig_config=RIG, only=["flex-yz-123-r1"])
    with pytest.raises(ConfigError, match=r"unknown preset 'huge' \(known: small, full\)"):
        simulate_campaign(tmp_path / "o", rig_config=RIG, preset="huge")


def test_simulate_needs_a_wheel_with_a_seismic_mass(tmp_path, rig):
    text = Path(rig.flexible_wheel).read_text()
    cut = text[: text.index("[seismic]")]
    wheel = tmp_path / "no-seismic.toml"
    wheel.write_text(cut)
    with pytest.raises(ConfigError, match=r"no-seismic\.toml: the simulator needs a \[seismic\]"):
        simulate_campaign(tmp_path / "o", rig_config=RIG, model_config=wheel)


# ---- CLI -----------------------------------------------------------------------------------


def test_cli_passes_its_arguments_to_the_library(tmp_path, monkeypatch):
    from typer.testing import CliRunner

    import mvtest.simulate as sim
    from mvtest.cli import app

    seen = {}

    def fake(out_dir, **kw):
        seen.update(out_dir=out_dir, **kw)
        return sim.SimulationSummary(
            out_dir=Path(out_dir),
            manifest=Path(out_dir) / "m",
            truth=Path(out_dir) / "t",
            n_runs=3,
            bytes_written=10,
            kinds={"spin/seismic/flexible": 3},
        )

    monkeypatch.setattr(sim, "simulate_campaign", fake)
    res = CliRunner().invoke(
        app,
        [
            "simulate",
            str(tmp_path / "o"),
            "--seed",
            "5",
            "--preset",
            "full",
            "--model",
            "w.toml",
            "--rig",
            "r.toml",
            "--json",
        ],
    )
    assert res.exit_code == 0, res.output
    assert seen["out_dir"] == tmp_path / "o" and seen["seed"] == 5 and seen["preset"] == "full"
    assert seen["model_config"] == Path("w.toml") and seen["rig_config"] == Path("r.toml")
    out = json.loads(res.stdout)
    assert out["n_runs"] == 3 and out["kinds"] == {"spin/seismic/flexible": 3}


def test_cli_error_is_one_line_and_exit_code_2(tmp_path):
    from typer.testing import CliRunner

    from mvtest.cli import app

    (tmp_path / "x.txt").write_text("")
    res = CliRunner().invoke(app, ["simulate", str(tmp_path), "--rig", str(RIG)])
    assert res.exit_code == 2
    assert res.stderr.strip().count("\n") == 0
    assert res.stderr.startswith("mvtest: error: ") and "folder is not empty" in res.stderr


def test_1g_sweep_agrees_with_the_models_rigid_body_prediction(tmp_path):
    # Fig. 7's comparison: the coupled model with the stiff suspension (simulator) against the
    # independent rigid-body derivation of Eqs. 21-26 (mvtest.model.accelerometer_prediction)
    from mvtest.model.accel import RigidSeismicRig, accelerometer_prediction

    ids = ["accel-yz-500-r1", "accel-yz-1000-r1", "accel-yz-2000-r1"]
    _, truth = _sim(tmp_path, "fig7", ids)
    g = truth["rig"]["seismic"]
    rig = RigidSeismicRig(
        Ms=g["Ms_kg"],
        Isxx=g["Isxx_kg_m2"],
        Isyy=g["Isyy_kg_m2"],
        Iszz=g["Iszz_kg_m2"],
        d1=g["d1_m"],
        d2=g["d2_m"],
        d3=g["d3_m"],
    )
    sweep = truth["acceleration_sweep"]
    Iz = truth["models"]["seismic"]["rigid-accel"]["wheel"]["Iz"]
    for rid, tol in zip(ids, (0.002, 0.005, 0.02), strict=True):
        run = truth["runs"][rid]
        pred = accelerometer_prediction(
            rig,
            sweep["added_mass_kg"],
            sweep["radius_m"],
            sweep["height_above_system_cm_m"],
            [run["spin_rpm"]],
            Iz,
        )[0]
        sim = np.array(
            [complex(*run["harmonics"][0]["accelerations"][k]) for k in ("a1", "a2", "a3", "a4")]
        )
        # the rigid suspension still flexes (its 134 Hz rocking mode): the deviation grows like
        # (f/f_mode)², 0.1 % at 500 rpm to ~1.4 % at 2000 rpm — the paper's "< 2 %"
        np.testing.assert_array_less(np.abs(sim - pred), tol * np.abs(pred))
