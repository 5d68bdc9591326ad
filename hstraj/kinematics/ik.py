"""Inverse kinematics of the via points: tool poses to joint positions on one IK branch.

The paper takes the joint via points from the Cartesian ones "via inverse kinematics"
(Section 2) without saying how; hstraj solves each pose numerically:

- Levenberg-Marquardt on the SE(3) error ``e = log6(T(q)^-1 T_target)`` (Pinocchio's
  ``log6``, the tip Jacobian in the tip frame times ``Jlog6``), over the planned joints only;
  the damping adapts (down after a step that lowers ``|e|``, up after one that does not),
  so steps stay bounded near singular poses and the solver ends after a bounded number of
  evaluations, never with NaN.
- Joint limits: each step is projected into ``[lower, upper]``; a joint at a bound whose
  step points outward is frozen and the step recomputed with the others (an active set),
  so the other joints still work on the error.
- Branch continuity: the first via point starts from ``seed``, each next one from the
  previous solution, so the solver lands in the basin of the nearest solution and
  consecutive via points normally stay on one IK branch. What it cannot guarantee it
  reports: for a 6-joint chain, the solution of via point i is flagged in
  `IKResult.singularity_crossed` when ``det J`` changes sign along the joint-space segment
  from via point i-1 (sampled every ``_SEGMENT_STEP``), i.e. when the joint motion between
  the two passes a singular configuration: a wrist flip (q5 through 0), an elbow swap
  (arm through stretched), a shoulder swap. Flagged points are a result, not an error: the
  pose is reached, and near a singular pose the flipped solution is often the one with the
  smaller joint motion (staying on the branch would turn q4 and q6 by about 180 deg), so
  whether to accept it is the caller's call. Solving again on the previous branch was
  tried (det-sign-constrained steps, following the straight tool path) and dropped: it
  found a same-branch solution in only a few of the flagged cases and then often one far
  away in joint space.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from hstraj.checks import float_array
from hstraj.errors import IKError, RobotError
from hstraj.kinematics.robot import Robot

FloatArray = NDArray[np.float64]

__all__ = ["IKResult", "pose_from_xyz_rpy", "solve_ik"]

_SEGMENT_STEP = 0.05  # rad: spacing of the det J samples along a joint-space segment
_SINGULAR_DET = 1e-9  # |det J| below this: singular, on both branches at once
# Levenberg-Marquardt damping range (units of J^T J: m^2 or 1 per rad^2).
_DAMPING_MIN = 1e-12
_DAMPING_MAX = 1e8


def pose_from_xyz_rpy(xyz: ArrayLike, rpy: ArrayLike) -> FloatArray:
    """Homogeneous pose from a position and URDF roll-pitch-yaw angles.

    URDF convention (fixed axes): ``R = Rz(yaw) Ry(pitch) Rx(roll)``.

    Args:
        xyz: position (3,) or (N, 3) [m].
        rpy: roll, pitch, yaw (3,) or (N, 3) [rad].

    Returns:
        The pose (4, 4), or (N, 4, 4) for stacked inputs.

    Raises:
        RobotError: shapes do not match or values are not finite.
    """
    p = float_array(xyz, "xyz", RobotError, finite=False)
    a = float_array(rpy, "rpy", RobotError, finite=False)
    if p.shape != a.shape or p.shape[-1:] != (3,) or p.ndim > 2:
        raise RobotError(f"xyz and rpy must both be (3,) or (N, 3); got {p.shape} and {a.shape}")
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(a))):
        raise RobotError("xyz and rpy must be finite (no NaN or inf)")
    cr, sr = np.cos(a[..., 0]), np.sin(a[..., 0])
    cp, sp = np.cos(a[..., 1]), np.sin(a[..., 1])
    cy, sy = np.cos(a[..., 2]), np.sin(a[..., 2])
    pose = np.zeros(p.shape[:-1] + (4, 4))
    pose[..., 0, 0] = cy * cp
    pose[..., 0, 1] = cy * sp * sr - sy * cr
    pose[..., 0, 2] = cy * sp * cr + sy * sr
    pose[..., 1, 0] = sy * cp
    pose[..., 1, 1] = sy * sp * sr + cy * cr
    pose[..., 1, 2] = sy * sp * cr - cy * sr
    pose[..., 2, 0] = -sp
    pose[..., 2, 1] = cp * sr
    pose[..., 2, 2] = cp * cr
    pose[..., :3, 3] = p
    pose[..., 3, 3] = 1.0
    return pose


@dataclass(frozen=True)
class IKResult:
    """Joint via points solved from tool poses.

    Attributes:
        q: joint positions (n_via, n_joints) [rad] (or [m] for prismatic joints).
        position_error: remaining tip position error (n_via,) [m].
        orientation_error: remaining tip orientation error, the rotation angle (n_via,) [rad].
        iterations: Levenberg-Marquardt steps tried per via point (n_via,).
        wall_time: time of the whole solve [s].
        singularity_crossed: (n_via,) bool; True where the joint-space segment from via
            point i-1 to via point i passes a singular configuration (det J changes sign):
            the two solutions lie on different IK branches (wrist flip, elbow swap; see the
            module docstring). Always False for the first point (solved from the seed) and
            for chains of other than 6 joints.
    """

    q: FloatArray
    position_error: FloatArray
    orientation_error: FloatArray
    iterations: NDArray[np.int_]
    wall_time: float
    singularity_crossed: NDArray[np.bool_]


@dataclass
class _Point:
    """Outcome of one Levenberg-Marquardt solve."""

    q: FloatArray
    position_error: float
    orientation_error: float
    iterations: int
    converged: bool


class _Solver:
    """Levenberg-Marquardt IK of one robot (see the module docstring)."""

    def __init__(self, robot: Robot, damping: float) -> None:
        self.robot = robot
        self.damping = damping
        self.lower = np.asarray(robot.lower, dtype=float)
        self.upper = np.asarray(robot.upper, dtype=float)

    def _evaluate(
        self, q: FloatArray, target: pin.SE3
    ) -> tuple[FloatArray, FloatArray, float, float]:
        """Error twist e (6,), its Jacobian (6, n), position and orientation errors."""
        pose, jac = self.robot.tip_pose_and_jacobian(q)
        current = pin.SE3(pose[:3, :3], pose[:3, 3])
        c_m_t = current.actInv(target)  # target seen from the current tip
        err = pin.log6(c_m_t).vector
        jac_err = -pin.Jlog6(c_m_t.inverse()) @ jac
        pos = float(np.linalg.norm(c_m_t.translation))
        rot = float(np.linalg.norm(pin.log3(c_m_t.rotation)))
        return err, jac_err, pos, rot

    def _step(self, jac: FloatArray, err: FloatArray, q: FloatArray, lam: float) -> FloatArray:
        """Damped Gauss-Newton step, with joints at a bound and pushing outward frozen."""
        free = np.ones(q.shape[0], dtype=bool)
        for _ in range(q.shape[0]):
            jf = jac[:, free]
            step = np.zeros_like(q)
            step[free] = -np.linalg.solve(jf.T @ jf + lam * np.eye(jf.shape[1]), jf.T @ err)
            blocked = free & (
                ((q <= self.lower) & (step < 0.0)) | ((q >= self.upper) & (step > 0.0))
            )
            if not blocked.any():
                break
            free &= ~blocked
            if not free.any():
                return np.zeros_like(q)
        return step

    def solve(self, target: pin.SE3, q0: FloatArray, tol: float, max_iterations: int) -> _Point:
        """Levenberg-Marquardt from ``q0`` (projected into the limits) to ``target``."""
        q = np.clip(q0, self.lower, self.upper)
        err, jac, pos, rot = self._evaluate(q, target)
        cost = float(err @ err)
        lam = self.damping
        iterations = 0
        while not (pos <= tol and rot <= tol):
            if iterations >= max_iterations or lam > _DAMPING_MAX:
                return _Point(q, pos, rot, iterations, False)
            step = self._step(jac, err, q, lam)
            iterations += 1
            if not np.all(np.isfinite(step)) or not step.any():
                lam *= 10.0
                continue
            q_try = np.clip(q + step, self.lower, self.upper)
            err_t, jac_t, pos_t, rot_t = self._evaluate(q_try, target)
            cost_t = float(err_t @ err_t)
            if cost_t < cost:
                q, err, jac, pos, rot, cost = q_try, err_t, jac_t, pos_t, rot_t, cost_t
                lam = max(lam * 0.1, _DAMPING_MIN)
            else:
                lam *= 10.0
        return _Point(q, pos, rot, iterations, True)

    def crosses_singularity(self, qa: FloatArray, qb: FloatArray) -> bool:
        """Whether det J changes sign on the segment from ``qa`` to ``qb`` (6 joints only)."""
        if qa.shape[0] != 6:
            return False
        n = max(2, math.ceil(float(np.abs(qb - qa).max()) / _SEGMENT_STEP))
        signs = set()
        for s in np.linspace(0.0, 1.0, n + 1):
            jac = self.robot.tip_pose_and_jacobian(qa + s * (qb - qa))[1]
            det = np.linalg.det(jac)
            if abs(det) > _SINGULAR_DET:  # a singular sample belongs to both sides
                signs.add(bool(det > 0))
        return len(signs) == 2


def _check_poses(poses: ArrayLike) -> FloatArray:
    arr = float_array(poses, "poses", RobotError, finite=False)
    if arr.shape == (4, 4):
        arr = arr[None]
    if arr.ndim != 3 or arr.shape[1:] != (4, 4) or arr.shape[0] == 0:
        raise RobotError(f"poses must have shape (n_via, 4, 4), got {arr.shape}")
    out = arr.copy()
    for i, pose in enumerate(arr):
        if not np.all(np.isfinite(pose)):
            raise RobotError(f"pose {i} holds NaN or inf")
        rot = pose[:3, :3]
        if (
            np.abs(rot.T @ rot - np.eye(3)).max() > 1e-6
            or np.linalg.det(rot) < 0
            or np.abs(pose[3] - [0.0, 0.0, 0.0, 1.0]).max() > 0
        ):
            raise RobotError(
                f"pose {i} is not a rigid transform (its rotation must be orthonormal with "
                "determinant +1 and its last row 0 0 0 1); build poses with pose_from_xyz_rpy"
            )
        u, _, vt = np.linalg.svd(rot)  # remove rounding noise below 1e-6
        out[i, :3, :3] = u @ vt
    return out


def solve_ik(
    robot: Robot,
    poses: ArrayLike,
    seed: ArrayLike,
    *,
    tol: float = 1e-10,
    max_iterations: int = 200,
    damping: float = 1e-3,
) -> IKResult:
    """Joint positions reaching tool poses, each solve warm-started from the previous one.

    Args:
        robot: the robot; the poses are of ``robot.tip_frame`` in ``robot.base_frame``.
        poses: target poses (n_via, 4, 4) (or one (4, 4)), e.g. from `pose_from_xyz_rpy`.
        seed: start of the first solve (n_joints,) [rad]; projected into the joint limits.
        tol: required position [m] and orientation [rad] accuracy.
        max_iterations: Levenberg-Marquardt steps allowed per via point.
        damping: initial Levenberg-Marquardt damping (it then adapts).

    Returns:
        The `IKResult`.

    Raises:
        IKError: a pose cannot be reached within ``tol`` (out of reach, reachable only
            across a joint limit, or the solver stalled); names the via point and the
            remaining errors.
        RobotError: malformed poses, seed or options.
    """
    start_time = time.perf_counter()
    if not isinstance(robot, Robot):
        raise RobotError(f"robot must be a hstraj.Robot (load_robot), got {type(robot).__name__}")
    targets = _check_poses(poses)
    q_seed = float_array(seed, "seed", RobotError, finite=False)
    if q_seed.shape != (robot.n_joints,) or not np.all(np.isfinite(q_seed)):
        raise RobotError(
            f"seed must be {robot.n_joints} finite joint positions (one per planned joint), "
            f"got shape {q_seed.shape}"
        )
    if not (tol > 0 and math.isfinite(tol)):
        raise RobotError(f"tol must be a positive number, got {tol}")
    if int(max_iterations) != max_iterations or max_iterations < 1:
        raise RobotError(f"max_iterations must be a positive integer, got {max_iterations}")
    if not (damping > 0 and math.isfinite(damping)):
        raise RobotError(f"damping must be a positive number, got {damping}")

    solver = _Solver(robot, damping)
    n_via = targets.shape[0]
    q_out = np.empty((n_via, robot.n_joints))
    pos_err, rot_err = np.empty(n_via), np.empty(n_via)
    iterations = np.empty(n_via, dtype=int)
    crossed = np.zeros(n_via, dtype=bool)
    previous = q_seed
    continuous = np.array([k == "continuous" for k in getattr(robot, "joint_kinds", ())],
                          dtype=bool).reshape(-1)
    for i, pose in enumerate(targets):
        target = pin.SE3(pose[:3, :3], pose[:3, 3])
        point = solver.solve(target, previous, tol, int(max_iterations))
        if not point.converged:
            raise IKError(
                _failure_message(robot, i, point),
                index=i,
                position_error=point.position_error,
                orientation_error=point.orientation_error,
            )
        q = _nearest_turn(point.q, previous, continuous)
        q_out[i], pos_err[i], rot_err[i] = q, point.position_error, point.orientation_error
        iterations[i] = point.iterations
        crossed[i] = i > 0 and solver.crosses_singularity(previous, q)
        previous = q
    for arr in (q_out, pos_err, rot_err, iterations, crossed):
        arr.setflags(write=False)
    return IKResult(
        q=q_out,
        position_error=pos_err,
        orientation_error=rot_err,
        iterations=iterations,
        wall_time=time.perf_counter() - start_time,
        singularity_crossed=crossed,
    )


def _nearest_turn(q: FloatArray, previous: FloatArray, continuous: NDArray[np.bool_]
                  ) -> FloatArray:
    """``q`` with each continuous joint moved by whole turns to within pi of ``previous``.

    The solver may land a continuous joint any number of turns away (its range is
    unbounded); the pose is the same, and the nearest equivalent angle is the one that
    does not make the planned motion go the long way round.
    """
    if continuous.shape != q.shape or not continuous.any():
        return q
    out = q.copy()
    delta = out[continuous] - previous[continuous]
    out[continuous] = previous[continuous] + (np.remainder(delta + math.pi, 2.0 * math.pi)
                                              - math.pi)
    return out


def _failure_message(robot: Robot, index: int, point: _Point) -> str:
    at_limit = [
        name
        for name, q, lo, hi in zip(robot.joint_names, point.q, robot.lower, robot.upper,
                                   strict=True)
        if q <= lo or q >= hi
    ]
    limits = f"; joints at a limit: {', '.join(at_limit)}" if at_limit else ""
    return (
        f"IK failed at via point {index}: position error {point.position_error:.3g} m, "
        f"orientation error {point.orientation_error:.3g} rad after {point.iterations} "
        f"iterations{limits}. Check that the pose is within reach of the robot, try another "
        "seed, or relax the joint limits"
    )
