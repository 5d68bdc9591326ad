"""`PeakEvaluator`: exact peaks of the spline through fixed via points, for many timings.

The optimizers' inner loop: the Hermite solve (:mod:`hstraj.spline.hermite`) and the peak
kernels (:mod:`hstraj.spline.kernels`), batched over candidates and chunked so that the
temporaries stay cache-sized.
"""

from __future__ import annotations

from typing import cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hstraj.errors import SplineError
from hstraj.spline.endknots import EndKnotCubic
from hstraj.spline.hermite import (
    _boundary_arrays,
    _check_degree,
    _check_dt,
    _check_q_via,
    _Hermite,
)
from hstraj.spline.kernels import _finite_or_raise, _peaks_from_coefficients
from hstraj.spline.peaks import PEAK_KEYS, PeakBatch, Peaks
from hstraj.timing.limits import Boundary

FloatArray = NDArray[np.float64]

# Segments (joints x intervals x candidates) per chunk of a batch: keeps temporaries small.
_CHUNK_SEGMENTS = 4096


class PeakEvaluator:
    """Exact peaks of the spline through fixed via points, for many interval vectors.

    Args:
        q_via: joint via points (n_via, n_joints) [rad], n_via >= 2.
        degree: 3 (cubic) or 5 (quintic).
        boundary: start/end velocity and acceleration; None is rest to rest. The paper's
            cubic meets the velocities only and refuses non-zero accelerations.
        extra_knots: for a cubic, the form with one extra knot in the first and one in the
            last interval, which meets the end accelerations too
            (:mod:`hstraj.spline.endknots`); per-segment peaks are then per via interval.

    Raises:
        SplineError: bad shapes, non-finite values, unsupported degree.
    """

    def __init__(
        self,
        q_via: ArrayLike,
        degree: int = 5,
        boundary: Boundary | None = None,
        *,
        extra_knots: bool = False,
    ) -> None:
        self.degree = _check_degree(degree)
        self.q_via = _check_q_via(q_via)
        self.q_via.setflags(write=False)
        self.extra_knots = bool(extra_knots) and self.degree == 3
        v0, v1, a0, a1, rest = _boundary_arrays(
            boundary, self.q_via.shape[1], self.degree, self.extra_knots
        )
        self.rest_to_rest = rest
        self._hermite: _Hermite | EndKnotCubic
        if self.extra_knots:
            self._hermite = EndKnotCubic(self.q_via, v0, v1, a0, a1)
        else:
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
        self, dt: FloatArray, batched: bool, per_segment: bool = False, per_piece: bool = False
    ) -> FloatArray | tuple[FloatArray, ...]:
        # Divisions by zero and overflow are expected (roots that do not exist go to NaN or
        # inf and are clipped away; overflowing peaks are caught below).
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            return self._evaluate_quietly(dt, batched, per_segment, per_piece)

    def _ends(self, bsz: int) -> tuple[FloatArray, FloatArray]:
        """Position minimum and maximum over the via points, (n * B,) (joint-major) [rad].

        Not to be written to (the kernels copy them).
        """
        if bsz == 1:
            return self._via_min, self._via_max
        return np.repeat(self._via_min, bsz), np.repeat(self._via_max, bsz)

    def _evaluate_quietly(
        self, dt: FloatArray, batched: bool, per_segment: bool, per_piece: bool
    ) -> FloatArray | tuple[FloatArray, ...]:
        out: FloatArray | tuple[FloatArray, ...]
        if dt.shape[0] <= self._chunk:
            out = self._peaks_of(dt, batched, per_segment, per_piece)
        else:
            parts = []
            for start in range(0, dt.shape[0], self._chunk):
                part = dt[start : start + self._chunk]
                try:
                    parts.append(self._peaks_of(part, batched, per_segment, per_piece))
                except SplineError as exc:
                    if batched:  # re-raise with row numbers of the whole batch
                        self._hermite.coefficients(dt, batched)
                    raise exc
            if per_segment:
                out = tuple(np.concatenate(p, axis=1) for p in zip(*parts, strict=True))
            else:
                out = np.concatenate(parts, axis=2)
        _finite_or_raise(out, batched)
        return out

    def pieces(self, dt: ArrayLike) -> FloatArray:
        """Durations of the polynomial pieces of a batch (B, K) [s].

        ``dt`` itself (K = n_via - 1), except for the end-knot cubic, whose first and last
        intervals are two pieces each (K = n_via + 1, :mod:`hstraj.spline.endknots`).
        """
        arr = _check_dt(dt, self._hermite.m, batched=True)
        if isinstance(self._hermite, EndKnotCubic):
            return self._hermite.pieces(arr)
        return arr

    def per_interval(self, per_piece: FloatArray) -> FloatArray:
        """Maxima over each via interval's pieces, along the last axis: (..., K) -> (..., m)."""
        if isinstance(self._hermite, EndKnotCubic):
            return self._hermite.per_interval(per_piece)
        return per_piece

    def coefficients(self, dt: ArrayLike) -> FloatArray:
        """Normalized piece coefficients of a batch, for evaluating the spline anywhere.

        Args:
            dt: interval durations (B, n_via - 1) [s].

        Returns:
            (p + 1, n_joints, B, K): ``q_j(x_i + u h_i) = sum_k c[k, j, b, i] u^k`` for u in
            [0, 1] [rad], on the pieces of `pieces` (the intervals, but for the end-knot
            cubic).

        Raises:
            SplineError: bad dt, or ill-conditioned rows.
        """
        arr = _check_dt(dt, self._hermite.m, batched=True)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            return self._hermite.coefficients(arr, True)

    def _peaks_of(
        self, dt: FloatArray, batched: bool, per_segment: bool, per_piece: bool = False
    ) -> FloatArray | tuple[FloatArray, ...]:
        """Peaks of one chunk (call with numpy warnings off), as `_peaks_from_coefficients`."""
        cp = self._hermite.coefficients(dt, batched)
        if not isinstance(self._hermite, EndKnotCubic):
            return _peaks_from_coefficients(cp, dt, per_segment, self._ends(dt.shape[0]))
        out = _peaks_from_coefficients(
            cp, self._hermite.pieces(dt), per_segment, self._ends(dt.shape[0])
        )
        if not per_segment or per_piece:
            return out
        # (n, B, K) maxima per piece -> per via interval, the shape the optimizers expect
        return (*out[:2], *(self._hermite.per_interval(a) for a in out[2:]))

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
            if self.extra_knots:
                out = cast(FloatArray, self._peaks_of(arr, False, False))
            else:
                cp = self._hermite.coefficients(arr, False)
                out = _peaks_from_coefficients(cp, arr, False, (self._via_min, self._via_max))
        _finite_or_raise(out, False)
        return Peaks._trusted(out[:, :, 0], self.rest_to_rest)

    def peaks_batch(
        self, dt: ArrayLike, *, per_segment: bool = False, per_piece: bool = False
    ) -> PeakBatch:
        """Exact peaks of a batch of candidates.

        Args:
            dt: interval durations (B, n_via - 1) [s], each finite and > 0.
            per_segment: give velocity, acceleration and jerk maxima per segment,
                (B, n_via - 1, n_joints), instead of over the whole trajectory.
            per_piece: with ``per_segment``, per polynomial piece (B, K, n_joints) (see
                `pieces`; the same as per segment but for the end-knot cubic).

        Returns:
            :class:`PeakBatch`: dict with keys position_min, position_max, velocity,
            acceleration, jerk, each (B, n_joints) [rad, rad/s, rad/s^2, rad/s^3] (the last
            three (B, n_via - 1, n_joints) with ``per_segment``).

        Raises:
            SplineError: bad dt, or ill-conditioned rows (their indices are in the message).
        """
        arr = _check_dt(dt, self._hermite.m, batched=True)
        out = self._evaluate(arr, batched=True, per_segment=per_segment, per_piece=per_piece)
        order = (1, 2, 0) if per_segment else (1, 0)  # (n, B[, m]) -> (B[, m], n)
        arrays = {key: np.ascontiguousarray(out[i].T) for i, key in enumerate(PEAK_KEYS[:2])}
        for i, key in enumerate(PEAK_KEYS[2:], start=2):
            arrays[key] = np.ascontiguousarray(out[i].transpose(order))
        return PeakBatch(arrays, rest_to_rest=self.rest_to_rest)
