"""Environments by name or import path: ``tabletop``, ``reach`` or ``PACKAGE.MODULE:FACTORY``.

A factory is any callable that returns an object implementing :class:`~sgim_repro.env.base.Environment`;
it is called with the run's ``env_options`` as keyword arguments. What it may also provide, each optional:

* ``teachers``: a sequence of objects implementing :class:`~sgim_repro.env.base.Teacher`. Teacher ``n`` is
  ``teachers[n - 1]``; the social algorithms (those declared ``social`` in :mod:`sgim_repro.algorithms`)
  run over however many there are, and are refused when there are none.
* ``benchmark(rng, n)``: the evaluation points, a mapping from outcome type to a sequence of points (each
  a sequence of ``dim`` numbers in that subspace's units, inside its bounds), drawn from ``rng`` (the world
  seed's ``benchmark`` generator); ``n`` is ``WorldConfig.benchmark_size``. Without it, the benchmark is
  built from random policies under the world seed (:func:`random_policy_benchmark`).
* ``config``: a JSON-able dict (or a config dataclass) that describes the environment; it is recorded in
  the archive's ``environment`` metadata and compared by ``verify``.

A module given by import path is imported as usual; if Python cannot find it, the current folder is added
at the end of ``sys.path`` and the import tried again (so ``--env toy_env:make`` finds ``./toy_env.py``
without shadowing an installed package).
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import importlib.metadata
import math
import os
import re
import sys
import weakref
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from ..config import config_hash, from_dict, to_dict
from ..seeding import generator
from .base import Environment, OutcomeSpace, Teacher, space_by_name

#: The environments that ship with sgim-repro.
BUILTIN = ("tabletop", "reach")
_SPEC = re.compile(r"^[A-Za-z_]\w*(\.[A-Za-z_]\w*)*:[A-Za-z_]\w*(\.[A-Za-z_]\w*)*$")
ENV_EXPECT = "tabletop, reach, or an import path PACKAGE.MODULE:FACTORY (e.g. toy_env:make)"


class EnvError(ValueError):
    """An environment that cannot be found, built, or does not implement the protocol."""


def is_env_spec(value: Any) -> bool:
    """Whether ``value`` names a built-in environment or has the form ``MODULE:FACTORY``."""
    return isinstance(value, str) and (value in BUILTIN or bool(_SPEC.match(value)))


def is_builtin(spec: str) -> bool:
    """Whether ``spec`` is one of :data:`BUILTIN`."""
    return spec in BUILTIN


def _import(module: str, spec: str):
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name is None or not (module == exc.name or module.startswith(exc.name + ".")):
            raise EnvError(f"environment {spec!r}: importing {module!r} failed: {exc}") from None
        cwd = os.getcwd()
        if cwd in sys.path:
            raise EnvError(
                f"environment {spec!r}: no module named {exc.name!r} (looked on sys.path and in {cwd}); "
                "run from the folder that holds it or add that folder to PYTHONPATH"
            ) from None
        sys.path.append(cwd)
        return _import(module, spec)
    except SystemExit as exc:  # user code that exits must not make the command look done
        raise EnvError(f"environment {spec!r}: importing {module!r} called sys.exit({exc.code!r})") from None
    except Exception as exc:  # user code: any error is named (--debug shows its traceback)
        raise EnvError(f"environment {spec!r}: importing {module!r} raised {type(exc).__name__}: {exc}") from exc


def load_factory(spec: str) -> Callable[..., Any]:
    """The factory named by ``MODULE:FACTORY`` (``FACTORY`` may be dotted: ``module:Class.method``).

    Raises:
        EnvError: a malformed path, a module that cannot be imported, a missing or non-callable factory.
    """
    if not _SPEC.match(spec):
        raise EnvError(f"environment {spec!r}: expected {ENV_EXPECT}")
    module, _, attr = spec.partition(":")
    obj: Any = _import(module, spec)
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise EnvError(f"environment {spec!r}: module {module!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    if not callable(obj):
        raise EnvError(f"environment {spec!r}: {attr!r} is not callable (a factory returning an Environment)")
    return obj


def check_environment(env: Any, spec: str) -> Environment:
    """Check that ``env`` has the attributes of the :class:`Environment` protocol; return it.

    Raises:
        EnvError: naming the missing or malformed attribute.
    """
    missing = [a for a in ("name", "policy_dim", "spaces", "deterministic", "execute") if not hasattr(env, a)]
    if missing:
        raise EnvError(
            f"environment {spec!r}: the factory returned {type(env).__name__}, which lacks {', '.join(missing)} "
            "(see sgim_repro.env.base.Environment)"
        )
    if not isinstance(env.policy_dim, int) or isinstance(env.policy_dim, bool) or env.policy_dim < 1:
        raise EnvError(f"environment {spec!r}: policy_dim = {env.policy_dim!r}, expected an integer >= 1")
    spaces = tuple(env.spaces)
    if not spaces or not all(isinstance(s, OutcomeSpace) for s in spaces):
        raise EnvError(f"environment {spec!r}: spaces must be a non-empty tuple of OutcomeSpace")
    if len({s.name for s in spaces}) != len(spaces):
        raise EnvError(f"environment {spec!r}: outcome space names repeat: {[s.name for s in spaces]}")
    if len({s.dim for s in spaces}) != 1:
        raise EnvError(f"environment {spec!r}: every outcome space must have the same dimension (base.Environment)")
    if not isinstance(env.deterministic, bool):
        raise EnvError(f"environment {spec!r}: deterministic = {env.deterministic!r}, expected True or False")
    if not callable(env.execute):
        raise EnvError(f"environment {spec!r}: execute is not callable")
    return env


def build_env(spec: str, options: Mapping[str, Any] | None = None) -> Any:
    """The environment named by ``spec``, not yet checked against the protocol.

    ``tabletop`` and ``reach``: ``options`` are the fields of :class:`TabletopConfig` / ``ReachConfig``
    (as :func:`~sgim_repro.config.to_dict` gives them). An import path: the factory's keyword arguments.

    Raises:
        EnvError: the factory cannot be found or raises.
        ConfigError: a bad built-in config.
    """
    options = dict(options or {})
    if spec == "tabletop":
        from .tabletop import TabletopArm, TabletopConfig

        return TabletopArm(from_dict(TabletopConfig, options, source="tabletop"))
    if spec == "reach":
        from .reach import ReachConfig, ReachingArm

        return ReachingArm(from_dict(ReachConfig, options, source="reach"))
    factory = load_factory(spec)
    try:
        env = factory(**dict(options))
    except SystemExit as exc:
        raise EnvError(f"environment {spec!r}: the factory called sys.exit({exc.code!r})") from None
    except Exception as exc:  # user code: any error is named
        raise EnvError(f"environment {spec!r}: the factory raised {type(exc).__name__}: {exc}") from exc
    _remember(env, spec, options)
    return env


def make_env(spec: str, options: Mapping[str, Any] | None = None) -> Environment:
    """:func:`build_env`, then :func:`check_environment` on what it returns.

    Raises:
        EnvError: see :func:`load_factory` and :func:`check_environment`; also a factory that raises.
    """
    return check_environment(build_env(spec, options), spec)


# ----- rebuilding an environment in another process ---------------------------------------------------
#: id(env) -> (a reference to env, spec, options) of every environment an import path built in this process
_BUILT: dict[int, tuple[Callable[[], Any], str, dict[str, Any]]] = {}


def _remember(env: Any, spec: str, options: dict[str, Any]) -> None:
    key = id(env)
    try:
        ref: Callable[[], Any] = weakref.ref(env)
        weakref.finalize(env, _BUILT.pop, key, None)
    except TypeError:  # no weak references to it (__slots__): keep it alive, so that its id stays its own
        ref = functools.partial(lambda e: e, env)
    _BUILT[key] = (ref, spec, dict(options))


def env_spec(env: Any) -> tuple[str, dict[str, Any]] | None:
    """``(spec, options)`` that :func:`build_env` rebuilds ``env`` from, or None when nothing says.

    Known for an environment built by :func:`build_env` from an import path in this process (remembered by
    identity), and for the built-in arms (``tabletop``: a :class:`~.tabletop.TabletopArm` with the learner's
    body; ``reach``: a :class:`~.reach.ReachingArm`; their options are their config's fields).
    """
    hit = _BUILT.get(id(env))
    if hit is not None and hit[0]() is env:
        return hit[1], dict(hit[2])
    tabletop = sys.modules.get(__package__ + ".tabletop")  # never imported here: pymunk is slow to import
    if tabletop is not None and type(env) is tabletop.TabletopArm and env.body == tabletop.LEARNER_BODY:
        return "tabletop", to_dict(env.config)
    reach = sys.modules.get(__package__ + ".reach")
    if reach is not None and type(env) is reach.ReachingArm:
        return "reach", to_dict(env.config)
    return None


def rebuild_recipe(spec: str, options: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """What another process needs to build the same environment (:func:`rebuild_env` there): ``spec``,
    ``options``, and this process's ``sys.path`` and working folder (so that a module found through them,
    such as ``./toy_env.py``, is found there too). Picklable; every key is a builtin type."""
    return {"spec": spec, "options": dict(options or {}), "path": list(sys.path), "cwd": os.getcwd()}


def rebuild_env(recipe: Mapping[str, Any]) -> Any:
    """The other process's side of :func:`rebuild_recipe`: take the parent's ``sys.path`` and working folder
    (this process is the environment's from now on), then :func:`build_env`.

    Raises:
        EnvError, ConfigError: as :func:`build_env`; OSError: the working folder is gone.
    """
    sys.path[:] = list(recipe["path"])
    if os.getcwd() != recipe["cwd"]:
        os.chdir(recipe["cwd"])
    return build_env(recipe["spec"], recipe["options"])


def env_config(env: Any) -> dict | None:
    """An environment's self-description (its ``config``) as a JSON-able dict, or None."""
    cfg = getattr(env, "config", None)
    if cfg is None:
        return None
    if hasattr(cfg, "__dataclass_fields__"):
        return to_dict(cfg)
    if isinstance(cfg, Mapping):
        return {str(k): v for k, v in cfg.items()}
    return {"repr": repr(cfg)}


@functools.cache
def _packages_distributions() -> Mapping[str, list[str]]:
    """:func:`importlib.metadata.packages_distributions`, once per process (it reads every installed
    distribution's file list: 0.1 to 0.7 s)."""
    return importlib.metadata.packages_distributions()


def provenance(spec: str, options: Mapping[str, Any], env: Any) -> dict[str, str]:
    """What names a factory-built environment (archived as MCAP metadata ``environment``; all values text).

    Keys: ``factory`` (the import path), ``options`` (JSON), ``module_sha256`` (of the module's source
    file, or ``unknown``), ``distribution`` and ``version`` (of the installed distribution that provides
    the module, else the module's ``__version__``, else ``none``), ``config`` (JSON of :func:`env_config`).
    """
    from ..config import canonical_json

    module = sys.modules.get(spec.partition(":")[0])
    src = getattr(module, "__file__", None)
    try:
        with open(src, "rb") as f:  # type: ignore[arg-type]
            sha = hashlib.sha256(f.read()).hexdigest()
    except (OSError, TypeError):
        sha = "unknown"
    top = spec.partition(":")[0].split(".")[0]
    dists = _packages_distributions().get(top, [])
    if dists:
        dist, version = dists[0], importlib.metadata.version(dists[0])
    else:
        dist, version = "none", str(getattr(module, "__version__", "none"))
    return {
        "factory": spec,
        "options": canonical_json(dict(options)),
        "module_sha256": sha,
        "distribution": dist,
        "version": version,
        "config": canonical_json(env_config(env)),
    }


# ----- benchmark and world of a factory-built environment -----------------------------------------------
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


def _factory_benchmark(env: Any, n: int, world_seed: int, spec: str) -> dict[str, tuple[tuple[float, ...], ...]]:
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


def factory_world(spec: str, options: Mapping[str, Any], wcfg: Any):
    """The :class:`~sgim_repro.env.world.World` of a factory-built environment (teachers optional)."""
    from .world import World

    env = make_env(spec, options)
    teachers = tuple(getattr(env, "teachers", ()) or ())
    for i, t in enumerate(teachers, 1):
        if not isinstance(t, Teacher):
            raise EnvError(
                f"environment {spec!r}: teacher {i} ({type(t).__name__}) lacks name or answer(request, rng) "
                "(see sgim_repro.env.base.Teacher)"
            )
    if callable(getattr(env, "benchmark", None)):
        bench = _factory_benchmark(env, wcfg.benchmark_size, wcfg.world_seed, spec)
        source = "factory"
    else:
        bench = random_policy_benchmark(env, wcfg.benchmark_size, wcfg.random_benchmark_policies, wcfg.world_seed)
        source = "random policies"
    prov = provenance(spec, options, env)
    key = config_hash({"env": spec, "options": prov["options"], "env_config": prov["config"], "world": to_dict(wcfg)})
    # The data hash also names the code that makes the world (the module's source and version): sgim-repro's
    # own code hash does not cover it, and the run cache keys runs by this hash.
    data = config_hash(
        {
            "benchmark": {k: [list(p) for p in v] for k, v in bench.items()},
            "benchmark_source": source,
            "teachers": [getattr(t, "name", f"teacher-{i}") for i, t in enumerate(teachers, 1)],
            "module_sha256": prov["module_sha256"],
            "version": prov["version"],
        }
    )
    return World(env, teachers, bench, data, key, wcfg)
