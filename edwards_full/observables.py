"""Observables of the Results section of Metzger (PRE 70, 051303, 2004).

Everything here reads a :class:`~edwards_full.population.GrainSample`
(``n`` grains, ``k`` weighted candidate loads each) and returns numbers that can be set
beside the paper's (docs/DESIGN.md, "What the paper reports"):

* densities: :func:`pdf_f` (P_f of f = F/<F>), :func:`pdf_fx` (P_x of
  f_x = |F_x|/<|F_x|>), :func:`pdf_w` (Cartesian load P_w on rotated axes),
  :func:`pdf_st` (joint P_st of s and t/<t>), and the statics identity
  :func:`ratio_wx_Fx` (<w_x>/<|F_x|> = 2 exactly).

The paper's fits live in :mod:`edwards_full.fits` and the transforms between P_F and P_X in
:mod:`edwards_full.transforms`; both are re-exported here (``edwards_full.observables.fit_chicago``
and the rest keep working).
"""
from __future__ import annotations

import numpy as np

from .density import boundary_kde_1d, boundary_kde_bandwidth, kish_ess
from .fits import (bessel_moments, bessel_x_law, chicago_law, fit_bessel_x, fit_chicago, fit_powerlaw_low,
                   fit_psi_gaussian, fit_pst, fit_pw, fit_tail, pst_law, pw_law)
from .transforms import pf_from_px, pf_from_px_normalised, px_from_pf, px_from_pf_normalised

__all__ = [
    "pdf_f", "pdf_fx", "pdf_w", "pdf_st", "ratio_wx_Fx", "rotated_loads",
    "px_from_pf", "pf_from_px", "px_from_pf_normalised", "pf_from_px_normalised",
    "fit_chicago", "fit_tail", "fit_powerlaw_low", "fit_bessel_x", "fit_pw", "fit_pst",
    "fit_psi_gaussian", "chicago_law", "bessel_x_law", "pw_law", "pst_law", "bessel_moments",
]

# ----------------------------------------------------------------------------
# array-level density helpers
# ----------------------------------------------------------------------------

def _pdf_normalised(values: np.ndarray, weights: np.ndarray | None, edges: np.ndarray,
                    bandwidth_factor: float = 1.0) -> tuple[np.ndarray, float, float, float]:
    """Boundary-corrected density of ``values / <values>`` on the centres of ``edges``.

    Parameters
    ----------
    values : ndarray, shape (m,)
        Non-negative values (forces, loads).
    weights : ndarray, shape (m,) or None
        Non-negative weights (None: equal).
    edges : ndarray, shape (b + 1,)
        Uniform bin edges starting at 0, in units of the weighted mean.
    bandwidth_factor : float
        Multiplies the Kish/Scott bandwidth of :func:`density.boundary_kde_1d`.

    Returns
    -------
    P : ndarray, shape (b,)
        Density of the normalised variable (reflection at 0, so P(0) is not
        halved); integrates to the mass inside the grid.
    mean : float
        Weighted mean of ``values`` (the unit).
    n_eff : float
        Kish effective sample size of ``weights``.
    h : float
        Kernel bandwidth used, in normalised units.
    """
    v = np.asarray(values, float).ravel()
    w = np.ones_like(v) if weights is None else np.asarray(weights, float).ravel()
    edges = np.asarray(edges, float)
    if v.shape != w.shape:
        raise ValueError("values and weights must have the same length")
    if edges[0] != 0.0 or not np.allclose(np.diff(edges), edges[1] - edges[0]):
        raise ValueError("edges must be uniform and start at 0")
    mean = float(np.average(v, weights=w))
    x = v / mean
    P = boundary_kde_1d(x, w, edges, bandwidth_factor)
    return P, mean, kish_ess(w), boundary_kde_bandwidth(x, w, edges, bandwidth_factor)


def _hist_normalised(values: np.ndarray, weights: np.ndarray, edges: np.ndarray) -> tuple[np.ndarray, float]:
    """Weighted density histogram of ``values / <values>`` (mass outside the grid kept in the norm)."""
    mean = float(np.average(values, weights=weights))
    hist, _ = np.histogram(values / mean, bins=edges, weights=weights)
    return hist / (weights.sum() * np.diff(edges)), mean


# ----------------------------------------------------------------------------
# densities of a GrainSample
# ----------------------------------------------------------------------------

def pdf_f(sample, f_edges: np.ndarray, bandwidth_factor: float = 1.0) -> tuple[np.ndarray, float, float]:
    """P_f(f) of the normalised contact force f = F / <F>.

    Parameters
    ----------
    sample : GrainSample
        ``n`` grains with ``k`` weighted candidates; every contact carries its
        candidate's weight.
    f_edges : ndarray, shape (b + 1,)
        Uniform edges starting at 0.
    bandwidth_factor : float

    Returns
    -------
    P_f : ndarray, shape (b,)
        Reflection-corrected KDE (:func:`density.boundary_kde_1d`) on the bin centres.
    mean_F : float
        Weighted mean force <F>.
    n_eff : float
        Kish effective sample size of the 4 n k contact weights (the four
        contacts of a grain are correlated, so the independent count is lower).
    """
    F, _, w = sample.contacts()
    P, mean, n_eff, _ = _pdf_normalised(F, w, f_edges, bandwidth_factor)
    return P, mean, n_eff


def pdf_f_error(sample, f_edges: np.ndarray, n_grains: int, batches: int = 10,
                n_eff: float | None = None) -> np.ndarray:
    """Monte Carlo standard error of :func:`pdf_f` by batch means over blocks of grains.

    The grains are split into ``batches`` blocks by their index in the solver's population (row
    ``r`` is grain ``r % n_grains``: a grain's pooled iterations stay in one block, so their
    correlation is inside the batch); P_f of each block with the KDE bandwidth held at the full
    sample's (Scott's h ~ n_eff^(-1/5), so a block's factor is (n_eff_block / n_eff)^(1/5)), and the
    error of the mean is the blocks' standard deviation / sqrt(batches).  It holds the noise of the
    grains and their loads; the error of the law P(F | theta) that all grains share is not in it.

    Parameters
    ----------
    sample : GrainSample
    f_edges : ndarray, shape (b + 1,)
    n_grains : int
        Grains of the solver's population.
    batches : int
    n_eff : float, optional
        The whole sample's Kish size (:func:`pdf_f`'s third value), if already computed.

    Returns
    -------
    ndarray, shape (b,)
        NaN where fewer than 2 blocks hold grains.
    """
    if n_eff is None:
        _, _, n_eff = pdf_f(sample, f_edges)
    block = (np.arange(sample.n) % max(int(n_grains), 1)) * batches // max(int(n_grains), 1)
    rows = []
    for b in range(batches):
        sub = sample.subset(block == b)
        if sub.n == 0:
            continue
        _, _, w = sub.contacts()
        n_b = float(w.sum() ** 2 / np.sum(w * w)) if np.any(w > 0) else 0.0
        if not n_b > 0 or not n_eff > 0:
            continue
        rows.append(pdf_f(sub, f_edges, bandwidth_factor=(n_b / n_eff) ** 0.2)[0])
    if len(rows) < 2:
        return np.full(f_edges.size - 1, np.nan)
    return np.std(np.asarray(rows), axis=0, ddof=1) / np.sqrt(len(rows))


def pdf_fx(sample, fx_edges: np.ndarray, bandwidth_factor: float = 1.0) -> tuple[np.ndarray, float, float]:
    """P_x(f_x) of f_x = |F cos theta| / <|F cos theta|>.

    Parameters
    ----------
    sample : GrainSample
    fx_edges : ndarray, shape (b + 1,)
        Uniform edges starting at 0.
    bandwidth_factor : float

    Returns
    -------
    P_fx : ndarray, shape (b,)
        Reflection-corrected KDE on the bin centres (the K_0 singularity at 0
        is smoothed over the bandwidth).
    mean_Fx : float
        Weighted <|F_x|>.
    n_eff : float
        Kish effective sample size of the contact weights.
    """
    F, th, w = sample.contacts()
    P, mean, n_eff, _ = _pdf_normalised(np.abs(F * np.cos(th)), w, fx_edges, bandwidth_factor)
    return P, mean, n_eff


def rotated_loads(sample, phi: float) -> tuple[np.ndarray, np.ndarray]:
    """Loads each grain bears on the axes rotated by ``phi``.

    w'_x = sum over contacts with cos(theta - phi) > 0 of F cos(theta - phi);
    w'_y likewise with phi + pi/2.  At phi = 0 they equal ``sample.w_x``,
    ``sample.w_y`` by statics.

    Parameters
    ----------
    sample : GrainSample
    phi : float

    Returns
    -------
    wx, wy : ndarray, shape (n, k)
    """
    F = sample.forces()                                   # (n, k, 4)
    cx = np.clip(np.cos(sample.theta - phi), 0.0, None)   # (n, 4)
    cy = np.clip(np.sin(sample.theta - phi), 0.0, None)   # cos(theta - phi - pi/2)
    # einsum: no (n, k, 4) temporaries, a fixed order of summation over the 4 contacts
    return np.einsum("nkc,nc->nk", F, cx), np.einsum("nkc,nc->nk", F, cy)


def pdf_w(sample, rotations: np.ndarray, w_edges: np.ndarray, method: str = "hist",
          bandwidth_factor: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Cartesian load law P_w(w) on rotated axes, x' and y' pooled.

    Parameters
    ----------
    sample : GrainSample
    rotations : ndarray, shape (n_rot,)
        Rotation angles phi of the axes (radians).
    w_edges : ndarray, shape (n_w + 1,)
        Edges in w / <w>, starting at 0.
    method : {"hist", "kde"}
        ``hist`` (default): weighted density histogram, unbiased bin averages
        (P_w(0) ~ 0 at phi = 0 is kept; finite for rotated axes).  ``kde``:
        :func:`density.boundary_kde_1d` (reflection at 0; smooths the w^3 rise).

    Returns
    -------
    P_w : ndarray, shape (n_rot, n_w)
    mean_w : ndarray, shape (n_rot,)
        Weighted mean of the pooled loads (un-normalised).
    """
    if method not in ("hist", "kde"):
        raise ValueError(f"unknown method {method!r}; choose 'hist' or 'kde'")
    rotations = np.atleast_1d(np.asarray(rotations, float))
    w_edges = np.asarray(w_edges, float)
    wt = np.concatenate([sample.weight.ravel(), sample.weight.ravel()])
    out = np.empty((rotations.size, w_edges.size - 1))
    means = np.empty(rotations.size)
    for i, phi in enumerate(rotations):  # a handful of rotations; vectorised over grains
        wx, wy = rotated_loads(sample, phi)
        vals = np.concatenate([wx.ravel(), wy.ravel()])
        if method == "hist":
            out[i], means[i] = _hist_normalised(vals, wt, w_edges)
        else:
            out[i], means[i], _, _ = _pdf_normalised(vals, wt, w_edges, bandwidth_factor)
    return out, means


def pdf_st(sample, s_edges: np.ndarray, t_edges: np.ndarray) -> np.ndarray:
    """Joint weighted density of s and t / <t> (histogram).

    Parameters
    ----------
    sample : GrainSample
    s_edges : ndarray, shape (n_s + 1,)
    t_edges : ndarray, shape (n_t + 1,)
        Edges in t / <t>.

    Returns
    -------
    P_st : ndarray, shape (n_s, n_t)
        Density normalised by the total weight (mass outside the grid is not
        redistributed).
    """
    s, t, w = sample.s.ravel(), sample.t.ravel(), sample.weight.ravel()
    tn = t / np.average(t, weights=w)
    H, _, _ = np.histogram2d(s, tn, bins=[s_edges, t_edges], weights=w)
    return H / (w.sum() * np.diff(s_edges)[:, None] * np.diff(t_edges)[None, :])


def ratio_wx_Fx(sample) -> float:
    """<w_x> / <|F_x|> (paper: 2.0; exactly 2 by statics).

    Each grain's right-hemisphere sum of F cos(theta) and left-hemisphere sum
    of -F cos(theta) both equal w_x, so its four |F_x| sum to 2 w_x and the
    contact mean is <w_x>/2.

    Parameters
    ----------
    sample : GrainSample

    Returns
    -------
    float
    """
    F, th, w = sample.contacts()
    return float(np.average(sample.w_x, weights=sample.weight) / np.average(np.abs(F * np.cos(th)), weights=w))
