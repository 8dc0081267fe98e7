"""The run cache trusts nothing in it: every hit is checked, a bad entry is reported in one line, moved aside
and recomputed (the figure's bytes then equal a clean run's); ``cache clear`` deletes only the cache's own
entries and refuses a folder that is not a cache; no command overwrites without --force."""

import json
import re
import shutil
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from sgim_repro.analysis.run_cache import (
    CACHE_TAG,
    DAMAGED,
    PROTOCOLS,
    BadEntry,
    cache_key,
    check_entry,
    clear_cache,
    fresh_runs,
    list_cache,
    protocol_config,
    set_aside,
    world_hashes,
)
from sgim_repro.cli.app import app
from sgim_repro.cli.common import refuse_overwrite
from sgim_repro.experiment import ALGORITHMS, world_id

runner = CliRunner()
FIG3 = ("fig3.csv", "fig3a.png", "fig3a.svg", "fig3b.png", "fig3b.svg")


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    """The tiny protocol's 18 runs in a cache, and the bytes of Fig. 3 drawn from them."""
    root = tmp_path_factory.mktemp("clean")
    cache = root / "cache"
    fresh_runs([protocol_config("tiny", a) for a in ALGORITHMS], PROTOCOLS["tiny"]["seeds"], jobs=2, cache_dir=cache)
    res = figure(cache, root / "fig")
    assert res.exit_code == 0, res.output
    return cache, {n: (root / "fig" / n).read_bytes() for n in FIG3}


def figure(cache: Path, out: Path, number: str = "3", *extra: str):
    return runner.invoke(
        app, ["figure", number, "--protocol", "tiny", "--cache", str(cache), "--out", str(out), "-q", *extra]
    )


def entry(cache: Path, algorithm: str, seed: int) -> Path:
    cfg = protocol_config("tiny", algorithm)
    return cache / cache_key(cfg, seed, world_hashes([cfg])[world_id(cfg)])


def copy_of(clean, tmp_path: Path) -> Path:
    shutil.copytree(clean[0], tmp_path / "cache")
    return tmp_path / "cache"


def cut(f: Path, n: int) -> None:
    f.write_bytes(f.read_bytes()[:n])


def flip(f: Path, pos: int) -> None:
    b = bytearray(f.read_bytes())
    b[pos] ^= 0xFF
    f.write_bytes(bytes(b))


def edit_manifest(d: Path, change) -> None:
    m = json.loads((d / "manifest.json").read_text())
    change(m)
    (d / "manifest.json").write_text(json.dumps(m))


# Each damage: what it does to a copy of the clean cache, returning the entries it spoiled with what the
# report must say about each.
def truncated(cache):
    n = (entry(cache, "sgim-acts", 0) / "events.mcap").stat().st_size
    cuts = {("sgim-acts", 0): n // 2, ("sgim-acts", 1): 0, ("random", 0): 8, ("random", 1): n // 5}
    cuts |= {("mimicry-1", 0): -1, ("mimicry-1", 1): -30}  # inside the closing magic, inside the footer
    for (a, s), at in cuts.items():
        f = entry(cache, a, s) / "events.mcap"
        cut(f, at if at >= 0 else f.stat().st_size + at)
    return {k: r"incomplete|cut|not an MCAP archive|corrupt" for k in cuts}


def swapped_archive(cache):  # another seed's archive copied under the key
    shutil.copy(entry(cache, "sgim-acts", 1) / "events.mcap", entry(cache, "sgim-acts", 0) / "events.mcap")
    return {("sgim-acts", 0): r"is the run of sgim-acts seed 1.*not the key's sgim-acts seed 0"}


def swapped_entry(cache):  # another seed's whole entry (archive and manifest) copied under the key
    d = entry(cache, "sgim-acts", 0)
    shutil.rmtree(d)
    shutil.copytree(entry(cache, "sgim-acts", 1), d)
    return {("sgim-acts", 0): r"manifest.json records another key .*seed \(1, the key's is 0\)"}


def other_algorithm(cache):
    shutil.copy(entry(cache, "random", 0) / "events.mcap", entry(cache, "sgim-acts", 0) / "events.mcap")
    return {("sgim-acts", 0): r"is the run of random seed 0"}


def flipped_byte(cache):
    f = entry(cache, "emulation-2", 1) / "events.mcap"
    flip(f, f.stat().st_size // 2)
    return {("emulation-2", 1): r"corrupt|CRC"}


def manifest_not_json(cache):
    (entry(cache, "sagg-riac", 0) / "manifest.json").write_text('{"algorithm": "sagg-riac", ')
    return {("sagg-riac", 0): r"manifest.json is not JSON"}


def archive_missing(cache):
    (entry(cache, "mimicry-3", 1) / "events.mcap").unlink()
    return {("mimicry-3", 1): r"has no events.mcap"}


@pytest.mark.parametrize(
    "damage",
    [truncated, swapped_archive, swapped_entry, other_algorithm, flipped_byte, manifest_not_json, archive_missing],
)
@pytest.mark.fault("run cache: damaged or swapped entry")
def test_a_bad_entry_is_reported_moved_aside_and_recomputed_giving_the_clean_figure(clean, tmp_path, damage):
    cache = copy_of(clean, tmp_path)
    spoiled = damage(cache)
    res = figure(cache, tmp_path / "fig")
    assert res.exit_code == 0, res.output
    lines = [ln for ln in res.stderr.splitlines() if "bad entry" in ln]
    assert len(lines) == len(spoiled), res.stderr
    for (a, s), why in spoiled.items():
        d = entry(cache, a, s)
        (line,) = [ln for ln in lines if d.name in ln]
        assert f"({a} seed {s})" in line and re.search(why, line), line
        assert f"moved to {cache / DAMAGED / (d.name + '-1')}, recomputing it" in line
        assert (cache / DAMAGED / f"{d.name}-1").is_dir()  # kept, never deleted
        cfg = protocol_config("tiny", a)
        check_entry(d, cfg, s, world_hashes([cfg])[world_id(cfg)])
    for name, data in clean[1].items():
        assert (tmp_path / "fig" / name).read_bytes() == data, name
    # the cache is whole again: the next use finds every run and reports nothing
    seen = []
    fresh_runs([protocol_config("tiny", a) for a in ALGORITHMS], (0, 1), cache_dir=cache, warn=seen.append)
    assert seen == []


def _sgim(cache, seen):
    return fresh_runs([protocol_config("tiny", "sgim-acts")], (0, 1), cache_dir=cache, warn=seen.append)


@pytest.mark.parametrize(
    ("change", "why"),
    [
        pytest.param(lambda d: (d / "manifest.json").unlink(), "has no manifest.json", id="no-manifest"),
        pytest.param(
            lambda d: (d / "manifest.json").write_text("[1, 2]"), "does not record the key's inputs", id="json-list"
        ),
        pytest.param(
            lambda d: edit_manifest(d, lambda m: m.pop("cache")), "does not record the key's inputs", id="older-entry"
        ),
        pytest.param(
            lambda d: edit_manifest(d, lambda m: m["cache"].update(code_hash="0" * 16)),
            "records another code hash ('0000000000000000', the key's is ",
            id="other-code",
        ),
        pytest.param(
            lambda d: edit_manifest(d, lambda m: m["cache"].update(world_data_hash="feed")),
            "records another world data hash ('feed'",
            id="other-world",
        ),
        pytest.param(lambda d: (shutil.rmtree(d), d.write_text("x")), "it is not a folder", id="a-file"),
    ],
)
@pytest.mark.fault("run cache: entry of another key")
def test_every_part_of_the_key_is_checked(clean, tmp_path, change, why):
    cache = copy_of(clean, tmp_path)
    d = entry(cache, "sgim-acts", 1)
    good = (clean[0] / d.name / "events.mcap").read_bytes()
    change(d)
    seen = []
    recs = _sgim(cache, seen)
    assert len(seen) == 1 and why in seen[0] and d.name in seen[0], seen
    assert (cache / DAMAGED / f"{d.name}-1").exists()
    assert recs[1].archive.path == d / "events.mcap" and (d / "events.mcap").read_bytes() == good


@pytest.mark.fault("run cache: flipped bytes (80, one case)")
def test_a_flipped_byte_anywhere_is_caught(clean, tmp_path):
    cfg = protocol_config("tiny", "sgim-acts")
    wh = world_hashes([cfg])[world_id(cfg)]
    src = entry(clean[0], "sgim-acts", 0)
    n = (src / "events.mcap").stat().st_size
    for pos in [*range(0, n, n // 40), *range(n - 40, n)]:
        d = tmp_path / str(pos) / src.name
        shutil.copytree(src, d)
        flip(d / "events.mcap", pos)
        with pytest.raises(BadEntry):
            check_entry(d, cfg, 0, wh)
        shutil.rmtree(d.parent)
    assert check_entry(src, cfg, 0, wh).complete


def test_entries_set_aside_twice_are_numbered_and_never_overwritten(clean, tmp_path):
    cache = copy_of(clean, tmp_path)
    d = entry(cache, "sgim-acts", 0)
    seen = []
    for n in (1, 2):
        cut(d / "events.mcap", 100)
        _sgim(cache, seen)
        assert (cache / DAMAGED / f"{d.name}-{n}" / "events.mcap").stat().st_size == 100
    assert len(seen) == 2 and seen[1].endswith(f"moved to {cache / DAMAGED / (d.name + '-2')}, recomputing it")
    assert set_aside(cache, "f" * 32) is None  # already gone: nothing to move


def tree(root: Path) -> dict:
    return {p.relative_to(root).as_posix(): p.read_bytes() if p.is_file() else None for p in sorted(root.rglob("*"))}


@pytest.mark.fault("run cache: clear on a user folder")
def test_cache_clear_refuses_a_folder_that_is_not_a_run_cache_and_deletes_nothing(tmp_path):
    home = tmp_path / "home"
    (home / "notes").mkdir(parents=True)
    (home / "notes" / "todo.txt").write_text("keep me")
    (home / "paper.md").write_text("draft")
    (home / ("a" * 32)).mkdir()  # named like a key, but not a run's entry
    (home / ("a" * 32) / "events.mcap").write_text("my file")
    (home / "target").mkdir()
    (home / "target" / CACHE_TAG).write_text("Signature: 8a477f597d28d172789f06886806bc55\n# cargo's\n")
    before = tree(home)
    for folder in (home, home / "target", home / "paper.md"):
        res = runner.invoke(app, ["cache", "clear", "--cache", str(folder)])
        assert res.exit_code == 2, res.output
        assert res.output.splitlines() == [
            f"error: {folder} is not a sgim-repro run cache (no {CACHE_TAG} of ours, no run entries in it): "
            "nothing deleted"
        ]
    assert tree(home) == before
    res = runner.invoke(app, ["cache", "clear", "--cache", str(tmp_path / "none")])
    assert res.exit_code == 0 and "nothing deleted" in res.output and not (tmp_path / "none").exists()


def test_cache_clear_deletes_the_cache_entries_only(clean, tmp_path):
    cache = copy_of(clean, tmp_path)
    key = entry(cache, "sgim-acts", 0).name
    assert set_aside(cache, key) is not None  # a bad entry set aside
    tmp = cache / f".{key}.x1y2z3"  # a temporary of an interrupted store
    tmp.mkdir()
    (tmp / "events.mcap").write_bytes(b"partial")
    (cache / "notes.txt").write_text("the user's")
    (cache / "mine").mkdir()
    (cache / "mine" / "events.mcap").write_text("the user's")
    (cache / ("b" * 32)).mkdir()
    (cache / ("b" * 32) / "notes.txt").write_text("the user's, in a key-named folder")
    (cache / DAMAGED / "why.txt").write_text("the user's notes on it")
    keep = {k: v for k, v in tree(cache).items() if "mine" in k or "notes" in k or "b" * 32 in k or "why" in k}
    res = runner.invoke(app, ["cache", "clear", "--cache", str(cache)])
    assert res.exit_code == 0, res.output
    assert res.output.splitlines() == [
        f"deleted 17 cached runs, 1 set-aside bad entry, 1 temporary from {cache}",
        f"left 4 item(s) that are not cache entries untouched: {DAMAGED}/why.txt, {'b' * 32}, mine, notes.txt",
    ]
    left = tree(cache)
    assert {k: v for k, v in left.items() if k != CACHE_TAG and k != DAMAGED} == keep
    assert list_cache(cache)[0]["key"] == "b" * 32 and len(list_cache(cache)) == 1
    # a cache made before caches were tagged is still recognised by its entries
    legacy = copy_of(clean, tmp_path / "legacy")
    (legacy / CACHE_TAG).unlink()
    assert clear_cache(legacy).entries == 18 and list(legacy.iterdir()) == []


@pytest.mark.fault("run cache: broken manifest in list")
def test_cache_list_names_a_broken_entry_in_one_line(clean, tmp_path):
    cache = copy_of(clean, tmp_path)
    bad = {
        entry(cache, "sgim-acts", 0): ("{not json", "manifest.json is not JSON"),
        entry(cache, "random", 1): ("[1, 2]", "manifest.json is not a JSON object"),
    }
    for d, (text, _) in bad.items():
        (d / "manifest.json").write_text(text)
    (entry(cache, "mimicry-2", 0) / "events.mcap").unlink()
    set_aside(cache, entry(cache, "emulation-1", 1).name)
    res = runner.invoke(app, ["cache", "list", "--cache", str(cache)])
    assert res.exit_code == 0 and "Traceback" not in res.output, res.output
    lines = res.output.splitlines()
    assert len(lines) == 18
    for d, (_, why) in bad.items():
        (line,) = [ln for ln in lines if ln.startswith(d.name)]
        assert f"  broken: {why} (" in line
    assert any(ln.startswith(entry(cache, "mimicry-2", 0).name) and "broken: no events.mcap" in ln for ln in lines)
    assert lines[-1] == f"17 cached runs in {cache}; 1 bad entry set aside in {DAMAGED}/ (cache clear deletes them)"


@pytest.mark.fault("overwrite: figure --out")
def test_figure_never_overwrites_without_force_and_checks_before_any_run(clean, tmp_path):
    cache, _ = clean
    out = tmp_path / "fig"
    out.mkdir()
    (out / "fig5.csv").write_text("mine")
    res = figure(tmp_path / "empty-cache", out, "5")
    assert res.exit_code == 2
    assert res.output.splitlines() == [f"error: {out / 'fig5.csv'} exists; pass --force to overwrite it"]
    assert (out / "fig5.csv").read_text() == "mine" and sorted(p.name for p in out.iterdir()) == ["fig5.csv"]
    assert not (tmp_path / "empty-cache").exists()  # refused before any run
    res = figure(cache, out, "4")  # other figures' files are not in the way
    assert res.exit_code == 0, res.output
    first = {p.name: p.read_bytes() for p in out.glob("fig4*")}
    res = figure(cache, out, "4")
    assert res.exit_code == 2 and res.output.startswith(f"error: {out / 'fig4.csv'}, {out / 'fig4a.png'}")
    assert res.output.rstrip().endswith("and 2 more exist; pass --force to overwrite them")
    res = figure(cache, out, "4", "--force")
    assert res.exit_code == 0, res.output
    assert {p.name: p.read_bytes() for p in out.glob("fig4*")} == first


@pytest.mark.fault("overwrite: every writing command")
def test_one_overwrite_rule_for_every_command_that_writes(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    refuse_overwrite([a, b], force=False)  # nothing there: fine
    a.write_text("x")
    refuse_overwrite([a], force=True)
    with pytest.raises(typer.Exit) as exc:
        refuse_overwrite([a, b], force=False)
    assert exc.value.exit_code == 2
    assert capsys.readouterr().err == f"error: {a} exists; pass --force to overwrite it\n"
    runs = tmp_path / "runs"
    from sgim_repro.experiment import RunConfig
    from sgim_repro.run_dirs import run_dir_name

    (runs / run_dir_name(RunConfig(algorithm="random", movements=5), 0)).mkdir(parents=True)
    tar = tmp_path / "d.tar"
    tar.write_text("keep")
    for args, existing in [
        (["run", "-a", "random", "--seeds", "0", "--movements", "5", "--out", str(runs), "-q"], next(runs.iterdir())),
        (["dataset", "build", str(runs), "--name", "x", "--version", "1", "--out", str(tar)], tar),
        (["env", "build", "--out", str(tar)], tar),
        (["view", str(next(runs.iterdir())), "--save", str(tar)], tar),
    ]:
        res = runner.invoke(app, args)
        assert res.exit_code == 2, (args, res.output)
        assert res.output.splitlines() == [f"error: {existing} exists; pass --force to overwrite it"], args
    assert tar.read_text() == "keep"
