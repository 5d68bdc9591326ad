"""Tests of the planning API (hstraj.planner) on the QH165 case and on plain joint paths."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import make_interp_spline

import hstraj
from hstraj.errors import PlanningError
from hstraj.kinematics.robot import load_robot
from hstraj.planner import METHODS, plan, plan_joints
from hstraj.timing.limits import Boundary, Limits


@pytest.fixture(scope="module")
def qh165():
    case = hstraj.load_case(hstraj.bundled_case_path())
    robot = load_robot(case.robot.urdf, joint_names=case.robot.joint_names)
    return case, robot


def _independent_peaks(result) -> np.ndarray:
    """Peaks of scipy's clamped spline through the result's via points, densely sampled."""
    t, q, k = result.via_times, result.joint_via_points, 5 if result.spline == "quintic" else 3
    z = np.zeros(q.shape[1])
    both = ([(1, z), (2, z)], [(1, z), (2, z)])
    bc = ([(1, z)], [(1, z)]) if result.spline == "cubic-paper" else both
    inner = list(t[1:-1])
    if result.spline == "cubic":  # the extra knots: middle of the first and last intervals
        inner = [0.5 * (t[0] + t[1]), *inner, 0.5 * (t[-2] + t[-1])]
    knots = np.concatenate([[t[0]] * (k + 1), inner, [t[-1]] * (k + 1)])
    spl = make_interp_spline(t, q, k=k, t=knots, bc_type=bc)
    ts = np.linspace(0.0, t[-1], 40001)
    return np.array([np.abs(spl(ts, nu)).max(axis=0) for nu in (1, 2, 3)])


@pytest.mark.parametrize(("spline", "key"), [("quintic", "quintic"), ("cubic-paper", "cubic")])
def test_default_plan_of_the_case(qh165, spline: str, key: str) -> None:
    case, robot = qh165
    result = plan(case, spline=spline, seed=3, robot=robot, max_evals=3000)
    ref = case.reference[f"{key}_total_time"]
    assert result.feasible
    # Never faster than the best known optimum (up to its 6 printed digits), and close to it.
    assert ref * (1 - 1e-5) <= result.total_time <= ref * 1.01
    # Through every via point, to 1e-9 rad.
    got = result.trajectory(result.via_times)
    np.testing.assert_allclose(got, result.joint_via_points, atol=1e-9)
    np.testing.assert_allclose(
        result.joint_via_points, np.radians(case.reference["joint_via_points"]), atol=1e-5
    )
    # Within every limit by an independent dense check.
    peaks = _independent_peaks(result)
    lim = result.limits
    for row, limit in zip(peaks, (lim.velocity, lim.acceleration, lim.jerk), strict=False):
        assert np.all(row <= limit * (1 + 1e-9))
    assert np.all(result.total_time >= result.lower_bounds.sum())
    assert np.all(result.position_range[:, 0] >= lim.position_lower)
    assert np.all(result.position_range[:, 1] <= lim.position_upper)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("limit_mode", ["scaled", "penalty"])
def test_every_method_and_mode_gives_a_feasible_plan(qh165, method: str, limit_mode: str) -> None:
    case, robot = qh165
    result = plan(case, method=method, limit_mode=limit_mode, seed=7, max_evals=1500,
                  robot=robot)
    assert result.feasible, result.message
    assert result.evaluations <= 1500
    assert len(result.history.best) >= 1
    assert np.all(np.diff(result.history.best) <= 0)
    # A sanity bound only: small budgets; the benchmarks measure quality.
    assert result.total_time <= 1.25 * case.reference["quintic_total_time"]


def test_same_seed_same_plan(qh165) -> None:
    case, robot = qh165
    a = plan(case, method="nhs", seed=11, max_evals=800, robot=robot)
    b = plan(case, method="nhs", seed=11, max_evals=800, robot=robot)
    np.testing.assert_array_equal(a.intervals, b.intervals)
    c = plan(case, method="nhs", seed=12, max_evals=800, robot=robot)
    assert not np.array_equal(a.intervals, c.intervals)


def test_stop_below_stops_early(qh165) -> None:
    case, robot = qh165
    result = plan(case, method="hs", seed=1, max_evals=20000, stop_below=7.5, robot=robot)
    assert result.total_time < 7.5
    assert result.evaluations < 20000


def test_joint_space_plan_with_moving_boundaries() -> None:
    q = np.array([[0.0, 0.0], [0.5, -0.2], [1.0, 0.3]])
    lim = Limits([1.0, 1.0], [2.0, 2.0], [5.0, 5.0])
    b = Boundary(np.array([0.1, 0.0]), np.array([0.0, -0.1]), np.zeros(2), np.zeros(2))
    result = plan_joints(q, lim, boundary=b, method="nhs", seed=1, max_evals=2000)
    assert result.limit_mode == "penalty"  # time scaling does not apply
    assert result.feasible
    np.testing.assert_allclose(result.trajectory([0.0], 1)[0], [0.1, 0.0], atol=1e-9)
    np.testing.assert_allclose(result.trajectory([result.total_time], 1)[0], [0.0, -0.1],
                               atol=1e-9)


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"method": "ga"}, "method"),
        ({"spline": "septic"}, "spline"),
        ({"max_evals": 0}, "max_evals"),
        ({"stop_below": -1.0}, "stop_below"),
        ({"limit_mode": "clip"}, "limit_mode"),
    ],
)
def test_bad_planning_options(kwargs: dict, words: str) -> None:
    q = np.array([[0.0], [1.0]])
    with pytest.raises(PlanningError, match=words):
        plan_joints(q, Limits([1.0], [1.0], [1.0]), **kwargs)


def test_result_json_schema(qh165) -> None:
    case, robot = qh165
    d = plan(case, method="sqp", max_evals=2000, robot=robot).to_dict()
    for key in ("case", "spline", "method", "seed", "total_time", "intervals", "via_times",
                "joint_names", "joint_via_points", "peak_ratio", "position_range",
                "evaluations", "optimizer_wall_time", "feasible"):
        assert key in d
    assert set(d["peak_ratio"]) == {"velocity", "acceleration", "jerk"}
    assert abs(sum(d["intervals"]) - d["total_time"]) < 1e-12


def test_polish_finishes_a_short_harmony_search_at_the_optimum(qh165) -> None:
    case, robot = qh165
    rough = plan(case, method="nhs", seed=5, max_evals=600, robot=robot)
    fine = plan(case, method="nhs", seed=5, max_evals=600, robot=robot, polish=True)
    ref = case.reference["quintic_total_time"]
    assert fine.feasible and fine.evaluations <= 600
    assert fine.total_time <= rough.total_time
    assert abs(fine.total_time - ref) <= 1e-4 * ref


# -- issue 14 ---------------------------------------------------------------------------------

Q4 = np.array([[0.0, 0.0], [0.4, -0.3], [0.9, 0.1], [1.2, 0.5]])
LIM4 = Limits([1.0, 1.2], [2.0, 2.5], [6.0, 8.0])


def test_penalty_line_search_evaluates_each_spline_once(monkeypatch) -> None:
    from hstraj.spline.evaluator import PeakEvaluator
    from hstraj.timing.problem import TimingProblem

    rows: list[tuple[float, ...]] = []
    real, real_stacked = PeakEvaluator.peaks_batch, PeakEvaluator.stacked_peaks

    def spy(self, dt, per_segment=False):
        rows.extend(tuple(r) for r in np.atleast_2d(dt))
        return real(self, dt, per_segment=per_segment)

    def spy_stacked(self, dt):  # the per-segment ratios (the default upper bounds)
        rows.extend(tuple(r) for r in np.atleast_2d(dt))
        return real_stacked(self, dt)

    def no_feasible(self, x):
        raise AssertionError("feasible() called: the penalised value already says it")

    monkeypatch.setattr(PeakEvaluator, "peaks_batch", spy)
    monkeypatch.setattr(PeakEvaluator, "stacked_peaks", spy_stacked)
    monkeypatch.setattr(TimingProblem, "feasible", no_feasible)
    for preset in (None, "paper"):
        rows.clear()
        r = plan_joints(Q4, LIM4, method="nhs", limit_mode="penalty", seed=9, max_evals=1500,
                        preset=preset)
        # Every evaluation is one spline, and feasible() was never called: no trial point
        # pays a feasibility evaluation and then an objective one on the same spline.
        assert len(rows) == r.evaluations
        # The old pair showed as the same row twice in a row for every feasible trial point;
        # what remains are identical improvisations from a collapsed memory and the final
        # timing (8 and 1 of ~1500 here).
        repeats = sum(a == b for a, b in zip(rows, rows[1:], strict=False))
        assert repeats * 50 < len(rows), repeats


def test_max_iter_is_the_improvisation_budget_of_plan() -> None:
    seen: list[int] = []
    r = plan_joints(Q4, LIM4, method="nhs", seed=3, max_evals=50_000, max_iter=120,
                    callback=lambda s: seen.append(s.nit))
    assert seen[-1] == 120 and "iteration budget" in r.message
    assert r.evaluations < 50_000
    with pytest.raises(PlanningError, match="max_iter"):
        plan_joints(Q4, LIM4, method="nhs", max_iter=0)


@pytest.mark.parametrize("method", ["tsqp", "nhs"])
def test_the_rest_test_follows_what_each_form_honours(method: str) -> None:
    # Zero end velocities, non-zero end accelerations (issue 14 item 6, with issue 12 item 1):
    # the paper's cubic (Eq. 9: end velocities only) cannot honour them and refuses them
    # rather than dropping them; the default cubic (extra end knots) and the quintic honour
    # them, so neither can be time-scaled (penalty mode) and both start with them.
    z, a = np.zeros(2), np.array([0.3, -0.2])
    b = Boundary(z, z, a, -a)
    with pytest.raises(hstraj.HstrajError, match="cannot meet non-zero boundary accel"):
        plan_joints(Q4, LIM4, spline="cubic-paper", boundary=b, method=method, seed=1,
                    max_evals=1500)
    for spline in ("cubic", "quintic"):
        result = plan_joints(Q4, LIM4, spline=spline, boundary=b, method=method, seed=1,
                             max_evals=1500)
        assert result.limit_mode == "penalty"
        np.testing.assert_allclose(result.trajectory([0.0], 2)[0], a, atol=1e-9)
        np.testing.assert_allclose(result.trajectory([result.total_time], 2)[0], -a, atol=1e-9)
    # zero velocities and accelerations: the paper's cubic is at rest, time scaling applies
    rest = plan_joints(Q4, LIM4, spline="cubic-paper", boundary=Boundary(z, z), method=method,
                       seed=1, max_evals=1500)
    assert rest.limit_mode == "scaled" and rest.feasible
    assert "tsqp needs rest-to-rest" not in rest.message


def test_a_short_limit_vector_is_named_by_the_robots_joint_count(tmp_path) -> None:
    # issue 12 item 8: without robot.joint_names the robot says how many joints there are;
    # the short vector is the one named, whichever comes first in the file.
    from hstraj.errors import CaseError
    from hstraj.io.case import bundled_case_path, case_from_dict, tomllib

    raw = tomllib.loads(bundled_case_path().read_text())
    raw["robot"]["urdf"] = str(hstraj.bundled_robot_path("qh165"))
    del raw["robot"]["joint_names"]
    del raw["robot"]["joint_limits"]
    del raw["limits"]["velocity"]
    raw["limits"]["acceleration"] = raw["limits"]["acceleration"][:5]
    case = case_from_dict(raw)  # only the robot knows the joint count
    with pytest.raises(CaseError, match=r"limits\.acceleration.*has 5 entries but the robot "
                                        r"plans 6 joints") as err:
        plan(case, max_evals=50)
    assert "limits.jerk" not in str(err.value)
    raw["boundary"]["end_velocity"] = [0.0] * 7
    raw["limits"]["acceleration"] = raw["limits"]["jerk"]
    with pytest.raises(CaseError, match="boundary.*end_velocity: 7"):
        case_from_dict(raw)


def test_default_cubic_meets_the_stated_boundary(qh165) -> None:
    # issue 12 item 1: the case states zero velocity and acceleration at both ends; the
    # default cubic meets both (two extra knots), the paper's cubic the velocities only,
    # and says so.
    case, robot = qh165
    cubic = plan(case, spline="cubic", seed=3, robot=robot, max_evals=3000)
    paper = plan(case, spline="cubic-paper", seed=3, robot=robot, max_evals=3000)
    for result in (cubic, paper):
        assert result.feasible and result.trajectory.degree == 3
        got = result.trajectory(result.via_times)
        np.testing.assert_allclose(got, result.joint_via_points, atol=1e-9)
        ends = np.array([0.0, result.total_time])
        np.testing.assert_allclose(result.trajectory(ends, 1), 0.0, atol=1e-9)
    np.testing.assert_allclose(cubic.trajectory(np.array([0.0, cubic.total_time]), 2), 0.0,
                               atol=1e-9)
    assert np.abs(paper.trajectory(np.array([0.0, paper.total_time]), 2)).max() > 0.5
    assert cubic.boundary_met == ("velocity", "acceleration") and "meets" not in cubic.message
    assert paper.boundary_met == ("velocity",)
    assert "cubic-paper meets the boundary velocities only" in paper.message
    assert "note: cubic-paper meets the boundary velocities only" in paper.summary()
    assert paper.to_dict()["boundary_met"] == ["velocity"]
    # within every limit by an independent dense check, jerk included: no step at the ends
    peaks = _independent_peaks(cubic)
    lim = cubic.limits
    for row, limit in zip(peaks, (lim.velocity, lim.acceleration, lim.jerk), strict=True):
        assert np.all(row <= limit * (1 + 1e-9))
    # the same via-point intervals are what the optimizer chose (one per interval)
    assert cubic.intervals.shape == paper.intervals.shape == (case.n_via - 1,)
    np.testing.assert_allclose(np.diff(cubic.via_times), cubic.intervals, rtol=1e-12)


def test_a_boundary_the_form_cannot_meet_is_refused() -> None:
    q = np.array([[0.0, 0.0], [0.5, -0.2], [1.0, 0.3]])
    lim = Limits([1.0, 1.0], [2.0, 2.0], [5.0, 5.0])
    accelerating = Boundary(np.zeros(2), np.zeros(2), np.array([0.2, 0.0]), np.zeros(2))
    with pytest.raises(hstraj.HstrajError, match="cannot meet non-zero boundary accel"):
        plan_joints(q, lim, spline="cubic-paper", boundary=accelerating, max_evals=200)
    # the default cubic meets it (penalty mode: time scaling would change the acceleration)
    result = plan_joints(q, lim, spline="cubic", boundary=accelerating, method="nhs", seed=1,
                         max_evals=2000)
    assert result.limit_mode == "penalty" and result.feasible
    np.testing.assert_allclose(result.trajectory([0.0], 2)[0], [0.2, 0.0], atol=1e-9)
