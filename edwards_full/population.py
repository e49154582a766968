"""Weighted grain populations: the particles both solvers produce.

A :class:`GrainSample` holds ``n`` grains, each with its four contact angles
and ``k`` candidate loads (s, t) with weights normalised *within the grain*
(so every grain, hence the fabric, counts once).  The MSA solvers have
``k = 1`` and unit weights.  Observables are weighted averages over it.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterator

import numpy as np

from . import kernels
from .statics import GrainStatics
from .weights import jackknife_weights, normalise_log_weights  # noqa: F401  (their home was here)

__all__ = ["GrainSample", "systematic_resample", "thin_columns", "normalise_log_weights", "jackknife_weights"]


def systematic_resample(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Systematic resampling within every row.

    Parameters
    ----------
    weights : ndarray, shape (n, k)
        Rows summing to 1.
    rng : numpy.random.Generator

    Returns
    -------
    ndarray of int, shape (n,)
        One chosen column per row.
    """
    u = rng.random(weights.shape[0])
    cw = np.cumsum(weights, axis=1)
    cw[:, -1] = 1.0
    return np.minimum((cw < u[:, None]).sum(axis=1), weights.shape[1] - 1)


def thin_columns(weight: np.ndarray, m: int, rng: np.random.Generator) -> np.ndarray:
    """Columns of ``m`` systematic draws within every row of ``weight`` (negatives clipped), shape (n, m).

    Row r draws the positions (u_r + i) / m, i < m, u_r uniform on [0, 1), on the cumulative sum of
    its normalised weights; column j takes those in (cw_{j-1}, cw_j].  The number of positions at or
    below c is min(floor(m c - u) + 1, m) (at least 0), so each column's count is a difference of two
    of them (:func:`edwards_full.kernels.thin_columns`: compiled, or by ``np.repeat``): linear in n k
    (a search of the n m positions among the n k sums took 2.4 s at 10^6 x 32, against 0.37 s
    compiled and 0.72 s by numpy, one run).  A row of no positive weight draws uniformly.

    Parameters
    ----------
    weight : ndarray, shape (n, k)
    m : int
    rng : numpy.random.Generator
        n uniforms, one per row.

    Returns
    -------
    ndarray of int, shape (n, m)
        Non-decreasing along each row.
    """
    return kernels.thin_columns(weight, m, rng.random(weight.shape[0]), _THIN_ROWS)


#: contacts a block of :meth:`GrainSample.contact_chunks` (and of the z-samples')
CONTACT_CHUNK = 1 << 20

#: rows of :func:`thin_columns` a chunk
_THIN_ROWS = 1 << 15


@dataclass
class GrainSample:
    """``n`` grains with ``k`` weighted candidate loads each.

    Attributes
    ----------
    statics : GrainStatics
        Angles, load-to-force maps and stable intervals, shape (n, ...).
    s, t : ndarray, shape (n, k)
        Candidate loads (anisotropy and trace).
    weight : ndarray, shape (n, k)
        Weights normalised within each grain (rows sum to 1).
    pf_halves : ndarray, shape (2, 161), optional
        The driver's residual histogram (f = F/<F> on :func:`edwards_full.fixedpoint.residual_grid`,
        even and odd grains, the last column the mass beyond), where the solver binned it in its own
        pass over the contacts (the full solver's fused step); None: the driver bins it.
    loads : (float, float), optional
        :meth:`mean_loads`, where the solver summed them in that pass.
    """

    statics: GrainStatics
    s: np.ndarray
    t: np.ndarray
    weight: np.ndarray
    pf_halves: np.ndarray | None = field(default=None, repr=False, compare=False)
    loads: tuple[float, float] | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.s.ndim == 1:
            self.s, self.t = self.s[:, None], self.t[:, None]
            self.weight = np.ones_like(self.s) if self.weight is None else np.reshape(self.weight, self.s.shape)

    @property
    def n(self) -> int:
        return self.s.shape[0]

    @property
    def k(self) -> int:
        return self.s.shape[1]

    @property
    def theta(self) -> np.ndarray:
        """Contact angles, shape (n, 4)."""
        return self.statics.theta

    @property
    def w_x(self) -> np.ndarray:
        """Cartesian load w_x = t (1 + s) / 2, shape (n, k)."""
        return 0.5 * self.t * (1.0 + self.s)

    @property
    def w_y(self) -> np.ndarray:
        """Cartesian load w_y = t (1 - s) / 2, shape (n, k)."""
        return 0.5 * self.t * (1.0 - self.s)

    def forces(self) -> np.ndarray:
        """Contact forces, shape (n, k, 4)."""
        return self.statics.forces(self.s, self.t)

    def mean_loads(self) -> tuple[float, float]:
        """<w_x>, <w_y> per grain (every grain counts once: its candidates' weights sum to 1)."""
        if self.loads is not None:
            return self.loads
        w = self.weight
        return float(np.sum(w * self.w_x) / self.n), float(np.sum(w * self.w_y) / self.n)

    def load_ratio(self) -> float:
        """<w_x>/<w_y> of the grains."""
        w = self.weight
        return float(np.sum(w * self.w_x) / np.sum(w * self.w_y))

    def contacts(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """All candidate contacts, flattened.

        Returns
        -------
        F, theta, weight : ndarray, shape (4 n k,)
            Force, angle and weight (each grain's weights sum to 1 over its
            4 k contacts' groups, i.e. every contact of a grain carries its
            candidate's weight).
        """
        F = self.forces()
        theta = np.broadcast_to(self.theta[:, None, :], F.shape)
        w = np.broadcast_to(self.weight[:, :, None], F.shape)
        return F.ravel(), theta.ravel(), w.ravel()

    def contact_chunks(self, quantity: str = "F") -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """Every candidate contact's ``quantity`` and weight, a block of grains at a time.

        The blocks, joined, are :meth:`contacts`' order; each holds about :data:`CONTACT_CHUNK`
        contacts, so a pass over 10^8 of them makes no array of that size (fresh memory is
        the cost of a pass here, not its arithmetic).

        Parameters
        ----------
        quantity : {"F", "Fx", "F_over_t"}
            The force, its x component's magnitude |F cos theta|, or F / t (the force at t = 1).

        Yields
        ------
        values, weights : ndarray, shape (4 m k,)
            For the next m grains.
        """
        step = max(1, CONTACT_CHUNK // (4 * self.k))
        for a in range(0, self.n, step):
            sl = slice(a, a + step)
            t = self.t[sl]
            F = self.statics.subset(sl).forces(self.s[sl], np.ones_like(t) if quantity == "F_over_t" else t)
            if quantity == "Fx":
                F = np.abs(F * np.cos(self.theta[sl])[:, None, :])
            elif quantity not in ("F", "F_over_t"):
                raise ValueError(f"unknown contact quantity {quantity!r}")
            yield F.ravel(), np.repeat(self.weight[sl].ravel(), 4)

    def contact_t(self) -> np.ndarray:
        """t of each contact's candidate, aligned with :meth:`contacts`, shape (4 n k,)."""
        return np.repeat(self.t.ravel(), 4)

    def contact_angles(self) -> np.ndarray:
        """Angles of every contact of the grains (once per grain), shape (4 n,)."""
        return self.theta.ravel()

    def force_halves_histogram(self, n_bins: int, inv_width: float, chunk: int) -> np.ndarray:
        """The driver's residual histograms of the even and odd grains (:func:`kernels.force_halves_histogram`)."""
        from . import kernels

        return kernels.force_halves_histogram(self, n_bins, inv_width, chunk)

    def resample(self, rng: np.random.Generator) -> "GrainSample":
        """One candidate per grain by systematic resampling (k = 1, unit weights)."""
        if self.k == 1:
            return self
        j = systematic_resample(self.weight, rng)
        rows = np.arange(self.n)
        return GrainSample(self.statics, self.s[rows, j][:, None], self.t[rows, j][:, None],
                           np.ones((self.n, 1)))

    def thin(self, m: int, rng: np.random.Generator) -> "GrainSample":
        """At most ``m`` equally weighted candidates per grain, by systematic resampling within each grain.

        Unbiased for every weighted average when the weights are non-negative (each
        grain still counts once), at the cost of a little resampling noise; the
        observables of a k = 32 solution need not touch 4 x 32 contacts per grain.
        Negative jackknife weights (rare: their fraction is in the solver's history
        as ``negative_weight_fraction``) are clipped to 0, a bias of their size.
        """
        if self.k <= m:
            return self
        j = thin_columns(self.weight, m, rng)
        return GrainSample(self.statics, np.take_along_axis(self.s, j, 1), np.take_along_axis(self.t, j, 1),
                           np.full((self.n, m), 1.0 / m))

    def subset(self, index) -> "GrainSample":
        return GrainSample(self.statics.subset(index), self.s[index], self.t[index], self.weight[index])

    def frozen(self) -> "GrainSample":
        """A read-only copy whose forces and contacts are computed once (for many observables of one sample)."""
        arrays = [np.array(a) for a in (self.s, self.t, self.weight)]
        for a in arrays:
            a.setflags(write=False)
        return _FrozenSample(self.statics, *arrays)

    @staticmethod
    def concatenate(samples: list["GrainSample"]) -> "GrainSample":
        st = [g.statics for g in samples]
        statics = GrainStatics(*(np.concatenate([getattr(x, f) for x in st])
                                 for f in ("theta", "c", "d", "s_lo", "s_hi")))
        k = max(g.k for g in samples)
        if any(g.k != k for g in samples):
            raise ValueError("cannot concatenate samples with different k")
        out = GrainSample(statics, np.concatenate([g.s for g in samples]),
                          np.concatenate([g.t for g in samples]),
                          np.concatenate([g.weight for g in samples]))
        if all(g.loads is not None for g in samples):  # each grain counts once: the grain-weighted mean
            n = np.array([g.n for g in samples], float)
            out.loads = tuple(float(np.dot(n, [g.loads[i] for g in samples]) / n.sum()) for i in (0, 1))
        return out


class _FrozenSample(GrainSample):
    """:meth:`GrainSample.frozen`: s, t and weight are read-only, so forces and contacts can be kept."""

    _forces = None
    _contacts = None

    def forces(self) -> np.ndarray:
        if self._forces is None:
            self._forces = super().forces()
            self._forces.setflags(write=False)
        return self._forces

    def contacts(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self._contacts is None:  # the base's flattened copies, made once (on the kept forces)
            self._contacts = super().contacts()
            for a in self._contacts:
                a.setflags(write=False)
        return self._contacts
