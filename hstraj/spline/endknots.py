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
import scipy.linalg.lapack as lapack
from numpy.typing import NDArray

from hstraj.errors import SplineError

FloatArray = NDArray[np.float64]

__all__ = ["piece_intervals", "via_piece_index"]


def via_piece_index(m: int) -> NDArray[np.intp]:
    """Knot index of each via point among the m + 3 knots of the end-knot cubic (m + 1,)."""
    if m == 1:
        return np.array([0, 3])
    return np.concatenate(([0], np.arange(2, m + 1), [m + 2]))


def piece_intervals(dt: FloatArray) -> FloatArray:
    """Durations (B, m + 2) [s] of the pieces for via intervals dt (B, m).

    The first and last intervals are halved (one interval: cut in thirds). The last piece is
    ``T - x`` (exact, by Sterbenz's lemma), so that the pieces' cumulative sums give the via
    times exactly as ``numpy.cumsum(dt)`` does, the end time included.
    """
    bsz, m = dt.shape
    h = np.empty((bsz, m + 2))
    if m == 1:
        h[:, :2] = dt / 3.0
    else:
        h[:, 0] = h[:, 1] = 0.5 * dt[:, 0]
        h[:, 2:m] = dt[:, 1 : m - 1]
        h[:, m] = 0.5 * dt[:, -1]
    with np.errstate(invalid="ignore", over="ignore"):  # non-finite dt: the caller refuses it
        total = np.add.accumulate(dt, axis=1)[:, -1]
        before = np.add.accumulate(h[:, :-1], axis=1)[:, -1]
        h[:, -1] = total - before
    return h


class EndKnotCubic:
    """Piece polynomials of the end-knot cubic for a batch of interval vectors.

    Same role as ``hstraj.spline.hermite._Hermite``: built once for fixed via points and
    boundary, then asked for the coefficients of any batch of intervals.

    Args:
        q: via points (m + 1, n) [rad].
        v0, v1: end velocities (n,) [rad/s]; a0, a1: end accelerations (n,) [rad/s^2].
    """

    degree = 3

    def __init__(
        self, q: FloatArray, v0: FloatArray, v1: FloatArray, a0: FloatArray, a1: FloatArray
    ) -> None:
        self.m = q.shape[0] - 1
        self.n = q.shape[1]
        self.via_index = via_piece_index(self.m)
        self.q = np.ascontiguousarray(q.T)  # (n, m + 1)
        self.v0, self.v1, self.a0, self.a1 = (np.asarray(e, float)[:, None] for e in
                                              (v0, v1, a0, a1))  # (n, 1)

    def pieces(self, dt: FloatArray) -> FloatArray:
        """Piece durations (B, m + 2) [s]."""
        return piece_intervals(dt)

    def coefficients(self, dt: FloatArray, batched: bool) -> FloatArray:
        """Power coefficients (4, n, B, K) of each piece in its normalised time, K = m + 2.

        Raises:
            SplineError: the tridiagonal system could not be solved (never for valid dt).
        """
        n, bsz, K = self.n, dt.shape[0], self.m + 2
        h = self.pieces(dt)  # (B, K)
        g = 1.0 / h
        # Knot positions y_0..y_K (n, B, K + 1): the via points; the extra knots' base part.
        y = np.zeros((n, bsz, K + 1))
        y[:, :, self.via_index] = self.q[:, None, :]
        s = np.zeros((bsz, K + 1))  # y_e = base_e + s_e w_e at the extra knots
        h0, hl = h[:, 0], h[:, -1]
        y[:, :, 1] = self.q[:, None, 0] + h0 * self.v0 + (h0 * h0 / 3.0) * self.a0
        y[:, :, K - 1] = self.q[:, None, -1] - hl * self.v1 + (hl * hl / 3.0) * self.a1
        s[:, 1] = h0 * h0 / 6.0
        s[:, K - 1] = hl * hl / 6.0
        # Rows k = 1..K-1 (interior knots) of the tridiagonal system in w_1..w_(K-1).
        hl_, hr_ = h[:, :-1], h[:, 1:]  # h_(k-1), h_k: (B, K - 1)
        gl_, gr_ = g[:, :-1], g[:, 1:]
        diag = 2.0 * (hl_ + hr_) + 6.0 * (gl_ + gr_) * s[:, 1:K]
        lower = hl_[:, 1:] - 6.0 * gl_[:, 1:] * s[:, 1 : K - 1]  # coefficient of w_(k-1)
        upper = hr_[:, :-1] - 6.0 * gr_[:, :-1] * s[:, 2:K]  # coefficient of w_(k+1)
        rhs = 6.0 * (gr_ * y[:, :, 2:] - (gl_ + gr_) * y[:, :, 1:K] + gl_ * y[:, :, : K - 1])
        rhs[:, :, 0] -= h0 * self.a0
        rhs[:, :, -1] -= hl * self.a1
        # Stack the candidates block-diagonally (no coupling between them).
        dl = np.zeros((bsz, K - 1))
        du = np.zeros((bsz, K - 1))
        dl[:, : K - 2] = lower
        du[:, : K - 2] = upper
        b = rhs.reshape(n, -1).T  # (B (K - 1), n)
        _, _, _, w, info = lapack.dgtsv(dl.ravel()[:-1], diag.ravel(), du.ravel()[:-1], b)
        if info != 0:
            raise SplineError(
                f"end-knot cubic system could not be solved (LAPACK info {info})"
            )
        acc = np.empty((n, bsz, K + 1))
        acc[:, :, 0] = self.a0
        acc[:, :, K] = self.a1
        acc[:, :, 1:K] = w.T.reshape(n, bsz, K - 1)
        y[:, :, 1] += s[:, 1] * acc[:, :, 1]
        y[:, :, K - 1] += s[:, K - 1] * acc[:, :, K - 1]
        # Piece k: q(tau) = y_k + tau (D_k - h^2 (2 w_k + w_(k+1)) / 6) + tau^2 h^2 w_k / 2
        #                   + tau^3 h^2 (w_(k+1) - w_k) / 6.
        h2 = h * h
        w_left, w_right = acc[:, :, :-1], acc[:, :, 1:]
        cp = np.empty((4, n, bsz, K))
        cp[0] = y[:, :, :-1]
        cp[1] = (y[:, :, 1:] - y[:, :, :-1]) - h2 * (2.0 * w_left + w_right) / 6.0
        cp[2] = 0.5 * h2 * w_left
        cp[3] = h2 * (w_right - w_left) / 6.0
        return cp

    def per_interval(self, per_piece: FloatArray) -> FloatArray:
        """Maxima over each via interval's pieces: (..., K) -> (..., m)."""
        return np.maximum.reduceat(per_piece, self.via_index[:-1], axis=-1)
