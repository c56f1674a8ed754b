"""One-page PDFs of text, composed without matplotlib (``report.pdf``'s text).

``report.pdf``'s pages are text (title page, tables, captions, page feet) or a figure under
its caption. Drawing their ~2,200 text lines through matplotlib figures cost 2.5–3.5 s of a
sample report's CPU (1.5 ms a page now); here a page is a short content stream of ``Tj``
operators written directly.

A :class:`TextPage` collects text runs, horizontal rules and at most one RGB image, then
becomes a one-page PDF (:meth:`TextPage.pdf`) or is drawn over a one-page matplotlib PDF
(:func:`overlay`, the vector figure pages: the figure drawn by matplotlib, its caption here).
Both are in the form :mod:`mvtest.report.pdfmerge` reads (classic cross-reference table,
``N 0 obj ... endobj``, stream dictionaries before ``stream``).

Coordinates are inches from the page's top-left corner (as :mod:`mvtest.report.pdfdoc` lays
its pages out); a text's y is its baseline. Sizes and line widths are points.

Fonts: the standard-14 Type 1 fonts Helvetica and Helvetica-Bold (``/WinAnsiEncoding``,
which is Python's ``cp1252`` codec on the printable characters, with NBSP and the soft hyphen
drawn as space and hyphen) and Symbol (its built-in encoding) for what WinAnsiEncoding lacks
(Greek letters, →, −, √, ∫). They are not embedded: every PDF reader has them or a
metric-compatible substitute, and text extraction works from the standard encodings. A
character in neither font is drawn as ``?``. The widths (for right alignment) are the AFM
metrics matplotlib ships (``mpl-data/fonts/pdfcorefonts``); no kerning. The output holds no
date: the same page gives the same bytes.
"""

from __future__ import annotations

import functools
from pathlib import Path

from mvtest.report.pdfmerge import extend_page, serialize
from mvtest.report.rasterpdf import draw_image, flate_stream, image_object

#: resource name -> BaseFont; the names are unlike matplotlib's (/F1 ...), so an overlay on a
#: matplotlib page never takes one of its fonts
FONTS: dict[str, str] = {
    "MvtHelv": "Helvetica",
    "MvtHelvB": "Helvetica-Bold",
    "MvtSym": "Symbol",
}
_REGULAR, _BOLD, _SYMBOL = FONTS
#: the image's resource name (report.pdf's tests find a raster figure page by it)
IMAGE_NAME = "MvtFigure"
#: AGLFN names the ohm, increment and micro signs Omega, Delta, mu; Symbol's glyphs of those
#: names are the Greek letters, so the Greek code points map to them as well
_GREEK_ALIASES = {0x03A9: "Omega", 0x0394: "Delta", 0x03BC: "mu"}
#: WinAnsiEncoding draws NBSP and the soft hyphen with these glyphs (PDF 1.7, D.1, notes 3, 6)
_WINANSI_NAMES = {0xA0: "space", 0xAD: "hyphen"}


def _afm_path(font: str) -> Path:
    import matplotlib  # the report's dependency anyway; only its data directory is used

    return Path(matplotlib.get_data_path()) / "fonts" / "pdfcorefonts" / f"{font}.afm"


@functools.cache
def afm_metrics(font: str) -> tuple[dict[str, int], dict[str, int]]:
    """``({glyph name: width}, {glyph name: code})`` of a standard-14 font's AFM file.

    Widths in 1/1000 of the font size; codes in the font's built-in encoding (unencoded
    glyphs, code -1, are left out of the codes).
    """
    widths: dict[str, int] = {}
    codes: dict[str, int] = {}
    for line in _afm_path(font).read_text(encoding="latin-1").splitlines():
        if not line.startswith("C "):
            continue
        # "C 32 ; WX 278 ; N space ; B 0 0 0 0 ;": key-value fields between semicolons
        fields = dict(f.split(None, 1) for f in line.split(";") if f.strip())
        name = fields["N"].strip()
        widths[name] = int(fields["WX"])
        code = int(fields["C"])
        if code >= 0:
            codes[name] = code
    return widths, codes


@functools.cache
def _glyph_names(font: str) -> dict[int, tuple[int, str]]:
    """Unicode code point -> (code, glyph name) of a font's glyphs, by the Adobe Glyph List.

    The code is the font's built-in encoding's (-1 for a glyph it leaves unencoded).
    """
    from fontTools.agl import toUnicode

    widths, codes = afm_metrics(font)
    out: dict[int, tuple[int, str]] = {}
    for name in widths:
        u = toUnicode(name)
        if len(u) == 1:
            out.setdefault(ord(u), (codes.get(name, -1), name))
    return out


@functools.cache
def _glyph(ch: str) -> tuple[str, int, str]:
    """``(font kind, code, glyph name)`` of one character: text font, Symbol, or ``?``."""
    if ch >= " " and ch != "\x7f":  # a control character has no glyph
        try:
            b = ch.encode("cp1252")
        except UnicodeEncodeError:
            pass
        else:
            # Helvetica and Helvetica-Bold have the same glyph set: one name for both
            name = _WINANSI_NAMES.get(b[0]) or _glyph_names("Helvetica").get(ord(ch), (0, ""))[1]
            if name:
                return "text", b[0], name
        sym = _glyph_names("Symbol").get(ord(ch))
        if sym is None and ord(ch) in _GREEK_ALIASES:
            name = _GREEK_ALIASES[ord(ch)]
            sym = (afm_metrics("Symbol")[1][name], name)
        if sym is not None:
            return "symbol", *sym
    return "text", ord("?"), "question"


def _runs(text: str, bold: bool) -> list[tuple[str, bytes, int]]:
    """``text`` as ``(font resource, codes, width in 1/1000 of the size)`` runs of one font."""
    text_font = _BOLD if bold else _REGULAR
    runs: list[tuple[str, bytearray, int]] = []
    for ch in text:
        kind, code, name = _glyph(ch)
        font = _SYMBOL if kind == "symbol" else text_font
        width = afm_metrics(FONTS[font])[0][name]
        if runs and runs[-1][0] == font:
            runs[-1][1].append(code)
            runs[-1] = (font, runs[-1][1], runs[-1][2] + width)
        else:
            runs.append((font, bytearray([code]), width))
    return [(f, bytes(b), w) for f, b, w in runs]


def text_width(text: str, size: float, bold: bool = False) -> float:
    """The advance width of ``text`` set at ``size`` (points), no kerning."""
    return sum(w for _, _, w in _runs(text, bold)) * size / 1000.0


def _literal(codes: bytes) -> bytes:
    """A PDF literal string of ``codes`` (backslash and parentheses escaped)."""
    return b"(" + codes.replace(b"\\", b"\\\\").replace(b"(", b"\\(").replace(b")", b"\\)") + b")"


def _rgb(color: str) -> bytes:
    """``#rgb`` or ``#rrggbb`` as three PDF colour components (0 to 1)."""
    h = color.lstrip("#")
    if len(h) == 3:
        h = "".join(c * 2 for c in h)
    return b"%.4g %.4g %.4g" % tuple(int(h[k : k + 2], 16) / 255 for k in (0, 2, 4))


class TextPage:
    """One page of text runs, rules and at most one image, in inches from its top-left.

    Parameters
    ----------
    size_in : (float, float)
        The page's width and height, inches.
    """

    def __init__(self, size_in: tuple[float, float]) -> None:
        self.width_in, self.height_in = size_in
        self._ops: list[bytes] = []
        self._image: tuple[int, int, bytes] | None = None

    def _x(self, x_in: float) -> float:
        return x_in * 72.0

    def _y(self, y_in: float) -> float:
        return (self.height_in - y_in) * 72.0

    def text(
        self,
        x_in: float,
        y_in: float,
        text: str,
        size: float,
        *,
        bold: bool = False,
        color: str = "#000000",
        align: str = "left",
    ) -> None:
        """A line of ``text`` (no wrapping), baseline at ``y_in``, ``size`` in points.

        ``align`` is ``"left"`` (``x_in`` is where the text starts) or ``"right"`` (where it
        ends, from the AFM widths).
        """
        runs = _runs(text, bold)
        x = self._x(x_in)
        if align == "right":
            x -= sum(w for _, _, w in runs) * size / 1000.0
        elif align != "left":
            raise ValueError(f"align must be 'left' or 'right', not {align!r}")
        ops = [b"BT %s rg %.2f %.2f Td" % (_rgb(color), x, self._y(y_in))]
        ops += [b"/%s %g Tf %s Tj" % (f.encode(), size, _literal(c)) for f, c, _ in runs]
        self._ops.append(b" ".join(ops) + b" ET")

    def rule(
        self, x0_in: float, x1_in: float, y_in: float, width_pt: float, color: str = "#444444"
    ) -> None:
        """A horizontal line from ``x0_in`` to ``x1_in`` at ``y_in``, ``width_pt`` thick.

        Projecting caps (half the width past each end), as matplotlib draws a solid line.
        """
        y = self._y(y_in)
        self._ops.append(
            b"q %s RG %g w 2 J %.2f %.2f m %.2f %.2f l S Q"
            % (_rgb(color), width_pt, self._x(x0_in), y, self._x(x1_in), y)
        )

    def image(
        self,
        image: tuple[int, int, bytes],
        x_in: float,
        top_in: float,
        width_in: float,
        height_in: float,
    ) -> None:
        """Draw an RGB image (``(w_px, h_px, data)``) in a box whose top-left is given.

        ``data`` is a PNG's image data (:func:`mvtest.report.rasterpdf.rgb_image_data`),
        copied into the PDF as it is: no decoding, no second compression.
        """
        if self._image is not None:
            raise ValueError("a TextPage holds one image")
        self._image = image
        self._ops.append(
            draw_image(
                IMAGE_NAME,
                self._x(x_in),
                self._y(top_in + height_in),
                width_in * 72.0,
                height_in * 72.0,
            )
        )

    def content(self) -> bytes:
        """The page's content stream (uncompressed)."""
        return b"\n".join(self._ops) + b"\n"

    def resources(self) -> dict[str, dict[str, bytes]]:
        """``{"Font": {name: object}, "XObject": ...}``: the objects the content names."""
        fonts = {
            name: b"<< /Type /Font /Subtype /Type1 /BaseFont /%s%s >>"
            % (base.encode(), b"" if base == "Symbol" else b" /Encoding /WinAnsiEncoding")
            for name, base in FONTS.items()
        }
        out = {"Font": fonts}
        if self._image is not None:
            out["XObject"] = {IMAGE_NAME: image_object(*self._image)}
        return out

    def pdf(self) -> bytes:
        """The page as a one-page PDF (no date: the same page, the same bytes)."""
        objs: dict[int, bytes] = {}
        res = []
        n = 5  # 1 catalog, 2 page tree, 3 page, 4 content; then the resources, the info
        for kind, entries in self.resources().items():
            refs = []
            for name, body in entries.items():
                objs[n] = body
                refs.append(b"/%s %d 0 R" % (name.encode(), n))
                n += 1
            res.append(b"/%s << %s >>" % (kind.encode(), b" ".join(refs)))
        objs[n] = b"<< /Creator (mvtest report) /Producer (mvtest) >>"
        objs[1] = b"<< /Type /Catalog /Pages 2 0 R >>"
        objs[2] = b"<< /Type /Pages /Kids [ 3 0 R ] /Count 1 >>"
        objs[3] = (
            b"<< /Type /Page /Parent 2 0 R /MediaBox [ 0 0 %g %g ] /Resources << %s "
            b"/ProcSet [ /PDF /Text /ImageC ] >> /Contents 4 0 R >>"
            % (self.width_in * 72.0, self.height_in * 72.0, b" ".join(res))
        )
        objs[4] = flate_stream(self.content())
        return serialize(objs, 1, n)


def overlay(data: bytes, page: TextPage) -> bytes:
    """A one-page matplotlib PDF with ``page``'s content drawn over it.

    ``page`` must be the size of the PDF's page (its y is measured from the page's top).
    The PDF's own content is kept as it is (inside ``q ... Q``); its resources gain
    ``page``'s fonts (and image).

    Raises
    ------
    ValueError
        ``data`` is not such a PDF (a bug: the inputs are mvtest's own).
    """
    return extend_page(data, page.content(), page.resources())
