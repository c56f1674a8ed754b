"""``build_report``: the reduced results of a store -> figures, tables, one HTML file, one PDF.

Output layout (``OUT``)::

    OUT/report.html               self-contained (figures as base64 PNG, inline CSS)
    OUT/report.pdf                the document: A4, title page, summary, numbered figures
                                  (vector; their PNG pixels with ``vector_pdf=False``) and
                                  tables, provenance, page numbers (pdfdoc; its
                                  text in Helvetica/Symbol, pdftext)
    OUT/report_figures.pdf        every figure, one per page (its PNG's pixels; rasterpdf)
    OUT/summary.json              the summary page as data (``report --json``'s ``summary``)
    OUT/figures/<id>.png|svg|pdf  each figure in the requested formats
    OUT/figures/<id>.csv          the data the figure plots (tidy, SI)
    OUT/tables/<id>.csv           each table (tidy, SI)
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mvtest.errors import ReportError, did_you_mean
from mvtest.io.requirements import Requirements, load_requirements, parse_requirements
from mvtest.report.data import ReducedResults, ResultSource, load_reduced, results_hash
from mvtest.report.figures import FigureResult, ReportOptions, build_figures
from mvtest.report.modelctx import ModelContext, ModelUnavailable
from mvtest.report.summary import build_summary, jsonable
from mvtest.report.tables import TableResult, build_tables

#: Per-figure file formats understood by ``--formats``.
FORMATS: tuple[str, ...] = ("png", "svg", "pdf")
#: What ``build_report`` writes per figure unless asked otherwise.
DEFAULT_FORMATS: tuple[str, ...] = ("png",)


@dataclass
class ReportSummary:
    """What :func:`build_report` produced.

    Attributes
    ----------
    html : Path
        The HTML document.
    pdf : Path
        The PDF with every figure as pixels (``report_figures.pdf``).
    out_dir : Path
        The output directory.
    figures : list[FigureResult]
        Every figure, produced or missing (with the reason), in the paper's order.
    tables : list[TableResult]
        Every table, likewise.
    provenance : dict
        What the report was made from (also shown in the HTML).
    thumbnails : list[Path]
        README thumbnails written (``thumbnails=`` option).
    loads : list[str]
        The sentences opening the report: which Eq. 28 inertia variant produced the seismic
        loads and, for a flexible configuration, the model-predicted bias of the other.
    """

    html: Path
    pdf: Path
    out_dir: Path
    figures: list[FigureResult]
    tables: list[TableResult]
    provenance: dict[str, Any]
    thumbnails: list[Path] = field(default_factory=list)
    loads: list[str] = field(default_factory=list)
    summary: dict[str, Any] = field(default_factory=dict)
    document_pdf: Path | None = None
    pdf_pages: int = 0
    #: one line per damaged result file met (the figures that need it are missing)
    damaged: list[str] = field(default_factory=list)

    def figure(self, fid: str) -> FigureResult:
        """The figure with id ``fid`` (KeyError if there is none)."""
        for f in self.figures:
            if f.id == fid:
                return f
        raise KeyError(fid)

    def table(self, tid: str) -> TableResult:
        """The table with id ``tid`` (KeyError if there is none)."""
        for t in self.tables:
            if t.id == tid:
                return t
        raise KeyError(tid)

    def to_dict(self) -> dict[str, Any]:
        """The ``mvtest report --json`` object."""
        return {
            "html": str(self.html),
            "pdf": str(self.pdf),
            "figures": [
                {"id": f.id, "files": list(f.files), "status": f.status} for f in self.figures
            ],
            "tables": [
                {"id": t.id, "files": list(t.files), "status": t.status} for t in self.tables
            ],
            "thumbnails": [str(p) for p in self.thumbnails],
            "loads": list(self.loads),
            "document_pdf": str(self.document_pdf) if self.document_pdf is not None else None,
            "summary": jsonable(self.summary),
            "damaged": list(self.damaged),
        }


def parse_formats(formats: str | Iterable[str]) -> tuple[str, ...]:
    """``"png,svg"`` or an iterable -> validated tuple of formats.

    Raises
    ------
    ReportError
        An unknown format (the message lists the known ones).
    """
    items = formats.split(",") if isinstance(formats, str) else list(formats)
    out = tuple(dict.fromkeys(s.strip().lower().lstrip(".") for s in items if s.strip()))
    bad = [f for f in out if f not in FORMATS]
    if bad or not out:
        raise ReportError(
            f"unknown figure format(s) {', '.join(bad) or '(none given)'}; "
            f"known: {', '.join(FORMATS)}{did_you_mean(bad[0] if bad else '', FORMATS)}"
        )
    return out


def _provenance(r: ReducedResults, model: ModelContext | None) -> dict[str, Any]:
    from mvtest import __version__

    # first: a pending identified config (mvtest pipeline's child process) is then written,
    # and the results hash below covers it as it covers every file of reduced/
    identified = getattr(model, "identified", None)
    settings = r.settings()
    prov: dict[str, Any] = {
        "store": str(Path(r.store_path).absolute()),
        "reduced results": str(Path(r.reduced_dir).absolute()),
        "results hash (sha256 of campaign.json and reduced/)": results_hash(r),
        "campaign": r.campaign.get("name", "(unknown)"),
        "manifest": f"{r.campaign.get('manifest_path', '?')} "
        f"(sha256 {r.campaign.get('manifest_sha256', '?')})",
        "mvtest version": __version__,
        "model config": "(none)"
        if model is None
        else f"{model.path.absolute()} (sha256 {model.sha256})",
        "model parameters (SI)": model.parameters() if model is not None else "(none)",
        "identified model config": "(none)"
        if identified is None
        else f"{identified.path.absolute()} (sha256 {identified.sha256})",
        "identified model parameters (SI)": identified.parameters()
        if identified is not None
        else "(none)",
        "reduce settings": {
            k: json.dumps(v, default=str) if isinstance(v, list | dict) else v
            for k, v in settings.items()
        }
        if settings
        else "(no settings result)",
        "date (UTC)": _dt.datetime.now(_dt.UTC).replace(microsecond=0).isoformat(),
    }
    return prov


#: What each ``load_method`` of runs.csv means, in the report's words.
_METHOD_WORDS = {
    "eq28-body": "Eq. 28 with the seismic body's own mass and inertia (--inertia body: the "
    "physical interface load)",
    "eq28-system": "Eq. 28 as published, with the whole suspended system's mass and inertia "
    "(--inertia system)",
    "kistler-eq20": "the Kistler table's Eq. 20",
}


def _loads_statement(r: ReducedResults, model: ModelContext | None) -> list[str]:
    """Which inertia variant made the loads, and the model-predicted bias of the other one.

    The bias is the wheel model's ratio of the whole-system reading to the true interface force
    (:meth:`ModelContext.inertia_bias`) at the spin speeds of the seismic runs of the
    configurations the model describes (reduce's ``model_configurations``, default
    ``flexible``: the soft suspension, where the two variants differ, ~25 % on the paper rig).
    """
    runs = r.table("runs")
    if runs is None or "load_method" not in runs.columns:
        return ["Which load equations were used is unknown: runs.csv has no load_method column."]
    methods = runs["load_method"].fillna("").astype(str)
    counts = methods.value_counts()
    parts = [
        f"{_METHOD_WORDS.get(m, m)} [{m}] for {n} run{'s' if n != 1 else ''}"
        for m, n in sorted(counts.items())
        if m
    ]
    out = ["Loads: " + "; ".join(parts) + " (runs.csv load_method)."] if parts else []
    seismic_methods = {m for m in counts.index if m.startswith("eq28-")}
    if not seismic_methods:
        return out
    rig = r.campaign.get("rig", {}).get("seismic") or {}
    has_body = all(
        k in rig for k in ("body_mass_kg", "body_Ixx_kg_m2", "body_cm_below_system_cm_m")
    )
    if seismic_methods == {"eq28-system"} and not has_body:
        out.append(
            "The whole-system variant is the default here because the manifest gives no "
            "seismic body (body_mass_kg, body_Ixx_kg_m2, body_cm_below_system_cm_m in "
            "[rig.seismic]); with it, the default is the physical interface load (body)."
        )
    if len(seismic_methods) != 1:
        return out
    used = next(iter(seismic_methods))
    settings = r.settings()
    confs = settings.get("model_configurations", ["flexible"])
    if isinstance(confs, str):
        confs = [confs]
    sel = runs[
        (runs["system"].astype(str) == "seismic")
        & (runs["kind"].astype(str) == "spin")
        & runs["configuration"].astype(str).isin([str(c) for c in confs])
    ]
    if sel.empty:
        return out
    conf = str(sel["configuration"].iloc[0])
    sel = sel[sel["configuration"].astype(str) == conf]
    speeds = np.unique(sel["speed_rpm"].astype(float).to_numpy())
    speeds = speeds[speeds > 0]
    if model is None:
        out.append(
            f"The model-predicted bias of the other variant for configuration '{conf}' needs "
            "a wheel config (--model)."
        )
        return out
    try:
        bias = model.inertia_bias(rig, speeds)
    except ModelUnavailable as exc:
        out.append(f"No model-predicted bias of the other variant for '{conf}': {exc}.")
        return out
    planes = sorted(set(sel["plane"].astype(str)) & set(bias)) or sorted(bias)
    ratio = np.concatenate([bias[p] for p in planes])
    ratio = ratio[np.isfinite(ratio)]
    if ratio.size == 0:
        return out
    mid = float(np.median(ratio))
    how = f"{abs(100 * (mid - 1)):.1f} % {'high' if mid >= 1 else 'low'}"
    span = (
        f"{100 * (ratio.min() - 1):+.1f} % to {100 * (ratio.max() - 1):+.1f} % over "
        f"{speeds.min():.0f}–{speeds.max():.0f} rpm, plane {', '.join(planes)}"
    )
    if used == "eq28-body":
        out.append(
            f"For configuration '{conf}' the wheel model ({model.path.name}) predicts that "
            f"the whole-system variant (--inertia system, Eq. 28 as published) would read the "
            f"1× interface force {how} (median ratio {mid:.3f} to the loads reported here; "
            f"{span})."
        )
    else:
        out.append(
            f"For configuration '{conf}' the wheel model ({model.path.name}) predicts that "
            f"these loads read the 1× interface force {how} against the physical interface "
            f"load of --inertia body (median ratio {mid:.3f}; {span})."
        )
    return out


def build_report(
    store_path: Path | str,
    out_dir: Path | str,
    *,
    model_config: Path | str | None = None,
    identified_config: Path | str | Callable[[], Path | str | None] | None = None,
    compare_speed_rpm: float = 2400.0,
    formats: str | Sequence[str] = DEFAULT_FORMATS,
    reduced_dir: Path | str | None = None,
    band_hz: tuple[float, float] = (100.0, 700.0),
    thumbnails: Sequence[str] = (),
    thumbnails_dir: Path | str | None = None,
    thumbnail_width_px: int = 480,
    progress: Callable[[str], None] | None = None,
    opener: Callable[[Path], ResultSource] | None = None,
    jobs: int | None = None,
    usable_band_hz: float | None = None,
    detection_floors: Path | str | None = None,
    interactive: bool = True,
    requirements: Path | str | Requirements | None = None,
    vector_pdf: bool = True,
) -> ReportSummary:
    """Produce the test report of a reduced store.

    Parameters
    ----------
    store_path : path
        The store (``mvtest reduce`` must have run on it).
    out_dir : path
        Where the report goes (created; existing report files are overwritten).
    model_config : path, optional
        A wheel config (TOML) for the model curves and the model columns of the tables.
    identified_config : path or callable, optional
        The wheel identified from this test (``mvtest model fit --from-store``), drawn beside
        the a-priori ``model_config`` (Figs. 4, 12; Tables 1–2). Default: the reduced
        directory's ``identified-wheel.toml`` when it exists (``mvtest pipeline`` writes it)
        and a ``model_config`` is given. Without ``model_config`` it is the report's model.
        A zero-argument callable returning the path (or None: no identified model, the
        reduced directory's file is not looked for) is called once, when the report first
        needs the identified model (after the figures that do not, before the provenance), so
        it may still be writing the config meanwhile (``mvtest pipeline`` identifies in a
        child process while the report is built); its exceptions propagate. Without
        ``model_config`` it is called at once.
    compare_speed_rpm : float
        Speed of the flexible-vs-rigid comparison (Figs. 16-17), rpm.
    formats : str or sequence of str
        Per-figure files: any of ``png``, ``svg``, ``pdf`` (default ``png``: the vector
        copies cost two more draws of every figure, so they are made on request).
    reduced_dir : path, optional
        Where the reduced CSV tables are, if not ``STORE/reduced`` (``reduce --out``).
    band_hz : (float, float)
        Band of the cumulative rms (Fig. 17), Hz.
    thumbnails : sequence of str
        Figure ids to write as small PNGs (for a README), into ``thumbnails_dir``.
    thumbnails_dir : path, optional
        Default ``OUT/thumbnails``.
    thumbnail_width_px : int
        Width of each thumbnail in pixels.
    progress : callable, optional
        Called with a short message at each step (the library never prints).
    opener : callable, optional
        ``path -> ResultSource`` (default: the store, read-only).
    jobs : int, optional
        Processes drawing the figures (default 2, or 1 on one core; the outputs are the
        same for any value, see :mod:`mvtest.report.render`).
    usable_band_hz : float, optional
        Upper end of the usable band (the anti-alias limit), Hz: spectra and cascades are
        drawn to it and no Campbell point above it. Default: each run's ``fs_hz / 2.56``.
    detection_floors : path, optional
        A TOML table of other measurement systems' published floors for Fig. 10 (default:
        the one shipped, ``configs/detection-floors.toml``).
    interactive : bool
        Embed the spectra, cascade maps and 1× curves as interactive (plotly) figures in the
        HTML (default); False: PNG only (a smaller file).
    requirements : path or Requirements, optional
        The requirements the results are checked against (a TOML file with a
        ``[requirements]`` table, docs/requirements.md). Default: the manifest's
        ``[requirements]``, as ingest stored it in campaign.json; none: no verdict.
    vector_pdf : bool
        Draw the figure pages of ``report.pdf`` as vector drawings (default). False: each
        figure page holds the figure's PNG pixels (the ones in the HTML), with its label and
        caption as text (measured on sample_data: no faster than vector pages, a larger file).

    Returns
    -------
    ReportSummary

    Raises
    ------
    ReportError
        The store has no reduced results, a table is malformed, a format or a thumbnail id is
        unknown, or the output directory cannot be written.
    ConfigError
        The model config or the requirements file is invalid.
    """
    fmts = parse_formats(formats)
    if usable_band_hz is not None and not (float(usable_band_hz) > 0):
        raise ReportError(f"usable band {usable_band_hz} Hz: must be a frequency > 0")
    if requirements is not None and not isinstance(requirements, Requirements):
        requirements = load_requirements(requirements)  # a bad file fails before any work
    say = progress or (lambda _msg: None)
    out = Path(out_dir)
    _check_options(compare_speed_rpm, band_hz, thumbnail_width_px)
    real = check_output(out, thumbnails_dir)
    with _report_locks(store_path, real, opener is None):
        return _build_report(
            store_path,
            out,
            real,
            fmts,
            say,
            model_config=model_config,
            identified_config=identified_config,
            compare_speed_rpm=compare_speed_rpm,
            reduced_dir=reduced_dir,
            band_hz=band_hz,
            thumbnails=thumbnails,
            thumbnails_dir=thumbnails_dir,
            thumbnail_width_px=thumbnail_width_px,
            opener=opener,
            jobs=jobs,
            usable_band_hz=usable_band_hz,
            detection_floors=detection_floors,
            interactive=interactive,
            requirements=requirements,
            vector_pdf=vector_pdf,
        )


def check_output(out_dir: Path | str, thumbnails_dir: Path | str | None = None) -> Path:
    """Refuse a report output folder before any work; the folder the report replaces.

    Refused: ``OUT`` a file, under a file, a file system root, the current directory or one
    of its parents (the swap would pull the folder from under the shell), an existing folder
    with files a report does not write (:func:`mvtest.report.staging.check_replaceable`), or
    ``thumbnails_dir`` the report folder itself. ``mvtest pipeline`` calls it before ingest.

    Returns
    -------
    Path
        ``OUT`` absolute, symlinks resolved.

    Raises
    ------
    ReportError
        One of the above.
    """
    from mvtest.report.staging import check_replaceable, final_folder

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ReportError(f"report output {out} exists and is not a directory")
    real = final_folder(out)
    first = real.parent
    while not first.exists() and first != first.parent:
        first = first.parent
    if not first.is_dir():
        raise ReportError(f"cannot create report directory {out}: {first} is not a directory")
    with contextlib.suppress(OSError):
        if Path.cwd().resolve().is_relative_to(real):
            raise ReportError(
                f"report output {out} is the current directory or contains it; a report "
                "replaces its whole folder: give a folder of its own"
            )
    inside: set[str] = set()
    if thumbnails_dir is not None:
        tdir = Path(thumbnails_dir).absolute().resolve()
        if tdir == real:
            raise ReportError(
                f"--thumbnails-dir {thumbnails_dir} is the report folder itself; give a "
                "folder inside it or elsewhere"
            )
        if tdir.is_relative_to(real):
            inside.add(tdir.relative_to(real).parts[0])
    check_replaceable(real, inside)
    return real


def _check_options(
    compare_speed_rpm: float, band_hz: tuple[float, float], thumbnail_width_px: int
) -> None:
    """Refuse a non-finite or impossible option before anything is read or written."""
    import math

    if not (math.isfinite(float(compare_speed_rpm)) and float(compare_speed_rpm) > 0):
        raise ReportError(
            f"--compare-speed-rpm must be a finite speed > 0 (rpm), got {compare_speed_rpm}"
        )
    lo, hi = (float(band_hz[0]), float(band_hz[1]))
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo < hi):
        raise ReportError(f"band_hz must be finite with 0 <= lo < hi (Hz), got {band_hz}")
    if int(thumbnail_width_px) < 1:
        raise ReportError(f"--thumbnail-width must be >= 1 pixel, got {thumbnail_width_px}")


@contextlib.contextmanager
def _report_locks(store_path: Path | str, out: Path, lock: bool) -> Iterator[None]:
    """Hold the store's and reduced/'s locks shared while the report reads and writes.

    No ingest rewrites the store and no reduce rewrites the results meanwhile (they get exit
    code 3, as a report started during them does). An output that cannot be written (its
    first existing folder read-only or not writable) fails first, with nothing read; the
    stale temp files of killed reports in ``out`` are removed.
    """
    import errno
    import os

    from mvtest.errors import EnvironmentFailure
    from mvtest.io.tempfiles import clean_stale
    from mvtest.report.staging import clean_stale_staging

    first = out.absolute().parent  # the staging folder is made beside OUT
    while not first.exists() and first != first.parent:
        first = first.parent
    if not os.access(first, os.W_OK):
        ro = os.statvfs(first).f_flag & os.ST_RDONLY
        raise EnvironmentFailure(first, errno.EROFS if ro else errno.EACCES)
    clean_stale_staging(out)
    if out.is_dir():
        clean_stale(out, recursive=True)
    if not lock:
        yield
        return
    from mvtest.io.store import reading_results

    # not a store: load_reduced says so in the report's own words
    with reading_results(store_path):
        yield


def _build_report(
    store_path: Path | str,
    out: Path,
    real: Path,
    fmts: tuple[str, ...],
    say: Callable[[str], None],
    *,
    model_config: Path | str | None,
    identified_config: Path | str | Callable[[], Path | str | None] | None,
    compare_speed_rpm: float,
    reduced_dir: Path | str | None,
    band_hz: tuple[float, float],
    thumbnails: Sequence[str],
    thumbnails_dir: Path | str | None,
    thumbnail_width_px: int,
    opener: Callable[[Path], ResultSource] | None,
    jobs: int | None,
    usable_band_hz: float | None,
    detection_floors: Path | str | None,
    interactive: bool,
    requirements: Requirements | None,
    vector_pdf: bool = True,
) -> ReportSummary:
    from mvtest.report.render import FigureDrawers, can_draw_in_workers

    reduced = load_reduced(store_path, reduced_dir=reduced_dir, opener=opener)
    drawers: FigureDrawers | None = None
    try:
        model = ModelContext.load(model_config) if model_config is not None else None
        if identified_config is None and model is not None:
            from mvtest.identify import IDENTIFIED_CONFIG_NAME

            found = Path(reduced.reduced_dir) / IDENTIFIED_CONFIG_NAME
            identified_config = found if found.is_file() else None
        if model is None and callable(identified_config):
            identified_config = identified_config()  # the report's model: needed at once
        if model is None and identified_config is not None:
            model = ModelContext.load(identified_config)
        elif model is not None:
            model.with_identified(identified_config)
        opts = ReportOptions(
            compare_speed_rpm=float(compare_speed_rpm),
            band_hz=(float(band_hz[0]), float(band_hz[1])),
            usable_band_hz=None if usable_band_hz is None else float(usable_band_hz),
            detection_floors=None if detection_floors is None else str(detection_floors),
        )
        say("figures")
        if can_draw_in_workers(jobs):
            # drawn by workers as they are built (the costliest first: DRAW_FIRST)
            drawers = FigureDrawers(fmts, jobs, vector_page=vector_pdf)
        figures = build_figures(
            reduced, model, opts, on_built=drawers.add if drawers is not None else None
        )
        say("tables")
        tables = build_tables(reduced, model)
        known = {f.id for f in figures}
        bad = [t for t in thumbnails if t not in known]
        if bad:
            raise ReportError(
                f"unknown figure id(s) for thumbnails: {', '.join(bad)}; "
                f"known: {', '.join(sorted(known))}{did_you_mean(bad[0], known)}"
            )
        prov = _provenance(reduced, model)
        loads = _loads_statement(reduced, model)
        req = requirements if requirements is not None else _stored_requirements(reduced)
        prov["requirements"] = req.source if req is not None else "(none)"
        say("summary")
        summary = build_summary(reduced, req, loads)
    except BaseException:
        if drawers is not None:
            drawers.close()
        raise
    finally:
        close = getattr(reduced.source, "close", None)
        if callable(close):
            close()
    try:
        result = _write_staged(
            out,
            real,
            reduced,
            figures,
            tables,
            prov,
            fmts,
            thumbnails,
            thumbnails_dir,
            thumbnail_width_px,
            say,
            loads,
            jobs,
            interactive,
            summary,
            vector_pdf,
            drawers,
        )
    finally:
        if drawers is not None:
            drawers.close()
    result.damaged = [reduced.damaged[k] for k in sorted(reduced.damaged)]
    return result


def _stored_requirements(r: ReducedResults) -> Requirements | None:
    """The manifest's ``[requirements]`` as ingest stored it (campaign.json), or None."""
    stored = (r.campaign or {}).get("requirements")
    if not stored:
        return None
    source = f"{r.campaign.get('manifest_path', 'the manifest')} [requirements]"
    return parse_requirements(stored, source, error=ReportError)


def _write_staged(
    out: Path,
    real: Path,
    reduced: ReducedResults,
    figures: list[FigureResult],
    tables: list[TableResult],
    prov: dict[str, Any],
    fmts: tuple[str, ...],
    thumbnails: Sequence[str],
    thumbnails_dir: Path | str | None,
    thumb_px: int,
    say: Callable[[str], None],
    loads: Sequence[str],
    jobs: int | None,
    interactive: bool,
    summary: dict[str, Any] | None,
    vector_pdf: bool = True,
    drawers: Any = None,
) -> ReportSummary:
    """:func:`_write` into a staging folder beside ``OUT``, swapped into place when complete.

    Every path in the summary names the final folder (``out`` as given), never the staging
    one; an environment failure names the final path of the file it hit. Thumbnails inside
    ``OUT`` are part of the swapped folder; a ``thumbnails_dir`` elsewhere is written after
    the swap.
    """
    from mvtest.errors import EnvironmentFailure, environment_failure
    from mvtest.report.staging import staged_output

    by_id = {f.id: f for f in figures}
    for fid in thumbnails:  # before anything is written (unknown ids: _build_report)
        f = by_id.get(fid)
        if f is not None and (not f.ok or f.figure is None):
            raise ReportError(f"figure {fid} cannot be a thumbnail: {f.status}")
    tdir_real = Path(thumbnails_dir).absolute().resolve() if thumbnails_dir is not None else None
    outside = tdir_real is not None and not tdir_real.is_relative_to(real)
    with staged_output(real) as stage:

        def final(p: Path | str) -> Path:
            q = Path(p)
            return out / q.relative_to(stage) if q.is_relative_to(stage) else q

        if tdir_real is None:
            tdir_stage: Path | None = stage / "thumbnails"
        elif outside:
            tdir_stage = None
        else:
            tdir_stage = stage / tdir_real.relative_to(real)
        try:
            result = _write(
                stage,
                reduced,
                figures,
                tables,
                prov,
                fmts,
                thumbnails if tdir_stage is not None else (),
                tdir_stage,
                thumb_px,
                say,
                loads,
                jobs,
                interactive,
                summary,
                vector_pdf,
                drawers,
            )
        except OSError as exc:
            env = environment_failure(exc, stage)
            if env is None:
                raise
            raise EnvironmentFailure(final(env.path), env.errno, env.detail) from None
    result.html, result.pdf, result.out_dir = final(result.html), final(result.pdf), out
    if result.document_pdf is not None:
        result.document_pdf = final(result.document_pdf)
    for item in [*result.figures, *result.tables]:
        item.files = [str(final(p)) for p in item.files]
    result.thumbnails = [final(p) for p in result.thumbnails]
    if thumbnails and outside:
        result.thumbnails = write_thumbnails(by_id, thumbnails, Path(thumbnails_dir), thumb_px)
    return result


def _write(
    out: Path,
    reduced: ReducedResults,
    figures: list[FigureResult],
    tables: list[TableResult],
    prov: dict[str, Any],
    fmts: tuple[str, ...],
    thumbnails: Sequence[str],
    thumbnails_dir: Path | str | None,
    thumb_px: int,
    say: Callable[[str], None],
    loads: Sequence[str] = (),
    jobs: int | None = None,
    interactive: bool = True,
    summary: dict[str, Any] | None = None,
    vector_pdf: bool = True,
    drawers: Any = None,
) -> ReportSummary:
    """Write every output into ``out``.

    The document is planned first (its pages counted), so the worker processes that draw
    each figure's PNG draw its ``report.pdf`` page too, while this process writes the CSVs
    and draws the document's text pages (:func:`mvtest.report.render.render_figures`'
    ``meanwhile``); the interactive figures follow, their axes where the workers laid them
    out.
    """
    from mvtest.report.checks import auxiliary_configurations
    from mvtest.report.csvfile import write_frame_csv
    from mvtest.report.html import document_plan, render_html
    from mvtest.report.pdfdoc import DocumentPages
    from mvtest.report.rasterpdf import write_raster_pdf
    from mvtest.report.render import render_figures

    fig_dir, tab_dir = out / "figures", out / "tables"
    try:
        fig_dir.mkdir(parents=True, exist_ok=True)
        tab_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ReportError(f"cannot create report directory {out}: {exc.strerror}") from None
    pdf_path = out / "report_figures.pdf"
    summary = summary if summary is not None else build_summary(reduced, None, list(loads))
    campaign = str(reduced.campaign.get("name", reduced.store_path))
    title = f"Microvibration test report — {campaign}"
    runs = reduced.table("runs")
    confs: list[str] = []
    systems_of: dict[str, set[str]] = {}
    if runs is not None:
        for c, sys_ in zip(
            runs["configuration"].astype(str), runs["system"].astype(str), strict=True
        ):
            systems_of.setdefault(c, set()).add(sys_)
        confs = sorted(systems_of)
    plan = document_plan(figures, tables, auxiliary_configurations(reduced), confs, systems_of)
    document = DocumentPages(
        title=title,
        campaign=campaign,
        summary=summary,
        intro=list(loads),
        plan=plan,
        provenance=prov,
        vector=vector_pdf,
    )
    specs: dict[str, str] = {}
    text_pages: dict[int, bytes] = {}
    csvs: dict[str, Path] = {}

    def meanwhile() -> None:
        for f in figures:
            if f.ok and f.figure is not None and f.data is not None:
                csv = fig_dir / f"{f.id}.csv"
                write_frame_csv(f.data, csv)
                csvs[f.id] = csv
        for t in tables:
            if t.ok and t.data is not None:
                csv = tab_dir / f"{t.id}.csv"
                write_frame_csv(t.data, csv)
                t.files = [str(csv)]
        say("report.pdf")
        for i in document.text_pages():
            text_pages[i] = document.draw(i)

    if drawers is not None:  # drawing since the figures were built
        drawn = drawers.finish(fig_dir, document, progress=say, meanwhile=meanwhile)
    else:
        drawn = render_figures(
            figures, fig_dir, fmts, jobs=jobs, progress=say, document=document, meanwhile=meanwhile
        )
    if interactive:
        from mvtest.report.interactive import build_interactive

        say("interactive figures")
        # placed where the PNGs' layout put the axes: the figures drawn by the workers are
        # not laid out a second time in this process (that was ~2 s of a sample report)
        specs.update(
            build_interactive(figures, {fid: d.axes_positions for fid, d in drawn.items()})
        )
    png_b64: dict[str, str] = {}
    pages = []
    doc_pages = dict(text_pages)
    for f in figures:
        d = drawn.get(f.id)
        if d is None:
            continue
        files = [Path(p) for p in d.files]
        if f.id in csvs:
            files.append(csvs[f.id])
        f.files = [str(p) for p in files]
        png_b64[f.id] = d.png_b64
        pages.append(d.page)
        if d.doc_page is not None:
            doc_pages[document.figure_pages[f.id]] = d.doc_page
    write_raster_pdf(pdf_path, pages)
    html_path = out / "report.html"
    html_path.write_text(
        render_html(
            title,
            prov,
            figures,
            tables,
            png_b64,
            intro=loads,
            summary=summary,
            plan=plan,
            svg="svg" in fmts,
            interactive=specs,
        ),
        encoding="utf-8",
    )
    (out / "summary.json").write_text(
        json.dumps(jsonable(summary), indent=1, ensure_ascii=False) + "\n", encoding="utf-8"
    )
    doc_path = out / "report.pdf"
    n_pages = document.write(doc_path, doc_pages, {fid: d.page for fid, d in drawn.items()})
    thumbs: list[Path] = []
    if thumbnails:
        tdir = Path(thumbnails_dir) if thumbnails_dir is not None else out / "thumbnails"
        thumbs = write_thumbnails({f.id: f for f in figures}, thumbnails, tdir, thumb_px)
    return ReportSummary(
        html_path,
        pdf_path,
        out,
        figures,
        tables,
        prov,
        thumbs,
        list(loads),
        summary,
        doc_path,
        n_pages,
    )


def write_thumbnails(
    figures: dict[str, FigureResult], ids: Sequence[str], dest: Path, width_px: int = 480
) -> list[Path]:
    """Write the figures ``ids`` as PNGs ``width_px`` wide into ``dest`` (for a README).

    Raises
    ------
    ReportError
        An id is unknown or its figure is missing (the reason is given).
    """
    dest.mkdir(parents=True, exist_ok=True)
    out = []
    for fid in ids:
        f = figures.get(fid)
        if f is None:
            raise ReportError(
                f"no figure {fid!r} for a thumbnail; "
                f"known: {', '.join(sorted(figures))}{did_you_mean(fid, figures)}"
            )
        if not f.ok or f.figure is None:
            raise ReportError(f"figure {fid} cannot be a thumbnail: {f.status}")
        width_in = f.figure.get_size_inches()[0]
        path = dest / f"{fid}.png"
        f.figure.savefig(path, format="png", dpi=width_px / width_in)
        out.append(path)
    return out
