"""What every optimizer of hstraj shares: the stop status, the convergence history, bounds.

The optimizers (:mod:`~hstraj.optimize.harmony`, :mod:`~hstraj.optimize.sqp`,
:mod:`~hstraj.optimize.tsqp`) are generic: they minimise a function over bounds and know
nothing of robots. Their results are `scipy.optimize.OptimizeResult` objects whose ``status``
is a :class:`Status` and which carry a :class:`History`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from enum import IntEnum
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import OptimizeResult

from hstraj.errors import PlanningError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


class Status(IntEnum):
    """Why a run stopped (``OptimizeResult.status``), for every optimizer."""

    CONVERGED = 0  # HS: best and worst harmonies met (Step 6); SQP: SLSQP converged
    STOP_BELOW = 1  # the best objective dropped below ``stop_below``
    MAX_EVALS = 2  # the evaluation budget is used up
    MAX_ITER = 3  # the iteration budget is used up
    CALLBACK = 4  # the callback raised StopIteration
    FAILED = 5  # the method gave up (SQP only: scipy failure, non-finite values)


@dataclass(frozen=True)
class History:
    """Convergence history, one entry per improvement of the best value (and one at the end).

    Attributes:
        evaluations: model evaluations used when the entry was recorded (k,).
        best: best objective value found so far (k,) (+inf until a finite one is found).
        wall_time: seconds since the start of the run (k,) [s].
    """

    evaluations: IntArray
    best: FloatArray
    wall_time: FloatArray

    def __post_init__(self) -> None:
        arrays = {}
        for name, dtype in (("evaluations", np.int64), ("best", float), ("wall_time", float)):
            arr = np.array(getattr(self, name), dtype=dtype).reshape(-1)
            arr.setflags(write=False)
            arrays[name] = arr
            object.__setattr__(self, name, arr)
        if len({a.shape for a in arrays.values()}) != 1:
            raise PlanningError(
                "History arrays must have one length; got "
                + ", ".join(f"{k} {v.shape}" for k, v in arrays.items())
            )

    def __len__(self) -> int:
        return int(self.best.shape[0])


class HistoryRecorder:
    """Collects `History` entries during a run (used by every optimizer)."""

    def __init__(self) -> None:
        self.start = time.perf_counter()
        self._evals: list[int] = []
        self._best: list[float] = []
        self._time: list[float] = []

    def record(self, evaluations: int, best: float) -> None:
        """Append one entry stamped with the time since the recorder was made."""
        self._evals.append(int(evaluations))
        self._best.append(float(best))
        self._time.append(time.perf_counter() - self.start)

    def elapsed(self) -> float:
        """Seconds since the recorder was made [s]."""
        return time.perf_counter() - self.start

    def history(self) -> History:
        """The entries recorded so far."""
        return History(np.array(self._evals), np.array(self._best), np.array(self._time))


class StopRun(Exception):
    """Ends an optimizer run from inside a function it calls: budget, stop_below, callback.

    Raised by `Tracker` inside the objective or constraint functions an optimizer (SLSQP)
    calls, caught around the optimizer call; its status and message go into the result.
    """

    def __init__(self, status: Status, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.message = message


class Tracker:
    """Counts model evaluations, keeps the best feasible point and the convergence history.

    The bookkeeping every optimizer that drives scipy shares (`hstraj.optimize.sqp`,
    `hstraj.optimize.tsqp`); they subclass it with what they evaluate.

    Args:
        max_evals: budget of model evaluations (None: no limit).
        stop_below: stop once a feasible value below this is found (None: never).
    """

    def __init__(self, max_evals: float | None, stop_below: float | None) -> None:
        self.max_evals = math.inf if max_evals is None else max_evals
        self.stop_below = -math.inf if stop_below is None else float(stop_below)
        self.nfev = 0
        self.best_x: FloatArray | None = None
        self.best_f = math.inf
        self.recorder = HistoryRecorder()

    def spend(self, count: int = 1) -> None:
        """Count ``count`` evaluations; `StopRun` (MAX_EVALS) if they exceed the budget."""
        if self.nfev + count > self.max_evals:
            raise StopRun(Status.MAX_EVALS, f"evaluation budget max_evals={self.max_evals} used up")
        self.nfev += count

    def improve(self, x: FloatArray, f: float) -> bool:
        """Keep (x, f) if f beats the best feasible value; `StopRun` if f < stop_below.

        Returns:
            Whether it was an improvement.
        """
        if not f < self.best_f:
            return False
        self.best_x, self.best_f = x, float(f)
        self.recorder.record(self.nfev, self.best_f)
        if self.best_f < self.stop_below:
            raise StopRun(
                Status.STOP_BELOW,
                f"best value {self.best_f:.6g} below stop_below={self.stop_below}",
            )
        return True

    @staticmethod
    def notify(callback: Callable[[OptimizeResult], object] | None, result: OptimizeResult) -> None:
        """Call the user's callback; its `StopIteration` becomes `StopRun` (CALLBACK)."""
        if callback is None:
            return
        try:
            callback(result)
        except StopIteration:
            raise StopRun(Status.CALLBACK, "stopped by the callback") from None

    def history(self) -> History:
        """The history recorded so far."""
        return self.recorder.history()


def _check_int(value: object, name: str, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise PlanningError(f"{name} must be an integer >= {minimum}, got {value!r}")


def _check_real(value: object, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise PlanningError(f"{name} must be a real number, got {value!r}")
    return float(value)


def _check_rate(value: object, name: str) -> None:
    v = _check_real(value, name)
    if not 0.0 <= v <= 1.0:
        raise PlanningError(f"{name} must lie in [0, 1], got {value!r}")


def _check_positive(value: object, name: str) -> None:
    v = _check_real(value, name)
    if not (math.isfinite(v) and v > 0.0):
        raise PlanningError(f"{name} must be a finite number > 0, got {value!r}")


def parse_bounds(bounds: Any, *, finite: bool = True) -> tuple[FloatArray, FloatArray]:
    """Lower and upper bounds from a (k, 2) array, k (low, high) pairs or a scipy `Bounds`.

    Args:
        bounds: the box.
        finite: require finite bounds (harmony search samples the box).

    Returns:
        lower, upper (k,) arrays.

    Raises:
        PlanningError: bad shape, NaN, lower > upper, or infinite when finite is True.
    """
    if hasattr(bounds, "lb") and hasattr(bounds, "ub"):
        lo, hi = np.broadcast_arrays(
            np.asarray(bounds.lb, dtype=float), np.asarray(bounds.ub, dtype=float)
        )
        arr = np.column_stack([lo.reshape(-1), hi.reshape(-1)])
    else:
        try:
            arr = np.array(bounds, dtype=float)
        except (TypeError, ValueError) as exc:
            raise PlanningError(f"bounds must be k (lower, upper) pairs: {exc}") from None
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 1:
        raise PlanningError(
            f"bounds must have shape (k, 2) with k >= 1 (one (lower, upper) pair per "
            f"variable), got {arr.shape}"
        )
    lo, hi = arr[:, 0].copy(), arr[:, 1].copy()
    if np.isnan(arr).any():
        raise PlanningError("bounds hold NaN")
    if finite and not np.isfinite(arr).all():
        bad = [int(i) for i in np.flatnonzero(~np.isfinite(arr).all(axis=1))]
        raise PlanningError(
            f"harmony search needs finite bounds; variables {bad} have infinite ones"
        )
    if np.any(lo > hi):
        bad = [int(i) for i in np.flatnonzero(lo > hi)]
        raise PlanningError(f"lower bound exceeds upper bound for variables {bad}")
    return lo, hi
