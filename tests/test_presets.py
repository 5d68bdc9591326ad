"""Tests of the named presets (hstraj.presets) and of `preset=` in the planner and the CLI.

The expected numbers are the paper's (Chen et al. 2013, Sec. 5), typed in from its text, not
read back from the module under test.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hstraj import cli
from hstraj.errors import PlanningError
from hstraj.optimize.harmony import HarmonyOptions
from hstraj.planner import plan_joints
from hstraj.presets import PAPER, PRESETS, get_preset
from hstraj.timing.limits import Limits

ROOT = Path(__file__).resolve().parents[1]

# A small rest-to-rest path (2 joints, 4 via points).
Q = np.array([[0.0, 0.0], [0.4, -0.3], [0.9, 0.1], [1.2, 0.5]])
LIM = Limits([1.0, 1.2], [2.0, 2.5], [6.0, 8.0])


def test_paper_preset_holds_the_papers_settings() -> None:
    p = get_preset("paper")
    assert p is PAPER and PRESETS["paper"] is PAPER
    o = p.options
    # Sec. 5: "H=10, HMCR=0.95; PAR=0.35; bw=0.1" for HS and the new HS.
    assert (o.hms, o.hmcr, o.par, o.bw) == (10, 0.95, 0.35, 0.1)
    # One PAR and one bw for both algorithms: no IHS schedule in the new HS.
    assert (o.par_min, o.par_max, o.bw_min, o.bw_max) == (0.35, 0.35, 0.1, 0.1)
    assert o.bw_mode == "absolute"  # seconds, the unit of the intervals
    assert o.ls_improve is False  # "X' satisfies the constraints": feasibility alone
    assert o.conv_tol is None  # Step 6 off: Table V stops on T < 6.3 s instead
    assert p.method == "nhs" and p.methods == ("nhs", "hs", "sqp")
    assert p.spline == "quintic"
    assert p.limit_mode == "penalty"  # the intervals themselves; no time scaling


def test_unknown_preset_names_the_known_ones() -> None:
    with pytest.raises(PlanningError, match="paper"):
        get_preset("chen")
    with pytest.raises(PlanningError, match="unknown preset"):
        plan_joints(Q, LIM, preset="chen")


@pytest.mark.parametrize("method", ["tsqp", "ihs"])
def test_paper_preset_refuses_methods_the_paper_does_not_run(method: str) -> None:
    with pytest.raises(PlanningError, match="covers the methods nhs, hs, sqp"):
        plan_joints(Q, LIM, preset="paper", method=method)


def test_plan_with_the_paper_preset_is_the_literal_configuration() -> None:
    got = plan_joints(Q, LIM, preset="paper", seed=4, max_evals=600)
    # The same run spelled out option by option, without the preset.
    literal = HarmonyOptions(hms=10, hmcr=0.95, par=0.35, bw=0.1, par_min=0.35, par_max=0.35,
                             bw_min=0.1, bw_max=0.1, ls_improve=False)
    ref = plan_joints(Q, LIM, spline="quintic", method="nhs", limit_mode="penalty",
                      options=literal, seed=4, max_evals=600)
    assert (got.method, got.spline, got.limit_mode, got.preset) == (
        "nhs", "quintic", "penalty", "paper")
    np.testing.assert_array_equal(got.intervals, ref.intervals)
    assert got.evaluations == ref.evaluations
    assert ref.preset is None and got.to_dict()["preset"] == "paper"
    # ... and it is not hstraj's default configuration.
    default = plan_joints(Q, LIM, method="nhs", seed=4, max_evals=600)
    assert default.limit_mode == "scaled" and default.preset is None


def test_explicit_arguments_win_over_the_preset() -> None:
    r = plan_joints(Q, LIM, preset="paper", method="hs", limit_mode="scaled", spline="cubic",
                    seed=2, max_evals=300)
    assert (r.method, r.limit_mode, r.spline, r.preset) == ("hs", "scaled", "cubic", "paper")


def test_paper_preset_sqp_starts_from_two_seconds() -> None:
    a = plan_joints(Q, LIM, preset="paper", method="sqp", max_evals=400)
    b = plan_joints(Q, LIM, method="sqp", x0=np.full(3, 2.0), max_evals=400)
    np.testing.assert_array_equal(a.intervals, b.intervals)


def test_cli_presets_match_the_module() -> None:
    assert cli.PRESETS == tuple(PRESETS)


def test_cli_preset_paper(tmp_path: Path) -> None:
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "hstraj", "plan", str(ROOT / "hstraj" / "data" /
           "qh165_spot_weld.toml"), "--preset", "paper", "--max-evals", "300", "--max-iter",
           "150", "--no-html", "--no-plots", "--quiet", "--out", str(out)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode in (0, 1), done.stderr
    data = json.loads((out / "result.json").read_text())
    assert (data["method"], data["limit_mode"], data["spline"], data["preset"]) == (
        "nhs", "penalty", "quintic", "paper")
    assert data["evaluations"] <= 300 + 3  # + the default box (2) and the final timing (1)


def test_cli_refuses_tsqp_with_the_paper_preset(tmp_path: Path) -> None:
    cmd = [sys.executable, "-m", "hstraj", "plan", str(ROOT / "hstraj" / "data" /
           "qh165_spot_weld.toml"), "--preset", "paper", "--method", "tsqp", "--quiet",
           "--out", str(tmp_path / "o")]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 2
    assert "covers the methods nhs, hs, sqp" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o" / "result.json").exists()


def test_public_solve_takes_the_preset() -> None:
    import hstraj

    problem = hstraj.TimingProblem(Q, LIM, 5, limit_mode="penalty")
    got = hstraj.solve(problem, preset="paper", seed=4, max_evals=600)
    ref = plan_joints(Q, LIM, preset="paper", seed=4, max_evals=600)
    assert (got.method, got.preset) == ("nhs", "paper")
    np.testing.assert_array_equal(got.intervals, ref.intervals)
    assert "preset" not in got.message
    # A problem in the other limit mode runs as built, and the result says so.
    scaled = hstraj.solve(hstraj.TimingProblem(Q, LIM, 5), preset="paper", seed=4,
                          max_evals=600)
    assert scaled.limit_mode == "scaled"
    assert "preset 'paper' reads the intervals themselves" in scaled.message
    with pytest.raises(PlanningError, match="covers the methods"):
        hstraj.solve(problem, "tsqp", preset="paper")
