"""Time-scaled SQP: hstraj's fast local method for the timing problem (beside the paper's).

The paper's SQP baseline (`hstraj.optimize.sqp` on ``min sum(dt) s.t. peaks <= limits``) starts from
a guess ({2.0, ...}), differentiates the constraints one interval at a time and works with
the peaks of the whole trajectory, whose maximiser jumps from one segment to another. Three
changes make the same idea an order of magnitude cheaper:

1. **A computed, feasible start.** The Eq. (14) lower bounds give the shape of the timing;
   then each interval is stretched or shrunk by its own segment's tightest limit ratio
   (a few fixed-point sweeps, `saturate`), and the whole is time-scaled onto the limits.
2. **One constraint per segment, on a common scale.** Segment i's constraint is
   ``r_i = max_j max(v_ij / V_j, sqrt(a_ij / A_j), cbrt(j_ij / J_j)) <= 1``: every term is
   homogeneous of degree -1 under time scaling, so the constraints are nearly linear in
   1/dt, and a segment's own peak moves smoothly with the intervals.
3. **Batched derivatives.** The forward-difference Jacobian of all constraints is one batch
   of ``m + 1`` candidates through `hstraj.spline.evaluator.PeakEvaluator.peaks_batch`, not
   ``m + 1`` separate evaluations.

The answer is time-scaled once more at the end, so it is feasible by construction (rest to
rest). Being local, it finds the optimum of the basin its start lies in; `plan` can follow a
harmony search with it (``polish=True``) for a global search with an exact finish.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import OptimizeResult, minimize

from hstraj.errors import PlanningError
from hstraj.optimize.base import Status, StopRun, Tracker
from hstraj.timing.problem import SCALE_MARGIN, TimingProblem

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class TSQPOptions:
    """Parameters of the time-scaled SQP run (the ``method="tsqp"`` options of `hstraj.solve`).

    Attributes:
        max_iter: SLSQP iteration limit.
        ftol: SLSQP's tolerance on the objective.
    """

    max_iter: int = 200
    ftol: float = 1e-12

    def __post_init__(self) -> None:
        if isinstance(self.max_iter, bool) or not isinstance(self.max_iter, int) or (
            self.max_iter < 1
        ):
            raise PlanningError(f"max_iter must be an integer >= 1, got {self.max_iter!r}")
        if isinstance(self.ftol, bool) or not isinstance(self.ftol, (int, float)) or not (
            math.isfinite(self.ftol) and self.ftol > 0
        ):
            raise PlanningError(f"ftol must be a finite number > 0, got {self.ftol!r}")


class _Tracker(Tracker):
    """The problem's per-segment ratios, counted, with the best time-scaled timing."""

    #: Constraint rows kept for SLSQP's repeated calls at one point (bounded memory).
    CACHE_SIZE = 4096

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
        self._cache: dict[bytes, FloatArray] = {}

    def segment_ratios(self, dt: FloatArray) -> FloatArray:
        """Per-segment ratios (B, m) of a batch, counted; the constraint rows are cached."""
        return self._evaluate(dt)[0]

    def _evaluate(self, dt: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Ratios r (B, m) and SLSQP constraint rows ``[1 - r, -excess]`` (B, m + 1) of a batch.

        The values are returned, not only cached: a caller never reads back from the cache
        what it just evaluated, so the cache's size bound (cleared before an insert that
        would overflow it) cannot lose a row that is about to be used.
        """
        self.spend(dt.shape[0])
        r, excess = self.problem.segment_ratios(dt)
        # Every evaluated candidate, time-scaled, is a feasible timing: keep the best.
        s = r.max(axis=1) * (1.0 + SCALE_MARGIN)
        ok = excess <= 0.0
        if np.any(ok):
            totals = np.where(ok, dt.sum(axis=1) * np.where(s > 0, s, 1.0), np.inf)
            k = int(np.argmin(totals))
            self.improve(dt[k] * (s[k] if s[k] > 0 else 1.0), float(totals[k]))
        if self.best_x is not None:
            self.notify(self.callback, OptimizeResult(x=self.best_x, fun=self.best_f,
                                                      nfev=self.nfev))
        g = np.concatenate([1.0 - r, -excess[:, None]], axis=1)
        if len(self._cache) + dt.shape[0] > self.CACHE_SIZE:
            self._cache.clear()
        for row, gi in zip(dt, g, strict=True):
            self._cache[row.tobytes()] = gi
        return r, g

    def constraints(self, x: FloatArray) -> FloatArray:
        cached = self._cache.get(x.tobytes())
        return cached if cached is not None else self._evaluate(x[None, :])[1][0]

    def jacobian(self, x: FloatArray) -> FloatArray:
        m = x.shape[0]
        h = 1e-7 * np.maximum(1.0, np.abs(x))
        xs = np.vstack([x, x + np.diag(h)])
        g = self._evaluate(xs)[1]
        return np.asarray(((g[1:] - g[0]) / h[:, None]).T.reshape(-1, m))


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


def time_scaled_sqp(
    problem: TimingProblem,
    x0: ArrayLike | None = None,
    *,
    max_evals: int | None = 20_000,
    stop_below: float | None = None,
    callback: Callable[[OptimizeResult], object] | None = None,
    max_iter: int = 200,
    ftol: float = 1e-12,
) -> OptimizeResult:
    """Minimise the total time of a rest-to-rest timing problem by time-scaled SQP.

    Args:
        problem: the timing problem; its boundary must be rest to rest.
        x0: start intervals (m,) [s]; None for the Eq. (14) shape, saturated and time-scaled.
        max_evals: budget of candidate evaluations (a Jacobian costs m + 1).
        stop_below: stop once a feasible total time below this is found [s].
        callback: called with an `OptimizeResult` (x, fun, nfev) after every evaluation batch;
            raising `StopIteration` stops the run.
        max_iter: SLSQP iteration limit.
        ftol: SLSQP's tolerance on the objective.

    Returns:
        `OptimizeResult` with x (the best feasible intervals found, time-scaled), fun (their
        total time), success, status, message, nfev, nit, history, wall_time.
    """
    if problem.boundary is not None and not problem.boundary.is_rest:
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
            start = saturate(tracker.segment_ratios, start)
        else:
            tracker.segment_ratios(start[None, :])
        start = np.clip(tracker.best_x if tracker.best_x is not None else start,
                        problem.lower, problem.upper)
        res = minimize(
            lambda x: float(np.sum(x)),
            start,
            jac=lambda x: np.ones_like(x),
            bounds=problem.bounds,
            constraints=[{"type": "ineq", "fun": tracker.constraints, "jac": tracker.jacobian}],
            method="SLSQP",
            options={"maxiter": max_iter, "ftol": ftol},
        )
        nit = int(res.nit)
        message = f"SLSQP: {res.message}"
        status = Status.CONVERGED if res.success else Status.MAX_ITER
        # SLSQP's last iterate, time-scaled, is a candidate too.
        tracker.segment_ratios(np.asarray(res.x, dtype=float)[None, :])
    except StopRun as stop:
        status, message = stop.status, stop.message
    if tracker.best_x is None:
        return OptimizeResult(
            x=problem.lower.copy(), fun=np.inf, success=False, status=Status.FAILED,
            message=f"no feasible timing found ({message})", nfev=tracker.nfev, nit=nit,
            history=tracker.history(), wall_time=tracker.recorder.elapsed(),
        )
    return OptimizeResult(
        x=tracker.best_x.copy(),
        fun=tracker.best_f,
        success=True,
        status=status,
        message=message,
        nfev=tracker.nfev,
        nit=nit,
        history=tracker.history(),
        wall_time=tracker.recorder.elapsed(),
    )

