"""Tests of edwards_full.observables: transforms, densities, statics identity, fits.

Tolerances: deterministic quadratures are held to their own accuracy; every
Monte Carlo check allows 4 standard errors of the estimator (stated beside
it), plus any deterministic bias, bounded in the comment.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate, ndimage, special

from edwards_full import observables as ob
from edwards_full.fabric import sample_fabric
from edwards_full.population import GrainSample
from edwards_full.scene import Fabric
from edwards_full.statics import psi_bar, solve_grains

SEED = 20040511
PAPER_CHICAGO = (3.28, 0.85, 1.56, 1.56)


# ----------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------

def _sample_from_pdf(pdf, hi, n, rng, lo=0.0, m=200_001):
    """Inverse-CDF draws from a density on [lo, hi] (geometric grid near lo for singular laws)."""
    x = np.unique(np.concatenate([lo + np.geomspace(1e-12, 1e-2, 2000), np.linspace(lo, hi, m)]))
    with np.errstate(divide="ignore", invalid="ignore"):
        p = np.nan_to_num(pdf(x), nan=0.0, posinf=0.0)
    cdf = np.concatenate([[0.0], np.cumsum(0.5 * (p[1:] + p[:-1]) * np.diff(x))])
    cdf /= cdf[-1]
    return np.interp(rng.random(n), cdf, x)


def _density_hist(x, edges):
    h, _ = np.histogram(x, bins=edges)
    return 0.5 * (edges[1:] + edges[:-1]), h / (x.size * np.diff(edges))


def _chicago_truth():
    b, c, d = PAPER_CHICAGO[1:]
    # int_0^inf e^{-c f^2 - d f} df = sqrt(pi/(4c)) e^{d^2/(4c)} erfc(d/(2 sqrt c))
    g = math.sqrt(math.pi / (4 * c)) * math.exp(d * d / (4 * c)) * math.erfc(d / (2 * math.sqrt(c)))
    a = 1.0 / (1.0 / d - b * g)
    return a, b, c, d


def _grain_sample(n, rng, t=None, k=1):
    theta = sample_fabric(Fabric(), n, rng)
    st = solve_grains(theta)
    st = st.subset(st.stable)
    m = st.n
    s = rng.uniform(st.s_lo[:, None], st.s_hi[:, None], size=(m, k))
    tt = rng.gamma(5.0, 0.2, size=(m, k)) if t is None else np.full((m, k), float(t))
    w = rng.random((m, k)) + 0.1
    w /= w.sum(axis=1, keepdims=True)
    return GrainSample(st, s, tt, w)


def _assert_within(fit, truth, n_sigma=4.0, bias=None):
    assert fit["ok"], fit["message"]
    for name, val in truth.items():
        allow = n_sigma * fit[name + "_err"] + (0.0 if bias is None else bias.get(name, 0.0))
        assert abs(fit[name] - val) <= allow, (name, fit[name], val, fit[name + "_err"])


# ----------------------------------------------------------------------------
# transforms
# ----------------------------------------------------------------------------

FX = np.array([1e-4, 1e-3, 0.01, 0.1, 0.3, 0.7, 1.0, 1.7, 3.0, 6.0, 12.0])


def test_px_from_pf_exponential_pair():
    # P_F = e^{-F}  =>  P_X = (2/pi) K_0; quad_vec is run to epsrel 1e-10
    got = ob.px_from_pf(lambda F: np.exp(-F), FX)
    np.testing.assert_allclose(got, 2 / np.pi * special.k0(FX), rtol=1e-8)
    assert np.isinf(ob.px_from_pf(lambda F: np.exp(-F), np.array([0.0]))[0])


def test_pf_from_px_exponential_pair():
    got = ob.pf_from_px(lambda x: 2 / np.pi * special.k0(x), FX)
    np.testing.assert_allclose(got, np.exp(-FX), rtol=1e-7, atol=1e-12)


def _paper_literal_inverse(P_X, F, theta_min):
    """The printed Eq. inverse, P_F(F) = (1/F) int P_X(F sec th) csc^2 th dth, cut at theta_min."""
    return np.array([integrate.quad(lambda u: P_X(x / np.cos(u)) / np.sin(u) ** 2, theta_min, np.pi / 2,
                                    limit=400)[0] / x for x in F])


def test_paper_literal_inverse_is_wrong():
    PX = lambda x: 2 / np.pi * special.k0(x)
    F = np.array([0.5, 1.0, 2.0])
    lit3 = _paper_literal_inverse(PX, F, 1e-3)
    lit4 = _paper_literal_inverse(PX, F, 1e-4)
    # divergence: the integral grows like P_X(F)/theta_min, so 10x smaller cut-off -> ~10x larger
    np.testing.assert_allclose(lit4 / lit3, 10.0, rtol=0.01)
    np.testing.assert_allclose(lit3 * 1e-3 * F, PX(F), rtol=0.01)
    # and it is nowhere near the truth e^{-F} that the corrected form returns
    assert np.all(lit3 > 100 * np.exp(-F))
    np.testing.assert_allclose(ob.pf_from_px(PX, F), np.exp(-F), rtol=1e-7)


def _log_integral(fn, lo=-30.0, hi=4.0, m=3401):
    """int_0^inf fn(x) dx on x = e^y (handles log singularities at 0); trapezoid error << 1e-8 here."""
    y = np.linspace(lo, hi, m)
    x = np.exp(y)
    return float(integrate.trapezoid(fn(x) * x, y))


def test_transform_normalisation_and_mean_chicago():
    a, b, c, d = _chicago_truth()
    PF = lambda F: ob.chicago_law(F, a, b, c, d)
    mean_F = integrate.quad(lambda F: F * PF(F), 0, np.inf)[0]
    PX = lambda x: ob.px_from_pf(PF, x)
    # quad_vec epsrel 1e-10 + trapezoid on 3401 log points: both far below 1e-7
    assert _log_integral(PX) == pytest.approx(1.0, abs=1e-7)
    assert _log_integral(lambda x: x * PX(x)) == pytest.approx(2 / np.pi * mean_F, rel=1e-7)


def test_roundtrip_chicago():
    a, b, c, d = _chicago_truth()
    PF = lambda F: ob.chicago_law(F, a, b, c, d)
    F = np.array([0.05, 0.4, 1.0, 2.5])
    back = ob.pf_from_px(lambda x: ob.px_from_pf(PF, x, epsrel=1e-11), F, epsrel=1e-9)
    np.testing.assert_allclose(back, PF(F), rtol=1e-6)


def test_bessel_law_inverse_closed_form():
    """Inverse of Eq. besselfit: (pi/2) C1 [a0 + (a1 + a2/beta) F + a2 F^2] e^{-beta F} (normalised).

    From x K1(bx) <-> (pi/2) F e^{-bF}, x^2 K2(bx) <-> (pi/2)(F^2 + F/b) e^{-bF}, K0(bx) <-> (pi/2) e^{-bF}.
    (The paper's Eq. fbesselfit has b2 = pi a2 / 2 and prefactor pi C1 / 2 in f; in f = F/<F>
    the coefficients are b1 = (a1 + a2/beta_x)/r, b2 = a2/r^2, prefactor (pi/2) C1 / r, r = 2/pi.)
    """
    a0, a1, a2, beta = 2.0, -2.0, 11.0, np.pi / 2
    C1 = 1.0 / np.dot([a0, a1, a2], ob.bessel_moments(beta))
    F = np.array([0.02, 0.3, 1.0, 2.0, 4.0])
    closed = lambda F: 0.5 * np.pi * C1 * (a0 + (a1 + a2 / beta) * F + a2 * F * F) * np.exp(-beta * F)
    got = ob.pf_from_px(lambda x: ob.bessel_x_law(x, a1, a2, beta), F)
    np.testing.assert_allclose(got, closed(F), rtol=1e-7)
    assert integrate.quad(closed, 0, np.inf)[0] == pytest.approx(1.0, abs=1e-10)


def test_normalised_wrappers_exponential():
    # P_f = e^{-f} (mean 1) on a grid; P_x(fx) = r P_X(r fx) = r (2/pi) K0(r fx), r = 2/pi.
    df = 0.005
    f = np.arange(0.5 * df, 40.0, df)
    fx = np.array([0.05, 0.3, 1.0, 2.0, 4.0])
    Px, r = ob.px_from_pf_normalised(f, np.exp(-f), fx)
    assert r == pytest.approx(2 / np.pi)
    # linear interpolation + rectangle-rule moments: O(df^2) ~ 3e-5 relative
    np.testing.assert_allclose(Px, r * 2 / np.pi * special.k0(r * fx), rtol=2e-4)
    xg = np.arange(0.5 * df, 40.0, df)
    Pf, _ = ob.pf_from_px_normalised(xg, r * 2 / np.pi * special.k0(r * xg), fx)
    # the K0 singularity inside the first cell costs O(df log df) near 0; 5e-3 relative bounds it
    np.testing.assert_allclose(Pf, np.exp(-fx), rtol=5e-3)


def test_gridded_transforms_are_the_interpolants_exact_transforms():
    """The normalised wrappers integrate the linear interpolant in closed form.  Against a brute-force
    reference (20-node Gauss-Legendre on every piece between knots, in u = acosh(F/X) for the integral
    and in sqrt(X - F) for the inverse, both smooth there) on a noisy grid: agreement to 1e-10 (the
    integral) and 1e-9 (the inverse: its reference loses digits to the (X^2 - F^2)^(-3/2) near F), which
    a quadrature of the interpolant (1e-8 here) or a wrong piece (a slope, the flat ends, the jump to
    zero at the last edge) cannot give.  Beyond the last edge both are 0; P_x(0) is the log
    divergence; a scalar point gives shape (1,), as px_from_pf and pf_from_px do."""
    rng = np.random.default_rng(0)
    f = np.arange(0.02, 8.0, 0.04)  # centres of bins of 0.04 on [0, 8]
    P = np.exp(-f) * (1 + 0.1 * rng.standard_normal(f.size))
    Z = P.sum() * 0.04
    mean = (f * P).sum() * 0.04 / Z
    Pn = P / Z
    knots = np.concatenate([[0.0], f, [8.0]])
    interp = lambda z: np.where(z <= 8.0, np.interp(z, f, Pn), 0.0)
    g, w = np.polynomial.legendre.leggauss(20)

    def integral(X):
        u = np.arccosh(np.maximum(knots, X) / X)
        uu = 0.5 * (u[:-1, None] + u[1:, None]) + 0.5 * (u[1:, None] - u[:-1, None]) * g
        return 2 / np.pi * np.sum(0.5 * (u[1:] - u[:-1]) * (w * interp(X * np.cosh(uu))).sum(axis=1))

    def inverse(F):
        P0 = interp(np.array([F]))[0]
        ks = np.concatenate([[F], knots[knots > F]])
        sa, sb = np.sqrt(ks[:-1, None] - F), np.sqrt(ks[1:, None] - F)
        ss = 0.5 * (sa + sb) + 0.5 * (sb - sa) * g
        X = F + ss ** 2
        inner = np.where(ss > 0, (P0 - interp(X)) * F * X / np.maximum(X * X - F * F, 1e-300) ** 1.5 * 2 * ss, 0.0)
        return np.sum(0.5 * (sb - sa)[:, 0] * (w * inner).sum(axis=1)) + P0 * F / np.sqrt(64.0 - F * F)

    fx = np.array([0.01, 0.3, 1.0, 2.7, 5.0, 7.9])
    mx = 2 / np.pi * mean
    got, _ = ob.px_from_pf_normalised(f, P, fx)
    want = np.array([mx * integral(x * mx) for x in fx])
    np.testing.assert_allclose(got, want, rtol=1e-10)
    # off the knots: the inverse of a kinked P_x has a square-root cusp at each knot, so a point on one
    # moves by 1e-8 with a rounding of its argument
    F = np.array([0.01, 0.31, 1.01, 2.73, 5.03, 7.93])  # the same grid read as P_x: <F> = (pi/2) <f_x>
    mF = mean * np.pi / 2
    got, _ = ob.pf_from_px_normalised(f, P, F / mF)
    want = np.array([mF * inverse(x) for x in F])
    np.testing.assert_allclose(got, want, rtol=1e-9)
    beyond = np.array([8.5, np.inf]) / mx  # past the last edge (8) in the integral's units, and +inf
    assert ob.px_from_pf_normalised(f, P, beyond)[0].tolist() == [0.0, 0.0]
    assert ob.pf_from_px_normalised(f, P, np.array([8.5]) / mF)[0].tolist() == [0.0]
    assert np.isposinf(ob.px_from_pf_normalised(f, P, np.array([0.0]))[0][0])
    assert ob.px_from_pf_normalised(f, P, 1.0)[0].shape == ob.pf_from_px_normalised(f, P, 1.0)[0].shape == (1,)


def test_paper_normalised_integral_not_normalised():
    # Printed Eq. integral: P_x = (2/pi)(<F>/<F_x>) int P_f(f_x sec th) sec th dth.
    r = 2 / np.pi
    printed = lambda x: (1.0 / r) * ob.px_from_pf(lambda F: np.exp(-F), x)
    assert _log_integral(printed) == pytest.approx(np.pi / 2, rel=1e-7)
    # the correct normalised form integrates to 1 with mean 1
    correct = lambda x: r * ob.px_from_pf(lambda F: np.exp(-F), r * x)
    assert _log_integral(correct) == pytest.approx(1.0, abs=1e-7)
    assert _log_integral(lambda x: x * correct(x)) == pytest.approx(1.0, abs=1e-7)


# ----------------------------------------------------------------------------
# statics identity and densities on a GrainSample
# ----------------------------------------------------------------------------

def test_ratio_wx_Fx_is_two():
    rng = np.random.default_rng(SEED)
    g = _grain_sample(5000, rng)
    g1 = GrainSample(g.statics, g.s[:, :1], g.t[:, :1], np.ones((g.n, 1)))
    assert abs(ob.ratio_wx_Fx(g1) - 2.0) < 1e-12
    g3 = _grain_sample(3000, rng, k=3)  # weighted candidates: the identity holds candidate by candidate
    assert abs(ob.ratio_wx_Fx(g3) - 2.0) < 1e-12


def test_rotated_loads_at_zero_are_cartesian_loads():
    g = _grain_sample(3000, np.random.default_rng(SEED + 1), k=2)
    wx, wy = ob.rotated_loads(g, 0.0)
    np.testing.assert_allclose(wx, g.w_x, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(wy, g.w_y, rtol=1e-10, atol=1e-12)


def test_pdf_f_of_exponential_not_halved_at_zero():
    rng = np.random.default_rng(SEED + 2)
    N = 100_000
    x = rng.exponential(1.0, N)
    edges = np.linspace(0.0, 8.0, 401)
    P, mean, n_eff, h = ob._pdf_normalised(x, None, edges)
    dx = edges[1]
    assert n_eff == pytest.approx(N)
    assert mean == pytest.approx(1.0, abs=4 / math.sqrt(N))        # SE of the mean of Exp(1)
    # The estimator is linear given h and the unit: its expectation is the same filter applied
    # to the exact bin probabilities of e^{-x} (the unit fluctuates by 1/sqrt(N), added below).
    pb = np.exp(-edges[:-1]) - np.exp(-edges[1:])
    expect = ndimage.gaussian_filter1d(pb / dx, h / dx, mode="reflect", truncate=4.0)
    # reflection boundary bias: E f(0) = e^{h^2/2} erfc(h/sqrt 2) ~ 1 - 2h/sqrt(2 pi) + O(h^2)
    assert expect[0] == pytest.approx(1 - 2 * h / math.sqrt(2 * math.pi), abs=h * h + dx)
    # SE at the boundary of a reflected Gaussian KDE: sqrt(f(0) / (N h sqrt(pi))); the unit
    # (sample mean) adds 1/sqrt(N) relative to P(0) ~ 1.
    se = math.sqrt(1.0 / (N * h * math.sqrt(math.pi)) + 1.0 / N)
    assert abs(P[0] - expect[0]) < 4 * se
    assert P[0] > 0.8  # a plain KDE would give ~0.5
    assert np.sum(P) * dx == pytest.approx(1.0, abs=1e-3)  # mass beyond 8 is e^{-8}


def test_pdf_f_and_fx_on_grain_sample():
    g = _grain_sample(4000, np.random.default_rng(SEED + 3), k=2)
    edges = np.linspace(0.0, 12.0, 241)
    P, mean_F, n_eff = ob.pdf_f(g, edges)
    F, th, w = g.contacts()
    assert mean_F == pytest.approx(np.average(F, weights=w), rel=1e-12)
    assert n_eff == pytest.approx(w.sum() ** 2 / np.sum(w * w))
    assert np.sum(P) * edges[1] == pytest.approx(1.0, abs=2e-3)
    centres = 0.5 * (edges[1:] + edges[:-1])
    assert np.sum(centres * P) * edges[1] == pytest.approx(1.0, abs=0.02)  # KDE adds h^2-order spread
    Px, mean_Fx, _ = ob.pdf_fx(g, edges)
    assert mean_Fx == pytest.approx(np.average(np.abs(F * np.cos(th)), weights=w), rel=1e-12)
    assert np.sum(Px) * edges[1] == pytest.approx(1.0, abs=2e-3)


def test_pdf_w_zero_unrotated_finite_rotated():
    # t = 1 for every grain: unrotated loads are then (1 +- s)/2 with pooled mean exactly 1/2, so
    # w/<w> = 1 +- s >= 1 - max|s| > 0 and P_w vanishes identically below that; on axes rotated pi/4
    # some grains have a single contact on the hemisphere and w' = F cos(theta - phi) reaches 0.
    # Measured on 1e5 pooled loads below 0.2 <w>: ~30 unrotated vs ~260 at pi/4 (Poisson sd 5.5 and
    # 16), so "pi/4 count > 3 x unrotated count" and ">= 100" hold with a > 8 sd margin.
    rng = np.random.default_rng(SEED + 4)
    g = _grain_sample(50_000, rng, t=1.0)
    e0 = 0.9 * (1.0 - np.max(np.abs(g.s)))
    edges = np.array([0.0, e0, 0.2, 0.5, 1.0, 2.0, 4.0])   # non-uniform edges are allowed for "hist"
    P, mean = ob.pdf_w(g, [0.0, np.pi / 4], edges)
    assert P.shape == (2, 6) and mean.shape == (2,)
    assert mean[0] == pytest.approx(0.5, rel=1e-12)
    assert P[0, 0] == 0.0
    n_loads = 2 * g.n
    low = (P[:, :2] @ np.diff(edges)[:2]) * n_loads   # counts below 0.2 <w>
    assert low[1] >= 100 and low[1] > 3 * low[0]
    # rows are densities of the pooled loads (mass beyond 4 <w> is tiny, < 1 %)
    mass = P @ np.diff(edges)
    assert np.all(mass <= 1 + 1e-12) and np.all(mass > 0.99)
    # uniform grid and the KDE option run and give densities
    Pu, _ = ob.pdf_w(g, [0.0, np.pi / 6], np.linspace(0, 4, 81), method="kde")
    assert Pu.shape == (2, 80) and np.all(np.abs(Pu.sum(axis=1) * 0.05 - 1) < 0.01)


def test_pdf_st_normalised():
    g = _grain_sample(4000, np.random.default_rng(SEED + 5), k=2)
    s_edges = np.linspace(-1, 1, 41)
    t_edges = np.linspace(0, 6, 61)
    P = ob.pdf_st(g, s_edges, t_edges)
    assert P.shape == (40, 60)
    cell = 0.05 * 0.1
    # mass beyond t = 6 <t> of a Gamma(5, 1/5) law is ~1e-8
    assert P.sum() * cell == pytest.approx(1.0, abs=1e-6)
    tc = 0.5 * (t_edges[1:] + t_edges[:-1])
    assert np.sum(P.sum(axis=0) * tc) * cell == pytest.approx(1.0, abs=2e-3)  # binning error dt^2/12


# ----------------------------------------------------------------------------
# fits on synthetic data drawn from the model laws
# ----------------------------------------------------------------------------

N_FIT = 200_000


def test_fit_chicago_recovers_truth():
    rng = np.random.default_rng(SEED + 10)
    a, b, c, d = _chicago_truth()
    x = _sample_from_pdf(lambda f: ob.chicago_law(f, a, b, c, d), 30.0, N_FIT, rng)
    f, P = _density_hist(x, np.linspace(0, 8, 161))
    fit = ob.fit_chicago(f, P, N_FIT)
    # The Neyman-type sigma (from the data) biases a weighted LS by O(1/count) per bin; over 160
    # bins and 2e5 draws that is a relative shift ~ 160/2e5 ~ 1e-3 of the normalisation, < 0.3 sigma
    # of a; allowed for as 1e-3 * value.
    _assert_within(fit, {"a": a, "b": b, "c": c, "d": d}, bias={k: 1e-3 * v for k, v in
                                                                zip("abcd", (a, b, c, d))})
    assert fit["cov"].shape == (4, 4)
    assert fit["P0"] == pytest.approx(a * (1 - b), abs=4 * fit["P0_err"] + 1e-3)
    assert 0.5 < fit["chi2"] / fit["dof"] < 1.5  # chi2/dof of 156 dof: 1 +- 0.11 (1 sigma)


def test_fit_tail_exponential_rate():
    rng = np.random.default_rng(SEED + 11)
    kappa = 1.6
    x = rng.exponential(1 / kappa, N_FIT)
    f, P = _density_hist(x, np.linspace(0, 8, 161))
    fit = ob.fit_tail(f, P, N_FIT, window=(1.5, 4.0))
    # E log(count) = log mu - 1/(2 mu): over the window mu runs 900 -> 17, a slope bias < 0.01,
    # i.e. < 0.3 sigma (sigma ~ 0.03); allowed for explicitly.
    _assert_within(fit, {"kappa": kappa}, bias={"kappa": 0.01})
    assert "count-weighted" in fit["method"]


def test_fit_powerlaw_low_exponent():
    rng = np.random.default_rng(SEED + 12)
    alpha = 0.3
    x = rng.random(N_FIT) ** (1 / (alpha + 1))   # density (alpha + 1) f^alpha on [0, 1]
    f, P = _density_hist(x, np.linspace(0, 1, 51))
    fit = ob.fit_powerlaw_low(f, P, window=(0.2, 0.9))
    # bin averaging of f^0.3 at centres: relative curvature error alpha(alpha-1) df^2/(24 f^2)
    # <= 2e-4 at f = 0.2, a slope bias < 1e-3; residual-scatter SE ~ 0.01
    _assert_within(fit, {"alpha": alpha}, bias={"alpha": 1e-3})


def test_fit_bessel_x_recovers_paper_law():
    rng = np.random.default_rng(SEED + 13)
    a1, a2, beta = -2.0, 11.0, np.pi / 2
    x = _sample_from_pdf(lambda z: ob.bessel_x_law(z, a1, a2, beta), 30.0, N_FIT, rng)
    f, P = _density_hist(x, np.linspace(0, 8, 161))
    fit = ob.fit_bessel_x(f, P, N_FIT)
    # Neyman-sigma bias as in the chicago test: ~1e-3 relative, < 0.2 sigma
    _assert_within(fit, {"a1": a1, "a2": a2, "beta": beta},
                   bias={"a1": 2e-3, "a2": 1e-2, "beta": 2e-3})
    assert abs(fit["C1"] - 1 / np.dot([2, a1, a2], ob.bessel_moments(beta))) < 4 * fit["C1_err"] + 1e-4


def test_fit_pw_gamma():
    rng = np.random.default_rng(SEED + 14)
    x = rng.gamma(4.0, 0.25, N_FIT)   # mean 1: alpha = 3, beta = 4, A = 4^4 / 3!
    w, P = _density_hist(x, np.linspace(0, 4, 81))
    fit = ob.fit_pw(w, P, N_FIT)
    _assert_within(fit, {"A": 4 ** 4 / 6, "alpha": 3.0, "beta": 4.0},
                   bias={"A": 1e-3 * 4 ** 4 / 6, "alpha": 3e-3, "beta": 4e-3})  # Neyman bias ~1e-3 rel


def test_fit_pst_recovers_paper_law():
    rng = np.random.default_rng(SEED + 15)
    p, q, c = 4.0, 5.0, 7.9
    zs = integrate.quad(lambda u: np.cos(np.pi * u / 2) * np.exp(-c * u * u), -1, 1)[0]
    s = _sample_from_pdf(lambda u: np.cos(np.pi * u / 2) * np.exp(-c * u * u), 1.0, N_FIT, rng, lo=-1.0)
    t = rng.gamma(p + 1, 1 / q, N_FIT)          # t in units of <t> = 1
    s_edges, t_edges = np.linspace(-1, 1, 41), np.linspace(0, 4, 41)
    H, _, _ = np.histogram2d(s, t, bins=[s_edges, t_edges])
    P = H / (N_FIT * 0.05 * 0.1)
    sc, tc = 0.5 * (s_edges[1:] + s_edges[:-1]), 0.5 * (t_edges[1:] + t_edges[:-1])
    fit = ob.fit_pst(sc, tc, P, N_FIT)
    A = q ** (p + 1) / math.gamma(p + 1) / zs
    # cell-averaged model (exact to 6x6 Gauss-Legendre) and model-based sigma: no bias beyond the
    # O(1/N) of a nonlinear LS; allow 0.1 % of each value for it.
    _assert_within(fit, {"A": A, "p": p, "q": q, "c": c},
                   bias={"A": 1e-3 * A, "p": 4e-3, "q": 5e-3, "c": 8e-3})


def test_fit_psi_gaussian():
    rng = np.random.default_rng(SEED + 16)
    c = 7.9
    s = np.linspace(-0.99, 0.99, 100)
    psi = 0.37 * np.exp(-c * s * s) + rng.normal(0, 0.003, s.size)  # arbitrary scale + white noise
    fit = ob.fit_psi_gaussian(s, psi)
    # the normalisation uses the same noisy data (adds ~ 0.003 sqrt(100) 0.02 / 0.23 ~ 3e-3 relative
    # to the scale, not in the residual-based SE): allow 1 % of c
    _assert_within(fit, {"c": c}, bias={"c": 0.01 * c})
    # on the real quartered fabric the fit runs (the value is reported, not asserted)
    g = sample_fabric(Fabric(), 20_000, rng)
    fit2 = ob.fit_psi_gaussian(s, psi_bar(solve_grains(g), s))
    assert fit2["ok"] and 3 < fit2["c"] < 15


@pytest.mark.parametrize("bad", ["nan", "zeros", "short", "negative"])
def test_fits_never_raise(bad):
    f = np.linspace(0.025, 7.975, 160)
    P = {"nan": np.full(160, np.nan), "zeros": np.zeros(160), "short": np.ones(160),
         "negative": -np.ones(160)}[bad]
    if bad == "short":
        f, P = f[:2], P[:2]
    outs = [ob.fit_chicago(f, P, 1000), ob.fit_tail(f, P, 1000), ob.fit_powerlaw_low(f, P),
            ob.fit_bessel_x(f, P, 1000), ob.fit_pw(f, P, 1000), ob.fit_psi_gaussian(f, P),
            ob.fit_pst(f[:3], f[:4], np.full((3, 4), np.nan), 1000)]
    for out in outs:
        assert isinstance(out, dict) and "method" in out and "ok" in out
        if not out["ok"]:
            assert out["message"]
            assert all(np.isnan(out[n]) for n in out["names"])
    assert not any(o["ok"] for o in outs)


def test_frozen_sample_keeps_forces_and_contacts_read_only():
    """build_dataset computes forces and contacts once on a frozen copy: the same numbers as the
    sample's, and a write to the copy (which would stale the kept forces) is refused."""
    rng = np.random.default_rng(21)
    g = _grain_sample(2000, rng, k=3)
    fz = g.frozen()
    assert np.array_equal(fz.forces(), g.forces()) and fz.forces() is fz.forces()
    for a, b in zip(fz.contacts(), g.contacts()):
        assert np.array_equal(a, b)
    with pytest.raises(ValueError):
        fz.t[0, 0] = 1.0
    g.t[0, 0] = 5.0  # the original stays writable and independent of the copy
    assert fz.t[0, 0] != 5.0


def test_contact_laws_by_kernels_and_by_chunks_equal_the_flat_kde():
    """pdf_f / pdf_fx bin the contacts in the kernels' passes (4-contact samples) or chunk by chunk (a
    mix); both must be the flat KDE of the contacts (only the order of the sums differs: 1e-9 covers
    it, a value binned one bin off or a wrong mean moves P by percents)."""
    rng = np.random.default_rng(12)
    g = _grain_sample(20_000, rng, k=4)
    F, th, w = g.contacts()
    edges = np.linspace(0.0, 8.0, 81)
    for q, fn, quantity in ((F, ob.pdf_f, "F"), (np.abs(F * np.cos(th)), ob.pdf_fx, "Fx")):
        P_flat, mean, n_eff, h = ob._pdf_normalised(q, w, edges)
        P, mean_k, n_eff_k = fn(g, edges)
        P_c, mean_c, n_eff_c, h_c = ob._pdf_of_chunks(lambda: g.contact_chunks(quantity), edges)
        for a in (P, P_c):
            np.testing.assert_allclose(a, P_flat, rtol=1e-9, atol=1e-12)
        assert (mean_k, mean_c) == pytest.approx((mean, mean), rel=1e-12)
        assert (n_eff_k, n_eff_c) == pytest.approx((n_eff, n_eff), rel=1e-12)
        assert h_c == pytest.approx(h, rel=1e-12)
    assert ob.contact_mean(g, "F_over_t") == pytest.approx(np.average(F / g.contact_t(), weights=w), rel=1e-12)
