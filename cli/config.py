"""``sgim-repro config``: show the resolved configuration."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from .common import build_config, complete_algorithm

app = typer.Typer(help="Configurations: every parameter with its doc and its provenance tag.", no_args_is_help=True)


@app.command()
def show(
    algorithm: Annotated[
        str | None,
        typer.Option("--algorithm", "-a", help="Algorithm whose config to show.", autocompletion=complete_algorithm),
    ] = None,
    config: Annotated[Path | None, typer.Option("--config", help="A TOML config file to resolve.")] = None,
    set_: Annotated[list[str], typer.Option("--set", help="Override a field: --set learner.window=10.")] = [],  # noqa: B006
) -> None:
    """Print the resolved run config as TOML, each field with its doc and tag (paper, lineage, ours).

    The output is a valid config file: edit it and pass it back with `sgim-repro run --config FILE`.

    Example: sgim-repro config show --algorithm sagg-riac --set learner.window=10
    """
    from sgim_repro.config import to_commented_toml

    typer.echo(to_commented_toml(build_config(algorithm, config, set_)), nl=False)
