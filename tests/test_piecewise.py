"""Tests of hstraj.spline.piecewise: the one trajectory form (issue 10 item 3).

References: scipy's ``make_interp_spline`` (its own collocation solve with our knots and
boundary conditions), scipy's ``PPoly`` on the form's own coefficients, scipy's ``BSpline`` on
the converted control points, the paper's collocation route (``interpolate_bspline``) and the
optimizers' ``PeakEvaluator``, which must agree with the form bit for bit.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import BSpline, PPoly, make_interp_spline

from hstraj.errors import SplineError
from hstraj.spline.bspline import interpolate_bspline
from hstraj.spline.evaluator import PeakEvaluator
from hstraj.spline.piecewise import PiecewisePolynomial, interpolate
from hstraj.timing.limits import Boundary

PEAK_KEYS = ("position_min", "position_max", "velocity", "acceleration", "jerk")


def ppoly_reference(spline: PiecewisePolynomial) -> PPoly:
    """scipy's PPoly on the form's breakpoints and coefficients (c_k / h^k, highest first)."""
    h = np.asarray(spline.intervals)
    d = np.asarray(spline.coefficients)  # (p + 1, K, n)
    c = d / h[None, :, None] ** np.arange(d.shape[0])[:, None, None]
    return PPoly(c[::-1], np.asarray(spline.breakpoints))


def scipy_interp(q: np.ndarray, dt: np.ndarray, p: int, boundary: Boundary) -> BSpline:
    t = np.concatenate(([0.0], np.cumsum(dt)))
    knots = np.concatenate((np.full(p, 0.0), t, np.full(p, t[-1])))
    if p == 3:
        bc = ([(1, boundary.start_velocity)], [(1, boundary.end_velocity)])
    else:
        bc = ([(1, boundary.start_velocity), (2, boundary.start_acceleration)],
              [(1, boundary.end_velocity), (2, boundary.end_acceleration)])
    return make_interp_spline(t, q, k=p, t=knots, bc_type=bc)


def _case(rng: np.random.Generator, n_via: int, n_joints: int, moving: bool, p: int = 5):
    q = np.cumsum(rng.uniform(-1.0, 1.0, (n_via, n_joints)), axis=0)
    dt = rng.uniform(0.1, 3.0, n_via - 1)
    if moving:
        b = Boundary(rng.normal(size=n_joints), rng.normal(size=n_joints),
                     rng.normal(size=n_joints), rng.normal(size=n_joints))
        if p == 3:  # the paper's cubic meets the velocities only (accelerations refused)
            b = Boundary(b.start_velocity, b.end_velocity)
    else:
        b = Boundary.rest(n_joints)
    return q, dt, b


@pytest.mark.parametrize("p", [3, 5])
@pytest.mark.parametrize(("n_via", "n_joints", "moving"),
                         [(2, 1, False), (3, 2, True), (8, 6, False), (60, 3, True)])
def test_form_is_the_interpolating_spline(rng, p, n_via, n_joints, moving):
    q, dt, b = _case(rng, n_via, n_joints, moving, p)
    spline = interpolate(q, dt, p, b)
    assert spline.degree == p and spline.n_segments == n_via - 1
    assert spline.rest_to_rest is (not moving)
    np.testing.assert_array_equal(spline.breakpoints, np.concatenate(([0.0], np.cumsum(dt))))
    np.testing.assert_array_equal(spline.via_times, spline.breakpoints)
    assert spline.duration == spline.breakpoints[-1]
    ref = scipy_interp(q, dt, p, b)
    own = ppoly_reference(spline)
    t = np.linspace(0.0, spline.duration, 997)
    for order in range(p + 1):
        want = ref(t, nu=order)
        scale = max(1.0, np.abs(want).max())
        np.testing.assert_allclose(spline(t, order), want, rtol=0, atol=1e-9 * scale)
        np.testing.assert_allclose(spline(t, order), own.derivative(order)(t) if order else own(t),
                                   rtol=1e-13, atol=1e-13 * scale)
    np.testing.assert_array_equal(spline(t, p + 1), np.zeros((t.size, n_joints)))
    np.testing.assert_allclose(spline(spline.via_times), q, rtol=0, atol=1e-12)


@pytest.mark.parametrize("p", [3, 5])
def test_peaks_are_the_evaluators_bit_for_bit(rng, p):
    for moving in (False, True):
        q, dt, b = _case(rng, 12, 4, moving, p)
        a = interpolate(q, dt, p, b).peaks()
        e = PeakEvaluator(q, p, b).peaks(dt)
        for key in PEAK_KEYS:
            np.testing.assert_array_equal(getattr(a, key), getattr(e, key), err_msg=key)
        assert a.rest_to_rest is e.rest_to_rest is (not moving) or p == 3


@pytest.mark.parametrize("p", [3, 5])
@pytest.mark.parametrize("moving", [False, True])
def test_bspline_form_matches_scipy_and_the_collocation_solve(rng, p, moving):
    q, dt, b = _case(rng, 9, 3, moving, p)
    spline = interpolate(q, dt, p, b)
    form = spline.to_bspline()
    assert form.degree == p
    knots = np.asarray(form.knots)
    np.testing.assert_array_equal(knots[p : len(knots) - p], spline.breakpoints)
    assert np.all(knots[: p + 1] == 0.0) and np.all(knots[-p - 1 :] == spline.duration)
    rebuilt = BSpline(knots, np.asarray(form.control_points), p)
    t = np.linspace(0.0, spline.duration, 501)
    for order in range(p + 1):
        want = spline(t, order)
        np.testing.assert_allclose(rebuilt(t, nu=order), want, rtol=0,
                                   atol=1e-11 * max(1.0, np.abs(want).max()))
    colloc = interpolate_bspline(q, dt, p, b)
    np.testing.assert_allclose(form.control_points, colloc.control_points, rtol=0, atol=1e-10)
    np.testing.assert_array_equal(form.knots, colloc.knots)


def test_bspline_form_of_disparate_intervals_stays_accurate():
    """1 ms beside 400 s: blossoming needs no solve, so the control points keep their digits."""
    q = np.zeros((10, 5))
    q[4, 4], q[6, 3], q[8, 2] = 1.5, 2.42994579, 2.54008214
    dt = np.array([1.0018148e-03, 1.0018148e-03, 1.0018148e-03, 8.42516587, 7.8279698,
                   242.957462, 242.957712, 417.406811, 417.407947])
    spline = interpolate(q, dt, 5)
    form = spline.to_bspline()
    t = np.linspace(0.0, spline.duration, 3001)
    value = spline(t)
    rebuilt = BSpline(np.asarray(form.knots), np.asarray(form.control_points), 5)(t)
    assert np.abs(rebuilt - value).max() <= 1e-11 * (1.0 + np.abs(value).max())


def test_bspline_form_next_to_many_short_intervals_stays_accurate():
    """0.1 ms intervals beside 6 s ones (a tsqp timing the properties found): the rebuilt
    B-spline stays within 1e-8 of the form in every derivative (blossoming on the longest
    piece of each support gave 2e-5 on the jerk)."""
    q = np.zeros((17, 3))
    q[4, 2], q[6], q[7] = 2.0, 4.66360325e-04, -2.99953364
    dt = np.array([9.56926608e-04, 1.17277450e-03, 2.23033265e-03, 4.46066115, 4.13433107,
                   2.06812051e-03, 6.46036480, 5.55592301, 1.68880821e-03, 8.82242834e-04,
                   6.11348537e-04, 4.14914073e-04, 2.80842965e-04, 1.89976592e-04,
                   1.28220795e-04, 1.03501345e-04])
    spline = interpolate(q, dt, 5)
    form = spline.to_bspline()
    rebuilt = BSpline(np.asarray(form.knots), np.asarray(form.control_points), 5)
    t = np.linspace(0.0, spline.duration, 20001)
    for order in range(4):
        want = spline(t, order)
        assert np.abs(rebuilt(t, nu=order) - want).max() <= 1e-8 * np.abs(want).max(), order


def test_bspline_conversion_refuses_a_form_that_is_not_smooth():
    d = np.zeros((4, 2, 1))
    d[1, 0, 0] = 1.0  # q = tau on [0, 1]: slope 1
    d[0, 1, 0] = 1.0  # then constant: a kink at t = 1
    kinked = PiecewisePolynomial(np.array([1.0, 1.0]), d, via_index=[0, 2])
    np.testing.assert_allclose(kinked(np.array([0.5, 1.0, 1.5])), [[0.5], [1.0], [1.0]])
    with pytest.raises(SplineError, match="derivative 1 is not continuous at t = 1 s"):
        kinked.to_bspline()


def test_a_form_with_more_breakpoints_than_via_points():
    """Extra knots (as a cubic with boundary accelerations needs): via_index picks the vias."""
    x = np.array([0.0, 0.5, 1.0, 2.0])
    ref = make_interp_spline(x, np.sin(x), k=3, bc_type=([(1, 0.0)], [(1, 0.0)]))
    pp = PPoly.from_spline(ref)
    keep = slice(3, 6)  # the three real segments of the clamped knot vector
    h = np.diff(x)
    c = pp.c[::-1, keep] * h ** np.arange(4)[:, None]
    spline = PiecewisePolynomial(h, c[:, :, None], via_index=[0, 3])
    np.testing.assert_array_equal(spline.via_times, [0.0, 2.0])
    assert spline.via_points.shape == (2, 1)
    t = np.linspace(0.0, 2.0, 41)
    np.testing.assert_allclose(spline(t, 1)[:, 0], ref(t, 1), atol=1e-12)
    form = spline.to_bspline()
    np.testing.assert_allclose(BSpline(form.knots, form.control_points, 3)(t)[:, 0], ref(t),
                               atol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"intervals": [1.0, -1.0]}, "intervals must be finite and > 0"),
        ({"intervals": [1.0]}, "coefficients"),
        ({"coefficients": np.full((4, 2, 1), np.nan)}, "finite"),
        ({"via_index": [0, 1]}, "via_index"),
        ({"via_index": [0, 1, 2], "via_points": np.zeros((2, 1))}, "via_points"),
    ],
)
def test_bad_forms_are_refused(kwargs, words):
    args = {"intervals": [1.0, 1.0], "coefficients": np.zeros((4, 2, 1))} | kwargs
    intervals, coefficients = args.pop("intervals"), args.pop("coefficients")
    with pytest.raises(SplineError, match=words):
        PiecewisePolynomial(intervals, coefficients, **args)


@pytest.mark.parametrize(("t", "order"), [(np.array([-1.0]), 0), (np.array([3.0]), 0),
                                         (np.array([np.nan]), 0), (np.zeros((2, 2)), 0),
                                         (np.array([0.5]), -1), (np.array([0.5]), 1.5)])
def test_bad_evaluations_raise(t, order):
    spline = interpolate(np.array([[0.0], [1.0], [0.5]]), [1.0, 1.0], 5)
    with pytest.raises(SplineError):
        spline(t, order)
