"""The compiled kernels built ahead of time, at install: no compilation in the first plan.

numba compiles `hstraj.spline.compiled`'s entry points on first use: 1.8 to 2.8 s of CPU in
the first plan on a machine (then they load from numba's cache). ``pip install`` builds them
ahead of time instead (``setup.py``'s build step calls `build`), with numba's ahead-of-time
compiler (``numba.pycc``) and the C compiler, into the extension module
``hstraj.spline._kernels``: the same Python source, LLVM settings
(`hstraj.spline.jit.scalar_passes`), float rules and target (this machine's CPU, its name
and features) as the compilation on first use, so the same machine code, which runs bit for
bit alike. The CPU is read from ``/proc/cpuinfo`` (`machine`) and its digest kept in the
module; where it cannot be read, the build is for the platform's generic CPU (10 to 20 %
slower kernels, measured on a batch of 64, QH165 and random paths of 50 and 200 via
points). `load` hands the module to `hstraj.spline.compiled` when it matches the source and
the CPU; otherwise the kernels are compiled on first use, as before:

- the module is absent: a source checkout run without installing, or a build that failed
  (no C compiler; a numba without ``numba.pycc``, which numba has announced it will drop);
  the install then says why and goes on;
- the module is older than the source it was built from (the kernel files were edited after
  the install), or was built on another CPU (an installed tree copied to another machine):
  a `KernelsOutdatedWarning` says so, and ``pip install -e .`` rebuilds it;
- ``HSTRAJ_KERNELS=jit`` is set (to compare the two, or to debug the kernels in numba).

The module checks neither the dtype nor the layout of the arrays it is given (a float32
array would crash it), so every call goes through `checked`, which does: about 2 us a call
(`benchmarks/bench_eval.py` times the module with and without it beside numba's dispatch,
which checks the same: one candidate ran 0.86 to 1.05 of numba's time unchecked, 1.01 to
1.18 checked).
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib
import os
import tempfile
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

__all__ = [
    "KernelsOutdatedWarning", "build", "checked", "jit_wanted", "load", "machine", "source_digest",
]

MODULE = "hstraj.spline._kernels"
# The files the kernels' machine code is made from: a change to any of them makes a module
# built before it out of date.
SOURCES = ("compiled.py", "kernels.py", "hermite.py", "endknots.py", "jit.py", "aot.py")
_HERE = Path(__file__).resolve().parent
_REBUILD = (
    "Reinstall hstraj from its source on this machine to rebuild them (pip install -e . in "
    "a checkout, or pip install --force-reinstall --no-binary hstraj hstraj)."
)
_F8 = np.dtype(np.float64)
_I8 = np.dtype(np.int64)

# The arguments of the entry points (hstraj.spline.compiled): a float64 (f) or int64 (i)
# C-contiguous array of that many dimensions, an int (n), a bool (b), or None (-).
_COMMON = "n f2 f2 b f2 f4 b f2 f2 b b f3 f4 b i1 f1"
ENTRY_POINTS = {
    "run_quintic": _COMMON,
    "run_cubic_paper": _COMMON + " f2 f2 -",  # the paper's cubic: diag given, work None
    "run_cubic_endknot": _COMMON + " f2 - f2",  # the end-knot cubic: diag None
}


class KernelsOutdatedWarning(UserWarning):
    """The kernels built at install are older than their source: compiled on first use."""


def machine() -> str:
    """The CPU the module may be built for: its model and features, or "" if unknown.

    Read from ``/proc/cpuinfo`` (its first processor: the vendor, model name and feature
    flags on x86, the implementer, part and features on ARM), without importing numba or
    LLVM. Elsewhere (macOS, Windows) it is "": the module is built for the platform's
    generic CPU instead (10 to 20 % slower kernels, runnable on any machine of the kind).
    """
    keys = ("vendor_id", "model name", "flags", "cpu implementer", "cpu part", "features")
    found: list[str] = []
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as info:
            for line in info:
                if not line.strip():
                    break  # the end of the first processor's block
                key, _, value = line.partition(":")
                if key.strip().lower() in keys:
                    found.append(f"{key.strip().lower()}={' '.join(sorted(value.split()))}")
    except OSError:
        return ""
    return ";".join(found)


def _digest(data: str | bytes) -> int:
    """A 60-bit digest (of SHA-256) of a text or bytes."""
    raw = data.encode() if isinstance(data, str) else data
    return int(hashlib.sha256(raw).hexdigest()[:15], 16)


def source_digest() -> int:
    """A 60-bit digest of the kernels' source files (`SOURCES`), stored in the module."""
    return _digest(b"".join(name.encode() + (_HERE / name).read_bytes() for name in SOURCES))


def jit_wanted() -> bool:
    """Whether ``HSTRAJ_KERNELS=jit`` asks for numba's compilation on first use (no module)."""
    return os.environ.get("HSTRAJ_KERNELS", "").strip().lower() == "jit"


def load() -> ModuleType | None:
    """The prebuilt kernels module, if it is there, wanted and built from this source."""
    if jit_wanted():
        return None
    try:
        module = importlib.import_module(MODULE)
    except ModuleNotFoundError:
        return None  # not built: compiled on first use, as designed
    except Exception as exc:  # noqa: BLE001 (e.g. built against another numpy's C API)
        warnings.warn(
            f"hstraj's kernels built at install could not be loaded ({type(exc).__name__}: "
            f"{exc}); they are compiled on first use instead. {_REBUILD}",
            KernelsOutdatedWarning,
            stacklevel=2,
        )
        return None
    if module.digest() != source_digest():
        why = "are older than their source in hstraj/spline"
    elif module.machine() not in (0, _digest(machine())):
        why = "were built for another CPU than this machine's"
    else:
        return module
    warnings.warn(
        f"hstraj's kernels built at install ({module.__file__}) {why}; they are compiled on "
        f"first use instead. {_REBUILD}",
        KernelsOutdatedWarning,
        stacklevel=2,
    )
    return None


def _specs(codes: str) -> tuple[tuple[str, Any, int], ...]:
    """(kind, dtype, ndim) per argument of an `ENTRY_POINTS` code string."""
    out: list[tuple[str, Any, int]] = []
    for code in codes.split():
        if code[0] in "fi":
            out.append(("array", _F8 if code[0] == "f" else _I8, int(code[1])))
        else:
            out.append((code, None, 0))
    return tuple(out)


def checked(func: Callable[..., int], codes: str) -> Callable[..., int]:
    """``func`` (a prebuilt entry point), after checking its arrays' dtype, rank and layout.

    Raises:
        TypeError: an argument that is not what the compiled code reads (naming it).
    """
    arrays = tuple(
        (index, dtype, ndim)
        for index, (kind, dtype, ndim) in enumerate(_specs(codes)) if kind == "array"
    )

    def refuse(index: int, dtype: Any, ndim: int, arg: Any) -> TypeError:
        return TypeError(
            f"{func.__name__}: argument {index} must be a C-contiguous {dtype} array of "
            f"{ndim} dimensions, not {getattr(arg, 'dtype', type(arg).__name__)} "
            f"{getattr(arg, 'shape', '')}"
        )

    def call(*args: Any) -> int:
        for index, dtype, ndim in arrays:
            arg = args[index]
            try:  # (identity first, the common case; an unpickled array has its own dtype)
                kind = arg.dtype
                good = (
                    (kind is dtype or kind == dtype) and arg.ndim == ndim
                    and arg.flags.c_contiguous
                )
            except AttributeError:
                good = False
            if not good:
                raise refuse(index, dtype, ndim, arg)
        return func(*args)

    call.__name__ = call.__qualname__ = func.__name__
    call.__doc__ = func.__doc__
    return call


def _signature(codes: str) -> Any:
    """The numba signature (int64 result) of an `ENTRY_POINTS` code string."""
    from numba import types

    args: list[Any] = []
    for kind, dtype, ndim in _specs(codes):
        if kind == "array":
            base = types.float64 if dtype is _F8 else types.int64
            args.append(types.Array(base, ndim, "C"))
        else:
            args.append({"n": types.int64, "b": types.boolean, "-": types.none}[kind])
    return types.int64(*args)


@contextlib.contextmanager
def _host_features() -> Iterator[None]:
    """numba.pycc's code for this CPU's name and features, as numba's compilation on first use.

    pycc's ``target_cpu = "host"`` takes the CPU's name but not its features (those the name
    implies, which a virtual machine may have switched off); the first-use compilation takes
    both. Its code generator asked for the features instead, for the build's duration.
    """
    import numba.core.codegen

    aot_codegen: Any = numba.core.codegen.AOTCPUCodegen  # (patched for the build: untyped)
    saved = aot_codegen._customize_tm_features
    aot_codegen._customize_tm_features = aot_codegen._get_host_cpu_features
    try:
        yield
    finally:
        aot_codegen._customize_tm_features = saved


@contextlib.contextmanager
def _pycc_flags() -> Iterator[None]:
    """numba.pycc's compiler with `hstraj.spline.jit.njit`'s flags: numpy's float rules, no GIL.

    pycc builds its flags from ``Flags()`` (python's error model, the GIL held), named in its
    compiler module; a subclass there for the build's duration sets the two.
    """
    import numba.pycc.compiler

    pycc_compiler: Any = numba.pycc.compiler  # (patched for the build: untyped)
    saved = pycc_compiler.Flags

    from hstraj.spline.jit import FLOAT_RULES

    class Flags(saved):  # type: ignore[misc, valid-type]
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            super().__init__(*args, **kwargs)
            self.error_model = FLOAT_RULES["error_model"]
            self.release_gil = FLOAT_RULES["nogil"]

    pycc_compiler.Flags = Flags
    try:
        yield
    finally:
        pycc_compiler.Flags = saved


def build(target: str | Path, *, verbose: bool = False) -> Path:
    """Compile the entry points into the extension module file ``target`` (its full name).

    Written into a temporary folder and moved into place, so that a failed build leaves no
    file behind. Needs numba with ``numba.pycc`` and a C compiler; takes about 10 s.

    Returns:
        The module file.
    """
    target = Path(target)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # numba.pycc's announcement of its deprecation
        from numba.pycc import CC

    with warnings.catch_warnings():  # a module being rebuilt is out of date: no news
        warnings.simplefilter("ignore", KernelsOutdatedWarning)
        from hstraj.spline import compiled
    from hstraj.spline.jit import _numba, scalar_passes

    _numba()  # the kernels' helpers registered
    digest, cpu = source_digest(), machine()
    cpu_digest = _digest(cpu) if cpu else 0

    def digest_of_source() -> int:
        return digest

    def digest_of_machine() -> int:
        return cpu_digest

    sources = {
        "run_quintic": compiled.quintic_batch, "run_cubic_paper": compiled.cubic_batch,
        "run_cubic_endknot": compiled.cubic_batch,
    }
    cc = CC(target.name.split(".")[0])
    cc.verbose = verbose
    for name, codes in ENTRY_POINTS.items():
        cc.export(name, _signature(codes))(sources[name])
    cc.export("digest", "int64()")(digest_of_source)
    cc.export("machine", "int64()")(digest_of_machine)
    if cpu:
        cc.target_cpu = "host"
    target.parent.mkdir(parents=True, exist_ok=True)
    saved_tempdir = tempfile.tempdir
    with tempfile.TemporaryDirectory(dir=target.parent, prefix=".kernels-") as tmp:
        cc.output_dir = tmp
        cc.output_file = target.name
        tempfile.tempdir = tmp  # pycc's own build folder, left behind if it fails: in here
        try:
            features = _host_features() if cpu else contextlib.nullcontext()
            with _pycc_flags(), scalar_passes(), features:
                cc.compile()
        finally:
            tempfile.tempdir = saved_tempdir
        os.replace(Path(tmp) / target.name, target)
    return target
