"""Tests of hstraj.spline.endknots: the cubic with two extra knots that honours end accelerations.

References: scipy's ``make_interp_spline`` with the same knot vector (its own collocation
solve, velocity and acceleration given at both ends), finite differences, dense sampling of
the exported form, and the optimizers' ``PeakEvaluator``, which must agree with the form.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import BSpline, make_interp_spline

from hstraj.errors import SplineError
from hstraj.spline.endknots import piece_intervals, via_piece_index
from hstraj.spline.evaluator import PeakEvaluator
from hstraj.spline.peaks import time_scale
from hstraj.spline.piecewise import interpolate
from hstraj.timing.limits import Boundary, Limits

KEYS = ("position_min", "position_max", "velocity", "acceleration", "jerk")


def _case(rng: np.random.Generator, n_via: int, n: int, moving: bool):
    q = np.cumsum(rng.uniform(-1.0, 1.0, (n_via, n)), axis=0)
    dt = rng.uniform(0.05, 3.0, n_via - 1)
    if moving:
        b = Boundary(*rng.normal(size=(4, n)))
    else:
        b = Boundary.rest(n)
    return q, dt, b


def scipy_reference(q, dt, b: Boundary) -> BSpline:
    """scipy's collocation on the knots of the form: via times plus the two extra knots."""
    h = piece_intervals(np.asarray(dt)[None, :])[0]
    x = np.concatenate(([0.0], np.cumsum(h)))
    t = np.concatenate(([0.0], np.cumsum(dt)))
    knots = np.concatenate((np.zeros(3), x, np.full(3, x[-1])))
    bc = ([(1, b.start_velocity), (2, b.start_acceleration)],
          [(1, b.end_velocity), (2, b.end_acceleration)])
    return make_interp_spline(t, q, k=3, t=knots, bc_type=bc)


@pytest.mark.parametrize(("n_via", "n", "moving"),
                         [(2, 1, False), (2, 3, True), (3, 2, True), (7, 6, False), (80, 2, True)])
def test_form_is_scipys_spline_on_the_same_knots(rng, n_via, n, moving):
    q, dt, b = _case(rng, n_via, n, moving)
    form = interpolate(q, dt, 3, b, extra_knots=True)
    assert form.degree == 3 and form.n_segments == n_via + 1
    np.testing.assert_array_equal(form.via_times, np.concatenate(([0.0], np.cumsum(dt))))
    ref = scipy_reference(q, dt, b)
    x = form.breakpoints
    # inside every piece (jerk jumps at the knots, so not at them)
    tau = np.linspace(0.003, 0.997, 23)
    ts = (x[:-1, None] + tau[None, :] * np.diff(x)[:, None]).ravel()
    for order in range(4):
        want = ref(ts, nu=order)
        np.testing.assert_allclose(form(ts, order), want, rtol=0,
                                   atol=1e-9 * max(1.0, np.abs(want).max()))
    # the B-spline of the form is scipy's (knots and control points)
    spl = form.to_bspline()
    np.testing.assert_allclose(spl.knots, ref.t, rtol=0, atol=1e-12 * x[-1])
    np.testing.assert_allclose(spl.control_points, ref.c, rtol=0,
                               atol=1e-9 * max(1.0, np.abs(ref.c).max()))


def test_it_honours_velocity_and_acceleration_at_both_ends(rng):
    q, dt, b = _case(rng, 6, 4, True)
    form = interpolate(q, dt, 3, b, extra_knots=True)
    T = form.duration
    np.testing.assert_allclose(form(np.array([0.0, T]), 1),
                               [b.start_velocity, b.end_velocity], atol=1e-10)
    np.testing.assert_allclose(form(np.array([0.0, T]), 2),
                               [b.start_acceleration, b.end_acceleration], atol=1e-9)
    np.testing.assert_allclose(form(form.via_times), q, atol=1e-12)
    # C2: finite differences of position and velocity match velocity and acceleration
    t = np.linspace(0.01, T - 0.01, 301)
    e = 1e-6
    np.testing.assert_allclose((form(t + e) - form(t - e)) / (2 * e), form(t, 1),
                               rtol=0, atol=1e-6 * np.abs(form(t, 1)).max())
    np.testing.assert_allclose((form(t + e, 1) - form(t - e, 1)) / (2 * e), form(t, 2),
                               rtol=0, atol=1e-5 * np.abs(form(t, 2)).max())
    rest = interpolate(q, dt, 3, None, extra_knots=True)
    np.testing.assert_allclose(rest(np.array([0.0, T]), 2), 0.0, atol=1e-11)
    assert rest.rest_to_rest and not form.rest_to_rest


def test_paper_cubic_refuses_accelerations_it_cannot_meet(rng):
    q, dt, b = _case(rng, 5, 2, True)
    with pytest.raises(SplineError, match="cannot meet non-zero boundary accelerations"):
        interpolate(q, dt, 3, b)
    with pytest.raises(SplineError, match="extra_knots"):
        PeakEvaluator(q, 3, b)
    # velocities only: the paper's cubic still takes them (Eq. 9)
    v_only = Boundary(b.start_velocity, b.end_velocity)
    assert interpolate(q, dt, 3, v_only).n_segments == 4


@pytest.mark.parametrize("n_via", [2, 3, 9])
def test_exact_peaks_per_piece_and_per_interval(rng, n_via):
    q, dt, b = _case(rng, n_via, 3, n_via != 3)
    form = interpolate(q, dt, 3, b, extra_knots=True)
    ev = PeakEvaluator(q, 3, b, extra_knots=True)
    peaks = ev.peaks(dt)
    # dense sampling of the exported form (every piece, its ends included) never exceeds
    # the exact peaks, and comes close
    x = form.breakpoints
    t = np.concatenate([np.linspace(a, b, 20_001) for a, b in zip(x[:-1], x[1:], strict=True)])
    for key, order in (("velocity", 1), ("acceleration", 2)):
        dense = np.abs(form(t, order)).max(axis=0)
        exact = getattr(peaks, key)
        assert np.all(dense <= exact * (1 + 1e-12) + 1e-12)
        np.testing.assert_allclose(dense, exact, rtol=1e-6)
    pos = form(t)
    assert np.all(pos.min(axis=0) >= peaks.position_min - 1e-12)
    np.testing.assert_allclose(pos.max(axis=0), peaks.position_max, rtol=0, atol=1e-7)
    # the evaluator and the form agree
    own = form.peaks()
    for key in KEYS:
        np.testing.assert_allclose(getattr(own, key), getattr(peaks, key), rtol=1e-12)
    # per segment: one row per via interval, the max over its pieces
    batch = ev.peaks_batch(np.stack((dt, 1.5 * dt)), per_segment=True)
    assert batch["velocity"].shape == (2, n_via - 1, 3)
    start = np.concatenate(([0.0], np.cumsum(dt)))
    for i in range(n_via - 1):
        inside = x[(x >= start[i]) & (x <= start[i + 1])]
        seg = np.concatenate([np.linspace(a, b, 20_001) for a, b in zip(inside[:-1], inside[1:],
                                                                         strict=True)])
        dense = np.abs(form(seg, 2)).max(axis=0)
        np.testing.assert_allclose(dense, batch["acceleration"][0, i], rtol=1e-6)
    np.testing.assert_allclose(batch["velocity"].max(axis=1)[0], peaks.velocity, rtol=1e-12)


def test_it_scales_with_the_intervals(rng):
    q, dt, _ = _case(rng, 6, 3, False)
    limits = Limits([1.0] * 3, [2.0] * 3, [4.0] * 3)
    ev = PeakEvaluator(q, 3, None, extra_knots=True)
    assert ev.rest_to_rest
    p1, p2 = ev.peaks(dt), ev.peaks(2.0 * dt)
    np.testing.assert_allclose(p2.velocity, p1.velocity / 2, rtol=1e-12)
    np.testing.assert_allclose(p2.acceleration, p1.acceleration / 4, rtol=1e-12)
    np.testing.assert_allclose(p2.jerk, p1.jerk / 8, rtol=1e-12)
    s = time_scale(p1, limits)
    scaled = ev.peaks(s * dt)
    assert max(scaled.ratios(limits)[k].max() for k in ("velocity", "acceleration", "jerk")) \
        == pytest.approx(1.0, rel=1e-12)


def test_via_knots():
    assert via_piece_index(1).tolist() == [0, 3]
    assert via_piece_index(4).tolist() == [0, 2, 3, 4, 6]
    h = piece_intervals(np.array([[0.3, 0.7, 1.1]]))
    np.testing.assert_allclose(h, [[0.15, 0.15, 0.7, 0.55, 0.55]])


def test_constraints_see_the_pieces_and_tsqp_the_intervals(rng):
    # The constraint protocol's segments are the polynomial pieces (evaluate() samples them);
    # the timing problem folds per-piece results back onto the via intervals.
    from hstraj.timing.constraints import Constraint
    from hstraj.timing.problem import TimingProblem

    class SampledAcceleration(Constraint):  # a user constraint that samples the pieces
        name = "sampled_acceleration"
        homogeneous_degree = 2

        def __init__(self, limit):
            self.limit = np.asarray(limit, float)

        def ratios(self, seg):
            acc = np.abs(seg.evaluate(np.linspace(0.0, 1.0, 5), 2)).max(axis=2)
            return acc / self.limit

    q, dt, _ = _case(rng, 6, 2, False)
    lim = Limits([10.0] * 2, [1.0, 2.0], [50.0] * 2)
    prob = TimingProblem(q, [SampledAcceleration(lim.acceleration)], 3, extra_knots=True)
    seg = prob.segments(dt[None, :])
    assert seg.n_segments == 7  # m + 2 pieces
    exact = PeakEvaluator(q, 3, extra_knots=True).peaks_batch(
        dt[None, :], per_segment=True, per_piece=True)["acceleration"]
    # acceleration is linear on a piece: its samples at the ends are its exact maxima
    np.testing.assert_allclose(SampledAcceleration(lim.acceleration).ratios(seg),
                               exact / lim.acceleration, rtol=1e-9)
    r, _ = prob.segment_ratios(dt[None, :])
    per_interval = PeakEvaluator(q, 3, extra_knots=True).peaks_batch(
        dt[None, :], per_segment=True)["acceleration"]
    np.testing.assert_allclose(r, np.sqrt((per_interval / lim.acceleration).max(axis=2)),
                               rtol=1e-9)
    assert r.shape == (1, 5)


@pytest.mark.parametrize("name", ["repeated_point", "joint_still", "one_joint_moves",
                                  "long_short", "nothing_moves", "two_points"])
@pytest.mark.parametrize("method", ["tsqp", "nhs", "sqp"])
def test_nasty_paths_with_the_default_cubic(name, method):
    # The property tests' nasty paths (test_properties.NASTY_PATHS), planned with the
    # end-knot cubic: feasible, through the via points, at rest at both ends, and within
    # every limit by dense sampling of the exported form.
    from hstraj.planner import plan_joints

    from .test_properties import NASTY_PATHS

    q = NASTY_PATHS[name]
    n = q.shape[1]
    lim = Limits(np.full(n, 1.5), np.full(n, 3.0), np.full(n, 10.0), np.full(n, -10.0),
                 np.full(n, 10.0))
    result = plan_joints(q, lim, spline="cubic", method=method, seed=1, max_evals=300)
    assert result.feasible and result.spline == "cubic"
    traj = result.trajectory
    np.testing.assert_allclose(traj(result.via_times), q, atol=1e-9)
    ends = np.array([0.0, result.total_time])
    np.testing.assert_allclose(traj(ends, 1), 0.0, atol=1e-9)
    np.testing.assert_allclose(traj(ends, 2), 0.0, atol=1e-9)
    x = traj.spline.breakpoints
    t = np.concatenate([np.linspace(a, b, 2001) for a, b in zip(x[:-1], x[1:], strict=True)])
    for order, limit in ((1, lim.velocity), (2, lim.acceleration), (3, lim.jerk)):
        assert np.all(np.abs(traj(t, order)) <= limit * (1 + 1e-9) + 1e-12)
