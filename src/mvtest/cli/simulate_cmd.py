"""`mvtest simulate`: write a simulated campaign (raw files, manifest, truth) from the model."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

from mvtest.cli._common import echo, echo_json, friendly, warn_implausible_model

if TYPE_CHECKING:
    import typer
else:
    from mvtest.cli._common import typer


@friendly
def simulate(
    out_dir: Annotated[
        Path,
        typer.Argument(help="Campaign folder to write (new, empty, or a previous simulation)."),
    ],
    seed: Annotated[int, typer.Option("--seed", help="Random seed (same seed, same bytes).")] = 1,
    preset: Annotated[
        str,
        typer.Option(
            "--preset",
            metavar="small|full",
            help="small: the sample campaign (every run kind, < 10 MB); "
            "full: 0-7000 rpm in 100 rpm steps (~350 runs).",
        ),
    ] = "small",
    model: Annotated[
        Path | None,
        typer.Option(
            "--model",
            help="Wheel model config of the flexible wheel "
            "(default: the rig description's flexible_wheel).",
        ),
    ] = None,
    rig: Annotated[
        Path | None,
        typer.Option("--rig", help="Rig description (default: configs/rig-paper.toml)."),
    ] = None,
    sweep: Annotated[
        str,
        typer.Option(
            "--sweep",
            metavar="coast-down|run-up|none",
            help="Speed sweep runs (one per plane, flexible wheel, seismic): their direction, "
            "or none.",
        ),
    ] = "coast-down",
    sweep_rate_rpm_s: Annotated[
        float | None,
        typer.Option(
            "--sweep-rate-rpm-s",
            help="Sweep rate, rpm/s (default: the preset's: small 5000->2000 rpm at 300 rpm/s, "
            "full 7000->0 rpm at 20 rpm/s).",
        ),
    ] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress, no summary.")] = False,
    json_out: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
) -> None:
    """Simulate a campaign into OUT_DIR: campaign.toml, runs.csv, raw/, truth.json."""
    from mvtest.simulate import simulate_campaign

    if model is not None and not quiet:
        warn_implausible_model(model)  # a config that loads may still be no wheel

    progress = None
    if not quiet and not json_out and sys.stderr.isatty():

        def progress(done: int, total: int, run_id: str) -> None:
            echo(f"\r{done}/{total} {run_id:<28}", err=True, nl=done == total)

    s = simulate_campaign(
        out_dir,
        seed=seed,
        preset=preset,
        model_config=model,
        rig_config=rig,
        progress=progress,
        sweep=sweep,
        sweep_rate_rpm_s=sweep_rate_rpm_s,
    )
    if json_out:
        echo_json(
            {
                "out": str(s.out_dir),
                "manifest": str(s.manifest),
                "truth": str(s.truth),
                "n_runs": s.n_runs,
                "bytes": s.bytes_written,
                "kinds": s.kinds,
            }
        )
    elif not quiet:
        echo(f"{s.n_runs} runs, {s.bytes_written / 1e6:.1f} MB -> {s.manifest} (truth: {s.truth})")


#: command name -> command function (registered on the app by :mod:`mvtest.cli`)
COMMANDS = {"simulate": simulate}
