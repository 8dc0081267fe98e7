"""The one quick-protocol end-to-end test: the README's main command and the claims it must show."""

import json

import pytest
from typer.testing import CliRunner

from sgim_repro.cli.app import app

runner = CliRunner()


@pytest.mark.slow
def test_quick_protocol_figure_3_and_claim_1(tmp_path):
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
    claims = {c["claim"]: c for c in json.loads(res.stdout)}
    assert claims[1]["expected"] and claims[1]["holds"], claims[1]
    # claim 4 is expected of the quick protocol too; whether it holds is a finding (see the README),
    # and the exit status says so
    assert res.exit_code == (0 if claims[4]["holds"] else 1)
