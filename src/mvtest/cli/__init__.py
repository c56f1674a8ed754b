"""Command-line interface: thin typed wrappers that call one library function each.

Each sub-module registers its commands on :data:`app`. A :class:`mvtest.errors.MvtestError`
raised by the library becomes one line on stderr and a non-zero exit code (see
:func:`mvtest.cli._common.friendly`); any other exception is a bug and keeps its traceback.
"""

from __future__ import annotations

import typer

from mvtest.cli import ingest_cmd, model_cmd, pipeline_cmd, reduce_cmd, report_cmd, simulate_cmd

app = typer.Typer(
    name="mvtest",
    help="Microvibration test pipeline for reaction/momentum wheels.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

for _module in (model_cmd, simulate_cmd, ingest_cmd, reduce_cmd, report_cmd, pipeline_cmd):
    _module.register(app)


def main() -> None:
    """Console-script entry point (``mvtest``)."""
    app()
