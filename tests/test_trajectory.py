"""Tests of hstraj.trajectory: evaluation, sampling grid, CSV and JSON exports read back.

References are independent of the code under test: the via points given as input, a scipy
``BSpline`` rebuilt from the spline's knots and control points, exact peaks found from the
roots of the scipy piecewise polynomial, and finite differences of the exported samples.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.interpolate import BSpline, PPoly, make_interp_spline

from hstraj.errors import HstrajError, OutputError, TrajectoryError
from hstraj.io.case import load_case
from hstraj.io.export import read_csv, read_json
from hstraj.spline.piecewise import interpolate
from hstraj.timing.limits import Boundary
from hstraj.trajectory import Samples, Trajectory, sample_times

from .conftest import BUNDLED_CASE

NAMES = ("joint_1", "joint_2", "joint_3", "joint_4", "joint_5", "joint_6")


def _reference() -> dict:
    return load_case(BUNDLED_CASE).reference


def make_spline(degree: int):
    """The case's reference plan (via points and intervals) as a real JointSpline."""
    ref = _reference()
    q_via = np.radians(np.array(ref["joint_via_points"]))
    dt = np.array(ref["quintic_intervals" if degree == 5 else "cubic_intervals"])
    return interpolate(q_via, dt, degree=degree, boundary=Boundary.rest(6)), q_via, dt


@pytest.fixture(params=[3, 5], ids=["cubic", "quintic"])
def planned(request):
    spline, q_via, dt = make_spline(request.param)
    return Trajectory(spline, NAMES), q_via, dt


def scipy_bspline(traj: Trajectory) -> BSpline:
    """An independent evaluator: scipy's own interpolating spline through the via points.

    ``make_interp_spline`` on the trajectory's via times and via points, with the clamped
    knots of Eq. (6) and rest boundary conditions (Eq. 9): scipy's collocation solve.
    """
    p = traj.degree
    t = np.asarray(traj.via_times)
    knots = np.concatenate((np.full(p, t[0]), t, np.full(p, t[-1])))
    zero = np.zeros(traj.n_joints)
    ends = [(1, zero)] if p == 3 else [(1, zero), (2, zero)]
    return make_interp_spline(t, np.asarray(traj.spline.via_points), k=p, t=knots,
                              bc_type=(ends, ends))


def exact_peaks(bspline: BSpline, order: int) -> np.ndarray:
    """max |d^order q / dt^order| per joint over [0, T], from the roots of the next derivative."""
    n_joints = bspline.c.shape[1]
    out = np.zeros(n_joints)
    if order > bspline.k:
        return out
    for j in range(n_joints):
        scalar = BSpline(bspline.t, bspline.c[:, j], bspline.k)
        pp = PPoly.from_spline(scalar.derivative(order) if order else scalar)
        for i in range(len(pp.x) - 1):
            h = pp.x[i + 1] - pp.x[i]
            if h <= 0:
                continue
            poly = np.polynomial.Polynomial(pp.c[::-1, i])
            cands = [0.0, h]
            for r in np.atleast_1d(poly.deriv().roots()):
                if abs(r.imag) < 1e-12 and 0 <= r.real <= h:
                    cands.append(r.real)
            out[j] = max(out[j], max(abs(poly(c)) for c in cands))
    return out


# -- construction and evaluation ----------------------------------------------------------


def test_evaluation_matches_independent_bspline_and_via_points(planned):
    traj, q_via, dt = planned
    assert traj.duration == pytest.approx(dt.sum(), abs=1e-12)
    np.testing.assert_allclose(traj.via_times, np.concatenate([[0.0], np.cumsum(dt)]), atol=1e-12)
    np.testing.assert_allclose(traj.via_points, q_via, atol=1e-10)
    ref = scipy_bspline(traj)
    t = np.linspace(0.0, traj.duration, 77)
    for order in range(4):
        np.testing.assert_allclose(traj(t, order), ref(t, nu=order), rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("order", [-1, 1.5, True])
def test_bad_order_raises(planned, order):
    traj, _, _ = planned
    assert traj.degree in (3, 5) and traj.joint_names == NAMES
    with pytest.raises(TrajectoryError, match="order"):
        traj(0.1, order)


def test_bad_joint_names_raise():
    spline, _, _ = make_spline(5)
    with pytest.raises(TrajectoryError, match="6 joints but 5"):
        Trajectory(spline, NAMES[:5])
    with pytest.raises(TrajectoryError, match="unique"):
        Trajectory(spline, ("a", "a", "b", "c", "d", "e"))
    with pytest.raises(TrajectoryError, match="non-empty"):
        Trajectory(spline, ("", "a", "b", "c", "d", "e"))
    with pytest.raises(TrajectoryError, match="not one string"):
        Trajectory(spline, "abcdef")


# -- sampling grid --------------------------------------------------------------------------


@pytest.mark.parametrize("rate", [0.0, -250.0, math.nan, math.inf, "fast", None])
def test_bad_rate_raises(planned, rate):
    traj, _, _ = planned
    with pytest.raises(TrajectoryError, match="rate_hz"):
        traj.sample(rate)


@pytest.mark.parametrize("rate", [250.0, 333.0, 7.0])
def test_sample_grid_uniform_and_values_match(planned, rate):
    traj, _, _ = planned
    s = traj.sample(rate)
    assert isinstance(s, Samples)
    assert s.n_samples == math.ceil(traj.duration * rate) + 1  # no T * rate is an integer here
    np.testing.assert_allclose(np.diff(s.time), 1.0 / rate, rtol=1e-9)
    ref = scipy_bspline(traj)
    inside = s.time <= traj.duration
    assert inside.sum() == s.n_samples - 1
    for order, arr in enumerate((s.position, s.velocity, s.acceleration, s.jerk)):
        assert arr.shape == (s.n_samples, 6)
        np.testing.assert_allclose(arr[inside], ref(s.time[inside], nu=order), rtol=1e-10,
                                   atol=1e-10)
    with pytest.raises(ValueError):
        s.position[0, 0] = 1.0  # read-only


# -- CSV -------------------------------------------------------------------------------------


def _check_against_traj(traj: Trajectory, s: Samples, rate: float) -> None:
    np.testing.assert_array_equal(s.time, np.arange(s.n_samples) / rate)
    assert s.time[-1] >= traj.duration > s.time[-2]
    for order, arr in enumerate((s.position, s.velocity, s.acceleration, s.jerk)):
        np.testing.assert_allclose(arr, traj(s.time, order), rtol=0, atol=1e-12)


def test_csv_reads_back_exactly(planned, tmp_path):
    traj, _, _ = planned
    path = traj.to_csv(tmp_path / "traj.csv", rate_hz=250.0)
    with open(path, newline="") as handle:
        rows = list(csv.reader(handle))
    header = rows[0]
    assert header[0] == "time"
    assert header[1:5] == ["joint_1_pos", "joint_1_vel", "joint_1_acc", "joint_1_jerk"]
    assert len(header) == 1 + 4 * 6
    data = read_csv(path)
    assert data.joint_names == NAMES
    _check_against_traj(traj, data.samples, 250.0)
    # full precision: repr round trip, so the read-back equals the sampled value bit for bit
    direct = traj.sample(250.0)
    np.testing.assert_array_equal(data.samples.position, direct.position)
    np.testing.assert_array_equal(data.samples.jerk, direct.jerk)


def test_csv_reproduces_exact_peaks_within_sampling_error(planned, tmp_path):
    """Dense resampling of the export against peaks found from polynomial roots.

    With h = 1/rate and P_k the exact peak of |d^k q/dt^k|:
    - sampled columns: the peak sits within h/2 of a sample, so
      0 <= P_k - max_sampled_k <= P_(k+1) h/2 (cubic jerk is piecewise constant with every
      piece longer than h, so its sampled peak is exact);
    - central differences of column k-1 approximate column k with error <= P_(k+2) h^2/6
      where column k-1 has a Lipschitz second derivative. For the cubic, columns 1 and 2
      are less smooth at the knots, so samples within h of a knot are left out there (the
      difference is exact for the quadratic / linear pieces away from knots), and the peak
      of what remains is within 2h of the exact peak's time.
    """
    traj, _, _ = planned
    rate = 250.0
    h = 1.0 / rate
    data = read_csv(traj.to_csv(tmp_path / "traj.csv", rate_hz=rate)).samples
    ref = scipy_bspline(traj)
    peaks = [exact_peaks(ref, k) for k in range(6)]
    assert np.all(peaks[1] > 0.05) and np.all(peaks[3] > 0.05)  # a real motion on every joint
    columns = (data.position, data.velocity, data.acceleration, data.jerk)
    knots = np.asarray(traj.via_times)
    t_mid = data.time[1:-2]  # centres of the differences on the uniform part of the grid
    near_knot = np.min(np.abs(t_mid[:, None] - knots[None, :]), axis=1) <= h
    for k in (1, 2, 3):
        sampled = np.abs(columns[k]).max(axis=0)
        assert np.all(sampled <= peaks[k] * (1 + 1e-12) + 1e-12)
        if traj.degree == 3 and k == 3:
            np.testing.assert_allclose(sampled, peaks[3], rtol=1e-9)
        else:
            assert np.all(peaks[k] - sampled <= peaks[k + 1] * h + 1e-12)

        below = columns[k - 1][:-1]
        fd = (below[2:] - below[:-2]) / (2 * h)
        exact = columns[k][1:-2]
        if traj.degree == 3 and k >= 2:
            fd, exact = fd[~near_knot], exact[~near_knot]
            np.testing.assert_allclose(fd, exact, rtol=0, atol=1e-9)
        else:
            assert np.all(np.abs(fd - exact) <= peaks[k + 2] * h**2 / 6 + 1e-9)
        fd_peak = np.abs(fd).max(axis=0)
        bound = peaks[k + 1] * 2 * h + peaks[k + 2] * h**2 / 6 + 1e-9
        assert np.all(np.abs(fd_peak - peaks[k]) <= bound)


def test_csv_quotes_awkward_joint_names(tmp_path):
    spline, _, _ = make_spline(3)
    names = ("a,b", 'q"uote', "new\nline", "ü ünicode", "$x$", "=SUM(A1)")
    traj = Trajectory(spline, names)
    path = traj.to_csv(tmp_path / "odd.csv", rate_hz=20.0)
    data = read_csv(path)
    assert data.joint_names == names
    _check_against_traj(traj, data.samples, 20.0)


def test_read_csv_rejects_foreign_file(tmp_path):
    path = tmp_path / "x.csv"
    path.write_text("t,a,b\n1,2,3\n")
    with pytest.raises(OutputError, match="not an hstraj CSV"):
        read_csv(path)


# -- JSON ------------------------------------------------------------------------------------


def test_json_ros_shape_and_round_trip(planned, tmp_path):
    traj, _, _ = planned
    rate = 100.0
    path = traj.to_json(tmp_path / "traj.json", rate_hz=rate)
    doc = json.loads(Path(path).read_text())
    assert doc["joint_names"] == list(NAMES)
    assert doc["header"] == {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""}
    points = doc["points"]
    times = traj.sample(rate).time
    assert len(points) == times.size
    for point, t in zip(points, times, strict=True):
        assert point["effort"] == []
        for key in ("positions", "velocities", "accelerations"):
            assert len(point[key]) == 6
        stamp = point["time_from_start"]
        assert isinstance(stamp["sec"], int) and isinstance(stamp["nanosec"], int)
        assert 0 <= stamp["nanosec"] < 1_000_000_000
        assert abs(stamp["sec"] + stamp["nanosec"] * 1e-9 - t) <= 0.5e-9 + 1e-15 * t
    data = read_json(path)
    assert data.joint_names == NAMES
    s = traj.sample(rate)
    np.testing.assert_allclose(data.samples.time, s.time, rtol=0, atol=0.5e-9)
    for key in ("position", "velocity", "acceleration"):
        np.testing.assert_array_equal(getattr(data.samples, key), getattr(s, key))
    assert np.all(np.isnan(data.samples.jerk))  # the message has no jerk: unknown, not zero


def test_exports_are_atomic_when_folder_missing(planned, tmp_path):
    traj, _, _ = planned
    with pytest.raises(OutputError, match="does not exist"):
        traj.to_json(tmp_path / "nope" / "t.json")
    with pytest.raises(OutputError, match="does not exist"):
        traj.to_csv(tmp_path / "nope" / "t.csv")
    assert list(tmp_path.iterdir()) == []


# -- issue 10 item 3: one trajectory form (the Hermite piecewise polynomial) -----------------


def _ppoly_reference(spline) -> PPoly:
    """scipy's PPoly on the spline's own breakpoints and segment coefficients.

    ``coefficients[k, i]`` multiplies ``tau^k`` with ``tau = (t - x_i) / h_i``; PPoly wants
    the coefficient of ``(t - x_i)^(p - k)`` first, i.e. ``coefficients[k] / h^k`` reversed.
    """
    x = np.asarray(spline.breakpoints)
    h = np.asarray(spline.intervals)
    d = np.asarray(spline.coefficients)  # (p + 1, K, n)
    c = d / h[None, :, None] ** np.arange(d.shape[0])[:, None, None]
    return PPoly(c[::-1], x)


def test_trajectory_evaluates_the_form_the_verdict_uses(planned):
    """Trajectory, its peaks and the optimizers' evaluator share one set of coefficients."""
    from hstraj.spline.evaluator import PeakEvaluator

    traj, q_via, dt = planned
    spline = traj.spline
    ev = PeakEvaluator(q_via, traj.degree, Boundary.rest(6))
    a, b = spline.peaks(), ev.peaks(dt)
    for key in ("position_min", "position_max", "velocity", "acceleration", "jerk"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    ref = _ppoly_reference(spline)
    t = np.linspace(0.0, traj.duration, 301)
    for order in range(4):
        want = ref.derivative(order)(t) if order else ref(t)
        np.testing.assert_allclose(traj(t, order), want, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(spline.breakpoints, traj.via_times)
    np.testing.assert_array_equal(traj.via_points, q_via)


# -- issue 12 item 2: evaluation like scipy / toppra / ruckig ---------------------------------


def test_scalar_time_gives_a_vector_and_an_array_a_matrix(planned):
    traj, _, _ = planned
    assert traj(0.5).shape == (6,)
    assert traj(np.float64(0.5), 2).shape == (6,)
    assert traj(np.array(0.5)).shape == (6,)
    assert traj([0.5]).shape == (1, 6)
    assert traj(np.array([0.5, 1.0]), 1).shape == (2, 6)
    assert traj(np.array([])).shape == (0, 6)
    np.testing.assert_array_equal(traj(0.5), traj(np.array([0.5, 1.0]))[0])


def test_at_time_gives_position_velocity_acceleration(planned):
    traj, _, _ = planned
    position, velocity, acceleration = traj.at_time(0.7)
    for order, got in enumerate((position, velocity, acceleration)):
        assert got.shape == (6,)
        np.testing.assert_array_equal(got, traj(0.7, order))
    t = np.array([0.0, 0.3, traj.duration])
    for order, got in enumerate(traj.at_time(t)):
        np.testing.assert_array_equal(got, traj(t, order))


def test_end_time_of_a_long_plan_always_works():
    """100 via points: ``result.trajectory(result.total_time)`` used to raise (last bit)."""
    from hstraj.planner import plan_joints
    from hstraj.timing.limits import Limits

    rng = np.random.default_rng(3)
    q = np.cumsum(rng.uniform(-0.3, 0.3, (100, 3)), axis=0)
    result = plan_joints(q, Limits([1.0] * 3, [2.0] * 3, [5.0] * 3), method="tsqp", seed=1,
                         max_evals=300)
    traj = result.trajectory
    assert result.total_time == traj.duration
    np.testing.assert_allclose(traj(result.total_time), q[-1], atol=1e-9)
    np.testing.assert_allclose(traj(float(np.sum(result.intervals))), q[-1], atol=1e-9)
    # a sum in another order lands within a few ulps of T: still the end
    t_sum = math.fsum(result.intervals.tolist()) * (1 + 4 * np.finfo(float).eps)
    np.testing.assert_allclose(traj(t_sum), q[-1], atol=1e-9)


def test_past_the_end_of_a_rest_plan_is_the_rest_state(planned):
    traj, q_via, _ = planned
    end = traj(traj.duration)
    for t in (traj.duration * (1 + 1e-6), traj.duration + 10.0):
        np.testing.assert_array_equal(traj(t), end)
        for order in (1, 2, 3):
            np.testing.assert_array_equal(traj(t, order), np.zeros(6))
    inside = np.array([0.5, traj.duration + 1.0])
    np.testing.assert_array_equal(traj(inside, 1)[1], np.zeros(6))
    np.testing.assert_array_equal(traj(inside, 1)[0], traj(0.5, 1))


def _moving_end() -> Trajectory:
    q = np.array([[0.0, 0.0], [0.5, -0.2], [1.0, 0.3]])
    b = Boundary(np.zeros(2), np.array([0.2, -0.1]), np.zeros(2), np.zeros(2))
    return Trajectory(interpolate(q, np.array([1.0, 1.5]), 5, b), ("a", "b"))


@pytest.mark.parametrize("t", [2.5 + 1e-6, 3.0, 1e300])
def test_past_the_end_of_a_moving_end_raises_a_clear_error(t):
    traj = _moving_end()
    with pytest.raises(HstrajError, match="past the end") as info:
        traj(np.array([1.0, t]))
    text = str(info.value)
    assert "np." not in text and "array(" not in text and "\n" not in text
    assert "does not end at rest" in text
    np.testing.assert_allclose(traj(2.5, 1), [0.2, -0.1], atol=1e-12)  # the end itself works


@pytest.mark.parametrize("t", [-1e-6, -1.0, np.nan, np.inf, -np.inf])
def test_times_before_the_start_or_not_finite_raise(planned, t):
    traj, _, _ = planned
    with pytest.raises(HstrajError, match="t ") as info:
        traj(np.array([0.0, t]))
    assert "np." not in str(info.value)


# -- issue 12 item 3: samples on a fixed grid ---------------------------------------------------


@pytest.mark.parametrize("rate", [250.0, 333.0, 7.0, 1000.0])
def test_samples_lie_on_the_rate_grid_and_end_at_rest(planned, rate):
    traj, _, _ = planned
    s = traj.sample(rate)
    T = traj.duration
    np.testing.assert_array_equal(s.time, np.arange(s.n_samples) / rate)
    assert s.time[-1] >= T and s.time[-2] < T  # the last: the first grid time >= T
    np.testing.assert_array_equal(s.position[-1], traj(T))
    if s.time[-1] > T:  # held rest state
        for arr in (s.velocity, s.acceleration, s.jerk):
            np.testing.assert_array_equal(arr[-1], np.zeros(6))
    ref = _ppoly_reference(traj.spline)
    inside = s.time <= T
    for order, arr in enumerate((s.position, s.velocity, s.acceleration, s.jerk)):
        want = ref.derivative(order)(s.time[inside]) if order else ref(s.time[inside])
        np.testing.assert_allclose(arr[inside], want, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize(
    ("duration", "rate", "expected"),
    [
        (1.0, 4.0, [0.0, 0.25, 0.5, 0.75, 1.0]),  # T on the grid
        (1.1, 4.0, [0.0, 0.25, 0.5, 0.75, 1.0, 1.25]),  # the next grid time holds the end
        (0.3, 10.0, [0.0, 0.1, 0.2, 0.3]),  # 3 / 10 is 0.3 exactly
        (0.1 * 3, 10.0, [0.0, 0.1, 0.2, 0.3, 0.4]),  # 0.30000000000000004: just after 3 / 10
        (0.05, 1.0, [0.0, 1.0]),  # shorter than one period
    ],
)
def test_sample_times_are_the_rate_grid(duration, rate, expected):
    times = sample_times(duration, rate)
    np.testing.assert_array_equal(times, np.arange(len(expected)) / rate)
    np.testing.assert_allclose(times, expected, rtol=0, atol=0)
    assert times[-1] >= duration > times[-2]


def test_samples_of_a_moving_end_stop_at_T():
    """A plan that does not end at rest cannot be held past T: its last sample is T itself."""
    traj = _moving_end()
    s = traj.sample(4.0)
    np.testing.assert_array_equal(s.time[:-1], np.arange(s.n_samples - 1) / 4.0)
    assert s.time[-1] == traj.duration == 2.5 and s.time[-2] == 2.25
    s = traj.sample(3.0)
    assert s.time[-1] == 2.5 and s.time[-2] == 7 / 3


def test_csv_and_json_rows_are_on_the_grid(planned, tmp_path):
    traj, _, _ = planned
    rate = 200.0
    data = read_csv(traj.to_csv(tmp_path / "t.csv", rate_hz=rate)).samples
    np.testing.assert_array_equal(data.time, np.arange(data.n_samples) / rate)
    doc = json.loads(Path(traj.to_json(tmp_path / "t.json", rate_hz=rate)).read_text())
    ns = [p["time_from_start"]["sec"] * 10**9 + p["time_from_start"]["nanosec"]
          for p in doc["points"]]
    assert ns == [round(k * 1e9 / rate) for k in range(len(ns))]  # 5 ms steps exactly
    assert len(ns) == data.n_samples


# -- issue 12 item 4: trajectory.json is a trajectory_msgs/msg/JointTrajectory ----------------


def test_json_is_exactly_the_ros_message(planned, tmp_path):
    traj, _, _ = planned
    doc = json.loads(Path(traj.to_json(tmp_path / "t.json", rate_hz=100.0)).read_text())
    assert set(doc) == {"header", "joint_names", "points"}
    assert set(doc["header"]) == {"stamp", "frame_id"}
    for point in doc["points"]:
        assert set(point) == {"positions", "velocities", "accelerations", "effort",
                              "time_from_start"}
        assert point["effort"] == []


def test_json_effort_is_filled_when_torques_are_known(planned, tmp_path):
    traj, _, _ = planned
    n = traj.sample(50.0).n_samples
    effort = np.arange(n * 6, dtype=float).reshape(n, 6) / 7.0
    doc = json.loads(Path(traj.to_json(tmp_path / "t.json", 50.0, effort=effort)).read_text())
    np.testing.assert_array_equal([p["effort"] for p in doc["points"]], effort)
    with pytest.raises(HstrajError, match="effort"):
        traj.to_json(tmp_path / "bad.json", 50.0, effort=effort[:-1])
    with pytest.raises(HstrajError, match="effort"):
        traj.to_json(tmp_path / "bad.json", 50.0, effort=np.full((n, 6), np.nan))
    assert not (tmp_path / "bad.json").exists()


def test_trajectory_dict_rebuilds_with_scipy_alone(planned):
    """What result.json carries: the B-spline (degree, knots, control points) and the grid."""
    traj, _, _ = planned
    d = json.loads(json.dumps(traj.to_dict()))  # JSON-ready
    b = d["bspline"]
    rebuilt = BSpline(np.array(b["knots"]), np.array(b["control_points"]), b["degree"])
    s = traj.sample(100.0)
    inside = s.time <= traj.duration
    for order, arr in enumerate((s.position, s.velocity, s.acceleration, s.jerk)):
        scale = max(np.abs(arr).max(), 1.0)
        np.testing.assert_allclose(rebuilt(s.time[inside], nu=order), arr[inside], rtol=0,
                                   atol=1e-11 * scale)
    assert d["duration"] == traj.duration and d["joint_names"] == list(NAMES)
    assert d["via_times"] == traj.via_times.tolist()
