"""Shared CLI helpers: building a config from options, failing with a clear message, the overwrite rule."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Annotated, NoReturn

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
    from sgim_repro.experiment import ALGORITHM_EXPECT, RunConfig, is_algorithm

    if algorithm is not None and not is_algorithm(algorithm):
        fail(f"unknown algorithm {algorithm!r}; expected {ALGORITHM_EXPECT}")
    from sgim_repro.inputs import InputError, read_input

    if config is not None:
        try:
            read_input(config, "--config")  # a regular file of bounded size: a FIFO or /dev/zero is refused
        except InputError as exc:
            fail(str(exc))
    try:
        cfg = load_toml(RunConfig, config) if config is not None else RunConfig()
        sets = [f"algorithm={algorithm!r}".replace("'", '"')] if algorithm is not None else []
        sets += [f"{k}={v!r}".replace("'", '"') for k, v in direct.items() if v is not None]
        cfg = apply_overrides(cfg, sets + list(overrides))
    except ConfigError as exc:
        fail(str(exc))
    return cfg


def writable_folder(path: Path, option: str) -> Path:
    """Make sure ``path`` is (or can be made) a folder this process can write into; else fail naming it."""
    import os

    if path.exists() and not path.is_dir():
        fail(f"{option} {path} is a file, not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        fail(f"{option} {path}: cannot create the folder ({exc.strerror or exc})")
    if not os.access(path, os.W_OK | os.X_OK):
        fail(f"{option} {path}: the folder is not writable")
    return path


# ----- signals: SIGINT and SIGTERM both raise Interrupted (a KeyboardInterrupt) so every cleanup path runs ----
class Interrupted(KeyboardInterrupt):
    """SIGINT (Ctrl-C) or SIGTERM, raised in the main thread; ``signum`` says which."""

    def __init__(self, signum: int) -> None:
        import signal

        super().__init__(signal.Signals(signum).name)
        self.signum = signum


class _SignalState:
    pid: int | None = None  # the process that installed the handler (a forked worker does not inherit it)
    deferring = 0
    pending: int | None = None


def _on_signal(signum: int, frame) -> None:
    import os
    import signal

    if os.getpid() != _SignalState.pid:  # a forked child: behave as if no handler had been installed
        if signum == signal.SIGINT:
            raise KeyboardInterrupt
        signal.signal(signum, signal.SIG_DFL)
        os.kill(os.getpid(), signum)
        return
    if _SignalState.deferring and _SignalState.pending is None:
        _SignalState.pending = signum  # raised at the next safe point (check_signals); a second one raises now
        return
    raise Interrupted(signum)


def handle_signals():
    """A context manager: within, SIGINT and SIGTERM raise :class:`Interrupted` (main thread only)."""
    import contextlib
    import os
    import signal
    import threading

    @contextlib.contextmanager
    def installed():
        if threading.current_thread() is not threading.main_thread():
            yield
            return
        old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
        outer, _SignalState.pid = _SignalState.pid, os.getpid()
        try:
            for s in old:
                signal.signal(s, _on_signal)
            yield
        finally:
            for s, h in old.items():
                signal.signal(s, h if h is not None else signal.SIG_DFL)
            _SignalState.pid, _SignalState.pending = outer, None

    return installed()


def deferred_signals():
    """A context manager: a first SIGINT or SIGTERM within it is held until the next :func:`check_signals`
    (called at safe points, e.g. between a run's episodes, and after the block); a second one raises at once."""
    import contextlib

    @contextlib.contextmanager
    def deferring():
        _SignalState.deferring += 1
        try:
            yield
        finally:
            _SignalState.deferring -= 1

    return deferring()


def check_signals() -> None:
    """Raise :class:`Interrupted` for a signal held by :func:`deferred_signals`."""
    signum, _SignalState.pending = _SignalState.pending, None
    if signum is not None:
        raise Interrupted(signum)


def describe_error(exc: BaseException) -> str | None:
    """One line for an exception that comes from the user's input or a damaged file (None for a bug)."""
    import json
    import tomllib

    if isinstance(exc, OSError):
        where = f"{exc.filename}: " if exc.filename is not None else ""
        other = f" -> {exc.filename2}" if getattr(exc, "filename2", None) else ""
        return f"{where}{exc.strerror or exc}{other}"
    if isinstance(exc, UnicodeDecodeError):
        return f"a file is not UTF-8 text ({exc.reason} at byte {exc.start})"
    if isinstance(exc, json.JSONDecodeError):
        return f"a file is not valid JSON ({exc.msg} at line {exc.lineno}, column {exc.colno})"
    if isinstance(exc, tomllib.TOMLDecodeError):
        return f"a file is not valid TOML ({exc})"
    if isinstance(exc, ValueError):  # ConfigError, ArchiveError, DatasetError, ... name their file themselves
        return str(exc) or type(exc).__name__
    return None


# ----- shell completion (`sgim-repro --install-completion`): algorithm and world names ---------------------------
def algorithm_names() -> list[str]:
    """Every algorithm of the registry (:mod:`sgim_repro.learner.algorithms`) in the tabletop world, in the
    canonical order: the paper's nine, then the others."""
    from sgim_repro.learner.algorithms import extra_algorithms, paper_algorithms

    return [*paper_algorithms(), *extra_algorithms()]


def complete_algorithm(incomplete: str) -> list[str]:
    """The algorithm names starting with ``incomplete``; after a comma (``-a sgim-d,sa``), of its last item."""
    head, sep, last = incomplete.rpartition(",")
    done = set(head.split(",")) if sep else set()
    return [head + sep + n for n in algorithm_names() if n.startswith(last) and n not in done]


def world_names() -> list[str]:
    """The worlds a run can name: the built-in ones (:data:`sgim_repro.env.factory.BUILTIN`), then the Gymnasium
    factories shipped in :mod:`sgim_repro.env.gym_adapter` (docs/gymnasium.md)."""
    from sgim_repro.env import gym_adapter
    from sgim_repro.env.factory import BUILTIN

    gym = [f"sgim_repro.env.gym_adapter:{n}" for n in ("mountain_car", "pendulum", "make")]
    return [*BUILTIN, *(g for g in gym if callable(getattr(gym_adapter, g.rpartition(":")[2], None)))]


def complete_world(incomplete: str) -> list[str]:
    """The world names starting with ``incomplete``."""
    return [n for n in world_names() if n.startswith(incomplete)]


# ----- the options of a run's config, shared by ``run`` and ``teach`` -------------------------------------------
ConfigOpt = Annotated[Path | None, typer.Option("--config", help="A TOML config file (see `sgim-repro config show`).")]
SetOpt = Annotated[list[str], typer.Option("--set", help="Override any field: --set learner.window=10 (repeatable).")]


# ----- the options of serving a Rerun view, shared by ``view --serve`` and ``run --viewer serve`` ----------------
PortOpt = Annotated[
    int, typer.Option("--port", min=0, max=65535, help="Serving: the gRPC port recordings go to (0: any free one).")
]
WebPortOpt = Annotated[
    int,
    typer.Option("--web-port", min=0, max=65535, help="Serving: the port of the web viewer page (0: any free one)."),
]
BindOpt = Annotated[
    str, typer.Option("--bind", help="Serving: the address to listen on; 0.0.0.0 exposes the runs to the network.")
]
AnimateOpt = Annotated[
    str,
    typer.Option(
        help="Episodes played on the 'animation' timeline: auto (the first of each strategy from mid-run), none, "
        "or numbers such as 3,40,120."
    ),
]
EnvTrustOpt = Annotated[
    str | None,
    typer.Option(
        "--env",
        help="The world of a run whose world is an import path MODULE:FACTORY (the archive's own): naming it lets "
        "that module be imported; an archive alone never does.",
        autocompletion=complete_world,
    ),
]
TrustEnvOpt = Annotated[
    bool,
    typer.Option("--trust-env", help="Import whatever world the archives name (only for archives you made or trust)."),
]
