"""The banded Lagrangian Hessian of tsqp's sparse SQP (`hstraj.optimize.sparse_sqp`).

A sequential linear program finds which limits are active, but at an optimum where some
intervals touch no limit of their own segment (about a third on long random paths) it cannot
place those intervals: nothing linear pins them, only the curvature of their neighbours'
peaks does. The SQP's quadratic model carries that curvature, the Hessian of the
Lagrangian ``sum_i lambda_i rho_i`` (Nocedal & Wright, Numerical Optimization, 2nd ed.,
Sec. 18.1).

The Hessian is banded in effect: rho_i depends strongly only on intervals near segment i
(the spline's influence decays geometrically), so H is built from finite differences of the
exact gradient ``J(x)^T lambda`` along a few grouped directions (interval k in group
``k mod G``; Curtis, Powell and Reid's grouping, applied to the gradient), O(m) each.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.sparse
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

#: Directions of the grouped finite differences: entries up to GROUPS // 2 intervals off
#: the diagonal are kept (they decay like 0.43^k for the quintic, 0.27^k for the cubic).
#: 7 (half bandwidth 3) took 123 iterations of tsqp's sparse SQP instead of 31 on a 1000
#: via-point path: the entries left out and the grouping's error spoil the model.
GROUPS = 11
#: Relative step of those finite differences (the gradients are exact to about 1e-10).
_REL_STEP = 1e-6


def banded_hessian(
    gradient: Callable[[FloatArray], FloatArray], x: FloatArray, g0: FloatArray,
    groups: int = GROUPS,
) -> scipy.sparse.csc_matrix:
    """Banded Hessian of a function from forward differences of its gradient.

    Args:
        gradient: the exact gradient (m,) at intervals (m,) [s].
        x: the point (m,) [s].
        g0: gradient at x (m,).
        groups: number of grouped directions; the half bandwidth is ``groups // 2``.

    Returns:
        The symmetrised Hessian (m, m), sparse with half bandwidth ``groups // 2``.
    """
    m = x.size
    w = min(groups // 2, m - 1)
    groups = min(groups, m)
    h = _REL_STEP * x
    full = np.zeros((2 * w + 1, m))  # full[w + o, k] = H[k + o, k] estimated from column k
    idx = np.arange(m)
    for s in range(groups):
        cols = idx[s::groups]
        step = np.zeros(m)
        step[cols] = h[cols]
        diff = (gradient(x + step) - g0)
        # Row l belongs to the nearest column k of this group, within w.
        for o in range(-w, w + 1):
            k = cols[(cols + o >= 0) & (cols + o < m)]
            full[w + o, k] = diff[k + o] / h[k]
    ab = np.zeros((w + 1, m))
    for o in range(w + 1):
        # H[k, k + o] from column k + o (offset -o) and column k (offset +o): average.
        lower = full[w + o, : m - o]  # H[k + o, k]
        upper = full[w - o, o:]  # H[k, k + o] estimated from column k + o
        ab[w - o, o:] = 0.5 * (lower + upper)
    return band_to_sparse(ab)


def band_to_sparse(ab: FloatArray) -> scipy.sparse.csc_matrix:
    """The symmetric matrix (m, m) of an upper band storage (w + 1, m), sparse."""
    w, m = ab.shape[0] - 1, ab.shape[1]
    diags = [ab[w]] + [ab[w - o, o:] for o in range(1, w + 1)]
    offsets = list(range(w + 1))
    upper = scipy.sparse.diags(diags, offsets, shape=(m, m), format="csc")
    if w == 0:
        return upper
    strict = scipy.sparse.diags(diags[1:], offsets[1:], shape=(m, m), format="csc")
    return (upper + strict.T).tocsc()
