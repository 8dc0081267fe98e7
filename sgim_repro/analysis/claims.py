"""The paper's eight claims (spec §7), each decided on runs by the statistic docs/claims.md states.

The run (seed) is the unit of replication: every test compares per-run numbers. Within a claim, p values
are Holm-corrected; every test reports an effect with a 95% interval (and, for information only, the seeds
its observed effect would need). A test *holds* (Holm p < alpha), *fails* (not significant, and its interval
contradicts the claim: it reaches the denied side and excludes every effect of the test's smallest effect of
interest in the claimed direction) or is *undecided* (otherwise); a claim holds when all its tests hold,
fails when one fails, and is undecided otherwise. Words like "seldom", "little", "similar" and "nearly
flat" are the documented thresholds of :class:`ClaimsConfig`, tested per run.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import polars as pl
from scipy import stats as sps

from ..config import Config, option
from ..experiment import ALGORITHMS
from .shares import decisions_of
from .stats import cohen_d, holm, mann_whitney_less, mean_t_interval, seeds_needed, welch_interval, wilcoxon_less


def _share(v: float) -> bool:
    return 0 < v < 1


@dataclass(frozen=True)
class ClaimsConfig(Config):
    """Thresholds and tests of the claims (all ours: the paper states the claims in words)."""

    alpha: float = option(
        0.01, "Significance level, after Holm's correction within each claim.", "ours", check=_share, expect="in (0, 1)"
    )
    power: float = option(
        0.8, "Power asked of a test when counting the seeds it needs.", "ours", check=_share, expect="in (0, 1)"
    )
    seldom: float = option(
        1 / 7,
        "'Seldom': a share of episodes below this (1/7: less than a uniform choice among 7 strategies).",
        "ours",
        check=_share,
        expect="in (0, 1)",
    )
    little: float = option(
        2 / 7,
        "'Little' use of a teacher (two strategies): a share below this.",
        "ours",
        check=_share,
        expect="in (0, 1)",
    )
    never: float = option(
        1 / 14, "'Does not' use a strategy: a share below this.", "ours", check=_share, expect="in (0, 1)"
    )
    similar: float = option(
        0.05,
        "'Same proportion': per run, the absolute difference of two shares below this (a third of a uniform "
        "strategy share 1/7).",
        "ours",
        check=_share,
        expect="in (0, 1)",
    )
    flat_ratio: float = option(
        1.5,
        "'Almost flat': per run, the error's final / early ratio lies within a factor of this either way "
        "(|ln(final / early)| < ln of it): less than half, on the log scale, of SGIM-ACTS's smaller fall from "
        "early to final (about 2.5, throwing; docs/claims.md).",
        "ours",
        check=lambda v: v > 1,
        expect="> 1",
    )
    flat: float = option(
        0.02,
        "'Almost flat', read in absolute terms (reported beside the relative test, labelling nothing): the "
        "per-run change of error from early to final within +- this (fraction of the diagonal).",
        "ours",
        check=lambda v: v > 0,
        expect="> 0",
    )
    flat_from: Literal["early", "first-stored"] = option(
        "early",
        "Where a mimicry curve's flatness is measured from: the early evaluation, or each run's first evaluation "
        "at or after it with an outcome of the kind stored (runs that store none are left out): the "
        "empty-subspace score is then never the start (docs/claims.md).",
        "ours",
    )
    sesoi: float = option(
        0.1,
        "Smallest effect of interest of an error comparison or an error's fall, as a fraction of the reference "
        "level (B's mean error; the early error): a test fails only if its interval excludes it (docs/claims.md).",
        "ours",
        check=_share,
        expect="in (0, 1)",
    )
    early_fraction: float = option(
        0.1,
        "The 'early' error: the first evaluation at or after this fraction of the budget (movement 0 is 1 by definition).",
        "ours",
        check=_share,
        expect="in (0, 1)",
    )
    phase: float = option(
        0.2,
        "Claim 5: the first and last this fraction of the budget are 'early' and 'in the end'.",
        "ours",
        check=lambda v: 0 < v <= 0.5,
        expect="in (0, 0.5]",
    )
    bins: int = option(
        10, "Time bins of a run's share for its trend (claim 4).", "ours", check=lambda v: v >= 3, expect=">= 3"
    )


#: Claims each protocol is expected to show (a failure of these makes `sgim-repro claims` exit 1). Only the
#: paper protocol has the seeds to decide claims; quick and tiny are for looking.
EXPECTED = {"paper": (1, 2, 3, 4, 5, 6, 7, 8), "quick": (), "tiny": ()}

#: The paper's sentences (Results), quoted; spec §7 numbers them.
SENTENCE = {
    1: "SGIM-ACTS decreases its cumulative error for both placing and throwing. It performs better than autonomous "
    "exploration by random search or intrinsic motivation, and better than mimicry or emulation with any teacher.",
    2: "While mimicking and emulating teacher 1 decreases the error as expected, mimicking and emulating a teacher who "
    "is expert in another kind of outcomes and is bad in that outcome leaves a high error rate.",
    3: "Mimicking the teacher 2, and emulating teachers 2 and 3 enhances low error rates, while mimicking a teacher "
    "with correspondence problem (teacher 3) or an expert on another outcome (teacher 1) gives poor result. We also "
    "note that for both outcomes, mimicry does not lead to important learning progress, and the error curve is "
    "almost flat.",
    4: "Mimicry of teacher 3, which lacks efficiency because of the correspondence problem, is seldom chosen by "
    "SGIM-ACTS. Mimicry and emulation of teacher 1 is also little used [...]. Teachers 2 and 3 [...] are emulated in "
    "the same proportion. [...] his percentage of autonomous learning increases steadily.",
    5: "He concentrates in the end more on placing, which are more difficult.",
    6: "For the placing outcomes, he seldom requests help from the teacher 1 [...]. Likewise, because of the "
    "correspondence problems, he does not mimic teacher 3. [...] For the throwing outcomes, he uses slightly more "
    "the autonomous exploration sampling modes.",
    7: "For throwing, SGIM-ACTS performs the best in terms of error rate and speed.",
    8: "For placing, SGIM-ACTS makes less error than all other algorithms.",
}
#: What each claim tests, in one line (docs/claims.md has the whole statement).
TEXT = {
    1: "SGIM-ACTS has the lowest final error overall, and its error falls after the bootstrap for throwing and placing.",
    2: "Throwing: mimicry and emulation of teacher 1 reduce error and end below those of teachers 2 and 3.",
    3: "Placing: mimicry-2, emulation-2 and -3 end below mimicry-1 and -3; mimicry curves are almost flat.",
    4: "SGIM-ACTS seldom mimics teacher 3, uses teacher 1 little, emulates teachers 2 and 3 alike, and its "
    "autonomous share grows in every run.",
    5: "SGIM-ACTS chooses places more in the end than early, and more than throws in the end.",
    6: "Placing: teacher 1 seldom asked, teacher 3 not mimicked; throwing: more autonomous than placing.",
    7: "Throwing: SGIM-ACTS has the lowest final throw error and the lowest mean throw error over the run.",
    8: "Placing: SGIM-ACTS has the lowest final place error.",
}
VERDICTS = ("holds", "fails", "undecided")


def _num(v) -> float | None:
    """A JSON-safe float (None for missing or infinite values)."""
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


@dataclass
class Test:
    """One statistic of a claim.

    Attributes:
        name, statistic: what is tested, and how.
        value: the per-run mean of the tested quantity (the first algorithm's, for comparisons).
        p, p_holm: one-sided p value, and Holm-corrected within the claim.
        effect, low, high: difference of means in the test's units (the tested number minus the other
            algorithm's or the threshold), and its 95% t interval.
        d: the standardised effect, with the sign of ``effect``.
        prob: Mann-Whitney's P(A < B) + P(A = B) / 2 (comparisons only).
        n: runs used (the smaller group for comparisons).
        needed: seeds per algorithm the observed effect would need (inf: it points against the claim);
            information only, it labels nothing.
        verdict: holds, fails or undecided.
        kind: the test (``mann-whitney`` or ``signed-rank``), for the seeds it needs.
        direction: the claimed sign of ``effect``: ``less`` (below 0) or ``greater`` (above 0).
        sesoi: the smallest effect of interest (>= 0, in ``effect``'s units) the interval must exclude for the
            test to fail (docs/claims.md).
        note: what else the per-run numbers show (e.g. how many runs lie within a margin).
    """

    name: str
    statistic: str
    value: float
    p: float | None = None
    p_holm: float | None = None
    effect: float | None = None
    low: float | None = None
    high: float | None = None
    d: float | None = None
    prob: float | None = None
    n: int = 0
    needed: float | None = None
    verdict: str = "undecided"
    kind: str = "signed-rank"
    direction: str = "less"
    sesoi: float = 0.0
    note: str = ""

    @property
    def holds(self) -> bool:
        """The test holds."""
        return self.verdict == "holds"

    @property
    def contradicted(self) -> bool:
        """The interval reaches the side the claim denies and excludes every effect of at least ``sesoi`` in the
        claimed direction (an interval wholly on the claimed side never is)."""
        if self.low is None or self.high is None or not self.n:
            return False
        if self.direction == "less":
            return self.high >= 0.0 and self.low > -self.sesoi
        return self.low <= 0.0 and self.high < self.sesoi

    def to_dict(self) -> dict:
        """JSON-able (plain floats; infinities as None)."""
        return {
            "name": self.name,
            "statistic": self.statistic,
            "value": _num(self.value),
            "p": _num(self.p),
            "p_holm": _num(self.p_holm),
            "effect": _num(self.effect),
            "ci95": [_num(self.low), _num(self.high)],
            "d": _num(self.d),
            "prob_less": _num(self.prob),
            "runs": int(self.n),
            "seeds_needed": _num(self.needed),
            "direction": self.direction,
            "sesoi": _num(self.sesoi),
            "note": self.note,
            "verdict": self.verdict,
            "holds": self.holds,
        }


@dataclass
class ClaimResult:
    """A claim, its tests and its verdict."""

    claim: int
    text: str
    sentence: str = ""
    tests: list[Test] = field(default_factory=list)
    expected: bool = False
    available: bool = True
    note: str = ""

    @property
    def verdict(self) -> str:
        """holds (every test holds), fails (one fails), undecided (otherwise), or n/a (runs missing)."""
        if not self.available or not self.tests:
            return "n/a"
        vs = {t.verdict for t in self.tests}
        return "holds" if vs == {"holds"} else "fails" if "fails" in vs else "undecided"

    @property
    def holds(self) -> bool:
        """Every test holds."""
        return self.verdict == "holds"

    @property
    def parts(self) -> str:
        """Tests holding, of all: ``3/4``."""
        return f"{sum(t.holds for t in self.tests)}/{len(self.tests)}"

    @property
    def seeds_needed(self) -> float | None:
        """Seeds per algorithm that every test's observed effect would need (inf: some effect points the wrong way)."""
        return max((t.needed for t in self.tests if t.needed is not None), default=None)

    def to_dict(self) -> dict:
        """JSON-able."""
        return {
            "claim": self.claim,
            "sentence": self.sentence,
            "text": self.text,
            "verdict": self.verdict,
            "holds": self.holds,
            "parts": self.parts,
            "seeds_needed": _num(self.seeds_needed),
            "expected": self.expected,
            "available": self.available,
            "note": self.note,
            "tests": [t.to_dict() for t in self.tests],
        }


# ----- tests: each returns a Test whose p is one-sided in the claimed direction -----------------------
def _less(name: str, a: np.ndarray, b: np.ndarray, what: str, sesoi: float = 0.0) -> Test:
    """Mann-Whitney: per-run values of ``a`` below those of ``b`` (two algorithms, unpaired)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if len(a) == 0 or len(b) == 0:
        return Test(name, f"one-sided exact Mann-Whitney, {what}", math.nan, kind="mann-whitney")
    p, prob = mann_whitney_less(a, b)
    eff, lo, hi = welch_interval(a, b)
    return Test(
        name,
        f"one-sided exact Mann-Whitney, {what}",
        float(a.mean()),
        p,
        effect=eff,
        low=lo,
        high=hi,
        d=cohen_d(a, b),
        prob=prob,
        n=min(len(a), len(b)),
        kind="mann-whitney",
        sesoi=sesoi,
    )


def _below(name: str, x: np.ndarray, threshold: float, what: str, sesoi: float = 0.0, note: str = "") -> Test:
    """Signed-rank: per-run ``x`` below ``threshold`` (``x`` may be a paired difference, threshold 0)."""
    x = np.asarray(x, dtype=np.float64)
    if len(x) == 0:
        return Test(name, f"one-sided exact Wilcoxon signed-rank, {what}", math.nan, note=note)
    dx = x - threshold
    eff, lo, hi = mean_t_interval(dx)
    return Test(
        name,
        f"one-sided exact Wilcoxon signed-rank, {what}",
        float(x.mean()),
        wilcoxon_less(dx),
        effect=eff,
        low=lo,
        high=hi,
        d=cohen_d(dx),
        n=len(x),
        sesoi=sesoi,
        note=note,
    )


def _above(name: str, x: np.ndarray, threshold: float, what: str, note: str = "") -> Test:
    """Signed-rank: per-run ``x`` above ``threshold``."""
    x = np.asarray(x, dtype=np.float64)
    if len(x) == 0:
        return Test(name, f"one-sided exact Wilcoxon signed-rank, {what}", math.nan, direction="greater", note=note)
    dx = x - threshold
    eff, lo, hi = mean_t_interval(dx)
    return Test(
        name,
        f"one-sided exact Wilcoxon signed-rank, {what}",
        float(x.mean()),
        wilcoxon_less(-dx),
        effect=eff,
        low=lo,
        high=hi,
        d=cohen_d(dx),
        n=len(x),
        direction="greater",
        note=note,
    )


def _decide(tests: list[Test], cfg: ClaimsConfig) -> list[Test]:
    """Holm within the family, then each test's verdict (docs/claims.md, "Verdict of a test").

    holds: Holm p < alpha. fails: not significant, and :attr:`Test.contradicted`. undecided: otherwise.
    ``needed`` (the seeds the observed effect would need, inf when it points against the claim) is
    information only.
    """
    level = cfg.alpha / max(len(tests), 1)
    ps = [1.0 if t.p is None or math.isnan(t.p) else t.p for t in tests]
    for t, q in zip(tests, holm(ps), strict=True):
        if t.p is None or not t.n:
            t.verdict, t.needed = "undecided", None
            continue
        t.p_holm = q
        d = t.d if t.d is not None else 0.0
        t.needed = seeds_needed(-d if t.direction == "less" else d, t.kind, level, cfg.power)
        t.verdict = "holds" if q < cfg.alpha else "fails" if t.contradicted else "undecided"
    return tests


# ----- per-run numbers ---------------------------------------------------------------------------------
def final_errors(tables: dict[str, pl.DataFrame]) -> pl.DataFrame:
    """Per run and kind (``mean``: the mean over the kinds): the last evaluation's row of the evaluations
    table (run, algorithm, seed, movement, episode, kind, error), sorted by algorithm, run and kind."""
    ev = tables["evaluations"]
    fin = ev.filter(pl.col("movement") == pl.col("movement").max().over("run"))
    return fin.sort("algorithm", "run", "kind")


def first_stored(movements: pl.DataFrame) -> pl.DataFrame:
    """Per run and kind: the index of the first stored movement of that kind (columns run, kind, first)."""
    return movements.group_by("run", "kind").agg(pl.col("index").min().alias("first"))


class _Runs:
    """Per-run error numbers of every algorithm, keyed by run id (never by position)."""

    def __init__(self, tables: dict[str, pl.DataFrame], cfg: ClaimsConfig) -> None:
        ev = tables["evaluations"].join(tables["runs"].select("run", "movements"), on="run")  # the budget
        self.fin = final_errors(tables)
        self.early = self._first(ev.filter(pl.col("movement") >= cfg.early_fraction * pl.col("movements")))
        self.auc = ev.group_by("run", "algorithm", "kind").agg(pl.col("error").mean())
        self.from_stored = None
        if cfg.flat_from == "first-stored":
            if "first_stored" in tables:
                firsts = tables["first_stored"]
            elif "movements" in tables:
                firsts = first_stored(tables["movements"])
            else:
                raise ValueError(
                    "ClaimsConfig.flat_from = 'first-stored' needs the movements table (or its first_stored summary)"
                )
            # an evaluation at movement m has movements 0..m-1 in memory: the kind is stored when first < m
            stored = ev.join(firsts, on=["run", "kind"]).filter(
                (pl.col("movement") >= cfg.early_fraction * pl.col("movements"))
                & (pl.col("first") < pl.col("movement"))
            )
            self.from_stored = self._first(stored.drop("first"))

    @staticmethod
    def _first(ev: pl.DataFrame) -> pl.DataFrame:
        """Per run and kind, the row of the earliest evaluation in ``ev``."""
        return ev.filter(pl.col("movement") == pl.col("movement").min().over("run", "kind"))

    @staticmethod
    def _of(df: pl.DataFrame, alg: str, kind: str) -> pl.DataFrame:
        return df.filter((pl.col("algorithm") == alg) & (pl.col("kind") == kind)).select("run", "error").sort("run")

    def final(self, alg: str, kind: str) -> np.ndarray:
        """Final errors of ``alg``'s runs for ``kind`` (``mean``: the mean over the kinds)."""
        return self._of(self.fin, alg, kind)["error"].to_numpy()

    def mean_over_run(self, alg: str, kind: str) -> np.ndarray:
        """Each run's mean error over all its evaluations (the area under its curve, per movement)."""
        return self._of(self.auc, alg, kind)["error"].to_numpy()

    def levels(self, alg: str, kind: str, start: str = "early") -> tuple[np.ndarray, np.ndarray]:
        """Per run (paired by id): the starting error and the final error. ``start``: ``early`` (the early
        evaluation) or ``first-stored`` (the first evaluation from the early one on with the kind stored; runs
        that never store it are left out)."""
        first = self.from_stored if start == "first-stored" else self.early
        j = self._of(self.fin, alg, kind).join(self._of(first, alg, kind), on="run", suffix="_start")
        return j["error_start"].to_numpy(), j["error"].to_numpy()

    def change(self, alg: str, kind: str) -> np.ndarray:
        """Per run, final error minus early error (negative: the error fell), paired by run id."""
        early, final = self.levels(alg, kind)
        return final - early


def _run_shares(dec: pl.DataFrame, hit: pl.Expr, within: pl.Expr | None = None) -> pl.DataFrame:
    """Per run (sorted by id): the share of its episodes (``within`` those) for which ``hit`` holds.

    A run with no episode ``within`` is absent.
    """
    d = dec if within is None else dec.filter(within)
    return d.group_by("run").agg(hit.cast(pl.Float64).mean().alias("share")).sort("run")


def _trend_per_run(dec: pl.DataFrame, hit: pl.Expr, bins: int) -> np.ndarray:
    """Per run, Kendall's tau of its share of ``hit`` in ``bins`` equal time bins against time (0 if constant)."""
    taus = []
    for _, d in sorted(dec.group_by("run"), key=lambda kv: kv[0]):
        budget = int(d["movements"].max())
        b = np.minimum((d["movements_before"].to_numpy() * bins) // max(budget, 1), bins - 1)
        h = d.select(hit.alias("h"))["h"].to_numpy()
        xs, ys = [], []
        for k in range(bins):
            n = int((b == k).sum())
            if n:
                xs.append(k)
                ys.append(float(((b == k) & h).sum()) / n)
        if len(ys) < 3 or len(set(ys)) == 1:
            taus.append(0.0)
            continue
        taus.append(float(sps.kendalltau(xs, ys).statistic))
    return np.asarray(taus, dtype=np.float64)


def _phase_share(dec: pl.DataFrame, hit: pl.Expr, start: float, end: float) -> pl.DataFrame:
    """Per run, the share of ``hit`` among episodes starting in [start, end) of the budget (fractions)."""
    m, b = pl.col("movements_before"), pl.col("movements")
    return _run_shares(dec, hit, (m >= start * b) & (m < end * b))


def _within_note(x: np.ndarray, margin: float, what: str) -> str:
    """``k of n runs`` with ``|x|`` within ``margin``."""
    return f"{int((np.abs(x) < margin).sum())} of {len(x)} runs {what}"


# ----- the claims: each a function of the runs' numbers, returning its tests ----------------------------------
@dataclass
class _Ctx:
    """What the claims read: the runs' errors, SGIM-ACTS's decisions (None without its runs), the config."""

    r: _Runs
    dec: pl.DataFrame | None
    cfg: ClaimsConfig
    others: list[str]

    def less(self, name: str, a: np.ndarray, b: np.ndarray, what: str) -> Test:
        """An error comparison, with its smallest effect of interest (a fraction of B's mean error)."""
        return _less(name, a, b, what, self.cfg.sesoi * float(np.mean(b)) if len(b) else 0.0)

    def falls(self, name: str, alg: str, kind: str) -> Test:
        """Per run, the final error below the early one (smallest effect: a fraction of the early error)."""
        early, final = self.r.levels(alg, kind)
        sesoi = self.cfg.sesoi * float(np.mean(early)) if len(early) else 0.0
        return _below(name, final - early, 0.0, "final - early error", sesoi)

    def flat(self, alg: str, kind: str) -> Test:
        """Per run, |ln(final / early)| below ln(flat_ratio); the absolute change reported beside it."""
        cfg = self.cfg
        early, final = self.r.levels(alg, kind, cfg.flat_from)
        tiny = np.finfo(np.float64).tiny  # an error of exactly 0 (a stored outcome on the point) stays finite
        ratio = np.abs(np.log(np.maximum(final, tiny) / np.maximum(early, tiny)))
        change = final - early
        note = (
            f"absolute change {float(change.mean()) if len(change) else math.nan:+.4f}; "
            + _within_note(change, cfg.flat, f"within +-{cfg.flat:g}")
            + (f"; from the first evaluation with a {kind} stored" if cfg.flat_from == "first-stored" else "")
        )
        return _below(
            f"{alg} {kind} curve almost flat",
            ratio,
            math.log(cfg.flat_ratio),
            f"per-run |ln(final / early error)| < ln {cfg.flat_ratio:g}",
            note=note,
        )

    def shares(self, hit: pl.Expr, within: pl.Expr | None = None) -> np.ndarray:
        return _run_shares(self.dec, hit, within)["share"].to_numpy()


_S, _K = pl.col("strategy"), pl.col("kind")
_TEACHER_1 = ["mimicry-1", "emulation-1"]


def _claim1(c: _Ctx) -> list[Test]:
    r = c.r
    return [
        c.less(f"sgim-acts < {a} (mean)", r.final("sgim-acts", "mean"), r.final(a, "mean"), "final error")
        for a in c.others
    ] + [c.falls(f"sgim-acts's {kd} error falls", "sgim-acts", kd) for kd in ("throw", "place")]


def _claim2(c: _Ctx) -> list[Test]:
    r = c.r
    return [c.falls(f"{g} throw error falls", g, "throw") for g in ("mimicry-1", "emulation-1")] + [
        c.less(f"{g} < {b} (throw)", r.final(g, "throw"), r.final(b, "throw"), "final throw error")
        for g in ("mimicry-1", "emulation-1")
        for b in ("mimicry-2", "mimicry-3", "emulation-2", "emulation-3")
    ]


def _claim3(c: _Ctx) -> list[Test]:
    r = c.r
    return [
        c.less(f"{g} < {b} (place)", r.final(g, "place"), r.final(b, "place"), "final place error")
        for g in ("mimicry-2", "emulation-2", "emulation-3")
        for b in ("mimicry-1", "mimicry-3")
    ] + [c.flat(f"mimicry-{n}", kd) for n in (1, 2, 3) for kd in ("throw", "place")]


def _claim4(c: _Ctx) -> list[Test]:
    cfg = c.cfg
    gap = np.abs(c.shares(_S == "emulation-2") - c.shares(_S == "emulation-3"))
    return [
        _below("mimicry-3 seldom", c.shares(_S == "mimicry-3"), cfg.seldom, f"per-run share < {cfg.seldom:.3f}"),
        _below(
            "teacher 1 little used", c.shares(_S.is_in(_TEACHER_1)), cfg.little, f"per-run share < {cfg.little:.3f}"
        ),
        _below(
            "emulation-2 and -3 in the same proportion",
            gap,
            cfg.similar,
            f"per-run |share of emulation-2 - emulation-3| < {cfg.similar:g}",
            note=_within_note(gap, cfg.similar, f"within {cfg.similar:g}"),
        ),
        _above(
            "autonomous share increases steadily",
            _trend_per_run(c.dec, _S == "autonomous", cfg.bins),
            0.0,
            f"per-run Kendall tau of the share in {cfg.bins} time bins > 0",
        ),
    ]


def _claim5(c: _Ctx) -> list[Test]:
    cfg, dec = c.cfg, c.dec
    early = _phase_share(dec, _K == "place", 0.0, cfg.phase)
    late = _phase_share(dec, _K == "place", 1.0 - cfg.phase, 1.0 + 1e-9)
    j = late.join(early, on="run", suffix="_early")
    return [
        _above(
            "more places in the end than early",
            (j["share"] - j["share_early"]).to_numpy(),
            0.0,
            f"per-run place share, last {cfg.phase:.0%} - first {cfg.phase:.0%} > 0",
        ),
        _above(
            "more places than throws in the end",
            late["share"].to_numpy(),
            0.5,
            f"per-run place share in the last {cfg.phase:.0%} > 0.5",
        ),
    ]


def _claim6(c: _Ctx) -> list[Test]:
    cfg = c.cfg
    t = _run_shares(c.dec, _S == "autonomous", _K == "throw")
    p = _run_shares(c.dec, _S == "autonomous", _K == "place")
    j = t.join(p, on="run", suffix="_place")
    return [
        _below(
            "placing: teacher 1 seldom asked",
            c.shares(_S.is_in(_TEACHER_1), _K == "place"),
            cfg.seldom,
            f"per-run share among place episodes < {cfg.seldom:.3f}",
        ),
        _below(
            "placing: teacher 3 not mimicked",
            c.shares(_S == "mimicry-3", _K == "place"),
            cfg.never,
            f"per-run share among place episodes < {cfg.never:.3f}",
        ),
        _above(
            "throwing: more autonomous than placing",
            (j["share"] - j["share_place"]).to_numpy(),
            0.0,
            "per-run autonomous share, throw - place episodes > 0",
        ),
    ]


def _claim7(c: _Ctx) -> list[Test]:
    r = c.r
    return [
        c.less(f"sgim-acts < {a} (throw)", r.final("sgim-acts", "throw"), r.final(a, "throw"), "final throw error")
        for a in c.others
    ] + [
        c.less(
            f"sgim-acts faster than {a} (throw)",
            r.mean_over_run("sgim-acts", "throw"),
            r.mean_over_run(a, "throw"),
            "throw error averaged over the run",
        )
        for a in c.others
    ]


def _claim8(c: _Ctx) -> list[Test]:
    r = c.r
    return [
        c.less(f"sgim-acts < {a} (place)", r.final("sgim-acts", "place"), r.final(a, "place"), "final place error")
        for a in c.others
    ]


_SOCIAL = ["mimicry-1", "mimicry-2", "mimicry-3", "emulation-1", "emulation-2", "emulation-3"]
#: Per claim: its tests, the algorithms it needs, whether it reads SGIM-ACTS's decisions, and why it may be n/a.
CLAIMS: dict[int, tuple[Callable[[_Ctx], list[Test]], tuple[str, ...], bool, str]] = {
    1: (_claim1, tuple(ALGORITHMS), False, "needs all nine algorithms on the tabletop world"),
    2: (_claim2, tuple(_SOCIAL), False, "needs the mimicry and emulation runs of the tabletop world"),
    3: (
        _claim3,
        ("mimicry-1", "mimicry-2", "mimicry-3", "emulation-2", "emulation-3"),
        False,
        "needs the mimicry and emulation runs of the tabletop world",
    ),
    4: (_claim4, ("sgim-acts",), True, "needs SGIM-ACTS runs on the tabletop world"),
    5: (_claim5, ("sgim-acts",), True, "needs SGIM-ACTS runs on the tabletop world"),
    6: (_claim6, ("sgim-acts",), True, "needs SGIM-ACTS runs on the tabletop world"),
    7: (_claim7, tuple(ALGORITHMS), False, "needs all nine algorithms on the tabletop world"),
    8: (_claim8, tuple(ALGORITHMS), False, "needs all nine algorithms on the tabletop world"),
}


def check_claims(
    tables: dict[str, pl.DataFrame], cfg: ClaimsConfig | None = None, protocol: str | None = None
) -> list[ClaimResult]:
    """Decide the eight claims on the runs in ``tables`` (docs/claims.md)."""
    cfg = cfg or ClaimsConfig()
    have = set(tables["runs"]["algorithm"].to_list())
    r = _Runs(tables, cfg)
    kinds = set(r.fin["kind"].to_list()) - {"mean"}
    expected = set(EXPECTED.get(protocol or "", ()))
    dec = decisions_of(tables, "sgim-acts") if "sgim-acts" in have else None
    ctx = _Ctx(r, dec, cfg, [a for a in ALGORITHMS if a != "sgim-acts"])
    out = []
    for n, (build, algs, reads_decisions, why) in CLAIMS.items():
        c = ClaimResult(n, TEXT[n], SENTENCE[n], expected=n in expected)
        ok = set(algs) <= have and {"throw", "place"} <= kinds
        if reads_decisions:
            ok = ok and dec is not None and dec.height > 0
        if ok:
            c.tests = _decide(build(ctx), cfg)
        else:
            c.available, c.note = False, why
        out.append(c)
    return out
