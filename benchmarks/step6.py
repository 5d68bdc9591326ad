"""How soon does the paper's Step 6 ("best close to worst") end an NHS run?

Chen et al. (2013), Sec. 4, NHS Step 6: "Repeat Steps 3-5 until the number of iterations
reaches the maximum or the best harmony solution vector is close to the worst one." The text
does not say what "close" means. This script runs NHS on the bundled QH165 quintic case in
every reading of the method that hstraj offers (limit mode, IHS schedule or the constant
PAR / bw of Sec. 5, line search requiring improvement or feasibility alone) with Step 6 on
(`HarmonyOptions.conv_tol`: best and worst harmony within ``tol`` of each variable's range,
0 = identical vectors, the strictest reading of all: two identical vectors also have the
same objective value, so a reading on f fires no later), and records, per seed:

- the improvisation at which Step 6 fired (or that it did not within ``--max-iter``),
- the evaluations spent, and the best total time T then, against the Table V stop rule
  (``[reference] stop_below`` of the case) and the best known optimum.

Usage::

    python benchmarks/step6.py                      # 20 seeds, writes benchmarks/results/
    python benchmarks/step6.py --seeds 2 --out /tmp/s6

Writes ``step6.json`` (every run) and ``step6.md`` into ``--out``.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import _common as C

import hstraj.planner as planner
from hstraj.optimize.base import Status
from hstraj.optimize.harmony import HarmonyOptions

SPLINE = "quintic"
#: Step 6 tolerances tried (fraction of each variable's range; 0: identical vectors).
TOLERANCES = (0.0, 1e-6, 1e-3)


def readings() -> list[dict[str, Any]]:
    """The readings of NHS measured: (label, limit mode, options other than Step 6)."""
    out = []
    for mode in ("penalty", "scaled"):
        for schedule in ("ihs", "constant"):
            # Without a feasibility predicate (scaled mode) the line search always requires
            # improvement, so the acceptance reading only varies in penalty mode.
            for accept in ("improve", "feasible") if mode == "penalty" else ("improve",):
                sched = {} if schedule == "ihs" else {
                    "par_min": 0.35, "par_max": 0.35, "bw_min": 0.1, "bw_max": 0.1,
                }
                out.append({
                    "label": f"{mode}, {schedule} PAR/bw, line search: {accept}",
                    "mode": mode,
                    "schedule": schedule,
                    "accept": accept,
                    "options": {**sched, "ls_improve": accept == "improve"},
                })
    return out


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--case", type=Path, default=None, help="case file (default: bundled QH165)")
    p.add_argument("--seeds", type=C.positive_int, default=20, help="seeds 1..N per reading")
    p.add_argument("--max-iter", type=C.positive_int, default=2000,
                   help="improvisation budget NI; a run past it counts as 'Step 6 never fired'")
    p.add_argument("--jobs", type=C.positive_int, default=2, help="worker processes")
    p.add_argument("--out", type=Path, default=C.RESULTS_DIR, help="output folder")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    return p.parse_args(argv)


def _run(task: dict[str, Any]) -> dict[str, Any]:
    last = {"nit": 0}

    def track(state: Any) -> None:
        last["nit"] = int(state.nit)

    opts = HarmonyOptions(conv_tol=task["tol"], max_iter=task["max_iter"], **task["options"])
    res = planner.plan_joints(
        task["q_via"], task["limits"], spline=SPLINE, method="nhs", seed=task["seed"],
        limit_mode=task["mode"], max_evals=task["max_evals"], options=opts, callback=track,
    )
    fired = "Step 6" in res.message
    rec = {
        "label": task["label"], "mode": task["mode"], "tol": task["tol"], "seed": task["seed"],
        "fired": fired, "improvisations": last["nit"], "evaluations": res.evaluations,
        "total_time": res.total_time, "feasible": res.feasible,
        "reached": bool(res.feasible and res.total_time < task["stop_below"]),
        "message": res.message,
    }
    if not task["quiet"]:
        print(f"[{task['index'] + 1}/{task['count']}] {task['label']}, tol {task['tol']:g}, "
              f"seed {task['seed']}: {'fired' if fired else 'no'} at {last['nit']}, "
              f"T = {res.total_time:.5f}", file=sys.stderr, flush=True)
    return rec


def summarise(runs: list[dict[str, Any]]) -> dict[str, Any]:
    fired = [r for r in runs if r["fired"]]
    nits = [r["improvisations"] for r in fired]
    return {
        "runs": len(runs),
        "fired": len(fired),
        "min_improvisations": min(nits) if nits else None,
        "median_improvisations": C.median(nits) if nits else None,
        "max_improvisations": max(nits) if nits else None,
        "median_evaluations": C.median(r["evaluations"] for r in fired) if fired else None,
        "median_total_time": C.median(r["total_time"] for r in fired) if fired else None,
        "reached": sum(r["reached"] for r in runs),
    }


def build_markdown(data: dict[str, Any]) -> str:
    cfg = data["config"]
    lines = [
        "# Step 6 (\"best close to worst\"): when it ends an NHS run",
        "",
        f"Case `{cfg['case']}`, {SPLINE} spline, method nhs, seeds 1..{cfg['seeds']}, at most "
        f"{cfg['max_iter']} improvisations (budget NI); Step 6 = best and worst harmony within "
        "`tol` x each variable's range (0: identical vectors). 'T then' is the best total time "
        f"when Step 6 fired; Table V's stop rule is T < {cfg['stop_below']} s (best known "
        f"optimum {cfg['optimum']} s); 'reached' counts runs that met it before Step 6 ended "
        "them.",
        "",
    ]
    rows = []
    for s in data["summary"]:
        rows.append([
            s["label"], C.fmt(s["tol"], 6) if s["tol"] else "0",
            f"{s['fired']}/{s['runs']}",
            "-" if s["min_improvisations"] is None else
            f"{s['min_improvisations']} / {C.fmt(s['median_improvisations'], 0)} / "
            f"{s['max_improvisations']}",
            C.fmt(s["median_evaluations"], 0), C.fmt(s["median_total_time"], 4),
            f"{s['reached']}/{s['runs']}",
        ])
    lines.append(C.markdown_table(
        ["reading", "tol", "Step 6 fired", "improvisations (min / median / max)",
         "median evals", "median T then [s]", "reached the stop rule"],
        rows, "llrrrrr",
    ))
    all_fired = [s for s in data["summary"] if s["fired"]]
    if all_fired:
        lo = min(s["min_improvisations"] for s in all_fired)
        hi = max(s["max_improvisations"] for s in all_fired)
        lines += ["", f"Over every reading and tolerance, Step 6 fired after {lo} to {hi} "
                  "improvisations.", ""]
    lines += [f"Total: {data['elapsed']:.0f} s wall.", ""]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Run the measurement, write ``step6.json`` and ``step6.md``, return the data."""
    args = parse_args(argv)
    start = time.perf_counter()
    cd = C.load_case_data(args.case)
    stop = float(cd.reference_value("stop_below"))
    base = {"q_via": cd.q_via, "limits": cd.limits, "quiet": args.quiet, "stop_below": stop,
            "max_iter": args.max_iter, "max_evals": 200 * args.max_iter}
    tasks = [
        {**base, **r, "tol": tol, "seed": seed}
        for r in readings() for tol in TOLERANCES for seed in range(1, args.seeds + 1)
    ]
    for i, t in enumerate(tasks):
        t.update(index=i, count=len(tasks))
    runs = C.run_tasks(_run, tasks, args.jobs)
    summary = []
    for r in readings():
        for tol in TOLERANCES:
            sel = [x for x in runs if x["label"] == r["label"] and x["tol"] == tol]
            summary.append({"label": r["label"], "tol": tol, **summarise(sel)})
    data = {
        "config": {
            "case": cd.case.name, "seeds": args.seeds, "max_iter": args.max_iter,
            "stop_below": stop, "optimum": cd.reference.get("quintic_total_time"),
            "tolerances": list(TOLERANCES), "jobs": args.jobs, "status_converged":
            int(Status.CONVERGED),
        },
        "machine": C.machine_info(args.jobs),
        "readings": readings(),
        "runs": runs,
        "summary": summary,
        "elapsed": time.perf_counter() - start,
    }
    C.write_results(data, build_markdown(data), args.out, "step6", args.quiet)
    return data


if __name__ == "__main__":
    main()
