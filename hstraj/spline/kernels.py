"""Exact peaks of piecewise polynomials: the kernels behind every peak of hstraj.

Peaks are exact, not sampled: on each segment the derivative of interest is a polynomial, so
its extremes lie at the segment ends or at real roots of the next derivative. Roots of
polynomials of degree <= 2 are closed form; roots of the cubic acceleration and quartic
velocity of a quintic are found by Newton's method on sub-intervals where the function is
monotone and of one convexity (split at the roots of its first and second derivative, which
are known from the step before), so that the iterates stay in their bracket and converge
monotonically (see ``_newton``). Everything is vectorised over candidates, segments and
joints; the only Python loops run over Newton iterations and polynomial degrees.

The optimizers often evaluate one candidate at a time, whose arrays hold a few dozen values:
there numpy's fixed cost per call, not arithmetic, sets the time. So the kernels keep the
number of numpy calls low: a polynomial and its derivative are evaluated together (stacked
Horner), coefficients are tiled to the shape of the points rather than broadcast (numpy's
broadcasting machinery costs more than the arithmetic on short arrays), short Newton
problems iterate on every bracket under a mask instead of gathering the ones with a root,
and Newton starts from a quadratic model that usually needs three evaluations.

The input is the normalized segment coefficients of :meth:`_Hermite.coefficients
<hstraj.spline.hermite._Hermite.coefficients>` (the same numbers that a
:class:`~hstraj.spline.piecewise.PiecewisePolynomial` holds).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal, overload

import numpy as np
from numpy.typing import NDArray

from hstraj.errors import SplineError
from hstraj.spline.hermite import _bad_rows_message

FloatArray = NDArray[np.float64]

# Rounding of a Horner evaluation on [0, 1], relative to the sum of |coefficients|.
_EVAL_NOISE = 16.0 * np.finfo(float).eps
_NEWTON_MAX_ITER = 80
# Newton stops once its estimate of the remaining change of the peak value, before the last
# step, is below this fraction of the value's variation over the bracket (after the step the
# error is about the square of that for simple roots).
_NEWTON_RTOL = 1e-10
# Newton iterations before the first convergence test (the step from the starting point,
# then at least one monotone step).
_NEWTON_FORCED = 2
# Problems with more brackets than this go on with the unfinished entries alone once they
# are at most half; smaller ones iterate on all (fewer numpy calls than gathering).
_NEWTON_SHRINK = 256


# Derivative coefficients of a quintic d_0..d_5 by power, laid out for stacked evaluations
# of a polynomial and its derivative: rows (acceleration_k, jerk_k), k = 0..3, then
# (velocity_k, acceleration_k), k = 0..4, with zeros for the missing top coefficients; then
# -j_1 / 2.
_QUINTIC_DERIVATIVES = np.zeros((19, 6))
_QUINTIC_DERIVATIVES[18, 4] = -12.0  # and -j_1 / 2, for the jerk roots
for _k in range(5):
    _QUINTIC_DERIVATIVES[8 + 2 * _k, _k + 1] = _k + 1  # velocity
    if _k < 4:  # acceleration
        _QUINTIC_DERIVATIVES[2 * _k, _k + 2] = (_k + 1) * (_k + 2)
        _QUINTIC_DERIVATIVES[9 + 2 * _k, _k + 2] = (_k + 1) * (_k + 2)
    if _k < 3:  # jerk
        _QUINTIC_DERIVATIVES[2 * _k + 1, _k + 3] = (_k + 1) * (_k + 2) * (_k + 3)
del _k
# Rounding bounds of the acceleration and velocity of a quintic evaluated on [0, 1], from the
# absolute values of its coefficients d_0..d_5: _EVAL_NOISE times the sum of the absolute
# values of the derivative's coefficients. The tiled version repeats them for the 5
# breakpoints (acceleration) and the 9 merged breakpoints (velocity) of _quintic_peaks.
_QUINTIC_NOISE = _EVAL_NOISE * np.abs(np.stack(
    (_QUINTIC_DERIVATIVES[0:8:2].sum(axis=0), _QUINTIC_DERIVATIVES[8:18:2].sum(axis=0))
))
_QUINTIC_NOISE_TILED = np.repeat(_QUINTIC_NOISE, [5, 9], axis=0)
_RANGE = np.arange(8, dtype=float)
_COLUMN = _RANGE[:, None]


def _clip01(x: FloatArray) -> FloatArray:
    """Clip to [0, 1]; NaN goes to 1 and -inf to 0 (roots that do not exist)."""
    return np.fmax(np.fmin(x, 1.0), 0.0)


def _horner(
    c: FloatArray | Sequence[FloatArray], x: FloatArray, out: FloatArray | None = None
) -> FloatArray:
    """Polynomial values ``sum_k c[k] x^k``; coefficients c[0..d] broadcast with x."""
    deg = len(c) - 1
    acc = c[deg] * x
    for k in range(deg - 1, 0, -1):
        acc += c[k]
        acc *= x
    if out is None:
        acc += c[0]
        return acc
    return np.add(acc, c[0], out=out)


# The arrays of one candidate are short, and numpy's broadcasting then costs more than the
# arithmetic: operands with fewer values than this are tiled to a common shape instead.
_TILE_BELOW = 2048


def _tiled(c2: FloatArray, points: int) -> FloatArray:
    """Coefficients (d + 1, 2, R) repeated for ``points`` evaluation points per segment.

    Returns (d + 1, 2, points, R): a copy for short arrays, a broadcasting view otherwise.
    """
    if points * c2.shape[-1] >= _TILE_BELOW:
        return c2[:, :, None, :]
    return c2[:, :, None, :].repeat(points, axis=2)


def _paired(x: FloatArray) -> FloatArray:
    """Two copies of x (2, ...), for a stacked evaluation of f and f'; x itself if long."""
    if x.size >= _TILE_BELOW:
        return x
    return np.array((x, x))


def _newton(
    c2: FloatArray | Sequence[FloatArray],
    e: FloatArray,
    o: FloatArray,
    fe: FloatArray,
    fo: FloatArray,
    de: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    solve: NDArray[np.bool_] | None = None,
) -> FloatArray:
    """The root of f in each bracket with ends e, o where fe * fo < 0.

    Args:
        c2: coefficients (d + 1, 2, E) of f and of f' (f' padded with a zero top row), or
            the sequence of its d + 1 rows.
        e: the flat end of each bracket (E,): the end with the smaller |f'| where the
            caller knows it (a jerk or acceleration root), else either end.
        o: the other end (E,).
        fe: f at e (E,).
        fo: f at o (E,).
        de: f' at e (E,).
        lo: the lower end of each bracket, ``min(e, o)`` (E,).
        hi: the upper end, ``max(e, o)`` (E,).
        solve: boolean mask (E,) of the brackets to solve (all when None); the others get
            some point of their bracket and cost no iterations.

    Returns:
        The roots (E,), each in its bracket.

    On each bracket f is monotone and of one convexity. The first iterate is the root of
    the quadratic that matches f at both ends and f' at the flat end (where Newton from afar
    would only halve its distance to a root nearby each step). Its Newton step lands on the
    Fourier side of the root (where f f'' > 0), or beyond the bracket and is clipped to the
    bracket end on that side, because the tangent of a convex function lies below it; from
    there Newton's iterates stay on that side and converge monotonically. The result is
    clipped to the bracket against rounding.

    The root is wanted for the value of the antiderivative F there (a peak of F), so an entry
    stops once the Newton estimate of the remaining change of F, ``|f * step|``, is below
    ``_NEWTON_RTOL`` of F's variation over the bracket; simple roots take three evaluations
    and near-multiple roots (where F is flat) stop before the root itself is resolved.
    Short problems iterate on every entry until all are done (fewer numpy calls); long ones
    go on with the unfinished entries alone once they are at most half.
    """
    w = o - e  # signed: the model's variable t runs from e (t = 0) to o (t = 1)
    rise = fo - fe
    b = de * w
    # q(t) = fe + b t + (rise - b) t^2 has one root in [0, 1] (q(0) q(1) < 0):
    # t = -2 fe / (b + sign(fo) sqrt(b^2 - 4 (rise - b) fe)). Rounding may put it just
    # outside [0, 1]; the first step is clipped to the bracket anyway.
    fe2 = fe + fe
    k = rise - b
    k *= fe2
    k += k
    disc = b * b
    disc -= k
    den = np.copysign(np.sqrt(disc), fo)
    den += b
    x = fe2 * w
    x /= den
    x = e - x
    tol = np.abs(rise * w)  # between max(|fe|, |fo|) |w| and twice that
    tol *= _NEWTON_RTOL / 2
    if solve is not None:
        tol /= solve  # unsolved entries: inf, done at once
    lo0, hi0 = lo, hi
    rows = [c2[k] for k in range(len(c2))]
    xx = _paired(x)
    result = x
    active: NDArray[np.intp] | None = None
    for it in range(_NEWTON_MAX_ITER):
        fd = _horner(rows, xx)
        f = fd[0]
        step = f / fd[1]
        if it == 0:  # the start's step may leave the bracket; later ones stay inside
            xx = _paired(np.fmin(np.fmax(x - step, lo), hi))  # NaN (0 / 0 at a double root) -> lo
        else:
            xx = xx - step
        if it < _NEWTON_FORCED:
            continue
        undone = (np.abs(f * step) > tol).nonzero()[0]  # NaN (f = f' = 0) counts as done
        x = xx[0] if xx.ndim > step.ndim else xx
        if active is None:
            result = x
        else:
            result[active] = x
        if not undone.size:
            break
        if x.size > _NEWTON_SHRINK and undone.size <= x.size // 2:
            active = undone if active is None else active[undone]
            xx = xx[..., undone]
            tol = tol[undone]
            rows = [r[..., undone] for r in rows]
    return np.fmin(np.fmax(result, lo0), hi0)


def _reduce_runs(ufunc: np.ufunc, x: FloatArray, groups: int, out: FloatArray) -> None:
    """``ufunc.reduce`` of x (R,) over each of ``groups`` consecutive runs, into out (groups).

    numpy reduces a short, contiguous last axis slowly when there are many of them (tens of
    nanoseconds a value); transposed to the first axis of a copy, the runs reduce fast.
    """
    runs = x.reshape(groups, -1)
    flat = out.reshape(-1)  # a view: out is contiguous
    if runs.shape[1] < 64 and runs.size > 256:
        ufunc.reduce(np.ascontiguousarray(runs.T), out=flat)
    else:
        ufunc.reduce(runs, axis=1, out=flat)


def _cubic_peaks(
    cp: FloatArray,
    groups: int,
    ends: tuple[FloatArray, FloatArray] | None = None,
    out: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Extremes of cubic segments, normalized units; cp (4, R), segments grouped by ``groups``.

    Args:
        cp: power coefficients (4, R) of R segments in the normalized variable tau.
        groups: the segments form ``groups`` consecutive runs of equal length (the joints
            of the candidates) over which the position extremes are taken.
        ends: position minimum and maximum over each group's segment ends (groups,), when
            known (the via points); None takes them from cp.
        out: where to write the position min and max (2, groups), if given.

    Returns:
        position min and max per group (groups,), and the |velocity|, |acceleration|,
        |jerk| maxima per segment (3, R), all in the normalized variable tau.
    """
    n_seg = cp.shape[1]
    d1, d2, d3 = cp[1], cp[2], cp[3]
    peaks = np.empty((3, n_seg))
    c2 = 3.0 * d3
    np.abs(c2 + c2, out=peaks[2])  # jerk: constant per segment
    c1 = d2 + d2  # acceleration at the start, and the linear velocity coefficient
    np.fmax(np.abs(c1), np.abs(c1 + (c2 + c2)), out=peaks[1])  # linear: the ends
    # Velocity is quadratic: the ends and the vertex tau = -d2 / (3 d3).
    tau = _clip01(-d2 / c2)
    v_end = d1 + c1
    v_end += c2
    v_mid = c2 * tau
    v_mid += c1
    v_mid *= tau
    v_mid += d1
    np.fmax(np.fmax(np.abs(d1), np.abs(v_end)), np.abs(v_mid), out=peaks[0])
    # Position: the ends and the real roots of the velocity (stable quadratic formula).
    big = np.copysign(np.sqrt(c1 * c1 - 4.0 * c2 * d1), c1)
    big += c1
    big *= -0.5
    n_pts = 4 if ends is None else 2
    pts = np.empty((n_pts, n_seg))
    if ends is None:
        pts[2] = 0.0
        pts[3] = 1.0
    pts[0] = _clip01(big / c2)
    pts[1] = _clip01(d1 / big)
    coef = cp[:, None, :]
    if n_pts * n_seg < _TILE_BELOW:
        coef = coef.repeat(n_pts, axis=1)
    pos = _horner(coef, pts)
    pmin, pmax = np.empty((2, groups)) if out is None else out
    _reduce_runs(np.minimum, np.minimum.reduce(pos), groups, pmin)
    _reduce_runs(np.maximum, np.maximum.reduce(pos), groups, pmax)
    if ends is not None:
        np.fmin(pmin, ends[0], out=pmin)
        np.fmax(pmax, ends[1], out=pmax)
    return pmin, pmax, peaks


def _quintic_derivatives(cp: FloatArray) -> FloatArray:
    """Derivative coefficients (19, R) of quintic segments cp (6, R) (``_QUINTIC_DERIVATIVES``)."""
    if cp.shape[1] <= 256:  # one product: fewer numpy calls
        return _QUINTIC_DERIVATIVES @ cp
    out = np.empty((19, cp.shape[1]))  # long arrays: a product would cost more than it saves
    acc = out[0:8:2]
    np.multiply(cp[2:], _ACC_FACTORS, out=acc)
    np.multiply(acc[1:], _COLUMN[1:4], out=out[1:6:2])
    np.multiply(cp[1:], _COLUMN[1:6], out=out[8:18:2])
    out[9:17:2] = acc
    out[7] = 0.0
    out[17] = 0.0
    np.multiply(out[3], -0.5, out=out[18])
    return out


def _pieces_tables(n_seg: int, pieces: int) -> tuple[NDArray[np.intp], ...]:
    """Index tables for the pieces between consecutive breakpoints (pieces + 1, R).

    For the flat index ``p * R + s`` of piece p of segment s: the flat indices into
    (pieces + 1, R) of the piece's flat end and of its other end, and the segment s. The
    flat end is an acceleration root (``pieces == 8``: row p + 1 for even p, p for odd p) or
    a jerk root (``pieces == 4``: ``_A_FLAT_ROWS``).
    """
    key = (n_seg, pieces)
    tables = _PIECES_TABLES.get(key)
    if tables is None:
        piece = np.repeat(np.arange(pieces), n_seg)
        flat = np.arange(pieces * n_seg)
        if pieces == 4:
            e_row, o_row = _A_FLAT_ROWS[:4].take(piece), _A_OTHER_ROWS[:4].take(piece)
        else:
            odd = piece % 2
            e_row, o_row = piece + 1 - odd, piece + odd
        tables = (flat + n_seg * (e_row - piece), flat + n_seg * (o_row - piece), flat % n_seg)
        for table in tables:
            table.setflags(write=False)
        if len(_PIECES_TABLES) < 64:
            _PIECES_TABLES[key] = tables
    return tables


_PIECES_TABLES: dict[tuple[int, int], tuple[NDArray[np.intp], ...]] = {}
_ENDS_01 = np.array([[0.0], [1.0]])
_ACC_FACTORS = np.array([[2.0], [6.0], [12.0], [20.0]])  # (k + 1) (k + 2)
# Acceleration pieces between consecutive breakpoints (5, R): rows of the flat end (a jerk
# root: b1 for the first two pieces, b3 for the last two) and of the other end; a fifth,
# empty piece [b4, b4] pads them to the shape of the breakpoints.
_A_FLAT_ROWS = np.array([1, 1, 3, 3, 4])
_A_OTHER_ROWS = np.array([0, 2, 2, 4, 4])


# One function of ~100 lines on purpose: the optimizers' hot loop. Its stages (jerk, then
# acceleration, then velocity extremes) share breakpoint arrays and scratch buffers that
# helper functions would have to pass around or reallocate; every extra numpy call costs
# ~1 us per candidate (see the module docstring), measured with benchmarks/bench_eval.py.
def _quintic_peaks(
    cp: FloatArray,
    groups: int,
    ends: tuple[FloatArray, FloatArray] | None = None,
    out: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Extremes of quintic segments, normalized units; cp (6, R), like :func:`_cubic_peaks`."""
    n_seg = cp.shape[1]
    per_group = n_seg // groups
    derivs = _quintic_derivatives(cp)
    aj = derivs[:8].reshape(4, 2, n_seg)  # acceleration and jerk, by power
    va = derivs[8:18].reshape(5, 2, n_seg)  # velocity and acceleration, by power
    j0, j2, half = derivs[1], derivs[5], derivs[18]  # half = -j1 / 2
    # Breakpoints 0 <= b1 <= b2 <= b3 <= 1, the sorted snap root (jerk extreme, acceleration
    # inflection) and jerk roots (acceleration extremes, stable quadratic formula): on each
    # piece the acceleration is monotone and of one convexity; every jerk and acceleration
    # extreme is a breakpoint. Rows of s5: breakpoints, acceleration and jerk there.
    s5 = np.empty((3, 5, n_seg))
    bp = s5[0]
    bp[0::4] = _ENDS_01  # tau = 0 and 1
    np.divide(half, j2, out=bp[1])
    disc = half * half
    disc -= j2 * j0
    big = np.copysign(np.sqrt(disc), half)
    big += half
    np.divide(big, j2, out=bp[2])
    np.divide(j0, big, out=bp[3])
    inner = bp[1:4]
    np.fmin(inner, 1.0, out=inner)  # NaN (no such root) -> 1
    np.fmax(inner, 0.0, out=inner)
    if n_seg <= 64:
        inner.sort(axis=0)
    else:  # numpy sorts many 3-value columns slowly; a sorting network instead
        low = np.fmin(bp[2], bp[3])
        high = np.fmax(bp[2], bp[3])
        mid = np.fmax(low, bp[1])
        np.fmin(low, bp[1], out=bp[1])
        np.fmin(mid, high, out=bp[2])
        np.fmax(mid, high, out=bp[3])
    short = 5 * n_seg < _TILE_BELOW
    if short:  # rows (2, 5R) shared with the Newton iterations below
        aj5 = _tiled(aj, 5).reshape(4, 2, -1)
        _horner(aj5, _paired(bp.reshape(-1)), out=s5[1:].reshape(2, -1))
    else:
        _horner(_tiled(aj, 5), bp, out=s5[1:])
    abs_aj = np.abs(s5[1:])
    peaks = np.empty((3, n_seg))
    np.maximum.reduce(abs_aj, axis=1, out=peaks[1:])  # |acceleration|, |jerk| maxima
    # Values within the rounding of their evaluation count as zero: a rest-to-rest end gives
    # A(1) ~ 1e-16 instead of 0, whose spurious sign change would be a triple root.
    if short:  # (5 + 9, R): acceleration, velocity at the (merged) breakpoints
        noise = _QUINTIC_NOISE_TILED @ np.abs(cp)
        noise_a, noise_v = noise[:5], noise[5:]
    else:  # (R,) each, broadcast
        noise_a, noise_v = _QUINTIC_NOISE @ np.abs(cp)
    acc = s5[1]
    acc[abs_aj[0] <= noise_a] = 0.0
    # Acceleration roots, one per piece with a sign change: the velocity extremes. Where a
    # piece has none, any point of it will do (it only splits a monotone piece).
    if short:
        # Every piece at once, as rows 0..3 of (5, R) (row 4 is an empty piece [1, 1]), so
        # that the breakpoints' coefficient tiles serve the Newton iterations too.
        flat_end = s5.take(_A_FLAT_ROWS, axis=1).reshape(3, -1)
        other = s5[:2].take(_A_OTHER_ROWS, axis=1).reshape(2, -1)
        change = flat_end[1] * other[1] < 0.0
        roots = _newton(
            aj5, flat_end[0], other[0], flat_end[1], other[1], flat_end[2],
            bp.reshape(-1), np.fmax(flat_end[0], other[0]), change,
        ).reshape(5, n_seg)[:4]
    else:  # the pieces with a sign change alone
        roots = bp[:-1].copy()
        idx = (acc[:-1] * acc[1:] < 0.0).reshape(-1).nonzero()[0]  # pieces (4, R), flattened
        if idx.size:
            e_flat, o_flat, seg_of = _pieces_tables(n_seg, 4)
            flat = s5.reshape(3, -1)
            at_e = flat.take(e_flat.take(idx), axis=1)
            at_o = flat[:2].take(o_flat.take(idx), axis=1)
            roots.reshape(-1)[idx] = _newton(
                aj.take(seg_of.take(idx), axis=2), at_e[0], at_o[0], at_e[1], at_o[1], at_e[2],
                flat[0].take(idx), flat[0].take(idx + n_seg),
            )
    # Merged breakpoints, sorted by construction (b0 <= root0 <= b1 <= ... <= b4): on each
    # piece the velocity is monotone (split at acceleration roots) and of one convexity
    # (split at jerk roots), and every velocity extreme is a breakpoint. Rows of s9: the
    # breakpoints, velocity and acceleration there.
    s9 = np.empty((3, 9, n_seg))
    bp9 = s9[0]
    bp9[0::2] = bp
    bp9[1::2] = roots
    _horner(_tiled(va, 9), _paired(bp9), out=s9[1:])
    vel = s9[1]
    abs_v = np.abs(vel)
    np.maximum.reduce(abs_v, out=peaks[0])
    zeros = abs_v <= noise_v
    vel[zeros] = 0.0
    # Position extremes: the via points, the velocity roots and velocity zeros at breakpoints.
    pmin, pmax = np.empty((2, groups)) if out is None else out
    if ends is None:
        p_end = np.add.reduce(cp)
        _reduce_runs(np.minimum, np.fmin(cp[0], p_end), groups, pmin)
        _reduce_runs(np.maximum, np.fmax(cp[0], p_end), groups, pmax)
    else:
        pmin[...] = ends[0]
        pmax[...] = ends[1]
    idx = (vel[:-1] * vel[1:] < 0.0).reshape(-1).nonzero()[0]  # pieces (8, R), flattened
    zero = zeros[1:-1].reshape(-1).nonzero()[0]  # a root exactly at an interior point
    if idx.size or zero.size:
        e_flat, o_flat, seg_of = _pieces_tables(n_seg, 8)
        seg = seg_of.take(idx)
        flat = s9.reshape(3, -1)
        at_e = flat.take(e_flat.take(idx), axis=1)
        at_o = flat[:2].take(o_flat.take(idx), axis=1)
        x = _newton(
            va.take(seg, axis=2), at_e[0], at_o[0], at_e[1], at_o[1], at_e[2],
            np.fmin(at_e[0], at_o[0]), np.fmax(at_e[0], at_o[0]),
        )
        if zero.size:
            seg = np.concatenate((seg, seg_of.take(zero)))
            x = np.concatenate((x, bp9.reshape(-1).take(zero + n_seg)))
        pv = _horner(cp.take(seg, axis=1), x)
        grp = seg // per_group
        np.minimum.at(pmin, grp, pv)
        np.maximum.at(pmax, grp, pv)
    return pmin, pmax, peaks


@overload
def _peaks_from_coefficients(
    cp: FloatArray,
    dt: FloatArray,
    per_segment: Literal[False] = False,
    ends: tuple[FloatArray, FloatArray] | None = None,
) -> FloatArray: ...


@overload
def _peaks_from_coefficients(
    cp: FloatArray,
    dt: FloatArray,
    per_segment: bool,
    ends: tuple[FloatArray, FloatArray] | None = None,
) -> FloatArray | tuple[FloatArray, ...]: ...


def _peaks_from_coefficients(
    cp: FloatArray,
    dt: FloatArray,
    per_segment: bool = False,
    ends: tuple[FloatArray, FloatArray] | None = None,
) -> FloatArray | tuple[FloatArray, ...]:
    """Exact extremes of every joint of every candidate (call with numpy warnings off).

    Args:
        cp: normalized segment coefficients (p + 1, n, B, m) (see ``_Hermite.coefficients``).
        dt: interval durations (B, m) [s].
        per_segment: keep the derivative maxima of every segment.
        ends: position minimum and maximum over the via points, each (n * B,) [rad], when
            known; None takes them from cp.

    Returns:
        position_min, position_max, and |velocity|, |acceleration|, |jerk| maxima: one
        (5, n, B) array, or with ``per_segment`` a tuple of two (n, B) and three (n, B, m)
        arrays.
    """
    k, n, bsz, m = cp.shape
    kernel = _quintic_peaks if k == 6 else _cubic_peaks
    out = np.empty((5, n, bsz))
    pmin, pmax, peaks = kernel(cp.reshape(k, -1), n * bsz, ends, out[:2].reshape(2, -1))
    scale = np.empty((3, 1, bsz, m))  # back to physical units: 1 / dt, 1 / dt^2, 1 / dt^3
    g = np.divide(1.0, dt, out=scale[0, 0])
    np.multiply(g, g, out=scale[1, 0])
    np.multiply(scale[1, 0], g, out=scale[2, 0])
    peaks = peaks.reshape(3, n, bsz, m)
    peaks *= scale
    if per_segment:
        return out[0], out[1], peaks[0], peaks[1], peaks[2]
    _reduce_runs(np.maximum, peaks.reshape(-1), 3 * n * bsz, out[2:])
    return out


def _finite_or_raise(arrays: FloatArray | tuple[FloatArray, ...], batched: bool) -> None:
    if isinstance(arrays, np.ndarray):
        total = float(np.add.reduce(arrays, axis=None))
    else:
        total = sum(float(np.add.reduce(a, axis=None)) for a in arrays)
    if math.isfinite(total):
        return
    ok = np.isfinite(arrays[0])
    for arr in arrays[1:]:  # (n, B) or, per segment, (n, B, m)
        ok &= np.isfinite(arr).reshape(ok.shape[0], ok.shape[1], -1).all(axis=-1)
    if not ok.all():
        bad = ~ok.all(axis=0)
        raise SplineError(
            "the spline's peaks overflow or are not finite: the intervals are too short "
            "for these via points" + _bad_rows_message(bad, batched)
        )
