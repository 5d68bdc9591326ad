"""The paper's B-spline form: `JointSpline` and `interpolate_bspline` (Eq. 4-10).

The trajectory that hstraj evaluates, verifies and exports is the piecewise-polynomial
(Hermite) form of :mod:`hstraj.spline.piecewise`; its
:meth:`~hstraj.spline.piecewise.PiecewisePolynomial.to_bspline` gives the same spline as a
:class:`JointSpline` (degree, knots, control points) for those who want the paper's form.

:func:`interpolate_bspline` solves for the control points as the paper does: the knots are
the via-point times with the end knots repeated ``p + 1`` times (Eq. 6), the control points
solve the interpolation conditions (Eq. 8) and the boundary conditions (Eq. 9) as one banded
system, and the derivative curves come from the control-point recursion (Eq. 10). It
returns a :class:`JointSpline`. It is kept as an independent route (the tests check the
Hermite form against it); its collocation solve loses digits when neighbouring intervals
are very disparate (1 ms beside 400 s: 2e-7 relative), the Hermite form does not.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import BSpline

from hstraj.errors import SplineError
from hstraj.spline.hermite import (
    _boundary_arrays,
    _check_degree,
    _check_dt,
    _check_q_via,
    _Hermite,
)
from hstraj.spline.kernels import _finite_or_raise, _peaks_from_coefficients
from hstraj.spline.peaks import Peaks
from hstraj.timing.limits import Boundary

FloatArray = NDArray[np.float64]

# Relative residual allowed for the interpolation and boundary conditions of interpolate().
_RESIDUAL_RTOL = 1e-9


def _derivative_curves(
    knots: FloatArray, ctrl: FloatArray, degree: int
) -> list[tuple[FloatArray, FloatArray]]:
    """Knots and control points of the derivative curves of order 0..degree (Eq. 10).

    ``P^(k+1)_i = (p - k) (P^(k)_{i+1} - P^(k)_i) / (u_{i+p+1} - u_{i+k+1})``; the k-th
    derivative curve has degree p - k and knots ``u[k : len(u) - k]``.
    """
    curves = [(knots, ctrl)]
    p = degree
    for k in range(degree):
        prev = curves[-1][1]
        n_ctrl = prev.shape[0]
        i = np.arange(n_ctrl - 1)
        span = knots[i + p + 1] - knots[i + k + 1]
        nxt = (p - k) * (prev[1:] - prev[:-1]) / span[:, None]
        curves.append((knots[k + 1 : len(knots) - k - 1], nxt))
    return curves


def _end_rows(knots: FloatArray, degree: int, order: int) -> tuple[FloatArray, FloatArray]:
    """Coefficients of Q^(order) at the start (on P_0..P_order) and end (on P_{n-order}..P_n)."""
    n_ctrl = len(knots) - degree - 1
    size = order + 1
    eye_start = np.zeros((n_ctrl, size))
    eye_start[:size] = np.eye(size)
    eye_end = np.zeros((n_ctrl, size))
    eye_end[n_ctrl - size :] = np.eye(size)
    start = _derivative_curves(knots, eye_start, degree)[order][1][0]
    end = _derivative_curves(knots, eye_end, degree)[order][1][-1]
    return start, end


class JointSpline:
    """A clamped B-spline joint trajectory (Eq. 4): ``q(t) = sum_i N_{i,p}(t) P_i``.

    Built by :meth:`~hstraj.spline.piecewise.PiecewisePolynomial.to_bspline` or
    :func:`interpolate_bspline`. Calling it evaluates positions or derivatives of every joint.

    Args:
        degree: 3 or 5.
        knots: knot vector (n_ctrl + degree + 1,) [s], clamped (end knots repeated
            degree + 1 times), interior knots strictly increasing, starting at 0.
        control_points: (n_ctrl, n_joints) [rad].
        rest_to_rest: whether the spline starts and ends at rest (used by :func:`time_scale`).

    Attributes:
        degree, knots, control_points, via_times (n_via,) [s], duration [s], rest_to_rest.
    """

    def __init__(
        self,
        degree: int,
        knots: ArrayLike,
        control_points: ArrayLike,
        *,
        rest_to_rest: bool = False,
    ) -> None:
        self.degree = _check_degree(degree)
        p = self.degree
        u = np.array(knots, dtype=float)
        ctrl = np.array(control_points, dtype=float)
        if ctrl.ndim != 2 or u.ndim != 1 or u.shape[0] != ctrl.shape[0] + p + 1:
            raise SplineError(
                f"control_points must be (n_ctrl, n_joints) and knots (n_ctrl + {p + 1},); "
                f"got {ctrl.shape} and {u.shape}"
            )
        if ctrl.shape[0] < p + 1:
            raise SplineError(f"a degree-{p} spline needs at least {p + 1} control points")
        if not (np.all(np.isfinite(u)) and np.all(np.isfinite(ctrl))):
            raise SplineError("knots and control_points must be finite")
        via = u[p : len(u) - p]
        clamped = np.all(u[: p + 1] == u[0]) and np.all(u[len(u) - p - 1 :] == u[-1])
        if not clamped or not np.all(np.diff(via) > 0) or u[0] != 0.0:
            raise SplineError(
                "knots must start at 0, repeat each end knot degree + 1 times and have "
                "strictly increasing interior knots (Eq. 6)"
            )
        u.setflags(write=False)
        ctrl.setflags(write=False)
        via.setflags(write=False)
        self.knots = u
        self.control_points = ctrl
        self.via_times = via
        self.rest_to_rest = bool(rest_to_rest)
        self._curves = [
            BSpline(uk, pk, p - k, extrapolate=True)
            for k, (uk, pk) in enumerate(_derivative_curves(u, ctrl, p))
        ]

    @property
    def duration(self) -> float:
        """Total time T [s]."""
        return float(self.via_times[-1])

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return int(self.control_points.shape[1])

    @property
    def via_points(self) -> FloatArray:
        """Positions at the via times (n_via, n_joints) [rad]."""
        return self(self.via_times)

    def __call__(self, t: ArrayLike, order: int = 0) -> FloatArray:
        """Position (order 0) or derivative of every joint.

        Args:
            t: time(s) in [0, duration] (N,) or scalar [s].
            order: 0 position [rad], 1 velocity [rad/s], 2 acceleration [rad/s^2],
                3 jerk [rad/s^3], up to the degree.

        Returns:
            (N, n_joints) (N = 1 for a scalar t).
        """
        if isinstance(order, bool) or not isinstance(order, int | np.integer):
            raise SplineError(f"order must be an integer 0..{self.degree}, got {order!r}")
        if not 0 <= order <= self.degree:
            raise SplineError(f"order must be in 0..{self.degree} for this spline, got {order}")
        try:
            x = np.atleast_1d(np.asarray(t, dtype=float))
        except (TypeError, ValueError) as exc:
            raise SplineError(f"t must be numeric times [s]: {exc}") from exc
        if x.ndim != 1:
            raise SplineError(f"t must be a scalar or a 1-D array of times, got shape {x.shape}")
        tol = 1e-9 * max(self.duration, 1.0)
        if not np.all((x >= -tol) & (x <= self.duration + tol)):
            raise SplineError(
                f"t must lie in [0, {self.duration:.6g}] s (the trajectory's duration)"
            )
        return self._curves[order](np.clip(x, 0.0, self.duration))

    def _segment_coefficients(self) -> tuple[FloatArray, FloatArray]:
        """Normalized power coefficients (p + 1, n, 1, m) per segment, and dt (1, m) [s].

        ``d_k = q^(k)(t_i) dt_i^k / k!`` from the derivative curves (Eq. 10) at the left knots.
        """
        t = self.via_times
        h = np.diff(t)
        cols = []
        fact = 1.0
        for k in range(self.degree + 1):
            fact *= max(k, 1)
            cols.append(self._curves[k](t[:-1]) * (h[:, None] ** k / fact))  # (m, n)
        cp = np.stack(cols).transpose(0, 2, 1)[:, :, None]  # (p + 1, n, 1, m)
        return np.ascontiguousarray(cp), h[None, :]

    def peaks(self) -> Peaks:
        """Exact extremes over [0, T] of position, |velocity|, |acceleration| and |jerk|."""
        cp, dt = self._segment_coefficients()
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            out = _peaks_from_coefficients(cp, dt)
        _finite_or_raise(out, batched=False)
        return Peaks._trusted(out[:, :, 0], self.rest_to_rest)


def interpolate_bspline(
    q_via: ArrayLike,
    dt: ArrayLike,
    degree: int = 5,
    boundary: Boundary | None = None,
) -> JointSpline:
    """Clamped B-spline of degree 3 or 5 through every via point (Eq. 6-9).

    Args:
        q_via: joint via points (n_via, n_joints) [rad], n_via >= 2.
        dt: interval durations (n_via - 1,) [s], finite and > 0; via point i is reached at
            ``t_i = sum(dt[:i])``.
        degree: 3 (cubic: C2, boundary velocities) or 5 (quintic: C4, boundary velocities and
            accelerations).
        boundary: start/end velocity (and acceleration); None is rest to rest. A cubic uses
            the velocities only.

    Returns:
        :class:`JointSpline` with knots ``[t_0]*(p+1), t_1..t_{m-1}, [t_m]*(p+1)``.

    Raises:
        SplineError: bad shapes or values, or an ill-conditioned system (same criteria as
            :class:`PeakEvaluator`, plus a residual check of the solved conditions).
    """
    p = _check_degree(degree)
    q = _check_q_via(q_via)
    m, n = q.shape[0] - 1, q.shape[1]
    h = _check_dt(dt, m, batched=False)
    v0, v1, a0, a1, rest = _boundary_arrays(boundary, n, p)
    # Same conditioning checks as the fast path, so that whatever the optimizers accept can
    # be built.
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        _Hermite(q, p, v0, v1, a0, a1).coefficients(h, batched=False)
    t = np.concatenate(([0.0], np.cumsum(h[0])))
    knots = np.concatenate((np.full(p, t[0]), t, np.full(p, t[-1])))  # Eq. (6)
    n_ctrl = m + p
    n_bc = (p - 1) // 2  # boundary derivative orders per end: 1 (cubic), 2 (quintic)
    # Rows: Q(t0), Q'(t0)[, Q''(t0)], Q(t1) .. Q(t_{m-1}) (Eq. 8), [Q''(tm),] Q'(tm), Q(tm)
    # (Eq. 9). Banded with kl = ku = n_bc.
    dense_rows = np.zeros((n_ctrl, p + 1))  # row values on columns first_col .. first_col + p
    first_col = np.zeros(n_ctrl, dtype=int)
    rhs = np.zeros((n_ctrl, n))
    dense_rows[0, 0] = 1.0
    rhs[0] = q[0]
    dense_rows[-1, 0] = 1.0
    first_col[-1] = n_ctrl - 1
    rhs[-1] = q[-1]
    starts = (v0, a0)
    ends = (v1, a1)
    for order in range(1, n_bc + 1):
        row_s, row_e = _end_rows(knots, p, order)
        dense_rows[order, : order + 1] = row_s
        rhs[order] = starts[order - 1]
        dense_rows[n_ctrl - 1 - order, : order + 1] = row_e
        first_col[n_ctrl - 1 - order] = n_ctrl - 1 - order
        rhs[n_ctrl - 1 - order] = ends[order - 1]
    if m > 1:
        # Basis values at the interior knots (Eq. 8): each CSR row holds the p + 1 basis
        # functions of the knot's span, N_i .. N_{i+p} (the last one is zero at t_i).
        design = BSpline.design_matrix(t[1:-1], knots, p).tocsr()
        idx = design.indices.reshape(m - 1, p + 1)
        if not np.all(np.diff(idx, axis=1) == 1):
            raise SplineError("internal error: unexpected B-spline design matrix layout")
        for_row = np.arange(1, m) + n_bc
        dense_rows[for_row] = design.data.reshape(m - 1, p + 1)
        first_col[for_row] = idx[:, 0]
        rhs[for_row] = q[1:-1]
    # Row equilibration, then banded LU with partial pivoting.
    scale = 1.0 / np.max(np.abs(dense_rows), axis=1)
    dense_rows *= scale[:, None]
    kl = ku = n_bc
    ab = np.zeros((kl + ku + 1, n_ctrl))
    rr = np.repeat(np.arange(n_ctrl), p + 1)
    cc = (first_col[:, None] + np.arange(p + 1)[None, :]).ravel()
    vv = dense_rows.ravel()
    keep = (cc < n_ctrl) & (vv != 0.0)
    rr, cc, vv = rr[keep], cc[keep], vv[keep]
    if np.any(np.abs(rr - cc) > kl):
        raise SplineError("internal error: collocation matrix is not banded as expected")
    ab[ku + rr - cc, cc] = vv
    try:
        ctrl = scipy.linalg.solve_banded((kl, ku), ab, rhs * scale[:, None], check_finite=False)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise SplineError(f"B-spline collocation system is singular: {exc}") from exc
    spline = JointSpline(p, knots, ctrl, rest_to_rest=rest)
    # Residual of the interpolation (Eq. 8) and boundary (Eq. 9) conditions.
    err = np.abs(spline(t) - q).max()
    size = np.abs(q).max() + np.abs(np.diff(q, axis=0)).max()
    bad = not err <= _RESIDUAL_RTOL * max(size, 1e-300)
    for order in range(1, n_bc + 1):
        got = spline(np.array([0.0, t[-1]]), order)
        want = np.stack((starts[order - 1], ends[order - 1]))
        ref = np.abs(spline.control_points).max() * float(np.max(1.0 / h)) ** order
        bad |= not np.abs(got - want).max() <= _RESIDUAL_RTOL * max(ref, 1e-300)
    if bad:
        raise SplineError(
            "ill-conditioned intervals: the B-spline does not meet its interpolation and "
            "boundary conditions to working accuracy; make the intervals less disparate"
        )
    return spline



__all__ = ["JointSpline", "interpolate_bspline"]
