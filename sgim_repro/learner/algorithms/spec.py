"""What declares an algorithm: :class:`AlgorithmSpec` (and :class:`Look`, how it is drawn).

A module of :mod:`sgim_repro.learner.algorithms` lists its declarations in a module-level tuple ``SPECS``; that
package collects them (its docstring says how and what reads them).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

#: The tabletop world's teachers: the paper's nine include mimicry and emulation of teachers 1..3.
PAPER_TEACHERS = 3


@dataclass(frozen=True)
class Look:
    """How figures and the viewer draw an algorithm's curves (and, for a one-strategy algorithm, its strategy).

    Attributes:
        colour: ``#rrggbb``; every known algorithm its own.
        linestyle: a matplotlib line style (``"-"`` or ``(offset, dashes)`` in units of the line width).
        marker: a matplotlib marker, drawn on every few evaluations from the ``phase``-th.
        phase: which evaluations carry the marker (``paper_figures.style.markevery``).
        linewidth: in points.
    """

    colour: str
    linestyle: str | tuple = "-"
    marker: str = "o"
    phase: int = 0
    linewidth: float = 1.6


@dataclass(frozen=True)
class AlgorithmSpec:
    """One algorithm (or one family, ``mimicry-<n>``), declared once.

    Attributes:
        name: the algorithm's name (``sgim-d``); a ``per_teacher`` family's prefix (``mimicry``: the algorithms
            ``mimicry-1``, ``mimicry-2`` ...).
        doc: one line for listings.
        strategies: its strategy set: a tuple of strategy names, or ``strategies(n_teachers, teacher)``
            returning one (``teacher``: a family member's number, else None); default: a strategy of the
            algorithm's own name (``<name>-<n>`` for a family).
        social: it asks teachers, so a world without teachers (or without teacher ``n``) refuses it.
        per_teacher: a family with one algorithm per teacher, ``<name>-<n>``.
        paper: one of the paper's nine (a family: with teachers 1..3).
        strategy: the factory of a strategy of the algorithm's own (called with the teacher number for a family,
            else None), registered with :func:`~sgim_repro.learner.strategies.register_strategy` under ``name``.
        params: a frozen dataclass of ``option`` fields: the algorithm's parameters (module docstring).
        looks: its :class:`Look`; a family's, one per teacher 1, 2, ... (later teachers get a fallback look).
    """

    name: str
    doc: str
    strategies: tuple[str, ...] | Callable[[int, int | None], tuple[str, ...]] | None = None
    social: bool = False
    per_teacher: bool = False
    paper: bool = False
    strategy: Callable[[int | None], Any] | None = None
    params: type | None = None
    looks: tuple[Look, ...] = ()

    @property
    def prefix(self) -> str:
        """The prefix of its parameters' names in LearnerConfig (``sgim_d_``)."""
        return self.name.replace("-", "_") + "_"

    @property
    def pattern(self) -> str:
        """Its name as listed: ``sgim-d``, ``mimicry-<n>``."""
        return f"{self.name}-<n>" if self.per_teacher else self.name

    def names(self, n_teachers: int = PAPER_TEACHERS) -> tuple[str, ...]:
        """Its algorithms in a world with ``n_teachers`` teachers (a family: one per teacher)."""
        return tuple(f"{self.name}-{t}" for t in range(1, n_teachers + 1)) if self.per_teacher else (self.name,)

    def strategy_set(self, n_teachers: int, teacher: int | None = None) -> tuple[str, ...]:
        """Its strategy names in a world with ``n_teachers`` teachers (``teacher``: a family member's)."""
        if self.strategies is None:
            return (f"{self.name}-{teacher}",) if self.per_teacher else (self.name,)
        if callable(self.strategies):
            return tuple(self.strategies(n_teachers, teacher))
        return tuple(self.strategies)

    def look(self, teacher: int | None = None) -> Look | None:
        """Its look (a family member's: by its teacher), or None: the figures' and viewer's fallback."""
        i = (teacher or 1) - 1
        return self.looks[i] if i < len(self.looks) else None

    def params_of(self, learner: Any) -> Any:
        """Its parameters' values in a :class:`~sgim_repro.learner.config.LearnerConfig` (a ``params`` instance)."""
        if self.params is None:
            raise ValueError(f"algorithm {self.name!r} declares no parameters")
        return self.params(**{f.name: getattr(learner, self.prefix + f.name) for f in dataclasses.fields(self.params)})
