"""The claims' verdicts on a run selection as ``sgim-repro claims`` gives them: JSON, words, and the claims
expected on the runs' protocol that fail."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .claims import ClaimResult
    from .selection import PointSelection


@dataclass(frozen=True)
class Verdicts:
    """The verdicts of the claims on the points of a selection (:func:`~.selection.select_points`).

    Attributes:
        selection: the points, each with its claims decided.
        by_point: the verdicts of every point (a study: the claims atlas), not of the first point alone.
    """

    selection: PointSelection
    by_point: bool = False

    @property
    def failed(self) -> list[int]:
        """The claims the protocol expects that fail, on the first point (a study's base)."""
        return [c.claim for c in self.selection.points[0].claims if c.expected and c.verdict == "fails"]

    def to_json(self) -> list[dict]:
        """One object per claim (:meth:`~.claims.ClaimResult.to_dict`), or ``by_point`` one per point:
        ``{"point", "borrowed", "claims"}``."""
        points = self.selection.points
        if not self.by_point:
            return [r.to_dict() for r in points[0].claims]
        return [
            {"point": p.label, "borrowed": list(p.borrowed), "claims": [c.to_dict() for c in p.claims]} for p in points
        ]

    def text(self) -> str:
        """In words: each claim's verdict and tests, then the final errors; ``by_point``, the claims atlas."""
        sel = self.selection
        if self.by_point:
            return "\n".join(_atlas_lines(sel))
        return "\n".join([*_claims_lines(sel.points[0].claims, sel.protocol, sel.source), *_final_error_lines(sel)])


def _atlas_lines(sel: PointSelection) -> list[str]:
    import polars as pl

    at = sel.atlas()
    labels = [p.label for p in sel.points]
    w = max(16, *(len(x) for x in labels))
    out = [f"claims atlas on {sel.source}: verdict (tests holding) per point"]
    out.append(f"  {'claim':5s} " + " ".join(f"{x:>{w}s}" for x in labels))
    for n in sorted(set(at["claim"].to_list())):
        cells = []
        for lab in labels:
            x = at.filter((pl.col("claim") == n) & (pl.col("variant") == lab))
            cells.append(f"{x['verdict'][0]} {x['parts'][0]}" if x.height else "-")
        out.append(f"  {n:<5d} " + " ".join(f"{c:>{w}s}" for c in cells))
    return out


def _claims_lines(results: list[ClaimResult], protocol: str, source: str) -> list[str]:
    out = [f"claims on {source} (protocol {protocol})"]
    if protocol != "paper":
        out.append(
            f"  the {protocol} protocol is for looking: too few seeds or movements to decide claims "
            "(docs/claims.md); verdicts are reported, none is expected"
        )
    for r in results:
        need = (
            ""
            if r.seeds_needed is None
            else f"; seeds its observed effects would need {r.seeds_needed:.0f}"
            if r.seeds_needed < 1e9
            else "; seeds its observed effects would need: inf"
        )
        out.append(
            f"\nclaim {r.claim}: {r.verdict.upper()} ({r.parts} tests hold{need}){' (expected)' if r.expected else ''}"
        )
        out.append(f'  "{r.sentence}"')
        if r.note:
            out.append(f"  {r.note}")
        for t in r.tests:
            p = "" if t.p is None else f" p={t.p:.2g} holm={t.p_holm:.2g}"
            eff = "" if t.effect is None else f" effect {t.effect:+.3g} [{t.low:+.3g}, {t.high:+.3g}] d={t.d:+.2f}"
            soi = f" (smallest effect of interest {t.sesoi:.2g})" if t.sesoi else ""
            nd = (
                "" if t.needed is None else f"; seeds for it {t.needed:.0f}" if t.needed < 1e9 else "; seeds for it inf"
            )
            note = f"; {t.note}" if t.note else ""
            out.append(f"  [{t.verdict[0]}] {t.name} (n={t.n}): mean {t.value:.4g}{p}{eff}{soi}{nd}{note}")
    return out


def _final_error_lines(sel: PointSelection) -> list[str]:
    import polars as pl

    from ..experiment import ALGORITHMS

    summary = sel.final_errors()
    out = ["\nfinal errors (mean ± s.d. over runs; 'mean' = the mean over the kinds):"]
    kinds = sorted(set(summary["kind"].to_list()), key=lambda k: (k != "mean", k))
    out.append(f"  {'algorithm':12s} " + " ".join(f"{k:>18s}" for k in kinds))
    for a in [a for a in ALGORITHMS if a in set(summary["algorithm"].to_list())]:
        cells = []
        for k in kinds:
            row = summary.filter((pl.col("algorithm") == a) & (pl.col("kind") == k))
            cells.append(f"{row['mean'][0]:.4f} ± {row['sd'][0] or 0:.4f}" if row.height else "")
        out.append(f"  {a:12s} " + " ".join(f"{c:>18s}" for c in cells))
    return out
