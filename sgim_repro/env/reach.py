"""The n-joint planar reaching arm of the goal-babbling literature (explauto's ``simple_arm``, "mid_dimensional").

Analytic (no physics): joint angles ``q = b * limit``; link ``i`` is link ``i - 1`` divided by
``link_ratio`` (3/2; explauto's 7-joint arm uses 3), normalised to a total length of 1; the outcome is the hand position, with Gaussian
noise of standard deviation ``noise`` drawn from the run's own generator. One outcome type, ``hand``;
no teachers. Its benchmark is ``n`` points spread evenly over the area the arm reaches (as explauto's
test cases for ``simple_arm`` are): a farthest-point selection among the noise-free hand positions of
``100 * n`` uniform random motor commands drawn from the world seed (see :meth:`ReachingArm.benchmark`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..config import Config, option, positive
from .base import Outcome, OutcomeSpace, Trace, check_policy


@dataclass(frozen=True)
class ReachConfig(Config):
    """The reaching arm (explauto 1.4's ``simple_arm`` "mid_dimensional" values: its links shrink by 3/2, as here)."""

    n_joints: int = option(7, "Number of joints.", "lineage", check=lambda v: 1 <= v <= 100, expect="1..100")
    joint_limit_deg: float = option(
        60.0, "Joint range, +- (deg).", "lineage", check=lambda v: 0 < v <= 180, expect="in (0, 180]"
    )
    link_ratio: float = option(
        1.5, "Each link is the previous one divided by this.", "lineage", check=positive, expect="> 0"
    )
    noise: float = option(
        0.02,
        "Standard deviation of the Gaussian outcome noise (length units).",
        "lineage",
        check=lambda v: v >= 0,
        expect=">= 0",
    )
    x_bounds: tuple[float, float] = option(
        (-0.5, 1.0), "Hand x bounds of the outcome space.", "lineage", check=lambda v: v[0] < v[1], expect="low < high"
    )
    y_bounds: tuple[float, float] = option(
        (-1.0, 1.0), "Hand y bounds of the outcome space.", "lineage", check=lambda v: v[0] < v[1], expect="low < high"
    )


class ReachingArm:
    """The analytic reaching arm (implements :class:`~sgim_repro.env.base.Environment`)."""

    name = "reach"

    def __init__(self, config: ReachConfig | None = None) -> None:
        self.config = cfg = config or ReachConfig()
        self.policy_dim = cfg.n_joints
        self.deterministic = cfg.noise == 0.0
        raw = [1.0 / cfg.link_ratio**i for i in range(cfg.n_joints)]
        total = sum(raw)
        self.lengths = [r / total for r in raw]
        self.limit = math.radians(cfg.joint_limit_deg)
        self.space = OutcomeSpace(
            "hand", ("x", "y"), (cfg.x_bounds[0], cfg.y_bounds[0]), (cfg.x_bounds[1], cfg.y_bounds[1])
        )
        self.spaces = (self.space,)

    def joints(self, policy: tuple[float, ...]) -> list[tuple[float, float]]:
        """Positions of the base, every joint and the hand (scalar math: bit-stable)."""
        pts = [(0.0, 0.0)]
        a = x = y = 0.0
        for b, length in zip(policy, self.lengths, strict=True):
            a += b * self.limit
            x += length * math.cos(a)
            y += length * math.sin(a)
            pts.append((x, y))
        return pts

    def execute(self, policy: np.ndarray, rng: np.random.Generator | None = None, *, trace: bool = False) -> Outcome:
        """Hand position for ``policy`` (shape (n_joints,), in [-1, 1]), plus noise from ``rng``.

        Raises:
            ValueError: noise is configured but no generator was given.
        """
        p = check_policy(policy, self.policy_dim)
        pts = self.joints(p)
        x, y = pts[-1]
        if self.config.noise > 0.0:
            if rng is None:
                raise ValueError("the reaching arm is noisy (ReachConfig.noise > 0): pass the run's generator as rng")
            nx, ny = rng.normal(0.0, self.config.noise, size=2)
            x, y = x + float(nx), y + float(ny)
        tr = None
        if trace:
            j = np.asarray([pts], dtype=np.float64)
            tr = Trace(np.zeros(1), j, np.asarray([(x, y)]), np.zeros(1))
        return Outcome("hand", (x, y), {}, tr)

    def benchmark(self, rng: np.random.Generator, n: int = 100) -> list[tuple[float, float]]:
        """``n`` hand positions spread evenly over the reachable part of the outcome bounds, from ``rng`` (world seed).

        Construction (deterministic from ``rng``'s state; scalar ``math`` kinematics, then numpy comparisons
        of squared distances on those fixed values, no other randomness):

        1. the *cloud*: the noise-free hand positions of ``100 * n`` uniform random motor commands drawn from
           ``rng``, kept if inside the outcome bounds (reachable by construction: each is a reached position);
        2. a greedy farthest-point selection in the cloud: the first point is the cloud point nearest the
           cloud's mean, each next one the cloud point farthest from all points chosen so far (the lowest
           cloud index among equal distances).

        The points are returned in selection order (any prefix is itself spread out). If ``r`` is the
        distance at which the last point was chosen, then every cloud point lies within ``r`` of a benchmark
        point and any two benchmark points are at least ``r`` apart: for the default arm and ``n = 100``,
        ``r`` is about 0.10 (hand units; the arm's total length is 1).

        Raises:
            ValueError: fewer than ``n`` cloud points lie inside the outcome bounds.
        """
        # explauto (environment.Environment.uniform_sensor, used by simple_arm's `testcases`) draws 100 * n
        # uniform random motor commands, takes their noise-free hand positions, lays an
        # int((1.3 n) ** (1 / 2))-square lattice over those positions' bounding box and keeps the last position
        # falling in each occupied cell: "around n" points (95 for this arm and seed, 58 for explauto's
        # mid_dimensional arm with length_ratio 3). We follow the same cloud of 100 * n noise-free random hand
        # positions, but keep only those inside the outcome bounds and select exactly n of them by farthest
        # points instead of one per lattice cell, so the count is fixed and the spacing is guaranteed.
        commands = rng.uniform(-1.0, 1.0, size=(100 * n, self.policy_dim))
        hands = (self.joints(tuple(float(v) for v in c))[-1] for c in commands)
        cloud = [h for h in hands if self.space.contains(h)]
        if len(cloud) < n:
            raise ValueError(f"only {len(cloud)} of {100 * n} random hand positions lie inside the outcome bounds")
        xs = np.asarray([p[0] for p in cloud])
        ys = np.asarray([p[1] for p in cloud])
        mx, my = math.fsum(xs.tolist()) / len(cloud), math.fsum(ys.tolist()) / len(cloud)
        first = int(np.argmin((xs - mx) * (xs - mx) + (ys - my) * (ys - my)))
        chosen = [first]
        d2 = (xs - xs[first]) * (xs - xs[first]) + (ys - ys[first]) * (ys - ys[first])
        for _ in range(n - 1):
            j = int(np.argmax(d2))  # argmax returns the lowest index among ties
            chosen.append(j)
            d2 = np.minimum(d2, (xs - xs[j]) * (xs - xs[j]) + (ys - ys[j]) * (ys - ys[j]))
        return [cloud[i] for i in chosen]
