"""docs/extending.md works as written: its files are written, then its commands run in order, in a fresh folder;
its algorithm of sgim-repro's own (section 6: files named by a path in the source tree) is added to the package,
in a child interpreter, and its test run."""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

DOC = Path(__file__).parent.parent / "docs" / "extending.md"


def blocks(text: str) -> list[tuple[str, str]]:
    """The doc's fenced blocks, as (language, body), in order."""
    return [(m.group(1), m.group(2)) for m in re.finditer(r"^```(\w+)\n(.*?)^```", text, re.S | re.M)]


def test_the_extending_guide_runs_as_written(tmp_path):
    exe = Path(sys.executable).parent / "sgim-repro"
    if not exe.exists():
        pytest.skip(f"no sgim-repro script beside {sys.executable}")
    env = {**os.environ, "PYTHONPATH": ""}
    ran = []
    for lang, body in blocks(DOC.read_text()):
        if lang == "python":
            name = body.splitlines()[0].removeprefix("# ").strip()
            assert name.endswith(".py"), f"a python block of {DOC.name} must start with '# <file>.py'"
            if "/" in name:  # a file of sgim-repro's own source tree (section 6): the other test's
                continue
            (tmp_path / name).write_text(body)
        elif lang == "console":
            for line in body.splitlines():
                cmd = shlex.split(line.removeprefix("$ "))
                if cmd[0] == "sgim-repro":
                    cmd = [str(exe), *cmd[1:]]
                elif cmd[0] == "python":
                    cmd = [sys.executable, *cmd[1:]]
                p = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, env=env, timeout=300)
                assert p.returncode == 0, f"{line}\n{p.stdout}\n{p.stderr}"
                ran.append((line, p.stdout))
    assert len(ran) >= 8
    outputs = dict(ran)
    assert "toy_env:make" in outputs["$ sgim-repro inspect runs/sagg-riac-s0-6db13f69"]
    assert "identical" in outputs["$ sgim-repro verify runs/sagg-riac-s0-6db13f69 --env toy_env:make"]
    assert (tmp_path / "figures" / "fig3.csv").is_file()
    assert (tmp_path / "runs-strategy").is_dir() and (tmp_path / "runs-teachers" / "sgim-acts-s0-0691d88f").is_dir()
    refused = subprocess.run(
        [str(exe), "run", "-a", "sgim-acts", "--env", "toy_env:make", "--movements", "30", "--out", "refused"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env=env,
    )
    assert refused.returncode == 2 and "needs teachers" in refused.stderr and not (tmp_path / "refused").exists()


#: Run in a child: the package's ``sgim_repro.learner.algorithms`` with the doc's folder appended to its path (as if
#: the doc's module were in the source tree), then the doc's test; prints the config hashes of the paper's nine.
MOUNT = """
import importlib.util, json, sys
spec = importlib.util.find_spec("sgim_repro.learner.algorithms")
spec.submodule_search_locations.append(sys.argv[1])
module = importlib.util.module_from_spec(spec)
sys.modules[spec.name] = module
spec.loader.exec_module(module)
sys.path.insert(0, sys.argv[2])
test = importlib.import_module(sys.argv[3])
for name, f in vars(test).items():
    if name.startswith("test_"):
        f()
from sgim_repro.config import config_hash
from sgim_repro.experiment import ALGORITHMS, RunConfig, is_algorithm
assert is_algorithm(sys.argv[4])
print(json.dumps({a: config_hash(RunConfig(algorithm=a)) for a in [*ALGORITHMS, "sgim-d"]}))
"""


def test_the_guides_algorithm_is_one_file_and_its_test(tmp_path):
    import json

    from sgim_repro.config import config_hash
    from sgim_repro.experiment import ALGORITHMS, RunConfig

    files = {}
    for lang, body in blocks(DOC.read_text()):
        name = body.splitlines()[0].removeprefix("# ").strip() if lang == "python" else ""
        if "/" in name:
            files[name] = body
            (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
            (tmp_path / name).write_text(body)
    (module,) = [n for n in files if n.startswith("sgim_repro/learner/algorithms/")]
    (test,) = [n for n in files if n.startswith("tests/")]
    algorithm = re.search(r'AlgorithmSpec\(\n\s+"([^"]+)"', files[module]).group(1)
    args = [
        str(tmp_path / "sgim_repro" / "learner" / "algorithms"),
        str(tmp_path / "tests"),
        Path(test).stem,
        algorithm,
    ]
    p = subprocess.run(
        [sys.executable, "-c", MOUNT, *args], capture_output=True, text=True, env={**os.environ, "PYTHONPATH": ""}
    )
    assert p.returncode == 0, p.stderr
    # adding the algorithm changed no other algorithm's config hash
    assert json.loads(p.stdout) == {a: config_hash(RunConfig(algorithm=a)) for a in [*ALGORITHMS, "sgim-d"]}
