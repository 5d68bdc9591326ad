"""Harmony search: the original HS, the improved HS (IHS) and the paper's new HS (NHS).

Generic bound-constrained minimisers; they know nothing of robots or splines.

- ``"hs"``: Geem et al. (2001), the paper's Steps 1-6 (Sec. 4, Eq. 11-12): memory
  consideration with rate HMCR, pitch adjustment with rate PAR and bandwidth bw, random
  selection, replace-the-worst.
- ``"ihs"``: Mahdavi et al. (2007): as HS, but PAR rises linearly from ``par_min`` to
  ``par_max`` and bw falls exponentially from ``bw_max`` to ``bw_min`` over the run,
  ``bw(t) = bw_max * exp(ln(bw_min / bw_max) * t / NI)``.
- ``"nhs"``: the paper's new HS (Sec. 4, Steps 1-7, Eq. 13-17): IHS plus, before every
  improvisation, a feasible-direction line search from the worst harmony along
  ``D = X_best - X_worst`` whose result replaces the worst harmony.

The template is ``scipy.optimize.differential_evolution(func, bounds, *, rng, callback, x0)``:
the result is a `scipy.optimize.OptimizeResult`; a callback stops a run by raising
`StopIteration`.

Budgets: ``max_iter`` is the number of improvisations NI, the clock of the IHS schedule
(Mahdavi et al.: PAR and bw of improvisation t depend on t / NI alone, see `ihs_schedule`);
``max_evals`` is a separate cap on model evaluations. NHS's line search spends evaluations
between improvisations, so the two budgets differ.

Evaluation counting: ``nfun`` counts calls of ``func`` (each row of a ``batch_func`` call
counts as one), ``ncon`` counts calls of ``feasible``; ``nfev = nfun + ncon`` is the number of
model evaluations, the quantity ``max_evals`` bounds and `History.evaluations` records (for the
timing problem both calls cost one spline evaluation; `hstraj.optimize.sqp` counts the same way).
When func's value itself says whether a point is feasible (a penalised objective: pass
``feasible_below``), feasibility is read off the value and every trial point of the line search
costs one evaluation.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import OptimizeResult

from hstraj.errors import PlanningError
from hstraj.optimize.base import HistoryRecorder, Status, _check_real, parse_bounds
from hstraj.optimize.harmony_options import HarmonyOptions, ihs_schedule, improvisation_budget

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

VARIANTS = ("hs", "ihs", "nhs")

# Random numbers are drawn for this many improvisations at a time (a fixed number, so a
# seed gives the same stream whatever the budget).
_BLOCK = 256


def _as_float(value: Any, what: str) -> float:
    """A func result as a float; NaN becomes +inf (the worst value)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise PlanningError(
            f"{what} must return one real number, got {type(value).__name__} {np.shape(value)}"
        ) from None
    return math.inf if v != v else v


def _batch_values(values: Any, n: int) -> FloatArray:
    out = np.array(values, dtype=float).reshape(-1) if np.ndim(values) else None
    if out is None or out.shape != (n,):
        raise PlanningError(
            f"batch_func must return an array of shape ({n},) for {n} points, got shape "
            f"{np.shape(values)}"
        )
    out[np.isnan(out)] = math.inf
    return out


def _initial_rows(x0: ArrayLike | None, lo: FloatArray, hi: FloatArray, hms: int) -> FloatArray:
    k = lo.shape[0]
    if x0 is None:
        return np.empty((0, k))
    rows = np.array(x0, dtype=float)
    if rows.ndim == 1:
        rows = rows[None, :]
    if rows.ndim != 2 or rows.shape[1] != k:
        raise PlanningError(f"x0 must have shape ({k},) or (m, {k}), got {np.shape(x0)}")
    if rows.shape[0] > hms:
        raise PlanningError(
            f"x0 holds {rows.shape[0]} harmonies but the memory holds hms={hms}; "
            "pass at most hms rows or raise hms"
        )
    if not np.isfinite(rows).all():
        raise PlanningError("x0 holds NaN or inf")
    outside = np.flatnonzero(np.any((rows < lo) | (rows > hi), axis=0))
    if outside.size:
        raise PlanningError(
            f"x0 lies outside the bounds in variables {[int(i) for i in outside]}; "
            "clip it into the bounds"
        )
    return rows


class _Search:
    """State of one harmony-search run (memory, counters, history)."""

    def __init__(
        self,
        func: Callable[[FloatArray], float],
        lo: FloatArray,
        hi: FloatArray,
        variant: str,
        opts: HarmonyOptions,
        rng: np.random.Generator,
        feasible: Callable[[FloatArray], bool] | None,
        batch_func: Callable[[FloatArray], ArrayLike] | None,
        callback: Callable[[OptimizeResult], object] | None,
        feasible_below: float | None = None,
    ) -> None:
        self.func = func
        self.lo, self.hi = lo, hi
        self.span = hi - lo
        self.k = lo.shape[0]
        self.variant = variant
        self.opts = opts
        self.rng = rng
        self.feasible = feasible
        # feasible_below: func(x) < feasible_below exactly when x is feasible.
        self.threshold = feasible_below
        self.judged = feasible is not None or feasible_below is not None
        self.reject = self.judged and opts.constraint_mode == "reject"
        self.batch_func = batch_func
        self.callback = callback
        self.max_evals = math.inf if opts.max_evals is None else int(opts.max_evals)
        self.max_iter = math.inf if opts.max_iter is None else int(opts.max_iter)
        self.ni = improvisation_budget(opts)  # the IHS schedule's clock
        self.stop_below = -math.inf if opts.stop_below is None else float(opts.stop_below)
        self.nfun = 0
        self.ncon = 0
        self.nit = 0
        self.recorder = HistoryRecorder()
        self.best_f = math.inf
        self.hm = np.empty((opts.hms, self.k))
        self.fm = np.empty(opts.hms)
        self.ib = 0  # index of the best harmony
        self.iw = 0  # index of the worst harmony
        inv = np.zeros(self.k)
        np.divide(1.0, self.span, out=inv, where=self.span > 0)
        self.inv_span = inv

    # -- bookkeeping -------------------------------------------------------------------
    @property
    def nfev(self) -> int:
        return self.nfun + self.ncon

    def _found(self, f: float) -> None:
        """Record a new best value (f < best so far)."""
        self.best_f = f
        self.recorder.record(self.nfun + self.ncon, f)

    def _refresh_extremes(self) -> None:
        self.ib = int(np.argmin(self.fm))
        self.iw = int(self.fm.argmax())

    def _put(self, i: int, x: FloatArray, f: float) -> None:
        """Step 4/5: store harmony x with value f in row i, then find the new best/worst."""
        self.hm[i] = x
        self.fm[i] = f
        if f < self.fm[self.ib]:
            self.ib = i
        self.iw = int(self.fm.argmax())

    def _f(self, x: FloatArray) -> float:
        self.nfun += 1
        f = _as_float(self.func(x), "func")
        if f < self.best_f:
            self._found(f)
        return f

    def _feasible(self, x: FloatArray) -> bool:
        self.ncon += 1
        return bool(self.feasible(x))  # type: ignore[misc]

    # -- Step 2: initial memory (Eq. 12, 15-16) ------------------------------------------
    def initialise(self, x0_rows: FloatArray) -> None:
        hms, k = self.opts.hms, self.k
        # Always draw the full random memory so that x0 does not shift the random stream.
        rand = self.lo + self.rng.random((hms, k)) * self.span
        rand[: x0_rows.shape[0]] = x0_rows
        self.hm[:] = rand
        self.fm[:] = math.inf
        todo = np.arange(hms)
        if self.reject and self.threshold is None:
            ok = np.array([self._feasible(self.hm[i].copy()) for i in range(hms)], dtype=bool)
            todo = todo[ok]
        if todo.size:
            if self.batch_func is not None:
                self.nfun += todo.size
                vals = _batch_values(self.batch_func(self.hm[todo].copy()), todo.size)
                self.fm[todo] = vals
            else:
                for i in todo:
                    self.nfun += 1
                    self.fm[i] = _as_float(self.func(self.hm[i].copy()), "func")
        if self.reject and self.threshold is not None:
            self.fm[self.fm >= self.threshold] = math.inf  # rejected: read off the value
        self._refresh_extremes()
        self.recorder.record(self.nfev, self.fm[self.ib])
        self.best_f = float(self.fm[self.ib])

    # -- NHS Step 3: feasible-direction local search ---------------------------------------
    def _trial(
        self, x: FloatArray, f_cur: float, budget_end: int, known: float | None = None
    ) -> tuple[bool, float] | None:
        """Judge trial point x of the line search.

        Returns (accepted, f) with f = func(x) or nan if not evaluated, or None if the budget
        cannot pay for the trial (nothing is evaluated then).
        """
        if (x < self.lo).any() or (x > self.hi).any():
            return False, math.nan  # outside the box: rejected without an evaluation
        if self.threshold is not None:  # one evaluation says both value and feasibility
            if known is None:
                if self.nfev + 1 > budget_end:
                    return None
                f = self._f(x)
            else:
                f = known
            ok = f < self.threshold and (f < f_cur or not self.opts.ls_improve)
            return ok, f
        need_f = known is None and (self.feasible is None or self.opts.ls_improve)
        cost = int(self.feasible is not None) + int(need_f)
        if self.nfev + cost > budget_end:
            return None
        if self.feasible is not None and not self._feasible(x):
            return False, math.nan
        if self.feasible is not None and not self.opts.ls_improve:
            return True, math.nan if known is None else known  # f unknown: scored at the end
        f = known if known is not None else self._f(x)
        return f < f_cur, f

    def _advance_batch(
        self, cur: FloatArray, f_cur: float, d_step: FloatArray, budget_end: int
    ) -> tuple[FloatArray, float, bool, bool]:
        """Forward steps cur + i * d_step, i = 1..n, evaluated in one batch call.

        Returns (cur, f_cur, still_ok, out_of_budget) after taking the accepted prefix.
        """
        n = min(self.opts.ls_batch, budget_end - self.nfev)
        if n < 1:
            return cur, f_cur, False, True
        pts = cur + np.arange(1, n + 1)[:, None] * d_step
        inside = np.all((pts >= self.lo) & (pts <= self.hi), axis=1)
        n_in = int(np.argmin(inside)) if not inside.all() else n
        if n_in == 0:
            return cur, f_cur, False, False
        pts = pts[:n_in]
        self.nfun += n_in
        vals = _batch_values(self.batch_func(pts), n_in)  # type: ignore[misc]
        for i in range(n_in):
            if vals[i] < self.best_f:
                self._found(float(vals[i]))
            if not vals[i] < f_cur:
                return cur, f_cur, False, False
            cur, f_cur = pts[i], float(vals[i])
        return cur, f_cur, n_in == n, False

    def local_search(self) -> bool:
        """Line search from X_worst along D = X_best - X_worst; X' replaces X_worst.

        The paper's pseudo-code, read as follows (Sec. 4, "Proposal for a new HS"):

        - "X' satisfies the constraints": X' lies within the bounds, and is feasible if a
          judge is given (``func(X') < feasible_below``: one evaluation; else
          ``feasible(X')``), and func(X') < func(current point) unless a judge is given with
          ``ls_improve=False`` (then feasibility alone, exactly as written).
        - StepSize starts at ``ls_step`` (1.0: the first trial point is X_best, whose value is
          known and not re-evaluated); it is "small enough" once <= ``ls_min_step``.
        - While trial points satisfy the constraints, the current point advances by
          D * StepSize; then StepSize halves. The paper breaks only once a small step is
          accepted, which never happens if the current point sits on the boundary; here the
          search also ends when a small step is rejected (keeping the current point, the
          limit of the paper's loop), after ``ls_max_evals`` evaluations, or when the budget
          or ``stop_below`` is reached.
        - Xworst is replaced by the end point only if the search moved (else nothing
          changes). With feasibility-only acceptance the end point is evaluated once and
          replaces Xworst even if it is worse, as the paper does.
        - Nothing is done when f(X_best) is not below f(X_worst) (no direction to follow).

        Returns:
            Whether the memory changed.
        """
        ib, iw = self.ib, self.iw
        f_best, f_worst = float(self.fm[ib]), float(self.fm[iw])
        if not f_best < f_worst:
            return False
        opts = self.opts
        x_best = self.hm[ib].copy()
        d = x_best - self.hm[iw]
        budget_end = int(min(self.max_evals, self.nfev + opts.ls_max_evals))
        batched = self.batch_func is not None and not self.judged and opts.ls_batch > 1
        cur, f_cur = self.hm[iw].copy(), f_worst
        moved = False
        step = opts.ls_step
        first = step == 1.0
        while True:
            trial = x_best.copy() if first else cur + d * step
            judged = self._trial(trial, f_cur, budget_end, f_best if first else None)
            first = False
            if judged is None:
                break
            ok, f_trial = judged
            if ok and step <= opts.ls_min_step:
                cur, f_cur, moved = trial, f_trial, True
                break
            out_of_budget = False
            while ok:
                cur, f_cur, moved = trial, f_trial, True
                if self.best_f < self.stop_below:
                    break
                if batched:
                    cur, f_cur, ok, out_of_budget = self._advance_batch(
                        cur, f_cur, d * step, budget_end
                    )
                    break
                trial = cur + d * step
                judged = self._trial(trial, f_cur, budget_end)
                if judged is None:
                    out_of_budget = True
                    break
                ok, f_trial = judged
            if out_of_budget or step <= opts.ls_min_step or self.best_f < self.stop_below:
                break
            step *= 0.5
        if not moved:
            return False
        if math.isnan(f_cur):  # feasibility-only acceptance: score the end point once
            if self.nfev >= self.max_evals:
                return False  # no evaluation left to score it: leave the memory as it is
            f_cur = self._f(cur)
        self._put(iw, cur, f_cur)
        return True

    def _schedule(self, ahead: Any) -> tuple[Any, Any]:
        """PAR and bw of the improvisation ``ahead`` improvisations from now (int or array).

        IHS/NHS: `ihs_schedule` at t = nit + ahead, on the number of improvisations alone
        (not on evaluations: NHS's line search does not advance the clock). HS: the
        constants PAR and bw.
        """
        if self.variant == "hs":
            return self.opts.par, self.opts.bw
        return ihs_schedule(self.opts, self.nit + ahead, self.ni)

    # -- Steps 3-6 of HS / Steps 4-6 of NHS -------------------------------------------
    def run(self) -> tuple[Status, str]:
        opts = self.opts
        k, hms, lo, hi = self.k, opts.hms, self.lo, self.hi
        hm, fm = self.hm, self.fm
        hm_flat = hm.reshape(-1)
        func, rng = self.func, self.rng
        bw_unit = self.span if opts.bw_mode == "relative" else np.ones(k)
        cols = np.arange(k)
        nhs = self.variant == "nhs"
        conv_tol = opts.conv_tol
        cost = 2 if self.reject and self.threshold is None else 1
        changed = True
        t = _BLOCK
        while True:
            # Stopping rules are checked before every iteration (Step 5 / Step 6).
            if self.best_f < self.stop_below:
                return Status.STOP_BELOW, f"best value {self.best_f:.6g} < stop_below"
            if self.nit >= self.max_iter:
                return Status.MAX_ITER, f"iteration budget max_iter={self.nit} used up"
            if self.nfev + cost > self.max_evals:
                return Status.MAX_EVALS, f"evaluation budget max_evals={opts.max_evals} used up"
            if conv_tol is not None and changed:
                gap = np.abs(hm[self.ib] - hm[self.iw])
                gap *= self.inv_span
                if gap.max() <= conv_tol:
                    return Status.CONVERGED, "best and worst harmonies met (Step 6)"
                changed = False

            if nhs:
                changed |= self.local_search()
                if self.best_f < self.stop_below or self.nfev + cost > self.max_evals:
                    continue  # let the checks above report why the run ends

            if t == _BLOCK:
                # Random numbers for the next _BLOCK improvisations, drawn in a fixed order.
                memory_pick = rng.random((_BLOCK, k)) >= opts.hmcr  # True: random selection
                rows = rng.integers(0, hms, size=(_BLOCK, k)) * k + cols
                u_par = rng.random((_BLOCK, k))
                u_bw = (rng.random((_BLOCK, k)) * 2.0 - 1.0) * bw_unit
                rand_sel = lo + rng.random((_BLOCK, k)) * self.span
                # PAR and bw depend on the improvisation count alone: the pitch steps of the
                # whole block are known (pitch adjustment: x_i += u * bw with probability PAR).
                par_b, bw_b = self._schedule(np.arange(_BLOCK)[:, None])
                u_bw *= bw_b * (u_par < par_b)
                t = 0

            # Step 3 (Step 4 of NHS): improvise a new harmony.
            x = hm_flat.take(rows[t])  # memory consideration: x_i from a random harmony
            x += u_bw[t]  # pitch adjustment
            np.copyto(x, rand_sel[t], where=memory_pick[t])  # random selection
            np.maximum(x, lo, out=x)  # a pitch adjustment may leave the box: clip
            np.minimum(x, hi, out=x)
            t += 1

            if self.reject and self.threshold is None:
                self.ncon += 1
                f = self._f(x) if self.feasible(x) else math.inf  # type: ignore[misc]
            elif self.reject:  # one evaluation; a value at or above the threshold: rejected
                self.nfun += 1
                f = _as_float(func(x), "func")
                if f >= self.threshold:  # type: ignore[operator]
                    f = math.inf
                if f < self.best_f:
                    self._found(f)
            else:
                self.nfun += 1
                f = float(func(x))
                if f != f:
                    f = math.inf
                if f < self.best_f:
                    self._found(f)
            self.nit += 1

            # Step 4 (Step 5 of NHS): replace the worst harmony if the new one is better.
            if f < fm[self.iw]:
                self._put(self.iw, x, f)
                changed = True

            if self.callback is not None:
                try:
                    self.callback(self.intermediate())
                except StopIteration:
                    return Status.CALLBACK, "stopped by the callback"

    def intermediate(self) -> OptimizeResult:
        """The state after an improvisation, as passed to the callback.

        Holds the best harmony (x, fun), nit, nfev, and the PAR and bw that improvisation
        used (par, bw).
        """
        par, bw = self._schedule(-1)
        return OptimizeResult(
            x=self.hm[self.ib].copy(),
            fun=float(self.fm[self.ib]),
            nit=self.nit,
            nfev=self.nfev,
            par=float(par),
            bw=float(bw),
        )


def harmony_search(
    func: Callable[[FloatArray], float],
    bounds: Any,
    *,
    variant: str = "nhs",
    options: HarmonyOptions | None = None,
    seed: int | np.random.Generator | None = None,
    feasible: Callable[[FloatArray], bool] | None = None,
    x0: ArrayLike | None = None,
    callback: Callable[[OptimizeResult], object] | None = None,
    batch_func: Callable[[FloatArray], ArrayLike] | None = None,
    feasible_below: float | None = None,
) -> OptimizeResult:
    """Minimise func over a box by harmony search.

    Args:
        func: objective f(x (k,)) -> float; may return +inf or a penalised value for an
            infeasible x. NaN counts as +inf (the worst value).
        bounds: the box: (k, 2) array, k (lower, upper) pairs or `scipy.optimize.Bounds`;
            finite.
        variant: ``"hs"``, ``"ihs"`` or ``"nhs"`` (see the module docstring).
        options: parameters and budgets; default `HarmonyOptions()`.
        seed: int, `numpy.random.Generator` or None. The same int seed gives the same
            result, bit for bit.
        feasible: optional predicate feasible(x (k,)) -> bool, used by the NHS local search
            and, with ``constraint_mode="reject"``, to reject harmonies.
        x0: harmonies (k,) or (m, k), m <= hms, put into the initial memory in place of the
            first m random ones; inside the bounds.
        callback: called after every improvisation with an `OptimizeResult` (x, fun, nit,
            nfev) of the best harmony, and the par and bw of that improvisation; raising
            `StopIteration` ends the run.
        batch_func: optional batched objective F(X (B, k)) -> (B,) equal to func row by row;
            used for the initial memory and (``ls_batch > 1``, no feasibility judge) the NHS
            line search.
        feasible_below: for a penalised func: ``func(x) < feasible_below`` exactly when x is
            feasible. Feasibility is then read off func's value, so each trial point of the
            NHS line search (and each harmony in ``"reject"`` mode) costs one evaluation;
            ``feasible`` is not called. None: use ``feasible``.

    Returns:
        `OptimizeResult` with x (k,), fun, success (a finite value was found), status
        (`Status`), message, nfev (= nfun + ncon), nfun, ncon, nit (improvisations), history
        (`History`), memory (hms, k), memory_fun (hms,), variant, wall_time [s].

    Raises:
        PlanningError: unknown variant, bad bounds, x0 or options, func not returning a number.
    """
    if variant not in VARIANTS:
        raise PlanningError(f"variant must be one of {VARIANTS}, got {variant!r}")
    opts = HarmonyOptions() if options is None else options
    if not isinstance(opts, HarmonyOptions):
        raise PlanningError(f"options must be HarmonyOptions, got {type(opts).__name__}")
    if not callable(func):
        raise PlanningError("func must be callable")
    if feasible_below is not None:
        thr = _check_real(feasible_below, "feasible_below")
        if math.isnan(thr):
            raise PlanningError("feasible_below must be a number or None, got NaN")
        feasible_below = thr
    if opts.constraint_mode == "reject" and feasible is None and feasible_below is None:
        raise PlanningError(
            "constraint_mode='reject' needs a feasible(x) predicate or feasible_below"
        )
    lo, hi = parse_bounds(bounds)
    rows = _initial_rows(x0, lo, hi, opts.hms)
    if isinstance(seed, np.random.Generator):
        rng = seed
    else:
        try:
            rng = np.random.default_rng(seed)
        except (TypeError, ValueError) as exc:
            raise PlanningError(f"seed must be an int, a Generator or None: {exc}") from None

    search = _Search(
        func, lo, hi, variant, opts, rng, feasible, batch_func, callback, feasible_below
    )
    search.initialise(rows)
    status, message = search.run()

    ib = search.ib
    fun = float(search.fm[ib])
    success = math.isfinite(fun)
    if not success:
        message = f"no finite objective value found in {search.nfev} evaluations; {message}"
    search.recorder.record(search.nfev, fun)
    return OptimizeResult(
        x=search.hm[ib].copy(),
        fun=fun,
        success=success,
        status=status,
        message=message,
        nfev=search.nfev,
        nfun=search.nfun,
        ncon=search.ncon,
        nit=search.nit,
        history=search.recorder.history(),
        memory=search.hm.copy(),
        memory_fun=search.fm.copy(),
        variant=variant,
        wall_time=search.recorder.elapsed(),
    )


def hs(func: Callable[[FloatArray], float], bounds: Any, **kwargs: Any) -> OptimizeResult:
    """Original harmony search (Geem et al. 2001); `harmony_search` with variant="hs"."""
    return harmony_search(func, bounds, variant="hs", **kwargs)


def ihs(func: Callable[[FloatArray], float], bounds: Any, **kwargs: Any) -> OptimizeResult:
    """Improved harmony search (Mahdavi et al. 2007); `harmony_search` with variant="ihs"."""
    return harmony_search(func, bounds, variant="ihs", **kwargs)


def nhs(func: Callable[[FloatArray], float], bounds: Any, **kwargs: Any) -> OptimizeResult:
    """The paper's new harmony search; `harmony_search` with variant="nhs"."""
    return harmony_search(func, bounds, variant="nhs", **kwargs)


__all__ = [
    "VARIANTS",
    "HarmonyOptions",
    "harmony_search",
    "hs",
    "ihs_schedule",
    "improvisation_budget",
    "ihs",
    "nhs",
]
