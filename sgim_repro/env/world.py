"""The world shared by all runs: the environment, the three teachers and the benchmark (spec §3-5).

Everything here is deterministic from the *world seed*. Building the tabletop world runs the oracle
(:mod:`sgim_repro.env.tabletop_teachers`, tens of seconds); the default world ships as package data named
by its config hash, a non-default one is built once and kept in the user cache
(``$XDG_CACHE_HOME/sgim-repro/world``, see :mod:`sgim_repro.storage`).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from ..config import Config, config_hash, option, to_dict
from ..seeding import generator
from ..storage import user_cache_dir, write_json_atomic
from .base import Teacher as TeacherProtocol
from .base import space_by_name
from .benchmark import own_benchmark, random_policy_benchmark
from .factory import EnvError, make_env
from .provenance import provenance
from .reach import ReachConfig, ReachingArm
from .tabletop import PHYSICS_VERSION, TabletopArm, TabletopConfig
from .tabletop_teachers import build_tabletop_data, kinematic_table, place_policy, release_param_for, teacher3_body
from .teachers import Demo, Teacher

__all__ = [
    "WORLD_FORMAT",
    "World",
    "WorldConfig",
    "build_tabletop_data",
    "data_hash",
    "factory_world",
    "kinematic_table",
    "packaged_world_file",
    "place_policy",
    "reach_world",
    "release_param_for",
    "tabletop_world",
    "tabletop_world_data",
    "tabletop_world_key",
    "teacher3_body",
    "user_cache_dir",
    "world_from_data",
    "write_json_atomic",
]

WORLD_FORMAT = 1


@dataclass(frozen=True)
class WorldConfig(Config):
    """What every run shares: seeds and construction of the teachers and the benchmark (spec §4-5)."""

    world_seed: int = option(
        0,
        "World seed: fixes the oracle, the teachers' sets and the benchmark.",
        "ours",
        check=lambda v: v >= 0,
        expect=">= 0",
    )
    demo_grid: int = option(
        10,
        "Teachers' targets: an n x n grid of cell centres over each subspace, reachable ones kept (about 100).",
        "ours",
        check=lambda v: 1 <= v <= 100,
        expect="1..100",
    )
    throw_demo_distance: tuple[float, float] = option(
        (0.0, 1.0),
        "Teacher 1's targets span this part of the throw distance range (fractions of it; the demo_grid x demo_grid "
        "grid is laid over the part). The default is the whole range, as the paper's 'equally distributed in the "
        "reachable space'; a narrower part is a world study variant (docs/study/world.md).",
        "ours",
        check=lambda v: 0 <= v[0] < v[1] <= 1,
        expect="0 <= low < high <= 1",
        sparse=True,
    )
    place_demo_angle: tuple[float, float] = option(
        (0.0, 1.0),
        "Teachers 2 and 3's targets span this part of the place angle range (fractions of it, from -place_angle_deg; "
        "the grid is laid over the part). The default is the whole range; a narrower part is a world study variant.",
        "ours",
        check=lambda v: 0 <= v[0] < v[1] <= 1,
        expect="0 <= low < high <= 1",
        sparse=True,
    )
    benchmark_grid: int = option(
        15,
        "Benchmark candidates: an n x n grid of cell centres, offset from the demo grid, filtered by the oracle.",
        "ours",
        check=lambda v: 1 <= v <= 200,
        expect="1..200",
    )
    benchmark_size: int = option(100, "Benchmark points per subspace.", "ours", check=lambda v: v >= 1, expect=">= 1")
    benchmark_min_demo_distance: float = option(
        0.01,
        "No benchmark point may lie closer than this (fraction of the diagonal) to a teacher's target.",
        "ours",
        check=lambda v: v >= 0,
        expect=">= 0",
    )
    oracle_tolerance: float = option(
        0.01,
        "A demonstration lands within this fraction of the diagonal of its target.",
        "ours",
        check=lambda v: 0 < v < 1,
        expect="in (0, 1)",
    )
    oracle_max_iterations: int = option(
        15, "Gauss-Newton iterations of the oracle per target.", "ours", check=lambda v: v >= 1, expect=">= 1"
    )
    oracle_pool: int = option(
        3000,
        "Random movements whose throws warm-start the throw oracle.",
        "ours",
        check=lambda v: v >= 1,
        expect=">= 1",
    )
    kinematic_grid: int = option(
        21,
        "Final-posture look-up table resolution per joint, warm-starting the place oracle.",
        "ours",
        check=lambda v: 2 <= v <= 100,
        expect="2..100",
    )
    teacher3_mirror: bool = option(
        True, "Teacher 3's body is the learner's mirror image (correspondence problem).", "ours"
    )
    teacher3_release_clock: float = option(
        1.5,
        "Teacher 3's release clock is this many times slower than the learner's.",
        "ours",
        check=lambda v: v > 0,
        expect="> 0",
    )
    teacher3_release_window: tuple[float, float] = option(
        (1.05, 1.35),
        "Teacher 3 releases its places at a time drawn uniformly in this window (s), after its movement ends.",
        "ours",
        check=lambda v: 0 < v[0] <= v[1],
        expect="0 < low <= high",
    )
    random_benchmark_policies: int = option(
        1000,
        "An import-path environment without its own benchmark: random policies whose outcomes the benchmark is "
        "spread over (sgim_repro.env.benchmark.random_policy_benchmark).",
        "ours",
        check=lambda v: v >= 1,
        expect=">= 1",
        sparse=True,
    )
    reach_benchmark_size: int = option(
        100,
        "Reaching arm: benchmark points, spread evenly over the reachable area (farthest points of 100x as many).",
        "lineage",
        check=lambda v: v >= 1,
        expect=">= 1",
    )


@dataclass(frozen=True)
class World:
    """An environment with its teachers and benchmark.

    Attributes:
        env: the learner's environment.
        teachers: the teachers, in order (teacher n is ``teachers[n - 1]``); empty for the reaching arm.
        benchmark: per outcome type, the benchmark points in a fixed order (subspace units).
        data_hash: sha256 (16 hex) of the canonical JSON of the teachers and benchmark.
        config_hash: hash of the configs the world was built from.
        config: the world config it was built from.
    """

    env: object
    teachers: tuple[Teacher, ...]
    benchmark: dict[str, tuple[tuple[float, ...], ...]]
    data_hash: str
    config_hash: str
    config: WorldConfig

    def teacher(self, n: int) -> Teacher:
        """Teacher ``n`` (1-based), with a clear error naming the valid numbers."""
        if not 1 <= n <= len(self.teachers):
            raise KeyError(f"unknown teacher {n}; this world has teachers 1..{len(self.teachers)}")
        return self.teachers[n - 1]


# ----- the tabletop world ------------------------------------------------------------------------------
def tabletop_world_key(tcfg: TabletopConfig, wcfg: WorldConfig) -> str:
    """Hash naming the world data built from these configs."""
    return config_hash(
        {"format": WORLD_FORMAT, "physics": PHYSICS_VERSION, "tabletop": to_dict(tcfg), "world": to_dict(wcfg)}
    )


def data_hash(data: dict) -> str:
    """Hash of the teachers and benchmark content."""
    return config_hash({"teachers": data["teachers"], "benchmark": data["benchmark"]})


def packaged_world_file(key: str) -> Path | None:
    """The package-data file for a world key, if shipped."""
    f = resources.files("sgim_repro") / "data" / f"world-{key}.json"
    return Path(str(f)) if f.is_file() else None


def _read_world_file(path: Path, key: str) -> dict:
    from ..inputs import MAX_INPUT_BYTES, InputError, read_input

    try:
        data = json.loads(read_input(path, "world data file", 4 * MAX_INPUT_BYTES).decode("utf-8"))
    except (InputError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise ValueError(f"world data file {path} is unreadable ({exc}); delete it to rebuild") from None
    if (
        not isinstance(data, dict)
        or not isinstance(data.get("teachers"), list)
        or not isinstance(data.get("benchmark"), dict)
    ):
        raise ValueError(
            f"world data file {path} is not a world (a JSON object with teachers and a benchmark); delete it to rebuild"
        )
    if data.get("key") != key or data.get("format") != WORLD_FORMAT:
        raise ValueError(f"world data file {path} does not match its name (key {data.get('key')!r}, expected {key!r})")
    if data.get("data_hash") != data_hash(data):
        raise ValueError(f"world data file {path} is corrupt: its content does not match its data_hash")
    return data


def tabletop_world_data(
    tcfg: TabletopConfig | None = None,
    wcfg: WorldConfig | None = None,
    *,
    rebuild: bool = False,
    cache_dir: Path | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """The world data for these configs: shipped package data, the user cache, or built (then cached)."""
    tcfg, wcfg = tcfg or TabletopConfig(), wcfg or WorldConfig()
    key = tabletop_world_key(tcfg, wcfg)
    if not rebuild:
        shipped = packaged_world_file(key)
        if shipped is not None:
            return _read_world_file(shipped, key)
        cached = (cache_dir or user_cache_dir() / "world") / f"world-{key}.json"
        if cached.is_file():
            return _read_world_file(cached, key)
    data = {"format": WORLD_FORMAT, **build_tabletop_data(tcfg, wcfg, progress)}
    data["key"] = key
    data["config"] = {"tabletop": to_dict(tcfg), "world": to_dict(wcfg)}
    data["data_hash"] = data_hash(data)
    if not rebuild:
        write_json_atomic((cache_dir or user_cache_dir() / "world") / f"world-{key}.json", data)
    return data


def world_from_data(env: TabletopArm, data: dict, key: str, wcfg: WorldConfig) -> World:
    """Turn world data into a :class:`World`."""
    teachers = tuple(
        Teacher(
            t["name"],
            t["expert"],
            dict(t["body"]),
            tuple(
                Demo(i, tuple(d["policy"]), d["kind"], tuple(d["outcome"]), tuple(d["target"]))
                for i, d in enumerate(t["demos"])
            ),
        )
        for t in data["teachers"]
    )
    bench = {k: tuple(tuple(p) for p in v) for k, v in data["benchmark"].items()}
    for name in bench:
        space_by_name(env.spaces, name)
    return World(env, teachers, bench, data["data_hash"], key, wcfg)


def tabletop_world(tcfg: TabletopConfig | None = None, wcfg: WorldConfig | None = None, **kwargs) -> World:
    """The tabletop world (environment, three teachers, benchmark) for these configs."""
    tcfg, wcfg = tcfg or TabletopConfig(), wcfg or WorldConfig()
    data = tabletop_world_data(tcfg, wcfg, **kwargs)
    return world_from_data(TabletopArm(tcfg), data, data["key"], wcfg)


def reach_world(rcfg: ReachConfig | None = None, wcfg: WorldConfig | None = None) -> World:
    """The reaching arm with its benchmark (no teachers): points spread evenly over the reachable area.

    See :meth:`ReachingArm.benchmark`; drawn from the world seed's ``reach-benchmark`` generator.
    """
    rcfg, wcfg = rcfg or ReachConfig(), wcfg or WorldConfig()
    env = ReachingArm(rcfg)
    pts = env.benchmark(generator(wcfg.world_seed, "reach-benchmark"), wcfg.reach_benchmark_size)
    bench = {"hand": tuple(tuple(p) for p in pts)}
    key = config_hash({"reach": to_dict(rcfg), "world": to_dict(wcfg)})
    return World(env, (), bench, config_hash({"benchmark": [list(p) for p in pts]}), key, wcfg)


def factory_world(spec: str, options: Mapping[str, Any], wcfg: WorldConfig) -> World:
    """The :class:`World` of a factory-built environment (:mod:`.factory`; teachers optional): its teachers,
    its own benchmark or one from random policies (:mod:`.benchmark`), keyed and hashed with its provenance.

    Raises:
        EnvError: the environment cannot be built, a teacher lacks the protocol, or no benchmark can be made.
    """
    env = make_env(spec, options)
    teachers = tuple(getattr(env, "teachers", ()) or ())
    for i, t in enumerate(teachers, 1):
        if not isinstance(t, TeacherProtocol):
            raise EnvError(
                f"environment {spec!r}: teacher {i} ({type(t).__name__}) lacks name or answer(request, rng) "
                "(see sgim_repro.env.base.Teacher)"
            )
    if callable(getattr(env, "benchmark", None)):
        bench = own_benchmark(env, wcfg.benchmark_size, wcfg.world_seed, spec)
        source = "factory"
    else:
        bench = random_policy_benchmark(env, wcfg.benchmark_size, wcfg.random_benchmark_policies, wcfg.world_seed)
        source = "random policies"
    prov = provenance(spec, options, env)
    key = config_hash({"env": spec, "options": prov["options"], "env_config": prov["config"], "world": to_dict(wcfg)})
    # The data hash also names the code that makes the world (the module's source and version): sgim-repro's
    # own code hash does not cover it, and the run cache keys runs by this hash.
    data = config_hash(
        {
            "benchmark": {k: [list(p) for p in v] for k, v in bench.items()},
            "benchmark_source": source,
            "teachers": [getattr(t, "name", f"teacher-{i}") for i, t in enumerate(teachers, 1)],
            "module_sha256": prov["module_sha256"],
            "version": prov["version"],
        }
    )
    return World(env, teachers, bench, data, key, wcfg)
