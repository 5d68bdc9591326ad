"""Exact peaks of piecewise polynomials: the compiled kernels behind every peak of hstraj.

Peaks are exact, not sampled: on each segment the derivative of interest is a polynomial, so
its extremes lie at the segment ends or at real roots of the next derivative. Roots of
polynomials of degree <= 2 are closed form; roots of the cubic acceleration and quartic
velocity of a quintic are found by Newton's method on sub-intervals where the function is
monotone and of one convexity (split at the roots of its first and second derivative, which
are known from the step before), so that the iterates stay in their bracket and converge
monotonically (see ``_newton``).

The kernels work on one segment at a time, compiled by numba (:mod:`hstraj.spline.jit`): a
segment costs a few hundred nanoseconds, so one candidate of a few dozen segments is
microseconds. :mod:`hstraj.spline.compiled` loops them over the joints, segments and
candidates of a batch; `_peaks_from_coefficients` runs them on given coefficients (a built
trajectory, the B-spline form).

The input is the normalized segment coefficients ``q(t_i + tau dt_i) = sum_k d_k tau^k``
(the same numbers that a :class:`~hstraj.spline.piecewise.PiecewisePolynomial` holds).
"""

from __future__ import annotations

import math
from typing import Literal, overload

import numpy as np
from numpy.typing import NDArray

from hstraj.errors import SplineError
from hstraj.spline.hermite import _bad_rows_message
from hstraj.spline.jit import helper

FloatArray = NDArray[np.float64]

# Rounding of a Horner evaluation on [0, 1], relative to the sum of |coefficients|.
_EVAL_NOISE = 16.0 * float(np.finfo(float).eps)
_NEWTON_MAX_ITER = 80
# Newton stops once its estimate of the remaining change of the peak value, before the last
# step, is below this fraction of the value's variation over the bracket (after the step the
# error is about the square of that for simple roots).
_NEWTON_RTOL = 1e-10
# Newton iterations before the first convergence test (the step from the starting point,
# then at least one monotone step).
_NEWTON_FORCED = 2
# Acceleration pieces of a quintic between consecutive breakpoints b0..b4: the flat end (a
# jerk root: b1 for the first two pieces, b3 for the last two) and the other end.
_A_FLAT = np.array([1, 1, 3, 3])
_A_OTHER = np.array([0, 2, 2, 4])
# Scratch layout of `_quintic_segment` (offsets into a float array of _WORK entries):
# breakpoints (5), acceleration and jerk there (5 + 5), merged breakpoints (9), velocity and
# acceleration there (9 + 9).
_BP, _ACC, _JERK, _BP9, _VEL9, _ACC9, _WORK = 0, 5, 10, 15, 24, 33, 42


# Helpers are written out where they are used (Horner sums, clipping to [0, 1], copysign,
# min and max of two floats, as ``b if b < a else a``: numba's own min and max, the same
# select, are overloads it compiles as functions of their own, 0.05-0.1 s of a first run):
# every compiled function costs numba a fixed share of the first run's compilation, and a
# callee is re-optimised inside each caller. The helpers here are `helper`s (compiled into
# their entry point, without a dispatcher of their own). The notation in the comments:
#   clip01(x): x clipped to [0, 1], NaN -> 1 and -inf -> 0 (roots that do not exist);
#   signed(x, s): |x| with the sign of s (math.copysign, which numba cannot cache);
#   maxabs(peak, v): max(peak, |v|), NaN-propagating (a NaN peak makes the peaks non-finite).


@helper
def _newton(
    f: tuple[float, float, float, float, float],
    df: tuple[float, float, float, float, float],
    e: float, o: float, fe: float, fo: float, de: float, lo: float, hi: float,
) -> float:
    """The root of f in the bracket with ends e, o where fe * fo < 0.

    Args:
        f: coefficients f_0..f_4 of f by power (the top one zero for a cubic).
        df: coefficients of f' (its top one zero).
        e: the flat end of the bracket: the end with the smaller |f'| (a root of f').
        o: the other end.
        fe: f at e.
        fo: f at o.
        de: f' at e.
        lo: the lower end of the bracket, ``min(e, o)``.
        hi: the upper end, ``max(e, o)``.

    On the bracket f is monotone and of one convexity. The first iterate is the root of the
    quadratic that matches f at both ends and f' at the flat end (where Newton from afar
    would only halve its distance to a root nearby each step). Its Newton step lands on the
    Fourier side of the root (where f f'' > 0), or beyond the bracket and is clipped to the
    bracket end on that side, because the tangent of a convex function lies below it; from
    there Newton's iterates stay on that side and converge monotonically. The result is
    clipped to the bracket against rounding.

    The root is wanted for the value of the antiderivative F there (a peak of F), so the
    iteration stops once the Newton estimate of the remaining change of F, ``|f * step|``,
    is below ``_NEWTON_RTOL`` of F's variation over the bracket; simple roots take three
    evaluations and near-multiple roots (where F is flat) stop before the root itself is
    resolved.
    """
    w = o - e  # signed: the model's variable t runs from e (t = 0) to o (t = 1)
    rise = fo - fe
    b = de * w
    # q(t) = fe + b t + (rise - b) t^2 has one root in [0, 1] (q(0) q(1) < 0):
    # t = -2 fe / (b + sign(fo) sqrt(b^2 - 4 (rise - b) fe)). Rounding may put it just
    # outside [0, 1]; the first step is clipped to the bracket anyway.
    fe2 = fe + fe
    k = (rise - b) * fe2
    k += k
    root = math.sqrt(b * b - k)
    den = (-root if fo < 0.0 else root) + b
    x = e - (fe2 * w) / den
    tol = abs(rise * w) * (_NEWTON_RTOL / 2)
    f0, f1, f2, f3, f4 = f
    g0, g1, g2, g3, g4 = df
    for it in range(_NEWTON_MAX_ITER):
        fx = (((f4 * x + f3) * x + f2) * x + f1) * x + f0
        step = fx / ((((g4 * x + g3) * x + g2) * x + g1) * x + g0)
        x = x - step
        if it == 0:  # the start's step may leave the bracket; later ones stay inside
            x = x if x >= lo else lo  # NaN (0 / 0 at a double root) -> lo
            x = x if x <= hi else hi
        if it >= _NEWTON_FORCED and not abs(fx * step) > tol:  # NaN (f = f' = 0): done
            break
    x = x if x >= lo else lo
    return x if x <= hi else hi


@helper
def _cubic_segment(
    cp: FloatArray, j: int, b: int, i: int, use_ends: bool
) -> tuple[float, float, float, float, float]:
    """Extremes of the cubic cp[:, j, b, i] in normalized units (tau in [0, 1]).

    Returns:
        position min and max over the velocity roots (and the segment ends, unless
        ``use_ends``: then the caller knows them), max |velocity|, |acceleration|, |jerk|.
    """
    d0, d1, d2, d3 = cp[0, j, b, i], cp[1, j, b, i], cp[2, j, b, i], cp[3, j, b, i]
    c2 = 3.0 * d3
    jerk = abs(c2 + c2)  # constant per segment
    c1 = d2 + d2  # acceleration at the start, and the linear velocity coefficient
    a1 = abs(c1 + (c2 + c2))
    acc = a1 if (a1 > abs(c1) or a1 != a1) else abs(c1)  # linear: the ends
    # Velocity is quadratic: the ends and the vertex tau = clip01(-d2 / (3 d3)).
    tau = -d2 / c2
    tau = 1.0 if (tau != tau or tau > 1.0) else (tau if tau > 0.0 else 0.0)
    v_end = abs((d1 + c1) + c2)
    v_mid = abs((c2 * tau + c1) * tau + d1)
    vel = v_end if (v_end > abs(d1) or v_end != v_end) else abs(d1)
    vel = v_mid if (v_mid > vel or v_mid != v_mid) else vel
    # Position: the ends and the real roots of the velocity (stable quadratic formula).
    root = math.sqrt(c1 * c1 - 4.0 * c2 * d1)
    big = -0.5 * ((-root if c1 < 0.0 else root) + c1)
    r0, r1 = big / c2, d1 / big
    r0 = 1.0 if (r0 != r0 or r0 > 1.0) else (r0 if r0 > 0.0 else 0.0)
    r1 = 1.0 if (r1 != r1 or r1 > 1.0) else (r1 if r1 > 0.0 else 0.0)
    p0 = ((d3 * r0 + d2) * r0 + d1) * r0 + d0
    p1 = ((d3 * r1 + d2) * r1 + d1) * r1 + d0
    lo = p1 if p1 < p0 else p0  # min(p0, p1)
    hi = p1 if p1 > p0 else p0
    if not use_ends:
        p_end = ((d0 + d1) + d2) + d3
        e_lo = p_end if p_end < d0 else d0
        e_hi = p_end if p_end > d0 else d0
        lo = e_lo if e_lo < lo else lo
        hi = e_hi if e_hi > hi else hi
    return lo, hi, vel, acc, jerk


@helper
def _quintic_segment(
    cp: FloatArray, j: int, b: int, i: int, use_ends: bool, work: FloatArray
) -> tuple[float, float, float, float, float]:
    """Extremes of the quintic cp[:, j, b, i], like `_cubic_segment`; work: scratch (_WORK,).

    Breakpoints 0 <= b1 <= b2 <= b3 <= 1, the sorted snap root (jerk extreme, acceleration
    inflection) and jerk roots (acceleration extremes), split [0, 1] into pieces on which
    the acceleration is monotone and of one convexity; its roots there (Newton) split them
    again into pieces on which the velocity is, whose roots give the position extremes.
    """
    d0, d1, d2, d3 = cp[0, j, b, i], cp[1, j, b, i], cp[2, j, b, i], cp[3, j, b, i]
    d4, d5 = cp[4, j, b, i], cp[5, j, b, i]
    a0, a1, a2, a3 = 2.0 * d2, 6.0 * d3, 12.0 * d4, 20.0 * d5  # acceleration by power
    j0, j1, j2 = 6.0 * d3, 24.0 * d4, 60.0 * d5  # jerk
    v1, v2, v3, v4 = 2.0 * d2, 3.0 * d3, 4.0 * d4, 5.0 * d5  # velocity (v0 = d1)
    half = -12.0 * d4  # -j1 / 2
    # work holds, at offsets _BP, _ACC, _JERK: the breakpoints, acceleration and jerk
    # there; at _BP9, _VEL9, _ACC9: the merged breakpoints, velocity and acceleration there.
    root = math.sqrt(half * half - j2 * j0)
    big = half + (-root if half < 0.0 else root)
    x1, x2, x3 = half / j2, big / j2, j0 / big
    x1 = 1.0 if (x1 != x1 or x1 > 1.0) else (x1 if x1 > 0.0 else 0.0)  # clip01
    x2 = 1.0 if (x2 != x2 or x2 > 1.0) else (x2 if x2 > 0.0 else 0.0)
    x3 = 1.0 if (x3 != x3 or x3 > 1.0) else (x3 if x3 > 0.0 else 0.0)
    low = x3 if x3 < x2 else x2  # sorted: b1 <= b2 <= b3
    high = x3 if x3 > x2 else x2
    work[_BP] = 0.0
    work[_BP + 1] = low if low < x1 else x1
    mid = low if low > x1 else x1
    work[_BP + 2] = high if high < mid else mid
    work[_BP + 3] = high if high > x1 else x1
    work[_BP + 4] = 1.0
    a_peak = j_peak = 0.0
    # Values within the rounding of their evaluation count as zero: a rest-to-rest end gives
    # A(1) ~ 1e-16 instead of 0, whose spurious sign change would be a triple root.
    ad2, ad3, ad4, ad5 = abs(d2), abs(d3), abs(d4), abs(d5)
    noise_a = _EVAL_NOISE * (2.0 * ad2 + 6.0 * ad3 + 12.0 * ad4 + 20.0 * ad5)
    noise_v = _EVAL_NOISE * (abs(d1) + 2.0 * ad2 + 3.0 * ad3 + 4.0 * ad4 + 5.0 * ad5)
    for k in range(5):
        x = work[_BP + k]
        av = ((a3 * x + a2) * x + a1) * x + a0
        jv = (j2 * x + j1) * x + j0
        a_peak = abs(av) if (abs(av) > a_peak or av != av) else a_peak
        j_peak = abs(jv) if (abs(jv) > j_peak or jv != jv) else j_peak
        work[_ACC + k] = 0.0 if abs(av) <= noise_a else av
        work[_JERK + k] = jv
    # Merged breakpoints b0 <= root0 <= b1 <= ... <= b4, the acceleration roots (velocity
    # extremes) between the breakpoints; where a piece has none, its lower end (it only
    # splits a monotone piece).
    acc_c = (a0, a1, a2, a3, 0.0)
    vel_c = (d1, v1, v2, v3, v4)
    for p in range(4):
        e, o = _A_FLAT[p], _A_OTHER[p]
        lo_p = work[_BP + p]
        work[_BP9 + 2 * p] = lo_p
        work[_BP9 + 2 * p + 1] = lo_p
        fe, fo = work[_ACC + e], work[_ACC + o]
        if fe * fo < 0.0:
            work[_BP9 + 2 * p + 1] = _newton(
                acc_c, (j0, j1, j2, 0.0, 0.0), work[_BP + e], work[_BP + o], fe, fo,
                work[_JERK + e], lo_p, work[_BP + p + 1],
            )
    work[_BP9 + 8] = 1.0
    v_peak = 0.0
    for k in range(9):
        x = work[_BP9 + k]
        vv = (((v4 * x + v3) * x + v2) * x + v1) * x + d1
        work[_ACC9 + k] = ((a3 * x + a2) * x + a1) * x + a0
        v_peak = abs(vv) if (abs(vv) > v_peak or vv != vv) else v_peak
        work[_VEL9 + k] = 0.0 if abs(vv) <= noise_v else vv
    # Position extremes: the velocity roots, velocity zeros at interior breakpoints (and the
    # segment ends unless the caller knows them).
    lo, hi = math.inf, -math.inf
    if not use_ends:
        p_end = ((((d0 + d1) + d2) + d3) + d4) + d5
        lo = p_end if p_end < d0 else d0
        hi = p_end if p_end > d0 else d0
    for p in range(8):  # pieces [bp9[p], bp9[p + 1]]; the flat end is the root of the pair
        x = math.nan
        fl, fr = work[_VEL9 + p], work[_VEL9 + p + 1]
        if fl * fr < 0.0:
            e = p + 1 - p % 2
            o = p + p % 2
            x = _newton(
                vel_c, acc_c, work[_BP9 + e], work[_BP9 + o], work[_VEL9 + e],
                work[_VEL9 + o], work[_ACC9 + e], work[_BP9 + p], work[_BP9 + p + 1],
            )
        elif p > 0 and fl == 0.0:  # a root exactly at an interior point
            x = work[_BP9 + p]
        if x == x:
            pv = ((((d5 * x + d4) * x + d3) * x + d2) * x + d1) * x + d0
            lo = pv if (pv < lo or pv != pv) else lo
            hi = pv if (pv > hi or pv != pv) else hi
    return lo, hi, v_peak, a_peak, j_peak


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
    """Exact extremes of every joint of every candidate, from given coefficients.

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
    from hstraj.spline.compiled import peaks_of_coefficients

    k, n, bsz, m = cp.shape
    bounds: tuple[FloatArray, ...] = ()
    if ends is not None:
        bounds = tuple(np.array(e, dtype=float).reshape(n, -1) for e in ends)
    out, seg = peaks_of_coefficients(cp, np.reshape(dt, (bsz, m)), bounds, per_segment)
    whole = out.transpose(0, 2, 1)  # (5, n, B)
    if per_segment:
        return (whole[0], whole[1], *seg.transpose(0, 3, 1, 2))
    return whole


def _finite_or_raise(arrays: FloatArray | tuple[FloatArray, ...], batched: bool) -> None:
    """Raise `SplineError` (naming the batch rows) if any peak is NaN or infinite.

    Args:
        arrays: the (5, n, B) peaks, or per segment two (n, B) and three (n, B, m) arrays.
        batched: name the rows of the batch in the message.
    """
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
