"""Tests of hstraj.solve and its method registry (hstraj.methods): every method's options
are reachable, misuse raises, and the result says what ran."""

from __future__ import annotations

import numpy as np
import pytest

import hstraj
import hstraj.planner
from hstraj.methods import METHODS
from hstraj.optimize.base import Status
from hstraj.optimize.harmony import HarmonyOptions
from hstraj.optimize.sqp import SQPOptions
from hstraj.optimize.tsqp import TSQPOptions


def _problem(rng: np.random.Generator, **kw: object) -> hstraj.TimingProblem:
    q = np.cumsum(rng.uniform(-0.6, 0.6, (7, 3)), axis=0)
    lim = hstraj.Limits(np.full(3, 2.0), np.full(3, 6.0), np.full(3, 40.0))
    return hstraj.TimingProblem(q, lim, 5, **kw)  # type: ignore[arg-type]


def test_registry_names_and_options_classes() -> None:
    assert tuple(METHODS) == hstraj.planner.METHODS
    assert METHODS["tsqp"].options is TSQPOptions
    assert METHODS["sqp"].options is SQPOptions
    assert {METHODS[m].options for m in ("hs", "ihs", "nhs")} == {HarmonyOptions}


def test_options_of_another_method_are_refused(rng: np.random.Generator) -> None:
    with pytest.raises(hstraj.PlanningError, match="takes TSQPOptions"):
        hstraj.solve(_problem(rng), "tsqp", options=HarmonyOptions())
    with pytest.raises(hstraj.PlanningError, match="method must be one of"):
        hstraj.solve(_problem(rng), "newton")
    with pytest.raises(hstraj.PlanningError, match="TimingProblem"):
        hstraj.solve("case.toml")  # type: ignore[arg-type]


def test_tsqp_options_reach_slsqp(rng: np.random.Generator) -> None:
    problem = _problem(rng)
    full = hstraj.solve(problem)
    again = hstraj.TimingProblem(problem.q_via, problem.constraint_list, 5)
    one = hstraj.solve(again, options=TSQPOptions(max_iter=1))
    assert full.status == Status.CONVERGED and full.success
    assert one.status == Status.MAX_ITER and "Iteration limit" in one.message
    assert one.feasible and one.total_time >= full.total_time * (1 - 1e-9)
    with pytest.raises(hstraj.PlanningError, match="max_iter"):
        TSQPOptions(max_iter=0)


def test_harmony_x0_reaches_the_initial_memory(rng: np.random.Generator) -> None:
    problem = _problem(rng)
    good = hstraj.solve(problem).intervals  # tsqp's optimum, as a start

    def fresh() -> hstraj.TimingProblem:
        return hstraj.TimingProblem(problem.q_via, problem.constraint_list, 5)

    opts = HarmonyOptions(hms=10)  # 23: 2 set-up, 10 memory, 10 improvisations, 1 to scale
    without = hstraj.solve(fresh(), "hs", options=opts, seed=1, max_evals=23)
    with_x0 = hstraj.solve(fresh(), "hs", options=opts, seed=1, max_evals=23, x0=good)
    assert with_x0.total_time <= good.sum() * (1 + 1e-9)
    assert without.total_time > with_x0.total_time * 1.01


class _OwnVelocityLimit(hstraj.VelocityLimit):
    """A user's constraint (the same numbers), which tsqp's analytic Jacobians do not know."""


def test_tsqp_falls_back_to_sqp_and_says_so(rng: np.random.Generator) -> None:
    n = 3
    boundary = hstraj.Boundary(np.full(n, 0.1), np.zeros(n))
    # Built-in limits: tsqp covers the moving boundary itself (its sparse SQP).
    covered = hstraj.solve(_problem(rng, boundary=boundary, limit_mode="penalty"), "tsqp")
    assert covered.method == "tsqp" and covered.feasible
    q = np.cumsum(rng.uniform(-0.6, 0.6, (7, 3)), axis=0)
    own = [_OwnVelocityLimit(np.full(3, 2.0)), hstraj.AccelerationLimit(np.full(3, 6.0))]
    problem = hstraj.TimingProblem(q, own, 5, boundary, limit_mode="penalty")
    res = hstraj.solve(problem, "tsqp", max_evals=3000)
    assert res.method == "sqp" and res.requested_method == "tsqp"
    assert "SQP ran instead" in res.message
    d = res.to_dict()
    assert (d["method"], d["requested_method"]) == ("sqp", "tsqp")
    assert d["status"] == res.status and d["success"] == res.success
    assert d["status_name"] == Status(res.status).name


def test_plan_joints_is_solve_on_the_same_problem(rng: np.random.Generator) -> None:
    problem = _problem(rng)
    a = hstraj.solve(problem, "nhs", seed=4, max_evals=500)
    b = hstraj.plan_joints(problem.q_via, problem.limits, method="nhs", seed=4, max_evals=500)
    np.testing.assert_array_equal(a.intervals, b.intervals)
    assert a.evaluations == b.evaluations
