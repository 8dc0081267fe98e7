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

    def _targets(self, mid: float, final: float, vel: float, n: int) -> list[float]:
        """Target angle (rad) at steps 0..n-1 of the clamped cubic spline, then held at ``final``.

        The velocity state of a semi-implicit step is the velocity of the interval that follows it, so
        for the arm to be at ``final`` *with* the final velocity at ``T`` (spec §3) the interval
        ``[T, T + dt]`` continues at that velocity; the hold (braking) starts at ``T + dt``. Without
        this the servo's one-step look-ahead brakes before ``T`` and a release in the last step before
        ``T`` catches the braking arm (a fast, non-smooth change of the outcome).

        Only + - * / (exactly rounded, so bit-identical on any IEEE machine) on numpy arrays.
        """
        T = self.config.duration
        h = T / 2.0
        # Hermite pieces; C2 continuity at T/2 gives the mid-point velocity (the mid angle cancels).
        v1 = (3.0 * final / h - vel) / 4.0
        t = np.arange(n, dtype=np.float64) * self.dt
        first = t < h
        u = np.where(first, t / h, (t - h) / h)
        y0 = np.where(first, 0.0, mid)
        y1 = np.where(first, mid, final)
        s0 = np.where(first, 0.0, v1)
        s1 = np.where(first, v1, vel)
        u2 = u * u
        u3 = u2 * u
        q = (2 * u3 - 3 * u2 + 1) * y0 + (u3 - 2 * u2 + u) * h * s0 + (-2 * u3 + 3 * u2) * y1 + (u3 - u2) * h * s1
        k_end = round(T / self.dt)  # the step at which the spline ends (T is a whole number of steps or not)
        after = np.arange(n) > k_end
        ext = final + vel * (t - T)
        return np.where(after, np.where(np.arange(n) == k_end + 1, ext, final), np.where(t >= T, ext, q)).tolist()

    # ----- execution -------------------------------------------------------------------------------
    def execute(self, policy: np.ndarray, rng: np.random.Generator | None = None, *, trace: bool = False) -> Outcome:
        """Run one movement; deterministic (``rng`` is unused).

        Args:
            policy: shape (10,), values in [-1, 1].
            rng: unused (the world is noise-free); accepted for the interface.
            trace: also return drawing data (slower).

        Returns:
            The outcome; ``info`` has ``release_time`` (s), ``release_speed`` (m/s), ``release_x``,
            ``release_y`` (m), ``release_vx``, ``release_vy`` (m/s) and ``rest_x``, ``rest_y`` (m).
        """
        p = check_policy(policy, POLICY_DIM)
        mids, finals, vels, release = self.decode(p)
        return self._run(mids, finals, vels, release, trace)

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
        self._space = space
        self._static = space.static_body
        self._constraints: list[pymunk.Constraint] = []
        space.add(*self._links, self._ball)

    def _reset(self) -> list[pymunk.SimpleMotor]:
        """Exact reset (bit-identical to a fresh Space): rest state, bias velocities cleared, new constraints.

        Constraints carry accumulated impulses, so they are removed and recreated in a fixed order.
        """
        cfg = self.config
        space = self._space
        if self._constraints:
            space.remove(*self._constraints)
        for body, pos in zip((*self._links, self._ball), self._rest, strict=True):
            body.position = pos
            body.angle = 0.0
            body.velocity = (0.0, 0.0)
            body.angular_velocity = 0.0
            body.force = (0.0, 0.0)
            body.torque = 0.0
            pymunk.Body.update_position(body, 0.0)  # clears the bias velocities
        parents = [self._static, *self._links]
        items: list[pymunk.Constraint] = []
        motors = []
        for i in range(N_JOINTS):
            items.append(pymunk.PivotJoint(parents[i], self._links[i], (self.joint_x[i], 0.0)))
            m = pymunk.SimpleMotor(parents[i], self._links[i], 0.0)
            m.max_force = cfg.torque_limits[i]
            motors.append(m)
            items.append(m)
        items.append(pymunk.PivotJoint(self._links[-1], self._ball, (self.joint_x[-1], 0.0)))
        space.add(*items)
        self._constraints = items
        return motors

    def close(self) -> None:
        """Detach everything from the Space, so that pymunk frees it safely in any order."""
        space = getattr(self, "_space", None)
        if space is None:
            return
        if self._constraints:
            space.remove(*self._constraints)
        space.remove(*self._links, self._ball)
        self._constraints = []
        self._space = None

    def __del__(self) -> None:
        with contextlib.suppress(Exception):  # interpreter shutdown: nothing left to free safely
            self.close()

    def _run(self, mids: list[float], finals: list[float], vels: list[float], release: float, trace: bool) -> Outcome:
        from pymunk._chipmunk import lib  # direct calls: the hot loop runs 120 times per movement

        cfg = self.config
        dt = self.dt
        # Steps: release happens between step K and K + 1 (alpha in [0, 1)).
        pos = release * cfg.physics_hz
        K = math.floor(pos)
        alpha = pos - K
        n_steps = K + 1 if alpha > 0.0 else K
        targets = [self._targets(mids[j], finals[j], vels[j], n_steps + 2) for j in range(N_JOINTS)]
        if getattr(self, "_space", None) is None:
            self._build()
        motors = self._reset()
        space, links, ball = self._space, self._links, self._ball
        lb = [b._body for b in links]
        mc = [m._constraint for m in motors]
        bb = ball._body
        get_a, get_w, set_rate = lib.cpBodyGetAngle, lib.cpBodyGetAngularVelocity, lib.cpSimpleMotorSetRate
        get_p, get_v = lib.cpBodyGetPosition, lib.cpBodyGetVelocity
        space.step(0.0)  # pymunk's own checks of the bodies, once; then the C step directly
        step = lib.cpSpaceStep
        sp = space._space
        t0, t1, t2 = targets
        b0, b1, b2 = lb
        m0, m1, m2 = mc
        every = cfg.trace_every
        tr_t: list[float] = []
        tr_j: list[list[tuple[float, float]]] = []
        prev_p = prev_v = None
        cur_p = get_p(bb)
        cur_v = get_v(bb)
        for k in range(n_steps):
            if trace and k % every == 0:
                tr_t.append(k * dt)
                tr_j.append(self._joints(links))
            a0, a1, a2 = get_a(b0), get_a(b1), get_a(b2)
            w0, w1, w2 = get_w(b0), get_w(b1), get_w(b2)
            # Positions integrate before the solve: command the velocity that reaches target k+2 from the
            # angle this step's integration will give. SimpleMotor drives (w_parent - w_child) to rate.
            q0, q1, q2 = a0 + w0 * dt, (a1 - a0) + (w1 - w0) * dt, (a2 - a1) + (w2 - w1) * dt
            set_rate(m0, -(t0[k + 2] - q0) / dt)
            set_rate(m1, -(t1[k + 2] - q1) / dt)
            set_rate(m2, -(t2[k + 2] - q2) / dt)
            step(sp, dt)
            if k >= n_steps - 2:
                prev_p, prev_v = cur_p, cur_v
                cur_p, cur_v = get_p(bb), get_v(bb)
        if alpha > 0.0:
            px = prev_p.x + alpha * (cur_p.x - prev_p.x)
            py = prev_p.y + alpha * (cur_p.y - prev_p.y)
            vx = prev_v.x + alpha * (cur_v.x - prev_v.x)
            vy = prev_v.y + alpha * (cur_v.y - prev_v.y)
        else:
            px, py, vx, vy = cur_p.x, cur_p.y, cur_v.x, cur_v.y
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
