"""`solve` and the method registry: a prepared `TimingProblem` in, a `PlanResult` out.

`METHODS` is the registry: method name -> `Method` (the function that runs it on a problem
and the frozen dataclass of its options). `solve` checks the request, runs the method, and
makes the exact final check (`hstraj.timing.verdict.verdict`) on the spline built afresh from
the timing found; `hstraj.plan_joints` and `hstraj.plan` are thin layers over it.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hstraj.checks import float_array, optional_positive_float, positive_int
from hstraj.errors import BudgetError, PlanningError, SplineError
from hstraj.optimize.base import Status
from hstraj.optimize.harmony import HarmonyOptions, harmony_search
from hstraj.optimize.sqp import SQPOptions, sqp
from hstraj.optimize.tsqp import TSQPOptions, sparse_eligible, time_scaled_sqp
from hstraj.presets import get_preset, options_for, resolve
from hstraj.result import PlanResult
from hstraj.spline.forms import BOUNDARY_MET, spline_name, unmet_boundary
from hstraj.spline.piecewise import interpolate
from hstraj.timing.constraints import PositionRange
from hstraj.timing.problem import SCALE_MARGIN, TimingProblem
from hstraj.timing.verdict import Verdict, spline_segments, verdict
from hstraj.trajectory import Trajectory

FloatArray = NDArray[np.float64]

__all__ = ["DEFAULT_MAX_EVALS", "DEFAULT_METHOD", "METHODS", "Method", "solve"]

DEFAULT_METHOD = "tsqp"
DEFAULT_MAX_EVALS = 20_000
#: The paper's SQP start (section 5): every interval 2.0 s.
PAPER_SQP_START = 2.0


@dataclass(frozen=True)
class Run:
    """What every method is given besides the problem and its options.

    ``max_evals`` is the method's share of the budget: the caller's less the problem's
    set-up (``setup``); ``base`` is ``problem.evaluations`` when the method started.
    """

    seed: int | None
    max_evals: int
    stop_below: float | None
    x0: FloatArray | None
    callback: Callable[[Any], None] | None
    polish: bool
    max_iter: int | None = None  # NI of a harmony search; None: its options' max_iter
    setup: int = 0
    base: int = 0

    def refuse(self, method: str, need: int, what: str) -> BudgetError:
        """The error for a method share below ``need``: names the whole budget's minimum."""
        given, minimum = self.max_evals + self.setup, need + self.setup
        setup = (f"{self.setup} set up the problem's default upper bounds, " if self.setup
                 else "")
        return BudgetError(
            f"max_evals={given} is below the {minimum} evaluations {method} needs here "
            f"({setup}{what}); raise max_evals to at least {minimum}",
            max_evals=given, minimum=minimum,
        )


@dataclass(frozen=True)
class Ran:
    """What a method hands back: the optimizer's result, its timing, what actually ran."""

    opt: Any
    dt: FloatArray
    method: str
    note: str = ""


@dataclass(frozen=True)
class Method:
    """A planning method of the registry.

    Attributes:
        name: the name `solve` and the CLI take.
        options: the frozen dataclass of its options (None in `solve` means its defaults).
        run: runs it: ``run(problem, options, run) -> Ran``.
        summary: one line for documentation.
    """

    name: str
    options: type
    run: Callable[[TimingProblem, Any, Run], Ran]
    summary: str


def _start(problem: TimingProblem, x0: FloatArray | None, default: FloatArray) -> FloatArray:
    start = default if x0 is None else x0
    if start.shape != (problem.n_vars,) or not np.all(np.isfinite(start)):
        raise PlanningError(f"x0 must hold {problem.n_vars} finite intervals [s]")
    return np.clip(start, problem.lower, problem.upper)


def _run_tsqp(problem: TimingProblem, opts: TSQPOptions, run: Run) -> Ran:
    if run.max_evals < 1:
        raise run.refuse("tsqp", 1, "1 for the search")
    if not (problem.rest_to_rest or sparse_eligible(problem)):
        ran = _run_sqp(problem, SQPOptions(), run)
        return replace(ran, note=(
            "tsqp needs rest-to-rest boundaries for this spline and these constraints; "
            "the paper's SQP ran instead"))
    opt = time_scaled_sqp(
        problem, run.x0, max_evals=run.max_evals, stop_below=run.stop_below,
        callback=run.callback, max_iter=opts.max_iter, ftol=opts.ftol,
    )
    return Ran(opt, np.asarray(opt.x, dtype=float), "tsqp")


def _run_sqp(problem: TimingProblem, opts: SQPOptions, run: Run) -> Ran:
    if run.max_evals < 1:
        raise run.refuse("sqp", 1, "1 for the search")
    start = _start(problem, run.x0, np.full(problem.n_vars, PAPER_SQP_START))
    opt = sqp(
        lambda x: float(np.sum(x)), start, problem.bounds, constraints=problem.constraints,
        jac=lambda x: np.ones_like(x), max_evals=run.max_evals, stop_below=run.stop_below,
        callback=run.callback, options=opts,
    )
    return Ran(opt, np.asarray(opt.x, dtype=float), "sqp")


def _harmony(variant: str) -> Callable[[TimingProblem, HarmonyOptions, Run], Ran]:
    def run_harmony(problem: TimingProblem, opts: HarmonyOptions, run: Run) -> Ran:
        # With polish, keep part of the budget for the exact local finish. Two budgets: NI
        # improvisations (the IHS schedule's clock) and the evaluation cap.
        # "scaled" mode: the best shape costs one more evaluation to become intervals.
        final = 1 if problem.limit_mode == "scaled" else 0
        need = 2 * opts.hms + final
        if run.max_evals < need:  # never spend more than was given
            raise run.refuse(
                variant, need, f"{2 * opts.hms} for twice its harmony memory, hms={opts.hms}"
                + (", 1 to scale its best shape into intervals" if final else "")
                + "; or lower hms",
            )
        # The polish's share comes out of what the search can spare beyond its minimum
        # (none: no polish), so the minimum budget does not depend on polish.
        reserve = min(run.max_evals // 4, 40 * (problem.n_vars + 1), run.max_evals - need
                      ) if run.polish else 0
        ni = opts.max_iter if run.max_iter is None else int(run.max_iter)
        opts = replace(opts, max_evals=int(run.max_evals - reserve - final),
                       max_iter=ni, stop_below=run.stop_below)
        # Penalty mode: the penalised value says whether a candidate is feasible, so a
        # line-search trial point costs one evaluation (no feasible() call before it).
        floor = problem.penalty_floor if problem.limit_mode == "penalty" else None
        opt = harmony_search(
            lambda x: float(problem.objective(x)), problem.bounds, variant=variant,
            options=opts, seed=run.seed, feasible_below=floor,
            x0=None if run.x0 is None else _start(problem, run.x0, run.x0),
            batch_func=problem.objective, callback=run.callback,
        )
        dt = problem.to_intervals(opt.x)
        left = run.max_evals - (problem.evaluations - run.base)
        if not (run.polish and problem.limit_mode == "scaled" and left > 0):
            return Ran(opt, dt, variant)
        # Finish the global search with the exact local method from its best point.
        fine = time_scaled_sqp(
            problem, dt, max_evals=left,
            stop_below=run.stop_below, callback=run.callback,
        )
        if fine.success and fine.fun < dt.sum():
            note = f"polished by tsqp ({fine.nfev} evaluations)"
            return Ran(opt, np.asarray(fine.x, dtype=float), variant, note)
        return Ran(opt, dt, variant)

    return run_harmony


#: The registry: method name -> `Method`. "tsqp": hstraj's time-scaled SQP (fast, local);
#: "nhs": the paper's new HS; "ihs": improved HS (Mahdavi et al. 2007); "hs": original HS
#: (Geem et al. 2001); "sqp": the paper's SQP baseline (SLSQP from {2.0, ...}).
METHODS: dict[str, Method] = {
    "tsqp": Method("tsqp", TSQPOptions, _run_tsqp,
                   "hstraj's time-scaled SQP: computed start, per-segment constraints"),
    "nhs": Method("nhs", HarmonyOptions, _harmony("nhs"), "the paper's new harmony search"),
    "ihs": Method("ihs", HarmonyOptions, _harmony("ihs"), "improved harmony search"),
    "hs": Method("hs", HarmonyOptions, _harmony("hs"), "original harmony search"),
    "sqp": Method("sqp", SQPOptions, _run_sqp, "the paper's SQP baseline (SLSQP)"),
}


def solve(
    problem: TimingProblem,
    method: str | None = None,
    *,
    options: Any = None,
    seed: int | None = None,
    max_evals: int = DEFAULT_MAX_EVALS,
    max_iter: int | None = None,
    stop_below: float | None = None,
    x0: ArrayLike | None = None,
    callback: Callable[[Any], None] | None = None,
    polish: bool = False,
    preset: str | None = None,
) -> PlanResult:
    """Find the minimum-time timing of a prepared problem.

    Args:
        problem: the timing problem (via points, constraints, degree, boundary, limit mode).
        method: a name of `METHODS`: "tsqp" (default), "nhs", "ihs", "hs" or "sqp"; None:
            the default, or the preset's.
        options: the method's options (`TSQPOptions`, `HarmonyOptions` or `SQPOptions`, see
            ``METHODS[method].options``); None for its defaults (or the preset's).
        seed: seed of the optimizer's random numbers (same seed, same result).
        max_evals: budget of candidate evaluations, a cap on ``result.evaluations``: the
            problem's set-up (``problem.setup_evaluations``, its default upper bounds: 2
            rest to rest) is charged first, the method spends at most the rest. Each method
            needs a least share: tsqp and sqp 1; a harmony search twice its memory (2 hms),
            plus 1 in "scaled" mode (its best shape made intervals); with polish, tsqp's
            share, ``min(share // 4, 40 (m + 1))``, is taken from what lies beyond that
            minimum. A smaller budget raises `BudgetError` naming the minimum.
        max_iter: improvisations NI of a harmony search, the clock of the IHS schedule;
            None: ``options.max_iter``, else what max_evals pays for at one evaluation each.
        stop_below: stop as soon as the best total time is below this [s].
        x0: start intervals (n_via - 1,) [s] (SQP's start, tsqp's start, a harmony of the
            initial memory); None for each method's default.
        callback: called with the optimizer's intermediate result; raise StopIteration to stop.
        polish: after a harmony search in "scaled" mode, refine its best timing with "tsqp"
            within the remaining budget.
        preset: "paper" for the paper's settings read literally (`hstraj.presets`): its
            method and harmony options where none are given. The spline and the limit mode
            are the problem's; a problem whose limit mode is not the preset's is said so in
            the result's message.

    Returns:
        The `PlanResult`; ``feasible`` is the verdict of an exact final check.

    Raises:
        PlanningError: unknown method or preset, a method the preset does not cover, options
            of the wrong class, bad budget or start.
        BudgetError: (a PlanningError and an ArgumentError) max_evals below the minimum.
    """
    if not isinstance(problem, TimingProblem):
        raise PlanningError(f"solve needs a hstraj.TimingProblem, got {type(problem).__name__}")
    method = resolve(preset, method=method, default_method=DEFAULT_METHOD).method
    entry = METHODS.get(method) if isinstance(method, str) else None
    if entry is None:
        raise PlanningError(f"method must be one of {tuple(METHODS)}, got {method!r}")
    options = options_for(preset, entry.options, options)
    if options is None:
        options = entry.options()
    elif not isinstance(options, entry.options):
        raise PlanningError(
            f"method {method!r} takes {entry.options.__name__} options, got "
            f"{type(options).__name__}"
        )
    if isinstance(max_evals, bool) or not isinstance(max_evals, (int, np.integer)) or (
        max_evals < 1
    ):
        raise PlanningError(f"max_evals must be a positive integer, got {max_evals!r}")
    if max_iter is not None and (
        isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 1
    ):
        raise PlanningError(f"max_iter must be a positive integer or None, got {max_iter!r}")
    stop_below = optional_positive_float(stop_below, "stop_below", PlanningError)
    if seed is not None:
        seed = positive_int(seed, "seed", PlanningError, minimum=0)
    if callback is not None and not callable(callback):
        raise PlanningError(f"callback must be callable or None, got {type(callback).__name__}")
    if not isinstance(polish, (bool, np.bool_)):  # "no" would be truthy
        raise PlanningError(f"polish must be True or False, got {polish!r}")
    start = None if x0 is None else float_array(x0, "x0", PlanningError, ndim=1)
    setup, base = int(problem.setup_evaluations), int(problem.evaluations)
    run = Run(seed, int(max_evals) - setup, stop_below, start, callback, bool(polish), max_iter,
              setup=setup, base=base)
    begin = time.perf_counter()
    ran = entry.run(problem, options, run)
    wall = time.perf_counter() - begin
    if setup and int(getattr(ran.opt, "status", -1)) == Status.MAX_EVALS:
        # The optimizer names its own share; say where the rest of the budget went.
        ran = replace(ran, note="; ".join(filter(None, [ran.note, (
            f"the problem's set-up (its default upper bounds) took {setup} of "
            f"max_evals={max_evals}")])))
    if preset is not None and problem.limit_mode != get_preset(preset).limit_mode:
        ran = replace(ran, note="; ".join(filter(None, [ran.note, (
            f"preset {preset!r} reads the intervals themselves (limit_mode="
            f"{get_preset(preset).limit_mode!r}); this problem's is {problem.limit_mode!r}")])))
    result = _finish(problem, ran, method, seed, wall, setup + problem.evaluations - base)
    return replace(result, preset=preset) if preset is not None else result


def stretch_note(factor: float) -> str:
    """How much a timing was stretched, in words that never round a stretch to "1 times"."""
    if factor - 1.0 >= 1e-5:
        return f"stretched {factor:.8g} times"
    return f"stretched by a factor 1 + {factor - 1.0:.3g}"


def _broken_limits(check: Verdict, problem: TimingProblem) -> list[str]:
    """One phrase per violated constraint, naming its worst joint (the position: its range)."""
    names = problem.joint_names
    phrases = []
    for c in problem.constraint_list:
        if c.name not in check.violated:
            continue
        r = np.asarray(check.ratios[c.name], dtype=float)
        j = int(np.argmax(r))
        if isinstance(c, PositionRange):
            lo, hi = c._bounds(len(names))
            excess = np.maximum(lo - check.position_range[:, 0], check.position_range[:, 1] - hi)
            j = int(np.argmax(excess))
            q_lo, q_hi = check.position_range[j]
            phrases.append(
                f"position of joint '{names[j]}' spans [{q_lo:.6g}, {q_hi:.6g}], outside its "
                f"range [{lo[j]:.6g}, {hi[j]:.6g}] (by {excess[j]:.3g}); the path through the "
                "via points overshoots: move the via points away from the limit"
            )
        else:
            phrases.append(f"{c.name} of joint '{names[j]}' at {r[j]:.6g} times its limit")
    return phrases


def _finish(
    problem: TimingProblem, ran: Ran, requested: str, seed: int | None, wall: float,
    evaluations: int,
) -> PlanResult:
    """The exact final check on a spline built afresh, not on the optimizer's numbers."""
    q_via, degree, boundary = problem.q_via, problem.degree, problem.boundary
    extra = problem.extra_knots
    rest = problem.rest_to_rest  # at rest in everything the spline form honours
    dt, notes = ran.dt, [ran.note] if ran.note else []
    try:
        spline = interpolate(q_via, dt, degree, boundary, extra_knots=extra)
    except SplineError as exc:
        # An optimizer that found nothing feasible may end on intervals too disparate to
        # build (SQP's last iterate); fall back to the timing the default box is built on.
        dt = problem.upper / 2.0
        try:
            spline = interpolate(q_via, dt, degree, boundary, extra_knots=extra)
        except SplineError:
            raise PlanningError(
                f"the optimizer's best timing cannot be built ({exc}); raise max_evals or "
                "give upper bounds closer to a feasible timing"
            ) from None
        notes.append("its last timing was ill-conditioned, replaced by the default timing")
    # One form: the piecewise polynomial the trajectory evaluates and exports.
    check = verdict(problem.constraint_list, spline_segments(spline))
    if rest:
        # Rest to rest: a timing that breaks a time-scalable constraint (SQP out of budget,
        # a penalty run that found nothing feasible) is stretched onto its limits rather
        # than handed back; the path, hence the position range, does not change. Rounding
        # can leave a stretched timing a hair above a limit: stretch again, growing margin.
        total = 1.0
        for attempt in range(4):
            if not check.scale > 1.0:
                break
            factor = check.scale * (1.0 + SCALE_MARGIN * 10.0**attempt)
            total *= factor
            dt = dt * factor
            spline = interpolate(q_via, dt, degree, boundary, extra_knots=extra)
            check = verdict(problem.constraint_list, spline_segments(spline))
        if total > 1.0:
            notes.append(f"the optimizer's timing broke a limit, {stretch_note(total)}")
    name = spline_name(degree, extra)
    unmet = unmet_boundary(name, spline)
    if unmet:
        notes.append(unmet)
    message = "; ".join([str(getattr(ran.opt, "message", "")), *notes]).strip("; ")
    if not check.feasible:
        broken = "; ".join(_broken_limits(check, problem)) or "the timing is not finite"
        message = f"{message}; the best timing found breaks a limit: {broken}".lstrip("; ")
    status = int(getattr(ran.opt, "status", Status.FAILED))
    return PlanResult(
        case_name="joints",
        spline=name,
        method=ran.method,
        seed=seed,
        limit_mode=problem.limit_mode,
        trajectory=Trajectory(spline, problem.joint_names),
        intervals=dt,
        via_times=np.asarray(spline.via_times, dtype=float),
        total_time=spline.duration,  # T of the trajectory, to the bit
        peak_ratio={
            c.name: check.ratios[c.name]
            for c in problem.constraint_list
            if not isinstance(c, PositionRange)
        },
        position_range=check.position_range,
        feasible=check.feasible,
        evaluations=int(evaluations),  # the set-up and this solve's; the verdict is not one
        wall_time=wall,
        history=ran.opt.history,
        joint_names=problem.joint_names,
        joint_via_points=q_via,
        limits=problem.limits,
        lower_bounds=problem.lower.copy(),
        message=message,
        success=bool(getattr(ran.opt, "success", False)) and check.feasible,
        status=status,
        requested_method=requested,
        constraints=problem.constraint_list,
        boundary_met=BOUNDARY_MET.get(name, ("velocity", "acceleration")),
    )
