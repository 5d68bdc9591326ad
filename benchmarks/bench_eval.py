"""Cost of evaluating one timing candidate: exact peaks (hstraj) against dense sampling.

For each case and spline degree this measures, per candidate, in one run:

- ``baseline``: ``scipy.interpolate.make_interp_spline`` (our knots, derivative boundary
  conditions) and peaks of |velocity|, |acceleration|, |jerk| by sampling 6000 points;
- ``single``: ``PeakEvaluator.peaks(dt)``, one candidate per call (exact peaks, position
  range included): the compiled kernel (numba, ``hstraj.spline.compiled``) behind one
  Python call;
- ``batched``: ``PeakEvaluator.peaks_batch(dt)`` on 64 candidates, divided by 64 (one
  compiled call for the batch);
- ``single_jit``, ``batched_jit``: the same with the kernels compiled by numba on first use
  (``hstraj.spline.compiled.jit_entry_points``) instead of the module built at install
  (``hstraj.spline.aot``), when that module is there: the two machine codes side by side;
  ``single_raw``: the prebuilt module called without `hstraj.spline.aot.checked`'s argument
  check (what that check costs a call).

The kernels are compiled (or loaded from numba's cache) before any timing.

Cases: QH165 (the case's ``[reference] joint_via_points`` in rad, candidates = the reference
intervals of the degree times random factors in [0.8, 1.25]) and smooth random 6-joint paths
of 20, 50 and 200 via points (fixed seed). The machine is shared, so the three methods are
timed interleaved, repeat by repeat, and the headline figures are ratios within a run; each
figure is the minimum over repeats (the median is recorded too).

Run from the project root:

    .venv/bin/python benchmarks/bench_eval.py            # about 1-2 min
    .venv/bin/python benchmarks/bench_eval.py --quick    # a few seconds, smoke test

Writes ``benchmarks/results/eval.json`` and ``eval.md`` (or into ``--out``) and prints a
table.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba
import numpy as np
import scipy
from scipy.interpolate import make_interp_spline

from hstraj.spline import compiled
from hstraj.spline.evaluator import PeakEvaluator

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
CASE_FILES = (
    ROOT / "hstraj" / "data" / "qh165_spot_weld.toml",
    ROOT.parent / "shared" / "cases" / "qh165_spot_weld.toml",
)
SAMPLES = 6000
BATCH = 64
SEED = 20130816


def load_qh165() -> tuple[np.ndarray, dict[int, np.ndarray]]:
    path = next((p for p in CASE_FILES if p.is_file()), None)
    if path is None:
        raise SystemExit("QH165 case file not found (hstraj/data or ../shared/cases)")
    with path.open("rb") as fh:
        ref = tomllib.load(fh)["reference"]
    q = np.deg2rad(np.asarray(ref["joint_via_points"], dtype=float))
    return q, {5: np.asarray(ref["quintic_intervals"], float),
               3: np.asarray(ref["cubic_intervals"], float)}


def smooth_path(rng: np.random.Generator, n_via: int, n_joints: int = 6) -> np.ndarray:
    """Sum of a few random sines per joint, sampled at n_via points [rad]."""
    s = np.linspace(0.0, 1.0, n_via)[:, None]
    q = np.zeros((n_via, n_joints))
    for k in range(1, 6):
        amp = rng.normal(scale=0.6 / k, size=n_joints)
        q += amp * np.sin(k * np.pi * s * (1 + n_via / 40) + rng.uniform(0, np.pi, n_joints))
    return q


def baseline_peaks(q: np.ndarray, dt: np.ndarray, degree: int) -> tuple[np.ndarray, ...]:
    """make_interp_spline on our knots and boundary conditions, peaks by dense sampling."""
    t = np.concatenate(([0.0], np.cumsum(dt)))
    knots = np.concatenate((np.full(degree, t[0]), t, np.full(degree, t[-1])))
    zero = np.zeros(q.shape[1])
    if degree == 5:
        bc = ([(1, zero), (2, zero)], [(1, zero), (2, zero)])
    else:
        bc = ([(1, zero)], [(1, zero)])
    spl = make_interp_spline(t, q, k=degree, t=knots, bc_type=bc)
    ts = np.linspace(0.0, t[-1], SAMPLES)
    return tuple(np.abs(spl(ts, order)).max(axis=0) for order in (1, 2, 3))


def time_per_call(func: Callable[[], object], calls: int) -> float:
    """Wall time of ``calls`` calls of func, per call [s] (garbage collector off)."""
    import gc

    enabled = gc.isenabled()
    gc.disable()
    try:
        start = time.perf_counter()
        for _ in range(calls):
            func()
        return (time.perf_counter() - start) / calls
    finally:
        if enabled:
            gc.enable()


def measure(q: np.ndarray, cands: np.ndarray, degree: int, repeats: int) -> dict[str, Any]:
    ev = PeakEvaluator(q, degree)
    n_base = 8 if q.shape[0] > 100 else 16
    base_c = cands[:n_base]
    single_c = cands[:32]
    it = {"base": 0, "single": 0}

    def one_base() -> None:
        baseline_peaks(q, base_c[it["base"] % n_base], degree)
        it["base"] += 1

    def one_single() -> None:
        ev.peaks(single_c[it["single"] % len(single_c)])
        it["single"] += 1

    def one_batch() -> None:
        ev.peaks_batch(cands)

    # correctness alongside: exact peaks never below the samples, and by how much they differ
    shortfall = 0.0
    batch = ev.peaks_batch(cands)
    for b in range(n_base):
        sampled = baseline_peaks(q, cands[b], degree)
        for key, s in zip(("velocity", "acceleration", "jerk"), sampled, strict=True):
            exact = batch[key][b]
            if np.any(exact < s * (1 - 1e-12)):
                raise SystemExit(f"exact {key} below a sample: a bug")
            shortfall = max(shortfall, float(np.max(1.0 - s / exact)))
    def swapped(kernels: tuple[Any, Any], timing: Callable[[], float]) -> float:
        """A timing with other entry points (quintic, cubic) in place of the prebuilt ones."""
        saved = compiled.run_quintic, compiled.run_cubic
        compiled.run_quintic, compiled.run_cubic = kernels
        try:
            return timing()
        finally:
            compiled.run_quintic, compiled.run_cubic = saved

    def jit(timing: Callable[[], float]) -> float:
        """A timing with numba's kernels (compiled on first use) in place of the prebuilt."""
        return swapped(compiled.jit_entry_points(), timing)

    def raw(timing: Callable[[], float]) -> float:
        """A timing with the prebuilt module's functions called without the argument check."""
        mod: Any = compiled._PREBUILT

        def cubic(*a: Any) -> int:
            return int(mod.run_cubic_endknot(*a) if a[-2] is None else mod.run_cubic_paper(*a))

        return swapped((mod.run_quintic, cubic), timing)

    both = compiled.prebuilt()
    one_base(), one_single(), one_batch()  # warm-up
    if both:
        jit(lambda: (one_single(), one_batch(), 0.0)[-1])
    runs: dict[str, list[float]] = {"baseline": [], "single": [], "batched": []}
    if both:
        runs |= {"single_jit": [], "batched_jit": [], "single_raw": []}
    for _ in range(repeats):  # interleaved, so that each method sees the same load
        runs["baseline"].append(time_per_call(one_base, n_base))
        runs["single"].append(time_per_call(one_single, len(single_c)))
        runs["batched"].append(time_per_call(one_batch, 3) / len(cands))
        if both:
            runs["single_jit"].append(jit(lambda: time_per_call(one_single, len(single_c))))
            runs["batched_jit"].append(jit(lambda: time_per_call(one_batch, 3)) / len(cands))
            runs["single_raw"].append(raw(lambda: time_per_call(one_single, len(single_c))))
    out: dict[str, Any] = {"n_via": int(q.shape[0]), "n_joints": int(q.shape[1])}
    for name, vals in runs.items():
        out[f"{name}_us"] = 1e6 * min(vals)
        out[f"{name}_us_median"] = 1e6 * float(np.median(vals))
    out["single_speedup"] = out["baseline_us"] / out["single_us"]
    out["batched_speedup"] = out["baseline_us"] / out["batched_us"]
    if both:  # > 1: the prebuilt kernels are slower than numba's
        out["prebuilt_over_jit_single"] = out["single_us"] / out["single_jit_us"]
        out["prebuilt_over_jit_batched"] = out["batched_us"] / out["batched_jit_us"]
        out["check_us"] = out["single_us"] - out["single_raw_us"]
        out["unchecked_over_jit_single"] = out["single_raw_us"] / out["single_jit_us"]
    out["sampling_shortfall_max"] = shortfall  # how far 6000 samples fell below the exact peak
    return out


def machine_info() -> dict[str, Any]:
    try:
        load = list(os.getloadavg())
    except OSError:
        load = None
    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "load_average_at_start": load,
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "numba": numba.__version__,
    }


def markdown(record: dict[str, Any], rows: list[tuple[int, str, dict[str, Any]]]) -> str:
    """The results as a markdown table (what ``eval.md`` holds)."""
    m = record["machine"]
    lines = [
        "# Evaluating one candidate timing: exact peaks against dense sampling",
        "",
        record["what"],
        "",
        f"Machine: {m['processor']}, {m['cpu_count']} CPUs (shared; load average at start "
        f"{m['load_average_at_start']}), Python {m['python']}, numpy {m['numpy']}, scipy "
        f"{m['scipy']}, numba {m['numba']}.",
        "",
        f"Kernels: {record['kernels']}.",
        "",
        "| degree | case | via points | baseline [us] | one candidate [us] | x baseline | "
        "batch of 64, per candidate [us] | x baseline | sampling shortfall | prebuilt / "
        "numba's: one, batch, one unchecked | check [us] |",
        "|---:|:---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for degree, name, r in rows:
        versus = (f"{r['prebuilt_over_jit_single']:.2f}, {r['prebuilt_over_jit_batched']:.2f}, "
                  f"{r['unchecked_over_jit_single']:.2f} | {r['check_us']:.1f}"
                  if "prebuilt_over_jit_single" in r else "- | -")
        lines.append(
            f"| {degree} | {name} | {r['n_via']} | {r['baseline_us']:.0f} | "
            f"{r['single_us']:.1f} | {r['single_speedup']:.0f} | {r['batched_us']:.2f} | "
            f"{r['batched_speedup']:.0f} | {r['sampling_shortfall_max']:.1e} | {versus} |"
        )
    for degree in (5, 3):
        g = record["results"].get(f"degree_{degree}", {}).get("cost_growth_exponent_20_to_200")
        if g:
            lines.append("")
            lines.append(f"Degree {degree}: cost ~ m^k from 20 to 200 via points, k = "
                         + ", ".join(f"{k} {v:.2f}" for k, v in g.items()) + ".")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=9, help="timing repeats (min is kept)")
    parser.add_argument("--quick", action="store_true", help="tiny run (smoke test)")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    args = parser.parse_args(argv)
    repeats = 2 if args.quick else max(1, args.repeats)
    sizes = (20,) if args.quick else (20, 50, 200)
    degrees = (5, 3)
    rng = np.random.default_rng(SEED)
    q_case, ref_dt = load_qh165()
    record: dict[str, Any] = {
        "what": "microseconds per candidate: baseline = make_interp_spline + 6000-point "
        "sampling of |v|, |a|, |j|; single = PeakEvaluator.peaks; batched = "
        f"PeakEvaluator.peaks_batch on {BATCH} candidates / {BATCH}. Minimum over "
        f"{repeats} interleaved repeats (median also given).",
        "machine": machine_info(),
        "kernels": "built at install (hstraj.spline.aot), beside numba's compiled on first use"
        if compiled.prebuilt() else "compiled by numba on first use (no prebuilt module)",
        "results": {},
    }
    rows = []
    for degree in degrees:
        per_degree: dict[str, Any] = {}
        cases = [("qh165", q_case, ref_dt[degree])]
        for n_via in sizes:
            q = smooth_path(rng, n_via)
            cases.append((f"random{n_via}", q, rng.uniform(0.3, 1.0, n_via - 1)))
        for name, q, dt0 in cases:
            cands = dt0 * rng.uniform(0.8, 1.25, (BATCH, dt0.size))
            cands[0] = dt0
            res = measure(q, cands, degree, repeats)
            res["case"] = name
            per_degree[str(res["n_via"])] = res
            rows.append((degree, name, res))
        small, big = per_degree.get("20"), per_degree.get("200")
        if small and big:
            growth = math.log((big["n_via"] - 1) / (small["n_via"] - 1))
            per_degree["cost_growth_exponent_20_to_200"] = {
                key: math.log(big[f"{key}_us"] / small[f"{key}_us"]) / growth
                for key in ("baseline", "single", "batched")
            }
        record["results"][f"degree_{degree}"] = per_degree
    header = (f"{'deg':>3} {'case':>9} {'n_via':>5} {'baseline us':>12} {'single us':>10} "
              f"{'batched us':>11} {'single x':>9} {'batched x':>10} {'sampling short':>15}")
    print(header)
    for degree, name, r in rows:
        print(f"{degree:>3} {name:>9} {r['n_via']:>5} {r['baseline_us']:>12.1f} "
              f"{r['single_us']:>10.1f} {r['batched_us']:>11.2f} {r['single_speedup']:>9.1f} "
              f"{r['batched_speedup']:>10.1f} {r['sampling_shortfall_max']:>15.2e}")
    for degree in degrees:
        g = record["results"][f"degree_{degree}"].get("cost_growth_exponent_20_to_200")
        if g:
            print(f"degree {degree}: cost ~ m^k from 20 to 200 via points, k = "
                  + ", ".join(f"{k} {v:.2f}" for k, v in g.items()))
    args.out.mkdir(parents=True, exist_ok=True)
    target = args.out / ("eval_quick.json" if args.quick else "eval.json")
    tmp = target.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(record, indent=2) + "\n")
    tmp.replace(target)
    print(f"wrote {target}")
    if not args.quick:
        md = args.out / "eval.md"
        md.write_text(markdown(record, rows))
        print(f"wrote {md}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
