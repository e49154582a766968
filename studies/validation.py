"""Validity of the Mean Structure Approximation: the spread of Upsilon at fixed (s, t).

    python -m studies.validation --out data/validation.nc --figures data/figures_validation
    python -m studies.validation --quick --out /tmp/v.nc --figures /tmp/figs      # < 2 minutes

The Discussion of Metzger (PRE 70, 051303, 2004), "Validity of the MSA", tests
Eq. (MSAstatement), Upsilon(w, theta) ~ Upsilon_bar(w), by computing
Upsilon(s, t, theta) of Eq. (Ups1) for fabric configurations stable at fixed
(s, t) from the MSTE's law, and plots the conditional PDF P(Upsilon | s, t)
(Figs. prob_ups_s0, prob_ups_s06).  This study does the same from a converged
MSTE solution (``msa-1``) and from a converged *full* solution (``full``) of
the paper's scene.

Definitions
-----------
* For each s in {0, 0.6}, fabric configurations theta = (theta_1..theta_4)
  are drawn from the scene's fabric (:func:`edwards_full.fabric.sample_fabric`)
  and kept when stable at s, ``s_lo(theta) <= s <= s_hi(theta)``
  (:func:`edwards_full.statics.solve_grains`), until ``n_draws`` are kept.
  Stability does not depend on t, so the same draws serve every t at that s,
  and (common random numbers) both solutions.
* t is in units of <t> (the paper's values 1/10 .. 10; the scene's stress has
  <t> = <w_x> + <w_y> = 1, so these are also force units of the solutions);
  the contact forces are ``F = (t/2)(c + s d)`` (:meth:`GrainStatics.forces`).
* ``log Upsilon(s, t, theta) = 0.5 * sum_beta log P(F_beta | theta_beta)``,
  with ``P(F | theta)`` the solution's conditional law
  (:func:`edwards_full.io.density_from_dataset`, natural log, 1/force units),
  evaluated at the reduced angle of the law's symmetry.  Eq. (Ups1) has the
  joint ``P_Ftheta = P(F | theta) P_theta(theta)``; the theta-only factor
  ``prod_beta P_theta(theta_beta)^(1/2)`` is left out.  For the paper's
  quartered isotropy with a flat collapsed angle law, ``P_theta = 1/(2 pi)``
  and the factor is the constant (2 pi)^-2, which cancels in
  Upsilon / Upsilon_bar.  (Under the *exact* fabric protocol the collapsed
  angle law of the steric-exclusion fabric is not flat, but any factor that
  depends on theta alone is absorbed by the fabric partition factor G(theta)
  and cancels in p(w | theta): it is no part of the MSA's error either.)
* ``Upsilon_bar(s, t)`` is the mean of Upsilon over the draws (the average
  over the stable fabric configurations at that s).
* ``shape ratio``: ``Upsilon(s, t, theta) / Upsilon(s, 1, theta)``, divided by
  its mean over the draws.  A theta-only factor cancels in it, so its spread
  is the part of the theta dependence of Upsilon that the MSA cannot absorb
  into G(theta) (the MSA is exact along t iff it is 1 for every draw).

Output (one NetCDF-4 file, CF-style long_name / units)
-------------------------------------------------------
Dimensions: ``solution`` (method of each solution, e.g. "msa-1", "full"),
``s`` (0, 0.6), ``t`` (the 19 values 1/10 .. 1/2, 1, 2 .. 10; entries of
s = 0.6 at t = 9, 10 are NaN, not computed: ``t_computed``), ``ratio_bin``
(log-spaced Upsilon/Upsilon_bar bins, 1e-3 .. 1e2, 40 per decade; edges in
``ratio_edge``), ``log10_upsilon_bin`` (log10 Upsilon bins, -30 .. 5, 100 per
decade; edges in ``log10_upsilon_edge``), ``quantile`` (0, 0.01, 0.25, 0.5,
0.75, 0.99, 1).  Variables: ``pdf_ratio`` (dP/dr, r = Upsilon/Upsilon_bar),
``pdf_log10_ratio`` (dP/dlog10 r), ``pdf_log10_upsilon`` (dP/dlog10 Upsilon),
``upsilon_bar``, ``log_upsilon_bar``, ``ratio_quantile`` (+ ``_err``: the
standard error from 10 blocks of draws, NaN for min and max), ``shape_quantile``,
``frac_within_2`` / ``frac_within_3`` (fraction of draws with
1/2 <= r <= 2, 1/3 <= r <= 3), ``mode_ratio`` (peak of dP/dlog10 r),
``frac_outside_ratio_grid``, ``frac_contacts_in_tail`` (fraction of the draws'
contact forces beyond the law's tail start, where P(F | theta) is its exponential
continuation; with ``x_tail_force``, ``tail_slope`` per solution),
``overlap_next_t`` (overlap coefficient of P(log10 Upsilon | s, t) with that of the
next larger t: how distinct neighbouring t are), ``n_draws`` / ``n_fabric_tried`` /
``stable_fraction`` per s, and per solution its ``solution_converged``,
``solution_n_grains``, ``solution_seed``.  Attrs: seed, wall times, scene.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
import warnings
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import xarray as xr
from matplotlib import ticker

from edwards_full import Scene, SolverConfig, solve
from edwards_full import fabric as fabric_mod
from edwards_full import statics as statics_mod
from edwards_full.density import DensityEstimate
from edwards_full.io import density_from_dataset, read, write
from edwards_full.plots import new_figure, save_figure

__all__ = ["S_VALUES", "T_VALUES", "T_ALL", "StableDraws", "UpsilonDraws", "draw_stable", "log_upsilon",
           "upsilon_draws", "summarize", "run_study", "plot_study", "main"]

# the paper's values (captions of Figs. prob_ups_s0 and prob_ups_s06), t in units of <t>
_SMALL_T = tuple(1.0 / k for k in range(10, 1, -1))  # 1/10 .. 1/2
T_VALUES: dict[float, tuple[float, ...]] = {
    0.0: _SMALL_T + (1.0,) + tuple(float(k) for k in range(2, 11)),
    0.6: _SMALL_T + (1.0,) + tuple(float(k) for k in range(2, 9)),
}
S_VALUES = tuple(T_VALUES)
T_ALL = T_VALUES[0.0]
QUANTILES = (0.0, 0.01, 0.25, 0.5, 0.75, 0.99, 1.0)
RATIO_EDGES = np.logspace(-3.0, 2.0, 5 * 40 + 1)
LOG10_UPS_EDGES = np.linspace(-30.0, 5.0, 35 * 100 + 1)
N_BLOCKS = 10


# -- draws ------------------------------------------------------------------------------
@dataclass
class StableDraws:
    """Fabric configurations stable at one s.

    Attributes
    ----------
    s : float
    statics : GrainStatics
        The kept grains (``n`` of them), every one stable at ``s``.
    n_tried : int
        Fabric configurations drawn to keep ``n`` (``n / n_tried`` estimates Psi_bar(s)).
    """

    s: float
    statics: statics_mod.GrainStatics
    n_tried: int

    @property
    def n(self) -> int:
        return self.statics.n

    @property
    def theta(self) -> np.ndarray:
        return self.statics.theta


def draw_stable(fab, s: float, n_draws: int, rng: np.random.Generator, batch: int = 200_000) -> StableDraws:
    """Draw fabric configurations from ``fab`` until ``n_draws`` are stable at ``s``.

    Parameters
    ----------
    fab : edwards_full.scene.Fabric
    s : float
        Load anisotropy in [-1, 1].
    n_draws : int
    rng : numpy.random.Generator
    batch : int
        Largest number of configurations drawn at once (bounds the memory).

    Returns
    -------
    StableDraws
        The first ``n_draws`` stable configurations, in the order drawn.
    """
    if n_draws < 1:
        raise ValueError(f"n_draws must be >= 1, got {n_draws}")
    kept, have, tried = [], 0, 0
    rate = None
    while have < n_draws:
        need = n_draws - have
        m = batch if rate is None else int(min(batch, max(1024, 1.2 * need / max(rate, 1e-4))))
        theta = fabric_mod.sample_fabric(fab, m, rng)
        st = statics_mod.solve_grains(theta)
        ok = st.stable & (st.s_lo <= s) & (s <= st.s_hi)
        idx = np.nonzero(ok)[0]
        if idx.size > need:  # keep the first ones in draw order; count only the configurations used
            tried += int(idx[need - 1]) + 1
            idx = idx[:need]
        else:
            tried += m
        kept.append(st.subset(idx))
        have += idx.size
        rate = have / tried if have else 1e-4
    parts = kept
    st = statics_mod.GrainStatics(*(np.concatenate([getattr(p, a) for p in parts])
                                    for a in ("theta", "c", "d", "s_lo", "s_hi")))
    return StableDraws(float(s), st, tried)


def log_upsilon(dens: DensityEstimate, draws: StableDraws, t: float, mean_t: float = 1.0) -> np.ndarray:
    """``0.5 * sum_beta log P(F_beta | theta_beta)`` for every draw at (draws.s, t).

    Parameters
    ----------
    dens : DensityEstimate
        The solution's law P(F | theta_reduced).
    draws : StableDraws
    t : float
        Load trace in units of <t>.
    mean_t : float
        <t> of the solution's scene in force units (1 for the paper's scene).

    Returns
    -------
    ndarray, shape (n,)
        Natural log of Upsilon (the theta-only factor left out; see the module notes).
    """
    st = draws.statics
    n = st.n
    F = st.forces(np.full(n, draws.s), np.full(n, t * mean_t))
    rows = dens.theta_index(dens.symmetry.reduce(st.theta))
    return 0.5 * dens.log_pdf_rows(F, rows).sum(axis=1)


def _logmeanexp(a: np.ndarray, axis: int = -1) -> np.ndarray:
    m = np.max(a, axis=axis, keepdims=True)
    return np.squeeze(m, axis) + np.log(np.mean(np.exp(a - m), axis=axis))


@dataclass
class UpsilonDraws:
    """Upsilon of the same stable draws at several t.

    Attributes
    ----------
    s : float
    t : ndarray, shape (n_t,)
    log_upsilon : ndarray, shape (n_t, n)
    log_upsilon_bar : ndarray, shape (n_t,)
        log of the mean of Upsilon over the draws.
    draws : StableDraws
    """

    s: float
    t: np.ndarray
    log_upsilon: np.ndarray
    log_upsilon_bar: np.ndarray
    draws: StableDraws

    @property
    def upsilon(self) -> np.ndarray:
        return np.exp(self.log_upsilon)

    @property
    def upsilon_bar(self) -> np.ndarray:
        return np.exp(self.log_upsilon_bar)

    @property
    def ratio(self) -> np.ndarray:
        """Upsilon / Upsilon_bar, shape (n_t, n)."""
        return np.exp(self.log_upsilon - self.log_upsilon_bar[:, None])


def upsilon_draws(dens: DensityEstimate, scene: Scene, s: float, t_values: Sequence[float],
                  n_draws: int | None = None, rng: np.random.Generator | None = None, *,
                  draws: StableDraws | None = None) -> UpsilonDraws:
    """Upsilon(s, t, theta) for ``n_draws`` fabric configurations stable at ``s``, at every t.

    Parameters
    ----------
    dens : DensityEstimate
        The solution's law (:func:`edwards_full.io.density_from_dataset`).
    scene : Scene
        Its scene: the fabric to draw from and <t> (the unit of ``t_values``).
    s : float
    t_values : sequence of float
        In units of <t>.
    n_draws : int, optional
        Number of stable configurations (needed unless ``draws`` is given).
    rng : numpy.random.Generator, optional
        Needed unless ``draws`` is given.
    draws : StableDraws, optional
        Reuse these draws (e.g. the same ones for another solution).

    Returns
    -------
    UpsilonDraws
    """
    if draws is None:
        if n_draws is None or rng is None:
            raise ValueError("give n_draws and rng, or draws")
        draws = draw_stable(scene.fabric, s, n_draws, rng)
    elif not math.isclose(draws.s, s):
        raise ValueError(f"draws are stable at s = {draws.s}, not {s}")
    t = np.asarray(t_values, float)
    logU = np.stack([log_upsilon(dens, draws, float(tt), scene.stress.mean_t) for tt in t])
    return UpsilonDraws(float(s), t, logU, _logmeanexp(logU, axis=1), draws)


# -- summaries ----------------------------------------------------------------------------
def summarize(ud: UpsilonDraws, dens: DensityEstimate | None = None, mean_t: float = 1.0) -> dict[str, np.ndarray]:
    """Histograms and quantiles of one solution's Upsilon at one s (arrays over ud.t).

    With ``dens``, also the fraction of the draws' contact forces that lie beyond the start of the
    law's exponential tail continuation (``dens.x_tail``): where it is large, Upsilon probes the
    extrapolated tail rather than the sampled law.
    """
    n_t, n = ud.log_upsilon.shape
    log_r = ud.log_upsilon - ud.log_upsilon_bar[:, None]
    r = np.exp(log_r)
    q = np.asarray(QUANTILES)
    dr, dlog_r = np.diff(RATIO_EDGES), np.diff(np.log10(RATIO_EDGES))
    dlog_u = np.diff(LOG10_UPS_EDGES)
    out: dict[str, np.ndarray] = {
        "pdf_ratio": np.empty((n_t, dr.size)), "pdf_log10_ratio": np.empty((n_t, dr.size)),
        "pdf_log10_upsilon": np.empty((n_t, dlog_u.size)),
        "ratio_quantile": np.quantile(r, q, axis=1).T, "ratio_quantile_err": np.full((n_t, q.size), np.nan),
        "frac_within_2": np.mean((r >= 0.5) & (r <= 2.0), axis=1),
        "frac_within_3": np.mean((r >= 1 / 3) & (r <= 3.0), axis=1),
        "frac_outside_ratio_grid": np.mean((r < RATIO_EDGES[0]) | (r > RATIO_EDGES[-1]), axis=1),
        "mode_ratio": np.empty(n_t), "upsilon_bar": ud.upsilon_bar, "log_upsilon_bar": ud.log_upsilon_bar,
        "shape_quantile": np.full((n_t, q.size), np.nan), "frac_contacts_in_tail": np.full(n_t, np.nan),
    }
    if dens is not None:
        st = ud.draws.statics
        g = st.ray(np.full(st.n, ud.s))  # forces per unit t
        out["frac_contacts_in_tail"] = np.array([np.mean(g * (t * mean_t) > dens.x_tail * dens.scale) for t in ud.t])
    log10_u = ud.log_upsilon / math.log(10.0)
    for i in range(n_t):
        h, _ = np.histogram(r[i], bins=RATIO_EDGES)
        out["pdf_ratio"][i] = h / (n * dr)
        out["pdf_log10_ratio"][i] = h / (n * dlog_r)
        centres = np.sqrt(RATIO_EDGES[1:] * RATIO_EDGES[:-1])
        out["mode_ratio"][i] = centres[int(np.argmax(h))]
        hu, _ = np.histogram(log10_u[i], bins=LOG10_UPS_EDGES)
        out["pdf_log10_upsilon"][i] = hu / (n * dlog_u)
    # standard error of the inner quantiles from N_BLOCKS blocks of draws (extremes: no SE)
    if n >= 20 * N_BLOCKS:
        m = n // N_BLOCKS
        inner = (q > 0) & (q < 1)
        blocks = np.stack([np.quantile(r[:, b * m:(b + 1) * m], q[inner], axis=1).T for b in range(N_BLOCKS)])
        out["ratio_quantile_err"][:, inner] = blocks.std(axis=0, ddof=1) / math.sqrt(N_BLOCKS)
    # theta-only factors cancel in Upsilon(t)/Upsilon(1): the part of the spread the MSA cannot absorb
    one = np.nonzero(np.isclose(ud.t, 1.0))[0]
    if one.size:
        rel = ud.log_upsilon - ud.log_upsilon[one[0]][None, :]
        rel = rel - _logmeanexp(rel, axis=1)[:, None]
        out["shape_quantile"] = np.quantile(np.exp(rel), q, axis=1).T
    return out


def _centres_log(edges: np.ndarray) -> np.ndarray:
    return np.sqrt(edges[1:] * edges[:-1])


def _var(dims, data, long_name: str, units: str = "1", **attrs) -> xr.Variable:
    return xr.Variable(dims, np.asarray(data), attrs={"long_name": long_name, "units": units, **attrs})


def run_study(solutions: Mapping[str, xr.Dataset], n_draws: int, seed: int = 0,
              t_values: Mapping[float, Sequence[float]] | None = None,
              timings: Mapping[str, float] | None = None) -> xr.Dataset:
    """Upsilon statistics of every solution at the paper's (s, t).

    Parameters
    ----------
    solutions : mapping of str to xarray.Dataset
        Label (e.g. "msa-1", "full") -> solution dataset (same scene for all).
    n_draws : int
        Stable fabric configurations per s (shared by all t and all solutions).
    seed : int
        Root seed of the draws: ``SeedSequence(seed).spawn(len(s))``, one per s.
    t_values : mapping of s to t values, optional
        Default :data:`T_VALUES` (the paper's).
    timings : mapping, optional
        Wall times recorded in the attrs.

    Returns
    -------
    xarray.Dataset (layout in the module docstring)
    """
    t_values = dict(T_VALUES if t_values is None else t_values)
    labels = list(solutions)
    scenes = {lab: Scene.from_json(ds.attrs["scene"]) for lab, ds in solutions.items()}
    scene = scenes[labels[0]]
    for lab, sc in scenes.items():
        if sc != scene:
            raise ValueError(f"solution {lab!r} has another scene than {labels[0]!r}; Upsilon compares like with like")
    dens = {lab: density_from_dataset(ds) for lab, ds in solutions.items()}
    s_vals = list(t_values)
    t_all = np.array(sorted({float(t) for ts in t_values.values() for t in ts}))
    ns, nt, nsol, nq = len(s_vals), t_all.size, len(labels), len(QUANTILES)

    def blank(*tail):
        return np.full((nsol, ns, nt) + tail, np.nan)

    arrays = {"pdf_ratio": blank(RATIO_EDGES.size - 1), "pdf_log10_ratio": blank(RATIO_EDGES.size - 1),
              "pdf_log10_upsilon": blank(LOG10_UPS_EDGES.size - 1), "ratio_quantile": blank(nq),
              "ratio_quantile_err": blank(nq), "shape_quantile": blank(nq), "frac_within_2": blank(),
              "frac_within_3": blank(), "frac_outside_ratio_grid": blank(), "mode_ratio": blank(),
              "upsilon_bar": blank(), "log_upsilon_bar": blank(), "frac_contacts_in_tail": blank()}
    n_kept, n_tried = np.zeros(ns, np.int64), np.zeros(ns, np.int64)
    computed = np.zeros((ns, nt), bool)
    t0 = time.perf_counter()
    for j, (s, ss) in enumerate(zip(s_vals, np.random.SeedSequence(int(seed)).spawn(ns))):
        draws = draw_stable(scene.fabric, s, n_draws, np.random.default_rng(ss))
        n_kept[j], n_tried[j] = draws.n, draws.n_tried
        ti = np.searchsorted(t_all, np.asarray(t_values[s], float))
        computed[j, ti] = True
        for i, lab in enumerate(labels):
            summ = summarize(upsilon_draws(dens[lab], scene, s, t_values[s], draws=draws), dens[lab],
                             scene.stress.mean_t)
            for name, val in summ.items():
                arrays[name][i, j, ti] = val
    t_draws = time.perf_counter() - t0
    # overlap coefficient of P(log10 Upsilon | s, t) with the next larger computed t (1 = identical,
    # 0 = disjoint): how distinctly separate the distributions of neighbouring t are
    overlap = blank()
    dlu = np.diff(LOG10_UPS_EDGES)
    for j in range(ns):
        ti = np.nonzero(computed[j])[0]
        for a, b in zip(ti[:-1], ti[1:]):
            overlap[:, j, a] = np.minimum(arrays["pdf_log10_upsilon"][:, j, a],
                                          arrays["pdf_log10_upsilon"][:, j, b]) @ dlu

    qdim = ("solution", "s", "t", "quantile")
    base = ("solution", "s", "t")
    data = {
        "pdf_ratio": _var(base + ("ratio_bin",), arrays["pdf_ratio"],
                          "conditional PDF of r = Upsilon/Upsilon_bar given (s, t), dP/dr", "1"),
        "pdf_log10_ratio": _var(base + ("ratio_bin",), arrays["pdf_log10_ratio"],
                                "conditional PDF of log10(Upsilon/Upsilon_bar) given (s, t)", "1"),
        "pdf_log10_upsilon": _var(base + ("log10_upsilon_bin",), arrays["pdf_log10_upsilon"],
                                  "conditional PDF of log10 Upsilon given (s, t) (Figs. prob_ups_s0, prob_ups_s06)",
                                  "1", upsilon_units="force-2"),
        "upsilon_bar": _var(base, arrays["upsilon_bar"], "Upsilon_bar(s, t): mean of Upsilon over the stable draws",
                            "force-2"),
        "log_upsilon_bar": _var(base, arrays["log_upsilon_bar"], "natural log of Upsilon_bar(s, t) (force-2 units)"),
        "ratio_quantile": _var(qdim, arrays["ratio_quantile"], "quantiles of Upsilon/Upsilon_bar over the draws"),
        "ratio_quantile_err": _var(qdim, arrays["ratio_quantile_err"],
                                   f"standard error of the quantile from {N_BLOCKS} blocks of draws (NaN for min, max)"),
        "shape_quantile": _var(qdim, arrays["shape_quantile"],
                               "quantiles of [Upsilon(s,t,theta)/Upsilon(s,1,theta)] / its mean "
                               "(theta-only factors cancel: the MSA's error along t)"),
        "frac_within_2": _var(base, arrays["frac_within_2"], "fraction of draws with 1/2 <= Upsilon/Upsilon_bar <= 2"),
        "frac_within_3": _var(base, arrays["frac_within_3"], "fraction of draws with 1/3 <= Upsilon/Upsilon_bar <= 3"),
        "frac_outside_ratio_grid": _var(base, arrays["frac_outside_ratio_grid"],
                                        "fraction of draws with Upsilon/Upsilon_bar outside the ratio grid"),
        "mode_ratio": _var(base, arrays["mode_ratio"], "peak of the PDF of log10(Upsilon/Upsilon_bar) (bin centre)"),
        "frac_contacts_in_tail": _var(base, arrays["frac_contacts_in_tail"],
                                      "fraction of the draws' contact forces beyond the law's tail start x_tail "
                                      "(there P(F | theta) is the exponential continuation)"),
        "x_tail_force": _var(("solution",), [d.x_tail * d.scale for d in dens.values()],
                             "force where the law's exponential tail continuation starts", "force"),
        "tail_slope": _var(("solution",), [d.tail_slope / d.scale for d in dens.values()],
                           "decay rate of the law's tail continuation", "force-1"),
        "overlap_next_t": _var(base, overlap, "overlap coefficient of the PDFs of log10 Upsilon at t and at the "
                               "next larger t of the list (integral of their minimum; NaN for the largest t)"),
        "n_draws": _var(("s",), n_kept, "fabric configurations stable at s used (same for every t and solution)"),
        "n_fabric_tried": _var(("s",), n_tried, "fabric configurations drawn to obtain n_draws stable ones"),
        "stable_fraction": _var(("s",), n_kept / n_tried, "fraction of fabric draws stable at s (Psi_bar(s))"),
        "t_computed": _var(("s", "t"), computed.astype(np.int8), "1 where (s, t) is one of the paper's values"),
        "solution_converged": _var(("solution",), [int(ds.attrs.get("converged", 0)) for ds in solutions.values()],
                                   "1 if the solution converged"),
        "solution_n_grains": _var(("solution",), [int(ds.attrs.get("n_grains", -1)) for ds in solutions.values()],
                                  "grains of the solution"),
        "solution_seed": _var(("solution",), [int(ds.attrs.get("seed", -1)) for ds in solutions.values()],
                              "seed of the solution"),
        "ratio_edge": _var(("ratio_edge",), RATIO_EDGES, "edges of the Upsilon/Upsilon_bar bins"),
        "log10_upsilon_edge": _var(("log10_upsilon_edge",), LOG10_UPS_EDGES, "edges of the log10 Upsilon bins"),
    }
    coords = {
        "solution": _var(("solution",), np.array(labels, dtype=object), "solution the law P(F | theta) comes from"),
        "s": _var(("s",), np.array(s_vals, float), "load anisotropy s = (w_x - w_y)/(w_x + w_y)"),
        "t": _var(("t",), t_all, "load trace t = w_x + w_y in units of <t>"),
        "quantile": _var(("quantile",), np.array(QUANTILES), "quantile level (0 = min, 1 = max)"),
        "ratio_bin": _var(("ratio_bin",), _centres_log(RATIO_EDGES), "Upsilon/Upsilon_bar (geometric bin centre)"),
        "log10_upsilon_bin": _var(("log10_upsilon_bin",), 0.5 * (LOG10_UPS_EDGES[1:] + LOG10_UPS_EDGES[:-1]),
                                  "log10 of Upsilon in force-2 units (bin centre)"),
    }
    attrs = {
        "Conventions": "CF-1.8",
        "title": "Validity of the MSA: Upsilon(s, t, theta) over stable fabric draws (Metzger 2004, Figs. prob_ups)",
        "definition": "log Upsilon = 0.5 sum_beta log P(F_beta | theta_beta), F = (t/2)(c + s d), the solution's "
                      "conditional law; theta-only factor prod P_theta^(1/2) left out (constant (2 pi)^-2 for a flat "
                      "collapsed P_theta; cancels in Upsilon/Upsilon_bar); Upsilon_bar = mean over the draws",
        "scene": scene.to_json(), "seed": int(seed), "n_draws_requested": int(n_draws),
        "draw_seeding": "SeedSequence(seed).spawn(len(s)): one generator per s; the same draws for every t and solution",
        "t_padding": "t entries not in the paper's list for that s are NaN (t_computed = 0)",
        "wall_time_draws_s": float(t_draws),
        "solutions": json.dumps({lab: {"method": ds.attrs.get("method"), "n_grains": int(ds.attrs.get("n_grains", -1)),
                                       "seed": int(ds.attrs.get("seed", -1)), "converged": int(ds.attrs.get("converged", 0)),
                                       "message": str(ds.attrs.get("message", ""))} for lab, ds in solutions.items()}),
    }
    if timings:
        attrs["wall_times"] = json.dumps({k: float(v) for k, v in timings.items()})
    return xr.Dataset(data, coords=coords, attrs=attrs)


# -- figures ------------------------------------------------------------------------------
def _tlabel(t: float) -> str:
    fr = Fraction(t).limit_denominator(20)
    return f"t = {fr.numerator}/{fr.denominator}" if fr.denominator != 1 else f"t = {fr.numerator}"


def _paper_order(ts: Sequence[float]) -> tuple[list[float], list[float]]:
    """The captions' order: large t from the largest down to 2, small t from 1/10 up to 1."""
    large = sorted((t for t in ts if t >= 2.0), reverse=True)
    small = sorted(t for t in ts if t <= 1.0)
    return large, small


def _s_tag(s: float) -> str:
    return f"s{s:g}".replace(".", "")


def plot_study(ds: xr.Dataset, outdir: str | Path) -> list[Path]:
    """Write the study's figures as PNG into ``outdir``.

    * ``prob_ups_<s>.png`` per s (Figs. prob_ups_s0, prob_ups_s06): P(log10 Upsilon | s, t), rows large
      t (top) and small t (bottom), one column per solution, curves alternating dashed / solid in the
      captions' order;
    * ``ratio_<s>.png`` per s: the same on the Upsilon/Upsilon_bar axis (every t in one panel per solution);
    * ``spread.png``: 1 % / 99 % quantiles and min / max of Upsilon/Upsilon_bar against t, both s, both
      solutions, with the paper's 3 and 1/3.
    """
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    paths = []
    labels = [str(v) for v in ds.solution.values]
    t_all = ds.t.values
    lu = ds.log10_upsilon_bin.values
    rb = ds.ratio_bin.values
    cmap_names = {0: "viridis"}
    from matplotlib import colormaps

    cmap = colormaps[cmap_names[0]]
    for j, s in enumerate(ds.s.values):
        ts = [float(t) for t, c in zip(t_all, ds.t_computed.values[j]) if c]
        large, small = _paper_order(ts)
        fig = new_figure((5.0 * len(labels), 7.5))
        axes = fig.subplots(2, len(labels), squeeze=False)
        for i, lab in enumerate(labels):
            for row, group in enumerate((large, small)):
                ax = axes[row, i]
                lo, hi = np.inf, -np.inf
                for k, t in enumerate(group):
                    ti = int(np.argmin(np.abs(t_all - t)))
                    p = ds.pdf_log10_upsilon.values[i, j, ti]
                    nz = np.nonzero(p > 0)[0]
                    if nz.size:
                        lo, hi = min(lo, lu[nz[0]]), max(hi, lu[nz[-1]])
                    col = cmap(k / max(len(group) - 1, 1) * 0.9)
                    ax.plot(10.0 ** lu, p, "--" if k % 2 == 0 else "-", color=col, lw=1.1, label=_tlabel(t))
                ax.set_xscale("log")
                ax.xaxis.set_minor_formatter(ticker.NullFormatter())
                if np.isfinite(lo):
                    ax.set_xlim(10.0 ** (lo - 0.2), 10.0 ** (hi + 0.2))
                ax.set_xlabel(r"$\Upsilon(s,t,\theta)$  (force$^{-2}$)")
                ax.set_ylabel(r"PDF of $\log_{10}\Upsilon$")
                ax.set_title(f"{lab}: s = {s:g}, {'large' if row == 0 else 'small'} t", fontsize=9)
                ax.legend(fontsize=6, ncol=2, frameon=False)
        p = outdir / f"prob_ups_{_s_tag(s)}.png"
        save_figure(fig, p, dpi=120)
        paths.append(p)

        fig = new_figure((5.0 * len(labels), 4.0))
        axes = fig.subplots(1, len(labels), squeeze=False)[0]
        order = sorted(ts)
        for i, lab in enumerate(labels):
            ax = axes[i]
            for k, t in enumerate(order):
                ti = int(np.argmin(np.abs(t_all - t)))
                col = colormaps["plasma"](k / max(len(order) - 1, 1) * 0.9)
                ax.plot(rb, ds.pdf_log10_ratio.values[i, j, ti], "--" if k % 2 == 0 else "-", color=col, lw=1.0,
                        label=_tlabel(t))
            for x in (1 / 3, 1.0, 3.0):
                ax.axvline(x, color="0.6", lw=0.7, ls=":")
            ax.set_xscale("log")
            ax.set_xlim(1e-3, 3e1)
            ax.set_xlabel(r"$\Upsilon/\overline{\Upsilon}$")
            ax.set_ylabel(r"PDF of $\log_{10}(\Upsilon/\overline{\Upsilon})$")
            ax.set_title(f"{lab}: s = {s:g}", fontsize=9)
            ax.legend(fontsize=5.5, ncol=2, frameon=False)
        p = outdir / f"ratio_{_s_tag(s)}.png"
        save_figure(fig, p, dpi=120)
        paths.append(p)

    fig = new_figure((10.0, 4.2))
    axes = fig.subplots(1, ds.s.size, squeeze=False, sharey=True)[0]
    q = list(ds["quantile"].values)
    colors = ["C0", "C3", "C2", "C1"]
    for j, s in enumerate(ds.s.values):
        ax = axes[j]
        ok = ds.t_computed.values[j].astype(bool)
        t = t_all[ok]
        for i, lab in enumerate(labels):
            rq = ds.ratio_quantile.values[i, j][ok]
            col = colors[i % len(colors)]
            ax.plot(t, rq[:, q.index(1.0)], "--", color=col, lw=1, label=f"{lab}: min, max")
            ax.plot(t, rq[:, q.index(0.0)], "--", color=col, lw=1)
            ax.plot(t, rq[:, q.index(0.99)], "-", color=col, lw=1.6, marker="o", ms=3, label=f"{lab}: 1 %, 99 %")
            ax.plot(t, rq[:, q.index(0.01)], "-", color=col, lw=1.6, marker="o", ms=3)
        for y in (1 / 3, 3.0):
            ax.axhline(y, color="0.5", lw=0.8, ls=":")
        ax.axhline(1.0, color="0.8", lw=0.6)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(r"$t/\langle t\rangle$")
        ax.set_title(f"s = {s:g}  ({int(ds.n_draws.values[j])} stable draws)", fontsize=9)
        if j == 0:
            ax.set_ylabel(r"$\Upsilon/\overline{\Upsilon}$ quantiles")
        ax.legend(fontsize=7, frameon=False)
    p = outdir / "spread.png"
    save_figure(fig, p, dpi=120)
    paths.append(p)
    return paths


# -- command line -------------------------------------------------------------------------
def _solution(method: str, grains: int, seed: int, path: str | None, save_dir: Path | None,
              timings: dict) -> xr.Dataset:
    if path is not None:
        ds = read(path)
        if not int(ds.attrs.get("converged", 0)):
            warnings.warn(f"{path}: the solution is marked not converged", stacklevel=2)
        return ds
    t0 = time.perf_counter()
    sol = solve(Scene(), SolverConfig(method=method, n_grains=grains), seed=seed)
    ds = sol.dataset
    timings[f"solve_{method}_s"] = time.perf_counter() - t0
    print(f"  {method}: {grains} grains, seed {seed}: {sol.result.message} "
          f"({timings[f'solve_{method}_s']:.1f} s)", file=sys.stderr)
    if not sol.converged:
        warnings.warn(f"{method} solution did not converge: {sol.result.message}", stacklevel=2)
    if save_dir is not None:
        write(ds, save_dir / f"validation_{method}.nc")
    return ds


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="data/validation.nc")
    ap.add_argument("--figures", default="data/figures_validation")
    ap.add_argument("--quick", action="store_true", help="5000 draws per s, 10 000-grain solutions (< 2 minutes)")
    ap.add_argument("--draws", type=int, default=None, help="stable fabric draws per s (default 100000)")
    ap.add_argument("--grains", type=int, default=None, help="grains of each solve (default 250000)")
    ap.add_argument("--seed", type=int, default=1, help="root seed (solves and draws get spawned children)")
    ap.add_argument("--msa", default=None, help="use this MSTE solution file instead of solving")
    ap.add_argument("--full", default=None, help="use this full solution file instead of solving")
    ap.add_argument("--save-solutions", default=None, help="write the solved solutions into this directory")
    args = ap.parse_args(argv)
    draws = args.draws or (5000 if args.quick else 100_000)
    grains = args.grains or (10_000 if args.quick else 250_000)
    if draws < 1 or grains < 1 or args.seed < 0:
        ap.error("--draws, --grains must be >= 1 and --seed >= 0")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    save = Path(args.save_solutions) if args.save_solutions else None
    if save is not None:
        save.mkdir(parents=True, exist_ok=True)

    t_start = time.perf_counter()
    ss_msa, ss_full, ss_draws = np.random.SeedSequence(args.seed).spawn(3)
    seed_of = lambda ss: int(ss.generate_state(1, dtype=np.uint32)[0])  # noqa: E731
    timings: dict[str, float] = {}
    sols = {"msa-1": _solution("msa-1", grains, seed_of(ss_msa), args.msa, save, timings),
            "full": _solution("full", grains, seed_of(ss_full), args.full, save, timings)}
    sols = {str(ds.attrs.get("method", lab)): ds for lab, ds in sols.items()}
    t0 = time.perf_counter()
    ds = run_study(sols, draws, seed=seed_of(ss_draws), timings=timings)
    timings["upsilon_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    plot_study(ds, args.figures)
    timings["figures_s"] = time.perf_counter() - t0
    timings["total_s"] = time.perf_counter() - t_start
    ds.attrs["wall_times"] = json.dumps(timings)
    ds.attrs["command"] = "python -m studies.validation " + " ".join(sys.argv[1:] if argv is None else argv)
    write(ds, out)
    print(_report(ds), file=sys.stderr)
    print(f"wrote {out} and {args.figures}/ in {timings['total_s']:.1f} s", file=sys.stderr)
    return 0


def _report(ds: xr.Dataset) -> str:
    q = list(ds["quantile"].values)
    lines = ["solution    s     t   Ups_bar    min/bar  1%/bar  50%/bar  99%/bar  max/bar  in[1/2,2]  tail"]
    for i, lab in enumerate(ds.solution.values):
        for j, s in enumerate(ds.s.values):
            for k, t in enumerate(ds.t.values):
                if not ds.t_computed.values[j, k]:
                    continue
                rq = ds.ratio_quantile.values[i, j, k]
                lines.append(f"{lab:8s} {s:4.1f} {t:6.3f} {ds.upsilon_bar.values[i, j, k]:9.3e} "
                             f"{rq[q.index(0.0)]:8.3f} {rq[q.index(0.01)]:7.3f} {rq[q.index(0.5)]:8.3f} "
                             f"{rq[q.index(0.99)]:8.3f} {rq[q.index(1.0)]:8.3f} {ds.frac_within_2.values[i, j, k]:9.3f} "
                             f"{ds.frac_contacts_in_tail.values[i, j, k]:5.3f}")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
