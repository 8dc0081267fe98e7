import math

import numpy as np
import pymunk
import pytest

from sgim_repro.env.base import PolicyError, normalised_distance
from sgim_repro.env.tabletop import ArmBody, TabletopArm, TabletopConfig, slide_closed_form, slide_simulated
from sgim_repro.env.tabletop_check import outcome_digest, subprocess_digest
from sgim_repro.seeding import generator


@pytest.fixture(scope="module")
def env():
    return TabletopArm()


def random_policies(n, name="t"):
    return generator(99, name).uniform(-1.0, 1.0, size=(n, 10))


@pytest.mark.parametrize(
    ("policy", "needle"),
    [
        (np.zeros(9), r"shape \(10,\)"),
        (np.zeros((2, 10)), r"shape \(10,\)"),
        ([0.0] * 9 + [float("nan")], "non-finite values at index \\[9\\]"),
        ([float("inf")] + [0.0] * 9, "non-finite"),
        ([0.0] * 3 + [1.5] + [0.0] * 6, "index \\[3\\] holds \\[1.5\\]"),
        (["a"] * 10, "could not read it as numbers"),
    ],
)
def test_bad_policies_raise_a_clear_error(env, policy, needle):
    with pytest.raises(PolicyError, match=needle):
        env.execute(policy)


def test_decode_hand_computed(env):
    p = (0.5, -1.0, 0.1, 0.0, 0.5, 0.6, 0.0, 0.0, -1.0, 0.2)
    mids, finals, vels, release = env.decode(p)
    assert mids[0] == pytest.approx(math.radians(45))
    assert finals[0] == pytest.approx(-math.pi / 2)
    assert finals[1] == pytest.approx(1.0)  # elbow +-2 rad
    assert vels == pytest.approx([0.0, 2.0, -4.0])  # dead zone, 4 * (0.6 - 0.2) / 0.8, full negative
    assert release == pytest.approx(0.5 + 0.5 * 1.2 / 1.6)
    assert env.decode((0.0,) * 9 + (0.6,))[3] == 1.0
    assert env.decode((0.0,) * 9 + (-1.0,))[3] == 0.5


def test_mirror_body_and_slow_clock(env):
    t3 = TabletopArm(body=ArmBody(mirror=True, release_clock=1.5))
    p = (0.5, 0.4, 0.9, 0.0, 0.5, 0.6, 0.0, 0.0, -1.0, 0.6)
    m, f, v, r = env.decode(p)
    m3, f3, v3, r3 = t3.decode(p)
    assert m3 == [-x for x in m] and f3 == [-x for x in f] and v3 == [-x for x in v]
    assert r3 == pytest.approx(1.5 * r)


def test_spline_passes_through_its_knots(env):
    n = 122
    q = env._targets(0.7, -0.4, 1.5, n)
    assert q[0] == 0.0
    assert q[60] == pytest.approx(0.7, abs=1e-12)
    assert q[120] == pytest.approx(-0.4, abs=1e-12)
    # final velocity at T, continued over [T, T + dt]; then the hold
    fine = TabletopArm(TabletopConfig(physics_hz=10000))._targets(0.7, -0.4, 1.5, 10002)
    assert (fine[10000] - fine[9999]) * 10000 == pytest.approx(1.5, abs=5e-3)  # backward difference: error h q'' / 2
    assert (q[121] - q[120]) * 120 == pytest.approx(1.5, abs=1e-9)
    assert env._targets(0.7, -0.4, 1.5, 125)[123:] == [-0.4, -0.4]
    # zero start velocity
    assert abs(q[1] - q[0]) < 1e-3


def test_closed_form_slide_hand_computed():
    decel = 0.3 * 9.81
    rx, ry = slide_closed_form(1.0, 2.0, 3.0, 4.0, decel)
    d = 25.0 / (2 * decel)
    assert (rx, ry) == pytest.approx((1.0 + 0.6 * d, 2.0 + 0.8 * d))
    assert slide_closed_form(1.0, 2.0, 0.0, 0.0, decel) == (1.0, 2.0)


def test_simulated_slide_matches_closed_form():
    decel = 0.3 * 9.81
    for v in [(3.0, 4.0), (-0.05, 0.01), (7.3, -2.2), (0.0, 0.0)]:
        a = slide_closed_form(0.4, -0.1, *v, decel)
        b = slide_simulated(0.4, -0.1, *v, decel, 1 / 120)
        assert math.dist(a, b) < 1e-9


def test_simulated_slide_mode_gives_the_same_outcomes(env):
    sim = TabletopArm(TabletopConfig(slide="simulated"))
    for p in random_policies(10, "slide"):
        a, b = env.execute(p), sim.execute(p)
        assert a.kind == b.kind
        assert math.dist(a.value, b.value) < 1e-9


def test_a_still_final_posture_places_the_ball_at_the_hand(env):
    p = np.zeros(10)
    p[1], p[4], p[9] = 0.5, 0.5, 1.0  # final shoulder 45 deg, elbow 1 rad, no final velocity, release at T
    o = env.execute(p)
    q1 = math.radians(45)
    q2 = q1 + 1.0
    hand = (0.5 * math.cos(q1) + 0.6 * math.cos(q2), 0.5 * math.sin(q1) + 0.6 * math.sin(q2))
    assert o.kind == "place"
    assert math.dist((o.info["rest_x"], o.info["rest_y"]), hand) < 0.01
    assert o.value == pytest.approx(
        (math.atan2(o.info["rest_y"], o.info["rest_x"]), math.hypot(o.info["rest_x"], o.info["rest_y"]))
    )


def test_outcome_type_follows_release_speed(env):
    for p in random_policies(200, "kinds"):
        o = env.execute(p)
        assert (o.kind == "place") == (o.info["release_speed"] < env.config.v_place)


def test_random_policies_mostly_throw_and_sometimes_place(env):
    kinds = [env.execute(p).kind for p in random_policies(2000, "shares")]
    assert kinds.count("throw") / 2000 >= 0.80
    assert 0.005 <= kinds.count("place") / 2000 <= 0.05


def test_same_policy_same_bits_in_any_order(env):
    pols = random_policies(40, "order")
    forward = [env.execute(p) for p in pols]
    perm = generator(1, "perm").permutation(len(pols))
    shuffled = {int(i): env.execute(pols[i]) for i in perm}
    fresh = TabletopArm()
    for i, o in enumerate(forward):
        assert o.value == shuffled[i].value and o.kind == shuffled[i].kind
        assert o.info == fresh.execute(pols[i]).info


def test_same_bits_across_processes(env):
    pols = random_policies(20, "proc")
    assert subprocess_digest(pols) == outcome_digest(env, pols)


def test_outcomes_vary_smoothly_along_random_lines(env):
    rng = generator(12345, "check-lines")
    for _ in range(20):
        a, b = rng.uniform(-1.0, 1.0, size=(2, 10))
        rest = []
        for s in range(201):
            o = env.execute(a + (b - a) * (s / 200))
            rest.append((o.info["rest_x"], o.info["rest_y"]))
        steps = [math.dist(rest[i], rest[i + 1]) for i in range(200)]
        assert max(steps) <= 10 * float(np.median(steps))


def test_trace_only_when_asked(env):
    p = random_policies(1, "trace")[0]
    assert env.execute(p).trace is None
    o = env.execute(p, trace=True)
    tr = o.trace
    assert tr.joints.shape[1:] == (4, 2)
    assert tr.joints.shape[0] == len(tr.times)
    assert tr.ball.shape[1] == 2 and len(tr.ball) == len(tr.ball_times)
    assert tr.ball[-1] == pytest.approx((o.info["rest_x"], o.info["rest_y"]))
    assert np.allclose(tr.joints[0], [[0, 0], [0.5, 0], [0.85, 0], [1.1, 0]])
    assert o.value == env.execute(p).value  # tracing does not change the outcome


def test_type_aware_distance(env):
    o = env.execute(random_policies(1, "d")[0])
    other = env.place_space if o.kind == "throw" else env.throw_space
    same = env.throw_space if o.kind == "throw" else env.place_space
    assert normalised_distance(other, o.value, o) == 1.0
    assert normalised_distance(same, o.value, o) == 0.0 or not same.contains(o.value)


def place_and_random_policies():
    from sgim_repro.env.world import tabletop_world

    places = [np.asarray(d.policy) for d in tabletop_world().teacher(2).demos[:5]]
    return [*places, *random_policies(15, "reader")]


def test_direct_state_reads_agree_with_the_api(env):
    """The memoryview reader reads what pymunk's getters read (skipped where it is not found: a pymunk build
    with another cpBody layout, on which the arm falls back to the C getters)."""
    from pymunk._chipmunk import lib

    p = place_and_random_policies()[0]
    env.execute(p)
    reader = env._state_reader
    if reader is None:  # correct, only slower (the fallback is tested below); the speed is bench_env's to show
        pytest.skip(f"pymunk {pymunk.version}: the cpBody layout was not recognised, the servo uses the C getters")
    views, ia, iw = reader
    for pol in (p, random_policies(1, "reader-steps")[0]):
        env.execute(pol)  # the links are left in the movement's final state
        for body, view in zip(env._links, views, strict=True):
            a, w = lib.cpBodyGetAngle(body._body), lib.cpBodyGetAngularVelocity(body._body)
            assert (view[ia], view[iw]) == (a, w) == (body.angle, body.angular_velocity)
            assert a != 0.0
    assert env.execute(p).info == TabletopArm().execute(p).info


@pytest.mark.parametrize("offsets", [(13, 15), (14, 14), None], ids=["wrong", "same", "not-found"])
def test_the_arm_falls_back_to_the_c_getters_when_the_check_fails(monkeypatch, offsets):
    import pickle

    from sgim_repro.env import tabletop

    pols = place_and_random_policies()
    fast = TabletopArm()
    want = [fast.execute(p) for p in pols]
    assert fast._state_reader is not None
    monkeypatch.setattr(tabletop, "_find_state_offsets", lambda views, bodies: offsets)
    slow = TabletopArm()
    got = [slow.execute(p) for p in pols]
    assert slow._state_reader is None  # the check with the second values rejected the offsets
    assert [(o.kind, o.value, o.info) for o in got] == [(o.kind, o.value, o.info) for o in want]
    assert {o.kind for o in got} == {"place", "throw"}
    # pickles and close() carry no views; the rebuilt arm checks again (and falls back again here)
    again = pickle.loads(pickle.dumps(slow))
    assert again.execute(pols[0]).info == want[0].info and again._state_reader is None
    monkeypatch.undo()
    slow.close()
    assert slow._state_reader is None
    assert slow.execute(pols[1]).info == want[1].info and slow._state_reader is not None
    copy = pickle.loads(pickle.dumps(fast))
    assert copy._state_reader is None and copy._space is None
    assert copy.execute(pols[2]).info == want[2].info and copy._state_reader is not None
