"""hstraj: minimum-time, smooth joint trajectories through via points by harmony search.

Chen, Yan, Wei and Wang, "Optimal trajectory planning for industrial robots using harmony
search algorithm", Industrial Robot 40(5), 2013, made into a toolkit:

    >>> import hstraj
    >>> result = hstraj.plan(hstraj.bundled_case_path(), spline="quintic", method="nhs", seed=1)
    >>> result.total_time, result.feasible

or, for joint via points and constraints of your own (see the README):

    >>> problem = hstraj.TimingProblem(q_via, limits.constraints() + [my_constraint])
    >>> result = hstraj.solve(problem, method="tsqp")

Heavy dependencies (Pinocchio, matplotlib, meshcat) load only when the names that need
them are first used.
"""

from __future__ import annotations

import importlib
import logging
from typing import TYPE_CHECKING, Any

from hstraj._version import __version__
from hstraj.errors import (
    ArgumentError,
    CaseError,
    FrameNotFound,
    HstrajError,
    IKError,
    JointNotFound,
    LimitError,
    OutputError,
    PlanningError,
    RobotError,
    SplineError,
    TrajectoryError,
)
from hstraj.io.case import Case, bundled_case_path, bundled_robot_path, load_case
from hstraj.timing.constraints import (
    AccelerationLimit,
    Constraint,
    JerkLimit,
    PositionRange,
    SegmentBatch,
    VelocityLimit,
)
from hstraj.timing.limits import Boundary, Limits

# The library logs to "hstraj.*" and leaves the handlers to the application (hstraj.logs).
logging.getLogger("hstraj").addHandler(logging.NullHandler())

if TYPE_CHECKING:
    from hstraj.batch import plan_many
    from hstraj.kinematics.dynamics import InverseDynamics
    from hstraj.kinematics.ik import pose_from_xyz_rpy, solve_ik
    from hstraj.kinematics.payload import Payload
    from hstraj.kinematics.robot import Robot, load_robot
    from hstraj.methods import solve
    from hstraj.planner import plan, plan_joints
    from hstraj.result import PlanResult
    from hstraj.spline.piecewise import interpolate
    from hstraj.timing.problem import TimingProblem
    from hstraj.trajectory import Trajectory
    from hstraj.viz.animation import export_html
    from hstraj.viz.plotting import plot_profiles

__all__ = [
    "AccelerationLimit",
    "ArgumentError",
    "Boundary",
    "Case",
    "CaseError",
    "Constraint",
    "FrameNotFound",
    "HstrajError",
    "IKError",
    "InverseDynamics",
    "JerkLimit",
    "JointNotFound",
    "LimitError",
    "Limits",
    "OutputError",
    "Payload",
    "PlanResult",
    "PlanningError",
    "PositionRange",
    "Robot",
    "RobotError",
    "SegmentBatch",
    "SplineError",
    "TimingProblem",
    "Trajectory",
    "TrajectoryError",
    "VelocityLimit",
    "__version__",
    "bundled_case_path",
    "bundled_robot_path",
    "export_html",
    "interpolate",
    "load_case",
    "load_robot",
    "plan",
    "plan_joints",
    "plan_many",
    "plot_profiles",
    "pose_from_xyz_rpy",
    "solve",
    "solve_ik",
]

_LAZY = {
    "export_html": "hstraj.viz.animation",
    "InverseDynamics": "hstraj.kinematics.dynamics",
    "Payload": "hstraj.kinematics.payload",
    "solve_ik": "hstraj.kinematics.ik",
    "pose_from_xyz_rpy": "hstraj.kinematics.ik",
    "plan_joints": "hstraj.planner",
    "PlanResult": "hstraj.result",
    "solve": "hstraj.methods",
    "TimingProblem": "hstraj.timing.problem",
    "plan": "hstraj.planner",
    "plan_many": "hstraj.batch",
    "plot_profiles": "hstraj.viz.plotting",
    "Robot": "hstraj.kinematics.robot",
    "load_robot": "hstraj.kinematics.robot",
    "interpolate": "hstraj.spline.piecewise",
    "Trajectory": "hstraj.trajectory",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'hstraj' has no attribute '{name}'")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
