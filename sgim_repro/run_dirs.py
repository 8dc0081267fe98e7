"""Run directories: one folder per (config, seed) holding the archive and a manifest.

``events.mcap`` is the canonical record (byte-identical for the same config and seed);
``manifest.json`` holds what must not enter it: wall-clock times, host, platform fingerprint, versions,
the git commit and dirty flag of the code. A run directory is never overwritten without ``force``.

A run stopped midway by an exception (Ctrl-C's ``KeyboardInterrupt``, a SIGTERM turned into one by the
CLI, an error) is finalised as incomplete: the archive gets an ``interrupted`` metadata record and its
summary and footer, so it reads back with every event emitted so far and ``complete = False``; the
manifest says ``"complete": false`` and, under ``"interrupted"``, why and at which movement. A run killed
outright (SIGKILL, power loss) leaves its flushed chunks (at most ``flush_every`` movements lost) and the
manifest written at its start, which already says ``"complete": false``.
"""

from __future__ import annotations

import contextlib
import json
import platform
import shutil
import signal
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from . import __version__
from .archive.writer import McapSink, versions
from .config import config_hash
from .events import Decision, Movement, RunFinished
from .experiment import RunConfig, run
from .fingerprint import platform_fingerprint
from .sinks import Sink, Tee
from .storage import write_bytes_atomic


class RunExistsError(FileExistsError):
    """A run directory already exists and ``force`` was not given."""


class RunInterrupted(KeyboardInterrupt):
    """A run stopped by a signal (SIGINT: Ctrl-C; SIGTERM); its archive was finalised as incomplete.

    Attributes:
        signum: the signal.
        run_dir: the run directory.
        movements: movements recorded (the archive reads back up to this movement).
        budget: the run's movement budget.
    """

    def __init__(self, signum: int, run_dir: Path, movements: int, budget: int) -> None:
        super().__init__(signal_name(signum))
        self.signum, self.run_dir, self.movements, self.budget = signum, run_dir, movements, budget

    @property
    def exit_code(self) -> int:
        """The shell's convention: 128 + the signal number (130 for SIGINT, 143 for SIGTERM)."""
        return 128 + self.signum

    def message(self) -> str:
        """One line for the terminal."""
        return (
            f"interrupted by {signal_name(self.signum)} at movement {self.movements} of {self.budget}: "
            f"{self.run_dir / ARCHIVE} is an incomplete prefix (flagged in it and in {MANIFEST}); "
            "rerun with --force to remake it"
        )


def signal_name(signum: int) -> str:
    """``SIGINT``, ``SIGTERM``, ... (the number for an unknown signal)."""
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


ARCHIVE = "events.mcap"
MANIFEST = "manifest.json"


def git_state() -> dict | None:
    """Commit and dirty flag of the sgim-repro source, when it runs from a git checkout (else None)."""
    import subprocess

    here = Path(__file__).resolve().parent
    try:
        commit = subprocess.run(
            ["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10
        )
        if commit.returncode != 0:
            return None
        status = subprocess.run(
            ["git", "-C", str(here), "status", "--porcelain"], capture_output=True, text=True, timeout=10
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": commit.stdout.strip(), "dirty": bool(status.stdout.strip())}


def is_default_config(cfg: RunConfig) -> bool:
    """Whether ``cfg`` is its algorithm's default config (:class:`RunConfig` with only the algorithm set)."""
    from .config import to_dict

    return to_dict(cfg) == to_dict(RunConfig(algorithm=cfg.algorithm))


def run_dir_name(cfg: RunConfig, seed: int) -> str:
    """The folder name of the run of ``cfg`` with ``seed``, distinct for distinct configs.

    ``<algorithm>-s<seed>`` when ``cfg`` is its algorithm's default config, else
    ``<algorithm>-s<seed>-<hash8>``: the first 8 hex digits of :func:`~sgim_repro.config.config_hash`
    (which never includes the seed: a :class:`RunConfig` has none), the same digits that start the
    ``config_hash`` of the run's manifest and of ``sgim-repro inspect``. So ``--env reach``,
    ``--movements 200`` or ``--set learner.window=10`` each get their own folder, and the same config and
    seed always name the same folder.
    """
    base = f"{cfg.algorithm}-s{seed}"
    return base if is_default_config(cfg) else f"{base}-{config_hash(cfg)[:8]}"


class _StrategyCounter:
    def __init__(self) -> None:
        self.strategies: Counter[str] = Counter()
        self.kinds: Counter[str] = Counter()
        self.movements = 0

    def emit(self, event) -> None:
        if isinstance(event, Movement):
            self.movements = event.index + 1
        elif isinstance(event, Decision):
            self.strategies[event.strategy] += 1
            self.kinds[event.kind] += 1

    def close(self) -> None:
        pass


@dataclass(frozen=True)
class RunSummary:
    """What ``sgim-repro run`` prints at the end of a run."""

    path: Path
    final: RunFinished
    strategy_shares: dict[str, float]
    kind_shares: dict[str, float]
    seconds: float


def run_to_dir(
    cfg: RunConfig,
    seed: int,
    out: Path,
    *,
    force: bool = False,
    extra_sink: Sink | None = None,
    progress: Callable[[int, int], None] | None = None,
    world=None,
) -> RunSummary:
    """Run and record into ``out / run_dir_name(cfg, seed)`` (``<algorithm>-s<seed>[-<hash8>]``).

    Raises:
        RunExistsError: the directory exists and ``force`` is false.
        RunInterrupted: a ``KeyboardInterrupt`` stopped the run (with a ``signum`` attribute for another
            signal than SIGINT); the archive and manifest were finalised as incomplete.
    """
    d = out / run_dir_name(cfg, seed)
    if d.exists() or d.is_symlink():
        if not force:
            raise RunExistsError(f"run directory {d} exists; pass --force to overwrite it")
        if d.is_symlink() or not d.is_dir():
            d.unlink()  # a link (or a file) in the way is replaced, never followed
        else:
            shutil.rmtree(d)
    d.mkdir(parents=True)
    started = time.time()
    manifest = {
        "algorithm": cfg.algorithm,
        "seed": seed,
        "config_hash": config_hash(cfg),
        "complete": False,
        "started_unix": started,
        "host": platform.node(),
        "platform": platform_fingerprint(),
        "sgim_repro": __version__,
        "versions": versions(),
        "git": git_state(),
    }
    _write_manifest(d, manifest)
    counter = _StrategyCounter()
    archive = McapSink(d / ARCHIVE)
    others = [counter] + ([extra_sink] if extra_sink is not None else [])
    tee = Tee(archive, *others)
    try:
        final = run(cfg, seed, tee, world=world, progress=progress)
    except BaseException as exc:
        signum = getattr(exc, "signum", signal.SIGINT) if isinstance(exc, KeyboardInterrupt) else None
        why = (
            {"signal": signal_name(signum), "movements": str(counter.movements)}
            if signum is not None
            else {"error": f"{type(exc).__name__}: {exc}"[:500], "movements": str(counter.movements)}
        )
        _stop(archive, others, why)
        manifest.update(complete=False, interrupted=why, finished_unix=time.time(), seconds=time.time() - started)
        with contextlib.suppress(OSError):
            _write_manifest(d, manifest)
        if signum is not None:
            raise RunInterrupted(signum, d, counter.movements, cfg.movements) from exc
        raise
    tee.close()
    manifest.update(complete=True, finished_unix=time.time(), seconds=time.time() - started)
    _write_manifest(d, manifest)
    n = sum(counter.strategies.values()) or 1
    return RunSummary(
        d,
        final,
        {k: v / n for k, v in sorted(counter.strategies.items())},
        {k: v / n for k, v in sorted(counter.kinds.items())},
        time.time() - started,
    )


def _stop(archive: McapSink, others: list, why: dict[str, str]) -> None:
    """Finalise the archive as incomplete and close the other sinks; never raises over the first exception."""
    try:
        archive.close_incomplete(why)
    except Exception:  # noqa: BLE001 - e.g. the disk is full: keep what was flushed
        with contextlib.suppress(Exception):
            archive.abandon()
    for s in others:
        with contextlib.suppress(Exception):  # a viewer that fails to close must not hide why the run stopped
            s.close()


def _write_manifest(d: Path, manifest: dict) -> None:
    # A fixed temporary name: one process writes a run directory, and the run cache knows a leftover one.
    text = json.dumps(manifest, indent=2, sort_keys=True) + "\n"
    write_bytes_atomic(d / MANIFEST, text.encode(), temp=f".{MANIFEST}.tmp")
