"""The torque constraint (hstraj.timing.torque): closed-form scale, sampled and refined maxima."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from hstraj.errors import LimitError
from hstraj.kinematics.dynamics import InverseDynamics
from hstraj.kinematics.payload import Payload
from hstraj.kinematics.robot import load_robot
from hstraj.spline.bspline import interpolate_bspline
from hstraj.spline.evaluator import PeakEvaluator
from hstraj.timing.torque import SegmentPolynomials, TorqueLimit, torque_scale

UR5_LIMIT = np.array([150.0, 150.0, 150.0, 28.0, 28.0, 28.0])


@pytest.fixture(scope="module")
def ur5_dyn() -> InverseDynamics:
    robot = load_robot("example-robot-data:ur5", tip_frame="tool0")
    return InverseDynamics(robot, Payload(5.0, [0.0, 0.0, 0.1], [0.02, 0, 0, 0.02, 0, 0.01]))


def _poly(q_via: np.ndarray, dt: np.ndarray, degree: int = 5) -> SegmentPolynomials:
    ev = PeakEvaluator(q_via, degree)
    return SegmentPolynomials(ev._hermite.coefficients(dt, True), dt)


def test_closed_form_scale_is_the_smallest_feasible_one(rng: np.random.Generator) -> None:
    lim = np.array([10.0, 5.0, 2.0])
    g = rng.uniform(-0.9, 0.9, (500, 3)) * lim
    tau = g + rng.normal(size=(500, 3)) * 10
    s = torque_scale(tau, g, lim)
    assert np.all(np.isfinite(s)) and np.all(s > 0)
    for factor, ok in ((1.0 + 1e-9, True), (1.0 - 1e-6, False)):
        stretched = g + (tau - g) / (s * factor) ** 2
        inside = np.abs(stretched) <= lim * (1.0 + 1e-12)
        assert np.all(inside) if ok else not np.any(inside)
    # Beyond s_min it stays feasible (the bound is monotone in s).
    far = g + (tau - g) / (4.0 * s) ** 2
    assert np.all(np.abs(far) <= lim)


def test_closed_form_scale_edge_cases() -> None:
    lim = np.array([1.0, 1.0, 1.0, 1.0])
    g = np.array([0.5, 1.5, 0.5, -0.2])
    tau = np.array([0.5, 1.5, 2.0, -1.2])
    s = torque_scale(tau, g, lim)
    assert s[0] == 0.0  # torque independent of the timing
    assert s[1] == np.inf  # gravity alone over the limit
    assert s[2] == pytest.approx(np.sqrt(1.5 / 0.5))
    assert s[3] == pytest.approx(np.sqrt(1.0 / 0.8))


def test_inertia_only_dynamics_reproduce_the_exact_acceleration_peaks(
    rng: np.random.Generator,
) -> None:
    # With tau = qdd (no gravity, unit inertia), the torque peaks ARE the acceleration peaks,
    # which the spline module finds exactly from the polynomial (no sampling).
    q_via = rng.uniform(-1, 1, (7, 3))
    dt = rng.uniform(0.3, 1.5, (4, 6))
    lim = np.array([2.0, 3.0, 4.0])
    tl = TorqueLimit(lambda q, qd, qdd: qdd, lim)
    exact = PeakEvaluator(q_via, 5).peaks_batch(dt, per_segment=True)["acceleration"] / lim
    got = tl.segment_ratios(_poly(q_via, dt))
    np.testing.assert_allclose(got, exact, rtol=1e-10)
    np.testing.assert_allclose(tl.segment_scales(_poly(q_via, dt)), np.sqrt(exact.max(axis=2)),
                               rtol=1e-10)


def _dense_refined_max(fun, t: np.ndarray) -> np.ndarray:
    """Max over t of fun(t) (N, n) per column: dense samples, then scipy's bounded search."""
    vals = fun(t)
    out = vals.max(axis=0)
    h = t[1] - t[0]
    for j in range(vals.shape[1]):
        k = int(np.argmax(vals[:, j]))
        res = minimize_scalar(
            lambda x, j=j: -fun(np.array([x]))[0, j],
            bounds=(max(t[0], t[k] - h), min(t[-1], t[k] + h)), method="bounded",
            options={"xatol": 1e-13},
        )
        out[j] = max(out[j], -res.fun)
    return out


def test_refined_maxima_match_a_dense_and_refined_reference(
    ur5_dyn: InverseDynamics, rng: np.random.Generator
) -> None:
    q_via = rng.uniform(-2, 2, (5, 6))
    dt = rng.uniform(0.5, 1.5, (2, 4))
    tl = TorqueLimit(ur5_dyn, UR5_LIMIT)
    ratios = tl.segment_ratios(_poly(q_via, dt))
    scales = tl.segment_scales(_poly(q_via, dt))
    for b in range(2):
        spline = interpolate_bspline(q_via, dt[b], 5)  # the B-spline form (collocation)
        vt = spline.via_times

        def ratio(t: np.ndarray, spline=spline) -> np.ndarray:
            return np.abs(ur5_dyn(spline(t, 0), spline(t, 1), spline(t, 2))) / UR5_LIMIT

        def scale(t: np.ndarray, spline=spline) -> np.ndarray:
            q = spline(t, 0)
            s = torque_scale(ur5_dyn(q, spline(t, 1), spline(t, 2)), ur5_dyn.gravity(q), UR5_LIMIT)
            return s.max(axis=1, keepdims=True)

        for i in range(4):
            t = np.linspace(vt[i], vt[i + 1], 801)
            np.testing.assert_allclose(ratios[b, i], _dense_refined_max(ratio, t), rtol=1e-9)
            assert scales[b, i] == pytest.approx(_dense_refined_max(scale, t)[0], rel=1e-9)


def test_scale_is_homogeneous_of_degree_minus_one(
    ur5_dyn: InverseDynamics, rng: np.random.Generator
) -> None:
    q_via = rng.uniform(-2, 2, (4, 6))
    dt = rng.uniform(0.5, 1.5, (1, 3))
    tl = TorqueLimit(ur5_dyn, UR5_LIMIT)
    base = tl.segment_scales(_poly(q_via, dt))
    for c in (0.5, 3.0):
        np.testing.assert_allclose(tl.segment_scales(_poly(q_via, c * dt)), base / c, rtol=1e-9)


def test_gravity_beyond_a_limit_gives_an_infinite_scale(ur5_dyn: InverseDynamics) -> None:
    q_via = np.radians([[0, 0, 0, 0, 0, 0], [10, -10, 0, 0, 0, 0]])  # arm stretched out
    tl = TorqueLimit(ur5_dyn, [150.0, 20.0, 150.0, 28.0, 28.0, 28.0])
    g, excess = tl.gravity_excess(q_via)
    assert excess[:, 1].max() > 1.0
    assert np.isinf(tl.segment_scales(_poly(q_via, np.array([[1.0]])))[0, 0])


@pytest.mark.parametrize(
    ("limit", "samples", "match"),
    [([1.0, 0.0], 16, "> 0"), ([1.0, np.nan], 16, "> 0"), ([1.0], 2, "samples")],
)
def test_bad_arguments(limit: list, samples: int, match: str) -> None:
    with pytest.raises(LimitError, match=match):
        TorqueLimit(lambda q, qd, qdd: qdd, limit, samples=samples)


def test_a_refused_candidate_gets_infinite_values(ur5_dyn: InverseDynamics) -> None:
    # The timing problem hands NaN coefficients for a candidate the spline refuses.
    q_via = np.radians([[0, -90, 0, -90, 0, 0], [40, -40, -60, -70, 30, 20], [90, -20, -90,
                                                                               -60, 60, 40]])
    dt = np.array([[1.0, 1.0], [1.0, 1.0]])
    cp = PeakEvaluator(q_via, 5)._hermite.coefficients(dt, True)
    cp[:, :, 1] = np.nan
    tl = TorqueLimit(ur5_dyn, UR5_LIMIT)
    scales = tl.segment_scales(SegmentPolynomials(cp, dt))
    ratios = tl.segment_ratios(SegmentPolynomials(cp, dt))
    assert np.all(np.isfinite(scales[0])) and np.all(np.isinf(scales[1]))
    assert np.all(np.isfinite(ratios[0])) and np.all(np.isinf(ratios[1]))


def test_a_sharp_scale_peak_where_gravity_nearly_saturates_is_found() -> None:
    # Found by the property test: wrist 3 carries an off-axis payload whose gravity torque
    # comes within 1 % of the limit on segment 1, so s_min = sqrt(d / (L - |g|)) peaks far
    # above its samples there (1.645 against 0.8 sampled); every sampled maximum is refined.
    robot = load_robot("example-robot-data:ur5", tip_frame="tool0")
    dyn = InverseDynamics(robot, Payload(4.1047857006186375, [0, -0.10835653, 0],
                                         [0.00071744, 0, 0, 0.01817576, 0, 0.01825508]))
    q_via = np.array([
        [-0.28717281, -0.30143173, -0.6273409, -0.83333333, -0.53911516, -1.03639533],
        [-0.48281366, 1.20217943, 1.71444299, 1.10868287, 1.08116346, 0.73748609],
        [-1.66103688, -1.35435324, 0.43540885, -0.63169837, 2.22413089, 0.49220493],
        [0.62511342, -1.14340594, 1.36062765, -1.90003832, -1.72867418, -0.31395826],
        [1.39560353, 0.24882305, 0.0, -1.56596282, 1.24229645, 0.0]])
    limit = [1.15, 112.8300992837006, 157.5144426170077, 13.303707619207533, 5.38733748810028,
             4.396586919140735]
    dt = np.array([[8.22535833, 6.98712011, 6.5745353, 3.82695134]])
    tl = TorqueLimit(dyn, limit)
    got = tl.segment_scales(_poly(q_via, dt))[0]
    spline = interpolate_bspline(q_via, dt[0], 5)
    vt = spline.via_times
    for i in range(4):
        t = np.linspace(vt[i], vt[i + 1], 20001)
        q = spline(t, 0)
        dense = torque_scale(dyn(q, spline(t, 1), spline(t, 2)), dyn.gravity(q), tl.limit).max()
        assert got[i] >= dense * (1 - 1e-9)
        assert got[i] == pytest.approx(dense, rel=1e-6)
    assert got[1] > 1.6
