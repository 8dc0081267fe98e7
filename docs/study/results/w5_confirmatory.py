"""W5 on the confirmatory runs (docs/study/world.md registers it on base "and on the confirmatory runs"): the
throw benchmark's far tail, re-evaluated from the stored movements; the paired gap change and claim 7's tests.

    python docs/study/results/w5_confirmatory.py > docs/study/results/w5-confirmatory.txt
"""

import dataclasses

import polars as pl

from sgim_repro.analysis import select_points
from sgim_repro.paper_figures.studies import gap_table, world_views


def main() -> None:
    pl.Config.set_tbl_rows(50)
    pl.Config.set_tbl_cols(20)
    pl.Config.set_tbl_width_chars(250)
    (point,) = select_points(runs="docs/study/confirm.toml", group_by="variant").points
    base = dataclasses.replace(point, label="base")  # the views are defined on a point named base
    views = [v for v in world_views([base]) if v.label == "base @ far tail"]
    print("== gaps: confirmatory runs, whole throw benchmark and far tail (paired)")
    print(gap_table([base], views))
    for v in views:
        for c in v.claims:
            if c.claim == 7:
                print(f"== claim 7 on the far tail: {c.verdict}")
                for t in c.tests:
                    print(
                        f"  {t.name:45s} {t.verdict:9s} value {t.value:.5f} effect {t.effect:+.5f} "
                        f"[{t.low:+.5f}, {t.high:+.5f}] Holm p {t.p_holm:.2g}"
                    )


if __name__ == "__main__":
    main()
