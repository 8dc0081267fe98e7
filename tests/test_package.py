"""The package as a whole: every module imports on its own, no import cycles, the dependency list exact.

Modules are found in the source folders named by ``[tool.setuptools.package-dir]`` in pyproject.toml
(``cli/`` is ``sgim_repro.cli``, and so on) and their imports read from the AST, so nothing here runs the
code it checks except the interpreter of the isolation test (and the children it forks).
"""

from __future__ import annotations

import ast
import importlib.metadata
import os
import re
import subprocess
import sys
import tomllib
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import pytest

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


def test_submodule_uses_finds_submodules_used_without_their_import():
    src = (
        "import importlib\nimport xml as x\nimport email.mime\nfrom json import decoder\n"
        "A = importlib.util.find_spec\nB = x.dom.minidom.parseString\nC = email.mime.text\nD = decoder\n"
        "E = x.__name__\ndef f(y=importlib.resources):\n    return importlib.machinery\n"
    )
    assert _submodule_uses_in(src) == {
        ("importlib", "importlib.util", 5),
        ("xml", "xml.dom", 6),
        ("xml", "xml.dom.minidom", 6),
        ("email.mime", "email.mime.text", 7),  # email.mime is imported, its text submodule is not
        ("importlib", "importlib.resources", 10),  # a default value runs at import; a function body does not
    }


def test_module_names_follow_the_package_dir_mapping():
    assert MODULES["sgim_repro.cli.app"] == ROOT / "cli" / "app.py"
    assert MODULES["sgim_repro.datasets"] == ROOT / "datasets" / "__init__.py"
    assert MODULES["sgim_repro.env.world"] == ROOT / "sgim_repro" / "env" / "world.py"


# --- imports ---------------------------------------------------------------------------------------------------


#: Run by a fresh ``python -P`` (JSON job on stdin, JSON answer on stdout). First, for each module ``X`` of
#: ``fresh``, a child forked from the bare interpreter imports it and says which of the names ``X.sub...`` listed
#: for it are then missing (as a fresh interpreter would evaluate them). Then the interpreter imports ``preload`` (the
#: third-party modules the package imports at module level: never any module of ours), and each module of
#: ``modules`` is imported by a child forked from that state: a fresh interpreter for our code (no module of ours
#: imported by another first), without importing numpy and the rest again for every module.
_FORKSERVER = r"""
import importlib, json, os, sys, traceback

job = json.load(sys.stdin)
answers = os.fdopen(os.dup(1), "w")
os.dup2(2, 1)  # what the imported code prints goes to stderr


def forked(names, work, parallel):
    out, running = {}, {}

    def reap():
        pid, status = os.wait()
        name, r = running.pop(pid)
        with os.fdopen(r) as f:
            text = f.read()
        out[name] = json.loads(text) if text else {"error": f"the child died (wait status {status})"}

    for name in names:
        while len(running) >= parallel:
            reap()
        r, w = os.pipe()
        pid = os.fork()
        if pid == 0:  # the child: never returns
            os.close(r)
            try:
                got = work(name)
            except BaseException:  # noqa: BLE001 - any failure to import is the answer
                got = {"error": traceback.format_exc()[-4000:]}
            with os.fdopen(w, "w") as f:
                f.write(json.dumps(got))
            os._exit(0)
        os.close(w)
        running[pid] = (name, r)
    while running:
        reap()
    return out


def missing(base):
    importlib.import_module(base)
    out = []
    for dotted in job["fresh"][base]:
        obj = sys.modules[dotted.partition(".")[0]]
        for part in dotted.split(".")[1:]:
            if not hasattr(obj, part):
                out.append(dotted)
                break
            obj = getattr(obj, part)
    return {"missing": out}


fresh = forked(sorted(job["fresh"]), missing, job["parallel"])
for top in job["preload"]:
    try:
        importlib.import_module(top)
    except ImportError:  # not installed: the modules that import it fail, as they would in a fresh interpreter
        pass
leaked = sorted(n for n in sys.modules if n.partition(".")[0] in job["own"])
assert not leaked, f"preloading imported modules of ours: {leaked}"
imported = forked(job["modules"], lambda name: importlib.import_module(name) and {}, job["parallel"])
json.dump({"fresh": fresh, "imported": imported}, answers)
"""


def _own_tops() -> set[str]:
    return {name.partition(".")[0] for name in MODULES}


def _third_party_modules() -> set[str]:
    """The third-party modules the package imports at module level (``from scipy.spatial import cKDTree``
    gives ``scipy.spatial``)."""
    own = _own_tops()
    modules = set()
    for name in MODULES:
        for i in imports(name):
            top = i.module.partition(".")[0]
            if i.module_level and top not in own and top not in sys.stdlib_module_names:
                dotted = i.module
                while "." in dotted and not _is_module(dotted):
                    dotted = dotted.rpartition(".")[0]
                modules.add(dotted)
    return modules


def _fresh_job() -> dict[str, list[str]]:
    job: dict[str, set[str]] = {}
    for name in MODULES:
        for base, dotted, _ in submodule_uses(name):
            job.setdefault(base, set()).add(dotted)
    return {base: sorted(v) for base, v in job.items()}


#: ``__main__`` modules run the program when imported (``python -m sgim_repro.cli``): never imported here
ENTRY_POINTS = {name for name in MODULES if name.rpartition(".")[2] == "__main__"}


def _import_alone(name: str, cwd: Path) -> str | None:
    """Why ``import name`` fails in a fresh interpreter, or None."""
    proc = subprocess.run(
        [sys.executable, "-P", "-c", f"import {name}"], cwd=cwd, capture_output=True, text=True, timeout=300
    )
    return None if proc.returncode == 0 else proc.stderr[-2000:]


@cache
def isolated_imports(cwd: Path) -> dict:
    """Run :data:`_FORKSERVER` on every module of the package: ``{"imported": {module: {} or {"error": ...}},
    "fresh": {X: {"missing": [X.sub, ...]} or {"error": ...}}}``. ``-P`` and a neutral working folder: the installed
    package is imported, never the checkout's folders. Without ``os.fork`` (Windows): one fresh interpreter per
    module, several at a time (then nothing is preloaded, and ``fresh`` is empty: nothing to miss)."""
    import json

    if not hasattr(os, "fork"):
        from concurrent.futures import ThreadPoolExecutor

        names = sorted(set(MODULES) - ENTRY_POINTS)
        with ThreadPoolExecutor(max_workers=min(8, os.cpu_count() or 1)) as pool:
            errors = pool.map(lambda n: _import_alone(n, cwd), names)
        return {
            "imported": {n: {} if e is None else {"error": e} for n, e in zip(names, errors, strict=True)},
            "fresh": {},
        }
    job = {
        "fresh": _fresh_job(),
        "preload": sorted(_third_party_modules()),
        "own": sorted(_own_tops()),
        "modules": sorted(set(MODULES) - ENTRY_POINTS),
        "parallel": max(2, os.cpu_count() or 1),
    }
    proc = subprocess.run(
        [sys.executable, "-P", "-c", _FORKSERVER],
        input=json.dumps(job),
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, f"the import checker failed:\n{proc.stderr[-3000:]}"
    return json.loads(proc.stdout)


@pytest.fixture(scope="module")
def isolated(tmp_path_factory):
    return isolated_imports(tmp_path_factory.mktemp("neutral"))


def test_each_module_imports_alone_in_a_fresh_interpreter(isolated):
    """No module of ours imported first by another: each is imported by a child forked from an interpreter that
    has imported only the third-party packages (which cannot depend on the order of our imports)."""
    assert set(isolated["imported"]) == set(MODULES) - ENTRY_POINTS
    failures = {n: r["error"] for n, r in sorted(isolated["imported"].items()) if "error" in r}
    assert not failures, f"{len(failures)} of {len(MODULES)} modules fail to import on their own:\n" + "\n".join(
        f"import {n}:\n{e}" for n, e in failures.items()
    )


def _module_level_nodes(body: list[ast.stmt]):
    """Every node run when the module is imported: function bodies are skipped (their decorators and default
    values are not), annotations too (``from __future__ import annotations``)."""
    for node in body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            for sub in [*node.decorator_list, *node.args.defaults, *node.args.kw_defaults]:
                if sub is not None:
                    yield from ast.walk(sub)
            continue
        if isinstance(node, ast.AnnAssign):
            if node.value is not None:
                yield from ast.walk(node.value)
            continue
        if _type_checking(node):
            yield from _module_level_nodes(node.orelse)
            continue
        yield node
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.stmt):
                yield from _module_level_nodes([child])
            elif isinstance(child, ast.ExceptHandler | ast.match_case):
                yield from _module_level_nodes(child.body)
            else:
                yield from ast.walk(child)


def _is_module(dotted: str) -> bool:
    import importlib.util

    if dotted in sys.modules:
        return True
    try:
        return importlib.util.find_spec(dotted) is not None
    except (ImportError, ValueError, AttributeError):
        return False


def _submodule_uses_in(source: str) -> set[tuple[str, int]]:
    """``(X, X.sub, line)`` for every use, in module-level code of ``source``, of a submodule ``X.sub`` of a
    module ``X`` it imports (``import X``, ``import X as x``, ``import X.y``: then ``X`` is ``X.y``) that it does
    not import itself at module level (``import X.sub``, ``from X.sub import y``, ``from X import sub``).
    Submodules are found on this process's path (``importlib.util.find_spec``)."""
    tree = ast.parse(source)
    alias: dict[str, str] = {}
    explicit: set[str] = set()

    def prefixes(dotted: str) -> set[str]:
        parts = dotted.split(".")
        return {".".join(parts[:k]) for k in range(1, len(parts) + 1)}

    for node in _module_level_nodes(tree.body):
        if isinstance(node, ast.Import):
            for a in node.names:
                alias[a.asname or a.name.partition(".")[0]] = a.name
                explicit |= prefixes(a.name)
        elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
            explicit |= prefixes(node.module) | {f"{node.module}.{a.name}" for a in node.names}
    found = set()
    for node in _module_level_nodes(tree.body):
        if not isinstance(node, ast.Attribute):  # a.b.c and its a.b: both looked at, found once
            continue
        chain = []
        cur: ast.expr = node
        while isinstance(cur, ast.Attribute):
            chain.append(cur.attr)
            cur = cur.value
        if not isinstance(cur, ast.Name) or cur.id not in alias:
            continue
        base = alias[cur.id]
        dotted = base.partition(".")[0] if cur.id == base.partition(".")[0] else base
        for part in reversed(chain):
            dotted = f"{dotted}.{part}"
            if not _is_module(dotted):
                break
            if dotted not in explicit:
                found.add((base, dotted, node.lineno))
    return found


@cache
def submodule_uses(name: str) -> tuple[tuple[str, str, int], ...]:
    """:func:`_submodule_uses_in` of module ``name``, sorted."""
    return tuple(sorted(_submodule_uses_in(MODULES[name].read_text())))


def unimported_submodules(name: str, fresh: dict) -> list[str]:
    """The :func:`submodule_uses` of module ``name`` that are missing after a fresh ``import X`` (``fresh``, from
    :func:`isolated_imports`; a package that loads its submodules on first use has none missing): they work only
    if something else imported them first, which the forked children cannot see for modules that are not ours."""
    return [
        f"{name}:{line} uses {dotted} without importing it (a fresh `import {base}` does not load it)"
        for base, dotted, line in submodule_uses(name)
        if dotted in fresh.get(base, {}).get("missing", ())
    ]


def test_module_level_code_imports_the_submodules_it_uses(isolated):
    """What the forked children cannot see: a module that uses ``numpy.x`` (or any package's submodule) which a
    plain ``import numpy`` does not load works only after another module imported ``numpy.x``."""
    found = [u for name in sorted(MODULES) for u in unimported_submodules(name, isolated["fresh"])]
    assert not found, "submodules used but not imported: " + "; ".join(found)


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
