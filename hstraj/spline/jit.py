"""numba, set up for hstraj's compiled kernels: a writable cache folder and two decorators.

``pip install`` builds the spline solves and peak kernels ahead of time
(`hstraj.spline.aot`). Where that module is missing or out of date, they are compiled by
numba on first use and cached on disk, so that only the first run on a machine pays the
compilation (a few seconds) and later processes load the machine code in milliseconds.
numba caches next to the source by default, which fails where the package is installed
read-only (a system site-packages, a container image); hstraj therefore points
``NUMBA_CACHE_DIR`` at a per-user folder, ``$XDG_CACHE_HOME/hstraj/numba`` or
``~/.cache/hstraj/numba``, before numba is imported, unless the user has set
``NUMBA_CACHE_DIR`` (their setting wins). If that folder cannot be
written either, a folder in the system's temporary directory is used.

numba itself is imported only when a kernel is compiled on first use (`njit`, a few hundred
milliseconds): a process that runs the kernels built at install (`hstraj.spline.aot`) never
imports it, nor does ``import hstraj`` or the command line's start-up.
"""

from __future__ import annotations

import contextlib
import functools
import os
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, TypeVar, cast

__all__ = ["FLOAT_RULES", "cache_dir", "helper", "njit", "scalar_passes"]

F = TypeVar("F", bound=Callable[..., Any])


def _writable(folder: Path) -> bool:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError:
        return False
    return True


def cache_dir() -> str:
    """The folder numba caches hstraj's kernels in: the user's ``NUMBA_CACHE_DIR`` if set.

    Otherwise ``$XDG_CACHE_HOME/hstraj/numba`` (``~/.cache/hstraj/numba`` without
    ``XDG_CACHE_HOME``), or, if that cannot be written, ``hstraj-numba-<user>`` in the
    temporary directory.
    """
    user = os.environ.get("NUMBA_CACHE_DIR")
    if user:
        return user
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    folder = Path(base) / "hstraj" / "numba"
    if not _writable(folder):
        tag = os.environ.get("USER") or str(getattr(os, "getuid", lambda: "user")())
        folder = Path(tempfile.gettempdir()) / f"hstraj-numba-{tag}"
    return str(folder)


if not os.environ.get("NUMBA_CACHE_DIR"):
    os.environ["NUMBA_CACHE_DIR"] = cache_dir()
if "numba" in sys.modules:  # imported before hstraj: its configuration is read already
    _config = sys.modules["numba"].config
    if not _config.CACHE_DIR:
        _config.CACHE_DIR = os.environ["NUMBA_CACHE_DIR"]

#: numba's options for every kernel (see `njit`): numpy's float rules, the GIL released;
#: the build at install (`hstraj.spline.aot`) sets the same.
FLOAT_RULES: dict[str, Any] = {"error_model": "numpy", "nogil": True}
_PENDING: list[Callable[..., Any]] = []  # helpers not yet registered with numba
_ready = False  # numba set up (imported, the helpers registered as they come)


def _numba() -> Any:
    """numba, imported (after the cache folder is set) and ready: the helpers registered."""
    global _ready
    import numba
    import numba.extending

    _ready = True
    while _PENDING:
        numba.extending.register_jitable(**FLOAT_RULES)(_PENDING.pop())
    return numba


def _scalar_pass_builder(
    tm: Any, opt: int = 2, loop_vectorize: bool = False, slp_vectorize: bool = False
) -> Any:
    """``numba.core.llvm_bindings.create_pass_builder``, with LLVM's loop unrolling off.

    The same pipeline tuning options as numba's (speed level, both vectorizers as asked)
    plus ``loop_unrolling = False``: see `_compiler_class`.
    """
    import llvmlite.binding

    options = llvmlite.binding.create_pipeline_tuning_options()
    options.speed_level = opt
    options.slp_vectorization = slp_vectorize
    options.loop_vectorization = loop_vectorize
    options.loop_unrolling = False
    return llvmlite.binding.create_pass_builder(tm, options)


@contextlib.contextmanager
def scalar_passes() -> Iterator[None]:
    """LLVM's loop vectorizer and loop unrolling off for what numba compiles inside.

    numba reads ``config.LOOP_VECTORIZE`` and calls ``numba.core.codegen.create_pass_builder``
    whenever it builds LLVM's passes, and compiles under its global lock, so setting both for
    one compilation leaves every other one alone. Used by `njit`'s compiler (compilation on
    first use) and by `hstraj.spline.aot` (the build at install), so both make the same code.
    """
    _numba()
    import numba.core.codegen

    config: Any = numba.config  # (its settings are set at run time: untyped)
    codegen: Any = numba.core.codegen
    saved, saved_builder = config.LOOP_VECTORIZE, codegen.create_pass_builder
    config.LOOP_VECTORIZE = 0
    codegen.create_pass_builder = _scalar_pass_builder
    try:
        yield
    finally:
        config.LOOP_VECTORIZE = saved
        codegen.create_pass_builder = saved_builder


@functools.cache
def _compiler_class() -> Any:
    """The compiler class of `njit`: LLVM's loop vectorizer and loop unrolling off.

    The kernels loop over a few joints, segments or knots with branches and recurrences
    inside, which neither the vectorizer nor unrolling speeds up (batches of 64 QH165 and
    200-via-point candidates ran as fast without them, both degrees), but they cost about
    0.4 s (the vectorizer: 3.6 -> 3.2 s CPU quintic, 3.1 -> 2.8 s cubic) and 0.3 s (unrolling:
    2.88 -> 2.63 s quintic, 2.00 -> 1.73 s cubic) of the first compilation (interleaved fresh
    processes). The kernel's helpers, and numba's own overloads it needs, are compiled inside
    it (`scalar_passes`).
    """
    _numba()
    import numba.core.compiler

    class ScalarCompiler(numba.core.compiler.Compiler):
        def compile_extra(self, func: Any) -> Any:
            """Compile ``func`` as numba does, without loop vectorization or unrolling."""
            with scalar_passes():
                return super().compile_extra(func)

    return ScalarCompiler


def njit(func: F) -> F:
    """``numba.njit`` as hstraj compiles every kernel: cached on disk, numpy's float rules.

    ``error_model="numpy"``: a division by zero gives inf or NaN as in numpy (the kernels
    rely on it: roots that do not exist go to NaN and are clipped away) instead of raising.
    No fast-math, so NaN and inf keep IEEE semantics and results match the reference
    arithmetic. The kernels take float64 C-contiguous arrays only, so each compiles once.
    LLVM's loop vectorizer and loop unrolling are off for them (`_compiler_class`). Imports
    numba (a few hundred milliseconds).
    """
    compiled: Any = _numba().njit(cache=True, pipeline_class=_compiler_class(), **FLOAT_RULES)(
        func)
    return cast(F, compiled)


def helper(func: F) -> F:
    """A kernel called only from other compiled kernels, compiled as part of its caller.

    ``numba.extending.register_jitable`` rather than `njit`: the helper has no dispatcher of
    its own, so numba builds no CPython and cfunc wrappers and no cache entry for it; it is
    compiled for the entry point that calls it and cached inside that entry point's code.
    This cut the quintic's cold compilation by about 0.5 s CPU (of 4.5 s; the cubic's was
    unchanged within noise). Same float rules as `njit`. The function itself is returned
    (it runs as plain Python if called from Python: only the entry points are meant to be)
    and registered with numba when numba is first needed, so that a process running the
    prebuilt kernels (`hstraj.spline.aot`) never imports numba.
    """
    _PENDING.append(func)
    if _ready:
        _numba()
    return func
