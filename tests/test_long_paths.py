"""Long random joint paths (issue 15): the default method on 20 to 1000 via points.

The reference totals come from `benchmarks/reference_long_paths.py`, which shares no code
with hstraj (scipy's make_interp_spline, its own peak search, many-start SLSQP) and stored
its via points and results in `benchmarks/results/long_path_reference.json`.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hstraj.planner import DEFAULT_METHOD, plan_joints
from hstraj.timing.limits import Limits

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = json.loads((ROOT / "benchmarks" / "results" / "long_path_reference.json").read_text())
SPLINES = {"quintic": "quintic", "cubic_clamped": "cubic-paper"}  # reference form -> hstraj spline


def _limits() -> Limits:
    lim = REFERENCE["limits_deg"]
    return Limits(*(np.radians([lim[k]] * 6) for k in ("velocity", "acceleration", "jerk")))


def _walk(rng: np.random.Generator, n_via: int) -> np.ndarray:
    """A UR5-like walk like the reference's (a fresh one: not in the reference file)."""
    return np.radians(np.clip(np.cumsum(rng.uniform(-25, 25, (n_via, 6)), axis=0), -170, 170))


def test_the_reference_covers_the_issue_sizes() -> None:
    got = {(p["n_via"], p["form"]) for p in REFERENCE["problems"]}
    assert got == {(n, f) for n in (20, 50, 100, 200) for f in SPLINES}


@pytest.mark.parametrize(
    "problem", REFERENCE["problems"], ids=lambda p: f"{p['n_via']}-{p['form']}"
)
def test_default_method_reaches_the_independent_reference(problem: dict) -> None:
    q = np.array(REFERENCE["paths"][str(problem["n_via"])]["q_via_rad"])
    result = plan_joints(q, _limits(), spline=SPLINES[problem["form"]])
    assert result.method == DEFAULT_METHOD
    assert result.feasible  # the planner's exact verdict on the returned trajectory
    ref = problem["total_time"]
    # Never worse than the reference by more than 0.1 % ...
    assert result.total_time <= ref * (1 + 1e-3)
    # ... and, where the reference converged (two of its starts agree to 1e-6), not better
    # either: a total below a converged optimum would mean a missed peak somewhere.
    agree = sum(s["total_time"] <= ref * (1 + 1e-6) for s in problem["starts"])
    if agree >= 2:
        assert result.total_time >= ref * (1 - 1e-3)
        assert abs(result.total_time / ref - 1.0) <= 1e-5


@pytest.mark.parametrize("spline", ["quintic", "cubic"])
@pytest.mark.parametrize("n_via", [500, 1000])
def test_very_long_paths_plan_without_a_crash(
    rng: np.random.Generator, n_via: int, spline: str
) -> None:
    """No reference at these sizes: no crash, and a feasible, sound timing within a small
    budget (the optimizer's timing is measured by benchmarks/scale.py, not here)."""
    q = _walk(rng, n_via)
    result = plan_joints(q, _limits(), spline=spline, max_evals=30)
    assert result.feasible
    assert result.total_time == pytest.approx(float(np.sum(result.intervals)), rel=1e-12)
    lower = (np.abs(np.diff(q, axis=0)) / np.radians(180.0)).max(axis=1)
    assert np.all(result.intervals >= lower * (1 - 1e-12))
