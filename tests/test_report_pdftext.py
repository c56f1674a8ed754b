"""``mvtest.report.pdftext``: report.pdf's text composed without matplotlib.

The reference is a small reader written here, independent of the composer: it inflates a
page's content streams, follows ``BT``/``Tf``/``Td``/``Tj``/``TJ``/``ET`` and decodes the
strings back to Unicode (Helvetica: ``cp1252``, which is WinAnsiEncoding on the printable
characters; Symbol: the Adobe Symbol encoding, a hand-written table of the characters used
below). Advance widths are summed from the AFM files read here by a regex of their own.
"""

from __future__ import annotations

import io
import re
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from mvtest.report.pdfmerge import merge_pdfs, read_objects
from mvtest.report.pdftext import TextPage, overlay, text_width
from mvtest.report.rasterpdf import image_dict, rgb_image_data

A4 = (8.27, 11.69)

#: the Adobe Symbol encoding of the characters the tests draw (PDF 1.7, Appendix D.5)
SYMBOL = {
    0x73: "σ",
    0x57: "Ω",
    0xD6: "√",
    0xF2: "∫",
    0xAE: "→",
    0x67: "γ",
    0x71: "θ",
    0x66: "φ",
    0x2D: "−",
    0x7A: "ζ",
    0x77: "ω",
    0x63: "χ",
    0x44: "Δ",
    0x6D: "μ",
    0xA3: "≤",
    0xB3: "≥",
    0xBB: "≈",
    0xA5: "∞",
}
TEXT_FONTS = {"Helvetica", "Helvetica-Bold"}


def afm(font: str) -> dict[str, tuple[int, int]]:
    """``{glyph name: (code, width)}`` of a standard-14 font, read from matplotlib's AFM."""
    import matplotlib

    path = Path(matplotlib.get_data_path()) / "fonts" / "pdfcorefonts" / f"{font}.afm"
    pat = re.compile(r"^C (-?\d+) ; WX (\d+) ; N (\S+) ;", re.M)
    return {n: (int(c), int(w)) for c, w, n in pat.findall(path.read_text("latin-1"))}


@dataclass
class Line:
    """One ``BT ... ET`` text object as drawn: its start, size, fonts and text."""

    x: float
    y: float
    size: float
    fonts: list[str]  # BaseFont of each run, in order
    runs: list[tuple[str, bytes]]  # (BaseFont, codes)
    rgb: tuple[float, ...]

    @property
    def text(self) -> str:
        out = ""
        for font, codes in self.runs:
            if font == "Symbol":
                out += "".join(SYMBOL[c] for c in codes)  # KeyError: a code not expected
            else:
                out += codes.decode("cp1252")
        return out

    def width(self) -> float:
        """The advance width (pt), by the fonts' own codes (ASCII and Symbol only)."""
        total = 0
        for font, codes in self.runs:
            by_code = {c: w for c, w in afm(font).values() if c >= 0}
            for c in codes:
                # StandardEncoding (Helvetica's AFM codes) equals WinAnsi on ASCII but for
                # the quotes at 0x27 and 0x60: the tests' right-aligned strings avoid them
                assert font == "Symbol" or (32 <= c < 127 and c not in (0x27, 0x60)), c
                total += by_code[c]
        return total * self.size / 1000


_TOKEN = re.compile(
    rb"\((?:\\.|[^\\()])*\)|<[0-9A-Fa-f\s]*>|/[^\s/\[\]()<>]+|\[|\]|[-+]?(?:\d+\.?\d*|\.\d+)|[A-Za-z'\"*]+",
    re.S,
)


def _unescape(lit: bytes) -> bytes:
    out, i = bytearray(), 1
    while i < len(lit) - 1:
        b = lit[i]
        if b == 0x5C:  # backslash
            nxt = lit[i + 1 : i + 2]
            if nxt.isdigit():
                m = re.match(rb"[0-7]{1,3}", lit[i + 1 :])
                out.append(int(m.group(0), 8))
                i += 1 + len(m.group(0))
                continue
            out += {b"n": b"\n", b"r": b"\r", b"t": b"\t"}.get(nxt, nxt)
            i += 2
        else:
            out.append(b)
            i += 1
    return bytes(out)


def page_lines(pdf: bytes) -> list[list[Line]]:
    """Each page's text objects in our fonts (BaseFont Helvetica*/Symbol), in drawing order.

    Strings in other fonts (matplotlib's own, on a figure page) are skipped.
    """
    objs, root, _ = read_objects(pdf)

    def deref(body: bytes) -> bytes:
        m = re.fullmatch(rb"\s*(\d+) 0 R\s*", body)
        return objs[int(m.group(1))] if m else body

    tree = objs[int(re.search(rb"/Pages (\d+) 0 R", objs[root]).group(1))]
    kids = [int(k) for k in re.findall(rb"(\d+) 0 R", tree.split(b"/Kids", 1)[1].split(b"]")[0])]
    pages = []
    for k in kids:
        page = objs[k]
        res = re.search(rb"/Resources (\d+) 0 R", page)
        res = objs[int(res.group(1))] if res else page
        fonts: dict[bytes, str] = {}
        font_dict = re.search(rb"/Font (\d+) 0 R", res)
        font_body = objs[int(font_dict.group(1))] if font_dict else res
        for name, ref in re.findall(rb"/(\w+) (\d+) 0 R", font_body):
            base = re.search(rb"/BaseFont /([\w-]+)", objs[int(ref)])
            if base and base.group(1).decode() in TEXT_FONTS | {"Symbol"}:
                fonts[name] = base.group(1).decode()
        refs = re.search(rb"/Contents (\d+ 0 R|\[[^\]]*\])", page).group(1)
        content = b""
        for c in re.findall(rb"(\d+) 0 R", refs):
            body = objs[int(c)]
            length = int(deref(re.search(rb"/Length (\d+(?: 0 R)?)", body).group(1)).strip())
            data = body.split(b"stream\n", 1)[1][:length]
            content += zlib.decompress(data) + b"\n"
        lines: list[Line] = []
        stack: list[bytes] = []
        font, size, rgb, cur = "", 0.0, (0.0, 0.0, 0.0), None
        for tok in _TOKEN.findall(content):
            if tok[:1].isalpha() or tok in (b"'", b'"', b"*"):
                op, args, stack = tok, stack, []
                if op == b"BT":
                    cur = Line(0.0, 0.0, 0.0, [], [], rgb)
                elif op == b"Tf":
                    font, size = fonts.get(args[0][1:], ""), float(args[1])
                elif op == b"rg":
                    rgb = tuple(float(a) for a in args)
                    if cur is not None:
                        cur.rgb = rgb
                elif op == b"Td" and cur is not None:
                    cur.x, cur.y = cur.x + float(args[0]), cur.y + float(args[1])
                elif op in (b"Tj", b"TJ") and font and cur is not None:
                    strs = [a for a in args if a.startswith(b"(")]
                    cur.runs.append((font, b"".join(_unescape(s) for s in strs)))
                    cur.fonts.append(font)
                    assert cur.size in (0.0, size)  # one size per line in our pages
                    cur.size = size
                elif op == b"ET":
                    if cur is not None and cur.runs:
                        lines.append(cur)
                    cur = None
            else:
                stack.append(tok)
        pages.append(lines)
    return pages


def _mpl_page(text: str) -> bytes:
    fig = Figure(figsize=A4)
    FigureCanvasAgg(fig)
    ax = fig.add_axes([0.1, 0.3, 0.8, 0.4])
    ax.plot([0, 1, 2], [0, 1, 4])
    ax.set_title(text)
    buf = io.BytesIO()
    fig.savefig(buf, format="pdf", metadata={"Creator": "t", "CreationDate": None})
    return buf.getvalue()


LINES = [
    ("Table 9. Peaks (rpm) \\ 1× at 2,400 rpm — 5 % of σ", 9.5, True),
    ("|dΩ/dt|/(ζωn)² → √(∫ γ θ φ χ) − 1 ± 0.5 · N·m µs é €", 8.0, False),
    ("Δ and μ (Greek) and \u2126 (ohm sign)", 7.0, False),
]


def test_text_round_trip_fonts_and_escapes():
    page = TextPage(A4)
    for k, (text, size, bold) in enumerate(LINES):
        page.text(0.6, 1.0 + 0.3 * k, text, size, bold=bold, color="#555")
    page.text(0.6, 3.0, "tab\there, CJK 一, emoji 🙂", 8.0)  # neither font: "?"
    (lines,) = page_lines(page.pdf())
    got = [ln.text for ln in lines]
    # the ohm sign is drawn with Symbol's Omega, which this reader decodes as the Greek letter
    want = [t.replace("\u2126", "\u03a9") for t, _, _ in LINES]
    assert got[:3] == want
    assert got[3] == "tab?here, CJK ?, emoji ?"
    # the right fonts: bold where asked, Symbol only for what WinAnsiEncoding lacks
    assert lines[0].fonts[0] == "Helvetica-Bold" and set(lines[1].fonts) == {"Helvetica", "Symbol"}
    for ln, (_text, size, _) in zip(lines, LINES, strict=False):
        assert ln.size == size and ln.x == pytest.approx(0.6 * 72, abs=0.005)
        assert ln.rgb == pytest.approx((0x55 / 255,) * 3, abs=1e-4)
    # baselines from the page's top: y = (11.69 in - y_in) x 72, written to 0.01 pt
    assert [ln.y for ln in lines[:3]] == pytest.approx(
        [(11.69 - 1.0 - 0.3 * k) * 72 for k in range(3)], abs=0.005
    )
    data = page.pdf()
    assert b"/BaseFont /Helvetica /Encoding /WinAnsiEncoding" in data
    assert re.search(rb"/BaseFont /Symbol >>", data)  # its built-in encoding
    assert b"/FontFile" not in data and b"/FontDescriptor" not in data  # not embedded
    assert page.pdf() == data  # no date: the same page, the same bytes


@pytest.mark.parametrize("bold", [False, True])
def test_right_alignment_by_the_afm_widths(bold):
    texts = ["10", "1.2345e-05", "Speed (rpm)", "Rate [rpm/s]; n = 7", "σ → 3.5 Ω"]
    page = TextPage(A4)
    for k, t in enumerate(texts):
        page.text(7.67, 2.0 + 0.2 * k, t, 6.75, bold=bold, align="right")
    (lines,) = page_lines(page.pdf())
    assert [ln.text for ln in lines] == texts
    for ln in lines:
        # every line ends at the right margin; 0.01 pt: the start is written to 0.01 pt
        assert ln.x + ln.width() == pytest.approx(7.67 * 72, abs=0.01), ln.text
    # widths of non-ASCII WinAnsi glyphs, by their names in Helvetica.afm
    h = afm("Helvetica")
    want = (h["periodcentered"][1] + h["multiply"][1] + h["mu"][1] + h["emdash"][1]) * 10 / 1000
    assert text_width("·×µ—", 10.0) == pytest.approx(want, abs=1e-9)


def test_rules_and_colours():
    page = TextPage(A4)
    page.rule(0.6, 7.67, 2.0, 0.8)
    content = page.content()
    # #444 stroke, 0.8 pt, projecting caps, from x0 to x1 at (11.69 - 2) x 72 pt
    m = re.search(
        rb"([\d.]+) ([\d.]+) ([\d.]+) RG ([\d.]+) w 2 J ([\d.]+) ([\d.]+) m "
        rb"([\d.]+) ([\d.]+) l S",
        content,
    )
    assert m is not None
    v = [float(x) for x in m.groups()]
    assert v[:3] == pytest.approx([0x44 / 255] * 3, abs=1e-4) and v[3] == 0.8
    assert v[4:] == pytest.approx([43.2, 697.68, 552.24, 697.68], abs=0.005)


def test_image_page_keeps_the_image_bytes():
    rgb = (np.arange(5 * 4 * 3) * 7 % 256).astype(np.uint8).reshape(4, 5, 3)
    data = rgb_image_data(rgb)
    page = TextPage(A4)
    page.image((5, 4, data), 1.0, 2.0, 5.0, 4.0)
    page.text(0.6, 0.8, "Figure 1. An image (Figure as pixels, 200 dpi.)", 10, bold=True)
    pdf = page.pdf()
    objs, _, _ = read_objects(pdf)
    images = [b for b in objs.values() if b"/Subtype /Image" in b]
    assert len(images) == 1
    # the input's image data, byte for byte, under the dictionary rasterpdf writes
    assert images[0] == image_dict(5, 4, len(data)) + b"\nstream\n" + data + b"\nendstream"
    from test_report_pdfmerge import _pages, decode_image_stream

    assert np.array_equal(decode_image_stream(5, 4, data), rgb)
    ((_box, content),) = _pages(pdf)
    # 5 x 4 in at x = 1 in, its top 2 in below the page's top: y = (11.69 - 6) x 72
    assert b"q 360.0000 0 0 288.0000 72.0000 409.6800 cm /MvtFigure Do Q" in content
    with pytest.raises(ValueError, match="one image"):
        page.image((5, 4, data), 1.0, 2.0, 5.0, 4.0)
    with pytest.raises(ValueError, match="align must be"):
        page.text(1, 1, "x", 8, align="center")


def test_overlay_on_a_matplotlib_page_and_merge():
    from test_report_pdfmerge import _pages

    mpl = _mpl_page("axes title")
    over = TextPage(A4)
    over.text(0.6, 0.8, "Figure 2. Overlaid (σ)", 10, bold=True)
    over.text(7.67, 11.34, "page 2 of 4", 7, color="#555", align="right")
    page = overlay(mpl, over)
    ((box, content),) = _pages(page)
    # matplotlib's content untouched inside q ... Q, the text after it
    assert content == b"q\n" + _pages(mpl)[0][1] + b"Q\n" + over.content()
    assert box == _pages(mpl)[0][0] == (0.0, 0.0, 595.44, 841.68)
    (lines,) = page_lines(page)
    assert [ln.text for ln in lines] == ["Figure 2. Overlaid (σ)", "page 2 of 4"]
    # matplotlib's own fonts stay beside ours
    objs, _, _ = read_objects(page)
    assert sum(b"/Type /Font" in b for b in objs.values()) >= 4

    text_page = TextPage(A4)
    text_page.text(0.6, 1.0, "Title page", 18, bold=True)
    img = TextPage(A4)
    img.image((1, 1, rgb_image_data(np.zeros((1, 1, 3), np.uint8))), 1, 1, 1, 1)
    img.text(0.6, 0.8, "Figure 3.", 10, bold=True)
    doc = merge_pdfs([text_page.pdf(), page, mpl, img.pdf()])
    texts = [[ln.text for ln in p] for p in page_lines(doc)]
    assert texts == [["Title page"], ["Figure 2. Overlaid (σ)", "page 2 of 4"], [], ["Figure 3."]]
    objs, root, _ = read_objects(doc)
    tree = objs[int(re.search(rb"/Pages (\d+) 0 R", objs[root]).group(1))]
    assert int(re.search(rb"/Count (\d+)", tree).group(1)) == 4
    assert merge_pdfs([text_page.pdf(), page, mpl, img.pdf()]) == doc
