"""Drawing the report's figures to files: once per output, in parallel when it pays.

Drawing is what a report costs (a figure's layout, ticks and text are computed on every
draw), so each figure is drawn as few times as its outputs need: the PNG at
:data:`~mvtest.report.style.DPI_FILE` first (it fixes the constrained layout, which is then
frozen), the SVG/PDF copies only when asked for, and the PNG reused for the HTML (its bytes,
base64) and for the page of ``report_figures.pdf`` (its image data, as it is:
:mod:`mvtest.report.rasterpdf`).

With ``jobs > 1`` the figures are drawn by a pool of forked worker processes: the figures
are built once in the parent (the report's summary keeps them) and each worker draws the ones
it is handed. A figure's outputs depend only on the figure, never on which process drew it or
in which order, so the files are the same for any ``jobs``; results are gathered by figure.
Where ``fork`` is unavailable (Windows), or inside a daemonic worker (which may not have
children), drawing is serial.
"""

from __future__ import annotations

import base64
import io
import multiprocessing as mp
import os
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mvtest.report.figures import FigureResult
from mvtest.report.rasterpdf import image_png, rgb_image_data
from mvtest.report.style import DPI_EMBED, DPI_FILE, freeze_layout, lay_out, save_figure


@dataclass(frozen=True)
class Rendered:
    """What drawing one figure produced.

    Attributes
    ----------
    files : tuple of str
        Image files written (``<id>.png|svg|pdf`` in the formats asked for).
    png_b64 : str
        The PNG embedded in the HTML (base64): the ``<id>.png`` file's bytes when ``png``
        was asked for, else a PNG at :data:`~mvtest.report.style.DPI_EMBED`.
    page : tuple of (int, int, int, bytes)
        ``(width_px, height_px, dpi, data)``: the figure's page of the combined PDF, the
        pixels of its :data:`~mvtest.report.style.DPI_FILE` PNG on white; ``data`` the RGB
        rows as a PNG holds them (:func:`mvtest.report.rasterpdf.rgb_image_data`), most
        often the PNG's own image data.
    doc_page : bytes or None
        The figure's page of ``report.pdf`` (a one-page PDF), when a document was given.
    axes_positions : tuple of (float, float, float, float)
        ``ax.get_position().extents`` (figure fractions: x0, y0, x1, y1) of each of the
        figure's axes, in ``fig.axes`` order, as laid out for the PNG: the interactive copy
        places its axes there (:func:`mvtest.report.interactive.build_interactive`) without
        laying the figure out again in the process that drew none of it.
    """

    files: tuple[str, ...]
    png_b64: str
    page: tuple[int, int, int, bytes]
    doc_page: bytes | None = None
    axes_positions: tuple[tuple[float, float, float, float], ...] = ()


def default_jobs() -> int:
    """Worker processes for drawing when none is asked for: 2, or 1 on a single core."""
    return max(1, min(2, os.cpu_count() or 1))


def _rgba_png(rgba: np.ndarray, dpi: float) -> bytes:
    """A PNG of ``rgba`` (height, width, 4) uint8 as ``savefig(format="png")`` writes it.

    Pillow, its default compression, matplotlib's dpi and the ``Software`` text of
    :func:`mvtest.report.style.save_figure`.
    """
    from PIL import Image, PngImagePlugin  # matplotlib's own dependency

    info = PngImagePlugin.PngInfo()
    info.add_text("Software", "mvtest report")
    image = Image.frombuffer("RGBA", (rgba.shape[1], rgba.shape[0]), rgba, "raw", "RGBA", 0, 1)
    buf = io.BytesIO()
    image.save(buf, format="png", pnginfo=info, dpi=(dpi, dpi))
    return buf.getvalue()


def _draw_png(fig, dpi: float) -> tuple[bytes, tuple[int, int, int, bytes]]:  # noqa: ANN001
    """Draw ``fig`` at ``dpi``: its PNG, and its page of the PDFs (see :class:`Rendered`).

    A report figure is opaque, so its PNG is RGB (the pixels matplotlib's RGBA PNG holds, the
    alpha channel all 255 left out; :func:`mvtest.report.rasterpdf.image_png`), and the PNG's
    own image data is the page's image (:func:`mvtest.report.rasterpdf.rgb_image_data`: no
    second compression). A figure with transparent pixels keeps an RGBA PNG (Pillow); its
    page is the pixels composited on white.
    """
    raw = io.BytesIO()
    fig.savefig(raw, format="rgba", dpi=dpi)  # the draw a PNG would make, pixels only
    rgba = np.asarray(fig.canvas.buffer_rgba())
    if rgba.nbytes != raw.tell():  # the canvas holds another size: never after that draw
        raise RuntimeError(f"canvas {rgba.shape} is not the figure drawn at {dpi} dpi")
    alpha = rgba[..., 3:4]
    h, w = rgba.shape[:2]
    if alpha.min() == 255:
        data = rgb_image_data(rgba[..., :3])  # the PNG's image data and the page's image
        return image_png(w, h, data, dpi, {"Software": "mvtest report"}), (w, h, int(dpi), data)
    png = _rgba_png(np.ascontiguousarray(rgba), dpi)
    a = alpha.astype(np.uint16)  # "over" a white page, rounded
    rgb = ((rgba[..., :3] * a + 255 * (255 - a) + 127) // 255).astype(np.uint8)
    return png, (w, h, int(dpi), rgb_image_data(rgb))


def render_figure(
    f: FigureResult, fig_dir: Path, fmts: tuple[str, ...], document: Any = None
) -> Rendered:
    """Draw one figure to ``fig_dir/<id>.<fmt>`` for ``fmts``, and its HTML and PDF images.

    The figure is laid out once at DPI_FILE (:func:`~mvtest.report.style.lay_out`) and the
    layout frozen, so the PNG (in memory when ``png`` is not a format asked for) is one draw
    and the other outputs reuse the layout, its page of ``document`` (a
    :class:`mvtest.report.pdfdoc.DocumentPages`) included.
    """
    fig = f.figure
    lay_out(fig, DPI_FILE)  # the layout, then one draw (not savefig's two)
    png, page = _draw_png(fig, DPI_FILE)
    freeze_layout(fig)
    # before the document's page moves the axes about (it puts them back)
    positions = tuple(tuple(float(v) for v in ax.get_position().extents) for ax in fig.axes)
    files: list[str] = []
    for fmt in fmts:
        path = fig_dir / f"{f.id}.{fmt}"
        if fmt == "png":
            path.write_bytes(png)
        else:
            save_figure(fig, fig_dir / f.id, (fmt,))
        files.append(str(path))
    if "png" in fmts:
        b64 = base64.b64encode(png).decode("ascii")
    else:
        b64 = base64.b64encode(_draw_png(fig, DPI_EMBED)[0]).decode("ascii")
    doc_page = document.draw_figure(f.id, page) if document is not None else None
    return Rendered(tuple(files), b64, page, doc_page, positions)


# The work of a pool: set in the parent just before the workers are forked (they inherit it),
# so a task is only an index and no figure is pickled.
_TASK: tuple[Sequence[FigureResult], Path, tuple[str, ...], Any] | None = None


def _render_index(i: int) -> tuple[int, Rendered]:
    assert _TASK is not None  # set by render_figures before forking
    figures, fig_dir, fmts, document = _TASK
    return i, render_figure(figures[i], fig_dir, fmts, document)


def _can_fork() -> bool:
    return "fork" in mp.get_all_start_methods() and not mp.current_process().daemon


def render_figures(
    figures: Sequence[FigureResult],
    fig_dir: Path,
    fmts: tuple[str, ...],
    *,
    jobs: int | None = None,
    progress: Callable[[str], None] | None = None,
    document: Any = None,
    meanwhile: Callable[[], None] | None = None,
) -> dict[str, Rendered]:
    """Draw every produced figure; ``{id: Rendered}``, the same for any ``jobs``.

    Parameters
    ----------
    figures : sequence of FigureResult
        The report's figures (missing ones are skipped).
    fig_dir : Path
        Where the image files go (must exist).
    fmts : tuple of str
        Per-figure formats (``png``, ``svg``, ``pdf``).
    jobs : int, optional
        Worker processes; default :func:`default_jobs`. 1 draws in this process.
    progress : callable, optional
        Called with ``"figure <id>"`` as each figure is done: in the figures' order when
        drawing is serial, in the order they are handed out (costliest first) when parallel;
        the same order on every run.
    document : mvtest.report.pdfdoc.DocumentPages, optional
        Also draw each figure's page of ``report.pdf`` (``Rendered.doc_page``), right after
        its PNG (the layout then frozen), in the same process.
    meanwhile : callable, optional
        Work of this process done while the workers draw (the text pages of the document,
        the CSVs); called once, after the figures are drawn when
        drawing is serial (as the workers', the parent's figures are then not drawn yet).
    """
    global _TASK
    say = progress or (lambda _msg: None)
    todo = [i for i, f in enumerate(figures) if f.ok and f.figure is not None]
    n = default_jobs() if jobs is None else max(1, int(jobs))
    n = min(n, len(todo))
    out: dict[str, Rendered] = {}
    if n <= 1 or not _can_fork():
        for i in todo:
            out[figures[i].id] = render_figure(figures[i], fig_dir, fmts, document)
            say(f"figure {figures[i].id}")
        if meanwhile is not None:  # after: the figures are drawn before anything reads them
            meanwhile()
        return out
    _TASK = (figures, fig_dir, fmts, document)
    try:
        with warnings.catch_warnings():
            # Python >= 3.12 warns that fork() in a multi-threaded process (BLAS threads) may
            # deadlock; the workers only draw with Agg and write files, taking no such lock.
            warnings.simplefilter("ignore", DeprecationWarning)
            pool = mp.get_context("fork").Pool(n)
        with pool:
            # chunks of one, the costliest first: the figures' costs differ tenfold, and a
            # big one handed out last would be drawn alone while the other worker idles.
            # Taken back in that order (imap: a worker that is done takes the next figure
            # at once either way), so the progress messages come in the same order each run
            results = pool.imap(_render_index, _costliest_first(figures, todo))
            if meanwhile is not None:
                meanwhile()
            done: dict[int, Rendered] = {}
            for i, rendered in results:
                done[i] = rendered
                say(f"figure {figures[i].id}")
    finally:
        _TASK = None
    return {figures[i].id: done[i] for i in todo}  # in the figures' order, as serial


def _costliest_first(figures: Sequence[FigureResult], todo: list[int]) -> list[int]:
    """``todo`` by a figure's drawing cost, largest first (ties in the figures' order).

    The cost is taken as its number of axes: on the sample report a figure's layout and
    draw take ~0.1–0.2 s per axes (an 8-axes rpm map ~1 s, a one-axes spectrum ~0.15 s).
    """
    return sorted(todo, key=lambda i: -len(figures[i].figure.axes))
