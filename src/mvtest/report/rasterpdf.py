"""``report_figures.pdf``: one page per figure, each page the figure's PNG pixels.

The pages reuse the PNGs already encoded for the figure files and the HTML: a PNG's image data
(its IDAT chunks: zlib of the rows, each row behind its PNG filter byte) is a PDF FlateDecode
stream with PNG predictors (``/DecodeParms << /Predictor 15 … >>``, PDF 1.2 and later), so a
page costs neither another draw nor another compression. The vector copies are the per-figure
``<id>.pdf`` files (``mvtest report --formats pdf``).

The file is a minimal PDF 1.4: per page an image XObject (8-bit DeviceRGB) drawn over the whole
page, the page as large as the figure (pixels x 72 / dpi points). It holds no date, so the same
figures give the same bytes.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Sequence
from pathlib import Path

import numpy as np

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

#: zlib level of the figures' image data (:func:`rgb_image_data`). Measured on the 41 figures
#: of the sample report (120 MB of rows): level 6 (zlib's default) 0.68 s of CPU for 5.95 MB,
#: level 3 0.33 s for 6.59 MB, level 1 0.30 s for 7.02 MB. The pixels are the same at any
#: level; 3 halves the cost for 11 % more bytes.
PNG_DEFLATE_LEVEL = 3


def image_dict(width: int, height: int, length: int) -> bytes:
    """The dictionary of an image XObject holding :func:`png_image_data` (8-bit RGB rows)."""
    return (
        b"<< /Type /XObject /Subtype /Image /Width %d /Height %d /ColorSpace /DeviceRGB "
        b"/BitsPerComponent 8 /Filter /FlateDecode /DecodeParms << /Predictor 15 /Colors 3 "
        b"/BitsPerComponent 8 /Columns %d >> /Length %d >>" % (width, height, width, length)
    )


def image_object(width: int, height: int, data: bytes) -> bytes:
    """An image XObject's body: :func:`image_dict`, then ``data`` (PNG image data) as stream."""
    return image_dict(width, height, len(data)) + b"\nstream\n" + data + b"\nendstream"


def draw_image(name: str, x_pt: float, y_pt: float, width_pt: float, height_pt: float) -> bytes:
    """The content operators drawing image XObject ``name`` in a box (points, lower left)."""
    return b"q %.4f 0 0 %.4f %.4f %.4f cm /%s Do Q" % (
        width_pt,
        height_pt,
        x_pt,
        y_pt,
        name.encode("ascii"),
    )


def flate_stream(content: bytes) -> bytes:
    """The body of a stream object holding ``content`` deflated (zlib's default level)."""
    z = zlib.compress(content)
    return b"<< /Length %d /Filter /FlateDecode >>\nstream\n" % len(z) + z + b"\nendstream"


def png_image_data(png: bytes) -> tuple[int, int, bytes]:
    """``(width, height, data)`` of an 8-bit RGB, non-interlaced PNG: its IDAT chunks joined.

    ``data`` is a PDF image stream as it is (:func:`image_dict`): no decoding, no second
    compression.

    Raises
    ------
    ValueError
        Not such a PNG (a bug: the PNGs are mvtest's own).
    """
    if png[:8] != _PNG_SIGNATURE:
        raise ValueError("not a PNG")
    pos, idat, head = 8, [], None
    while pos + 8 <= len(png):
        n, kind = struct.unpack(">I4s", png[pos : pos + 8])
        body = png[pos + 8 : pos + 8 + n]
        if kind == b"IHDR":
            head = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat.append(body)
        elif kind == b"IEND":
            break
        pos += 12 + n
    if head is None or head[2:] != (8, 2, 0, 0, 0) or not idat:
        raise ValueError(f"not an 8-bit RGB non-interlaced PNG (IHDR {head})")
    return head[0], head[1], b"".join(idat)


def rgb_image_data(rgb: np.ndarray, level: int = PNG_DEFLATE_LEVEL) -> bytes:
    """The image stream of ``rgb`` (height, width, 3) uint8: every row unfiltered, deflated.

    A PNG's image data and a PDF image stream at once (:func:`image_dict`). Rows without a
    PNG filter: on the report's figures (flat colours, thin lines) they deflate smaller than
    Pillow's adaptive per-row filters, in half its time.
    """
    h, w, _ = rgb.shape
    rows = np.zeros((h, 1 + 3 * w), dtype=np.uint8)  # filter byte 0 ("None") per row
    rows[:, 1:] = rgb.reshape(h, 3 * w)
    return zlib.compress(rows.tobytes(), level)


def rgb_png(rgb: np.ndarray, dpi: float, text: dict[str, str] | None = None) -> bytes:
    """An 8-bit RGB PNG of ``rgb`` (height, width, 3) uint8, with its dpi and text chunks.

    :func:`image_png` of :func:`rgb_image_data`.
    """
    return image_png(rgb.shape[1], rgb.shape[0], rgb_image_data(rgb), dpi, text)


def image_png(
    width: int, height: int, data: bytes, dpi: float, text: dict[str, str] | None = None
) -> bytes:
    """The 8-bit RGB PNG whose image data is ``data`` (:func:`rgb_image_data`).

    The chunks Pillow writes for ``savefig``: IHDR, the text (``tEXt``, Latin-1), the
    resolution (``pHYs``, pixels per metre rounded as Pillow rounds them), one IDAT, IEND.
    """

    def chunk(kind: bytes, body: bytes) -> bytes:
        crc = zlib.crc32(body, zlib.crc32(kind))
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", crc)

    ppm = int(dpi / 0.0254 + 0.5)
    parts = [_PNG_SIGNATURE, chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))]
    for k, v in (text or {}).items():
        parts.append(chunk(b"tEXt", k.encode("latin-1") + b"\0" + v.encode("latin-1")))
    parts.append(chunk(b"pHYs", struct.pack(">IIB", ppm, ppm, 1)))
    parts.append(chunk(b"IDAT", data))
    parts.append(chunk(b"IEND", b""))
    return b"".join(parts)


def write_raster_pdf(
    path: Path, pages: Sequence[tuple[int, int, int, bytes]], creator: str = "mvtest report"
) -> None:
    """Write ``pages`` to ``path`` as a PDF, one image per page.

    Parameters
    ----------
    path : Path
        The PDF written (replaced).
    pages : sequence of (width_px, height_px, dpi, data)
        ``data`` is the RGB image, rows top to bottom, as a PNG holds them: each row behind
        its PNG filter byte, deflated (:func:`png_image_data`, :func:`rgb_image_data`).
    creator : str
        The document's ``/Creator`` (ASCII, no parentheses or backslashes).
    """
    objs: list[bytes] = []  # object k + 1 is objs[k]

    def add(body: bytes) -> int:
        objs.append(body)
        return len(objs)

    catalog = add(b"")  # filled once the page tree's number is known
    tree = add(b"")
    info = add(f"<< /Creator ({creator}) /Producer ({creator}) >>".encode("ascii"))
    kids = []
    for w, h, dpi, data in pages:
        pw, ph = w * 72.0 / dpi, h * 72.0 / dpi
        img = add(image_object(w, h, data))
        draw = f"q {pw:.4f} 0 0 {ph:.4f} 0 0 cm /Im0 Do Q".encode("ascii")
        content = add(
            f"<< /Length {len(draw)} >>\nstream\n".encode("ascii") + draw + b"\nendstream"
        )
        kids.append(
            add(
                f"<< /Type /Page /Parent {tree} 0 R /MediaBox [0 0 {pw:.4f} {ph:.4f}] "
                f"/Resources << /XObject << /Im0 {img} 0 R >> >> /Contents {content} 0 R >>".encode(
                    "ascii"
                )
            )
        )
    objs[catalog - 1] = f"<< /Type /Catalog /Pages {tree} 0 R >>".encode("ascii")
    objs[tree - 1] = (
        f"<< /Type /Pages /Kids [{' '.join(f'{k} 0 R' for k in kids)}] /Count {len(kids)} >>"
    ).encode("ascii")
    out = bytearray(b"%PDF-1.4\n%\xe2\xe3\xcf\xd3\n")
    offsets = []
    for k, body in enumerate(objs, start=1):
        offsets.append(len(out))
        out += f"{k} 0 obj\n".encode("ascii") + body + b"\nendobj\n"
    xref = len(out)
    out += f"xref\n0 {len(objs) + 1}\n0000000000 65535 f \n".encode("ascii")
    out += b"".join(f"{o:010d} 00000 n \n".encode("ascii") for o in offsets)
    out += (
        f"trailer\n<< /Size {len(objs) + 1} /Root {catalog} 0 R /Info {info} 0 R >>\n"
        f"startxref\n{xref}\n%%EOF\n"
    ).encode("ascii")
    Path(path).write_bytes(bytes(out))
