"""Shared by the sensitivity tests: random walks, every (segment, joint, order) row, and the
evaluator's per-interval peaks of those rows (the independent reference)."""

from __future__ import annotations

import numpy as np

from hstraj.spline.evaluator import PeakEvaluator

KEYS = {1: "velocity", 2: "acceleration", 3: "jerk"}


def walk(rng: np.random.Generator, n_via: int, n: int = 3) -> np.ndarray:
    """Via points (n_via, n) [rad]: a random walk of steps in [-1, 1]."""
    return np.cumsum(rng.uniform(-1.0, 1.0, (n_via, n)), axis=0)


def all_rows(m: int, n: int) -> tuple[np.ndarray, ...]:
    """Segment, joint and order (1..3) of every row of m segments and n joints."""
    grid = np.meshgrid(np.arange(m), np.arange(n), np.arange(1, 4), indexing="ij")
    return tuple(g.ravel() for g in grid)


def evaluator_peaks(ev: PeakEvaluator, dts: np.ndarray, seg, jnt, order) -> np.ndarray:
    """The evaluator's per-interval peaks (the max over the interval's pieces) (B, R)."""
    pk = ev.peaks_batch(dts, per_segment=True)
    return np.stack([pk[KEYS[int(o)]][:, s, j] for s, j, o in zip(seg, jnt, order, strict=True)],
                    axis=1)


def evaluator_jacobian(ev: PeakEvaluator, dt: np.ndarray, seg, jnt, order) -> np.ndarray:
    """Central differences (steps 1e-6 dt) of the evaluator's per-interval peaks (R, m)."""
    h = 1e-6 * dt
    plus = evaluator_peaks(ev, dt + np.diag(h), seg, jnt, order)
    minus = evaluator_peaks(ev, dt - np.diag(h), seg, jnt, order)
    return ((plus - minus) / (2 * h[:, None])).T


def assert_ratio_gradient_matches(
    ev: PeakEvaluator, dt: np.ndarray, rows: tuple[np.ndarray, ...], scale: np.ndarray,
    w: np.ndarray, rho: np.ndarray, grad: np.ndarray,
) -> None:
    """rho and the gradient of sum w_i (peak_i / L_i)^(1/r_i) (`ratio_gradient`'s outputs)
    against the evaluator's peaks and their central differences (steps 1e-6 dt)."""
    seg, jnt, order = rows
    np.testing.assert_allclose(
        rho, (evaluator_peaks(ev, dt[None, :], seg, jnt, order)[0] / scale) ** (1.0 / order),
        rtol=1e-10)
    h = 1e-6 * dt

    def lagrangian(dts: np.ndarray) -> np.ndarray:
        return ((evaluator_peaks(ev, dts, seg, jnt, order) / scale) ** (1.0 / order)) @ w

    fd = (lagrangian(dt + np.diag(h)) - lagrangian(dt - np.diag(h))) / (2 * h)
    np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-8 * np.abs(fd).max())
