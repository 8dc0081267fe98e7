"""``sgim-repro env check``: the contract of any environment (:mod:`.contract_check`), then, for the tabletop
arm, its own required properties (:mod:`.tabletop_check`), as one :class:`EnvCheck`."""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from ..config import to_dict
from ..fingerprint import platform_fingerprint
from .check_report import CheckLine, CheckReport
from .contract_check import ContractConfig, check_contract
from .factory import build_env
from .tabletop import TabletopConfig
from .tabletop_check import CheckConfig, check_tabletop

if TYPE_CHECKING:
    from ..experiment import RunConfig


@dataclass
class EnvCheck:
    """The checks of one environment: the ``contract`` section, then (tabletop) the ``tabletop`` one.

    Attributes:
        env: its name or import path.
        options: what it was built from (factory keyword arguments, or the built-in config's fields).
        sections: section name -> report, in order.
    """

    env: str
    options: dict[str, Any]
    sections: dict[str, CheckReport]

    @property
    def ok(self) -> bool:
        """No check failed (warnings allowed)."""
        return all(r.ok for r in self.sections.values())

    @property
    def lines(self) -> list[CheckLine]:
        """Every check, in order."""
        return [line for r in self.sections.values() for line in r.lines]

    def _merged(self, attr: str) -> dict[str, str]:
        out: dict[str, str] = {}
        for sec, r in self.sections.items():
            for k, v in getattr(r, attr).items():
                out[k if k not in out else f"{sec}.{k}"] = v
        return out

    @property
    def failures(self) -> dict[str, str]:
        """Check name -> reason, over all sections (a repeated name is prefixed by its section)."""
        return self._merged("failures")

    @property
    def warnings(self) -> dict[str, str]:
        """As :attr:`failures`, for warnings."""
        return self._merged("warnings")

    def as_json(self) -> dict[str, Any]:
        """One JSON-able object: ``env``, ``options``, ``ok``, ``failures``, ``warnings``, ``checks`` (the
        lines as objects), ``contract`` (its measured values), ``platform``, and the ``tabletop`` section's
        values at the top level (as ``env check --json`` gave them before it checked any environment)."""
        extra = self.sections.get("tabletop")
        return {
            **(extra.values if extra is not None else {}),
            "env": self.env,
            "options": self.options,
            "ok": self.ok,
            "failures": self.failures,
            "warnings": self.warnings,
            "checks": [vars(line) for line in self.lines],
            "contract": self.sections["contract"].values,
            "platform": platform_fingerprint(),
        }


def check_env(
    cfg: RunConfig,
    *,
    contract: ContractConfig | None = None,
    tabletop: CheckConfig | None = None,
    subprocess_check: bool = True,
    progress=None,
) -> EnvCheck:
    """Check the environment ``cfg.env`` names (with ``cfg.env_options``, or ``cfg.tabletop`` / ``cfg.reach``):
    :func:`check_contract`, then for the tabletop arm :func:`check_tabletop` on its world (``cfg.world``; its
    own fresh-process comparison only for the default arm, which is what it rebuilds).

    Raises:
        EnvError: an import path that cannot be imported or whose factory raises.
        ConfigError: a bad built-in config.
    """
    spec = cfg.env
    world = None
    if spec == "tabletop":
        options = to_dict(cfg.tabletop)
        from .world import tabletop_world

        world = tabletop_world(cfg.tabletop, cfg.world, progress=progress)
        env, teachers = world.env, world.teachers
    elif spec == "reach":
        options = to_dict(cfg.reach)
        env, teachers = build_env(spec, options), ()
    else:
        options = dict(cfg.env_options)
        env, teachers = build_env(spec, options), None
    sections = {
        "contract": check_contract(
            env, spec=spec, options=options, teachers=teachers, cfg=contract, subprocess_check=subprocess_check
        )
    }
    if world is not None:
        own = subprocess_check and cfg.tabletop == TabletopConfig()
        sections["tabletop"] = check_tabletop(world, tabletop, subprocess_check=own)
    return EnvCheck(spec, json.loads(json.dumps(options, default=repr)), sections)
