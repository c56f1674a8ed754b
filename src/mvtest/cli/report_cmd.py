"""`mvtest report` commands."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

from mvtest.cli._common import echo, echo_json, friendly, stage_progress

if TYPE_CHECKING:
    import typer
else:
    from mvtest.cli._common import typer


def _split(ids: str | None) -> tuple[str, ...]:
    return tuple(s.strip() for s in ids.split(",") if s.strip()) if ids else ()


@friendly
def report(
    store: Annotated[Path, typer.Argument(help="The store directory (after `mvtest reduce`).")],
    out: Annotated[Path, typer.Option("--out", help="Output directory for the report.")],
    model: Annotated[
        Path | None,
        typer.Option(
            "--model", help="Wheel config (TOML): model curves and the model columns of tables."
        ),
    ] = None,
    identified: Annotated[
        Path | None,
        typer.Option(
            "--identified",
            help="Identified wheel config (mvtest model fit --from-store), drawn beside --model"
            " [default: STORE/reduced/identified-wheel.toml if present].",
        ),
    ] = None,
    compare_speed_rpm: Annotated[
        float,
        typer.Option(
            "--compare-speed-rpm", help="Speed of the flexible-vs-rigid comparison (rpm)."
        ),
    ] = 2400.0,
    formats: Annotated[
        str,
        typer.Option(
            "--formats",
            help="Per-figure files, comma-separated: png, svg, pdf (svg and pdf: vector copies).",
        ),
    ] = "png",
    reduced_dir: Annotated[
        Path | None,
        typer.Option(
            "--reduced-dir", help="Reduced tables, if not STORE/reduced (`reduce --out`)."
        ),
    ] = None,
    thumbnails: Annotated[
        str | None,
        typer.Option(
            "--thumbnails", help="Figure ids to write as small PNGs for a README, comma-separated."
        ),
    ] = None,
    thumbnails_dir: Annotated[
        Path | None,
        typer.Option("--thumbnails-dir", help="Where thumbnails go (default OUT/thumbnails)."),
    ] = None,
    thumbnail_width: Annotated[
        int, typer.Option("--thumbnail-width", min=16, help="Thumbnail width in pixels.")
    ] = 480,
    jobs: Annotated[
        int | None,
        typer.Option(
            "--jobs", min=1, help="Processes drawing the figures [default: 2, 1 on one core]."
        ),
    ] = None,
    usable_band_hz: Annotated[
        float | None,
        typer.Option(
            "--usable-band-hz",
            min=1e-9,
            help="Top of the usable band (anti-alias limit, Hz): spectra and cascades drawn to"
            " it, no Campbell point above it [default: each run's fs / 2.56].",
        ),
    ] = None,
    detection_floors: Annotated[
        Path | None,
        typer.Option(
            "--detection-floors",
            help="TOML table of other systems' published force floors for Fig. 10"
            " [default: the shipped configs/detection-floors.toml].",
        ),
    ] = None,
    interactive: Annotated[
        bool,
        typer.Option(
            "--interactive/--no-interactive",
            help="Embed spectra, cascade maps and 1x curves as interactive (plotly) figures.",
        ),
    ] = True,
    requirements: Annotated[
        Path | None,
        typer.Option(
            "--requirements",
            metavar="FILE",
            help="Requirements (TOML with a [requirements] table, docs/requirements.md) to"
            " check the results against [default: the manifest's [requirements]].",
        ),
    ] = None,
    vector_pdf: Annotated[
        bool,
        typer.Option(
            "--vector-pdf/--raster-pdf",
            help="report.pdf's figure pages as vector drawings (default) or as the figures'"
            " PNG pixels, as in the HTML.",
        ),
    ] = True,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="Print nothing but errors.")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
) -> None:
    """Figures, tables and a self-contained HTML report from a reduced store.

    Exit code 0, 1 if a result file of the store is damaged (its figures are missing; one
    stderr line each), 2 for a bad store or option, 3 if a reduce or an ingest is running.
    """
    from mvtest.report import build_report  # imported here: keeps `mvtest --help` light

    show = not (quiet or as_json) and sys.stderr.isatty()
    with stage_progress(show) as prog:
        summary = build_report(
            store,
            out,
            model_config=model,
            identified_config=identified,
            compare_speed_rpm=compare_speed_rpm,
            formats=formats,
            reduced_dir=reduced_dir,
            thumbnails=_split(thumbnails),
            thumbnails_dir=thumbnails_dir,
            thumbnail_width_px=thumbnail_width,
            progress=(lambda detail: prog("report", detail)) if prog is not None else None,
            jobs=jobs,
            usable_band_hz=usable_band_hz,
            detection_floors=detection_floors,
            interactive=interactive,
            requirements=requirements,
            vector_pdf=vector_pdf,
        )
    if as_json:
        echo_json(summary.to_dict())
    elif not quiet:
        n_ok = sum(f.ok for f in summary.figures)
        echo(f"report: {summary.html}")
        echo(
            f"figures: {n_ok} of {len(summary.figures)} produced; pdf: {summary.document_pdf} "
            f"({summary.pdf_pages} pages)"
        )
        s = summary.summary
        runs = s.get("runs", {})
        echo(
            f"verdict: {s.get('verdict', '')}; {len(runs.get('failed', []))} failed, "
            f"{len(runs.get('missing', []))} missing, {len(runs.get('warned', []))} warned run(s)"
        )
        for item in [*summary.figures, *summary.tables]:
            if not item.ok:
                echo(f"  {item.id}: {item.status}")
    damaged = getattr(summary, "damaged", [])
    for line in damaged:  # a damaged result file: its figures missing, exit code 1
        echo(f"mvtest: error: {line}", err=True)
    if damaged:
        raise typer.Exit(code=1)


#: command name -> command function (registered on the app by :mod:`mvtest.cli`)
COMMANDS = {"report": report}
