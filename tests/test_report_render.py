"""Drawing the report: the same files for any number of drawing processes, the per-figure
formats asked for and no others, the combined PDF's pages are the PNGs' pixels, and the reduced
tables' one schema is what reduce writes and what the report checks.

Data: the hand-made reduced store of tests/test_report_fixture.py; for the schema's row order,
the shipped sample campaign reduced once."""

from __future__ import annotations

import io
import re
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from mvtest.cli import app
from mvtest.report import build_report
from mvtest.report.rasterpdf import write_raster_pdf

sys.path.insert(0, str(Path(__file__).parent))
import test_report_fixture as fx  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
_DATE = re.compile(r"<tr><th>date \(UTC\)</th><td>[^<]*</td></tr>")


@pytest.fixture(scope="module")
def store(tmp_path_factory) -> Path:
    return fx.make_store(tmp_path_factory.mktemp("render") / "store").store


def _files(d: Path, pattern: str) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(d.glob(pattern))}


def test_parallel_and_serial_drawing_give_the_same_report(store, tmp_path):
    serial = build_report(store, tmp_path / "serial", jobs=1)
    parallel = build_report(store, tmp_path / "parallel", jobs=2)
    a = serial.html.read_text(encoding="utf-8")
    b = parallel.html.read_text(encoding="utf-8")
    # the only line that may differ is the report's date (UTC, to the second)
    assert len(_DATE.findall(a)) == 1
    assert _DATE.sub("", a) == _DATE.sub("", b)
    for pattern in ("*.csv", "*.png"):
        fa = _files(tmp_path / "serial" / "figures", pattern)
        assert fa, pattern
        assert fa == _files(tmp_path / "parallel" / "figures", pattern)
    assert _files(tmp_path / "serial" / "tables", "*.csv") == _files(
        tmp_path / "parallel" / "tables", "*.csv"
    )
    assert serial.pdf.read_bytes() == parallel.pdf.read_bytes()
    # report.pdf: the figure pages drawn by the workers are the serial ones; only the pages
    # with the date may differ: the title page and the provenance (the last page or two)
    from test_report_pdfmerge import _pages

    pa, pb = _pages(serial.document_pdf.read_bytes()), _pages(parallel.document_pdf.read_bytes())
    assert len(pa) == len(pb) == serial.pdf_pages == parallel.pdf_pages
    diff = [i for i, (x, y) in enumerate(zip(pa, pb, strict=True)) if x != y]
    assert all(i == 0 or i >= len(pa) - 2 for i in diff), diff
    assert [(f.id, f.status, [Path(p).name for p in f.files]) for f in serial.figures] == [
        (f.id, f.status, [Path(p).name for p in f.files]) for f in parallel.figures
    ]
    # the summary keeps every figure object, whichever process drew it
    assert all(f.figure is not None for f in parallel.figures if f.ok)


def test_formats_png_writes_no_vector_copies_and_all_three_write_all(store, tmp_path):
    runner = CliRunner()
    only = tmp_path / "png"
    res = runner.invoke(app, ["report", str(store), "--out", str(only), "--formats", "png"])
    assert res.exit_code == 0, res.output
    figs = only / "figures"
    assert list(figs.glob("*.png")) and not list(figs.glob("*.svg"))
    assert not list(figs.glob("*.pdf"))
    every = tmp_path / "all"
    res = runner.invoke(
        app, ["report", str(store), "--out", str(every), "--formats", "png,svg,pdf", "--jobs", "2"]
    )
    assert res.exit_code == 0, res.output
    stems = {p.stem for p in (every / "figures").glob("*.png")}
    assert stems == {p.stem for p in figs.glob("*.png")}
    for ext in ("svg", "pdf"):
        assert {p.stem for p in (every / "figures").glob(f"*.{ext}")} == stems, ext
    assert (every / "figures" / f"{min(stems)}.pdf").read_bytes()[:5] == b"%PDF-"
    assert b"<svg" in (every / "figures" / f"{min(stems)}.svg").read_bytes()[:400]
    # the default is PNG only
    default = tmp_path / "default"
    assert runner.invoke(app, ["report", str(store), "--out", str(default)]).exit_code == 0
    assert not list((default / "figures").glob("*.svg"))
    assert not list((default / "figures").glob("*.pdf"))


def _pdf_objects(data: bytes) -> dict[int, bytes]:
    """Objects of a PDF found through its xref table (so the table's offsets are checked)."""
    start = int(data.rsplit(b"startxref\n", 1)[1].split(b"\n", 1)[0])
    assert data[start : start + 5] == b"xref\n"
    lines = data[start:].split(b"\n")
    first, count = map(int, lines[1].split())
    objs = {}
    for k in range(first + 1, first + count):
        off = int(lines[2 + k - first][:10])
        head = f"{k} 0 obj\n".encode()
        assert data[off : off + len(head)] == head, k
        objs[k] = data[off + len(head) : data.index(b"\nendobj\n", off)]
    return objs


def _image_rgb(img: bytes) -> np.ndarray:
    """The RGB pixels of one PDF image object (FlateDecode, PNG predictors: width x height x 3)."""
    w = int(re.search(rb"/Width (\d+)", img).group(1))
    h = int(re.search(rb"/Height (\d+)", img).group(1))
    n = int(re.search(rb"/Length (\d+)", img).group(1))
    body = img[img.index(b"stream\n") + 7 :]
    assert body[n:] == b"\nendstream"
    assert f"/Predictor 15 /Colors 3 /BitsPerComponent 8 /Columns {w} >>".encode() in img
    from test_report_pdfmerge import decode_image_stream

    return decode_image_stream(w, h, body[:n])


def test_combined_pdf_pages_are_the_png_pixels(store, tmp_path):
    from PIL import Image

    rep = build_report(store, tmp_path / "r", jobs=1)
    objs = _pdf_objects(rep.pdf.read_bytes())
    images = [o for o in objs.values() if b"/Subtype /Image" in o]
    drawn = [f for f in rep.figures if f.ok]
    assert len(images) == len(drawn)
    pages = [o for o in objs.values() if b"/Type /Page " in o]
    assert len(pages) == len(drawn)
    # round trip: the page image decompresses to the figure's PNG pixels, exactly
    for f, img in zip(drawn, images, strict=True):
        rgb = _image_rgb(img)
        png = next(p for p in f.files if p.endswith(".png"))
        with Image.open(png) as im:
            assert np.array_equal(rgb, np.asarray(im.convert("RGB"))), f.id


def _png_rgb(path: str) -> np.ndarray:
    from PIL import Image

    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"))


def test_report_pdf_figure_pages_hold_the_png_pixels_and_vector_stays_available(store, tmp_path):
    raster = build_report(store, tmp_path / "raster", jobs=1, vector_pdf=False)
    vector = build_report(store, tmp_path / "vector", jobs=1)  # the default
    # the HTML, the figures and the tables do not depend on how report.pdf draws its figures
    a = raster.html.read_text(encoding="utf-8")
    b = vector.html.read_text(encoding="utf-8")
    assert _DATE.sub("", a) == _DATE.sub("", b)
    for pattern in ("*.png", "*.csv"):
        got = _files(tmp_path / "raster" / "figures", pattern)
        assert got and got == _files(tmp_path / "vector" / "figures", pattern)
    assert raster.pdf_pages == vector.pdf_pages
    data = raster.document_pdf.read_bytes()
    objs = _pdf_objects(data)
    drawn = [f for f in raster.figures if f.ok]
    pngs = {f.id: _png_rgb(next(p for p in f.files if p.endswith(".png"))) for f in drawn}
    # every figure page names its image in its XObject resources: one per figure
    refs = [int(k) for o in objs.values() for k in re.findall(rb"/MvtFigure (\d+) 0 R", o)]
    assert len(refs) == len(drawn)
    seen = []
    for k in refs:
        rgb = _image_rgb(objs[k])
        # round trip: exactly one figure's PNG pixels (the page order is the document's)
        match = [fid for fid, px in pngs.items() if px.shape == rgb.shape and (px == rgb).all()]
        assert len(match) == 1, match
        seen += match
    assert sorted(seen) == sorted(pngs)
    # placed undistorted inside the A4 page (595.44 x 841.68 pt): the drawing operator's
    # scale keeps the pixels' aspect to the 4 decimals written (1e-3 relative)
    from test_report_pdfmerge import _pages

    placed = [
        re.search(rb"q ([\d.]+) 0 0 ([\d.]+) ([\d.]+) ([\d.]+) cm /MvtFigure Do Q", c)
        for _box, c in _pages(data)
    ]
    placed = [tuple(float(v) for v in m.groups()) for m in placed if m]
    assert len(placed) == len(drawn)
    ratios = sorted(pw / ph for pw, ph, _x, _y in placed)
    want = sorted(px.shape[1] / px.shape[0] for px in pngs.values())
    assert np.allclose(ratios, want, rtol=1e-3)
    assert all(
        x >= 0 and y >= 0 and x + pw <= 595.44 and y + ph <= 841.68 for pw, ph, x, y in placed
    )
    # the vector document draws the figures; only those with figure-level artists (which
    # cannot be moved onto a page, pdfdoc._movable) keep their pixels
    from mvtest.report.pdfdoc import _movable

    fixed = sum(not _movable(f.figure) for f in vector.figures if f.ok)
    assert fixed < len(drawn)
    assert len(re.findall(rb"/MvtFigure \d+ 0 R", vector.document_pdf.read_bytes())) == fixed


def test_one_draw_png_is_the_two_draw_savefig_png(store):
    """The layout run first (style.lay_out), then one draw: the bytes of savefig's own PNG."""
    from PIL import Image

    from mvtest.report.data import load_reduced
    from mvtest.report.figures import ReportOptions, build_figures
    from mvtest.report.rasterpdf import png_image_data
    from mvtest.report.render import _draw_png
    from mvtest.report.style import DPI_FILE, lay_out

    r = load_reduced(store)
    old = [f for f in build_figures(r, None, ReportOptions()) if f.ok and f.figure is not None]
    new = [f for f in build_figures(r, None, ReportOptions()) if f.ok and f.figure is not None]
    assert old and [f.id for f in old] == [f.id for f in new]
    for a, b in zip(old, new, strict=True):
        assert a.figure.get_layout_engine() is not None, a.id  # the case that matters
        buf = io.BytesIO()  # savefig's own PNG: a dry draw for the layout, then a draw
        a.figure.savefig(buf, format="png", dpi=DPI_FILE, metadata={"Software": "mvtest report"})
        lay_out(b.figure, DPI_FILE)
        assert b.figure.get_layout_engine() is None  # not even a placeholder: one draw
        png, page = _draw_png(b.figure, DPI_FILE)
        with Image.open(buf) as ref, Image.open(io.BytesIO(png)) as got:
            # the same pixels; a report figure is opaque, so its PNG is RGB
            assert ref.mode == "RGBA" and got.mode == "RGB", a.id
            want = np.asarray(ref)
            assert (want[..., 3] == 255).all(), a.id
            assert np.array_equal(np.asarray(got), want[..., :3]), a.id
            assert got.info.get("Software") == "mvtest report"
            assert got.info["dpi"] == ref.info["dpi"]  # pHYs: pixels per metre, as savefig's
        # the PDF page's image is the PNG's own image data
        assert page == (*png_image_data(png)[:2], DPI_FILE, png_image_data(png)[2]), a.id


def test_raster_pdf_page_size_and_transparent_pixels_on_white(tmp_path):
    # a 144 x 72 px image at 144 dpi is 1 x 0.5 inch: 72 x 36 pt
    from mvtest.report.rasterpdf import rgb_image_data

    rgb = np.resize(np.arange(256, dtype=np.uint8), (72, 144, 3))
    write_raster_pdf(tmp_path / "a.pdf", [(144, 72, 144, rgb_image_data(rgb))])
    objs = _pdf_objects((tmp_path / "a.pdf").read_bytes())
    page = next(o for o in objs.values() if b"/Type /Page " in o)
    assert b"/MediaBox [0 0 72.0000 36.0000]" in page
    assert any(b"/Type /Catalog" in o for o in objs.values())
    (img,) = [o for o in objs.values() if b"/Subtype /Image" in o]
    assert np.array_equal(_image_rgb(img), rgb)

    from mvtest.report.render import _draw_png
    from mvtest.report.style import new_figure

    fig = new_figure(1.0, 1.0)
    fig.patch.set_alpha(0.0)  # transparent background: the page must show white
    png, (w, h, dpi, data) = _draw_png(fig, 20)
    from PIL import Image

    with Image.open(io.BytesIO(png)) as im:
        assert im.mode == "RGBA" and (np.asarray(im)[..., 3] == 0).all()  # the PNG keeps alpha
    px = _image_rgb(rasterpdf_image(w, h, data))
    assert (w, h, dpi) == (20, 20, 20) and (px == 255).all()


def test_png_image_data_takes_only_an_rgb_png():
    from PIL import Image

    from mvtest.report.rasterpdf import png_image_data

    with pytest.raises(ValueError, match="not a PNG"):
        png_image_data(b"GIF89a")
    buf = io.BytesIO()
    Image.new("RGBA", (3, 2)).save(buf, format="png")
    with pytest.raises(ValueError, match="not an 8-bit RGB non-interlaced PNG"):
        png_image_data(buf.getvalue())
    buf = io.BytesIO()
    Image.new("RGB", (3, 2), (1, 2, 3)).save(buf, format="png")
    w, h, data = png_image_data(buf.getvalue())
    assert (w, h) == (3, 2)
    assert (_image_rgb(rasterpdf_image(w, h, data)) == (1, 2, 3)).all()


def test_rgb_png_round_trip_through_pillow():
    from PIL import Image

    from mvtest.report.rasterpdf import png_image_data, rgb_png

    rgb = np.random.default_rng(3).integers(0, 256, (7, 5, 3), dtype=np.uint8)
    png = rgb_png(rgb[:, :, :], 150, {"Software": "mvtest report"})
    with Image.open(io.BytesIO(png)) as im:
        im.load()  # every chunk's CRC checked, the image data inflated
        assert im.mode == "RGB" and np.array_equal(np.asarray(im), rgb)
        assert im.info["Software"] == "mvtest report"
        ref = io.BytesIO()
        Image.fromarray(rgb).save(ref, format="png", dpi=(150, 150))
        with Image.open(ref) as pil:
            assert im.info["dpi"] == pil.info["dpi"]  # pHYs rounded as Pillow rounds it
    # a strided view (the RGB of an RGBA canvas) is encoded as its pixels
    rgba = np.concatenate([rgb, np.full((7, 5, 1), 255, np.uint8)], axis=2)
    assert rgb_png(rgba[..., :3], 150) == rgb_png(rgb, 150)
    assert png_image_data(png)[:2] == (5, 7)


def rasterpdf_image(w: int, h: int, data: bytes) -> bytes:
    """A page's image object as write_raster_pdf writes it (for :func:`_image_rgb`)."""
    from mvtest.report.rasterpdf import image_dict

    return image_dict(w, h, len(data)) + b"\nstream\n" + data + b"\nendstream"


# ---- the tables' schema ----------------------------------------------------------------------


def test_reduce_and_report_use_the_one_schema():
    import mvtest.reduce.pipeline as rp
    import mvtest.report.data as rd
    import mvtest.tables_schema as ts

    assert rp.COLUMNS is ts.COLUMNS and rp.APPENDED is ts.APPENDED
    assert rd.REQUIRED_COLUMNS is ts.REQUIRED_COLUMNS and rd.TABLES == ts.TABLE_NAMES
    for name, t in ts.SCHEMAS.items():
        names = t.column_names + t.appended_names
        assert len(set(names)) == len(names), name
        assert set(t.required) <= set(names), name
        for c in t.columns + t.appended:
            assert c.dtype in ("str", "float", "int", "bool"), (name, c)
            # rpm and Hz only where the name says so (SI inside, edges named)
            if c.unit in ("rpm", "Hz"):
                assert c.name.endswith(f"_{c.unit.lower()}"), (name, c)


def test_report_reads_label_columns_as_text(tmp_path):
    out = fx.make_store(tmp_path / "store").store
    runs = out / "reduced" / "runs.csv"
    df = pd.read_csv(runs)
    df["configuration"] = df["configuration"].map({"flexible": "1", "rigid": "2"}).fillna("3")
    df.to_csv(runs, index=False)
    from mvtest.report.data import load_reduced

    got = load_reduced(out).table("runs")
    assert set(got["configuration"]) <= {"1", "2", "3"}


def test_reduced_tables_follow_their_schema(sample_reduced):
    from mvtest.tables_schema import SCHEMAS

    for name, t in SCHEMAS.items():
        path = sample_reduced / f"{name}.csv"
        assert path.is_file(), name
        header = path.read_text(encoding="utf-8").splitlines()[0].split(",")
        fixed = list(t.column_names)
        assert header[: len(fixed)] == fixed, name
        tail = [c for c in header if c in t.appended_names]
        assert tail == [c for c in t.appended_names if c in header], name
        assert header[len(header) - len(tail) :] == tail, name
        df = pd.read_csv(path)
        keys = list(t.sort_keys)
        assert keys and set(keys) <= set(df.columns), name
        # ascending in the sort keys: a stable sort leaves the rows where they are
        assert (df.sort_values(keys, kind="stable").index == df.index).all(), name


def _titled(fixed: bool, scale: float, top: bool, width_in: float):
    """A one-axes report figure laid out and drawn at DPI_FILE: (fig, ax, RGBA pixels).

    ``fixed``: titled by :func:`style_axes` (y = 1); else matplotlib's automatic placement.
    """
    from mvtest.report.style import DPI_FILE, FONT_SIZE, lay_out, new_figure, style_axes

    title = "A rather long title that spans most of the width of these axes"
    fig = new_figure(width_in, 3.0)
    ax = fig.add_subplot(111)
    ax.plot([0.0, 1.0, 2.0], [scale, 3.0 * scale, 2.0 * scale])
    style_axes(ax, "time (s)", "force (N)", title if fixed else None)
    if not fixed:
        ax.set_title(title, fontsize=FONT_SIZE + 1)
    if top:
        ax.xaxis.tick_top()
        ax.xaxis.set_label_position("top")
    lay_out(fig, DPI_FILE)
    fig.savefig(io.BytesIO(), format="rgba", dpi=DPI_FILE)
    return fig, ax, np.asarray(fig.canvas.buffer_rgba()).copy()


@pytest.mark.parametrize("scale", [1.0, 1e-9, 1e9])
def test_fixed_title_is_where_matplotlib_places_it(scale):
    """Ticks at the bottom (a report axes), an offset text or none: the title fixed at the top
    of the axes gives the pixels of matplotlib's own (per-draw) placement, exactly."""
    fixed = _titled(True, scale, False, 6.0)
    auto = _titled(False, scale, False, 6.0)
    assert fixed[1]._autotitlepos is False and auto[1]._autotitlepos  # what is compared
    assert (scale != 1.0) == bool(fixed[1].yaxis.offsetText.get_text())
    assert np.array_equal(fixed[2], auto[2])


@pytest.mark.parametrize(("scale", "top"), [(1e-9, False), (1e9, False), (1.0, True)])
def test_fixed_title_clears_an_offset_text_or_top_ticks(scale, top):
    """On narrow axes the y offset text (``1e-9``) reaches the title, as do tick labels at the
    top: the title is moved above them. Checked on the drawn figure's extents at its
    dpi (tolerance 0.01 px: the extents are floats of the same renderer)."""
    from mvtest.report.style import DPI_FILE

    fig, ax, _ = _titled(True, scale, top, 3.2)
    fig.dpi = DPI_FILE  # as drawn (the offset text's place is in pixels of the last draw)
    r = fig.canvas.get_renderer()
    low = ax.title.get_window_extent(r).ymin
    if top:
        reach = ax.xaxis.get_tightbbox(r).ymax
    else:
        ax.yaxis.get_tightbbox(r)
        reach = ax.yaxis.offsetText.get_window_extent(r).ymax
    assert ax.title.get_position()[1] > 1.0  # it was moved
    assert low >= reach - 0.01
    assert ax.title.get_window_extent(r).ymax <= fig.bbox.ymax + 0.01  # room made for it


def test_plain_log_labels_read_as_the_mathtext_ones():
    """The labels of a log axis as plain text: decades, a labelled minor tick (2×10ⁿ), the
    plain numbers matplotlib writes near 1, and what has no plain form left as mathtext."""
    from mvtest.report.style import plain_label

    assert plain_label(r"$\mathdefault{10^{-3}}$") == "10⁻³"
    assert plain_label(r"$\mathdefault{10^{12}}$") == "10¹²"
    assert plain_label(r"$\mathdefault{2\times10^{3}}$") == "2×10³"
    assert plain_label(r"$\mathdefault{1}$") == "1"
    assert plain_label(r"$\mathdefault{-10^{2}}$") == "\N{MINUS SIGN}10²"
    assert plain_label(r"$\mathdefault{10^{2.50}}$") == r"$\mathdefault{10^{2.50}}$"
    assert plain_label("3.5") == "3.5"


def test_report_log_axes_draw_no_mathtext_and_label_the_same_ticks():
    """Every log axis of a figure, colour bar included: after plain_log_labels the drawn tick
    labels hold no mathtext, and the same ticks are labelled as before, with the same values
    (each plain label read back as a number, to 1e-12 relative: the label's digits)."""
    from matplotlib.colors import LogNorm

    from mvtest.report.style import DPI_FILE, lay_out, new_figure, plain_log_labels

    def draw(plain: bool):
        fig = new_figure(6.0, 3.0)
        ax = fig.add_subplot(111)
        ax.loglog([1e-4, 3e2], [2e-9, 5e-1])
        im = ax.imshow([[1e-6, 1.0]], norm=LogNorm(), extent=(1e-4, 3e2, 2e-9, 5e-1))
        fig.colorbar(im, ax=ax)
        if plain:
            plain_log_labels(fig)
        lay_out(fig, DPI_FILE)
        fig.savefig(io.BytesIO(), format="rgba", dpi=DPI_FILE)
        return [
            [(t.get_loc(), t.label1.get_text()) for t in axis.get_major_ticks()]
            for a in fig.axes
            for axis in (a.xaxis, a.yaxis)
        ]

    def value(label: str) -> float:
        sup = str.maketrans("⁰¹²³⁴⁵⁶⁷⁸⁹⁻", "0123456789-")
        mant, _, exp = label.replace("\N{MINUS SIGN}", "-").partition("10")
        if not exp:
            return float(label)
        return (float(mant.rstrip("×")) if mant else 1.0) * 10.0 ** int(exp.translate(sup))

    before, after = draw(False), draw(True)
    assert any("$" in lab for axis in before for _, lab in axis)  # mathtext to begin with
    assert len(before) == len(after) == 4  # the axes and the colour bar, x and y each
    for b, a in zip(before, after, strict=True):
        assert [loc for loc, _ in b] == [loc for loc, _ in a]
        for (loc, lb), (_, la) in zip(b, a, strict=True):
            assert "$" not in la
            assert bool(lb) == bool(la)
            if la:
                assert value(la) == pytest.approx(loc, rel=1e-12)
