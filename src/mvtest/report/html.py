"""The self-contained HTML document: summary first, then the sections in the paper's order.

Figures are embedded as base64 PNG (``data:`` URIs), styles are inline: the file opens
without network access; the only links to other files are each figure's and table's CSV (and
SVG when written), relative to the report directory.

The layout is :func:`document_plan`'s, shared with the PDF (:mod:`mvtest.report.pdfdoc`), so
"Figure 3" and "Table 2" are the same item in both: the summary page (Tables 1–3), the
sections of the flight configurations, then the test-only configurations (added mass,
detection sweep) in their own part, and the provenance last.
"""

from __future__ import annotations

import base64
import html
import io
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from mvtest.report.figures import FigureResult
from mvtest.report.interactive import PlotlyEmbedder
from mvtest.report.style import DPI_EMBED
from mvtest.report.tables import TableResult, display_table, format_number

#: Section id -> heading, in the order of the paper (Sec. II model, III measurement, IV tests).
SECTIONS: tuple[tuple[str, str], ...] = (
    ("campbell", "Natural frequencies and critical speeds (Sec. II, Fig. 4, Table 1)"),
    ("verification", "Verification of the seismic-mass measurement (Sec. III, Fig. 7)"),
    ("noise", "Background noise (Fig. 8)"),
    ("min_detectable", "Minimum detectable force (Fig. 9)"),
    ("fundamental", "Fundamental harmonic force amplitude (Sec. IV.A, Figs. 11–13, Table 2)"),
    ("sweeps", "Run-ups and coast-downs: order analysis, sweep against ladder"),
    ("suspension", "Soft-suspension-system performance (Sec. IV.B, Figs. 14–17)"),
    ("harmonic_model", "Empirical harmonic model"),
    ("qa", "Per-run quality checks"),
)
#: Sections left out of a document with nothing in them (a campaign without sweep runs).
OPTIONAL_SECTIONS: tuple[str, ...] = ("sweeps",)
#: The sections of the test-only configurations (the added mass, the detection sweep).
TEST_ONLY_SECTIONS: tuple[str, ...] = ("verification", "min_detectable")
#: Section id of the other figures of a test-only configuration (in the test-only part).
AUX_SECTION = ("aux", "Other figures of the test-only configurations")

#: Measurement system -> the words of a caption.
SOURCE_WORDS = {"seismic": "seismic mass", "kistler": "Kistler table"}

_CSS = """
html{-webkit-text-size-adjust:100%}
body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;max-width:1100px;margin:1.5em auto;
padding:0 12px;color:#222;line-height:1.4;overflow-wrap:break-word}
h1{font-size:1.6em;border-bottom:2px solid #0072B2}h2{font-size:1.25em;margin-top:2em;
border-bottom:1px solid #ccc}h3{font-size:1.05em}figure{margin:1.2em 0}
figure img{max-width:100%;height:auto;border:1px solid #eee}
figcaption,.caption{font-size:.9em;color:#444}.tw{overflow-x:auto;max-width:100%}
table{border-collapse:collapse;font-size:.85em;margin:.4em 0}
th,td{border:1px solid #ccc;padding:2px 6px;vertical-align:top}th{background:#f3f6fa;
text-align:left}td.n,th.n{text-align:right;white-space:nowrap}td.t{text-align:left;
overflow-wrap:anywhere;min-width:4em}.missing{color:#a33;font-style:italic}
.prov td,.prov th{text-align:left;overflow-wrap:anywhere}code{font-size:.9em;
overflow-wrap:anywhere}.PASS{color:#060;font-weight:bold}.FAIL{color:#b00;font-weight:bold}
.NOTCHECKED{color:#a60}.verdict{font-size:1.1em}nav.toc ol{padding-left:1.4em}
nav.toc li{margin:.1em 0}ul.w{margin:0;padding-left:1.1em}
@media (max-width:600px){h1{font-size:1.3em}h2{font-size:1.1em}table{font-size:.8em}}
"""


def figure_png_base64(fig: Any) -> str:
    """The figure as a base64-encoded PNG (screen resolution, for embedding)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI_EMBED)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _fmt(v: Any) -> str:
    if isinstance(v, float | np.floating):
        if not np.isfinite(v):
            return ""
        return f"{v:.4g}"
    return html.escape(str(v))


def table_html(df: pd.DataFrame) -> str:
    """A DataFrame as an HTML table, as it is (4 significant digits, NaN shown blank)."""
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in df.columns)
    body = "".join(
        "<tr>" + "".join(f"<td>{_fmt(v)}</td>" for v in row) + "</tr>"
        for row in df.itertuples(index=False, name=None)
    )
    return (
        f'<div class="tw"><table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table></div>'
    )


def display_html(df: pd.DataFrame) -> tuple[str, list[str]]:
    """An SI table in engineering units (:func:`~mvtest.report.tables.display_table`).

    Returns the HTML and the notes (what is said once under the table).
    """
    d = display_table(df)
    return _grid(d.headers, d.rows, d.numeric), d.notes


def drop_empty_columns(
    headers: Sequence[str], rows: Sequence[Sequence[Any]], numeric: Sequence[bool]
) -> tuple[list[str], list[list[Any]], list[bool]]:
    """The table without the columns that are empty in every row."""
    keep = [j for j in range(len(headers)) if any(r[j] not in ("", [], None) for r in rows)]
    if not rows:
        keep = list(range(len(headers)))
    return (
        [headers[j] for j in keep],
        [[r[j] for j in keep] for r in rows],
        [numeric[j] for j in keep],
    )


def _grid(headers: Sequence[str], rows: Sequence[Sequence[str]], numeric: Sequence[bool]) -> str:
    """A table of cell strings: numbers right-aligned (class n), text left (class t)."""
    headers, rows, numeric = drop_empty_columns(headers, rows, numeric)
    cls = ["n" if n else "t" for n in numeric]
    head = "".join(
        f'<th class="{c}">{html.escape(h)}</th>' for h, c in zip(headers, cls, strict=True)
    )
    body = "".join(
        "<tr>"
        + "".join(f'<td class="{c}">{_cell(v)}</td>' for v, c in zip(row, cls, strict=True))
        + "</tr>"
        for row in rows
    )
    return (
        f'<div class="tw"><table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table></div>'
    )


def _cell(v: Any) -> str:
    if isinstance(v, list):  # a list of warnings: one item each, never split inside one
        return '<ul class="w">' + "".join(f"<li>{html.escape(str(s))}</li>" for s in v) + "</ul>"
    text = html.escape(str(v))
    for status in ("PASS", "FAIL", "NOT CHECKED"):
        if text == status:
            return f'<span class="{status.replace(" ", "")}">{text}</span>'
    return text


# ---- the document's layout, shared with the PDF -------------------------------------------


@dataclass
class Item:
    """A numbered figure or table of the document."""

    kind: str  # "figure" or "table"
    obj: Any  # FigureResult or TableResult
    number: int = 0  # 0: not numbered (not produced)
    meta: dict[str, str] = field(default_factory=dict)

    @property
    def id(self) -> str:
        """The figure's or table's id (its anchor)."""
        return str(self.obj.id)

    @property
    def label(self) -> str:
        """``"Figure 3"`` or ``"Table 2"``."""
        return f"{'Figure' if self.kind == 'figure' else 'Table'} {self.number}"


@dataclass
class Section:
    """One section of the document: id (anchor ``sec-<id>``), heading, items, part."""

    id: str
    heading: str
    items: list[Item]
    part: str = "flight"  # "flight" or "test-only"


#: The three summary tables come first: Tables 1, 2, 3.
SUMMARY_TABLES: tuple[tuple[str, str], ...] = (
    ("summary-configurations", "Summary per configuration and axis"),
    ("summary-checks", "Requirement checks"),
    ("summary-runs", "Failed, missing and warned runs"),
)


def _figure_configuration(f: FigureResult, confs: Sequence[str]) -> str:
    given = getattr(f, "configuration", None)
    if given:
        return str(given)
    fid = f.id
    for c in sorted(confs, key=len, reverse=True):  # "rigid-accel" before "rigid"
        if fid.endswith(f"_{c}") or f"_{c}_" in fid + "_":
            return c
    if f.data is not None and "configuration" in f.data.columns:
        vals = sorted({str(v) for v in f.data["configuration"].dropna()})
        if vals:
            return ", ".join(vals)
    return "all configurations"


def _figure_source(f: FigureResult, conf: str, systems_of: Mapping[str, set[str]]) -> str:
    given = getattr(f, "source", None)
    if given:
        return str(given)
    if f.data is not None and "system" in f.data.columns:
        vals = sorted({str(v) for v in f.data["system"].dropna()} & set(SOURCE_WORDS))
        if vals:
            return " and ".join(SOURCE_WORDS[v] for v in vals)
    if "grounded" in f.id:
        return "Kistler table (grounded)"
    if "coupled" in f.id:
        return "seismic mass (coupled)"
    systems = systems_of.get(conf, set())
    if systems == {"kistler"}:
        return SOURCE_WORDS["kistler"]
    return SOURCE_WORDS["seismic"]  # the report's figures are on the seismic mass by default


def figure_meta(
    f: FigureResult, confs: Sequence[str], systems_of: Mapping[str, set[str]]
) -> dict[str, str]:
    """The paper figure, the data source and the configuration of a figure, for its caption.

    A figure may say them itself (attributes ``paper_figure``, ``source``,
    ``configuration``); otherwise the paper figure is read from the id (``fig12_...`` ->
    Fig. 12), the configuration from the id's suffix or the data's ``configuration`` column,
    the source from the data's ``system`` column, the id (``grounded``: Kistler table) or the
    runs of its configuration.
    """
    paper = getattr(f, "paper_figure", None)
    if not paper:
        m = re.match(r"fig0*(\d+)", f.id)
        paper = f"Fig. {m.group(1)}" if m else "no counterpart in the paper"
    conf = _figure_configuration(f, confs)
    return {
        "paper": str(paper),
        "configuration": conf,
        "source": _figure_source(f, conf, systems_of),
    }


def document_plan(
    figures: Sequence[FigureResult],
    tables: Sequence[TableResult],
    auxiliary: Mapping[str, str],
    confs: Sequence[str] = (),
    systems_of: Mapping[str, set[str]] | None = None,
) -> list[Section]:
    """Sections in document order, figures and tables numbered in that order.

    Tables 1–3 are the summary's (:data:`SUMMARY_TABLES`); a figure of a test-only
    configuration (``auxiliary``) outside the test-only sections goes to :data:`AUX_SECTION`.
    Only produced items are numbered.
    """
    systems_of = systems_of or {}
    flight: list[Section] = []
    aux_items: list[Item] = []
    by_id = {sid: Section(sid, heading, []) for sid, heading in SECTIONS}
    stray = Section("other", "Other figures", [])
    for f in figures:
        meta = figure_meta(f, confs, systems_of)
        item = Item("figure", f, meta=meta)
        sec = by_id.get(f.section)
        if sec is None:
            stray.items.append(item)
        elif f.section not in TEST_ONLY_SECTIONS and meta["configuration"] in auxiliary:
            aux_items.append(item)
        else:
            sec.items.append(item)
    for t in tables:
        by_id.get(t.section, stray).items.append(Item("table", t))
    for sid, _ in SECTIONS:
        if sid in OPTIONAL_SECTIONS and not by_id[sid].items:
            continue
        if sid not in TEST_ONLY_SECTIONS:
            flight.append(by_id[sid])
    if stray.items:
        flight.append(stray)
    test_only = [by_id[s] for s in TEST_ONLY_SECTIONS]
    if aux_items:
        test_only.append(Section(AUX_SECTION[0], AUX_SECTION[1], aux_items))
    for s in test_only:
        s.part = "test-only"
    plan = flight + test_only
    nfig, ntab = 0, len(SUMMARY_TABLES)
    for s in plan:
        for it in s.items:
            if not it.obj.ok:
                continue
            if it.kind == "figure":
                nfig += 1
                it.number = nfig
            else:
                ntab += 1
                it.number = ntab
    return plan


def figure_caption(it: Item) -> str:
    """The caption's words after its title (plain text: the PDF draws the same)."""
    f = it.obj
    m = it.meta
    return (
        f"{f.caption} Paper: {m['paper']}. Data: {m['source']}; configuration: "
        f"{m['configuration']}."
    ).strip()


# ---- blocks ----------------------------------------------------------------------------------


def _links(fid: str, kinds: Sequence[tuple[str, str]]) -> str:
    return " ".join(
        f'<a href="{html.escape(href)}">{html.escape(text)}</a>' for text, href in kinds
    )


def _figure_block(
    it: Item, png_b64: Mapping[str, str], svg: bool, emb: PlotlyEmbedder | None = None
) -> str:
    f = it.obj
    t = html.escape(f.title)
    if not f.ok:
        return (
            f'<div class="figure-missing" id="{f.id}"><p class="missing">{t}: not '
            f"available — {html.escape(f.status.removeprefix('missing: '))}.</p></div>"
        )
    links = [("data (CSV)", f"figures/{f.id}.csv")] if f.data is not None else []
    if svg:
        links.append(("vector (SVG)", f"figures/{f.id}.svg"))
    alt = f"{it.label}: {t}"
    media = f'<img alt="{alt}" src="data:image/png;base64,{png_b64[f.id]}">'
    if emb is not None and f.id in emb:  # interactive copy in place of the PNG
        media = emb.media(f.id, alt, png_b64[f.id])
    return (
        f'<figure id="{f.id}">{media}'
        + f"<figcaption><b>{it.label}. {t}.</b> {html.escape(figure_caption(it))} "
        f"<code>{f.id}</code> {_links(f.id, links)}</figcaption></figure>"
    )


def _table_block(it: Item) -> str:
    t = it.obj
    title = html.escape(t.title)
    if not t.ok or t.data is None:
        return (
            f'<div id="{t.id}"><p class="missing">{title}: not available — '
            f"{html.escape(t.status.removeprefix('missing: '))}.</p></div>"
        )
    grid, notes = display_html(t.data)
    note = " ".join(html.escape(n) for n in notes)
    return (
        f'<div id="{t.id}"><h3>{it.label}. {title}</h3><p class="caption">'
        f"{html.escape(t.caption)} {note} "
        f"{_links(t.id, [('data (CSV)', f'tables/{t.id}.csv')])}</p>{grid}</div>"
    )


def _prov_rows(prov: Mapping[str, Any]) -> str:
    rows = []
    for k, v in prov.items():
        if isinstance(v, Mapping):
            v = "; ".join(f"{a} = {b}" for a, b in v.items()) or "(none)"
        rows.append(f"<tr><th>{html.escape(str(k))}</th><td>{html.escape(str(v))}</td></tr>")
    return "".join(rows)


# ---- the summary page ----------------------------------------------------------------------


def _mn(v: Any) -> str:
    """N or N·m -> mN or mN·m, as a cell."""
    try:
        x = float(v)
    except (TypeError, ValueError):
        return ""
    return format_number(1e3 * x) if np.isfinite(x) else ""


def _at(v: Any, speed: Any) -> str:
    s = _mn(v)
    try:
        sp = float(speed)
    except (TypeError, ValueError):
        sp = float("nan")
    return f"{s} at {sp:.0f} rpm" if s and np.isfinite(sp) else s


def critical_cell(cs: Mapping[str, Any]) -> str:
    """``3560 ± 3`` rpm, or why there is none."""
    rpm, sig = cs.get("rpm"), cs.get("sigma_rpm")
    if rpm is None or not np.isfinite(float(rpm)):
        method = str(cs.get("method", ""))
        return "none in the sweep" if method.startswith("none") else ""
    return (
        f"{float(rpm):.0f} ± {float(sig):.0f}"
        if sig is not None and np.isfinite(float(sig))
        else f"{float(rpm):.0f}"
    )


def summary_rows(
    summary: Mapping[str, Any],
) -> dict[str, tuple[list[str], list[list[Any]], list[bool]]]:
    """The three summary tables as (headers, rows, numeric): HTML and PDF draw the same."""
    conf_rows = []
    for e in summary.get("configurations", []):
        checks = e.get("checks", [])
        n_fail = sum(c["status"] == "FAIL" for c in checks)
        n_pass = sum(c["status"] == "PASS" for c in checks)
        verdict = "" if not checks else ("FAIL" if n_fail else "PASS")
        bands = "; ".join(
            f"{b['band']} {b['band_hz'][0]:g}–{b['band_hz'][1]:g} Hz: {_mn(b['max_rms'])}"
            for b in e.get("band_rms", [])
            if b["quantity"] == e["force"]
        )
        conf = e["configuration"] + (f" (test only: {e['test_only']})" if e["test_only"] else "")
        notes = list(e.get("warnings", []))
        conf_rows.append(
            [
                SOURCE_WORDS.get(e["system"], e["system"]),
                conf,
                f"{e['axis']} ({e['force']}, {e['moment']})",
                critical_cell(e["critical_speed"]),
                _at(e["peak_1x_force_N"], e["peak_1x_force_speed_rpm"]),
                _at(e["peak_1x_moment_Nm"], e["peak_1x_moment_speed_rpm"]),
                _mn(e["noise_rms_force_N"]),
                _mn(e["noise_rms_moment_Nm"]),
                _at(e["min_detectable_force_N"], e["min_detectable_speed_rpm"]),
                bands,
                verdict + (f" ({n_pass} pass, {n_fail} fail)" if checks else "—"),
                notes,
            ]
        )
    conf_t = (
        [
            "Source",
            "Configuration",
            "Axis",
            "Critical speed ± 1σ (rpm)",
            "Peak 1× force (mN)",
            "Peak 1× moment (mN·m)",
            "Noise rms, force (mN)",
            "Noise rms, moment (mN·m)",
            "Minimum detectable force (mN)",
            "Largest band rms of the force (mN)",
            "Requirements",
            "Notes",
        ],
        conf_rows,
        [False, False, False, True, True, True, True, True, True, False, False, False],
    )
    check_rows = []
    for c in summary.get("checks", []):
        crit = c["kind"] == "critical_speed"
        scale = 1.0 if crit or c.get("unit", "") not in ("N", "N·m") else 1e3
        unit = {"N": "mN", "N·m": "mN·m"}.get(c.get("unit", ""), c.get("unit", ""))
        where = []
        if c.get("run_id"):
            where.append(str(c["run_id"]))
        for key, fmt in (
            ("speed_rpm", "{:.0f} rpm"),
            ("frequency_hz", "{:.4g} Hz"),
            ("order", "order {:g}"),
        ):
            v = c.get(key)
            if v is not None and np.isfinite(float(v)):
                where.append(fmt.format(float(v)))
        value = c.get("value")
        if crit:
            shown = critical_cell({"rpm": value, "sigma_rpm": c.get("sigma_rpm")}) + " rpm"
            limit = (
                f"≥ {c['limit']:g} % outside {c['operating_range_rpm'][0]:g}–"
                f"{c['operating_range_rpm'][1]:g} rpm"
            )
        else:
            shown = (
                f"{format_number(scale * float(value))} {unit}"
                if value is not None and np.isfinite(float(value))
                else ""
            )
            lim = c.get("limit")
            limit = (
                f"{format_number(scale * float(lim))} {unit}"
                if lim is not None and np.isfinite(float(lim))
                else ""
            )
        m = c.get("margin_pct")
        check_rows.append(
            [
                c["requirement"],
                SOURCE_WORDS.get(c.get("system", ""), c.get("system", "")),
                c.get("configuration", ""),
                c.get("quantity", ""),
                shown,
                limit,
                format_number(float(m)) if m is not None and np.isfinite(float(m)) else "",
                c["status"],
                ", ".join(where),
                c.get("note", ""),
            ]
        )
    check_t = (
        [
            "Requirement",
            "Source",
            "Configuration",
            "Quantity",
            "Measured (worst)",
            "Limit",
            "Margin (%)",
            "Status",
            "Where",
            "Note",
        ],
        check_rows,
        [False, False, False, False, True, True, True, False, False, False],
    )
    run_rows = []
    runs = summary.get("runs", {})
    for status in ("failed", "missing", "warned"):
        for i in runs.get(status, []):
            sp = i.get("speed_rpm")
            run_rows.append(
                [
                    i["run_id"],
                    status + (f" ({i['stage']})" if i.get("stage") else ""),
                    i.get("kind", ""),
                    i.get("configuration", ""),
                    f"{float(sp):.0f}" if sp is not None and np.isfinite(float(sp)) else "",
                    i["warnings"] if i.get("warnings") else [i["reason"]],
                ]
            )
    run_t = (
        ["Run", "Status", "Kind", "Configuration", "Speed (rpm)", "Reason"],
        run_rows,
        [False, False, False, False, True, False],
    )
    return {"summary-configurations": conf_t, "summary-checks": check_t, "summary-runs": run_t}


def verdict_sentence(summary: Mapping[str, Any]) -> str:
    """One line: the verdict and the counts, and where the requirements come from."""
    v = summary.get("verdict", "")
    c = summary.get("counts", {})
    req = summary.get("requirements")
    if req is None:
        return (
            "No requirements given ([requirements] in the manifest, or --requirements FILE): "
            "the numbers are reported without a verdict."
        )
    return (
        f"Verdict: {v} — {c.get('pass', 0)} passed, {c.get('fail', 0)} failed, "
        f"{c.get('not_checked', 0)} not checked, against the requirements of {req['source']}."
    )


def _summary_block(summary: Mapping[str, Any], intro: Sequence[str]) -> str:
    parts = ['<h2 id="summary">Summary</h2>']
    v = str(summary.get("verdict", ""))
    parts.append(
        f'<p class="verdict"><span class="{v.replace(" ", "")}">'
        f"{html.escape(verdict_sentence(summary))}</span></p>"
    )
    if intro:
        parts.append('<p id="load-variant">' + " ".join(html.escape(s) for s in intro) + "</p>")
    runs = summary.get("runs", {})
    parts.append(
        f"<p>{len(runs.get('failed', []))} run(s) failed, {len(runs.get('missing', []))} "
        f"missing, {len(runs.get('warned', []))} with warnings.</p>"
    )
    tabs = summary_rows(summary)
    captions = {
        "summary-configurations": "Per measurement system, configuration and axis (x: Fx "
        "and My, xz plane; y: Fy and Mx, yz plane; z: Fz and Mz): the critical speed ± 1σ "
        "(critical_speeds.csv), the largest 1× line (mean over repeats, harmonics.csv) and its "
        "speed, the background-noise rms over the widest band (noise.csv), the minimum "
        "detectable force (min_detectable.csv), the largest band rms of the force over the "
        "spin runs (band_rms.csv), and the requirement checks of that axis. A number whose "
        "runs are not all there says so under Notes.",
        "summary-checks": "Each requirement on the reduced results. Margin of a limit: "
        "100·(limit − measured)/limit at the worst point (PASS when ≥ 0); of a critical "
        "speed: its separation from the operating range, % of the nearer edge, after moving "
        "it by its σ towards the range (PASS when at least the required margin); see "
        "docs/requirements.md.",
        "summary-runs": "Every run that failed (ingest or reduce), is missing (in the "
        "manifest but not in the store, or stored but not reduced), or carries a warning.",
    }
    for n, (tid, title) in enumerate(SUMMARY_TABLES, start=1):
        headers, rows, numeric = tabs[tid]
        body = _grid(headers, rows, numeric) if rows else '<p class="caption">(none)</p>'
        parts.append(
            f'<div id="{tid}"><h3>Table {n}. {html.escape(title)}</h3>'
            f'<p class="caption">{html.escape(captions[tid])}</p>{body}</div>'
        )
    return "\n".join(parts)


def _toc(plan: Sequence[Section], has_summary: bool) -> str:
    items = []
    if has_summary:
        sub = "".join(
            f'<li><a href="#{tid}">Table {n}. {html.escape(t)}</a></li>'
            for n, (tid, t) in enumerate(SUMMARY_TABLES, start=1)
        )
        items.append(f'<li><a href="#summary">Summary</a><ol>{sub}</ol></li>')
    part = None
    for s in plan:
        if s.part == "test-only" and part != "test-only":
            items.append('<li><a href="#part-test-only">Test-only configurations</a></li>')
        part = s.part
        sub = "".join(
            f'<li><a href="#{it.id}">{it.label}. {html.escape(it.obj.title)}</a></li>'
            for it in s.items
            if it.number
        )
        items.append(
            f'<li><a href="#sec-{s.id}">{html.escape(s.heading)}</a>'
            + (f"<ol>{sub}</ol>" if sub else "")
            + "</li>"
        )
    items.append('<li><a href="#provenance">Provenance</a></li>')
    return f'<nav class="toc" id="contents"><h2>Contents</h2><ol>{"".join(items)}</ol></nav>'


def render_html(
    title: str,
    provenance: Mapping[str, Any],
    figures: Sequence[FigureResult],
    tables: Sequence[TableResult],
    png_b64: Mapping[str, str],
    intro: Sequence[str] = (),
    *,
    summary: Mapping[str, Any] | None = None,
    plan: Sequence[Section] | None = None,
    svg: bool = False,
    interactive: Mapping[str, str] | None = None,
) -> str:
    """The whole report document.

    Parameters
    ----------
    title : str
        Document title (the campaign name).
    provenance : mapping
        Key -> value shown in the provenance table (nested mappings shown as ``a = b; ...``).
    figures, tables : sequences
        In the paper's order; each goes to its ``section``.
    png_b64 : mapping
        Figure id -> base64 PNG of every figure that is ``ok``.
    intro : sequence of str
        The sentences on the load equations (which Eq. 28 inertia made the loads), shown in
        the summary.
    summary : mapping, optional
        :func:`mvtest.report.summary.build_summary`'s dict: the opening page.
    plan : sequence of Section, optional
        :func:`document_plan` (default: made here, with no test-only configuration).
    svg : bool
        Whether ``figures/<id>.svg`` were written (each figure then links to its SVG).
    interactive : mapping, optional
        Figure id -> plotly JSON (:func:`mvtest.report.interactive.build_interactive`): these
        figures are embedded interactive, in place of their PNG (plotly.js written once).
    """
    emb = PlotlyEmbedder(interactive) if interactive else None
    if plan is None:
        plan = document_plan(figures, tables, {})
    parts = [
        '<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
        _toc(plan, summary is not None),
    ]
    if summary is not None:
        parts.append(_summary_block(summary, intro))
    elif intro:
        parts.append('<p id="load-variant">' + " ".join(html.escape(s) for s in intro) + "</p>")
    part = None
    for s in plan:
        if s.part == "test-only" and part != "test-only":
            parts.append(
                '<h2 id="part-test-only">Test-only configurations</h2><p>Configurations '
                "that serve the measurement, not the wheel's acceptance: the added mass "
                "(the accelerometer verification) and the fine low-speed detection sweep.</p>"
            )
        part = s.part
        parts.append(f'<h2 id="sec-{s.id}">{html.escape(s.heading)}</h2>')
        for it in s.items:
            if it.kind == "figure":
                parts.append(_figure_block(it, png_b64, svg, emb))
            else:
                parts.append(_table_block(it))
    parts.append('<h2 id="provenance">Provenance</h2>')
    parts.append(f'<div class="tw"><table class="prov">{_prov_rows(provenance)}</table></div>')
    parts.append("</body></html>")
    return "\n".join(parts)
