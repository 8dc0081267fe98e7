"""The tabletop arm's own checks (spec §3-4).

:func:`check_tabletop` measures the tabletop arm's required properties: throw and place shares, bit-for-bit
determinism, smoothness, the slide, the teachers' replay errors, the benchmark. The checker of any
environment's contract is :mod:`sgim_repro.env.contract_check`; ``env check`` runs that one and then, for the
tabletop arm, this one (:mod:`sgim_repro.env.env_check`). Every check is one
:class:`~sgim_repro.env.check_report.CheckLine`: ``ok``, ``warn`` (worth knowing, never a failure) or ``FAIL``
with its reason; speed is reported, never a failure.
"""

from __future__ import annotations

import hashlib
import math
import statistics
import struct
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..config import Config, option, positive
from ..fingerprint import platform_fingerprint
from ..seeding import generator
from .base import normalised_distance, rest_distance
from .check_report import CheckReport
from .tabletop import TabletopArm, slide_closed_form, slide_simulated
from .world import World


@dataclass(frozen=True)
class CheckConfig(Config):
    """Sample sizes and thresholds of the environment checker (spec §3, property numbers in brackets)."""

    seed: int = option(
        12345, "Seed of the checker's own random policies.", "ours", check=lambda v: v >= 0, expect=">= 0"
    )
    random_movements: int = option(
        2000,
        "Uniform random policies measured for the throw / place shares [1].",
        "ours",
        check=lambda v: v >= 10,
        expect=">= 10",
    )
    min_throw_share: float = option(
        0.80,
        "Random policies must throw at least this share [1].",
        "ours",
        check=lambda v: 0 <= v <= 1,
        expect="in [0, 1]",
    )
    place_share_range: tuple[float, float] = option(
        (0.005, 0.05),
        "Random policies must place within this share range [1].",
        "ours",
        check=lambda v: 0 <= v[0] <= v[1] <= 1,
        expect="0 <= low <= high <= 1",
    )
    determinism_policies: int = option(
        64,
        "Policies compared bit for bit in two orders, a fresh world and a fresh process [2].",
        "ours",
        check=lambda v: v >= 1,
        expect=">= 1",
    )
    smooth_lines: int = option(
        20, "Random lines in policy space for the smoothness check [3].", "ours", check=lambda v: v >= 1, expect=">= 1"
    )
    smooth_steps: int = option(200, "Steps along each line [3].", "ours", check=lambda v: v >= 3, expect=">= 3")
    smooth_factor: float = option(
        10.0,
        "No step may move the rest position by more than this times the line's median step [3].",
        "ours",
        check=positive,
        expect="> 0",
    )
    teacher3_max_place_share: float = option(
        0.10,
        "Teacher 3's demonstrations replayed by the learner place in fewer than this share of cases.",
        "ours",
        check=lambda v: 0 <= v <= 1,
        expect="in [0, 1]",
    )
    teacher3_min_position_error: float = option(
        0.30,
        "... and miss the demonstrated rest position by at least this fraction of the diagonal on average.",
        "ours",
        check=lambda v: 0 <= v <= 1,
        expect="in [0, 1]",
    )
    slide_tolerance: float = option(
        1e-9, "The simulated and closed-form slides must agree within this (m).", "ours", check=positive, expect="> 0"
    )
    perturbation: float = option(
        0.03,
        "Noise (fraction of each parameter's range) added to teacher 2's places for place_perturbed_place_share (reported).",
        "ours",
        check=lambda v: v >= 0,
        expect=">= 0",
    )
    speed_movements: int = option(
        1000,
        "Random movements timed for movements_per_second (reported, never a failure).",
        "ours",
        check=lambda v: v >= 1,
        expect=">= 1",
    )


def outcome_digest(env: TabletopArm, policies: Sequence[Sequence[float]]) -> str:
    """sha256 of the exact bits of the outcomes (type, value, release state) of ``policies``, in order."""
    h = hashlib.sha256()
    for p in policies:
        o = env.execute(np.asarray(p, dtype=np.float64))
        h.update(o.kind.encode())
        h.update(struct.pack("<2d", *o.value))
        h.update(
            struct.pack(
                "<4d", o.info["release_x"], o.info["release_y"], o.info["release_speed"], o.info["release_time"]
            )
        )
    return h.hexdigest()


def subprocess_digest(policies: np.ndarray) -> str:
    """The same digest computed by a fresh Python process (default configs)."""
    code = (
        "import sys, numpy as np\n"
        "from sgim_repro.env.tabletop_check import outcome_digest\n"
        "from sgim_repro.env.tabletop import TabletopArm\n"
        "p = np.frombuffer(sys.stdin.buffer.read(), dtype='<f8').reshape(-1, 10)\n"
        "print(outcome_digest(TabletopArm(), p))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        input=policies.astype("<f8").tobytes(),
        capture_output=True,
        check=True,
        timeout=300,
    )
    return out.stdout.decode().strip()


def check_tabletop(world: World, cfg: CheckConfig | None = None, *, subprocess_check: bool = True) -> CheckReport:
    """Measure the properties of spec §3-4 on ``world`` (a tabletop world).

    Args:
        world: the world to check (its environment must be a :class:`TabletopArm`).
        cfg: sample sizes and thresholds.
        subprocess_check: also compare outcomes with a fresh process (only for the default configs).
    """
    cfg = cfg or CheckConfig()
    env = world.env
    if not isinstance(env, TabletopArm):
        raise TypeError("check_tabletop needs the tabletop world")
    rep = CheckReport(section="tabletop")
    v = rep.values

    # [1] random policies: mostly throws, a few places
    rng = generator(cfg.seed, "check-random")
    pols = rng.uniform(-1.0, 1.0, size=(cfg.random_movements, env.policy_dim))
    kinds = [env.execute(p).kind for p in pols]
    v["random_throw_share"] = kinds.count("throw") / len(kinds)
    v["random_place_share"] = kinds.count("place") / len(kinds)
    rep.require(
        "random_throw_share",
        v["random_throw_share"] >= cfg.min_throw_share,
        f"{v['random_throw_share']:.3f} < {cfg.min_throw_share}",
        f"{v['random_throw_share']:.3f} of {len(kinds)} random policies throw (at least {cfg.min_throw_share})",
    )
    lo, hi = cfg.place_share_range
    rep.require(
        "random_place_share",
        lo <= v["random_place_share"] <= hi,
        f"{v['random_place_share']:.4f} outside [{lo}, {hi}]",
        f"{v['random_place_share']:.4f} of them place (within [{lo}, {hi}])",
    )

    # [2] determinism: two orders, a fresh world object, a fresh process
    det = pols[: cfg.determinism_policies]
    demo_pols = [d.policy for t in world.teachers for d in t.demos[:: max(1, len(t.demos) // 8)]]
    det = np.vstack([det, np.asarray(demo_pols, dtype=np.float64).reshape(-1, env.policy_dim)])
    forward = outcome_digest(env, det)
    fresh = TabletopArm(env.config)
    backward = [env.execute(p) for p in det[::-1]][::-1]
    in_process = forward == outcome_digest(fresh, det) and all(
        a.value == b.value and a.kind == b.kind for a, b in zip(backward, [fresh.execute(p) for p in det], strict=True)
    )
    v["deterministic_in_process"] = in_process
    if subprocess_check:
        across = subprocess_digest(det) == outcome_digest(TabletopArm(), det)
        v["deterministic_across_processes"] = across
    else:
        across = True
    v["deterministic"] = bool(in_process and across)
    v["outcome_digest"] = forward
    rep.require(
        "deterministic",
        v["deterministic"],
        "the same policies gave different bits"
        + ("" if in_process else " in this process")
        + ("" if across else " in a fresh process"),
        f"{len(det)} policies (random and demonstrated): equal bits in two orders, a fresh world"
        + (" and a fresh process" if subprocess_check else " (fresh process not compared)"),
    )

    # [3] smoothness along random lines
    lrng = generator(cfg.seed, "check-lines")
    worst = 0.0
    for _ in range(cfg.smooth_lines):
        a, b = lrng.uniform(-1.0, 1.0, size=(2, env.policy_dim))
        rest = []
        for s in range(cfg.smooth_steps + 1):
            o = env.execute(a + (b - a) * (s / cfg.smooth_steps))
            rest.append((o.info["rest_x"], o.info["rest_y"]))
        steps = [math.dist(rest[i], rest[i + 1]) for i in range(cfg.smooth_steps)]
        med = statistics.median(steps)
        ratio = max(steps) / med if med > 0 else (0.0 if max(steps) == 0 else math.inf)
        worst = max(worst, ratio)
    v["smooth_worst_step_ratio"] = worst
    v["smooth"] = worst <= cfg.smooth_factor
    rep.require(
        "smooth",
        v["smooth"],
        f"a step moved the rest position {worst:.1f}x the line's median step (limit {cfg.smooth_factor})",
        f"worst step {worst:.2f}x its line's median over {cfg.smooth_lines} lines (limit {cfg.smooth_factor})",
    )

    # slide: closed form vs pymunk-stepped
    worst_slide = 0.0
    for p in pols[:50]:
        o = env.execute(p)
        i = o.info
        vx, vy = i["release_vx"], i["release_vy"]
        a = slide_closed_form(i["release_x"], i["release_y"], vx, vy, env.decel)
        b = slide_simulated(i["release_x"], i["release_y"], vx, vy, env.decel, env.dt)
        worst_slide = max(worst_slide, math.dist(a, b))
    v["slide_max_difference_m"] = worst_slide
    rep.require(
        "slide",
        worst_slide <= cfg.slide_tolerance,
        f"simulated and closed-form slides differ by {worst_slide:.3g} m",
        f"simulated and closed-form slides agree within {worst_slide:.3g} m (tolerance {cfg.slide_tolerance})",
    )

    # teachers
    if world.teachers:
        spaces = {s.name: s for s in env.spaces}
        for t in world.teachers:
            sp = spaces[t.expert]
            worst_demo = max(rest_distance(sp, d.target, d.outcome) if d.kind == t.expert else 1.0 for d in t.demos)
            v[f"{t.name}_demonstrations"] = len(t.demos)
            v[f"{t.name}_max_target_error"] = worst_demo
            rep.require(
                f"{t.name}_within_tolerance",
                worst_demo <= world.config.oracle_tolerance,
                f"a demonstration misses its target by {worst_demo:.4f} of the diagonal",
                f"{len(t.demos)} demonstrations, worst {worst_demo:.4f} of the diagonal from its target",
            )
        t1, t2, t3 = world.teachers[:3]
        replay_err = 0.0
        for t in (t1, t2):
            sp = spaces[t.expert]
            for d in t.demos:
                replay_err = max(replay_err, normalised_distance(sp, d.outcome, env.execute(np.asarray(d.policy))))
        v["teacher12_replay_max_error"] = replay_err
        rep.require(
            "teacher12_replay",
            replay_err == 0.0,
            f"teachers 1-2 replay with error {replay_err:.3g} (must be exact)",
            "teachers 1-2's demonstrations replay exactly",
        )
        sp = spaces["place"]
        misses, places = [], 0
        for d in t3.demos:
            o = env.execute(np.asarray(d.policy))
            misses.append(rest_distance(sp, d.outcome, o.value))
            places += o.kind == "place"
        v["teacher3_replay_position_error"] = statistics.fmean(misses)
        v["teacher3_replay_place_share"] = places / len(t3.demos)
        rep.require(
            "teacher3_replay_place_share",
            v["teacher3_replay_place_share"] < cfg.teacher3_max_place_share,
            f"{v['teacher3_replay_place_share']:.3f} >= {cfg.teacher3_max_place_share}",
            f"{v['teacher3_replay_place_share']:.3f} of teacher 3's places place when replayed "
            f"(below {cfg.teacher3_max_place_share})",
        )
        rep.require(
            "teacher3_replay_position_error",
            v["teacher3_replay_position_error"] >= cfg.teacher3_min_position_error,
            f"{v['teacher3_replay_position_error']:.3f} < {cfg.teacher3_min_position_error}",
            f"replayed, they miss by {v['teacher3_replay_position_error']:.3f} of the diagonal on average "
            f"(at least {cfg.teacher3_min_position_error})",
        )
        prng = generator(cfg.seed, "check-perturb")
        kept = total = 0
        for d in t2.demos:
            for _ in range(5):
                q = np.clip(np.asarray(d.policy) + prng.normal(0.0, cfg.perturbation * 2.0, env.policy_dim), -1.0, 1.0)
                kept += env.execute(q).kind == "place"
                total += 1
        v["place_perturbed_place_share"] = kept / total
        rep.passed(
            "place_perturbed_place_share",
            f"{kept / total:.3f} of teacher 2's places, perturbed by {cfg.perturbation} of each range, still place "
            "(reported)",
        )
        same = sorted(d.target for d in t2.demos) == sorted(d.target for d in t3.demos)
        v["teachers23_same_targets"] = same
        rep.require(
            "teachers23_same_targets",
            same,
            "teachers 2 and 3 do not demonstrate the same outcomes",
            "teachers 2 and 3 demonstrate the same outcomes",
        )

    # benchmark
    for name, pts in world.benchmark.items():
        sp = spaces[name] if world.teachers else env.spaces[0]
        v[f"benchmark_{name}_points"] = len(pts)
        demo_t = [d.target for t in world.teachers if t.expert == name for d in t.demos]
        gap = min((rest_distance(sp, p, q) for p in pts for q in demo_t), default=math.inf)
        v[f"benchmark_{name}_min_demo_distance"] = gap
        want, min_gap = world.config.benchmark_size, world.config.benchmark_min_demo_distance
        rep.require(
            f"benchmark_{name}",
            len(pts) == want and gap >= min_gap,
            f"{len(pts)} points ({want} expected), nearest demonstration at {gap:.4f} (at least {min_gap})",
            f"{len(pts)} points, nearest demonstration at {gap:.4f} of the diagonal (at least {min_gap})",
        )

    # [4] speed: reported only
    sp_pols = pols[: cfg.speed_movements]
    t0 = time.perf_counter()
    for p in sp_pols:
        env.execute(p)
    v["movements_per_second"] = len(sp_pols) / (time.perf_counter() - t0)
    rep.passed("speed", f"{v['movements_per_second']:.0f} movements/s over {len(sp_pols)} random movements (reported)")
    v["platform"] = platform_fingerprint()
    return rep
