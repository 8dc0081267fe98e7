"""Print the world study's numbers (atlas per point and view, gaps, levels, SGIM-ACTS vs SGIM-D)."""
import sys
import polars as pl
from sgim_repro.analysis import select_points
from sgim_repro.analysis.study import atlas
from sgim_repro.paper_figures.studies import build_extras

pl.Config.set_tbl_rows(200); pl.Config.set_tbl_cols(30); pl.Config.set_fmt_str_lengths(60); pl.Config.set_tbl_width_chars(250)
src = sys.argv[1]
sel = select_points(runs=src, group_by="variant")
pts = list(sel.points)
ex = build_extras(pts[:1], world=(src, pts), say=lambda m: print("#", m, file=sys.stderr))
print("== atlas (points)"); print(atlas(pts))
print("== atlas (views)"); print(atlas(ex.world_views))
print("== gaps"); print(ex.world_gaps)
for title, t in ex.levels:
    print("== level:", title); print(t)
print("== schedule")
for row in ex.schedule:
    print(row)
for p in pts + ex.world_views:
    print("== tests", p.label)
    for c in p.claims:
        print(f"claim {c.claim}: {c.verdict}")
        for t in c.tests:
            print("   ", t)
