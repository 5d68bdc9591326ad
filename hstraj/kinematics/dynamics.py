"""Inverse dynamics of the planned joints: batched RNEA on the full model, payload included.

`InverseDynamics` is the callable a torque constraint takes (toppra's ``inv_dyn`` pattern):
``inv_dyn(q, qd, qdd)`` gives the torques of the planned joints for many samples at once,
on the robot's full model with the other joints at their neutral position (at rest),
gravity included; ``inv_dyn.gravity(q)`` gives g(q) alone. A `Payload` is added to the body
that carries the tip frame, at the tip frame's placement. Only the kinematics modules
import Pinocchio; the timing core sees this callable and nothing of the robot library.
"""

from __future__ import annotations

import re
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from hstraj.errors import RobotError
from hstraj.kinematics.payload import Payload

if TYPE_CHECKING:
    from hstraj.kinematics.robot import Robot

FloatArray = NDArray[np.float64]

__all__ = ["InverseDynamics"]

# Pinocchio's batched RNEA (C++, one call for a whole batch); older or OpenMP-less builds lack
# it and the per-sample loop is used instead.
_BATCHED = hasattr(pin, "rneaInParallel") and hasattr(pin, "ModelPool")

_COMMENT = re.compile(r"<!--(.*?)-->", re.DOTALL)
_ESTIMATE = re.compile(r"estimat", re.IGNORECASE)
_INERTIAL_WORDS = re.compile(r"inertia|mass", re.IGNORECASE)


class InverseDynamics:
    """Joint torques of a robot's planned joints, for batches of samples.

    Args:
        robot: the robot (its full model is copied, not changed).
        payload: a payload fixed to the tip frame, or None.

    Joints that are not planned stay at their neutral position, at rest; a mimic joint
    follows its planned master (position, velocity, acceleration), and its torque is
    folded into the master's (times the multiplier: the master's motor drives both).

    Attributes:
        model: the model used (a copy of the robot's, payload added).
        joint_names: the planned joints (n_joints,).
        n_joints: number of planned joints.
        payload: the payload, or None.
        effort_limit: the URDF effort limits of the planned joints (n_joints,) [N m] or [N]
            (``inf`` where the URDF gives none or zero).
        inertia_note: "" when the model's inertias look real; else one sentence saying that
            they are missing or that the URDF calls them estimates.
    """

    def __init__(self, robot: Robot, payload: Payload | None = None) -> None:
        self.model = pin.Model(robot.model)
        self.joint_names = robot.joint_names
        self.n_joints = robot.n_joints
        self.payload = payload
        self._robot = robot
        self._v_idx = robot.velocity_indices
        # Mimic joints move with their planned masters; their torques load the master.
        self._mimic_iv, self._mimic_master, self._mimic_mult = robot.mimics.followers()
        if payload is not None and payload.mass > 0:
            frame = self.model.frames[self.model.getFrameId(robot.tip_frame)]
            inertia = pin.Inertia(
                payload.mass, np.asarray(payload.com, dtype=float), payload.inertia_matrix
            )
            # Appended to the joint that carries the tip frame, placed as the tip frame is.
            self.model.appendBodyToJoint(frame.parentJoint, inertia, frame.placement)
        effort = np.asarray(robot.model.effortLimit, dtype=float)[self._v_idx].copy()
        effort[~(effort > 0)] = np.inf
        effort.setflags(write=False)
        self.effort_limit: FloatArray = effort
        self.inertia_note = _inertia_note(robot)
        self._data = self.model.createData()
        self._pool: Any = pin.ModelPool(self.model, 1) if _BATCHED else None

    def __repr__(self) -> str:
        return f"InverseDynamics(joints={list(self.joint_names)}, payload={self.payload!r})"

    def _batch(self, q: ArrayLike, name: str) -> tuple[FloatArray, bool]:
        arr = np.asarray(q, dtype=float)
        single = arr.ndim == 1
        arr = np.atleast_2d(arr)
        if arr.ndim != 2 or arr.shape[1] != self.n_joints:
            raise RobotError(
                f"{name} must have shape (N, {self.n_joints}) or ({self.n_joints},), one value "
                f"per planned joint; got {np.shape(q)}"
            )
        return arr, single

    def __call__(self, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike) -> FloatArray:
        """Torques tau = M(q) qdd + C(q, qd) qd + g(q) of the planned joints.

        Args:
            q: planned joint positions (N, n_joints) or (n_joints,) [rad] or [m].
            qd: their velocities, same shape [rad/s] or [m/s].
            qdd: their accelerations, same shape [rad/s^2] or [m/s^2].

        Returns:
            Torques (N, n_joints) or (n_joints,) [N m] (revolute) or [N] (prismatic).
        """
        qs, single = self._batch(q, "q")
        vs, _ = self._batch(qd, "qd")
        acc, _ = self._batch(qdd, "qdd")
        if not (qs.shape == vs.shape == acc.shape):
            raise RobotError(
                f"q, qd and qdd must have the same shape, got {qs.shape}, {vs.shape}, {acc.shape}"
            )
        tau = self._rnea(qs, vs, acc)
        return tau[0] if single else tau

    def gravity(self, q: ArrayLike) -> FloatArray:
        """Gravity torques g(q) of the planned joints (at rest).

        Args:
            q: planned joint positions (N, n_joints) or (n_joints,) [rad] or [m].

        Returns:
            Torques (N, n_joints) or (n_joints,) [N m] or [N].
        """
        qs, single = self._batch(q, "q")
        zeros = np.zeros_like(qs)
        tau = self._rnea(qs, zeros, zeros)
        return tau[0] if single else tau

    def _rnea(self, q: FloatArray, qd: FloatArray, qdd: FloatArray) -> FloatArray:
        """Batched RNEA: planned joints (N, n) in, their torques (N, n) out."""
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd)) and np.all(np.isfinite(qdd))):
            raise RobotError("q, qd and qdd must be finite (no NaN or inf)")
        n_samples, nv = q.shape[0], self.model.nv
        q_full = self._robot.full_configurations(q)  # (N, nq)
        v_full = np.zeros((n_samples, nv))
        a_full = np.zeros((n_samples, nv))
        v_full[:, self._v_idx] = qd
        a_full[:, self._v_idx] = qdd
        if self._mimic_iv.size:
            v_full[:, self._mimic_iv] = qd[:, self._mimic_master] * self._mimic_mult
            a_full[:, self._mimic_iv] = qdd[:, self._mimic_master] * self._mimic_mult
        if self._pool is not None and n_samples > 1:
            # (nq, N) column-major views: one C++ call for the whole batch.
            tau_full = np.zeros((nv, n_samples), order="F")
            pin.rneaInParallel(1, self._pool, q_full.T, v_full.T, a_full.T, tau_full)
            full = tau_full.T
        else:
            full = np.empty((n_samples, nv))
            for k in range(n_samples):
                full[k] = pin.rnea(self.model, self._data, q_full[k], v_full[k], a_full[k])
        out = np.ascontiguousarray(full[:, self._v_idx])
        if self._mimic_iv.size:  # virtual work: tau_master += multiplier * tau_mimic
            folded = full[:, self._mimic_iv] * self._mimic_mult  # (N, k)
            np.add.at(out.T, self._mimic_master, folded.T)
        return out


def _moved_joints(model: Any, planned: NDArray[np.int_]) -> list[int]:
    """Joint ids whose body moves when a planned joint moves (planned ones and their subtrees)."""
    planned_set = {int(j) for j in planned}
    moved = []
    for jid in range(1, model.njoints):
        k = jid
        while k > 0 and k not in planned_set:
            k = model.parents[k]
        if k > 0:
            moved.append(jid)
    return moved


def _inertia_note(robot: Robot) -> str:
    """One sentence on the quality of the model's inertias, or "" when nothing to say."""
    model = robot.model
    planned = np.array([model.getJointId(n) for n in robot.joint_names], dtype=int)
    moved = _moved_joints(model, planned)
    massless = [model.names[j] for j in moved if not model.inertias[j].mass > 0]
    if moved and len(massless) == len(moved):
        return (
            "the robot model has no inertias (every link the planned joints move has zero "
            "mass): torques are those of the payload alone"
        )
    if massless:
        return (
            f"the links carried by joint(s) {', '.join(massless)} have no inertia in the URDF: "
            "their torques are underestimated"
        )
    for comment in _COMMENT.findall(robot.urdf_text):
        if _ESTIMATE.search(comment) and _INERTIAL_WORDS.search(comment):
            return (
                "the URDF says its masses and inertias are estimates: the torques are as good "
                "as those estimates"
            )
    return ""
