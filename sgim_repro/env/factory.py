"""Environments by name or import path: ``tabletop``, ``reach`` or ``PACKAGE.MODULE:FACTORY``, built and
checked against the protocol (and remembered, so that :func:`env_spec` can say what built one).

A factory is any callable that returns an object implementing :class:`~sgim_repro.env.base.Environment`;
it is called with the run's ``env_options`` as keyword arguments. What it may also provide, each optional:

* ``teachers``: a sequence of objects implementing :class:`~sgim_repro.env.base.Teacher`. Teacher ``n`` is
  ``teachers[n - 1]``; the social algorithms (those declared ``social`` in :mod:`sgim_repro.learner.algorithms`)
  run over however many there are, and are refused when there are none.
* ``benchmark(rng, n)``: the evaluation points, a mapping from outcome type to a sequence of points (each
  a sequence of ``dim`` numbers in that subspace's units, inside its bounds), drawn from ``rng`` (the world
  seed's ``benchmark`` generator); ``n`` is ``WorldConfig.benchmark_size``. Without it, the benchmark is
  built from random policies under the world seed (:func:`~.benchmark.random_policy_benchmark`).
* ``config``: a JSON-able dict (or a config dataclass) that describes the environment; it is recorded in
  the archive's ``environment`` metadata (:mod:`.provenance`) and compared by ``verify``.

The world of such an environment (teachers, benchmark, hashes) is :func:`~.world.factory_world`.

A module given by import path is imported as usual; if Python cannot find it, the current folder is added
at the end of ``sys.path`` and the import tried again (so ``--env toy_env:make`` finds ``./toy_env.py``
without shadowing an installed package).
"""

from __future__ import annotations

import functools
import importlib
import os
import re
import sys
import weakref
from collections.abc import Callable, Mapping
from typing import Any

from ..config import from_dict, to_dict
from .base import Environment, OutcomeSpace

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


# ----- what built an environment (for :mod:`.rebuild`) ----------------------------------------------------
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
