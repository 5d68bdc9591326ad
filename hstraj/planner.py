"""One call from a case to a planned minimum-time trajectory: `plan` and `plan_joints`."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hstraj.errors import CaseError, PlanningError, SplineError
from hstraj.io.case import Case, load_case
from hstraj.optimize.base import History
from hstraj.optimize.harmony import HarmonyOptions, harmony_search
from hstraj.optimize.sqp import sqp
from hstraj.optimize.tsqp import time_scaled_sqp
from hstraj.spline.peaks import time_scale
from hstraj.spline.piecewise import interpolate
from hstraj.timing.limits import Boundary, Limits
from hstraj.timing.problem import LIMIT_MODES, RATIO_TOL, SCALE_MARGIN, TimingProblem
from hstraj.trajectory import Trajectory

if TYPE_CHECKING:
    from hstraj.kinematics.robot import Robot

FloatArray = NDArray[np.float64]

#: "tsqp": hstraj's time-scaled SQP (fast, local; `hstraj.optimize.tsqp`); "nhs": the paper's
#: new HS; "ihs": improved HS (Mahdavi et al. 2007); "hs": original HS (Geem et al. 2001);
#: "sqp": the paper's SQP baseline (SLSQP from {2.0, ...}).
METHODS = ("tsqp", "nhs", "ihs", "hs", "sqp")
#: What `plan` and the command line use when no method / limit mode is named (the evidence
#: for both choices is in benchmarks/results/peers.md and table_v.md).
DEFAULT_METHOD = "tsqp"
DEFAULT_LIMIT_MODE = "scaled"
SPLINES = {"cubic": 3, "quintic": 5}
#: The paper's SQP start (section 5): every interval 2.0 s.
PAPER_SQP_START = 2.0
DEFAULT_MAX_EVALS = 20_000


@dataclass(frozen=True)
class PlanResult:
    """A planned trajectory and how it was found.

    Attributes:
        case_name: name of the case planned.
        spline: "cubic" or "quintic".
        method: "nhs", "ihs", "hs" or "sqp".
        seed: the seed given (None: not seeded).
        limit_mode: "scaled" or "penalty".
        trajectory: the planned trajectory.
        intervals: interval durations (n_via - 1,) [s].
        via_times: times of the via points (n_via,) [s].
        total_time: T = sum(intervals) [s].
        peak_ratio: exact max |x| / limit per joint (n_joints,), for keys velocity,
            acceleration, jerk.
        position_range: exact min and max position of every joint (n_joints, 2) [rad].
        feasible: True when the exact final check finds every limit met.
        evaluations: candidate evaluations the optimizer spent.
        wall_time: optimizer wall time [s].
        history: convergence history (evaluations, best T so far, wall time).
        joint_names: planned joints.
        joint_via_points: via points in joint space (n_via, n_joints) [rad].
        limits: the limits planned against.
        lower_bounds: Eq. (14) lower bounds of the intervals (n_via - 1,) [s].
        robot: the robot, when the plan came from a case (for animation), else None.
        message: the optimizer's closing message.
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
    limits: Limits
    lower_bounds: FloatArray
    robot: Robot | None = field(default=None, repr=False)
    message: str = ""

    def to_dict(self) -> dict[str, Any]:
        """The result as JSON-ready data (radians and seconds), the ``result.json`` schema."""
        from hstraj._version import __version__

        lim = self.limits

        def opt(a: FloatArray | None) -> list[float] | None:
            return None if a is None else [float(x) for x in a]

        return {
            "hstraj_version": __version__,
            "case": self.case_name,
            "spline": self.spline,
            "method": self.method,
            "seed": self.seed,
            "limit_mode": self.limit_mode,
            "total_time": self.total_time,
            "intervals": [float(x) for x in self.intervals],
            "via_times": [float(x) for x in self.via_times],
            "joint_names": list(self.joint_names),
            "joint_via_points": [[float(x) for x in row] for row in self.joint_via_points],
            "peak_ratio": {k: [float(x) for x in v] for k, v in self.peak_ratio.items()},
            "position_range": [[float(lo), float(hi)] for lo, hi in self.position_range],
            "limits": {
                "velocity": opt(lim.velocity),
                "acceleration": opt(lim.acceleration),
                "jerk": opt(lim.jerk),
                "position_lower": opt(lim.position_lower),
                "position_upper": opt(lim.position_upper),
            },
            "lower_bounds": [float(x) for x in self.lower_bounds],
            "evaluations": self.evaluations,
            "optimizer_wall_time": self.wall_time,
            "feasible": self.feasible,
            "message": self.message,
            "history": {
                "evaluations": [int(x) for x in self.history.evaluations],
                "best": [float(x) for x in self.history.best],
                "wall_time": [float(x) for x in self.history.wall_time],
            },
            "trajectory": self.trajectory.to_dict(),
            "units": {"angle": "rad", "time": "s"},
        }

    def summary(self) -> str:
        """A few human-readable lines: T, intervals, peak ratios."""
        lines = [
            f"{self.case_name}: {self.spline} spline, {self.method} ({self.limit_mode}), "
            f"T = {self.total_time:.5f} s, {'feasible' if self.feasible else 'INFEASIBLE'}",
            "intervals [s]: " + ", ".join(f"{x:.5f}" for x in self.intervals),
        ]
        for key in ("velocity", "acceleration", "jerk"):
            vals = ", ".join(f"{x:.3f}" for x in self.peak_ratio[key])
            lines.append(f"peak/limit {key:<12}: {vals}")
        lines.append(f"{self.evaluations} evaluations in {self.wall_time:.2f} s")
        return "\n".join(lines)


def plan(
    case: Case | str | Path,
    *,
    spline: str = "quintic",
    method: str = DEFAULT_METHOD,
    seed: int | None = None,
    limit_mode: str = DEFAULT_LIMIT_MODE,
    max_evals: int = DEFAULT_MAX_EVALS,
    stop_below: float | None = None,
    options: HarmonyOptions | None = None,
    upper: ArrayLike | None = None,
    x0: ArrayLike | None = None,
    robot: Robot | None = None,
    callback: Callable[[Any], None] | None = None,
    polish: bool = False,
) -> PlanResult:
    """Plan the minimum-time trajectory of a case.

    Loads the robot, turns Cartesian via points into joint via points by inverse kinematics
    (one branch, warm-started from ``[ik] seed``), then calls `plan_joints`.

    Args:
        case: a `Case`, or the path of a TOML case file.
        spline: "quintic" or "cubic".
        method: "tsqp" (default: hstraj's time-scaled SQP, see `hstraj.optimize.tsqp`), "nhs" (the
            paper's new HS), "ihs", "hs" or "sqp" (the paper's SQP baseline).
        seed: seed of the optimizer's random numbers (same seed, same result).
        limit_mode: "scaled" (default; time scaling, feasible by construction) or "penalty"
            (the paper's: infeasible candidates rank below feasible ones). Non rest-to-rest
            boundaries use "penalty".
        max_evals: budget of candidate evaluations.
        stop_below: stop as soon as the best total time is below this [s] (Table V rule).
        options: harmony-search options (defaults: the paper's H=10, HMCR=0.95, PAR=0.35,
            bw=0.1).
        upper: upper bounds of the intervals (n_via - 1,) [s]; None for the default.
        x0: start of SQP (n_via - 1,) [s]; None for the paper's {2.0, ...}.
        robot: an already loaded robot for the case (skips loading it again).
        callback: called with the optimizer's intermediate result; raise StopIteration to stop.
        polish: after a harmony search ("nhs", "ihs", "hs") in "scaled" mode, refine its best
            timing with "tsqp" within the remaining budget.

    Returns:
        The plan; ``feasible`` is the verdict of an exact final check.

    Raises:
        CaseError, RobotError, IKError, PlanningError: for bad input, naming the problem.
    """
    if not isinstance(case, Case):
        case = load_case(case)
    if robot is None:
        from hstraj.kinematics.robot import load_robot

        robot = load_robot(
            case.robot.urdf,
            joint_names=case.robot.joint_names,
            base_frame=case.robot.base_frame,
            tip_frame=case.robot.tip_frame,
        )
    q_via, ik_note = _case_via_points_and_note(case, robot)
    limits = case_limits(case, robot)
    _check_within_range(q_via, limits, robot.joint_names, case)
    result = plan_joints(
        q_via,
        limits,
        spline=spline,
        boundary=case.boundary,
        method=method,
        seed=seed,
        limit_mode=limit_mode,
        max_evals=max_evals,
        stop_below=stop_below,
        options=options,
        upper=upper,
        x0=x0,
        joint_names=robot.joint_names,
        case_name=case.name,
        robot=robot,
        callback=callback,
        polish=polish,
    )
    if ik_note:
        result = replace(result, message=f"{result.message}; {ik_note}" if result.message
                         else ik_note)
    return result


def case_joint_via_points(case: Case, robot: Robot) -> FloatArray:
    """Joint via points of a case (n_via, n_joints) [rad]: given, or by inverse kinematics."""
    return _case_via_points_and_note(case, robot)[0]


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


def case_limits(case: Case, robot: Robot) -> Limits:
    """The limits a case plans against: the case's, else the URDF's (position, velocity)."""
    n = robot.n_joints
    for key, vec in (
        ("limits.acceleration", case.acceleration),
        ("limits.jerk", case.jerk),
        ("limits.velocity", case.velocity),
        ("robot.joint_limits.lower", case.robot.position_lower),
        ("robot.joint_limits.upper", case.robot.position_upper),
        ("robot.joint_limits.max_velocity", case.robot.max_velocity),
    ):
        if vec is not None and vec.shape[0] != n:
            raise CaseError(
                f"has {vec.shape[0]} entries but the robot plans {n} joints "
                f"({', '.join(robot.joint_names)})",
                file=case.path,
                key=key,
            )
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
    return Limits(velocity, case.acceleration, case.jerk, lower, upper)


def _check_within_range(
    q_via: FloatArray, limits: Limits, names: Sequence[str], case: Case
) -> None:
    lo, hi = limits.position_lower, limits.position_upper
    for i, q in enumerate(q_via):
        bad = np.zeros(q.shape, bool)
        if lo is not None:
            bad |= q < lo - 1e-12
        if hi is not None:
            bad |= q > hi + 1e-12
        if np.any(bad):
            j = int(np.flatnonzero(bad)[0])
            raise CaseError(
                f"via point {i} puts joint '{names[j]}' at {np.degrees(q[j]):.4f} deg, outside "
                f"its range [{np.degrees(lo[j]) if lo is not None else -np.inf:.4f}, "
                f"{np.degrees(hi[j]) if hi is not None else np.inf:.4f}] deg",
                file=case.path,
                key=f"via_points[{i}]",
            )


def plan_joints(
    q_via: ArrayLike,
    limits: Limits,
    *,
    spline: str = "quintic",
    boundary: Boundary | None = None,
    method: str = DEFAULT_METHOD,
    seed: int | None = None,
    limit_mode: str = DEFAULT_LIMIT_MODE,
    max_evals: int = DEFAULT_MAX_EVALS,
    stop_below: float | None = None,
    options: HarmonyOptions | None = None,
    upper: ArrayLike | None = None,
    x0: ArrayLike | None = None,
    joint_names: Sequence[str] | None = None,
    case_name: str = "joints",
    robot: Robot | None = None,
    callback: Callable[[Any], None] | None = None,
    polish: bool = False,
) -> PlanResult:
    """Plan the minimum-time timing of joint via points (no robot model needed).

    Args:
        q_via: joint via points (n_via, n_joints) [rad].
        limits: joint limits.
        spline: "quintic" or "cubic".
        boundary: boundary velocities/accelerations; None for rest to rest.
        method: as in `plan`.
        seed: as in `plan`.
        limit_mode: as in `plan`.
        max_evals: as in `plan`.
        stop_below: as in `plan`.
        options: as in `plan`.
        upper: as in `plan`.
        x0: start of "sqp" / "tsqp" (n_via - 1,) [s]; None for their defaults.
        callback: as in `plan`.
        polish: as in `plan`.
        joint_names: names of the joints (default joint_1 ... joint_n).
        case_name: label of the result.
        robot: the robot, kept in the result for animation.

    Returns:
        The plan.
    """
    if spline not in SPLINES:
        raise PlanningError(f"spline must be one of {sorted(SPLINES)}, got {spline!r}")
    if method not in METHODS:
        raise PlanningError(f"method must be one of {METHODS}, got {method!r}")
    if limit_mode not in LIMIT_MODES:
        raise PlanningError(f"limit_mode must be one of {LIMIT_MODES}, got {limit_mode!r}")
    if not isinstance(max_evals, (int, np.integer)) or max_evals < 1:
        raise PlanningError(f"max_evals must be a positive integer, got {max_evals!r}")
    if stop_below is not None and not (np.isfinite(stop_below) and stop_below > 0):
        raise PlanningError(f"stop_below must be a positive number of seconds, got {stop_below}")
    q_via = np.asarray(q_via, dtype=float)
    if q_via.ndim != 2 or q_via.shape[0] < 2:
        raise PlanningError(f"q_via must have shape (n_via >= 2, n_joints), got {q_via.shape}")
    if not np.all(np.isfinite(q_via)):
        raise PlanningError("q_via holds NaN or inf")
    n = q_via.shape[1]
    names = tuple(joint_names) if joint_names is not None else tuple(
        f"joint_{j + 1}" for j in range(n)
    )
    if len(names) != n:
        raise PlanningError(f"{len(names)} joint names for {n} joints")
    degree = SPLINES[spline]
    if boundary is not None and boundary.is_rest:
        boundary = None
    if boundary is not None and limit_mode == "scaled":
        limit_mode = "penalty"  # time scaling needs rest-to-rest boundaries
    problem = TimingProblem(q_via, limits, degree, boundary, limit_mode=limit_mode, upper=upper)

    start = time.perf_counter()
    note = ""
    if method == "tsqp" and boundary is not None:
        method_used = "sqp"
        note = "tsqp needs rest-to-rest boundaries; the paper's SQP was used instead"
    else:
        method_used = method
    if method_used == "tsqp":
        opt = time_scaled_sqp(
            problem,
            None if x0 is None else np.asarray(x0, dtype=float),
            max_evals=max_evals,
            stop_below=stop_below,
            callback=callback,
        )
        dt_best = np.asarray(opt.x, dtype=float)
    elif method_used == "sqp":
        start_x = (
            np.full(problem.n_vars, PAPER_SQP_START) if x0 is None else np.asarray(x0, float)
        )
        if start_x.shape != (problem.n_vars,) or not np.all(np.isfinite(start_x)):
            raise PlanningError(f"x0 must hold {problem.n_vars} finite intervals [s]")
        start_x = np.clip(start_x, problem.lower, problem.upper)
        opt = sqp(
            lambda x: float(np.sum(x)),
            start_x,
            problem.bounds,
            constraints=problem.constraints,
            jac=lambda x: np.ones_like(x),
            max_evals=max_evals,
            stop_below=stop_below,
            callback=callback,
        )
        dt_best = np.asarray(opt.x, dtype=float)
    else:
        opts = options if options is not None else HarmonyOptions()
        # With polish, keep part of the budget for the exact local finish.
        reserve = min(max_evals // 4, 40 * (problem.n_vars + 1)) if polish else 0
        opts = _with_budget(opts, max(max_evals - reserve, 2 * opts.hms), stop_below)
        opt = harmony_search(
            problem.objective,
            problem.bounds,
            variant=method,
            options=opts,
            seed=seed,
            feasible=problem.feasible if limit_mode == "penalty" else None,
            batch_func=problem.objective_batch,
            callback=callback,
        )
        dt_best = problem.to_intervals(opt.x)
        if polish and problem.limit_mode == "scaled" and problem.evaluations < max_evals:
            # Finish the global search with the exact local method from its best point.
            fine = time_scaled_sqp(
                problem, dt_best, max_evals=max_evals - problem.evaluations,
                stop_below=stop_below, callback=callback,
            )
            if fine.success and fine.fun < dt_best.sum():
                dt_best = np.asarray(fine.x, dtype=float)
                note = f"polished by tsqp ({fine.nfev} evaluations)"
    wall = time.perf_counter() - start
    if note:
        opt.message = f"{opt.message}; {note}" if opt.message else note
    return _finish(
        q_via, dt_best, limits, degree, boundary, names, problem, opt, wall, method, spline,
        seed, limit_mode, case_name, robot,
    )


def _with_budget(opts: HarmonyOptions, max_evals: int, stop_below: float | None) -> HarmonyOptions:
    from dataclasses import replace

    # The evaluation budget governs; NHS spends several evaluations per improvisation.
    return replace(opts, max_evals=int(max_evals), max_iter=None, stop_below=stop_below)


def _finish(
    q_via: FloatArray,
    dt: FloatArray,
    limits: Limits,
    degree: int,
    boundary: Boundary | None,
    names: tuple[str, ...],
    problem: TimingProblem,
    opt: Any,
    wall: float,
    method: str,
    spline: str,
    seed: int | None,
    limit_mode: str,
    case_name: str,
    robot: Robot | None,
) -> PlanResult:
    # The final, exact check is made on the spline built afresh, not on the optimizer's
    # numbers: the same piecewise-polynomial form the trajectory evaluates and exports.
    stretched = ""
    try:
        traj_spline = interpolate(q_via, dt, degree, boundary)
    except SplineError as exc:
        # An optimizer that found nothing feasible may end on intervals too disparate to
        # build (SQP's last iterate); fall back to the timing the default box is built on.
        fallback = problem.upper / 2.0
        try:
            traj_spline = interpolate(q_via, fallback, degree, boundary)
        except SplineError:
            raise PlanningError(
                f"the optimizer's best timing cannot be built ({exc}); raise max_evals or "
                "give upper bounds closer to a feasible timing"
            ) from None
        dt = fallback
        stretched = "; its last timing was ill-conditioned, replaced by the default timing"
    peaks = traj_spline.peaks()
    if boundary is None:
        # Rest to rest: a timing that breaks a velocity, acceleration or jerk limit (SQP out
        # of budget, a penalty run that found nothing feasible) is stretched onto its limits
        # rather than handed back; the path, hence the position range, does not change.
        # Rounding can leave a stretched timing a hair above a limit: stretch again, with a
        # growing margin.
        total = 1.0
        for attempt in range(4):
            s = float(time_scale(peaks, limits))
            if not s > 1.0:
                break
            factor = s * (1.0 + SCALE_MARGIN * 10.0**attempt)
            total *= factor
            dt = dt * factor
            traj_spline = interpolate(q_via, dt, degree, boundary)
            peaks = traj_spline.peaks()
        if total > 1.0:
            stretched += f"; the optimizer's timing broke a limit, stretched {total:.6g} times"
    ratios = {
        "velocity": peaks.velocity / limits.velocity,
        "acceleration": peaks.acceleration / limits.acceleration,
        "jerk": peaks.jerk / limits.jerk,
    }
    pos = np.column_stack([peaks.position_min, peaks.position_max])
    feasible = bool(
        np.all(np.isfinite(dt))
        and max(float(r.max()) for r in ratios.values()) <= 1.0 + RATIO_TOL
        and (limits.position_lower is None or np.all(pos[:, 0] >= limits.position_lower))
        and (limits.position_upper is None or np.all(pos[:, 1] <= limits.position_upper))
    )
    message = str(getattr(opt, "message", "")) + stretched
    if not feasible:
        message = f"{message}; the best timing found breaks a limit (see peak_ratio)".lstrip("; ")
    return PlanResult(
        case_name=case_name,
        spline=spline,
        method=method,
        seed=seed,
        limit_mode=limit_mode,
        trajectory=Trajectory(traj_spline, names),
        intervals=dt,
        via_times=np.asarray(traj_spline.via_times, dtype=float),
        total_time=traj_spline.duration,  # T of the trajectory, to the bit
        peak_ratio=ratios,
        position_range=pos,
        feasible=feasible,
        evaluations=int(problem.evaluations),
        wall_time=wall,
        history=opt.history,
        joint_names=names,
        joint_via_points=q_via,
        limits=limits,
        lower_bounds=problem.lower.copy(),
        robot=robot,
        message=message,
    )
