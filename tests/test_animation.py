"""Tests of hstraj.viz.animation: one self-contained HTML file, its animation, a real browser.

Independent references: the tool path and via spheres are checked against the D-H forward
kinematics of the case (hstraj.kinematics.dh, not Pinocchio) and against the case's Cartesian via
points; the end-to-end test renders the page in headless Chromium and looks at pixels.
"""

from __future__ import annotations

import base64
import json
import math
import os
import re
import shutil
import signal
import subprocess
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from hstraj.errors import JointNotFound, OutputError, RobotError
from hstraj.io.case import load_case
from hstraj.kinematics.dh import dh_forward
from hstraj.trajectory import Trajectory, sample_times
from hstraj.viz.animation import build_html, export_html, export_result_html

from .conftest import BUNDLED_CASE
from .test_trajectory import NAMES, make_spline

CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--no-first-run",
    "--hide-scrollbars",
    "--host-resolver-rules=MAP * ~NOTFOUND",  # any network fetch would fail
]
WIDTH, HEIGHT = 1280, 800


@pytest.fixture(scope="module")
def case():
    return load_case(BUNDLED_CASE)


@pytest.fixture(scope="module")
def robot(case):
    from hstraj.kinematics.robot import load_robot

    spec = case.robot
    return load_robot(
        spec.urdf,
        joint_names=spec.joint_names,
        base_frame=spec.base_frame,
        tip_frame=spec.tip_frame,
    )


@pytest.fixture(scope="module")
def traj():
    return Trajectory(make_spline(5)[0], NAMES)


@pytest.fixture(scope="module")
def page(robot, traj, tmp_path_factory):
    path = tmp_path_factory.mktemp("html") / "qh165.html"
    export_html(robot, traj, path, title="QH165 <spot> & weld")
    return path


def _commands(text: str) -> list[dict]:
    import umsgpack

    array = re.search(r"var commands = (\[.*?\]);", text, re.S).group(1)
    return [umsgpack.unpackb(base64.b64decode(c)) for c in json.loads(array)]


def _array(packed) -> np.ndarray:
    """Decode a meshcat-packed float32 array (msgpack ext type 0x17)."""
    return np.frombuffer(packed["array"].data, dtype=np.float32)


# -- the file --------------------------------------------------------------------------------


def test_one_self_contained_file(page):
    assert [p.name for p in page.parent.iterdir()] == ["qh165.html"]
    text = page.read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>")
    assert not re.search(r"<script[^>]*\bsrc\s*=", text, re.I)
    assert not re.search(r"<link\b", text, re.I)
    assert not re.search(r"@import|url\(\s*['\"]?(https?:)?//", text, re.I)
    assert not re.search(r"(src|href)\s*=\s*['\"]?(https?:)?//", text, re.I)
    assert not re.search(r"fetch\(\s*['\"`]https?:", text, re.I)
    assert not re.search(r"new\s+WebSocket|\.connect\(\)", text.split("</script>")[-2])
    # the only absolute URL in the page is the XHTML namespace name inside three.js
    assert set(re.findall(r"https?://[^\s\"'<>)\\]*", text)) <= {"http://www.w3.org/1999/xhtml"}
    assert "MeshCat.Viewer" in text


def test_title_is_escaped(page, robot, traj):
    text = page.read_text(encoding="utf-8")
    assert "QH165 &lt;spot&gt; &amp; weld" in text
    assert "<spot>" not in text
    evil = build_html(robot, traj, title="</script><script>alert(1)</script>", fps=5)
    assert "<script>alert(1)" not in evil
    assert "&lt;/script&gt;&lt;script&gt;alert(1)" in evil


def test_animation_keys_cover_every_visual_in_real_time(page, robot, traj):
    commands = _commands(page.read_text(encoding="utf-8"))
    (anim,) = [c for c in commands if c["type"] == "set_animation"]
    assert anim["options"]["play"] is True
    assert math.isinf(anim["options"]["repetitions"])  # loops
    visual_nodes = {
        c["path"]
        for c in commands
        if c["type"] == "set_object" and c["path"].startswith("/meshcat/robot/visuals/")
    }
    assert len(visual_nodes) == len(robot.visual_model.geometryObjects) == 16
    assert {a["path"] for a in anim["animations"]} == visual_nodes
    times = sample_times(traj.duration, 30.0)
    for entry in anim["animations"]:
        clip = entry["clip"]
        assert clip["fps"] == 30.0
        tracks = {t["name"]: t for t in clip["tracks"]}
        assert set(tracks) == {".position", ".quaternion"}
        keys = [k["time"] / clip["fps"] for k in tracks[".position"]["keys"]]
        np.testing.assert_allclose(keys, times, atol=1e-12)
        assert keys[-1] >= traj.duration > keys[-2]  # the last frame holds the end pose
        quats = np.array([k["value"] for k in tracks[".quaternion"]["keys"]])
        np.testing.assert_allclose(np.linalg.norm(quats, axis=1), 1.0, atol=1e-9)
    # the robot moves: some visual travels far between the first and last key
    travel = max(
        np.linalg.norm(np.subtract(tr["keys"][-1]["value"], tr["keys"][0]["value"]))
        for entry in anim["animations"]
        for tr in entry["clip"]["tracks"]
        if tr["name"] == ".position"
    )
    assert travel > 0.5


def test_tool_path_and_via_spheres_match_dh_kinematics(page, case, traj):
    commands = _commands(page.read_text(encoding="utf-8"))
    (line,) = [c for c in commands if c["path"] == "/meshcat/hstraj/tool_path"]
    obj = line["object"]
    geometry = obj["geometries"][0]
    path = _array(geometry["data"]["attributes"]["position"]).reshape(-1, 3)
    times = sample_times(traj.duration, 30.0)
    expected = np.array([dh_forward(case.robot.dh, q)[:3, 3] for q in traj(times)])
    np.testing.assert_allclose(path, expected, atol=1e-5)  # float32 of metres
    spheres = sorted(
        (
            c
            for c in commands
            if c["type"] == "set_transform" and c["path"].startswith("/meshcat/hstraj/via_points/")
        ),
        key=lambda c: int(c["path"].rsplit("_", 1)[1]),
    )
    centres = np.array([np.array(c["matrix"]).reshape(4, 4).T[:3, 3] for c in spheres])
    np.testing.assert_allclose(centres, case.via_xyz, atol=1e-5)  # the case's Cartesian points


def test_explicit_points_permuted_columns_and_result_wrapper(robot, traj, tmp_path):
    spline, _, _ = make_spline(5)
    order = [5, 0, 1, 2, 3, 4]
    permuted = Trajectory(_Permuted(spline, order), [NAMES[i] for i in order])
    a = _commands(build_html(robot, traj, fps=10))
    b = _commands(build_html(robot, permuted, fps=10))
    anim_a = [c for c in a if c["type"] == "set_animation"][0]["animations"]
    anim_b = [c for c in b if c["type"] == "set_animation"][0]["animations"]
    for x, y in zip(anim_a, anim_b, strict=True):
        assert x["path"] == y["path"]
        for tx, ty in zip(x["clip"]["tracks"], y["clip"]["tracks"], strict=True):
            np.testing.assert_allclose(
                [k["value"] for k in tx["keys"]], [k["value"] for k in ty["keys"]], atol=1e-12
            )
    marks = np.array([[1.0, 0.0, 0.5], [1.5, 0.5, 1.0]])
    c = _commands(build_html(robot, traj, fps=10, via_points_xyz=marks, tip_path=marks))
    centres = [
        np.array(x["matrix"]).reshape(4, 4).T[:3, 3]
        for x in c
        if x["type"] == "set_transform" and "via_points" in x["path"]
    ]
    np.testing.assert_allclose(centres, marks)
    result = SimpleNamespace(
        robot=robot, trajectory=traj, case_name="qh165", spline="quintic", method="nhs"
    )
    out = export_result_html(result, tmp_path / "r.html", fps=5)
    assert f"qh165: quintic B-spline, nhs, T = {traj.duration:.3f} s" in out.read_text()
    with pytest.raises(OutputError, match="no robot"):
        export_result_html(SimpleNamespace(robot=None, trajectory=traj), tmp_path / "x.html")


class _Permuted:
    """The same spline with its columns in another order (a trajectory over permuted joints)."""

    def __init__(self, spline, order):
        self._s, self._o = spline, order
        self.degree, self.via_times = spline.degree, spline.via_times
        self.duration = spline.duration

    def __call__(self, t, order=0):
        return self._s(t, order)[:, self._o]


def test_bad_inputs(robot, traj, tmp_path):
    spline, _, _ = make_spline(5)
    other = Trajectory(spline, ("a", "b", "c", "d", "e", "f"))
    with pytest.raises(JointNotFound, match="joint 'a' is not in the robot"):
        export_html(robot, other, tmp_path / "x.html")
    for fps in (0, -1, math.nan, 1000):
        with pytest.raises(OutputError, match="fps"):
            export_html(robot, traj, tmp_path / "x.html", fps=fps)
    with pytest.raises(OutputError, match=r"shape \(N, 3\)"):
        export_html(robot, traj, tmp_path / "x.html", via_points_xyz=[1.0, 2.0, 3.0])
    with pytest.raises(OutputError, match="regular file"):
        (tmp_path / "f").write_text("")
        export_html(robot, traj, tmp_path / "f" / "x.html", fps=5)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f"]


def test_meshes_outside_the_robot_folder_are_refused(traj, tmp_path):
    (tmp_path / "robot").mkdir()

    def fake(mesh):
        geom = SimpleNamespace(name="evil", meshPath=str(mesh))
        return SimpleNamespace(
            joint_names=NAMES,
            package_dirs=(tmp_path / "robot",),
            visual_model=SimpleNamespace(geometryObjects=[geom]),
        )

    with pytest.raises(RobotError, match="outside the robot's folders"):
        build_html(fake("/etc/hostname"), traj)
    dae = tmp_path / "robot" / "part.dae"
    dae.write_text(
        '<?xml version="1.0"?><COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema">'
        "<library_images><image id='i'><init_from>../../../../etc/hostname</init_from></image>"
        "</library_images></COLLADA>"
    )
    with pytest.raises(RobotError, match="texture"):
        build_html(fake(dae), traj)


def test_no_meshcat_server_is_started(robot, traj, monkeypatch):
    import meshcat.servers.zmqserver as zmqserver
    import meshcat.visualizer as visualizer

    def refuse(*args, **kwargs):
        raise AssertionError("a meshcat server was started")

    monkeypatch.setattr(zmqserver, "start_zmq_server_as_subprocess", refuse)
    monkeypatch.setattr(visualizer, "start_zmq_server_as_subprocess", refuse)
    assert len(_commands(build_html(robot, traj, fps=5))) > 20


# -- end to end in a browser -----------------------------------------------------------------


def _chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        found = shutil.which(name)
        if found:
            return found
    return None


def screenshot(html: Path, t: float, out: Path, profile: Path, timeout: float = 90.0) -> None:
    """Render ``html`` paused at time ``t`` into ``out`` with headless Chromium."""
    cmd = [
        _chromium(),
        *CHROMIUM_FLAGS,
        f"--user-data-dir={profile}",
        f"--window-size={WIDTH},{HEIGHT}",
        f"--screenshot={out}",
        "--virtual-time-budget=4000",
        f"{html.as_uri()}#t={t}",
    ]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True
    )
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        _, err = b"", b"timed out"
    finally:
        try:  # Chromium's helpers share its session: end them all
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait(timeout=10)
    assert out.exists(), f"no screenshot from Chromium: {err.decode(errors='replace')[-2000:]}"


def _masks(png: Path) -> dict[str, np.ndarray]:
    from PIL import Image

    with Image.open(png) as img:
        rgb = np.asarray(img.convert("RGB"), dtype=float) / 255.0
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    mx, mn = rgb.max(axis=2), rgb.min(axis=2)
    sat = np.where(mx > 0, (mx - mn) / np.maximum(mx, 1e-9), 0.0)
    # hue of orange (URDF 0.95 0.45 0.05 is ~27 deg): red largest, blue smallest, green between
    orange = (r >= g) & (g > b) & (sat > 0.6) & (mx > 0.25)
    hue = np.where(orange, 60.0 * (g - b) / np.maximum(mx - mn, 1e-9), -1.0)
    orange &= (hue > 12.0) & (hue < 45.0)
    green = (g > r + 0.15) & (g > b + 0.15)
    background = np.all(np.abs(rgb - np.array([0.96, 0.965, 0.975])) < 0.03, axis=2)
    return {"orange": orange, "green": green, "background": background, "rgb": rgb}


@pytest.mark.browser
@pytest.mark.slow
@pytest.mark.skipif(_chromium() is None, reason="no Chromium installed (apt-get install chromium)")
def test_browser_draws_the_robot_and_it_moves(page, traj, tmp_path):
    t_late = round(0.65 * traj.duration, 3)
    shots = {}
    for t in (0.0, t_late):
        out = tmp_path / f"t{t}.png"
        screenshot(page, t, out, tmp_path / f"profile{t}")
        shots[t] = _masks(out)
    n_pixels = WIDTH * HEIGHT
    for t, m in shots.items():
        assert m["rgb"].shape == (HEIGHT, WIDTH, 3)
        drawn = ~m["background"]
        assert drawn.sum() > 0.05 * n_pixels, f"t={t}: almost nothing drawn"
        assert m["orange"].sum() > 0.02 * n_pixels, f"t={t}: the orange robot is not drawn"
        assert m["green"].sum() > 100, f"t={t}: the via spheres are not drawn"
    moved = shots[0.0]["orange"] ^ shots[t_late]["orange"]
    assert moved.sum() > 0.01 * n_pixels, "the robot did not move between the two moments"
    # the via spheres do not move
    still = shots[0.0]["green"] & shots[t_late]["green"]
    assert still.sum() > 0.5 * min(shots[0.0]["green"].sum(), shots[t_late]["green"].sum())
