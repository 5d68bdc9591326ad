"""The README's commands and example stay true."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def _blocks(lang: str) -> list[str]:
    return [b.strip() for b in re.findall(rf"```{lang}\n(.*?)```", README, flags=re.S)]


def test_readme_opens_with_the_two_commands() -> None:
    head = README.split("```")[0:5]
    assert "main job" in head[0] and len(_blocks("bash")) >= 2
    setup, tests = _blocks("bash")[:2]
    assert "hstraj demo" in setup and "pip install" in setup
    assert "pytest" in tests and "pip install" in tests


def test_ci_runs_the_readme_test_command() -> None:
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert _blocks("bash")[1] in [line.strip() for line in ci]


def test_python_example_runs(tmp_path: Path) -> None:
    example = next(b for b in _blocks("python") if "export_html" in b)
    assert len(example.splitlines()) <= 20
    (tmp_path / "example.py").write_text(example)
    proc = subprocess.run([sys.executable, "example.py"], cwd=tmp_path, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "feasible" in proc.stdout
    for name in re.findall(r'"([\w.]+\.(?:html|csv))"', example):
        assert (tmp_path / name).stat().st_size > 1000


def test_user_constraint_example_runs(tmp_path: Path) -> None:
    example = next(b for b in _blocks("python") if "hstraj.Constraint" in b)
    (tmp_path / "constraint.py").write_text(example)
    proc = subprocess.run([sys.executable, "constraint.py"], cwd=tmp_path, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    first, second = proc.stdout.splitlines()[:2]
    fast, slow = (float(x) for x in re.findall(r"(\d+\.\d+) s", first))
    assert slow > fast * 1.01 and "feasible: True" in first  # the tool-speed limit binds
    assert float(re.findall(r"\[([\d.]+)\]", second)[0]) == pytest.approx(1.0, abs=1e-6)
