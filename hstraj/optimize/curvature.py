"""Second-order steps for tsqp's sparse path: a banded Lagrangian Hessian and an equality QP.

The trust-region linear program of `hstraj.optimize.tsqp` finds which limits are active,
but at an optimum where some intervals touch no limit of their own segment (about a third
on long random paths) it cannot place those intervals: nothing linear pins them, only the
curvature of their neighbours' peaks does, so the LP steps bounce between trust-region
faces and converge linearly. On the LP's active set, a Newton step of the equality
constrained problem (Nocedal & Wright, Numerical Optimization, 2nd ed., Sec. 18.1,
Eq. (18.9)),

    [ H   J_A^T ] [ d  ]   [ -1        ]
    [ J_A   0   ] [ mu ] = [ 1 - rho_A ],      H = sum_i lambda_i Hess rho_i,

places them in a few iterations (the sequential linear-quadratic programming of Byrd,
Gould, Nocedal and Waltz, 2004: an LP for the active set, an equality QP for the step).

The Hessian is banded in effect: rho_i depends strongly only on intervals near segment i
(the spline's influence decays geometrically), so H is built from finite differences of the
exact gradient ``J(x)^T lambda`` along a few grouped directions (interval k in group
``k mod G``; Curtis, Powell and Reid's grouping, applied to the gradient), O(m) each.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.linalg
import scipy.sparse
import scipy.sparse.linalg
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

#: Directions of the grouped finite differences: entries up to GROUPS // 2 intervals off
#: the diagonal are kept (they decay like 0.43^k for the quintic, 0.27^k for the cubic).
GROUPS = 7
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


class EqualityQP:
    """Minimiser d (m,) of ``sum(d) + d^T H d / 2`` with ``J d = rhs`` and fixed entries.

    The KKT matrix is factorised once (sparse LU); `step` solves for any right-hand side,
    so a second-order correction costs one more solve.

    Args:
        hess: H (m, m), sparse and symmetric; the KKT matrix must be non-singular (H need
            not be definite: the caller judges the step by its merit).
        jac: Jacobian of the active rows (p, m), p + (fixed intervals) <= m.
        fixed: intervals held at a bound (q,).

    Raises:
        ValueError: more constraints than intervals, or a singular system (dependent rows).
    """

    def __init__(
        self, hess: scipy.sparse.csc_matrix, jac: scipy.sparse.csr_matrix, fixed: IntArray
    ) -> None:
        m = self.m = hess.shape[1]
        p, q = jac.shape[0], fixed.size
        if p + q > m:
            raise ValueError(f"{p + q} equality constraints for {m} unknowns")
        e = scipy.sparse.csr_matrix((np.ones(q), (np.arange(q), fixed)), shape=(q, m))
        cons = scipy.sparse.vstack([jac, e]).tocsc()
        self.kkt = scipy.sparse.bmat([[hess, cons.T], [cons, None]],
                                     format="csc")
        try:
            with np.errstate(all="ignore"):
                self.lu = scipy.sparse.linalg.splu(self.kkt, permc_spec="MMD_AT_PLUS_A")
        except RuntimeError as err:  # "Factor is exactly singular"
            raise ValueError(str(err)) from err

    def step(self, rhs: FloatArray, fixed_step: FloatArray, gradient: float = 1.0
             ) -> FloatArray | None:
        """The step d (m,) for the rows' required change rhs (p,) and the fixed steps (q,).

        ``gradient`` is the objective's slope (1 for ``sum(d)``, 0 for a correction that
        only restores the constraints). None if the solve is inaccurate (near singular).
        """
        b = np.concatenate([np.full(self.m, -gradient), rhs, fixed_step])
        with np.errstate(all="ignore"):
            sol = self.lu.solve(b)
        if not np.all(np.isfinite(sol)) or np.max(np.abs(self.kkt @ sol - b)) > 1e-6 * (
            1.0 + np.max(np.abs(b))
        ):
            return None
        return np.asarray(sol[: self.m])


#: Line search along the arc x + a d + a^2 c (one batch of candidates for the caller).
ARC = (1.0, 0.5, 0.25)
#: Rounds of holding the components of the step that leave the radius.
_ROUNDS = 3


def newton_candidates(
    hess: scipy.sparse.csc_matrix, jac: scipy.sparse.csr_matrix, rhs: FloatArray,
    ratios: Callable[[FloatArray], FloatArray], x: FloatArray, fixed: IntArray,
    target: FloatArray, fallback: FloatArray, radius: float,
) -> list[FloatArray]:
    """Newton steps of the equality QP, corrected and shortened, for a merit to choose from.

    The plain step d, then ``a d + a^2 c`` for a in `ARC`, where the second-order correction
    c (Nocedal & Wright, Eq. (18.51)) moves the Newton point back onto the active limits,
    ``J c = 1 - rho(x + d)``: without it the exact merit rejects the Newton step near the
    optimum (the Maratos effect, as measured), and the shorter arcs still gain where the
    rows are far from linear. Newton's step is unbounded where the curvature is small:
    components beyond ``radius x`` are held at the fallback step (the LP's, which respects
    every linearised row) and the rest solved again, a few rounds.

    Args:
        hess: Lagrangian Hessian (m, m), sparse.
        jac: Jacobian of the active rows (p, m).
        rhs: their required change (p,), ``1 - rho(x)``.
        ratios: rho of the active rows at a point (m,) -> (p,).
        x: the point (m,) [s].
        fixed: intervals held at a bound (q,).
        target: their steps (q,) [s].
        fallback: a step (m,) [s] whose components the held ones take.
        radius: largest step relative to each interval.

    Returns:
        Candidate steps (m,) [s], none when the system is singular.
    """
    bounds = radius * x
    qp, d, n_fixed = None, None, 0
    for _ in range(_ROUNDS):
        try:
            trial = EqualityQP(hess, jac, fixed)
        except ValueError:
            break
        step = trial.step(rhs, target)
        if step is None:
            break
        qp, d, n_fixed = trial, step, fixed.size
        over = np.flatnonzero(np.abs(d) > bounds * (1 + 1e-12))
        if over.size == 0:
            break
        fixed = np.concatenate([fixed, over])
        target = np.concatenate([target, fallback[over]])
    if qp is None or d is None:
        return []
    d = np.clip(d, -bounds, bounds)
    c = qp.step(1.0 - ratios(x + d), np.zeros(n_fixed), gradient=0.0)
    c = np.zeros_like(d) if c is None else c
    return [d] + [a * d + a * a * c for a in ARC]
