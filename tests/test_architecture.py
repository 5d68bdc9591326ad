"""docs/architecture.md names every module of hstraj, and the layout rules hold."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "hstraj"
DOC = (ROOT / "docs" / "architecture.md").read_text()


def _modules() -> list[str]:
    out = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE).as_posix()
        out.append(rel[: -len("__init__.py")] if rel.endswith("/__init__.py") else rel)
    return out


def test_every_module_is_named_in_the_architecture_notes() -> None:
    missing = [m for m in _modules() if f"`{m}`" not in DOC]
    assert not missing, f"add these modules to docs/architecture.md: {missing}"


def test_the_architecture_notes_name_no_module_that_is_gone() -> None:
    named = {
        cell.strip("`*")
        for line in DOC.splitlines() if line.startswith("| ")
        for cell in [line.split("|")[1].strip()]
        if cell.strip("`*").endswith((".py", "/"))
    }
    gone = sorted(named - set(_modules()))
    assert not gone, f"docs/architecture.md names modules that do not exist: {gone}"


def test_modules_stay_under_600_lines() -> None:
    long = {m: n for m in _modules() if m.endswith(".py")
            if (n := len((PACKAGE / m).read_text().splitlines())) > 600}
    assert not long, f"modules over 600 lines: {long}"


def test_only_kinematics_imports_pinocchio() -> None:
    offenders = []
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(PACKAGE).as_posix()
        if rel.startswith("kinematics/"):
            continue
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            if any(n == "pinocchio" or n.startswith("pinocchio.") for n in names):
                offenders.append(rel)
    # the animation reads Pinocchio's geometry through meshcat's visualizer (lazily)
    assert sorted(set(offenders)) in ([], ["viz/animation.py"]), offenders
