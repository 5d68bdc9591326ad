"""tsqp's subproblem on short paths: SLSQP on the per-segment rows that can bind.

Up to `hstraj.optimize.tsqp.DENSE_MAX_INTERVALS` intervals (and for constraints the analytic
Jacobians do not cover) tsqp minimises ``sum(dt)`` by SLSQP on one constraint per segment,
joint and limit (`TimingProblem.segment_rows`), with the Jacobian as one batch of m + 1
candidates through the batched evaluator, which at this size costs less than the analytic
Jacobian. One row per segment (its tightest ratio) would be fewer, but not smooth where two
joints trade that segment's tightest limit: there SLSQP zigzags until its iteration limit
(200 iterations, 2600-4000 evaluations on random 6-10 interval paths that the rows solve in
under 20 iterations). SLSQP's subproblem grows costly past some 60 rows (0.3 -> 7 ms per
iteration from 50 to 100 rows), so it is given the rows within `_DENSE_BAND` of their
segment's tightest; if a row left out comes near binding its segment at the answer
(`_DENSE_RECHOOSE`), the rows are chosen again there and SLSQP goes on. A line search's
first trial point is evaluated in one batch with the points of its forward differences
(`SPECULATE`), since SLSQP asks for the Jacobian there next when it takes the step.

SLSQP's reverse-communication loop runs here (`_slsqp_loop`) rather than through
`scipy.optimize.minimize`, whose wrappers (the objective's memoisation and bound clipping,
the constraints' re-shaping, the bounds' conversion) cost about 0.5 ms of the 3 ms QH165
plan. The loop makes the calls of scipy's `_minimize_slsqp` in the same order on the same
arrays, so every iterate is the same to the bit; it reaches into scipy's private C step,
so it is used only once it has reproduced `minimize` on a probe problem in this process
(`_direct_ok`), and `minimize` runs otherwise.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import OptimizeResult, minimize

from hstraj.optimize.base import Status

if TYPE_CHECKING:
    from hstraj.optimize.tsqp import _Tracker

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
Rows = Callable[[FloatArray], FloatArray]

# SLSQP's rows: those within this fraction of their segment's tightest ratio (all ratios are
# on the time-scaling scale, so the fraction does not change when the timing is stretched),
# re-chosen at most this many times.
_DENSE_BAND = 0.6
_DENSE_ROUNDS = 3
_DENSE_RECHOOSE = 0.99  # a row left out above this fraction of its segment's kept rows
#: Whether a trial point is evaluated with its forward differences' points (`_slsqp_rows`).
SPECULATE = True

#: scipy's exit messages of SLSQP by mode (`scipy.optimize._slsqp_py`).
_EXIT_MODES = {
    -1: "Gradient evaluation required (g & a)",
    0: "Optimization terminated successfully",
    1: "Function evaluation required (f & c)",
    2: "More equality constraints than independent variables",
    3: "More than 3*n iterations in LSQ subproblem",
    4: "Inequality constraints incompatible",
    5: "Singular matrix E in LSQ subproblem",
    6: "Singular matrix C in LSQ subproblem",
    7: "Rank-deficient equality constraint subproblem HFTI",
    8: "Positive directional derivative for linesearch",
    9: "Iteration limit reached",
}


def dense(
    tracker: _Tracker, sens: object, start: FloatArray, max_iter: int, ftol: float,
) -> tuple[Status, str, int]:
    """SLSQP on the segments' ratios that can bind, forward-difference Jacobians.

    Args:
        tracker: tsqp's counting evaluator of the problem.
        sens: unused (the analytic Jacobian does not pay at this size).
        start: feasible start intervals (m,) [s], within the bounds.
        max_iter: SLSQP's iteration limit per round.
        ftol: SLSQP's tolerance on the objective.

    Returns:
        Status, message and the iterations of every round.
    """
    del sens
    problem = tracker.problem
    m = problem.n_vars
    x = start
    rows, excess = tracker.segment_rows(x[None, :])
    at_x = (rows[0], float(excess[0]))
    keep = np.zeros(rows.shape[1], dtype=bool)
    res = None
    nit = 0
    for _ in range(_DENSE_ROUNDS):
        all_rows = at_x[0]
        if res is not None:
            kept_max = _segment_max(np.where(keep, all_rows, 0.0), m)
            if not np.any(~keep & (all_rows > _DENSE_RECHOOSE * kept_max)):
                break  # no row left out comes near binding its segment
        keep |= all_rows >= _DENSE_BAND * _segment_max(all_rows, m)
        res, last = _slsqp_rows(tracker, np.flatnonzero(keep), x, at_x, max_iter, ftol)
        nit += int(res.nit)
        x = np.clip(np.asarray(res.x, dtype=float), problem.lower, problem.upper)
        # The last iterate's rows: SLSQP converges after a Jacobian, which evaluated them
        # (else they cost one evaluation).
        known = last.get(x.tobytes())
        if known is not None:
            at_x = known[0], known[1]
        else:
            rows, excess = tracker.segment_rows(x[None, :])
            at_x = rows[0], float(excess[0])
    assert res is not None
    status = Status.CONVERGED if res.success else Status.MAX_ITER
    return status, f"SLSQP: {res.message}", nit


def _segment_max(rows: FloatArray, m: int) -> FloatArray:
    """Each row's segment maximum, row by row: rows (R,) are blocks of the m intervals."""
    return np.tile(rows.reshape(-1, m).max(axis=0), rows.size // m)


def _slsqp_rows(
    tracker: _Tracker, keep: IntArray, start: FloatArray, at_start: tuple[FloatArray, float],
    max_iter: int, ftol: float,
) -> tuple[OptimizeResult, dict[bytes, tuple[FloatArray, float, FloatArray]]]:
    """One SLSQP run on the rows ``keep`` of `TimingProblem.segment_rows` (and the excess).

    Args:
        tracker: tsqp's counting evaluator.
        keep: the rows SLSQP is given (k,).
        start: start intervals (m,) [s], within the bounds.
        at_start: every row at ``start`` (R,) and its excess (evaluated: not again).
        max_iter: SLSQP's iteration limit.
        ftol: SLSQP's tolerance on the objective.

    Returns:
        SLSQP's result and, by ``x.tobytes()``, the last point whose rows were evaluated:
        every row (R,), the excess and SLSQP's constraint vector (k + 1,).
    """
    # One entry: SLSQP asks for the constraints and then the Jacobian at the same point.
    last: dict[bytes, tuple[FloatArray, float, FloatArray]] = {}
    # A trial point is evaluated in one batch with its forward differences' points: SLSQP
    # asks for the Jacobian next where it accepts the trial (each of the QH165 plan's
    # steps), and one call of m + 1 candidates costs less than a call of 1 and one of m.
    # The differences' points are judged for the best point only if the Jacobian is asked
    # for, so the best point is what SLSQP's own calls give (and the answer with it). Only
    # a line search's first trial, and only while the last line search took its first: on
    # paths where SLSQP zigzags the first trials are refused (the batch would be wasted).
    pending: list[tuple[bytes, FloatArray, FloatArray, FloatArray, FloatArray]] = []
    first = True  # the next trial is a line search's first (a Jacobian came last)
    taken = SPECULATE  # the last line search took its first trial
    first_trial = False  # the last trial was a first

    def remember(x: FloatArray, r: FloatArray, excess: float) -> FloatArray:
        out = np.empty(keep.shape[0] + 1)
        np.subtract(1.0, r[keep], out=out[:-1])
        out[-1] = -excess
        last.clear()
        last[x.tobytes()] = (r, excess, out)
        return out

    def differences(x: FloatArray) -> tuple[FloatArray, FloatArray]:
        h = 1e-7 * np.maximum(1.0, np.abs(x))
        return h, x + np.diag(h)

    def constraints(x: FloatArray) -> FloatArray:
        nonlocal first, taken, first_trial
        key = x.tobytes()
        got = last.get(key)
        if got is not None:
            return got[2]
        speculate = first and taken
        if not first and first_trial:  # a second trial: the first was refused
            taken = False
        first_trial, first = first, False
        if not speculate:
            r, excess = tracker.segment_rows(x[None, :])
            return remember(x, r[0], float(excess[0]))
        h, shifted = differences(x)
        points = np.concatenate((x[None, :], shifted))
        r, excess = tracker.segment_rows(points, judged=1)
        pending[:] = [(key, h, points[1:], r[1:], excess[1:])]
        return remember(x, r[0], float(excess[0]))

    def jacobian(x: FloatArray) -> FloatArray:
        nonlocal first, taken, first_trial
        key = x.tobytes()
        if key not in last:  # not met: SLSQP asks where it asked for the constraints
            constraints(x)
        taken = taken or (first_trial and SPECULATE)
        first, first_trial = True, False
        if pending and pending[0][0] == key:
            _, h, points, r, excess = pending[0]
            tracker.keep_best(points, r, excess)
        else:
            h, points = differences(x)
            r, excess = tracker.segment_rows(points)
        pending.clear()
        g = np.empty((r.shape[0], keep.shape[0] + 1))
        np.subtract(1.0, r[:, keep], out=g[:, :-1])
        np.negative(excess, out=g[:, -1])
        return np.asarray(((g - last[key][2]) / h[:, None]).T)

    remember(start, *at_start)
    lower, upper = tracker.problem.lower, tracker.problem.upper
    run = _slsqp_loop if _direct_ok() else _slsqp_minimize
    return run(constraints, jacobian, start, lower, upper, max_iter, ftol), last


def _slsqp_minimize(
    constraints: Rows, jacobian: Rows, start: FloatArray, lower: FloatArray,
    upper: FloatArray, max_iter: int, ftol: float,
) -> OptimizeResult:
    """``min sum(x)`` s.t. ``constraints(x) >= 0`` and the bounds, by `scipy.optimize.minimize`."""
    return minimize(
        lambda x: float(np.sum(x)), start, jac=lambda x: np.ones_like(x),
        bounds=np.column_stack([lower, upper]), method="SLSQP",
        constraints=[{"type": "ineq", "fun": constraints, "jac": jacobian}],
        options={"maxiter": max_iter, "ftol": ftol},
    )


def _slsqp_loop(
    constraints: Rows, jacobian: Rows, start: FloatArray, lower: FloatArray,
    upper: FloatArray, max_iter: int, ftol: float,
) -> OptimizeResult:
    """`_slsqp_minimize` by scipy's C step directly: `_minimize_slsqp`'s calls, in its order.

    scipy >= 1.16 (`scipy.optimize._slsqp_py`): the state lives in a dict, the step asks
    for the objective and constraints (mode 1) or their gradients (mode -1) at x, which it
    changes in place, and stops on any other mode. The objective is ``sum(x)``, its gradient
    ones; the bounds are finite (no NaN markers needed).
    """
    from scipy.optimize._slsqplib import slsqp  # private: see `_direct_ok`

    x = np.clip(np.array(start, dtype=float), lower, upper)
    d = np.array(constraints(x), dtype=float)
    n, m = x.size, d.size
    state: dict[str, Any] = {
        "acc": ftol, "alpha": 0.0, "f0": 0.0, "gs": 0.0, "h1": 0.0, "h2": 0.0, "h3": 0.0,
        "h4": 0.0, "t": 0.0, "t0": 0.0, "tol": 10.0 * ftol, "exact": 0, "inconsistent": 0,
        "reset": 0, "iter": 0, "itermax": int(max_iter), "line": 0, "m": m, "meq": 0,
        "mode": 0, "n": n,
    }
    # scipy's workspace sizes for meq = 0 (`_minimize_slsqp`).
    buffer = np.zeros(max(n * (n + 1) // 2 + 3 * m * n + 9 * m + 8 * n * n + 35 * n + 28, 1))
    indices = np.zeros(max(m + 2 * n + 2, 1), dtype=np.int32)
    mult = np.zeros(max(1, m + 2 * n + 2))
    xl, xu = np.array(lower, dtype=float), np.array(upper, dtype=float)
    fx, g = float(np.sum(x)), np.ones(n)
    c = np.zeros((max(1, m), n), order="F")
    c[:] = jacobian(x)
    d[:] = constraints(x)
    while True:
        slsqp(state, fx, g, c, d, x, mult, xl, xu, buffer, indices)
        mode = state["mode"]
        if mode == 1:
            fx = float(np.sum(x))
            d[:] = constraints(x)
        elif mode == -1:
            g = np.ones(n)
            c[:] = jacobian(x)
        else:
            break
    return OptimizeResult(
        x=x, fun=fx, nit=state["iter"], status=mode, success=mode == 0,
        message=_EXIT_MODES.get(mode, f"SLSQP exit mode {mode}"),
    )


_DIRECT: list[bool] = []  # the verdict of `_direct_ok`, once per process


def _direct_ok() -> bool:
    """Whether `_slsqp_loop` reproduces `_slsqp_minimize` here (checked once, on a probe).

    The probes: three variables under two smooth rows, once with a line search that
    backtracks and once ending on a bound; any difference in x, nit or the message, or an
    error of the private step, keeps `minimize`. They cost about 3 ms, once per process.
    """
    if not _DIRECT:
        def rows(x: FloatArray) -> FloatArray:
            return np.array([1.0 - 1.0 / (x[0] * x[1]) - 0.2 / x[2], 1.0 - 0.5 / x[1] ** 2])

        def rows_jac(x: FloatArray) -> FloatArray:
            return np.array([[1.0 / (x[0] ** 2 * x[1]), 1.0 / (x[0] * x[1] ** 2),
                              0.2 / x[2] ** 2], [0.0, 1.0 / x[1] ** 3, 0.0]])

        same = True
        for bound in (0.5, 0.7):
            probe = (np.full(3, 2.0), np.array([0.1, 0.1, bound]), np.full(3, 5.0), 100, 1e-12)
            try:
                a = _slsqp_loop(rows, rows_jac, *probe)
                b = _slsqp_minimize(rows, rows_jac, *probe)
            except Exception:  # noqa: BLE001 (any failure of the private step: not used)
                same = False
                break
            same &= (np.array_equal(a.x, b.x) and a.nit == b.nit and a.message == b.message
                     and a.success == b.success)
        _DIRECT.append(bool(same))
    return _DIRECT[0]
