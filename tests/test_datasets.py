import gzip
import hashlib
import http.server
import io
import json
import os
import shutil
import tarfile
import tempfile
import threading
from pathlib import Path

import polars as pl
import pytest
from typer.testing import CliRunner

from sgim_repro.analysis.run_cache import fresh_runs, protocol_config
from sgim_repro.archive.tables import tables
from sgim_repro.cli.app import app
from sgim_repro.datasets import DatasetError, build, fetch, load, registry
from sgim_repro.datasets import format as dsformat
from sgim_repro.datasets.registry import datasets_dir, entry_for_tar

runner = CliRunner()


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    cache = tmp_path_factory.mktemp("cache")
    fresh_runs([protocol_config("tiny", a) for a in ("sgim-acts", "sagg-riac")], (0, 1), cache_dir=cache)
    return cache


@pytest.fixture(scope="module")
def tar(run_folder, tmp_path_factory):
    out = tmp_path_factory.mktemp("ds") / "mine-1.tar"
    return build([run_folder], name="mine", version="1", out=out, description="test runs")


def test_build_is_deterministic_and_loads_back_what_the_runs_logged(run_folder, tar, tmp_path):
    again = build([run_folder], name="mine", version="1", out=tmp_path / "again.tar", description="test runs")
    assert again.read_bytes() == tar.read_bytes()
    folder = build([run_folder], name="mine", version="1", out=tmp_path / "mine", description="test runs")
    ds = load(folder)
    assert ds.name == "mine@1" and [r["run"] for r in ds.index["runs"]] == [
        "sagg-riac-s0",
        "sagg-riac-s1",
        "sgim-acts-s0",
        "sgim-acts-s1",
    ]
    from sgim_repro.archive.reader import read_archive

    direct = tables([read_archive(f) for f in sorted(run_folder.glob("*/events.mcap"))])
    mine = ds.tables()
    for name, df in direct.items():
        keys = [c for c, t in df.schema.items() if not isinstance(t, pl.List)]
        assert mine[name].sort(keys).equals(df.sort(keys)), name
    assert load(tar).table("movements").height == mine["movements"].height == 4 * 300


@pytest.mark.fault("dataset: missing run or altered file")
def test_missing_run_and_altered_file_are_named(run_folder, tmp_path):
    folder = build([run_folder], name="mine", version="1", out=tmp_path / "m")
    shutil.rmtree(folder / "sgim-acts-s1")
    with pytest.raises(DatasetError, match=r"lists sgim-acts-s1/events.mcap, which is missing"):
        load(folder)
    folder = build([run_folder], name="mine", version="1", out=tmp_path / "m2")
    f = folder / "sagg-riac-s0" / "manifest.json"
    f.write_text(f.read_text() + " ")
    with pytest.raises(DatasetError, match="does not match its sha256"):
        load(folder)
    with pytest.raises(DatasetError, match="--force"):
        build([run_folder], name="mine", version="1", out=folder)


class _Handler(http.server.BaseHTTPRequestHandler):
    payload = b""
    truncate_first = 0  # how many requests to cut short
    requests = 0

    def do_GET(self):
        cls = type(self)
        cls.requests += 1
        self.send_response(200)
        self.send_header("Content-Length", str(len(cls.payload)))
        self.end_headers()
        if cls.requests <= cls.truncate_first:
            self.wfile.write(cls.payload[: len(cls.payload) // 3])
            self.wfile.flush()
            self.connection.shutdown(2)
            return
        self.wfile.write(cls.payload)

    def log_message(self, *args):
        pass


@pytest.fixture
def server(tar):
    handler = type("H", (_Handler,), {"payload": tar.read_bytes(), "truncate_first": 0, "requests": 0})
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    t = threading.Thread(target=httpd.serve_forever, daemon=True)
    t.start()
    yield httpd, handler
    httpd.shutdown()
    httpd.server_close()


def _registry(tmp_path, monkeypatch, entry):
    f = tmp_path / "registry.json"
    f.write_text(json.dumps({"datasets": [entry]}))
    monkeypatch.setenv("SGIM_REPRO_REGISTRY", str(f))


def test_download_from_loopback_with_the_right_and_a_wrong_hash(tar, server, tmp_path, monkeypatch):
    httpd, _handler = server
    url = f"http://127.0.0.1:{httpd.server_address[1]}/mine-1.tar"
    entry = entry_for_tar(tar, name="mine", version="1", urls=[url])
    _registry(tmp_path, monkeypatch, entry)
    folder = fetch("mine@1")
    assert (folder / "dataset.json").is_file() and load("mine").name == "mine@1"
    bad = dict(entry, version="2", sha256=hashlib.sha256(b"other").hexdigest())
    _registry(tmp_path, monkeypatch, bad)
    with pytest.raises(DatasetError, match="could not fetch mine@2"):
        fetch("mine@2")
    cache = folder.parent
    assert not (cache / "mine-2").exists()
    assert not [p for p in cache.rglob("mine-2.tar*") if p.is_file()]  # its bad download removed
    assert [p.name for p in (cache / ".downloads").iterdir()] == ["mine-1.tar"]  # the good one kept


def test_an_interrupted_transfer_is_retried_and_never_left_half_written(tar, server, tmp_path, monkeypatch):
    httpd, handler = server
    url = f"http://127.0.0.1:{httpd.server_address[1]}/mine-1.tar"
    _registry(tmp_path, monkeypatch, entry_for_tar(tar, name="mine", version="1", urls=[url]))
    handler.truncate_first = 1
    folder = fetch("mine@1")
    assert handler.requests >= 2 and (folder / "dataset.json").is_file()
    shutil.rmtree(folder)
    for p in folder.parent.rglob("mine-1.tar*"):
        p.unlink()
    handler.requests, handler.truncate_first = 0, 100  # always cut: every retry fails
    with pytest.raises(DatasetError, match="could not fetch mine@1"):
        fetch("mine@1")
    assert not folder.exists()
    assert not [p for p in folder.parent.rglob("mine-1.tar*") if p.is_file()]
    assert not [p for p in (folder.parent / ".downloads").iterdir() if p.name.startswith("tmp")]


@pytest.mark.parametrize("version", ["1", "2"])
def test_the_shipped_quick_dataset_works_offline(version):
    """Both versions ship: quick@1 (record schema 1) and quick@2 (schema 4, the default: the newest)."""
    entry = next(e for e in registry() if e["name"] == "quick" and e["version"] == version)
    assert entry["urls"] == [f"package:quick-{version}.tar"]
    ds = load(f"quick@{version}")
    runs = ds.table("runs")
    assert runs.height == 72 and sorted(set(runs["seed"].to_list())) == list(range(8))
    assert set(runs["movements"].to_list()) == {2000} and runs["complete"].all()
    assert {a.started().schema_version for a in ds.archives()} == {1 if version == "1" else 4}
    assert load("quick").index["version"] == "2"


def test_dataset_cli(tar, tmp_path):
    res = runner.invoke(app, ["dataset", "list"])
    assert res.exit_code == 0 and "quick@1" in res.output
    res = runner.invoke(app, ["dataset", "info", "quick"])
    assert res.exit_code == 0 and json.loads(res.stdout)["name"] == "quick"
    res = runner.invoke(app, ["dataset", "info", "nope"])
    assert res.exit_code == 2 and "known: quick@1" in res.output
    res = runner.invoke(app, ["dataset", "build", str(tmp_path), "--name", "x", "--version", "1", "--out", str(tar)])
    assert res.exit_code == 2
    res = runner.invoke(app, ["figure", "4", "--dataset", str(tar), "--out", str(tmp_path / "f")])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "f" / "fig4.csv").is_file()


# --- issue 11, class 3: names and paths from outside are trusted (registries, dataset.json, tars) ------------------
#
# Every fault below is injected into a registry file, a dataset folder, a dataset .tar, a spec typed by the user or the
# filesystem under a write; each must end in DatasetError / exit 2 with one line naming the file, no traceback,
# nothing left in the cache or beside the target, and nothing outside touched.

INDEX = "dataset.json"
RUN_FILES = {"a-s0/events.mcap": b"these bytes are not MCAP", "a-s0/manifest.json": b"{}\n"}
SECRET = b"a file outside every dataset\n"


def _sha(b: bytes) -> str:
    return hashlib.sha256(b).hexdigest()


def _index(files: dict[str, bytes] = RUN_FILES, **over) -> dict:
    idx = {
        "format": 1,
        "name": "t",
        "version": "1",
        "description": "synthetic",
        "licence": "CC0-1.0",
        "runs": [{"run": "a-s0", "algorithm": "a", "seed": 0, "config_hash": "h"}],
        "files": [{"path": p, "sha256": _sha(b), "bytes": len(b)} for p, b in sorted(files.items())],
    }
    idx.update(over)
    return idx


def _tree(root: Path) -> dict[str, str]:
    """Every path under root with its content hash (links and folders by kind), never following links."""
    out = {}
    for d, dirs, names in os.walk(root):
        for n in dirs + names:
            p = Path(d) / n
            rel = str(p.relative_to(root))
            out[rel] = f"link:{os.readlink(p)}" if p.is_symlink() else "dir" if p.is_dir() else _sha(p.read_bytes())
    return out


@pytest.fixture
def sandbox(tmp_path, monkeypatch):
    """A tmp_path with a cache, a temp dir and a secret file outside, all watched: see _untouched."""
    tmpdir = tmp_path / "tmp"
    tmpdir.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmpdir))
    datasets_dir().mkdir(parents=True)
    (tmp_path / "outside").mkdir()
    (tmp_path / "outside" / "secret.bin").write_bytes(SECRET)
    monkeypatch.delenv("SGIM_REPRO_REGISTRY", raising=False)
    return tmp_path


def _one_line(msg: str, *names) -> str:
    assert "\n" not in msg.strip() and "Traceback" not in msg, msg
    for n in names:
        assert str(n) in msg, (n, msg)
    return msg


def _raises(fn, *names) -> str:
    with pytest.raises(DatasetError) as info:
        fn()
    return _one_line(str(info.value), *names)


def _cli_fails(args: list[str], *names) -> str:
    res = runner.invoke(app, [str(a) for a in args])
    assert res.exit_code == 2, res.output
    assert isinstance(res.exception, SystemExit), res.exception
    # off a terminal a command says its stages first (`figure: loading dataset ...`): the error is one line
    said = [line for line in res.stderr.splitlines() if not line.startswith(("figure: ", "claims: ", "report: "))]
    assert len(said) == 1 and said[0].startswith("error: "), res.stderr
    return _one_line(said[0] + "\n", *names)


# --- registries ---------------------------------------------------------------------------------------------------

GOOD_ENTRY = {"name": "t", "version": "1", "sha256": "0" * 64, "bytes": 10, "urls": ["package:t-1.tar"]}


def _entry(**over):
    e = dict(GOOD_ENTRY, **over)
    return {k: v for k, v in e.items() if v is not ...}


REGISTRY_FAULTS = {
    "not-json": b'{"datasets": [',
    "not-utf8": b'{"datasets": [{"name": "\xff\xfe"}]}',
    "utf16": json.dumps({"datasets": []}).encode("utf-16"),
    "empty-file": b"",
    "too-deep": b"[" * 100_000 + b"]" * 100_000,
    "bare-list": [GOOD_ENTRY],
    "bare-entry": GOOD_ENTRY,
    "a-string": "quick",
    "a-number": 3,
    "null": None,
    "no-datasets": {},
    "datasets-an-object": {"datasets": {"t": GOOD_ENTRY}},
    "datasets-a-string": {"datasets": "t"},
    "entry-a-string": {"datasets": ["quick"]},
    "entry-a-number": {"datasets": [1]},
    "entry-a-list": {"datasets": [["t", "1"]]},
    "no-name": {"datasets": [_entry(name=...)]},
    "no-version": {"datasets": [_entry(version=...)]},
    "no-sha256": {"datasets": [_entry(sha256=...)]},
    "no-bytes": {"datasets": [_entry(bytes=...)]},
    "no-urls": {"datasets": [_entry(urls=...)]},
    "name-traversal": {"datasets": [_entry(name="../../../x")]},
    "name-slash": {"datasets": [_entry(name="a/b")]},
    "name-dotdot": {"datasets": [_entry(name="..")]},
    "name-dot": {"datasets": [_entry(name=".")]},
    "name-hidden": {"datasets": [_entry(name=".cache")]},
    "name-absolute": {"datasets": [_entry(name="/etc")]},
    "name-empty": {"datasets": [_entry(name="")]},
    "name-dotdot-inside": {"datasets": [_entry(name="a..b")]},
    "name-backslash": {"datasets": [_entry(name="a\\..\\b")]},
    "name-glob": {"datasets": [_entry(name="t*")]},
    "name-newline": {"datasets": [_entry(name="t\nerror: forged")]},
    "name-nul": {"datasets": [_entry(name="t\x00")]},
    "name-too-long": {"datasets": [_entry(name="a" * 300)]},
    "name-a-number": {"datasets": [_entry(name=5)]},
    "name-null": {"datasets": [_entry(name=None)]},
    "version-not-a-number": {"datasets": [_entry(version="abc")]},
    "version-dotted": {"datasets": [_entry(version="1.2")]},
    "version-zero": {"datasets": [_entry(version="0")]},
    "version-negative": {"datasets": [_entry(version=-1)]},
    "version-leading-zero": {"datasets": [_entry(version="01")]},
    "version-traversal": {"datasets": [_entry(version="1/../../x")]},
    "version-bool": {"datasets": [_entry(version=True)]},
    "version-float": {"datasets": [_entry(version=1.5)]},
    "version-huge": {"datasets": [_entry(version="1" * 40)]},
    "version-a-list": {"datasets": [_entry(version=[1])]},
    "sha256-short": {"datasets": [_entry(sha256="abc")]},
    "sha256-not-hex": {"datasets": [_entry(sha256="z" * 64)]},
    "sha256-a-number": {"datasets": [_entry(sha256=0)]},
    "bytes-a-string": {"datasets": [_entry(bytes="10")]},
    "bytes-zero": {"datasets": [_entry(bytes=0)]},
    "bytes-negative": {"datasets": [_entry(bytes=-10)]},
    "bytes-bool": {"datasets": [_entry(bytes=True)]},
    "bytes-float": {"datasets": [_entry(bytes=1e400)]},
    "urls-a-string": {"datasets": [_entry(urls="https://example.org/t-1.tar")]},
    "urls-empty": {"datasets": [_entry(urls=[])]},
    "urls-a-number": {"datasets": [_entry(urls=[3])]},
    "urls-blank": {"datasets": [_entry(urls=[" "])]},
    "url-package-traversal": {"datasets": [_entry(urls=["package:../../../outside/secret.bin"])]},
    "description-a-number": {"datasets": [_entry(description=3)]},
    "licence-a-list": {"datasets": [_entry(licence=["MIT"])]},
    "second-entry-bad": {"datasets": [GOOD_ENTRY, _entry(name="u", version="x")]},
    "conflicts-with-shipped": {"datasets": [_entry(name="quick", version="1")]},
}


def _write_registry(path: Path, content) -> Path:
    path.write_bytes(content if isinstance(content, bytes) else json.dumps(content).encode())
    return path


@pytest.mark.parametrize("fault", sorted(REGISTRY_FAULTS))
@pytest.mark.fault("registry: wrong shape")
def test_a_registry_of_the_wrong_shape_is_one_line_naming_the_file(sandbox, monkeypatch, fault):
    reg = _write_registry(sandbox / "registry.json", REGISTRY_FAULTS[fault])
    monkeypatch.setenv("SGIM_REPRO_REGISTRY", str(reg))
    before = _tree(sandbox)
    msg = _raises(registry, reg)
    if fault == "name-newline":
        assert "forged" in msg and "\\n" in msg  # the newline is shown escaped, never printed
    for args in (["dataset", "list"], ["dataset", "info", "quick"], ["dataset", "fetch", "quick"]):
        _cli_fails(args, reg)
    _raises(lambda: load("quick"), reg)
    assert _tree(sandbox) == before


@pytest.mark.parametrize(
    "path",
    ["missing.json", "a-folder"],
)
@pytest.mark.fault("registry: unreadable file")
def test_a_registry_file_that_cannot_be_read_is_named(sandbox, monkeypatch, path):
    (sandbox / "a-folder").mkdir()
    monkeypatch.setenv("SGIM_REPRO_REGISTRY", os.pathsep.join(["", str(sandbox / path)]))
    _raises(registry, sandbox / path)
    _cli_fails(["dataset", "list"], sandbox / path)


def test_the_registry_shape_bare_list_and_bare_entry_are_refused_with_the_expected_shape(sandbox, monkeypatch):
    reg = sandbox / "registry.json"
    for content, hint in ((GOOD_ENTRY, "looks like one entry"), ([GOOD_ENTRY], "got `array`")):
        _write_registry(reg, content)
        monkeypatch.setenv("SGIM_REPRO_REGISTRY", str(reg))
        msg = _raises(registry, reg)
        assert hint in msg and '{"datasets": [' in msg, msg


def test_registry_entries_are_normalised_duplicates_listed_once_and_unknown_keys_ignored(sandbox, monkeypatch):
    a = _write_registry(sandbox / "a.json", {"datasets": [_entry(version=2, comment="mine")], "note": "x"})
    b = _write_registry(sandbox / "b.json", {"datasets": [_entry(version="2"), _entry(version="10")]})
    c = _write_registry(sandbox / "c.json", {"datasets": []})
    monkeypatch.setenv("SGIM_REPRO_REGISTRY", os.pathsep.join(map(str, (a, b, c))))
    specs = [f"{e['name']}@{e['version']}" for e in registry()]
    assert specs == ["quick@1", "quick@2", "t@2", "t@10"]
    res = runner.invoke(app, ["dataset", "info", "t"])  # the newest by number: 10, not "2" > "10"
    assert res.exit_code == 0 and json.loads(res.stdout)["version"] == "10"
    res = runner.invoke(app, ["dataset", "list"])
    assert res.exit_code == 0 and "t@2 " in res.output and "t@10 " in res.output


@pytest.mark.parametrize(
    "spec",
    [
        "../../../victim",
        "../../../victim@1",
        "a/b",
        "/etc",
        "..",
        ".",
        "",
        "quick@",
        "quick@abc",
        "quick@0",
        "quick@01",
        "quick@-1",
        "quick@1.0",
        "quick@1/../../x",
        "quick@1@2",
        "qu ick",
    ],
)
@pytest.mark.fault("dataset: bad name or spec")
def test_a_spec_that_is_no_name_is_refused_before_any_path_is_built(sandbox, spec):
    before = _tree(sandbox)
    msg = _raises(lambda: fetch(spec))
    assert "expected" in msg or "no dataset" in msg, msg
    for cmd in ("info", "fetch"):
        _cli_fails(["dataset", cmd, spec])
    assert _tree(sandbox) == before


def _synthetic_tar(path: Path, members: list[tuple], fmt=tarfile.GNU_FORMAT) -> Path:
    """members: (name, bytes) for a file, or (name, type, linkname) for anything else."""
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w", format=fmt) as t:
        for m in members:
            info = tarfile.TarInfo(m[0])
            if len(m) == 2:
                info.size = len(m[1])
                t.addfile(info, io.BytesIO(m[1]))
            else:
                info.type, info.linkname = m[1], m[2]
                t.addfile(info)
    path.write_bytes(buf.getvalue())
    return path


def _good_members(index: dict | None = None, files: dict[str, bytes] = RUN_FILES) -> list[tuple]:
    return [(INDEX, json.dumps(index or _index(files)).encode()), *sorted(files.items())]


@pytest.mark.fault("registry: path traversal")
def test_a_registry_entry_named_to_climb_out_of_the_cache_deletes_nothing(sandbox, monkeypatch):
    good = _synthetic_tar(sandbox / "t-1.tar", _good_members())
    victim = sandbox / "victim-1"  # where cache/sgim-repro/datasets/../../../victim-1 lands
    victim.mkdir()
    (victim / INDEX).write_text("{}")  # a "damaged dataset" the old code would rmtree
    (victim / "precious.txt").write_text("keep me")
    assert (datasets_dir() / "../../../victim-1").resolve() == victim.resolve()
    entry = _entry(name="../../../victim", sha256=_sha(good.read_bytes()), bytes=good.stat().st_size, urls=[str(good)])
    reg = _write_registry(sandbox / "registry.json", {"datasets": [entry]})
    monkeypatch.setenv("SGIM_REPRO_REGISTRY", str(reg))
    before = _tree(sandbox)
    _raises(lambda: fetch("../../../victim@1"), "expected a name")
    _cli_fails(["dataset", "fetch", "../../../victim"])
    _cli_fails(["dataset", "fetch", "quick"], reg)  # the file is refused as a whole
    assert _tree(sandbox) == before and (victim / "precious.txt").read_text() == "keep me"


# --- dataset folders and their dataset.json ------------------------------------------------------------------------


def _edit(fn):
    def mutate(folder: Path, outside: Path) -> None:
        idx = json.loads((folder / INDEX).read_text())
        fn(idx, outside)
        (folder / INDEX).write_text(json.dumps(idx))

    return mutate


def _write(rel: str, data: bytes):
    return lambda folder, outside: (folder / rel).write_bytes(data)


def _files_entry(path: str, data: bytes = SECRET) -> dict:
    return {"path": path, "sha256": _sha(data), "bytes": len(data)}


def _link_out(rel: str):
    def mutate(folder: Path, outside: Path) -> None:
        (folder / rel).unlink()
        (folder / rel).symlink_to(outside / "secret.bin")
        _edit(lambda i, o: i["files"].__setitem__(0, _files_entry(rel)))(folder, outside)  # its hash even matches

    return mutate


def _unhashed_run(folder: Path, outside: Path) -> None:
    (folder / "b-s0").mkdir()
    (folder / "b-s0" / "events.mcap").write_bytes(SECRET)
    _edit(lambda i, o: i["runs"].append({"run": "b-s0", "algorithm": "b", "seed": 0, "config_hash": "h"}))(
        folder, outside
    )


def _index_link_out(folder: Path, outside: Path) -> None:
    (outside / INDEX).write_bytes((folder / INDEX).read_bytes())
    (folder / INDEX).unlink()
    (folder / INDEX).symlink_to(outside / INDEX)


FOLDER_FAULTS = {
    "index-missing": lambda folder, outside: (folder / INDEX).unlink(),
    "index-not-json": _write(INDEX, b'{"format": 1,'),
    "index-not-utf8": _write(INDEX, b'{"format": 1, "name": "\xff"}'),
    "index-a-list": _write(INDEX, b"[]"),
    "index-a-string": _write(INDEX, b'"dataset"'),
    "index-null": _write(INDEX, b"null"),
    "index-a-folder": lambda folder, outside: ((folder / INDEX).unlink(), (folder / INDEX).mkdir()),
    "index-links-outside": _index_link_out,
    "format-missing": _edit(lambda i, o: i.pop("format")),
    "format-2": _edit(lambda i, o: i.update(format=2)),
    "format-true": _edit(lambda i, o: i.update(format=True)),
    "format-a-string": _edit(lambda i, o: i.update(format="1")),
    "name-missing": _edit(lambda i, o: i.pop("name")),
    "name-traversal": _edit(lambda i, o: i.update(name="../x")),
    "version-not-a-number": _edit(lambda i, o: i.update(version="v1")),
    "version-float": _edit(lambda i, o: i.update(version=1.0)),
    "description-a-number": _edit(lambda i, o: i.update(description=1)),
    "protocol-a-list": _edit(lambda i, o: i.update(protocol=[])),
    "files-missing": _edit(lambda i, o: i.pop("files")),
    "files-an-object": _edit(lambda i, o: i.update(files={"a-s0/events.mcap": "x"})),
    "files-entry-a-string": _edit(lambda i, o: i["files"].__setitem__(0, "a-s0/events.mcap")),
    "files-entry-no-sha256": _edit(lambda i, o: i["files"][0].pop("sha256")),
    "files-entry-no-bytes": _edit(lambda i, o: i["files"][0].pop("bytes")),
    "files-entry-no-path": _edit(lambda i, o: i["files"][0].pop("path")),
    "files-entry-bytes-a-string": _edit(lambda i, o: i["files"][0].update(bytes="24")),
    "files-entry-bytes-negative": _edit(lambda i, o: i["files"][0].update(bytes=-1)),
    "files-entry-sha256-upper": _edit(lambda i, o: i["files"][0].update(sha256=i["files"][0]["sha256"].upper())),
    "files-path-dotdot": _edit(lambda i, o: i["files"].append(_files_entry("../../outside/secret.bin"))),
    "files-path-dotdot-inside": _edit(lambda i, o: i["files"].append(_files_entry("a-s0/../../outside/secret.bin"))),
    "files-path-absolute": _edit(lambda i, o: i["files"].append(_files_entry(str(o / "secret.bin")))),
    "files-path-backslash": _edit(lambda i, o: i["files"].append(_files_entry("..\\outside\\secret.bin"))),
    "files-path-empty-part": _edit(lambda i, o: i["files"].append(_files_entry("a-s0//x"))),
    "files-path-dot-part": _edit(lambda i, o: i["files"].append(_files_entry("./a-s0/x"))),
    "files-path-empty": _edit(lambda i, o: i["files"].append(_files_entry(""))),
    "files-path-a-number": _edit(lambda i, o: i["files"].append({"path": 1, "sha256": "0" * 64, "bytes": 1})),
    "files-path-twice": _edit(lambda i, o: i["files"].append(dict(i["files"][0]))),
    "files-path-the-index": _edit(lambda i, o: i["files"].append(_files_entry(INDEX))),
    "files-path-file-and-folder": _edit(lambda i, o: i["files"].append(_files_entry("a-s0/events.mcap/x"))),
    "runs-missing": _edit(lambda i, o: i.pop("runs")),
    "runs-empty": _edit(lambda i, o: i.update(runs=[])),
    "runs-an-object": _edit(lambda i, o: i.update(runs={"a-s0": {}})),
    "run-a-string": _edit(lambda i, o: i.update(runs=["a-s0"])),
    "run-no-run": _edit(lambda i, o: i["runs"][0].pop("run")),
    "run-traversal": _edit(lambda i, o: i["runs"][0].update(run="../../outside")),
    "run-absolute": _edit(lambda i, o: i["runs"][0].update(run=str(o))),
    "run-twice": _edit(lambda i, o: i["runs"].append(dict(i["runs"][0]))),
    "run-seed-negative": _edit(lambda i, o: i["runs"][0].update(seed=-1)),
    "run-seed-a-string": _edit(lambda i, o: i["runs"][0].update(seed="0")),
    "run-not-hashed": _unhashed_run,
    "file-missing": lambda folder, outside: (folder / "a-s0" / "manifest.json").unlink(),
    "file-wrong-hash": _write("a-s0/events.mcap", b"these bytes are not MCAQ"),
    "file-wrong-size": _write("a-s0/events.mcap", b"these bytes are not MCAP, longer"),
    "file-a-folder": lambda folder, outside: (
        (folder / "a-s0/manifest.json").unlink(),
        (folder / "a-s0/manifest.json").mkdir(),
    ),
    "file-links-outside": _link_out("a-s0/events.mcap"),
    "run-folder-links-outside": lambda folder, outside: (
        shutil.copytree(folder / "a-s0", outside / "a-s0"),
        shutil.rmtree(folder / "a-s0"),
        (folder / "a-s0").symlink_to(outside / "a-s0"),
    ),
}


def _synthetic_folder(folder: Path, index: dict | None = None, files: dict[str, bytes] = RUN_FILES) -> Path:
    for rel, data in files.items():
        (folder / rel).parent.mkdir(parents=True, exist_ok=True)
        (folder / rel).write_bytes(data)
    (folder / INDEX).write_text(json.dumps(index or _index(files)))
    return folder


@pytest.mark.parametrize("fault", sorted(FOLDER_FAULTS))
@pytest.mark.fault("dataset: damaged or hostile folder")
def test_a_damaged_or_hostile_dataset_folder_is_refused_in_one_line(sandbox, fault):
    folder = _synthetic_folder(sandbox / "ds")
    assert load(folder).name == "t@1"  # the undamaged synthetic dataset opens
    FOLDER_FAULTS[fault](folder, sandbox / "outside")
    before = _tree(sandbox)
    _raises(lambda: load(folder), folder)
    _cli_fails(["figure", "4", "--dataset", folder, "--out", sandbox / "fig"], folder)
    assert _tree(sandbox) == before


def test_only_the_hashed_bytes_are_parsed_even_when_the_file_changes_after_load(sandbox):
    folder = _synthetic_folder(sandbox / "ds")
    ds = load(folder)
    (folder / "a-s0" / "events.mcap").write_bytes(b"these bytes are not MCAQ")  # same size, after verification
    _raises(ds.archives, folder / "a-s0" / "events.mcap", "does not match its sha256")
    (folder / "a-s0" / "events.mcap").write_bytes(RUN_FILES["a-s0/events.mcap"])
    _raises(load(folder).archives, "not an MCAP archive")  # hashed but not MCAP: a DatasetError, not ArchiveError


# --- dataset tars --------------------------------------------------------------------------------------------------


def _members_with(*extra, drop=()):
    return lambda: [m for m in _good_members() if m[0] not in drop] + list(extra)


def _altered_index(fn):
    def members():
        idx = _index()
        fn(idx)
        return _good_members(idx)

    return members


TAR_FAULTS = {
    "member-dotdot": _members_with(("../evil.txt", b"evil")),
    "member-dotdot-inside": _members_with(("a-s0/../../evil.txt", b"evil")),
    "member-absolute": _members_with(("/tmp/evil.txt", b"evil")),
    "member-backslash": _members_with(("..\\evil.txt", b"evil")),
    "member-symlink-out": _members_with(
        ("a-s0/events.mcap", tarfile.SYMTYPE, "/etc/passwd"), drop=("a-s0/events.mcap",)
    ),
    "member-symlink-in": _members_with(("a-s0/x", tarfile.SYMTYPE, "manifest.json")),
    "member-hardlink": _members_with(
        ("a-s0/events.mcap", tarfile.LNKTYPE, "../../outside/secret.bin"), drop=("a-s0/events.mcap",)
    ),
    "member-device": _members_with(("a-s0/dev", tarfile.CHRTYPE, "")),
    "member-fifo": _members_with(("a-s0/fifo", tarfile.FIFOTYPE, "")),
    "member-unlisted": _members_with(("notes.txt", b"not hashed")),
    "member-twice": _members_with(("a-s0/events.mcap", b"these bytes are not MCAQ")),
    "member-size-differs": _members_with(("a-s0/events.mcap", b"longer than listed"), drop=("a-s0/events.mcap",)),
    "member-altered": _members_with(("a-s0/events.mcap", b"these bytes are not MCAQ"), drop=("a-s0/events.mcap",)),
    "member-listed-missing": _members_with(drop=("a-s0/manifest.json",)),
    "index-missing": _members_with(drop=(INDEX,)),
    "index-twice": _members_with((INDEX, b"{}")),
    "index-a-folder": lambda: [(INDEX, tarfile.DIRTYPE, ""), *sorted(RUN_FILES.items())],
    "index-a-symlink": lambda: [(INDEX, tarfile.SYMTYPE, "/etc/hostname"), *sorted(RUN_FILES.items())],
    "index-not-json": lambda: [(INDEX, b"{"), *sorted(RUN_FILES.items())],
    "index-without-files": _altered_index(lambda i: i.pop("files")),
    "index-path-outside": _altered_index(lambda i: i["files"].append(_files_entry("../evil.txt", b"evil"))),
    "index-run-not-hashed": _altered_index(lambda i: i["runs"].append(dict(i["runs"][0], run="b-s0"))),
    "index-version-not-a-number": _altered_index(lambda i: i.update(version="one")),
}

BYTE_FAULTS = {
    "empty-file": lambda raw: b"",
    "not-a-tar": lambda raw: b"PK\x03\x04 a zip, say" * 100,
    "gzip-compressed": gzip.compress,
    "truncated-in-index": lambda raw: raw[:700],
    "truncated-in-data": lambda raw: raw[: 512 * 5 + 10],
    "truncated-at-a-header": lambda raw: raw[: 512 * 3],
    "header-damaged": lambda raw: raw[: 512 * 3] + b"\x01" * 512 + raw[512 * 4 :],
}


def _tar_case(sandbox: Path, kind: str) -> Path:
    path = sandbox / "t-1.tar"
    if kind in TAR_FAULTS:
        return _synthetic_tar(path, TAR_FAULTS[kind]())
    big = dict(RUN_FILES, **{"a-s0/events.mcap": b"m" * 3000})
    raw = _synthetic_tar(path, _good_members(files=big)).read_bytes()
    path.write_bytes(BYTE_FAULTS[kind](raw))
    return path


@pytest.mark.parametrize("kind", sorted(TAR_FAULTS) + sorted(BYTE_FAULTS))
@pytest.mark.fault("dataset: damaged or hostile tar")
def test_a_hostile_or_damaged_dataset_tar_is_refused_and_leaves_nothing(sandbox, monkeypatch, kind):
    tar_path = _tar_case(sandbox, kind)
    entry = _entry(sha256=_sha(tar_path.read_bytes()), bytes=max(1, tar_path.stat().st_size), urls=[str(tar_path)])
    reg = _write_registry(sandbox / "registry.json", {"datasets": [entry]})
    monkeypatch.setenv("SGIM_REPRO_REGISTRY", str(reg))
    before = _tree(sandbox)
    _raises(lambda: load(tar_path), tar_path)
    _cli_fails(["figure", "4", "--dataset", tar_path, "--out", sandbox / "fig"], tar_path)
    if kind != "empty-file":  # a registry entry cannot say 0 bytes: the size check stops it first
        _raises(lambda: fetch("t@1"), "could not fetch t@1", tar_path)
        _cli_fails(["dataset", "fetch", "t"], tar_path)
    assert _tree(sandbox) == before, "something was left behind, deleted or written outside"
    assert not (sandbox / "evil.txt").exists() and not Path("/tmp/evil.txt").exists()


def test_a_tar_repacked_with_dot_slash_names_and_folders_opens(sandbox):
    members = [(".", tarfile.DIRTYPE, ""), ("./a-s0", tarfile.DIRTYPE, "")]
    members += [(f"./{n}", b) for n, b in _good_members()]
    assert load(_synthetic_tar(sandbox / "t.tar", members, fmt=tarfile.PAX_FORMAT)).name == "t@1"


@pytest.mark.fault("dataset: damaged cached copy")
def test_a_damaged_copy_in_the_cache_is_unpacked_again(sandbox):
    tar_path = _synthetic_tar(sandbox / "t-1.tar", _good_members())
    ds = load(tar_path)
    (ds.path / "a-s0" / "events.mcap").write_bytes(b"damaged")
    again = load(tar_path)
    assert again.path == ds.path and (ds.path / "a-s0" / "events.mcap").read_bytes() == RUN_FILES["a-s0/events.mcap"]
    assert sorted(p.name for p in datasets_dir().iterdir()) == [ds.path.name]


# --- fetch: sizes, sources ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("fault", ["wrong-size", "missing-file", "missing-package-file", "wrong-sha256"])
@pytest.mark.fault("dataset: bad download")
def test_fetch_checks_size_and_hash_of_every_source_and_leaves_nothing(sandbox, monkeypatch, fault):
    good = _synthetic_tar(sandbox / "t-1.tar", _good_members())
    entry = _entry(sha256=_sha(good.read_bytes()), bytes=good.stat().st_size, urls=[str(good)])
    entry = {
        "wrong-size": dict(entry, bytes=entry["bytes"] + 1),
        "missing-file": dict(entry, urls=[str(sandbox / "nope.tar")]),
        "missing-package-file": dict(entry, urls=["package:nope.tar"]),
        "wrong-sha256": dict(entry, sha256=_sha(b"other")),
    }[fault]
    monkeypatch.setenv("SGIM_REPRO_REGISTRY", str(_write_registry(sandbox / "registry.json", {"datasets": [entry]})))
    before = _tree(sandbox)
    _raises(lambda: fetch("t"), "could not fetch t@1", entry["urls"][0])
    _cli_fails(["dataset", "fetch", "t@1"], "could not fetch t@1")
    assert _tree(sandbox) == before


# --- writes that fail half-way: temporaries removed, what was there kept --------------------------------------------


def _failing_replace(fail_on: int):
    real, calls = os.replace, []

    def replace(src, dst):
        calls.append((src, dst))
        if len(calls) == fail_on:
            raise OSError(28, "No space left on device")
        return real(src, dst)

    return replace


@pytest.mark.parametrize("fail_on", [1, 2])
@pytest.mark.fault("dataset: unpack fails half-way")
def test_unpack_that_fails_half_way_keeps_the_old_copy_and_no_temporary(sandbox, monkeypatch, fail_on):
    tar_path = _synthetic_tar(sandbox / "t-1.tar", _good_members())
    ds = load(tar_path)
    (ds.path / "a-s0" / "events.mcap").write_bytes(b"damaged")  # so the next load unpacks again
    before = _tree(sandbox)
    monkeypatch.setattr(dsformat.os, "replace", _failing_replace(fail_on))
    _raises(lambda: load(tar_path), tar_path, "No space left")
    assert _tree(sandbox) == before  # the old copy is where it was, no .local-* temporary


@pytest.mark.parametrize("error", [OSError(28, "No space left on device"), RuntimeError("a bug"), KeyboardInterrupt()])
@pytest.mark.fault("dataset: unpack fails half-way")
def test_unpack_removes_its_temporary_on_any_exception(sandbox, monkeypatch, error):
    tar_path = _synthetic_tar(sandbox / "t-1.tar", _good_members())

    def boom(*args, **kwargs):
        raise error

    monkeypatch.setattr(tarfile.TarFile, "extractall", boom)
    before = _tree(sandbox)
    if isinstance(error, OSError):
        _raises(lambda: load(tar_path), tar_path)
    else:  # not a user's mistake: it propagates, but the temporary goes
        with pytest.raises(type(error)):
            load(tar_path)
    assert _tree(sandbox) == before


@pytest.mark.parametrize("out", ["mine-1.tar", "mine"])
@pytest.mark.parametrize("error", [OSError(28, "No space left on device"), KeyboardInterrupt()])
@pytest.mark.fault("dataset: build fails half-way")
def test_build_that_fails_half_way_leaves_no_temporary(run_folder, sandbox, monkeypatch, out, error):
    def boom(*args, **kwargs):
        raise error

    monkeypatch.setattr(tarfile.TarFile, "addfile", boom)
    monkeypatch.setattr(Path, "write_bytes", boom)
    before = _tree(sandbox)
    if isinstance(error, OSError):
        _raises(lambda: build([run_folder], name="mine", version="1", out=sandbox / out), sandbox / out, "No space")
        _cli_fails(["dataset", "build", run_folder, "--name", "mine", "--version", "1", "--out", sandbox / out], out)
    else:
        with pytest.raises(KeyboardInterrupt):
            build([run_folder], name="mine", version="1", out=sandbox / out)
    assert _tree(sandbox) == before


@pytest.mark.fault("dataset: build fails half-way")
def test_build_force_that_fails_half_way_keeps_the_old_dataset(run_folder, sandbox, monkeypatch):
    old = build([run_folder], name="mine", version="1", out=sandbox / "mine")
    before = _tree(sandbox)
    monkeypatch.setattr(dsformat.os, "replace", _failing_replace(2))
    _raises(lambda: build([run_folder], name="mine", version="2", out=old, force=True), old, "No space")
    assert _tree(sandbox) == before
    monkeypatch.undo()
    build([run_folder], name="mine", version="2", out=old, force=True)
    assert load(old).name == "mine@2" and not [p for p in sandbox.iterdir() if p.name.startswith(".mine")]


@pytest.mark.parametrize(
    ("option", "value"),
    [
        ("--name", "../../x"),
        ("--name", "a/b"),
        ("--name", ""),
        ("--name", ".hidden"),
        ("--name", "a..b"),
        ("--version", "abc"),
        ("--version", "0"),
        ("--version", "1.5"),
        ("--version", "../1"),
    ],
)
@pytest.mark.fault("dataset: bad name or spec")
def test_build_refuses_a_name_or_version_that_no_registry_would_take(run_folder, sandbox, option, value):
    args = {"--name": "mine", "--version": "1"} | {option: value}
    before = _tree(sandbox)
    cmd = ["dataset", "build", run_folder, "--out", sandbox / "mine-1.tar", *[x for kv in args.items() for x in kv]]
    _cli_fails(cmd, "expected")
    assert _tree(sandbox) == before


@pytest.mark.parametrize(
    ("target", "fmt"),
    [
        ("a-folder.tar", "old form"),
        ("a-file", "old form"),
        ("out/mine-1.tar", "tar"),
        ("out/mine-1", "folder"),
    ],
)
@pytest.mark.fault("dataset: --force onto a user file")
def test_build_force_replaces_only_a_dataset_never_another_folder_or_file(run_folder, sandbox, target, fmt):
    out = sandbox / target
    if target == "a-file":
        out.write_text("user data")
    else:
        out.mkdir(parents=True)
        (out / "thesis.tex").write_text("user data")
    before = _tree(sandbox)
    where = ["--out", out] if fmt == "old form" else ["--out", out.parent, "--format", fmt]
    _cli_fails(["dataset", "build", run_folder, "--name", "mine", "--version", "1", *where, "--force"], out)
    assert _tree(sandbox) == before


def test_build_out_is_the_folder_written_into_and_the_old_tar_form_still_works(run_folder, tmp_path):
    args = ["dataset", "build", str(run_folder), "--name", "mine", "--version", "1"]
    res = runner.invoke(app, [*args, "--out", str(tmp_path / "new" / "place")])
    assert res.exit_code == 0, res.output
    tar = tmp_path / "new" / "place" / "mine-1.tar"
    assert json.loads(res.stdout)["datasets"][0]["urls"][0] == str(tar.resolve()) and "deprecated" not in res.stderr
    res = runner.invoke(app, [*args, "--out", str(tmp_path / "new" / "place"), "--format", "folder"])
    assert res.exit_code == 0 and res.stdout == "" and load(tmp_path / "new" / "place" / "mine-1").name == "mine@1"
    res = runner.invoke(app, [*args, "--out", str(tmp_path / "old.tar")])
    assert res.exit_code == 0 and "deprecated" in res.stderr and "--out is now the folder" in res.stderr
    assert (tmp_path / "old.tar").read_bytes() == tar.read_bytes()
    res = runner.invoke(app, [*args, "--out", str(tmp_path / "old.tar")])  # the old form refuses as before
    assert res.exit_code == 2 and res.output.splitlines() == [
        f"error: {tmp_path / 'old.tar'} exists; pass --force to overwrite it"
    ]


def test_build_prints_a_registry_file_that_the_registry_reads_back(run_folder, sandbox, monkeypatch):
    out = sandbox / "mine-3.tar"
    res = runner.invoke(
        app, ["dataset", "build", str(run_folder), "--name", "mine", "--version", "3", "--out", str(out)]
    )
    assert res.exit_code == 0, res.output
    printed = json.loads(res.stdout)  # stdout is the whole registry file, messages are on stderr
    assert set(printed) == {"datasets"} and printed["datasets"][0]["urls"][0] == str(out.resolve())
    assert "SGIM_REPRO_REGISTRY" in res.stderr and "wrote" in res.stderr
    reg = sandbox / "mine.json"
    reg.write_text(res.stdout)  # saved as printed: `dataset build ... > mine.json`
    monkeypatch.setenv("SGIM_REPRO_REGISTRY", str(reg))
    assert [e["name"] for e in registry()] == ["quick", "quick", "mine"]
    assert runner.invoke(app, ["dataset", "fetch", "mine"]).exit_code == 0
    assert load("mine@3").table("runs").height == 4
    res = runner.invoke(app, ["dataset", "list"])
    lines = res.stdout.splitlines()
    assert res.exit_code == 0 and len(lines) == 3, res.output
    assert len({line.index(" MB") for line in lines}) == 1, lines  # sizes right-aligned, descriptions after


@pytest.mark.parametrize(
    ("content", "hint"),
    [
        ('{"name": "x", "version": "1"}', 'wrap it in {"datasets": [...]}'),
        ('[{"name": "x"}]', "got `array`"),
        ('{"datasets": [', "is not valid JSON"),
    ],
)
def test_a_pasted_entry_a_list_or_broken_json_is_one_line_naming_the_file(sandbox, monkeypatch, content, hint):
    reg = sandbox / "pasted.json"
    reg.write_text(content)
    monkeypatch.setenv("SGIM_REPRO_REGISTRY", str(reg))
    for args in (["dataset", "list"], ["dataset", "info", "quick"]):
        res = runner.invoke(app, args)
        assert res.exit_code == 2 and "Traceback" not in res.output, res.output
        assert res.stderr.count("\n") == 1 and str(reg) in res.stderr and hint in res.stderr, res.stderr


def test_a_dataset_repr_is_one_short_line():
    text = repr(load("quick"))
    assert "\n" not in text and len(text) < 250, text
    assert text.startswith(
        "<Dataset quick@2: 72 runs, algorithms 9 (emulation-1 ... sgim-acts), seeds 0-7, movements 2,000;"
    )
