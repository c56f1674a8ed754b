"""What a serial ingest imports beyond its own layers (issue 9: start-up cost)."""

from __future__ import annotations

import datetime as dt
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from _campaign_factory import FS_HZ, RIG, run_block
from mvtest.simulate.writers import write_tdms

_PROBE = r"""
import json, sys
from mvtest.ingest import ingest_campaign
summary = ingest_campaign(sys.argv[1], sys.argv[2])
print(json.dumps({"ingested": summary.ingested, "warnings": summary.warnings,
                  "modules": sorted(sys.modules)}))
"""


def _tdms_campaign(root: Path, speeds_rpm: tuple[float, ...], fs_hz: float = FS_HZ) -> Path:
    """TDMS runs (4 accelerometers in V: the spin line, its 3rd order, noise) and a manifest."""
    (root / "raw").mkdir(parents=True)
    rng = np.random.default_rng(3)
    t = np.arange(40_000) / fs_hz
    blocks = []
    for i, speed in enumerate(speeds_rpm):
        f = speed / 60.0
        x = {
            name: 0.02 * np.sin(2 * np.pi * f * t + k)
            + 0.004 * np.sin(2 * np.pi * 3 * f * t)
            + 0.002 * rng.standard_normal(t.size)
            for k, name in enumerate(("a1", "a2", "a3", "a4"))
        }
        start = dt.datetime(2024, 1, 1, tzinfo=dt.UTC)
        write_tdms(
            root / "raw" / f"run-{i:02d}.tdms",
            "seismic",
            x,
            dict.fromkeys(x, "V"),
            fs_hz,
            start,
            {},
        )
        blocks.append(run_block(f"run-{i:02d}", f"raw/run-{i:02d}.tdms", speed))
    manifest = root / "manifest.toml"
    manifest.write_text('[campaign]\nname = "imports"\n\n' + RIG + "\n" + "\n".join(blocks))
    return manifest


def test_a_serial_tdms_ingest_with_spin_checks_does_not_import_numpy_ma(tmp_path: Path):
    # numpy.ma (~6 ms: as much as the npTDMS import) came in with np.unique in the spin
    # check's StreamingSpin. The check still runs: the probe sees its warning for the run
    # whose manifest speed is 20 % off its data (5 % tolerance), none for the other.
    manifest = _tdms_campaign(tmp_path / "camp", (1500.0, 1800.0))
    text = manifest.read_text().replace("speed_rpm = 1800", "speed_rpm = 1500", 1)
    manifest.write_text(text)
    res = subprocess.run(
        [sys.executable, "-c", _PROBE, str(manifest), str(tmp_path / "store")],
        capture_output=True,
        text=True,
        check=True,
    )
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["ingested"] == ["run-00", "run-01"], res.stderr
    assert [w[0] for w in out["warnings"]] == ["run-01"]
    assert "spin peak at 1800 rpm" in out["warnings"][0][1]
    mods = set(out["modules"])
    assert "mvtest.dsp.spin" in mods  # not vacuous: the spin check was imported and run
    assert not {m for m in mods if m == "numpy.ma" or m.startswith("numpy.ma.")}
