"""Long random joint paths (issue 15): the default method on 20 to 1000 via points.

The reference totals come from `benchmarks/reference_long_paths.py`, which shares no code
with hstraj (scipy's make_interp_spline, its own peak search, a many-start sequential LP
with an SLSQP polish) and stored its via points and results in
`benchmarks/results/long_path_reference.json`. Every stored answer is checked here to be
converged, without hstraj: feasible on a dense sampling of the scipy spline, reached by at
least two starts, and a KKT point.
"""

from __future__ import annotations

import importlib
import json
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
from scipy.interpolate import make_interp_spline

from hstraj.planner import DEFAULT_METHOD, plan_joints
from hstraj.timing.limits import Limits

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = json.loads((ROOT / "benchmarks" / "results" / "long_path_reference.json").read_text())
SPLINES = {"quintic": "quintic", "cubic_clamped": "cubic-paper"}  # reference form -> hstraj spline
WITHIN = 1e-3  # issue 15's target: the default method within 0.1 % of the reference
MATCH = 1e-5  # and closer still: the measured gaps are below 1e-8


def _limits() -> Limits:
    lim = REFERENCE["limits_deg"]
    return Limits(*(np.radians([lim[k]] * 6) for k in ("velocity", "acceleration", "jerk")))


def _walk(rng: np.random.Generator, n_via: int) -> np.ndarray:
    """A UR5-like walk like the reference's (a fresh one: not in the reference file)."""
    return np.radians(np.clip(np.cumsum(rng.uniform(-25, 25, (n_via, 6)), axis=0), -170, 170))


def _via(problem: dict) -> np.ndarray:
    return np.array(REFERENCE["paths"][str(problem["n_via"])]["q_via_rad"])


def check_against_reference(total: float, ref: float) -> None:
    """A total time [s] within 0.1 % of a converged reference total [s], either way (below
    it would mean a missed peak), and within MATCH."""
    assert total <= ref * (1 + WITHIN), f"{total} s is over 0.1 % above the reference {ref} s"
    assert total >= ref * (1 - WITHIN), f"{total} s is over 0.1 % below the reference {ref} s"
    assert abs(total / ref - 1.0) <= MATCH, (total, ref)


@pytest.fixture(scope="module")
def reference_script() -> ModuleType:
    """benchmarks/reference_long_paths.py as a module (numpy and scipy only)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.syspath_prepend(str(ROOT / "benchmarks"))
        return importlib.import_module("reference_long_paths")


def test_the_reference_covers_the_issue_sizes() -> None:
    got = {(p["n_via"], p["form"]) for p in REFERENCE["problems"]}
    assert got == {(n, f) for n in (20, 50, 100, 200) for f in SPLINES}


@pytest.mark.parametrize(
    "problem", REFERENCE["problems"], ids=lambda p: f"{p['n_via']}-{p['form']}"
)
def test_the_reference_is_converged(problem: dict, reference_script: ModuleType) -> None:
    """Feasible by dense sampling of scipy's spline (a check that shares nothing with the
    reference's peak search), two starts agreeing to 1e-6, and first-order optimal."""
    q, dt = _via(problem), np.array(problem["intervals"])
    assert dt.sum() == pytest.approx(problem["total_time"], rel=1e-12)
    knots = np.concatenate([[0.0], np.cumsum(dt)])
    ends = [(k, np.zeros(6)) for k in ((1, 2) if problem["degree"] == 5 else (1,))]
    spl = make_interp_spline(knots, q, k=problem["degree"], bc_type=(ends, ends))
    np.testing.assert_allclose(spl(knots), q, atol=1e-9)
    # 300 samples inside every interval (off the knots, where a cubic's jerk jumps)
    t = (knots[:-1, None] + dt[:, None] * np.linspace(1e-9, 1 - 1e-9, 300)).ravel()
    lim = np.radians([REFERENCE["limits_deg"][k] for k in ("velocity", "acceleration", "jerk")])
    ratio = max((np.abs(spl(t, nu=r)).max() / lim[r - 1]) ** (1 / r) for r in (1, 2, 3))
    assert 1 - 1e-6 <= ratio <= 1 + 1e-6  # on the limits, not inside them
    assert sum(s["total_time"] <= problem["total_time"] * (1 + 1e-6)
               for s in problem["starts"]) >= 2
    kkt = reference_script.kkt_check(
        reference_script.Problem(q, problem["degree"], lim), dt)
    assert kkt["residual"] <= 1e-6, kkt


@pytest.mark.parametrize(
    "problem", REFERENCE["problems"], ids=lambda p: f"{p['n_via']}-{p['form']}"
)
def test_default_method_reaches_the_independent_reference(problem: dict) -> None:
    result = plan_joints(_via(problem), _limits(), spline=SPLINES[problem["form"]])
    assert result.method == DEFAULT_METHOD
    assert result.feasible  # the planner's exact verdict on the returned trajectory
    check_against_reference(result.total_time, problem["total_time"])


@pytest.mark.parametrize(
    "problem", REFERENCE["problems"], ids=lambda p: f"{p['n_via']}-{p['form']}"
)
@pytest.mark.parametrize("off", [2e-3, -2e-3, 2e-5])
def test_the_reference_check_can_fail(problem: dict, off: float) -> None:
    """A timing 0.2 % worse (or better), or 2e-5 off, fails the comparison above."""
    with pytest.raises(AssertionError):
        check_against_reference(problem["total_time"] * (1 + off), problem["total_time"])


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
