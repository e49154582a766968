"""The compiled kernels (numba, optional) against the numpy reference path.

Both paths draw the same random numbers in the same order and evaluate the
same formulas, so one iteration must agree to rounding (relative 1e-12; the
sums differ only in the order of addition).  A kernel that reads a wrong
grid row, drops a term of the proposal density or bins into a wrong cell
differs by orders of magnitude more.
"""
from __future__ import annotations

import numpy as np
import pytest

from edwards_full import Scene, SolverConfig, Stress, _kernels
from edwards_full.fabric import sample_fabric
from edwards_full.fixedpoint import _pf_and_halves, residual_grid
from edwards_full.full import FullSolver
from edwards_full.scene import Fabric
from edwards_full.statics import solve_grains

numba = pytest.importorskip("numba")

SCENES = {
    "quartered": Scene(),
    "isotropic-1d": Scene(fabric=Fabric(kind="isotropic")),
    "anisotropic-stress": Scene(stress=Stress(w_x=0.55, w_y=0.45)),  # tilt: numpy pass 1, compiled rest
}


def _one_step(scene, enabled, monkeypatch, n=6000, k=16, stratify=False):
    monkeypatch.setattr(_kernels, "ENABLED", enabled)
    rng = np.random.default_rng(3)
    st = solve_grains(sample_fabric(scene.fabric, n, rng))
    solver = FullSolver(scene, SolverConfig(method="full", n_grains=n, k=k, stratify=stratify), st)
    state = solver.initial_state("exponential", rng)
    state, _, _ = solver.step(state, rng)  # the second step uses the fitted mixture (the fused pass 1)
    new, sample, diag = solver.step(state, rng)
    return new, sample, diag, _pf_and_halves(sample, residual_grid())


@pytest.mark.parametrize("name,stratify", [(name, False) for name in SCENES] + [("quartered", True)])
def test_kernels_match_the_numpy_path(name, stratify, monkeypatch):
    a = _one_step(SCENES[name], True, monkeypatch, stratify=stratify)
    b = _one_step(SCENES[name], False, monkeypatch, stratify=stratify)
    for attr in ("s", "t", "weight"):
        np.testing.assert_allclose(getattr(a[1], attr), getattr(b[1], attr), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(a[0].density.log_cond, b[0].density.log_cond, rtol=1e-12, atol=1e-12)
    assert a[0].density.tail_slope == pytest.approx(b[0].density.tail_slope, rel=1e-12)
    for x, y in zip(a[3], b[3]):
        np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12)
    for key in ("ess", "ess_min", "ess_global", "growth"):
        if key in b[2]:
            assert a[2][key] == pytest.approx(b[2][key], rel=1e-12)
    assert (a[0].u_mean, a[0].u_var) == pytest.approx((b[0].u_mean, b[0].u_var), rel=1e-12)


def test_kernels_do_not_depend_on_the_thread_count(monkeypatch):
    """Block sums in a fixed order: one thread and all threads give the same bits."""
    n_threads = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        a = _one_step(Scene(), True, monkeypatch)
    finally:
        numba.set_num_threads(n_threads)
    b = _one_step(Scene(), True, monkeypatch)
    assert np.array_equal(a[1].weight, b[1].weight)
    assert np.array_equal(a[0].density.log_cond, b[0].density.log_cond)
    assert all(np.array_equal(x, y) for x, y in zip(a[3], b[3]))

