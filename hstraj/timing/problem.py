"""The minimum-time timing problem of Eq. (1)-(3) and (13)-(14), as functions of the intervals.

`TimingProblem` turns "joint via points + constraints + spline degree" into what a generic
optimizer needs: bounds, an objective, a feasibility predicate and constraint values, each
for one candidate or a batch. The constraints are plug-ins (`hstraj.timing.constraints`);
a `Limits` stands for its built-in velocity, acceleration, jerk and position constraints.
Two ways to handle the limits:

- ``"penalty"`` (the paper's): the variables are the intervals dt themselves; a candidate
  that breaks a limit is penalised so that it ranks below every feasible one.
- ``"scaled"``: the variables give only the *shape* of the timing; every candidate is
  stretched by the time-scaling factor s* (the largest `Constraint.min_scale` over its
  segments) so that it is feasible with its tightest limit touching, and the objective is
  the scaled total time.
  Valid for rest-to-rest boundaries only (stretching time would change a non-zero boundary
  velocity or acceleration), where it is exact.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hstraj.errors import PlanningError, SplineError
from hstraj.spline.endknots import piece_intervals
from hstraj.spline.evaluator import PeakEvaluator
from hstraj.spline.peaks import PeakBatch
from hstraj.timing.constraints import RATIO_TOL, Constraint, SegmentBatch, VelocityLimit, root
from hstraj.timing.kinematic_objective import KinematicObjective
from hstraj.timing.limits import Boundary, Limits

FloatArray = NDArray[np.float64]

LIMIT_MODES = ("scaled", "penalty")
#: Scaled candidates are stretched by s* (1 + SCALE_MARGIN) so that rounding can never put a
#: touching limit above its bound; it costs 1e-10 of relative time.
SCALE_MARGIN = 1e-10

__all__ = [
    "LIMIT_MODES",
    "RATIO_TOL",
    "SCALE_MARGIN",
    "Evaluation",
    "TimingProblem",
    "eq14_lower_bounds",
]


@dataclass(frozen=True)
class Evaluation:
    """A batch of candidates, reduced to what the optimizers need.

    Attributes:
        dt: the intervals actually evaluated (B, m) [s] (scaled in ``"scaled"`` mode).
        total_time: sum of dt (B,) [s].
        ratio: largest peak / limit over joints, segments and the time-scalable constraints
            (B,) [-] (a constraint that is not homogeneous contributes its `min_scale`).
        excess: how far the scale-invariant constraints (the position range) are broken
            (B,), >= 0 ([rad] for the position range); 0 is within them.
    """

    dt: FloatArray
    total_time: FloatArray
    ratio: FloatArray
    excess: FloatArray

    @property
    def feasible(self) -> NDArray[np.bool_]:
        """Candidates within every constraint (B,)."""
        return (self.ratio <= 1.0 + RATIO_TOL) & (self.excess <= 0.0)


class TimingProblem:
    """Minimise T = sum(dt) over the intervals between via points (Eq. 1, 13).

    Args:
        q_via: joint via points (n_via, n_joints) [rad].
        constraints: the constraints to meet, a sequence of `Constraint` (built-in or your
            own), or a `Limits` (its velocity, acceleration, jerk and position range).
        degree: spline degree, 3 (cubic) or 5 (quintic).
        boundary: boundary velocities/accelerations; None for rest to rest.
        limit_mode: ``"scaled"`` or ``"penalty"`` (see the module docstring).
        min_interval: floor on every interval [s], for segments where no joint moves and
            Eq. (14) gives zero (or every segment, without a velocity limit).
        upper: upper bound of each interval (m,) [s], or None for the default (see
            `default_upper_bounds`).
        joint_names: names of the joints (default joint_1 ... joint_n), for the results.
        extra_knots: for a cubic, the form with an extra knot in the first and in the last
            interval, which meets the boundary accelerations (`hstraj.spline.endknots`);
            False is the paper's cubic (knots at the via points only).

    Attributes:
        constraint_list: the constraints, in the order given (a tuple).
        limits: the `Limits` given, else None.
        evaluations: candidates evaluated so far (every entry point counts).
        setup_evaluations: those spent while it was built (the default upper bounds: 2
            candidates rest to rest, up to 120 otherwise, 0 when ``upper`` is given);
            `hstraj.solve` charges them to ``max_evals`` and counts them in the result.
        observer: None, or called as ``observer(dt, total_time, feasible)`` after every
            evaluation with the timings it stands for (B, m) [s], their totals (B,) [s] and
            feasibility (B,) (a benchmark's recorder; the optimizers do not use it).
    """

    def __init__(
        self,
        q_via: ArrayLike,
        constraints: Limits | Sequence[Constraint],
        degree: int = 5,
        boundary: Boundary | None = None,
        *,
        limit_mode: str = "scaled",
        min_interval: float = 1e-3,
        upper: ArrayLike | None = None,
        joint_names: Sequence[str] | None = None,
        extra_knots: bool = False,
    ) -> None:
        self.q_via = np.asarray(q_via, dtype=float)
        if self.q_via.ndim != 2 or self.q_via.shape[0] < 2:
            raise PlanningError(
                f"q_via must have shape (n_via >= 2, n_joints), got {self.q_via.shape}"
            )
        n = self.n_joints = int(self.q_via.shape[1])
        self.limits = constraints if isinstance(constraints, Limits) else None
        self.constraint_list = _checked_constraints(constraints, n)
        names = tuple(joint_names) if joint_names is not None else tuple(
            f"joint_{j + 1}" for j in range(n)
        )
        if len(names) != n:
            raise PlanningError(f"{len(names)} joint names for {n} joints")
        self.joint_names = names
        if limit_mode not in LIMIT_MODES:
            raise PlanningError(f"limit_mode must be one of {LIMIT_MODES}, got {limit_mode!r}")
        # Rest is judged by what the spline form honours (the paper's cubic: the end
        # velocities; it refuses non-zero end accelerations).
        self.evaluator = PeakEvaluator(self.q_via, degree, boundary, extra_knots=extra_knots)
        # One candidate under built-in kinematic limits: the same numbers, without the
        # general constraint layer's overhead (None: always the general path).
        self._single = KinematicObjective.from_constraints(
            self.evaluator, self.constraint_list, SCALE_MARGIN
        )
        self.rest_to_rest = self.evaluator.rest_to_rest
        if not self.rest_to_rest and limit_mode == "scaled":
            raise PlanningError(
                "limit_mode='scaled' needs rest-to-rest boundaries (time scaling would change "
                "a non-zero boundary velocity or acceleration); use limit_mode='penalty'"
            )
        if not (np.isfinite(min_interval) and min_interval > 0):
            raise PlanningError(f"min_interval must be > 0, got {min_interval}")
        self.degree = degree
        self.boundary = boundary
        self.limit_mode = limit_mode
        self.extra_knots = self.evaluator.extra_knots
        self._n_pieces = self.q_via.shape[0] + 1 if self.extra_knots else self.q_via.shape[0] - 1
        self.n_vars = self.q_via.shape[0] - 1
        # Time-scalable constraints set s*; scale-invariant ones (degree 0) are checked apart.
        self._scalable = [c for c in self.constraint_list if c.homogeneous_degree != 0]
        self._invariant = [c for c in self.constraint_list if c.homogeneous_degree == 0]
        velocity = [c.limit for c in self.constraint_list if isinstance(c, VelocityLimit)]
        eq14 = (
            eq14_lower_bounds(self.q_via, np.min(velocity, axis=0))
            if velocity else np.zeros(self.n_vars)
        )
        self.lower = np.maximum(eq14, min_interval)
        self.evaluations = 0  # before the default upper bounds, which evaluate candidates
        self.observer: Callable[[FloatArray, FloatArray, NDArray[np.bool_]], None] | None = None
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
        self.setup_evaluations = int(self.evaluations)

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
        if self.rest_to_rest:
            r = self.segment_ratios(shape[None, :])[0].max()
            return shape * (r if r > 0 else 1.0)
        dt = shape.copy()
        for _ in range(60):
            if self.evaluate(dt[None, :], scaled=False).feasible[0]:
                return dt
            dt *= 2.0
        return np.full_like(shape, np.inf)

    @property
    def bounds(self) -> FloatArray:
        """Box of the optimisation variables (m, 2) [s]."""
        return np.column_stack([self.lower, self.upper])

    # -- evaluation ------------------------------------------------------------------------
    def _peaks_batch(self, dt: FloatArray, per_segment: bool) -> PeakBatch:
        """The evaluator's peaks, per polynomial piece (the end-knot cubic has m + 2)."""
        if self.extra_knots:
            return self.evaluator.peaks_batch(dt, per_segment=per_segment, per_piece=True)
        return self.evaluator.peaks_batch(dt, per_segment=per_segment)

    def _peaks(self, dt: FloatArray, per_segment: bool) -> dict[str, FloatArray]:
        """Exact peaks of candidates dt (B, m), see `SegmentBatch.peaks`.

        A candidate the spline refuses (an ill-conditioned system, overflowing peaks) gets
        infinite peaks, so it ranks as infeasible instead of ending the whole run.
        """
        try:
            return dict(self._peaks_batch(dt, per_segment))
        except SplineError:
            pass
        n, m, bsz = self.n_joints, self._n_pieces, dt.shape[0]
        shape = (bsz, m, n) if per_segment else (bsz, n)
        out = {
            "position_min": np.full((bsz, n), -np.inf),
            "position_max": np.full((bsz, n), np.inf),
        }
        for key in ("velocity", "acceleration", "jerk"):
            out[key] = np.full(shape, np.inf)
        for b, row in enumerate(dt):
            try:
                pk = self._peaks_batch(row[None, :], per_segment)
            except SplineError:
                continue
            for key, value in pk.items():
                out[key][b] = value[0]
        return out

    def _coefficients(self, dt: FloatArray) -> FloatArray:
        """Segment coefficients (p + 1, n, B, m); NaN for candidates the spline refuses."""
        try:
            return self.evaluator.coefficients(dt)
        except SplineError:
            pass
        out = np.full((self.degree + 1, self.n_joints, dt.shape[0], self._n_pieces), np.nan)
        for b, row in enumerate(dt):
            try:
                out[:, :, b : b + 1] = self.evaluator.coefficients(row[None, :])
            except SplineError:
                continue
        return out

    def segments(self, dt: ArrayLike) -> SegmentBatch:
        """The spline segments of candidates dt (B, m) [s], as the constraints see them.

        Not counted in `evaluations` (the entry points that evaluate constraints count).
        """
        d = np.atleast_2d(np.asarray(dt, dtype=float))
        if d.ndim != 2 or d.shape[1] != self.n_vars:
            raise PlanningError(f"candidates must have shape (B, {self.n_vars}), got {d.shape}")
        # The constraints see polynomial pieces: the intervals, or for the end-knot cubic its
        # m + 2 pieces, whose per-piece results `_assess` folds back onto the intervals.
        pieces = piece_intervals(d) if self.extra_knots else d
        return SegmentBatch(
            pieces, self.degree, self.n_joints,
            peaks=lambda per_segment: self._peaks(d, per_segment),
            coefficients=lambda: self._coefficients(d),
        )

    def _assess(
        self, dt: FloatArray, *, per_segment: bool, raw: bool
    ) -> tuple[FloatArray, list[tuple[int | None, FloatArray]], FloatArray]:
        """Stretch r per segment (B, m) (or (B, 1) overall), top values, excess (B,).

        The top value (B,) of a homogeneous constraint of degree k is its largest ratio; of
        one that is not, its largest `min_scale` (its largest ratio with ``raw``). With
        ``per_segment`` (tsqp's r) the homogeneous constraints give no top values; without,
        they read whole-trajectory peaks, which is cheaper, and r is the overall stretch.
        """
        seg = self.segments(dt)
        bsz = seg.batch_size
        r = np.zeros((bsz, self.n_vars if per_segment else 1))
        tops: list[tuple[int | None, FloatArray]] = []
        for c in self._scalable:
            k = c.homogeneous_degree
            if k and per_segment:  # closed form, the scaling law: v / s, a / s^2, j / s^3
                # (tsqp: no top values needed); the end-knot cubic's pieces -> its intervals
                scale = root(self.evaluator.per_interval(c.ratios(seg).max(axis=2)), k)
            elif k:
                top = c.max_ratios(seg).max(axis=1)
                scale = root(top, k)[:, None]
                tops.append((k, top))
            else:
                scale = self.evaluator.per_interval(c.min_scale(seg))
                top = c.max_ratios(seg).max(axis=1) if raw else scale.max(axis=1)
                tops.append((1 if raw else None, top))
                if not per_segment:
                    scale = scale.max(axis=1, keepdims=True)
            np.maximum(r, scale, out=r)
        return r, tops, self._excess(seg)

    def _excess(self, seg: SegmentBatch) -> FloatArray:
        """How far the candidates are outside the scale-invariant constraints (B,), >= 0."""
        excess = np.zeros(seg.batch_size)
        for c in self._invariant:
            np.maximum(excess, -c.margins(seg).min(axis=1) - c.tolerance, out=excess)
        np.maximum(excess, 0.0, out=excess)
        excess[np.isnan(excess)] = np.inf  # a constraint that cannot tell: broken
        return excess

    def evaluate(self, x: ArrayLike, *, scaled: bool | None = None) -> Evaluation:
        """Evaluate candidates in the problem's limit mode.

        Args:
            x: optimisation variables (B, m) or (m,): intervals [s] in ``"penalty"`` mode,
                timing shapes in ``"scaled"`` mode.
            scaled: override the limit mode (False: take the intervals as they are).
        """
        x = np.asarray(x, dtype=float)
        scaled = self.limit_mode == "scaled" if scaled is None else scaled
        one = self._single.evaluate(x, scaled) if self._single and x.ndim == 1 else None
        if one is not None:
            self.evaluations += 1
            return self._observed(Evaluation(
                one[0][None, :], np.array([one[1]]), np.array([one[2]]), np.array([one[3]])
            ))
        x = np.atleast_2d(x)
        r, tops, excess = self._assess(x, per_segment=False, raw=not scaled)
        self.evaluations += x.shape[0]
        if not scaled:
            ratio = np.zeros(x.shape[0])
            for _, top in tops:
                np.maximum(ratio, top, out=ratio)
            return self._observed(Evaluation(x, x.sum(axis=1), ratio, excess))
        s = r.max(axis=1)
        # A path where nothing moves has s* = 0: any timing is feasible; keep the shape as is.
        s = np.where(s > 0, s, 1.0) * (1.0 + SCALE_MARGIN)
        dt = x * s[:, None]
        ratio = np.zeros(x.shape[0])
        with np.errstate(invalid="ignore"):  # inf / inf: a candidate the spline refused
            for k, top in tops:
                np.maximum(ratio, top / s**k if k else top / s, out=ratio)
        ratio = np.where(np.isfinite(s), ratio, np.inf)
        # The geometric path does not change with s, nor does its position range.
        return self._observed(Evaluation(dt, dt.sum(axis=1), ratio, excess))

    def _observed(self, ev: Evaluation) -> Evaluation:
        if self.observer is not None:
            self.observer(ev.dt, ev.total_time, ev.feasible)
        return ev

    @property
    def penalty_floor(self) -> float:
        """The least objective value of an infeasible candidate (hstraj's penalty).

        Every feasible total time in the box is below it (<= sum(upper), half of it at most),
        so in ``"penalty"`` mode ``objective(x) < penalty_floor`` exactly when x is feasible.
        """
        return float(self.upper.sum() * self.n_vars * 2.0)  # `objective` at no violation

    def objective(self, x: ArrayLike) -> float | FloatArray:
        """Objective of one candidate (m,) (a float) or of a batch (B, m) (an array (B,)).

        The total time if feasible, else a penalty above any feasible total time in the box
        (at least `penalty_floor`) that grows with the violation.
        """
        arr = np.asarray(x, dtype=float)
        one = self._single.evaluate(arr, self.limit_mode == "scaled") if (
            self._single and arr.ndim == 1) else None
        if one is not None:  # as below, on floats
            self.evaluations += 1
            dt, total, ratio, excess = one
            feasible = ratio <= 1.0 + RATIO_TOL and excess <= 0.0
            if self.observer is not None:
                self.observer(dt[None, :], np.array([total]), np.array([feasible]))
            if feasible:
                value = total
            else:
                value = float(self.upper.sum() * self.n_vars * (
                    2.0 + max(ratio - 1.0, 0.0) + excess))
            return value if math.isfinite(value) else math.inf
        ev = self.evaluate(arr)
        # (sum(upper) n) (2 + violation) >= penalty_floor, rounding included.
        penalty = self.upper.sum() * self.n_vars * (
            2.0 + np.maximum(ev.ratio - 1.0, 0.0) + ev.excess
        )
        out = np.where(ev.feasible, ev.total_time, penalty)
        out = np.where(np.isfinite(out), out, np.inf)
        return float(out[0]) if arr.ndim == 1 else out

    def feasible(self, x: ArrayLike) -> bool | NDArray[np.bool_]:
        """Whether candidates meet every constraint, in the problem's limit mode.

        A bool for one candidate (m,), an array (B,) for a batch (B, m).
        """
        arr = np.asarray(x, dtype=float)
        ok = self.evaluate(arr).feasible
        return bool(ok[0]) if arr.ndim == 1 else ok

    def constraints(self, dt: ArrayLike) -> FloatArray:
        """Constraint values g(dt) >= 0 of one candidate (m,), Eq. (3), for SLSQP.

        Every constraint's `Constraint.margins`, in order: for the built-ins ``1 -
        peak/limit`` of velocity, acceleration and jerk per joint, then the position margins
        to the lower and upper joint bounds [rad] (0 where unbounded).
        """
        seg = self.segments(np.asarray(dt, dtype=float)[None, :])
        self.evaluations += 1
        margins = [c.margins(seg)[0] for c in self.constraint_list]
        if self.observer is not None:
            ok = all(bool(g.min() >= -c.tolerance) for g, c in zip(margins, self.constraint_list,
                                                                  strict=True))
            self.observer(seg.dt, seg.dt.sum(axis=1), np.array([ok]))
        g = np.concatenate(margins)
        # A candidate the spline refused has infinite peaks: a large, finite violation
        # keeps SLSQP's arithmetic finite.
        return np.maximum(np.nan_to_num(g, nan=-1e12), -1e12)

    def segment_ratios(self, dt: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Tightest constraint of every segment, on the time-scaling scale.

        ``r_i`` is the largest `Constraint.min_scale` of segment i; for the built-ins
        ``max_j max(v_ij / V_j, sqrt(a_ij / A_j), cbrt(j_ij / J_j))``. Stretching every
        interval by s divides every r_i by s, so ``max_i r_i`` is the time-scaling factor s*.

        Args:
            dt: intervals (B, m) [s].

        Returns:
            r (B, m) [-] and the excess of the scale-invariant constraints (B,) (>= 0; 0 is
            within them; [rad] for the position range).
        """
        d = np.atleast_2d(np.asarray(dt, dtype=float))
        fast = self._single.segment_ratios(d) if self._single is not None else None
        if fast is not None:  # built-in kinematic limits: the same numbers, less overhead
            r, excess = fast
        else:
            r, _, excess = self._assess(d, per_segment=True, raw=False)
        self._observe_stretch(d, r, excess)
        return r, excess

    def segment_rows(self, dt: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """The rows of `segment_ratios` before their maximum: per constraint, joint, interval.

        A homogeneous constraint of degree k gives one row per (joint, interval), ``ratio **
        (1 / k)``; one that is not, one row per interval (its `min_scale`). So
        ``rows.max(axis=1) == segment_ratios(dt)[0].max(axis=1)``; but each row is smooth
        where the per-segment maximum is not (two joints trading a segment's tightest
        limit), which tsqp's SLSQP needs to converge.

        Args:
            dt: intervals (B, m) [s].

        Returns:
            rows (B, R) [-] and the excess of the scale-invariant constraints (B,).
        """
        d = np.atleast_2d(np.asarray(dt, dtype=float))
        fast = self._single.segment_rows(d) if self._single is not None else None
        if fast is not None:  # built-in kinematic limits: the same numbers, less overhead
            self._observe_stretch(d, fast[0], fast[1])
            return fast
        seg = self.segments(d)
        rows = []
        for c in self._scalable:
            k = c.homogeneous_degree
            if k:  # (B, pieces, joints) -> (B, joints, intervals)
                per = self.evaluator.per_interval(c.ratios(seg).transpose(0, 2, 1))
                rows.append(root(per, k).reshape(d.shape[0], -1))
            else:
                rows.append(self.evaluator.per_interval(c.min_scale(seg)))
        out = np.concatenate(rows, axis=1) if rows else np.zeros((d.shape[0], 0))
        excess = self._excess(seg)
        self._observe_stretch(d, out, excess)
        return out, excess

    def _observe_stretch(self, d: FloatArray, ratios: FloatArray, excess: FloatArray) -> None:
        """Count a batch whose ratios (B, k) stretch it by their maximum; tell the observer."""
        self.evaluations += d.shape[0]
        if self.observer is not None:  # the maximum only for it (tsqp calls this in its loop)
            worst = ratios.max(axis=1, initial=0.0)
            if self.rest_to_rest:
                # Stretching by s* = max_i r_i makes any candidate feasible with its
                # tightest limit touching (the "scaled" reading, as `evaluate` gives it).
                s = np.where(worst > 0, worst, 1.0) * (1.0 + SCALE_MARGIN)
                self.observer(d * s[:, None], d.sum(axis=1) * s, excess <= 0.0)
            else:
                self.observer(d, d.sum(axis=1), (worst <= 1.0 + RATIO_TOL) & (excess <= 0.0))

    def to_intervals(self, x: ArrayLike) -> FloatArray:
        """The intervals dt (m,) [s] a solution x stands for (scaled in ``"scaled"`` mode).

        One evaluation in ``"scaled"`` mode (the scale factor); none in ``"penalty"`` mode,
        where x already is the intervals.
        """
        if self.limit_mode != "scaled":
            return np.array(x, dtype=float).reshape(-1)
        return self.evaluate(np.asarray(x, dtype=float)[None, :]).dt[0]


def _checked_constraints(
    constraints: Limits | Sequence[Constraint], n_joints: int
) -> tuple[Constraint, ...]:
    """The constraint list, checked: Constraint instances, for n_joints, distinct names."""
    if isinstance(constraints, Limits):
        if constraints.n_joints != n_joints:
            raise PlanningError(
                f"q_via has {n_joints} joints but the limits have {constraints.n_joints}"
            )
        items: tuple[Constraint, ...] = tuple(constraints.constraints())
    else:
        if isinstance(constraints, Constraint):
            constraints = [constraints]
        try:
            items = tuple(constraints)
        except TypeError:
            raise PlanningError(
                "constraints must be a Limits or a list of hstraj Constraint objects, got "
                f"{type(constraints).__name__}"
            ) from None
    if not items:
        raise PlanningError("a timing problem needs at least one constraint")
    for c in items:
        if not isinstance(c, Constraint):
            raise PlanningError(
                f"constraints must be hstraj.Constraint objects, got {type(c).__name__}"
            )
        if c.homogeneous_degree is not None and (
            isinstance(c.homogeneous_degree, bool)
            or not isinstance(c.homogeneous_degree, int)
            or c.homogeneous_degree < 0
        ):
            raise PlanningError(
                f"constraint {c.name!r}: homogeneous_degree must be an integer >= 0 or None, "
                f"got {c.homogeneous_degree!r}"
            )
        c.check_joints(n_joints)
    names = [c.name for c in items]
    repeated = sorted({x for x in names if names.count(x) > 1})
    if repeated:
        raise PlanningError(f"constraint names must be distinct; repeated: {repeated}")
    return items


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
