"""Files, folders, sizes, signals and numbers at the edges (issue 13, classes 5-9).

5. one output folder holds exactly one run's files: an earlier run's extra outputs are
   removed (and named), and the folder is locked while a run moves its files in;
6. inputs that are not regular files (a FIFO, ``/dev/zero``, a folder), files over the
   size bounds, and URDFs of more links than the bound are refused before anything reads
   them whole or hands them to Pinocchio, each with one line;
7. long trajectories: the CSV and JSON are streamed (memory does not grow with the file),
   the animation's frames are capped (with a note in the page), and what can be checked
   before planning (the sample count of the shortest possible plan) is;
8. names and numbers at the edges: over-long path components and case names, extreme
   ``--rate`` values, stretch factors a hair above 1, folders that exist but take no files;
9. interrupted runs: stale staging folders are removed by the next run into the folder,
   SIGTERM is handled like SIGINT, and start-up is inside the clean-error path.

Each class is a table run through the command line (in-process and, where a signal or a
hang is involved, a real subprocess with a timeout) and, where there is one, the API.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

import hstraj
import hstraj.errors
from hstraj.cli import main
from hstraj.errors import CaseError, HstrajError, RobotError

from .urdf_text import J, chain_urdf, joint_case, write_robot

ARM = [J("a", "revolute", -2.0, 2.0), J("b", "revolute", -2.0, 2.0)]
Q = [[0.0, 0.0], [0.8, -0.5], [1.2, 0.4]]
FAST = ["--max-evals", "60", "--quiet"]
PY = [sys.executable, "-m", "hstraj"]


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    out = capsys.readouterr()
    return code, out.out, out.err


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def _case(tmp: Path, *, visual: bool = False, **kwargs: object) -> Path:
    urdf = write_robot(tmp, ARM, visual=visual)
    path = tmp / "case.toml"
    path.write_text(joint_case(urdf, kwargs.pop("q", Q), **kwargs), encoding="utf-8")  # type: ignore[arg-type]
    return path


def _files(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if not p.is_dir())


# -- 5. outputs of different runs ----------------------------------------------------------

MIXED_RUNS = [
    # first run's options, second run's options, files the folder must hold afterwards
    (["--spline", "quintic"], ["--spline", "cubic", "--no-plots"],
     ["animation.html", "result.json", "trajectory.csv", "trajectory.json"]),
    (["--spline", "quintic", "--svg"], ["--spline", "cubic", "--no-html"],
     ["profiles.png", "result.json", "trajectory.csv", "trajectory.json"]),
    (["--no-plots"], ["--no-plots", "--no-html"],
     ["result.json", "trajectory.csv", "trajectory.json"]),
]


@pytest.mark.parametrize(("first", "second", "expected"), MIXED_RUNS)
def test_a_folder_holds_one_runs_files(
    first: list[str], second: list[str], expected: list[str], tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    case, out = _case(tmp_path, visual=True), tmp_path / "out"
    code, _, err = _run(["plan", str(case), "--out", str(out), *FAST, *first], capsys)
    assert code == 0, err
    (out / "notes.txt").write_text("mine\n")  # not an hstraj output: never touched
    code, stdout, err = _run(["plan", str(case), "--out", str(out), "--max-evals", "60",
                              *second], capsys)
    assert code == 0, err
    assert _files(out) == sorted([*expected, "notes.txt"])
    removed = sorted(set(_files_of_first(first)) - set(expected))
    for name in removed:
        assert name in stdout  # the run says which earlier files it removed
    doc = json.loads((out / "result.json").read_text())
    spline = second[second.index("--spline") + 1] if "--spline" in second else "quintic"
    assert doc["spline"] == spline
    assert doc["trajectory"]["degree"] == (3 if spline == "cubic" else 5)


def _files_of_first(first: list[str]) -> list[str]:
    names = ["result.json", "trajectory.csv", "trajectory.json"]
    if "--no-plots" not in first:
        names += ["profiles.png", "profiles.svg"] if "--svg" in first else ["profiles.png"]
    if "--no-html" not in first:
        names.append("animation.html")
    return names


def test_the_folder_lock_holds_back_a_second_run(tmp_path: Path) -> None:
    """While another holder has the folder's lock, a run stages its files but moves none."""
    from hstraj.io.outputs import folder_lock, write_outputs

    case, out = _case(tmp_path), tmp_path / "out"
    result = hstraj.plan(case, max_evals=60)
    out.mkdir()
    done: list[object] = []
    with folder_lock(out):  # flock: another open of the folder, even in this process, waits
        thread = threading.Thread(
            target=lambda: done.append(write_outputs(result, out, html=False, plots=False)))
        thread.start()
        deadline = time.monotonic() + 120
        while not any(p.name == "trajectory.json" for p in out.glob(".hstraj-stage-*/*")):
            assert thread.is_alive() and time.monotonic() < deadline
            time.sleep(0.01)
        time.sleep(0.3)
        assert thread.is_alive() and not (out / "result.json").exists()  # waiting
    thread.join(timeout=120)
    assert done and _files(out) == ["result.json", "trajectory.csv", "trajectory.json"]


def test_concurrent_runs_leave_one_runs_files(tmp_path: Path) -> None:
    case, out = _case(tmp_path), tmp_path / "out"
    procs = [
        subprocess.Popen([*PY, "plan", str(case), "--out", str(out), "--no-html", "--no-plots",
                          "--spline", spline, *FAST], stderr=subprocess.PIPE, text=True)
        for spline in ("cubic", "quintic", "cubic", "quintic")
    ]
    assert [p.wait(timeout=300) for p in procs] == [0, 0, 0, 0]
    assert _files(out) == ["result.json", "trajectory.csv", "trajectory.json"]
    doc = json.loads((out / "result.json").read_text())
    # the samples are of the same run as result.json: compare their first moving rows
    points = json.loads((out / "trajectory.json").read_text())["points"]
    csv_rows = (out / "trajectory.csv").read_text().splitlines()[1:]
    samples = doc["trajectory"]["samples"]  # cubic and quintic runs differ in T, so in count
    assert len(points) == len(csv_rows) == samples["count"]
    assert float(csv_rows[-1].split(",")[0]) == samples["last_time"]


# -- 6. huge inputs and non-regular files --------------------------------------------------


def _fifo(tmp: Path, name: str) -> Path:
    path = tmp / name
    os.mkfifo(path)
    return path


def _sparse(tmp: Path, name: str, size: int) -> Path:
    path = tmp / name
    with open(path, "wb") as handle:
        handle.truncate(size)
    return path


def _nested(tmp: Path) -> Path:
    path = tmp / "case.toml"
    path.write_text("x = " + "[" * 100_000 + "]" * 100_000 + "\n", encoding="utf-8")
    return path


def _many_links(tmp: Path, n: int) -> Path:
    joints = [J(f"j{k}", "revolute", -1.0, 1.0) for k in range(n)]
    path = tmp / "many.urdf"
    path.write_text(chain_urdf(joints, visual=False), encoding="utf-8")
    return path


NOT_REGULAR = [
    # (label, make the case path or the URDF path, which one, words of the message)
    ("case is a FIFO", lambda t: _fifo(t, "case.toml"), "case", ("not a regular file",)),
    ("case is /dev/zero", lambda t: Path("/dev/zero"), "case", ("not a regular file",)),
    ("case is too large", lambda t: _sparse(t, "case.toml", 64 * 2**20), "case",
     ("too large", "MB")),
    ("URDF is a FIFO", lambda t: _fifo(t, "robot.urdf"), "urdf", ("not a regular file",)),
    ("URDF is /dev/zero", lambda t: Path("/dev/zero"), "urdf", ("not a regular file",)),
    ("URDF is too large", lambda t: _sparse(t, "robot.urdf", 300 * 2**20), "urdf",
     ("too large", "MB")),
    ("URDF of 6000 links", lambda t: _many_links(t, 6000), "urdf", ("links", "at most")),
    ("URDF of 1002 links", lambda t: _many_links(t, 1000), "urdf", ("1002 links", "at most")),
    ("case nested too deeply", lambda t: _nested(t), "case", ("nested too deeply",)),
]


def _not_regular_case(tmp: Path, make: object, which: str) -> Path:
    target = make(tmp)  # type: ignore[operator]
    if which == "case":
        return target
    path = tmp / "case.toml"
    path.write_text(joint_case(target, Q, joint_names=None), encoding="utf-8")
    return path


@pytest.mark.parametrize(("label", "make", "which", "words"), NOT_REGULAR,
                         ids=[r[0] for r in NOT_REGULAR])
def test_non_regular_and_huge_inputs_cli(
    label: str, make: object, which: str, words: tuple[str, ...], tmp_path: Path
) -> None:
    case = _not_regular_case(tmp_path, make, which)
    out = tmp_path / "out"
    # a subprocess with a timeout: without the fix these hang, eat memory or segfault
    proc = subprocess.run([*PY, "plan", str(case), "--out", str(out), "--no-html",
                           "--no-plots", *FAST], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr[-2000:]
    line = _one_line(proc.stderr)
    for w in words:
        assert w in line, line
    assert not out.exists() or _files(out) == []


API_NOT_REGULAR = [
    ("load_case of a FIFO", lambda t: hstraj.load_case(_fifo(t, "c.toml")), CaseError,
     "not a regular file"),
    ("load_case of /dev/zero", lambda t: hstraj.load_case("/dev/zero"), CaseError,
     "not a regular file"),
    ("load_robot of a FIFO", lambda t: hstraj.load_robot(_fifo(t, "r.urdf")), RobotError,
     "not a regular file"),
    ("load_robot of /dev/zero", lambda t: hstraj.load_robot("/dev/zero"), RobotError,
     "not a regular file"),
    ("load_robot of 6000 links", lambda t: hstraj.load_robot(_many_links(t, 6000)),
     RobotError, "links"),
]


@pytest.mark.parametrize(("label", "call", "error", "words"), API_NOT_REGULAR,
                         ids=[r[0] for r in API_NOT_REGULAR])
def test_non_regular_and_huge_inputs_api(
    label: str, call: object, error: type[HstrajError], words: str, tmp_path: Path
) -> None:
    code = (
        "import sys, pathlib, hstraj\n"
        f"sys.path.insert(0, {str(Path(__file__).parents[1])!r})\n"
        f"from tests.test_reliability import API_NOT_REGULAR\n"
        f"row = [r for r in API_NOT_REGULAR if r[0] == {label!r}][0]\n"
        "try:\n    row[1](pathlib.Path(sys.argv[1]))\n"
        "except row[2] as exc:\n    print('ERR', exc)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.startswith("ERR") and words in proc.stdout, proc.stdout


def test_a_robot_of_many_links_within_the_bound_loads(tmp_path: Path) -> None:
    robot = hstraj.load_robot(_many_links(tmp_path, 300))
    assert robot.n_joints == 300


URDF_DROPS = [
    # (label, the base URDF text -> a URDF urdfdom parses only in part)
    ("mass nan", lambda u: u.replace('<mass value="1"/>', '<mass value="nan"/>', 2)),
    ("mass with a unit", lambda u: u.replace('<mass value="1"/>', '<mass value="1kg"/>', 2)),
    ("inertia of words", lambda u: u.replace('ixx="0.01"', 'ixx="small"', 2)),
]


@pytest.mark.parametrize(("label", "spoil"), URDF_DROPS, ids=[r[0] for r in URDF_DROPS])
def test_a_urdf_parsed_only_in_part_is_refused(label: str, spoil: object, tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    """urdfdom drops an <inertial> it cannot parse (mass 0) and goes on: torques too low.

    Before: the plan ran, with urdfdom's four lines on stderr and a link of mass 0.
    """
    urdf = write_robot(tmp_path, ARM)
    urdf.write_text(spoil(urdf.read_text()), encoding="utf-8")  # type: ignore[operator]
    with pytest.raises(RobotError, match="cannot be parsed and would be dropped"):
        hstraj.load_robot(urdf)
    case = tmp_path / "case.toml"
    case.write_text(joint_case(urdf, Q), encoding="utf-8")
    code, _, err = _run(["plan", str(case), "--out", str(tmp_path / "out"), *FAST], capsys)
    assert code == 2 and "inertial" in _one_line(err).lower()


# -- 6. mesh files of a URDF (loaded by Pinocchio and meshcat for the animation) ------------

def _stl(path: Path, triangles: int) -> Path:
    """A binary STL of ``triangles`` small triangles (84 + 50 n bytes)."""
    rec = np.zeros(triangles, dtype=[("n", "<f4", 3), ("v", "<f4", 9), ("a", "<u2")])
    rec["v"] = (np.arange(triangles * 9, dtype=np.float32).reshape(-1, 9) % 7) * 0.01
    path.write_bytes(b"\0" * 80 + np.uint32(triangles).tobytes() + rec.tobytes())
    return path


def _mesh_robot(tmp: Path, visual: list[str], collision: list[str] = ()) -> Path:  # type: ignore[assignment]
    """A one-joint URDF in ``tmp`` whose base link draws the given mesh files."""
    vis = "".join(f'<visual><geometry><mesh filename="{m}"/></geometry></visual>' for m in visual)
    col = "".join(f'<collision><geometry><mesh filename="{m}"/></geometry></collision>'
                  for m in collision)
    inertial = ('<inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" '
                'iyz="0" izz="0.01"/></inertial>')
    path = tmp / "robot.urdf"
    path.write_text(
        f'<robot name="m"><link name="base">{vis}{col}</link><link name="l0">{inertial}</link>'
        '<joint name="a" type="revolute"><parent link="base"/><child link="l0"/>'
        '<origin xyz="0 0 0.3"/><axis xyz="0 0 1"/>'
        '<limit lower="-2" upper="2" velocity="2" effort="10"/></joint></robot>',
        encoding="utf-8")
    return path


def _textured(tmp: Path, texture_bytes: int) -> list[str]:
    """A Collada mesh of example-robot-data that names a texture, the texture sparse."""
    from hstraj.kinematics.example_robots import example_robot_urdf

    urdf, _ = example_robot_urdf("anymal_c")
    src = next(Path(urdf).parents[1].rglob("battery.dae"))
    (tmp / "battery.dae").write_bytes(src.read_bytes())
    _sparse(tmp, "battery.jpg", texture_bytes)
    return ["battery.dae"]


MESH_ROWS = [
    # (label, make the mesh files -> (visual, collision) names, words, plans with --no-html)
    ("mesh is a FIFO", lambda t: ([_fifo(t, "m.stl").name], []), ("FIFO", "m.stl"), False),
    ("mesh is a folder", lambda t: ([(t / "m.stl").mkdir() or "m.stl"], []),
     ("folder", "m.stl"), False),
    ("mesh over the bound", lambda t: ([_sparse(t, "m.stl", 3 * 2**30).name], []),
     ("m.stl", "too large", "3072 MB", "--no-html"), True),
    ("meshes over the bound together",
     lambda t: ([_sparse(t, f"m{k}.stl", 50 * 2**20).name for k in range(3)], []),
     ("together", "150 MB", "m0.stl", "--no-html"), True),
    ("collision mesh over the bound, no visuals",
     lambda t: ([], [_sparse(t, "c.stl", 100 * 2**20).name]),
     ("collision mesh", "c.stl", "too large", "--no-html"), True),
    ("Collada texture over the bound", lambda t: (_textured(t, 100 * 2**20), []),
     ("texture", "battery.jpg", "too large"), True),
]


@pytest.mark.parametrize(("label", "make", "words", "no_html_plans"), MESH_ROWS,
                         ids=[r[0] for r in MESH_ROWS])
def test_mesh_files_are_regular_and_bounded_cli(
    label: str, make: object, words: tuple[str, ...], no_html_plans: bool, tmp_path: Path
) -> None:
    """Refused before planning, in one line naming the file; --no-html plans regardless."""
    visual, collision = make(tmp_path)  # type: ignore[operator]
    urdf = _mesh_robot(tmp_path, visual, collision)
    case = tmp_path / "case.toml"
    case.write_text(joint_case(urdf, [[0.0], [1.0], [0.5]], joint_names=["a"]),
                    encoding="utf-8")
    out = tmp_path / "out"
    # a subprocess with a timeout: unbounded, these hang or take gigabytes (a 100 MB STL:
    # 2.4 GB resident, 2 minutes, a 134 MB page)
    proc = subprocess.run([*PY, "plan", str(case), "--out", str(out), "--no-plots",
                           "--max-evals", "60"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr[-2000:]
    line = _one_line(proc.stderr)
    for w in words:
        assert w in line, line
    assert proc.stdout == ""  # refused before planning: no plan summary
    assert not out.exists() or _files(out) == []
    if no_html_plans:  # the meshes are the animation's: a plan without it is unaffected
        proc = subprocess.run([*PY, "plan", str(case), "--out", str(out), "--no-plots",
                               "--no-html", *FAST], capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, proc.stderr[-2000:]
        assert _files(out) == ["result.json", "trajectory.csv", "trajectory.json"]


def test_a_device_in_a_search_folder_is_not_a_mesh(tmp_path: Path) -> None:
    """/dev/zero reached through a search folder: refused at load, not read forever."""
    urdf = _mesh_robot(tmp_path, ["zero"])
    with pytest.raises(RobotError, match="character device, not a regular file"):
        hstraj.load_robot(urdf, search_dirs=["/dev"])


@pytest.mark.parametrize("over", [False, True])
def test_a_mesh_at_the_bound_animates_and_one_byte_over_is_refused(
    over: bool, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The edge of the per-file bound, through the API (the bound lowered to a small mesh)."""
    import hstraj.kinematics.urdf as urdf_module
    from hstraj.viz.animation import export_html

    mesh = _stl(tmp_path / "m.stl", 200)
    size = mesh.stat().st_size
    monkeypatch.setattr(urdf_module, "MAX_MESH_BYTES", size - 1 if over else size)
    robot = hstraj.load_robot(_mesh_robot(tmp_path, ["m.stl"]))
    traj = hstraj.plan_joints([[0.0], [1.0]], hstraj.Limits([1.0], [2.0], [5.0]),
                              max_evals=30, joint_names=["a"]).trajectory
    if over:
        with pytest.raises(RobotError, match=r"m\.stl' is too large"):
            export_html(robot, traj, tmp_path / "a.html")
        assert not (tmp_path / "a.html").exists()
    else:
        page = export_html(robot, traj, tmp_path / "a.html").read_text()
        assert "hstraj" in page and len(page) > size


# -- 7. long trajectories ------------------------------------------------------------------


def _long_result(seconds: float) -> hstraj.PlanResult:
    """A one-joint rest-to-rest plan of about ``seconds`` (slow limits)."""
    dist = 1.0
    v = 2.0 * dist / seconds
    limits = hstraj.Limits([v], [100.0], [1000.0])
    return hstraj.plan_joints([[0.0], [dist]], limits, spline="cubic", max_evals=60,
                              joint_names=["a"])


def test_csv_and_json_are_streamed(tmp_path: Path) -> None:
    result = _long_result(400.0)
    traj = result.trajectory
    for writer, name in ((traj.to_csv, "t.csv"), (traj.to_json, "t.json")):
        tracemalloc.start()
        writer(tmp_path / name, 250.0)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        size = (tmp_path / name).stat().st_size
        assert size > 5_000_000
        assert peak < size / 4, (name, peak, size)


def _reference_csv(traj: hstraj.Trajectory, rate: float) -> str:
    """The CSV built in memory from `Trajectory.sample` with the csv module (the old way)."""
    import csv
    import io

    s = traj.sample(rate)
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["time"] + [f"{n}{x}" for n in traj.joint_names
                                for x in ("_pos", "_vel", "_acc", "_jerk")])
    block = np.stack([s.position, s.velocity, s.acceleration, s.jerk], axis=2)
    for t, row in zip(s.time.tolist(), block.reshape(s.n_samples, -1).tolist(), strict=True):
        writer.writerow([repr(t), *map(repr, row)])
    return buffer.getvalue()


def _reference_points(traj: hstraj.Trajectory, rate: float) -> list[dict]:
    s = traj.sample(rate)
    out = []
    for k, t in enumerate(s.time.tolist()):
        ns = round(t * 1e9)
        out.append({"positions": s.position[k].tolist(), "velocities": s.velocity[k].tolist(),
                    "accelerations": s.acceleration[k].tolist(), "effort": [],
                    "time_from_start": {"sec": ns // 10**9, "nanosec": ns % 10**9}})
    return out


@pytest.mark.parametrize("seconds", [3.0, 40.0])  # 40 s at 250 Hz: several blocks
def test_streamed_files_are_the_documents(seconds: float, tmp_path: Path) -> None:
    traj = _long_result(seconds).trajectory
    path = traj.to_json(tmp_path / "t.json", 250.0)
    text = path.read_text()
    assert text == json.dumps(json.loads(text)) + "\n"  # what json.dumps writes, exactly
    doc = json.loads(text)
    assert list(doc) == ["header", "joint_names", "points"]
    assert doc["points"] == _reference_points(traj, 250.0)
    assert doc == traj.json_document(250.0)
    assert traj.to_csv(tmp_path / "t.csv", 250.0).read_text() == _reference_csv(traj, 250.0)
    effort = np.arange(traj.sample(250.0).n_samples, dtype=float)[:, None] * 0.5
    doc = json.loads(traj.to_json(tmp_path / "e.json", 250.0, effort=effort).read_text())
    assert [p["effort"] for p in doc["points"]] == effort.tolist()


class _Dynamics:
    """A two-joint inverse dynamics with a gravity-like term; records each call's rows."""

    def __init__(self) -> None:
        self.calls: list[int] = []

    def __call__(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        self.calls.append(q.shape[0])
        return 2.0 * qdd + 0.1 * qd + 0.3 * np.cos(q)


def _long_torque_result(seconds: float, dyn: _Dynamics) -> hstraj.PlanResult:
    """A two-joint torque-limited plan of about ``seconds`` (slow velocity limits)."""
    v = 2.0 / seconds
    limits = hstraj.Limits([v, v], [100.0, 100.0], [1000.0, 1000.0], torque=[1.0, 1.0])
    return hstraj.plan_joints([[0.0, 0.0], [1.0, -0.5]], limits, spline="cubic", max_evals=60,
                              joint_names=["a", "b"], inverse_dynamics=dyn)


def _reference_effort_csv(traj: hstraj.Trajectory, rate: float, effort: np.ndarray) -> str:
    """The torque CSV built whole with the csv module: samples and efforts at once."""
    import csv
    import io

    s = traj.sample(rate)
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["time"] + [f"{n}{x}" for n in traj.joint_names
                                for x in ("_pos", "_vel", "_acc", "_jerk", "_effort")])
    block = np.stack([s.position, s.velocity, s.acceleration, s.jerk, effort], axis=2)
    for t, row in zip(s.time.tolist(), block.reshape(s.n_samples, -1).tolist(), strict=True):
        writer.writerow([repr(t), *map(repr, row)])
    return buffer.getvalue()


@pytest.mark.parametrize("seconds", [3.0, 40.0])  # 40 s at 250 Hz: 10 blocks
def test_the_torque_exports_are_streamed(seconds: float, tmp_path: Path) -> None:
    """A torque-limited plan's CSV and JSON: torques computed per block, equal to whole."""
    from hstraj.io.outputs import write_outputs
    from hstraj.trajectory import _BLOCK

    dyn = _Dynamics()
    result = _long_torque_result(seconds, dyn)
    traj = result.trajectory
    s = traj.sample(250.0)
    whole = 2.0 * s.acceleration + 0.1 * s.velocity + 0.3 * np.cos(s.position)
    dyn.calls.clear()
    (tmp_path / "out").mkdir()
    write_outputs(result, tmp_path / "out", rate=250.0, html=False, plots=False)
    blocks = -(-s.n_samples // _BLOCK)
    # One call per block of samples for the CSV, one for the JSON; none over a block.
    assert len(dyn.calls) == 2 * blocks and max(dyn.calls) <= _BLOCK, dyn.calls[:5]
    assert sum(dyn.calls) == 2 * s.n_samples
    text = (tmp_path / "out" / "trajectory.csv").read_text()
    assert text == _reference_effort_csv(traj, 250.0, whole)
    assert text == traj.csv_text(250.0, whole)  # the unstreamed export, effort given whole
    data = hstraj.io.export.read_csv(tmp_path / "out" / "trajectory.csv")
    np.testing.assert_array_equal(data.effort, whole)
    doc = json.loads((tmp_path / "out" / "trajectory.json").read_text())
    assert [p["effort"] for p in doc["points"]] == whole.tolist()
    assert doc == traj.json_document(250.0, whole)
    # A given array streams too: sliced per block, the same bytes.
    assert traj.to_csv(tmp_path / "given.csv", 250.0, effort=whole).read_text() == text


def test_the_torque_exports_take_flat_memory(tmp_path: Path) -> None:
    """Writing a torque-limited plan twice as long takes about no more memory (tracemalloc).

    Built whole, the text alone grows with the file; streamed, only the time grid (8 bytes
    a sample) does, under a tenth of the file's growth (measured: about 5%).
    """
    from hstraj.io.outputs import plan_efforts

    peaks: dict[str, list[int]] = {"t.csv": [], "t.json": []}
    sizes: dict[str, list[int]] = {"t.csv": [], "t.json": []}
    for seconds in (75.0, 150.0):
        result = _long_torque_result(seconds, _Dynamics())
        for writer, name in ((result.trajectory.to_csv, "t.csv"),
                             (result.trajectory.to_json, "t.json")):
            tracemalloc.start()
            writer(tmp_path / name, 250.0, effort=plan_efforts(result))
            _, peak = tracemalloc.get_traced_memory()
            tracemalloc.stop()
            peaks[name].append(peak)
            sizes[name].append((tmp_path / name).stat().st_size)
    for name in peaks:
        grown = sizes[name][1] - sizes[name][0]
        assert grown > 4_000_000
        assert peaks[name][1] - peaks[name][0] < grown / 10, (name, peaks[name], sizes[name])


def test_an_effort_callable_of_the_wrong_shape_leaves_no_file(tmp_path: Path) -> None:
    traj = _long_result(20.0).trajectory
    with pytest.raises(hstraj.TrajectoryError, match="effort callable"):
        traj.to_csv(tmp_path / "t.csv", 250.0, effort=lambda q, qd, qdd: q[:-1])
    with pytest.raises(hstraj.TrajectoryError, match="effort callable"):
        traj.to_json(tmp_path / "t.json", 250.0, effort=lambda q, qd, qdd: q * np.nan)
    assert _files(tmp_path) == []


def test_the_animation_frames_are_capped(tmp_path: Path) -> None:
    from hstraj.viz.animation import MAX_FRAMES

    result = _long_result(3600.0)
    robot = hstraj.load_robot(write_robot(tmp_path, [J("a", "revolute", -2.0, 2.0)]))
    path = hstraj.export_html(robot, result.trajectory, tmp_path / "a.html")
    page = path.read_text()
    assert f"{MAX_FRAMES} frames" in page  # the note in the page
    assert path.stat().st_size < 40_000_000


def test_too_many_samples_is_refused_before_planning(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    case = _case(tmp_path, acceleration=[1e-6, 1e-6], jerk=[1e-6, 1e-6])
    start = time.process_time()
    code, _, err = _run(["plan", str(case), "--out", str(tmp_path / "o"), "--rate", "1e5",
                         "--method", "nhs", "--max-evals", "20000", "--quiet"], capsys)
    line = _one_line(err)
    assert code == 2
    assert "--rate" in line and "samples" in line
    assert "rate_hz" not in line
    assert time.process_time() - start < 60  # no 20000-evaluation search ran first


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("spline", ["cubic", "quintic"])
def test_the_shortest_duration_is_a_lower_bound(seed: int, spline: str) -> None:
    from hstraj.planner import shortest_duration

    rng = np.random.default_rng(seed)
    n_via, n = int(rng.integers(2, 8)), int(rng.integers(1, 4))
    q = np.cumsum(rng.uniform(-1.0, 1.0, (n_via, n)), axis=0)
    limits = hstraj.Limits(rng.uniform(0.2, 3.0, n), rng.uniform(0.2, 3.0, n),
                           rng.uniform(0.2, 9.0, n))
    result = hstraj.plan_joints(q, limits, spline=spline, max_evals=400)
    assert result.feasible
    assert shortest_duration(q, limits) <= result.total_time * (1 + 1e-12)


# -- 8. names and numbers at the edges -----------------------------------------------------

EDGE_CLI = [
    # (label, extra argv ({tmp} filled in), exit status, words of the last stderr line)
    ("--out component of 300 bytes", ["--out", "{tmp}/" + "x" * 300], 2,
     ("too long for the file system",)),
    ("--out under a 300-byte folder", ["--out", "{tmp}/" + "y" * 300 + "/out"], 2,
     ("too long for the file system",)),
    ("--rate 1e308", ["--rate", "1e308"], 2, ("--rate", "at most")),
    ("--rate 1e-300", ["--rate", "1e-300"], 2, ("--rate",)),
    ("--out /proc", ["--out", "/proc"], 2, ("/proc", "does not accept")),
    ("--out /proc/self", ["--out", "/proc/self"], 2, ("does not accept",)),
    ("--stop-below 1e308", ["--stop-below", "1e308"], 0, ()),
    ("--max-evals 10**30", ["--max-evals", "1" + "0" * 30], 2, ("--max-evals", "at most")),
]


@pytest.mark.parametrize(("label", "argv", "code", "words"), EDGE_CLI,
                         ids=[r[0] for r in EDGE_CLI])
def test_edges_cli(
    label: str, argv: list[str], code: int, words: tuple[str, ...], tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    case = _case(tmp_path)
    args = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    if "--out" not in args:
        args += ["--out", str(tmp_path / "out")]
    got, _, err = _run(["plan", str(case), "--no-html", "--no-plots", *FAST, *args], capsys)
    assert got == code, err
    if words:
        line = _one_line(err)
        assert "internal error" not in line
        for w in words:
            assert w in line, line


def test_an_output_never_replaces_a_fifo_or_a_device(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    """The atomic rename would put a regular file where a FIFO or a /dev/null link was."""
    from hstraj.io.atomic import atomic_write_text

    traj = _long_result(2.0).trajectory
    fifo = _fifo(tmp_path, "t.csv")
    null = tmp_path / "null.json"
    null.symlink_to("/dev/null")
    for call in (lambda: traj.to_csv(fifo, 10.0), lambda: traj.to_json(null, 10.0),
                 lambda: atomic_write_text(fifo, "x")):
        with pytest.raises(hstraj.OutputError, match="atomic write would replace"):
            call()
    assert fifo.is_fifo() and null.is_symlink() and os.readlink(null) == "/dev/null"
    # The command line: a FIFO named like an output in --out is refused, left as it was
    out = tmp_path / "out"
    out.mkdir()
    os.mkfifo(out / "trajectory.csv")
    code, _, err = _run(["plan", str(_case(tmp_path)), "--out", str(out), "--no-html",
                         "--no-plots", *FAST], capsys)
    assert code == 2 and "FIFO" in _one_line(err)
    assert (out / "trajectory.csv").is_fifo() and _files(out) == ["trajectory.csv"]


def test_limits_near_the_largest_float_plan_without_warnings(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Position limits of +-1e308 (a URDF's "unlimited") overflowed a sum: two warnings."""
    import warnings

    big = 1e308
    limits = hstraj.Limits([1.0, 1.0], [2.0, 2.0], [5.0, 5.0], [-big, -big], [big, big])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for method in ("tsqp", "hs", "sqp"):
            result = hstraj.plan_joints(Q, limits, method=method, max_evals=60, seed=1)
            assert result.feasible, result.message
    urdf = write_robot(tmp_path, [J("a", "revolute", -big, big), J("b", "revolute", -big, big)])
    case = tmp_path / "case.toml"
    case.write_text(joint_case(urdf, Q), encoding="utf-8")
    code, _, err = _run(["plan", str(case), "--out", str(tmp_path / "out"), "--no-plots",
                         *FAST], capsys)
    assert code == 0 and err == "", err


def test_a_long_case_name_gets_a_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    case = _case(tmp_path, name="n" * 400)
    code, _, err = _run(["plan", str(case), "--no-html", "--no-plots", *FAST], capsys)
    assert code == 0, err
    (folder,) = (tmp_path / "hstraj-out").iterdir()
    assert len(folder.name.encode()) <= 255 and folder.name.startswith("nnnn")
    assert (folder / "result.json").exists()


def test_a_tiny_rate_samples_both_ends(tmp_path: Path) -> None:
    """Any rate: the grid starts at 0 and reaches T (the k / rate grid of issue 12)."""
    result = _long_result(3.0)
    total = result.total_time
    for rate in (1e-300, 1e-7, 1e-3, 0.2, 1.0 / total, 0.999 / total, 1.001 / total):
        samples = result.trajectory.sample(rate)
        assert samples.time[0] == 0.0 and samples.time[-1] >= total
        assert samples.n_samples >= 2 and np.all(np.diff(samples.time) > 0)
    for rate in (1e308, math.inf, 1e12):
        with pytest.raises(hstraj.errors.HstrajError):
            result.trajectory.sample(rate)


@pytest.mark.parametrize(
    ("factor", "words"),
    [(1.0000000001, "1 + 1e-10"), (1.5, "1.5 times"), (1.0000123, "1.0000123 times"),
     (1.000000123, "1 + 1.23e-07"), (1.00001, "1.00001 times"), (1.0 + 2**-52, "1 + 2.22e-16")],
)
def test_a_stretch_factor_is_never_shown_as_one(factor: float, words: str) -> None:
    from hstraj.methods import stretch_note

    note = stretch_note(factor)
    assert words in note, note
    assert " 1 times" not in note


# -- 9. interrupted runs -------------------------------------------------------------------


def test_a_stale_stage_folder_is_removed(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                         ) -> None:
    case, out = _case(tmp_path), tmp_path / "out"
    stale = out / ".hstraj-stage-k1ll3d"
    stale.mkdir(parents=True)
    (stale / ".trajectory.csv.0badc0de.tmp.csv").write_text("half")
    temp = out / ".comparison.png.deadbeef.tmp.png"  # an atomic write's temp, in the folder
    temp.write_text("half")
    young = out / ".comparison.png.0123abcd.tmp.png"  # perhaps a live demo's: kept
    young.write_text("busy")
    old = time.time() - 3600
    for path in (stale, temp):
        os.utime(path, (old, old))
    code, _, err = _run(["plan", str(case), "--out", str(out), "--no-html", "--no-plots",
                         *FAST], capsys)
    assert code == 0, err
    assert _files(out) == [young.name, "result.json", "trajectory.csv", "trajectory.json"]
    assert not stale.exists()


def test_a_live_stage_folder_is_left_alone(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                           ) -> None:
    from hstraj.io.outputs import stage_folder

    case, out = _case(tmp_path), tmp_path / "out"
    out.mkdir()
    with stage_folder(out) as live:  # another run, still writing
        (live / "x.tmp").write_text("busy")
        old = time.time() - 3600
        os.utime(live, (old, old))  # old, but locked: alive
        code, _, err = _run(["plan", str(case), "--out", str(out), "--no-html", "--no-plots",
                             *FAST], capsys)
        assert code == 0, err
        assert (live / "x.tmp").exists()


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_during_planning_is_one_line(sig: int, code: int, tmp_path: Path) -> None:
    case, out = _case(tmp_path), tmp_path / "out"
    proc = subprocess.Popen([*PY, "plan", str(case), "--out", str(out), "--method", "hs",
                             "--max-evals", "100000000", "--stop-below", "1e-9"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(4.0)  # well inside the search
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == code, err
    assert "interrupted" in _one_line(err) or "terminated" in _one_line(err)
    assert not out.exists() or _files(out) == []


SCRIPT = Path(sys.executable).with_name("hstraj")  # the console script pip installed


@pytest.mark.parametrize(
    ("command", "sig", "delay"),
    [("module", signal.SIGINT, d) for d in (0.0, 0.005, 0.01, 0.02, 0.03, 0.045, 0.06, 0.08,
                                             0.1, 0.15, 0.2)]
    + [("script", signal.SIGINT, d) for d in (0.0, 0.01, 0.03, 0.06, 0.1)]
    + [("module", signal.SIGTERM, d) for d in (0.0, 0.02, 0.05, 0.1)],
)
def test_a_signal_at_start_up_is_at_most_one_line(command: str, sig: signal.Signals, delay: float,
                                                  tmp_path: Path) -> None:
    if command == "script" and not SCRIPT.exists():
        pytest.skip(f"no console script at {SCRIPT} (hstraj not pip-installed here)")
    case = _case(tmp_path)
    argv = PY if command == "module" else [str(SCRIPT)]
    proc = subprocess.Popen([*argv, "plan", str(case), "--out", str(tmp_path / "out"), *FAST],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(delay)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    if "Traceback" in err and str(Path(hstraj.__file__).parent) not in err:
        # Python's own start-up (site, .pth files, runpy finding the package), before any
        # line of hstraj ran: its messages are not ours to shape. Python may even ignore the
        # interrupt there (raised inside importlib's module-lock callback: "Exception ignored
        # in", and the command runs on to status 0: a few of over a thousand runs under load); once
        # hstraj's import has begun, hstraj notes such an interrupt and the command stops
        # (test_an_interrupt_ignored_while_hstraj_loads_stops_the_command)
        assert proc.returncode != 0 or "Exception ignored in" in err, err
        return
    assert "Traceback" not in err, err
    assert len(err.strip().splitlines()) <= 1, err
    # SIGTERM before the handler is set ends the process silently (-15), which is clean too
    assert proc.returncode in (0, 130, 143, -signal.SIGINT, -signal.SIGTERM), err
    assert not (tmp_path / "out").exists() or proc.returncode == 0 or _files(tmp_path / "out") == []


@pytest.mark.parametrize(("sig", "code", "word"), [(signal.SIGINT, 130, "interrupted"),
                                                    (signal.SIGTERM, 143, "terminated")])
def test_an_interrupt_a_library_turns_into_its_own_error_is_still_an_interrupt(
    sig: int, code: int, word: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """numpy turns a KeyboardInterrupt inside its C extension's import into an ImportError
    ("Importing the numpy C-extensions failed", seen once in CI as exit 3, "internal
    error"); the command line knows a signal arrived and says so."""
    import hstraj.cli as cli

    def cmd_plan(args: object) -> int:
        try:
            os.kill(os.getpid(), sig)
            time.sleep(5.0)  # the handler raises here
        except KeyboardInterrupt as exc:
            raise ImportError("Importing the numpy C-extensions failed.") from exc
        return 0

    monkeypatch.setattr(cli, "_cmd_plan", cmd_plan)
    assert main(["plan", str(_case(tmp_path)), "--out", str(tmp_path / "out")]) == code
    err = capsys.readouterr().err
    assert _one_line(err) == f"hstraj: {word}; no partial file was left behind"
    # the handlers are restored: this process's SIGINT is Python's own again
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


@pytest.mark.parametrize(("sig", "code", "word"), [(signal.SIGINT, 130, "interrupted"),
                                                    (signal.SIGTERM, 143, "terminated")])
def test_an_interrupt_inside_a_callback_python_ignores_is_not_lost(
    sig: int, code: int, word: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """A signal handled inside a weakref callback (importlib's module lock, 20 ms after
    start, under load): Python printed "Exception ignored in ..." with a traceback and the
    command went on to status 0. Now: one line and the interrupt's status, and the
    unraisable hook is restored after."""
    import weakref

    import hstraj.cli as cli

    def cmd_plan(args: object) -> int:
        class Lock:
            pass

        lock = Lock()
        # The callback runs at `del`; the handler raises inside it, where Python ignores it.
        ref = weakref.ref(lock, lambda _: signal.raise_signal(sig))
        del lock
        assert ref() is None
        time.sleep(5.0)  # the signal delivered again raises here
        return 0

    before = sys.unraisablehook
    monkeypatch.setattr(cli, "_cmd_plan", cmd_plan)
    assert main(["plan", str(_case(tmp_path)), "--out", str(tmp_path / "out")]) == code
    err = capsys.readouterr().err
    assert _one_line(err) == f"hstraj: {word}; no partial file was left behind", err
    assert "Exception ignored" not in err
    assert sys.unraisablehook is before


def test_the_unraisable_hook_passes_on_what_is_not_an_interrupt() -> None:
    """Any other ignored exception (or an interrupt not of ours) goes to the hook replaced."""
    import hstraj.cli as cli

    seen: list[object] = []
    hook = cli._KeepInterrupts(seen.append)
    cli._RECEIVED.clear()

    class Args:
        exc_value: BaseException = ValueError("x")

    hook(Args())
    Args.exc_value = KeyboardInterrupt()
    hook(Args())  # nothing received: not ours
    assert len(seen) == 2


def test_an_interrupt_ignored_while_hstraj_loads_stops_the_command(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
) -> None:
    """Before the command line's handlers are set, Python's own SIGINT handler raised inside
    importlib's module-lock callback (seen under load: status 0, a traceback, the plan run
    in full). hstraj's import, as the command line, notes such an interrupt, and `main`
    stops at once: one line, status 130, nothing written."""
    import hstraj.cli as cli

    monkeypatch.setattr(sys, "unraisablehook", sys.unraisablehook)  # restored after
    monkeypatch.setattr(hstraj, "_INTERRUPTED_WHILE_LOADING", [])
    hstraj._note_ignored_interrupts()

    class Ignored:
        exc_value: BaseException = KeyboardInterrupt()

    sys.unraisablehook(Ignored())  # type: ignore[arg-type]  # what Python calls
    assert hstraj._INTERRUPTED_WHILE_LOADING == [True]
    monkeypatch.setattr(cli, "_cmd_plan", lambda args: pytest.fail("planned anyway"))
    out = tmp_path / "out"
    assert main(["plan", str(_case(tmp_path)), "--out", str(out)]) == 130
    err = capsys.readouterr().err
    assert _one_line(err) == "hstraj: interrupted; no partial file was left behind"
    assert not out.exists()


def test_the_handler_does_not_raise_inside_the_hook_but_sends_again(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A signal handled while the unraisable hook runs (or what it calls) would raise inside
    it, where Python ignores that too: the handler notes it and has it sent again instead;
    anywhere else it raises."""
    import hstraj.cli as cli

    sent: list[int] = []
    monkeypatch.setattr(cli, "_send_again", sent.append)
    inner: list[object] = []

    def fallback(unraisable: object) -> None:  # called by the hook: a frame inside it
        inner.append(sys._getframe())

    hook = cli._KeepInterrupts(fallback)

    class Other:
        exc_value: BaseException = ValueError("x")

    hook(Other())
    previous = cli._on_signals()
    try:
        handler = signal.getsignal(signal.SIGINT)
        assert callable(handler)
        cli._RECEIVED.clear()
        assert cli._inside_hook(inner[0]) and not cli._inside_hook(sys._getframe())
        handler(signal.SIGINT, inner[0])  # inside the hook: no raise, sent again
        assert sent == [signal.SIGINT] and cli._RECEIVED == [signal.SIGINT]
        with pytest.raises(KeyboardInterrupt):
            handler(signal.SIGINT, sys._getframe())
    finally:
        cli._restore_signals(previous)
        cli._RECEIVED.clear()


@pytest.mark.parametrize(("argv", "orig", "expected"), [
    (["-m", "plan"], ["python", "-m", "hstraj", "plan"], True),
    (["-m"], ["python", "-X", "dev", "-mhstraj"], True),
    (["/usr/bin/hstraj", "plan"], ["python", "/usr/bin/hstraj", "plan"], True),
    (["-m", "x"], ["python", "-m", "mytool", "x"], False),  # a tool importing hstraj
    (["script.py"], ["python", "script.py"], False),
    ([], [], False),  # embedded Python
])
def test_the_command_line_is_told_from_a_library_import(
    argv: list[str], orig: list[str], expected: bool,
) -> None:
    assert hstraj._command_line(argv, orig) is expected
