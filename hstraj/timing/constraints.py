"""Constraints of the timing problem as plug-ins: one small class per kind of limit.

A constraint sees a :class:`SegmentBatch` (the spline segments of a batch of B candidate
timings) and answers one question, :meth:`Constraint.ratios`: peak over limit per segment and
joint, (B, m, n), where <= 1 is within the limit. How it behaves under time scaling (every
interval stretched by ``s``) decides how the problem uses it:

- ``homogeneous_degree = k >= 1``: stretching by ``s`` divides the ratios by ``s^k``
  (velocity 1, acceleration 2, jerk 3, for rest-to-rest splines), so the stretch a segment
  needs is ``max_j ratio^(1/k)`` (the default :meth:`Constraint.min_scale`).
- ``homogeneous_degree = 0``: scale-invariant (the position range: stretching time does not
  move the path); the problem treats it apart, as a violation that no stretch repairs.
- ``homogeneous_degree = None``: neither (a torque with gravity in it); the constraint must
  override :meth:`Constraint.min_scale` itself (a closed form, or a monotone search).

The built-ins are :class:`VelocityLimit`, :class:`AccelerationLimit`, :class:`JerkLimit`
and :class:`PositionRange`; `hstraj.Limits` produces them (``limits.constraints()``). A
constraint written outside hstraj is a subclass of :class:`Constraint` (see the README).
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hstraj.checks import float_array
from hstraj.errors import LimitError

#: How far a position may lie outside its joint range and still count as inside [rad] or
#: [m]: the via-point check (`hstraj.planner`) and the verdict (`PositionRange.tolerance`)
#: both use it. A joint held at a limit is evaluated a few ulps off by the spline's
#: arithmetic, and a URDF limit written with 15 digits lies 1 ulp inside the case's degree
#: value; 1e-9 is far below any encoder's resolution.
POSITION_TOL = 1e-9

FloatArray = NDArray[np.float64]

#: Feasibility tolerance on peak / limit ratios (relative); the default `Constraint.tolerance`.
RATIO_TOL = 1e-9

# Falling factorials k! / (k - r)!, row r = derivative order 0..3, column k = power 0..5.
_FALLING = np.array(
    [[np.prod(np.arange(k - r + 1, k + 1)) if k >= r else 0.0 for k in range(6)] for r in range(4)]
)


class SegmentBatch:
    """The spline segments of a batch of B candidate timings through fixed via points.

    Built by the timing problem (or the verdict); constraints read it. Everything is
    computed on first use and cached.

    Args:
        dt: interval durations (B, m) [s].
        degree: spline degree, 3 or 5.
        n_joints: number of joints n.
        peaks: ``peaks(per_segment)`` returns the exact peaks: per segment (see
            :meth:`peaks`) or, with False, over the whole trajectory (see
            :meth:`trajectory_peaks`).
        coefficients: returns the normalized segment coefficients (p + 1, n, B, m) when
            called: ``q_j(t_i + u dt_i) = sum_k c[k, j, b, i] u^k`` for u in [0, 1].
    """

    def __init__(
        self,
        dt: FloatArray,
        degree: int,
        n_joints: int,
        *,
        peaks: Callable[[bool], dict[str, FloatArray]],
        coefficients: Callable[[], FloatArray],
    ) -> None:
        self.dt = dt
        self.degree = degree
        self.n_joints = n_joints
        self._peaks_fn = peaks
        self._coef_fn = coefficients
        self._peaks: dict[str, FloatArray] | None = None
        self._whole: dict[str, FloatArray] | None = None
        self._coef: FloatArray | None = None
        #: Scratch space for constraints: results to share between their methods.
        self.cache: dict[str, Any] = {}

    @property
    def batch_size(self) -> int:
        """Number of candidates B."""
        return int(self.dt.shape[0])

    @property
    def n_segments(self) -> int:
        """Number of segments m = n_via - 1."""
        return int(self.dt.shape[1])

    def peaks(self) -> dict[str, FloatArray]:
        """Exact kinematic peaks, computed once.

        Returns:
            dict with ``velocity``, ``acceleration``, ``jerk``: max |q^(k)| per segment and
            joint (B, m, n) [rad/s^k]; ``position_min``, ``position_max``: the position range
            of the whole trajectory per joint (B, n) [rad]. A candidate the spline refuses
            (ill-conditioned intervals) has infinite peaks.
        """
        if self._peaks is None:
            self._peaks = self._peaks_fn(True)
        return self._peaks

    def trajectory_peaks(self) -> dict[str, FloatArray]:
        """Exact peaks over the whole trajectory, each (B, n) (same keys as :meth:`peaks`).

        Cheaper than :meth:`peaks` when the per-segment values are not needed (the
        objective of a global search).
        """
        if self._whole is None:
            if self._peaks is not None:
                pk = self._peaks
                self._whole = {
                    k: (v.max(axis=1) if v.ndim == 3 else v) for k, v in pk.items()
                }
            else:
                self._whole = self._peaks_fn(False)
        return self._whole

    def position_range(self) -> tuple[FloatArray, FloatArray]:
        """Position minimum and maximum of every joint over the trajectory, each (B, n) [rad].

        From whichever peaks are computed already (no reduction of the others).
        """
        pk = self._peaks if self._peaks is not None else self.trajectory_peaks()
        return pk["position_min"], pk["position_max"]

    def coefficients(self) -> FloatArray:
        """The normalized segment coefficients (p + 1, n, B, m), computed once [rad].

        ``q_j(t_i + u dt_i) = sum_k c[k, j, b, i] u^k`` for u in [0, 1]; NaN for a candidate
        the spline refuses. For constraints that evaluate the segments at their own points
        (the torque constraint refines each maximum at its own u).
        """
        if self._coef is None:
            self._coef = self._coef_fn()
        return self._coef

    def evaluate(self, u: ArrayLike, order: int) -> FloatArray:
        """Derivative ``order`` of every joint at normalized times ``u`` of every segment.

        Args:
            u: normalized times (k,) in [0, 1]: ``t = t_i + u dt_i`` on segment i.
            order: 0 (position [rad]) to 3 (jerk [rad/s^3]).

        Returns:
            (B, m, k, n) in physical units.
        """
        if isinstance(order, bool) or order not in (0, 1, 2, 3):
            raise LimitError(f"order must be 0, 1, 2 or 3, got {order!r}")
        uu = np.atleast_1d(np.asarray(u, dtype=float))
        if uu.ndim != 1:
            raise LimitError(f"u must be a 1-D array of normalized times, got shape {uu.shape}")
        cp = self.coefficients()  # (p + 1, n, B, m)
        p = cp.shape[0] - 1
        coef = cp[order:] * _FALLING[order, order : p + 1, None, None, None]
        powers = uu[:, None] ** np.arange(p + 1 - order)  # (k, p + 1 - order)
        values = np.einsum("knbm,uk->bmun", coef, powers)
        if order:
            values /= self.dt[:, :, None, None] ** order
        return np.asarray(values)


class Constraint(abc.ABC):
    """One kind of limit on a joint trajectory (see the module docstring).

    Attributes:
        name: key of the constraint in results and plots ("velocity", "torque", ...).
        homogeneous_degree: k >= 1 if stretching time by s divides the ratios by s^k, 0 if
            they do not change, None otherwise (then `min_scale` must be overridden).
        tolerance: how far above 1 a ratio may be and still count as met (relative).
    """

    name: str = "constraint"
    homogeneous_degree: int | None = None
    tolerance: float = RATIO_TOL

    @abc.abstractmethod
    def ratios(self, seg: SegmentBatch) -> FloatArray:
        """Peak over limit per segment and joint (B, m, n), >= 0; <= 1 is within the limit."""

    def max_ratios(self, seg: SegmentBatch) -> FloatArray:
        """The largest ratio over the segments, per joint (B, n) (default: from `ratios`)."""
        return self.ratios(seg).max(axis=1)

    def min_scale(self, seg: SegmentBatch) -> FloatArray:
        """The stretch each segment needs for this constraint, (B, m) [-].

        The factor s by which the whole timing must be stretched (dt -> s dt) for the
        segment to meet the constraint, feasible iff <= 1; homogeneous of degree -1 (stretch
        by c, and it divides by c). For a homogeneous constraint of degree k the timing
        problem uses the closed form ``max_j ratios^(1/k)`` of this default directly;
        override this method for ``homogeneous_degree = None``.
        """
        k = self.homogeneous_degree
        if k is None:
            raise NotImplementedError(
                f"constraint {self.name!r} is not homogeneous under time scaling; it must "
                "define min_scale(seg)"
            )
        worst = self.ratios(seg).max(axis=2)
        if k == 0:
            return np.where(worst <= 1.0 + self.tolerance, 0.0, np.inf)
        return root(worst, k)

    def margins(self, seg: SegmentBatch) -> FloatArray:
        """Constraint values g >= 0 for SLSQP and the verdict, (B, c); < -tolerance breaks it.

        Default: ``1 - max over segments of the ratios``, one per joint (c = n).
        """
        return 1.0 - self.max_ratios(seg)

    def limit_lines(self) -> tuple[int, FloatArray | None, FloatArray | None] | None:
        """What a profile plot draws: (derivative order, lower (n,), upper (n,)) or None."""
        return None

    def check_joints(self, n_joints: int) -> None:
        """Raise `LimitError` if the constraint is not for ``n_joints`` joints.

        The default accepts any number of joints >= 1; override it when the constraint
        holds per-joint data.
        """
        if n_joints < 1:
            raise LimitError(f"constraint {self.name!r}: a path needs at least one joint")

    def to_json(self) -> dict[str, Any]:
        """JSON-ready description for ``result.json``: name, type and parameters."""
        return {"name": self.name, "type": type(self).__name__}

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r})"


def root(x: FloatArray, k: int) -> FloatArray:
    """``x^(1/k)`` elementwise (exact square and cube roots for k = 2, 3)."""
    if k == 1:
        return x
    if k == 2:
        return np.sqrt(x)
    if k == 3:
        return np.cbrt(x)
    return np.asarray(x ** (1.0 / k))


def joint_vector(value: ArrayLike, name: str, *, positive: bool) -> FloatArray:
    """A read-only per-joint vector (n,); `LimitError` naming ``name`` if it is not one."""
    arr = float_array(value, name, LimitError, finite=False)
    if arr.ndim != 1 or arr.shape[0] < 1:
        raise LimitError(f"{name} must have shape (n_joints,), got {arr.shape}")
    if positive:
        if not np.all(np.isfinite(arr)):
            raise LimitError(f"{name} must hold finite numbers (no NaN or inf)")
        if not np.all(arr > 0):
            bad = [int(i) for i in np.flatnonzero(~(arr > 0))]
            raise LimitError(f"{name} must be > 0 for every joint; joints {bad} are not")
    elif np.any(np.isnan(arr)):
        raise LimitError(f"{name} must not hold NaN")
    arr.setflags(write=False)
    return arr


class _DerivativeLimit(Constraint):
    """max |q^(order)| <= limit per joint: homogeneous of degree ``order``."""

    order = 1

    def __init__(self, limit: ArrayLike) -> None:
        self.limit = joint_vector(limit, f"max_{self.name}", positive=True)

    def ratios(self, seg: SegmentBatch) -> FloatArray:
        """Peak |q^(order)| over the limit per segment and joint (B, m, n)."""
        return seg.peaks()[self.name] / self.limit

    def max_ratios(self, seg: SegmentBatch) -> FloatArray:
        """Peak |q^(order)| over the limit for the whole trajectory, per joint (B, n)."""
        return seg.trajectory_peaks()[self.name] / self.limit

    def limit_lines(self) -> tuple[int, FloatArray | None, FloatArray | None]:
        """Dashed lines at -limit and +limit on the derivative's profile."""
        return self.order, -self.limit, self.limit

    def to_json(self) -> dict[str, Any]:
        """Name, type and the limit per joint."""
        return {**super().to_json(), "limit": [float(x) for x in self.limit]}

    def check_joints(self, n_joints: int) -> None:
        """Raise `LimitError` if the limit vector is not (n_joints,)."""
        if self.limit.shape[0] != n_joints:
            raise LimitError(
                f"{type(self).__name__} is for {self.limit.shape[0]} joints, the path has "
                f"{n_joints}"
            )

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.limit.tolist()})"


class VelocityLimit(_DerivativeLimit):
    """max |velocity| of every joint (n,) [rad/s] (or [m/s] for prismatic joints)."""

    name = "velocity"
    homogeneous_degree = 1
    order = 1

    def __init__(self, max_velocity: ArrayLike) -> None:
        super().__init__(max_velocity)


class AccelerationLimit(_DerivativeLimit):
    """max |acceleration| of every joint (n,) [rad/s^2]."""

    name = "acceleration"
    homogeneous_degree = 2
    order = 2

    def __init__(self, max_acceleration: ArrayLike) -> None:
        super().__init__(max_acceleration)


class JerkLimit(_DerivativeLimit):
    """max |jerk| of every joint (n,) [rad/s^3]."""

    name = "jerk"
    homogeneous_degree = 3
    order = 3

    def __init__(self, max_jerk: ArrayLike) -> None:
        super().__init__(max_jerk)


class PositionRange(Constraint):
    """Joint range ``lower <= q(t) <= upper`` over the whole trajectory (scale-invariant).

    Args:
        lower: lower bound per joint (n,) [rad], ``-inf`` where unbounded; None: none.
        upper: upper bound per joint (n,) [rad], ``inf`` where unbounded; None: none.

    Its ratio is the share of the range used from the far end,
    ``1 - min(q_min - lower, upper - q_max) / (upper - lower)`` (the width is 1 rad for a
    joint bounded on one side only or with lower == upper; 0 for an unbounded joint): 1 is
    touching, above 1 is out of range. Its margins are in radians; the verdict allows
    `POSITION_TOL` (1e-9 rad or m), as the via-point check does, so a
    joint held at a limit is not refused for the spline's rounding (issue 13).
    """

    name = "position"
    homogeneous_degree = 0
    tolerance = POSITION_TOL

    def __init__(self, lower: ArrayLike | None, upper: ArrayLike | None) -> None:
        self.lower = None if lower is None else joint_vector(lower, "position_lower",
                                                             positive=False)
        self.upper = None if upper is None else joint_vector(upper, "position_upper",
                                                             positive=False)
        lo, hi = self.lower, self.upper
        if lo is not None and hi is not None:
            if lo.shape != hi.shape:
                raise LimitError(
                    f"position_lower has {lo.shape[0]} joints, position_upper {hi.shape[0]}"
                )
            if np.any(lo > hi):
                bad = [int(i) for i in np.flatnonzero(lo > hi)]
                raise LimitError(f"lower position limit above upper for joints {bad}")

    def _bounds(self, n: int) -> tuple[FloatArray, FloatArray]:
        lo = self.lower if self.lower is not None else np.full(n, -np.inf)
        hi = self.upper if self.upper is not None else np.full(n, np.inf)
        return lo, hi

    def margins(self, seg: SegmentBatch) -> FloatArray:
        """``[q_min - lower, upper - q_max]`` (B, 2n) [rad]; 0 where unbounded."""
        pmin, pmax = seg.position_range()
        lo, hi = self._bounds(seg.n_joints)
        # -inf - -inf: a refused candidate, unbounded joint; limits near 1e308 (a URDF's
        # "unlimited") overflow the sum, which only asks whether anything is not finite.
        with np.errstate(invalid="ignore", over="ignore"):
            g = np.concatenate([pmin - lo, hi - pmax], axis=1)
            total = np.add.reduce(g, axis=None)
        if not np.isfinite(total):  # rare: unbounded or refused (or huge limits)
            g = np.nan_to_num(g, nan=-np.inf, posinf=0.0)
        return g

    def ratios(self, seg: SegmentBatch) -> FloatArray:
        """Share of the range used (B, m, n), the same on every segment (see the class)."""
        used = self.max_ratios(seg)
        return np.broadcast_to(used[:, None, :], (seg.batch_size, seg.n_segments, seg.n_joints))

    def max_ratios(self, seg: SegmentBatch) -> FloatArray:
        """Share of the range used per joint (B, n) (see the class)."""
        pmin, pmax = seg.position_range()
        lo, hi = self._bounds(seg.n_joints)
        with np.errstate(over="ignore"):  # limits near +-1e308: an unbounded width
            width = hi - lo
        # One-sided, unbounded or zero-width ranges: measure in units of 1 rad (or m).
        width = np.where(np.isfinite(width) & (width > 0.0), width, 1.0)
        with np.errstate(invalid="ignore"):
            low = np.nan_to_num(pmin - lo, nan=-np.inf)
            high = np.nan_to_num(hi - pmax, nan=-np.inf)
            used = 1.0 - np.minimum(low, high) / width  # inf - inf: unbounded both ways
        return np.asarray(np.nan_to_num(np.maximum(used, 0.0), nan=0.0))

    def limit_lines(self) -> tuple[int, FloatArray | None, FloatArray | None]:
        """Dashed lines at the finite bounds of the position profile."""
        return 0, self.lower, self.upper

    def to_json(self) -> dict[str, Any]:
        """Name, type and the bounds per joint (None: unbounded)."""

        def floats(a: FloatArray | None) -> list[float] | None:
            return None if a is None else [float(x) for x in a]

        return {**super().to_json(), "lower": floats(self.lower), "upper": floats(self.upper)}

    def check_joints(self, n_joints: int) -> None:
        """Raise `LimitError` if a bound vector is not (n_joints,)."""
        for name, arr in (("position_lower", self.lower), ("position_upper", self.upper)):
            if arr is not None and arr.shape[0] != n_joints:
                raise LimitError(
                    f"{name} is for {arr.shape[0]} joints, the path has {n_joints}"
                )

    def __repr__(self) -> str:
        lo = None if self.lower is None else self.lower.tolist()
        hi = None if self.upper is None else self.upper.tolist()
        return f"PositionRange({lo}, {hi})"


__all__ = [
    "POSITION_TOL",
    "RATIO_TOL",
    "AccelerationLimit",
    "Constraint",
    "JerkLimit",
    "PositionRange",
    "SegmentBatch",
    "VelocityLimit",
]
