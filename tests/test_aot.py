"""Tests of hstraj.spline.aot: the kernels built ahead of time, and when they are used.

The reference for the prebuilt module is the same source compiled on first use by numba
(`hstraj.spline.compiled.jit_entry_points`): built from one source with the same
float rules and LLVM settings, the two must agree bit for bit, on good candidates and on
the failures they report (a system that cannot be solved, an ill-conditioned quintic,
peaks that overflow). The module is built once here, into a temporary folder (about 10 s).
"""

from __future__ import annotations

import importlib.machinery
import importlib.metadata
import importlib.util
import json
import pickle
import sysconfig
import types
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hstraj.spline import aot, compiled

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> types.ModuleType:
    """The kernels built by `aot.build` into a temporary folder, imported from there."""
    folder = tmp_path_factory.mktemp("kernels")
    path = aot.build(folder / ("_kernels" + sysconfig.get_config_var("EXT_SUFFIX")))
    assert sorted(p.name for p in folder.iterdir()) == [path.name]  # nothing else left
    loader = importlib.machinery.ExtensionFileLoader("_kernels", str(path))
    spec = importlib.util.spec_from_file_location("_kernels", path, loader=loader)
    assert spec is not None
    module = importlib.util.module_from_spec(spec)
    loader.exec_module(module)
    return module


def _walk(rng: np.random.Generator, n: int, m: int) -> np.ndarray:
    """Via points joint-major (n, m + 1) [rad]: a random walk."""
    return np.ascontiguousarray(np.cumsum(rng.normal(scale=0.4, size=(n, m + 1)), axis=1))


def _arguments(
    rng: np.random.Generator, degree: int, kind: int, dt: np.ndarray, n: int, rest: bool
) -> tuple[list[Any], list[Any]]:
    """Two identical argument lists (one per implementation) of an entry point, fresh arrays."""
    bsz, m = dt.shape
    q = _walk(rng, n, m)
    ends = np.zeros((4, n)) if rest else rng.normal(size=(4, n))
    pieces = m + 2 if kind == 2 else m
    lo = np.ascontiguousarray(q.min(axis=1, keepdims=True))
    hi = np.ascontiguousarray(q.max(axis=1, keepdims=True))

    def one() -> list[Any]:
        args = [kind, q.copy(), ends.copy(), rest, dt.copy(),
                np.zeros((degree + 1, n, bsz, pieces)), True, lo.copy(), hi.copy(), True, True,
                np.zeros((5, bsz, n)), np.zeros((3, bsz, pieces, n)), True,
                np.zeros(bsz, dtype=np.int64), np.zeros(bsz)]
        if degree == 3:
            if kind == 1:
                args += [dt.copy(), np.zeros((2, max(m - 1, 1))), None]
            else:
                args += [np.zeros((bsz, pieces)), None, np.zeros((5, 2 * (pieces + 1)))]
        return args

    return one(), one()


CASES = [  # (degree, kind, name of the prebuilt entry point, the JIT source)
    (5, 1, "run_quintic", "quintic"),
    (3, 1, "run_cubic_paper", "cubic"),
    (3, 2, "run_cubic_endknot", "cubic"),
]


@pytest.mark.parametrize(("degree", "kind", "name", "jit_name"), CASES)
@pytest.mark.parametrize("rest", [True, False])
def test_prebuilt_kernels_equal_the_jit_bit_for_bit(
    built: types.ModuleType, rng: np.random.Generator, degree: int, kind: int, name: str,
    jit_name: str, rest: bool,
) -> None:
    n, m, bsz = 4, 30, 16
    dt = rng.uniform(0.05, 2.0, (bsz, m))
    dt[3, 5] = 1e-9  # intervals so disparate that the quintic is ill-conditioned
    dt[7, :] *= 1e-120  # peaks that overflow
    mine, theirs = _arguments(rng, degree, kind, dt, n, rest)
    flags = getattr(built, name)(*mine)
    want = compiled.jit_entry_points()[jit_name == "cubic"](*theirs)
    assert flags == want
    assert flags != 0  # the failures were reached, by both
    for a, b in zip(mine, theirs, strict=True):
        if isinstance(a, np.ndarray):
            np.testing.assert_array_equal(a, b)
    status = mine[14]  # failed rows: 7 (all degrees), 3 (the quintic's condition) at most
    assert status[7] != 0 and set(np.flatnonzero(status)) <= {3, 7}


def test_prebuilt_digests_are_the_sources_and_this_cpus(built: types.ModuleType) -> None:
    assert built.digest() == aot.source_digest()
    assert 0 < aot.source_digest() < 2**60
    cpu = aot.machine()
    assert built.machine() == (aot._digest(cpu) if cpu else 0)


def test_machine_reads_the_first_processor(monkeypatch: pytest.MonkeyPatch,
                                           tmp_path: Path) -> None:
    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\nvendor_id\t: GenuineIntel\nmodel name\t: Xeon\n"
                    "flags\t\t: sse2 avx fma\n\nprocessor\t: 1\nflags\t\t: sse2\n")
    real_open = open
    monkeypatch.setattr("builtins.open", lambda path, *a, **k: real_open(
        info if path == "/proc/cpuinfo" else path, *a, **k))
    assert aot.machine() == "vendor_id=GenuineIntel;model name=Xeon;flags=avx fma sse2"
    info.unlink()
    assert aot.machine() == ""  # unreadable: the generic CPU


@pytest.mark.parametrize(
    ("index", "bad"),
    [(1, np.zeros((2, 4), dtype=np.float32)), (1, np.asfortranarray(np.zeros((2, 4)))),
     (4, np.zeros((1, 6))[:, ::2]), (1, np.zeros(4)), (14, np.zeros(1, dtype=np.int32)),
     (5, [[0.0]]), (2, np.zeros((4, 2), dtype=">f8"))],
)
def test_checked_refuses_arrays_the_module_would_misread(
    built: types.ModuleType, rng: np.random.Generator, index: int, bad: Any,
) -> None:
    run = aot.checked(built.run_quintic, aot.ENTRY_POINTS["run_quintic"])
    args, _ = _arguments(rng, 5, 1, np.ones((1, 3)), 2, True)
    assert run(*args) == 0  # the good arguments run, also unpickled (a dtype of their own,
    args[1] = pickle.loads(pickle.dumps(args[1]))  # as from another process of a batch)
    assert args[1].dtype is not np.dtype(np.float64)
    assert run(*args) == 0
    args[index] = bad
    with pytest.raises(TypeError, match=f"argument {index} must be a C-contiguous"):
        run(*args)


def test_load_uses_the_module_only_when_it_matches(monkeypatch: pytest.MonkeyPatch) -> None:
    fake = types.SimpleNamespace(digest=lambda: aot.source_digest(), machine=lambda: 0,
                                 __file__="fake.so")
    monkeypatch.setattr(aot.importlib, "import_module", lambda name: fake)
    monkeypatch.delenv("HSTRAJ_KERNELS", raising=False)
    assert aot.load() is fake
    monkeypatch.setenv("HSTRAJ_KERNELS", "jit")
    assert aot.load() is None  # asked for numba's compilation on first use
    monkeypatch.delenv("HSTRAJ_KERNELS")
    fake.machine = lambda: aot._digest(aot.machine())  # built for this machine's CPU
    assert aot.load() is fake
    fake.machine = lambda: aot._digest(aot.machine() + "avx512f")  # for another CPU
    with pytest.warns(aot.KernelsOutdatedWarning, match="another CPU"):
        assert aot.load() is None
    fake.machine = lambda: 0  # for the generic CPU: runs anywhere
    fake.digest = lambda: aot.source_digest() ^ 1  # built from other source
    with pytest.warns(aot.KernelsOutdatedWarning, match="older than their source"):
        assert aot.load() is None

    def missing(name: str) -> None:
        raise ModuleNotFoundError(name)

    monkeypatch.setattr(aot.importlib, "import_module", missing)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert aot.load() is None  # not built: silently compiled on first use

    def broken(name: str) -> None:
        raise ImportError("undefined symbol: PyArray_API")

    monkeypatch.setattr(aot.importlib, "import_module", broken)
    with pytest.warns(aot.KernelsOutdatedWarning, match="could not be loaded.*PyArray_API"):
        assert aot.load() is None


def test_the_install_built_the_kernels() -> None:
    """Where hstraj is installed from this checkout, pip built the kernels and they are used."""
    urls = []  # (every hstraj on the path: a source tree's egg-info has no direct_url.json)
    for dist in importlib.metadata.distributions(name="hstraj"):
        text = dist.read_text("direct_url.json")
        if text:
            urls.append(json.loads(text).get("url", ""))
    if ROOT.as_uri() not in urls:
        pytest.skip(f"hstraj is not installed from this checkout (installed from: {urls})")
    if aot.jit_wanted():
        pytest.skip("HSTRAJ_KERNELS=jit: the prebuilt kernels are not wanted")
    assert compiled.prebuilt(), (
        "pip install did not build hstraj.spline._kernels, or it is out of date: see the "
        "install's output, and reinstall with pip install -e ."
    )


@pytest.mark.parametrize("which", ["prebuilt", "jit"])
def test_the_kernels_release_the_gil(
    built: types.ModuleType, rng: np.random.Generator, which: str
) -> None:
    """A Python thread runs while a kernel computes (threads may share an evaluator).

    A counting thread stamps the time as it loops; split a call of the kernel into ten
    equal parts, it must have run in most of them. With the GIL held for the call it could
    run only in a thread switch at either end (one or two parts at most). No duration is
    asserted, only where within the call the other thread ran.
    """
    import threading
    import time

    run = built.run_quintic if which == "prebuilt" else compiled.jit_entry_points()[0]
    dt = rng.uniform(0.5, 1.5, (512, 200))
    args, _ = _arguments(rng, 5, 1, dt, 6, True)
    run(*args)  # compiled (or loaded) before the count
    stamps: list[float] = []
    done = threading.Event()

    def counter() -> None:
        while not done.is_set():
            stamps.append(time.perf_counter())

    thread = threading.Thread(target=counter)
    thread.start()
    try:
        covered = 0
        for _ in range(3):
            start = time.perf_counter()
            run(*args)
            end = time.perf_counter()
            inside = [t for t in list(stamps) if start < t < end]
            parts = {int(10 * (t - start) / (end - start)) for t in inside}
            covered = max(covered, len(parts))
    finally:
        done.set()
        thread.join()
    assert covered >= 6, covered
