"""hstraj's build step beyond pyproject.toml: its compiled kernels, built ahead of time.

pip runs this when it installs hstraj (``pip install .`` or ``pip install -e .``): the
extension module ``hstraj.spline._kernels`` is compiled from the kernels' Python source by
numba's ahead-of-time compiler and the C compiler (`hstraj.spline.aot.build`, about 10 s),
so that no plan ever waits for numba. If that cannot be done here (no C compiler, a numba
without ``numba.pycc``), or ``HSTRAJ_KERNELS=jit`` is set, the install says why and goes on
without it: the kernels are then compiled on first use (a few seconds, once per machine).
"""

from __future__ import annotations

import sys
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

ROOT = Path(__file__).resolve().parent


class BuildKernels(build_ext):
    """``build_ext`` for the one extension, whose "source" is Python compiled by numba."""

    def build_extension(self, ext: Extension) -> None:
        """Build ``hstraj.spline._kernels`` where setuptools wants it, or say why not."""
        target = Path(self.get_ext_fullpath(ext.name))
        target.unlink(missing_ok=True)  # a module of an earlier build is not shipped again
        sys.path.insert(0, str(ROOT))
        try:
            from hstraj.spline import aot

            if aot.jit_wanted():
                print("hstraj: HSTRAJ_KERNELS=jit: kernels compiled on first use",
                      file=sys.stderr)
                return
            aot.build(target)
        except Exception as exc:  # noqa: BLE001 (any failure: fall back, never fail the install)
            why = (str(exc).strip().splitlines() or [""])[0]
            print(f"hstraj: the kernels were not built ahead of time ({type(exc).__name__}: "
                  f"{why}); they will be compiled on first use", file=sys.stderr)
        finally:
            sys.path.remove(str(ROOT))


setup(
    ext_modules=[Extension("hstraj.spline._kernels", sources=[])],
    cmdclass={"build_ext": BuildKernels},
)
