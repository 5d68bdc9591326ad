"""Optimizer time of the QH165 default plan (tsqp), before and after a change, side by side.

Issue 15 asks for the QH165 quintic default plan's optimizer time (``result.wall_time`` of
``hstraj.plan(hstraj.bundled_case_path(), spline="quintic")``) at least 5x below 15 ms.
"Before" is a git revision (default ``main``) exported with ``git archive`` into a temporary
folder, "after" the working tree; each round runs one worker process per tree, alternately
first (the machine is shared), and each worker plans every spline form ``--plans`` times
after one warm-up plan (the compiled kernels load from numba's cache). The table gives the
medians over every plan, their ratio, and the ratio to the issue's 15 ms; the script stops
if before and after differ in total time (beyond 1e-12 relative). Evaluation counts are
shown for both (a change may save evaluations without changing the answer).

Run from the project root:

    .venv/bin/python benchmarks/bench_plan.py --before main     # about 1 min
    .venv/bin/python benchmarks/bench_plan.py --quick           # smoke test

Writes ``benchmarks/results/plan.json`` (or into ``--out``) and prints a table.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import RESULTS_DIR, export_revision, machine_info, write_json  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
#: The issue's figure for the QH165 quintic default plan before #15 [s].
ISSUE_BEFORE = 15e-3
SPLINES = ("quintic", "cubic", "cubic-paper")


def worker(plans: int) -> dict[str, Any]:
    """Plan every spline form: one warm-up, then ``plans`` timed plans (in this process)."""
    import hstraj

    out = {}
    for spline in SPLINES:
        first = hstraj.plan(hstraj.bundled_case_path(), spline=spline)
        walls = []
        for _ in range(plans):
            res = hstraj.plan(hstraj.bundled_case_path(), spline=spline)
            if res.total_time != first.total_time or res.evaluations != first.evaluations:
                raise SystemExit(f"{spline}: a plan differs from the first")
            walls.append(res.wall_time)
        out[spline] = {"total_time": first.total_time, "evaluations": first.evaluations,
                       "wall": walls}
    return out


def run_worker(tree: Path, plans: int) -> dict[str, Any]:
    """One worker process with ``tree`` first on the path."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--worker",
                           "--plans", str(plans)], env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"worker failed in {tree}: {proc.stderr.strip()[-800:]}")
    return dict(json.loads(proc.stdout.strip().splitlines()[-1]))


def main(argv: list[str] | None = None) -> int:
    """Time before and after, check that they agree, write the JSON; 0 on success."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--before", default="main", help="git revision to compare against")
    ap.add_argument("--rounds", type=int, default=8)
    ap.add_argument("--plans", type=int, default=8, help="timed plans per worker and form")
    ap.add_argument("--quick", action="store_true", help="1 round of 2 plans (smoke test)")
    ap.add_argument("--out", type=Path, default=RESULTS_DIR)
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    rounds, plans = (1, 2) if args.quick else (args.rounds, args.plans)
    if args.worker:
        print(json.dumps(worker(plans)))
        return 0
    runs: dict[str, list[dict[str, Any]]] = {"before": [], "after": []}
    with tempfile.TemporaryDirectory(prefix="bench-plan-") as tmp:
        trees = {"before": export_revision(args.before, Path(tmp)), "after": ROOT}
        for i in range(rounds):
            for side in ("before", "after") if i % 2 == 0 else ("after", "before"):
                runs[side].append(run_worker(trees[side], plans))
    rows = []
    for spline in SPLINES:
        got = {side: [r[spline] for r in runs[side]] for side in runs}
        first = {side: got[side][0] for side in got}
        for side in got:
            if any((g["total_time"], g["evaluations"]) != (
                    first[side]["total_time"], first[side]["evaluations"]) for g in got[side]):
                raise SystemExit(f"{spline} {side}: the workers differ")
        rel = abs(first["after"]["total_time"] - first["before"]["total_time"]) / (
            first["before"]["total_time"])
        med = {side: float(np.median([w for g in got[side] for w in g["wall"]]))
               for side in got}
        rows.append({
            "spline": spline,
            "total_time": {side: first[side]["total_time"] for side in got},
            "evaluations": {side: first[side]["evaluations"] for side in got},
            "relative_difference": rel,
            "median_wall_time": med,
            "min_wall_time": {side: float(min(w for g in got[side] for w in g["wall"]))
                              for side in got},
            "speedup": med["before"] / med["after"],
            "below_issue": ISSUE_BEFORE / med["after"],
        })
        if rel > 1e-12:
            raise SystemExit(f"{spline}: before and after differ: {rows[-1]}")
    args.out.mkdir(parents=True, exist_ok=True)
    write_json(args.out / "plan.json", {
        "before": args.before, "rounds": rounds, "plans": plans,
        "issue_before_s": ISSUE_BEFORE, "machine": machine_info(1), "splines": rows})
    if not args.quiet:
        print(f"{'spline':12} {'T [s]':>12} {'evals':>7} {'before ms':>9} {'after ms':>8} "
              f"{'ratio':>6} {'15ms/after':>10}")
        for r in rows:
            mt, ev = r["median_wall_time"], r["evaluations"]
            print(f"{r['spline']:12} {r['total_time']['after']:12.9f} "
                  f"{ev['before']:3d}/{ev['after']:<3d} {mt['before'] * 1e3:9.3f} "
                  f"{mt['after'] * 1e3:8.3f} {r['speedup']:6.2f} {r['below_issue']:10.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
