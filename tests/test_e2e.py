"""The one quick-protocol end-to-end test: the README's main command, and the claims from fresh and shipped runs."""

import json

import pytest
from typer.testing import CliRunner

from sgim_repro.cli.app import app

runner = CliRunner()


@pytest.mark.slow
def test_quick_protocol_figure_3_and_claims(tmp_path):
    cache = tmp_path / "cache"
    res = runner.invoke(
        app,
        [
            "figure",
            "3",
            "--protocol",
            "quick",
            "--jobs",
            "2",
            "--cache",
            str(cache),
            "--out",
            str(tmp_path / "fig"),
            "-q",
        ],
    )
    assert res.exit_code == 0, res.output
    for name in ("fig3.csv", "fig3a.png", "fig3a.svg", "fig3b.png", "fig3b.svg"):
        assert (tmp_path / "fig" / name).stat().st_size > 1000
    # the shipped dataset holds exactly these runs: the same figure table, byte for byte
    res = runner.invoke(app, ["figure", "3", "--dataset", "quick", "--out", str(tmp_path / "ds"), "-q"])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "ds" / "fig3.csv").read_bytes() == (tmp_path / "fig" / "fig3.csv").read_bytes()
    res = runner.invoke(app, ["claims", "--protocol", "quick", "--cache", str(cache), "--json", "-q"])
    assert res.exit_code == 0, res.output  # the quick protocol is for looking: it expects no claim
    claims = json.loads(res.stdout)
    assert [c["claim"] for c in claims] == list(range(1, 9))
    assert all(not c["expected"] and c["verdict"] in ("holds", "fails", "undecided") for c in claims)
    for c in claims:
        for t in c["tests"]:
            assert t["p"] is None or (0 <= t["p"] <= 1 and t["ci95"][0] <= t["effect"] <= t["ci95"][1])
    # the same runs from the shipped dataset: the same claims, to the last digit
    res = runner.invoke(app, ["claims", "--dataset", "quick", "--json", "-q"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout) == claims
