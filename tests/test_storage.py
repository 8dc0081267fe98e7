"""sgim_repro.storage: a write is whole or absent, a folder replaced only once its successor is in place."""

import os
from pathlib import Path

import pytest

from sgim_repro import storage
from sgim_repro.storage import (
    atomic_folder,
    atomic_open,
    replace_folder,
    user_cache_dir,
    write_bytes_atomic,
    write_json_atomic,
)


def _tree(folder: Path) -> dict[str, bytes | None]:
    """Every path under ``folder`` with its bytes (None for a folder, the target for a link)."""
    out: dict[str, bytes | None] = {}
    for p in sorted(folder.rglob("*")):
        rel = str(p.relative_to(folder))
        out[rel] = os.readlink(p).encode() if p.is_symlink() else None if p.is_dir() else p.read_bytes()
    return out


def _failing_replace(monkeypatch, fail_on: int) -> list:
    real, calls = os.replace, []

    def replace(src, dst):
        calls.append((src, dst))
        if len(calls) == fail_on:
            raise OSError(28, "No space left on device")
        return real(src, dst)

    monkeypatch.setattr(storage.os, "replace", replace)
    return calls


def test_user_cache_dir_follows_xdg_cache_home_else_home(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert user_cache_dir() == tmp_path / "xdg" / "sgim-repro"
    monkeypatch.setenv("XDG_CACHE_HOME", "")  # set but empty: the default, as the XDG spec says
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert user_cache_dir() == tmp_path / "home" / ".cache" / "sgim-repro"


def test_the_old_homes_of_the_helpers_give_the_same_functions():
    from sgim_repro.env import world

    assert world.user_cache_dir is user_cache_dir and world.write_json_atomic is write_json_atomic


def test_write_json_atomic_writes_canonical_json_and_a_newline_creating_the_folder(tmp_path):
    target = tmp_path / "a" / "b" / "x.json"
    write_json_atomic(target, {"b": [1, 2.5], "a": "é"})
    assert target.read_bytes() == b'{"a":"\\u00e9","b":[1,2.5]}\n'
    assert target.stat().st_mode & 0o777 == 0o644
    assert _tree(tmp_path / "a") == {"b": None, "b/x.json": target.read_bytes()}  # no temporary beside it


def test_write_bytes_atomic_replaces_a_file_and_honours_mode(tmp_path):
    target = tmp_path / "x"
    target.write_bytes(b"old")
    write_bytes_atomic(target, b"new", mode=0o600)
    assert target.read_bytes() == b"new" and target.stat().st_mode & 0o777 == 0o600
    assert _tree(tmp_path) == {"x": b"new"}


@pytest.mark.parametrize("error", [OSError(28, "No space left on device"), KeyboardInterrupt()])
def test_a_write_that_fails_in_the_block_keeps_the_old_file_and_leaves_no_temporary(tmp_path, error):
    target = tmp_path / "x"
    target.write_bytes(b"old")
    with pytest.raises(type(error)), atomic_open(target) as f:
        f.write(b"half")
        raise error
    assert _tree(tmp_path) == {"x": b"old"}


def test_a_rename_that_fails_keeps_the_old_file_and_leaves_no_temporary(tmp_path, monkeypatch):
    target = tmp_path / "x"
    target.write_bytes(b"old")
    _failing_replace(monkeypatch, 1)
    with pytest.raises(OSError, match="No space"):
        write_bytes_atomic(target, b"new")
    assert _tree(tmp_path) == {"x": b"old"}


def test_a_fixed_temporary_name_is_used_and_removed(tmp_path, monkeypatch):
    calls = []
    real = os.replace
    monkeypatch.setattr(storage.os, "replace", lambda s, d: calls.append(Path(s).name) or real(s, d))
    (tmp_path / ".x.tmp").write_bytes(b"a leftover of a killed write")
    write_bytes_atomic(tmp_path / "x", b"new", temp=".x.tmp")
    assert calls == [".x.tmp"] and _tree(tmp_path) == {"x": b"new"}


def test_a_missing_folder_is_an_oserror_and_creates_nothing(tmp_path):
    with pytest.raises(FileNotFoundError):
        write_bytes_atomic(tmp_path / "no" / "x", b"new")
    assert _tree(tmp_path) == {}


def _folder(path: Path, content: bytes) -> Path:
    path.mkdir()
    (path / "f").write_bytes(content)
    return path


def test_replace_folder_moves_into_a_free_place_and_replaces_an_old_folder(tmp_path):
    replace_folder(_folder(tmp_path / "new1", b"1"), tmp_path / "dest")
    assert _tree(tmp_path) == {"dest": None, "dest/f": b"1"}
    replace_folder(_folder(tmp_path / "new2", b"2"), tmp_path / "dest")
    assert _tree(tmp_path) == {"dest": None, "dest/f": b"2"}  # the old one and its set-aside folder gone


def test_replace_folder_unlinks_a_link_at_dest_never_following_it(tmp_path):
    elsewhere = _folder(tmp_path / "elsewhere", b"user's")
    (tmp_path / "dest").symlink_to(elsewhere)
    replace_folder(_folder(tmp_path / "new", b"ours"), tmp_path / "dest")
    assert not (tmp_path / "dest").is_symlink() and (tmp_path / "dest" / "f").read_bytes() == b"ours"
    assert (elsewhere / "f").read_bytes() == b"user's"


@pytest.mark.parametrize("fail_on", [1, 2])
def test_replace_folder_that_fails_keeps_the_old_folder_where_it_was(tmp_path, monkeypatch, fail_on):
    _folder(tmp_path / "dest", b"old")
    _folder(tmp_path / "new", b"new")
    before = _tree(tmp_path)
    calls = _failing_replace(monkeypatch, fail_on)
    with pytest.raises(OSError, match="No space"):
        replace_folder(tmp_path / "new", tmp_path / "dest")
    assert _tree(tmp_path) == before  # old put back (after the second move failed), no set-aside folder
    assert len(calls) == (1 if fail_on == 1 else 3)


@pytest.mark.parametrize("error", [OSError(28, "No space left on device"), KeyboardInterrupt()])
def test_atomic_folder_that_fails_in_the_block_leaves_dest_and_no_staging_folder(tmp_path, error):
    _folder(tmp_path / "dest", b"old")
    before = _tree(tmp_path)
    with pytest.raises(type(error)), atomic_folder(tmp_path / "dest") as tmp:
        (tmp / "f").write_bytes(b"half")
        raise error
    assert _tree(tmp_path) == before


def test_atomic_folder_puts_the_complete_folder_in_place(tmp_path):
    with atomic_folder(tmp_path / "dest") as tmp:
        assert tmp.parent == tmp_path and tmp.name.startswith(".dest.")
        (tmp / "sub").mkdir()
        (tmp / "sub" / "f").write_bytes(b"1")
        assert not (tmp_path / "dest").exists()  # nothing visible before the block ends
    assert _tree(tmp_path) == {"dest": None, "dest/sub": None, "dest/sub/f": b"1"}
