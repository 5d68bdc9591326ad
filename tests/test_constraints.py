"""Tests of the constraint protocol (hstraj.timing.constraints) and of constraints written
outside hstraj, checked against independent references (dense sampling with an analytic
Jacobian; an equivalent built-in problem)."""

from __future__ import annotations

import numpy as np
import pytest

import hstraj
from hstraj.spline.bspline import interpolate_bspline
from hstraj.timing.verdict import check_timing

L1, L2 = 0.8, 0.6  # link lengths of a planar two-link arm [m]


class PlanarToolSpeed(hstraj.Constraint):
    """Tip speed of a planar 2R arm <= max_speed [m/s], sampled on every segment.

    Written as a user would, outside hstraj: only the public protocol is used.
    """

    name = "tool_speed"
    homogeneous_degree = 1

    def __init__(self, max_speed: float, samples: int = 64) -> None:
        self.max_speed = max_speed
        self.u = np.linspace(0.0, 1.0, samples)

    def ratios(self, seg: hstraj.SegmentBatch) -> np.ndarray:
        q = seg.evaluate(self.u, 0)  # (B, m, k, 2)
        qd = seg.evaluate(self.u, 1)
        return (_tip_speed(q, qd).max(axis=2) / self.max_speed)[..., None]  # (B, m, 1)


def _tip_speed(q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """|J(q) qd| of the planar 2R arm, for any leading shape (..., 2)."""
    a, b = q[..., 0], q[..., 0] + q[..., 1]
    vx = -L1 * np.sin(a) * qd[..., 0] - L2 * np.sin(b) * (qd[..., 0] + qd[..., 1])
    vy = L1 * np.cos(a) * qd[..., 0] + L2 * np.cos(b) * (qd[..., 0] + qd[..., 1])
    return np.hypot(vx, vy)


class OffsetAcceleration(hstraj.Constraint):
    """|acceleration| + offset <= limit per joint: not homogeneous under time scaling.

    Like a torque with gravity in it: stretching by s gives |a| / s^2 + offset, so the
    stretch is sqrt(|a| / (limit - offset)), in closed form here.
    """

    name = "offset_acceleration"
    homogeneous_degree = None

    def __init__(self, limit: np.ndarray, offset: np.ndarray) -> None:
        self.limit, self.offset = np.asarray(limit, float), np.asarray(offset, float)

    def ratios(self, seg: hstraj.SegmentBatch) -> np.ndarray:
        return (seg.peaks()["acceleration"] + self.offset) / self.limit

    def min_scale(self, seg: hstraj.SegmentBatch) -> np.ndarray:
        room = self.limit - self.offset
        return np.sqrt((seg.peaks()["acceleration"] / room).max(axis=2))


def _path(rng: np.random.Generator, n_via: int = 7, n: int = 2) -> np.ndarray:
    return np.cumsum(rng.uniform(-0.6, 0.6, (n_via, n)), axis=0)


def _limits(n: int = 2) -> hstraj.Limits:
    return hstraj.Limits(np.full(n, 2.0), np.full(n, 6.0), np.full(n, 40.0))


@pytest.mark.parametrize("degree", [3, 5])
def test_user_tool_speed_constraint_binds_and_holds_on_dense_samples(degree: int) -> None:
    rng = np.random.default_rng(11 + degree)
    q = _path(rng)
    free = hstraj.solve(hstraj.TimingProblem(q, _limits(), degree))
    t = np.linspace(0.0, free.total_time, 4001)
    free_speed = _tip_speed(free.trajectory(t, 0), free.trajectory(t, 1)).max()
    limit = 0.6 * free_speed  # binding: the unconstrained plan breaks it
    problem = hstraj.TimingProblem(q, [*_limits().constraints(), PlanarToolSpeed(limit)], degree)
    res = hstraj.solve(problem)
    assert res.feasible and res.success
    assert res.total_time > free.total_time * 1.05
    t = np.linspace(0.0, res.total_time, 8001)
    speed = _tip_speed(res.trajectory(t, 0), res.trajectory(t, 1))
    # Independent check on dense samples: within the limit up to the constraint's own
    # sampling (64 points a segment), and touching it (minimum time).
    assert speed.max() <= limit * 1.01
    assert speed.max() >= limit * 0.97
    assert res.peak_ratio["tool_speed"].shape == (1,)
    assert res.to_dict()["constraints"][-1] == {"name": "tool_speed", "type": "PlanarToolSpeed"}


@pytest.mark.parametrize("method", ["tsqp", "sqp", "nhs"])
def test_non_homogeneous_constraint_equals_its_built_in_equivalent(method: str) -> None:
    rng = np.random.default_rng(5)
    q = _path(rng, n_via=6)
    offset = np.array([1.5, 2.5])
    base = _limits()
    custom = [hstraj.VelocityLimit(base.velocity), OffsetAcceleration(base.acceleration, offset),
              hstraj.JerkLimit(base.jerk)]
    # |a| + offset <= A is |a| <= A - offset: the same feasible set, so the same optimum.
    same = [hstraj.VelocityLimit(base.velocity),
            hstraj.AccelerationLimit(base.acceleration - offset), hstraj.JerkLimit(base.jerk)]
    kw = {"seed": 3, "max_evals": 3000}
    a = hstraj.solve(hstraj.TimingProblem(q, custom, 5), method, **kw)
    b = hstraj.solve(hstraj.TimingProblem(q, same, 5), method, **kw)
    assert a.feasible and b.feasible
    assert a.total_time == pytest.approx(b.total_time, rel=1e-6)
    np.testing.assert_allclose(a.peak_ratio["offset_acceleration"].max(), 1.0, atol=1e-6)


def test_segment_batch_evaluate_matches_the_trajectory(rng: np.random.Generator) -> None:
    q = _path(rng, n_via=5, n=3)
    problem = hstraj.TimingProblem(q, _limits(3), 5)
    dt = rng.uniform(0.5, 2.0, (2, 4))
    u = np.array([0.0, 0.3, 0.75, 1.0])
    seg = problem.segments(dt)
    for b in range(2):
        traj = interpolate_bspline(q, dt[b], 5)  # the collocation route, independent
        t0 = np.concatenate([[0.0], np.cumsum(dt[b])[:-1]])
        times = (t0[:, None] + u[None, :] * dt[b][:, None]).ravel()
        for order in range(4):
            got = seg.evaluate(u, order)[b].reshape(-1, 3)
            want = traj(np.clip(times, 0.0, traj.duration), order)
            np.testing.assert_allclose(got, want, rtol=1e-7, atol=1e-7 * np.abs(want).max())


def test_limits_make_the_built_ins_and_the_verdict_names_what_breaks() -> None:
    lim = hstraj.Limits([1.0, 1.0], [2.0, 2.0], [9.0, 9.0], [-0.5, -3.0], [0.5, 3.0])
    kinds = [type(c) for c in lim.constraints()]
    assert kinds == [hstraj.VelocityLimit, hstraj.AccelerationLimit, hstraj.JerkLimit,
                     hstraj.PositionRange]
    q = np.array([[0.0, 0.0], [0.4, 1.0], [0.0, 2.0]])
    slow = check_timing(q, [20.0, 20.0], 5, lim)
    fast = check_timing(q, [0.3, 0.3], 5, lim)
    assert slow.feasible and not slow.violated
    assert not fast.feasible and fast.violated == ("velocity", "acceleration", "jerk")
    # share of the range used from the far end: joint 1 reaches 0.4 of [-0.5, 0.5], joint 2
    # spans [0, 2] of [-3, 3]
    np.testing.assert_allclose(slow.ratios["position"], [0.9, 1.0 - 1.0 / 6.0], rtol=1e-12)
    # joint 2's peak speed over 20 s segments, 0.09375 of its limit: s* is that ratio
    assert slow.scale == pytest.approx(slow.ratios["velocity"].max(), rel=1e-12)
    assert fast.scale > 1.0 > slow.scale
    stretched = check_timing(q, np.array([0.3, 0.3]) * fast.scale * (1 + 1e-9), 5, lim)
    assert stretched.feasible
    assert stretched.ratios["velocity"].max() == pytest.approx(1.0, abs=1e-8)


def test_position_range_is_exact_and_scale_invariant() -> None:
    q = np.array([[0.0], [1.0], [0.0]])
    lim = hstraj.Limits([5.0], [50.0], [500.0], [-1.0], [1.0])
    v = check_timing(q, [1.0, 1.0], 5, lim)
    # the path turns back at q = 1 exactly at the via point: touching, not outside
    assert v.ratios["position"][0] == pytest.approx(1.0, abs=1e-12)
    assert v.position_range[0, 1] == pytest.approx(1.0, abs=1e-12)
    tight = hstraj.Limits([5.0], [50.0], [500.0], [-1.0], [0.999])
    w = check_timing(q, [1.0, 1.0], 5, tight)
    assert not w.feasible and w.violated == ("position",)
    assert check_timing(q, [3.0, 3.0], 5, tight).violated == ("position",)


def test_bad_constraints_are_refused_with_one_clear_line(rng: np.random.Generator) -> None:
    q = _path(rng)
    with pytest.raises(hstraj.PlanningError, match="Constraint objects"):
        hstraj.TimingProblem(q, [object()], 5)
    with pytest.raises(hstraj.PlanningError, match="distinct"):
        hstraj.TimingProblem(q, [hstraj.VelocityLimit([1, 1]), hstraj.VelocityLimit([2, 2])])
    with pytest.raises(hstraj.LimitError, match="3 joints"):
        hstraj.TimingProblem(q, [hstraj.VelocityLimit([1, 1, 1])])
    with pytest.raises(hstraj.LimitError, match="> 0"):
        hstraj.VelocityLimit([1.0, -1.0])

    class NoScale(hstraj.Constraint):
        name = "no_scale"

        def ratios(self, seg: hstraj.SegmentBatch) -> np.ndarray:
            return seg.peaks()["velocity"]

    with pytest.raises(NotImplementedError, match="min_scale"):
        hstraj.TimingProblem(q, [NoScale()], 5)
