"""Shared CLI helpers: building a config from options, failing with a clear message."""

from __future__ import annotations

from pathlib import Path
from typing import NoReturn

import typer

from sgim_repro.config import ConfigError


def fail(message: str, code: int = 2) -> NoReturn:
    """Print ``error: message`` to stderr and exit."""
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(code)


def build_config(algorithm: str | None, config: Path | None, overrides: list[str], **direct):
    """A :class:`RunConfig` from a TOML file, the algorithm, direct options and ``--set`` overrides."""
    from sgim_repro.config import apply_overrides, load_toml
    from sgim_repro.experiment import ALGORITHMS, RunConfig

    if algorithm is not None and algorithm not in ALGORITHMS:
        fail(f"unknown algorithm {algorithm!r}; expected one of: {', '.join(ALGORITHMS)}")
    try:
        cfg = load_toml(RunConfig, config) if config is not None else RunConfig()
        sets = [f"algorithm={algorithm!r}".replace("'", '"')] if algorithm is not None else []
        sets += [f"{k}={v!r}".replace("'", '"') for k, v in direct.items() if v is not None]
        cfg = apply_overrides(cfg, sets + list(overrides))
    except ConfigError as exc:
        fail(str(exc))
    return cfg
