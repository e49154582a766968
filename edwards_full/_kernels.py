"""Compiled inner loops of the full solver (optional: ``pip install 'edwards_full[fast]'``).

The full solver's iteration touches 4 k contacts per grain twice: once to
weigh the candidates (forces, proposal density, log P lookups), once to bin
the weighted contacts into the next density.  In numpy each of those steps
is a pass over a (chunk, k, 4) temporary; numba fuses them into one pass per
grain and spreads the grains over the cores.  The fused step (the default:
:func:`fused_candidates`, :func:`bin_step`) and the MSTE's pool (:func:`msa_pool`)
draw their random numbers in the kernel from counter streams (:func:`_u01`,
SplitMix64 of a key drawn by the solver's numpy ``Generator`` plus the draw's
index), which the numpy twins in :mod:`edwards_full.kernels` reproduce; the other
kernels take draws made by the Generator in the same order as numpy.  Either way a
run with and without the kernels is the same computation, equal to rounding (tested).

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
LOG_HALF = math.log(0.5)


def enabled() -> bool:
    """True when the compiled kernels are used (numba importable, not switched off)."""
    return ENABLED


def single_thread() -> None:
    """Run this thread's kernels on one numba thread (numba's setting is thread-local)."""
    if AVAILABLE:
        _nb.set_num_threads(1)


def get_thread_count() -> int:
    return int(_nb.get_num_threads())


def set_thread_count(n: int) -> None:
    _nb.set_num_threads(int(n))


def max_thread_count() -> int:
    return int(_nb.config.NUMBA_NUM_THREADS)


def threads_started() -> bool:
    """Whether this process has launched numba's thread pool (a parallel kernel has run): after that a
    fork is unsafe (the child would inherit the pool's locks, not its threads).  True where unknown."""
    if not AVAILABLE:
        return False
    try:
        from numba.np.ufunc import parallel
    except ImportError:  # pragma: no cover - another numba layout
        return True
    return bool(getattr(parallel, "_is_initialized", True))


def concurrent_calls_safe() -> bool:
    """Whether kernels may run in several Python threads at once (not under numba's workqueue layer)."""
    if not AVAILABLE:
        return True
    try:
        layer = _nb.threading_layer()
    except ValueError:  # no parallel kernel has run yet: run one to initialise the layer
        tmp = np.zeros(2)
        weighted_force_sums(tmp.reshape(1, 2), tmp.reshape(1, 2), tmp.reshape(1, 2), np.zeros((1, 4)),
                            np.zeros((1, 4)), np.zeros(1))
        layer = _nb.threading_layer()
    return layer != "workqueue"


_CACHE_WARNED = False


def _cache_warning(why: str) -> None:
    global _CACHE_WARNED
    if not _CACHE_WARNED:  # once a process: every kernel meets the same disk
        _CACHE_WARNED = True
        import warnings

        warnings.warn(f"numba's kernel cache is off ({why}): the kernels are compiled in memory each run "
                      "(tens of seconds); set NUMBA_CACHE_DIR to a writable directory to keep them",
                      RuntimeWarning, stacklevel=3)


def _cached(**options):
    """``numba.njit(cache=True, **options)``, falling back to no cache where it cannot be kept.

    An unwritable install without a writable user cache has no cache *locator* (numba raises at
    decoration, i.e. at import); a full disk or a file-size limit (EFBIG, ENOSPC) fails the cache
    write after a compilation, inside the first call.  Either way the kernels still run, compiled in
    memory, and the run says so once (:func:`_cache_warning`) instead of failing.
    """
    def decorate(f):
        try:
            disp = _nb.njit(cache=True, **options)(f)
        except RuntimeError as err:  # "cannot cache function ...: no locator available for file ..."
            _cache_warning(str(err).split(": ", 1)[-1])
            return _nb.njit(**options)(f)
        save = disp._cache.save_overload

        def save_or_drop(sig, data):
            try:
                save(sig, data)
            except OSError as err:
                from numba.core.caching import NullCache

                disp._cache = NullCache()
                _cache_warning(f"writing it failed: {err.strerror or err}")
        disp._cache.save_overload = save_or_drop
        return disp
    return decorate


if AVAILABLE:
    _jit = _cached(parallel=True, nogil=True)
    _serial = _cached(nogil=True)
    prange = _nb.prange
else:  # pragma: no cover
    def _jit(f):
        return f
    _serial = _jit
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
        c0, c1, c2, c3 = c[i, 0], c[i, 1], c[i, 2], c[i, 3]
        d0, d1, d2, d3 = d[i, 0], d[i, 1], d[i, 2], d[i, 3]
        r0, r1, r2, r3 = rows[i, 0] * n_x, rows[i, 1] * n_x, rows[i, 2] * n_x, rows[i, 3] * n_x
        lo_i, w_i = s_lo[i], width[i]
        for j in range(k):
            if strata == 1:  # no integer modulo in the default (independent s): the same value
                s = lo_i + r_strat[i, j] * w_i
            else:
                s = lo_i + (((j % strata) + r_strat[i, j]) / strata) * w_i
            g0 = 0.5 * (c0 + s * d0)
            g1 = 0.5 * (c1 + s * d1)
            g2 = 0.5 * (c2 + s * d2)
            g3 = 0.5 * (c3 + s * d3)
            G = g0 + g1 + g2 + g3
            u = ug[i, j] / (b2 if heavy[i, j] else b1)
            lu = math.log(u)
            l1 = log1m_eps + (la1b1 + (a1 - 1.0) * lu - b1 * u - lgam_a1)
            l2 = log_eps + (la2b2 + (a2 - 1.0) * lu - b2 * u - lgam_a2)
            hi = max(l1, l2)
            lG = math.log(G)
            logq = hi + math.log1p(math.exp(-abs(l1 - l2))) + lG
            t = u / G
            lp = (_log_p(t * g0, r0, flat, n_x, inv_sdx, last, x_last, tail_slope, inv_scale) - log_scale)
            lp += (_log_p(t * g1, r1, flat, n_x, inv_sdx, last, x_last, tail_slope, inv_scale) - log_scale)
            lp += (_log_p(t * g2, r2, flat, n_x, inv_sdx, last, x_last, tail_slope, inv_scale) - log_scale)
            lp += (_log_p(t * g3, r3, flat, n_x, inv_sdx, last, x_last, tail_slope, inv_scale) - log_scale)
            s_out[i, j] = s
            t_out[i, j] = t
            G_out[i, j] = G
            logw_out[i, j] = power * lp + (LOG_HALF + lu - lG) - logq  # log(t / 2), t = u / G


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
        ess_out[i] = _normalise_row(logw[i], m, w_out[i], k)


if AVAILABLE:
    _inline = _cached(inline="always")
else:  # pragma: no cover
    def _inline(f):
        return f


@_inline
def _jackknife_row(w_row, k):  # pragma: no cover - compiled
    """In place, one grain's k weights: :func:`edwards_full.population.jackknife_weights` (same formulas)."""
    S = 0.0
    mx = 0.0
    for j in range(k):
        S += w_row[j]
        if w_row[j] > mx:
            mx = w_row[j]
    if mx > 0.5 * S:  # one candidate dominates: keep the plain weights
        for j in range(k):
            w_row[j] /= S
        return
    A = 0.0
    for j in range(k):
        A += 1.0 / (S - w_row[j])
    for j in range(k):
        wj = w_row[j]
        w_row[j] = wj * (k / S) - (A - 1.0 / (S - wj)) * wj * ((k - 1) / k)


@_jit
def jackknife_rows(w):  # pragma: no cover - compiled
    """In place: :func:`edwards_full.population.jackknife_weights` (same formulas)."""
    n, k = w.shape
    for i in prange(n):
        _jackknife_row(w[i], k)


@_inline
def _log_p(F, row, flat, n_x, inv_sdx, last, x_last, tail_slope, inv_scale):  # pragma: no cover - compiled
    """log P(F | row) in grid units, as ``DensityEstimate.log_pdf_rows`` before its - log(scale)."""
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
    return val


@_inline
def _normalise_row(logw_row, mx, w_row, k):  # pragma: no cover - compiled
    """One grain's weights exp(log w - max) / sum into ``w_row``; returns their Kish ESS fraction
    (normalise_rows and the fused step share it: the same operations in the same order)."""
    S = 0.0
    for j in range(k):
        z = logw_row[j] - mx
        e = 0.0 if z < -500.0 else math.exp(z)
        w_row[j] = e
        S += e
    q = 0.0
    for j in range(k):
        w_row[j] /= S
        q += w_row[j] * w_row[j]
    return 1.0 / (q * k)


@_inline
def _block(n, nb, blk):  # pragma: no cover - compiled
    """Grains [lo, hi) of block ``blk`` of ``nb`` (fixed blocks: thread-count independent sums)."""
    return (n * blk) // nb, (n * (blk + 1)) // nb


@_inline
def _ubin(v, lo, scale, n):  # pragma: no cover - compiled
    """Uniform-bin index floor((v - lo) scale) clipped to [0, n), as ``sampling._bin_index``."""
    return min(max(int(math.floor((v - lo) * scale)), 0), n - 1)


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


@_serial
def sort_order(x, lo, hi, order_out, count, max_shifts):  # pragma: no cover - compiled
    """The order that sorts ``x`` (all within [lo, hi]) ascending, by one bucket pass: ``order_out`` (m,).

    One bucket per value (``count`` (m + 1,) int64 scratch), then an insertion sort within each
    bucket (about one element): O(m) against argsort's O(m log m).  Equal values keep their input
    order; for distinct values the order is the only one, argsort's.  False, the order unfinished,
    once the insertion sorts have moved more than ``max_shifts`` values (a law whose far tail
    stretches [lo, hi] crowds distinct values into a few buckets: O(m^2); equal values cost no
    shift); True otherwise.
    """
    m = x.size
    scale = m / (hi - lo)
    count[:] = 0
    for i in range(m):
        b = int((x[i] - lo) * scale)
        b = min(max(b, 0), m - 1)
        count[b + 1] += 1
    for b in range(m):
        count[b + 1] += count[b]
    for i in range(m):
        b = int((x[i] - lo) * scale)
        b = min(max(b, 0), m - 1)
        order_out[count[b]] = i
        count[b] += 1
    # count[b] is now the end of bucket b; its start is the previous bucket's end
    start = 0
    shifts = 0
    for b in range(m):
        end = count[b]
        for p in range(start + 1, end):  # insertion sort of the bucket
            v = order_out[p]
            xv = x[v]
            q = p - 1
            while q >= start and x[order_out[q]] > xv:
                order_out[q + 1] = order_out[q]
                q -= 1
            order_out[q + 1] = v
            shifts += p - 1 - q
            if shifts > max_shifts:
                return False
        start = end
    return True


@_serial
def sorted_search(a, v_sorted, order, right, out):  # pragma: no cover - compiled
    """``out[order] = searchsorted(a, v_sorted, side)`` for ``v_sorted`` ascending, by one merge pass.

    ``a`` (m,) ascending; ``side`` "right" where ``right``, else "left"; a NaN query goes past the end
    (numpy's order).  O(m + n) against the n binary searches' O(n log m).
    """
    m = a.size
    j = 0
    for p in range(order.size):
        i = order[p]
        x = v_sorted[p]
        if x != x:
            out[i] = m
            continue
        if right:
            while j < m and a[j] <= x:
                j += 1
        else:
            while j < m and a[j] < x:
                j += 1
        out[i] = j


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


@_jit
def grain_statics(theta, c_out, d_out, lohi_out):  # pragma: no cover - compiled
    """:func:`edwards_full.statics.solve_grains` in one pass per grain; returns the singular count.

    Per grain: the hemisphere matrix of Eq. (wmapping), Gaussian elimination with
    partial pivoting for the loads (1, 0) and (0, 1) (columns a and b), then
    c = a + b, d = a - b and the closed-form stable interval (as
    :func:`~edwards_full.statics.stable_interval`).  ``theta, c_out, d_out`` (n, 4),
    ``lohi_out`` (n, 2).  A singular matrix leaves its row NaN and is counted (the
    caller falls back to numpy, which raises).
    """
    n = theta.shape[0]
    nb = min(BLOCKS, n)
    scratch = np.empty((nb, 4, 6))  # one augmented matrix per grain block: no allocation per grain
    bad = np.zeros(nb, dtype=np.int64)
    for blk in prange(nb):
        lo, hi = _block(n, nb, blk)
        bad[blk] = _statics_rows(theta, lo, hi, scratch[blk], c_out, d_out, lohi_out)
    return bad.sum()


@_inline
def _statics_rows(theta, lo_row, hi_row, A, c_out, d_out, lohi_out):  # pragma: no cover - compiled
    singular = 0
    for i in range(lo_row, hi_row):
        A[:, :] = 0.0
        for b in range(4):
            co = math.cos(theta[i, b])
            si = math.sin(theta[i, b])
            if co > 0:
                A[0, b] = co
            else:
                A[1, b] = -co
            if si > 0:
                A[2, b] = si
            else:
                A[3, b] = -si
        A[0, 4] = 1.0
        A[1, 4] = 1.0
        A[2, 5] = 1.0
        A[3, 5] = 1.0
        ok = True
        for col in range(4):
            p = col
            for r in range(col + 1, 4):
                if abs(A[r, col]) > abs(A[p, col]):
                    p = r
            if A[p, col] == 0.0:
                ok = False
                break
            if p != col:
                for q in range(6):
                    tmp = A[col, q]
                    A[col, q] = A[p, q]
                    A[p, q] = tmp
            for r in range(col + 1, 4):
                f = A[r, col] / A[col, col]
                if f != 0.0:
                    for q in range(col, 6):
                        A[r, q] -= f * A[col, q]
        if not ok:
            singular += 1
            for b in range(4):
                c_out[i, b] = np.nan
                d_out[i, b] = np.nan
            lohi_out[i, 0] = np.nan
            lohi_out[i, 1] = np.nan
            continue
        for r in range(3, -1, -1):  # back substitution, both load columns
            for q in range(4, 6):
                acc = A[r, q]
                for m in range(r + 1, 4):
                    acc -= A[r, m] * A[m, q]
                A[r, q] = acc / A[r, r]
        s_lo = -1.0
        s_hi = 1.0
        never = False
        for b in range(4):
            cb = A[b, 4] + A[b, 5]
            db = A[b, 4] - A[b, 5]
            c_out[i, b] = cb
            d_out[i, b] = db
            if db > 0:
                s_lo = max(s_lo, -cb / db)
            elif db < 0:
                s_hi = min(s_hi, -cb / db)
            elif cb <= 0:
                never = True
        if never:
            s_hi = s_lo
        lohi_out[i, 0] = s_lo
        lohi_out[i, 1] = s_hi
    return singular


@_jit
def steric_mask(theta, exclusion, keep_out):  # pragma: no cover - compiled
    """:func:`edwards_full.fabric.steric_ok` per grain (cyclic gaps of sorted angles >= exclusion)."""
    n = theta.shape[0]
    two_pi = 2.0 * math.pi
    for i in prange(n):
        ok = True
        for b in range(4):
            nxt = theta[i, b + 1] if b < 3 else theta[i, 0] + two_pi
            if nxt - theta[i, b] < exclusion:
                ok = False
        keep_out[i] = ok


@_serial
def quartered_angles(u, exclusion, theta_out):  # pragma: no cover - compiled
    """Quartered fabric draws: theta_j = (j + u_j) pi/2, kept where every cyclic gap >= exclusion.

    ``u`` (m, 4) uniform draws; accepted rows are written in order to the front of
    ``theta_out`` (m, 4); returns their number (as ``theta[steric_ok(theta)]``).
    """
    m = u.shape[0]
    q = 0.5 * math.pi
    two_pi = 2.0 * math.pi
    kept = 0
    for i in range(m):  # serial: the output order is the input order
        t0 = u[i, 0] * q
        t1 = q + u[i, 1] * q
        t2 = 2.0 * q + u[i, 2] * q
        t3 = 3.0 * q + u[i, 3] * q
        if (t1 - t0 >= exclusion and t2 - t1 >= exclusion and t3 - t2 >= exclusion
                and (t0 + two_pi) - t3 >= exclusion):
            theta_out[kept, 0] = t0
            theta_out[kept, 1] = t1
            theta_out[kept, 2] = t2
            theta_out[kept, 3] = t3
            kept += 1
    return kept


@_jit
def reduce_angles(theta, level, out):  # pragma: no cover - compiled
    """:meth:`edwards_full.scene.Symmetry.reduce` for level 1 (reflect) or 2 (quarter-mirror), any shape."""
    a = theta.ravel()
    o = out.ravel()
    q = 0.5 * math.pi
    for i in prange(a.size):
        x = a[i] % q  # Python's float modulo, as numpy.mod (fmod, exact): [0, pi/2)
        if level == 2:
            o[i] = min(x, q - x)
        else:
            odd = (math.floor(a[i] / q) % 2.0) == 1.0
            o[i] = q - x if odd else x


@_jit
def thin_rows(weight, u, m, out):  # pragma: no cover - compiled
    """Systematic draws of ``m`` columns within every row, as ``kernels.thin_columns``' numpy path.

    Row i: positions (u_i + r) / m on the cumulative sum of its clipped, normalised weights (the
    last set to 1; no positive weight: uniform); column j takes min(floor(m cw_j - u_i) + 1, m)
    minus the count of the columns before it.  ``out`` (n, m) int.
    """
    n, k = weight.shape
    for i in prange(n):
        total = 0.0
        for j in range(k):
            if weight[i, j] > 0.0:
                total += weight[i, j]
        uniform = not total > 0.0
        if uniform:
            total = float(k)
        cw = 0.0
        done = 0
        for j in range(k):
            wj = 1.0 if uniform else max(weight[i, j], 0.0)
            cw = 1.0 if j == k - 1 else cw + wj / total
            below = math.floor(cw * m - u[i]) + 1.0
            nb = int(min(max(below, 0.0), float(m)))
            for r in range(done, nb):
                out[i, r] = j
            if nb > done:
                done = nb


@_jit
def load_hist(s, t, W, C, D, scale, lo, hi, inv, n, hist_out):  # pragma: no cover - compiled
    """Weighted histogram of every candidate's load w = t (C_i + s D_i) / 2 over ``scale``, as
    ``kernels.load_histogram``'s numpy path: bin ``int((w / scale - lo) inv)``, the last one holding
    ``hi``, values outside [lo, hi] dropped.  ``s, t, W`` (n, k); ``C, D`` (n,); ``hist_out`` (nb, n)
    per fixed grain block."""
    m, k = s.shape
    nb = hist_out.shape[0]
    for blk in prange(nb):
        a, b = _block(m, nb, blk)
        for i in range(a, b):
            ci, di = C[i], D[i]
            for j in range(k):
                v = (0.5 * t[i, j]) * (ci + s[i, j] * di) / scale
                if v >= lo and v <= hi:
                    q = int((v - lo) * inv)
                    if q > n - 1:
                        q = n - 1
                    hist_out[blk, q] += W[i, j]


@_jit
def hist1d(x, w, unit, x_div, lo, hi, scale, n, hist_out):  # pragma: no cover - compiled
    """Weighted histogram of x / x_div on uniform bins, as ``density.uniform_histogram``'s numpy path.

    ``x`` (m,); ``w`` (m,) or, with ``unit``, ignored (counts); bin ``floor((x / x_div - lo) scale)``,
    the last one holding ``hi``; values outside [lo, hi] and NaN dropped.  ``hist_out`` (nb, n): one
    row per block of values (any fixed nb: the sums do not depend on the thread count).
    """
    m = x.size
    nb = hist_out.shape[0]
    for blk in prange(nb):
        a, b = _block(m, nb, blk)
        for i in range(a, b):
            v = x[i] / x_div
            if v >= lo and v <= hi:
                j = int((v - lo) * scale)
                if j > n - 1:
                    j = n - 1
                hist_out[blk, j] += 1.0 if unit else w[i]


@_jit
def hist2d(x, y, w, y_div, x_lo, x_hi, x_scale, nx, y_lo, y_hi, y_scale, ny, hist_out,
           outside_out):  # pragma: no cover - compiled
    """Weighted 2-D histogram on uniform bins, as ``sampling._bin_index`` + ``_hist``.

    ``x, y, w`` (n, k); y is divided by ``y_div`` first; a bin index is
    ``floor((v - lo) * scale)`` clipped to the grid, values outside [lo, hi] go to
    ``outside_out``.  ``hist_out`` (nb, nx * ny), ``outside_out`` (nb,): one row per grain block
    (any fixed nb: the sums do not depend on the thread count).
    """
    n, k = x.shape
    nb = hist_out.shape[0]
    for blk in prange(nb):
        lo, hi = _block(n, nb, blk)
        for i in range(lo, hi):
            for j in range(k):
                xv = x[i, j]
                yv = y[i, j] / y_div
                if xv >= x_lo and xv <= x_hi and yv >= y_lo and yv <= y_hi:
                    hist_out[blk, _ubin(xv, x_lo, x_scale, nx) * ny + _ubin(yv, y_lo, y_scale, ny)] += w[i, j]
                else:
                    outside_out[blk] += w[i, j]


@_jit
def pair_sums(theta, s, t, W, c, d, F_norm, sep_scale, nb, f_hi, f_scale, nf, sums_out, hist_out,
              outside_out):  # pragma: no cover - compiled
    """The ``pair`` statistic of :mod:`edwards_full.sampling` in one pass per grain.

    As its numpy path: forces F = t (c + s d) / 2, f = F / <F>; the separation of each of the
    6 contact pairs folded to [0, pi] and binned (``sep_scale`` = nb / pi); per grain the
    candidates' weights W / 6 summed into the pair moments, then the (separation, f_i, f_j)
    histogram of every candidate pair with f in [0, f_hi] (``f_scale`` = nf / f_hi).
    ``theta, c, d`` (n, 4); ``s, t, W`` (n, k); ``sums_out`` (NB, 4, nb): sum w, sum w f1,
    sum w f1^2, sum w f1 f2; ``hist_out`` (NB, nb * nf * nf); ``outside_out`` (NB,); one row
    per fixed grain block, so the sums do not depend on the thread count.
    """
    n, k = s.shape
    NB = hist_out.shape[0]
    two_pi = 2.0 * math.pi
    for blk in prange(NB):
        lo, hi = _block(n, NB, blk)
        ib = np.empty(6, dtype=np.int64)
        fv = np.empty(4)
        fb = np.empty(4, dtype=np.int64)
        okf = np.empty(4, dtype=np.bool_)
        m1 = np.empty(4)
        m2 = np.empty(4)
        w12 = np.empty(6)
        for i in range(lo, hi):
            p = 0
            for a in range(3):
                for b in range(a + 1, 4):
                    dd = abs(theta[i, a] - theta[i, b]) % two_pi
                    sep = min(dd, two_pi - dd)
                    ib[p] = _ubin(sep, 0.0, sep_scale, nb)
                    w12[p] = 0.0
                    p += 1
            w0 = 0.0
            for cc in range(4):
                m1[cc] = 0.0
                m2[cc] = 0.0
            for j in range(k):
                w = W[i, j] / 6.0
                w0 += w
                for cc in range(4):
                    f = (0.5 * t[i, j]) * (c[i, cc] + s[i, j] * d[i, cc]) / F_norm
                    fv[cc] = f
                    m1[cc] += w * f
                    m2[cc] += w * f * f
                    okf[cc] = f >= 0.0 and f <= f_hi
                    fb[cc] = _ubin(f, 0.0, f_scale, nf)
                p = 0
                for a in range(3):
                    for b in range(a + 1, 4):
                        w12[p] += w * fv[a] * fv[b]
                        if okf[a] and okf[b]:
                            hist_out[blk, (ib[p] * nf + fb[a]) * nf + fb[b]] += w
                        else:
                            outside_out[blk] += w
                        p += 1
            p = 0
            for a in range(3):
                for b in range(a + 1, 4):
                    r = ib[p]
                    sums_out[blk, 0, r] += w0
                    sums_out[blk, 1, r] += 0.5 * (m1[a] + m1[b])
                    sums_out[blk, 2, r] += 0.5 * (m2[a] + m2[b])
                    sums_out[blk, 3, r] += w12[p]
                    p += 1


@_jit
def upsilon_sums(s, t, W, c, d, rows, flat, n_x, inv_sdx, x_last, tail_slope, inv_scale, log_scale, t_norm,
                 ns, s_scale, nt, t_scale, l_lo, l_hi, l_scale, nl, hist_out, slog_out,
                 outside_out):  # pragma: no cover - compiled
    """The ``upsilon`` statistic of :mod:`edwards_full.sampling` in one pass per grain.

    log Upsilon = 0.5 sum_beta log P(F_beta | theta_beta) of each candidate (``_log_p`` as in
    :func:`mixture_candidates`; ``rows`` (n, 4) are the grid rows times ``n_x``), binned in
    (s on [-1, 1], t / t_norm on [0, 6]) cells with an underflow and an overflow bin of
    log Upsilon on [l_lo, l_hi] per cell.  ``hist_out`` (NB, ns * nt * (nl + 2)),
    ``slog_out`` (NB, ns * nt), ``outside_out`` (NB,): one row per fixed grain block.
    """
    n, k = s.shape
    NB = hist_out.shape[0]
    last = n_x - 1.000001
    for blk in prange(NB):
        lo, hi = _block(n, NB, blk)
        for i in range(lo, hi):
            for j in range(k):
                sv = s[i, j]
                tv = t[i, j] / t_norm
                w = W[i, j]
                if not (sv >= -1.0 and sv <= 1.0 and tv >= 0.0 and tv <= 6.0):
                    outside_out[blk] += w
                    continue
                ht = 0.5 * t[i, j]
                lp = 0.0
                for cc in range(4):
                    F = ht * (c[i, cc] + sv * d[i, cc])
                    lp += _log_p(F, rows[i, cc], flat, n_x, inv_sdx, last, x_last, tail_slope, inv_scale) - log_scale
                logu = 0.5 * lp
                a = _ubin(sv, -1.0, s_scale, ns)
                b = _ubin(tv, 0.0, t_scale, nt)
                if logu < l_lo:
                    li = 0
                elif logu == l_hi:
                    li = nl
                elif logu > l_hi:
                    li = nl + 1
                else:
                    li = min(max(int(math.floor((logu - l_lo) * l_scale)) + 1, 0), nl + 1)
                cell = a * nt + b
                hist_out[blk, cell * (nl + 2) + li] += w
                slog_out[blk, cell] += w * logu


# -- counter-based random numbers: every candidate's draws from its own stream --------------------------
#: the SplitMix64 constants (Steele, Lea & Flood 2014): the Weyl increment and the output mix
GOLDEN = np.uint64(0x9E3779B97F4A7C15)
MIX1 = np.uint64(0xBF58476D1CE4E5B9)
MIX2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
TWO_M53 = 2.0 ** -53
#: draws a candidate's stream holds: slot 0 places s, 1 draws u from the table, 2 its tail
STREAM = 4


@_inline
def _u01(key, ctr):  # pragma: no cover - compiled
    """Uniform on (0, 1) at position ``ctr`` of the stream ``key``: SplitMix64's output of key + ctr golden."""
    z = key + np.uint64(ctr) * GOLDEN
    z = (z ^ (z >> _S30)) * MIX1
    z = (z ^ (z >> _S27)) * MIX2
    z = z ^ (z >> _S31)
    return (float(z >> _S11) + 0.5) * TWO_M53


@_jit
def fused_candidates(key, s_lo, width, c, d, rows, knots, log_dens, b_tail, flat, n_x, inv_sdx, x_last,
                     tail_slope, inv_scale, log_scale, power, strata, jack, s_out, t_out, w_out, logw_out, ess_out,
                     sums_out):  # pragma: no cover - compiled
    """The full solver's pass 1 and its weights in one pass per grain (``kernels.fused_candidates``).

    Per candidate j of grain i, from the stream positions (i k + j) :data:`STREAM` + 0, 1, 2: s on
    the stable interval, u = t G from the tabulated law (``knots``, ``log_dens``, ``b_tail``:
    :func:`edwards_full.proposals.tabulate_mixture`); the forces, the four log P lookups and
    log w = power sum log P + log(t / 2) - log q(t | s), q(t | s) = q_u(t G) G.  Per grain: the
    weights normalised, their Kish ESS fraction, the jackknife (``jack``).  Per fixed grain block
    ``sums_out`` (BLOCKS, 5): sum W t, W t^2, W u, W u^2 (u = t G), and the non-finite log weights.
    """
    n, k = s_out.shape
    nb = sums_out.shape[0]
    n_seg = knots.size
    last = n_x - 1.000001
    for blk in prange(nb):
        lo_g, hi_g = _block(n, nb, blk)
        Gs = np.empty(k)
        for i in range(lo_g, hi_g):
            c0, c1, c2, c3 = c[i, 0], c[i, 1], c[i, 2], c[i, 3]
            d0, d1, d2, d3 = d[i, 0], d[i, 1], d[i, 2], d[i, 3]
            r0, r1, r2, r3 = rows[i, 0] * n_x, rows[i, 1] * n_x, rows[i, 2] * n_x, rows[i, 3] * n_x
            lo_i, w_i = s_lo[i], width[i]
            mx = -np.inf
            for j in range(k):
                base = (i * k + j) * STREAM
                r = _u01(key, base)
                if strata == 1:
                    s = lo_i + r * w_i
                else:
                    s = lo_i + (((j % strata) + r) / strata) * w_i
                y = _u01(key, base + 1) * n_seg
                seg = min(int(y), n_seg - 1)
                if seg < n_seg - 1:
                    u = knots[seg] + (y - seg) * (knots[seg + 1] - knots[seg])
                    lq = log_dens[seg]
                else:  # the exponential tail
                    ex = -math.log(_u01(key, base + 2)) / b_tail
                    u = knots[seg] + ex
                    lq = log_dens[seg] - b_tail * ex
                g0 = 0.5 * (c0 + s * d0)
                g1 = 0.5 * (c1 + s * d1)
                g2 = 0.5 * (c2 + s * d2)
                g3 = 0.5 * (c3 + s * d3)
                G = g0 + g1 + g2 + g3
                lu = math.log(u)
                lG = math.log(G)
                t = u / G
                lp = (_log_p(t * g0, r0, flat, n_x, inv_sdx, last, x_last, tail_slope, inv_scale) - log_scale)
                lp += (_log_p(t * g1, r1, flat, n_x, inv_sdx, last, x_last, tail_slope, inv_scale) - log_scale)
                lp += (_log_p(t * g2, r2, flat, n_x, inv_sdx, last, x_last, tail_slope, inv_scale) - log_scale)
                lp += (_log_p(t * g3, r3, flat, n_x, inv_sdx, last, x_last, tail_slope, inv_scale) - log_scale)
                lw = power * lp + (LOG_HALF + lu - lG) - (lq + lG)
                if not math.isfinite(lw):
                    sums_out[blk, 4] += 1.0
                s_out[i, j] = s
                t_out[i, j] = t
                Gs[j] = G
                logw_out[i, j] = lw
                if lw > mx:
                    mx = lw
            # the weights within the grain (as weights.normalise_log_weights), then the jackknife
            ess_out[i] = _normalise_row(logw_out[i], mx, w_out[i], k)
            if jack:
                _jackknife_row(w_out[i], k)
            for j in range(k):
                w = w_out[i, j]
                tj = t_out[i, j]
                u = tj * Gs[j]
                sums_out[blk, 0] += w * tj
                sums_out[blk, 1] += w * tj * tj
                sums_out[blk, 2] += w * u
                sums_out[blk, 3] += w * u * u


@_jit
def bin_step(s, t, W, c, d, rows, inv_scale, inv_dx, n_x, pf_inv_dx, pf_n, hist_out, pf_out,
             sums_out):  # pragma: no cover - compiled
    """Pass 2 and the driver's residual histogram in one pass (``kernels.bin_step``).

    Every candidate's four contacts F = t (c + s d) / 2 into the density grid (as
    :func:`bin_contacts`, ``hist_out`` (BLOCKS, n_cells)) and, at f = F inv_scale, into the
    residual's histogram of the even and the odd grains (``pf_out`` (BLOCKS, 2 (pf_n + 1)), bins
    of 1 / pf_inv_dx, the last of each half the mass beyond); ``sums_out`` (BLOCKS, 4): sum w,
    sum w^2 over contacts, sum W t and sum W t s over candidates (the mean loads).
    """
    n, k = s.shape
    nb = hist_out.shape[0]
    for blk in prange(nb):
        lo, hi = _block(n, nb, blk)
        for i in range(lo, hi):
            half = (i % 2) * (pf_n + 1)
            for j in range(k):
                w = W[i, j]
                sj = s[i, j]
                tj = t[i, j]
                for b in range(4):
                    F = tj * (0.5 * (c[i, b] + sj * d[i, b]))
                    f = F * inv_scale
                    x = f * inv_dx
                    if x > n_x:
                        x = n_x
                    hist_out[blk, int(x) + rows[i, b] * (n_x + 1)] += w
                    y = f * pf_inv_dx
                    if y > pf_n:
                        y = pf_n
                    pf_out[blk, int(y) + half] += w
                sums_out[blk, 0] += 4.0 * w
                sums_out[blk, 1] += 4.0 * w * w
                sums_out[blk, 2] += w * tj
                sums_out[blk, 3] += w * tj * sj


@_jit
def msa_pool(key, X, Y, shared, nb, wx_out, wy_out, s_out, tsum_out):  # pragma: no cover - compiled
    """The MSTE's pool of attempted loads from counter streams (``kernels.msa_pool``), unsorted.

    Element p draws the contacts i_m = floor(u_m n) from the stream positions 4 p + m (m = 0..3):
    w_x = X[i_0] + X[i_1]; w_y = Y[i_1] + Y[i_2] (method 2, ``shared``: contact i_1 in both
    hemispheres) or Y[i_2] + Y[i_3] (method 1); s = (w_x - w_y) / (w_x + w_y).  ``nb`` fixed blocks.
    """
    m = s_out.size
    n = X.size
    for blk in prange(nb):
        lo, hi = _block(m, nb, blk)
        for p in range(lo, hi):
            base = 4 * p
            i0 = min(int(_u01(key, base) * n), n - 1)
            i1 = min(int(_u01(key, base + 1) * n), n - 1)
            i2 = min(int(_u01(key, base + 2) * n), n - 1)
            wx = X[i0] + X[i1]
            if shared:
                wy = Y[i1] + Y[i2]
            else:
                i3 = min(int(_u01(key, base + 3) * n), n - 1)
                wy = Y[i2] + Y[i3]
            ts = wx + wy
            wx_out[p] = wx
            wy_out[p] = wy
            tsum_out[p] = ts
            s_out[p] = (wx - wy) / ts


# -- the coordination mix (method full-z): one z-block of grains at a time --------------------------------
@_inline
def _slice_point(origin, basis, y, i, j, b, d):  # pragma: no cover - compiled
    """x_b = origin_b + sum_a y_a basis_ab, clipped at 0 (``ConeGrains.coords_to_x``: the same order)."""
    x = origin[i, b]
    for a in range(d):
        x += y[i, j, a] * basis[i, a, b]
    return x if x > 0.0 else 0.0


@_inline
def _z_candidate(origin, basis, y, lc, i, j, z, d, uu, rows, flat, n_x, inv_sdx, last, x_last, tail_slope,
                 inv_scale, log_scale, power, u_power):  # pragma: no cover - compiled
    """log w before the proposal's log q, and the loads (w_x, w_y), of candidate j of grain i of ``full-z``
    (F = u x on the slice): shared by ``z_log_weights`` and ``z_fused``."""
    lp = 0.0
    for b in range(z):
        F = _slice_point(origin, basis, y, i, j, b, d) * uu
        lp += _log_p(F, rows[i, b] * n_x, flat, n_x, inv_sdx, last, x_last, tail_slope, inv_scale) - log_scale
    lw = power * lp
    if u_power != 0:
        lw += u_power * math.log(uu)
    cx = lc[i, 0, 0]
    cy = lc[i, 1, 0]
    for a in range(d):
        cx += y[i, j, a] * lc[i, 0, 1 + a]
        cy += y[i, j, a] * lc[i, 1, 1 + a]
    return lw, cx * uu, cy * uu


@_jit
def z_log_weights(y, u, logq, origin, basis, rows, lc, flat, n_x, inv_sdx, x_last, tail_slope, inv_scale,
                  log_scale, power, u_power, lw_out, wx_out, wy_out):  # pragma: no cover - compiled
    """Pass 1 of ``full-z`` on the grains of one z (``kernels.z_log_weights``): per candidate the forces
    F = u x on the slice, log w = power sum_b log P(F_b | row_b) + u_power log u - log q (u_power = z - 3), and the loads
    (w_x, w_y) = u (c0 + y . c) (``lc`` (m, 2, 1 + d))."""
    m, k = u.shape
    z = origin.shape[1]
    d = y.shape[2]
    last = n_x - 1.000001
    for i in prange(m):
        for j in range(k):
            lw, wx, wy = _z_candidate(origin, basis, y, lc, i, j, z, d, u[i, j], rows, flat, n_x, inv_sdx, last,
                                      x_last, tail_slope, inv_scale, log_scale, power, u_power)
            lw_out[i, j] = lw - logq[i, j]
            wx_out[i, j] = wx
            wy_out[i, j] = wy


@_jit
def z_bin(y, u, W, origin, basis, group, growth, inv_x, n_x, g0, counts_out, sums_out):  # pragma: no cover
    """Pass 2 of ``full-z`` on the grains of one z (``kernels.z_bin``): every candidate's contacts
    F = (u x_b) / growth into ``counts_out`` (BLOCKS, n_cells) at bin min(F inv_x, n_x) of group
    ``group[i, b]`` (+ the parity of grain g0 + i), and sum w, sum w^2 over contacts (``sums_out`` (BLOCKS, 2))."""
    m, k = u.shape
    z = origin.shape[1]
    d = y.shape[2]
    nb = counts_out.shape[0]
    for blk in prange(nb):
        lo, hi = _block(m, nb, blk)
        for i in range(lo, hi):
            par = (g0 + i) % 2
            for j in range(k):
                w = W[i, j]
                uu = u[i, j]
                for b in range(z):
                    F = (_slice_point(origin, basis, y, i, j, b, d) * uu) / growth
                    x = F * inv_x
                    if x > n_x:
                        x = n_x
                    counts_out[blk, int(x) + (par + group[i, b]) * (n_x + 1)] += w
                    sums_out[blk, 0] += w
                    sums_out[blk, 1] += w * w


#: rejection rounds of the full-z slice sampler before it gives up (a guard: measured acceptance >= 0.18)
ZMAX_ROUNDS = 1 << 16


@_jit
def z_fused(key_u, key_x, lo, width, origin, basis, knots, log_dens, b_tail, rows, lc, flat, n_x, inv_sdx,
            x_last, tail_slope, inv_scale, log_scale, power, u_power, y_out, u_out, lw_out, wx_out, wy_out,
            props_out):  # pragma: no cover - compiled
    """Draws and pass 1 of ``full-z`` on one z-block from counter streams (``kernels.z_fused_candidates``).

    Candidate c = i k + j of grain i: u from the tabulated mixture (``knots``, ``log_dens``, ``b_tail``)
    at positions 2 c, 2 c + 1 of stream ``key_u``; y uniform in the slice's box [lo, lo + width) from
    positions (r m k + c) d + a of stream ``key_x`` (round r of the rejection: each round a compact
    stream), until x = origin + y basis >= 0 (``ConeGrains.sample_coords``'s rejection); then the log
    weight and the loads as :func:`z_log_weights`.  ``props_out`` (m,): box points drawn per grain, -1
    where a candidate needed more than :data:`ZMAX_ROUNDS` rounds."""
    m, k, d = y_out.shape
    z = origin.shape[1]
    n_seg = knots.size
    last = n_x - 1.000001
    plane = m * k * d
    for i in prange(m):
        npr = 0
        for j in range(k):
            c = i * k + j
            yy = _u01(key_u, 2 * c) * n_seg
            seg = min(int(yy), n_seg - 1)
            if seg < n_seg - 1:
                uu = knots[seg] + (yy - seg) * (knots[seg + 1] - knots[seg])
                lq = log_dens[seg]
            else:  # the exponential tail
                ex = -math.log(_u01(key_u, 2 * c + 1)) / b_tail
                uu = knots[seg] + ex
                lq = log_dens[seg] - b_tail * ex
            r = 0
            while True:
                for a in range(d):
                    y_out[i, j, a] = lo[i, a] + _u01(key_x, r * plane + c * d + a) * width[i, a]
                npr += 1
                r += 1
                ok = True
                if d >= 2:
                    for b in range(z):
                        x = origin[i, b]
                        for a in range(d):
                            x += y_out[i, j, a] * basis[i, a, b]
                        if x < 0.0:
                            ok = False
                            break
                if ok:
                    break
                if r >= ZMAX_ROUNDS:
                    npr = -1
                    break
            if npr < 0:
                break
            lw, wx, wy = _z_candidate(origin, basis, y_out, lc, i, j, z, d, uu, rows, flat, n_x, inv_sdx, last,
                                      x_last, tail_slope, inv_scale, log_scale, power, u_power)
            lw_out[i, j] = lw - lq
            u_out[i, j] = uu
            wx_out[i, j] = wx
            wy_out[i, j] = wy
        props_out[i] = npr
