"""The anisotropic test wheel the model tests share (SI; deliberately unlike the paper's)."""

from __future__ import annotations

from mvtest.model import SeismicMass, WheelParams

BASE = dict(
    Mw=0.9,
    Ir=2.1e-3,
    Iz=4.0e-3,
    d=0.021,
    kt_x=3.1e4,
    kt_y=2.9e4,
    kr_x=110.0,
    kr_y=95.0,
    kz=7.5e4,
    ct_x=3.0,
    ct_y=2.5,
    cr_x=0.02,
    cr_y=0.015,
    cz=4.0,
    seismic=SeismicMass(Mc=24.0, Icxx=0.31, Icyy=0.36, l=0.045),
)
#: An imbalance set for the response tests (kg, m).
IMBALANCE = dict(ms=1.0e-4, rs=0.05, md=2.0e-5, rd=0.05, h=0.012, me=5e-5, re=0.04)


def wheel(**kw) -> WheelParams:
    """The test wheel, with ``kw`` overriding any field."""
    return WheelParams(**{**BASE, **kw})
