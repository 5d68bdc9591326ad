"""URDF ``<mimic>`` joints: joints that follow another, ``q = multiplier * q_master + offset``.

A mimic joint (a gripper's second finger, a coupled linkage) is never planned on its own:
`load_robot` leaves it out of the default planned joints and refuses it in ``joint_names``.
It follows its master everywhere the robot is evaluated: `Mimics.apply` writes its value
into the full configuration (so forward kinematics, the tool pose and the animation see
it), `Mimics.fold_jacobian` adds its Jacobian column, times the multiplier, to its
master's, and `Mimics.master_limits` turns its position and velocity limits into limits
of its master. A chain (a mimic of a mimic) is followed to the first joint that is not one.

Pinocchio builds every mimic joint as an ordinary joint here (its own ``mimic`` model
option is not used: it is missing before Pinocchio 3.4 and its Jacobians of mimicked
revolute axes have had bugs), so these formulas are the whole coupling.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hstraj.errors import RobotError

FloatArray = NDArray[np.float64]

__all__ = ["Mimic", "Mimics", "mimic_table"]


@dataclass(frozen=True)
class Mimic:
    """One mimic joint, resolved to a joint that is not a mimic.

    Attributes:
        name: the mimic joint.
        master: the joint it follows (after following chains).
        multiplier: q = multiplier * q_master + offset.
        offset: [rad] or [m].
    """

    name: str
    master: str
    multiplier: float
    offset: float


def _number(element: Any, key: str, default: float, where: str) -> float:
    text = element.attrib.get(key)
    if text is None:
        return default
    try:
        value = float(text)
    except ValueError:
        raise RobotError(f"{where}: <mimic {key}='{text}'> is not a number; fix the URDF") from None
    if not math.isfinite(value):
        raise RobotError(f"{where}: <mimic {key}='{text}'> must be finite; fix the URDF")
    return value


def mimic_table(root: Any, where: str) -> dict[str, Mimic]:
    """The mimic joints of a parsed URDF (``<robot>`` element), chains resolved.

    Args:
        root: the URDF's root element (defusedxml / ElementTree).
        where: the file, for messages.

    Returns:
        ``{mimic joint name: Mimic}``.

    Raises:
        RobotError: a ``<mimic>`` without ``joint``, naming an unknown joint or itself, a
            cycle, or a multiplier/offset that is not a finite number.
    """
    joints = {j.attrib.get("name", ""): j for j in root.findall("joint")}
    direct: dict[str, tuple[str, float, float]] = {}
    for name, joint in joints.items():
        element = joint.find("mimic")
        if element is None:
            continue
        master = element.attrib.get("joint", "").strip()
        if not master:
            raise RobotError(f"{where}: joint '{name}' has a <mimic> without joint=; fix the URDF")
        if master not in joints:
            raise RobotError(
                f"{where}: joint '{name}' mimics '{master}', which is not a joint of the URDF"
            )
        direct[name] = (
            master,
            _number(element, "multiplier", 1.0, where),
            _number(element, "offset", 0.0, where),
        )
    table = {}
    for name in direct:
        master, mult, off = name, 1.0, 0.0
        seen = [name]
        while master in direct:
            parent, m, o = direct[master]
            mult, off = mult * m, mult * o + off  # q = mult * (m q_p + o) + off
            master = parent
            if master in seen:
                raise RobotError(
                    f"{where}: mimic joints form a cycle ({' -> '.join([*seen, master])}); "
                    "fix the URDF"
                )
            seen.append(master)
        table[name] = Mimic(name, master, mult, off)
    return table


@dataclass(frozen=True)
class _Row:
    name: str
    iq: int  # first coordinate of the mimic joint in q
    pair: bool  # continuous: (cos, sin) coordinates
    iv: int  # its velocity index
    master: int  # index of the master among the planned joints, -1 if not planned
    multiplier: float
    offset: float
    fixed: float  # master's value when it is not planned (its neutral)


class Mimics:
    """The mimic joints of a model and how they follow the planned joints.

    Args:
        model: the ``pin.Model`` (mimic joints built as ordinary joints).
        table: from `mimic_table`.
        planned: the planned joint names, in order.
        neutral: the model's neutral configuration (nq,) (masters that are not planned).
    """

    def __init__(
        self, model: Any, table: dict[str, Mimic], planned: Sequence[str], neutral: FloatArray
    ) -> None:
        self.table = dict(table)
        self._rows: list[_Row] = []
        names = list(planned)
        for mimic in table.values():
            if not (model.existJointName(mimic.name) and model.existJointName(mimic.master)):
                continue  # a fixed joint (no coordinate): nothing to follow
            joint = model.joints[model.getJointId(mimic.name)]
            master = model.joints[model.getJointId(mimic.master)]
            if joint.nv != 1 or master.nv != 1:
                raise RobotError(
                    f"joint '{mimic.name}' mimics '{mimic.master}': only 1-DoF joints can "
                    "mimic or be mimicked"
                )
            k = names.index(mimic.master) if mimic.master in names else -1
            fixed = 0.0 if k >= 0 else _angle(neutral, master.idx_q, master.nq)
            self._rows.append(_Row(mimic.name, joint.idx_q, joint.nq == 2, joint.idx_v, k,
                                   mimic.multiplier, mimic.offset, fixed))

    def __bool__(self) -> bool:
        return bool(self._rows)

    def apply(self, full: FloatArray, q: FloatArray) -> None:
        """Write every mimic joint's value into the full configuration ``full`` (nq,)."""
        for r in self._rows:
            value = r.multiplier * (q[r.master] if r.master >= 0 else r.fixed) + r.offset
            if r.pair:
                full[r.iq], full[r.iq + 1] = math.cos(value), math.sin(value)
            else:
                full[r.iq] = value

    def apply_batch(self, full: FloatArray, q: FloatArray) -> None:
        """`apply` for a batch: full configurations (N, nq), planned positions (N, n)."""
        for r in self._rows:
            value = r.multiplier * (q[:, r.master] if r.master >= 0 else r.fixed) + r.offset
            if r.pair:
                full[:, r.iq], full[:, r.iq + 1] = np.cos(value), np.sin(value)
            else:
                full[:, r.iq] = value

    def followers(self) -> tuple[NDArray[np.intp], NDArray[np.intp], FloatArray]:
        """The mimics of planned joints: velocity indices, master indices, multipliers.

        Each (k,): mimic ``iv`` moves at ``multiplier * qd[master]`` (and accelerates at
        ``multiplier * qdd[master]``); a generalized force on it reaches the master times
        the multiplier (virtual work). Mimics of unplanned joints stay still.
        """
        rows = [r for r in self._rows if r.master >= 0]
        return (
            np.array([r.iv for r in rows], dtype=np.intp),
            np.array([r.master for r in rows], dtype=np.intp),
            np.array([r.multiplier for r in rows], dtype=float),
        )

    def fold_jacobian(self, full_jacobian: FloatArray, planned: FloatArray) -> None:
        """Chain rule: fold each mimic's Jacobian column into its planned master's.

        Adds column ``iv`` of ``full_jacobian`` (6, nv), times the multiplier, to the
        master's column of ``planned`` (6, n_joints), in place.
        """
        for r in self._rows:
            if r.master >= 0:
                planned[:, r.master] += r.multiplier * full_jacobian[:, r.iv]

    def master_limits(
        self, model: Any, lower: FloatArray, upper: FloatArray, velocity: FloatArray
    ) -> None:
        """Tighten the planned masters' limits (in place) so that every mimic keeps its own.

        From ``lo_m <= multiplier * q + offset <= hi_m`` and ``|v_m| = |multiplier| |v|``.
        """
        for r in self._rows:
            if r.master < 0 or r.multiplier == 0.0:
                continue
            k = r.master
            if not r.pair:
                a = (float(model.lowerPositionLimit[r.iq]) - r.offset) / r.multiplier
                b = (float(model.upperPositionLimit[r.iq]) - r.offset) / r.multiplier
                lower[k] = max(lower[k], min(a, b))
                upper[k] = min(upper[k], max(a, b))
            v_m = float(model.velocityLimit[r.iv])
            if math.isfinite(v_m) and v_m > 0:
                velocity[k] = min(velocity[k], v_m / abs(r.multiplier))


def _angle(neutral: FloatArray, iq: int, nq: int) -> float:
    if nq == 2:
        return math.atan2(float(neutral[iq + 1]), float(neutral[iq]))
    return float(neutral[iq])
