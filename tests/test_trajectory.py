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

from hstraj.errors import OutputError, SplineError
from hstraj.io.case import load_case
from hstraj.spline.piecewise import interpolate
from hstraj.timing.limits import Boundary
from hstraj.trajectory import Samples, Trajectory, read_csv, read_json, sample_times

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


def test_scalar_time_gives_one_row(planned):
    traj, _, _ = planned
    assert traj(0.5).shape == (1, 6)
    assert traj(np.float64(0.5), 2).shape == (1, 6)
    np.testing.assert_array_equal(traj(0.5)[0], traj(np.array([0.5, 1.0]))[0])
    assert traj.degree in (3, 5)
    assert traj.joint_names == NAMES


@pytest.mark.parametrize("bad_t", [-1e-9, np.nan, np.inf])
def test_time_outside_range_raises(planned, bad_t):
    traj, _, _ = planned
    with pytest.raises(SplineError, match="t must"):
        traj(bad_t)
    with pytest.raises(SplineError, match=r"\[0, T\]"):
        traj(traj.duration + 1e-9)


@pytest.mark.parametrize("order", [-1, 1.5, True])
def test_bad_order_raises(planned, order):
    traj, _, _ = planned
    with pytest.raises(SplineError, match="order"):
        traj(0.1, order)


def test_bad_joint_names_raise():
    spline, _, _ = make_spline(5)
    with pytest.raises(SplineError, match="6 joints but 5"):
        Trajectory(spline, NAMES[:5])
    with pytest.raises(SplineError, match="unique"):
        Trajectory(spline, ("a", "a", "b", "c", "d", "e"))
    with pytest.raises(SplineError, match="non-empty"):
        Trajectory(spline, ("", "a", "b", "c", "d", "e"))
    with pytest.raises(SplineError, match="not one string"):
        Trajectory(spline, "abcdef")


# -- sampling grid --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("duration", "rate", "expected"),
    [
        (1.0, 4.0, [0.0, 0.25, 0.5, 0.75, 1.0]),  # T * rate integer: no extra point
        (1.1, 4.0, [0.0, 0.25, 0.5, 0.75, 1.0, 1.1]),  # last gap 0.1 s
        (0.3, 10.0, [0.0, 0.1, 0.2, 0.3]),  # 0.3 * 10 = 2.9999999999999996 in floats
        (0.1, 100.0, [k / 100 for k in range(11)]),
        (0.05, 1.0, [0.0, 0.05]),  # shorter than one period
    ],
)
def test_sample_times_rule(duration, rate, expected):
    times = sample_times(duration, rate)
    np.testing.assert_allclose(times, expected, atol=1e-15)
    assert times[0] == 0.0
    assert times[-1] == duration  # exactly


@pytest.mark.parametrize("rate", [0.0, -250.0, math.nan, math.inf, "fast", None])
def test_bad_rate_raises(planned, rate):
    traj, _, _ = planned
    with pytest.raises(SplineError, match="rate_hz"):
        traj.sample(rate)


@pytest.mark.parametrize("rate", [250.0, 333.0, 7.0])
def test_sample_grid_uniform_and_values_match(planned, rate):
    traj, _, _ = planned
    s = traj.sample(rate)
    assert isinstance(s, Samples)
    n_expected = math.floor(traj.duration * rate) + 1
    if not math.isclose(n_expected - 1, traj.duration * rate, rel_tol=0, abs_tol=1e-9):
        n_expected += 1
    assert s.n_samples == n_expected
    assert s.time[0] == 0.0 and s.time[-1] == traj.duration
    steps = np.diff(s.time)
    np.testing.assert_allclose(steps[:-1], 1.0 / rate, rtol=1e-9)
    assert 0 < steps[-1] <= 1.0 / rate * (1 + 1e-9)
    ref = scipy_bspline(traj)
    for order, arr in enumerate((s.position, s.velocity, s.acceleration, s.jerk)):
        assert arr.shape == (s.n_samples, 6)
        np.testing.assert_allclose(arr, ref(s.time, nu=order), rtol=1e-10, atol=1e-10)
    with pytest.raises(ValueError):
        s.position[0, 0] = 1.0  # read-only


# -- CSV -------------------------------------------------------------------------------------


def _check_against_traj(traj: Trajectory, s: Samples, rate: float) -> None:
    assert s.time[0] == 0.0 and s.time[-1] == traj.duration
    np.testing.assert_allclose(np.diff(s.time)[:-1], 1.0 / rate, rtol=1e-9)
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
            assert np.all(peaks[k] - sampled <= peaks[k + 1] * h / 2 + 1e-12)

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
    traj, _, dt = planned
    rate = 100.0
    path = traj.to_json(tmp_path / "traj.json", rate_hz=rate)
    doc = json.loads(Path(path).read_text())
    assert doc["joint_names"] == list(NAMES)
    assert doc["header"] == {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""}
    points = doc["points"]
    times = np.array(doc["hstraj"]["time"])
    assert len(points) == times.size
    for point, t in zip(points, times, strict=True):
        assert set(point) == {
            "positions",
            "velocities",
            "accelerations",
            "effort",
            "time_from_start",
        }
        assert point["effort"] == []
        for key in ("positions", "velocities", "accelerations"):
            assert len(point[key]) == 6
        stamp = point["time_from_start"]
        assert isinstance(stamp["sec"], int) and isinstance(stamp["nanosec"], int)
        assert 0 <= stamp["nanosec"] < 1_000_000_000
        assert abs(stamp["sec"] + stamp["nanosec"] * 1e-9 - t) <= 0.5e-9 + 1e-15 * t
    last = points[-1]["time_from_start"]
    assert last["sec"] + 1e-9 * last["nanosec"] == pytest.approx(dt.sum(), abs=1e-9)
    data = read_json(path)
    assert data.joint_names == NAMES
    assert data.degree == traj.degree
    np.testing.assert_array_equal(data.via_times, traj.via_times)
    _check_against_traj(traj, data.samples, rate)
    np.testing.assert_allclose(doc["hstraj"]["via_points"], traj.via_points, atol=0)
    assert doc["hstraj"]["units"]["jerk"] == "rad/s^3"


def test_json_without_extras_reads_times_from_stamps(planned, tmp_path):
    traj, _, _ = planned
    doc = traj.json_document(50.0)
    ros_only = {k: doc[k] for k in ("header", "joint_names", "points")}
    path = tmp_path / "ros.json"
    path.write_text(json.dumps(ros_only))
    data = read_json(path)
    np.testing.assert_allclose(data.samples.time, doc["hstraj"]["time"], atol=1e-9)
    np.testing.assert_array_equal(data.samples.velocity, traj.sample(50.0).velocity)


def test_exports_are_atomic_when_folder_missing(planned, tmp_path):
    traj, _, _ = planned
    with pytest.raises(OutputError, match="does not exist"):
        traj.to_json(tmp_path / "nope" / "t.json")
    with pytest.raises(OutputError, match="does not exist"):
        traj.to_csv(tmp_path / "nope" / "t.csv")
    assert list(tmp_path.iterdir()) == []


# -- issue 10 item 3: one trajectory form (the Hermite piecewise polynomial) -----------------


def test_trajectory_evaluates_the_form_the_verdict_uses(planned):
    """Trajectory, its peaks and the optimizers' evaluator share one set of coefficients."""
    from hstraj.spline.evaluator import PeakEvaluator

    traj, q_via, dt = planned
    a, b = traj.spline.peaks(), PeakEvaluator(q_via, traj.degree, Boundary.rest(6)).peaks(dt)
    for key in ("position_min", "position_max", "velocity", "acceleration", "jerk"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    np.testing.assert_array_equal(traj.via_points, q_via)


def test_trajectory_dict_rebuilds_with_scipy_alone(planned):
    """What result.json carries: the B-spline (degree, knots, control points)."""
    traj, _, _ = planned
    d = json.loads(json.dumps(traj.to_dict()))  # JSON-ready
    b = d["bspline"]
    rebuilt = BSpline(np.array(b["knots"]), np.array(b["control_points"]), b["degree"])
    t = np.linspace(0.0, traj.duration, 301)
    for order in range(4):
        want = traj(t, order)
        np.testing.assert_allclose(rebuilt(t, nu=order), want, rtol=0,
                                   atol=1e-11 * max(np.abs(want).max(), 1.0))
    assert d["duration"] == traj.duration and d["joint_names"] == list(NAMES)
    assert d["via_times"] == traj.via_times.tolist() and d["degree"] == traj.degree
