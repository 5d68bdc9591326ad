"""`PlanResult`: a planned trajectory, what ran to find it, and the exact verdict on it."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from hstraj.optimize.base import History, Status
from hstraj.spline.forms import unmet_boundary
from hstraj.timing.constraints import Constraint
from hstraj.timing.limits import Limits
from hstraj.trajectory import Trajectory

if TYPE_CHECKING:
    from hstraj.kinematics.robot import Robot

FloatArray = NDArray[np.float64]

__all__ = ["PlanResult"]


@dataclass(frozen=True)
class PlanResult:
    """A planned trajectory and how it was found (scipy's `OptimizeResult` names where they fit).

    Attributes:
        case_name: name of the case planned ("joints" for `plan_joints` / `solve`).
        spline: "quintic", "cubic" (two extra knots: meets the boundary accelerations) or
            "cubic-paper" (knots at the via points only: boundary velocities only).
        method: the method that actually ran: "tsqp", "nhs", "ihs", "hs" or "sqp" (tsqp
            falls back to "sqp" for boundaries that are not rest to rest where its analytic
            Jacobians do not reach: the end-knot cubic, a torque or user constraint).
        requested_method: the method asked for.
        seed: the seed given (None: not seeded).
        limit_mode: "scaled" or "penalty".
        trajectory: the planned trajectory.
        intervals: interval durations (n_via - 1,) [s].
        via_times: times of the via points (n_via,) [s].
        total_time: T = sum(intervals) [s].
        peak_ratio: exact max peak / limit per joint (n_joints,), one key per constraint
            (velocity, acceleration, jerk, and any other but the position range, which is
            ``position_range``).
        position_range: exact min and max position of every joint (n_joints, 2) [rad].
        feasible: True when the exact final check finds every constraint met.
        success: the optimizer ended normally and the result is feasible.
        status: why the optimizer stopped (a `hstraj.optimize.base.Status` value).
        evaluations: candidate evaluations the optimizer spent (scipy's ``nfev``).
        wall_time: optimizer wall time [s].
        history: convergence history (evaluations, best T so far, wall time).
        joint_names: planned joints.
        joint_via_points: via points in joint space (n_via, n_joints) [rad].
        limits: the `Limits` planned against, or None when the problem was given
            constraint objects.
        lower_bounds: Eq. (14) lower bounds of the intervals (n_via - 1,) [s].
        robot: the robot, when the plan came from a case (for animation), else None.
        message: the optimizer's closing message, and what the planner did after it.
        constraints: the constraints planned against.
        preset: the preset planned with ("paper", see `hstraj.presets`), or None.
    """

    case_name: str
    spline: str
    method: str
    seed: int | None
    limit_mode: str
    trajectory: Trajectory
    intervals: FloatArray
    via_times: FloatArray
    total_time: float
    peak_ratio: dict[str, FloatArray]
    position_range: FloatArray
    feasible: bool
    evaluations: int
    wall_time: float
    history: History
    joint_names: tuple[str, ...]
    joint_via_points: FloatArray
    limits: Limits | None
    lower_bounds: FloatArray
    robot: Robot | None = field(default=None, repr=False)
    message: str = ""
    success: bool = False
    status: int = int(Status.FAILED)
    requested_method: str = ""
    constraints: tuple[Constraint, ...] = ()
    preset: str | None = None
    #: The boundary quantities the spline form meets; what it does not is in ``message``.
    boundary_met: tuple[str, ...] = ("velocity", "acceleration")

    def to_dict(self) -> dict[str, Any]:
        """The result as JSON-ready data (radians and seconds), the ``result.json`` schema."""
        from hstraj._version import __version__

        def floats(a: Any) -> Any:
            return None if a is None else [float(x) for x in np.asarray(a).reshape(-1)]

        return {
            "hstraj_version": __version__,
            "case": self.case_name,
            "spline": self.spline,
            "method": self.method,
            "preset": self.preset,
            "requested_method": self.requested_method or self.method,
            "seed": self.seed,
            "limit_mode": self.limit_mode,
            "success": self.success,
            "status": self.status,
            "status_name": Status(self.status).name,
            "total_time": self.total_time,
            "intervals": floats(self.intervals),
            "via_times": floats(self.via_times),
            "joint_names": list(self.joint_names),
            "joint_via_points": [[float(x) for x in row] for row in self.joint_via_points],
            "peak_ratio": {k: floats(v) for k, v in self.peak_ratio.items()},
            "position_range": [[float(lo), float(hi)] for lo, hi in self.position_range],
            "limits": self._limits_dict(floats),
            "constraints": [c.to_json() for c in self.constraints],
            "lower_bounds": floats(self.lower_bounds),
            "evaluations": self.evaluations,
            "optimizer_wall_time": self.wall_time,
            "feasible": self.feasible,
            "message": self.message,
            "boundary_met": list(self.boundary_met),
            "history": {
                "evaluations": [int(x) for x in self.history.evaluations],
                "best": floats(self.history.best),
                "wall_time": floats(self.history.wall_time),
            },
            "trajectory": self.trajectory.to_dict(),
            "units": {"angle": "rad", "time": "s"},
        }

    def _limits_dict(self, floats: Any) -> dict[str, Any]:
        lim = self.limits
        if lim is None:
            return {}
        return {
            "velocity": floats(lim.velocity),
            "acceleration": floats(lim.acceleration),
            "jerk": floats(lim.jerk),
            "position_lower": floats(lim.position_lower),
            "position_upper": floats(lim.position_upper),
            "torque": floats(lim.torque),
        }

    def summary(self) -> str:
        """A few human-readable lines: T, intervals, peak ratios."""
        ran = self.method
        if self.requested_method and self.requested_method != self.method:
            ran = f"{self.method} (asked: {self.requested_method})"
        lines = [
            f"{self.case_name}: {self.spline} spline, {ran} ({self.limit_mode}), "
            f"T = {self.total_time:.5f} s, {'feasible' if self.feasible else 'INFEASIBLE'}",
            "intervals [s]: " + ", ".join(f"{x:.5f}" for x in self.intervals),
        ]
        for key, ratio in self.peak_ratio.items():
            vals = ", ".join(f"{x:.3f}" for x in ratio)
            lines.append(f"peak/limit {key:<12}: {vals}")
        lines.append(f"{self.evaluations} evaluations in {self.wall_time:.2f} s")
        if "acceleration" not in self.boundary_met:
            lines.append(f"note: {unmet_boundary(self.spline, self.trajectory)}")
        return "\n".join(lines)
