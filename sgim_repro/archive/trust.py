"""An archive is data, never code (docs/reliability.md, "The trust model").

A run's config names its world. A built-in world (``tabletop``, ``reach``) is rebuilt from the config's values
alone. An import-path world (``MODULE:FACTORY``, a Gymnasium adapter among them) is rebuilt by importing and
calling that module: code. A record names it, but only the user may have it run. Every command that rebuilds
the world of a run it *reads* (``verify``, ``view``, the report's re-evaluation) goes through
:func:`world_of_record`, which rebuilds an import-path world only when the user named the same world on the
command line (``--env MODULE:FACTORY``) or passed ``--trust-env``.
"""

from __future__ import annotations

from collections.abc import Callable


class UntrustedWorldError(ValueError):
    """A record names an import-path world the user did not name: rebuilding it would run its code."""


def world_of_record(
    cfg,
    *,
    env: str | None = None,
    trust: bool = False,
    where: str = "this run",
    progress: Callable[[str], None] | None = None,
):
    """The world of a run read from a record (``cfg``: its :class:`~sgim_repro.experiment.RunConfig`).

    Args:
        cfg: the run's config, as read from its archive.
        env: the world the user named (``--env``); it must be the record's own.
        trust: the user's ``--trust-env``: rebuild whatever world the record names.
        where: the archive, for the messages.
        progress: passed to the world builder.

    Raises:
        UntrustedWorldError: an import-path world neither named (the same) nor trusted, or ``env`` naming
            another world than the record's.
    """
    from ..env.factory import is_builtin
    from ..experiment import load_world

    if env is not None and env != cfg.env:
        raise UntrustedWorldError(f"{where}: its world is {cfg.env!r}, not the --env {env!r} given")
    if not is_builtin(cfg.env) and env is None and not trust:
        raise UntrustedWorldError(
            f"{where}: its world is the import path {cfg.env!r}, named by the archive, not by you; rebuilding it "
            f"imports and runs that module. Name it yourself to run it (--env {cfg.env}), or pass --trust-env"
        )
    return load_world(cfg, progress=progress)
