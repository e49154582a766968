"""The validation study (Upsilon / Upsilon_bar at fixed (s, t)): its core functions and its command."""
from __future__ import annotations

import math

import numpy as np
import pytest
import xarray as xr

from edwards_full import Scene
from edwards_full.density import DensityEstimate
from edwards_full.scene import Symmetry
from studies import validation as v

N_X, X_MAX, N_TH = 640, 16.0, 32


def exponential_law(rates: np.ndarray | None = None, scale: float = 1.0) -> DensityEstimate:
    """A law whose log_cond is exactly log(k e^{-k x}) on every grid row (row r has rate rates[r]).

    The fast path interpolates log p linearly between bin centres, so a law linear in x is
    reproduced exactly there; beyond the last centre the tail continuation (slope = rate of the
    rows, here one rate for every row) is exact too.
    """
    sym = Symmetry("quarter-mirror")
    x_edges = np.linspace(0.0, X_MAX, N_X + 1)
    th_edges = np.linspace(0.0, sym.period, N_TH + 1)
    xc = 0.5 * (x_edges[1:] + x_edges[:-1])
    k = np.ones(N_TH) if rates is None else np.asarray(rates, float)
    log_cond = np.log(k)[:, None] - k[:, None] * xc[None, :]
    return DensityEstimate(symmetry=sym, scale=scale, x_edges=x_edges, theta_edges=th_edges, log_cond=log_cond,
                           joint=np.exp(log_cond) / sym.period, x_tail=float(xc[-1]), tail_slope=float(k[-1]),
                           bandwidth=(0.01, 0.01), n_eff=1e9)


@pytest.fixture(scope="module")
def draws_s0():
    return v.draw_stable(Scene().fabric, 0.0, 3000, np.random.default_rng(11))


def test_draws_are_stable_at_their_s():
    rng = np.random.default_rng(3)
    for s in (0.0, 0.6):
        d = v.draw_stable(Scene().fabric, s, 2000, rng, batch=5000)  # small batch: several passes of the loop
        st = d.statics
        assert d.n == 2000 and d.n_tried >= d.n
        assert np.all(st.stable) and np.all(st.s_lo <= s) and np.all(s <= st.s_hi)
        F = st.forces(np.full(d.n, s), np.full(d.n, 1.0))
        # forces solve a 4x4 system per grain: at an interval end one force is 0 up to rounding,
        # a few ulps of the O(1) entries of c and d
        assert F.min() >= -1e-12
        # the kept fraction is the grain factor Psi_bar(s); measured 0.61 (s = 0) and 0.040 (s = 0.6)
        # on 2e5 draws; the binomial sd of n/n_tried here is about 0.009 resp. 0.0009: bounds at ~7 sd
        expected = {0.0: 0.61, 0.6: 0.040}[s]
        assert abs(d.n / d.n_tried - expected) < {0.0: 0.06, 0.6: 0.006}[s]


def test_upsilon_bar_is_the_mean_of_upsilon(draws_s0):
    dens = exponential_law(scale=0.4)
    ud = v.upsilon_draws(dens, Scene(), 0.0, [0.1, 1.0, 10.0], draws=draws_s0)
    U = ud.upsilon
    # log-mean-exp vs plain mean of exp: both double precision, relative rounding ~1e-15 per term
    np.testing.assert_allclose(ud.upsilon_bar, U.mean(axis=1), rtol=1e-12)
    np.testing.assert_allclose(ud.ratio.mean(axis=1), 1.0, rtol=1e-12)


def test_upsilon_is_computed_from_the_given_law(draws_s0):
    """Upsilon = exp(0.5 sum_beta log p(F_beta | theta_beta)) for an analytic law, draw by draw."""
    rates = 1.0 + 0.5 * np.arange(N_TH) / (N_TH - 1)  # a theta-dependent exponential, rate 1 .. 1.5
    dens = exponential_law(rates, scale=1.0)
    ts = [0.1, 0.5, 1.0, 4.0, 10.0]
    ud = v.upsilon_draws(dens, Scene(), 0.0, ts, draws=draws_s0)
    theta = draws_s0.theta
    folded = np.arctan2(np.abs(np.sin(theta)), np.abs(np.cos(theta)))
    red = np.minimum(folded, np.pi / 2 - folded)  # quartered isotropy: [0, pi/4], mirrored at pi/4
    k = rates[np.clip((red / (np.pi / 4 / N_TH)).astype(int), 0, N_TH - 1)]
    for i, t in enumerate(ts):
        F = draws_s0.statics.forces(np.zeros(draws_s0.n), np.full(draws_s0.n, t))
        expected = 0.5 * np.sum(np.log(k) - k * F, axis=1)
        # exact except below the first bin centre (x < dx/2 = 0.0125), where the fast path holds log p
        # flat: |error| <= rate * dx/2 per contact, times 1/2 and 4 contacts -> <= 1.5 * 0.025 = 0.0375;
        # and rounding elsewhere (1e-12 of log values O(10))
        dx = X_MAX / N_X
        near0 = (F < dx / 2).sum(axis=1)
        tol = 1e-10 + near0 * 0.5 * rates.max() * dx / 2
        assert np.all(np.abs(ud.log_upsilon[i] - expected) <= tol)
        assert np.mean(near0 == 0) > 0.5  # the exact comparison covers most draws
    # the law's scale is honoured: p_scaled(F) = p(F/sigma)/sigma, so log Upsilon shifts by -2 log sigma
    # at F -> sigma F (same draws, t -> sigma t); linear interpolation is exact again except near 0
    sig = 0.4
    ud2 = v.upsilon_draws(exponential_law(rates, scale=sig), Scene(), 0.0, [sig * t for t in ts], draws=draws_s0)
    diff = ud2.log_upsilon - (ud.log_upsilon - 2 * math.log(sig))
    assert np.median(np.abs(diff)) < 1e-9


def test_upsilon_uses_the_draws_and_t_as_given():
    # the mean force scale: with <t> = 1 and s = 0 the forces are t/2 * c; for an e^{-x} law with
    # scale 1, log Upsilon = -t/4 * sum c exactly (c >= dx/2 for the kept draws below)
    d = v.draw_stable(Scene().fabric, 0.0, 500, np.random.default_rng(5))
    c = d.statics.c
    keep = np.nonzero((0.5 * c).min(axis=1) > X_MAX / N_X / 2)[0]
    assert keep.size > 250
    lu = v.log_upsilon(exponential_law(), d, 1.0)
    np.testing.assert_allclose(lu[keep], -0.25 * c[keep].sum(axis=1), rtol=0, atol=1e-10)  # rounding only


def test_summary_quantiles_and_pdfs_are_consistent(draws_s0):
    ud = v.upsilon_draws(exponential_law(scale=0.4), Scene(), 0.0, [0.5, 1.0, 3.0], draws=draws_s0)
    out = v.summarize(ud)
    r = ud.ratio
    q = list(v.QUANTILES)
    np.testing.assert_allclose(out["ratio_quantile"][:, q.index(0.0)], r.min(axis=1))
    np.testing.assert_allclose(out["ratio_quantile"][:, q.index(1.0)], r.max(axis=1))
    # each pdf integrates to the fraction of draws inside its grid (bin masses summed exactly)
    mass = (out["pdf_ratio"] * np.diff(v.RATIO_EDGES)).sum(axis=1)
    np.testing.assert_allclose(mass, 1.0 - out["frac_outside_ratio_grid"], rtol=1e-12)
    mass_u = (out["pdf_log10_upsilon"] * np.diff(v.LOG10_UPS_EDGES)).sum(axis=1)
    np.testing.assert_allclose(mass_u, 1.0, rtol=1e-12)  # Upsilon of this law lies well inside 1e-30 .. 1e5
    # at t = 1 the shape ratio is exactly 1 (Upsilon(1)/Upsilon(1))
    np.testing.assert_allclose(out["shape_quantile"][1], 1.0, rtol=1e-12)


def test_quick_study_runs_end_to_end(tmp_path):
    out, figs = tmp_path / "v.nc", tmp_path / "figs"
    # 3000-grain solves (quick's 10 000 are for its numbers): nothing below depends on the solutions' noise
    assert v.main(["--quick", "--grains", "3000", "--out", str(out), "--figures", str(figs), "--seed", "2"]) == 0
    with xr.open_dataset(out) as ds:
        ds.load()
    assert list(ds.solution.values) == ["msa-1", "full"]
    assert list(ds.s.values) == [0.0, 0.6]
    np.testing.assert_array_equal(ds.n_draws.values, [5000, 5000])
    # the paper's t lists: 19 at s = 0, 17 at s = 0.6 (t = 9, 10 padded with NaN)
    assert ds.t_computed.sum("t").values.tolist() == [19, 17]
    ub = ds.upsilon_bar.sel(s=0.6)
    assert np.isnan(ub.sel(t=[9.0, 10.0])).all() and np.isfinite(ub.sel(t=[0.1, 8.0])).all()
    assert np.isfinite(ds.upsilon_bar.sel(s=0.0)).all()
    for name in ("pdf_ratio", "ratio_quantile", "upsilon_bar", "n_draws"):
        assert "long_name" in ds[name].attrs and "units" in ds[name].attrs
    q = ds.ratio_quantile.sel(s=0.0)
    assert (q.sel(quantile=0.0) <= 1.0).all() and (q.sel(quantile=1.0) >= 1.0).all()  # the mean lies inside
    for name in ("prob_ups_s0.png", "prob_ups_s06.png", "ratio_s0.png", "ratio_s06.png", "spread.png"):
        assert (figs / name).stat().st_size > 10_000
