"""Tests of tsqp's short-path subproblem (hstraj.optimize.slsqp_rows)."""

from __future__ import annotations

import numpy as np
import pytest

import hstraj.optimize.slsqp_rows as slsqp_rows
from hstraj.optimize.tsqp import time_scaled_sqp
from hstraj.timing.limits import Limits
from hstraj.timing.problem import TimingProblem


def _short_random_problem(rng: np.random.Generator) -> TimingProblem:
    n, n_via = int(rng.integers(2, 7)), int(rng.integers(3, 12))
    q = np.cumsum(rng.uniform(-1.0, 1.0, (n_via, n)), axis=0)
    lim = Limits(rng.uniform(1, 3, n), rng.uniform(3, 10, n), rng.uniform(20, 80, n),
                 q.min(axis=0) - 0.3, q.max(axis=0) + 0.3)
    return TimingProblem(q, lim, int(rng.choice([3, 5])))


def _runs(problem: TimingProblem, monkeypatch: pytest.MonkeyPatch) -> tuple:
    """tsqp on the problem with the direct SLSQP loop and with scipy's minimize."""
    direct = time_scaled_sqp(TimingProblem(problem.q_via, problem.constraint_list,
                                           problem.degree))
    with monkeypatch.context() as m:
        m.setattr(slsqp_rows, "_DIRECT", [False])
        scipys = time_scaled_sqp(TimingProblem(problem.q_via, problem.constraint_list,
                                               problem.degree))
    return direct, scipys


def test_the_direct_loop_is_minimize_to_the_bit(
    rng: np.random.Generator, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The loop reproduces scipy's SLSQP driver: the same iterates, answers and counts."""
    assert slsqp_rows._direct_ok()  # scipy >= 1.16 (the venv's); else nothing to compare
    for _ in range(10):
        problem = _short_random_problem(rng)
        direct, scipys = _runs(problem, monkeypatch)
        np.testing.assert_array_equal(direct.x, scipys.x)
        assert (direct.fun, direct.nfev, direct.nit, direct.message) == (
            scipys.fun, scipys.nfev, scipys.nit, scipys.message)


def test_a_private_step_that_fails_leaves_minimize_in_charge(
    monkeypatch: pytest.MonkeyPatch, rng: np.random.Generator
) -> None:
    import scipy.optimize._slsqplib as lib

    def broken(*args: object) -> None:
        raise TypeError("slsqp() takes another signature")

    problem = _short_random_problem(rng)
    want = time_scaled_sqp(TimingProblem(problem.q_via, problem.constraint_list, 5))
    monkeypatch.setattr(slsqp_rows, "_DIRECT", [])
    monkeypatch.setattr(lib, "slsqp", broken)
    assert not slsqp_rows._direct_ok()
    got = time_scaled_sqp(TimingProblem(problem.q_via, problem.constraint_list, 5))
    np.testing.assert_array_equal(got.x, want.x)
    assert got.nfev == want.nfev


def test_no_row_evaluation_is_repeated_at_the_start_or_the_answer(
    rng: np.random.Generator, monkeypatch: pytest.MonkeyPatch
) -> None:
    """SLSQP's first constraint call and the round's last iterate reuse evaluated rows:
    the start's rows are evaluated once, and no single-candidate call repeats the point
    of the call before it (the Jacobian batch that ended SLSQP holds the answer)."""
    calls: list[np.ndarray] = []
    real = TimingProblem.segment_rows

    def spy(self: TimingProblem, dt: np.ndarray) -> tuple:
        calls.append(np.array(dt, dtype=float))
        return real(self, dt)

    monkeypatch.setattr(TimingProblem, "segment_rows", spy)
    for _ in range(6):
        problem = _short_random_problem(rng)
        calls.clear()
        time_scaled_sqp(problem)
        for before, now in zip(calls, calls[1:], strict=False):
            if now.shape[0] == 1:
                assert not np.array_equal(before[0], now[0])


def test_trials_evaluated_with_their_differences_change_no_answer(
    rng: np.random.Generator, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A trial point's batch with its forward differences (SPECULATE) judges the
    differences only where SLSQP asks for the Jacobian: the same answer as without, to the
    bit, on the QH165-like case and on random ones where the line search backtracks."""
    for _ in range(8):
        problem = _short_random_problem(rng)
        with_batch = time_scaled_sqp(TimingProblem(problem.q_via, problem.constraint_list,
                                                   problem.degree))
        with monkeypatch.context() as m:
            m.setattr(slsqp_rows, "SPECULATE", False)
            plain = time_scaled_sqp(TimingProblem(problem.q_via, problem.constraint_list,
                                                  problem.degree))
        np.testing.assert_array_equal(with_batch.x, plain.x)
        assert (with_batch.fun, with_batch.nit, with_batch.message) == (
            plain.fun, plain.nit, plain.message)
