"""The driver's schedule (issue 16): a burn-in on fewer grains, and the convergence streak pooled.

Both are meant to reach the same fixed point sooner, never to move it: only iterations on all grains
at config.k count towards convergence and pooling, and the pooled iterations all passed (or follow)
the convergence test.  The fixed point is checked against the plain schedule at the same seed (the same
grains), within 4 noise floors as the other schedule tests (tests/test_solvers.py: the L1 of two
independent solutions' P_f is about 1.4 floors, so 4 leaves room for the pooled laws' correlation).
"""
from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from edwards_full import Scene, SolverConfig, solve
from edwards_full.fixedpoint import NonConvergenceWarning, l1_distance, pf_histogram
from edwards_full.solver import MIN_BURN_IN_GRAINS

N = 20_000
PLAIN = dict(method="full", n_grains=N, k=16, burn_in_k=0, burn_in_grains=1.0, pool_streak=False)


@pytest.fixture(scope="module")
def plain():
    return solve(Scene(), SolverConfig(**PLAIN), seed=11)


def _floor(sol):
    return float(sol.result.history["noise_floor"][sol.result.converged_at])


def test_burn_in_on_fewer_grains_keeps_the_fixed_point(plain):
    """burn_in_grains = 0.25: the first 5 000 grains until their residuals pass the test's bound, then
    all 20 000, for good; convergence only after more than ``lag`` iterations on all grains (the lag
    residual must not reach back into the noisier stage), the pooled sample of all grains at k.  A
    driver that converged or pooled on the burn-in's grains would give a (5000 n_avg)-grain sample or
    converge lag iterations earlier."""
    sol = solve(Scene(), SolverConfig(**{**PLAIN, "burn_in_grains": 0.25}), seed=11)
    assert sol.converged and plain.converged
    g = np.asarray(sol.result.history["grains"])
    assert g[0] == N // 4 and g[-1] == N
    first = int(np.argmax(g == N))
    assert np.all(g[first:] == N) and np.all(g[:first] == N // 4)  # one switch, for good
    assert sol.result.converged_at - first >= SolverConfig().lag
    assert sol.sample.n == N * SolverConfig().n_avg and sol.sample.k == 16
    assert np.all(np.asarray(plain.result.history["grains"]) == N)
    assert l1_distance(pf_histogram(sol.sample), pf_histogram(plain.sample)) < 4 * _floor(plain)


def test_burn_in_grains_has_a_floor_of_grains():
    """A fraction that would leave fewer than MIN_BURN_IN_GRAINS grains steps that many, where that is
    at most half of the grains; otherwise there is no burn-in stage."""
    for n, first in ((10_000, MIN_BURN_IN_GRAINS), (8000, 8000)):
        with pytest.warns(NonConvergenceWarning):  # three iterations: only the first is looked at
            sol = solve(Scene(), SolverConfig(**{**PLAIN, "n_grains": n, "burn_in_grains": 0.1, "max_iter": 3,
                                                 "min_iter": 1}), seed=2)
        assert sol.result.history["grains"][0] == first


def test_pool_streak_pools_the_streak_and_keeps_the_fixed_point(plain):
    """pool_streak: the n_stable streak iterations are pooled with n_avg - n_stable after them, so the run
    is n_stable iterations shorter than the plain one on the same trajectory (same seed: identical up to
    convergence, so the runs' last pooled iteration is the plain run's second), and the pooled iterations
    start at the streak: converged_at - 1 and converged_at, which the plain run does not pool."""
    sol = solve(Scene(), SolverConfig(**{**PLAIN, "pool_streak": True}), seed=11)
    cfg = SolverConfig()
    c = sol.result.converged_at
    assert c == plain.result.converged_at
    assert len(sol.result.history["residual"]) == c + 1 + cfg.n_avg - cfg.n_stable
    assert len(plain.result.history["residual"]) == c + 1 + cfg.n_avg
    assert len(sol.result.samples) == cfg.n_avg
    h = sol.result.history
    for i in range(c - cfg.n_stable + 1, c + 1):  # the pooled streak passed the test, plain iterations
        assert h["extrapolation"][i] == 0 and h["residual"][i] <= cfg.tol * h["noise_floor"][i]
    # the first pooled iterations are the streak's, the same the plain run computed but did not pool
    assert np.array_equal(sol.result.samples[-1].t, plain.result.samples[cfg.n_avg - cfg.n_stable - 1].t)
    assert l1_distance(pf_histogram(sol.sample), pf_histogram(plain.sample)) < 4 * _floor(plain)


def test_msa_burn_in_on_fewer_grains_keeps_the_fixed_point():
    """The MSTE's burn-in on the first 1/4 of the grains (its population of contacts shrinks to theirs
    and grows back): the same stages as the full solver's, and msa-1's P_f within 4 floors of the run
    on all grains throughout (same seed, same grains)."""
    cfg = dict(method="msa-1", n_grains=N)
    sol = solve(Scene(), SolverConfig(**cfg, burn_in_grains=0.25), seed=5)
    ref = solve(Scene(), SolverConfig(**cfg, burn_in_grains=1.0), seed=5)
    assert sol.converged and ref.converged
    g = np.asarray(sol.result.history["grains"])
    first = int(np.argmax(g == N))
    assert g[0] == N // 4 and first > 0 and np.all(g[first:] == N)
    assert sol.result.converged_at - first >= SolverConfig().lag
    assert sol.sample.n == N * SolverConfig().n_avg
    assert np.all(np.asarray(ref.result.history["grains"]) == N)
    assert l1_distance(pf_histogram(sol.sample), pf_histogram(ref.sample)) < 4 * _floor(ref)


def test_burn_in_grains_is_refused_outside_0_1():
    from edwards_full.config import ConfigError

    for bad in (0.0, 1.5, -0.1, True):
        with pytest.raises(ConfigError, match="burn_in_grains"):
            SolverConfig(burn_in_grains=bad)


@pytest.mark.parametrize("compiled", [True, False])
def test_a_step_on_the_first_grains_is_a_step_of_those_grains(compiled, monkeypatch):
    """FullSolver.set_grains(m): one step on the first m of n grains is the step of a solver built on
    those m grains alone (same law, same stream key: the candidates' counter streams are indexed by
    grain), on the compiled and the numpy path; and the two paths agree on it to rounding, as for
    all grains (tests/test_kernels.py).  A view that read the wrong rows (the grid rows, widths or
    trig of other grains) would differ at O(1)."""
    from edwards_full import _kernels
    from edwards_full.fabric import sample_fabric
    from edwards_full.full import FullSolver
    from edwards_full.statics import solve_grains

    n, m = 6000, 2500
    monkeypatch.setattr(_kernels, "ENABLED", False)  # the same statics for both (see test_kernels)
    st = solve_grains(sample_fabric(Scene().fabric, n, np.random.default_rng(3)))
    cfg = SolverConfig(method="full", n_grains=n, k=8)
    out = {}
    for enabled in ((True, False) if compiled else (False,)):
        if enabled and importlib.util.find_spec("numba") is None:
            pytest.skip("numba not installed")
        monkeypatch.setattr(_kernels, "ENABLED", enabled)
        rng = np.random.default_rng(4)
        whole = FullSolver(Scene(), cfg, st)
        state = whole.initial_state("exponential", rng)
        state, _, _ = whole.step(state, rng)  # a fitted mixture: the fused pass from here on
        whole.set_grains(m)
        part = FullSolver(Scene(), cfg.replace(n_grains=m), st.subset(slice(0, m)))
        a = whole.step(state, np.random.default_rng(9))
        b = part.step(state, np.random.default_rng(9))
        assert a[1].n == m
        for attr in ("s", "t", "weight"):
            np.testing.assert_allclose(getattr(a[1], attr), getattr(b[1], attr), rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(a[0].density.log_cond, b[0].density.log_cond, rtol=1e-12, atol=1e-12)
        whole.set_grains(n)  # and back to all of them
        assert whole.step(state, np.random.default_rng(9))[1].n == n
        out[enabled] = a
    if compiled:
        np.testing.assert_allclose(out[True][1].t, out[False][1].t, rtol=1e-12)
        np.testing.assert_allclose(out[True][0].density.log_cond, out[False][0].density.log_cond,
                                   rtol=1e-12, atol=1e-12)


def test_pf_histogram_of_the_pooled_parts_is_that_of_the_pool():
    """pf_histogram streams over the pooled iterations (sums per grain for <F>, arithmetic bins a block of
    contacts at a time); it must equal the histogram of every contact of the joined pool, F / <F> by
    np.histogram, to rounding, on uniform edges and (by np.histogram a block at a time) on others."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sol = solve(Scene(), SolverConfig(method="full", n_grains=1000, k=4, max_iter=12, min_iter=3, tol=3.0),
                    seed=2)
    parts = sol.result.pooled_parts()
    assert len(parts) == len(sol.result.samples) > 1
    F, _, w = sol.sample.contacts()
    for edges in (np.linspace(0.0, 8.0, 161), np.array([0.0, 0.3, 0.5, 1.0, 2.0, 4.0, 8.0])):
        want = np.histogram(F / np.average(F, weights=w), bins=edges, weights=w)[0] / (w.sum() * np.diff(edges))
        # the same sums in another order: jackknifed weights (some negative) cancel within a tail bin, so
        # rounding shows at up to 1e-10 relative there; a wrong <F> or bin moves values by 1e-3 or more
        np.testing.assert_allclose(pf_histogram(parts, edges), want, rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(pf_histogram(sol.sample, edges), want, rtol=1e-9, atol=1e-15)
