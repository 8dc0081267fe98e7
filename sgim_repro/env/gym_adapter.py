"""Any Gymnasium environment with a continuous action space, as an :class:`~sgim_repro.env.base.Environment`.

Install with ``pip install 'sgim-repro[gymnasium]'``; ``gymnasium`` is imported only when an adapter is built.

**Policy** (open loop, shape ``(knots * action_dim,)``, in ``[-1, 1]``): ``knots`` key actions, knot-major
(``policy[k * action_dim + d]`` is knot ``k`` of flattened action dimension ``d``). Each value is mapped
affinely to the action space's bounds (``-1`` -> ``low``, ``+1`` -> ``high``); the knots sit at evenly
spaced steps ``k * (horizon - 1) / (knots - 1)`` and are interpolated over the ``horizon`` steps,
linearly or by a natural cubic spline (clipped to the bounds); one knot is a constant action. The
movement stops early if the episode terminates or is truncated.

**Outcome** (one outcome space, default name ``"final"``): read from the *final* observation, either by
indices into the flattened observation (bounds default to the observation space's, which must then be
finite) or by a user function ``obs -> sequence of floats`` (bounds required). A function is recorded in
:attr:`GymEnvironment.config` by its import path ``module:name``, so keep it a module-level function.

**Seeding** (Gymnasium's contract: all of an env's randomness flows from ``reset(seed=...)``): every
movement starts with ``reset(seed=s)``, so movements never depend on each other or their order.
With ``deterministic=True``, ``s`` is the fixed ``seed`` (default 0) and the outcome is a function of the
policy alone. With ``deterministic=False`` (the default: most envs draw their start state at reset),
``s`` is drawn from the generator passed to ``execute`` (in a run, its ``"environment"`` generator), so a
run is reproducible from its seed; without a generator, ``s`` is the fixed ``seed``. ``s`` is reported in
``Outcome.info["reset_seed"]``.

Example::

    env = make(id="Pendulum-v1", knots=3, horizon=50, outcome=(0, 1), low=(-1, -1), high=(1, 1))
    env.execute(np.zeros(env.policy_dim), np.random.default_rng(0)).value  # (cos theta, sin theta)
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from .base import Outcome, OutcomeSpace, check_policy

INSTALL = "pip install 'sgim-repro[gymnasium]'"
INTERPOLATIONS = ("linear", "cubic")
_SEED_BOUND = 2**32  # reset seeds are drawn uniformly in [0, 2**32)


def _gymnasium() -> Any:
    """The gymnasium module, or an ImportError naming the install line."""
    try:
        return importlib.import_module("gymnasium")
    except ImportError as exc:
        raise ImportError(
            f"the Gymnasium adapter needs the optional dependency gymnasium ({exc}); install it with:\n  {INSTALL}"
        ) from None


def knot_weights(knots: int, horizon: int, interpolation: str = "linear") -> np.ndarray:
    """Interpolation weights, shape ``(horizon, knots)``: step ``t``'s action is ``weights[t] @ knot_values``.

    Knot ``k`` sits at step ``k * (horizon - 1) / (knots - 1)`` (one knot: a constant action). Linear
    weights are the hat functions (each row sums to 1, within ``[0, 1]``); cubic ones are those of the
    natural cubic spline through the knots (rows sum to 1, but may overshoot: callers clip).

    Raises:
        ValueError: ``knots`` < 1, ``horizon`` < ``knots``, or an unknown interpolation.
    """
    if interpolation not in INTERPOLATIONS:
        raise ValueError(f"interpolation must be one of {', '.join(INTERPOLATIONS)}, got {interpolation!r}")
    if not (isinstance(knots, int) and not isinstance(knots, bool) and knots >= 1):
        raise ValueError(f"knots must be an integer >= 1, got {knots!r}")
    if not (isinstance(horizon, int) and not isinstance(horizon, bool) and horizon >= knots):
        raise ValueError(f"horizon must be an integer >= knots ({knots}), got {horizon!r}")
    if knots == 1:
        return np.ones((horizon, 1))
    at = np.linspace(0.0, horizon - 1.0, knots)
    t = np.arange(horizon, dtype=np.float64)
    eye = np.eye(knots)
    if interpolation == "linear" or knots == 2:  # a natural cubic spline through two points is the line
        return np.stack([np.interp(t, at, eye[k]) for k in range(knots)], axis=1)
    from scipy.interpolate import CubicSpline

    return CubicSpline(at, eye, bc_type="natural")(t)


def _import_path(fn: Callable) -> str:
    return f"{getattr(fn, '__module__', '?')}:{getattr(fn, '__qualname__', repr(fn))}"


def _resolve(path: str) -> Callable:
    module, sep, attr = path.partition(":")
    if not sep or not module or not attr:
        raise ValueError(f"an outcome function path must read 'module:function', got {path!r}")
    obj: Any = importlib.import_module(module)
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ValueError(
                f"outcome function {path!r}: {module!r} has no attribute {attr!r} (use a module-level function)"
            )
        obj = getattr(obj, part)
    if not callable(obj):
        raise ValueError(f"{path!r} is not callable")
    return obj


class GymEnvironment:
    """A Gymnasium env behind an open-loop knot policy (implements :class:`~sgim_repro.env.base.Environment`).

    The gym env is made once (:meth:`close` releases it) and reset at the start of every movement.

    Args:
        id: a registered Gymnasium id (``"MountainCarContinuous-v0"``) or ``"module:Env"``.
        knots: key actions per movement (see the module docstring for the policy layout).
        horizon: steps per movement (at most the env's ``max_episode_steps``; raise that by
            ``make_kwargs={"max_episode_steps": n}``).
        outcome: indices into the flattened final observation, or a function ``obs -> floats`` (or its
            ``"module:function"`` path).
        low, high: outcome bounds, one per outcome dimension (default with indices: the observation
            space's bounds at those indices).
        labels: outcome dimension names (default ``obs[i]`` for indices, ``y0, y1, ...`` for a function).
        outcome_name: the outcome space's name.
        interpolation: ``"linear"`` or ``"cubic"`` (natural cubic spline, clipped to the action bounds).
        deterministic: reset every movement with the fixed ``seed`` (True) or a seed drawn from the
            generator given to :meth:`execute` (False).
        seed: the fixed reset seed (a non-negative integer).
        make_kwargs: keyword arguments of ``gymnasium.make`` (JSON-able values).
        name: the environment's name (default ``gym:<id>``).

    Raises:
        ImportError: gymnasium is not installed (the message names the install line).
        ValueError: a discrete or unbounded action space, a bad knot count or horizon, outcome indices
            out of range, bounds of the wrong length or non-finite, or an unknown interpolation.
    """

    def __init__(
        self,
        id: str,
        *,
        knots: int = 3,
        horizon: int = 100,
        outcome: Sequence[int] | Callable[[Any], Sequence[float]] | str = (0,),
        low: Sequence[float] | None = None,
        high: Sequence[float] | None = None,
        labels: Sequence[str] | None = None,
        outcome_name: str = "final",
        interpolation: str = "linear",
        deterministic: bool = False,
        seed: int = 0,
        make_kwargs: Mapping[str, Any] | None = None,
        name: str | None = None,
    ) -> None:
        gym = _gymnasium()
        if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        self.weights = knot_weights(knots, horizon, interpolation)
        kwargs = dict(make_kwargs or {})
        self._env = env = gym.make(id, **kwargs)
        try:
            self._check_actions(gym, id, horizon)
            self.space = self._outcome_space(gym, id, outcome, low=low, high=high, labels=labels, name=outcome_name)
        except BaseException:
            env.close()
            raise
        self.knots, self.horizon = knots, horizon
        self.policy_dim = knots * self.action_dim
        self.deterministic, self.seed = bool(deterministic), seed
        self.spaces = (self.space,)
        self.name = name or f"gym:{id}"
        self.config: dict[str, Any] = {
            "id": id,
            "make_kwargs": kwargs,
            "knots": knots,
            "horizon": horizon,
            "interpolation": interpolation,
            "outcome": self._outcome_path if self._outcome_path is not None else list(self.indices),
            "outcome_name": outcome_name,
            "labels": list(self.space.labels),
            "low": list(self.space.low),
            "high": list(self.space.high),
            "deterministic": deterministic,
            "seed": seed,
            "gymnasium": str(gym.__version__),  # a release may change an env's dynamics
        }

    def _check_actions(self, gym: Any, id: str, horizon: int) -> None:
        """Refuse a non-Box or unbounded action space and a horizon past the time limit; keep the action bounds."""
        env = self._env
        act = env.action_space
        if not isinstance(act, gym.spaces.Box):
            raise ValueError(
                f"{id} has the action space {act}; the Gymnasium adapter needs a continuous (Box) action space"
            )
        if not (np.all(np.isfinite(act.low)) and np.all(np.isfinite(act.high))):
            raise ValueError(
                f"{id} has the unbounded action space {act}; the Gymnasium adapter maps policies onto the "
                "action bounds, so every bound must be finite (wrap the env, e.g. in gymnasium.wrappers.RescaleAction)"
            )
        limit = env.spec.max_episode_steps if env.spec is not None else None
        if limit is not None and horizon > limit:
            raise ValueError(
                f"horizon {horizon} exceeds {id}'s max_episode_steps ({limit}): shorten the horizon or pass "
                f"make_kwargs={{'max_episode_steps': {horizon}}}"
            )
        self.action_shape: tuple[int, ...] = tuple(act.shape)
        self.action_dim = math.prod(self.action_shape)
        self.action_dtype = act.dtype
        self.action_low = np.asarray(act.low, dtype=np.float64).reshape(-1)
        self.action_high = np.asarray(act.high, dtype=np.float64).reshape(-1)

    def _outcome_space(
        self,
        gym: Any,
        id: str,
        outcome: Any,
        *,
        low: Sequence[float] | None,
        high: Sequence[float] | None,
        labels: Sequence[str] | None,
        name: str,
    ) -> OutcomeSpace:
        """The outcome space; sets how the outcome is read (``_read``) and recorded (``indices``, ``_outcome_path``)."""
        self._outcome_path: str | None = None
        self.indices: tuple[int, ...] = ()
        obs_space = self._env.observation_space
        if callable(outcome) or isinstance(outcome, str):
            fn = _resolve(outcome) if isinstance(outcome, str) else outcome
            self._outcome_path = outcome if isinstance(outcome, str) else _import_path(fn)
            self._read = fn
            if low is None or high is None:
                raise ValueError("an outcome function needs its bounds: pass low and high")
            dim = len(low)
            labels = tuple(labels) if labels is not None else tuple(f"y{i}" for i in range(dim))
        else:
            idx = tuple(int(i) for i in outcome)
            if not idx:
                raise ValueError("outcome needs at least one observation index")
            try:
                flat_dim = gym.spaces.flatdim(obs_space)
            except (NotImplementedError, ValueError, TypeError):
                raise ValueError(
                    f"{id}'s observation space {obs_space} cannot be flattened: pass an outcome function"
                ) from None
            bad = [i for i in idx if not 0 <= i < flat_dim]
            if bad:
                raise ValueError(
                    f"outcome indices {bad} are out of range: {id}'s flattened observation has {flat_dim} values"
                )
            self.indices = idx
            pick = np.asarray(idx)
            if isinstance(obs_space, gym.spaces.Box):
                self._read = lambda obs: np.asarray(obs, dtype=np.float64).reshape(-1)[pick]
            else:
                self._read = lambda obs: np.asarray(gym.spaces.flatten(obs_space, obs), dtype=np.float64)[pick]
            if low is None or high is None:
                if not isinstance(obs_space, gym.spaces.Box):
                    raise ValueError(
                        f"{id}'s observation space {obs_space} has no bounds to default to: pass low and high"
                    )
                olo = np.asarray(obs_space.low, dtype=np.float64).reshape(-1)[pick]
                ohi = np.asarray(obs_space.high, dtype=np.float64).reshape(-1)[pick]
                inf = [i for i, a, b in zip(idx, olo, ohi, strict=True) if not (math.isfinite(a) and math.isfinite(b))]
                if inf:
                    raise ValueError(
                        f"{id}'s observation is unbounded at indices {inf} ({obs_space}): pass low and high"
                    )
                low = olo.tolist() if low is None else low
                high = ohi.tolist() if high is None else high
            labels = tuple(labels) if labels is not None else tuple(f"obs[{i}]" for i in idx)
        lo, hi = tuple(float(v) for v in low), tuple(float(v) for v in high)
        if not (len(lo) == len(hi) == len(labels)):
            raise ValueError(f"the outcome has {len(labels)} dimensions; low has {len(lo)} values, high {len(hi)}")
        if not all(math.isfinite(v) for v in lo + hi):
            raise ValueError(f"outcome bounds must be finite, got low={lo}, high={hi}")
        return OutcomeSpace(name, tuple(str(s) for s in labels), lo, hi)

    # ----- one movement ------------------------------------------------------------------------------
    def actions(self, policy: np.ndarray) -> np.ndarray:
        """The action sequence of ``policy``, shape ``(horizon, *action_shape)``, in the action dtype.

        Raises:
            PolicyError: a policy of the wrong shape, non-finite or outside ``[-1, 1]``.
        """
        p = np.asarray(check_policy(policy, self.policy_dim), dtype=np.float64).reshape(self.knots, self.action_dim)
        values = self.action_low + (p + 1.0) * 0.5 * (self.action_high - self.action_low)
        a = np.clip(self.weights @ values, self.action_low, self.action_high)
        return a.astype(self.action_dtype).reshape(self.horizon, *self.action_shape)

    def reset_seed(self, rng: np.random.Generator | None) -> int:
        """The seed of the next movement's ``reset``: fixed, or one draw from ``rng`` (see the module docstring)."""
        if self.deterministic or rng is None:
            return self.seed
        return int(rng.integers(_SEED_BOUND))

    def execute(self, policy: np.ndarray, rng: np.random.Generator | None = None, *, trace: bool = False) -> Outcome:
        """Run ``policy`` (shape (policy_dim,), in [-1, 1]) open loop from a fresh reset; read the final observation.

        ``info`` holds ``steps`` (taken; fewer than ``horizon`` if the episode ended), ``return`` (the sum
        of rewards), ``terminated``, ``truncated`` and ``reset_seed``. No trace is drawn (``trace`` is ignored).

        Raises:
            PolicyError: a bad policy.
            ValueError: the outcome function or observation gave a non-finite value or the wrong dimension.
        """
        actions = self.actions(policy)
        seed = self.reset_seed(rng)
        env = self._env
        obs, _ = env.reset(seed=seed)
        total, steps, terminated, truncated = 0.0, 0, False, False
        for a in actions:
            obs, reward, terminated, truncated, _ = env.step(a)
            total += float(reward)
            steps += 1
            if terminated or truncated:
                break
        value = tuple(float(v) for v in self._read(obs))
        if len(value) != self.space.dim or not all(math.isfinite(v) for v in value):
            raise ValueError(
                f"{self.config['id']}: the outcome read from the final observation is {value}; "
                f"expected {self.space.dim} finite values ({', '.join(self.space.labels)})"
            )
        info = {
            "steps": steps,
            "return": total,
            "terminated": bool(terminated),
            "truncated": bool(truncated),
            "reset_seed": seed,
        }
        return Outcome(self.space.name, value, info)

    @property
    def gym_env(self) -> Any:
        """The Gymnasium env (with the wrappers ``gymnasium.make`` adds), made once, reset per movement."""
        return self._env

    def close(self) -> None:
        """Close the gym env (a closed adapter can no longer execute)."""
        self._env.close()

    def __enter__(self) -> GymEnvironment:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __getstate__(self) -> dict[str, Any]:
        """Pickle by config: the gym env is re-made from it on unpickling."""
        return {"config": self.config, "name": self.name}

    def __setstate__(self, state: dict[str, Any]) -> None:
        cfg = dict(state["config"])
        cfg.pop("gymnasium")
        self.__init__(cfg.pop("id"), name=state["name"], **cfg)

    def __repr__(self) -> str:
        c = self.config
        return f"GymEnvironment({c['id']!r}, knots={c['knots']}, horizon={c['horizon']}, outcome={c['outcome']!r})"


def make(**options: Any) -> GymEnvironment:
    """A :class:`GymEnvironment` from keyword options (the ``module:factory`` entry point).

    Example: ``make(id="Pendulum-v1", knots=3, horizon=50, outcome=(0, 1), low=(-1, -1), high=(1, 1))``.
    """
    if "id" not in options:
        raise ValueError("make needs id=<a Gymnasium environment id>, e.g. make(id='MountainCarContinuous-v0')")
    env_id = options.pop("id")
    return GymEnvironment(env_id, **options)


def mountain_car(
    knots: int = 5, horizon: int = 200, interpolation: str = "linear", deterministic: bool = False
) -> GymEnvironment:
    """``MountainCarContinuous-v0``: 5 knots of the engine force over 200 steps; outcome, the car's final state.

    Policy: 5 values, the force (-1..1) at steps 0, 49.75, 99.5, 149.25 and 199, linearly interpolated.
    Outcome ``final``: ``position`` (m, -1.2 .. 0.6; the flag is at 0.45, reaching it ends the episode) and
    ``velocity`` (m/step, -0.07 .. 0.07), the observation space's own bounds. The start position is
    uniform in [-0.6, -0.4], drawn at reset: so the world is noisy unless ``deterministic``.

    Run it: ``sgim-repro run -a sagg-riac --env sgim_repro.env.gym_adapter:mountain_car --movements 2000``.
    """
    return GymEnvironment(
        "MountainCarContinuous-v0",
        knots=knots,
        horizon=horizon,
        outcome=(0, 1),
        labels=("position", "velocity"),
        interpolation=interpolation,
        deterministic=deterministic,
        name="mountain-car",
    )


def pendulum_state(obs: np.ndarray) -> tuple[float, float]:
    """Pendulum-v1's observation ``(cos theta, sin theta, theta_dot)`` as ``(theta (rad, 0 = upright), theta_dot (rad/s))``."""
    return (math.atan2(float(obs[1]), float(obs[0])), float(obs[2]))


def pendulum(knots: int = 4, horizon: int = 100, deterministic: bool = False) -> GymEnvironment:
    """``Pendulum-v1``: 4 knots of the torque over 100 steps; outcome, the final angle and angular velocity.

    An example of an outcome function (:func:`pendulum_state`): ``angle`` (rad, -pi .. pi, 0 upright) and
    ``angular_velocity`` (rad/s, -8 .. 8). The start angle and velocity are drawn at reset.
    """
    return GymEnvironment(
        "Pendulum-v1",
        knots=knots,
        horizon=horizon,
        outcome=pendulum_state,
        low=(-math.pi, -8.0),
        high=(math.pi, 8.0),
        labels=("angle", "angular_velocity"),
        deterministic=deterministic,
        name="pendulum",
    )
