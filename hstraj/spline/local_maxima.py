"""Local maxima of |d^r/dtau^r p(tau)| on [0, 1] for batches of power polynomials.

The peak sensitivities (`hstraj.spline.sensitivity`, `hstraj.spline.endknot_sensitivity`)
linearise every local maximum of a segment's (or piece's) velocity, acceleration and jerk
in its normalised time tau: these helpers find them (Newton on the next derivative from
evenly spaced starts) and evaluate the polynomials; `row_arguments` puts the sensitivities'
row arguments into arrays. Rows are polynomials, given by their power coefficients
``coef[:, k]`` of ``tau**k`` (R, p + 1).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

NEWTON_STARTS = 9
NEWTON_STEPS = 12


def row_arguments(
    dt: ArrayLike, segment: ArrayLike, joint: ArrayLike, order: ArrayLike
) -> tuple[FloatArray, IntArray, IntArray, IntArray]:
    """The arguments of a sensitivity's rows as arrays: dt (m,) [s]; segment, joint, order."""
    return (np.asarray(dt, dtype=float), np.asarray(segment, dtype=np.intp),
            np.asarray(joint, dtype=np.intp), np.asarray(order, dtype=np.intp))


def basis(tau: FloatArray, order: int, p: int) -> FloatArray:
    """Row vectors of d^order/dtau^order of tau^k, k = 0..p, at tau (R,): (R, p + 1)."""
    out = np.zeros((tau.size, p + 1))
    for k in range(order, p + 1):
        out[:, k] = math.factorial(k) / math.factorial(k - order) * tau ** (k - order)
    return out


def derivative(coef: FloatArray, order: int) -> FloatArray:
    """Power coefficients (R, p + 1 - order) of the order-th tau-derivative."""
    p = coef.shape[1] - 1
    if order > p:
        return np.zeros((coef.shape[0], 1))
    k = np.arange(order, p + 1)
    fall = np.array([math.factorial(i) / math.factorial(i - order) for i in k])
    return coef[:, order:] * fall


def horner(coef: FloatArray, tau: FloatArray) -> FloatArray:
    """sum_k coef[:, k] tau^k for tau (R, S): (R, S)."""
    val = np.repeat(coef[:, -1:], tau.shape[1], axis=1)
    for k in range(coef.shape[1] - 2, -1, -1):
        val *= tau
        val += coef[:, k : k + 1]
    return val


def _newton(f1: FloatArray, f2: FloatArray, tau: FloatArray, steps: int) -> FloatArray:
    """Newton steps on f1 = 0 from tau (R, S), clipped to [0, 1]."""
    for _ in range(steps):
        with np.errstate(divide="ignore", invalid="ignore"):
            step = horner(f1, tau) / horner(f2, tau)
        step[~np.isfinite(step)] = 0.0
        tau = np.clip(tau - step, 0.0, 1.0)
    return tau


def maximiser(coef: FloatArray, order: int) -> FloatArray:
    """Tau in [0, 1] (R,) maximising |d^order/dtau^order poly| for coefficients (R, p + 1).

    Newton on the next derivative from evenly spaced starts (each converges to a nearby
    critical point or is clipped to an end), then the best of those points and the ends.
    """
    f0, f1, f2 = (derivative(coef, order + i) for i in range(3))
    tau = np.tile(np.linspace(0.0, 1.0, NEWTON_STARTS), (coef.shape[0], 1))
    if order < coef.shape[1] - 1:
        tau = _newton(f1, f2, tau, NEWTON_STEPS)
    tau = np.concatenate([tau, np.zeros_like(tau[:, :1]), np.ones_like(tau[:, :1])], axis=1)
    val = np.abs(horner(f0, tau))
    return tau[np.arange(tau.shape[0]), np.argmax(val, axis=1)]


def refined(coef: FloatArray, order: int, tau: FloatArray) -> FloatArray:
    """Interior tau (R,) moved by Newton on the next derivative; ends stay ends."""
    if order >= coef.shape[1] - 1:
        return tau
    f1, f2 = (derivative(coef, order + i) for i in (1, 2))
    inner = (tau > 0.0) & (tau < 1.0)
    t = _newton(f1, f2, tau[:, None].copy(), 3)
    return np.where(inner, t[:, 0], tau)


def local_maxima(coef: FloatArray, order: int) -> tuple[IntArray, FloatArray, FloatArray]:
    """Every local maximum of |d^order/dtau^order poly| on [0, 1], both ends included.

    Returns:
        row (K,) of each maximum, its tau (K,) and the signed value there (K,) (in tau's
        units: divide by dt^order for time).
    """
    rows = coef.shape[0]
    f0, f1, f2 = (derivative(coef, order + i) for i in range(3))
    tau = np.tile(np.linspace(0.0, 1.0, NEWTON_STARTS), (rows, 1))
    if order < coef.shape[1] - 1:
        tau = _newton(f1, f2, tau, NEWTON_STEPS)
        v0, v1, v2 = (horner(f, tau) for f in (f0, f1, f2))
        scale = np.abs(f1).sum(axis=1, keepdims=True)
        # Interior local maxima of |f|: f' = 0 (converged) and f f'' < 0.
        keep = (tau > 0.0) & (tau < 1.0) & (np.abs(v1) <= 1e-9 * scale) & (v0 * v2 < 0)
    else:
        keep = np.zeros(tau.shape, dtype=bool)
    tau = np.where(keep, tau, -1.0)
    tau = np.concatenate([tau, np.zeros((rows, 1)), np.ones((rows, 1))], axis=1)
    tau.sort(axis=1)
    # Distinct points only (several starts converge to the same root).
    dup = np.zeros(tau.shape, dtype=bool)
    dup[:, 1:] = np.diff(tau, axis=1) <= 1e-9
    rr, kk = np.nonzero((tau >= 0.0) & ~dup)
    t = tau[rr, kk]
    return rr, t, horner(f0[rr], t[:, None])[:, 0]
