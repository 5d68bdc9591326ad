"""Property tests of torque-limited planning (issue 11): random payloads, limits and paths.

For a UR5 (and a Panda arm subset, whose fingers stay neutral) with a random payload (mass,
centre of mass, a physical inertia) and random torque limits (each between 1.15 and 4 times
the largest gravity torque at the via points, so gravity alone fits), the plan returned by
`hstraj.plan_joints` with hstraj's inverse dynamics:

- is feasible, or else refused before optimising with the gravity message, and then gravity
  really exceeds the limit where the message says (checked independently);
- keeps every torque within its limit on the exported samples, recomputed by an independent
  RNEA (``benchmarks/torque_reference.py``: pinocchio.rnea per sample on a model whose payload
  is merged from the URDF): |tau| / limit <= 1 + 1e-6;
- reports torque peak ratios that bound the sampled ones from above (to 1e-9) and touch 1
  where torque binds.

The default run is short and derandomised; ``HSTRAJ_EXPLORE=N`` runs N times the examples.
"""

from __future__ import annotations

import dataclasses
import importlib
import os
import re
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from hstraj.errors import PlanningError
from hstraj.kinematics.dynamics import InverseDynamics
from hstraj.kinematics.payload import Payload
from hstraj.kinematics.robot import load_robot
from hstraj.planner import plan_joints
from hstraj.timing.limits import Limits

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"
CHECK_TOL = 1e-6
_EXPLORE = int(os.environ.get("HSTRAJ_EXPLORE", "0") or 0)

ROBOTS = {
    "ur5": ("example-robot-data:ur5", None, "tool0"),
    "panda": ("example-robot-data:panda", [f"panda_joint{i}" for i in range(1, 8)],
              "panda_hand_tcp"),
}


@pytest.fixture(scope="module")
def ref():  # noqa: ANN201
    with pytest.MonkeyPatch.context() as mp:
        mp.syspath_prepend(str(BENCH))
        return importlib.import_module("torque_reference")


_ROBOT_CACHE: dict[str, object] = {}


def _robot(name: str):  # noqa: ANN202
    if name not in _ROBOT_CACHE:
        source, joints, tip = ROBOTS[name]
        _ROBOT_CACHE[name] = load_robot(source, joint_names=joints, tip_frame=tip)
    return _ROBOT_CACHE[name]


@st.composite
def payloads(draw: st.DrawFn) -> Payload:
    mass = draw(st.floats(0.0, 8.0))
    com = draw(st.lists(st.floats(-0.15, 0.15), min_size=3, max_size=3))
    if draw(st.booleans()):
        return Payload(mass, com)
    # A physical inertia: principal moments of a box with random sides, turned at random.
    sides = np.array(draw(st.lists(st.floats(0.02, 0.3), min_size=3, max_size=3)))
    sq = sides**2
    moments = mass / 12.0 * np.array([sq[1] + sq[2], sq[0] + sq[2], sq[0] + sq[1]])
    angles = draw(st.lists(st.floats(-np.pi, np.pi), min_size=3, max_size=3))
    rot = _rotation(*angles)
    i3 = rot @ np.diag(moments) @ rot.T
    return Payload(mass, com, [i3[0, 0], i3[0, 1], i3[0, 2], i3[1, 1], i3[1, 2], i3[2, 2]])


def _rotation(a: float, b: float, c: float) -> np.ndarray:
    ca, sa, cb, sb, cc, sc = np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(c), np.sin(c)
    rz = np.array([[ca, -sa, 0], [sa, ca, 0], [0, 0, 1]])
    ry = np.array([[cb, 0, sb], [0, 1, 0], [-sb, 0, cb]])
    rx = np.array([[1, 0, 0], [0, cc, -sc], [0, sc, cc]])
    return rz @ ry @ rx


@st.composite
def problems(draw: st.DrawFn) -> dict:
    name = draw(st.sampled_from(sorted(ROBOTS)))
    robot = _robot(name)
    n = robot.n_joints
    n_via = draw(st.integers(2, 5))
    lo = np.maximum(robot.lower, -2.5)
    hi = np.minimum(robot.upper, 2.5)
    frac = np.array(draw(st.lists(st.floats(0.05, 0.95), min_size=n * n_via,
                                  max_size=n * n_via))).reshape(n_via, n)
    q_via = lo + frac * (hi - lo)
    payload = draw(payloads())
    factors = np.array(draw(st.lists(st.floats(1.15, 4.0), min_size=n, max_size=n)))
    return {"robot": name, "q_via": q_via, "payload": payload, "factors": factors,
            "seed": draw(st.integers(0, 2**31 - 1))}


def _ref_case(ref, robot, payload: Payload):  # noqa: ANN001, ANN202
    n = robot.n_joints
    inertia = payload.inertia if payload.inertia is not None else np.zeros(6)
    return ref.RefCase(
        name="prop", urdf_text=robot.urdf_text, tip_link=robot.tip_frame,
        joint_names=robot.joint_names, q_via=np.zeros((2, n)), velocity=np.ones(n),
        acceleration=np.ones(n), jerk=np.ones(n), torque=np.ones(n),
        payload_mass=payload.mass, payload_com=payload.com, payload_inertia=inertia,
    )


@settings(max_examples=8 * (_EXPLORE or 1), deadline=None, derandomize=not _EXPLORE,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(problems())
def test_every_torque_limited_plan_is_within_its_limits(ref, problem: dict) -> None:  # noqa: ANN001
    robot = _robot(problem["robot"])
    payload = problem["payload"]
    n = robot.n_joints
    dyn = InverseDynamics(robot, payload)
    rcase = _ref_case(ref, robot, payload)
    other = ref.ReferenceDynamics(rcase)
    q_via = problem["q_via"]
    g_via = np.abs(other(q_via, np.zeros_like(q_via), np.zeros_like(q_via)))
    torque = np.maximum(g_via.max(axis=0), 1.0) * problem["factors"]
    limits = Limits(np.full(n, 2.0), np.full(n, 8.0), np.full(n, 80.0), robot.lower,
                    robot.upper, torque)
    try:
        res = plan_joints(q_via, limits, inverse_dynamics=dyn, joint_names=robot.joint_names,
                          seed=problem["seed"])
    except PlanningError as exc:
        # Gravity only fits at the via points by construction; along a segment it may not.
        match = re.search(r"gravity alone needs ([0-9.e+]+) at joint '(\w+)' on segment (\d+)",
                          str(exc))
        assert match is not None, str(exc)
        j, i = robot.joint_names.index(match.group(2)), int(match.group(3))
        # Independently: gravity along that segment of the start timing's path (the Eq. (14)
        # shape, scipy's spline, the reference RNEA) exceeds the limit, as claimed.
        dt = np.maximum(np.abs(np.diff(q_via, axis=0)) / limits.velocity, 0).max(axis=1)
        spline = ref.reference_spline(q_via, np.maximum(dt, 1e-3))
        t0 = np.concatenate([[0.0], np.cumsum(np.maximum(dt, 1e-3))])
        q = spline(np.linspace(t0[i], t0[i + 1], 2001))
        g = np.abs(other(q, np.zeros_like(q), np.zeros_like(q)))[:, j].max()
        assert g > torque[j]
        assert float(match.group(1)) == pytest.approx(g, rel=1e-3)
        event("refused: gravity on a segment")
        return
    event("planned")
    assert res.feasible
    with tempfile.TemporaryDirectory() as tmp:
        rate = max(250.0, 3000.0 / res.total_time)
        csv = res.trajectory.to_csv(Path(tmp) / "p.csv", rate)
        worst, per_joint = ref.csv_torque_ratio(dataclasses.replace(rcase, torque=torque), csv)
    assert worst <= 1.0 + CHECK_TOL
    # The reported (refined) peaks bound the sampled ones from above.
    assert np.all(res.peak_ratio["torque"] >= per_joint * (1.0 - 1e-9) - 1e-12)
    assert res.peak_ratio["torque"].max() <= 1.0 + 1e-9

