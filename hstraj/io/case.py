"""Planning cases: the TOML case-file format, parsed and checked into a `Case`.

A case names the robot, the planned joints, the limits, the boundary conditions and the
via points (Cartesian tool poses or joint positions). See
``hstraj/data/qh165_spot_weld.toml`` for a complete example. Every angle in a file is in
``angle_unit`` ("deg" or "rad"); the `Case` holds radians. The unit applies to angles only:
the entries of a prismatic joint are metres (m/s, m/s^2, m/s^3) in either unit
(`Case.with_linear_joints` applies this once the robot says which joints are prismatic).
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hstraj.errors import CaseError
from hstraj.io.files import MAX_CASE_BYTES, FileProblem, read_bounded
from hstraj.kinematics.payload import Payload
from hstraj.kinematics.urdf import ERD_PREFIX
from hstraj.timing.limits import Boundary

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

FloatArray = NDArray[np.float64]

DATA_DIR = Path(__file__).resolve().parent.parent / "data"

_TOP_KEYS = {
    "name", "angle_unit", "robot", "limits", "boundary", "ik", "via_points", "reference", "payload"
}
_ROBOT_KEYS = {"urdf", "base_frame", "tip_frame", "joint_names", "dh", "joint_limits"}
_DH_KEYS = {"a", "alpha", "d", "theta_offset"}
_JOINT_LIMIT_KEYS = {"lower", "upper", "max_velocity"}
_LIMIT_KEYS = {"velocity", "acceleration", "jerk", "torque"}
_PAYLOAD_KEYS = {"mass", "com", "inertia"}
#: ``[limits] torque = "urdf"``: the URDF's effort limits.
TORQUE_FROM_URDF = "urdf"
_BOUNDARY_KEYS = {"start_velocity", "end_velocity", "start_acceleration", "end_acceleration"}
_IK_KEYS = {"seed"}


@dataclass(frozen=True)
class DHTable:
    """Standard (distal) D-H table: T_i = Rz(theta_i + offset_i) Tz(d_i) Tx(a_i) Rx(alpha_i).

    Attributes:
        a: link lengths (n,) [m].
        alpha: link twists (n,) [rad].
        d: link offsets (n,) [m].
        theta_offset: joint angle offsets (n,) [rad].
    """

    a: FloatArray
    alpha: FloatArray
    d: FloatArray
    theta_offset: FloatArray


@dataclass(frozen=True)
class RobotSpec:
    """Where the robot comes from and which part of it is planned.

    Attributes:
        urdf: absolute URDF path, or ``example-robot-data:NAME``.
        base_frame: frame the tool poses are expressed in (None: the robot's root).
        tip_frame: frame whose pose the Cartesian via points give (None: the chain's last).
        joint_names: planned joints (None: every 1-DoF joint of the model).
        dh: the D-H table, when the case gives one (documentation and FK reference).
        position_lower: override of the URDF lower joint limits (n,) [rad], or None.
        position_upper: override of the URDF upper joint limits (n,) [rad], or None.
        max_velocity: override of the URDF velocity limits (n,) [rad/s], or None.
    """

    urdf: str
    base_frame: str | None = None
    tip_frame: str | None = None
    joint_names: tuple[str, ...] | None = None
    dh: DHTable | None = None
    position_lower: FloatArray | None = None
    position_upper: FloatArray | None = None
    max_velocity: FloatArray | None = None


@dataclass(frozen=True)
class Case:
    """A planning case, in radians, metres and seconds.

    Exactly one of ``via_q`` (joint via points) and ``via_xyz``/``via_rpy`` (Cartesian via
    points) is set.

    Attributes:
        name: case name (used for the output folder).
        robot: the robot and planned joints.
        velocity: planning velocity limits (n,) [rad/s], or None to use the URDF's.
        acceleration: planning acceleration limits (n,) [rad/s^2].
        jerk: planning jerk limits (n,) [rad/s^3].
        boundary: start/end velocity and acceleration, or None for rest to rest.
        ik_seed: IK start for the first via point (n,) [rad], or None (robot's neutral).
        via_q: joint via points (n_via, n) [rad], or None.
        via_xyz: tool positions (n_via, 3) [m] in the base frame, or None.
        via_rpy: tool orientations as URDF roll-pitch-yaw (n_via, 3) [rad], or None.
        path: the file the case was read from, or None.
        reference: the raw ``[reference]`` table (checked answers; never used to plan).
        torque: torque limits (n,) [N m] (revolute) or [N] (prismatic), ``"urdf"`` for the
            URDF's effort limits, or None (no torque limit).
        payload: the payload carried by the tip frame, or None.
    """

    name: str
    robot: RobotSpec
    acceleration: FloatArray
    jerk: FloatArray
    velocity: FloatArray | None = None
    boundary: Boundary | None = None
    ik_seed: FloatArray | None = None
    via_q: FloatArray | None = None
    via_xyz: FloatArray | None = None
    via_rpy: FloatArray | None = None
    path: Path | None = None
    reference: dict[str, Any] = field(default_factory=dict)
    torque: FloatArray | str | None = None
    payload: Payload | None = None
    angle_unit: str = "rad"
    file_values: dict[str, FloatArray] = field(default_factory=dict, repr=False)

    def with_linear_joints(self, linear: Sequence[bool]) -> Case:
        """This case with prismatic joints' entries as written, in metres (`io.case_units`)."""
        from hstraj.io.case_units import with_linear_joints

        return with_linear_joints(self, linear)

    @property
    def n_via(self) -> int:
        """Number of via points."""
        pts = self.via_q if self.via_q is not None else self.via_xyz
        return 0 if pts is None else int(pts.shape[0])

    @property
    def is_cartesian(self) -> bool:
        """True when the via points are tool poses (they need inverse kinematics)."""
        return self.via_q is None


def bundled_case_path(name: str = "qh165_spot_weld") -> Path:
    """Path of a case shipped inside the package (``hstraj/data/NAME.toml``)."""
    path = DATA_DIR / f"{name}.toml"
    if not path.is_file():
        shipped = sorted(p.stem for p in DATA_DIR.glob("*.toml"))
        raise CaseError(f"no bundled case '{name}'; bundled cases: {', '.join(shipped)}")
    return path


def bundled_robot_path(name: str = "qh165") -> Path:
    """Path of a robot URDF shipped inside the package (``hstraj/data/robots/NAME.urdf``)."""
    path = DATA_DIR / "robots" / f"{name}.urdf"
    if not path.is_file():
        shipped = sorted(p.stem for p in (DATA_DIR / "robots").glob("*.urdf"))
        raise CaseError(f"no bundled robot '{name}'; bundled robots: {', '.join(shipped)}")
    return path


def load_case(path: str | Path) -> Case:
    """Read and check a TOML case file.

    Args:
        path: the case file.

    Returns:
        The parsed case, angles converted to radians.

    Raises:
        CaseError: the file is missing or malformed; the message names the file, the key
            and the problem.
    """
    if isinstance(path, bool) or not isinstance(path, (str, os.PathLike)):
        raise CaseError(f"the case path must be a str or os.PathLike, got {type(path).__name__}")
    path = Path(path)
    try:
        raw = read_bounded(path, MAX_CASE_BYTES)
    except FileProblem as exc:
        if exc.kind in ("missing", "special", "large"):
            raise CaseError(exc.reason, file=path) from None
        raise CaseError(f"cannot read the file ({exc.reason})", file=path) from None
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise CaseError("not UTF-8 text; a case file is TOML", file=path) from None
    except tomllib.TOMLDecodeError as exc:
        raise CaseError(f"malformed TOML: {exc}", file=path) from None
    except RecursionError:
        raise CaseError("malformed TOML: nested too deeply", file=path) from None
    return case_from_dict(data, file=path)


def case_from_dict(data: dict[str, Any], *, file: Path | None = None) -> Case:
    """Check a case given as a dict (the TOML structure) and build a `Case`.

    Args:
        data: the case, structured as the TOML file is.
        file: where it came from (for messages and relative URDF paths), or None.

    Raises:
        CaseError: naming the key and the problem.
    """
    p = _Parser(file)
    if not isinstance(data, dict):
        raise p.error("a case must be a table of keys")
    p.check_keys(data, _TOP_KEYS, "")

    name = data.get("name", file.stem if file is not None else "case")
    if not isinstance(name, str) or not name.strip():
        raise p.error("must be a non-empty string", "name")

    unit = data.get("angle_unit")
    if unit is None:
        raise p.error('missing; set angle_unit = "deg" or "rad"', "angle_unit")
    if unit not in ("deg", "rad"):
        raise p.error(f'must be "deg" or "rad", got {unit!r}', "angle_unit")
    ang = math.pi / 180.0 if unit == "deg" else 1.0

    robot = _robot_spec(data, p, ang, file)

    limits = p.table(data, "limits", required=True)
    p.check_keys(limits, _LIMIT_KEYS, "limits")
    velocity = p.joint_vector(limits, "velocity", "limits.velocity", scale=ang, positive=True)
    acceleration = p.required_joint_vector(
        limits, "acceleration", "limits.acceleration", scale=ang, positive=True
    )
    jerk = p.required_joint_vector(limits, "jerk", "limits.jerk", scale=ang, positive=True)
    torque = _torque_limits(limits, p)
    payload = _payload(data, p)

    boundary = _boundary(data, p, ang)

    ik_seed = None
    if "ik" in data:
        ik = p.table(data, "ik")
        p.check_keys(ik, _IK_KEYS, "ik")
        ik_seed = p.joint_vector(ik, "seed", "ik.seed", scale=ang)

    via_q, via_xyz, via_rpy = _via_points(data, p, ang)

    reference = data.get("reference", {})
    if not isinstance(reference, dict):
        raise p.error("must be a table", "reference")

    return Case(
        name=name.strip(),
        robot=robot,
        velocity=velocity,
        acceleration=acceleration,
        jerk=jerk,
        boundary=boundary,
        ik_seed=ik_seed,
        via_q=via_q,
        via_xyz=via_xyz,
        via_rpy=via_rpy,
        path=file,
        reference=reference,
        torque=torque,
        payload=payload,
        angle_unit=unit,
        file_values=p.raw,
    )


def _robot_spec(data: dict[str, Any], p: _Parser, ang: float, file: Path | None) -> RobotSpec:
    """The [robot] table (sets ``p.n`` when it names the joints)."""
    robot_tbl = p.table(data, "robot", required=True)
    p.check_keys(robot_tbl, _ROBOT_KEYS, "robot")
    urdf = _resolve_urdf(p.string(robot_tbl, "urdf", "robot.urdf", required=True) or "", file, p)
    joint_names = robot_tbl.get("joint_names")
    if joint_names is not None:
        if (
            not isinstance(joint_names, list)
            or not joint_names
            or not all(isinstance(j, str) and j for j in joint_names)
        ):
            raise p.error("must be a non-empty list of joint-name strings", "robot.joint_names")
        if len(set(joint_names)) != len(joint_names):
            raise p.error("lists a joint twice", "robot.joint_names")
        joint_names = tuple(joint_names)
    p.n = len(joint_names) if joint_names is not None else None

    dh = None
    if "dh" in robot_tbl:
        dh_tbl = p.table(robot_tbl, "dh", prefix="robot")
        p.check_keys(dh_tbl, _DH_KEYS, "robot.dh")
        cols = {k: p.required_vector(dh_tbl, k, f"robot.dh.{k}") for k in sorted(_DH_KEYS)}
        lengths = {len(v) for v in cols.values()}
        if len(lengths) != 1:
            raise p.error("a, alpha, d and theta_offset must have the same length", "robot.dh")
        dh = DHTable(
            a=cols["a"],
            alpha=cols["alpha"] * ang,
            d=cols["d"],
            theta_offset=cols["theta_offset"] * ang,
        )

    lower = upper = max_vel = None
    if "joint_limits" in robot_tbl:
        jl = p.table(robot_tbl, "joint_limits", prefix="robot")
        p.check_keys(jl, _JOINT_LIMIT_KEYS, "robot.joint_limits")
        lower = p.joint_vector(jl, "lower", "robot.joint_limits.lower", scale=ang)
        upper = p.joint_vector(jl, "upper", "robot.joint_limits.upper", scale=ang)
        max_vel = p.joint_vector(
            jl, "max_velocity", "robot.joint_limits.max_velocity", scale=ang, positive=True
        )
        # (vectors of different lengths are named by the planner's joint-count check)
        if (lower is not None and upper is not None and lower.shape == upper.shape
                and np.any(lower >= upper)):
            bad = [int(i) for i in np.flatnonzero(lower >= upper)]
            raise p.error(
                f"lower must be below upper; not so for joints {bad}", "robot.joint_limits"
            )

    robot = RobotSpec(
        urdf=urdf,
        base_frame=p.string(robot_tbl, "base_frame", "robot.base_frame"),
        tip_frame=p.string(robot_tbl, "tip_frame", "robot.tip_frame"),
        joint_names=joint_names,
        dh=dh,
        position_lower=lower,
        position_upper=upper,
        max_velocity=max_vel,
    )
    return robot


def _boundary(data: dict[str, Any], p: _Parser, ang: float) -> Boundary | None:
    """The [boundary] table, or None (rest to rest)."""
    boundary = None
    if "boundary" in data:
        b = p.table(data, "boundary")
        p.check_keys(b, _BOUNDARY_KEYS, "boundary")
        vecs = {k: p.joint_vector(b, k, f"boundary.{k}", scale=ang) for k in sorted(_BOUNDARY_KEYS)}
        given = {k: v.shape[0] for k, v in vecs.items() if v is not None}
        if p.n is None and not given:
            boundary = None
        else:
            if len(set(given.values())) > 1:  # only without robot.joint_names (else checked)
                raise p.error(
                    "the boundary vectors differ in length ("
                    + ", ".join(f"{k}: {n}" for k, n in given.items())
                    + "); give one entry per planned joint in each",
                    "boundary",
                )
            zeros = np.zeros(p.n if p.n is not None else next(iter(given.values())))

            def pick(key: str) -> FloatArray:
                vec = vecs[key]
                return zeros if vec is None else vec

            boundary = Boundary(
                pick("start_velocity"),
                pick("end_velocity"),
                pick("start_acceleration"),
                pick("end_acceleration"),
            )
    return boundary


def _torque_limits(limits: dict[str, Any], p: _Parser) -> FloatArray | str | None:
    """``[limits] torque``: a per-joint list [N m or N] (no angle unit), or "urdf"."""
    value = limits.get("torque")
    if isinstance(value, str):
        if value != TORQUE_FROM_URDF:
            raise p.error(
                f'must be a list of limits [N m or N] or "urdf", got {value!r}', "limits.torque"
            )
        return value
    return p.joint_vector(limits, "torque", "limits.torque", positive=True)


def _payload(data: dict[str, Any], p: _Parser) -> Payload | None:
    """``[payload]``: mass [kg], com [m] in the tip frame, optional inertia [kg m^2]."""
    if "payload" not in data:
        return None
    tbl = p.table(data, "payload")
    p.check_keys(tbl, _PAYLOAD_KEYS, "payload")
    if "mass" not in tbl:
        raise p.error("missing; give the payload mass [kg]", "payload.mass")
    com = p.vector(tbl, "com", "payload.com")
    inertia = p.vector(tbl, "inertia", "payload.inertia")
    try:
        return Payload(tbl["mass"], com, inertia)  # type: ignore[arg-type]  # None: zeros
    except CaseError as exc:
        raise p.error(exc.problem, exc.key) from None


def _via_points(
    data: dict[str, Any], p: _Parser, ang: float
) -> tuple[FloatArray | None, FloatArray | None, FloatArray | None]:
    pts = data.get("via_points")
    if pts is None:
        raise p.error(
            "missing; give at least two [[via_points]] tables, each with xyz and rpy "
            "(a tool pose) or q (joint positions)",
            "via_points",
        )
    if not isinstance(pts, list) or not all(isinstance(v, dict) for v in pts):
        raise p.error("must be an array of tables ([[via_points]])", "via_points")
    if len(pts) < 2:
        raise p.error(f"needs at least two via points, got {len(pts)}", "via_points")
    kinds = set()
    for i, v in enumerate(pts):
        key = f"via_points[{i}]"
        keys = set(v)
        if keys == {"q"}:
            kinds.add("q")
        elif keys == {"xyz", "rpy"}:
            kinds.add("pose")
        else:
            raise p.error(
                f"must hold either q = [...] or both xyz = [...] and rpy = [...]; "
                f"got keys {sorted(keys)}",
                key,
            )
    if len(kinds) > 1:
        raise p.error(
            "mixes joint (q) and Cartesian (xyz, rpy) via points; use one kind", "via_points"
        )
    if kinds == {"q"}:
        rows = [p.required_joint_vector(v, "q", f"via_points[{i}].q", scale=ang)
                for i, v in enumerate(pts)]
        short = [i for i, r in enumerate(rows) if r.shape[0] != rows[0].shape[0]]
        if short:  # only without robot.joint_names (else checked against them)
            raise p.error(
                f"has {rows[short[0]].shape[0]} entries but via_points[0].q has "
                f"{rows[0].shape[0]}; give one entry per planned joint in every via point",
                f"via_points[{short[0]}].q",
            )
        return np.array(rows, dtype=float), None, None
    xyz = np.array([p.fixed_vector(v, "xyz", f"via_points[{i}].xyz", 3) for i, v in enumerate(pts)])
    rpy = np.array([p.fixed_vector(v, "rpy", f"via_points[{i}].rpy", 3) for i, v in enumerate(pts)])
    return None, xyz, rpy * ang


def _resolve_urdf(urdf: str, file: Path | None, p: _Parser) -> str:
    if urdf.startswith(ERD_PREFIX):
        if not urdf[len(ERD_PREFIX):].strip():
            raise p.error("names no robot after 'example-robot-data:'", "robot.urdf")
        return urdf
    try:
        given = Path(urdf).expanduser()
    except RuntimeError:  # "~user/..." of a user without a home folder
        raise p.error(f"cannot expand '~' in {urdf!r}: no such home folder", "robot.urdf") from None
    if given.is_absolute():
        candidates = [given]
    else:
        candidates = []
        if file is not None:
            candidates.append(file.resolve().parent / given)
        candidates += [Path.cwd() / given, DATA_DIR / given]
    for c in candidates:
        try:
            if c.is_file():
                return str(c.resolve())
            special = c.exists() and not c.is_dir()
        except (OSError, ValueError):  # a name too long for the file system, a NUL byte
            continue
        if special:  # a FIFO, a device: never read it (it may hang)
            raise p.error(f"'{c}' is not a regular file (a FIFO or a device)", "robot.urdf")
    tried = ", ".join(str(c) for c in candidates)
    raise p.error(
        f"URDF file not found (tried {tried}); give a path relative to the case file or the "
        "project root, or 'example-robot-data:NAME'",
        "robot.urdf",
    )


class _Parser:
    """Typed accessors that raise `CaseError` naming the file and key."""

    def __init__(self, file: Path | None) -> None:
        self.file = file
        # Number of planned joints when the case names them (robot.joint_names). Without
        # names only the robot knows how many joints it plans: the lengths of the per-joint
        # vectors are then checked against it when the case is planned
        # (`hstraj.planner.check_joint_counts`), so that the short vector is the one named.
        self.n: int | None = None
        self.raw: dict[str, FloatArray] = {}  # per-joint vectors as written, by dotted key

    def error(self, problem: str, key: str | None = None) -> CaseError:
        return CaseError(problem, file=self.file, key=key)

    def check_keys(self, tbl: dict[str, Any], allowed: set[str], prefix: str) -> None:
        unknown = sorted(set(tbl) - allowed)
        if unknown:
            where = f"{prefix}." if prefix else ""
            raise self.error(
                f"unknown key(s) {', '.join(where + k for k in unknown)}; "
                f"known keys here: {', '.join(sorted(allowed))}",
                prefix or None,
            )

    def table(
        self, tbl: dict[str, Any], key: str, *, prefix: str = "", required: bool = False
    ) -> dict[str, Any]:
        full = f"{prefix}.{key}" if prefix else key
        if key not in tbl:
            if required:
                raise self.error(f"missing table [{full}]", full)
            return {}
        value = tbl[key]
        if not isinstance(value, dict):
            raise self.error(f"must be a table [{full}]", full)
        return value

    def string(
        self, tbl: dict[str, Any], key: str, full: str, *, required: bool = False
    ) -> str | None:
        if key not in tbl:
            if required:
                raise self.error("missing", full)
            return None
        value = tbl[key]
        if not isinstance(value, str) or not value:
            raise self.error(f"must be a non-empty string, got {value!r}", full)
        return value

    def vector(
        self, tbl: dict[str, Any], key: str, full: str, *, required: bool = False
    ) -> FloatArray | None:
        if key not in tbl:
            if required:
                raise self.error("missing", full)
            return None
        value = tbl[key]
        if not isinstance(value, list) or not value:
            raise self.error(f"must be a non-empty list of numbers, got {value!r}", full)
        for i, x in enumerate(value):
            if isinstance(x, bool) or not isinstance(x, (int, float)):
                raise self.error(f"entry {i} is not a number: {x!r}", full)
            if not math.isfinite(x):
                raise self.error(f"entry {i} is {x}; every entry must be finite", full)
        return np.array(value, dtype=float)

    def required_vector(self, tbl: dict[str, Any], key: str, full: str) -> FloatArray:
        vec = self.vector(tbl, key, full, required=True)
        if vec is None:  # vector() raised already; this keeps the type checker informed
            raise self.error("missing", full)
        return vec

    def fixed_vector(self, tbl: dict[str, Any], key: str, full: str, size: int) -> FloatArray:
        vec = self.required_vector(tbl, key, full)
        if vec.shape[0] != size:
            raise self.error(f"must have {size} entries, got {vec.shape[0]}", full)
        return vec

    def required_joint_vector(
        self,
        tbl: dict[str, Any],
        key: str,
        full: str,
        *,
        scale: float = 1.0,
        positive: bool = False,
    ) -> FloatArray:
        vec = self.joint_vector(tbl, key, full, scale=scale, positive=positive, required=True)
        if vec is None:
            raise self.error("missing", full)
        return vec

    def joint_vector(
        self,
        tbl: dict[str, Any],
        key: str,
        full: str,
        *,
        scale: float = 1.0,
        positive: bool = False,
        required: bool = False,
    ) -> FloatArray | None:
        """A per-joint vector: its length must match every other per-joint vector."""
        vec = self.vector(tbl, key, full, required=required)
        if vec is None:
            return None
        if self.n is not None and vec.shape[0] != self.n:
            raise self.error(
                f"has {vec.shape[0]} entries but the case plans {self.n} joints; "
                "give one entry per planned joint",
                full,
            )
        if positive and np.any(vec <= 0):
            bad = [int(i) for i in np.flatnonzero(vec <= 0)]
            raise self.error(f"must be > 0 for every joint; entries {bad} are not", full)
        self.raw[full] = vec  # as written: prismatic joints' entries are metres
        return vec * scale
