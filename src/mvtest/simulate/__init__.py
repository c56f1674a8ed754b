"""mvtest.simulate — a rig simulator that writes realistic campaigns with their ground truth.

``simulate_campaign(out_dir, seed=..., preset=...)`` writes raw files in the real formats
(TDMS, UFF58, MATLAB, CSV), the manifest (docs/manifest.md), a run table and ``truth.json``
from :mod:`mvtest.model` and a rig description (``configs/rig-*.toml``). See docs/simulator.md.
"""

from mvtest.simulate.campaign import (
    TRUTH_FORMAT,
    SimulationSummary,
    default_rig_path,
    simulate_campaign,
)
from mvtest.simulate.plan import PRESETS, RunPlan, campaign_plan
from mvtest.simulate.rig import RigConfig, load_rig_config, rig_config_from_dict

__all__ = [
    "PRESETS",
    "TRUTH_FORMAT",
    "RigConfig",
    "RunPlan",
    "SimulationSummary",
    "campaign_plan",
    "default_rig_path",
    "load_rig_config",
    "rig_config_from_dict",
    "simulate_campaign",
]
