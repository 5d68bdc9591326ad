"""Tests of the SLSQP wrapper (hstraj.optimize.sqp): optima against analytic answers, counting,
budgets and stopping, and that no scipy exception leaks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hstraj.errors import PlanningError
from hstraj.optimize.base import History, Status
from hstraj.optimize.sqp import SQPOptions, sqp

# minimise sum(x) subject to sum(a_i / x_i^2) <= 1: x_i = sqrt(S) a_i^(1/3), f* = S^(3/2)
A = np.array([1.0, 2.0, 0.5, 3.0, 1.5])
S3 = float(np.sum(np.cbrt(A)))
X_STAR = math.sqrt(S3) * np.cbrt(A)
F_STAR = S3**1.5
BOX = [(0.5, 10.0)] * 5
START = np.full(5, 3.0)  # feasible: sum(A) / 9 < 1


def total(x: np.ndarray) -> float:
    return float(np.sum(x))


def margin(x: np.ndarray) -> np.ndarray:
    return np.array([1.0 - np.sum(A / x**2)])


def rosenbrock(x: np.ndarray) -> float:
    return float(100.0 * (x[1] - x[0] ** 2) ** 2 + (1.0 - x[0]) ** 2)


def rosenbrock_grad(x: np.ndarray) -> np.ndarray:
    return np.array([
        -400.0 * x[0] * (x[1] - x[0] ** 2) - 2.0 * (1.0 - x[0]),
        200.0 * (x[1] - x[0] ** 2),
    ])


class Counter:
    def __init__(self, fn):
        self.fn = fn
        self.calls = 0

    def __call__(self, x):
        self.calls += 1
        return self.fn(x)


@pytest.mark.parametrize("bounds", [[(-2, 2)] * 2, [(-np.inf, np.inf)] * 2])
def test_rosenbrock_with_gradient(bounds) -> None:
    r = sqp(rosenbrock, [-1.2, 1.0], bounds, jac=rosenbrock_grad)
    assert r.success and r.status == Status.CONVERGED
    np.testing.assert_allclose(r.x, [1.0, 1.0], atol=1e-4)
    assert r.fun < 1e-8
    assert r.nfun >= r.nit and r.ncon == 0 and r.njev > 0


@pytest.mark.parametrize("jac", [np.ones_like, None])
def test_linear_objective_under_peak_constraint(jac) -> None:
    f, g = Counter(total), Counter(margin)
    r = sqp(f, START, BOX, constraints=g, jac=jac)
    assert r.success and r.status == Status.CONVERGED
    np.testing.assert_allclose(r.x, X_STAR, rtol=1e-5)
    assert r.fun == pytest.approx(F_STAR, rel=1e-8)
    assert r.maxcv <= SQPOptions().feasibility_tol
    assert r.nfun == f.calls and r.ncon == g.calls and r.nfev == f.calls + g.calls
    if jac is None:  # finite differences cost k evaluations per gradient, counted
        assert r.nfun > 5 * r.nit


def test_infeasible_start_reaches_the_feasible_optimum() -> None:
    r = sqp(total, np.full(5, 0.6), BOX, constraints=margin, jac=np.ones_like)
    assert margin(np.full(5, 0.6))[0] < 0
    assert r.success and r.fun == pytest.approx(F_STAR, rel=1e-8)


@pytest.mark.parametrize("max_evals", [1, 7, 40, 100])
def test_max_evals_is_never_exceeded(max_evals: int) -> None:
    f, g = Counter(total), Counter(margin)
    r = sqp(f, START, BOX, constraints=g, max_evals=max_evals)
    assert f.calls + g.calls == r.nfev <= max_evals
    assert r.status == Status.MAX_EVALS
    if r.success:  # the best feasible point evaluated so far
        assert margin(r.x)[0] >= -1e-9 and r.fun == total(r.x)
    assert not np.isnan(r.fun) and np.all(np.isfinite(r.x))


def test_stop_below() -> None:
    full = sqp(total, START, BOX, constraints=margin, jac=np.ones_like)
    r = sqp(total, START, BOX, constraints=margin, jac=np.ones_like, stop_below=F_STAR + 0.5)
    assert r.status == Status.STOP_BELOW and r.success
    assert r.fun < F_STAR + 0.5 and margin(r.x)[0] >= -1e-9
    assert r.nfev < full.nfev
    assert r.history.best[-2] == r.fun and r.history.evaluations[-2] == r.nfev


def test_callback_stop_iteration() -> None:
    seen = []

    def cb(res):
        seen.append(res.nit)
        if res.nit == 2:
            raise StopIteration

    r = sqp(total, START, BOX, constraints=margin, jac=np.ones_like, callback=cb)
    assert r.status == Status.CALLBACK and seen == [1, 2] and r.nit == 2


def test_nan_objective_never_returns_nan() -> None:
    r = sqp(lambda x: float("nan"), START, BOX, constraints=margin)
    assert not r.success and r.status == Status.FAILED
    assert not np.isnan(r.fun) and np.all(np.isfinite(r.x))


def test_nan_later_keeps_the_best_point_so_far() -> None:
    finite = []

    def f(x):
        if np.sum(x) < 14.5:
            return float("nan")
        finite.append((total(x), margin(x)[0]))
        return total(x)

    r = sqp(f, START, BOX, constraints=margin, jac=np.ones_like)
    assert r.status == Status.FAILED and r.success and "nan" in r.message
    assert r.fun == min(v for v, m in finite if m >= -1e-9)
    assert margin(r.x)[0] >= -1e-9


def test_scipy_errors_become_a_status() -> None:
    calls = []

    def shifting(x):  # one constraint when SLSQP sizes the problem, two afterwards
        calls.append(1)
        return np.ones(1 if len(calls) == 1 else 2)

    r = sqp(total, START, BOX, constraints=shifting)
    assert r.status == Status.FAILED and "SLSQP failed" in r.message


def test_callers_errors_pass_through() -> None:
    class Boom(Exception):
        pass

    def f(x):
        raise Boom("from the model")

    with pytest.raises(Boom, match="from the model"):
        sqp(f, START, BOX)


@pytest.mark.parametrize(
    ("call", "words"),
    [
        (lambda: sqp(total, [1.0, 2.0], BOX), "x0 must have shape"),
        (lambda: sqp(total, np.full(5, 20.0), BOX), "outside the bounds"),
        (lambda: sqp(total, START, [(2, 1)] * 5), "lower bound exceeds"),
        (lambda: sqp(total, START, BOX, max_evals=0), "max_evals"),
        (lambda: sqp(total, START, BOX, stop_below=float("nan")), "stop_below"),
        (lambda: sqp(total, START, BOX, constraints=3), "callable"),
        (lambda: sqp(lambda x: x, START, BOX), "one number"),
        (lambda: sqp(total, START, BOX, constraints=lambda x: np.ones((2, 2))), "1-D"),
        (lambda: sqp(total, START, BOX, jac=lambda x: np.ones(2)), "jac must return"),
        (lambda: SQPOptions(ftol=0.0), "ftol"),
        (lambda: SQPOptions(maxiter=0), "maxiter"),
        (lambda: SQPOptions(feasibility_tol=-1.0), "feasibility_tol"),
        (lambda: sqp(total, START, BOX, options=object()), "SQPOptions"),
    ],
)
def test_bad_inputs_raise(call, words: str) -> None:
    with pytest.raises(PlanningError, match=words):
        call()


def test_iteration_limit_is_a_status() -> None:
    r = sqp(rosenbrock, [-1.2, 1.0], [(-2, 2)] * 2, jac=rosenbrock_grad,
            options=SQPOptions(maxiter=3))
    assert r.status == Status.MAX_ITER and r.nit == 3


def test_history_records_improvements_of_feasible_points() -> None:
    r = sqp(total, np.full(5, 0.6), BOX, constraints=margin, jac=np.ones_like)
    h = r.history
    assert isinstance(h, History) and len(h) >= 2
    assert np.all(np.diff(h.best) <= 0) and np.all(np.diff(h.evaluations) >= 0)
    assert np.all(h.best >= F_STAR * (1 - 1e-9))  # only feasible points are recorded
    assert h.best[-1] == r.fun and h.evaluations[-1] == r.nfev
