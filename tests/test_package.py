"""The package as a whole: its layers and its dependency list, checked by import-linter and deptry (their
configuration is in pyproject.toml), and every module importable on its own.

Each check is also fed a case made to break it, to show it can fail.
"""

from __future__ import annotations

import importlib.metadata
import json
import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
PACKAGE_DIR = PYPROJECT["tool"]["setuptools"]["package-dir"]  # {"sgim_repro.cli": "cli", ...}
CONTRACTS = [c["name"] for c in PYPROJECT["tool"]["importlinter"]["contracts"]]


def _modules() -> list[str]:
    """Every module of the package, named as installed (``cli/app.py`` is ``sgim_repro.cli.app``)."""
    out = []
    for package, folder in PACKAGE_DIR.items():
        for f in (ROOT / folder).rglob("*.py"):
            parts = f.relative_to(ROOT / folder).with_suffix("").parts
            out.append(".".join((package, *(parts[:-1] if parts[-1] == "__init__" else parts))))
    return sorted(out)


# --- layers: import-linter ---------------------------------------------------------------------------------------


def _installed_tree(dest: Path) -> Path:
    """The package's sources laid out as installed (``dest/sgim_repro/cli/app.py``), as links to the files: the
    folder import-linter can read, since it finds subpackages on disk, not through package-dir."""
    for package, folder in sorted(PACKAGE_DIR.items()):
        shutil.copytree(
            ROOT / folder,
            dest.joinpath(*package.split(".")),
            copy_function=os.symlink,
            ignore=shutil.ignore_patterns("__pycache__", "*.so", "*.c"),
            dirs_exist_ok=True,
        )
    return dest


def lint_imports(tree: Path) -> tuple[dict[str, str], str]:
    """``lint-imports`` on ``tree``: {contract name: "KEPT" or "BROKEN"}, and its report."""
    run = "from importlinter.cli import lint_imports_command; lint_imports_command()"
    proc = subprocess.run(
        [sys.executable, "-c", run, str(ROOT / "pyproject.toml"), "--no-cache", "--no-logo"],
        cwd=tree,
        env={**os.environ, "PYTHONPATH": str(tree), "COLUMNS": "1000", "NO_COLOR": "1"},
        capture_output=True,
        text=True,
        timeout=300,
    )
    report = proc.stdout + proc.stderr
    status = {n: s for n in CONTRACTS for s in ("KEPT", "BROKEN") if f"{n} {s}" in report}
    assert set(status) == set(CONTRACTS), f"lint-imports did not judge every contract:\n{report}"
    assert (proc.returncode == 0) == all(s == "KEPT" for s in status.values()), report
    return status, report


def test_the_import_contracts_are_kept(tmp_path):
    status, report = lint_imports(_installed_tree(tmp_path))
    assert set(status.values()) == {"KEPT"}, report


#: the files added under sgim_repro/ (name: source), and the contracts they break (by the start of their names)
VIOLATIONS = {
    "upward import": ({"env/_bad.py": "from sgim_repro.analysis import run_cache\n"}, {"Layers", "No cycles"}),
    "module in no layer": ({"_bad.py": ""}, {"Layers"}),
    "cycle in a layer": (
        {"learner/_bad_a.py": "from . import _bad_b\n", "learner/_bad_b.py": "def f():\n    from . import _bad_a\n"},
        {"No cycles"},
    ),
    "drawing while running": ({"archive/_bad.py": "import matplotlib.pyplot\n"}, {"Runs never draw"}),
    "terminal output outside the CLI": ({"viewers/_bad.py": "from rich.console import Console\n"}, {"CLI only"}),
}


@pytest.mark.parametrize("case", VIOLATIONS)
def test_each_import_contract_bites(tmp_path, case):
    files, contracts = VIOLATIONS[case]
    tree = _installed_tree(tmp_path)
    for name, source in files.items():
        (tree / "sgim_repro" / name).write_text(source)
    status, report = lint_imports(tree)
    broken = {n for n, s in status.items() if s == "BROKEN"}
    assert broken == {n for n in CONTRACTS if n.startswith(tuple(contracts))}, report


# --- dependencies: deptry ----------------------------------------------------------------------------------------


def deptry(project: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "deptry", ".", "--no-ansi"],
        cwd=project,
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_every_third_party_import_is_declared_and_every_dependency_used():
    proc = deptry(ROOT)
    assert proc.returncode == 0, proc.stderr


def test_deptry_bites(tmp_path):
    (tmp_path / "pyproject.toml").write_text('[project]\nname = "bad"\nversion = "0"\ndependencies = ["scipy"]\n')
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "__init__.py").write_text("import numpy\n")
    proc = deptry(tmp_path)
    assert proc.returncode == 1
    assert "DEP003 'numpy' imported but it is a transitive dependency" in proc.stderr, proc.stderr
    assert "DEP002 'scipy' defined as a dependency but not used" in proc.stderr, proc.stderr


# --- each module alone: what neither tool sees -------------------------------------------------------------------


def optional_modules() -> list[str]:
    """The top-level modules of the distributions only the optional extras bring in (the ``test`` extra's tools
    aside): ``dask[distributed]`` brings dask and distributed."""
    project = PYPROJECT["project"]
    core = {canonicalize_name(Requirement(r).name) for r in project["dependencies"]}
    optional = set()
    for extra, reqs in project["optional-dependencies"].items():
        for req in map(Requirement, reqs if extra != "test" else ()):
            optional.add(canonicalize_name(req.name))
            for sub in map(Requirement, importlib.metadata.requires(req.name) if req.extras else ()):
                if sub.marker and any(sub.marker.evaluate({"extra": e}) for e in req.extras):
                    optional.add(canonicalize_name(sub.name))
    return sorted(m for dist in optional - core for m in _top_level_modules(dist))


def _top_level_modules(dist: str) -> set[str]:
    """The modules distribution ``dist`` installs (its name, if it is not installed)."""
    tops = importlib.metadata.packages_distributions().items()
    return {t for t, dists in tops if dist in map(canonicalize_name, dists)} or {dist.replace("-", "_")}


#: Run by ``python -P -c`` with the modules to import and the optional ones to make unimportable (JSON). A first
#: child imports all of them and names the third-party modules that loaded; the interpreter imports those (never a
#: module of ours: our code still runs fresh in each child, third-party code does not depend on it), then imports
#: each module in a child forked from that state, two at a time. Prints {module: traceback} for the failures.
_IMPORT_EACH = r"""
import importlib, json, os, sys, traceback
modules, blocked = (json.loads(a) for a in sys.argv[1:])

class Block:
    def find_spec(self, name, path=None, target=None):
        if name.partition(".")[0] in blocked:
            raise ModuleNotFoundError(f"{name} (an optional dependency) is not installed", name=name)

def start(work, name):
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.close(r)
        try:
            out = work(name)
        except BaseException:  # any failure to import is the answer
            out = {"error": traceback.format_exc()[-3000:]}
        with os.fdopen(w, "w") as f:
            json.dump(out, f)
        os._exit(0)
    os.close(w)
    return name, pid, os.fdopen(r)

def finish(job):
    name, pid, f = job
    with f:
        out = json.load(f)
    os.waitpid(pid, 0)
    return name, out

def load_all(_):
    before = set(sys.modules)
    for name in modules:
        try:
            importlib.import_module(name)
        except BaseException:  # reported by its own child
            pass
    return sorted(n for n in set(sys.modules) - before if not n.startswith(("sgim_repro", *modules)))

sys.meta_path.insert(0, Block())
for name in finish(start(load_all, None))[1]:
    try:
        importlib.import_module(name)
    except BaseException:  # what does not import here is left to the children
        pass
assert not [n for n in sys.modules if n.startswith("sgim_repro")], "third-party code imported sgim_repro"
done, running = [], []
for name in modules:
    if len(running) == 2:
        done.append(finish(running.pop(0)))
    running.append(start(lambda n: importlib.import_module(n) and {}, name))
done += map(finish, running)
print(json.dumps({name: out["error"] for name, out in done if "error" in out}))
"""


def import_each(modules: list[str], cwd: Path, path: str = "") -> dict[str, str]:
    """{module: traceback} for the ``modules`` that fail to import alone, without the optional dependencies."""
    proc = subprocess.run(
        [sys.executable, "-P", "-c", _IMPORT_EACH, json.dumps(modules), json.dumps(optional_modules())],
        cwd=cwd,
        env={**os.environ, "PYTHONPATH": path},
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.splitlines()[-1])


needs_fork = pytest.mark.skipif(not hasattr(os, "fork"), reason="forks a child per module")


@needs_fork
def test_each_module_imports_alone_without_the_optional_dependencies(tmp_path):
    """No module of ours imported first by another, and dask, gymnasium and playwright unimportable: a module
    that works only after another, or needs an optional dependency at import, fails. ``__main__`` modules run
    the program when imported: not imported here."""
    failures = import_each([m for m in _modules() if not m.endswith(".__main__")], cwd=tmp_path)
    assert not failures, "\n".join(f"import {m}:\n{e}" for m, e in failures.items())


@needs_fork
def test_importing_alone_bites(tmp_path):
    assert {"dask", "distributed", "gymnasium", "playwright"} <= set(optional_modules())
    (tmp_path / "needs_dask.py").write_text("import dask\n")
    (tmp_path / "needs_an_earlier_import.py").write_text("import sgim_repro\nsgim_repro.env.world\n")
    (tmp_path / "fine.py").write_text("import sgim_repro.env.world\n")
    failures = import_each(["needs_dask", "needs_an_earlier_import", "fine"], cwd=tmp_path, path=str(tmp_path))
    assert set(failures) == {"needs_dask", "needs_an_earlier_import"}
    assert "optional dependency" in failures["needs_dask"]
