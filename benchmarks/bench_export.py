"""Cost of sampling a planned trajectory for export, against scipy's B-spline of the same.

For a path of N via points (6 joints, smooth random, fixed seed) and the quintic spline it
measures, in one run and interleaved repeat by repeat (the machine is shared: the figures
are ratios within a run, each the minimum over repeats):

- ``hstraj``: ``Trajectory.sample(rate)`` (the piecewise-polynomial form: position,
  velocity, acceleration, jerk on the ``k / rate`` grid, with the argument checks);
- ``scipy_bspline``: ``scipy.interpolate.BSpline`` on the trajectory's own clamped B-spline
  (``to_bspline()``: the form the exports used before), the same four derivatives at the
  same times;
- ``csv`` and ``json``: ``Trajectory.csv_text`` / ``json_document`` (the text the export
  writes; file writing excluded).

Run from the project root:

    .venv/bin/python benchmarks/bench_export.py           # about a minute
    .venv/bin/python benchmarks/bench_export.py --quick   # a few seconds, smoke test

Prints a table and writes ``benchmarks/results/export.json`` (or ``--out``).
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from scipy.interpolate import BSpline

from hstraj.spline.piecewise import interpolate
from hstraj.trajectory import Trajectory

ROOT = Path(__file__).resolve().parents[1]


def _path(n_via: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    s = np.linspace(0.0, 1.0, n_via)[:, None]
    q = np.zeros((n_via, 6))
    for k in range(1, 4):
        q += rng.normal(scale=1.0 / k, size=6) * np.sin(k * np.pi * s + rng.uniform(0, 3, 6))
    return q, rng.uniform(0.2, 1.0, n_via - 1)


def _best(funcs: dict[str, Callable[[], object]], repeats: int) -> dict[str, float]:
    times: dict[str, list[float]] = {name: [] for name in funcs}
    for _ in range(repeats):
        for name, func in funcs.items():
            start = time.perf_counter()
            func()
            times[name].append(time.perf_counter() - start)
    return {name: min(values) for name, values in times.items()}


def measure(n_via: int, rate: float, repeats: int, text: bool) -> dict[str, Any]:
    q, dt = _path(n_via, np.random.default_rng(n_via))
    traj = Trajectory(interpolate(q, dt, 5), [f"j{i}" for i in range(6)])
    form = traj.spline.to_bspline()  # type: ignore[attr-defined]
    bspline = BSpline(np.asarray(form.knots), np.asarray(form.control_points), 5)
    derivs = [bspline] + [bspline.derivative(k) for k in (1, 2, 3)]
    times = traj.sample(rate).time
    inside = times[times <= traj.duration]
    funcs: dict[str, Callable[[], object]] = {
        "hstraj": lambda: traj.sample(rate),
        "scipy_bspline": lambda: [d(inside) for d in derivs],
    }
    if text:
        funcs["csv"] = lambda: traj.csv_text(rate)
        funcs["json"] = lambda: traj.json_document(rate)
    best = _best(funcs, repeats)
    s = traj.sample(rate)
    agree = max(
        float(np.abs(d(inside) - arr[: inside.size]).max() / max(np.abs(arr).max(), 1.0))
        for d, arr in zip(derivs, (s.position, s.velocity, s.acceleration, s.jerk), strict=True)
    )
    return {
        "n_via": n_via,
        "rate_hz": rate,
        "samples": int(times.size),
        "seconds": best,
        "ratio_hstraj_over_scipy": best["hstraj"] / best["scipy_bspline"],
        "max_relative_difference": agree,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sizes, one repeat")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "export.json")
    args = parser.parse_args(argv)
    cases = [(20, 250.0), (200, 1000.0)] if not args.quick else [(20, 100.0)]
    repeats = 1 if args.quick else 5
    rows = [measure(n, rate, repeats, text=n <= 20 or args.quick) for n, rate in cases]
    print(f"{'via':>5} {'rate':>6} {'samples':>8} {'hstraj [s]':>11} {'scipy [s]':>10} "
          f"{'ratio':>6} {'csv [s]':>8} {'json [s]':>8} {'max rel diff':>12}")
    for r in rows:
        sec = r["seconds"]
        print(f"{r['n_via']:>5} {r['rate_hz']:>6.0f} {r['samples']:>8} {sec['hstraj']:>11.4f} "
              f"{sec['scipy_bspline']:>10.4f} {r['ratio_hstraj_over_scipy']:>6.2f} "
              f"{sec.get('csv', float('nan')):>8.3f} {sec.get('json', float('nan')):>8.3f} "
              f"{r['max_relative_difference']:>12.1e}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"cases": rows}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
