"""Inverse dynamics (hstraj.kinematics.dynamics): closed forms and an independent RNEA path."""

from __future__ import annotations

import importlib
import math
from pathlib import Path

import numpy as np
import pytest

from hstraj.errors import CaseError, RobotError
from hstraj.kinematics.dynamics import InverseDynamics
from hstraj.kinematics.payload import Payload
from hstraj.kinematics.robot import load_robot

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"
G = 9.81

PENDULUM = """<?xml version="1.0"?>
<robot name="pendulum">
  <link name="base"/>
  <link name="arm">
    <inertial>
      <origin xyz="{l1} 0 0"/>
      <mass value="{m1}"/>
      <inertia ixx="0.0" ixy="0" ixz="0" iyy="{i1}" iyz="0" izz="0.0"/>
    </inertial>
  </link>
  <link name="tip"/>
  <joint name="hinge" type="revolute">
    <parent link="base"/><child link="arm"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="50" velocity="2"/>
  </joint>
  <joint name="tip_joint" type="fixed">
    <parent link="arm"/><child link="tip"/>
    <origin xyz="{length} 0 0" rpy="0 0 1.5707963267948966"/>
  </joint>
</robot>
"""

SLIDER = """<?xml version="1.0"?>
<robot name="slider">
  <link name="base"/>
  <link name="carriage">
    <inertial><mass value="{m}"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/>
    </inertial>
  </link>
  <joint name="lift" type="prismatic">
    <parent link="base"/><child link="carriage"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="1" effort="500" velocity="1"/>
  </joint>
</robot>
"""

MASSLESS = """<?xml version="1.0"?>
<robot name="massless">
  <link name="base"/>
  <link name="a"/>
  <joint name="j" type="revolute">
    <parent link="base"/><child link="a"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="5" velocity="1"/>
  </joint>
</robot>
"""


@pytest.fixture(scope="module")
def ref():  # noqa: ANN201  (the benchmarks' independent reference module)
    with pytest.MonkeyPatch.context() as mp:
        mp.syspath_prepend(str(BENCH))
        return importlib.import_module("torque_reference")


def _write(tmp_path: Path, text: str, name: str = "robot.urdf") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_pendulum_with_payload_matches_the_closed_form(
    tmp_path: Path, rng: np.random.Generator
) -> None:
    m1, l1, i1, length = 2.0, 0.3, 0.05, 0.8
    robot = load_robot(
        _write(tmp_path, PENDULUM.format(m1=m1, l1=l1, i1=i1, length=length)), tip_frame="tip"
    )
    # The tip frame is yawed 90 deg: its -y axis is the arm's x axis, its x axis the hinge.
    mp, c, ip = 1.5, 0.2, 0.03
    dyn = InverseDynamics(robot, Payload(mp, [0.0, -c, 0.0], [ip, 0.0, 0.0, 0.01, 0.0, 0.02]))
    q, qd, qdd = (rng.uniform(-2, 2, (50, 1)) for _ in range(3))
    inertia = m1 * l1**2 + i1 + mp * (length + c) ** 2 + ip
    moment = m1 * l1 + mp * (length + c)
    # Potential energy V = -moment * g * sin(q) (the hinge is about +y, gravity -z).
    expected = inertia * qdd - moment * G * np.cos(q)
    np.testing.assert_allclose(dyn(q, qd, qdd), expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(dyn.gravity(q), -moment * G * np.cos(q), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(dyn.effort_limit, [50.0])


def test_prismatic_force_is_in_newtons(tmp_path: Path, rng: np.random.Generator) -> None:
    robot = load_robot(_write(tmp_path, SLIDER.format(m=3.0)))
    dyn = InverseDynamics(robot, Payload(2.0, [0.1, 0.2, 0.3]))
    q, qd, qdd = rng.uniform(0, 1, (20, 1)), rng.normal(size=(20, 1)), rng.normal(size=(20, 1))
    np.testing.assert_allclose(dyn(q, qd, qdd), 5.0 * (qdd + G), rtol=1e-12)


def test_ur5_matches_an_independent_rnea_on_a_urdf_with_the_payload_merged(
    ref, rng: np.random.Generator
) -> None:
    robot = load_robot("example-robot-data:ur5", tip_frame="tool0")
    com, inertia = np.array([0.01, -0.02, 0.1]), np.array([0.03, 0.001, 0.0, 0.025, 0.002, 0.01])
    case = ref.RefCase(
        name="ur5", urdf_text=robot.urdf_text, tip_link="tool0", joint_names=robot.joint_names,
        q_via=np.zeros((2, 6)), velocity=np.ones(6), acceleration=np.ones(6), jerk=np.ones(6),
        torque=np.ones(6), payload_mass=5.0, payload_com=com, payload_inertia=inertia,
    )
    payload = Payload(case.payload_mass, case.payload_com, case.payload_inertia)
    dyn = InverseDynamics(robot, payload)
    other = ref.ReferenceDynamics(case)
    q = rng.uniform(-math.pi, math.pi, (200, 6))
    qd, qdd = rng.normal(size=(200, 6)) * 2, rng.normal(size=(200, 6)) * 5
    expected = other(q, qd, qdd)
    scale = np.abs(expected).max()
    np.testing.assert_allclose(dyn(q, qd, qdd), expected, rtol=0, atol=1e-10 * scale)
    # The payload matters (tens of N m at the shoulder): the check is not vacuous.
    bare = InverseDynamics(robot)(q, qd, qdd)
    assert np.abs(bare - expected).max() > 5.0


def test_batched_and_per_sample_paths_agree(rng: np.random.Generator) -> None:
    robot = load_robot("example-robot-data:ur5")
    dyn = InverseDynamics(robot, Payload(5.0, [0, 0, 0.1]))
    q, qd, qdd = (rng.normal(size=(30, 6)) for _ in range(3))
    batched = dyn(q, qd, qdd)
    looped = np.array([dyn(q[k], qd[k], qdd[k]) for k in range(30)])  # one sample: the loop
    np.testing.assert_allclose(batched, looped, rtol=1e-13, atol=1e-12)
    assert dyn(q[0], qd[0], qdd[0]).shape == (6,)


def test_unplanned_joints_stay_neutral(rng: np.random.Generator) -> None:
    names = ("shoulder_lift_joint", "elbow_joint")
    robot = load_robot("example-robot-data:ur5", joint_names=names, tip_frame="tool0")
    dyn = InverseDynamics(robot)
    full = load_robot("example-robot-data:ur5", tip_frame="tool0")
    q = rng.normal(size=(10, 2))
    q_full = np.zeros((10, 6))
    q_full[:, 1:3] = q
    expected = InverseDynamics(full)(q_full, np.zeros((10, 6)), np.zeros((10, 6)))[:, 1:3]
    np.testing.assert_allclose(dyn.gravity(q), expected, rtol=1e-12, atol=1e-12)


def test_inertia_notes(tmp_path: Path, qh165) -> None:  # noqa: ANN001
    assert InverseDynamics(load_robot("example-robot-data:ur5")).inertia_note == ""
    assert "estimates" in InverseDynamics(qh165).inertia_note
    massless = load_robot(_write(tmp_path, MASSLESS))
    assert "no inertias" in InverseDynamics(massless).inertia_note
    # Gravity and dynamics of a massless arm are zero: the note is what tells the user.
    assert np.all(InverseDynamics(massless).gravity(np.zeros((3, 1))) == 0.0)


def test_shape_and_value_errors() -> None:
    dyn = InverseDynamics(load_robot("example-robot-data:ur5"))
    with pytest.raises(RobotError, match=r"shape \(N, 6\)"):
        dyn(np.zeros((3, 5)), np.zeros((3, 5)), np.zeros((3, 5)))
    with pytest.raises(RobotError, match="same shape"):
        dyn(np.zeros((3, 6)), np.zeros((2, 6)), np.zeros((3, 6)))
    with pytest.raises(RobotError, match="finite"):
        dyn.gravity(np.full((2, 6), np.nan))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"mass": -1.0}, "mass >= 0"),
        ({"mass": "5"}, "must be a number"),
        ({"mass": 1.0, "com": [0.0, 0.0]}, "3 finite numbers"),
        ({"mass": 1.0, "inertia": [1.0, 0, 0, 1.0, 0]}, "6 finite numbers"),
        ({"mass": 1.0, "inertia": [1.0, 0, 0, 1.0, 0, 5.0]}, "not a physical inertia"),
        ({"mass": 1.0, "inertia": [-1.0, 0, 0, 1.0, 0, 1.0]}, "not a physical inertia"),
    ],
)
def test_payload_is_checked(kwargs: dict, match: str) -> None:
    with pytest.raises(CaseError, match=match):
        Payload(**kwargs)


def test_full_configurations_match_the_single_version(rng: np.random.Generator) -> None:
    robot = load_robot("example-robot-data:panda", joint_names=[f"panda_joint{i}" for i in (1, 3)])
    q = rng.normal(size=(4, 2))
    batch = robot.full_configurations(q)
    np.testing.assert_array_equal(batch, np.stack([robot.full_configuration(r) for r in q]))


MIMIC_LIFT = """<?xml version="1.0"?>
<robot name="telescope">
  <link name="base"/>
  <link name="stage1">
    <inertial><mass value="{m1}"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/>
    </inertial>
  </link>
  <link name="stage2">
    <inertial><mass value="{m2}"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/>
    </inertial>
  </link>
  <joint name="a" type="prismatic">
    <parent link="base"/><child link="stage1"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="1" effort="500" velocity="1"/>
  </joint>
  <joint name="b" type="prismatic">
    <parent link="stage1"/><child link="stage2"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="2" effort="500" velocity="2"/>
    <mimic joint="a" multiplier="2.0" offset="0.0"/>
  </joint>
</robot>
"""


def test_a_mimic_joint_follows_and_loads_its_master(
    tmp_path: Path, rng: np.random.Generator
) -> None:
    m1, m2 = 2.0, 3.0
    robot = load_robot(_write(tmp_path, MIMIC_LIFT.format(m1=m1, m2=m2)))
    assert robot.joint_names == ("a",)
    dyn = InverseDynamics(robot)
    q, qd, qdd = (rng.uniform(0.0, 0.3, (20, 1)) for _ in range(3))
    # Stage 2 rises 3 q (q from a, 2 q from b): virtual work gives the force on a.
    expected = m1 * (qdd + G) + 3.0 * m2 * (3.0 * qdd + G)
    np.testing.assert_allclose(dyn(q, qd, qdd), expected, rtol=1e-12)
