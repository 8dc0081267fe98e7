"""The algorithms, each declared once: an :class:`AlgorithmSpec` in a module of this package.

An algorithm is a strategy set for the one learner core (spec §5), plus what the rest of the project needs to
know about it: whether it asks teachers, whether it is one of the paper's nine, its parameters, and how the
figures and the viewer draw it. Everything that enumerates algorithms reads :data:`REGISTRY`: the run config's
check and its documentation, the CLI's help, the canonical order of figures and tables, the one palette
(:mod:`sgim_repro.colours`, read by ``paper_figures/style.py`` and ``viewers/palette.py``) and
docs/parameters.md.

Each module lists its declarations in a module-level tuple ``SPECS``. :mod:`.paper` declares the paper's nine (``random``, ``sagg-riac``, ``mimicry-<n>``, ``emulation-<n>``,
``sgim-acts``) and is imported first; every other module of this package (SGIM-D: :mod:`.sgim_d`) is imported
after it, in name order, when this package is imported. Adding an algorithm is adding one module here (and
its test): docs/extending.md, section 6.

**Parameters.** An algorithm's parameters are a frozen dataclass of :func:`~sgim_repro.config.option` fields
declared with it (``params=``). They are *serialized* as fields of :class:`~sgim_repro.learner.config.
LearnerConfig`, named ``<algorithm>_<field>`` (``sgim-d``'s ``every`` is ``learner.sgim_d_every``), which
LearnerConfig takes from here (:func:`parameter_fields`): SGIM-D's four were ``LearnerConfig`` fields when its
runs were archived, so a config section of their own would change those runs' config dicts, canonical JSON,
config hashes and archive bytes, and ``--set learner.sgim_d_every=...`` would stop working. They are always
sparse (left out of the record at their default), so declaring an algorithm changes no existing run.
"""

from __future__ import annotations

import dataclasses
import importlib
import pkgutil
import typing
from typing import Any

from ...config import ConfigError
from ..strategies import register_strategy
from .spec import PAPER_TEACHERS, AlgorithmSpec, Look

__all__ = [
    "PAPER_TEACHERS",
    "REGISTRY",
    "AlgorithmSpec",
    "Look",
    "expectation",
    "extra_algorithms",
    "is_algorithm",
    "listing",
    "looks",
    "order",
    "paper_algorithms",
    "parameter_fields",
    "resolve",
    "strategies_of",
]


#: Every declared algorithm by name (a family by its prefix), in declaration order: the paper's nine first.
REGISTRY: dict[str, AlgorithmSpec] = {}


def _add(spec: AlgorithmSpec) -> None:
    """Add ``spec`` to :data:`REGISTRY` (and register its own strategy, if it has one).

    Raises:
        ValueError: an empty name, one with whitespace or ending in ``-<digits>``, or a name taken.
    """
    _, sep, tail = spec.name.rpartition("-")
    if not spec.name or any(c.isspace() for c in spec.name) or (sep and tail.isdigit()):
        raise ValueError(f"algorithm name {spec.name!r}: expected a non-empty name without spaces or a -<n> ending")
    if spec.name in REGISTRY:
        raise ValueError(f"algorithm {spec.name!r} is already declared")
    if spec.params is not None and not (
        dataclasses.is_dataclass(spec.params) and spec.params.__dataclass_params__.frozen
    ):
        raise ValueError(f"algorithm {spec.name!r}: params must be a frozen dataclass")
    if spec.strategy is not None:
        register_strategy(spec.name, spec.strategy, social=spec.social, per_teacher=spec.per_teacher, doc=spec.doc)
    REGISTRY[spec.name] = spec


def resolve(name: Any) -> tuple[AlgorithmSpec, int | None] | None:
    """The declaration of algorithm ``name`` and its teacher number (a family member's), or None if unknown."""
    if not isinstance(name, str):
        return None
    spec = REGISTRY.get(name)
    if spec is not None and not spec.per_teacher:
        return spec, None
    base, sep, t = name.rpartition("-")
    spec = REGISTRY.get(base) if sep else None
    if spec is not None and spec.per_teacher and t.isdigit() and int(t) >= 1:
        return spec, int(t)
    return None


def is_algorithm(name: Any) -> bool:
    """Whether ``name`` is an algorithm in some world (``mimicry-7`` is one where there are 7 teachers)."""
    return resolve(name) is not None


def paper_algorithms() -> dict[str, tuple[str, ...]]:
    """The paper's nine in the tabletop world (three teachers), in the paper's order: name -> strategy set."""
    return {
        a: s.strategy_set(PAPER_TEACHERS, resolve(a)[1])
        for s in REGISTRY.values()
        if s.paper
        for a in s.names(PAPER_TEACHERS)
    }


def extra_algorithms() -> dict[str, str]:
    """The declared algorithms beyond the paper's nine (not part of its claims): name -> doc."""
    return {s.name: s.doc for s in REGISTRY.values() if not s.paper and not s.per_teacher}


def _and(names: list[str]) -> str:
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


def expectation() -> str:
    """What an algorithm name must be, for error messages."""
    return (
        f"one of {', '.join(s.pattern for s in REGISTRY.values())} (<n>: a teacher number; "
        f"the tabletop world has teachers 1..{PAPER_TEACHERS})"
    )


def listing() -> str:
    """The algorithms in one line for help texts: the paper's nine, then the others."""
    paper = [f"{s.name}-1..{PAPER_TEACHERS}" if s.per_teacher else s.name for s in REGISTRY.values() if s.paper]
    return ", ".join(paper) + " (the paper's nine), " + ", ".join(extra_algorithms())


def order(names) -> list[str]:
    """``names`` in the canonical order: the paper's nine, then the other declared algorithms, then any other
    (mimicry-4 ...) sorted."""
    known = [*paper_algorithms(), *extra_algorithms()]
    names = set(names)
    return [a for a in known if a in names] + sorted(names - set(known))


def strategies_of(name: str, n_teachers: int) -> tuple[str, ...]:
    """The strategy set of algorithm ``name`` in a world with ``n_teachers`` teachers.

    Raises:
        ConfigError: an unknown algorithm, or a social one this world's teachers cannot serve.
    """
    alone = _and([a for s in REGISTRY.values() if not s.social for a in s.names()])
    have = f"teachers 1..{n_teachers}" if n_teachers else f"no teachers (only {alone} run on it)"
    found = resolve(name)
    if found is None:
        raise ConfigError(f"RunConfig.algorithm = {name!r}: expected {expectation()}")
    spec, teacher = found
    if teacher is not None and spec.social and teacher > n_teachers:
        raise ConfigError(f"RunConfig.algorithm = {name!r}: this world has {have}")
    if teacher is None and spec.social and n_teachers == 0:
        raise ConfigError(f"RunConfig.algorithm = {name!r} needs teachers; this world has {have}")
    return spec.strategy_set(n_teachers, teacher)


def looks() -> dict[str, Look]:
    """The look of every algorithm that declares one (a family's: of teachers 1..len(looks)), in order."""
    out = {}
    for s in REGISTRY.values():
        for i, a in enumerate(s.names(len(s.looks) if s.per_teacher else 1), start=1):
            lk = s.look(i if s.per_teacher else None)
            if lk is not None:
                out[a] = lk
    return out


def parameter_fields() -> list[tuple[str, Any, dataclasses.Field]]:
    """Every algorithm's parameters as LearnerConfig fields ``(name, type, field)``: named ``<prefix><field>``,
    sparse, with the declaration's default, doc, tag and check (``dataclasses.make_dataclass``'s form)."""
    out = []
    for s in REGISTRY.values():
        if s.params is None:
            continue
        hints = typing.get_type_hints(s.params)
        for f in dataclasses.fields(s.params):
            meta = {**f.metadata, "sparse": True}
            out.append((s.prefix + f.name, hints[f.name], dataclasses.field(default=f.default, metadata=meta)))
    return out


def _collect() -> None:
    """Import :mod:`.paper`, then every other module of this package in name order, and add their ``SPECS``."""
    names = sorted(m.name for m in pkgutil.iter_modules(__path__) if not m.name.startswith("_"))
    for name in ["paper", *(n for n in names if n not in ("paper", "spec"))]:
        module = importlib.import_module(f"{__name__}.{name}")
        specs = getattr(module, "SPECS", None)
        if not isinstance(specs, tuple) or not all(isinstance(s, AlgorithmSpec) for s in specs):
            raise TypeError(f"{module.__name__}: expected a module-level SPECS, a tuple of AlgorithmSpec")
        for spec in specs:
            _add(spec)


_collect()
