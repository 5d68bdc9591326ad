"""A ROS 2 bag holding the trajectory as one ``trajectory_msgs/msg/JointTrajectory`` message.

Written with `rosbags <https://gitlab.com/ternaris/rosbags>`_ (pure Python, no ROS install;
``pip install 'hstraj[ros]'``), from the same fields as ``trajectory.json``
(:meth:`hstraj.trajectory.Trajectory.json_document`), so the bag and the JSON hold the same
message. The bag is built in a temporary folder beside the target and moved into place
when complete: an interrupted write leaves nothing behind.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hstraj.errors import OutputError

if TYPE_CHECKING:
    from hstraj.trajectory import Effort, Trajectory

__all__ = ["DEFAULT_TOPIC", "MSGTYPE", "check_bag_target", "joint_trajectory_message", "write_bag"]

#: The topic the message is recorded on.
DEFAULT_TOPIC = "/joint_trajectory"
#: The ROS 2 message type.
MSGTYPE = "trajectory_msgs/msg/JointTrajectory"


def _rosbags() -> tuple[Any, Any]:
    try:
        from rosbags.rosbag2 import Writer
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise OutputError(
            "writing a ROS 2 bag needs the rosbags package: pip install 'hstraj[ros]'"
        ) from None
    return Writer, get_typestore(Stores.ROS2_HUMBLE)


def check_bag_target(path: str | os.PathLike[str]) -> Path:
    """Check, before any work, that a bag can be written at ``path``.

    Args:
        path: the bag folder to create.

    Returns:
        ``path`` as a Path.

    Raises:
        OutputError: rosbags is missing, ``path`` exists, or its parent folder does not.
    """
    target = Path(path)
    if target.exists() or target.is_symlink():
        raise OutputError(f"bag folder {target} exists; remove it or choose another --bag")
    parent = target.parent if str(target.parent) else Path(".")
    if not parent.is_dir():
        raise OutputError(f"cannot write bag {target}: folder {parent} does not exist")
    _rosbags()
    return target


def joint_trajectory_message(doc: dict[str, Any], typestore: Any) -> Any:
    """A rosbags ``JointTrajectory`` message from the fields of ``trajectory.json``.

    Args:
        doc: :meth:`~hstraj.trajectory.Trajectory.json_document`'s dictionary.
        typestore: a rosbags type store with the ROS 2 standard messages.

    Returns:
        The message (rosbags' generated class).
    """
    import numpy as np

    types = typestore.types
    point = types["trajectory_msgs/msg/JointTrajectoryPoint"]
    duration = types["builtin_interfaces/msg/Duration"]
    header = types["std_msgs/msg/Header"](
        stamp=types["builtin_interfaces/msg/Time"](**doc["header"]["stamp"]),
        frame_id=doc["header"]["frame_id"],
    )
    points = [
        point(
            positions=np.asarray(p["positions"], dtype=np.float64),
            velocities=np.asarray(p["velocities"], dtype=np.float64),
            accelerations=np.asarray(p["accelerations"], dtype=np.float64),
            effort=np.asarray(p["effort"], dtype=np.float64),
            time_from_start=duration(**p["time_from_start"]),
        )
        for p in doc["points"]
    ]
    return types[MSGTYPE](header=header, joint_names=list(doc["joint_names"]), points=points)


def write_bag(
    trajectory: Trajectory,
    path: str | os.PathLike[str],
    rate_hz: float = 250.0,
    *,
    effort: Effort = None,
    topic: str = DEFAULT_TOPIC,
) -> Path:
    """Write a ROS 2 bag (sqlite3 storage) with the trajectory as one message on ``topic``.

    Args:
        trajectory: the trajectory.
        path: the bag folder to create; it must not exist (as with ``ros2 bag record -o``).
        rate_hz: sampling rate of the message's points [Hz] (as ``trajectory.json``).
        effort: joint efforts at the samples (N, n_joints) [N m or N], or an
            inverse-dynamics callable ``inv_dyn(q, qd, qdd) -> tau`` (evaluated on all the
            samples: the bag's one message is built whole), or None.
        topic: the topic name.

    Returns:
        ``path`` as a Path.

    Raises:
        OutputError: rosbags is missing, the folder exists, or the bag cannot be written.
        TrajectoryError: bad ``rate_hz`` or ``effort``.
    """
    target = check_bag_target(path)
    writer_class, typestore = _rosbags()
    msg = joint_trajectory_message(trajectory.json_document(rate_hz, effort), typestore)
    data = typestore.serialize_cdr(msg, MSGTYPE)
    parent = target.parent if str(target.parent) else Path(".")
    try:
        stage = Path(tempfile.mkdtemp(prefix=".hstraj-bag-", dir=parent))
    except OSError as exc:
        raise OutputError(f"cannot write bag {target}: {exc.strerror or exc}") from None
    try:
        bag = stage / target.name
        with writer_class(bag, version=8) as writer:
            conn = writer.add_connection(topic, MSGTYPE, typestore=typestore)
            writer.write(conn, time.time_ns(), data)
        os.replace(bag, target)
    except OSError as exc:
        raise OutputError(f"cannot write bag {target}: {exc.strerror or exc}") from None
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return target
