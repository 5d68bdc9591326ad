"""The torque constraint: joint torques along the trajectory within per-joint limits.

Torques come from an inverse-dynamics callable ``inv_dyn(q, qd, qdd) -> tau`` (toppra's
pattern; `hstraj.kinematics.dynamics.InverseDynamics` is one), batched over samples of shape
(N, n_joints); gravity is ``inv_dyn(q, 0, 0)``. Nothing here knows a robot library.

Time scaling. Stretching the timing by s (every dt -> s dt) keeps the path q(u) of each
segment (u in [0, 1] its normalised time) and divides qd by s and qdd by s^2; RNEA is
quadratic in (qd, qdd) jointly with weight 2, so at every path point

    tau(s) = g + (tau0 - g) / s^2

with tau0 the torques of the unstretched timing and g the gravity torques there. With
d = tau0 - g and limit L (|g| <= L), ``|tau(s)| <= L`` holds exactly for s >= s_min with
``s_min = sqrt(d / (L - g))`` if d > 0, ``sqrt(-d / (L + g))`` if d < 0, 0 if d = 0; where
|g| > L no s will do (s_min = inf). A segment's smallest feasible scale is the largest
s_min over its path, and it is homogeneous of degree -1 in the timing, like the kinematic
constraints' (so the scaled and tsqp formulations take it as they are).

What "within the limits" means. Torque is not a polynomial in time, so each segment is
sampled at ``samples`` equally spaced normalised times (both ends included); then every
sampled local maximum (of s_min, or of |tau| / L for the reported ratios) is refined by
safeguarded parabolic interpolation inside its bracket of neighbouring samples until the
value grows by less than ``rtol`` (relative) from one step to the next (or the parabola
through the bracket predicts less); a maximum at a segment end is probed just inside and
refined if the value rises there. A maximum narrower than the sample spacing that no sample
sees rising is not found: that is the exact extent of the check. Every sampled maximum is
refined, not only those near the largest sample: where gravity alone nearly reaches a limit,
s_min has peaks far above its samples (it grows as 1 / sqrt(L - |g|)).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hstraj.errors import LimitError, PlanningError
from hstraj.timing.constraints import Constraint, SegmentBatch

if TYPE_CHECKING:
    from hstraj.timing.limits import Boundary

FloatArray = NDArray[np.float64]
InverseDynamicsFn = Callable[[FloatArray, FloatArray, FloatArray], FloatArray]

__all__ = [
    "TorqueLimit",
    "refuse_gravity_at_via_points",
    "refuse_gravity_on_segments",
    "torque_scale",
]

#: Default samples per segment (both ends included).
DEFAULT_SAMPLES = 16
#: Refinement stops once a maximum grows by less than this (relative) in one step.
DEFAULT_RTOL = 1e-12
#: Safeguard on refinement steps per maximum (parabolic steps converge in a handful).
MAX_REFINE_STEPS = 40
_GOLDEN = 0.3819660112501051
#: Where a segment-end sample is a maximum, the value is probed this far inside.
_END_PROBE = 1e-6
#: The parabola's predicted growth may end a search only in brackets narrower than this.
_PREDICT_WIDTH = 1e-2
#: Brackets narrower than this (in normalised time) are converged.
_U_TOL = 1e-10


def torque_scale(tau: ArrayLike, gravity: ArrayLike, limit: ArrayLike) -> FloatArray:
    """Smallest time-scaling factor s making ``|g + (tau - g) / s^2| <= limit``, per sample.

    Args:
        tau: torques at the unstretched timing (..., n) [N m] or [N].
        gravity: gravity torques at the same positions (..., n).
        limit: torque limits (n,), > 0.

    Returns:
        s_min (..., n) [-]: 0 where the torque does not depend on the timing, inf where
        gravity alone exceeds the limit.
    """
    tau = np.asarray(tau, dtype=float)
    g = np.asarray(gravity, dtype=float)
    lim = np.asarray(limit, dtype=float)
    d = tau - g
    room = np.where(d > 0, lim - g, lim + g)  # distance from g to the bound d points at
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.sqrt(np.abs(d) / room)
    s = np.where(room > 0, s, np.inf)
    s = np.where(d == 0, 0.0, s)
    return np.where(np.abs(g) > lim, np.inf, s)


class SegmentPolynomials:
    """Evaluate the segments of a batch of splines from their power coefficients.

    Args:
        coefficients: (p + 1, n, B, m) with ``q(t_i + u dt_i) = sum_k c_k u^k`` [rad].
        dt: intervals (B, m) [s].
    """

    def __init__(self, coefficients: FloatArray, dt: FloatArray) -> None:
        self.c = np.asarray(coefficients, dtype=float)
        self.dt = np.asarray(dt, dtype=float)
        self.degree = self.c.shape[0] - 1
        self.n_joints = self.c.shape[1]
        k = np.arange(self.degree + 1, dtype=float)
        # Derivative weights: d/du u^k = k u^(k-1); d2/du2 u^k = k (k - 1) u^(k-2).
        self._w1 = k
        self._w2 = k * (k - 1.0)

    def _powers(self, u: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        p = self.degree
        base = u[..., None] ** np.arange(p + 1, dtype=float)  # (..., p + 1)
        d1 = np.zeros_like(base)
        d1[..., 1:] = base[..., :-1] * self._w1[1:]
        d2 = np.zeros_like(base)
        d2[..., 2:] = base[..., :-2] * self._w2[2:]
        return base, d1, d2

    def on_grid(self, u: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """q, qd, qdd at normalised times u (k,) of every segment: each (B, m, k, n)."""
        base, d1, d2 = self._powers(np.asarray(u, dtype=float))  # (k, p + 1)
        p1, n, bsz, m = self.c.shape
        flat = self.c.reshape(p1, -1)  # (p + 1, n B m)
        # One matrix product per derivative: (3 k, p + 1) @ (p + 1, n B m).
        vals = (np.concatenate([base, d1, d2]) @ flat).reshape(3, -1, n, bsz, m)
        vals = vals.transpose(0, 3, 4, 1, 2)  # (3, B, m, k, n)
        h = self.dt[:, :, None, None]
        return vals[0], vals[1] / h, vals[2] / (h * h)

    def at_points(
        self, b: NDArray[np.intp], i: NDArray[np.intp], u: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """q, qd, qdd at points (candidate b, segment i, normalised time u), each (P, n)."""
        coef = self.c[:, :, b, i]  # (p + 1, n, P)
        base, d1, d2 = self._powers(u)  # (P, p + 1)
        h = self.dt[b, i][:, None]
        q = np.einsum("jnp,pj->pn", coef, base)
        qd = np.einsum("jnp,pj->pn", coef, d1) / h
        qdd = np.einsum("jnp,pj->pn", coef, d2) / (h * h)
        return q, qd, qdd


class TorqueLimit(Constraint):
    """Joint torques within ``|tau_j| <= limit_j`` along the whole trajectory.

    A constraint of the timing problem (`hstraj.timing.constraints`) that is not homogeneous
    under time scaling (gravity does not scale): it gives `min_scale` in closed form per
    sample (see the module docstring). Its ratios and scales are sampled and refined, so
    its verdict means what the module docstring says.

    Args:
        inverse_dynamics: ``inv_dyn(q, qd, qdd) -> tau``, each (N, n_joints) [rad, rad/s,
            rad/s^2 -> N m] (prismatic joints: m, N); gravity is ``inv_dyn(q, 0, 0)``.
        limit: torque limits (n_joints,) [N m] or [N], > 0 (inf: unlimited).
        samples: samples per segment before refinement (>= 3).
        rtol: refinement stops when a maximum grows by less than this, relative.
    """

    name = "torque"
    homogeneous_degree = None

    def __init__(
        self,
        inverse_dynamics: InverseDynamicsFn,
        limit: ArrayLike,
        *,
        samples: int = DEFAULT_SAMPLES,
        rtol: float = DEFAULT_RTOL,
    ) -> None:
        lim = np.array(limit, dtype=float)
        if lim.ndim != 1 or not np.all(lim > 0) or np.any(np.isnan(lim)):
            raise LimitError(f"torque limits must be a 1-D array of values > 0, got {limit!r}")
        if isinstance(samples, bool) or not isinstance(samples, int) or samples < 3:
            raise LimitError(f"samples must be an integer >= 3, got {samples!r}")
        if not (np.isfinite(rtol) and rtol > 0):
            raise LimitError(f"rtol must be > 0, got {rtol!r}")
        if not callable(inverse_dynamics):
            raise LimitError(
                "inverse_dynamics must be a callable inv_dyn(q, qd, qdd) -> tau, got "
                f"{type(inverse_dynamics).__name__}"
            )
        lim.setflags(write=False)
        self.inverse_dynamics = inverse_dynamics
        self.limit: FloatArray = lim
        self.n_joints = int(lim.shape[0])
        self.samples = samples
        self.rtol = float(rtol)
        self.grid = np.linspace(0.0, 1.0, samples)

    def __repr__(self) -> str:
        return f"TorqueLimit(limit={self.limit.tolist()}, samples={self.samples})"

    # -- the constraint protocol -------------------------------------------------------
    def ratios(self, seg: SegmentBatch) -> FloatArray:
        """Peak |tau| / limit per segment and joint (B, m, n), every sampled maximum refined."""
        return self._cached(seg, "ratio")

    def min_scale(self, seg: SegmentBatch) -> FloatArray:
        """Smallest stretch of the whole timing that puts each segment within (B, m) [-]."""
        return self._cached(seg, "scale").max(axis=2)

    def check_joints(self, n_joints: int) -> None:
        """Raise `LimitError` if the limits are not for ``n_joints`` joints."""
        if self.n_joints != n_joints:
            raise LimitError(
                f"TorqueLimit is for {self.n_joints} joints, the path has {n_joints}"
            )

    def to_json(self) -> dict[str, Any]:
        """Name, type, the limit per joint and how the check samples."""
        return {
            **super().to_json(),
            "limit": [float(x) for x in self.limit],
            "samples_per_segment": self.samples,
            "refinement_rtol": self.rtol,
        }

    def _cached(self, seg: SegmentBatch, kind: str) -> FloatArray:
        """Per-segment maxima of ``kind`` (B, m, n), the grid torques shared between kinds."""
        key = f"torque:{id(self)}"
        store = seg.cache.setdefault(key, {})
        if kind not in store:
            if "grid" not in store:
                poly = SegmentPolynomials(seg.coefficients(), seg.dt)
                store["grid"] = (poly, *self.torques(*poly.on_grid(self.grid)))
            poly, tau, g = store["grid"]
            store[kind] = self._segment_max(poly, kind, grid=(tau, g))
        return np.asarray(store[kind])

    # -- torques -------------------------------------------------------------------------
    def torques(
        self, q: FloatArray, qd: FloatArray, qdd: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """Torques and gravity torques of samples (..., n): both (..., n), one batched call.

        Samples that are not finite (a candidate the spline refused) get NaN torques.
        """
        shape = q.shape
        flat = [np.reshape(x, (-1, self.n_joints)) for x in (q, qd, qdd)]
        ok = np.isfinite(flat[0]).all(axis=1) & np.isfinite(flat[1]).all(axis=1)
        ok &= np.isfinite(flat[2]).all(axis=1)
        if not ok.all():
            flat = [x[ok] for x in flat]
        zeros = np.zeros_like(flat[0])
        both = self._dynamics(
            np.concatenate([flat[0], flat[0]]),
            np.concatenate([flat[1], zeros]),
            np.concatenate([flat[2], zeros]),
        )
        half = flat[0].shape[0]
        tau, g = both[:half], both[half:]
        if not ok.all():
            tau_all = np.full((ok.size, self.n_joints), np.nan)
            g_all = tau_all.copy()
            tau_all[ok], g_all[ok] = tau, g
            tau, g = tau_all, g_all
        return tau.reshape(shape), g.reshape(shape)

    def gravity_excess(self, q: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Gravity torques at positions q (N, n) and |g| / limit (N, n)."""
        qs = np.atleast_2d(np.asarray(q, dtype=float))
        zeros = np.zeros_like(qs)
        g = self._dynamics(qs, zeros, zeros)
        return g, np.abs(g) / self.limit

    def _dynamics(self, q: FloatArray, qd: FloatArray, qdd: FloatArray) -> FloatArray:
        """The callable's torques (N, n), checked: numbers, in the shape of q."""
        out = self.inverse_dynamics(q, qd, qdd)
        try:
            tau = np.asarray(out, dtype=float)
        except (TypeError, ValueError):
            raise LimitError(
                f"inverse_dynamics returned {type(out).__name__}, not torques (N, n_joints)"
            ) from None
        if tau.shape != q.shape:
            raise LimitError(
                f"inverse_dynamics(q, qd, qdd) must return torques of q's shape {q.shape} "
                f"(N samples, n_joints), got {tau.shape}"
            )
        return tau

    def _field(self, kind: str, tau: FloatArray, g: FloatArray) -> FloatArray:
        if kind == "scale":
            return torque_scale(tau, g, self.limit)
        return np.abs(tau) / self.limit

    # -- per-segment values ------------------------------------------------------------
    def segment_ratios(self, poly: SegmentPolynomials) -> FloatArray:
        """Peak |tau| / limit per segment and joint (B, m, n), every sampled maximum refined."""
        return self._segment_max(poly, "ratio")

    def segment_scales(self, poly: SegmentPolynomials) -> FloatArray:
        """Smallest feasible time-scaling factor of each segment (B, m)."""
        return self._segment_max(poly, "scale").max(axis=2)

    def _segment_max(
        self,
        poly: SegmentPolynomials,
        kind: str,
        *,
        grid: tuple[FloatArray, FloatArray] | None = None,
    ) -> FloatArray:
        if grid is None:
            grid = self.torques(*poly.on_grid(self.grid))  # each (B, m, K, n)
        tau, g = grid
        f = self._field(kind, tau, g)
        best = f.max(axis=2)  # (B, m, n)
        if not np.all(np.isfinite(best)):
            best = np.where(np.isnan(best), np.inf, best)
        brackets = [self._interior_brackets(f), *self._end_brackets(poly, kind, f)]
        b, i, j = (np.concatenate([br[n] for br in brackets]) for n in range(3))
        if b.size:
            ua, uc, ue, fa, fc, fe = (np.concatenate([br[n] for br in brackets])
                                      for n in range(3, 9))
            # Growth is measured against the segment's largest finite sample: a maximum far
            # below it converges in absolute terms instead of to 1e-12 of itself.
            with np.errstate(invalid="ignore"):
                scale = np.where(np.isfinite(f), f, 0.0).max(axis=(2, 3))[b, i]
            refined = self._refine(poly, kind, b, i, j, ua, uc, ue, fa, fc, fe, scale)
            np.maximum.at(best, (b, i, j), refined)
        return best

    def _interior_brackets(
        self, f: FloatArray
    ) -> tuple[Any, ...]:
        """Sampled interior maxima (f_k >= both neighbours) as brackets (b, i, j, a, c, e, f*)."""
        fi = f[:, :, 1:-1]
        is_max = (fi >= f[:, :, :-2]) & (fi >= f[:, :, 2:]) & np.isfinite(fi)
        b, i, k, j = np.nonzero(is_max)
        k = k + 1
        u = self.grid
        return (b, i, j, u[k - 1], u[k], u[k + 1], f[b, i, k - 1, j], f[b, i, k, j],
                f[b, i, k + 1, j])

    def _end_brackets(
        self, poly: SegmentPolynomials, kind: str, f: FloatArray
    ) -> list[tuple[Any, ...]]:
        """Maxima at a segment end sample: probed just inside; rising there, a bracket.

        The maximum over [0, u_1] of a sampled maximum at u = 0 is at 0 unless the value
        rises into the segment; a probe at ``_END_PROBE`` tells, and then (0, probe, u_1)
        brackets it (likewise at u = 1).
        """
        u, out = self.grid, []
        for end, nxt, probe in ((0, 1, _END_PROBE), (-1, -2, 1.0 - _END_PROBE)):
            is_max = (f[:, :, end] >= f[:, :, nxt]) & np.isfinite(f[:, :, end])
            b, i, j = np.nonzero(is_max)
            if b.size == 0:
                continue
            x = np.full(b.size, probe)
            qs, vs, acc = poly.at_points(b, i, x)
            tau, g = self.torques(qs, vs, acc)
            fx = self._field(kind, tau, g)[np.arange(b.size), j]
            rises = fx > f[b, i, end, j]
            b, i, j, fx = b[rises], i[rises], j[rises], fx[rises]
            f_end, f_nxt = f[b, i, end, j], f[b, i, nxt, j]
            ue, un = np.full(b.size, u[end]), np.full(b.size, u[nxt])
            x = np.full(b.size, probe)
            if end == 0:
                out.append((b, i, j, ue, x, un, f_end, fx, f_nxt))
            else:
                out.append((b, i, j, un, x, ue, f_nxt, fx, f_end))
        return out

    def _refine(
        self,
        poly: SegmentPolynomials,
        kind: str,
        b: NDArray[np.intp],
        i: NDArray[np.intp],
        j: NDArray[np.intp],
        ua: FloatArray,
        uc: FloatArray,
        ue: FloatArray,
        fa: FloatArray,
        fc: FloatArray,
        fe: FloatArray,
        scale: FloatArray,
    ) -> FloatArray:
        """Refine bracketed maxima (a, c, e) by safeguarded parabolic steps; best values (P,).

        A search ends when its value grows by at most ``rtol * max(|f|, scale)``.
        """
        ua, uc, ue, fa, fc, fe = (np.array(x, dtype=float) for x in (ua, uc, ue, fa, fc, fe))
        active = np.ones(b.size, bool)
        for step in range(MAX_REFINE_STEPS):
            idx = np.flatnonzero(active)
            if idx.size == 0:
                break
            # After the first step, a parabola that predicts less growth than rtol ends the
            # search without another evaluation (the value has stopped growing).
            tol = self.rtol * np.maximum(np.abs(fc[idx]), scale[idx]) if step else None
            x, converged = _parabola_step(ua[idx], uc[idx], ue[idx], fa[idx], fc[idx], fe[idx],
                                          tol)
            active[idx[converged]] = False
            idx, x = idx[~converged], x[~converged]
            if idx.size == 0:
                break
            qs, vs, acc = poly.at_points(b[idx], i[idx], x)
            tau, g = self.torques(qs, vs, acc)
            fx = self._field(kind, tau, g)[np.arange(idx.size), j[idx]]
            c0, f0 = uc[idx], fc[idx]
            up = fx >= f0  # x becomes the centre
            right = x > c0
            # Shrink the bracket around the best point: (a, c, e) -> (c, x, e) etc.
            ua[idx] = np.where(up == right, np.where(up, c0, x), ua[idx])
            fa[idx] = np.where(up == right, np.where(up, f0, fx), fa[idx])
            ue[idx] = np.where(up != right, np.where(up, c0, x), ue[idx])
            fe[idx] = np.where(up != right, np.where(up, f0, fx), fe[idx])
            uc[idx] = np.where(up, x, c0)
            fc[idx] = np.where(up, fx, f0)
            # The value stopped growing (a step up by less than rtol), or nothing left to do.
            done = up & (fx - f0 <= self.rtol * np.maximum(np.abs(fx), scale[idx]))
            done |= (ue[idx] - ua[idx] < _U_TOL) | ~np.isfinite(fc[idx])
            active[idx[done]] = False
        return fc


def _parabola_step(
    a: FloatArray, c: FloatArray, e: FloatArray, fa: FloatArray, fc: FloatArray, fe: FloatArray,
    tol: FloatArray | None,
) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Next point of a bracketed maximum search (a < c < e, f(c) >= f(a), f(e)).

    The vertex of the parabola through the three points when it lies inside (a, e);
    otherwise a golden-section step into the larger half. A vertex within ``_U_TOL`` of c,
    or, in a bracket narrower than ``_PREDICT_WIDTH``, one whose predicted value exceeds
    f(c) by at most ``tol`` (absolute, per entry; None disables this), means the maximum is
    at c: those entries are flagged converged.

    Returns:
        The points (P,) and the converged flags (P,).
    """
    p = (c - a) ** 2 * (fc - fe) - (c - e) ** 2 * (fc - fa)
    q = (c - a) * (fc - fe) - (c - e) * (fc - fa)
    with np.errstate(divide="ignore", invalid="ignore"):
        x = c - 0.5 * p / q
    golden = np.where(e - c > c - a, c + _GOLDEN * (e - c), c - _GOLDEN * (c - a))
    inside = np.isfinite(x) & (x > a + _U_TOL) & (x < e - _U_TOL)
    converged = inside & (np.abs(x - c) < _U_TOL)
    if tol is not None:
        with np.errstate(divide="ignore", invalid="ignore"):
            s1 = (fc - fa) / (c - a)
            d2 = ((fe - fc) / (e - c) - s1) / (e - a)
            gain = fa + s1 * (x - a) + d2 * (x - a) * (x - c) - fc  # parabola at x, minus f(c)
        # Only in a narrow bracket, where a smooth maximum is parabolic to high order.
        converged |= inside & (gain <= tol) & (e - a <= _PREDICT_WIDTH)
    return np.where(inside, x, golden), converged


def refuse_gravity_at_via_points(
    q_via: FloatArray, torque: TorqueLimit, joint_names: Sequence[str] | None = None
) -> None:
    """Raise `PlanningError` where gravity alone exceeds a torque limit at a via point.

    No timing can fix that (at a via point the arm may be at rest), so it is refused before
    optimising, in one line: via point, joint, torque needed, limit.
    """
    g, excess = torque.gravity_excess(q_via)
    if not np.any(excess > 1.0):
        return
    i, j = (int(x) for x in np.unravel_index(int(np.argmax(excess)), excess.shape))
    raise PlanningError(
        f"gravity alone needs {abs(g[i, j]):.4g} at joint '{_name(joint_names, j)}' at via "
        f"point {i}, above its torque limit {torque.limit[j]:.4g} (N m or N); no timing can "
        "fix that: raise the limit, lighten the payload or move the via point"
    )


def refuse_gravity_on_segments(
    q_via: FloatArray,
    degree: int,
    boundary: Boundary | None,
    torque: TorqueLimit,
    joint_names: Sequence[str] | None = None,
    shape: FloatArray | None = None,
) -> None:
    """Raise `PlanningError` if gravity alone exceeds a torque limit on a segment's path.

    Called when the timing problem found no feasible timing at all: the path of the start
    shape (``shape``, intervals (m,) [s]; default: proportional to the largest joint motion)
    is sampled densely and the worst gravity torque over its limit named, in one line.
    """
    from hstraj.spline.evaluator import PeakEvaluator  # not at import: it imports timing.limits

    if shape is None:
        shape = np.maximum(np.abs(np.diff(q_via, axis=0)).max(axis=1), 1e-3)
    dt = np.asarray(shape, dtype=float)[None, :]
    poly = SegmentPolynomials(PeakEvaluator(q_via, degree, boundary).coefficients(dt), dt)
    q = poly.on_grid(np.linspace(0.0, 1.0, 8 * torque.samples))[0][0]  # (m, k, n)
    g, excess = torque.gravity_excess(q.reshape(-1, q.shape[-1]))
    if not np.any(excess > 1.0):
        return
    k = int(np.argmax(excess.max(axis=1)))
    j = int(np.argmax(excess[k]))
    i = k // q.shape[1]
    raise PlanningError(
        f"gravity alone needs {abs(g[k, j]):.4g} at joint '{_name(joint_names, j)}' on "
        f"segment {i} (via points {i} to {i + 1}), above its torque limit "
        f"{torque.limit[j]:.4g} (N m or N), and no timing tried avoids it: raise the limit, "
        "lighten the payload or add via points"
    )


def _name(joint_names: Sequence[str] | None, j: int) -> str:
    return joint_names[j] if joint_names is not None else f"joint_{j + 1}"
