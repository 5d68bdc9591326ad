"""Bad input gets a clear error and leaves nothing behind (issue 7).

One table of bad inputs, each with the error class and words its message must hold:

- ``CASES``: bad case files (and the URDFs they name). Each is planned through the Python
  API (``hstraj.plan``: the error class and message) and through the CLI
  (``hstraj.cli.main``: exit status 2, exactly one line on stderr naming the problem, and
  an output folder without a single file).
- ``CLI_ONLY``: bad command lines and output folders.
- ``API_ONLY``: bad arguments to the library functions.

A few rows also run through a real subprocess (``.venv/bin/hstraj``, ``python -m hstraj``)
to show one line, no traceback, a non-zero exit. ``tests/test_case.py`` already checks
the parser's key-by-key messages; this table is about the whole path from file to outputs.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

import hstraj
from hstraj.cli import main
from hstraj.errors import (
    CaseError,
    FrameNotFound,
    HstrajError,
    IKError,
    JointNotFound,
    LimitError,
    OutputError,
    PlanningError,
    RobotError,
    SplineError,
    TrajectoryError,
)
from hstraj.io.outputs import write_outputs
from hstraj.planner import plan_joints
from hstraj.timing.limits import Limits

from .conftest import BUNDLED_CASE, ROOT

URDF = ROOT / "robots" / "qh165.urdf"
FAST = ["--max-evals", "40", "--no-html", "--no-plots", "--quiet"]

# A valid joint-space case: every bad case below is this one (or the bundled Cartesian
# case) with one thing broken, so that each row fails for its own reason only.
GOOD = f"""\
name = "bad-input"
angle_unit = "deg"

[robot]
urdf = "{URDF}"
base_frame = "base_link"
tip_frame = "tool0"
joint_names = ["joint_1", "joint_2", "joint_3", "joint_4", "joint_5", "joint_6"]

[limits]
velocity = [100.0, 95.0, 100.0, 150.0, 130.0, 110.0]
acceleration = [60.0, 60.0, 75.0, 70.0, 90.0, 80.0]
jerk = [60.0, 66.0, 85.0, 70.0, 75.0, 70.0]

[[via_points]]
q = [0.0, 0.0, 0.0, 0.0, -90.0, 0.0]

[[via_points]]
q = [20.0, 10.0, 15.0, 5.0, -60.0, 10.0]

[[via_points]]
q = [40.0, -10.0, 30.0, 0.0, -45.0, 20.0]
"""

VELOCITY = "velocity = [100.0, 95.0, 100.0, 150.0, 130.0, 110.0]"
JERK = "jerk = [60.0, 66.0, 85.0, 70.0, 75.0, 70.0]"
VIA_1 = "q = [20.0, 10.0, 15.0, 5.0, -60.0, 10.0]"


def good(*replace: tuple[str, str]) -> Callable[[Path], str]:
    """The GOOD case with text replacements (each must apply exactly once)."""

    def make(tmp: Path) -> str:
        text = GOOD
        for old, new in replace:
            assert text.count(old) == 1, old
            text = text.replace(old, new)
        return text.replace("{tmp}", str(tmp))

    return make


def cartesian(*replace: tuple[str, str]) -> Callable[[Path], str]:
    """The bundled Cartesian (IK) case with text replacements."""

    def make(tmp: Path) -> str:
        text = BUNDLED_CASE.read_text(encoding="utf-8")
        text = text.replace('urdf = "robots/qh165.urdf"', f'urdf = "{URDF}"')
        for old, new in replace:
            assert text.count(old) == 1, old
            text = text.replace(old, new)
        return text

    return make


def raw(text: str | bytes) -> Callable[[Path], str | bytes]:
    return lambda tmp: text


@dataclass(frozen=True)
class Row:
    """One bad input: how to make it, the error class, words the message must hold."""

    id: str
    make: Callable[[Path], str | bytes]
    error: type[HstrajError]
    words: tuple[str, ...]
    files: tuple[tuple[str, str], ...] = ()  # extra files (name, text) beside the case


BROKEN_URDF = "<robot name='x'><link name='a'></robot"
NOT_A_ROBOT = "<?xml version='1.0'?><model name='x'><link name='a'/></model>"

CASES = [
    Row("malformed TOML", raw('name = "x"\n[limits\nvelocity = 1'), CaseError,
        ("malformed TOML",)),
    Row("not UTF-8", raw(b"name = \"\xff\xfe\"\n"), CaseError, ("not UTF-8",)),
    Row("missing [limits]",
        good(("[limits]\n", ""), (VELOCITY + "\n", ""), ("acceleration = [60.0, 60.0, 75.0, "
             "70.0, 90.0, 80.0]\n", ""), (JERK + "\n", "")),
        CaseError, ("missing table [limits]",)),
    Row("limit zero", good((VELOCITY, "velocity = [100.0, 0.0, 100.0, 150.0, 130.0, 110.0]")),
        CaseError, ("limits.velocity", "> 0", "[1]")),
    Row("limit negative",
        good((JERK, "jerk = [60.0, 66.0, 85.0, 70.0, -75.0, 70.0]")),
        CaseError, ("limits.jerk", "> 0", "[4]")),
    Row("limit NaN", good((JERK, "jerk = [60.0, 66.0, nan, 70.0, 75.0, 70.0]")),
        CaseError, ("limits.jerk", "entry 2", "finite")),
    Row("limit inf", good((VELOCITY, "velocity = [inf, 95.0, 100.0, 150.0, 130.0, 110.0]")),
        CaseError, ("limits.velocity", "entry 0", "finite")),
    Row("limit list too short", good((JERK, "jerk = [60.0, 66.0, 85.0, 70.0, 75.0]")),
        CaseError, ("limits.jerk", "5 entries", "6 joints")),
    Row("limit not a list", good((JERK, "jerk = 60.0")), CaseError,
        ("limits.jerk", "list of numbers")),
    Row("limit not numeric",
        good((VELOCITY, 'velocity = [100.0, "fast", 100.0, 150.0, 130.0, 110.0]')),
        CaseError, ("limits.velocity", "entry 1", "not a number", "fast")),
    Row("unknown limit key", good((JERK, JERK + "\nsnap = [1.0]")), CaseError,
        ("unknown key", "limits.snap")),
    Row("angle_unit grad", good(('angle_unit = "deg"', 'angle_unit = "grad"')), CaseError,
        ("angle_unit", '"deg" or "rad"', "grad")),
    Row("single via point",
        raw(GOOD.split("[[via_points]]")[0] + "[[via_points]]\nq = [0.0, 0, 0, 0, -90, 0]\n"),
        CaseError, ("via_points", "at least two", "got 1")),
    Row("NaN in a via point", good((VIA_1, "q = [20.0, nan, 15.0, 5.0, -60.0, 10.0]")),
        CaseError, ("via_points[1].q", "entry 1", "finite")),
    Row("via point of the wrong length", good((VIA_1, "q = [20.0, 10.0, 15.0, 5.0, -60.0]")),
        CaseError, ("via_points[1].q", "5 entries", "6 joints")),
    Row("via point outside the joint range",
        good((VIA_1, "q = [20.0, 100.0, 15.0, 5.0, -60.0, 10.0]")),
        CaseError, ("via point 1", "joint_2", "100.0000 deg", "outside its range")),
    Row("via points of two kinds",
        good((VIA_1, "xyz = [1.0, 0.0, 1.0]\nrpy = [0.0, 0.0, 0.0]")),
        CaseError, ("mixes joint (q) and Cartesian",)),
    Row("unknown joint", good(('"joint_6"]', '"joint_9"]')), JointNotFound,
        ("joint 'joint_9' is not in the robot", "joint_1, joint_2")),
    Row("unknown tip frame", good(('tip_frame = "tool0"', 'tip_frame = "tool9"')),
        FrameNotFound, ("frame 'tool9' is not in the robot", "tool0")),
    Row("unknown base frame", good(('base_frame = "base_link"', 'base_frame = "floor"')),
        FrameNotFound, ("frame 'floor' is not in the robot", "base_link")),
    Row("unknown example-robot-data robot",
        good((f'urdf = "{URDF}"', 'urdf = "example-robot-data:no_such_arm"')),
        RobotError, ("example-robot-data has no robot 'no_such_arm'", "ur5")),
    Row("empty example-robot-data name",
        good((f'urdf = "{URDF}"', 'urdf = "example-robot-data:"')),
        CaseError, ("robot.urdf", "names no robot")),
    Row("missing URDF", good((f'urdf = "{URDF}"', 'urdf = "nowhere/robot.urdf"')), CaseError,
        ("robot.urdf", "URDF file not found", "nowhere/robot.urdf")),
    Row("malformed URDF", good((f'urdf = "{URDF}"', 'urdf = "broken.urdf"')), RobotError,
        ("broken.urdf", "malformed XML"), files=(("broken.urdf", BROKEN_URDF),)),
    Row("URDF without <robot>", good((f'urdf = "{URDF}"', 'urdf = "model.urdf"')),
        RobotError, ("model.urdf", "root element is <model>"),
        files=(("model.urdf", NOT_A_ROBOT),)),
    Row("URDF is a folder", good((f'urdf = "{URDF}"', 'urdf = "{tmp}"')), CaseError,
        ("robot.urdf", "URDF file not found")),
    Row("unreachable pose", cartesian(("xyz = [2.00, 0.00, 0.55]", "xyz = [9.00, 0.00, 0.55]")),
        IKError, ("IK failed at via point 2", "within reach")),
    Row("IK seed of the wrong length",
        cartesian(("seed = [0.0, 0.0, 0.0, 0.0, -90.0, 0.0]", "seed = [0.0, 0.0]")),
        CaseError, ("ik.seed", "2 entries")),
]


def _write_case(tmp: Path, row: Row) -> Path:
    for name, text in row.files:
        (tmp / name).write_text(text, encoding="utf-8")
    content = row.make(tmp)
    path = tmp / "case.toml"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding="utf-8")
    return path


def files_under(folder: Path) -> list[Path]:
    """Every file (temporary ones included) below ``folder``."""
    if not folder.exists():
        return []
    return sorted(p for p in folder.rglob("*") if not p.is_dir())


def run_cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse errors
        code = exc.code if isinstance(exc.code, int) else 1
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("hstraj: error: "), err
    assert "Traceback" not in err
    return lines[0]


def test_the_good_case_plans(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The control: unbroken, the template plans and writes every output."""
    case = tmp_path / "case.toml"
    case.write_text(GOOD, encoding="utf-8")
    out = tmp_path / "out"
    code, _, err = run_cli(["plan", str(case), "--out", str(out), *FAST], capsys)
    assert code == 0, err
    assert [p.name for p in files_under(out)] == [
        "result.json", "trajectory.csv", "trajectory.json"
    ]


def test_the_table_is_big_enough() -> None:
    assert len(CASES) + len(CLI_ONLY) + len(API_ONLY) >= 25
    assert len({r.id for r in CASES}) == len(CASES)


@pytest.mark.parametrize("row", CASES, ids=[r.id for r in CASES])
def test_bad_case_through_the_api(row: Row, tmp_path: Path) -> None:
    path = _write_case(tmp_path, row)
    with pytest.raises(row.error) as info:
        hstraj.plan(path, max_evals=40)
    message = str(info.value)
    for words in row.words:
        assert words in message, message
    assert type(info.value) is row.error or row.error is HstrajError


@pytest.mark.parametrize("row", CASES, ids=[r.id for r in CASES])
def test_bad_case_through_the_cli(
    row: Row, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _write_case(tmp_path, row)
    out = tmp_path / "out"
    code, stdout, err = run_cli(["plan", str(path), "--out", str(out), *FAST[:2]], capsys)
    assert code == 2
    line = one_line(err)
    for words in row.words:
        assert " ".join(words.split()) in line, line
    assert stdout == ""
    assert files_under(out) == []


# --------------------------------------------------------------------------------------------
# Command line and output folder
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CliRow:
    """A bad command line: argv (``{case}``, ``{out}``, ``{tmp}`` filled in), message words."""

    id: str
    argv: tuple[str, ...]
    words: tuple[str, ...]
    prepare: Callable[[Path], None] | None = None
    code: int = 2


def _file(path: str) -> Callable[[Path], None]:
    def prepare(tmp: Path) -> None:
        (tmp / path).parent.mkdir(parents=True, exist_ok=True)
        (tmp / path).write_text("not a folder\n")

    return prepare


def _folder(path: str) -> Callable[[Path], None]:
    return lambda tmp: (tmp / path).mkdir(parents=True)


CLI_ONLY = [
    CliRow("--rate 0", ("plan", "{case}", "--out", "{out}", "--rate", "0"),
           ("--rate", "must be a finite number > 0, got 0")),
    CliRow("--rate nan", ("plan", "{case}", "--out", "{out}", "--rate", "nan"),
           ("--rate", "got nan")),
    CliRow("--rate not a number", ("plan", "{case}", "--out", "{out}", "--rate", "fast"),
           ("--rate", "'fast' is not a number")),
    CliRow("--max-evals 0", ("plan", "{case}", "--out", "{out}", "--max-evals", "0"),
           ("--max-evals", "must be >= 1")),
    CliRow("--seed -1", ("plan", "{case}", "--out", "{out}", "--seed", "-1"),
           ("--seed", "must be >= 0")),
    CliRow("unknown method", ("plan", "{case}", "--out", "{out}", "--method", "ga"),
           ("--method", "invalid choice", "ga")),
    CliRow("unknown spline", ("plan", "{case}", "--out", "{out}", "--spline", "septic"),
           ("--spline", "invalid choice")),
    CliRow("missing case file", ("plan", "{tmp}/none.toml", "--out", "{out}"),
           ("none.toml", "file not found")),
    CliRow("case file is a folder", ("plan", "{tmp}", "--out", "{out}"),
           ("cannot read the file",)),
    CliRow("output folder is a file", ("plan", "{case}", "--out", "{tmp}/taken"),
           ("taken", "not a folder"), prepare=_file("taken")),
    CliRow("output folder under a file", ("plan", "{case}", "--out", "{tmp}/taken/out"),
           ("cannot create output folder", "taken/out"), prepare=_file("taken")),
    CliRow("an output is a folder", ("plan", "{case}", "--out", "{out}"),
           ("trajectory.json", "existing folder"), prepare=_folder("out/trajectory.json")),
    CliRow("no subcommand", (), ("required",)),
]


@pytest.mark.parametrize("row", CLI_ONLY, ids=[r.id for r in CLI_ONLY])
def test_bad_command_line(row: CliRow, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    case = tmp_path / "case.toml"
    case.write_text(GOOD, encoding="utf-8")
    out = tmp_path / "out"
    if row.prepare is not None:
        row.prepare(tmp_path)
    before = files_under(tmp_path)
    argv = [
        a.replace("{case}", str(case)).replace("{out}", str(out)).replace("{tmp}", str(tmp_path))
        for a in row.argv
    ]
    code, stdout, err = run_cli([*argv, *FAST[:2]] if argv else argv, capsys)
    assert code == row.code
    line = one_line(err)
    for words in row.words:
        assert words in line, line
    assert stdout == ""
    assert files_under(tmp_path) == before  # nothing new anywhere, no temporary file either


@pytest.mark.skipif(
    not hasattr(os, "geteuid") or os.geteuid() == 0, reason="root can write any folder"
)
def test_output_folder_not_writable(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    case = tmp_path / "case.toml"
    case.write_text(GOOD, encoding="utf-8")
    out = tmp_path / "locked"
    out.mkdir()
    out.chmod(0o500)
    try:
        code, _, err = run_cli(["plan", str(case), "--out", str(out), *FAST], capsys)
    finally:
        out.chmod(0o700)
    assert code == 2
    assert "not writable" in one_line(err)
    assert files_under(out) == []


def test_output_folder_refusing_writes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The same as above for any user: the OS refuses every new file in the folder (EACCES)."""
    import errno

    import hstraj.io.atomic

    out = tmp_path / "locked"
    real_open = os.open

    def refusing_open(path: object, flags: int, *args: object, **kwargs: object) -> int:
        if Path(os.fsdecode(path)).parent == out and flags & os.O_CREAT:  # type: ignore[arg-type]
            raise PermissionError(errno.EACCES, "Permission denied", str(path))
        return real_open(path, flags, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(hstraj.io.atomic.os, "open", refusing_open)
    case = tmp_path / "case.toml"
    case.write_text(GOOD, encoding="utf-8")
    code, _, err = run_cli(["plan", str(case), "--out", str(out), *FAST], capsys)
    assert code == 2
    line = one_line(err)
    assert "locked" in line and "not writable" in line
    assert files_under(out) == []


def _planned(tmp_path: Path) -> hstraj.PlanResult:
    case = tmp_path / "case.toml"
    case.write_text(GOOD, encoding="utf-8")
    return hstraj.plan(case, max_evals=40)


def test_failure_while_writing_leaves_no_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A writer failing after result.json and the samples are done: none of them stays."""
    import hstraj.viz.plotting

    def broken(*args: object, **kwargs: object) -> None:
        raise OutputError("cannot write 'profiles.png': no space left on the device")

    monkeypatch.setattr(hstraj.viz.plotting, "plot_profiles", broken)
    case = tmp_path / "case.toml"
    case.write_text(GOOD, encoding="utf-8")
    out = tmp_path / "out"
    code, _, err = run_cli(
        ["plan", str(case), "--out", str(out), "--max-evals", "40", "--no-html", "--quiet"],
        capsys,
    )
    assert code == 2
    assert "no space left" in one_line(err)
    assert files_under(out) == []


def test_interrupt_while_writing_leaves_no_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import hstraj.trajectory

    def interrupted(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(hstraj.trajectory.Trajectory, "to_json", interrupted)
    case = tmp_path / "case.toml"
    case.write_text(GOOD, encoding="utf-8")
    out = tmp_path / "out"
    code, _, err = run_cli(["plan", str(case), "--out", str(out), *FAST], capsys)
    assert code == 130
    assert len(err.strip().splitlines()) == 1 and "interrupted" in err
    assert files_under(out) == []


def test_write_outputs_rate_zero_leaves_no_file(tmp_path: Path) -> None:
    result = _planned(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    with pytest.raises(TrajectoryError, match="rate_hz must be finite and > 0"):
        write_outputs(result, out, rate=0.0, html=False, plots=False)
    assert files_under(out) == []


# --------------------------------------------------------------------------------------------
# Python API
# --------------------------------------------------------------------------------------------

Q = np.array([[0.0, 0.0], [1.0, 0.5], [0.0, 1.0]])
LIM = Limits(np.ones(2), np.ones(2), np.ones(2))


def _to_csv_rate_zero(tmp: Path) -> object:
    result = plan_joints(Q, LIM, max_evals=40, seed=1)
    return result.trajectory.to_csv(tmp / "t.csv", rate_hz=0.0)


API_ONLY: list[tuple[str, Callable[[Path], object], type[HstrajError], tuple[str, ...]]] = [
    ("plan_joints NaN via point", lambda tmp: plan_joints(np.array([[0.0], [math.nan]]), Limits(
        [1.0], [1.0], [1.0])), PlanningError, ("NaN",)),
    ("plan_joints one via point", lambda tmp: plan_joints(Q[:1], LIM), PlanningError,
     ("n_via >= 2",)),
    ("plan_joints limits for other joints", lambda tmp: plan_joints(Q, Limits(
        np.ones(3), np.ones(3), np.ones(3))), PlanningError, ("2 joints", "3")),
    ("plan_joints unknown method", lambda tmp: plan_joints(Q, LIM, method="pso"),
     PlanningError, ("method", "pso")),
    ("plan_joints unknown spline", lambda tmp: plan_joints(Q, LIM, spline="linear"),
     PlanningError, ("spline", "linear")),
    ("plan_joints max_evals 0", lambda tmp: plan_joints(Q, LIM, max_evals=0), PlanningError,
     ("max_evals", "positive")),
    ("plan_joints stop_below NaN", lambda tmp: plan_joints(Q, LIM, stop_below=math.nan),
     PlanningError, ("stop_below",)),
    ("Limits velocity zero", lambda tmp: Limits([1.0, 0.0], [1.0, 1.0], [1.0, 1.0]), LimitError,
     ("velocity", "> 0", "[1]")),
    ("Limits jerk NaN", lambda tmp: Limits([1.0], [1.0], [math.nan]), LimitError,
     ("jerk", "finite")),
    ("Limits of different lengths", lambda tmp: Limits([1.0, 1.0], [1.0], [1.0, 1.0]),
     LimitError, ("acceleration", "(2,)")),
    ("to_csv rate 0", _to_csv_rate_zero, TrajectoryError, ("rate_hz", "> 0")),
    ("load_robot missing URDF", lambda tmp: hstraj.load_robot(tmp / "none.urdf"), RobotError,
     ("none.urdf", "not found")),
    ("load_robot unknown example-robot-data",
     lambda tmp: hstraj.load_robot("example-robot-data:nope"), RobotError, ("no robot 'nope'",)),
    ("load_robot unknown joint", lambda tmp: hstraj.load_robot(URDF, joint_names=["elbow"]),
     JointNotFound, ("joint 'elbow'", "joint_1")),
    ("interpolate zero interval",
     lambda tmp: hstraj.interpolate(Q, np.array([1.0, 0.0]), 5), SplineError, ("dt", "> 0")),
    ("interpolate degree 4", lambda tmp: hstraj.interpolate(Q, np.ones(2), 4), SplineError,
     ("degree must be 3 (cubic) or 5 (quintic)",)),
    ("case_from_dict not a table", lambda tmp: hstraj.io.case.case_from_dict([1, 2]), CaseError,
     ("table",)),
]


@pytest.mark.parametrize(("make", "error", "words"), [r[1:] for r in API_ONLY],
                         ids=[r[0] for r in API_ONLY])
def test_bad_api_input(
    make: Callable[[Path], object], error: type[HstrajError], words: tuple[str, ...],
    tmp_path: Path,
) -> None:
    with pytest.raises(error) as info:
        make(tmp_path)
    for w in words:
        assert w in str(info.value), str(info.value)
    assert files_under(tmp_path) == []


# --------------------------------------------------------------------------------------------
# Real processes: one line, no traceback, non-zero exit
# --------------------------------------------------------------------------------------------

HSTRAJ_SCRIPT = Path(sys.executable).with_name("hstraj")


@pytest.mark.parametrize(
    ("command", "row_id"),
    [
        ("script", "malformed TOML"),
        ("module", "unknown joint"),
        ("module", "--rate 0"),
        ("script", "an output is a folder"),
    ],
)
def test_real_process(command: str, row_id: str, tmp_path: Path) -> None:
    if command == "script" and not HSTRAJ_SCRIPT.exists():
        pytest.skip(f"no console script at {HSTRAJ_SCRIPT} (package not installed)")
    base = [str(HSTRAJ_SCRIPT)] if command == "script" else [sys.executable, "-m", "hstraj"]
    out = tmp_path / "out"
    case = tmp_path / "case.toml"
    rows = {r.id: r for r in CASES}
    if row_id in rows:
        case = _write_case(tmp_path, rows[row_id])
        argv, words = ["plan", str(case), "--out", str(out)], rows[row_id].words
    else:
        cli = {r.id: r for r in CLI_ONLY}[row_id]
        case.write_text(GOOD, encoding="utf-8")
        if cli.prepare is not None:
            cli.prepare(tmp_path)
        argv = [a.replace("{case}", str(case)).replace("{out}", str(out)) for a in cli.argv]
        words = cli.words
    before = files_under(tmp_path)
    proc = subprocess.run(
        [*base, *argv, "--max-evals", "40", "--no-html", "--no-plots"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    assert proc.returncode == 2, proc.stderr
    line = one_line(proc.stderr)
    for w in words:
        assert w in line
    assert proc.stdout == ""
    assert files_under(tmp_path) == before
