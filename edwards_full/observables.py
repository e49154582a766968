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

import math
from typing import Callable, Iterator, Sequence

import numpy as np

from . import kernels
from .density import (_dot, _subsample_for_bandwidth, kde_of_histogram, kish_ess, scaled_boundary_kde,
                      uniform_histogram, uniform_histogram_2d)
from .fits import (bessel_moments, bessel_x_law, chicago_law, fit_bessel_x, fit_chicago, fit_powerlaw_low,
                   fit_psi_gaussian, fit_pst, fit_pw, fit_tail, pst_law, pw_law)
from .population import CONTACT_CHUNK, GrainSample
from .transforms import pf_from_px, pf_from_px_normalised, px_from_pf, px_from_pf_normalised

__all__ = [
    "pdf_f", "pdf_fx", "pdf_w", "pdf_st", "ratio_wx_Fx", "rotated_loads", "contact_mean", "contact_sums",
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
    if v.shape != w.shape:
        raise ValueError("values and weights must have the same length")
    edges = _kde_edges(edges)
    mean = float(_dot(v, w) / np.sum(w))
    P, h = scaled_boundary_kde(v, w, edges, mean, bandwidth_factor)
    return P, mean, kish_ess(w), h


def _kde_edges(edges: np.ndarray) -> np.ndarray:
    """``edges`` as floats, checked: the boundary KDE's grid is uniform and starts at 0."""
    edges = np.asarray(edges, float)
    if edges[0] != 0.0 or not np.allclose(np.diff(edges), edges[1] - edges[0]):
        raise ValueError("edges must be uniform and start at 0")
    return edges


def _pdf_of_chunks(chunks: Callable[[], Iterator[tuple[np.ndarray, np.ndarray]]], edges: np.ndarray,
                   bandwidth_factor: float = 1.0,
                   reference_n_eff: float | None = None) -> tuple[np.ndarray, float, float, float]:
    """:func:`_pdf_normalised` of values given a chunk at a time (``chunks()`` iterates them, twice).

    Two passes, no array of all the values: the weighted mean first, then the histogram of
    ``values / mean`` and the bandwidth's strided subsample (the same values as the flat
    function's).  ``edges``: uniform, starting at 0.  ``reference_n_eff``: hold Scott's
    bandwidth (~ n_eff^(-1/5)) at a sample of that Kish size's, multiplying the factor by
    (n_eff / reference_n_eff)^(1/5).  No positive weight: NaN density, n_eff 0.
    """
    sw = sww = swv = 0.0
    m = 0
    for v, w in chunks():
        swv, sw, sww, m = swv + _dot(v, w), sw + float(w.sum()), sww + _dot(w, w), m + v.size
    if not sww > 0:
        return _no_pdf(edges)
    mean = swv / sw
    stride = _subsample_for_bandwidth(m).step or 1
    hist = np.zeros(edges.size - 1)
    sub_v, sub_w, offset = [], [], 0
    for v, w in chunks():
        hist += uniform_histogram(v, w, edges, mean)
        first = -offset % stride  # the flat values 0, stride, 2 stride, ... of the whole sample
        sub_v.append(v[first::stride] / mean), sub_w.append(w[first::stride])
        offset += v.size
    P, n_eff, h = _kde_finish(hist, sw, sww, m, np.concatenate(sub_v), np.concatenate(sub_w), edges,
                              bandwidth_factor, reference_n_eff)
    return P, mean, n_eff, h


def _contact_pdf(sample, quantity: str, edges: np.ndarray, bandwidth_factor: float = 1.0,
                 reference_n_eff: float | None = None) -> tuple[np.ndarray, float, float, float]:
    """:func:`_pdf_normalised` of q / <q> over every candidate contact of ``sample`` (q: F or |F_x|).

    A 4-contact sample bins its contacts in the kernels' two passes
    (:func:`edwards_full.kernels.contact_histogram`) and takes the bandwidth's strided subsample by
    index; a coordination mix goes through its contacts block by block (:func:`_pdf_of_chunks`).
    ``edges``: uniform, from 0.  Returns (P, mean, n_eff, h).
    """
    if not isinstance(sample, GrainSample):
        return _pdf_of_chunks(lambda: sample.contact_chunks(quantity), edges, bandwidth_factor, reference_n_eff)
    edges = _kde_edges(edges)
    n_bins, dx = edges.size - 1, float(edges[1] - edges[0])
    chunk = max(1, CONTACT_CHUNK // (4 * sample.k))  # grains a numpy chunk
    hist, mean, sw, sww = kernels.contact_histogram(sample, n_bins, 1.0 / dx, chunk, quantity)
    if not sww > 0:
        return _no_pdf(edges)
    m = 4 * sample.n * sample.k
    index = np.arange(*_subsample_for_bandwidth(m).indices(m))
    v = kernels.contact_values(sample, index, quantity) / mean
    P, n_eff, h = _kde_finish(hist[:n_bins], sw, sww, m, v, sample.weight.ravel()[index // 4], edges,
                              bandwidth_factor, reference_n_eff)
    return P, mean, n_eff, h


def _no_pdf(edges: np.ndarray) -> tuple[np.ndarray, float, float, float]:
    """What a contact law of no positive weight is: NaN density and mean, n_eff 0, NaN bandwidth."""
    return np.full(edges.size - 1, np.nan), float("nan"), 0.0, float("nan")


def _kde_finish(hist: np.ndarray, sw: float, sww: float, m: int, sub_v: np.ndarray, sub_w: np.ndarray,
                edges: np.ndarray, bandwidth_factor: float,
                reference_n_eff: float | None) -> tuple[np.ndarray, float, float]:
    """(P, n_eff, h) of a contact law from its histogram, its weight sums and the subsample of its m values:
    Kish's n_eff, the factor held at ``reference_n_eff``'s bandwidth, :func:`density.kde_of_histogram`."""
    n_eff = sw * sw / sww
    if reference_n_eff is not None:
        bandwidth_factor *= (n_eff / reference_n_eff) ** 0.2
    P, h = kde_of_histogram(hist, sw, sub_v, sub_w, edges, bandwidth_factor, min(n_eff, m))
    return P, n_eff, h


def _hist_normalised(chunks: Callable[[], Iterator[tuple[np.ndarray, np.ndarray]]],
                     edges: np.ndarray) -> tuple[np.ndarray, float]:
    """Weighted density histogram of values / <values> given a chunk at a time (``chunks()`` iterates the
    (values, weights) twice: the mean, then the bins); the mass outside the grid is kept in the norm.
    ``edges``: any increasing ones (uniform ones are binned by :func:`density.uniform_histogram`)."""
    sw = swv = 0.0
    for v, w in chunks():
        swv, sw = swv + _dot(v, w), sw + float(w.sum())
    mean = swv / sw
    hist = np.zeros(edges.size - 1)
    uniform = np.allclose(np.diff(edges), edges[1] - edges[0])
    for v, w in chunks():
        hist += uniform_histogram(v, w, edges, mean) if uniform else np.histogram(v / mean, bins=edges, weights=w)[0]
    return hist / (sw * np.diff(edges)), mean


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
    P, mean, n_eff, _ = _contact_pdf(sample, "F", f_edges, bandwidth_factor)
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
        if sub.n == 0 or not n_eff > 0:
            continue
        P, _, n_b, _ = _contact_pdf(sub, "F", f_edges, reference_n_eff=n_eff)
        if n_b > 0:
            rows.append(P)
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
    P, mean, n_eff, _ = _contact_pdf(sample, "Fx", fx_edges, bandwidth_factor)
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
    if not isinstance(sample, GrainSample):  # a coordination mix: its forces padded to the largest z
        cx, cy = _axis_cosines(sample.theta, phi)
        F = sample.forces()
        return np.einsum("nkc,nc->nk", F, cx), np.einsum("nkc,nc->nk", F, cy)
    return _loads_on_axes(sample, _axis_sums(sample, phi), slice(None))


def _axis_cosines(theta: np.ndarray, phi: float,
                  trig: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """max(cos(theta - phi), 0) and max(sin(theta - phi), 0) (= cos(theta - phi - pi/2)): a contact's share of the
    load on the rotated x' and y' axes, shape of ``theta``; ``trig``: (cos theta, sin theta), kept across
    rotations (the angle-difference formulas then need no transcendental per contact)."""
    c, s = (np.cos(theta), np.sin(theta)) if trig is None else trig
    cp, sp = math.cos(phi), math.sin(phi)
    return np.clip(c * cp + s * sp, 0.0, None), np.clip(s * cp - c * sp, 0.0, None)


def _axis_sums(sample, phi: float, trig: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, ...]:
    """Per grain, (C_x, D_x, C_y, D_y), shape (n,) each: F = t (c + s d) / 2 is linear in the load, so the load on
    an axis is too, w' = t (C + s D) / 2 with C, D the sums of c, d times the contacts' shares."""
    st = sample.statics
    out = []
    for a in _axis_cosines(st.theta, phi, trig):
        out += [np.einsum("nc,nc->n", st.c, a), np.einsum("nc,nc->n", st.d, a)]
    return tuple(out)


def _loads_on_axes(sample, sums: tuple[np.ndarray, ...], rows: slice) -> tuple[np.ndarray, np.ndarray]:
    """w'_x, w'_y of the grains ``rows`` from :func:`_axis_sums`, shape (m, k) each."""
    Cx, Dx, Cy, Dy = (a[rows, None] for a in sums)
    s, t = sample.s[rows], sample.t[rows]
    return 0.5 * t * (Cx + s * Dx), 0.5 * t * (Cy + s * Dy)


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
    out = np.empty((rotations.size, w_edges.size - 1))
    means = np.empty(rotations.size)
    W = sample.weight
    four = isinstance(sample, GrainSample)
    uniform = np.allclose(np.diff(w_edges), w_edges[1] - w_edges[0])
    if four:  # cos, sin of the angles once; per grain sum W t, sum W t s: the loads' mean with no pass over them
        trig = (np.cos(sample.theta), np.sin(sample.theta))
        Wt, Wts = np.einsum("nk,nk->n", W, sample.t), np.einsum("nk,nk,nk->n", W, sample.t, sample.s)
    for i, phi in enumerate(rotations):  # a handful of rotations; vectorised over grains
        if method == "hist" and four and uniform:  # loads t (C + s D) / 2 binned as they are made
            Cx, Dx, Cy, Dy = _axis_sums(sample, phi, trig)
            total = 2.0 * float(W.sum())
            means[i] = 0.5 * float(np.einsum("n,n->", Cx + Cy, Wt) + np.einsum("n,n->", Dx + Dy, Wts)) / total
            step = max(1, CONTACT_CHUNK // sample.k)
            hist = sum(kernels.load_histogram(sample.s, sample.t, W, C, D, means[i], float(w_edges[0]),
                                              float(w_edges[-1]), w_edges.size - 1, step)
                       for C, D in ((Cx, Dx), (Cy, Dy)))
            out[i] = hist / (total * np.diff(w_edges))
        elif method == "hist":
            wx, wy = rotated_loads(sample, phi)
            out[i], means[i] = _hist_normalised(lambda: ((v.ravel(), W.ravel()) for v in (wx, wy)), w_edges)
        else:
            wx, wy = rotated_loads(sample, phi)
            wt = np.concatenate([sample.weight.ravel(), sample.weight.ravel()])
            out[i], means[i], _, _ = _pdf_normalised(np.concatenate([wx.ravel(), wy.ravel()]), wt, w_edges,
                                                     bandwidth_factor)
    return out, means


def pdf_st(sample, s_edges: np.ndarray, t_edges: np.ndarray) -> np.ndarray:
    """Joint weighted density of s and t / <t> (histogram).

    Parameters
    ----------
    sample : GrainSample
    s_edges : ndarray, shape (n_s + 1,)
        Uniform.
    t_edges : ndarray, shape (n_t + 1,)
        Uniform edges in t / <t>.

    Returns
    -------
    P_st : ndarray, shape (n_s, n_t)
        Density normalised by the total weight (mass outside the grid is not
        redistributed).
    """
    s, t, w = sample.s.ravel(), sample.t.ravel(), sample.weight.ravel()
    tn = t / np.average(t, weights=w)
    H = uniform_histogram_2d(s, tn, w, s_edges, t_edges)
    return H / (w.sum() * np.diff(s_edges)[:, None] * np.diff(t_edges)[None, :])


def ratio_wx_Fx(sample, mean_Fx: float | None = None) -> float:
    """<w_x> / <|F_x|> (paper: 2.0; exactly 2 by statics).

    Each grain's right-hemisphere sum of F cos(theta) and left-hemisphere sum
    of -F cos(theta) both equal w_x, so its four |F_x| sum to 2 w_x and the
    contact mean is <w_x>/2.

    Parameters
    ----------
    sample : GrainSample
    mean_Fx : float, optional
        <|F_x|> of the contacts where already computed (:func:`pdf_fx`'s second value).

    Returns
    -------
    float
    """
    mean_Fx = contact_mean(sample, "Fx") if mean_Fx is None else mean_Fx
    return float(np.average(sample.w_x, weights=sample.weight) / mean_Fx)


def contact_sums(sample, quantity: str = "F") -> tuple[float, float]:
    """(sum of w q, sum of w) over every candidate contact of ``sample``, each carrying its candidate's
    weight: the parts of :func:`contact_mean`, to be added over several samples (a pool's iterations).

    Parameters
    ----------
    sample : GrainSample or a z-sample (its :meth:`contact_chunks`)
    quantity : {"F", "Fx", "F_over_t"}

    Returns
    -------
    (float, float)
    """
    if isinstance(sample, GrainSample):  # q summed over a candidate's 4 contacts: t (sum c + s sum d) / 2
        st = sample.statics
        c, d = kernels.contact_maps(st.theta, st.c, st.d, "Fx" if quantity == "Fx" else "F")
        G = 0.5 * (c.sum(axis=1)[:, None] + sample.s * d.sum(axis=1)[:, None])
        if quantity != "F_over_t":
            G *= sample.t
        return float(np.einsum("nk,nk->", sample.weight, G)), 4.0 * float(sample.weight.sum())
    sums = np.array([(_dot(v, w), w.sum()) for v, w in sample.contact_chunks(quantity)]).sum(axis=0)
    return float(sums[0]), float(sums[1])


def contact_mean(sample, quantity: str = "F") -> float:
    """The contact-weighted mean of ``quantity`` (:meth:`GrainSample.contact_chunks`: F, Fx or F_over_t).

    Parameters
    ----------
    sample : GrainSample
    quantity : {"F", "Fx", "F_over_t"}

    Returns
    -------
    float
    """
    swq, sw = contact_sums(sample, quantity)
    return float(swq / sw)
