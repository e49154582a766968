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
    # the same statics for both paths (the compiled statics agree only to cond(A) x rounding,
    # tested on their own below); the solver's kernels are what is compared here
    monkeypatch.setattr(_kernels, "ENABLED", False)
    rng = np.random.default_rng(3)
    st = solve_grains(sample_fabric(scene.fabric, n, rng))
    monkeypatch.setattr(_kernels, "ENABLED", enabled)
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



FABRICS = {"quartered": Fabric(), "isotropic": Fabric(kind="isotropic"),
           "anisotropic": Fabric(kind="anisotropic", epsilon=0.3)}


@pytest.mark.parametrize("name", sorted(FABRICS))
def test_compiled_statics_match_numpy(name, monkeypatch):
    """Pivoted elimination per grain against numpy's LAPACK solve: forces agree to cond(A) x eps
    (relative to the grain's largest coefficient), the stable interval to rounding, stability exactly.
    A kernel with a wrong hemisphere, sign or load column is off by O(1)."""
    from edwards_full.statics import hemisphere_matrix

    fabric = FABRICS[name]
    theta = sample_fabric(fabric, 20_000, np.random.default_rng(11))
    monkeypatch.setattr(_kernels, "ENABLED", True)
    a = solve_grains(theta)
    monkeypatch.setattr(_kernels, "ENABLED", False)
    b = solve_grains(theta)
    cond = np.linalg.cond(hemisphere_matrix(theta))
    for x, y in ((a.c, b.c), (a.d, b.d)):
        rel = np.max(np.abs(x - y), axis=1) / np.max(np.abs(y), axis=1)
        assert np.all(rel <= 50 * cond * np.finfo(float).eps)
    np.testing.assert_allclose(a.s_lo, b.s_lo, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.s_hi, b.s_hi, rtol=0, atol=1e-9)
    assert np.array_equal(a.stable, b.stable)


@pytest.mark.parametrize("enabled", [True, False])
def test_a_singular_grain_is_unstable_on_both_paths(monkeypatch, enabled):
    """A grain whose four contacts all lie in the right half has no left-hemisphere row: singular.
    Compiled or numpy, it comes out unstable with c = d = 0 (no silent NaN forces, no LinAlgError for
    the whole call), and the other grain solves as it does alone."""
    theta = np.array([[0.1, 0.5, 5.9, 6.0], [0.3, 1.9, 3.5, 5.0]])
    monkeypatch.setattr(_kernels, "ENABLED", enabled)
    st = solve_grains(theta)
    alone = solve_grains(theta[1:])
    assert st.stable.tolist() == [False, True]
    assert np.all(st.c[0] == 0) and np.all(st.d[0] == 0)
    assert np.array_equal(st.c[1], alone.c[0]) and st.s_hi[1] == alone.s_hi[0]


@pytest.mark.parametrize("level", ["reflect", "quarter-mirror"])
def test_compiled_angle_reduction_is_bitwise_numpy(level, monkeypatch):
    from edwards_full.scene import Symmetry

    theta = np.random.default_rng(2).uniform(-10, 10, (5000, 4))
    theta[:8] = np.arange(8)[:, None] * (np.pi / 4)  # quadrant boundaries
    inputs = (theta, np.asfortranarray(theta), theta[:, ::2], theta.T)  # any memory layout
    monkeypatch.setattr(_kernels, "ENABLED", True)
    got = [Symmetry(level).reduce(x) for x in inputs]
    monkeypatch.setattr(_kernels, "ENABLED", False)
    for x, a in zip(inputs, got):
        assert np.array_equal(a, Symmetry(level).reduce(x))


def test_compiled_quartered_fabric_is_bitwise_numpy(monkeypatch):
    """Same draws, same accepted grains in the same order."""
    draws = {}
    for enabled in (True, False):
        monkeypatch.setattr(_kernels, "ENABLED", enabled)
        draws[enabled] = sample_fabric(Fabric(), 20_000, np.random.default_rng(4))
    assert np.array_equal(draws[True], draws[False])
