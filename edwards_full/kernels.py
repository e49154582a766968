"""The one dispatch point between the compiled kernels and numpy.

Every compiled kernel (numba, :mod:`edwards_full._kernels`; optional: ``pip install
'edwards_full[fast]'``, ``EDWARDS_FULL_NUMBA=0`` turns it off) is called from here only, beside
its numpy twin, with one description of their shared inputs; the modules that need a kernel call
the function here and never ask which path runs.  :func:`compiled` is the one switch.  Both
paths draw the same random numbers (made by the caller or by :mod:`edwards_full.proposals` in the
same order, or, in the fused step and the MSTE's pool, from counter streams that both paths compute:
:func:`counter_uniform`, so a draw depends on its index alone, not on chunks, blocks or threads)
and evaluate the same formulas, so they agree to rounding
(tests/test_kernels.py, tests/test_sampling.py: relative 1e-12); the compiled block sums run in
:data:`BLOCKS` fixed grain blocks, so their results do not depend on the number of threads.

What is here:

- grains: :func:`grain_statics`, :func:`steric_mask`, :func:`quartered_angles`, :func:`reduce_angles`;
- weights: :func:`normalise_rows`, :func:`jackknife_rows`, :func:`weighted_moments`;
- the full solver's two passes over its n x k candidates (numerics owned by the performance work,
  issue 16): the fused step :func:`fused_candidates` (draws, forces, log weights, weights,
  moments) and :func:`bin_step` (the next density's histogram, the driver's residual histogram,
  the mean loads), the default under a flat rescale; otherwise (a tilt) :func:`candidates_pass`
  (pass 1: draws, forces, log weights) and :func:`bin_candidates` (pass 2);
- the coordination mix (``full-z``), one z-block at a time: :func:`z_fused_candidates` (draws of u and of
  the slice point from counter streams, forces, log weights, loads; no tilt), :func:`z_log_weights`
  (the same from draws made by the generator: under a tilt), :func:`z_bin` (pass 2);
- the MSTE: :func:`msa_pool` (the attempted loads), :func:`sort_order` (their order),
  :func:`sorted_search` (the grains' intervals in it);
- the driver's residual: :func:`force_halves_histogram`; a solution's outputs: :func:`contact_histogram`
  (P_f, P_x), :func:`load_histogram` (P_w), :func:`uniform_histogram` (any weighted histogram on uniform
  bins), :func:`thin_columns` (the systematic thinning of the pooled candidates);
- the sampler's statistics: :func:`compiled_twin` pairs each with its compiled pass.
"""
from __future__ import annotations

import contextlib
import functools
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

import numpy as np
from scipy import special

from . import _kernels

if TYPE_CHECKING:  # pragma: no cover
    from .density import ContactBinner, DensityEstimate
    from .population import GrainSample
    from .proposals import Proposal
    from .statics import GrainStatics

__all__ = ["compiled", "available", "single_thread", "concurrent_calls_safe", "compiled_twin", "BLOCKS",
           "grain_statics", "steric_mask", "quartered_angles", "reduce_angles", "normalise_rows", "jackknife_rows",
           "weighted_moments", "sort_order", "counter_uniform", "z_log_weights", "z_fused_candidates", "z_bin",
           "fused_candidates", "bin_step", "msa_pool", "FixedGrains", "candidates_pass", "bin_candidates", "force_halves_histogram",
           "contact_histogram", "contact_values", "contact_maps",
           "uniform_histogram", "thin_columns", "load_histogram", "sorted_search"]

#: grain blocks of the compiled histogram reductions (fixed: thread-count independent sums)
BLOCKS = _kernels.BLOCKS
TWO_PI = 2.0 * np.pi


def compiled() -> bool:
    """True when the compiled kernels run (numba importable and not switched off): the one switch."""
    return _kernels.enabled()


def available() -> bool:
    """numba is importable (the kernels may run)."""
    return _kernels.AVAILABLE


def single_thread() -> None:
    """Run this thread's kernels on one numba thread (numba's setting is thread-local)."""
    if _kernels.AVAILABLE:
        _kernels.single_thread()


@contextlib.contextmanager
def thread_count(n: int):
    """This thread's kernels on ``n`` numba threads inside the block, the previous count restored after
    (a sweep holds each point to one thread; the sums do not change: they run over fixed blocks)."""
    if not _kernels.AVAILABLE:
        yield
        return
    before = _kernels.get_thread_count()
    _kernels.set_thread_count(min(n, _kernels.max_thread_count()))
    try:
        yield
    finally:
        _kernels.set_thread_count(before)


def concurrent_calls_safe() -> bool:
    """Whether kernels may run in several Python threads at once (not under numba's workqueue layer)."""
    return _kernels.concurrent_calls_safe()


def compiled_twin(compiled_fn: Callable) -> Callable[[Callable], Callable]:
    """Decorator on a numpy function: calls go to ``compiled_fn`` (same arguments) while :func:`compiled`."""
    def deco(numpy_fn):
        @functools.wraps(numpy_fn)
        def call(*args, **kwargs):
            return (compiled_fn if compiled() else numpy_fn)(*args, **kwargs)

        call.numpy, call.compiled = numpy_fn, compiled_fn
        return call

    return deco


# -- grains --------------------------------------------------------------------------------------------------
#: a grain's load map is singular for the solve below this Hadamard ratio |det A| / prod |A_i| (1 for
#: orthogonal rows; grains of the built-in fabrics lie above 1e-3): it is marked unstable, not solved
CONDITION_FLOOR = 1e-12


def grain_statics(theta: np.ndarray) -> tuple[np.ndarray, ...]:
    """``(theta, c, d, s_lo, s_hi)`` of :func:`edwards_full.statics.solve_grains` for angles (n, 4).

    Compiled: the hemisphere matrix and a pivoted elimination per grain; a singular grain sends
    the whole call to numpy.  Grains whose map is singular or nearly so (:data:`CONDITION_FLOOR`: all
    contacts in one half-plane) get an empty stable interval and c = d = 0 instead of a crash.
    """
    from .statics import hemisphere_matrix, stable_interval

    A = hemisphere_matrix(theta)
    with np.errstate(all="ignore"):
        bad = ~(np.abs(np.linalg.det(A)) > CONDITION_FLOOR * np.prod(np.linalg.norm(A, axis=2), axis=1))
    if bad.any():  # the others solved as they would be alone; these: unstable, c = d = 0
        n = theta.shape[0]
        c, d, s_lo, s_hi = np.zeros((n, 4)), np.zeros((n, 4)), np.zeros(n), np.zeros(n)
        _, c[~bad], d[~bad], s_lo[~bad], s_hi[~bad] = grain_statics(np.ascontiguousarray(theta[~bad]))
        return theta, c, d, s_lo, s_hi
    if compiled() and theta.shape[0] > 0:  # one compiled pass per grain (same formulas)
        theta = np.ascontiguousarray(theta)
        c, d, lohi = np.empty_like(theta), np.empty_like(theta), np.empty((theta.shape[0], 2))
        if _kernels.grain_statics(theta, c, d, lohi) == 0:
            return theta, c, d, lohi[:, 0].copy(), lohi[:, 1].copy()
    rhs = np.broadcast_to(np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.0, 1.0]]), (theta.shape[0], 4, 2))
    ab = np.linalg.solve(A, rhs)  # (n, 4, 2): columns a, b
    a, b = ab[..., 0], ab[..., 1]
    c, d = a + b, a - b
    s_lo, s_hi = stable_interval(c, d)
    return theta, c, d, s_lo, s_hi


def steric_mask(theta: np.ndarray, exclusion: float) -> np.ndarray:
    """Whether cyclically adjacent contacts of sorted angles (n, 4) are at least ``exclusion`` apart, (n,)."""
    if compiled() and theta.ndim == 2 and theta.shape[1] == 4 and theta.dtype == np.float64:
        keep = np.empty(theta.shape[0], dtype=bool)
        _kernels.steric_mask(np.ascontiguousarray(theta), float(exclusion), keep)
        return keep
    gaps = np.diff(theta, axis=1, append=theta[:, :1] + TWO_PI)
    return np.all(gaps >= exclusion, axis=1)


def quartered_angles(u: np.ndarray, exclusion: float) -> np.ndarray:
    """Quartered draws theta_j = (j + u_j) pi/2 from uniforms ``u`` (m, 4), kept (in order) where the
    exclusion holds: shape (kept, 4)."""
    if compiled():
        out = np.empty((u.shape[0], 4))
        return out[:_kernels.quartered_angles(u, float(exclusion), out)]
    theta = np.arange(4) * (np.pi / 2) + u * (np.pi / 2)
    return theta[steric_mask(theta, exclusion)]


def reduce_angles(theta: np.ndarray, level: str) -> np.ndarray:
    """Angles folded to the reduced domain of ``level`` (``reflect`` or ``quarter-mirror``), same shape."""
    if compiled() and theta.size > 4096:  # the same numbers in one compiled pass
        out = np.empty(theta.shape)  # C order: the kernel writes through a flat view
        _kernels.reduce_angles(np.ascontiguousarray(theta), 2 if level == "quarter-mirror" else 1, out)
        return out
    # the angle to the x axis, arctan2(|sin|, |cos|) in [0, pi/2], without the trigonometry:
    # x = theta mod pi/2 in even quadrants, pi/2 - x in odd ones
    half_pi = np.pi / 2
    x = np.mod(theta, half_pi)
    if level == "quarter-mirror":  # also folded about pi/4: the same in every quadrant
        return np.minimum(x, half_pi - x)
    odd = np.mod(np.floor(theta / half_pi), 2.0) == 1.0
    return np.where(odd, half_pi - x, x)


# -- weights -------------------------------------------------------------------------------------------------
def normalise_rows(logw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Weights normalised within each row of ``logw`` (n, k) and each row's Kish ESS fraction (n,)."""
    if compiled():
        w, ess = np.empty_like(logw), np.empty(logw.shape[0])
        _kernels.normalise_rows(logw, w, ess)
        return w, ess
    from .weights import normalise_log_weights

    return normalise_log_weights(logw)


def jackknife_rows(w: np.ndarray, allow_compiled: bool = True) -> np.ndarray:
    """Jackknife-corrected weights of each row; compiled (where allowed): in place, ``w`` must be the
    caller's own."""
    if allow_compiled and compiled():
        _kernels.jackknife_rows(w)
        return w
    from .weights import jackknife_weights

    return jackknife_weights(w)


def weighted_moments(W: np.ndarray, t: np.ndarray, G: np.ndarray) -> np.ndarray:
    """(sum W t, sum W t^2, sum W u, sum W u^2) / n, u = t G, over (n, k) candidates: shape (4,)."""
    n = W.shape[0]
    if compiled():  # one pass
        mom = np.zeros((BLOCKS, 4))
        _kernels.weighted_moments(W, t, G, mom)
        return mom.sum(axis=0) / n
    u = t * G
    return np.array([np.sum(W * t), np.sum(W * t * t), np.sum(W * u), np.sum(W * u * u)]) / n


def sort_order(x: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Indices that sort ``x`` (values within [lo, hi]) ascending, as ``np.argsort(x)``.

    Compiled: one bucket pass (O(m)); equal values may come in another order than argsort's,
    which changes nothing where equal keys carry equal data (the MSTE's pool: a tie is the same
    contacts drawn twice).  Where distinct values crowd a few buckets (a runaway tail stretching
    [lo, hi]) the insertion sorts would be quadratic: past :data:`SORT_MAX_SHIFTS` moves a value the
    bucket pass gives up and argsort sorts.
    """
    x = np.ascontiguousarray(x, dtype=float)
    if compiled() and x.size > 1 and hi > lo and np.isfinite(hi - lo):  # else (one value, NaN) argsort's
        order = np.empty(x.size, dtype=np.intp)
        if _kernels.sort_order(x, float(lo), float(hi), order, np.empty(x.size + 1, dtype=np.int64),
                               SORT_MAX_SHIFTS * x.size):
            return order
    return np.argsort(x)


def sorted_search(a: np.ndarray, v_sorted: np.ndarray, order: np.ndarray, side: str) -> np.ndarray:
    """``out`` with ``out[order] = np.searchsorted(a, v_sorted, side)`` (the MSTE's interval bounds: the
    queries sorted once a solve, ``order`` where each goes back).

    Compiled: one merge pass of ``a`` and ``v_sorted`` (the same indices); numpy: searchsorted.

    Parameters
    ----------
    a : ndarray, shape (m,)
        Ascending.
    v_sorted : ndarray, shape (n,)
        Ascending (NaN last).
    order : ndarray of int, shape (n,)
        The position of each query in the output.
    side : {"left", "right"}

    Returns
    -------
    ndarray of int, shape (n,)
    """
    out = np.empty(v_sorted.size, dtype=np.intp)
    if compiled():
        _kernels.sorted_search(_c(a), _c(v_sorted), _c(order), side == "right", out)
        return out
    out[order] = np.searchsorted(a, v_sorted, side=side)
    return out


#: insertion-sort moves a value the compiled :func:`sort_order` makes before it hands over to argsort
SORT_MAX_SHIFTS = 16


def msa_pool(X: np.ndarray, Y: np.ndarray, m: int, key: int, shared: bool) -> tuple[np.ndarray, ...]:
    """The MSTE's ``m`` attempted loads from counter streams: (w_x, w_y, s, w_x + w_y), each (m,).

    Element p draws its contacts floor(u n) from the stream positions 4 p, 4 p + 1, ... of ``key``
    (:func:`counter_uniform`): w_x from two contacts' X, w_y from two others' Y (``shared``, method
    2: the second contact of w_x is the first of w_y).  Compiled: one parallel pass in fixed
    blocks; the draws depend on p only.
    """
    n = X.size
    if compiled():
        wx, wy, s, ts = (np.empty(m) for _ in range(4))
        _kernels.msa_pool(_U64(int(key)), X, Y, bool(shared), BLOCKS, wx, wy, s, ts)
        return wx, wy, s, ts
    base = np.arange(m, dtype=np.uint64) * _U64(4)

    def idx(j):
        return np.minimum((counter_uniform(key, base + _U64(j)) * n).astype(np.intp), n - 1)

    i1 = idx(1)
    wx = X[idx(0)] + X[i1]
    wy = Y[i1] + Y[idx(2)] if shared else Y[idx(2)] + Y[idx(3)]
    ts = wx + wy
    return wx, wy, (wx - wy) / ts, ts


# -- the full solver's passes ----------------------------------------------------------------------------
@dataclass(frozen=True)
class FixedGrains:
    """What the full solver's passes read of its grains, fixed for a solve (angles never change).

    Attributes
    ----------
    statics : GrainStatics
    width : ndarray, shape (n,)
        Stable interval widths.
    theta_red : ndarray, shape (n, 4)
        Reduced contact angles.
    rows : ndarray of int, shape (n, 1, 4)
        Density-grid rows of the contacts (``rows2``: the same, C-contiguous (n, 4)).
    """

    statics: "GrainStatics"
    width: np.ndarray
    theta_red: np.ndarray
    rows: np.ndarray
    rows2: np.ndarray


def candidates_pass(grains: FixedGrains, state, proposal: "Proposal", rng: np.random.Generator, k: int,
                    chunk: int, stratify: bool, power: float) -> tuple[np.ndarray, ...]:
    """Pass 1: ``k`` candidate loads per grain and their log weights, chunk by chunk.

    log w = power sum_beta log P(F_beta | theta_beta) + log(t / 2) - log q(t | s) (the Jacobian
    dw_x dw_y = (t/2) ds dt), with s placed on the stable interval and t drawn from ``proposal``.
    Compiled for the fitted ``mixture`` proposal without a tilt (one pass per grain over the same
    draws); numpy otherwise.

    Returns
    -------
    s, t, G, logw : ndarray, shape (n, k)
        G = sum_beta g_beta, the ray load per unit t.
    """
    from .proposals import draw_s_positions, s_of_positions, tilt_rate

    st, dens = grains.statics, state.density
    n = st.n
    s, t, G, logw = (np.empty((n, k)) for _ in range(4))
    fused = (proposal.fused_params(state) if compiled() and not np.any(state.lam) and proposal.raw_draws_cover(state)
             else None)
    if fused is not None:
        a1, b1, a2, b2, eps = fused
        consts = (b1, b2, a1, a2, float(np.log1p(-eps)), float(np.log(eps)), float(special.gammaln(a1)),
                  float(special.gammaln(a2)), dens.log_cond_flat)
        lookup = (dens.log_cond.shape[1], 1.0 / (dens.scale * dens.dx), float(dens.x_centers[-1]),
                  float(dens.tail_slope), 1.0 / dens.scale, float(np.log(dens.scale)), float(power))
        strata = k if stratify else 1  # s = s_lo + ((j mod strata) + r) / strata * width
    for c in range(0, n, chunk):
        sl = slice(c, min(c + chunk, n))
        m = sl.stop - sl.start
        r = draw_s_positions(rng, m, k)
        if fused is not None:  # the same draws in the same order, then one compiled pass
            heavy, ug = proposal.raw_draws(state, rng, (m, k))
            _kernels.mixture_candidates(st.s_lo[sl], grains.width[sl], st.c[sl], st.d[sl], r, ug, heavy, *consts,
                                        grains.rows2[sl], *lookup, strata, s[sl], t[sl], G[sl], logw[sl])
            continue
        s_c = s_of_positions(r, st.s_lo[sl], grains.width[sl], stratify)
        g = 0.5 * (st.c[sl, None, :] + s_c[..., None] * st.d[sl, None, :])  # forces per unit t
        G_c = g.sum(axis=-1)
        t_c, logq = proposal.draw(state, G_c, rng, tilt_rate(state.lam, s_c, G_c))
        logp = dens.log_pdf_rows(t_c[..., None] * g, grains.rows[sl])
        logw[sl] = power * logp.sum(axis=-1) + np.log(0.5 * t_c) - logq
        s[sl], t[sl], G[sl] = s_c, t_c, G_c
    return s, t, G, logw


def bin_candidates(binner: "ContactBinner", grains: FixedGrains, s: np.ndarray, t: np.ndarray, W: np.ndarray,
                   chunk: int) -> None:
    """Pass 2: every candidate's four weighted contacts F = t (c + s d) / 2 into ``binner``.

    The bandwidth rule needs only a strided subsample of the contacts (``binner.wants_spread``);
    compiled, the histogram is one pass per grain in fixed blocks.
    """
    st = grains.statics
    n = st.n
    use_kernel = compiled()
    for c in range(0, n, chunk):
        sl = slice(c, min(c + chunk, n))
        if use_kernel and not binner.wants_spread:
            break  # the compiled pass below bins every contact
        g = 0.5 * (st.c[sl, None, :] + s[sl, :, None] * st.d[sl, None, :])
        shape = g.shape
        F_c, w_c = t[sl, :, None] * g, np.broadcast_to(W[sl, :, None], shape)
        th_c = np.broadcast_to(grains.theta_red[sl, None, :], shape)
        if use_kernel:
            binner.add_spread(F_c, w_c, th_c)
        else:
            binner.add(F_c, w_c, th_c, np.broadcast_to(grains.rows[sl], shape))
    if use_kernel:
        rows = grains.rows2 if binner.n_th > 1 else np.zeros_like(grains.rows2)
        hist = np.zeros((BLOCKS, binner.hist.size))
        sums = np.zeros((BLOCKS, 2))
        _kernels.bin_contacts(s, t, W, st.c, st.d, rows, 1.0 / binner.scale, 1.0 / binner.x_edges[1],
                              binner.grid.n_x, hist, sums)
        if not np.all(np.isfinite(sums)):  # a NaN weight or force anywhere reaches these sums
            raise FloatingPointError("non-finite force or weight passed to the density estimate")
        binner.add_counts(hist.sum(axis=0), float(sums[:, 0].sum()), float(sums[:, 1].sum()))


# -- the fused iteration: counter-based draws, pass 1 and the weights, pass 2 and the residual ----------
_U64 = np.uint64


def counter_uniform(key: int, ctr: np.ndarray) -> np.ndarray:
    """Uniforms on (0, 1) at positions ``ctr`` (uint64 array) of the stream ``key``: SplitMix64's output.

    The numpy twin of ``_kernels._u01``: z = key + ctr golden, two xor-shift-multiply rounds, the
    top 53 bits.  A candidate's numbers depend on its index alone, not on chunks, blocks or threads.
    """
    with np.errstate(over="ignore"):
        z = _U64(key) + ctr * _kernels.GOLDEN
        z = (z ^ (z >> _U64(30))) * _kernels.MIX1
        z = (z ^ (z >> _U64(27))) * _kernels.MIX2
        z ^= z >> _U64(31)
    return ((z >> _U64(11)).astype(np.float64) + 0.5) * _kernels.TWO_M53


def _proposal_draw(y01: np.ndarray, knots: np.ndarray, log_dens: np.ndarray, b_tail: float,
                   tail_uniform) -> tuple[np.ndarray, np.ndarray]:
    """Draws u from a tabulated proposal (``knots.size`` segments of equal probability, the last one an
    exponential tail of rate ``b_tail``) and their log densities, by inversion of the uniforms ``y01``;
    ``tail_uniform(mask)`` gives the second uniforms of the tail's draws (their own stream positions)."""
    n_seg = knots.size
    y = y01 * n_seg
    seg = np.minimum(y.astype(np.intp), n_seg - 1)
    body = seg < n_seg - 1
    sb = np.where(body, seg, 0)
    u = knots[sb] + (y - sb) * (knots[sb + 1] - knots[sb])
    lq = log_dens[seg].copy()
    if not np.all(body):  # the exponential tail
        ex = -np.log(tail_uniform(~body)) / b_tail
        u[~body] = knots[-1] + ex
        lq[~body] -= b_tail * ex
    return u, lq


def fused_candidates(grains: FixedGrains, dens: "DensityEstimate", params: tuple, key: int, k: int, chunk: int,
                     stratify: bool, power: float, jackknife: bool) -> tuple:
    """Pass 1 and the weights of one iteration, the draws from per-candidate counter streams.

    ``params`` (a1, b1, a2, b2, eps) of the mixture in u = t G (``Proposal.fused_params``), drawn
    from its tabulation (:func:`edwards_full.proposals.tabulate_mixture`: segments of equal
    probability, an exponential tail) whose density the weights use exactly; ``key`` the
    iteration's stream key (one draw of the solver's Generator).  Per candidate j of grain i,
    stream positions (i k + j) 4 + 0, 1, 2: s on the stable interval, u from the table (and its
    tail), t = u / G; log w as in :func:`candidates_pass`; the weights normalised within the grain
    and jackknifed (``jackknife``).

    Returns
    -------
    s, t, W, logw : ndarray, shape (n, k)
    ess : ndarray, shape (n,)
        Kish ESS fraction of each grain's normalised weights (before the jackknife).
    moments : ndarray, shape (4,)
        (sum W t, sum W t^2, sum W u, sum W u^2) / n, u = t G.
    non_finite : int
        Log weights that are not finite.
    """
    from .proposals import tabulate_mixture

    st = grains.statics
    n = st.n
    knots, log_dens, b_tail = tabulate_mixture(*(float(x) for x in params))
    s, t, W, logw = (np.empty((n, k)) for _ in range(4))
    ess = np.empty(n)
    strata = k if stratify else 1
    key = int(key)
    if compiled():
        sums = np.zeros((BLOCKS, 5))
        _kernels.fused_candidates(_U64(key), st.s_lo, grains.width, st.c, st.d, grains.rows2, knots, log_dens,
                                  b_tail, dens.log_cond_flat, dens.log_cond.shape[1], 1.0 / (dens.scale * dens.dx),
                                  float(dens.x_centers[-1]), float(dens.tail_slope), 1.0 / dens.scale,
                                  float(np.log(dens.scale)), float(power), strata, bool(jackknife),
                                  s, t, W, logw, ess, sums)
        tot = sums.sum(axis=0)
        return s, t, W, logw, ess, tot[:4] / n, int(tot[4])
    from .weights import jackknife_weights, normalise_log_weights

    stream = _U64(_kernels.STREAM)
    mom = np.zeros(4)
    bad = 0
    for c0 in range(0, n, chunk):
        sl = slice(c0, min(c0 + chunk, n))
        m = sl.stop - sl.start
        base = (np.arange(c0 * k, (c0 + m) * k, dtype=np.uint64) * stream).reshape(m, k)
        r = counter_uniform(key, base)
        u, lq = _proposal_draw(counter_uniform(key, base + _U64(1)), knots, log_dens, b_tail,
                               lambda tail: counter_uniform(key, base[tail] + _U64(2)))
        u_pos = (np.arange(k)[None, :] % strata + r) / strata if strata > 1 else r
        s_c = st.s_lo[sl, None] + u_pos * grains.width[sl, None]
        g = 0.5 * (st.c[sl, None, :] + s_c[..., None] * st.d[sl, None, :])
        G = g[..., 0] + g[..., 1] + g[..., 2] + g[..., 3]
        lu, lG = np.log(u), np.log(G)
        t_c = u / G
        lp = dens.log_pdf_rows(t_c[..., None] * g, grains.rows[sl]).sum(axis=-1)
        lw = power * lp + (_kernels.LOG_HALF + lu - lG) - (lq + lG)
        bad += int(np.sum(~np.isfinite(lw)))
        w_c, ess[sl] = normalise_log_weights(lw.copy())
        if jackknife:
            w_c = jackknife_weights(w_c)
        uu = t_c * G
        mom += [np.sum(w_c * t_c), np.sum(w_c * t_c * t_c), np.sum(w_c * uu), np.sum(w_c * uu * uu)]
        s[sl], t[sl], W[sl], logw[sl] = s_c, t_c, w_c, lw
    return s, t, W, logw, ess, mom / n, bad


def bin_step(binner: "ContactBinner", grains: FixedGrains, s: np.ndarray, t: np.ndarray, W: np.ndarray,
             chunk: int, pf_n: int, pf_inv_dx: float) -> tuple[np.ndarray, float, float]:
    """Pass 2 (:func:`bin_candidates`) and the driver's residual histogram in one pass.

    Returns
    -------
    pf_halves : ndarray, shape (2, pf_n + 1)
        Weighted histogram of f = F / ``binner.scale`` of the even and of the odd grains, bins of
        1 / ``pf_inv_dx`` from 0, the last column the mass beyond (as :func:`force_halves_histogram`,
        with the solver's <F>).
    mean_w_x, mean_w_y : float
        <w_x>, <w_y> per grain (``GrainSample.mean_loads``).
    """
    st = grains.statics
    n = st.n
    if not compiled():
        bin_candidates(binner, grains, s, t, W, chunk)
        pf = np.zeros((2, pf_n + 1))
        swt = swts = 0.0
        for c0 in range(0, n, chunk):
            sl = slice(c0, min(c0 + chunk, n))
            F = t[sl, :, None] * (0.5 * (st.c[sl, None, :] + s[sl, :, None] * st.d[sl, None, :]))
            y = np.minimum((F * (1.0 / binner.scale)) * pf_inv_dx, pf_n).astype(np.intp)
            parity = (np.arange(sl.start, sl.stop) % 2)[:, None, None]
            w = np.broadcast_to(W[sl, :, None], F.shape)
            pf += np.bincount((y + parity * (pf_n + 1)).ravel(), weights=w.ravel(),
                              minlength=2 * (pf_n + 1)).reshape(2, pf_n + 1)
            wt = W[sl] * t[sl]
            swt += float(np.sum(wt))
            swts += float(np.sum(wt * s[sl]))
        return pf, 0.5 * (swt + swts) / n, 0.5 * (swt - swts) / n
    for c0 in range(0, n, chunk):  # the bandwidth rule's strided subsample (the first chunks)
        if not binner.wants_spread:
            break
        sl = slice(c0, min(c0 + chunk, n))
        F_c = t[sl, :, None] * (0.5 * (st.c[sl, None, :] + s[sl, :, None] * st.d[sl, None, :]))
        binner.add_spread(F_c, np.broadcast_to(W[sl, :, None], F_c.shape),
                          np.broadcast_to(grains.theta_red[sl, None, :], F_c.shape))
    rows = grains.rows2 if binner.n_th > 1 else np.zeros_like(grains.rows2)
    hist = np.zeros((BLOCKS, binner.hist.size))
    pf = np.zeros((BLOCKS, 2 * (pf_n + 1)))
    sums = np.zeros((BLOCKS, 4))
    _kernels.bin_step(s, t, W, st.c, st.d, rows, 1.0 / binner.scale, 1.0 / binner.x_edges[1], binner.grid.n_x,
                      float(pf_inv_dx), int(pf_n), hist, pf, sums)
    tot = sums.sum(axis=0)
    if not np.all(np.isfinite(tot)):
        raise FloatingPointError("non-finite force or weight passed to the density estimate")
    binner.add_counts(hist.sum(axis=0), float(tot[0]), float(tot[1]))
    return pf.sum(axis=0).reshape(2, pf_n + 1), 0.5 * (tot[2] + tot[3]) / n, 0.5 * (tot[2] - tot[3]) / n


# -- the coordination mix (method full-z), one block of z-grains at a time ------------------------------------
def z_log_weights(cone, y: np.ndarray, u: np.ndarray, logq: np.ndarray, load_coef: np.ndarray,
                  rows: np.ndarray, dens: "DensityEstimate", power: float, u_power: float, chunk: int) -> tuple:
    """Pass 1 of ``full-z`` on the grains of one z-block: log weights and loads of the candidates.

    Parameters
    ----------
    cone : ConeGrains
        The block's m grains (z contacts, slices of dimension d = z - 3).
    y : ndarray, shape (m, k, d)
        Slice coordinates of the candidates (x = origin + y basis, clipped at 0).
    u, logq : ndarray, shape (m, k)
        Scale u = 1ᵀF and the log density of its proposal.
    load_coef : ndarray, shape (m, 2, 1 + d)
        (w_x, w_y) / u = c0 + y . c (``zgrains._load_coefficients``).
    rows : ndarray of int, shape (m, z)
        Density-grid rows of the contacts.
    dens : DensityEstimate
    power : float
        Exponent of the structure factor (1/2).
    u_power : float
        Exponent of u in the cone's measure u^{z-3} du dsigma(x) (z - 3).
    chunk : int
        Grains per numpy pass (its (chunk, k, z) temporaries); the compiled kernel takes the block at once.

    Returns
    -------
    logw, w_x, w_y : ndarray, shape (m, k)
        log w = power sum_b log P(u x_b | row_b) + u_power log u - logq; the loads.
    F : ndarray, shape (m, k, z), or None
        The forces where the numpy path made them (pass 2 reuses them); the compiled path keeps none.
    """
    z = cone.z
    m, k = u.shape
    lw, wx, wy = np.empty((m, k)), np.empty((m, k)), np.empty((m, k))
    if compiled():
        _kernels.z_log_weights(_c(y), _c(u), _c(logq), _c(cone.origin), _c(cone.basis), _c(rows), _c(load_coef),
                               dens.log_cond_flat, dens.log_cond.shape[1], 1.0 / (dens.scale * dens.dx),
                               float(dens.x_centers[-1]), float(dens.tail_slope), 1.0 / dens.scale,
                               float(np.log(dens.scale)), float(power), float(u_power), lw, wx, wy)
        return lw, wx, wy, None
    F_all = np.empty((m, k, z))
    for c0 in range(0, m, chunk):
        sl = slice(c0, min(c0 + chunk, m))
        x = cone.coords_to_x(y[sl], sl)
        c = load_coef[sl]
        lx = np.repeat(c[:, None, 0, 0], k, axis=1)  # w_x / u: linear in y, no (m, k, z) temporary
        ly = np.repeat(c[:, None, 1, 0], k, axis=1)
        for j in range(y.shape[-1]):
            lx += y[sl, :, j] * c[:, None, 0, 1 + j]
            ly += y[sl, :, j] * c[:, None, 1, 1 + j]
        x *= u[sl, :, None]  # now F
        lw_c = power * dens.log_pdf_rows(x, rows[sl, None, :]).sum(axis=-1)
        if u_power != 0:
            lw_c += u_power * np.log(u[sl])
        lw_c -= logq[sl]
        lw[sl], wx[sl], wy[sl], F_all[sl] = lw_c, lx * u[sl], ly * u[sl], x
    return lw, wx, wy, F_all


def z_fused_candidates(cone, table: tuple, keys: tuple[int, int], k: int, load_coef: np.ndarray, rows: np.ndarray,
                       dens: "DensityEstimate", power: float, u_power: float, chunk: int) -> tuple:
    """The draws and pass 1 of ``full-z`` on one z-block (no tilt), from per-candidate counter streams.

    Candidate c = i k + j of grain i: u from ``table`` (``proposals.tabulate_mixture`` of the block's
    mixture in u, whose density the weights use exactly) at positions 2 c (and 2 c + 1 for its tail)
    of stream ``keys[0]``; the slice point by the rejection of
    :meth:`edwards_full.cone.ConeGrains.sample_coords` (uniform in the box, kept once x >= 0, so uniform on
    the slice), coordinate a of round r at position (r m k + c) d + a of stream ``keys[1]``: each round a
    compact stream.  (Positions spaced by 2^16 per candidate, an earlier layout, biased the fixed point:
    SplitMix64 of counters whose low 16 bits never change is not uniform enough for self-normalised
    weights; measured <F>_4/<F> 0.9767 against 0.9763 on the mix at 50 000 grains.)  A draw depends on
    its index alone: both paths draw the same numbers.

    Returns
    -------
    y : ndarray, shape (m, k, d)
    u, logw, w_x, w_y : ndarray, shape (m, k)
        As :func:`z_log_weights`.
    F : ndarray, shape (m, k, z), or None
        As :func:`z_log_weights`.
    proposals : int
        Box points drawn (m k where no rejection is needed).
    """
    knots, log_dens, b_tail = table
    m, z, d = cone.n, cone.z, cone.dim
    width = cone.hi - cone.lo
    key_u, key_x = (int(x) for x in keys)
    if compiled():
        y, u, lw, wx, wy = np.empty((m, k, d)), np.empty((m, k)), np.empty((m, k)), np.empty((m, k)), np.empty((m, k))
        props = np.zeros(m, np.int64)
        _kernels.z_fused(_U64(key_u), _U64(key_x), _c(cone.lo), _c(width), _c(cone.origin), _c(cone.basis), knots,
                         log_dens, float(b_tail), _c(rows), _c(load_coef), dens.log_cond_flat, dens.log_cond.shape[1],
                         1.0 / (dens.scale * dens.dx), float(dens.x_centers[-1]), float(dens.tail_slope),
                         1.0 / dens.scale, float(np.log(dens.scale)), float(power), float(u_power),
                         y, u, lw, wx, wy, props)
        if np.any(props < 0):
            raise RuntimeError(f"slice sampling: {int(np.sum(props < 0))} grains with z = {z} still had a point "
                               "outside the slice after the stream's rejection rounds (a near-degenerate grain?)")
        return y, u, lw, wx, wy, None, int(props.sum())
    y, u, lq = np.empty((m, k, d)), np.empty((m, k)), np.empty((m, k))
    props = 0
    plane = _U64(m * k * d)
    for c0 in range(0, m, chunk):
        sl = slice(c0, min(c0 + chunk, m))
        mc = sl.stop - sl.start
        cand = np.arange(c0 * k, (c0 + mc) * k, dtype=np.uint64).reshape(mc, k)
        u[sl], lq[sl] = _proposal_draw(counter_uniform(key_u, _U64(2) * cand), knots, log_dens, b_tail,
                                       lambda tail: counter_uniform(key_u, _U64(2) * cand[tail] + _U64(1)))
        lo, wd = cone.lo[sl], width[sl]
        yc = np.empty((mc, k, d))
        for a in range(d):
            yc[..., a] = lo[:, None, a] + counter_uniform(key_x, cand * _U64(d) + _U64(a)) * wd[:, None, a]
        props += mc * k
        if d >= 2:  # the box's points outside the slice: drawn again, round r from its own plane
            origin, basis = cone.origin[sl], cone.basis[sl]
            yf, cf = yc.reshape(-1, d), cand.ravel()
            bad = np.flatnonzero(np.any(_affine_pts(origin, basis, yc) < 0.0, axis=-1).ravel())
            r = 1
            while bad.size:
                if r >= _kernels.ZMAX_ROUNDS:
                    raise RuntimeError(f"slice sampling: {bad.size} points of grains with z = {z} still outside "
                                       "the slice after the stream's rejection rounds (a near-degenerate grain?)")
                g = bad // k
                yb = np.empty((bad.size, d))
                for a in range(d):
                    pos = _U64(r) * plane + cf[bad] * _U64(d) + _U64(a)
                    yb[:, a] = lo[g, a] + counter_uniform(key_x, pos) * wd[g, a]
                xb = origin[g].copy()
                for a in range(d):
                    xb += yb[:, a, None] * basis[g, a, :]
                ok = np.all(xb >= 0.0, axis=-1)
                yf[bad[ok]] = yb[ok]
                props += bad.size
                bad = bad[~ok]
                r += 1
        y[sl] = yc
    lw, wx, wy, F = z_log_weights(cone, y, u, lq, load_coef, rows, dens, power, u_power, chunk)
    return y, u, lw, wx, wy, F, props


def _affine_pts(origin: np.ndarray, basis: np.ndarray, y: np.ndarray) -> np.ndarray:
    """origin + y @ basis per grain, summed in the order of ``cone._affine`` (and of the kernels)."""
    x = np.repeat(origin[:, None, :], y.shape[1], axis=1)
    for j in range(y.shape[-1]):
        x += y[..., j, None] * basis[:, None, j, :]
    return x


def z_bin(counts: np.ndarray, cone, y: np.ndarray, u: np.ndarray, W: np.ndarray, F: np.ndarray | None,
          group: np.ndarray, growth: float, inv_x: float, n_x: int, chunk: int) -> tuple[float, float]:
    """Pass 2 of ``full-z`` on the grains of one z-block: the weighted contacts into ``counts``.

    Every candidate's contact F_b = (u x_b) / ``growth`` (``F`` unscaled where pass 1 kept it, else made
    from ``y``, ``u``) at bin min(F inv_x, n_x) of group (grain parity + ``group[i, b]``), groups of
    n_x + 1 cells: ``counts`` (n_groups (n_x + 1),) is added to in place.  Shapes as
    :func:`z_log_weights`, ``group`` (m, z) of int.

    Returns
    -------
    w_sum, w2_sum : float
        Sum of the contacts' weights and of their squares.
    """
    m, k = u.shape
    if compiled():
        cnt = np.zeros((BLOCKS, counts.size))
        sums = np.zeros((BLOCKS, 2))
        _kernels.z_bin(_c(y), _c(u), _c(W), _c(cone.origin), _c(cone.basis), _c(group.astype(np.intp)),
                       float(growth), float(inv_x), int(n_x), 0, cnt, sums)
        counts += cnt.sum(axis=0)
        tot = sums.sum(axis=0)
        return float(tot[0]), float(tot[1])
    w_sum = w2_sum = 0.0
    for c0 in range(0, m, chunk):
        sl = slice(c0, min(c0 + chunk, m))
        if F is None:
            Fc = cone.coords_to_x(y[sl], sl)
            Fc *= u[sl, :, None]
        else:
            Fc = F[sl]
        if growth != 1.0:
            Fc = Fc / growth
        wf = np.broadcast_to(W[sl, :, None], Fc.shape).ravel()
        ix = np.minimum(Fc.ravel() * inv_x, n_x).astype(np.intp)
        g = (np.arange(sl.start, sl.stop) % 2)[:, None, None] + group[sl, None, :]
        ix += np.broadcast_to(g * (n_x + 1), Fc.shape).ravel()
        counts += np.bincount(ix, weights=wf, minlength=counts.size)
        w_sum += float(wf.sum())
        w2_sum += float(np.einsum("i,i->", wf, wf))  # no BLAS call: its threads spin (full.py)
    return w_sum, w2_sum


# -- the driver's residual -------------------------------------------------------------------------------
def force_halves_histogram(sample: "GrainSample", n_bins: int, inv_width: float, chunk: int) -> np.ndarray:
    """Weighted histogram of f = F/<F> of the even and of the odd grains, shape (2, n_bins + 1).

    Uniform bins of width 1 / ``inv_width`` from 0; the last column of each row holds the mass
    beyond the grid.  Both halves use the mean force of the whole sample.
    """
    return contact_histogram(sample, n_bins, inv_width, chunk, halves=True)[0]


def thin_columns(weight: np.ndarray, m: int, u: np.ndarray, rows: int) -> np.ndarray:
    """Columns of ``m`` systematic draws within every row of ``weight`` (:func:`population.thin_columns`).

    Compiled: :func:`_kernels.thin_rows`, one pass a row; numpy: ``rows`` rows at a time by counts and
    ``np.repeat``.  The same formula (the cumulative sum of w / sum w, in column order) on both.

    Parameters
    ----------
    weight : ndarray, shape (n, k)
    m : int
    u : ndarray, shape (n,)
        One uniform on [0, 1) a row.
    rows : int
        Rows a numpy chunk.

    Returns
    -------
    ndarray of int, shape (n, m)
    """
    n, k = weight.shape
    out = np.empty((n, m), dtype=np.intp)
    if compiled():
        _kernels.thin_rows(np.ascontiguousarray(weight, dtype=float), np.ascontiguousarray(u, dtype=float), m, out)
        return out
    columns = np.tile(np.arange(k), min(n, rows))
    for a in range(0, n, rows):  # chunks of rows: no fresh n x k temporaries (page faults cost more)
        b = min(a + rows, n)
        w = np.clip(weight[a:b], 0.0, None)
        total = w.sum(axis=1, keepdims=True)
        empty = ~(total[:, 0] > 0)
        if empty.any():
            w[empty], total[empty] = 1.0, float(k)
        cw = np.cumsum(w / total, axis=1)
        cw[:, -1] = 1.0
        below = np.floor(cw * m - u[a:b, None]) + 1.0   # positions at or below each cumulative sum
        np.clip(below, 0.0, m, out=below)
        counts = np.diff(below.astype(np.intp), axis=1, prepend=0)
        out[a:b] = np.repeat(columns[:(b - a) * k], counts.ravel()).reshape(b - a, m)
    return out


def uniform_histogram(values: np.ndarray, weights: np.ndarray | None, lo: float, hi: float, n_bins: int,
                      scale: float, chunk: int) -> np.ndarray:
    """Weighted histogram of ``values / scale`` on ``n_bins`` uniform bins of [lo, hi], shape (n_bins,).

    The last bin holds ``hi``; values outside and NaN are dropped.  Compiled:
    :func:`_kernels.hist1d` over fixed blocks of the values; numpy: the bin by arithmetic and
    ``np.bincount``, ``chunk`` values at a time (small temporaries).  One formula for the bin,
    ``int((v / scale - lo) n_bins / (hi - lo))``, so both paths bin every value alike.
    """
    v = np.ascontiguousarray(values, dtype=float).ravel()
    w = None if weights is None else np.ascontiguousarray(weights, dtype=float).ravel()
    inv = n_bins / (hi - lo)
    if compiled():
        blocks = np.zeros((BLOCKS, n_bins))
        _kernels.hist1d(v, v if w is None else w, w is None, float(scale), float(lo), float(hi), inv, n_bins, blocks)
        return blocks.sum(axis=0)
    out = np.zeros(n_bins)
    for a in range(0, v.size, chunk):
        x = v[a:a + chunk] / scale
        keep = (x >= lo) & (x <= hi)
        i = ((x[keep] - lo) * inv).astype(np.intp)
        np.minimum(i, n_bins - 1, out=i)  # the right edge belongs to the last bin
        out += np.bincount(i, None if w is None else w[a:a + chunk][keep], minlength=n_bins)
    return out


def load_histogram(s: np.ndarray, t: np.ndarray, W: np.ndarray, C: np.ndarray, D: np.ndarray, scale: float,
                   lo: float, hi: float, n_bins: int, chunk: int) -> np.ndarray:
    """Weighted histogram of the loads w = t (C + s D) / 2 of every candidate over ``scale``, shape (n_bins,).

    A grain's load on an axis is linear in its (s, t), C and D its contacts' sums on that axis
    (:func:`edwards_full.observables.pdf_w`).  Uniform bins of [lo, hi], the last holding ``hi``.
    Compiled: :func:`_kernels.load_hist` (no array of the loads); numpy: ``chunk`` grains at a time.

    Parameters
    ----------
    s, t, W : ndarray, shape (n, k)
    C, D : ndarray, shape (n,)
    scale, lo, hi : float
    n_bins, chunk : int
    """
    inv = n_bins / (hi - lo)
    if compiled():
        blocks = np.zeros((BLOCKS, n_bins))
        _kernels.load_hist(_c(s), _c(t), _c(W), _c(C), _c(D), float(scale), float(lo), float(hi), inv, n_bins,
                           blocks)
        return blocks.sum(axis=0)
    out = np.zeros(n_bins)
    for a in range(0, s.shape[0], chunk):
        sl = slice(a, a + chunk)
        v = ((0.5 * t[sl]) * (C[sl, None] + s[sl] * D[sl, None]) / scale).ravel()
        keep = (v >= lo) & (v <= hi)
        i = np.minimum(((v[keep] - lo) * inv).astype(np.intp), n_bins - 1)
        out += np.bincount(i, W[sl].ravel()[keep], minlength=n_bins)
    return out


def contact_maps(theta: np.ndarray, c: np.ndarray, d: np.ndarray, quantity: str) -> tuple[np.ndarray, np.ndarray]:
    """(c, d) of q = t (c + s d) / 2 per contact (arrays of one shape): the force, or |F cos theta|
    (c and d times |cos theta|: F >= 0 on stable loads)."""
    if quantity == "F":
        return c, d
    if quantity == "Fx":
        a = np.abs(np.cos(theta))
        return c * a, d * a
    raise ValueError(f"unknown contact quantity {quantity!r}; choose 'F' or 'Fx'")


def contact_histogram(sample: "GrainSample", n_bins: int, inv_width: float, chunk: int, quantity: str = "F",
                      halves: bool = False) -> tuple[np.ndarray, float, float, float]:
    """Weighted histogram of q/<q> over every candidate contact of ``sample``, q the force or |F_x|.

    Uniform bins of width 1 / ``inv_width`` from 0, the last column the mass beyond the grid; each
    contact carries its candidate's weight.  Compiled: :func:`_kernels.weighted_force_sums` (the
    mean) and :func:`_kernels.bin_contacts`, two passes over the contacts in fixed grain blocks;
    numpy: the same two passes ``chunk`` grains at a time.

    Parameters
    ----------
    sample : GrainSample
    n_bins : int
    inv_width : float
    chunk : int
        Grains a numpy chunk.
    quantity : {"F", "Fx"}
        The force F = t (c + s d) / 2 or |F cos theta| (c and d times |cos theta|).
    halves : bool
        One row for the even and one for the odd grains (the driver's residual), shape (2, n_bins + 1).

    Returns
    -------
    hist : ndarray, shape (n_bins + 1,) or (2, n_bins + 1)
    mean : float
        <q> over the contacts.
    sum_w, sum_w2 : float
        Sums of the contacts' weights and of their squares (the Kish size is sum_w^2 / sum_w2).
    """
    st, s, t, W = sample.statics, sample.s, sample.t, sample.weight
    c, d = contact_maps(st.theta, st.c, st.d, quantity)
    n_rows = 2 if halves else 1
    if compiled():
        sums = np.zeros(BLOCKS)
        _kernels.weighted_force_sums(s, t, W, c, d, sums)
        mean = float(sums.sum()) / (4.0 * float(W.sum()))
        parity = (np.arange(sample.n) % 2) if halves else np.zeros(sample.n, dtype=np.int64)
        rows = np.broadcast_to(parity[:, None], (sample.n, 4))  # even / odd half, or one row
        blocks = np.zeros((BLOCKS, n_rows * (n_bins + 1)))
        wsums = np.zeros((BLOCKS, 2))
        _kernels.bin_contacts(s, t, W, c, d, rows, 1.0 / mean, inv_width, n_bins, blocks, wsums)
        sum_w, sum_w2 = wsums.sum(axis=0)
        hist = blocks.sum(axis=0).reshape(n_rows, n_bins + 1)
        return (hist if halves else hist[0]), mean, float(sum_w), float(sum_w2)
    sumF = 0.0
    for a in range(0, sample.n, chunk):
        sl = slice(a, a + chunk)
        G = 0.5 * (c[sl].sum(axis=1)[:, None] + s[sl] * d[sl].sum(axis=1)[:, None])
        sumF += float(np.sum(W[sl] * t[sl] * G))
    mean = sumF / (4.0 * float(W.sum()))
    hist = np.zeros((n_rows, n_bins + 1))
    for a in range(0, sample.n, chunk):
        sl = slice(a, a + chunk)
        F = 0.5 * t[sl][..., None] * (c[sl][:, None, :] + s[sl][..., None] * d[sl][:, None, :])
        ix = np.minimum(F * (inv_width / mean), n_bins).astype(np.intp)
        w = np.broadcast_to(W[sl][..., None], F.shape)
        parity = ((np.arange(sl.start, sl.start + F.shape[0]) % 2) if halves else np.zeros(F.shape[0], int))
        hist += np.bincount((ix + parity[:, None, None] * (n_bins + 1)).ravel(), weights=w.ravel(),
                            minlength=n_rows * (n_bins + 1)).reshape(n_rows, n_bins + 1)
    sum_w, sum_w2 = 4.0 * float(W.sum()), 4.0 * float(np.einsum("ij,ij->", W, W))
    return (hist if halves else hist[0]), mean, sum_w, sum_w2


def contact_values(sample: "GrainSample", index: np.ndarray, quantity: str = "F") -> np.ndarray:
    """q of the contacts at flat positions ``index`` of :meth:`GrainSample.contacts`' order, as the kernels
    compute it (t (c + s d) / 2, :func:`contact_maps`), shape (index.size,)."""
    i, j, b = np.unravel_index(index, (sample.n, sample.k, 4))
    st = sample.statics
    c, d = contact_maps(st.theta[i, b], st.c[i, b], st.d[i, b], quantity)
    return sample.t[i, j] * (0.5 * (c + sample.s[i, j] * d))


# -- the sampler's statistics (each numpy pass in edwards_full.sampling.statistics) -------------------
def _c(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a)


def pst_compiled(b, s_edges: np.ndarray, t_edges: np.ndarray, hist_blocks: int) -> dict[str, np.ndarray]:
    """The ``pst`` statistic of a block in one compiled pass (its numpy twin's bins)."""
    ns, nt = s_edges.size - 1, t_edges.size - 1
    s_lo, s_hi, t_lo, t_hi = float(s_edges[0]), float(s_edges[-1]), float(t_edges[0]), float(t_edges[-1])
    hist, out = np.zeros((hist_blocks, ns * nt)), np.zeros(hist_blocks)
    _kernels.hist2d(_c(b.s), _c(b.t), _c(b.W), float(b.law.t_norm), s_lo, s_hi, ns / (s_hi - s_lo), ns,
                    t_lo, t_hi, nt / (t_hi - t_lo), nt, hist, out)
    return {"weight": hist.sum(axis=0), "outside": np.array([out.sum()])}


def pair_compiled(b, sep_edges: np.ndarray, f_edges: np.ndarray, hist_blocks: int) -> dict[str, np.ndarray]:
    """The ``pair`` statistic of a block in one compiled pass per grain (its numpy twin's bins and sums)."""
    nb, nf = sep_edges.size - 1, f_edges.size - 1
    st = b.statics
    sums, hist, out = np.zeros((hist_blocks, 4, nb)), np.zeros((hist_blocks, nb * nf * nf)), np.zeros(hist_blocks)
    _kernels.pair_sums(_c(b.theta), _c(b.s), _c(b.t), _c(b.W), _c(st.c), _c(st.d), float(b.law.F_norm),
                       nb / np.pi, nb, float(f_edges[-1]), nf / float(f_edges[-1]), nf, sums, hist, out)
    S0, S1, S11, S12 = sums.sum(axis=0)
    return {"sum_w": S0, "sum_wf1": S1, "sum_wf2": S1.copy(), "sum_wf1f1": S11, "sum_wf2f2": S11.copy(),
            "sum_wf1f2": S12, "hist": hist.sum(axis=0), "hist_outside": np.array([out.sum()])}


def upsilon_compiled(b, s_edges: np.ndarray, t_edges: np.ndarray, l_edges: np.ndarray,
                     hist_blocks: int) -> dict[str, np.ndarray]:
    """The ``upsilon`` statistic of a block in one compiled pass (its numpy twin's bins and sums)."""
    ns, nt, nl = s_edges.size - 1, t_edges.size - 1, l_edges.size - 1
    dens: "DensityEstimate" = b.law.density
    rows = dens.theta_index(dens.symmetry.reduce(b.theta))
    st, n_x = b.statics, dens.log_cond.shape[1]
    size = ns * nt * (nl + 2)
    h, sl, out = np.zeros((hist_blocks, size)), np.zeros((hist_blocks, ns * nt)), np.zeros(hist_blocks)
    _kernels.upsilon_sums(_c(b.s), _c(b.t), _c(b.W), _c(st.c), _c(st.d), _c(rows * n_x), dens.log_cond_flat, n_x,
                          1.0 / (dens.scale * dens.dx), float(dens.x_centers[-1]), float(dens.tail_slope),
                          1.0 / dens.scale, float(np.log(dens.scale)), float(b.law.t_norm),
                          ns, ns / 2.0, nt, nt / 6.0, float(l_edges[0]), float(l_edges[-1]),
                          nl / float(l_edges[-1] - l_edges[0]), nl, h, sl, out)
    return {"weight": h.sum(axis=0), "outside": np.array([out.sum()]), "sum_wlog": sl.sum(axis=0)}
