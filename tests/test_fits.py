"""Fit quality: chi^2/dof and the quality flag of every fit (edwards_full.fits), and its cost bound.

A fit to exact analytic data with Gaussian noise of known sigma has chi^2/dof = 1 +- sqrt(2/dof):
with that sigma stated it must be flagged ``good``, with a sigma three times too small (chi^2/dof
about 9) ``misfit``; a degenerate fit (parameters the data cannot separate) and one stopped by its
evaluation budget must be ``failed``, never OK.
"""
from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

from edwards_full import fits

from .reference import regenerate as ref

F = np.linspace(0.025, 7.975, 160)  # bin centres of 0.05 on [0, 8]
DF = F[1] - F[0]
N_EFF = 100_000
CHICAGO = (3.3, 0.85, 1.56, 1.56)


def _noisy(law, params, n_eff, rng):
    """Bin averages of ``law`` plus Gaussian noise of the Poisson sigma the fits state for ``n_eff``."""
    exact = fits._bin_average(law, F, params)
    sigma = fits._poisson_sigma(exact, n_eff, DF)
    return exact + sigma * rng.standard_normal(F.size)


def test_a_true_law_with_known_noise_is_good_with_chi2_dof_near_one():
    fit = fits.fit_chicago(F, _noisy(fits.chicago_law, CHICAGO, N_EFF, np.random.default_rng(3)), N_EFF)
    assert fit["quality"] == "good" and fit["ok"], fit["message"]
    # chi^2 of dof = 156 Gaussian residuals: 1 +- sqrt(2/156) = 1 +- 0.11; 4 sigma allowed (fixed seed)
    assert abs(fit["chi2_dof"] - 1.0) < 4 * np.sqrt(2.0 / fit["dof"]), fit["chi2_dof"]
    for name, true in zip("abcd", CHICAGO):
        assert abs(fit[name] - true) < 4 * fit[name + "_err"], name


def test_noise_three_times_the_stated_sigma_is_a_misfit():
    # noise of n_eff = 1e5, fitted as if n_eff = 9e5 (sigma / 3): chi^2/dof >~ 9, far beyond 1 + 5 sqrt(2/dof)
    y = _noisy(fits.chicago_law, CHICAGO, N_EFF, np.random.default_rng(4))
    fit = fits.fit_chicago(F, y, 9 * N_EFF)
    assert fit["quality"] == "misfit" and fit["ok"]
    assert fit["chi2_dof"] > 6.0, fit["chi2_dof"]  # 9 where P n_eff df >= 1, 81 in the floored far tail
    assert "chi2/dof" in fit["message"]


def test_a_degenerate_bessel_fit_is_failed():
    # data of the law with a0 = 0: with a0 = 2 held fixed the fit can only run a1, a2 -> infinity
    # together (a0 / a2 -> 0), the two parameters correlated at +-1: the paper-scene failure
    y = _noisy(lambda x, a1, a2, b: fits.bessel_x_law(x, a1, a2, b, a0=0.0), (-2.0, 11.0, np.pi / 2), N_EFF,
               np.random.default_rng(5))
    fit = fits.fit_bessel_x(F, y, N_EFF)
    assert fit["quality"] == "failed" and not fit["ok"]
    assert "degenerate" in fit["message"] and "a1 and a2" in fit["message"]


def test_the_paper_scene_bessel_fit_is_flagged_failed():
    """The stored 20 000-grain full solution of the paper's scene (tests/reference/full.nc): the Bessel
    fit runs off to |a1|, |a2| ~ 1e9 and is flagged failed; the file says so on each value."""
    with xr.open_dataset(ref.HERE / "full.nc", engine="netcdf4") as ds:
        ds.load()
    fit = fits.fit_bessel_x(ds.fx.values, ds.P_fx.values, ds.attrs["n_eff_contacts"])
    assert abs(fit["a1"]) > 1e6 and fit["quality"] == "failed" and "degenerate" in fit["message"]
    if "quality" in ds.fit_bessel_a1.attrs:  # references written after the quality flag
        assert ds.fit_bessel_a1.attrs["quality"] == "failed" and ds.fit_bessel_a1.attrs["ok"] == 0


def test_the_laws_fast_forms_equal_their_definitions():
    """bessel_x_law uses K_2 = K_0 + (2/z) K_1 and the scaled K_0, K_1; fit_pst averages a cell as the
    product of its row's and column's averages.  Both must equal the plain definitions to rounding."""
    from scipy import special
    a1, a2, beta = -2.0, 11.0, 0.5 * np.pi
    x = np.linspace(1e-3, 12.0, 500)
    a = np.array([2.0, a1, a2])
    direct = (2.0 * special.k0(beta * x) + a1 * x * special.k1(beta * x) + a2 * x * x * special.kn(2, beta * x))
    direct /= a @ fits.bessel_moments(beta)
    np.testing.assert_allclose(fits.bessel_x_law(x, a1, a2, beta), direct, rtol=1e-13, atol=0)
    # P_st: exact 3 x 3 Gauss-Legendre cell averages of the law, computed cell by cell, some cells NaN (the
    # fit skips them); a noise-free fit must return the true parameters and chi^2 ~ 0 (a wrong pairing of
    # rows and columns, or of averages to the kept cells, cannot)
    s, t = np.linspace(-0.975, 0.975, 40), np.linspace(0.025, 4.975, 100)
    true = (40.0, 4.0, 5.0, 7.9)
    nodes, weights = np.polynomial.legendre.leggauss(3)
    gs = s[:, None, None, None] + 0.025 * nodes[None, None, :, None]
    gt = t[None, :, None, None] + 0.025 * nodes[None, None, None, :]
    P = (fits.pst_law(gs, gt, *true) * 0.25 * weights[:, None] * weights[None, :]).sum(axis=(2, 3))
    P[3, 10:20] = np.nan
    fit = fits.fit_pst(s, t, P, 1e6, p0=(30.0, 3.5, 4.5, 7.0))
    # noise-free least squares converges to ~1e-9 in the parameters (chi^2 ~ 1e-16); a cell average wrong
    # by a share eps ~ 1e-3 of P (a mispaired cell, a missing weight) gives chi^2 ~ sum (eps P / sigma)^2 >> 1
    assert fit["chi2"] < 1e-12, fit["chi2"]
    np.testing.assert_allclose([fit[n] for n in "Apqc"], true, rtol=1e-7)


def test_a_fit_stops_at_its_evaluation_budget(monkeypatch):
    calls, true_law = [], fits.chicago_law

    def law(x, a, b, c, d):
        calls.append(1)
        return true_law(x, a, b, c, d)

    monkeypatch.setattr(fits, "MAX_EVALUATIONS", 7)
    monkeypatch.setattr(fits, "chicago_law", law)
    y = fits._bin_average(true_law, F, CHICAGO)
    fit = fits.fit_chicago(F, y, N_EFF, p0=(1.0, 0.1, 0.3, 0.5))
    assert fit["quality"] == "failed" and "cost bound" in fit["message"]
    assert len(calls) == 7  # the budget's evaluations, and the refused one never reaches the law


@pytest.mark.parametrize("fit", ["chicago", "bessel", "pw", "tail"])
def test_too_few_samples_is_failed(fit):
    y = fits._bin_average(fits.chicago_law, F, CHICAGO)
    call = {"chicago": lambda: fits.fit_chicago(F, y, 4), "bessel": lambda: fits.fit_bessel_x(F, y, 4),
            "pw": lambda: fits.fit_pw(F, y, 1), "tail": lambda: fits.fit_tail(F, y, 4)}[fit]
    out = call()
    assert out["quality"] == "failed" and "n_eff" in out["message"]
