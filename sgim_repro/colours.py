"""The project's one palette: a colour for every declared algorithm and strategy, outcome type and teacher.

Read by the figures (``paper_figures/style.py``) and the viewer (``viewers/palette.py``), so the two draw
every name in the same colour. Algorithm colours (and line styles and markers) are part of each algorithm's
declaration (:mod:`sgim_repro.learner.algorithms`); this module only gathers them. Light to import: no plotting.
"""

from __future__ import annotations

from .learner.algorithms import PAPER_TEACHERS, REGISTRY, Look, looks

__all__ = ["ALGORITHM_COLOUR", "ALGORITHM_LOOK", "KIND_COLOUR", "STRATEGY_COLOUR", "TEACHER_COLOUR", "Look"]

#: The look of every algorithm that declares one, in the canonical order (the paper's nine, then the others).
ALGORITHM_LOOK: dict[str, Look] = looks()
#: The colour of every algorithm that declares one.
ALGORITHM_COLOUR: dict[str, str] = {a: lk.colour for a, lk in ALGORITHM_LOOK.items()}


def _strategy_colours() -> dict[str, str]:
    """A strategy has the colour of the algorithm that runs it alone (``autonomous``: SAGG-RIAC's black);
    autonomous exploration first, then in the algorithms' order (the figures' order of strategies)."""
    out = {}
    for s in REGISTRY.values():
        for t in range(1, len(s.looks) + 1) if s.per_teacher else (None,):
            strategies, lk = s.strategy_set(PAPER_TEACHERS, t), s.look(t)
            if len(strategies) == 1 and lk is not None:
                out.setdefault(strategies[0], lk.colour)
    return dict(sorted(out.items(), key=lambda kv: kv[0] != "autonomous"))


#: One colour per strategy (those of the one-strategy algorithms).
STRATEGY_COLOUR: dict[str, str] = _strategy_colours()
#: One colour per kind of outcome, none an algorithm's or a strategy's (``hand``: the toy world of
#: docs/extending.md).
KIND_COLOUR: dict[str, str] = {"throw": "#ff7f0e", "place": "#17becf", "hand": "#e7ba52"}
#: Teacher ``n`` (1-based) has the colour of mimicry of teacher ``n``.
TEACHER_COLOUR: dict[int, str] = {
    int(a.rpartition("-")[2]): c for a, c in ALGORITHM_COLOUR.items() if a.startswith("mimicry-")
}
