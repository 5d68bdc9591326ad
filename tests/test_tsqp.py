"""Tests of hstraj's time-scaled SQP (hstraj.optimize.tsqp)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.optimize import minimize

import hstraj.optimize.tsqp as tsqp
from hstraj.errors import PlanningError
from hstraj.io.case import bundled_case_path, load_case
from hstraj.optimize.base import Status
from hstraj.optimize.tsqp import saturate, time_scaled_sqp
from hstraj.timing.constraints import AccelerationLimit, VelocityLimit
from hstraj.timing.limits import Boundary, Limits
from hstraj.timing.problem import TimingProblem


@pytest.fixture(scope="module")
def case():
    c = load_case(bundled_case_path())
    q = np.radians(np.array(c.reference["joint_via_points"]))
    lim = Limits(c.velocity, c.acceleration, c.jerk, c.robot.position_lower,
                 c.robot.position_upper)
    return c, q, lim


@pytest.fixture(params=["dense", "sparse"])
def subproblem(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    """Run a test with each subproblem: SLSQP (short paths) and the sparse linear program."""
    if request.param == "sparse":
        monkeypatch.setattr(tsqp, "DENSE_MAX_INTERVALS", 0)
    return str(request.param)


@pytest.mark.parametrize("degree,key", [(5, "quintic"), (3, "cubic")])
def test_reaches_the_best_known_optimum(case, degree: int, key: str, subproblem: str) -> None:
    c, q, lim = case
    problem = TimingProblem(q, lim, degree)
    res = time_scaled_sqp(problem)
    ref = c.reference[f"{key}_total_time"]
    assert res.success
    # The reference comes from an independent many-start local search (6 digits).
    assert abs(res.fun - ref) <= 2e-5 * ref
    np.testing.assert_allclose(res.x, c.reference[f"{key}_intervals"], atol=2e-3)
    assert problem.evaluate(res.x[None, :], scaled=False).feasible[0]


def _random_problem(rng: np.random.Generator, n_via: int, n: int) -> TimingProblem:
    q = np.cumsum(rng.uniform(-1.0, 1.0, (n_via, n)), axis=0)
    lim = Limits(rng.uniform(0.5, 2, n), rng.uniform(0.5, 3, n), rng.uniform(1, 10, n))
    return TimingProblem(q, lim, 5)


def _many_start_best(problem, rng: np.random.Generator) -> float:
    """The lowest feasible total time of 12 SLSQP starts on the dense constraints [s]."""
    best = np.inf
    for x0 in rng.uniform(problem.lower, problem.upper, (12, problem.n_vars)):
        r = minimize(np.sum, x0, jac=np.ones_like, bounds=problem.bounds, method="SLSQP",
                     constraints=[{"type": "ineq", "fun": problem.constraints}],
                     options={"maxiter": 300, "ftol": 1e-12})
        if problem.constraints(r.x).min() >= -1e-9:
            best = min(best, r.x.sum())
    return best


def test_matches_a_many_start_reference(rng: np.random.Generator, subproblem: str) -> None:
    """On small random problems, as good as the best of 12 SLSQP starts (independent code)."""
    for _ in range(3):
        problem = _random_problem(rng, 4, 2)
        res = time_scaled_sqp(problem)
        best = _many_start_best(problem, rng)
        assert res.fun <= best * (1 + 1e-4)
        assert problem.evaluate(res.x[None, :], scaled=False).feasible[0]


def test_result_is_always_feasible_and_above_eq14(
    rng: np.random.Generator, subproblem: str
) -> None:
    for n_via in (2, 3, 10, 40):
        problem = _random_problem(rng, n_via, 3)
        res = time_scaled_sqp(problem, max_evals=3000)
        assert problem.evaluate(res.x[None, :], scaled=False).feasible[0]
        assert res.fun >= problem.lower.sum()
        assert res.nfev <= 3000


def test_budget_stop_below_and_callback(case, subproblem: str) -> None:
    _, q, lim = case
    res = time_scaled_sqp(TimingProblem(q, lim, 5), max_evals=12)
    assert res.status == Status.MAX_EVALS and res.nfev <= 12 and res.success
    res = time_scaled_sqp(TimingProblem(q, lim, 5), stop_below=6.6)
    assert res.status == Status.STOP_BELOW and res.fun < 6.6

    def stop(_):
        raise StopIteration

    res = time_scaled_sqp(TimingProblem(q, lim, 5), callback=stop)
    assert res.status == Status.CALLBACK and np.isfinite(res.fun)


def test_saturate_improves_on_the_scaled_start(case) -> None:
    _, q, lim = case
    problem = TimingProblem(q, lim, 5)
    start = problem.lower * problem.segment_ratios(problem.lower[None, :])[0].max()
    sat = saturate(lambda x: problem.segment_ratios(x)[0], problem.lower)
    assert sat.sum() <= start.sum() * (1 + 1e-12)
    assert problem.evaluate(sat[None, :] * (1 + 1e-9), scaled=False).feasible[0]


class _OwnVelocityLimit(VelocityLimit):
    """A user's constraint (the same numbers), which the analytic Jacobians do not know."""


def test_refuses_moving_boundaries_it_has_no_jacobians_for() -> None:
    """A user constraint with non-zero end velocities: nothing to differentiate, no scaling."""
    q = np.array([[0.0, 0.0], [0.5, -0.3], [1.0, 0.2], [0.4, 0.9]])
    own = [_OwnVelocityLimit(np.ones(2)), AccelerationLimit(np.full(2, 2.0))]
    b = Boundary(np.full(2, 0.1), np.zeros(2))
    problem = TimingProblem(q, own, 5, b, limit_mode="penalty")
    with pytest.raises(PlanningError, match="rest-to-rest"):
        time_scaled_sqp(problem)


def _moving_problem(
    rng: np.random.Generator, n_via: int, n: int, degree: int, extra_knots: bool = False
) -> TimingProblem:
    """A random walk with non-zero end velocities (and accelerations: quintic, end knots)."""
    q = np.cumsum(rng.uniform(-1.0, 1.0, (n_via, n)), axis=0)
    v, a = rng.uniform(0.5, 2, n), rng.uniform(0.5, 3, n)
    lim = Limits(v, a, rng.uniform(1, 10, n))
    v0, v1 = rng.uniform(-0.4, 0.4, (2, n)) * v
    a0, a1 = (rng.uniform(-0.4, 0.4, (2, n)) * a if degree == 5 or extra_knots
              else np.zeros((2, n)))
    return TimingProblem(q, lim, degree, Boundary(v0, v1, a0, a1), limit_mode="penalty",
                         extra_knots=extra_knots)


@pytest.mark.parametrize("degree,extra_knots", [(3, False), (5, False), (3, True)])
def test_moving_boundaries_match_a_many_start_reference(
    rng: np.random.Generator, degree: int, extra_knots: bool
) -> None:
    """Non-zero end velocities (and accelerations, quintic): nothing is time-scaled, the
    sparse SQP runs; it ends within the limits by the exact check, the boundary met, and
    as low as the best of 12 SLSQP starts on the problem's dense constraints (finite
    differences of the evaluator, independent of the analytic Jacobians)."""
    from hstraj.methods import solve

    for n_via in (3, 7):
        problem = _moving_problem(rng, n_via, 2, degree, extra_knots)
        res = time_scaled_sqp(problem)
        assert res.success and "SQP:" in res.message and "SLSQP" not in res.message
        best = _many_start_best(problem, rng)
        assert res.fun <= best * (1 + 1e-6)
        plan = solve(problem, "tsqp")
        assert plan.method == "tsqp" and plan.feasible and "SQP ran instead" not in plan.message
        assert plan.total_time == pytest.approx(res.fun, rel=1e-12)
        b = problem.boundary
        ends = plan.trajectory(np.array([0.0, plan.total_time]), 1)
        np.testing.assert_allclose(ends, [b.start_velocity, b.end_velocity], atol=1e-9)
        if degree == 5 or extra_knots:
            ends = plan.trajectory(np.array([0.0, plan.total_time]), 2)
            np.testing.assert_allclose(ends, [b.start_acceleration, b.end_acceleration],
                                       atol=1e-9)


def test_moving_boundaries_near_the_limits_are_no_worse_than_the_papers_sqp() -> None:
    """Ends at 50 to 98 % of the limits, where the feasible intervals of the first and last
    segments form a narrow window (too short breaks the acceleration or jerk, too long the
    velocity the boundary carries on with): tsqp ends feasible by the exact check, at or
    below the paper's SQP (the route before) wherever that is feasible. Seeded: these
    draws held a 3-point quintic whose stretched start never became feasible (then tsqp
    found nothing) and a 20-point one whose iterates stayed 1e-4 over the limits (then it
    kept its start, 52 % above)."""
    from hstraj import HstrajError
    from hstraj.methods import solve

    rng = np.random.default_rng(5)
    compared = 0
    for trial in range(10):
        n, n_via = int(rng.integers(1, 4)), int(rng.integers(2, 40))
        degree, extra = (3, True) if trial % 4 == 2 else ([3, 5][trial % 2], False)
        q = np.cumsum(rng.uniform(-1, 1, (n_via, n)), axis=0)
        v, a, j = rng.uniform(0.5, 2, n), rng.uniform(0.5, 3, n), rng.uniform(1, 10, n)
        f = rng.uniform(0.5, 0.98)
        v0, v1 = rng.choice([-1, 1], (2, n)) * f * v
        a0, a1 = (rng.choice([-1, 1], (2, n)) * f * a if degree == 5 or extra
                  else np.zeros((2, n)))

        def problem() -> TimingProblem:
            return TimingProblem(q, Limits(v, a, j), degree, Boundary(v0, v1, a0, a1),  # noqa: B023
                                 limit_mode="penalty", extra_knots=extra)  # noqa: B023

        if n_via > 20:  # the paper's SQP (dense differences) takes seconds there
            continue
        try:
            problem()
        except HstrajError:  # no timing meets these ends at all
            continue
        ours, paper = solve(problem(), "tsqp"), solve(problem(), "sqp")
        assert ours.method == "tsqp" and ours.feasible
        if paper.feasible:
            compared += 1
            assert ours.total_time <= paper.total_time * (1 + 1e-6)
    assert compared >= 3


def test_end_knot_cubic_long_path_matches_the_dense_route(
    rng: np.random.Generator, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The end-knot cubic rest to rest above 10 intervals: the sparse SQP (its exact
    Jacobians) ends where SLSQP on dense finite differences ends (the route before), or
    lower, feasible by the exact check."""
    from hstraj.methods import solve

    q = np.radians(np.clip(np.cumsum(rng.uniform(-25, 25, (24, 4)), axis=0), -170, 170))
    lim = Limits(np.radians([180.0] * 4), np.radians([300.0] * 4), np.radians([1500.0] * 4))
    sparse = time_scaled_sqp(TimingProblem(q, lim, 3, extra_knots=True))
    assert "SQP:" in sparse.message and "SLSQP" not in sparse.message
    plan = solve(TimingProblem(q, lim, 3, extra_knots=True), "tsqp")
    assert plan.feasible and plan.total_time == pytest.approx(sparse.fun, rel=1e-12)
    monkeypatch.setattr(tsqp, "sparse_eligible", lambda _: False)
    dense = time_scaled_sqp(TimingProblem(q, lim, 3, extra_knots=True))
    assert "SLSQP" in dense.message
    assert sparse.fun <= dense.fun * (1 + 1e-6)
    assert sparse.fun >= dense.fun * (1 - 1e-6)  # the same optimum (measured: 3e-8 lower)


def _ur5_like_walk(rng: np.random.Generator, n_via: int, degree: int) -> TimingProblem:
    """A random joint walk with the long-paths issue's UR5 limits (180, 300, 1500 deg/s^k)."""
    q = np.radians(np.clip(np.cumsum(rng.uniform(-25, 25, (n_via, 6)), axis=0), -170, 170))
    lim = Limits(np.radians([180.0] * 6), np.radians([300.0] * 6), np.radians([1500.0] * 6))
    return TimingProblem(q, lim, degree)


@pytest.mark.parametrize("degree", [3, 5])
def test_a_kink_between_two_maxima_does_not_stall(rng: np.random.Generator, degree: int) -> None:
    """Regression of the sparse path: with one linearised row per (segment, joint,
    derivative) the trust region collapsed 1e-4 to 3e-3 above the optimum where a peak
    jumped between two local maxima; every local maximum is a row now. Reference: the best
    of 6 SLSQP starts on every per-segment peak (the dense path's constraints)."""
    problem = _ur5_like_walk(rng, 20, degree)
    res = time_scaled_sqp(problem)
    assert problem.n_vars > tsqp.DENSE_MAX_INTERVALS  # the sparse path
    best = np.inf
    for x0 in rng.uniform(problem.lower, problem.upper, (6, problem.n_vars)):
        r = minimize(np.sum, x0, jac=np.ones_like, bounds=problem.bounds, method="SLSQP",
                     constraints=[{"type": "ineq",
                                   "fun": lambda x: 1.0 - problem.segment_ratios(x)[0][0]}],
                     options={"maxiter": 500, "ftol": 1e-12})
        s = problem.segment_ratios(r.x)[0].max()
        best = min(best, r.x.sum() * s)
    assert res.fun <= best * (1 + 1e-6)
    assert problem.evaluate(res.x[None, :], scaled=False).feasible[0]


@pytest.mark.parametrize("degree", [3, 5])
def test_long_random_path_with_the_default_cache(rng: np.random.Generator, degree: int) -> None:
    """200 via points (the KeyError of a 4096-row cache cleared mid-Jacobian, once)."""
    problem = _ur5_like_walk(rng, 200, degree)
    res = time_scaled_sqp(problem, max_evals=9000)
    assert res.success and res.status == Status.CONVERGED
    assert problem.evaluate(res.x[None, :], scaled=False).feasible[0]


def test_message_says_it_is_tsqp(case) -> None:
    # issue 12 item 8: the message names hstraj's method, not only the SLSQP inside it.
    _, q, lim = case
    problem = TimingProblem(q, lim, 5)
    res = time_scaled_sqp(problem, max_evals=2000)
    assert res.message.startswith("tsqp"), res.message


def _short_random_problem(rng: np.random.Generator) -> TimingProblem:
    n, n_via = int(rng.integers(2, 7)), int(rng.integers(3, 12))
    q = np.cumsum(rng.uniform(-1.0, 1.0, (n_via, n)), axis=0)
    lim = Limits(rng.uniform(1, 3, n), rng.uniform(3, 10, n), rng.uniform(20, 80, n))
    return TimingProblem(q, lim, int(rng.choice([3, 5])))


def test_short_paths_converge_where_joints_trade_the_tightest_limit(
    rng: np.random.Generator, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Regression of the dense path: SLSQP on each segment's tightest ratio (a maximum over
    joints and derivatives, not smooth where two trade places) hit its 200-iteration limit
    on 8 of 31 random 2-10 interval problems (2600-4000 evaluations); on the rows of
    `segment_rows` every one converges, to the answer of the sparse path (its own rows: one
    per local peak, linear programs with Newton steps)."""
    for _ in range(12):
        problem = _short_random_problem(rng)
        res = time_scaled_sqp(problem)
        assert res.status == Status.CONVERGED, res.message
        assert res.nfev < 1500, res.message
        assert problem.evaluate(res.x[None, :], scaled=False).feasible[0]
        with monkeypatch.context() as m:
            m.setattr(tsqp, "DENSE_MAX_INTERVALS", 0)
            other = time_scaled_sqp(TimingProblem(problem.q_via, problem.constraint_list,
                                                  problem.degree))
        assert res.fun <= other.fun * (1 + 1e-7)


def test_segment_rows_are_the_segment_ratios_before_their_maximum(
    rng: np.random.Generator,
) -> None:
    for _ in range(4):
        problem = _short_random_problem(rng)
        dt = rng.uniform(0.5, 2.0, (5, problem.n_vars))
        rows, excess = problem.segment_rows(dt)
        r, excess2 = problem.segment_ratios(dt)
        assert rows.shape == (5, 3 * problem.n_joints * problem.n_vars)
        np.testing.assert_allclose(rows.reshape(5, -1, problem.n_vars).max(axis=1), r,
                                   rtol=1e-14)
        np.testing.assert_array_equal(excess, excess2)


@pytest.mark.parametrize("n_via", [5, 40])
def test_a_path_that_does_not_move_takes_the_lower_bounds(n_via: int) -> None:
    """Every joint still at every via point (found by probing: 40 of them made the sparse
    path divide 0 / 0 and end FAILED): any timing meets the limits, so the answer is the
    intervals' lower bounds, on either subproblem, without a warning."""
    lim = Limits(np.full(3, 2.0), np.full(3, 6.0), np.full(3, 40.0))
    problem = TimingProblem(np.ones((n_via, 3)), lim, 5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = time_scaled_sqp(problem)
    assert res.status == Status.CONVERGED, res.message
    np.testing.assert_allclose(res.x, problem.lower, rtol=1e-12)
    assert res.fun == pytest.approx(problem.lower.sum(), rel=1e-12)
