"""Independent minimum-time reference for long random joint paths (issue 15).

Shares NO code with hstraj: the spline is ``scipy.interpolate.make_interp_spline`` with the
via-point times as knots (ends repeated, i.e. clamped) and derivative boundary conditions.
Each segment's peaks are taken at its ends and at the real roots of the next derivative
(closed form up to degree 2, companion-matrix eigenvalues for the quintic's cubic
acceleration), one constraint row per candidate point, so the rows are smooth in the
intervals where the max over them is not. The optimum is found by a trust-region
sequential linear program of its own (``scipy.optimize.linprog``, HiGHS, sparse) from
several starts; every iterate is time-scaled onto the limits (exact for these rest-to-rest
forms), so every iterate is feasible and the total only decreases. Its Jacobian is a
column-grouped forward difference: the spline's influence decays geometrically along the
path, so columns more than ``2 w + 1`` apart share one evaluation; the band ``w`` is checked
against a dense difference at every start (the error is stored).

Paths: random UR5-like joint walks, ``q = clip(cumsum(uniform(-25, 25)), -170, 170)`` deg,
6 joints, limits 180 deg/s, 300 deg/s^2, 1500 deg/s^3 on every joint, 20, 50, 100 and 200
via points (one seeded path per size). Two spline forms:

- ``quintic``: degree 5, rest to rest (v = a = 0 at both ends);
- ``cubic_clamped``: degree 3, the paper's form (clamped: v = 0 at both ends, the end
  accelerations free).

Each answer is verified without the optimizer's peak search: the scipy spline sampled
densely on every interval (every sampled limit ratio <= 1 + 1e-6, and the largest on each
interval close to 1: saturated), and a KKT check (non-negative multipliers on the active
rows of a dense central-difference Jacobian reproduce the objective's gradient). Writes
``benchmarks/results/long_path_reference.json`` (via points in rad, limits, and per problem
the best total time, its intervals, every start's result and the verification). 33 minutes
for everything (200 quintic via points 18 of them) on the 2-core machine at a load of 5-7:

    nice -n 10 .venv/bin/python benchmarks/reference_long_paths.py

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
from scipy import sparse
from scipy.interpolate import BSpline, make_interp_spline
from scipy.optimize import linprog, minimize, nnls

OUT = Path(__file__).resolve().parent / "results" / "long_path_reference.json"
SIZES = (20, 50, 100, 200)
N_JOINTS = 6
LIMITS_DEG = (180.0, 300.0, 1500.0)  # velocity, acceleration, jerk: every joint
FORMS = {"quintic": 5, "cubic_clamped": 3}
SEED = 15_2026
STARTS = {20: 6, 50: 4, 100: 3, 200: 3}
# Half-band of the grouped Jacobian: the interpolation's influence decays per knot by about
# 0.27 (cubic) and 0.43 (quintic), the largest roots of their Euler-Frobenius polynomials,
# so entries beyond the band are below ~1e-9 of the diagonal ones.
BAND = {3: 16, 5: 26}
MAX_ITER = 300
STALL = 1e-7  # the SLP hands over to the polish when 30 iterations gain less
SAMPLES_PER_INTERVAL = 400  # dense verification
ACTIVE = 1e-6  # a row within this of its limit is active (KKT and saturation checks)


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


def _critical_points(e: list[np.ndarray]) -> list[np.ndarray]:
    """Roots of sum_k e[k] s^k (degree 1 to 3), real parts, in a continuous order.

    A complex pair contributes its real part: any point of the segment is a valid lower
    bound of the peak, and the true maximiser is always among the real roots or the ends.
    """
    tiny = 1e-300
    lead = np.where(np.abs(e[-1]) < tiny, tiny, e[-1])
    if len(e) == 1:  # constant: no critical point
        return []
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if len(e) == 2:
            return [-e[0] / lead]
        if len(e) == 3:
            sq = np.sqrt(np.maximum(e[1] ** 2 - 4 * lead * e[0], 0.0))
            qq = -0.5 * (e[1] + np.copysign(sq, e[1]))
            r1, r2 = qq / lead, e[0] / np.where(qq == 0, tiny, qq)
            return [np.minimum(r1, r2), np.maximum(r1, r2)]
        comp = np.zeros((*lead.shape, 3, 3))
        comp[..., 0, 0], comp[..., 0, 1], comp[..., 0, 2] = -e[2] / lead, -e[1] / lead, -e[0] / lead
        comp[..., 1, 0] = comp[..., 2, 1] = 1.0
        comp = np.nan_to_num(comp, nan=0.0, posinf=1e300, neginf=-1e300)
        roots = np.sort(np.linalg.eigvals(comp).real, axis=-1)
    return [roots[..., k] for k in range(3)]


def candidate_values(q: np.ndarray, dts: np.ndarray, degree: int) -> list[np.ndarray]:
    """q^(r) at every candidate point, r = 1, 2, 3: a list of (B, K_r, m, n) [rad/s^r].

    Candidates: both segment ends and the critical points (roots of q^(r+1)) clipped onto
    the segment; a constant jerk has one candidate. The peak |q^(r)| of a segment is the
    largest absolute candidate, exactly.
    """
    tay = taylor_batch(q, np.atleast_2d(dts), degree)  # (B, p + 1, m, n)
    h = np.broadcast_to(np.atleast_2d(dts)[:, :, None], tay[:, 0].shape)
    out = []
    for r in (1, 2, 3):
        d = [tay[:, k] * (math.factorial(k) / math.factorial(k - r)) for k in range(r, degree + 1)]
        if len(d) == 1:
            out.append(d[0][:, None])
            continue
        pts = [np.zeros_like(h), h]
        pts += _critical_points([d[k] * k for k in range(1, len(d))])
        vals = [_poly(d, np.clip(np.where(np.isnan(s), 0.0, s), 0.0, h)) for s in pts]
        out.append(np.stack(vals, axis=1))
    return out


class Problem:
    """One path and form: constraint rows c(dt) = |q^(r)| / limit_r <= 1 and their Jacobian.

    Args:
        q: via points (n_via, n_joints) [rad].
        degree: 3 or 5.
        lim: velocity, acceleration, jerk limits (3,) [rad/s^r], every joint.
    """

    def __init__(self, q: np.ndarray, degree: int, lim: np.ndarray) -> None:
        self.q, self.degree, self.lim = q, degree, lim
        self.m = q.shape[0] - 1
        self.nfev = 0
        shapes = [v.shape[1:] for v in candidate_values(q, np.ones(self.m), degree)]
        self.order = np.concatenate([np.full(math.prod(s), r + 1) for r, s in enumerate(shapes)])
        self.segment = np.concatenate(
            [np.broadcast_to(np.arange(self.m)[None, :, None], s).ravel() for s in shapes])

    def rows(self, dts: np.ndarray) -> np.ndarray:
        """c (B, R) of candidates dts (B, m) [s]: |q^(r)| / limit_r at each candidate point."""
        dts = np.atleast_2d(dts)
        self.nfev += dts.shape[0]
        vals = candidate_values(self.q, dts, self.degree)
        return np.concatenate(
            [np.abs(v).reshape(dts.shape[0], -1) / self.lim[r] for r, v in enumerate(vals)],
            axis=1)

    def ratio(self, c: np.ndarray) -> np.ndarray:
        """Time-scaling ratio max_r (max c_r)^(1/r) of rows c (B, R): <= 1 is within limits."""
        c = np.atleast_2d(c)
        return np.max([c[:, self.order == r].max(axis=1) ** (1.0 / r) for r in (1, 2, 3)], axis=0)

    def segment_ratio(self, c: np.ndarray) -> np.ndarray:
        """Per-segment ratio (m,) of one row vector c (R,)."""
        out = np.zeros(self.m)
        np.maximum.at(out, self.segment, c ** (1.0 / self.order))
        return out

    def scaled(self, dt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """dt (m,) stretched onto the limits (exact: rest-to-rest splines scale in time),
        and its rows."""
        dt = dt * self.ratio(self.rows(dt))[0]
        return dt, self.rows(dt)[0]

    def jacobian(
        self, dt: np.ndarray, c0: np.ndarray, band: int, central: bool = False
    ) -> sparse.csr_matrix:
        """dc/d dt (R, m) by forward (or central) differences, columns 2 band + 1 apart
        grouped.

        A row of segment s takes the column of its group within ``band`` of s; the
        contributions of the group's other columns (>= band + 1 away) are neglected.
        """
        step = (1e-6 if central else 1e-7) * dt
        width = min(2 * band + 1, self.m)
        group = np.arange(self.m) % width
        cand = np.tile(dt, (width, 1))
        cand[group, np.arange(self.m)] += step
        if central:
            down = np.tile(dt, (width, 1))
            down[group, np.arange(self.m)] -= step
            dc = (self.rows(cand) - self.rows(down)) / 2
        else:
            dc = self.rows(cand) - c0  # (width, R)
        if width == self.m:  # dense: every column its own candidate
            return sparse.csr_matrix((dc / step[:, None]).T)
        rows, cols, vals = [], [], []
        for g in range(width):
            col = self.segment + (g - self.segment + band) % width - band
            ok = (col >= 0) & (col < self.m)
            idx = np.flatnonzero(ok)
            rows.append(idx)
            cols.append(col[ok])
            vals.append(dc[g, ok] / step[col[ok]])
        shape = (c0.size, self.m)
        return sparse.csr_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=shape)

    def dense_jacobian(self, dt: np.ndarray, central: bool = False) -> np.ndarray:
        """dc/d dt (R, m) by one difference per column (forward, or central)."""
        step = (1e-6 if central else 1e-7) * dt
        up = self.rows(dt + np.diag(step))
        if central:
            return ((up - self.rows(dt - np.diag(step))) / (2 * step[:, None])).T
        return ((up - self.rows(dt)[0]) / step[:, None]).T


def saturation_start(p: Problem, dt: np.ndarray, sweeps: int = 30) -> np.ndarray:
    """Per-interval saturation heuristic: stretch each interval by its own segment's ratio
    (damped), then scale the whole path onto the limits."""
    for _ in range(sweeps):
        c = p.rows(dt)[0]
        dt = dt * np.sqrt(p.segment_ratio(c))
    return p.scaled(dt)[0]


def slp(p: Problem, start: np.ndarray, band: int) -> dict[str, Any]:
    """Trust-region sequential LP from a start; every iterate time-scaled onto the limits."""
    t0, nfev0 = time.perf_counter(), p.nfev
    dt, c = p.scaled(start)
    total = dt.sum()
    delta, nit, message = 0.05, 0, "iteration limit"
    history = [float(total)]
    while nit < MAX_ITER:
        nit += 1
        jac = p.jacobian(dt, c, band)
        keep = c > 1e-3
        a_ub, b_ub = jac[keep], np.maximum(1.0 - c[keep], 0.0)
        while True:
            bounds = np.column_stack([np.maximum(-delta * dt, 1e-4 - dt), delta * dt])
            lp = linprog(np.ones(p.m), A_ub=a_ub, b_ub=b_ub, bounds=bounds, method="highs")
            if lp.status != 0:
                message = f"LP failed: {lp.message}"
                break
            predicted = -lp.x.sum()
            if predicted <= 1e-13 * total:
                message = "converged: no predicted decrease"
                break
            new_dt, new_c = p.scaled(dt + lp.x)
            gain = total - new_dt.sum()
            rho = gain / predicted
            if rho > 0.1:
                break
            delta *= 0.25
            if delta < 1e-10:
                message = "converged: trust region below 1e-10"
                break
        if message.startswith(("converged", "LP failed")):
            break
        on_edge = np.max(np.abs(lp.x) / (delta * dt)) > 0.99
        if rho > 0.75 and on_edge:
            delta = min(2 * delta, 0.5)
        elif rho < 0.25:
            delta *= 0.5
        dt, c, total = new_dt, new_c, new_dt.sum()
        history.append(float(total))
        if nit >= 30 and history[-30] - total < STALL * total:
            message = f"stalled: gain below {STALL:g} over 30 iterations"
            break
    return {
        "total_time": float(total), "intervals": dt.tolist(), "message": message,
        "iterations": nit, "evaluations": p.nfev - nfev0,
        "wall_time": time.perf_counter() - t0, "history_every_10": history[::10],
    }


def polish(p: Problem, dt: np.ndarray, band: int) -> dict[str, Any]:
    """SLSQP (second order, where the LP's linear model converges only linearly when the
    optimum is no vertex) from the SLP's end on the rows within 0.2 of their limit, with
    the grouped central-difference Jacobian; the end point is time-scaled onto the limits."""
    t0, nfev0 = time.perf_counter(), p.nfev
    keep = p.rows(dt)[0] > 0.8

    def cons(x: np.ndarray) -> np.ndarray:
        return 1.0 - p.rows(x)[0][keep]

    def jac(x: np.ndarray) -> np.ndarray:
        return -p.jacobian(x, p.rows(x)[0], band, central=True)[keep].toarray()

    res = minimize(
        np.sum, dt, jac=np.ones_like, method="SLSQP",
        bounds=np.column_stack([0.5 * dt, 2.0 * dt]),
        constraints=[{"type": "ineq", "fun": cons, "jac": jac}],
        options={"maxiter": 200, "ftol": 1e-15},
    )
    new_dt = p.scaled(np.asarray(res.x, dtype=float))[0]
    return {"total_time": float(new_dt.sum()), "intervals": new_dt.tolist(),
            "message": str(res.message), "iterations": int(res.nit),
            "evaluations": p.nfev - nfev0, "wall_time": time.perf_counter() - t0}


def starts(p: Problem, count: int, seed: int) -> list[tuple[str, np.ndarray]]:
    """Saturation heuristic, uniform, then random shapes; each time-scaled onto the limits."""
    rng = np.random.default_rng(seed)
    lb = np.maximum(np.abs(np.diff(p.q, axis=0)).max(axis=1) / p.lim[0], 1e-3)
    out = [("saturation", saturation_start(p, lb + 0.1 * lb.mean())),
           ("uniform", p.scaled(np.full(p.m, lb.mean()))[0])]
    while len(out) < count:
        shape = lb * rng.uniform(0.5, 2.0, lb.size) + lb.mean() * rng.uniform(0, 0.5)
        out.append((f"random {len(out) - 1}", p.scaled(shape)[0]))
    return out


def dense_check(q: np.ndarray, dt: np.ndarray, degree: int, lim: np.ndarray) -> dict:
    """Limit ratios (|q^(r)| / limit_r)^(1/r) of the scipy spline sampled densely.

    Samples SAMPLES_PER_INTERVAL + 1 points of every interval, both ends included (the
    right end by the segment's own polynomial, from the left: ``BSpline`` is
    right-continuous at knots).
    """
    spl = spline(q, dt, degree)
    knots = np.concatenate([[0.0], np.cumsum(dt)])
    u = np.linspace(0.0, 1.0, SAMPLES_PER_INTERVAL + 1)
    per = np.zeros(dt.size)
    for i in range(dt.size):
        t = knots[i] + u * dt[i]
        t[-1] = np.nextafter(knots[i + 1], -np.inf)
        r = [(np.abs(spl(t, nu=k)) / lim[k - 1]).max() ** (1.0 / k) for k in (1, 2, 3)]
        per[i] = max(r)
    return {"max_ratio": float(per.max()), "min_interval_ratio": float(per.min()),
            "samples_per_interval": SAMPLES_PER_INTERVAL}


def kkt_check(p: Problem, dt: np.ndarray) -> dict:
    """First-order optimality at dt: min ||J_A^T lam + 1|| over lam >= 0 on the active rows.

    J is a dense central difference; a residual near 0 means no feasible direction shortens
    the path to first order (Farkas), i.e. a KKT point of min sum(dt) s.t. c(dt) <= 1.
    """
    c = p.rows(dt)[0]
    active = c >= 1.0 - ACTIVE
    jac = p.dense_jacobian(dt, central=True)[active]
    lam, res = nnls(jac.T, -np.ones(p.m), maxiter=50 * p.m)
    seg = p.segment_ratio(c)
    return {"residual": float(res / math.sqrt(p.m)), "active_rows": int(active.sum()),
            "active_with_multiplier": int((lam > 1e-9).sum()),
            "exact_min_interval_ratio": float(seg.min()),
            "intervals_with_active_row": int((seg >= 1.0 - ACTIVE).sum())}


def solve(q: np.ndarray, degree: int, lim: np.ndarray, count: int, seed: int) -> dict:
    """Best of `count` SLP starts, its band check and its verification."""
    p = Problem(q, degree, lim)
    band = BAND[degree]
    runs, band_error = [], 0.0
    for name, start in starts(p, count, seed):
        c0 = p.rows(start)[0]
        dense = p.dense_jacobian(start)
        grouped = p.jacobian(start, c0, band).toarray()
        band_error = max(band_error, float(np.abs(grouped - dense).max() / np.abs(dense).max()))
        run = slp(p, start, band)
        run["start"], run["start_total"] = name, float(start.sum())
        fine = polish(p, np.array(run["intervals"]), band)
        run["polish"] = {k: v for k, v in fine.items() if k != "intervals"}
        if fine["total_time"] < run["total_time"]:
            run["slp_total"], run["total_time"] = run["total_time"], fine["total_time"]
            run["intervals"] = fine["intervals"]
        runs.append(run)
    best = min(runs, key=lambda r: r["total_time"])
    dt = np.array(best["intervals"])
    verify = dense_check(q, dt, degree, lim) | kkt_check(p, dt)
    verify["band"], verify["band_relative_error"] = band, band_error
    agree = sum(r["total_time"] <= best["total_time"] * (1 + 1e-6) for r in runs)
    verify["starts_within_1e-6"] = agree
    return {"total_time": best["total_time"], "intervals": best["intervals"],
            "verification": verify,
            "starts": [{k: v for k, v in r.items() if k != "intervals"} for r in runs]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default=",".join(map(str, SIZES)))
    ap.add_argument("--forms", default=",".join(FORMS))
    ap.add_argument("--starts", type=int, default=0, help="starts per problem (0: STARTS)")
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
            t0 = time.perf_counter()
            count = args.starts or STARTS.get(n_via, 2)
            entry = {"n_via": n_via, "form": form, "degree": FORMS[form]}
            entry |= solve(q, FORMS[form], lim, count, SEED + n_via)
            data["problems"] = [
                p for p in data["problems"] if (p["n_via"], p["form"]) != (n_via, form)
            ] + [entry]
            totals = ", ".join(f"{r['total_time']:.6f}" for r in entry["starts"])
            v = entry["verification"]
            print(f"{n_via:4d} via points {form:14s} T = {entry['total_time']:.6f} s "
                  f"(starts: {totals}; {time.perf_counter() - t0:.0f} s) dense max "
                  f"{v['max_ratio'] - 1:+.1e}, min interval {v['min_interval_ratio']:.6f}, "
                  f"KKT {v['residual']:.1e}, band error {v['band_relative_error']:.1e}",
                  flush=True)
            args.out.parent.mkdir(parents=True, exist_ok=True)
            tmp = args.out.with_suffix(".tmp")
            tmp.write_text(json.dumps(data, indent=1) + "\n")
            tmp.replace(args.out)


if __name__ == "__main__":
    main()
