"""Profile plots: position, velocity, acceleration and jerk of every joint against the limits.

The layout is the paper's (Chen et al. 2013, Figs. 4-7): one panel per joint (columns)
and per quantity (rows). Values are shown in degrees, since people read joint angles in
degrees; the library itself works in radians. Limits are dashed red lines, via times are
dotted grey lines, and via points are dots on the position panels.

matplotlib is imported inside the functions (Agg canvas, no display needed); figures are
plain :class:`matplotlib.figure.Figure` objects, not registered with pyplot, so nothing
stays open after they are dropped.
"""

from __future__ import annotations

import functools
import math
import os
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from hstraj.errors import OutputError
from hstraj.io.atomic import atomic_path

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from hstraj.timing.constraints import Constraint
    from hstraj.timing.limits import Limits
    from hstraj.trajectory import Trajectory

FloatArray = NDArray[np.float64]

__all__ = ["FORMATS", "QUANTITIES", "plot_comparison", "plot_profiles", "plain_text"]

#: Rows of the grid: (name, derivative order, unit shown).
QUANTITIES = (
    ("position", 0, "°"),
    ("velocity", 1, "°/s"),
    ("acceleration", 2, "°/s²"),
    ("jerk", 3, "°/s³"),
)

LIMIT_STYLE: dict[str, Any] = {
    "color": "tab:red",
    "linestyle": "--",
    "linewidth": 1.0,
    "alpha": 0.8,
}
VIA_STYLE: dict[str, Any] = {"colors": "0.55", "linestyles": ":", "linewidths": 0.8}
# 100 dpi: a 1720 x 900 PNG for six joints; drawing it is most of what `hstraj demo` costs.
DPI = 100
LINE_STYLES = ("-", "-.", "--", ":")
LINE_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:purple")
_SPLINE_NAMES = {3: "cubic", 5: "quintic"}


def plain_text(text: object) -> str:
    """Make ``text`` print literally in matplotlib: escape ``$`` so it cannot start mathtext.

    Characters that none of matplotlib's fonts for text can draw (a CJK or emoji case name
    with the default DejaVu Sans) become ``?``: matplotlib would draw an empty box and warn
    once per character and file.
    """
    out = str(text).replace("$", r"\$")
    if out.isascii():
        return out
    drawable = _drawable_codepoints()
    return "".join(c if ord(c) in drawable or not c.isprintable() else "?" for c in out)


@functools.cache
def _drawable_codepoints() -> frozenset[int]:
    """Code points of the fonts matplotlib uses for text now (its fallback list included)."""
    from matplotlib import font_manager
    from matplotlib.ft2font import FT2Font

    prop = font_manager.FontProperties()
    finder = getattr(font_manager.fontManager, "_find_fonts_by_props", None)
    paths = finder(prop) if finder is not None else [font_manager.findfont(prop)]
    points: set[int] = set()
    for path in paths:
        try:
            points.update(FT2Font(str(path)).get_charmap())
        except (OSError, RuntimeError):  # an unreadable font: its glyphs are not drawable
            continue
    return frozenset(points)


def _trajectory_of(item: Any) -> Trajectory:
    traj = getattr(item, "trajectory", item)
    for attr in ("duration", "via_times", "joint_names", "degree"):
        if not hasattr(traj, attr):
            raise OutputError(
                f"cannot plot {type(item).__name__}: pass a PlanResult or a Trajectory"
            )
    return traj


def _spline_name(item: Any, traj: Trajectory) -> str:
    name = getattr(item, "spline", None)
    if isinstance(name, str) and name:
        return name
    return _SPLINE_NAMES.get(traj.degree, f"degree-{traj.degree}")


def _dense(traj: Trajectory, per_piece: int = 60) -> tuple[FloatArray, list[FloatArray]]:
    """Times and the four derivatives, sampled piece by piece between the breakpoints.

    Each piece is sampled from its start up to just before its end, so the jumps of a
    cubic's jerk at the knots show as vertical steps instead of being smeared.
    """
    duration = traj.duration
    # every polynomial piece (the end-knot cubic has pieces inside its first and last
    # intervals), else the B-spline's knots, else the via times
    knots = getattr(traj.spline, "breakpoints", getattr(traj.spline, "knots", None))
    breaks = np.asarray(traj.via_times, dtype=float) if knots is None else np.asarray(knots)
    breaks = np.unique(np.clip(np.concatenate([breaks, [0.0, duration]]), 0.0, duration))
    pieces = []
    for a, b in zip(breaks[:-1], breaks[1:], strict=True):
        if b - a <= 1e-12 * max(1.0, duration):
            continue
        inner = np.linspace(a, b, per_piece + 1)[:-1]
        pieces.append(np.append(inner, b - 1e-9 * (b - a)))
    t = np.concatenate(pieces + [np.array([duration])])
    return t, [traj(t, order) for order in range(4)]


def _limit_values(limits: Any, n_joints: int) -> dict[str, list[tuple[float, ...]]]:
    """Per quantity, the limit values [deg...] to draw for each joint.

    Every constraint that names a profile (`Constraint.limit_lines`) adds its finite bounds.
    """
    out: dict[str, list[tuple[float, ...]]] = {q[0]: [()] * n_joints for q in QUANTITIES}
    if limits is None:
        return out
    if getattr(limits, "torque", None) is not None:  # a Limits: its torque row is drawn apart
        limits = replace(limits, torque=None)
    items = limits.constraints() if hasattr(limits, "constraints") else limits
    try:
        items = list(items)
    except TypeError:
        raise OutputError(
            f"cannot plot limits of type {type(limits).__name__}: pass a Limits or a list of "
            "constraints"
        ) from None
    by_order = {order: name for name, order, _ in QUANTITIES}
    for c in items:
        lines = c.limit_lines() if hasattr(c, "limit_lines") else None
        if lines is None or lines[0] not in by_order:
            continue
        order, lower, upper = lines
        vals: list[list[float]] = [[] for _ in range(n_joints)]
        for bound in (lower, upper):
            if bound is None:
                continue
            arr = np.asarray(bound, dtype=float)
            if arr.shape != (n_joints,):
                raise OutputError(
                    f"cannot plot: the limits are for {arr.shape[0] if arr.ndim else 1} "
                    f"joints, the trajectory has {n_joints}"
                )
            for j in range(n_joints):
                if math.isfinite(float(arr[j])):
                    vals[j].append(math.degrees(float(arr[j])))
        name = by_order[order]
        out[name] = [tuple(old) + tuple(new) for old, new in zip(out[name], vals, strict=True)]
    return out


# A joint whose position samples spread less than this [deg] (relative to its angle, at
# least 1 deg) does not move: what remains is rounding noise of the spline, drawn as flat
# lines (its value, and zero derivatives) rather than as motion with an offset label.
_AT_REST = 1e-6


def _flat_value(data: FloatArray, tol: float = _AT_REST) -> float | None:
    """The value of samples that do not change (0 for noise around 0), else None."""
    lo, hi = float(np.min(data)), float(np.max(data))
    size = max(1.0, abs(lo), abs(hi))
    if hi - lo > tol * size:
        return None
    mid = 0.5 * (lo + hi)
    return 0.0 if abs(mid) <= tol * size else mid


def _drawn(values: list[FloatArray], order: int, joint: int) -> FloatArray:
    """Samples of one joint and derivative [deg...] to draw: flat if the joint is at rest."""
    data = np.degrees(values[order][:, joint])
    rest = _flat_value(np.degrees(values[0][:, joint]))
    if rest is None:
        return data
    return np.full_like(data, rest if order == 0 else 0.0)


def _draw_limits(ax: Axes, quantity: str, values: tuple[float, ...], data: FloatArray) -> None:
    for value in values:
        line = ax.axhline(value, **LIMIT_STYLE)
        line.set_gid(f"limit:{quantity}")
    flat = _flat_value(data)  # a joint at rest: a readable scale around its value
    lo, hi = (flat, flat) if flat is not None else (float(np.min(data)), float(np.max(data)))
    pad = 0.15 * max(hi - lo, 1e-9) if flat is None else max(1.0, 0.05 * abs(flat))
    if quantity == "position":
        # joint ranges (e.g. +-185 deg) dwarf the motion: keep the view on the motion and
        # name the range in the corner when a bound is out of view
        view = (lo - pad, hi + pad)
        ax.set_ylim(*view)
        hidden = [v for v in values if not view[0] <= v <= view[1]]
        if hidden:
            ax.text(
                0.02,
                0.97,
                "range " + ", ".join(f"{v:.0f}°" for v in sorted(values)),
                transform=ax.transAxes,
                fontsize=7,
                va="top",
                color=LIMIT_STYLE["color"],
            )
    elif values:
        top = max(max(abs(v) for v in values), abs(lo), abs(hi))
        ax.set_ylim(-1.12 * top, 1.12 * top)
    elif flat is not None:
        ax.set_ylim(lo - pad, hi + pad)


# Fixed margins [in] instead of matplotlib's constrained layout, which measured every tick
# label of the 4 x n axes twice per saved file and took half of `hstraj demo`'s time.
_MARGINS = {"left": 0.85, "right": 0.2, "top": 0.6, "bottom": 0.75}
_GAPS = {"wspace": 0.32, "hspace": 0.12}  # fractions of the mean axes width / height


def _grid(
    n_joints: int, joint_names: Sequence[str], extra: Sequence[tuple[str, str]] = ()
) -> tuple[Figure, NDArray[Any]]:
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    rows = [(q[0], q[2]) for q in QUANTITIES] + list(extra)
    width, height = 1.0 + 2.7 * n_joints, 2.25 * len(rows)
    fig = Figure(figsize=(width, height))
    fig.subplots_adjust(
        left=_MARGINS["left"] / width,
        right=1.0 - _MARGINS["right"] / width,
        top=1.0 - _MARGINS["top"] / height,
        bottom=_MARGINS["bottom"] / height,
        **_GAPS,
    )
    axes = fig.subplots(len(rows), n_joints, sharex=True, squeeze=False)
    for j, name in enumerate(joint_names):
        axes[0, j].set_title(plain_text(name), fontsize=10)
        axes[-1, j].set_xlabel("time [s]")
    for i, (quantity, unit) in enumerate(rows):
        axes[i, 0].set_ylabel(f"{quantity} [{unit}]")
    for ax in axes.flat:
        ax.grid(True, linewidth=0.3, alpha=0.5)
        ax.tick_params(labelsize=8)
        # few ticks: creating and drawing tick objects is most of a figure's cost
        ax.yaxis.set_major_locator(MaxNLocator(nbins=4))
    axes[0, 0].xaxis.set_major_locator(MaxNLocator(nbins=4))  # shared by every column
    return fig, axes


FORMATS = ("png", "svg")


def _check_formats(formats: Sequence[str]) -> tuple[str, ...]:
    chosen = tuple(formats) if not isinstance(formats, str) else (formats,)
    bad = [f for f in chosen if f not in FORMATS]
    if bad or not chosen:
        raise OutputError(f"formats must be a non-empty choice of {FORMATS}, got {formats!r}")
    return chosen


def _save(fig: Figure, path: str | os.PathLike[str], formats: Sequence[str]) -> list[Path]:
    """Write ``<stem>.<format>`` for each format atomically; return the paths."""
    target = Path(path)
    stem = target.with_suffix("") if target.suffix.lower() in (".png", ".svg") else target
    written = []
    for fmt in _check_formats(formats):
        out = stem.with_name(f"{stem.name}.{fmt}")
        with atomic_path(out) as temp:
            fig.savefig(temp, format=fmt, dpi=DPI)
        written.append(out)
    return written


def plot_profiles(
    result_or_traj: Any,
    limits: Limits | Sequence[Constraint] | None = None,
    path: str | os.PathLike[str] | None = None,
    *,
    title: str | None = None,
    formats: Sequence[str] = ("png",),
) -> Figure:
    """Plot position, velocity, acceleration and jerk of every joint (Figs. 4-7 layout).

    Args:
        result_or_traj: a ``PlanResult`` (its ``trajectory``, ``limits``, ``case_name``,
            ``spline`` and ``method`` are used) or a ``Trajectory``.
        limits: limits to draw as dashed lines, a `Limits` or a list of constraints
            (velocity, acceleration, jerk as +-limit, position range when given, and any
            constraint's `limit_lines`); default: the result's constraints or limits.
        path: when given, the figure is written to ``<stem>.png`` (and ``<stem>.svg`` with
            ``formats``; a ``.png``/``.svg`` suffix on ``path`` is replaced, any other kept).
        title: figure title; default names the case, spline, method and total time.
        formats: the files to write at ``path``: "png" (default), "svg" or both (an SVG of
            the 24 axes takes as long to write as the PNG).

    Returns:
        The figure: ``4 x n_joints`` axes, row-major (position, velocity, acceleration,
        jerk), in degrees; a fifth row of joint torques [N m] (forces [N] for prismatic
        joints) against their limits when the plan has a torque constraint.

    Raises:
        OutputError: bad input or a file cannot be written.
    """
    traj = _trajectory_of(result_or_traj)
    if limits is None:
        limits = getattr(result_or_traj, "constraints", None) or getattr(
            result_or_traj, "limits", None
        )
    names = traj.joint_names
    n = len(names)
    limit_values = _limit_values(limits, n)
    t, values = _dense(traj)
    via_t = np.asarray(traj.via_times, dtype=float)
    via_q = np.degrees(np.asarray(traj.via_points, dtype=float))

    torque = _torque_constraint(result_or_traj)
    fig, axes = _grid(n, names, [("torque", "N m, N")] if torque is not None else [])
    if torque is not None:
        _torque_row(axes[len(QUANTITIES)], t, torque, values, via_t)
    for i, (quantity, order, _) in enumerate(QUANTITIES):
        for j in range(n):
            ax = axes[i, j]
            # one collection for the via times of an axes (one artist to draw, not n_via)
            ax.vlines(via_t, 0.0, 1.0, transform=ax.get_xaxis_transform(), gid="via",
                      **VIA_STYLE)
            drawn = _drawn(values, order, j)
            ax.plot(t, drawn, color=LINE_COLORS[0], linewidth=1.3, gid="profile")
            if order == 0:
                ax.plot(via_t, via_q[:, j], "o", color="k", markersize=3.5, gid="via_points")
            _draw_limits(ax, quantity, limit_values[quantity][j], drawn)
            ax.set_xlim(0.0, traj.duration)

    if title is None:
        parts = []
        case = getattr(result_or_traj, "case_name", None)
        if case:
            parts.append(str(case))
        spline = _spline_name(result_or_traj, traj) + " B-spline"
        method = getattr(result_or_traj, "method", None)
        parts.append(f"{spline}, {method}" if method else spline)
        title = " — ".join(parts) + f":  T = {traj.duration:.4f} s"
    fig.suptitle(plain_text(title))
    if limits is not None:
        fig.supxlabel(
            "dashed: limits    dotted: via times    dots: via points", fontsize=8, color="0.35"
        )
    if path is not None:
        _save(fig, path, formats)
    return fig


def _torque_constraint(item: Any) -> Any:
    """The plan's torque constraint (it holds the inverse dynamics), or None."""
    from hstraj.timing.torque import TorqueLimit

    found = [c for c in getattr(item, "constraints", ()) if isinstance(c, TorqueLimit)]
    return found[0] if found else None


def _torque_row(
    axes: NDArray[Any], t: FloatArray, torque: Any, values: list[FloatArray], via_t: FloatArray
) -> None:
    """Joint torques [N m] (forces [N]) at the dense samples against +-limit."""
    tau = np.asarray(torque.inverse_dynamics(values[0], values[1], values[2]), dtype=float)
    for j, ax in enumerate(axes):
        ax.vlines(via_t, 0.0, 1.0, transform=ax.get_xaxis_transform(), gid="via", **VIA_STYLE)
        ax.plot(t, tau[:, j], color=LINE_COLORS[0], linewidth=1.3, gid="profile")
        limit = float(torque.limit[j])
        bounds = (-limit, limit) if math.isfinite(limit) else ()
        _draw_limits(ax, "torque", bounds, tau[:, j])
        ax.set_xlim(0.0, float(t[-1]))


def plot_comparison(
    results: Sequence[Any],
    path: str | os.PathLike[str] | None = None,
    *,
    limits: Limits | Sequence[Constraint] | None = None,
    labels: Sequence[str] | None = None,
    formats: Sequence[str] = ("png",),
) -> Figure:
    """Overlay several trajectories (e.g. cubic against quintic) as in Figs. 4-7 of the paper.

    Args:
        results: ``PlanResult`` objects or ``Trajectory`` objects over the same joints
            (one to four).
        path: when given, written to ``<stem>.png`` (and ``.svg``, see ``formats``).
        limits: limits to draw (as in `plot_profiles`); default: the first result's.
        labels: legend labels; default: spline name (``result.spline`` or the degree).
            The total time is always appended.
        formats: the files to write at ``path``: "png" (default), "svg" or both.

    Returns:
        The figure: ``4 x n_joints`` axes, one line style per result, a legend with each
        total time.

    Raises:
        OutputError: no results, more than four, different joints, or a write failure.
    """
    items = list(results)
    if not 1 <= len(items) <= len(LINE_STYLES):
        raise OutputError(
            f"plot_comparison takes 1 to {len(LINE_STYLES)} results, got {len(items)}"
        )
    trajs = [_trajectory_of(item) for item in items]
    names = trajs[0].joint_names
    for traj in trajs[1:]:
        if traj.joint_names != names:
            raise OutputError(
                "cannot compare trajectories over different joints: "
                f"{list(names)} vs {list(traj.joint_names)}"
            )
    if labels is not None and len(labels) != len(items):
        raise OutputError(f"{len(labels)} labels for {len(items)} results")
    if limits is None:
        limits = getattr(items[0], "constraints", None) or getattr(items[0], "limits", None)
    n = len(names)
    limit_values = _limit_values(limits, n)
    dense = [_dense(traj) for traj in trajs]

    fig, axes = _grid(n, names)
    t_end = max(traj.duration for traj in trajs)
    for i, (quantity, order, _) in enumerate(QUANTITIES):
        for j in range(n):
            stacked = np.concatenate([_drawn(v, order, j) for _, v in dense])
            ax = axes[i, j]
            for k, (traj, (t, values)) in enumerate(zip(trajs, dense, strict=True)):
                style = {"color": LINE_COLORS[k], "linestyle": LINE_STYLES[k], "linewidth": 1.3}
                ax.plot(t, _drawn(values, order, j), gid=f"profile:{k}", **style)
                if order == 0:
                    ax.plot(
                        traj.via_times,
                        np.degrees(traj.via_points[:, j]),
                        "o",
                        color=LINE_COLORS[k],
                        markersize=3.0,
                        gid=f"via_points:{k}",
                    )
            _draw_limits(ax, quantity, limit_values[quantity][j], stacked)
            ax.set_xlim(0.0, t_end)

    handles = [
        line for line in axes[0, 0].get_lines() if str(line.get_gid()).startswith("profile:")
    ]
    legend = []
    for k, (item, traj) in enumerate(zip(items, trajs, strict=True)):
        base = labels[k] if labels is not None else _spline_name(item, traj)
        legend.append(plain_text(f"{base}:  T = {traj.duration:.4f} s"))
    fig.legend(handles, legend, loc="lower center", bbox_to_anchor=(0.5, 0.0),
               ncols=len(legend), fontsize=9, frameon=False)
    case = getattr(items[0], "case_name", None)
    head = f"{case} — " if case else ""
    kinds = " vs ".join(_spline_name(i, t) for i, t in zip(items, trajs, strict=True))
    fig.suptitle(plain_text(f"{head}{kinds} B-spline trajectories (dashed red: limits)"))
    if path is not None:
        _save(fig, path, formats)
    return fig
