"""Sweeps: a grid of algorithms x seeds x config overrides, described in a TOML file.

    name = "window"
    algorithms = ["sgim-acts", "sagg-riac"]
    seeds = "0-7"                  # or a list
    protocol = "quick"             # the base budget (quick, paper, tiny); default quick
    [set]                          # fixed overrides for every run (optional)
    "learner.p3_noise" = 0.05
    [grid]                         # swept fields: every combination of their values
    "learner.window" = [10, 20, 40]

A study names its points instead of crossing fields: ``[[variant]]`` tables, each with a ``name``, an
optional ``algorithms`` list (default: the file's) and a ``set`` table of overrides (on top of the file's
``[set]``); a file has either ``[grid]`` or variants. A point's label is its variant name.

Every value is checked (field, type, range) before any run starts. Runs go to the run cache, so a
rerun of the same sweep does only what is missing.
"""

from __future__ import annotations

import itertools
import re
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ..config import ConfigError, apply_values
from ..experiment import ALGORITHM_EXPECT, RunConfig, is_algorithm, world_id
from ..inputs import InputError, parse_seed_list, read_input
from .run_cache import (
    ARCHIVE,
    MANIFEST,
    PROTOCOLS,
    RunRecord,
    RunSelectionError,
    cache_key,
    cache_root,
    fresh_jobs,
    protocol_config,
    world_hashes,
)

#: A variant's name: its folder under ``sweep run --out`` (as dataset names, plus ``=``, ``,`` and ``+``).
VARIANT_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9._=,+-]{0,99}")


def is_folder_name(label: str) -> bool:
    """``label`` names one folder inside another: no separator or NUL, not ``.`` or ``..``, not empty."""
    return bool(label) and label not in (".", "..") and not any(c in label for c in ("/", "\\", "\0"))


class SweepError(ValueError):
    """A sweep file that cannot be run; the message names the file and the entry."""


@dataclass(frozen=True)
class Point:
    """One grid point: its label (``field=value,...``) and its overrides."""

    label: str
    values: dict


@dataclass(frozen=True)
class Sweep:
    """A parsed, validated sweep."""

    path: Path
    name: str
    algorithms: tuple[str, ...]
    seeds: tuple[int, ...]
    points: tuple[Point, ...]
    fields: tuple[str, ...]
    jobs: tuple[tuple[RunConfig, int, str], ...]  # (config, seed, point label), seeds innermost

    @property
    def configs(self) -> list[RunConfig]:
        """Every distinct run config (grid point x algorithm), in job order."""
        return list(dict.fromkeys(c for c, _, _ in self.jobs))

    def point_of(self, cfg: RunConfig) -> str:
        """The label of the (first) point a run config belongs to.

        Raises:
            KeyError: the config is not one of this sweep's.
        """
        for c, _, label in self.jobs:
            if c == cfg:
                return label
        raise KeyError(f"config {cfg.algorithm} is not in sweep {self.name}")

    @property
    def labels(self) -> list[str]:
        """The grid-point label of each job, in job order."""
        return [label for _, _, label in self.jobs]


def load_sweep(path: str | Path) -> Sweep:
    """Read and validate a sweep file.

    Raises:
        SweepError: unreadable TOML, an unknown key, algorithm or field, or a value of the wrong type or range.
    """
    p = Path(path)
    try:
        data = tomllib.loads(read_input(p, "sweep file").decode("utf-8"))
    except InputError as exc:
        raise SweepError(str(exc)) from None
    except UnicodeDecodeError:
        raise SweepError(f"sweep file {p} is not UTF-8 text") from None
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"sweep file {p} is not valid TOML: {exc}") from None
    known = {"name", "algorithms", "seeds", "protocol", "set", "grid", "variant", "description"}
    unknown = sorted(set(data) - known)
    if unknown:
        raise SweepError(f"{p}: unknown key(s) {', '.join(unknown)}; expected {', '.join(sorted(known))}")
    algorithms = data.get("algorithms", ["sgim-acts"])
    if isinstance(algorithms, str):
        algorithms = [algorithms]
    bad = [a for a in algorithms if not is_algorithm(a)]
    if bad:
        raise SweepError(f"{p}: unknown algorithm(s) {', '.join(map(str, bad))}; expected {ALGORITHM_EXPECT}")
    protocol = data.get("protocol", "quick")
    if protocol not in PROTOCOLS:
        raise SweepError(f"{p}: unknown protocol {protocol!r}; expected {', '.join(PROTOCOLS)}")
    try:
        seeds = parse_seed_list(data.get("seeds", list(PROTOCOLS[protocol]["seeds"])), f"{p}: seeds")
    except InputError as exc:
        raise SweepError(str(exc)) from None
    fixed = data.get("set", {})
    grid = data.get("grid", {})
    if not isinstance(fixed, dict) or not isinstance(grid, dict):
        raise SweepError(f"{p}: [set] and [grid] must be tables")
    for k, v in grid.items():
        if not isinstance(v, list) or not v:
            raise SweepError(f"{p}: grid field {k!r} must list at least one value, got {v!r}")
    variants = data.get("variant", [])
    if variants and grid:
        raise SweepError(f"{p}: use either [grid] or [[variant]] tables, not both")
    if not isinstance(variants, list) or not all(isinstance(v, dict) for v in variants):
        raise SweepError(f"{p}: [[variant]] entries must be tables")
    fields = tuple(sorted(grid))
    points: list[tuple[Point, tuple[str, ...], tuple[int, ...]]] = []
    if variants:
        seen: set[str] = set()
        fset: set[str] = set()
        for i, v in enumerate(variants):
            extra = sorted(set(v) - {"name", "algorithms", "set", "seeds", "hypothesis"})
            if extra:
                raise SweepError(
                    f"{p}: variant {i + 1}: unknown key(s) {', '.join(extra)}; expected name, algorithms, seeds, set, hypothesis"
                )
            name = v.get("name")
            if not isinstance(name, str) or not name or name in seen:
                raise SweepError(f"{p}: variant {i + 1}: needs a unique non-empty 'name' (got {name!r})")
            if not VARIANT_NAME.fullmatch(name) or ".." in name:
                raise SweepError(
                    f"{p}: variant {i + 1}: name {name!r} must be a plain folder name (letters, digits, '.', '_', "
                    "'-', '=', ',', '+', at most 100, not starting with '.' or '-'): it names the variant's folder"
                )
            seen.add(name)
            algs = v.get("algorithms", algorithms)
            algs = [algs] if isinstance(algs, str) else list(algs)
            bad = [a for a in algs if not is_algorithm(a)]
            if bad:
                raise SweepError(
                    f"{p}: variant {name!r}: unknown algorithm(s) {', '.join(map(str, bad))}; expected {ALGORITHM_EXPECT}"
                )
            values = v.get("set", {})
            if not isinstance(values, dict):
                raise SweepError(f"{p}: variant {name!r}: 'set' must be a table")
            fset |= set(values)
            vseeds = seeds
            if "seeds" in v:
                try:
                    vseeds = parse_seed_list(v["seeds"], f"{p}: variant {name!r}: seeds")
                except InputError as exc:
                    raise SweepError(str(exc)) from None
            points.append((Point(name, dict(values)), tuple(algs), tuple(vseeds)))
        fields = tuple(sorted(fset))
    else:
        for combo in itertools.product(*(grid[f] for f in fields)):
            values = dict(zip(fields, combo, strict=True))
            label = ",".join(f"{f}={v}" for f, v in values.items()) or "base"
            if not is_folder_name(label):
                raise SweepError(
                    f"{p}: grid point {label!r} cannot name a folder (a value holds a path separator, a NUL or "
                    "is '.' or '..'): give it as a [[variant]] with a plain name"
                )
            points.append((Point(label, values), tuple(algorithms), tuple(seeds)))
    jobs = []
    for point, algs, pseeds in points:
        for a in algs:
            try:
                cfg = apply_values(protocol_config(protocol, a), {**fixed, **point.values})
            except ConfigError as exc:
                raise SweepError(f"{p}: {point.label}: {exc}") from None
            if cfg.algorithm != a:
                raise SweepError(f"{p}: 'algorithm' cannot be set or swept; list the algorithms instead")
            jobs += [(cfg, s, point.label) for s in pseeds]
    algorithms = list(dict.fromkeys(a for _, algs, _ in points for a in algs))
    seeds = sorted({s for _, _, ps in points for s in ps})
    return Sweep(
        p,
        str(data.get("name", p.stem)),
        tuple(algorithms),
        tuple(seeds),
        tuple(pt for pt, _, _ in points),
        fields,
        tuple(jobs),
    )


def status(sweep: Sweep, cache_dir: Path | None = None) -> tuple[int, int, list[tuple[str, str, int]]]:
    """(done, total, missing runs as (point label, algorithm, seed))."""
    root = cache_root(cache_dir)
    wh = world_hashes(c for c, _, _ in sweep.jobs)
    missing = []
    for c, s, label in sweep.jobs:
        if not _looks_done(root / cache_key(c, s, wh[world_id(c)])):
            missing.append((label, c.algorithm, s))
    return len(sweep.jobs) - len(missing), len(sweep.jobs), missing


def _looks_done(entry: Path) -> bool:
    """An entry with a non-empty archive and a manifest (a cheap look: every hit is checked when it is used)."""
    try:
        return (entry / ARCHIVE).stat().st_size > 0 and (entry / MANIFEST).is_file()
    except OSError:
        return False


def cached_runs(
    sweep: Sweep,
    cache_dir: Path | None = None,
    *,
    unique: bool = False,
    progress: Callable[[int, int], None] | None = None,
    warn: Callable[[str], None] | None = None,
) -> list[RunRecord]:
    """The run of each of the sweep's jobs, from the run cache, in job order (``unique``: each distinct
    (config, seed) once, at its first job). Every run must be there already: this never starts a run.

    Raises:
        RunSelectionError: runs are missing (the message names the sweep command that makes them), or a
            cache entry fails its check and could not be recomputed.
    """
    done, total, _ = status(sweep, cache_dir)
    if done < total:
        raise RunSelectionError(
            f"{total - done} of the {total} runs of {sweep.path} are missing: run `sgim-repro sweep run {sweep.path}` first"
        )
    pairs = [(c, s) for c, s, _ in sweep.jobs]
    if unique:
        pairs = list(dict.fromkeys(pairs))
    return fresh_jobs(pairs, cache_dir=cache_dir, progress=progress, warn=warn)
