"""Speed of the Gymnasium adapter: movements per second, beside the bare gym env stepping as many steps.

    python benchmarks/bench_gym.py [--movements 500] [--repeat 3] [--env mountain_car pendulum]

For each example env (``sgim_repro.env.gym_adapter.mountain_car`` / ``pendulum``, stochastic: each
movement resets with a seed drawn from a generator), a fixed set of uniform random policies is executed
through the adapter. The baseline, measured in the same process on the same gym env object (with the
wrappers ``gymnasium.make`` adds), resets it with the same seeds and steps it with a constant action for
exactly the number of steps each adapter movement took (an episode that terminates early stops the
movement). A second baseline replays the adapter's own actions (decoded before the clock starts), since
some envs step at a speed that depends on the state (Pendulum-v1 is slower under zero torque). The
ratios adapter / bare are the adapter's speed as a share of the bare loop's: what is lost to policy
checks, knot interpolation and the outcome read. Each figure is the median of ``--repeat`` timings (the machines are shared and noisy).
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

import gymnasium
import numpy as np

from sgim_repro.env import gym_adapter


def adapter_loop(env: gym_adapter.GymEnvironment, policies: np.ndarray, seed: int) -> tuple[float, list[int]]:
    """Seconds for the movements of ``policies`` (reset seeds from ``default_rng(seed)``) and the steps each took."""
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    steps = [env.execute(p, rng).info["steps"] for p in policies]
    return time.perf_counter() - t0, steps


def bare_loop(env: gym_adapter.GymEnvironment, steps: list[int], seed: int) -> float:
    """Seconds for the bare gym env: the same resets, then ``steps[i]`` steps of a constant action."""
    gym_env = env.gym_env
    action = np.zeros(env.action_shape, dtype=env.action_dtype)
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    for n in steps:
        gym_env.reset(seed=int(rng.integers(2**32)))
        for _ in range(n):
            gym_env.step(action)
    return time.perf_counter() - t0


def replay_loop(env: gym_adapter.GymEnvironment, policies: np.ndarray, steps: list[int], seed: int) -> float:
    """Seconds for the bare gym env: the same resets, then the adapter's own actions (decoded before timing)."""
    gym_env = env.gym_env
    actions = [env.actions(p)[:n] for p, n in zip(policies, steps, strict=True)]
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    for seq in actions:
        gym_env.reset(seed=int(rng.integers(2**32)))
        for a in seq:
            gym_env.step(a)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--movements", type=int, default=500, help="random policies per timing")
    ap.add_argument("--repeat", type=int, default=3, help="timings per figure (the median is printed)")
    ap.add_argument("--env", nargs="+", default=["mountain_car", "pendulum"], help="example factories")
    args = ap.parse_args()
    print(
        f"gymnasium {gymnasium.__version__}, numpy {np.__version__}, Python {platform.python_version()}, "
        f"{platform.machine()}; {args.movements} movements, median of {args.repeat}"
    )
    print(
        f"{'env':<14} {'steps/mov':>9} {'adapter mov/s':>14} {'bare const mov/s':>17} {'ratio':>6} "
        f"{'bare replay mov/s':>18} {'ratio':>6}"
    )
    for name in args.env:
        env = getattr(gym_adapter, name)()
        policies = np.random.default_rng(0).uniform(-1.0, 1.0, size=(args.movements, env.policy_dim))
        adapter_loop(env, policies[:20], 1)  # warm up (first reset, imports, caches)
        ours, bare, replay = [], [], []
        for r in range(args.repeat):  # interleaved, so a busy moment of the machine hits all three alike
            t, steps = adapter_loop(env, policies, r)
            ours.append(t)
            bare.append(bare_loop(env, steps, r))
            replay.append(replay_loop(env, policies, steps, r))
        a, b, c = (statistics.median(x) for x in (ours, bare, replay))
        n, mean_steps = args.movements, sum(steps) / len(steps)
        print(
            f"{env.name:<14} {mean_steps:>9.1f} {n / a:>14.0f} {n / b:>17.0f} {b / a:>6.2f} {n / c:>18.0f} {c / a:>6.2f}"
        )
        env.close()


if __name__ == "__main__":
    main()
