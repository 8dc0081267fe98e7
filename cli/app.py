"""The ``sgim-repro`` Typer application: one module per command group, joined here."""

from __future__ import annotations

import typer

from . import config, dataset, env, sweep
from .archive import inspect_command, verify_command
from .figures import cache_app, claims_command, figure_command, report_command
from .run import run_command
from .view import view_command

app = typer.Typer(
    name="sgim-repro",
    help="SGIM-ACTS reproduction toolkit: the world, its teachers and benchmark, the learners and their runs.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
app.add_typer(env.app, name="env")
app.add_typer(config.app, name="config")
app.command("run")(run_command)
app.command("inspect")(inspect_command)
app.command("verify")(verify_command)
app.command("view")(view_command)
app.command("figure")(figure_command)
app.command("claims")(claims_command)
app.command("report")(report_command)
app.add_typer(cache_app, name="cache")
app.add_typer(dataset.app, name="dataset")
app.add_typer(sweep.app, name="sweep")


def main() -> None:
    """Console-script entry point."""
    app()
