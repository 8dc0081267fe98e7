"""The algorithm registry (sgim_repro/learner/algorithms/): what everything that lists algorithms reads from it."""

from __future__ import annotations

import pytest

from sgim_repro import colours
from sgim_repro.config import ConfigError
from sgim_repro.learner import algorithms

NINE = {
    "random": ("random",),
    "sagg-riac": ("autonomous",),
    **{f"mimicry-{n}": (f"mimicry-{n}",) for n in (1, 2, 3)},
    **{f"emulation-{n}": (f"emulation-{n}",) for n in (1, 2, 3)},
    "sgim-acts": ("autonomous", *(f"mimicry-{n}" for n in (1, 2, 3)), *(f"emulation-{n}" for n in (1, 2, 3))),
}


def test_the_paper_s_nine_and_the_others_in_their_order():
    assert algorithms.paper_algorithms() == NINE and list(algorithms.paper_algorithms()) == list(NINE)
    assert list(algorithms.extra_algorithms()) == ["sgim-d"]
    assert algorithms.order(["mimicry-4", "sgim-d", "sgim-acts", "random"]) == [
        "random",
        "sgim-acts",
        "sgim-d",
        "mimicry-4",
    ]
    assert (
        algorithms.listing() == "random, sagg-riac, mimicry-1..3, emulation-1..3, sgim-acts (the paper's nine), sgim-d"
    )
    assert algorithms.expectation() == (
        "one of random, sagg-riac, mimicry-<n>, emulation-<n>, sgim-acts, sgim-d (<n>: a teacher number; "
        "the tabletop world has teachers 1..3)"
    )


OK = ["mimicry-7", "emulation-1", "sgim-d"]
NOT = ["mimicry", "mimicry-0", "sgim-d-2", "sagg-riac-1", 3, ""]


@pytest.mark.parametrize(("name", "ok"), [*((n, True) for n in OK), *((n, False) for n in NOT)])
def test_names(name, ok):
    assert algorithms.is_algorithm(name) is ok


def test_strategy_sets_and_refusals_by_teachers():
    assert algorithms.strategies_of("sgim-acts", 1) == ("autonomous", "mimicry-1", "emulation-1")
    assert algorithms.strategies_of("sagg-riac", 0) == ("autonomous",)
    with pytest.raises(ConfigError, match=r"'mimicry-3': this world has teachers 1\.\.2$"):
        algorithms.strategies_of("mimicry-3", 2)
    with pytest.raises(ConfigError, match=r"'sgim-d' needs teachers; .*only random and sagg-riac run on it"):
        algorithms.strategies_of("sgim-d", 0)
    with pytest.raises(ConfigError, match="expected one of random"):
        algorithms.strategies_of("nope", 3)


def test_the_one_palette_is_the_colours_the_figures_and_viewer_always_had():
    assert colours.ALGORITHM_COLOUR == {
        "random": "#7f7f7f",
        "sagg-riac": "#000000",
        "mimicry-1": "#d62728",
        "mimicry-2": "#1f77b4",
        "mimicry-3": "#2ca02c",
        "emulation-1": "#ff9896",
        "emulation-2": "#aec7e8",
        "emulation-3": "#98df8a",
        "sgim-acts": "#9467bd",
        "sgim-d": "#8c564b",
    }
    assert list(colours.STRATEGY_COLOUR.items()) == [
        ("autonomous", "#000000"),
        ("random", "#7f7f7f"),
        *((f"mimicry-{n}", colours.ALGORITHM_COLOUR[f"mimicry-{n}"]) for n in (1, 2, 3)),
        *((f"emulation-{n}", colours.ALGORITHM_COLOUR[f"emulation-{n}"]) for n in (1, 2, 3)),
        ("sgim-d", "#8c564b"),
    ]
    assert colours.TEACHER_COLOUR == {1: "#d62728", 2: "#1f77b4", 3: "#2ca02c"}


def test_a_declaration_is_checked():
    with pytest.raises(ValueError, match="already declared"):
        algorithms._add(algorithms.REGISTRY["sgim-d"])
    with pytest.raises(ValueError, match="-<n> ending"):
        algorithms._add(algorithms.AlgorithmSpec("thing-2", "a name that reads as a family member"))
