import pytest

from sgim_repro.env.world import tabletop_world


@pytest.fixture(scope="session")
def world():
    """The default tabletop world (shipped package data)."""
    return tabletop_world()


@pytest.fixture(autouse=True)
def _isolated_cache(tmp_path, monkeypatch):
    """Never touch the user's cache from tests."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
