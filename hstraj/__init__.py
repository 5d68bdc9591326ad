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

import sys


def _command_line(argv: list[str], orig_argv: list[str]) -> bool:
    """Whether this import is `python -m hstraj`'s or the `hstraj` script's, not a library's.

    ``python -m`` sets argv[0] to "-m" while it imports the package, whichever the module
    (``python -m mytool`` importing hstraj too): orig_argv says which.
    """
    first = (argv[:1] or [""])[0]
    if first == "-m":
        pairs = zip(orig_argv, orig_argv[1:], strict=False)
        return "-mhstraj" in orig_argv or any(a == "-m" and b == "hstraj" for a, b in pairs)
    return first.replace("\\", "/").rsplit("/", 1)[-1] == "hstraj"


_COMMAND_LINE = _command_line(sys.argv, list(getattr(sys, "orig_argv", [])))

# `python -m hstraj` and the `hstraj` script run this file before any line of the command
# line: an interrupt here is the command line's one line too (a library import re-raises).
try:
    #: Command line only: set when an interrupt came while hstraj loaded and Python ignored it
    #: (raised inside importlib's module-lock callback: "Exception ignored in ..."); the
    #: command line's `main` then stops as interrupted (`_note_ignored_interrupts`).
    _INTERRUPTED_WHILE_LOADING: list[bool] = []

    def _note_ignored_interrupts() -> None:
        fallback = sys.unraisablehook

        def hook(unraisable: sys.UnraisableHookArgs) -> None:
            if isinstance(unraisable.exc_value, KeyboardInterrupt):
                _INTERRUPTED_WHILE_LOADING.append(True)
                return
            fallback(unraisable)

        sys.unraisablehook = hook

    if _COMMAND_LINE:
        _note_ignored_interrupts()

    import logging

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

    # The library logs to "hstraj.*" and leaves the handlers to the application (hstraj.logs).
    logging.getLogger("hstraj").addHandler(logging.NullHandler())
except KeyboardInterrupt:  # pragma: no cover - depends on when the signal lands
    if _COMMAND_LINE:
        sys.stderr.write("hstraj: interrupted; no partial file was left behind\n")
        raise SystemExit(130) from None
    raise

# Not typing.TYPE_CHECKING: importing typing costs milliseconds of start-up during which an
# interrupt would escape the command line's clean-error path (mypy knows this name).
TYPE_CHECKING = False
if TYPE_CHECKING:
    from typing import Any

    from hstraj.batch import plan_many
    from hstraj.io.case import Case, bundled_case_path, bundled_robot_path, load_case
    from hstraj.kinematics.dynamics import InverseDynamics
    from hstraj.kinematics.ik import pose_from_xyz_rpy, solve_ik
    from hstraj.kinematics.payload import Payload
    from hstraj.kinematics.robot import Robot, load_robot
    from hstraj.methods import solve
    from hstraj.planner import plan, plan_joints
    from hstraj.result import PlanResult
    from hstraj.spline.piecewise import interpolate
    from hstraj.timing.constraints import (
        AccelerationLimit,
        Constraint,
        JerkLimit,
        PositionRange,
        SegmentBatch,
        VelocityLimit,
    )
    from hstraj.timing.limits import Boundary, Limits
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

# Everything but the exceptions loads on first use (even numpy): `import hstraj` and the
# command line's start-up stay within the standard library, inside its clean-error path.
_LAZY = {
    "Case": "hstraj.io.case",
    "bundled_case_path": "hstraj.io.case",
    "bundled_robot_path": "hstraj.io.case",
    "load_case": "hstraj.io.case",
    "Boundary": "hstraj.timing.limits",
    "Limits": "hstraj.timing.limits",
    "AccelerationLimit": "hstraj.timing.constraints",
    "Constraint": "hstraj.timing.constraints",
    "JerkLimit": "hstraj.timing.constraints",
    "PositionRange": "hstraj.timing.constraints",
    "SegmentBatch": "hstraj.timing.constraints",
    "VelocityLimit": "hstraj.timing.constraints",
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
    import importlib

    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
