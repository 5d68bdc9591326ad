"""Sequential quadratic programming: SLSQP with the result shape of `hstraj.optimize.harmony`.

`scipy.optimize.minimize(method="SLSQP")` behind the same result, history and budget rules as
the harmony search.

The paper (Sec. 5) compares its new HS with SQP started from {2.0, 2.0, ...}; that start is
the caller's choice (the planner passes it), nothing here knows of timing problems.

Evaluation counting: ``nfun`` counts calls of ``func`` (finite-difference gradient points
included), ``ncon`` counts calls of ``constraints`` (SLSQP calls it once at the start to size
the problem, at every trial point and, without an analytic Jacobian, k + 1 times per
finite-difference Jacobian); each is one evaluation of the underlying model, and
``nfev = nfun + ncon`` is what ``max_evals`` bounds. Calls of ``jac`` are counted apart
(``njev``) and are free, as an analytic gradient of a cheap objective is.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import OptimizeResult, minimize

from hstraj.errors import PlanningError
from hstraj.optimize.base import Status, StopRun, Tracker, parse_bounds

FloatArray = NDArray[np.float64]

# Evaluated points remembered to pair f(x) with g(x) evaluated in separate calls.
_CACHE_SIZE = 256


@dataclass(frozen=True)
class SQPOptions:
    """Parameters of the SLSQP run.

    Attributes:
        ftol: SLSQP's precision goal on the objective (scipy's ``ftol``).
        maxiter: maximum number of SLSQP iterations.
        eps: finite-difference step of gradients and constraint Jacobians.
        feasibility_tol: a point is feasible when every constraint g_i(x) >= -feasibility_tol.
    """

    ftol: float = 1e-9
    maxiter: int = 500
    eps: float = 1.4901161193847656e-08
    feasibility_tol: float = 1e-9

    def __post_init__(self) -> None:
        for name in ("ftol", "eps"):
            v = getattr(self, name)
            if (
                isinstance(v, bool)
                or not isinstance(v, (int, float))
                or not (math.isfinite(v) and v > 0)
            ):
                raise PlanningError(f"{name} must be a finite number > 0, got {v!r}")
        tol = self.feasibility_tol
        if (
            isinstance(tol, bool)
            or not isinstance(tol, (int, float))
            or not (math.isfinite(tol) and tol >= 0)
        ):
            raise PlanningError(f"feasibility_tol must be a finite number >= 0, got {tol!r}")
        if isinstance(self.maxiter, bool) or not isinstance(self.maxiter, int) or self.maxiter < 1:
            raise PlanningError(f"maxiter must be an integer >= 1, got {self.maxiter!r}")


class _UserError(Exception):
    """Carries an exception raised by the caller's code through scipy unchanged."""

    def __init__(self, error: BaseException) -> None:
        super().__init__(str(error))
        self.error = error


class _Tracker(Tracker):
    """The caller's functions, counted, cached by x, and the best feasible point seen."""

    def __init__(
        self,
        func: Callable[[FloatArray], float],
        constraints: Callable[[FloatArray], ArrayLike] | None,
        jac: Callable[[FloatArray], ArrayLike] | None,
        lo: FloatArray,
        hi: FloatArray,
        max_evals: float,
        stop_below: float,
        tol: float,
    ) -> None:
        super().__init__(max_evals, stop_below)
        self.func, self.constraints, self.jac = func, constraints, jac
        self.lo, self.hi, self.tol = lo, hi, tol
        self.nfun = self.ncon = self.njev = 0
        self.cache: OrderedDict[bytes, list[Any]] = OrderedDict()
        self.best_cv = math.inf

    def _entry(self, x: FloatArray) -> list[Any]:
        key = x.tobytes()
        entry = self.cache.get(key)
        if entry is None:
            entry = self.cache[key] = [None, None]
            if len(self.cache) > _CACHE_SIZE:
                self.cache.popitem(last=False)
        return entry

    def _consider(self, x: FloatArray, entry: list[Any]) -> None:
        f, g = entry
        if f is None or (self.constraints is not None and g is None):
            return
        cv = 0.0 if g is None or g.size == 0 else max(0.0, -float(g.min()))
        cv = max(
            cv, float(np.max(self.lo - x, initial=0.0)), float(np.max(x - self.hi, initial=0.0))
        )
        if cv <= self.tol and f < self.best_f:
            self.best_cv = cv
            self.improve(x.copy(), f)

    def fun(self, x: FloatArray) -> float:
        self.spend()
        self.nfun += 1
        try:
            value = self.func(x)
        except Exception as exc:  # the caller's own error: passed through unchanged
            raise _UserError(exc) from None
        if np.size(value) != 1:
            raise _UserError(
                PlanningError(f"func must return one number, got shape {np.shape(value)}")
            )
        f = float(np.asarray(value, dtype=float).reshape(-1)[0])
        if not math.isfinite(f):
            raise StopRun(
                Status.FAILED, f"func returned {f} at x={x.tolist()}; SLSQP needs finite values"
            )
        entry = self._entry(x)
        entry[0] = f
        self._consider(x, entry)
        return f

    def con(self, x: FloatArray) -> FloatArray:
        self.spend()
        self.ncon += 1
        try:
            g = np.array(self.constraints(x), dtype=float)  # type: ignore[misc]
        except Exception as exc:
            raise _UserError(exc) from None
        if g.ndim > 1:
            raise _UserError(
                PlanningError(f"constraints must return a 1-D array (c,), got shape {g.shape}")
            )
        g = g.reshape(-1)
        if np.isnan(g).any():
            raise StopRun(Status.FAILED, f"constraints returned NaN at x={x.tolist()}")
        entry = self._entry(x)
        entry[1] = g
        self._consider(x, entry)
        return g

    def grad(self, x: FloatArray) -> FloatArray:
        self.njev += 1
        try:
            d = np.array(self.jac(x), dtype=float).reshape(-1)  # type: ignore[misc]
        except Exception as exc:
            raise _UserError(exc) from None
        if d.shape != x.shape:
            raise _UserError(PlanningError(f"jac must return shape {x.shape}, got {d.shape}"))
        if not np.isfinite(d).all():
            raise StopRun(Status.FAILED, f"jac returned a non-finite gradient at x={x.tolist()}")
        return d


def _checked_arguments(
    x0: ArrayLike,
    bounds: Any,
    max_evals: int | None,
    stop_below: float | None,
    options: SQPOptions | None,
    functions: dict[str, Any],
) -> tuple[SQPOptions, FloatArray, FloatArray, FloatArray]:
    """The arguments of `sqp` checked: options, lower and upper bounds (k,), start (k,)."""
    opts = SQPOptions() if options is None else options
    if not isinstance(opts, SQPOptions):
        raise PlanningError(f"options must be SQPOptions, got {type(opts).__name__}")
    lo, hi = parse_bounds(bounds, finite=False)
    k = lo.shape[0]
    x_start = np.array(x0, dtype=float)
    if x_start.shape != (k,):
        raise PlanningError(f"x0 must have shape ({k},) to match the bounds, got {x_start.shape}")
    if not np.isfinite(x_start).all():
        raise PlanningError("x0 holds NaN or inf")
    outside = np.flatnonzero((x_start < lo) | (x_start > hi))
    if outside.size:
        raise PlanningError(
            f"x0 lies outside the bounds in variables {[int(i) for i in outside]}; "
            "clip it into the bounds"
        )
    if max_evals is not None and (
        isinstance(max_evals, bool) or not isinstance(max_evals, (int, np.integer)) or max_evals < 1
    ):
        raise PlanningError(f"max_evals must be a positive integer or None, got {max_evals!r}")
    if stop_below is not None and (isinstance(stop_below, bool) or math.isnan(float(stop_below))):
        raise PlanningError(f"stop_below must be a number or None, got {stop_below!r}")
    for name, fn in functions.items():
        if fn is not None and not callable(fn):
            raise PlanningError(f"{name} must be callable")
    return opts, lo, hi, x_start


def _result(
    tr: _Tracker, status: Status, message: str, nit: int, last_x: FloatArray
) -> OptimizeResult:
    """The `OptimizeResult` of a run: the best feasible point, else SLSQP's last iterate."""
    lo, hi, constraints = tr.lo, tr.hi, tr.constraints
    if tr.best_x is not None:
        x, fun, cv, success = tr.best_x, tr.best_f, tr.best_cv, True
    else:
        x, success = np.clip(last_x, lo, hi), False
        entry = tr.cache.get(x.tobytes(), [None, None])
        fun = float(entry[0]) if entry[0] is not None else math.inf
        g = entry[1]
        cv = (
            math.inf
            if (constraints is not None and g is None)
            else (0.0 if g is None or g.size == 0 else max(0.0, -float(g.min())))
        )
        message = f"no feasible point found; {message}"
    tr.recorder.record(tr.nfev, tr.best_f)
    return OptimizeResult(
        x=np.array(x, dtype=float),
        fun=float(fun),
        success=success,
        status=status,
        message=message,
        nfev=tr.nfev,
        nfun=tr.nfun,
        ncon=tr.ncon,
        njev=tr.njev,
        nit=nit,
        maxcv=float(cv),
        history=tr.recorder.history(),
        wall_time=tr.recorder.elapsed(),
    )


def sqp(
    func: Callable[[FloatArray], float],
    x0: ArrayLike,
    bounds: Any,
    *,
    constraints: Callable[[FloatArray], ArrayLike] | None = None,
    jac: Callable[[FloatArray], ArrayLike] | None = None,
    max_evals: int | None = None,
    stop_below: float | None = None,
    callback: Callable[[OptimizeResult], object] | None = None,
    options: SQPOptions | None = None,
) -> OptimizeResult:
    """Minimise func(x) subject to constraints(x) >= 0 and bounds by SLSQP.

    Args:
        func: objective f(x (k,)) -> float; must be finite where SLSQP looks.
        x0: start point (k,), inside the bounds.
        bounds: (k, 2) array, k (lower, upper) pairs or `scipy.optimize.Bounds`; may be
            infinite.
        constraints: g(x (k,)) -> (c,); x is feasible when every g_i(x) >= 0.
        jac: gradient of func, (k,) -> (k,); None for finite differences.
        max_evals: budget of model evaluations ``nfun + ncon`` (None: no limit).
        stop_below: stop as soon as a feasible point with f < stop_below is evaluated.
        callback: called after every SLSQP iteration with an `OptimizeResult` (x, fun, nit,
            nfev); raising `StopIteration` ends the run.
        options: `SQPOptions`.

    Returns:
        `OptimizeResult` with x (k,), fun, success (a finite, feasible point was found),
        status (`hstraj.optimize.base.Status`), message, nfev, nfun, ncon, njev, nit, maxcv
        (largest constraint violation of x), history (`hstraj.optimize.base.History`),
        wall_time [s]. x is the best feasible point evaluated; if none was, the last SLSQP
        iterate with success False.
        Scipy errors become ``status=FAILED``; errors raised by the caller's functions pass
        through unchanged.

    Raises:
        PlanningError: bad x0, bounds, options, max_evals or stop_below.
    """
    opts, lo, hi, x_start = _checked_arguments(
        x0, bounds, max_evals, stop_below, options,
        {"func": func, "constraints": constraints, "jac": jac, "callback": callback},
    )
    tr = _Tracker(
        func,
        constraints,
        jac,
        lo,
        hi,
        math.inf if max_evals is None else int(max_evals),
        -math.inf if stop_below is None else float(stop_below),
        opts.feasibility_tol,
    )
    nit = 0
    last_x = x_start.copy()

    def on_iteration(intermediate_result: OptimizeResult) -> None:
        nonlocal nit, last_x
        nit += 1
        last_x = np.array(intermediate_result.x, dtype=float)
        result = OptimizeResult(
            x=last_x.copy(), fun=float(intermediate_result.fun), nit=nit, nfev=tr.nfev
        )
        try:
            tr.notify(callback, result)
        except StopRun:
            raise
        except Exception as exc:
            raise _UserError(exc) from None

    cons = () if constraints is None else ({"type": "ineq", "fun": tr.con},)
    scipy_bounds = [
        (None if math.isinf(a) else float(a), None if math.isinf(b) else float(b))
        for a, b in zip(lo, hi, strict=True)
    ]
    try:
        res = minimize(
            tr.fun,
            x_start,
            method="SLSQP",
            jac=tr.grad if jac is not None else None,
            bounds=scipy_bounds,
            constraints=cons,
            callback=on_iteration,
            options={"ftol": opts.ftol, "maxiter": opts.maxiter, "eps": opts.eps},
        )
    except StopRun as stop:
        status, message = stop.status, stop.message
    except _UserError as err:
        raise err.error from None
    except Exception as exc:  # scipy's own failure: a status, not a leak
        status, message = Status.FAILED, f"SLSQP failed: {type(exc).__name__}: {exc}"
    else:
        nit = int(res.nit)
        last_x = np.array(res.x, dtype=float)
        sm = f"SLSQP: {res.message}"
        if res.success:
            status, message = Status.CONVERGED, sm
        elif res.status == 9:
            status, message = Status.MAX_ITER, sm
        else:
            status, message = Status.FAILED, sm

    return _result(tr, status, message, nit, last_x)


__all__ = ["SQPOptions", "sqp"]
