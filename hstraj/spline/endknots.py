"""The cubic that honours end accelerations: two extra knots, in the first and last intervals.

A cubic spline with knots only at the via points has one free condition per end: the
paper's form (Eq. 9) spends it on the end velocity, and the end acceleration is whatever
comes out (about 1 rad/s^2 on the bundled case, a step from rest: unbounded jerk). The usual
remedy (Biagiotti & Melchiorri, *Trajectory Planning for Automatic Machines and Robots*,
2008, Sec. 4.4.3) adds one knot inside the first interval and one inside the last, whose
positions are free: the spline then meets velocity *and* acceleration at both ends and
still passes through every via point at the times the optimizer chose. The extra knots sit
at the midpoints of the first and last intervals (at the thirds when there is only one), so
the spline stays a function of the via-point intervals alone and scales exactly with them.

The solve is B&M's: the accelerations ``w_k`` at the K - 1 interior knots (K = m + 2 pieces)
satisfy the C^1 conditions ``h_(k-1) w_(k-1) + 2 (h_(k-1) + h_k) w_k + h_k w_(k+1) =
6 ((y_(k+1) - y_k) / h_k - (y_k - y_(k-1)) / h_(k-1))``, where the extra knots' positions are
eliminated with the end conditions (``y_1 = q_0 + h_0 v_0 + h_0^2 a_0 / 3 + h_0^2 w_1 / 6``
and its mirror). The system is tridiagonal, strictly diagonally dominant, and the same for
every joint, so one LAPACK ``dgtsv`` solves all joints of all candidates of a batch. Each
piece is then one cubic in normalised time, read by the same exact peak kernels as the
paper's form; per-interval peaks are the maxima over an interval's pieces.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from hstraj.spline.jit import njit

FloatArray = NDArray[np.float64]

__all__ = ["piece_intervals", "via_piece_index"]


def via_piece_index(m: int) -> NDArray[np.intp]:
    """Knot index of each via point among the m + 3 knots of the end-knot cubic (m + 1,)."""
    if m == 1:
        return np.array([0, 3])
    return np.concatenate(([0], np.arange(2, m + 1), [m + 2]))


@njit
def _pieces_into(dt: FloatArray, h: FloatArray) -> None:
    """Piece durations h (m + 2,) of one candidate's intervals dt (m,): see `piece_intervals`."""
    m = dt.shape[0]
    if m == 1:
        h[0] = h[1] = dt[0] / 3.0
    else:
        h[0] = h[1] = 0.5 * dt[0]
        for i in range(1, m - 1):
            h[i + 1] = dt[i]
        h[m] = 0.5 * dt[m - 1]
    total = 0.0
    for i in range(m):
        total += dt[i]
    before = 0.0
    for i in range(m + 1):
        before += h[i]
    h[m + 1] = total - before


@njit
def _pieces_batch(dt: FloatArray, h: FloatArray) -> None:
    for b in range(dt.shape[0]):
        _pieces_into(dt[b], h[b])


def piece_intervals(dt: FloatArray) -> FloatArray:
    """Durations (B, m + 2) [s] of the pieces for via intervals dt (B, m).

    The first and last intervals are halved (one interval: cut in thirds). The last piece is
    ``T - x`` (exact, by Sterbenz's lemma), so that the pieces' cumulative sums give the via
    times exactly as ``numpy.cumsum(dt)`` does, the end time included. Non-finite intervals
    give non-finite pieces (the caller refuses them).
    """
    arr = np.ascontiguousarray(dt, dtype=float)
    h = np.empty((arr.shape[0], arr.shape[1] + 2))
    _pieces_batch(arr, h)
    return h


@njit
def _endknot_solve(
    q: FloatArray, ends: FloatArray, dt: FloatArray, h: FloatArray, work: FloatArray,
    cp: FloatArray, cb: int,
) -> int:
    """Piece coefficients of the end-knot cubic for intervals dt (m,), into cp[:, :, cb, :].

    Args:
        q: via points, joint-major (n, m + 1) [rad].
        ends: v0, a0, v1, a1 per joint (4, n).
        dt: the candidate's intervals (m,) [s].
        h: output, its piece durations (K,), K = m + 2 [s].
        work: scratch (5, K + 1 + n (K + 1)).
        cp: output coefficients (4, n, B, K).
        cb: the candidate's column of cp.

    Returns:
        0, or LAPACK's info of the tridiagonal solve (a zero pivot; never for valid dt).

    The system is strictly diagonally dominant, so elimination without pivoting is stable
    (LAPACK's ``dgtsv`` would not pivot either).
    """
    n, m = q.shape[0], dt.shape[0]
    kk = m + 2
    _pieces_into(dt, h)
    s = work[0]  # y_e = base_e + s_e w_e at the extra knots
    diag, lower, upper = work[1], work[2], work[3]
    y = work[4, : n * (kk + 1)].reshape(n, kk + 1)  # knot positions, then accelerations
    h0, hl = h[0], h[kk - 1]
    for k in range(kk + 1):
        s[k] = 0.0
    s[1] = h0 * h0 / 6.0
    s[kk - 1] = hl * hl / 6.0
    # Rows k = 1..K-1 (interior knots) of the tridiagonal system in w_1..w_(K-1).
    for k in range(1, kk):
        gl, gr = 1.0 / h[k - 1], 1.0 / h[k]
        diag[k] = 2.0 * (h[k - 1] + h[k]) + 6.0 * (gl + gr) * s[k]
        lower[k] = h[k - 1] - 6.0 * gl * s[k - 1]  # coefficient of w_(k-1)
        upper[k] = h[k] - 6.0 * gr * s[k + 1]  # coefficient of w_(k+1)
    for k in range(1, kk):  # forward elimination, the same for every joint
        if diag[k] == 0.0:
            return k
        if k < kk - 1:
            diag[k + 1] -= lower[k + 1] / diag[k] * upper[k]
    for jj in range(n):
        yj = y[jj]
        yj[0] = q[jj, 0]
        yj[1] = q[jj, 0] + h0 * ends[0, jj] + (h0 * h0 / 3.0) * ends[1, jj]
        for k in range(2, kk - 1):
            yj[k] = q[jj, k - 1]
        yj[kk - 1] = q[jj, m] - hl * ends[2, jj] + (hl * hl / 3.0) * ends[3, jj]
        yj[kk] = q[jj, m]
        for k in range(1, kk):  # rhs, kept in cp's last row until solved
            gl, gr = 1.0 / h[k - 1], 1.0 / h[k]
            cp[3, jj, cb, k] = 6.0 * (gr * yj[k + 1] - (gl + gr) * yj[k] + gl * yj[k - 1])
        cp[3, jj, cb, 1] -= h0 * ends[1, jj]
        cp[3, jj, cb, kk - 1] -= hl * ends[3, jj]
        for k in range(2, kk):
            cp[3, jj, cb, k] -= lower[k] / diag[k - 1] * cp[3, jj, cb, k - 1]
        w = cp[2, jj, cb]  # accelerations w_0..w_(K-1) (w_K = a1 is ends[3])
        w[0] = ends[1, jj]
        w[kk - 1] = cp[3, jj, cb, kk - 1] / diag[kk - 1]
        for k in range(kk - 2, 0, -1):
            w[k] = (cp[3, jj, cb, k] - upper[k] * w[k + 1]) / diag[k]
        yj[1] += s[1] * w[1]
        yj[kk - 1] += s[kk - 1] * w[kk - 1]
        # Piece k: q(tau) = y_k + tau (D_k - h^2 (2 w_k + w_(k+1)) / 6) + tau^2 h^2 w_k / 2
        #                   + tau^3 h^2 (w_(k+1) - w_k) / 6.
        for k in range(kk):
            h2 = h[k] * h[k]
            w_l = w[k]
            w_r = w[k + 1] if k < kk - 1 else ends[3, jj]
            cp[0, jj, cb, k] = yj[k]
            cp[1, jj, cb, k] = (yj[k + 1] - yj[k]) - h2 * (2.0 * w_l + w_r) / 6.0
            cp[3, jj, cb, k] = h2 * (w_r - w_l) / 6.0
        for k in range(kk):
            cp[2, jj, cb, k] = 0.5 * (h[k] * h[k]) * w[k]
    return 0


class EndKnotCubic:
    """Piece polynomials of the end-knot cubic for a batch of interval vectors.

    Same role as ``hstraj.spline.hermite._Hermite``: built once for fixed via points and
    boundary, then asked for the coefficients of any batch of intervals.

    Args:
        q: via points (m + 1, n) [rad].
        v0, v1: end velocities (n,) [rad/s]; a0, a1: end accelerations (n,) [rad/s^2].
    """

    degree = 3
    kind = 2  # the solve of `hstraj.spline.compiled.run_cubic`

    def __init__(
        self, q: FloatArray, v0: FloatArray, v1: FloatArray, a0: FloatArray, a1: FloatArray
    ) -> None:
        self.m = q.shape[0] - 1
        self.n = q.shape[1]
        self.via_index = via_piece_index(self.m)
        self.q = np.ascontiguousarray(q.T, dtype=float)  # (n, m + 1)
        self.ends = np.ascontiguousarray(np.stack((v0, a0, v1, a1)), dtype=float)  # (4, n)
        self.zero_ends = not np.any(self.ends)

    def pieces(self, dt: FloatArray) -> FloatArray:
        """Piece durations (B, m + 2) [s]."""
        return piece_intervals(dt)

    def coefficients(self, dt: FloatArray, batched: bool) -> FloatArray:
        """Power coefficients (4, n, B, K) of each piece in its normalised time, K = m + 2.

        Raises:
            SplineError: the tridiagonal system could not be solved (never for valid dt).
        """
        from hstraj.spline.compiled import solve_coefficients

        return solve_coefficients(self, dt, batched)

    def per_interval(self, per_piece: FloatArray) -> FloatArray:
        """Maxima over each via interval's pieces: (..., K) -> (..., m)."""
        return np.maximum.reduceat(per_piece, self.via_index[:-1], axis=-1)
