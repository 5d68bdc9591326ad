"""Independent minimum-time reference for long random joint paths (issue 15).

Shares NO code with hstraj: the spline is ``scipy.interpolate.make_interp_spline`` with the
via-point times as knots (ends repeated, i.e. clamped) and derivative boundary conditions,
the peaks are the largest values at the segment ends and at the roots of the next
derivative (closed form up to degree 2, Newton from several starts for cubics), and the
optimum is the best of several SLSQP starts on per-segment, per-joint, per-derivative
constraints, with a dense forward-difference Jacobian (one batch of m + 1 candidates).

Paths: random UR5-like joint walks, ``q = clip(cumsum(uniform(-25, 25)), -170, 170)`` deg,
6 joints, limits 180 deg/s, 300 deg/s^2, 1500 deg/s^3 on every joint, 20, 50, 100 and 200
via points (one seeded path per size). Two spline forms:

- ``quintic``: degree 5, rest to rest (v = a = 0 at both ends);
- ``cubic_clamped``: degree 3, the paper's form (clamped: v = 0 at both ends, the end
  accelerations free).

Writes ``benchmarks/results/long_path_reference.json`` (via points in rad, limits, and per
problem the best total time, its intervals and every start's result). Slow (dense Jacobians
of a few ms per evaluation): run it once, in the background:

    nohup timeout 5400 .venv/bin/python benchmarks/reference_long_paths.py > ref.log 2>&1 &

``--sizes`` and ``--forms`` select a subset; ``--out`` changes the output file.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np
import scipy
from scipy.interpolate import BSpline, make_interp_spline
from scipy.optimize import minimize

OUT = Path(__file__).resolve().parent / "results" / "long_path_reference.json"
SIZES = (20, 50, 100, 200)
N_JOINTS = 6
LIMITS_DEG = (180.0, 300.0, 1500.0)  # velocity, acceleration, jerk: every joint
FORMS = {"quintic": 5, "cubic_clamped": 3}
SEED = 15_2026
SAMPLES = 8  # Newton starts per segment for the cubic roots
NEWTON_STEPS = 8
STARTS = {20: 8, 50: 5, 100: 3, 200: 3}
RESTARTS = 4


def random_walk(n_via: int, seed: int) -> np.ndarray:
    """A UR5-like random joint walk (n_via, 6) [rad]."""
    rng = np.random.default_rng(seed)
    deg = np.clip(np.cumsum(rng.uniform(-25.0, 25.0, (n_via, N_JOINTS)), axis=0), -170, 170)
    return np.radians(deg)


def spline(q: np.ndarray, dt: np.ndarray, degree: int) -> BSpline:
    """The clamped interpolating spline with zero end derivatives (v, and a if quintic)."""
    x = np.concatenate([[0.0], np.cumsum(dt)])
    zero = np.zeros(q.shape[1])
    orders = (1, 2) if degree == 5 else (1,)
    ends = [(k, zero) for k in orders]
    return make_interp_spline(x, q, k=degree, bc_type=(ends, ends))


def taylor_batch(q: np.ndarray, dts: np.ndarray, degree: int) -> np.ndarray:
    """Taylor coefficients q^(k)(t_i) / k! at each segment's left end: (B, p + 1, m, n)."""
    out = np.empty((dts.shape[0], degree + 1, dts.shape[1], q.shape[1]))
    for b, dt in enumerate(dts):
        spl = spline(q, dt, degree)
        left = np.concatenate([[0.0], np.cumsum(dt)[:-1]])
        # BSpline is right-continuous at a knot: each left end evaluates its own segment.
        for k in range(degree + 1):
            out[b, k] = spl(left, nu=k) / math.factorial(k)
    return out


def _poly(coef: list[np.ndarray], s: np.ndarray) -> np.ndarray:
    """Horner: sum_k coef[k] s^k, coef[k] broadcast against s."""
    val = np.zeros_like(s) + coef[-1]
    for c in coef[-2::-1]:
        val = val * s + c
    return val


def segment_peaks(q: np.ndarray, dts: np.ndarray, degree: int) -> np.ndarray:
    """max |q^(r)| per candidate, order r = 1, 2, 3, segment and joint: (B, 3, m, n).

    The extremes of a polynomial piece lie at its ends or at roots of its next derivative:
    those roots are closed form up to degree 2 (the quintic's jerk and acceleration, the
    cubic's velocity); the cubic roots of a quintic's acceleration (for its velocity peaks)
    are polished by Newton from SAMPLES points per segment. Every candidate point is
    evaluated, so the result never exceeds the true peak and equals it once a point
    converges to the maximiser.
    """
    tay = taylor_batch(q, dts, degree)  # (B, p + 1, m, n)
    h = np.broadcast_to(dts[:, :, None], tay[:, 0].shape)  # (B, m, n)
    out = np.empty((h.shape[0], 3, *h.shape[1:]))
    for r in (1, 2, 3):
        # Coefficients of q^(r) and q^(r+1) in the local time s in [0, h].
        d = [tay[:, k] * (math.factorial(k) / math.factorial(k - r)) for k in range(r, degree + 1)]
        if not d:
            out[:, r - 1] = 0.0
            continue
        pts = [np.zeros_like(h), h]
        e = [d[k] * k for k in range(1, len(d))]  # q^(r+1) coefficients (by power)
        if len(e) == 2:  # linear
            with np.errstate(divide="ignore", invalid="ignore"):
                pts.append(-e[0] / e[1])
        elif len(e) == 3:  # quadratic
            disc = e[1] ** 2 - 4 * e[2] * e[0]
            sq = np.sqrt(np.maximum(disc, 0.0))
            with np.errstate(divide="ignore", invalid="ignore"):
                qq = -0.5 * (e[1] + np.copysign(sq, e[1]))
                pts += [qq / e[2], e[0] / qq, -e[1] / (2 * e[2])]
        elif len(e) == 4:  # cubic: Newton from samples
            f = [e[k] * k for k in range(1, 4)]
            for u in np.linspace(0.0, 1.0, SAMPLES):
                s = u * h
                for _ in range(NEWTON_STEPS):
                    with np.errstate(divide="ignore", invalid="ignore"):
                        step = _poly(e, s) / _poly(f, s)
                    s = np.clip(np.nan_to_num(s - step, nan=0.0), 0.0, h)
                pts.append(s)
        best = np.zeros_like(h)
        for s in pts:
            s = np.clip(np.nan_to_num(s, nan=0.0, posinf=0.0, neginf=0.0), 0.0, h)
            best = np.maximum(best, np.abs(_poly(d, s)))
        out[:, r - 1] = best
    return out


def ratios(q: np.ndarray, dts: np.ndarray, degree: int, lim: np.ndarray) -> np.ndarray:
    """(peak / limit)^(1/r) (B, 3, m, n) of candidates dts (B, m): <= 1 is within limits."""
    pk = segment_peaks(q, np.atleast_2d(dts), degree)
    return np.stack([(pk[:, r] / lim[r]) ** (1.0 / (r + 1)) for r in range(3)], axis=1)


def scaled(q: np.ndarray, dt: np.ndarray, degree: int, lim: np.ndarray) -> np.ndarray:
    """dt (m,) stretched onto the limits (rest to rest: time scaling is exact)."""
    return dt * ratios(q, dt[None, :], degree, lim).max()


def solve_from(
    q: np.ndarray, start: np.ndarray, degree: int, lim: np.ndarray, lower: np.ndarray
) -> dict[str, Any]:
    """One SLSQP run from a start; returns the time-scaled, feasible end point."""
    nfev = 0

    def cons_batch(dts: np.ndarray) -> np.ndarray:
        nonlocal nfev
        nfev += dts.shape[0]
        return 1.0 - ratios(q, dts, degree, lim).reshape(dts.shape[0], -1)

    def jac(dt: np.ndarray) -> np.ndarray:
        # Dense forward differences, one batch of m + 1 candidates (in chunks).
        h = 1e-7 * np.maximum(1.0, dt)
        xs = np.vstack([dt, dt + np.diag(h)])
        g = np.vstack([cons_batch(xs[k : k + 40]) for k in range(0, len(xs), 40)])
        return ((g[1:] - g[0]) / h[:, None]).T

    def cons(dt: np.ndarray) -> np.ndarray:
        return cons_batch(dt[None, :])[0]

    t0 = time.perf_counter()
    upper = 4.0 * start.max() * np.ones_like(start)
    res = minimize(
        np.sum, start, jac=np.ones_like, method="SLSQP",
        bounds=np.column_stack([lower, upper]),
        constraints=[{"type": "ineq", "fun": cons, "jac": jac}],
        options={"maxiter": 400, "ftol": 1e-13},
    )
    dt = scaled(q, np.asarray(res.x, dtype=float), degree, lim)
    return {
        "total_time": float(dt.sum()),
        "intervals": dt.tolist(),
        "slsqp_message": str(res.message),
        "slsqp_iterations": int(res.nit),
        "evaluations": nfev,
        "wall_time": time.perf_counter() - t0,
    }


def restarted(
    q: np.ndarray, start: np.ndarray, degree: int, lim: np.ndarray, lower: np.ndarray
) -> dict[str, Any]:
    """`solve_from`, restarted from its own end point while that gains over 1e-9 (SLSQP
    often stops on a failed line search far from the optimum on the larger problems)."""
    best = solve_from(q, start, degree, lim, lower)
    best["restarts"] = 0
    for k in range(1, RESTARTS + 1):
        nxt = solve_from(q, np.array(best["intervals"]), degree, lim, lower)
        if nxt["total_time"] >= best["total_time"] * (1 - 1e-9):
            break
        nxt["restarts"] = k
        nxt["wall_time"] += best["wall_time"]
        best = nxt
    return best


def starts(q: np.ndarray, degree: int, lim: np.ndarray, count: int, seed: int) -> list:
    """Eq.-(14)-like shape, uniform, then random shapes; each time-scaled onto the limits."""
    rng = np.random.default_rng(seed)
    lb = np.maximum(np.abs(np.diff(q, axis=0)).max(axis=1) / lim[0], 1e-3)
    shapes = [lb, np.full_like(lb, lb.mean()), np.sqrt(lb * lb.mean())]
    while len(shapes) < count:
        shapes.append(lb * rng.uniform(0.5, 2.0, lb.size) + lb.mean() * rng.uniform(0, 0.5))
    return [scaled(q, s, degree, lim) for s in shapes[:count]]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default=",".join(map(str, SIZES)))
    ap.add_argument("--forms", default=",".join(FORMS))
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args()
    lim = np.radians(np.array(LIMITS_DEG))
    data: dict[str, Any] = {
        "description": __doc__.splitlines()[0],
        "script": "benchmarks/reference_long_paths.py",
        "seed": SEED,
        "limits_deg": dict(zip(("velocity", "acceleration", "jerk"), LIMITS_DEG, strict=True)),
        "machine": platform.platform(),
        "versions": {"numpy": np.__version__, "scipy": scipy.__version__},
        "paths": {},
        "problems": [],
    }
    if args.out.is_file():  # keep problems of other sizes/forms computed before
        old = json.loads(args.out.read_text())
        data["paths"] = old.get("paths", {})
        data["problems"] = old.get("problems", [])
    for n_via in map(int, args.sizes.split(",")):
        q = random_walk(n_via, SEED + n_via)
        data["paths"][str(n_via)] = {"seed": SEED + n_via, "q_via_rad": q.tolist()}
        for form in args.forms.split(","):
            degree = FORMS[form]
            lb = np.maximum(np.abs(np.diff(q, axis=0)).max(axis=1) / lim[0], 1e-4)
            runs = [
                restarted(q, s, degree, lim, lb)
                for s in starts(q, degree, lim, STARTS.get(n_via, 2), SEED + n_via)
            ]
            best = min(runs, key=lambda r: r["total_time"])
            entry = {
                "n_via": n_via, "form": form, "degree": degree,
                "total_time": best["total_time"], "intervals": best["intervals"],
                "starts": [{k: v for k, v in r.items() if k != "intervals"} for r in runs],
            }
            data["problems"] = [
                p for p in data["problems"] if (p["n_via"], p["form"]) != (n_via, form)
            ] + [entry]
            totals = ", ".join(f"{r['total_time']:.6f}" for r in runs)
            spent = sum(r["wall_time"] for r in runs)
            print(f"{n_via:4d} via points {form:14s} T = {best['total_time']:.6f} s "
                  f"(starts: {totals}; {spent:.0f} s)", flush=True)
            args.out.parent.mkdir(parents=True, exist_ok=True)
            tmp = args.out.with_suffix(".tmp")
            tmp.write_text(json.dumps(data, indent=1) + "\n")
            tmp.replace(args.out)


if __name__ == "__main__":
    main()
