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
from hstraj.spline.jit import njit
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
    if not all(d > 0.0 for d in dt):  # False for NaN too
        return False
    time = dt[0]
    for d in dt[1:]:
        later = time + d
        if not abs((later - time) - d) <= _KNOT_RTOL * d:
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
    if arr.shape[0] == 1 and m <= 32 and _intervals_ok(arr[0].tolist()):
        return arr  # one short candidate: the same checks on floats, without numpy's overhead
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


@njit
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
        band: scratch (4, 2 (m - 1)): the band, then its Cholesky factor.
        rhs: scratch (2 (m - 1), n): the right-hand sides, then the solution.
        cp: output coefficients (6, n, B, m).
        cb: the candidate's column of cp.

    Returns:
        (info, estimate): info 0, or the 1-based row where the banded Cholesky factorisation
        met a pivot <= 0 or NaN (LAPACK's convention); the estimated condition number of the
        Jacobi-scaled system, 1 / its smallest pivot ``u_jj^2 / a_jj``.

    The system is symmetric positive definite of bandwidth 3 and the same for every joint:
    one banded Cholesky factorisation (upper band ``band[d, c] = U[c - d, c]``) and one
    solve per joint. No explicit Jacobi scaling: Cholesky's rounding errors are governed by
    the condition number of the Jacobi-scaled matrix whether or not it is scaled (van der
    Sluis, Demmel).
    """
    n, m = q.shape[0], h.shape[0]
    nu = 2 * (m - 1)
    smallest = math.inf
    if nu > 0:
        for i in range(m - 1):  # knot k = i + 1: columns 2i (v_k), 2i + 1 (a_k)
            gl, gr = 1.0 / h[i], 1.0 / h[i + 1]
            g2l, g2r = gl * gl, gr * gr
            g3l, g3r = math.pow(gl, 3.0), math.pow(gr, 3.0)
            g4l, g4r = math.pow(gl, 4.0), math.pow(gr, 4.0)
            c = 2 * i
            band[0, c] = 192.0 * g3l + 192.0 * g3r
            band[0, c + 1] = 9.0 * gl + 9.0 * gr
            band[1, c + 1] = 36.0 * g2r - 36.0 * g2l
            first = i > 0  # knot 1 couples to the boundary (moved to the right-hand side)
            band[1, c] = 24.0 * g2l if first else 0.0
            band[2, c] = 168.0 * g3l if first else 0.0
            band[2, c + 1] = -3.0 * gl if first else 0.0
            band[3, c] = 0.0
            band[3, c + 1] = -24.0 * g2l if first else 0.0
            for jj in range(n):
                dl, dr = q[jj, i + 1] - q[jj, i], q[jj, i + 2] - q[jj, i + 1]
                rhs[c, jj] = (dl * g4l) * 360.0 + (dr * g4r) * 360.0
                rhs[c + 1, jj] = (dl * g3l) * -60.0 + (dr * g3r) * 60.0
        if not zero_ends:  # known boundary derivatives move to the right-hand side
            g0, gm = 1.0 / h[0], 1.0 / h[m - 1]
            g20, g2m = g0 * g0, gm * gm
            g30, g3m = math.pow(g0, 3.0), math.pow(gm, 3.0)
            for jj in range(n):
                v0, a0, v1, a1 = ends[0, jj], ends[1, jj], ends[2, jj], ends[3, jj]
                rhs[0, jj] -= 168.0 * g30 * v0 + 24.0 * g20 * a0
                rhs[1, jj] -= -24.0 * g20 * v0 - 3.0 * g0 * a0
                rhs[nu - 2, jj] -= 168.0 * g3m * v1 - 24.0 * g2m * a1
                rhs[nu - 1, jj] -= 24.0 * g2m * v1 - 3.0 * gm * a1
        for c in range(nu):  # banded Cholesky, column by column (left-looking)
            for d in range(min(3, c), 0, -1):
                r = c - d
                s = band[d, c]
                for t in range(max(0, c - 3), r):
                    s -= band[r - t, r] * band[c - t, c]
                band[d, c] = s / band[0, r]
            diag = band[0, c]
            s = diag
            for d in range(1, min(3, c) + 1):
                s -= band[d, c] * band[d, c]
            if not s > 0.0:  # not positive definite, or NaN
                return c + 1, math.inf
            band[0, c] = math.sqrt(s)
            pivot = band[0, c] * band[0, c] / diag
            smallest = pivot if pivot < smallest else smallest
        for jj in range(n):  # U^T y = b, then U x = y
            for c in range(nu):
                s = rhs[c, jj]
                for d in range(1, min(3, c) + 1):
                    s -= band[d, c] * rhs[c - d, jj]
                rhs[c, jj] = s / band[0, c]
            for c in range(nu - 1, -1, -1):
                s = rhs[c, jj]
                for d in range(1, min(3, nu - 1 - c) + 1):
                    s -= band[d, c + d] * rhs[c + d, jj]
                rhs[c, jj] = s / band[0, c]
    for jj in range(n):
        for i in range(m):
            hi = h[i]
            h2 = hi * hi
            if i == 0:
                v_l, a_l = ends[0, jj], ends[1, jj]
            else:
                v_l, a_l = rhs[2 * i - 2, jj], rhs[2 * i - 1, jj]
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


@njit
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
