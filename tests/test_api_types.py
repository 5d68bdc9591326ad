"""Every public entry point turns bad argument types into an HstrajError (issue 13, class 10).

Two parts:

- ``HOLES``: the probe's examples and their kin, one row each: a ragged list, strings
  where numbers belong, ``None`` or ``{}`` where an object belongs, complex, string and
  bool arrays (silently cast before), ``max_evals=True``, a budget below what a method
  must spend. Each must raise an `HstrajError` subclass naming the argument.
- a bounded fuzz: each public entry point is called with one argument at a time replaced
  by a value from ``JUNK``; the call may succeed (some junk is valid) or raise an
  `HstrajError`, never anything else (no raw TypeError, ValueError, AttributeError,
  IndexError, no numpy ComplexWarning).

And a bounded fuzz of the command line: random argument lists built from the real options
with valid and invalid values; the exit status is 0, 1 or 2, an error is one line, no
traceback, and a failed run leaves no file.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import hstraj
from hstraj.cli import main
from hstraj.errors import HstrajError
from hstraj.optimize.harmony import HarmonyOptions

from .urdf_text import J, joint_case, write_robot

Q = [[0.0, 0.0], [1.0, 0.5], [0.0, 1.0]]
LIM = hstraj.Limits([1.0, 1.0], [1.0, 1.0], [1.0, 1.0])
ONES = [1.0, 1.0]
TORQUE_LIM = hstraj.Limits([1.0, 1.0], [1.0, 1.0], [1.0, 1.0], torque=[5.0, 5.0])


def _traj() -> hstraj.Trajectory:
    return hstraj.plan_joints(Q, LIM, max_evals=40).trajectory


HOLES: list[tuple[str, Callable[[], object], str]] = [
    ("ragged q_via", lambda: hstraj.plan_joints([[0.0, 1.0], [1.0]], LIM), "q_via"),
    ("q_via of strings", lambda: hstraj.plan_joints([["0", "1"], ["1", "0"]], LIM), "q_via"),
    ("q_via complex", lambda: hstraj.plan_joints(np.array(Q) + 1j, LIM), "q_via"),
    ("q_via bool", lambda: hstraj.plan_joints([[True, False], [False, True]], LIM), "q_via"),
    ("q_via None", lambda: hstraj.plan_joints(None, LIM), "q_via"),  # type: ignore[arg-type]
    ("limits None", lambda: hstraj.plan_joints(Q, None), "limits"),  # type: ignore[arg-type]
    ("limits a dict", lambda: hstraj.plan_joints(Q, {"velocity": 1}), "limits"),  # type: ignore[arg-type]
    ("Limits velocity 'abc'", lambda: hstraj.Limits("abc", ONES, ONES), "velocity"),
    ("Limits velocity ragged", lambda: hstraj.Limits([[1.0], [1.0, 2.0]], ONES, ONES),
     "velocity"),
    ("Limits velocity complex", lambda: hstraj.Limits([1 + 1j, 1.0], ONES, ONES), "velocity"),
    ("Limits velocity strings", lambda: hstraj.Limits(["1", "2"], ONES, ONES), "velocity"),
    ("Limits velocity bools", lambda: hstraj.Limits([True, True], ONES, ONES), "velocity"),
    ("Limits velocity None", lambda: hstraj.Limits(None, ONES, ONES), "velocity"),  # type: ignore[arg-type]
    ("Limits position_lower 'x'", lambda: hstraj.Limits(ONES, ONES, ONES, "x"),  # type: ignore[arg-type]
     "position_lower"),
    ("Boundary ragged", lambda: hstraj.Boundary([[0.0], [0.0, 1.0]], [0.0, 0.0]),
     "start_velocity"),
    ("Boundary strings", lambda: hstraj.Boundary(["a", "b"], [0.0, 0.0]), "start_velocity"),
    ("stop_below '1'", lambda: hstraj.plan_joints(Q, LIM, stop_below="1"), "stop_below"),  # type: ignore[arg-type]
    ("stop_below True", lambda: hstraj.plan_joints(Q, LIM, stop_below=True), "stop_below"),
    ("options {}", lambda: hstraj.plan_joints(Q, LIM, method="nhs", options={}), "options"),  # type: ignore[arg-type]
    ("max_evals True", lambda: hstraj.plan_joints(Q, LIM, max_evals=True), "max_evals"),
    ("max_evals 2.5", lambda: hstraj.plan_joints(Q, LIM, max_evals=2.5), "max_evals"),  # type: ignore[arg-type]
    ("max_evals 1 with nhs", lambda: hstraj.plan_joints(Q, LIM, method="nhs", max_evals=1),
     "max_evals"),
    ("seed 'x'", lambda: hstraj.plan_joints(Q, LIM, method="hs", seed="x"), "seed"),  # type: ignore[arg-type]
    ("seed 1.5", lambda: hstraj.plan_joints(Q, LIM, method="hs", seed=1.5), "seed"),  # type: ignore[arg-type]
    ("method 3", lambda: hstraj.plan_joints(Q, LIM, method=3), "method"),  # type: ignore[arg-type]
    ("spline 5", lambda: hstraj.plan_joints(Q, LIM, spline=5), "spline"),  # type: ignore[arg-type]
    ("upper strings", lambda: hstraj.plan_joints(Q, LIM, upper=["a", "b"]), "upper"),
    ("x0 complex", lambda: hstraj.plan_joints(Q, LIM, method="sqp", x0=[1j, 1j]), "x0"),
    ("joint_names 3", lambda: hstraj.plan_joints(Q, LIM, joint_names=3), "joint_names"),  # type: ignore[arg-type]
    ("callback 3", lambda: hstraj.plan_joints(Q, LIM, callback=3), "callback"),  # type: ignore[arg-type]
    ("boundary 'rest'", lambda: hstraj.plan_joints(Q, LIM, boundary="rest"), "boundary"),  # type: ignore[arg-type]
    ("plan case None", lambda: hstraj.plan(None), "case"),  # type: ignore[arg-type]
    ("plan case 3", lambda: hstraj.plan(3), "case"),  # type: ignore[arg-type]
    ("load_case None", lambda: hstraj.load_case(None), "path"),  # type: ignore[arg-type]
    ("load_robot None", lambda: hstraj.load_robot(None), "source"),  # type: ignore[arg-type]
    ("interpolate complex dt", lambda: hstraj.interpolate(Q, [1j, 1j]), "dt"),
    ("interpolate ragged q", lambda: hstraj.interpolate([[0.0], [1.0, 2.0]], ONES), "q_via"),
    ("interpolate degree '5'", lambda: hstraj.interpolate(Q, ONES, "5"), "degree"),  # type: ignore[arg-type]
    ("pose_from_xyz_rpy strings", lambda: hstraj.pose_from_xyz_rpy(["a", "b", "c"], [0, 0, 0]),
     "xyz"),
    ("pose_from_xyz_rpy ragged", lambda: hstraj.pose_from_xyz_rpy([[0, 0, 0], [0]], [0, 0, 0]),
     "xyz"),
    ("Trajectory(t) strings", lambda: _traj()(["a"]), "t"),
    ("Trajectory(t) complex", lambda: _traj()(np.array([0.1 + 1j])), "t"),
    ("Trajectory.sample 'fast'", lambda: _traj().sample("fast"), "rate_hz"),  # type: ignore[arg-type]
    ("Trajectory.sample True", lambda: _traj().sample(True), "rate_hz"),
    ("HarmonyOptions hms 'ten'", lambda: HarmonyOptions(hms="ten"), "hms"),  # type: ignore[arg-type]
    # A memory of 10**10 harmonies asked numpy for 75 GB (MemoryError) before it was bounded.
    ("HarmonyOptions hms 10**10", lambda: HarmonyOptions(hms=10**10, max_evals=None,
                                                         max_iter=10), "hms"),
    ("polish 'no'", lambda: hstraj.plan_joints(Q, LIM, polish="no"), "polish"),  # type: ignore[arg-type]
    ("polish 1", lambda: hstraj.plan_joints(Q, LIM, polish=1), "polish"),  # type: ignore[arg-type]
    ("inverse_dynamics 3", lambda: hstraj.plan_joints(Q, TORQUE_LIM, inverse_dynamics=3),  # type: ignore[arg-type]
     "inverse_dynamics"),
    ("inverse_dynamics of the wrong shape", lambda: hstraj.plan_joints(
        Q, TORQUE_LIM, inverse_dynamics=lambda q, qd, qdd: q[:, :1]), "inverse_dynamics"),
    ("inverse_dynamics giving strings", lambda: hstraj.plan_joints(
        Q, TORQUE_LIM, inverse_dynamics=lambda q, qd, qdd: "tau"), "inverse_dynamics"),
]


@pytest.mark.parametrize(("label", "call", "name"), HOLES, ids=[h[0] for h in HOLES])
def test_type_holes_raise_hstraj_errors(label: str, call: Callable[[], object], name: str
                                        ) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a ComplexWarning is a silent cast: not allowed
        with pytest.raises(HstrajError) as info:
            call()
    assert name in str(info.value), str(info.value)


# -- fuzz of the public entry points ------------------------------------------------------

JUNK: list[Any] = [
    None, "abc", "1", b"1", {}, [], [[1.0], [1.0, 2.0]], 1 + 2j, np.array([1 + 1j, 2.0]),
    True, np.array(["a", "b"]), np.array([True, False]), math.nan, -1, 0, 1e308, object(),
    np.array([[1.0, 2.0]]), [1.0, 2.0, 3.0], ("x",),
]


def _entry_points(tmp: Path) -> list[tuple[str, Callable[..., object], dict[str, Any]]]:
    urdf = write_robot(tmp, [J("a"), J("b")])
    case = tmp / "case.toml"
    case.write_text(joint_case(urdf, Q), encoding="utf-8")
    robot = hstraj.load_robot(urdf)
    traj = _traj()
    return [
        ("plan_joints", hstraj.plan_joints,
         {"q_via": Q, "limits": LIM, "spline": "cubic", "method": "tsqp", "max_evals": 30,
          "seed": 1, "stop_below": None, "upper": None, "x0": None, "boundary": None,
          "joint_names": None, "limit_mode": "scaled"}),
        ("plan", hstraj.plan, {"case": case, "max_evals": 30, "spline": "cubic",
                               "robot": robot}),
        ("Limits", hstraj.Limits, {"velocity": ONES, "acceleration": ONES, "jerk": ONES,
                                   "position_lower": None, "position_upper": None}),
        ("Boundary", hstraj.Boundary, {"start_velocity": [0.0, 0.0],
                                       "end_velocity": [0.0, 0.0]}),
        ("interpolate", hstraj.interpolate, {"q_via": Q, "dt": ONES, "degree": 5,
                                             "boundary": None}),
        ("load_case", hstraj.load_case, {"path": case}),
        ("load_robot", hstraj.load_robot, {"source": urdf, "joint_names": None,
                                           "base_frame": None, "tip_frame": None}),
        ("pose_from_xyz_rpy", hstraj.pose_from_xyz_rpy, {"xyz": [0, 0, 1], "rpy": [0, 0, 0]}),
        ("solve_ik", hstraj.solve_ik, {"robot": robot, "poses": robot.tip_pose([0.1, 0.2]),
                                       "seed": [0.0, 0.0]}),
        ("Trajectory.__call__", traj.__call__, {"t": 0.1, "order": 1}),
        ("Trajectory.sample", traj.sample, {"rate_hz": 10.0}),
        ("Trajectory.to_csv", traj.to_csv, {"path": tmp / "t.csv", "rate_hz": 10.0}),
        ("Robot.tip_pose", robot.tip_pose, {"q": [0.1, 0.2]}),
        ("Robot.full_configuration", robot.full_configuration, {"q": [0.1, 0.2]}),
        ("Robot.tip_positions", robot.tip_positions, {"q": [[0.1, 0.2]]}),
        ("HarmonyOptions", HarmonyOptions, {"hms": 10, "hmcr": 0.9, "par": 0.3}),
    ]


def test_fuzz_public_entry_points(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)  # junk such as path="abc" is a valid relative file name
    leaks = []
    for label, func, good in _entry_points(tmp_path):
        for key in good:
            for junk in JUNK:
                kwargs = dict(good, **{key: junk})
                try:
                    with warnings.catch_warnings():
                        warnings.simplefilter("error")
                        func(**kwargs)
                except HstrajError:
                    pass
                except Exception as exc:  # noqa: BLE001 - the point of the test
                    leaks.append(f"{label}({key}={junk!r}): {type(exc).__name__}: {exc}")
    keys = sorted({leak.split("=")[0] for leak in leaks})
    assert not leaks, ", ".join(keys) + "\n" + "\n".join(leaks[:20]) + f"\n... {len(leaks)}"


# -- fuzz of the command line --------------------------------------------------------------

NUMBERS = ["0", "1", "-1", "2.5", "1e308", "1e-300", "nan", "inf", "-inf", "abc", "", "1e3",
           "99999999999999999999999", "0x10", "1_000", " 5"]
OPTIONS: list[tuple[str, list[str]]] = [
    ("--method", ["tsqp", "nhs", "ihs", "hs", "sqp", "pso", ""]),
    ("--spline", ["cubic", "quintic", "linear"]),
    ("--seed", NUMBERS),
    ("--max-evals", ["20", "60", *NUMBERS]),
    ("--stop-below", NUMBERS),
    ("--limit-mode", ["scaled", "penalty", "x"]),
    ("--rate", ["10", "250", *NUMBERS]),
    ("--out", ["{tmp}/out", "{tmp}/" + "z" * 300, "/proc", "{tmp}/case.toml", "{tmp}/o/../o2",
               "{tmp}/.", "/dev/null", "rel/out"]),
]
FLAGS = ["--no-html", "--no-plots", "--quiet", "--polish", "--bogus", "-x"]


@st.composite
def argvs(draw: st.DrawFn) -> list[str]:
    argv = ["plan", "{case}"]
    for name, values in draw(st.lists(st.sampled_from(OPTIONS), max_size=5)):
        argv += [name, draw(st.sampled_from(values))]
    argv += draw(st.lists(st.sampled_from(FLAGS), max_size=3))
    if "--out" not in argv:
        argv += ["--out", "{tmp}/out"]
    if "--max-evals" not in argv:
        argv += ["--max-evals", "40"]
    return argv


@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(argv=argvs())
def test_fuzz_command_line(argv: list[str], tmp_path_factory: pytest.TempPathFactory,
                           capsys: pytest.CaptureFixture[str]) -> None:
    tmp = tmp_path_factory.mktemp("fuzz")
    urdf = write_robot(tmp, [J("a"), J("b")], visual=False)
    case = tmp / "case.toml"
    case.write_text(joint_case(urdf, Q), encoding="utf-8")
    args = [a.replace("{case}", str(case)).replace("{tmp}", str(tmp)) for a in argv]
    if "--max-evals" in args:  # keep the run bounded: a budget above 400 is capped here
        k = args.index("--max-evals") + 1
        try:
            if float(args[k]) > 400:
                args[k] = "400"
        except ValueError:
            pass
    before = _tree(tmp)
    cwd = os.getcwd()
    os.chdir(tmp)  # a relative --out lands in tmp, never in the repository
    try:
        code = main(args)
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    finally:
        os.chdir(cwd)
    err = capsys.readouterr().err
    assert code in (0, 1, 2), (args, code, err)
    assert "Traceback" not in err and "internal error" not in err, (args, err)
    if code == 2:
        assert len(err.strip().splitlines()) == 1, (args, err)
        assert _tree(tmp) == before, (args, err)  # a failed run leaves no file anywhere


def _tree(folder: Path) -> set[str]:
    return {str(p) for p in folder.rglob("*") if p.is_file()}


# -- max_evals is a cap on every evaluation of a plan ---------------------------------------

BUDGET_Q = [[0.0, 0.0], [1.0, 0.5], [0.0, 1.0], [0.3, 0.2]]
BUDGET_LIM = hstraj.Limits([1.0, 1.0], [1.0, 1.0], [1.0, 1.0])


def _toy_dynamics(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    return 2.0 * qdd + 0.1 * qd  # no gravity: any timing slow enough is within the torque


#: Problem kinds whose set-up differs: rest to rest (2 set-up evaluations), a moving end
#: (penalty mode, the doubling search of the box), upper bounds given (no set-up), a torque
#: limit (tsqp's dense path on a non-kinematic constraint), a start x0, polish.
BUDGET_KINDS: dict[str, dict[str, Any]] = {
    "quintic": {},
    "cubic": {"spline": "cubic"},
    "cubic-paper": {"spline": "cubic-paper"},
    "moving end": {"boundary": hstraj.Boundary([0.0, 0.0], [0.1, 0.0]),
                   "spline": "quintic"},
    "upper given": {"upper": [8.0, 8.0, 8.0]},
    "torque": {"limits": hstraj.Limits([1.0, 1.0], [1.0, 1.0], [1.0, 1.0], torque=[1.5, 1.5]),
               "inverse_dynamics": _toy_dynamics},
    "x0": {"x0": [3.0, 3.0, 3.0]},
    "polish": {"polish": True},
    "penalty": {"limit_mode": "penalty"},
}


@pytest.mark.parametrize("kind", BUDGET_KINDS)
@pytest.mark.parametrize("method", ["tsqp", "nhs", "ihs", "hs", "sqp"])
def test_max_evals_caps_every_evaluation(kind: str, method: str,
                                         monkeypatch: pytest.MonkeyPatch) -> None:
    """result.evaluations <= max_evals for every budget, set-up included, or a BudgetError.

    The count is checked against an independent one: the candidates that reached the
    constraints (`TimingProblem.segments`, which every counted entry point calls once per
    candidate, or the one-candidate kinematic path when it answers). A refused budget
    names its minimum, and that minimum plans.
    """
    from hstraj.errors import ArgumentError, BudgetError, PlanningError
    from hstraj.timing.kinematic_objective import KinematicObjective
    from hstraj.timing.problem import TimingProblem

    seen = [0]
    real, real_one = TimingProblem.segments, KinematicObjective.evaluate

    def counted(self: TimingProblem, dt: Any) -> Any:
        seen[0] += np.atleast_2d(dt).shape[0]
        return real(self, dt)

    def counted_one(self: KinematicObjective, x: Any, scaled: bool) -> Any:
        out = real_one(self, x, scaled)
        seen[0] += out is not None  # None: the general path (segments) takes it
        return out

    def counted_rows(real_rows: Any) -> Any:
        def rows(self: KinematicObjective, d: Any) -> Any:
            out = real_rows(self, d)
            seen[0] += 0 if out is None else d.shape[0]  # None: segments takes them
            return out
        return rows

    monkeypatch.setattr(TimingProblem, "segments", counted)
    monkeypatch.setattr(KinematicObjective, "evaluate", counted_one)
    for name in ("segment_rows", "segment_ratios"):  # tsqp's per-segment fast path
        monkeypatch.setattr(KinematicObjective, name,
                            counted_rows(getattr(KinematicObjective, name)))
    kw = dict(BUDGET_KINDS[kind])
    limits = kw.pop("limits", BUDGET_LIM)
    if kind == "x0" and method in ("nhs", "ihs", "hs"):
        kw["x0"] = [1.0, 1.0, 1.0]  # a harmony's x0 is a shape in "scaled" mode
    minima = set()
    for budget in (1, 2, 3, 5, 10, 25, 60):
        seen[0] = 0
        try:
            r = hstraj.plan_joints(BUDGET_Q, limits, method=method, max_evals=budget, seed=4,
                                   **kw)
        except BudgetError as exc:
            assert isinstance(exc, ArgumentError) and isinstance(exc, PlanningError)
            assert exc.max_evals == budget and exc.minimum > budget, str(exc)
            assert f"at least {exc.minimum}" in str(exc) and "max_evals" in str(exc)
            minima.add(exc.minimum)
            continue
        assert r.evaluations <= budget, (budget, r.evaluations, r.message)
        # The independent count: every candidate evaluated, set-up included.
        assert seen[0] == r.evaluations, (seen[0], r.evaluations)
    assert len(minima) <= 1  # one rule per problem and method, not a moving target
    for minimum in minima:  # the minimum named is enough
        seen[0] = 0
        r = hstraj.plan_joints(BUDGET_Q, limits, method=method, max_evals=minimum, seed=4, **kw)
        assert r.evaluations <= minimum and seen[0] == r.evaluations


def test_a_problem_solved_twice_counts_each_solve_alone() -> None:
    """A second solve of one problem is charged its set-up and its own evaluations only."""
    problem = hstraj.TimingProblem(BUDGET_Q, BUDGET_LIM)
    assert problem.setup_evaluations == 2  # the two shapes of the default upper bounds
    first = hstraj.solve(problem, "tsqp", max_evals=12)
    second = hstraj.solve(problem, "tsqp", max_evals=12)
    assert first.evaluations <= 12 and second.evaluations <= 12
    assert problem.evaluations == first.evaluations + second.evaluations - 2
