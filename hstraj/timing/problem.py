"""The minimum-time timing problem of Eq. (1)-(3) and (13)-(14), as functions of the intervals.

`TimingProblem` turns "joint via points + limits + spline degree" into what a generic
optimizer needs: bounds, an objective, a feasibility predicate and constraint values, each
for one candidate or a batch. Two ways to handle the limits:

- ``"penalty"`` (the paper's): the variables are the intervals dt themselves; a candidate
  that breaks a limit is penalised so that it ranks below every feasible one.
- ``"scaled"``: the variables give only the *shape* of the timing; every candidate is
  stretched by the time-scaling factor s* (see `hstraj.spline.peaks.time_scale`) so that it is
  feasible with its tightest limit touching, and the objective is the scaled total time.
  Valid for rest-to-rest boundaries only (stretching time would change a non-zero boundary
  velocity or acceleration), where it is exact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hstraj.errors import PlanningError, SplineError
from hstraj.spline.evaluator import PeakEvaluator
from hstraj.timing.limits import Boundary, Limits

FloatArray = NDArray[np.float64]

LIMIT_MODES = ("scaled", "penalty")
#: Scaled candidates are stretched by s* (1 + SCALE_MARGIN) so that rounding can never put a
#: touching limit above its bound; it costs 1e-10 of relative time.
SCALE_MARGIN = 1e-10
#: Feasibility tolerance on peak / limit ratios (relative).
RATIO_TOL = 1e-9


@dataclass(frozen=True)
class Evaluation:
    """Peaks of a batch of candidates, reduced to what the optimizers need.

    Attributes:
        dt: the intervals actually evaluated (B, m) [s] (scaled in ``"scaled"`` mode).
        total_time: sum of dt (B,) [s].
        ratio: max over joints and over velocity/acceleration/jerk of peak / limit (B,).
        position_excess: how far the position range leaves the joint range (B,) [rad], >= 0.
    """

    dt: FloatArray
    total_time: FloatArray
    ratio: FloatArray
    position_excess: FloatArray

    @property
    def feasible(self) -> NDArray[np.bool_]:
        """Candidates within every limit (B,)."""
        return (self.ratio <= 1.0 + RATIO_TOL) & (self.position_excess <= 0.0)


class TimingProblem:
    """Minimise T = sum(dt) over the intervals between via points (Eq. 1, 13).

    Args:
        q_via: joint via points (n_via, n_joints) [rad].
        limits: velocity, acceleration and jerk limits (and position range) of the joints.
        degree: spline degree, 3 (cubic) or 5 (quintic).
        boundary: boundary velocities/accelerations; None for rest to rest.
        limit_mode: ``"scaled"`` or ``"penalty"`` (see the module docstring).
        min_interval: floor on every interval [s], for segments where no joint moves and
            Eq. (14) gives zero.
        upper: upper bound of each interval (m,) [s], or None for the default (see
            `default_upper_bounds`).
    """

    def __init__(
        self,
        q_via: ArrayLike,
        limits: Limits,
        degree: int = 5,
        boundary: Boundary | None = None,
        *,
        limit_mode: str = "scaled",
        min_interval: float = 1e-3,
        upper: ArrayLike | None = None,
    ) -> None:
        self.q_via = np.asarray(q_via, dtype=float)
        if self.q_via.ndim != 2 or self.q_via.shape[0] < 2:
            raise PlanningError(
                f"q_via must have shape (n_via >= 2, n_joints), got {self.q_via.shape}"
            )
        if self.q_via.shape[1] != limits.n_joints:
            raise PlanningError(
                f"q_via has {self.q_via.shape[1]} joints but the limits have {limits.n_joints}"
            )
        if limit_mode not in LIMIT_MODES:
            raise PlanningError(f"limit_mode must be one of {LIMIT_MODES}, got {limit_mode!r}")
        if boundary is not None and not boundary.is_rest and limit_mode == "scaled":
            raise PlanningError(
                "limit_mode='scaled' needs rest-to-rest boundaries (time scaling would change "
                "a non-zero boundary velocity or acceleration); use limit_mode='penalty'"
            )
        if not (np.isfinite(min_interval) and min_interval > 0):
            raise PlanningError(f"min_interval must be > 0, got {min_interval}")
        self.limits = limits
        self.degree = degree
        self.boundary = boundary
        self.limit_mode = limit_mode
        self.evaluator = PeakEvaluator(self.q_via, degree, boundary)
        self.n_vars = self.q_via.shape[0] - 1
        self.lower = np.maximum(eq14_lower_bounds(self.q_via, limits.velocity), min_interval)
        self.evaluations = 0  # before the default upper bounds, which evaluate candidates
        self.upper = (
            self.default_upper_bounds() if upper is None else np.asarray(upper, dtype=float)
        )
        if self.upper.shape != (self.n_vars,) or not np.all(np.isfinite(self.upper)):
            raise PlanningError(
                f"upper bounds must be {self.n_vars} finite numbers, got {self.upper!r}"
            )
        if np.any(self.upper <= self.lower):
            bad = [int(i) for i in np.flatnonzero(self.upper <= self.lower)]
            raise PlanningError(
                f"upper bounds must exceed the Eq. (14) lower bounds; not so for intervals {bad} "
                f"(lower {self.lower[bad]} s); raise them"
            )

    # -- bounds ----------------------------------------------------------------------------
    def default_upper_bounds(self) -> FloatArray:
        """Twice the larger of two feasible timings: Eq. (14)-proportional and uniform.

        Both are made feasible by time scaling (rest to rest) or, otherwise, by doubling
        until they are, so the box always holds feasible candidates with room around them.
        A shape the spline cannot evaluate (too disparate intervals) is left out; the bounds
        are at least twice the lower bounds (a path that barely moves is feasible at once).
        """
        shapes = np.stack([self.lower, np.full(self.n_vars, self.lower.mean())])
        feas = np.stack([self._feasible_stretch(s) for s in shapes])
        ok = np.all(np.isfinite(feas), axis=1)
        if not ok.any():
            raise PlanningError(
                "found no feasible timing even with intervals stretched 2^60 times; check that "
                "the boundary velocities and accelerations are within the limits"
            )
        return 2.0 * np.maximum(feas[ok].max(axis=0), self.lower)

    def _feasible_stretch(self, shape: FloatArray) -> FloatArray:
        """The shape made feasible (m,) [s], or inf where no stretch of it is."""
        if self.boundary is None or self.boundary.is_rest:
            return shape * self.scale_factors(shape[None, :])[0]
        dt = shape.copy()
        for _ in range(60):
            if self.raw(dt[None, :]).feasible[0]:
                return dt
            dt *= 2.0
        return np.full_like(shape, np.inf)

    @property
    def bounds(self) -> FloatArray:
        """Box of the optimisation variables (m, 2) [s]."""
        return np.column_stack([self.lower, self.upper])

    # -- evaluation ------------------------------------------------------------------------
    def _peaks(self, dt: FloatArray, *, per_segment: bool = False) -> dict[str, FloatArray]:
        """Exact peaks of candidates dt (B, m), like `PeakEvaluator.peaks_batch`.

        A candidate the spline refuses (an ill-conditioned system, overflowing peaks) gets
        infinite peaks, so it ranks as infeasible instead of ending the whole run.
        """
        if dt.ndim != 2 or dt.shape[1] != self.n_vars:
            raise PlanningError(f"candidates must have shape (B, {self.n_vars}), got {dt.shape}")
        try:
            return dict(self.evaluator.peaks_batch(dt, per_segment=per_segment))
        except SplineError:
            pass
        n, m = self.limits.n_joints, self.n_vars
        shape = (n,) if not per_segment else (m, n)
        out = {
            "position_min": np.full((dt.shape[0], n), -np.inf),
            "position_max": np.full((dt.shape[0], n), np.inf),
        }
        for key in ("velocity", "acceleration", "jerk"):
            out[key] = np.full((dt.shape[0], *shape), np.inf)
        for b, row in enumerate(dt):
            try:
                pk = self.evaluator.peaks_batch(row[None, :], per_segment=per_segment)
            except SplineError:
                continue
            for key, value in pk.items():
                out[key][b] = value[0]
        return out

    def raw(self, dt: ArrayLike) -> Evaluation:
        """Peaks of candidates taken as they are, no scaling.

        Args:
            dt: intervals (B, m) [s].
        """
        dt = np.atleast_2d(np.asarray(dt, dtype=float))
        pk = self._peaks(dt)
        self.evaluations += dt.shape[0]
        ratio = np.maximum.reduce(_max_ratios(pk, self.limits))
        return Evaluation(dt, dt.sum(axis=1), ratio, self._position_excess(pk))

    def _position_excess(self, pk: dict[str, FloatArray]) -> FloatArray:
        excess = np.zeros(pk["position_min"].shape[0])
        with np.errstate(invalid="ignore"):  # -inf - -inf: a refused candidate, unbounded joint
            if self.limits.position_lower is not None:
                low = (self.limits.position_lower - pk["position_min"]).max(axis=1)
                excess = np.maximum(excess, low)
            if self.limits.position_upper is not None:
                high = (pk["position_max"] - self.limits.position_upper).max(axis=1)
                excess = np.maximum(excess, high)
        return np.nan_to_num(np.maximum(excess, 0.0), nan=np.inf)

    def scale_factors(self, shape: ArrayLike) -> FloatArray:
        """Time-scaling factor s* of each candidate (B,) that makes it touch its limits."""
        shape = np.atleast_2d(np.asarray(shape, dtype=float))
        pk = self._peaks(shape)
        self.evaluations += shape.shape[0]
        return _scale_from_ratios(*_max_ratios(pk, self.limits))

    def evaluate(self, x: ArrayLike) -> Evaluation:
        """Evaluate candidates in the problem's limit mode.

        Args:
            x: optimisation variables (B, m) or (m,): intervals [s] in ``"penalty"`` mode,
                timing shapes in ``"scaled"`` mode.
        """
        x = np.atleast_2d(np.asarray(x, dtype=float))
        if self.limit_mode == "penalty":
            return self.raw(x)
        pk = self._peaks(x)
        self.evaluations += x.shape[0]
        v, a, j = _max_ratios(pk, self.limits)
        s = _scale_from_ratios(v, a, j) * (1.0 + SCALE_MARGIN)
        dt = x * s[:, None]
        # Stretching by s divides velocity by s, acceleration by s^2, jerk by s^3.
        with np.errstate(invalid="ignore"):  # inf / inf: a candidate the spline refused
            ratio = np.maximum.reduce([v / s, a / s**2, j / s**3])
        ratio = np.where(np.isfinite(s), ratio, np.inf)
        # The geometric path does not change with s, nor does its position range.
        return Evaluation(dt, dt.sum(axis=1), ratio, self._position_excess(pk))

    def objective_batch(self, x: ArrayLike) -> FloatArray:
        """Objective of candidates (B,).

        The total time if feasible, else a penalty above any feasible total time in the box
        that grows with the violation.
        """
        ev = self.evaluate(x)
        penalty = self.upper.sum() * self.n_vars * (
            2.0 + np.maximum(ev.ratio - 1.0, 0.0) + ev.position_excess
        )
        out = np.where(ev.feasible, ev.total_time, penalty)
        return np.where(np.isfinite(out), out, np.inf)

    def objective(self, x: ArrayLike) -> float:
        """Objective of one candidate (m,)."""
        return float(self.objective_batch(np.asarray(x, dtype=float)[None, :])[0])

    def feasible(self, x: ArrayLike) -> bool:
        """Whether one candidate (m,) meets every limit, in the problem's limit mode."""
        return bool(self.evaluate(np.asarray(x, dtype=float)[None, :]).feasible[0])

    def constraints(self, dt: ArrayLike) -> FloatArray:
        """Constraint values g(dt) >= 0 of one candidate (3 n_joints + 2 n_joints,), Eq. (3).

        ``1 - peak/limit`` for velocity, acceleration, jerk of every joint, then the position
        margins to the lower and upper joint bounds [rad] (0 where unbounded).
        """
        dt = np.asarray(dt, dtype=float)[None, :]
        pk = self._peaks(dt)
        self.evaluations += 1
        lim = self.limits
        parts = [
            1.0 - pk["velocity"][0] / lim.velocity,
            1.0 - pk["acceleration"][0] / lim.acceleration,
            1.0 - pk["jerk"][0] / lim.jerk,
        ]
        n = lim.n_joints
        lo = lim.position_lower if lim.position_lower is not None else np.full(n, -np.inf)
        hi = lim.position_upper if lim.position_upper is not None else np.full(n, np.inf)
        with np.errstate(invalid="ignore"):  # -inf - -inf: a refused candidate
            parts.append(np.nan_to_num(pk["position_min"][0] - lo, nan=-np.inf, posinf=0.0))
            parts.append(np.nan_to_num(hi - pk["position_max"][0], nan=-np.inf, posinf=0.0))
        # A candidate the spline refused has infinite peaks: a large, finite violation
        # keeps SLSQP's arithmetic finite.
        return np.maximum(np.nan_to_num(np.concatenate(parts), nan=-1e12), -1e12)

    def segment_ratios(self, dt: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Tightest limit of every segment, on the time-scaling scale.

        ``r_i = max_j max(v_ij / V_j, sqrt(a_ij / A_j), cbrt(j_ij / J_j))`` with v_ij, a_ij,
        j_ij the exact peaks of joint j on segment i. Stretching every interval by s divides
        every r_i by s, so ``max_i r_i`` is the time-scaling factor s*.

        Args:
            dt: intervals (B, m) [s].

        Returns:
            r (B, m) [-] and the position excess (B,) [rad] (>= 0; 0 is within range).
        """
        dt = np.atleast_2d(np.asarray(dt, dtype=float))
        pk = self._peaks(dt, per_segment=True)
        self.evaluations += dt.shape[0]
        lim = self.limits
        r = np.maximum.reduce(
            [
                (pk["velocity"] / lim.velocity).max(axis=2),
                np.sqrt((pk["acceleration"] / lim.acceleration).max(axis=2)),
                np.cbrt((pk["jerk"] / lim.jerk).max(axis=2)),
            ]
        )
        return r, self._position_excess(pk)

    def to_intervals(self, x: ArrayLike) -> FloatArray:
        """The intervals dt (m,) [s] a solution x stands for (scaled in ``"scaled"`` mode)."""
        return self.evaluate(np.asarray(x, dtype=float)[None, :]).dt[0]


def eq14_lower_bounds(q_via: ArrayLike, velocity: ArrayLike) -> FloatArray:
    """Eq. (14): lb_i = max_j |q_{i+1,j} - q_{i,j}| / VC_j, the time no joint can beat.

    Args:
        q_via: joint via points (n_via, n_joints) [rad].
        velocity: velocity limits (n_joints,) [rad/s].

    Returns:
        Lower bounds of the intervals (n_via - 1,) [s].
    """
    q = np.asarray(q_via, dtype=float)
    return np.asarray((np.abs(np.diff(q, axis=0)) / np.asarray(velocity, dtype=float)).max(axis=1))


def _max_ratios(
    pk: dict[str, FloatArray], limits: Limits
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Largest peak / limit over joints of velocity, acceleration and jerk, each (B,)."""
    return (
        (pk["velocity"] / limits.velocity).max(axis=1),
        (pk["acceleration"] / limits.acceleration).max(axis=1),
        (pk["jerk"] / limits.jerk).max(axis=1),
    )


def _scale_from_ratios(v: FloatArray, a: FloatArray, j: FloatArray) -> FloatArray:
    """s* = max(v/V, sqrt(a/A), cbrt(j/J)) of each candidate (B,), from `_max_ratios`."""
    s = np.maximum.reduce([v, np.sqrt(a), np.cbrt(j)])
    # A path where nothing moves has s* = 0: any timing is feasible; keep the shape as is.
    return np.where(s > 0, s, 1.0)
