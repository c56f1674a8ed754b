"""mvtest.reduce: runs from the store → interface loads, spectra, harmonics → campaign tables.

Entry point :func:`reduce_store` (``mvtest reduce``); per run :func:`reduce_run`; loads of an
in-memory run :func:`run_loads`. The tables' contract is docs/reduced.md.
"""

from mvtest.reduce.loads import LoadRecipe, RunLoads, make_recipe, run_loads
from mvtest.reduce.per_run import RunResult, reduce_run
from mvtest.reduce.pipeline import ReduceSummary, reduce_store
from mvtest.reduce.settings import ReduceSettings, parse_band, parse_orders

__all__ = [
    "LoadRecipe",
    "ReduceSettings",
    "ReduceSummary",
    "RunLoads",
    "RunResult",
    "make_recipe",
    "parse_band",
    "parse_orders",
    "reduce_run",
    "reduce_store",
    "run_loads",
]
