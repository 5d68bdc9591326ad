"""Case files' units: ``angle_unit`` converts angles only, never a prismatic joint's metres.

The case parser cannot know which joints are prismatic (the URDF says), so it converts every
per-joint entry and keeps the entries as written (`Case.file_values`); once the robot is
loaded, `with_linear_joints` puts the prismatic joints' entries back to the file's values.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from hstraj.timing.limits import Boundary

if TYPE_CHECKING:
    from hstraj.io.case import Case

FloatArray = NDArray[np.float64]

__all__ = ["with_linear_joints"]


def with_linear_joints(case: Case, linear: Sequence[bool]) -> Case:
    """This case with the entries of prismatic joints taken as written, in metres.

    ``angle_unit`` applies to angles only. The parser cannot know which joints are
    prismatic (the URDF says), so it converts every per-joint entry; once the robot
    is known, this puts the prismatic joints' entries (via points, limits, boundary,
    IK seed, position overrides) back to the file's values [m, m/s, m/s^2, m/s^3].
    Idempotent; a case in radians, or without prismatic joints, is returned as it is.

    Args:
        case: the case as parsed.
        linear: one flag per planned joint, True for a prismatic joint.
    """
    mask = np.asarray(linear, dtype=bool).reshape(-1)
    if case.angle_unit != "deg" or not mask.any() or not case.file_values:
        return case

    def fix(vec: FloatArray | None, key: str) -> FloatArray | None:
        raw = case.file_values.get(key)
        if vec is None or raw is None or raw.shape != vec.shape or vec.ndim != 1:
            return vec
        if raw.shape != mask.shape:
            return vec  # another number of joints: the planner reports the mismatch
        out = np.array(vec, dtype=float)
        out[mask] = raw[mask]
        return out

    via_q = case.via_q
    if via_q is not None:
        rows = [fix(row, f"via_points[{i}].q") for i, row in enumerate(via_q)]
        via_q = np.array(rows, dtype=float)
    boundary = case.boundary
    if boundary is not None:
        keys = ("start_velocity", "end_velocity", "start_acceleration", "end_acceleration")
        fixed = [fix(getattr(boundary, k), f"boundary.{k}") for k in keys]
        boundary = Boundary(*(v if v is not None else getattr(boundary, k)
                              for v, k in zip(fixed, keys, strict=True)))
    robot = replace(
        case.robot,
        position_lower=fix(case.robot.position_lower, "robot.joint_limits.lower"),
        position_upper=fix(case.robot.position_upper, "robot.joint_limits.upper"),
        max_velocity=fix(case.robot.max_velocity, "robot.joint_limits.max_velocity"),
    )
    acceleration = fix(case.acceleration, "limits.acceleration")
    jerk = fix(case.jerk, "limits.jerk")
    return replace(
        case,
        robot=robot,
        velocity=fix(case.velocity, "limits.velocity"),
        acceleration=case.acceleration if acceleration is None else acceleration,
        jerk=case.jerk if jerk is None else jerk,
        boundary=boundary,
        ik_seed=fix(case.ik_seed, "ik.seed"),
        via_q=via_q,
        file_values={},  # done: a second call changes nothing
    )
