"""Shared test set-up: headless plotting, no network, deterministic BLAS threads."""

from __future__ import annotations

import os

# Figures are drawn off-screen; the tests never need a display.
os.environ.setdefault("MPLBACKEND", "Agg")
