"""Tests of the harmony search family (hstraj.optimize.harmony).

Optima are checked against analytic answers or a brute-force grid, never against the code's
own output; the mechanics (memory consideration, pitch adjustment, IHS schedule, the NHS line
search) are checked on set-ups whose outcome follows from the paper's description alone.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats
from scipy.optimize import minimize

from hstraj.errors import PlanningError
from hstraj.optimize.base import History, Status
from hstraj.optimize.harmony import HarmonyOptions, harmony_search, hs, ihs, nhs

VARIANTS = ("hs", "ihs", "nhs")


def sphere(x: np.ndarray) -> float:
    return float(x @ x)


SHIFT = np.array([1.2, -0.7, 2.5, 0.3])


def shifted_sphere(x: np.ndarray) -> float:
    d = x - SHIFT
    return float(d @ d)


def rosenbrock(x: np.ndarray) -> float:
    return float(100.0 * (x[1] - x[0] ** 2) ** 2 + (1.0 - x[0]) ** 2)


def six_hump_camel(x: np.ndarray) -> float:
    a, b = x
    return float((4 - 2.1 * a * a + a**4 / 3) * a * a + a * b + (-4 + 4 * b * b) * b * b)


# The timing problem in miniature: minimise sum(x) subject to sum(a_i / x_i^2) <= 1 (peak
# accelerations scale as 1/dt^2). Lagrange: x_i = sqrt(S) a_i^(1/3), optimum S^(3/2) with
# S = sum(a_i^(1/3)).
A = np.array([1.0, 2.0, 0.5, 3.0, 1.5])
S3 = float(np.sum(np.cbrt(A)))
X_STAR = math.sqrt(S3) * np.cbrt(A)
F_STAR = S3**1.5
BOX = [(0.5, 10.0)] * 5


def load(x: np.ndarray) -> float:
    return float(np.sum(A / x**2))


def feasible(x: np.ndarray) -> bool:
    return load(x) <= 1.0


def penalised(x: np.ndarray) -> float:
    """Total 'time' if feasible, else above every feasible value near the optimum."""
    total = float(np.sum(x))
    return total if feasible(x) else total + 10.0 + 10.0 * (load(x) - 1.0)


def scaled(x: np.ndarray) -> float:
    """'Time scaling': stretch x by s until the constraint is active, score s * sum(x)."""
    return math.sqrt(load(x)) * float(np.sum(x))


def scaled_batch(x: np.ndarray) -> np.ndarray:
    return np.sqrt(np.sum(A / x**2, axis=1)) * np.sum(x, axis=1)


class Counter:
    """Wraps a function and counts its calls."""

    def __init__(self, fn):
        self.fn = fn
        self.calls = 0
        self.rows = 0

    def __call__(self, x):
        self.calls += 1
        self.rows += 1 if np.ndim(x) == 1 else len(x)
        return self.fn(x)


def opts(**kw) -> HarmonyOptions:
    return HarmonyOptions(**kw)


# -- options and inputs -------------------------------------------------------------------


def test_defaults_are_the_papers() -> None:
    o = HarmonyOptions()
    assert (o.hms, o.hmcr, o.par, o.bw) == (10, 0.95, 0.35, 0.1)
    assert o.par_min == 0.35 and o.bw_max == 0.1
    assert o.par_min <= o.par_max and o.bw_min <= o.bw_max
    assert o.bw_mode == "absolute"


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"hms": 1}, "hms"),
        ({"hms": 2.5}, "hms"),
        ({"hms": True}, "hms"),
        ({"hmcr": 1.5}, "hmcr"),
        ({"hmcr": -0.1}, "hmcr"),
        ({"par": -0.1}, "par"),
        ({"par": float("nan")}, "par"),
        ({"bw": 0.0}, "bw"),
        ({"bw": float("inf")}, "bw"),
        ({"par_min": 0.9, "par_max": 0.5}, "par_min"),
        ({"bw_min": 0.5, "bw_max": 0.1}, "bw_min"),
        ({"bw_mode": "percent"}, "bw_mode"),
        ({"max_evals": 0}, "max_evals"),
        ({"max_evals": 5}, "fill the harmony memory"),
        ({"max_evals": 15, "constraint_mode": "reject"}, "fill the harmony memory"),
        ({"max_iter": 0}, "max_iter"),
        ({"max_iter": None, "max_evals": None}, "never ends"),
        ({"stop_below": float("nan")}, "stop_below"),
        ({"conv_tol": -1.0}, "conv_tol"),
        ({"constraint_mode": "ignore"}, "constraint_mode"),
        ({"ls_step": 0.25, "ls_min_step": 0.5}, "ls_min_step"),
        ({"ls_max_evals": 0}, "ls_max_evals"),
        ({"ls_batch": 0}, "ls_batch"),
        ({"ls_improve": "yes"}, "ls_improve"),
    ],
)
def test_bad_options_raise(kwargs: dict, words: str) -> None:
    with pytest.raises(PlanningError, match=words):
        HarmonyOptions(**kwargs)


def test_options_are_frozen() -> None:
    o = HarmonyOptions()
    with pytest.raises(AttributeError):
        o.hms = 3  # type: ignore[misc]


@pytest.mark.parametrize(
    ("call", "words"),
    [
        (lambda: harmony_search(sphere, [(-1, 1)], variant="gs"), "variant"),
        (lambda: harmony_search(sphere, [(-1, 1, 2)]), r"shape \(k, 2\)"),
        (lambda: harmony_search(sphere, [(1, -1)]), "lower bound exceeds"),
        (lambda: harmony_search(sphere, [(-np.inf, 1)]), "finite bounds"),
        (lambda: harmony_search(sphere, [(np.nan, 1)]), "NaN"),
        (lambda: harmony_search(sphere, [(-1, 1)] * 2, x0=[0.0, 2.0]), "outside the bounds"),
        (lambda: harmony_search(sphere, [(-1, 1)] * 2, x0=[0.0, 0.0, 0.0]), "x0 must have"),
        (lambda: harmony_search(sphere, [(-1, 1)], x0=np.zeros((11, 1))), "at most hms"),
        (lambda: harmony_search(sphere, [(-1, 1)], options=opts(constraint_mode="reject")),
         "needs a feasible"),
        (lambda: harmony_search(lambda x: x, [(-1, 1)] * 2), "one real number"),
        (lambda: harmony_search(sphere, [(-1, 1)] * 2, batch_func=lambda X: X), r"shape \(10,\)"),
        (lambda: harmony_search(sphere, [(-1, 1)], seed="abc"), "seed"),
        (lambda: harmony_search(sphere, [(-1, 1)], options={"hms": 3}), "HarmonyOptions"),
    ],
)
def test_bad_inputs_raise(call, words: str) -> None:
    with pytest.raises(PlanningError, match=words):
        call()


# -- optima of test functions ---------------------------------------------------------------


@pytest.mark.parametrize(("variant", "tol"), [("hs", 1e-5), ("ihs", 1e-7), ("nhs", 1e-7)])
def test_sphere(variant: str, tol: float) -> None:
    r = harmony_search(sphere, [(-5, 5)] * 5, variant=variant, seed=11)
    assert r.success and r.status == Status.MAX_EVALS
    assert r.fun < tol
    assert np.max(np.abs(r.x)) < 10 * math.sqrt(tol)


@pytest.mark.parametrize(("variant", "tol"), [("hs", 1e-5), ("ihs", 1e-7), ("nhs", 1e-7)])
def test_shifted_sphere(variant: str, tol: float) -> None:
    r = harmony_search(shifted_sphere, [(-5, 5)] * 4, variant=variant, seed=12)
    assert r.fun < tol
    np.testing.assert_allclose(r.x, SHIFT, atol=10 * math.sqrt(tol))


@pytest.mark.parametrize(("variant", "tol"), [("hs", 1e-3), ("ihs", 1e-6), ("nhs", 1e-6)])
def test_rosenbrock(variant: str, tol: float) -> None:
    r = harmony_search(rosenbrock, [(-2, 2)] * 2, variant=variant, seed=13,
                       options=opts(max_evals=40_000))
    assert r.fun < tol
    np.testing.assert_allclose(r.x, [1.0, 1.0], atol=100 * math.sqrt(tol))


@pytest.fixture(scope="module")
def camel_reference() -> tuple[float, np.ndarray]:
    """Brute force: the best of a 601 x 401 grid, polished by Nelder-Mead."""
    a, b = np.meshgrid(np.linspace(-3, 3, 601), np.linspace(-2, 2, 401), indexing="ij")
    f = (4 - 2.1 * a**2 + a**4 / 3) * a**2 + a * b + (-4 + 4 * b**2) * b**2
    i = np.unravel_index(np.argmin(f), f.shape)
    polished = minimize(six_hump_camel, [a[i], b[i]], method="Nelder-Mead",
                        options={"xatol": 1e-10, "fatol": 1e-14})
    return float(polished.fun), polished.x


@pytest.mark.parametrize("variant", VARIANTS)
def test_six_hump_camel_matches_brute_force(variant: str, camel_reference) -> None:
    f_ref, _ = camel_reference
    assert f_ref == pytest.approx(-1.0316284535, abs=1e-9)  # the published value
    r = harmony_search(six_hump_camel, [(-3, 3), (-2, 2)], variant=variant, seed=14,
                       options=opts(max_evals=10_000))
    assert r.fun == pytest.approx(f_ref, abs=1e-6)
    # two global minima, symmetric about the origin
    assert min(np.linalg.norm(r.x - s) for s in ([0.0898, -0.7126], [-0.0898, 0.7126])) < 1e-3


@pytest.mark.parametrize(("variant", "rel"), [("hs", 1e-3), ("ihs", 1e-3), ("nhs", 2e-5)])
def test_linear_objective_under_peak_constraint(variant: str, rel: float) -> None:
    r = harmony_search(penalised, BOX, variant=variant, seed=15, feasible=feasible)
    assert feasible(r.x)
    assert F_STAR <= r.fun <= F_STAR * (1 + rel)
    # Near the optimum f grows with the square of the distance along the constraint, so x
    # is known to O(sqrt(rel)) (issue 14: since the IHS schedule runs on improvisations, the
    # NHS run ends on max_evals at 73 % of its schedule, and its x lands 5e-3 away, not 1e-3).
    np.testing.assert_allclose(r.x, X_STAR, rtol=max(50 * rel, 2 * math.sqrt(rel)))
    if variant == "nhs":
        assert r.ncon > 0  # the local search used the predicate
    else:
        assert r.ncon == 0  # penalty mode: HS and IHS never call it


def test_nhs_literal_feasibility_only_line_search() -> None:
    r = harmony_search(penalised, BOX, variant="nhs", seed=16, feasible=feasible,
                       options=opts(ls_improve=False))
    assert feasible(r.x)
    assert F_STAR <= r.fun <= F_STAR * (1 + 2e-5)


@pytest.mark.parametrize("variant", VARIANTS)
def test_reject_mode_never_evaluates_infeasible_points(variant: str) -> None:
    evaluated = []

    def total(x: np.ndarray) -> float:
        evaluated.append(feasible(x))
        return float(np.sum(x))

    r = harmony_search(total, BOX, variant=variant, seed=17, feasible=feasible,
                       options=opts(constraint_mode="reject"))
    assert all(evaluated) and len(evaluated) == r.nfun
    assert feasible(r.x)
    assert F_STAR <= r.fun <= F_STAR * 1.01
    assert np.all(np.isfinite(r.memory_fun))  # infeasible harmonies were all replaced


@pytest.mark.parametrize("ls_batch", [1, 4])
def test_nhs_on_the_time_scaled_form(ls_batch: int) -> None:
    # Scaled objective: every ray t * x_star is optimal; compare value and direction.
    r = harmony_search(scaled, BOX, variant="nhs", seed=18, batch_func=scaled_batch,
                       options=opts(ls_batch=ls_batch))
    assert r.fun == pytest.approx(F_STAR, rel=1e-8)
    np.testing.assert_allclose(r.x / np.sum(r.x), X_STAR / np.sum(X_STAR), atol=1e-4)


def test_convenience_wrappers_are_the_variants() -> None:
    kw = dict(seed=3, options=opts(max_evals=500))
    for fn, v in ((hs, "hs"), (ihs, "ihs"), (nhs, "nhs")):
        a, b = fn(sphere, [(-1, 1)] * 3, **kw), harmony_search(sphere, [(-1, 1)] * 3, variant=v,
                                                                **kw)
        assert a.variant == v and np.array_equal(a.x, b.x) and a.nfev == b.nfev


# -- mechanics of Step 3 and the IHS schedule -------------------------------------------------


def _improvisations(variant: str, bounds, **kw) -> np.ndarray:
    """Harmonies improvised around a memory that never changes (func constant)."""
    k = len(bounds)
    seen: list[np.ndarray] = []

    def constant(x: np.ndarray) -> float:
        seen.append(x.copy())
        return 1.0  # never better than the worst: the memory stays as it was

    o = opts(max_iter=kw.pop("n", 2000), max_evals=None, **kw)
    harmony_search(constant, bounds, variant=variant, seed=19, options=o,
                   x0=np.zeros((o.hms, k)))
    return np.array(seen[o.hms:])  # the first hms calls score the initial memory


def test_memory_consideration_rate_is_hmcr() -> None:
    x = _improvisations("hs", [(-1, 1)] * 4, hmcr=0.95, par=0.0)
    assert x.shape == (2000, 4)
    from_memory = x == 0.0
    assert from_memory.mean() == pytest.approx(0.95, abs=0.01)  # binomial sd 0.0024


def test_random_selection_is_uniform_over_the_bounds() -> None:
    x = _improvisations("hs", [(-1, 3)] * 2, hmcr=0.0)
    assert np.all((x >= -1) & (x <= 3))
    assert stats.kstest(x.ravel(), stats.uniform(loc=-1, scale=4).cdf).pvalue > 1e-3


def test_pitch_adjustment_rate_and_absolute_bandwidth() -> None:
    x = _improvisations("hs", [(-1, 1)] * 4, hmcr=1.0, par=0.35, bw=0.05)
    moved = x != 0.0
    assert moved.mean() == pytest.approx(0.35, abs=0.03)
    assert np.max(np.abs(x)) <= 0.05
    assert np.max(np.abs(x)) > 0.049
    # the adjustment x +- rand() * bw is symmetric and uniform on [-bw, bw]
    assert stats.kstest(x[moved], stats.uniform(loc=-0.05, scale=0.1).cdf).pvalue > 1e-3


def test_relative_bandwidth_scales_with_the_range() -> None:
    x = _improvisations("hs", [(-1000, 1000)] * 3, hmcr=1.0, par=1.0, bw=0.01,
                        bw_mode="relative", n=500)
    assert 19.5 < np.max(np.abs(x)) <= 20.0  # 0.01 of a 2000-wide range
    x = _improvisations("hs", [(-1000, 1000)] * 3, hmcr=1.0, par=1.0, bw=0.01, n=500)
    assert 0.0095 < np.max(np.abs(x)) <= 0.01


@pytest.mark.parametrize(("low", "high"), [(0.0, 1.0), (-1.0, 0.0)])
def test_pitch_adjustment_is_clipped_into_the_bounds(low: float, high: float) -> None:
    # the memory sits on one bound (0): the half of the steps that leave the box is clipped
    x = _improvisations("hs", [(low, high)] * 3, hmcr=1.0, par=1.0, bw=0.5, n=500)
    assert np.all((x >= max(low, -0.5)) & (x <= min(high, 0.5)))
    assert np.mean(x == 0.0) == pytest.approx(0.5, abs=0.05)


@pytest.mark.parametrize("variant", ["ihs", "nhs"])  # nhs: no line search on a flat func
def test_ihs_bandwidth_falls_exponentially(variant: str) -> None:
    n, k = 2000, 4
    x = _improvisations(variant, [(-1, 1)] * k, n=n, hmcr=1.0, par_min=1.0, par_max=1.0,
                        bw_max=0.1, bw_min=1e-3)
    t = np.arange(n)
    bw = 0.1 * np.exp(np.log(1e-3 / 0.1) * t / n)  # Mahdavi et al. (2007)
    assert np.all(np.abs(x) <= bw[:, None] * (1 + 1e-12))
    for w in range(0, n, 100):  # the largest step of each window nearly reaches bw(t)
        assert np.max(np.abs(x[w:w + 100]) / bw[w:w + 100, None]) > 0.9


@pytest.mark.parametrize("variant", ["ihs", "nhs"])
def test_ihs_par_rises_linearly(variant: str) -> None:
    n, k = 2000, 4
    x = _improvisations(variant, [(-1, 1)] * k, n=n, hmcr=1.0, par_min=0.0, par_max=1.0,
                        bw_min=0.05, bw_max=0.05)
    rate = (x != 0.0).reshape(10, n // 10, k).mean(axis=(1, 2))
    expected = (np.arange(10) + 0.5) / 10  # PAR(t) = t / NI averaged over each tenth
    np.testing.assert_allclose(rate, expected, atol=0.06)


def test_nhs_without_a_line_search_improvises_as_ihs() -> None:
    kw = dict(n=600, hmcr=0.9, par_min=0.2, par_max=0.9, bw_max=0.2, bw_min=1e-3)
    a = _improvisations("ihs", [(-1, 1)] * 3, **dict(kw))
    b = _improvisations("nhs", [(-1, 1)] * 3, **dict(kw))
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=0)


# -- the NHS local search, traced by hand from the paper's pseudo-code ------------------------


def _one_line_search(boundary: float, **kw):
    """Memory {(2, 2), (1.5, 1.5)}, f = x1 + x2, feasible when x1 + x2 >= boundary."""
    calls = {"f": [], "g": []}

    def f(x):
        calls["f"].append(x.copy())
        return float(x.sum())

    def g(x):
        calls["g"].append(x.copy())
        return float(x.sum()) >= boundary

    o = opts(hms=2, max_iter=1, max_evals=None, hmcr=1.0, par_min=0.0, par_max=0.0, **kw)
    r = harmony_search(f, [(0, 2), (0, 2)], variant="nhs", options=o, seed=0, feasible=g,
                       x0=[[2.0, 2.0], [1.5, 1.5]])
    return r, calls


def test_nhs_line_search_hand_trace() -> None:
    r, calls = _one_line_search(1.0)
    # D = X_best - X_worst = (-0.5, -0.5). StepSize 1: X_best (known value, predicate only),
    # (1, 1) and (0.5, 0.5) accepted, (0, 0) infeasible; then StepSize 1/2 ... 1/1024 from
    # (0.5, 0.5): ten infeasible trials; X' = (0.5, 0.5) replaces X_worst.
    assert r.ncon == 4 + 10
    assert r.nfun == 2 + 2 + 1  # memory, the two accepted moves, one improvisation
    np.testing.assert_array_equal(calls["f"][2], [1.0, 1.0])
    np.testing.assert_array_equal(calls["f"][3], [0.5, 0.5])
    assert r.fun == 1.0
    np.testing.assert_array_equal(r.x, [0.5, 0.5])
    # the improvisation (HMCR 1, PAR 0) recombines the memory's values only
    assert set(r.memory.ravel()) <= {0.5, 1.5}


def test_nhs_line_search_ends_next_to_the_boundary() -> None:
    r, _ = _one_line_search(0.3)
    # Halving ends when a step of 2**-10 * D fails: X' is feasible and less than
    # 2**-10 * |sum(D)| = 2**-10 above the boundary.
    assert 0.3 <= r.fun < 0.3 + 2.0**-10
    assert r.x[0] == r.x[1]


def test_nhs_line_search_respects_its_evaluation_cap() -> None:
    r, _ = _one_line_search(0.3, ls_max_evals=3)
    assert r.nfev - 2 - 1 <= 3  # memory 2, improvisation 1


def test_nhs_line_search_feasibility_only_scores_the_end_point_once() -> None:
    r, calls = _one_line_search(1.0, ls_improve=False)
    assert r.nfun == 2 + 1 + 1  # memory, the end point, one improvisation
    np.testing.assert_array_equal(calls["f"][2], [0.5, 0.5])
    assert r.fun == 1.0


# -- stopping rules, budgets, callback, NaN -------------------------------------------------


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize(
    ("mode", "max_evals"),
    [(m, n) for m in ("penalty", "none") for n in (10, 11, 137, 1000)]
    + [("reject", n) for n in (20, 21, 137, 1000)],  # reject: the memory takes 2 * hms
)
def test_max_evals_is_respected_exactly(variant: str, mode: str, max_evals: int) -> None:
    f = Counter(penalised)
    g = Counter(feasible) if mode != "none" else None
    o = opts(max_evals=max_evals, constraint_mode="reject" if mode == "reject" else "penalty")
    r = harmony_search(f, BOX, variant=variant, seed=20, feasible=g, options=o)
    assert r.nfun == f.calls and r.ncon == (g.calls if g else 0)
    assert r.nfev == r.nfun + r.ncon
    # never over; under only by what one more step could not pay (2 calls at most)
    assert max_evals - 2 <= r.nfev <= max_evals
    assert r.status == Status.MAX_EVALS
    assert r.history.evaluations[-1] == r.nfev


@pytest.mark.parametrize("variant", VARIANTS)
def test_max_iter_counts_improvisations(variant: str) -> None:
    f = Counter(sphere)
    r = harmony_search(f, [(-1, 1)] * 3, variant=variant, seed=21,
                       options=opts(max_iter=250, max_evals=None))
    assert r.nit == 250 and r.status == Status.MAX_ITER
    assert r.nfev == f.calls
    if variant != "nhs":
        assert r.nfev == 10 + 250


def test_batch_func_scores_the_initial_memory_in_one_call() -> None:
    def one(x):
        return float(scaled_batch(x[None, :])[0])

    batch = Counter(scaled_batch)
    a = harmony_search(one, BOX, variant="ihs", seed=22, batch_func=batch,
                       options=opts(max_evals=300))
    b = harmony_search(one, BOX, variant="ihs", seed=22, options=opts(max_evals=300))
    assert batch.calls == 1 and batch.rows == 10
    assert a.nfev == b.nfev == 300
    np.testing.assert_array_equal(a.x, b.x)
    assert a.fun == b.fun


def test_nhs_batched_line_search_counts_every_row() -> None:
    f, batch = Counter(scaled), Counter(scaled_batch)
    r = harmony_search(f, BOX, variant="nhs", seed=23, batch_func=batch,
                       options=opts(max_evals=2000, ls_batch=8))
    assert batch.calls > 1  # the line search used it
    assert r.nfun == f.calls + batch.rows
    assert 2000 - 1 <= r.nfev <= 2000


@pytest.mark.parametrize("variant", VARIANTS)
def test_stop_below_stops_at_the_first_value_below(variant: str) -> None:
    r = harmony_search(sphere, [(-5, 5)] * 3, variant=variant, seed=24,
                       options=opts(stop_below=1e-3))
    assert r.status == Status.STOP_BELOW and r.success
    assert r.fun < 1e-3
    h = r.history
    # the last improvement is the first value below, and nothing was evaluated after it
    assert h.best[-2] == r.fun and h.evaluations[-2] == r.nfev
    assert h.best[-3] >= 1e-3
    assert r.nfev < 20_000


def test_step6_best_meets_worst() -> None:
    r = harmony_search(sphere, [(-5, 5)] * 3, variant="nhs", seed=25,
                       options=opts(conv_tol=1e-6, max_evals=100_000))
    assert r.status == Status.CONVERGED
    best, worst = r.memory[np.argmin(r.memory_fun)], r.memory[np.argmax(r.memory_fun)]
    assert np.max(np.abs(best - worst)) / 10.0 <= 1e-6
    assert r.nfev < 100_000


@pytest.mark.parametrize("variant", VARIANTS)
def test_callback_stop_iteration_ends_the_run(variant: str) -> None:
    seen = []

    def cb(res):
        seen.append((res.nit, res.fun, res.nfev))
        if len(seen) == 7:
            raise StopIteration

    r = harmony_search(sphere, [(-5, 5)] * 3, variant=variant, seed=26, callback=cb)
    assert r.status == Status.CALLBACK and r.nit == 7
    assert [s[0] for s in seen] == list(range(1, 8))
    assert all(b[1] <= a[1] for a, b in zip(seen, seen[1:], strict=False))
    assert r.fun == seen[-1][1]


@pytest.mark.parametrize("variant", VARIANTS)
def test_nan_is_the_worst_value(variant: str) -> None:
    def half_nan(x):
        return float("nan") if x[0] < 0 else sphere(x - 0.5)

    r = harmony_search(half_nan, [(-1, 1)] * 2, variant=variant, seed=27,
                       options=opts(max_evals=3000))
    assert r.success and np.isfinite(r.fun) and np.all(np.isfinite(r.x))
    assert r.x[0] >= 0 and r.fun < 1e-3
    assert not np.isnan(r.memory_fun).any() and not np.isnan(r.history.best).any()


@pytest.mark.parametrize("variant", VARIANTS)
def test_all_nan_fails_without_nan(variant: str) -> None:
    r = harmony_search(lambda x: float("nan"), [(-1, 1)] * 2, variant=variant, seed=28,
                       options=opts(max_evals=200), batch_func=lambda X: np.full(len(X), np.nan))
    assert not r.success and "no finite" in r.message
    assert r.fun == math.inf and np.all(np.isfinite(r.x))
    assert np.all(r.history.best == math.inf)


def test_x0_enters_the_memory() -> None:
    x_opt = np.array([0.3, -0.2])
    r = harmony_search(lambda x: sphere(x - x_opt), [(-1, 1)] * 2, variant="hs", seed=29,
                       x0=x_opt, options=opts(max_evals=50))
    assert r.fun == 0.0 and np.array_equal(r.x, x_opt)  # only the worst is ever replaced


# -- repeatability and history --------------------------------------------------------------


def _fingerprint(r):
    return (r.x.tobytes(), r.fun, r.nfev, r.nit, r.memory.tobytes(),
            r.history.evaluations.tobytes(), r.history.best.tobytes())


@pytest.mark.parametrize("variant", VARIANTS)
def test_same_seed_same_result_bit_for_bit(variant: str) -> None:
    run = lambda seed: harmony_search(penalised, BOX, variant=variant, seed=seed,  # noqa: E731
                                      feasible=feasible, options=opts(max_evals=3000))
    assert _fingerprint(run(5)) == _fingerprint(run(5))
    assert _fingerprint(run(np.random.default_rng(5))) == _fingerprint(run(5))
    others = {run(s).x.tobytes() for s in (6, 7, 8)}
    assert len(others) == 3 and run(5).x.tobytes() not in others


def test_history_is_monotone_and_ends_at_the_result(rng: np.random.Generator) -> None:
    r = harmony_search(rosenbrock, [(-2, 2)] * 2, variant="nhs", seed=rng,
                       options=opts(max_evals=5000))
    h = r.history
    assert isinstance(h, History) and len(h) >= 3
    assert np.all(np.diff(h.best) <= 0) and np.all(np.diff(h.best[:-1]) < 0)
    assert np.all(np.diff(h.evaluations) >= 0) and np.all(np.diff(h.wall_time) >= 0)
    assert h.evaluations[0] == 10  # the initial memory
    assert h.best[-1] == r.fun and h.evaluations[-1] == r.nfev
    assert not h.best.flags.writeable


def test_history_checks_lengths() -> None:
    with pytest.raises(PlanningError, match="one length"):
        History(np.arange(3), np.zeros(2), np.zeros(3))


# -- issue 14: the IHS schedule runs on improvisations; one evaluation per trial point -------


def test_ihs_schedule_values_at_given_improvisation_counts() -> None:
    from hstraj.optimize.harmony import ihs_schedule

    o = opts(par_min=0.2, par_max=0.9, bw_max=0.1, bw_min=1e-4, max_iter=1000)
    # Mahdavi et al. (2007), worked by hand: PAR linear, bw geometric between the ends.
    par, bw = ihs_schedule(o, [0, 250, 500, 1000, 2000])
    np.testing.assert_allclose(par, [0.2, 0.375, 0.55, 0.9, 0.9], rtol=1e-14)
    np.testing.assert_allclose(bw, [0.1, 0.1 * 1e-3**0.25, 1e-2 * 10**-0.5, 1e-4, 1e-4],
                               rtol=1e-12)
    # NI defaults to the improvisations max_evals pays for at one evaluation each.
    o = opts(par_min=0.0, par_max=1.0, max_iter=None, max_evals=1010)
    assert ihs_schedule(o, 500)[0] == pytest.approx(0.5, abs=1e-15)


def test_ihs_schedule_runs_on_improvisations_not_on_evaluations() -> None:
    # NHS on the linear problem: every iteration's line search spends evaluations between
    # the improvisations. The PAR and bw each improvisation used must follow t / NI with t
    # the improvisation count alone (an evaluation clock would run ahead of it).
    ni = 300
    o = opts(max_iter=ni, max_evals=None, par_min=0.1, par_max=0.9, bw_max=0.2, bw_min=2e-4)
    seen: list[tuple[int, int, float, float]] = []

    def record(state) -> None:
        seen.append((state.nit, state.nfev, state.par, state.bw))

    r = harmony_search(penalised, BOX, variant="nhs", seed=31, options=o, callback=record)
    assert r.nit == ni and r.status == Status.MAX_ITER
    nit, nfev, par, bw = (np.array(c) for c in zip(*seen, strict=True))
    np.testing.assert_array_equal(nit, np.arange(1, ni + 1))
    assert nfev[-1] > 2 * ni  # the line search really did spend evaluations
    t = nit - 1  # 0-based index of the improvisation just made
    np.testing.assert_allclose(par, 0.1 + 0.8 * t / ni, rtol=1e-13)
    np.testing.assert_allclose(bw, 0.2 * np.exp(np.log(1e-3) * t / ni), rtol=1e-13)
    assert par[-1] == pytest.approx(0.1 + 0.8 * (ni - 1) / ni)  # the schedule is complete


def test_max_evals_caps_a_run_whose_schedule_runs_on_improvisations() -> None:
    # Two budgets: NI drives the schedule, max_evals stops the run first here, with the
    # schedule where its improvisation count puts it (an evaluation clock would be at 1).
    o = opts(max_iter=5000, max_evals=800, par_min=0.0, par_max=1.0)
    last = {}
    r = harmony_search(penalised, BOX, variant="nhs", seed=32, options=o,
                       callback=lambda s: last.update(par=s.par, nit=s.nit))
    assert r.status == Status.MAX_EVALS and r.nit < 800 and r.nfev <= 800
    assert last["nit"] == r.nit
    assert last["par"] == pytest.approx((r.nit - 1) / 5000, rel=1e-12)


def _counting_line_search(boundary: float, ls_improve: bool):
    """The hand-traced line search, with feasibility read off a penalised value."""
    calls: list[np.ndarray] = []

    def f(x):
        calls.append(x.copy())
        s = float(x.sum())
        return s if s >= boundary else 100.0 + s  # feasible values < 100

    def never(x):  # must not be called: the value says it all
        raise AssertionError("feasible() called although feasible_below was given")

    o = opts(hms=2, max_iter=1, max_evals=None, hmcr=1.0, par_min=0.0, par_max=0.0,
             ls_improve=ls_improve)
    r = harmony_search(f, [(0, 2), (0, 2)], variant="nhs", options=o, seed=0,
                       feasible=never, feasible_below=100.0, x0=[[2.0, 2.0], [1.5, 1.5]])
    return r, calls


@pytest.mark.parametrize("ls_improve", [True, False])
def test_line_search_evaluates_each_trial_point_once(ls_improve: bool) -> None:
    r, calls = _counting_line_search(1.0, ls_improve)
    # Same trace as test_nhs_line_search_hand_trace: X_best (value known, no evaluation),
    # (1, 1) and (0.5, 0.5) accepted, (0, 0) infeasible, then ten halvings from (0.5, 0.5),
    # all infeasible: 3 + 10 trial points, each evaluated exactly once.
    trials = calls[2:-1]  # after the memory, before the one improvisation
    assert len(trials) == 13
    assert len({tuple(x) for x in trials}) == 13  # no point evaluated twice
    assert r.ncon == 0
    assert r.nfun == r.nfev == 2 + 13 + 1
    np.testing.assert_array_equal(trials[0], [1.0, 1.0])
    np.testing.assert_array_equal(trials[1], [0.5, 0.5])
    assert r.fun == 1.0
    np.testing.assert_array_equal(r.x, [0.5, 0.5])


def floored(x: np.ndarray) -> float:
    """Total 'time' if feasible (< 50 in BOX), else 100 or more: feasible iff < 100."""
    total = float(np.sum(x))
    return total if feasible(x) else 100.0 + total + 10.0 * (load(x) - 1.0)


def test_feasible_below_gives_the_same_search_as_the_predicate_in_fewer_evaluations() -> None:
    a = harmony_search(floored, BOX, variant="nhs", seed=33, feasible=feasible,
                       options=opts(max_iter=400, max_evals=None, ls_max_evals=10**6))
    b = harmony_search(floored, BOX, variant="nhs", seed=33, feasible_below=100.0,
                       options=opts(max_iter=400, max_evals=None, ls_max_evals=10**6))
    # The same decisions, bit for bit, ...
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.memory, b.memory)
    # ... for one evaluation per trial point instead of a predicate call (every trial, X_best
    # too) plus a func call (every feasible trial): b pays the memory, the improvisations and
    # one call per trial point except X_best (value known), a as much in predicate calls
    # alone, plus func on its feasible trial points.
    assert b.ncon == 0 and a.ncon > 0
    assert b.nfev == b.nfun <= 10 + 400 + a.ncon
    assert a.nfun > 10 + 400  # feasible trial points evaluated a second time
    assert b.nfev < a.nfev


def test_reject_mode_with_feasible_below_scores_each_harmony_once() -> None:
    f = Counter(floored)
    r = harmony_search(f, BOX, variant="hs", seed=34, feasible_below=100.0,
                       options=opts(max_evals=300, constraint_mode="reject"))
    assert r.nfev == f.calls == 300 and r.ncon == 0
    assert np.all(np.isinf(r.memory_fun) | (r.memory_fun < 50.0))
    assert feasible(r.x)


def test_feasible_below_must_be_a_number() -> None:
    with pytest.raises(PlanningError, match="feasible_below"):
        harmony_search(floored, BOX, feasible_below=float("nan"))
    with pytest.raises(PlanningError, match="feasible_below"):
        harmony_search(floored, BOX, feasible_below="high")  # type: ignore[arg-type]
