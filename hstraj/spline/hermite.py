"""Hermite-form solve of the interpolating spline, batched over candidates and joints.

The clamped spline of degree ``p`` with simple interior knots is the unique piecewise
polynomial that is ``C^(p-1)``, passes through the via points and meets the boundary
conditions (Eq. 6-9). Instead of the B-spline control points (see
:mod:`hstraj.spline.bspline`), this module solves for the unknown velocities (cubic) or
velocities and accelerations (quintic) at the interior knots: in Hermite form the remaining
conditions are ``C^2`` (cubic) or ``C^3, C^4`` (quintic) continuity at the interior knots.
That system is symmetric positive definite (it is the stationarity condition of
``integral (q^((p+1)/2))^2 dt``), tridiagonal or of bandwidth 3, and the same for every
joint, so one LAPACK call (``dptsv`` / ``dpbsv``) solves every joint of every candidate of a
batch at once (the batch is stacked block-diagonally into one banded system). The segment
polynomials then follow in closed form. The input checks shared by every spline entry point
live here too.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg.lapack as lapack
from numpy.typing import ArrayLike, NDArray

from hstraj.checks import float_array
from hstraj.errors import SplineError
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




# Quintic system entries at interior knot k from the features
# [g_{k-1}, g_{k-1}^2, g_{k-1}^3, g_k, g_k^2, g_k^3], g = 1 / dt of the segments left and right
# of the knot. Unknowns are interleaved (v_k, a_k); row v_k is the jump of the snap at knot k
# and row a_k the jump of the jerk (C4 and C3 continuity). The matrix is the Hessian of the
# integral of jerk^2 over the Hermite-quintic parameters, hence symmetric positive definite:
#   v_k: 168 g3[k-1] v[k-1] + 24 g2[k-1] a[k-1] + 192 (g3[k-1] + g3[k]) v[k]
#        + 36 (g2[k] - g2[k-1]) a[k] + 168 g3[k] v[k+1] - 24 g2[k] a[k+1]
#        = 360 (g^4 D)[k-1] + 360 (g^4 D)[k]
#   a_k: -24 g2[k-1] v[k-1] - 3 g[k-1] a[k-1] + 36 (g2[k] - g2[k-1]) v[k]
#        + 9 (g[k-1] + g[k]) a[k] + 24 g2[k] v[k+1] - 3 g[k] a[k+1]
#        = 60 (g^3 D)[k] - 60 (g^3 D)[k-1]
# with D the position step of a segment. Output columns, as (band row, unknown) pairs of the
# upper band: diagonal (v, a), offset 1 (A[a_{k-1}, v_k], A[v_k, a_k]), offset 2
# (A[v_{k-1}, v_k], A[a_{k-1}, a_k]), offset 3 (0, A[v_{k-1}, a_k]).
_QUINTIC_BAND = np.array(
    [
        # gl, g2l, g3l,  gr, g2r, g3r
        [0.0, 0.0, 192.0, 0.0, 0.0, 192.0],
        [9.0, 0.0, 0.0, 9.0, 0.0, 0.0],
        [0.0, 24.0, 0.0, 0.0, 0.0, 0.0],
        [0.0, -36.0, 0.0, 0.0, 36.0, 0.0],
        [0.0, 0.0, 168.0, 0.0, 0.0, 0.0],
        [-3.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [0.0, -24.0, 0.0, 0.0, 0.0, 0.0],
    ]
).T
# Segment power coefficients d_0..d_p in tau = (t - t_i) / dt_i from the Hermite data
# [q_i, D_i, dt v_i, dt^2 a_i, dt v_{i+1}, dt^2 a_{i+1}] (quintic) or [q_i, D_i, dt v_i,
# dt v_{i+1}] (cubic).
_QUINTIC_HERMITE = np.array(
    [
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, 10.0, -15.0, 6.0],
        [0.0, 1.0, 0.0, -6.0, 8.0, -3.0],
        [0.0, 0.0, 0.5, -1.5, 1.5, -0.5],
        [0.0, 0.0, 0.0, -4.0, 7.0, -3.0],
        [0.0, 0.0, 0.0, 0.5, -1.0, 0.5],
    ]
)
_CUBIC_HERMITE = np.array(
    [
        [1.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 3.0, -2.0],
        [0.0, 1.0, -2.0, 1.0],
        [0.0, 0.0, -1.0, 1.0],
    ]
)
_RANGE = np.arange(8, dtype=float)
_COLUMN = _RANGE[:, None]
_RHS_LEFT = np.array([360.0, -60.0])
_RHS_RIGHT = np.array([360.0, 60.0])
class _Hermite:
    """Segment polynomials of the interpolating spline for a batch of interval vectors.

    Layout is joint-major: per-segment arrays are (n_joints, B, m), so one LAPACK call with
    the joints as right-hand sides solves every candidate of the batch at once.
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
        qt = np.ascontiguousarray(q.T)  # (n, m + 1)
        self.q_left = qt[:, None, :-1, None]  # (n, 1, m, 1)
        self.delta = (qt[:, 1:] - qt[:, :-1])[:, None, :]  # (n, 1, m)
        ends = (v0, a0, v1, a1) if degree == 5 else (v0, v1)
        self.knot_start = np.stack(ends[: len(ends) // 2], axis=-1)[:, None, :]  # (n, 1, c)
        self.knot_end = np.stack(ends[len(ends) // 2 :], axis=-1)[:, None, :]
        self.zero_ends = not any(np.any(e) for e in ends)
        # The coefficients are linear in [q_i, D_i] (fixed) and the scaled knot derivatives.
        table = _QUINTIC_HERMITE if degree == 5 else _CUBIC_HERMITE
        fixed = np.stack((self.q_left[..., 0], self.delta), axis=-1)  # (n, 1, m, 2)
        self.static = np.moveaxis(fixed @ table[:2], -1, 0).copy()  # (p + 1, n, 1, m)
        self.table_dynamic = table[2:]
        self.v0, self.a0, self.v1, self.a1 = (e[:, None] for e in (v0, a0, v1, a1))  # (n, 1)

    def _cubic_knots(self, g: FloatArray, batched: bool) -> FloatArray:
        """Interior knot velocities (n, B, m - 1) [rad/s] (C2 at the knots)."""
        n, (bsz, m) = self.n, g.shape
        # Row k, from a continuous acceleration at knot k:
        # g[k-1] v[k-1] + 2 (g[k-1] + g[k]) v[k] + g[k] v[k+1] = 3 (g^2 D)[k-1] + 3 (g^2 D)[k]
        g2d = (g * g) * self.delta  # (n, B, m)
        rhs = 3.0 * (g2d[:, :, :-1] + g2d[:, :, 1:])
        if not self.zero_ends:
            rhs[:, :, 0] -= g[:, 0] * self.v0
            rhs[:, :, -1] -= g[:, -1] * self.v1
        diag = 2.0 * (g[:, :-1] + g[:, 1:]).ravel()
        off = g[:, 1:].copy()
        off[:, -1] = 0.0  # no coupling across candidates
        b = rhs.reshape(n, -1).T
        # Strictly diagonally dominant (factor 2): LDL^T without pivoting is stable and the
        # Jacobi-scaled matrix has condition number <= 3 whatever the intervals.
        if diag.size == 1:  # f2py refuses the empty off-diagonal
            x, info = b / diag[0], 0
        else:
            _, _, x, info = lapack.dptsv(
                diag, off.ravel()[:-1], b, overwrite_d=1, overwrite_e=1, overwrite_b=1
            )
        if info != 0:
            raise SplineError(f"cubic spline system could not be solved (LAPACK info {info})")
        return x.T.reshape(n, bsz, m - 1, 1)

    def _quintic_knots(self, g: FloatArray, batched: bool) -> FloatArray:
        """Interior knot velocities and accelerations (n, B, m - 1, 2) (C4 at the knots)."""
        n, (bsz, m) = self.n, g.shape
        gp = g[:, :, None] ** _RANGE[1:5]  # g, g^2, g^3, g^4: (B, m, 4)
        feats = np.concatenate((gp[:, :-1, :3], gp[:, 1:, :3]), axis=-1)
        band = (feats.reshape(-1, 6) @ _QUINTIC_BAND).reshape(bsz, m - 1, 4, 2)
        band = band.transpose(2, 0, 1, 3)  # (4: diag, off1, off2, off3; B; m-1; 2: v, a)
        band[1:, :, 0, 0] = 0.0  # knot 1 couples to the boundary (moved to the rhs), and the
        band[2:, :, 0, 1] = 0.0  # stacked band must not couple to the previous candidate
        band = band.reshape(4, -1)
        diag = band[0].copy()
        # Upper band storage for dpbsv: ab[3 - d, j] = A[j - d, j] is band[d, j]. No explicit
        # Jacobi scaling: Cholesky's rounding errors are governed by the condition number of
        # the Jacobi-scaled matrix whether or not it is scaled (van der Sluis, Demmel).
        ab = band[::-1]
        seg = self.delta[..., None] * gp[:, :, 3:1:-1]  # (n, B, m, 2): g^4 D, g^3 D
        rhs = seg[:, :, :-1] * _RHS_LEFT
        rhs += seg[:, :, 1:] * _RHS_RIGHT
        if not self.zero_ends:  # known boundary derivatives move to the right-hand side
            v0, a0, v1, a1 = self.v0, self.a0, self.v1, self.a1
            g2, g3 = gp[:, :, 1], gp[:, :, 2]
            rhs[:, :, 0, 0] -= 168.0 * g3[:, 0] * v0 + 24.0 * g2[:, 0] * a0
            rhs[:, :, 0, 1] -= -24.0 * g2[:, 0] * v0 - 3.0 * g[:, 0] * a0
            rhs[:, :, -1, 0] -= 168.0 * g3[:, -1] * v1 - 24.0 * g2[:, -1] * a1
            rhs[:, :, -1, 1] -= 24.0 * g2[:, -1] * v1 - 3.0 * g[:, -1] * a1
        rhs = rhs.reshape(n, -1)
        factor, x, info = lapack.dpbsv(ab, rhs.T, lower=0, overwrite_ab=1, overwrite_b=1)
        if info != 0:
            raise SplineError(
                "ill-conditioned intervals: the quintic spline system is numerically "
                f"singular (LAPACK info {info}); make the intervals less disparate"
            )
        # Pivots of the Jacobi-scaled matrix, u_jj^2 / a_jj: 1 / min pivot bounds its 2-norm
        # condition number from below.
        pivots = factor[3] * factor[3]
        pivots /= diag
        if not np.minimum.reduce(pivots, axis=None) * _PIVOT_LIMIT >= 1.0:  # False for NaN
            estimate = 1.0 / np.minimum.reduce(pivots.reshape(bsz, -1), axis=1)
            bad = ~(estimate <= _PIVOT_LIMIT)
            raise SplineError(
                "ill-conditioned intervals: the quintic spline system has an estimated "
                f"condition number above {_PIVOT_LIMIT:g} (worst {np.nanmax(estimate):.3g}); "
                "make the intervals less disparate" + _bad_rows_message(bad, batched)
            )
        return x.T.reshape(n, bsz, m - 1, 2)

    def coefficients(self, dt: FloatArray, batched: bool) -> FloatArray:
        """Per-segment power coefficients in ``tau = (t - t_i) / dt_i`` for dt (B, m).

        Returns:
            (p + 1, n, B, m) with ``q(t_i + tau dt_i) = sum_k d_k tau^k``.
        """
        n, m, p = self.n, self.m, self.degree
        bsz = dt.shape[0]
        c = 2 if p == 5 else 1  # knot derivatives per knot
        if self.zero_ends:
            knots = np.zeros((n, bsz, m + 1, c))
        else:
            knots = np.empty((n, bsz, m + 1, c))
            knots[:, :, 0] = self.knot_start
            knots[:, :, m] = self.knot_end
        if m > 1:
            g = 1.0 / dt
            knots[:, :, 1:m] = self._quintic_knots(g, batched) if p == 5 else self._cubic_knots(
                g, batched
            )
        hs = dt[:, :, None, None] ** _RANGE[1 : c + 1]  # dt, dt^2: (B, m, 1, c)
        # Both ends of every segment, (n, B, m, 2, c): a view of overlapping windows.
        st = knots.strides
        ends = np.ndarray((n, bsz, m, 2, c), float, knots, 0, st[:3] + st[2:])
        feats = ends * hs  # [v_i dt, a_i dt^2, v_i+1 dt, a_i+1 dt^2]
        cp = (self.table_dynamic.T @ feats.reshape(-1, 2 * c).T).reshape(p + 1, n, bsz, m)
        cp += self.static
        return cp
