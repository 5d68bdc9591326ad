"""Smoke tests of the benchmark scripts (benchmarks/table_v.py, benchmarks/peers.py) and
their shared helpers: each script runs end to end in a tiny configuration, so it cannot rot;
the helpers are checked against independent references (dense sampling, brute force)."""

from __future__ import annotations

import importlib
import json
import math
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

import hstraj.planner as planner
from hstraj.spline.bspline import interpolate_bspline
from hstraj.timing.problem import TimingProblem

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture(scope="module")
def bench() -> dict[str, ModuleType]:
    with pytest.MonkeyPatch.context() as mp:
        mp.syspath_prepend(str(BENCH))
        return {name: importlib.import_module(name) for name in ("_common", "table_v", "peers")}


@pytest.fixture(scope="module")
def data(bench: dict[str, ModuleType]):  # noqa: ANN201
    return bench["_common"].load_case_data()


def test_exact_check_against_dense_sampling(bench, data) -> None:
    C = bench["_common"]
    dt = np.array(data.reference["quintic_intervals"], dtype=float) * 1.01
    got = C.exact_check(data.q_via, dt, 5, data.limits)
    # Independent reference: dense sampling of the rebuilt spline (a lower bound on each
    # peak that converges to it).
    spline = interpolate_bspline(data.q_via, dt, 5)
    t = np.linspace(0.0, spline.duration, 200_001)
    sampled = max(
        float((np.abs(spline(t, 1)).max(axis=0) / data.limits.velocity).max()),
        float((np.abs(spline(t, 2)).max(axis=0) / data.limits.acceleration).max()),
        float((np.abs(spline(t, 3)).max(axis=0) / data.limits.jerk).max()),
    )
    assert got["feasible"] is True
    assert sampled <= got["max_ratio"] + 1e-12
    assert got["max_ratio"] == pytest.approx(sampled, rel=1e-6)
    # Stretching time by 1.01 divides the jerk ratio by at most 1.01^3 ... at least 1.01.
    assert got["max_ratio"] < 1.0 / 1.01 + 1e-6
    assert got["total_time"] == pytest.approx(float(dt.sum()))


def test_exact_check_rejects_a_too_fast_timing(bench, data) -> None:
    C = bench["_common"]
    dt = np.array(data.reference["quintic_intervals"], dtype=float) * 0.98
    got = C.exact_check(data.q_via, dt, 5, data.limits)
    assert got["feasible"] is False
    assert got["max_ratio"] > 1.0 / 0.98 - 1e-3  # at least the velocity ratio scales by 1/0.98


def test_recording_problem_matches_brute_force(bench, data, rng) -> None:
    C = bench["_common"]
    plain = TimingProblem(data.q_via, data.limits, 3, limit_mode="penalty")
    x = plain.lower + rng.random((60, plain.n_vars)) * (plain.upper - plain.lower)
    ev = plain.evaluate(x)
    feasible_t = np.where(ev.feasible, ev.total_time, np.inf)
    assert np.isfinite(feasible_t).any()
    target = float(np.sort(feasible_t[np.isfinite(feasible_t)])[-1])  # some feasible T
    rec = C.RecordingProblem(data.q_via, data.limits, 3, limit_mode="penalty", target=target)
    for row in x[:30]:
        rec.objective(row)
    rec.objective(x[30:])
    assert rec.recorded == 60
    assert rec.best_time == float(feasible_t.min())
    first = int(np.flatnonzero(feasible_t <= target)[0])
    assert rec.hit is not None and rec.hit[0] == first + 1
    # One entry per improvement: singles one by one, the batch as one call.
    expected, best = [], math.inf
    for t in [*feasible_t[:30], feasible_t[30:].min()]:
        if t < best:
            best = float(t)
            expected.append(best)
    assert [b for _, _, _, b in rec.trace] == expected
    assert [e for e, _, _, _ in rec.trace][-1] <= 60


def test_recording_problem_constraints_use_the_same_verdict(bench, data) -> None:
    C = bench["_common"]
    ref = np.array(data.reference["cubic_intervals"], dtype=float)
    rec = C.RecordingProblem(data.q_via, data.limits, 3, limit_mode="penalty")
    rec.constraints(ref * 0.9)  # too fast: breaks a limit
    assert math.isinf(rec.best_time)
    rec.constraints(ref * 1.1)
    assert rec.best_time == pytest.approx(1.1 * ref.sum())


def test_markdown_table(bench) -> None:
    C = bench["_common"]
    md = C.markdown_table(["a", "b"], [[1, 2], ["x", "-"]])
    lines = md.splitlines()
    assert lines[0] == "| a | b |"
    assert lines[1] == "| :--- | ---: |"
    assert len(lines) == 4
    with pytest.raises(Exception, match="2 columns"):
        C.markdown_table(["a", "b"], [[1]])


def test_table_v_smoke(bench, tmp_path: Path) -> None:
    tv = bench["table_v"]
    data = tv.main(
        ["--runs", "1", "--max-evals", "1000", "--max-iter", "400", "--budget", "300",
         "--jobs", "1", "--out", str(tmp_path), "--quiet"]
    )
    saved = json.loads((tmp_path / "table_v.json").read_text())
    md = (tmp_path / "table_v.md").read_text()
    methods = set(planner.METHODS) | {planner.DEFAULT_METHOD}
    # The literal preset runs the paper's three methods, hstraj's defaults every method.
    assert set(saved["stop_rule"]["paper"]) == set(saved["budget"]["paper"]) == {
        "sqp", "hs", "nhs"}
    assert set(saved["stop_rule"]["hstraj"]) == set(saved["budget"]["hstraj"]) == methods
    for setup in ("paper", "hstraj"):
        assert saved["ordering"][setup]["holds"] in (True, False)
    assert len(saved["runs"]) == 2 * (3 + len(methods))
    for r in saved["runs"]:
        assert r["mode"] == ("penalty" if r["setup"] == "paper" else "scaled")
        assert r["preset"] == ("paper" if r["setup"] == "paper" else None)
        if r["method"] in ("hs", "ihs", "nhs"):
            assert r["improvisations"] <= 400
    # The SLSQP run from {2.0, ...} converges to the case's best known optimum (found by a
    # many-start search), well below the stop rule, within 1000 evaluations.
    sqp = [r for r in data["runs"] if r["method"] == "sqp" and r["kind"] == "stop"]
    assert all(r["reached"] and r["feasible"] for r in sqp)
    assert all(r["total_time"] == pytest.approx(6.35006, abs=1e-3) for r in sqp)
    for r in saved["runs"]:
        assert r["evaluations"] <= r["max_evals"] + 10
    assert "Table V" in md and "paper" in md and f"{planner.DEFAULT_METHOD.upper()} (default)" in md
    # Re-analysing the saved runs gives the same tables.
    again = tmp_path / "again"
    tv.main(["--from-json", str(tmp_path / "table_v.json"), "--out", str(again), "--quiet"])
    assert (again / "table_v.md").read_text() == md


def test_peers_smoke(bench, tmp_path: Path) -> None:
    peers = bench["peers"]
    data = peers.main(
        ["--seeds", "1", "--max-evals", "300", "--degrees", "quintic", "cubic", "--jobs", "1",
         "--out", str(tmp_path), "--quiet"]
    )
    saved = json.loads((tmp_path / "peers.json").read_text())
    expected = {*planner.METHODS, planner.DEFAULT_METHOD, *peers.EXTERNAL}
    for spline in ("quintic", "cubic"):
        assert set(saved["summary"][spline]) == expected
    assert saved["machine"]["versions"]["numpy"] == np.__version__
    for r in data["runs"]:
        assert r["evaluations"] <= r["budget"] + 10, r["peer"]
        if r["peer"] in ("pygmo-ihs", "pyharmonysearch"):
            assert r["evaluations"] == r["budget"]
        if r["peer"] not in ("sqp", "scipy-slsqp"):
            assert r["feasible"], r["peer"]  # harmony searches keep feasible points
    ctx = saved["context"]
    # Without a jerk limit, the time-optimal retiming of the same path is faster than the
    # jerk-limited plan; stopping at every via point is slower.
    tp = ctx["quintic"]["toppra"]["ParametrizeConstAccel"]
    assert tp["ok"] and tp["total_time"] < ctx["quintic"]["toppra"]["path_time"]
    assert tp["ratios"]["acceleration"] <= 1.01
    assert ctx["ruckig"]["ok"] and ctx["ruckig"]["total_time"] > 6.35006
    assert ctx["ruckig"]["ratios"]["jerk"] <= 1.0 + 1e-6
    md = (tmp_path / "peers.md").read_text()
    assert md.startswith("# hstraj against peer optimizers")
    again = tmp_path / "again"
    peers.main(["--from-json", str(tmp_path / "peers.json"), "--out", str(again), "--quiet"])
    assert (again / "peers.md").read_text() == md


def test_bench_export_smoke(tmp_path: Path) -> None:
    """bench_export runs, and the sampled trajectory agrees with scipy's B-spline of it."""
    with pytest.MonkeyPatch.context() as mp:
        mp.syspath_prepend(str(BENCH))
        bench_export = importlib.import_module("bench_export")
    out = tmp_path / "export.json"
    assert bench_export.main(["--quick", "--out", str(out)]) == 0
    (row,) = json.loads(out.read_text())["cases"]
    assert row["samples"] > 100 and row["seconds"]["hstraj"] > 0
    assert row["max_relative_difference"] < 1e-11


def test_bench_plan_smoke(tmp_path: Path) -> None:
    """bench_plan runs before (HEAD) and after, and both plan QH165 to the same result."""
    with pytest.MonkeyPatch.context() as mp:
        mp.syspath_prepend(str(BENCH))
        bench_plan = importlib.import_module("bench_plan")
    assert bench_plan.main(["--quick", "--before", "HEAD", "--out", str(tmp_path),
                            "--quiet"]) == 0
    rows = json.loads((tmp_path / "plan.json").read_text())["splines"]
    assert [r["spline"] for r in rows] == ["quintic", "cubic", "cubic-paper"]
    for r in rows:
        assert r["evaluations"]["before"] == r["evaluations"]["after"] > 0
        assert r["relative_difference"] <= 1e-12 and r["median_wall_time"]["after"] > 0


@pytest.mark.parametrize(
    "script,args",
    [
        ("scale.py", ["--sizes", "6,14", "--degrees", "quintic", "--paper-sizes", "",
                      "--time-limit", "5", "--previous", "HEAD"]),
        ("long_path_sweep.py", ["--paths", "3", "--max-via", "12", "--max-evals", "60"]),
        ("reference_long_paths.py", ["--sizes", "4", "--forms", "cubic_clamped"]),
        ("spread.py", ["--sizes", "14", "--seeds", "1", "--previous", "HEAD",
                       "--previous-sizes", "14", "--quiet"]),
        ("boundaries.py", ["--sizes", "14", "--time-limit", "30", "--quiet"]),
    ],
)
def test_long_path_scripts_run(tmp_path: Path, script: str, args: list[str]) -> None:
    """The issue-15 scripts run end to end in a tiny configuration and write their JSON."""
    import subprocess
    import sys

    extra = ["--plot", str(tmp_path / "scale.png")] if script == "scale.py" else []
    out = ["--out", str(tmp_path / "ref.json")] if script.startswith("reference") else [
        "--out", str(tmp_path)]
    subprocess.run([sys.executable, str(BENCH / script), *args, *out, *extra], check=True,
                   capture_output=True, text=True, timeout=600)
    written = list(tmp_path.glob("*.json"))
    assert len(written) == 1
    data = json.loads(written[0].read_text())
    if script == "scale.py":
        assert {r["method"] for r in data["runs"]} == {"tsqp", "tsqp_previous", "tsqp_before",
                                                       "slsqp_segments"}
        assert all(r["feasible"] for r in data["runs"]) and (tmp_path / "scale.png").is_file()
    elif script == "spread.py":
        assert len(data["runs"]) == 2 and all(r["feasible"] for r in data["runs"])
        # the same code on both sides (HEAD): the same answer
        assert all(abs(r["total_time"] / r["previous"]["total_time"] - 1) < 1e-6
                   for r in data["runs"])
    elif script == "boundaries.py":
        assert [r["form"] for r in data["runs"]] == ["quintic-moving", "cubic-paper-moving",
                                                     "cubic"]
        # both routes end within the limits by the exact check; the new is not worse
        assert all(r[s]["feasible"] for r in data["runs"] for s in ("old", "new"))
        assert all(r["new"]["total_time"] <= r["old"]["total_time"] * (1 + 1e-6)
                   for r in data["runs"])
    elif script == "long_path_sweep.py":
        assert data["summary"]["paths"] == 3 and data["summary"]["crashes"] == 0
    else:
        assert data["problems"][0]["n_via"] == 4 and data["problems"][0]["total_time"] > 0


def test_bench_demo_smoke(tmp_path: Path) -> None:
    # One cold run of each tree (HEAD exported by git archive, and this tree), small demo.
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    if subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"],
                      capture_output=True).returncode != 0:
        pytest.skip("not a git checkout")
    small = "--no-html --no-plots --max-evals 50"
    proc = subprocess.run(
        [sys.executable, str(root / "benchmarks" / "bench_demo.py"), "--before", "HEAD",
         "--runs", "1", "--warmup", "0", "--before-args", small, "--after-args", small,
         "--out", str(tmp_path), "--quiet"],
        capture_output=True, text=True, timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    data = json.loads((tmp_path / "demo.json").read_text())
    assert len(data["runs"]["before"]) == len(data["runs"]["after"]) == 1
    assert data["stats"]["after"]["wall"]["median"] > 0
    assert "speed-up" in (tmp_path / "demo.md").read_text()
