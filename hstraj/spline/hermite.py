"""Hermite-form solve of the interpolating spline, batched over candidates and joints.

The clamped spline of degree ``p`` with simple interior knots is the unique piecewise
polynomial that is ``C^(p-1)``, passes through the via points and meets the boundary
conditions (Eq. 6-9). Instead of the B-spline control points (see
:mod:`hstraj.spline.bspline`), this module solves for the unknown velocities (cubic) or
velocities and accelerations (quintic) at the interior knots: in Hermite form the remaining
conditions are ``C^2`` (cubic) or ``C^3, C^4`` (quintic) continuity at the interior knots.
That system is symmetric positive definite (it is the stationarity condition of
``integral (q^((p+1)/2))^2 dt``), tridiagonal or of bandwidth 3, and the same for every
joint, so one compiled factorisation per candidate (LDL^T or banded Cholesky, as LAPACK's
``dptsv`` / ``dpbsv``) serves every joint. The segment polynomials then follow in closed
form. The input checks shared by every spline entry point live here too.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hstraj.checks import float_array
from hstraj.errors import SplineError
from hstraj.spline.jit import helper
from hstraj.timing.limits import Boundary

FloatArray = NDArray[np.float64]

DEGREES = (3, 5)

# Estimated condition number of the Jacobi-scaled quintic system: the reciprocal of its
# smallest Cholesky pivot, a lower bound that tracked the true 2-norm condition number
# within a factor ~1e2 on thousands of random and adversarial interval sequences. Against
# exact rational arithmetic the relative error of the peaks grew like ~1.5e-15 * estimate^2
# (neighbouring intervals 1e3 apart give ~5e2); above this limit they could be off by more
# than ~1e-8, so the evaluator refuses rather than return them.
_PIVOT_LIMIT = 2.5e3
# Relative error allowed between an interval and its representation as a knot difference.
_KNOT_RTOL = 1e-9


def _check_degree(degree: int) -> int:
    integral = isinstance(degree, int | np.integer) and not isinstance(degree, bool)
    if not integral or degree not in DEGREES:
        raise SplineError(f"degree must be 3 (cubic) or 5 (quintic), got {degree!r}")
    return int(degree)


def _check_q_via(q_via: ArrayLike) -> FloatArray:
    q = float_array(q_via, "q_via", SplineError, finite=False)
    if q.ndim == 1:
        raise SplineError(
            f"q_via must have shape (n_via, n_joints), got {q.shape}; for one joint pass "
            "q_via[:, None]"
        )
    if q.ndim != 2 or q.shape[0] < 2 or q.shape[1] < 1:
        raise SplineError(
            f"q_via must have shape (n_via, n_joints) with n_via >= 2 and n_joints >= 1, "
            f"got {q.shape}"
        )
    if not np.all(np.isfinite(q)):
        bad = sorted({int(i) for i in np.argwhere(~np.isfinite(q))[:, 0]})
        raise SplineError(f"q_via must be finite; via points {bad} hold NaN or inf")
    return q


def _bad_rows_message(mask: ArrayLike, batched: bool) -> str:
    rows = [int(i) for i in np.flatnonzero(mask)]
    if not batched:
        return ""
    shown = rows[:10]
    more = f" and {len(rows) - 10} more" if len(rows) > 10 else ""
    return f" (batch rows {shown}{more})"


def _intervals_ok(dt: list[float]) -> bool:
    """The checks of :func:`_check_dt` for one candidate, on Python floats: True if it passes.

    The knot sums and differences round as numpy's (IEEE doubles, added left to right).
    """
    time = dt[0]
    if not time > 0.0:  # False for NaN too
        return False
    for d in dt[1:]:
        later = time + d
        if not (d > 0.0 and abs((later - time) - d) <= _KNOT_RTOL * d):
            return False
        time = later
    return time < math.inf


def _check_dt(dt: ArrayLike, m: int, *, batched: bool) -> FloatArray:
    """Return dt as (B, m) float; raise on bad shape, non-finite or non-positive values."""
    arr: FloatArray = (
        dt if isinstance(dt, np.ndarray) and dt.dtype == np.float64  # a batch: O(1) check
        else float_array(dt, "dt", SplineError, finite=False)
    )
    want = f"(B, {m})" if batched else f"({m},)"
    if arr.ndim != (2 if batched else 1) or arr.shape[-1] != m or arr.size == 0:
        raise SplineError(
            f"dt must have shape {want} (one duration per interval between {m + 1} via "
            f"points), got {arr.shape}"
        )
    arr = arr.reshape(-1, m)
    if arr.size <= 64 and all(_intervals_ok(row) for row in arr.tolist()):
        return arr  # a few short candidates: the same checks on floats, without numpy's overhead
    # Eq. (6): the knots are the cumulative times. With every interval > 0, they are finite
    # if the last one is.
    times = np.add.accumulate(arr, axis=1)
    low = np.minimum.reduce(arr, axis=None)
    high = times[0, -1] if arr.shape[0] == 1 else np.maximum.reduce(times[:, -1])
    if not (low > 0.0 and high < np.inf):  # False for NaN too
        bad_rows = ~((arr > 0.0) & (arr < np.inf)).all(axis=1)
        raise SplineError(
            "dt must hold finite durations > 0 [s]" + _bad_rows_message(bad_rows, batched)
        )
    # An interval far below the total time is lost in the knots' rounding, and the spline
    # would no longer have the requested intervals.
    later = arr[:, 1:]  # the first interval is its knot exactly
    lost = times[:, 1:] - times[:, :-1]
    lost -= later
    lost = np.abs(lost, out=lost) > _KNOT_RTOL * later
    if np.count_nonzero(lost):
        bad_rows = lost.any(axis=1)
        raise SplineError(
            "ill-conditioned intervals: an interval is too short next to the total time to "
            "survive as a knot difference (relative rounding above "
            f"{_KNOT_RTOL:g}); make the intervals less disparate"
            + _bad_rows_message(bad_rows, batched)
        )
    return arr


#: The boundary quantities each spline form honours (Eq. 9): the cubic its end velocities
#: only, the quintic its end velocities and accelerations.
HONOURED_BOUNDARY: dict[int, frozenset[str]] = {
    3: frozenset({"velocity"}),
    5: frozenset({"velocity", "acceleration"}),
}


def honoured_boundary(degree: int, extra_knots: bool = False) -> frozenset[str]:
    """The boundary quantities ("velocity", "acceleration") a spline form honours.

    The cubic with extra knots in its first and last intervals (:mod:`hstraj.spline.endknots`,
    ``spline="cubic"``) honours both, like the quintic; the paper's cubic the velocities.
    """
    _check_degree(degree)
    if extra_knots and degree == 3:
        return HONOURED_BOUNDARY[5]
    return HONOURED_BOUNDARY[degree]


def boundary_is_rest(
    boundary: Boundary | None, degree: int, extra_knots: bool = False
) -> bool:
    """Whether the spline starts and ends at rest: zero in every quantity its form honours.

    The paper's cubic with zero end velocities is at rest (it refuses non-zero end
    accelerations, see `_boundary_arrays`).
    """
    return boundary is None or boundary.is_rest_for(honoured_boundary(degree, extra_knots))


def _boundary_arrays(
    boundary: Boundary | None, n_joints: int, degree: int, extra_knots: bool = False
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, bool]:
    """End velocities and accelerations (n,) each, and whether they are all zero (rest).

    The quintic and the end-knot cubic (``extra_knots``) honour all four; the paper's cubic
    (knots at the via points only, Eq. 9) the velocities alone, so a boundary that states
    non-zero accelerations for it is refused rather than dropped.
    """
    if boundary is None:
        boundary = Boundary.rest(n_joints)
    if not isinstance(boundary, Boundary):
        raise SplineError(f"boundary must be a hstraj.Boundary or None, got {type(boundary)}")
    if boundary.n_joints != n_joints:
        raise SplineError(
            f"boundary is for {boundary.n_joints} joints but q_via has {n_joints} joints"
        )
    v0, v1 = boundary.start_velocity, boundary.end_velocity
    if "acceleration" in honoured_boundary(degree, extra_knots):
        a0, a1 = boundary.start_acceleration, boundary.end_acceleration
    else:  # Eq. (9): the paper's cubic meets the boundary velocities only
        if np.any(boundary.start_acceleration) or np.any(boundary.end_acceleration):
            raise SplineError(
                "the paper's cubic form (knots at the via points only) cannot meet non-zero "
                "boundary accelerations; use the default cubic (two extra knots, "
                "extra_knots=True / spline='cubic') or the quintic"
            )
        a0 = a1 = np.zeros(n_joints)
    return v0, v1, a0, a1, boundary_is_rest(boundary, degree, extra_knots)




# Quintic system at interior knot k, from g = 1 / dt of the segments left (l) and right (r)
# of the knot. Unknowns are interleaved (v_k, a_k); row v_k is the jump of the snap at knot k
# and row a_k the jump of the jerk (C4 and C3 continuity). The matrix is the Hessian of the
# integral of jerk^2 over the Hermite-quintic parameters, hence symmetric positive definite:
#   v_k: 168 g3l v[k-1] + 24 g2l a[k-1] + 192 (g3l + g3r) v[k] + 36 (g2r - g2l) a[k]
#        + 168 g3r v[k+1] - 24 g2r a[k+1] = 360 (g^4 D)[k-1] + 360 (g^4 D)[k]
#   a_k: -24 g2l v[k-1] - 3 gl a[k-1] + 36 (g2r - g2l) v[k] + 9 (gl + gr) a[k]
#        + 24 g2r v[k+1] - 3 gr a[k+1] = 60 (g^3 D)[k] - 60 (g^3 D)[k-1]
# with D the position step of a segment. Segment power coefficients in tau = (t - t_i) / dt_i
# follow from the Hermite data [q_i, D_i, dt v_i, dt^2 a_i, dt v_{i+1}, dt^2 a_{i+1}].


@helper
def _quintic_solve(
    q: FloatArray, ends: FloatArray, zero_ends: bool, h: FloatArray, band: FloatArray,
    rhs: FloatArray, cp: FloatArray, cb: int,
) -> tuple[int, float]:
    """Segment coefficients of the quintic for intervals h (m,), into cp[:, :, cb, :].

    Args:
        q: via points, joint-major (n, m + 1) [rad].
        ends: v0, a0, v1, a1 per joint (4, n).
        zero_ends: all of ``ends`` are zero (rest to rest).
        h: the candidate's intervals (m,) [s].
        band: scratch (12, m): the factor's blocks, knot by knot (rows 0-6), and the
            powers 1 / h, 1 / h^2, 1 / h^3, 1 / h^4 of every segment (rows 8-11).
        rhs: scratch (2 (m - 1), n): the solution, knot by knot (v_k, a_k).
        cp: output coefficients (6, n, B, m).
        cb: the candidate's column of cp.

    Returns:
        (info, estimate): info 0, or the 1-based row where the Cholesky factorisation met a
        pivot <= 0 or NaN (LAPACK's convention); the estimated condition number of the
        Jacobi-scaled system, 1 / its smallest pivot ``u_jj^2 / a_jj``.

    The system is symmetric positive definite, block tridiagonal in the knots' (v_k, a_k)
    and the same for every joint: its Cholesky factorisation ``A = U^T U`` is, knot by knot,
    ``L_k L_k^T = D_k - W_k^T W_k`` with ``W_k = L_(k-1)^-1 C_k`` (D_k the knot's 2 x 2
    block, C_k its coupling to knot k - 1; L_k lower triangular), the scalar banded Cholesky
    in another order (the same pivots). No explicit Jacobi scaling: Cholesky's rounding
    errors are governed by the condition number of the Jacobi-scaled matrix whether or not
    it is scaled (van der Sluis, Demmel).
    """
    n, m = q.shape[0], h.shape[0]
    for i in range(m):
        g = 1.0 / h[i]
        band[8, i], band[9, i], band[10, i], band[11, i] = (
            g, g * g, math.pow(g, 3.0), math.pow(g, 4.0))
    smallest = math.inf
    l11 = l22 = 1.0  # L of "knot 0", the boundary (known): the identity
    l21 = 0.0
    gr, g2r, g3r = band[8, 0], band[9, 0], band[10, 0]
    for k in range(m - 1):  # knot k + 1, between segments k (left) and k + 1 (right)
        gl, g2l, g3l = gr, g2r, g3r
        gr, g2r, g3r = band[8, k + 1], band[9, k + 1], band[10, k + 1]
        d11 = 192.0 * g3l + 192.0 * g3r
        d12 = 36.0 * g2r - 36.0 * g2l
        d22 = 9.0 * gl + 9.0 * gr
        # W = L_(k-1)^-1 C, C = [[168 g3l, -24 g2l], [24 g2l, -3 gl]] the coupling to the
        # previous knot; for knot 1 that is the boundary's, so W = C and the forward
        # substitution below subtracts the boundary's share of the right-hand side.
        w11 = 168.0 * g3l / l11
        w12 = -24.0 * g2l / l11
        w21 = (24.0 * g2l - l21 * w11) / l22
        w22 = (-3.0 * gl - l21 * w12) / l22
        s11, s12, s22 = d11, d12, d22
        if k > 0:
            s11 -= w11 * w11 + w21 * w21
            s12 -= w11 * w12 + w21 * w22
            s22 -= w12 * w12 + w22 * w22
        if not s11 > 0.0:  # not positive definite, or NaN
            return 2 * k + 1, math.inf
        l11 = math.sqrt(s11)
        l21 = s12 / l11
        t = s22 - l21 * l21
        if not t > 0.0:
            return 2 * k + 2, math.inf
        l22 = math.sqrt(t)
        c1, c2 = s11 / d11, t / d22
        ratio = c2 if c2 < c1 else c1  # min(c1, c2) (not min: see kernels.py)
        smallest = ratio if ratio < smallest else smallest
        band[0, k], band[1, k], band[2, k], band[3, k] = w11, w12, w21, w22
        band[4, k], band[5, k], band[6, k] = l11, l21, l22
    for jj in range(n):
        # U^T y = b, knot by knot (y into rhs), from y = the start's (v0, a0); b: 360 (g^4 D)
        # on both sides for v_k, 60 (g^3 D) right minus left for a_k, less the end's
        # derivatives at the last knot. Each side's term is the next knot's other side.
        y1, y2 = ends[0, jj], ends[1, jj]
        dr = q[jj, 1] - q[jj, 0]
        p_r = (dr * band[11, 0]) * 360.0
        t_r = (dr * band[10, 0]) * 60.0
        for k in range(m - 1):
            dr = q[jj, k + 2] - q[jj, k + 1]
            p_l, t_l = p_r, t_r
            p_r = (dr * band[11, k + 1]) * 360.0
            t_r = (dr * band[10, k + 1]) * 60.0
            b1 = p_l + p_r
            b2 = -t_l + t_r
            if not zero_ends and k == m - 2:
                v1, a1 = ends[2, jj], ends[3, jj]
                b1 -= 168.0 * band[10, m - 1] * v1 - 24.0 * band[9, m - 1] * a1
                b2 -= 24.0 * band[9, m - 1] * v1 - 3.0 * band[8, m - 1] * a1
            r1 = b1 - (band[0, k] * y1 + band[2, k] * y2)
            r2 = b2 - (band[1, k] * y1 + band[3, k] * y2)
            y1 = r1 / band[4, k]
            y2 = (r2 - band[5, k] * y1) / band[6, k]
            rhs[2 * k, jj], rhs[2 * k + 1, jj] = y1, y2
        x1 = x2 = 0.0
        for k in range(m - 2, -1, -1):  # U x = y
            r1, r2 = rhs[2 * k, jj], rhs[2 * k + 1, jj]
            if k < m - 2:
                r1 -= band[0, k + 1] * x1 + band[1, k + 1] * x2
                r2 -= band[2, k + 1] * x1 + band[3, k + 1] * x2
            x2 = r2 / band[6, k]
            x1 = (r1 - band[5, k] * x2) / band[4, k]
            rhs[2 * k, jj], rhs[2 * k + 1, jj] = x1, x2
        # Segment power coefficients in tau from the Hermite data
        # [q_i, D_i, dt v_i, dt^2 a_i, dt v_(i+1), dt^2 a_(i+1)].
        v_r, a_r = ends[0, jj], ends[1, jj]
        for i in range(m):
            hi = h[i]
            h2 = hi * hi
            v_l, a_l = v_r, a_r
            if i == m - 1:
                v_r, a_r = ends[2, jj], ends[3, jj]
            else:
                v_r, a_r = rhs[2 * i, jj], rhs[2 * i + 1, jj]
            hv0, h2a0, hv1, h2a1 = v_l * hi, a_l * h2, v_r * hi, a_r * h2
            dq = q[jj, i + 1] - q[jj, i]
            cp[0, jj, cb, i] = q[jj, i]
            cp[1, jj, cb, i] = hv0
            cp[2, jj, cb, i] = 0.5 * h2a0
            cp[3, jj, cb, i] = (-6.0 * hv0 - 1.5 * h2a0 - 4.0 * hv1 + 0.5 * h2a1) + 10.0 * dq
            cp[4, jj, cb, i] = (8.0 * hv0 + 1.5 * h2a0 + 7.0 * hv1 - h2a1) - 15.0 * dq
            cp[5, jj, cb, i] = (-3.0 * hv0 - 0.5 * h2a0 - 3.0 * hv1 + 0.5 * h2a1) + 6.0 * dq
    return 0, 1.0 / smallest if smallest < math.inf else 1.0


@helper
def _cubic_solve(
    q: FloatArray, ends: FloatArray, zero_ends: bool, h: FloatArray, diag: FloatArray,
    rhs: FloatArray, cp: FloatArray, cb: int,
) -> int:
    """Segment coefficients of the paper's cubic for intervals h (m,), into cp[:, :, cb, :].

    Like `_quintic_solve` (diag: scratch (2, m - 1)); returns LAPACK's info (0: solved).
    Row k, from a continuous acceleration at knot k:
    ``g[k-1] v[k-1] + 2 (g[k-1] + g[k]) v[k] + g[k] v[k+1] = 3 (g^2 D)[k-1] + 3 (g^2 D)[k]``.
    Strictly diagonally dominant (factor 2): LDL^T without pivoting is stable and the
    Jacobi-scaled matrix has condition number <= 3 whatever the intervals.
    """
    n, m = q.shape[0], h.shape[0]
    nu = m - 1
    if nu > 0:
        for i in range(nu):
            gl, gr = 1.0 / h[i], 1.0 / h[i + 1]
            diag[0, i] = 2.0 * (gl + gr)
            diag[1, i] = gr  # coupling of rows i and i + 1
            for jj in range(n):
                dl, dr = q[jj, i + 1] - q[jj, i], q[jj, i + 2] - q[jj, i + 1]
                rhs[i, jj] = 3.0 * ((gl * gl) * dl + (gr * gr) * dr)
        if not zero_ends:
            g0, gm = 1.0 / h[0], 1.0 / h[m - 1]
            for jj in range(n):
                rhs[0, jj] -= g0 * ends[0, jj]
                rhs[nu - 1, jj] -= gm * ends[2, jj]
        for i in range(nu):  # LDL^T (LAPACK dpttrf): a pivot <= 0 fails (NaN passes)
            if diag[0, i] <= 0.0:
                return i + 1
            if i < nu - 1:
                e = diag[1, i]
                diag[1, i] = e / diag[0, i]
                diag[0, i + 1] -= diag[1, i] * e
        for jj in range(n):  # (dpttrs)
            for i in range(1, nu):
                rhs[i, jj] -= rhs[i - 1, jj] * diag[1, i - 1]
            rhs[nu - 1, jj] /= diag[0, nu - 1]
            for i in range(nu - 2, -1, -1):
                rhs[i, jj] = rhs[i, jj] / diag[0, i] - rhs[i + 1, jj] * diag[1, i]
    for jj in range(n):
        for i in range(m):
            hi = h[i]
            v_l = ends[0, jj] if i == 0 else rhs[i - 1, jj]
            v_r = ends[2, jj] if i == m - 1 else rhs[i, jj]
            hv0, hv1 = v_l * hi, v_r * hi
            dq = q[jj, i + 1] - q[jj, i]
            cp[0, jj, cb, i] = q[jj, i]
            cp[1, jj, cb, i] = hv0
            cp[2, jj, cb, i] = (-2.0 * hv0 - hv1) + 3.0 * dq
            cp[3, jj, cb, i] = (hv0 + hv1) - 2.0 * dq
    return 0


def _solve_message(degree: int, info: int) -> str:
    """The message of a failed factorisation (info: LAPACK's, in the stacked batch)."""
    if degree == 5:
        return (
            "ill-conditioned intervals: the quintic spline system is numerically singular "
            f"(LAPACK info {info}); make the intervals less disparate"
        )
    return f"cubic spline system could not be solved (LAPACK info {info})"


def _condition_message(estimate: FloatArray, batched: bool) -> str:
    """The message for quintic systems whose condition estimate is above `_PIVOT_LIMIT`."""
    bad = ~(estimate <= _PIVOT_LIMIT)
    return (
        "ill-conditioned intervals: the quintic spline system has an estimated condition "
        f"number above {_PIVOT_LIMIT:g} (worst {np.nanmax(estimate):.3g}); make the intervals "
        "less disparate" + _bad_rows_message(bad, batched)
    )


class _Hermite:
    """Segment polynomials of the interpolating spline for a batch of interval vectors.

    Built once for fixed via points and boundary; `coefficients` runs the compiled solve
    (:mod:`hstraj.spline.compiled`) for any batch of intervals.
    """

    def __init__(
        self,
        q: FloatArray,
        degree: int,
        v0: FloatArray,
        v1: FloatArray,
        a0: FloatArray,
        a1: FloatArray,
    ) -> None:
        self.degree = degree
        self.m = q.shape[0] - 1
        self.n = q.shape[1]
        self.q = np.ascontiguousarray(q.T, dtype=float)  # (n, m + 1)
        self.ends = np.ascontiguousarray(np.stack((v0, a0, v1, a1)), dtype=float)  # (4, n)
        self.zero_ends = not np.any(self.ends)
        self.kind = 1  # the solve of `hstraj.spline.compiled.run_quintic` / `run_cubic`

    def pieces(self, dt: FloatArray) -> FloatArray:
        """Piece durations (B, m) [s]: the intervals themselves."""
        return dt

    def coefficients(self, dt: FloatArray, batched: bool) -> FloatArray:
        """Per-segment power coefficients in ``tau = (t - t_i) / dt_i`` for dt (B, m).

        Returns:
            (p + 1, n, B, m) with ``q(t_i + tau dt_i) = sum_k d_k tau^k``.

        Raises:
            SplineError: a system that cannot be solved, or an ill-conditioned quintic
                (the batch rows in the message when ``batched``).
        """
        from hstraj.spline.compiled import solve_coefficients

        return solve_coefficients(self, dt, batched)
