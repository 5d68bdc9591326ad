"""The joint trajectory as one polynomial per segment, the form that everything evaluates.

The optimizers, the feasibility verdict, :class:`~hstraj.trajectory.Trajectory` and every
export read this one form. :class:`PiecewisePolynomial` holds, for each segment of length
``h_i`` starting at the breakpoint ``x_i``, the coefficients of
``q(x_i + tau h_i) = sum_k c[k, i] tau^k`` in the normalised time ``tau in [0, 1]``. The
Hermite solve (:func:`interpolate`) gives them directly, and the peak kernels read the same
numbers, so the trajectory that is sampled and exported is, bit for bit, the one whose
peaks the feasibility verdict checked.
Evaluating the pieces keeps full relative precision whatever the spread of the intervals
(the B-spline collocation form lost 2e-7 relative to differences of nearly equal control
points for 1 ms beside 400 s); scipy's compiled ``PPoly`` does it.

The paper's form, a clamped B-spline (Eq. 4-6), is one method away: :meth:`to_bspline`
gives its degree, knots and control points, exactly (by blossoming each control point from
a polynomial piece, no linear solve), for anyone who wants to rebuild the trajectory with
``scipy.interpolate.BSpline``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import PPoly

from hstraj.errors import SplineError
from hstraj.spline.bspline import JointSpline
from hstraj.spline.endknots import EndKnotCubic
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

__all__ = ["PiecewisePolynomial", "interpolate"]

# Relative jump allowed in derivatives 0..p-1 at an interior breakpoint for the form to be
# C^(p-1), i.e. a B-spline with simple knots (solver rounding is ~1e-13).
_SMOOTH_RTOL = 1e-8
# Times within this fraction of T (or of 1 s) outside [0, T] are rounding of the caller's
# arithmetic (a sum of intervals in another order) and are taken as the end itself.
_END_RTOL = 1e-9


def _frozen(array: ArrayLike) -> FloatArray:
    out = np.array(array, dtype=float)
    out.setflags(write=False)
    return out


def _derivative_table(p: int, order: int) -> FloatArray:
    """Factors k! / (k - order)! of d^order/dtau^order tau^k, for k = order..p."""
    return np.array(
        [math.factorial(k) / math.factorial(k - order) for k in range(order, p + 1)]
    )


class PiecewisePolynomial:
    """A joint trajectory as polynomial segments in normalised time.

    Segment ``i`` lasts ``h_i = intervals[i]`` and starts at ``x_i = sum(h[:i])`` (the
    breakpoints are ``numpy.cumsum`` of the intervals, as everywhere in hstraj); on it
    ``q(x_i + tau h_i) = sum_k coefficients[k, i] tau^k``, ``tau in [0, 1]``.

    Args:
        intervals: segment durations (K,) [s], finite and > 0.
        coefficients: (p + 1, K, n_joints) [rad].
        via_index: which breakpoints are via points (n_via,), increasing, from 0 to K;
            None: every breakpoint (one segment per interval between via points).
        via_points: the positions at the via times (n_via, n_joints) [rad], exactly as
            given to the solve; None: evaluated.
        rest_to_rest: zero velocity (and acceleration for degree >= 5) at both ends, the
            condition under which stretching the intervals scales the derivatives.
        ends_at_rest: the same at the end alone: after T the trajectory rests at q(T).

    Attributes:
        degree, intervals (K,), breakpoints (K + 1,) [s], coefficients (p + 1, K, n),
        via_times (n_via,) [s], rest_to_rest, ends_at_rest.

    Raises:
        SplineError: shapes or values that do not make a trajectory.
    """

    def __init__(
        self,
        intervals: ArrayLike,
        coefficients: ArrayLike,
        *,
        via_index: ArrayLike | None = None,
        via_points: ArrayLike | None = None,
        rest_to_rest: bool = False,
        ends_at_rest: bool = False,
    ) -> None:
        h = _frozen(intervals)
        c = _frozen(coefficients)
        if h.ndim != 1 or h.size < 1 or c.ndim != 3 or c.shape[1] != h.size:
            raise SplineError(
                "intervals must be (K,) with K >= 1 and coefficients (p + 1, K, n_joints); "
                f"got {h.shape} and {c.shape}"
            )
        if c.shape[0] < 2 or c.shape[2] < 1:
            raise SplineError(f"coefficients must be (p + 1, K, n_joints), p >= 1; got {c.shape}")
        if not (np.all(np.isfinite(c)) and np.all(h > 0.0) and np.all(np.isfinite(h))):
            raise SplineError("intervals must be finite and > 0 [s], coefficients finite")
        x = _frozen(np.concatenate(([0.0], np.cumsum(h))))
        if not np.all(np.diff(x) > 0.0):
            raise SplineError("intervals too disparate: a breakpoint does not advance in time")
        self.intervals = h
        self.breakpoints = x
        self.coefficients = c
        self.degree = int(c.shape[0] - 1)
        idx = np.arange(h.size + 1) if via_index is None else np.asarray(via_index)
        if not (
            idx.ndim == 1 and idx.size >= 2 and np.issubdtype(idx.dtype, np.integer)
            and idx[0] == 0 and idx[-1] == h.size and np.all(np.diff(idx) > 0)
        ):
            raise SplineError(
                f"via_index must be increasing breakpoint indices from 0 to {h.size}"
            )
        self.via_times = _frozen(x[idx])
        self._via_points = None if via_points is None else _frozen(via_points)
        if self._via_points is not None and self._via_points.shape != (idx.size, c.shape[2]):
            raise SplineError(
                f"via_points must be (n_via, n_joints) = {(idx.size, c.shape[2])}, "
                f"got {self._via_points.shape}"
            )
        self.rest_to_rest = bool(rest_to_rest)
        self.ends_at_rest = bool(ends_at_rest or rest_to_rest)
        self._tables: dict[int, FloatArray] = {}
        self._ppolys: dict[int, PPoly] = {}

    def __repr__(self) -> str:
        return (
            f"PiecewisePolynomial(degree={self.degree}, segments={self.n_segments}, "
            f"duration={self.duration:.6g} s, joints={self.n_joints})"
        )

    @property
    def duration(self) -> float:
        """Total time T [s] (the last breakpoint)."""
        return float(self.breakpoints[-1])

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return int(self.coefficients.shape[2])

    @property
    def n_segments(self) -> int:
        """Number of polynomial segments K."""
        return int(self.intervals.size)

    @property
    def via_points(self) -> FloatArray:
        """Positions at the via times (n_via, n_joints) [rad]."""
        if self._via_points is None:
            self._via_points = _frozen(self(self.via_times))
        return self._via_points

    def _derivative_coefficients(self, order: int) -> FloatArray:
        """Coefficients of d^order q / dtau^order, (p + 1 - order, K, n) (cached)."""
        table = self._tables.get(order)
        if table is None:
            factors = _derivative_table(self.degree, order)
            table = self.coefficients[order:] * factors[:, None, None]
            table.setflags(write=False)
            self._tables[order] = table
        return table

    def __call__(self, t: ArrayLike, order: int = 0) -> FloatArray:
        """Position (order 0) or a derivative of every joint.

        Args:
            t: times (N,) in [0, T] [s] (times within 1e-9 T of the ends are taken as the
                ends).
            order: derivative order >= 0 (0 position [rad], 1 velocity [rad/s], ...).

        Returns:
            (N, n_joints) [rad/s^order].

        Raises:
            SplineError: bad ``order``, or ``t`` not a 1-D array of times in [0, T].
        """
        if isinstance(order, bool) or not isinstance(order, int | np.integer) or order < 0:
            raise SplineError(f"order must be a non-negative integer, got {order!r}")
        try:
            x = np.asarray(t, dtype=float)
        except (TypeError, ValueError) as exc:
            raise SplineError(f"t must be numeric times [s]: {exc}") from None
        if x.ndim != 1:
            raise SplineError(f"t must be a 1-D array of times, got shape {x.shape}")
        T = self.duration
        tol = _END_RTOL * max(T, 1.0)
        if not np.all((x >= -tol) & (x <= T + tol)):  # False for NaN
            raise SplineError(f"t must lie in [0, {T:.9g}] s (the trajectory's duration)")
        order = int(order)
        if order > self.degree:
            return np.zeros((x.size, self.n_joints))
        return np.asarray(self._ppoly(order)(np.clip(x, 0.0, T)), dtype=float)

    def _ppoly(self, order: int) -> PPoly:
        """The compiled evaluator (scipy's PPoly) of derivative ``order``, cached.

        The same polynomials in the local variable ``t - x_i``: coefficient ``k`` is
        ``c[k] / h^k``, which rounds like the normalised form (a product, no cancellation);
        evaluation agrees with Horner in ``tau`` to ~1e-15 relative and runs ~7 times faster
        than a numpy gather of the coefficients.
        """
        pp = self._ppolys.get(order)
        if pp is None:
            table = self._derivative_coefficients(order)  # (p + 1 - order, K, n) in tau
            powers = np.arange(table.shape[0])[:, None, None]
            local = table / self.intervals[None, :, None] ** (powers + order)
            pp = PPoly(local[::-1].copy(), self.breakpoints, extrapolate=False)
            self._ppolys[order] = pp
        return pp

    def peaks(self) -> Peaks:
        """Exact extremes over [0, T] of position, |velocity|, |acceleration| and |jerk|.

        The same kernels, on the same coefficients and intervals, as
        :meth:`hstraj.spline.evaluator.PeakEvaluator.peaks`: for a trajectory built by
        :func:`interpolate` the two agree bit for bit.
        """
        if self.degree not in (3, 5):
            raise SplineError(f"exact peaks are implemented for degree 3 and 5, not {self.degree}")
        cp = self.coefficients.transpose(0, 2, 1)[:, :, None, :]  # (p + 1, n, 1, K)
        ends = None
        if self._via_points is not None and self.via_times.size == self.breakpoints.size:
            ends = (self._via_points.min(axis=0), self._via_points.max(axis=0))
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            out = _peaks_from_coefficients(cp, self.intervals[None, :], False, ends)
        _finite_or_raise(out, batched=False)
        return Peaks._trusted(out[:, :, 0], self.rest_to_rest)

    def _check_smooth(self) -> None:
        """Raise unless derivatives 0..p-1 are continuous at every interior breakpoint."""
        p, h = self.degree, self.intervals
        for order in range(p):
            table = self._derivative_coefficients(order)  # (p + 1 - order, K, n)
            scale = h[:, None] ** -order
            left = table.sum(axis=0) * scale  # at tau = 1
            right = table[0] * scale  # at tau = 0
            size = np.abs(table).sum(axis=0).max(axis=0) * float(np.max(scale))  # (n,)
            jump = np.abs(left[:-1] - right[1:])  # (K - 1, n)
            bad = np.argwhere(~(jump <= _SMOOTH_RTOL * np.maximum(size, 1e-300)))
            if bad.size:
                where = float(self.breakpoints[bad[0, 0] + 1])
                raise SplineError(
                    f"derivative {order} is not continuous at t = {where:.9g} s: a clamped "
                    f"B-spline with simple knots needs a C^{p - 1} piecewise polynomial"
                )

    def to_bspline(self) -> JointSpline:
        """The same trajectory as the paper's clamped B-spline (Eq. 4-6).

        Knots: the breakpoints, the end knots repeated ``p + 1`` times; control point ``i``
        is the blossom of a polynomial piece at the knots ``u_(i+1) .. u_(i+p)``, taken on
        the piece that holds their mean (the Greville abscissa). Exact up to rounding, no
        linear solve.

        Returns:
            :class:`~hstraj.spline.bspline.JointSpline` with ``degree``, ``knots``
            (K + 2p + 1,) [s] and ``control_points`` (K + p, n_joints) [rad]; scipy's
            ``BSpline(knots, control_points, degree)`` evaluates it.

        Raises:
            SplineError: the form is not ``C^(p-1)`` at its breakpoints (then it is no
                B-spline with simple knots), or its degree is not 3 or 5.
        """
        p, K = self.degree, self.n_segments
        self._check_smooth()
        x, h = self.breakpoints, self.intervals
        knots = np.concatenate((np.zeros(p), x, np.full(p, x[-1])))
        rows = np.arange(K + p)
        args = knots[rows[:, None] + np.arange(1, p + 1)[None, :]]  # (n_ctrl, p)
        # Any piece of the support gives the same blossom in exact arithmetic; in floating
        # point the Hermite pieces are C^(p-1) only to the solve's rounding, and a piece's
        # polynomial carried across a much shorter neighbour picks up that neighbour's
        # error scale. The piece holding the Greville abscissa (the mean of the arguments,
        # where the basis function peaks) keeps the rebuilt B-spline as close to the form as
        # the form is to the exact spline (1e-9 relative for 0.1 ms beside 6 s, where the
        # longest piece of the support gave 2e-5 on the jerk).
        seg = np.searchsorted(x, args.mean(axis=1), side="right") - 1
        np.clip(seg, 0, K - 1, out=seg)
        s = (args - x[seg][:, None]) / h[seg][:, None]
        # The blossom of tau^k is e_k(s_1..s_p) / C(p, k) (elementary symmetric polynomials).
        e = np.zeros((rows.size, p + 1))
        e[:, 0] = 1.0
        for col in range(p):
            e[:, 1:] = e[:, 1:] + s[:, col : col + 1] * e[:, :-1]
        e /= np.array([math.comb(p, k) for k in range(p + 1)])
        ctrl = np.einsum("ik,kij->ij", e, self.coefficients[:, seg, :])
        return JointSpline(p, knots, ctrl, rest_to_rest=self.rest_to_rest)


def interpolate(
    q_via: ArrayLike,
    dt: ArrayLike,
    degree: int = 5,
    boundary: Boundary | None = None,
    *,
    extra_knots: bool = False,
) -> PiecewisePolynomial:
    """The spline of degree 3 or 5 through every via point, in Hermite form (Eq. 6-9).

    The same solve as the optimizers' :class:`~hstraj.spline.evaluator.PeakEvaluator`:
    the clamped B-spline with simple interior knots at the via times, as one polynomial per
    interval. :meth:`PiecewisePolynomial.to_bspline` gives its B-spline control points;
    :func:`hstraj.spline.bspline.interpolate_bspline` solves for them the paper's way.

    Args:
        q_via: joint via points (n_via, n_joints) [rad], n_via >= 2.
        dt: interval durations (n_via - 1,) [s], finite and > 0; via point i is reached at
            ``t_i = sum(dt[:i])`` (``numpy.cumsum``).
        degree: 3 (cubic: C2, boundary velocities) or 5 (quintic: C4, boundary velocities and
            accelerations).
        boundary: start/end velocity and acceleration; None is rest to rest. The paper's
            cubic meets the velocities only (non-zero accelerations are refused).
        extra_knots: for a cubic, one extra knot at the middle of the first and of the last
            interval (thirds for a single interval), so that it meets the end accelerations
            too (:mod:`hstraj.spline.endknots`).

    Returns:
        :class:`PiecewisePolynomial` with one segment per interval (``n_via + 1`` segments,
        ``via_index`` skipping the extra knots, with ``extra_knots``).

    Raises:
        SplineError: bad shapes or values, or intervals so disparate that the quintic system
            is ill-conditioned (the evaluator's criteria).
    """
    p = _check_degree(degree)
    q = _check_q_via(q_via)
    h = _check_dt(dt, q.shape[0] - 1, batched=False)
    extra = bool(extra_knots) and p == 3
    v0, v1, a0, a1, rest = _boundary_arrays(boundary, q.shape[1], p, extra)
    via_index = None
    pieces = h[0]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if extra:
            solver = EndKnotCubic(q, v0, v1, a0, a1)
            cp = solver.coefficients(h, batched=False)  # (4, n, 1, m + 2)
            pieces, via_index = solver.pieces(h)[0], solver.via_index
        else:
            cp = _Hermite(q, p, v0, v1, a0, a1).coefficients(h, batched=False)  # (p+1, n, 1, m)
    ends_at_rest = not np.any(v1) and ((p == 3 and not extra) or not np.any(a1))
    return PiecewisePolynomial(
        pieces,
        cp[:, :, 0, :].transpose(0, 2, 1),
        via_index=via_index,
        via_points=q,
        rest_to_rest=rest,
        ends_at_rest=ends_at_rest,
    )
