"""The package as a whole: every module imports on its own, no import cycles, the dependency list exact.

Modules are found in the source folders named by ``[tool.setuptools.package-dir]`` in pyproject.toml
(``cli/`` is ``sgim_repro.cli``, and so on) and their imports read from the AST, so nothing here runs the
code it checks except the fresh interpreters of the isolation test.
"""

from __future__ import annotations

import ast
import importlib.metadata
import os
import re
import subprocess
import sys
import tomllib
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())


def _modules() -> dict[str, Path]:
    """Every module of the package: dotted name -> source file."""
    out = {}
    for package, folder in PYPROJECT["tool"]["setuptools"]["package-dir"].items():
        for f in sorted((ROOT / folder).rglob("*.py")):
            parts = f.relative_to(ROOT / folder).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join((package, *parts))] = f
    return out


MODULES = _modules()


@dataclass(frozen=True)
class Imported:
    """One name an import statement brings in."""

    module: str  # absolute dotted name (``from . import x`` in package ``p`` gives ``p.x``)
    module_level: bool  # run when the module is imported (not inside a function)
    line: int


def _type_checking(node: ast.stmt) -> bool:
    test = getattr(node, "test", None)
    return isinstance(node, ast.If) and (
        (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING")
        or (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")
    )


def _import_nodes(body: list[ast.stmt], module_level: bool):
    """(import statement, runs at import time) for every import, skipping ``if TYPE_CHECKING:`` bodies."""
    for node in body:
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node, module_level
        elif isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            yield from _import_nodes(node.body, False)
        elif _type_checking(node):
            yield from _import_nodes(node.orelse, module_level)
        else:  # class bodies, if/try/with/for blocks: run when their enclosing code runs
            for child in ast.iter_child_nodes(node):
                if isinstance(child, ast.stmt):
                    yield from _import_nodes([child], module_level)
                elif isinstance(child, ast.ExceptHandler | ast.match_case):
                    yield from _import_nodes(child.body, module_level)


@cache
def imports(name: str) -> list[Imported]:
    """The absolute names module ``name`` imports: ``import a.b`` gives ``a.b``, ``from a import b`` gives
    ``a.b`` (a submodule or an attribute of ``a``)."""
    path = MODULES[name]
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = []
    for node, module_level in _import_nodes(ast.parse(path.read_text(), str(path)).body, True):
        if isinstance(node, ast.Import):
            out += [Imported(a.name, module_level, node.lineno) for a in node.names]
            continue
        base = node.module or ""
        if node.level:
            anchor = package.split(".")
            anchor = anchor[: len(anchor) - (node.level - 1)]
            base = ".".join([*anchor, *([node.module] if node.module else [])])
        if base == "__future__":
            continue
        out += [Imported(f"{base}.{a.name}", module_level, node.lineno) for a in node.names]
    return out + _import_module_calls(path)


def _import_module_calls(path: Path) -> list[Imported]:
    """``importlib.import_module("name")`` with a literal absolute name (the gymnasium adapter's lazy import),
    counted as inside a function."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if (
            isinstance(node, ast.Call)
            and getattr(node.func, "attr", getattr(node.func, "id", None)) == "import_module"
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
            and not node.args[0].value.startswith(".")
        ):
            out.append(Imported(node.args[0].value, False, node.lineno))
    return out


def _own_module(dotted: str) -> str | None:
    """The module of this package that importing ``dotted`` runs (its longest prefix that is one)."""
    while dotted and dotted not in MODULES:
        dotted = dotted.rpartition(".")[0]
    return dotted or None


def import_graph(*, module_level_only: bool) -> dict[str, set[str]]:
    """module -> the package's modules it imports (itself excluded)."""
    graph = {}
    for name in MODULES:
        targets = {_own_module(i.module) for i in imports(name) if i.module_level or not module_level_only}
        graph[name] = {t for t in targets if t is not None and t != name}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[frozenset[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            v, children = work[-1]
            w = next(children, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                component = set()
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    component.add(w)
                    if w == v:
                        break
                if len(component) > 1:
                    found.append(frozenset(component))
    return found


def _describe(component: frozenset[str], graph: dict[str, set[str]]) -> str:
    edges = [f"{a} -> {b}" for a in sorted(component) for b in sorted(graph[a] & component)]
    return "{" + ", ".join(sorted(component)) + "} via " + "; ".join(edges)


# --- the checks of the checker, on hand-made inputs ------------------------------------------------------------


def test_cycles_finds_each_strongly_connected_component_once():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a", "d"}, "d": set(), "e": {"f"}, "f": {"e"}, "g": {"g"}}
    assert sorted(map(sorted, cycles(graph))) == [["a", "b", "c"], ["e", "f"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_imports_resolves_relative_imports_and_skips_type_checking_blocks():
    got = {(i.module, i.module_level) for i in imports("sgim_repro.env.tabletop_teachers")}
    assert ("sgim_repro.env.oracle.reach", True) in got  # from .oracle import reach
    assert ("sgim_repro.seeding.generator", True) in got  # from ..seeding import generator
    assert not any(m.startswith("sgim_repro.env.world") for m, _ in got)  # only under TYPE_CHECKING
    pkg = {i.module for i in imports("sgim_repro.datasets")}
    assert "sgim_repro.datasets.format.load" in pkg  # in an __init__, "." is the package itself
    assert _own_module("sgim_repro.datasets.format.load") == "sgim_repro.datasets.format"


def test_module_names_follow_the_package_dir_mapping():
    assert MODULES["sgim_repro.cli.app"] == ROOT / "cli" / "app.py"
    assert MODULES["sgim_repro.datasets"] == ROOT / "datasets" / "__init__.py"
    assert MODULES["sgim_repro.env.world"] == ROOT / "sgim_repro" / "env" / "world.py"


# --- imports ---------------------------------------------------------------------------------------------------


def _import_alone(name: str, cwd: Path) -> str | None:
    """Why ``import name`` fails in a fresh interpreter, or None. ``-P`` and a neutral working folder: the
    installed package is imported, never the checkout's folders."""
    proc = subprocess.run(
        [sys.executable, "-P", "-c", f"import {name}"], cwd=cwd, capture_output=True, text=True, timeout=300
    )
    return None if proc.returncode == 0 else f"import {name} fails on its own:\n{proc.stderr[-2000:]}"


def test_each_module_imports_alone_in_a_fresh_interpreter(tmp_path):
    # one interpreter per module (so no module is imported first by another); several at a time
    with ThreadPoolExecutor(max_workers=min(8, os.cpu_count() or 1)) as pool:
        failures = [f for f in pool.map(lambda n: _import_alone(n, tmp_path), sorted(MODULES)) if f]
    assert not failures, f"{len(failures)} of {len(MODULES)} modules:\n" + "\n".join(failures)


def test_no_import_cycle_among_module_level_imports():
    graph = import_graph(module_level_only=True)
    found = cycles(graph)
    assert not found, "import cycles (module level): " + " | ".join(_describe(c, graph) for c in found)


def test_no_import_cycle_even_through_imports_inside_functions():
    """A lazy import (inside a function) still ties two modules together; only ``TYPE_CHECKING`` ones don't."""
    graph = import_graph(module_level_only=False)
    found = cycles(graph)
    assert not found, "import cycles: " + " | ".join(_describe(c, graph) for c in found)


# --- dependencies ----------------------------------------------------------------------------------------------

#: Declared yet never imported, and why.
NOT_IMPORTED = {"tqdm": "pooch's download progress bar (dataset fetch) needs it"}
#: Distributions the import names map to, where the installed metadata cannot say (not installed here).
DISTRIBUTION_OF = {"rerun": "rerun-sdk", "tomli_w": "tomli-w", "yaml": "pyyaml", "dateutil": "python-dateutil"}
#: Extras that exist for the test suite, not for any module of the package.
TOOL_EXTRAS = {"test"}


def _canonical(dist: str) -> str:
    return re.sub(r"[-_.]+", "-", dist).lower()


def _requirement_name(req: str) -> str:
    m = re.match(r"\s*([A-Za-z0-9][A-Za-z0-9._-]*)", req)
    assert m, f"unreadable requirement {req!r} in pyproject.toml"
    return _canonical(m.group(1))


def _declared() -> tuple[set[str], dict[str, set[str]]]:
    project = PYPROJECT["project"]
    extras = {k: {_requirement_name(r) for r in v} for k, v in project.get("optional-dependencies", {}).items()}
    return {_requirement_name(r) for r in project["dependencies"]}, extras


@cache
def _installed_distributions() -> dict[str, list[str]]:
    return importlib.metadata.packages_distributions()


def _distribution(top: str) -> str:
    dists = _installed_distributions().get(top)
    if dists and len(set(dists)) == 1:
        return _canonical(dists[0])
    return _canonical(DISTRIBUTION_OF.get(top, top))


def third_party_imports() -> dict[str, list[tuple[str, int, bool]]]:
    """distribution -> (module, line, module level) of every import of it in the package."""
    own = {name.partition(".")[0] for name in MODULES}
    out: dict[str, list[tuple[str, int, bool]]] = {}
    for name in MODULES:
        for i in imports(name):
            top = i.module.partition(".")[0]
            if top in sys.stdlib_module_names or top in own:
                continue
            out.setdefault(_distribution(top), []).append((name, i.line, i.module_level))
    return out


def test_the_import_name_mapping_knows_the_renamed_distributions():
    assert _distribution("rerun") == "rerun-sdk"
    assert _distribution("tomli_w") == "tomli-w"
    assert _distribution("numpy") == "numpy"
    assert _requirement_name("rerun-sdk~=0.41.0") == "rerun-sdk"
    assert _requirement_name("dask[distributed]>=2024.8") == "dask"
    assert _requirement_name("Tomli_W ~= 1.0") == "tomli-w"


def test_every_third_party_import_is_declared():
    core, extras = _declared()
    anywhere = core.union(*extras.values())
    missing = {d: uses for d, uses in third_party_imports().items() if d not in anywhere}
    assert not missing, "imported but not declared in pyproject.toml: " + "; ".join(
        f"{d} (by {m}:{line})" for d, uses in sorted(missing.items()) for m, line, _ in uses[:1]
    )


def test_module_level_imports_need_only_the_core_dependencies():
    """An optional dependency is imported inside the function that needs it, so the rest works without it."""
    core, _ = _declared()
    eager = [(d, m, line) for d, uses in third_party_imports().items() if d not in core for m, line, top in uses if top]
    assert not eager, "optional dependencies imported at module level: " + "; ".join(
        f"{d} by {m}:{line}" for d, m, line in eager
    )


def test_every_declared_dependency_is_used():
    core, extras = _declared()
    used = set(third_party_imports()) | set(NOT_IMPORTED)
    unused = sorted(core - used)
    assert not unused, f"declared in pyproject.toml's dependencies but never imported: {', '.join(unused)}"
    for extra, dists in sorted(extras.items()):
        if extra not in TOOL_EXTRAS:
            unused = sorted(dists - used)
            assert not unused, f"extra {extra!r} declares {', '.join(unused)}, which nothing imports"
