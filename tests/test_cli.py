"""Tests of the command line (hstraj.cli): every file it writes is read back and checked."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hstraj.cli import main
from hstraj.io.case import bundled_case_path
from hstraj.io.export import read_csv, read_json


@pytest.fixture(scope="module")
def planned(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("plan")
    code = main(["plan", str(bundled_case_path()), "--max-evals", "1500", "--seed", "4",
                 "--out", str(out), "--quiet", "--rate", "200",
                 "--bag", str(out.parent / f"{out.name}-bag")])
    assert code == 0
    return out, json.loads((out / "result.json").read_text())


def test_plan_writes_every_file(planned: tuple[Path, dict]) -> None:
    out, _ = planned
    names = sorted(p.name for p in out.iterdir())
    assert names == ["animation.html", "profiles.png", "result.json", "trajectory.csv",
                     "trajectory.json"]


def test_result_json_is_consistent(planned: tuple[Path, dict]) -> None:
    _, res = planned
    assert res["feasible"] is True
    assert res["case"] == "qh165-spot-weld" and res["spline"] == "quintic"
    assert res["method"] == "tsqp" and res["seed"] == 4
    assert abs(sum(res["intervals"]) - res["total_time"]) < 1e-12
    np.testing.assert_allclose(np.diff(res["via_times"]), res["intervals"], rtol=1e-12)
    assert len(res["joint_names"]) == 6 and len(res["joint_via_points"]) == 6
    for key in ("velocity", "acceleration", "jerk"):
        assert max(res["peak_ratio"][key]) <= 1 + 1e-9
    assert res["evaluations"] <= 1500 + 64 and res["optimizer_wall_time"] > 0


def test_csv_samples_reproduce_the_peaks(planned: tuple[Path, dict]) -> None:
    out, res = planned
    with (out / "trajectory.csv").open() as f:
        header = next(csv.reader(f))
    assert header[0] == "time" and header[1:5] == ["joint_1_pos", "joint_1_vel", "joint_1_acc",
                                                   "joint_1_jerk"]
    data = read_csv(out / "trajectory.csv").samples
    t = data.time
    np.testing.assert_array_equal(t, np.arange(t.size) / 200.0)  # every row on the 200 Hz grid
    assert t[-1] >= res["total_time"] > t[-2]  # the last: the first grid time >= T
    lim = res["limits"]
    for arr, key in ((data.velocity, "velocity"), (data.acceleration, "acceleration"),
                     (data.jerk, "jerk")):
        sampled = np.abs(arr).max(axis=0) / np.array(lim[key])
        exact = np.array(res["peak_ratio"][key])
        # Samples never exceed the exact peak and come within the sampling error of it.
        assert np.all(sampled <= exact + 1e-12)
        assert np.all(exact - sampled <= 0.02 * exact.max() + 1e-12)
    # The velocity column is the derivative of the position column.
    fd = np.gradient(data.position, t, axis=0)
    np.testing.assert_allclose(fd[1:-2], data.velocity[1:-2], atol=2e-3)


def test_json_matches_csv(planned: tuple[Path, dict]) -> None:
    out, res = planned
    j = read_json(out / "trajectory.json").samples
    c = read_csv(out / "trajectory.csv").samples
    np.testing.assert_allclose(j.time, c.time, rtol=0, atol=0.5e-9)  # stamps: nanoseconds
    np.testing.assert_array_equal(j.position, c.position)
    raw = json.loads((out / "trajectory.json").read_text())
    assert raw["joint_names"] == res["joint_names"]
    p = raw["points"][-1]
    assert set(p) >= {"positions", "velocities", "accelerations", "time_from_start"}
    tfs = p["time_from_start"]
    assert tfs["sec"] * 10**9 + tfs["nanosec"] == round(c.time[-1] * 1e9)
    assert 0 <= c.time[-1] - res["total_time"] < 1 / 200


def test_demo_writes_both_degrees_and_comparison(tmp_path: Path) -> None:
    code = main(["demo", "--out", str(tmp_path), "--max-evals", "600", "--quiet", "--no-html"])
    assert code == 0
    assert (tmp_path / "comparison.png").stat().st_size > 10_000
    # issue 12 item 6: PNG only by default (SVG on request, below)
    assert not list(tmp_path.rglob("*.svg"))
    for spline in ("quintic", "cubic"):
        res = json.loads((tmp_path / spline / "result.json").read_text())
        assert res["spline"] == spline and res["feasible"]


def test_ik_command_prints_the_via_points(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["ik", str(bundled_case_path())]) == 0
    out = capsys.readouterr().out
    assert "-20.556045" in out and "79.732623" in out


def test_errors_are_one_line_without_traceback(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("name = 'x'\n")
    proc = subprocess.run(
        [sys.executable, "-m", "hstraj.cli", "plan", str(bad), "--out", str(tmp_path / "o")],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hstraj: error:")
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


def test_summary_is_printed(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["plan", str(bundled_case_path()), "--max-evals", "300", "--out", str(tmp_path),
                 "--no-html", "--no-plots", "--method", "sqp"])
    assert code == 0
    out = capsys.readouterr().out
    assert "T = " in out and "intervals" in out and str(tmp_path) in out


def test_cli_method_list_matches_the_planner() -> None:
    import hstraj.cli as cli
    import hstraj.planner as planner

    assert cli.METHODS == planner.METHODS
    assert cli.DEFAULT_METHOD == planner.DEFAULT_METHOD
    assert set(cli.SPLINES) == set(planner.SPLINES)


def test_result_json_rebuilds_the_trajectory_with_scipy_alone(planned: tuple[Path, dict]) -> None:
    """result.json's B-spline (degree, knots, control points) gives trajectory.csv back."""
    from scipy.interpolate import BSpline

    out, res = planned
    b = res["trajectory"]["bspline"]
    spline = BSpline(np.array(b["knots"]), np.array(b["control_points"]), b["degree"])
    assert b["degree"] == 5 and spline.t[-1] == res["total_time"]
    data = read_csv(out / "trajectory.csv").samples
    inside = data.time <= res["total_time"]
    for order, arr in enumerate((data.position, data.velocity, data.acceleration, data.jerk)):
        np.testing.assert_allclose(spline(data.time[inside], nu=order), arr[inside], rtol=0,
                                   atol=1e-10 * max(1.0, np.abs(arr).max()))
    samples = res["trajectory"]["samples"]
    assert samples["rate_hz"] == 200.0 and samples["count"] == data.n_samples
    assert samples["last_time"] == data.time[-1]


def test_trajectory_json_is_only_the_ros_message(planned: tuple[Path, dict]) -> None:
    out, _ = planned
    raw = json.loads((out / "trajectory.json").read_text())
    assert set(raw) == {"header", "joint_names", "points"}


def test_plan_writes_a_ros2_bag_on_request(planned: tuple[Path, dict]) -> None:
    rosbag2 = pytest.importorskip("rosbags.rosbag2")
    from rosbags.typesys import Stores, get_typestore

    out, _ = planned
    store = get_typestore(Stores.ROS2_HUMBLE)
    msgtype = "trajectory_msgs/msg/JointTrajectory"
    with rosbag2.Reader(out.parent / f"{out.name}-bag") as reader:
        (conn,) = reader.connections
        assert conn.msgtype == msgtype and conn.topic == "/joint_trajectory"
        (msg,) = [store.deserialize_cdr(raw, msgtype) for _, _, raw in reader.messages()]
    raw = json.loads((out / "trajectory.json").read_text())
    assert list(msg.joint_names) == raw["joint_names"]
    assert len(msg.points) == len(raw["points"])
    for key in ("positions", "velocities", "accelerations"):
        np.testing.assert_array_equal([getattr(p, key) for p in msg.points],
                                      [p[key] for p in raw["points"]])
    last = msg.points[-1].time_from_start
    assert (last.sec, last.nanosec) == (raw["points"][-1]["time_from_start"]["sec"],
                                        raw["points"][-1]["time_from_start"]["nanosec"])


def test_plan_refuses_an_existing_bag_folder_before_planning(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "bag").mkdir()
    code = main(["plan", str(bundled_case_path()), "--out", str(tmp_path / "out"), "--quiet",
                 "--bag", str(tmp_path / "bag")])
    err = capsys.readouterr().err
    assert code == 2 and "bag folder" in err and "exists" in err and err.count("\n") == 1
    assert not (tmp_path / "out" / "result.json").exists()


def test_unicode_case_name_plans_without_glyph_warnings(tmp_path: Path) -> None:
    # issue 12 item 8: a CJK/emoji name the plot font lacks; --quiet prints nothing at all.
    from hstraj.io.case import bundled_robot_path

    text = bundled_case_path().read_text().replace('name = "qh165-spot-weld"', 'name = "焊接-ラ😀"')
    text = text.replace('urdf = "robots/qh165.urdf"', f'urdf = "{bundled_robot_path()}"')
    case = tmp_path / "c.toml"
    case.write_text(text, encoding="utf-8")
    proc = subprocess.run(
        [sys.executable, "-m", "hstraj.cli", "plan", str(case), "--out", str(tmp_path / "o"),
         "--max-evals", "200", "--no-html", "--quiet"],
        capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == "" and proc.stderr == ""
    assert (tmp_path / "o" / "profiles.png").is_file()


def test_output_goes_through_the_hstraj_logger(tmp_path: Path, caplog) -> None:
    # issue 12 item 8: what is printed is logged to "hstraj"; --verbose adds DEBUG records.
    import logging

    args = ["plan", str(bundled_case_path()), "--max-evals", "200", "--out", str(tmp_path),
            "--no-html", "--no-plots"]
    with caplog.at_level(logging.DEBUG, logger="hstraj"):
        logging.getLogger("hstraj").propagate = True  # let caplog see the records
        try:
            assert main([*args, "--verbose"]) == 0
        finally:
            logging.getLogger("hstraj").propagate = False
    infos = [r for r in caplog.records if r.levelno == logging.INFO]
    debugs = [r for r in caplog.records if r.levelno == logging.DEBUG]
    assert any("T = " in r.getMessage() for r in infos)
    assert any(r.name == "hstraj.planner" and "via points" in r.getMessage() for r in debugs)


def test_verbose_prints_more_and_quiet_nothing(tmp_path: Path, capsys) -> None:
    args = ["plan", str(bundled_case_path()), "--max-evals", "200", "--out", str(tmp_path),
            "--no-html", "--no-plots"]
    assert main([*args, "--quiet"]) == 0
    quiet = capsys.readouterr()
    assert quiet.out == "" and quiet.err == ""
    assert main(args) == 0
    normal = capsys.readouterr()
    assert "T = " in normal.out and normal.err == ""
    assert main([*args, "--verbose"]) == 0
    verbose = capsys.readouterr()
    assert verbose.out.splitlines()[0] == normal.out.splitlines()[0]  # the same plan, T = ...
    assert "[hstraj.planner]" in verbose.err and "via points" in verbose.err


def test_svg_on_request(tmp_path: Path) -> None:
    code = main(["demo", "--out", str(tmp_path), "--max-evals", "200", "--quiet", "--no-html",
                 "--svg"])
    assert code == 0
    assert sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*.svg")) == [
        "comparison.svg", "cubic/profiles.svg", "quintic/profiles.svg"]
