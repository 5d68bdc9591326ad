"""Tests of tsqp's sparse SQP for long paths (hstraj.optimize.sparse_sqp)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse
from scipy.optimize import minimize

import hstraj.optimize.sparse_sqp as sparse_sqp
import hstraj.optimize.tsqp as tsqp
from hstraj.optimize import curvature
from hstraj.optimize.base import Status
from hstraj.optimize.curvature import banded_hessian
from hstraj.optimize.tsqp import time_scaled_sqp
from hstraj.spline.endknot_sensitivity import sensitivity_for
from hstraj.timing.limits import Limits
from hstraj.timing.problem import TimingProblem


def _walk(
    rng: np.random.Generator, n_via: int, degree: int, extra_knots: bool = False
) -> TimingProblem:
    """A random UR5-like joint walk with the long-paths issue's limits."""
    q = np.radians(np.clip(np.cumsum(rng.uniform(-25, 25, (n_via, 6)), axis=0), -170, 170))
    lim = Limits(np.radians([180.0] * 6), np.radians([300.0] * 6), np.radians([1500.0] * 6))
    return TimingProblem(q, lim, degree, extra_knots=extra_knots)


def test_qp_matches_an_independent_solver(rng: np.random.Generator) -> None:
    """PIQP's step and objective against scipy's SLSQP on the same small convex QP."""
    m, rows = 8, 12
    a = rng.normal(size=(m, m))
    hess = a @ a.T / m + np.eye(m)
    jac = rng.uniform(-1, 1, (rows, m))
    rhs = rng.uniform(0.05, 0.5, rows)
    lo, hi = np.full(m, -0.3), np.full(m, 0.3)
    got = sparse_sqp._qp(scipy.sparse.csc_matrix(hess), scipy.sparse.csc_matrix(jac), rhs,
                          lo, hi, 10.0)
    assert got is not None
    d, lam = got
    ref = minimize(lambda v: v.sum() + 0.5 * v @ hess @ v, np.zeros(m),
                   jac=lambda v: 1.0 + hess @ v, bounds=list(zip(lo, hi, strict=True)),
                   constraints=[{"type": "ineq", "fun": lambda v: rhs - jac @ v,
                                 "jac": lambda v: -jac}],
                   method="SLSQP", options={"ftol": 1e-14, "maxiter": 500})
    np.testing.assert_allclose(d, ref.x, atol=1e-6)
    assert np.all(lam >= 0)
    # Complementarity: a multiplier only on a row at its bound.
    np.testing.assert_array_less(lam * (rhs - jac @ d), 1e-6)


def test_qp_slack_takes_what_the_trust_region_cannot_restore() -> None:
    """One row violated by 1 (rhs = -1) and a radius of 0.2 on each of two intervals: the
    QP moves both by -0.2 and carries the rest, 0.6, as slack (cost -0.4 + 10 * 0.6)."""
    jac = scipy.sparse.csc_matrix(np.array([[1.0, 1.0]]))
    got = sparse_sqp._qp(scipy.sparse.csc_matrix((2, 2)), jac, np.array([-1.0]),
                          np.full(2, -0.2), np.full(2, 0.2), 10.0)
    assert got is not None
    np.testing.assert_allclose(got[0], [-0.2, -0.2], atol=1e-7)
    assert got[1][0] == pytest.approx(10.0, rel=1e-6)  # the slack's price binds the row


def test_window_max() -> None:
    a = np.zeros(12)
    a[5] = 2.0
    out = sparse_sqp._window_max(a)
    np.testing.assert_array_equal(np.flatnonzero(out == 2.0), np.arange(5 - 3, 5 + 4))


@pytest.mark.parametrize("degree,extra_knots", [(3, False), (5, False), (3, True)])
def test_the_hessian_band_is_checked_not_assumed(
    rng: np.random.Generator, degree: int, extra_knots: bool
) -> None:
    """The grouped Hessian of a real Lagrangian (the active rows of a 40-interval walk)
    against dense central differences of the same exact gradient: within 1 % of its largest
    entry with `curvature.GROUPS` (11), and worse with the 7 groups used before (the
    end-knot cubic's too)."""
    problem = _walk(rng, 41, degree, extra_knots)
    sens = sensitivity_for(problem.q_via, degree, None, extra_knots)
    x = tsqp.saturate(lambda d: problem.segment_ratios(d)[0], problem.lower, sweeps=8)
    limits = tsqp._derivative_limits(problem)
    r = problem.segment_ratios(x[None, :])[0][0]
    seg, joint, order = (a.ravel() for a in np.meshgrid(
        np.arange(problem.n_vars), np.arange(6), np.arange(1, 4), indexing="ij"))
    row, tau, value = sens.extrema(x, seg, joint, order)
    lim = limits[order[row] - 1, joint[row]]
    rho = (value / lim) ** (1.0 / order[row])
    near = rho > 0.9 * r[seg[row]]
    seg, joint, order, tau = seg[row][near], joint[row][near], order[row][near], tau[near]
    lim = limits[order - 1, joint]
    weight = rng.uniform(0.1, 1.0, seg.size)

    def gradient(xx: np.ndarray) -> np.ndarray:
        return sens.ratio_gradient(xx, seg, joint, order, tau, lim, weight)[1]

    m = x.size
    dense = np.empty((m, m))
    for k in range(m):
        h = 1e-6 * x[k]
        e = np.zeros(m)
        e[k] = h
        dense[:, k] = (gradient(x + e) - gradient(x - e)) / (2 * h)
    dense = 0.5 * (dense + dense.T)
    scale = np.abs(dense).max()
    err = {g: np.abs(banded_hessian(gradient, x, gradient(x), groups=g).toarray() - dense).max()
           / scale for g in (7, curvature.GROUPS)}
    assert err[curvature.GROUPS] <= 1e-2
    assert err[curvature.GROUPS] < err[7]


def test_a_failing_qp_shrinks_the_region_and_then_gives_up(
    rng: np.random.Generator, monkeypatch: pytest.MonkeyPatch
) -> None:
    """PIQP failing every time: the run ends FAILED with a message naming it, and tsqp still
    returns its feasible start; failing once: the run recovers and reaches the same optimum."""
    problem = _walk(rng, 30, 5)
    clean = time_scaled_sqp(problem)
    assert clean.status == Status.CONVERGED
    real = sparse_sqp._qp
    monkeypatch.setattr(sparse_sqp, "_qp", lambda *a, **k: None)
    failed = time_scaled_sqp(problem)
    assert failed.status == Status.FAILED and "QP subproblem failed" in failed.message
    assert failed.success and np.isfinite(failed.fun) and failed.fun > clean.fun
    assert problem.evaluate(failed.x[None, :], scaled=False).feasible[0]
    calls = {"n": 0}

    def once(*args: object, **kwargs: object) -> object:
        calls["n"] += 1
        return None if calls["n"] == 1 else real(*args, **kwargs)

    monkeypatch.setattr(sparse_sqp, "_qp", once)
    again = time_scaled_sqp(problem)
    assert again.status == Status.CONVERGED
    assert again.fun == pytest.approx(clean.fun, rel=1e-9)


@pytest.mark.parametrize("degree,extra_knots", [(3, False), (5, False), (3, True)])
def test_converges_in_few_iterations_on_a_long_walk(
    rng: np.random.Generator, degree: int, extra_knots: bool
) -> None:
    """300 via points: converged (not stopped by the iteration limit) in at most 60
    iterations, feasible, and no better timing within 1e-6 among the uniformly shrunk
    answer's neighbours: shrinking every interval by 1e-6 breaks a limit."""
    problem = _walk(rng, 300, degree, extra_knots)
    res = time_scaled_sqp(problem)
    assert res.status == Status.CONVERGED, res.message
    assert res.nit <= 60
    assert problem.evaluate(res.x[None, :], scaled=False).feasible[0]
    assert not problem.evaluate(res.x[None, :] * (1 - 1e-6), scaled=False).feasible[0]
