"""The feasibility verdict on a final timing: one function, used by the planner and the benchmarks.

`verdict` takes the constraints and the segments of one timing and checks every constraint
exactly (peaks are exact, not sampled). The segments are those of the trajectory itself (the
piecewise polynomial that `Trajectory` evaluates and exports, `spline_segments`), so the
verdict holds for what is exported; several forms may be given, and then the worst of each
ratio counts. `check_timing` builds the trajectory of a timing and returns the verdict.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hstraj.spline.evaluator import PeakEvaluator
from hstraj.spline.kernels import _finite_or_raise, _peaks_from_coefficients
from hstraj.spline.piecewise import PiecewisePolynomial, interpolate
from hstraj.timing.constraints import Constraint, SegmentBatch, root
from hstraj.timing.limits import Boundary, Limits

FloatArray = NDArray[np.float64]

__all__ = ["Verdict", "check_timing", "evaluator_segments", "spline_segments", "verdict"]


@dataclass(frozen=True)
class Verdict:
    """Whether one timing meets every constraint, and by how much.

    Attributes:
        feasible: True when every constraint's margins are >= -its tolerance.
        ratios: per constraint name, the worst peak / limit per joint over the segments
            and forms (n_joints,) [-].
        scale: s*, the stretch that puts the timing onto its time-scalable constraints
            (the largest `Constraint.min_scale`) [-]; exact for rest-to-rest splines only.
        position_range: exact min and max position of every joint (n_joints, 2) [rad].
        violated: names of the constraints that are not met.
    """

    feasible: bool
    ratios: dict[str, FloatArray]
    scale: float
    position_range: FloatArray
    violated: tuple[str, ...]

    @property
    def max_ratio(self) -> float:
        """The largest ratio over every constraint and joint [-]."""
        return max((float(np.max(r)) for r in self.ratios.values()), default=0.0)


def verdict(
    constraints: Sequence[Constraint] | Limits, forms: SegmentBatch | Sequence[SegmentBatch]
) -> Verdict:
    """Check one timing exactly against every constraint.

    Args:
        constraints: the constraints (or a `Limits`, for its built-in ones).
        forms: the segments of the timing (batch size 1), in one or more spline forms; the
            worst of the forms counts.

    Returns:
        The `Verdict`.
    """
    items = constraints.constraints() if isinstance(constraints, Limits) else list(constraints)
    segs = [forms] if isinstance(forms, SegmentBatch) else list(forms)
    ratios: dict[str, FloatArray] = {}
    violated = []
    scale = 0.0
    for c in items:
        worst = np.max([c.max_ratios(seg)[0] for seg in segs], axis=0)
        ratios[c.name] = worst
        margin = min(float(np.min(c.margins(seg))) for seg in segs)
        if not margin >= -c.tolerance:  # False for NaN
            violated.append(c.name)
        k = c.homogeneous_degree
        if k:
            scale = max(scale, float(root(np.max(worst), k)))
        elif k is None:
            scale = max(scale, max(float(np.max(c.min_scale(seg))) for seg in segs))
    lo = np.min([seg.peaks()["position_min"][0] for seg in segs], axis=0)
    hi = np.max([seg.peaks()["position_max"][0] for seg in segs], axis=0)
    finite = all(np.all(np.isfinite(seg.dt)) for seg in segs)
    return Verdict(
        feasible=finite and not violated,
        ratios=ratios,
        scale=scale,
        position_range=np.column_stack([lo, hi]),
        violated=tuple(violated),
    )


def spline_segments(spline: PiecewisePolynomial) -> SegmentBatch:
    """The segments of a built trajectory (`hstraj.spline.piecewise.interpolate`), batch 1."""
    cp = np.ascontiguousarray(spline.coefficients.transpose(0, 2, 1)[:, :, None, :])
    dt = spline.intervals[None, :]
    ends = None  # the via points are the segment ends when every breakpoint is one
    if spline.via_times.size == spline.breakpoints.size:
        ends = (spline.via_points.min(axis=0), spline.via_points.max(axis=0))

    def peaks(per_segment: bool) -> dict[str, FloatArray]:
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            out = _peaks_from_coefficients(cp, dt, True, ends)
        _finite_or_raise(out, batched=False)
        pmin, pmax, vel, acc, jerk = out
        result = {"position_min": pmin.T.copy(), "position_max": pmax.T.copy()}
        for key, arr in zip(("velocity", "acceleration", "jerk"), (vel, acc, jerk), strict=True):
            seg = np.ascontiguousarray(arr.transpose(1, 2, 0))  # (1, m, n)
            result[key] = seg if per_segment else seg.max(axis=1)
        return result

    return SegmentBatch(dt, spline.degree, spline.n_joints, peaks=peaks, coefficients=lambda: cp)


def evaluator_segments(evaluator: PeakEvaluator, dt: ArrayLike) -> SegmentBatch:
    """The segments of timings dt (B, m) [s] in the Hermite form of a `PeakEvaluator`."""
    d = np.atleast_2d(np.asarray(dt, dtype=float))
    return SegmentBatch(
        d, evaluator.degree, evaluator.n_joints,
        peaks=lambda per_segment: dict(evaluator.peaks_batch(d, per_segment=per_segment)),
        coefficients=lambda: evaluator.coefficients(d),
    )


def check_timing(
    q_via: ArrayLike,
    dt: ArrayLike,
    degree: int,
    constraints: Sequence[Constraint] | Limits,
    boundary: Boundary | None = None,
) -> Verdict:
    """The verdict on one timing, on the trajectory built afresh.

    Args:
        q_via: joint via points (n_via, n_joints) [rad].
        dt: interval durations (n_via - 1,) [s].
        degree: 3 or 5.
        constraints: the constraints to meet (or a `Limits`).
        boundary: boundary velocities/accelerations; None for rest to rest.

    Raises:
        SplineError: the spline cannot be built from this timing.
    """
    spline = interpolate(q_via, np.asarray(dt, dtype=float), degree, boundary)
    return verdict(constraints, spline_segments(spline))
