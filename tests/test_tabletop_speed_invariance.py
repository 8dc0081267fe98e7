"""The tabletop arm's outcomes are frozen bit for bit across speed work (issue 14, item 4).

The digests below were computed with the code *before* the wrapper was optimised (commit d5f2ce8):
every float of every outcome (type, value, every ``info`` entry, and with ``trace=True`` every array of
the trace) of a few hundred policies, as ``repr`` text, hashed with sha256. Any change of a last bit
changes a digest. If a physics change is intended, bump ``PHYSICS_VERSION`` and recompute them.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sgim_repro.env.tabletop import ArmBody, TabletopArm, TabletopConfig
from sgim_repro.seeding import generator

#: (case name) -> sha256 of the repr of its outcomes, computed before the optimisation.
FROZEN = {
    "learner": "bfbd48b0f3f4d518066cd1cd201d042f89d769ebdcc5e9116093f31c9e395cd2",
    "edges": "11c897759493e5aca3bd609e7e25b642a1bbc0f7e40ba39f8175520ff49863d6",
    "teacher3": "fe68a82583805ff11bf53133c630a6fa5883d4481d979c83ccc4efbc5974f690",
    "trace": "df040149eb1e595e9f17fdf1ef0f69489d3a1ce3982b84422ffd98b69bef7485",
    "simulated_slide": "1a19001baf9fe248dd4be96eacc219ad087c8d8545cd4f99a2e753091ab3abcc",
    "other_hz": "b73ca62b8877ca3e4fc2f0a4f1a679ee80f5f6abf425489ce48d33305e141424",
}


def edge_policies() -> np.ndarray:
    """Corners and release times on the step grid (alpha = 0), at the ends and in the dead zone."""
    g = generator(7, "edges")
    rows = [np.zeros(10), np.ones(10), -np.ones(10)]
    for br in (-1.0, -0.2, 0.0, 0.6, 1.0, -1.0 + 1.6 / 60, -1.0 + 1.6 * 59 / 60, 0.6 - 1e-12):
        for _ in range(4):
            p = g.uniform(-1.0, 1.0, 10)
            p[9] = br
            rows.append(p)
    for v in (0.2, -0.2, 0.2 + 1e-9, 0.0):  # velocity dead zone boundary
        p = g.uniform(-1.0, 1.0, 10)
        p[2] = p[5] = p[8] = v
        rows.append(p)
    return np.asarray(rows)


def cases() -> dict[str, tuple[TabletopArm, np.ndarray, bool]]:
    """(env, policies, trace) of each frozen case."""
    return {
        "learner": (TabletopArm(), generator(2024, "speed-invariance").uniform(-1.0, 1.0, (300, 10)), False),
        "edges": (TabletopArm(), edge_policies(), False),
        "teacher3": (
            TabletopArm(body=ArmBody(mirror=True, release_clock=1.5)),
            generator(2025, "speed-invariance").uniform(-1.0, 1.0, (100, 10)),
            False,
        ),
        "trace": (TabletopArm(), generator(2026, "speed-invariance").uniform(-1.0, 1.0, (40, 10)), True),
        "simulated_slide": (
            TabletopArm(TabletopConfig(slide="simulated")),
            generator(2027, "speed-invariance").uniform(-1.0, 1.0, (30, 10)),
            False,
        ),
        "other_hz": (
            TabletopArm(TabletopConfig(physics_hz=97, solver_iterations=7, trace_every=3)),
            generator(2028, "speed-invariance").uniform(-1.0, 1.0, (30, 10)),
            True,
        ),
    }


def outcome_repr(o) -> str:
    """Every bit of an outcome as text (repr of floats round-trips exactly)."""
    parts = [o.kind, repr(tuple(o.value)), repr(sorted(o.info.items()))]
    if o.trace is not None:
        for a in (o.trace.times, o.trace.joints, o.trace.ball, o.trace.ball_times):
            parts.append(f"{a.dtype}{a.shape}{a.tolist()!r}")
    return "|".join(parts)


def digests() -> dict[str, str]:
    """sha256 of every case's outcomes, in order."""
    out = {}
    for name, (env, policies, trace) in cases().items():
        h = hashlib.sha256()
        for p in policies:
            h.update(outcome_repr(env.execute(p, trace=trace)).encode())
            h.update(b"\n")
        out[name] = h.hexdigest()
    return out


@pytest.fixture(scope="module")
def computed() -> dict[str, str]:
    return digests()


@pytest.mark.parametrize("name", sorted(FROZEN))
def test_outcomes_are_bit_identical_to_the_frozen_ones(computed, name):
    assert computed[name] == FROZEN[name]


def test_a_fresh_process_gives_the_frozen_outcomes():
    here = str(Path(__file__).resolve().parent)
    code = f"import sys, json; sys.path.insert(0, {here!r}); import {Path(__file__).stem} as t; print(json.dumps(t.digests()))"
    out = subprocess.run([sys.executable, "-P", "-c", code], capture_output=True, check=True, timeout=300)
    assert json.loads(out.stdout) == FROZEN


def test_interleaved_arms_and_repeats_do_not_change_outcomes():
    """Two arms used in turn, and a policy repeated, give the outcomes of a fresh arm."""
    pols = generator(2029, "speed-invariance").uniform(-1.0, 1.0, (20, 10))
    fresh = [outcome_repr(TabletopArm().execute(p)) for p in pols]
    a, b = TabletopArm(), TabletopArm(body=ArmBody(mirror=True, release_clock=1.5))
    mixed = []
    for p in pols:
        b.execute(p, trace=True)
        mixed.append(outcome_repr(a.execute(p)))
        assert outcome_repr(a.execute(p)) == mixed[-1]
    assert mixed == fresh


def bits(values) -> list[str]:
    """Exact bits of floats (``==`` would take -0.0 for 0.0)."""
    return [float(x).hex() for x in values]


def reference_targets(env: TabletopArm, mid: float, final: float, vel: float, n: int) -> list[float]:
    """The spline targets as computed before the optimisation (whole-array numpy form, kept verbatim)."""
    T = env.config.duration
    h = T / 2.0
    v1 = (3.0 * final / h - vel) / 4.0
    t = np.arange(n, dtype=np.float64) * env.dt
    first = t < h
    u = np.where(first, t / h, (t - h) / h)
    y0 = np.where(first, 0.0, mid)
    y1 = np.where(first, mid, final)
    s0 = np.where(first, 0.0, v1)
    s1 = np.where(first, v1, vel)
    u2 = u * u
    u3 = u2 * u
    q = (2 * u3 - 3 * u2 + 1) * y0 + (u3 - 2 * u2 + u) * h * s0 + (-2 * u3 + 3 * u2) * y1 + (u3 - u2) * h * s1
    k_end = round(T / env.dt)
    after = np.arange(n) > k_end
    ext = final + vel * (t - T)
    return np.where(after, np.where(np.arange(n) == k_end + 1, ext, final), np.where(t >= T, ext, q)).tolist()


@pytest.mark.parametrize(
    "config",
    [
        TabletopConfig(),
        TabletopConfig(physics_hz=97),
        TabletopConfig(physics_hz=10, duration=0.73),
        TabletopConfig(physics_hz=333, duration=1.37),
    ],
    ids=["default", "97hz", "10hz", "333hz"],
)
def test_spline_targets_equal_the_whole_array_form_bit_for_bit(config):
    g = generator(2030, "speed-invariance")
    env = TabletopArm(config)
    n_max = int(1.5 * config.duration * config.physics_hz) + 4
    for _ in range(60):
        mid, final, vel = (float(x) for x in g.uniform(-3.0, 3.0, 3))
        mid = -0.0 if g.random() < 0.1 else mid  # signed zeros on the path too
        vel = 0.0 if g.random() < 0.3 else vel
        n = int(g.integers(1, n_max))
        ref = reference_targets(env, mid, final, vel, n)
        assert bits(env._targets(mid, final, vel, n)) == bits(ref)
        lo = int(g.integers(0, n))
        got = env._target_lists((mid, final), (final, mid), (vel, -vel), lo, n)
        assert bits(got[0]) == bits(ref[lo:])
        assert bits(got[1]) == bits(reference_targets(env, final, mid, -vel, n)[lo:])


@pytest.mark.parametrize(
    ("values", "needle"),
    [
        ([0.0] * 9 + [float("nan")], "non-finite values at index \\[9\\]"),
        ([float("inf")] + [0.0] * 9, "non-finite"),
        ([float("inf"), float("-inf")] + [0.0] * 8, "non-finite"),
        ([0.0] * 3 + [1.5] + [0.0] * 6, "index \\[3\\] holds \\[1.5\\]"),
        ([-1.0000001] + [0.0] * 9, "index \\[0\\]"),
    ],
)
def test_float64_arrays_take_the_fast_check_and_still_raise_the_same_errors(values, needle):
    from sgim_repro.env.base import PolicyError

    with pytest.raises(PolicyError, match=needle):
        TabletopArm().execute(np.array(values, dtype=np.float64))


def test_the_fast_check_reads_the_same_policy_as_check_policy():
    """Signed zeros, the bounds themselves, and other array types give the outcomes of the same list."""
    env = TabletopArm()
    p = [-0.0, 1.0, -1.0, 0.0, 0.5, -0.5, 0.2, -0.2, 1.0, -1.0]
    want = outcome_repr(env.execute(p))
    for arr in (np.array(p), np.repeat(np.array(p), 2)[::2], np.array([p])[0], tuple(p)):
        assert outcome_repr(env.execute(arr)) == want
    assert outcome_repr(env.execute(np.array(p, dtype=np.float32))) == outcome_repr(env.execute(np.float32(p).tolist()))


def test_copies_and_pickles_rebuild_their_own_space():
    import copy
    import pickle

    env = TabletopArm()
    p = generator(2031, "speed-invariance").uniform(-1.0, 1.0, 10)
    want = outcome_repr(env.execute(p))
    for other in (copy.copy(env), copy.deepcopy(env), pickle.loads(pickle.dumps(env))):
        assert other._space is None and other._constraints == []
        assert outcome_repr(other.execute(p)) == want
        other.close()
    assert outcome_repr(env.execute(p)) == want
    env.close()
    env.close()  # twice is fine
    assert outcome_repr(env.execute(p)) == want  # and it rebuilds after a close


def test_arms_dropped_without_close_free_their_constraints_safely():
    import gc

    p = np.zeros(10)
    want = outcome_repr(TabletopArm().execute(p))
    for _ in range(50):
        env = TabletopArm()
        env.execute(p)
        del env
    gc.collect()
    assert outcome_repr(TabletopArm().execute(p)) == want
