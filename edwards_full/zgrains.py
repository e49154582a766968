"""Containers of a coordination mix: grains ragged by z, stored as per-z blocks.

A mix's grains have 3 to 6 contacts, so their forces do not fit one ``(n, k, 4)`` array.  Every
array here is kept per z (a *block*: all grains with the same z, in the order they were drawn),
so the hot loops stay vectorised over a block's grains and candidates; only what has one value
per candidate (the loads, the weights) is ever concatenated over the blocks, in the blocks' order.

:class:`ZGrains` holds the cones (:class:`edwards_full.cone.ConeGrains`) of every block;
:class:`ZSample` a weighted population on them: per block the slice coordinates y of each
candidate (its force shape x = origin + y basis), its scale u = 1ᵀF and its weight.  A ZSample
answers what the driver, the stress checks and the observables ask of a
:class:`~edwards_full.population.GrainSample` (loads, contacts, the residual's halves, thinning,
pooling); :meth:`ZSample.forces` and :attr:`ZSample.theta` pad the missing contacts of grains with
fewer than the most contacts with zero forces (angle 0), which leaves every sum over contacts
(the loads on rotated axes) exact, while :meth:`ZSample.contacts` gives the real contacts only.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator

import numpy as np

from .cone import ConeGrains, load_matrix, solve_cones
from .population import CONTACT_CHUNK, thin_columns
from .statics import GrainStatics, solve_grains

__all__ = ["ZGrains", "ZBlock", "ZSample", "thin_columns"]


@dataclass(frozen=True)
class ZGrains:
    """The cones of a mix's grains, one :class:`ConeGrains` block per z (ascending z).

    Attributes
    ----------
    blocks : tuple of ConeGrains
        Non-empty, z ascending; grain i of the mix is grain i - offset of its block.
    """

    blocks: tuple[ConeGrains, ...]

    @classmethod
    def from_angles(cls, angles: dict[int, np.ndarray], require_stable: bool = True) -> "ZGrains":
        """Cones of the grains ``{z: theta (n_z, z)}`` (:func:`edwards_full.cone.solve_cones`)."""
        return cls(tuple(solve_cones(angles[z], require_stable) for z in sorted(angles) if len(angles[z])))

    @property
    def zs(self) -> tuple[int, ...]:
        return tuple(b.z for b in self.blocks)

    @property
    def counts(self) -> dict[int, int]:
        return {b.z: b.n for b in self.blocks}

    @property
    def n(self) -> int:
        return sum(b.n for b in self.blocks)

    @property
    def n_contacts(self) -> int:
        return sum(b.n * b.z for b in self.blocks)

    @property
    def z_max(self) -> int:
        return max(self.zs)

    @property
    def offsets(self) -> np.ndarray:
        """Index of each block's first grain, shape (n_blocks + 1,) (the last entry is n)."""
        return np.concatenate([[0], np.cumsum([b.n for b in self.blocks])])

    @property
    def z_of_grain(self) -> np.ndarray:
        """Contacts of every grain, shape (n,)."""
        return np.concatenate([np.full(b.n, b.z) for b in self.blocks])

    @property
    def theta(self) -> np.ndarray:
        """Contact angles padded to ``z_max`` with 0 (the padded contacts carry no force), shape (n, z_max)."""
        out = np.zeros((self.n, self.z_max))
        for b, o in zip(self.blocks, self.offsets):
            out[o:o + b.n, :b.z] = b.theta
        return out

    def contact_angles(self) -> np.ndarray:
        """The angles of every real contact, block by block, shape (n_contacts,)."""
        return np.concatenate([b.theta.ravel() for b in self.blocks])

    def four_contact_statics(self) -> GrainStatics:
        """:class:`GrainStatics` of the z = 4 grains (the grain factor Psi_bar and C_F are theirs); may be empty."""
        four = [b for b in self.blocks if b.z == 4]
        return solve_grains(four[0].theta if four else np.empty((0, 4)))

    def split(self, index) -> list[np.ndarray]:
        """A selection of the mix's grains (slice, integer or boolean array) as indices into each block."""
        idx = np.arange(self.n)[index]
        off = self.offsets
        return [idx[(idx >= off[i]) & (idx < off[i + 1])] - off[i] for i in range(len(self.blocks))]


def _load_coefficients(cone: ConeGrains) -> np.ndarray:
    """(w_x, w_y) / u at the slice origin and along each basis direction, shape (n, 2, 1 + d).

    The loads are linear in x = origin + y basis, so w / u = c0 + y . c: no (n, k, z) temporary.
    """
    L = load_matrix(cone.theta)  # (n, 2, z)
    c0 = np.einsum("nwz,nz->nw", L, cone.origin)
    c = np.einsum("nwz,ndz->nwd", L, cone.basis)
    return np.concatenate([c0[..., None], c], axis=-1)


@dataclass
class ZBlock:
    """Weighted candidates of the grains of one z.

    Attributes
    ----------
    cones : ConeGrains
        ``m`` grains with z contacts.
    y : ndarray, shape (m, k, z - 3)
        Slice coordinates of each candidate (x = origin + y basis).
    u : ndarray, shape (m, k)
        Scale u = 1ᵀF.
    weight : ndarray, shape (m, k)
        Normalised within each grain.
    ess : ndarray, shape (m,), optional
        Kish fraction of each grain's plain (not jackknifed) weights, as the solver measured it.
    """

    cones: ConeGrains
    y: np.ndarray
    u: np.ndarray
    weight: np.ndarray
    ess: np.ndarray | None = None

    @property
    def z(self) -> int:
        return self.cones.z

    @property
    def n(self) -> int:
        return self.u.shape[0]

    def loads(self) -> tuple[np.ndarray, np.ndarray]:
        """(w_x, w_y), each shape (m, k)."""
        c = _load_coefficients(self.cones)  # (m, 2, 1 + d)
        wx = np.repeat(c[:, None, 0, 0], self.u.shape[1], axis=1)
        wy = np.repeat(c[:, None, 1, 0], self.u.shape[1], axis=1)
        for j in range(self.y.shape[-1]):
            wx += self.y[..., j] * c[:, None, 0, 1 + j]
            wy += self.y[..., j] * c[:, None, 1, 1 + j]
        return wx * self.u, wy * self.u

    def forces(self, sl: slice = slice(None)) -> np.ndarray:
        """Contact forces of grains ``sl``, shape (m, k, z)."""
        F = self.cones.coords_to_x(self.y[sl], sl)
        F *= self.u[sl, :, None]
        return F

    def select(self, index) -> "ZBlock":
        return ZBlock(self.cones.subset(index), self.y[index], self.u[index], self.weight[index],
                      None if self.ess is None else self.ess[index])

    def take(self, j: np.ndarray) -> "ZBlock":
        """Candidates ``j`` (m, m') of each grain, equal weights."""
        return ZBlock(self.cones, np.take_along_axis(self.y, j[..., None], 1), np.take_along_axis(self.u, j, 1),
                      np.full(j.shape, 1.0 / j.shape[1]), self.ess)


@dataclass
class ZSample:
    """A weighted population of a coordination mix: one :class:`ZBlock` per z.

    Every grain counts once (its candidates' weights sum to 1); a z-grain has z contacts, each
    carrying its candidate's weight, so pooled contacts are contact-weighted.
    Per-candidate arrays (``weight``, ``w_x``, ``s``, ``t``, ...) have shape (n, k), the blocks
    concatenated in ascending z.
    """

    blocks: tuple[ZBlock, ...]

    def __post_init__(self) -> None:
        self.blocks = tuple(self.blocks)
        self._loads = None
        self._halves: tuple[np.ndarray, float] | None = None

    def cache_halves(self, fine: np.ndarray, dx: float) -> None:
        """Keep the solver's even/odd histogram, shape (2, n_fine + 1), bins of ``dx`` <F> (the last: beyond).

        :meth:`force_halves_histogram` rebins it where its bins refine the asked ones (the solver
        bins every contact once per iteration; a second pass over the forces would cost as much).
        """
        self._halves = (fine, float(dx))

    # -- sizes and per-candidate arrays ---------------------------------------------------------------
    @property
    def zs(self) -> tuple[int, ...]:
        return tuple(b.z for b in self.blocks)

    @property
    def n(self) -> int:
        return sum(b.n for b in self.blocks)

    @property
    def k(self) -> int:
        return self.blocks[0].u.shape[1]

    @property
    def grains(self) -> ZGrains:
        return ZGrains(tuple(b.cones for b in self.blocks))

    @property
    def statics(self) -> ZGrains:
        return self.grains

    @property
    def weight(self) -> np.ndarray:
        return np.concatenate([b.weight for b in self.blocks])

    @property
    def u(self) -> np.ndarray:
        return np.concatenate([b.u for b in self.blocks])

    def _wxy(self) -> tuple[np.ndarray, np.ndarray]:
        if self._loads is None:
            per = [b.loads() for b in self.blocks]
            self._loads = (np.concatenate([p[0] for p in per]), np.concatenate([p[1] for p in per]))
        return self._loads

    @property
    def w_x(self) -> np.ndarray:
        return self._wxy()[0]

    @property
    def w_y(self) -> np.ndarray:
        return self._wxy()[1]

    @property
    def t(self) -> np.ndarray:
        wx, wy = self._wxy()
        return wx + wy

    @property
    def s(self) -> np.ndarray:
        wx, wy = self._wxy()
        return (wx - wy) / (wx + wy)

    @property
    def theta(self) -> np.ndarray:
        """Contact angles padded to the largest z with 0, shape (n, z_max) (see :meth:`forces`)."""
        return self.grains.theta

    # -- contacts ----------------------------------------------------------------------------------------
    def forces(self) -> np.ndarray:
        """Contact forces padded to the largest z with zeros, shape (n, k, z_max).

        Sums over contacts (the loads on any axes) are exact; for the law of the contacts use
        :meth:`contacts`, which holds the real ones only.
        """
        zm = max(self.zs)
        out = np.zeros((self.n, self.k, zm))
        o = 0
        for b in self.blocks:
            out[o:o + b.n, :, :b.z] = b.forces()
            o += b.n
        return out

    def contacts(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every real candidate contact, flattened block by block: F, theta, weight (shape (sum n_z k z,))."""
        F, th, w = [], [], []
        for b in self.blocks:
            f = b.forces()
            F.append(f.ravel())
            th.append(np.broadcast_to(b.cones.theta[:, None, :], f.shape).ravel())
            w.append(np.broadcast_to(b.weight[:, :, None], f.shape).ravel())
        return np.concatenate(F), np.concatenate(th), np.concatenate(w)

    def contact_chunks(self, quantity: str = "F") -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """Every real contact's ``quantity`` and weight, a block of grains at a time, in :meth:`contacts`' order
        (:meth:`edwards_full.population.GrainSample.contact_chunks`)."""
        if quantity not in ("F", "Fx", "F_over_t"):
            raise ValueError(f"unknown contact quantity {quantity!r}")
        t = self.t if quantity == "F_over_t" else None
        o = 0
        for b in self.blocks:
            step = max(1, CONTACT_CHUNK // (b.z * self.k))
            for c in range(0, b.n, step):
                sl = slice(c, min(c + step, b.n))
                F = b.forces(sl)
                if quantity == "Fx":
                    F = np.abs(F * np.cos(b.cones.theta[sl])[:, None, :])
                elif t is not None:
                    F /= t[o + sl.start:o + sl.stop, :, None]
                yield F.ravel(), np.repeat(b.weight[sl].ravel(), b.z)
            o += b.n

    def contact_t(self) -> np.ndarray:
        """t of each contact's candidate, aligned with :meth:`contacts`."""
        t = self.t
        out, o = [], 0
        for b in self.blocks:
            out.append(np.repeat(t[o:o + b.n].ravel(), b.z))
            o += b.n
        return np.concatenate(out)

    def contact_angles(self) -> np.ndarray:
        """Angles of every real contact of the grains (once per grain), shape (n_contacts,)."""
        return self.grains.contact_angles()

    # -- what the driver and the stress checks ask -----------------------------------------------------------
    def mean_loads(self) -> tuple[float, float]:
        wx, wy = self._wxy()
        w = self.weight
        return float(np.sum(w * wx) / self.n), float(np.sum(w * wy) / self.n)

    def load_ratio(self) -> float:
        wx, wy = self._wxy()
        w = self.weight
        return float(np.sum(w * wx) / np.sum(w * wy))

    @property
    def pf_halves(self) -> np.ndarray | None:
        """The residual's even/odd histogram on the driver's grid (160 bins of 0.05 on [0, 8], plus the
        overflow), where the solver binned it in its own pass; else None."""
        if self._halves is None:
            return None
        return self.force_halves_histogram(160, 20.0)

    def force_halves_histogram(self, n_bins: int, inv_width: float, chunk: int | None = None) -> np.ndarray:
        """Weighted histogram of f = F/<F> of the even and the odd grains of each block, shape (2, n_bins + 1).

        As :func:`edwards_full.kernels.force_halves_histogram` (the last column: beyond the grid).
        """
        if self._halves is not None:
            fine, dx = self._halves
            r = 1.0 / (inv_width * dx)  # fine bins per asked bin
            n_fine = fine.shape[1] - 1
            if abs(r - round(r)) < 1e-9 and round(r) * n_bins <= n_fine:
                r = int(round(r))
                inside = fine[:, :n_bins * r].reshape(2, n_bins, r).sum(axis=2)
                return np.concatenate([inside, fine[:, n_bins * r:].sum(axis=1, keepdims=True)], axis=1)
        return self.force_halves_by_z(n_bins, inv_width).sum(axis=0)

    def force_halves_by_z(self, n_bins: int, inv_width: float) -> np.ndarray:
        """As :meth:`force_halves_histogram` per block, shape (n_blocks, 2, n_bins + 1); f in the overall <F>."""
        sumF = sum(float(np.sum(b.weight * b.u)) for b in self.blocks)
        n_contacts = sum(float(np.sum(b.weight)) * b.z for b in self.blocks)
        mean = sumF / n_contacts
        out = np.zeros((len(self.blocks), 2, n_bins + 1))
        for i, b in enumerate(self.blocks):
            step = max(256, (1 << 19) // (b.z * self.k))
            for c in range(0, b.n, step):
                sl = slice(c, min(c + step, b.n))
                F = b.forces(sl)
                ix = np.minimum(F * (inv_width / mean), n_bins).astype(np.intp)
                parity = (np.arange(sl.start, sl.stop) % 2)[:, None, None]
                w = np.broadcast_to(b.weight[sl][..., None], F.shape)
                out[i] += np.bincount((ix + parity * (n_bins + 1)).ravel(), weights=w.ravel(),
                                      minlength=2 * (n_bins + 1)).reshape(2, n_bins + 1)
        return out

    # -- per z ---------------------------------------------------------------------------------------------------
    def mean_force_by_z(self) -> dict[int, float]:
        """Mean contact force on the z-grains over the mean of all contacts."""
        sums = {b.z: (float(np.sum(b.weight * b.u)), float(np.sum(b.weight)) * b.z) for b in self.blocks}
        overall = sum(s for s, _ in sums.values()) / sum(c for _, c in sums.values())
        return {z: s / c / overall for z, (s, c) in sums.items()}

    def ess_by_z(self) -> dict[int, float]:
        """Mean per-grain Kish fraction of the z-grains' plain weights (as measured by the solver;
        without it, of the weights held: (sum w)^2 / (k sum w^2))."""
        out = {}
        for b in self.blocks:
            e = b.ess if b.ess is not None else b.weight.sum(axis=1) ** 2 / (self.k * np.sum(b.weight ** 2, axis=1))
            out[b.z] = float(np.mean(e))
        return out

    # -- selections ------------------------------------------------------------------------------------------------
    def subset(self, index) -> "ZSample":
        parts = self.grains.split(index)
        return ZSample(tuple(b.select(j) for b, j in zip(self.blocks, parts) if j.size))

    def thin(self, m: int, rng: np.random.Generator) -> "ZSample":
        """At most ``m`` equally weighted candidates per grain (:meth:`GrainSample.thin`, block by block)."""
        if self.k <= m:
            return self
        return ZSample(tuple(b.take(thin_columns(b.weight, m, rng)) for b in self.blocks))

    def resample(self, rng: np.random.Generator) -> "ZSample":
        return self.thin(1, rng)

    def frozen(self) -> "ZSample":
        return self

    @staticmethod
    def concatenate(samples: list["ZSample"]) -> "ZSample":
        """Pool samples block by block (the blocks of equal z joined, z ascending)."""
        zs = sorted({z for s in samples for z in s.zs})
        blocks = []
        for z in zs:
            parts = [b for s in samples for b in s.blocks if b.z == z]
            cones = ConeGrains(*(np.concatenate([getattr(p.cones, f) for p in parts]) for f in
                                 ("theta", "vertices", "feasible", "margin", "degenerate", "origin", "basis",
                                  "lo", "hi")))
            ess = None if any(p.ess is None for p in parts) else np.concatenate([p.ess for p in parts])
            blocks.append(ZBlock(cones, np.concatenate([p.y for p in parts]), np.concatenate([p.u for p in parts]),
                                 np.concatenate([p.weight for p in parts]), ess))
        return ZSample(tuple(blocks))
