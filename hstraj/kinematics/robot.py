"""The robot to plan: a Pinocchio model with its planned joints, base frame and tip frame.

`load_robot` reads a URDF file, or a robot of example-robot-data by name, into a `Robot`.
Before Pinocchio sees a URDF, `hstraj.kinematics.urdf` checks it (defusedxml, meshes inside
the robot's folders); Pinocchio then builds the model from those very bytes, so the file
cannot change in between. Only the modules of `hstraj.kinematics` import Pinocchio.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from collections.abc import Iterator, Sequence
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from hstraj.checks import float_array
from hstraj.errors import FrameNotFound, JointNotFound, RobotError
from hstraj.kinematics.example_robots import example_robot_urdf
from hstraj.kinematics.mimic import Mimic, Mimics, mimic_table
from hstraj.kinematics.urdf import (
    ERD_PREFIX,
    _checked_urdf,
    check_geometry_files,
    geometry_files,
)

FloatArray = NDArray[np.float64]

__all__ = ["Robot", "load_robot"]


@contextlib.contextmanager
def _captured_stderr() -> Iterator[list[str]]:
    """Capture what C++ code (urdfdom) prints on file descriptor 2, to put it in our errors."""
    out: list[str] = []
    try:
        fd = sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):
        fd = 2  # sys.stderr replaced (a test's capture, an IDE): C++ still writes to fd 2
    try:
        os.fstat(fd)
    except OSError:
        yield out  # no real stderr to redirect
        return
    sys.stderr.flush()
    saved = os.dup(fd)
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), fd)
        try:
            yield out
        finally:
            os.dup2(saved, fd)
            os.close(saved)
            tmp.seek(0)
            out.append(tmp.read().decode("utf-8", "replace"))


def _one_line(failure: str, log: Sequence[str]) -> str:
    """Pinocchio's message and what urdfdom printed, on one line."""
    return " ".join(" ".join([failure, *log]).split())


def _joint_kind(joint: Any) -> str | None:
    """'bounded' (1 coordinate), 'continuous' (cos, sin) or None (not a 1-DoF joint)."""
    if joint.nv != 1:
        return None
    if joint.nq == 1:
        return "bounded"
    if joint.nq == 2:
        return "continuous"
    return None


class Robot:
    """A Pinocchio model with the joints to plan and the frames the tool poses refer to.

    Build one with `load_robot`. The full model keeps every joint; the planned joints are a
    subset (in the order given), the others stay at their neutral value. Continuous joints
    (URDF ``continuous``: Pinocchio stores cos and sin) are planned by their angle and have
    infinite position limits. Mimic joints (URDF ``<mimic>``, see `hstraj.kinematics.mimic`)
    are never planned: they follow their master in every evaluation, and their limits are
    folded into their master's ``lower``/``upper``/``velocity_limit``.

    Attributes:
        model: the full ``pin.Model``.
        data: its ``pin.Data`` (scratch space, rewritten by every call).
        joint_names: planned joints, (n_joints,) tuple.
        n_joints: number of planned joints.
        base_frame: name of the frame poses are expressed in.
        tip_frame: name of the frame whose pose is planned (the tool).
        joint_kinds: "revolute", "prismatic" or "continuous" per planned joint (n_joints,).
        lower, upper: position limits of the planned joints (n_joints,) [rad] or [m]
            (``-inf``/``inf`` for continuous joints), narrowed where a mimic joint follows.
        velocity_limit: URDF velocity limits of the planned joints (n_joints,) [rad/s] or
            [m/s] (``inf`` where the URDF gives none), narrowed where a mimic joint follows.
        mimic_joints: ``{name: Mimic}`` of the model's mimic joints.
        source: what was loaded (a path or ``example-robot-data:NAME``).
        urdf_path: the URDF file.
        package_dirs: folders meshes are searched in (the URDF's folder first).
    """

    def __init__(
        self,
        model: Any,
        urdf_text: str,
        *,
        joint_names: Sequence[str],
        base_frame: str,
        tip_frame: str,
        source: str,
        urdf_path: Path,
        package_dirs: Sequence[Path],
        has_collision: bool,
        mimics: dict[str, Mimic] | None = None,
        geometry_files: dict[str, tuple[Path, ...]] | None = None,
    ) -> None:
        self.model = model
        self.data = model.createData()
        self.joint_names = tuple(joint_names)
        self.n_joints = len(self.joint_names)
        self.base_frame = base_frame
        self.tip_frame = tip_frame
        self.source = source
        self.urdf_path = urdf_path
        self.package_dirs = tuple(package_dirs)
        self._urdf_text = urdf_text
        self._has_collision = has_collision
        self._geometry_files = dict(geometry_files or {})
        self._base_id = model.getFrameId(base_frame)
        self._tip_id = model.getFrameId(tip_frame)
        self._base_fixed = model.frames[self._base_id].parentJoint == 0
        joints = [model.joints[model.getJointId(name)] for name in self.joint_names]
        kinds = [_joint_kind(j) for j in joints]
        self.joint_kinds: tuple[str, ...] = tuple(
            "continuous" if kind == "continuous" else _bounded_kind(j)
            for j, kind in zip(joints, kinds, strict=True)
        )
        self._v_idx = np.array([j.idx_v for j in joints], dtype=int)
        bounded = [k for k, kind in enumerate(kinds) if kind == "bounded"]
        continuous = [k for k, kind in enumerate(kinds) if kind == "continuous"]
        self._bounded = np.array(bounded, dtype=int)
        self._bounded_q = np.array([joints[k].idx_q for k in bounded], dtype=int)
        self._continuous = np.array(continuous, dtype=int)
        self._continuous_q = np.array([joints[k].idx_q for k in continuous], dtype=int)
        lower = np.full(self.n_joints, -np.inf)
        upper = np.full(self.n_joints, np.inf)
        lower[self._bounded] = model.lowerPositionLimit[self._bounded_q]
        upper[self._bounded] = model.upperPositionLimit[self._bounded_q]
        velocity = np.asarray(model.velocityLimit, dtype=float)[self._v_idx].copy()
        self._neutral = pin.neutral(model)
        self._neutral.setflags(write=False)
        self.mimic_joints: dict[str, Mimic] = dict(mimics or {})
        self._mimics = Mimics(model, self.mimic_joints, self.joint_names, self._neutral)
        self._mimics.master_limits(model, lower, upper, velocity)
        for arr in (lower, upper, velocity):
            arr.setflags(write=False)
        self.lower: FloatArray = lower
        self.upper: FloatArray = upper
        self.velocity_limit: FloatArray = velocity

    def __repr__(self) -> str:
        return (
            f"Robot(source={self.source!r}, joints={list(self.joint_names)}, "
            f"base_frame={self.base_frame!r}, tip_frame={self.tip_frame!r})"
        )

    @cached_property
    def visual_model(self) -> Any:
        """Visual geometry (``pin.GeometryModel``), built on first use (meshes load then)."""
        return self._geometry(pin.GeometryType.VISUAL)

    @cached_property
    def collision_model(self) -> Any:
        """Collision geometry (``pin.GeometryModel``), or None if the URDF has none."""
        return self._geometry(pin.GeometryType.COLLISION) if self._has_collision else None

    def _geometry(self, kind: Any) -> Any:
        # Sizes are bounded here, not at load: a plan without the animation never loads them.
        name = kind.name.lower()
        check_geometry_files(self._geometry_files.get(name, ()), str(self.urdf_path), name)
        dirs = [str(d) for d in self.package_dirs]
        with _captured_stderr() as log:
            try:
                return pin.buildGeomFromUrdfString(self.model, self._urdf_text, kind, None, dirs)
            except Exception as exc:  # Pinocchio raises plain RuntimeError/ValueError
                failure = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise RobotError(
            f"{self.urdf_path}: Pinocchio cannot build the {kind.name.lower()} geometry: "
            f"{_one_line(failure, log)}"
        )

    def neutral_full(self) -> FloatArray:
        """The model's neutral configuration (nq,), a fresh copy."""
        return self._neutral.copy()

    def full_configuration(self, q: ArrayLike) -> FloatArray:
        """Full configuration (nq,) with the planned joints at ``q`` (n_joints,), others neutral."""
        q = self._check_q(q)
        full = self._neutral.copy()
        full[self._bounded_q] = q[self._bounded]
        angles = q[self._continuous]
        full[self._continuous_q] = np.cos(angles)
        full[self._continuous_q + 1] = np.sin(angles)
        self._mimics.apply(full, q)
        return full

    def full_configurations(self, q: ArrayLike) -> FloatArray:
        """Full configurations (N, nq) of planned positions ``q`` (N, n_joints), others neutral."""
        qs = float_array(q, "q", RobotError)
        if qs.ndim != 2 or qs.shape[1] != self.n_joints:
            raise RobotError(f"q must have shape (N, {self.n_joints}), got {qs.shape}")
        full = np.repeat(self._neutral[None, :], qs.shape[0], axis=0)
        full[:, self._bounded_q] = qs[:, self._bounded]
        angles = qs[:, self._continuous]
        full[:, self._continuous_q] = np.cos(angles)
        full[:, self._continuous_q + 1] = np.sin(angles)
        self._mimics.apply_batch(full, qs)
        return full

    @property
    def mimics(self) -> Any:
        """The mimic joints and how they follow the planned ones (`hstraj.kinematics.mimic`)."""
        return self._mimics

    @property
    def velocity_indices(self) -> NDArray[np.int_]:
        """Indices of the planned joints in the model's velocity vector (n_joints,)."""
        return self._v_idx.copy()

    @property
    def urdf_text(self) -> str:
        """The URDF text the model was built from."""
        return self._urdf_text

    def _check_q(self, q: ArrayLike) -> FloatArray:
        arr = float_array(q, "q", RobotError, finite=False)
        if arr.shape != (self.n_joints,):
            raise RobotError(
                f"q must have shape ({self.n_joints},), one value per planned joint; "
                f"got {arr.shape}"
            )
        if not np.all(np.isfinite(arr)):
            raise RobotError("q holds NaN or inf; give finite joint positions")
        return arr

    def _relative(self) -> Any:
        """Tip placement in the base frame from ``self.data`` (after forward kinematics)."""
        pin.updateFramePlacement(self.model, self.data, self._tip_id)
        o_m_tip = self.data.oMf[self._tip_id]
        if self._base_fixed:
            return self.model.frames[self._base_id].placement.actInv(o_m_tip)
        pin.updateFramePlacement(self.model, self.data, self._base_id)
        return self.data.oMf[self._base_id].actInv(o_m_tip)

    def tip_pose(self, q: ArrayLike) -> FloatArray:
        """Pose of the tip frame in the base frame, (4, 4), at planned joints ``q`` (n_joints,)."""
        pin.forwardKinematics(self.model, self.data, self.full_configuration(q))
        return self._relative().homogeneous

    def tip_positions(self, q: ArrayLike) -> FloatArray:
        """Tip positions in the base frame (N, 3) [m] of configurations ``q`` (N, n_joints)."""
        qs = float_array(q, "q", RobotError)
        if qs.ndim != 2 or qs.shape[1] != self.n_joints:
            raise RobotError(f"q must have shape (N, {self.n_joints}), got {qs.shape}")
        out = np.empty((qs.shape[0], 3))
        for i, row in enumerate(qs):
            pin.forwardKinematics(self.model, self.data, self.full_configuration(row))
            out[i] = self._relative().translation
        return out

    def tip_pose_and_jacobian(self, q: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Tip pose in the base frame and the Jacobian of the tip's motion relative to the base.

        Args:
            q: planned joint positions (n_joints,).

        Returns:
            ``(pose, jacobian)``: pose (4, 4); jacobian (6, n_joints) maps joint velocities to
            the tip's twist relative to the base frame, expressed in the tip frame
            (Pinocchio's LOCAL convention: linear part first, then angular).
        """
        qf = self.full_configuration(q)
        pin.computeJointJacobians(self.model, self.data, qf)  # forward kinematics included
        b_m_t = self._relative()
        nv = self.model.nv  # eigenpy hands a (6, 1) matrix back as (6,): reshape
        jac = np.reshape(pin.getFrameJacobian(self.model, self.data, self._tip_id, pin.LOCAL),
                         (6, nv))
        if not self._base_fixed:  # the base moves too: subtract its motion, seen from the tip
            jac_base = np.reshape(
                pin.getFrameJacobian(self.model, self.data, self._base_id, pin.LOCAL), (6, nv)
            )
            jac = jac - b_m_t.inverse().toActionMatrix() @ jac_base
        planned = jac[:, self._v_idx]
        self._mimics.fold_jacobian(jac, planned)
        return b_m_t.homogeneous, planned


def _frame_names(model: Any) -> list[str]:
    return [f.name for f in model.frames]


def _default_tip(model: Any, last_joint: int) -> str:
    """The last link frame (else any frame) that the last planned joint carries directly."""
    frames = [f for f in model.frames if f.parentJoint == last_joint]
    bodies = [f for f in frames if f.type == pin.FrameType.BODY]
    return (bodies or frames)[-1].name


def _build_model(text: str, urdf_path: Path) -> Any:
    """Pinocchio model of checked URDF text; RobotError (with urdfdom's words) on failure."""
    with _captured_stderr() as log:
        try:
            model = pin.buildModelFromXML(text)
            failure = ""
        except Exception as exc:  # Pinocchio raises plain ValueError/RuntimeError
            failure = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    if failure:
        raise RobotError(f"{urdf_path}: Pinocchio cannot read this URDF: {_one_line(failure, log)}")
    errors = [line.strip() for line in (log[0] if log else "").splitlines()
              if line.strip().startswith("Error:")]
    if errors:
        # urdfdom dropped what it could not parse and went on: an <inertial> with mass "nan"
        # becomes mass 0, and torques planned on it would be too low. Refuse instead.
        detail = "; ".join(" ".join(e.split()[1:]) for e in errors[:2])
        raise RobotError(
            f"{urdf_path}: part of the URDF cannot be parsed and would be dropped ({detail}); "
            "fix the URDF"
        )
    if log and log[0].strip():
        sys.stderr.write(log[0])  # warnings of a successful parse: pass them on
    return model


def _bounded_kind(joint: Any) -> str:
    """'prismatic' or 'revolute' for a 1-coordinate joint (from Pinocchio's joint type)."""
    short = joint.shortname()
    prismatic = "Prismatic" in short or short in ("JointModelPX", "JointModelPY", "JointModelPZ")
    return "prismatic" if prismatic else "revolute"


def _planned_joints(
    model: Any, joint_names: Sequence[str] | None, urdf_path: Path,
    mimics: dict[str, Mimic] | None = None,
) -> list[str]:
    """Check the requested joints (default: every 1-DoF joint that is not a mimic)."""
    all_joints = list(model.names)[1:]  # [0] is 'universe'
    mimics = mimics or {}
    if joint_names is None:
        names = [n for n in all_joints
                 if _joint_kind(model.joints[model.getJointId(n)]) and n not in mimics]
        if not names:
            raise RobotError(f"{urdf_path}: the robot has no 1-DoF joint to plan")
    else:
        if isinstance(joint_names, str):
            raise RobotError("joint_names must be a list of names, not one string")
        if not isinstance(joint_names, (list, tuple)) or not all(
            isinstance(n, str) for n in joint_names
        ):
            raise RobotError(f"joint_names must be a list of joint-name strings, got "
                             f"{joint_names!r}")
        names = list(joint_names)
        if not names:
            raise RobotError("joint_names is empty; name at least one joint, or pass None")
        fixed = {f.name for f in model.frames if f.type == pin.FrameType.FIXED_JOINT}
        for name in names:
            if not model.existJointName(name):
                if name in fixed:
                    raise RobotError(f"joint '{name}' is fixed; only moving joints can be planned")
                raise JointNotFound(name, all_joints)
            if name in mimics:
                m = mimics[name]
                raise RobotError(
                    f"joint '{name}' mimics '{m.master}' (q = {m.multiplier:g} * q_{m.master} "
                    f"+ {m.offset:g}) and follows it; it cannot be planned on its own: remove "
                    "it from joint_names"
                )
            joint = model.joints[model.getJointId(name)]
            if _joint_kind(joint) is None:
                raise RobotError(
                    f"joint '{name}' is a {joint.shortname()} with {joint.nv} DoF; only 1-DoF "
                    "joints (revolute, prismatic, continuous) can be planned"
                )
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise RobotError(f"joint_names repeats {', '.join(repeated)}; name each joint once")
    for name in names:
        joint = model.joints[model.getJointId(name)]
        lo, hi = model.lowerPositionLimit[joint.idx_q], model.upperPositionLimit[joint.idx_q]
        if _joint_kind(joint) == "bounded" and not lo <= hi:
            raise RobotError(
                f"joint '{name}': lower limit {lo} is above upper limit {hi}; fix the URDF <limit>"
            )
    return names


def load_robot(
    source: str | os.PathLike[str],
    joint_names: Sequence[str] | None = None,
    base_frame: str | None = None,
    tip_frame: str | None = None,
    *,
    search_dirs: Sequence[str | os.PathLike[str]] = (),
) -> Robot:
    """Load a robot from a URDF file or from example-robot-data.

    The model has a fixed base (no free-flyer joint is added, even for robots that
    example-robot-data loads with one). Defaults:

    - ``joint_names``: every 1-DoF joint (revolute, prismatic, continuous) in model order;
    - ``base_frame``: the URDF's root link;
    - ``tip_frame``: the last link (in model order) carried directly by the last planned
      joint (the one deepest in the model), fixed links after it included; so ``tool0`` for
      the QH165 and ``panda_hand_tcp`` for the Panda's arm joints.

    Args:
        source: a URDF path, or ``example-robot-data:NAME`` (e.g. ``ur5``, ``panda``).
        joint_names: the joints to plan, in the order the planner uses.
        base_frame: the frame tool poses are given in.
        tip_frame: the tool frame.
        search_dirs: folders to search ``package://`` and relative mesh names in, after the
            URDF's own folder (and example-robot-data's share folder); meshes must lie in
            one of them.

    Returns:
        The `Robot`.

    Raises:
        RobotError: missing or unsafe URDF, unknown example-robot-data name, a joint that is
            not 1-DoF, a repeated joint, or a URDF Pinocchio cannot read.
        JointNotFound: a joint name is not in the model (the error lists the joints).
        FrameNotFound: a frame name is not in the model (the error lists the frames).
    """
    if isinstance(source, bool) or not isinstance(source, (str, os.PathLike)):
        raise RobotError(
            f"source must be a URDF path or 'example-robot-data:NAME', got "
            f"{type(source).__name__}"
        )
    for label, frame in (("base_frame", base_frame), ("tip_frame", tip_frame)):
        if frame is not None and not isinstance(frame, str):
            raise RobotError(f"{label} must be a frame name (str) or None, got {frame!r}")
    text_source = os.fspath(source)
    extra_dirs: list[Path] = []
    if text_source.startswith(ERD_PREFIX):
        urdf_path, extra_dirs = example_robot_urdf(text_source[len(ERD_PREFIX):].strip())
    else:
        urdf_path = Path(text_source).expanduser()
    urdf_path = urdf_path.resolve()
    raw, root, _, roots = _checked_urdf(urdf_path, [*extra_dirs, *search_dirs])
    meshes = geometry_files(root, roots)
    has_collision = root.find("link/collision") is not None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise RobotError(f"{urdf_path}: not UTF-8 text; save the URDF as UTF-8") from None
    mimics = mimic_table(root, str(urdf_path))  # before urdfdom, whose messages are vaguer
    model = _build_model(text, urdf_path)
    names = _planned_joints(model, joint_names, urdf_path, mimics)
    frames = _frame_names(model)
    if base_frame is None:
        links = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
        base_frame = links[0] if links else "universe"  # Pinocchio adds the root link first
    elif base_frame not in frames:
        raise FrameNotFound(base_frame, frames)
    if tip_frame is None:
        tip_frame = _default_tip(model, max(model.getJointId(n) for n in names))
    elif tip_frame not in frames:
        raise FrameNotFound(tip_frame, frames)
    return Robot(
        model,
        text,
        joint_names=names,
        base_frame=base_frame,
        tip_frame=tip_frame,
        source=text_source,
        urdf_path=urdf_path,
        package_dirs=roots,
        has_collision=has_collision,
        mimics=mimics,
        geometry_files=meshes,
    )
