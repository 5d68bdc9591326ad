"""A self-contained HTML animation of a planned trajectory, drawn by meshcat.

:func:`export_html` writes one HTML file that plays the robot along the trajectory in real
time, with the via points as small spheres and the tool path as a line. It opens offline
from disk in any WebGL browser: nothing is fetched, no server runs.

How the file is made. meshcat's own ``Visualizer.static_html()`` asks a meshcat server
(a zmq subprocess) for the commands it recorded and wraps them with the viewer's
``main.min.js``. Here the same commands are recorded without any server or subprocess: the
``meshcat.Visualizer`` is given a recording window (it only needs ``send(command)``), and
Pinocchio's ``MeshcatVisualizer`` draws the robot's URDF visuals into it. The animation is
a ``meshcat.animation.Animation`` with one key per frame (at ``fps``, the last key exactly
at T) setting the placement of every visual, computed by
``pinocchio.updateGeometryPlacements`` on the same node paths the visualiser uses. The page
then embeds ``main.min.js`` inline and replays the recorded commands in order
(synchronously, where meshcat's page uses asynchronous ``fetch`` of ``data:`` URLs), then
sets the camera so the whole robot and path are in view.

The page understands one URL fragment: ``#t=1.5`` pauses the animation at t = 1.5 s
(used by the end-to-end test; handy to link to one moment).

Only this module imports meshcat (lazily); it also imports Pinocchio lazily for the
placements and the visualiser.
"""

from __future__ import annotations

import base64
import html
import json
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hstraj.errors import JointNotFound, OutputError, RobotError
from hstraj.io.atomic import atomic_write_text
from hstraj.io.files import MAX_MESH_BYTES, FileProblem, check_regular

if TYPE_CHECKING:
    from hstraj.kinematics.robot import Robot
    from hstraj.trajectory import Trajectory

FloatArray = NDArray[np.float64]

__all__ = ["build_html", "check_drawn_geometry", "export_html", "export_result_html"]

ROBOT_NODE = "robot"
JOINT_NODE = "hstraj/joints"  # spheres at the joints of a robot without any geometry
#: At most this many animation frames: a longer trajectory is shown at a lower frame rate
#: (the page says so), so the page stays below ~10 MB whatever the duration.
MAX_FRAMES = 3600
BACKGROUND = (0.96, 0.965, 0.975)  # uniform light grey: the robot reads well on it
PATH_COLOR = 0x1F5FBF  # blue tool path
VIA_COLOR = 0x2CA02C  # green via points
FLOOR_COLOR = 0xB4B8BF
JOINT_COLOR = 0xD62728  # red joint markers (robots without geometry)
CAMERA_FOV_DEG = 75.0  # meshcat's default perspective camera
CAMERA_DIRECTION = (1.0, -1.35, 0.75)  # from the front-right, above (world frame)


def _meshcat() -> Any:
    """Import meshcat, quietly: it imports its zmq server module, which warns on import."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        import meshcat
        import meshcat.animation
        import meshcat.geometry
    return meshcat


class _Recorder:
    """Stands in for meshcat's ``ViewerWindow``: keeps every command, in order, as msgpack."""

    def __init__(self) -> None:
        self.commands: list[bytes] = []

    def send(self, command: Any) -> None:
        import umsgpack

        self.commands.append(umsgpack.packb(command.lower()))


def _node_names(names: Sequence[str]) -> dict[str, str]:
    """Meshcat node name per geometry name: '/' would nest paths, duplicates would merge."""
    out: dict[str, str] = {}
    used: set[str] = set()
    for name in names:
        base = name.replace("/", "_") or "geometry"
        node, k = base, 1
        while node in used:
            node, k = f"{base}_{k}", k + 1
        used.add(node)
        out[name] = node
    return out


def _drawn_geometry(robot: Robot) -> tuple[Any, str]:
    """The geometry to draw and a note for the page ("" when it is the URDF's visuals).

    A URDF without ``<visual>`` elements is drawn with its collision geometry, and without
    either with a sphere at every joint (``JOINT_NODE``); the page says which.
    """
    visual = robot.visual_model
    if len(visual.geometryObjects) > 0:
        return visual, ""
    collision = robot.collision_model
    if collision is not None and len(collision.geometryObjects) > 0:
        return collision, "the URDF has no visual geometry: its collision geometry is drawn"
    return visual, "the URDF has no visual geometry: its joints are drawn as spheres"


def _visualizer(robot: Robot, viewer: Any, visual_model: Any) -> Any:
    """Pinocchio's MeshcatVisualizer on ``visual_model``, drawing into ``viewer``."""
    import pinocchio as pin
    from pinocchio.visualize import MeshcatVisualizer

    nodes = _node_names([g.name for g in visual_model.geometryObjects])

    class _Visualizer(MeshcatVisualizer):
        def getViewerNodeName(self, geometry_object: Any, geometry_type: Any) -> str:  # noqa: N802
            group = (
                self.viewerVisualGroupName
                if geometry_type == pin.GeometryType.VISUAL
                else self.viewerCollisionGroupName
            )
            return f"{group}/{nodes.get(geometry_object.name, geometry_object.name)}"

    viz = _Visualizer(robot.model, None, visual_model)
    viz.initViewer(viewer=viewer)
    viz.loadViewerModel(rootNodeName=ROBOT_NODE)
    return viz


def check_drawn_geometry(robot: Robot) -> None:
    """Build the geometry the animation draws and check its files, as the export will.

    Mesh files must be regular and within `hstraj.io.files.MAX_MESH_BYTES` (together
    `MAX_MESHES_BYTES`), inside the robot's folders, and so must the textures a Collada mesh
    names. The command line calls it before planning, so a bad mesh costs no optimisation.

    Raises:
        RobotError: one line naming the file and how to fix it.
    """
    _check_meshes(robot, _drawn_geometry(robot)[0])


def _check_meshes(robot: Robot, geometry: Any) -> None:
    """Refuse mesh or texture files outside the robot's folders before meshcat reads them.

    The robot loader already checked the URDF's mesh names (``hstraj.kinematics.urdf``); this
    checks what Pinocchio resolved, and the texture images a Collada file names (meshcat embeds
    them), which the URDF check cannot see.
    """
    roots = [Path(d).resolve() for d in (getattr(robot, "package_dirs", ()) or ())]
    if not roots and getattr(robot, "urdf_path", None) is not None:
        roots = [Path(robot.urdf_path).resolve().parent]

    def inside(p: Path) -> bool:
        return any(p == r or p.is_relative_to(r) for r in roots)

    for geom in geometry.geometryObjects:
        mesh = getattr(geom, "meshPath", "") or ""
        if "/" not in mesh and os.sep not in mesh and "." not in mesh:
            continue  # a primitive: Pinocchio puts its kind ("BOX", ...) in meshPath
        path = Path(mesh).resolve()
        if not inside(path):
            raise RobotError(
                f"visual '{geom.name}': mesh '{path}' is outside the robot's folders "
                f"({', '.join(map(str, roots))}); refused"
            )
        if path.suffix.lower() == ".dae":
            _check_collada(path, inside, geom.name)


def _check_collada(path: Path, inside: Any, name: str) -> None:
    import defusedxml.ElementTree as DefusedET
    from defusedxml import DefusedXmlException

    try:
        root = DefusedET.parse(path, forbid_dtd=True).getroot()
    except (DefusedXmlException, OSError, SyntaxError) as exc:
        raise RobotError(f"visual '{name}': cannot use Collada mesh '{path}': {exc}") from None
    for element in root.iter():
        if element.tag.endswith("init_from") and element.text:
            image = Path(element.text.strip())
            image = image if image.is_absolute() else (path.parent / image)
            if not inside(image.resolve()):
                raise RobotError(
                    f"visual '{name}': mesh '{path}' names texture '{element.text.strip()}' "
                    "outside the robot's folders; refused"
                )
            if image.exists():  # meshcat embeds it: a regular file within the mesh bound
                try:
                    check_regular(image, MAX_MESH_BYTES)
                except FileProblem as exc:
                    raise RobotError(
                        f"visual '{name}': texture '{image}' of mesh '{path}' {exc.reason}"
                    ) from None


def _columns(robot: Robot, trajectory: Trajectory) -> NDArray[np.int_]:
    """Index of each robot joint among the trajectory's columns."""
    traj_names = list(trajectory.joint_names)
    robot_names = list(robot.joint_names)
    for name in traj_names:
        if name not in robot_names:
            raise JointNotFound(name, robot_names)
    missing = [name for name in robot_names if name not in traj_names]
    if missing:
        raise OutputError(
            f"the trajectory does not drive the robot's planned joints {missing}; plan them "
            "or load the robot with joint_names matching the trajectory"
        )
    return np.array([traj_names.index(name) for name in robot_names], dtype=int)


def _points(value: ArrayLike | None, name: str) -> FloatArray | None:
    if value is None:
        return None
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 3 or arr.shape[0] == 0:
        raise OutputError(f"{name} must have shape (N, 3) [m], got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise OutputError(f"{name} holds NaN or inf")
    return arr


def _camera(points: FloatArray) -> tuple[list[float], list[float]]:
    """Camera position and target (world frame) that keep every point in view."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    target = (lo + hi) / 2.0
    radius = max(float(np.linalg.norm(hi - lo)) / 2.0, 0.2) + 0.25
    direction = np.asarray(CAMERA_DIRECTION) / np.linalg.norm(CAMERA_DIRECTION)
    distance = radius / math.tan(math.radians(CAMERA_FOV_DEG) / 2.0)
    return (target + distance * direction).tolist(), target.tolist()


def _viewer_js() -> str:
    meshcat = _meshcat()
    path = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
    try:
        source = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise OutputError(f"meshcat's viewer script '{path}' cannot be read: {exc}") from exc
    # the script is inlined: it must not close its own <script> element
    return source.replace("</script", "<\\/script")


_PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="generator" content="hstraj">
<title>{title}</title>
<style>
body {{ margin: 0; font-family: sans-serif; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#hstraj-info {{ position: absolute; left: 10px; top: 10px; padding: 6px 10px;
  background: rgba(255, 255, 255, 0.85); border-radius: 4px; font-size: 13px;
  color: #222; pointer-events: none; line-height: 1.45; }}
#hstraj-info small {{ color: #666; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="hstraj-info"><b>{title}</b><br>{subtitle}<br>{note}
<span id="hstraj-time">t = 0.00 s</span> / {duration:.2f} s<br>
<small>drag: rotate &middot; scroll: zoom &middot; right-drag: pan &middot;
Open Controls: play / pause / time &middot; URL #t=1.5: pause at 1.5 s</small></div>
<script>
{viewer_js}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
(function () {{
  var commands = {commands};
  for (var i = 0; i < commands.length; i++) {{
    var raw = atob(commands[i]);
    var bytes = new Uint8Array(raw.length);
    for (var k = 0; k < raw.length; k++) bytes[k] = raw.charCodeAt(k);
    viewer.handle_command_bytearray(bytes);
  }}
  var camera = {camera};
  // the default camera hangs under /Cameras/default/rotated (y up): world (x, y, z)
  // is (x, z, -y) there
  viewer.camera.position.set(camera.position[0], camera.position[2], -camera.position[1]);
  viewer.controls.target.set(camera.target[0], camera.target[2], -camera.target[1]);
  viewer.controls.update();
  viewer.set_dirty();
  var duration = {duration!r};
  var match = /(?:^#|&)t=([0-9.eE+-]+)/.exec(window.location.hash);
  if (match && isFinite(parseFloat(match[1]))) {{
    viewer.animator.pause();
    viewer.animator.seek(Math.min(Math.max(parseFloat(match[1]), 0), duration));
  }}
  var label = document.getElementById("hstraj-time");
  function tick() {{
    var actions = viewer.animator.actions;
    if (actions.length) label.textContent = "t = " + actions[0].time.toFixed(2) + " s";
    window.requestAnimationFrame(tick);
  }}
  tick();
}})();
</script>
</body>
</html>
"""


def _frame_rate(fps: object, duration: float) -> tuple[float, str]:
    """Animation keys per second, capped so that there are at most `MAX_FRAMES`, and a note."""
    try:
        rate = float(fps)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise OutputError(f"fps must be a number, got {fps!r}") from None
    if isinstance(fps, bool) or not math.isfinite(rate) or not 1.0 <= rate <= 240.0:
        raise OutputError(f"fps must be between 1 and 240 frames per second, got {fps!r}")
    # sample_times gives floor(T * rate) + 2 keys at most
    capped = (MAX_FRAMES - 2) / duration
    if rate <= capped:
        return rate, ""
    return capped, (
        f"long trajectory: the animation is capped at {MAX_FRAMES} frames, one every "
        f"{1.0 / capped:.3g} s (instead of {rate:g} per second)"
    )


class _Scene:
    """The recorded meshcat scene of one animation: robot nodes, their placements per frame."""

    def __init__(self, robot: Robot, geometry: Any, draw_joints: bool) -> None:
        import pinocchio as pin

        meshcat = _meshcat()
        self.robot = robot
        self.recorder = _Recorder()
        self.vis = meshcat.Visualizer(window=self.recorder)  # records; no server, no subprocess
        self.viz = _visualizer(robot, self.vis, geometry)
        self.vis["/Background"].set_property("top_color", list(BACKGROUND))
        self.vis["/Background"].set_property("bottom_color", list(BACKGROUND))
        self.vis["/Axes"].set_property("visible", False)
        model = robot.model
        self.tip_id = model.getFrameId(robot.tip_frame)
        self.base_id = model.getFrameId(robot.base_frame)
        geoms = list(self.viz.visual_model.geometryObjects)
        self.gids = [self.viz.visual_model.getGeometryId(g.name) for g in geoms]
        self.nodes = [self.viz.getViewerNodeName(g, pin.GeometryType.VISUAL) for g in geoms]
        # without geometry: one marker per moving joint, placed where the joint is
        self.joints = list(range(1, model.njoints)) if draw_joints else []
        self.joint_nodes = [
            f"{JOINT_NODE}/{k}_{model.names[j].replace('/', '_')}"
            for k, j in enumerate(self.joints)
        ]

    def place(self, q: FloatArray) -> None:
        """Forward kinematics of planned joints ``q`` (n_joints,) into the scene's data."""
        import pinocchio as pin

        model, viz = self.robot.model, self.viz
        pin.forwardKinematics(model, viz.data, self.robot.full_configuration(q))
        pin.updateFramePlacements(model, viz.data)
        pin.updateGeometryPlacements(model, viz.data, viz.visual_model, viz.visual_data)

    def placements(self) -> list[tuple[str, Any]]:
        """(node, placement) of every animated node at the last `place`."""
        out = [(node, self.viz.visual_data.oMg[gid])
               for gid, node in zip(self.gids, self.nodes, strict=True)]
        out += [(node, self.viz.data.oMi[j])
                for j, node in zip(self.joints, self.joint_nodes, strict=True)]
        return out

    def tip(self) -> FloatArray:
        """Tool position (3,) [m] in the world at the last `place`."""
        return np.array(self.viz.data.oMf[self.tip_id].translation, dtype=float)


def _animate(scene: _Scene, times: FloatArray, q_frames: FloatArray, rate: float
             ) -> tuple[Any, FloatArray, FloatArray]:
    """The meshcat animation, the tool path (N, 3) and every animated point (M, 3) [m]."""
    anim = _meshcat().animation.Animation(default_framerate=rate)
    tips = np.empty((times.shape[0], 3))
    extent = []
    for k, (t, q) in enumerate(zip(times, q_frames, strict=True)):
        scene.place(q)
        tips[k] = scene.tip()
        # frame numbers may be fractional (the key at T): meshcat divides by fps
        with anim.at_frame(scene.vis, float(t) * rate) as frame:
            for node, placement in scene.placements():
                frame[node].set_transform(placement.homogeneous)
                extent.append(np.array(placement.translation, dtype=float))
    points = np.array(extent).reshape(-1, 3)
    return anim, tips, points


def build_html(
    robot: Robot,
    trajectory: Trajectory,
    *,
    fps: float = 30.0,
    via_points_xyz: ArrayLike | None = None,
    tip_path: ArrayLike | None = None,
    title: str | None = None,
    subtitle: str | None = None,
    loop: bool = True,
) -> str:
    """The animation page as a string (see :func:`export_html` for the arguments)."""
    mg = _meshcat().geometry
    rate, frame_note = _frame_rate(fps, float(trajectory.duration))
    via_xyz = _points(via_points_xyz, "via_points_xyz")
    path_xyz = _points(tip_path, "tip_path")
    order = _columns(robot, trajectory)
    geometry, geometry_note = _drawn_geometry(robot)
    _check_meshes(robot, geometry)

    samples = trajectory.sample(rate)  # k / fps up to the first >= T (holding the rest state)
    q_frames = samples.position[:, order]
    scene = _Scene(robot, geometry, draw_joints=len(geometry.geometryObjects) == 0)
    vis = scene.vis
    # first pose (also what shows before the animation starts), base placement
    scene.place(q_frames[0])
    scene.viz.display(robot.full_configuration(q_frames[0]))
    o_m_base = scene.viz.data.oMf[scene.base_id].copy()
    anim, tips, extent = _animate(scene, samples.time, q_frames, rate)

    def to_world(points: FloatArray) -> FloatArray:
        return np.asarray(points) @ o_m_base.rotation.T + o_m_base.translation

    path_world = tips if path_xyz is None else to_world(path_xyz)
    if via_xyz is None:
        via_rows = []
        for q in np.asarray(trajectory.via_points)[:, order]:
            scene.place(q)
            via_rows.append(scene.tip())
        via_world = np.array(via_rows).reshape(-1, 3)
    else:
        via_world = to_world(via_xyz)

    every = np.vstack([extent, path_world, via_world, o_m_base.translation[None]])
    diagonal = float(np.linalg.norm(np.ptp(every, axis=0)))
    radius = min(0.1, max(0.005, 0.0085 * diagonal))  # 3.5 cm for a 4 m scene
    vis["hstraj/tool_path"].set_object(
        mg.Line(
            mg.PointsGeometry(path_world.T.astype(np.float32)),
            mg.LineBasicMaterial(color=PATH_COLOR, linewidth=2.0),
        )
    )
    for k, point in enumerate(via_world):
        node = vis[f"hstraj/via_points/via_{k}"]
        node.set_object(mg.Sphere(radius), mg.MeshLambertMaterial(color=VIA_COLOR))
        node.set_transform(_translation(point))
    for node in scene.joint_nodes:
        vis[node].set_object(mg.Sphere(1.5 * radius), mg.MeshLambertMaterial(color=JOINT_COLOR))
    vis.set_animation(anim, play=True, repetitions=math.inf if loop else 1)
    # meshcat's own floor grid is 20 m wide: replace it by one around the scene
    vis["/Grid"].set_property("visible", False)
    vis["hstraj/floor"].set_object(_floor_grid(every))
    notes = [n for n in (geometry_note, frame_note) if n]
    return _page(robot, trajectory, scene.recorder, every, title, subtitle, notes)


def _page(
    robot: Robot, trajectory: Trajectory, recorder: _Recorder, every: FloatArray,
    title: str | None, subtitle: str | None, notes: Sequence[str],
) -> str:
    """Fill the page template: recorded commands, camera, texts (HTML-escaped)."""
    position, target = _camera(every)
    commands = (
        "["
        + ",".join('"' + base64.b64encode(c).decode("ascii") + '"' for c in recorder.commands)
        + "]"
    )
    if title is None:
        kind = _spline_name(trajectory.degree)
        title = f"hstraj: {kind} trajectory, T = {trajectory.duration:.3f} s"
    if subtitle is None:
        subtitle = f"robot: {Path(str(robot.source)).name}"
    note = "".join(f"<small>{html.escape(n, quote=True)}</small><br>" for n in notes)
    return _PAGE.format(
        title=html.escape(str(title), quote=True),
        subtitle=html.escape(str(subtitle), quote=True),
        note=note,
        duration=float(trajectory.duration),
        viewer_js=_viewer_js(),
        commands=commands,
        camera=json.dumps({"position": position, "target": target}),
    )


def _floor_grid(points: FloatArray, cell: float = 0.5) -> Any:
    """Floor lines every ``cell`` metres, one metre beyond the scene's footprint.

    The floor is the plane z = 0 of the world, or lower if part of the scene is below it.
    """
    mg = _meshcat().geometry
    z = min(0.0, float(points[:, 2].min()))
    lo = np.floor((points[:, :2].min(axis=0) - 1.0) / cell) * cell
    hi = np.ceil((points[:, :2].max(axis=0) + 1.0) / cell) * cell
    segments = []
    for x in np.arange(lo[0], hi[0] + cell / 2, cell):
        segments += [[x, lo[1], z], [x, hi[1], z]]
    for y in np.arange(lo[1], hi[1] + cell / 2, cell):
        segments += [[lo[0], y, z], [hi[0], y, z]]
    return mg.LineSegments(
        mg.PointsGeometry(np.array(segments, dtype=np.float32).T),
        mg.LineBasicMaterial(color=FLOOR_COLOR),
    )


def _translation(point: ArrayLike) -> FloatArray:
    matrix = np.eye(4)
    matrix[:3, 3] = np.asarray(point, dtype=float)
    return matrix


def _spline_name(degree: int) -> str:
    return {3: "cubic", 5: "quintic"}.get(int(degree), f"degree-{degree}")


def export_html(
    robot: Robot,
    trajectory: Trajectory,
    path: str | os.PathLike[str],
    *,
    fps: float = 30.0,
    via_points_xyz: ArrayLike | None = None,
    tip_path: ArrayLike | None = None,
    title: str | None = None,
    loop: bool = True,
) -> Path:
    """Write a self-contained HTML animation of ``trajectory`` on ``robot`` (atomically).

    Args:
        robot: the robot (its URDF visuals are drawn; meshes must lie in its folders).
        trajectory: a trajectory over the robot's planned joints (any column order).
        path: the HTML file to write.
        fps: animation keys per second (1 to 240); playback is real time either way.
        via_points_xyz: via points to mark (n_via, 3) [m] in the robot's base frame;
            default: the tip positions at the trajectory's via points.
        tip_path: tool path to draw (N, 3) [m] in the base frame; default: the tip
            positions at the animation frames.
        title: heading of the page (HTML-escaped); default names the spline and T.
        loop: repeat the animation forever (else play once and stop).

    Returns:
        ``path`` as a Path.

    Raises:
        JointNotFound: a trajectory joint is not one of the robot's planned joints.
        RobotError: a mesh or texture outside the robot's folders.
        OutputError: bad arguments, or the file cannot be written.
    """
    page = build_html(
        robot,
        trajectory,
        fps=fps,
        via_points_xyz=via_points_xyz,
        tip_path=tip_path,
        title=title,
        loop=loop,
    )
    return atomic_write_text(path, page)


def export_result_html(result: Any, path: str | os.PathLike[str], **kwargs: Any) -> Path:
    """Write the HTML animation of a ``PlanResult`` (its ``robot`` and ``trajectory``).

    Args:
        result: a ``PlanResult`` planned from a case with a robot.
        path: the HTML file to write.
        **kwargs: passed to :func:`export_html` (``fps``, ``title``, ...); the default
            title names the case, spline, method and total time.

    Returns:
        ``path`` as a Path.

    Raises:
        OutputError: the result has no robot (planned from joint via points alone).
    """
    robot = getattr(result, "robot", None)
    if robot is None:
        raise OutputError(
            "this result has no robot (it was planned from joint via points alone); load "
            "one with hstraj.load_robot and call export_html(robot, result.trajectory, path)"
        )
    if "title" not in kwargs:
        parts = [str(getattr(result, "case_name", "") or "hstraj")]
        spline = getattr(result, "spline", None) or _spline_name(result.trajectory.degree)
        method = getattr(result, "method", None)
        parts.append(f"{spline} B-spline" + (f", {method}" if method else ""))
        kwargs["title"] = ": ".join(parts) + f", T = {result.trajectory.duration:.3f} s"
    return export_html(robot, result.trajectory, path, **kwargs)
