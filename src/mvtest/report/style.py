"""One look for every report figure, without touching matplotlib's global state.

Figures are created as :class:`matplotlib.figure.Figure` with an Agg canvas attached (no
``pyplot``, no ``matplotlib.use``), so importing the report never selects a backend for the
caller and figures are garbage-collected like ordinary objects.
"""

from __future__ import annotations

import io
import re
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import Formatter, LogFormatterMathtext

#: Colours by role, used the same way in every figure (colour-blind-safe Okabe-Ito set).
COLORS: dict[str, str] = {
    "model": "#0072B2",
    "model2": "#56B4E9",
    "test": "#D55E00",
    "test2": "#E69F00",
    "noise": "#7F7F7F",
    "flexible": "#0072B2",
    "rigid": "#D55E00",
    "critical": "#009E73",
    "order": "#CC79A7",
    "onex": "#000000",
}
#: Colours for a1..a4 (Fig. 7).
ACCEL_COLORS: tuple[str, ...] = ("#0072B2", "#D55E00", "#009E73", "#CC79A7")

FONT_SIZE = 9.0
DPI_FILE = 150
DPI_EMBED = 96


def new_figure(width_in: float = 8.0, height_in: float = 4.2) -> Figure:
    """A blank figure with an Agg canvas (the only way report code makes figures)."""
    fig = Figure(figsize=(width_in, height_in), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def style_axes(ax, xlabel: str, ylabel: str, title: str | None = None) -> None:  # noqa: ANN001
    """Labels (with units), grid and font sizes, the same on every axes."""
    ax.set_xlabel(xlabel, fontsize=FONT_SIZE)
    ax.set_ylabel(ylabel, fontsize=FONT_SIZE)
    flat = getattr(ax, "name", "") != "3d"
    if title:
        # On a 2-D axes the title is placed at the top of the axes (y = 1) once, instead of
        # matplotlib's automatic placement, which measures the axes' tick labels again on
        # every draw and every layout pass (~15 % of drawing a report figure). With the
        # ticks at the bottom, the automatic place is this one; a y-axis offset text that
        # would reach the title moves it after the layout (:func:`lay_out`). A 3-D axes
        # keeps the automatic placement (its title starts lower and is moved up).
        ax.set_title(title, fontsize=FONT_SIZE + 1, **({"y": 1.0} if flat else {}))
    ax.tick_params(labelsize=FONT_SIZE - 1)
    if flat:
        ax.grid(True, which="major", alpha=0.35, linewidth=0.6)
        ax.grid(True, which="minor", alpha=0.15, linewidth=0.4)


def legend(ax, *, ncol: int = 1, **kwargs) -> None:  # noqa: ANN001, ANN003
    """The axes' legend outside the axes, to their right (it never covers the data).

    Only when something is labelled (an empty legend box says nothing). The constrained
    layout makes room for it. ``kwargs`` go to :meth:`~matplotlib.axes.Axes.legend`.
    """
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        opts = {"loc": "upper left", "bbox_to_anchor": (1.02, 1.0), "borderaxespad": 0.0}
        opts.update(kwargs)
        ax.legend(fontsize=FONT_SIZE - 1, framealpha=0.85, ncol=ncol, **opts)


def figure_legend(fig: Figure, ncol: int = 2) -> None:
    """One legend for all the figure's axes, below them (multi-panel figures).

    Labels repeated across panels are shown once. Placed with the constrained layout's
    ``"outside lower center"`` so it never covers a panel.
    """
    seen: dict[str, object] = {}
    for ax in fig.axes:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            seen.setdefault(lab, h)
    if seen:
        fig.legend(
            list(seen.values()),
            list(seen),
            loc="outside lower center",
            ncol=ncol,
            fontsize=FONT_SIZE - 1,
            framealpha=0.85,
        )


#: Exponent digits and sign as Unicode superscripts.
_SUPERSCRIPT = str.maketrans("0123456789-", "⁰¹²³⁴⁵⁶⁷⁸⁹⁻")
_EXPONENT = re.compile(r"\^\{(-?[0-9]+)\}")


def plain_label(label: str) -> str:
    r"""A log tick label written as matplotlib's mathtext, as plain text.

    ``$\mathdefault{10^{-3}}$`` → ``10⁻³``, ``$\mathdefault{2\times10^{3}}$`` →
    ``2×10³``, ``$\mathdefault{1}$`` → ``1``; anything else is returned as it is.
    """
    if not (label.startswith("$\\mathdefault{") and label.endswith("}$")):
        return label
    body = label[len("$\\mathdefault{") : -2].replace("\\times", "×")
    body = _EXPONENT.sub(lambda m: m.group(1).translate(_SUPERSCRIPT), body)
    # what is left must be plain (a non-decade exponent such as ^{2.50} stays mathtext)
    return body.replace("-", "\N{MINUS SIGN}") if not re.search(r"[\\^{}$]", body) else label


class PlainLogLabels(Formatter):
    """A log axis' tick labels as plain text (``10⁻³``), not mathtext (``$10^{-3}$``).

    Wraps the axis' own formatter (which keeps choosing which ticks are labelled) and
    rewrites each label with :func:`plain_label`. The labels read the same; parsing
    mathtext was ~7 % of drawing a report figure, as matplotlib's parse cache (50 entries)
    holds fewer labels than a report draws.

    Parameters
    ----------
    inner : matplotlib.ticker.Formatter
        The axis' formatter (a :class:`~matplotlib.ticker.LogFormatterMathtext`).
    """

    def __init__(self, inner: Formatter) -> None:
        self.inner = inner

    def __call__(self, x: float, pos: int | None = None) -> str:
        """The label of the tick at ``x``."""
        return plain_label(self.inner(x, pos))

    def set_locs(self, locs) -> None:  # noqa: ANN001
        """The ticks' locations, passed on (which ticks are labelled depends on them)."""
        self.inner.set_locs(locs)

    def format_data(self, value: float) -> str:
        """The full-precision label of ``value``."""
        return plain_label(self.inner.format_data(value))

    def format_data_short(self, value: float) -> str:
        """The short label of ``value`` (a cursor's read-out)."""
        return self.inner.format_data_short(value)


def plain_log_labels(fig: Figure) -> None:
    """Give every log axis of ``fig`` (colour bars included) :class:`PlainLogLabels`."""
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis, getattr(ax, "zaxis", None)):
            if axis is None:
                continue
            for get, put in (
                (axis.get_major_formatter, axis.set_major_formatter),
                (axis.get_minor_formatter, axis.set_minor_formatter),
            ):
                fmt = get()
                if isinstance(fmt, LogFormatterMathtext):
                    put(PlainLogLabels(fmt))


def freeze_layout(fig: Figure) -> None:
    """Keep the current (constrained) layout and stop recomputing it on every draw.

    The constrained layout costs about half of each draw; once a figure has been saved (which
    lays it out), its axes positions are final, so further outputs (PDF page, embedded PNG)
    reuse them. Call only after the figure has been drawn once.
    """
    if fig.get_layout_engine() is not None:
        _drop_layout_engine(fig)


def _drop_layout_engine(fig: Figure) -> None:
    """No layout engine at all, not even matplotlib's ``"none"`` placeholder.

    ``savefig`` of a figure with any layout engine, the placeholder included, draws it twice
    (a dry draw for the layout, then the real one); without one it draws once. With the
    layout already done the dry draw changes nothing (the bytes are the same).
    """
    import matplotlib as mpl

    if mpl.rcParams["figure.autolayout"] or mpl.rcParams["figure.constrained_layout.use"]:
        fig.set_layout_engine("none")  # None would mean the rc's layout: keep the placeholder
    else:
        fig.set_layout_engine(None)


def lay_out(fig: Figure, dpi: float) -> None:
    """Run the figure's (constrained) layout once at ``dpi`` and freeze it.

    ``savefig`` of a figure with a layout engine draws it twice: a dry draw that runs the
    layout, then the real one. Laid out here first, at the dpi of the file to come (text
    extents are measured in pixels), and the engine dropped, the ``savefig`` that follows
    draws once and writes the same pixels (tests/test_report_render.py compares the bytes);
    so does every later output of the figure.
    """
    if run_layout(fig, dpi):
        moved = _clear_titles(fig, dpi, fig.axes)
        if moved:  # the layout makes room for the titles moved, which are then placed again
            run_layout(fig, dpi)
            for ax in moved:
                ax.title.set_y(1.0)
            _clear_titles(fig, dpi, moved)
        _drop_layout_engine(fig)


def _clear_titles(fig: Figure, dpi: float, axes: list) -> list:
    """Move each fixed (``y = 1``) 2-D title of ``axes`` above what reaches it; those moved.

    What matplotlib's automatic placement would avoid, for a report axes (ticks at the
    bottom): the y axis' offset text (``1e-7``, ``+3e3``) where it meets the title, and the
    x axis' tick labels or label when they are at the top. The title's lower edge is put at
    their top, as matplotlib does. Measured at ``dpi`` (text extents are in pixels), after
    the layout has placed the axes and their ticks.
    """
    moved = []
    dpi0 = fig.dpi
    fig.dpi = dpi
    try:
        renderer = fig.canvas.get_renderer()
        for ax in axes:
            title = ax.title
            if getattr(ax, "name", "") == "3d" or not title.get_text():
                continue
            if title.get_position()[1] != 1.0:  # placed by matplotlib, or by hand
                continue
            top = -np.inf
            xaxis = ax.xaxis
            if xaxis.get_ticks_position() in ("top", "unknown") or (
                xaxis.get_label_position() == "top"
            ):
                bb = xaxis.get_tightbbox(renderer)
                if bb is not None:
                    top = bb.ymax
            offset = ax.yaxis.offsetText  # its text set by the layout's tick update
            if offset.get_visible() and offset.get_text():
                ax.yaxis.get_tightbbox(renderer)  # the offset text placed where it is drawn
                bb = offset.get_window_extent(renderer)
                if bb.overlaps(title.get_window_extent(renderer)):
                    top = max(top, bb.ymax)
            low = title.get_window_extent(renderer).ymin
            if np.isfinite(top) and low < top:
                _, y = ax.transAxes.inverted().transform((0.0, 1.0 * ax.bbox.ymax + top - low))
                title.set_y(float(y))
                moved.append(ax)
    finally:
        fig.dpi = dpi0
    return moved


def run_layout(fig: Figure, dpi: float) -> bool:
    """Run the figure's layout engine once at ``dpi``, keeping the engine; False if none.

    Text extents are measured in pixels, so the layout is that of a draw at ``dpi``.
    """
    engine = fig.get_layout_engine()
    if engine is None:
        return False
    dpi0 = fig.dpi
    fig.dpi = dpi
    try:
        engine.execute(fig)
    finally:
        fig.dpi = dpi0
    return True


def save_figure(fig: Figure, stem: Path, formats: tuple[str, ...]) -> list[Path]:
    """Write ``fig`` as ``stem.<fmt>`` for each format; returns the paths written."""
    out: list[Path] = []
    for fmt in formats:
        path = stem.with_suffix(f".{fmt}")
        path.write_bytes(figure_bytes(fig, fmt))
        out.append(path)
    return out


def figure_bytes(fig: Figure, fmt: str) -> bytes:
    """``fig`` as a ``fmt`` file's bytes (PNG at :data:`DPI_FILE`; fixed metadata).

    The same figure gives the same bytes: no date, and an SVG's element ids hashed with a
    fixed salt (matplotlib salts them with a random UUID unless ``svg.hashsalt`` is set).
    """
    import matplotlib as mpl

    buf = io.BytesIO()
    with mpl.rc_context({"svg.hashsalt": SVG_HASH_SALT}):
        fig.savefig(
            buf, format=fmt, dpi=DPI_FILE if fmt == "png" else None, metadata=_metadata(fmt)
        )
    return buf.getvalue()


#: ``svg.hashsalt`` of the SVG copies: their ids the same on every run.
SVG_HASH_SALT = "mvtest report"


def _metadata(fmt: str) -> dict[str, str | None] | None:
    # A fixed creator and no creation date keep vector files reproducible for the same data.
    if fmt == "pdf":
        return {"Creator": "mvtest report", "CreationDate": None}
    if fmt == "svg":
        return {"Creator": "mvtest report", "Date": None}
    if fmt == "png":
        return {"Software": "mvtest report"}
    return None
