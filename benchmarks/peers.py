"""Side-by-side comparison of hstraj's optimizers with peer implementations.

On the QH165 case (quintic and cubic splines), every optimizer minimises the same total time
under the same limits, evaluating candidates through the same `TimingProblem` (hstraj's exact
`PeakEvaluator`), wrapped in the same `_common.RecordingProblem`, which stamps (evaluations,
wall time, CPU time) at every improvement of the best feasible total time; one candidate is
one evaluation for everybody. The peers:

- hstraj: every method of `hstraj.planner.METHODS` through `plan_joints`, in the default
  limit mode (the default method is marked);
- scipy SLSQP, called directly on min sum(dt) s.t. ``TimingProblem.constraints(dt) >= 0``
  and the bounds, from the paper's start {2.0, ...}, finite-difference Jacobians and scipy's
  default options (the plain baseline the paper used);
- pygmo's ``ihs`` (C++ improved harmony search) on the penalised objective (``"penalty"``
  mode), population 10 (the paper's H), ``gen = budget - 10``; HMCR, PAR range and bandwidth
  range are hstraj's `HarmonyOptions` defaults, the bandwidths divided by the mean variable
  range because pygmo's are relative to it;
- pyHarmonySearch (classic HS, pure Python) on the same penalised objective, serial, hms 10,
  hmcr 0.95, par 0.35, mpap 0.1, ``max_imp = budget - hms``, seeded.

For each: success (the final point passes the exact check of `_common.exact_check` and
T <= 1.001 x the best known optimum of the case's ``[reference]``), evaluations, wall and CPU
time to that target, and the final T after the budget. For context, TOPP-RA retimes the
geometric path of the default method's best plan under the velocity and acceleration limits
(it has no jerk limit), and Ruckig goes rest to rest between consecutive via points under the
velocity, acceleration and jerk limits (its free version cannot pass through waypoints).

Usage::

    python benchmarks/peers.py                      # full run, writes benchmarks/results/
    python benchmarks/peers.py --seeds 1 --max-evals 300 --degrees cubic --out /tmp/peers

Writes ``peers.json`` and ``peers.md`` into ``--out``.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import os
import random
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import _common as C
import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize

import hstraj
import hstraj.planner as planner
from hstraj.optimize.harmony import HarmonyOptions
from hstraj.spline.piecewise import interpolate
from hstraj.timing.limits import Limits

FloatArray = NDArray[np.float64]

#: Success: final T within this factor of the best known optimum.
TARGET_FACTOR = 1.001
#: Targets set for the default method (ratios of median time to target, same run).
GOALS = {"vs_slsqp": 20.0, "vs_pygmo": 50.0, "final_gap": 1e-4}
PYHS_MPAP = 0.1
EXTERNAL = ("scipy-slsqp", "pygmo-ihs", "pyharmonysearch")
#: TOPP-RA set-up: path samples (chordal cubic spline through them), grid points, output check.
TOPPRA_PATH_SAMPLES = 2000
TOPPRA_GRIDPOINTS = 1000
CHECK_SAMPLES = 200_001


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--case", type=Path, default=None, help="case file (default: bundled QH165)")
    p.add_argument("--seeds", type=C.positive_int, default=10, help="seeds 1..N per peer")
    p.add_argument("--max-evals", type=C.positive_int, default=20_000, help="evaluation budget")
    p.add_argument("--degrees", nargs="+", choices=sorted(C.SPLINES), default=["quintic", "cubic"])
    p.add_argument(
        "--peers", nargs="+", default=None,
        help="subset to run: hstraj method names and/or " + ", ".join(EXTERNAL),
    )
    p.add_argument("--no-context", action="store_true", help="skip TOPP-RA and Ruckig")
    p.add_argument("--jobs", type=C.positive_int, default=2, help="worker processes")
    p.add_argument("--out", type=Path, default=C.RESULTS_DIR, help="output folder")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument(
        "--from-json", type=Path, default=None,
        help="re-analyse the runs of an earlier peers.json instead of running (writes --out)",
    )
    return p.parse_args(argv)


# ------------------------------------------------------------------------------------------
# The peers, each on a RecordingProblem
# ------------------------------------------------------------------------------------------


class _Budget(Exception):
    """The evaluation budget is used up (ends a scipy run from inside a function)."""


def _run_hstraj(task: dict[str, Any]) -> tuple[FloatArray, dict[str, Any], dict[str, Any]]:
    method = task["peer"]
    prob = C.RecordingProblem(
        task["q_via"], task["limits"], C.SPLINES[task["spline"]],
        limit_mode=planner.DEFAULT_LIMIT_MODE, target=task["target"],
    )
    res = hstraj.solve(prob, method, seed=task["seed"], max_evals=task["budget"])
    hist = C.history_to_target(res.history, task["target"])
    extra = {
        "limit_mode": res.limit_mode,
        "planner_feasible": res.feasible,
        "message": res.message,
        "planner_evaluations": res.evaluations,
        "history_evals_to_target": None if hist is None else hist[0],
        "history_wall_to_target": None if hist is None else hist[1],
        "timing_source": "recording problem",
    }
    return np.asarray(res.intervals, dtype=float), prob.summary(), extra


def _run_slsqp(task: dict[str, Any]) -> tuple[FloatArray, dict[str, Any], dict[str, Any]]:
    prob = C.RecordingProblem(
        task["q_via"], task["limits"], C.SPLINES[task["spline"]], limit_mode="penalty",
        target=task["target"],
    )
    budget = task["budget"]

    def cons(dt: FloatArray) -> FloatArray:
        if prob.recorded >= budget:
            raise _Budget
        return prob.constraints(dt)

    x0 = np.clip(np.full(prob.n_vars, planner.PAPER_SQP_START), prob.lower, prob.upper)
    try:
        res = minimize(
            lambda dt: float(np.sum(dt)),
            x0,
            method="SLSQP",
            bounds=list(zip(prob.lower, prob.upper, strict=True)),
            constraints=[{"type": "ineq", "fun": cons}],
        )
        x, message, nit = np.asarray(res.x, dtype=float), str(res.message), int(res.nit)
    except _Budget:
        x = prob.best_x if prob.best_x is not None else x0
        message, nit = "evaluation budget used up (best feasible point kept)", -1
    return x, prob.summary(), {"limit_mode": "constraints", "message": message, "nit": nit}


class _PygmoProblem:
    """pygmo user-defined problem: the penalised total time over the interval box."""

    def __init__(self, problem: C.RecordingProblem) -> None:
        self.problem = problem

    def __deepcopy__(self, memo: dict[int, Any]) -> _PygmoProblem:
        # pygmo deep-copies its problem; share one recorder across the copies.
        return self

    def fitness(self, x: FloatArray) -> list[float]:
        return [self.problem.objective(np.asarray(x, dtype=float))]

    def get_bounds(self) -> tuple[list[float], list[float]]:
        return self.problem.lower.tolist(), self.problem.upper.tolist()

    def get_name(self) -> str:
        return "hstraj timing problem (penalty)"


def _run_pygmo(task: dict[str, Any]) -> tuple[FloatArray, dict[str, Any], dict[str, Any]]:
    import pygmo as pg

    prob = C.RecordingProblem(
        task["q_via"], task["limits"], C.SPLINES[task["spline"]], limit_mode="penalty",
        target=task["target"],
    )
    opts = HarmonyOptions()
    span = float(np.mean(prob.upper - prob.lower))
    params = {
        "gen": task["budget"] - opts.hms,
        "phmcr": opts.hmcr,
        "ppar_min": opts.par_min,
        "ppar_max": opts.par_max,
        "bw_min": opts.bw_min / span,
        "bw_max": opts.bw_max / span,
    }
    pop = pg.population(pg.problem(_PygmoProblem(prob)), size=opts.hms, seed=task["seed"])
    pop = pg.algorithm(pg.ihs(**params, seed=task["seed"])).evolve(pop)
    return (
        np.asarray(pop.champion_x, dtype=float),
        prob.summary(),
        {"limit_mode": "penalty", "pygmo_params": params, "pop_size": opts.hms},
    )


def _pyhs_objective(
    problem: C.RecordingProblem, seed: int, max_imp: int, opts: HarmonyOptions
) -> Any:
    from pyharmonysearch import ObjectiveFunctionInterface

    lo, hi = problem.lower.tolist(), problem.upper.tolist()

    class Objective(ObjectiveFunctionInterface):  # type: ignore[misc]
        """pyHarmonySearch's interface: continuous variables, minimised, seeded."""

        def get_fitness(self, vector: list[float]) -> float:
            return problem.objective(np.asarray(vector, dtype=float))

        def get_value(self, i: int, j: int | None = None) -> float:
            return random.uniform(lo[i], hi[i])  # the library seeds `random` itself

        def get_lower_bound(self, i: int) -> float:
            return lo[i]

        def get_upper_bound(self, i: int) -> float:
            return hi[i]

        def is_variable(self, i: int) -> bool:
            return True

        def is_discrete(self, i: int) -> bool:
            return False

        def get_num_parameters(self) -> int:
            return problem.n_vars

        def use_random_seed(self) -> bool:
            return True

        def get_random_seed(self) -> int:
            return seed

        def get_max_imp(self) -> int:
            return max_imp

        def get_hmcr(self) -> float:
            return opts.hmcr

        def get_par(self) -> float:
            return opts.par

        def get_hms(self) -> int:
            return opts.hms

        def get_mpai(self) -> int:
            return 1  # discrete variables only; there are none

        def get_mpap(self) -> float:
            return PYHS_MPAP

        def maximize(self) -> bool:
            return False

    return Objective()


def _run_pyhs(task: dict[str, Any]) -> tuple[FloatArray, dict[str, Any], dict[str, Any]]:
    from pyharmonysearch.harmony_search import harmony_search_serial

    prob = C.RecordingProblem(
        task["q_via"], task["limits"], C.SPLINES[task["spline"]], limit_mode="penalty",
        target=task["target"],
    )
    opts = HarmonyOptions()
    max_imp = task["budget"] - opts.hms  # the initial memory costs hms evaluations
    res = harmony_search_serial(_pyhs_objective(prob, task["seed"], max_imp, opts), 1)
    params = {"hms": opts.hms, "hmcr": opts.hmcr, "par": opts.par, "mpap": PYHS_MPAP,
              "max_imp": max_imp}
    return np.asarray(res.best_harmony, dtype=float), prob.summary(), {
        "limit_mode": "penalty", "pyhs_params": params,
    }


RUNNERS = {"scipy-slsqp": _run_slsqp, "pygmo-ihs": _run_pygmo, "pyharmonysearch": _run_pyhs}


def _run(task: dict[str, Any]) -> dict[str, Any]:
    """One peer run (a worker task); returns its JSON-ready record."""
    runner = RUNNERS.get(task["peer"], _run_hstraj)
    cpu0 = time.process_time()
    wall0 = time.perf_counter()
    dt, rec, extra = runner(task)
    wall = time.perf_counter() - wall0
    cpu = time.process_time() - cpu0
    check = C.exact_check(task["q_via"], dt, C.SPLINES[task["spline"]], task["limits"])
    final = check["total_time"]
    success = bool(check["feasible"] and final is not None and final <= task["target"])
    record = {
        "spline": task["spline"],
        "peer": task["peer"],
        "seed": task["seed"],
        "budget": task["budget"],
        "final_time": final,
        "final_gap": None if final is None else final / task["optimum"] - 1.0,
        "feasible": check["feasible"],
        "max_ratio": check["max_ratio"],
        "check_error": check["error"],
        "intervals": check["intervals"],
        "success": success,
        "wall_time": wall,
        "cpu_time": cpu,
        **{k: v for k, v in rec.items() if k != "trace"},
        **extra,
        "trace": rec.get("trace"),
    }
    if not task["quiet"]:
        hit = rec.get("wall_to_target")
        print(
            f"[{task['index'] + 1}/{task['count']}] {task['spline']:<7} {task['peer']:<15} "
            f"seed {task['seed']:>2}: T = {C.fmt(final, 5)} s, "
            f"{'ok' if success else 'FAIL'}, target at {C.fmt(hit, 3)} s, {wall:.1f} s",
            file=sys.stderr,
            flush=True,
        )
    return record


# ------------------------------------------------------------------------------------------
# Context: TOPP-RA and Ruckig
# ------------------------------------------------------------------------------------------


def _sampled_ratios(
    times: FloatArray, vel: FloatArray, acc: FloatArray, limits: Limits
) -> dict[str, float]:
    """Peak |v|, |a| and finite-difference |jerk| over limits, from dense samples."""
    jerk = np.diff(acc, axis=0) / np.diff(times)[:, None]
    return {
        "velocity": float((np.abs(vel).max(axis=0) / limits.velocity).max()),
        "acceleration": float((np.abs(acc).max(axis=0) / limits.acceleration).max()),
        "jerk": float((np.abs(jerk).max(axis=0) / limits.jerk).max()),
        "sample_step": float(times[1] - times[0]),
    }


def toppra_context(
    q_via: FloatArray, dt: FloatArray, degree: int, limits: Limits
) -> dict[str, Any]:
    """TOPP-RA on the geometric path of the spline with intervals dt (velocity and
    acceleration limits only).

    The spline's own time parameter has zero speed at the rest-to-rest ends, which TOPP-RA's
    discretisation cannot handle on fine grids, so the path is re-parameterised by chord
    length: a cubic spline (toppra.SplineInterpolator) through dense samples of the spline.
    """
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    spline = interpolate(q_via, dt, degree)
    ts = np.linspace(0.0, spline.duration, TOPPRA_PATH_SAMPLES + 1)
    pts = spline(ts)
    s = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))))
    path = ta.SplineInterpolator(s, pts)
    mid_t = 0.5 * (ts[1:] + ts[:-1])
    deviation = float(np.abs(path(0.5 * (s[1:] + s[:-1])) - spline(mid_t)).max())
    cons = [
        constraint.JointVelocityConstraint(np.column_stack([-limits.velocity, limits.velocity])),
        constraint.JointAccelerationConstraint(
            np.column_stack([-limits.acceleration, limits.acceleration])
        ),
    ]
    out: dict[str, Any] = {
        "path_intervals": [float(x) for x in dt],
        "path_time": float(np.sum(dt)),
        "path_samples": TOPPRA_PATH_SAMPLES,
        "gridpoints": TOPPRA_GRIDPOINTS,
        "path_deviation": deviation,
    }
    for parametrizer in ("ParametrizeConstAccel", "ParametrizeSpline"):
        start = time.perf_counter()
        inst = algo.TOPPRA(
            cons, path, gridpoints=np.linspace(0.0, s[-1], TOPPRA_GRIDPOINTS + 1),
            parametrizer=parametrizer,
        )
        traj = inst.compute_trajectory(0.0, 0.0)
        elapsed = time.perf_counter() - start
        if traj is None:
            out[parametrizer] = {"ok": False, "return_code": str(inst.problem_data.return_code)}
            continue
        tt = np.linspace(0.0, traj.duration, CHECK_SAMPLES)
        out[parametrizer] = {
            "ok": True,
            "total_time": float(traj.duration),
            "wall_time": elapsed,
            "ratios": _sampled_ratios(tt, traj(tt, 1), traj(tt, 2), limits),
        }
    return out


def ruckig_context(q_via: FloatArray, limits: Limits) -> dict[str, Any]:
    """Ruckig, rest to rest between consecutive via points (velocity, acceleration, jerk)."""
    import ruckig

    n = q_via.shape[1]
    otg = ruckig.Ruckig(n)
    durations, ratios = [], []
    start = time.perf_counter()
    for a, b in zip(q_via[:-1], q_via[1:], strict=True):
        inp = ruckig.InputParameter(n)
        inp.current_position, inp.target_position = a.tolist(), b.tolist()
        inp.current_velocity = inp.target_velocity = [0.0] * n
        inp.current_acceleration = inp.target_acceleration = [0.0] * n
        inp.max_velocity = limits.velocity.tolist()
        inp.max_acceleration = limits.acceleration.tolist()
        inp.max_jerk = limits.jerk.tolist()
        traj = ruckig.Trajectory(n)
        result = otg.calculate(inp, traj)
        if result not in (ruckig.Result.Working, ruckig.Result.Finished):
            return {"ok": False, "result": str(result)}
        durations.append(float(traj.duration))
        tt = np.linspace(0.0, traj.duration, 20_001)
        states = [traj.at_time(float(t)) for t in tt]
        vel = np.array([s[1] for s in states])
        acc = np.array([s[2] for s in states])
        ratios.append(_sampled_ratios(tt, vel, acc, limits))
    return {
        "ok": True,
        "total_time": float(np.sum(durations)),
        "segment_times": durations,
        "wall_time": time.perf_counter() - start,
        "ratios": {k: max(r[k] for r in ratios) for k in ("velocity", "acceleration", "jerk")},
    }


# ------------------------------------------------------------------------------------------
# Summaries and markdown
# ------------------------------------------------------------------------------------------


def _summarise(runs: list[dict[str, Any]]) -> dict[str, Any]:
    ok = [r for r in runs if r["success"]]
    finals = [r["final_time"] for r in runs if r["feasible"]]
    return {
        "runs": len(runs),
        "success": len(ok),
        "hit": sum(r["evals_to_target"] is not None for r in runs),
        "feasible": sum(r["feasible"] for r in runs),
        "median_evals_to_target": C.median(r["evals_to_target"] for r in ok),
        "median_wall_to_target": C.median(r["wall_to_target"] for r in ok),
        "median_cpu_to_target": C.median(r["cpu_to_target"] for r in ok),
        "median_final_time": C.median(finals),
        "best_final_time": min(finals) if finals else None,
        "worst_final_time": max(finals) if finals else None,
        "median_evaluations": C.median(r["evaluations"] for r in runs),
        "median_wall_time": C.median(r["wall_time"] for r in runs),
        "median_cpu_time": C.median(r["cpu_time"] for r in runs),
        "median_final_time_any": C.median(r["final_time"] for r in runs),
        "median_max_ratio": C.median(r["max_ratio"] for r in runs),
    }


def _time_to_target(s: dict[str, Any], target: float) -> tuple[dict[str, float | None], str]:
    """A peer's median (wall, CPU, evaluations) to the target, and how it was measured.

    From the successful seeds when there are any. A peer whose final points miss the exact
    check only by rounding (median final T within the target, no success) is credited with
    its whole run instead: it returns its answer only at the end. A peer that never reached
    the target is credited with its whole run too, a lower bound on its time to target.
    """
    if s["success"]:
        return {
            "wall": s["median_wall_to_target"],
            "cpu": s["median_cpu_to_target"],
            "evals": s["median_evals_to_target"],
        }, "time to target"
    final = s["median_final_time_any"]
    if final is not None and final <= target:
        return {
            "wall": s["median_wall_time"],
            "cpu": s["median_cpu_time"],
            "evals": s["median_evaluations"],
        }, "whole run (final point fails the exact check)"
    if s["runs"]:
        # Never there within the budget: the whole run is a lower bound on its time.
        return {
            "wall": s["median_wall_time"],
            "cpu": s["median_cpu_time"],
            "evals": s["median_evaluations"],
        }, "lower bound (never reached the target within the budget)"
    return {"wall": None, "cpu": None, "evals": None}, "no runs"


def _label(peer: str, default: str) -> str:
    names = {"scipy-slsqp": "scipy SLSQP", "pygmo-ihs": "pygmo ihs",
             "pyharmonysearch": "pyHarmonySearch"}
    if peer in names:
        return names[peer]
    return f"hstraj {peer}" + (" (default)" if peer == default else "")


def _goals(data: dict[str, Any]) -> dict[str, Any]:
    """The default method against its targets, per spline."""
    default = data["config"]["default_method"]
    out: dict[str, Any] = {}
    for spline, summ in data["summary"].items():
        d = summ.get(default)
        if d is None:
            continue
        opt = data["config"]["optimum"][spline]
        g: dict[str, Any] = {
            "all_seeds_reach_target": d["success"] == d["runs"],
            "worst_final_gap": None if d["worst_final_time"] is None
            else d["worst_final_time"] / opt - 1.0,
        }
        g["final_within_gap"] = bool(
            g["worst_final_gap"] is not None and d["feasible"] == d["runs"]
            and g["worst_final_gap"] <= GOALS["final_gap"]
        )
        target = data["config"]["target"][spline]
        mine, my_how = _time_to_target(d, target)
        g["default_measure"] = my_how
        for key, peer in (("vs_slsqp", "scipy-slsqp"), ("vs_pygmo", "pygmo-ihs")):
            p = summ.get(peer)
            if p is None:
                continue
            theirs, how = _time_to_target(p, target)
            g[key] = {
                "wall": C.ratio(theirs["wall"], mine["wall"]),
                "cpu": C.ratio(theirs["cpu"], mine["cpu"]),
                "evals": C.ratio(theirs["evals"], mine["evals"]),
                "goal": GOALS[key],
                "peer_success": p["success"],
                "peer_measure": how,
            }
            # Only a real time to target of the default method can meet a goal. Wall time is
            # the goal's measure; CPU time is the steadier one on a loaded machine (a run of a
            # few ms is rarely preempted, one of 100 ms is), so both verdicts are kept.
            for clock in ("wall", "cpu"):
                g[key][f"met_{clock}"] = bool(
                    my_how == "time to target"
                    and g[key][clock] is not None
                    and g[key][clock] >= GOALS[key]
                )
            g[key]["met"] = g[key]["met_wall"] and g[key]["met_cpu"]
        out[spline] = g
    return out


def _met(r: dict[str, Any]) -> str:
    if r["met_wall"] and r["met_cpu"]:
        return "yes"
    if r["met_wall"] or r["met_cpu"]:
        return "**by " + ("wall" if r["met_wall"] else "CPU") + " time only**"
    return "**no**"


def build_markdown(data: dict[str, Any]) -> str:
    cfg = data["config"]
    default = cfg["default_method"]
    lines = [
        "# hstraj against peer optimizers",
        "",
        f"Case `{cfg['case']}`; budget {cfg['max_evals']} evaluations; seeds 1..{cfg['seeds']}; "
        f"every peer evaluates through the same `TimingProblem` (exact peaks) and the same "
        f"recorder; success = the final point passes the exact check and T <= "
        f"{TARGET_FACTOR} x the best known optimum. hstraj methods run in the default limit "
        f"mode (\"{cfg['default_limit_mode']}\"); pygmo and pyHarmonySearch on the penalised "
        "objective; SLSQP on the constraints. Times to target are medians over the successful "
        f"seeds. Machine: {data['machine']['cpu_model']}, {data['machine']['cpu_count']} CPUs "
        f"(shared), {cfg['jobs']} worker processes; ratios are the headline.",
        "",
    ]
    for spline, summ in data["summary"].items():
        opt = cfg["optimum"][spline]
        lines += [
            f"## {spline}: target T <= {cfg['target'][spline]:.5f} s (best known {opt} s)",
            "",
        ]
        rows = []
        for peer, s in summ.items():
            rows.append([
                _label(peer, default),
                f"{s['success']}/{s['runs']}",
                f"{s['hit']}/{s['runs']}",
                C.fmt(s["median_evals_to_target"], 0),
                C.fmt(s["median_wall_to_target"], 3),
                C.fmt(s["median_cpu_to_target"], 3),
                C.fmt(s["median_final_time"], 5),
                C.fmt(s["worst_final_time"], 5),
                C.fmt(None if s["median_final_time"] is None
                      else 100.0 * (s["median_final_time"] / opt - 1.0), 4),
                f"{s['feasible']}/{s['runs']}",
                C.fmt(s["median_evaluations"], 0),
                C.fmt(s["median_wall_time"], 2),
            ])
        lines.append(C.markdown_table(
            ["optimizer", "success", "hit during run", "evals to target", "wall to target [s]",
             "CPU to target [s]", "median final T [s]", "worst final T [s]",
             "median gap [%]", "feasible", "evals used", "wall per run [s]"],
            rows,
        ))
        lines.append("")
    goals = data["goals"]
    if goals:
        lines += [f"## The default method ({default}) against its targets", ""]
        rows = []
        for spline, g in goals.items():
            for key, peer in (("vs_slsqp", "scipy SLSQP"), ("vs_pygmo", "pygmo ihs")):
                if key not in g:
                    continue
                r = g[key]
                note = " (+)" if r["peer_measure"].startswith("whole run") else ""
                bound = ">= " if r["peer_measure"].startswith("lower bound") else ""
                if g["default_measure"] != "time to target":
                    bound = ""
                    note += " (default never reached the target)"
                rows.append([
                    spline, f"time to target: {peer} / {default}{note}", f">= {r['goal']:g}",
                    *(bound + C.fmt_sig(r[k]) if r[k] is not None else "-"
                      for k in ("wall", "cpu", "evals")),
                    _met(r),
                ])
            rows.append([
                spline, "10/10 seeds reach the 0.1 % gap" if cfg["seeds"] == 10
                else "every seed reaches the 0.1 % gap", "all", "-", "-", "-",
                "yes" if g["all_seeds_reach_target"] else "**no**",
            ])
            rows.append([
                spline, "worst final T within 0.01 % of best known", "<= 0.01 %",
                C.fmt(None if g["worst_final_gap"] is None else 100 * g["worst_final_gap"], 4)
                + " %", "-", "-", "yes" if g["final_within_gap"] else "**no**",
            ])
        lines.append(C.markdown_table(
            ["spline", "target", "goal", "wall ratio", "CPU ratio", "evals ratio", "met"],
            rows, "lllrrrl",
        ))
        lines += [
            "",
            "Ratios > 1: the default method is faster. The goals are stated in wall time; on "
            "this shared machine CPU time is the steadier measure (a run of a few "
            "milliseconds is rarely preempted, one of a tenth of a second often is), so a "
            "goal counts as met only when both clocks meet it. (+) the peer never passed the exact "
            "check (its final points break a limit by more than 1e-9 relative, see "
            "`max_ratio` in peers.json) although its final T is within the target: its whole "
            "run time stands in for its time to target. \">=\": the peer never reached the "
            "target within the budget; its whole run gives a lower bound on the ratio.",
            "",
        ]
    ctx = data.get("context")
    if ctx:
        lines += [
            "## Context: other ways to time the same motion",
            "",
            "TOPP-RA retimes the geometric path of the default method's best plan under the "
            "velocity and acceleration limits only (no jerk limit; chord-length path, "
            f"{TOPPRA_GRIDPOINTS} grid points); its jerk ratio is from finite differences of "
            "the densely sampled acceleration (constant-acceleration output: acceleration "
            "steps, so the jerk is unbounded and the number only grows with finer sampling). "
            "Ruckig goes rest to rest between consecutive via points under all three limits.",
            "",
        ]
        rows = []
        for spline, c in ctx.items():
            if spline == "ruckig":
                continue
            tp = c["toppra"]
            for par in ("ParametrizeConstAccel", "ParametrizeSpline"):
                r = tp.get(par, {})
                if not r.get("ok"):
                    rows.append([spline, f"TOPP-RA ({par})", "failed", "-", "-", "-", "-"])
                    continue
                rows.append([
                    f"{spline} path (T = {tp['path_time']:.5f} s)", f"TOPP-RA ({par})",
                    C.fmt(r["total_time"], 4), C.fmt(r["ratios"]["velocity"], 3),
                    C.fmt(r["ratios"]["acceleration"], 3), C.fmt_sig(r["ratios"]["jerk"], 4),
                    f"{C.fmt(r['total_time'] / tp['path_time'], 3)} x the hstraj plan",
                ])
        rk = ctx.get("ruckig")
        if rk:
            if rk.get("ok"):
                rows.append([
                    "via points, stop at each", "Ruckig (rest to rest)",
                    C.fmt(rk["total_time"], 4), C.fmt(rk["ratios"]["velocity"], 3),
                    C.fmt(rk["ratios"]["acceleration"], 3), C.fmt(rk["ratios"]["jerk"], 3),
                    "segments " + ", ".join(f"{x:.3f}" for x in rk["segment_times"]),
                ])
            else:
                rows.append(["via points", "Ruckig", "failed", "-", "-", "-", rk.get("result")])
        lines.append(C.markdown_table(
            ["path", "method", "T [s]", "peak v / limit", "peak a / limit", "peak j / limit",
             "note"],
            rows, "llrrrrl",
        ))
        lines.append("")
    cost = data["evaluation_cost"]
    lines += ["## What limits speed", ""]
    for spline, c in cost.items():
        lines.append(
            f"- {spline}: one candidate alone {1e6 * c['single']:.0f} us, inside a batch of "
            f"{int(c['batch_size'])} {1e6 * c['batched']:.1f} us per candidate."
        )
    lines += [
        "",
        "Every optimizer here evaluates one candidate per call, so wall time is evaluations x "
        "the per-call overhead of the exact peak evaluation; the evaluation counts are "
        "machine-independent.",
        "",
        f"Total benchmark time: {data['elapsed']:.0f} s wall, {data['cpu_work']:.0f} s CPU in "
        "the runs.",
        "",
    ]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Run the comparison, write ``peers.json`` and ``peers.md``, return the data."""
    args = parse_args(argv)
    if args.from_json is not None:
        data = analyse(json.loads(args.from_json.read_text()))
        _write(data, args.out, args.quiet)
        return data
    start = time.perf_counter()
    cd = C.load_case_data(args.case)
    default = planner.DEFAULT_METHOD
    all_peers = [*C.methods_to_run(), *EXTERNAL]
    peers = args.peers or all_peers
    for p in peers:
        if p not in all_peers:
            raise SystemExit(f"unknown peer {p!r}; choose from {all_peers}")
    optimum = {s: float(cd.reference_value(f"{s}_total_time")) for s in args.degrees}
    target = {s: TARGET_FACTOR * optimum[s] for s in args.degrees}
    seeds = list(range(1, args.seeds + 1))
    tasks: list[dict[str, Any]] = []
    for seed in seeds:  # seed-major: every peer's runs spread over the session
        for spline in args.degrees:
            for peer in peers:
                tasks.append({
                    "q_via": cd.q_via, "limits": cd.limits, "case_name": cd.case.name,
                    "spline": spline, "peer": peer, "seed": seed, "budget": args.max_evals,
                    "target": target[spline], "optimum": optimum[spline], "quiet": args.quiet,
                })
    for i, t in enumerate(tasks):
        t["index"], t["count"] = i, len(tasks)
    machine = C.machine_info(args.jobs)
    cost = {
        s: C.evaluation_cost(C.RecordingProblem(
            cd.q_via, cd.limits, C.SPLINES[s], limit_mode=planner.DEFAULT_LIMIT_MODE))
        for s in args.degrees
    }
    runs = C.run_tasks(_run, tasks, args.jobs)
    machine["load_average_at_end"] = list(os.getloadavg())
    context: dict[str, Any] = {}
    if not args.no_context:
        for s in args.degrees:
            mine = [r for r in runs if r["spline"] == s and r["peer"] == default] or [
                r for r in runs if r["spline"] == s
            ]
            feas = [r for r in mine if r["feasible"]] or mine
            best = min(feas, key=lambda r: math.inf if r["final_time"] is None else r["final_time"])
            context[s] = {
                "path_from": f"{best['peer']} seed {best['seed']}",
                "toppra": toppra_context(
                    cd.q_via, np.asarray(best["intervals"]), C.SPLINES[s], cd.limits
                ),
            }
        context["ruckig"] = ruckig_context(cd.q_via, cd.limits)
    data: dict[str, Any] = {
        "benchmark": "peers",
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "machine": machine,
        "config": {
            "case": cd.case.name,
            "case_path": str(cd.case.path),
            "degrees": list(args.degrees),
            "seeds": args.seeds,
            "max_evals": args.max_evals,
            "peers": peers,
            "default_method": default,
            "default_limit_mode": planner.DEFAULT_LIMIT_MODE,
            "optimum": optimum,
            "target_factor": TARGET_FACTOR,
            "target": target,
            "goals": GOALS,
            "jobs": args.jobs,
        },
        "evaluation_cost": cost,
        "context": context,
        "runs": runs,
        "elapsed": time.perf_counter() - start,
    }
    analyse(data)
    _write(data, args.out, args.quiet)
    return data


def analyse(data: dict[str, Any]) -> dict[str, Any]:
    """Fill the summaries and the default method's verdicts from ``data["runs"]``."""
    cfg, runs = data["config"], data["runs"]
    data["summary"] = {
        s: {p: _summarise([r for r in runs if r["spline"] == s and r["peer"] == p])
            for p in cfg["peers"]}
        for s in cfg["degrees"]
    }
    data["goals"] = _goals(data)
    data["cpu_work"] = float(sum(r["cpu_time"] for r in runs))
    return data


def _write(data: dict[str, Any], out: Path, quiet: bool) -> None:
    C.write_results(data, build_markdown(data), out, "peers", quiet)


if __name__ == "__main__":
    main()
