"""The former home of :mod:`.factory`, :mod:`.rebuild`, :mod:`.provenance`, :mod:`.benchmark` and
:func:`.world.factory_world` (it held all six jobs), kept only as their names for the modules that still import
it here (``sgim_repro/archive/verify.py``, ``archive/trust.py``, ``viewers/rerun_sink.py``, being rewritten
elsewhere). New code imports from those modules; delete this one when nothing imports it.
"""

from __future__ import annotations

from .benchmark import random_policy_benchmark
from .factory import (
    BUILTIN,
    ENV_EXPECT,
    EnvError,
    build_env,
    check_environment,
    env_spec,
    is_builtin,
    is_env_spec,
    load_factory,
    make_env,
)
from .provenance import env_config, provenance
from .rebuild import rebuild_env, rebuild_recipe

__all__ = [
    "BUILTIN",
    "ENV_EXPECT",
    "EnvError",
    "build_env",
    "check_environment",
    "env_config",
    "env_spec",
    "is_builtin",
    "is_env_spec",
    "load_factory",
    "make_env",
    "provenance",
    "random_policy_benchmark",
    "rebuild_env",
    "rebuild_recipe",
]
