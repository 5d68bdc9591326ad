"""Plain standard (distal) Denavit-Hartenberg forward kinematics in numpy.

Convention (the case file's ``[robot.dh]`` table), for joint ``i`` (1-based)::

    T_i = Rz(theta_i + offset_i) * Tz(d_i) * Tx(a_i) * Rx(alpha_i)

and the flange pose in the base frame is ``T_1 * T_2 * ... * T_n``. This module knows
nothing of URDF or Pinocchio on purpose: it is the independent reference the URDF built
from the same table is tested against, and the URDF generator's source of link frames.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hstraj.errors import RobotError

FloatArray = NDArray[np.float64]

_DH_KEYS = ("a", "alpha", "d", "theta_offset")


def dh_transform(a: float, alpha: float, d: float, theta: float) -> FloatArray:
    """Homogeneous transform of one standard D-H joint.

    Args:
        a: link length, along the new x axis [m].
        alpha: link twist, about the new x axis [rad].
        d: link offset, along the old z axis [m].
        theta: joint angle about the old z axis, offset included [rad].

    Returns:
        ``Rz(theta) Tz(d) Tx(a) Rx(alpha)`` as a (4, 4) array.
    """
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def _table(dh_table: Mapping[str, ArrayLike] | object) -> tuple[FloatArray, ...]:
    """Read a, alpha, d, theta_offset (each (n,)) from a mapping or an object with attributes."""
    columns = []
    for key in _DH_KEYS:
        if isinstance(dh_table, Mapping):
            if key not in dh_table:
                raise RobotError(f"D-H table lacks '{key}'; it needs {', '.join(_DH_KEYS)}")
            value = dh_table[key]
        elif hasattr(dh_table, key):
            value = getattr(dh_table, key)
        else:
            raise RobotError(f"D-H table lacks '{key}'; it needs {', '.join(_DH_KEYS)}")
        columns.append(np.asarray(value, dtype=float))
    n = columns[0].shape
    if len(n) != 1 or any(c.shape != n for c in columns):
        shapes = ", ".join(f"{k}: {c.shape}" for k, c in zip(_DH_KEYS, columns, strict=True))
        raise RobotError(f"D-H columns must be 1-D and of one length; got {shapes}")
    if not all(np.all(np.isfinite(c)) for c in columns):
        raise RobotError("D-H table holds NaN or inf; give finite numbers")
    return tuple(columns)


def dh_forward(
    dh_table: Mapping[str, ArrayLike] | object, q: ArrayLike, *, all_frames: bool = False
) -> FloatArray:
    """Forward kinematics of a serial chain given by a standard D-H table.

    Args:
        dh_table: mapping (or object with attributes) holding ``a`` [m], ``alpha`` [rad],
            ``d`` [m] and ``theta_offset`` [rad], each (n,). Angles in radians here; the
            case file's degrees are converted by whoever reads it.
        q: joint angles (n,) [rad], added to ``theta_offset``.
        all_frames: also return the intermediate frames.

    Returns:
        The pose of D-H frame n in frame 0, (4, 4); with ``all_frames`` the poses of
        frames 0..n in frame 0, (n + 1, 4, 4) (frame 0 is the identity).

    Raises:
        RobotError: the table is incomplete or ``q`` has the wrong shape.
    """
    a, alpha, d, offset = _table(dh_table)
    q = np.asarray(q, dtype=float)
    if q.shape != a.shape:
        raise RobotError(f"q must have shape {a.shape} (one angle per D-H row), got {q.shape}")
    frames = np.empty((a.shape[0] + 1, 4, 4))
    frames[0] = np.eye(4)
    for i in range(a.shape[0]):
        frames[i + 1] = frames[i] @ dh_transform(a[i], alpha[i], d[i], q[i] + offset[i])
    return frames if all_frames else frames[-1]
