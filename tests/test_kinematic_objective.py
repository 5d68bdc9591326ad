"""The one-candidate fast path (hstraj.timing.kinematic_objective) against the general path.

The same `TimingProblem` is asked twice, once with the fast path and once with it switched
off (the general constraint layer, `SegmentBatch` and `Constraint` objects); objective,
evaluation and the evaluation count must agree bit for bit, for feasible, infeasible and
refused candidates, in both limit modes and for every spline form.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from hstraj.timing.constraints import (
    AccelerationLimit,
    Constraint,
    JerkLimit,
    PositionRange,
    SegmentBatch,
    VelocityLimit,
)
from hstraj.timing.limits import Limits
from hstraj.timing.problem import TimingProblem


def _problems(q, limits, mode, degree, extra):
    fast = TimingProblem(q, limits, degree, limit_mode=mode, extra_knots=extra)
    general = copy.copy(fast)
    general._single = None
    return fast, general


@pytest.mark.parametrize("mode", ["scaled", "penalty"])
@pytest.mark.parametrize(("degree", "extra"), [(5, False), (3, False), (3, True)])
@pytest.mark.parametrize("bounded", [True, False])
def test_fast_path_equals_the_general_path(rng, mode, degree, extra, bounded):
    n_via, n = 7, 3
    q = np.cumsum(rng.normal(scale=0.4, size=(n_via, n)), axis=0)
    v, a, j = np.full(n, 1.5), np.full(n, 3.0), np.full(n, 9.0)
    probe = TimingProblem(q, Limits(v, a, j), degree, extra_knots=extra)
    xs = probe.lower + rng.random((60, probe.n_vars)) * (probe.upper - probe.lower)
    xs[:5] *= 0.3  # below the lower bounds: infeasible in penalty mode
    xs[5, 2] = 1e-9  # so short that the quintic refuses it (ill-conditioned)
    xs[6, 1] = -1.0  # not an interval at all: refused by the spline
    lower, upper = q.min(axis=0) - 10.0, q.max(axis=0) + 10.0
    if bounded:  # a bound that the position range of some candidates crosses
        low = probe.evaluator.peaks_batch(xs[7:])["position_min"]
        lower = np.minimum(np.median(low, axis=0), q.min(axis=0))
    limits = Limits(v, a, j, lower, upper)
    fast, general = _problems(q, limits, mode, degree, extra)
    assert fast._single is not None
    feasible = 0
    for x in xs:
        a, b = fast.objective(x), general.objective(x)
        assert a == b or (np.isinf(a) and np.isinf(b)), (a, b)
        ea, eb = fast.evaluate(x), general.evaluate(x)
        for key in ("dt", "total_time", "ratio", "excess"):
            np.testing.assert_array_equal(getattr(ea, key), getattr(eb, key))
        ok = fast.feasible(x)
        assert ok == general.feasible(x)
        feasible += bool(ok)
    assert fast.evaluations == general.evaluations
    assert 0 < feasible < len(xs)  # both kinds were compared


@pytest.mark.parametrize(("degree", "extra"), [(5, False), (3, False), (3, True)])
@pytest.mark.parametrize("ranges", [0, 1, 2])
def test_segment_rows_fast_path_equals_the_general_path(rng, degree, extra, ranges):
    """tsqp's per-segment rows and ratios: the same bits, batches with refused rows too."""
    n_via, n = 7, 3
    q = np.cumsum(rng.normal(scale=0.4, size=(n_via, n)), axis=0)
    v, a, j = np.full(n, 1.5), np.full(n, 3.0), np.full(n, 9.0)
    probe = TimingProblem(q, Limits(v, a, j), degree, extra_knots=extra)
    xs = probe.lower + rng.random((40, probe.n_vars)) * (probe.upper - probe.lower)
    low = np.median(probe.evaluator.peaks_batch(xs)["position_min"], axis=0)
    cons: list[Constraint] = [JerkLimit(j), VelocityLimit(v), AccelerationLimit(a)]
    if ranges:  # a bound that some candidates' position range crosses
        cons.append(PositionRange(np.minimum(low, q.min(axis=0)), q.max(axis=0) + 10.0))
    if ranges == 2:  # a second range (renamed: constraint names are distinct)
        second = PositionRange(q.min(axis=0) - 1.0, q.max(axis=0) + 0.01)
        second.name = "range2"
        cons.append(second)
    fast = TimingProblem(q, cons, degree, extra_knots=extra)
    general = copy.copy(fast)
    general._single = None
    assert fast._single is not None
    batches = [xs[:1], xs[1:8], xs[8:]]
    bad = xs[:4].copy()
    bad[2, 1] = -1.0  # refused by the spline: infinite peaks on the general path
    for d in [*batches, bad]:
        for name in ("segment_rows", "segment_ratios"):
            (ra, ea), (rb, eb) = getattr(fast, name)(d), getattr(general, name)(d)
            np.testing.assert_array_equal(ra, rb)
            np.testing.assert_array_equal(ea, eb)
    assert fast.evaluations == general.evaluations
    if ranges:
        _, excess = fast.segment_rows(xs)
        assert 0 < np.count_nonzero(excess) < len(xs)  # both kinds were compared


def test_fast_path_calls_the_observer(rng):
    q = np.cumsum(rng.normal(scale=0.4, size=(5, 2)), axis=0)
    fast, general = _problems(q, Limits([1.0, 1.0], [2.0, 2.0], [5.0, 5.0]), "scaled", 5, False)
    seen: dict[str, list] = {"fast": [], "general": []}
    fast.observer = lambda dt, t, ok: seen["fast"].append((dt.copy(), t.copy(), ok.copy()))
    general.observer = lambda dt, t, ok: seen["general"].append((dt.copy(), t.copy(), ok.copy()))
    for x in fast.lower + rng.random((10, fast.n_vars)):
        fast.objective(x)
        general.objective(x)
    assert len(seen["fast"]) == len(seen["general"]) == 10
    for (d1, t1, o1), (d2, t2, o2) in zip(seen["fast"], seen["general"], strict=True):
        np.testing.assert_array_equal(d1, d2)
        np.testing.assert_array_equal(t1, t2)
        np.testing.assert_array_equal(o1, o2)


class _Custom(Constraint):
    name = "custom"
    homogeneous_degree = 1

    def ratios(self, seg: SegmentBatch):
        return seg.peaks()["velocity"] / 2.0


class _MyVelocity(VelocityLimit):
    """A subclass may change what a built-in computes: not for the fast path."""


def test_other_constraints_take_the_general_path(rng):
    q = np.cumsum(rng.normal(scale=0.4, size=(5, 2)), axis=0)
    custom = [VelocityLimit([1.0, 1.0]), AccelerationLimit([2.0, 2.0]), _Custom()]
    assert TimingProblem(q, custom, 5)._single is None
    assert TimingProblem(q, [_MyVelocity([1.0, 1.0])], 5)._single is None
    unbounded = Limits([1.0, 1.0], [2.0, 2.0], [5.0, 5.0], [-np.inf, -1.0], [1.0, 1.0])
    assert TimingProblem(q, unbounded, 5)._single is None
