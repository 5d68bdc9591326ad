"""The planned joint trajectory: evaluation, sampling on a fixed-rate grid, CSV and JSON export.

A :class:`Trajectory` is a joint spline plus the names of the joints it drives. The spline
is the piecewise-polynomial (Hermite) form of :mod:`hstraj.spline.piecewise`, the one the
optimizers and the feasibility verdict evaluate (or any object with the same interface);
its B-spline control points are one call away (``traj.spline.to_bspline()``) and go into
:meth:`Trajectory.to_dict`. Evaluation follows scipy's ``BSpline`` and toppra's paths:
``traj(t, order)`` gives ``(n_joints,)`` for a scalar ``t`` and ``(N, n_joints)`` for an
array, and ruckig's ``at_time(t)`` gives position, velocity and acceleration at once.

Samples lie on the grid ``k / rate`` (:func:`sample_times`), the last at the first grid
time >= T, holding the rest state, so that a fixed-rate streamer never sees an odd step.
The exports (formats and readers in :mod:`hstraj.io.export`, written atomically):

- CSV: one row per sample: ``time``, then ``J_pos, J_vel, J_acc, J_jerk`` per joint.
- JSON: exactly a ROS 2 ``trajectory_msgs/msg/JointTrajectory``, nothing else (see
  :meth:`Trajectory.to_json`); what the message cannot hold is in :meth:`Trajectory.to_dict`
  (``result.json``); a ROS 2 bag of the same message: :mod:`hstraj.io.rosbag`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hstraj.errors import TrajectoryError
from hstraj.io import export
from hstraj.io.stream import STREAM, write_csv, write_json

FloatArray = NDArray[np.float64]
#: Efforts of an export: an array (N, n_joints) on the export's grid, or an inverse-dynamics
#: callable ``inv_dyn(q, qd, qdd) -> tau`` on arrays (B, n_joints), called block by block.
Effort = ArrayLike | Callable[[FloatArray, FloatArray, FloatArray], ArrayLike] | None

__all__ = ["Samples", "Trajectory", "sample_times"]

# Times this close to the ends of [0, T] (relative to max(T, 1 s)) are the ends: the
# rounding of the caller's own sum of the intervals, never a real time outside.
_END_RTOL = 1e-12
MAX_SAMPLES = 50_000_000  # most samples of a sampled export (gigabytes of CSV)
_MAX_SAMPLES = MAX_SAMPLES
_BLOCK = 1024  # samples evaluated and written at a time by the streaming exports


class _SplineLike(Protocol):
    degree: int

    @property
    def via_times(self) -> FloatArray: ...

    @property
    def duration(self) -> float: ...

    def __call__(self, t: FloatArray, order: int = 0) -> FloatArray: ...


def _frozen(array: ArrayLike) -> FloatArray:
    out = np.array(array, dtype=float)
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class Samples:
    """A trajectory sampled on a time grid (read-only arrays).

    Attributes:
        time: sample times (N,) [s], ``k / rate`` from 0 (see :func:`sample_times`).
        position: (N, n_joints) [rad].
        velocity: (N, n_joints) [rad/s].
        acceleration: (N, n_joints) [rad/s^2].
        jerk: (N, n_joints) [rad/s^3] (NaN where unknown: a ROS message has no jerk).
    """

    time: FloatArray
    position: FloatArray
    velocity: FloatArray
    acceleration: FloatArray
    jerk: FloatArray

    def __post_init__(self) -> None:
        time = _frozen(self.time)
        if time.ndim != 1 or time.size == 0:
            raise TrajectoryError(
                f"Samples.time must be a non-empty 1-D array, got shape {time.shape}"
            )
        object.__setattr__(self, "time", time)
        shape = None
        for name in ("position", "velocity", "acceleration", "jerk"):
            arr = _frozen(getattr(self, name))
            if arr.ndim != 2 or arr.shape[0] != time.size or (shape and arr.shape != shape):
                raise TrajectoryError(
                    f"Samples.{name} must have shape ({time.size}, n_joints), got {arr.shape}"
                )
            shape = arr.shape
            object.__setattr__(self, name, arr)

    @property
    def n_samples(self) -> int:
        """Number of samples N."""
        return int(self.time.size)

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return int(self.position.shape[1])

    def derivative(self, order: int) -> FloatArray:
        """The samples of one derivative: 0 position, 1 velocity, 2 acceleration, 3 jerk."""
        fields = (self.position, self.velocity, self.acceleration, self.jerk)
        integer = isinstance(order, int | np.integer) and not isinstance(order, bool)
        if not integer or not 0 <= order <= 3:
            raise TrajectoryError(f"order must be 0, 1, 2 or 3, got {order!r}")
        return fields[int(order)]


def _check_rate(rate_hz: object) -> float:
    if isinstance(rate_hz, bool):
        raise TrajectoryError(f"rate_hz must be a number [Hz], got {rate_hz!r}")
    try:
        rate = float(rate_hz)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise TrajectoryError(f"rate_hz must be a number [Hz], got {rate_hz!r}") from None
    if not math.isfinite(rate) or rate <= 0:
        raise TrajectoryError(f"rate_hz must be finite and > 0 [Hz], got {rate_hz!r}")
    return rate


def sample_times(duration: float, rate_hz: float, *, ends_at_rest: bool = True) -> FloatArray:
    """The fixed-rate sample grid of a trajectory of length ``duration``.

    Every time is ``k / rate_hz`` (computed so, bit for bit), ``k = 0..K``, with ``K`` the
    smallest integer such that ``K / rate_hz >= duration``: the last sample is the first
    grid time at or after the end, where a trajectory that ends at rest holds its rest
    state. A trajectory that does not end at rest cannot be held (what follows T is the
    next motion's business, not this one's): its grid stops at the last ``k / rate_hz < T``
    and ``duration`` itself is the last sample, the only one off the grid.

    Args:
        duration: T > 0 [s].
        rate_hz: sampling rate, finite and > 0 [Hz].
        ends_at_rest: whether the trajectory ends at rest (see above).

    Returns:
        Sample times (N,) [s], strictly increasing, from 0.

    Raises:
        TrajectoryError: ``rate_hz`` or ``duration`` is not finite and positive, or the grid
            would hold more than 50 million samples.
    """
    rate = _check_rate(rate_hz)
    total = float(duration)
    if not math.isfinite(total) or total <= 0:
        raise TrajectoryError(f"duration must be finite and > 0 [s], got {duration!r}")
    if total * rate > _MAX_SAMPLES:
        raise TrajectoryError(
            f"{total:.6g} s at {rate:.6g} Hz is more than {_MAX_SAMPLES} samples; lower rate_hz"
        )
    count = math.ceil(total * rate)  # K; the division below rounds, so settle K exactly
    while count / rate < total:
        count += 1
    while count > 0 and (count - 1) / rate >= total:
        count -= 1
    times = np.arange(count + 1, dtype=float) / rate
    if not ends_at_rest and times[-1] != total:
        times[-1] = total
    return times


class Trajectory:
    """A joint trajectory: a spline through the via points plus its joint names.

    Args:
        spline: a :class:`~hstraj.spline.piecewise.PiecewisePolynomial` (or an object with
            the same interface: callable ``(t (N,), order) -> (N, n_joints)`` on [0, T],
            attributes ``degree``, ``via_times``, ``duration`` and, optionally,
            ``ends_at_rest``, ``to_bspline()``).
        joint_names: names of the joints, one per spline column, unique, non-empty.

    Raises:
        TrajectoryError: the spline lacks the interface, or the names do not match it.
    """

    def __init__(self, spline: _SplineLike, joint_names: Sequence[str]) -> None:
        for attr in ("degree", "via_times", "duration"):
            if not hasattr(spline, attr):
                raise TrajectoryError(
                    f"the spline has no '{attr}'; pass a hstraj.spline.piecewise."
                    "PiecewisePolynomial (hstraj.interpolate builds one)"
                )
        if not callable(spline):
            raise TrajectoryError("the spline is not callable as spline(t, order)")
        duration = float(spline.duration)
        if not math.isfinite(duration) or duration <= 0:
            raise TrajectoryError(
                f"the spline duration must be finite and > 0 [s], got {duration:.6g}"
            )
        if isinstance(joint_names, str):
            raise TrajectoryError("joint_names must be a sequence of names, not one string")
        names = tuple(joint_names)
        for name in names:
            if not isinstance(name, str) or not name:
                raise TrajectoryError(
                    f"every joint name must be a non-empty string, got {name!r}"
                )
        if len(set(names)) != len(names):
            dupes = sorted({n for n in names if names.count(n) > 1})
            raise TrajectoryError(f"joint names must be unique; repeated: {', '.join(dupes)}")
        self._spline = spline
        self._duration = duration
        ends = np.asarray(spline(np.array([0.0, duration]), 0), dtype=float)
        if ends.ndim != 2 or ends.shape[0] != 2:
            raise TrajectoryError(
                f"spline(t (2,), 0) must have shape (2, n_joints), got {ends.shape}"
            )
        if ends.shape[1] != len(names):
            raise TrajectoryError(
                f"the spline has {ends.shape[1]} joints but {len(names)} joint names were given"
            )
        self._names = names
        self._via_times = _frozen(spline.via_times)
        self._end_position = _frozen(ends[1])
        self._ends_at_rest = bool(
            getattr(spline, "ends_at_rest", getattr(spline, "rest_to_rest", False))
        )

    def __repr__(self) -> str:
        return (
            f"Trajectory(degree={self.degree}, duration={self._duration:.6g} s, "
            f"joints={list(self._names)})"
        )

    @property
    def spline(self) -> _SplineLike:
        """The underlying joint spline (piecewise-polynomial form)."""
        return self._spline

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Names of the joints, in column order."""
        return self._names

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return len(self._names)

    @property
    def degree(self) -> int:
        """Spline degree (3 cubic, 5 quintic)."""
        return int(self._spline.degree)

    @property
    def duration(self) -> float:
        """Total time T [s]."""
        return self._duration

    @property
    def ends_at_rest(self) -> bool:
        """Whether the trajectory ends at rest (then it holds its end position after T)."""
        return self._ends_at_rest

    @property
    def via_times(self) -> FloatArray:
        """Times at which the trajectory passes the via points (n_via,) [s]."""
        return self._via_times

    @property
    def via_points(self) -> FloatArray:
        """Positions at the via times (n_via, n_joints) [rad] (the spline's own, if it has them)."""
        exact = getattr(self._spline, "via_points", None)
        return _frozen(self(self._via_times, 0) if exact is None else exact)

    def __call__(self, t: float | ArrayLike, order: int = 0) -> FloatArray:
        """Evaluate the trajectory or one of its derivatives.

        The end time T always works. After T, a trajectory that ends at rest
        (:attr:`ends_at_rest`) is in its rest state: its end position, zero velocity,
        acceleration and jerk (a controller streaming past the end holds the robot still).
        One that does not end at rest raises there, beyond 1e-12 max(T, 1 s) (the rounding
        of a caller's own sum of the intervals, taken as T), as does any time before 0 by
        more than that.

        Args:
            t: a time or a 1-D array of times >= 0 [s].
            order: derivative order (0 position, 1 velocity, 2 acceleration, 3 jerk, ...).

        Returns:
            (n_joints,) for a scalar ``t``, (N, n_joints) for an array [rad/s^order].

        Raises:
            TrajectoryError: ``t`` is not finite, not 0-D or 1-D, before 0 or (for a
                trajectory that does not end at rest) after T; or ``order`` is not a
                non-negative integer.
        """
        if isinstance(order, bool) or not isinstance(order, int | np.integer) or order < 0:
            raise TrajectoryError(f"order must be a non-negative integer, got {order!r}")
        try:
            raw = np.asarray(t)
        except (TypeError, ValueError):  # a ragged list
            raise TrajectoryError("t must be a time or a 1-D array of times [s]") from None
        if raw.dtype.kind not in "iuf":  # no strings, booleans, complex, objects
            raise TrajectoryError(
                f"t must be a time or an array of times [s], got {raw.dtype.name} values"
            )
        times = raw.astype(float)
        scalar = times.ndim == 0
        times = np.atleast_1d(times)
        if times.ndim != 1:
            raise TrajectoryError(f"t must be a scalar or a 1-D array, got shape {times.shape}")
        past = self._check_times(times)
        inside = np.clip(times, 0.0, self._duration)
        values = np.asarray(self._spline(inside, int(order)), dtype=float)
        if values.shape != (times.size, self.n_joints):
            raise TrajectoryError(
                f"the spline returned shape {values.shape}, expected {(times.size, self.n_joints)}"
            )
        if past is not None:
            values[past] = self._end_position if order == 0 else 0.0
        return values[0] if scalar else values

    def _check_times(self, times: FloatArray) -> NDArray[np.bool_] | None:
        """Raise for times outside the domain; return the mask of rest times after T, if any."""
        if times.size == 0:
            return None
        lo, hi = float(np.min(times)), float(np.max(times))  # NaN if any is NaN
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise TrajectoryError("t must be finite (no NaN or inf) [s]")
        tol = _END_RTOL * max(self._duration, 1.0)
        if lo < -tol:
            raise TrajectoryError(
                f"t = {lo:.9g} s is before the start of the trajectory (t = 0); times are >= 0"
            )
        if self._ends_at_rest:  # any time after T, however close, is at rest
            return times > self._duration if hi > self._duration else None
        if hi > self._duration + tol:
            raise TrajectoryError(
                f"t = {hi:.9g} s is past the end of the trajectory (T = {self._duration:.9g} s), "
                "which does not end at rest: evaluate within [0, T]"
            )
        return None

    def at_time(self, t: float | ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Position, velocity and acceleration at ``t``, as ruckig's ``Trajectory.at_time``.

        Args:
            t: a time or a 1-D array of times [s] (the domain of :meth:`__call__`).

        Returns:
            (position [rad], velocity [rad/s], acceleration [rad/s^2]), each (n_joints,) for a
            scalar ``t`` and (N, n_joints) for an array.

        Raises:
            TrajectoryError: as :meth:`__call__`.
        """
        return self(t, 0), self(t, 1), self(t, 2)

    def sample(self, rate_hz: float) -> Samples:
        """Sample position, velocity, acceleration and jerk on the grid ``k / rate_hz``.

        The grid is :func:`sample_times`: from 0 to the first grid time >= T, which holds the
        rest state; a trajectory that does not end at rest ends on T itself instead.

        Args:
            rate_hz: sampling rate, finite and > 0 [Hz].

        Returns:
            The samples.

        Raises:
            TrajectoryError: ``rate_hz`` is not finite and > 0, or the spline gives
                non-finite values.
        """
        return self._samples_at(
            sample_times(self._duration, rate_hz, ends_at_rest=self._ends_at_rest)
        )

    def _samples_at(self, times: FloatArray) -> Samples:
        values = [self(times, order) for order in range(4)]
        for order, arr in enumerate(values):
            if not np.all(np.isfinite(arr)):
                raise TrajectoryError(f"the spline gave non-finite values for derivative {order}")
        return Samples(times, *values)

    def _sample_blocks(self, rate_hz: float) -> tuple[int, Iterator[Samples]]:
        """The samples of :meth:`sample`, a block of `_BLOCK` at a time, and their number.

        The grid (8 bytes a sample) is made at once, so a bad rate raises here, before any
        file is opened; the values (and their text) are made block by block.
        """
        times = sample_times(self._duration, rate_hz, ends_at_rest=self._ends_at_rest)

        def blocks() -> Iterator[Samples]:
            for start in range(0, times.size, _BLOCK):
                yield self._samples_at(times[start : start + _BLOCK])

        return int(times.size), blocks()

    def _block_efforts(
        self, effort: Effort, n_samples: int
    ) -> Callable[[Samples, int], FloatArray | None]:
        """``rows(block, start)``: the checked efforts of a block of samples from ``start``.

        An array is checked whole once (before any file is opened) and sliced; a callable
        is evaluated on each block's positions, velocities and accelerations, so the
        efforts of a long trajectory are never held whole.
        """
        if effort is None:
            return lambda block, start: None
        if callable(effort):
            def computed(block: Samples, start: int) -> FloatArray | None:
                tau = effort(block.position, block.velocity, block.acceleration)
                try:
                    return export.check_effort_rows(tau, block.n_samples, self.n_joints)
                except TrajectoryError as exc:
                    raise TrajectoryError(f"the effort callable inv_dyn(q, qd, qdd): {exc}"
                                          ) from None
            return computed
        whole = export.check_effort_rows(effort, n_samples, self.n_joints)
        return lambda block, start: (
            None if whole is None else whole[start : start + block.n_samples]
        )

    def _whole_effort(self, effort: Effort, samples: Samples) -> ArrayLike | None:
        """``effort`` as an array on ``samples`` (a callable evaluated on all of them)."""
        return self._block_efforts(effort, samples.n_samples)(samples, 0)

    # -- export ------------------------------------------------------------------------

    def csv_text(self, rate_hz: float = 250.0, effort: Effort = None) -> str:
        """The CSV export as one string, built whole (see :meth:`to_csv`, which streams)."""
        samples = self.sample(rate_hz)
        return export.csv_text(samples, self._names, self._whole_effort(effort, samples))

    def to_csv(
        self, path: str | os.PathLike[str], rate_hz: float = 250.0,
        effort: Effort = None,
    ) -> Path:
        """Write the samples to a CSV file (atomically), a block of samples at a time.

        Columns: ``time`` [s], then for each joint ``J``: ``J_pos`` [rad], ``J_vel``
        [rad/s], ``J_acc`` [rad/s^2], ``J_jerk`` [rad/s^3]. Names are quoted by the csv
        module where needed; numbers are shortest round-trip ``repr`` floats. One row per
        grid time ``k / rate_hz`` (:func:`sample_times`). With ``effort``, each joint's
        group ends with ``J_effort`` [N m or N]. The file is the text of :meth:`csv_text`,
        written a block of 1024 samples (and their efforts) at a time, so the memory used
        does not grow with the duration.

        Args:
            path: the file to write.
            rate_hz: sampling rate [Hz].
            effort: joint efforts at the samples (N, n_joints), on the grid of
                ``self.sample(rate_hz)``, or an inverse-dynamics callable
                ``inv_dyn(q, qd, qdd) -> tau`` (B, n_joints) evaluated block by block (a
                plan's ``TorqueLimit.inverse_dynamics``); None: no effort columns.

        Returns:
            ``path`` as a Path.

        Raises:
            TrajectoryError: bad ``rate_hz`` or ``effort``.
            OutputError: the file cannot be written.
        """
        n, blocks = self._sample_blocks(rate_hz)  # streamed: memory flat in the duration
        rows_of = self._block_efforts(effort, n)  # an array's shape: checked before writing

        def text() -> Iterator[str]:
            start = 0
            for block in blocks:
                yield export.csv_rows(block, rows_of(block, start))
                start += block.n_samples

        return write_csv(path, export.csv_header(self._names, effort is not None), text())
    def json_document(self, rate_hz: float = 250.0, effort: Effort = None) -> dict[str, Any]:
        """The JSON export as a dictionary, built whole: the message (see :meth:`to_json`)."""
        samples = self.sample(rate_hz)
        return export.joint_trajectory_document(
            samples, self._names, self._whole_effort(effort, samples)
        )

    def to_json(
        self,
        path: str | os.PathLike[str],
        rate_hz: float = 250.0,
        effort: Effort = None,
    ) -> Path:
        """Write the samples as a ROS 2 ``trajectory_msgs/msg/JointTrajectory`` (atomically).

        The document is exactly the message: ``header`` (``stamp`` zero, "start on
        receipt"; ``frame_id`` empty), ``joint_names`` and ``points``, each point with
        ``positions`` [rad], ``velocities`` [rad/s], ``accelerations`` [rad/s^2], ``effort``
        [N m or N] (empty unless given) and ``time_from_start`` ``{"sec", "nanosec"}`` (the
        grid time ``k / rate_hz`` rounded to the nanosecond). It fills a message as it is
        (``rosidl_runtime_py.set_message_fields``, rosbags' classes). The jerk is in the
        CSV; the spline, its B-spline form and the grid are in ``result.json``
        (:meth:`to_dict`).

        Args:
            path: the file to write.
            rate_hz: sampling rate [Hz] (grid: :func:`sample_times`).
            effort: joint efforts (torques, forces) at the samples (N, n_joints), N the
                number of samples of :meth:`sample` at ``rate_hz``, or an inverse-dynamics
                callable evaluated block by block (as in :meth:`to_csv`); None: empty.

        Returns:
            ``path`` as a Path.

        Raises:
            TrajectoryError: bad ``rate_hz`` or ``effort``.
            OutputError: the file cannot be written.
        """
        n, blocks = self._sample_blocks(rate_hz)  # streamed: memory flat in the duration
        rows_of = self._block_efforts(effort, n)

        def points() -> Iterator[list[Any]]:
            start = 0
            for block in blocks:
                rows = rows_of(block, start)
                start += block.n_samples
                yield list(export.ros_points(block, rows))

        skeleton = export.joint_trajectory_document(
            self._samples_at(np.zeros(1)), self._names, None
        )
        skeleton["points"] = STREAM.format("points")
        return write_json(path, skeleton, {"points": points()})

    def to_dict(self, rate_hz: float | None = None) -> dict[str, Any]:
        """What ``result.json`` says of the trajectory (JSON-ready; radians and seconds).

        ``bspline`` holds the paper's clamped B-spline, so that
        ``scipy.interpolate.BSpline(knots, control_points, degree)`` rebuilds the trajectory
        without hstraj; ``samples`` (with ``rate_hz``) describes the grid of the exports.

        Args:
            rate_hz: the rate of the exported samples [Hz], or None for no ``samples`` block.

        Returns:
            ``joint_names``, ``degree``, ``duration`` [s], ``via_times`` (n_via,) [s],
            ``ends_at_rest``, ``bspline`` {``degree``, ``knots``, ``control_points``}
            (when the spline has a B-spline form) and ``samples`` {``rate_hz``, ``count``,
            ``last_time``, ``grid``}.
        """
        doc: dict[str, Any] = {
            "joint_names": list(self._names),
            "degree": self.degree,
            "duration": self._duration,
            "via_times": self._via_times.tolist(),
            "ends_at_rest": self._ends_at_rest,
        }
        to_bspline = getattr(self._spline, "to_bspline", None)
        if to_bspline is not None:
            form = to_bspline()
            doc["bspline"] = {
                "degree": int(form.degree),
                "knots": np.asarray(form.knots, dtype=float).tolist(),
                "control_points": np.asarray(form.control_points, dtype=float).tolist(),
            }
        if rate_hz is not None:
            times = sample_times(self._duration, rate_hz, ends_at_rest=self._ends_at_rest)
            doc["samples"] = {
                "rate_hz": float(rate_hz),
                "count": int(times.size),
                "last_time": float(times[-1]),
                "grid": "time = k / rate_hz, k = 0 .. count - 1"
                + ("; after T the rest state" if self._ends_at_rest else "; the last is T"),
            }
        return doc
