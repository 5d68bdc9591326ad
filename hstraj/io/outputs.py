"""The files of a plan: result.json, trajectory.csv/.json, profiles.png (.svg), animation.html.

`write_outputs` writes them all or none (staged in a hidden folder, then moved); the CLI
calls it after `prepare_out` has checked the folder before any work is done.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

from numpy.typing import ArrayLike

from hstraj.errors import OutputError
from hstraj.io.atomic import atomic_write_text

DEFAULT_RATE = 250.0


def safe_dirname(name: str) -> str:
    """A folder name made of the case name's letters, digits, ``-``, ``_`` and ``.``."""
    keep = "".join(c if c.isalnum() or c in "-_." else "_" for c in name).strip("._")
    return keep or "case"


def prepare_out(out: Path) -> None:
    """Create the output folder and check it is writable before any work is done."""
    if out.exists() and not out.is_dir():
        raise OutputError(f"output path {out} exists and is not a folder; choose another --out")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(
            f"cannot create output folder {out}: {exc.strerror}; choose another with --out"
        ) from None
    if not out.is_dir():
        raise OutputError(f"output path {out} exists and is not a folder; choose another --out")
    probe = out / ".hstraj-write-test"
    atomic_write_text(probe, "")
    probe.unlink()


def plan_efforts(result: Any, rate: float) -> Any:
    """Joint torques (N, n_joints) of a torque-limited plan on its ``rate`` sample grid.

    From the plan's torque constraint (its inverse dynamics); None for a plan without one.
    """
    from hstraj.timing.torque import TorqueLimit

    torque = next((c for c in getattr(result, "constraints", ()) if isinstance(c, TorqueLimit)),
                  None)
    if torque is None:
        return None
    s = result.trajectory.sample(rate)
    return torque.inverse_dynamics(s.position, s.velocity, s.acceleration)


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
) -> list[Path]:
    """Write result.json, trajectory.csv/.json, profiles.png (.svg) and animation.html.

    All or nothing: the files are written (each atomically) into a hidden staging folder
    inside ``out`` and moved into ``out`` only once every one of them is complete, so a
    failure at any stage (a plot, the HTML export, an interrupt) leaves no file of this run
    behind.

    Args:
        result: the plan.
        out: the output folder (see `prepare_out`).
        rate: sample rate of trajectory.csv/.json and the bag [Hz].
        html: write animation.html (when the result has a robot).
        plots: write profiles.png (and profiles.svg with ``svg``).
        effort: joint efforts at the samples (N, n_joints) [N m or N] for the ``effort`` of
            trajectory.json and the bag and the ``J_effort`` columns of trajectory.csv, on
            the grid of ``result.trajectory.sample(rate)``; None: the plan's torques when it
            was planned against torque limits (`plan_efforts`), else none.
        bag: also write a ROS 2 bag folder here (must not exist; see `hstraj.io.rosbag`).
        svg: write profiles.svg too (off by default: it takes as long as the PNG).

    Returns:
        The paths written.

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
    try:
        stage = Path(tempfile.mkdtemp(prefix=".hstraj-stage-", dir=out))
    except OSError as exc:
        raise OutputError(
            f"cannot write into output folder {out}: {exc.strerror}; choose another with --out"
        ) from None
    try:
        doc = result.to_dict()
        doc["trajectory"] = result.trajectory.to_dict(rate)  # with the grid of the exports
        atomic_write_text(stage / "result.json", json.dumps(doc, indent=2) + "\n")
        if effort is None:
            effort = plan_efforts(result, rate)
        result.trajectory.to_csv(stage / "trajectory.csv", rate, effort=effort)
        result.trajectory.to_json(stage / "trajectory.json", rate, effort=effort)
        if plots:
            from hstraj.viz.plotting import plot_profiles

            plot_profiles(result, path=stage / "profiles.png", formats=formats)
        if html and result.robot is not None:
            from hstraj.viz.animation import export_result_html

            export_result_html(result, stage / "animation.html")
        if bag is not None:
            from hstraj.io.rosbag import write_bag

            written_bag = write_bag(result.trajectory, bag, rate, effort=effort)
        for name in names:
            try:
                os.replace(stage / name, out / name)
            except OSError as exc:
                if bag is not None:  # all or nothing: the bag goes too
                    shutil.rmtree(written_bag, ignore_errors=True)
                raise OutputError(f"cannot write '{out / name}': {exc.strerror}") from None
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return [out / name for name in names] + ([] if bag is None else [Path(bag)])
