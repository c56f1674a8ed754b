"""Drawing the report's figures to files: once per output, in parallel when it pays.

Drawing is what a report costs (a figure's layout, ticks and text are computed on every
draw), so each figure is drawn as few times as its outputs need: the PNG at
:data:`~mvtest.report.style.DPI_FILE` first (it fixes the constrained layout, which is then
frozen), the SVG/PDF copies only when asked for, and the PNG reused for the HTML (its bytes,
base64) and for the page of ``report_figures.pdf`` (its image data, as it is:
:mod:`mvtest.report.rasterpdf`).

With ``jobs > 1`` the figures are drawn by forked worker processes
(:class:`FigureDrawers`) while they are still being built: the figures are built in the parent
(the report's summary keeps them), the costliest builders first, and each batch is handed to
the workers as soon as it is built; a worker knows the figures built before its fork, so a
task is only an index and no figure is pickled. While the parent builds, ``jobs − 1`` workers
draw, then ``jobs``. A figure's outputs depend only on the figure, never on which process drew
it or when, so the files are the same for any ``jobs``; results are gathered by figure. Where
``fork`` is unavailable (Windows), or inside a daemonic worker (which may not have children),
drawing is serial.
"""

from __future__ import annotations

import base64
import contextlib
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
from mvtest.report.style import DPI_EMBED, DPI_FILE, figure_bytes, freeze_layout, lay_out


class FigureWorkerError(RuntimeError):
    """A figure-drawing worker process died before it handed over its drawings.

    Killed (a signal, the out-of-memory killer) or crashed below Python: the CLI reports it
    as an internal error (exit code 5, one line naming the crash log), as the pipeline's
    identify child (:class:`mvtest.pipeline.IdentifyProcessError`).
    """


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


@dataclass(frozen=True)
class Drawing:
    """Everything drawn of one figure, before anything is written (:func:`draw_figure`).

    Attributes
    ----------
    png : bytes
        The PNG at :data:`~mvtest.report.style.DPI_FILE`.
    page : tuple of (int, int, int, bytes)
        As :attr:`Rendered.page`.
    copies : dict of str to bytes
        The other formats asked for (``svg``, ``pdf``): each file's bytes.
    embed_png : bytes or None
        The HTML's PNG at :data:`~mvtest.report.style.DPI_EMBED` when ``png`` was not asked
        for (else the HTML takes ``png``).
    doc_drawing : bytes or None
        :func:`mvtest.report.pdfdoc.figure_page_drawing` (the figure's vector page of
        ``report.pdf`` without its caption and foot), when asked for and the figure can be
        vector.
    axes_positions : tuple
        As :attr:`Rendered.axes_positions`.
    """

    png: bytes
    page: tuple[int, int, int, bytes]
    copies: dict[str, bytes]
    embed_png: bytes | None
    doc_drawing: bytes | None
    axes_positions: tuple[tuple[float, float, float, float], ...]


def draw_figure(f: FigureResult, fmts: tuple[str, ...], vector_page: bool = False) -> Drawing:
    """Draw one figure for every output, in memory: :class:`Drawing`.

    The figure is laid out once at DPI_FILE (:func:`~mvtest.report.style.lay_out`) and the
    layout frozen, so the PNG is one draw and the other outputs reuse the layout, its vector
    page of ``report.pdf`` (``vector_page``) included.
    """
    from mvtest.report.pdfdoc import figure_page_drawing

    fig = f.figure
    lay_out(fig, DPI_FILE)  # the layout, then one draw (not savefig's two)
    png, page = _draw_png(fig, DPI_FILE)
    freeze_layout(fig)
    # before the document's page moves the axes about (it puts them back)
    positions = tuple(tuple(float(v) for v in ax.get_position().extents) for ax in fig.axes)
    copies = {fmt: figure_bytes(fig, fmt) for fmt in fmts if fmt != "png"}
    embed = None if "png" in fmts else _draw_png(fig, DPI_EMBED)[0]
    doc_drawing = figure_page_drawing(fig) if vector_page else None
    return Drawing(png, page, copies, embed, doc_drawing, positions)


def write_drawing(
    f: FigureResult, d: Drawing, fig_dir: Path, fmts: tuple[str, ...], document: Any = None
) -> Rendered:
    """Write a figure's files from its :class:`Drawing` and make its page of ``document``."""
    files: list[str] = []
    for fmt in fmts:
        path = fig_dir / f"{f.id}.{fmt}"
        path.write_bytes(d.png if fmt == "png" else d.copies[fmt])
        files.append(str(path))
    b64 = base64.b64encode(d.png if d.embed_png is None else d.embed_png).decode("ascii")
    # the drawing was made for the document's kind of page (None: the page shows the pixels)
    doc_page = document.draw_figure(f.id, d.page, d.doc_drawing) if document is not None else None
    return Rendered(tuple(files), b64, d.page, doc_page, d.axes_positions)


def render_figure(
    f: FigureResult, fig_dir: Path, fmts: tuple[str, ...], document: Any = None
) -> Rendered:
    """Draw one figure to ``fig_dir/<id>.<fmt>`` for ``fmts``, and its HTML and PDF images.

    :func:`draw_figure`, then :func:`write_drawing`: the figure's page of ``document`` (a
    :class:`mvtest.report.pdfdoc.DocumentPages`) reuses the PNG's layout.
    """
    vector = document is not None and document.vector
    return write_drawing(f, draw_figure(f, fmts, vector), fig_dir, fmts, document)


def _can_fork() -> bool:
    return "fork" in mp.get_all_start_methods() and not mp.current_process().daemon


def can_draw_in_workers(jobs: int | None) -> bool:
    """Whether :class:`FigureDrawers` would draw in worker processes for ``jobs``."""
    n = default_jobs() if jobs is None else max(1, int(jobs))
    return n > 1 and _can_fork()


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
        Called with ``"figure <id>"`` as each figure is done, in the figures' order.
    document : mvtest.report.pdfdoc.DocumentPages, optional
        Also draw each figure's page of ``report.pdf`` (``Rendered.doc_page``), right after
        its PNG (the layout then frozen), in the same process.
    meanwhile : callable, optional
        Work of this process done while the workers draw (the text pages of the document,
        the CSVs); called once, after the figures are drawn when
        drawing is serial (as the workers', the parent's figures are then not drawn yet).
    """
    say = progress or (lambda _msg: None)
    todo = [i for i, f in enumerate(figures) if f.ok and f.figure is not None]
    if len(todo) > 1 and can_draw_in_workers(jobs):
        drawers = FigureDrawers(fmts, jobs, vector_page=document is not None and document.vector)
        try:
            drawers.add(figures)
            return drawers.finish(fig_dir, document, progress=say, meanwhile=meanwhile)
        finally:
            drawers.close()
    out: dict[str, Rendered] = {}
    for i in todo:
        out[figures[i].id] = render_figure(figures[i], fig_dir, fmts, document)
        say(f"figure {figures[i].id}")
    if meanwhile is not None:  # after: the figures are drawn before anything reads them
        meanwhile()
    return out


def _draw_cost(f: FigureResult) -> int:
    """A figure's drawing cost, taken as its number of axes.

    On the sample report a figure's layout and draw take ~0.1–0.2 s per axes (an 8-axes rpm
    map ~1 s, a one-axes spectrum ~0.15 s).
    """
    return len(f.figure.axes)


@dataclass
class _Worker:
    proc: Any
    conn: Any
    seen: int  # the figures this worker knows: those built before it was forked
    inflight: list[int]
    stopping: bool = False


def _draw_worker(conn, figures, fmts, vector_page, others) -> None:  # noqa: ANN001
    """A drawing process: draws the figures it is sent (indices), keeps the drawings.

    ``figures`` is the parent's list as it was at the fork. Each figure drawn is reported
    (``("done", i)``, a few bytes: the parent, which may be building figures meanwhile, is
    never made to read a drawing before it wants to); sent ``None``, the process hands over
    every drawing at once and ends.
    """
    for c in others:  # the parent's ends of the older workers' pipes: theirs alone
        c.close()
    held: dict[int, Drawing] = {}
    i = -1
    try:
        while True:
            i = conn.recv()
            if i is None:
                break
            held[i] = draw_figure(figures[i], fmts, vector_page)
            conn.send(("done", i))
        conn.send(("drawn", held))
    except (EOFError, BrokenPipeError, KeyboardInterrupt):
        return  # the parent is gone or interrupted: nothing to hand over
    except BaseException as exc:  # a bug: the parent raises it, as a pool would
        try:
            conn.send(("error", i, exc))
        except (EOFError, OSError):
            return  # the parent is gone
        except Exception:  # not picklable: its text
            with contextlib.suppress(OSError):
                conn.send(("error", i, RuntimeError(f"{type(exc).__name__}: {exc}")))


class FigureDrawers:
    """Worker processes drawing the report's figures while they are still being built.

    The figures are built in this process (the report's summary keeps them) and drawn by
    forked workers (:func:`draw_figure`: PNG, copies, the vector page of ``report.pdf``
    without its caption), each of which knows the figures built before it was forked. So
    the drawing starts with the first figures built, instead of after the last: while this
    process builds, ``jobs − 1`` workers draw; once :meth:`finish` is called, ``jobs``. A
    worker that has drawn every figure it knows ends, and a new one is forked that knows
    the figures built since. Each worker gets the costliest figures it knows first
    (by axes), a few at a time.

    The drawings depend only on the figure, never on which process drew it or when, so the
    report is the same for any ``jobs`` (tests/test_report_render.py compares the bytes).
    """

    #: Figures handed to a worker ahead: it never waits for this process to hand it the next
    #: one while this process builds a figure or writes the CSVs.
    AHEAD = 2

    def __init__(self, fmts: tuple[str, ...], jobs: int | None, *, vector_page: bool) -> None:
        self.fmts = fmts
        self.n = default_jobs() if jobs is None else max(1, int(jobs))
        self.vector_page = vector_page
        self._figures: list[FigureResult] = []
        self._todo: list[int] = []  # drawable figures not handed out yet
        self._drawable: list[int] = []
        self._workers: list[_Worker] = []
        self._done: set[int] = set()
        self._drawn: dict[int, Drawing] = {}
        self._building = True

    def add(self, figures: Sequence[FigureResult]) -> None:
        """Figures just built (before any draw): drawn from now on."""
        for f in figures:
            i = len(self._figures)
            self._figures.append(f)
            if f.ok and f.figure is not None:
                self._todo.append(i)
                self._drawable.append(i)
        self._pump(block=False)
        self._spawn()

    def finish(
        self,
        fig_dir: Path,
        document: Any = None,
        *,
        progress: Callable[[str], None] | None = None,
        meanwhile: Callable[[], None] | None = None,
    ) -> dict[str, Rendered]:
        """Every figure added drawn and written: ``{id: Rendered}`` in the figures' order.

        As :func:`render_figures`: ``fig_dir`` gets the files, ``document`` each figure's
        page, ``meanwhile`` runs while the workers draw, ``progress`` gets
        ``"figure <id>"`` in the figures' order.
        """
        say = progress or (lambda _msg: None)
        self._building = False
        self._spawn()
        if meanwhile is not None:
            meanwhile()
        told = 0
        while True:
            while told < len(self._drawable) and self._drawable[told] in self._done:
                say(f"figure {self._figures[self._drawable[told]].id}")
                told += 1
            if not self._workers and not self._todo:
                break
            self._pump(block=True)
            self._spawn()
        return {
            self._figures[i].id: write_drawing(
                self._figures[i], self._drawn[i], fig_dir, self.fmts, document
            )
            for i in self._drawable
        }

    def close(self) -> None:
        """Stop and reap every worker (after :meth:`finish`, none is left)."""
        workers, self._workers = self._workers, []
        for w in workers:
            if w.proc.is_alive():
                w.proc.terminate()
        for w in workers:
            w.proc.join(5.0)
            if w.proc.is_alive():
                w.proc.kill()
                w.proc.join()
            w.conn.close()

    # ------------------------------------------------------------------------------------
    def _spawn(self) -> None:
        """Fork workers while fewer are drawing than allowed and figures wait."""
        allowed = max(1, self.n - 1) if self._building else self.n
        while self._todo and sum(not w.stopping for w in self._workers) < allowed:
            parent_end, child_end = mp.Pipe()
            others = [w.conn for w in self._workers]
            with warnings.catch_warnings():
                # Python >= 3.12 warns that fork() in a multi-threaded process (BLAS
                # threads) may deadlock; the workers only draw with Agg, taking no such lock.
                warnings.simplefilter("ignore", DeprecationWarning)
                proc = mp.get_context("fork").Process(
                    target=_draw_worker,
                    args=(child_end, self._figures, self.fmts, self.vector_page, others),
                    name="mvtest-figures",
                    daemon=True,
                )
                proc.start()
            child_end.close()
            w = _Worker(proc, parent_end, len(self._figures), [])
            self._workers.append(w)
            self._assign(w)

    def _assign(self, w: _Worker) -> None:
        """Hand ``w`` figures it knows, the costliest first; stop it when it knows no more."""
        while len(w.inflight) < self.AHEAD:
            known = [i for i in self._todo if i < w.seen]
            if not known:
                break
            i = max(known, key=lambda k: (_draw_cost(self._figures[k]), -k))
            self._todo.remove(i)
            w.inflight.append(i)
            w.conn.send(i)
        if not w.inflight and not w.stopping:
            w.stopping = True  # it hands over its drawings and ends
            w.conn.send(None)

    def _pump(self, *, block: bool) -> None:
        """Take the workers' messages (waiting for one if ``block``)."""
        from multiprocessing.connection import wait

        if not self._workers:
            return
        by_conn = {w.conn: w for w in self._workers}
        for conn in wait(list(by_conn), timeout=None if block else 0):
            w = by_conn[conn]
            try:
                msg = conn.recv()
            except EOFError:
                msg = None
            if msg is None:  # ended without handing over its drawings
                w.proc.join(5.0)
                code = w.proc.exitcode
                ids = ", ".join(self._figures[i].id for i in w.inflight) or "no figure"
                self.close()
                raise FigureWorkerError(
                    f"a figure-drawing process ended unexpectedly (exit code {code}) "
                    f"while drawing {ids}"
                )
            kind = msg[0]
            if kind == "done":
                w.inflight.remove(msg[1])
                self._done.add(msg[1])
                self._assign(w)
            elif kind == "drawn":
                self._drawn.update(msg[1])
                w.proc.join()
                w.conn.close()
                self._workers.remove(w)
            else:  # "error": the worker's exception, raised here
                self.close()
                raise msg[2]
