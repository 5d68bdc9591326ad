"""Untrusted URDF and case files (issue 7).

- XML: a "billion laughs" URDF, an external-entity URDF (file and parameter entities, an
  external DTD) are refused at once, in bounded time and memory, before Pinocchio sees them;
  nothing of the file they point at leaks into the message.
- Meshes: a mesh path that climbs out of the robot's folder (``../``, absolute, ``file://``,
  another URI scheme, a symbolic link, a ``package://`` with ``..``) is refused, when the
  robot is loaded and again when the HTML is exported (a mesh swapped for a link after
  loading).
- Names from the URDF or the case that reach the HTML page or a plot are escaped: no markup
  or mathtext comes out of them.
- A bounded fuzz run of the case parser: random bytes, random text, random TOML-shaped tables
  and mutations of a valid case raise nothing but `hstraj.errors.HstrajError`.
"""

from __future__ import annotations

import copy
import math
import os
import resource
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import hstraj
from hstraj.errors import CaseError, HstrajError, RobotError
from hstraj.io.case import case_from_dict, load_case, tomllib
from hstraj.kinematics.urdf import resolve_resource, validate_urdf
from hstraj.planner import plan_joints
from hstraj.timing.limits import Limits

from .conftest import ROOT

_EXPLORE = int(os.environ.get("HSTRAJ_EXPLORE", "0") or 0)  # N: N times the examples
QH165 = ROOT / "robots" / "qh165.urdf"


def _fuzz_settings(examples: int) -> settings:
    return settings(
        max_examples=examples * (_EXPLORE or 1),
        deadline=None,
        derandomize=not _EXPLORE,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
    )


# --------------------------------------------------------------------------------------------
# XML entities
# --------------------------------------------------------------------------------------------

_LINKS = '<link name="base"/><link name="l1"/>'
_JOINT = (
    '<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>'
    '<axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>'
)


def _billion_laughs() -> str:
    lines = ['<!ENTITY lol0 "lol">']
    for k in range(1, 10):
        lines.append(f'<!ENTITY lol{k} "{("&lol" + str(k - 1) + ";") * 10}">')
    dtd = "\n".join(lines)
    return (
        f'<?xml version="1.0"?>\n<!DOCTYPE robot [\n{dtd}\n]>\n'
        f'<robot name="&lol9;">{_LINKS}{_JOINT}</robot>\n'
    )


def _quadratic_blowup() -> str:
    big = "x" * 100_000
    return (
        f'<?xml version="1.0"?>\n<!DOCTYPE robot [<!ENTITY a "{big}">]>\n'
        f'<robot name="{"&a;" * 20_000}">{_LINKS}{_JOINT}</robot>\n'
    )


SECRET = "hstraj-secret-5f3a"


def _external_entity(secret: Path) -> str:
    return (
        f'<?xml version="1.0"?>\n<!DOCTYPE robot [<!ENTITY xxe SYSTEM "file://{secret}">]>\n'
        f'<robot name="r"><link name="&xxe;"/><link name="l1"/>{_JOINT}</robot>\n'
    )


def _parameter_entity(secret: Path) -> str:
    return (
        f'<?xml version="1.0"?>\n<!DOCTYPE robot [<!ENTITY % p SYSTEM "file://{secret}"> %p;]>\n'
        f"<robot name='r'>{_LINKS}{_JOINT}</robot>\n"
    )


def _external_dtd(secret: Path) -> str:
    # a port nobody listens on: if the parser tried the network, it would fail slowly or leak
    return (
        '<?xml version="1.0"?>\n<!DOCTYPE robot SYSTEM "http://127.0.0.1:9/robot.dtd">\n'
        f"<robot name='r'>{_LINKS}{_JOINT}</robot>\n"
    )


XML_ATTACKS: dict[str, Callable[[Path], str]] = {
    "billion laughs": lambda secret: _billion_laughs(),
    "quadratic blowup": lambda secret: _quadratic_blowup(),
    "external entity": _external_entity,
    "external parameter entity": _parameter_entity,
    "external DTD": _external_dtd,
}


@pytest.fixture
def secret(tmp_path: Path) -> Path:
    path = tmp_path / "elsewhere" / "secret.txt"
    path.parent.mkdir()
    path.write_text(SECRET + "\n")
    return path


@pytest.mark.parametrize("attack", sorted(XML_ATTACKS))
def test_xml_attack_is_refused_fast_in_bounded_memory(
    attack: str, tmp_path: Path, secret: Path
) -> None:
    urdf = tmp_path / "robot" / "evil.urdf"
    urdf.parent.mkdir()
    urdf.write_text(XML_ATTACKS[attack](secret), encoding="utf-8")
    rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # [kB] on Linux
    tracemalloc.start()
    start = time.perf_counter()
    try:
        with pytest.raises(RobotError) as info:
            validate_urdf(urdf)
        with pytest.raises(RobotError):
            hstraj.load_robot(urdf)
        elapsed = time.perf_counter() - start
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    rss_growth_mb = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss_before) / 1024
    message = str(info.value)
    assert "DTD or entities" in message and "evil.urdf" in message
    assert SECRET not in message
    assert elapsed < 5.0
    assert peak < 50e6, f"{peak / 1e6:.0f} MB traced"  # the laughs expand to ~3 GB
    assert rss_growth_mb < 200


def test_xml_attack_through_a_case_and_the_cli(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    urdf = tmp_path / "evil.urdf"
    urdf.write_text(_billion_laughs(), encoding="utf-8")
    case = tmp_path / "case.toml"
    case.write_text(_joint_case(urdf, ["j1"], [[0.0], [10.0]]), encoding="utf-8")
    with pytest.raises(RobotError, match="DTD or entities"):
        hstraj.plan(case, max_evals=20)
    from hstraj.cli import main

    out = tmp_path / "out"
    assert main(["plan", str(case), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "DTD or entities" in err[0]
    assert not any(p.is_file() for p in out.rglob("*"))


def _joint_case(urdf: Path, joints: list[str], q: list[list[float]], name: str = "c") -> str:
    n = len(joints)
    vias = "".join(f"\n[[via_points]]\nq = {row}\n" for row in q)
    return (
        f'name = {_toml_string(name)}\nangle_unit = "deg"\n\n[robot]\n'
        f'urdf = {_toml_string(str(urdf))}\njoint_names = {_toml_list(joints)}\n\n'
        f"[limits]\nvelocity = {[50.0] * n}\nacceleration = {[50.0] * n}\n"
        f"jerk = {[50.0] * n}\n{vias}"
    )


def _toml_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _toml_list(items: list[str]) -> str:
    return "[" + ", ".join(_toml_string(s) for s in items) + "]"


# --------------------------------------------------------------------------------------------
# Mesh paths
# --------------------------------------------------------------------------------------------

TET_STL = """solid tet
facet normal 0 0 -1
outer loop
vertex 0 0 0
vertex 0.1 0 0
vertex 0 0.1 0
endloop
endfacet
facet normal 0 -1 0
outer loop
vertex 0 0 0
vertex 0 0 0.1
vertex 0.1 0 0
endloop
endfacet
facet normal -1 0 0
outer loop
vertex 0 0 0
vertex 0 0.1 0
vertex 0 0 0.1
endloop
endfacet
facet normal 1 1 1
outer loop
vertex 0.1 0 0
vertex 0 0 0.1
vertex 0 0.1 0
endloop
endfacet
endsolid tet
"""


def _robot_urdf(mesh: str, *, robot: str = "two", j1: str = "j1", j2: str = "j2",
                link: str = "l1") -> str:
    def esc(s: str) -> str:
        return s.replace("&", "&amp;").replace("<", "&lt;").replace('"', "&quot;")

    return f"""<?xml version="1.0"?>
<robot name="{esc(robot)}">
  <link name="base"/>
  <link name="{esc(link)}"><visual><geometry><mesh filename="{esc(mesh)}"/></geometry></visual>
  </link>
  <link name="l2"><visual><geometry><box size="0.1 0.1 0.5"/></geometry></visual></link>
  <joint name="{esc(j1)}" type="revolute"><parent link="base"/><child link="{esc(link)}"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" velocity="2" effort="1"/></joint>
  <joint name="{esc(j2)}" type="revolute"><parent link="{esc(link)}"/><child link="l2"/>
    <origin xyz="0 0 0.3"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" velocity="2" effort="1"/></joint>
</robot>
"""


@pytest.fixture
def robot_dir(tmp_path: Path) -> Path:
    """A robot folder with a mesh, and a file outside it (a sibling with the same prefix)."""
    folder = tmp_path / "robot"
    (folder / "meshes").mkdir(parents=True)
    (folder / "meshes" / "tet.stl").write_text(TET_STL)
    (tmp_path / "robot-evil").mkdir()
    (tmp_path / "robot-evil" / "tet.stl").write_text(TET_STL)
    (tmp_path / "secret.stl").write_text(TET_STL)
    return folder


ESCAPES = {
    "dot-dot": "../secret.stl",
    "deep dot-dot": "../../../../../../../../etc/passwd",
    "absolute": "/etc/passwd",
    "absolute, existing mesh": "{tmp}/secret.stl",
    "file URI": "file:///etc/passwd",
    "file URI, upper case": "FILE:///etc/passwd",
    "http URI": "http://127.0.0.1:9/mesh.stl",
    "package with dot-dot": "package://../secret.stl",
    "sibling with the same prefix": "../robot-evil/tet.stl",
    "dot-dot through the meshes folder": "meshes/../../secret.stl",
    "symbolic link": "meshes/link.stl",
}


@pytest.mark.parametrize("name", sorted(ESCAPES))
def test_mesh_outside_the_robot_folder_is_refused(name: str, robot_dir: Path) -> None:
    tmp = robot_dir.parent
    (robot_dir / "meshes" / "link.stl").symlink_to(tmp / "secret.stl")
    mesh = ESCAPES[name].replace("{tmp}", str(tmp))
    urdf = robot_dir / "robot.urdf"
    urdf.write_text(_robot_urdf(mesh))
    with pytest.raises(RobotError) as info:
        validate_urdf(urdf)
    message = str(info.value)
    assert f"mesh '{mesh}'" in message
    assert "refused" in message or "only package:// URIs and plain paths" in message
    with pytest.raises(RobotError):
        hstraj.load_robot(urdf)
    with pytest.raises(RobotError):
        resolve_resource(mesh, [robot_dir])


def test_mesh_inside_the_robot_folder_is_accepted(robot_dir: Path) -> None:
    """The control: the same checks let a proper mesh through (relative and package://)."""
    urdf = robot_dir / "robot.urdf"
    urdf.write_text(_robot_urdf("meshes/tet.stl"))
    assert validate_urdf(urdf) == ((robot_dir / "meshes" / "tet.stl").resolve(),)
    pkg = robot_dir.parent / "share"
    (pkg / "mypkg" / "meshes").mkdir(parents=True)
    (pkg / "mypkg" / "meshes" / "tet.stl").write_text(TET_STL)
    assert resolve_resource("package://mypkg/meshes/tet.stl", [robot_dir, pkg]) == (
        pkg / "mypkg" / "meshes" / "tet.stl"
    ).resolve()
    robot = hstraj.load_robot(urdf)
    meshes = [g.meshPath for g in robot.visual_model.geometryObjects]
    assert str((robot_dir / "meshes" / "tet.stl").resolve()) in meshes


def _plan_for(robot: Any, case_name: str = "c") -> Any:
    q = np.array([[0.0, 0.0], [1.0, 0.5], [0.0, 1.0]])
    return plan_joints(
        q, Limits(np.ones(2), np.ones(2), np.ones(2)), joint_names=robot.joint_names,
        robot=robot, max_evals=30, seed=1, case_name=case_name,
    )


def test_html_export_refuses_a_mesh_swapped_for_a_link_after_loading(robot_dir: Path) -> None:
    """The URDF was checked at load time; the export checks again what it would embed."""
    from hstraj.viz.animation import export_result_html

    urdf = robot_dir / "robot.urdf"
    urdf.write_text(_robot_urdf("meshes/tet.stl"))
    robot = hstraj.load_robot(urdf)  # checked, meshes not read yet
    result = _plan_for(robot)
    mesh = robot_dir / "meshes" / "tet.stl"
    mesh.unlink()
    mesh.symlink_to(robot_dir.parent / "secret.stl")  # now it points out of the folder
    page = robot_dir.parent / "animation.html"
    with pytest.raises(RobotError, match="outside the robot's folders"):
        export_result_html(result, page)
    assert not page.exists()
    assert not list(page.parent.glob(".animation.html*"))  # no temporary file left


# --------------------------------------------------------------------------------------------
# Names in HTML and plots
# --------------------------------------------------------------------------------------------

EVIL_CASE = "<script>alert(\"case\")</script> 'q' & $x$"
EVIL_JOINTS = ("<script>alert(1)</script>", "$\\frac{1}{2$ \"j'2\" 50$")
EVIL_LINK = "<img src=x onerror=alert('link')>"
EVIL_ROBOT = "</title><script>alert('robot')</script>"


@pytest.fixture
def evil_robot(robot_dir: Path) -> Any:
    # a file name with markup in it too (the page shows the robot's file name)
    urdf = robot_dir / "<b onmouseover=alert('file')>.urdf"
    urdf.write_text(
        _robot_urdf("meshes/tet.stl", robot=EVIL_ROBOT, j1=EVIL_JOINTS[0], j2=EVIL_JOINTS[1],
                    link=EVIL_LINK)
    )
    robot = hstraj.load_robot(urdf)
    assert robot.joint_names == EVIL_JOINTS
    return robot


def test_names_are_escaped_in_the_html(evil_robot: Any, tmp_path: Path) -> None:
    from hstraj.viz.animation import export_result_html

    result = _plan_for(evil_robot, EVIL_CASE)
    page = export_result_html(result, tmp_path / "animation.html").read_text(encoding="utf-8")
    for raw in (EVIL_CASE, *EVIL_JOINTS, EVIL_LINK, EVIL_ROBOT, "<b onmouseover"):
        assert raw not in page
    for markup in ("<script>alert", "<img src=x", "onerror=alert", "</title><script>"):
        assert markup not in page
    assert "&lt;script&gt;alert(&quot;case&quot;)&lt;/script&gt;" in page
    assert "&lt;b onmouseover=alert(&#x27;file&#x27;)&gt;.urdf" in page
    # the page's own markup is intact: one title, the viewer script and the driver script
    assert page.count("<title>") == 1 and page.count("</title>") == 1
    assert page.count("<script>") == 2


def test_names_are_literal_text_in_plots(evil_robot: Any, tmp_path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hstraj.viz.plotting import plot_comparison, plot_profiles

    result = _plan_for(evil_robot, EVIL_CASE)
    with matplotlib.rc_context({"svg.fonttype": "none"}):  # text stays text in the SVG
        fig = plot_profiles(result, path=tmp_path / "profiles.png", formats=("png", "svg"))
        comparison = plot_comparison([result, result], tmp_path / "comparison.png")
    try:
        titles = [fig.axes[j].title for j in range(len(EVIL_JOINTS))]
        for text, name in zip(titles, EVIL_JOINTS, strict=True):
            shown, is_math = text._preprocess_math(text.get_text())  # what gets drawn
            assert (shown, is_math) == (name, False)
        for figure in (fig, comparison):
            suptitle = figure.get_suptitle()
            shown, is_math = figure._suptitle._preprocess_math(suptitle)
            assert not is_math
            assert EVIL_CASE in shown
        svg = (tmp_path / "profiles.svg").read_text(encoding="utf-8")
        assert "<script" not in svg and "<img" not in svg
        assert "&lt;script&gt;alert(1)&lt;/script&gt;" in svg
    finally:
        plt.close(fig)
        plt.close(comparison)


def test_case_name_cannot_steer_the_default_output_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from hstraj.cli import main

    work = tmp_path / "work"
    work.mkdir()
    case = tmp_path / "case.toml"
    case.write_text(_joint_case(QH165, ["joint_1"], [[0.0], [10.0]], name="../../escaped"))
    monkeypatch.chdir(work)
    assert main(["plan", str(case), "--max-evals", "20", "--no-html", "--no-plots",
                 "--quiet"]) == 0
    written = [p for p in tmp_path.rglob("*") if p.is_file() and p != case]
    assert written and all(p.is_relative_to(work / "hstraj-out") for p in written)


# --------------------------------------------------------------------------------------------
# Fuzzing the case parser
# --------------------------------------------------------------------------------------------

_GOOD = tomllib.loads((ROOT / "hstraj" / "data" / "qh165_spot_weld.toml").read_text())

_scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**70), 2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=30),
    st.sampled_from(["deg", "rad", "example-robot-data:", "example-robot-data:ur5",
                     "~nobody-here/x.urdf", "a" * 300, "x\x00y", "/", ".", "robots/qh165.urdf"]),
)
_values = st.recursive(
    _scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=8),
        st.dictionaries(st.text(max_size=12), inner, max_size=6),
    ),
    max_leaves=25,
)
_known_keys = sorted(
    {"name", "angle_unit", "robot", "limits", "boundary", "ik", "via_points", "reference",
     "urdf", "base_frame", "tip_frame", "joint_names", "dh", "joint_limits", "velocity",
     "acceleration", "jerk", "lower", "upper", "max_velocity", "q", "xyz", "rpy", "seed",
     "start_velocity", "end_velocity", "a", "alpha", "d", "theta_offset"}
)
_tables = st.recursive(
    st.dictionaries(st.sampled_from(_known_keys), _scalars, max_size=6),
    lambda inner: st.dictionaries(
        st.sampled_from(_known_keys), st.one_of(_values, inner, st.lists(inner, max_size=4)),
        max_size=8,
    ),
    max_leaves=40,
)


def _parse_or_project_error(call: Callable[[], object]) -> None:
    try:
        call()
    except HstrajError:
        pass  # the only exceptions allowed out


@_fuzz_settings(150)
@given(data=_tables)
def test_fuzz_random_tables(data: dict[str, Any]) -> None:
    _parse_or_project_error(lambda: case_from_dict(data, file=Path("fuzz.toml")))


def _paths(tree: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [prefix] if prefix else []
    if isinstance(tree, dict):
        for k, v in tree.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(tree, list):
        for i, v in enumerate(tree):
            out += _paths(v, (*prefix, i))
    return out


_GOOD_PATHS = _paths(_GOOD)


@_fuzz_settings(800)
@given(
    edits=st.lists(
        st.tuples(st.sampled_from(_GOOD_PATHS), st.one_of(st.just("delete"), _values)),
        min_size=1,
        max_size=3,
    )
)
def test_fuzz_mutated_case(edits: list[tuple[tuple[Any, ...], Any]]) -> None:
    data = copy.deepcopy(_GOOD)
    for path, value in edits:
        parent = data
        try:
            for key in path[:-1]:
                parent = parent[key]
            if value == "delete":
                del parent[path[-1]]
            else:
                parent[path[-1]] = value
        except (KeyError, IndexError, TypeError):
            continue  # an earlier edit removed or replaced this path
    _parse_or_project_error(lambda: case_from_dict(data, file=ROOT / "case.toml"))


_TOML_PIECES = st.sampled_from([
    "[limits]\n", "[robot]\n", "[[via_points]]\n", "[boundary]\n", "[ik]\n", "[robot.dh]\n",
    'angle_unit = "deg"\n', 'angle_unit = "rad"\n', 'urdf = "robots/qh165.urdf"\n',
    "velocity = [1.0, 2.0]\n", "acceleration = [1, 2]\n", "jerk = [nan, inf]\n",
    "q = [0.0, 1e308]\n", "q = [-inf]\n", "xyz = [1, 2, 3]\n", "rpy = [0, 0, 0]\n",
    'joint_names = ["a", "b"]\n', "name = ''\n", "seed = []\n", "x = {a = 1}\n", "= 1\n",
    "[a.b.c]\n", "t = 1979-05-27T07:32:00Z\n", 'lower = ["1"]\n', "\x00", "\ufeff",
])


@_fuzz_settings(1500)
@given(text=st.one_of(st.text(max_size=200), st.lists(_TOML_PIECES, max_size=20).map("".join)))
def test_fuzz_case_file_text(text: str, tmp_path_factory: pytest.TempPathFactory) -> None:
    path = tmp_path_factory.getbasetemp() / "fuzz-text.toml"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    _parse_or_project_error(lambda: load_case(path))


@_fuzz_settings(1000)
@given(blob=st.binary(max_size=300))
def test_fuzz_case_file_bytes(blob: bytes, tmp_path_factory: pytest.TempPathFactory) -> None:
    path = tmp_path_factory.getbasetemp() / "fuzz-bytes.toml"
    path.write_bytes(blob)
    _parse_or_project_error(lambda: load_case(path))


@pytest.mark.parametrize(
    ("urdf", "words"),
    [
        ("~nobody-here/robot.urdf", "no such home folder"),
        ("a" * 300 + ".urdf", "not found"),
        ("x\x00y.urdf", "not found"),
    ],
)
def test_hostile_urdf_paths_in_a_case(urdf: str, words: str) -> None:
    """Found by the fuzz run: these crashed the parser with RuntimeError and OSError."""
    data = copy.deepcopy(_GOOD)
    data["robot"]["urdf"] = urdf
    with pytest.raises(CaseError, match=words):
        case_from_dict(data, file=Path("c.toml"))


def test_fuzz_found_nothing_wrong_with_a_valid_case() -> None:
    """The control: the unmutated case parses (the fuzz tests must not all fail by design)."""
    case = case_from_dict(copy.deepcopy(_GOOD), file=ROOT / "hstraj" / "data" / "x.toml")
    assert case.n_via == 6 and not math.isnan(float(case.jerk.sum()))
