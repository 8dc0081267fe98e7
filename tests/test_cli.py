import json

import pytest
from typer.testing import CliRunner

from sgim_repro.cli.app import app
from sgim_repro.env.check import CheckConfig, check_tabletop

runner = CliRunner()

REQUIRED_KEYS = {
    "random_throw_share",
    "random_place_share",
    "teacher3_replay_position_error",
    "teacher3_replay_place_share",
    "teacher12_replay_max_error",
    "deterministic",
    "smooth",
    "movements_per_second",
    "platform",
}


def test_env_check_json_has_the_required_keys_and_passes():
    res = runner.invoke(app, ["env", "check", "--json"])
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)
    assert set(data) >= REQUIRED_KEYS
    assert data["ok"] is True and data["failures"] == {}
    assert data["deterministic"] is True
    assert {"cpu", "os", "pymunk", "numpy"} <= set(data["platform"])


def test_env_check_names_a_failing_property(world):
    rep = check_tabletop(
        world,
        CheckConfig(min_throw_share=1.0, random_movements=200, smooth_lines=1, smooth_steps=5),
        subprocess_check=False,
    )
    assert not rep.ok
    assert set(rep.failures) == {"random_throw_share"}
    assert "< 1.0" in rep.failures["random_throw_share"]


def test_env_show_writes_png_and_svg_byte_stable(tmp_path):
    res = runner.invoke(app, ["env", "show", "--out", str(tmp_path), "--samples", "2"])
    assert res.exit_code == 0, res.output
    png, svg = (tmp_path / "world.png").read_bytes(), (tmp_path / "world.svg").read_bytes()
    assert png.startswith(b"\x89PNG") and b"<svg" in svg
    res = runner.invoke(app, ["env", "show", "--out", str(tmp_path)])
    assert res.exit_code == 2 and "--force" in res.output
    res = runner.invoke(app, ["env", "show", "--out", str(tmp_path), "--samples", "2", "--force"])
    assert res.exit_code == 0
    assert (tmp_path / "world.png").read_bytes() == png
    assert (tmp_path / "world.svg").read_bytes() == svg


def test_env_build_refuses_to_overwrite(tmp_path):
    f = tmp_path / "w.json"
    f.write_text("keep me")
    res = runner.invoke(app, ["env", "build", "--out", str(f)])
    assert res.exit_code == 2 and "--force" in res.output
    assert f.read_text() == "keep me"


@pytest.mark.parametrize(
    "args", [["env", "nope"], ["env", "show", "--samples", "-1"], ["env", "build", "--world-seed", "-2"]]
)
def test_bad_cli_input_is_a_usage_error(args):
    res = runner.invoke(app, args)
    assert res.exit_code == 2


def test_help_explains_with_examples():
    for args in (["--help"], ["env", "--help"], ["env", "check", "--help"], ["env", "show", "--help"]):
        res = runner.invoke(app, args)
        assert res.exit_code == 0
    assert "Example" in runner.invoke(app, ["env", "check", "--help"]).output


def test_env_build_out_is_a_folder_and_the_old_file_form_still_works(tmp_path, monkeypatch):
    import sgim_repro.env.world as world

    monkeypatch.setattr(world, "tabletop_world_data", lambda *a, **k: {"key": "k", "data_hash": "h", "x": [1]})
    res = runner.invoke(app, ["env", "build", "--out", str(tmp_path / "w")])
    assert res.exit_code == 0, res.output
    (written,) = (tmp_path / "w").iterdir()
    assert written.name.startswith("world-") and written.suffix == ".json" and f"wrote {written}" in res.stdout
    assert json.loads(written.read_text())["x"] == [1]
    res = runner.invoke(app, ["env", "build", "--out", str(tmp_path / "w")])
    assert res.exit_code == 2 and res.output.splitlines() == [f"error: {written} exists; pass --force to overwrite it"]
    res = runner.invoke(app, ["env", "build", "--out", str(tmp_path / "old.json")])
    assert res.exit_code == 0 and "deprecated" in res.stderr and (tmp_path / "old.json").is_file()
