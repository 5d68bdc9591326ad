"""Tests of the case-file parser (hstraj.io.case)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from hstraj.errors import CaseError
from hstraj.io.case import Case, bundled_case_path, case_from_dict, load_case, tomllib

from .conftest import SHARED_CASE


def _raw() -> dict:
    return tomllib.loads(bundled_case_path().read_text())


def test_bundled_case_is_a_copy_of_shared() -> None:
    # The same case; the comments of the shipped copy speak of the installed package.
    if not SHARED_CASE.exists():
        pytest.skip("../shared is not beside the project")
    assert tomllib.loads(bundled_case_path().read_text()) == tomllib.loads(
        SHARED_CASE.read_text()
    )


def test_bundled_case_comments_point_at_files_of_the_install() -> None:
    # issue 12 item 8: a user reads the installed file (site-packages/hstraj/data/...), where
    # neither the project root nor ../paper/ exists; every path a comment names must.
    import re

    path = bundled_case_path()
    comments = [line.split("#", 1)[1] for line in path.read_text().splitlines() if "#" in line]
    tokens = [m for c in comments for m in re.findall(r"(?:[\w.-]+/)+[\w.-]*", c)]
    # paths (a folder "x/" or a file "x/y.ext"), not units such as deg/s
    named = [t for t in tokens if t.endswith("/") or "." in t.rsplit("/", 1)[1]]
    assert named, "the comments name the files a user needs (the URDF)"
    for rel in named:
        assert (path.parent / rel).exists(), rel
    assert not any("project root" in c for c in comments)


def test_shipped_case_parses_to_radians() -> None:
    case = load_case(bundled_case_path())
    raw = _raw()
    assert isinstance(case, Case)
    assert case.name == "qh165-spot-weld"
    assert case.n_via == 6 and case.is_cartesian
    assert Path(case.robot.urdf).is_file()
    np.testing.assert_allclose(case.acceleration, np.radians(raw["limits"]["acceleration"]))
    np.testing.assert_allclose(case.jerk * 180 / math.pi, raw["limits"]["jerk"])
    np.testing.assert_allclose(case.via_rpy[1], np.radians([180.0, -15.0, 0.0]))
    np.testing.assert_allclose(case.via_xyz[2], [2.0, 0.0, 0.55])
    assert case.boundary is not None and case.boundary.is_rest
    np.testing.assert_allclose(case.robot.dh.alpha, np.radians([-90, 0, -90, 90, -90, 0]))
    np.testing.assert_allclose(case.robot.position_upper[1], math.radians(76.0))
    assert case.robot.joint_names == tuple(f"joint_{i}" for i in range(1, 7))


def test_rad_unit_and_joint_via_points() -> None:
    raw = _raw()
    raw["angle_unit"] = "rad"
    for tbl in ("limits",):
        for k in raw[tbl]:
            raw[tbl][k] = [math.radians(x) for x in raw[tbl][k]]
    del raw["robot"]["dh"], raw["robot"]["joint_limits"], raw["boundary"], raw["ik"]
    raw["via_points"] = [{"q": [0.1 * i] * 6} for i in range(3)]
    case = case_from_dict(raw)
    assert not case.is_cartesian and case.boundary is None
    np.testing.assert_allclose(case.via_q[2], [0.2] * 6)
    np.testing.assert_allclose(case.acceleration, np.radians([60, 60, 75, 70, 90, 80]))


def test_example_robot_data_name_is_kept() -> None:
    raw = _raw()
    raw["robot"]["urdf"] = "example-robot-data:ur5"
    assert case_from_dict(raw).robot.urdf == "example-robot-data:ur5"


def test_urdf_relative_to_the_case_file(tmp_path: Path) -> None:
    (tmp_path / "r").mkdir()
    (tmp_path / "r" / "x.urdf").write_text("<robot name='x'/>")
    text = bundled_case_path().read_text().replace('"robots/qh165.urdf"', '"r/x.urdf"')
    (tmp_path / "c.toml").write_text(text)
    assert load_case(tmp_path / "c.toml").robot.urdf == str((tmp_path / "r" / "x.urdf").resolve())


def _mutate(path: str, value: object) -> dict:
    raw = _raw()
    *parents, last = path.split(".")
    tbl = raw
    for p in parents:
        tbl = tbl[int(p)] if isinstance(tbl, list) else tbl[p]
    index = int(last) if isinstance(tbl, list) else last
    if value is _DELETE:
        del tbl[index]
    else:
        tbl[index] = value
    return raw


_DELETE = object()

BAD = [
    ("limits", _DELETE, "limits", "missing table"),
    ("limits.jerk", _DELETE, "limits.jerk", "missing"),
    ("limits.velocity", [100.0, 0.0, 1, 1, 1, 1], "limits.velocity", "> 0"),
    ("limits.acceleration", [-1.0, 1, 1, 1, 1, 1], "limits.acceleration", "> 0"),
    ("limits.jerk", [1.0, 1, 1, 1, 1, float("nan")], "limits.jerk", "finite"),
    ("limits.jerk", [1.0, 1, 1, 1, 1, float("inf")], "limits.jerk", "finite"),
    ("limits.jerk", [1.0, 1, 1], "limits.jerk", "3 entries"),
    ("limits.jerk", [1.0, 1, 1, 1, 1, "x"], "limits.jerk", "not a number"),
    ("limits.jerk", 5.0, "limits.jerk", "list of numbers"),
    ("angle_unit", "grad", "angle_unit", '"deg" or "rad"'),
    ("angle_unit", _DELETE, "angle_unit", "missing"),
    ("via_points", [{"xyz": [1.0, 0, 1], "rpy": [0.0, 0, 0]}], "via_points", "at least two"),
    ("via_points.0.xyz", [1.0, float("nan"), 1.0], "via_points[0].xyz", "finite"),
    ("via_points.0.xyz", [1.0, 1.0], "via_points[0].xyz", "3 entries"),
    ("via_points.1", {"xyz": [1.0, 0, 1]}, "via_points[1]", "either q"),
    ("robot.urdf", "nowhere/robot.urdf", "robot.urdf", "not found"),
    ("robot.urdf", "example-robot-data:", "robot.urdf", "names no robot"),
    ("robot.joint_names", ["a", "a"], "robot.joint_names", "twice"),
    ("robot.joint_limits.lower", [200.0] * 6, "robot.joint_limits", "below upper"),
    ("limits.veloctiy", [1.0] * 6, "limits", "unknown key"),
    ("ik.seed", [0.0] * 5, "ik.seed", "5 entries"),
    ("boundary.start_velocity", [0.0] * 7, "boundary.start_velocity", "7 entries"),
]


@pytest.mark.parametrize(("path", "value", "key", "words"), BAD)
def test_bad_case_names_key_and_problem(path: str, value: object, key: str, words: str) -> None:
    with pytest.raises(CaseError) as info:
        case_from_dict(_mutate(path, value), file=Path("case.toml"))
    assert info.value.key == key
    assert words in str(info.value)
    assert "case.toml" in str(info.value)


def test_malformed_toml_names_the_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n[limits")
    with pytest.raises(CaseError, match="malformed TOML") as info:
        load_case(bad)
    assert str(bad) in str(info.value)


def test_missing_file() -> None:
    with pytest.raises(CaseError, match="not found"):
        load_case("/nonexistent/case.toml")


def test_unknown_bundled_case() -> None:
    with pytest.raises(CaseError, match="qh165_spot_weld"):
        bundled_case_path("nope")
