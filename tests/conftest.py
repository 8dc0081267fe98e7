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


@pytest.fixture(autouse=True)
def _fault_tally(request):
    """A test marked ``fault(kind)`` injects one fault per case: logged as injected, and as meeting the
    contract when it passes, for the tally of ``python tests/test_faults.py`` (only when it asks)."""
    import json
    import os

    marker = request.node.get_closest_marker("fault")
    log = os.environ.get("SGIM_FAULTS_LOG")
    if marker is None or not log:
        yield
        return
    kind = marker.args[0]
    with open(log, "a") as f:
        f.write(json.dumps({"kind": kind, "event": "injected"}) + "\n")
    yield
    rep = getattr(request.node, "_sgim_call_report", None)
    if rep is not None and rep.passed:
        with open(log, "a") as f:
            f.write(json.dumps({"kind": kind, "event": "met"}) + "\n")


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item, call):
    rep = yield
    if rep.when == "call":
        item._sgim_call_report = rep
    return rep
