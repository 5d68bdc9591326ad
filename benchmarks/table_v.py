"""Reproduce the paper's Table V: run time of SQP, HS and the new HS to reach a total time.

Chen et al. (2013), Sec. 5: each program ran ten times and stopped once the total time of the
quintic trajectory was below 6.3 s; the mean run times were SQP 112.8 s, HS 87.4 s and new HS
73.1 s on an Intel Pentium dual-core 2.50 GHz. This script runs every method of
`hstraj.planner.METHODS` (and the default method) ten times on the QH165 quintic case, each
stopping once T < ``[reference] stop_below`` of the case (the paper's rule moved to this
case), in both limit-handling modes ("scaled" and "penalty"), and records:

- Table V proper: the wall time of each run, its mean, the evaluations spent, whether the
  stop rule was met within a generous budget, and the ratios of the means (e.g. NHS / SQP)
  beside the paper's;
- the final total time after a fixed evaluation budget (median, best, worst over seeds).

SQP is deterministic from the paper's start {2.0, ...}; it runs ten times anyway for the
spread of its wall time. Seeds 1..runs feed the harmony searches.

Usage::

    python benchmarks/table_v.py                   # full run, writes benchmarks/results/
    python benchmarks/table_v.py --runs 1 --max-evals 300 --budget 300 --out /tmp/tv

Writes ``table_v.json`` (every run) and ``table_v.md`` (the tables) into ``--out``.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import _common as C
import numpy as np

import hstraj.planner as planner
from hstraj.timing.problem import LIMIT_MODES, TimingProblem

#: The paper's Table V (Sec. 5): mean run times [s] to reach T < 6.3 s, ten runs each.
PAPER_MEAN_TIME = {"sqp": 112.8, "hs": 87.4, "nhs": 73.1}
PAPER_STOP_BELOW = 6.3
PAPER_MACHINE = "Intel Pentium dual-core 2.50 GHz (2013)"
SPLINE = "quintic"
#: Ratios of mean run times reported beside the paper's (numerator, denominator).
RATIO_PAIRS = (("nhs", "sqp"), ("hs", "sqp"), ("nhs", "hs"), ("ihs", "sqp"), ("ihs", "hs"))


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--case", type=Path, default=None, help="case file (default: bundled QH165)")
    p.add_argument(
        "--runs", type=C.positive_int, default=10, help="runs per method (seeds 1..runs)"
    )
    p.add_argument(
        "--max-evals", type=C.positive_int, default=50_000,
        help="evaluation budget of a stop-rule run (the stop rule fails past it)",
    )
    p.add_argument(
        "--budget", type=C.positive_int, default=20_000,
        help="evaluation budget of the fixed-budget runs",
    )
    p.add_argument(
        "--stop-below", type=float, default=None,
        help="stop rule [s] (default: the case's [reference] stop_below)",
    )
    p.add_argument("--modes", nargs="+", choices=LIMIT_MODES, default=list(LIMIT_MODES))
    p.add_argument(
        "--methods", nargs="+", default=None,
        help="methods to run (default: every method in hstraj.planner.METHODS)",
    )
    p.add_argument("--no-budget-runs", action="store_true", help="skip the fixed-budget runs")
    p.add_argument("--jobs", type=C.positive_int, default=2, help="worker processes")
    p.add_argument("--out", type=Path, default=C.RESULTS_DIR, help="output folder")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument(
        "--from-json", type=Path, default=None,
        help="re-analyse the runs of an earlier table_v.json instead of running (writes --out)",
    )
    return p.parse_args(argv)


def _run(task: dict[str, Any]) -> dict[str, Any]:
    """One planner run (a worker task); returns its JSON-ready record."""
    cpu0 = time.process_time()
    wall0 = time.perf_counter()
    res = planner.plan_joints(
        task["q_via"],
        task["limits"],
        spline=SPLINE,
        method=task["method"],
        seed=task["seed"],
        limit_mode=task["mode"],
        max_evals=task["max_evals"],
        stop_below=task["stop_below"],
        case_name=task["case_name"],
    )
    cpu = time.process_time() - cpu0
    call = time.perf_counter() - wall0
    check = C.exact_check(task["q_via"], res.intervals, C.SPLINES[SPLINE], task["limits"])
    record = {
        "kind": task["kind"],
        "mode": task["mode"],
        "method": task["method"],
        "seed": task["seed"],
        "max_evals": task["max_evals"],
        "total_time": res.total_time,
        "intervals": [float(x) for x in res.intervals],
        "evaluations": res.evaluations,
        "wall_time": res.wall_time,
        "cpu_time": cpu,
        "call_time": call,
        "feasible": check["feasible"],
        "max_ratio": check["max_ratio"],
        "planner_feasible": res.feasible,
        "message": res.message,
    }
    if task["stop_below"] is not None:
        record["reached"] = bool(check["feasible"] and res.total_time < task["stop_below"])
    if not task["quiet"]:
        print(
            f"[{task['index'] + 1}/{task['count']}] {task['kind']:<6} {task['mode']:<7} "
            f"{task['method']:<4} seed {task['seed']:>2}: T = {res.total_time:.5f} s, "
            f"{res.evaluations} evals, {res.wall_time:.2f} s",
            file=sys.stderr,
            flush=True,
        )
    return record


def _summarise_stop(runs: list[dict[str, Any]]) -> dict[str, Any]:
    walls = [r["wall_time"] for r in runs]
    return {
        "runs": len(runs),
        "reached": sum(r["reached"] for r in runs),
        "mean_wall": C.mean(walls),
        "min_wall": min(walls),
        "max_wall": max(walls),
        "std_wall": float(np.std(walls)),
        "mean_cpu": C.mean(r["cpu_time"] for r in runs),
        "mean_evals": C.mean(r["evaluations"] for r in runs),
        "mean_final_time": C.mean(r["total_time"] for r in runs),
        "wall_times": walls,
        "evaluations": [r["evaluations"] for r in runs],
    }


def _summarise_budget(runs: list[dict[str, Any]]) -> dict[str, Any]:
    ts = [r["total_time"] for r in runs]
    return {
        "runs": len(runs),
        "feasible": sum(r["feasible"] for r in runs),
        "median_time": C.median(ts),
        "best_time": min(ts),
        "worst_time": max(ts),
        "median_evals": C.median(r["evaluations"] for r in runs),
        "mean_wall": C.mean(r["wall_time"] for r in runs),
    }


def _ordering(summary: dict[str, dict[str, Any]], key: str) -> dict[str, Any]:
    """Whether the paper's NHS < HS < SQP holds for the mean of ``key`` (wall or CPU)."""
    have = [m for m in ("nhs", "hs", "sqp") if m in summary]
    if len(have) < 3:
        return {"holds": None, "order": [], "note": "needs sqp, hs and nhs"}
    values = {m: s[key] for m, s in summary.items() if s[key] is not None}
    order = sorted(values, key=values.get)
    holds = values["nhs"] < values["hs"] < values["sqp"]
    censored = [m for m in order if summary[m]["reached"] < summary[m]["runs"]]
    return {"holds": bool(holds), "order": order, "censored": censored}


def _verdict_line(mode: str, ordering: dict[str, Any], summary: dict[str, Any]) -> str:
    if ordering["holds"] is None:
        return f"- {mode}: not judged ({ordering['note']})."
    means = ", ".join(
        f"{m.upper()} {C.fmt(summary[m]['mean_wall'], 3)} s" for m in ordering["order"]
    )
    word = "holds" if ordering["holds"] else "does NOT hold"
    text = f"- **{mode}**: the paper's ordering NHS < HS < SQP {word}; observed " + " < ".join(
        m.upper() for m in ordering["order"]
    ) + f" ({means})."
    if ordering["censored"]:
        text += (
            " Runs that missed the stop rule count with their full-budget time, so the means of "
            + ", ".join(m.upper() for m in ordering["censored"])
            + " are lower bounds."
        )
    return text


def build_markdown(data: dict[str, Any]) -> str:
    cfg = data["config"]
    stop = cfg["stop_below"]
    default = cfg["default_method"]
    modes = cfg["modes"]

    def label(m: str) -> str:
        return f"{m.upper()} (default)" if m == default else m.upper()

    lines = [
        "# Table V reproduction: time to reach the paper's stop rule",
        "",
        f"Case `{cfg['case']}`, {SPLINE} spline; each run stops once T < {stop} s (the paper's "
        f"{PAPER_STOP_BELOW} s, moved to this case; best known optimum {cfg['optimum']} s); "
        f"seeds 1..{cfg['runs']}; stop-rule budget {cfg['max_evals']} evaluations; SQP from "
        f"the paper's start {{{planner.PAPER_SQP_START}, ...}}. Machine: "
        f"{data['machine']['cpu_model']}, {data['machine']['cpu_count']} CPUs (shared), "
        f"{cfg['jobs']} worker processes; "
        f"paper: {PAPER_MACHINE}. Wall time is the optimizer's own (`PlanResult.wall_time`); "
        "CPU time is the whole planner call's process time. Headline: the ratios.",
        "",
    ]
    for mode in modes:
        summ = data["stop_rule"][mode]
        sqp = summ.get("sqp", {}).get("mean_wall")
        lines += [f"## Time to T < {stop} s, limit mode \"{mode}\"", ""]
        rows = []
        for m, s in summ.items():
            paper = PAPER_MEAN_TIME.get(m)
            rows.append([
                label(m),
                f"{s['reached']}/{s['runs']}",
                C.fmt(s["mean_wall"], 3),
                f"{C.fmt(s['min_wall'], 3)} - {C.fmt(s['max_wall'], 3)}",
                C.fmt(s["mean_cpu"], 3),
                C.fmt(s["mean_evals"], 0),
                C.fmt_sig(C.ratio(s["mean_wall"], sqp)),
                C.fmt(paper, 1),
                C.fmt(C.ratio(paper, PAPER_MEAN_TIME["sqp"]), 3),
            ])
        lines.append(C.markdown_table(
            ["method", "reached", "mean wall [s]", "min - max [s]", "mean CPU [s]",
             "mean evals", "/ SQP", "paper mean [s]", "paper / SQP"],
            rows,
        ))
        lines.append("")
    # Table V proper: every run.
    runs = cfg["runs"]
    lines += ["## Every run (wall time [s]; * = stop rule not met within the budget)", ""]
    rows = []
    for mode in modes:
        for m in data["stop_rule"][mode]:
            recs = [r for r in data["runs"] if r["kind"] == "stop" and r["mode"] == mode
                    and r["method"] == m]
            cells = [C.fmt(r["wall_time"], 3) + ("" if r["reached"] else "*") for r in recs]
            rows.append([mode, label(m), *cells])
    lines.append(C.markdown_table(
        ["mode", "method", *[f"run {i + 1}" for i in range(runs)]], rows, "ll" + "r" * runs
    ))
    lines.append("")
    # Ratios.
    lines += ["## Ratios of mean wall time (here vs. paper)", ""]
    rows = []
    for a, b in data["ratio_pairs"]:
        here = [C.fmt_sig(data["ratios"][mode].get(f"{a}/{b}")) for mode in modes]
        here_cpu = [C.fmt_sig(data["ratios_cpu"][mode].get(f"{a}/{b}")) for mode in modes]
        paper = C.ratio(PAPER_MEAN_TIME.get(a), PAPER_MEAN_TIME.get(b))
        rows.append([f"{a.upper()} / {b.upper()}", *here, *here_cpu, C.fmt(paper, 3)])
    lines.append(C.markdown_table(
        ["ratio", *[f"{m} (wall)" for m in modes], *[f"{m} (CPU)" for m in modes], "paper"],
        rows,
    ))
    lines += ["", "**Ordering** (mean wall time):", ""]
    for mode in modes:
        lines.append(_verdict_line(mode, data["ordering"][mode], data["stop_rule"][mode]))
    lines.append("")
    if data.get("budget"):
        lines += [
            f"## Final total time after a fixed budget of {cfg['budget']} evaluations "
            f"(seeds 1..{runs})",
            "",
        ]
        rows = []
        for mode in modes:
            for m, s in data["budget"][mode].items():
                rows.append([
                    mode, label(m), C.fmt(s["median_time"], 5), C.fmt(s["best_time"], 5),
                    C.fmt(s["worst_time"], 5),
                    C.fmt(100.0 * (s["median_time"] / cfg["optimum"] - 1.0), 3)
                    if cfg["optimum"] else "-",
                    f"{s['feasible']}/{s['runs']}", C.fmt(s["median_evals"], 0),
                    C.fmt(s["mean_wall"], 2),
                ])
        lines.append(C.markdown_table(
            ["mode", "method", "median T [s]", "best T [s]", "worst T [s]",
             "median gap [%]", "feasible", "median evals", "mean wall [s]"],
            rows, "ll" + "r" * 7,
        ))
        lines.append("")
    cost = data["evaluation_cost"]
    lines += [
        "## What limits speed",
        "",
        f"One candidate evaluated alone costs {1e6 * cost['single']:.0f} us here; inside a "
        f"batch of {int(cost['batch_size'])} it costs {1e6 * cost['batched']:.1f} us. The "
        "harmony searches and SLSQP evaluate one candidate at a time, so their run time is "
        "evaluations x per-call overhead; the evaluation counts above are "
        "machine-independent.",
        "",
        f"Total benchmark time: {data['elapsed']:.0f} s wall, {data['cpu_work']:.0f} s CPU in "
        "the runs.",
        "",
    ]
    return "\n".join(lines)


def ratio_pairs(methods: Sequence[str], default: str) -> list[tuple[str, str]]:
    """Pairs (a, b) whose mean-time ratio a / b is reported: the paper's, then the default's."""
    pairs = [p for p in RATIO_PAIRS if p[0] in methods and p[1] in methods]
    for other in ("sqp", "nhs"):
        pair = (default, other)
        if default != other and other in methods and pair not in pairs:
            pairs.append(pair)
    return pairs


def analyse(data: dict[str, Any]) -> dict[str, Any]:
    """Fill the summaries, ratios and ordering verdicts of ``data`` from ``data["runs"]``."""
    cfg, runs = data["config"], data["runs"]
    methods, modes = cfg["methods"], cfg["modes"]

    def pick(kind: str, mode: str, m: str) -> list[dict[str, Any]]:
        return sorted(
            (r for r in runs if r["kind"] == kind and r["mode"] == mode and r["method"] == m),
            key=lambda r: r["seed"],
        )

    pairs = ratio_pairs(methods, cfg["default_method"])
    stop_rule = {mode: {m: _summarise_stop(pick("stop", mode, m)) for m in methods}
                 for mode in modes}
    budget = {} if cfg["budget"] is None else {
        mode: {m: _summarise_budget(pick("budget", mode, m)) for m in methods} for mode in modes
    }
    ratios: dict[str, Any] = {}
    ratios_cpu: dict[str, Any] = {}
    for mode in modes:
        s = stop_rule[mode]
        ratios[mode] = {f"{a}/{b}": C.ratio(s[a]["mean_wall"], s[b]["mean_wall"])
                        for a, b in pairs}
        ratios_cpu[mode] = {f"{a}/{b}": C.ratio(s[a]["mean_cpu"], s[b]["mean_cpu"])
                            for a, b in pairs}
    data.update({
        "ratio_pairs": [list(p) for p in pairs],
        "paper": {
            "mean_time": PAPER_MEAN_TIME,
            "stop_below": PAPER_STOP_BELOW,
            "machine": PAPER_MACHINE,
            "ratios": {f"{a}/{b}": C.ratio(PAPER_MEAN_TIME.get(a), PAPER_MEAN_TIME.get(b))
                       for a, b in pairs if a in PAPER_MEAN_TIME and b in PAPER_MEAN_TIME},
        },
        "stop_rule": stop_rule,
        "ratios": ratios,
        "ratios_cpu": ratios_cpu,
        "ordering": {mode: _ordering(stop_rule[mode], "mean_wall") for mode in modes},
        "ordering_cpu": {mode: _ordering(stop_rule[mode], "mean_cpu") for mode in modes},
        "budget": budget,
        "cpu_work": float(sum(r["cpu_time"] for r in runs)),
    })
    return data


def _write(data: dict[str, Any], out: Path, quiet: bool) -> None:
    C.write_results(data, build_markdown(data), out, "table_v", quiet)


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Run the benchmark, write ``table_v.json`` and ``table_v.md``, return the data."""
    args = parse_args(argv)
    if args.from_json is not None:
        data = analyse(json.loads(args.from_json.read_text()))
        _write(data, args.out, args.quiet)
        return data
    start = time.perf_counter()
    cd = C.load_case_data(args.case)
    stop = args.stop_below if args.stop_below is not None else float(
        cd.reference_value("stop_below")
    )
    methods = args.methods or C.methods_to_run()
    for m in methods:
        if m not in planner.METHODS:
            raise SystemExit(f"unknown method {m!r}; hstraj.planner.METHODS = {planner.METHODS}")
    seeds = list(range(1, args.runs + 1))
    base = {
        "q_via": cd.q_via, "limits": cd.limits, "case_name": cd.case.name, "quiet": args.quiet,
    }
    tasks: list[dict[str, Any]] = []
    # Seed-major order spreads every method's runs over the whole session (fair under load).
    for seed in seeds:
        for mode in args.modes:
            for m in methods:
                tasks.append({**base, "kind": "stop", "mode": mode, "method": m, "seed": seed,
                              "max_evals": args.max_evals, "stop_below": stop})
                if not args.no_budget_runs:
                    tasks.append({**base, "kind": "budget", "mode": mode, "method": m,
                                  "seed": seed, "max_evals": args.budget, "stop_below": None})
    for i, t in enumerate(tasks):
        t["index"], t["count"] = i, len(tasks)
    machine = C.machine_info(args.jobs)
    cost = C.evaluation_cost(
        TimingProblem(cd.q_via, cd.limits, C.SPLINES[SPLINE], limit_mode=planner.DEFAULT_LIMIT_MODE)
    )
    runs = C.run_tasks(_run, tasks, args.jobs)
    machine["load_average_at_end"] = list(os.getloadavg())
    data = {
        "benchmark": "table_v",
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "machine": machine,
        "config": {
            "case": cd.case.name,
            "case_path": str(cd.case.path),
            "spline": SPLINE,
            "runs": args.runs,
            "seeds": seeds,
            "stop_below": stop,
            "optimum": cd.reference.get(f"{SPLINE}_total_time"),
            "max_evals": args.max_evals,
            "budget": None if args.no_budget_runs else args.budget,
            "modes": list(args.modes),
            "methods": methods,
            "default_method": planner.DEFAULT_METHOD,
            "default_limit_mode": planner.DEFAULT_LIMIT_MODE,
            "sqp_start": planner.PAPER_SQP_START,
            "jobs": args.jobs,
        },
        "evaluation_cost": cost,
        "runs": runs,
        "elapsed": time.perf_counter() - start,
    }
    analyse(data)
    _write(data, args.out, args.quiet)
    return data


if __name__ == "__main__":
    main()
