"""Generate the tutorial notebooks of hstraj, with outputs stripped.

The notebooks are written from the cell lists below so that they stay short, reviewable and
free of outputs, execution counts and widget state. Edit this file, then run

    .venv/bin/python notebooks/_build.py           # rewrite notebooks/*.ipynb
    .venv/bin/python notebooks/_build.py --check   # exit 1 if a notebook is out of date

``tests/test_notebooks.py`` runs every notebook and checks that the committed files are what
this script writes.

Every notebook reads two environment variables:

- ``HSTRAJ_NOTEBOOK_BUDGET``: candidate evaluations per optimizer run (the test suite sets a
  small value so that each notebook runs in well under a minute);
- ``HSTRAJ_NOTEBOOK_OUT``: the folder the notebooks write files into (default
  ``hstraj-out/notebooks`` under the working directory).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

HERE = Path(__file__).resolve().parent

#: A cell: ("md" | "code", source, tags). Tags let the tests find the cells they check.
Cell = tuple[str, str, tuple[str, ...]]


def md(source: str) -> Cell:
    """A markdown cell."""
    return ("md", source.strip("\n"), ())


def code(source: str, *tags: str) -> Cell:
    """A code cell, optionally tagged."""
    return ("code", source.strip("\n"), tuple(tags))


def setup(
    *, page: bool = False, imports: tuple[str, ...] = (), budget: str = "DEFAULT_MAX_EVALS"
) -> str:
    """The first code cell: imports, the budget, the output folder (and `show_page`)."""
    lines = ["import html"] if page else []
    lines += ["import os", "from pathlib import Path", "", "import numpy as np"]
    lines += ["from IPython.display import IFrame"] if page else []
    hstraj_imports = sorted({"from hstraj.planner import DEFAULT_MAX_EVALS", *imports})
    if budget != "DEFAULT_MAX_EVALS":
        hstraj_imports.remove("from hstraj.planner import DEFAULT_MAX_EVALS")
    lines += ["", "import hstraj", *hstraj_imports, ""]
    lines += [
        "%matplotlib inline",
        "np.set_printoptions(precision=3, suppress=True)",
        f'BUDGET = int(os.environ.get("HSTRAJ_NOTEBOOK_BUDGET", {budget}))  # evaluations per run',
        'OUT = Path(os.environ.get("HSTRAJ_NOTEBOOK_OUT", "hstraj-out/notebooks"))',
        "OUT.mkdir(parents=True, exist_ok=True)",
        'print(f"hstraj {hstraj.__version__}: {BUDGET} evaluations per run, files go to {OUT}")',
    ]
    if page:
        lines += ["", "", SHOW_PAGE.strip("\n")]
    return "\n".join(lines)


SHOW_PAGE = '''
def show_page(page_path: Path, height: int = 480) -> IFrame:
    """Show a saved animation page inline, in an iframe (the page is self-contained)."""
    page = html.escape(page_path.read_text(encoding="utf-8"))
    return IFrame("about:blank", width="100%", height=height, extras=[f'srcdoc="{page}"'])
'''

BUDGET_NOTE = """Each optimizer run spends `BUDGET` candidate evaluations (about 0.2-1 ms each):
set the environment variable `HSTRAJ_NOTEBOOK_BUDGET` to change it (the test suite uses a
small one). Files are written to `HSTRAJ_NOTEBOOK_OUT` (default `hstraj-out/notebooks`)."""


# ------------------------------------------------------------------------------------------
# 01 quickstart
# ------------------------------------------------------------------------------------------

QUICKSTART: list[Cell] = [
    md(f"""
# Quickstart: from tool poses to a minimum-time quintic trajectory

The QH165 spot-welding case of Chen et al. (2013), *Optimal trajectory planning for
industrial robots using harmony search algorithm*: six tool poses along a car-body panel
are turned into joint via points by inverse kinematics, then the five time intervals
between them are chosen to make the total time $T$ as short as the joint velocity,
acceleration and jerk limits allow, with a quintic B-spline through the via points.

{BUDGET_NOTE}
"""),
    code(setup(page=True)),
    md("""
## The case

A case file (TOML) names the robot, the planned joints, the limits, the boundary
conditions (rest to rest) and the via points as tool poses. The paper's tables are not
public: the shipped case rebuilds them (Tables I-III analogues) from public figures.
Angles in the file are in degrees; inside hstraj everything is radians and seconds.
"""),
    code('''
case = hstraj.load_case(hstraj.bundled_case_path())
print(f"{case.name}: {case.n_via} via points, joints {', '.join(case.robot.joint_names)}")
print("tool poses: x y z [m] | roll pitch yaw [deg]")
for i, (xyz, rpy) in enumerate(zip(case.via_xyz, case.via_rpy, strict=True)):
    print(f"  P{i}: {xyz} | {np.degrees(rpy)}")
for name, limit, unit in (("velocity", case.velocity, "deg/s"),
                          ("acceleration", case.acceleration, "deg/s^2"),
                          ("jerk", case.jerk, "deg/s^3")):
    print(f"{name:>12} limits: {np.degrees(limit)} {unit}")
'''),
    md("""
## Inverse kinematics

`solve_ik` solves the poses one after the other, each warm-started from the previous
solution (the first from the case's `[ik] seed`), so every via point lies on the same
branch (the analogue of the paper's Table IV). `plan` does the same internally.
"""),
    code('''
from hstraj.kinematics.ik import pose_from_xyz_rpy, solve_ik

robot = hstraj.load_robot(case.robot.urdf, joint_names=case.robot.joint_names,
                          base_frame=case.robot.base_frame, tip_frame=case.robot.tip_frame)
poses = pose_from_xyz_rpy(case.via_xyz, case.via_rpy)  # (n_via, 4, 4)
ik = solve_ik(robot, poses, case.ik_seed)
print("joint via points [deg], one row per via point:")
print(np.degrees(ik.q))
print(f"largest IK error: {ik.position_error.max():.1e} m, {ik.orientation_error.max():.1e} rad")
table_iv = np.radians(case.reference["joint_via_points"])
print(f"largest difference from the case's reference table: "
      f"{np.degrees(np.abs(ik.q - table_iv).max()):.1e} deg")
'''),
    md("""
## Plan

The problem is Eq. (1)-(3): minimise $T = \\sum_i \\Delta t_i$ such that the spline passes
through every via point and $|\\dot q_j| \\le VC_j$, $|\\ddot q_j| \\le AC_j$,
$|\\dddot q_j| \\le JC_j$ for every joint $j$. The spline is a clamped quintic B-spline
whose knots are the via-point times (Eq. 4-10); each interval is bounded below by the
velocity limit, Eq. (14). `plan` uses its default optimizer
(`hstraj.planner.DEFAULT_METHOD`); the seed makes the run repeatable.
"""),
    code('''
result = hstraj.plan(case, seed=1, max_evals=BUDGET, robot=robot)
print(result.summary())
''', "summary"),
    md("""
## The numbers

`peak_ratio` is the exact peak of $|\\dot q|$, $|\\ddot q|$, $|\\dddot q|$ of each joint
divided by its limit (peaks are found from the spline's polynomial pieces, not by
sampling): a ratio of 1 marks the limits that stop $T$ from shrinking further. The case
file also holds the best total time known for this case (many-start local search).
"""),
    code('''
best_known = case.reference["quintic_total_time"]
print(f"T = {result.total_time:.4f} s, best known {best_known:.4f} s "
      f"({100 * (result.total_time / best_known - 1):+.2f} %)")
print("via times [s]:              ", result.via_times)
print("Eq. (14) lower bounds [s]:  ", result.lower_bounds)
for key, ratio in result.peak_ratio.items():
    active = [name for name, r in zip(result.joint_names, ratio, strict=True) if r > 0.999]
    print(f"{key:>12}: largest peak/limit {ratio.max():.3f}, at the limit: "
          f"{', '.join(active) or 'none'}")
lower, upper = result.limits.position_lower, result.limits.position_upper
print("inside the joint ranges:", bool(np.all((result.position_range[:, 0] >= lower)
                                              & (result.position_range[:, 1] <= upper))))
'''),
    md("""
## Profiles

Position, velocity, acceleration and jerk of every joint, with the limits dashed (the
layout of the paper's Figures 4-7). Pass `path=` to `plot_profiles` to save PNG and SVG.
"""),
    code('''
from hstraj.viz.plotting import plot_profiles

plot_profiles(result)
'''),
    md("""
## Export and animation

`Trajectory.to_csv` / `to_json` sample the trajectory for a controller (the JSON has the
shape of a ROS `JointTrajectory`). `export_result_html` writes a self-contained meshcat page
that plays the robot in real time; it opens offline in any browser, and is shown inline
below (drag to rotate, scroll to zoom, *Open Controls* to pause or scrub).
"""),
    code('''
samples = result.trajectory.sample(250.0)
print(result.trajectory.to_csv(OUT / "qh165_quintic.csv", rate_hz=250.0))
print(result.trajectory.to_json(OUT / "qh165_quintic.json", rate_hz=250.0))
print(f"{samples.n_samples} samples at 250 Hz; largest sampled |velocity| / limit: "
      f"{(np.abs(samples.velocity).max(axis=0) / result.limits.velocity).max():.3f}")
'''),
    code('''
from hstraj.viz.animation import export_result_html

page_path = export_result_html(result, OUT / "qh165_quintic.html")
print(f"saved {page_path} ({page_path.stat().st_size / 1e6:.1f} MB)")
show_page(page_path)
''', "animation"),
    md("""
Next: `02_cubic_vs_quintic.ipynb` (what the spline degree costs and buys),
`03_optimizers.ipynb` (HS, IHS, the paper's new HS and SQP) and `04_any_robot.ipynb`
(the same workflow on a UR5 and a Panda).
"""),
]


# ------------------------------------------------------------------------------------------
# 02 cubic vs quintic
# ------------------------------------------------------------------------------------------

CUBIC_VS_QUINTIC: list[Cell] = [
    md(f"""
# Cubic or quintic B-splines (the paper's Figures 4-7)

A clamped B-spline of degree $p$ with simple knots at the via points is $C^{{p-1}}$: a cubic
has continuous acceleration but a piecewise-constant jerk that jumps at every via point; a
quintic has continuous jerk (and snap). The boundary conditions differ too (Eq. 9): with
knots at the via points only, a cubic has room for the start and end velocities alone, a
quintic for velocities and accelerations. hstraj therefore has two cubics:

- `cubic-paper`, the paper's: knots at the via points only, so it starts and stops with
  whatever acceleration comes out (a step from rest: an unbounded jerk);
- `cubic`, the default: one extra knot in the middle of the first and of the last interval
  (Biagiotti and Melchiorri, Sec. 4.4.3), so that it meets the end velocities *and*
  accelerations of the case, while the optimizer still chooses the same via-point intervals.

This notebook plans the QH165 case with the three forms and measures what the smoothness
costs in time.

{BUDGET_NOTE}
"""),
    code(setup()),
    code('''
case = hstraj.load_case(hstraj.bundled_case_path())
robot = hstraj.load_robot(case.robot.urdf, joint_names=case.robot.joint_names,
                          base_frame=case.robot.base_frame, tip_frame=case.robot.tip_frame)
results = {spline: hstraj.plan(case, spline=spline, seed=1, max_evals=BUDGET, robot=robot)
           for spline in ("cubic-paper", "cubic", "quintic")}
for result in results.values():
    print(result.summary(), end="\\n\\n")
'''),
    md("""
## Total times

The paper finds the quintic "slightly longer" than its cubic. The case file holds the best
total times known for the paper's cubic and the quintic (many-start local search), to tell
how close the optimizer came; the end-knot cubic has no such reference yet.
"""),
    code('''
best_known = {"cubic-paper": case.reference["cubic_total_time"],
              "quintic": case.reference["quintic_total_time"]}
for spline, result in results.items():
    known = best_known.get(spline)
    ref = f"best known {known:.4f} s" if known else "no reference"
    print(f"{spline:>11}: T = {result.total_time:.4f} s ({ref}), intervals {result.intervals}")
for spline in ("cubic-paper", "cubic"):
    cost = results["quintic"].total_time / results[spline].total_time - 1
    print(f"the quintic takes {100 * cost:.1f} % longer than {spline}")
''', "times"),
    code('''
from hstraj.viz.plotting import plot_comparison

plot_comparison(list(results.values()))
'''),
    md("""
## Continuity

The jump of a derivative across each interior via point, $|q^{(k)}(t_i^+) - q^{(k)}(t_i^-)|$,
largest over the joints, and the acceleration at the start and the end (the robot is at
rest before and after: a non-zero value there is an acceleration step, an unbounded jerk).
"""),
    code('''
def jump(traj: hstraj.Trajectory, order: int) -> np.ndarray:
    """Largest jump of a derivative across each interior via point (n_via - 2,) [deg/s^order]."""
    t = traj.via_times[1:-1]
    eps = 1e-9 * traj.duration
    return np.degrees(np.abs(traj(t + eps, order) - traj(t - eps, order)).max(axis=1))


for spline, result in results.items():
    traj = result.trajectory
    ends = np.degrees(np.abs(traj(np.array([0.0, traj.duration]), 2)).max(axis=1))
    print(f"{spline:>11} acceleration jumps:           {jump(traj, 2)} deg/s^2")
    print(f"{spline:>11} jerk jumps:                   {jump(traj, 3)} deg/s^3")
    print(f"{spline:>11} |acceleration| at start, end: {ends} deg/s^2")
''', "continuity"),
    md("""
## Which limits bind

Peak over limit for every joint (rows: velocity, acceleration, jerk). The constraints at 1
are the ones that set $T$.
"""),
    code('''
print(" " * 25 + "".join(f"{name:>9}" for name in case.robot.joint_names))
for spline, result in results.items():
    for key, ratio in result.peak_ratio.items():
        print(f"{spline:>11} {key:<13}" + "".join(f"{r:9.3f}" for r in ratio))
'''),
    md("""
## What each form costs and buys

- The paper's **cubic** (`cubic-paper`) is the fastest here: it is free to start and stop
  with a non-zero acceleration, and its jerk, constant on each segment, may sit at its
  limit over a whole segment and change sign at once at a via point. The price is a jerk
  step at every via point and an acceleration step (an unbounded jerk) at both ends, which
  excite vibrations in a real arm: its plan breaks the case's stated boundary.
- The default **cubic** meets the boundary (zero velocity and acceleration at both ends)
  with its two extra knots, and pays for it in total time; its jerk still steps at the
  knots.
- The **quintic** pays some more for a jerk that is continuous through every via point
  and an acceleration that starts and ends at zero, so the jerk stays bounded even at the
  two ends (Figures 6 and 7 of the paper): the smoother motion the paper recommends.
"""),
]


# ------------------------------------------------------------------------------------------
# 03 optimizers
# ------------------------------------------------------------------------------------------

OPTIMIZERS: list[Cell] = [
    md(f"""
# Optimizers: HS, IHS, the paper's new HS and SQP

Four ways to choose the intervals $\\Delta t_i$ of the QH165 quintic case:

- `hs`: harmony search (Geem et al. 2001), the paper's Steps 1-6 (Eq. 11-12);
- `ihs`: improved HS (Mahdavi et al. 2007): the pitch-adjusting rate rises and the
  bandwidth falls during the run;
- `nhs`: the paper's new HS (Eq. 13-17): at every improvisation, a line search from the
  worst harmony along $D = X_{{best}} - X_{{worst}}$, added to IHS (hstraj's reading; the
  paper also says "to the original HS", which `preset="paper"` runs, with the constant
  PAR = 0.35 and bw = 0.1 s of its Section 5);
- `sqp`: sequential quadratic programming (SLSQP) from the paper's start
  $\\{{2.0, \\dots, 2.0\\}}$ s.

The harmony searches use the paper's parameters (H = 10, HMCR = 0.95, PAR = 0.35,
bw = 0.1). If `plan`'s default method is none of these, it is compared too.

{BUDGET_NOTE}
This notebook makes about 30 runs: at its default budget (10 000 evaluations a run) it took
80 s of CPU time, 4 minutes of wall time on a busy 2-core machine (measured with hstraj
0.1.0); the test suite runs it with a small budget.
"""),
    code(setup(
        imports=("from hstraj.planner import DEFAULT_LIMIT_MODE, DEFAULT_METHOD, METHODS",),
        budget="10_000",
    )),
    code('''
import matplotlib.pyplot as plt

case = hstraj.load_case(hstraj.bundled_case_path())
robot = hstraj.load_robot(case.robot.urdf, joint_names=case.robot.joint_names,
                          base_frame=case.robot.base_frame, tip_frame=case.robot.tip_frame)
BEST_KNOWN = case.reference["quintic_total_time"]  # [s]
STOP_BELOW = case.reference["stop_below"]  # the Table V target of this case [s]
SEEDS = (1, 2, 3)
methods = [m for m in ("hs", "ihs", "nhs", "sqp") if m in METHODS]
methods += [m for m in (DEFAULT_METHOD,) if m not in methods]
print("methods:", methods, "| default limit mode:", DEFAULT_LIMIT_MODE)


def run(method: str, seed: int, **kwargs: object) -> hstraj.PlanResult:
    """One quintic run of the QH165 case."""
    return hstraj.plan(case, method=method, seed=seed, max_evals=BUDGET, robot=robot, **kwargs)


def seeds_of(method: str) -> tuple[int, ...]:
    """SQP is deterministic: one run is enough."""
    return SEEDS[:1] if method == "sqp" else SEEDS


def curve(ax: plt.Axes, x: np.ndarray, best: np.ndarray, **style: object) -> None:
    """Best total time so far as a step curve (penalty values above the plot are cut)."""
    ax.step(x, np.where(best < 2 * BEST_KNOWN, best, np.nan), where="post", **style)
'''),
    md("""
## Convergence

Every method spends the whole budget; the history records the best total time found so
far against the evaluations spent and against wall time (one line per seed).
"""),
    code('''
full = {(m, s): run(m, s, limit_mode="scaled") for m in methods for s in seeds_of(m)}
fig, axes = plt.subplots(1, 2, figsize=(12, 4.2), sharey=True, layout="constrained")
for k, method in enumerate(methods):
    for seed in seeds_of(method):
        h = full[method, seed].history
        for ax, x in zip(axes, (h.evaluations, h.wall_time), strict=True):
            curve(ax, x, h.best, color=f"C{k}", label=method if seed == SEEDS[0] else None)
for ax, xlabel in zip(axes, ("evaluations", "wall time [s]"), strict=True):
    ax.axhline(BEST_KNOWN, color="k", linestyle=":", linewidth=1, label="best known")
    ax.axhline(STOP_BELOW, color="0.5", linestyle="--", linewidth=1, label="Table V target")
    ax.set(xscale="log", xlabel=xlabel, ylim=(BEST_KNOWN - 0.05, BEST_KNOWN + 1.0))
    ax.grid(True, alpha=0.3)
axes[0].set_ylabel("best total time T [s]")
axes[0].legend()
for (method, seed), r in full.items():
    print(f"{method:>4} seed {seed}: T = {r.total_time:.4f} s after {r.evaluations} evaluations"
          f" ({r.wall_time:.1f} s)")
'''),
    md("""
## Table V

The paper ran each method ten times, stopping as soon as $T$ fell below a target (6.3 s on
its robot), and reported the running times: SQP 112.8 s, HS 87.4 s, new HS 73.1 s on
average (on 2013 hardware; IHS was not in the table). Here the same rule with this case's
target `stop_below`, in two set-ups side by side: the paper read literally
(`preset="paper"`: the intervals themselves with a penalty, constant PAR and bw, a line
search that accepts feasible points; SQP, HS and NHS) and hstraj's defaults (time-scaled
candidates, IHS schedule over the improvisations; every method). For each: how many runs
reached the target within the budget, and the mean and spread (standard deviation) of the
wall time and of the evaluations it took. `benchmarks/table_v.py` does the same with 20
seeds (results in `benchmarks/results/table_v.md`).
"""),
    code('''
PAPER_MEAN = {"sqp": 112.8, "hs": 87.4, "nhs": 73.1}  # Table V averages [s]
SETUPS = {"paper": {"preset": "paper"}, "hstraj": {"limit_mode": DEFAULT_LIMIT_MODE}}
SETUP_METHODS = {"paper": ["sqp", "hs", "nhs"], "hstraj": methods}
table_v = {
    (name, m, s): run(m, s, stop_below=STOP_BELOW, **kwargs)
    for name, kwargs in SETUPS.items() for m in SETUP_METHODS[name] for s in seeds_of(m)
}
print(f"time to T < {STOP_BELOW} s: runs that reached it; wall [s] / evaluations to it, "
      "mean ± sd")
for name in SETUPS:
    for method in SETUP_METHODS[name]:
        runs = [table_v[name, method, s] for s in seeds_of(method)]
        hit = [r for r in runs if r.feasible and r.total_time < STOP_BELOW]
        cells = "-"
        if hit:
            w = np.array([r.wall_time for r in hit])
            e = np.array([r.evaluations for r in hit])
            cells = f"{w.mean():6.2f} ± {w.std():5.2f} / {e.mean():6.0f} ± {e.std():5.0f}"
        paper = f"(paper: {PAPER_MEAN[method]} s)" if method in PAPER_MEAN else ""
        print(f"{name:>6} {method:>4}: {len(hit)}/{len(runs)} reached  {cells:<32} {paper}")
''', "table-v"),
    md("""
## Time scaling: `limit_mode="scaled"` or `"penalty"`

Searching the intervals themselves (`"penalty"`, as the paper does) needs a rule for a
candidate that breaks a limit; the paper gives none, and hstraj's reading ranks it below
every feasible one: much of the budget goes to candidates that are thrown away. With
rest-to-rest boundaries, stretching time by a factor $s$ divides velocities by $s$,
accelerations by $s^2$ and jerks by $s^3$, so every candidate can instead be stretched by
the smallest $s^* = \\max_j \\max(v_j/VC_j, \\sqrt{a_j/AC_j}, \\sqrt[3]{j_j/JC_j})$ that
makes it feasible with one limit touching (`"scaled"`, hstraj's default): the search then
ranges over the *shapes* of the timing only. SQP handles the limits as constraints, so the
mode concerns the harmony searches.
"""),
    code('''
searches = ["hs", "ihs", "nhs"]
penalty = {(m, s): run(m, s, limit_mode="penalty") for m in searches for s in SEEDS}
fig, axes = plt.subplots(1, len(searches), figsize=(4 * len(searches), 3.6), sharey=True,
                         layout="constrained", squeeze=False)
print(f"best T after {BUDGET} evaluations, seeds {SEEDS}: min / median / max [s]")
for ax, method in zip(axes[0], searches, strict=True):
    for mode, runs, style in (("scaled", full, "-"), ("penalty", penalty, "--")):
        for seed in SEEDS:
            h = runs[method, seed].history
            curve(ax, h.evaluations, h.best, color="C0" if mode == "scaled" else "C3",
                  linestyle=style, label=mode if seed == SEEDS[0] else None)
        t = [runs[method, s].total_time for s in SEEDS]
        print(f"  {method:>4} {mode:>8}: {min(t):.4f} / {np.median(t):.4f} / {max(t):.4f}")
    ax.axhline(BEST_KNOWN, color="k", linestyle=":", linewidth=1)
    ax.set(title=method, xscale="log", xlabel="evaluations",
           ylim=(BEST_KNOWN - 0.05, BEST_KNOWN + 1.5))
    ax.grid(True, alpha=0.3)
axes[0, 0].set_ylabel("best total time T [s]")
axes[0, 0].legend()
plt.show()
''', "modes"),
    md("""
Reading the results. SQP works with exact peaks (hstraj finds them from the polynomial
pieces) and finite-difference gradients: on this case it reaches the best known time in a
few hundred evaluations from the paper's start (and from other starts: try `x0=` in
`plan`), so the ranking of the paper's Table V (new HS fastest, SQP slowest) does not
carry over. The harmony searches need neither a start nor gradients; their spread over
seeds shows how much a run depends on luck at a given budget, and time scaling spares them
the infeasible part of the search space. Raise `HSTRAJ_NOTEBOOK_BUDGET` to see where each
one settles.
"""),
]


# ------------------------------------------------------------------------------------------
# 04 any robot
# ------------------------------------------------------------------------------------------

ANY_ROBOT: list[Cell] = [
    md(f"""
# Any robot: a UR5 and a Panda from example-robot-data

Nothing in hstraj is specific to the QH165: a case names a URDF (a file, or
`example-robot-data:NAME`), the planned joints, the tool frame and the limits. This
notebook plans a Cartesian path for a UR5 (case written as a TOML file) and for the
7 arm joints of a Franka Panda (case given as a dict), then shows what happens when a
pose is out of reach. The example robots are an extra: `pip install "hstraj[examples]"`
(the test extra has them).

{BUDGET_NOTE}
"""),
    code(setup(page=True, imports=(
        "from hstraj.viz.animation import export_result_html",
        "from hstraj.io.case import case_from_dict",
        "from hstraj.viz.plotting import plot_profiles",
    ))),
    md("""
## UR5: a rectangle with the tool pointing down

Five poses: the corners of a 15 cm x 40 cm rectangle 20 cm above the base plane, in front
of the robot, and back to the first. `rpy = [180, 0, 0]` turns the tool's z axis
downwards. IK starts from the usual UR home, elbow up
($q = [0, -90, 90, -90, -90, 0]$ deg). Only the via points lie on the rectangle: in
between, each joint follows its spline, so the tool path bulges (the method times joint
motions through via points; add via points to hold the tool closer to the edges).

Limits: the UR5 datasheet gives 180 deg/s for every joint. It gives no joint acceleration
or jerk limits; 300 deg/s² and 1500 deg/s³ are assumptions, moderate values for this
example. The joint ranges come from the URDF.
"""),
    code('''
def ur5_toml(corners: list[list[float]]) -> str:
    """The UR5 case as TOML text, through the given tool positions [m], tool pointing down."""
    via = "".join(f"\\n[[via_points]]\\nxyz = {xyz}\\nrpy = [180.0, 0.0, 0.0]\\n"
                  for xyz in corners)
    return """
name = "ur5-rectangle"
angle_unit = "deg"

[robot]
urdf = "example-robot-data:ur5"
base_frame = "world"
tip_frame = "tool0"

[limits]
velocity = [180.0, 180.0, 180.0, 180.0, 180.0, 180.0]          # datasheet [deg/s]
acceleration = [300.0, 300.0, 300.0, 300.0, 300.0, 300.0]      # assumed [deg/s^2]
jerk = [1500.0, 1500.0, 1500.0, 1500.0, 1500.0, 1500.0]        # assumed [deg/s^3]

[ik]
seed = [0.0, -90.0, 90.0, -90.0, -90.0, 0.0]  # UR home, elbow up [deg]
""" + via


CORNERS = [[0.45, -0.20, 0.20], [0.45, 0.20, 0.20], [0.30, 0.20, 0.20], [0.30, -0.20, 0.20],
           [0.45, -0.20, 0.20]]
ur5_path = OUT / "ur5_rectangle.toml"
ur5_path.write_text(ur5_toml(CORNERS), encoding="utf-8")
ur5_case = hstraj.load_case(ur5_path)
ur5 = hstraj.plan(ur5_case, seed=1, max_evals=BUDGET)
print(ur5.summary())
print("joint via points [deg]:")
print(np.degrees(ur5.joint_via_points))
reached = ur5.robot.tip_positions(ur5.joint_via_points)
print(f"largest tool position error at the via points: "
      f"{np.abs(reached - ur5_case.via_xyz).max():.1e} m")
''', "ur5"),
    code('''
plot_profiles(ur5)
'''),
    code('''
show_page(export_result_html(ur5, OUT / "ur5_rectangle.html"))
''', "ur5-animation"),
    md("""
## Panda: 7 arm joints, fingers fixed

The Panda model has 9 joints; the case plans `panda_joint1` .. `panda_joint7` and the two
finger joints stay at their neutral value. The tool frame is `panda_hand_tcp`; the path
lifts the hand, carries it over to the other side and sets it down. The arm is redundant:
IK converges to one solution near where it starts, the "ready" pose
$q = [0, -45, 0, -135, 0, 90, 45]$ deg, and each next via point starts from the last.

Limits: Franka's published joint limits (velocity 2.175 / 2.61 rad/s, acceleration 7.5-20
rad/s², jerk 3750-10000 rad/s³): the jerk limits are so high that velocity and
acceleration set the time. This case is written in radians.
"""),
    code('''
panda_case = case_from_dict({
    "name": "panda-transfer",
    "angle_unit": "rad",
    "robot": {
        "urdf": "example-robot-data:panda",
        "joint_names": [f"panda_joint{i}" for i in range(1, 8)],
        "tip_frame": "panda_hand_tcp",
    },
    "limits": {
        "velocity": [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61],
        "acceleration": [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0],
        "jerk": [7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0],
    },
    "ik": {"seed": np.radians([0.0, -45.0, 0.0, -135.0, 0.0, 90.0, 45.0]).tolist()},
    "via_points": [
        {"xyz": xyz, "rpy": [np.pi, 0.0, 0.0]}
        for xyz in ([0.45, -0.30, 0.15], [0.45, -0.30, 0.35], [0.45, 0.00, 0.45],
                    [0.45, 0.30, 0.35], [0.45, 0.30, 0.15])
    ],
})
panda = hstraj.plan(panda_case, seed=1, max_evals=BUDGET)
print(panda.robot)
print(panda.summary())
page_path = export_result_html(panda, OUT / "panda_transfer.html")
print(f"animation: {page_path} ({page_path.stat().st_size / 1e6:.0f} MB, meshes included)")
''', "panda"),

    md("""
## A pose out of reach

The UR5 reaches about 0.85 m from its shoulder. Move the second corner of the rectangle to
1.2 m: inverse kinematics cannot reach it, and `plan` raises `hstraj.errors.IKError`
(a `HstrajError`) naming the via point, the remaining error and what to try. The error
carries the numbers too.
"""),
    code('''
from hstraj.errors import IKError

far_path = OUT / "ur5_unreachable.toml"
far_path.write_text(ur5_toml([CORNERS[0], [1.20, 0.20, 0.20], *CORNERS[2:]]), encoding="utf-8")
try:
    hstraj.plan(hstraj.load_case(far_path), seed=1, max_evals=BUDGET)
except IKError as error:
    print(f"{type(error).__name__}: {error}")
    print(f"via point {error.index}, position error {error.position_error:.3f} m")
''', "unreachable"),
]


# ------------------------------------------------------------------------------------------
# 05 torque limits
# ------------------------------------------------------------------------------------------

TORQUE: list[Cell] = [
    md(f"""
# Torque limits and a payload (the paper's future work)

The paper plans against velocity, acceleration and jerk limits and names dynamics as the
next step. hstraj adds joint torques: from Pinocchio's inverse dynamics (RNEA) on the
robot's full model, gravity included, with a payload fixed to the tool frame. This notebook
plans the shipped case `ur5_torque.toml`: a UR5 from example-robot-data carrying 5 kg,
with its shoulder and wrist torque limits derated so that gravity alone fits but the
kinematic-only optimum does not.

1. the kinematic-only plan (the torque limits dropped) and how far it overshoots them;
2. the torque-limited plan;
3. TOPP-RA with its `JointTorqueConstraint` on the same path: time, jerk and torque side by side.

{BUDGET_NOTE}
"""),
    code(setup(imports=("from hstraj.viz.plotting import plot_profiles",))),
    code("""
import dataclasses

case_path = hstraj.bundled_case_path("ur5_torque")
case = hstraj.load_case(case_path)
robot = hstraj.load_robot(case.robot.urdf, joint_names=case.robot.joint_names,
                          tip_frame=case.robot.tip_frame)
dynamics = hstraj.InverseDynamics(robot, case.payload)  # the payload sits on tool0
print("payload:", case.payload)
print("torque limits [N m]:", case.torque, " URDF effort limits:", dynamics.effort_limit)
"""),
    md("""
## 1. Kinematic limits only

The same case without its `torque` limits. Its torques, recomputed here from the exported
samples, break the derated limits by tens of percent.
"""),
    code("""
kinematic = hstraj.plan(dataclasses.replace(case, torque=None), robot=robot, max_evals=BUDGET)
print(kinematic.summary())


def torque_ratio(result: hstraj.PlanResult, rate: float = 1000.0) -> np.ndarray:
    \"\"\"Worst |torque| / limit per joint over samples of the trajectory at `rate` Hz.\"\"\"
    s = result.trajectory.sample(rate)
    tau = dynamics(s.position, s.velocity, s.acceleration)
    return np.abs(tau).max(axis=0) / case.torque


print(f"kinematic-only: T = {kinematic.total_time:.4f} s, "
      f"worst torque ratio {torque_ratio(kinematic).max():.3f}")
print("per joint:", torque_ratio(kinematic))
""", "kinematic"),
    md("""
## 2. Torque-limited plan

With `torque` in `[limits]` the planner adds the torque constraint: each segment is
sampled, every sampled maximum refined until it stops growing, and the smallest feasible
time scale of every sample has a closed form, since stretching time by $s$ turns the
torque into $g + (\\tau_0 - g)/s^2$. The summary lists the torque peak ratios; the profile
plot gets a torque row.
"""),
    code("""
limited = hstraj.plan(case, robot=robot, max_evals=BUDGET)
print(limited.summary())
print(f"torque-limited: T = {limited.total_time:.4f} s, "
      f"worst torque ratio (1 kHz samples) {torque_ratio(limited).max():.6f}")
""", "limited"),
    code("""
plot_profiles(limited)
"""),
    md("""
## 3. TOPP-RA on the same path

TOPP-RA (`toppra`) finds the time-optimal parametrisation of a *fixed* path under velocity,
acceleration and torque constraints (`JointTorqueConstraint`, which takes the same kind of
inverse-dynamics callable), but has no jerk limit and does not move the via-point timing.
Given the path of the torque-limited plan, it is faster, with a jerk that jumps at every
grid point, and it meets the torque limits only at its grid points.
"""),
    code("""
import toppra as ta
import toppra.algorithm as algo
import toppra.constraint as constraint

lim = limited.limits
ts = np.linspace(0.0, limited.total_time, 2001)
pts = limited.trajectory(ts)
# Chord length as the path parameter: the plan's own time stops at the rest-to-rest ends.
s = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))))
path = ta.SplineInterpolator(s, pts)
cons = [
    constraint.JointVelocityConstraint(np.column_stack([-lim.velocity, lim.velocity])),
    constraint.JointAccelerationConstraint(np.column_stack([-lim.acceleration, lim.acceleration])),
    constraint.JointTorqueConstraint(dynamics, np.column_stack([-lim.torque, lim.torque]),
                                     np.zeros(6)),
]
topp = algo.TOPPRA(cons, path, gridpoints=np.linspace(0.0, s[-1], 401),
                   parametrizer="ParametrizeConstAccel").compute_trajectory(0.0, 0.0)
tt = np.linspace(0.0, topp.duration, 20001)
q, qd, qdd = topp(tt), topp(tt, 1), topp(tt, 2)
topp_torque = (np.abs(dynamics(q, qd, qdd)).max(axis=0) / lim.torque).max()
topp_jerk = (np.abs(np.diff(qdd, axis=0) / np.diff(tt)[:, None]).max(axis=0) / lim.jerk).max()


def jerk_ratio(result: hstraj.PlanResult) -> float:
    return float(result.peak_ratio["jerk"].max())


print(f"{'':>16} {'T [s]':>8} {'jerk/limit':>11} {'torque/limit':>13}")
for name, T, jerk, torque in (
    ("kinematic-only", kinematic.total_time, jerk_ratio(kinematic), torque_ratio(kinematic).max()),
    ("torque-limited", limited.total_time, jerk_ratio(limited), torque_ratio(limited).max()),
    ("TOPP-RA", topp.duration, topp_jerk, topp_torque),
):
    print(f"{name:>16} {T:8.4f} {jerk:11.3f} {torque:13.4f}")
""", "toppra"),
    md("""
What "within the torque limits" means here: torque is not a polynomial in time, so each
segment is sampled (16 points) and every sampled maximum is refined by safeguarded
parabolic steps until it grows by less than 1e-12 (relative); a maximum narrower than the
sample spacing that no sample sees would be missed. The test suite recomputes the torques
of the exported samples with an independent RNEA (`benchmarks/torque_reference.py`) and
finds them within the limits to 1e-6.
"""),
]


NOTEBOOKS: dict[str, list[Cell]] = {
    "01_quickstart.ipynb": QUICKSTART,
    "02_cubic_vs_quintic.ipynb": CUBIC_VS_QUINTIC,
    "03_optimizers.ipynb": OPTIMIZERS,
    "04_any_robot.ipynb": ANY_ROBOT,
    "05_torque.ipynb": TORQUE,
}


def build(cells: list[Cell]) -> nbformat.NotebookNode:
    """A notebook (nbformat 4) with the cells, no outputs, and stable cell ids."""
    nb = new_notebook()
    nb.metadata = {
        "kernelspec": {"display_name": "Python 3", "language": "python", "name": "python3"},
        "language_info": {"name": "python"},
    }
    for k, (kind, source, tags) in enumerate(cells):
        cell = new_markdown_cell(source) if kind == "md" else new_code_cell(source)
        cell.id = f"cell-{k:02d}"  # stable ids: regenerating gives the same file
        if tags:
            cell.metadata["tags"] = list(tags)
        nb.cells.append(cell)
    nbformat.validate(nb)
    return nb


def texts() -> dict[str, str]:
    """File name -> the text of each notebook as this script writes it."""
    return {name: nbformat.writes(build(cells)) + "\n" for name, cells in NOTEBOOKS.items()}


def main(argv: list[str] | None = None) -> int:
    """Write the notebooks (or, with --check, report the out-of-date ones)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only check, write nothing")
    args = parser.parse_args(argv)
    stale = []
    for name, text in texts().items():
        path = HERE / name
        if path.is_file() and path.read_text(encoding="utf-8") == text:
            continue
        stale.append(name)
        if not args.check:
            path.write_text(text, encoding="utf-8")
    if args.check and stale:
        print("out of date (run notebooks/_build.py):", ", ".join(stale))
        return 1
    print(("rewrote: " + ", ".join(stale)) if stale and not args.check else "up to date")
    return 0


if __name__ == "__main__":
    sys.exit(main())
