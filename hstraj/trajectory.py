"""The planned joint trajectory: evaluation, uniform sampling, CSV and JSON export.

A :class:`Trajectory` is a joint spline plus the names of the joints it drives. The spline
is the piecewise-polynomial (Hermite) form of :mod:`hstraj.spline.piecewise`, the one the
optimizers and the feasibility verdict evaluate (or any object with the same interface);
its B-spline control points are one call away (``traj.spline.to_bspline()``) and go into
:meth:`Trajectory.to_dict` (``result.json``). It answers ``traj(t, order)`` with
shape ``(len(t), n_joints)`` like ``scipy.interpolate.BSpline(x, nu)``, samples itself on
a uniform time grid, and writes the samples for a controller:

- CSV: one row per sample, column ``time`` [s] then, per joint ``J`` in order,
  ``J_pos, J_vel, J_acc, J_jerk`` [rad, rad/s, rad/s^2, rad/s^3]; every number is written
  with Python's shortest round-trip ``repr`` so it reads back bit for bit.
- JSON: a ROS ``trajectory_msgs/JointTrajectory`` (ROS 2 field names), see
  :meth:`Trajectory.to_json`.

Both writes are atomic (:mod:`hstraj.io.atomic`).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hstraj.errors import OutputError, SplineError
from hstraj.io.atomic import atomic_write_text

FloatArray = NDArray[np.float64]

__all__ = [
    "CSV_SUFFIXES",
    "Samples",
    "Trajectory",
    "TrajectoryData",
    "read_csv",
    "read_json",
    "sample_times",
]

#: Column suffixes of each joint in the CSV, in order: position, velocity, acceleration, jerk.
CSV_SUFFIXES = ("_pos", "_vel", "_acc", "_jerk")

#: Version of the "hstraj" block of the JSON export.
JSON_FORMAT_VERSION = 1

# A final gap shorter than this fraction of the sample period is floating-point noise of
# k / rate, not a real gap: the last grid point is moved onto T instead of adding T.
_MERGE_FRACTION = 1e-6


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
        time: sample times (N,) [s], from 0 to T inclusive.
        position: (N, n_joints) [rad].
        velocity: (N, n_joints) [rad/s].
        acceleration: (N, n_joints) [rad/s^2].
        jerk: (N, n_joints) [rad/s^3].
    """

    time: FloatArray
    position: FloatArray
    velocity: FloatArray
    acceleration: FloatArray
    jerk: FloatArray

    def __post_init__(self) -> None:
        time = _frozen(self.time)
        if time.ndim != 1 or time.size == 0:
            raise SplineError(f"Samples.time must be a non-empty 1-D array, got {time.shape}")
        object.__setattr__(self, "time", time)
        shape = None
        for name in ("position", "velocity", "acceleration", "jerk"):
            arr = _frozen(getattr(self, name))
            if arr.ndim != 2 or arr.shape[0] != time.size or (shape and arr.shape != shape):
                raise SplineError(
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
        integer = isinstance(order, (int, np.integer)) and not isinstance(order, bool)
        if not integer or not 0 <= order <= 3:
            raise SplineError(f"order must be 0, 1, 2 or 3, got {order!r}")
        return fields[int(order)]


def _check_rate(rate_hz: object) -> float:
    try:
        rate = float(rate_hz)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise SplineError(f"rate_hz must be a number, got {rate_hz!r}") from None
    if not math.isfinite(rate) or rate <= 0:
        raise SplineError(f"rate_hz must be finite and > 0 [Hz], got {rate_hz!r}")
    return rate


def sample_times(duration: float, rate_hz: float) -> FloatArray:
    """The uniform sample grid of a trajectory of length ``duration`` at ``rate_hz``.

    The rule: ``K = floor(duration * rate_hz)``; the times are ``k / rate_hz`` for
    ``k = 0..K``, then ``duration`` itself is appended unless the last of them already is
    ``duration``. So there are ``K + 1`` samples when ``duration * rate_hz`` is an integer
    and ``K + 2`` otherwise; every step is ``1 / rate_hz`` except the last, which is at most
    that, and the last sample is exactly ``duration``. (A last grid point within a millionth
    of a period of ``duration`` is floating-point noise: it is replaced by ``duration``.)

    Args:
        duration: T > 0 [s].
        rate_hz: sampling rate, finite and > 0 [Hz].

    Returns:
        Sample times (N,) [s], strictly increasing, from 0 to ``duration``.

    Raises:
        SplineError: ``rate_hz`` or ``duration`` is not finite and positive.
    """
    rate = _check_rate(rate_hz)
    total = float(duration)
    if not math.isfinite(total) or total <= 0:
        raise SplineError(f"duration must be finite and > 0 [s], got {duration!r}")
    count = math.floor(total * rate)
    if count > 50_000_000:
        raise SplineError(
            f"{count + 1} samples ({total} s at {rate} Hz) is too many; lower rate_hz"
        )
    times = np.arange(count + 1, dtype=float) / rate
    times = np.minimum(times, total)  # floor(T * rate) / rate may round above T
    if total - times[-1] > _MERGE_FRACTION / rate:
        times = np.append(times, total)
    else:
        times[-1] = total
    return times


class Trajectory:
    """A joint trajectory: a spline through the via points plus its joint names.

    Args:
        spline: a :class:`~hstraj.spline.piecewise.PiecewisePolynomial` (or an object with
            the same interface: callable ``(t (N,), order) -> (N, n_joints)``, attributes
            ``degree``, ``via_times``, ``duration``; optionally ``to_bspline()``).
        joint_names: names of the joints, one per spline column, unique, non-empty.

    Raises:
        SplineError: the spline lacks the interface, or the names do not match it.
    """

    def __init__(self, spline: _SplineLike, joint_names: Sequence[str]) -> None:
        for attr in ("degree", "via_times", "duration"):
            if not hasattr(spline, attr):
                raise SplineError(
                    f"the spline has no '{attr}'; pass a hstraj.spline.piecewise."
                    "PiecewisePolynomial (hstraj.interpolate builds one)"
                )
        if not callable(spline):
            raise SplineError("the spline is not callable as spline(t, order)")
        duration = float(spline.duration)
        if not math.isfinite(duration) or duration <= 0:
            raise SplineError(f"the spline duration must be finite and > 0 [s], got {duration}")
        if isinstance(joint_names, str):
            raise SplineError("joint_names must be a sequence of names, not one string")
        names = tuple(joint_names)
        for name in names:
            if not isinstance(name, str) or not name:
                raise SplineError(f"every joint name must be a non-empty string, got {name!r}")
        if len(set(names)) != len(names):
            dupes = sorted({n for n in names if names.count(n) > 1})
            raise SplineError(f"joint names must be unique; repeated: {', '.join(dupes)}")
        self._spline = spline
        self._duration = duration
        first = np.asarray(spline(np.array([0.0]), 0), dtype=float)
        if first.ndim != 2 or first.shape[0] != 1:
            raise SplineError(f"spline(t (1,), 0) must have shape (1, n_joints), got {first.shape}")
        if first.shape[1] != len(names):
            raise SplineError(
                f"the spline has {first.shape[1]} joints but {len(names)} joint names were given"
            )
        self._names = names
        self._via_times = _frozen(spline.via_times)

    def __repr__(self) -> str:
        return (
            f"Trajectory(degree={self.degree}, duration={self._duration:.6g} s, "
            f"joints={list(self._names)})"
        )

    @property
    def spline(self) -> _SplineLike:
        """The underlying joint spline."""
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

        Args:
            t: time or times in [0, T] [s]; a scalar gives one row.
            order: derivative order (0 position, 1 velocity, 2 acceleration, 3 jerk, ...).

        Returns:
            (N, n_joints) [rad/s^order].

        Raises:
            SplineError: ``t`` is not finite, outside [0, T], not 0-D or 1-D, or ``order``
                is not a non-negative integer.
        """
        if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 0:
            raise SplineError(f"order must be a non-negative integer, got {order!r}")
        times = np.atleast_1d(np.asarray(t, dtype=float))
        if times.ndim != 1:
            raise SplineError(f"t must be a scalar or a 1-D array, got shape {times.shape}")
        if not np.all(np.isfinite(times)):
            raise SplineError("t must be finite (no NaN or inf)")
        if times.size and (times.min() < 0.0 or times.max() > self._duration):
            raise SplineError(
                f"t must lie in [0, T] = [0, {self._duration!r}] s; got "
                f"[{times.min()!r}, {times.max()!r}]"
            )
        values = np.asarray(self._spline(times, int(order)), dtype=float)
        if values.shape != (times.size, self.n_joints):
            raise SplineError(
                f"the spline returned shape {values.shape}, expected {(times.size, self.n_joints)}"
            )
        return values

    def sample(self, rate_hz: float) -> Samples:
        """Sample position, velocity, acceleration and jerk uniformly from 0 to T.

        The grid is :func:`sample_times`: ``k / rate_hz`` for ``k = 0..floor(T * rate_hz)``
        plus T itself when it is not already on the grid.

        Args:
            rate_hz: sampling rate, finite and > 0 [Hz].

        Returns:
            The samples.

        Raises:
            SplineError: ``rate_hz`` is not finite and > 0.
        """
        times = sample_times(self._duration, rate_hz)
        values = [self(times, order) for order in range(4)]
        for order, arr in enumerate(values):
            if not np.all(np.isfinite(arr)):
                raise SplineError(f"the spline gave non-finite values for derivative {order}")
        return Samples(times, *values)

    # -- export ------------------------------------------------------------------------

    def csv_text(self, rate_hz: float = 250.0) -> str:
        """The CSV export as a string (see :meth:`to_csv`)."""
        samples = self.sample(rate_hz)
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow(
            ["time"] + [name + suffix for name in self._names for suffix in CSV_SUFFIXES]
        )
        # (N, n_joints, 4) -> (N, 4 * n_joints): joint-major, then pos/vel/acc/jerk
        block = np.stack(
            [samples.position, samples.velocity, samples.acceleration, samples.jerk], axis=2
        ).reshape(samples.n_samples, -1)
        table = np.column_stack([samples.time, block])
        for row in table.tolist():
            writer.writerow([repr(value) for value in row])
        return buffer.getvalue()

    def to_csv(self, path: str | os.PathLike[str], rate_hz: float = 250.0) -> Path:
        """Write the samples to a CSV file (atomically).

        Columns: ``time`` [s], then for each joint ``J``: ``J_pos`` [rad], ``J_vel``
        [rad/s], ``J_acc`` [rad/s^2], ``J_jerk`` [rad/s^3]. Names are quoted by the csv
        module where needed; numbers are shortest round-trip ``repr`` floats.

        Args:
            path: the file to write.
            rate_hz: sampling rate [Hz] (grid: :func:`sample_times`).

        Returns:
            ``path`` as a Path.

        Raises:
            SplineError: bad ``rate_hz``.
            OutputError: the file cannot be written.
        """
        return atomic_write_text(path, self.csv_text(rate_hz))

    def json_document(self, rate_hz: float = 250.0) -> dict[str, Any]:
        """The JSON export as a dictionary (see :meth:`to_json`)."""
        samples = self.sample(rate_hz)
        points = []
        for k, t in enumerate(samples.time.tolist()):
            sec, nanosec = _ros_duration(t)
            points.append(
                {
                    "positions": samples.position[k].tolist(),
                    "velocities": samples.velocity[k].tolist(),
                    "accelerations": samples.acceleration[k].tolist(),
                    "effort": [],
                    "time_from_start": {"sec": sec, "nanosec": nanosec},
                }
            )
        return {
            "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
            "joint_names": list(self._names),
            "points": points,
            "hstraj": {
                "format_version": JSON_FORMAT_VERSION,
                "units": {
                    "time": "s",
                    "position": "rad",
                    "velocity": "rad/s",
                    "acceleration": "rad/s^2",
                    "jerk": "rad/s^3",
                },
                "degree": self.degree,
                "duration": self._duration,
                "rate_hz": float(rate_hz),
                "via_times": self._via_times.tolist(),
                "via_points": self.via_points.tolist(),
                "time": samples.time.tolist(),
                "jerks": samples.jerk.tolist(),
            },
        }

    def to_json(self, path: str | os.PathLike[str], rate_hz: float = 250.0) -> Path:
        """Write the samples as a ROS ``trajectory_msgs/JointTrajectory`` in JSON (atomically).

        The top-level keys ``header``, ``joint_names`` and ``points`` are exactly the
        message's fields (ROS 2 names; ``header.stamp`` zero means "start on receipt"),
        so ``{k: doc[k] for k in ("header", "joint_names", "points")}`` can be handed to
        ``rosidl_runtime_py.set_message_fields``. Each point has ``positions`` [rad],
        ``velocities`` [rad/s], ``accelerations`` [rad/s^2], ``effort`` (empty) and
        ``time_from_start`` ``{"sec", "nanosec"}`` (the time rounded to the nearest
        nanosecond, ``0 <= nanosec < 1e9``).

        What the message cannot hold is in the extra top-level key ``hstraj``:
        ``format_version``, ``units``, ``degree``, ``duration`` [s], ``rate_hz``,
        ``via_times`` (n_via,) [s], ``via_points`` (n_via, n_joints) [rad], ``time`` (N,)
        [s] (the exact sample times as floats) and ``jerks`` (N, n_joints) [rad/s^3] (the
        jerk at each point, in point order).

        Args:
            path: the file to write.
            rate_hz: sampling rate [Hz] (grid: :func:`sample_times`).

        Returns:
            ``path`` as a Path.

        Raises:
            SplineError: bad ``rate_hz``.
            OutputError: the file cannot be written.
        """
        try:
            text = json.dumps(self.json_document(rate_hz), allow_nan=False)
        except ValueError as exc:  # pragma: no cover - sample() already rejects non-finite
            raise OutputError(f"cannot write '{path}': {exc}") from exc
        return atomic_write_text(path, text + "\n")

    def to_dict(self) -> dict[str, Any]:
        """What ``result.json`` says of the trajectory (JSON-ready; radians and seconds).

        ``bspline`` holds the paper's clamped B-spline, so that
        ``scipy.interpolate.BSpline(knots, control_points, degree)`` rebuilds the trajectory
        without hstraj.

        Returns:
            ``joint_names``, ``degree``, ``duration`` [s], ``via_times`` (n_via,) [s] and,
            when the spline has a B-spline form, ``bspline`` {``degree``, ``knots``
            (n_ctrl + degree + 1,) [s], ``control_points`` (n_ctrl, n_joints) [rad]}.
        """
        doc: dict[str, Any] = {
            "joint_names": list(self._names),
            "degree": self.degree,
            "duration": self._duration,
            "via_times": self._via_times.tolist(),
        }
        to_bspline = getattr(self._spline, "to_bspline", None)
        if to_bspline is not None:
            form = to_bspline()
            doc["bspline"] = {
                "degree": int(form.degree),
                "knots": np.asarray(form.knots, dtype=float).tolist(),
                "control_points": np.asarray(form.control_points, dtype=float).tolist(),
            }
        return doc


def _ros_duration(t: float) -> tuple[int, int]:
    """Split ``t`` [s] >= 0 into ROS ``builtin_interfaces/Duration`` sec and nanosec."""
    total_ns = round(t * 1e9)
    sec, nanosec = divmod(int(total_ns), 1_000_000_000)
    return sec, nanosec


@dataclass(frozen=True)
class TrajectoryData:
    """A trajectory read back from an export.

    Attributes:
        joint_names: joint names, in column order.
        samples: the sampled values.
        via_times: via times (n_via,) [s] (JSON only; None from CSV).
        degree: spline degree (JSON only; None from CSV).
    """

    joint_names: tuple[str, ...]
    samples: Samples
    via_times: FloatArray | None = None
    degree: int | None = None


def read_csv(path: str | os.PathLike[str]) -> TrajectoryData:
    """Read a CSV written by :meth:`Trajectory.to_csv`.

    Args:
        path: the CSV file.

    Returns:
        The joint names and samples.

    Raises:
        OutputError: the file cannot be read or is not an hstraj trajectory CSV.
    """
    try:
        with open(path, newline="", encoding="utf-8") as handle:
            rows = list(csv.reader(handle))
    except OSError as exc:
        raise OutputError(f"cannot read '{path}': {exc.strerror or exc}") from exc
    if not rows or not rows[0] or rows[0][0] != "time" or (len(rows[0]) - 1) % 4:
        raise OutputError(f"'{path}' is not an hstraj CSV: the header must be time, J_pos, ...")
    header = rows[0][1:]
    names = []
    for j in range(0, len(header), 4):
        group = header[j : j + 4]
        name = group[0][: -len(CSV_SUFFIXES[0])]
        if [name + s for s in CSV_SUFFIXES] != group:
            raise OutputError(f"'{path}': columns {group} are not J_pos, J_vel, J_acc, J_jerk")
        names.append(name)
    try:
        table = np.array([[float(x) for x in row] for row in rows[1:]], dtype=float)
    except ValueError as exc:
        raise OutputError(f"'{path}': a value is not a number: {exc}") from exc
    if table.ndim != 2 or table.shape[0] == 0 or table.shape[1] != len(rows[0]):
        raise OutputError(f"'{path}': every row must have {len(rows[0])} numbers")
    block = table[:, 1:].reshape(table.shape[0], len(names), 4)
    samples = Samples(table[:, 0], *(block[:, :, i] for i in range(4)))
    return TrajectoryData(tuple(names), samples)


def read_json(path: str | os.PathLike[str]) -> TrajectoryData:
    """Read a JSON written by :meth:`Trajectory.to_json`.

    Times come from ``hstraj.time`` (exact floats); a plain ROS message without the
    ``hstraj`` block is read too, with times from ``time_from_start`` and zero jerk.

    Args:
        path: the JSON file.

    Returns:
        The joint names, samples, and (from the ``hstraj`` block) via times and degree.

    Raises:
        OutputError: the file cannot be read or does not have the JointTrajectory shape.
    """
    try:
        with open(path, encoding="utf-8") as handle:
            doc = json.load(handle)
    except OSError as exc:
        raise OutputError(f"cannot read '{path}': {exc.strerror or exc}") from exc
    except json.JSONDecodeError as exc:
        raise OutputError(f"'{path}' is not valid JSON: {exc}") from exc
    try:
        names = tuple(doc["joint_names"])
        points = doc["points"]
        extra = doc.get("hstraj", {})
        position = np.array([p["positions"] for p in points], dtype=float)
        velocity = np.array([p["velocities"] for p in points], dtype=float)
        acceleration = np.array([p["accelerations"] for p in points], dtype=float)
        if "time" in extra:
            time = np.array(extra["time"], dtype=float)
        else:
            time = np.array(
                [
                    p["time_from_start"]["sec"] + 1e-9 * p["time_from_start"]["nanosec"]
                    for p in points
                ],
                dtype=float,
            )
        if "jerks" in extra:
            jerk = np.array(extra["jerks"], dtype=float)
        else:
            jerk = np.zeros_like(position)
        via = extra.get("via_times")
        degree = extra.get("degree")
        samples = Samples(time, position, velocity, acceleration, jerk)
    except (KeyError, TypeError, ValueError, AttributeError, SplineError) as exc:
        raise OutputError(f"'{path}' does not have the JointTrajectory shape: {exc}") from exc
    if samples.n_joints != len(names):
        raise OutputError(
            f"'{path}': {len(names)} joint names but {samples.n_joints} values per point"
        )
    return TrajectoryData(
        names,
        samples,
        None if via is None else _frozen(via),
        None if degree is None else int(degree),
    )
