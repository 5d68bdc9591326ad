"""Torque-limited planning end to end: case format, refusals, every method, exports checked
by an independent RNEA (benchmarks/torque_reference.py) on the exported samples."""

from __future__ import annotations

import dataclasses
import importlib
import json
from pathlib import Path

import numpy as np
import pytest

from hstraj.errors import CaseError, LimitError, PlanningError
from hstraj.io.case import bundled_case_path, case_from_dict, load_case, tomllib
from hstraj.kinematics.dynamics import InverseDynamics
from hstraj.kinematics.payload import Payload
from hstraj.planner import plan, plan_joints
from hstraj.timing.limits import Limits

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks"
UR5_CASE = ROOT / "hstraj" / "data" / "ur5_torque.toml"
#: Independent-check tolerance on |tau| / limit of the exported samples (relative).
CHECK_TOL = 1e-6


@pytest.fixture(scope="module")
def ref():  # noqa: ANN201  (the benchmarks' independent reference module)
    with pytest.MonkeyPatch.context() as mp:
        mp.syspath_prepend(str(BENCH))
        return importlib.import_module("torque_reference")


@pytest.fixture(scope="module")
def ref_case(ref):  # noqa: ANN001, ANN201
    return ref.read_case(UR5_CASE)


@pytest.fixture(scope="module")
def default_plan():  # noqa: ANN201
    return plan(UR5_CASE)


def _raw() -> dict:
    return tomllib.loads(UR5_CASE.read_text())


def test_default_plan_is_within_torque_limits_by_an_independent_rnea(
    default_plan, ref, ref_case, tmp_path: Path  # noqa: ANN001
) -> None:
    res = default_plan
    assert res.feasible and res.method == "tsqp"
    csv = res.trajectory.to_csv(tmp_path / "plan.csv")
    worst, per_joint = ref.csv_torque_ratio(ref_case, csv)
    assert worst <= 1.0 + CHECK_TOL
    # Torque binds: the plan runs a motor at its limit (to the sampling of the export).
    assert worst > 0.999
    np.testing.assert_allclose(per_joint, res.peak_ratio["torque"], atol=2e-3)
    assert res.peak_ratio["torque"].max() <= 1.0 + 1e-9


def test_default_plan_is_within_half_a_percent_of_the_reference_optimum(default_plan) -> None:  # noqa: ANN001
    stored = json.loads((BENCH / "results" / "torque_reference.json").read_text())
    t_ref = stored["total_time"]
    assert stored["max_ratio"]["torque"] <= 1.0 + 1e-9
    assert abs(default_plan.total_time - t_ref) <= 0.005 * t_ref
    # A local method cannot beat a checked global reference by more than its sampling error.
    assert default_plan.total_time >= t_ref * (1.0 - 1e-4)


def test_the_kinematic_only_optimum_breaks_the_torque_limits(
    default_plan, ref, ref_case, tmp_path: Path  # noqa: ANN001
) -> None:
    case = dataclasses.replace(load_case(UR5_CASE), torque=None)
    kin = plan(case)
    assert kin.feasible and "torque" not in kin.peak_ratio
    worst, _ = ref.csv_torque_ratio(ref_case, kin.trajectory.to_csv(tmp_path / "kin.csv"))
    assert worst > 1.2  # tens of percent over
    assert kin.total_time < default_plan.total_time


@pytest.mark.parametrize(
    ("method", "mode"),
    [("nhs", "scaled"), ("ihs", "scaled"), ("hs", "penalty"), ("sqp", "scaled"),
     ("tsqp", "penalty")],
)
def test_every_method_keeps_the_torques_within_limits(
    method: str, mode: str, default_plan, ref, ref_case, tmp_path: Path  # noqa: ANN001
) -> None:
    res = plan(UR5_CASE, method=method, limit_mode=mode, seed=3, max_evals=400)
    assert res.feasible
    worst, _ = ref.csv_torque_ratio(ref_case, res.trajectory.to_csv(tmp_path / "m.csv"))
    assert worst <= 1.0 + CHECK_TOL
    assert res.total_time >= default_plan.total_time * (1.0 - 1e-4)


def test_result_json_and_summary_carry_the_torque_ratios(default_plan) -> None:  # noqa: ANN001
    doc = default_plan.to_dict()
    assert len(doc["peak_ratio"]["torque"]) == 6
    assert doc["limits"]["torque"] == [12.0, 56.0, 28.0, 12.0, 12.0, 12.0]
    json.dumps(doc, allow_nan=False)
    assert "peak/limit torque" in default_plan.summary()


def test_gravity_above_a_limit_at_a_via_point_is_refused() -> None:
    raw = _raw()
    raw["limits"]["torque"][1] = 20.0  # the shoulder holds ~45 N m at via point 3
    with pytest.raises(PlanningError, match=r"gravity alone needs .* 'shoulder_lift_joint' at "
                       r"via point \d+, above its torque limit 20"):
        plan(case_from_dict(raw, file=UR5_CASE))


def test_gravity_above_a_limit_along_a_segment_is_refused() -> None:
    raw = _raw()
    # Shoulder from -30 to +30 deg with the elbow straight: the arm passes horizontal
    # (most gravity torque) between via points that both need less.
    raw["via_points"] = [{"q": [0.0, -30.0, 0.0, 0.0, 0.0, 0.0]},
                         {"q": [0.0, 30.0, 0.0, 0.0, 0.0, 0.0]}]
    raw["limits"]["torque"] = [150.0, 95.0, 150.0, 28.0, 28.0, 28.0]
    case = case_from_dict(raw, file=UR5_CASE)
    from hstraj.kinematics.robot import load_robot

    robot = load_robot("example-robot-data:ur5", joint_names=case.robot.joint_names,
                       tip_frame="tool0")
    dyn = InverseDynamics(robot, case.payload)
    q = np.radians([[0.0, s, 0.0, 0.0, 0.0, 0.0] for s in (-30.0, 0.0, 30.0)])
    g = np.abs(dyn.gravity(q)[:, 1])
    assert g[0] < 95.0 and g[2] < 95.0 < g[1]  # the premise of the test
    with pytest.raises(PlanningError, match=r"'shoulder_lift_joint' on segment 0 \(via points "
                       r"0 to 1\), above its torque limit 95"):
        plan(case, robot=robot)


def test_torque_from_the_urdf_and_the_estimated_inertias_note() -> None:
    raw = tomllib.loads(bundled_case_path().read_text())
    raw["limits"]["torque"] = "urdf"
    res = plan(case_from_dict(raw, file=bundled_case_path()), max_evals=2000)
    np.testing.assert_allclose(res.limits.torque, [11000, 11000, 5000, 950, 950, 460])
    assert "estimates" in res.message
    assert "torque" in res.peak_ratio


def test_plan_joints_takes_an_inverse_dynamics_callable() -> None:
    from hstraj.kinematics.robot import load_robot

    case = load_case(UR5_CASE)
    robot = load_robot("example-robot-data:ur5", joint_names=case.robot.joint_names,
                       tip_frame="tool0")
    limits = Limits(case.velocity, case.acceleration, case.jerk, torque=case.torque)
    with pytest.raises(LimitError, match="inverse dynamics"):
        plan_joints(case.via_q, limits)
    dyn = InverseDynamics(robot, Payload(5.0, [0.0, 0.0, 0.1], [0.02, 0, 0, 0.02, 0, 0.01]))
    res = plan_joints(case.via_q, limits, inverse_dynamics=dyn, joint_names=robot.joint_names)
    assert res.feasible and res.peak_ratio["torque"].max() == pytest.approx(1.0, abs=1e-6)


@pytest.mark.parametrize(
    ("edit", "key", "words"),
    [
        (lambda r: r["limits"].__setitem__("torque", "datasheet"), "limits.torque", '"urdf"'),
        (lambda r: r["limits"].__setitem__("torque", [1.0, -2.0, 1, 1, 1, 1]), "limits.torque",
         "> 0"),
        (lambda r: r["payload"].__setitem__("colour", "red"), "payload", "payload.colour"),
        (lambda r: r["payload"].pop("mass"), "payload.mass", "missing"),
        (lambda r: r["payload"].__setitem__("com", [0.0, 0.1]), "payload.com", "3 finite"),
        (lambda r: r["payload"].__setitem__("inertia", [1.0, 0, 0, 1, 0, 9.0]), "payload.inertia",
         "not a physical inertia"),
        (lambda r: r.__setitem__("payload", 5.0), "payload", "table"),
    ],
)
def test_bad_torque_and_payload_entries(edit, key: str, words: str) -> None:  # noqa: ANN001
    raw = _raw()
    edit(raw)
    with pytest.raises(CaseError) as info:
        case_from_dict(raw, file=Path("case.toml"))
    assert info.value.key == key
    assert words in str(info.value) and "case.toml" in str(info.value)


def test_torque_limits_of_the_wrong_length_are_refused() -> None:
    raw = _raw()
    raw["robot"]["joint_names"] = raw["robot"]["joint_names"][:3]
    raw["limits"] = {k: v[:3] for k, v in raw["limits"].items()}
    raw["limits"]["torque"] = [1.0] * 4
    with pytest.raises(CaseError, match="has 4 entries"):
        case_from_dict(raw)


def test_profiles_have_a_torque_row_against_the_limits(default_plan, tmp_path: Path) -> None:  # noqa: ANN001
    from hstraj.viz.plotting import plot_profiles

    fig = plot_profiles(default_plan, path=tmp_path / "profiles")
    assert (tmp_path / "profiles.png").stat().st_size > 0
    axes = np.array(fig.axes).reshape(5, 6)
    assert axes[4, 0].get_ylabel().startswith("torque")
    limit = default_plan.limits.torque
    for j, ax in enumerate(axes[4]):
        lines = [ln.get_ydata()[0] for ln in ax.get_lines() if ln.get_gid() == "limit:torque"]
        assert sorted(lines) == [-limit[j], limit[j]]
        [curve] = [ln for ln in ax.get_lines() if ln.get_gid() == "profile"]
        assert np.abs(curve.get_ydata()).max() <= limit[j] * (1 + 1e-6)
    # The binding joints touch their limits in the plot too.
    top = [np.abs(next(ln for ln in ax.get_lines() if ln.get_gid() == "profile").get_ydata())
           .max() / limit[j] for j, ax in enumerate(axes[4])]
    assert max(top) > 0.999


def test_a_prismatic_lift_is_limited_in_newtons_by_the_closed_form(tmp_path: Path) -> None:
    from hstraj.kinematics.robot import load_robot

    urdf = tmp_path / "lift.urdf"
    urdf.write_text("""<?xml version="1.0"?>
<robot name="lift">
  <link name="base"/>
  <link name="carriage">
    <inertial><mass value="3.0"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/>
    </inertial>
  </link>
  <joint name="z" type="prismatic">
    <parent link="base"/><child link="carriage"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="1" effort="500" velocity="1"/>
  </joint>
</robot>
""")
    robot = load_robot(urdf)
    dyn = InverseDynamics(robot, Payload(2.0))
    mass, g = 5.0, 9.81
    limit = 80.0  # N: gravity needs 49 N, so the lift may accelerate up at 6.19 m/s^2
    limits = Limits([10.0], [50.0], [500.0], robot.lower, robot.upper, torque=[limit])
    res = plan_joints([[0.0], [0.8], [0.1]], limits, inverse_dynamics=dyn,
                      joint_names=robot.joint_names)
    samples = res.trajectory.sample(2000.0)
    force = mass * (samples.acceleration[:, 0] + g)  # Newton: F = m (a + g)
    assert np.abs(force).max() <= limit * (1 + 1e-6)
    assert np.abs(force).max() >= limit * 0.999  # the force limit binds
    assert res.peak_ratio["torque"][0] == pytest.approx(1.0, abs=1e-9)


def test_exports_carry_the_efforts(default_plan, ref, ref_case, tmp_path: Path) -> None:  # noqa: ANN001
    from hstraj.io.export import read_csv
    from hstraj.io.outputs import prepare_out, write_outputs

    out = tmp_path / "out"
    prepare_out(out)
    prepare_out(tmp_path / "kin")
    write_outputs(default_plan, out, rate=100.0, html=False, plots=False)
    data = read_csv(out / "trajectory.csv")
    s = data.samples
    # The J_effort columns are the torques of the samples, by the independent RNEA too.
    other = ref.ReferenceDynamics(ref_case)(s.position, s.velocity, s.acceleration)
    np.testing.assert_allclose(data.effort, other, rtol=0, atol=1e-9 * np.abs(other).max())
    doc = json.loads((out / "trajectory.json").read_text())
    efforts = np.array([p["effort"] for p in doc["points"]])
    np.testing.assert_array_equal(efforts, data.effort)  # the JointTrajectory's effort field
    header = (out / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert header[1:6] == [f"shoulder_pan_joint_{x}" for x in ("pos", "vel", "acc", "jerk",
                                                                "effort")]
    # A plan without torque limits writes no effort.
    kin = plan(dataclasses.replace(load_case(UR5_CASE), torque=None))
    write_outputs(kin, tmp_path / "kin", rate=100.0, html=False, plots=False)
    assert read_csv(tmp_path / "kin" / "trajectory.csv").effort is None
    kin_doc = json.loads((tmp_path / "kin" / "trajectory.json").read_text())
    assert kin_doc["points"][0]["effort"] == []


def test_bench_torque_runs_end_to_end(tmp_path: Path) -> None:
    with pytest.MonkeyPatch.context() as mp:
        mp.syspath_prepend(str(BENCH))
        bench = importlib.import_module("bench_torque")
        mp.setattr(bench, "RUNS", (("tsqp", "scaled", 20_000), ("nhs", "scaled", 60)))
        assert bench.main(["--repeats", "1", "--out", str(tmp_path), "--quiet"]) == 0
    data = json.loads((tmp_path / "torque.json").read_text())
    assert data["runs"][0]["torque_ratio"] <= 1.0 + CHECK_TOL
    assert data["kinematic_only"]["torque_ratio"] > 1.2
    assert data["toppra"]["Interpolation"]["ok"]
    assert "| planner |" in (tmp_path / "torque.md").read_text()
