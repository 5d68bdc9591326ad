"""One candidate under kinematic limits alone: `TimingProblem.evaluate` without its overhead.

The harmony searches evaluate one candidate per call. With the compiled spline kernel that
costs microseconds, and the general constraint layer around it (a `SegmentBatch`, one
`Constraint` call per limit, a dozen numpy calls on arrays of six numbers) cost ten times
more. When every constraint is a built-in `VelocityLimit`, `AccelerationLimit`, `JerkLimit`
or a `PositionRange` with finite bounds, `KinematicObjective` computes the same numbers
from the whole-trajectory peaks in a few Python float operations: the same IEEE operations
in the same order as `TimingProblem.evaluate` and `TimingProblem.objective`, so results are
equal bit for bit (``tests/test_kinematic_objective.py`` checks it against the general
path). Anything else (a batch, a custom or torque constraint, a candidate the spline
refuses) goes the general way.

`segment_rows` and `segment_ratios` do the same for tsqp's per-segment rows of a batch
(`TimingProblem.segment_rows` / `segment_ratios`): the same numpy operations on the
evaluator's per-segment peaks, without a `SegmentBatch` and one `Constraint` call per limit.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from hstraj.errors import SplineError
from hstraj.spline.evaluator import PeakEvaluator
from hstraj.spline.peaks import PEAK_KEYS
from hstraj.timing.constraints import (
    AccelerationLimit,
    Constraint,
    JerkLimit,
    PositionRange,
    VelocityLimit,
    root,
)

FloatArray = NDArray[np.float64]

_DERIVATIVES = (VelocityLimit, AccelerationLimit, JerkLimit)
_cbrt = getattr(math, "cbrt", None)  # Python >= 3.11; numpy's cbrt is the same libm call


def _root(x: float, k: int) -> float:
    """`hstraj.timing.constraints.root` on a float (the same correctly rounded roots)."""
    if k == 1:
        return x
    if k == 2:
        return math.sqrt(x)
    if k == 3:
        return _cbrt(x) if _cbrt is not None else float(np.cbrt(x))
    return float(np.asarray(x) ** (1.0 / k))


class KinematicObjective:
    """The evaluation of one candidate when every constraint is a built-in kinematic one.

    Build with `from_constraints`, which returns None when the constraints are not all
    built-in velocity, acceleration, jerk limits and finite position ranges.
    """

    def __init__(
        self,
        evaluator: PeakEvaluator,
        rows: list[int],
        degrees: list[int],
        limits: FloatArray,
        ranges: list[tuple[FloatArray, FloatArray, float]],
        scale_margin: float,
    ) -> None:
        self.evaluator = evaluator
        self.scale_margin = scale_margin  # `hstraj.timing.problem.SCALE_MARGIN`
        # (row of the evaluator's peaks: 2 velocity, 3 acceleration, 4 jerk; degree; limit)
        self._degrees = degrees
        self._limits = [(row, k, lim.tolist()) for row, k, lim in zip(
            rows, degrees, limits, strict=True)]
        self._ranges = [(lo.tolist(), hi.tolist(), tol) for lo, hi, tol in ranges]
        # The same stacked, for batches: limits (c, 1, 1, n); ranges (r, 2, 1, n) as
        # (lower, upper) with signs (-1, 1), so that (ends - range) sign is what is over.
        # Which of the evaluator's per-piece maxima (3, B, K, n) each limit reads; None when
        # they are the three in order (the array itself, no copy).
        self._seg_index = None if rows == [2, 3, 4] else np.array(rows) - 2
        self._limit_stack = np.asarray(limits, dtype=float)[:, None, None, :]
        self._range_stack = np.array([(lo, hi) for lo, hi, _ in ranges], dtype=float)[
            :, :, None, :] if ranges else None
        self._range_sign = np.array([-1.0, 1.0])[:, None, None]
        self._range_tols = [tol for _, _, tol in ranges]

    @classmethod
    def from_constraints(
        cls, evaluator: PeakEvaluator, constraints: Sequence[Constraint], scale_margin: float
    ) -> KinematicObjective | None:
        """The fast path for these constraints, or None if one of them needs the general one."""
        rows, degrees, limits = [], [], []
        ranges: list[tuple[FloatArray, FloatArray, float]] = []
        for c in constraints:
            if type(c) in _DERIVATIVES:  # exactly the built-ins: a subclass may differ
                rows.append(1 + c.homogeneous_degree)  # type: ignore[operator]
                degrees.append(int(c.homogeneous_degree))  # type: ignore[arg-type]
                limits.append(c.limit)  # type: ignore[attr-defined]
            elif type(c) is PositionRange and c.lower is not None and c.upper is not None:
                if not (np.all(np.isfinite(c.lower)) and np.all(np.isfinite(c.upper))):
                    return None
                ranges.append((c.lower, c.upper, float(c.tolerance)))
            else:
                return None
        if not degrees:
            return None
        return cls(evaluator, rows, degrees, np.array(limits), ranges, scale_margin)

    def evaluate(
        self, x: FloatArray, scaled: bool
    ) -> tuple[FloatArray, float, float, float] | None:
        """What `TimingProblem.evaluate` gives for one candidate, or None to go the general way.

        Args:
            x: the optimisation variables (m,) (intervals, or a shape when ``scaled``).
            scaled: stretch the candidate by its time-scaling factor.

        Returns:
            (dt (m,) [s], total time [s], ratio [-], excess [rad]), as the general path's
            Evaluation of a batch of one; None for a candidate the spline refuses (the
            general path gives it infinite peaks).
        """
        if x.ndim != 1:
            return None
        try:  # the evaluator's public batch call (what the general path uses, and counts)
            batch = self.evaluator.peaks_batch(x[None, :])
        except SplineError:
            return None
        peaks = [batch[key][0].tolist() for key in PEAK_KEYS]  # 5 rows of n floats
        # Peak over limit, then the largest over the joints (numpy's division and maximum).
        tops = [max([p / lim for p, lim in zip(peaks[row], limit, strict=True)])
                for row, _, limit in self._limits]
        excess = 0.0
        for lower, upper, tol in self._ranges:
            low = min([a - b for a, b in zip(peaks[0], lower, strict=True)])
            high = min([b - a for a, b in zip(peaks[1], upper, strict=True)])
            gap = -min(low, high) - tol
            excess = gap if gap > excess else excess
        ratio = 0.0
        if not scaled:
            for top in tops:
                ratio = top if top > ratio else ratio
            return x, float(np.add.reduce(x)), ratio, excess
        r = 0.0
        for top, k in zip(tops, self._degrees, strict=True):
            scale = _root(top, k)
            r = scale if scale > r else r
        s = (r if r > 0 else 1.0) * (1.0 + self.scale_margin)
        dt = x * s
        for top, k in zip(tops, self._degrees, strict=True):
            value = top / (s if k == 1 else (s * s if k == 2 else math.pow(s, float(k))))
            ratio = value if value > ratio else ratio
        if not math.isfinite(s):
            ratio = math.inf
        return dt, float(np.add.reduce(dt)), ratio, excess


    def _segment_peaks(self, d: FloatArray) -> tuple[FloatArray, FloatArray] | None:
        """Per-piece peak ratios of a batch d (B, m) and its position excess (B,), or None.

        The ratios are ``peak / limit`` (c, B, K, n) for the c derivative limits in order.
        None (the general path's turn) for a batch the spline refuses (it gives the refused
        rows infinite peaks) or whose excess is not finite (its margins need the general
        path's care with infinities and NaN). The excess is `TimingProblem._excess`'s: the
        least of ``[q_min - lower, upper - q_max]`` is minus the largest of ``[lower -
        q_min, q_max - upper]`` (IEEE subtraction is antisymmetric, so bit for bit).
        """
        try:  # `TimingProblem`'s per-piece peaks, as arrays (no `PeakBatch` dict)
            whole, seg = self.evaluator.stacked_peaks(d)
        except SplineError:
            return None
        ratios = (seg if self._seg_index is None else seg[self._seg_index]) / self._limit_stack
        if self._range_stack is None:
            return ratios, np.zeros(d.shape[0])
        # (lower - q_min, q_max - upper) per range, then the largest over both and the joints
        over = np.maximum.reduce((whole[:2] - self._range_stack) * self._range_sign,
                                 axis=(1, 3))  # (r, B)
        excess = np.maximum(over[0] - self._range_tols[0], 0.0)
        for top, tol in zip(over[1:], self._range_tols[1:], strict=True):
            np.maximum(excess, top - tol, out=excess)
        if not math.isfinite(np.add.reduce(excess)):
            return None
        return ratios, excess

    def segment_rows(self, d: FloatArray) -> tuple[FloatArray, FloatArray] | None:
        """`TimingProblem.segment_rows` of a batch d (B, m) [s], or None for the general path.

        Returns:
            rows (B, R) [-] (per limit, joint and interval: ``(peak / limit) ** (1 / k)``)
            and the excess (B,) [rad].
        """
        got = self._segment_peaks(d)
        if got is None:
            return None
        ratios, excess = got
        # (c, B, K, n) -> (B, c, n, m), rooted per limit, then rows in (limit, joint, interval)
        if self.evaluator.extra_knots:  # the maximum over an interval's pieces, then the root
            per = self.evaluator.per_interval(ratios.transpose(1, 0, 3, 2))
            for i, k in enumerate(self._degrees):
                if k > 1:
                    per[:, i] = root(per[:, i], k)
            return per.reshape(d.shape[0], -1), excess
        for row, k in zip(ratios, self._degrees, strict=True):  # pieces are the intervals
            if k == 2:
                np.sqrt(row, out=row)
            elif k == 3:
                np.cbrt(row, out=row)
            elif k > 3:
                row[...] = root(row, k)
        return ratios.transpose(1, 0, 3, 2).reshape(d.shape[0], -1), excess

    def segment_ratios(self, d: FloatArray) -> tuple[FloatArray, FloatArray] | None:
        """`TimingProblem.segment_ratios` of a batch d (B, m) [s], or None (general path).

        Returns:
            r (B, m) [-] (each segment's tightest ``(peak / limit) ** (1 / k)``) and the
            excess (B,) [rad].
        """
        got = self._segment_peaks(d)
        if got is None:
            return None
        ratios, excess = got
        tops = self.evaluator.per_interval(np.maximum.reduce(ratios, axis=3))  # (c, B, m)
        r = np.zeros(d.shape)
        for top, k in zip(tops, self._degrees, strict=True):
            np.maximum(r, root(top, k), out=r)
        return r, excess
