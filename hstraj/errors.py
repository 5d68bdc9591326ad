"""Exceptions of hstraj: one base class, subclasses that carry data and say what to fix."""

from __future__ import annotations

from collections.abc import Sequence


class HstrajError(Exception):
    """Base class of every error hstraj raises on purpose."""


class CaseError(HstrajError, ValueError):
    """A case file (or case data) is malformed.

    Attributes:
        file: path of the case file, or None for in-memory data.
        key: dotted key of the offending entry (e.g. ``limits.velocity``), or None.
        problem: what is wrong and how to fix it.
    """

    def __init__(self, problem: str, *, file: object = None, key: str | None = None) -> None:
        self.file = None if file is None else str(file)
        self.key = key
        self.problem = problem
        where = ", ".join(
            part for part in (self.file, f"key '{key}'" if key else None) if part is not None
        )
        super().__init__(f"{where}: {problem}" if where else problem)


class RobotError(HstrajError):
    """A robot cannot be loaded or used as asked (bad URDF, unknown robot name, ...)."""


class JointNotFound(RobotError, KeyError):
    """A joint name is not in the robot model; lists the joints that exist."""

    def __init__(self, name: str, available: Sequence[str]) -> None:
        self.name = name
        self.available = list(available)
        super().__init__(
            f"joint '{name}' is not in the robot; its joints are: {', '.join(self.available)}"
        )

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class FrameNotFound(RobotError, KeyError):
    """A frame name is not in the robot model; lists the frames that exist."""

    def __init__(self, name: str, available: Sequence[str]) -> None:
        self.name = name
        self.available = list(available)
        super().__init__(
            f"frame '{name}' is not in the robot; its frames are: {', '.join(self.available)}"
        )

    def __str__(self) -> str:
        return str(self.args[0])


class IKError(HstrajError):
    """Inverse kinematics failed for one via point.

    Attributes:
        index: index of the via point (0-based).
        position_error: remaining position error [m].
        orientation_error: remaining orientation error [rad].
    """

    def __init__(
        self, message: str, *, index: int, position_error: float, orientation_error: float
    ) -> None:
        self.index = index
        self.position_error = position_error
        self.orientation_error = orientation_error
        super().__init__(message)


class SplineError(HstrajError, ValueError):
    """A spline cannot be built from the given data (bad shapes, ill-conditioned system)."""


class ArgumentError(HstrajError, ValueError):
    """A function or class of hstraj was called with an argument it cannot use.

    Shape, range, type or unit problems of values passed from code (a sample rate <= 0, a
    time outside the trajectory, joint names that do not match); the message names the
    argument and what it must be.
    """


class LimitError(ArgumentError):
    """Limits or constraints built from code with bad values (shape, sign, NaN, order)."""


class PlanningError(HstrajError):
    """Planning was asked with options that cannot work (unknown method, bad budget, ...)."""


class BudgetError(PlanningError, ArgumentError):
    """An evaluation budget ``max_evals`` below the least a method must spend.

    ``max_evals`` caps every evaluation of a plan, the problem's set-up included, so a
    budget smaller than that set-up plus the method's own minimum is refused, not overspent.

    Attributes:
        max_evals: the budget given.
        minimum: the smallest budget the method takes on this problem.
    """

    def __init__(self, message: str, *, max_evals: int, minimum: int) -> None:
        self.max_evals = max_evals
        self.minimum = minimum
        super().__init__(message)


class OutputError(HstrajError):
    """An output (CSV, JSON, plot, HTML) cannot be written."""


class TrajectoryError(ArgumentError):
    """A trajectory is evaluated, sampled or exported with arguments that do not fit it.

    For example a time before 0, or past the end of a trajectory that does not end at rest;
    a sample rate that is not a positive number; efforts of the wrong shape.
    """
