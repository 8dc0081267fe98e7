"""Shared CLI helpers: building a config from options, failing with a clear message, the overwrite rule."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import NoReturn

import typer

from sgim_repro.config import ConfigError


def fail(message: str, code: int = 2) -> NoReturn:
    """Print ``error: message`` to stderr and exit."""
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(code)


def refuse_overwrite(targets: Iterable[Path], force: bool) -> None:
    """The one overwrite rule of every command that writes: a file or folder it would write that already
    exists is replaced only with ``--force``. Call it before any work; without ``--force`` it exits 2 with
    ``error: <what exists> exist(s); pass --force to overwrite it/them`` and nothing is written."""
    if force:
        return
    existing = [Path(p) for p in targets if Path(p).exists() or Path(p).is_symlink()]
    if not existing:
        return
    names = ", ".join(map(str, existing[:3])) + (f" and {len(existing) - 3} more" if len(existing) > 3 else "")
    one = len(existing) == 1
    fail(f"{names} {'exists' if one else 'exist'}; pass --force to overwrite {'it' if one else 'them'}")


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
