"""The benchmark of a factory-built environment: its own (``benchmark(rng, n)``, checked), or one spread over
what random policies reach under the world seed."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..seeding import generator
from .base import Environment, OutcomeSpace, space_by_name
from .factory import EnvError


def random_policy_benchmark(
    env: Environment, n: int, policies: int, world_seed: int
) -> dict[str, tuple[tuple[float, ...], ...]]:
    """Up to ``n`` benchmark points per outcome type, spread over what random policies reach.

    Construction (deterministic from the world seed): ``policies`` uniform random policies from the
    ``benchmark-policies`` generator are executed (noise, if any, from ``benchmark-noise``); per outcome
    type, the outcomes inside its bounds form a cloud; a greedy farthest-point selection in normalised
    coordinates picks ``n`` of them (first the point nearest the cloud's mean, then each time the point
    farthest from those chosen, the lowest index among ties), as the reaching arm's benchmark does. A type
    with fewer than ``n`` distinct points in its cloud keeps them all; a type with none has no benchmark.

    Raises:
        EnvError: no random policy reached inside the bounds of any outcome type.
    """
    rng = generator(world_seed, "benchmark-policies")
    noise = generator(world_seed, "benchmark-noise")
    clouds: dict[str, list[tuple[float, ...]]] = {s.name: [] for s in env.spaces}
    seen: dict[str, set] = {s.name: set() for s in env.spaces}
    spaces = {s.name: s for s in env.spaces}
    for p in rng.uniform(-1.0, 1.0, size=(policies, env.policy_dim)):
        o = env.execute(p, noise)
        s = spaces.get(o.kind)
        v = tuple(float(x) for x in o.value)
        if s is not None and s.contains(v) and v not in seen[o.kind]:
            seen[o.kind].add(v)
            clouds[o.kind].append(v)
    out = {}
    for name, cloud in clouds.items():
        if cloud:
            out[name] = tuple(cloud[i] for i in _farthest(spaces[name], cloud, n))
    if not out:
        raise EnvError(
            f"environment {env.name!r}: none of {policies} random policies reached inside the bounds of an outcome "
            "space, so no benchmark can be built; widen the bounds or give the factory a benchmark(rng, n) method"
        )
    return out


def _farthest(space: OutcomeSpace, cloud: list[tuple[float, ...]], n: int) -> list[int]:
    x = np.asarray([space.normalise(v) for v in cloud], dtype=np.float64)
    mean = np.asarray([math.fsum(col) / len(cloud) for col in x.T.tolist()])
    first = int(np.argmin(((x - mean) ** 2).sum(axis=1)))
    chosen = [first]
    d2 = ((x - x[first]) ** 2).sum(axis=1)
    for _ in range(min(n, len(cloud)) - 1):
        j = int(np.argmax(d2))
        chosen.append(j)
        d2 = np.minimum(d2, ((x - x[j]) ** 2).sum(axis=1))
    return chosen


def own_benchmark(env: Any, n: int, world_seed: int, spec: str) -> dict[str, tuple[tuple[float, ...], ...]]:
    """The environment's own ``benchmark(rng, n)`` (``rng``: the world seed's ``benchmark`` generator), checked.

    Raises:
        EnvError: it raises, exits, or returns anything but a non-empty mapping of declared types to points
            inside their bounds.
    """
    try:
        raw = env.benchmark(generator(world_seed, "benchmark"), n)
    except SystemExit as exc:
        raise EnvError(f"environment {spec!r}: benchmark(rng, n) called sys.exit({exc.code!r})") from None
    except Exception as exc:  # user code: any error is named (--debug shows its traceback)
        raise EnvError(f"environment {spec!r}: benchmark(rng, n) raised {type(exc).__name__}: {exc}") from exc
    if not isinstance(raw, Mapping) or not raw:
        raise EnvError(f"environment {spec!r}: benchmark(rng, n) must return a non-empty mapping type -> points")
    out = {}
    for name, pts in raw.items():
        try:
            space = space_by_name(env.spaces, name)
        except KeyError as exc:
            raise EnvError(f"environment {spec!r}: benchmark: {exc.args[0]}") from None
        pts = tuple(tuple(float(v) for v in p) for p in pts)
        bad = [i for i, p in enumerate(pts) if len(p) != space.dim or not space.contains(p)]
        if bad or not pts:
            raise EnvError(
                f"environment {spec!r}: benchmark {name!r}: point(s) {bad[:5]} are not {space.dim} numbers inside "
                f"the bounds {space.low}..{space.high}"
                if bad
                else f"environment {spec!r}: benchmark {name!r} is empty"
            )
        out[name] = pts
    return out
