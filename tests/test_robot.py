"""Robot loading: limits and frames from the URDF, kinematics, and refusal of bad URDFs."""

from __future__ import annotations

import math
import os
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from hstraj.errors import FrameNotFound, JointNotFound, RobotError
from hstraj.io.case import tomllib
from hstraj.kinematics.dh import dh_forward
from hstraj.kinematics.robot import Robot, load_robot
from hstraj.kinematics.urdf import resolve_resource, validate_urdf

ROOT = Path(__file__).resolve().parents[1]
QH165 = ROOT / "robots" / "qh165.urdf"
PANDA_ARM = [f"panda_joint{i}" for i in range(1, 8)]

STL = """solid t
facet normal 0 0 1
outer loop
vertex 0 0 0
vertex 0.1 0 0
vertex 0 0.1 0
endloop
endfacet
endsolid t
"""


def urdf_with_mesh(filename: str) -> str:
    return (
        '<robot name="m"><link name="a"/><link name="b"><visual><geometry>'
        f'<mesh filename="{filename}"/></geometry></visual></link>'
        '<joint name="j" type="revolute"><parent link="a"/><child link="b"/>'
        '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>'
    )


@pytest.fixture(scope="module")
def dh(case: dict) -> dict:
    raw = case["robot"]["dh"]
    return {
        "a": raw["a"],
        "d": raw["d"],
        "alpha": np.radians(raw["alpha"]),
        "theta_offset": np.radians(raw["theta_offset"]),
    }


def finite_difference_jacobian(robot: Robot, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Tip twist relative to the base, in the tip frame, by central differences of tip_pose."""
    jac = np.empty((6, robot.n_joints))
    for k in range(robot.n_joints):
        dq = np.zeros(robot.n_joints)
        dq[k] = h
        plus = pin.SE3(robot.tip_pose(q + dq))
        minus = pin.SE3(robot.tip_pose(q - dq))
        jac[:, k] = pin.log6(minus.actInv(plus)).vector / (2 * h)
    return jac


# --- the QH165 -------------------------------------------------------------------------


def test_qh165_defaults_and_limits_come_from_the_urdf(qh165: Robot, case: dict) -> None:
    assert qh165.joint_names == tuple(f"joint_{i}" for i in range(1, 7))
    assert qh165.n_joints == 6
    assert (qh165.base_frame, qh165.tip_frame) == ("base_link", "tool0")
    limits = case["robot"]["joint_limits"]
    np.testing.assert_allclose(qh165.lower, np.radians(limits["lower"]), atol=1e-11)
    np.testing.assert_allclose(qh165.upper, np.radians(limits["upper"]), atol=1e-11)
    np.testing.assert_allclose(qh165.velocity_limit, np.radians(limits["max_velocity"]), atol=1e-11)
    assert qh165.urdf_path == QH165.resolve()
    assert qh165.source == str(QH165)
    with pytest.raises(ValueError):
        qh165.lower[0] = 0.0  # read-only


def test_tip_pose_and_positions_match_the_dh_chain(
    qh165: Robot, dh: dict, rng: np.random.Generator
) -> None:
    qs = rng.uniform(qh165.lower, qh165.upper, size=(20, 6))
    for q in qs:
        np.testing.assert_allclose(qh165.tip_pose(q), dh_forward(dh, q), atol=1e-9)
    expected = np.array([dh_forward(dh, q)[:3, 3] for q in qs])
    np.testing.assert_allclose(qh165.tip_positions(qs), expected, atol=1e-9)
    np.testing.assert_array_equal(qh165.full_configuration(qs[0]), qs[0])
    np.testing.assert_array_equal(qh165.neutral_full(), np.zeros(6))


def test_jacobian_matches_finite_differences(qh165: Robot, rng: np.random.Generator) -> None:
    q = rng.uniform(-1, 1, 6)
    pose, jac = qh165.tip_pose_and_jacobian(q)
    np.testing.assert_allclose(pose, qh165.tip_pose(q), atol=1e-15)
    np.testing.assert_allclose(jac, finite_difference_jacobian(qh165, q), atol=1e-7)


def test_a_moving_base_frame_is_handled(dh: dict, rng: np.random.Generator) -> None:
    robot = load_robot(QH165, base_frame="link_2")
    q = rng.uniform(-1, 1, 6)
    frames = dh_forward(dh, q, all_frames=True)
    turn = np.eye(4)
    angle = q[1] + dh["theta_offset"][1]
    turn[:2, :2] = [[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]]
    expected = np.linalg.inv(frames[1] @ turn) @ frames[6]
    np.testing.assert_allclose(robot.tip_pose(q), expected, atol=1e-9)
    _, jac = robot.tip_pose_and_jacobian(q)
    np.testing.assert_allclose(jac, finite_difference_jacobian(robot, q), atol=1e-7)
    np.testing.assert_allclose(jac[:, :2], 0.0, atol=1e-12)  # joints below the base


def test_geometry_models_are_built_with_their_colours(qh165: Robot) -> None:
    visual = qh165.visual_model
    assert visual.ngeoms == 16
    colours = {tuple(np.round(g.meshColor, 2)) for g in visual.geometryObjects}
    assert colours == {(0.95, 0.45, 0.05, 1.0), (0.2, 0.2, 0.22, 1.0)}
    assert qh165.collision_model is not None and qh165.collision_model.ngeoms == 16


def test_shape_errors(qh165: Robot) -> None:
    with pytest.raises(RobotError, match="shape"):
        qh165.tip_pose(np.zeros(5))
    with pytest.raises(RobotError, match="NaN"):
        qh165.full_configuration([0, 0, np.nan, 0, 0, 0])
    with pytest.raises(RobotError, match="shape"):
        qh165.tip_positions(np.zeros(6))


# --- example-robot-data ----------------------------------------------------------------


def test_ur5_from_example_robot_data() -> None:
    robot = load_robot("example-robot-data:ur5")
    assert robot.n_joints == 6 and robot.joint_names[0] == "shoulder_pan_joint"
    assert robot.tip_frame == "tool0" and robot.base_frame == "world"
    np.testing.assert_allclose(robot.velocity_limit, [3.15, 3.15, 3.15, 3.2, 3.2, 3.2])
    assert robot.urdf_path.name == "ur5_robot.urdf"
    assert robot.visual_model.ngeoms > 0  # meshes resolve through package://


def test_example_robot_data_loads_without_its_python_loaders(monkeypatch) -> None:
    # issue 12 item 7: the URDFs are read from example-robot-data's files; neither the
    # loaders package nor the example_robot_data Python module is needed (pip would
    # otherwise download two versions of the 130 MB package).
    monkeypatch.setitem(sys.modules, "example_robot_data", None)  # import -> ImportError
    monkeypatch.setitem(sys.modules, "example_robot_data.robots_loader", None)
    robot = load_robot("example-robot-data:ur5")
    assert robot.urdf_path.name == "ur5_robot.urdf" and robot.visual_model.ngeoms > 0
    assert load_robot("example-robot-data:ur_description/urdf/ur5_robot.urdf").n_joints == 6
    assert load_robot("example-robot-data:ur3").urdf_path.name == "ur3_robot.urdf"
    with pytest.raises(RobotError, match="no robot 'nosuchbot'.*panda.*ur5"):
        load_robot("example-robot-data:nosuchbot")
    with pytest.raises(RobotError, match="no robot"):
        load_robot("example-robot-data:../../../etc/passwd.urdf")


def test_install_does_not_pull_the_loaders_package() -> None:
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    everything = meta["dependencies"] + sum(meta["optional-dependencies"].values(), [])
    assert not [d for d in everything if d.startswith("example-robot-data-loaders")]
    # The 400 MB of example robots are an extra (and in the test extra), not a dependency.
    assert not [d for d in meta["dependencies"] if d.startswith("example-robot-data")]
    assert any(d.startswith("example-robot-data") for d in meta["optional-dependencies"]["test"])


def test_missing_example_robot_data_says_how_to_install(monkeypatch) -> None:
    import importlib.metadata

    def missing(name: str):
        raise importlib.metadata.PackageNotFoundError(name)

    monkeypatch.setattr(importlib.metadata, "distribution", missing)
    with pytest.raises(RobotError, match=r"pip install 'hstraj\[examples\]'"):
        load_robot("example-robot-data:ur5")


def test_panda_arm_subset_keeps_fingers_neutral() -> None:
    robot = load_robot("example-robot-data:panda", joint_names=PANDA_ARM)
    assert robot.joint_names == tuple(PANDA_ARM) and robot.tip_frame == "panda_hand_tcp"
    assert robot.model.nq == 9
    q = np.linspace(-0.5, 0.5, 7)
    q[3] = -1.5
    full = robot.full_configuration(q)
    np.testing.assert_array_equal(full[:7], q)
    np.testing.assert_array_equal(full[7:], robot.neutral_full()[7:])
    np.testing.assert_allclose(robot.upper[3], -0.0698)
    np.testing.assert_allclose(
        robot.tip_pose_and_jacobian(q)[1], finite_difference_jacobian(robot, q), atol=1e-7
    )


def test_panda_default_plans_every_1dof_joint_but_the_mimic_finger() -> None:
    robot = load_robot("example-robot-data:panda")
    # panda_finger_joint2 <mimic>s panda_finger_joint1 (issue 13): it follows, not planned
    assert robot.n_joints == 8 and robot.joint_names[-1] == "panda_finger_joint1"
    assert robot.mimic_joints["panda_finger_joint2"].master == "panda_finger_joint1"
    q = np.zeros(8)
    q[7] = 0.03
    full = robot.full_configuration(q)
    assert full[7] == full[8] == 0.03


def test_unknown_example_robot_data_name_lists_the_names() -> None:
    with pytest.raises(RobotError, match="no robot 'nosuchbot'.*panda.*ur5"):
        load_robot("example-robot-data:nosuchbot")


def test_unknown_joint_and_frames_list_what_exists() -> None:
    with pytest.raises(JointNotFound, match="joint_7.*its joints are: joint_1, joint_2") as err:
        load_robot(QH165, joint_names=["joint_1", "joint_7"])
    assert err.value.name == "joint_7" and "joint_6" in err.value.available
    assert isinstance(err.value, RobotError)
    with pytest.raises(FrameNotFound, match="flange.*tool0"):
        load_robot(QH165, tip_frame="flange")
    with pytest.raises(FrameNotFound, match="world"):
        load_robot(QH165, base_frame="world")


@pytest.mark.parametrize(
    ("names", "match"),
    [
        (["joint_6-tool0"], "fixed"),
        (["joint_1", "joint_1"], "repeats"),
        ([], "empty"),
        ("joint_1", "not one string"),
    ],
)
def test_bad_joint_lists(names: object, match: str) -> None:
    with pytest.raises(RobotError, match=match):
        load_robot(QH165, joint_names=names)  # type: ignore[arg-type]


def test_continuous_joints_are_planned_by_angle(tmp_path: Path) -> None:
    urdf = tmp_path / "c.urdf"
    urdf.write_text(
        '<robot name="c"><link name="a"/><link name="b"/><link name="c"/>'
        '<joint name="spin" type="continuous"><parent link="a"/><child link="b"/>'
        '<axis xyz="0 0 1"/></joint>'
        '<joint name="arm" type="fixed"><parent link="b"/><child link="c"/>'
        '<origin xyz="0.5 0 0"/></joint></robot>'
    )
    robot = load_robot(urdf)
    assert robot.joint_names == ("spin",) and robot.tip_frame == "c"
    assert robot.lower[0] == -np.inf and robot.upper[0] == np.inf
    np.testing.assert_allclose(robot.full_configuration([0.3]), [np.cos(0.3), np.sin(0.3)])
    np.testing.assert_allclose(
        robot.tip_pose([0.3])[:3, 3], [0.5 * np.cos(0.3), 0.5 * np.sin(0.3), 0], atol=1e-15
    )


# --- bad and unsafe URDFs --------------------------------------------------------------


def test_missing_file_and_folder(tmp_path: Path) -> None:
    with pytest.raises(RobotError, match="not found"):
        load_robot(tmp_path / "nothing.urdf")
    with pytest.raises(RobotError, match="folder"):
        load_robot(tmp_path)


def test_malformed_xml_and_wrong_root(tmp_path: Path) -> None:
    bad = tmp_path / "bad.urdf"
    bad.write_text('<robot name="x"><link name="a"></robot>')
    with pytest.raises(RobotError, match="malformed XML") as err:
        load_robot(bad)
    assert err.value.__cause__ is None and err.value.__suppress_context__
    bad.write_text("<sdf/>")
    with pytest.raises(RobotError, match="root element"):
        load_robot(bad)


def test_a_urdf_pinocchio_rejects_is_wrapped(tmp_path: Path) -> None:
    bad = tmp_path / "dangling.urdf"
    bad.write_text(
        '<robot name="x"><link name="a"/><joint name="j" type="revolute">'
        '<parent link="a"/><child link="nowhere"/>'
        '<limit lower="0" upper="1" effort="1" velocity="1"/></joint></robot>'
    )
    with pytest.raises(RobotError, match="Pinocchio cannot read") as err:
        load_robot(bad)
    assert err.value.__cause__ is None


def test_billion_laughs_is_refused_fast(tmp_path: Path) -> None:
    lol = tmp_path / "lol.urdf"
    entities = '<!ENTITY a0 "lol">' + "".join(
        f'<!ENTITY a{i} "{f"&a{i - 1};" * 10}">' for i in range(1, 10)
    )
    lol.write_text(f'<?xml version="1.0"?><!DOCTYPE robot [{entities}]><robot name="&a9;"/>')
    start = time.perf_counter()
    with pytest.raises(RobotError, match="DTD or entities"):
        load_robot(lol)
    assert time.perf_counter() - start < 1.0


def test_external_entity_is_refused(tmp_path: Path) -> None:
    xxe = tmp_path / "xxe.urdf"
    xxe.write_text(
        '<?xml version="1.0"?><!DOCTYPE robot [<!ENTITY x SYSTEM "file:///etc/passwd">]>'
        '<robot name="&x;"><link name="a"/></robot>'
    )
    with pytest.raises(RobotError, match="DTD or entities"):
        validate_urdf(xxe)


@pytest.mark.parametrize(
    ("filename", "match"),
    [
        ("../../../../../../etc/passwd", "outside"),
        ("/etc/passwd", "outside"),
        ("file:///etc/passwd", "file://"),
        ("http://example.com/x.stl", "only package://"),
        ("package://../../../../../../etc/passwd", "outside"),
        ("missing.stl", "not found"),
        ("", "empty"),
    ],
)
def test_mesh_paths_outside_the_robot_are_refused(
    tmp_path: Path, filename: str, match: str
) -> None:
    robot_dir = tmp_path / "robot"
    robot_dir.mkdir()
    urdf = robot_dir / "r.urdf"
    urdf.write_text(urdf_with_mesh(filename))
    with pytest.raises(RobotError, match=match):
        load_robot(urdf)


def test_a_symlink_out_of_the_folder_is_refused(tmp_path: Path) -> None:
    robot_dir = tmp_path / "robot"
    robot_dir.mkdir()
    (tmp_path / "secret.stl").write_text(STL)
    os.symlink(tmp_path / "secret.stl", robot_dir / "link.stl")
    urdf = robot_dir / "r.urdf"
    urdf.write_text(urdf_with_mesh("link.stl"))
    with pytest.raises(RobotError, match="outside"):
        load_robot(urdf)


def test_meshes_inside_the_robot_folders_load(tmp_path: Path) -> None:
    desc = tmp_path / "my_robot"
    (desc / "urdf").mkdir(parents=True)
    (desc / "meshes").mkdir()
    (desc / "meshes" / "part.stl").write_text(STL)
    urdf = desc / "urdf" / "r.urdf"
    # ROS layout: ../meshes from the urdf folder is allowed once the package is a search dir
    urdf.write_text(urdf_with_mesh("../meshes/part.stl"))
    with pytest.raises(RobotError, match="outside"):
        load_robot(urdf)
    robot = load_robot(urdf, search_dirs=[desc])
    assert robot.visual_model.ngeoms == 1
    # package:// resolves against the folder that holds the package
    urdf.write_text(urdf_with_mesh("package://my_robot/meshes/part.stl"))
    assert validate_urdf(urdf, [tmp_path]) == ((desc / "meshes" / "part.stl").resolve(),)
    assert load_robot(urdf, search_dirs=[tmp_path]).visual_model.ngeoms == 1
    assert resolve_resource("meshes/part.stl", [desc]) == (desc / "meshes" / "part.stl").resolve()


def test_example_robot_data_meshes_pass_the_check() -> None:
    robot = load_robot("example-robot-data:panda", joint_names=PANDA_ARM)
    files = validate_urdf(robot.urdf_path, robot.package_dirs)
    assert files and all(f.is_file() for f in files)
    assert all(any(f.is_relative_to(d) for d in robot.package_dirs) for f in files)


def test_joint_range_above_upper_is_refused(tmp_path: Path) -> None:
    urdf = tmp_path / "r.urdf"
    urdf.write_text(
        '<robot name="x"><link name="a"/><link name="b"/><joint name="j" type="revolute">'
        '<parent link="a"/><child link="b"/><axis xyz="0 0 1"/>'
        f'<limit lower="1" upper="{-math.pi}" effort="1" velocity="1"/></joint></robot>'
    )
    with pytest.raises(RobotError, match="above upper"):
        load_robot(urdf)
