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
3. **Exact sparse Jacobians** (`hstraj.spline.sensitivity.PeakSensitivity`; the end-knot
   cubic's in `hstraj.spline.endknot_sensitivity`): implicit
   differentiation of the banded spline system and the envelope theorem at every peak,
   with column-grouped solves whose bandwidth is checked; O(m) per Jacobian.
4. **A subproblem that stays cheap as m grows.** Up to `DENSE_MAX_INTERVALS` intervals,
   SLSQP (dense, quasi-Newton: few iterations, no per-call overhead); above, a sparse
   trust-region SQP with an exact L1 penalty (`hstraj.optimize.sparse_sqp`): banded
   Lagrangian Hessian, QPs solved by PIQP on sparse matrices, a merit that adds up over
   the path, so one region's poor model does not hold the rest back.

The answer is time-scaled once more at the end, so it is feasible by construction (rest to
rest). With a non-zero boundary (velocities or accelerations the form honours) time scaling
would change the boundary, so nothing is scaled: the start is stretched until it is
feasible, the sparse SQP runs at every length, and the answer is the best candidate found
within the limits as it is.

Being local, it finds the optimum of the basin its start lies in; `plan` can follow a
harmony search with it (``polish=True``) for a global search with an exact finish.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import OptimizeResult

from hstraj.errors import PlanningError
from hstraj.optimize.base import Status, StopRun, Tracker
from hstraj.optimize.slsqp_rows import dense as _dense
from hstraj.optimize.sparse_sqp import sparse_sqp
from hstraj.spline.endknot_sensitivity import Sensitivity, sensitivity_for
from hstraj.timing.constraints import (
    AccelerationLimit,
    JerkLimit,
    PositionRange,
    VelocityLimit,
)
from hstraj.timing.problem import RATIO_TOL, SCALE_MARGIN, TimingProblem

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


@dataclass(frozen=True)
class TSQPOptions:
    """Parameters of the time-scaled SQP run (the ``method="tsqp"`` options of `hstraj.solve`).

    Attributes:
        max_iter: iteration limit; None for 200 (SLSQP on short paths; the sparse SQP takes
            7 to 35 on most random paths of 20 to 1000 via points, up to 200 where its
            start is far from the answer).
        ftol: SLSQP's tolerance on the objective (relative, on the predicted gain, for the
            sparse SQP).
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
#: there); above, the sparse SQP (`benchmarks/scale.py` measures both).
DENSE_MAX_INTERVALS = 10
#: Sweeps of `saturate` for the sparse path's start (each one evaluation).
_SWEEPS = 32
#: Not at rest: a candidate is kept if every ratio rho <= 1 + this. rho is the k-th root
#: (k <= 3) of peak / limit, which the final check allows up to 1 + RATIO_TOL.
_ROOT_TOL = RATIO_TOL / 4
#: Not at rest: stretches of the start by this factor tried until it is feasible.
_STRETCH, _STRETCHES = 1.25, 60
#: Not at rest: a candidate whose ratios exceed 1 by less than this is stretched to try to
#: make it feasible (`_Tracker._repair`).
_REPAIR_BELOW = 1.5


def _within(top: float, excess: float) -> bool:
    """Not at rest: a candidate as it is meets the limits (tightest ratio, position excess)."""
    return excess <= 0.0 and top <= 1.0 + _ROOT_TOL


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
        self.limits = _derivative_limits(problem)  # (3, n), inf where nothing limits it
        self.rest = problem.rest_to_rest  # else candidates are kept as they are, unscaled
        self._repairing = False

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
        """Every evaluated candidate, time-scaled, is a feasible timing: keep the best.

        Not at rest, a candidate is kept as it is, if it is within the limits.
        """
        # On plain floats (SLSQP's line search evaluates one candidate at a time, a Jacobian
        # a batch of m + 1; either way arrays cost more than floats); the first best row.
        best, k_best, s_best = math.inf, -1, 1.0
        near, k_near = math.inf, -1  # not at rest: the best one a little over its limits
        rows = zip(r.max(axis=1, initial=0.0).tolist(), excess.tolist(),
                   dt.sum(axis=1).tolist(), strict=True)
        for k, (top, ex, length) in enumerate(rows):
            if not self.rest:
                if _within(top, ex) and length < best:
                    best, k_best = length, k
                elif ex <= 0.0 and 1.0 < top <= _REPAIR_BELOW and length * top < near:
                    near, k_near = length * top, k
                continue
            s = top * (1.0 + SCALE_MARGIN)
            if ex <= 0.0 and math.isfinite(s):
                s = s if s > 0 else 1.0
                if length * s < best:
                    best, k_best, s_best = length * s, k, s
        if k_best >= 0:
            self.improve(dt[k_best] * s_best, best)
        if k_near >= 0 and near < min(best, self.best_f) and not self._repairing:
            self._repair(dt[k_near], float(r[k_near].max()))
        if self.callback is not None and self.best_x is not None:
            self.notify(self.callback, OptimizeResult(x=self.best_x, fun=self.best_f,
                                                      nfev=self.nfev))

    def _repair(self, dt: FloatArray, top: float) -> None:
        """Not at rest: stretch a candidate a little over its limits until it is within them.

        The sparse SQP's iterates approach the optimum from outside by a little (its L1
        merit lets them); time scaling is not exact with a moving boundary, so stretches by
        top, top^2 and top^3 (each one evaluation) are tried, and a feasible one is kept.
        """
        self._repairing = True
        try:
            for power in (1, 2, 3):
                y = dt * top**power * (1.0 + SCALE_MARGIN)
                if y.sum() >= self.best_f:
                    return
                r, excess = self.segment_ratios(y[None, :])
                if _within(float(r.max()), float(excess[0])):
                    return
        finally:
            self._repairing = False

    def row_jacobian(
        self, sens: Sensitivity, dt: FloatArray, seg: IntArray, joint: IntArray,
        order: IntArray, tau: FloatArray,
    ) -> tuple[FloatArray, scipy.sparse.csr_matrix]:
        """Rho and d rho / d dt (R, m) of the rows (segment, joint, order 1..3), counted.

        Each row is the local maximum of its segment near tau (`PeakSensitivity.extrema`).
        """
        self.spend(1)  # one spline solve and one peak search (of the rows only)
        self.njev += 1
        lim = self.limits[order - 1, joint]
        res = sens.jacobian(dt, seg, joint, order, tau=tau, scale=lim)
        rho = (res.peak / lim) ** (1.0 / order)
        with np.errstate(divide="ignore", invalid="ignore"):
            factor = np.where(res.peak > 0, rho / (order * res.peak), 0.0)
        return rho, scipy.sparse.diags(factor) @ res.jacobian


    def row_ratios(
        self, sens: Sensitivity, dt: FloatArray, seg: IntArray, joint: IntArray,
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


def sparse_eligible(problem: TimingProblem) -> bool:
    """Whether the analytic Jacobians cover every constraint of the problem.

    They do for the built-in kinematic limits and the position range, on the quintic, the
    paper's cubic and the end-knot cubic, with any boundary the form honours
    (`PeakSensitivity`, `EndKnotSensitivity`); a torque or user constraint takes the dense
    path (rest to rest; `hstraj.solve` runs the paper's SQP otherwise).
    """
    builtin = (VelocityLimit, AccelerationLimit, JerkLimit, PositionRange)
    return problem.degree in (3, 5) and all(
        type(c) in builtin for c in problem.constraint_list)


def _sensitivity(problem: TimingProblem) -> Sensitivity:
    return sensitivity_for(problem.q_via, problem.degree, problem.boundary,
                           problem.extra_knots)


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


def _stretched(tracker: _Tracker, start: FloatArray) -> tuple[FloatArray, bool]:
    """Not at rest: the start stretched by powers of _STRETCH until it is feasible.

    Time scaling is not exact here (the boundary does not scale), so `saturate`'s timing
    may break a limit near the ends. Returns the first feasible stretch and True; else the
    start and False: the sparse SQP's elastic subproblems look for a feasible point from
    there, after the Eq. (14) and uniform shapes, doubled until feasible (as the default
    upper bounds are made), have given the tracker a feasible timing to fall back on
    (starting only from that ended 16 % higher on a random 18-point walk).
    """
    problem = tracker.problem
    # Then the shapes the default upper bounds were made feasible from, doubled (the
    # feasible window of a moving boundary can be narrow: too short breaks the
    # acceleration or jerk, too long the velocity the boundary carries on with).
    shapes = [(start, _STRETCH), (problem.lower, 2.0),
              (np.full(problem.n_vars, problem.lower.mean()), 2.0)]
    for i, (shape, factor) in enumerate(shapes):
        x = shape.copy()
        for _ in range(_STRETCHES):
            r, excess = tracker.segment_ratios(x[None, :])
            if _within(float(r.max()), float(excess[0])):
                return (x, True) if i == 0 else (start, False)
            if np.all(x >= problem.upper):
                break
            x = np.minimum(x * factor, problem.upper)
    return start, False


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
    """Minimise the total time of a timing problem by time-scaled SQP.

    Args:
        problem: the timing problem; rest to rest, or one that `sparse_eligible` accepts.
        x0: start intervals (m,) [s]; None for the Eq. (14) shape, saturated and time-scaled.
        max_evals: budget of candidate evaluations plus Jacobians (each counts one).
        stop_below: stop once a feasible total time below this is found [s].
        callback: called with an `OptimizeResult` (x, fun, nfev) after every evaluation batch;
            raising `StopIteration` stops the run.
        max_iter: iteration limit; None for 200.
        ftol: tolerance on the objective (relative, on the predicted gain, for the sparse
            SQP).

    Returns:
        `OptimizeResult` with x (the best feasible intervals found, time-scaled), fun (their
        total time), success, status, message, nfev, njev, nit, history, wall_time.
    """
    if not (problem.rest_to_rest or sparse_eligible(problem)):
        raise PlanningError(
            "time_scaled_sqp needs rest-to-rest boundaries for this problem (a torque or "
            "user constraint); use method='sqp'"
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
        fallback = None
        if problem.rest_to_rest:
            start = tracker.best_x if tracker.best_x is not None else start
        else:  # the start's shape, if possible within the limits
            start, feasible = _stretched(tracker, start)
            if not feasible and tracker.best_x is not None:
                fallback = tracker.best_x.copy()  # the start is not feasible; this one is
        start = np.clip(start, problem.lower, problem.upper)
        dense = problem.rest_to_rest and (
            problem.n_vars <= DENSE_MAX_INTERVALS or not sparse_eligible(problem))
        sens = None if dense else _sensitivity(problem)
        run = _dense if dense else sparse_sqp
        limit = max_iter if max_iter is not None else 200
        status, message, nit = run(tracker, sens, start, limit, ftol)
        if dense and status != Status.CONVERGED and max_iter is None and (
            sparse_eligible(problem) and tracker.best_x is not None
        ):
            # SLSQP stalls where a row's own peak jumps between two local maxima; the
            # sparse path has one row per local maximum: it finishes from the best point.
            sens = _sensitivity(problem)
            status, more, it = sparse_sqp(tracker, sens, tracker.best_x.copy(), 200, ftol)
            message, nit = f"{message}; then {more}", nit + it
        if fallback is not None:
            # Not at rest, from a start beyond the limits: the run may end short (the trust
            # region collapsed on a 3-point quintic, 7 % above the paper's SQP, where a start
            # within them reaches it); run again from the feasible timing found, keep the
            # better (starting only there ended 16 % higher on a random 18-point walk).
            status, more, it = sparse_sqp(tracker, sens, fallback, limit, ftol)
            message, nit = f"{message}; from a feasible start: {more}", nit + it
        message = f"tsqp: {message}"  # what ran is tsqp; SLSQP / SQP is its inner solver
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
