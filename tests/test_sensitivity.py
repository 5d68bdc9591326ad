"""Tests of the exact peak Jacobian (hstraj.spline.sensitivity).

References: scipy's make_interp_spline for the knot derivatives, hstraj's batched peak
evaluator for the peak values, and dense central finite differences of those peaks for the
Jacobian.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import make_interp_spline

import hstraj.spline.sensitivity as sensitivity
from hstraj.spline.evaluator import PeakEvaluator
from hstraj.spline.sensitivity import PeakSensitivity
from hstraj.timing.limits import Boundary

from .sensitivity_rows import (
    all_rows,
    assert_ratio_gradient_matches,
    evaluator_jacobian,
    evaluator_peaks,
    walk,
)


def _boundary(rng: np.random.Generator, degree: int, n: int = 3) -> Boundary:
    """Non-zero end velocities (and accelerations for the quintic), the form honours all."""
    v0, v1 = rng.uniform(-1.0, 1.0, (2, n))
    a0, a1 = rng.uniform(-2.0, 2.0, (2, n)) if degree == 5 else np.zeros((2, n))
    return Boundary(v0, v1, a0, a1)




@pytest.mark.parametrize("degree", [3, 5])
def test_knot_derivatives_match_scipy(rng: np.random.Generator, degree: int) -> None:
    q = walk(rng, 9)
    dt = rng.uniform(0.3, 2.0, 8)
    t = np.concatenate([[0.0], np.cumsum(dt)])
    ends = [(1, np.zeros(3))] + ([(2, np.zeros(3))] if degree == 5 else [])
    ref = make_interp_spline(t, q, k=degree, bc_type=(ends, ends))
    vel, acc = PeakSensitivity(q, degree).knot_derivatives(dt)
    np.testing.assert_allclose(vel, ref(t, 1), atol=1e-12 * np.abs(ref(t, 1)).max())
    if degree == 5:
        np.testing.assert_allclose(acc, ref(t, 2), atol=1e-12 * np.abs(ref(t, 2)).max())


@pytest.mark.parametrize("degree", [3, 5])
@pytest.mark.parametrize("n_via", [2, 3, 9])
def test_knot_derivatives_meet_a_non_rest_boundary(
    rng: np.random.Generator, degree: int, n_via: int
) -> None:
    """Non-zero end velocities (and accelerations, quintic) against scipy's spline with the
    same end conditions."""
    q = walk(rng, n_via)
    dt = rng.uniform(0.3, 2.0, n_via - 1)
    t = np.concatenate([[0.0], np.cumsum(dt)])
    b = _boundary(rng, degree)
    start = [(1, b.start_velocity)] + ([(2, b.start_acceleration)] if degree == 5 else [])
    end = [(1, b.end_velocity)] + ([(2, b.end_acceleration)] if degree == 5 else [])
    ref = make_interp_spline(t, q, k=degree, bc_type=(start, end))
    vel, acc = PeakSensitivity(q, degree, b).knot_derivatives(dt)
    np.testing.assert_allclose(vel, ref(t, 1), atol=1e-11 * np.abs(ref(t, 1)).max())
    if degree == 5:
        np.testing.assert_allclose(acc, ref(t, 2), atol=1e-11 * np.abs(ref(t, 2)).max())


@pytest.mark.parametrize("rest", [True, False])
@pytest.mark.parametrize("degree", [3, 5])
@pytest.mark.parametrize("n_via", [2, 3, 6, 31])
def test_jacobian_matches_dense_finite_differences(
    rng: np.random.Generator, degree: int, n_via: int, rest: bool
) -> None:
    """Against central differences of the evaluator's peaks, rest to rest and not (the
    boundary in the first and last segments' data and in the system's right-hand side)."""
    q = walk(rng, n_via)
    m = n_via - 1
    dt = rng.uniform(0.4, 1.6, m)
    seg, jnt, order = all_rows(m, 3)
    b = None if rest else _boundary(rng, degree)
    res = PeakSensitivity(q, degree, b).jacobian(dt, seg, jnt, order)
    ev = PeakEvaluator(q, degree, b)
    np.testing.assert_allclose(res.peak, evaluator_peaks(ev, dt[None, :], seg, jnt, order)[0],
                               rtol=1e-11, atol=1e-13)
    fd = evaluator_jacobian(ev, dt, seg, jnt, order)  # (rows, m)
    scale = np.abs(fd).max(axis=1, keepdims=True)
    # A peak at a fixed boundary value (|v0|, |a1| ...) has zero derivative; its differences
    # are rounding, about 1e-16 peak / h: the absolute tolerance is 100 times that.
    noise = 1e-8 * res.peak[:, None] + 1e-12
    assert np.all(np.abs(res.jacobian.toarray() - fd) <= 1e-6 * scale + noise)


@pytest.mark.parametrize("degree", [3, 5])
def test_grouped_columns_equal_the_exact_inverse(
    rng: np.random.Generator, degree: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """At 300 via points the column groups are used (stride < m); the result must equal the
    exact inverse (every column its own group) to the checked tolerance."""
    q = np.radians(np.cumsum(rng.uniform(-25, 25, (300, 6)), axis=0))
    m = 299
    dt = rng.uniform(0.2, 1.0, m)
    seg = rng.integers(0, m, 400)
    jnt = rng.integers(0, 6, 400)
    order = rng.integers(1, 4, 400)
    scale = np.radians([180.0, 300.0, 1500.0])[order - 1]
    sens = PeakSensitivity(q, degree)
    grouped = sens.jacobian(dt, seg, jnt, order, scale=scale)
    assert grouped.stride < m
    assert 0 < grouped.edge <= 1e-10
    monkeypatch.setitem(sensitivity._START_STRIDE, degree, 10 * m)
    exact = sens.jacobian(dt, seg, jnt, order, scale=scale)
    assert exact.stride == m and exact.edge == 0.0
    diff = np.abs((grouped.jacobian - exact.jacobian).toarray())
    elasticity = diff * dt[None, :] / scale[:, None]
    assert elasticity.max() <= 1e-9
    # The left-out entries are many and all tiny: the sparse result is much smaller.
    assert grouped.jacobian.nnz < 0.5 * exact.jacobian.nnz


def test_a_failed_bandwidth_check_widens_the_groups(rng: np.random.Generator) -> None:
    """An unreachable tolerance must end on the exact inverse, not on a wrong answer."""
    q = np.radians(np.cumsum(rng.uniform(-25, 25, (200, 2)), axis=0))
    dt = rng.uniform(0.2, 1.0, 199)
    res = PeakSensitivity(q, 5).jacobian(dt, [100], [0], [2], rtol=1e-300)
    assert res.stride == 199 and res.edge == 0.0


def test_extrema_hold_every_local_maximum() -> None:
    """The quintic smoothstep: |acceleration| has two equal interior maxima, |jerk| its
    maxima at both ends; the largest extremum of each row is the peak."""
    q = np.array([[0.0], [1.0]])
    sens = PeakSensitivity(q, 5)
    row, tau, value = sens.extrema([1.0], [0, 0, 0], [0, 0, 0], [1, 2, 3])
    acc = np.sort(tau[(row == 1) & (tau > 0) & (tau < 1)])
    np.testing.assert_allclose(acc, [0.5 - np.sqrt(3) / 6, 0.5 + np.sqrt(3) / 6], atol=1e-12)
    np.testing.assert_allclose(value[(row == 1) & (tau > 0) & (tau < 1)], 10 / np.sqrt(3))
    np.testing.assert_allclose(tau[(row == 0) & (tau > 0) & (tau < 1)], [0.5])
    np.testing.assert_allclose(value[row == 2].max(), 60.0)
    peaks = sens.jacobian([1.0], [0, 0, 0], [0, 0, 0], [1, 2, 3]).peak
    for r in range(3):
        assert value[row == r].max() == pytest.approx(peaks[r], rel=1e-12)


@pytest.mark.parametrize("rest", [True, False])
@pytest.mark.parametrize("degree", [3, 5])
@pytest.mark.parametrize("n_via", [2, 3, 31])
def test_ratio_gradient_matches_dense_finite_differences(
    rng: np.random.Generator, degree: int, n_via: int, rest: bool
) -> None:
    """The adjoint gradient of sum w_i (peak_i / L_i)^(1/r_i), against central differences
    of the evaluator's peaks (a separate code path), with the rows' local maxima moving."""
    q = walk(rng, n_via)
    m = n_via - 1
    dt = rng.uniform(0.4, 1.6, m)
    seg, jnt, order = all_rows(m, 3)
    b = None if rest else _boundary(rng, degree)
    sens = PeakSensitivity(q, degree, b)
    # The global maximum of each row (the evaluator's peak): extrema's largest per row.
    row, tau, value = sens.extrema(dt, seg, jnt, order)
    best = np.full(seg.size, -1.0)
    at = np.zeros(seg.size)
    for r, t, v in zip(row, tau, value, strict=True):
        if v > best[r]:
            best[r], at[r] = v, t
    scale = rng.uniform(0.5, 2.0, seg.size)
    w = rng.uniform(0.0, 1.0, seg.size)
    rho, grad = sens.ratio_gradient(dt, seg, jnt, order, at, scale, w)
    ev = PeakEvaluator(q, degree, b)
    assert_ratio_gradient_matches(ev, dt, (seg, jnt, order), scale, w, rho, grad)


@pytest.mark.parametrize("degree", [3, 5])
def test_row_peaks_follow_their_local_maximum(rng: np.random.Generator, degree: int) -> None:
    """Row values near a moved point equal extrema's local maxima there (same rows)."""
    q = walk(rng, 12)
    dt = rng.uniform(0.4, 1.6, 11)
    seg, jnt, order = all_rows(11, 3)
    sens = PeakSensitivity(q, degree)
    row, tau, _ = sens.extrema(dt, seg, jnt, order)
    moved = dt * (1 + 1e-4 * rng.standard_normal(11))
    peak, tau2 = sens.row_peaks(moved, seg[row], jnt[row], order[row], tau)
    row2, tau_ref, val_ref = sens.extrema(moved, seg, jnt, order)
    for i in range(row.size):
        cand = np.flatnonzero(row2 == row[i])
        k = cand[np.argmin(np.abs(tau_ref[cand] - tau2[i]))]
        assert abs(tau_ref[k] - tau2[i]) < 1e-6
        assert peak[i] == pytest.approx(val_ref[k], rel=1e-9, abs=1e-12)
