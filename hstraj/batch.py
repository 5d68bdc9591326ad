"""Many cases at once: `plan_many` on any `concurrent.futures.Executor`, local or a cluster.

Each case is planned, and its files made, by a worker: the case file (or `Case`) goes out,
the files of ``hstraj plan`` come back as bytes, and the caller stores them in
``out/<case name>/`` (all or nothing, as `hstraj.io.outputs.write_outputs` does). So a
worker needs no access to the caller's disk: a Dask cluster on other machines works as a
local process pool does (``distributed.Client(address).get_executor()``). A case that
fails (bad file, unreachable pose, a crashed worker) becomes a row with its error; the
others go on. The rows, in the order of the cases, are also written to ``out/summary.csv``.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import csv
import io
import logging
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

from hstraj.errors import HstrajError, OutputError
from hstraj.io.atomic import atomic_write_bytes, atomic_write_text
from hstraj.io.case import Case, load_case
from hstraj.io.outputs import DEFAULT_RATE, prepare_out, safe_dirname

__all__ = ["BatchOptions", "BatchRow", "dask_executor", "plan_many"]

_log = logging.getLogger(__name__)

SUMMARY_COLUMNS = (
    "case", "spline", "method", "T", "feasible", "evaluations", "wall_time", "error", "folder",
)


@dataclass(frozen=True)
class BatchOptions:
    """What `hstraj plan` would be given, for every case of a batch.

    Attributes:
        spline: "quintic" or "cubic".
        method: optimizer name (`hstraj.planner.METHODS`).
        seed: random seed (the same for every case).
        limit_mode: "scaled" or "penalty".
        max_evals: evaluation budget per case.
        stop_below: stop a case once its total time is below this [s], or None.
        polish: refine a harmony search with tsqp.
        rate: sample rate of trajectory.csv/.json [Hz].
        html: write animation.html.
        plots: write profiles.png.
        svg: write profiles.svg too.
    """

    spline: str = "quintic"
    method: str = "tsqp"
    seed: int | None = 1
    limit_mode: str = "scaled"
    max_evals: int = 20_000
    stop_below: float | None = None
    polish: bool = False
    rate: float = DEFAULT_RATE
    html: bool = True
    plots: bool = True
    svg: bool = False


@dataclass
class BatchRow:
    """One case of a batch: the line of summary.csv.

    Attributes:
        case: the case name (or the file name when the file could not be read).
        spline, method: what was asked.
        T: total time [s] (None when the case failed).
        feasible: the exact final verdict (None when the case failed).
        evaluations: candidate evaluations spent (None when the case failed).
        wall_time: the worker's time for the case, plan and files [s].
        error: one line saying what went wrong ("" when the case was planned).
        folder: where its files are ("" when none were written).
    """

    case: str
    spline: str
    method: str
    T: float | None = None
    feasible: bool | None = None
    evaluations: int | None = None
    wall_time: float | None = None
    error: str = ""
    folder: str = ""
    files: dict[str, bytes] = field(default_factory=dict, repr=False)


def _one_line(text: str) -> str:
    return " ".join(text.split())


def plan_case_files(case: Case | str | os.PathLike[str], options: BatchOptions) -> BatchRow:
    """Plan one case and make its files, in a worker; never raises for a bad case.

    Args:
        case: a `Case` or a case file path (read by the worker).
        options: the planning and output options.

    Returns:
        The row, with the files' contents in ``files`` (name -> bytes) when it was planned.
    """
    start = time.perf_counter()
    name = case.name if isinstance(case, Case) else Path(case).name
    row = BatchRow(case=name, spline=options.spline, method=options.method)
    try:
        from hstraj.io.outputs import write_outputs
        from hstraj.planner import plan

        loaded = case if isinstance(case, Case) else load_case(Path(case))
        row.case = loaded.name
        result = plan(loaded, spline=options.spline, method=options.method, seed=options.seed,
                      limit_mode=options.limit_mode, max_evals=options.max_evals,
                      stop_below=options.stop_below, polish=options.polish)
        with tempfile.TemporaryDirectory(prefix="hstraj-batch-") as tmp:
            written = write_outputs(result, Path(tmp), rate=options.rate, html=options.html,
                                    plots=options.plots, svg=options.svg)
            row.files = {p.name: p.read_bytes() for p in written}
        row.method = result.method
        row.T = float(result.total_time)
        row.feasible = bool(result.feasible)
        row.evaluations = int(result.evaluations)
    except HstrajError as exc:
        row.error = _one_line(str(exc))
    except Exception as exc:  # a bug of ours, or of a dependency: still this case's row only
        row.error = f"internal error ({type(exc).__name__}: {_one_line(str(exc))})"
    row.wall_time = time.perf_counter() - start
    return row


def _store(files: dict[str, bytes], folder: Path) -> None:
    """Write the files into folder, all or nothing (staged, then renamed)."""
    prepare_out(folder)
    stage = Path(tempfile.mkdtemp(prefix=".hstraj-stage-", dir=folder))
    try:
        for name, data in files.items():
            atomic_write_bytes(stage / name, data)
        for name in files:
            try:
                os.replace(stage / name, folder / name)
            except OSError as exc:
                raise OutputError(f"cannot write '{folder / name}': {exc.strerror}") from None
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def _folders(names: Sequence[str]) -> list[str]:
    """One output folder per case: its safe name, with -2, -3, ... for repeated names."""
    seen: dict[str, int] = {}
    out = []
    for name in names:
        base = safe_dirname(name)
        seen[base] = seen.get(base, 0) + 1
        out.append(base if seen[base] == 1 else f"{base}-{seen[base]}")
    return out


def _summary_csv(rows: Sequence[BatchRow]) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(SUMMARY_COLUMNS)
    for row in rows:
        values = asdict(row)
        values.pop("files")
        writer.writerow(["" if values[c] is None else values[c] for c in SUMMARY_COLUMNS])
    return buffer.getvalue()


def _case_name(case: Case | str | os.PathLike[str]) -> str:
    """The name the case will have (read from the file here, quickly), for its folder."""
    if isinstance(case, Case):
        return case.name
    try:
        return load_case(Path(case)).name
    except HstrajError:
        return Path(case).stem  # the worker reports the error


def plan_many(
    cases: Iterable[Case | str | os.PathLike[str]],
    executor: cf.Executor | None = None,
    *,
    out: str | os.PathLike[str] | None = None,
    options: BatchOptions | None = None,
    jobs: int | None = None,
    progress: bool = False,
) -> list[BatchRow]:
    """Plan many cases in parallel, each exactly as ``hstraj plan`` would.

    Args:
        cases: `Case` objects or case file paths.
        executor: any `concurrent.futures.Executor` (e.g. a Dask cluster's
            ``distributed.Client(address).get_executor()``); None makes a local
            `ProcessPoolExecutor` of ``jobs`` workers and shuts it down at the end.
        out: when given, case i goes to ``out/<case name>/`` (``-2``, ``-3`` appended to
            repeated names) and the rows to ``out/summary.csv``; None keeps the files in the
            rows (``BatchRow.files``).
        options: planning and output options (`BatchOptions`; default: those of ``plan``).
        jobs: worker processes of the default pool (None: one per CPU).
        progress: show a progress bar over the cases (stderr).

    Returns:
        One `BatchRow` per case, in the order given. A failed case has ``error`` set and
        no files; it never stops the others.

    Raises:
        OutputError: ``out`` cannot be created or written.
    """
    items = list(cases)
    opts = options if options is not None else BatchOptions()
    root = Path(out) if out is not None else None
    if root is not None:
        prepare_out(root)
    folders = _folders([_case_name(c) for c in items])
    rows: list[BatchRow | None] = [None] * len(items)
    own = executor is None
    pool = cf.ProcessPoolExecutor(max_workers=jobs) if executor is None else executor
    bar = None
    futures: dict[cf.Future[BatchRow], int] = {}
    if progress and items:
        from tqdm import tqdm

        bar = tqdm(total=len(items), desc="cases", unit="case", file=sys.stderr)
    try:
        for i, case in enumerate(items):
            futures[pool.submit(plan_case_files, case, opts)] = i
        for future in cf.as_completed(futures):
            i = futures[future]
            try:
                row = future.result()
            except Exception as exc:  # the worker died, or the case could not be sent
                row = BatchRow(case=folders[i], spline=opts.spline, method=opts.method,
                               error=f"worker failed ({type(exc).__name__}: "
                                     f"{_one_line(str(exc))})")
            if root is not None and row.files:
                try:
                    _store(row.files, root / folders[i])
                    row.folder = str(root / folders[i])
                except OutputError as exc:
                    row.error = _one_line(str(exc))
                row.files = {}
            rows[i] = row
            _log.info("%s: %s", row.case, row.error or
                      f"T = {row.T:.5f} s, {'feasible' if row.feasible else 'INFEASIBLE'}")
            if bar is not None:
                bar.update(1)
    except BaseException:
        for future in futures:
            future.cancel()
        raise
    finally:
        if bar is not None:
            bar.close()
        if own:
            pool.shutdown(wait=True, cancel_futures=True)
    done = [r for r in rows if r is not None]
    if root is not None:
        atomic_write_text(root / "summary.csv", _summary_csv(done))
    return done


@contextlib.contextmanager
def dask_executor(address: str) -> Iterator[cf.Executor]:
    """A `concurrent.futures.Executor` on the Dask scheduler at ``address``.

    Raises:
        HstrajError: dask's ``distributed`` is not installed, or the scheduler cannot be
            reached.
    """
    try:
        import distributed
    except ImportError:
        raise HstrajError(
            "--scheduler needs Dask: pip install 'hstraj[dask]' (dask and distributed)"
        ) from None
    try:
        client = distributed.Client(address, timeout=30)
    except (OSError, TimeoutError, ValueError) as exc:
        raise HstrajError(
            f"cannot reach the Dask scheduler at {address!r} ({_one_line(str(exc))}); check "
            "the address (e.g. tcp://host:8786) and that the scheduler runs"
        ) from None
    try:
        yield client.get_executor()
    finally:
        client.close()
