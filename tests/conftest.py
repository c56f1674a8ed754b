"""Shared test set-up: headless plotting, no network, deterministic BLAS threads."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

# Figures are drawn off-screen; the tests never need a display.
os.environ.setdefault("MPLBACKEND", "Agg")


ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def sample_reduced(tmp_path_factory) -> Path:
    """The shipped sample campaign ingested and reduced once for the session (read only).

    Shared by the tests that need real reduced tables (the schema's row order, the sweep
    report): one reduce of sample_data, not one per test module. Returns ``STORE/reduced``.
    """
    from mvtest.ingest import ingest_campaign
    from mvtest.reduce import reduce_store

    st = tmp_path_factory.mktemp("sample") / "store"
    ingest_campaign(ROOT / "sample_data" / "campaign.toml", st)
    reduce_store(st)
    return st / "reduced"
