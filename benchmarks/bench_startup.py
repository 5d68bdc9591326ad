"""The first plan in a fresh process: what the compiled kernels cost it, prebuilt, cold, warm.

Each measurement is a new interpreter that runs ``hstraj.plan(hstraj.bundled_case_path(),
spline=...)`` once and reports the wall and CPU time of ``import hstraj`` and of the plan
(and the optimizer's own ``wall_time``), and whether the kernels were the ones built at
install (`hstraj.spline.aot`) and numba was imported:

- ``prebuilt``: as installed, with a new and empty numba cache folder (``NUMBA_CACHE_DIR``):
  the first plan on a machine, with the kernels built by ``pip install``;
- ``cold``: ``HSTRAJ_KERNELS=jit`` and a new and empty cache folder, so the kernels the plan
  needs are compiled on first use (as without the prebuilt module);
- ``warm``: ``HSTRAJ_KERNELS=jit`` and the same folder again, so they load from the cache;
- ``--build``: also time `hstraj.spline.aot.build` once, in a fresh interpreter (what the
  install spends on the kernels instead);
- ``--baseline-root DIR``: the same plan from another checkout (e.g. a ``git worktree`` of
  the commit before the compiled kernel), for "today's" first plan;
- ``--compare-root DIR``: ``cold`` and ``warm`` again with another checkout's code (e.g. the
  commit before a change to the kernels), interleaved with this one's, for its compilation
  side by side.

The machine is shared: runs are interleaved (cold, warm, baseline, cold, ...) and CPU times,
less sensitive to other processes than wall times, are reported beside them; the figures are
medians over ``--repeats``.

    .venv/bin/python benchmarks/bench_startup.py --baseline-root ../wt-base   # ~1-2 min

Writes ``startup.json`` and ``startup.md`` into ``--out`` (default benchmarks/results).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import write_results  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

PROBE = """
import json, sys, time
w0, c0 = time.perf_counter(), time.process_time()
import hstraj
w1, c1 = time.perf_counter(), time.process_time()
result = hstraj.plan(hstraj.bundled_case_path(), spline=sys.argv[1])
w2, c2 = time.perf_counter(), time.process_time()
try:
    from hstraj.spline.compiled import prebuilt
    built = prebuilt()
except ImportError:  # a checkout from before the prebuilt kernels
    built = False
print(json.dumps({"import_wall": w1 - w0, "import_cpu": c1 - c0, "plan_wall": w2 - w1,
                  "plan_cpu": c2 - c1, "optimizer_wall": result.wall_time,
                  "total_time": result.total_time, "numba": "numba" in sys.modules,
                  "prebuilt": built}))
"""

BUILD = """
import json, resource, sys, tempfile, time, sysconfig
from pathlib import Path
w0, c0 = time.perf_counter(), time.process_time()
from hstraj.spline import aot
with tempfile.TemporaryDirectory() as tmp:
    aot.build(Path(tmp) / ("_kernels" + sysconfig.get_config_var("EXT_SUFFIX")))
kids = resource.getrusage(resource.RUSAGE_CHILDREN)
print(json.dumps({"wall": time.perf_counter() - w0, "cpu": time.process_time() - c0,
                  "cpu_children": kids.ru_utime + kids.ru_stime}))
"""


def probe(root: Path, spline: str, cache: Path | None, *, jit: bool = True) -> dict[str, Any]:
    """One fresh interpreter planning the bundled case with the code under ``root``.

    ``jit``: with ``HSTRAJ_KERNELS=jit`` (kernels compiled on first use or read from numba's
    cache), else as installed (the prebuilt kernels, if built).
    """
    env = dict(os.environ, PYTHONPATH=str(root))
    env.pop("NUMBA_CACHE_DIR", None)
    env.pop("HSTRAJ_KERNELS", None)
    if jit:
        env["HSTRAJ_KERNELS"] = "jit"
    if cache is not None:
        env["NUMBA_CACHE_DIR"] = str(cache)
    proc = subprocess.run([sys.executable, "-c", PROBE, spline], env=env, capture_output=True,
                          text=True, check=False, cwd=root)
    if proc.returncode:
        raise SystemExit(f"probe failed under {root}:\n{proc.stderr}")
    out: dict[str, Any] = json.loads(proc.stdout.strip().splitlines()[-1])
    return out


def summary(runs: list[dict[str, Any]]) -> dict[str, Any]:
    keys = ("import_wall", "import_cpu", "plan_wall", "plan_cpu", "optimizer_wall")
    return {key: statistics.median(r[key] for r in runs) for key in keys} | {
        "runs": runs, "total_time": runs[0]["total_time"],
        "prebuilt": all(r.get("prebuilt", False) for r in runs),
        "numba": any(r.get("numba", True) for r in runs)}


def time_build(root: Path) -> dict[str, Any]:
    """`hstraj.spline.aot.build` once in a fresh interpreter: wall and CPU [s]."""
    proc = subprocess.run([sys.executable, "-c", BUILD], env=dict(os.environ, PYTHONPATH=str(root)),
                          capture_output=True, text=True, check=False, cwd=root)
    if proc.returncode:
        raise SystemExit(f"build failed under {root}:\n{proc.stderr}")
    out: dict[str, Any] = json.loads(proc.stdout.strip().splitlines()[-1])
    return out


def markdown(record: dict[str, Any]) -> str:
    lines = [
        "# The first plan in a fresh process",
        "",
        f"`hstraj.plan(hstraj.bundled_case_path(), spline=...)` in a new interpreter; medians of "
        f"{record['repeats']} interleaved runs on a shared machine ({record['machine']}). "
        "prebuilt: as installed (kernels built by pip install), empty numba cache; cold: "
        "HSTRAJ_KERNELS=jit, empty numba cache (kernels compiled on first use); warm: "
        "HSTRAJ_KERNELS=jit, cache hit; baseline: "
        f"{record.get('baseline', 'not measured')}; (compare): "
        f"{record.get('compare', 'not measured')}.",
        "",
        "| spline | run | import hstraj: wall / CPU [s] | first plan: wall / CPU [s] | "
        "optimizer [s] | T [s] | prebuilt kernels | numba imported |",
        "|:---|:---|---:|---:|---:|---:|:---|:---|",
    ]
    for spline, modes in record["results"].items():
        for mode, s in modes.items():
            lines.append(
                f"| {spline} | {mode} | {s['import_wall']:.2f} / {s['import_cpu']:.2f} | "
                f"{s['plan_wall']:.2f} / {s['plan_cpu']:.2f} | {s['optimizer_wall']:.3f} | "
                f"{s['total_time']:.5f} | {'yes' if s['prebuilt'] else 'no'} | "
                f"{'yes' if s['numba'] else 'no'} |"
            )
    lines += ["", "Compilation (cold minus warm, first plan): " + ", ".join(
        f"{spline} {m['cold']['plan_cpu'] - m['warm']['plan_cpu']:.2f} s CPU "
        f"({m['cold']['plan_wall'] - m['warm']['plan_wall']:.2f} s wall)"
        for spline, m in record["results"].items()) + "."]
    if all("prebuilt" in m for m in record["results"].values()):
        lines += ["", "Prebuilt minus warm, first plan: " + ", ".join(
            f"{spline} {m['prebuilt']['plan_cpu'] - m['warm']['plan_cpu']:+.2f} s CPU "
            f"({m['prebuilt']['plan_wall'] - m['warm']['plan_wall']:+.2f} s wall)"
            for spline, m in record["results"].items()) + "."]
    if "build" in record:
        b = record["build"]
        lines += ["", f"`hstraj.spline.aot.build` (the install's kernel build, all three entry "
                  f"points): {b['wall']:.1f} s wall, {b['cpu']:.1f} s CPU in numba and LLVM, "
                  f"{b['cpu_children']:.1f} s CPU in gcc (numba's C helpers, the link)."]
    if "compare" in record:
        lines += ["", f"The same for the compared checkout ({record['compare']}): " + ", ".join(
            f"{spline} {m['cold (compare)']['plan_cpu'] - m['warm (compare)']['plan_cpu']:.2f} s "
            f"CPU ({m['cold (compare)']['plan_wall'] - m['warm (compare)']['plan_wall']:.2f} s "
            "wall)" for spline, m in record["results"].items()) + "."]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--splines", nargs="+", default=["quintic", "cubic"])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--baseline-root", type=Path, default=None,
                        help="another checkout to time the same first plan with")
    parser.add_argument("--compare-root", type=Path, default=None,
                        help="another checkout to time cold and warm beside this one")
    parser.add_argument("--build", action="store_true",
                        help="also time the ahead-of-time build of the kernels")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    args = parser.parse_args(argv)
    record: dict[str, Any] = {
        "what": "first plan of the bundled case in a fresh interpreter",
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
        f"load average at start {[round(x, 2) for x in os.getloadavg()]}",
        "repeats": args.repeats,
        "results": {},
    }
    if args.baseline_root is not None:
        record["baseline"] = str(args.baseline_root.resolve())
    if args.compare_root is not None:
        commit = subprocess.run(["git", "-C", str(args.compare_root), "rev-parse", "--short",
                                 "HEAD"], capture_output=True, text=True, check=False).stdout
        record["compare"] = f"{args.compare_root.resolve()} (commit {commit.strip() or '?'})"
    with tempfile.TemporaryDirectory() as tmp:
        for spline in args.splines:
            runs: dict[str, list[dict[str, Any]]] = {"prebuilt": [], "cold": [], "warm": []}
            if args.baseline_root is not None:
                runs["baseline"] = []
            if args.compare_root is not None:
                runs["cold (compare)"], runs["warm (compare)"] = [], []
            for rep in range(args.repeats):
                cache = Path(tmp) / f"{spline}-{rep}"
                runs["prebuilt"].append(probe(ROOT, spline, Path(tmp) / f"{spline}-{rep}-pre",
                                              jit=False))
                runs["cold"].append(probe(ROOT, spline, cache))
                runs["warm"].append(probe(ROOT, spline, cache))
                if args.compare_root is not None:
                    other = Path(tmp) / f"{spline}-{rep}-compare"
                    runs["cold (compare)"].append(probe(args.compare_root, spline, other))
                    runs["warm (compare)"].append(probe(args.compare_root, spline, other))
                if args.baseline_root is not None:
                    runs["baseline"].append(probe(args.baseline_root, spline, None, jit=False))
                print(spline, rep, {k: round(v[-1]["plan_wall"], 2) for k, v in runs.items()},
                      flush=True)
            record["results"][spline] = {mode: summary(r) for mode, r in runs.items()}
    if args.build:
        record["build"] = time_build(ROOT)
    write_results(record, markdown(record), args.out, "startup", quiet=False)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
