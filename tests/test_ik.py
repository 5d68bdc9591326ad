"""Inverse kinematics: the case's reference solution, round trips, singular and bad poses."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from hstraj.errors import IKError, RobotError
from hstraj.kinematics.ik import pose_from_xyz_rpy, solve_ik
from hstraj.kinematics.robot import Robot, load_robot

ROOT = Path(__file__).resolve().parents[1]
QH165 = ROOT / "robots" / "qh165.urdf"
TOL = 1e-10


@pytest.fixture(scope="module")
def ur5() -> Robot:
    return load_robot("example-robot-data:ur5")


@pytest.fixture(scope="module")
def panda() -> Robot:
    arm = [f"panda_joint{i}" for i in range(1, 8)]
    return load_robot("example-robot-data:panda", joint_names=arm)


def pose_error(robot: Robot, q: np.ndarray, target: np.ndarray) -> tuple[float, float]:
    """Position [m] and rotation-angle [rad] error of FK(q) against a target pose."""
    pose = robot.tip_pose(q)
    rot = pose[:3, :3].T @ target[:3, :3]
    angle = math.acos(min(1.0, max(-1.0, (np.trace(rot) - 1) / 2)))
    return float(np.linalg.norm(pose[:3, 3] - target[:3, 3])), angle


def test_pose_from_xyz_rpy_is_rz_ry_rx(rng: np.random.Generator) -> None:
    for _ in range(10):
        r, p, y = rng.uniform(-np.pi, np.pi, 3)
        rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
        ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
        rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
        pose = pose_from_xyz_rpy([1, 2, 3], [r, p, y])
        np.testing.assert_allclose(pose[:3, :3], rz @ ry @ rx, atol=1e-15)
        np.testing.assert_array_equal(pose[:3, 3], [1, 2, 3])
        np.testing.assert_array_equal(pose[3], [0, 0, 0, 1])
    batch = pose_from_xyz_rpy(np.zeros((5, 3)), np.zeros((5, 3)))
    assert batch.shape == (5, 4, 4)
    np.testing.assert_array_equal(batch[2], np.eye(4))
    with pytest.raises(RobotError, match="must both be"):
        pose_from_xyz_rpy([0, 0, 0], [0, 0])
    with pytest.raises(RobotError, match="finite"):
        pose_from_xyz_rpy([0, 0, np.nan], [0, 0, 0])


def test_case_via_points_reproduce_the_reference(qh165: Robot, case: dict) -> None:
    xyz = np.array([v["xyz"] for v in case["via_points"]])
    rpy = np.radians([v["rpy"] for v in case["via_points"]])
    seed = np.radians(case["ik"]["seed"])
    result = solve_ik(qh165, pose_from_xyz_rpy(xyz, rpy), seed)
    reference = np.array(case["reference"]["joint_via_points"])
    np.testing.assert_allclose(np.degrees(result.q), reference, atol=1e-4)
    assert result.position_error.max() <= TOL and result.orientation_error.max() <= TOL
    assert not result.singularity_crossed.any()
    assert result.iterations.shape == (6,) and result.wall_time > 0
    for q, target in zip(result.q, pose_from_xyz_rpy(xyz, rpy), strict=True):
        pos, rot = pose_error(qh165, q, target)  # independent of the solver's own measure
        assert pos < 1e-9 and rot < 1e-7  # acos limits the angle's resolution to ~1e-8


@pytest.mark.parametrize("name", ["qh165", "ur5"])
def test_round_trip_from_a_nearby_seed(
    name: str, request: pytest.FixtureRequest, rng: np.random.Generator
) -> None:
    robot: Robot = request.getfixturevalue(name)
    lower, upper = np.maximum(robot.lower, -np.pi), np.minimum(robot.upper, np.pi)
    for _ in range(50):
        q = rng.uniform(lower, upper)
        target = robot.tip_pose(q)
        seed = np.clip(q + rng.normal(0, 0.1, robot.n_joints), robot.lower, robot.upper)
        result = solve_ik(robot, target, seed)
        assert result.position_error[0] <= TOL and result.orientation_error[0] <= TOL
        assert pose_error(robot, result.q[0], target)[0] < 1e-9
        assert np.all(result.q[0] >= robot.lower) and np.all(result.q[0] <= robot.upper)


def test_panda_arm_reaches_a_pose_with_fingers_neutral(
    panda: Robot, rng: np.random.Generator
) -> None:
    q = np.clip(rng.uniform(panda.lower, panda.upper), panda.lower, panda.upper)
    target = panda.tip_pose(q)
    result = solve_ik(panda, target, np.clip(q + 0.1, panda.lower, panda.upper))
    assert result.position_error[0] <= TOL and result.orientation_error[0] <= TOL
    assert result.q.shape == (1, 7) and not result.singularity_crossed.any()
    full = panda.full_configuration(result.q[0])
    np.testing.assert_array_equal(full[7:], panda.neutral_full()[7:])


def test_a_smooth_joint_path_is_recovered_on_its_branch(qh165: Robot) -> None:
    # Elbow, wrist (q5 > 0) and shoulder stay away from their singularities on this path.
    start = np.radians([-30.0, 10.0, 20.0, 10.0, 50.0, -20.0])
    end = np.radians([40.0, 30.0, 5.0, -40.0, 80.0, 60.0])
    path = start + np.linspace(0, 1, 8)[:, None] * (end - start)
    poses = np.array([qh165.tip_pose(q) for q in path])
    result = solve_ik(qh165, poses, path[0] + 0.05)
    np.testing.assert_allclose(result.q, path, atol=1e-8)
    assert not result.singularity_crossed.any()


def test_a_wrist_flip_between_via_points_is_flagged(qh165: Robot) -> None:
    q_a = np.radians([10.0, 20.0, 10.0, 30.0, 8.0, -20.0])
    q_b = np.radians([10.0, 20.0, 10.0, 30.0, -8.0, -20.0])  # q5 through 0 in between
    result = solve_ik(qh165, np.array([qh165.tip_pose(q_a), qh165.tip_pose(q_b)]), q_a)
    np.testing.assert_allclose(result.q, [q_a, q_b], atol=1e-8)
    assert result.singularity_crossed.tolist() == [False, True]


def test_unreachable_pose_names_the_via_point(qh165: Robot) -> None:
    poses = np.array([qh165.tip_pose(np.zeros(6)), pose_from_xyz_rpy([5.0, 0, 1], [np.pi, 0, 0])])
    start = time.perf_counter()
    with pytest.raises(IKError, match="via point 1.*within reach") as err:
        solve_ik(qh165, poses, np.zeros(6))
    assert time.perf_counter() - start < 2.0
    assert err.value.index == 1
    assert err.value.position_error > 1.0 and np.isfinite(err.value.orientation_error)


def test_a_pose_beyond_a_joint_limit_fails(qh165: Robot) -> None:
    q = np.radians([0.0, 85.0, 10.0, 10.0, 30.0, 0.0])  # joint_2 stops at 76 deg
    target = qh165.tip_pose(q)
    with pytest.raises(IKError, match="via point 0.*joint_2") as err:
        solve_ik(qh165, target, np.clip(q, qh165.lower, qh165.upper))
    assert err.value.position_error > 1e-3


def test_wrist_singular_pose_converges(qh165: Robot) -> None:
    q = np.radians([10.0, 20.0, 10.0, 30.0, 0.0, -20.0])  # q5 = 0: J4 and J6 aligned
    target = qh165.tip_pose(q)
    for seed in (q + 0.05, np.radians([0.0, 0.0, 0.0, 0.0, -90.0, 0.0])):
        result = solve_ik(qh165, target, seed)
        assert result.position_error[0] <= TOL and result.orientation_error[0] <= TOL
        assert np.all(np.isfinite(result.q))


def test_stretched_arm_converges_or_fails_cleanly(qh165: Robot, case: dict) -> None:
    dh = case["robot"]["dh"]
    q3 = -math.atan2(dh["d"][3], dh["a"][2])  # forearm in line with the upper arm
    q = np.array([0.3, 0.5, q3, 0.0, 0.4, 0.0])
    target = qh165.tip_pose(q)
    assert abs(np.linalg.det(qh165.tip_pose_and_jacobian(q)[1])) < 1e-9  # really singular
    for offset in (0.05, -0.05):
        start = time.perf_counter()
        try:
            result = solve_ik(qh165, target, q + offset)
        except IKError as err:
            assert np.isfinite(err.position_error) and np.isfinite(err.orientation_error)
        else:
            assert result.position_error[0] <= TOL and result.orientation_error[0] <= TOL
        assert time.perf_counter() - start < 2.0
    beyond = target.copy()
    beyond[:3, 3] *= 1.01  # a little past full reach
    with pytest.raises(IKError):
        solve_ik(qh165, beyond, q)


def test_iteration_budget_is_respected(qh165: Robot) -> None:
    target = qh165.tip_pose(np.radians([60.0, 30.0, 40.0, 50.0, 60.0, 70.0]))
    with pytest.raises(IKError, match="after 1 iterations"):
        solve_ik(qh165, target, np.zeros(6), max_iterations=1)


@pytest.mark.parametrize(
    ("poses", "seed", "kwargs", "match"),
    [
        (np.zeros((2, 3, 3)), np.zeros(6), {}, "shape"),
        (np.full((4, 4), np.nan), np.zeros(6), {}, "NaN"),
        (2 * np.eye(4), np.zeros(6), {}, "rigid"),
        (np.diag([1.0, 1.0, -1.0, 1.0]), np.zeros(6), {}, "rigid"),
        (np.eye(4), np.zeros(5), {}, "seed"),
        (np.eye(4), np.zeros(6), {"tol": 0.0}, "tol"),
        (np.eye(4), np.zeros(6), {"max_iterations": 0}, "max_iterations"),
        (np.eye(4), np.zeros(6), {"damping": -1.0}, "damping"),
    ],
)
def test_bad_inputs(
    qh165: Robot, poses: np.ndarray, seed: np.ndarray, kwargs: dict, match: str
) -> None:
    with pytest.raises(RobotError, match=match):
        solve_ik(qh165, poses, seed, **kwargs)


def test_error_twist_uses_the_tip_frame(qh165: Robot) -> None:
    # A pure rotation of the target about the tip's own z axis must be undone by joint_6 alone.
    q = np.radians([5.0, 10.0, 15.0, 20.0, 40.0, 30.0])
    target = qh165.tip_pose(q) @ pin.SE3(pin.utils.rotate("z", 0.2), np.zeros(3)).homogeneous
    result = solve_ik(qh165, target, q)
    expected = q.copy()
    expected[5] += 0.2
    np.testing.assert_allclose(result.q[0], expected, atol=1e-9)
