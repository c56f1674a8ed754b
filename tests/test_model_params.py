"""WheelParams and wheel-config TOML: loading, validation errors, round trip."""

from __future__ import annotations

import pytest

from mvtest.errors import ConfigError
from mvtest.model import (
    SeismicMass,
    WheelParams,
    load_wheel_config,
    wheel_config_toml,
    wheel_params_from_dict,
)

GOOD = """
name = "test wheel"
[flywheel]
Mw = 1.0
Ir = 2.0e-3
Iz = 4.0e-3
d = 0.02
[suspension]
kt = 3.0e4
kr = 100.0
kz = 8.0e4
ct = 1.0
cr = 0.01
cz = 1.0
[imbalance]
ms = 1.0e-4
rs = 0.05
[seismic]
Mc = 25.0
Icxx = 0.3
Icyy = 0.35
l = 0.05
"""


def _write(tmp_path, text, name="wheel.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_good_config_loads_in_si(tmp_path):
    p = load_wheel_config(_write(tmp_path, GOOD))
    assert p.name == "test wheel"
    assert (p.kt_x, p.kt_y, p.kr_x, p.kr_y) == (3.0e4, 3.0e4, 100.0, 100.0)
    assert p.isotropic and p.kt == 3.0e4
    assert p.seismic == SeismicMass(Mc=25.0, Icxx=0.3, Icyy=0.35, l=0.05)
    assert p.md == 0.0 and p.me == 0.0  # imbalance keys default to 0


def test_per_axis_override_and_to_dict(tmp_path):
    text = GOOD.replace("kt = 3.0e4", "kt = 3.0e4\nkt_x = 3.2e4")
    p = load_wheel_config(_write(tmp_path, text))
    assert (p.kt_x, p.kt_y) == (3.2e4, 3.0e4)
    assert not p.isotropic
    d = p.to_dict()
    assert d["kt_x"] == 3.2e4 and d["kt_y"] == 3.0e4 and "kt" not in d
    assert d["kr"] == 100.0 and "kr_x" not in d
    with pytest.raises(ConfigError, match="kt is anisotropic"):
        _ = p.kt


def test_toml_round_trip(tmp_path):
    p = load_wheel_config(_write(tmp_path, GOOD)).with_(kt_x=3.3e4, md=1e-5, rd=0.04, h=0.01)
    text = wheel_config_toml(p, header="round trip", notes={"kt_x": "fitted"})
    assert text.startswith("# round trip")
    q = load_wheel_config(_write(tmp_path, text, "rt.toml"))
    assert q == p  # exact: floats are written with repr


def test_with_sets_both_axes_and_validates():
    p = wheel_params_from_dict(
        {
            "flywheel": {"Mw": 1.0, "Ir": 2e-3, "Iz": 4e-3, "d": 0.02},
            "suspension": {"kt": 1e4, "kr": 50.0, "kz": 2e4, "ct": 0, "cr": 0, "cz": 0},
        }
    )
    q = p.with_(kt=2e4)
    assert (q.kt_x, q.kt_y) == (2e4, 2e4)
    assert q.seismic is None
    r = q.with_(seismic=SeismicMass(20.0, 0.2, 0.2, 0.03))
    assert r.seismic is not None and r.with_(Mc=30.0).seismic.Mc == 30.0
    with pytest.raises(ConfigError, match=r"with_\(\): kr_x must be > 0"):
        p.with_(kr=0.0)


@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        ("Mw = 1.0", "Mw = 1.0\nMx = 2.0", r"wheel\.toml: unknown key 'Mx' in \[flywheel\]"),
        ("Mw = 1.0", "Mw = 0.0", r"wheel\.toml: Mw must be > 0, got 0"),
        ("kz = 8.0e4", "kz = -1.0", r"wheel\.toml: kz must be > 0, got -1"),
        ("Icxx = 0.3", "Icxx = 0.0", r"wheel\.toml: Icxx must be > 0"),
        ("ct = 1.0", "ct = -1.0", r"wheel\.toml: ct_x must be >= 0"),
        ("rs = 0.05", "rs = -0.05", r"wheel\.toml: rs must be >= 0"),
        ("d = 0.02\n", "", r"wheel\.toml: missing key\(s\) d"),
        (
            "kr = 100.0",
            "kr_x = 100.0",
            r"wheel\.toml: missing key kr in \[suspension\] \(only kr_x",
        ),
        ("l = 0.05", "", r"wheel\.toml: \[seismic\] is missing key\(s\) l"),
        ("Mw = 1.0", 'Mw = "heavy"', r"wheel\.toml: Mw must be a number, got 'heavy'"),
        ("Iz = 4.0e-3", "Iz = 5.0e-3", r"wheel\.toml: Iz=0\.005 exceeds 2\*Ir"),
        ('name = "test wheel"', "colour = 'red'", r"wheel\.toml: unknown key 'colour'"),
        ('name = "test wheel"', "name = 3", r"wheel\.toml: name must be a string"),
    ],
)
def test_bad_configs_name_key_and_file(tmp_path, old, new, match):
    assert old in GOOD
    with pytest.raises(ConfigError, match=match):
        load_wheel_config(_write(tmp_path, GOOD.replace(old, new, 1)))


def test_missing_table_and_bad_table_type(tmp_path):
    no_susp = GOOD.split("[suspension]")[0]
    with pytest.raises(ConfigError, match=r"wheel\.toml: missing table \[suspension\]"):
        load_wheel_config(_write(tmp_path, no_susp))
    with pytest.raises(ConfigError, match=r"<dict>: flywheel must be a table"):
        wheel_params_from_dict({"flywheel": 3})
    with pytest.raises(ConfigError, match=r"<dict>: expected a table of tables"):
        wheel_params_from_dict([1, 2])  # type: ignore[arg-type]


def test_unreadable_files(tmp_path):
    with pytest.raises(ConfigError, match=r"nope\.toml: wheel config not found"):
        load_wheel_config(tmp_path / "nope.toml")
    with pytest.raises(ConfigError, match=r"bad\.toml: not valid TOML"):
        load_wheel_config(_write(tmp_path, "[flywheel\nMw=1", "bad.toml"))


def test_non_finite_value_is_rejected():
    d = {
        "flywheel": {"Mw": float("nan"), "Ir": 2e-3, "Iz": 4e-3, "d": 0.02},
        "suspension": {"kt": 1e4, "kr": 50.0, "kz": 2e4, "ct": 0, "cr": 0, "cz": 0},
    }
    with pytest.raises(ConfigError, match=r"cfg: Mw must be finite"):
        wheel_params_from_dict(d, source="cfg")


def test_derived_unbalances():
    p = WheelParams(
        Mw=1,
        Ir=2e-3,
        Iz=4e-3,
        d=0.02,
        kt_x=1,
        kt_y=1,
        kr_x=1,
        kr_y=1,
        kz=1,
        ms=1e-4,
        rs=0.05,
        me=2e-4,
        re=0.04,
        md=1e-5,
        rd=0.05,
        h=0.01,
    )
    assert p.static_unbalance == pytest.approx(1e-4 * 0.05 + 2e-4 * 0.04, rel=1e-12)
    assert p.dynamic_unbalance == pytest.approx(2 * 1e-5 * 0.05 * 0.01, rel=1e-12)
