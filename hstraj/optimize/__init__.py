"""Generic optimizers over bounds, knowing nothing of robots.

Modules: :mod:`~hstraj.optimize.base` (`Status`, `History`, bounds), :mod:`~hstraj.optimize.harmony`
(HS, IHS, NHS), :mod:`~hstraj.optimize.sqp` (SLSQP wrapper), :mod:`~hstraj.optimize.tsqp`
(hstraj's time-scaled SQP on a timing problem).
"""
