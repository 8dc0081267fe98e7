"""The paper's six claims (spec §7), each checked on runs with a stated statistic.

Words like "seldom", "little", "similar", "steadily" and "nearly flat" are the documented thresholds of
:class:`ClaimsConfig`. Within a claim, p values are Holm-corrected; a claim holds when every one of its
tests and checks does.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import polars as pl

from ..config import Config, option
from ..experiment import ALGORITHMS
from .shares import binned_mean_share, decisions_of
from .stats import holm, kendall_increasing, mann_whitney_less, wilcoxon_less


@dataclass(frozen=True)
class ClaimsConfig(Config):
    """Thresholds and tests of the claims (all ours: the paper states the claims in words)."""

    alpha: float = option(
        0.01,
        "Significance level, after Holm's correction within each claim.",
        "ours",
        check=lambda v: 0 < v < 1,
        expect="in (0, 1)",
    )
    seldom: float = option(
        1 / 7,
        "'Seldom': a share of episodes below this (1/7: less than a uniform choice among 7 strategies).",
        "ours",
        check=lambda v: 0 < v < 1,
        expect="in (0, 1)",
    )
    little: float = option(
        2 / 7,
        "'Little' use of a teacher (two strategies): a share below this.",
        "ours",
        check=lambda v: 0 < v < 1,
        expect="in (0, 1)",
    )
    never: float = option(
        1 / 14, "'Does not' use a strategy: a share below this.", "ours", check=lambda v: 0 < v < 1, expect="in (0, 1)"
    )
    similar: float = option(
        0.05,
        "'Similar proportions': mean shares differ by less than this.",
        "ours",
        check=lambda v: 0 < v < 1,
        expect="in (0, 1)",
    )
    steady_tau: float = option(
        0.6,
        "'Grows steadily': Kendall's tau of the binned share against time at least this (and significant).",
        "ours",
        check=lambda v: -1 <= v <= 1,
        expect="in [-1, 1]",
    )
    flat: float = option(
        0.02,
        "'Nearly flat': the mean error falls by less than this (fraction of the diagonal) from 20% of the budget to the end.",
        "ours",
        check=lambda v: v > 0,
        expect="> 0",
    )
    bins: int = option(10, "Time bins for trends of shares.", "ours", check=lambda v: v >= 3, expect=">= 3")


#: Claims each protocol is expected to show (a failure of these makes `sgim-repro claims` exit non-zero).
EXPECTED = {"paper": (1, 2, 3, 4, 5, 6), "quick": (1, 4), "tiny": ()}

TEXT = {
    1: "SGIM-ACTS has the lowest final error overall, below every other algorithm, and decreases the error for both throwing and placing.",
    2: "Throwing: mimicry and emulation of teacher 1 reduce error; of teachers 2 and 3, error stays high.",
    3: "Placing: mimicry of teacher 2 and emulation of teachers 2 and 3 give low error; mimicry of teachers 3 and 1 poor results; mimicry curves are nearly flat.",
    4: "SGIM-ACTS seldom mimics teacher 3, uses teacher 1 little, emulates teachers 2 and 3 in similar proportions, and its autonomous share grows steadily.",
    5: "Over the run SGIM-ACTS concentrates more on placing, the harder kind.",
    6: "For placing SGIM-ACTS seldom asks teacher 1 and does not mimic teacher 3; for throwing it uses autonomous exploration more.",
}


@dataclass
class Test:
    """One statistic of a claim."""

    name: str
    statistic: str
    value: float
    p: float | None = None
    p_holm: float | None = None
    effect: float | None = None
    holds: bool = False


@dataclass
class ClaimResult:
    """A claim, its tests, and whether it holds."""

    claim: int
    text: str
    tests: list[Test] = field(default_factory=list)
    expected: bool = False
    available: bool = True
    note: str = ""

    @property
    def holds(self) -> bool:
        """Every test holds."""
        return self.available and bool(self.tests) and all(t.holds for t in self.tests)

    def to_dict(self) -> dict:
        """JSON-able."""
        return {
            "claim": self.claim,
            "text": self.text,
            "holds": self.holds,
            "expected": self.expected,
            "available": self.available,
            "note": self.note,
            "tests": [t.__dict__ for t in self.tests],
        }


# ----- per-run summaries ------------------------------------------------------------------------------
def final_errors(tables: dict[str, pl.DataFrame]) -> pl.DataFrame:
    """Per run: algorithm, seed, kind (both subspaces as ``mean``), final error."""
    ev = tables["evaluations"]
    last = ev.group_by("run").agg(pl.col("movement").max().alias("last"))
    fin = ev.join(last, on="run").filter(pl.col("movement") == pl.col("last")).drop("last")
    return fin.join(tables["runs"].select("run", "algorithm", "seed"), on="run").sort("algorithm", "seed", "kind")


def _errors(fin: pl.DataFrame, alg: str, kind: str) -> np.ndarray:
    return fin.filter((pl.col("algorithm") == alg) & (pl.col("kind") == kind)).sort("seed")["error"].to_numpy()


def _share_per_run(dec: pl.DataFrame, mask: pl.Expr, within: pl.Expr | None = None) -> np.ndarray:
    d = dec if within is None else dec.filter(within)
    g = d.group_by("run").agg(mask.mean().alias("share")).sort("run")
    return g["share"].to_numpy().astype(np.float64)


def _mwu_family(fin, pairs: list[tuple[str, str, str]], cfg: ClaimsConfig) -> list[Test]:
    tests = []
    for better, worse, kind in pairs:
        p, eff = mann_whitney_less(_errors(fin, better, kind), _errors(fin, worse, kind))
        tests.append(
            Test(
                f"{better} < {worse} ({'both' if kind == 'mean' else kind})",
                "one-sided exact Mann-Whitney, final error",
                float(np.mean(_errors(fin, better, kind))),
                p,
                None,
                eff,
            )
        )
    for t, q in zip(tests, holm([t.p for t in tests]), strict=True):
        t.p_holm = q
        t.holds = q < cfg.alpha
    return tests


def _below(name: str, shares: np.ndarray, threshold: float) -> Test:
    p = wilcoxon_less(shares - threshold)
    return Test(name, f"one-sided Wilcoxon signed-rank of per-run share - {threshold:.3f}", float(shares.mean()), p)


# ----- the claims ---------------------------------------------------------------------------------------
def check_claims(
    tables: dict[str, pl.DataFrame], cfg: ClaimsConfig | None = None, protocol: str | None = None
) -> list[ClaimResult]:
    """Evaluate the six claims on the runs in ``tables`` (all nine algorithms for claims 1-3)."""
    cfg = cfg or ClaimsConfig()
    fin = final_errors(tables)
    have = set(tables["runs"]["algorithm"].to_list())
    kinds = sorted(set(fin["kind"].to_list()) - {"mean"})
    expected = set(EXPECTED.get(protocol or "", ()))
    out = []

    def claim(n: int) -> ClaimResult:
        r = ClaimResult(n, TEXT[n], expected=n in expected)
        out.append(r)
        return r

    c = claim(1)
    others = [a for a in ALGORITHMS if a != "sgim-acts"]
    if {"sgim-acts", *others} <= have:
        c.tests = _mwu_family(fin, [("sgim-acts", a, "mean") for a in others], cfg)
        ev = tables["evaluations"].join(
            tables["runs"].filter(pl.col("algorithm") == "sgim-acts").select("run"), on="run"
        )
        for kind in kinds:
            first = ev.filter((pl.col("kind") == kind) & (pl.col("movement") == 0)).sort("run")["error"].to_numpy()
            last = _errors(fin, "sgim-acts", kind)
            frac = float(np.mean(last < first)) if len(first) == len(last) else 0.0
            c.tests.append(
                Test(
                    f"error decreases for {kind}",
                    "share of runs whose final error is below the initial one",
                    frac,
                    holds=frac == 1.0,
                )
            )
    else:
        c.available, c.note = False, "needs all nine algorithms"

    c = claim(2)
    if {
        "mimicry-1",
        "emulation-1",
        "mimicry-2",
        "mimicry-3",
        "emulation-2",
        "emulation-3",
    } <= have and "throw" in kinds:
        c.tests = _mwu_family(
            fin,
            [
                (g, b, "throw")
                for g in ("mimicry-1", "emulation-1")
                for b in ("mimicry-2", "mimicry-3", "emulation-2", "emulation-3")
            ],
            cfg,
        )
    else:
        c.available, c.note = False, "needs the mimicry and emulation runs of the tabletop world"

    c = claim(3)
    if {"mimicry-1", "mimicry-2", "mimicry-3", "emulation-2", "emulation-3"} <= have and "place" in kinds:
        c.tests = _mwu_family(
            fin,
            [(g, b, "place") for g in ("mimicry-2", "emulation-2", "emulation-3") for b in ("mimicry-1", "mimicry-3")],
            cfg,
        )
        ev = tables["evaluations"].join(tables["runs"].select("run", "algorithm", "movements"), on="run")
        for n in (1, 2, 3):
            e = ev.filter((pl.col("algorithm") == f"mimicry-{n}") & (pl.col("kind") == "mean"))
            budget = int(e["movements"].max())
            start = min(e["movement"].unique().to_list(), key=lambda m: abs(m - 0.2 * budget))
            drop = float(
                e.filter(pl.col("movement") == start)["error"].mean()
                - e.filter(pl.col("movement") == budget)["error"].mean()
            )
            c.tests.append(
                Test(
                    f"mimicry-{n} curve nearly flat",
                    f"mean error drop from movement {start} to {budget} (< {cfg.flat})",
                    drop,
                    holds=drop < cfg.flat,
                )
            )
    else:
        c.available, c.note = False, "needs the mimicry and emulation runs of the tabletop world"

    dec = decisions_of(tables, "sgim-acts") if "sgim-acts" in have else None
    c = claim(4)
    if dec is not None and dec.height:
        s = pl.col("strategy")
        t_m3 = _below("mimicry-3 seldom", _share_per_run(dec, s == "mimicry-3"), cfg.seldom)
        t_t1 = _below("teacher 1 little used", _share_per_run(dec, s.is_in(["mimicry-1", "emulation-1"])), cfg.little)
        e2, e3 = _share_per_run(dec, s == "emulation-2"), _share_per_run(dec, s == "emulation-3")
        diff = float(abs(e2.mean() - e3.mean()))
        t_sim = Test(
            "emulation-2 and emulation-3 similar",
            f"|mean share difference| (< {cfg.similar})",
            diff,
            holds=diff < cfg.similar,
        )
        curve = binned_mean_share(dec, s == "autonomous", cfg.bins)
        tau, p = kendall_increasing(curve)
        t_aut = Test(
            "autonomous share grows steadily",
            f"Kendall's tau of the binned mean share (>= {cfg.steady_tau}), one-sided",
            tau,
            p,
            holds=tau >= cfg.steady_tau,
        )
        c.tests = [t_m3, t_t1, t_sim, t_aut]
        for t, q in zip([t_m3, t_t1, t_aut], holm([t_m3.p, t_t1.p, t_aut.p]), strict=True):
            t.p_holm = q
            t.holds = q < cfg.alpha and (t is not t_aut or tau >= cfg.steady_tau)
    else:
        c.available, c.note = False, "needs SGIM-ACTS runs"

    c = claim(5)
    if dec is not None and dec.height and "place" in kinds:
        curve = binned_mean_share(dec, pl.col("kind") == "place", cfg.bins)
        tau, p = kendall_increasing(curve)
        c.tests = [
            Test(
                "place share increases",
                "Kendall's tau of the binned mean share of chosen places, one-sided",
                tau,
                p,
                p,
                holds=p < cfg.alpha and curve[-1] > curve[0],
            )
        ]
    else:
        c.available, c.note = False, "needs SGIM-ACTS runs on the tabletop world"

    c = claim(6)
    if dec is not None and dec.height and "place" in kinds:
        s, k = pl.col("strategy"), pl.col("kind")
        t1 = _below(
            "placing: teacher 1 seldom asked",
            _share_per_run(dec, s.is_in(["mimicry-1", "emulation-1"]), k == "place"),
            cfg.seldom,
        )
        t2 = _below("placing: teacher 3 not mimicked", _share_per_run(dec, s == "mimicry-3", k == "place"), cfg.never)
        aut_t = _share_per_run(dec, s == "autonomous", k == "throw")
        aut_p = _share_per_run(dec, s == "autonomous", k == "place")
        t3 = Test(
            "throwing: more autonomous than placing",
            "one-sided Wilcoxon signed-rank, per-run autonomous share (place - throw) < 0",
            float(aut_t.mean() - aut_p.mean()),
            wilcoxon_less(aut_p - aut_t),
        )
        c.tests = [t1, t2, t3]
        for t, q in zip(c.tests, holm([t.p for t in c.tests]), strict=True):
            t.p_holm = q
            t.holds = q < cfg.alpha
    else:
        c.available, c.note = False, "needs SGIM-ACTS runs on the tabletop world"
    return out
