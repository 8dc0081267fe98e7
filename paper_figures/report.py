"""The reproduction report: for each of the paper's result sentences, our figure, the claim's statistic
and verdict, its row of the claims atlas, and the provenance of the runs.

Written as Markdown (figures as PNG files beside it, in ``<stem>_files/``) and as one self-contained HTML
page (figures embedded as base64 PNG). Nothing in it depends on the clock or the machine: the same runs
give the same bytes.
"""

from __future__ import annotations

import base64
import hashlib
import html
import json
import math
import re
from pathlib import Path

import polars as pl

from sgim_repro.analysis.claims import ClaimResult
from sgim_repro.analysis.study import Point, atlas, compare_to_base, final_error_table, run_measures
from sgim_repro.experiment import ALGORITHMS, EXTRA_ALGORITHMS

from .studies import Extras, view_description

#: Resolution of the report's figures: sharp on a screen at the page's width, the HTML page a few MB (the
#: 300 dpi PNGs and the SVGs are what ``figure`` writes).
REPORT_DPI = 150
#: The figure that shows each claim (spec §6-7).
CLAIM_FIGURE = {1: "fig3a", 2: "fig3b", 3: "fig3b", 4: "fig4a", 5: "fig4b", 6: "fig5", 7: "fig3b", 8: "fig3b"}
#: The study's hypotheses and the measures their predictions name (docs/study/README.md).
PREDICTIONS = {
    "p2-heavy": "H1: more stored throws and a lower final throw error of SGIM-ACTS",
    "window-40": "H1: a lower late place share",
    "max-goals-50": "H1: no direction stated",
    "young-max": "H2: a smaller per-run |emulation-2 - emulation-3| share; claim 4's 'same proportion' closer to holding",
    "non-random": "H3: a higher autonomous share and a higher per-run autonomous-share tau",
    "signed": "H3: a higher autonomous share and a higher per-run autonomous-share tau",
    "subspace-mean": "H4: a lower late place share and a lower final throw error of SGIM-ACTS",
    "mimicry-random": "H5: the mimicry baselines' error falls more and ends lower than with nearest requests",
    "mimicry-near": "H5: between nearest and random",
    "social-cost-2": "H6: a higher autonomous share and autonomous-share tau; final error not lower",
    "v-place-0.2": "H7: lower final place error of random and SAGG-RIAC; a smaller gap to emulation-2/3 at placing",
}


def _f(v, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "inf" if isinstance(v, float) and math.isinf(v) else "-"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def _table(header: list[str], rows: list[list[str]]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(c.replace("|", "\\|") for c in r) + " |" for r in rows]
    return "\n".join(out)


def provenance(point: Point) -> list[list[str]]:
    """Rows (what, value) naming the runs: algorithms, seeds, config hashes, world, versions, a digest."""
    recs = point.records
    seeds = sorted({r.seed for r in recs})
    digest = hashlib.sha256()
    for r in sorted(recs, key=lambda r: (r.algorithm, r.seed, r.archive.path.as_posix())):
        digest.update(hashlib.sha256(r.archive.path.read_bytes()).digest())
    started = [r.archive.started() for r in recs]
    cfgs = sorted({(s.algorithm, s.config_hash) for s in started if s})
    worlds = sorted({s.world_data_hash for s in started if s})
    versions = sorted({json.dumps(r.archive.metadata.get("versions", {}), sort_keys=True) for r in recs})
    return [
        ["runs", str(len(recs))],
        ["seeds", f"{seeds[0]}-{seeds[-1]} ({len(seeds)})" if seeds else "-"],
        ["budget", f"{point.tables['runs']['movements'].max()} movements"],
        ["config hashes", ", ".join(f"{a} {h}" for a, h in cfgs)],
        ["world data hash", ", ".join(worlds)],
        ["package versions", "; ".join(versions)],
        ["sha256 of the archives (in order)", digest.hexdigest()],
    ]


def _claim_rows(c: ClaimResult) -> list[list[str]]:
    rows = []
    for t in c.tests:
        rows.append(
            [
                t.name,
                _f(t.value, 4),
                f"{_f(t.effect, 3)} [{_f(t.low, 3)}, {_f(t.high, 3)}]",
                _f(t.d, 2),
                _f(t.sesoi, 2) if t.sesoi else "0",
                _f(t.p, 2),
                _f(t.p_holm, 2),
                str(t.n),
                _f(t.needed, 3),
                t.verdict,
                t.note,
            ]
        )
    return rows


TEST_HEADER = [
    "test",
    "mean",
    "effect [95% CI]",
    "d",
    "smallest effect of interest",
    "p",
    "Holm p",
    "runs",
    "seeds for the observed d",
    "verdict",
    "note",
]


def _verdict_cell(c: ClaimResult | None) -> str:
    return f"{c.verdict} ({c.parts})" if c is not None else "-"


def _atlas_rows(points: list[Point]) -> tuple[list[str], list[list[str]]]:
    at = atlas(points)
    labels = [p.label for p in points]
    rows = []
    for n in sorted(set(at["claim"].to_list())):
        r = [str(n)]
        for lab in labels:
            x = at.filter((pl.col("claim") == n) & (pl.col("variant") == lab))
            r.append(f"{x['verdict'][0]} ({x['parts'][0]})" if x.height else "-")
        rows.append(r)
    return ["claim", *labels], rows


def _details(summary: str, body: list[str]) -> list[str]:
    """A collapsed section (GitHub Markdown and the HTML page both fold it)."""
    return ["<details>", f"<summary>{html.escape(summary)}</summary>", "", *body, "</details>", ""]


def _per_test(points: list[Point], title: str) -> list[str]:
    out = []
    for p in points:
        body = []
        for c in p.claims:
            body += [f"**Claim {c.claim}: {c.verdict} ({c.parts})**", ""]
            if c.tests:
                body += [_table(TEST_HEADER, _claim_rows(c)), ""]
            elif c.note:
                body += [c.note, ""]
        out += _details(f"{title} {p.label}: every test", body)
    return out


def _differs(a: list[ClaimResult], b: list[ClaimResult]) -> list[int]:
    return [x.claim for x, y in zip(a, b, strict=True) if x.verdict != y.verdict or x.parts != y.parts]


def markdown(
    points: list[Point], figures: dict[str, Path], command: str, files: str, extras: Extras | None = None
) -> str:
    """The report as Markdown; ``figures`` maps a figure stem to its PNG (linked as ``files/<name>``)."""
    ex = extras or Extras()
    base = points[0]
    explo = ex.exploratory[0] if ex.exploratory else None
    rest = ex.readings.get("rest", (None, None))[1]
    firsts = ex.readings.get("first-stored", (None, None))[1]
    lines = [
        "# Reproduction report: SGIM-ACTS (Nguyen & Oudeyer, Paladyn 2012)",
        "",
        f"Regenerate: `{command}`",
        "",
        "Each of the paper's result sentences, the figure that shows it, the statistic that decides it "
        f"(docs/claims.md) on the runs of `{base.label}`"
        + (" (the confirmatory seeds, docs/study/confirm.md), beside the exploratory seeds" if explo else "")
        + ", and its verdict in every variant. Verdicts: *holds* (Holm p < 0.01), *fails* (not significant, and "
        "the 95% interval reaches the side the claim denies while excluding every effect of interest in the "
        "claimed direction), *undecided* (otherwise). The seeds an observed effect would need are reported, "
        "and label nothing.",
        "",
        "## Provenance",
        "",
        _table(["what", "value"], provenance(base)),
        "",
    ]
    if explo is not None:
        lines += [f"Exploratory runs (`{ex.exploratory_source}`, point `{explo.label}`):", ""]
        lines += [_table(["what", "value"], provenance(explo)), ""]
    lines += ["## The claims at a glance", ""]
    header = ["claim", "what is tested", f"`{base.label}` (seeds {_seed_span(base)})"]
    if explo is not None:
        header.append("exploratory (seeds " + _seed_span(explo) + ")")
    if rest is not None:
        header += ["empty subspace: rest", "flat from first stored"]
    rows = []
    for i, c in enumerate(base.claims):
        row = [str(c.claim), c.text, f"**{c.verdict}** ({c.parts})"]
        if explo is not None:
            row.append(_verdict_cell(explo.claims[i]))
        if rest is not None:
            row += [_verdict_cell(rest[i]), _verdict_cell(firsts[i])]
        rows.append(row)
    lines += [_table(header, rows), ""]
    if explo is not None:
        diff = _differs(base.claims, explo.claims)
        lines += [
            "Confirmatory and exploratory verdicts "
            + (
                f"differ for claim(s) {', '.join(map(str, diff))}; the confirmatory one is the verdict."
                if diff
                else "agree for every claim."
            ),
            "",
        ]
    if rest is not None:
        verdicts = sorted(
            {x.claim for alt in (rest, firsts) for x, y in zip(base.claims, alt, strict=True) if x.verdict != y.verdict}
        )
        parts = sorted(set(_differs(base.claims, rest)) | set(_differs(base.claims, firsts)))
        lines += [
            "Verdicts that depend on the empty-subspace reading (docs/claims.md): "
            + (f"claim(s) {', '.join(map(str, verdicts))}" if verdicts else "none")
            + (
                f"; tests that do: in claim(s) {', '.join(map(str, parts))} (the readings' columns above)."
                if parts
                else "."
            ),
            "",
        ]
    for c in base.claims:
        fig = CLAIM_FIGURE.get(c.claim)
        lines += [f"## Claim {c.claim}: {c.verdict}", "", f"> {c.sentence}", "", c.text, ""]
        if fig in figures:
            lines += [f"![{fig}]({files}/{figures[fig].name})", ""]
        if c.note:
            lines += [c.note, ""]
        lines += [_table(TEST_HEADER, _claim_rows(c)), ""]
        for name, reading in (("rest", rest), ("first-stored", firsts)):
            if reading is None:
                continue
            alt = reading[c.claim - 1]
            if alt.verdict != c.verdict or alt.parts != c.parts or c.claim == 3:
                what = (
                    "evaluated under the rest rule"
                    if name == "rest"
                    else "flatness from each run's first stored outcome"
                )
                body = [_table(TEST_HEADER, _claim_rows(alt)), ""] if alt.tests else [alt.note, ""]
                if name == "rest" and c.claim == 3 and "fig3b-rest" in figures:
                    body = [f"![fig3b-rest]({files}/{figures['fig3b-rest'].name})", "", *body]
                lines += _details(f"Claim {c.claim} {what}: {alt.verdict} ({alt.parts})", body)
        if explo is not None:
            ec = explo.claims[c.claim - 1]
            lines += _details(
                f"Claim {c.claim} on the exploratory seeds: {ec.verdict} ({ec.parts})",
                [_table(TEST_HEADER, _claim_rows(ec)), ""] if ec.tests else [ec.note, ""],
            )
        for title, pts in (("ablation", ex.exploratory), ("world", ex.world + ex.world_views)):
            if len(pts) > 1:
                at = atlas(pts).filter(pl.col("claim") == c.claim)
                lines += [
                    f"Atlas row ({title}): "
                    + "; ".join(
                        f"{v} {d} ({p})" for v, d, p in zip(at["variant"], at["verdict"], at["parts"], strict=True)
                    ),
                    "",
                ]
    if len(points) > 1:
        h, r = _atlas_rows(points)
        lines += [
            "## The claims atlas",
            "",
            "Verdict (tests holding) of each claim in each variant.",
            "",
            _table(h, r),
            "",
        ]
        lines += _predictions(points, "this study")
        lines += _per_test(points[1:], "Variant")
    lines += _schedule_section(ex)
    lines += _mechanism_section(ex)
    if len(ex.exploratory) > 1:
        h, r = _atlas_rows(ex.exploratory)
        lines += [
            "## The ablation study's claims atlas",
            "",
            f"Exploratory seeds, `{ex.exploratory_source}` (docs/study/README.md). Verdict (tests holding) of "
            "each claim in each variant, under the amended rules.",
            "",
            _table(h, r),
            "",
        ]
        lines += _predictions(ex.exploratory)
        lines += _per_test(ex.exploratory[1:], "Ablation variant")
    if len(ex.world) > 1:
        lines += _world_section(ex)
    lines += _final_errors(points + ex.exploratory[:1])
    lines += _stored(base)
    if ex.runs:
        lines += [
            "## Every run",
            "",
            "Every run the report reads, by study and point (a point's borrowed runs are its base's, listed there).",
            "",
            _table(["study", "point", "algorithms", "seeds", "runs", "movements"], ex.runs),
            "",
        ]
    return "\n".join(lines).rstrip() + "\n"


def _seed_span(p: Point) -> str:
    seeds = sorted({r.seed for r in p.records})
    return f"{seeds[0]}-{seeds[-1]}" if seeds else "-"


def _schedule_section(ex: Extras) -> list[str]:
    if not ex.schedule:
        return []
    rows = [
        [
            title,
            label,
            f"{r['runs'][0]} / {r['runs'][1]}",
            f"{r['sgim_acts']:.5f}",
            f"{r['sgim_d']:.5f}",
            f"{r['diff']:+.5f} [{r['low']:+.5f}, {r['high']:+.5f}]",
            _f(r["p_active"], 2),
            _f(r["p_schedule"], 2),
            r["verdict"],
        ]
        for title, label, r in ex.schedule
    ]
    return [
        "## Active choice against a schedule: SGIM-ACTS and SGIM-D",
        "",
        "Final error (mean over the kinds); SGIM-ACTS - SGIM-D with its 95% Welch interval; one-sided exact "
        "Mann-Whitney p of each direction; at alpha 0.01 (docs/study/world.md).",
        "",
        _table(
            [
                "study",
                "point",
                "runs",
                "SGIM-ACTS",
                "SGIM-D",
                "difference [95% CI]",
                "p (active < schedule)",
                "p (schedule < active)",
                "verdict",
            ],
            rows,
        ),
        "",
    ]


def _mechanism_section(ex: Extras) -> list[str]:
    if not ex.mechanisms:
        return []
    out = [
        "## Mechanisms of claims 7 and 8",
        "",
        "Per algorithm and subspace, at the final evaluation: distinct stored outcomes of the type, the final "
        "error, error x sqrt(stored) (the coverage of a 2-D benchmark by n points scales as 1/sqrt(n): equal "
        "values mean equally well-placed outcomes, a higher one worse-placed ones), Spearman's rho between a "
        "benchmark point's error (mean over runs) and its distance to the nearest demonstration, and the mean "
        "error over the third of the points nearest the demonstrations and the farthest third. In this "
        "deterministic world a point's error is its distance to the nearest stored outcome of its type.",
        "",
    ]
    for title, t in ex.mechanisms:
        rows = [
            [
                r["algorithm"],
                r["kind"],
                str(r["runs"]),
                f"{r['stored']:.0f}",
                f"{r['error']:.5f}",
                f"{r['error_sqrt_n']:.3f}",
                _f(r["rho_demo"], 2),
                f"{r['near_third']:.5f}",
                f"{r['far_third']:.5f}",
            ]
            for r in t.iter_rows(named=True)
        ]
        out += [
            f"### {title}",
            "",
            _table(
                [
                    "algorithm",
                    "kind",
                    "runs",
                    "stored",
                    "final error",
                    "error x sqrt(stored)",
                    "rho (error, demo distance)",
                    "near third",
                    "far third",
                ],
                rows,
            ),
            "",
        ]
    return out


def _world_section(ex: Extras) -> list[str]:
    pts = ex.world + ex.world_views
    h, r = _atlas_rows(pts)
    out = [
        "## The world study",
        "",
        f"`{ex.world_source}`, registered in docs/study/world.md before its runs. Verdict (tests holding) of each "
        "claim in each world variant and view. A view is a point's runs evaluated again on the default "
        "benchmark, or a part of it:",
        "",
    ]
    out += [f"- `{v.label}`: {view_description(v.label)}" for v in ex.world_views]
    out += ["", _table(h, r), ""]
    if ex.world_gaps is not None and ex.world_gaps.height:
        rows = [
            [
                g["variant"],
                g["against"],
                f"{g['other']} ({g['kind']})",
                f"{g['gap']:+.3f} [{g['low']:+.3f}, {g['high']:+.3f}]",
                f"{g['ratio']:.2f}",
                "-" if g["shrinks"] == "" else f"{g['change']:+.3f} [{g['change_low']:+.3f}, {g['change_high']:+.3f}]",
                g["shrinks"] or "-",
            ]
            for g in ex.world_gaps.iter_rows(named=True)
        ]
        out += [
            "### Gaps",
            "",
            "G = mean ln(final error) of SGIM-ACTS - that of the other algorithm (positive: SGIM-ACTS worse), "
            "with its 95% interval; the ratio of the geometric means; its change against the reference and "
            "whether 'the gap shrinks' is shown (interval of the change below 0), contradicted (above 0) or not "
            "shown.",
            "",
            _table(
                ["point", "reference", "against", "gap G [95% CI]", "ratio", "change [95% CI]", "the gap shrinks"], rows
            ),
            "",
        ]
    for title, t in ex.levels:
        rows = [
            [
                r["algorithm"],
                r["kind"],
                f"{r['mean']:.5f}",
                f"{r['base_mean']:.5f}",
                f"{r['diff']:+.5f} [{r['low']:+.5f}, {r['high']:+.5f}]",
                _f(r["p"], 2),
            ]
            for r in t.iter_rows(named=True)
        ]
        out += [
            f"### {title}",
            "",
            _table(["algorithm", "kind", "point", "reference", "difference [95% CI]", "p"], rows),
            "",
        ]
    out += _predictions(ex.world, "world")
    out += _per_test(ex.world[1:] + ex.world_views, "World point")
    return out


def _predictions(points: list[Point], which: str = "ablation") -> list[str]:
    base = points[0]
    cmp = compare_to_base(points)
    out = [
        f"## Predictions ({which})",
        "",
        f"Each variant's own runs against `{base.label}`'s: difference of means with its 95% Welch t interval, and "
        "a two-sided Mann-Whitney p (uncorrected; reported, not used to choose). The change of error is final - "
        "early (the first evaluation at or after 10% of the budget).",
        "",
    ]
    for p in points[1:]:
        pred = PREDICTIONS.get(p.label)
        out += [f"### {p.label}", ""] + ([f"Prediction: {pred}", ""] if pred else [])
        sub = cmp.filter(pl.col("variant") == p.label)
        prow = [
            [
                r["algorithm"],
                r["measure"],
                f"{r['mean']:.4g}",
                f"{r['base_mean']:.4g}",
                f"{r['diff']:.3g} [{r['low']:.3g}, {r['high']:.3g}]",
                f"{r['p']:.2g}",
            ]
            for r in sub.iter_rows(named=True)
        ]
        out += _details(
            f"{p.label}: {sub.height} measures",
            [_table(["algorithm", "measure", p.label, base.label, "difference [95% CI]", "p"], prow), ""],
        )
    return out


def _final_errors(points: list[Point]) -> list[str]:
    fe = final_error_table(points)
    out = [
        "## Final errors",
        "",
        "Mean ± s.d. over each point's own runs (fraction of the diagonal), per kind; `mean`: the mean over the kinds.",
        "",
    ]
    frows = []
    for lab in [p.label for p in points]:
        sub = fe.filter(pl.col("variant") == lab)
        for a in [a for a in (*ALGORITHMS, *EXTRA_ALGORITHMS) if a in set(sub["algorithm"].to_list())]:
            cells = [lab, a]
            for k in ("mean", "throw", "place"):
                x = sub.filter((pl.col("algorithm") == a) & (pl.col("kind") == k))
                cells.append(f"{x['mean'][0]:.4f} ± {x['sd'][0] or 0:.4f}" if x.height else "-")
            cells.append(str(sub.filter(pl.col("algorithm") == a)["runs"][0]))
            frows.append(cells)
    return [*out, _table(["variant", "algorithm", "mean", "throw", "place", "runs"], frows), ""]


def _stored(base: Point) -> list[str]:
    meas = run_measures(base)
    stored = meas.filter(pl.col("measure").str.starts_with("stored "))
    if not stored.height:
        return []
    kinds = sorted(set(stored["measure"].to_list()))
    out = [
        f"## Stored outcomes ({base.label})",
        "",
        "Mean over runs of the distinct outcomes stored per type at the end (a replayed policy stores a duplicate "
        "once). In this deterministic world the benchmark error is also the coverage of the benchmark: the "
        "inverse model's outcome for a point is the nearest stored outcome of its type.",
        "",
    ]
    srows = []
    for a in [a for a in (*ALGORITHMS, *EXTRA_ALGORITHMS) if a in set(stored["algorithm"].to_list())]:
        sub = stored.filter(pl.col("algorithm") == a)
        srows.append([a, *(f"{sub.filter(pl.col('measure') == k)['value'].mean():.0f}" for k in kinds)])
    return [*out, _table(["algorithm", *(k.removeprefix("stored ") for k in kinds)], srows), ""]


def _inline(text: str) -> str:
    t = html.escape(text)
    t = re.sub(r"\*\*(.+?)\*\*", r"<b>\1</b>", t)
    t = re.sub(r"\*(.+?)\*", r"<i>\1</i>", t)
    return re.sub(r"`(.+?)`", r"<code>\1</code>", t)


def to_html(md: str, images: dict[str, bytes]) -> str:
    """A self-contained HTML page of the report's Markdown (only the constructs :func:`markdown` writes);
    ``images`` maps a linked file name to its PNG bytes, embedded."""
    out = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8"><title>sgim-repro reproduction report</title>',
        "<style>body{font-family:sans-serif;max-width:1100px;margin:2em auto;line-height:1.4}"
        "table{border-collapse:collapse;font-size:0.85em;margin:0.5em 0}td,th{border:1px solid #ccc;padding:2px 6px}"
        "blockquote{color:#444;border-left:4px solid #ccc;margin:0;padding-left:1em}img{max-width:100%}</style>",
        "</head><body>",
    ]
    rows: list[str] = []

    def flush() -> None:
        if rows:
            cells = [[c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", r.strip())[1:-1]] for r in rows]
            body = [cells[0], *cells[2:]]
            out.append("<table>")
            for i, r in enumerate(body):
                tag = "th" if i == 0 else "td"
                out.append("<tr>" + "".join(f"<{tag}>{_inline(c)}</{tag}>" for c in r) + "</tr>")
            out.append("</table>")
            rows.clear()

    for line in md.splitlines():
        if line.startswith("|"):
            rows.append(line)
            continue
        flush()
        if line in ("<details>", "</details>") or (line.startswith("<summary>") and line.endswith("</summary>")):
            out.append(line)  # written by _details, its summary already escaped
        elif m := re.match(r"^(#{1,4}) (.*)$", line):
            n = len(m.group(1))
            out.append(f"<h{n}>{_inline(m.group(2))}</h{n}>")
        elif line.startswith("- "):
            out.append(f"<ul><li>{_inline(line[2:])}</li></ul>")
        elif m := re.match(r"^!\[(.*?)\]\((.*?)\)$", line):
            name = Path(m.group(2)).name
            data = base64.b64encode(images[name]).decode() if name in images else ""
            out.append(f'<p><img alt="{html.escape(m.group(1))}" src="data:image/png;base64,{data}"></p>')
        elif line.startswith("> "):
            out.append(f"<blockquote>{_inline(line[2:])}</blockquote>")
        elif line.strip():
            out.append(f"<p>{_inline(line)}</p>")
    flush()
    out.append("</body></html>")
    return "\n".join(out) + "\n"


def write_report(
    points: list[Point], out: Path, command: str, stem: str = "reproduction", extras: Extras | None = None
) -> list[Path]:
    """Write ``out/<stem>.md`` (figures in ``out/<stem>_files/``) and ``out/<stem>.html``; return the paths.

    The figures are drawn from the first point's runs; with ``extras.readings``, Fig. 3 also under the rest
    rule (``fig3a-rest``, ``fig3b-rest``)."""
    from sgim_repro.plotting import render
    from sgim_repro.storage import atomic_folder, write_bytes_atomic

    from . import FIGURES, fig3

    files = out / f"{stem}_files"
    images: dict[str, bytes] = {}  # file name -> bytes: everything is made before anything is written
    tables: dict[str, bytes] = {}
    base = points[0]

    def draw(module, source, suffix: str, csv_name: str) -> None:
        table = module.data(source)
        tables[csv_name] = table.write_csv().encode()
        for name, fig in module.plot(table).items():
            images[f"{name}{suffix}.png"] = render(fig, REPORT_DPI)["png"]  # the PNG is what the pages show

    for number, (module, _) in FIGURES.items():
        draw(module, base.tables, "", f"fig{number}.csv")
    if extras is not None and "rest" in extras.readings:
        draw(fig3, extras.readings["rest"][0], "-rest", "fig3-rest.csv")
    figures = {Path(n).stem: files / n for n in images}
    md = markdown(points, figures, command, files.name, extras)
    out.mkdir(parents=True, exist_ok=True)
    with atomic_folder(files) as tmp:  # the figures' folder replaced as a whole (a link there: replaced)
        for name, data in {**tables, **images}.items():
            (tmp / name).write_bytes(data)
    md_path, html_path = out / f"{stem}.md", out / f"{stem}.html"
    write_bytes_atomic(md_path, md.encode())
    write_bytes_atomic(html_path, to_html(md, images).encode())
    return [md_path, html_path, *(files / n for n in tables), *(files / n for n in images)]
