"""`PeakEvaluator`: exact peaks of the spline through fixed via points, for many timings.

The optimizers' inner loop: one call of the compiled entry point
(:mod:`hstraj.spline.compiled`) solves the spline of every candidate of a batch
(:mod:`hstraj.spline.hermite`, :mod:`hstraj.spline.endknots`) and runs the exact peak
kernels (:mod:`hstraj.spline.kernels`) on it, writing the peaks straight into the arrays of
the result; the Python around it is kept to a few array allocations per call.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hstraj.spline import compiled
from hstraj.spline.endknots import EndKnotCubic
from hstraj.spline.hermite import (
    _boundary_arrays,
    _check_degree,
    _check_dt,
    _check_q_via,
    _Hermite,
)
from hstraj.spline.peaks import PEAK_KEYS, PeakBatch, Peaks
from hstraj.timing.limits import Boundary

FloatArray = NDArray[np.float64]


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
        n, m = self.q_via.shape[1], self.q_via.shape[0] - 1
        self._pieces = m + 2 if self.extra_knots else m
        # Position extremes start from the via points (n, 1): the segment ends.
        self._ends = (
            np.ascontiguousarray(np.min(self.q_via, axis=0)[:, None]),
            np.ascontiguousarray(np.max(self.q_via, axis=0)[:, None]),
        )
        self._scratch_shape = (self.degree + 1, n, 1, self._pieces)  # one candidate's coefficients

    @property
    def n_intervals(self) -> int:
        """Number of intervals m = n_via - 1."""
        return self._hermite.m

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return self._hermite.n

    def pieces(self, dt: ArrayLike) -> FloatArray:
        """Durations of the polynomial pieces of a batch (B, K) [s].

        ``dt`` itself (K = n_via - 1), except for the end-knot cubic, whose first and last
        intervals are two pieces each (K = n_via + 1, :mod:`hstraj.spline.endknots`).
        """
        arr = _check_dt(dt, self._hermite.m, batched=True)
        return self._hermite.pieces(arr)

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
        return self._hermite.coefficients(arr, True)

    def _run(self, arr: FloatArray, per_segment: bool, batched: bool) -> tuple[FloatArray, ...]:
        """Peaks (5, B, n) and, with ``per_segment``, per-piece maxima (3, B, K, n).

        One call of the compiled entry point (it releases the GIL: every call has its own
        scratch arrays, so that threads may share an evaluator).
        """
        bsz, n, h = arr.shape[0], self._hermite.n, self._hermite
        out = np.empty((5, bsz, n))
        seg = np.empty((3, bsz, self._pieces, n)) if per_segment else compiled._NO_SEGMENTS
        status, estimate = np.empty(bsz, dtype=np.int64), np.empty(bsz)
        arr = compiled._plain(arr)
        args = (h.kind, h.q, h.ends, h.zero_ends, arr, np.empty(self._scratch_shape), False,
                self._ends[0], self._ends[1], True, True, out, seg, per_segment, status,
                estimate)
        if self.degree == 5:
            flags = compiled.run_quintic(*args)
        else:
            flags = compiled.run_cubic(*args, *compiled._cubic_args(h.kind, arr, self._pieces))
        if flags:
            compiled.raise_for(flags, self.degree, h.m, status, estimate, batched)
        return out, seg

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
        out, _ = self._run(arr, False, False)
        return Peaks._trusted(out[:, 0, :], self.rest_to_rest)

    def stacked_peaks(self, dt: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """The arrays of `peaks_batch` with ``per_segment`` and ``per_piece``, without the dict.

        For callers that reduce over all of them at once (`PeakBatch.stacked`), at a cost of
        a few microseconds less per call than building the `PeakBatch`.

        Args:
            dt: interval durations (B, n_via - 1) [s], each finite and > 0.

        Returns:
            The whole-trajectory peaks (5, B, n_joints) in `PEAK_KEYS` order and the
            per-piece velocity, acceleration and jerk maxima (3, B, K, n_joints) (K pieces,
            see `pieces`).

        Raises:
            SplineError: bad dt, or ill-conditioned rows (their indices are in the message).
        """
        arr = _check_dt(dt, self._hermite.m, batched=True)
        whole, per_piece = self._run(arr, True, True)
        return whole, per_piece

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
        out, seg = self._run(arr, per_segment, True)
        arrays = dict(zip(PEAK_KEYS, out, strict=True))
        pieces = per_segment and (per_piece or not isinstance(self._hermite, EndKnotCubic))
        if per_segment:
            for key, per in zip(PEAK_KEYS[2:], seg, strict=True):
                if isinstance(self._hermite, EndKnotCubic) and not per_piece:  # -> intervals
                    per = np.maximum.reduceat(per, self._hermite.via_index[:-1], axis=1)
                arrays[key] = per
        batch = PeakBatch(arrays, rest_to_rest=self.rest_to_rest)
        batch.stacked = (out, seg if pieces else None)  # what the values are views of
        return batch
