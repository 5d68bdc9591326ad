"""The tutorial notebooks run top to bottom on this install and are committed without outputs.

Each notebook is executed once (module-scoped cache) by nbclient in a kernel of this very
interpreter (a kernelspec in a private JUPYTER_PATH), with a small evaluation budget, in a
temporary working directory that also receives every file it writes. The checks on the
printed numbers use references the notebooks do not compute: the best known total times
of the case file, the theory of B-spline continuity, the geometry of the poses.
"""

from __future__ import annotations

import importlib.util
import json
import re
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

from hstraj.io.case import bundled_case_path, load_case  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK_DIR = ROOT / "notebooks"
NAMES = (
    "01_quickstart.ipynb",
    "02_cubic_vs_quintic.ipynb",
    "03_optimizers.ipynb",
    "04_any_robot.ipynb",
    "05_torque.ipynb",
)
KERNEL = "hstraj-test-python"
TEST_BUDGET = 1500  # evaluations per optimizer run: keeps each notebook well under a minute
CELL_TIMEOUT = 600  # [s]
PROBE = "import sys\nprint(sys.prefix)"
SUMMARY = re.compile(r"T = ([0-9.]+) s, (feasible|INFEASIBLE)")
#: Files each notebook must leave in its output folder.
WRITES = {
    "01_quickstart.ipynb": ("qh165_quintic.html", "qh165_quintic.csv", "qh165_quintic.json"),
    "04_any_robot.ipynb": ("ur5_rectangle.html", "panda_transfer.html"),
}


def _build_module() -> ModuleType:
    spec = importlib.util.spec_from_file_location("notebook_build", NOTEBOOK_DIR / "_build.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class Executed:
    """An executed notebook: its cells with outputs, its folders and its run time."""

    def __init__(self, nb: Any, work: Path, out: Path, seconds: float) -> None:
        self.nb = nb
        self.work = work
        self.out = out
        self.seconds = seconds

    def tagged(self, tag: str) -> Any:
        cells = [c for c in self.nb.cells if tag in c.get("metadata", {}).get("tags", [])]
        assert len(cells) == 1, f"expected one cell tagged {tag!r}, found {len(cells)}"
        return cells[0]

    def stdout(self, tag: str) -> str:
        cell = self.tagged(tag)
        return "".join(
            o.get("text", "") for o in cell.outputs if o.output_type == "stream"
            and o.get("name") == "stdout"
        )

    def mime(self, tag: str, kind: str) -> list[str]:
        cell = self.tagged(tag)
        return [
            o["data"][kind]
            for o in cell.outputs
            if o.output_type in ("display_data", "execute_result") and kind in o.get("data", {})
        ]


@pytest.fixture(scope="module")
def kernel_env(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """A kernelspec of this interpreter in a private JUPYTER_PATH, and private runtime dirs."""
    root = tmp_path_factory.mktemp("jupyter")
    spec_dir = root / "data" / "kernels" / KERNEL
    spec_dir.mkdir(parents=True)
    spec = {
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "hstraj test kernel",
        "language": "python",
    }
    (spec_dir / "kernel.json").write_text(json.dumps(spec), encoding="utf-8")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("JUPYTER_PATH", str(root / "data"))
        mp.setenv("JUPYTER_RUNTIME_DIR", str(root / "runtime"))
        mp.setenv("IPYTHONDIR", str(root / "ipython"))
        mp.setenv("HSTRAJ_NOTEBOOK_BUDGET", str(TEST_BUDGET))
        yield root


@pytest.fixture(scope="module")
def executed(
    kernel_env: Path, tmp_path_factory: pytest.TempPathFactory
) -> Callable[[str], Executed]:
    """Run a notebook (once per module) and return it with its outputs."""
    cache: dict[str, Executed] = {}

    def run(name: str) -> Executed:
        if name not in cache:
            work = tmp_path_factory.mktemp(Path(name).stem)
            out = work / "out"
            nb = nbformat.read(NOTEBOOK_DIR / name, as_version=4)
            # Which interpreter runs the kernel: checked by the tests, not part of the file.
            nb.cells.insert(0, nbformat.v4.new_code_cell(PROBE))
            client = nbclient.NotebookClient(
                nb,
                kernel_name=KERNEL,
                timeout=CELL_TIMEOUT,
                resources={"metadata": {"path": str(work)}},
            )
            start = time.perf_counter()
            with pytest.MonkeyPatch.context() as mp:
                mp.setenv("HSTRAJ_NOTEBOOK_OUT", str(out))
                client.execute()  # raises CellExecutionError on the first failing cell
            cache[name] = Executed(nb, work, out, time.perf_counter() - start)
        return cache[name]

    return run


def _summaries(text: str) -> list[tuple[float, bool]]:
    return [(float(t), verdict == "feasible") for t, verdict in SUMMARY.findall(text)]


def _find(pattern: str, text: str) -> tuple[str, ...]:
    match = re.search(pattern, text)
    assert match is not None, f"{pattern!r} not in the output:\n{text}"
    return match.groups()


def _array(line: str) -> list[float]:
    """The numbers of a printed numpy array ``[1.2 3.  4.5]`` at the end of ``line``."""
    inside = line[line.index("[") + 1 : line.rindex("]")]
    return [float(x) for x in inside.split()]


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_notebook_runs_top_to_bottom(name: str, executed: Callable[[str], Executed]) -> None:
    ran = executed(name)
    errors = [
        o for c in ran.nb.cells if c.cell_type == "code" for o in c.outputs
        if o.output_type == "error"
    ]
    assert not errors
    probe = ran.nb.cells[0]
    assert probe.source == PROBE
    assert probe.outputs[0]["text"].strip() == sys.prefix  # the kernel is this venv's python
    for file in WRITES.get(name, ()):
        assert (ran.out / file).stat().st_size > 0, f"{name} did not write {file}"
    print(f"{name}: {ran.seconds:.1f} s")


@pytest.mark.slow
def test_quickstart_plans_the_case_near_its_best_known_time(
    executed: Callable[[str], Executed],
) -> None:
    ran = executed("01_quickstart.ipynb")
    [(total, feasible)] = _summaries(ran.stdout("summary"))
    best_known = load_case(bundled_case_path()).reference["quintic_total_time"]
    assert feasible
    # no feasible timing can beat the optimum; the plan lands within 1 % of it
    assert best_known * (1 - 1e-6) <= total <= best_known * 1.01
    [iframe] = ran.mime("animation", "text/html")
    assert iframe.strip().startswith("<iframe") and 'srcdoc="' in iframe and "MeshCat" in iframe
    page = (ran.out / "qh165_quintic.html").read_text(encoding="utf-8")
    assert "MeshCat.Viewer" in page and "<script src=" not in page  # self-contained


@pytest.mark.slow
def test_cubic_is_faster_and_quintic_jerk_is_continuous(
    executed: Callable[[str], Executed],
) -> None:
    ran = executed("02_cubic_vs_quintic.ipynb")
    times = dict(re.findall(r"(cubic-paper|cubic|quintic): T = ([0-9.]+) s",
                            ran.stdout("times")))
    reference = load_case(bundled_case_path()).reference
    paper, cubic, quintic = (float(times[k]) for k in ("cubic-paper", "cubic", "quintic"))
    assert reference["cubic_total_time"] * (1 - 1e-6) <= paper
    assert reference["quintic_total_time"] * (1 - 1e-6) <= quintic
    assert paper < cubic and paper < quintic
    lines = {
        tuple(line.split(":")[0].split()): _array(line)
        for line in ran.stdout("continuity").splitlines()
        if "[" in line
    }
    # C2 cubics: acceleration continuous, jerk jumps; C4 quintic: both continuous
    for form in ("cubic-paper", "cubic"):
        assert max(lines[form, "acceleration", "jumps"]) < 1e-3
        assert max(lines[form, "jerk", "jumps"]) > 1.0
    assert max(lines["quintic", "acceleration", "jumps"]) < 1e-3
    assert max(lines["quintic", "jerk", "jumps"]) < 1e-3
    # rest to rest: the paper's cubic cannot hold the end accelerations at 0; the others do
    assert max(lines["cubic-paper", "|acceleration|", "at", "start,", "end"]) > 1.0
    assert max(lines["cubic", "|acceleration|", "at", "start,", "end"]) < 1e-6
    assert max(lines["quintic", "|acceleration|", "at", "start,", "end"]) < 1e-6


@pytest.mark.slow
def test_optimizer_comparison_reports_every_method(executed: Callable[[str], Executed]) -> None:
    ran = executed("03_optimizers.ipynb")
    table = ran.stdout("table-v")
    rows = {" ".join(line.split(":")[0].split()): line for line in table.splitlines()[1:]}
    # The literal preset (the paper's three methods) beside hstraj's defaults (every method)
    for key in ("paper sqp", "paper hs", "paper nhs", *(f"hstraj {m}" for m in
                ("hs", "ihs", "nhs", "sqp"))):
        assert key in rows, key
    # SQP from {2.0, ...} reaches the target in a few hundred evaluations (deterministic)
    for key in ("paper sqp", "hstraj sqp"):
        wall, evals = _find(r"1/1 reached\s+([0-9.]+) ± +[0-9.]+ / +([0-9]+)", rows[key])
        assert int(evals) <= TEST_BUDGET + 10 and float(wall) > 0
        assert "(paper: 112.8 s)" in rows[key]
    best_known = load_case(bundled_case_path()).reference["quintic_total_time"]
    modes = re.findall(
        r"(\w+)\s+(scaled|penalty): ([0-9.]+) / ([0-9.]+) / ([0-9.]+)", ran.stdout("modes")
    )
    assert {(m, mode) for m, mode, *_ in modes} >= {
        (m, mode) for m in ("hs", "ihs", "nhs") for mode in ("scaled", "penalty")
    }
    for _, _, lo, med, hi in modes:
        assert best_known * (1 - 1e-6) <= float(lo) <= float(med) <= float(hi)


@pytest.mark.slow
def test_any_robot_plans_ur5_and_panda_and_reports_unreachable_pose(
    executed: Callable[[str], Executed],
) -> None:
    ran = executed("04_any_robot.ipynb")
    ur5 = ran.stdout("ur5")
    [(_, feasible)] = _summaries(ur5)
    assert feasible
    [error] = map(float, _find(r"tool position error at the via points: (\S+) m", ur5))
    assert error < 1e-8
    [(_, feasible)] = _summaries(ran.stdout("panda"))
    assert feasible
    assert ran.mime("ur5-animation", "text/html")
    text = ran.stdout("unreachable")
    assert text.startswith("IKError: IK failed at via point 1:")
    # the pose is 1.2 m out; the UR5 reaches about 0.85 m: tens of centimetres are missing
    [missing] = map(float, _find(r"via point 1, position error ([0-9.]+) m", text))
    assert 0.1 < missing < 1.0


@pytest.mark.slow
def test_torque_notebook_kinematic_overshoot_limited_plan_and_toppra(
    executed: Callable[[str], Executed],
) -> None:
    ran = executed("05_torque.ipynb")
    [t_kin, worst_kin] = map(float, _find(
        r"kinematic-only: T = ([0-9.]+) s, worst torque ratio ([0-9.]+)", ran.stdout("kinematic")))
    [t_lim, worst_lim] = map(float, _find(
        r"torque-limited: T = ([0-9.]+) s, worst torque ratio \(1 kHz samples\) ([0-9.]+)",
        ran.stdout("limited")))
    # Independent reference optimum of the case (benchmarks/torque_reference.py).
    ref = json.loads((ROOT / "benchmarks" / "results" / "torque_reference.json").read_text())
    assert worst_kin > 1.2 and t_kin < t_lim
    assert worst_lim <= 1.0 + 1e-6
    assert abs(t_lim - ref["total_time"]) <= 0.005 * ref["total_time"]
    rows = {line[:16].strip(): [float(x) for x in line[16:].split()]
            for line in ran.stdout("toppra").splitlines()[1:]}
    assert rows["torque-limited"][0] == pytest.approx(t_lim, abs=1e-4)
    t_topp, jerk_topp, _ = rows["TOPP-RA"]
    assert t_topp < t_lim and jerk_topp > 10.0  # no jerk limit: the jerk is unbounded


def test_committed_notebooks_are_stripped() -> None:
    found = sorted(p.name for p in NOTEBOOK_DIR.glob("*.ipynb"))
    assert found == sorted(NAMES)
    for name in NAMES:
        nb = nbformat.read(NOTEBOOK_DIR / name, as_version=4)
        nbformat.validate(nb)
        assert "widgets" not in nb.metadata, name
        for cell in nb.cells:
            assert set(cell.metadata) <= {"tags"}, (name, cell.id)
            if cell.cell_type == "code":
                assert cell.outputs == [] and cell.execution_count is None, (name, cell.id)
        code_cells = [c for c in nb.cells if c.cell_type == "code"]
        assert 5 <= len(code_cells) and len(nb.cells) <= 20, name  # short enough to read
        assert "HSTRAJ_NOTEBOOK_BUDGET" in code_cells[0].source, name


def test_committed_notebooks_match_their_generator() -> None:
    build = _build_module()
    for name, text in build.texts().items():
        assert (NOTEBOOK_DIR / name).read_text(encoding="utf-8") == text, (
            f"{name} differs from notebooks/_build.py; run .venv/bin/python notebooks/_build.py"
        )
