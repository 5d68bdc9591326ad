"""Tests of hstraj.batch and ``hstraj batch``: many cases, local processes or a Dask cluster."""

from __future__ import annotations

import concurrent.futures as cf
import csv
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import hstraj
from hstraj.batch import BatchOptions, plan_many
from hstraj.cli import main
from hstraj.io.case import bundled_case_path, bundled_robot_path

SMALL = BatchOptions(max_evals=200, html=False)


def _case(tmp: Path, name: str, *, unreachable: bool = False) -> Path:
    text = bundled_case_path().read_text().replace('name = "qh165-spot-weld"', f'name = "{name}"')
    text = text.replace('urdf = "robots/qh165.urdf"', f'urdf = "{bundled_robot_path()}"')
    if unreachable:  # the first tool position 30 m away
        text = text.replace("xyz = [1.60, -0.60, 0.90]", "xyz = [30.0, -0.60, 0.90]")
    path = tmp / f"{name}.toml"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def cases(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    tmp = tmp_path_factory.mktemp("cases")
    bad = tmp / "broken.toml"
    bad.write_text("name = 'broken'\nangle_unit = [\n")
    return [_case(tmp, "cell-a"), bad, _case(tmp, "cell-b", unreachable=True),
            _case(tmp, "cell-a-again").with_name("cell-a-again.toml")]


def _summary(out: Path) -> list[dict[str, str]]:
    with (out / "summary.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def test_local_pool_plans_every_case_and_survives_failures(cases, tmp_path) -> None:
    out = tmp_path / "out"
    rows = plan_many(cases, out=out, options=SMALL, jobs=2)
    assert [r.case for r in rows] == ["cell-a", "broken.toml", "cell-b", "cell-a-again"]
    good, broken, unreachable, again = rows
    assert good.error == "" and good.feasible and good.T is not None and good.T > 0
    assert "malformed TOML" in broken.error and broken.T is None
    assert unreachable.error and unreachable.T is None  # IK cannot reach 30 m
    assert again.error == "" and again.T == pytest.approx(good.T, rel=1e-12)
    assert sorted(p.name for p in out.iterdir()) == ["cell-a", "cell-a-again", "summary.csv"]
    table = _summary(out)
    assert list(table[0]) == ["case", "spline", "method", "T", "feasible", "evaluations",
                              "wall_time", "error", "folder"]
    assert [t["case"] for t in table] == [r.case for r in rows]
    assert table[0]["feasible"] == "True" and float(table[0]["T"]) == good.T
    assert table[1]["T"] == "" and "malformed" in table[1]["error"]
    assert all(float(t["wall_time"]) > 0 for t in table)


def test_each_case_is_written_exactly_as_plan_writes_it(cases, tmp_path) -> None:
    out = tmp_path / "batch"
    plan_many(cases[:1], out=out, options=SMALL, jobs=1)
    single = tmp_path / "single"
    assert main(["plan", str(cases[0]), "--out", str(single), "--max-evals", "200",
                 "--no-html", "--quiet"]) == 0
    names = sorted(p.name for p in single.iterdir())
    assert sorted(p.name for p in (out / "cell-a").iterdir()) == names
    for name in ("trajectory.csv", "trajectory.json"):
        assert (out / "cell-a" / name).read_bytes() == (single / name).read_bytes()


def test_any_executor_and_a_progress_bar(cases, tmp_path, capsys) -> None:
    with cf.ThreadPoolExecutor(max_workers=2) as pool:
        rows = plan_many([cases[0], cases[1]], pool, options=SMALL, progress=True)
    assert rows[0].files and "trajectory.csv" in rows[0].files and rows[1].error
    err = capsys.readouterr().err
    assert "cases" in err and "2/2" in err
    assert hstraj.plan_many is plan_many


def test_cli_batch_on_a_dask_local_cluster(cases, tmp_path) -> None:
    pytest.importorskip("distributed")
    out = tmp_path / "dask"
    script = textwrap.dedent(f"""
        import sys
        from distributed import LocalCluster
        from hstraj.cli import main
        with LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                          host="127.0.0.1", protocol="tcp", dashboard_address=None) as cluster:
            code = main(["batch", {str(cases[0])!r}, {str(cases[1])!r}, "--out", {str(out)!r},
                         "--scheduler", cluster.scheduler_address, "--max-evals", "200",
                         "--no-html"])
        sys.exit(code)
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 2, proc.stderr  # one case fails: status 2, the other is planned
    table = _summary(out)
    assert [t["case"] for t in table] == ["cell-a", "broken.toml"]
    assert table[0]["feasible"] == "True" and table[1]["error"]
    assert (out / "cell-a" / "trajectory.csv").is_file()
    assert "2 cases: 1 planned, 0 infeasible, 1 failed" in proc.stdout


def test_unreachable_scheduler_is_one_line(tmp_path, capsys) -> None:
    pytest.importorskip("distributed")
    code = main(["batch", str(bundled_case_path()), "--out", str(tmp_path),
                 "--scheduler", "tcp://127.0.0.1:9", "--max-evals", "50"])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot reach the Dask scheduler" in err[0]
