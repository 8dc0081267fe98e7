"""The recipes of docs/analysis.md: each script of examples/ run as a researcher runs it (``python -P
examples/x.py --out DIR``) against the shipped quick dataset, its printed table and CSV checked against a
contract (rows, algorithms, ranges, and a number computed another way); the page's column lists against
the real schemas; its code excerpts against the scripts.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import polars as pl
import pytest

from sgim_repro.archive.tables import TABLE_NAMES, schemas

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
DOC = ROOT / "docs" / "analysis.md"
RECIPES = ("final_error", "learning_curves", "strategy_shares", "region_interest", "demonstrations_per_teacher")


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    """One user cache folder for the module's scripts (the quick tables built once, then read from Parquet)."""
    return tmp_path_factory.mktemp("cache")


@pytest.fixture(scope="module")
def quick(cache):
    """The quick dataset's tables, loaded in this process (from the same cache as the scripts)."""
    from sgim_repro.datasets import load

    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("XDG_CACHE_HOME", str(cache))
        ds = load("quick")
        return ds, ds.tables()


def run_example(name: str, out: Path, cache: Path, *args: str) -> tuple[str, pl.DataFrame]:
    """Run ``examples/<name>.py --out out``: its stdout, and the CSV it wrote (its PNG checked to be one)."""
    env = {**os.environ, "XDG_CACHE_HOME": str(cache)}
    res = subprocess.run(
        [sys.executable, "-P", str(EXAMPLES / f"{name}.py"), "--out", str(out), *args],
        capture_output=True,
        text=True,
        env=env,
        cwd=ROOT,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr
    noise = [line for line in res.stderr.splitlines() if "building the font cache" not in line]  # matplotlib's
    assert not noise, res.stderr  # no warning either
    png = out / f"{name}.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5_000
    assert f"wrote {out / f'{name}.csv'}" in res.stdout
    return res.stdout, pl.read_csv(out / f"{name}.csv")


def test_final_error(quick, cache, tmp_path):
    ds, t = quick
    out, table = run_example("final_error", tmp_path, cache)
    assert "shape: (27, 5)" in out and "sgim-acts" in out
    assert table.columns == ["algorithm", "kind", "runs", "mean", "sd"]
    assert table.height == 27 and set(table["kind"]) == {"mean", "place", "throw"}
    assert set(table["algorithm"]) == set(ds.index["protocol"]["algorithms"]) and (table["runs"] == 8).all()
    assert ((table["mean"] > 0) & (table["mean"] < 1) & (table["sd"] > 0)).all()
    # the mean rows, the other way: the runs table's final_mean_error (from the run_finished event)
    want = t["runs"].group_by("algorithm").agg(pl.col("final_mean_error").mean()).sort("algorithm")
    got = table.filter(kind="mean").sort("algorithm")
    assert got["mean"].to_list() == pytest.approx(want["final_mean_error"].to_list(), rel=1e-12)
    assert round(got.filter(algorithm="sgim-acts")["mean"][0], 4) == 0.0431  # docs/analysis.md says so
    assert got["mean"].arg_min() == got["algorithm"].to_list().index("sgim-acts")


def test_learning_curves_are_fig3s(quick, cache, tmp_path):
    from sgim_repro.paper_figures import fig3

    _, t = quick
    out, curves = run_example("learning_curves", tmp_path, cache)
    assert "shape: (81, 7)" in out
    assert curves.columns == ["algorithm", "movement", "runs", "mean", "geomean", "low", "high"]
    assert (curves["low"] <= curves["geomean"]).all() and (curves["geomean"] <= curves["high"]).all()
    assert (curves["low"] > 0).all() and (curves["geomean"] <= curves["mean"]).all()  # AM-GM
    assert curves.filter(movement=0)["mean"].to_list() == [1.0] * 9
    want = fig3.data(t).filter(kind="mean").sort("algorithm", "movement")
    assert curves["movement"].to_list() == want["movement"].to_list()
    for col in ("mean", "geomean", "low", "high"):
        assert curves[col].to_numpy() == pytest.approx(want[col].to_numpy(), rel=1e-12, abs=1e-15), col
    _, throws = run_example("learning_curves", tmp_path / "throw", cache, "--kind", "throw")
    want = fig3.data(t).filter(kind="throw").sort("algorithm", "movement")
    assert throws["high"].to_numpy() == pytest.approx(want["high"].to_numpy(), rel=1e-12)


def test_strategy_shares_are_fig4as(quick, cache, tmp_path):
    from sgim_repro.paper_figures import fig4

    _, t = quick
    out, shares = run_example("strategy_shares", tmp_path, cache)
    assert "shape: (10, 9)" in out
    strategies = shares.columns[2:]
    assert shares.columns[:2] == ["bin_start", "runs"] and len(strategies) == 7 and "autonomous" in strategies
    assert shares["bin_start"].to_list() == list(range(0, 2000, 200)) and (shares["runs"] == 8).all()
    assert np.allclose(shares.select(total=pl.sum_horizontal(strategies))["total"].to_numpy(), 1.0)
    want = fig4.data(t).filter(panel="strategy")
    for s in strategies:
        w = want.filter(label=s).sort("bin")
        assert shares[s].to_numpy() == pytest.approx(w["share"].to_numpy(), rel=1e-12), s


def test_region_interest(quick, cache, tmp_path):
    from sgim_repro.archive.reader import read_archive

    ds, t = quick
    out, regions = run_example("region_interest", tmp_path, cache)
    assert regions.columns[:7] == ["run", "seed", "region", "kind", "episodes", "interest", "best"]
    splits = t["splits"].filter(algorithm="sgim-acts").group_by("run").len()
    per_run = regions.group_by("run").len().join(splits, on="run", how="left", suffix="_splits")
    assert (per_run["len"] == 2 + per_run["len_splits"].fill_null(0)).all()  # each split: one region becomes two
    assert f"shape: ({regions.height}, 14)" in out and regions["run"].n_unique() == 8
    assert regions["kind"].null_count() == 0 and set(regions["kind"]) == {"throw", "place"}
    assert (regions["interest"] >= 0).all() and (regions["episodes"] >= 0).all()
    # one number from the archive itself: sgim-acts-s0's last interest update of (region 3, emulation-1)
    s0 = regions.filter(run="sgim-acts-s0")
    assert s0["region"].to_list() == [1, 2, 3]
    arc = read_archive(ds.path / "sgim-acts-s0" / "events.mcap")
    updates = [e for e in arc.events() if e.TOPIC == "interest" and e.region == 3 and e.strategy == "emulation-1"]
    assert s0.filter(region=3)["emulation-1"][0] == updates[-1].interest
    assert s0.filter(region=3)["best"][0] == "emulation-1"


def test_demonstrations_per_teacher(quick, cache, tmp_path):
    _, t = quick
    out, asked = run_example("demonstrations_per_teacher", tmp_path, cache)
    assert "shape: (12, 7)" in out
    assert asked.columns == ["algorithm", "teacher", "request", "runs", "total", "per_run", "share"]
    single = asked.filter(pl.col("algorithm") != "sgim-acts")
    assert single.height == 6 and (single["per_run"] == 200).all() and (single["share"] == 1).all()
    for r in single.iter_rows(named=True):  # mimicry-n and emulation-n ask teacher n only, their way
        method, _, n = r["algorithm"].partition("-")
        assert (r["teacher"], r["request"]) == (int(n), method)
    sgim = asked.filter(algorithm="sgim-acts")
    assert sgim.height == 6 and sgim["share"].sum() == pytest.approx(1.0) and sgim["total"].sum() == 1225
    social = (
        t["decisions"]
        .filter(pl.col("algorithm") == "sgim-acts", pl.col("teacher").is_not_null())
        .group_by("teacher", "method")
        .len()
    )
    want = {(r["teacher"], r["method"]): r["len"] for r in social.iter_rows(named=True)}
    assert {(r["teacher"], r["request"]): r["total"] for r in sgim.iter_rows(named=True)} == want


# ----- the page itself ----------------------------------------------------------------------------------------
def _doc_tables() -> dict[str, dict[str, str]]:
    """Table name -> {column: dtype} as docs/analysis.md lists them under "## The tables"."""
    text = DOC.read_text().split("## The tables", 1)[1].split("\n## ", 1)[0]
    out: dict[str, dict[str, str]] = {}
    for block in re.split(r"^### ", text, flags=re.M)[1:]:
        name = re.match(r"`(\w+)`", block).group(1)
        out[name] = dict(re.findall(r"^\| `(\w+)` \| `([^`]+)` \|", block, flags=re.M))
    return out


def test_the_page_lists_every_table_with_its_real_columns_and_types():
    doc = _doc_tables()
    assert list(doc) == list(TABLE_NAMES)
    for name, sch in schemas().items():
        assert doc[name] == {c: str(d) for c, d in sch.items()}, name
        assert list(doc[name]) == list(sch), name  # in order


def test_the_pages_code_is_the_scripts_code():
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text().split("## Recipes", 1)[1], flags=re.S)
    assert len(blocks) == len(RECIPES)
    for name, block in zip(RECIPES, blocks, strict=True):
        assert block in (EXAMPLES / f"{name}.py").read_text(), name
        assert f"examples/{name}.py" in DOC.read_text()


def test_the_pages_lazy_query_runs(quick, cache):
    block = re.findall(r"```python\n(.*?)```", DOC.read_text().split("## Lazy tables", 1)[1], flags=re.S)[0]
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("XDG_CACHE_HOME", str(cache))
        scope: dict = {}
        exec(block, scope)  # the page's own code, as written
    throws = scope["throws"]
    assert throws.height == 9 and throws.filter(algorithm="mimicry-2")["throws"][0] < 0.01


def test_examples_is_not_an_installed_package():
    assert not (EXAMPLES / "__init__.py").exists()
    setuptools = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    packages = setuptools.get("packages", [])
    assert isinstance(packages, list), "explicit packages: no discovery that could pick examples/ up"
    assert not any(p == "examples" or p.startswith("examples.") or p.endswith(".examples") for p in packages)
    assert "examples" not in json.dumps(setuptools.get("package-dir", {}))
