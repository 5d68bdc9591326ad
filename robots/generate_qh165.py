"""Build robots/qh165.urdf (and its packaged copy) from the case file's D-H table.

Usage (from the project root)::

    .venv/bin/python robots/generate_qh165.py                 # rewrite both committed copies
    .venv/bin/python robots/generate_qh165.py --case C.toml --output /tmp/qh165.urdf

The URDF is assembled with yourdfpy objects (Robot, Link, Joint, Visual, Inertial, ...)
and serialised with ``URDF.write_xml``; every number is then rewritten with 12 significant
digits so that a re-run reproduces the committed file byte for byte on any machine (the
last bits of the matrix-to-rpy conversion may differ between CPUs, 12 digits do not).

Kinematics. The standard D-H chain ``T_i = Rz(theta_i + offset_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``
becomes URDF joints as follows: the frame of ``link_i`` is D-H frame ``i-1`` turned by the
joint, ``F_{i-1} Rz(q_i + offset_i)``, with ``z`` the joint axis. So

- ``joint_1`` origin (in ``base_link`` = D-H frame 0) is ``Rz(offset_1)``;
- ``joint_i`` origin (in ``link_{i-1}``) is
  ``Tz(d_{i-1}) Tx(a_{i-1}) Rx(alpha_{i-1}) Rz(offset_i)``;
- the fixed ``joint_6-tool0`` origin (in ``link_6``) is ``Tz(d_6) Tx(a_6) Rx(alpha_6)``,

so ``tool0`` is D-H frame 6 (the flange) exactly, for every q.

Geometry and inertia are estimates (the QH165's own drawings are not public): boxes and
cylinders sized from the link lengths, in industrial orange and dark grey. Each link's mass
and inertia are those of its primitives filled with an effective density (``DENSITY``):
a cast link is a hollow shell, so the density of the solid envelope is well below steel's.
The value puts the arm at about 1.1 t, the class of a 165 kg-payload spot-welding arm.
Joint efforts are estimates of that class too (``EFFORT``); nothing in hstraj uses them.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yourdfpy
from lxml import etree

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # run as a script from a source tree: import hstraj from here

from hstraj.io.atomic import atomic_write_bytes  # noqa: E402
from hstraj.kinematics.dh import dh_transform  # noqa: E402

DEFAULT_CASE = ROOT / "hstraj" / "data" / "qh165_spot_weld.toml"
DEFAULT_OUTPUTS = (
    ROOT / "robots" / "qh165.urdf",
    ROOT / "hstraj" / "data" / "robots" / "qh165.urdf",  # the copy an installed package uses
)

ROBOT_NAME = "qh165"
# Estimates (see the module docstring).
DENSITY = 2100.0  # kg/m^3, effective density of a link's solid envelope
EFFORT = (11000.0, 11000.0, 5000.0, 950.0, 950.0, 460.0)  # N m, joints 1..6

ORANGE = yourdfpy.Material(
    name="orange", color=yourdfpy.Color(rgba=np.array([0.95, 0.45, 0.05, 1.0]))
)
GREY = yourdfpy.Material(name="dark_grey", color=yourdfpy.Color(rgba=np.array([0.2, 0.2, 0.22, 1])))

# Every attribute of the written URDF that holds numbers; they get the fixed formatting.
_NUMERIC_ATTRIBUTES = frozenset(
    {"xyz", "rpy", "size", "radius", "length", "rgba", "value", "effort", "velocity", "lower",
     "upper", "ixx", "ixy", "ixz", "iyy", "iyz", "izz"}
)


@dataclass(frozen=True)
class Part:
    """One primitive of a link: a box (size x, y, z) or a cylinder (radius, length along z).

    ``xyz`` is its centre and ``rpy`` its orientation in the link frame [m], [rad].
    """

    name: str
    shape: str  # "box" | "cylinder"
    dims: tuple[float, ...]
    xyz: tuple[float, ...]
    rpy: tuple[float, ...]
    material: yourdfpy.Material


def _rpy_matrix(rpy: Sequence[float]) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp = math.cos(r), math.sin(r), math.cos(p), math.sin(p)
    cy, sy = math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _pose(xyz: Sequence[float] | np.ndarray, rpy: Sequence[float]) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3] = _rpy_matrix(rpy)
    pose[:3, 3] = xyz
    return pose


def _volume_and_inertia(part: Part) -> tuple[float, np.ndarray]:
    """Volume [m^3] and inertia per unit density about the part's centre, in its own axes."""
    if part.shape == "box":
        x, y, z = part.dims
        v = x * y * z
        return v, v / 12.0 * np.diag([y * y + z * z, x * x + z * z, x * x + y * y])
    r, h = part.dims
    v = math.pi * r * r * h
    side = v * (3.0 * r * r + h * h) / 12.0
    return v, np.diag([side, side, v * r * r / 2.0])


def _inertial(parts: Sequence[Part]) -> yourdfpy.Inertial:
    """Mass, centre of mass and inertia (about the COM, link axes) of a link's primitives."""
    masses, centres, inertias = [], [], []
    for part in parts:
        volume, unit_inertia = _volume_and_inertia(part)
        rot = _rpy_matrix(part.rpy)
        masses.append(DENSITY * volume)
        centres.append(np.array(part.xyz))
        inertias.append(DENSITY * rot @ unit_inertia @ rot.T)
    mass = float(sum(masses))
    com = np.sum([m * c for m, c in zip(masses, centres, strict=True)], axis=0) / mass
    inertia = np.zeros((3, 3))
    for m, c, i_c in zip(masses, centres, inertias, strict=True):
        r = c - com  # parallel-axis theorem
        inertia += i_c + m * (r @ r * np.eye(3) - np.outer(r, r))
    return yourdfpy.Inertial(origin=_pose(com, (0.0, 0.0, 0.0)), mass=mass, inertia=inertia)


def _geometry(part: Part) -> yourdfpy.Geometry:
    if part.shape == "box":
        return yourdfpy.Geometry(box=yourdfpy.Box(size=np.array(part.dims)))
    return yourdfpy.Geometry(cylinder=yourdfpy.Cylinder(radius=part.dims[0], length=part.dims[1]))


def _link(name: str, parts: Sequence[Part]) -> yourdfpy.Link:
    visuals = [
        yourdfpy.Visual(
            name=p.name,
            origin=_pose(p.xyz, p.rpy),
            geometry=_geometry(p),
            material=yourdfpy.Material(name=p.material.name),  # refers to the robot's material
        )
        for p in parts
    ]
    collisions = [
        yourdfpy.Collision(name=p.name, origin=_pose(p.xyz, p.rpy), geometry=_geometry(p))
        for p in parts
    ]
    return yourdfpy.Link(
        name=name, inertial=_inertial(parts), visuals=visuals, collisions=collisions
    )


def _box(name: str, size: tuple[float, ...], xyz: tuple[float, ...], colour: yourdfpy.Material,
         rpy: tuple[float, ...] = (0.0, 0.0, 0.0)) -> Part:
    return Part(name, "box", size, xyz, rpy, colour)


def _cyl(name: str, radius: float, length: float, xyz: tuple[float, ...],
         colour: yourdfpy.Material, rpy: tuple[float, ...] = (0.0, 0.0, 0.0)) -> Part:
    return Part(name, "cylinder", (radius, length), xyz, rpy, colour)


def _link_parts(a: np.ndarray, d: np.ndarray) -> list[list[Part]]:
    """Primitives of base_link, link_1..link_6, sized from the D-H lengths.

    Frames (see the module docstring): link_i has its z on joint i's axis and reaches the
    next joint at (a_i, 0, d_i); the next axis is the link's y (alpha = -90 deg) or -y
    (alpha = +90 deg), or z (alpha = 0). The layout below assumes the QH165-class table
    (alphas -90, 0, -90, 90, -90, 0); other tables still get a correct kinematic chain.
    """
    s = float(a[1])  # upper-arm length: the scale of every cross-section
    h = 0.45 * d[0]  # pedestal height
    top = d[0] - 0.12 * s  # top of the turret
    fork = 0.3 * s  # length of the wrist fork along the forearm
    on_y = (-math.pi / 2, 0.0, 0.0)  # turns a cylinder (length along z) onto the y axis
    base = [
        _box("base_plate", (0.8 * s, 0.8 * s, 0.04), (0.0, 0.0, 0.02), GREY),
        _cyl("pedestal", 0.3 * s, h - 0.04, (0.0, 0.0, (h + 0.04) / 2), GREY),
    ]
    link1 = [
        _cyl("turret", 0.28 * s, top - h, (0.0, 0.0, (h + top) / 2), ORANGE),
        _box("shoulder", (a[0] + 0.3 * s, 0.36 * s, 0.24 * s), (a[0] / 2, 0.0, top), ORANGE),
        _cyl("j2_motor", 0.18 * s, 0.5 * s, (a[0], 0.0, d[0]), GREY, on_y),
    ]
    link2 = [
        _box("upper_arm", (a[1], 0.22 * s, 0.16 * s), (a[1] / 2, 0.0, 0.0), ORANGE),
        _cyl("j2_hub", 0.15 * s, 0.2 * s, (0.0, 0.0, 0.0), ORANGE),
        _cyl("j3_hub", 0.12 * s, 0.2 * s, (a[1], 0.0, 0.0), ORANGE),
    ]
    link3 = [
        _box("elbow", (a[2] + 0.22 * s, 0.5 * s, 0.26 * s), (a[2] / 2, 0.08 * s, 0.0), ORANGE),
        _cyl("j4_motor", 0.13 * s, 0.3 * s, (a[2], -0.2 * s, 0.0), GREY, on_y),
    ]
    link4 = [
        _cyl("forearm", 0.1 * s, d[3] - fork - 0.1 * s, (0.0, 0.0, (d[3] - fork + 0.1 * s) / 2),
             ORANGE),
        _box("fork_left", (0.16 * s, 0.04 * s, fork), (0.0, 0.12 * s, d[3] - fork / 2), ORANGE),
        _box("fork_right", (0.16 * s, 0.04 * s, fork), (0.0, -0.12 * s, d[3] - fork / 2), ORANGE),
    ]
    link5 = [
        _cyl("wrist_hub", 0.08 * s, 0.2 * s, (0.0, 0.0, 0.0), GREY),
        _cyl("j6_housing", 0.07 * s, 0.6 * d[5], (0.0, 0.3 * d[5], 0.0), ORANGE, on_y),
    ]
    link6 = [_cyl("flange", 0.075 * s, 0.4 * d[5], (0.0, 0.0, 0.8 * d[5]), GREY)]
    return [base, link1, link2, link3, link4, link5, link6]


def read_case(path: Path) -> dict[str, np.ndarray]:
    """D-H table [m, rad], joint ranges [rad] and datasheet speeds [rad/s] from a case TOML."""
    with open(path, "rb") as f:
        case = tomllib.load(f)
    robot = case["robot"]
    dh, lim = robot["dh"], robot["joint_limits"]
    if case.get("angle_unit", "deg") != "deg":
        raise SystemExit(f"{path}: this generator reads angle_unit = 'deg' cases only")
    return {
        "a": np.array(dh["a"], dtype=float),
        "alpha": np.radians(np.array(dh["alpha"], dtype=float)),
        "d": np.array(dh["d"], dtype=float),
        "theta_offset": np.radians(np.array(dh["theta_offset"], dtype=float)),
        "lower": np.radians(np.array(lim["lower"], dtype=float)),
        "upper": np.radians(np.array(lim["upper"], dtype=float)),
        "velocity": np.radians(np.array(lim["max_velocity"], dtype=float)),
    }


def build_robot(table: dict[str, np.ndarray]) -> yourdfpy.Robot:
    """The yourdfpy Robot of the D-H table (see the module docstring for the frames)."""
    a, alpha, d, off = table["a"], table["alpha"], table["d"], table["theta_offset"]
    n = a.shape[0]
    if n != 6:
        raise SystemExit(f"the QH165 generator expects 6 D-H rows, got {n}")
    names = ["base_link"] + [f"link_{i + 1}" for i in range(n)]
    links = [_link(name, parts) for name, parts in zip(names, _link_parts(a, d), strict=True)]
    links.append(yourdfpy.Link(name="tool0"))
    joints = []
    for i in range(n):
        # The part of D-H row i-1 after its Rz (Tz Tx Rx), then row i's constant Rz offset.
        before = np.eye(4) if i == 0 else dh_transform(a[i - 1], alpha[i - 1], d[i - 1], 0.0)
        origin = before @ dh_transform(0.0, 0.0, 0.0, off[i])
        joints.append(
            yourdfpy.Joint(
                name=f"joint_{i + 1}",
                type="revolute",
                parent=names[i],
                child=names[i + 1],
                origin=origin,
                axis=np.array([0.0, 0.0, 1.0]),
                limit=yourdfpy.Limit(
                    effort=EFFORT[i],
                    velocity=float(table["velocity"][i]),
                    lower=float(table["lower"][i]),
                    upper=float(table["upper"][i]),
                ),
            )
        )
    joints.append(
        yourdfpy.Joint(
            name="joint_6-tool0",
            type="fixed",
            parent=names[-1],
            child="tool0",
            origin=dh_transform(a[-1], alpha[-1], d[-1], 0.0),
        )
    )
    return yourdfpy.Robot(name=ROBOT_NAME, links=links, joints=joints, materials=[ORANGE, GREY])


def _format_number(value: float) -> str:
    """12 significant digits, no negative zero: stable across machines, ample for 1e-9 m."""
    if abs(value) < 1e-12:
        return "0"
    return f"{value:.12g}"


def urdf_bytes(case_path: Path = DEFAULT_CASE) -> bytes:
    """The URDF text of a case file, exactly as committed (UTF-8 bytes)."""
    table = read_case(case_path)
    urdf = yourdfpy.URDF(robot=build_robot(table), build_scene_graph=False, load_meshes=False)
    tree = urdf.write_xml()
    for element in tree.iter():
        for key, text in element.attrib.items():
            if key in _NUMERIC_ATTRIBUTES:
                element.set(key, " ".join(_format_number(float(t)) for t in text.split()))
    root = tree.getroot()
    note = (
        f" Generated by robots/generate_qh165.py from {case_path.name}: do not edit by hand. "
        "Link frame i is D-H frame i-1 turned by joint i; tool0 is D-H frame 6 (the flange). "
        f"Masses and inertias: primitives at an estimated effective density of {DENSITY:g} "
        "kg/m^3; efforts are estimates too. "
    )
    root.insert(0, etree.Comment(note))
    return etree.tostring(tree, xml_declaration=True, encoding="utf-8", pretty_print=True)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", type=Path, default=DEFAULT_CASE, help="case TOML to read")
    parser.add_argument(
        "--output", type=Path, action="append", default=None,
        help="file to write (repeatable); default: robots/qh165.urdf and its packaged copy",
    )
    args = parser.parse_args(argv)
    data = urdf_bytes(args.case)
    for path in args.output or DEFAULT_OUTPUTS:
        atomic_write_bytes(path, data)
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
