"""Helpers shared by the benchmark scripts (`table_v.py`, `peers.py`).

- `load_case_data`: the case, its limits and its joint via points, with the robot loaded and
  the inverse kinematics solved once (through `hstraj.planner.case_joint_via_points` and
  `case_limits`, as `hstraj.plan` does).
- `exact_check`: the final verdict on a timing, `hstraj.timing.verdict.check_timing` on a
  spline built afresh (peaks / limits <= 1 + 1e-9, position range), as the planner's.
- `RecordingProblem`: a `TimingProblem` that stamps (evaluations, wall time, CPU time) each
  time the best feasible total time improves; every optimizer of a comparison evaluates
  through one (hstraj's own methods through `hstraj.solve`), so that time-to-target is
  measured the same way for all.
- `machine_info`, `write_json`, `markdown_table`, `run_tasks`, `evaluation_cost`.

Units: radians and seconds, as in the library.
"""

from __future__ import annotations

import json
import math
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

import hstraj.planner
from hstraj.errors import CaseError, HstrajError, SplineError
from hstraj.io.case import Case, bundled_case_path, load_case
from hstraj.timing.limits import Limits
from hstraj.timing.problem import RATIO_TOL, TimingProblem
from hstraj.timing.verdict import check_timing

FloatArray = NDArray[np.float64]

BENCH_DIR = Path(__file__).resolve().parent
RESULTS_DIR = BENCH_DIR / "results"
#: Feasibility tolerance of the final check on peak / limit ratios (relative).
FEASIBILITY_TOL = RATIO_TOL
#: Spline names and degrees. The benchmarks compare the paper's forms (its reference optima
#: are for them): "cubic" here is the paper's cubic (degree 3 without extra knots, which
#: `plan` calls "cubic-paper").
SPLINES = {"quintic": 5, "cubic": 3}


@dataclass(frozen=True)
class CaseData:
    """What every benchmark run of one case needs, computed once.

    Attributes:
        case: the parsed case.
        q_via: joint via points (n_via, n_joints) [rad].
        limits: the limits planned against.
        joint_names: names of the planned joints.
        reference: the case's ``[reference]`` table (checked answers).
        ik_time: wall time of loading the robot and solving the IK [s].
    """

    case: Case
    q_via: FloatArray
    limits: Limits
    joint_names: tuple[str, ...]
    reference: dict[str, Any]
    ik_time: float

    def reference_value(self, key: str) -> Any:
        """A ``[reference]`` entry; a `CaseError` naming the key if the case lacks it."""
        if key not in self.reference:
            raise CaseError(
                f"has no [reference] {key}; the benchmark needs it (add it to the case or "
                "pass the value on the command line)",
                file=self.case.path,
                key=f"reference.{key}",
            )
        return self.reference[key]


def load_case_data(path: str | Path | None = None) -> CaseData:
    """Load a case, its robot and its joint via points (IK solved once).

    Args:
        path: the case file; None for the bundled QH165 case.
    """
    from hstraj.kinematics.robot import load_robot

    case = load_case(bundled_case_path() if path is None else path)
    start = time.perf_counter()
    robot = load_robot(
        case.robot.urdf,
        joint_names=case.robot.joint_names,
        base_frame=case.robot.base_frame,
        tip_frame=case.robot.tip_frame,
    )
    q_via = np.asarray(hstraj.planner.case_joint_via_points(case, robot), dtype=float)
    limits = hstraj.planner.case_limits(case, robot)
    return CaseData(
        case=case,
        q_via=q_via,
        limits=limits,
        joint_names=tuple(robot.joint_names),
        reference=dict(case.reference),
        ik_time=time.perf_counter() - start,
    )


# ------------------------------------------------------------------------------------------
# Final check
# ------------------------------------------------------------------------------------------


def exact_check(q_via: ArrayLike, dt: ArrayLike, degree: int, limits: Limits) -> dict[str, Any]:
    """Exact verdict on a rest-to-rest timing: `hstraj.timing.verdict.check_timing`.

    The spline is built afresh (B-spline and Hermite forms, the worse of each counts), as the
    planner's own final check does.

    Args:
        q_via: joint via points (n_via, n_joints) [rad].
        dt: interval durations (n_via - 1,) [s].
        degree: 3 or 5.
        limits: the limits to meet.

    Returns:
        JSON-ready dict: total_time [s], max_ratio (largest peak / limit of the time-scalable
        constraints), ratio (their largest ratio, per constraint), position_ok, feasible
        (the verdict), error (why the spline could not be built, else None).
    """
    dt = np.asarray(dt, dtype=float)
    out: dict[str, Any] = {
        "total_time": float(dt.sum()) if np.all(np.isfinite(dt)) else None,
        "intervals": [float(x) for x in dt],
        "max_ratio": None,
        "ratio": None,
        "position_ok": None,
        "feasible": False,
        "error": None,
    }
    try:
        check = check_timing(q_via, dt, degree, limits)
    except SplineError as exc:
        out["error"] = str(exc)
        return out
    worst = {k: float(np.max(v)) for k, v in check.ratios.items() if k != "position"}
    out["ratio"] = worst
    out["max_ratio"] = max(worst.values())
    out["position_ok"] = "position" not in check.violated
    out["feasible"] = check.feasible
    return out


# ------------------------------------------------------------------------------------------
# Recording every evaluation
# ------------------------------------------------------------------------------------------


class RecordingProblem(TimingProblem):
    """A `TimingProblem` that records the best feasible total time at every evaluation.

    It is its own `TimingProblem.observer`: every candidate the problem evaluates
    (objective, feasible, to_intervals, segment_ratios, constraints) counts once, as in
    `TimingProblem.evaluations` (compare the two to see that nothing went around); each time
    the best feasible total time improves, (evaluations, wall time, CPU time, best) is
    appended to the trace. The clocks start when the problem is built, so set-up spent by an
    optimizer after that counts against it. Give it to `hstraj.solve` like any problem.

    Args:
        *args, **kwargs: as `TimingProblem`.
        target: total time [s] whose first feasible attainment is stamped (None: none).
    """

    def __init__(self, *args: Any, target: float | None = None, **kwargs: Any) -> None:
        self._wall0 = time.perf_counter()
        self._cpu0 = time.process_time()
        self.target = math.inf if target is None else float(target)
        self.recorded = 0
        self.best_time = math.inf
        self.best_x: FloatArray | None = None
        self.trace: list[tuple[int, float, float, float]] = []
        self.hit: tuple[int, float, float] | None = None  # (evaluations, wall, cpu)
        super().__init__(*args, **kwargs)
        self.observer = self._note

    def _note(self, dt: FloatArray, total_time: FloatArray, feasible: NDArray[np.bool_]) -> None:
        self.recorded += int(total_time.shape[0])
        t = np.where(feasible & np.isfinite(total_time), total_time, np.inf)
        i = int(np.argmin(t))
        if t[i] < self.best_time:
            wall = time.perf_counter() - self._wall0
            cpu = time.process_time() - self._cpu0
            self.best_time = float(t[i])
            self.best_x = np.array(dt[i], dtype=float)
            self.trace.append((self.recorded, wall, cpu, self.best_time))
            if self.hit is None and self.best_time <= self.target:
                self.hit = (self.recorded, wall, cpu)

    def summary(self) -> dict[str, Any]:
        """JSON-ready record: evaluations, best feasible T, time to target, the trace."""
        return {
            "evaluations": self.recorded,
            "problem_evaluations": int(self.evaluations),
            "best_feasible_time": None if math.isinf(self.best_time) else self.best_time,
            "target": None if math.isinf(self.target) else self.target,
            "evals_to_target": None if self.hit is None else self.hit[0],
            "wall_to_target": None if self.hit is None else self.hit[1],
            "cpu_to_target": None if self.hit is None else self.hit[2],
            "trace": {
                "evaluations": [e for e, _, _, _ in self.trace],
                "wall_time": [w for _, w, _, _ in self.trace],
                "cpu_time": [c for _, _, c, _ in self.trace],
                "best": [b for _, _, _, b in self.trace],
            },
        }


def history_to_target(history: Any, target: float) -> tuple[int, float] | None:
    """(evaluations, wall time [s]) of the first history entry with best <= target, or None."""
    best = np.asarray(history.best, dtype=float)
    idx = np.flatnonzero(best <= target)
    if idx.size == 0:
        return None
    i = int(idx[0])
    return int(history.evaluations[i]), float(history.wall_time[i])


def evaluation_cost(
    problem: TimingProblem, *, singles: int = 300, batch: int = 1000
) -> dict[str, float]:
    """Wall time of one objective evaluation, alone and inside a batch [s per candidate]."""
    rng = np.random.default_rng(0)
    lo, hi = problem.lower, problem.upper
    x = lo + rng.random((max(singles, batch), lo.shape[0])) * (hi - lo)
    start = time.perf_counter()
    for row in x[:singles]:
        problem.objective(row)
    single = (time.perf_counter() - start) / singles
    start = time.perf_counter()
    problem.objective(x[:batch])
    batched = (time.perf_counter() - start) / batch
    return {"single": single, "batched": batched, "batch_size": float(batch)}


# ------------------------------------------------------------------------------------------
# Running, machine, output
# ------------------------------------------------------------------------------------------


def run_tasks(func: Callable[[Any], Any], tasks: Sequence[Any], jobs: int) -> list[Any]:
    """``[func(t) for t in tasks]``, in ``jobs`` worker processes when jobs > 1 (in order)."""
    if jobs <= 1 or len(tasks) <= 1:
        return [func(t) for t in tasks]
    import multiprocessing

    # fork: the workers inherit the imported modules (the scripts are not a package).
    ctx = multiprocessing.get_context("fork")
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
        return list(pool.map(func, tasks, chunksize=1))


def _version(dist: str) -> str | None:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def _cpu_model() -> str | None:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or None


def machine_info(jobs: int) -> dict[str, Any]:
    """Platform, CPU, load and package versions, for the JSON record."""
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count()
    try:
        load = list(os.getloadavg())
    except OSError:
        load = None
    return {
        "platform": platform.platform(),
        "machine": platform.machine(),
        "cpu_model": _cpu_model(),
        "cpu_count": os.cpu_count(),
        "cpu_usable": usable,
        "load_average_at_start": load,
        "jobs": jobs,
        "python": sys.version.split()[0],
        "versions": {
            name: _version(name)
            for name in (
                "hstraj", "numpy", "scipy", "pygmo", "pyharmonysearch", "toppra", "ruckig",
            )
        },
    }


def _clean(value: Any) -> Any:
    """JSON-ready copy: numpy scalars and arrays to Python, non-finite floats to None."""
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, np.ndarray):
        return [_clean(v) for v in value.tolist()]
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer, int)):
        return int(value)
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if math.isfinite(v) else None
    return value


def write_json(path: Path, data: dict[str, Any]) -> Path:
    """Write data as indented JSON (atomically); NaN and inf become null."""
    from hstraj.io.atomic import atomic_write_text

    text = json.dumps(_clean(data), indent=1, allow_nan=False) + "\n"
    return atomic_write_text(path, text)


def write_text(path: Path, text: str) -> Path:
    """Write a text file atomically."""
    from hstraj.io.atomic import atomic_write_text

    return atomic_write_text(path, text)


def markdown_table(headers: Sequence[str], rows: Iterable[Sequence[Any]], align: str = "") -> str:
    """A GitHub markdown table; ``align`` holds one of l/r/c per column (default: l then r)."""
    headers = [str(h) for h in headers]
    spec = align or ("l" + "r" * (len(headers) - 1))
    marks = {"l": ":---", "r": "---:", "c": ":---:"}
    lines = [
        "| " + " | ".join(headers) + " |",
        "| " + " | ".join(marks[a] for a in spec) + " |",
    ]
    for row in rows:
        cells = [str(c) for c in row]
        if len(cells) != len(headers):
            raise HstrajError(f"table row has {len(cells)} cells for {len(headers)} columns")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def fmt(value: float | None, digits: int = 3, *, unit: str = "") -> str:
    """A number for a table: fixed digits, a dash for None or non-finite."""
    if value is None or not math.isfinite(value):
        return "-"
    return f"{value:.{digits}f}{unit}"


def fmt_sig(value: float | None, digits: int = 3) -> str:
    """A number with ``digits`` significant digits (for ratios that span decades)."""
    if value is None or not math.isfinite(value):
        return "-"
    return f"{value:.{digits}g}"


def median(values: Iterable[float | None]) -> float | None:
    """Median of the finite values, None if there are none."""
    arr = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    return float(np.median(arr)) if arr.size else None


def mean(values: Iterable[float | None]) -> float | None:
    """Mean of the finite values, None if there are none."""
    arr = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    return float(np.mean(arr)) if arr.size else None


def ratio(a: float | None, b: float | None) -> float | None:
    """a / b, None when either is missing or b is not positive."""
    if a is None or b is None or not (b > 0) or not math.isfinite(a) or not math.isfinite(b):
        return None
    return a / b


def methods_to_run() -> list[str]:
    """Every method of `hstraj.planner.METHODS`, plus the default if it is not among them."""
    methods = list(hstraj.planner.METHODS)
    if hstraj.planner.DEFAULT_METHOD not in methods:
        methods.append(hstraj.planner.DEFAULT_METHOD)
    return methods


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    value = int(text)
    if value < 1:
        raise ValueError(f"must be >= 1, got {value}")
    return value


def write_results(data: dict[str, Any], markdown: str, out: Path, stem: str, quiet: bool) -> None:
    """Write ``<stem>.json`` and ``<stem>.md`` into ``out``; print the markdown unless quiet."""
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / f"{stem}.json", data)
    write_text(out / f"{stem}.md", markdown)
    if not quiet:
        print(markdown)


def export_revision(rev: str, into: Path) -> Path:
    """Export the files of a git revision of this repository into ``into`` (no .git)."""
    root = Path(__file__).resolve().parents[1]
    archive = subprocess.run(["git", "-C", str(root), "archive", rev], check=True,
                             capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into
