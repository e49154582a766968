"""Fabric for grains with z = 3 ... 6 contacts, and the coordination distribution P(z).

A z-contact grain's angles are drawn from

    P(theta_1 .. theta_z | z) ∝ prod_beta (1 + epsilon cos 2(theta_beta - phi))   (anisotropic; 1 if isotropic)
                                × [every gap between neighbouring contacts >= exclusion]   (steric)
                                × [every gap < pi]                                           (stability)

The steric part is exact without rejection: z uniform points on the circle
conditioned on all gaps >= delta have gaps delta + (2 pi - z delta) Dirichlet(1, .., 1),
rotated uniformly (as :func:`edwards_full.fabric._circle_batch` does for z = 4).
Stability and the anisotropy are rejection steps.  The stability acceptance
has a closed form (:func:`stability_acceptance`): with a = (pi - delta)/(2 pi - z delta)
the spacing law gives

    P(all gaps < pi) = 1 - sum_{j >= 1} (-1)^{j+1} C(z, j) max(0, 1 - j a)^{z-1},

so an impossible or degenerate geometry (z delta >= 2 pi, e.g. z = 6 at
delta = pi/3, where the only configuration left is the regular hexagon) or a
nearly impossible one is refused before any draw.  The anisotropy
acceptance is measured on the first batch and refused below
:data:`MIN_ACCEPTANCE`.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from .cone import Z_MAX, Z_MIN

__all__ = ["EmpiricalZFabric", "register_empirical_fabric",
           "Coordination", "ZFabric", "FabricError", "stability_acceptance", "sample_angles", "sample_mix",
           "MIN_ACCEPTANCE"]

TWO_PI = 2.0 * math.pi
#: below this acceptance a fabric is refused (a draw would spin for nothing useful)
MIN_ACCEPTANCE = 1e-3
#: draws of the first batch of an anisotropic fabric (its acceptance is measured on them), and the largest batch
PILOT_DRAWS = 20_000
MAX_BATCH = 1 << 20
#: the free length 2 pi - z delta below which the fabric is one frozen configuration
FREE_LENGTH_TOL = 1e-9


class FabricError(ValueError):
    """A coordination distribution or a z-contact fabric is invalid, impossible or degenerate."""


@dataclass(frozen=True)
class Coordination:
    """The coordination distribution P(z) of the grains.

    Parameters
    ----------
    probabilities : mapping of z -> probability
        z in 3..6 (int or a string of one, as in ``{"3": 0.2, "4": 0.6, "5": 0.2}``);
        probabilities non-negative, summing to 1 (to 1e-9).  Zero entries are dropped.

    Examples
    --------
    >>> c = Coordination({"3": 0.2, "4": 0.6, "5": 0.2})
    >>> c.mean_z, c.counts(10)
    (4.0, {3: 2, 4: 6, 5: 2})
    """

    probabilities: Mapping[Any, float]

    def __post_init__(self) -> None:
        if not isinstance(self.probabilities, Mapping) or not self.probabilities:
            raise FabricError("a coordination distribution is a non-empty mapping z -> probability, "
                              f"got {self.probabilities!r}")
        clean: dict[int, float] = {}
        for key, p in self.probabilities.items():
            try:
                z = int(key)
            except (TypeError, ValueError):
                raise FabricError(f"coordination number {key!r} is not an integer") from None
            if str(key).strip() != str(z) and not isinstance(key, (int, np.integer)):
                raise FabricError(f"coordination number {key!r} is not an integer")
            if not Z_MIN <= z <= Z_MAX:
                raise FabricError(f"coordination number z = {z} is outside {Z_MIN}..{Z_MAX}")
            if z in clean:
                raise FabricError(f"coordination number z = {z} is given twice")
            if not isinstance(p, (int, float, np.floating, np.integer)) or not math.isfinite(p) or p < 0:
                raise FabricError(f"P(z = {z}) must be a finite number >= 0, got {p!r}")
            if p > 0:
                clean[z] = float(p)
        total = sum(clean.values())
        if not math.isclose(total, 1.0, rel_tol=0.0, abs_tol=1e-9):
            raise FabricError(f"coordination probabilities sum to {total:.12g}, not 1")
        object.__setattr__(self, "probabilities", dict(sorted(clean.items())))

    @property
    def zs(self) -> tuple[int, ...]:
        return tuple(self.probabilities)

    @property
    def mean_z(self) -> float:
        return float(sum(z * p for z, p in self.probabilities.items()))

    def contact_share(self) -> dict[int, float]:
        """Fraction of all contacts that sit on z-grains, z P(z) / <z>."""
        m = self.mean_z
        return {z: z * p / m for z, p in self.probabilities.items()}

    def counts(self, n: int) -> dict[int, int]:
        """Grains of each z among ``n``: n P(z) rounded by largest remainder (summing to n).

        Fixed counts, not a multinomial draw: P(z) is a property of the ensemble, and
        the multinomial's spread would only add noise to every per-z estimate.
        """
        if n < 0:
            raise ValueError(f"number of grains must be >= 0, got {n}")
        exact = {z: n * p for z, p in self.probabilities.items()}
        out = {z: int(math.floor(v)) for z, v in exact.items()}
        for z in sorted(exact, key=lambda z: (out[z] - exact[z], z))[:n - sum(out.values())]:
            out[z] += 1
        return out

    def to_json(self) -> str:
        return json.dumps({str(z): p for z, p in self.probabilities.items()}, sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> "Coordination":
        try:
            return cls(json.loads(text))
        except json.JSONDecodeError as err:
            raise FabricError(f"coordination is not valid JSON: {err}") from None


@dataclass(frozen=True)
class ZFabric:
    """The angle law of a z-contact grain (one law for every z).

    Parameters
    ----------
    kind : {"isotropic", "anisotropic"}
        Uniformly rotated, or with the per-angle density 1 + epsilon cos 2(theta - phi)
        before exclusion.  (The quartered kind is a z = 4 construction and stays in
        :mod:`edwards_full.fabric`.)
    exclusion : float
        Smallest gap between neighbouring contacts (radians), >= 0; pi/3 for equal disks,
        0.86 rad the smallest that 1:1.4 disks allow.
    epsilon, phi : float
        Anisotropy amplitude in [0, 1) and direction; only for ``anisotropic``.
    """

    kind: str = "isotropic"
    exclusion: float = math.pi / 3
    epsilon: float = 0.0
    phi: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in ("isotropic", "anisotropic"):
            raise FabricError(f"z-contact fabric kind {self.kind!r} is unknown; choose isotropic or anisotropic "
                              "(the quartered fabric is defined for z = 4 only)")
        for name in ("exclusion", "epsilon", "phi"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise FabricError(f"fabric {name} must be a finite number, got {v!r}")
        if not 0.0 <= self.exclusion < math.pi:
            raise FabricError(f"exclusion {self.exclusion!r} rad must lie in [0, pi)")
        if not 0.0 <= self.epsilon < 1.0:
            raise FabricError(f"fabric epsilon {self.epsilon!r} must lie in [0, 1) (a density cannot go negative)")
        if self.kind == "isotropic" and (self.epsilon != 0.0 or self.phi != 0.0):
            raise FabricError("epsilon and phi apply only to an anisotropic fabric")

    def check(self, z: int) -> float:
        """Refuse a z this fabric makes impossible or degenerate; return the stability acceptance.

        Raises
        ------
        FabricError
            With the reason, in one line.
        """
        if not Z_MIN <= int(z) <= Z_MAX:
            raise FabricError(f"coordination number z = {z} is outside {Z_MIN}..{Z_MAX}")
        free = TWO_PI - z * self.exclusion
        if free < -FREE_LENGTH_TOL:
            raise FabricError(f"impossible fabric: {z} contacts cannot all be {self.exclusion:.4g} rad apart "
                              f"(z x exclusion = {z * self.exclusion:.4g} > 2 pi)")
        if free <= FREE_LENGTH_TOL:
            raise FabricError(f"degenerate fabric: {z} contacts at exclusion {self.exclusion:.4g} rad leave no "
                              "freedom (z x exclusion = 2 pi): every grain would be the same regular polygon, "
                              "acceptance 0")
        acc = stability_acceptance(z, self.exclusion)
        if acc < MIN_ACCEPTANCE:
            raise FabricError(f"nearly impossible fabric: only {acc:.3g} of the {z}-contact draws at exclusion "
                              f"{self.exclusion:.4g} rad can stand (no gap of pi or more); below {MIN_ACCEPTANCE}")
        return acc

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "exclusion": self.exclusion, "epsilon": self.epsilon, "phi": self.phi}

    def draw(self, z: int, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` grains' z angles (:func:`sample_angles`)."""
        return sample_angles(self, z, n, rng)


def stability_acceptance(z: int, exclusion: float) -> float:
    """Probability that uniform angles with the steric exclusion leave no gap >= pi.

    Exact: the gaps are delta + (2 pi - z delta) D, D ~ Dirichlet(1, .., 1), and
    P(D_1 >= a_1, .., D_j >= a_j) = (1 - j a)_+^{z-1} for uniform spacings, so
    inclusion-exclusion over the gaps that reach pi gives the module's formula.

    Parameters
    ----------
    z : int
    exclusion : float
        delta, with z delta < 2 pi.

    Returns
    -------
    float
    """
    free = TWO_PI - z * exclusion
    if free <= 0:
        return 0.0
    a = (math.pi - exclusion) / free
    if a >= 1.0:
        return 1.0
    miss = sum((-1) ** (j + 1) * math.comb(z, j) * max(0.0, 1.0 - j * a) ** (z - 1) for j in range(1, z + 1))
    return float(1.0 - miss)


def _steric_batch(m: int, z: int, fabric: ZFabric, rng: np.random.Generator) -> np.ndarray:
    """m draws with the exclusion and stability, before the anisotropy, sorted in [0, 2 pi)."""
    delta = fabric.exclusion
    gaps = delta + (TWO_PI - z * delta) * rng.dirichlet(np.ones(z), size=m)
    gaps = gaps[gaps.max(axis=1) < math.pi]
    start = rng.random((gaps.shape[0], 1)) * TWO_PI
    theta = start + np.concatenate([np.zeros((gaps.shape[0], 1)), np.cumsum(gaps[:, :-1], axis=1)], axis=1)
    return np.sort(np.mod(theta, TWO_PI), axis=1)


def _anisotropy_keep(theta: np.ndarray, fabric: ZFabric, rng: np.random.Generator) -> np.ndarray:
    if fabric.kind == "isotropic" or fabric.epsilon == 0.0:
        return np.ones(theta.shape[0], dtype=bool)
    # one uniform per grain against the product of the per-angle densities (each <= 1 + eps)
    ratio = np.prod((1.0 + fabric.epsilon * np.cos(2.0 * (theta - fabric.phi))) / (1.0 + fabric.epsilon), axis=1)
    return rng.random(theta.shape[0]) < ratio


def sample_angles(fabric: ZFabric, z: int, n: int, rng: np.random.Generator,
                  return_acceptance: bool = False, min_acceptance: float = MIN_ACCEPTANCE):
    """Draw ``n`` grains' z contact angles.

    Parameters
    ----------
    fabric : ZFabric
    z : int
        3..6.
    n : int
        Grains (>= 0).
    rng : numpy.random.Generator
    return_acceptance : bool
        Also return the measured acceptance of the rejection steps.
    min_acceptance : float
        Refuse the fabric when the measured acceptance of the anisotropy falls below this
        (measured on the first :data:`PILOT_DRAWS` draws).

    Returns
    -------
    theta : ndarray, shape (n, z)
        Sorted within rows, in [0, 2 pi).
    acceptance : dict, only if ``return_acceptance``
        ``stability`` (exact, :func:`stability_acceptance`), ``anisotropy`` (measured: kept
        over stable draws) and ``overall`` (measured: kept over Dirichlet draws).

    Raises
    ------
    FabricError
        The fabric makes this z impossible, degenerate, or too improbable (before any long draw).
    """
    if n < 0:
        raise ValueError(f"number of grains must be >= 0, got {n}")
    acc_stab = fabric.check(z)
    anisotropic = fabric.kind == "anisotropic" and fabric.epsilon > 0
    out, have, drawn, stable_drawn = [], 0, 0, 0
    acc_est = acc_stab
    while have < n:
        m = int(1.1 * (n - have) / acc_est) + 64
        if anisotropic and drawn == 0:
            m = max(m, PILOT_DRAWS)  # enough draws to measure the acceptance before trusting it
        m = min(m, MAX_BATCH)
        th = _steric_batch(m, z, fabric, rng)
        keep = _anisotropy_keep(th, fabric, rng)
        drawn += m
        stable_drawn += th.shape[0]
        out.append(th[keep])
        have += int(keep.sum())
        if have / drawn < min_acceptance:
            raise FabricError(f"fabric {fabric.to_dict()} at z = {z}: measured acceptance {have / drawn:.3g} "
                              f"({have} of {drawn} draws) is below {min_acceptance}; refused (the anisotropy "
                              "is too strong for this many contacts)")
        acc_est = have / drawn
    theta = np.concatenate(out)[:n] if out else np.empty((0, z))
    if not return_acceptance:
        return theta
    return theta, {"stability": acc_stab, "anisotropy": have / max(stable_drawn, 1),
                   "overall": have / max(drawn, 1)}


def sample_mix(fabric: ZFabric, coordination: Coordination, n: int, rng: np.random.Generator) -> dict[int, np.ndarray]:
    """Angles of ``n`` grains with the coordination distribution's counts (:meth:`Coordination.counts`).

    Every z is checked before any is drawn.

    Returns
    -------
    dict of z -> ndarray, shape (n_z, z)
    """
    for z in coordination.zs:
        fabric.check(z)
    return {z: fabric.draw(z, m, rng) for z, m in coordination.counts(n).items() if m > 0}


class EmpiricalZFabric:
    """The grains of a packing as a fabric: each drawn grain is a packing grain's z angles.

    Grains are drawn with replacement from the bank of each z, then turned by a uniform rotation
    (``rotate=True``: the packing's geometry with its orientation forgotten, an isotropic fabric)
    or, with ``rotate=False``, by the reflections x -> -x and y -> -y, each with probability 1/2
    (the symmetry a packing under axis-aligned stress keeps), so a finite packing gives as many
    grains as a solve needs.  Grains that cannot stand (a gap of pi or more) are dropped when
    the bank is made (:attr:`dropped`).

    Parameters
    ----------
    angles : mapping of z -> ndarray, shape (m_z, z)
        Each grain's contact angles (radians), z in 3..6.
    rotate : bool
    name : str
    """

    def __init__(self, angles: Mapping[int, np.ndarray], rotate: bool = True, name: str = "empirical") -> None:
        from .cone import gap_margin, GAP_TOL

        self.name, self.rotate = name, bool(rotate)
        self.angles: dict[int, np.ndarray] = {}
        self.dropped: dict[int, int] = {}
        for z, th in sorted(angles.items()):
            z = int(z)
            th = np.sort(np.mod(np.asarray(th, float).reshape(-1, z), TWO_PI), axis=1)
            if not Z_MIN <= z <= Z_MAX or th.shape[0] == 0:
                continue
            ok = gap_margin(th) > GAP_TOL
            self.angles[z], self.dropped[z] = th[ok], int((~ok).sum())
        if not self.angles:
            raise FabricError(f"empirical fabric {name!r}: no grains with 3..6 contacts")

    @classmethod
    def from_contacts(cls, contacts, rotate: bool = True, name: str = "empirical") -> "EmpiricalZFabric":
        """From a packing's contacts (an object with ``grain_angles(z)``, as ``edwards_full.contacts.Contacts``)."""
        return cls({z: contacts.grain_angles(z) for z in range(Z_MIN, Z_MAX + 1)}, rotate, name)

    def coordination(self) -> Coordination:
        """The bank's P(z) over z = 3..6 (grains with other z are not in the bank)."""
        total = sum(len(a) for a in self.angles.values())
        return Coordination({z: len(a) / total for z, a in self.angles.items() if len(a)})

    def check(self, z: int) -> float:
        if int(z) not in self.angles or len(self.angles[int(z)]) == 0:
            raise FabricError(f"empirical fabric {self.name!r} has no grains with z = {z} (it has "
                              f"{ {k: len(v) for k, v in self.angles.items()} })")
        return 1.0

    def draw(self, z: int, n: int, rng: np.random.Generator) -> np.ndarray:
        self.check(z)
        bank = self.angles[int(z)]
        th = bank[rng.integers(0, bank.shape[0], n)]
        if self.rotate:
            th = th + rng.random((n, 1)) * TWO_PI
        else:
            flip_x = rng.random((n, 1)) < 0.5  # x -> -x: theta -> pi - theta
            flip_y = rng.random((n, 1)) < 0.5  # y -> -y: theta -> -theta
            th = np.where(flip_x, np.pi - th, th)
            th = np.where(flip_y, -th, th)
        return np.sort(np.mod(th, TWO_PI), axis=1)


def register_empirical_fabric(fabric: EmpiricalZFabric) -> str:
    """Make ``fabric`` a fabric kind (named ``fabric.name``) that scenes can use; returns the name.

    Its four-contact draw (the methods ``full``, ``msa-*``) takes the bank's z = 4 grains; its
    z-law (``full-z``) every z.  The kind's symmetry: the 1-D model under isotropic stress when
    the grains are rotated, otherwise the reflect level.
    """
    from .fabric import FABRIC_KINDS, FabricKind, _no_cos2

    def symmetry(f, iso_stress: bool) -> str:
        return "isotropic" if (fabric.rotate and iso_stress) else "reflect"

    FABRIC_KINDS.register(FabricKind(
        fabric.name, f"the grains of a packing ({ {z: len(a) for z, a in fabric.angles.items()} } grains by z), "
        + ("uniformly rotated" if fabric.rotate else "randomly reflected"),
        draw=lambda f, n, rng: fabric.draw(4, n, rng), symmetry=symmetry, quartered=lambda f: False,
        density=lambda f, theta: np.ones_like(np.asarray(theta, float)), validate=_no_cos2,
        forced={"quartered": False}, z_fabric=lambda f: fabric))
    return fabric.name
