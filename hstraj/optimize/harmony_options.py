"""Options of the harmony search and the IHS schedule (`hstraj.optimize.harmony`).

`HarmonyOptions` holds the parameters and budgets of one run and checks them; `ihs_schedule`
gives PAR and bw at an improvisation count (Mahdavi et al. 2007), on the number of
improvisations NI alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike

from hstraj.errors import PlanningError
from hstraj.optimize.base import _check_int, _check_positive, _check_rate, _check_real

#: Largest harmony memory: the literature uses 5 to 100; the memory (hms x variables
#: floats) and its initial evaluations are made at once, so a typo of 10**10 would ask numpy
#: for tens of gigabytes.
MAX_HMS = 100_000


@dataclass(frozen=True)
class HarmonyOptions:
    """Parameters of the harmony search (defaults: the paper's H=10, HMCR=0.95, PAR=0.35, bw=0.1).

    Attributes:
        hms: harmony memory size HMS (the paper's H), 2 to `MAX_HMS` (the memory is
            allocated at once, hms x variables floats).
        hmcr: harmony memory considering rate HMCR in [0, 1].
        par: pitch adjusting rate PAR of ``"hs"`` in [0, 1].
        bw: bandwidth of ``"hs"``: a pitch adjustment moves a variable by ``u * bw``, u uniform
            in [-1, 1) (the paper's ``x ± rand() * bw``), then clips it into its bounds.
        par_min, par_max: PAR of ``"ihs"``/``"nhs"`` rises linearly from par_min to par_max.
            Defaults: 0.35 (the paper's PAR) to 0.99 (Mahdavi et al.'s usual PARmax).
        bw_min, bw_max: bw of ``"ihs"``/``"nhs"`` falls exponentially from bw_max to bw_min.
            Defaults: 0.1 (the paper's bw) to 1e-4 (1000 times finer, for fine tuning).
        bw_mode: ``"absolute"``: bw, bw_min, bw_max are in the units of the variables (the
            paper: 0.1 s on intervals in seconds); ``"relative"``: they are fractions of each
            variable's range ``upper - lower``.
        max_iter: number of improvisations NI: the run stops after NI improvisations, and
            the IHS schedule of ``"ihs"``/``"nhs"`` runs over them (PAR and bw of improvisation
            t use t / NI, see `ihs_schedule`). None: NI = max_evals - hms, the improvisations
            max_evals pays for at one evaluation each (so for HS and IHS the evaluation budget
            binds as before; NHS's line search costs more per improvisation and, unless NI is
            set, ends on max_evals before its schedule is done).
        max_evals: model-evaluation budget, ``nfun + ncon``: a cap, separate from NI (None: no
            cap; then max_iter must be set). Never exceeded; must cover the initial memory (hms
            evaluations, or 2 * hms in ``"reject"`` mode).
        stop_below: stop as soon as the best objective is < this value (None: never).
        conv_tol: Step 6: stop when the best and the worst harmony differ by at most conv_tol
            times the variable's range in every variable (0: identical). Default None (off):
            the NHS local search copies points next to X_best into the memory, so best and
            worst meet within a few dozen to about a hundred improvisations, even with
            conv_tol=0, long before the search is done (`benchmarks/step6.py`).
        constraint_mode: ``"penalty"``: func handles infeasible points itself (returns a
            penalised value or inf) and ``feasible`` only steers the NHS local search;
            ``"reject"``: a harmony with ``feasible(x)`` False is rejected without calling
            func (it scores +inf and never enters the memory).
        ls_step: NHS: initial StepSize of the line search, as a multiple of D (1.0: the first
            trial point is X_best itself).
        ls_min_step: NHS: StepSize is "small enough" once it is <= this (default 2**-10: ten
            halvings, the end point lies within 0.1 % of |D| of the feasible boundary).
        ls_max_evals: NHS: at most this many model evaluations per line search.
        ls_improve: NHS with a ``feasible`` predicate or ``feasible_below``: also require
            every accepted step to lower func (hstraj's reading). False: feasibility alone, as
            the paper's pseudo-code is written ("X' satisfies the constraints"); with a
            ``feasible`` predicate func is then called once, at the end point. Without either,
            improvement is always required.
        ls_batch: NHS with ``batch_func`` and no ``feasible``: evaluate up to this many
            consecutive forward steps of the line search in one batch call (1: one at a time,
            as in the paper; more trades wasted evaluations past the boundary for fewer calls).
    """

    hms: int = 10
    hmcr: float = 0.95
    par: float = 0.35
    bw: float = 0.1
    par_min: float = 0.35
    par_max: float = 0.99
    bw_min: float = 1e-4
    bw_max: float = 0.1
    bw_mode: Literal["absolute", "relative"] = "absolute"
    max_iter: int | None = None
    max_evals: int | None = 20_000
    stop_below: float | None = None
    conv_tol: float | None = None
    constraint_mode: Literal["penalty", "reject"] = "penalty"
    ls_step: float = 1.0
    ls_min_step: float = 2.0**-10
    ls_max_evals: int = 100
    ls_improve: bool = True
    ls_batch: int = 1

    def __post_init__(self) -> None:
        _check_int(self.hms, "hms (harmony memory size)", 2)
        if self.hms > MAX_HMS:
            raise PlanningError(
                f"hms (harmony memory size) must be at most {MAX_HMS}, got {self.hms!r} (the "
                "paper's is 10; the memory is allocated at once)"
            )
        _check_rate(self.hmcr, "hmcr")
        _check_rate(self.par, "par")
        _check_rate(self.par_min, "par_min")
        _check_rate(self.par_max, "par_max")
        if self.par_min > self.par_max:
            raise PlanningError(
                f"par_min ({self.par_min}) must not exceed par_max ({self.par_max})"
            )
        _check_positive(self.bw, "bw (bandwidth)")
        _check_positive(self.bw_min, "bw_min")
        _check_positive(self.bw_max, "bw_max")
        if self.bw_min > self.bw_max:
            raise PlanningError(f"bw_min ({self.bw_min}) must not exceed bw_max ({self.bw_max})")
        if self.bw_mode not in ("absolute", "relative"):
            raise PlanningError(f"bw_mode must be 'absolute' or 'relative', got {self.bw_mode!r}")
        if self.max_iter is not None:
            _check_int(self.max_iter, "max_iter", 1)
        if self.max_evals is not None:
            need = self.hms * (2 if self.constraint_mode == "reject" else 1)
            _check_int(self.max_evals, "max_evals", 1)
            if self.max_evals < need:
                raise PlanningError(
                    f"max_evals={self.max_evals} cannot even fill the harmony memory, which "
                    f"takes {need} evaluations (hms={self.hms}); raise max_evals or lower hms"
                )
        if self.max_iter is None and self.max_evals is None:
            raise PlanningError("set max_iter or max_evals (or both), or the run never ends")
        if self.stop_below is not None:
            v = _check_real(self.stop_below, "stop_below")
            if math.isnan(v):
                raise PlanningError("stop_below must be a number or None, got NaN")
        if self.conv_tol is not None:
            v = _check_real(self.conv_tol, "conv_tol")
            if not (v >= 0.0 and math.isfinite(v)):
                raise PlanningError(f"conv_tol must be a finite number >= 0 or None, got {v}")
        if self.constraint_mode not in ("penalty", "reject"):
            raise PlanningError(
                f"constraint_mode must be 'penalty' or 'reject', got {self.constraint_mode!r}"
            )
        _check_positive(self.ls_step, "ls_step")
        _check_positive(self.ls_min_step, "ls_min_step")
        if self.ls_min_step > self.ls_step:
            raise PlanningError(
                f"ls_min_step ({self.ls_min_step}) must not exceed ls_step ({self.ls_step})"
            )
        _check_int(self.ls_max_evals, "ls_max_evals", 1)
        if not isinstance(self.ls_improve, (bool, np.bool_)):
            raise PlanningError(f"ls_improve must be True or False, got {self.ls_improve!r}")
        _check_int(self.ls_batch, "ls_batch", 1)


def improvisation_budget(opts: HarmonyOptions) -> int:
    """NI of a run with these options: ``max_iter``, else ``max_evals - hms`` (at least 1)."""
    if opts.max_iter is not None:
        return int(opts.max_iter)
    return max(int(opts.max_evals) - opts.hms, 1)  # type: ignore[arg-type]


def ihs_schedule(opts: HarmonyOptions, t: ArrayLike, ni: int | None = None) -> tuple[Any, Any]:
    """PAR and bw of the IHS schedule at improvisation t (Mahdavi et al. 2007).

    ``PAR(t) = PAR_min + (PAR_max - PAR_min) t / NI`` and
    ``bw(t) = bw_max exp(ln(bw_min / bw_max) t / NI)``, t = 0 for the first improvisation;
    t / NI is clipped to [0, 1].

    Args:
        opts: the options (par_min, par_max, bw_min, bw_max; NI from max_iter or max_evals).
        t: improvisation index (0-based), int or array.
        ni: the number of improvisations NI; None: `improvisation_budget` of opts.

    Returns:
        (PAR, bw), each shaped like t; bw in the unit of ``bw_mode``.
    """
    n = improvisation_budget(opts) if ni is None else int(ni)
    frac = np.clip(np.asarray(t, dtype=float) / n, 0.0, 1.0)
    par = opts.par_min + (opts.par_max - opts.par_min) * frac
    bw = opts.bw_max * np.exp(math.log(opts.bw_min / opts.bw_max) * frac)
    return par, bw


__all__ = ["MAX_HMS", "HarmonyOptions", "ihs_schedule", "improvisation_budget"]
