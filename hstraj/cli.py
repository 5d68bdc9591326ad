"""The ``hstraj`` command line: ``hstraj plan``, ``hstraj demo``, ``hstraj ik``.

Errors print one line on stderr and exit with status 2 (1 for an infeasible plan, 130 when
interrupted by SIGINT, 143 by SIGTERM: both leave no partial file); ``--debug`` shows the
traceback instead. This module imports only the standard library at start-up (the numerical
stack loads inside `main`'s error handling), so an interrupt at start-up is one line too.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn, TextIO

import hstraj
from hstraj._version import __version__
from hstraj.errors import HstrajError, OutputError
from hstraj.io.outputs import (
    DEFAULT_RATE,
    folder_lock,
    prepare_out,
    safe_dirname,
    write_outputs,
)

# Kept equal to hstraj.planner.METHODS / DEFAULT_METHOD (a test checks) so that --help does
# not import the numerical stack.
METHODS = ("tsqp", "nhs", "ihs", "hs", "sqp")
DEFAULT_METHOD = "tsqp"
#: Kept equal to the names in hstraj.presets.PRESETS (a test checks).
PRESETS = ("paper",)
SPLINES = ("quintic", "cubic", "cubic-paper")  # = hstraj.planner.SPLINES (a test checks)
SPLINE_HELP = ("spline form (default: quintic, or the preset's); cubic meets the boundary "
               "velocities and accelerations (two extra knots), cubic-paper is the paper's "
               "(knots at the via points only: boundary velocities only)")
# What the commands report (summary, files written) goes through the hstraj logger:
# --quiet shows warnings only, --verbose adds the library's DEBUG messages.
_log = logging.getLogger("hstraj.cli")
MAX_RATE = 1e6  # [Hz] --rate bounds: beyond them a rate is a typo, not a controller
MIN_RATE = 1e-3
MAX_EVALS = 10**9


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised like SIGINT's KeyboardInterrupt so that the same clean-up runs."""


def _rate(text: str) -> float:
    value = _positive_float(text)
    if not MIN_RATE <= value <= MAX_RATE:
        raise argparse.ArgumentTypeError(
            f"must be at least {MIN_RATE:g} and at most {MAX_RATE:g} Hz, got {text}"
        )
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text}")
    if value > MAX_EVALS:
        raise argparse.ArgumentTypeError(f"must be at most {MAX_EVALS:g}, got {text}")
    return value


def _nonnegative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def _add_planning_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--method", choices=list(METHODS), default=None,
                   help="optimizer (default: tsqp, hstraj's time-scaled SQP, or the preset's; "
                        "nhs is the paper's new harmony search, sqp its SQP baseline)")
    p.add_argument("--preset", choices=list(PRESETS), default=None,
                   help="paper: the paper's settings read literally (method nhs, penalty "
                        "mode, constant PAR/bw; see docs/paper-preset.md); options given "
                        "explicitly win")
    p.add_argument("--polish", action="store_true",
                   help="refine a harmony search's best timing with tsqp at the end")
    p.add_argument("--seed", type=_nonnegative_int, default=1,
                   help="random seed; the same seed gives the same plan (default: 1)")
    p.add_argument("--max-evals", type=_positive_int, default=20_000,
                   help="budget of candidate evaluations, a cap (default: 20000)")
    p.add_argument("--max-iter", type=_positive_int, default=None, metavar="NI",
                   help="improvisations NI of a harmony search, the clock of the IHS schedule "
                        "(default: what --max-evals pays for at one evaluation each)")
    p.add_argument("--stop-below", type=_positive_float, default=None, metavar="T",
                   help="stop once the total time is below T seconds (the paper's Table V rule)")
    p.add_argument("--limit-mode", choices=["scaled", "penalty"], default=None,
                   help="scaled: time-scale every candidate onto its limits (default); "
                        "penalty: the intervals themselves, infeasible candidates penalised "
                        "(hstraj's reading of the paper; the preset's)")
    p.add_argument("--rate", type=_rate, default=DEFAULT_RATE, metavar="HZ",
                   help="sample rate of trajectory.csv/json (default: 250 Hz; 0.001 to 1e6)")
    p.add_argument("--no-html", action="store_true", help="skip animation.html")
    p.add_argument("--no-plots", action="store_true", help="skip the plots (profiles.png)")
    p.add_argument("--svg", action="store_true",
                   help="write the plots as SVG too (profiles.svg, comparison.svg)")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    p.add_argument("--verbose", action="store_true",
                   help="log more (robot, IK, each stage's time, each file) on stderr")
    p.add_argument("--debug", action="store_true", help="show tracebacks on errors")


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (``hstraj: error: ...``, exit status 2), like ours."""

    def error(self, message: str) -> NoReturn:
        """Print the problem on one line and exit with status 2."""
        self.exit(2, f"hstraj: error: {_one_line(message)} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``hstraj`` command."""
    parser = _Parser(
        prog="hstraj",
        description="Minimum-time B-spline joint trajectories through via points "
                    "(harmony search, Chen et al. 2013).",
    )
    parser.add_argument("--version", action="version", version=f"hstraj {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("plan", help="plan a case file into result.json, samples, plots, HTML")
    p.add_argument("case", type=Path, help="the case file (TOML)")
    p.add_argument("--spline", choices=list(SPLINES), default=None,
                   help=SPLINE_HELP)
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="output folder (default: ./hstraj-out/<case name>/)")
    p.add_argument("--bag", type=Path, default=None, metavar="DIR",
                   help="also write a ROS 2 bag (trajectory_msgs/msg/JointTrajectory on "
                        "/joint_trajectory) into the new folder DIR; needs rosbags")
    _add_planning_options(p)

    d = sub.add_parser("demo", help="plan the shipped QH165 case, cubic and quintic")
    d.add_argument("--out", type=Path, default=Path("hstraj-out") / "demo", metavar="DIR",
                   help="output folder (default: ./hstraj-out/demo/)")
    _add_planning_options(d)

    b = sub.add_parser("batch", help="plan many case files, in parallel or on a Dask cluster")
    b.add_argument("cases", type=Path, nargs="+", metavar="CASE", help="case files (TOML)")
    b.add_argument("--spline", choices=list(SPLINES), default="quintic", help=SPLINE_HELP)
    b.add_argument("--out", type=Path, default=Path("hstraj-out"), metavar="DIR",
                   help="case i goes to DIR/<case name>/, the table to DIR/summary.csv "
                        "(default: ./hstraj-out/)")
    b.add_argument("--jobs", type=_positive_int, default=None, metavar="N",
                   help="local worker processes (default: one per CPU)")
    b.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on this Dask scheduler (e.g. tcp://10.0.0.5:8786) instead of "
                        "local processes; needs pip install 'hstraj[dask]'")
    _add_planning_options(b)

    k = sub.add_parser("ik", help="print the joint via points of a case (inverse kinematics)")
    k.add_argument("case", type=Path, help="the case file (TOML)")
    k.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    args: argparse.Namespace | None = None
    previous: dict[int, Any] = {}
    _RECEIVED.clear()
    hook = sys.unraisablehook
    try:  # the signal handlers too are set inside, so that any interrupt is one line
        sys.unraisablehook = _KeepInterrupts(hook)
        previous = _on_signals()
        if hstraj._INTERRUPTED_WHILE_LOADING:  # an interrupt Python ignored while we loaded
            return _interrupted(signal.SIGINT)
        args = build_parser().parse_args(argv)
        from hstraj.logs import configure_cli_logging

        configure_cli_logging(quiet=getattr(args, "quiet", False),
                              verbose=getattr(args, "verbose", False))
        if args.command == "plan":
            return _cmd_plan(args)
        if args.command == "demo":
            return _cmd_demo(args)
        if args.command == "batch":
            return _cmd_batch(args)
        return _cmd_ik(args)
    except KeyboardInterrupt as exc:  # Terminated (SIGTERM) is one too
        return _interrupted(signal.SIGTERM if isinstance(exc, Terminated) else signal.SIGINT)
    except HstrajError as exc:
        if _RECEIVED:  # an interrupt that a library turned into another error
            return _interrupted(_RECEIVED[0])
        if getattr(args, "debug", False):
            raise
        print(f"hstraj: error: {_one_line(str(exc))}", file=sys.stderr)
        return 2
    except Exception as exc:  # a bug of ours: still one line unless --debug
        if _RECEIVED:  # e.g. numpy's ImportError for an interrupt inside its C import
            return _interrupted(_RECEIVED[0])
        if getattr(args, "debug", False):
            raise
        print(
            f"hstraj: internal error ({type(exc).__name__}: {_one_line(str(exc))}); "
            "rerun with --debug for the traceback",
            file=sys.stderr,
        )
        return 3
    finally:
        _restore_signals(previous)
        sys.unraisablehook = hook


#: Signals received during the current `main` run (an interrupt inside a C extension's
#: import can reach us as that library's ImportError; this says what it was).
_RECEIVED: list[int] = []


def _interrupted(signum: int) -> int:
    what = "terminated" if signum == signal.SIGTERM else "interrupted"
    print(f"hstraj: {what}; no partial file was left behind", file=sys.stderr)
    return 128 + int(signum)


def _on_signals() -> dict[int, Any]:
    """SIGINT raises KeyboardInterrupt and SIGTERM `Terminated`, each noted in `_RECEIVED`.

    Main thread only (elsewhere nothing is set); returns the handlers it replaced.
    """

    def handler(signum: int, frame: Any) -> None:
        _RECEIVED.append(signum)
        if _inside_hook(frame):  # raised there, it would be ignored: later, elsewhere
            _send_again(signum)
            return
        raise Terminated if signum == signal.SIGTERM else KeyboardInterrupt

    previous: dict[int, Any] = {}
    for signum in (signal.SIGINT, signal.SIGTERM):
        try:
            previous[signum] = signal.signal(signum, handler)
        except (ValueError, OSError, AttributeError):  # not the main thread, or no such signal
            pass
    return previous


class _KeepInterrupts:
    """A `sys.unraisablehook` under which an interrupt cannot be lost.

    Python ignores an exception raised where nothing can catch it (a weakref callback, a
    finaliser) and prints it as "Exception ignored in ...". A signal handled there, such as
    importlib's module-lock callback while a module loads (seen under load, a signal 20 ms
    after start), raised KeyboardInterrupt into it: a traceback was printed, and the command
    went on and ended with status 0. This hook, for an interrupt of ours (noted in
    `_RECEIVED`), prints nothing and has the signal sent again (`_send_again`); anything
    else goes to the hook it replaces. While the hook runs, the handler does not raise
    (an exception escaping the hook is ignored too) but sends the signal again
    (`_inside_hook`).
    """

    def __init__(self, fallback: Callable[[Any], object]) -> None:
        self.fallback = fallback

    def __call__(self, unraisable: Any) -> object:
        if isinstance(unraisable.exc_value, KeyboardInterrupt) and _RECEIVED:
            _send_again(_RECEIVED[-1])
            return None
        return self.fallback(unraisable)


def _send_again(signum: int) -> None:
    """Send this process signum again a millisecond from now, from another thread."""
    again = threading.Timer(1e-3, os.kill, (os.getpid(), signum))
    again.daemon = True
    again.start()


def _inside_hook(frame: Any) -> bool:
    """Whether frame runs inside a `_KeepInterrupts` hook (it or a caller)."""
    while frame is not None:
        if frame.f_code is _KeepInterrupts.__call__.__code__:
            return True
        frame = frame.f_back
    return False


def _restore_signals(previous: dict[int, Any]) -> None:
    for signum, handler in previous.items():
        try:
            signal.signal(signum, handler)
        except (ValueError, OSError, TypeError):  # pragma: no cover
            pass


def _one_line(text: str) -> str:
    return " ".join(text.split())


# -- commands ------------------------------------------------------------------------------


def _cmd_ik(args: argparse.Namespace) -> int:
    import numpy as np

    from hstraj.io.case import load_case
    from hstraj.kinematics.robot import load_robot
    from hstraj.planner import case_joint_via_points

    case = load_case(args.case)
    robot = load_robot(case.robot.urdf, joint_names=case.robot.joint_names,
                       base_frame=case.robot.base_frame, tip_frame=case.robot.tip_frame)
    q = case_joint_via_points(case, robot)
    kinds = robot.joint_kinds
    print(f"{case.name}: {robot.n_joints} joints ({', '.join(robot.joint_names)}), "
          f"{q.shape[0]} via points, degrees (metres for prismatic joints, marked m):")
    for i, row in enumerate(q):
        cells = [f"{x:11.6f} m" if kind == "prismatic" else f"{np.degrees(x):11.6f}"
                 for x, kind in zip(row, kinds, strict=True)]
        print(f"  {i}: " + "  ".join(cells))
    return 0


def _cmd_plan(args: argparse.Namespace) -> int:
    from hstraj.io.case import load_case

    case = load_case(args.case)
    out = args.out if args.out is not None else Path("hstraj-out") / safe_dirname(case.name)
    prepare_out(out)
    if args.bag is not None:  # before the planning, not after it
        from hstraj.io.rosbag import check_bag_target

        check_bag_target(args.bag)
    robot = _check_before_planning(case, args)
    result = _plan_one(case, args, args.spline, robot=robot)
    written = write_outputs(result, out, rate=args.rate, html=not args.no_html,
                            plots=not args.no_plots, bag=args.bag, svg=args.svg)
    _log.info(result.summary())
    _log.info(f"wrote {len(written)} files to {out}/: " + ", ".join(p.name for p in written))
    _say_removed(written, out)
    return 0 if result.feasible else 1


def _check_before_planning(case: Any, args: argparse.Namespace) -> Any:
    """Check what can fail after the optimisation before it runs; returns the loaded robot.

    The robot and its via points (IK) load, the animation's geometry builds (unless
    ``--no-html``), and the shortest possible plan sampled at ``--rate`` fits an export.
    """
    from hstraj.kinematics.robot import load_robot
    from hstraj.planner import case_joint_via_points, case_limits, shortest_duration
    from hstraj.trajectory import MAX_SAMPLES

    robot = load_robot(case.robot.urdf, joint_names=case.robot.joint_names,
                       base_frame=case.robot.base_frame, tip_frame=case.robot.tip_frame)
    if not args.no_html:  # the drawn geometry built and its files checked: before planning
        from hstraj.viz.animation import check_drawn_geometry

        check_drawn_geometry(robot)
    t_min = shortest_duration(case_joint_via_points(case, robot), case_limits(case, robot),
                              case.boundary)
    if t_min * args.rate > MAX_SAMPLES:
        raise OutputError(
            f"--rate {args.rate:g} Hz: every plan of this case lasts at least {t_min:.6g} s, "
            f"so trajectory.csv/.json would hold over {MAX_SAMPLES} samples; lower --rate"
        )
    return robot


def _say_removed(written: Any, out: Path) -> None:
    removed = getattr(written, "removed", ())
    if removed:
        _log.info(f"removed {len(removed)} files of an earlier run from {out}/: "
                  + ", ".join(removed))


def _cmd_demo(args: argparse.Namespace) -> int:
    from hstraj.io.case import bundled_case_path, load_case
    from hstraj.kinematics.robot import load_robot

    case = load_case(bundled_case_path())
    out: Path = args.out
    prepare_out(out)
    robot = load_robot(case.robot.urdf, joint_names=case.robot.joint_names,
                       base_frame=case.robot.base_frame, tip_frame=case.robot.tip_frame)
    results = []
    status = 0
    for spline in ("quintic", "cubic"):
        result = _plan_one(case, args, spline, robot=robot)
        results.append(result)
        sub = out / spline
        prepare_out(sub)
        written = write_outputs(result, sub, rate=args.rate, html=not args.no_html,
                                plots=not args.no_plots, svg=args.svg)
        _log.info(result.summary())
        _log.info(f"wrote {len(written)} files to {sub}/")
        _say_removed(written, sub)
        status = status or (0 if result.feasible else 1)
    # The paper's cubic, for its total time beside the default cubic's (no files).
    paper = _plan_one(case, args, "cubic-paper", robot=robot)
    _log.info(paper.summary().splitlines()[0])
    with folder_lock(out):
        comparison = out / "comparison.png"
        if not args.no_plots:
            from hstraj.viz.plotting import plot_comparison

            plot_comparison(results, comparison,
                            formats=("png", "svg") if args.svg else ("png",))
            _log.info(f"wrote {comparison}")
        elif comparison.is_file():  # an earlier demo's, with plots: not this run's
            comparison.unlink()
            _log.info(f"removed {comparison} of an earlier run")
    return status


def _cmd_batch(args: argparse.Namespace) -> int:
    from hstraj.batch import BatchOptions, dask_executor, plan_many

    options = BatchOptions(
        spline=args.spline, method=args.method, seed=args.seed, limit_mode=args.limit_mode,
        max_evals=args.max_evals, stop_below=args.stop_below, polish=args.polish,
        rate=args.rate, html=not args.no_html, plots=not args.no_plots, svg=args.svg,
    )
    progress = not args.quiet and sys.stderr.isatty()
    if args.scheduler is None:
        rows = plan_many(args.cases, out=args.out, options=options, jobs=args.jobs,
                         progress=progress)
    else:
        with dask_executor(args.scheduler) as executor:
            rows = plan_many(args.cases, executor, out=args.out, options=options,
                             progress=progress)
    failed = [r for r in rows if r.error]
    infeasible = [r for r in rows if not r.error and not r.feasible]
    _log.info(f"{len(rows)} cases: {len(rows) - len(failed) - len(infeasible)} planned, "
              f"{len(infeasible)} infeasible, {len(failed)} failed; table in "
              f"{args.out / 'summary.csv'}")
    return 2 if failed else 1 if infeasible else 0


def _plan_one(
    case: Any, args: argparse.Namespace, spline: str | None, robot: Any = None
) -> Any:
    from hstraj.planner import plan

    label = f"{case.name} {spline or ''} {args.method or args.preset or DEFAULT_METHOD}"
    callback, close = _progress(args, " ".join(label.split()))
    try:
        return plan(case, spline=spline, method=args.method, seed=args.seed,
                    limit_mode=args.limit_mode, max_evals=args.max_evals,
                    max_iter=args.max_iter, stop_below=args.stop_below, callback=callback,
                    robot=robot, polish=args.polish, preset=args.preset)
    finally:
        close()


def _progress(
    args: argparse.Namespace, label: str, stream: TextIO | None = None
) -> tuple[Callable[[Any], None] | None, Callable[[], None]]:
    """A tqdm bar fed by the optimizer callback; none off a terminal or with --quiet."""
    stream = sys.stderr if stream is None else stream
    if args.quiet or not stream.isatty():
        return None, lambda: None
    from tqdm import tqdm

    bar = tqdm(total=args.max_evals, desc=label, unit="eval", file=stream, leave=False)

    def callback(intermediate: Any) -> None:
        nfev = int(getattr(intermediate, "nfev", bar.n) or 0)
        fun = getattr(intermediate, "fun", None)
        if nfev > bar.n:
            bar.update(min(nfev, bar.total) - bar.n)
        if fun is not None and math.isfinite(float(fun)):
            bar.set_postfix_str(f"T={float(fun):.4f}s", refresh=False)

    return callback, bar.close


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
