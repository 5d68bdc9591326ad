"""`HarmonyOptions`: the parameters of the harmony searches, checked when they are made.

Used by :mod:`hstraj.optimize.harmony` (``hs``, ``ihs``, ``nhs``) and by `hstraj.solve` as
the options class of those methods.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from hstraj.errors import PlanningError
from hstraj.optimize.base import _check_int, _check_positive, _check_rate, _check_real

__all__ = ["HarmonyOptions"]


@dataclass(frozen=True)
class HarmonyOptions:
    """Parameters of the harmony search (defaults: the paper's H=10, HMCR=0.95, PAR=0.35, bw=0.1).

    Attributes:
        hms: harmony memory size HMS (the paper's H), >= 2.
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
        max_iter: improvisation budget NI (None: no limit; then max_evals must be set).
        max_evals: model-evaluation budget, ``nfun + ncon`` (None: no limit; then max_iter
            must be set). Never exceeded; must cover the initial memory (hms evaluations, or
            2 * hms in ``"reject"`` mode). The IHS schedule runs over whichever budget binds.
        stop_below: stop as soon as the best objective is < this value (None: never).
        conv_tol: Step 6: stop when the best and the worst harmony differ by at most conv_tol
            times the variable's range in every variable (0: identical). Default None (off):
            the NHS local search copies points next to X_best into the memory, so best and
            worst meet within about hms iterations, long before the search is done (on the
            test problems NHS then stops 10-1000 times short of the optimum).
        constraint_mode: ``"penalty"``: func handles infeasible points itself (returns a
            penalised value or inf) and ``feasible`` only steers the NHS local search;
            ``"reject"``: a harmony with ``feasible(x)`` False is rejected without calling
            func (it scores +inf and never enters the memory).
        ls_step: NHS: initial StepSize of the line search, as a multiple of D (1.0: the first
            trial point is X_best itself).
        ls_min_step: NHS: StepSize is "small enough" once it is <= this (default 2**-10: ten
            halvings, the end point lies within 0.1 % of |D| of the feasible boundary).
        ls_max_evals: NHS: at most this many model evaluations per line search.
        ls_improve: NHS with a ``feasible`` predicate: also require every accepted step to
            lower func. Needed for a non-linear objective; for a linear one (the timing
            problem's total time) it is implied along D and False saves one func call per
            trial point (func is then called once, at the end point). Without ``feasible``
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
