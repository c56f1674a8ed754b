"""The numbers ``mvtest model summary`` prints: standstill frequencies and critical speeds."""

from __future__ import annotations

from typing import Any

from mvtest.model.modes import critical_speeds, standstill_frequencies
from mvtest.model.params import WheelParams

__all__ = ["model_summary"]


def model_summary(p: WheelParams, orders=(1.0,), max_speed_rpm: float = 20000.0) -> dict[str, Any]:
    """Standstill frequencies (Hz) and forward-whirl critical speeds (rpm) of each system.

    Returns
    -------
    dict
        ``{"grounded": {"standstill_hz": {"lateral": [4 ascending], "axial": fz},
        "critical_speeds_rpm": [...], "critical_speeds": [{order, mode, whirl, speed_rpm,
        frequency_hz}, ...]}, "coupled": {...} (only with a seismic mass),
        "parameters": p.to_dict()}``. ``critical_speeds_rpm`` lists the 1× (synchronous) ones.
    """
    out: dict[str, Any] = {}
    systems = ["grounded"] + (["coupled"] if p.seismic is not None else [])
    all_orders = tuple(dict.fromkeys((1.0, *map(float, orders))))
    for system in systems:
        cs = critical_speeds(p, system, all_orders, max_speed_rpm)
        out[system] = {
            "standstill_hz": standstill_frequencies(p, system),
            "critical_speeds_rpm": [c.speed_rpm for c in cs if c.order == 1.0],
            "critical_speeds": [
                {
                    "order": c.order,
                    "mode": c.mode,
                    "whirl": c.whirl,
                    "speed_rpm": c.speed_rpm,
                    "frequency_hz": c.frequency_hz,
                }
                for c in cs
                if c.order in orders or c.order == 1.0
            ],
        }
    out["parameters"] = p.to_dict()
    return out
