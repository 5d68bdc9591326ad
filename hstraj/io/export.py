"""The trajectory's files: CSV rows and a ROS 2 JointTrajectory, written and read back.

- CSV: one row per sample, column ``time`` [s] then, per joint ``J`` in order,
  ``J_pos, J_vel, J_acc, J_jerk`` [rad, rad/s, rad/s^2, rad/s^3] and, when the efforts
  are known (a torque-limited plan), ``J_effort`` [N m or N]; every number is written
  with Python's shortest round-trip ``repr`` so it reads back bit for bit.
- JSON: exactly a ROS 2 ``trajectory_msgs/msg/JointTrajectory`` (``header``,
  ``joint_names``, ``points``), nothing else.

Both are built from :class:`~hstraj.trajectory.Samples` (one row or point per sample, in
order) by :meth:`hstraj.trajectory.Trajectory.to_csv` / ``to_json``, which write them
atomically (:mod:`hstraj.io.atomic`).
"""

from __future__ import annotations

import csv
import io
import json
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hstraj.errors import OutputError, TrajectoryError

FloatArray = NDArray[np.float64]

if TYPE_CHECKING:
    from hstraj.trajectory import Samples

__all__ = [
    "CSV_SUFFIXES",
    "TrajectoryData",
    "csv_text",
    "joint_trajectory_document",
    "read_csv",
    "read_json",
    "ros_points",
]

#: Column suffixes of each joint in the CSV, in order: position, velocity, acceleration, jerk.
CSV_SUFFIXES = ("_pos", "_vel", "_acc", "_jerk")
#: The column suffix of a joint's effort, after its four others, when efforts are known.
EFFORT_SUFFIX = "_effort"


def csv_header(joint_names: Sequence[str], effort: bool = False) -> list[str]:
    """The CSV's column names: ``time``, then ``J_pos, J_vel, J_acc, J_jerk`` (``J_effort``)."""
    suffixes = (*CSV_SUFFIXES, EFFORT_SUFFIX) if effort else CSV_SUFFIXES
    return ["time"] + [name + suffix for name in joint_names for suffix in suffixes]


def csv_rows(samples: Samples, effort: FloatArray | None = None) -> str:
    """The CSV rows of ``samples`` as text (numbers are ``repr`` floats), as `csv_text`.

    Args:
        samples: a block of samples.
        effort: their checked efforts (N, n_joints) [N m or N] (`check_effort_rows`), or
            None for no effort columns.
    """
    fields = [samples.position, samples.velocity, samples.acceleration, samples.jerk]
    if effort is not None:
        fields.append(effort)
    # (N, n_joints, k) -> (N, k * n_joints): joint-major, then pos/vel/acc/jerk(/effort)
    block = np.stack(fields, axis=2).reshape(samples.n_samples, -1)
    rows = np.column_stack([samples.time, block]).tolist()
    return "".join(",".join(map(repr, row)) + "\n" for row in rows)


def csv_text(
    samples: Samples, joint_names: Sequence[str], effort: ArrayLike | None = None
) -> str:
    """The CSV of ``samples``: a header, then one row per sample (see the module docstring).

    Args:
        samples: the samples.
        joint_names: the joint names, in column order.
        effort: joint efforts at the samples (N, n_joints) [N m or N] for ``J_effort``
            columns, or None for none.

    Raises:
        TrajectoryError: ``effort`` has the wrong shape or is not finite.
    """
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    fields = [samples.position, samples.velocity, samples.acceleration, samples.jerk]
    suffixes: tuple[str, ...] = CSV_SUFFIXES
    if effort is not None:
        fields.append(np.array(_check_effort(effort, samples), dtype=float))
        suffixes = (*CSV_SUFFIXES, EFFORT_SUFFIX)
    writer.writerow(["time"] + [name + suffix for name in joint_names for suffix in suffixes])
    # (N, n_joints, k) -> (N, k * n_joints): joint-major, then pos/vel/acc/jerk(/effort)
    block = np.stack(fields, axis=2).reshape(samples.n_samples, -1)
    table = np.column_stack([samples.time, block])
    for row in table.tolist():
        writer.writerow([repr(value) for value in row])
    return buffer.getvalue()


def ros_points(samples: Samples, effort: ArrayLike | None = None) -> Iterator[dict[str, Any]]:
    """The ``trajectory_msgs/msg/JointTrajectoryPoint`` of each sample, in order.

    Args:
        samples: the samples.
        effort: joint efforts at the samples (N, n_joints) [N m or N], finite; None
            leaves every point's ``effort`` empty, as the message allows.

    Yields:
        dicts with ``positions``, ``velocities``, ``accelerations``, ``effort`` and
        ``time_from_start`` ``{"sec", "nanosec"}`` (the time rounded to the nanosecond).

    Raises:
        TrajectoryError: ``effort`` has the wrong shape or is not finite.
    """
    efforts = _check_effort(effort, samples)
    ns = np.rint(samples.time * 1e9).astype(np.int64)
    sec, nanosec = np.divmod(ns, 1_000_000_000)
    rows = zip(
        samples.position.tolist(),
        samples.velocity.tolist(),
        samples.acceleration.tolist(),
        efforts,
        sec.tolist(),
        nanosec.tolist(),
        strict=True,
    )
    for pos, vel, acc, eff, s, n in rows:
        yield {
            "positions": pos,
            "velocities": vel,
            "accelerations": acc,
            "effort": eff,
            "time_from_start": {"sec": s, "nanosec": n},
        }


def joint_trajectory_document(
    samples: Samples, joint_names: Sequence[str], effort: ArrayLike | None = None
) -> dict[str, Any]:
    """The fields of a ``trajectory_msgs/msg/JointTrajectory`` holding ``samples``.

    ``header.stamp`` is zero ("start on receipt") and ``frame_id`` empty.

    Raises:
        TrajectoryError: bad ``effort`` (see :func:`ros_points`).
    """
    return {
        "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
        "joint_names": list(joint_names),
        "points": list(ros_points(samples, effort)),
    }


def check_effort_rows(effort: ArrayLike | None, n_samples: int, n_joints: int
                      ) -> FloatArray | None:
    """``effort`` as a checked (n_samples, n_joints) array, or None."""
    if effort is None:
        return None
    try:
        arr = np.asarray(effort, dtype=float)
    except (TypeError, ValueError):
        raise TrajectoryError("effort must be a numeric array (N, n_joints) [N m or N]") from None
    if arr.shape != (n_samples, n_joints):
        raise TrajectoryError(
            f"effort must have one row per sample, shape {(n_samples, n_joints)}, got "
            f"{arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise TrajectoryError("effort must be finite (no NaN or inf)")
    return arr


def _check_effort(effort: ArrayLike | None, samples: Samples) -> list[list[float]]:
    """Efforts as nested lists (N, n_joints), or N empty lists for None."""
    if effort is None:
        return [[] for _ in range(samples.n_samples)]
    try:
        arr = np.asarray(effort, dtype=float)
    except (TypeError, ValueError):
        raise TrajectoryError("effort must be a numeric array (N, n_joints) [N m or N]") from None
    shape = (samples.n_samples, samples.n_joints)
    if arr.shape != shape:
        raise TrajectoryError(
            f"effort must have one row per sample, shape {shape}, got {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise TrajectoryError("effort must be finite (no NaN or inf)")
    rows: list[list[float]] = arr.tolist()
    return rows


@dataclass(frozen=True)
class TrajectoryData:
    """A trajectory read back from an export.

    Attributes:
        joint_names: joint names, in column order.
        samples: the sampled values.
        effort: the joint efforts at the samples (N, n_joints) [N m or N], when the export
            has them (CSV ``J_effort`` columns), else None.
    """

    joint_names: tuple[str, ...]
    samples: Samples
    effort: Any = None


def read_csv(path: str | os.PathLike[str]) -> TrajectoryData:
    """Read a CSV written by :meth:`hstraj.trajectory.Trajectory.to_csv`.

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
    if not rows or not rows[0] or rows[0][0] != "time":
        raise OutputError(f"'{path}' is not an hstraj CSV: the header must be time, J_pos, ...")
    header = rows[0][1:]
    width = 5 if len(header) >= 5 and header[4].endswith(EFFORT_SUFFIX) else 4
    suffixes = (*CSV_SUFFIXES, EFFORT_SUFFIX)[:width]
    if len(header) % width:
        raise OutputError(f"'{path}' is not an hstraj CSV: the header must be time, J_pos, ...")
    names = []
    for j in range(0, len(header), width):
        group = header[j : j + width]
        name = group[0][: -len(CSV_SUFFIXES[0])]
        if [name + s for s in suffixes] != group:
            raise OutputError(
                f"'{path}': columns {group} are not {', '.join('J' + s for s in suffixes)}"
            )
        names.append(name)
    try:
        table = np.array([[float(x) for x in row] for row in rows[1:]], dtype=float)
    except ValueError as exc:
        raise OutputError(f"'{path}': a value is not a number: {exc}") from exc
    if table.ndim != 2 or table.shape[0] == 0 or table.shape[1] != len(rows[0]):
        raise OutputError(f"'{path}': every row must have {len(rows[0])} numbers")
    block = table[:, 1:].reshape(table.shape[0], len(names), width)
    from hstraj.trajectory import Samples  # here: hstraj.trajectory imports this module

    samples = Samples(table[:, 0], *(block[:, :, i] for i in range(4)))
    return TrajectoryData(tuple(names), samples, block[:, :, 4] if width == 5 else None)


def read_json(path: str | os.PathLike[str]) -> TrajectoryData:
    """Read a JointTrajectory JSON written by :meth:`~hstraj.trajectory.Trajectory.to_json`.

    Any JSON of a ``trajectory_msgs/msg/JointTrajectory`` reads too.

    Times come from ``time_from_start`` (nanosecond resolution); the jerk, which the
    message does not hold, is NaN (the CSV has it).

    Args:
        path: the JSON file.

    Returns:
        The joint names and samples.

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
        position = np.array([p["positions"] for p in points], dtype=float)
        velocity = np.array([p["velocities"] for p in points], dtype=float)
        acceleration = np.array([p["accelerations"] for p in points], dtype=float)
        ns = np.array(
            [
                int(p["time_from_start"]["sec"]) * 1_000_000_000
                + int(p["time_from_start"]["nanosec"])
                for p in points
            ],
            dtype=np.int64,
        )
        from hstraj.trajectory import Samples  # here: hstraj.trajectory imports this module

        jerk = np.full_like(position, np.nan)  # not in the message
        samples = Samples(ns / 1e9, position, velocity, acceleration, jerk)
    except (KeyError, TypeError, ValueError, AttributeError, TrajectoryError) as exc:
        raise OutputError(f"'{path}' does not have the JointTrajectory shape: {exc}") from exc
    if samples.n_joints != len(names):
        raise OutputError(
            f"'{path}': {len(names)} joint names but {samples.n_joints} values per point"
        )
    return TrajectoryData(names, samples)
