"""Tests of the end-knot cubic's exact peak Jacobian (hstraj.spline.endknot_sensitivity).

References: hstraj's batched peak evaluator of the end-knot cubic (its compiled tridiagonal
solve, a separate code path) for the peak values, per piece and per interval, and dense
central finite differences of those peaks for the Jacobian and the adjoint gradient.
"""

from __future__ import annotations

import numpy as np
import pytest

import hstraj.spline.endknot_sensitivity as sensitivity
from hstraj.spline.endknot_sensitivity import EndKnotSensitivity
from hstraj.spline.evaluator import PeakEvaluator
from hstraj.timing.limits import Boundary

from .sensitivity_rows import (
    KEYS,
    all_rows,
    assert_ratio_gradient_matches,
    evaluator_jacobian,
    evaluator_peaks,
    walk,
)


def _boundary(rng: np.random.Generator, rest: bool, n: int = 3) -> Boundary | None:
    if rest:
        return None
    v0, v1 = rng.uniform(-1.0, 1.0, (2, n))
    a0, a1 = rng.uniform(-2.0, 2.0, (2, n))
    return Boundary(v0, v1, a0, a1)




@pytest.mark.parametrize("rest", [True, False])
@pytest.mark.parametrize("n_via", [2, 3, 4, 9])
def test_extrema_hold_every_pieces_peak(rng: np.random.Generator, n_via: int, rest: bool) -> None:
    """The largest local maximum of each (piece, joint, order) is the evaluator's piece peak."""
    q = walk(rng, n_via)
    m = n_via - 1
    dt = rng.uniform(0.4, 1.6, m)
    b = _boundary(rng, rest)
    sens = EndKnotSensitivity(q, b)
    seg, jnt, order = all_rows(m, 3)
    row, code, value = sens.extrema(dt, seg, jnt, order)
    piece, _ = sens._pieces(seg[row], code)
    ev = PeakEvaluator(q, 3, b, extra_knots=True)
    ref = ev.peaks_batch(dt[None, :], per_segment=True, per_piece=True)
    got = {}
    for r, p, v in zip(row, piece, value, strict=True):
        key = (int(p), int(jnt[r]), int(order[r]))
        got[key] = max(got.get(key, 0.0), float(v))
    assert len(got) == (m + 2) * 3 * 3
    for (p, j, o), v in got.items():
        assert v == pytest.approx(ref[KEYS[o]][0, p, j], rel=1e-10, abs=1e-12)


@pytest.mark.parametrize("rest", [True, False])
@pytest.mark.parametrize("n_via", [2, 3, 4, 7, 31, 81])
def test_jacobian_matches_dense_finite_differences(
    rng: np.random.Generator, n_via: int, rest: bool
) -> None:
    """Each interval's peak (the largest over its pieces) against central differences."""
    q = walk(rng, n_via)
    m = n_via - 1
    dt = rng.uniform(0.4, 1.6, m)
    seg, jnt, order = all_rows(m, 3)
    b = _boundary(rng, rest)
    res = EndKnotSensitivity(q, b).jacobian(dt, seg, jnt, order)
    assert (res.stride < m) == (m > sensitivity.START_STRIDE)  # 80 via points: grouped
    ev = PeakEvaluator(q, 3, b, extra_knots=True)
    np.testing.assert_allclose(res.peak, evaluator_peaks(ev, dt[None, :], seg, jnt, order)[0],
                               rtol=1e-10, atol=1e-12)
    fd = evaluator_jacobian(ev, dt, seg, jnt, order)  # (rows, m)
    scale = np.abs(fd).max(axis=1, keepdims=True)
    noise = 1e-8 * res.peak[:, None] + 1e-12  # a peak at a fixed end value: rounding only
    err = np.abs(res.jacobian.toarray() - fd)
    assert np.all(err <= 1e-6 * scale + noise), err.max()


@pytest.mark.parametrize("rest", [True, False])
@pytest.mark.parametrize("n_via", [2, 3, 31])
def test_ratio_gradient_matches_dense_finite_differences(
    rng: np.random.Generator, n_via: int, rest: bool
) -> None:
    """The adjoint gradient of sum w_i (peak_i / L_i)^(1/r_i) over every piece's maxima."""
    q = walk(rng, n_via)
    m = n_via - 1
    dt = rng.uniform(0.4, 1.6, m)
    b = _boundary(rng, rest)
    sens = EndKnotSensitivity(q, b)
    seg, jnt, order = all_rows(m, 3)
    res = sens.jacobian(dt, seg, jnt, order)  # the largest maximum of each interval
    scale = rng.uniform(0.5, 2.0, seg.size)
    w = rng.uniform(0.0, 1.0, seg.size)
    rho, grad = sens.ratio_gradient(dt, seg, jnt, order, res.tau, scale, w)
    ev = PeakEvaluator(q, 3, b, extra_knots=True)
    assert_ratio_gradient_matches(ev, dt, (seg, jnt, order), scale, w, rho, grad)
    # the gradient is the weighted sum of the Jacobian's rows, by two different solves
    jw = (res.jacobian.T @ (w * rho / (order * res.peak)))
    np.testing.assert_allclose(grad, jw, rtol=1e-9, atol=1e-12 * np.abs(jw).max())


def test_row_peaks_follow_their_local_maximum(rng: np.random.Generator) -> None:
    """Row values near a moved point equal extrema's local maxima there (same rows)."""
    q = walk(rng, 12)
    dt = rng.uniform(0.4, 1.6, 11)
    seg, jnt, order = all_rows(11, 3)
    sens = EndKnotSensitivity(q, _boundary(rng, False))
    row, code, _ = sens.extrema(dt, seg, jnt, order)
    moved = dt * (1 + 1e-4 * rng.standard_normal(11))
    peak, code2 = sens.row_peaks(moved, seg[row], jnt[row], order[row], code)
    row2, code_ref, val_ref = sens.extrema(moved, seg, jnt, order)
    for i in range(row.size):
        cand = np.flatnonzero(row2 == row[i])
        k = cand[np.argmin(np.abs(code_ref[cand] - code2[i]))]
        assert abs(code_ref[k] - code2[i]) < 1e-6
        assert peak[i] == pytest.approx(val_ref[k], rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("rest", [True, False])
def test_grouped_columns_equal_the_exact_solve(
    rng: np.random.Generator, monkeypatch: pytest.MonkeyPatch, rest: bool
) -> None:
    """At 300 via points the column groups are used (stride < m); the result must equal the
    exact solve (every interval its own column) to the checked tolerance, and be sparser."""
    q = np.radians(np.cumsum(rng.uniform(-25, 25, (300, 6)), axis=0))
    m = 299
    dt = rng.uniform(0.2, 1.0, m)
    seg = np.concatenate([[0, 1, m - 2, m - 1], rng.integers(0, m, 396)])
    jnt = rng.integers(0, 6, 400)
    order = rng.integers(1, 4, 400)
    scale = np.radians([180.0, 300.0, 1500.0])[order - 1]
    b = None if rest else Boundary(*np.radians(rng.uniform(-30, 30, (4, 6))))
    sens = EndKnotSensitivity(q, b)
    grouped = sens.jacobian(dt, seg, jnt, order, scale=scale)
    assert grouped.stride < m
    assert 0 < grouped.edge <= 1e-10
    monkeypatch.setattr(sensitivity, "START_STRIDE", 10 * m)
    exact = sens.jacobian(dt, seg, jnt, order, scale=scale)
    assert exact.stride == m and exact.edge == 0.0
    diff = np.abs((grouped.jacobian - exact.jacobian).toarray())
    assert (diff * dt[None, :] / scale[:, None]).max() <= 1e-9
    assert grouped.jacobian.nnz < 0.5 * exact.jacobian.nnz


def test_a_failed_bandwidth_check_widens_the_groups(rng: np.random.Generator) -> None:
    """An unreachable tolerance must end on the exact solve, not on a wrong answer."""
    q = np.radians(np.cumsum(rng.uniform(-25, 25, (200, 2)), axis=0))
    dt = rng.uniform(0.2, 1.0, 199)
    res = EndKnotSensitivity(q).jacobian(dt, [100], [0], [2], rtol=1e-300)
    assert res.stride == 199 and res.edge == 0.0
