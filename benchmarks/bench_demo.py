"""How long ``hstraj demo`` takes, cold, before and after a change, side by side.

Each run is a fresh Python process (``python -m hstraj demo --out TMP --quiet``): imports,
robot loading, IK, two plans, the files, the plots and the HTML, as a user runs it. The
operating system's file cache is warm after the first run (the first run of each tree is
not counted: ``--warmup``). "Before" is a git revision exported with ``git archive`` into a
temporary folder and put first on ``PYTHONPATH``; "after" is this tree. Runs alternate
before / after so that both see the same machine load; the table gives wall and CPU time
(user + system of the child, less sensitive to other processes) and their ratios.

    .venv/bin/python benchmarks/bench_demo.py --before 7a4e633 --runs 5
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import (
    export_revision,
    fmt,
    machine_info,
    markdown_table,
    median,
    positive_int,
    ratio,
    write_results,
)

ROOT = Path(__file__).resolve().parents[1]


def run_demo(tree: Path, extra: list[str]) -> dict[str, float]:
    """One cold ``hstraj demo`` with ``tree`` first on the path: wall and CPU seconds."""
    env = dict(os.environ, PYTHONPATH=str(tree), MPLBACKEND="Agg")
    with tempfile.TemporaryDirectory(prefix="bench-demo-") as out:
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        proc = subprocess.run(
            [sys.executable, "-m", "hstraj", "demo", "--out", out, "--quiet", *extra],
            env=env, capture_output=True, text=True, cwd=out,
        )
        wall = time.perf_counter() - start
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"hstraj demo failed in {tree}: {proc.stderr.strip()[-500:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall": wall, "cpu": cpu}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", default="main", help="git revision to compare against")
    parser.add_argument("--runs", type=positive_int, default=5, help="timed runs per tree")
    parser.add_argument("--warmup", type=int, default=1, help="untimed first runs per tree")
    parser.add_argument("--before-args", default="", help="extra demo arguments, before")
    parser.add_argument("--after-args", default="", help="extra demo arguments, after")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv)
    trees: dict[str, tuple[Path, list[str]]] = {}
    with tempfile.TemporaryDirectory(prefix="bench-demo-tree-") as tmp:
        trees["before"] = (export_revision(args.before, Path(tmp)), args.before_args.split())
        trees["after"] = (ROOT, args.after_args.split())
        runs: dict[str, list[dict[str, float]]] = {"before": [], "after": []}
        for i in range(args.warmup + args.runs):
            for name, (tree, extra) in trees.items():
                sample = run_demo(tree, extra)
                if i >= args.warmup:
                    runs[name].append(sample)
                if not args.quiet:
                    print(f"run {i} {name}: wall {sample['wall']:.2f} s, cpu "
                          f"{sample['cpu']:.2f} s", file=sys.stderr)
    stats: dict[str, Any] = {}
    for name, samples in runs.items():
        stats[name] = {
            key: {"median": median(s[key] for s in samples),
                  "min": min(s[key] for s in samples)}
            for key in ("wall", "cpu")
        }
    rows = []
    for key, label in (("wall", "wall time"), ("cpu", "CPU time (user + sys)")):
        b, a = stats["before"][key], stats["after"][key]
        rows.append([label, fmt(b["median"], 2, unit=" s"), fmt(b["min"], 2, unit=" s"),
                     fmt(a["median"], 2, unit=" s"), fmt(a["min"], 2, unit=" s"),
                     fmt(ratio(b["median"], a["median"]), 2, unit="x")])
    markdown = (
        f"# `hstraj demo`, cold process: before ({args.before}) and after\n\n"
        f"{args.runs} timed runs each after {args.warmup} warm-up, alternating.\n\n"
        + markdown_table(["", "before median", "before min", "after median", "after min",
                          "speed-up (median)"], rows, "lrrrrr")
    )
    data = {"before": args.before, "before_args": args.before_args,
            "after_args": args.after_args, "runs": runs, "stats": stats,
            "machine": machine_info(1)}
    write_results(data, markdown, args.out, "demo", args.quiet)
    return 0


if __name__ == "__main__":
    sys.exit(main())
