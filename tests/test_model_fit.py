"""Parameter identification: recovery from own predictions, identifiability, input errors."""

from __future__ import annotations

import numpy as np
import pytest

from mvtest.errors import ConfigError
from mvtest.model import (
    SeismicMass,
    WheelParams,
    critical_speeds,
    fit_parameters,
    load_measured,
    measured_from_dict,
    standstill_frequencies,
)


def truth() -> WheelParams:
    return WheelParams(
        Mw=1.0,
        Ir=1.6e-3,
        Iz=3.2e-3,
        d=0.006,
        kt_x=1.05e5,
        kt_y=1.05e5,
        kr_x=48.0,
        kr_y=48.0,
        kz=8.0e4,
        seismic=SeismicMass(Mc=20.0, Icxx=0.1, Icyy=0.1, l=0.12),
    )


def measured_of(p: WheelParams, systems=("grounded", "coupled")) -> dict:
    out = {}
    for s in systems:
        st = standstill_frequencies(p, s)
        out[s] = {"standstill_hz": st, "critical_speeds_rpm": [critical_speeds(p, s)[0].speed_rpm]}
    return out


def test_fit_recovers_known_parameters_from_their_own_predictions():
    p = truth()
    start = p.with_(kt=0.8e5, kr=60.0, d=0.009, kz=9e4)
    r = fit_parameters(start, measured_of(p, ("grounded",)), free=("kt", "kr", "d", "kz"))
    # exact data, 4 independent equations: the optimiser's tolerance (1e-12) bounds the error
    for k, v in {"kt": p.kt, "kr": p.kr, "d": p.d, "kz": p.kz}.items():
        assert r.fitted[k] == pytest.approx(v, rel=1e-6)
    assert r.rank == 4 and r.unidentifiable == []
    assert r.max_abs_relative_error < 1e-9
    assert r.to_dict()["identifiable"] is True


def test_fit_reports_what_the_data_cannot_determine():
    """Grounded standstill data say nothing of the seismic mass: Mc must be flagged."""
    p = truth()
    meas = {"grounded": {"standstill_lateral_hz": standstill_frequencies(p)["lateral"]}}
    r = fit_parameters(p.with_(kt=0.9e5), meas, free=("kt", "Mc"))
    assert r.rank == 1
    assert r.unidentifiable == ["Mc"]
    assert r.fitted["Mc"] == pytest.approx(20.0, rel=1e-12)  # left where it started
    assert r.fitted["kt"] == pytest.approx(p.kt, rel=1e-6)


def test_fit_flags_a_parameter_combination():
    """Scaling Mw, Ir, kt, kr, kz together leaves every standstill frequency unchanged: one
    null direction involving all five (NOTES item 11: the tables fix only ratios)."""
    p = truth().with_(Iz=3.0e-3)  # Iz < 2 Ir leaves room to move Ir
    meas = {"grounded": {"standstill_hz": standstill_frequencies(p)}}
    r = fit_parameters(p.with_(kt=1.0e5), meas, free=("Mw", "Ir", "kt", "kr", "kz"))
    assert r.rank == 3  # 3 numbers (2 lateral + axial) cannot fix 5 parameters
    assert len(r.unidentifiable) == 2 and any("+" in u for u in r.unidentifiable)
    assert r.max_abs_relative_error < 1e-9  # ... but they are matched


def test_measured_file_and_errors(tmp_path):
    path = tmp_path / "measured.toml"
    path.write_text(
        "[grounded]\nstandstill_lateral_hz = [28, 53]\nstandstill_axial_hz = 46\n"
        "critical_speeds_rpm = [3120]\n"
    )
    m = load_measured(path)
    assert m["grounded"] == {"lateral": [28.0, 53.0], "axial": [46.0], "critical": [3120.0]}
    bad = [
        ({"free": {}}, r"src: unknown table 'free'"),
        ({"grounded": {"lateral": [1]}}, r"src: unknown key 'lateral' in \[grounded\]"),
        ({"grounded": {"standstill_lateral_hz": [28, 30, 53]}}, "give 2 \\(one per pair\\) or 4"),
        ({"grounded": {"standstill_axial_hz": [-1]}}, "must hold positive numbers"),
        ({"grounded": {}}, "no measured frequencies or critical speeds"),
        ({"grounded": 3}, "grounded must be a table"),
        ({"grounded": {"standstill_hz": {"radial": 3}}}, "unknown key 'radial'"),
        ({"grounded": {"standstill_axial_hz": [40, 41]}}, "axial standstill frequency: give one"),
    ]
    for d, match in bad:
        with pytest.raises(ConfigError, match=match):
            measured_from_dict(d, source="src")
    with pytest.raises(ConfigError, match=r"nope\.toml: measured-data file not found"):
        load_measured(tmp_path / "nope.toml")
    (tmp_path / "bad.toml").write_text("[grounded")
    with pytest.raises(ConfigError, match=r"bad\.toml: not valid TOML"):
        load_measured(tmp_path / "bad.toml")


def test_fit_argument_errors():
    p = truth()
    meas = measured_of(p, ("grounded",))
    with pytest.raises(ConfigError, match="cannot fit colour"):
        fit_parameters(p, meas, free=("colour",))
    with pytest.raises(ConfigError, match="give at least one free parameter"):
        fit_parameters(p, meas, free=())
    with pytest.raises(ConfigError, match="no measured data for the coupled system"):
        fit_parameters(p, meas, free=("kt",), system="coupled")
    with pytest.raises(ConfigError, match=r"need a \[seismic\] table"):
        fit_parameters(p.with_(seismic=None), meas, free=("Mc",))
    with pytest.raises(ConfigError, match="free parameters must start > 0"):
        fit_parameters(p.with_(d=0.0), meas, free=("d",))
    np.testing.assert_equal(fit_parameters(p, meas, free=("kz",)).rank, 1)
