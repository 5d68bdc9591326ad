"""Peaks of a joint trajectory and their ratios to the kinematic limits (Eq. 14).

:class:`Peaks` holds the exact extremes of one trajectory, :class:`PeakBatch` those of a batch
of candidates; :func:`peak_ratios`, :func:`position_excess` and :func:`time_scale` compare them
with :class:`~hstraj.timing.limits.Limits`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hstraj.errors import SplineError
from hstraj.timing.constraints import PositionRange, SegmentBatch, root
from hstraj.timing.limits import Limits

FloatArray = NDArray[np.float64]

PEAK_KEYS = ("position_min", "position_max", "velocity", "acceleration", "jerk")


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

    ``stacked``, when the evaluator sets it, holds the arrays the values are views of: the
    whole-trajectory peaks (5, B, n) in `PEAK_KEYS` order and the per-piece velocity,
    acceleration and jerk maxima (3, B, K, n) (per-segment calls on pieces only), so that a
    caller can reduce over all of them in one numpy call.
    """

    def __init__(self, arrays: Mapping[str, FloatArray], *, rest_to_rest: bool) -> None:
        super().__init__(arrays)
        self.rest_to_rest = bool(rest_to_rest)
        self.stacked: tuple[FloatArray, FloatArray | None] | None = None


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


def _segments(peaks: PeaksLike, limits: Limits) -> tuple[SegmentBatch, bool]:
    """Whole-trajectory peaks as a one-segment `SegmentBatch`, for the constraint objects.

    Returns the batch and whether the peaks were of one trajectory ((n,) arrays).
    """
    arrays = {key: _peak_array(peaks, key) for key in PEAK_KEYS}
    for key, arr in arrays.items():
        _limit_check(arr, limits, key)
    single = arrays["velocity"].ndim == 1
    whole = {k: np.atleast_2d(v) for k, v in arrays.items()}  # (B, n)
    per_segment = {
        k: (v[:, None, :] if k in ("velocity", "acceleration", "jerk") else v)
        for k, v in whole.items()
    }
    bsz = whole["velocity"].shape[0]

    def no_coefficients() -> FloatArray:
        raise SplineError("peaks alone cannot be evaluated between their extremes")

    seg = SegmentBatch(
        np.ones((bsz, 1)), 0, limits.n_joints,
        peaks=lambda by_segment: per_segment if by_segment else whole,
        coefficients=no_coefficients,
    )
    return seg, single


def peak_ratios(peaks: PeaksLike, limits: Limits) -> dict[str, FloatArray]:
    """Peak over limit, per joint, for each time-scalable constraint of the limits.

    Args:
        peaks: a :class:`Peaks` ((n_joints,) arrays) or a batch dict ((B, n_joints) arrays).
        limits: the joint limits.

    Returns:
        dict with keys ``velocity``, ``acceleration``, ``jerk`` (the constraints' names),
        each shaped like the peaks [-].
    """
    seg, single = _segments(peaks, limits)
    out = {}
    for c in limits.constraints():
        if c.homogeneous_degree:
            r = c.max_ratios(seg)
            out[c.name] = r[0] if single else r
    return out


def position_excess(peaks: PeaksLike, limits: Limits) -> FloatArray:
    """How far the exact position range leaves the joint range [rad].

    ``max(lower - position_min, position_max - upper, 0)`` per joint (from the margins of
    the `PositionRange` constraint); zero where the range fits or the limit is None. Time
    scaling does not change it (the path is the same).

    Args:
        peaks: a :class:`Peaks` or a batch dict.
        limits: the joint limits (``position_lower`` / ``position_upper`` may be None).

    Returns:
        (n_joints,) or (B, n_joints) [rad], >= 0.
    """
    seg, single = _segments(peaks, limits)
    n = limits.n_joints
    excess = np.zeros((seg.batch_size, n))
    for c in limits.constraints():
        if isinstance(c, PositionRange):
            g = c.margins(seg)  # (B, 2n): lower margins, then upper margins [rad]
            excess = np.maximum(excess, np.maximum(-g[:, :n], -g[:, n:]))
    return excess[0] if single else excess


def time_scale(
    peaks: PeaksLike, limits: Limits, *, rest_to_rest: bool | None = None
) -> float | FloatArray:
    """Factor ``s*`` that makes a rest-to-rest trajectory exactly feasible, limits touching.

    Stretching every interval by ``s`` turns ``q(t)`` into ``q(t / s)`` when the boundary
    velocities and accelerations are zero, so velocity divides by ``s``, acceleration by
    ``s^2`` and jerk by ``s^3``; hence
    ``s* = max(max_j v_j/V_j, sqrt(max_j a_j/A_j), cbrt(max_j j_j/J_j))`` (the largest
    `Constraint.min_scale` of the limits' constraints), and the spline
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
    seg, single = _segments(peaks, limits)
    s = np.zeros(seg.batch_size)
    for c in limits.constraints():
        k = c.homogeneous_degree
        if k:  # the closed form of each constraint's Constraint.min_scale
            np.maximum(s, root(c.max_ratios(seg).max(axis=1), k), out=s)
    return float(s[0]) if single else s
