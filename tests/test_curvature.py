"""Tests of the banded Lagrangian Hessian of tsqp's sparse SQP (hstraj.optimize.curvature)."""

from __future__ import annotations

import numpy as np

from hstraj.optimize.curvature import band_to_sparse, banded_hessian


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
