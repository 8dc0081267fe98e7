"""README.md works as written: every command of its ``console`` blocks runs, in order, in a scratch folder.

The rule for what is a command: a line starting with ``$ `` in a block fenced as ```` ```console ````. The
opening block (fenced ```` ```sh ````: install, then ``figure 3`` or ``pytest``) is CI's own (``.ci/run``
runs its second line) and is not run here; blocks of another language (``python``) are not commands.

Each command runs through ``bash`` (so ``>``, globs and ``$PWD`` work) with the ``sgim-repro`` script beside
this Python first on ``PATH``, ``XDG_CACHE_HOME`` in the scratch folder, and budgets cut where the command
states one (:func:`small`): ``--movements`` at most 200 (and 200 for a ``run`` that gives none); a
``--seeds`` range at most four long (``0-9`` -> ``0-3``, so the README's ``--seeds 0,3`` stay covered), a
list at most two; ``--protocol paper`` or ``quick`` (and a ``figure``, ``claims`` or ``report`` of fresh
runs) at ``tiny``; every study of docs/study/ at two seeds and three variants. A run folder the README names
(``runs/sgim-acts-s0``) that a cut budget renamed (``runs/sgim-acts-s0-<hash8>``: not the default config any
more) is replaced by that one. The files the README takes from docs/extending.md (``toy_env.py``) are written
first. Each command must exit 0, or the code its comment states as ``(exits N``; a command whose budget was
cut may also exit 0 (a claim that fails on the paper protocol is not expected on ``tiny``).
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
EXE = Path(sys.executable).parent / "sgim-repro"
FRESH = ("figure", "claims", "report")  # the commands that make fresh runs unless given runs or a dataset
FAST = ("config show", "dataset list", "dataset info", "cache list")  # need no run: the unmarked test


def readme_commands(text: str | None = None) -> list[str]:
    """The README's commands (without ``$ ``), in order."""
    text = README.read_text() if text is None else text
    out = []
    for m in re.finditer(r"^```console\n(.*?)^```", text, re.S | re.M):
        out += [line[2:] for line in m.group(1).splitlines() if line.startswith("$ ")]
    return out


def split(line: str) -> tuple[str, str]:
    """(the command, its comment)."""
    for i in [m.start() for m in re.finditer(r"\s#\s", line)]:  # the first ' # ' outside quotes
        try:
            shlex.split(line[:i])
        except ValueError:
            continue
        return line[:i].rstrip(), line[i:].strip(" #")
    return line.rstrip(), ""


def subcommand(cmd: str) -> str:
    """``figure``, ``dataset build``, ... ('' for a line that does not run sgim-repro)."""
    words = [w for w in shlex.split(cmd) if "=" not in w or w.startswith("-")]
    if not words or words[0] != "sgim-repro":
        return ""
    rest = [w for w in words[1:] if not w.startswith("-")]
    groups = {"env", "config", "cache", "dataset", "sweep"}
    return " ".join(rest[:2]) if rest and rest[0] in groups else (rest[0] if rest else "")


def small(cmd: str) -> str:
    """The command with its budgets cut (see the module docstring); unchanged if it states none."""
    sub = subcommand(cmd)
    if not sub:
        return cmd
    cmd = re.sub(r"--movements (\d+)", lambda m: f"--movements {min(int(m.group(1)), 200)}", cmd)
    cmd = re.sub(
        r"--seeds (\d+)-(\d+)", lambda m: f"--seeds {m.group(1)}-{min(int(m.group(2)), int(m.group(1)) + 3)}", cmd
    )
    cmd = re.sub(r"--seeds (\d+(?:,\d+)+)", lambda m: "--seeds " + ",".join(m.group(1).split(",")[:2]), cmd)
    cmd = re.sub(r"--protocol (paper|quick)\b", "--protocol tiny", cmd)
    if sub in FRESH and not re.search(r"--(dataset|runs|protocol)\b", cmd):
        cmd = cmd.replace(f"sgim-repro {sub}", f"sgim-repro {sub} --protocol tiny", 1)
    if sub == "run" and "--movements" not in cmd:
        cmd += " --movements 200"
    return cmd


def renamed(cmd: str, where: Path) -> str:
    """``runs/<name>`` that does not exist but ``runs/<name>-<hash8>`` does (one): that one."""

    def swap(m: re.Match) -> str:
        path = m.group(0)
        if "*" in path or (where / path).exists():
            return path
        found = sorted(where.glob(f"{path}-" + "[0-9a-f]" * 8))
        return str(found[0].relative_to(where)) if len(found) == 1 else path

    return re.sub(r"\bruns/[\w.-]+", swap, cmd)


def expected_codes(cmd: str, comment: str, cut: bool) -> set[int]:
    m = re.search(r"\(exits (\d+)\b", comment)
    stated = int(m.group(1)) if m else 0
    return {stated, 0} if cut else {stated}


def scratch(tmp_path: Path) -> dict:
    """The scratch folder's files (toy_env.py, a cut study) and the environment of the commands."""
    guide = (ROOT / "docs" / "extending.md").read_text()
    for body in re.findall(r"^```python\n(.*?)^```", guide, re.S | re.M):
        name = body.splitlines()[0].removeprefix("# ").strip()
        if name == "toy_env.py":
            (tmp_path / name).write_text(body)
    import tomli_w

    (tmp_path / "docs" / "study").mkdir(parents=True)
    for f in sorted((ROOT / "docs" / "study").glob("*.toml")):  # every study, cut: tiny, 2 seeds, 3 variants
        study = tomllib.loads(f.read_text())
        study.update(protocol="tiny", seeds="0-1")
        if "variant" in study:
            study["variant"] = study["variant"][:3]
        for v in study.get("variant", []):
            if "seeds" in v:
                v["seeds"] = "0-1"
            v.get("set", {}).pop("movements", None)  # a budget variant at the tiny budget
        (tmp_path / "docs" / "study" / f.name).write_text(tomli_w.dumps(study))
    return {
        **os.environ,
        "PATH": f"{EXE.parent}{os.pathsep}{os.environ.get('PATH', '')}",
        "PYTHONPATH": "",
        "XDG_CACHE_HOME": str(tmp_path / "cache"),
        "SGIM_REPRO_REGISTRY": "",
        "COLUMNS": "120",
    }


def run_commands(tmp_path: Path, keep=lambda sub: True) -> list[str]:
    if not EXE.exists():
        pytest.skip(f"no sgim-repro script beside {sys.executable}")
    env = scratch(tmp_path)
    ran = []
    for line in readme_commands():
        cmd, comment = split(line)
        if not keep(subcommand(cmd)):
            continue
        cut = small(cmd)
        cut = renamed(cut, tmp_path)
        p = subprocess.run(["bash", "-c", cut], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=900)
        want = expected_codes(cmd, comment, cut != cmd)
        assert p.returncode in want, (
            f"$ {line}\n(ran: {cut})\nexit {p.returncode}, expected {want}\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}"
        )
        assert "Traceback" not in p.stderr, f"$ {cut}\n{p.stderr[-3000:]}"
        ran.append(cut)
    return ran


def test_the_readme_convention():
    """Commands are in console blocks only; the opening block is two lines CI reads; no placeholder syntax."""
    text = README.read_text()
    first = re.search(r"^```(\w*)\n(.*?)^```", text, re.S | re.M)
    assert first.group(1) == "sh" and len(first.group(2).splitlines()) == 2
    assert "events.jsonl" not in text
    cmds = readme_commands(text)
    assert len(cmds) >= 25
    for line in cmds:
        cmd, _ = split(line)
        assert subcommand(cmd), line
        assert not re.search(r"\[--|\bN\b|\bFILE\b|\bDIR\b|\|", cmd), f"a placeholder or a pipe in: {line}"
        shlex.split(cmd)  # well quoted
    # a block of another kind never holds `sgim-repro ...` lines meant to be typed
    for lang, body in re.findall(r"^```(\w*)\n(.*?)^```", text, re.S | re.M):
        if lang not in ("console", "sh"):
            assert not re.search(r"^\$? ?sgim-repro ", body, re.M), f"a command outside a console block:\n{body}"


def test_the_budget_cuts():
    assert small("sgim-repro run --algorithm sgim-acts --seeds 0-9") == (
        "sgim-repro run --algorithm sgim-acts --seeds 0-3 --movements 200"
    )
    assert (
        small("sgim-repro run -a x --seeds 0,3,5 --movements 20000")
        == "sgim-repro run -a x --seeds 0,3 --movements 200"
    )
    assert small("sgim-repro figure 3") == "sgim-repro figure --protocol tiny 3"
    assert small("sgim-repro claims --protocol paper") == "sgim-repro claims --protocol tiny"
    assert small("sgim-repro figure 3 --dataset quick --out f") == "sgim-repro figure 3 --dataset quick --out f"
    assert small("SGIM_REPRO_REGISTRY=$PWD/r.json sgim-repro dataset fetch x") == (
        "SGIM_REPRO_REGISTRY=$PWD/r.json sgim-repro dataset fetch x"
    )
    assert split("sgim-repro claims   # the claims (exits 1: 3 fail)") == (
        "sgim-repro claims",
        "the claims (exits 1: 3 fail)",
    )
    assert expected_codes("", "the claims (exits 1: 3 fail)", cut=False) == {1}


def test_the_readme_commands_that_need_no_run(tmp_path):
    ran = run_commands(tmp_path, keep=lambda sub: sub in FAST)
    assert {subcommand(c) for c in ran} == set(FAST)


@pytest.mark.slow
def test_every_readme_command_runs(tmp_path):
    ran = run_commands(tmp_path)
    assert len(ran) == len(readme_commands())
    assert (tmp_path / "runs" / "sgim-acts-s0").exists() or list((tmp_path / "runs").glob("sgim-acts-s0-*"))
    assert len(list((tmp_path / "runs").glob("sagg-riac-s0-*"))) == 3  # tabletop, reach, toy: three folders
