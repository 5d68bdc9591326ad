"""Tests of the timing problem (hstraj.timing.problem): Eq. (14), limit modes, constraints."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import make_interp_spline

from hstraj.errors import PlanningError
from hstraj.spline.peaks import time_scale
from hstraj.timing.limits import Boundary, Limits
from hstraj.timing.problem import TimingProblem, eq14_lower_bounds


def _path(rng: np.random.Generator, n_via: int = 6, n: int = 3) -> np.ndarray:
    return np.cumsum(rng.uniform(-0.6, 0.6, (n_via, n)), axis=0)


def _limits(n: int = 3) -> Limits:
    return Limits(np.full(n, 1.5), np.full(n, 2.0), np.full(n, 4.0))


def _dense_peaks(q: np.ndarray, dt: np.ndarray, degree: int) -> np.ndarray:
    """Independent reference: scipy's clamped spline with zero end derivatives, sampled."""
    t = np.concatenate([[0.0], np.cumsum(dt)])
    k = degree
    bc = ([(1, np.zeros(q.shape[1]))], [(1, np.zeros(q.shape[1]))]) if k == 3 else (
        [(1, np.zeros(q.shape[1])), (2, np.zeros(q.shape[1]))],
        [(1, np.zeros(q.shape[1])), (2, np.zeros(q.shape[1]))],
    )
    knots = np.concatenate([[t[0]] * (k + 1), t[1:-1], [t[-1]] * (k + 1)])
    spl = make_interp_spline(t, q, k=k, t=knots, bc_type=bc)
    ts = np.linspace(0, t[-1], 20001)
    return np.array([np.abs(spl(ts, nu)).max(axis=0) for nu in (1, 2, 3)])


def test_eq14_lower_bound_by_hand() -> None:
    q = np.array([[0.0, 0.0], [1.0, -3.0], [1.0, -3.0], [0.5, -2.0]])
    v = np.array([2.0, 1.5])
    # max(|1|/2, |-3|/1.5) = 2; nothing moves -> 0; max(0.5/2, 1/1.5)
    np.testing.assert_allclose(eq14_lower_bounds(q, v), [2.0, 0.0, 1 / 1.5])


@pytest.mark.parametrize("degree", [3, 5])
def test_scaled_candidates_touch_their_limits(degree: int, rng: np.random.Generator) -> None:
    q = _path(rng)
    lim = _limits()
    problem = TimingProblem(q, lim, degree)
    shapes = rng.uniform(0.2, 3.0, (5, problem.n_vars))
    ev = problem.evaluate(shapes)
    assert np.all(ev.feasible)
    for dt in ev.dt:
        peaks = _dense_peaks(q, dt, degree)
        ratio = max((peaks[0] / lim.velocity).max(), (peaks[1] / lim.acceleration).max(),
                    (peaks[2] / lim.jerk).max())
        assert 1 - 2e-3 < ratio <= 1 + 1e-9


def test_penalty_ranks_every_infeasible_below_every_feasible(rng: np.random.Generator) -> None:
    problem = TimingProblem(_path(rng), _limits(), 5, limit_mode="penalty")
    x = rng.uniform(problem.lower, problem.upper, (200, problem.n_vars))
    ev = problem.evaluate(x, scaled=False)
    f = problem.objective(x)
    assert ev.feasible.any() and (~ev.feasible).any()
    assert f[~ev.feasible].min() > f[ev.feasible].max()
    np.testing.assert_allclose(f[ev.feasible], x[ev.feasible].sum(axis=1))


def test_constraints_agree_with_feasibility(rng: np.random.Generator) -> None:
    problem = TimingProblem(_path(rng), _limits(), 3, limit_mode="penalty")
    for x in rng.uniform(problem.lower, problem.upper, (50, problem.n_vars)):
        g = problem.constraints(x)
        assert (g.min() >= -1e-9) == problem.feasible(x)


def test_segment_ratios_give_the_time_scale(rng: np.random.Generator) -> None:
    problem = TimingProblem(_path(rng), _limits(), 5)
    x = rng.uniform(0.5, 2.0, (4, problem.n_vars))
    r, _ = problem.segment_ratios(x)
    # s* from the whole-trajectory peaks (spline.peaks.time_scale), a separate route
    s = time_scale(problem.evaluator.peaks_batch(x), _limits())
    np.testing.assert_allclose(r.max(axis=1), s, rtol=1e-12)


def test_default_upper_bounds_hold_feasible_timings(rng: np.random.Generator) -> None:
    problem = TimingProblem(_path(rng), _limits(), 5, limit_mode="penalty")
    assert np.all(problem.upper > problem.lower)
    assert problem.feasible(problem.upper / 2.0 * 1.0000001)


def test_scaled_mode_refuses_moving_boundaries(rng: np.random.Generator) -> None:
    n = 3
    b = Boundary(np.full(n, 0.1), np.zeros(n))
    with pytest.raises(PlanningError, match="rest-to-rest"):
        TimingProblem(_path(rng), _limits(), 5, b, limit_mode="scaled")
    problem = TimingProblem(_path(rng), _limits(), 5, b, limit_mode="penalty")
    assert problem.feasible(problem.upper)


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"limit_mode": "magic"}, "limit_mode"),
        ({"upper": [1.0]}, "upper bounds"),
        ({"upper": np.full(5, 1e-9)}, "exceed"),
        ({"min_interval": 0.0}, "min_interval"),
    ],
)
def test_bad_problem_options(kwargs: dict, words: str, rng: np.random.Generator) -> None:
    with pytest.raises(PlanningError, match=words):
        TimingProblem(_path(rng), _limits(), 5, **kwargs)
