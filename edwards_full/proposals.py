"""Proposals of the full solver's candidate loads: the one place their random numbers are drawn.

Each iteration gives every grain ``k`` candidate loads: s uniform on the grain's stable interval
(:func:`draw_s_positions`, then :func:`s_of_positions`; ``stratify`` puts one candidate in each
k-th of the interval) and t from a proposal with a known density q(t | s) (:data:`PROPOSALS`,
by ``SolverConfig.proposal``).  Along a ray of fixed s every force is proportional to t,
F_beta = t g_beta(s), so in the exponential tail of P the target in t decays like
exp(-kappa t G / 2), G = sum_beta g_beta, kappa the current tail rate; a proposal whose tail is
heavier than that keeps the weights bounded.

A proposal is one class with ``draw(state, G, rng, tilt) -> (t, log q)`` plus one registry entry.
A law in u = t G that is a two-Gamma mixture gives its parameters (:meth:`Proposal.fused_params`):
the fused step (the default under a flat rescale) draws u from its tabulation
(:func:`tabulate_mixture`) with counter streams and weighs with the table's exact density.  Under
a tilt, the numpy path draws from the Generator; the compiled pass 1 there takes the same raw draws
(:meth:`Mixture.raw_draws`), so both paths draw the same numbers in the same order.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar, Iterator, Mapping

import numpy as np
from scipy import special

if TYPE_CHECKING:  # pragma: no cover
    from .config import SolverConfig
    from .full import FullState

__all__ = ["Proposal", "RayGamma", "LightTail", "FittedGamma", "Mixture", "PROPOSALS", "proposal_for",
           "draw_s_positions", "s_of_positions", "tilt_rate", "tabulate_mixture", "TABLE_SEGMENTS"]


# -- s: the position on the stable interval --------------------------------------------------------------
def draw_s_positions(rng: np.random.Generator, m: int, k: int) -> np.ndarray:
    """Uniform draws, shape (m, k), that place the candidates on their grains' stable intervals."""
    return rng.random((m, k))


def s_of_positions(r: np.ndarray, s_lo: np.ndarray, width: np.ndarray, stratify: bool) -> np.ndarray:
    """s = s_lo + u width, u = r (independent) or (j + r) / k (stratified: one per k-th); shape of ``r``."""
    k = r.shape[1]
    u = (np.arange(k)[None, :] + r) / k if stratify else r
    return s_lo[:, None] + u * width[:, None]


def tilt_rate(lam, s: np.ndarray, G: np.ndarray) -> np.ndarray:
    """The last iteration's tilt exp(-lambda . w) as a decay rate in the ray load u = t G.

    lambda . w = t (lambda_x (1 + s) + lambda_y (1 - s)) / 2, so along a ray the
    target in u gains the rate (lambda_x (1 + s) + lambda_y (1 - s)) / (2 G):
    without it a strong tilt (anisotropic stress) leaves the proposal far
    from the target on the rays it favours and the weights collapse.
    """
    lx, ly = float(lam[0]), float(lam[1])
    if lx == 0.0 and ly == 0.0:
        return np.zeros_like(G)
    return 0.5 * (lx * (1.0 + s) + ly * (1.0 - s)) / G


def _log_gamma_pdf(x, a, b):
    return a * np.log(b) + (a - 1.0) * np.log(x) - b * x - special.gammaln(a)


# -- the fused step's tabulated law in u ---------------------------------------------------------------------
#: segments of the tabulated proposal of the fused step (:func:`tabulate_mixture`)
TABLE_SEGMENTS = 1024


def tabulate_mixture(a1: float, b1: float, a2: float, b2: float, eps: float,
                     m: int = TABLE_SEGMENTS) -> tuple[np.ndarray, np.ndarray, float]:
    """The two-Gamma mixture in u, tabulated: the law the fused step draws u from, and its exact density.

    ``m`` segments of probability 1/m each: segment i < m - 1 uniform on [knots[i], knots[i + 1]]
    (knots at the mixture's quantiles i / m, found on a fine grid: their accuracy does not matter,
    the law is defined by the knots used), the last an exponential tail of rate ``b2`` (the heavy
    component's) beyond knots[-1], so the tail stays heavier than the target's.  A draw costs one
    uniform and a table read, its log density a table read: no Gamma rejection loop and no
    log-sum-exp per candidate.  Importance weights with this density are exact for this law, so the
    fixed point is the same; the table follows the mixture to within its segments' curvature (ESS
    alike).

    Returns
    -------
    knots : ndarray, shape (m,)
        knots[0] = 0, increasing.
    log_density : ndarray, shape (m,)
        log of the density on segment i (i < m - 1); the last entry its value at the tail's start.
    b_tail : float
    """
    p = np.arange(m) / m
    lo = min(special.gammaincinv(a1, 1e-9) / b1, special.gammaincinv(a2, 1e-9) / b2)
    hi = max(special.gammaincinv(a1, 1 - 1e-12) / b1, special.gammaincinv(a2, 1 - 1e-12) / b2)
    x = np.concatenate([[0.0], np.geomspace(lo, hi, 16_384)])
    cdf = (1.0 - eps) * special.gammainc(a1, b1 * x) + eps * special.gammainc(a2, b2 * x)
    knots = np.interp(p, cdf, x)
    knots[0] = 0.0
    width = np.diff(knots)
    tiny = 1e-12 * float(knots[-1])
    if np.any(width <= tiny):  # a flat stretch of the grid's cdf: keep the knots strictly increasing
        width = np.maximum(width, tiny)
        knots = np.concatenate([[0.0], np.cumsum(width)])
    log_density = np.empty(m)
    log_density[:-1] = -np.log(m) - np.log(width)
    log_density[-1] = -np.log(m) + np.log(b2)
    return knots, log_density, float(b2)


# -- the proposals of t ------------------------------------------------------------------------------------
class Proposal:
    """q(t | s) of the candidates' t, given the law the iteration weighs with.

    Parameters
    ----------
    config : SolverConfig
        ``tail_safety`` sets how much heavier than the target's the tail is.
    """

    name: ClassVar[str]

    def __init__(self, config: "SolverConfig") -> None:
        self.tail_safety = config.tail_safety

    def draw(self, state: "FullState", G: np.ndarray, rng: np.random.Generator,
             tilt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """t per candidate and log q(t | s), shapes like ``G`` (the ray loads per unit t)."""
        raise NotImplementedError

    def fused_params(self, state: "FullState") -> tuple[float, float, float, float, float] | None:
        """(a1, b1, a2, b2, eps) of this state's law as a two-Gamma mixture in u = t G (the fused step,
        :func:`edwards_full.kernels.fused_candidates`), or None where it is no such law."""
        return None

    def raw_draws_cover(self, state: "FullState") -> bool:
        """Whether :meth:`raw_draws` gives this state's draws (the compiled pass 1 under a tilt's path)."""
        return False


class RayGamma(Proposal):
    """Gamma(2) along each candidate's ray, rate ``tail_safety`` x the current force tail (and its tilt)."""

    name = "ray-gamma"

    def factor(self) -> float:
        return self.tail_safety

    def draw(self, state, G, rng, tilt):
        kappa = state.density.tail_slope / state.density.scale  # tail rate of P(F), per force unit
        factor = self.factor()
        base = factor * 0.5 * kappa
        rate = np.maximum(base + factor * tilt, 0.25 * base) * G
        shape = 2.0
        t = rng.gamma(shape, 1.0, size=G.shape) / rate
        return t, _log_gamma_pdf(t, shape, rate)

    def fused_params(self, state):
        """Gamma(2) in t at rate b G is Gamma(2, b) in u = t G: the fused pass's law in u, both
        components the same (the mixture of a law with itself)."""
        b = self.factor() * 0.5 * state.density.tail_slope / state.density.scale
        return 2.0, b, 2.0, b, 0.5


class LightTail(RayGamma):
    """A deliberately too-light tail (rate twice the target's): for the diagnostics, never for results."""

    name = "light-tail"

    def factor(self) -> float:
        return 2.0


class FittedGamma(Proposal):
    """One Gamma law in t fitted to the last iteration's loads, its rate widened by ``tail_safety``."""

    name = "gamma"

    def draw(self, state, G, rng, tilt):
        shape = max(state.t_mean ** 2 / state.t_var, 1.0)
        rate = np.full_like(G, self.tail_safety * shape / state.t_mean)
        t = rng.gamma(shape, 1.0, size=G.shape) / rate
        return t, _log_gamma_pdf(t, shape, rate)


class Mixture(Proposal):
    """u = t G from a Gamma law fitted to the last iteration's weighted u, mixed with a heavy tail.

    In the exponential tail of P every ray's target decays like exp(-kappa u / 2)
    whatever its force ratios, so one law in u suits all rays.  The fitted
    component follows the body (shape about 4, against Gamma(2) of ``ray-gamma``);
    the defensive Gamma(2, tail_safety kappa / 2), weight :attr:`defensive`, keeps the
    mixture's tail heavier than the target's, so the weights stay bounded.  Under a tilt
    both rates follow each ray's tilt rate (the fitted one about its mean, since the
    fitted moments already carry the average tilt).  Before the first fit (no u moments
    yet) it is ``ray-gamma``.
    """

    name = "mixture"
    #: weight of the heavy-tailed component
    defensive = 0.15

    @staticmethod
    def fitted(state) -> bool:
        return bool(np.isfinite(state.u_mean) and state.u_var > 0)

    def params(self, state) -> tuple[float, float, float, float]:
        """(shape, rate) of the fitted Gamma law in u, then of the defensive heavy-tailed one (no tilt)."""
        a1 = state.u_mean ** 2 / state.u_var
        kappa = state.density.tail_slope / state.density.scale
        return a1, a1 / state.u_mean, 2.0, self.tail_safety * 0.5 * kappa

    def raw_draws(self, state, rng: np.random.Generator, shape) -> tuple[np.ndarray, np.ndarray]:
        """Which candidates take the heavy component, and their Gamma(shape, 1) draws (heavy ones: Gamma(2, 1))."""
        a1, _, a2, _ = self.params(state)
        heavy = rng.random(shape) < self.defensive
        ug = rng.gamma(a1, 1.0, shape)
        ug[heavy] = rng.gamma(a2, 1.0, int(heavy.sum()))
        return heavy, ug

    def raw_draws_cover(self, state) -> bool:
        return self.fitted(state)

    def fused_params(self, state):
        if not self.fitted(state):
            return RayGamma.fused_params(self, state)
        a1, b1, a2, b2 = self.params(state)
        return a1, b1, a2, b2, self.defensive

    def draw(self, state, G, rng, tilt):
        if not self.fitted(state):
            return RayGamma.draw(self, state, G, rng, tilt)
        a1, b1, a2, b2 = self.params(state)
        if tilt is not None and np.any(tilt):
            b1 = np.maximum(b1 + tilt - tilt.mean(), 0.25 * b1)
            b2 = np.maximum(b2 + self.tail_safety * tilt, 0.25 * b2)
        eps = self.defensive
        heavy, ug = self.raw_draws(state, rng, G.shape)
        u = ug / b1
        u[heavy] = ug[heavy] / (b2[heavy] if np.ndim(b2) else b2)
        logq_u = np.logaddexp(np.log1p(-eps) + _log_gamma_pdf(u, a1, b1), np.log(eps) + _log_gamma_pdf(u, a2, b2))
        t = u / G
        return t, logq_u + np.log(G)  # q(t) = q_u(t G) G

    factor = RayGamma.factor  # the fallback before the first fit


class ProposalRegistry(Mapping):
    """Proposal name -> :class:`Proposal` subclass; iterates over the names."""

    def __init__(self, *classes: type[Proposal]) -> None:
        self._classes = {c.name: c for c in classes}

    def register(self, cls: type[Proposal]) -> None:
        self._classes[cls.name] = cls

    def __getitem__(self, name: str) -> type[Proposal]:
        return self._classes[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._classes)

    def __len__(self) -> int:
        return len(self._classes)


#: every proposal of t, by name: ``SolverConfig(proposal=...)`` accepts exactly these
PROPOSALS = ProposalRegistry(RayGamma, Mixture, FittedGamma, LightTail)


def proposal_for(config: "SolverConfig") -> Proposal:
    return PROPOSALS[config.proposal](config)
