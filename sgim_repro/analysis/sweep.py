"""Sweeps: a grid of algorithms x seeds x config overrides, described in a TOML file.

    name = "window"
    algorithms = ["sgim-acts", "sagg-riac"]
    seeds = "0-7"                  # or a list
    protocol = "quick"             # the base budget (quick, paper, tiny); default quick
    [set]                          # fixed overrides for every run (optional)
    "learner.p3_noise" = 0.05
    [grid]                         # swept fields: every combination of their values
    "learner.window" = [10, 20, 40]

Every value is checked (field, type, range) before any run starts. Runs go to the run cache, so a
rerun of the same sweep does only what is missing.
"""

from __future__ import annotations

import itertools
import tomllib
from dataclasses import dataclass
from pathlib import Path

from ..config import ConfigError, apply_values, get_value
from ..experiment import ALGORITHMS, RunConfig, world_id
from ..runner import parse_seeds
from .runs import ARCHIVE, PROTOCOLS, cache_key, cache_root, protocol_config, world_hashes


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
        data = tomllib.loads(p.read_text())
    except FileNotFoundError:
        raise SweepError(f"sweep file {p} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"sweep file {p} is not valid TOML: {exc}") from None
    known = {"name", "algorithms", "seeds", "protocol", "set", "grid"}
    unknown = sorted(set(data) - known)
    if unknown:
        raise SweepError(f"{p}: unknown key(s) {', '.join(unknown)}; expected {', '.join(sorted(known))}")
    algorithms = data.get("algorithms", ["sgim-acts"])
    if isinstance(algorithms, str):
        algorithms = [algorithms]
    bad = [a for a in algorithms if a not in ALGORITHMS]
    if bad:
        raise SweepError(f"{p}: unknown algorithm(s) {', '.join(bad)}; expected {', '.join(ALGORITHMS)}")
    protocol = data.get("protocol", "quick")
    if protocol not in PROTOCOLS:
        raise SweepError(f"{p}: unknown protocol {protocol!r}; expected {', '.join(PROTOCOLS)}")
    seeds_raw = data.get("seeds", list(PROTOCOLS[protocol]["seeds"]))
    try:
        seeds = (
            parse_seeds(seeds_raw)
            if isinstance(seeds_raw, str)
            else parse_seeds(",".join(str(int(s)) for s in seeds_raw))
        )
    except (ValueError, TypeError) as exc:
        raise SweepError(f"{p}: seeds: {exc}") from None
    fixed = data.get("set", {})
    grid = data.get("grid", {})
    if not isinstance(fixed, dict) or not isinstance(grid, dict):
        raise SweepError(f"{p}: [set] and [grid] must be tables")
    for k, v in grid.items():
        if not isinstance(v, list) or not v:
            raise SweepError(f"{p}: grid field {k!r} must list at least one value, got {v!r}")
    fields = tuple(sorted(grid))
    points = []
    for combo in itertools.product(*(grid[f] for f in fields)):
        values = dict(zip(fields, combo, strict=True))
        points.append(Point(",".join(f"{f}={v}" for f, v in values.items()) or "base", values))
    jobs = []
    for point in points:
        for a in algorithms:
            try:
                cfg = apply_values(protocol_config(protocol, a), {**fixed, **point.values})
            except ConfigError as exc:
                raise SweepError(f"{p}: {exc}") from None
            if cfg.algorithm != a:
                raise SweepError(f"{p}: 'algorithm' cannot be set or swept; list the algorithms instead")
            jobs += [(cfg, s, point.label) for s in seeds]
    return Sweep(p, str(data.get("name", p.stem)), tuple(algorithms), tuple(seeds), tuple(points), fields, tuple(jobs))


def status(sweep: Sweep, cache_dir: Path | None = None) -> tuple[int, int, list[tuple[str, str, int]]]:
    """(done, total, missing runs as (point label, algorithm, seed))."""
    root = cache_root(cache_dir)
    wh = world_hashes(c for c, _, _ in sweep.jobs)
    missing = []
    for c, s, label in sweep.jobs:
        if not (root / cache_key(c, s, wh[world_id(c)]) / ARCHIVE).is_file():
            missing.append((label, c.algorithm, s))
    return len(sweep.jobs) - len(missing), len(sweep.jobs), missing


def group_value(cfg: RunConfig, field: str) -> str:
    """The value of ``field`` in a run's config, as a label."""
    try:
        return f"{field}={get_value(cfg, field)}"
    except ConfigError as exc:
        raise SweepError(f"--group-by: {exc}") from None
