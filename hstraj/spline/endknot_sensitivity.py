"""Exact derivatives of per-interval peaks of the end-knot cubic w.r.t. the intervals (#15).

The end-knot cubic (`hstraj.spline.endknots`, ``spline="cubic"``) has K = m + 2 pieces:
the first and last via intervals are cut at their midpoints (one interval: in thirds), so
piece k lasts ``h_k = f_k dt_(i(k))`` with f_k = 1/2, 1 or 1/3. Its unknowns are the
accelerations ``w_1 .. w_(K-1)`` at the interior knots (``w_0 = a0``, ``w_K = a1``), which
solve the tridiagonal C^1 system ``Res(w, h) = 0`` of B&M (Sec. 4.4.3), rows k = 1..K-1:

    h_(k-1) w_(k-1) + 2 (h_(k-1) + h_k) w_k + h_k w_(k+1)
        - 6 ((y_(k+1) - y_k) / h_k - (y_k - y_(k-1)) / h_(k-1)) = 0,

where the extra knots' positions depend on the unknowns and on their pieces:
``y_1 = q_0 + h_0 v_0 + h_0^2 a_0 / 3 + h_0^2 w_1 / 6`` and ``y_(K-1) = q_m - h_l v_1 +
h_l^2 a_1 / 3 + h_l^2 w_(K-1) / 6`` (h_l the last piece). The system matrix A = dRes/dw is
tridiagonal but not symmetric (the extra knots' terms).

A piece's peak F = |q^(r)(tau*)| is a polynomial in ``(y_k, y_(k+1), h^2 w_k, h^2 w_(k+1))``
at its maximiser tau*; as in `hstraj.spline.sensitivity` the envelope theorem fixes tau*,
and implicit differentiation gives

    dF/d dt_i = explicit_i + sum_u dF/dw_u dw_u/d dt_i,   dw/d dt_i = -A^-1 dRes/d dt_i,

where dF/dw and the explicit part carry the extra knots' dependence on w and h. An interval's
peak is the largest over its pieces; each row here is one local maximum of one piece (an
optimizer linearises each, as with `PeakSensitivity.extrema`), so it is smooth in dt.

The rows' place ``tau`` is a code, ``2 l + tau_piece`` with l the piece's place within its
interval (0, 1 or 2) and tau_piece in [0, 1] its normalised time: pieces meet at their ends,
where the jerk jumps, so the code says which piece a row is on. `extrema` returns codes and
`jacobian`, `row_peaks` and `ratio_gradient` take them back, as `PeakSensitivity` does.

The sensitivities of all intervals come from one tridiagonal solve with grouped columns, as
in `hstraj.spline.sensitivity` (intervals ``s, s + S, s + 2S, ...`` share a right-hand side;
each row reads the intervals within S / 2 of its own), with the stride S CHECKED: the
entries at the edge of each row's window must be below ``rtol`` of its scale, else S is
doubled, up to the exact solve (S >= m). O(m S n) per Jacobian.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.sparse
from numpy.typing import ArrayLike, NDArray

from hstraj.spline.endknots import via_piece_index
from hstraj.spline.hermite import _boundary_arrays
from hstraj.spline.local_maxima import (
    basis,
    derivative,
    horner,
    local_maxima,
    refined,
    row_arguments,
)
from hstraj.spline.sensitivity import PeakJacobian, PeakSensitivity
from hstraj.timing.limits import Boundary

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

#: Starting stride (intervals per column group) of the grouped sensitivities: the influence
#: of an interval decays by about 0.27 per knot, as the paper cubic's; doubled on a failed
#: check.
START_STRIDE = 32

# Piece coefficients in tau from the data [y_k, y_(k+1), h^2 w_k, h^2 w_(k+1)] (rows) to the
# powers of tau (columns): q = y_k + tau (D - h^2 (2 w_k + w_(k+1)) / 6) + tau^2 h^2 w_k / 2
# + tau^3 h^2 (w_(k+1) - w_k) / 6, as `hstraj.spline.endknots._endknot_solve` writes them.
_TABLE = np.array([
    [1.0, -1.0, 0.0, 0.0],
    [0.0, 1.0, 0.0, 0.0],
    [0.0, -1.0 / 3.0, 0.5, -1.0 / 6.0],
    [0.0, -1.0 / 6.0, 0.0, 1.0 / 6.0],
])


class EndKnotSensitivity:
    """Derivatives of per-interval peaks of the end-knot cubic, row by local maximum.

    Args:
        q_via: joint via points (n_via, n_joints) [rad].
        boundary: end velocities and accelerations; None for rest to rest.
    """

    degree = 3

    def __init__(self, q_via: ArrayLike, boundary: Boundary | None = None) -> None:
        self.q = np.asarray(q_via, dtype=float)
        self.m = m = self.q.shape[0] - 1
        n = self.q.shape[1]
        v0, v1, a0, a1, _ = _boundary_arrays(boundary, n, 3, extra_knots=True)
        self.ends = np.stack([v0, a0, v1, a1]).astype(float)  # (4, n)
        self.kk = m + 2  # pieces
        self.first = via_piece_index(m)  # first piece of each interval (m + 1,), K at the end
        self.interval = np.repeat(np.arange(m), np.diff(self.first))  # piece -> interval (K,)
        self.local = np.arange(self.kk) - self.first[self.interval]  # place within it
        count = np.diff(self.first)[self.interval]
        self.fraction = np.where(count == 1, 1.0, 1.0 / count)  # h_k / dt_i(k)
        # The knots' via-point positions (K + 1, n); the extra knots' are filled per solve.
        self.y_fixed = np.zeros((self.kk + 1, n))
        self.y_fixed[self.first] = self.q
        self._last: tuple[bytes, tuple[FloatArray, ...]] | None = None

    # -- the tridiagonal system -------------------------------------------------------------
    def _solve(self, dt: FloatArray) -> tuple[FloatArray, ...]:
        """Pieces h (K,), the band of A (3, K - 1), y (K + 1, n), w (K + 1, n), s (K + 1,)."""
        key = dt.tobytes()
        if self._last is not None and self._last[0] == key:
            return self._last[1]
        kk = self.kk
        v0, a0, v1, a1 = self.ends
        h = self.fraction * dt[self.interval]
        g = 1.0 / h
        s = np.zeros(kk + 1)  # dy_k / dw_k: only at the extra knots
        s[1], s[kk - 1] = h[0] ** 2 / 6.0, h[-1] ** 2 / 6.0
        y = self.y_fixed.copy()
        y[1] = self.q[0] + h[0] * v0 + h[0] ** 2 / 3.0 * a0
        y[kk - 1] = self.q[-1] - h[-1] * v1 + h[-1] ** 2 / 3.0 * a1
        k = np.arange(1, kk)
        ab = np.zeros((3, kk - 1))
        ab[1] = 2.0 * (h[k - 1] + h[k]) + 6.0 * (g[k - 1] + g[k]) * s[k]
        ab[0, 1:] = (h[k] - 6.0 * g[k] * s[k + 1])[:-1]  # A[k, k + 1]
        ab[2, :-1] = (h[k - 1] - 6.0 * g[k - 1] * s[k - 1])[1:]  # A[k, k - 1]
        rhs = 6.0 * (g[k, None] * y[k + 1] - (g[k - 1] + g[k])[:, None] * y[k]
                     + g[k - 1, None] * y[k - 1])
        rhs[0] -= h[0] * a0
        rhs[-1] -= h[-1] * a1
        w = np.empty((kk + 1, self.q.shape[1]))
        w[0], w[kk] = a0, a1
        w[1:kk] = scipy.linalg.solve_banded((1, 1), ab, rhs, check_finite=False)
        y[1] += s[1] * w[1]
        y[kk - 1] += s[kk - 1] * w[kk - 1]
        out = (h, ab, y, w, s)
        self._last = (key, out)
        return out

    def _residual_terms(
        self, h: FloatArray, y: FloatArray, w: FloatArray
    ) -> tuple[IntArray, IntArray, FloatArray]:
        """Residual derivatives dRes/dh_p at fixed w: unknown u (C,), piece p (C,), value (C, n).

        Piece p is the right piece of knot p and the left one of knot p + 1; the first and
        last pieces also move their extra knot's position y_1, y_(K-1).
        """
        kk = self.kk
        v0, a0, v1, a1 = self.ends
        g = 1.0 / h
        p = np.arange(kk)
        slope = (y[1:] - y[:-1]) * (g * g)[:, None]  # (y_(p+1) - y_p) / h_p^2  (K, n)
        right = 2.0 * w[:-1] + w[1:] + 6.0 * slope  # row p
        left = w[:-1] + 2.0 * w[1:] - 6.0 * slope  # row p + 1
        dy1 = v0 + 2.0 / 3.0 * h[0] * a0 + h[0] / 3.0 * w[1]  # dy_1 / dh_0
        dyl = -v1 + 2.0 / 3.0 * h[-1] * a1 + h[-1] / 3.0 * w[kk - 1]  # dy_(K-1) / dh_l
        rows = [p[1:], p[:-1] + 1, np.array([1, 2]), np.array([kk - 1, kk - 2])]
        pieces = [p[1:], p[:-1], np.array([0, 0]), np.array([kk - 1, kk - 1])]
        values = [right[1:], left[:-1],
                  np.stack([6.0 * (g[0] + g[1]) * dy1, -6.0 * g[1] * dy1]),
                  np.stack([6.0 * (g[-2] + g[-1]) * dyl, -6.0 * g[-2] * dyl])]
        return np.concatenate(rows) - 1, np.concatenate(pieces), np.concatenate(values)

    # -- rows -------------------------------------------------------------------------------
    def _pieces(self, seg: IntArray, code: FloatArray) -> tuple[IntArray, FloatArray]:
        """Piece (R,) and its tau (R,) of rows on intervals seg at tau codes."""
        place = np.clip(np.floor(code / 2.0).astype(np.intp), 0, None)
        piece = np.minimum(self.first[seg] + place, self.first[seg + 1] - 1)
        return piece, code - 2.0 * (piece - self.first[seg])

    def _data(self, y: FloatArray, w: FloatArray, h: FloatArray, piece: IntArray,
              jnt: IntArray) -> FloatArray:
        hh = h[piece] ** 2
        return np.stack([y[piece, jnt], y[piece + 1, jnt], hh * w[piece, jnt],
                         hh * w[piece + 1, jnt]], axis=1)  # (R, 4)

    def extrema(
        self, dt: ArrayLike, segment: ArrayLike, joint: ArrayLike, order: ArrayLike
    ) -> tuple[IntArray, FloatArray, FloatArray]:
        """Every local maximum of |q^(r)| on each piece of each row's interval, ends included.

        Args:
            dt: intervals (m,) [s].
            segment: via interval of each row (R,).
            joint: joint of each row (R,).
            order: derivative of each row (R,): 1, 2 or 3.

        Returns:
            row (K,), tau code (K,) (see the module notes) and value (K,) [rad/s^r].
        """
        dt, seg, jnt, order = row_arguments(dt, segment, joint, order)
        h, _, y, w, _ = self._solve(dt)
        count = self.first[seg + 1] - self.first[seg]
        row = np.repeat(np.arange(seg.size), count)
        piece = self.first[seg[row]] + (np.arange(row.size) - np.repeat(
            np.cumsum(count) - count, count))
        coef = self._data(y, w, h, piece, jnt[row]) @ _TABLE
        out_row, out_tau, out_val = [], [], []
        for r in (1, 2, 3):
            idx = np.flatnonzero(order[row] == r)
            if idx.size == 0:
                continue
            rr, t, val = local_maxima(coef[idx], r)
            at = idx[rr]
            out_row.append(row[at])
            out_tau.append(2.0 * (piece[at] - self.first[seg[row[at]]]) + t)
            out_val.append(np.abs(val) / h[piece[at]] ** r)
        if not out_row:
            return np.zeros(0, np.intp), np.zeros(0), np.zeros(0)
        return np.concatenate(out_row), np.concatenate(out_tau), np.concatenate(out_val)

    def row_peaks(
        self, dt: ArrayLike, segment: ArrayLike, joint: ArrayLike, order: ArrayLike,
        tau: ArrayLike,
    ) -> tuple[FloatArray, FloatArray]:
        """|q^(r)| at the local maxima near the rows' tau codes (R,), and their codes."""
        dt, seg, jnt, order = row_arguments(dt, segment, joint, order)
        h, _, y, w, _ = self._solve(dt)
        piece, t = self._pieces(seg, np.asarray(tau, dtype=float))
        coef = self._data(y, w, h, piece, jnt) @ _TABLE
        peak = np.empty(seg.size)
        for r in (1, 2, 3):
            sel = np.flatnonzero(order == r)
            if sel.size:
                t[sel] = refined(coef[sel], r, t[sel])
                val = horner(derivative(coef[sel], r), t[sel, None])[:, 0]
                peak[sel] = np.abs(val) / h[piece[sel]] ** r
        return peak, 2.0 * (piece - self.first[seg]) + t

    def _row_terms(
        self, dt: FloatArray, seg: IntArray, jnt: IntArray, order: IntArray,
        tau: ArrayLike | None, refine: bool,
    ) -> tuple[tuple[FloatArray, ...], IntArray, FloatArray, FloatArray, FloatArray,
               FloatArray]:
        """What every row's derivative is made of.

        Returns the solve, each row's piece, tau code and peak, dF/dw at its piece's two
        knots (R, 2) and its explicit d/d dt of its own interval (R,).
        """
        solved = self._solve(dt)
        h, _, y, w, s = solved
        if tau is None:  # each row's largest local maximum over its interval's pieces
            row, code, value = self.extrema(dt, seg, jnt, order)
            best = np.full(seg.size, -1.0)
            np.maximum.at(best, row, value)
            first = np.flatnonzero(value == best[row])
            pick = np.empty(seg.size, np.intp)
            pick[row[first[::-1]]] = first[::-1]  # the first place of each row's maximum
            tau = code[pick]
        piece, t = self._pieces(seg, np.asarray(tau, dtype=float).copy())
        data = self._data(y, w, h, piece, jnt)
        coef = data @ _TABLE
        wv = np.empty((seg.size, 4))
        for r in (1, 2, 3):
            sel = order == r
            if np.any(sel):
                if refine:
                    t[sel] = refined(coef[sel], r, t[sel])
                wv[sel] = basis(t[sel], r, 3) @ _TABLE.T
        hp = h[piece]
        hr = hp ** (-order.astype(float))
        signed = hr * np.einsum("rk,rk->r", wv, data)
        sigma = np.where(signed >= 0.0, 1.0, -1.0)
        sh = sigma * hr
        d_y = sh[:, None] * wv[:, :2]  # dF / dy at the piece's two knots
        d_w = sh[:, None] * (hp * hp)[:, None] * wv[:, 2:] + d_y * s[np.stack(
            [piece, piece + 1], axis=1)]  # dF / dw, through y at an extra knot too
        d_h = sh * (-order * np.einsum("rk,rk->r", wv, data)
                    + 2.0 * (wv[:, 2] * data[:, 2] + wv[:, 3] * data[:, 3])) / hp
        explicit = self.fraction[piece] * d_h
        # An extra knot's position moves with its piece (the first or the last), which lies in
        # the row's own interval.
        kk = self.kk
        v0, a0, v1, a1 = self.ends
        dy1 = v0[jnt] + 2.0 / 3.0 * h[0] * a0[jnt] + h[0] / 3.0 * w[1, jnt]
        dyl = -v1[jnt] + 2.0 / 3.0 * h[-1] * a1[jnt] + h[-1] / 3.0 * w[kk - 1, jnt]
        for side in (0, 1):
            knot = piece + side
            explicit += np.where(knot == 1, d_y[:, side] * dy1 * self.fraction[0], 0.0)
            explicit += np.where(knot == kk - 1, d_y[:, side] * dyl * self.fraction[-1], 0.0)
        return solved, piece, 2.0 * (piece - self.first[seg]) + t, np.abs(signed), d_w, explicit

    # -- derivatives ------------------------------------------------------------------------
    def jacobian(
        self, dt: ArrayLike, segment: ArrayLike, joint: ArrayLike, order: ArrayLike, *,
        tau: ArrayLike | None = None, scale: ArrayLike | None = None, rtol: float = 1e-10,
        refine: bool = False,
    ) -> PeakJacobian:
        """Peaks of the rows (interval, joint, order) and their exact derivatives d peak / d dt.

        Args:
            dt: intervals (m,) [s].
            segment: via interval of each row (R,).
            joint: joint of each row (R,).
            order: derivative of each row (R,): 1, 2 or 3.
            tau: each row's tau code (R,) (from `extrema`); None for the largest maximum.
            scale: what a row's entries are measured against (R,) [rad/s^r]; None: its peak.
            rtol: bound on the window-edge entries times their interval, relative to the
                row's scale (the check of the column-group stride, as in `PeakSensitivity`).
            refine: move each given interior tau to the nearby local maximiser first.

        Returns:
            A `PeakJacobian` (peak, tau codes, the sparse (R, m) Jacobian, stride, edge).
        """
        dt, seg, jnt, order = row_arguments(dt, segment, joint, order)
        m, n, kk, rows = self.m, self.q.shape[1], self.kk, seg.size
        (h, ab, y, w, _), piece, code, peak, d_w, explicit = self._row_terms(
            dt, seg, jnt, order, tau, refine)
        u, p, val = self._residual_terms(h, y, w)
        row_scale = peak if scale is None else np.broadcast_to(np.asarray(scale, float), (rows,))
        row_scale = np.where(row_scale > 0, row_scale, np.finfo(float).tiny)
        stride = START_STRIDE
        while True:
            # Intervals i = s mod cols share right-hand side s (column grouping); a row reads
            # the intervals within `width` of its own, where no other member of the group is.
            exact = stride >= m
            cols = m if exact else stride
            rhs = np.zeros((kk - 1, cols, n))
            np.add.at(rhs, (u, self.interval[p] % cols), -self.fraction[p, None] * val)
            dw = np.zeros((kk + 1, cols, n))  # d w_k / d dt_i, 0 at the ends (w_0, w_K fixed)
            dw[1:kk] = scipy.linalg.solve_banded(
                (1, 1), ab, rhs.reshape(kk - 1, -1), check_finite=False
            ).reshape(kk - 1, cols, n)
            width = m - 1 if exact else (cols - 1) // 2
            k = seg[:, None] + np.arange(-width, width + 1)  # (R, 2 width + 1)
            valid = (k >= 0) & (k < m)
            kc = np.clip(k, 0, m - 1)
            grp, jj = kc % cols, jnt[:, None]
            entries = (d_w[:, :1] * dw[piece[:, None], grp, jj]
                       + d_w[:, 1:] * dw[piece[:, None] + 1, grp, jj])
            entries[~valid] = 0.0
            entries[:, width] += explicit  # offset 0 is the row's own interval
            mag = np.abs(entries) * dt[kc]
            edge = float(np.max(np.maximum(mag[:, 0], mag[:, -1]) / row_scale)) if rows else 0.0
            if exact or edge <= rtol:
                break
            stride *= 2
        rr, cc = np.nonzero(valid)
        jac = scipy.sparse.csr_matrix((entries[rr, cc], (rr, kc[rr, cc])), shape=(rows, m))
        return PeakJacobian(peak, code, jac, min(stride, m), 0.0 if exact else edge)

    def ratio_gradient(
        self, dt: ArrayLike, segment: ArrayLike, joint: ArrayLike, order: ArrayLike,
        tau: ArrayLike, scale: ArrayLike, weights: ArrayLike,
    ) -> tuple[FloatArray, FloatArray]:
        """Ratios rho_i = (peak_i / scale_i)^(1 / order_i) and the gradient of sum w_i rho_i.

        The adjoint form (one tridiagonal solve with A^T, a right-hand side per joint), rows
        refined to their nearby local maxima as in `PeakSensitivity.ratio_gradient`.

        Returns:
            rho (R,) and the gradient (m,) [1/s].
        """
        dt, seg, jnt, order = row_arguments(dt, segment, joint, order)
        m, n, kk = self.m, self.q.shape[1], self.kk
        (h, ab, y, w, _), piece, _, peak, d_w, explicit = self._row_terms(
            dt, seg, jnt, order, tau, True)
        rho = (peak / np.asarray(scale, dtype=float)) ** (1.0 / order)
        with np.errstate(divide="ignore", invalid="ignore"):
            wt = np.where(peak > 0, np.asarray(weights, float) * rho / (order * peak), 0.0)
        grad = np.bincount(seg, wt * explicit, minlength=m).astype(float)
        b = np.zeros((kk + 1, n))
        for side in (0, 1):
            np.add.at(b, (piece + side, jnt), wt * d_w[:, side])
        abt = np.zeros_like(ab)  # the band of A^T
        abt[1], abt[0, 1:], abt[2, :-1] = ab[1], ab[2, :-1], ab[0, 1:]
        mu = scipy.linalg.solve_banded((1, 1), abt, b[1:kk], check_finite=False)
        u, p, val = self._residual_terms(h, y, w)
        np.add.at(grad, self.interval[p], -self.fraction[p] * np.einsum("cj,cj->c", mu[u], val))
        return rho, grad


#: What tsqp's sparse SQP differentiates: the spline with knots at the via points, or the
#: end-knot cubic.
Sensitivity = PeakSensitivity | EndKnotSensitivity


def sensitivity_for(
    q_via: ArrayLike, degree: int, boundary: Boundary | None, extra_knots: bool
) -> Sensitivity:
    """The peak sensitivities of a spline form: the end-knot cubic's or `PeakSensitivity`."""
    if extra_knots and degree == 3:
        return EndKnotSensitivity(q_via, boundary)
    return PeakSensitivity(q_via, degree, boundary)
