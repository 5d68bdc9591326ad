"""Joint splines through via points: Hermite solve, peak kernels, evaluator, B-spline form.

Modules: :mod:`~hstraj.spline.hermite` (the Hermite-form solve and input checks),
:mod:`~hstraj.spline.kernels` (exact peaks of one polynomial segment),
:mod:`~hstraj.spline.compiled` (solve and peaks of a batch of candidates in one compiled call),
:mod:`~hstraj.spline.jit` (numba's set-up: the cache folder, the decorator),
:mod:`~hstraj.spline.peaks` (`Peaks`, `PeakBatch`, peak ratios, time scaling),
:mod:`~hstraj.spline.evaluator` (`PeakEvaluator`, the optimizers' inner loop),
:mod:`~hstraj.spline.piecewise` (`PiecewisePolynomial`, `interpolate`: the one trajectory form
that the verdict checks and `Trajectory` evaluates and exports),
:mod:`~hstraj.spline.bspline` (the paper's B-spline form: `JointSpline`, `interpolate_bspline`).
"""
