"""tsqp's solver for long paths: a sparse SQP with an exact L1 penalty (Fletcher's Sl1QP).

The timing problem ``min sum(dt) s.t. rho_i(dt) <= 1`` has one row per local maximum of
every joint's velocity, acceleration and jerk on every segment (`hstraj.optimize.tsqp`).
Its optimum on a long path is not a vertex: about a third of the intervals touch no limit of
their own segment and are placed only by the curvature of their neighbours' peaks, so a
sequential linear program converges linearly there, and one region where a model fails
holds the whole path back when the step is judged by the time-scaled total time (a maximum
over every segment). This solver removes both causes:

- **A quadratic model.** Each subproblem is the QP
  ``min 1'd + d'Hd/2 s.t. rho + J d <= 1 (+ slack on rows violated now), |d_k| <= r x_k``,
  with the exact sparse Jacobian J (`hstraj.spline.sensitivity.PeakSensitivity`, or the
  end-knot cubic's `hstraj.spline.endknot_sensitivity.EndKnotSensitivity`) and the
  banded Lagrangian Hessian ``H = sum lambda_i Hess rho_i`` from grouped differences of an
  exact adjoint gradient (`hstraj.optimize.curvature.banded_hessian`), at the previous QP's
  multipliers; solved by PIQP, a sparse interior-point QP solver, in O(m) per iteration.
- **A merit that adds up over the path.** Steps are judged by the exact L1 penalty
  ``phi(x) = sum(x) + mu sum_s max(0, r_s(x) - 1)`` over the segments' exact tightest
  ratios r_s, with mu above twice the largest multiplier of a segment (so phi's local
  minimisers are the problem's; Nocedal & Wright, Numerical Optimization, 2nd ed., Thm.
  17.3). A violation costs only its own size, where it is, and the iterates may leave the
  feasible set by a little; a second-order correction (N&W Eq. (18.51), the same QP with
  the rows' second-order error moved to the right-hand side) is tried when the step falls
  short, against the Maratos effect.

Every evaluated candidate is time-scaled onto the limits by the tracker, so the best
feasible timing seen is what tsqp returns, whatever the iterate's small infeasibility.
Measured on random walks of 20 to 1000 via points (`benchmarks/scale.py`, `spread.py`):
7 to 35 iterations with quadratic convergence at the end on most; up to the 200-iteration
limit where the start lies far above the answer (25 % to 3x on some 1000-point walks).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import piqp
import scipy.sparse
from numpy.typing import NDArray

from hstraj.optimize import curvature
from hstraj.optimize.base import Status

if TYPE_CHECKING:
    from hstraj.optimize.tsqp import _Tracker
    from hstraj.spline.endknot_sensitivity import Sensitivity

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

#: Largest step of an interval, relative to it: the trust region's cap and its start.
MAX_STEP = 0.25
#: A segment's rows enter the QP if rho > 1 - reach, reach the smaller of the trust radius
#: and this multiple of the last step nearby (at least _MIN_REACH): near the optimum the
#: steps are small, and the rows a step cannot reach only cost QP time.
_STEP_REACH = 4.0
_MIN_REACH = 1e-3
#: Intervals on each side of a segment whose radius and step decide its reach.
_WINDOW = 3
#: Jacobian entries whose elasticity |J_ik| x_k is below this fraction of rho_i are left out.
_DROP_RTOL = 1e-6
#: Try the second-order correction when the step realises less than this of its prediction.
_SOC_BELOW = 0.75
#: Converged when the QP predicts less than ftol of T and no ratio exceeds 1 + _FEAS_TOL,
#: or when the accepted steps of _STALL_ITERATIONS iterations gained under _STALL_RTOL of T.
_FEAS_TOL = 1e-9
_STALL_ITERATIONS = 3
_STALL_RTOL = 1e-9
#: ... or when those of _SLOW_ITERATIONS gained under _SLOW_RTOL of T together.
_SLOW_ITERATIONS = 10
_SLOW_RTOL = 1e-6
#: Smallest trust radius before the run stops (the model can no longer be trusted).
_MIN_RADIUS = 1e-10


def _window_max(a: FloatArray) -> FloatArray:
    """Largest entry within _WINDOW places of each entry (m,)."""
    pad = np.concatenate([np.full(_WINDOW, -np.inf), a, np.full(_WINDOW, -np.inf)])
    return np.lib.stride_tricks.sliding_window_view(pad, 2 * _WINDOW + 1).max(axis=1)


def _rows(
    tracker: _Tracker, sens: Sensitivity, x: FloatArray, r: FloatArray,
    threshold: FloatArray,
) -> tuple[IntArray, IntArray, IntArray, FloatArray, FloatArray, scipy.sparse.csc_matrix]:
    """Every local maximum above its segment's threshold, its rho and its Jacobian row.

    Returns:
        segment, joint, order (R,), the maximum's place tau (R,), rho (R,) and d rho / d dt
        (R, m) without its negligible entries.
    """
    near_seg = np.flatnonzero(r > threshold)
    seg, joint, order = (a.ravel() for a in np.meshgrid(
        near_seg, np.arange(tracker.problem.n_joints), np.arange(1, 4), indexing="ij"))
    limited = np.isfinite(tracker.limits[order - 1, joint])
    seg, joint, order = seg[limited], joint[limited], order[limited]
    row, tau, value = sens.extrema(x, seg, joint, order)
    lim = tracker.limits[order[row] - 1, joint[row]]
    near = (value / lim) ** (1.0 / order[row]) > threshold[seg[row]]
    row, tau = row[near], tau[near]
    seg, joint, order = seg[row], joint[row], order[row]
    rho, jac = tracker.row_jacobian(sens, x, seg, joint, order, tau)
    coo = jac.tocoo()
    keep = np.abs(coo.data) * x[coo.col] >= _DROP_RTOL * rho[coo.row]
    jac = scipy.sparse.csc_matrix(
        (coo.data[keep], (coo.row[keep], coo.col[keep])), shape=coo.shape)
    return seg, joint, order, tau, rho, jac


def _qp(
    hess: scipy.sparse.csc_matrix, jac: scipy.sparse.csc_matrix, rhs: FloatArray,
    lo: FloatArray, hi: FloatArray, mu: float,
) -> tuple[FloatArray, FloatArray] | None:
    """The step d and the rows' multipliers of the elastic QP, None if PIQP fails.

    ``min 1'd + d'Hd/2 + mu sum t  s.t.  J d - t <= rhs,  t >= 0,  lo <= d <= hi``, with a
    slack t only on the rows violated now (rhs < 0), where d = 0 is not feasible: the QP
    always has a solution, and it reduces the violation as far as the trust region lets it.
    """
    m, n_rows = lo.size, jac.shape[0]
    viol = np.flatnonzero(rhs < 0)
    k = viol.size
    cost = np.ones(m)
    if k:
        slack = scipy.sparse.csc_matrix((-np.ones(k), (viol, np.arange(k))), shape=(n_rows, k))
        jac = scipy.sparse.hstack([jac, slack], format="csc")
        hess = scipy.sparse.block_diag([hess, scipy.sparse.csc_matrix((k, k))], format="csc")
        cost = np.concatenate([cost, np.full(k, mu)])
        lo = np.concatenate([lo, np.zeros(k)])
        hi = np.concatenate([hi, np.full(k, np.inf)])
    solver = piqp.SparseSolver()
    solver.settings.verbose = False
    solver.setup(hess, cost, None, None, jac, np.full(n_rows, -np.inf), rhs, lo, hi)
    if solver.solve() != piqp.PIQP_SOLVED:
        return None
    d = np.asarray(solver.result.x, dtype=float)[:m]
    lam = np.maximum(np.asarray(solver.result.z_u, dtype=float), 0.0)
    if not (np.all(np.isfinite(d)) and np.all(np.isfinite(lam))):
        return None
    return d, lam


def _convexified(hess: scipy.sparse.csc_matrix) -> scipy.sparse.csc_matrix:
    """The Hessian, positive semidefinite where its diagonal was negative.

    Each such row's diagonal is raised to the sum of its off-diagonal magnitudes (diagonal
    dominance there); the other rows are left as they are.
    """
    h = hess.tocsr()
    diag = h.diagonal()
    off = np.asarray(abs(h).sum(axis=1)).ravel() - np.abs(diag)
    shift = np.where(diag < 0, off - diag, 0.0)
    return (h + scipy.sparse.diags(shift)).tocsc()


def _merit(x: FloatArray, r: FloatArray, mu: float) -> float:
    """The exact L1 penalty: total time plus mu times the segments' violations."""
    return float(x.sum() + mu * np.maximum(r - 1.0, 0.0).sum())


def sparse_sqp(  # noqa: C901  (one loop: model, step, correction, judgement)
    tracker: _Tracker, sens: Sensitivity | None, start: FloatArray, max_iter: int,
    ftol: float,
) -> tuple[Status, str, int]:
    """Trust-region Sl1QP from a feasible start; the tracker keeps the best timing seen.

    Args:
        tracker: tsqp's counted evaluations of the problem (it time-scales every candidate
            and keeps the best).
        sens: the analytic peak sensitivities of the problem's spline.
        start: feasible start intervals (m,) [s].
        max_iter: iteration limit.
        ftol: converged when the QP predicts a gain below ftol of the total time.

    Returns:
        The status, a message and the number of iterations.
    """
    if sens is None:
        raise ValueError("the sparse SQP needs the analytic Jacobians")
    problem = tracker.problem
    lower, upper = problem.lower, problem.upper
    m = start.size
    x = start.copy()
    r = tracker.segment_ratios(x[None, :])[0][0]
    if not r.max() > 0:  # nothing moves: every timing meets every limit, the bounds decide
        tracker.segment_ratios(lower[None, :])
        return Status.CONVERGED, "SQP: nothing moves, so the intervals' lower bounds", 0
    radius = MAX_STEP
    last_step = np.full(m, np.inf)
    hess = scipy.sparse.csc_matrix((m, m))  # the first subproblem is a linear program
    mu = 0.0
    rows = None
    gains: list[float] = []
    for it in range(1, max_iter + 1):
        reach = np.minimum(radius, np.maximum(_STEP_REACH * _window_max(last_step), _MIN_REACH))
        threshold = np.maximum(0.6, 1.0 - reach)
        if rows is None:  # a new point: its rows and Jacobian (kept while steps are refused)
            rows = _rows(tracker, sens, x, r, threshold)
        seg, joint, order, tau, rho, jac = rows
        keep = rho > threshold[seg]
        seg, joint, order, tau, rho, jac = (
            seg[keep], joint[keep], order[keep], tau[keep], rho[keep], jac[keep])
        lo = np.maximum(-radius * x, lower - x)
        hi = np.minimum(radius * x, upper - x)
        rhs = 1.0 - rho
        solved = _qp(hess, jac, rhs, lo, hi, mu if mu > 0 else 10.0)
        if solved is None and hess.nnz:
            # The Lagrangian Hessian need not be convex; PIQP assumes it is. Convexify.
            hess = _convexified(hess)
            solved = _qp(hess, jac, rhs, lo, hi, mu if mu > 0 else 10.0)
        if solved is None:  # PIQP did not converge: a smaller, better conditioned region
            radius *= 0.25
            if radius < _MIN_RADIUS:
                return Status.FAILED, "SQP: the QP subproblem failed (PIQP)", it
            continue
        d, lam = solved
        # The penalty must exceed each segment's multipliers (then the L1 merit's minimisers
        # are the problem's). A violated row's multiplier is capped by the slack's price, so
        # only the others count: else mu doubles while a violation lasts (it reached 4.5e4
        # on a 1000-point path, and the run crawled).
        free = np.where(rhs >= 0, lam, 0.0)
        mu = max(mu, 2.0 * float(np.bincount(seg, free, minlength=m).max(initial=0.0)) + 1.0)
        # Predicted gain of the penalty: the QP's objective and the linearised violation.
        lin = np.zeros(m)
        np.maximum.at(lin, seg, rho + jac @ d)
        predicted = -(d.sum() + 0.5 * d @ (hess @ d)) + mu * (
            np.maximum(r - 1.0, 0.0).sum() - np.maximum(lin - 1.0, 0.0).sum())
        phi = _merit(x, r, mu)
        if predicted <= ftol * x.sum() and r.max() <= 1.0 + _FEAS_TOL:
            return Status.CONVERGED, "SQP: predicted gain below ftol", it
        y = x + d
        r_y = tracker.segment_ratios(y[None, :])[0][0]
        phi_y = _merit(y, r_y, mu)
        if phi - phi_y < _SOC_BELOW * predicted and r_y.max() > 1.0:
            # Second-order correction: the rows' curvature along d, moved to the right.
            rho_y = tracker.row_ratios(sens, y, seg, joint, order, tau)
            again = _qp(hess, jac, 1.0 - rho_y + jac @ d, lo, hi, mu if mu > 0 else 10.0)
            if again is not None:
                y2 = x + again[0]
                r_2 = tracker.segment_ratios(y2[None, :])[0][0]
                phi_2 = _merit(y2, r_2, mu)
                if phi_2 < phi_y:
                    d, y, r_y, phi_y = again[0], y2, r_2, phi_2
        gain = phi - phi_y
        if predicted > 0 and gain >= 0.1 * predicted:
            gains.append(gain)
            if len(gains) >= _STALL_ITERATIONS and r_y.max() <= 1.0 + _FEAS_TOL and sum(
                gains[-_STALL_ITERATIONS:]
            ) <= _STALL_RTOL * y.sum():
                return Status.CONVERGED, "SQP: converged (gain below 1e-9 of T)", it
            if len(gains) >= _SLOW_ITERATIONS and sum(gains[-_SLOW_ITERATIONS:]) <= (
                _SLOW_RTOL * y.sum()
            ):
                # Where a peak's maximiser keeps jumping between two places the model fails
                # by a little every step and the run crawls (seen on some random walks of
                # 300 and 1000 via points, ending 3e-6 of T above a run without this rule).
                return Status.CONVERGED, (
                    f"SQP: converged (the last {_SLOW_ITERATIONS} steps gained "
                    f"{sum(gains[-_SLOW_ITERATIONS:]) / y.sum():.1e} of T)"), it
            hit = np.max(np.abs(d) / x) >= 0.9 * radius
            last_step = np.abs(d) / x
            x, r, rows = y, r_y, None
            hess = _lagrangian_hessian(tracker, sens, x, lam, (seg, joint, order, tau))
            if gain >= 0.75 * predicted and hit:
                radius = min(2.0 * radius, MAX_STEP)
        else:
            radius = 0.25 * min(radius, float(np.max(np.abs(d) / x)))
            if radius < _MIN_RADIUS:
                return Status.CONVERGED, "SQP: trust region collapsed", it
    return Status.MAX_ITER, f"SQP: iteration limit {max_iter} reached", max_iter


def _lagrangian_hessian(
    tracker: _Tracker, sens: Sensitivity, x: FloatArray, lam: FloatArray,
    rows: tuple[IntArray, IntArray, IntArray, FloatArray],
) -> scipy.sparse.csc_matrix:
    """Banded Hessian of ``sum lambda_i rho_i`` at x over the rows with a positive lambda."""
    act = np.flatnonzero(lam > 1e-10 * max(float(lam.max(initial=0.0)), 1e-300))
    if act.size == 0:
        return scipy.sparse.csc_matrix((x.size, x.size))
    seg, joint, order, tau = (a[act] for a in rows)
    lim = tracker.limits[order - 1, joint]
    weight = lam[act]

    def gradient(xx: FloatArray) -> FloatArray:
        tracker.spend(1)  # one spline solve and one adjoint solve
        return sens.ratio_gradient(xx, seg, joint, order, tau, lim, weight)[1]

    return curvature.banded_hessian(gradient, x, gradient(x))
