"""Print the world study's numbers: the atlas of every point and registered view, the gap table, W1's and W2's
level tables, SGIM-ACTS against SGIM-D and every test (the report's tables, as polars frames and Python values).

    python docs/study/results/world_numbers.py docs/study/world-run.toml > world-run-numbers.txt
"""

import sys

import polars as pl

from sgim_repro.analysis import select_points
from sgim_repro.analysis.study import atlas
from sgim_repro.paper_figures.studies import build_extras


def main(src: str) -> None:
    pl.Config.set_tbl_rows(200)
    pl.Config.set_tbl_cols(30)
    pl.Config.set_fmt_str_lengths(60)
    pl.Config.set_tbl_width_chars(250)
    points = list(select_points(runs=src, group_by="variant").points)
    ex = build_extras(points[:1], world=(src, points), say=lambda m: print("#", m, file=sys.stderr))
    print("== atlas (points)")
    print(atlas(points))
    print("== atlas (views)")
    print(atlas(ex.world_views))
    print("== gaps")
    print(ex.world_gaps)
    for title, table in ex.levels:
        print("== level:", title)
        print(table)
    print("== schedule")
    for row in ex.schedule:
        print(row)
    for p in points + ex.world_views:
        print("== tests", p.label)
        for c in p.claims:
            print(f"claim {c.claim}: {c.verdict}")
            for t in c.tests:
                print("   ", t)


if __name__ == "__main__":
    main(sys.argv[1])
