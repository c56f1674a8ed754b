"""`mvtest reduce`: per-run spectra, harmonics and loads, then the campaign tables."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

from mvtest.cli._common import (
    count_progress,
    echo,
    echo_json,
    failure_line,
    friendly,
    plural,
    warn_implausible_model,
)

if TYPE_CHECKING:
    import typer
else:
    from mvtest.cli._common import typer


def build_settings(
    orders: str | None,
    inertia: str,
    bands: list[str] | None,
    detect_snr_db: float,
    detect_consecutive: int,
    compare_speed_rpm: float,
    resolution_hz: float,
    detect_method: str = "omega2-fit",
    model_configurations: list[str] | None = None,
) -> Any:
    """The :class:`~mvtest.reduce.ReduceSettings` of the reduce options (shared with pipeline)."""
    from mvtest.reduce.settings import DEFAULT_BANDS, ReduceSettings, parse_band, parse_orders

    kw: dict[str, Any] = {
        "inertia": inertia,
        "detect_snr_db": detect_snr_db,
        "detect_consecutive": detect_consecutive,
        "compare_speed_rpm": compare_speed_rpm,
        "resolution_hz": resolution_hz,
        "detect_method": detect_method,
    }
    if model_configurations:
        kw["model_configurations"] = tuple(model_configurations)
    if orders:
        kw["orders"] = parse_orders(orders)
    if bands:
        named = {b[0]: b for b in DEFAULT_BANDS}
        for text in bands:
            b = parse_band(text)
            named[b[0]] = b  # a --band with a default's name replaces it
        kw["bands"] = tuple(named.values())
    return ReduceSettings(**kw)


@friendly
def reduce(
    store: Annotated[Path, typer.Argument(help="Store directory (mvtest ingest).")],
    out: Annotated[
        Path | None, typer.Option("--out", help="Directory for the CSV tables [STORE/reduced].")
    ] = None,
    model: Annotated[
        Path | None,
        typer.Option("--model", help="Wheel config: match Campbell test points to its modes."),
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
    jobs: Annotated[int, typer.Option("--jobs", "-j", help="Worker processes.")] = 1,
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
    compare_speed_rpm: Annotated[
        float, typer.Option("--compare-speed-rpm", help="Flexible-vs-rigid comparison speed.")
    ] = 2400.0,
    resolution_hz: Annotated[
        float, typer.Option("--resolution-hz", help="Target Welch resolution (Hz).")
    ] = 0.5,
    json_out: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress, no summary.")] = False,
) -> None:
    """Reduce every run of STORE and write the campaign tables (docs/reduced.md).

    Cached: unchanged runs are not read again.

    Exit code 0 if every run was reduced or unchanged, 1 if any run failed, 2 for a bad store
    or option.
    """
    from mvtest.reduce import reduce_store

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
    kwargs = dict(
        settings=settings,
        out_dir=out,
        model_config=model,
        jobs=jobs,
        scheduler=scheduler,
        chunk_samples=chunk_samples,
    )
    with count_progress("reduce", not quiet and not json_out and sys.stderr.isatty()) as bar:
        progress = None
        if bar is not None:

            def progress(event: str, done: int, total: int, run_id: str) -> None:
                bar(done, total, f"{run_id} {event}")

        summary = reduce_store(store, progress=progress, **kwargs)
    if json_out:
        echo_json(summary.to_json())
    elif not quiet:
        n_warn = len(summary.warnings()) if hasattr(summary, "warnings") else 0
        echo(
            f"{summary.runs_reduced} runs reduced, {summary.runs_unchanged} unchanged, "
            f"{len(summary.failed)} failed, {plural(n_warn, 'warning')}; tables in {summary.out}"
            + ("" if summary.tables_rebuilt else " (nothing changed)")
        )
        if summary.inertia_note:
            echo(summary.inertia_note)
    for run_id, message in summary.failed:
        echo(failure_line(run_id, message), err=True)
    if summary.failed:
        raise typer.Exit(code=1)


#: command name -> command function (registered on the app by :mod:`mvtest.cli`)
COMMANDS = {"reduce": reduce}
