"""trajectory.json is a real trajectory_msgs/msg/JointTrajectory: proven with rosbags.

The reference is rosbags' own ROS 2 type store (Humble message definitions): a message is
built from the exported JSON by rosbags' generated classes alone, serialised to CDR, written
to a ROS 2 bag, read back and compared value for value with the export. hstraj's own bag
writer (``hstraj plan --bag DIR``) is read back the same way.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hstraj.errors import HstrajError
from hstraj.spline.piecewise import interpolate
from hstraj.timing.limits import Boundary
from hstraj.trajectory import Trajectory

rosbags = pytest.importorskip("rosbags")
from rosbags.rosbag2 import Reader, Writer  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

MSGTYPE = "trajectory_msgs/msg/JointTrajectory"
NAMES = ("shoulder", "elbow", "wrist")


@pytest.fixture(scope="module")
def typestore():
    return get_typestore(Stores.ROS2_HUMBLE)


def _trajectory() -> Trajectory:
    q = np.array([[0.0, 0.1, -0.2], [0.6, -0.3, 0.1], [1.1, 0.2, 0.4], [0.9, 0.0, 0.0]])
    spline = interpolate(q, np.array([0.8, 1.3, 0.6]), 5, Boundary.rest(3))
    return Trajectory(spline, NAMES)


def message_from_json(doc: dict, typestore) -> object:
    """A JointTrajectory built with rosbags' classes from the JSON fields (no hstraj code)."""
    types = typestore.types
    header = types["std_msgs/msg/Header"](
        stamp=types["builtin_interfaces/msg/Time"](**doc["header"]["stamp"]),
        frame_id=doc["header"]["frame_id"],
    )
    point_type = types["trajectory_msgs/msg/JointTrajectoryPoint"]
    duration = types["builtin_interfaces/msg/Duration"]
    points = [
        point_type(
            positions=np.array(p["positions"], dtype=np.float64),
            velocities=np.array(p["velocities"], dtype=np.float64),
            accelerations=np.array(p["accelerations"], dtype=np.float64),
            effort=np.array(p["effort"], dtype=np.float64),
            time_from_start=duration(**p["time_from_start"]),
        )
        for p in doc["points"]
    ]
    return types[MSGTYPE](header=header, joint_names=list(doc["joint_names"]), points=points)


def _same(msg, doc: dict) -> None:
    assert list(msg.joint_names) == doc["joint_names"]
    assert msg.header.frame_id == doc["header"]["frame_id"]
    assert len(msg.points) == len(doc["points"])
    for got, want in zip(msg.points, doc["points"], strict=True):
        for key in ("positions", "velocities", "accelerations", "effort"):
            np.testing.assert_array_equal(getattr(got, key), want[key])
        assert got.time_from_start.sec == want["time_from_start"]["sec"]
        assert got.time_from_start.nanosec == want["time_from_start"]["nanosec"]


def _read_bag(path: Path, typestore) -> list:
    with Reader(path) as reader:
        conns = [c for c in reader.connections if c.msgtype == MSGTYPE]
        assert conns, [c.msgtype for c in reader.connections]
        return [typestore.deserialize_cdr(raw, MSGTYPE)
                for _, _, raw in reader.messages(connections=conns)]


def test_json_fills_a_real_message_and_survives_a_bag(tmp_path: Path, typestore) -> None:
    traj = _trajectory()
    n = traj.sample(100.0).n_samples
    effort = np.linspace(-5.0, 5.0, n * 3).reshape(n, 3)
    doc = json.loads(Path(traj.to_json(tmp_path / "t.json", 100.0, effort=effort)).read_text())
    msg = message_from_json(doc, typestore)  # a key the message lacks would raise here
    raw = typestore.serialize_cdr(msg, MSGTYPE)
    _same(typestore.deserialize_cdr(raw, MSGTYPE), doc)
    bag = tmp_path / "bag"
    with Writer(bag, version=8) as writer:
        conn = writer.add_connection("/joint_trajectory", MSGTYPE, typestore=typestore)
        writer.write(conn, 1, raw)
    (back,) = _read_bag(bag, typestore)
    _same(back, doc)


def test_hstraj_bag_writer_matches_the_json(tmp_path: Path, typestore) -> None:
    from hstraj.io.rosbag import write_bag

    traj = _trajectory()
    doc = traj.json_document(50.0)
    path = write_bag(traj, tmp_path / "out_bag", 50.0)
    (msg,) = _read_bag(path, typestore)
    _same(msg, json.loads(json.dumps(doc)))
    with pytest.raises(HstrajError, match="exists"):
        write_bag(traj, tmp_path / "out_bag", 50.0)
