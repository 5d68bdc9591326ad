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
