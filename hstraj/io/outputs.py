"""The files of a plan: result.json, trajectory.csv/.json, profiles.png (.svg), animation.html.

`write_outputs` writes them all or none (staged in a hidden folder, then moved); the CLI
calls it after `prepare_out` has checked the folder before any work is done.

One folder holds one run's files. While a run moves its files in (and removes the outputs
of an earlier run that it does not write) it holds an exclusive lock on the folder
(`folder_lock`, ``flock`` on the folder itself: no lock file is left behind; on systems
without ``fcntl`` there is no lock), so concurrent runs end with the files of one of them.
Each staging folder is locked by its run for as long as the run lives, so a later run can
tell a dead run's staging folder (removed by `remove_stale`) from a live one (left alone):
the kernel drops the lock when the process ends, even by SIGKILL.
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import re
import secrets
import shutil
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hstraj.errors import OutputError
from hstraj.io.atomic import atomic_write_text, check_replaceable

if TYPE_CHECKING:  # numpy loads only when the numbers do (the CLI's start-up stays light)
    from numpy.typing import ArrayLike

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows: no advisory locks on folders
    fcntl = None  # type: ignore[assignment]

DEFAULT_RATE = 250.0
#: Every file name a run (or the demo) writes into its folder.
OUTPUT_NAMES = ("result.json", "trajectory.csv", "trajectory.json", "profiles.png",
                "profiles.svg", "animation.html", "comparison.png")
STAGE_PREFIX = ".hstraj-stage-"
_PROBE = ".hstraj-write-test"
# hidden temporary files of hstraj.io.atomic for the names above: ".NAME.<8 hex>.tmp<suffix>"
_PROBE_NAME = re.escape(_PROBE) + r"-[0-9a-f]{8}"
_TEMP = re.compile(
    r"^(\.(" + "|".join([*(re.escape(n) for n in OUTPUT_NAMES), _PROBE_NAME])
    + r")\.[0-9a-f]{8}\.tmp|" + _PROBE_NAME + ")"
)
_MAX_DIRNAME = 100  # bytes of a default folder name (a file system allows 255)
#: A staging folder is locked within microseconds of its creation: one that is unlocked
#: and older than this [s] belongs to a run that died.
STAGE_GRACE = 5.0
#: Temporary files of atomic writes straight into the folder (the demo's comparison.png,
#: the write probe) have no lock: they are a dead run's once older than this [s].
TEMP_AGE = 600.0


class WrittenFiles(list[Path]):
    """The paths a run wrote (a list), and ``removed``: an earlier run's files it removed."""

    removed: tuple[str, ...] = ()


def safe_dirname(name: str) -> str:
    """A folder name made of the case name's letters, digits, ``-``, ``_`` and ``.``.

    Names longer than 100 bytes (UTF-8) are cut and get 8 hex digits of the name's hash,
    so that two long names stay apart and the name fits any file system.
    """
    keep = "".join(c if c.isalnum() or c in "-_." else "_" for c in name).strip("._") or "case"
    raw = keep.encode("utf-8")
    if len(raw) <= _MAX_DIRNAME:
        return keep
    digest = hashlib.sha1(name.encode("utf-8")).hexdigest()[:8]
    head = raw[: _MAX_DIRNAME - 9].decode("utf-8", "ignore").rstrip("._")
    return f"{head}-{digest}"


def _os_reason(exc: OSError) -> str:
    if exc.errno == errno.ENAMETOOLONG:
        return "a name in the path is too long for the file system (at most 255 bytes each)"
    return exc.strerror or type(exc).__name__


@contextmanager
def folder_lock(out: Path) -> Iterator[None]:
    """Hold the exclusive lock of output folder ``out`` (waits for another run to finish).

    Raises:
        OutputError: the folder cannot be opened.
    """
    if fcntl is None:  # pragma: no cover
        yield
        return
    try:
        fd = os.open(out, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError as exc:
        raise OutputError(f"cannot lock output folder {out}: {_os_reason(exc)}") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # closing drops the lock


def _locked_by_a_live_run(folder: Path) -> bool:
    if fcntl is None:  # pragma: no cover - cannot tell: keep it
        return True
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return True
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return True
    finally:
        os.close(fd)
    return False


def remove_stale(out: Path) -> list[str]:
    """Remove what runs that died left in ``out``; returns the names removed.

    That is: staging folders no live run holds (unlocked, older than `STAGE_GRACE`), and
    hidden temporary files of atomic writes of hstraj's output names older than
    `TEMP_AGE`.
    """
    removed: list[str] = []
    now = time.time()
    try:
        entries = list(out.iterdir())
    except OSError:
        return removed
    for entry in entries:
        name = entry.name
        try:
            if entry.is_symlink():
                continue
            age = now - entry.stat().st_mtime
        except OSError:
            continue
        if name.startswith(STAGE_PREFIX) and entry.is_dir():
            if age > STAGE_GRACE and not _locked_by_a_live_run(entry):
                shutil.rmtree(entry, ignore_errors=True)
                removed.append(name)
        elif _TEMP.match(name) and entry.is_file() and age > TEMP_AGE:
            try:
                entry.unlink()
                removed.append(name)
            except OSError:
                pass
    return removed


@contextmanager
def stage_folder(out: Path) -> Iterator[Path]:
    """A new hidden staging folder in ``out``, locked by this run, removed at the end.

    Stale staging folders of dead runs are removed first.

    Raises:
        OutputError: the folder cannot be created.
    """
    remove_stale(out)
    try:
        stage = Path(tempfile.mkdtemp(prefix=STAGE_PREFIX, dir=out))
        fd = os.open(stage, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError as exc:
        raise OutputError(
            f"cannot write into output folder {out}: {_os_reason(exc)}; choose another "
            "with --out"
        ) from None
    try:
        if fcntl is not None:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # new: nobody else holds it
        yield stage
    finally:
        shutil.rmtree(stage, ignore_errors=True)
        os.close(fd)


def earlier_outputs(out: Path, names: list[str] | tuple[str, ...]) -> list[str]:
    """The files of an earlier hstraj run in ``out`` that a run writing ``names`` leaves.

    An earlier run is recognised by its ``result.json`` (every run writes one); without
    one, files that merely share a name with an output are not touched.
    """
    try:
        doc = json.loads((out / "result.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return []
    if not isinstance(doc, dict) or "hstraj_version" not in doc:
        return []
    return [n for n in OUTPUT_NAMES
            if n not in names and n != "comparison.png" and (out / n).is_file()]


def prepare_out(out: Path) -> None:
    """Create the output folder and check it is writable before any work is done."""
    try:
        if out.exists() and not out.is_dir():
            raise OutputError(
                f"output path {out} exists and is not a folder; choose another --out"
            )
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(
            f"cannot create output folder {out}: {_os_reason(exc)}; choose another with --out"
        ) from None
    if not out.is_dir():
        raise OutputError(f"output path {out} exists and is not a folder; choose another --out")
    remove_stale(out)
    probe = out / f"{_PROBE}-{secrets.token_hex(4)}"  # unique: concurrent runs probe too
    atomic_write_text(probe, "")
    probe.unlink()


def plan_efforts(result: Any) -> Any:
    """The inverse dynamics ``inv_dyn(q, qd, qdd) -> tau`` of a torque-limited plan, or None.

    From the plan's torque constraint. The exports call it a block of samples at a time
    (`hstraj.trajectory.Trajectory.to_csv`), so the torques of a long trajectory are never
    held whole; None for a plan without a torque limit.
    """
    from hstraj.timing.torque import TorqueLimit

    torque = next((c for c in getattr(result, "constraints", ()) if isinstance(c, TorqueLimit)),
                  None)
    return None if torque is None else torque.inverse_dynamics


def write_outputs(
    result: Any,
    out: Path,
    *,
    rate: float = DEFAULT_RATE,
    html: bool = True,
    plots: bool = True,
    effort: ArrayLike | None = None,
    bag: Path | None = None,
    svg: bool = False,
) -> WrittenFiles:
    """Write result.json, trajectory.csv/.json, profiles.png (.svg) and animation.html.

    All or nothing: the files are written (each atomically) into a hidden staging folder
    inside ``out`` and moved into ``out`` only once every one of them is complete, so a
    failure at any stage (a plot, the HTML export, an interrupt) leaves no file of this run
    behind. The moves happen under the folder's lock, and the outputs of an earlier run
    that this run does not write (``profiles.png`` of a run with plots, when this one has
    none) are removed then, so the folder holds exactly this run's files.

    Args:
        result: the plan.
        out: the output folder (see `prepare_out`).
        rate: sample rate of trajectory.csv/.json and the bag [Hz].
        html: write animation.html (when the result has a robot).
        plots: write profiles.png (and profiles.svg with ``svg``).
        effort: joint efforts at the samples (N, n_joints) [N m or N] for the ``effort`` of
            trajectory.json and the bag and the ``J_effort`` columns of trajectory.csv, on
            the grid of ``result.trajectory.sample(rate)``; None: the plan's torques when it
            was planned against torque limits (`plan_efforts`: computed a block of samples
            at a time as the CSV and JSON are streamed), else none.
        bag: also write a ROS 2 bag folder here (must not exist; see `hstraj.io.rosbag`).
        svg: write profiles.svg too (off by default: it takes as long as the PNG).

    Returns:
        The paths written (a list), with ``.removed``: the earlier run's files removed.

    Raises:
        OutputError: a file cannot be written (nothing of this run is left in ``out``).
    """
    names = ["result.json", "trajectory.csv", "trajectory.json"]
    formats = ("png", "svg") if svg else ("png",)
    if plots:
        names += [f"profiles.{fmt}" for fmt in formats]
    if html and result.robot is not None:
        names.append("animation.html")
    for name in names:  # checked first: the final moves must not fail half-way
        if (out / name).is_dir():
            raise OutputError(
                f"cannot write '{out / name}': the path is an existing folder; remove it or "
                "choose another --out"
            )
        check_replaceable(out / name)  # a FIFO or device of that name: the move would replace it
    written = WrittenFiles([out / name for name in names] + ([] if bag is None else [Path(bag)]))
    with stage_folder(out) as stage:
        doc = result.to_dict()
        doc["trajectory"] = result.trajectory.to_dict(rate)  # with the grid of the exports
        atomic_write_text(stage / "result.json", json.dumps(doc, indent=2) + "\n")
        if effort is None:
            effort = plan_efforts(result)
        result.trajectory.to_csv(stage / "trajectory.csv", rate, effort=effort)
        result.trajectory.to_json(stage / "trajectory.json", rate, effort=effort)
        if plots:
            from hstraj.viz.plotting import plot_profiles

            plot_profiles(result, path=stage / "profiles.png", formats=formats)
        if html and result.robot is not None:
            from hstraj.viz.animation import export_result_html

            export_result_html(result, stage / "animation.html")
        written_bag = None
        if bag is not None:
            from hstraj.io.rosbag import write_bag

            written_bag = write_bag(result.trajectory, bag, rate, effort=effort)
        with folder_lock(out):  # one run's files at a time, and only one run's files
            earlier = earlier_outputs(out, names)
            for name in names:
                try:
                    os.replace(stage / name, out / name)
                except OSError as exc:
                    if written_bag is not None:  # all or nothing: the bag goes too
                        shutil.rmtree(written_bag, ignore_errors=True)
                    raise OutputError(
                        f"cannot write '{out / name}': {_os_reason(exc)}"
                    ) from None
            for name in earlier:
                try:
                    (out / name).unlink()
                except FileNotFoundError:
                    pass
                except OSError as exc:
                    raise OutputError(
                        f"cannot remove '{out / name}' of an earlier run: {_os_reason(exc)}; "
                        "remove it by hand"
                    ) from None
    written.removed = tuple(earlier)
    return written
