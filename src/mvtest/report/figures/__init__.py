"""The report's figures, one builder per paper figure (Figs. 4, 7-9, 11-17).

Every builder takes the reduced results (and optionally the model) and returns
:class:`FigureResult` objects: the matplotlib figure, the tidy data it plots (written as CSV
beside the image, so the numbers behind every picture can be checked) and a status that is
``"ok"`` or ``"missing: <why>"``. A builder never raises for absent data: the report says what
is missing and goes on.

One module per figure family, named as the paper's figures are:

========================  ==============================================================
module                    figures
========================  ==============================================================
``figures.campbell``      Fig. 4, Campbell diagrams (grounded, coupled)
``figures.accel``         Fig. 7, accelerometer verification
``figures.noise``         Fig. 8, background noise; Fig. 9, minimum detectable force
``figures.detection``     Fig. 10, detectable force against other measurement systems
``figures.orbits``        Fig. 11, force tubes
``figures.trends``        against speed: rms and band rms of every load, harmonic orders
                          with their C·Ω² law, 1× orbit semi-axes (beside Fig. 11)
``figures.amplitude``     Figs. 12-13, 1× amplitude against speed
``figures.cascades``      Figs. 14-15, cascades
``figures.compare``       Figs. 16-17, flexible against rigid
``figures.sweeps``        run-ups and coast-downs: sweep against ladder, order tracks,
                          rpm–order and rpm–frequency maps (issue 12; none without sweeps)
``figures.common``        :class:`FigureResult`, :class:`ReportOptions`, shared helpers
========================  ==============================================================

Every public name stays importable from ``mvtest.report.figures``.
"""

from __future__ import annotations

from collections.abc import Callable

from mvtest.report.data import DamagedResult, ReducedResults
from mvtest.report.figures.accel import fig_accel
from mvtest.report.figures.amplitude import fig_amplitude
from mvtest.report.figures.campbell import fig_campbell
from mvtest.report.figures.cascades import fig_cascades
from mvtest.report.figures.common import (
    FigureResult,
    ReportOptions,
    _mean_by,
    _missing,
    _nearest_run,
    _num_or_nan,
    _preferred,
    _quantity_unit,
    _unit_scale,
    is_rigid,
)
from mvtest.report.figures.compare import cumulative_band_rms, fig_compare
from mvtest.report.figures.detection import (
    fig_detection_limit,
    load_detection_floors,
    rig_detection_curve,
)
from mvtest.report.figures.noise import fig_min_detectable, fig_noise
from mvtest.report.figures.orbits import fig_force_tubes, orbit_points
from mvtest.report.figures.sweeps import fig_sweep_ladder, fig_sweep_maps, fig_sweep_orders
from mvtest.report.figures.trends import (
    fig_harmonic_orders,
    fig_orbit_axes,
    fig_rms_speed,
    harmonic_law,
)
from mvtest.report.modelctx import ModelContext
from mvtest.report.style import plain_log_labels

__all__ = [
    "BUILDERS",
    "DRAW_FIRST",
    "FigureResult",
    "ReportOptions",
    "build_figures",
    "cumulative_band_rms",
    "fig_accel",
    "fig_amplitude",
    "fig_campbell",
    "fig_cascades",
    "fig_compare",
    "fig_detection_limit",
    "fig_harmonic_orders",
    "fig_orbit_axes",
    "fig_rms_speed",
    "fig_sweep_ladder",
    "fig_sweep_maps",
    "fig_sweep_orders",
    "harmonic_law",
    "load_detection_floors",
    "rig_detection_curve",
    "fig_force_tubes",
    "fig_min_detectable",
    "fig_noise",
    "is_rigid",
    "orbit_points",
]
# the helpers some tests reach for, kept at their old address
_HELPERS = (_mean_by, _missing, _nearest_run, _num_or_nan, _preferred, _quantity_unit, _unit_scale)

#: The figure builders in the paper's order.
BUILDERS: tuple[
    Callable[[ReducedResults, ModelContext | None, ReportOptions], list[FigureResult]], ...
] = (
    fig_campbell,
    fig_accel,
    fig_noise,
    fig_min_detectable,
    fig_detection_limit,
    fig_force_tubes,
    fig_orbit_axes,
    fig_amplitude,
    fig_cascades,
    fig_compare,
    fig_rms_speed,
    fig_harmonic_orders,
    fig_sweep_ladder,
    fig_sweep_orders,
    fig_sweep_maps,
)


#: The builders that draw the identified model (``model.identified``): run after the others.
NEEDS_IDENTIFIED: frozenset[Callable[..., list[FigureResult]]] = frozenset(
    {fig_campbell, fig_amplitude}
)


#: Builders whose figures cost the most to draw (rpm maps, cascades, trends against speed),
#: run first: figures are drawn as soon as they are built (:class:`mvtest.report.render.
#: FigureDrawers`), so the costliest are under way while the others are still being built.
DRAW_FIRST: tuple[Callable[..., list[FigureResult]], ...] = (
    fig_sweep_maps,
    fig_cascades,
    fig_rms_speed,
    fig_sweep_orders,
    fig_sweep_ladder,
    fig_harmonic_orders,
)


def build_figures(
    r: ReducedResults,
    model: ModelContext | None,
    opts: ReportOptions,
    on_built: Callable[[list[FigureResult]], None] | None = None,
) -> list[FigureResult]:
    """Run every builder; the figures in the paper's order.

    The builders that draw the identified model (:data:`NEEDS_IDENTIFIED`) run last, so an
    identified config still being written (``mvtest pipeline`` identifies in a child process
    meanwhile, :meth:`~mvtest.report.modelctx.ModelContext.with_identified`) is waited for
    as late as possible. Only the order of execution changes: the figures are returned in
    :data:`BUILDERS`' order, and each is the same whichever ran first (a builder reads the
    results and the model, and writes nothing another builder reads).

    The others run in :data:`DRAW_FIRST`'s order first, then in :data:`BUILDERS`' order.

    A builder that meets a damaged result file runs again without it (the file is then
    absent, :meth:`~mvtest.report.data.ReducedResults.result`): its figures say what is
    missing, the other figures are drawn, and the damage is in ``r.damaged``.

    ``on_built`` is called with each builder's figures as soon as they are built (in the
    order of execution), ready to be drawn.
    """
    built: dict[int, list[FigureResult]] = {}
    first = {b: k for k, b in enumerate(DRAW_FIRST)}
    order = sorted(
        range(len(BUILDERS)),
        key=lambda i: (BUILDERS[i] in NEEDS_IDENTIFIED, first.get(BUILDERS[i], len(first)), i),
    )
    for i in order:
        b = BUILDERS[i]
        while True:
            seen = len(r.damaged)
            try:
                figs = b(r, model, opts)
            except DamagedResult:
                if len(r.damaged) > seen:
                    continue  # one more key hidden: bounded by the number of results
                raise
            break
        for f in figs:
            if f.figure is not None:  # before any draw: every copy of a figure reads the same
                plain_log_labels(f.figure)
        built[i] = figs
        if on_built is not None:
            on_built(figs)
    return [f for i in range(len(BUILDERS)) for f in built[i]]
