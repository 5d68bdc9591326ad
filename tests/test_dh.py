"""Plain D-H kinematics against products of elementary transforms built here."""

from __future__ import annotations

import numpy as np
import pytest

from hstraj.errors import RobotError
from hstraj.kinematics.dh import dh_forward, dh_transform


def rot_z(t: float) -> np.ndarray:
    m = np.eye(4)
    m[:2, :2] = [[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]]
    return m


def rot_x(t: float) -> np.ndarray:
    m = np.eye(4)
    m[1:3, 1:3] = [[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]]
    return m


def trans(x: float, y: float, z: float) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = [x, y, z]
    return m


def test_dh_transform_is_rz_tz_tx_rx(rng: np.random.Generator) -> None:
    for _ in range(20):
        a, d = rng.uniform(-2, 2, 2)
        alpha, theta = rng.uniform(-np.pi, np.pi, 2)
        expected = rot_z(theta) @ trans(0, 0, d) @ trans(a, 0, 0) @ rot_x(alpha)
        np.testing.assert_allclose(dh_transform(a, alpha, d, theta), expected, atol=1e-15)


def test_dh_forward_chains_the_rows_with_offsets(rng: np.random.Generator) -> None:
    table = {
        "a": rng.uniform(-1, 1, 4),
        "alpha": rng.uniform(-np.pi, np.pi, 4),
        "d": rng.uniform(-1, 1, 4),
        "theta_offset": rng.uniform(-np.pi, np.pi, 4),
    }
    q = rng.uniform(-np.pi, np.pi, 4)
    expected = np.eye(4)
    for i in range(4):
        expected = expected @ rot_z(q[i] + table["theta_offset"][i]) @ trans(0, 0, table["d"][i])
        expected = expected @ trans(table["a"][i], 0, 0) @ rot_x(table["alpha"][i])
    np.testing.assert_allclose(dh_forward(table, q), expected, atol=1e-14)
    frames = dh_forward(table, q, all_frames=True)
    assert frames.shape == (5, 4, 4)
    np.testing.assert_array_equal(frames[0], np.eye(4))
    np.testing.assert_allclose(frames[-1], expected, atol=1e-14)


def test_dh_forward_reads_objects_with_attributes() -> None:
    class Table:
        a = [1.0]
        alpha = [0.0]
        d = [0.0]
        theta_offset = [0.0]

    np.testing.assert_allclose(dh_forward(Table(), [np.pi / 2])[:3, 3], [0, 1, 0], atol=1e-15)


@pytest.mark.parametrize(
    ("table", "q", "match"),
    [
        ({"a": [1.0], "alpha": [0.0], "d": [0.0]}, [0.0], "theta_offset"),
        ({"a": [1.0, 2.0], "alpha": [0.0], "d": [0.0], "theta_offset": [0.0]}, [0.0], "length"),
        ({"a": [1.0], "alpha": [0.0], "d": [0.0], "theta_offset": [0.0]}, [0.0, 1.0], "shape"),
        ({"a": [np.nan], "alpha": [0.0], "d": [0.0], "theta_offset": [0.0]}, [0.0], "NaN"),
    ],
)
def test_dh_forward_rejects_bad_tables(table: dict, q: list, match: str) -> None:
    with pytest.raises(RobotError, match=match):
        dh_forward(table, q)
