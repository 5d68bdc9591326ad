"""Tests of the second-order steps of tsqp's sparse path (hstraj.optimize.curvature)."""

from __future__ import annotations

import numpy as np
import scipy.sparse

from hstraj.optimize.curvature import (
    ARC,
    EqualityQP,
    band_to_sparse,
    banded_hessian,
    newton_candidates,
)


def _banded_spd(rng: np.random.Generator, m: int, w: int) -> np.ndarray:
    a = np.zeros((m, m))
    for o in range(1, w + 1):
        v = rng.uniform(-0.3, 0.3, m - o)
        a += np.diag(v, o) + np.diag(v, -o)
    return a + np.diag(rng.uniform(2.0, 3.0, m))


def test_banded_hessian_recovers_a_banded_quadratic(rng: np.random.Generator) -> None:
    """Grouped differences of the exact gradient of x^T A x / 2 + sum(1/x) give A + diag
    (2/x^3) within the band (the cubic term's error is of the step's order)."""
    m = 23
    a = _banded_spd(rng, m, 3)
    x = rng.uniform(1.0, 2.0, m)

    def gradient(y: np.ndarray) -> np.ndarray:
        return a @ y - 1.0 / y**2

    hess = banded_hessian(gradient, x, gradient(x), groups=7).toarray()
    exact = a + np.diag(2.0 / x**3)
    np.testing.assert_allclose(hess, exact, atol=1e-5)


def test_band_to_sparse_is_symmetric(rng: np.random.Generator) -> None:
    a = _banded_spd(rng, 9, 2)
    ab = np.zeros((3, 9))
    for o in range(3):
        ab[2 - o, o:] = np.diag(a, o)
    np.testing.assert_array_equal(band_to_sparse(ab).toarray(), a)


def test_equality_qp_solves_the_kkt_system(rng: np.random.Generator) -> None:
    """Against a dense solve of min sum(d) + d^T H d / 2, J d = b, d_k fixed."""
    m, p = 12, 5
    h = _banded_spd(rng, m, 2)
    jac = rng.uniform(-1, 1, (p, m)) * (rng.uniform(size=(p, m)) < 0.5)
    jac[np.arange(p), np.arange(p)] += 2.0
    b = rng.uniform(-0.1, 0.1, p)
    fixed = np.array([7, 10])
    target = np.array([0.01, -0.02])
    qp = EqualityQP(scipy.sparse.csc_matrix(h), scipy.sparse.csr_matrix(jac), fixed)
    d = qp.step(b, target)
    e = np.zeros((2, m))
    e[[0, 1], fixed] = 1.0
    cons = np.vstack([jac, e])
    kkt = np.block([[h, cons.T], [cons, np.zeros((p + 2, p + 2))]])
    ref = np.linalg.solve(kkt, np.concatenate([-np.ones(m), b, target]))[:m]
    assert d is not None
    np.testing.assert_allclose(d, ref, atol=1e-12)


def test_newton_candidates_land_on_curved_constraints(rng: np.random.Generator) -> None:
    """min sum(x) s.t. c_i / x_i + c_i / x_(i+1) = 1 (homogeneous of degree -1, like the
    ratios): the corrected Newton step restores most of what the linear step misses."""
    m = 8
    c = rng.uniform(0.29, 0.31, m - 1)

    def ratios(x: np.ndarray) -> np.ndarray:
        return c / x[:-1] + c / x[1:]

    x = np.full(m, 0.6 / 0.97)  # every ratio near 0.97
    rho = ratios(x)
    jac = scipy.sparse.csr_matrix(
        scipy.sparse.diags([-c / x[:-1] ** 2, -c / x[1:] ** 2], [0, 1], shape=(m - 1, m)))
    lam = np.full(m - 1, 0.5)

    def gradient(y: np.ndarray) -> np.ndarray:
        g = np.zeros(m)
        g[:-1] -= lam * c / y[:-1] ** 2
        g[1:] -= lam * c / y[1:] ** 2
        return g

    hess = banded_hessian(gradient, x, gradient(x))
    steps = newton_candidates(hess, jac, 1.0 - rho, ratios, x, np.zeros(0, np.intp),
                              np.zeros(0), np.zeros(m), 0.9)
    assert len(steps) == 1 + len(ARC)
    linear = np.abs(ratios(x + steps[0]) - 1.0).max()
    corrected = np.abs(ratios(x + steps[1]) - 1.0).max()
    assert corrected < 0.3 * linear
    # Components beyond the radius are held at the fallback step.
    held = newton_candidates(hess, jac, 1.0 - rho, ratios, x, np.zeros(0, np.intp),
                             np.zeros(0), np.full(m, 0.01), 0.02)
    assert np.all(np.abs(held[0]) <= 0.02 * x + 1e-15)
