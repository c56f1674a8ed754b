"""Unit algebra: raw file units → SI, against hand-derived factors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mvtest.errors import ValidationError
from mvtest.io.calibrate import calibrate, channel_factor, normalise_file_unit
from mvtest.io.manifest import ChannelSpec
from mvtest.io.run import RawRecording

G0 = 9.80665  # standard gravity by definition, m/s^2


def spec(
    name="a1",
    *,
    quantity="acceleration",
    sensitivity=1.0,
    sensitivity_unit="SI",
    raw_unit="V",
    sign=1,
    amp=None,
    optional=False,
    source=None,
):
    return ChannelSpec(
        name=name,
        source=source or name,
        quantity=quantity,
        axis="y",
        sensitivity=sensitivity,
        sensitivity_unit=sensitivity_unit,
        raw_unit=raw_unit,
        sign=sign,
        amplifier_N_per_V=amp,
        optional=optional,
    )


# Each: (spec, raw value, SI value derived by hand, SI unit). Exact decimal arithmetic in the
# comment; compared at rtol 1e-15 (a few float64 roundings of the product of factors).
CASES = [
    # 0.5 V = 500 mV; ÷ 1000 mV/g = 0.5 g; × 9.80665 = 4.903325 m/s²
    (spec(sensitivity=1000.0, sensitivity_unit="mV/g"), 0.5, 0.5 * G0, "m/s^2"),
    # 250 mV ÷ 100 mV/g = 2.5 g
    (spec(sensitivity=100.0, sensitivity_unit="mV/g", raw_unit="mV"), 250.0, 2.5 * G0, "m/s^2"),
    # 2 V ÷ 0.1 V/g = 20 g
    (spec(sensitivity=0.1, sensitivity_unit="V/g"), 2.0, 20 * G0, "m/s^2"),
    # 3 V = 3000 mV ÷ 10.2 mV/(m/s²) = 294.1176... m/s²
    (spec(sensitivity=10.2, sensitivity_unit="mV/(m/s^2)"), 3.0, 3000 / 10.2, "m/s^2"),
    # 40 uV = 0.04 mV ÷ 0.01 mV/(m/s²) = 4 m/s²
    (spec(sensitivity=0.01, sensitivity_unit="mV/(m/s^2)", raw_unit="uV"), 40.0, 4.0, "m/s^2"),
    # Kistler charge: -78 pC ÷ -7.8 pC/N = +10 N (the negative sensitivity flips the sign)
    (
        spec("fx12", quantity="force", sensitivity=-7.8, sensitivity_unit="pC/N", raw_unit="pC"),
        -78.0,
        10.0,
        "N",
    ),
    # 0.5 nC = 500 pC ÷ 3.9 pC/N = 128.205... N
    (
        spec("fx12", quantity="force", sensitivity=3.9, sensitivity_unit="pC/N", raw_unit="nC"),
        0.5,
        500 / 3.9,
        "N",
    ),
    # charge amplifier: 0.2 V × 50 N/V = 10 N
    (spec("fx12", quantity="force", amp=50.0), 0.2, 10.0, "N"),
    # 200 mV = 0.2 V × 50 N/V = 10 N, sensor reversed: -10 N
    (spec("fx12", quantity="force", amp=50.0, raw_unit="mV", sign=-1), 200.0, -10.0, "N"),
    # 1.5 V ÷ 2.25 mV/N → 1500 mV ÷ 2.25 = 666.66... N
    (
        spec("fz1", quantity="force", sensitivity=2.25, sensitivity_unit="mV/N"),
        1.5,
        1500 / 2.25,
        "N",
    ),
    # 12 pC ÷ 4 pC/g = 3 g
    (spec(sensitivity=4.0, sensitivity_unit="pC/g", raw_unit="pC"), 12.0, 3 * G0, "m/s^2"),
    # 12 pC ÷ 4 pC/(m/s²) = 3 m/s², reversed
    (
        spec(sensitivity=4.0, sensitivity_unit="pC/(m/s^2)", raw_unit="pC", sign=-1),
        12.0,
        -3.0,
        "m/s^2",
    ),
    # tacho: volts stay volts
    (spec("tacho", quantity="tacho", sensitivity=1.0, sensitivity_unit="V/V"), 4.5, 4.5, "V"),
    # already in g: × g0; already in m/s²: × 1; already in N
    (spec(raw_unit="g"), 2.0, 2 * G0, "m/s^2"),
    (spec(raw_unit="m/s^2", sign=-1), 2.0, -2.0, "m/s^2"),
    (spec("fz1", quantity="force", raw_unit="N"), 7.0, 7.0, "N"),
    # 1 V ÷ 1 V/N = 1 N
    (spec("fz1", quantity="force", sensitivity=0.5, sensitivity_unit="V/N"), 1.0, 2.0, "N"),
    # 1 V ÷ 0.25 V/(m/s²) = 4 m/s²
    (spec(sensitivity=0.25, sensitivity_unit="V/(m/s^2)"), 1.0, 4.0, "m/s^2"),
]


@pytest.mark.parametrize(("s", "raw", "si", "unit"), CASES)
def test_channel_factor(s, raw, si, unit):
    factor, got_unit = channel_factor(s, where="t")
    assert got_unit == unit
    np.testing.assert_allclose(factor * raw, si, rtol=1e-15)


def test_calibrate_orders_rows_as_the_channel_map_and_skips_missing_optional():
    n = 16
    x = np.linspace(-1, 1, n)
    raw = RawRecording(
        path=Path("r.csv"),
        channels={"Fz": x * 2, "A": x, "extra": x},
        units={"Fz": "V", "A": "mV", "extra": ""},
    )
    specs = {
        "a1": spec(
            "a1", source="A", sensitivity=100.0, sensitivity_unit="mV/g", raw_unit="mV", sign=-1
        ),
        "fz1": spec("fz1", source="Fz", quantity="force", amp=25.0),
        "tacho": spec("tacho", quantity="tacho", sensitivity_unit="V/V", optional=True),
    }
    data, chans = calibrate(raw, specs, run_id="r1", manifest="c.toml")
    assert [c.name for c in chans] == ["a1", "fz1"]
    assert data.shape == (2, n) and data.dtype == np.float64
    # a1: mV ÷ 100 mV/g × g0, reversed; fz1: V × 25 N/V. rtol: one or two float roundings.
    np.testing.assert_allclose(data[0], -x / 100 * G0, rtol=1e-15)
    np.testing.assert_allclose(data[1], 2 * x * 25.0, rtol=1e-15)
    assert (chans[0].unit, chans[0].sign, chans[0].source, chans[0].sensitivity_unit) == (
        "m/s^2",
        -1,
        "A",
        "mV/g",
    )
    assert (chans[1].unit, chans[1].sensitivity, chans[1].sensitivity_unit) == ("N", 25.0, "N/V")


def test_calibrate_accepts_float32_and_integer_samples():
    raw = RawRecording(
        path=Path("r.mat"),
        channels={
            "a1": np.array([1.5, -2.0], dtype=np.float32),
            "a2": np.array([3, -4], dtype=np.int16),
        },
    )
    specs = {"a1": spec("a1", raw_unit="g"), "a2": spec("a2", raw_unit="g")}
    data, _ = calibrate(raw, specs, run_id="r", manifest="c.toml")
    # float32 1.5 and -2.0 are exact; the product with g0 is one float64 rounding.
    np.testing.assert_allclose(data, [[1.5 * G0, -2 * G0], [3 * G0, -4 * G0]], rtol=1e-15)


def test_calibrate_errors():
    MV_G = dict(sensitivity=1000.0, sensitivity_unit="mV/g")  # noqa: N806
    raw = RawRecording(
        path=Path("r.csv"),
        channels={"a1": np.zeros(4), "a2": np.zeros(5)},
        units={"a1": "furlongs", "a2": "mV"},
    )
    with pytest.raises(
        ValidationError,
        match=r"run r1 in c\.toml \(r\.csv\): channel a3 "
        r"\(source 'a3'\) is not in the file",
    ):
        calibrate(raw, {"a3": spec("a3", **MV_G)}, run_id="r1", manifest="c.toml")
    with pytest.raises(ValidationError, match=r"channel a1: unknown unit 'furlongs' in the file"):
        calibrate(raw, {"a1": spec("a1", **MV_G)}, run_id="r1", manifest="c.toml")
    with pytest.raises(
        ValidationError,
        match=r"channel a2: the file says 'mV' but the "
        r"manifest's raw_unit is 'V'",
    ):
        calibrate(raw, {"a2": spec("a2", **MV_G)}, run_id="r1", manifest="c.toml")
    raw2 = RawRecording(path=Path("r.csv"), channels={"a1": np.zeros(4), "a2": np.zeros(5)})
    with pytest.raises(ValidationError, match=r"channels differ in length \(samples: a1 4, a2 5"):
        calibrate(
            raw2,
            {"a1": spec("a1", **MV_G), "a2": spec("a2", **MV_G)},
            run_id="r1",
            manifest="c.toml",
        )


@pytest.mark.parametrize(
    ("text", "unit"),
    [
        ("V", "V"),
        (" volts ", "V"),
        ("Volt", "V"),
        ("mv", "mV"),
        ("µV", "uV"),
        ("m/s²", "m/s^2"),
        ("", ""),
        ("kN", None),
        ("MV", None),
    ],
)
def test_normalise_file_unit(text, unit):
    assert normalise_file_unit(text) == unit
