"""SAGG-RIAC and random exploration on the reaching arm: error after 5,000 and 20,000 movements, in raw
hand units (as explauto measures it) and normalised (as the learner reports it), and speed.

    python benchmarks/bench_reach.py [--seeds 3] [--quick]

The benchmark is the world's 100 points spread evenly over the reachable area (``ReachingArm.benchmark``).
Raw error: the mean Euclidean distance between a benchmark point and the hand position reached by the
command the learner infers for it (its nearest-neighbour inverse model), that command executed with the
arm's noise, as explauto's ``Evaluation`` does. The run's events are replayed: its memory is rebuilt from
the ``Movement`` events, and every evaluation of the run is redone with the run's own evaluation noise
generator, so the raw and the normalised error come from the same executed commands (the normalised one
is checked against the run's ``Evaluation`` event).

Variants: noise 0.02 (default) and 0; ``learner.episode_movements`` 10 (default: one goal per 10-movement
episode) and 1 (one movement per goal, as explauto). The arm (``ReachConfig`` defaults) is explauto 1.4's
``mid_dimensional`` arm: 7 joints, links shrinking by 3/2.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time

import numpy as np

from sgim_repro.env.base import Outcome, normalised_distance
from sgim_repro.env.reach import ReachConfig
from sgim_repro.events import Evaluation, Movement
from sgim_repro.experiment import RunConfig, load_world, run
from sgim_repro.learner.memory import Memory
from sgim_repro.seeding import generator

MOVEMENTS, EVAL_EVERY, AT = 20_000, 5_000, (5_000, 20_000)


class _Record:
    """Keeps the movements and evaluations of a run (cheap: the run is timed with it)."""

    def __init__(self) -> None:
        self.movements: list[Movement] = []
        self.evals: list[Evaluation] = []

    def emit(self, event) -> None:
        if isinstance(event, Movement):
            self.movements.append(event)
        elif isinstance(event, Evaluation):
            self.evals.append(event)

    def close(self) -> None:
        pass


def replay(world, seed: int, rec: _Record) -> dict[int, tuple[float, float]]:
    """(raw, normalised) error at each evaluation of the run, redone from its movements as ``_Run.evaluate``."""
    env = world.env
    (space,) = env.spaces
    pts = np.asarray(world.benchmark[space.name], dtype=np.float64)
    memory = Memory(env.spaces, env.policy_dim)
    rng = generator(seed, "evaluation")  # the run's evaluation stream: same draws, same order
    out, done = {}, 0
    for ev in rec.evals:
        for m in rec.movements[done : ev.movements_after]:
            memory.add(np.asarray(m.policy), Outcome(m.kind, m.value))
        done = ev.movements_after
        _, ids = memory.inverse_errors(space, pts)
        if (ids < 0).any():  # nothing stored yet (movement 0): the run executes nothing either
            continue
        reached = [env.execute(memory.policy(int(i)), rng) for i in ids]
        raw = math.fsum(math.dist(tuple(p), o.value) for p, o in zip(pts, reached, strict=True)) / len(pts)
        norm = float(np.mean([normalised_distance(space, tuple(p), o) for p, o in zip(pts, reached, strict=True)]))
        if not math.isclose(norm, ev.mean_error, rel_tol=1e-9, abs_tol=1e-12):
            raise RuntimeError(f"replay diverged at movement {ev.movements_after}: {norm} != {ev.mean_error}")
        out[ev.movements_after] = (raw, norm)
    return out


def measure(algorithm: str, reach: ReachConfig, episode_movements: int, seeds: int) -> dict:
    cfg = RunConfig(algorithm=algorithm, env="reach", movements=MOVEMENTS, eval_every=EVAL_EVERY, reach=reach)
    cfg = dataclasses.replace(cfg, learner=dataclasses.replace(cfg.learner, episode_movements=episode_movements))
    world = load_world(cfg)
    raw = {a: [] for a in AT}
    norm = {a: [] for a in AT}
    speed = []
    for seed in range(seeds):
        rec = _Record()
        t0 = time.perf_counter()
        run(cfg, seed, rec, world=world)
        speed.append(MOVEMENTS / (time.perf_counter() - t0))
        errors = replay(world, seed, rec)
        for a in AT:
            raw[a].append(errors[a][0])
            norm[a].append(errors[a][1])
    return {"raw": raw, "norm": norm, "speed": float(np.mean(speed))}


def _f(v: list[float]) -> str:
    return f"{np.mean(v):.4f}±{np.std(v, ddof=1) if len(v) > 1 else 0.0:.4f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="only the defaults (our arm, 10-movement episodes)")
    args = ap.parse_args()
    arms = {"ours (ratio 1.5)": 1.5}
    episodes = (10,) if args.quick else (10, 1)
    print(f"{args.seeds} seeds, mean ± sd; raw: hand units (arm length 1); norm: fraction of the diagonal")
    head = (
        f"{'arm':19s} {'noise':>5s} {'N_ep':>4s} {'algorithm':10s} {'raw @5k':>15s} {'raw @20k':>15s} "
        f"{'norm @5k':>15s} {'norm @20k':>15s} {'mov/s':>7s}"
    )
    print(head)
    print("-" * len(head))
    for arm, ratio in arms.items():
        for noise in (0.02, 0.0):
            reach = ReachConfig(noise=noise, link_ratio=ratio)
            for n_ep in episodes:
                for algorithm in ("sagg-riac", "random"):
                    r = measure(algorithm, reach, n_ep, args.seeds)
                    print(
                        f"{arm:19s} {noise:5.2f} {n_ep:4d} {algorithm:10s} "
                        + " ".join(f"{_f(r[k][a]):>15s}" for k in ("raw", "norm") for a in AT)
                        + f" {r['speed']:7.0f}",
                        flush=True,
                    )


if __name__ == "__main__":
    main()
