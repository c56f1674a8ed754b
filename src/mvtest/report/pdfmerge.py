"""Concatenate single-page PDFs (matplotlib's, :mod:`mvtest.report.pdftext`'s) into one.

``report.pdf``'s pages are drawn one by one, each to its own small PDF, so that the figure
pages can be drawn by the same worker processes that draw the figures' PNGs, in parallel,
while the report's process draws the text pages (:mod:`mvtest.report.pdfdoc`). This module
joins them: every object of every input is copied under a new number (its references
renumbered), each input's page gets the new page tree as its parent, and each input's own
catalog, page tree and info dictionary are dropped.

:func:`extend_page` draws more content over a one-page matplotlib PDF: an image
(:func:`add_image`) or text (:func:`mvtest.report.pdftext.overlay`, the captions of the vector
figure pages of ``report.pdf``).

It reads only what matplotlib's PDF backend and :mod:`mvtest.report.pdftext` write: a classic
cross-reference table, ``N 0 obj ... endobj`` objects, streams whose dictionary precedes the
``stream`` keyword (their data copied byte for byte, never parsed). It is not a general PDF
parser: anything else is refused with a ``ValueError`` (a bug, not a user's input: the inputs
are mvtest's own). The output holds no date, so the same pages give the same bytes.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence

from mvtest.report.rasterpdf import draw_image, flate_stream, image_object

_REF = re.compile(rb"(\d+) 0 R\b")
_OBJ = re.compile(rb"(\d+) 0 obj\s")
_STREAM = re.compile(rb"(?<=>>)\s*stream\r?\n")


def read_objects(data: bytes) -> tuple[dict[int, bytes], int, int | None]:
    """The objects of a matplotlib PDF: ``({number: body}, root number, info number)``.

    A body is what lies between ``N 0 obj`` and ``endobj``, without either.

    Raises
    ------
    ValueError
        ``data`` is not a PDF of the form described in the module docstring.
    """
    m = re.search(rb"startxref\s+(\d+)\s+%%EOF\s*$", data)
    if m is None:
        raise ValueError("not a PDF (no startxref)")
    xref = int(m.group(1))
    head = re.compile(rb"xref\s+0\s+(\d+)\s*\n").match(data, xref)
    if head is None:
        raise ValueError("no classic cross-reference table")
    n = int(head.group(1))
    pos = head.end()
    offsets: dict[int, int] = {}
    for k in range(n):
        entry = data[pos + 20 * k : pos + 20 * (k + 1)]
        if entry[17:18] == b"n":
            offsets[k] = int(entry[:10])
    trailer = data[pos + 20 * n : m.start()]
    root = re.search(rb"/Root (\d+) 0 R", trailer)
    info = re.search(rb"/Info (\d+) 0 R", trailer)
    if root is None:
        raise ValueError("no /Root in the trailer")
    ends = sorted(offsets.values()) + [xref]
    objs: dict[int, bytes] = {}
    for k, off in offsets.items():
        nxt = ends[ends.index(off) + 1]
        chunk = data[off:nxt]
        om = _OBJ.match(chunk)
        if om is None or int(om.group(1)) != k:
            raise ValueError(f"object {k} is not where the cross-reference table says")
        body = chunk[om.end() :].rstrip()
        if not body.endswith(b"endobj"):
            raise ValueError(f"object {k} has no endobj")
        objs[k] = body[: -len(b"endobj")].rstrip(b"\r\n")
    return objs, int(root.group(1)), int(info.group(1)) if info else None


def _renumber(body: bytes, base: int) -> bytes:
    """``body`` with every ``N 0 R`` made ``N+base 0 R`` (a stream's data left untouched)."""
    s = _STREAM.search(body)
    text, rest = (body, b"") if s is None else (body[: s.start()], body[s.start() :])
    return _REF.sub(lambda r: b"%d 0 R" % (int(r.group(1)) + base), text) + rest


def merge_pdfs(pages: Sequence[bytes], creator: str = "mvtest report") -> bytes:
    """One PDF whose pages are those of ``pages`` (matplotlib PDFs), in order.

    Parameters
    ----------
    pages : sequence of bytes
        PDFs, each of any number of pages (mvtest's have one).
    creator : str
        The ``/Creator`` of the document (ASCII, no parentheses or backslashes); the
        ``/Producer`` is the first input's.
    """
    out_objs: list[bytes] = [b"", b""]  # 1: catalog, 2: page tree (filled at the end)
    producer = b""
    kids: list[int] = []
    for data in pages:
        objs, root, info = read_objects(data)
        base = len(out_objs) + 1 - min(objs)  # this input's object k becomes k + base
        cat = objs[root]
        tree_m = re.search(rb"/Pages (\d+) 0 R", cat)
        if tree_m is None:
            raise ValueError("a catalog without /Pages")
        tree = int(tree_m.group(1))
        order = [int(k) for k in _REF.findall(objs[tree].split(b"/Kids", 1)[1].split(b"]")[0])]
        if info is not None and not producer:
            pm = re.search(rb"/Producer \(([^()\\]*)\)", objs[info])
            producer = pm.group(1) if pm else b""
        drop = {root, tree} | ({info} if info is not None else set())
        for k in range(min(objs), max(objs) + 1):
            body = objs.get(k)
            if body is None or k in drop:
                out_objs.append(b"null")
                continue
            if k in order:  # the page: its parent is the new page tree
                body = _renumber(body, base)
                out_objs.append(body.replace(b"/Parent %d 0 R" % (tree + base), b"/Parent 2 0 R"))
            else:
                out_objs.append(_renumber(body, base))
        kids += [k + base for k in order]
    out_objs[0] = b"<< /Type /Catalog /Pages 2 0 R >>"
    out_objs[1] = b"<< /Type /Pages /Kids [ %s ] /Count %d >>" % (
        b" ".join(b"%d 0 R" % k for k in kids),
        len(kids),
    )
    info_body = f"<< /Creator ({creator}) /Producer (".encode("ascii") + producer + b") >>"
    out_objs.append(info_body)
    info_no = len(out_objs)
    buf = bytearray(b"%PDF-1.4\n%\xac\xdc \xab\xba\n")
    offsets = []
    for k, body in enumerate(out_objs, start=1):
        offsets.append(len(buf))
        buf += b"%d 0 obj\n" % k + body + b"\nendobj\n"
    xref = len(buf)
    buf += b"xref\n0 %d\n0000000000 65535 f \n" % (len(out_objs) + 1)
    buf += b"".join(b"%010d 00000 n \n" % o for o in offsets)
    buf += b"trailer\n<< /Size %d /Root 1 0 R /Info %d 0 R >>\nstartxref\n%d\n%%%%EOF\n" % (
        len(out_objs) + 1,
        info_no,
        xref,
    )
    return bytes(buf)


def serialize(objs: dict[int, bytes], root: int, info: int | None) -> bytes:
    """A PDF of ``objs`` under their own numbers (a gap is written as ``null``)."""
    buf = bytearray(b"%PDF-1.4\n%\xac\xdc \xab\xba\n")
    offsets = []
    top = max(objs)
    for k in range(1, top + 1):
        offsets.append(len(buf))
        buf += b"%d 0 obj\n" % k + objs.get(k, b"null") + b"\nendobj\n"
    xref = len(buf)
    buf += b"xref\n0 %d\n0000000000 65535 f \n" % (top + 1)
    buf += b"".join(b"%010d 00000 n \n" % o for o in offsets)
    tail = b" /Info %d 0 R" % info if info is not None else b""
    buf += b"trailer\n<< /Size %d /Root %d 0 R%s >>\nstartxref\n%d\n%%%%EOF\n" % (
        top + 1,
        root,
        tail,
        xref,
    )
    return bytes(buf)


def extend_page(data: bytes, content: bytes, resources: Mapping[str, Mapping[str, bytes]]) -> bytes:
    """A one-page matplotlib PDF with ``content`` drawn over its page.

    The page's own content is kept byte for byte, inside ``q ... Q`` (so ``content`` is drawn
    in the page's default space); ``content`` follows as a stream of its own.

    Parameters
    ----------
    data : bytes
        A one-page PDF as matplotlib writes it (indirect ``/Resources`` whose ``/Font`` and
        ``/XObject`` are indirect dictionaries).
    content : bytes
        Content-stream operators (uncompressed).
    resources : mapping
        ``{"Font" or "XObject": {resource name: object body}}``: the objects ``content``
        names, added to the page's resources under new object numbers.

    Raises
    ------
    ValueError
        ``data`` is not such a PDF (a bug: the inputs are mvtest's own).
    """
    objs, root, info = read_objects(data)
    pages = [k for k, b in objs.items() if re.search(rb"/Type /Page\b(?!s)", b)]
    if len(pages) != 1:
        raise ValueError(f"extend_page needs a one-page PDF, got {len(pages)} pages")
    page = objs[pages[0]]
    res_m = re.search(rb"/Resources (\d+) 0 R", page)
    cont_m = re.search(rb"/Contents (\d+) 0 R", page)
    if res_m is None or cont_m is None:
        raise ValueError("a page without indirect /Resources or /Contents")
    n = max(objs)
    for kind, entries in resources.items():
        d_m = re.search(rb"/%s (\d+) 0 R" % kind.encode("ascii"), objs[int(res_m.group(1))])
        if d_m is None or not objs.get(int(d_m.group(1)), b"").startswith(b"<<"):
            raise ValueError(f"page resources without an /{kind} dictionary")
        refs = b""
        for name, body in entries.items():
            n += 1
            objs[n] = body
            refs += b"/%s %d 0 R " % (name.encode("ascii"), n)
        d = int(d_m.group(1))
        objs[d] = b"<< " + refs + objs[d][2:].lstrip()
    pre_no, post_no = n + 1, n + 2
    # matplotlib's own content in q ... Q: its graphics state does not leak into ours
    objs[pre_no], objs[post_no] = flate_stream(b"q\n"), flate_stream(b"Q\n" + content)
    objs[pages[0]] = page.replace(
        cont_m.group(0),
        b"/Contents [ %d 0 R %s %d 0 R ]" % (pre_no, cont_m.group(0)[10:], post_no),
    )
    return serialize(objs, root, info)


def add_image(
    data: bytes,
    image: tuple[int, int, bytes],
    rect_pt: tuple[float, float, float, float],
    name: str = "MvtFigure",
) -> bytes:
    """A one-page matplotlib PDF with an RGB image drawn over its page, in ``rect_pt``.

    The image is its already-compressed PNG pixels, copied as they are (no decoding, no
    second compression); :func:`extend_page` draws it.

    Parameters
    ----------
    data : bytes
        A one-page PDF as matplotlib writes it (its resources hold an ``/XObject`` dict).
    image : (int, int, bytes)
        ``(width_px, height_px, data)``, data the RGB rows (top row first) as a PNG's image
        data holds them (:func:`mvtest.report.rasterpdf.rgb_image_data`).
    rect_pt : (float, float, float, float)
        ``(x, y, width, height)`` of the image on the page, points from its lower left.
    name : str
        The image's resource name (letters only).

    Raises
    ------
    ValueError
        ``data`` is not such a PDF (a bug: the inputs are mvtest's own).
    """
    w, h, pixels = image
    x, y, pw, ph = rect_pt
    draw = draw_image(name, x, y, pw, ph) + b"\n"
    return extend_page(data, draw, {"XObject": {name: image_object(w, h, pixels)}})
