"""configs/paper-wheel.toml reproduces the theoretical columns of Tables 1 and 2."""

from __future__ import annotations

import pathlib

import numpy as np
import pytest

from mvtest.model import (
    critical_speeds,
    imbalance_response,
    load_wheel_config,
    standstill_frequencies,
)

CONFIGS = pathlib.Path(__file__).resolve().parents[1] / "configs"

# Table 1 (theoretical, Hz) and Table 2 (theoretical, rpm)
TABLE1 = {"grounded": ([28, 28, 53, 53], 46), "coupled": ([28, 28, 59, 59], 47)}
TABLE2 = {"grounded": 3120.0, "coupled": 3480.0}


@pytest.mark.parametrize("system", ["grounded", "coupled"])
def test_paper_wheel_reproduces_tables_within_rounding(system):
    p = load_wheel_config(CONFIGS / "paper-wheel.toml")
    assert p.isotropic
    st = standstill_frequencies(p, system)
    lateral, axial = TABLE1[system]
    # the brief's criterion is 2 %; the tables print whole Hz, so also check the rounding
    np.testing.assert_allclose(st["lateral"], lateral, rtol=0.02)
    assert st["axial"] == pytest.approx(axial, rel=0.02)
    assert [round(f) for f in st["lateral"]] == lateral and round(st["axial"]) == axial
    cs = critical_speeds(p, system)
    assert len(cs) == 1
    assert cs[0].speed_rpm == pytest.approx(TABLE2[system], rel=0.02)
    # Table 2 is whole Hz x 60 (NOTES item 12)
    assert round(cs[0].speed_rpm / 60.0) == round(TABLE2[system] / 60.0)


def test_paper_wheel_is_physically_plausible():
    p = load_wheel_config(CONFIGS / "paper-wheel.toml")
    assert 0.2 <= p.Mw <= 5.0 and p.Iz == pytest.approx(2 * p.Ir)  # a small thin disk
    assert 10.0 <= p.seismic.Mc <= 99.0  # tens of kg
    radius = np.sqrt(2 * p.Iz / p.Mw)
    assert 0.02 < radius < 0.2 and 0 < p.d < radius


def test_cables_variant_is_a_few_percent_stiffer_in_x():
    iso = load_wheel_config(CONFIGS / "paper-wheel.toml")
    cab = load_wheel_config(CONFIGS / "paper-wheel-cables.toml")
    assert cab.kt_y == iso.kt and cab.kr_y == iso.kr
    assert 1.01 < cab.kt_x / cab.kt_y < 1.10 and 1.0 <= cab.kr_x / cab.kr_y < 1.10
    # everything but the x stiffness and the lateral/rocking damping is the model config's
    lateral_damping = dict(ct_x=iso.ct, ct_y=iso.ct, cr_x=iso.cr, cr_y=iso.cr)
    assert cab.with_(kt_x=cab.kt_y, kr_x=cab.kr_y, **lateral_damping) == iso


def test_cables_variant_damping_is_the_stated_fraction_of_critical():
    # the header assumes 14 % (x) and 11.5 % (y) of critical, c = 2 zeta sqrt(k m) with ct on Mw
    # and cr on Ir; the file prints 6 significant digits, hence rel 1e-5
    cab = load_wheel_config(CONFIGS / "paper-wheel-cables.toml")
    for zeta, ct, kt, cr, kr in [
        (0.14, cab.ct_x, cab.kt_x, cab.cr_x, cab.kr_x),
        (0.115, cab.ct_y, cab.kt_y, cab.cr_y, cab.kr_y),
    ]:
        assert ct == pytest.approx(2 * zeta * np.sqrt(kt * cab.Mw), rel=1e-5)
        assert cr == pytest.approx(2 * zeta * np.sqrt(kr * cab.Ir), rel=1e-5)


def test_cables_variant_resonance_peak_is_the_papers():
    # paper Sec. IV.A (Figs. 12-13): the measured 1x force peaks at ~4.5 N (x) and ~6.1 N (y);
    # the simulated wheel must land in 4.5-6.5 N with y above x (at 5 % damping it was ~14 N)
    cab = load_wheel_config(CONFIGS / "paper-wheel-cables.toml")
    speeds = np.arange(0.0, 7001.0, 10.0)
    force = np.abs(imbalance_response(cab, speeds, "coupled").interface_force)
    peak_x, peak_y = force[:, 0].max(), force[:, 1].max()
    assert 4.5 <= peak_x <= 6.5 and 4.5 <= peak_y <= 6.5
    assert peak_y > peak_x
