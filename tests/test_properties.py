"""Property tests of the planner: every trajectory it returns meets its limits (issue 7).

For random joint via points (2 to 30, and runs with 200, 500 and 1000), random limits, both spline
degrees and every method, the plan returned by `hstraj.planner.plan_joints`:

- passes through its via points (1e-9 rad);
- respects every limit, checked independently of hstraj.spline:
  - the exported CSV samples read back with the csv module: |v|, |a|, |j| at every
    sample, and between samples the Lipschitz and trapezoid bounds that the limits imply
    for the sampled positions and velocities;
  - the exact peaks of the spline rebuilt from the result's via times and via points in
    extended precision (`ExtendedReference`: Hermite form, np.longdouble, extremes at
    the roots of the next derivative): every ratio <= 1 + 1e-9, no allowance;
  - scipy's ``make_interp_spline`` rebuilt the same way, maximised on a dense grid refined
    by ``minimize_scalar``, to its own floating-point resolution;
- never has an interval below its Eq. (14) lower bound (computed here from the via points);
- is reproducible: the same seed gives bit-identical intervals;
- reports ``feasible`` truthfully: False exactly when the path leaves the joint range.

The nasty cases are drawn on purpose: repeated consecutive via points (one joint, or all
joints, not moving), one joint moving while the others stay still, a nearly zero segment
next to a long one, a path where nothing moves at all.

The default run is short and derandomised (reproducible); ``HSTRAJ_EXPLORE=N`` runs N times
the examples with fresh random data.
"""

from __future__ import annotations

import csv
import json
import math
import os
import tempfile
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from numpy.typing import NDArray
from scipy.interpolate import BSpline, make_interp_spline
from scipy.optimize import minimize_scalar

from hstraj.planner import METHODS, PlanResult, plan_joints
from hstraj.timing.limits import Limits

# The forms with knots at the via points only, whose independent rebuilds below (scipy's
# make_interp_spline, the extended-precision reference) put knots there too. The default
# "cubic" (extra knots in the first and last intervals) is checked against scipy on its own
# knots in test_endknots.py.
SPLINES = {"cubic-paper": 3, "quintic": 5}
RATIO_TOL = 1e-9  # the bound: peak / limit <= 1 + 1e-9
VIA_TOL = 1e-9  # [rad]
SAMPLES = 2500  # exported samples per trajectory (rate = SAMPLES / T)
GRID = 129  # reference grid points per segment, before local refinement

_EXPLORE = int(os.environ.get("HSTRAJ_EXPLORE", "0") or 0)


def _settings(examples: int) -> settings:
    return settings(
        max_examples=examples * (_EXPLORE or 1),
        deadline=None,
        derandomize=not _EXPLORE,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )


# --------------------------------------------------------------------------------------------
# Strategies
# --------------------------------------------------------------------------------------------

NASTY = (
    "plain",
    "repeated_point",  # two identical consecutive via points: all joints still for a segment
    "joint_still",  # one joint does not move in one segment
    "one_joint_moves",  # one joint moves, every other joint stays where it is
    "long_short",  # a nearly zero segment beside a long one
    "nothing_moves",  # every via point the same
)


@dataclass(frozen=True)
class JointProblem:
    """One random planning problem."""

    q_via: NDArray[np.float64]
    limits: Limits
    nasty: str

    def __repr__(self) -> str:  # hypothesis prints this on failure: make it reusable
        lim = self.limits
        return (
            f"JointProblem(nasty={self.nasty!r}, q_via=np.array({self.q_via.tolist()!r}), "
            f"V={lim.velocity.tolist()}, A={lim.acceleration.tolist()}, "
            f"J={lim.jerk.tolist()}, lower={_list(lim.position_lower)}, "
            f"upper={_list(lim.position_upper)})"
        )


def _list(a: NDArray[np.float64] | None) -> list[float] | None:
    return None if a is None else a.tolist()


# Joint positions [rad]: 0 or at least 1e-9 in magnitude. (Motions of 1e-286 rad underflow
# in the spline's peak computation and end in a SplineError: a clear error, not a plan.)
_angle = st.one_of(
    st.just(0.0),
    st.floats(1e-9, 3.0).flatmap(lambda x: st.sampled_from([x, -x])),
)


@st.composite
def joint_problems(draw: st.DrawFn, max_via: int = 30) -> JointProblem:
    n_joints = draw(st.integers(1, 6), label="n_joints")
    n_via = draw(st.integers(2, max_via), label="n_via")
    q = np.array(draw(arrays(np.float64, (n_via, n_joints), elements=_angle)), dtype=float)
    nasty = draw(st.sampled_from(NASTY), label="nasty")
    i = draw(st.integers(0, n_via - 2), label="segment")
    j = draw(st.integers(0, n_joints - 1), label="joint")
    if nasty == "repeated_point":
        q[i + 1] = q[i]
    elif nasty == "joint_still":
        q[i + 1, j] = q[i, j]
    elif nasty == "one_joint_moves":
        others = [k for k in range(n_joints) if k != j]
        q[:, others] = q[0, others]
    elif nasty == "long_short":
        tiny = draw(st.floats(1e-7, 1e-3), label="tiny")
        q[i + 1] = q[i] + tiny
        if i + 2 < n_via:
            q[i + 2] = q[i + 1] + draw(st.sampled_from([-3.0, 3.0]), label="long")
    elif nasty == "nothing_moves":
        q[:] = q[0]

    def positive(lo: float, hi: float, label: str) -> NDArray[np.float64]:
        values = draw(
            st.lists(st.floats(lo, hi), min_size=n_joints, max_size=n_joints), label=label
        )
        return np.array(values)

    velocity = positive(0.1, 10.0, "velocity")
    acceleration = positive(0.1, 20.0, "acceleration")
    jerk = positive(0.1, 100.0, "jerk")
    lower = upper = None
    if draw(st.booleans(), label="position_limits"):
        margin = draw(st.sampled_from([0.0, 0.05, 1.0, 10.0]), label="margin")
        lower = q.min(axis=0) - margin
        upper = q.max(axis=0) + margin
    return JointProblem(q, Limits(velocity, acceleration, jerk, lower, upper), nasty)


# --------------------------------------------------------------------------------------------
# Independent references
# --------------------------------------------------------------------------------------------


def eq14(q_via: NDArray[np.float64], velocity: NDArray[np.float64]) -> NDArray[np.float64]:
    """Eq. (14): lb_i = max_j |q_{i+1,j} - q_{i,j}| / V_j, written out with loops."""
    out = np.zeros(q_via.shape[0] - 1)
    for i in range(q_via.shape[0] - 1):
        out[i] = max(abs(q_via[i + 1, k] - q_via[i, k]) / velocity[k] for k in range(len(velocity)))
    return out


def reference_spline(
    via_times: NDArray[np.float64], q_via: NDArray[np.float64], degree: int
) -> BSpline:
    """scipy's interpolating spline of the given degree, rest to rest at both ends.

    For odd degree with end derivatives given, ``make_interp_spline`` puts the knots at the
    data sites with the end knots repeated degree + 1 times: the paper's Eq. (6) knot vector,
    and with Eq. (8)-(9) the same unique spline.
    """
    zeros = np.zeros(q_via.shape[1])
    ends = [(order, zeros) for order in range(1, (degree - 1) // 2 + 1)]
    return make_interp_spline(via_times, q_via, k=degree, bc_type=(ends, ends))


def exact_extremes(
    spline: BSpline, via_times: NDArray[np.float64], order: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Min and max of the order-th derivative per joint: dense grid, then Brent refinement."""
    f = spline.derivative(order) if order else spline
    n_joints = spline.c.shape[1]
    m = via_times.shape[0] - 1
    u = np.linspace(0.0, 1.0, GRID)
    # (m, GRID) times; the end points of every segment are on the grid
    grid = via_times[:-1, None] + np.diff(via_times)[:, None] * u[None, :]
    values = f(grid.ravel()).reshape(m, GRID, n_joints)
    lo = values.min(axis=(0, 1))
    hi = values.max(axis=(0, 1))
    for sign, best in ((1.0, hi), (-1.0, lo)):
        for k in range(n_joints):
            seg_best = sign * values[:, :, k]
            top = seg_best.max()
            span = max(abs(top), 1e-300)
            for s in np.flatnonzero(seg_best.max(axis=1) >= top - 1e-2 * span):
                g = int(np.argmax(seg_best[s]))
                a = grid[s, max(g - 1, 0)]
                b = grid[s, min(g + 1, GRID - 1)]
                if not b > a:
                    continue
                res = minimize_scalar(
                    lambda t, k=k, sign=sign: -sign * float(f(t)[k]),
                    bounds=(a, b),
                    method="bounded",
                    options={"xatol": 1e-13 * max(1.0, via_times[-1])},
                )
                value = -float(res.fun)
                if value > sign * best[k]:
                    best[k] = sign * value
    return lo, hi


class ExtendedReference:
    """The interpolating spline rebuilt in extended precision (np.longdouble), Hermite form.

    Independent of hstraj.spline: on segment i, q is the polynomial of degree p in
    tau = (t - t_i) / h_i that takes the via points and the (unknown) knot derivatives of
    orders 1..r (r = 1 cubic, 2 quintic) at both ends; the unknowns solve the continuity of
    the derivatives of orders r + 1 .. p - 1 at the interior knots (C2 cubic, C4 quintic,
    which with Eq. (6)-(9) is the same unique spline), rest to rest at both ends. The dense
    system is solved by Gaussian elimination with partial pivoting in 64-bit-mantissa
    arithmetic; the peaks are exact: segment ends and the real roots of the next derivative.
    scipy's B-spline form cannot serve for this: where intervals are very disparate its
    high derivatives lose digits to differences of nearly equal control points (seen:
    2e-8 relative on a jerk peak), above the 1e-9 the issue asks for.
    """

    def __init__(self, via_times: NDArray[np.float64], q_via: NDArray[np.float64], degree: int):
        ld = np.longdouble
        p, r = degree, (degree - 1) // 2
        self.p = p
        self.t = np.asarray(via_times, dtype=ld)
        h = np.diff(self.t)
        m, n = h.shape[0], q_via.shape[1]
        self.h = h
        # E maps power coefficients c_0..c_p to [f(0), f'(0) .. f^(r)(0), f(1) .. f^(r)(1)]
        # (tau derivatives); its inverse is exact in rationals.
        rows = []
        for at in (0, 1):
            for o in range(r + 1):
                rows.append([_dcoef(k, o) * (at ** (k - o) if k >= o else 0) for k in range(p + 1)])
        einv = _rational_inverse(rows)
        self.einv = np.array([[ld(x.numerator) / ld(x.denominator) for x in row] for row in einv])
        n_unk = r * (m - 1)
        qv = np.asarray(q_via, dtype=ld)
        # data of segment i (tau units): [q_i, h q'_i, h^2 q''_i.., q_i+1, h q'_i+1, ..]
        coef = np.zeros((m, n, p + 1), dtype=ld)
        if n_unk:
            a_mat = np.zeros((n_unk, n_unk), dtype=ld)
            b_vec = np.zeros((n_unk, n), dtype=ld)
            row = 0
            for k in range(1, m):  # interior knot k: segment k-1 (tau=1) meets segment k (0)
                for o in range(r + 1, p):
                    for seg, tau, sign in ((k - 1, 1, 1.0), (k, 0, -1.0)):
                        # d^o/dt^o of segment seg at tau, as a row over its Hermite data
                        deriv = np.array(
                            [_dcoef(c, o) * (tau ** (c - o) if c >= o else 0)
                             for c in range(p + 1)],
                            dtype=ld,
                        )
                        weights = (deriv @ self.einv) * (sign / h[seg] ** o)
                        for slot, w in enumerate(weights):
                            end, order = divmod(slot, r + 1)
                            knot = seg + end
                            value = w * h[seg] ** order
                            if order == 0:  # relative to the segment's start: no
                                # cancellation of large positions in a derivative
                                b_vec[row] -= value * (qv[knot] - qv[seg])
                            elif 0 < knot < m:  # end knots: rest, zero
                                a_mat[row, (knot - 1) * r + order - 1] += value
                    row += 1
            unknown = _solve(a_mat, b_vec)  # (n_unk, n)
        knot_d = np.zeros((m + 1, r, n), dtype=ld)
        if n_unk:
            knot_d[1:m] = unknown.reshape(m - 1, r, n)
        for i in range(m):
            data = np.zeros((p + 1, n), dtype=ld)
            for end in (0, 1):
                data[end * (r + 1)] = qv[i + end] - qv[i]  # exact; q_i is added back below
                for order in range(1, r + 1):
                    data[end * (r + 1) + order] = knot_d[i + end, order - 1] * h[i] ** order
            coef[i] = (self.einv @ data).T
            coef[i, :, 0] += qv[i]
        self.coef = coef  # (m, n, p + 1), q = sum_k coef[..., k] tau^k

    def derivative_coefficients(self, order: int) -> NDArray[np.longdouble]:
        """(m, n, p + 1 - order) power coefficients in tau of d^order q / dt^order."""
        p = self.p
        scale = np.array([_dcoef(k, order) for k in range(order, p + 1)], dtype=np.longdouble)
        g = (1 / self.h) ** order
        return self.coef[:, :, order:] * scale * g[:, None, None]

    def __call__(self, t: NDArray[np.float64], order: int = 0) -> NDArray[np.float64]:
        """Evaluate at times t (N,) -> (N, n), in float64."""
        tt = np.asarray(t, dtype=np.longdouble)
        seg = np.clip(np.searchsorted(self.t, tt, side="right") - 1, 0, len(self.h) - 1)
        tau = (tt - self.t[seg]) / self.h[seg]
        c = self.derivative_coefficients(order)[seg]  # (N, n, d)
        out = np.zeros(c.shape[:2], dtype=np.longdouble)
        for k in range(c.shape[2] - 1, -1, -1):
            out = out * tau[:, None] + c[:, :, k]
        return out.astype(float)

    def extremes(self, order: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Exact min and max per joint of d^order q / dt^order over [0, T]."""
        c = self.derivative_coefficients(order)  # (m, n, d)
        m, n, d = c.shape
        lo = np.full(n, np.inf)
        hi = np.full(n, -np.inf)
        for i in range(m):
            for j in range(n):
                poly = c[i, j]
                cands = [np.longdouble(0), np.longdouble(1)]
                if d >= 3:  # a non-constant derivative: interior extremes at its roots
                    dpoly = poly[1:] * np.arange(1, d, dtype=np.longdouble)
                    if np.any(dpoly != 0):
                        top = np.max(np.abs(dpoly))
                        roots = np.roots((dpoly / top).astype(float)[::-1])
                        for root in roots[np.abs(roots.imag) < 1e-7].real:
                            x = np.longdouble(root)
                            for _ in range(3):  # Newton polish in extended precision
                                f, df = _horner(dpoly, x), _horner(dpoly[1:] * np.arange(
                                    1, d - 1, dtype=np.longdouble), x)
                                if df != 0:
                                    x = x - f / df
                            if 0 < x < 1:
                                cands.append(x)
                values = [float(_horner(poly, x)) for x in cands]
                # and a grid, as a check of the root finding
                grid = np.linspace(0, 1, 33, dtype=np.longdouble)
                gvals = np.zeros_like(grid)
                for k in range(d - 1, -1, -1):
                    gvals = gvals * grid + poly[k]
                lo[j] = min(lo[j], *values)
                hi[j] = max(hi[j], *values)
                span = max(abs(lo[j]), abs(hi[j]), 1e-300)
                assert float(gvals.max()) <= hi[j] + 1e-12 * span
                assert float(gvals.min()) >= lo[j] - 1e-12 * span
        return lo, hi


def _dcoef(k: int, o: int) -> int:
    """d^o/dx^o x^k = _dcoef(k, o) x^(k - o)."""
    return math.perm(k, o) if k >= o else 0


def _horner(c: NDArray[np.longdouble], x: np.longdouble) -> np.longdouble:
    out = np.longdouble(0)
    for value in c[::-1]:
        out = out * x + value
    return out


def _rational_inverse(rows: list[list[int]]) -> list[list[Fraction]]:
    size = len(rows)
    a = [[Fraction(v) for v in row] + [Fraction(int(i == j)) for j in range(size)]
         for i, row in enumerate(rows)]
    for col in range(size):
        piv = next(r for r in range(col, size) if a[r][col] != 0)
        a[col], a[piv] = a[piv], a[col]
        a[col] = [v / a[col][col] for v in a[col]]
        for r in range(size):
            if r != col and a[r][col] != 0:
                f = a[r][col]
                a[r] = [x - f * y for x, y in zip(a[r], a[col], strict=True)]
    return [row[size:] for row in a]


def _solve(a: NDArray[np.longdouble], b: NDArray[np.longdouble]) -> NDArray[np.longdouble]:
    """Gaussian elimination with partial pivoting, in the arrays' precision.

    Rows and columns are equilibrated first (the unknowns are knot derivatives of orders 1
    and 2 beside intervals from 0.1 ms to minutes: unscaled, the columns differ by 1e10).
    """
    a, b = a.copy(), b.copy()
    col = np.ones(a.shape[1], dtype=a.dtype)
    for _ in range(3):
        rows = np.max(np.abs(a), axis=1)
        a /= rows[:, None]
        b /= rows[:, None]
        cols = np.max(np.abs(a), axis=0)
        a /= cols[None, :]
        col /= cols
    x = _eliminate(a, b)
    return x * col[:, None]


def _eliminate(a: NDArray[np.longdouble], b: NDArray[np.longdouble]) -> NDArray[np.longdouble]:
    size = a.shape[0]
    for col in range(size):
        piv = col + int(np.argmax(np.abs(a[col:, col])))
        if piv != col:
            a[[col, piv]] = a[[piv, col]]
            b[[col, piv]] = b[[piv, col]]
        f = a[col + 1 :, col] / a[col, col]
        a[col + 1 :, col:] -= f[:, None] * a[col, col:]
        b[col + 1 :] -= f[:, None] * b[col]
    x = np.zeros_like(b)
    for row in range(size - 1, -1, -1):
        x[row] = (b[row] - a[row, row + 1 :] @ x[row + 1 :]) / a[row, row]
    return x


@dataclass(frozen=True)
class Exported:
    """The CSV export read back with the csv module."""

    time: NDArray[np.float64]
    position: NDArray[np.float64]
    velocity: NDArray[np.float64]
    acceleration: NDArray[np.float64]
    jerk: NDArray[np.float64]


def read_back(result: PlanResult, folder: Path) -> tuple[Exported, dict]:
    duration = result.trajectory.duration
    rate = SAMPLES / duration
    csv_path = result.trajectory.to_csv(folder / "trajectory.csv", rate)
    json_path = result.trajectory.to_json(folder / "trajectory.json", rate)
    with open(csv_path, newline="", encoding="utf-8") as handle:
        rows = list(csv.reader(handle))
    header, body = rows[0], np.array([[float(x) for x in r] for r in rows[1:]])
    names = result.joint_names
    assert header == ["time"] + [f"{n}_{s}" for n in names for s in ("pos", "vel", "acc", "jerk")]
    block = body[:, 1:].reshape(body.shape[0], len(names), 4)
    exported = Exported(body[:, 0], *(block[:, :, i] for i in range(4)))
    with open(json_path, encoding="utf-8") as handle:
        doc = json.load(handle)
    return exported, doc


# --------------------------------------------------------------------------------------------
# The checks
# --------------------------------------------------------------------------------------------


def check_plan(result: PlanResult, problem: JointProblem, degree: int, max_evals: int) -> None:
    q, lim = problem.q_via, problem.limits
    n_via, n_joints = q.shape
    dt = np.asarray(result.intervals)
    vt = np.asarray(result.via_times)

    # -- shape and bookkeeping, and no NaN anywhere
    assert dt.shape == (n_via - 1,) and vt.shape == (n_via,)
    assert np.all(np.isfinite(dt)) and np.all(dt > 0)
    assert math.isfinite(result.total_time)
    np.testing.assert_allclose(vt, np.concatenate(([0.0], np.cumsum(dt))), rtol=1e-12, atol=0)
    assert result.total_time == pytest.approx(dt.sum(), rel=1e-12)
    assert result.trajectory.duration == result.total_time  # to the bit (issue 12 item 2)
    for r in result.peak_ratio.values():
        assert np.all(np.isfinite(r))
    # max_evals caps every evaluation of the plan, its set-up included
    assert result.evaluations <= max_evals

    # -- Eq. (14): no interval is shorter than its slowest joint's move at full speed
    lb = eq14(q, lim.velocity)
    assert np.all(dt >= lb * (1.0 - 1e-12)), (dt, lb)
    assert result.total_time >= lb.sum() * (1.0 - 1e-12)

    # -- via points, through the trajectory object and the JSON export
    at_via = result.trajectory(vt, 0)
    assert np.abs(at_via - q).max() <= VIA_TOL
    with tempfile.TemporaryDirectory() as tmp:
        exported, doc = read_back(result, Path(tmp))
    assert set(doc) == {"header", "joint_names", "points"}  # a pure JointTrajectory
    assert doc["joint_names"] == list(result.joint_names)
    np.testing.assert_array_equal([pt["positions"] for pt in doc["points"]], exported.position)

    # -- the grid: k / rate up to the first grid time >= T, which holds the rest state
    t = exported.time
    T = result.total_time
    np.testing.assert_array_equal(t, np.arange(t.size) / (SAMPLES / T))
    assert t[-1] >= T > t[-2]
    if t[-1] > T:
        assert np.abs(exported.position[-1] - q[-1]).max() <= VIA_TOL
        for held in (exported.velocity, exported.acceleration, exported.jerk):
            assert np.all(held[-1] == 0.0)
    inside = t <= T
    t, p, v, a, j = (
        x[inside] for x in (t, exported.position, exported.velocity, exported.acceleration,
                            exported.jerk)
    )
    # The floating-point resolution of the float64 spline the samples come from: positions
    # of size |q| carry a rounding of eps |q|, which the k-th derivative over the shortest
    # interval amplifies by 1 / h^k; and a solve loses digits when the intervals are very
    # disparate (the B-spline collocation form, which the exports used before, lost 5e-5 rad
    # on a 250 rad swing for 1 ms beside 400 s; the Hermite form they use now keeps 1e-9
    # relative there, `test_export_accuracy_for_disparate_intervals`): the allowance
    # eps |q| ratio^1.5, amplified the same way, stays as a bound. For ordinary timings both
    # are < 1e-12 relative. Sampled values are checked to this resolution; the exact peaks of the
    # extended-precision rebuild are checked without any allowance.
    mag = 1.0 + max(np.abs(q).max(), np.abs(p).max())
    eps = np.finfo(float).eps
    noise = (1e3 + 100 * (dt.max() / dt.min()) ** 1.5) * eps * mag / dt.min() ** np.arange(4)
    limit = {1: lim.velocity, 2: lim.acceleration, 3: lim.jerk}
    one = 1.0 + RATIO_TOL

    # -- the exported samples, read back: the limits at every sample ...
    assert t[0] == 0.0 and np.all(np.diff(t) > 0)
    assert np.abs(p[0] - q[0]).max() <= VIA_TOL
    for order, sampled in ((1, v), (2, a), (3, j)):
        bound = limit[order] * one + noise[order]
        assert np.all(np.abs(sampled) <= bound), (order, np.abs(sampled).max(axis=0) / bound)
    # rest to rest at both ends
    ends = result.trajectory(np.array([0.0, T]))
    assert np.abs(ends - q[[0, -1]]).max() <= VIA_TOL
    ends = [result.trajectory(np.array([0.0, T]), order) for order in (1, 2)]
    assert np.all(np.abs(v[0]) <= 1e-9 * lim.velocity + noise[1])
    assert np.all(np.abs(ends[0]) <= 1e-9 * lim.velocity + noise[1])
    if degree == 5:
        assert np.all(np.abs(a[0]) <= 1e-9 * lim.acceleration + noise[2])
        assert np.all(np.abs(ends[1]) <= 1e-9 * lim.acceleration + noise[2])
    # ... and between samples: a function whose derivative is bounded by L changes by at most
    # L h over a step h, and the trapezoid rule integrates it within L h^2 / 4.
    h = np.diff(t)[:, None]
    steps = [np.diff(x, axis=0) for x in (p, v, a)]
    for order in (1, 2, 3):
        bound = h * (limit[order] * one + noise[order]) + 2.0 * noise[order - 1]
        assert np.all(np.abs(steps[order - 1]) <= bound), order
    for order, (x, dx) in ((1, (v, steps[0])), (2, (a, steps[1]))):
        trap = np.abs(dx - h * (x[1:] + x[:-1]) / 2.0)
        bound = (
            (limit[order + 1] * one + noise[order + 1]) * h**2 / 4.0
            + 2.0 * noise[order - 1]
            + h * noise[order]
        )
        assert np.all(trap <= bound), (order, (trap / bound).max())

    # -- independent rebuilds from (via_times, via points): they are the exported trajectory
    # cubic jerk jumps at the via points; compare it off the knots only
    off_knots = np.min(np.abs(t[:, None] - vt[None, :]), axis=1) > 1e-9 * vt[-1]
    exact = ExtendedReference(vt, q, degree)
    ref = reference_spline(vt, q, degree)
    scale = {0: mag, 1: lim.velocity, 2: lim.acceleration, 3: lim.jerk}
    # ... and so is result.json's B-spline (degree, knots, control points), rebuilt by scipy
    form = result.to_dict()["trajectory"]
    np.testing.assert_allclose(form["via_times"], vt, rtol=0, atol=1e-12)
    bspline = BSpline(np.array(form["bspline"]["knots"]),
                      np.array(form["bspline"]["control_points"]), degree)
    for order, sampled in enumerate((p, v, a, j)):
        keep = off_knots if (degree == 3 and order == 3) else slice(None)
        tol = 1e-9 * scale[order] + noise[order]
        err = np.abs(sampled[keep] - exact(t[keep], order))
        assert np.all(err <= tol), (order, err.max())
        err = np.abs(sampled[keep] - (ref.derivative(order) if order else ref)(t[keep]))
        assert np.all(err <= 2 * tol), (order, err.max())
        err = np.abs(sampled[keep] - bspline(t[keep], nu=order))
        assert np.all(err <= 2 * tol), ("bspline", order, err.max())

    # -- the exact peaks meet every limit: extended precision, no allowance for rounding ...
    ratios = {}
    for order, key in ((1, "velocity"), (2, "acceleration"), (3, "jerk")):
        lo, hi = exact.extremes(order)
        ratios[key] = np.maximum(np.abs(lo), np.abs(hi)) / limit[order]
        assert np.all(ratios[key] <= one), (key, ratios[key])
        # the planner's own reported ratios agree with them
        np.testing.assert_allclose(
            result.peak_ratio[key], ratios[key], rtol=1e-6,
            atol=1e-9 + noise[order] / limit[order].min(),
        )
        # ... and so do scipy's B-spline's, maximised on a dense grid and refined by Brent,
        # to its own rounding
        lo, hi = exact_extremes(ref, vt, order)
        assert np.all(np.maximum(np.abs(lo), np.abs(hi)) <= limit[order] * one + 2 * noise[order])
    pmin, pmax = exact.extremes(0)
    excess = np.zeros(n_joints)
    if lim.position_lower is not None:
        excess = np.maximum(excess, lim.position_lower - pmin)
    if lim.position_upper is not None:
        excess = np.maximum(excess, pmax - lim.position_upper)

    # -- the verdict is true: feasible exactly when the path stays in the joint range
    if result.feasible:
        assert np.all(excess <= 1e-9), excess
        if lim.position_lower is not None:
            assert np.all(p >= lim.position_lower - 1e-9)
            assert np.all(p <= lim.position_upper + 1e-9)
    else:
        assert np.any(excess > -1e-9), "reported infeasible but every limit holds"
        assert "breaks a limit" in result.message


def _plan(problem: JointProblem, spline: str, method: str, max_evals: int) -> PlanResult:
    return plan_joints(
        problem.q_via, problem.limits, spline=spline, method=method, seed=7, max_evals=max_evals
    )


# --------------------------------------------------------------------------------------------
# The properties
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("spline", sorted(SPLINES))
@_settings(8)
@given(problem=joint_problems(), max_evals=st.sampled_from([40, 300]))
def test_every_plan_meets_its_limits(
    spline: str, method: str, problem: JointProblem, max_evals: int
) -> None:
    result = _plan(problem, spline, method, max_evals)
    check_plan(result, problem, SPLINES[spline], max_evals)


@_settings(12)
@given(
    problem=joint_problems(max_via=12),
    spline=st.sampled_from(sorted(SPLINES)),
    method=st.sampled_from(METHODS),
)
def test_same_seed_same_plan(problem: JointProblem, spline: str, method: str) -> None:
    first = _plan(problem, spline, method, 200)
    second = _plan(problem, spline, method, 200)
    assert np.array_equal(first.intervals, second.intervals)
    assert first.total_time == second.total_time
    assert first.feasible == second.feasible


# --------------------------------------------------------------------------------------------
# Explicit nasty cases (not left to chance)
# --------------------------------------------------------------------------------------------


def _limits(n: int, lower: float | None = None, upper: float | None = None) -> Limits:
    lo = None if lower is None else np.full(n, lower)
    hi = None if upper is None else np.full(n, upper)
    return Limits(np.full(n, 1.5), np.full(n, 3.0), np.full(n, 10.0), lo, hi)


NASTY_PATHS = {
    "repeated_point": np.array([[0.0, 0.0], [1.0, -1.0], [1.0, -1.0], [0.0, 0.5]]),
    "joint_still": np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [0.5, 1.0]]),
    "one_joint_moves": np.array([[0.2, 0.0, -1.0], [0.2, 2.0, -1.0], [0.2, -1.0, -1.0]]),
    "long_short": np.array([[0.0, 0.0], [1e-6, 0.0], [3.0, -3.0], [3.0 + 1e-7, -3.0]]),
    "nothing_moves": np.zeros((5, 3)),
    "two_points": np.array([[0.0], [2.5]]),
}


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("spline", sorted(SPLINES))
@pytest.mark.parametrize("name", sorted(NASTY_PATHS))
def test_nasty_paths(name: str, spline: str, method: str) -> None:
    q = NASTY_PATHS[name]
    problem = JointProblem(q, _limits(q.shape[1], -10.0, 10.0), name)
    result = _plan(problem, spline, method, 300)
    check_plan(result, problem, SPLINES[spline], 300)
    assert result.feasible


def test_two_hundred_via_points(rng: np.random.Generator) -> None:
    q = np.cumsum(rng.uniform(-0.4, 0.4, (200, 6)), axis=0)
    q[50] = q[49]  # a segment where nothing moves
    q[120:140, 2] = q[120, 2]  # one joint resting for a while
    problem = JointProblem(q, _limits(6), "200 via points")
    for spline in sorted(SPLINES):
        for method in ("nhs", "sqp"):
            result = _plan(problem, spline, method, 150)
            check_plan(result, problem, SPLINES[spline], 150)
            assert result.feasible


@pytest.mark.parametrize("spline", sorted(SPLINES))
@pytest.mark.parametrize("n_via", [500])
def test_long_paths_meet_their_limits(n_via: int, spline: str, rng: np.random.Generator) -> None:
    """The default method (its sparse path) on 500 via points (issue 15), with a nasty
    stretch: a repeated via point and one joint resting for a while. (check_plan costs
    minutes at 1000 via points: the test below checks that size more cheaply.)"""
    q = np.cumsum(rng.uniform(-0.4, 0.4, (n_via, 6)), axis=0)
    q[n_via // 4] = q[n_via // 4 - 1]
    q[n_via // 2 : n_via // 2 + 30, 2] = q[n_via // 2, 2]
    problem = JointProblem(q, _limits(6, -1e3, 1e3), f"{n_via} via points")
    result = plan_joints(q, problem.limits, spline=spline, max_evals=40)
    check_plan(result, problem, SPLINES[spline], 40)
    assert result.feasible


@pytest.mark.slow
@pytest.mark.parametrize("spline", sorted(SPLINES))
def test_a_thousand_via_points_keep_the_one_plan_properties(
    spline: str, rng: np.random.Generator
) -> None:
    """1000 via points (issue 15), the properties that one plan can show, checked cheaply:
    sound intervals (positive, finite, above Eq. 14, summing to T), through the via points,
    equal to scipy's rebuild, within every limit by the exact peaks of that rebuild (the
    independent candidates of benchmarks/reference_long_paths.py: segment ends and the
    roots of the next derivative), the planner's ratios equal to those, and a time-scaling
    invariant spline (the planner's final stretch relies on it). check_plan's
    extended-precision rebuild and Brent refinement, minutes at this size, are left to the
    500-point test above."""
    import importlib
    import sys

    from hstraj.spline.piecewise import interpolate

    n_via = 1000
    q = np.cumsum(rng.uniform(-0.4, 0.4, (n_via, 6)), axis=0)
    q[n_via // 4] = q[n_via // 4 - 1]
    q[n_via // 2 : n_via // 2 + 30, 2] = q[n_via // 2, 2]
    lim = _limits(6, -1e3, 1e3)
    degree = SPLINES[spline]
    result = plan_joints(q, lim, spline=spline, max_evals=40)
    assert result.feasible
    dt, vt = np.asarray(result.intervals), np.asarray(result.via_times)
    assert dt.shape == (n_via - 1,) and np.all(np.isfinite(dt)) and np.all(dt > 0)
    assert np.all(dt >= eq14(q, lim.velocity) * (1.0 - 1e-12))
    np.testing.assert_allclose(vt, np.concatenate(([0.0], np.cumsum(dt))), rtol=1e-12, atol=0)
    assert result.total_time == pytest.approx(dt.sum(), rel=1e-12)
    assert np.abs(result.trajectory(vt, 0) - q).max() <= VIA_TOL
    # the trajectory is scipy's spline, on 8 points inside every interval
    t = (vt[:-1, None] + dt[:, None] * np.linspace(0.05, 0.95, 8)).ravel()
    ref = reference_spline(vt, q, degree)
    limit = {1: lim.velocity, 2: lim.acceleration, 3: lim.jerk}
    for order in range(4):
        scale = 1.0 + np.abs(q).max() if order == 0 else limit[order]
        err = np.abs(result.trajectory(t, order) - ref(t, nu=order)) / scale
        assert err.max() <= 1e-9, (order, err.max())
    # exact peaks of scipy's spline, by the independent candidates
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    try:
        candidates = importlib.import_module("reference_long_paths").candidate_values
    finally:
        sys.path.pop(0)
    for order, (key, values) in enumerate(
        zip(("velocity", "acceleration", "jerk"), candidates(q, dt, degree), strict=True), 1
    ):
        ratio = np.abs(values).max(axis=(0, 1, 2)) / limit[order]
        assert np.all(ratio <= 1.0 + RATIO_TOL), (key, ratio.max())
        np.testing.assert_allclose(result.peak_ratio[key], ratio, rtol=1e-7, atol=1e-12)
    # time scaling: the intervals stretched by c give q(t / c), its r-th derivative / c^r
    c = 1.7
    stretched = interpolate(q, c * dt, degree)
    for order in range(4):
        np.testing.assert_allclose(
            stretched(c * t, order), result.trajectory(t, order) / c**order,
            rtol=1e-9, atol=1e-9 * (1.0 if order == 0 else limit[order].max()))


def test_the_reference_is_not_the_code_under_test() -> None:
    """The checks above can fail: a plan whose intervals were shrunk breaks them."""
    q = NASTY_PATHS["joint_still"]
    problem = JointProblem(q, _limits(2), "shrunk")
    result = _plan(problem, "quintic", "nhs", 200)
    check_plan(result, problem, 5, 200)
    from dataclasses import replace

    from hstraj.spline.piecewise import interpolate
    from hstraj.trajectory import Trajectory

    fast = result.intervals * 0.98
    spline = interpolate(q, fast, 5)
    shrunk = replace(
        result,
        intervals=fast,
        via_times=np.asarray(spline.via_times),
        total_time=spline.duration,
        trajectory=Trajectory(spline, result.joint_names),
    )
    with pytest.raises(AssertionError):
        check_plan(shrunk, problem, 5, 200)


# --------------------------------------------------------------------------------------------
# Numerical robustness of the planner (regressions of what the properties found)
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("method", METHODS)
def test_ill_conditioned_candidates_do_not_end_the_run(method: str) -> None:
    """Candidates too disparate for the quintic solve rank as infeasible; the plan goes on.

    A repeated via point among long moves has an Eq. (14) lower bound of 1 ms beside
    intervals of a minute: the box holds candidates the spline refuses (SplineError), which
    used to abort the whole plan.
    """
    rng = np.random.default_rng(3)
    q = np.cumsum(rng.uniform(-3.0, 3.0, (40, 2)), axis=0)
    q[20] = q[19]
    problem = JointProblem(q, Limits(np.full(2, 0.1), np.full(2, 0.1), np.full(2, 0.1)), "")
    result = _plan(problem, "quintic", method, 200)
    check_plan(result, problem, 5, 200)
    assert result.feasible


@pytest.mark.parametrize("method", METHODS)
def test_a_path_that_barely_moves(method: str) -> None:
    """Motion of 1e-38 rad: the default upper bounds used to fall below the lower ones."""
    q = np.array([[1e-38, 0.0], [0.0, 0.0], [2e-38, 0.0]])
    problem = JointProblem(q, _limits(2), "")
    result = _plan(problem, "cubic-paper", method, 60)
    check_plan(result, problem, 3, 60)
    assert result.feasible


@pytest.mark.parametrize("spline", sorted(SPLINES))
def test_a_timing_that_breaks_a_limit_is_stretched_onto_it(spline: str) -> None:
    """SQP stopped by its budget at an infeasible start: the plan is stretched, not returned."""
    q = NASTY_PATHS["joint_still"]
    problem = JointProblem(q, _limits(2), "")
    result = plan_joints(q, problem.limits, spline=spline, method="sqp", x0=[0.2, 0.2, 0.2],
                         max_evals=3)  # 2 set up the box, 1 for SQP
    assert "stretched" in result.message and result.feasible
    check_plan(result, problem, SPLINES[spline], 3)
    assert max(r.max() for r in result.peak_ratio.values()) == pytest.approx(1.0, abs=1e-8)


def test_the_verdict_holds_for_disparate_intervals() -> None:
    """Intervals of 5.6 ms beside 80 s: the B-spline form's jerk was 3e-8 low.

    Found by the properties: the final stretch used the B-spline form's peaks only and left
    the true jerk peak 4.6e-8 above its limit. The verdict now reads the Hermite form, the
    one the trajectory evaluates; the extended-precision rebuild is the judge.
    """
    a = 0.99999
    q = np.full((16, 5), a)
    q[0, 0], q[5, 2] = 0.0, 0.1
    limits = Limits(np.full(5, 0.1), np.full(5, 0.1), np.full(5, 0.1))
    x0 = np.array([82.4, 2.07, 5.6e-3, 1.78, 68.3, 80.0, 2.99] + [5.6e-3] * 8) / 5.6
    result = plan_joints(q, limits, spline="cubic-paper", method="sqp", x0=x0, max_evals=3)
    assert "stretched" in result.message
    exact = ExtendedReference(result.via_times, q, 3)
    lo, hi = exact.extremes(3)
    assert np.maximum(-lo, hi).max() / 0.1 <= 1.0 + RATIO_TOL
    check_plan(result, JointProblem(q, limits, ""), 3, 3)


def test_export_accuracy_for_disparate_intervals() -> None:
    """Samples of an exported trajectory match the exact spline to 1e-9 relative.

    Intervals of 1 ms beside 400 s (a timing tsqp returned out of budget): the trajectory
    swings to 250 rad. Its B-spline collocation form was 5e-5 rad off mid-segment (2e-7
    relative); the Hermite form that Trajectory now evaluates and exports is not. Its
    B-spline control points (``to_bspline``), evaluated by scipy, are right too.
    """
    from hstraj.spline.piecewise import interpolate

    q = np.zeros((10, 5))
    q[4, 4], q[6, 3], q[8, 2] = 1.5, 2.42994579, 2.54008214
    dt = np.array([1.0018148e-03, 1.0018148e-03, 1.0018148e-03, 8.42516587, 7.8279698,
                   242.957462, 242.957712, 417.406811, 417.407947])
    from hstraj.trajectory import Trajectory

    traj = Trajectory(interpolate(q, dt, 5), [f"j{i}" for i in range(5)])
    exact = ExtendedReference(np.asarray(traj.via_times), q, 5)
    samples = traj.sample(3000.0 / traj.duration)
    inside = samples.time <= traj.duration
    t = samples.time[inside]
    mag = 1.0 + np.abs(samples.position).max()
    assert mag > 100.0  # the swing that the collocation form got wrong
    for order, arr in enumerate((samples.position, samples.velocity)):
        scale = mag if order == 0 else np.abs(arr).max()
        assert np.abs(arr[inside] - exact(t, order)).max() <= 1e-9 * scale, order
    form = traj.spline.to_bspline()
    rebuilt = BSpline(np.asarray(form.knots), np.asarray(form.control_points), 5)
    assert np.abs(rebuilt(t) - exact(t, 0)).max() <= 1e-9 * mag
