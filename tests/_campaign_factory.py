"""Small generated campaigns (CSV files + a manifest) for the ingest and store tests.

Each run is a seismic run: four accelerometer channels in volts (1000 mV/g, so 1 V = 1 g) and
a time column, with a sine at the nominal spin frequency plus a little seeded noise, so the
files are deterministic and the spin-peak check finds the nominal speed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

RIG = """\
[rig.seismic]
Ms_kg = 31.2
Isxx_kg_m2 = 0.92
Isyy_kg_m2 = 0.92
Iszz_kg_m2 = 1.10
d1_m = 0.10
d2_m = 0.06
d3_m = 0.15

[channels.seismic]
a1 = { source = "a1", quantity = "acceleration", axis = "y", sensitivity = 1000.0, sensitivity_unit = "mV/g", raw_unit = "V" }
a2 = { source = "a2", quantity = "acceleration", axis = "y", sensitivity = 1000.0, sensitivity_unit = "mV/g", raw_unit = "V", sign = -1 }
a3 = { source = "a3", quantity = "acceleration", axis = "z", sensitivity = 1000.0, sensitivity_unit = "mV/g", raw_unit = "V" }
a4 = { source = "a4", quantity = "acceleration", axis = "z", sensitivity = 1000.0, sensitivity_unit = "mV/g", raw_unit = "V" }
"""  # noqa: E501

FS_HZ = 2048.0


def speed_of(i: int) -> float:
    """Nominal speed of the i-th generated run, rpm (600 … 5400 in 120 rpm steps)."""
    return 600.0 + 120.0 * (i % 41)


def write_csv(path: Path, *, n: int, speed_rpm: float, seed: int) -> None:
    """One run's CSV: time + a1..a4 in volts."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FS_HZ
    f = speed_rpm / 60.0
    cols = [np.sin(2 * np.pi * f * t + k) * 0.02 + 0.002 * rng.standard_normal(n) for k in range(4)]
    data = np.column_stack([t, *cols])
    path.parent.mkdir(parents=True, exist_ok=True)
    # repr-exact floats ("%.17g") so the stored samples can be compared with the file's.
    np.savetxt(path, data, delimiter=",", fmt="%.17g", header="time,a1,a2,a3,a4", comments="")


def run_block(run_id: str, file: str, speed_rpm: float, repeat: int = 1) -> str:
    return (
        "[[runs]]\n"
        f'id = "{run_id}"\nfile = "{file}"\nkind = "spin"\nsystem = "seismic"\n'
        f'speed_rpm = {speed_rpm:g}\nplane = "yz"\nconfiguration = "flexible"\n'
        f"added_mass_kg = 0.0\nadded_mass_radius_m = 0.0\nrepeat = {repeat}\n"
        f"fs_hz = {FS_HZ:g}\n"
    )


def make_campaign(
    root: Path,
    n_runs: int = 4,
    *,
    n_samples: int = 4096,
    name: str = "gen",
    seed: int = 0,
    extra_blocks: str = "",
) -> Path:
    """Write ``root/raw/run-XX.csv`` and ``root/manifest.toml``; return the manifest path."""
    root.mkdir(parents=True, exist_ok=True)
    blocks = []
    for i in range(n_runs):
        rid = f"run-{i:02d}"
        write_csv(root / "raw" / f"{rid}.csv", n=n_samples, speed_rpm=speed_of(i), seed=seed + i)
        blocks.append(run_block(rid, f"raw/{rid}.csv", speed_of(i)))
    manifest = root / "manifest.toml"
    manifest.write_text(
        f'[campaign]\nname = "{name}"\ndescription = "generated for tests"\n\n'
        + RIG
        + "\n"
        + "\n".join(blocks)
        + extra_blocks
    )
    return manifest
