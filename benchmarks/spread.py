"""How much tsqp's time varies from one long random path to another (issue 15).

`scale.py` times one random walk per size; a user's paths differ, and a solver whose time
depends on luck must say so. This script plans ``--seeds`` random UR5-like walks
(``reference_long_paths.random_walk``, seeds 1..N, the scale benchmark's limits) at each
size, both splines, with tsqp of this tree and, side by side in the same run, tsqp of git
revision ``--previous`` (``scale._previous``: exported with ``git archive``, a child
process). Per run: optimizer wall time, iterations (this tree), the total time, the exact
verdict, and the relative difference of the two totals. Writes ``results/spread.json`` and
``results/spread.md``.

    .venv/bin/python benchmarks/spread.py                                # ~15 min
    .venv/bin/python benchmarks/spread.py --sizes 30 --seeds 2 --quiet   # smoke
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _common as C  # noqa: E402
import scale  # noqa: E402
from reference_long_paths import LIMITS_DEG, random_walk  # noqa: E402

from hstraj.optimize.tsqp import time_scaled_sqp  # noqa: E402
from hstraj.timing.limits import Limits  # noqa: E402
from hstraj.timing.problem import TimingProblem  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _tsqp(q: np.ndarray, degree: int, limits: Limits, time_limit: float) -> dict[str, Any]:
    problem = TimingProblem(q, limits, degree)
    t0 = time.perf_counter()
    deadline = t0 + time_limit

    def stop(_: Any) -> None:
        if time.perf_counter() > deadline:
            raise StopIteration

    res = time_scaled_sqp(problem, callback=stop)
    return {"wall_time": time.perf_counter() - t0, "nit": int(res.nit), "x": res.x,
            "message": str(res.message)}


def _markdown(data: dict[str, Any]) -> str:
    rows = []
    for r in data["runs"]:
        prev = r.get("previous")
        rows.append([
            r["n_via"], r["spline"], r["seed"], C.fmt(r["wall_time"], 2), r["nit"],
            C.fmt(r["total_time"], 6), "yes" if r["feasible"] else "NO",
            "-" if prev is None else (C.fmt(prev["wall_time"], 2) if prev["feasible"]
                                      else prev["message"]),
            "-" if prev is None or not prev["feasible"]
            else f"{r['total_time'] / prev['total_time'] - 1:+.1e}",
            r["message"],
        ])
    head = ["via points", "spline", "seed", "tsqp [s]", "iterations", "T [s]", "feasible",
            f"previous ({data.get('previous', '-')}) [s]", "T / previous - 1", "tsqp's message"]
    summary = [f"- {s}" for s in data["summary"]]
    return ("# Spread over random long paths (`benchmarks/spread.py`)\n\n"
            f"tsqp and the previous default stopped after {data['time_limit']:g} s.\n\n"
            + "\n".join(summary) + "\n\n" + C.markdown_table(head, rows, "rlrrrrlrrl") + "\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="300,1000")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--splines", default="quintic,cubic")
    ap.add_argument("--previous", default="4174d4c", help="git revision; '' for none")
    ap.add_argument("--previous-sizes", default="300", help="sizes the previous one runs at")
    ap.add_argument("--time-limit", type=float, default=120.0, help="per run [s]")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args()
    limits = Limits(*(np.radians([v] * 6) for v in LIMITS_DEG))
    prev_sizes = {int(s) for s in args.previous_sizes.split(",") if s}
    data: dict[str, Any] = {"description": __doc__.splitlines()[0],
                            "machine": C.machine_info(1), "time_limit": args.time_limit,
                            "runs": []}
    with tempfile.TemporaryDirectory(prefix="spread-previous-") as tmp:
        if args.previous:
            tree = C.export_revision(args.previous, Path(tmp))
            data["previous"] = args.previous
        for n_via in map(int, args.sizes.split(",")):
            for seed in range(1, args.seeds + 1):
                q = random_walk(n_via, seed)
                for spline in args.splines.split(","):
                    degree = 5 if spline == "quintic" else 3
                    run = _tsqp(q, degree, limits, args.time_limit)
                    check = C.exact_check(q, run.pop("x"), degree, limits)
                    row = {"n_via": n_via, "seed": seed, "spline": spline, **run,
                           "total_time": check["total_time"], "feasible": check["feasible"]}
                    if args.previous and n_via in prev_sizes:
                        opt = scale._previous(q, degree, limits, tree, 10**9,
                                              args.time_limit)
                        pc = (C.exact_check(q, opt.x, degree, limits) if opt.x is not None
                              else {"total_time": math.nan, "feasible": False})
                        row["previous"] = {"wall_time": opt.wall_time,
                                           "total_time": pc["total_time"],
                                           "feasible": pc["feasible"],
                                           "message": str(opt.message)}
                    data["runs"].append(row)
                    if not args.quiet:
                        print(f"{n_via:5d} {spline:8s} seed {seed} {row['wall_time']:7.2f} s "
                              f"it {row['nit']:4d} T {row['total_time']:.6f} "
                              f"prev {row.get('previous', {}).get('wall_time', float('nan')):7.2f}"
                              f" s {row['message']}", flush=True)
    data["summary"] = _summary(data["runs"])
    C.write_results(data, _markdown(data), args.out, "spread", quiet=args.quiet)


def _summary(runs: list[dict[str, Any]]) -> list[str]:
    """Per size and spline: the median and largest time, and the ratio to the previous."""
    out = []
    for key in sorted({(r["n_via"], r["spline"]) for r in runs}):
        sel = [r for r in runs if (r["n_via"], r["spline"]) == key]
        t = np.array([r["wall_time"] for r in sel])
        line = (f"{key[0]} via points, {key[1]}: tsqp median {np.median(t):.2f} s, largest "
                f"{t.max():.2f} s over {len(sel)} paths, all feasible: "
                f"{all(r['feasible'] for r in sel)}")
        prev = [r for r in sel if "previous" in r]
        ran = [r for r in prev if r["previous"]["feasible"]]
        if ran:
            p = np.array([r["previous"]["wall_time"] for r in ran])
            gaps = [r["total_time"] / r["previous"]["total_time"] - 1 for r in ran]
            line += (f"; previous median {np.median(p):.2f} s, largest {p.max():.2f} s; "
                     f"T / previous - 1 from {min(gaps):+.1e} to {max(gaps):+.1e}")
        if len(ran) < len(prev):
            line += f"; the previous version crashed or failed on {len(prev) - len(ran)}"
        out.append(line)
    return out


if __name__ == "__main__":
    main()
