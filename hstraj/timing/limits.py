"""Kinematic limits and boundary conditions of a planning problem (radians inside).

`Limits` is the case file's view of the constraints: `Limits.constraints()` gives the
built-in constraint objects of `hstraj.timing.constraints` that the timing problem uses.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hstraj.checks import float_array
from hstraj.errors import LimitError
from hstraj.timing.constraints import (
    POSITION_TOL as POSITION_TOL,  # re-exported: the position tolerance of the limits
)
from hstraj.timing.constraints import (
    AccelerationLimit,
    Constraint,
    JerkLimit,
    PositionRange,
    VelocityLimit,
)
from hstraj.timing.torque import InverseDynamicsFn, TorqueLimit

FloatArray = NDArray[np.float64]


def _vector(value: ArrayLike, name: str, n: int | None, *, positive: bool) -> FloatArray:
    """A read-only (n,) copy of ``value``; `LimitError` naming ``name`` if it is not one."""
    arr = float_array(value, name, LimitError, finite=False)
    if arr.ndim != 1 or (n is not None and arr.shape[0] != n):
        want = f"({n},)" if n is not None else "a 1-D list"
        raise LimitError(f"{name} must have shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise LimitError(f"{name} must hold finite numbers (no NaN or inf)")
    if positive and not np.all(arr > 0):
        bad = [int(i) for i in np.flatnonzero(~(arr > 0))]
        raise LimitError(f"{name} must be > 0 for every joint; joints {bad} are not")
    arr = arr.copy()
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class Limits:
    """Per-joint limits of the planned joints.

    Attributes:
        velocity: max |velocity| (n_joints,) [rad/s].
        acceleration: max |acceleration| (n_joints,) [rad/s^2].
        jerk: max |jerk| (n_joints,) [rad/s^3].
        position_lower: lower joint bound (n_joints,) [rad], or None for unbounded.
        position_upper: upper joint bound (n_joints,) [rad], or None for unbounded.
        torque: max |torque| (n_joints,) [N m] (revolute) or [N] (prismatic), > 0 (``inf``:
            unlimited), or None for no torque limit. Planning against it needs the robot's
            inverse dynamics (`hstraj.plan` builds it from the case's robot and payload).
    """

    velocity: FloatArray
    acceleration: FloatArray
    jerk: FloatArray
    position_lower: FloatArray | None = None
    position_upper: FloatArray | None = None
    torque: FloatArray | None = None

    def __post_init__(self) -> None:
        velocity = _vector(self.velocity, "velocity", None, positive=True)
        n = int(velocity.shape[0])
        object.__setattr__(self, "velocity", velocity)
        for name in ("acceleration", "jerk"):
            object.__setattr__(self, name, _vector(getattr(self, name), name, n, positive=True))
        for name in ("position_lower", "position_upper"):
            value = getattr(self, name)
            if value is not None:
                arr = float_array(value, name, LimitError, finite=False)
                if arr.shape != (n,) or np.any(np.isnan(arr)):
                    raise LimitError(f"{name} must have shape ({n},) without NaN")
                arr = arr.copy()
                arr.setflags(write=False)
                object.__setattr__(self, name, arr)
        if self.torque is not None:
            tq = np.array(self.torque, dtype=float)
            if tq.shape != (n,) or np.any(np.isnan(tq)) or not np.all(tq > 0):
                raise LimitError(
                    f"torque must have shape ({n},) with every entry > 0 [N m or N] (inf: "
                    f"unlimited), got {self.torque!r}"
                )
            tq.setflags(write=False)
            object.__setattr__(self, "torque", tq)
        lo, hi = self.position_lower, self.position_upper
        if lo is not None and hi is not None and np.any(lo > hi):
            bad = [int(i) for i in np.flatnonzero(lo > hi)]
            raise LimitError(f"lower position limit above upper for joints {bad}")

    @property
    def n_joints(self) -> int:
        """Number of joints these limits apply to."""
        return int(self.velocity.shape[0])

    def constraints(self, inverse_dynamics: InverseDynamicsFn | None = None) -> list[Constraint]:
        """The built-in constraints these limits stand for.

        Args:
            inverse_dynamics: ``inv_dyn(q, qd, qdd) -> tau`` on arrays (N, n_joints) (e.g.
                `hstraj.InverseDynamics`); needed when ``torque`` is set.

        Returns:
            `VelocityLimit`, `AccelerationLimit`, `JerkLimit`, then `PositionRange` when a
            position bound is given, then `TorqueLimit` when ``torque`` is.

        Raises:
            LimitError: torque limits without inverse dynamics.
        """
        out: list[Constraint] = [
            VelocityLimit(self.velocity),
            AccelerationLimit(self.acceleration),
            JerkLimit(self.jerk),
        ]
        if self.position_lower is not None or self.position_upper is not None:
            out.append(PositionRange(self.position_lower, self.position_upper))
        if self.torque is not None:
            if inverse_dynamics is None:
                raise LimitError(
                    "torque limits need the robot's inverse dynamics: pass inverse_dynamics="
                    "hstraj.InverseDynamics(robot, payload) to plan_joints, or plan a case file"
                )
            out.append(TorqueLimit(inverse_dynamics, self.torque))
        return out


@dataclass(frozen=True)
class Boundary:
    """Start and end velocity and acceleration of every joint (Eq. 9).

    Cubic splines use the velocities only; quintic splines use all four.

    Attributes:
        start_velocity: (n_joints,) [rad/s].
        end_velocity: (n_joints,) [rad/s].
        start_acceleration: (n_joints,) [rad/s^2].
        end_acceleration: (n_joints,) [rad/s^2].
    """

    start_velocity: FloatArray
    end_velocity: FloatArray
    # None (the default) becomes zeros in __post_init__.
    start_acceleration: FloatArray = None  # type: ignore[assignment]
    end_acceleration: FloatArray = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        start = _vector(self.start_velocity, "start_velocity", None, positive=False)
        n = int(start.shape[0])
        for name in ("start_acceleration", "end_acceleration"):
            if getattr(self, name) is None:
                object.__setattr__(self, name, np.zeros(n))
        for name in ("start_velocity", "end_velocity", "start_acceleration", "end_acceleration"):
            object.__setattr__(self, name, _vector(getattr(self, name), name, n, positive=False))

    @classmethod
    def rest(cls, n_joints: int) -> Boundary:
        """Rest-to-rest boundary: zero velocity and acceleration at both ends."""
        zeros = np.zeros(n_joints)
        return cls(zeros, zeros, zeros, zeros)

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return int(self.start_velocity.shape[0])

    def is_rest_for(self, honoured: Iterable[str]) -> bool:
        """True when every honoured quantity ("velocity", "acceleration") is zero at both ends.

        A spline form that honours only the end velocities (the paper's cubic) is at rest
        when they are zero, whatever accelerations the boundary states.
        """
        names = set(honoured)
        unknown = names - {"velocity", "acceleration"}
        if unknown:
            raise LimitError(
                f"unknown boundary quantities {sorted(unknown)}; use \"velocity\", \"acceleration\""
            )
        return not any(
            np.any(getattr(self, f"{end}_{name}")) for name in names for end in ("start", "end")
        )

    @property
    def is_rest(self) -> bool:
        """True when every boundary velocity and acceleration is zero."""
        return bool(
            not np.any(self.start_velocity)
            and not np.any(self.end_velocity)
            and not np.any(self.start_acceleration)
            and not np.any(self.end_acceleration)
        )
