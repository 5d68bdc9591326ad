"""The compiled entry points: spline solve and exact peaks of a batch of candidates.

One function per spline degree (`quintic_batch`, `cubic_batch`) loops over the candidates of
a batch in compiled code: it solves the candidate's spline (`hstraj.spline.hermite`,
`hstraj.spline.endknots`), or reads given coefficients, then runs the peak kernels
(`hstraj.spline.kernels`) on every joint and segment and writes the peaks into arrays the
caller allocated. The callers call `run_quintic` and `run_cubic`: the machine code that
``pip install`` built ahead of time (`hstraj.spline.aot`), or, where that module is missing
or out of date, the same two functions compiled by numba on first use (`jit_entry_points`;
the default quintic plan then compiles `quintic_batch` alone, a cubic plan one version of
`cubic_batch`, with its own cubic's solve only). Every caller — the optimizers'
`PeakEvaluator`, the coefficients of a built trajectory, peaks of given coefficients —
shares the same machine code, so their numbers agree bit for bit.

Failures are reported per candidate (``status``, ``estimate``) and turned into the
`SplineError` messages here, in one place: a factorisation that fails (LAPACK's info
convention, counted in the stacked batch), a quintic system whose condition estimate is too
large, peaks that overflow.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hstraj.errors import SplineError
from hstraj.spline import aot
from hstraj.spline.endknots import _endknot_solve, _pieces_into
from hstraj.spline.hermite import (
    _PIVOT_LIMIT,
    _bad_rows_message,
    _condition_message,
    _cubic_solve,
    _quintic_solve,
    _solve_message,
)
from hstraj.spline.kernels import _WORK, _cubic_segment, _quintic_segment

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

# Bits of the flags the entry points return.
SOLVE_FAILED, ILL_CONDITIONED, NOT_FINITE = 1, 2, 4


def quintic_batch(
    kind: int, q: FloatArray, ends: FloatArray, zero_ends: bool, dt: FloatArray,
    cp: FloatArray, keep: bool, lo: FloatArray, hi: FloatArray, use_ends: bool,
    want_peaks: bool, out: FloatArray, seg: FloatArray, per_segment: bool, status: IntArray,
    estimate: FloatArray,
) -> int:
    """Solve (``kind`` 1; 0: cp is given) and peaks of a batch of quintic candidates.

    Args:
        kind: 1 to solve the spline of every candidate into cp, 0 to read cp.
        q: via points, joint-major (n, m + 1) [rad].
        ends: v0, a0, v1, a1 per joint (4, n).
        zero_ends: all ends zero.
        dt: intervals (B, m) [s] (kind 0: the pieces of cp).
        cp: coefficients (6, n, B or 1, m).
        keep: one column of cp per candidate; else column 0, reused (the caller wants the
            peaks alone).
        lo: the via points' position minimum (n, 1 or B) [rad], if ``use_ends``.
        hi: their maximum.
        use_ends: start the position extremes from lo and hi (else from the segment ends).
        want_peaks: run the peak kernels (else coefficients only).
        out: peaks (5, B, n): position min, max, |v|, |a|, |j| maxima.
        seg: per-piece maxima (3, B, m, n), with ``per_segment``.
        per_segment: fill seg.
        status: per candidate: 0, a solve's info (> 0) or -1 (peaks not finite).
        estimate: per candidate, the condition estimate of its system.

    Returns:
        The bits SOLVE_FAILED, ILL_CONDITIONED, NOT_FINITE of what happened in the batch.
    """
    bsz, m = dt.shape
    n = cp.shape[1]
    band = np.empty((12, m))
    rhs = np.empty((2 * (m - 1) if m > 1 else 2, n))  # (not max: see kernels.py)
    work = np.empty(_WORK)
    flags = 0
    for b in range(bsz):
        cb = b if keep else 0
        status[b] = 0
        estimate[b] = 1.0
        h = dt[b]
        if kind == 1:
            info, cond = _quintic_solve(q, ends, zero_ends, h, band, rhs, cp, cb)
            estimate[b] = cond
            if info != 0:
                status[b] = info
                flags |= SOLVE_FAILED
                continue
            if not cond <= _PIVOT_LIMIT:
                flags |= ILL_CONDITIONED
                continue
        if not want_peaks:
            continue
        col = b if lo.shape[1] > 1 else 0
        for jj in range(n):
            # Running position min, max and |v|, |a|, |j| maxima (NaN-propagating).
            plo, phi = (lo[jj, col], hi[jj, col]) if use_ends else (math.inf, -math.inf)
            vmax = amax = jmax = 0.0
            for i in range(m):
                slo, shi, v, a, jk = _quintic_segment(cp, jj, cb, i, use_ends, work)
                g = 1.0 / h[i]  # back to physical units: 1 / dt, 1 / dt^2, 1 / dt^3
                g2 = g * g
                v *= g
                a *= g2
                jk *= g2 * g
                if per_segment:
                    seg[0, b, i, jj] = v
                    seg[1, b, i, jj] = a
                    seg[2, b, i, jj] = jk
                vmax = v if (v > vmax or v != v) else vmax
                amax = a if (a > amax or a != a) else amax
                jmax = jk if (jk > jmax or jk != jk) else jmax
                plo = slo if (slo < plo or slo != slo) else plo
                phi = shi if (shi > phi or shi != shi) else phi
            out[0, b, jj] = plo
            out[1, b, jj] = phi
            out[2, b, jj] = vmax
            out[3, b, jj] = amax
            out[4, b, jj] = jmax
            total = plo + phi + vmax + amax + jmax
            if not total - total == 0.0:  # NaN or inf
                status[b] = -1
                flags |= NOT_FINITE
    return flags


def cubic_batch(
    kind: int, q: FloatArray, ends: FloatArray, zero_ends: bool, dt: FloatArray,
    cp: FloatArray, keep: bool, lo: FloatArray, hi: FloatArray, use_ends: bool,
    want_peaks: bool, out: FloatArray, seg: FloatArray, per_segment: bool, status: IntArray,
    estimate: FloatArray, h: FloatArray, diag: FloatArray | None, work: FloatArray | None,
) -> int:
    """`quintic_batch` for cubics: kind 1 the paper's cubic, 2 the end-knot cubic, 0 given.

    Kind 3 writes the end-knot cubic's pieces into h and nothing else. The end-knot cubic
    has m + 2 pieces: cp (4, n, B or 1, m + 2), seg (3, B, m + 2, n). Three arguments more
    than `quintic_batch`'s: h, the pieces (B, K) [s] (dt itself for kinds 0 and 1, written
    for kinds 2 and 3); diag, the paper cubic's scratch (2, max(m - 1, 1)), and work, the
    end-knot cubic's (5, 2 (K + 1)), one of them None. numba leaves out the branches under
    ``if x is not None`` where x is None, so the version for the paper's cubic (work None)
    and the one for the end-knot cubic (diag None) each compile their own solve only (the
    other's costs 0.5 to 1 s of compilation); given coefficients (kind 0) run on either.
    """
    bsz, m = dt.shape
    n = cp.shape[1]
    kk = cp.shape[3]
    if diag is not None:
        rhs = np.empty((diag.shape[1], n))
    flags = 0
    for b in range(bsz):
        cb = b if keep else 0
        status[b] = 0
        estimate[b] = 1.0
        hb = h[b]
        info = 0
        if work is not None and kind >= 2:
            _pieces_into(dt[b], hb)
            if kind == 3:
                continue
            info = _endknot_solve(q, ends, hb, work, cp, cb)
        if diag is not None and kind == 1:
            info = _cubic_solve(q, ends, zero_ends, hb, diag, rhs, cp, cb)
        if info != 0:
            status[b] = info
            flags |= SOLVE_FAILED
            continue
        if not want_peaks:
            continue
        col = b if lo.shape[1] > 1 else 0
        for jj in range(n):  # as in quintic_batch
            plo, phi = (lo[jj, col], hi[jj, col]) if use_ends else (math.inf, -math.inf)
            vmax = amax = jmax = 0.0
            for i in range(kk):
                slo, shi, v, a, jk = _cubic_segment(cp, jj, cb, i, use_ends)
                g = 1.0 / hb[i]
                g2 = g * g
                v *= g
                a *= g2
                jk *= g2 * g
                if per_segment:
                    seg[0, b, i, jj] = v
                    seg[1, b, i, jj] = a
                    seg[2, b, i, jj] = jk
                vmax = v if (v > vmax or v != v) else vmax
                amax = a if (a > amax or a != a) else amax
                jmax = jk if (jk > jmax or jk != jk) else jmax
                plo = slo if (slo < plo or slo != slo) else plo
                phi = shi if (shi > phi or shi != shi) else phi
            out[0, b, jj] = plo
            out[1, b, jj] = phi
            out[2, b, jj] = vmax
            out[3, b, jj] = amax
            out[4, b, jj] = jmax
            total = plo + phi + vmax + amax + jmax
            if not total - total == 0.0:
                status[b] = -1
                flags |= NOT_FINITE
    return flags


@functools.cache
def jit_entry_points() -> tuple[Any, Any]:
    """`quintic_batch` and `cubic_batch` compiled by numba on first use (its dispatchers)."""
    from hstraj.spline.jit import njit

    return njit(quintic_batch), njit(cubic_batch)


# The entry points the callers use: the module built at install (`hstraj.spline.aot`) if it
# matches this source, else numba's compilation on first use.
_PREBUILT = aot.load()
if _PREBUILT is None:
    # numba's dispatchers are made on the first call, not at import: making them sets up
    # their cache folder, which the build at install (importing this module) must not do.

    def run_quintic(*args: Any) -> int:
        """`quintic_batch`, compiled by numba on first use."""
        flags: int = jit_entry_points()[0](*args)
        return flags

    def run_cubic(*args: Any) -> int:
        """`cubic_batch`, compiled by numba on first use (a version per cubic form)."""
        flags: int = jit_entry_points()[1](*args)
        return flags

else:
    run_quintic = aot.checked(_PREBUILT.run_quintic, aot.ENTRY_POINTS["run_quintic"])
    _paper = aot.checked(_PREBUILT.run_cubic_paper, aot.ENTRY_POINTS["run_cubic_paper"])
    _endknot = aot.checked(_PREBUILT.run_cubic_endknot, aot.ENTRY_POINTS["run_cubic_endknot"])

    def run_cubic(*args: Any) -> int:
        """`cubic_batch`'s two versions, prebuilt: the one whose scratch is given."""
        return int(_endknot(*args) if args[-2] is None else _paper(*args))


def prebuilt() -> bool:
    """Whether the kernels run from the module built at install (else compiled on first use)."""
    return _PREBUILT is not None


def raise_for(
    flags: int, degree: int, m: int, status: IntArray, estimate: FloatArray, batched: bool
) -> None:
    """Raise the `SplineError` of the first failure the flags of `_run` report."""
    if flags & SOLVE_FAILED:
        first = int(np.flatnonzero(status > 0)[0])
        rows = max(2 * (m - 1), 1) if degree == 5 else max(m - 1, 1)
        raise SplineError(_solve_message(degree, first * rows + int(status[first])))
    if flags & ILL_CONDITIONED:
        raise SplineError(_condition_message(estimate, batched))
    if flags & NOT_FINITE:
        raise SplineError(
            "the spline's peaks overflow or are not finite: the intervals are too short "
            "for these via points" + _bad_rows_message(status == -1, batched)
        )


def run(
    solver: Any, dt: FloatArray, cp: FloatArray, *, keep: bool, ends: tuple[FloatArray, ...],
    out: FloatArray, seg: FloatArray, per_segment: bool, want_peaks: bool = True,
    batched: bool = True, kind: int | None = None,
) -> None:
    """Run the compiled entry point of ``solver`` (a `_Hermite` or `EndKnotCubic`).

    Args:
        solver: holds q (n, m + 1), ends (4, n), zero_ends, degree and its solve ``kind``.
        dt: intervals (B, m) [s] (or, with ``kind=0``, the pieces of the given
            coefficients).
        cp: coefficients (p + 1, n, B or 1, K), float64 C-contiguous and writable: written
            (or read, ``kind=0``).
        keep: one column of cp per candidate, else one column reused.
        ends: () to take the position extremes from the segments, or (lo, hi) (n, 1 or B).
        out: peaks (5, B, n).
        seg: per-piece maxima (3, B, K, n) (or (3, 1, 1, 1) when unused).
        per_segment: fill seg.
        want_peaks: run the peak kernels (else coefficients only).
        batched: name batch rows in error messages.
        kind: the solve, if not the solver's (0: coefficients given).

    Raises:
        SplineError: as `raise_for`.
    """
    bsz = dt.shape[0]
    status = np.empty(bsz, dtype=np.int64)
    estimate = np.empty(bsz)
    lo, hi = ends if ends else (_NO_ENDS, _NO_ENDS)
    kind = solver.kind if kind is None else kind
    arr = _plain(dt)
    args = (kind, solver.q, solver.ends, solver.zero_ends, arr, cp, keep, lo, hi, bool(ends),
            want_peaks, out, seg, per_segment, status, estimate)
    if solver.degree == 5:
        flags = run_quintic(*args)
    else:
        flags = run_cubic(*args, *_cubic_args(kind, arr, cp.shape[3]))
    if flags:
        raise_for(flags, solver.degree, dt.shape[1], status, estimate, batched)


def _cubic_args(kind: int, dt: FloatArray, pieces: int) -> tuple[Any, ...]:
    """The arguments h, diag and work of `run_cubic` for a solve kind and dt (B, m) [s]."""
    if kind == 1:
        return dt, np.empty((2, max(dt.shape[1] - 1, 1))), None
    if kind == 0:
        return (dt, *_given_scratch())
    return np.empty((dt.shape[0], pieces)), None, np.empty((5, 2 * (pieces + 1)))


def _given_scratch() -> tuple[FloatArray | None, FloatArray | None]:
    """The diag and work of given cubic coefficients: the version of `run_cubic` we have.

    Kind 0 runs no solve, so either version does; taking the one already compiled (or
    loaded from the cache) means that a plan with the paper's cubic, whose final check
    peaks the built trajectory's coefficients, does not compile the end-knot version too.
    The end-knot version (the default cubic's) otherwise.
    """
    if _PREBUILT is not None:  # both versions are there
        return None, _NO_WORK
    paper = [str(sig[-2]) != "none" for sig in jit_entry_points()[1].signatures]
    return (_NO_DIAG, None) if paper and all(paper) else (None, _NO_WORK)


def _plain(arr: FloatArray) -> FloatArray:
    """The array as the kernels take it: float64, C-contiguous and writable.

    A read-only array is another numba type, which would compile the kernels again.
    """
    arr = np.ascontiguousarray(arr, dtype=float)
    return arr if arr.flags.writeable else arr.copy()


_NO_ENDS = np.zeros((1, 1))
_NO_Q = np.zeros((1, 1))  # no via points: coefficients given
_NO_PEAKS = np.empty((5, 1, 1))
_NO_SEGMENTS = np.empty((3, 1, 1, 1))
_NO_DIAG = np.empty((2, 1))
_NO_WORK = np.empty((5, 1))


def solve_coefficients(solver: Any, dt: FloatArray, batched: bool) -> FloatArray:
    """Coefficients (p + 1, n, B, K) of the spline of ``solver`` for intervals dt (B, m)."""
    arr = _plain(dt).reshape(-1, solver.m)
    kk = solver.m + 2 if solver.kind == 2 else solver.m
    cp = np.empty((solver.degree + 1, solver.n, arr.shape[0], kk))
    run(solver, arr, cp, keep=True, ends=(), out=_NO_PEAKS, seg=_NO_SEGMENTS,
        per_segment=False, want_peaks=False, batched=batched)
    return cp


def peaks_of_coefficients(
    cp: FloatArray, h: FloatArray, ends: tuple[FloatArray, ...], per_segment: bool
) -> tuple[FloatArray, FloatArray]:
    """Peaks (5, B, n) and per-piece maxima (3, B, K, n) of coefficients cp (p + 1, n, B, K).

    Args:
        cp: the coefficients.
        h: their pieces (B, K) [s].
        ends: () or the via points' position (lo, hi), each (n, 1 or B) [rad].
        per_segment: fill the per-piece maxima (else a (3, 1, 1, 1) placeholder).

    Non-finite peaks are left to the caller (`hstraj.spline.kernels._finite_or_raise`).
    """
    k, n, bsz, kk = cp.shape
    out = np.empty((5, bsz, n))
    seg = np.empty((3, bsz, kk, n)) if per_segment else _NO_SEGMENTS
    status = np.empty(bsz, dtype=np.int64)
    estimate = np.empty(bsz)
    lo, hi = ends if ends else (_NO_ENDS, _NO_ENDS)
    arr, ccp = _plain(h), _plain(cp)
    args = (0, _NO_Q, _NO_Q, True, arr, ccp, True, lo, hi, bool(ends), True, out, seg, per_segment,
            status, estimate)
    if k == 6:
        run_quintic(*args)
    else:
        run_cubic(*args, *_cubic_args(0, arr, kk))
    return out, seg


def end_knot_pieces(dt: FloatArray) -> FloatArray:
    """Piece durations (B, m + 2) [s] of the end-knot cubic for intervals dt (B, m) [s].

    `run_cubic`'s kind 3 (`hstraj.spline.endknots._pieces_into` on each row): the same
    compiled code as the solve's, and no compiled function of its own to compile.
    """
    arr = _plain(dt)
    bsz, m = arr.shape
    h = np.empty((bsz, m + 2))
    run_cubic(3, _NO_Q, _NO_Q, True, arr, np.empty((4, 1, 1, m + 2)), False, _NO_ENDS, _NO_ENDS,
              False, False, _NO_PEAKS, _NO_SEGMENTS, False, np.empty(bsz, dtype=np.int64),
              np.empty(bsz), h, None, np.empty((5, 2 * (m + 3))))
    return h
