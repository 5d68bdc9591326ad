"""Named presets: whole planner configurations chosen by one name.

``preset="paper"`` (``--preset paper`` on the command line) is the literal configuration of
Chen et al. (2013): the settings of its Section 5 and the plainest reading of its pseudo-code
(Sec. 4), point by point in ``docs/paper-preset.md``. In short:

- the paper's methods only: ``"nhs"`` (its new HS, the default), ``"hs"`` and ``"sqp"``;
- quintic B-spline, the intervals themselves as the variables (``limit_mode="penalty"``:
  no time scaling, which is hstraj's);
- H = 10, HMCR = 0.95, PAR = 0.35, bw = 0.1 s, *constant* for HS and for the new HS (Sec. 5
  gives one value of each "for HS and new HS"), so NHS = HS + the local search;
- the NHS line search accepts a trial point when it "satisfies the constraints" (feasibility
  alone, ``ls_improve=False``), not when it also improves the total time;
- Step 6 ("best close to worst") off, as in every hstraj run: it ends the search within
  about a hundred improvisations in every reading (``benchmarks/results/step6.md``), and
  the paper's Table V runs stop on ``T < 6.3 s`` instead;
- SQP from the paper's start {2.0, ...} s (`hstraj.methods.PAPER_SQP_START`, also the
  default without a preset).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from hstraj.errors import PlanningError
from hstraj.optimize.harmony import HarmonyOptions

#: The paper's Section 5 numbers.
PAPER_HMS = 10
PAPER_HMCR = 0.95
PAPER_PAR = 0.35
PAPER_BW = 0.1  # [s], on intervals in seconds


@dataclass(frozen=True)
class Preset:
    """A named planner configuration.

    Attributes:
        name: the preset's name.
        methods: the methods it covers; the first is its default.
        spline: its spline ("quintic" or "cubic"), used when none is named.
        limit_mode: its limit mode, used when none is named.
        options: harmony-search options (the budgets are set by the planner).
        summary: one line for ``--help`` and messages.
    """

    name: str
    methods: tuple[str, ...]
    spline: str
    limit_mode: str
    options: HarmonyOptions
    summary: str

    @property
    def method(self) -> str:
        """The preset's default method."""
        return self.methods[0]

    def check_method(self, method: str) -> None:
        """Raise `PlanningError` if ``method`` is not one of the preset's."""
        if method not in self.methods:
            raise PlanningError(
                f"preset {self.name!r} covers the methods {', '.join(self.methods)}; "
                f"{method!r} is not one of them (drop the preset to use it)"
            )


PAPER = Preset(
    name="paper",
    methods=("nhs", "hs", "sqp"),
    spline="quintic",
    limit_mode="penalty",
    options=HarmonyOptions(
        hms=PAPER_HMS,
        hmcr=PAPER_HMCR,
        par=PAPER_PAR,
        bw=PAPER_BW,
        # One PAR and one bw "for HS and new HS" (Sec. 5): no IHS schedule.
        par_min=PAPER_PAR,
        par_max=PAPER_PAR,
        bw_min=PAPER_BW,
        bw_max=PAPER_BW,
        bw_mode="absolute",
        conv_tol=None,
        constraint_mode="penalty",
        ls_improve=False,
    ),
    summary="the paper's settings, read literally (docs/paper-preset.md)",
)

#: Every preset by name.
PRESETS: dict[str, Preset] = {PAPER.name: PAPER}


def get_preset(name: str) -> Preset:
    """The preset called ``name``; `PlanningError` listing the known ones if there is none."""
    try:
        return PRESETS[name]
    except (KeyError, TypeError):
        raise PlanningError(
            f"unknown preset {name!r}; known presets: {', '.join(sorted(PRESETS))}"
        ) from None


@dataclass(frozen=True)
class Settings:
    """What a planner call runs with once its preset (if any) is applied.

    Attributes:
        method, spline, limit_mode: as `hstraj.plan` takes them (None where the caller left
            it to the layer below: `hstraj.solve` takes spline and limit mode from its problem).
        preset: the preset's name, or None.
    """

    method: str
    spline: str | None
    limit_mode: str | None
    preset: str | None


def resolve(
    preset: str | None,
    *,
    method: str | None,
    spline: str | None = None,
    limit_mode: str | None = None,
    default_method: str,
    default_spline: str | None = None,
    default_limit_mode: str | None = None,
) -> Settings:
    """Fill the arguments a caller left at None from the preset, else from the defaults.

    An argument given explicitly always wins; a preset only refuses a method it does not
    cover. Harmony-search options come from `options_for` (the caller's options win there
    too).

    Raises:
        PlanningError: unknown preset, or a method the preset does not cover.
    """
    if preset is None:
        return Settings(
            method=default_method if method is None else method,
            spline=default_spline if spline is None else spline,
            limit_mode=default_limit_mode if limit_mode is None else limit_mode,
            preset=None,
        )
    p = get_preset(preset)
    chosen = p.method if method is None else method
    p.check_method(chosen)
    return Settings(
        method=chosen,
        spline=p.spline if spline is None else spline,
        limit_mode=p.limit_mode if limit_mode is None else limit_mode,
        preset=p.name,
    )


def options_for(preset: str | None, options_class: type, options: Any) -> Any:
    """The options a method runs with: the caller's, else the preset's (if of that class)."""
    if options is not None or preset is None:
        return options
    p = get_preset(preset)
    return p.options if isinstance(p.options, options_class) else None


__all__ = ["PAPER", "PRESETS", "Preset", "Settings", "get_preset", "options_for", "resolve"]
