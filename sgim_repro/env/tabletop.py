"""The tabletop arm of spec §3: a 3-joint planar arm, seen from above, that throws or places a ball.

Physics: pymunk (Chipmunk2D), motor-driven dynamic links, fixed step, one thread, explicit solver mode,
a fresh Space per movement (bit-identical by construction). Only scalar ``math`` is used on the
determinism-critical path (numpy's CPU-dispatched transcendentals may differ in the last bit across
processors).

Policy ``b`` in ``[-1, 1]^10``, per joint ``j`` three numbers ``(mid_j, final_j, velocity_j)`` then the
release time. Joint angle targets follow a clamped cubic spline through ``(0, 0)`` with zero velocity,
``(T/2, mid)`` and ``(T, final)`` with the final velocity; after ``T`` the servo holds the final posture.
The ball leaves the hand at the release instant (interpolated within the step), then slides on the
table with Coulomb friction until it stops. Outcome: the rest position in polar coordinates
``(angle_rad, distance_m)`` from the shoulder, of type ``place`` when the ball's speed at release is below
``v_place``, else ``throw``.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pymunk
from pymunk._chipmunk import lib as _lib  # direct C calls: the hot loop runs ~100 times per movement

from ..config import Config, option, positive
from .base import Outcome, OutcomeSpace, Trace, check_policy

POLICY_DIM = 10
N_JOINTS = 3
#: Bump whenever a code change alters any outcome: it is part of the key naming the world data
#: (teachers, benchmark), and the test that rebuilds the shipped data catches a forgotten bump.
PHYSICS_VERSION = 2


@dataclass(frozen=True)
class TabletopConfig(Config):
    """Physics and encoding of the tabletop arm (spec §3; every value is ours, built to the paper's text)."""

    link_lengths: tuple[float, float, float] = option(
        (0.50, 0.35, 0.25), "Link lengths, shoulder to hand (m).", "ours", check=positive, expect="positive lengths"
    )
    link_masses: tuple[float, float, float] = option(
        (1.0, 0.6, 0.3), "Link masses (kg); each link a uniform rod.", "ours", check=positive, expect="positive masses"
    )
    torque_limits: tuple[float, float, float] = option(
        (100.0, 60.0, 30.0), "Maximum motor torque per joint (N m).", "ours", check=positive, expect="positive torques"
    )
    ball_mass: float = option(0.1, "Ball mass (kg).", "ours", check=positive, expect="> 0")
    ball_radius: float = option(
        0.03, "Ball radius (m); drawing only (the ball does not collide).", "ours", check=positive, expect="> 0"
    )
    physics_hz: int = option(
        120,
        "Physics steps per second (dt = 1 / physics_hz).",
        "ours",
        check=lambda v: 10 <= v <= 10000,
        expect="10..10000",
    )
    solver_iterations: int = option(
        20, "Constraint solver iterations per step.", "ours", check=lambda v: 1 <= v <= 1000, expect="1..1000"
    )
    collision_slop: float = option(
        0.001, "pymunk collision slop in SI units (m).", "ours", check=positive, expect="> 0"
    )
    duration: float = option(
        1.0, "Movement duration T (s): the spline ends at T.", "ours", check=positive, expect="> 0"
    )
    shoulder_limit_deg: float = option(90.0, "Shoulder angle range, +- (deg).", "ours", check=positive, expect="> 0")
    elbow_limit: float = option(2.0, "Elbow angle range, +- (rad).", "ours", check=positive, expect="> 0")
    wrist_limit: float = option(2.0, "Wrist angle range, +- (rad).", "ours", check=positive, expect="> 0")
    max_final_velocity: float = option(
        4.0, "Final angular velocity at |b| = 1 (rad/s).", "ours", check=positive, expect="> 0"
    )
    velocity_dead_zone: float = option(
        0.2,
        "|b| below which the final velocity is 0 (the arm stops).",
        "ours",
        check=lambda v: 0 <= v < 1,
        expect="in [0, 1)",
    )
    release_saturation: float = option(
        1.6,
        "Release parameter span: release = T (0.5 + 0.5 min((b + 1) / span, 1)).",
        "ours",
        check=lambda v: 0 < v <= 2,
        expect="in (0, 2]",
    )
    friction: float = option(
        0.3, "Coulomb friction coefficient of the ball on the table.", "ours", check=positive, expect="> 0"
    )
    gravity: float = option(
        9.81, "Gravity (m/s^2), pressing the ball on the table.", "ours", check=positive, expect="> 0"
    )
    v_place: float = option(
        0.1, "Release speed below which the outcome is a place (m/s).", "ours", check=positive, expect="> 0"
    )
    place_angle_deg: float = option(
        120.0, "Place subspace angle bound, +- (deg).", "ours", check=lambda v: 0 < v <= 180, expect="in (0, 180]"
    )
    place_distance: tuple[float, float] = option(
        (0.25, 1.0),
        "Place subspace distance bounds (m).",
        "ours",
        check=lambda v: 0 <= v[0] < v[1],
        expect="0 <= low < high",
    )
    throw_angle_deg: float = option(
        150.0,
        "Throw subspace angle bound, +- (deg); bounded away from the +-180 wrap.",
        "ours",
        check=lambda v: 0 < v <= 180,
        expect="in (0, 180]",
    )
    throw_distance: tuple[float, float] = option(
        (0.5, 8.0),
        "Throw subspace distance bounds (m).",
        "ours",
        check=lambda v: 0 <= v[0] < v[1],
        expect="0 <= low < high",
    )
    release_noise: float = option(
        0.0,
        "Outcome noise: each component of the ball's velocity at release is multiplied by (1 + this x N(0, 1)), "
        "drawn from the run's environment generator, before the place/throw test and the slide (0: noise-free; "
        "a world study variant, docs/study/world.md). Executions without a generator (the oracle building the "
        "teachers and benchmark) are noise-free.",
        "ours",
        check=lambda v: 0 <= v < 1,
        expect="in [0, 1)",
        sparse=True,
    )
    slide: Literal["closed_form", "simulated"] = option(
        "closed_form",
        "Ball slide after release: closed form, or stepped in pymunk (identical to ~1e-12 m, slower).",
        "ours",
    )
    trace_every: int = option(
        4,
        "Trace subsampling: keep one physics step in this many (viewer data only).",
        "ours",
        check=lambda v: v >= 1,
        expect=">= 1",
    )


@dataclass(frozen=True)
class ArmBody:
    """The body and motor encoding executing a policy.

    The learner and teachers 1-2 use the default. Teacher 3 (the correspondence problem) is the
    learner's mirror image (angles and velocities negated) with a release clock ``release_clock`` times
    slower: its movement still ends at ``T`` and its servo holds the final posture until release.
    """

    mirror: bool = False
    release_clock: float = 1.0


LEARNER_BODY = ArmBody()

#: Attributes holding the physics (C pointers, pymunk objects, views of their memory): never copied or pickled.
_PHYSICS_STATE = frozenset(
    {
        "_space",
        "_cp_space",
        "_cp_static",
        "_cp_bodies",
        "_cp_parents",
        "_constraints",
        "_links",
        "_ball",
        "_rest",
        "_state_reader",
    }
)

#: Bytes of a ``cpBody`` searched for its angle and angular velocity (the struct is ~270 bytes in pymunk 7;
#: both fields sit in its first 128, at double indices 14 and 15 in pymunk 7.4).
_STATE_WINDOW = 128


def _find_state_offsets(views: list[memoryview], bodies: list[pymunk.Body]) -> tuple[int, int] | None:
    """Double indices of the angle and angular velocity in each body's struct, found with marker values.

    Writes a distinct angle and angular velocity to every body through pymunk's API and returns the one
    index holding each in every body's memory, or None if either is missing or ambiguous.
    """
    angles = [1.2345678901234567 + i for i in range(len(bodies))]
    spins = [-7.654321098765432 - i for i in range(len(bodies))]
    for body, a, w in zip(bodies, angles, spins, strict=True):
        body.angle, body.angular_velocity = a, w
    found = []
    for markers in (angles, spins):
        at = [k for k in range(len(views[0])) if all(v[k] == m for v, m in zip(views, markers, strict=True))]
        if len(at) != 1:
            return None
        found.append(at[0])
    return found[0], found[1]


def _direct_state_reader(bodies: list[pymunk.Body]) -> tuple[list[memoryview], int, int] | None:
    """A direct reader of the bodies' angles and angular velocities, or None where it cannot be trusted.

    Why: the servo reads six of these per physics step, and a cffi call (``cpBodyGetAngle``...) costs
    ~107 ns where indexing a memoryview over the ``cpBody`` struct costs ~25 ns; on a place movement
    (120 steps) that is ~60 us of ~570. Measured with ``benchmarks/bench_env.py`` (pymunk 7.4): places
    went from 1.45x a bare pymunk loop to 1.30x with these reads (and :func:`_drive`'s exact ``neg_dt``),
    to ~1.2x with :meth:`TabletopArm._target_lists` too.

    The guard: the struct layout is Chipmunk's private business, so the offsets are searched for with
    marker values (:func:`_find_state_offsets`), then checked with a second set of values written through
    the public API, every body, both fields, exactly; any miss means None (the servo then uses the C
    getters). The bodies are left at angle 0 and angular velocity 0, their state when created. The views
    point into memory owned by ``bodies``: keep the bodies alive as long as the views (the arm keeps both,
    drops both together, and never pickles either).
    """
    ffi = pymunk.ffi
    try:
        views = [memoryview(ffi.buffer(ffi.cast("char *", b._body), _STATE_WINDOW)).cast("d") for b in bodies]
        offsets = _find_state_offsets(views, bodies)
        ok = offsets is not None
        for i, (body, view) in enumerate(zip(bodies, views, strict=True)):
            if not ok:
                break
            a, w = 0.1 * (i + 3), -(2.0**-30) * (i + 5)
            body.angle, body.angular_velocity = a, w
            ok = view[offsets[0]] == a == body.angle and view[offsets[1]] == w == body.angular_velocity
    except (AttributeError, TypeError, ValueError):  # no cffi buffer of the expected kind: the C getters
        ok = False
    finally:
        for body in bodies:
            body.angle = 0.0
            body.angular_velocity = 0.0
    return (views, *offsets) if ok else None


class TabletopArm:
    """The tabletop throwing / placing world (implements :class:`~sgim_repro.env.base.Environment`).

    Args:
        config: physics and encoding.
        body: whose body executes the policy (default the learner's).
    """

    name = "tabletop"
    policy_dim = POLICY_DIM
    deterministic = True

    def __init__(self, config: TabletopConfig | None = None, body: ArmBody = LEARNER_BODY) -> None:
        self.config = cfg = config or TabletopConfig()
        self.body = body
        self.deterministic = cfg.release_noise == 0.0
        if not body.release_clock > 0 or not math.isfinite(body.release_clock):
            raise ValueError(f"ArmBody.release_clock must be a positive number, got {body.release_clock!r}")
        self.dt = 1.0 / cfg.physics_hz
        self.limits = (math.radians(cfg.shoulder_limit_deg), cfg.elbow_limit, cfg.wrist_limit)
        self.decel = cfg.friction * cfg.gravity
        pa, ta = math.radians(cfg.place_angle_deg), math.radians(cfg.throw_angle_deg)
        labels = ("angle_rad", "distance_m")
        self.place_space = OutcomeSpace("place", labels, (-pa, cfg.place_distance[0]), (pa, cfg.place_distance[1]))
        self.throw_space = OutcomeSpace("throw", labels, (-ta, cfg.throw_distance[0]), (ta, cfg.throw_distance[1]))
        self.spaces = (self.throw_space, self.place_space)
        # Link geometry at rest (straight along +x).
        self.joint_x = [0.0]
        for length in cfg.link_lengths:
            self.joint_x.append(self.joint_x[-1] + length)
        self.moments = [m * length * length / 12.0 for m, length in zip(cfg.link_masses, cfg.link_lengths, strict=True)]
        self._basis_cache: tuple | None = None
        self._spline_cache: dict[tuple[int, int, int], tuple] = {}
        self._space: pymunk.Space | None = None  # built on first use
        self._constraints: list = []
        self._state_reader: tuple[list[memoryview], int, int] | None = None

    # ----- policy decoding -------------------------------------------------------------------------
    def decode(self, policy: tuple[float, ...]) -> tuple[list[float], list[float], list[float], float]:
        """Policy -> (mid angles rad, final angles rad, final velocities rad/s, release time s)."""
        cfg = self.config
        sign = -1.0 if self.body.mirror else 1.0
        mids, finals, vels = [], [], []
        for j in range(N_JOINTS):
            bm, bf, bv = policy[3 * j], policy[3 * j + 1], policy[3 * j + 2]
            mids.append(sign * self.limits[j] * bm)
            finals.append(sign * self.limits[j] * bf)
            mag = max(abs(bv) - cfg.velocity_dead_zone, 0.0) / (1.0 - cfg.velocity_dead_zone)
            vels.append(sign * cfg.max_final_velocity * math.copysign(mag, bv) if mag > 0 else 0.0)
        br = policy[9]
        release = self.body.release_clock * cfg.duration * (0.5 + 0.5 * min((br + 1.0) / cfg.release_saturation, 1.0))
        return mids, finals, vels, release

    def _basis(self, n: int) -> tuple:
        """Per-step constants of :meth:`_targets` for steps 0..n-1 (they do not depend on the policy).

        Returns ``(h00, h10, h01, h11, t_minus_T, bounds)``: the cubic Hermite basis at each step (``h10``,
        ``h11`` already times ``h``, as the spline's left-to-right evaluation multiplies them first),
        ``t - T`` (s) and the ends of the four stretches, in steps: first half of the spline, second half,
        the spline continued at the final velocity, then the hold. Computed once for the longest movement
        and sliced: every entry is an elementwise result, the same whatever the array's length.
        """
        basis = self._basis_cache
        if basis is None or basis[0].shape[0] < n:
            T = self.config.duration
            h = T / 2.0
            n = max(n, int(self.body.release_clock * T * self.config.physics_hz) + 4)
            t = np.arange(n, dtype=np.float64) * self.dt
            first = t < h
            u = np.where(first, t / h, (t - h) / h)
            u2 = u * u
            u3 = u2 * u
            k_end = round(T / self.dt)  # the step at which the spline ends (T is a whole number of steps or not)
            # t grows with the step, so each piece is one stretch of steps: [0, kh) first half, [kh, kq)
            # second half (t < T and k <= k_end), [kq, k_end + 2) continued, the hold after.
            kq = min(int(np.count_nonzero(t < T)), k_end + 1)
            kh = min(int(np.count_nonzero(first)), kq)
            self._spline_cache.clear()
            basis = self._basis_cache = (
                2 * u3 - 3 * u2 + 1,
                (u3 - 2 * u2 + u) * h,
                -2 * u3 + 3 * u2,
                (u3 - u2) * h,
                t - T,
                (kh, kq, k_end + 2),
            )
        return basis

    def _spline_constants(self, lo: int, hi: int, joints: int) -> tuple:
        """What :meth:`_target_lists` needs for steps ``lo..hi-1`` and ``joints`` joints, cached.

        Returns ``(m, basis, index, t_minus_T, n_hold)``: the steps on the spline (both halves, counted from
        ``lo``), the Hermite basis over them as an array (4, joints, m) (``h00, h10, h01, h11``, one row
        per joint: same-shape arrays are several times faster for numpy than broadcast ones), the index
        that spreads a policy's 8 * joints coefficients over that array, ``t - T`` of the continued
        stretch (a list) and the number of steps held. Cached per argument triple (a movement's length
        takes a few hundred values), within a memory budget.
        """
        key = (lo, hi, joints)
        cached = self._spline_cache.get(key)
        if cached is not None:
            return cached
        h00, h10, h01, h11, t_minus_T, (kh, kq, ke) = self._basis(hi)
        r1, r2, r3 = (min(max(k, lo), hi) for k in (kh, kq, ke))
        m = r2 - lo
        basis = np.empty((4, joints, m))
        for row, b in zip(basis, (h00, h10, h01, h11), strict=True):
            row[:] = b[lo:r2]
        # Coefficients, flat: (start angle, start velocity, end angle, end velocity) x (first half, second
        # half) x joints. Entry (c, j, k) takes coefficient c of joint j in the half that holds step k.
        half = np.repeat(np.arange(2), (r1 - lo, r2 - r1))
        index = (2 * np.arange(4)[:, None, None] + half) * joints + np.arange(joints)[:, None]
        if sum(v[1].nbytes + v[2].nbytes for v in self._spline_cache.values()) > 32 << 20:
            self._spline_cache.clear()
        out = self._spline_cache[key] = (m, basis, index, t_minus_T[r2:r3].tolist(), hi - r3)
        return out

    def _target_lists(self, mids, finals, vels, lo: int, hi: int) -> list[list[float]]:
        """Target angles (rad) of every joint at steps ``lo..hi-1``, one list per joint: see :meth:`_targets`.

        Every entry is the spline's own expression, the same sequence of exactly rounded operations as the
        whole-array form (the test module keeps that form and compares): on the spline
        ``h00 y0 + h10 s0 + h01 y1 + h11 s1`` summed left to right, the first half's start terms being
        ``h00 * 0.0 + h10 * 0.0``; then ``final + vel * (t - T)``; then ``final``. numpy evaluates the
        spline for all joints at once, Python floats the two continued steps (IEEE arithmetic either way).
        """
        joints = len(mids)
        m, basis, index, t_minus_T, n_hold = self._spline_constants(lo, hi, joints)
        h = self.config.duration / 2.0
        mids, finals, vels = list(mids), list(finals), list(vels)
        # Hermite pieces; C2 continuity at T/2 gives the mid-point velocity (the mid angle cancels).
        v1s = [(3.0 * f / h - v) / 4.0 for f, v in zip(finals, vels, strict=True)]
        if m:  # first half: from (0, 0) with zero velocity to (T/2, mid) at v1; second: on to (T, final) at vel
            zero = [0.0] * joints
            terms = basis * np.array(zero + mids + zero + v1s + mids + finals + v1s + vels).take(index)
            q = terms[0] + terms[1]
            q += terms[2]
            q += terms[3]
            spline = q.tolist()
        else:
            spline = [[] for _ in range(joints)]
        # continued at the final velocity over [T, T + dt], then the hold
        return [
            row + [f + v * t for t in t_minus_T] + [f] * n_hold for row, f, v in zip(spline, finals, vels, strict=True)
        ]

    def _targets(self, mid: float, final: float, vel: float, n: int) -> list[float]:
        """Target angle (rad) at steps 0..n-1 of the clamped cubic spline, then held at ``final``.

        The velocity state of a semi-implicit step is the velocity of the interval that follows it, so
        for the arm to be at ``final`` *with* the final velocity at ``T`` (spec §3) the interval
        ``[T, T + dt]`` continues at that velocity; the hold (braking) starts at ``T + dt``. Without
        this the servo's one-step look-ahead brakes before ``T`` and a release in the last step before
        ``T`` catches the braking arm (a fast, non-smooth change of the outcome).

        Only + - * / (exactly rounded, so bit-identical on any IEEE machine), on numpy arrays and floats.
        """
        return self._target_lists((mid,), (final,), (vel,), 0, n)[0]

    # ----- execution -------------------------------------------------------------------------------
    def execute(self, policy: np.ndarray, rng: np.random.Generator | None = None, *, trace: bool = False) -> Outcome:
        """Run one movement; deterministic unless ``TabletopConfig.release_noise`` > 0 and ``rng`` is given.

        Args:
            policy: shape (10,), values in [-1, 1].
            rng: draws the release-velocity noise (two standard normals per movement) when
                ``release_noise`` > 0; unused otherwise (and None means noise-free).
            trace: also return drawing data (slower).

        Returns:
            The outcome; ``info`` has ``release_time`` (s), ``release_speed`` (m/s), ``release_x``,
            ``release_y`` (m), ``release_vx``, ``release_vy`` (m/s) and ``rest_x``, ``rest_y`` (m).
        """
        p = None
        if type(policy) is np.ndarray and policy.dtype == np.float64 and policy.shape == (POLICY_DIM,):
            # The learners' case, checked in a few C calls; anything else (and every error) is check_policy's.
            p = tuple(policy.tolist())
            s = sum(p)  # NaN if any value is NaN (or both infinities); min and max catch the rest
            if not (s - s == 0.0 and min(p) >= -1.0 and max(p) <= 1.0):
                p = None
        if p is None:
            p = check_policy(policy, POLICY_DIM)
        mids, finals, vels, release = self.decode(p)
        noise = None
        if rng is not None and self.config.release_noise > 0.0:
            noise = tuple(self.config.release_noise * float(e) for e in rng.standard_normal(2))
        return self._run(mids, finals, vels, release, trace, noise)

    def _build(self) -> None:
        """Create the Space and its bodies once; constraints are recreated at every reset."""
        cfg = self.config
        space = pymunk.Space(threaded=False)
        space.threads = 1
        space.iterations = cfg.solver_iterations
        space.collision_slop = cfg.collision_slop
        space.solver_mode = pymunk.SolverMode.BASELINE
        space.gravity = (0.0, 0.0)
        space.damping = 1.0
        self._links = [pymunk.Body(cfg.link_masses[i], self.moments[i]) for i in range(N_JOINTS)]
        self._ball = pymunk.Body(cfg.ball_mass, 0.5 * cfg.ball_mass * cfg.ball_radius**2)
        self._rest = [((self.joint_x[i] + self.joint_x[i + 1]) / 2.0, 0.0) for i in range(N_JOINTS)]
        self._rest.append((self.joint_x[-1], 0.0))
        self._state_reader = _direct_state_reader(self._links)  # before the bodies' real state is set
        space.add(*self._links, self._ball)
        space.step(0.0)  # pymunk's own checks of the new bodies (mass, moment); a zero step is a no-op in C
        self._space = space
        self._cp_space = space._space
        self._cp_static = space.static_body._body
        self._cp_bodies = [b._body for b in (*self._links, self._ball)]
        self._cp_parents = [self._cp_static, *self._cp_bodies]
        self._pivots = [(x, 0.0) for x in self.joint_x]  # shoulder, elbow, wrist, hand (world, at rest)
        self._constraints = []

    def _reset(self) -> list:
        """Exact reset (bit-identical to a fresh Space): rest state, bias velocities cleared, new constraints.

        Constraints carry accumulated impulses, so they are removed and recreated in a fixed order. They are
        made and freed through Chipmunk's C API directly, with the calls pymunk's own ``PivotJoint``,
        ``SimpleMotor``, ``max_force``, ``Space.add`` and ``Space.remove`` make, in the same order (the
        Python wrappers cost more than the C work; they only add bookkeeping that nothing here reads).

        Returns:
            The three motors (Chipmunk ``cpConstraint`` pointers), shoulder to wrist.
        """
        lib = _lib
        sp = self._cp_space
        old = self._constraints
        self._constraints = []
        remove, free = lib.cpSpaceRemoveConstraint, lib.cpConstraintFree
        for c in old:
            remove(sp, c)
        for c in old:
            free(c)
        set_p, set_a, set_v, set_w = (
            lib.cpBodySetPosition,
            lib.cpBodySetAngle,
            lib.cpBodySetVelocity,
            lib.cpBodySetAngularVelocity,
        )
        set_f, set_t, update = lib.cpBodySetForce, lib.cpBodySetTorque, lib.cpBodyUpdatePosition
        for body, pos in zip(self._cp_bodies, self._rest, strict=True):
            set_p(body, pos)
            set_a(body, 0.0)
            set_v(body, (0.0, 0.0))
            set_w(body, 0.0)
            set_f(body, (0.0, 0.0))
            set_t(body, 0.0)
            update(body, 0.0)  # clears the bias velocities
        pivot, motor, max_force = lib.cpPivotJointNew, lib.cpSimpleMotorNew, lib.cpConstraintSetMaxForce
        parents = self._cp_parents  # static, links..., ball
        items = []
        motors = []
        torques = self.config.torque_limits
        for i in range(N_JOINTS):
            a, b = parents[i], parents[i + 1]
            items.append(pivot(a, b, self._pivots[i]))
            m = motor(a, b, 0.0)
            max_force(m, torques[i])
            motors.append(m)
            items.append(m)
        items.append(pivot(parents[N_JOINTS], parents[N_JOINTS + 1], self._pivots[N_JOINTS]))
        self._constraints = items
        add = lib.cpSpaceAddConstraint
        for c in items:
            add(sp, c)
        return motors

    def close(self) -> None:
        """Detach and free the constraints and detach the bodies, so that pymunk frees the rest in any order."""
        space = self.__dict__.get("_space")
        if space is None:
            return
        sp = self._cp_space
        for c in self._constraints:
            _lib.cpSpaceRemoveConstraint(sp, c)
            _lib.cpConstraintFree(c)
        self._constraints = []
        space.remove(*self._links, self._ball)
        self._space = None
        self._state_reader = None  # the views point into the bodies: drop them no later than the bodies

    def __del__(self) -> None:
        with contextlib.suppress(Exception):  # interpreter shutdown: nothing left to free safely
            self.close()

    def __getstate__(self) -> dict:
        """Copies and pickles carry the configuration only: the Space is rebuilt on first use (principle 13)."""
        state = {k: v for k, v in self.__dict__.items() if k not in _PHYSICS_STATE}
        state["_space"] = None
        state["_constraints"] = []
        state["_state_reader"] = None
        state["_spline_cache"] = {}
        return state

    def _run(
        self,
        mids: list[float],
        finals: list[float],
        vels: list[float],
        release: float,
        trace: bool,
        noise: tuple[float, float] | None = None,
    ) -> Outcome:
        cfg = self.config
        dt = self.dt
        # Steps: release happens between step K and K + 1 (alpha in [0, 1)).
        pos = release * cfg.physics_hz
        K = math.floor(pos)
        alpha = pos - K
        n_steps = K + 1 if alpha > 0.0 else K
        # Step k commands the target of step k + 2 (the servo's look-ahead, see _drive).
        t0, t1, t2 = self._target_lists(mids, finals, vels, 2, n_steps + 2)
        if self._space is None:
            self._build()
        motors = self._reset()
        sp, bodies, bb = self._cp_space, self._cp_bodies, self._cp_bodies[N_JOINTS]
        get_p, get_v = _lib.cpBodyGetPosition, _lib.cpBodyGetVelocity
        links = self._links
        every = cfg.trace_every
        tr_t: list[float] = []
        tr_j: list[list[tuple[float, float]]] = []
        # The ball's state after the last two steps (its initial state stands in if there are fewer).
        n_head = n_steps - min(n_steps, 2)
        prev_p = prev_v = None
        cur_p = get_p(bb)
        cur_v = get_v(bb)
        # The steps run in stretches without Python bookkeeping, stopping only where something is read:
        # after each of the last two steps (the ball) and, with a trace, every ``every`` steps.
        stops = {*range(n_head, n_steps + 1), *(range(0, n_steps, every) if trace else ())}
        reader = self._state_reader
        k = 0
        for stop in sorted(stops):
            if stop > k:
                if reader is not None:
                    _drive_direct(sp, reader, motors, dt, t0[k:stop], t1[k:stop], t2[k:stop])
                else:
                    _drive(sp, bodies, motors, dt, t0[k:stop], t1[k:stop], t2[k:stop])
                k = stop
            if k > n_head:  # after a tail step
                prev_p, prev_v = cur_p, cur_v
                cur_p, cur_v = get_p(bb), get_v(bb)
            if trace and k < n_steps and k % every == 0:
                tr_t.append(k * dt)
                tr_j.append(self._joints(links))
        if alpha > 0.0:
            px = prev_p.x + alpha * (cur_p.x - prev_p.x)
            py = prev_p.y + alpha * (cur_p.y - prev_p.y)
            vx = prev_v.x + alpha * (cur_v.x - prev_v.x)
            vy = prev_v.y + alpha * (cur_v.y - prev_v.y)
        else:
            px, py, vx, vy = cur_p.x, cur_p.y, cur_v.x, cur_v.y
        if noise is not None:  # relative noise on each velocity component at release
            vx, vy = vx * (1.0 + noise[0]), vy * (1.0 + noise[1])
        if trace:
            tr_t.append(release)
            tr_j.append(self._joints(links))
        speed = math.hypot(vx, vy)
        if cfg.slide == "closed_form":
            rx, ry = slide_closed_form(px, py, vx, vy, self.decel)
        else:
            rx, ry = slide_simulated(px, py, vx, vy, self.decel, dt)
        kind = "place" if speed < cfg.v_place else "throw"
        info = {
            "release_time": release,
            "release_speed": speed,
            "release_x": px,
            "release_y": py,
            "release_vx": vx,
            "release_vy": vy,
            "rest_x": rx,
            "rest_y": ry,
        }
        tr = None
        if trace:
            tr = self._trace(tr_t, tr_j, links, release, px, py, vx, vy, speed)
        return Outcome(kind, (math.atan2(ry, rx), math.hypot(rx, ry)), info, tr)

    # ----- drawing data ----------------------------------------------------------------------------
    def _joints(self, links: list[pymunk.Body]) -> list[tuple[float, float]]:
        pts = [(0.0, 0.0)]
        for b, length in zip(links, self.config.link_lengths, strict=True):
            c, s = math.cos(b.angle), math.sin(b.angle)
            x, y = b.position.x, b.position.y
            pts.append((x + 0.5 * length * c, y + 0.5 * length * s))
        return pts

    def _trace(self, tr_t, tr_j, links, release, px, py, vx, vy, speed) -> Trace:
        joints = np.asarray(tr_j, dtype=np.float64)
        ball_path = [tuple(j[-1]) for j in tr_j[:-1]] + [(px, py)]
        ball_t = list(tr_t)
        if speed > 0:
            stop = speed / self.decel
            n = 40
            for i in range(1, n + 1):
                t = stop * i / n
                d = speed * t - 0.5 * self.decel * t * t
                ball_path.append((px + vx / speed * d, py + vy / speed * d))
                ball_t.append(release + t)
        return Trace(np.asarray(tr_t), joints, np.asarray(ball_path, dtype=np.float64), np.asarray(ball_t))


def _drive(sp, bodies, motors, dt: float, t0: list[float], t1: list[float], t2: list[float]) -> None:
    """Step the arm once per entry of the joints' targets ``t0, t1, t2`` (rad), servoing the motors.

    Positions integrate before the solve, so each step commands the velocity that reaches its target (two
    steps ahead of the step's own index) from the angle this step's integration will give; a SimpleMotor
    drives ``w_parent - w_child`` to its rate. ``sp``, ``bodies`` and ``motors`` are Chipmunk pointers.
    """
    get_a, get_w, set_rate, step = (
        _lib.cpBodyGetAngle,
        _lib.cpBodyGetAngularVelocity,
        _lib.cpSimpleMotorSetRate,
        _lib.cpSpaceStep,
    )
    b0, b1, b2 = bodies[0], bodies[1], bodies[2]
    m0, m1, m2 = motors
    neg_dt = -dt  # -(x - s) / dt == (x - s) / -dt exactly: IEEE division rounds symmetrically
    for x0, x1, x2 in zip(t0, t1, t2, strict=True):
        a0, a1, a2 = get_a(b0), get_a(b1), get_a(b2)
        w0, w1, w2 = get_w(b0), get_w(b1), get_w(b2)
        set_rate(m0, (x0 - (a0 + w0 * dt)) / neg_dt)
        set_rate(m1, (x1 - ((a1 - a0) + (w1 - w0) * dt)) / neg_dt)
        set_rate(m2, (x2 - ((a2 - a1) + (w2 - w1) * dt)) / neg_dt)
        step(sp, dt)


def _drive_direct(sp, reader, motors, dt: float, t0: list[float], t1: list[float], t2: list[float]) -> None:
    """:func:`_drive` with the links' angles and angular velocities read from their structs' memory.

    ``reader`` is :func:`_direct_state_reader`'s ``(views, angle_index, angular_velocity_index)``; the
    arithmetic is :func:`_drive`'s, operation for operation.
    """
    set_rate, step = _lib.cpSimpleMotorSetRate, _lib.cpSpaceStep
    (v0, v1, v2), ia, iw = reader
    m0, m1, m2 = motors
    neg_dt = -dt
    for x0, x1, x2 in zip(t0, t1, t2, strict=True):
        a0, a1, a2 = v0[ia], v1[ia], v2[ia]
        w0, w1, w2 = v0[iw], v1[iw], v2[iw]
        set_rate(m0, (x0 - (a0 + w0 * dt)) / neg_dt)
        set_rate(m1, (x1 - ((a1 - a0) + (w1 - w0) * dt)) / neg_dt)
        set_rate(m2, (x2 - ((a2 - a1) + (w2 - w1) * dt)) / neg_dt)
        step(sp, dt)


def slide_closed_form(px: float, py: float, vx: float, vy: float, decel: float) -> tuple[float, float]:
    """Rest position of a ball sliding from ``(px, py)`` at ``(vx, vy)`` under constant friction ``decel``.

    Coulomb friction decelerates along the velocity: the ball stops after ``v^2 / (2 decel)`` metres.
    """
    speed = math.hypot(vx, vy)
    if speed == 0.0:
        return px, py
    d = speed * speed / (2.0 * decel)
    return px + vx / speed * d, py + vy / speed * d


def slide_simulated(px: float, py: float, vx: float, vy: float, decel: float, dt: float) -> tuple[float, float]:
    """The same slide stepped in pymunk at ``dt``, with exact integrators for constant deceleration.

    Each step moves the ball by ``v dt - decel dt^2 / 2`` along its velocity and slows it by ``decel dt``;
    the step in which it stops moves it by ``v^2 / (2 decel)``. Matches :func:`slide_closed_form` up to
    rounding; a test checks it.
    """
    space = pymunk.Space(threaded=False)
    space.threads = 1
    space.solver_mode = pymunk.SolverMode.BASELINE
    ball = pymunk.Body(1.0, 1.0)
    ball.position = (px, py)
    ball.velocity = (vx, vy)

    def position_func(body: pymunk.Body, step_dt: float) -> None:
        v = body.velocity
        s = math.hypot(v.x, v.y)
        if s == 0.0:
            return
        d = s * s / (2.0 * decel) if s <= decel * step_dt else s * step_dt - 0.5 * decel * step_dt * step_dt
        body.position = (body.position.x + v.x / s * d, body.position.y + v.y / s * d)

    def velocity_func(body: pymunk.Body, gravity: pymunk.Vec2d, damping: float, step_dt: float) -> None:
        v = body.velocity
        s = math.hypot(v.x, v.y)
        if s <= decel * step_dt:
            body.velocity = (0.0, 0.0)
        else:
            f = (s - decel * step_dt) / s
            body.velocity = (v.x * f, v.y * f)

    ball.position_func = position_func
    ball.velocity_func = velocity_func
    space.add(ball)
    max_steps = int(math.hypot(vx, vy) / (decel * dt)) + 3
    for _ in range(max_steps):
        space.step(dt)
        if ball.velocity.x == 0.0 and ball.velocity.y == 0.0:
            break
    return ball.position.x, ball.position.y
