"""One call from a case to a planned minimum-time trajectory: `plan` and `plan_joints`.

Both are thin layers over `hstraj.TimingProblem` and `hstraj.solve`: `plan` loads the robot
and solves the inverse kinematics of a case, `plan_joints` builds the timing problem of
joint via points, and `solve` runs the method and makes the exact final check.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hstraj.checks import float_array
from hstraj.errors import CaseError, PlanningError
from hstraj.io.case import Case, load_case
from hstraj.methods import DEFAULT_MAX_EVALS, DEFAULT_METHOD, PAPER_SQP_START, solve
from hstraj.methods import METHODS as _REGISTRY
from hstraj.presets import resolve
from hstraj.result import PlanResult
from hstraj.spline.forms import FORMS
from hstraj.timing.constraints import Constraint
from hstraj.timing.limits import POSITION_TOL, Boundary, Limits
from hstraj.timing.problem import LIMIT_MODES, TimingProblem, eq14_lower_bounds
from hstraj.timing.torque import (
    InverseDynamicsFn,
    TorqueLimit,
    refuse_gravity_at_via_points,
    refuse_gravity_on_segments,
)

if TYPE_CHECKING:
    from hstraj.kinematics.robot import Robot

FloatArray = NDArray[np.float64]

__all__ = [
    "DEFAULT_LIMIT_MODE",
    "DEFAULT_MAX_EVALS",
    "DEFAULT_METHOD",
    "METHODS",
    "PAPER_SQP_START",
    "SPLINES",
    "PlanResult",
    "case_joint_via_points",
    "case_limits",
    "plan",
    "plan_joints",
]

_log = logging.getLogger(__name__)

#: The method names of the registry `hstraj.methods.METHODS`, default first.
METHODS = tuple(_REGISTRY)
#: What `plan` and the command line use when no limit mode is named (the evidence for this
#: and for `DEFAULT_METHOD` is in benchmarks/results/peers.md and table_v.md).
DEFAULT_LIMIT_MODE = "scaled"
#: Spline forms and their degrees (`hstraj.spline.forms`): "cubic" meets the boundary
#: velocities and accelerations (two extra knots), "cubic-paper" is the paper's cubic
#: (knots at the via points only: boundary velocities only).
SPLINES = {name: degree for name, (degree, _) in FORMS.items()}


def plan(
    case: Case | str | Path,
    *,
    spline: str | None = None,
    method: str | None = None,
    seed: int | None = None,
    limit_mode: str | None = None,
    max_evals: int = DEFAULT_MAX_EVALS,
    max_iter: int | None = None,
    stop_below: float | None = None,
    options: Any = None,
    upper: ArrayLike | None = None,
    x0: ArrayLike | None = None,
    robot: Robot | None = None,
    callback: Callable[[Any], None] | None = None,
    polish: bool = False,
    preset: str | None = None,
) -> PlanResult:
    """Plan the minimum-time trajectory of a case.

    Loads the robot, turns Cartesian via points into joint via points by inverse kinematics
    (one branch, warm-started from ``[ik] seed``), then calls `plan_joints`.

    Args:
        case: a `Case`, or the path of a TOML case file.
        spline: "quintic" (default) or "cubic".
        method: "tsqp" (default: hstraj's time-scaled SQP, see `hstraj.optimize.tsqp`), "nhs"
            (the paper's new HS), "ihs", "hs" or "sqp" (the paper's SQP baseline).
        seed: seed of the optimizer's random numbers (same seed, same result).
        limit_mode: "scaled" (default; time scaling, feasible by construction) or "penalty"
            (the intervals themselves; infeasible candidates penalised, hstraj's reading of
            the paper, which does not say how it treats them). Non rest-to-rest boundaries
            use "penalty".
        max_evals: budget of candidate evaluations (a cap).
        max_iter: improvisations NI of a harmony search, also the clock of the IHS schedule
            ("ihs", "nhs"); None: ``options.max_iter``, else what max_evals pays for at one
            evaluation per improvisation.
        stop_below: stop as soon as the best total time is below this [s] (Table V rule).
        options: the method's options (`hstraj.methods.METHODS[method].options`: `TSQPOptions`,
            `HarmonyOptions` (defaults: the paper's H=10, HMCR=0.95, PAR=0.35, bw=0.1) or
            `SQPOptions`); None for its defaults.
        upper: upper bounds of the intervals (n_via - 1,) [s]; None for the default.
        x0: start intervals (n_via - 1,) [s] (see `hstraj.solve`); None for each method's
            default (the paper's {2.0, ...} for SQP).
        robot: an already loaded robot for the case (skips loading it again).
        callback: called with the optimizer's intermediate result; raise StopIteration to stop.
        polish: after a harmony search ("nhs", "ihs", "hs") in "scaled" mode, refine its best
            timing with "tsqp" within the remaining budget.
        preset: "paper" for the paper's settings read literally (`hstraj.presets`,
            docs/paper-preset.md): method "nhs", quintic, "penalty", constant PAR/bw,
            feasibility-only line search, SQP from {2.0, ...}; arguments given explicitly win.

    Returns:
        The plan; ``feasible`` is the verdict of an exact final check.

    Raises:
        CaseError, RobotError, IKError, PlanningError: for bad input, naming the problem.
    """
    if not isinstance(case, Case):
        case = load_case(case)
    if robot is not None:
        from hstraj.kinematics.robot import Robot as _Robot

        if not isinstance(robot, _Robot):
            raise PlanningError(
                f"robot must be a hstraj.Robot (load_robot) or None, got {type(robot).__name__}"
            )
    if robot is None:
        from hstraj.kinematics.robot import load_robot

        robot = load_robot(
            case.robot.urdf,
            joint_names=case.robot.joint_names,
            base_frame=case.robot.base_frame,
            tip_frame=case.robot.tip_frame,
        )
    _log.debug("robot %s: plans %d joints (%s), tip %s in %s", robot.source, robot.n_joints,
               ", ".join(robot.joint_names), robot.tip_frame, robot.base_frame)
    check_joint_counts(case, robot)  # before the IK, which needs the seed's length right
    start = time.perf_counter()
    case = _in_robot_units(case, robot)
    q_via, ik_note = _case_via_points_and_note(case, robot)
    _log.debug("%d joint via points (%s, %.3f s)", q_via.shape[0],
               "inverse kinematics" if case.is_cartesian else "given", time.perf_counter() - start)
    limits = case_limits(case, robot)
    _check_within_range(q_via, limits, robot, case)
    inverse_dynamics = None
    if limits.torque is not None:
        from hstraj.kinematics.dynamics import InverseDynamics

        inverse_dynamics = InverseDynamics(robot, case.payload)
        if inverse_dynamics.inertia_note:
            ik_note = "; ".join(x for x in (ik_note, inverse_dynamics.inertia_note) if x)
    result = plan_joints(
        q_via,
        limits,
        spline=spline,
        boundary=case.boundary,
        method=method,
        seed=seed,
        limit_mode=limit_mode,
        max_evals=max_evals,
        max_iter=max_iter,
        stop_below=stop_below,
        options=options,
        upper=upper,
        x0=x0,
        joint_names=robot.joint_names,
        case_name=case.name,
        robot=robot,
        callback=callback,
        polish=polish,
        preset=preset,
        inverse_dynamics=inverse_dynamics,
    )
    if ik_note:
        result = replace(result, message=f"{result.message}; {ik_note}" if result.message
                         else ik_note)
    _log.debug("%s %s %s: T = %.6f s, feasible %s, %d evaluations, optimizer %.3f s",
               case.name, spline, result.method, result.total_time, result.feasible,
               result.evaluations, result.wall_time)
    return result


def _in_robot_units(case: Case, robot: Robot) -> Case:
    """The case with its prismatic joints' entries in metres (``angle_unit`` is for angles)."""
    kinds = getattr(robot, "joint_kinds", ())
    return case.with_linear_joints([k == "prismatic" for k in kinds])


def case_joint_via_points(case: Case, robot: Robot) -> FloatArray:
    """Joint via points of a case (n_via, n_joints) [rad or m]: given, or by inverse kinematics."""
    return _case_via_points_and_note(_in_robot_units(case, robot), robot)[0]


def _case_via_points_and_note(case: Case, robot: Robot) -> tuple[FloatArray, str]:
    """Joint via points of a case, and a note when the IK crosses a singularity ("" if not)."""
    n = robot.n_joints
    if case.via_q is not None:
        if case.via_q.shape[1] != n:
            raise CaseError(
                f"via points have {case.via_q.shape[1]} joint values but the robot plans {n} "
                f"joints ({', '.join(robot.joint_names)})",
                file=case.path,
                key="via_points",
            )
        return case.via_q, ""
    from hstraj.kinematics.ik import pose_from_xyz_rpy, solve_ik

    if case.via_xyz is None or case.via_rpy is None:
        raise CaseError("has no via points", file=case.path, key="via_points")
    pairs = zip(case.via_xyz, case.via_rpy, strict=True)
    poses = np.stack([pose_from_xyz_rpy(p, r) for p, r in pairs])
    seed = case.ik_seed
    if seed is None:
        seed = np.clip(np.zeros(n), robot.lower, robot.upper)
    elif seed.shape[0] != n:
        raise CaseError(
            f"has {seed.shape[0]} entries but the robot plans {n} joints", file=case.path,
            key="ik.seed",
        )
    ik = solve_ik(robot, poses, seed)
    crossed = [int(i) for i in np.flatnonzero(ik.singularity_crossed)]
    note = ""
    if crossed:
        # Not an error: the poses are reached; but the arm passes a singularity (a wrist
        # flip or an elbow/shoulder swap) on the way, which a user should know about.
        note = (
            "IK: a singularity is crossed on the way to via point(s) "
            f"{', '.join(map(str, crossed))} (sign change of det J: wrist flip or elbow swap); "
            "check the path, or add via points"
        )
    return np.asarray(ik.q), note


def check_joint_counts(case: Case, robot: Robot) -> None:
    """Check every per-joint vector of a case against the joints the robot plans.

    Raises:
        CaseError: naming the vector(s) whose length is not ``robot.n_joints``.
    """
    n = robot.n_joints
    b = case.boundary
    vectors = [
        ("limits.velocity", case.velocity),
        ("limits.acceleration", case.acceleration),
        ("limits.jerk", case.jerk),
        ("robot.joint_limits.lower", case.robot.position_lower),
        ("robot.joint_limits.upper", case.robot.position_upper),
        ("robot.joint_limits.max_velocity", case.robot.max_velocity),
        ("ik.seed", case.ik_seed),
    ]
    if b is not None:
        vectors += [(f"boundary.{k}", getattr(b, k)) for k in (
            "start_velocity", "end_velocity", "start_acceleration", "end_acceleration")]
    if case.via_q is not None:
        vectors.append(("via_points[].q", case.via_q[0]))
    bad = [(key, vec.shape[0]) for key, vec in vectors if vec is not None and vec.shape[0] != n]
    if bad:
        others = "".join(f"; {key} has {count}" for key, count in bad[1:])
        raise CaseError(
            f"has {bad[0][1]} entries but the robot plans {n} joints "
            f"({', '.join(robot.joint_names)}){others}; give one entry per planned joint",
            file=case.path,
            key=bad[0][0],
        )


def case_limits(case: Case, robot: Robot) -> Limits:
    """The limits a case plans against: the case's, else the URDF's (position, velocity)."""
    case = _in_robot_units(case, robot)
    check_joint_counts(case, robot)
    velocity = case.velocity
    if velocity is None:
        velocity = case.robot.max_velocity if case.robot.max_velocity is not None else None
    if velocity is None:
        velocity = robot.velocity_limit
        if not np.all(np.isfinite(velocity) & (velocity > 0)):
            raise CaseError(
                "the URDF gives no usable velocity limit for some joints; set limits.velocity",
                file=case.path,
                key="limits.velocity",
            )
    lower = case.robot.position_lower if case.robot.position_lower is not None else robot.lower
    upper = case.robot.position_upper if case.robot.position_upper is not None else robot.upper
    return Limits(velocity, case.acceleration, case.jerk, lower, upper, _case_torque(case, robot))


def _case_torque(case: Case, robot: Robot) -> FloatArray | None:
    """``[limits] torque`` of a case: as given, or the URDF's effort limits for "urdf"."""
    if case.torque is None:
        return None
    n = robot.n_joints
    if isinstance(case.torque, str):
        effort = np.asarray(robot.model.effortLimit, dtype=float)[robot.velocity_indices]
        bad = [robot.joint_names[j] for j in np.flatnonzero(~(effort > 0))]
        if bad:
            raise CaseError(
                f'"urdf" but the URDF gives no effort limit for {", ".join(bad)}; give the '
                "limits as a list [N m or N]",
                file=case.path,
                key="limits.torque",
            )
        return effort
    if case.torque.shape[0] != n:
        raise CaseError(
            f"has {case.torque.shape[0]} entries but the robot plans {n} joints "
            f"({', '.join(robot.joint_names)})",
            file=case.path,
            key="limits.torque",
        )
    return case.torque


def _check_plan_arguments(limits: Any, boundary: Any, joint_names: Any) -> None:
    """Type checks of `plan_joints` arguments (values are checked where they are used)."""
    if not isinstance(limits, Limits) and not (
        isinstance(limits, (list, tuple)) and limits
        and all(isinstance(c, Constraint) for c in limits)
    ):
        raise PlanningError(
            f"limits must be a hstraj.Limits or a list of constraints, got "
            f"{type(limits).__name__}"
        )
    if boundary is not None and not isinstance(boundary, Boundary):
        raise PlanningError(
            f"boundary must be a hstraj.Boundary or None, got {type(boundary).__name__}"
        )
    if joint_names is not None and (
        isinstance(joint_names, str) or not isinstance(joint_names, (list, tuple))
        or not all(isinstance(n, str) for n in joint_names)
    ):
        raise PlanningError(
            f"joint_names must be a list of strings or None, got {joint_names!r}"
        )


def shortest_duration(q_via: ArrayLike, limits: Limits, boundary: Boundary | None = None
                      ) -> float:
    """A lower bound of the total time T [s] of any plan through ``q_via`` within ``limits``.

    The sum of the Eq. (14) interval bounds (each segment's largest joint move over its
    velocity limit) and, from rest (``boundary`` None or at rest), the time to reach each
    joint's farthest via point from the start with the acceleration and jerk limits
    (``sqrt(2 D / a)`` and ``cbrt(6 D / j)``). Cheap: it lets a caller check what depends on
    T (the number of samples of an export) before planning.

    Args:
        q_via: joint via points (n_via, n_joints) [rad].
        limits: the limits.
        boundary: boundary conditions; None for rest to rest.
    """
    q = np.asarray(q_via, dtype=float)
    bound = float(eq14_lower_bounds(q, limits.velocity).sum())
    if boundary is None or boundary.is_rest:
        reach = np.abs(q - q[0]).max(axis=0)  # farthest excursion of each joint from rest
        bound = max(bound, float(np.max(np.sqrt(2.0 * reach / limits.acceleration))),
                    float(np.max(np.cbrt(6.0 * reach / limits.jerk))))
    return bound


def joint_value_text(value: float, kind: str) -> str:
    """A joint position for a message: degrees, or metres for a prismatic joint."""
    if kind == "prismatic":
        return f"{value:.6g} m"
    return f"{np.degrees(value):.4f} deg"


def _check_within_range(q_via: FloatArray, limits: Limits, robot: Robot, case: Case) -> None:
    lo, hi = limits.position_lower, limits.position_upper
    names = robot.joint_names
    kinds = tuple(getattr(robot, "joint_kinds", ())) or ("revolute",) * len(names)
    for i, q in enumerate(q_via):
        bad = np.zeros(q.shape, bool)
        if lo is not None:
            bad |= q < lo - POSITION_TOL
        if hi is not None:
            bad |= q > hi + POSITION_TOL
        if np.any(bad):
            j = int(np.flatnonzero(bad)[0])
            low = lo[j] if lo is not None else -np.inf
            high = hi[j] if hi is not None else np.inf
            raise CaseError(
                f"via point {i} puts joint '{names[j]}' at {joint_value_text(q[j], kinds[j])}, "
                f"outside its range [{joint_value_text(low, kinds[j])}, "
                f"{joint_value_text(high, kinds[j])}]",
                file=case.path,
                key=f"via_points[{i}]",
            )


def plan_joints(
    q_via: ArrayLike,
    limits: Limits | Sequence[Constraint],
    *,
    spline: str | None = None,
    boundary: Boundary | None = None,
    method: str | None = None,
    seed: int | None = None,
    limit_mode: str | None = None,
    max_evals: int = DEFAULT_MAX_EVALS,
    max_iter: int | None = None,
    stop_below: float | None = None,
    options: Any = None,
    upper: ArrayLike | None = None,
    x0: ArrayLike | None = None,
    joint_names: Sequence[str] | None = None,
    case_name: str = "joints",
    robot: Robot | None = None,
    callback: Callable[[Any], None] | None = None,
    polish: bool = False,
    preset: str | None = None,
    inverse_dynamics: InverseDynamicsFn | None = None,
) -> PlanResult:
    """Plan the minimum-time timing of joint via points (no robot model needed).

    Builds the `TimingProblem` and calls `hstraj.solve`. A boundary that is not rest to rest
    plans in "penalty" mode (time scaling needs rest-to-rest ends).

    Args:
        q_via: joint via points (n_via, n_joints) [rad].
        limits: joint limits, or a list of constraints (built-in or your own).
        spline: as in `plan`.
        boundary: boundary velocities/accelerations; None for rest to rest.
        method: as in `plan`.
        seed: as in `plan`.
        limit_mode: as in `plan`.
        max_evals: as in `plan`.
        max_iter: as in `plan`.
        stop_below: as in `plan`.
        options: as in `plan`.
        upper: as in `plan`.
        x0: as in `plan`.
        callback: as in `plan`.
        polish: as in `plan`.
        preset: as in `plan`.
        joint_names: names of the joints (default joint_1 ... joint_n).
        case_name: label of the result.
        robot: the robot, kept in the result for animation.
        inverse_dynamics: ``inv_dyn(q, qd, qdd) -> tau`` on arrays (N, n_joints) (e.g.
            `hstraj.InverseDynamics`), needed when ``limits.torque`` is set: the plan then
            keeps the torques within it (`hstraj.timing.torque.TorqueLimit`).

    Returns:
        The plan.

    Raises:
        PlanningError: bad options; gravity alone above a torque limit at a via point, or
            on a segment for every timing tried (no timing can fix that).
        LimitError: torque limits without inverse dynamics.
    """
    cfg = resolve(preset, method=method, spline=spline, limit_mode=limit_mode,
                  default_method=DEFAULT_METHOD, default_spline="quintic",
                  default_limit_mode=DEFAULT_LIMIT_MODE)
    method, spline, limit_mode = cfg.method, cfg.spline, cfg.limit_mode
    if not isinstance(spline, str) or spline not in SPLINES:
        raise PlanningError(f"spline must be one of {sorted(SPLINES)}, got {spline!r}")
    if not isinstance(method, str) or method not in METHODS:
        raise PlanningError(f"method must be one of {METHODS}, got {method!r}")
    if not isinstance(limit_mode, str) or limit_mode not in LIMIT_MODES:
        raise PlanningError(f"limit_mode must be one of {LIMIT_MODES}, got {limit_mode!r}")
    q = float_array(q_via, "q_via", PlanningError)
    if q.ndim != 2 or q.shape[0] < 2:
        raise PlanningError(f"q_via must have shape (n_via >= 2, n_joints), got {q.shape}")
    _check_plan_arguments(limits, boundary, joint_names)
    if upper is not None:
        upper = float_array(upper, "upper", PlanningError, ndim=1)
    if boundary is not None and boundary.is_rest:
        # All zero. Not "at rest in what the form honours": the paper's cubic must see (and
        # refuse) non-zero end accelerations it cannot meet, not have them dropped.
        boundary = None
    if boundary is not None and limit_mode == "scaled":
        limit_mode = "penalty"  # time scaling needs rest-to-rest boundaries
    constraints: Limits | Sequence[Constraint] = limits
    if isinstance(limits, Limits) and limits.torque is not None:
        constraints = limits.constraints(inverse_dynamics)
    torque = next((c for c in constraints if isinstance(c, TorqueLimit)), None) if not (
        isinstance(constraints, Limits)) else None
    if torque is not None:
        refuse_gravity_at_via_points(q, torque, joint_names)
    degree, extra_knots = FORMS[spline]
    try:
        problem = TimingProblem(
            q, constraints, degree, boundary, limit_mode=limit_mode, upper=upper,
            joint_names=joint_names, extra_knots=extra_knots,
        )
    except PlanningError:
        if torque is not None:  # no feasible timing found: is gravity why?
            shape = None
            if isinstance(limits, Limits):  # the start shape the problem tried first
                shape = np.maximum(eq14_lower_bounds(q, limits.velocity), 1e-3)
            refuse_gravity_on_segments(q, SPLINES[spline], boundary, torque, joint_names, shape)
        raise
    result = solve(
        problem, method, options=options, seed=seed, max_evals=max_evals, max_iter=max_iter,
        stop_below=stop_below, x0=x0, callback=callback, polish=polish, preset=preset,
    )
    kept = limits if isinstance(limits, Limits) else result.limits
    return replace(result, case_name=case_name, robot=robot, limits=kept)
