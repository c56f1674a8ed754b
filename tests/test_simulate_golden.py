"""Golden files: sample_data/ is exactly what its documented command writes.

Regenerate (and review the diff) with::

    mvtest simulate sample_data --seed 1 --preset small

Every file is compared byte for byte: all writers are deterministic (the MAT header's creation
time is replaced by fixed text, TDMS/UFF carry the run's simulated acquisition time, floats in
truth.json and campaign.toml are rounded to 12 significant digits).
"""

from __future__ import annotations

import json
from pathlib import Path

from mvtest.simulate import simulate_campaign

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "sample_data"
GENERATED = ("campaign.toml", "runs.csv", "truth.json")


def _generated_files(folder: Path) -> list[str]:
    names = [n for n in GENERATED if (folder / n).exists()]
    return names + sorted(f"raw/{p.name}" for p in (folder / "raw").iterdir())


def test_sample_data_is_what_its_command_writes(tmp_path):
    out = tmp_path / "sample_data"
    rig = ROOT / "configs" / "rig-paper.toml"
    summary = simulate_campaign(out, seed=1, preset="small", rig_config=rig)
    want, got = _generated_files(SAMPLE), _generated_files(out)
    assert got == want, "the committed sample_data has other files than the command writes"
    differ = [n for n in want if (SAMPLE / n).read_bytes() != (out / n).read_bytes()]
    assert differ == [], (
        f"{len(differ)} file(s) differ from a fresh `mvtest simulate sample_data --seed 1 "
        f"--preset small`: {differ[:5]}"
    )
    assert summary.n_runs == len(json.loads((SAMPLE / "truth.json").read_text())["runs"])


def test_sample_data_stays_small_and_is_a_loadable_campaign():
    from mvtest.io.manifest import load_manifest

    size = sum(p.stat().st_size for p in SAMPLE.rglob("*") if p.is_file())
    assert size <= 10 * 1024 * 1024
    campaign = load_manifest(SAMPLE / "campaign.toml")
    truth = json.loads((SAMPLE / "truth.json").read_text())
    assert sorted(s.meta.run_id for s in campaign.runs) == sorted(truth["runs"])
    for spec in campaign.runs:
        t = truth["runs"][spec.meta.run_id]
        assert (spec.meta.kind, spec.meta.system, spec.meta.configuration) == (
            t["kind"],
            t["system"],
            t["configuration"],
        )
        assert spec.meta.speed_rpm == t["speed_rpm"] and spec.meta.plane == t["plane"]
