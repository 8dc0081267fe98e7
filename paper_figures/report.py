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
from sgim_repro.experiment import ALGORITHMS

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
                _f(t.p, 2),
                _f(t.p_holm, 2),
                str(t.n),
                _f(t.needed, 3),
                t.verdict,
            ]
        )
    return rows


TEST_HEADER = ["test", "mean", "effect [95% CI]", "d", "p", "Holm p", "runs", "seeds needed", "verdict"]


def markdown(points: list[Point], figures: dict[str, Path], command: str, files: str) -> str:
    """The report as Markdown; ``figures`` maps a figure stem to its PNG (linked as ``files/<name>``)."""
    base = points[0]
    at = atlas(points)
    labels = [p.label for p in points]
    lines = [
        "# Reproduction report: SGIM-ACTS (Nguyen & Oudeyer, Paladyn 2012)",
        "",
        f"Regenerate: `{command}`",
        "",
        "Each of the paper's result sentences, the figure that shows it, the statistic that decides it on the "
        f"runs of `{base.label}` (docs/claims.md), and its verdict in every variant of the study (the claims "
        "atlas; docs/study/README.md). Verdicts: *holds* (Holm p < 0.01), *fails* (contradicted, or enough "
        "seeds for the effect seen and still not significant), *undecided* (too few seeds for the effect "
        "seen: the seeds it would need are given).",
        "",
        "## Provenance",
        "",
        _table(["what", "value"], provenance(base)),
        "",
        "## The claims at a glance",
        "",
    ]
    rows = []
    for c in base.claims:
        row = [str(c.claim), c.text, f"**{c.verdict}** ({c.parts})", _f(c.seeds_needed, 3)]
        rows.append(row)
    lines += [_table(["claim", "what is tested", f"{base.label}", "seeds needed"], rows), ""]
    lines += ["## The claims atlas", "", "Verdict (tests holding) of each claim in each variant.", ""]
    arows = []
    for n in sorted(set(at["claim"].to_list())):
        r = [str(n)]
        for lab in labels:
            x = at.filter((pl.col("claim") == n) & (pl.col("variant") == lab))
            r.append(f"{x['verdict'][0]} ({x['parts'][0]})" if x.height else "-")
        arows.append(r)
    lines += [_table(["claim", *labels], arows), ""]
    for c in base.claims:
        fig = CLAIM_FIGURE.get(c.claim)
        lines += [f"## Claim {c.claim}: {c.verdict}", "", f"> {c.sentence}", "", c.text, ""]
        if fig in figures:
            lines += [f"![{fig}]({files}/{figures[fig].name})", ""]
        if c.note:
            lines += [c.note, ""]
        lines += [_table(TEST_HEADER, _claim_rows(c)), ""]
        row = at.filter(pl.col("claim") == c.claim)
        lines += [
            "Atlas row: "
            + "; ".join(f"{v} {d} ({p})" for v, d, p in zip(row["variant"], row["verdict"], row["parts"], strict=True)),
            "",
        ]
    fe = final_error_table(points)
    lines += [
        "## Final errors",
        "",
        "Mean ± s.d. over each variant's own runs (fraction of the diagonal), per kind; `mean`: the mean over the kinds.",
        "",
    ]
    frows = []
    for lab in labels:
        sub = fe.filter(pl.col("variant") == lab)
        for a in [a for a in ALGORITHMS if a in set(sub["algorithm"].to_list())]:
            cells = [lab, a]
            for k in ("mean", "throw", "place"):
                x = sub.filter((pl.col("algorithm") == a) & (pl.col("kind") == k))
                cells.append(f"{x['mean'][0]:.4f} ± {x['sd'][0] or 0:.4f}" if x.height else "-")
            cells.append(str(sub.filter(pl.col("algorithm") == a)["runs"][0]))
            frows.append(cells)
    lines += [_table(["variant", "algorithm", "mean", "throw", "place", "runs"], frows), ""]
    meas = run_measures(base)
    stored = meas.filter(pl.col("measure").str.starts_with("stored "))
    if stored.height:
        kinds = sorted(set(stored["measure"].to_list()))
        lines += [
            f"## Stored outcomes ({base.label})",
            "",
            "Mean over runs of the distinct outcomes stored per type at the end (a replayed policy stores a "
            "duplicate once). In this deterministic world the "
            "benchmark error is also the coverage of the benchmark: the inverse model's outcome for a point is "
            "the nearest stored outcome of its type.",
            "",
        ]
        srows = []
        for a in [a for a in ALGORITHMS if a in set(stored["algorithm"].to_list())]:
            sub = stored.filter(pl.col("algorithm") == a)
            srows.append([a, *(f"{sub.filter(pl.col('measure') == k)['value'].mean():.0f}" for k in kinds)])
        lines += [_table(["algorithm", *(k.removeprefix("stored ") for k in kinds)], srows), ""]
    if len(points) > 1:
        cmp = compare_to_base(points)
        lines += [
            "## Predictions",
            "",
            f"Each variant's own runs against `{base.label}`'s: difference of means with its 95% Welch t interval, "
            "and a two-sided Mann-Whitney p (uncorrected; reported, not used to choose).",
            "",
        ]
        for lab in labels[1:]:
            lines += [f"### {lab}", "", f"Prediction: {PREDICTIONS.get(lab, '-')}", ""]
            sub = cmp.filter(pl.col("variant") == lab)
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
            lines += [_table(["algorithm", "measure", lab, base.label, "difference [95% CI]", "p"], prow), ""]
    return "\n".join(lines).rstrip() + "\n"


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
        if m := re.match(r"^(#{1,3}) (.*)$", line):
            n = len(m.group(1))
            out.append(f"<h{n}>{_inline(m.group(2))}</h{n}>")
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


def write_report(points: list[Point], out: Path, command: str, stem: str = "reproduction") -> list[Path]:
    """Write ``out/<stem>.md`` (figures in ``out/<stem>_files/``) and ``out/<stem>.html``; return the paths."""
    from . import FIGURES
    from .style import save

    files = out / f"{stem}_files"
    figures: dict[str, Path] = {}
    written: list[Path] = []
    base = points[0]
    files.mkdir(parents=True, exist_ok=True)
    for number, (module, _) in FIGURES.items():
        table = module.data(base.tables)
        table.write_csv(files / f"fig{number}.csv")
        written.append(files / f"fig{number}.csv")
        for name, fig in module.plot(table).items():
            paths = save(fig, files, name)
            (files / f"{name}.svg").unlink()  # the PNG is what the pages show
            figures[name] = paths[0]
            written.append(paths[0])
    md = markdown(points, figures, command, files.name)
    md_path = out / f"{stem}.md"
    md_path.write_text(md)
    html_path = out / f"{stem}.html"
    html_path.write_text(to_html(md, {p.name: p.read_bytes() for p in figures.values()}))
    return [md_path, html_path, *written]
