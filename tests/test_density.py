"""The density module on analytic laws, with fixed seeds.

Tolerances at F = 0.  The default estimate there is the local-linear
boundary kernel applied to the histogram: f(0) = sum_j K_j H_j, so for a
known law its expectation is exactly sum_j K_j p_j / dx (p_j the bin
probabilities) and its variance sum_j K_j^2 p_j / (n_eff dx^2).  Every check
allows 4 of those standard deviations around that exact expectation, and
separately bounds the expectation's own distance from the true f(0) (the
O(h^2) bias).  The reflection estimator (``boundary="reflect"``), checked
the same way, has the O(h) bias the linear one removes.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import special, stats

from edwards_full.density import GridSpec, _local_linear_kernel, estimate_density, kish_ess
from edwards_full.scene import Symmetry

SEED = 777
ISO = Symmetry("isotropic")


def _p0(est) -> float:
    """The estimate's density of the data at F = 0 (first bin centre)."""
    return float(np.exp(est.log_pdf(np.array([0.0]), np.array([0.0])))[0])


def _expected_p0(est, cdf, n_eff):
    """Exact mean and sd of the boundary estimate at the first bin centre, in data units."""
    dx = est.dx * est.scale
    edges = est.x_edges * est.scale
    p = np.diff(cdf(edges))
    K = _local_linear_kernel(1, est.x_edges.size - 1, dx, est.bandwidth[0] * est.scale)[0]
    mean = float(K @ p / dx)
    sd = float(np.sqrt(np.sum(K * K * p) / n_eff) / dx)
    return mean, sd


def test_exponential_density_at_zero_is_not_halved():
    """e^-x, n = 10^5: the estimate at 0 sits on its exact expectation, which is within O(h^2) of 1."""
    n = 100_000
    x = np.random.default_rng(SEED).exponential(1.0, n)
    est = estimate_density(x, None, None, ISO)
    mean, sd = _expected_p0(est, stats.expon.cdf, n)
    assert abs(_p0(est) - mean) < 4 * sd
    h = est.bandwidth[0] * est.scale
    assert abs(mean - math.exp(-0.5 * est.dx * est.scale)) < 2 * h * h  # O(h^2): f''(0) = 1
    # the reflection estimator is biased by about -0.8 h (f'(0) = -1), a plain KDE halves it
    refl = estimate_density(x, None, None, ISO, grid=GridSpec(boundary="reflect"))
    assert abs(_p0(refl) - 1.0) > 0.5 * h
    assert _p0(est) > 0.9


def test_weighted_exponential_uses_kish_ess():
    """Importance sample: x ~ U(0, 12), weights e^-x; the spread uses n_eff, not n."""
    rng = np.random.default_rng(SEED)
    x = rng.uniform(0.0, 12.0, 200_000)
    w = np.exp(-x)
    est = estimate_density(x, None, w, ISO)
    n_eff = kish_ess(w)
    assert est.n_eff == pytest.approx(n_eff)
    assert n_eff < 0.3 * x.size
    # weighted: the variance of each bin is sum w^2 / (sum w)^2 * p / dx^2-like; the Kish n_eff is its scale
    mean, sd = _expected_p0(est, lambda v: stats.expon.cdf(np.minimum(v, 12.0)) / stats.expon.cdf(12.0), n_eff)
    assert abs(_p0(est) - mean) < 4 * sd


def test_half_normal_density_at_zero():
    """Half-normal: f(0) = sqrt(2/pi), f'(0) = 0."""
    n = 100_000
    x = np.abs(np.random.default_rng(SEED).normal(0.0, 1.0, n))
    est = estimate_density(x, None, None, ISO)
    mean, sd = _expected_p0(est, stats.halfnorm.cdf, n)
    assert abs(_p0(est) - mean) < 4 * sd
    assert abs(mean - math.sqrt(2 / math.pi)) < 2 * (est.bandwidth[0] * est.scale) ** 2


def test_density_integrates_to_one_and_conditions_per_row():
    rng = np.random.default_rng(SEED)
    th = rng.uniform(0, np.pi / 4, 50_000)
    F = rng.exponential(1.0 + th, th.size)  # scale depends on angle
    est = estimate_density(F, th, None, Symmetry("quarter-mirror"))
    rows = np.exp(est.log_cond).sum(axis=1) * est.dx
    assert np.allclose(rows, 1.0, atol=1e-9)  # renormalised after the tail continuation
    assert est.joint.sum() * est.dx * (est.theta_edges[1]) == pytest.approx(1.0, abs=2e-3)
    # the conditional mean follows the angle: rows near pi/4 are wider
    means = (np.exp(est.log_cond) * est.x_centers).sum(axis=1) * est.dx
    assert means[-1] > means[0] * 1.3


def test_von_mises_angle_shows_no_seam_at_zero():
    """Full circle: a von Mises law centred at 0.4 rad, estimated with wrapping.

    The two bins beside theta = 0 = 2 pi must agree with each other and with the
    analytic density there (smoothing bias of the angle kernel about
    h^2 f''/2 < 3 %, noise about 2 % per bin at 4 sigma); reflection instead of
    wrapping breaks the continuity and fails.
    """
    rng = np.random.default_rng(SEED)
    kappa, mu = 2.0, 0.4
    th = np.mod(rng.vonmises(mu, kappa, 200_000), 2 * np.pi)
    F = rng.exponential(1.0, th.size)
    full = Symmetry("full")
    grid = GridSpec(n_theta=64)
    est = estimate_density(F, th, None, full, grid=grid)
    marg = est.joint.sum(axis=1) * est.dx
    analytic = np.exp(kappa * np.cos(est.theta_centers - mu)) / (2 * np.pi * special.i0(kappa))
    assert abs(marg[0] - marg[-1]) / analytic[[0, -1]].mean() < abs(analytic[0] - analytic[-1]) / analytic[
        [0, -1]].mean() + 0.05
    assert np.max(np.abs(marg / analytic - 1)) < 0.08

    # the wrong boundary: estimate on "reflect" semantics over the same domain
    class NoWrap(Symmetry):
        @property
        def periodic(self):
            return False

    bad = estimate_density(F, th, None, NoWrap("full"), grid=grid).joint.sum(axis=1) * est.dx
    assert np.max(np.abs(bad / analytic - 1)) > 0.08


def test_fast_and_exact_paths_agree():
    """Binned-and-filtered against scikit-learn KernelDensity on the same bandwidths.

    They differ by the binning only: assigning a contact to its bin centre
    adds a smoothing of variance (bin)^2/12, with bins of 1/40 of the mean in
    F and pi/256 in theta against bandwidths about 4x wider, a relative
    difference of order (1/4)^2/12 * (curvature) < 2 % RMS where the density
    exceeds 5 % of its peak.  2000 contacts (scikit-learn's exact sums cost O(n x 20 480 grid
    points): 6 s against 11 s at 4000): the bandwidths grow by 11 % (n^(-1/6)), the binning's share
    shrinks; measured RMS 0.56 % (0.57 % at 4000), 1-D maximum 0.83 % (0.85 %).
    """
    rng = np.random.default_rng(SEED)
    th = rng.uniform(0, np.pi / 4, 2000)
    F = rng.gamma(2.0, 0.5, th.size)
    w = rng.uniform(0.5, 1.5, th.size)
    grid = GridSpec(x_max=8.0, n_x=320, n_theta=64, boundary="reflect")  # sklearn reflects
    sym = Symmetry("quarter-mirror")
    fast = estimate_density(F, th, w, sym, grid=grid)
    exact = estimate_density(F, th, w, sym, grid=grid, path="exact")
    assert fast.bandwidth == exact.bandwidth
    big = exact.joint > 0.05 * exact.joint.max()
    rel = fast.joint[big] / exact.joint[big] - 1
    assert math.sqrt(np.mean(rel ** 2)) < 0.02
    one = estimate_density(F, None, w, ISO, grid=grid)
    one_x = estimate_density(F, None, w, ISO, grid=grid, path="exact")
    big = one_x.joint > 0.05 * one_x.joint.max()
    assert np.max(np.abs(one.joint[big] / one_x.joint[big] - 1)) < 0.02


def test_far_tail_is_continued_not_truncated():
    """Beyond the last well-sampled point the log density falls linearly at the fitted rate.

    For e^-x (n = 10^5) the fitted rate is 1 within 10 % (the fit window is
    4 units long with about 10^3 samples); a truncated tail (log p = -690)
    would make every candidate reaching it weightless.
    """
    x = np.random.default_rng(SEED).exponential(1.0, 100_000)
    est = estimate_density(x, None, None, ISO)
    assert est.x_tail < 14.0
    assert abs(est.tail_slope - 1.0) < 0.1
    far = np.array([20.0, 30.0, 60.0])
    lp = est.log_pdf(far * est.scale, np.zeros(3))
    assert np.all(np.isfinite(lp))
    assert np.allclose(np.diff(lp) / np.diff(far), -est.tail_slope, rtol=1e-6)
    # continuous at the grid's end
    xe = est.x_centers[-1]
    left = est.log_pdf(np.array([xe - 1e-6]) * est.scale, np.zeros(1))
    right = est.log_pdf(np.array([xe + 1e-6]) * est.scale, np.zeros(1))
    assert abs(left - right)[0] < 1e-4


def test_sampling_the_estimate_reproduces_it():
    """Inverse-CDF draws from the gridded law: KS against the grid CDF below 1.63/sqrt(n)."""
    rng = np.random.default_rng(SEED)
    x = rng.gamma(2.0, 1.0, 100_000)
    est = estimate_density(x, None, None, ISO)
    draws = est.sample(np.zeros(20_000, dtype=int), rng) / est.scale
    p = np.exp(est.log_cond[0]) * est.dx
    cdf = np.concatenate([[0], np.cumsum(p)]) / p.sum()
    model = lambda v: np.interp(v, est.x_edges, cdf)
    assert stats.kstest(draws, model).statistic < 1.63 / math.sqrt(draws.size)


def test_bad_inputs_are_refused():
    with pytest.raises(FloatingPointError, match="non-finite"):
        estimate_density(np.array([1.0, np.nan]), None, None, ISO)
    with pytest.raises(FloatingPointError, match="zero"):
        estimate_density(np.array([1.0, 2.0]), None, np.zeros(2), ISO)
    with pytest.raises(ValueError, match="path"):
        estimate_density(np.array([1.0, 2.0]), None, None, ISO, path="fft")


def test_uniform_histograms_equal_numpys():
    """density.uniform_histogram / uniform_histogram_2d bin by arithmetic what np.histogram / histogram2d bin
    by search: equal sums (to the order of addition), the right edge in the last bin, outside values and
    NaN dropped, and non-uniform edges refused (a bin off by one moves a count by a whole weight)."""
    from edwards_full.density import uniform_histogram, uniform_histogram_2d

    rng = np.random.default_rng(21)
    x = np.concatenate([rng.normal(1.0, 1.0, 30_000), [3.0, -1.0, 9.0, np.nan]])  # 3.0: the right edge
    y = np.concatenate([rng.exponential(size=30_000), [0.5, 0.5, 0.5, 0.5]])
    w = rng.random(x.size)
    ok = np.isfinite(x)
    ex, ey = np.linspace(-1.0, 3.0, 41), np.linspace(0.0, 4.0, 21)
    np.testing.assert_allclose(uniform_histogram(x, w, ex), np.histogram(x[ok], ex, weights=w[ok])[0], rtol=1e-12)
    np.testing.assert_array_equal(uniform_histogram(x, None, ex), np.histogram(x[ok], ex)[0])
    np.testing.assert_allclose(uniform_histogram(2.0 * x, w, ex, scale=2.0),
                               np.histogram(x[ok], ex, weights=w[ok])[0], rtol=1e-12)
    H, _, _ = np.histogram2d(x[ok], y[ok], bins=[ex, ey], weights=w[ok])
    np.testing.assert_allclose(uniform_histogram_2d(x, y, w, ex, ey), H, rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match="uniform"):
        uniform_histogram(x, w, np.array([0.0, 1.0, 3.0]))
