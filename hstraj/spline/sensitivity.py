"""Exact derivatives of per-segment peaks with respect to the intervals (issue 15).

The interpolating spline in Hermite form has unknown knot velocities (cubic) or velocities
and accelerations (quintic) ``x`` that solve a banded SPD system ``A(dt) x = b(dt)`` (see
`hstraj.spline`). The end knots' derivatives are the boundary's (fixed, not unknowns): they
enter b through the first and last segments' coupling and those segments' Hermite data
(``dt v0, dt^2 a0, ...``) explicitly, so a non-rest boundary changes no formula below.

A segment peak ``F = max_tau |q^(r)(tau)|`` of joint j on segment i is the
value of a polynomial at its maximiser tau*; by the envelope theorem (tau* is a maximiser, so
the derivative of F along tau* vanishes, or tau* sits at a segment end that does not move in
the normalised time tau) ``dF/d dt = dF/d dt |_(tau* fixed)``, and

    dF/d dt_k = explicit_ik - lambda^T dRes/d dt_k,   A lambda = dF/dx,   Res = A x - b

(implicit differentiation, adjoint form). ``dF/dx`` has at most four entries (the two knots
of segment i) and ``dRes/d dt_k`` too (the rows of knots k and k + 1), so each Jacobian
entry is a few products with entries of ``A^-1``.

Entries of ``A^-1`` decay geometrically away from the diagonal (the influence of an interval
on a distant segment fades; about 0.27 per knot for the cubic, 0.43 for the quintic on equal
intervals), so they are computed for all unknowns at once with a small number of
right-hand sides: the unit vectors of unknowns ``u, u + S, u + 2S, ...`` are summed into one
column (column grouping), one banded solve gives the ``S`` columns, and entry ``(v, u)`` is
read from column ``u mod S`` for ``|v - u| < S / 2``. The stride is CHECKED, not assumed:
the Jacobian entries at the edge of each row's window (the largest ones left out, and the
size of what the other members of the group add) must be below ``rtol`` times the row's
largest entry; otherwise the stride is doubled (up to the exact inverse). The cost per
Jacobian is one banded Cholesky factorisation and a solve with ``S`` right-hand sides,
O(m S), plus O(rows x window) for the entries: linear in m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.sparse
from numpy.typing import ArrayLike, NDArray

from hstraj.spline.hermite import _boundary_arrays
from hstraj.spline.local_maxima import (
    basis,
    derivative,
    horner,
    local_maxima,
    maximiser,
    refined,
    row_arguments,
)
from hstraj.timing.limits import Boundary

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

# Hermite bases: row = datum [q_i, D_i, dt v_i, dt^2 a_i, dt v_i+1, dt^2 a_i+1] (quintic) or
# [q_i, D_i, dt v_i, dt v_i+1] (cubic), column = power of tau = (t - t_i) / dt_i.
_HERMITE = {
    5: np.array([
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, 10.0, -15.0, 6.0],
        [0.0, 1.0, 0.0, -6.0, 8.0, -3.0],
        [0.0, 0.0, 0.5, -1.5, 1.5, -0.5],
        [0.0, 0.0, 0.0, -4.0, 7.0, -3.0],
        [0.0, 0.0, 0.0, 0.5, -1.0, 0.5],
    ]),
    3: np.array([
        [1.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 3.0, -2.0],
        [0.0, 1.0, -2.0, 1.0],
        [0.0, 0.0, -1.0, 1.0],
    ]),
}
# Starting stride (segments per column group) of the grouped sensitivities: enough for
# rtol=1e-10 at the decay rates of equal intervals; doubled when the check fails.
_START_STRIDE = {5: 64, 3: 32}


@dataclass(frozen=True)
class PeakJacobian:
    """Peaks of selected (segment, joint, order) rows and their derivatives.

    Attributes:
        peak: max |q^(r)| on the segment (R,) [rad/s^r].
        tau: its location in the segment's normalised time (R,) [-], in [0, 1].
        jacobian: d peak / d dt, sparse (R, m) [rad/s^(r+1)].
        stride: column-group stride of the inverse actually used (unknowns; N = exact).
        edge: largest |entry| x dt at a window edge over the row's scale (the check); 0 when
            the inverse is exact.
    """

    peak: FloatArray
    tau: FloatArray
    jacobian: scipy.sparse.csr_matrix
    stride: int
    edge: float


class PeakSensitivity:
    """Derivatives of per-segment peaks of the interpolating spline (knots at the via points).

    Args:
        q_via: joint via points (n_via, n_joints) [rad].
        degree: 3 (the paper's cubic: end velocities) or 5 (quintic: end velocities and
            accelerations).
        boundary: end velocities and accelerations; None for rest to rest. The paper's
            cubic refuses non-zero end accelerations (`hstraj.errors.SplineError`).
    """

    def __init__(
        self, q_via: ArrayLike, degree: int, boundary: Boundary | None = None
    ) -> None:
        self.q = np.asarray(q_via, dtype=float)
        if degree not in _HERMITE:
            raise ValueError(f"degree must be 3 or 5, got {degree!r}")
        self.degree = degree
        v0, v1, a0, a1, _ = _boundary_arrays(boundary, self.q.shape[1], degree)
        self.ends = np.stack([v0, a0, v1, a1]).astype(float)  # (4, n)
        self.m = self.q.shape[0] - 1
        self.delta = np.diff(self.q, axis=0)  # (m, n)
        self.c = 2 if degree == 5 else 1  # unknowns per interior knot
        self.n_unknowns = self.c * (self.m - 1)
        self._last: tuple[bytes, tuple[FloatArray, FloatArray, FloatArray]] | None = None

    # -- the banded system -----------------------------------------------------------------
    def _band(self, g: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Upper band storage of A (u + 1, N) and the right-hand sides b (N, n)."""
        m, d = self.m, self.delta
        g2, g3 = g * g, g * g * g
        if self.degree == 3:
            ab = np.zeros((2, m - 1))
            ab[1] = 2.0 * (g[:-1] + g[1:])
            ab[0, 1:] = g[1:-1]
            rhs = 3.0 * ((g2 * d.T)[:, :-1] + (g2 * d.T)[:, 1:]).T
            rhs[0] -= g[0] * self.ends[0]  # the known end velocities' share
            rhs[-1] -= g[-1] * self.ends[2]
            return ab, rhs
        ab = np.zeros((4, 2 * (m - 1)))
        ab[3, 0::2] = 192.0 * (g3[:-1] + g3[1:])  # A[v_k, v_k]
        ab[3, 1::2] = 9.0 * (g[:-1] + g[1:])  # A[a_k, a_k]
        ab[2, 1::2] = 36.0 * (g2[1:] - g2[:-1])  # A[v_k, a_k]
        inner = slice(1, m - 1)  # segments k = 1..m-2 couple knots k and k + 1
        ab[1, 2::2] = 168.0 * g3[inner]  # A[v_k, v_k+1]
        ab[0, 3::2] = -24.0 * g2[inner]  # A[v_k, a_k+1]
        ab[2, 2::2] = 24.0 * g2[inner]  # A[a_k, v_k+1]
        ab[1, 3::2] = -3.0 * g[inner]  # A[a_k, a_k+1]
        g4d, g3d = (g2 * g2)[:, None] * d, g3[:, None] * d
        rhs = np.empty((2 * (m - 1), d.shape[1]))
        rhs[0::2] = 360.0 * (g4d[:-1] + g4d[1:])
        rhs[1::2] = 60.0 * (g3d[1:] - g3d[:-1])
        # The known end knots' share: A[knot 1, knot 0] (segment 0), A[knot m-1, knot m].
        v0, a0, v1, a1 = self.ends
        rhs[0] -= 168.0 * g3[0] * v0 + 24.0 * g2[0] * a0
        rhs[1] -= -24.0 * g2[0] * v0 - 3.0 * g[0] * a0
        rhs[-2] -= 168.0 * g3[-1] * v1 - 24.0 * g2[-1] * a1
        rhs[-1] -= 24.0 * g2[-1] * v1 - 3.0 * g[-1] * a1
        return ab, rhs

    def knot_derivatives(self, dt: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Knot velocities and accelerations (m + 1, n); the boundary's at the end knots."""
        dt = np.asarray(dt, dtype=float)
        return self._solve(1.0 / dt)[1:]

    def _solve(self, g: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Cholesky factor of A and the knot derivatives.

        The last one is kept: the optimizer asks for `extrema` and `jacobian` at one point.
        """
        key = g.tobytes()
        if self._last is not None and self._last[0] == key:
            return self._last[1]
        out = self._solve_new(g)
        self._last = (key, out)
        return out

    def _solve_new(self, g: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        m, n = self.m, self.q.shape[1]
        vel = np.zeros((m + 1, n))
        acc = np.zeros((m + 1, n))
        vel[0], acc[0], vel[m], acc[m] = self.ends
        if m == 1:
            return np.zeros((0, 0)), vel, acc
        ab, rhs = self._band(g)
        chol = scipy.linalg.cholesky_banded(ab, lower=False, check_finite=False)
        x = scipy.linalg.cho_solve_banded((chol, False), rhs, check_finite=False)
        if self.degree == 5:
            vel[1:m], acc[1:m] = x[0::2], x[1::2]
        else:
            vel[1:m] = x
        return chol, vel, acc

    # -- rows: coefficients and maximisers -------------------------------------------------
    def _hermite_data(
        self, dt: FloatArray, vel: FloatArray, acc: FloatArray, seg: IntArray, joint: IntArray
    ) -> FloatArray:
        h = dt[seg]
        cols = [self.q[seg, joint], self.delta[seg, joint], h * vel[seg, joint]]
        if self.degree == 5:
            cols += [h * h * acc[seg, joint], h * vel[seg + 1, joint],
                     h * h * acc[seg + 1, joint]]
        else:
            cols += [h * vel[seg + 1, joint]]
        return np.stack(cols, axis=1)  # (R, 4 or 6)

    def row_peaks(
        self, dt: ArrayLike, segment: ArrayLike, joint: ArrayLike, order: ArrayLike,
        tau: ArrayLike,
    ) -> tuple[FloatArray, FloatArray]:
        """|q^(r)| at the local maxima near tau of rows (segment, joint, order) (R,) each.

        Each given interior tau is moved to the nearby local maximiser at these intervals
        (the same rows `extrema` found at a nearby point), ends stay ends: the values an
        optimizer's linearised rows predict, without a search over the whole segment.

        Returns:
            peak (R,) [rad/s^r] and its tau (R,) [-].
        """
        dt, seg, jnt, order = row_arguments(dt, segment, joint, order)
        tau = np.asarray(tau, dtype=float).copy()
        _, vel, acc = self._solve(1.0 / dt)
        coef = self._hermite_data(dt, vel, acc, seg, jnt) @ _HERMITE[self.degree]
        peak = np.empty(seg.size)
        for r in (1, 2, 3):
            sel = np.flatnonzero(order == r)
            if sel.size == 0:
                continue
            c = coef[sel]
            tau[sel] = refined(c, r, tau[sel])
            f0 = derivative(c, r)
            peak[sel] = np.abs(horner(f0, tau[sel, None])[:, 0]) / dt[seg[sel]] ** r
        return peak, tau

    def extrema(
        self, dt: ArrayLike, segment: ArrayLike, joint: ArrayLike, order: ArrayLike
    ) -> tuple[IntArray, FloatArray, FloatArray]:
        """Every local maximum of |q^(r)| on each row's segment, the segment ends included.

        A peak is the largest of them; when two are close in value the largest one can jump
        from one place to another as the intervals change, so an optimizer linearises each
        of them (each is smooth in dt: the envelope theorem at an interior maximum, a fixed
        point at an end).

        Args:
            dt: intervals (m,) [s].
            segment: segment of each row (R,).
            joint: joint of each row (R,).
            order: derivative of each row (R,): 1, 2 or 3.

        Returns:
            row (K,): index of the row each extremum belongs to; tau (K,) [-]: its place
            in the segment; value (K,) [rad/s^r]: |q^(r)| there.
        """
        dt, seg, jnt, order = row_arguments(dt, segment, joint, order)
        _, vel, acc = self._solve(1.0 / dt)
        coef = self._hermite_data(dt, vel, acc, seg, jnt) @ _HERMITE[self.degree]
        out_row, out_tau, out_val = [], [], []
        for r in (1, 2, 3):
            idx = np.flatnonzero(order == r)
            if idx.size == 0:
                continue
            rr, t, val = local_maxima(coef[idx], r)
            out_row.append(idx[rr])
            out_tau.append(t)
            out_val.append(np.abs(val) / dt[seg[idx[rr]]] ** r)
        if not out_row:
            return np.zeros(0, np.intp), np.zeros(0), np.zeros(0)
        return np.concatenate(out_row), np.concatenate(out_tau), np.concatenate(out_val)

    # -- the Jacobian ----------------------------------------------------------------------
    def _residual_derivatives(
        self, g: FloatArray, vel: FloatArray, acc: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """D Res / d dt_k of the rows of knot k (right) and knot k + 1 (left): (m, c, n) each.

        ``Res = A x - b``; segment k is the right segment of knot k and the left one of knot
        k + 1, and only those rows depend on dt_k (through g_k = 1 / dt_k).
        """
        gk = g[:, None]
        d = self.delta
        v0, v1, a0, a1 = vel[:-1], vel[1:], acc[:-1], acc[1:]
        chain = -gk * gk  # d g / d dt
        if self.degree == 3:
            right = (2.0 * v0 + v1 - 6.0 * gk * d) * chain
            left = (v0 + 2.0 * v1 - 6.0 * gk * d) * chain
            return right[:, None], left[:, None]
        g2, g3 = gk * gk, gk * gk * gk
        right = np.stack([
            576.0 * g2 * v0 + 72.0 * gk * a0 + 504.0 * g2 * v1 - 48.0 * gk * a1 - 1440.0 * g3 * d,
            72.0 * gk * v0 + 9.0 * a0 + 48.0 * gk * v1 - 3.0 * a1 - 180.0 * g2 * d,
        ], axis=1)
        left = np.stack([
            504.0 * g2 * v0 + 48.0 * gk * a0 + 576.0 * g2 * v1 - 72.0 * gk * a1 - 1440.0 * g3 * d,
            -48.0 * gk * v0 - 3.0 * a0 - 72.0 * gk * v1 + 9.0 * a1 + 180.0 * g2 * d,
        ], axis=1)
        return right * chain[:, None], left * chain[:, None]

    def _knot_sensitivities(
        self, chol: FloatArray, right: FloatArray, left: FloatArray, stride: int
    ) -> FloatArray:
        """dx/d dt_k = -A^-1 dRes/d dt_k for the column groups {k : k mod stride = s}.

        Returns (N, stride, n): column s holds the sum over the group's segments k (their
        responses overlap only in their tails, which the caller's check bounds).
        """
        m, c, n = self.m, self.c, self.q.shape[1]
        cols = min(stride, m)
        rhs = np.zeros((self.n_unknowns, cols, n))
        group = np.arange(m) % cols
        # Rows of knot k (right segment k, k >= 1) and knot k + 1 (left segment k, k <= m - 2).
        for cv in range(c):
            rhs[c * (np.arange(1, m) - 1) + cv, group[1:]] += right[1:, cv]
            rhs[c * np.arange(m - 1) + cv, group[:-1]] += left[:-1, cv]
        x = scipy.linalg.cho_solve_banded((chol, False), rhs.reshape(self.n_unknowns, -1),
                                          check_finite=False)
        return -x.reshape(self.n_unknowns, cols, n)

    def _row_terms(
        self, dt: FloatArray, seg: IntArray, jnt: IntArray, order: IntArray,
        tau: ArrayLike | None, refine: bool,
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray,
               FloatArray, FloatArray]:
        """What every row's derivative is made of.

        Returns g = 1/dt, the Cholesky factor, knot velocities and accelerations, tau, the
        peak, dF/d(knot unknowns) (R, 2c) and the explicit dF/d dt_i (R,).
        """
        c, p = self.c, self.degree
        g = 1.0 / dt
        chol, vel, acc = self._solve(g)
        data = self._hermite_data(dt, vel, acc, seg, jnt)  # (R, 2 + 2c)
        table = _HERMITE[p]
        coef = data @ table  # (R, p + 1) power coefficients in tau
        rows = seg.size
        given = tau is not None
        tau = np.empty(rows) if tau is None else np.asarray(tau, dtype=float).copy()
        w = np.empty((rows, table.shape[0]))
        for r in (1, 2, 3):
            sel = order == r
            if np.any(sel):
                if not given:
                    tau[sel] = maximiser(coef[sel], r)
                elif refine:
                    tau[sel] = refined(coef[sel], r, tau[sel])
                w[sel] = basis(tau[sel], r, p) @ table.T
        h = dt[seg]
        hr = h ** (-order.astype(float))
        signed = hr * np.einsum("rk,rk->r", w, data)
        sigma = np.where(signed >= 0.0, 1.0, -1.0)
        peak = np.abs(signed)
        # dF/d(knot unknowns): at knot i (columns 0..c-1) and knot i + 1 (c..2c-1).
        powers = np.array([1.0, 2.0])[:c]
        local = np.empty((rows, 2 * c))
        local[:, :c] = sigma[:, None] * hr[:, None] * h[:, None] ** powers * w[:, 2 : 2 + c]
        local[:, c:] = sigma[:, None] * hr[:, None] * h[:, None] ** powers * w[:, 2 + c :]
        # Explicit d/d dt_i at fixed knot unknowns and fixed tau.
        knot_terms = w[:, 2:] * data[:, 2:] * np.tile(powers, 2)  # d(h^k y)/dh * h = k h^k y
        explicit = sigma * hr / h * (-order * np.einsum("rk,rk->r", w, data) + knot_terms.sum(1))
        return g, chol, vel, acc, tau, peak, local, explicit

    def ratio_gradient(
        self, dt: ArrayLike, segment: ArrayLike, joint: ArrayLike, order: ArrayLike,
        tau: ArrayLike, scale: ArrayLike, weights: ArrayLike,
    ) -> tuple[FloatArray, FloatArray]:
        """Ratios rho_i = (peak_i / scale_i)^(1 / order_i) and the gradient of sum w_i rho_i.

        The adjoint form of `jacobian` for one weighted sum (a Lagrangian): one banded
        solve with a right-hand side per joint, ``A mu = sum_i w_i dF_i/dx``, then
        ``d/d dt_k = explicit - mu^T dRes/d dt_k``: exact (no window) and O(m + R). The
        rows are the local maxima near the given tau (refined, as in `row_peaks`).

        Args:
            dt: intervals (m,) [s].
            segment: segment of each row (R,).
            joint: joint of each row (R,).
            order: derivative of each row (R,): 1, 2 or 3.
            tau: where each row's maximum was (R,) [-].
            scale: each row's limit (R,) [rad/s^r].
            weights: w (R,).

        Returns:
            rho (R,) and the gradient (m,) [1/s].
        """
        dt, seg, jnt, order = row_arguments(dt, segment, joint, order)
        m, c, n = self.m, self.c, self.q.shape[1]
        g, chol, vel, acc, _, peak, local, explicit = self._row_terms(
            dt, seg, jnt, order, tau, True)
        rho = (peak / np.asarray(scale, dtype=float)) ** (1.0 / order)
        with np.errstate(divide="ignore", invalid="ignore"):
            wt = np.where(peak > 0, np.asarray(weights, float) * rho / (order * peak), 0.0)
        grad = np.bincount(seg, wt * explicit, minlength=m).astype(float)
        if m == 1:
            return rho, grad
        b = np.zeros((self.n_unknowns, n))
        for side in (0, 1):
            knot = seg + side
            ok = (knot >= 1) & (knot <= m - 1)
            for cu in range(c):
                np.add.at(b, (c * (knot[ok] - 1) + cu, jnt[ok]), wt[ok] * local[ok, side * c + cu])
        mu = scipy.linalg.cho_solve_banded((chol, False), b, check_finite=False)
        mu = mu.reshape(m - 1, c, n)  # row k - 1 holds knot k
        right, left = self._residual_derivatives(g, vel, acc)
        grad[1:] -= np.einsum("kcj,kcj->k", mu, right[1:])
        grad[:-1] -= np.einsum("kcj,kcj->k", mu, left[:-1])
        return rho, grad

    def jacobian(
        self,
        dt: ArrayLike,
        segment: ArrayLike,
        joint: ArrayLike,
        order: ArrayLike,
        *,
        tau: ArrayLike | None = None,
        scale: ArrayLike | None = None,
        rtol: float = 1e-10,
        refine: bool = False,
    ) -> PeakJacobian:
        """Peaks of the rows (segment, joint, order) and their exact derivatives d peak / d dt.

        Args:
            dt: intervals (m,) [s].
            segment: segment of each row (R,).
            joint: joint of each row (R,).
            order: derivative of each row (R,): 1, 2 or 3 (velocity, acceleration, jerk).
            tau: where on each segment (R,) [-] in [0, 1], e.g. from `extrema`; None for the
                maximiser of |q^(r)| on the segment.
            scale: what an error of a row is measured against (R,) [rad/s^r], typically the
                limit of its joint and order; None for the row's own peak.
            rtol: bound on the window-edge entries times their interval, relative to the
                row's scale (the check of the column-group stride): the entries left out
                and the cross-talk of the column groups are at most about that size.
            refine: move each given interior tau to the nearby local maximiser at these
                intervals (Newton on the next derivative), so that the rows are the same
                local maxima at a nearby point (for finite differences of the Jacobian).

        Returns:
            A `PeakJacobian` with peak (R,), tau (R,) and the sparse (R, m) Jacobian.
        """
        dt, seg, jnt, order = row_arguments(dt, segment, joint, order)
        m, p = self.m, self.degree
        g, chol, vel, acc, tau, peak, local, explicit = self._row_terms(
            dt, seg, jnt, order, tau, refine)
        rows = seg.size
        if m == 1:
            jac = scipy.sparse.csr_matrix(explicit[:, None])
            return PeakJacobian(peak, tau, jac, 0, 0.0)
        right, left = self._residual_derivatives(g, vel, acc)
        row_scale = peak if scale is None else np.broadcast_to(np.asarray(scale, float), (rows,))
        row_scale = np.where(row_scale > 0, row_scale, np.finfo(float).tiny)
        stride = _START_STRIDE[p]
        while True:
            exact = stride >= m
            dx = self._knot_sensitivities(chol, right, left, stride)
            entries, cols, valid, width = self._entries(dx, exact, seg, jnt, local)
            entries[:, width] += explicit  # offset 0 is the row's own segment
            # Elasticities |dF/d dt_k| dt_k at the window edges, over the row's scale.
            mag = np.where(valid, np.abs(entries) * dt[cols], 0.0)
            edge_mag = np.maximum(mag[:, 0], mag[:, -1])
            edge = float(np.max(edge_mag / row_scale)) if rows else 0.0
            if exact or edge <= rtol:
                break
            stride *= 2
        jac = scipy.sparse.csr_matrix(
            (entries[valid], (np.nonzero(valid)[0], cols[valid])), shape=(rows, m)
        )
        return PeakJacobian(peak, tau, jac, min(stride, m), 0.0 if exact else edge)

    def _entries(
        self, dx: FloatArray, exact: bool, seg: IntArray, jnt: IntArray, local: FloatArray
    ) -> tuple[FloatArray, IntArray, NDArray[np.bool_], int]:
        """Implicit part of each row's entries, sum_u dF/dx_u dx_u/d dt_k, on its window.

        Returns entries (R, 2W + 1) for segments k = i - W .. i + W, their columns k, a
        validity mask and W.
        """
        m, c = self.m, self.c
        cols = dx.shape[1]
        width = m - 1 if exact else max((cols - 1) // 2, 1)
        offsets = np.arange(-width, width + 1)
        k = seg[:, None] + offsets  # (R, K)
        valid = (k >= 0) & (k < m)
        kc = np.clip(k, 0, m - 1)
        kcol = kc % cols
        out = np.zeros(k.shape)
        for side in (0, 1):
            knot = seg + side
            ok = (knot >= 1) & (knot <= m - 1)
            for cu in range(c):
                phi = np.where(ok, local[:, side * c + cu], 0.0)
                u = np.clip(c * (knot - 1) + cu, 0, max(self.n_unknowns - 1, 0))
                out += phi[:, None] * dx[u[:, None], kcol, jnt[:, None]]
        out[~valid] = 0.0
        return out, kc, valid, width
