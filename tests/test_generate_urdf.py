"""robots/qh165.urdf: reproducible from the case file, and the same robot as its D-H table."""

from __future__ import annotations

import importlib.util
import math
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import defusedxml.ElementTree as ET
import numpy as np
import pinocchio as pin
import pytest

from hstraj.kinematics.dh import dh_forward

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "robots" / "qh165.urdf"
PACKAGED = ROOT / "hstraj" / "data" / "robots" / "qh165.urdf"
SCRIPT = ROOT / "robots" / "generate_qh165.py"


@pytest.fixture(scope="module")
def generator() -> ModuleType:
    spec = importlib.util.spec_from_file_location("generate_qh165", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    try:
        spec.loader.exec_module(module)
    finally:
        del sys.modules[spec.name]
    return module


@pytest.fixture(scope="module")
def case(case_path: Path) -> dict:
    with open(case_path, "rb") as f:
        return tomllib.load(f)


@pytest.fixture(scope="module")
def dh(case: dict) -> dict:
    raw = case["robot"]["dh"]
    return {
        "a": raw["a"],
        "d": raw["d"],
        "alpha": [math.radians(v) for v in raw["alpha"]],
        "theta_offset": [math.radians(v) for v in raw["theta_offset"]],
    }


@pytest.fixture(scope="module")
def model() -> pin.Model:
    return pin.buildModelFromUrdf(str(COMMITTED))


def test_the_two_copies_are_identical() -> None:
    assert COMMITTED.read_bytes() == PACKAGED.read_bytes()


def test_generator_reproduces_the_committed_file(generator: ModuleType, case_path: Path) -> None:
    assert generator.urdf_bytes(case_path) == COMMITTED.read_bytes()


def test_generator_script_writes_the_same_bytes(tmp_path: Path, case_path: Path) -> None:
    out = tmp_path / "qh165.urdf"
    subprocess.run(
        [sys.executable, str(SCRIPT), "--case", str(case_path), "--output", str(out)],
        check=True,
        capture_output=True,
        timeout=120,
    )
    assert out.read_bytes() == COMMITTED.read_bytes()


def test_urdf_fk_equals_the_dh_product(
    model: pin.Model, dh: dict, case: dict, rng: np.random.Generator
) -> None:
    data = model.createData()
    tool = model.getFrameId("tool0")
    lower = np.radians(case["robot"]["joint_limits"]["lower"])
    upper = np.radians(case["robot"]["joint_limits"]["upper"])
    for _ in range(200):
        q = rng.uniform(lower, upper)
        pin.framesForwardKinematics(model, data, q)
        urdf = data.oMf[tool]
        ref = dh_forward(dh, q)
        assert np.linalg.norm(urdf.translation - ref[:3, 3]) < 1e-9
        assert np.linalg.norm(pin.log3(urdf.rotation.T @ ref[:3, :3])) < 1e-9


def test_each_link_frame_is_the_previous_dh_frame_turned_by_its_joint(
    model: pin.Model, dh: dict, rng: np.random.Generator
) -> None:
    data = model.createData()
    q = rng.uniform(-np.pi, np.pi, 6)
    pin.framesForwardKinematics(model, data, q)
    frames = dh_forward(dh, q, all_frames=True)
    for i in range(6):
        turn = np.eye(4)
        angle = q[i] + dh["theta_offset"][i]
        turn[:2, :2] = [[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]]
        expected = frames[i] @ turn
        got = data.oMf[model.getFrameId(f"link_{i + 1}")].homogeneous
        np.testing.assert_allclose(got, expected, atol=1e-9)


def test_joints_limits_and_links_follow_the_case(case: dict) -> None:
    root = ET.parse(COMMITTED).getroot()
    limits = case["robot"]["joint_limits"]
    joints = {j.get("name"): j for j in root.findall("joint")}
    assert [n for n, j in joints.items() if j.get("type") == "revolute"] == [
        f"joint_{i}" for i in range(1, 7)
    ]
    for i in range(6):
        limit = joints[f"joint_{i + 1}"].find("limit")
        for attribute, key in (("lower",) * 2, ("upper",) * 2, ("velocity", "max_velocity")):
            expected = math.radians(limits[key][i])
            assert float(limit.get(attribute)) == pytest.approx(expected, abs=1e-11)
        assert float(limit.get("effort")) > 0
    tool = joints["joint_6-tool0"]
    assert tool.get("type") == "fixed" and tool.find("child").get("link") == "tool0"
    links = [link.get("name") for link in root.findall("link")]
    assert links[0] == "base_link" and "tool0" in links
    parents = {j.find("child").get("link") for j in joints.values()}
    assert set(links) - parents == {"base_link"}  # the root


def test_geometry_is_primitive_two_coloured_with_plausible_inertia() -> None:
    root = ET.parse(COMMITTED).getroot()
    assert root.find(".//mesh") is None
    colours = {m.get("name"): m.find("color").get("rgba") for m in root.findall("material")}
    assert len(colours) == 2
    used = {v.find("material").get("name") for v in root.iter("visual")}
    assert used == set(colours)
    total = 0.0
    for link in root.findall("link"):
        if link.get("name") == "tool0":
            continue
        assert len(link.findall("visual")) >= 1
        mass = float(link.find("inertial/mass").get("value"))
        i = link.find("inertial/inertia").attrib
        tensor = np.array(
            [
                [float(i["ixx"]), float(i["ixy"]), float(i["ixz"])],
                [float(i["ixy"]), float(i["iyy"]), float(i["iyz"])],
                [float(i["ixz"]), float(i["iyz"]), float(i["izz"])],
            ]
        )
        eig = np.linalg.eigvalsh(tensor)
        assert mass > 0 and np.all(eig > 0)
        assert eig.max() <= eig.sum() - eig.max() + 1e-9  # triangle inequality of a body
        total += mass
    assert 500 < total < 2000  # a 165 kg-payload arm weighs about a tonne
