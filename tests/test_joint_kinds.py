"""Robots beyond the revolute arm (issue 13, classes 1-4 and the continuous-joint IK).

Every robot here is a small chain written as URDF text by `tests.urdf_text`:

1. robots without visual geometry (none at all, collision only, some links only): the
   animation still draws what there is;
2. prismatic joints in a case with ``angle_unit = "deg"``: the unit applies to angles only,
   a mixed revolute/prismatic/continuous robot plans the same in both units;
3. mimic joints: never planned free; they follow their master (multiplier, offset) in the
   kinematics and the animation, and naming one in ``joint_names`` is refused;
4. a joint held exactly at its position limit (either end, any joint kind, either unit):
   feasible, and a plan that does leave the range says "position" in its message;
5. continuous joints: the IK picks the equivalent angle nearest to the previous via point.

Each class is a table run through the Python API and the command line.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import hstraj
import hstraj.errors
from hstraj.cli import main
from hstraj.errors import RobotError

from .test_animation import _commands
from .urdf_text import LINK, J, chain_urdf, joint_case, write_robot

FAST = ["--max-evals", "60", "--quiet"]
MIXED = [
    J("shoulder", "revolute", -2.5, 2.5, 2.0),
    J("slide", "prismatic", 0.0, 0.5, 0.4),
    J("wrist", "continuous", velocity=3.0),
]


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    out = capsys.readouterr()
    return code, out.out, out.err


# -- 1. robots without visual geometry -----------------------------------------------------

NO_VISUAL = [
    ("no geometry at all", {"visual": False, "collision": False}),
    ("collision geometry only", {"visual": False, "collision": True}),
    ("visuals on every link", {"visual": True, "collision": False}),
]


@pytest.mark.parametrize(("label", "geometry"), NO_VISUAL, ids=[r[0] for r in NO_VISUAL])
def test_animation_of_a_robot_without_visuals_api(
    label: str, geometry: dict[str, bool], tmp_path: Path
) -> None:
    urdf = write_robot(tmp_path, MIXED, **geometry)
    robot = hstraj.load_robot(urdf)
    result = hstraj.plan_joints(
        [[0.0, 0.1, 0.0], [1.0, 0.3, 2.0]], hstraj.Limits(np.ones(3), np.ones(3), np.ones(3)),
        joint_names=robot.joint_names, max_evals=60,
    )
    page = hstraj.export_html(robot, result.trajectory, tmp_path / "a.html").read_text()
    paths = {c["path"] for c in _commands(page) if c["type"] == "set_object"}
    assert "/meshcat/hstraj/tool_path" in paths
    drawn = {p for p in paths if p.startswith("/meshcat/robot/") or "/joints/" in p}
    if geometry["visual"] or geometry["collision"]:
        assert len(drawn) == 4  # base and three links: visuals, else collision geometry
    else:
        assert len(drawn) == 3  # one marker per joint
    if not geometry["visual"]:
        assert "no visual geometry" in page  # the page says what it draws instead
    (anim,) = [c for c in _commands(page) if c["type"] == "set_animation"]
    animated = {a["path"] for a in anim["animations"]}
    assert drawn <= animated


@pytest.mark.parametrize(("label", "geometry"), NO_VISUAL, ids=[r[0] for r in NO_VISUAL])
def test_animation_of_a_robot_without_visuals_cli(
    label: str, geometry: dict[str, bool], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    urdf = write_robot(tmp_path, MIXED, **geometry)
    case = tmp_path / "case.toml"
    case.write_text(joint_case(urdf, [[0.0, 0.1, 0.0], [1.0, 0.3, 2.0]]), encoding="utf-8")
    out = tmp_path / "out"
    code, _, err = _run(["plan", str(case), "--out", str(out), "--no-plots", *FAST], capsys)
    assert code == 0, err
    assert (out / "animation.html").stat().st_size > 1000


# -- 2. prismatic joints in a degree case --------------------------------------------------

# (unit, via points in that unit: revolute [deg|rad], prismatic [m], continuous [deg|rad])
UNITS = [
    ("rad", [[0.0, 0.10, 0.0], [1.0, 0.45, 2.0], [0.5, 0.20, -1.0]]),
    ("deg", [[0.0, 0.10, 0.0], [math.degrees(1.0), 0.45, math.degrees(2.0)],
             [math.degrees(0.5), 0.20, math.degrees(-1.0)]]),
]


def _mixed_case(tmp: Path, unit: str, q: list[list[float]]) -> Path:
    urdf = write_robot(tmp, MIXED)
    ang = 1.0 if unit == "rad" else 180.0 / math.pi
    text = joint_case(
        urdf, q, unit=unit,
        acceleration=[2.0 * ang, 0.8, 3.0 * ang],
        jerk=[6.0 * ang, 2.0, 9.0 * ang],
    )
    path = tmp / f"case_{unit}.toml"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize(("unit", "q"), UNITS, ids=[u[0] for u in UNITS])
def test_prismatic_values_are_metres_in_either_unit_api(
    unit: str, q: list[list[float]], tmp_path: Path
) -> None:
    result = hstraj.plan(_mixed_case(tmp_path, unit, q), max_evals=200, method="tsqp")
    assert result.feasible, result.message
    np.testing.assert_allclose(result.joint_via_points[:, 1], [0.10, 0.45, 0.20], rtol=1e-12)
    np.testing.assert_allclose(result.joint_via_points[:, 0], [0.0, 1.0, 0.5], atol=1e-12)
    np.testing.assert_allclose(result.limits.acceleration, [2.0, 0.8, 3.0], rtol=1e-12)
    np.testing.assert_allclose(result.limits.jerk, [6.0, 2.0, 9.0], rtol=1e-12)
    np.testing.assert_allclose(result.limits.velocity, [2.0, 0.4, 3.0], rtol=1e-12)  # URDF
    assert result.limits.position_upper[1] == 0.5


def test_both_units_give_the_same_plan(tmp_path: Path) -> None:
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    rad = hstraj.plan(_mixed_case(tmp_path / "a", *UNITS[0]), max_evals=200)
    deg = hstraj.plan(_mixed_case(tmp_path / "b", *UNITS[1]), max_evals=200)
    np.testing.assert_allclose(deg.intervals, rad.intervals, rtol=1e-9)


@pytest.mark.parametrize(("unit", "q"), UNITS, ids=[u[0] for u in UNITS])
def test_prismatic_values_are_metres_in_either_unit_cli(
    unit: str, q: list[list[float]], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    code, _, err = _run(["plan", str(_mixed_case(tmp_path, unit, q)), "--out", str(out),
                         "--no-html", "--no-plots", *FAST], capsys)
    assert code == 0, err
    doc = json.loads((out / "result.json").read_text())
    np.testing.assert_allclose(np.array(doc["joint_via_points"])[:, 1], [0.10, 0.45, 0.20])
    assert doc["limits"]["position_upper"][1] == 0.5


def test_the_ik_command_prints_metres_for_a_prismatic_joint(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out, err = _run(["ik", str(_mixed_case(tmp_path, *UNITS[1]))], capsys)
    assert code == 0, err
    assert "0.450000 m" in out
    assert "25.783" not in out  # 0.45 m shown as degrees (0.45 rad = 25.78 deg) is wrong


def test_every_per_joint_entry_of_a_prismatic_joint_stays_in_metres() -> None:
    from hstraj.io.case import case_from_dict

    data = {
        "angle_unit": "deg",
        "robot": {"urdf": "example-robot-data:ur5",
                  "joint_limits": {"lower": [-90.0, 0.0], "upper": [90.0, 0.5],
                                   "max_velocity": [90.0, 0.3]}},
        "limits": {"velocity": [45.0, 0.2], "acceleration": [90.0, 0.8], "jerk": [180.0, 2.0]},
        "boundary": {"start_velocity": [9.0, 0.01], "end_acceleration": [18.0, 0.02]},
        "ik": {"seed": [30.0, 0.25]},
        "via_points": [{"q": [0.0, 0.1]}, {"q": [45.0, 0.4]}],
    }
    case = case_from_dict(data).with_linear_joints([False, True])
    rad = math.pi / 180
    np.testing.assert_array_equal(case.via_q, [[0.0, 0.1], [45.0 * rad, 0.4]])
    np.testing.assert_array_equal(case.velocity, [45.0 * rad, 0.2])
    np.testing.assert_array_equal(case.acceleration, [90.0 * rad, 0.8])
    np.testing.assert_array_equal(case.jerk, [180.0 * rad, 2.0])
    np.testing.assert_array_equal(case.robot.position_upper, [90.0 * rad, 0.5])
    np.testing.assert_array_equal(case.robot.max_velocity, [90.0 * rad, 0.3])
    np.testing.assert_array_equal(case.ik_seed, [30.0 * rad, 0.25])
    assert case.boundary is not None
    np.testing.assert_array_equal(case.boundary.start_velocity, [9.0 * rad, 0.01])
    np.testing.assert_array_equal(case.boundary.end_acceleration, [18.0 * rad, 0.02])
    np.testing.assert_array_equal(case.boundary.end_velocity, [0.0, 0.0])
    assert case.with_linear_joints([False, True]) is case  # idempotent


def test_a_prismatic_via_point_outside_its_range_is_said_in_metres(tmp_path: Path) -> None:
    case = _mixed_case(tmp_path, "deg", [[0.0, 0.1, 0.0], [10.0, 0.7, 20.0]])
    with pytest.raises(hstraj.errors.CaseError, match=r"'slide' at 0.7 m, outside its range "
                       r"\[0 m, 0.5 m\]"):
        hstraj.plan(case, max_evals=40)


# -- 3. mimic joints -----------------------------------------------------------------------

MIMIC = [
    J("j0", "revolute", -2.0, 2.0),
    J("j1", "prismatic", 0.0, 0.4, 0.5),
    J("j2", "revolute", -3.0, 3.0, 3.0, mimic=("j0", 1.5, 0.1)),
    J("j3", "revolute", -2.0, 2.0),
]


def test_a_mimic_joint_is_not_planned_by_default(tmp_path: Path) -> None:
    robot = hstraj.load_robot(write_robot(tmp_path, MIMIC))
    assert robot.joint_names == ("j0", "j1", "j3")
    assert robot.joint_kinds == ("revolute", "prismatic", "revolute")
    # j2 = 1.5 j0 + 0.1 must stay in [-3, 3] at |v| <= 3: j0's own range [-2, 2] and
    # velocity 2 narrow to [-31/15, 29/15] and 2
    assert robot.upper[0] == pytest.approx(2.9 / 1.5) and robot.lower[0] == -2.0
    assert robot.velocity_limit[0] == 2.0


def test_a_mimic_of_a_mimic_follows_the_first_master(tmp_path: Path) -> None:
    joints = [J("m0"), J("m1", mimic=("m0", 2.0, 0.5)), J("m2", mimic=("m1", -1.0, 0.25))]
    robot = hstraj.load_robot(write_robot(tmp_path, joints), tip_frame="tool")
    assert robot.joint_names == ("m0",)
    assert robot.mimic_joints["m2"].master == "m0"
    q = 0.3
    values = {"m0": q, "m1": 2.0 * q + 0.5, "m2": -(2.0 * q + 0.5) + 0.25}
    np.testing.assert_allclose(robot.tip_pose([q])[:3, 3], _chain_tip(joints, values),
                               atol=1e-12)


@pytest.mark.parametrize(
    ("mimic", "words"),
    [('<mimic joint="nope"/>', "not a joint"), ('<mimic multiplier="2"/>', "without joint="),
     ('<mimic joint="j0" multiplier="fast"/>', "not a number")],
)
def test_a_broken_mimic_is_refused(mimic: str, words: str, tmp_path: Path) -> None:
    text = chain_urdf([J("j0"), J("j1")]).replace("</joint>", mimic + "</joint>", 2)
    text = text.replace(mimic + "</joint>", "</joint>", 1)  # on j1 only
    path = tmp_path / "r.urdf"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(RobotError, match=words):
        hstraj.load_robot(path)


@pytest.mark.parametrize("names", [["j0", "j1", "j2", "j3"], ["j2"], ["j2", "j0"]])
def test_naming_a_mimic_joint_is_refused_api(names: list[str], tmp_path: Path) -> None:
    with pytest.raises(RobotError, match=r"joint 'j2' mimics 'j0'.*remove it from joint_names"):
        hstraj.load_robot(write_robot(tmp_path, MIMIC), joint_names=names)


def test_naming_a_mimic_joint_is_refused_cli(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    urdf = write_robot(tmp_path, MIMIC)
    case = tmp_path / "case.toml"
    case.write_text(joint_case(urdf, [[0.0] * 4, [0.5, 0.1, 0.2, 0.3]],
                               joint_names=["j0", "j1", "j2", "j3"]), encoding="utf-8")
    code, _, err = _run(["plan", str(case), "--out", str(tmp_path / "o"), *FAST], capsys)
    assert code == 2
    assert "mimics 'j0'" in err and len(err.strip().splitlines()) == 1


def _rot(axis_index: int, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    if axis_index == 2:  # z
        return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    return np.array([[c, 0, s], [0, 1.0, 0], [-s, 0, c]])  # y


def _chain_tip(joints: list[J], values: dict[str, float]) -> np.ndarray:
    """Tip position of a `chain_urdf` robot by the plain product of transforms."""
    rot, pos = np.eye(3), np.zeros(3)
    for k, j in enumerate(joints):
        pos = pos + rot @ np.array([0.0, 0.0, LINK])
        value = values[j.name]
        ax = 2 if k % 2 == 0 else 1
        if j.kind == "prismatic":
            pos = pos + rot @ np.eye(3)[ax] * value
        else:
            rot = rot @ _rot(ax, value)
    return pos + rot @ np.array([0.1, 0.0, LINK])


@pytest.mark.parametrize("q", [[0.0, 0.0, 0.0], [0.7, 0.2, -0.4], [-1.9, 0.39, 1.3]])
def test_a_mimic_joint_follows_its_master(q: list[float], tmp_path: Path) -> None:
    robot = hstraj.load_robot(write_robot(tmp_path, MIMIC))
    values = {"j0": q[0], "j1": q[1], "j3": q[2], "j2": 1.5 * q[0] + 0.1}
    np.testing.assert_allclose(robot.tip_pose(q)[:3, 3], _chain_tip(MIMIC, values), atol=1e-12)
    # the Jacobian of the planned joints includes the mimic's share (finite differences)
    _, jac = robot.tip_pose_and_jacobian(q)
    h = 1e-6
    for k in range(3):
        dq = np.zeros(3)
        dq[k] = h
        fd = (robot.tip_pose(np.add(q, dq))[:3, 3] - robot.tip_pose(np.subtract(q, dq))[:3, 3])
        rot = robot.tip_pose(q)[:3, :3]
        np.testing.assert_allclose(rot @ jac[:3, k], fd / (2 * h), atol=1e-7)


def test_a_mimic_robot_plans_through_the_cli(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    urdf = write_robot(tmp_path, MIMIC)
    case = tmp_path / "case.toml"
    case.write_text(joint_case(urdf, [[0.0] * 3, [0.5, 0.1, 0.3]]), encoding="utf-8")
    out = tmp_path / "out"
    code, _, err = _run(["plan", str(case), "--out", str(out), "--no-plots", *FAST], capsys)
    assert code == 0, err
    assert json.loads((out / "result.json").read_text())["joint_names"] == ["j0", "j1", "j3"]


# -- 4. a joint held at its position limit -------------------------------------------------

def _held(value: float, column: int, n_via: int = 7, unit: str = "rad") -> list[list[float]]:
    """Via points that move joints a and c (or b) while one column stays at ``value``."""
    ang = 180.0 / math.pi if unit == "deg" else 1.0
    rows = []
    for i in range(n_via):
        row = [0.9 * math.sin(1.3 * i) * ang, 0.8 * math.cos(0.7 * i) * ang, 0.1 + 0.02 * i]
        row[column] = value
        rows.append(row)
    return rows


AT_LIMIT = [
    # (label, unit, via points with one joint parked at a limit of LIMIT_ROBOT)
    ("revolute at upper, rad", "rad", _held(1.5, 1)),
    ("revolute at lower, rad", "rad", _held(-1.5, 1)),
    ("revolute at upper, deg", "deg", _held(math.degrees(1.5), 1, unit="deg")),
    ("revolute at lower, deg", "deg", _held(-85.94366926962348, 1, n_via=5, unit="deg")),
    ("2.9670597283903604 rad as 170 deg", "deg", _held(170.0, 0, n_via=9, unit="deg")),
    ("prismatic at lower, deg", "deg", _held(0.0, 2, unit="deg")),
    ("prismatic at upper, rad", "rad", _held(0.35, 2, n_via=11)),
    ("two via points at upper", "rad", _held(1.5, 1, n_via=2)),
]
LIMIT_ROBOT = [
    J("a", "revolute", -2.9670597283903604, 2.9670597283903604),
    J("b", "revolute", -1.5, 1.5),
    J("c", "prismatic", 0.0, 0.35, 0.5),
]


def _limit_case(tmp: Path, unit: str, q: list[list[float]]) -> Path:
    urdf = write_robot(tmp, LIMIT_ROBOT)
    path = tmp / "case.toml"
    path.write_text(joint_case(urdf, q, unit=unit), encoding="utf-8")
    return path


@pytest.mark.parametrize(("label", "unit", "q"), AT_LIMIT, ids=[r[0] for r in AT_LIMIT])
@pytest.mark.parametrize("spline", ["cubic", "quintic"])
def test_a_joint_held_at_its_limit_is_feasible_api(
    label: str, unit: str, q: list[list[float]], spline: str, tmp_path: Path
) -> None:
    result = hstraj.plan(_limit_case(tmp_path, unit, q), spline=spline, max_evals=100)
    assert result.feasible, result.message


@pytest.mark.parametrize(("label", "unit", "q"), AT_LIMIT, ids=[r[0] for r in AT_LIMIT])
def test_a_joint_held_at_its_limit_is_feasible_cli(
    label: str, unit: str, q: list[list[float]], tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    code, _, err = _run(["plan", str(_limit_case(tmp_path, unit, q)), "--out",
                         str(tmp_path / "out"), "--no-html", "--no-plots", *FAST], capsys)
    assert code == 0, err


@settings(max_examples=60, deadline=None, derandomize=True)
@given(value=st.floats(-3.0, 3.0), n_via=st.integers(2, 12),
       spline=st.sampled_from(["cubic", "quintic"]), at_upper=st.booleans())
def test_a_constant_joint_at_either_limit_plan_joints(
    value: float, n_via: int, spline: str, at_upper: bool
) -> None:
    moving = np.sin(np.arange(n_via) * 1.7)
    q = np.column_stack([moving, np.full(n_via, value)])
    lo = np.array([-3.0, value - (1.0 if at_upper else 0.0)])
    hi = np.array([3.0, value + (0.0 if at_upper else 1.0)])
    limits = hstraj.Limits(np.ones(2), np.ones(2), np.ones(2), lo, hi)
    result = hstraj.plan_joints(q, limits, spline=spline, max_evals=60)
    assert result.feasible, result.message


# A URDF that writes its limits with 15 significant digits (2.96705972839036 for 170 deg,
# 2.35619449019234 for 135 deg) puts them 1 ulp below the case's degrees converted to radians.
ULP_ROBOT = [
    J("a", "revolute", -2.96705972839036, 2.96705972839036),
    J("b", "revolute", -2.35619449019234, 2.35619449019234),
]
ULP_ROWS = [
    ("a at +170 deg", [[170.0, 0.0], [170.0, 30.0], [170.0, -20.0]]),
    ("a at -170 deg", [[-170.0, 0.0], [-170.0, 30.0]]),
    ("b at +135 deg", [[0.0, 135.0], [40.0, 135.0], [-20.0, 135.0]]),
    ("both at their limits, nothing moves", [[170.0, -135.0], [170.0, -135.0]]),
]


@pytest.mark.parametrize(("label", "q"), ULP_ROWS, ids=[r[0] for r in ULP_ROWS])
@pytest.mark.parametrize("spline", ["cubic", "quintic"])
def test_a_limit_one_ulp_from_the_degree_value_api(
    label: str, q: list[list[float]], spline: str, tmp_path: Path
) -> None:
    urdf = write_robot(tmp_path, ULP_ROBOT)
    case = tmp_path / "case.toml"
    case.write_text(joint_case(urdf, q, unit="deg", acceleration=[100.0, 100.0],
                               jerk=[300.0, 300.0]), encoding="utf-8")
    result = hstraj.plan(case, spline=spline, max_evals=200)
    assert result.feasible, result.message


@pytest.mark.parametrize(("label", "q"), ULP_ROWS, ids=[r[0] for r in ULP_ROWS])
def test_a_limit_one_ulp_from_the_degree_value_cli(
    label: str, q: list[list[float]], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    urdf = write_robot(tmp_path, ULP_ROBOT)
    case = tmp_path / "case.toml"
    case.write_text(joint_case(urdf, q, unit="deg", acceleration=[100.0, 100.0],
                               jerk=[300.0, 300.0]), encoding="utf-8")
    code, _, err = _run(["plan", str(case), "--out", str(tmp_path / "out"), "--no-html",
                         "--no-plots", *FAST], capsys)
    assert code == 0, err


@pytest.mark.parametrize(("past", "feasible"), [(1e-7, False), (2e-9, False), (5e-10, True),
                                                 (0.0, True), (-1e-3, True)])
@pytest.mark.parametrize("spline", ["cubic", "quintic"])
def test_the_position_tolerance_is_the_documented_one(
    past: float, feasible: bool, spline: str
) -> None:
    """A last via point ``past`` beyond the upper limit: within POSITION_TOL it is inside."""
    from hstraj.timing.constraints import POSITION_TOL

    assert POSITION_TOL == 1e-9
    limits = hstraj.Limits([1.0], [1.0], [1.0], [-2.0], [1.5])
    result = hstraj.plan_joints([[0.0], [1.5 + past]], limits, spline=spline, max_evals=200)
    assert result.feasible == feasible, result.message
    if not feasible:
        assert "position of joint 'joint_1'" in result.message, result.message
        assert "breaks a limit" in result.message and "peak_ratio" not in result.message


# -- 5. continuous joints: nearest equivalent angle on the IK side --------------------------

SPIN = [J("spin", "continuous", velocity=3.0)]


@pytest.mark.parametrize(
    ("seed_deg", "targets_deg"),
    [(0.0, [0.0, 100.0, 200.0, 300.0, 359.0]), (0.0, [0.0, -170.0, 170.0]),
     (720.0, [10.0, 350.0]), (0.0, [179.0, -179.0, 179.0])],
)
def test_ik_takes_the_nearest_equivalent_angle(
    seed_deg: float, targets_deg: list[float], tmp_path: Path
) -> None:
    robot = hstraj.load_robot(write_robot(tmp_path, SPIN))
    poses = np.stack([robot.tip_pose([math.radians(a)]) for a in targets_deg])
    ik = hstraj.solve_ik(robot, poses, [math.radians(seed_deg)], damping=1e-12)
    previous = math.radians(seed_deg)
    for q, target in zip(ik.q[:, 0], targets_deg, strict=True):
        assert abs(q - previous) <= math.pi + 1e-9, np.degrees(ik.q[:, 0])
        assert abs(math.remainder(q - math.radians(target), 2 * math.pi)) < 1e-8
        previous = q


ARM3 = [J("c0", "continuous"), J("r1", "revolute", -2.5, 2.5), J("c2", "continuous")]


@pytest.mark.parametrize("seed", range(6))
def test_ik_of_an_arm_with_continuous_joints_takes_the_nearest_turn(
    seed: int, tmp_path: Path
) -> None:
    robot = hstraj.load_robot(write_robot(tmp_path, ARM3), tip_frame="tool")
    rng = np.random.default_rng(seed)
    for _ in range(8):
        qs = np.cumsum(rng.uniform(-2.5, 2.5, (4, 3)), axis=0)
        qs[:, 1] = np.clip(qs[:, 1], -2.4, 2.4)
        poses = np.stack([robot.tip_pose(q) for q in qs])
        try:
            ik = hstraj.solve_ik(robot, poses, np.zeros(3))
        except hstraj.errors.IKError:
            continue  # the solver stalled: not this test's subject
        previous = np.zeros(3)
        for q, pose in zip(ik.q, poses, strict=True):
            assert np.all(np.abs(q - previous)[[0, 2]] <= math.pi + 1e-9), np.degrees(ik.q)
            np.testing.assert_allclose(robot.tip_pose(q), pose, atol=1e-8)
            previous = q


def test_joint_space_continuous_values_stay_literal(tmp_path: Path) -> None:
    urdf = write_robot(tmp_path, SPIN)
    case = tmp_path / "case.toml"
    case.write_text(joint_case(urdf, [[0.0], [358.0]], unit="deg"), encoding="utf-8")
    result = hstraj.plan(case, max_evals=60)
    assert result.joint_via_points[1, 0] == pytest.approx(math.radians(358.0))


# -- property: mixed joint kinds and a mimic joint -----------------------------------------


@st.composite
def mixed_robots(draw: st.DrawFn) -> tuple[list[J], list[list[float]]]:
    kinds = draw(st.lists(st.sampled_from(["revolute", "prismatic", "continuous"]),
                          min_size=1, max_size=5))
    joints = []
    for k, kind in enumerate(kinds):
        if kind == "prismatic":
            joints.append(J(f"p{k}", kind, 0.0, draw(st.floats(0.1, 1.0)), 0.5))
        elif kind == "revolute":
            joints.append(J(f"r{k}", kind, -2.0, 2.0, 2.0))
        else:
            joints.append(J(f"c{k}", kind, velocity=3.0))
    if draw(st.booleans()):
        master = joints[0].name
        joints.append(J("m", "revolute", -10.0, 10.0, 9.0,
                        mimic=(master, draw(st.floats(-2, 2)), draw(st.floats(-0.5, 0.5)))))
    n_via = draw(st.integers(2, 6))
    rows = []
    for _ in range(n_via):
        row = []
        for j in joints:
            if j.mimic is not None:
                continue
            lo, hi = (j.lower, j.upper) if j.kind != "continuous" else (-7.0, 7.0)
            row.append(draw(st.floats(lo, hi)))
        rows.append(row)
    return joints, rows


@settings(max_examples=10, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(robot=mixed_robots(), unit=st.sampled_from(["rad", "deg"]),
       spline=st.sampled_from(["cubic", "quintic"]))
def test_mixed_joint_kinds_plan_within_their_limits(
    robot: tuple[list[J], list[list[float]]], unit: str, spline: str,
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    joints, rows = robot
    tmp = tmp_path_factory.mktemp("mixed")
    urdf = tmp / "robot.urdf"
    urdf.write_text(chain_urdf(joints), encoding="utf-8")
    planned = [j for j in joints if j.mimic is None]
    angular = [j.kind != "prismatic" for j in planned]
    scale = [180.0 / math.pi if (a and unit == "deg") else 1.0 for a in angular]
    file_rows = [[v * s for v, s in zip(row, scale, strict=True)] for row in rows]
    case = tmp / "case.toml"
    case.write_text(joint_case(urdf, file_rows, unit=unit,
                               acceleration=[2.0 * s for s in scale],
                               jerk=[5.0 * s for s in scale]), encoding="utf-8")
    result = hstraj.plan(case, spline=spline, max_evals=200)
    assert result.joint_names == tuple(j.name for j in planned)
    np.testing.assert_allclose(result.joint_via_points, rows, rtol=1e-12, atol=1e-12)
    traj = result.trajectory
    np.testing.assert_allclose(traj(result.via_times), rows, atol=1e-9)
    t = np.linspace(0.0, traj.duration, 4001)
    for order, key, lim in ((1, "velocity", result.limits.velocity),
                            (2, "acceleration", result.limits.acceleration),
                            (3, "jerk", result.limits.jerk)):
        peak = np.abs(traj(t, order)).max(axis=0)
        assert np.all(peak <= lim * (1 + 1e-9)), (key, peak, lim)
    pos = traj(t)
    lo = np.array([j.lower if j.kind != "continuous" else -np.inf for j in planned])
    hi = np.array([j.upper if j.kind != "continuous" else np.inf for j in planned])
    inside = bool(np.all(pos >= lo - 1e-9) and np.all(pos <= hi + 1e-9))
    if result.feasible:
        assert inside
    mimic = [j for j in joints if j.mimic is not None]
    if mimic:
        robot_ = result.robot
        master, mult, off = mimic[0].mimic  # type: ignore[misc]
        q = traj(np.array([traj.duration / 3]))[0]
        full = robot_.full_configuration(q)
        model = robot_.model
        mq = model.joints[model.getJointId("m")].idx_q
        jq = model.joints[model.getJointId(master)].idx_q
        k = result.joint_names.index(master)
        value = q[k]
        if planned[k].kind == "continuous":
            value = math.atan2(full[jq + 1], full[jq])
            assert full[mq] == pytest.approx(mult * q[k] + off)
        else:
            assert full[jq] == pytest.approx(value)
            assert full[mq] == pytest.approx(mult * value + off)
