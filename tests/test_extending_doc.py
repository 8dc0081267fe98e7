"""docs/extending.md works as written: its files are written, then its commands run in order, in a fresh folder."""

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
