import hashlib
import http.server
import json
import shutil
import threading

import polars as pl
import pytest
from typer.testing import CliRunner

from sgim_repro.analysis.runs import fresh_runs, protocol_config
from sgim_repro.archive.tables import tables
from sgim_repro.cli.app import app
from sgim_repro.datasets import DatasetError, build, fetch, load, registry
from sgim_repro.datasets.registry import entry_for_tar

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
    assert not [p for p in cache.glob("mine-2.tar*") if p.is_file()]


def test_an_interrupted_transfer_is_retried_and_never_left_half_written(tar, server, tmp_path, monkeypatch):
    httpd, handler = server
    url = f"http://127.0.0.1:{httpd.server_address[1]}/mine-1.tar"
    _registry(tmp_path, monkeypatch, entry_for_tar(tar, name="mine", version="1", urls=[url]))
    handler.truncate_first = 1
    folder = fetch("mine@1")
    assert handler.requests >= 2 and (folder / "dataset.json").is_file()
    shutil.rmtree(folder)
    for p in folder.parent.glob("mine-1.tar*"):
        p.unlink()
    handler.requests, handler.truncate_first = 0, 100  # always cut: every retry fails
    with pytest.raises(DatasetError, match="could not fetch mine@1"):
        fetch("mine@1")
    assert not folder.exists()
    assert not [p for p in folder.parent.glob("mine-1.tar*") if p.is_file()]


def test_the_shipped_quick_dataset_works_offline():
    entry = next(e for e in registry() if e["name"] == "quick")
    assert entry["urls"] == ["package:quick-1.tar"]
    ds = load("quick")
    runs = ds.table("runs")
    assert runs.height == 72 and sorted(set(runs["seed"].to_list())) == list(range(8))
    assert set(runs["movements"].to_list()) == {2000} and runs["complete"].all()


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
