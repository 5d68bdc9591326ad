"""Tests of hstraj.spline.compiled: the two versions of run_cubic and which one a plan compiles.

`run_cubic` compiles one version per solve (the paper's cubic, the end-knot cubic), and
peaks of given coefficients run on whichever the process has (compiled on first use,
``HSTRAJ_KERNELS=jit``: the prebuilt module has both, `tests/test_aot.py`). References: the other
version on the same coefficients (no solve runs, so they must agree bit for bit), numpy's
polynomials for the peaks themselves, and the version list of a fresh interpreter.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
from numpy.polynomial import Polynomial

from hstraj.spline import compiled

ROOT = Path(__file__).resolve().parents[1]


def _given_peaks(cp: np.ndarray, h: np.ndarray, scratch: tuple) -> np.ndarray:
    """Peaks (5, B, n) of cubic coefficients cp (4, n, B, K) with one version's scratch."""
    _, n, bsz, _ = cp.shape
    out = np.empty((5, bsz, n))
    status = np.empty(bsz, dtype=np.int64)
    compiled.run_cubic(0, compiled._NO_Q, compiled._NO_Q, True, h, cp, True, compiled._NO_ENDS,
                       compiled._NO_ENDS, False, True, out, compiled._NO_SEGMENTS, False, status,
                       np.empty(bsz), h, *scratch)
    return out


def test_both_cubic_versions_peak_given_coefficients_alike(rng: np.random.Generator) -> None:
    n, bsz, kk = 3, 4, 7
    cp = rng.normal(size=(4, n, bsz, kk))
    h = rng.uniform(0.1, 2.0, (bsz, kk))
    paper = _given_peaks(cp, h, (compiled._NO_DIAG, None))
    endknot = _given_peaks(cp, h, (None, compiled._NO_WORK))
    np.testing.assert_array_equal(paper, endknot)
    # and against numpy: |velocity| maximum of joint 0, candidate 0, piece by piece (the
    # pieces do not join: random coefficients), at the ends and the acceleration's root
    best = 0.0
    for i in range(kk):
        vel = Polynomial(cp[:, 0, 0, i]).deriv() / h[0, i]
        ts = np.concatenate(([0.0, 1.0], vel.deriv().roots().real))
        best = max(best, float(np.abs(vel(np.clip(ts, 0.0, 1.0))).max()))
    np.testing.assert_allclose(paper[2, 0, 0], best, rtol=1e-12)


PROBE = """
import json, sys
import numpy as np
from hstraj.spline import compiled
from hstraj.spline.piecewise import interpolate
q = np.array([[0.0, 1.0], [0.5, -0.2], [1.2, 0.3], [0.4, 0.9]])
dt = np.array([0.6, 0.9, 0.7])
traj = interpolate(q, dt, degree=3, extra_knots=sys.argv[1] == "endknot")
traj.peaks()  # given coefficients, after the solve
print(json.dumps([str(sig[-2]) for sig in compiled.jit_entry_points()[1].signatures]))
"""


def _versions(tmp_path: Path, form: str) -> list[str]:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / form), HSTRAJ_KERNELS="jit",
               PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.run([sys.executable, "-c", PROBE, form], env=env, capture_output=True,
                          text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    out: list[str] = json.loads(proc.stdout.strip().splitlines()[-1])
    return out


def test_a_cubic_solve_and_its_peaks_compile_one_version(tmp_path: Path) -> None:
    assert _versions(tmp_path, "paper") == ["array(float64, 2d, C)"]
    assert _versions(tmp_path, "endknot") == ["none"]
