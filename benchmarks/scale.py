"""How the timing optimizers scale with the number of via points (issue 15).

Random UR5-like joint walks (``benchmarks/reference_long_paths.random_walk``: 6 joints,
limits 180 deg/s, 300 deg/s^2, 1500 deg/s^3) of 6, 20, 50, 100, 200, 500 and 1000 via points,
quintic (rest to rest) and the paper's clamped cubic; the 20..200 paths are the ones of the
independent reference (``results/long_path_reference.json``). Side by side, in one run:

- ``tsqp``: hstraj's default (`hstraj.optimize.tsqp.time_scaled_sqp`, this tree);
- ``tsqp_previous``: tsqp at git revision ``--previous`` (default 4174d4c, the last before
  the sparse SQP: a trust-region sequential LP plus a Newton step of the equality QP on its
  active rows), exported with ``git archive`` and run in a child process
  (``_previous_tsqp.py``), with tsqp's time limit;
- ``tsqp_before``: tsqp as it was before issue 15 (dense SLSQP, forward-difference Jacobians
  of m + 1 candidates, the cache fixed), copied below (`_before_tsqp`);
- ``slsqp_segments``: plain scipy SLSQP on the per-segment ratios (hstraj's evaluator), with
  scipy's own finite differences, started from the time-scaled Eq. (14) shape;
- ``sqp`` and ``nhs`` (the paper's baselines through `hstraj.planner.plan_joints`), at the
  sizes given by ``--paper-sizes`` only (their 20 000-evaluation budget; they do not approach
  the optimum there, which is the point of running them).

Every run of a peer has a wall-time limit (``--time-limit``, default 20 s; tsqp's is
``--tsqp-time-limit``, 120 s) and every run the 20 000-evaluation budget: a run stopped by
either keeps its best feasible timing and is marked. sqp and nhs run on the quintic only.
Per run: optimizer wall time, evaluations, total
time, the exact verdict (`_common.exact_check`), and the gap to the reference (20..200 via
points) or to the best total of the run's methods (marked "best"). Writes
``results/scale.json``, ``results/scale.md`` and the log-log plot ``docs/scale.png``.

    .venv/bin/python benchmarks/scale.py                  # ~30 min on the shared box
    .venv/bin/python benchmarks/scale.py --sizes 6,20 --degrees quintic --quiet   # smoke
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import OptimizeResult, minimize

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _common as C  # noqa: E402
from reference_long_paths import FORMS, LIMITS_DEG, SEED, random_walk  # noqa: E402

from hstraj.optimize.tsqp import saturate, time_scaled_sqp  # noqa: E402
from hstraj.planner import plan_joints  # noqa: E402
from hstraj.timing.limits import Limits  # noqa: E402
from hstraj.timing.problem import SCALE_MARGIN, TimingProblem  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "benchmarks" / "results" / "long_path_reference.json"
SIZES = (6, 20, 50, 100, 200, 500, 1000)
SPLINES = {"quintic": "quintic", "cubic_clamped": "cubic"}


class _TimeLimit(Exception):
    pass


# ------------------------------------------------------------------------------------------
# tsqp before issue 15 (commit 4e0d70f, the cache fix included), trimmed to what runs.
# ------------------------------------------------------------------------------------------
class _BeforeTracker:
    def __init__(self, problem: TimingProblem, max_evals: int, deadline: float) -> None:
        self.problem, self.max_evals, self.deadline = problem, max_evals, deadline
        self.nfev, self.best_x, self.best_f = 0, None, np.inf
        self._cache: dict[bytes, np.ndarray] = {}

    def _evaluate(self, dt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.nfev + dt.shape[0] > self.max_evals or time.perf_counter() > self.deadline:
            raise _TimeLimit
        r, excess = self.problem.segment_ratios(dt)
        self.nfev += dt.shape[0]
        s = r.max(axis=1) * (1.0 + SCALE_MARGIN)
        ok = excess <= 0.0
        if np.any(ok):
            totals = np.where(ok, dt.sum(axis=1) * np.where(s > 0, s, 1.0), np.inf)
            k = int(np.argmin(totals))
            if totals[k] < self.best_f:
                self.best_f, self.best_x = float(totals[k]), dt[k] * s[k]
        g = np.concatenate([1.0 - r, -excess[:, None]], axis=1)
        if len(self._cache) + dt.shape[0] > 4096:
            self._cache.clear()
        for row, gi in zip(dt, g, strict=True):
            self._cache[row.tobytes()] = gi
        return r, g

    def constraints(self, x: np.ndarray) -> np.ndarray:
        cached = self._cache.get(x.tobytes())
        return cached if cached is not None else self._evaluate(x[None, :])[1][0]

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        m = x.shape[0]
        h = 1e-7 * np.maximum(1.0, np.abs(x))
        g = self._evaluate(np.vstack([x, x + np.diag(h)]))[1]
        return np.asarray(((g[1:] - g[0]) / h[:, None]).T.reshape(-1, m))


def _before_tsqp(problem: TimingProblem, max_evals: int, time_limit: float) -> OptimizeResult:
    tr = _BeforeTracker(problem, max_evals, time.perf_counter() + time_limit)
    message = "converged"
    try:
        start = saturate(lambda x: tr._evaluate(x)[0], problem.lower)
        start = np.clip(tr.best_x if tr.best_x is not None else start, problem.lower,
                        problem.upper)
        res = minimize(lambda x: float(np.sum(x)), start, jac=lambda x: np.ones_like(x),
                       bounds=problem.bounds, method="SLSQP",
                       constraints=[{"type": "ineq", "fun": tr.constraints,
                                     "jac": tr.jacobian}],
                       options={"maxiter": 200, "ftol": 1e-12})
        tr._evaluate(np.asarray(res.x, dtype=float)[None, :])
        message = f"SLSQP: {res.message}"
    except _TimeLimit:
        message = "budget or time limit"
    return OptimizeResult(x=tr.best_x, fun=tr.best_f, nfev=tr.nfev, message=message)


# ------------------------------------------------------------------------------------------
# Plain per-segment SLSQP (scipy's finite differences).
# ------------------------------------------------------------------------------------------
def _slsqp_segments(problem: TimingProblem, max_evals: int, time_limit: float) -> OptimizeResult:
    deadline = time.perf_counter() + time_limit
    state: dict[str, Any] = {"nfev": 0, "best_f": np.inf, "best_x": None}

    def cons(x: np.ndarray) -> np.ndarray:
        if state["nfev"] >= max_evals or time.perf_counter() > deadline:
            raise _TimeLimit
        r, excess = problem.segment_ratios(x[None, :])
        state["nfev"] += 1
        s = float(r.max()) * (1 + SCALE_MARGIN)
        if excess[0] <= 0 and x.sum() * s < state["best_f"]:
            state["best_f"], state["best_x"] = float(x.sum() * s), x * s
        return np.concatenate([1.0 - r[0], -excess])

    r0 = float(problem.segment_ratios(problem.lower[None, :])[0].max())
    start = problem.lower * (r0 if r0 > 0 else 1.0)
    message = "converged"
    try:
        res = minimize(np.sum, start, jac=np.ones_like, method="SLSQP", bounds=problem.bounds,
                       constraints=[{"type": "ineq", "fun": cons}],
                       options={"maxiter": 200, "ftol": 1e-12})
        cons(np.asarray(res.x, dtype=float))
        message = f"SLSQP: {res.message}"
    except _TimeLimit:
        message = "budget or time limit"
    return OptimizeResult(x=state["best_x"], fun=state["best_f"], nfev=state["nfev"],
                          message=message)


# ------------------------------------------------------------------------------------------
def _run(method: str, q: np.ndarray, spline: str, limits: Limits, args: argparse.Namespace
         ) -> dict[str, Any]:
    degree = 5 if spline == "quintic" else 3
    t0 = time.perf_counter()
    if method in ("sqp", "nhs"):
        deadline = t0 + args.time_limit

        def stop(_: Any) -> None:
            if time.perf_counter() > deadline:
                raise StopIteration

        res = plan_joints(q, limits, spline=spline, method=method, seed=1, callback=stop,
                          max_evals=args.max_evals)
        wall, dt, nfev, msg = res.wall_time, res.intervals, res.evaluations, res.message
    else:
        problem = TimingProblem(q, limits, degree)
        t0 = time.perf_counter()
        if method == "tsqp":
            deadline = t0 + args.tsqp_time_limit

            def stop_tsqp(_: Any) -> None:
                if time.perf_counter() > deadline:
                    raise StopIteration

            opt = time_scaled_sqp(problem, max_evals=args.max_evals, callback=stop_tsqp)
            nfev = int(opt.nfev)  # candidates and Jacobians
        elif method == "tsqp_previous":
            opt = _previous(q, degree, limits, args.previous_tree, args.max_evals,
                            args.tsqp_time_limit)
            nfev = int(opt.nfev)
        elif method == "tsqp_before":
            opt = _before_tsqp(problem, args.max_evals, args.time_limit)
            nfev = int(opt.nfev)
        else:
            opt = _slsqp_segments(problem, args.max_evals, args.time_limit)
            nfev = int(opt.nfev)
        wall = opt.wall_time if method == "tsqp_previous" else time.perf_counter() - t0
        dt, msg = opt.x, str(opt.message)
    check = C.exact_check(q, dt, degree, limits) if dt is not None else {"feasible": False}
    return {
        "method": method, "wall_time": wall, "evaluations": nfev,
        "total_time": check.get("total_time"), "feasible": bool(check.get("feasible")),
        "time_limited": "time limit" in msg.lower() or "callback" in msg.lower(),
        "message": msg,
    }


def _previous(q: np.ndarray, degree: int, limits: Limits, tree: Path, max_evals: int,
              time_limit: float) -> OptimizeResult:
    """tsqp of the revision exported into ``tree``, in a child process."""
    job = {"q": q.tolist(), "degree": degree, "max_evals": max_evals, "time_limit": time_limit,
           "limits": [np.asarray(v).tolist() for v in (limits.velocity, limits.acceleration,
                                                       limits.jerk)]}
    env = dict(os.environ, PYTHONPATH=str(tree))
    proc = subprocess.run([sys.executable, str(Path(__file__).with_name("_previous_tsqp.py"))],
                          input=json.dumps(job), capture_output=True, text=True, env=env,
                          check=False, cwd=tree)
    if proc.returncode != 0:  # the previous code crashed: say so, keep the run going
        why = (f"signal {-proc.returncode}" if proc.returncode < 0
               else (proc.stderr.strip().splitlines() or ["?"])[-1])
        return OptimizeResult(x=None, nfev=0, message=f"crashed ({why})", wall_time=math.nan)
    # The answer is the last thing printed; anything before it (BLAS's "On entry to DGEMV
    # parameter number 2 had an illegal value", seen from 4174d4c's Newton step) is noted.
    start = proc.stdout.rfind('{"x"')
    out = json.loads(proc.stdout[start:])
    noise = proc.stdout[:start].strip().splitlines()
    message = out["message"] + (f" (printed {len(noise)} lines: {noise[0].strip()!r})"
                                if noise else "")
    return OptimizeResult(x=np.asarray(out["x"]), nfev=out["nfev"], message=message,
                          wall_time=out["wall_time"])


def _plot(data: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ax, form in zip(axes, data["forms"], strict=False):
        for method in data["methods"]:
            pts = [(r["n_via"], r["wall_time"]) for r in data["runs"]
                   if r["form"] == form and r["method"] == method]
            if pts:
                n, t = zip(*sorted(pts), strict=True)
                ax.loglog(n, t, "o-", label=method)
        n = np.array([20, 200])
        ax.loglog(n, 0.05 * (n / 20) ** 1.5, "k:", label="m^1.5")
        ax.set_title(f"{form}")
        ax.set_xlabel("via points")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("optimizer wall time [s]")
    axes[0].legend(fontsize=8)
    fig.suptitle(f"Timing optimizers against path length (limit {data['time_limit']:g} s a run)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def _markdown(data: dict[str, Any]) -> str:
    rows = []
    for r in data["runs"]:
        gap = r.get("gap")
        rows.append([
            r["n_via"], r["form"], r["method"], C.fmt(r["wall_time"], 3), r["evaluations"],
            C.fmt(r["total_time"], 4), "-" if gap is None else f"{gap:+.1e}",
            r.get("gap_to", "-"), "yes" if r["feasible"] else "NO",
            "stopped" if r["time_limited"] else "",
        ])
    head = ["via points", "spline", "method", "wall [s]", "evaluations", "T [s]", "rel. gap",
            "gap to", "feasible", "time limit"]
    return ("# Scale benchmark (`benchmarks/scale.py`)\n\n"
            f"Peers stopped after {data['time_limit']:g} s or {data['max_evals']} evaluations "
            "(\"stopped\"); tsqp's evaluations count its Jacobians too.\n\n"
            + C.markdown_table(head, rows, "rllrrrrlll") + "\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default=",".join(map(str, SIZES)))
    ap.add_argument("--degrees", default="quintic,cubic_clamped")
    ap.add_argument("--methods", default="tsqp,tsqp_previous,tsqp_before,slsqp_segments")
    ap.add_argument("--previous", default="4174d4c",
                    help="git revision whose tsqp runs as 'tsqp_previous'")
    ap.add_argument("--paper-sizes", default="20,50", help="sizes at which sqp and nhs run")
    ap.add_argument("--time-limit", type=float, default=20.0, help="per run of the peers [s]")
    ap.add_argument("--tsqp-time-limit", type=float, default=120.0, help="per tsqp run [s]")
    ap.add_argument("--max-evals", type=int, default=20_000)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    ap.add_argument("--plot", type=Path, default=ROOT / "docs" / "scale.png")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args()
    limits = Limits(*(np.radians([v] * 6) for v in LIMITS_DEG))
    ref = json.loads(REFERENCE.read_text()) if REFERENCE.is_file() else {"problems": []}
    ref_t = {(p["n_via"], p["form"]): p["total_time"] for p in ref["problems"]}
    paper = {int(s) for s in args.paper_sizes.split(",") if s}
    forms = args.degrees.split(",")
    methods = args.methods.split(",")
    data: dict[str, Any] = {
        "description": __doc__.splitlines()[0], "machine": C.machine_info(1),
        "time_limit": args.time_limit, "max_evals": args.max_evals, "forms": forms,
        "methods": methods + ["sqp", "nhs"], "runs": [],
    }
    with tempfile.TemporaryDirectory(prefix="scale-previous-") as tmp:
        if "tsqp_previous" in methods:
            args.previous_tree = C.export_revision(args.previous, Path(tmp))
            data["previous"] = args.previous
        _sizes(args, data, limits, ref_t, paper, forms, methods)
    C.write_results(data, _markdown(data), args.out, "scale", quiet=True)
    _plot(data, args.plot)


def _sizes(args: argparse.Namespace, data: dict[str, Any], limits: Limits,
           ref_t: dict[tuple[int, str], float], paper: set[int], forms: list[str],
           methods: list[str]) -> None:
    """Every size and form: each method, side by side, with its gap."""
    for n_via in map(int, args.sizes.split(",")):
        q = random_walk(n_via, SEED + n_via)
        for form in forms:
            if form not in FORMS:
                raise SystemExit(f"unknown spline form {form!r}; one of {list(FORMS)}")
            todo = methods + (["sqp", "nhs"] if n_via in paper and form == "quintic" else [])
            runs = [_run(mth, q, SPLINES[form], limits, args) | {"n_via": n_via, "form": form}
                    for mth in todo]
            totals = [r["total_time"] for r in runs if r["feasible"] and r["total_time"]]
            base, label = ref_t.get((n_via, form)), "reference"
            if base is None and totals:
                base, label = min(totals), "best of run"
            for r in runs:
                ok = r["feasible"] and r["total_time"] is not None and base is not None
                r["gap"] = r["total_time"] / base - 1.0 if ok else None
                r["gap_to"] = label
                if not args.quiet:
                    print(f"{n_via:5d} {form:14s} {r['method']:15s} {r['wall_time']:8.3f} s "
                          f"{r['evaluations']:6d} ev  T {r['total_time'] or math.nan:.4f} "
                          f"gap {r['gap'] if r['gap'] is not None else math.nan:+.2e} "
                          f"{r['message']}", flush=True)
            data["runs"].extend(runs)


if __name__ == "__main__":
    main()
