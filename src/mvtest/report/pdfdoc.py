"""``report.pdf``: the report as a document on A4 pages (vector figures, composed text).

Pages, all A4 portrait (595.3 × 841.9 pt), each with the campaign and "page i of N" at the
foot: a title page (campaign, verdict, provenance digest, contents with page numbers), the
summary (Tables 1–3), one page per figure with its number and caption (the figure itself,
vector: its axes are moved onto the page at their own size, no second layout), the tables in
engineering units, and the provenance. The numbering is :func:`mvtest.report.html.document_plan`'s,
so the PDF and the HTML say the same "Figure 3".

A figure with figure-level artists (text, legend or image on the figure rather than its axes)
cannot be moved that way; its page holds its PNG pixels instead (the DPI_FILE image already
drawn), said in its caption.

Only the figures are drawn by matplotlib. Every text of the document (the text pages, and a
figure page's title, caption and foot) is composed by :mod:`mvtest.report.pdftext` in
Helvetica (Symbol for Greek letters and mathematical signs), fonts a PDF reader has, not
embedded: drawing ~2,200 text lines through matplotlib figures was 2.5–3.5 s of a sample
report's CPU. A vector figure page is matplotlib's PDF of the figure with the text drawn
over it (:func:`mvtest.report.pdftext.overlay`).

The file holds no date (``CreationDate`` off): the same report gives the same bytes.
"""

from __future__ import annotations

import io
import textwrap
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mvtest.report.html import (
    SUMMARY_TABLES,
    Item,
    Section,
    drop_empty_columns,
    figure_caption,
    summary_rows,
    verdict_sentence,
)
from mvtest.report.pdfmerge import merge_pdfs
from mvtest.report.pdftext import TextPage, overlay
from mvtest.report.style import lay_out
from mvtest.report.tables import display_table

#: no date in the file: the same report gives the same bytes
_METADATA = {"Creator": "mvtest report", "CreationDate": None}

#: A4 portrait, inches.
A4_IN: tuple[float, float] = (8.27, 11.69)
MARGIN_IN = 0.6
#: Points per character of the body font, per point of size (a proportional font's average).
CHAR_EM = 0.6
FONT = 8.0
TABLE_FONT_MAX, TABLE_FONT_MIN = 7.0, 4.5


def _page() -> TextPage:
    return TextPage(A4_IN)


def _wrap(text: str, width_in: float, size: float) -> list[str]:
    chars = max(8, int(width_in * 72 / (CHAR_EM * size)))
    out: list[str] = []
    for para in str(text).split("\n"):
        out += textwrap.wrap(para, chars, break_long_words=True, break_on_hyphens=False) or [""]
    return out


class _Doc:
    """Pages planned first (so every page knows N and the contents its page numbers)."""

    def __init__(self, campaign: str) -> None:
        self.campaign = campaign
        self.pages: list[Callable[[TextPage], None] | tuple[str, Any]] = []
        self.anchors: list[tuple[str, int]] = []  # (heading, page number)

    def add(self, draw: Callable[[TextPage], None], heading: str | None = None) -> None:
        if heading is not None:
            self.anchors.append((heading, len(self.pages) + 1))
        self.pages.append(draw)

    def add_figure(self, it: Item, heading: str | None = None) -> None:
        if heading is not None:
            self.anchors.append((heading, len(self.pages) + 1))
        self.pages.append(("figure", it))

    def foot(self, page: TextPage, i: int) -> None:
        w, h = A4_IN
        page.text(MARGIN_IN, h - 0.35, self.campaign, 7, color="#555")
        page.text(
            w - MARGIN_IN,
            h - 0.35,
            f"page {i} of {len(self.pages)}",
            7,
            color="#555",
            align="right",
        )


def _text_lines(
    page: TextPage, lines: Sequence[tuple[str, float, str]], top_in: float = MARGIN_IN
) -> float:
    """Draw ``(text, size, weight)`` lines from ``top_in`` down; returns the y reached (in)."""
    w, h = A4_IN
    y = top_in
    for text, size, weight in lines:
        for ln in _wrap(text, w - 2 * MARGIN_IN, size):
            y += size * 1.35 / 72
            page.text(MARGIN_IN, y, ln, size, bold=weight == "bold")
        y += size * 0.4 / 72
    return y


def _table_layout(
    headers: Sequence[str], rows: Sequence[Sequence[Any]], numeric: Sequence[bool]
) -> tuple[float, list[float], list[list[str]], list[list[list[str]]]]:
    """Font size, column widths (in), wrapped header and wrapped cells of a table."""
    avail = A4_IN[0] - 2 * MARGIN_IN

    def text(v: Any) -> str:
        return "\n".join(f"• {s}" for s in v) if isinstance(v, list) else str(v)

    cells = [[text(v) for v in r] for r in rows]
    natural = []
    for j, hd in enumerate(headers):
        longest = max([len(s) for r in cells for s in r[j].split("\n")] + [0])
        word = max(len(x) for x in hd.split()) if hd.split() else 4
        cap = longest if numeric[j] else min(longest, 40)
        natural.append(max(cap, word, min(len(hd), 14), 3) + 1)
    total = sum(natural)
    size = TABLE_FONT_MAX
    while size > TABLE_FONT_MIN and total * CHAR_EM * size / 72 > avail:
        size -= 0.25
    scale = avail / (total * CHAR_EM * size / 72)
    widths_in = [n * CHAR_EM * size / 72 * min(1.0, scale) for n in natural]
    if scale > 1:  # room to spare: spread it over the text columns
        spare = avail - sum(widths_in)
        text_cols = [j for j, num in enumerate(numeric) if not num] or list(range(len(numeric)))
        for j in text_cols:
            widths_in[j] += spare / len(text_cols)
    head = [_wrap(hd, widths_in[j] - 0.04, size) for j, hd in enumerate(headers)]
    body = [[_wrap(c, widths_in[j] - 0.04, size) for j, c in enumerate(r)] for r in cells]
    return size, widths_in, head, body


def _table_pages(
    doc: _Doc,
    label: str,
    title: str,
    caption: str,
    headers: Sequence[str],
    rows: Sequence[Sequence[Any]],
    numeric: Sequence[bool],
    heading: str | None = None,
    first_lines: Sequence[tuple[str, float, str]] = (),
) -> None:
    """Add the pages of one table (split by rows, the header repeated)."""
    headers, rows, numeric = drop_empty_columns(headers, rows, numeric)
    if not headers:
        headers, rows, numeric = ["(no columns)"], [], [False]
    if not rows:
        rows = [["(no rows)"] + [""] * (len(headers) - 1)]
    size, widths, head, body = _table_layout(headers, rows, numeric)
    lh = size * 1.25 / 72
    page_h = A4_IN[1] - 2 * MARGIN_IN - 0.3
    cap = [(f"{label}. {title}", 9.5, "bold"), (caption, 7.0, "normal")]
    intro_h = sum(
        len(_wrap(t, A4_IN[0] - 2 * MARGIN_IN, s)) * s * 1.35 / 72 + s * 0.4 / 72
        for t, s, _ in [*first_lines, *cap]
    )
    head_h = max(len(h) for h in head) * lh + 0.04 if head else 0.0
    chunks: list[list[int]] = []
    used = intro_h + head_h
    cur: list[int] = []
    for i, r in enumerate(body):
        rh = max(len(c) for c in r) * lh + 0.03
        if cur and used + rh > page_h:
            chunks.append(cur)
            cur, used = [], 0.3 + head_h
        cur.append(i)
        used += rh
    chunks.append(cur)
    for k, chunk in enumerate(chunks):
        lines = [*first_lines, *cap] if k == 0 else [(f"{label} (continued)", 8.0, "bold")]

        def draw(page: TextPage, chunk=chunk, lines=lines) -> None:
            y = _text_lines(page, lines) + 0.08
            x0 = MARGIN_IN
            xs = np.concatenate([[x0], x0 + np.cumsum(widths)])

            def row(cells: list[list[str]], y: float, bold: bool) -> float:
                n = max((len(c) for c in cells), default=1)
                for j, c in enumerate(cells):
                    right = numeric[j] and not bold
                    x = xs[j + 1] - 0.03 if right else xs[j] + 0.03
                    for m, ln in enumerate(c):
                        page.text(
                            x,
                            y + (m + 0.85) * lh,
                            ln,
                            size,
                            bold=bold,
                            align="right" if right else "left",
                        )
                y2 = y + n * lh + 0.03
                page.rule(xs[0], xs[-1], y2, 0.8 if bold else 0.3)
                return y2

            if head:
                page.rule(xs[0], xs[-1], y, 0.8)
                y = row(head, y, True)
            for i in chunk:
                y = row(body[i], y, False)

        doc.add(draw, heading if k == 0 else None)


def _movable(fig: Any) -> bool:
    """Whether a figure's content is all in its axes (so it can be moved onto a page)."""
    return not (fig.texts or fig.legends or fig.images or fig.lines or fig.patches or fig.subfigs)


def _savefig_pdf(fig: Any) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="pdf", metadata=_METADATA)
    return buf.getvalue()


def _figure_box(fig: Any) -> tuple[float, float, float]:
    """``(scale, x_off_in, top_in)`` of a figure drawn at its own size onto an A4 page."""
    w, h = A4_IN
    box_w = w - 2 * MARGIN_IN
    fw, fh = fig.get_size_inches()
    s = min(1.0, box_w / fw, (h - 2 * MARGIN_IN - 2.5) / fh)
    return s, MARGIN_IN + (box_w - fw * s) / 2, MARGIN_IN + 0.45


def figure_page_drawing(fig: Any, vector: bool = True) -> bytes | None:
    """The figure drawn as vectors onto an A4 page (a one-page PDF), or None.

    None where the page shows the figure's pixels instead: ``vector`` False, no figure, or a
    figure with content outside its axes (which cannot be moved onto the page). The drawing
    depends on the figure alone, not on the document (its numbering, caption and foot are
    added by :meth:`DocumentPages.draw_figure`), so it can be made before the document is
    planned, in the process that drew the figure's PNG (:mod:`mvtest.report.render`).
    """
    if not (vector and fig is not None and _movable(fig)):
        return None
    if fig.get_layout_engine() is not None:  # not laid out yet: once, then kept
        lay_out(fig, fig.dpi)
    w, h = A4_IN
    fw, fh = fig.get_size_inches()
    s, x_off, top = _figure_box(fig)
    saved = [(ax, ax.get_position(original=True), ax.get_position()) for ax in fig.axes]
    fig.set_size_inches(w, h)
    for ax, _orig, pos in saved:
        x0 = (x_off + pos.x0 * fw * s) / w
        y0 = 1 - (top + (1 - pos.y0) * fh * s) / h
        ax.set_position([x0, y0, pos.width * fw * s / w, pos.height * fh * s / h])
    try:
        return _savefig_pdf(fig)
    finally:
        fig.set_size_inches(fw, fh)
        for ax, orig, pos in saved:
            ax.set_position(orig, which="original")
            ax.set_position(pos, which="active")


#: ``drawing`` not given to :func:`_figure_onto_page`: made there.
_NOT_DRAWN: Any = object()


def _figure_onto_page(
    doc: _Doc, i: int, it: Item, page: Any, vector: bool, drawing: Any = _NOT_DRAWN
) -> bytes:
    """One figure page: the figure at its own size under its label, the caption below.

    ``drawing`` is :func:`figure_page_drawing` of the figure if it was made already.
    """
    f = it.obj
    fig = f.figure
    w, h = A4_IN
    box_w = w - 2 * MARGIN_IN
    title = f"{it.label}. {f.title}."
    caption = figure_caption(it)
    if drawing is _NOT_DRAWN:
        drawing = figure_page_drawing(fig, vector)
    if drawing is not None:
        s, _x_off, top = _figure_box(fig)
        pg = _page()
        _caption_texts(pg, title, caption, top + fig.get_size_inches()[1] * s + 0.15)
        doc.foot(pg, i)
        return overlay(drawing, pg)
    pg = _page()
    top = MARGIN_IN + 0.45
    note = ""
    if page is not None:
        pw, ph, dpi, data = page
        iw, ih = pw / dpi, ph / dpi
        s = min(1.0, box_w / iw, (h - 2 * MARGIN_IN - 2.5) / ih)
        # the figure's pixels are placed into the page's PDF as they are: no decoding and
        # no second compression
        pg.image((pw, ph, data), MARGIN_IN + (box_w - iw * s) / 2, top, iw * s, ih * s)
        top += ih * s
        note = f" (Figure as pixels, {dpi} dpi.)"
    _caption_texts(pg, title, caption + note, top + 0.15)
    doc.foot(pg, i)
    return pg.pdf()


def _caption_texts(page: TextPage, title: str, caption: str, y_in: float) -> None:
    w, _ = A4_IN
    page.text(MARGIN_IN, MARGIN_IN + 0.2, title, 10, bold=True)
    y = y_in
    for ln in _wrap(caption, w - 2 * MARGIN_IN, FONT):
        y += FONT * 1.35 / 72
        page.text(MARGIN_IN, y, ln, FONT)


class DocumentPages:
    """``report.pdf`` planned: its pages known (and counted) before any is drawn.

    Each page is drawn on its own to a one-page PDF (:meth:`draw`), so the figure pages can be
    drawn by the processes that draw the figures (:mod:`mvtest.report.render`) while this one
    draws the text pages; :meth:`write` joins them (:mod:`mvtest.report.pdfmerge`), drawing
    any page not drawn yet.

    Parameters
    ----------
    title, campaign : str
        The title page's title; the foot of every page.
    summary : mapping
        :func:`mvtest.report.summary.build_summary`'s dict.
    intro : sequence of str
        The load statement (which Eq. 28 inertia made the loads).
    plan : sequence of Section
        :func:`mvtest.report.html.document_plan` (the numbering).
    provenance : mapping
        The provenance table.
    vector : bool
        Figure pages as vector (default) or as their pixels.
    """

    def __init__(
        self,
        *,
        title: str,
        campaign: str,
        summary: Mapping[str, Any],
        intro: Sequence[str],
        plan: Sequence[Section],
        provenance: Mapping[str, Any],
        vector: bool = True,
    ) -> None:
        self.vector = vector
        self.doc = doc = _Doc(campaign)
        contents_at = len(doc.pages)
        doc.add(lambda page: None)  # the title page, drawn last (it lists the page numbers)
        tabs = summary_rows(summary)
        first = [("Summary", 14.0, "bold"), (verdict_sentence(summary), 9.0, "bold")]
        first += [(s, 8.0, "normal") for s in intro]
        for n, (tid, ttl) in enumerate(SUMMARY_TABLES, start=1):
            headers, rows, numeric = tabs[tid]
            if not rows:
                rows = [["(none)"] + [""] * (len(headers) - 1)]
            _table_pages(
                doc,
                f"Table {n}",
                ttl,
                "",
                headers,
                rows,
                numeric,
                heading="Summary" if n == 1 else None,
                first_lines=first if n == 1 else (),
            )
        part = None
        for s in plan:
            heading: str | None = s.heading
            if s.part == "test-only" and part != "test-only":
                heading = f"Test-only configurations: {s.heading}"
            part = s.part
            for it in s.items:
                if not it.number:
                    continue
                if it.kind == "figure":
                    doc.add_figure(it, heading)
                else:
                    d = display_table(it.obj.data)
                    _table_pages(
                        doc,
                        it.label,
                        it.obj.title,
                        " ".join([it.obj.caption, *d.notes]),
                        d.headers,
                        d.rows,
                        d.numeric,
                        heading=heading,
                    )
                heading = None
        prov_rows = []
        for k, v in provenance.items():
            if isinstance(v, Mapping):
                v = "; ".join(f"{a} = {b}" for a, b in v.items()) or "(none)"
            prov_rows.append([str(k), str(v)])
        _table_pages(
            doc,
            "Provenance",
            "What this report was made from",
            "",
            ["Item", "Value"],
            prov_rows,
            [False, False],
            heading="Provenance",
        )

        def title_page(page: TextPage) -> None:
            lines = [
                (title, 18.0, "bold"),
                (verdict_sentence(summary), 10.0, "bold"),
                (f"Campaign: {campaign}", 9.0, "normal"),
                (
                    f"mvtest {provenance.get('mvtest version', '')}; made "
                    f"{provenance.get('date (UTC)', '')} (UTC)",
                    9.0,
                    "normal",
                ),
                (
                    "Results hash: "
                    + str(
                        provenance.get("results hash (sha256 of campaign.json and reduced/)", "")
                    ),
                    7.5,
                    "normal",
                ),
                ("Contents", 12.0, "bold"),
            ]
            lines += [(f"{hd} — page {p}", 9.0, "normal") for hd, p in doc.anchors]
            _text_lines(page, lines, top_in=MARGIN_IN + 0.8)

        doc.pages[contents_at] = title_page
        #: figure id -> its page number (1-based)
        self.figure_pages: dict[str, int] = {
            p[1].id: i for i, p in enumerate(doc.pages, start=1) if isinstance(p, tuple)
        }

    @property
    def n_pages(self) -> int:
        """The page count."""
        return len(self.doc.pages)

    def text_pages(self) -> list[int]:
        """The page numbers that are not figure pages."""
        return [i for i, p in enumerate(self.doc.pages, start=1) if not isinstance(p, tuple)]

    def draw(self, i: int, raster: Any = None, drawing: Any = _NOT_DRAWN) -> bytes:
        """Page ``i`` (1-based) as a one-page PDF.

        ``raster`` is a figure page's fallback (its PNG's pixels); ``drawing`` its
        :func:`figure_page_drawing` (made here if not given).
        """
        p = self.doc.pages[i - 1]
        if isinstance(p, tuple):
            return _figure_onto_page(self.doc, i, p[1], raster, self.vector, drawing)
        pg = _page()
        p(pg)
        self.doc.foot(pg, i)
        return pg.pdf()

    def draw_figure(self, fid: str, raster: Any = None, drawing: Any = _NOT_DRAWN) -> bytes | None:
        """The page of figure ``fid`` (None if the document has none for it)."""
        i = self.figure_pages.get(fid)
        return None if i is None else self.draw(i, raster, drawing)

    def write(
        self,
        path: Path,
        drawn: Mapping[int, bytes] | None = None,
        rasters: Mapping[str, Any] | None = None,
    ) -> int:
        """Write the document to ``path``; returns its page count.

        ``drawn`` holds pages already drawn (page number -> one-page PDF); the others are
        drawn here, a figure page from its raster in ``rasters`` (figure id -> page) when it
        cannot be vector.
        """
        drawn, rasters = drawn or {}, rasters or {}
        pdfs = []
        for i, p in enumerate(self.doc.pages, start=1):
            got = drawn.get(i)
            if got is None:
                got = self.draw(i, rasters.get(p[1].id) if isinstance(p, tuple) else None)
            pdfs.append(got)
        Path(path).write_bytes(merge_pdfs(pdfs))
        return self.n_pages


def write_document_pdf(
    path: Path,
    *,
    title: str,
    campaign: str,
    summary: Mapping[str, Any],
    intro: Sequence[str],
    plan: Sequence[Section],
    pages: Mapping[str, Any],
    provenance: Mapping[str, Any],
    vector: bool = True,
) -> int:
    """Write ``report.pdf`` in one go (:class:`DocumentPages`); returns its page count.

    ``pages`` maps a figure id to its raster page ``(w_px, h_px, dpi, zlib RGB)``, for the
    fallback; the other parameters are :class:`DocumentPages`'s.
    """
    doc = DocumentPages(
        title=title,
        campaign=campaign,
        summary=summary,
        intro=intro,
        plan=plan,
        provenance=provenance,
        vector=vector,
    )
    return doc.write(path, {}, pages)
