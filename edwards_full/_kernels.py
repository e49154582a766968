"""Compiled inner loops of the full solver (optional: ``pip install 'edwards_full[fast]'``).

The full solver's iteration touches 4 k contacts per grain twice: once to
weigh the candidates (forces, proposal density, log P lookups), once to bin
the weighted contacts into the next density.  In numpy each of those steps
is a pass over a (chunk, k, 4) temporary; numba fuses them into one pass per
grain and spreads the grains over the cores.  The random numbers are still
drawn by the solver's numpy ``Generator`` in the same order, so a run with and
without the kernels is the same computation, equal to rounding (tested).

Histograms are summed in a fixed number of grain blocks (:data:`BLOCKS`),
whatever the number of threads, so results do not depend on it.

``EDWARDS_FULL_NUMBA=0`` in the environment turns the kernels off.
"""
from __future__ import annotations

import math
import os

import numpy as np

try:  # optional dependency: the numpy path is the reference and the fallback
    import numba as _nb
except ImportError:  # pragma: no cover - depends on the environment
    _nb = None

AVAILABLE = _nb is not None
ENABLED = AVAILABLE and os.environ.get("EDWARDS_FULL_NUMBA", "1") != "0"

#: grain blocks of the histogram reductions (fixed: thread-count independent sums)
BLOCKS = 64


def enabled() -> bool:
    """True when the compiled kernels are used (numba importable, not switched off)."""
    return ENABLED


if AVAILABLE:
    _jit = _nb.njit(parallel=True, cache=True, nogil=True)
    prange = _nb.prange
else:  # pragma: no cover
    def _jit(f):
        return f
    prange = range


@_jit
def mixture_candidates(s_lo, width, c, d, r_strat, ug, heavy, b1, b2, a1, a2, log1m_eps, log_eps,
                       lgam_a1, lgam_a2, flat, rows, n_x, inv_sdx, x_last, tail_slope, inv_scale, log_scale,
                       power, strata, s_out, t_out, G_out, logw_out):  # pragma: no cover - compiled
    """Pass 1 of :meth:`FullSolver.step` for the ``mixture`` proposal without tilt, in place.

    Shapes: ``s_lo, width`` (n,); ``c, d, rows`` (n, 4); ``r_strat, ug, heavy`` and the
    outputs (n, k).  ``strata`` = k stratifies s over the stable interval, 1 draws it uniform.
    ``ug`` holds the raw Gamma(a1, 1) draws, Gamma(a2, 1) where ``heavy``.
    """
    n, k = r_strat.shape
    la1b1 = a1 * math.log(b1)
    la2b2 = a2 * math.log(b2)
    last = n_x - 1.000001
    for i in prange(n):
        for j in range(k):
            s = s_lo[i] + (((j % strata) + r_strat[i, j]) / strata) * width[i]
            g0 = 0.5 * (c[i, 0] + s * d[i, 0])
            g1 = 0.5 * (c[i, 1] + s * d[i, 1])
            g2 = 0.5 * (c[i, 2] + s * d[i, 2])
            g3 = 0.5 * (c[i, 3] + s * d[i, 3])
            G = g0 + g1 + g2 + g3
            u = ug[i, j] / (b2 if heavy[i, j] else b1)
            lu = math.log(u)
            l1 = log1m_eps + (la1b1 + (a1 - 1.0) * lu - b1 * u - lgam_a1)
            l2 = log_eps + (la2b2 + (a2 - 1.0) * lu - b2 * u - lgam_a2)
            hi = max(l1, l2)
            logq = hi + math.log1p(math.exp(-abs(l1 - l2))) + math.log(G)
            t = u / G
            lp = 0.0
            for b in range(4):
                gb = g0 if b == 0 else (g1 if b == 1 else (g2 if b == 2 else g3))
                F = t * gb
                row = rows[i, b] * n_x
                x = F * inv_sdx - 0.5
                if x < 0.0:
                    x = 0.0
                elif x > last:
                    x = last
                ix = int(x)
                fr = x - ix
                lo = flat[row + ix]
                val = (flat[row + ix + 1] - lo) * fr + lo
                xf = F * inv_scale
                if xf > x_last:
                    val = flat[row + n_x - 1] - tail_slope * (xf - x_last)
                lp += val - log_scale
            s_out[i, j] = s
            t_out[i, j] = t
            G_out[i, j] = G
            logw_out[i, j] = power * lp + math.log(0.5 * t) - logq


@_jit
def normalise_rows(logw, w_out, ess_out):  # pragma: no cover - compiled
    """Weights normalised within each grain and their Kish ESS fraction.

    As :func:`edwards_full.population.normalise_log_weights` (same formulas, one pass per row).
    """
    n, k = logw.shape
    for i in prange(n):
        m = -np.inf
        for j in range(k):
            if logw[i, j] > m:
                m = logw[i, j]
        S = 0.0
        for j in range(k):
            z = logw[i, j] - m
            e = 0.0 if z < -500.0 else math.exp(z)
            w_out[i, j] = e
            S += e
        q = 0.0
        for j in range(k):
            w_out[i, j] /= S
            q += w_out[i, j] * w_out[i, j]
        ess_out[i] = 1.0 / (q * k)


@_jit
def jackknife_rows(w):  # pragma: no cover - compiled
    """In place: :func:`edwards_full.population.jackknife_weights` (same formulas)."""
    n, k = w.shape
    for i in prange(n):
        S = 0.0
        mx = 0.0
        for j in range(k):
            S += w[i, j]
            if w[i, j] > mx:
                mx = w[i, j]
        if mx > 0.5 * S:  # one candidate dominates: keep the plain weights
            for j in range(k):
                w[i, j] /= S
            continue
        A = 0.0
        for j in range(k):
            A += 1.0 / (S - w[i, j])
        for j in range(k):
            wj = w[i, j]
            w[i, j] = wj * (k / S) - (A - 1.0 / (S - wj)) * wj * ((k - 1) / k)


if AVAILABLE:
    _inline = _nb.njit(inline="always", cache=True)
else:  # pragma: no cover
    def _inline(f):
        return f


@_inline
def _block(n, nb, blk):  # pragma: no cover - compiled
    """Grains [lo, hi) of block ``blk`` of ``nb`` (fixed blocks: thread-count independent sums)."""
    return (n * blk) // nb, (n * (blk + 1)) // nb


@_jit
def bin_contacts(s, t, W, c, d, rows, inv_scale, inv_dx, n_x, hist_out, sums_out):  # pragma: no cover
    """Weighted histogram of every candidate's four contact forces F = t (c + s d) / 2.

    Bin = min(F inv_scale inv_dx, n_x) + rows[i, beta] (n_x + 1), as ``ContactBinner.add`` (pass 2:
    ``rows`` the density grid's angle rows; the residual's P_f: the grain's parity, so even and odd
    grains fill separate halves).  ``hist_out`` (BLOCKS, n_cells) and ``sums_out`` (BLOCKS, 2:
    sum w, sum w^2 over contacts) per grain block; the caller sums the blocks.
    """
    n, k = s.shape
    nb = hist_out.shape[0]
    for blk in prange(nb):
        lo, hi = _block(n, nb, blk)
        for i in range(lo, hi):
            for j in range(k):
                w = W[i, j]
                sj = s[i, j]
                tj = t[i, j]
                for b in range(4):
                    F = tj * (0.5 * (c[i, b] + sj * d[i, b]))
                    x = (F * inv_scale) * inv_dx
                    if x > n_x:
                        x = n_x
                    hist_out[blk, int(x) + rows[i, b] * (n_x + 1)] += w
                sums_out[blk, 0] += 4.0 * w
                sums_out[blk, 1] += 4.0 * w * w


@_jit
def weighted_force_sums(s, t, W, c, d, sum_out):  # pragma: no cover - compiled
    """sum over candidates of W t G (G = sum_beta g_beta) per grain block: ``sum_out`` (BLOCKS,)."""
    n, k = s.shape
    nb = sum_out.shape[0]
    for blk in prange(nb):
        lo, hi = _block(n, nb, blk)
        for i in range(lo, hi):
            C = c[i, 0] + c[i, 1] + c[i, 2] + c[i, 3]
            D = d[i, 0] + d[i, 1] + d[i, 2] + d[i, 3]
            for j in range(k):
                sum_out[blk] += W[i, j] * t[i, j] * (0.5 * (C + s[i, j] * D))


@_jit
def weighted_moments(W, t, G, out):  # pragma: no cover - compiled
    """Per grain block: sum W t, sum W t^2, sum W t G, sum W (t G)^2 into ``out`` (BLOCKS, 4)."""
    n, k = W.shape
    nb = out.shape[0]
    for blk in prange(nb):
        lo, hi = _block(n, nb, blk)
        for i in range(lo, hi):
            for j in range(k):
                w = W[i, j]
                tj = t[i, j]
                u = tj * G[i, j]
                out[blk, 0] += w * tj
                out[blk, 1] += w * tj * tj
                out[blk, 2] += w * u
                out[blk, 3] += w * u * u
