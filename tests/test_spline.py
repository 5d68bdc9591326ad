"""Tests of hstraj.spline against independent references.

References: scipy.interpolate.make_interp_spline (the same interpolation system, solved by
scipy with bc_type and our knot vector), scipy.interpolate.BSpline / PPoly, finite
differences, and peaks found by dense sampling refined with scipy.optimize.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.interpolate import BSpline, PPoly, make_interp_spline
from scipy.optimize import minimize_scalar

from hstraj.errors import SplineError
from hstraj.spline.bspline import JointSpline, interpolate_bspline
from hstraj.spline.evaluator import PeakEvaluator
from hstraj.spline.peaks import (
    PEAK_KEYS,
    PeakBatch,
    Peaks,
    peak_ratios,
    position_excess,
    time_scale,
)
from hstraj.timing.limits import Boundary, Limits

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
CASES = [ROOT / "hstraj" / "data" / "qh165_spot_weld.toml",
         ROOT.parent / "shared" / "cases" / "qh165_spot_weld.toml"]


# ------------------------------------------------------------------------------------------
# references
# ------------------------------------------------------------------------------------------


def knot_vector(dt: np.ndarray, p: int) -> tuple[np.ndarray, np.ndarray]:
    t = np.concatenate(([0.0], np.cumsum(dt)))
    return t, np.concatenate((np.full(p, t[0]), t, np.full(p, t[-1])))


def scipy_spline(q, dt, p, boundary=None) -> BSpline:
    """The same spline by scipy: our knots (Eq. 6) and derivative boundary conditions (Eq. 9)."""
    q = np.asarray(q, float)
    n = q.shape[1]
    if boundary is None:
        boundary = Boundary.rest(n)
    t, knots = knot_vector(np.asarray(dt, float), p)
    if p == 3:
        bc = ([(1, boundary.start_velocity)], [(1, boundary.end_velocity)])
    else:
        bc = (
            [(1, boundary.start_velocity), (2, boundary.start_acceleration)],
            [(1, boundary.end_velocity), (2, boundary.end_acceleration)],
        )
    return make_interp_spline(t, q, k=p, t=knots, bc_type=bc)


def reference_peaks(spl: BSpline, t: np.ndarray, samples: int = 400) -> dict[str, np.ndarray]:
    """Peaks by sampling each segment densely, then refining every local best with Brent."""
    n = spl.c.shape[1]
    out = {k: np.empty(n) for k in ("position_min", "position_max", "velocity",
                                     "acceleration", "jerk")}
    for j in range(n):
        def f(x, order, sign, j=j):
            return sign * float(spl(x, order)[j])
        specs = [("position_max", 0, 1.0), ("position_min", 0, -1.0)]
        for name, order in (("velocity", 1), ("acceleration", 2), ("jerk", 3)):
            specs += [(name, order, 1.0), (name, order, -1.0)]
        best: dict[str, float] = {}
        for name, order, sign in specs:
            value = -np.inf
            for a, b in zip(t[:-1], t[1:], strict=True):
                xs = np.linspace(a, b, samples)
                ys = sign * spl(xs, order)[:, j]
                value = max(value, ys[0], ys[-1])
                k = int(np.argmax(ys))
                lo, hi = xs[max(k - 1, 0)], xs[min(k + 1, samples - 1)]
                if hi > lo:
                    res = minimize_scalar(lambda x, o=order, s=sign: -f(x, o, s), bounds=(lo, hi),
                                          method="bounded", options={"xatol": 1e-13 * (b - a)})
                    value = max(value, -res.fun)
            if name == "position_min":
                best[name] = -value
            elif name in best:
                best[name] = max(best[name], value)
            else:
                best[name] = value
        for name in out:
            out[name][j] = best[name]
    return out


def smooth_path(rng: np.random.Generator, n_via: int, n_joints: int) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n_via)[:, None]
    q = np.zeros((n_via, n_joints))
    for k in range(1, 4):
        q += rng.normal(scale=1.0 / k, size=n_joints) * np.sin(
            k * np.pi * s + rng.uniform(0, np.pi, n_joints))
    return q


def case_reference():
    path = next((p for p in CASES if p.exists()), None)
    if path is None:
        pytest.skip("QH165 case file not found")
    with path.open("rb") as fh:
        data = tomllib.load(fh)
    q = np.deg2rad(np.asarray(data["reference"]["joint_via_points"], float))
    lim = data["limits"]
    limits = Limits(*(np.deg2rad(np.asarray(lim[k], float))
                      for k in ("velocity", "acceleration", "jerk")))
    return data, q, limits


# ------------------------------------------------------------------------------------------
# interpolation against scipy
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("p", [3, 5])
@pytest.mark.parametrize(("n_via", "n_joints"), [(2, 1), (3, 2), (6, 6), (20, 7), (200, 3)])
def test_spline_matches_scipy_make_interp_spline(rng, p, n_via, n_joints):
    q = smooth_path(rng, n_via, n_joints)
    dt = rng.uniform(0.2, 2.0, n_via - 1)
    ref = scipy_spline(q, dt, p)
    spl = interpolate_bspline(q, dt, p)
    t, knots = knot_vector(dt, p)
    np.testing.assert_allclose(spl.knots, knots, rtol=0, atol=1e-12)
    np.testing.assert_allclose(spl.via_times, t, rtol=0, atol=1e-12)
    assert spl.duration == pytest.approx(t[-1], abs=1e-12)
    assert spl.control_points.shape == (n_via - 1 + p, n_joints)
    np.testing.assert_allclose(spl.control_points, ref.c, rtol=1e-9,
                               atol=1e-9 * np.abs(ref.c).max())
    ts = np.linspace(0.0, t[-1], 3001)
    for order in range(4):
        want = ref(ts, order)
        got = spl(ts, order)
        assert got.shape == (ts.size, n_joints)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9 * max(np.abs(want).max(), 1.0))


@pytest.mark.parametrize("p", [3, 5])
def test_interpolation_and_boundary_conditions(rng, p):
    n = 4
    q = smooth_path(rng, 9, n)
    dt = rng.uniform(0.3, 1.5, 8)
    bnd = Boundary(rng.normal(size=n), rng.normal(size=n), rng.normal(size=n), rng.normal(size=n))
    if p == 3:  # the paper's cubic meets the velocities only (accelerations are refused)
        bnd = Boundary(bnd.start_velocity, bnd.end_velocity)
    spl = interpolate_bspline(q, dt, p, bnd)
    t = spl.via_times
    np.testing.assert_allclose(spl(t), q, rtol=0, atol=1e-9)  # Eq. (8)
    np.testing.assert_allclose(spl(t[[0, -1]], 1), [bnd.start_velocity, bnd.end_velocity],
                               rtol=0, atol=1e-9)  # Eq. (9)
    if p == 5:
        np.testing.assert_allclose(spl(t[[0, -1]], 2),
                                   [bnd.start_acceleration, bnd.end_acceleration],
                                   rtol=0, atol=1e-8)
    ref = scipy_spline(q, dt, p, bnd)
    ts = np.linspace(0, t[-1], 2001)
    np.testing.assert_allclose(spl(ts, 2), ref(ts, 2), rtol=0, atol=1e-8 * np.abs(ref(ts, 2)).max())
    assert not spl.rest_to_rest
    ev = PeakEvaluator(q, p, bnd)
    assert not ev.rest_to_rest
    # The fast Hermite path and the B-spline path agree on the peaks with these boundaries too.
    a, b = ev.peaks(dt), spl.peaks()
    for key in ("position_min", "position_max", "velocity", "acceleration", "jerk"):
        np.testing.assert_allclose(getattr(a, key), getattr(b, key), rtol=1e-9, atol=1e-12)


def one_sided_values(pp: PPoly, x: np.ndarray, order: int) -> tuple[np.ndarray, np.ndarray]:
    """Left and right limits at breakpoints x of the order-th derivative, piece by piece."""
    d = pp.derivative(order) if order else pp
    right = np.searchsorted(d.x, x, side="right") - 1  # the piece starting at x
    left = right - 1  # the piece ending at x
    h = d.x[right] - d.x[left]
    k = d.c.shape[0]
    powers = h[None, :] ** np.arange(k - 1, -1, -1)[:, None]  # (k, n_x)
    left_vals = np.einsum("kx,kx->x", powers, d.c[:, left])
    return left_vals, d.c[-1, right]


@pytest.mark.parametrize("p", [3, 5])
def test_continuity_at_knots(rng, p):
    q = smooth_path(rng, 7, 3)
    dt = rng.uniform(0.2, 2.0, 6)
    spl = interpolate_bspline(q, dt, p)
    pps = [PPoly.from_spline((spl.knots, spl.control_points[:, j], p)) for j in range(3)]
    interior = spl.via_times[1:-1]
    for order in range(p + 1):
        jump = max(np.abs(np.subtract(*one_sided_values(pp, interior, order))).max()
                   for pp in pps)
        scale = np.abs(spl(np.linspace(0, spl.duration, 501), order)).max()
        if order <= p - 1:  # cubic C2, quintic C4
            assert jump <= 1e-9 * scale, (order, jump, scale)
        else:  # the p-th derivative jumps: not smoother than C^(p-1)
            assert jump > 1e-6 * scale


@pytest.mark.parametrize("p", [3, 5])
def test_derivatives_match_finite_differences(rng, p):
    q = smooth_path(rng, 6, 2)
    dt = rng.uniform(0.5, 1.5, 5)
    spl = interpolate_bspline(q, dt, p)
    h = 1e-5
    ts = np.linspace(h, spl.duration - h, 257)
    for order in range(1, 4):
        fd = (spl(ts + h, order - 1) - spl(ts - h, order - 1)) / (2 * h)
        exact = spl(ts, order)
        # cubic jerk is piecewise constant: skip samples within h of a knot
        near = np.min(np.abs(ts[:, None] - spl.via_times[None, :]), axis=1) < 2 * h
        scale = np.abs(exact).max()
        np.testing.assert_allclose(fd[~near], exact[~near], rtol=0, atol=1e-5 * scale)


def test_joint_spline_call_contract(rng):
    q = smooth_path(rng, 4, 3)
    spl = interpolate_bspline(q, [1.0, 0.5, 2.0], 5)
    assert spl(0.7).shape == (1, 3)
    assert spl(np.array([0.0, 3.5]), 3).shape == (2, 3)
    np.testing.assert_allclose(spl.via_points, q, atol=1e-12)
    assert spl.degree == 5 and spl.rest_to_rest and spl.n_joints == 3
    with pytest.raises(SplineError, match="order"):
        spl(0.5, 6)
    with pytest.raises(SplineError, match="lie in"):
        spl(3.6)
    with pytest.raises(SplineError, match="knots"):
        JointSpline(5, np.arange(12.0), np.zeros((6, 1)))
    with pytest.raises(SplineError, match="at least 6"):
        JointSpline(5, np.arange(10.0), np.zeros((4, 1)))


# ------------------------------------------------------------------------------------------
# exact peaks
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("p", [3, 5])
@pytest.mark.parametrize(("n_via", "n_joints"), [(2, 1), (4, 2), (8, 3)])
def test_exact_peaks_match_refined_reference(rng, p, n_via, n_joints):
    for _ in range(2):
        q = smooth_path(rng, n_via, n_joints)
        dt = rng.uniform(0.1, 2.0, n_via - 1)
        ref_spl = scipy_spline(q, dt, p)
        ref = reference_peaks(ref_spl, knot_vector(dt, p)[0])
        fast = PeakEvaluator(q, p).peaks(dt)
        slow = interpolate_bspline(q, dt, p).peaks()
        ts = np.linspace(0, dt.sum(), 20001)
        for key in ref:
            scale = np.abs(ref[key]).max() + 1e-300
            for got in (getattr(fast, key), getattr(slow, key)):
                np.testing.assert_allclose(got, ref[key], rtol=0, atol=1e-9 * scale, err_msg=key)
        # never below what samples see
        for key, order in (("velocity", 1), ("acceleration", 2), ("jerk", 3)):
            sampled = np.abs(ref_spl(ts, order)).max(axis=0)
            assert np.all(getattr(fast, key) >= sampled * (1 - 1e-12)), key
        pos = ref_spl(ts)
        assert np.all(fast.position_max >= pos.max(axis=0) - 1e-12)
        assert np.all(fast.position_min <= pos.min(axis=0) + 1e-12)


def test_peak_between_samples_is_caught():
    # A quick move in a short interval between two rests. Sample 6000 points with the grid
    # placed so that the peak falls midway between two samples: sampling under-reports it,
    # the exact value does not.
    q = np.array([[0.0], [0.0], [0.002], [0.002]])
    dt = np.array([1.0, 0.002, 1.0])
    ref_spl = scipy_spline(q, dt, 5)
    t = knot_vector(dt, 5)[0]
    exact = PeakEvaluator(q, 5).peaks(dt)
    for order, name, margin in ((1, "velocity", 1e-7), (3, "jerk", 1e-5)):
        ref = reference_peaks(ref_spl, t, samples=2000)[name][0]
        xs = np.linspace(0.0, t[-1], 200001)
        t_star = xs[np.argmax(np.abs(ref_spl(xs, order)[:, 0]))]
        res = minimize_scalar(lambda x, o=order: -abs(float(ref_spl(x, o)[0])),
                              bounds=(max(t_star - 1e-4, 0.0), min(t_star + 1e-4, t[-1])),
                              method="bounded", options={"xatol": 1e-15})
        t_star = res.x
        spacing = t[-1] / 6000
        grid = t_star + spacing * (np.arange(-3000, 3000) + 0.5)
        grid = grid[(grid >= 0) & (grid <= t[-1])]
        sampled = np.abs(ref_spl(grid, order)).max()
        # intervals 500x apart: both solves carry ~1e-10 relative error here
        assert getattr(exact, name)[0] == pytest.approx(ref, rel=1e-8)
        assert sampled < getattr(exact, name)[0] * (1 - margin), name


def test_sampling_calls_an_infeasible_trajectory_feasible():
    # 400 short oscillating segments, 6000 samples (15 per segment): the sampled velocity and
    # position range fall short of the exact ones, so a limit between the two passes the
    # sampled check although the trajectory violates it.
    n_via = 401
    q = (np.arange(n_via) % 2).astype(float)[:, None]
    dt = np.random.default_rng(0).uniform(0.8, 1.2, n_via - 1)
    ref_spl = scipy_spline(q, dt, 5)
    grid = np.linspace(0.0, dt.sum(), 6000)
    sampled_v = np.abs(ref_spl(grid, 1)).max()
    pk = PeakEvaluator(q, 5).peaks(dt)
    # independent value: best sample of each segment refined by Brent
    t = knot_vector(dt, 5)[0]
    best = 0.0
    for a, b in zip(t[:-1], t[1:], strict=True):
        xs = np.linspace(a, b, 50)
        k = int(np.argmax(np.abs(ref_spl(xs, 1)[:, 0])))
        res = minimize_scalar(lambda x: -abs(float(ref_spl(x, 1)[0])),
                              bounds=(xs[max(k - 1, 0)], xs[min(k + 1, 49)]), method="bounded",
                              options={"xatol": 1e-12})
        best = max(best, -res.fun)
    assert pk.velocity[0] == pytest.approx(best, rel=1e-10)
    assert sampled_v < pk.velocity[0] * (1 - 1e-3)
    sampled_top = ref_spl(grid).max()
    assert sampled_top < pk.position_max[0] - 1e-4
    limits = Limits([0.5 * (sampled_v + pk.velocity[0])], [1e9], [1e12],
                    position_lower=[-1.0],
                    position_upper=[0.5 * (sampled_top + pk.position_max[0])])
    assert sampled_v / limits.velocity[0] < 1.0  # sampling: feasible
    assert pk.ratios(limits)["velocity"][0] > 1.0  # exact: not
    assert sampled_top < limits.position_upper[0]  # sampling misses the overshoot
    assert pk.position_excess(limits)[0] > 0.0


def test_cubic_acceleration_kink_missed_by_uniform_sampling():
    # Cubic acceleration is piecewise linear: its peak is at a knot, which a uniform grid of
    # 6000 points over the trajectory does not hit.
    q = np.array([[0.0], [0.0], [0.002], [0.002]])
    dt = np.array([1.0, 0.0013, 1.0])
    ref_spl = scipy_spline(q, dt, 3)
    t = knot_vector(dt, 3)[0]
    grid = np.linspace(0, t[-1], 6000)
    sampled = np.abs(ref_spl(grid, 2)).max()
    at_knots = np.abs(ref_spl(t, 2)).max()
    exact = PeakEvaluator(q, 3).peaks(dt).acceleration[0]
    assert exact == pytest.approx(at_knots, rel=1e-12)
    assert sampled < exact * (1 - 1e-4)


def test_position_range_overshoot_and_excess(rng):
    # Going up and back down: the spline overshoots the highest via point.
    q = np.array([[0.0, 0.0], [1.0, -0.5], [1.0, -0.5], [0.0, 0.0]])
    dt = np.array([1.0, 0.2, 1.0])
    for p in (3, 5):
        spl = interpolate_bspline(q, dt, p)
        ref = reference_peaks(scipy_spline(q, dt, p), spl.via_times)
        pk = PeakEvaluator(q, p).peaks(dt)
        assert pk.position_max[0] > 1.0 + 1e-3 and pk.position_min[1] < -0.5 - 1e-3
        np.testing.assert_allclose(pk.position_max, ref["position_max"], atol=1e-10)
        np.testing.assert_allclose(pk.position_min, ref["position_min"], atol=1e-10)
        limits = Limits([1.0, 1.0], [1.0, 1.0], [1.0, 1.0], position_lower=[-1.0, -0.5],
                        position_upper=[1.0, 1.0])
        excess = pk.position_excess(limits)
        np.testing.assert_allclose(excess, [pk.position_max[0] - 1.0, -0.5 - pk.position_min[1]])
        # invariant under time scaling
        np.testing.assert_allclose(PeakEvaluator(q, p).peaks(3.7 * dt).position_excess(limits),
                                   excess, rtol=1e-10)
        unbounded = Limits([1.0, 1.0], [1.0, 1.0], [1.0, 1.0])
        np.testing.assert_array_equal(position_excess(pk, unbounded), [0.0, 0.0])


@pytest.mark.parametrize("p", [3, 5])
def test_peaks_batch_equals_peaks_rows(rng, p):
    for n_via, bsz in ((6, 17), (120, 9)):  # the second runs in several chunks
        q = smooth_path(rng, n_via, 6)
        ev = PeakEvaluator(q, p)
        dts = rng.uniform(0.3, 1.5, (bsz, n_via - 1))
        batch = ev.peaks_batch(dts)
        assert isinstance(batch, PeakBatch) and batch.rest_to_rest
        assert set(batch) == {"position_min", "position_max", "velocity", "acceleration", "jerk"}
        assert all(arr.shape == (bsz, 6) for arr in batch.values())
        for b in range(bsz):
            one = ev.peaks(dts[b])
            slow = interpolate_bspline(q, dts[b], p).peaks()
            for key in batch:
                np.testing.assert_allclose(batch[key][b], getattr(one, key), rtol=1e-13, atol=1e-14)
                np.testing.assert_allclose(batch[key][b], getattr(slow, key), rtol=1e-9, atol=1e-12)


def test_qh165_reference_intervals_touch_the_limits():
    data, q, limits = case_reference()
    for p, key in ((5, "quintic_intervals"), (3, "cubic_intervals")):
        dt = np.asarray(data["reference"][key], float)
        pk = PeakEvaluator(q, p).peaks(dt)
        ref = reference_peaks(scipy_spline(q, dt, p), knot_vector(dt, p)[0], samples=200)
        for name in ("velocity", "acceleration", "jerk"):
            np.testing.assert_allclose(getattr(pk, name), ref[name], rtol=1e-9)
        # The case's best-known intervals (rounded to 1e-6 s) put the worst ratio at 1.
        assert pk.max_ratio(limits) == pytest.approx(1.0, abs=1e-5)


# ------------------------------------------------------------------------------------------
# time scaling
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("p", [3, 5])
def test_time_scale_makes_max_ratio_exactly_one(rng, p):
    limits = Limits([1.2, 0.8, 2.0], [1.5, 1.0, 3.0], [2.0, 4.0, 1.0])
    ev = PeakEvaluator(smooth_path(rng, 7, 3), p)
    for _ in range(5):
        dt = rng.uniform(0.2, 2.0, 6)
        s = time_scale(ev.peaks(dt), limits)
        assert isinstance(s, float) and s > 0
        scaled = interpolate_bspline(ev.q_via, s * dt, p)
        assert scaled.peaks().max_ratio(limits) == pytest.approx(1.0, abs=1e-9)
        ref = reference_peaks(scipy_spline(ev.q_via, s * dt, p), scaled.via_times, samples=100)
        worst = max(np.max(ref[k] / getattr(limits, k))
                    for k in ("velocity", "acceleration", "jerk"))
        assert worst == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize("p", [3, 5])
def test_stretching_intervals_is_time_scaling(rng, p):
    q = smooth_path(rng, 5, 2)
    dt = rng.uniform(0.5, 1.5, 4)
    s = 1.7
    a, b = interpolate_bspline(q, dt, p), interpolate_bspline(q, s * dt, p)
    ts = np.linspace(0, a.duration, 301)
    for order in range(4):
        np.testing.assert_allclose(b(s * ts, order) * s**order, a(ts, order), atol=1e-9)


def test_time_scale_batch_and_refusals(rng):
    limits = Limits([1.0, 1.0], [1.0, 1.0], [1.0, 1.0])
    q = smooth_path(rng, 5, 2)
    ev = PeakEvaluator(q, 5)
    dts = rng.uniform(0.5, 1.5, (6, 4))
    s = time_scale(ev.peaks_batch(dts), limits)
    assert s.shape == (6,)
    np.testing.assert_allclose(s, [time_scale(ev.peaks(d), limits) for d in dts], rtol=1e-13)
    plain = dict(ev.peaks_batch(dts))
    with pytest.raises(SplineError, match="rest"):
        time_scale(plain, limits)
    np.testing.assert_allclose(time_scale(plain, limits, rest_to_rest=True), s)
    moving = Boundary([0.1, 0.0], [0.0, 0.0])
    ev_moving = PeakEvaluator(q, 5, moving)
    with pytest.raises(SplineError, match="boundary"):
        time_scale(ev_moving.peaks(dts[0]), limits)
    with pytest.raises(SplineError, match="boundary"):
        time_scale(ev_moving.peaks_batch(dts), limits)
    # the paper's cubic cannot meet boundary accelerations: refused, not ignored; the
    # end-knot cubic meets them, and is then not at rest (time scaling would change them)
    accelerating = Boundary([0.0, 0.0], [0.0, 0.0], [1.0, 1.0], [1.0, 1.0])
    with pytest.raises(SplineError, match="cannot meet"):
        PeakEvaluator(q, 3, accelerating)
    assert not PeakEvaluator(q, 3, accelerating, extra_knots=True).rest_to_rest
    assert PeakEvaluator(q, 3, Boundary([0.0, 0.0], [0.0, 0.0])).rest_to_rest


def test_ratios_shapes():
    limits = Limits([2.0], [4.0], [8.0])
    pk = Peaks([0.0], [1.0], [1.0], [1.0], [1.0])
    r = pk.ratios(limits)
    np.testing.assert_allclose([r["velocity"][0], r["acceleration"][0], r["jerk"][0]],
                               [0.5, 0.25, 0.125])
    assert pk.max_ratio(limits) == 0.5
    assert time_scale(pk, limits) == pytest.approx(0.5)
    with pytest.raises(SplineError, match="joints"):
        peak_ratios(pk, Limits([1.0, 1.0], [1.0, 1.0], [1.0, 1.0]))


# ------------------------------------------------------------------------------------------
# bad input and ill-conditioning
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("q", "dt", "degree", "match"),
    [
        (np.zeros((3, 2)), [1.0, 1.0], 4, "degree"),
        (np.zeros((3, 2)), [1.0, 1.0], True, "degree"),
        (np.zeros(3), [1.0, 1.0], 5, "n_via, n_joints"),
        (np.zeros((1, 2)), [], 5, "n_via >= 2"),
        ([[0.0, np.nan], [1.0, 1.0]], [1.0], 5, "finite"),
        (np.zeros((3, 2)), [1.0], 5, "shape"),
        (np.zeros((3, 2)), [[1.0, 1.0]], 5, "shape"),
        (np.zeros((3, 2)), [1.0, 0.0], 5, "> 0"),
        (np.zeros((3, 2)), [1.0, -1.0], 3, "> 0"),
        (np.zeros((3, 2)), [1.0, np.inf], 5, "finite"),
        (np.zeros((3, 2)), [1.0, np.nan], 5, "finite"),
        (np.zeros((3, 2)), ["a", "b"], 5, "numeric"),
    ],
)
def test_bad_inputs_raise(q, dt, degree, match):
    with pytest.raises(SplineError, match=match):
        interpolate_bspline(q, dt, degree)
    with pytest.raises(SplineError, match=match):
        PeakEvaluator(q, degree).peaks(dt)


def test_bad_batch_and_boundary_inputs():
    ev = PeakEvaluator(np.zeros((4, 2)), 5)
    with pytest.raises(SplineError, match=r"\(B, 3\)"):
        ev.peaks_batch(np.ones(3))
    with pytest.raises(SplineError, match=r"batch rows \[2\]"):
        ev.peaks_batch([[1.0, 1.0, 1.0], [1.0, 1.0, 1.0], [1.0, -1.0, 1.0]])
    with pytest.raises(SplineError, match="3 joints"):
        PeakEvaluator(np.zeros((4, 2)), 5, Boundary.rest(3))
    with pytest.raises(SplineError, match="Boundary"):
        interpolate_bspline(np.zeros((4, 2)), [1.0, 1.0, 1.0], 5, boundary="rest")


@pytest.mark.parametrize("p", [3, 5])
def test_ill_conditioned_intervals_raise(rng, p):
    q = smooth_path(rng, 5, 2)
    bad = np.array([1.0, 1e-12, 1e3, 1.0])
    with pytest.raises(SplineError, match="ill-conditioned"):
        interpolate_bspline(q, bad, p)
    with pytest.raises(SplineError, match="ill-conditioned"):
        PeakEvaluator(q, p).peaks(bad)
    with pytest.raises(SplineError, match=r"ill-conditioned.*batch rows \[1\]"):
        PeakEvaluator(q, p).peaks_batch(np.stack((np.ones(4), bad)))
    # disparate but well within working accuracy: fine, and equal to scipy's answer
    ok = np.array([1.0, 1e-2, 5.0, 1.0])
    pk = PeakEvaluator(q, p).peaks(ok)
    ref = reference_peaks(scipy_spline(q, ok, p), knot_vector(ok, p)[0], samples=200)
    np.testing.assert_allclose(pk.jerk, ref["jerk"], rtol=1e-8)


def test_quintic_condition_estimate_refuses_disparate_intervals(rng):
    # Representable as knots, but the quintic system is too ill-conditioned to trust.
    q = smooth_path(rng, 4, 1)
    dt = np.array([1.0, 1e-4, 1.0])
    with pytest.raises(SplineError, match="condition number"):
        PeakEvaluator(q, 5).peaks(dt)
    with pytest.raises(SplineError, match="condition number"):
        interpolate_bspline(q, dt, 5)


def test_overflowing_peaks_raise():
    q = np.array([[0.0], [1.0], [0.0]])
    with pytest.raises(SplineError, match="not finite"):
        PeakEvaluator(q, 5).peaks([1e-80, 1e-80])


# ------------------------------------------------------------------------------------------
# property: every spline passes its via points and its exact peaks bound all samples
# ------------------------------------------------------------------------------------------


@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    p=st.sampled_from([3, 5]),
    n_via=st.integers(2, 8),
    n_joints=st.integers(1, 3),
    seed=st.integers(0, 2**31 - 1),
)
def test_property_via_points_and_peak_bounds(p, n_via, n_joints, seed):
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n_via, n_joints))
    dt = rng.uniform(0.05, 5.0, n_via - 1)
    spl = interpolate_bspline(q, dt, p)
    np.testing.assert_allclose(spl(spl.via_times), q, atol=1e-9)
    pk = PeakEvaluator(q, p).peaks(dt)
    ts = np.linspace(0, spl.duration, 4001)
    for key, order in (("velocity", 1), ("acceleration", 2), ("jerk", 3)):
        sampled = np.abs(spl(ts, order)).max(axis=0)
        assert np.all(getattr(pk, key) >= sampled * (1 - 1e-12) - 1e-300), key
        assert np.all(getattr(pk, key) <= sampled * 1.5 + 1e-9), key
    pos = spl(ts)
    assert np.all(pk.position_max >= pos.max(axis=0) - 1e-12)
    assert np.all(pk.position_min <= pos.min(axis=0) + 1e-12)


def test_peaks_batch_per_segment(rng):
    q = smooth_path(rng, 7, 3)
    ev = PeakEvaluator(q, 5)
    dts = rng.uniform(0.3, 1.5, (4, 6))
    whole = ev.peaks_batch(dts)
    seg = ev.peaks_batch(dts, per_segment=True)
    for key in ("velocity", "acceleration", "jerk"):
        assert seg[key].shape == (4, 6, 3)
        np.testing.assert_array_equal(seg[key].max(axis=1), whole[key])
    np.testing.assert_array_equal(seg["position_max"], whole["position_max"])
    # each segment's value against the reference restricted to that segment
    spl = scipy_spline(q, dts[0], 5)
    t = knot_vector(dts[0], 5)[0]
    for i in range(6):
        ref = reference_peaks(spl, t[i : i + 2], samples=300)
        np.testing.assert_allclose(seg["jerk"][0, i], ref["jerk"], rtol=1e-9)
        np.testing.assert_allclose(seg["velocity"][0, i], ref["velocity"], rtol=1e-9)


@pytest.mark.parametrize("degree,extra", [(5, False), (3, False), (3, True)])
def test_stacked_peaks_are_the_per_piece_peaks_batch(rng, degree, extra):
    q = smooth_path(rng, 7, 3)
    ev = PeakEvaluator(q, degree, extra_knots=extra)
    for bsz in (1, 4, 30):  # the float checks of a few candidates, and numpy's
        dts = rng.uniform(0.3, 1.5, (bsz, 6))
        whole, seg = ev.stacked_peaks(dts)
        batch = ev.peaks_batch(dts)
        per_piece = ev.peaks_batch(dts, per_segment=True, per_piece=True)
        for k, key in enumerate(PEAK_KEYS):
            np.testing.assert_array_equal(whole[k], batch[key])
        for k, key in enumerate(PEAK_KEYS[2:]):
            np.testing.assert_array_equal(seg[k], per_piece[key])
    bad = np.ones((3, 6))
    bad[2, 1] = -1.0
    with pytest.raises(SplineError, match=r"batch rows \[2\]"):
        ev.stacked_peaks(bad)


def test_threads_may_share_an_evaluator(rng):
    # The compiled kernel releases the GIL; each call has its own scratch arrays.
    from concurrent.futures import ThreadPoolExecutor

    q = smooth_path(rng, 30, 6)
    ev = PeakEvaluator(q, 5)
    dts = rng.uniform(0.3, 1.5, (64, 29))
    alone = [ev.peaks_batch(d[None, :]) for d in dts]
    with ThreadPoolExecutor(4) as pool:
        shared = list(pool.map(lambda d: ev.peaks_batch(d[None, :]), list(dts) * 4))
    for k, pk in enumerate(shared):
        for key, value in pk.items():
            np.testing.assert_array_equal(value, alone[k % len(dts)][key])
