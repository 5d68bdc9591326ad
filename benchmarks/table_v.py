"""Reproduce the paper's Table V: run time of SQP, HS and the new HS to reach a total time.

Chen et al. (2013), Sec. 5: each program ran ten times and stopped once the total time of the
quintic trajectory was below 6.3 s; the mean run times were SQP 112.8 s, HS 87.4 s and new HS
73.1 s on an Intel Pentium dual-core 2.50 GHz. This script runs, on the QH165 quintic case,
each stopping once T < ``[reference] stop_below`` of the case (the paper's rule moved to this
case), two set-ups side by side (``--setups``):

- ``paper``: the literal preset (`hstraj.presets.PAPER`, ``preset="paper"``: the intervals
  themselves with a penalty, constant PAR 0.35 and bw 0.1 s for HS and NHS, a line search
  that accepts feasible points) for the paper's three methods SQP, HS and NHS;
- ``hstraj``: hstraj's defaults (time-scaled candidates, ``limit_mode="scaled"``; IHS schedule
  for IHS and NHS) for every method of `hstraj.planner.METHODS`, tsqp (the default) included;
- ``penalty`` (on request): hstraj's options in penalty mode, the old table's second column.

The IHS schedule runs on the improvisation count (NI = ``--max-iter``); ``--max-evals`` is a
separate cap; in penalty mode each line-search trial point costs one evaluation. It records,
per set-up and method over ``--runs`` seeds: how often the stop rule was reached, the mean,
spread (standard deviation) and range of the wall time and of the evaluations to reach it,
and the ratios of the mean times (e.g. NHS / SQP) beside the paper's. Optionally (``--budget
N``) the final total time after a fixed budget of N evaluations.

SQP is deterministic from the paper's start {2.0, ...}; it runs every seed anyway for the
spread of its wall time. Seeds 1..runs feed the harmony searches.

Usage::

    python benchmarks/table_v.py                      # 20 seeds, writes benchmarks/results/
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
from hstraj.presets import PAPER
from hstraj.timing.problem import TimingProblem

#: The paper's Table V (Sec. 5): mean run times [s] to reach T < 6.3 s, ten runs each.
PAPER_MEAN_TIME = {"sqp": 112.8, "hs": 87.4, "nhs": 73.1}
PAPER_STOP_BELOW = 6.3
PAPER_MACHINE = "Intel Pentium dual-core 2.50 GHz (2013)"
SPLINE = "quintic"
#: Ratios of mean run times reported beside the paper's (numerator, denominator).
RATIO_PAIRS = (("nhs", "sqp"), ("hs", "sqp"), ("nhs", "hs"), ("ihs", "sqp"), ("ihs", "hs"))
#: The set-ups: what each runs (preset, limit mode) and its label in the tables.
SETUPS: dict[str, dict[str, Any]] = {
    "paper": {"preset": PAPER.name, "mode": PAPER.limit_mode,
              "label": "paper preset (penalty, constant PAR/bw, feasibility line search)"},
    "hstraj": {"preset": None, "mode": planner.DEFAULT_LIMIT_MODE,
               "label": f"hstraj defaults ({planner.DEFAULT_LIMIT_MODE})"},
    "penalty": {"preset": None, "mode": "penalty", "label": "hstraj options, penalty mode"},
}


def setup_methods(setup: str, methods: Sequence[str] | None) -> list[str]:
    """The methods a set-up runs: the paper's three under the preset, else every method."""
    every = list(PAPER.methods)[::-1] if setup == "paper" else C.methods_to_run()
    return [m for m in every if methods is None or m in methods]


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--case", type=Path, default=None, help="case file (default: bundled QH165)")
    p.add_argument(
        "--runs", type=C.positive_int, default=20, help="runs per method (seeds 1..runs)"
    )
    p.add_argument(
        "--max-evals", type=C.positive_int, default=30_000,
        help="evaluation cap of a stop-rule run (the stop rule fails past it)",
    )
    p.add_argument(
        "--max-iter", type=C.positive_int, default=10_000,
        help="improvisations NI of a harmony search (the IHS schedule's clock)",
    )
    p.add_argument(
        "--budget", type=C.positive_int, default=None,
        help="also run every method for this fixed evaluation budget (default: no such runs)",
    )
    p.add_argument(
        "--stop-below", type=float, default=None,
        help="stop rule [s] (default: the case's [reference] stop_below)",
    )
    p.add_argument("--setups", nargs="+", choices=list(SETUPS), default=["paper", "hstraj"])
    p.add_argument(
        "--methods", nargs="+", default=None,
        help="methods to run (default: every method of each set-up)",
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
    setup = SETUPS[task["setup"]]
    last = {"nit": 0}

    def count(state: Any) -> None:
        last["nit"] = int(getattr(state, "nit", 0) or 0)

    cpu0 = time.process_time()
    wall0 = time.perf_counter()
    res = planner.plan_joints(
        task["q_via"],
        task["limits"],
        spline=SPLINE,
        method=task["method"],
        seed=task["seed"],
        limit_mode=setup["mode"],
        max_evals=task["max_evals"],
        max_iter=task["max_iter"],
        stop_below=task["stop_below"],
        case_name=task["case_name"],
        preset=setup["preset"],
        callback=count,
    )
    cpu = time.process_time() - cpu0
    call = time.perf_counter() - wall0
    check = C.exact_check(task["q_via"], res.intervals, C.SPLINES[SPLINE], task["limits"])
    record = {
        "kind": task["kind"],
        "setup": task["setup"],
        "mode": res.limit_mode,
        "preset": res.preset,
        "method": task["method"],
        "seed": task["seed"],
        "max_evals": task["max_evals"],
        "max_iter": task["max_iter"],
        "total_time": res.total_time,
        "intervals": [float(x) for x in res.intervals],
        "evaluations": res.evaluations,
        "improvisations": last["nit"] if task["method"] in ("hs", "ihs", "nhs") else None,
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
            f"[{task['index'] + 1}/{task['count']}] {task['kind']:<6} {task['setup']:<7} "
            f"{task['method']:<4} seed {task['seed']:>2}: T = {res.total_time:.5f} s, "
            f"{res.evaluations} evals, {res.wall_time:.2f} s",
            file=sys.stderr,
            flush=True,
        )
    return record


def _spread(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"mean": None, "std": None, "min": None, "max": None, "median": None}
    arr = np.asarray(values, dtype=float)
    return {"mean": float(arr.mean()), "std": float(arr.std(ddof=1)) if arr.size > 1 else 0.0,
            "min": float(arr.min()), "max": float(arr.max()), "median": float(np.median(arr))}


def _summarise_stop(runs: list[dict[str, Any]]) -> dict[str, Any]:
    hit = [r for r in runs if r["reached"]]
    walls = [r["wall_time"] for r in runs]
    return {
        "runs": len(runs),
        "reached": len(hit),
        # Over the runs that reached the stop rule: time and evaluations to reach it.
        "wall": _spread([r["wall_time"] for r in hit]),
        "evals": _spread([r["evaluations"] for r in hit]),
        "improvisations": _spread(
            [r["improvisations"] for r in hit if r.get("improvisations") is not None]
        ),
        # Over every run, a miss counted with its full-budget time: a lower bound if any missed.
        "mean_wall": C.mean(walls),
        "mean_cpu": C.mean(r["cpu_time"] for r in runs),
        "mean_evals": C.mean(r["evaluations"] for r in runs),
        "mean_final_time": C.mean(r["total_time"] for r in runs),
        "wall_times": walls,
        "evaluations": [r["evaluations"] for r in runs],
        "reached_flags": [bool(r["reached"]) for r in runs],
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


def _verdict_line(setup: str, ordering: dict[str, Any], summary: dict[str, Any]) -> str:
    label = SETUPS[setup]["label"]
    if ordering["holds"] is None:
        return f"- {label}: not judged ({ordering['note']})."
    means = ", ".join(
        f"{m.upper()} {C.fmt(summary[m]['mean_wall'], 3)} s" for m in ordering["order"]
    )
    word = "holds" if ordering["holds"] else "does NOT hold"
    text = f"- **{label}**: the paper's ordering NHS < HS < SQP {word}; observed " + " < ".join(
        m.upper() for m in ordering["order"]
    ) + f" ({means}, mean over every run)."
    if ordering["censored"]:
        text += (
            " Runs that missed the stop rule count with their full-budget time, so the means of "
            + ", ".join(m.upper() for m in ordering["censored"])
            + " are lower bounds."
        )
    return text


def _pm(spread: dict[str, Any], digits: int) -> str:
    """``mean ± sd [min - max]`` of a spread, or a dash."""
    if spread["mean"] is None:
        return "-"
    return (f"{C.fmt(spread['mean'], digits)} ± {C.fmt(spread['std'], digits)} "
            f"[{C.fmt(spread['min'], digits)} - {C.fmt(spread['max'], digits)}]")


def _stop_table(data: dict[str, Any]) -> list[str]:
    cfg = data["config"]
    default = cfg["default_method"]
    rows = []
    for setup in cfg["setups"]:
        summ = data["stop_rule"][setup]
        sqp = summ.get("sqp", {}).get("mean_wall")
        for m, s in summ.items():
            censored = s["reached"] < s["runs"]
            paper = PAPER_MEAN_TIME.get(m)
            name = f"{m.upper()} (default)" if m == default and setup == "hstraj" else m.upper()
            rows.append([
                setup, name, f"{s['reached']}/{s['runs']}", _pm(s["wall"], 3),
                _pm(s["evals"], 0),
                C.fmt(s["improvisations"]["median"], 0),
                ("≥ " if censored else "") + C.fmt(s["mean_wall"], 3),
                ("≥ " if censored else "") + C.fmt_sig(C.ratio(s["mean_wall"], sqp)),
                C.fmt(paper, 1), C.fmt(C.ratio(paper, PAPER_MEAN_TIME["sqp"]), 3),
            ])
    return [C.markdown_table(
        ["set-up", "method", "reached", "wall to the rule [s]: mean ± sd [min - max]",
         "evaluations to the rule: mean ± sd [min - max]", "median improvisations",
         "mean wall, every run [s]", "/ SQP", "paper mean [s]", "paper / SQP"],
        rows, "llrrrrrrrr",
    ), ""]


def build_markdown(data: dict[str, Any]) -> str:
    cfg = data["config"]
    stop = cfg["stop_below"]
    setups = cfg["setups"]
    lines = [
        "# Table V reproduction: time to reach the paper's stop rule",
        "",
        f"Case `{cfg['case']}`, {SPLINE} spline; each run stops once T < {stop} s (the paper's "
        f"{PAPER_STOP_BELOW} s, moved to this case; best known optimum {cfg['optimum']} s); "
        f"seeds 1..{cfg['runs']}; caps: {cfg['max_evals']} evaluations and, for a harmony "
        f"search, NI = {cfg['max_iter']} improvisations (the clock of the IHS schedule); SQP "
        f"from the paper's start {{{cfg['sqp_start']}, ...}}. Set-ups: "
        + "; ".join(f"`{s}` = {SETUPS[s]['label']}" for s in setups)
        + f". Machine: {data['machine']['cpu_model']}, {data['machine']['cpu_count']} CPUs "
        f"(shared), {cfg['jobs']} worker processes; paper: {PAPER_MACHINE}. Wall time is the "
        "optimizer's own (`PlanResult.wall_time`). Time and evaluations to the rule are over "
        "the runs that reached it; the mean over every run counts a miss with its full-budget "
        "time (a lower bound, marked ≥). Headline: the ratios and the evaluation counts.",
        "",
        f"## Time to T < {stop} s",
        "",
        *_stop_table(data),
    ]
    runs = cfg["runs"]
    lines += ["## Every run (wall time [s]; * = stop rule not met within the caps)", ""]
    rows = []
    for setup in setups:
        for m in data["stop_rule"][setup]:
            recs = [r for r in data["runs"] if r["kind"] == "stop" and r["setup"] == setup
                    and r["method"] == m]
            cells = [C.fmt(r["wall_time"], 3) + ("" if r["reached"] else "*") for r in recs]
            rows.append([setup, m.upper(), *cells])
    lines.append(C.markdown_table(
        ["set-up", "method", *[f"run {i + 1}" for i in range(runs)]], rows, "ll" + "r" * runs
    ))
    lines += ["", "## Ratios of mean wall time over every run (here vs. paper)", ""]
    rows = []
    for a, b in data["ratio_pairs"]:
        here = [C.fmt_sig(data["ratios"][s].get(f"{a}/{b}")) for s in setups]
        paper = C.ratio(PAPER_MEAN_TIME.get(a), PAPER_MEAN_TIME.get(b))
        rows.append([f"{a.upper()} / {b.upper()}", *here, C.fmt(paper, 3)])
    lines.append(C.markdown_table(["ratio", *setups, "the paper's Table V"], rows))
    lines += ["", "**Ordering** (mean wall time):", ""]
    for setup in setups:
        lines.append(_verdict_line(setup, data["ordering"][setup], data["stop_rule"][setup]))
    lines.append("")
    if data.get("budget"):
        lines += [
            f"## Final total time after a fixed budget of {cfg['budget']} evaluations "
            f"(seeds 1..{runs})",
            "",
        ]
        rows = []
        for setup in setups:
            for m, s in data["budget"][setup].items():
                rows.append([
                    setup, m.upper(), C.fmt(s["median_time"], 5), C.fmt(s["best_time"], 5),
                    C.fmt(s["worst_time"], 5),
                    C.fmt(100.0 * (s["median_time"] / cfg["optimum"] - 1.0), 3)
                    if cfg["optimum"] else "-",
                    f"{s['feasible']}/{s['runs']}", C.fmt(s["median_evals"], 0),
                    C.fmt(s["mean_wall"], 2),
                ])
        lines.append(C.markdown_table(
            ["set-up", "method", "median T [s]", "best T [s]", "worst T [s]",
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
    setups = cfg["setups"]

    def pick(kind: str, setup: str, m: str) -> list[dict[str, Any]]:
        return sorted(
            (r for r in runs if r["kind"] == kind and r["setup"] == setup and r["method"] == m),
            key=lambda r: r["seed"],
        )

    methods = cfg["methods"]
    stop_rule = {s: {m: _summarise_stop(pick("stop", s, m)) for m in methods[s]}
                 for s in setups}
    budget = {} if cfg["budget"] is None else {
        s: {m: _summarise_budget(pick("budget", s, m)) for m in methods[s]} for s in setups
    }
    every = sorted({m for s in setups for m in methods[s]}, key=C.methods_to_run().index)
    pairs = ratio_pairs(every, cfg["default_method"])
    ratios: dict[str, Any] = {}
    for s in setups:
        st = stop_rule[s]
        ratios[s] = {f"{a}/{b}": C.ratio(st[a]["mean_wall"], st[b]["mean_wall"])
                     for a, b in pairs if a in st and b in st}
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
        "ordering": {s: _ordering(stop_rule[s], "mean_wall") for s in setups},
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
    for m in args.methods or ():
        if m not in planner.METHODS:
            raise SystemExit(f"unknown method {m!r}; hstraj.planner.METHODS = {planner.METHODS}")
    methods = {s: setup_methods(s, args.methods) for s in args.setups}
    seeds = list(range(1, args.runs + 1))
    base = {
        "q_via": cd.q_via, "limits": cd.limits, "case_name": cd.case.name, "quiet": args.quiet,
        "max_iter": args.max_iter,
    }
    tasks: list[dict[str, Any]] = []
    # Seed-major order spreads every method's runs over the whole session (fair under load).
    for seed in seeds:
        for setup in args.setups:
            for m in methods[setup]:
                tasks.append({**base, "kind": "stop", "setup": setup, "method": m,
                              "seed": seed, "max_evals": args.max_evals, "stop_below": stop})
                if args.budget is not None and not args.no_budget_runs:
                    tasks.append({**base, "kind": "budget", "setup": setup, "method": m,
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
            "max_iter": args.max_iter,
            "budget": None if args.no_budget_runs else args.budget,
            "setups": list(args.setups),
            "setup_definitions": {s: SETUPS[s] for s in args.setups},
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
