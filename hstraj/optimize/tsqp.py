"""Time-scaled SQP: hstraj's fast local method for the timing problem (beside the paper's).

The paper's SQP baseline (`hstraj.optimize.sqp` on ``min sum(dt) s.t. peaks <= limits``) starts from
a guess ({2.0, ...}), differentiates the constraints one interval at a time and works with
the peaks of the whole trajectory, whose maximiser jumps from one segment to another. This
method makes the same idea fast and keeps it fast as the path grows:

1. **A computed, feasible start.** The Eq. (14) lower bounds give the shape of the timing;
   then each interval is stretched or shrunk by its own segment's tightest limit ratio
   (a few fixed-point sweeps, `saturate`), and the whole is time-scaled onto the limits.
2. **Constraints per segment, joint and derivative, on a common scale.**
   ``rho = (peak / limit) ** (1 / k) <= 1`` for velocity (k = 1), acceleration (2) and jerk
   (3) of every joint on every segment: each is homogeneous of degree -1 under time
   scaling, so nearly linear in 1/dt, and smooth while its maximiser stays put.
3. **Exact sparse Jacobians** (`hstraj.spline.sensitivity.PeakSensitivity`): implicit
   differentiation of the banded spline system and the envelope theorem at every peak,
   with column-grouped solves whose bandwidth is checked; O(m) per Jacobian.
4. **A subproblem that stays cheap as m grows.** Up to `DENSE_MAX_INTERVALS` intervals,
   SLSQP (dense, quasi-Newton: few iterations, no per-call overhead); above, a sequential
   linear program with a trust region, solved by HiGHS on sparse matrices
   (`scipy.optimize.linprog`), whose merit is the exact time-scaled total time.

The answer is time-scaled once more at the end, so it is feasible by construction (rest to
rest). Being local, it finds the optimum of the basin its start lies in; `plan` can follow a
harmony search with it (``polish=True``) for a global search with an exact finish.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import OptimizeResult, linprog

from hstraj.errors import PlanningError
from hstraj.optimize import curvature
from hstraj.optimize.base import Status, StopRun, Tracker
from hstraj.optimize.slsqp_rows import dense as _dense
from hstraj.spline.sensitivity import PeakSensitivity
from hstraj.timing.constraints import (
    AccelerationLimit,
    JerkLimit,
    PositionRange,
    VelocityLimit,
)
from hstraj.timing.problem import SCALE_MARGIN, TimingProblem

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


@dataclass(frozen=True)
class TSQPOptions:
    """Parameters of the time-scaled SQP run (the ``method="tsqp"`` options of `hstraj.solve`).

    Attributes:
        max_iter: iteration limit; None for 200 (SLSQP, short paths) or 1000 (the sparse
            linear programs, which converge linearly where some intervals are pinned by no
            limit).
        ftol: SLSQP's tolerance on the objective (relative, on the predicted gain, for the
            linear programs).
    """

    max_iter: int | None = None
    ftol: float = 1e-12

    def __post_init__(self) -> None:
        if self.max_iter is not None and (
            isinstance(self.max_iter, bool) or not isinstance(self.max_iter, int)
            or self.max_iter < 1
        ):
            raise PlanningError(f"max_iter must be an integer >= 1 or None, got {self.max_iter!r}")
        if isinstance(self.ftol, bool) or not isinstance(self.ftol, (int, float)) or not (
            math.isfinite(self.ftol) and self.ftol > 0
        ):
            raise PlanningError(f"ftol must be a finite number > 0, got {self.ftol!r}")

#: Up to this many intervals the subproblem is SLSQP's dense one (cheapest per iteration
#: there); above, the sparse trust-region linear program (`benchmarks/scale.py` measures both).
DENSE_MAX_INTERVALS = 10
#: Whether the sparse path adds the equality-QP (Newton) step to the LP step each iteration.
CURVATURE_STEP = True
#: Largest step of the linear program, relative to each interval (its trust region).
_MAX_STEP = 0.25
#: The linear program's radius starts (and is capped) here: its rows are those within
#: reach (rho > 1 - 1.5 radius), and the Newton step does the long moves.
_LP_MAX_STEP = 0.25
#: Sweeps of `saturate` for the sparse path's start (each one evaluation; the start's
#: distance to the optimum decides the number of costly early iterations).
_SWEEPS = 32
#: Intervals on each side whose segments decide an interval's arc in `_blended_step`.
_BLEND_WINDOW = 3
#: Stop once the accepted steps of this many iterations gained less than _STALL_RTOL of T.
_STALL_ITERATIONS = 3
_STALL_RTOL = 1e-9
#: Jacobian entries below this, relative to their row (as elasticities), are left out of
#: the linear program (they decay geometrically away from the row's segment).
_DROP_RTOL = 1e-6
#: Rows within reach of a step of radius delta: rho > 1 - _REACH delta.
_REACH = 1.0


class _Tracker(Tracker):
    """The problem's per-segment ratios, counted, with the best time-scaled timing.

    ``nfev`` counts candidate evaluations and Jacobians (one each); ``njev`` the Jacobians.
    """

    def __init__(
        self,
        problem: TimingProblem,
        max_evals: int | None,
        stop_below: float | None,
        callback: Callable[[OptimizeResult], object] | None,
    ) -> None:
        super().__init__(max_evals, stop_below)
        self.problem = problem
        self.callback = callback
        self.njev = 0
        self.n_curvature = 0  # accepted curvature steps
        self.limits = _derivative_limits(problem)  # (3, n), inf where nothing limits it

    def segment_ratios(self, dt: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Tightest ratio of every segment r (B, m) and the position excess (B,), counted."""
        self.spend(dt.shape[0])
        r, excess = self.problem.segment_ratios(dt)
        self.keep_best(dt, r, excess)
        return r, excess

    def segment_rows(
        self, dt: FloatArray, judged: int | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """Every row's ratio (B, R) (`TimingProblem.segment_rows`) and the excess, counted.

        Only the first ``judged`` candidates (None: all) are judged for the best point now;
        the caller judges the others (`keep_best`) if it uses them.
        """
        self.spend(dt.shape[0])
        rows, excess = self.problem.segment_rows(dt)
        if judged is None:
            self.keep_best(dt, rows, excess)
        else:
            self.keep_best(dt[:judged], rows[:judged], excess[:judged])
        return rows, excess

    def keep_best(self, dt: FloatArray, r: FloatArray, excess: FloatArray) -> None:
        """Every evaluated candidate, time-scaled, is a feasible timing: keep the best."""
        # On plain floats (SLSQP's line search evaluates one candidate at a time, a Jacobian
        # a batch of m + 1; either way arrays cost more than floats); the first best row.
        best, k_best, s_best = math.inf, -1, 1.0
        rows = zip(r.max(axis=1, initial=0.0).tolist(), excess.tolist(),
                   dt.sum(axis=1).tolist(), strict=True)
        for k, (top, ex, length) in enumerate(rows):
            s = top * (1.0 + SCALE_MARGIN)
            if ex <= 0.0 and math.isfinite(s):
                s = s if s > 0 else 1.0
                if length * s < best:
                    best, k_best, s_best = length * s, k, s
        if k_best >= 0:
            self.improve(dt[k_best] * s_best, best)
        if self.callback is not None and self.best_x is not None:
            self.notify(self.callback, OptimizeResult(x=self.best_x, fun=self.best_f,
                                                      nfev=self.nfev))

    def row_jacobian(
        self, sens: PeakSensitivity, dt: FloatArray, seg: IntArray, joint: IntArray,
        order: IntArray, tau: FloatArray | None = None, refine: bool = False,
    ) -> tuple[FloatArray, scipy.sparse.csr_matrix]:
        """Rho and d rho / d dt (R, m) of the rows (segment, joint, order 1..3), counted."""
        self.spend(1)  # one spline solve and one peak search (of the rows only)
        self.njev += 1
        lim = self.limits[order - 1, joint]
        res = sens.jacobian(dt, seg, joint, order, tau=tau, scale=lim, refine=refine)
        rho = (res.peak / lim) ** (1.0 / order)
        with np.errstate(divide="ignore", invalid="ignore"):
            factor = np.where(res.peak > 0, rho / (order * res.peak), 0.0)
        return rho, scipy.sparse.diags(factor) @ res.jacobian


    def row_ratios(
        self, sens: PeakSensitivity, dt: FloatArray, seg: IntArray, joint: IntArray,
        order: IntArray, tau: FloatArray,
    ) -> FloatArray:
        """Rho (R,) of the rows at the local maxima near tau, counted as one evaluation."""
        self.spend(1)
        peak, _ = sens.row_peaks(dt, seg, joint, order, tau)
        return np.asarray((peak / self.limits[order - 1, joint]) ** (1.0 / order))


def _derivative_limits(problem: TimingProblem) -> FloatArray:
    """Tightest velocity, acceleration and jerk limit of each joint (3, n); inf if none."""
    out = np.full((3, problem.n_joints), np.inf)
    for c in problem.constraint_list:
        if isinstance(c, (VelocityLimit, AccelerationLimit, JerkLimit)):
            out[c.order - 1] = np.minimum(out[c.order - 1], c.limit)
    return out


def _sparse_eligible(problem: TimingProblem) -> bool:
    """Whether the analytic Jacobians cover every constraint of the problem.

    They do for the built-in kinematic limits and the position range, on the cubic or
    quintic at rest in what the spline form honours (`TimingProblem.rest_to_rest`, as the
    evaluator decides it: the paper's cubic is at rest with zero end velocities whatever
    accelerations the boundary states) and without the extra end knots (another spline);
    a torque or user constraint takes the dense path.
    """
    builtin = (VelocityLimit, AccelerationLimit, JerkLimit, PositionRange)
    return (
        problem.degree in (3, 5) and problem.rest_to_rest and not problem.extra_knots
        and all(type(c) in builtin for c in problem.constraint_list)
    )


def saturate(
    segment_ratios: Callable[[FloatArray], FloatArray], dt: ArrayLike, *, sweeps: int = 4
) -> FloatArray:
    """Fixed-point sweeps: scale each interval by its own segment's tightest ratio.

    ``dt_i <- dt_i * r_i`` makes every segment touch one of its limits if the segments were
    independent; they are coupled through the spline, so a few damped sweeps are made and
    the best time-scaled timing is kept.

    Args:
        segment_ratios: per-segment tightest ratio r (B, m) of a batch of intervals (B, m).
        dt: start intervals (m,) [s].
        sweeps: number of sweeps.

    Returns:
        Feasible intervals (m,) [s] (time-scaled).
    """
    x = np.asarray(dt, dtype=float).copy()
    best = None
    best_t = np.inf
    for _ in range(sweeps):
        r = segment_ratios(x[None, :])[0]
        s = r.max()
        if s > 0 and x.sum() * s < best_t:
            best_t = x.sum() * s
            best = x * s
        if s <= 0:
            break
        # Damped update (square root): a full step overshoots where neighbours are coupled.
        x = x * np.sqrt(np.where(r > 0, r, 1.0))
    return best if best is not None else x


def _sparse_lp(
    tracker: _Tracker, sens: PeakSensitivity | None, start: FloatArray, max_iter: int,
    ftol: float,
) -> tuple[Status, str, int]:
    """Sequential linear programming with a trust region (HiGHS on sparse matrices).

    At a feasible, time-scaled x (every rho <= 1), the rows near their limit are linearised,
    ``rho + J d <= 1``, and ``min sum(d)`` is solved within ``|d_i| <= radius_i`` and the
    bounds. The step is judged by the exact merit, the time-scaled total time
    ``sum(x + d) * max rho(x + d)``: accepted if it realises a tenth of the predicted gain
    (then the point is time-scaled onto the limits again), else the radius shrinks.
    """
    problem = tracker.problem
    if sens is None:
        raise PlanningError("the sparse subproblem needs the analytic Jacobians")
    lower, upper = problem.lower, problem.upper
    n = problem.n_joints
    x = start.copy()
    r, _ = tracker.segment_ratios(x[None, :])
    scale = r.max()
    if not scale > 0:  # nothing moves: every timing meets every limit, the bounds decide
        tracker.segment_ratios(lower[None, :])
        return Status.CONVERGED, "SLP: nothing moves, so the intervals' lower bounds", 0
    x, r = x * scale * (1 + SCALE_MARGIN), r[0] / (scale * (1 + SCALE_MARGIN))
    f = float(x.sum())
    delta = _LP_MAX_STEP  # trust-region radius, relative to each interval
    gains: list[float] = []
    for it in range(1, max_iter + 1):
        # Rows that a step within the trust region can bring to their limit: each ratio is
        # homogeneous of degree -1, so shrinking intervals by delta raises it by 1/(1-delta);
        # the margin covers the coupling of neighbouring intervals.
        threshold = max(0.6, 1.0 - _REACH * delta)
        near_seg = np.flatnonzero(r > threshold)
        # Every (joint, derivative) of those segments that something limits ...
        seg, joint, order = (a.ravel() for a in np.meshgrid(
            near_seg, np.arange(n), np.arange(1, 4), indexing="ij"))
        limited = np.isfinite(tracker.limits[order - 1, joint])
        seg, joint, order = seg[limited], joint[limited], order[limited]
        # ... and every local maximum of those is a constraint of its own (see `extrema`).
        row, tau, value = sens.extrema(x, seg, joint, order)
        lim = tracker.limits[order[row] - 1, joint[row]]
        near = (value / lim) ** (1.0 / order[row]) > threshold
        row, tau = row[near], tau[near]
        seg_r, joint_r, order_r = seg[row], joint[row], order[row]
        rho_rows, jac = tracker.row_jacobian(sens, x, seg_r, joint_r, order_r, tau)
        jac = _drop_small(jac, x, rho_rows)
        lo = np.maximum(-delta * x, lower - x)
        hi = np.minimum(delta * x, upper - x)
        # No presolve: it costs more than it saves on these small, well-scaled programs.
        lp = linprog(np.ones_like(x), A_ub=jac, b_ub=1.0 - rho_rows,
                     bounds=np.column_stack([lo, hi]), method="highs",
                     options={"presolve": False})
        if lp.status != 0:
            return Status.FAILED, f"linear subproblem failed: {lp.message}", it
        d = np.asarray(lp.x, dtype=float)
        predicted = -float(d.sum())
        if predicted <= ftol * f:
            return Status.CONVERGED, "SLP: predicted gain below ftol", it
        steps = [d]
        # The rows with a positive dual are the LP's active set (independent: a vertex).
        lam = -np.asarray(lp.ineqlin.marginals, dtype=float)
        act = np.flatnonzero(lam > 1e-12 * max(1.0, float(lam.max(initial=0.0))))
        if act.size and CURVATURE_STEP:
            steps += _newton_candidates(tracker, sens, x, lam, act,
                                        (seg_r, joint_r, order_r, tau), rho_rows, jac, d,
                                        lo, hi, _MAX_STEP)
        ys = x + np.array(steps)
        r_y, excess = tracker.segment_ratios(ys)
        if len(steps) == 2 + len(curvature.ARC):
            # The merit is global (the largest ratio anywhere), so on a long path one
            # region where Newton's model fails spoils the whole step: take each region's
            # longest arc that keeps its own ratios within a tolerance, the LP's step where
            # none does, and judge the blend with the others.
            blend = _blended_step(steps, r_y[2:], predicted_newton(steps, f), f, x.size)
            if blend is not None:
                steps.append(blend)
                y_b = x + blend
                r_b, e_b = tracker.segment_ratios(y_b[None, :])
                ys, r_y = np.vstack([ys, y_b]), np.vstack([r_y, r_b])
                excess = np.concatenate([excess, e_b])
        s_y = r_y.max(axis=1) * (1 + SCALE_MARGIN)
        f_y = np.where((excess <= 0.0) & np.isfinite(s_y), ys.sum(axis=1) * s_y, np.inf)
        k = int(np.argmin(f_y))
        y, d, s, fy = ys[k], steps[k], float(s_y[k]), float(f_y[k])
        predicted = max(predicted, -float(d.sum()))
        tracker.n_curvature += int(k >= 1)
        gain = f - fy
        if gain >= 0.1 * predicted or (k >= 1 and gain > 0):
            gains.append(gain)
            if len(gains) >= _STALL_ITERATIONS and sum(gains[-_STALL_ITERATIONS:]) <= (
                _STALL_RTOL * fy
            ):
                x, f = y * s, fy
                return Status.CONVERGED, "SLP: converged (gain below 1e-9 of T)", it
            # Widen the radius when the model was good and the step reached it.
            if gain >= 0.75 * predicted and np.max(np.abs(d) / x) >= 0.9 * delta:
                delta = min(2.0 * delta, _LP_MAX_STEP)
            x, r, f = y * s, r_y[k] / s, fy
        else:
            gains.append(0.0)
            if predicted <= _STALL_RTOL * f and sum(gains[-_STALL_ITERATIONS:]) <= (
                _STALL_RTOL * f
            ):
                return Status.CONVERGED, "SLP: converged (gain below 1e-9 of T)", it
            delta = 0.25 * min(delta, float(np.max(np.abs(d) / x)))
            if delta <= 1e-12:
                return Status.CONVERGED, "SLP: trust region collapsed", it
    return Status.MAX_ITER, f"SLP: iteration limit {max_iter} reached", max_iter


def predicted_newton(steps: list[FloatArray], f: float) -> float:
    """The gain the plain Newton step (steps[1]) predicts, ``-sum(d)`` (at least 1e-12 f)."""
    return max(-float(steps[1].sum()), 1e-12 * f)


def _blended_step(
    steps: list[FloatArray], r_arcs: FloatArray, predicted: float, f: float, m: int
) -> FloatArray | None:
    """Per interval, the longest Newton arc whose nearby segments stay within their limits.

    ``steps`` holds the LP step, Newton's plain step and its arcs (`curvature.ARC`);
    ``r_arcs`` (len(ARC), m) the segment ratios after each arc. A violation v costs about
    f v of the time-scaled merit, so a segment is within when ``v <= 0.1 predicted / f``;
    an interval takes the longest arc for which every segment within `_BLEND_WINDOW` of it
    is within, else the LP's step. None when that is one of the candidates already.
    """
    tol = 1.0 + 0.1 * predicted / f
    arcs = steps[2:]
    choice = np.full(m, -1)
    for a in range(len(arcs) - 1, -1, -1):  # shortest first: longer ones overwrite
        ok = r_arcs[a] <= tol
        # Every segment within the window must be within (a sliding minimum).
        pad = np.concatenate([np.ones(_BLEND_WINDOW, bool), ok, np.ones(_BLEND_WINDOW, bool)])
        win = np.lib.stride_tricks.sliding_window_view(pad, 2 * _BLEND_WINDOW + 1).all(axis=1)
        choice[win] = a
    if np.all(choice == choice[0]):
        return None
    out = steps[0].copy()
    for a, arc in enumerate(arcs):
        out[choice == a] = arc[choice == a]
    return out


def _newton_candidates(
    tracker: _Tracker, sens: PeakSensitivity, x: FloatArray, lam: FloatArray, act: IntArray,
    rows: tuple[IntArray, IntArray, IntArray, FloatArray], rho: FloatArray,
    jac: scipy.sparse.csr_matrix, d_lp: FloatArray, lo: FloatArray, hi: FloatArray,
    radius: float,
) -> list[FloatArray]:
    """Newton steps of the equality QP on the LP's active rows (`hstraj.optimize.curvature`).

    The Lagrangian ``sum lambda_i rho_i`` of the active rows (the LP's duals) gives the
    banded Hessian (grouped differences of its exact adjoint gradient); intervals the LP
    left at a bound of the problem (not of the trust region) stay there.
    """
    seg, joint, order, tau = rows[0][act], rows[1][act], rows[2][act], rows[3][act]
    lam_a = lam[act]
    lim_a = tracker.limits[order - 1, joint]
    problem = tracker.problem

    def gradient(xx: FloatArray) -> FloatArray:
        tracker.spend(1)  # one spline solve and one adjoint solve
        return sens.ratio_gradient(xx, seg, joint, order, tau, lim_a, lam_a)[1]

    def ratios(xx: FloatArray) -> FloatArray:
        return tracker.row_ratios(sens, xx, seg, joint, order, tau)

    hess = curvature.banded_hessian(gradient, x, gradient(x))
    at_lo = (d_lp <= lo + 1e-12 * x) & (problem.lower - x >= lo - 1e-15)
    at_hi = (d_lp >= hi - 1e-12 * x) & (problem.upper - x <= hi + 1e-15)
    fixed = np.flatnonzero(at_lo | at_hi)
    target = np.where(at_lo, problem.lower - x, problem.upper - x)[fixed]
    return curvature.newton_candidates(hess, jac[act], 1.0 - rho[act], ratios, x, fixed,
                                       target, d_lp, radius)


def _drop_small(
    jac: scipy.sparse.csr_matrix, x: FloatArray, rho: FloatArray
) -> scipy.sparse.csr_matrix:
    """The Jacobian without entries whose elasticity |J_ik| x_k is below _DROP_RTOL rho_i."""
    coo = jac.tocoo()
    keep = np.abs(coo.data) * x[coo.col] >= _DROP_RTOL * rho[coo.row]
    return scipy.sparse.csr_matrix(
        (coo.data[keep], (coo.row[keep], coo.col[keep])), shape=jac.shape
    )


def time_scaled_sqp(
    problem: TimingProblem,
    x0: ArrayLike | None = None,
    *,
    max_evals: int | None = 20_000,
    stop_below: float | None = None,
    callback: Callable[[OptimizeResult], object] | None = None,
    max_iter: int | None = None,
    ftol: float = 1e-12,
) -> OptimizeResult:
    """Minimise the total time of a rest-to-rest timing problem by time-scaled SQP.

    Args:
        problem: the timing problem; its boundary must be rest to rest.
        x0: start intervals (m,) [s]; None for the Eq. (14) shape, saturated and time-scaled.
        max_evals: budget of candidate evaluations plus Jacobians (each counts one).
        stop_below: stop once a feasible total time below this is found [s].
        callback: called with an `OptimizeResult` (x, fun, nfev) after every evaluation batch;
            raising `StopIteration` stops the run.
        max_iter: iteration limit; None for 200 (SLSQP) or 1000 (linear programs, which
            converge linearly where some intervals are not pinned by a limit).
        ftol: tolerance on the objective (relative for the linear-program path).

    Returns:
        `OptimizeResult` with x (the best feasible intervals found, time-scaled), fun (their
        total time), success, status, message, nfev, njev, nit, history, wall_time.
    """
    if not problem.rest_to_rest:
        raise PlanningError(
            "time_scaled_sqp needs rest-to-rest boundaries; use method='sqp' for others"
        )
    tracker = _Tracker(problem, max_evals, stop_below, callback)
    status, message, nit = Status.CONVERGED, "", 0
    try:
        start = (
            problem.lower.copy() if x0 is None else np.asarray(x0, dtype=float).copy()
        )
        if start.shape != (problem.n_vars,) or not np.all(np.isfinite(start) & (start > 0)):
            raise PlanningError(f"x0 must hold {problem.n_vars} positive intervals [s]")
        if x0 is None:
            sweeps = 4 if problem.n_vars <= DENSE_MAX_INTERVALS else _SWEEPS
            start = saturate(lambda d: tracker.segment_ratios(d)[0], start, sweeps=sweeps)
        else:
            tracker.segment_ratios(start[None, :])
        start = np.clip(tracker.best_x if tracker.best_x is not None else start,
                        problem.lower, problem.upper)
        dense = problem.n_vars <= DENSE_MAX_INTERVALS or not _sparse_eligible(problem)
        sens = None if dense else PeakSensitivity(problem.q_via, problem.degree)
        run = _dense if dense else _sparse_lp
        limit = max_iter if max_iter is not None else (200 if dense else 1000)
        status, message, nit = run(tracker, sens, start, limit, ftol)
        if dense and status != Status.CONVERGED and max_iter is None and (
            _sparse_eligible(problem) and tracker.best_x is not None
        ):
            # SLSQP stalls where a row's own peak jumps between two local maxima; the
            # sparse path has one row per local maximum: it finishes from the best point.
            sens = PeakSensitivity(problem.q_via, problem.degree)
            status, more, it = _sparse_lp(tracker, sens, tracker.best_x.copy(), 1000, ftol)
            message, nit = f"{message}; then {more}", nit + it
        message = f"tsqp: {message}"  # what ran is tsqp; SLSQP / SLP is its inner solver
    except StopRun as stop:
        status, message = stop.status, f"tsqp: {stop.message}"
    if tracker.best_x is None:
        return OptimizeResult(
            x=problem.lower.copy(), fun=np.inf, success=False, status=Status.FAILED,
            message=f"no feasible timing found ({message})", nfev=tracker.nfev,
            njev=tracker.njev, nit=nit, history=tracker.history(),
            wall_time=tracker.recorder.elapsed(),
        )
    return OptimizeResult(
        x=tracker.best_x.copy(),
        fun=tracker.best_f,
        success=True,
        status=status,
        message=message,
        nfev=tracker.nfev,
        njev=tracker.njev,
        nit=nit,
        history=tracker.history(),
        wall_time=tracker.recorder.elapsed(),
    )
