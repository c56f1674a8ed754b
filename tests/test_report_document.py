"""The report as a document: the summary page (and its JSON), failed and missing runs, the
table of contents, numbering, engineering-unit tables, report.pdf (A4, page count, its
text) and the page in headless Chromium at 390 px."""

from __future__ import annotations

import html.parser
import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest
from typer.testing import CliRunner

import test_report_fixture as fx
from mvtest.cli import app
from mvtest.io.store import Store
from mvtest.report import build_report
from mvtest.report.summary import natural_key, split_warnings
from mvtest.report.tables import display_table

REQ = """
[requirements]
operating_range_rpm = [0, 3000]
critical_speed_margin_pct = 16

[[requirements.harmonic]]
quantity = ["Fx", "Fy"]
order = 1
configuration = "flexible"
envelope = [[1, 0.1], [1000, 0.1]]

[[requirements.min_detectable]]
quantity = "Fy"
max = 0.002
"""


def _inject_failures(store: Path) -> None:
    """A failed ingest, a failed reduce and a missing run of the flexible yz ladder."""
    s = Store.create_or_open(store, lock=False)
    camp = s.campaign()
    runs = [
        {
            "run_id": rid,
            "kind": "spin",
            "system": "seismic",
            "configuration": "flexible",
            "plane": "yz",
            "speed_rpm": sp,
            "added_mass_kg": 0.0,
        }
        for rid, sp in (
            ("flex-yz-3400-r3", 3400.0),
            ("flex-yz-2000-r3", 2000.0),
            ("bad-run", 4500.0),
        )
    ]
    camp["manifest_runs"] = runs
    camp["ingest_failed"] = {"bad-run": "run bad-run in campaign.toml: NaN samples in channel a1"}
    s.write_campaign(camp)
    s.close()
    (store / "reduced" / "reduce-state.json").write_text(
        json.dumps({"failed": {"flex-yz-2000-r3": "run flex-yz-2000-r3: tacho unreadable"}})
    )


@pytest.fixture(scope="module")
def doc(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("doc")
    store = fx.make_store(tmp / "store").store
    _inject_failures(store)
    (tmp / "req.toml").write_text(REQ)
    rep = build_report(store, tmp / "out", requirements=tmp / "req.toml", formats="png,svg", jobs=1)
    return rep, tmp


class _Parse(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.ids, self.hrefs, self.srcs, self.meta = [], [], [], []
        self.captions: list[str] = []
        self._cap = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if "id" in a:
            self.ids.append(a["id"])
        if "href" in a:
            self.hrefs.append(a["href"])
        if "src" in a:
            self.srcs.append(a["src"])
        if tag == "meta":
            self.meta.append(a)
        if tag in ("figcaption", "h3"):
            self._cap = []

    def handle_endtag(self, tag):
        if tag in ("figcaption", "h3") and self._cap is not None:
            self.captions.append("".join(self._cap))
            self._cap = None

    def handle_data(self, data):
        if self._cap is not None:
            self._cap.append(data)


def _parse(path: Path) -> _Parse:
    p = _Parse()
    p.feed(path.read_text(encoding="utf-8"))
    p.close()
    return p


def test_summary_json_keys(doc):
    rep, _ = doc
    d = json.loads(json.dumps(rep.to_dict()))  # JSON-able (NaN -> null)
    s = d["summary"]
    assert set(s) >= {
        "campaign",
        "verdict",
        "counts",
        "requirements",
        "loads",
        "configurations",
        "checks",
        "runs",
        "warnings",
    }
    assert s["verdict"] == "FAIL" and s["counts"]["fail"] >= 1  # yz critical speed: 15 % < 16 %
    assert s["requirements"]["source"].endswith("req.toml")
    assert isinstance(s["warnings"], list) and all(isinstance(w, str) for w in s["warnings"])
    e = next(
        e for e in s["configurations"] if e["configuration"] == "flexible" and e["axis"] == "y"
    )
    for key in (
        "system",
        "configuration",
        "axis",
        "plane",
        "test_only",
        "force",
        "moment",
        "critical_speed",
        "peak_1x_force_N",
        "peak_1x_force_speed_rpm",
        "peak_1x_moment_Nm",
        "noise_rms_force_N",
        "min_detectable_force_N",
        "band_rms",
        "checks",
        "affected_by",
        "warnings",
    ):
        assert key in e, key
    assert e["system"] == "seismic"
    assert e["critical_speed"]["rpm"] == pytest.approx(fx.CRIT[("flexible", "yz")])
    # the peak 1× is the mean over the ±10 % repeats: the law itself, at the top speed
    assert e["peak_1x_force_N"] == pytest.approx(
        fx.sweep_amplitude("flexible", "yz", 5000.0), rel=1e-9
    )
    assert e["peak_1x_force_speed_rpm"] == 5000.0
    assert (rep.out_dir / "summary.json").is_file()
    assert json.loads((rep.out_dir / "summary.json").read_text())["verdict"] == "FAIL"


def test_failed_and_missing_runs_reach_the_summary_and_flag_their_ladder(doc):
    rep, _ = doc
    runs = rep.summary["runs"]
    failed = {i["run_id"]: i for i in runs["failed"]}
    assert failed["bad-run"]["stage"] == "ingest" and "NaN samples" in failed["bad-run"]["reason"]
    assert failed["flex-yz-2000-r3"]["stage"] == "reduce"
    assert "tacho unreadable" in failed["flex-yz-2000-r3"]["reason"]
    missing = {i["run_id"]: i for i in runs["missing"]}
    assert missing["flex-yz-3400-r3"]["reason"] == "in the manifest but not in the store"
    e = next(
        e
        for e in rep.summary["configurations"]
        if e["configuration"] == "flexible" and e["axis"] == "y"
    )
    assert {a["run_id"] for a in e["affected_by"]} == {
        "bad-run",
        "flex-yz-2000-r3",
        "flex-yz-3400-r3",
    }
    assert any("critical speed" in w and "flex-yz-3400-r3" in w for w in e["warnings"])
    # the x axis (xz plane) lost nothing
    ex = next(
        e
        for e in rep.summary["configurations"]
        if e["configuration"] == "flexible" and e["axis"] == "x"
    )
    assert ex["affected_by"] == [] and ex["warnings"] == []
    text = rep.html.read_text()
    for rid in ("bad-run", "flex-yz-2000-r3", "flex-yz-3400-r3"):
        assert rid in text.split('id="summary-runs"')[1].split("</table>")[0]


def test_toc_anchors_resolve_and_numbering_is_sequential(doc):
    rep, _ = doc
    p = _parse(rep.html)
    assert any(m.get("name") == "viewport" for m in p.meta)
    anchors = [h[1:] for h in p.hrefs if h.startswith("#")]
    assert len(anchors) > 20
    assert set(anchors) <= set(p.ids)
    assert p.srcs and all(s.startswith("data:image/png;base64,") for s in p.srcs)
    # every other link is a file of the report directory that exists
    files = [h for h in p.hrefs if not h.startswith("#")]
    assert files and all((rep.out_dir / h).is_file() for h in files), files
    assert any(h.endswith(".svg") for h in files) and any(h.endswith(".csv") for h in files)
    figs = [int(m.group(1)) for c in p.captions if (m := re.match(r"Figure (\d+)\.", c))]
    tabs = [int(m.group(1)) for c in p.captions if (m := re.match(r"Table (\d+)\.", c))]
    assert figs == list(range(1, len(figs) + 1)) and len(figs) == sum(f.ok for f in rep.figures)
    assert tabs == list(range(1, len(tabs) + 1)) and len(tabs) == 3 + sum(t.ok for t in rep.tables)
    # each figure caption names the paper figure, the data source and the configuration
    for c in p.captions:
        if c.startswith("Figure"):
            assert "Paper: " in c and "Data: " in c and "configuration: " in c, c
    # test-only configurations come in their own part, after the flight ones
    text = rep.html.read_text()
    assert text.index('id="part-test-only"') < text.index('id="sec-verification"')
    assert text.index('id="sec-qa"') < text.index('id="part-test-only"')
    assert (
        text.index('id="summary"') < text.index('id="sec-campbell"') < text.index('id="provenance"')
    )


def _pdf_pages(path: Path) -> list[tuple[float, float]]:
    data = path.read_bytes()
    boxes = re.findall(
        rb"/Type\s*/Page\b[^s].*?/MediaBox\s*\[\s*([\d.]+)\s+([\d.]+)\s+([\d.]+)\s+([\d.]+)\s*\]",
        data,
        re.S,
    )
    return [(float(b[2]) - float(b[0]), float(b[3]) - float(b[1])) for b in boxes]


def test_pdf_is_a4_with_every_page_counted(doc):
    rep, _ = doc
    pdf = rep.document_pdf
    assert pdf == rep.out_dir / "report.pdf" and pdf.read_bytes()[:5] == b"%PDF-"
    sizes = _pdf_pages(pdf)
    # the MediaBox per page: A4 is 595.3 × 841.9 pt (8.27 × 11.69 in × 72)
    assert len(sizes) == rep.pdf_pages
    assert all(abs(w - 8.27 * 72) < 0.1 and abs(h - 11.69 * 72) < 0.1 for w, h in sizes), set(sizes)
    count = re.search(rb"/Type\s*/Pages.*?/Count\s+(\d+)", pdf.read_bytes(), re.S)
    assert count and int(count.group(1)) == rep.pdf_pages
    n_fig = sum(f.ok for f in rep.figures)
    # title + summary (≥ 1) + one page per figure + tables (≥ 1 each) + provenance
    assert rep.pdf_pages >= 1 + 1 + n_fig + sum(t.ok for t in rep.tables) + 1
    # the text is text, in the standard fonts, not embedded (test_pdf_text_holds_every_...)
    assert b"/BaseFont /Helvetica /Encoding /WinAnsiEncoding" in pdf.read_bytes()


def test_pdf_text_holds_every_caption_and_summary_cell(doc):
    """report.pdf's text, read back from its content streams (test_report_pdftext's reader),
    holds each figure's number, title and caption as the HTML has them, and every cell of
    the three summary tables (compared without whitespace: the PDF wraps lines)."""
    from mvtest.report.html import SUMMARY_TABLES, summary_rows
    from test_report_pdftext import page_lines

    rep, _ = doc
    pages = page_lines(rep.document_pdf.read_bytes())
    assert len(pages) == rep.pdf_pages
    flat = ["".join("".join(ln.text.split()) for ln in p) for p in pages]
    every = "".join(flat)
    captions = [c for c in _parse(rep.html).captions if c.startswith("Figure")]
    assert len(captions) == sum(f.ok for f in rep.figures)
    for c in captions:
        cut = c.index(".", c.rindex("configuration: ")) + 1  # the HTML adds file links after
        want = "".join(c[:cut].split())
        assert sum(want in p for p in flat) == 1, c[:80]  # on one page, once
    tabs = summary_rows(rep.summary)
    n_cells = 0
    for tid, _title in SUMMARY_TABLES:
        _headers, rows, _numeric = tabs[tid]
        for row in rows:
            for v in row:
                text = "".join(f"• {s}" for s in v) if isinstance(v, list) else str(v)
                assert "".join(text.split()) in every, (tid, text)
                n_cells += bool(text.strip())
    assert n_cells > 20
    # every page has its foot, the page number right-aligned at the margin
    for i, p in enumerate(pages, start=1):
        foot = [ln for ln in p if ln.text == f"page {i} of {len(pages)}"]
        assert len(foot) == 1 and foot[0].x + foot[0].width() == pytest.approx(
            (8.27 - 0.6) * 72, abs=0.01
        )


def test_display_tables_engineering_units_words_and_natural_order():
    import pandas as pd

    df = pd.DataFrame(
        {
            "run_id": ["r-10", "r-2", "r-1"],
            "speed_rpm": [1000.0, 200.0, 100.0],
            "amplitude": [0.0012, 0.5, 2.0],
            "unit": ["N", "N·m", "N"],
            "criterion": ["a long criterion that is the same in every row of the table"] * 3,
        }
    )
    d = display_table(df)
    assert d.headers == ["Run", "Speed (rpm)", "Amplitude", "Unit"]
    assert [r[0] for r in d.rows] == ["r-1", "r-2", "r-10"]
    assert [r[2] for r in d.rows] == ["2000", "500", "1.2"]  # mN, mN·m
    assert [r[3] for r in d.rows] == ["mN", "mN·m", "mN"]
    assert d.numeric == [False, True, True, False]
    assert any("every row: a long criterion" in n for n in d.notes)
    # the CSV stays SI: the frame itself is untouched
    assert df["amplitude"].tolist() == [0.0012, 0.5, 2.0]


def test_warnings_are_not_split_inside_brackets_or_sentences():
    cell = (
        "cannot check the spin speed: record spans 0.667 revolutions (4 s); the estimate "
        "needs 8;tacho unusable (1 pulse(s); need 2); spin measured;no harmonics"
    )
    assert split_warnings(cell) == [
        "cannot check the spin speed: record spans 0.667 revolutions (4 s); the estimate needs 8",
        "tacho unusable (1 pulse(s); need 2); spin measured",
        "no harmonics",
    ]
    assert split_warnings("") == [] and split_warnings(float("nan")) == []
    assert sorted(["a-10", "a-9", "a-100", "b-1"], key=natural_key) == [
        "a-9",
        "a-10",
        "a-100",
        "b-1",
    ]


def test_cli_report_json_quiet_and_requirements(doc, tmp_path):
    _, tmp = doc
    res = CliRunner().invoke(
        app,
        [
            "report",
            str(tmp / "store"),
            "--out",
            str(tmp_path / "o"),
            "--json",
            "--requirements",
            str(tmp / "req.toml"),
            "--jobs",
            "1",
        ],
    )
    assert res.exit_code == 0, res.output
    s = json.loads(res.stdout)["summary"]
    assert s["verdict"] == "FAIL" and all("system" in e for e in s["configurations"])
    res = CliRunner().invoke(
        app, ["report", str(tmp / "store"), "--out", str(tmp_path / "q"), "-q", "--jobs", "1"]
    )
    assert res.exit_code == 0 and res.stdout == ""
    bad = tmp_path / "bad.toml"
    bad.write_text("[requirements]\nharmonik = []\n")
    res = CliRunner().invoke(
        app,
        ["report", str(tmp / "store"), "--out", str(tmp_path / "b"), "--requirements", str(bad)],
    )
    assert res.exit_code == 2
    assert (
        "bad.toml: [requirements]: unknown key 'harmonik' (did you mean 'harmonic'?)" in res.output
    )
    assert not (tmp_path / "b").exists()  # a bad requirements file fails before any work


def _chromium() -> str | None:
    return next(
        (
            shutil.which(n)
            for n in ("chromium", "chromium-browser", "google-chrome")
            if shutil.which(n)
        ),
        None,
    )


_PROBE = """<script>window.addEventListener('load',function(){var r={};
r.sw=document.documentElement.scrollWidth;r.cw=document.documentElement.clientWidth;
var bad=[];document.querySelectorAll('img').forEach(function(i){
if(!(i.complete&&i.naturalWidth>0))bad.push(i.alt)});
r.broken=bad;r.imgs=document.images.length;var miss=[],n=0;
document.querySelectorAll('a[href^="#"]').forEach(function(a){n++;
var id=decodeURIComponent(a.getAttribute('href').slice(1));
if(!document.getElementById(id))miss.push(id)});
r.anchors=n;r.missing=miss;parent.postMessage(JSON.stringify(r),'*');});</script>"""


def test_page_in_headless_chromium_at_390_px(doc, tmp_path):
    exe = _chromium()
    if exe is None:
        pytest.skip("no chromium binary on PATH (CI installs it: apt-get install chromium)")
    rep, _ = doc
    # a copy of the page with a probe, shown in a 390 px wide frame (a window cannot be made
    # that narrow headless); the probe reports to the frame's parent, which --dump-dom prints
    probe = rep.out_dir / "probe.html"
    probe.write_text(rep.html.read_text(encoding="utf-8").replace("</body>", _PROBE + "</body>"))
    frame = rep.out_dir / "frame.html"
    frame.write_text(
        '<!DOCTYPE html><html><body style="margin:0"><iframe src="probe.html" width="390" '
        'height="800" style="border:0"></iframe><script>window.addEventListener("message",'
        "function(e){var p=document.createElement('pre');p.id='probe';p.textContent=e.data;"
        "document.body.appendChild(p);});</script></body></html>"
    )
    cmd = [
        exe,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={tmp_path / 'profile'}",
        "--window-size=1000,900",
        "--virtual-time-budget=15000",
        "--dump-dom",
        frame.as_uri(),
    ]
    proc = subprocess.run(cmd, capture_output=True, timeout=180, check=False)
    m = re.search(r'<pre id="probe">(.*?)</pre>', proc.stdout.decode(errors="replace"))
    assert m, proc.stderr.decode(errors="replace")[-2000:]
    r = json.loads(html.unescape(m.group(1)))
    # an interactive figure is a plotly div, its PNG only inside <noscript>
    n_interactive = rep.html.read_text(encoding="utf-8").count('class="mvtest-plotly"')
    assert r["imgs"] + n_interactive == sum(f.ok for f in rep.figures) and r["broken"] == []
    assert r["anchors"] > 20 and r["missing"] == []
    assert r["cw"] <= 390 and r["sw"] <= r["cw"], r  # no horizontal overflow of the body
