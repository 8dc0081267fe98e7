"""Run directories: one folder per (algorithm, seed) holding the archive and a manifest.

``events.mcap`` is the canonical record (byte-identical for the same config and seed);
``manifest.json`` holds what must not enter it: wall-clock times, host, platform fingerprint, versions,
the git commit and dirty flag of the code. A run directory is never overwritten without ``force``; a
run killed midway leaves its flushed chunks and a manifest that says ``"complete": false``.
"""

from __future__ import annotations

import json
import os
import platform
import shutil
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from . import __version__
from .archive.writer import McapSink, versions
from .config import config_hash
from .events import Decision, RunFinished
from .experiment import RunConfig, run
from .fingerprint import platform_fingerprint
from .sinks import Sink, Tee


class RunExistsError(FileExistsError):
    """A run directory already exists and ``force`` was not given."""


def parse_seeds(text: str) -> list[int]:
    """``"0-9"`` -> 0..9, ``"0,3,5"`` -> [0, 3, 5], ``"2"`` -> [2]; a clear error otherwise."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            part = part.strip()
            if "-" in part:
                a, b = part.split("-", 1)
                lo, hi = int(a), int(b)
                if hi < lo:
                    raise ValueError
                seeds.extend(range(lo, hi + 1))
            else:
                seeds.append(int(part))
    except ValueError:
        raise ValueError(f"seeds must look like 0-9 or 0,3,5 (non-negative integers), got {text!r}") from None
    if any(s < 0 for s in seeds) or not seeds:
        raise ValueError(f"seeds must be non-negative integers, got {text!r}")
    return sorted(set(seeds))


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


def run_dir_name(algorithm: str, seed: int) -> str:
    """``<algorithm>-s<seed>``."""
    return f"{algorithm}-s{seed}"


class _StrategyCounter:
    def __init__(self) -> None:
        self.strategies: Counter[str] = Counter()
        self.kinds: Counter[str] = Counter()

    def emit(self, event) -> None:
        if isinstance(event, Decision):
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
    """Run and record into ``out / <algorithm>-s<seed>``.

    Raises:
        RunExistsError: the directory exists and ``force`` is false.
    """
    d = out / run_dir_name(cfg.algorithm, seed)
    if d.exists():
        if not force:
            raise RunExistsError(f"run directory {d} exists; pass --force to overwrite it")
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
    except BaseException:
        archive.abandon()  # no summary: the archive reads back as incomplete, up to its last flush
        for s in others:
            s.close()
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


def _write_manifest(d: Path, manifest: dict) -> None:
    tmp = d / f".{MANIFEST}.tmp"
    tmp.write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
    os.replace(tmp, d / MANIFEST)
