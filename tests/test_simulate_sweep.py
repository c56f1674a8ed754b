"""`mvtest simulate` sweep runs: the tacho of a varying speed, the rig chain (seismic
accelerometers, Kistler channels) of the integrated response, the CLI options and the truth.

References: the spin-angle law (closed form, edges where ψ = 2πk); the steady-state response
at the instantaneous speed through the same rig kinematics for a slow sweep (the model's
closed form; tests/test_model_transient.py checks the integrator itself); Kistler's load
equations (Eq. 20) inverting the channel distribution.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from mvtest.cli import app
from mvtest.errors import ConfigError
from mvtest.model import imbalance_response, load_wheel_config
from mvtest.simulate import campaign_plan, load_rig_config
from mvtest.simulate import physics as ph
from mvtest.simulate.campaign import _wheels

ROOT = Path(__file__).resolve().parents[1]
runner = CliRunner()


@pytest.fixture(scope="module")
def rig():
    return load_rig_config(ROOT / "configs" / "rig-paper.toml")


def _quiet(rig):
    """The rig without noise, broadband or harmonics: only the imbalance's response."""
    h = {
        k: dataclasses.replace(v, C_N_s2=tuple(0.0 for _ in v.C_N_s2))
        for k, v in rig.harmonics.items()
    }
    return dataclasses.replace(
        rig,
        noise=dataclasses.replace(
            rig.noise, accel_asd_m_s2_rtHz=0.0, tacho_rms_V=0.0, kistler_asd_N_rtHz=0.0
        ),
        broadband=dataclasses.replace(rig.broadband, force_asd_N_rtHz=0.0),
        harmonics=h,
    )


@pytest.mark.parametrize(
    ("f0", "f1", "dur"), [(75.0, 41.0, 10.0), (0.0, 50.0, 4.0), (60.0, 0.0, 6.0), (30.0, 30.0, 2.0)]
)
def test_sweep_pulse_times_are_where_the_spin_angle_is_a_whole_turn(f0, f1, dur):
    rate, psi0 = (f1 - f0) / dur, -2.0
    t = ph.sweep_pulse_times(f0, rate, psi0, dur)
    psi = psi0 + 2 * math.pi * (f0 * t + 0.5 * rate * t**2)
    # each edge solves ψ(t) = 2πk to rounding (a quadratic in closed form)
    assert np.max(np.abs(psi / (2 * math.pi) - np.round(psi / (2 * math.pi)))) < 1e-9
    turns = np.round(psi / (2 * math.pi))
    assert np.all(np.diff(turns) == 1) and np.all(np.diff(t) > 0)  # one per turn, none missed
    revs = psi0 / (2 * math.pi) + 0.5 * (f0 + f1) * dur  # turns completed at the end
    assert turns[-1] == math.floor(revs) and turns[0] == math.ceil(psi0 / (2 * math.pi))


def test_a_synthesized_sweeps_tacho_gives_the_speed_law(rig):
    from mvtest.dsp.harmonics import tacho_pulse_times

    flex = load_wheel_config(rig.flexible_wheel)
    geom = ph.rig_geometry(flex, rig)
    p = _wheels(flex, rig)["flexible"]
    sw = ph.synthesize_sweep(
        p, "coupled", "yz", 5000 / 60, 2000 / 60, rig, "flexible", geom, 10.0,
        np.random.default_rng(3),
    )  # fmt: skip
    got = tacho_pulse_times(sw.channels["tacho"], rig.fs_hz)
    assert got.size == sw.pulse_times_s.size
    # the ramps put the 50 % crossing at ψ = 0; 2 mV noise on a 5 V pulse: edges to 1e-5 s
    assert np.max(np.abs(got - sw.pulse_times_s)) < 1e-5
    rpm = 60.0 / np.diff(got)
    mid = 0.5 * (got[1:] + got[:-1])
    law = 60.0 * (sw.speed_start_hz + sw.accel_hz_s * mid)
    # mean speed over one turn vs the law at its middle: the law is linear, so equal up to
    # the noise on the edges (1e-5 s of a 12 ms turn: 0.1 %); measured 0.01 %
    assert np.max(np.abs(rpm / law - 1)) < 1e-3


@pytest.mark.parametrize("plane", ["yz", "xz"])
def test_a_slow_seismic_sweep_reads_the_steady_state_through_the_rig(rig, plane):
    quiet = _quiet(rig)
    flex = load_wheel_config(rig.flexible_wheel)
    geom = ph.rig_geometry(flex, quiet)
    p = _wheels(flex, quiet)["flexible"]
    sw = ph.synthesize_sweep(
        p, "coupled", plane, 3750 / 60, 3450 / 60, quiet, "flexible", geom, 6.0,
        np.random.default_rng(5),
    )  # fmt: skip
    n = sw.channels["a1"].size
    t = np.arange(n) / quiet.fs_hz
    f = sw.speed_start_hz + sw.accel_hz_s * t
    psi = sw.psi0 + 2 * math.pi * (sw.speed_start_hz * t + 0.5 * sw.accel_hz_s * t**2)
    ss = imbalance_response(p, 60.0 * f, system="coupled", imbalance="both")
    acc = ph.accel_from_body(-((2 * math.pi * f) ** 2)[:, None] * ss.dof[:, 5:10], plane, geom)
    want = np.real(acc * np.exp(1j * psi)[:, None])
    got = np.stack([sw.channels[k] for k in ph.ACCEL_NAMES], axis=1)
    top = np.max(np.abs(acc), axis=0)
    # 50 rpm/s through the critical speeds: quasi-steady to 1 % of each sensor's peak (the
    # sweep effect; the integrator alone is exact to 1e-5, tests/test_model_transient.py)
    assert np.all(np.max(np.abs(got - want), axis=0) / top < 0.01)


def test_a_slow_kistler_sweep_gives_the_interface_loads_back_through_eq20(rig):
    quiet = _quiet(rig)
    flex = load_wheel_config(rig.flexible_wheel)
    p = _wheels(flex, quiet)["flexible"]
    sw = ph.synthesize_sweep(
        p, "grounded", "", 3400 / 60, 3100 / 60, quiet, "flexible", None, 6.0,
        np.random.default_rng(6),
    )  # fmt: skip
    c = sw.channels
    n = c["fx12"].size
    t = np.arange(n) / quiet.fs_hz
    f = sw.speed_start_hz + sw.accel_hz_s * t
    psi = sw.psi0 + 2 * math.pi * (sw.speed_start_hz * t + 0.5 * sw.accel_hz_s * t**2)
    ss = imbalance_response(p, 60.0 * f, system="grounded", imbalance="both")
    # Eq. 20: Fx = fx12 + fx34, Fy = fy14 + fy23 in Kistler's frame (y_K = −y)
    Fx, Fy = c["fx12"] + c["fx34"], -(c["fy14"] + c["fy23"])
    for got, comp in ((Fx, 0), (Fy, 1)):
        want = np.real(ss.interface_force[:, comp] * np.exp(1j * psi))
        top = np.max(np.abs(ss.interface_force[:, comp]))
        assert np.max(np.abs(got - want)) / top < 0.01  # quasi-steady, as the seismic case
    assert "tacho" not in c


def test_the_cli_writes_run_ups_and_none(tmp_path):
    out = tmp_path / "ru"
    res = runner.invoke(
        app,
        ["simulate", str(out), "--sweep", "run-up", "--sweep-rate-rpm-s", "600", "--json"],
    )
    assert res.exit_code == 0, res.output
    truth = json.loads((out / "truth.json").read_text())
    ru = truth["runs"]["runup-flex-xz-r1"]
    assert (ru["speed_start_rpm"], ru["speed_end_rpm"], ru["sweep_rate_rpm_s"]) == (
        2000.0,
        5000.0,
        600.0,
    )
    assert ru["n_samples"] == 5 * 1024 and (out / ru["file"]).is_file()
    assert truth["speed_sweeps"]["runs"] == ["runup-flex-xz-r1", "runup-flex-yz-r1"]
    none = tmp_path / "none"
    assert runner.invoke(app, ["simulate", str(none), "--sweep", "none", "-q"]).exit_code == 0
    t2 = json.loads((none / "truth.json").read_text())
    assert not [r for r in t2["runs"].values() if r["kind"] == "sweep"]
    # every other run is the same bytes with or without sweeps (they come last in the night)
    for rid in ("flex-yz-3500-r1", "kistler-standstill-r1", "rigid-xz-2400-r1"):
        f = t2["runs"][rid]["file"]
        assert (
            (none / f).read_bytes()
            == (out / f).read_bytes()
            == (ROOT / "sample_data" / f).read_bytes()
        )
    res = runner.invoke(app, ["simulate", str(tmp_path / "x"), "--sweep", "coastdown"])
    assert res.exit_code != 0 and "unknown sweep 'coastdown'" in res.output
    assert "did you mean" in res.output.lower() or "coast-down" in res.output


def test_bad_sweep_options_are_refused():
    kw = dict(mdf_mass_kg=2e-4, mdf_radius_m=0.0186, accel_mass_kg=1e-3, accel_radius_m=0.08)
    with pytest.raises(
        ConfigError, match=r"unknown sweep 'up' \(known: coast-down, run-up, none\)"
    ):
        campaign_plan("small", sweep="up", **kw)
    with pytest.raises(ConfigError, match=r"sweep rate must be > 0 rpm/s, got -5"):
        campaign_plan("small", sweep_rate_rpm_s=-5.0, **kw)
    full = [p for p in campaign_plan("full", **kw) if p.kind == "sweep"]
    assert [(p.speed_start_rpm, p.speed_end_rpm, p.duration_s) for p in full] == [
        (7000.0, 0.0, 350.0)
    ] * 2


def test_the_sample_campaigns_sweep_truth():
    truth = json.loads((ROOT / "sample_data" / "truth.json").read_text())
    crit = truth["models"]["seismic"]["flexible"]["critical_speed_rpm"]
    for plane in ("yz", "xz"):
        r = truth["runs"][f"coastdown-flex-{plane}-r1"]
        assert r["kind"] == "sweep" and r["plane"] == plane
        assert r["steady_critical_speed_rpm"] == crit
        assert 2000 < crit[plane] < 5000  # the coast-down passes its plane's critical speed
        law = r["true_start_hz"] + r["accel_hz_s"] * r["record_span_s"]
        assert math.isclose(law, r["true_end_hz"], rel_tol=1e-9)
        assert math.isclose(r["accel_rpm_s"], -300.0, rel_tol=0.004)  # the drive's error: ±0.3 %
        grid = r["steady_state_1x"]["speeds_rpm"]
        assert grid[0] >= r["true_end_rpm"] and grid[-1] <= r["true_start_rpm"]
        assert len(r["steady_state_1x"]["loads"]["Fy"]) == len(grid)


@pytest.mark.parametrize(("start", "end"), [(7000.0, 0.0), (0.0, 3000.0)])
def test_a_sweep_to_or_from_rest_is_finite_and_counts_its_turns(rig, start, end):
    flex = load_wheel_config(rig.flexible_wheel)
    geom = ph.rig_geometry(flex, rig)
    p = _wheels(flex, rig)["flexible"]
    sw = ph.synthesize_sweep(
        p, "coupled", "xz", start / 60, end / 60, rig, "flexible", geom, 5.0,
        np.random.default_rng(1),
    )  # fmt: skip
    assert all(np.all(np.isfinite(v)) for v in sw.channels.values())
    span = (5 * 1024 - 1) / 1024
    turns = sw.psi0 / (2 * math.pi) + 0.5 * (start + end) / 60 * span
    assert sw.pulse_times_s.size == math.floor(turns) - math.ceil(sw.psi0 / (2 * math.pi)) + 1
