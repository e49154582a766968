"""The driver's schedule (issue 16): a burn-in on fewer grains, and the convergence streak pooled.

Both are meant to reach the same fixed point sooner, never to move it: only iterations on all grains
at config.k count towards convergence and pooling, and the pooled iterations all passed (or follow)
the convergence test.  The fixed point is checked against the plain schedule at the same seed (the same
grains), within 4 noise floors as the other schedule tests (tests/test_solvers.py: the L1 of two
independent solutions' P_f is about 1.4 floors, so 4 leaves room for the pooled laws' correlation).
"""
from __future__ import annotations

import numpy as np
import pytest

from edwards_full import Scene, SolverConfig, solve
from edwards_full.fixedpoint import NonConvergenceWarning, l1_distance, pf_histogram
from edwards_full.full import MIN_BURN_IN_GRAINS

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


def test_burn_in_grains_is_refused_outside_0_1():
    from edwards_full.config import ConfigError

    for bad in (0.0, 1.5, -0.1, True):
        with pytest.raises(ConfigError, match="burn_in_grains"):
            SolverConfig(burn_in_grains=bad)
