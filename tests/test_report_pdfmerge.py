"""``mvtest.report.pdfmerge``: one-page PDFs joined into one document (report.pdf).

The reference is each input itself: the merged document must hold every input page, in order,
with its page size and its content stream byte for byte (decompressed), every reference
resolving to an object, and the cross-reference table pointing at each object."""

from __future__ import annotations

import io
import re
import zlib

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from mvtest.report.pdfmerge import add_image, merge_pdfs, read_objects
from mvtest.report.rasterpdf import rgb_image_data


def _one_page(text: str, size: tuple[float, float]) -> bytes:
    fig = Figure(figsize=size)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.plot([0, 1, 2], [0, 1, 4], "o-", label=text)
    ax.imshow([[0, 1], [1, 0]], extent=(0, 1, 0, 1))
    ax.set_title(f"{text} $x^2$")
    ax.legend()
    buf = io.BytesIO()
    fig.savefig(buf, format="pdf", metadata={"Creator": "t", "CreationDate": None})
    return buf.getvalue()


def decode_image_stream(w: int, h: int, data: bytes):
    """The (h, w, 3) pixels of a PDF RGB image stream with PNG predictors (Predictor 15).

    Decoded independently of mvtest: the stream wrapped back into a PNG (IHDR + IDAT + IEND)
    and read by Pillow; a PDF reader applies the same PNG row filters.
    """
    import struct

    import numpy as np
    from PIL import Image

    def chunk(kind: bytes, body: bytes) -> bytes:
        crc = struct.pack(">I", zlib.crc32(kind + body))
        return struct.pack(">I", len(body)) + kind + body + crc

    png = (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
        + chunk(b"IDAT", data)
        + chunk(b"IEND", b"")
    )
    with Image.open(io.BytesIO(png)) as im:
        assert im.mode == "RGB" and im.size == (w, h)
        return np.asarray(im)


def _pages(data: bytes) -> list[tuple[tuple[float, ...], bytes]]:
    """Each page of ``data``, in order: (MediaBox, its decompressed content stream)."""
    objs, root, _ = read_objects(data)
    tree = int(re.search(rb"/Pages (\d+) 0 R", objs[root]).group(1))
    kids = re.findall(rb"(\d+) 0 R", objs[tree].split(b"/Kids", 1)[1].split(b"]")[0])
    out = []
    for k in kids:
        page = objs[int(k)]
        box = tuple(float(v) for v in re.search(rb"/MediaBox \[([^\]]*)\]", page).group(1).split())
        refs = re.search(rb"/Contents (\d+ 0 R|\[[^\]]*\])", page).group(1)
        data = b""  # a page's content may be an array of streams (report.pdf's raster pages)
        for k in re.findall(rb"(\d+) 0 R", refs):
            stream = objs[int(k)].split(b"stream\n", 1)[1].rsplit(b"endstream", 1)[0]
            data += zlib.decompress(stream)
        out.append((box, data))
    return out


def test_merged_pages_are_the_inputs_in_order():
    inputs = [_one_page(f"page {i}", (3 + i, 2 + 0.5 * i)) for i in range(4)]
    merged = merge_pdfs(inputs)
    got = _pages(merged)
    want = [p for d in inputs for p in _pages(d)]
    assert len(got) == 4
    assert got == want  # sizes differ per input: the order and sizes are kept
    objs, root, info = read_objects(merged)  # offsets checked against "N 0 obj"
    count = re.search(rb"/Count (\d+)", objs[int(re.search(rb"/Pages (\d+)", objs[root])[1])])
    assert int(count.group(1)) == 4
    for body in objs.values():  # every reference resolves (stream data is not text: skip it)
        head = body.split(b"stream\n", 1)[0]
        for r in re.findall(rb"(\d+) 0 R", head):
            assert int(r) in objs, r
    assert b"/Creator (mvtest report)" in objs[info] and b"Matplotlib" in objs[info]
    assert merge_pdfs(inputs) == merged  # no date: the same pages, the same bytes


def test_each_page_keeps_its_own_fonts_and_images():
    merged = merge_pdfs([_one_page("a", (3, 2)), _one_page("b", (3, 2))])
    objs, _, _ = read_objects(merged)
    pages = [b for b in objs.values() if re.search(rb"/Type /Page\b", b)]
    assert len(pages) == 2
    res = [objs[int(re.search(rb"/Resources (\d+) 0 R", p)[1])] for p in pages]
    assert res[0] != res[1]  # renumbered: each page points at its own copy
    assert sum(b"/Subtype /Image" in b for b in objs.values()) == 2


def test_not_a_matplotlib_pdf_is_refused():
    with pytest.raises(ValueError, match="no startxref"):
        read_objects(b"hello")
    with pytest.raises(ValueError, match="cross-reference"):
        read_objects(b"%PDF-1.4\nstartxref\n0\n%%EOF\n")


def test_add_image_draws_the_pixels_over_the_page_and_survives_a_merge():
    page = _one_page("caption", (4, 3))
    rgb = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(3, 2, 3)  # 2 x 3 px, rows top first
    out = add_image(page, (2, 3, rgb_image_data(rgb)), (10.0, 20.0, 40.0, 60.0))
    for doc in (out, merge_pdfs([out, page])):
        objs, _, _ = read_objects(doc)  # the offsets of the rewritten file are right
        images = [b for b in objs.values() if b"/Width 2 /Height 3" in b]
        assert len(images) == 1
        n = int(re.search(rb"/Length (\d+)", images[0])[1])
        assert (
            b"/DecodeParms << /Predictor 15 /Colors 3 /BitsPerComponent 8 /Columns 2 >>"
            in (images[0])
        )
        got = decode_image_stream(2, 3, images[0].split(b"stream\n", 1)[1][:n])
        assert np.array_equal(got, rgb)
        (box, content), *_rest = _pages(doc)
        # matplotlib's own content first, untouched, inside q ... Q; the image drawn after
        assert content == b"q\n" + _pages(page)[0][1] + b"Q\n" + (
            b"q 40.0000 0 0 60.0000 10.0000 20.0000 cm /MvtFigure Do Q\n"
        )
        assert box == _pages(page)[0][0]


def test_add_image_refuses_what_is_not_a_one_page_matplotlib_pdf():
    page = _one_page("a", (3, 2))
    img = (1, 1, rgb_image_data(np.zeros((1, 1, 3), np.uint8)))
    with pytest.raises(ValueError, match="one-page PDF, got 2 pages"):
        add_image(merge_pdfs([page, page]), img, (0, 0, 1, 1))
    # same-length edits keep the cross-reference offsets valid
    with pytest.raises(ValueError, match="without indirect /Resources"):
        add_image(page.replace(b"/Resources ", b"/Resourcez ", 1), img, (0, 0, 1, 1))
    with pytest.raises(ValueError, match="without an /XObject dictionary"):
        add_image(page.replace(b"/XObject ", b"/XObjecz ", 1), img, (0, 0, 1, 1))
