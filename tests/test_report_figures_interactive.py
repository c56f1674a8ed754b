"""The interactive (plotly) copies of the spectra, cascade maps and 1× curves: the same data as
the static figures, plotly.js embedded once, and — in headless Chromium — rendered and
responding to a zoom and a hover, offline from the one HTML file."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mvtest.report import build_report
from mvtest.report.interactive import (
    INTERACTIVE_PREFIXES,
    decode_array,
    figure_json,
    plotly_figure,
    wants_interactive,
)
from mvtest.report.style import DPI_FILE, lay_out

sys.path.insert(0, str(Path(__file__).parent))
import test_report_fixture as fx  # noqa: E402

# 1-D arrays travel as float64 bytes: exact. The cascade grid travels as float32: 2^-24
# relative rounding, so 1e-6 relative on its log10 / values.
F32_RTOL = 1e-6
SPEC_RE = re.compile(
    r'<script type="application/json" id="plotly-(?P<id>[^"]+)-spec">(?P<spec>.*?)</script>', re.S
)


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    store = fx.make_store(tmp_path_factory.mktemp("inter") / "store").store
    return build_report(store, tmp_path_factory.mktemp("out") / "report", formats="png")


@pytest.fixture(scope="module")
def specs(report):
    text = report.html.read_text(encoding="utf-8")
    return {m["id"]: json.loads(m["spec"].replace("<\\/", "</")) for m in SPEC_RE.finditer(text)}


def _static_lines(ax):
    return [
        (str(ln.get_label()), np.asarray(ln.get_xdata(), float), np.asarray(ln.get_ydata(), float))
        for ln in ax.get_lines()
        if len(ln.get_xdata()) and ln.get_transform() == ax.transData
    ]


def test_the_explored_figures_are_interactive_and_only_those(report, specs):
    ok = {f.id for f in report.figures if f.ok}
    expected = {fid for fid in ok if wants_interactive(fid)}
    assert set(specs) == expected
    # spectra, cascade maps and 1× curves of the fixture
    assert {"fig08_noise_psd", "fig16_compare_spectra", "fig12_amplitude_flexible"} <= expected
    assert "fig14_cascade_force_map_flexible" in expected
    assert "fig14_cascade_force_flexible" not in expected  # the 3-D waterfall stays static
    assert all(p.endswith(("_", "psd", "spectra")) for p in INTERACTIVE_PREFIXES)


def test_interactive_traces_hold_the_static_lines_data(report, specs):
    for fid in ("fig08_noise_psd", "fig16_compare_spectra", "fig12_amplitude_flexible"):
        f = report.figure(fid)
        spec = specs[fid]
        traces = [t for t in spec["data"] if t["type"] == "scatter"]
        static = [line for ax in f.figure.axes for line in _static_lines(ax)]
        by_name = {}
        for t in traces:
            by_name.setdefault(t["name"], []).append((decode_array(t["x"]), decode_array(t["y"])))
        n = 0
        for label, x, y in static:
            if label.startswith("_"):
                continue
            got = by_name[label]
            assert any(
                gx.shape == x.shape
                and np.array_equal(gx, x, equal_nan=True)
                and np.array_equal(gy, y, equal_nan=True)
                for gx, gy in got
            ), (fid, label)
            n += 1
        assert n >= 2, fid
        # the axes: log scale of the spectra, labels kept
        if fid != "fig12_amplitude_flexible":
            assert spec["layout"]["yaxis"]["type"] == "log"
        assert spec["layout"]["xaxis"]["title"]["text"] == f.figure.axes[0].get_xlabel()
    # the 1× curves: two panels, two x axes on the matplotlib panels' positions — as laid out
    # for the PNG, by the worker that drew it: this process' copy is laid out here the same way
    lay = specs["fig12_amplitude_flexible"]["layout"]
    fig = report.figure("fig12_amplitude_flexible").figure
    lay_out(fig, DPI_FILE)  # a no-op where this process drew it (its layout is frozen)
    ax0, ax1 = fig.axes[:2]
    assert lay["xaxis"]["domain"][0] == pytest.approx(ax0.get_position().x0, abs=1e-4)
    assert lay["xaxis2"]["domain"][0] == pytest.approx(ax1.get_position().x0, abs=1e-4)


def test_interactive_cascade_map_is_the_cascade_grid(report, specs):
    fid = "fig14_cascade_force_map_rigid"
    (heat,) = [t for t in specs[fid]["data"] if t["type"] == "heatmap"]
    sp = np.array(fx.SWEEP_RPM)
    fr = fx.FREQ[fx.FREQ <= 2048.0 / 2.56]  # the usable band of the fixture
    amp = fx.cascade_amplitude(sp, fx.FREQ, "rigid", "Fy")[:, fx.FREQ <= 2048.0 / 2.56]
    np.testing.assert_array_equal(decode_array(heat["x"]), fr)
    np.testing.assert_array_equal(decode_array(heat["y"]), sp)
    z = decode_array(heat["z"])
    assert z.shape == amp.shape
    np.testing.assert_allclose(z, np.log10(amp), rtol=F32_RTOL)  # log colour scale
    np.testing.assert_allclose(decode_array(heat["customdata"]), amp, rtol=F32_RTOL)  # hover
    # the order lines are traces too, on top of the map
    names = [t.get("name") for t in specs[fid]["data"]]
    assert names[0] == "cascade" and len(names) > 1


def test_plotly_figure_dict_and_json_agree(report):
    f = report.figure("fig16_compare_spectra")
    spec = plotly_figure(f)
    back = json.loads(figure_json(spec))
    for t, b in zip(spec["data"], back["data"], strict=True):
        np.testing.assert_array_equal(decode_array(b["x"]), np.asarray(t["x"], float))
        np.testing.assert_array_equal(decode_array(b["y"]), np.asarray(t["y"], float))


def test_given_axes_positions_place_the_axes_as_the_layout_does(report, specs, tmp_path):
    # the HTML's specs were built from the drawing workers' positions (build_report's default
    # jobs); this process' own copy laid out here (the independent reference) gives the same
    # spec, axes domains included, to the JSON byte
    from mvtest.report.render import render_figure

    fid = "fig12_amplitude_flexible"
    f = report.figure(fid)
    lay_out(f.figure, DPI_FILE)
    laid_out = figure_json(plotly_figure(f))
    assert json.loads(laid_out) == specs[fid]
    drawn = render_figure(f, tmp_path, ("png",))
    assert len(drawn.axes_positions) == len(f.figure.axes)
    assert figure_json(plotly_figure(f, drawn.axes_positions)) == laid_out
    # a position that is not the layout's moves the plotly axis with it
    moved = [list(p) for p in drawn.axes_positions]
    moved[0][0] += 0.05
    spec = plotly_figure(f, [tuple(p) for p in moved])
    assert spec["layout"]["xaxis"]["domain"][0] == pytest.approx(moved[0][0], abs=1e-4)
    with pytest.raises(ValueError, match=f"figure {fid}: 1 axes positions for"):
        plotly_figure(f, drawn.axes_positions[:1])


def test_plotly_js_is_embedded_once_and_the_csv_is_kept(report, specs):
    text = report.html.read_text(encoding="utf-8")
    assert text.count("* plotly.js v") == 1
    assert "cdn.plot.ly" not in text.split("* plotly.js v", 1)[0]  # nothing fetched
    for fid in specs:
        files = [Path(p).name for p in report.figure(fid).files]
        assert f"{fid}.csv" in files and f"{fid}.png" in files


def test_interactive_off_gives_the_png_page(report, tmp_path):
    store = fx.make_store(tmp_path / "store").store
    s = build_report(store, tmp_path / "out", formats="png", interactive=False)
    text = s.html.read_text(encoding="utf-8")
    assert "plotly.js" not in text and "mvtest-plotly" not in text
    assert len(text) < 0.6 * len(report.html.read_text(encoding="utf-8"))


# ---- in a browser ----------------------------------------------------------------------------

_PROBE = """
<script>
window.addEventListener('load', function(){ setTimeout(function(){
  var out = {};
  document.querySelectorAll('div.mvtest-plotly').forEach(function(el){
    var r = {svg: !!el.querySelector('svg.main-svg'), canvas: !!el.querySelector('canvas'),
             traces: (el.data || []).length};
    out[el.id] = r;
  });
  var el = document.getElementById('plotly-fig16_compare_spectra');
  Plotly.relayout(el, {'xaxis.range': [100, 200]}).then(function(){
    out.zoom = el.layout.xaxis.range;
    Plotly.Fx.hover(el, [{curveNumber: 0, pointNumber: 60}]);
    var ht = el.querySelector('.hovertext');
    out.hover = ht ? ht.textContent : null;
    var pre = document.createElement('pre'); pre.id = 'probe';
    pre.textContent = JSON.stringify(out); document.body.appendChild(pre);
  });
}, 500); });
</script>
"""


def test_interactive_figures_render_and_respond_in_headless_chromium(report, specs, tmp_path):
    exe = next(
        (
            shutil.which(n)
            for n in ("chromium", "chromium-browser", "google-chrome")
            if shutil.which(n)
        ),
        None,
    )
    if exe is None:
        pytest.skip("no chromium binary on PATH (CI installs it: apt-get install chromium)")
    page = tmp_path / "probe.html"
    page.write_text(
        report.html.read_text(encoding="utf-8").replace("</body>", _PROBE + "</body>"),
        encoding="utf-8",
    )
    cmd = [
        exe,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--no-first-run",
        f"--user-data-dir={tmp_path / 'profile'}",
        "--virtual-time-budget=20000",
        "--window-size=1100,2000",
        "--dump-dom",
        page.resolve().as_uri(),
    ]
    proc = subprocess.run(cmd, capture_output=True, timeout=180, check=False)
    assert proc.returncode == 0, proc.stderr.decode(errors="replace")[-2000:]
    m = re.search(r'<pre id="probe">(.*?)</pre>', proc.stdout.decode(errors="replace"), re.S)
    assert m, "the probe did not run: " + proc.stderr.decode(errors="replace")[-2000:]
    import html as _html

    out = json.loads(_html.unescape(m.group(1)))
    divs = {k: v for k, v in out.items() if k.startswith("plotly-")}
    assert set(divs) == {f"plotly-{fid}" for fid in specs}
    for k, v in divs.items():
        assert v["svg"] or v["canvas"], k  # rendered
        assert v["traces"] == len(specs[k.removeprefix("plotly-")]["data"]), k
    assert out["zoom"] == [100, 200]  # the zoom took
    # the hover read-out of point 60 of the first trace: its x value (the frequency, Hz)
    t0 = specs["fig16_compare_spectra"]["data"][0]
    x60 = decode_array(t0["x"])[60]
    assert out["hover"] is not None and f"{x60:.5g}" in out["hover"]


def test_cli_passes_the_figure_options(monkeypatch, tmp_path):
    from typer.testing import CliRunner

    import mvtest.report as rep
    from mvtest.cli import app

    seen = {}

    class _S:
        figures, tables = [], []
        html, pdf = tmp_path / "r.html", tmp_path / "r.pdf"

        def to_dict(self):
            return {"html": str(self.html), "pdf": str(self.pdf), "figures": [], "tables": []}

    def fake(store, out, **kw):
        seen.update(kw)
        return _S()

    monkeypatch.setattr(rep, "build_report", fake, raising=False)
    args = ["report", "ST", "--out", "OUT", "--usable-band-hz", "380", "--json"]
    args += ["--detection-floors", "mine.toml", "--no-interactive"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    assert seen["usable_band_hz"] == 380.0 and seen["interactive"] is False
    assert Path(seen["detection_floors"]) == Path("mine.toml")
    res = CliRunner().invoke(app, ["report", "ST", "--out", "OUT", "--json"])
    assert seen["usable_band_hz"] is None and seen["interactive"] is True
    assert seen["detection_floors"] is None


def test_error_usable_band_not_positive(tmp_path):
    from mvtest.errors import ReportError

    with pytest.raises(ReportError, match=r"usable band -5.0 Hz: must be a frequency > 0"):
        build_report(tmp_path / "nostore", tmp_path / "out", usable_band_hz=-5.0)
