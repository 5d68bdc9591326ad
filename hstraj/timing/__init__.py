"""The timing problem: limits and boundary conditions, the objective and its constraints.

Modules: :mod:`~hstraj.timing.limits` (`Limits`, `Boundary`), :mod:`~hstraj.timing.problem`
(`TimingProblem`: objective, per-segment ratios, Eq. (14) bounds).
"""
