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

from hstraj.spline.jit import helper

FloatArray = NDArray[np.float64]

__all__ = ["piece_intervals", "via_piece_index"]


def via_piece_index(m: int) -> NDArray[np.intp]:
    """Knot index of each via point among the m + 3 knots of the end-knot cubic (m + 1,)."""
    if m == 1:
        return np.array([0, 3])
    return np.concatenate(([0], np.arange(2, m + 1), [m + 2]))


@helper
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


def piece_intervals(dt: FloatArray) -> FloatArray:
    """Durations (B, m + 2) [s] of the pieces for via intervals dt (B, m).

    The first and last intervals are halved (one interval: cut in thirds). The last piece is
    ``T - x`` (exact, by Sterbenz's lemma), so that the pieces' cumulative sums give the via
    times exactly as ``numpy.cumsum(dt)`` does, the end time included. Non-finite intervals
    give non-finite pieces (the caller refuses them).
    """
    from hstraj.spline.compiled import end_knot_pieces

    return end_knot_pieces(dt)


@helper
def _endknot_solve(
    q: FloatArray, ends: FloatArray, h: FloatArray, work: FloatArray, cp: FloatArray, cb: int,
) -> int:
    """Piece coefficients of the end-knot cubic for pieces h, into cp[:, :, cb, :].

    Args:
        q: via points, joint-major (n, m + 1) [rad].
        ends: v0, a0, v1, a1 per joint (4, n).
        h: the candidate's piece durations (K,), K = m + 2 [s] (`_pieces_into`: the caller
            computes them, so that numba compiles one call of it).
        work: scratch (5, 2 (K + 1)).
        cp: output coefficients (4, n, B, K).
        cb: the candidate's column of cp.

    Returns:
        0, or LAPACK's info of the tridiagonal solve (a zero pivot; never for valid dt).

    The system is strictly diagonally dominant, so elimination without pivoting is stable
    (LAPACK's ``dgtsv`` would not pivot either).
    """
    n, m = q.shape[0], q.shape[1] - 1
    kk = m + 2
    # work rows: 0 s (y_e = base_e + s_e w_e at the extra knots), 1 diag, 2 lower, 3 upper
    # (rows k = 1..K-1 of the system in w_1..w_(K-1)), 4 the knot positions y_0..y_K of the
    # joint at hand, then its accelerations w_0..w_K (from column K + 1).
    h0, hl = h[0], h[kk - 1]
    for k in range(kk + 1):
        work[0, k] = 0.0
    work[0, 1] = h0 * h0 / 6.0
    work[0, kk - 1] = hl * hl / 6.0
    for k in range(1, kk):
        gl, gr = 1.0 / h[k - 1], 1.0 / h[k]
        work[1, k] = 2.0 * (h[k - 1] + h[k]) + 6.0 * (gl + gr) * work[0, k]
        work[2, k] = h[k - 1] - 6.0 * gl * work[0, k - 1]  # coefficient of w_(k-1)
        work[3, k] = h[k] - 6.0 * gr * work[0, k + 1]  # coefficient of w_(k+1)
    for k in range(1, kk):  # forward elimination, the same for every joint
        if work[1, k] == 0.0:
            return k
        if k < kk - 1:
            work[1, k + 1] -= work[2, k + 1] / work[1, k] * work[3, k]
    w0 = kk + 1  # column of w_0 in row 4
    for jj in range(n):
        work[4, 0] = q[jj, 0]
        work[4, 1] = q[jj, 0] + h0 * ends[0, jj] + (h0 * h0 / 3.0) * ends[1, jj]
        for k in range(2, kk - 1):
            work[4, k] = q[jj, k - 1]
        work[4, kk - 1] = q[jj, m] - hl * ends[2, jj] + (hl * hl / 3.0) * ends[3, jj]
        work[4, kk] = q[jj, m]
        for k in range(1, kk):  # right-hand sides, into the w slots, eliminated
            gl, gr = 1.0 / h[k - 1], 1.0 / h[k]
            work[4, w0 + k] = 6.0 * (
                gr * work[4, k + 1] - (gl + gr) * work[4, k] + gl * work[4, k - 1]
            )
        work[4, w0 + 1] -= h0 * ends[1, jj]
        work[4, w0 + kk - 1] -= hl * ends[3, jj]
        for k in range(2, kk):
            work[4, w0 + k] -= work[2, k] / work[1, k - 1] * work[4, w0 + k - 1]
        work[4, w0] = ends[1, jj]
        work[4, w0 + kk] = ends[3, jj]
        work[4, w0 + kk - 1] = work[4, w0 + kk - 1] / work[1, kk - 1]
        for k in range(kk - 2, 0, -1):
            work[4, w0 + k] = (work[4, w0 + k] - work[3, k] * work[4, w0 + k + 1]) / work[1, k]
        work[4, 1] += work[0, 1] * work[4, w0 + 1]
        work[4, kk - 1] += work[0, kk - 1] * work[4, w0 + kk - 1]
        # Piece k: q(tau) = y_k + tau (D_k - h^2 (2 w_k + w_(k+1)) / 6) + tau^2 h^2 w_k / 2
        #                   + tau^3 h^2 (w_(k+1) - w_k) / 6.
        for k in range(kk):
            h2 = h[k] * h[k]
            y_l, y_r = work[4, k], work[4, k + 1]
            w_l, w_r = work[4, w0 + k], work[4, w0 + k + 1]
            cp[0, jj, cb, k] = y_l
            cp[1, jj, cb, k] = (y_r - y_l) - h2 * (2.0 * w_l + w_r) / 6.0
            cp[2, jj, cb, k] = 0.5 * h2 * w_l
            cp[3, jj, cb, k] = h2 * (w_r - w_l) / 6.0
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
