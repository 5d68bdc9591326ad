"""Table V's harmony-search runs, before and after a change: two checkouts, interleaved.

Runs the stop-rule runs of `table_v.py` (QH165 quintic, stop once T < 6.38 s, caps 30 000
evaluations and NI = 10 000 improvisations, a callback as table_v passes one) for HS and NHS
under the paper preset and HS, IHS and NHS with hstraj's defaults, for seeds 1..N, each run
in a fresh interpreter, alternating the two checkouts (A then B, B then A, ...) so that both
see the same load on a shared machine. Reports per method the mean optimizer wall time
(`PlanResult.wall_time`) and CPU time of A and B, their ratios, and whether B reached the
same total time with the same evaluations as A for each seed.

    .venv/bin/python benchmarks/table_v_ab.py --before ../wt-before --runs 4   # ~5 min

Writes ``table_v_ab.json`` and ``table_v_ab.md`` into ``--out`` (default benchmarks/results).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import write_results  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = (("paper", "hs"), ("paper", "nhs"), ("hstraj", "nhs"), ("hstraj", "ihs"),
           ("hstraj", "hs"))
RUN = r"""
import json, sys, time, hstraj
method, seed, preset = sys.argv[1], int(sys.argv[2]), (None if sys.argv[3] == "-" else sys.argv[3])
case = hstraj.bundled_case_path()
hstraj.plan(case, spline="quintic", method="hs", seed=1, max_evals=100)  # compile or load
cpu = time.process_time()
r = hstraj.plan(case, spline="quintic", method=method, seed=seed, preset=preset,
                stop_below=6.38, max_evals=30000, max_iter=10000, callback=lambda state: None)
print(json.dumps({"wall": r.wall_time, "cpu": time.process_time() - cpu, "T": r.total_time,
                  "evaluations": r.evaluations}))
"""


def one(root: Path, method: str, seed: int, setup: str) -> dict[str, Any]:
    env = dict(os.environ, PYTHONPATH=str(root))
    preset = "paper" if setup == "paper" else "-"
    proc = subprocess.run([sys.executable, "-c", RUN, method, str(seed), preset], env=env,
                          cwd=root, capture_output=True, text=True, check=False)
    if proc.returncode:
        raise SystemExit(f"run failed under {root}:\n{proc.stderr}")
    out: dict[str, Any] = json.loads(proc.stdout.strip().splitlines()[-1])
    return out


def markdown(record: dict[str, Any]) -> str:
    lines = [
        "# Table V's harmony searches, before (A) and after (B)",
        "",
        f"A = `{record['before']}`, B = `{record['after']}`; seeds 1..{record['runs']}, each "
        "run in a fresh interpreter, A and B alternating; QH165 quintic, stop once T < 6.38 s, "
        "caps 30 000 evaluations and NI = 10 000. Optimizer wall time (`PlanResult.wall_time`) "
        "and CPU time of the plan, means over the seeds.",
        "",
        "| set-up | method | A wall [s] | B wall [s] | wall A / B | CPU A / B | same T | "
        "same evaluations |",
        "|:---|:---|---:|---:|---:|---:|---:|---:|",
    ]
    for row in record["summary"]:
        lines.append(
            f"| {row['setup']} | {row['method']} | {row['a_wall']:.3f} | {row['b_wall']:.3f} | "
            f"{row['wall_ratio']:.1f}x | {row['cpu_ratio']:.1f}x | {row['same_T']}/{row['n']} | "
            f"{row['same_evaluations']}/{row['n']} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--before", type=Path, required=True, help="checkout A (before)")
    parser.add_argument("--after", type=Path, default=ROOT, help="checkout B (default: this)")
    parser.add_argument("--runs", type=int, default=4, help="seeds 1..runs")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    args = parser.parse_args(argv)
    roots = {"a": args.before.resolve(), "b": args.after.resolve()}
    runs = []
    for i, (setup, method) in enumerate(CONFIGS):
        for seed in range(1, args.runs + 1):
            rec: dict[str, Any] = {"setup": setup, "method": method, "seed": seed}
            for who in ("a", "b") if (seed + i) % 2 else ("b", "a"):
                rec[who] = one(roots[who], method, seed, setup)
            runs.append(rec)
            print(setup, method, seed, {w: round(rec[w]["wall"], 3) for w in roots}, flush=True)
    summary = []
    for setup, method in CONFIGS:
        rs = [r for r in runs if r["setup"] == setup and r["method"] == method]
        mean = {f"{w}_{k}": sum(r[w][k] for r in rs) / len(rs) for w in roots
                for k in ("wall", "cpu")}
        summary.append({
            "setup": setup, "method": method, "n": len(rs), **mean,
            "wall_ratio": mean["a_wall"] / mean["b_wall"],
            "cpu_ratio": mean["a_cpu"] / mean["b_cpu"],
            "same_T": sum(abs(r["a"]["T"] - r["b"]["T"]) <= 1e-9 * r["a"]["T"] for r in rs),
            "same_evaluations": sum(r["a"]["evaluations"] == r["b"]["evaluations"] for r in rs),
        })
    record = {"before": str(roots["a"]), "after": str(roots["b"]), "runs": args.runs,
              "load_average_at_end": list(os.getloadavg()), "summary": summary, "every_run": runs}
    write_results(record, markdown(record), args.out, "table_v_ab", quiet=False)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
