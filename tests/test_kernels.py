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
    # weights to 1e-11: the fused step's table is built from moments that agree to 1e-15, and the
    # jackknife's cancellation amplifies rounding (measured: at most 2.3e-12 relative, 2e-13 absolute);
    # a wrong grid row or a dropped term of q differs by orders of magnitude more
    for attr, rtol in (("s", 1e-12), ("t", 1e-12), ("weight", 1e-11)):
        np.testing.assert_allclose(getattr(a[1], attr), getattr(b[1], attr), rtol=rtol, atol=1e-15)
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


# -- the fused step's counter-based draws (no numba needed for the numpy half) -------------------------------
def test_counter_streams_are_uniform_and_independent():
    """Uniforms from the streams: KS against U(0, 1) at 10^5 draws (alpha 1e-3) and the lag-1 and
    neighbouring-stream correlations within 4 / sqrt(m) (their SE is 1 / sqrt(m)).  A hash that
    dropped the mixing (z = key + ctr golden alone) gives an arithmetic sequence: KS passes but
    the neighbouring streams' correlation is far out, so the test fails."""
    from scipy import stats

    from edwards_full.kernels import counter_uniform

    m = 100_000
    ctr = np.arange(m, dtype=np.uint64) * np.uint64(64)
    u = counter_uniform(12345, ctr)
    assert np.all((u > 0) & (u < 1))
    assert stats.kstest(u, "uniform").pvalue > 1e-3
    v = counter_uniform(12345, ctr + np.uint64(1))  # the next position of every stream
    for a, b in ((u[:-1], u[1:]), (u, v)):
        assert abs(np.corrcoef(a, b)[0, 1]) < 4 / np.sqrt(m)
    assert not np.array_equal(u, counter_uniform(12346, ctr))  # another key, other numbers


@pytest.mark.parametrize("a1", [1.3, 4.0])
def test_the_tabulated_mixture_is_the_mixture_and_its_density_is_exact(a1):
    """The fused step's law in u: its draws (numpy twin of the kernel's table read) against the
    mixture by KS at 10^5 (alpha 1e-3; 1024 segments follow the mixture to ~1e-4 in the cdf), its
    table density against the draws' histogram (every segment group of 1 % probability within
    4 SE), and the table's density against the mixture's pdf within 2 % over the body (the
    segments' curvature).  A table whose density was off by a factor (a wrong log m, say) fails
    the histogram check."""
    from scipy import stats

    from edwards_full.kernels import counter_uniform
    from edwards_full.proposals import tabulate_mixture

    a2, b1, b2, eps = 2.0, a1 / 1.5, 0.6, 0.15
    knots, logd, bt = tabulate_mixture(a1, b1, a2, b2, eps)
    m = knots.size
    mix = lambda x: (1 - eps) * stats.gamma(a1, scale=1 / b1).cdf(x) + eps * stats.gamma(a2, scale=1 / b2).cdf(x)
    base = np.arange(100_000, dtype=np.uint64) * np.uint64(4)
    y = counter_uniform(11, base + np.uint64(1)) * m
    seg = np.minimum(y.astype(np.intp), m - 1)
    body = seg < m - 1
    sb = np.where(body, seg, 0)
    u = knots[sb] + (y - sb) * (knots[sb + 1] - knots[sb])
    u[~body] = knots[-1] - np.log(counter_uniform(11, base[~body] + np.uint64(2))) / bt
    assert stats.kstest(u, mix).pvalue > 1e-3
    # the table's density integrates to its segments' probabilities: the draws' counts agree
    edges = knots[::10]
    counts = np.histogram(u, edges)[0] / u.size
    expect = np.array([np.sum(np.exp(logd[i:i + 10]) * np.diff(knots[i:i + 11])) for i in range(0, m - 10, 10)])
    assert np.all(np.abs(counts - expect[:counts.size]) < 4 * np.sqrt(expect[:counts.size] / u.size))
    mid = 0.5 * (knots[1:] + knots[:-1])
    pdf = (1 - eps) * stats.gamma(a1, scale=1 / b1).pdf(mid) + eps * stats.gamma(a2, scale=1 / b2).pdf(mid)
    core = slice(m // 20, m - m // 20)
    assert np.allclose(np.exp(logd[:-1])[core], pdf[core], rtol=0.02)


def test_fused_step_draws_match_compiled_bitwise_in_s(monkeypatch):
    """The compiled fused pass draws the same numbers as its numpy twin: s (a uniform times the
    width) to the bit, t to rounding; and a grain's draws do not depend on the chunk it is in."""
    from edwards_full import kernels
    from edwards_full.full import FullSolver

    rng = np.random.default_rng(5)
    st = solve_grains(sample_fabric(Fabric(), 3000, rng))
    solver = FullSolver(Scene(), SolverConfig(method="full", n_grains=3000, k=8), st)
    state = solver.initial_state("exponential", rng)
    state, _, _ = solver.step(state, rng)
    params = solver.proposal.fused_params(state)
    out = {}
    for enabled, chunk in ((True, 1024), (False, 1024), (False, 777)):
        monkeypatch.setattr(_kernels, "ENABLED", enabled)
        out[enabled, chunk] = kernels.fused_candidates(solver._grains, state.density, params, 99, 8, chunk,
                                                       False, 0.5, True)
    a, b, c = out[True, 1024], out[False, 1024], out[False, 777]
    assert np.array_equal(a[0], b[0]) and np.array_equal(b[0], c[0]) and np.array_equal(b[1], c[1])
    np.testing.assert_allclose(a[1], b[1], rtol=1e-13)
    np.testing.assert_allclose(a[2], b[2], rtol=1e-12, atol=1e-15)


def test_msa_pool_compiled_is_bitwise_numpy_and_method_2_shares_a_contact(monkeypatch):
    """The MSTE's pool: the compiled pass draws the numpy twin's numbers to the bit.  Method 1
    takes w_x and w_y from four independent contacts (correlation 0 within 4 / sqrt(m), its SE
    1 / sqrt(m)); method 2 shares one, whose X and Y grow together with its F (correlation about
    0.3 here): a pool that ignored ``shared`` fails one of the two."""
    from edwards_full import kernels

    rng = np.random.default_rng(8)
    F, th = rng.exponential(1.0, 40_000), rng.uniform(0, 2 * np.pi, 40_000)
    X, Y = np.abs(F * np.cos(th)), np.abs(F * np.sin(th))
    m = 200_000
    for shared in (False, True):
        monkeypatch.setattr(_kernels, "ENABLED", True)
        a = kernels.msa_pool(X, Y, m, 4242, shared)
        monkeypatch.setattr(_kernels, "ENABLED", False)
        b = kernels.msa_pool(X, Y, m, 4242, shared)
        assert all(np.array_equal(x, y) for x, y in zip(a, b))
        r = np.corrcoef(a[0], a[1])[0, 1]
        assert (r > 0.1) if shared else (abs(r) < 4 / np.sqrt(m))


# -- the coordination mix (method full-z) ------------------------------------------------------------------
def _one_z_step(scene, enabled, monkeypatch, n=4000, k=16):
    from edwards_full.zfull import ZFullSolver, draw_mix_grains

    grains = draw_mix_grains(scene, n, np.random.default_rng(5))  # numpy statics for both paths
    monkeypatch.setattr(_kernels, "ENABLED", enabled)
    rng = np.random.default_rng(6)
    solver = ZFullSolver(scene, SolverConfig(method="full-z", n_grains=n, k=k), grains)
    state = solver.initial_state("exponential", rng)
    state, _, _ = solver.step(state, rng)  # the second step: the fitted per-z proposal
    new, sample, diag = solver.step(state, rng)
    return new, sample, diag, _pf_and_halves(sample, residual_grid())


Z_SCENES = {
    "mix-1d": Scene(fabric=Fabric(kind="isotropic", exclusion=0.86), coordination={"3": .14, "4": .62, "5": .2, "6": .04}),
    # the reflect model and the tilt: the grid rows and the tilted proposal on both paths
    "mix-tilt": Scene(fabric=Fabric(kind="anisotropic", epsilon=0.3, quartered=False, exclusion=0.86),
                      stress=Stress(0.55, 0.45), coordination={"3": 0.2, "4": 0.6, "5": 0.2}),
}


@pytest.mark.parametrize("name", list(Z_SCENES))
def test_full_z_kernels_match_the_numpy_path(name, monkeypatch):
    """Pass 1 (log weights, loads) and pass 2 (the binned contacts) of full-z, compiled against numpy: the
    same random numbers and formulas, so the weights, the next density and the residual's halves agree to
    rounding (measured: 4e-15 absolute in the weights, 2e-14 in log P); a wrong grid row, a dropped
    (z - 3) log u or a contact in the wrong cell differ by orders of magnitude more."""
    a = _one_z_step(Z_SCENES[name], True, monkeypatch)
    b = _one_z_step(Z_SCENES[name], False, monkeypatch)
    np.testing.assert_allclose(a[1].u, b[1].u, rtol=1e-12)
    np.testing.assert_allclose(a[1].weight, b[1].weight, rtol=1e-11, atol=1e-14)
    np.testing.assert_allclose(a[0].density.log_cond, b[0].density.log_cond, rtol=1e-12, atol=1e-12)
    assert a[0].density.bandwidth == pytest.approx(b[0].density.bandwidth, rel=1e-12)
    for x, y in zip(a[3], b[3]):
        np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12)
    for key in ("ess", "ess_min", "growth", "lambda_x", "lambda_y"):
        if key in b[2]:
            assert a[2][key] == pytest.approx(b[2][key], rel=1e-10, abs=1e-14)
    for z, m in b[0].u_moments.items():
        assert a[0].u_moments[z] == pytest.approx(m, rel=1e-12)


def _contact_sample(n=3000, k=8, seed=4):
    from edwards_full.population import GrainSample

    rng = np.random.default_rng(seed)
    st = solve_grains(sample_fabric(Scene().fabric, n, rng))
    s = st.s_lo[:, None] + rng.random((n, k)) * (st.s_hi - st.s_lo)[:, None]
    w = rng.gamma(0.7, size=(n, k))
    return GrainSample(st, s, rng.exponential(size=(n, k)), w / w.sum(axis=1, keepdims=True))


@pytest.mark.parametrize("quantity", ["F", "Fx"])
def test_contact_histogram_compiled_matches_numpy_and_np_histogram(quantity, monkeypatch):
    from edwards_full import kernels

    g = _contact_sample()
    out = {}
    for enabled in (True, False):
        monkeypatch.setattr(_kernels, "ENABLED", enabled)
        out[enabled] = kernels.contact_histogram(g, 40, 10.0, 500, quantity)
    np.testing.assert_allclose(out[True][0], out[False][0], rtol=1e-12, atol=1e-15)
    assert out[True][1:] == pytest.approx(out[False][1:], rel=1e-12)
    # against the contacts themselves: np.histogram of q/<q> (the last column: the mass beyond 4)
    F, th, w = g.contacts()
    q = F if quantity == "F" else np.abs(F * np.cos(th))
    mean = np.average(q, weights=w)
    assert out[True][1] == pytest.approx(mean, rel=1e-12)
    ref, _ = np.histogram(q / mean, bins=np.linspace(0.0, 4.0, 41), weights=w)
    np.testing.assert_allclose(out[True][0][:40], ref, rtol=1e-9, atol=1e-12)
    assert out[True][0][40] == pytest.approx(w[q / mean >= 4.0].sum(), rel=1e-9)
    assert out[True][2] == pytest.approx(w.sum(), rel=1e-12)
    assert out[True][3] == pytest.approx(np.sum(w * w), rel=1e-12)


def test_uniform_histogram_compiled_matches_numpy_and_np_histogram(monkeypatch):
    from edwards_full import kernels

    rng = np.random.default_rng(6)
    x = np.concatenate([rng.exponential(size=20_000), [-0.5, 3.0, 7.5, np.nan]])  # 3.0: the right edge
    w = rng.random(x.size)
    out = {}
    for enabled in (True, False):
        monkeypatch.setattr(_kernels, "ENABLED", enabled)
        out[enabled] = (kernels.uniform_histogram(x, w, 0.0, 3.0, 30, 1.0, 4096),
                        kernels.uniform_histogram(x, None, 0.0, 3.0, 30, 1.0, 4096))
    ref_w, _ = np.histogram(x[np.isfinite(x)], bins=np.linspace(0.0, 3.0, 31), weights=w[np.isfinite(x)])
    ref_c, _ = np.histogram(x[np.isfinite(x)], bins=np.linspace(0.0, 3.0, 31))
    for enabled in (True, False):
        np.testing.assert_allclose(out[enabled][0], ref_w, rtol=1e-12)
        np.testing.assert_array_equal(out[enabled][1], ref_c)


def test_thinning_compiled_is_numpy_and_systematic(monkeypatch):
    from edwards_full import kernels

    rng = np.random.default_rng(7)
    W = rng.gamma(0.5, size=(4000, 32))
    W[::7, 3:9] = 0.0
    W[5] = 0.0                      # no positive weight: uniform
    W[10, :4] = -0.01               # negative jackknife weights: clipped
    u = rng.random(W.shape[0])
    out = {}
    for enabled in (True, False):
        monkeypatch.setattr(_kernels, "ENABLED", enabled)
        out[enabled] = kernels.thin_columns(W, 8, u, 1000)
    np.testing.assert_array_equal(out[True], out[False])
    j = out[True]
    assert np.all(np.diff(j, axis=1) >= 0) and j.min() >= 0 and j.max() <= 31
    # systematic: each column is drawn floor or ceil of m w_j times; the uniform row spreads evenly
    w = np.clip(W, 0.0, None)
    w[5] = 1.0
    expected = 8 * w / w.sum(axis=1, keepdims=True)
    counts = np.stack([np.bincount(r, minlength=32) for r in j])
    assert np.all(counts >= np.floor(expected - 1e-9)) and np.all(counts <= np.ceil(expected + 1e-9))
    assert np.all(counts[10, :4] == 0)


@pytest.mark.parametrize("tail", [False, True])
def test_sort_order_is_argsorts_with_and_without_a_runaway_tail(tail, monkeypatch):
    """The bucket pass sorts as argsort does; a far outlier crowds every value into a few buckets, where
    it must hand over to argsort (its insertion sorts would be quadratic) and still sort; ties must not."""
    from edwards_full import kernels

    monkeypatch.setattr(_kernels, "ENABLED", True)
    x = np.random.default_rng(8).exponential(size=50_000)
    if tail:
        x[17] = 1e9
    order = kernels.sort_order(x, float(x.min()), float(x.max()))
    np.testing.assert_array_equal(order, np.argsort(x))
    count = np.empty(x.size + 1, dtype=np.int64)
    assert _kernels.sort_order(x, float(x.min()), float(x.max()), np.empty(x.size, dtype=np.intp), count,
                               kernels.SORT_MAX_SHIFTS * x.size) is (not tail)
    # ties cost the insertion sorts nothing: 1000 copies of each of 50 values still take the bucket pass
    ties = np.repeat(np.random.default_rng(9).random(50), 1000)
    assert _kernels.sort_order(ties, float(ties.min()), float(ties.max()), np.empty(ties.size, dtype=np.intp),
                               np.empty(ties.size + 1, dtype=np.int64), kernels.SORT_MAX_SHIFTS * ties.size)
    np.testing.assert_array_equal(ties[kernels.sort_order(ties, float(ties.min()), float(ties.max()))],
                                  np.sort(ties))


def test_load_histogram_compiled_matches_numpy_and_the_rotated_loads(monkeypatch):
    """P_w's bins: the loads t (C + s D) / 2 binned as they are made, on both paths, equal np.histogram of
    observables.rotated_loads (the forces summed over the contacts on each axis)."""
    from edwards_full import kernels
    from edwards_full.observables import _axis_sums, rotated_loads

    g = _contact_sample()
    phi = np.pi / 6
    Cx, Dx, Cy, Dy = _axis_sums(g, phi)
    wx, wy = rotated_loads(g, phi)
    edges = np.linspace(0.0, 5.0, 51)
    for C, D, w in ((Cx, Dx, wx), (Cy, Dy, wy)):
        scale = float(np.average(w, weights=g.weight))
        out = {}
        for enabled in (True, False):
            monkeypatch.setattr(_kernels, "ENABLED", enabled)
            out[enabled] = kernels.load_histogram(g.s, g.t, g.weight, C, D, scale, 0.0, 5.0, 50, 700)
        ref, _ = np.histogram(w / scale, bins=edges, weights=g.weight)
        np.testing.assert_allclose(out[True], out[False], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(out[True], ref, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("side", ["left", "right"])
def test_sorted_search_is_searchsorted(side, monkeypatch):
    """The MSTE's interval bounds by one merge pass: numpy's indices exactly, ties (a query equal to pool
    values: left and right differ), queries outside the pool and NaN included."""
    from edwards_full import kernels

    rng = np.random.default_rng(10)
    a = np.sort(np.round(rng.uniform(-1.0, 1.0, 5000), 3))   # rounded: many equal values
    v = np.concatenate([np.round(rng.uniform(-1.2, 1.2, 3000), 3), [np.nan, -5.0, 5.0]])
    order = np.argsort(v)
    expect = np.searchsorted(a, v, side=side)
    for enabled in (True, False):
        monkeypatch.setattr(_kernels, "ENABLED", enabled)
        np.testing.assert_array_equal(kernels.sorted_search(a, v[order], order, side), expect)
