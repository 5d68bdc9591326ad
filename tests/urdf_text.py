"""Small test robots written as URDF text (no downloads, no files shipped).

`chain_urdf` builds a serial chain of any mix of revolute, prismatic and continuous joints,
optionally with a ``<mimic>`` joint, with or without visual and collision geometry. Every
link is 0.3 m along z from its parent; joint ``k`` turns (or slides) about z for even
``k`` and about y for odd ``k``, so the tip pose has a closed form the tests can check.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

LINK = 0.3  # [m] offset of every joint from its parent link, along z


@dataclass(frozen=True)
class J:
    """One joint of a test chain: name, URDF type, limits ([rad] or [m]), velocity limit."""

    name: str
    kind: str = "revolute"  # revolute | prismatic | continuous
    lower: float = -2.0
    upper: float = 2.0
    velocity: float = 2.0
    mimic: tuple[str, float, float] | None = None  # (master, multiplier, offset)


def axis(k: int) -> str:
    """Axis of joint ``k`` of a chain: z for even k, y for odd k."""
    return "0 0 1" if k % 2 == 0 else "0 1 0"


def chain_urdf(
    joints: Sequence[J],
    *,
    visual: bool = True,
    collision: bool = False,
    name: str = "test_arm",
) -> str:
    """A serial chain ``base -> l0 -> ... -> tool`` as URDF text."""
    geometry = '<geometry><cylinder radius="0.03" length="0.3"/></geometry>'
    parts = [f'<robot name="{name}">']
    for link in ["base", *(f"l{k}" for k in range(len(joints)))]:
        body = ""
        if visual:
            body += f"<visual>{geometry}</visual>"
        if collision:
            body += f"<collision>{geometry}</collision>"
        body += (
            '<inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" '
            'iyz="0" izz="0.01"/></inertial>'
        )
        parts.append(f'<link name="{link}">{body}</link>')
    parts.append('<link name="tool"/>')
    parent = "base"
    for k, j in enumerate(joints):
        child = f"l{k}"
        if j.kind == "continuous":
            limit = f'<limit velocity="{j.velocity}" effort="10"/>'
        else:
            limit = (
                f'<limit lower="{j.lower!r}" upper="{j.upper!r}" velocity="{j.velocity}" '
                'effort="10"/>'
            )
        mimic = ""
        if j.mimic is not None:
            mimic = (
                f'<mimic joint="{j.mimic[0]}" multiplier="{j.mimic[1]!r}" '
                f'offset="{j.mimic[2]!r}"/>'
            )
        parts.append(
            f'<joint name="{j.name}" type="{j.kind}"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="0 0 {LINK}"/><axis xyz="{axis(k)}"/>'
            f"{limit}{mimic}</joint>"
        )
        parent = child
    parts.append(
        f'<joint name="tool_joint" type="fixed"><parent link="{parent}"/><child link="tool"/>'
        f'<origin xyz="0.1 0 {LINK}"/></joint>'
    )
    parts.append("</robot>")
    return "\n".join(parts)


def write_robot(folder: Path, joints: Sequence[J], **kwargs: object) -> Path:
    """Write `chain_urdf` into ``folder/robot.urdf`` and return the path."""
    path = folder / "robot.urdf"
    path.write_text(chain_urdf(joints, **kwargs), encoding="utf-8")  # type: ignore[arg-type]
    return path


def joint_case(
    urdf: Path,
    q_via: Sequence[Sequence[float]],
    *,
    unit: str = "rad",
    joint_names: Sequence[str] | None = None,
    acceleration: Sequence[float] | None = None,
    jerk: Sequence[float] | None = None,
    velocity: Sequence[float] | None = None,
    name: str = "test",
    extra: str = "",
) -> str:
    """A joint-space case file (TOML text) for the robot at ``urdf``."""
    n = len(q_via[0])
    acc = acceleration if acceleration is not None else [2.0] * n
    jrk = jerk if jerk is not None else [5.0] * n

    def vec(values: Sequence[float]) -> str:
        return "[" + ", ".join(repr(float(v)) for v in values) + "]"

    lines = [f'name = "{name}"', f'angle_unit = "{unit}"', "", "[robot]", f'urdf = "{urdf}"']
    if joint_names is not None:
        lines.append("joint_names = [" + ", ".join(f'"{n}"' for n in joint_names) + "]")
    lines += ["", "[limits]", f"acceleration = {vec(acc)}", f"jerk = {vec(jrk)}"]
    if velocity is not None:
        lines.append(f"velocity = {vec(velocity)}")
    if extra:
        lines += ["", extra]
    for row in q_via:
        lines += ["", "[[via_points]]", f"q = {vec(row)}"]
    return "\n".join(lines) + "\n"
