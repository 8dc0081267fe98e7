"""The claims atlas over a study and the reproduction report, on a tiny study."""

import hashlib
import json

import pytest
from typer.testing import CliRunner

from sgim_repro.cli.app import app

runner = CliRunner()
ALGS = (
    "random",
    "sagg-riac",
    "mimicry-1",
    "mimicry-2",
    "mimicry-3",
    "emulation-1",
    "emulation-2",
    "emulation-3",
    "sgim-acts",
)

STUDY = """
name = "tiny-study"
protocol = "tiny"
seeds = "0-1"
algorithms = ["random", "sagg-riac", "mimicry-1", "mimicry-2", "mimicry-3", "emulation-1", "emulation-2", "emulation-3", "sgim-acts"]
[[variant]]
name = "base"
[[variant]]
name = "signed"
algorithms = ["sgim-acts"]
seeds = [1]
set = { "learner.progress" = "signed" }
"""


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    d = tmp_path_factory.mktemp("study")
    f = d / "study.toml"
    f.write_text(STUDY)
    cache = d / "cache"
    res = runner.invoke(app, ["sweep", "run", str(f), "--cache", str(cache), "--jobs", "2", "--out", str(d / "out")])
    assert res.exit_code == 0, res.output
    # a variant's own seeds only: 9 x 2 base runs and 1 signed run, never the product of all configs and seeds
    assert "19 runs" in res.output, res.output
    got = sorted(p.relative_to(d / "out").as_posix() for p in (d / "out").glob("*/*"))
    assert got == sorted([f"base/{a}-s{s}" for a in ALGS for s in (0, 1)] + ["signed/sgim-acts-s1"])
    return f, cache


def test_claims_atlas_over_a_study(study):
    f, cache = study
    res = runner.invoke(
        app, ["claims", "--runs", str(f), "--group-by", "variant", "--cache", str(cache), "--json", "-q"]
    )
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)
    assert [p["point"] for p in data] == ["base", "signed"]
    assert (
        data[1]["borrowed"] == [a for a in data[1]["borrowed"] if a != "sgim-acts"] and "random" in data[1]["borrowed"]
    )
    assert all(len(p["claims"]) == 8 for p in data)
    res = runner.invoke(app, ["claims", "--runs", str(f), "--group-by", "variant", "--cache", str(cache), "-q"])
    assert res.exit_code == 0 and "claims atlas" in res.output and "signed" in res.output
    res = runner.invoke(app, ["claims", "--runs", str(f), "--group-by", "learner.window", "--cache", str(cache)])
    assert res.exit_code == 2 and "use variant" in res.output
    res = runner.invoke(app, ["claims", "--group-by", "variant"])
    assert res.exit_code == 2 and "needs --runs" in res.output


def test_report_is_byte_stable_and_never_overwrites_without_force(study, tmp_path):
    f, cache = study
    args = ["report", "--runs", str(f), "--group-by", "variant", "--cache", str(cache), "-q"]
    res = runner.invoke(app, [*args, "--out", str(tmp_path / "a")])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, [*args, "--out", str(tmp_path / "b")])
    assert res.exit_code == 0, res.output

    def digest(d):
        return {
            p.relative_to(d).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(d.rglob("*"))
            if p.is_file()
        }

    a, b = digest(tmp_path / "a"), digest(tmp_path / "b")
    assert a.keys() == b.keys() and {"reproduction.md", "reproduction.html", "reproduction_files/fig3a.png"} <= a.keys()
    md_a = (tmp_path / "a" / "reproduction.md").read_text().replace(str(tmp_path / "a"), "OUT")
    md_b = (tmp_path / "b" / "reproduction.md").read_text().replace(str(tmp_path / "b"), "OUT")
    assert md_a == md_b  # only the --out in the regeneration line differs
    assert {k: v for k, v in a.items() if k.startswith("reproduction_files")} == {
        k: v for k, v in b.items() if k.startswith("reproduction_files")
    }
    for n in range(1, 9):
        assert f"## Claim {n}: " in md_a
    assert "## The claims atlas" in md_a and "| claim | base | signed |" in md_a and "### signed" in md_a
    # one vocabulary (issue 15): the kind, and mean for the mean over the kinds, in the tables and the CSVs
    assert "| variant | algorithm | mean | throw | place | runs |" in md_a and "(both)" not in md_a
    assert "sgim-acts < random (mean)" in md_a
    files = tmp_path / "a" / "reproduction_files"
    assert (files / "fig3.csv").read_text().startswith("algorithm,kind,movement,")
    assert ",mean," in (files / "fig3.csv").read_text() and ",both," not in (files / "fig3.csv").read_text()
    assert {line.split(",")[0] for line in (files / "fig4.csv").read_text().splitlines()[1:]} == {"strategy", "kind"}
    page = (tmp_path / "a" / "reproduction.html").read_text()
    assert page.count("data:image/png;base64,") >= 8 and "<table>" in page
    res = runner.invoke(app, [*args, "--out", str(tmp_path / "a")])
    assert res.exit_code == 2 and "--force" in res.output
    assert digest(tmp_path / "a") == a
    res = runner.invoke(app, [*args, "--out", str(tmp_path / "a"), "--force"])
    assert res.exit_code == 0


def test_report_with_an_exploratory_study_and_the_other_readings(study, tmp_path):
    """The headline beside the exploratory study, the empty-subspace readings, every variant's tests folded."""
    f, cache = study
    args = ["report", "--runs", str(f), "--group-by", "variant", "--cache", str(cache), "-q"]
    res = runner.invoke(app, [*args, "--exploratory", str(f), "--out", str(tmp_path / "r")])
    assert res.exit_code == 0, res.output
    md = (tmp_path / "r" / "reproduction.md").read_text()
    assert f"--exploratory {f.as_posix()}" in md.splitlines()[2]  # the regeneration command says it
    assert "| empty subspace: rest | flat from first stored |" in md and "exploratory (seeds 0-1)" in md
    assert "Confirmatory and exploratory verdicts agree for every claim." in md  # the same runs twice
    assert "Verdicts that depend on the empty-subspace reading" in md
    assert "<summary>Claim 3 evaluated under the rest rule" in md and "fig3b-rest.png" in md
    assert (
        "## The ablation study's claims atlas" in md and "<summary>Ablation variant signed: every test</summary>" in md
    )
    assert "## Mechanisms of claims 7 and 8" in md and "## Every run" in md
    assert "change of throw error" in md  # H5's measure, among every variant's measures
    page = (tmp_path / "r" / "reproduction.html").read_text()
    assert (
        "<details>" in page and "<summary>Claim 3 evaluated under the rest rule" in page and "&lt;details" not in page
    )


WORLD = """
name = "tiny-world"
protocol = "tiny"
seeds = "0-1"
algorithms = ["random", "sagg-riac", "mimicry-1", "mimicry-2", "mimicry-3", "emulation-1", "emulation-2", "emulation-3", "sgim-acts", "sgim-d"]
[[variant]]
name = "base"
[[variant]]
name = "narrow-sets"
set = { "world.throw_demo_distance" = [0.0, 0.5], "world.place_demo_angle" = [0.0, 0.5] }
"""


@pytest.mark.slow
def test_report_with_a_world_study(tmp_path):
    """The world study's views (W2's halves, W5's far tail), gaps, levels and SGIM-D rows, on a tiny study."""
    f = tmp_path / "world.toml"
    f.write_text(WORLD)
    cache = tmp_path / "cache"
    res = runner.invoke(app, ["sweep", "run", str(f), "--cache", str(cache), "--jobs", "2", "-q"])
    assert res.exit_code == 0, res.output
    args = ["report", "--runs", str(f), "--group-by", "variant", "--cache", str(cache), "-q"]
    res = runner.invoke(app, [*args, "--world", str(f), "--out", str(tmp_path / "r")])
    assert res.exit_code == 0, res.output
    md = (tmp_path / "r" / "reproduction.md").read_text()
    for view in ("base @ far tail", "narrow-sets @ covered halves", "base @ uncovered halves"):
        assert f"`{view}`" in md and f"<summary>World point {view}: every test</summary>" in md
    assert "### Gaps" in md and "| narrow-sets @ uncovered halves | base @ uncovered halves | mimicry-2 (place) |" in md
    assert "### W2, uncovered halves: narrow-sets against base" in md
    assert "## Active choice against a schedule" in md and "| world | narrow-sets |" in md
