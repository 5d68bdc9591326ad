"""Torque-limited planning beside its peers, on the UR5 torque case (issue 11).

On ``hstraj/data/ur5_torque.toml`` (UR5, 5 kg payload, derated torque limits), one run:

- hstraj, kinematic limits only (the torque limits dropped): T, wall time, and the worst
  |tau| / limit of its exported samples by the independent RNEA of `torque_reference`;
- hstraj with the torque limits, every method (tsqp default; nhs/ihs/hs scaled; sqp;
  penalty mode), each with T, wall time, evaluations and the independent torque check;
- TOPP-RA (``toppra``) with ``JointVelocityConstraint``, ``JointAccelerationConstraint`` and
  ``JointTorqueConstraint`` (the same inverse dynamics, one sample per call as toppra makes
  them) on the geometric path of hstraj's torque-limited plan: T, wall time, its peak jerk
  (finite differences of its acceleration) and the independent torque check;
- the stored independent reference optimum (``results/torque_reference.json``).

The headline is two ratios measured in the same session: the wall time of the default
torque-limited plan over the kinematic-only plan (target <= 10), and its T over the
reference optimum's (target within 0.5 %).

Run ``python benchmarks/bench_torque.py`` (about a minute); writes ``torque.json`` and
``torque.md`` into ``benchmarks/results/`` (or ``--out``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import torque_reference as ref
from _common import RESULTS_DIR, fmt, fmt_sig, machine_info, markdown_table, write_results

import hstraj.planner
from hstraj.io.case import load_case
from hstraj.kinematics.dynamics import InverseDynamics
from hstraj.kinematics.robot import load_robot

CASE = ref.CASE
#: (method, limit mode, evaluation budget) of the torque-limited runs beside the default.
RUNS = (
    ("tsqp", "scaled", 20_000),
    ("tsqp", "penalty", 20_000),
    ("sqp", "scaled", 20_000),
    ("nhs", "scaled", 2_000),
    ("ihs", "scaled", 2_000),
    ("hs", "scaled", 2_000),
    ("nhs", "penalty", 2_000),
)
TOPPRA_GRIDPOINTS = 400
TOPPRA_PATH_SAMPLES = 2000


def _timed_plan(case: Any, robot: Any, repeats: int, **kwargs: Any) -> tuple[Any, float]:
    """The plan and the median wall time of ``repeats`` calls of `hstraj.plan` [s]."""
    walls = []
    res = None
    for _ in range(repeats):
        start = time.perf_counter()
        res = hstraj.planner.plan(case, robot=robot, **kwargs)
        walls.append(time.perf_counter() - start)
    return res, statistics.median(walls)


def _check(res: Any, rcase: ref.RefCase, folder: Path) -> float:
    """Worst |tau| / limit of the plan's exported 250 Hz CSV, by the independent RNEA."""
    path = res.trajectory.to_csv(folder / f"{res.method}_{res.limit_mode}.csv")
    return ref.csv_torque_ratio(rcase, path)[0]


def toppra_run(
    res: Any, dyn: InverseDynamics, rcase: ref.RefCase, scheme: str
) -> dict[str, Any]:
    """TOPP-RA with velocity, acceleration and torque limits on the plan's geometric path.

    ``scheme``: toppra's discretisation, "Collocation" (its default) or "Interpolation"
    (more accurate between grid points, its docs say).
    """
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    lim = res.limits
    traj = res.trajectory
    ts = np.linspace(0.0, traj.duration, TOPPRA_PATH_SAMPLES + 1)
    pts = traj(ts)
    # Chord-length parameter: the plan's own time has zero speed at the rest-to-rest ends.
    s = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))))
    path = ta.SplineInterpolator(s, pts)
    torque_lim = np.column_stack([-lim.torque, lim.torque])
    kind = getattr(constraint.DiscretizationType, scheme)
    cons = [
        constraint.JointVelocityConstraint(np.column_stack([-lim.velocity, lim.velocity])),
        constraint.JointAccelerationConstraint(
            np.column_stack([-lim.acceleration, lim.acceleration])
        ),
        constraint.JointTorqueConstraint(dyn, torque_lim, np.zeros(lim.torque.size),
                                         discretization_scheme=kind),
    ]
    for c in cons[:2]:
        c.set_discretization_type(kind)
    start = time.perf_counter()
    inst = algo.TOPPRA(cons, path, gridpoints=np.linspace(0.0, s[-1], TOPPRA_GRIDPOINTS + 1),
                       parametrizer="ParametrizeConstAccel")
    out_traj = inst.compute_trajectory(0.0, 0.0)
    wall = time.perf_counter() - start
    if out_traj is None:
        return {"ok": False, "return_code": str(inst.problem_data.return_code), "wall_time": wall}
    tt = np.linspace(0.0, out_traj.duration, 20_001)
    q, qd, qdd = out_traj(tt), out_traj(tt, 1), out_traj(tt, 2)
    jerk = np.diff(qdd, axis=0) / np.diff(tt)[:, None]
    tau = ref.ReferenceDynamics(rcase)(q, qd, qdd)
    return {
        "ok": True,
        "total_time": float(out_traj.duration),
        "wall_time": wall,
        "gridpoints": TOPPRA_GRIDPOINTS,
        "torque_ratio": float((np.abs(tau) / lim.torque).max()),
        "velocity_ratio": float((np.abs(qd) / lim.velocity).max()),
        "acceleration_ratio": float((np.abs(qdd) / lim.acceleration).max()),
        "jerk_ratio": float((np.abs(jerk) / lim.jerk).max()),
        "jerk_sample_step": float(tt[1] - tt[0]),
    }


def run(repeats: int) -> dict[str, Any]:
    case = load_case(CASE)
    robot = load_robot(case.robot.urdf, joint_names=case.robot.joint_names,
                       base_frame=case.robot.base_frame, tip_frame=case.robot.tip_frame)
    rcase = ref.read_case(CASE)
    stored = json.loads((RESULTS_DIR / "torque_reference.json").read_text())
    out: dict[str, Any] = {"case": case.name, "repeats": repeats, "runs": []}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        kin, kin_wall = _timed_plan(dataclasses.replace(case, torque=None), robot, repeats)
        out["kinematic_only"] = {
            "total_time": kin.total_time, "wall_time": kin_wall, "evaluations": kin.evaluations,
            "torque_ratio": _check(kin, rcase, folder),
        }
        for method, mode, budget in RUNS:
            res, wall = _timed_plan(case, robot, repeats if method in ("tsqp", "sqp") else 1,
                                    method=method, limit_mode=mode, seed=1, max_evals=budget)
            out["runs"].append({
                "method": method, "limit_mode": mode, "max_evals": budget,
                "total_time": res.total_time, "wall_time": wall,
                "evaluations": res.evaluations, "feasible": res.feasible,
                "torque_ratio": _check(res, rcase, folder),
                "jerk_ratio": float(res.peak_ratio["jerk"].max()),
            })
            if (method, mode) == ("tsqp", "scaled"):
                default = res
        dyn = InverseDynamics(robot, case.payload)
        out["toppra"] = {s: toppra_run(default, dyn, rcase, s)
                         for s in ("Collocation", "Interpolation")}
    out["reference"] = {"total_time": stored["total_time"], "max_ratio": stored["max_ratio"]}
    base = out["runs"][0]
    out["headline"] = {
        "wall_ratio_torque_over_kinematic": base["wall_time"] / out["kinematic_only"]["wall_time"],
        "time_over_reference": base["total_time"] / stored["total_time"],
    }
    return out


def markdown(data: dict[str, Any]) -> str:
    kin, ref_t = data["kinematic_only"], data["reference"]["total_time"]
    rows = [["hstraj, kinematic limits only (tsqp)", fmt(kin["total_time"], 4),
             fmt_sig(kin["torque_ratio"], 4), "-", fmt(kin["wall_time"] * 1e3, 1), "1"]]
    for r in data["runs"]:
        rows.append([
            f"hstraj, torque limits: {r['method']} ({r['limit_mode']}, {r['max_evals']} evals)",
            fmt(r["total_time"], 4), fmt_sig(r["torque_ratio"], 7), fmt(r["jerk_ratio"], 3),
            fmt(r["wall_time"] * 1e3, 1), fmt(r["wall_time"] / kin["wall_time"], 1),
        ])
    for scheme, tp in data["toppra"].items():
        if tp["ok"]:
            rows.append([f"TOPP-RA {scheme.lower()} (v, a, torque; no jerk limit), hstraj's path",
                         fmt(tp["total_time"], 4), fmt_sig(tp["torque_ratio"], 7),
                         fmt(tp["jerk_ratio"], 1), fmt(tp["wall_time"] * 1e3, 1),
                         fmt(tp["wall_time"] / kin["wall_time"], 1)])
    rows.append(["independent reference optimum (many-start SLSQP, torque_reference.py)",
                 fmt(ref_t, 4), fmt_sig(data["reference"]["max_ratio"]["torque"], 7), "-", "-",
                 "-"])
    head = data["headline"]
    return "\n".join([
        f"# Torque-limited planning: {data['case']}",
        "",
        f"Default torque-limited plan: {head['wall_ratio_torque_over_kinematic']:.1f}x the wall "
        f"time of the kinematic-only plan (median of {data['repeats']}); T / reference optimum "
        f"= {head['time_over_reference']:.6f}.",
        "",
        "Torque ratio: worst |tau| / limit over the exported 250 Hz samples (TOPP-RA: 20001 "
        "samples), by an independent pinocchio.rnea on a model with the payload merged from "
        "the URDF. Jerk ratio: peak |jerk| / the case's jerk limit (TOPP-RA: finite "
        "differences of its piecewise-constant acceleration).",
        "",
        markdown_table(["planner", "T [s]", "torque ratio", "jerk ratio", "wall [ms]",
                        "wall / kinematic"], rows),
        "",
    ])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="timed repeats of tsqp/sqp runs")
    parser.add_argument("--out", type=Path, default=RESULTS_DIR)
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv)
    data = run(args.repeats)
    data["machine"] = machine_info(1)
    write_results(data, markdown(data), args.out, "torque", args.quiet)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
