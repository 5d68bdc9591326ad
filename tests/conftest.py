"""Shared fixtures of the hstraj test suite."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED_CASE = ROOT.parent / "shared" / "cases" / "qh165_spot_weld.toml"
BUNDLED_CASE = ROOT / "hstraj" / "data" / "qh165_spot_weld.toml"
QH165 = ROOT / "robots" / "qh165.urdf"


@pytest.fixture
def rng() -> np.random.Generator:
    """A fresh, seeded random generator for each test (never global seeding)."""
    return np.random.default_rng(20130816)


@pytest.fixture(scope="session")
def case_path() -> Path:
    """The QH165 case as shipped in the package (a byte copy of ../shared/cases)."""
    return BUNDLED_CASE


@pytest.fixture(scope="module")
def case(case_path: Path) -> dict:
    """The QH165 case as raw TOML data (degrees, as in the file)."""
    from hstraj.io.case import tomllib

    with open(case_path, "rb") as f:
        return tomllib.load(f)


@pytest.fixture(scope="module")
def qh165():  # -> hstraj.kinematics.robot.Robot (imported lazily: pinocchio)
    """The QH165 robot loaded from robots/qh165.urdf."""
    from hstraj.kinematics.robot import load_robot

    return load_robot(QH165)
