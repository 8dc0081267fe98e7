"""The paper's nine algorithms (spec §5): one core, each a strategy set, in the paper's order.

In the tabletop world (three teachers): ``random``, ``sagg-riac``, ``mimicry-1..3``, ``emulation-1..3`` and
``sgim-acts``; in another world ``mimicry-<n>`` and ``emulation-<n>`` exist for each of its teachers and
``sgim-acts`` uses them all. Their strategies are the built-in ones of :mod:`sgim_repro.learner.strategies`.

Looks: every colour and every dash pattern its own; patterns in units of the line width. Mimicry: dash-dot
families (one dot, two dots, a long and a short dash); emulation: dashes. Emulation of teachers 2 and 3 (who
demonstrate the same outcomes, so the curves coincide) have the same period, emulation-3's double dash falling
in emulation-2's gaps (where they coincide, both colours alternate), and markers at different evaluations.
"""

from __future__ import annotations

from .spec import AlgorithmSpec, Look

SPECS = (
    AlgorithmSpec(
        "random",
        "random policies (the chosen goal is ignored)",
        strategies=("random",),
        paper=True,
        looks=(Look("#7f7f7f", (0, (1, 1.6)), "v", 0),),
    ),
    AlgorithmSpec(
        "sagg-riac",
        "SAGG-RIAC: intrinsically motivated goal-directed exploration",
        strategies=("autonomous",),
        paper=True,
        looks=(Look("#000000", (0, (6, 2.5)), "s", 1),),
    ),
    AlgorithmSpec(
        "mimicry",
        "mimicry of teacher n: replay its demonstrations, then small variations of them",
        social=True,
        per_teacher=True,
        paper=True,
        looks=(
            Look("#d62728", (0, (8, 2.5, 1.5, 2.5)), "^", 2),
            Look("#1f77b4", (0, (8, 2.5, 1.5, 2.5, 1.5, 2.5)), "<", 3),
            Look("#2ca02c", (0, (8, 2.5, 4, 2.5)), ">", 4),
        ),
    ),
    AlgorithmSpec(
        "emulation",
        "emulation of teacher n: reach its demonstrated outcomes by goal-directed exploration",
        social=True,
        per_teacher=True,
        paper=True,
        looks=(
            Look("#ff9896", (0, (3, 2)), "D", 0),
            Look("#aec7e8", (0, (5, 5)), "o", 1),
            Look("#98df8a", (5, (2, 1, 2, 5)), "P", 2),
        ),
    ),
    AlgorithmSpec(
        "sgim-acts",
        "SGIM-ACTS: autonomous exploration and mimicry and emulation of every teacher, chosen by interest",
        strategies=lambda n_teachers, _: (
            "autonomous",
            *(f"mimicry-{t}" for t in range(1, n_teachers + 1)),
            *(f"emulation-{t}" for t in range(1, n_teachers + 1)),
        ),
        social=True,
        paper=True,
        looks=(Look("#9467bd", "-", "*", 3, linewidth=2.6),),
    ),
)
