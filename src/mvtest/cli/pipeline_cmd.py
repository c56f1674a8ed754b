"""`mvtest pipeline`: the whole nightly job (ingest → reduce → report) in one command.

Every option of ``mvtest reduce`` and ``mvtest report`` is accepted under the same name and
passed through (``reduce --out`` / ``report --reduced-dir`` is ``--reduced-dir`` here, since
``--out`` is the report directory; ``--model`` and ``--compare-speed-rpm`` go to both stages).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

from mvtest.cli._common import (
    echo,
    echo_json,
    failure_line,
    friendly,
    plural,
    stage_progress,
    warn_implausible_model,
)

if TYPE_CHECKING:
    import typer
else:
    from mvtest.cli._common import typer


def _split(ids: str | None) -> tuple[str, ...]:
    return tuple(s.strip() for s in ids.split(",") if s.strip()) if ids else ()


@friendly
def pipeline(
    manifest: Annotated[Path, typer.Argument(help="Campaign manifest (TOML, docs/manifest.md).")],
    store: Annotated[Path, typer.Option("--store", help="Store directory (created if missing).")],
    out: Annotated[Path, typer.Option("--out", help="Report directory.")],
    model: Annotated[
        Path | None, typer.Option("--model", help="Wheel config for the model curves and tables.")
    ] = None,
    replace: Annotated[
        bool, typer.Option("--replace", help="Overwrite stored runs whose source changed.")
    ] = False,
    jobs: Annotated[
        int | None,
        typer.Option(
            "--jobs",
            "-j",
            min=1,
            help="Worker processes of ingest and reduce [default: ingest 1, reduce 2 (1 on one"
            " core)].",
        ),
    ] = None,
    compare_speed_rpm: Annotated[
        float, typer.Option("--compare-speed-rpm", help="Flexible-vs-rigid comparison speed.")
    ] = 2400.0,
    no_identify: Annotated[
        bool,
        typer.Option(
            "--no-identify",
            help="With --model: do not identify the wheel from the test (default: identify,"
            " write STORE/reduced/identified-wheel.toml and overlay it in the report).",
        ),
    ] = False,
    identified: Annotated[
        Path | None,
        typer.Option(
            "--identified",
            help="Identified wheel config to draw beside --model instead of identifying one"
            " from this test.",
        ),
    ] = None,
    orders: Annotated[
        str | None,
        typer.Option(
            "--orders",
            metavar="LIST",
            help="Harmonic orders, e.g. 0.5,1,2,3,4,5 (1 always included).",
        ),
    ] = None,
    inertia: Annotated[
        str,
        typer.Option(
            "--inertia",
            metavar="auto|system|body",
            help="Eq. 28 inertia: auto (body when the manifest gives the seismic body, else "
            "system), system (as published) or body (the physical interface load, NOTES 15).",
        ),
    ] = "auto",
    scheduler: Annotated[
        str | None,
        typer.Option(
            "--scheduler",
            metavar="ADDRESS",
            help="Dask distributed scheduler address (tcp://host:8786).",
        ),
    ] = None,
    chunk_samples: Annotated[
        int | None,
        typer.Option("--chunk-samples", help="Read runs in blocks of N samples (bounded memory)."),
    ] = None,
    detect_snr_db: Annotated[
        float,
        typer.Option(
            "--detect-snr-db",
            help="Minimum detectable force: 1x line SNR threshold vs background noise (dB).",
        ),
    ] = 10.0,
    detect_consecutive: Annotated[
        int,
        typer.Option(
            "--detect-consecutive", help="... that must hold at this many consecutive speed steps."
        ),
    ] = 1,
    detect_method: Annotated[
        str,
        typer.Option(
            "--detect-method",
            metavar="omega2-fit|per-step",
            help="Minimum detectable force SNR: omega2-fit (the sweep's C Omega^2 law) "
            "or per-step (each step's own line).",
        ),
    ] = "omega2-fit",
    model_configuration: Annotated[
        list[str] | None,
        typer.Option(
            "--model-configuration",
            metavar="NAME",
            help="Configuration the --model wheel describes (repeatable; default "
            "flexible): only its Campbell points are matched to model modes.",
        ),
    ] = None,
    band: Annotated[
        list[str] | None,
        typer.Option(
            "--band",
            metavar="NAME:LO:HI",
            help="Named band name:lo:hi in Hz (repeatable; defaults lf:0:100, hf:100:700).",
        ),
    ] = None,
    resolution_hz: Annotated[
        float, typer.Option("--resolution-hz", help="Target Welch resolution (Hz).")
    ] = 0.5,
    reduced_dir: Annotated[
        Path | None,
        typer.Option(
            "--reduced-dir",
            help="Directory for the reduced CSV tables [STORE/reduced] (reduce --out).",
        ),
    ] = None,
    formats: Annotated[
        str,
        typer.Option(
            "--formats",
            metavar="LIST",
            help="Per-figure files, comma-separated: png, svg, pdf (svg and pdf: vector copies).",
        ),
    ] = "png",
    thumbnails: Annotated[
        str | None,
        typer.Option(
            "--thumbnails",
            metavar="LIST",
            help="Figure ids to write as small PNGs for a README, comma-separated.",
        ),
    ] = None,
    thumbnails_dir: Annotated[
        Path | None,
        typer.Option("--thumbnails-dir", help="Where thumbnails go (default OUT/thumbnails)."),
    ] = None,
    thumbnail_width: Annotated[
        int,
        typer.Option("--thumbnail-width", min=16, metavar="PX", help="Thumbnail width in pixels."),
    ] = 480,
    usable_band_hz: Annotated[
        float | None,
        typer.Option(
            "--usable-band-hz",
            min=1e-9,
            help="Report: top of the usable band (anti-alias limit, Hz) [default: fs / 2.56].",
        ),
    ] = None,
    detection_floors: Annotated[
        Path | None,
        typer.Option(
            "--detection-floors", help="Report: TOML table of published force floors (Fig. 10)."
        ),
    ] = None,
    interactive: Annotated[
        bool,
        typer.Option(
            "--interactive/--no-interactive",
            help="Report: interactive (plotly) spectra, cascade maps and 1x curves.",
        ),
    ] = True,
    requirements: Annotated[
        Path | None,
        typer.Option(
            "--requirements",
            metavar="FILE",
            help="Report: requirements to check the results against (docs/requirements.md)"
            " [default: the manifest's [requirements]].",
        ),
    ] = None,
    vector_pdf: Annotated[
        bool,
        typer.Option(
            "--vector-pdf/--raster-pdf",
            help="Report: report.pdf's figure pages as vector drawings (default) or as the"
            " figures' PNG pixels, as in the HTML.",
        ),
    ] = True,
    json_out: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress, no summary.")] = False,
    allow_outside: Annotated[
        bool,
        typer.Option(
            "--allow-outside",
            help="Ingest: read run files outside the manifest's folder and its data_roots.",
        ),
    ] = False,
) -> None:
    """Ingest MANIFEST into STORE, reduce it, and write the report to OUT.

    Takes every option of `mvtest reduce` and `mvtest report` (see their help).

    Exit code 0 if every run went through, 1 if any run failed (the report is still written
    from the others), 2 for a bad manifest, store or config, 3 if the store is locked.
    """
    from mvtest.cli.reduce_cmd import build_settings
    from mvtest.pipeline import run_pipeline

    if model is not None and not quiet:
        warn_implausible_model(model)  # a config that loads may still be no wheel

    settings = build_settings(
        orders,
        inertia,
        band,
        detect_snr_db,
        detect_consecutive,
        compare_speed_rpm,
        resolution_hz,
        detect_method,
        model_configuration,
    )
    with stage_progress(enabled=not quiet and not json_out and sys.stderr.isatty()) as progress:
        summary = run_pipeline(
            manifest,
            store,
            out,
            model_config=model,
            replace=replace,
            reduce_settings=settings,
            jobs=jobs,
            compare_speed_rpm=compare_speed_rpm,
            progress=progress,
            identify=not no_identify,
            identified_config=identified,
            scheduler=scheduler,
            chunk_samples=chunk_samples,
            reduced_dir=reduced_dir,
            formats=formats,
            thumbnails=_split(thumbnails),
            thumbnails_dir=thumbnails_dir,
            thumbnail_width_px=thumbnail_width,
            allow_outside=allow_outside,
            usable_band_hz=usable_band_hz,
            detection_floors=detection_floors,
            interactive=interactive,
            requirements=requirements,
            vector_pdf=vector_pdf,
        )
    if json_out:
        echo_json(summary.to_json())
    elif not quiet:
        i, r = summary.ingest, summary.reduce
        i_warn = len(getattr(i, "warnings", []))
        r_warn = len(r.warnings()) if hasattr(r, "warnings") else 0
        echo(
            f"ingest: {len(i.ingested)} ingested, {len(i.skipped)} unchanged, "
            f"{len(i.failed)} failed, {plural(i_warn, 'warning')}"
        )
        echo(
            f"reduce: {r.runs_reduced} reduced, {r.runs_unchanged} unchanged, "
            f"{len(r.failed)} failed, {plural(r_warn, 'warning')}"
        )
        if summary.identify is not None:
            idt = summary.identify
            where = f" -> {idt['out']}" if idt.get("out") else ""
            why = f" ({idt['message']})" if idt.get("message") else ""
            echo(f"identify: {idt['status']}{where}{why}")
        if getattr(r, "inertia_note", ""):
            echo(f"reduce: {r.inertia_note}")
        echo(f"report: {summary.report.html}")
    for stage, run_id, message in summary.failed:
        echo(f"{stage}: {failure_line(run_id, message)}", err=True)
    if not summary.ok:
        raise typer.Exit(code=1)


#: command name -> command function (registered on the app by :mod:`mvtest.cli`)
COMMANDS = {"pipeline": pipeline}
