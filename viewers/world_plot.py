"""A picture of the tabletop world, as a person wants to see it before trusting a result.

Left: the whole table at throwing scale (reachable throw region, teacher 1's demonstrated outcomes, the
throw benchmark, sample movements with the ball's path). Right: the placing region close up (teachers 2
and 3, the place benchmark, two placing demonstrations and teacher 3's demonstration replayed by the
learner, which misses: the correspondence problem). Output is byte-stable (fixed metadata and SVG ids).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from sgim_repro.env.tabletop import TabletopArm
from sgim_repro.env.world import World
from sgim_repro.seeding import generator

COLOURS = {"teacher-1": "#d62728", "teacher-2": "#1f77b4", "teacher-3": "#2ca02c", "benchmark": "#000000"}


def _sector(ax, space, **kw) -> None:
    a0, r0 = space.low
    a1, r1 = space.high
    th = np.linspace(a0, a1, 200)
    xs = np.concatenate([r1 * np.cos(th), r0 * np.cos(th[::-1]), [r1 * math.cos(a0)]])
    ys = np.concatenate([r1 * np.sin(th), r0 * np.sin(th[::-1]), [r1 * math.sin(a0)]])
    ax.fill(xs, ys, **kw)


def _xy(values) -> np.ndarray:
    v = np.asarray(values, dtype=np.float64).reshape(-1, 2)
    return np.column_stack([v[:, 1] * np.cos(v[:, 0]), v[:, 1] * np.sin(v[:, 0])])


def _movement(ax, env: TabletopArm, policy, colour: str, label: str | None = None) -> None:
    o = env.execute(np.asarray(policy, dtype=np.float64), trace=True)
    tr = o.trace
    for k in range(0, len(tr.joints), max(1, len(tr.joints) // 6)):
        ax.plot(tr.joints[k, :, 0], tr.joints[k, :, 1], "-", color=colour, alpha=0.25, lw=1)
    ax.plot(tr.joints[-1, :, 0], tr.joints[-1, :, 1], "-o", color=colour, ms=2, lw=1.5, alpha=0.8)
    ax.plot(tr.ball[:, 0], tr.ball[:, 1], ":", color=colour, lw=1.2, label=label)
    ax.plot([o.info["rest_x"]], [o.info["rest_y"]], "*", color=colour, ms=9)


def world_figure(world: World, *, samples: int = 6, seed: int = 0):
    """The figure (matplotlib ``Figure``) of ``world`` with ``samples`` random movements from ``seed``."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    env = world.env
    fig = Figure(figsize=(13, 8.2), layout="constrained")
    ax_throw, ax_place = fig.subplots(1, 2)
    rest = np.asarray([[0.0, 0.0], *[(x, 0.0) for x in env.joint_x[1:]]])
    rng = generator(seed, "env-show")
    teachers = {t.name: t for t in world.teachers}

    _sector(ax_throw, env.throw_space, color="#ffdd99", alpha=0.5, label="throw subspace")
    _sector(ax_throw, env.place_space, color="#99ccff", alpha=0.6, label="place subspace")
    t1 = teachers.get("teacher-1")
    if t1 is not None:
        p = _xy([d.outcome for d in t1.demos])
        ax_throw.plot(p[:, 0], p[:, 1], "o", color=COLOURS["teacher-1"], ms=4, label="teacher 1 demonstrations")
    b = _xy(world.benchmark["throw"])
    ax_throw.plot(b[:, 0], b[:, 1], "x", color=COLOURS["benchmark"], ms=4, label="throw benchmark")
    cmap = matplotlib.colormaps["viridis"]
    for i in range(samples):
        _movement(
            ax_throw,
            env,
            rng.uniform(-1, 1, env.policy_dim),
            cmap(i / max(1, samples - 1)),
            "random movement" if i == 0 else None,
        )
    if t1 is not None:
        for j, d in enumerate(t1.demos[5 :: max(1, len(t1.demos) // 3)][:3]):
            _movement(ax_throw, env, d.policy, COLOURS["teacher-1"], "teacher 1 demonstration" if j == 0 else None)
    ax_throw.plot(rest[:, 0], rest[:, 1], "k-o", lw=3, ms=4, label="arm at rest")
    ax_throw.set_title("Throwing: whole table (m)")

    _sector(ax_place, env.place_space, color="#99ccff", alpha=0.6, label="place subspace")
    for name, marker in (("teacher-2", "o"), ("teacher-3", "s")):
        t = teachers.get(name)
        if t is not None:
            p = _xy([d.outcome for d in t.demos])
            ax_place.plot(
                p[:, 0],
                p[:, 1],
                marker,
                color=COLOURS[name],
                ms=6 if marker == "s" else 3.5,
                mfc="none" if marker == "s" else None,
                label=f"{name.replace('-', ' ')} demonstrations",
            )
    b = _xy(world.benchmark["place"])
    ax_place.plot(b[:, 0], b[:, 1], "x", color=COLOURS["benchmark"], ms=4, label="place benchmark")
    if "teacher-2" in teachers:
        demos = teachers["teacher-2"].demos
        for j, d in enumerate((demos[len(demos) // 4], demos[3 * len(demos) // 4])):
            _movement(ax_place, env, d.policy, COLOURS["teacher-2"], "teacher 2 demonstration" if j == 0 else None)
    if "teacher-3" in teachers:
        d = teachers["teacher-3"].demos[len(teachers["teacher-3"].demos) // 2]
        _movement(ax_place, env, d.policy, "#ff7f0e", "teacher 3's policy replayed by the learner")
        p = _xy([d.outcome])
        ax_place.plot(p[:, 0], p[:, 1], "s", color="#ff7f0e", ms=9, mfc="none")
    ax_place.plot(rest[:, 0], rest[:, 1], "k-o", lw=3, ms=4, label="arm at rest")
    ax_place.set_xlim(-1.3, 1.3)
    ax_place.set_ylim(-1.3, 1.3)
    ax_place.set_title("Placing: close up (m)")
    for ax in (ax_throw, ax_place):
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.06), ncol=4, fontsize=7, frameon=False)
    fig.suptitle(f"sgim-repro tabletop world (world data {world.data_hash})", fontsize=10)
    return fig


def save_world_figure(world: World, out: Path, *, samples: int = 6, seed: int = 0) -> list[Path]:
    """Write ``world.png`` and ``world.svg`` under ``out`` (byte-stable); return their paths."""
    from sgim_repro.plotting import save

    return save(world_figure(world, samples=samples, seed=seed), out, "world")
