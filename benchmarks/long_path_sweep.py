"""Crash sweep of the default method on random paths of 2 to 1000 via points (issue 15).

``--paths`` (default 100) random joint walks: via-point count log-uniform in [2, 1000],
1 to 6 joints, steps uniform in +-(5..40) deg clipped to +-170 deg, limits drawn per joint
(velocity 30..300 deg/s, acceleration 50..1000 deg/s^2, jerk 200..5000 deg/s^3), quintic or
cubic at random, half of them with a joint range of +-200 deg (wide enough to be met, so
that a path is infeasible only through a bug; it exercises the position checks). Each is
planned with `hstraj.planner.plan_joints` (the default method) under ``--max-evals``
(default 200, enough to get past the start and well into the optimizer at every size); a run
counts as a crash if it raises anything, and
as a failure if its result is not feasible by the planner's exact verdict. Writes
``results/long_path_sweep.json`` and prints a summary.

    .venv/bin/python benchmarks/long_path_sweep.py             # ~5-15 min
    .venv/bin/python benchmarks/long_path_sweep.py --paths 5   # smoke
"""

from __future__ import annotations

import argparse
import sys
import time
import traceback
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _common as C  # noqa: E402

from hstraj.planner import plan_joints  # noqa: E402
from hstraj.timing.limits import Limits  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def random_case(
    rng: np.random.Generator, max_via: int = 1000
) -> tuple[np.ndarray, Limits, str]:
    """One random path (n_via, n) [rad], its limits and a spline name."""
    n_via = int(round(np.exp(rng.uniform(np.log(2), np.log(max_via)))))
    n = int(rng.integers(1, 7))
    step = rng.uniform(5, 40)
    q = np.radians(np.clip(np.cumsum(rng.uniform(-step, step, (n_via, n)), axis=0), -170, 170))
    lim = [np.radians(rng.uniform(lo, hi, n)) for lo, hi in ((30, 300), (50, 1000), (200, 5000))]
    ranged = bool(rng.integers(0, 2))
    lower = np.full(n, np.radians(-200.0)) if ranged else None
    upper = np.full(n, np.radians(200.0)) if ranged else None
    return q, Limits(*lim, lower, upper), str(rng.choice(["quintic", "cubic"]))


def _write(runs: list[dict[str, Any]], args: argparse.Namespace, quiet: bool) -> None:
    """The results so far (written after every path, so an interrupted sweep keeps them)."""
    crashes = sum(1 for r in runs if r["crash"])
    infeasible = sum(1 for r in runs if not r["crash"] and not r["feasible"])
    summary = {"paths": len(runs), "crashes": crashes, "infeasible": infeasible,
               "largest_n_via": max(r["n_via"] for r in runs),
               "max_wall_time": max(r["wall_time"] for r in runs)}
    data = {"description": __doc__.splitlines()[0], "seed": args.seed,
            "max_evals": args.max_evals, "machine": C.machine_info(1), "summary": summary,
            "runs": runs}
    text = (f"{len(runs)} random paths (2..1000 via points): {crashes} crashes, "
            f"{infeasible} infeasible results\n")
    C.write_results(data, text, args.out, "long_path_sweep", quiet=quiet)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--paths", type=int, default=100)
    ap.add_argument("--seed", type=int, default=15)
    ap.add_argument("--max-evals", type=int, default=200)
    ap.add_argument("--max-via", type=int, default=1000)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    runs: list[dict[str, Any]] = []
    for k in range(args.paths):
        q, limits, spline = random_case(rng, args.max_via)
        t0 = time.perf_counter()
        entry: dict[str, Any] = {"path": k, "n_via": q.shape[0], "n_joints": q.shape[1],
                                 "spline": spline, "ranged": limits.position_lower is not None}
        try:
            res = plan_joints(q, limits, spline=spline, max_evals=args.max_evals)
            entry |= {"crash": None, "feasible": bool(res.feasible),
                      "total_time": res.total_time, "evaluations": res.evaluations,
                      "optimizer_wall_time": res.wall_time, "message": res.message}
        except Exception as exc:  # noqa: BLE001 - a crash is what this sweep counts
            entry |= {"crash": f"{type(exc).__name__}: {exc}",
                      "traceback": traceback.format_exc(limit=5), "feasible": False}
        entry["wall_time"] = time.perf_counter() - t0
        runs.append(entry)
        print(f"{k:3d} n_via {entry['n_via']:4d} n {entry['n_joints']} {spline:7s} "
              f"{'CRASH ' + entry['crash'] if entry['crash'] else 'ok'} "
              f"feasible {entry['feasible']} {entry['wall_time']:.2f} s", flush=True)
        _write(runs, args, quiet=k + 1 < args.paths)
if __name__ == "__main__":
    main()
