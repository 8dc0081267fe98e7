"""The world shared by all runs: the environment, the three teachers and the benchmark (spec §3-5).

Everything here is deterministic from the *world seed*. Building the tabletop world runs the oracle
(tens of seconds); the default world ships as package data named by its config hash, a non-default one
is built once and kept in the user cache (``$XDG_CACHE_HOME/sgim-repro/world``).
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from ..config import Config, canonical_json, config_hash, option, to_dict
from ..seeding import generator
from .base import rest_distance, space_by_name
from .oracle import OracleResult, grid_targets, nearest, reach
from .reach import ReachConfig, ReachingArm
from .tabletop import LEARNER_BODY, PHYSICS_VERSION, ArmBody, TabletopArm, TabletopConfig
from .teachers import Demonstration, Teacher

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
def teacher3_body(wcfg: WorldConfig) -> ArmBody:
    """Teacher 3's body (spec §4's recommended correspondence problem)."""
    return ArmBody(mirror=wcfg.teacher3_mirror, release_clock=wcfg.teacher3_release_clock)


def kinematic_table(arm: TabletopArm, n: int) -> tuple[list[tuple[float, float, float]], list[tuple[float, float]]]:
    """Final postures on an ``n^3`` grid of final-angle parameters and their hand positions (m)."""
    levels = [-1.0 + 2.0 * i / (n - 1) for i in range(n)]
    params, hands = [], []
    for b0 in levels:
        for b1 in levels:
            for b2 in levels:
                pol = (0.0, b0, 0.0, 0.0, b1, 0.0, 0.0, b2, 0.0, 1.0)
                _, finals, _, _ = arm.decode(pol)
                a = x = y = 0.0
                for q, length in zip(finals, arm.config.link_lengths, strict=True):
                    a += q
                    x += length * math.cos(a)
                    y += length * math.sin(a)
                params.append((b0, b1, b2))
                hands.append((x, y))
    return params, hands


def place_policy(finals: tuple[float, float, float], release_param: float) -> tuple[float, ...]:
    """A placing policy: mid-way angles half the final ones, final velocities 0 (dead zone), a release."""
    out: list[float] = []
    for f in finals:
        out += [0.5 * f, f, 0.0]
    return (*out, release_param)


def release_param_for(arm: TabletopArm, release_time: float) -> float:
    """The release parameter that releases at ``release_time`` (s) on ``arm``'s body (inverse mapping)."""
    cfg = arm.config
    x = (release_time / (arm.body.release_clock * cfg.duration) - 0.5) / 0.5
    if not 0.0 <= x <= 1.0:
        raise ValueError(f"release time {release_time} s is outside this body's release window")
    return min(1.0, x * cfg.release_saturation - 1.0)


class _PlaceOracle:
    def __init__(self, arm: TabletopArm, wcfg: WorldConfig) -> None:
        self.arm, self.wcfg = arm, wcfg
        self.params, self.hands = kinematic_table(arm, wcfg.kinematic_grid)

    def __call__(self, target: tuple[float, ...], release_param: float) -> OracleResult:
        ang, dist = target
        i = nearest(self.hands, (dist * math.cos(ang), dist * math.sin(ang)))
        start = place_policy(self.params[i], release_param)
        return reach(
            self.arm.execute,
            self.arm.place_space,
            target,
            start,
            (1, 4, 7),
            tolerance=self.wcfg.oracle_tolerance,
            max_iterations=self.wcfg.oracle_max_iterations,
        )


class _ThrowOracle:
    def __init__(self, arm: TabletopArm, wcfg: WorldConfig) -> None:
        self.arm, self.wcfg = arm, wcfg
        rng = generator(wcfg.world_seed, "oracle-pool")
        pool = rng.uniform(-1.0, 1.0, size=(wcfg.oracle_pool, arm.policy_dim))
        self.policies: list[tuple[float, ...]] = []
        self.coords: list[tuple[float, ...]] = []
        space = arm.throw_space
        for p in pool:
            o = arm.execute(p)
            if o.kind == "throw" and space.contains(o.value):
                self.policies.append(tuple(float(v) for v in p))
                self.coords.append(space.normalise(o.value))

    def __call__(self, target: tuple[float, ...]) -> OracleResult:
        space = self.arm.throw_space
        i = nearest(self.coords, space.normalise(target))
        return reach(
            self.arm.execute,
            space,
            target,
            self.policies[i],
            tuple(range(self.arm.policy_dim)),
            tolerance=self.wcfg.oracle_tolerance,
            max_iterations=self.wcfg.oracle_max_iterations,
        )


def _demos(results: list[tuple[tuple[float, ...], OracleResult]]) -> tuple[Demonstration, ...]:
    out = []
    for target, r in results:
        if r.ok:
            out.append(Demonstration(len(out), r.policy, r.outcome.kind, r.outcome.value, target))
    return tuple(out)


def build_tabletop_data(tcfg: TabletopConfig, wcfg: WorldConfig, progress: Callable[[str], None] | None = None) -> dict:
    """Run the oracle: the teachers' demonstration sets and the benchmark, as a JSON-able dict."""
    say = progress or (lambda _msg: None)
    learner = TabletopArm(tcfg, LEARNER_BODY)
    t3_arm = TabletopArm(tcfg, teacher3_body(wcfg))
    t0 = time.perf_counter()
    throw_oracle = _ThrowOracle(learner, wcfg)
    place_oracle = _PlaceOracle(learner, wcfg)
    t3_oracle = _PlaceOracle(t3_arm, wcfg)
    say(f"oracle warm starts ready ({time.perf_counter() - t0:.1f} s)")
    full_release = 1.0

    t1 = [(t, throw_oracle(t)) for t in grid_targets(learner.throw_space, wcfg.demo_grid)]
    say(f"teacher 1 (throwing): {sum(r.ok for _, r in t1)} demonstrations ({time.perf_counter() - t0:.1f} s)")
    place_targets = grid_targets(learner.place_space, wcfg.demo_grid)
    t2 = [(t, place_oracle(t, full_release)) for t in place_targets]
    say(f"teacher 2 (placing): {sum(r.ok for _, r in t2)} demonstrations ({time.perf_counter() - t0:.1f} s)")
    rel_rng = generator(wcfg.world_seed, "teacher3-release")
    lo, hi = wcfg.teacher3_release_window
    t3 = []
    for t, r2 in t2:
        release = float(rel_rng.uniform(lo, hi))
        if r2.ok:  # teachers 2 and 3 demonstrate the same outcomes: the targets teacher 2 reaches
            t3.append((t, t3_oracle(t, release_param_for(t3_arm, release))))
    # Keep only the targets both placing teachers reach, so their demonstrated outcome sets match.
    both = {t for t, r in t3 if r.ok}
    t2 = [(t, r) for t, r in t2 if t in both]
    t3 = [(t, r) for t, r in t3 if t in both]
    say(f"teacher 3 (placing, other body): {len(t3)} demonstrations ({time.perf_counter() - t0:.1f} s)")

    teachers = [
        {"name": "teacher-1", "expert": "throw", "body": {"mirror": False, "release_clock": 1.0}, "demos": _demos(t1)},
        {"name": "teacher-2", "expert": "place", "body": {"mirror": False, "release_clock": 1.0}, "demos": _demos(t2)},
        {
            "name": "teacher-3",
            "expert": "place",
            "body": {"mirror": wcfg.teacher3_mirror, "release_clock": wcfg.teacher3_release_clock},
            "demos": _demos(t3),
        },
    ]
    benchmark = {}
    for space, oracle in ((learner.throw_space, throw_oracle), (learner.place_space, None)):
        demo_targets = [d.target for t in teachers if t["expert"] == space.name for d in t["demos"]]
        reachable = []
        for c in grid_targets(space, wcfg.benchmark_grid):
            if any(rest_distance(space, c, d) < wcfg.benchmark_min_demo_distance for d in demo_targets):
                continue
            r = oracle(c) if oracle is not None else place_oracle(c, full_release)
            if r.ok:
                reachable.append(c)
        if len(reachable) < wcfg.benchmark_size:
            raise RuntimeError(
                f"only {len(reachable)} reachable benchmark candidates in {space.name}; "
                f"need benchmark_size = {wcfg.benchmark_size}: raise benchmark_grid"
            )
        pick = generator(wcfg.world_seed, f"benchmark-{space.name}").permutation(len(reachable))[: wcfg.benchmark_size]
        benchmark[space.name] = [list(reachable[i]) for i in sorted(pick.tolist())]
        say(
            f"benchmark {space.name}: {wcfg.benchmark_size} of {len(reachable)} reachable ({time.perf_counter() - t0:.1f} s)"
        )
    return {
        "format": WORLD_FORMAT,
        "teachers": [
            {
                **t,
                "demos": [
                    {"policy": list(d.policy), "kind": d.kind, "outcome": list(d.outcome), "target": list(d.target)}
                    for d in t["demos"]
                ],
            }
            for t in teachers
        ],
        "benchmark": benchmark,
    }


def tabletop_world_key(tcfg: TabletopConfig, wcfg: WorldConfig) -> str:
    """Hash naming the world data built from these configs."""
    return config_hash(
        {"format": WORLD_FORMAT, "physics": PHYSICS_VERSION, "tabletop": to_dict(tcfg), "world": to_dict(wcfg)}
    )


def data_hash(data: dict) -> str:
    """Hash of the teachers and benchmark content."""
    return config_hash({"teachers": data["teachers"], "benchmark": data["benchmark"]})


def user_cache_dir() -> Path:
    """The user cache directory of sgim-repro (``$XDG_CACHE_HOME/sgim-repro``, default ``~/.cache/sgim-repro``)."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "sgim-repro"


def packaged_world_file(key: str) -> Path | None:
    """The package-data file for a world key, if shipped."""
    f = resources.files("sgim_repro") / "data" / f"world-{key}.json"
    return Path(str(f)) if f.is_file() else None


def write_json_atomic(path: Path, obj: dict) -> None:
    """Write canonical JSON to ``path`` via a temporary file and a rename (never half-written)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(canonical_json(obj) + "\n")
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def _read_world_file(path: Path, key: str) -> dict:
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"world data file {path} is unreadable ({exc}); delete it to rebuild") from None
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
    data = build_tabletop_data(tcfg, wcfg, progress)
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
                Demonstration(i, tuple(d["policy"]), d["kind"], tuple(d["outcome"]), tuple(d["target"]))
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
