"""Figures drawn by worker processes while they are still being built (report.render).

:class:`~mvtest.report.render.FigureDrawers` forks workers that each know the figures built
before their fork. These tests check what the report relies on: the drawings are those of
drawing in this process, byte for byte, however the figures arrive; the progress comes in
the figures' order; a worker's error is raised here, a killed worker is one clear error, and
no worker is left behind in any case. (The figures' pages of ``report.pdf``, drawn by the
workers before the document is planned, are compared with the serial ones page by page in
tests/test_report_render.py.)
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal

import numpy as np
import pytest
from matplotlib.artist import Artist

from mvtest.report.figures import FigureResult
from mvtest.report.render import (
    FigureDrawers,
    FigureWorkerError,
    can_draw_in_workers,
    render_figure,
)
from mvtest.report.style import new_figure

pytestmark = pytest.mark.skipif(not can_draw_in_workers(2), reason="needs fork")


def _figure(k: int, n_axes: int = 1) -> FigureResult:
    fig = new_figure(4.0, 2.5)
    rng = np.random.default_rng(k)
    for j in range(n_axes):
        ax = fig.add_subplot(1, n_axes, j + 1)
        ax.plot(np.arange(50), rng.standard_normal(50), label=f"run {k}")
        ax.set_title(f"figure {k}.{j}")
        ax.set_xlabel("speed (rpm)")
    return FigureResult(id=f"f{k:02d}", section="test", title=f"Figure {k}", figure=fig)


def _live_children() -> list[int]:
    return [p.pid for p in mp.active_children() if p.name == "mvtest-figures"]


class _Explodes(Artist):
    """An artist whose draw raises (a bug in a figure), or kills its process."""

    def __init__(self, kill: bool) -> None:
        super().__init__()
        self.kill = kill

    def draw(self, renderer):  # noqa: ANN001
        if self.kill:
            os.kill(os.getpid(), signal.SIGKILL)
        raise ValueError("boom while drawing")


def test_drawings_in_batches_are_the_serial_ones_and_progress_is_in_order(tmp_path):
    figs = [_figure(k, n_axes=1 + k % 3) for k in range(7)]
    missing = FigureResult(id="gone", section="test", title="Missing", status="missing: no data")
    serial_dir, par_dir = tmp_path / "serial", tmp_path / "parallel"
    serial_dir.mkdir()
    par_dir.mkdir()
    # the same figures built twice: each copy is drawn once (a layout is frozen by its draw)
    twins = [_figure(k, n_axes=1 + k % 3) for k in range(7)]
    want = {f.id: render_figure(f, serial_dir, ("png", "svg")) for f in twins}
    said: list[str] = []
    drawers = FigureDrawers(("png", "svg"), 2, vector_page=True)
    try:
        # three batches: workers forked after the first know only it, later ones more
        drawers.add(figs[:2])
        drawers.add([missing, *figs[2:5]])
        drawers.add(figs[5:])
        got = drawers.finish(par_dir, progress=said.append)
    finally:
        drawers.close()
    assert list(got) == [f.id for f in figs]  # the figures' order, the missing one left out
    assert said == [f"figure {f.id}" for f in figs]
    for fid, r in got.items():
        w = want[fid]
        assert r.png_b64 == w.png_b64, fid
        assert r.page == w.page, fid
        assert r.axes_positions == w.axes_positions, fid
        for a, b in zip(r.files, w.files, strict=True):
            assert open(a, "rb").read() == open(b, "rb").read(), (fid, a)
    assert _live_children() == []


@pytest.mark.parametrize("kill", [False, True])
def test_a_failing_or_killed_worker_is_one_error_and_no_worker_is_left(tmp_path, kill):
    bad = _figure(9)
    bad.figure.axes[0].add_artist(_Explodes(kill))
    drawers = FigureDrawers(("png",), 2, vector_page=False)
    try:
        drawers.add([_figure(1), bad, _figure(2)])
        if kill:
            died = r"figure-drawing process ended unexpectedly .* f09"
            with pytest.raises(FigureWorkerError, match=died):
                drawers.finish(tmp_path)
        else:
            with pytest.raises(ValueError, match="boom while drawing"):
                drawers.finish(tmp_path)
    finally:
        drawers.close()
    assert _live_children() == []


def test_closing_before_finish_stops_every_worker(tmp_path):
    drawers = FigureDrawers(("png",), 2, vector_page=False)
    drawers.add([_figure(k, 3) for k in range(4)])
    assert _live_children(), "a worker draws while the figures are still being built"
    drawers.close()
    assert _live_children() == []
