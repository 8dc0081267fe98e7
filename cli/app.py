"""The ``sgim-repro`` Typer application: one module per command group, joined here."""

from __future__ import annotations

import typer

from . import env

app = typer.Typer(
    name="sgim-repro",
    help="SGIM-ACTS reproduction toolkit: the tabletop world, its teachers and benchmark.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
app.add_typer(env.app, name="env")


def main() -> None:
    """Console-script entry point."""
    app()
