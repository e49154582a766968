"""The statistics registry: what a sample file sums, one entry per statistic.

Adding a statistic is one function registered in :data:`STATS` with :func:`register`: it
receives a :class:`Block` of grains and returns a dict of float64 arrays of fixed shapes to be
summed over blocks and chunks; its ``to_dataset`` turns the sums into variables (their names in
:mod:`edwards_full.schema`, or its own through :func:`make_variable`).  On a cluster the workers
must import the module that registers it: put it in an installed module, not in ``__main__``.

Normalisation (fixed, so that chunks add): t/<t> uses the scene's target <t> = w_x + w_y (the
solver's map rescales or tilts the loads to it) and f = F/<F> the solution's ``mean_F``.  The
built-in statistics have a compiled pass beside their numpy one (the same bins and sums).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import partial
from typing import TYPE_CHECKING, Callable

import numpy as np
import xarray as xr

from .. import kernels
from ..population import GrainSample
from ..schema import binned, variable

if TYPE_CHECKING:  # pragma: no cover
    from .law import Law

__all__ = ["Block", "Stat", "STATS", "register", "crossover_angle", "make_variable", "HIST_BLOCKS"]

#: grain blocks of a compiled histogram of one block (few: each has its own copy of the bins)
HIST_BLOCKS = 4


class Block:
    """A block of grains of one chunk, with the quantities the statistics share (computed once each).

    Attributes
    ----------
    law : Law
    W : ndarray, shape (n, k)
        Candidate weights (sum to 1 per grain).
    s, t : ndarray, shape (n, k)
        Load anisotropy and trace of each candidate; ``tn`` = t / <t>.
    theta : ndarray, shape (n, 4)
    """

    def __init__(self, law: "Law", grains: GrainSample, sl: slice) -> None:
        self.law = law
        self.grains = grains.subset(sl)  # a GrainSample, or a mix's ZSample (per-z blocks)
        self.statics = self.grains.statics
        self.s, self.t, self.W = self.grains.s, self.grains.t, self.grains.weight
        self.theta = self.statics.theta
        self._F = None

    @property
    def n(self) -> int:
        return self.s.shape[0]

    @property
    def tn(self) -> np.ndarray:
        return self.t / self.law.t_norm

    @property
    def F(self) -> np.ndarray:
        """Contact forces, shape (n, k, 4)."""
        if self._F is None:
            self._F = self.grains.forces()
        return self._F

    @property
    def f(self) -> np.ndarray:
        """F / <F>, shape (n, k, 4)."""
        return self.F / self.law.F_norm


@dataclass(frozen=True)
class Stat:
    """A registered statistic.

    Attributes
    ----------
    name : str
    description : str
    accumulate : callable
        ``accumulate(block) -> {key: float64 array}`` (fixed shapes; summed over blocks and chunks).
    to_dataset : callable
        ``to_dataset(sums, n_grains, law) -> {name: xarray.Variable}`` (coordinates included).
    """

    name: str
    description: str
    accumulate: Callable[[Block], dict[str, np.ndarray]]
    to_dataset: Callable[[dict[str, np.ndarray], int, "Law"], dict[str, xr.Variable]]


#: the registered statistics, by name
STATS: dict[str, Stat] = {}


def register(name: str, description: str, to_dataset: Callable):
    """Decorator: register ``accumulate`` as statistic ``name`` in :data:`STATS`."""
    def deco(fn):
        STATS[name] = Stat(name, description, fn, to_dataset)
        return fn

    return deco


def make_variable(dims, data, long_name: str, units: str = "1", **attrs) -> xr.Variable:
    """A CF-style variable for a statistic's own names (the built-in ones come from the schema)."""
    return xr.Variable(dims, np.asarray(data), attrs={"long_name": long_name, "units": units, **attrs})


_var = make_variable  # the name statistics registered before the schema used


def _centers(edges: np.ndarray) -> np.ndarray:
    return 0.5 * (edges[1:] + edges[:-1])


def _bin_index(x: np.ndarray, lo: float, hi: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Uniform-bin index of x on [lo, hi] (hi inclusive, like numpy.histogram) and the in-range mask."""
    ok = (x >= lo) & (x <= hi)
    i = np.floor((x - lo) * (n / (hi - lo))).astype(np.intp)
    np.clip(i, 0, n - 1, out=i)
    return i, ok


def _hist(idx: np.ndarray, ok: np.ndarray, w: np.ndarray, size: int) -> tuple[np.ndarray, float]:
    """Weighted histogram of flat indices (where ok) and the weight outside (one extra bin, no copies)."""
    flat = np.where(ok, idx, size).ravel()
    h = np.bincount(flat, weights=np.ravel(w), minlength=size + 1).astype(np.float64)
    return h[:size], float(h[size])


# -- pst: P_st(s, t/<t>) on a fine grid -----------------------------------------------------
PST_S = np.linspace(-1.0, 1.0, 201)
PST_T = np.linspace(0.0, 6.0, 201)


def _pst_dataset(sums, n, law):
    w = sums["weight"].reshape(PST_S.size - 1, PST_T.size - 1)
    cell = (PST_S[1] - PST_S[0]) * (PST_T[1] - PST_T[0])
    dens = w / (n * cell) if n > 0 else np.full_like(w, np.nan)
    return {**binned("pst_s", PST_S), **binned("pst_t", PST_T),
            "pst_weight": variable("pst_weight", w), "pst_outside": variable("pst_outside", sums["outside"][0]),
            "P_st_fine": variable("P_st_fine", dens, t_norm=law.t_norm)}


@register("pst", "P_st(s, t/<t>) on a 200 x 200 grid over s in [-1, 1], t/<t> in [0, 6]", _pst_dataset)
@kernels.compiled_twin(partial(kernels.pst_compiled, s_edges=PST_S, t_edges=PST_T, hist_blocks=HIST_BLOCKS))
def _pst(b: Block) -> dict[str, np.ndarray]:
    i, ok_s = _bin_index(b.s, -1.0, 1.0, PST_S.size - 1)
    j, ok_t = _bin_index(b.tn, 0.0, 6.0, PST_T.size - 1)
    h, out = _hist(i * (PST_T.size - 1) + j, ok_s & ok_t, b.W, (PST_S.size - 1) * (PST_T.size - 1))
    return {"weight": h, "outside": np.array([out])}


# -- pair: force-force correlation against angular separation ---------------------------------
PAIR_SEP = np.linspace(0.0, np.pi, 46)   # 45 bins of 4 degrees
PAIR_F = np.linspace(0.0, 5.0, 51)      # f = F/<F>, 50 bins of 0.1 (the 3-D histogram)
_PAIR_I = np.array([0, 0, 0, 1, 1, 2])
_PAIR_J = np.array([1, 2, 3, 2, 3, 3])


def crossover_angle(sep: np.ndarray, rho: np.ndarray) -> tuple[float, list[float]]:
    """First separation where rho goes from negative to non-negative (linear interpolation), and all
    sign changes; over the finite entries of ``rho`` in order of ``sep``.  NaN if none."""
    ok = np.isfinite(rho)
    x, y = np.asarray(sep)[ok], np.asarray(rho)[ok]
    crossings, first = [], float("nan")
    for a in range(len(y) - 1):
        if (y[a] < 0) != (y[a + 1] < 0):
            xc = float(x[a] + (x[a + 1] - x[a]) * (-y[a]) / (y[a + 1] - y[a])) if y[a + 1] != y[a] else float(x[a])
            crossings.append(xc)
            if y[a] < 0 and math.isnan(first):
                first = xc
    return first, crossings


def _pair_dataset(sums, n, law):
    nb, nf = PAIR_SEP.size - 1, PAIR_F.size - 1
    S0, S1, S2 = sums["sum_w"], sums["sum_wf1"], sums["sum_wf2"]
    S11, S22, S12 = sums["sum_wf1f1"], sums["sum_wf2f2"], sums["sum_wf1f2"]
    with np.errstate(invalid="ignore", divide="ignore"):
        m1, m2 = S1 / S0, S2 / S0
        v1, v2 = S11 / S0 - m1 * m1, S22 / S0 - m2 * m2
        cov = S12 / S0 - m1 * m2
        rho = cov / np.sqrt(v1 * v2)
    good = (S0 > 0) & (v1 > 0) & (v2 > 0)
    rho = np.where(good, rho, np.nan)
    sep = _centers(PAIR_SEP)
    first, allc = crossover_angle(sep, rho)
    ordered = sums["hist"].reshape(nb, nf, nf)
    hist = 0.5 * (ordered + np.swapaxes(ordered, 1, 2))
    out = {**binned("pair_sep", PAIR_SEP, sep), **binned("pair_f1", PAIR_F),
           **binned("pair_f2", PAIR_F), "pair_hist": variable("pair_hist", hist),
           "pair_hist_outside": variable("pair_hist_outside", sums["hist_outside"][0])}
    for k in ("sum_w", "sum_wf1", "sum_wf2", "sum_wf1f1", "sum_wf2f2", "sum_wf1f2"):
        out[f"pair_{k}"] = variable(f"pair_{k}", sums[k])
    out["pair_mean_f"] = variable("pair_mean_f", np.where(S0 > 0, m1, np.nan))
    out["pair_var_f"] = variable("pair_var_f", np.where(S0 > 0, v1, np.nan))
    out["pair_corr"] = variable("pair_corr", rho)
    out["pair_crossover"] = variable("pair_crossover", first, in_units_of_pi=first / np.pi,
                                     all_sign_changes=", ".join(f"{x:.6g}" for x in allc) or "none")
    return out


@register("pair", "joint law of the forces on two contacts of one grain against their angular separation",
          _pair_dataset)
@kernels.compiled_twin(partial(kernels.pair_compiled, sep_edges=PAIR_SEP, f_edges=PAIR_F, hist_blocks=HIST_BLOCKS))
def _pair(b: Block) -> dict[str, np.ndarray]:
    nb, nf = PAIR_SEP.size - 1, PAIR_F.size - 1
    d = np.abs(b.theta[:, _PAIR_I] - b.theta[:, _PAIR_J]) % (2 * np.pi)
    sep = np.minimum(d, 2 * np.pi - d)  # (n, 6) in [0, pi]
    ib, _ = _bin_index(sep, 0.0, np.pi, nb)
    f = b.f                                     # (n, k, 4)
    W = b.W / 6.0                               # each grain's 6 pairs share its weight
    # the separation is the grain's: sum over its candidates first (einsum: fixed-order C loops,
    # no BLAS, so bitwise reproducible in any process), then bin (n, 6) entries
    m1 = np.einsum("nk,nkc->nc", W, f)          # (n, 4)
    m2 = np.einsum("nk,nkc,nkc->nc", W, f, f)
    w0 = np.broadcast_to(W.sum(axis=1)[:, None], ib.shape)
    w1 = 0.5 * (m1[:, _PAIR_I] + m1[:, _PAIR_J])
    w11 = 0.5 * (m2[:, _PAIR_I] + m2[:, _PAIR_J])
    w12 = np.einsum("nk,nkp,nkp->np", W, f[..., _PAIR_I], f[..., _PAIR_J])
    ibr = ib.ravel()

    def bc(x):
        return np.bincount(ibr, weights=x.ravel(), minlength=nb).astype(np.float64)

    S1, S11 = bc(w1), bc(w11)
    out = {"sum_w": bc(w0), "sum_wf1": S1, "sum_wf2": S1.copy(), "sum_wf1f1": S11, "sum_wf2f2": S11.copy(),
           "sum_wf1f2": bc(w12)}
    # ordered pairs (contact i before j); symmetrised over the order in to_dataset
    fb, okf = _bin_index(f, 0.0, PAIR_F[-1], nf)  # (n, k, 4): bin each contact once
    a = fb[..., _PAIR_I] * nf
    a += fb[..., _PAIR_J]
    a += ib[:, None, :] * (nf * nf)
    h, o = _hist(a, okf[..., _PAIR_I] & okf[..., _PAIR_J], np.broadcast_to(W[..., None], a.shape), nb * nf * nf)
    out["hist"] = h
    out["hist_outside"] = np.array([o])
    return out


# -- upsilon: P(log Upsilon | s, t) ------------------------------------------------------------
UPS_S = np.linspace(-1.0, 1.0, 21)       # bins of 0.1
UPS_T = np.linspace(0.0, 6.0, 25)        # bins of 0.25 in t/<t>
UPS_L = np.linspace(-30.0, 2.0, 161)     # log Upsilon, bins of 0.2


def _ups_dataset(sums, n, law):
    ns, nt, nl = UPS_S.size - 1, UPS_T.size - 1, UPS_L.size - 1
    full = sums["weight"].reshape(ns, nt, nl + 2)
    w = full[..., 1:-1]
    cell_total = full.sum(axis=-1)
    dl = UPS_L[1] - UPS_L[0]
    with np.errstate(invalid="ignore", divide="ignore"):
        cond = np.where(cell_total[..., None] > 0, w / (cell_total[..., None] * dl), np.nan)
        mean = np.where(cell_total > 0, sums["sum_wlog"].reshape(ns, nt) / cell_total, np.nan)
    return {**binned("ups_s", UPS_S), **binned("ups_t", UPS_T),
            **binned("log_upsilon", UPS_L), "upsilon_weight": variable("upsilon_weight", w),
            "upsilon_below": variable("upsilon_below", full[..., 0]),
            "upsilon_above": variable("upsilon_above", full[..., -1]),
            "upsilon_outside": variable("upsilon_outside", sums["outside"][0]),
            "P_log_upsilon": variable("P_log_upsilon", cond), "mean_log_upsilon": variable("mean_log_upsilon", mean)}


@register("upsilon", "P(log Upsilon | s, t) with log Upsilon = 0.5 sum_beta log P(F_beta | theta_beta)",
          _ups_dataset)
@kernels.compiled_twin(partial(kernels.upsilon_compiled, s_edges=UPS_S, t_edges=UPS_T, l_edges=UPS_L,
                               hist_blocks=HIST_BLOCKS))
def _upsilon(b: Block) -> dict[str, np.ndarray]:
    ns, nt, nl = UPS_S.size - 1, UPS_T.size - 1, UPS_L.size - 1
    dens = b.law.density
    rows = dens.theta_index(dens.symmetry.reduce(b.theta))[:, None, :]
    logu = 0.5 * dens.log_pdf_rows(b.F, rows).sum(axis=-1)  # (n, k)
    i, ok_s = _bin_index(b.s, -1.0, 1.0, ns)
    j, ok_t = _bin_index(b.tn, 0.0, 6.0, nt)
    # log Upsilon with an underflow (0) and an overflow (nl + 1) bin per (s, t) cell
    lidx = np.floor((logu - UPS_L[0]) * (nl / (UPS_L[-1] - UPS_L[0]))).astype(np.intp) + 1
    lidx = np.where(logu == UPS_L[-1], nl, lidx)
    np.clip(lidx, 0, nl + 1, out=lidx)
    ok = ok_s & ok_t
    cell = i * nt + j
    h, out = _hist(cell * (nl + 2) + lidx, ok, b.W, ns * nt * (nl + 2))
    sl, _ = _hist(cell, ok, b.W * logu, ns * nt)
    return {"weight": h, "outside": np.array([out]), "sum_wlog": sl}
