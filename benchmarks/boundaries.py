"""Long paths that tsqp's sparse SQP did not cover before: moving ends, end-knot cubic (#15).

Until issue 15's last part, tsqp's sparse SQP ran only rest to rest on the quintic and the
paper's cubic. A non-zero boundary (end velocities, and accelerations for the quintic) fell
back to the paper's SQP (SLSQP from {2.0, ...} with finite-difference Jacobians), and the
end-knot cubic (``spline="cubic"``, two extra knots) ran SLSQP on dense finite differences.
This script plans random UR5-like walks (``reference_long_paths.random_walk``, the scale
benchmark's limits) at each size with both, side by side in one run:

- ``old``: what `hstraj.solve(problem, "tsqp")` ran before: for a moving boundary the
  paper's SQP exactly as `hstraj.methods._run_sqp` calls it; for the end-knot cubic
  `time_scaled_sqp` with `tsqp.sparse_eligible` answering False (its dense route);
- ``new``: `time_scaled_sqp` of this tree.

Forms: ``quintic-moving`` (non-zero end velocities and accelerations, up to 30 % of the
limits), ``cubic-paper-moving`` (end velocities), ``cubic`` (the end-knot cubic, rest to
rest). Per run: optimizer wall time, iterations, the total time T, the exact verdict (the
spline built afresh, `hstraj.timing.verdict`) and T / T_old - 1. Writes
``results/boundaries.json`` and ``results/boundaries.md``.

    .venv/bin/python benchmarks/boundaries.py                          # ~10 min
    .venv/bin/python benchmarks/boundaries.py --sizes 12 --quiet       # smoke
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any
from unittest import mock

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _common as C  # noqa: E402
from reference_long_paths import LIMITS_DEG, SEED, random_walk  # noqa: E402

import hstraj.optimize.tsqp as tsqp  # noqa: E402
from hstraj.methods import DEFAULT_MAX_EVALS, PAPER_SQP_START  # noqa: E402
from hstraj.optimize.sqp import SQPOptions, sqp  # noqa: E402
from hstraj.spline.piecewise import interpolate  # noqa: E402
from hstraj.timing.limits import Boundary, Limits  # noqa: E402
from hstraj.timing.problem import TimingProblem  # noqa: E402
from hstraj.timing.verdict import spline_segments, verdict  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
#: form -> (degree, extra knots, moving ends)
FORMS = {"quintic-moving": (5, False, True), "cubic-paper-moving": (3, False, True),
         "cubic": (3, True, False)}


def _problem(form: str, n_via: int, limits: Limits) -> TimingProblem:
    degree, extra, moving = FORMS[form]
    q = random_walk(n_via, SEED + n_via)
    boundary = None
    if moving:
        rng = np.random.default_rng(SEED + n_via)
        n = q.shape[1]
        v0, v1 = rng.uniform(-0.3, 0.3, (2, n)) * limits.velocity
        a0, a1 = (rng.uniform(-0.3, 0.3, (2, n)) * limits.acceleration if degree == 5
                  else np.zeros((2, n)))
        boundary = Boundary(v0, v1, a0, a1)
    mode = "penalty" if moving else "scaled"
    return TimingProblem(q, limits, degree, boundary, limit_mode=mode, extra_knots=extra)


def _stopper(time_limit: float) -> Any:
    deadline = time.perf_counter() + time_limit

    def stop(_: Any) -> None:
        if time.perf_counter() > deadline:
            raise StopIteration

    return stop


def _old(problem: TimingProblem, time_limit: float) -> Any:
    """What `hstraj.solve(problem, "tsqp")` ran before this change."""
    stop = _stopper(time_limit)
    if not problem.rest_to_rest:  # methods._run_tsqp -> _run_sqp, as it was
        start = np.clip(np.full(problem.n_vars, PAPER_SQP_START), problem.lower, problem.upper)
        return sqp(lambda x: float(np.sum(x)), start, problem.bounds,
                   constraints=problem.constraints, jac=lambda x: np.ones_like(x),
                   max_evals=DEFAULT_MAX_EVALS, callback=stop, options=SQPOptions())
    with mock.patch.object(tsqp, "sparse_eligible", lambda _: False):
        return tsqp.time_scaled_sqp(problem, max_evals=DEFAULT_MAX_EVALS, callback=stop)


def _new(problem: TimingProblem, time_limit: float) -> Any:
    return tsqp.time_scaled_sqp(problem, max_evals=DEFAULT_MAX_EVALS,
                                callback=_stopper(time_limit))


def _checked(problem: TimingProblem, opt: Any, wall: float) -> dict[str, Any]:
    dt = np.asarray(opt.x, dtype=float)
    spline = interpolate(problem.q_via, dt, problem.degree, problem.boundary,
                         extra_knots=problem.extra_knots)
    check = verdict(problem.constraint_list, spline_segments(spline))
    # tsqp stopped by its budget or time limit does not count its iterations (nit 0): None.
    stopped = "used up" in str(opt.message) or "stopped" in str(opt.message)
    nit = int(opt.nit) if opt.nit or not stopped else None
    return {"wall_time": wall, "nit": nit, "nfev": int(opt.nfev),
            "total_time": float(spline.duration), "feasible": bool(check.feasible),
            "message": str(opt.message)}


def _it(run: dict[str, Any]) -> str:
    return "-" if run["nit"] is None else str(run["nit"])


def _markdown(data: dict[str, Any]) -> str:
    rows = []
    for r in data["runs"]:
        o, n = r["old"], r["new"]
        rows.append([
            r["n_via"], r["form"], C.fmt(o["wall_time"], 2), _it(o), C.fmt(o["total_time"], 6),
            "yes" if o["feasible"] else "NO", C.fmt(n["wall_time"], 2), _it(n),
            C.fmt(n["total_time"], 6), "yes" if n["feasible"] else "NO",
            f"{o['wall_time'] / n['wall_time']:.1f}",
            f"{n['total_time'] / o['total_time'] - 1:+.1e}", o["message"], n["message"],
        ])
    head = ["via points", "form", "old [s]", "old it", "old T [s]", "old feasible", "new [s]",
            "new it", "new T [s]", "new feasible", "old / new time", "T_new / T_old - 1",
            "old message", "new message"]
    return ("# tsqp's sparse SQP on moving ends and the end-knot cubic "
            "(`benchmarks/boundaries.py`)\n\n"
            f"Each run stopped after {data['time_limit']:g} s or {DEFAULT_MAX_EVALS} "
            "evaluations; old and new side by side in one run.\n\n"
            + C.markdown_table(head, rows, "rlrrrlrrrlrrll") + "\n")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="50,200,500")
    ap.add_argument("--forms", default=",".join(FORMS))
    ap.add_argument("--time-limit", type=float, default=120.0, help="per run [s]")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    limits = Limits(*(np.radians([v] * 6) for v in LIMITS_DEG))
    data: dict[str, Any] = {"description": __doc__.splitlines()[0],
                            "machine": C.machine_info(1), "time_limit": args.time_limit,
                            "runs": []}
    for n_via in map(int, args.sizes.split(",")):
        for form in args.forms.split(","):
            row: dict[str, Any] = {"n_via": n_via, "form": form}
            for side, run in (("old", _old), ("new", _new)):
                problem = _problem(form, n_via, limits)
                problem.segment_ratios(problem.lower[None, :])  # compiled outside the clock
                t0 = time.perf_counter()
                opt = run(problem, args.time_limit)
                row[side] = _checked(problem, opt, time.perf_counter() - t0)
            data["runs"].append(row)
            if not args.quiet:
                o, n = row["old"], row["new"]
                print(f"{n_via:5d} {form:20s} old {o['wall_time']:7.2f} s it {_it(o):>4s} "
                      f"T {o['total_time']:.6f} | new {n['wall_time']:6.2f} s it {_it(n):>3s} "
                      f"T {n['total_time']:.6f} ({n['total_time'] / o['total_time'] - 1:+.1e})",
                      flush=True)
    C.write_results(data, _markdown(data), args.out, "boundaries", quiet=args.quiet)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
