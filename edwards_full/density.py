"""Weighted density estimates of the contact law P(F | theta).

Both solvers and the studies use this module.  The estimate lives on a grid
in the scale-free force x = F / sigma (sigma = weighted mean force) and in the
reduced contact angle of the scene's symmetry (:class:`~edwards_full.scene.Symmetry`):

1. bin the weighted contacts on the (theta, x) grid;
2. smooth with a Gaussian kernel, reflecting at x = 0 (boundary-correct: a
   plain KDE halves the density at F = 0, the headline result) and reflecting
   or wrapping in theta;
3. bandwidth from the Kish effective sample size (Scott's rule in the
   estimated dimension), times a user factor;
4. condition on theta (normalise every angle row over x);
5. replace the far tail, where too few samples fall for the smoothed estimate
   to be trusted, by a log-linear (exponential) continuation fitted to the
   well-sampled end of the body.  A zero density there would give zero weight
   to every candidate that reaches it and truncate the tail of the next
   iteration.

The exact path evaluates step 2 with scikit-learn's ``KernelDensity`` on the
reflected / wrapped sample instead of the binned convolution; it is the
reference the binned path is tested against.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import math

import numpy as np
from scipy import ndimage

from . import kernels
from .config import GridSpec  # noqa: F401  (a setting; importable from here as before)
from .scene import Symmetry
from .weights import kish_ess

__all__ = ["GridSpec", "DensityEstimate", "ContactBinner", "estimate_density", "kish_ess", "boundary_kde_1d",
           "boundary_kde_bandwidth", "kde_of_histogram", "reflected_smooth", "scaled_boundary_kde", "uniform_histogram", "uniform_histogram_2d"]


@dataclass
class DensityEstimate:
    """A gridded estimate of p(x | theta_reduced), x = F / scale.

    Attributes
    ----------
    symmetry : Symmetry
    scale : float
        Force unit sigma (the weighted mean force of the sample).
    x_edges : ndarray, shape (n_x + 1,)
    theta_edges : ndarray, shape (n_theta + 1,)
    log_cond : ndarray, shape (n_theta, n_x)
        log p(x | theta) at the bin centres (tail continuation applied).
    joint : ndarray, shape (n_theta, n_x)
        p(x, theta) on the reduced domain (integrates to 1; before the tail).
    x_tail : float
        Start of the tail continuation.
    tail_slope : float
        Decay rate kappa of the continuation, log p = log p(x_tail) - kappa (x - x_tail).
    bandwidth : tuple of float
        (h_x, h_theta) used, in x units and radians.
    n_eff : float
        Kish effective sample size of the input weights.
    """

    symmetry: Symmetry
    scale: float
    x_edges: np.ndarray
    theta_edges: np.ndarray
    log_cond: np.ndarray
    joint: np.ndarray
    x_tail: float
    tail_slope: float
    bandwidth: tuple[float, float]
    n_eff: float
    log_cond_flat: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        #: ``log_cond`` as one C-ordered float64 row after row (row r at r * n_x): the lookup table
        #: of :meth:`log_pdf_rows` and of the compiled kernels
        self.log_cond_flat = np.ascontiguousarray(self.log_cond, dtype=np.float64).ravel()

    @classmethod
    def on_grid(cls, symmetry: Symmetry, scale: float, x_max: float, period: float, log_cond: np.ndarray,
                joint: np.ndarray, x_tail: float, tail_slope: float, bandwidth: tuple[float, float],
                n_eff: float) -> "DensityEstimate":
        """An estimate on the uniform grid [0, x_max] x [0, period] of ``log_cond``'s shape (what files store)."""
        log_cond = np.asarray(log_cond, float)
        n_th, n_x = log_cond.shape
        return cls(symmetry=symmetry, scale=float(scale), x_edges=np.linspace(0.0, float(x_max), n_x + 1),
                   theta_edges=np.linspace(0.0, float(period), n_th + 1), log_cond=log_cond,
                   joint=np.asarray(joint, float), x_tail=float(x_tail), tail_slope=float(tail_slope),
                   bandwidth=(float(bandwidth[0]), float(bandwidth[1])), n_eff=float(n_eff))

    @property
    def dx(self) -> float:
        return float(self.x_edges[1] - self.x_edges[0])

    @property
    def x_centers(self) -> np.ndarray:
        return 0.5 * (self.x_edges[1:] + self.x_edges[:-1])

    @property
    def theta_centers(self) -> np.ndarray:
        return 0.5 * (self.theta_edges[1:] + self.theta_edges[:-1])

    @property
    def n_theta(self) -> int:
        return self.log_cond.shape[0]

    def theta_index(self, theta_red: np.ndarray) -> np.ndarray:
        """Row of the grid for each reduced angle (nearest bin)."""
        if self.n_theta == 1:
            return np.zeros(np.shape(theta_red), dtype=np.intp)
        dth = self.theta_edges[1] - self.theta_edges[0]
        return np.clip((np.asarray(theta_red) / dth).astype(np.intp), 0, self.n_theta - 1)

    def log_pdf_rows(self, F: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """log P(F | theta) in inverse force units, given precomputed grid rows.

        Linear interpolation of log p between bin centres (flat below the first
        centre: the reflected estimate has zero slope at x = 0), the tail
        continuation beyond the grid.

        Parameters
        ----------
        F : ndarray, any shape
            Forces (>= 0).
        rows : ndarray of int, broadcastable to ``F``
            Output of :meth:`theta_index`.

        Returns
        -------
        ndarray, shape of ``F``
        """
        n_x = self.log_cond.shape[1]
        F = np.asarray(F, dtype=float)
        u = F * (1.0 / (self.scale * self.dx)) - 0.5  # position in units of bin centres
        np.clip(u, 0.0, n_x - 1.000001, out=u)
        i = u.astype(np.intp)
        u -= i  # now the fraction
        i += rows * n_x
        lo = self.log_cond_flat[i]
        out = self.log_cond_flat[i + 1]
        out -= lo
        out *= u
        out += lo
        x_last = self.x_centers[-1]
        far = F > x_last * self.scale
        if far.any():  # beyond the grid: continue the last row value at the tail rate
            last = self.log_cond_flat[np.broadcast_to(rows, F.shape)[far] * n_x + n_x - 1]
            out[far] = last - self.tail_slope * (F[far] / self.scale - x_last)
        out -= np.log(self.scale)
        return out

    def log_pdf(self, F: np.ndarray, theta_red: np.ndarray) -> np.ndarray:
        """log P(F | theta) in inverse force units (fast path: linear in x, nearest row in theta)."""
        return self.log_pdf_rows(F, self.theta_index(theta_red))

    def sample(self, rows: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Draw one force per entry of ``rows`` from p(F | theta) (inverse CDF on the grid).

        Parameters
        ----------
        rows : ndarray of int, shape (m,)
            Grid rows (:meth:`theta_index`).
        rng : numpy.random.Generator

        Returns
        -------
        ndarray, shape (m,)
            Forces; the mass beyond the grid (below e^-20 here) is not drawn.
        """
        p = np.exp(self.log_cond) * self.dx
        cdf = np.cumsum(p, axis=1)
        cdf /= cdf[:, -1:]
        # stack the rows' CDFs end to end (row r spans (r, r + 1]) so one searchsorted serves all
        flat = (cdf + np.arange(self.n_theta)[:, None]).ravel()
        rows = np.asarray(rows, dtype=np.intp).ravel()
        idx = np.searchsorted(flat, rows + rng.random(rows.size), side="right")
        i = np.clip(idx - rows * cdf.shape[1], 0, cdf.shape[1] - 1)
        x = self.x_edges[i] + rng.random(rows.size) * self.dx
        return x * self.scale

    def sample_at(self, theta: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """One force per contact angle, drawn from p(F | theta) (:meth:`sample` on their grid rows).

        Parameters
        ----------
        theta : ndarray, any shape
            Contact angles (radians).
        rng : numpy.random.Generator

        Returns
        -------
        ndarray, shape (theta.size,)
            Forces, in the order of ``theta.ravel()``.
        """
        return self.sample(self.theta_index(self.symmetry.reduce(theta)).ravel(), rng)

    def marginal_x(self) -> np.ndarray:
        """p(x) on the x bin centres, marginal over theta (before the tail continuation)."""
        dth = 1.0 if self.n_theta == 1 else self.theta_edges[1] - self.theta_edges[0]
        return self.joint.sum(axis=0) * dth


def _bandwidth(x: np.ndarray, th: np.ndarray | None, w: np.ndarray, n_eff: float,
               factor: float, periodic: bool = False) -> tuple[float, float]:
    """Scott's rule in the estimated dimension d: h = sigma n_eff^(-1/(d+4)).

    On a periodic angle the spread is the circular standard deviation
    sqrt(-2 ln R), R the mean resultant length (a linear one would see a law
    centred near the seam as spread over the whole circle).
    """
    d = 1 if th is None else 2
    def robust_sd(v):
        mean = np.average(v, weights=w)
        sd = np.sqrt(np.average((v - mean) ** 2, weights=w))
        order = kernels.sort_order(v, float(v.min()), float(v.max()))  # one bucket pass: argsort's order
        cw = np.cumsum(w[order]) / w.sum()
        q25, q75 = np.interp([0.25, 0.75], cw, v[order])
        iqr = (q75 - q25) / 1.349
        return min(sd, iqr) if iqr > 0 else sd
    rule = n_eff ** (-1.0 / (d + 4))
    h_x = factor * robust_sd(x) * rule * (0.9 if d == 1 else 1.0)
    if th is None:
        h_t = 0.0
    elif periodic:
        R = abs(np.average(np.exp(1j * th), weights=w))
        h_t = factor * math.sqrt(-2.0 * math.log(max(R, 1e-12))) * rule
    else:
        h_t = factor * robust_sd(th) * rule
    return float(h_x), float(h_t)


def _subsample_for_bandwidth(n: int, rng_seed: int = 0, cap: int = 200_000) -> np.ndarray | slice:
    # the bandwidth needs only a rough spread; a deterministic stride keeps it cheap and seed-free
    if n <= cap:
        return slice(None)
    return slice(0, None, n // cap)


class ContactBinner:
    """Accumulates weighted contacts on the density grid, chunk by chunk.

    The solvers bin millions of candidate contacts per iteration; adding them
    in chunks keeps every temporary array small (large fresh arrays cost page
    faults on every allocation) and the memory bounded.

    Parameters
    ----------
    symmetry : Symmetry
    grid : GridSpec
    scale : float
        Force unit sigma (the weighted mean force, known before binning).
    """

    spread_cap = 200_000

    def __init__(self, symmetry: Symmetry, grid: GridSpec, scale: float) -> None:
        if not np.isfinite(scale) or scale <= 0:
            raise FloatingPointError(f"density scale must be positive and finite, got {scale}")
        self.symmetry, self.grid, self.scale = symmetry, grid, float(scale)
        self.one_d = symmetry.level == "isotropic"
        self.n_th = 1 if self.one_d else grid.n_theta
        self.period = 1.0 if self.one_d else symmetry.period
        self.x_edges = np.linspace(0.0, grid.x_max, grid.n_x + 1)
        self.theta_edges = np.linspace(0.0, self.period, self.n_th + 1)
        self.hist = np.zeros(self.n_th * (grid.n_x + 1))
        self.w_sum = 0.0
        self.w2_sum = 0.0
        self._spread: list[tuple[np.ndarray, np.ndarray | None, np.ndarray]] = []
        self._spread_n = 0

    def rows(self, theta_red: np.ndarray) -> np.ndarray:
        """Grid row of each reduced angle."""
        if self.one_d:
            return np.zeros(np.shape(theta_red), dtype=np.intp)
        dth = self.theta_edges[1]
        return np.clip((np.asarray(theta_red) / dth).astype(np.intp), 0, self.n_th - 1)

    def add(self, F: np.ndarray, w: np.ndarray | None, theta_red: np.ndarray | None = None,
            rows: np.ndarray | None = None) -> None:
        """Bin one chunk of contacts (any shapes, flattened together)."""
        F = np.asarray(F, dtype=float).ravel()
        w = np.ones_like(F) if w is None else np.asarray(w, dtype=float).ravel()
        if F.shape != w.shape:
            raise ValueError("F and weights must have the same length")
        if not np.all(np.isfinite(F)) or not np.all(np.isfinite(w)):
            raise FloatingPointError("non-finite force or weight passed to the density estimate")
        x = F * (1.0 / self.scale)
        # a last overflow column per row keeps the mass beyond x_max in the norm
        ix = np.minimum(x * (1.0 / self.x_edges[1]), self.grid.n_x).astype(np.intp)
        if not self.one_d:
            r = self.rows(np.asarray(theta_red).ravel()) if rows is None else np.asarray(rows).ravel()
            ix += r * (self.grid.n_x + 1)
        self.add_counts(np.bincount(ix, weights=w, minlength=self.hist.size), float(w.sum()), _dot(w, w))
        self.add_spread(F, w, theta_red)

    @property
    def wants_spread(self) -> bool:
        """True until enough contacts are kept for the bandwidth rule."""
        return self._spread_n < self.spread_cap

    def add_counts(self, hist: np.ndarray, w_sum: float, w2_sum: float) -> None:
        """Add a histogram binned elsewhere (the compiled kernels), with its sums of w and w^2."""
        self.hist += hist
        self.w_sum += w_sum
        self.w2_sum += w2_sum

    def add_spread(self, F: np.ndarray, w: np.ndarray, theta_red: np.ndarray | None = None) -> None:
        """Keep a strided subsample of one chunk for the bandwidth rule (while :attr:`wants_spread`)."""
        if not self.wants_spread:
            return
        F = np.asarray(F, dtype=float).ravel()
        w = np.asarray(w, dtype=float).ravel()
        take = slice(0, None, max(1, F.size // self.spread_cap))
        th = None if self.one_d else np.asarray(theta_red, dtype=float).ravel()[take]
        x = F[take] * (1.0 / self.scale)
        self._spread.append((x, th, w[take]))
        self._spread_n += x.size

    @property
    def n_eff(self) -> float:
        return self.w_sum ** 2 / self.w2_sum if self.w2_sum > 0 else 0.0

    def finish(self, bandwidth_factor: float = 1.0, exact_sample=None) -> "DensityEstimate":
        """Smooth, condition and continue the tail (steps 2-5 of the module recipe)."""
        if self.w_sum <= 0:
            raise FloatingPointError("all density weights are zero")
        grid, one_d, n_th = self.grid, self.one_d, self.n_th
        dx, dth = self.x_edges[1], (1.0 if one_d else self.theta_edges[1])
        xs = np.concatenate([p[0] for p in self._spread])
        ths = None if one_d else np.concatenate([p[1] for p in self._spread])
        ws = np.concatenate([p[2] for p in self._spread])
        n_eff = self.n_eff
        h_x, h_t = _bandwidth(xs, ths, ws, n_eff, bandwidth_factor, self.symmetry.periodic)
        h_x = max(h_x, 0.5 * dx)
        h_t = max(h_t, 0.5 * dth) if not one_d else 0.0
        hist = self.hist.reshape(n_th, grid.n_x + 1)[:, :-1] / (self.w_sum * dx * dth)

        # 2. smooth
        if exact_sample is None:
            # a kernel wider than the grid smooths it flat whatever its width; the cap bounds the
            # filter's cost (it grows with the width: bandwidth_factor 1e6 ran for minutes)
            sig = (0.0 if one_d else min(h_t / dth, float(n_th)), min(h_x / dx, float(grid.n_x)))
            modes = ("wrap" if self.symmetry.periodic else "reflect", "reflect")
            joint = ndimage.gaussian_filter(hist, sigma=sig, mode=modes, truncate=4.0)
            if grid.boundary == "linear":
                rows = hist if one_d else ndimage.gaussian_filter1d(hist, sig[0], axis=0, mode=modes[0],
                                                                   truncate=4.0)
                m = min(int(np.ceil(4.0 * h_x / dx)), grid.n_x)
                mass = joint.sum()
                joint[:, :m] = rows @ _local_linear_kernel(m, grid.n_x, dx, h_x).T
                joint *= mass / joint.sum()  # the boundary kernel moves a little mass; keep the total
        else:
            x, th, w = exact_sample
            joint = _exact_joint(x, th, w, self.symmetry, self.x_edges, self.theta_edges, h_x, h_t)
        joint = np.clip(joint, 0.0, None)

        # 5. where the tail starts: fewer than tail_count effective samples beyond
        marg = joint.sum(axis=0) * dth
        survival_mass = np.cumsum(hist.sum(axis=0)[::-1])[::-1] * dx * dth
        count_beyond = survival_mass * n_eff
        i_peak = int(np.argmax(marg))
        trusted = np.nonzero(count_beyond >= grid.tail_count)[0]
        i_tail = int(max(trusted.max() if trusted.size else i_peak + 1, i_peak + 1))
        i_tail = min(i_tail, grid.n_x - 1)
        xc = 0.5 * (self.x_edges[1:] + self.x_edges[:-1])
        x_tail = float(xc[i_tail])
        # log-linear fit of the marginal over the last stretch of trusted body
        lo = max(i_peak + 1, i_tail - int(round(4.0 / dx)))
        seg = slice(lo, i_tail + 1)
        good = marg[seg] > 0
        if good.sum() >= 3:
            wfit = marg[seg][good]
            slope = np.polyfit(xc[seg][good], np.log(marg[seg][good]), 1, w=np.sqrt(wfit))[0]
            kappa = float(max(-slope, 0.05))
        else:
            kappa = 1.0

        # 4. condition on theta
        row_norm = joint.sum(axis=1, keepdims=True) * dx
        row_norm[row_norm <= 0] = 1.0
        log_cond = np.log(np.maximum(joint / row_norm, 1e-300))
        # continuation: every row decays at kappa beyond x_tail (from its own value there)
        beyond = xc > x_tail
        log_cond[:, beyond] = log_cond[:, [i_tail]] - kappa * (xc[beyond] - x_tail)
        log_cond -= np.log(np.exp(log_cond).sum(axis=1, keepdims=True) * dx)  # rows stay normalised
        return DensityEstimate(symmetry=self.symmetry, scale=self.scale, x_edges=self.x_edges,
                               theta_edges=self.theta_edges, log_cond=log_cond, joint=joint, x_tail=x_tail,
                               tail_slope=kappa, bandwidth=(h_x, h_t), n_eff=n_eff)


def estimate_density(F: np.ndarray, theta_red: np.ndarray | None, weights: np.ndarray | None,
                     symmetry: Symmetry, *, grid: GridSpec = GridSpec(), bandwidth_factor: float = 1.0,
                     path: str = "binned", scale: float | None = None,
                     rows: np.ndarray | None = None) -> DensityEstimate:
    """Estimate p(F | theta) from weighted contacts.

    Parameters
    ----------
    F : ndarray, shape (m,)
        Contact forces (>= 0).
    theta_red : ndarray, shape (m,) or None
        Reduced contact angles (``symmetry.reduce(theta)``); ignored (may be
        None) for the isotropic 1-D model.
    weights : ndarray, shape (m,) or None
        Non-negative weights; None for equal weights.
    symmetry : Symmetry
    grid : GridSpec
    bandwidth_factor : float
        Multiplies the rule-of-thumb bandwidth.
    path : {"binned", "exact"}
        ``binned``: histogram and Gaussian filter (fast); ``exact``: scikit-learn
        ``KernelDensity`` on the reflected sample, evaluated on the grid.
    scale : float, optional
        Force unit; default the weighted mean of ``F``.
    rows : ndarray of int, shape (m,), optional
        Precomputed angle rows (:meth:`ContactBinner.rows`).

    Returns
    -------
    DensityEstimate

    Examples
    --------
    >>> import numpy as np
    >>> from edwards_full.scene import Symmetry
    >>> rng = np.random.default_rng(0)
    >>> est = estimate_density(rng.exponential(1.0, 100_000), None, None, Symmetry("isotropic"))
    >>> bool(abs(np.exp(est.log_pdf(np.array([0.0]), np.array([0.0])))[0] - 1.0) < 0.05)
    True
    """
    if path not in ("binned", "exact"):
        raise ValueError(f"unknown density path {path!r}; choose 'binned' or 'exact'")
    if bandwidth_factor <= 0 or not np.isfinite(bandwidth_factor):
        raise ValueError(f"bandwidth factor must be positive, got {bandwidth_factor}")
    F = np.asarray(F, dtype=float).ravel()
    w = np.ones_like(F) if weights is None else np.asarray(weights, dtype=float).ravel()
    if F.shape != w.shape:
        raise ValueError("F and weights must have the same length")
    if not np.all(np.isfinite(F)) or not np.all(np.isfinite(w)):
        raise FloatingPointError("non-finite force or weight passed to the density estimate")
    if w.sum() <= 0:
        raise FloatingPointError("all density weights are zero")
    sigma = _dot(F, w) / float(w.sum()) if scale is None else float(scale)
    binner = ContactBinner(symmetry, grid, sigma)
    th = None if binner.one_d else np.asarray(theta_red, dtype=float).ravel()
    binner.add(F, w, th, rows)
    exact = (F / sigma, th, w) if path == "exact" else None
    return binner.finish(bandwidth_factor, exact_sample=exact)


def _local_linear_kernel(m: int, n_x: int, dx: float, h: float) -> np.ndarray:
    """Weights of the local-linear boundary kernel for the first ``m`` bin centres.

    For x = p h from the boundary, K_LC(z) = (a2 - a1 z) phi(z) / (a0 a2 - a1^2)
    on z = (x - u)/h <= p, with a_l the moments of phi truncated at p: it
    reproduces constants and straight lines exactly, so the bias at F = 0 is
    O(h^2) instead of the reflection estimator's O(h) (Jones 1993).

    Returns
    -------
    ndarray, shape (m, n_x)
        Row i maps bin masses' densities to the estimate at centre i.
    """
    from scipy.special import ndtr  # scipy.stats.norm's cdf, without importing scipy.stats (0.6 s)

    def pdf(v):  # scipy.stats.norm.pdf's formula
        return np.exp(-v ** 2 / 2.0) / np.sqrt(2 * np.pi)

    x = (np.arange(m) + 0.5)[:, None] * dx
    u = (np.arange(n_x) + 0.5)[None, :] * dx
    p = x / h
    a0, a1 = ndtr(p), -pdf(p)
    a2 = a0 - p * pdf(p)
    z = (x - u) / h
    K = (a2 - a1 * z) * pdf(z) / (a0 * a2 - a1 ** 2) / h
    return K * dx


def _exact_joint(x, th, w, symmetry, x_edges, th_edges, h_x, h_t):
    """Reference: scikit-learn KernelDensity on the reflected / wrapped sample, on the grid."""
    try:
        from sklearn.neighbors import KernelDensity
    except ImportError:
        raise ImportError("the exact (reference) density path needs scikit-learn: "
                          "pip install 'edwards_full[exact]'") from None

    xc = 0.5 * (x_edges[1:] + x_edges[:-1])
    if th is None:
        data = np.concatenate([x, -x])[:, None] / h_x
        ww = np.concatenate([w, w])
        kde = KernelDensity(bandwidth=1.0, kernel="gaussian", rtol=1e-6).fit(data, sample_weight=ww)
        dens = np.exp(kde.score_samples(xc[:, None] / h_x)) * 2.0 / h_x
        return dens[None, :]
    P = symmetry.period
    thc = 0.5 * (th_edges[1:] + th_edges[:-1])
    images_th = [th, th - P, th + P] if symmetry.periodic else [th, -th, 2 * P - th]
    xs, ts, ws = [], [], []
    for tt in images_th:
        for xx in (x, -x):
            xs.append(xx), ts.append(tt), ws.append(w)
    data = np.column_stack([np.concatenate(xs) / h_x, np.concatenate(ts) / h_t])
    kde = KernelDensity(bandwidth=1.0, kernel="gaussian", rtol=1e-6).fit(data, sample_weight=np.concatenate(ws))
    X, T = np.meshgrid(xc, thc)
    q = np.column_stack([X.ravel() / h_x, T.ravel() / h_t])
    # the augmented sample has 6x the mass; the density on the domain is 6x the KDE
    dens = np.exp(kde.score_samples(q)) * 6.0 / (h_x * h_t)
    return dens.reshape(len(thc), len(xc))


def _dot(a: np.ndarray, b: np.ndarray) -> float:
    """sum(a * b) of two 1-D arrays by einsum: OpenBLAS's threaded ddot is 6 times slower on 2 busy cores
    (measured at 10^6 values: 3.3 ms against 0.5 ms on one BLAS thread and 0.7 ms by einsum)."""
    return float(np.einsum("i,i->", a, b))


#: values a chunk of :func:`uniform_histogram`: its temporaries (8 MB) stay in cache and need no fresh pages
HIST_CHUNK = 1 << 20


def uniform_histogram(values: np.ndarray, weights: np.ndarray | None, edges: np.ndarray,
                      scale: float = 1.0) -> np.ndarray:
    """Weighted histogram of ``values / scale`` on uniform ``edges``.

    As ``np.histogram(values / scale, bins=edges, weights=weights)``: the last bin holds its right
    edge, values outside the edges (and NaN) are dropped; a value within rounding of an inner edge
    may fall on either side of it.  The bin is found by arithmetic (:func:`edwards_full.kernels.uniform_histogram`:
    compiled, or ``np.bincount`` a chunk of :data:`HIST_CHUNK` values at a time): linear in the values,
    where ``np.histogram`` with an array of edges sorts every block (ten times slower at 3e7 values,
    measured; tests/test_density.py holds the two equal).

    Parameters
    ----------
    values : ndarray, shape (m,) or any
        Flattened.
    weights : ndarray, shape of ``values``, or None
        None: counts.
    edges : ndarray, shape (b + 1,)
        Uniform, increasing.
    scale : float
        Divides the values (a unit), without a normalised copy of all of them.

    Returns
    -------
    ndarray, shape (b,)
    """
    v = np.asarray(values, float).ravel()
    w = None if weights is None else np.asarray(weights, float).ravel()
    if w is not None and w.shape != v.shape:
        raise ValueError(f"values and weights differ in size: {v.size} and {w.size}")
    lo, hi, nb = float(edges[0]), float(edges[-1]), int(edges.size) - 1
    if not np.allclose(np.diff(edges), (hi - lo) / nb):
        raise ValueError("uniform_histogram needs uniform edges (np.histogram bins any)")
    return kernels.uniform_histogram(v, w, lo, hi, nb, scale, HIST_CHUNK)


def uniform_histogram_2d(x: np.ndarray, y: np.ndarray, weights: np.ndarray | None, x_edges: np.ndarray,
                         y_edges: np.ndarray) -> np.ndarray:
    """Weighted 2-D histogram on uniform edges, shape (b_x, b_y): ``np.histogram2d`` by arithmetic bins.

    Parameters
    ----------
    x, y : ndarray, shape (m,) or any (flattened)
    weights : ndarray, shape of ``x``, or None
    x_edges : ndarray, shape (b_x + 1,)
    y_edges : ndarray, shape (b_y + 1,)
        Uniform, increasing; the last bin of each holds its right edge.
    """
    x, y = np.asarray(x, float).ravel(), np.asarray(y, float).ravel()
    w = None if weights is None else np.asarray(weights, float).ravel()
    nx, ny = int(x_edges.size) - 1, int(y_edges.size) - 1
    if not (np.allclose(np.diff(x_edges), x_edges[1] - x_edges[0])
            and np.allclose(np.diff(y_edges), y_edges[1] - y_edges[0])):
        raise ValueError("uniform_histogram_2d needs uniform edges (np.histogram2d bins any)")
    out = np.zeros(nx * ny)
    for a in range(0, x.size, HIST_CHUNK):
        xs, ys = x[a:a + HIST_CHUNK], y[a:a + HIST_CHUNK]
        keep = (xs >= x_edges[0]) & (xs <= x_edges[-1]) & (ys >= y_edges[0]) & (ys <= y_edges[-1])
        i = np.minimum(((xs[keep] - x_edges[0]) * (nx / (x_edges[-1] - x_edges[0]))).astype(np.intp), nx - 1)
        j = np.minimum(((ys[keep] - y_edges[0]) * (ny / (y_edges[-1] - y_edges[0]))).astype(np.intp), ny - 1)
        out += np.bincount(i * ny + j, None if w is None else w[a:a + HIST_CHUNK][keep], minlength=nx * ny)
    return out.reshape(nx, ny)


def boundary_kde_1d(values: np.ndarray, weights: np.ndarray | None, edges: np.ndarray,
                    bandwidth_factor: float = 1.0) -> np.ndarray:
    """Reflection-corrected 1-D KDE of a non-negative variable on the centres of ``edges``.

    Parameters
    ----------
    values : ndarray, shape (m,)
    weights : ndarray, shape (m,) or None
    edges : ndarray, shape (k + 1,)
        Uniform bin edges starting at 0.
    bandwidth_factor : float

    Returns
    -------
    ndarray, shape (k,)
        Density (integrates to the mass inside the grid).
    """
    v = np.asarray(values, float).ravel()
    w = np.ones_like(v) if weights is None else np.asarray(weights, float).ravel()
    return scaled_boundary_kde(v, w, edges, 1.0, bandwidth_factor)[0]


def scaled_boundary_kde(values: np.ndarray, weights: np.ndarray, edges: np.ndarray, scale: float,
                        bandwidth_factor: float = 1.0) -> tuple[np.ndarray, float]:
    """:func:`boundary_kde_1d` of ``values / scale``, and its bandwidth (one histogram, one bandwidth).

    Parameters
    ----------
    values, weights : ndarray, shape (m,)
    edges : ndarray, shape (k + 1,)
        Uniform, starting at 0, in units of ``scale``.
    scale : float
    bandwidth_factor : float

    Returns
    -------
    P : ndarray, shape (k,)
    h : float
        The bandwidth, in units of ``scale``.
    """
    sub = _subsample_for_bandwidth(values.size)
    return kde_of_histogram(uniform_histogram(values, weights, edges, scale), float(np.sum(weights)),
                            values[sub] / scale, weights[sub], edges, bandwidth_factor, kish_ess(weights))


def kde_of_histogram(hist: np.ndarray, total_weight: float, sub_values: np.ndarray, sub_weights: np.ndarray,
                     edges: np.ndarray, bandwidth_factor: float, n_eff: float) -> tuple[np.ndarray, float]:
    """The boundary KDE's last steps from its weighted histogram: Scott's bandwidth on the sample's
    strided subsample (:func:`boundary_kde_bandwidth`), then the reflected smoothing.

    Parameters
    ----------
    hist : ndarray, shape (k,)
        Weighted counts on the uniform ``edges`` (shape (k + 1,), from 0).
    total_weight : float
        The sample's whole weight (mass outside the grid included: the density's norm).
    sub_values, sub_weights : ndarray, shape (s,)
        The subsample, in the units of ``edges``.
    bandwidth_factor, n_eff : float
        The factor and the whole sample's Kish size.

    Returns
    -------
    P : ndarray, shape (k,)
    h : float
    """
    dx = float(edges[1] - edges[0])
    h = boundary_kde_bandwidth(sub_values, sub_weights, edges, bandwidth_factor, n_eff)
    return reflected_smooth(hist / (total_weight * dx), h, dx), h


def reflected_smooth(density: np.ndarray, h: float, dx: float) -> np.ndarray:
    """A binned density smoothed by a Gaussian of width ``h``, reflected at both ends (the KDE's last step).

    Parameters
    ----------
    density : ndarray, shape (k,)
        On bins of width ``dx``.
    h, dx : float

    Returns
    -------
    ndarray, shape (k,)
    """
    return ndimage.gaussian_filter1d(density, min(h / dx, float(density.size)), mode="reflect", truncate=4.0)


def boundary_kde_bandwidth(values: np.ndarray, weights: np.ndarray, edges: np.ndarray,
                           bandwidth_factor: float = 1.0, n_eff: float | None = None) -> float:
    """The bandwidth :func:`boundary_kde_1d` smooths with, in the units of ``values``.

    Scott's rule on the Kish effective sample size (a strided subsample of at most 200 000 values
    for the spread), times ``bandwidth_factor``, at least half a bin.

    Parameters
    ----------
    values, weights : ndarray, shape (m,)
    edges : ndarray, shape (k + 1,)
        Uniform bin edges.
    bandwidth_factor : float
    n_eff : float, optional
        The Kish size of the whole sample, where ``values`` are already its subsample.

    Returns
    -------
    float
    """
    v = np.asarray(values, float).ravel()
    w = np.asarray(weights, float).ravel()
    sub = _subsample_for_bandwidth(v.size)
    n_eff = min(kish_ess(w), v.size) if n_eff is None else n_eff
    h, _ = _bandwidth(v[sub], None, w[sub], n_eff, bandwidth_factor)
    return float(max(h, 0.5 * float(edges[1] - edges[0])))
