"""`mvtest ingest` and `mvtest ls`: fill a store from a campaign manifest, list its runs."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

from mvtest.cli._common import (
    count_progress,
    echo,
    echo_json,
    failure_line,
    friendly,
    plural,
)

if TYPE_CHECKING:
    import typer
else:
    from mvtest.cli._common import typer


@friendly
def ingest(
    manifest: Annotated[
        Path, typer.Argument(help="Campaign manifest (TOML, see docs/manifest.md).")
    ],
    store: Annotated[Path, typer.Option("--store", help="Store directory (created if missing).")],
    replace: Annotated[
        bool,
        typer.Option(
            "--replace", help="Overwrite stored runs whose source or manifest entry changed."
        ),
    ] = False,
    quiet: Annotated[
        bool, typer.Option("--quiet", "-q", help="No progress bar, no summary.")
    ] = False,
    json_out: Annotated[
        bool, typer.Option("--json", help="Print the summary as JSON on stdout.")
    ] = False,
    jobs: Annotated[
        int, typer.Option("--jobs", "-j", min=1, help="Worker processes reading runs.")
    ] = 1,
    compression: Annotated[
        str,
        typer.Option(
            "--compression",
            metavar="none|lzf|lzf-shuffle|gzip",
            help="HDF5 filter for the samples: none, lzf, lzf-shuffle or gzip "
            "(none: calibrated float64 barely compresses; docs/store.md).",
        ),
    ] = "none",
    allow_outside: Annotated[
        bool,
        typer.Option(
            "--allow-outside",
            help="Read run files and run tables outside the manifest's folder and its "
            "[campaign] data_roots (refused by default).",
        ),
    ] = False,
) -> None:
    """Read, calibrate and validate every run of MANIFEST into the store.

    Exit code 0 if every run is ingested or unchanged, 1 if any run failed, 2 for a bad
    manifest or store, 3 if another mvtest process is writing the store.
    """
    from mvtest.ingest import ingest_campaign

    with count_progress("ingest", not quiet and not json_out and sys.stderr.isatty()) as bar:
        progress = None
        if bar is not None:

            def progress(done: int, total: int, run_id: str, status: str) -> None:
                bar(done, total, f"{run_id} {status}")

        summary = ingest_campaign(
            manifest,
            store,
            replace=replace,
            progress=progress,
            jobs=jobs,
            compression=compression,
            allow_outside=allow_outside,
        )

    if json_out:
        echo_json(summary.to_dict())
    else:
        if not quiet:
            n_warn = len(getattr(summary, "warnings", []))
            echo(
                f"{len(summary.ingested)} runs ingested, {len(summary.skipped)} skipped "
                f"(unchanged), {len(summary.failed)} failed, {plural(n_warn, 'warning')}; "
                f"store {summary.store}" + (f" (mvtest ls {store} lists them)" if n_warn else "")
            )
        for run_id, message in summary.failed:
            echo(failure_line(run_id, message), err=True)
    if summary.failed:
        raise typer.Exit(code=1)


@friendly
def ls(
    store: Annotated[Path, typer.Argument(help="Store directory.")],
    json_out: Annotated[bool, typer.Option("--json", help="Print a JSON list of runs.")] = False,
    quiet: Annotated[
        bool,
        typer.Option("--quiet", "-q", help="Only the run ids, one per line (for scripts)."),
    ] = False,
) -> None:
    """List the runs of a store with their metadata and validation warnings.

    Exit code 0, or 1 if an entry of the store's runs/ is damaged (one stderr line each; the
    other runs are listed), 2 for a bad store.
    """
    from mvtest.ingest import list_runs

    damaged: dict[str, str] = {}
    runs = list_runs(store, damaged=damaged)
    try:
        _show_runs(store, runs, json_out, quiet)
    finally:
        for name, message in sorted(damaged.items()):
            echo(failure_line(name, message), err=True)
    if damaged:
        raise typer.Exit(code=1)


def _show_runs(store: Path, runs: list[dict], json_out: bool, quiet: bool = False) -> None:
    if quiet and not json_out:
        for r in runs:
            echo(r["run_id"])
        return
    if json_out:
        keys = (
            "run_id",
            "kind",
            "system",
            "speed_rpm",
            "plane",
            "configuration",
            "fs_hz",
            "duration_s",
            "n_channels",
            "warnings",
            "source_sha256",
            "speed_start_rpm",
            "speed_end_rpm",
        )
        echo_json([{k: r[k] for k in keys} for r in runs])
        return
    if not runs:
        echo(f"store {store} has no runs")
        return
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"{store}: {len(runs)} runs")
    for col, justify in (
        ("run", "left"),
        ("kind", "left"),
        ("system", "left"),
        ("speed rpm", "right"),
        ("plane", "left"),
        ("config", "left"),
        ("fs Hz", "right"),
        ("duration s", "right"),
        ("ch", "right"),
        ("warnings", "right"),
    ):
        table.add_column(col, justify=justify, overflow="fold")  # type: ignore[arg-type]
    for r in runs:
        table.add_row(
            r["run_id"],
            r["kind"],
            r["system"],
            _speed_cell(r),
            r["plane"],
            r["configuration"],
            f"{r['fs_hz']:g}",
            f"{r['duration_s']:.2f}",
            str(r["n_channels"]),
            str(len(r["warnings"])),
        )
    # Piped output (grep, files) gets the full width: a listing must never elide a run id.
    console = Console(width=None if sys.stdout.isatty() else 250)
    console.print(table)
    n_warn = 0
    for r in runs:
        for w in r["warnings"]:
            n_warn += 1
            console.print(f"warning: run {r['run_id']}: {w}", highlight=False, markup=False)
    echo(f"{plural(len(runs), 'run')}, {plural(n_warn, 'warning')}")


def _speed_cell(r: dict) -> str:
    """The speed column: a sweep's start..end speeds (e.g. ``4500..2500``), else its speed."""
    if r["kind"] == "sweep":
        return f"{r['speed_start_rpm']:g}..{r['speed_end_rpm']:g}"
    return f"{r['speed_rpm']:g}"


#: command name -> command function (registered on the app by :mod:`mvtest.cli`)
COMMANDS = {"ingest": ingest, "ls": ls}
