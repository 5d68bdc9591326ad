"""Clamped B-spline joint trajectories through via points, and their exact peaks (Eq. 4-10).

Two routes build the same spline:

- :func:`interpolate` follows the paper: the knots are the via-point times with the end knots
  repeated ``p + 1`` times (Eq. 6), the control points solve the interpolation conditions
  (Eq. 8) and the boundary conditions (Eq. 9) as one banded system, and the derivative curves
  come from the control-point recursion (Eq. 10). It returns a :class:`JointSpline`.
- :class:`PeakEvaluator` is the optimizers' inner loop. It solves for the unknown velocities
  (cubic) or velocities and accelerations (quintic) at the interior knots instead: the
  clamped spline of degree ``p`` with simple interior knots is the unique piecewise polynomial
  that is ``C^(p-1)``, passes through the via points and meets the boundary conditions, and in
  Hermite form the remaining conditions are ``C^2`` (cubic) or ``C^3, C^4`` (quintic)
  continuity at the interior knots. That system is symmetric positive definite (it is the
  stationarity condition of ``integral (q^((p+1)/2))^2 dt``), tridiagonal or of bandwidth 3,
  and the same for every joint, so one LAPACK call (``dptsv`` / ``dpbsv``) solves every
  joint of every candidate of a batch at once (the batch is stacked block-diagonally into
  one banded system). The segment polynomials then follow in closed form.

Peaks are exact, not sampled: on each segment the derivative of interest is a polynomial, so
its extremes lie at the segment ends or at real roots of the next derivative. Roots of
polynomials of degree <= 2 are closed form; roots of the cubic acceleration and quartic
velocity of a quintic are found by Newton's method on sub-intervals where the function is
monotone and of one convexity (split at the roots of its first and second derivative, which
are known from the step before), so that the iterates stay in their bracket and converge
monotonically (see ``_newton``). Everything is vectorised over candidates, segments and
joints; the only Python loops run over Newton iterations and polynomial degrees (and, in
``interpolate``, over the one or two boundary derivative orders).

The optimizers often evaluate one candidate at a time, whose arrays hold a few dozen values:
there numpy's fixed cost per call, not arithmetic, sets the time. So the kernels keep the
number of numpy calls low: a polynomial and its derivative are evaluated together (stacked
Horner), coefficients are tiled to the shape of the points rather than broadcast (numpy's
broadcasting machinery costs more than the arithmetic on short arrays), short Newton
problems iterate on every bracket under a mask instead of gathering the ones with a root,
and Newton starts from a quadratic model that usually needs three evaluations.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal, overload

import numpy as np
import scipy.linalg
import scipy.linalg.lapack as lapack
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import BSpline

from hstraj.errors import SplineError
from hstraj.limits import Boundary, Limits

FloatArray = NDArray[np.float64]

DEGREES = (3, 5)
PEAK_KEYS = ("position_min", "position_max", "velocity", "acceleration", "jerk")

# Estimated condition number of the Jacobi-scaled quintic system: the reciprocal of its
# smallest Cholesky pivot, a lower bound that tracked the true 2-norm condition number
# within a factor ~1e2 on thousands of random and adversarial interval sequences. Against
# exact rational arithmetic the relative error of the peaks grew like ~1.5e-15 * estimate^2
# (neighbouring intervals 1e3 apart give ~5e2); above this limit they could be off by more
# than ~1e-8, so the evaluator refuses rather than return them.
_PIVOT_LIMIT = 2.5e3
# Relative error allowed between an interval and its representation as a knot difference.
_KNOT_RTOL = 1e-9
# Relative residual allowed for the interpolation and boundary conditions of interpolate().
_RESIDUAL_RTOL = 1e-9
# Rounding of a Horner evaluation on [0, 1], relative to the sum of |coefficients|.
_EVAL_NOISE = 16.0 * np.finfo(float).eps
# Segments (joints x intervals x candidates) per chunk of a batch: keeps temporaries small.
_CHUNK_SEGMENTS = 4096
_NEWTON_MAX_ITER = 80
# Newton stops once its estimate of the remaining change of the peak value, before the last
# step, is below this fraction of the value's variation over the bracket (after the step the
# error is about the square of that for simple roots).
_NEWTON_RTOL = 1e-10
# Newton iterations before the first convergence test (the step from the starting point,
# then at least one monotone step).
_NEWTON_FORCED = 2
# Problems with more brackets than this go on with the unfinished entries alone once they
# are at most half; smaller ones iterate on all (fewer numpy calls than gathering).
_NEWTON_SHRINK = 256


# --------------------------------------------------------------------------------------------
# Peaks, ratios and time scaling
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Peaks:
    """Exact extremes of one joint trajectory over ``[0, T]``.

    Attributes:
        position_min: minimum position of every joint (n_joints,) [rad].
        position_max: maximum position of every joint (n_joints,) [rad].
        velocity: maximum |velocity| (n_joints,) [rad/s].
        acceleration: maximum |acceleration| (n_joints,) [rad/s^2].
        jerk: maximum |jerk| (n_joints,) [rad/s^3].
        rest_to_rest: True when the spline starts and ends at rest (zero boundary velocity,
            and acceleration for quintic), the condition under which :func:`time_scale`
            is exact.
    """

    position_min: FloatArray
    position_max: FloatArray
    velocity: FloatArray
    acceleration: FloatArray
    jerk: FloatArray
    rest_to_rest: bool = True

    def __post_init__(self) -> None:
        shape = np.shape(self.velocity)
        for name in PEAK_KEYS:
            arr = np.array(getattr(self, name), dtype=float)
            if arr.ndim != 1 or arr.shape != shape:
                raise SplineError(
                    f"Peaks.{name} must have shape (n_joints,) like velocity {shape}, "
                    f"got {arr.shape}"
                )
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @classmethod
    def _trusted(cls, stacked: FloatArray, rest_to_rest: bool) -> Peaks:
        """Build from freshly computed peaks (5, n_joints), rows in ``PEAK_KEYS`` order.

        Skips the checks; the rows become the (read-only) attributes.
        """
        stacked.setflags(write=False)
        obj = object.__new__(cls)
        fields = obj.__dict__  # frozen: fill the instance dict directly, as __init__ would
        fields.update(zip(PEAK_KEYS, stacked, strict=True))
        fields["rest_to_rest"] = rest_to_rest
        return obj

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return int(self.velocity.shape[0])

    def ratios(self, limits: Limits) -> dict[str, FloatArray]:
        """Peak over limit for velocity, acceleration and jerk, each (n_joints,) [-]."""
        return peak_ratios(self, limits)

    def max_ratio(self, limits: Limits) -> float:
        """Largest peak-over-limit ratio over joints and derivatives [-]; <= 1 is feasible."""
        return float(max(np.max(r) for r in self.ratios(limits).values()))

    def position_excess(self, limits: Limits) -> FloatArray:
        """How far the position range leaves the joint range, >= 0 (n_joints,) [rad]."""
        return position_excess(self, limits)


class PeakBatch(dict[str, FloatArray]):
    """Peaks of a batch of candidates: a dict of (B, n_joints) arrays keyed like :class:`Peaks`.

    A plain dict with one extra attribute, ``rest_to_rest``, so that :func:`time_scale` can
    refuse peaks of splines whose boundary conditions do not scale.
    """

    def __init__(self, arrays: Mapping[str, FloatArray], *, rest_to_rest: bool) -> None:
        super().__init__(arrays)
        self.rest_to_rest = bool(rest_to_rest)


PeaksLike = Peaks | Mapping[str, ArrayLike]


def _peak_array(peaks: PeaksLike, key: str) -> FloatArray:
    try:
        value = getattr(peaks, key) if isinstance(peaks, Peaks) else peaks[key]
    except (KeyError, TypeError) as exc:
        raise SplineError(
            f"peaks must be a Peaks or a mapping with keys {PEAK_KEYS}; '{key}' is missing"
        ) from exc
    return np.asarray(value, dtype=float)


def _limit_check(arr: FloatArray, limits: Limits, key: str) -> None:
    if arr.ndim not in (1, 2) or arr.shape[-1] != limits.n_joints:
        raise SplineError(
            f"peaks '{key}' has shape {arr.shape}; the limits are for {limits.n_joints} joints, "
            "so it must be (n_joints,) or (B, n_joints)"
        )


def peak_ratios(peaks: PeaksLike, limits: Limits) -> dict[str, FloatArray]:
    """Peak over limit, per joint, for velocity, acceleration and jerk.

    Args:
        peaks: a :class:`Peaks` ((n_joints,) arrays) or a batch dict ((B, n_joints) arrays).
        limits: the joint limits.

    Returns:
        dict with keys ``velocity``, ``acceleration``, ``jerk``, each shaped like the peaks [-].
    """
    out = {}
    for key in ("velocity", "acceleration", "jerk"):
        arr = _peak_array(peaks, key)
        _limit_check(arr, limits, key)
        out[key] = arr / getattr(limits, key)
    return out


def position_excess(peaks: PeaksLike, limits: Limits) -> FloatArray:
    """How far the exact position range leaves the joint range [rad].

    ``max(lower - position_min, position_max - upper, 0)`` per joint; zero where the range
    fits or the limit is None. Time scaling does not change it (the path is the same).

    Args:
        peaks: a :class:`Peaks` or a batch dict.
        limits: the joint limits (``position_lower`` / ``position_upper`` may be None).

    Returns:
        (n_joints,) or (B, n_joints) [rad], >= 0.
    """
    pmin = _peak_array(peaks, "position_min")
    pmax = _peak_array(peaks, "position_max")
    _limit_check(pmin, limits, "position_min")
    excess = np.zeros(np.broadcast_shapes(pmin.shape, pmax.shape))
    if limits.position_lower is not None:
        excess = np.maximum(excess, limits.position_lower - pmin)
    if limits.position_upper is not None:
        excess = np.maximum(excess, pmax - limits.position_upper)
    return excess


def time_scale(
    peaks: PeaksLike, limits: Limits, *, rest_to_rest: bool | None = None
) -> float | FloatArray:
    """Factor ``s*`` that makes a rest-to-rest trajectory exactly feasible, limits touching.

    Stretching every interval by ``s`` turns ``q(t)`` into ``q(t / s)`` when the boundary
    velocities and accelerations are zero, so velocity divides by ``s``, acceleration by
    ``s^2`` and jerk by ``s^3``; hence
    ``s* = max(max_j v_j/V_j, sqrt(max_j a_j/A_j), cbrt(max_j j_j/J_j))``, and the spline
    through the same via points with intervals ``s* dt`` has a largest ratio of exactly 1.
    ``s* < 1`` means the candidate can be made faster. Position limits do not scale; check
    them with :func:`position_excess`. A motionless trajectory gives 0.

    Args:
        peaks: a :class:`Peaks` (gives a float) or a batch dict of (B, n_joints) arrays
            (gives (B,)). A :class:`PeakBatch` or :class:`Peaks` carries ``rest_to_rest``;
            a plain dict needs the ``rest_to_rest`` argument.
        limits: the joint limits.
        rest_to_rest: overrides or supplies whether the peaks come from a rest-to-rest spline.

    Returns:
        ``s*`` [-], a float or a (B,) array.

    Raises:
        SplineError: the boundary conditions are not rest to rest (the scaling law does not
            hold: use the plain ratio check instead), or rest-to-rest is unknown.
    """
    known = getattr(peaks, "rest_to_rest", None)
    rest = known if rest_to_rest is None else (rest_to_rest and known is not False)
    if rest is None:
        raise SplineError(
            "time_scale cannot tell whether these peaks come from a rest-to-rest spline; "
            "pass the PeakBatch / Peaks returned by hstraj, or rest_to_rest=True"
        )
    if not rest:
        raise SplineError(
            "time_scale needs zero boundary velocity and acceleration: with other boundary "
            "conditions stretching the intervals does not scale the derivatives; check the "
            "peak ratios directly instead"
        )
    ratios = peak_ratios(peaks, limits)
    s = np.max(ratios["velocity"], axis=-1)
    s = np.maximum(s, np.sqrt(np.max(ratios["acceleration"], axis=-1)))
    s = np.maximum(s, np.cbrt(np.max(ratios["jerk"], axis=-1)))
    return float(s) if np.ndim(s) == 0 else s


# --------------------------------------------------------------------------------------------
# Input checks
# --------------------------------------------------------------------------------------------


def _check_degree(degree: int) -> int:
    integral = isinstance(degree, int | np.integer) and not isinstance(degree, bool)
    if not integral or degree not in DEGREES:
        raise SplineError(f"degree must be 3 (cubic) or 5 (quintic), got {degree!r}")
    return int(degree)


def _check_q_via(q_via: ArrayLike) -> FloatArray:
    try:
        q = np.array(q_via, dtype=float)
    except (TypeError, ValueError) as exc:
        raise SplineError(f"q_via must be a numeric array (n_via, n_joints): {exc}") from exc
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
    try:
        arr = np.asarray(dt, dtype=float)
    except (TypeError, ValueError) as exc:
        raise SplineError(f"dt must be a numeric array of interval durations: {exc}") from exc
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


def _boundary_arrays(
    boundary: Boundary | None, n_joints: int, degree: int
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, bool]:
    if boundary is None:
        boundary = Boundary.rest(n_joints)
    if not isinstance(boundary, Boundary):
        raise SplineError(f"boundary must be a hstraj.Boundary or None, got {type(boundary)}")
    if boundary.n_joints != n_joints:
        raise SplineError(
            f"boundary is for {boundary.n_joints} joints but q_via has {n_joints} joints"
        )
    v0, v1 = boundary.start_velocity, boundary.end_velocity
    if degree == 5:
        a0, a1 = boundary.start_acceleration, boundary.end_acceleration
        rest = boundary.is_rest
    else:  # Eq. (9): the cubic uses the boundary velocities only
        a0 = a1 = np.zeros(n_joints)
        rest = not (np.any(v0) or np.any(v1))
    return v0, v1, a0, a1, rest


# --------------------------------------------------------------------------------------------
# Hermite-form solve (fast path), batched over candidates and joints
# --------------------------------------------------------------------------------------------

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
# Derivative coefficients of a quintic d_0..d_5 by power, laid out for stacked evaluations
# of a polynomial and its derivative: rows (acceleration_k, jerk_k), k = 0..3, then
# (velocity_k, acceleration_k), k = 0..4, with zeros for the missing top coefficients; then
# -j_1 / 2.
_QUINTIC_DERIVATIVES = np.zeros((19, 6))
_QUINTIC_DERIVATIVES[18, 4] = -12.0  # and -j_1 / 2, for the jerk roots
for _k in range(5):
    _QUINTIC_DERIVATIVES[8 + 2 * _k, _k + 1] = _k + 1  # velocity
    if _k < 4:  # acceleration
        _QUINTIC_DERIVATIVES[2 * _k, _k + 2] = (_k + 1) * (_k + 2)
        _QUINTIC_DERIVATIVES[9 + 2 * _k, _k + 2] = (_k + 1) * (_k + 2)
    if _k < 3:  # jerk
        _QUINTIC_DERIVATIVES[2 * _k + 1, _k + 3] = (_k + 1) * (_k + 2) * (_k + 3)
del _k
# Rounding bounds of the acceleration and velocity of a quintic evaluated on [0, 1], from the
# absolute values of its coefficients d_0..d_5: _EVAL_NOISE times the sum of the absolute
# values of the derivative's coefficients. The tiled version repeats them for the 5
# breakpoints (acceleration) and the 9 merged breakpoints (velocity) of _quintic_peaks.
_QUINTIC_NOISE = _EVAL_NOISE * np.abs(np.stack(
    (_QUINTIC_DERIVATIVES[0:8:2].sum(axis=0), _QUINTIC_DERIVATIVES[8:18:2].sum(axis=0))
))
_QUINTIC_NOISE_TILED = np.repeat(_QUINTIC_NOISE, [5, 9], axis=0)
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


# --------------------------------------------------------------------------------------------
# Exact peaks of piecewise polynomials
# --------------------------------------------------------------------------------------------


def _clip01(x: FloatArray) -> FloatArray:
    """Clip to [0, 1]; NaN goes to 1 and -inf to 0 (roots that do not exist)."""
    return np.fmax(np.fmin(x, 1.0), 0.0)


def _horner(
    c: FloatArray | Sequence[FloatArray], x: FloatArray, out: FloatArray | None = None
) -> FloatArray:
    """Polynomial values ``sum_k c[k] x^k``; coefficients c[0..d] broadcast with x."""
    deg = len(c) - 1
    acc = c[deg] * x
    for k in range(deg - 1, 0, -1):
        acc += c[k]
        acc *= x
    if out is None:
        acc += c[0]
        return acc
    return np.add(acc, c[0], out=out)


# The arrays of one candidate are short, and numpy's broadcasting then costs more than the
# arithmetic: operands with fewer values than this are tiled to a common shape instead.
_TILE_BELOW = 2048


def _tiled(c2: FloatArray, points: int) -> FloatArray:
    """Coefficients (d + 1, 2, R) repeated for ``points`` evaluation points per segment.

    Returns (d + 1, 2, points, R): a copy for short arrays, a broadcasting view otherwise.
    """
    if points * c2.shape[-1] >= _TILE_BELOW:
        return c2[:, :, None, :]
    return c2[:, :, None, :].repeat(points, axis=2)


def _paired(x: FloatArray) -> FloatArray:
    """Two copies of x (2, ...), for a stacked evaluation of f and f'; x itself if long."""
    if x.size >= _TILE_BELOW:
        return x
    return np.array((x, x))


def _newton(
    c2: FloatArray | Sequence[FloatArray],
    e: FloatArray,
    o: FloatArray,
    fe: FloatArray,
    fo: FloatArray,
    de: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    solve: NDArray[np.bool_] | None = None,
) -> FloatArray:
    """The root of f in each bracket with ends e, o where fe * fo < 0.

    Args:
        c2: coefficients (d + 1, 2, E) of f and of f' (f' padded with a zero top row), or
            the sequence of its d + 1 rows.
        e: the flat end of each bracket (E,): the end with the smaller |f'| where the
            caller knows it (a jerk or acceleration root), else either end.
        o: the other end (E,).
        fe: f at e (E,).
        fo: f at o (E,).
        de: f' at e (E,).
        lo: the lower end of each bracket, ``min(e, o)`` (E,).
        hi: the upper end, ``max(e, o)`` (E,).
        solve: boolean mask (E,) of the brackets to solve (all when None); the others get
            some point of their bracket and cost no iterations.

    Returns:
        The roots (E,), each in its bracket.

    On each bracket f is monotone and of one convexity. The first iterate is the root of
    the quadratic that matches f at both ends and f' at the flat end (where Newton from afar
    would only halve its distance to a root nearby each step). Its Newton step lands on the
    Fourier side of the root (where f f'' > 0), or beyond the bracket and is clipped to the
    bracket end on that side, because the tangent of a convex function lies below it; from
    there Newton's iterates stay on that side and converge monotonically. The result is
    clipped to the bracket against rounding.

    The root is wanted for the value of the antiderivative F there (a peak of F), so an entry
    stops once the Newton estimate of the remaining change of F, ``|f * step|``, is below
    ``_NEWTON_RTOL`` of F's variation over the bracket; simple roots take three evaluations
    and near-multiple roots (where F is flat) stop before the root itself is resolved.
    Short problems iterate on every entry until all are done (fewer numpy calls); long ones
    go on with the unfinished entries alone once they are at most half.
    """
    w = o - e  # signed: the model's variable t runs from e (t = 0) to o (t = 1)
    rise = fo - fe
    b = de * w
    # q(t) = fe + b t + (rise - b) t^2 has one root in [0, 1] (q(0) q(1) < 0):
    # t = -2 fe / (b + sign(fo) sqrt(b^2 - 4 (rise - b) fe)). Rounding may put it just
    # outside [0, 1]; the first step is clipped to the bracket anyway.
    fe2 = fe + fe
    k = rise - b
    k *= fe2
    k += k
    disc = b * b
    disc -= k
    den = np.copysign(np.sqrt(disc), fo)
    den += b
    x = fe2 * w
    x /= den
    x = e - x
    tol = np.abs(rise * w)  # between max(|fe|, |fo|) |w| and twice that
    tol *= _NEWTON_RTOL / 2
    if solve is not None:
        tol /= solve  # unsolved entries: inf, done at once
    lo0, hi0 = lo, hi
    rows = [c2[k] for k in range(len(c2))]
    xx = _paired(x)
    result = x
    active: NDArray[np.intp] | None = None
    for it in range(_NEWTON_MAX_ITER):
        fd = _horner(rows, xx)
        f = fd[0]
        step = f / fd[1]
        if it == 0:  # the start's step may leave the bracket; later ones stay inside
            xx = _paired(np.fmin(np.fmax(x - step, lo), hi))  # NaN (0 / 0 at a double root) -> lo
        else:
            xx = xx - step
        if it < _NEWTON_FORCED:
            continue
        undone = (np.abs(f * step) > tol).nonzero()[0]  # NaN (f = f' = 0) counts as done
        x = xx[0] if xx.ndim > step.ndim else xx
        if active is None:
            result = x
        else:
            result[active] = x
        if not undone.size:
            break
        if x.size > _NEWTON_SHRINK and undone.size <= x.size // 2:
            active = undone if active is None else active[undone]
            xx = xx[..., undone]
            tol = tol[undone]
            rows = [r[..., undone] for r in rows]
    return np.fmin(np.fmax(result, lo0), hi0)


def _reduce_runs(ufunc: np.ufunc, x: FloatArray, groups: int, out: FloatArray) -> None:
    """``ufunc.reduce`` of x (R,) over each of ``groups`` consecutive runs, into out (groups).

    numpy reduces a short, contiguous last axis slowly when there are many of them (tens of
    nanoseconds a value); transposed to the first axis of a copy, the runs reduce fast.
    """
    runs = x.reshape(groups, -1)
    flat = out.reshape(-1)  # a view: out is contiguous
    if runs.shape[1] < 64 and runs.size > 256:
        ufunc.reduce(np.ascontiguousarray(runs.T), out=flat)
    else:
        ufunc.reduce(runs, axis=1, out=flat)


def _cubic_peaks(
    cp: FloatArray,
    groups: int,
    ends: tuple[FloatArray, FloatArray] | None = None,
    out: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Extremes of cubic segments, normalized units; cp (4, R), segments grouped by ``groups``.

    Args:
        cp: power coefficients (4, R) of R segments in the normalized variable tau.
        groups: the segments form ``groups`` consecutive runs of equal length (the joints
            of the candidates) over which the position extremes are taken.
        ends: position minimum and maximum over each group's segment ends (groups,), when
            known (the via points); None takes them from cp.
        out: where to write the position min and max (2, groups), if given.

    Returns:
        position min and max per group (groups,), and the |velocity|, |acceleration|,
        |jerk| maxima per segment (3, R), all in the normalized variable tau.
    """
    n_seg = cp.shape[1]
    d1, d2, d3 = cp[1], cp[2], cp[3]
    peaks = np.empty((3, n_seg))
    c2 = 3.0 * d3
    np.abs(c2 + c2, out=peaks[2])  # jerk: constant per segment
    c1 = d2 + d2  # acceleration at the start, and the linear velocity coefficient
    np.fmax(np.abs(c1), np.abs(c1 + (c2 + c2)), out=peaks[1])  # linear: the ends
    # Velocity is quadratic: the ends and the vertex tau = -d2 / (3 d3).
    tau = _clip01(-d2 / c2)
    v_end = d1 + c1
    v_end += c2
    v_mid = c2 * tau
    v_mid += c1
    v_mid *= tau
    v_mid += d1
    np.fmax(np.fmax(np.abs(d1), np.abs(v_end)), np.abs(v_mid), out=peaks[0])
    # Position: the ends and the real roots of the velocity (stable quadratic formula).
    big = np.copysign(np.sqrt(c1 * c1 - 4.0 * c2 * d1), c1)
    big += c1
    big *= -0.5
    n_pts = 4 if ends is None else 2
    pts = np.empty((n_pts, n_seg))
    if ends is None:
        pts[2] = 0.0
        pts[3] = 1.0
    pts[0] = _clip01(big / c2)
    pts[1] = _clip01(d1 / big)
    coef = cp[:, None, :]
    if n_pts * n_seg < _TILE_BELOW:
        coef = coef.repeat(n_pts, axis=1)
    pos = _horner(coef, pts)
    pmin, pmax = np.empty((2, groups)) if out is None else out
    _reduce_runs(np.minimum, np.minimum.reduce(pos), groups, pmin)
    _reduce_runs(np.maximum, np.maximum.reduce(pos), groups, pmax)
    if ends is not None:
        np.fmin(pmin, ends[0], out=pmin)
        np.fmax(pmax, ends[1], out=pmax)
    return pmin, pmax, peaks


def _quintic_derivatives(cp: FloatArray) -> FloatArray:
    """Derivative coefficients (19, R) of quintic segments cp (6, R) (``_QUINTIC_DERIVATIVES``)."""
    if cp.shape[1] <= 256:  # one product: fewer numpy calls
        return _QUINTIC_DERIVATIVES @ cp
    out = np.empty((19, cp.shape[1]))  # long arrays: a product would cost more than it saves
    acc = out[0:8:2]
    np.multiply(cp[2:], _ACC_FACTORS, out=acc)
    np.multiply(acc[1:], _COLUMN[1:4], out=out[1:6:2])
    np.multiply(cp[1:], _COLUMN[1:6], out=out[8:18:2])
    out[9:17:2] = acc
    out[7] = 0.0
    out[17] = 0.0
    np.multiply(out[3], -0.5, out=out[18])
    return out


def _pieces_tables(n_seg: int, pieces: int) -> tuple[NDArray[np.intp], ...]:
    """Index tables for the pieces between consecutive breakpoints (pieces + 1, R).

    For the flat index ``p * R + s`` of piece p of segment s: the flat indices into
    (pieces + 1, R) of the piece's flat end and of its other end, and the segment s. The
    flat end is an acceleration root (``pieces == 8``: row p + 1 for even p, p for odd p) or
    a jerk root (``pieces == 4``: ``_A_FLAT_ROWS``).
    """
    key = (n_seg, pieces)
    tables = _PIECES_TABLES.get(key)
    if tables is None:
        piece = np.repeat(np.arange(pieces), n_seg)
        flat = np.arange(pieces * n_seg)
        if pieces == 4:
            e_row, o_row = _A_FLAT_ROWS[:4].take(piece), _A_OTHER_ROWS[:4].take(piece)
        else:
            odd = piece % 2
            e_row, o_row = piece + 1 - odd, piece + odd
        tables = (flat + n_seg * (e_row - piece), flat + n_seg * (o_row - piece), flat % n_seg)
        for table in tables:
            table.setflags(write=False)
        if len(_PIECES_TABLES) < 64:
            _PIECES_TABLES[key] = tables
    return tables


_PIECES_TABLES: dict[tuple[int, int], tuple[NDArray[np.intp], ...]] = {}
_ENDS_01 = np.array([[0.0], [1.0]])
_ACC_FACTORS = np.array([[2.0], [6.0], [12.0], [20.0]])  # (k + 1) (k + 2)
# Acceleration pieces between consecutive breakpoints (5, R): rows of the flat end (a jerk
# root: b1 for the first two pieces, b3 for the last two) and of the other end; a fifth,
# empty piece [b4, b4] pads them to the shape of the breakpoints.
_A_FLAT_ROWS = np.array([1, 1, 3, 3, 4])
_A_OTHER_ROWS = np.array([0, 2, 2, 4, 4])


def _quintic_peaks(
    cp: FloatArray,
    groups: int,
    ends: tuple[FloatArray, FloatArray] | None = None,
    out: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Extremes of quintic segments, normalized units; cp (6, R), like :func:`_cubic_peaks`."""
    n_seg = cp.shape[1]
    per_group = n_seg // groups
    derivs = _quintic_derivatives(cp)
    aj = derivs[:8].reshape(4, 2, n_seg)  # acceleration and jerk, by power
    va = derivs[8:18].reshape(5, 2, n_seg)  # velocity and acceleration, by power
    j0, j2, half = derivs[1], derivs[5], derivs[18]  # half = -j1 / 2
    # Breakpoints 0 <= b1 <= b2 <= b3 <= 1, the sorted snap root (jerk extreme, acceleration
    # inflection) and jerk roots (acceleration extremes, stable quadratic formula): on each
    # piece the acceleration is monotone and of one convexity; every jerk and acceleration
    # extreme is a breakpoint. Rows of s5: breakpoints, acceleration and jerk there.
    s5 = np.empty((3, 5, n_seg))
    bp = s5[0]
    bp[0::4] = _ENDS_01  # tau = 0 and 1
    np.divide(half, j2, out=bp[1])
    disc = half * half
    disc -= j2 * j0
    big = np.copysign(np.sqrt(disc), half)
    big += half
    np.divide(big, j2, out=bp[2])
    np.divide(j0, big, out=bp[3])
    inner = bp[1:4]
    np.fmin(inner, 1.0, out=inner)  # NaN (no such root) -> 1
    np.fmax(inner, 0.0, out=inner)
    if n_seg <= 64:
        inner.sort(axis=0)
    else:  # numpy sorts many 3-value columns slowly; a sorting network instead
        low = np.fmin(bp[2], bp[3])
        high = np.fmax(bp[2], bp[3])
        mid = np.fmax(low, bp[1])
        np.fmin(low, bp[1], out=bp[1])
        np.fmin(mid, high, out=bp[2])
        np.fmax(mid, high, out=bp[3])
    short = 5 * n_seg < _TILE_BELOW
    if short:  # rows (2, 5R) shared with the Newton iterations below
        aj5 = _tiled(aj, 5).reshape(4, 2, -1)
        _horner(aj5, _paired(bp.reshape(-1)), out=s5[1:].reshape(2, -1))
    else:
        _horner(_tiled(aj, 5), bp, out=s5[1:])
    abs_aj = np.abs(s5[1:])
    peaks = np.empty((3, n_seg))
    np.maximum.reduce(abs_aj, axis=1, out=peaks[1:])  # |acceleration|, |jerk| maxima
    # Values within the rounding of their evaluation count as zero: a rest-to-rest end gives
    # A(1) ~ 1e-16 instead of 0, whose spurious sign change would be a triple root.
    if short:  # (5 + 9, R): acceleration, velocity at the (merged) breakpoints
        noise = _QUINTIC_NOISE_TILED @ np.abs(cp)
        noise_a, noise_v = noise[:5], noise[5:]
    else:  # (R,) each, broadcast
        noise_a, noise_v = _QUINTIC_NOISE @ np.abs(cp)
    acc = s5[1]
    acc[abs_aj[0] <= noise_a] = 0.0
    # Acceleration roots, one per piece with a sign change: the velocity extremes. Where a
    # piece has none, any point of it will do (it only splits a monotone piece).
    if short:
        # Every piece at once, as rows 0..3 of (5, R) (row 4 is an empty piece [1, 1]), so
        # that the breakpoints' coefficient tiles serve the Newton iterations too.
        flat_end = s5.take(_A_FLAT_ROWS, axis=1).reshape(3, -1)
        other = s5[:2].take(_A_OTHER_ROWS, axis=1).reshape(2, -1)
        change = flat_end[1] * other[1] < 0.0
        roots = _newton(
            aj5, flat_end[0], other[0], flat_end[1], other[1], flat_end[2],
            bp.reshape(-1), np.fmax(flat_end[0], other[0]), change,
        ).reshape(5, n_seg)[:4]
    else:  # the pieces with a sign change alone
        roots = bp[:-1].copy()
        idx = (acc[:-1] * acc[1:] < 0.0).reshape(-1).nonzero()[0]  # pieces (4, R), flattened
        if idx.size:
            e_flat, o_flat, seg_of = _pieces_tables(n_seg, 4)
            flat = s5.reshape(3, -1)
            at_e = flat.take(e_flat.take(idx), axis=1)
            at_o = flat[:2].take(o_flat.take(idx), axis=1)
            roots.reshape(-1)[idx] = _newton(
                aj.take(seg_of.take(idx), axis=2), at_e[0], at_o[0], at_e[1], at_o[1], at_e[2],
                flat[0].take(idx), flat[0].take(idx + n_seg),
            )
    # Merged breakpoints, sorted by construction (b0 <= root0 <= b1 <= ... <= b4): on each
    # piece the velocity is monotone (split at acceleration roots) and of one convexity
    # (split at jerk roots), and every velocity extreme is a breakpoint. Rows of s9: the
    # breakpoints, velocity and acceleration there.
    s9 = np.empty((3, 9, n_seg))
    bp9 = s9[0]
    bp9[0::2] = bp
    bp9[1::2] = roots
    _horner(_tiled(va, 9), _paired(bp9), out=s9[1:])
    vel = s9[1]
    abs_v = np.abs(vel)
    np.maximum.reduce(abs_v, out=peaks[0])
    zeros = abs_v <= noise_v
    vel[zeros] = 0.0
    # Position extremes: the via points, the velocity roots and velocity zeros at breakpoints.
    pmin, pmax = np.empty((2, groups)) if out is None else out
    if ends is None:
        p_end = np.add.reduce(cp)
        _reduce_runs(np.minimum, np.fmin(cp[0], p_end), groups, pmin)
        _reduce_runs(np.maximum, np.fmax(cp[0], p_end), groups, pmax)
    else:
        pmin[...] = ends[0]
        pmax[...] = ends[1]
    idx = (vel[:-1] * vel[1:] < 0.0).reshape(-1).nonzero()[0]  # pieces (8, R), flattened
    zero = zeros[1:-1].reshape(-1).nonzero()[0]  # a root exactly at an interior point
    if idx.size or zero.size:
        e_flat, o_flat, seg_of = _pieces_tables(n_seg, 8)
        seg = seg_of.take(idx)
        flat = s9.reshape(3, -1)
        at_e = flat.take(e_flat.take(idx), axis=1)
        at_o = flat[:2].take(o_flat.take(idx), axis=1)
        x = _newton(
            va.take(seg, axis=2), at_e[0], at_o[0], at_e[1], at_o[1], at_e[2],
            np.fmin(at_e[0], at_o[0]), np.fmax(at_e[0], at_o[0]),
        )
        if zero.size:
            seg = np.concatenate((seg, seg_of.take(zero)))
            x = np.concatenate((x, bp9.reshape(-1).take(zero + n_seg)))
        pv = _horner(cp.take(seg, axis=1), x)
        grp = seg // per_group
        np.minimum.at(pmin, grp, pv)
        np.maximum.at(pmax, grp, pv)
    return pmin, pmax, peaks


@overload
def _peaks_from_coefficients(
    cp: FloatArray,
    dt: FloatArray,
    per_segment: Literal[False] = False,
    ends: tuple[FloatArray, FloatArray] | None = None,
) -> FloatArray: ...


@overload
def _peaks_from_coefficients(
    cp: FloatArray,
    dt: FloatArray,
    per_segment: bool,
    ends: tuple[FloatArray, FloatArray] | None = None,
) -> FloatArray | tuple[FloatArray, ...]: ...


def _peaks_from_coefficients(
    cp: FloatArray,
    dt: FloatArray,
    per_segment: bool = False,
    ends: tuple[FloatArray, FloatArray] | None = None,
) -> FloatArray | tuple[FloatArray, ...]:
    """Exact extremes of every joint of every candidate (call with numpy warnings off).

    Args:
        cp: normalized segment coefficients (p + 1, n, B, m) (see ``_Hermite.coefficients``).
        dt: interval durations (B, m) [s].
        per_segment: keep the derivative maxima of every segment.
        ends: position minimum and maximum over the via points, each (n * B,) [rad], when
            known; None takes them from cp.

    Returns:
        position_min, position_max, and |velocity|, |acceleration|, |jerk| maxima: one
        (5, n, B) array, or with ``per_segment`` a tuple of two (n, B) and three (n, B, m)
        arrays.
    """
    k, n, bsz, m = cp.shape
    kernel = _quintic_peaks if k == 6 else _cubic_peaks
    out = np.empty((5, n, bsz))
    pmin, pmax, peaks = kernel(cp.reshape(k, -1), n * bsz, ends, out[:2].reshape(2, -1))
    scale = np.empty((3, 1, bsz, m))  # back to physical units: 1 / dt, 1 / dt^2, 1 / dt^3
    g = np.divide(1.0, dt, out=scale[0, 0])
    np.multiply(g, g, out=scale[1, 0])
    np.multiply(scale[1, 0], g, out=scale[2, 0])
    peaks = peaks.reshape(3, n, bsz, m)
    peaks *= scale
    if per_segment:
        return out[0], out[1], peaks[0], peaks[1], peaks[2]
    _reduce_runs(np.maximum, peaks.reshape(-1), 3 * n * bsz, out[2:])
    return out


def _finite_or_raise(arrays: FloatArray | tuple[FloatArray, ...], batched: bool) -> None:
    if isinstance(arrays, np.ndarray):
        total = float(np.add.reduce(arrays, axis=None))
    else:
        total = sum(float(np.add.reduce(a, axis=None)) for a in arrays)
    if math.isfinite(total):
        return
    ok = np.isfinite(arrays[0])
    for arr in arrays[1:]:  # (n, B) or, per segment, (n, B, m)
        ok &= np.isfinite(arr).reshape(ok.shape[0], ok.shape[1], -1).all(axis=-1)
    if not ok.all():
        bad = ~ok.all(axis=0)
        raise SplineError(
            "the spline's peaks overflow or are not finite: the intervals are too short "
            "for these via points" + _bad_rows_message(bad, batched)
        )


# --------------------------------------------------------------------------------------------
# PeakEvaluator: the optimizers' inner loop
# --------------------------------------------------------------------------------------------


class PeakEvaluator:
    """Exact peaks of the spline through fixed via points, for many interval vectors.

    Args:
        q_via: joint via points (n_via, n_joints) [rad], n_via >= 2.
        degree: 3 (cubic) or 5 (quintic).
        boundary: start/end velocity (and acceleration for quintic); None is rest to rest.

    Raises:
        SplineError: bad shapes, non-finite values, unsupported degree.
    """

    def __init__(
        self, q_via: ArrayLike, degree: int = 5, boundary: Boundary | None = None
    ) -> None:
        self.degree = _check_degree(degree)
        self.q_via = _check_q_via(q_via)
        self.q_via.setflags(write=False)
        v0, v1, a0, a1, rest = _boundary_arrays(boundary, self.q_via.shape[1], self.degree)
        self.rest_to_rest = rest
        self._hermite = _Hermite(self.q_via, self.degree, v0, v1, a0, a1)
        self._via_min = np.min(self.q_via, axis=0)
        self._via_max = np.max(self.q_via, axis=0)
        # Candidates per chunk: temporaries stay cache-sized for long paths or big batches.
        self._chunk = max(1, _CHUNK_SEGMENTS // (self._hermite.m * self._hermite.n))

    @property
    def n_intervals(self) -> int:
        """Number of intervals m = n_via - 1."""
        return self._hermite.m

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return self._hermite.n

    def _evaluate(
        self, dt: FloatArray, batched: bool, per_segment: bool = False
    ) -> FloatArray | tuple[FloatArray, ...]:
        # Divisions by zero and overflow are expected (roots that do not exist go to NaN or
        # inf and are clipped away; overflowing peaks are caught below).
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            return self._evaluate_quietly(dt, batched, per_segment)

    def _ends(self, bsz: int) -> tuple[FloatArray, FloatArray]:
        """Position minimum and maximum over the via points, (n * B,) (joint-major) [rad].

        Not to be written to (the kernels copy them).
        """
        if bsz == 1:
            return self._via_min, self._via_max
        return np.repeat(self._via_min, bsz), np.repeat(self._via_max, bsz)

    def _evaluate_quietly(
        self, dt: FloatArray, batched: bool, per_segment: bool
    ) -> FloatArray | tuple[FloatArray, ...]:
        out: FloatArray | tuple[FloatArray, ...]
        if dt.shape[0] <= self._chunk:
            cp = self._hermite.coefficients(dt, batched)
            out = _peaks_from_coefficients(cp, dt, per_segment, self._ends(dt.shape[0]))
        else:
            parts = []
            for start in range(0, dt.shape[0], self._chunk):
                part = dt[start : start + self._chunk]
                try:
                    cp = self._hermite.coefficients(part, batched)
                except SplineError as exc:
                    if batched:  # re-raise with row numbers of the whole batch
                        self._hermite.coefficients(dt, batched)
                    raise exc
                parts.append(
                    _peaks_from_coefficients(cp, part, per_segment, self._ends(part.shape[0]))
                )
            if per_segment:
                out = tuple(np.concatenate(p, axis=1) for p in zip(*parts, strict=True))
            else:
                out = np.concatenate(parts, axis=2)
        _finite_or_raise(out, batched)
        return out

    def peaks(self, dt: ArrayLike) -> Peaks:
        """Exact peaks of the spline with intervals ``dt``.

        Args:
            dt: interval durations (n_via - 1,) [s], each finite and > 0.

        Returns:
            :class:`Peaks` with (n_joints,) arrays.

        Raises:
            SplineError: bad dt, or intervals so disparate that the system is ill-conditioned.
        """
        arr = _check_dt(dt, self._hermite.m, batched=False)
        # One candidate is never chunked: the body of _evaluate, without its dispatch.
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            cp = self._hermite.coefficients(arr, False)
            out = _peaks_from_coefficients(cp, arr, False, (self._via_min, self._via_max))
        _finite_or_raise(out, False)
        return Peaks._trusted(out[:, :, 0], self.rest_to_rest)

    def peaks_batch(self, dt: ArrayLike, *, per_segment: bool = False) -> PeakBatch:
        """Exact peaks of a batch of candidates.

        Args:
            dt: interval durations (B, n_via - 1) [s], each finite and > 0.
            per_segment: give velocity, acceleration and jerk maxima per segment,
                (B, n_via - 1, n_joints), instead of over the whole trajectory.

        Returns:
            :class:`PeakBatch`: dict with keys position_min, position_max, velocity,
            acceleration, jerk, each (B, n_joints) [rad, rad/s, rad/s^2, rad/s^3] (the last
            three (B, n_via - 1, n_joints) with ``per_segment``).

        Raises:
            SplineError: bad dt, or ill-conditioned rows (their indices are in the message).
        """
        arr = _check_dt(dt, self._hermite.m, batched=True)
        out = self._evaluate(arr, batched=True, per_segment=per_segment)
        order = (1, 2, 0) if per_segment else (1, 0)  # (n, B[, m]) -> (B[, m], n)
        arrays = {key: np.ascontiguousarray(out[i].T) for i, key in enumerate(PEAK_KEYS[:2])}
        for i, key in enumerate(PEAK_KEYS[2:], start=2):
            arrays[key] = np.ascontiguousarray(out[i].transpose(order))
        return PeakBatch(arrays, rest_to_rest=self.rest_to_rest)


# --------------------------------------------------------------------------------------------
# JointSpline and interpolate(): the paper's B-spline form (Eq. 4-10)
# --------------------------------------------------------------------------------------------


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

    Built by :func:`interpolate`. Calling it evaluates positions or derivatives of every joint.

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


def interpolate(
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


__all__ = [
    "DEGREES",
    "JointSpline",
    "PeakBatch",
    "PeakEvaluator",
    "Peaks",
    "interpolate",
    "peak_ratios",
    "position_excess",
    "time_scale",
]
