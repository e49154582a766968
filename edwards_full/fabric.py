"""Fabric kinds: the joint law P_4theta of a grain's four contact angles, one registry entry each.

A kind (:class:`FabricKind`, in :data:`FABRIC_KINDS`) says everything the package needs of a
fabric: its rules on the :class:`~edwards_full.scene.Fabric` fields, whether contact j stays in
quadrant j, the symmetry it leaves a scene (hence how much of P(F | theta) a solver models), the
density of one contact angle, and how to draw grains.  A new kind is one entry::

    FABRIC_KINDS.register(FabricKind("mine", "what it is", draw=..., symmetry=..., ...))

Every sampler takes the one :class:`numpy.random.Generator` of the run and returns angles of
shape ``(n, 4)`` in [0, 2 pi), ordered counter-clockwise (for quartered fabrics contact j lies
in quadrant j, j = 0..3).

The built-in kinds: ``quartered`` (the paper's quartered isotropy: contact j uniform in quadrant
j, with steric exclusion), ``isotropic`` (four angles around the circle, rotated uniformly, not
quartered) and ``anisotropic`` (the density 1 + epsilon cos 2(theta - phi) per angle before
exclusion, quartered unless ``quartered=False``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Iterator, Mapping

import numpy as np

from .errors import SceneError

if TYPE_CHECKING:  # pragma: no cover
    from .scene import Fabric

__all__ = ["sample_fabric", "steric_ok", "angle_density", "FabricKind", "FABRIC_KINDS", "positively_spanning",
           "MIN_ACCEPTANCE"]

TWO_PI = 2.0 * np.pi


# -- the pieces kinds are made of ----------------------------------------------------------------------
def steric_ok(theta: np.ndarray, exclusion: float) -> np.ndarray:
    """Whether cyclically adjacent contacts are at least ``exclusion`` apart.

    Parameters
    ----------
    theta : ndarray, shape (n, 4)
        Angles sorted counter-clockwise within each row, in [0, 2 pi).
    exclusion : float

    Returns
    -------
    ndarray of bool, shape (n,)
    """
    from . import kernels

    return kernels.steric_mask(theta, exclusion)


def cos2_density(fabric: "Fabric", theta: np.ndarray) -> np.ndarray:
    """1 + epsilon cos 2(theta - phi): the one place this density is written (unnormalised)."""
    return 1.0 + fabric.epsilon * np.cos(2.0 * (theta - fabric.phi))


def _anisotropy_accept(theta: np.ndarray, fabric: "Fabric", rng: np.random.Generator) -> np.ndarray:
    """Rejection step for the fabric's angle density, applied per angle (none where it is flat)."""
    if fabric.epsilon == 0.0:
        return np.ones(theta.shape[0], dtype=bool)
    density = angle_density(fabric, theta) / (1.0 + fabric.epsilon)
    return np.all(rng.random(theta.shape) < density, axis=1)


def _quartered_batch(m: int, fabric: "Fabric", rng: np.random.Generator) -> np.ndarray:
    from . import kernels

    if fabric.epsilon == 0.0:  # no angle density to accept by: the exclusion alone
        return kernels.quartered_angles(rng.random((m, 4)), fabric.exclusion)
    theta = np.arange(4) * (np.pi / 2) + rng.random((m, 4)) * (np.pi / 2)
    keep = steric_ok(theta, fabric.exclusion) & _anisotropy_accept(theta, fabric, rng)
    return theta[keep]


def _circle_batch(m: int, fabric: "Fabric", rng: np.random.Generator) -> np.ndarray:
    # Uniform points on the circle conditioned on all gaps >= delta have gaps
    # delta + (2 pi - 4 delta) * Dirichlet(1, 1, 1, 1): exact, no rejection.
    # A gap of pi or more leaves all four contacts in a half-plane: the forces cannot balance (no
    # load is carried; where the empty half-plane is a hemisphere of the load map, the map is
    # singular).  Such angle sets are no grain of a static packing and are rejected: possible only
    # for an exclusion below pi/3 (three gaps of at least delta leave at most 2 pi - 3 delta).
    delta = fabric.exclusion
    gaps = delta + (TWO_PI - 4 * delta) * rng.dirichlet(np.ones(4), size=m)
    start = rng.random((m, 1)) * TWO_PI
    theta = np.mod(start + np.concatenate([np.zeros((m, 1)), np.cumsum(gaps[:, :3], axis=1)], axis=1), TWO_PI)
    theta = np.sort(theta, axis=1)
    return theta[_anisotropy_accept(theta, fabric, rng) & positively_spanning(theta)]


def positively_spanning(theta: np.ndarray) -> np.ndarray:
    """Whether no gap between cyclically neighbouring contacts reaches pi (the contacts do not all lie
    in one closed half-plane: the mechanical stability of a frictionless grain), shape (n,).

    Parameters
    ----------
    theta : ndarray, shape (n, 4)
        Angles sorted counter-clockwise within each row, in [0, 2 pi).
    """
    gaps = np.diff(theta, axis=1, append=theta[:, :1] + TWO_PI)
    return np.all(gaps < np.pi, axis=1)


# Acceptance of the quartered exclusion at pi/3 is about 0.33 (measured); the
# loop below stays correct for any other value, only the batch size changes.
_ACCEPTANCE_GUESS = 0.3


def _draw_quartered(fabric: "Fabric", n: int, rng: np.random.Generator) -> np.ndarray:
    """Quadrant j uniform per contact, kept where the exclusion (and the angle density) allow."""
    return _batches(n, lambda left: max(1024, int(1.3 * left / _ACCEPTANCE_GUESS)),
                    lambda m: _quartered_batch(m, fabric, rng), fabric)


def _draw_circle(fabric: "Fabric", n: int, rng: np.random.Generator) -> np.ndarray:
    """Four angles around the circle with the exclusion (exact gaps), kept where the angle density allows."""
    return _batches(n, lambda left: int(1.1 * left) + 64, lambda m: _circle_batch(m, fabric, rng), fabric)


#: the sampler refuses a fabric whose measured acceptance is below this (more than 10^4 draws per grain):
#: an exclusion near pi/2 leaves the quartered draws almost no room (acceptance ~ (pi/2 - delta)^4)
MIN_ACCEPTANCE = 1e-4
#: draws before a zero acceptance is trusted: 3 / draws bounds the acceptance (95 %) when none was kept
PILOT_DRAWS = 30_000


def _batches(n: int, size: Callable[[int], int], batch: Callable[[int], np.ndarray],
             fabric: "Fabric | None" = None) -> np.ndarray:
    """Draw batches until ``n`` grains are kept (oversampled by the acceptance so one or two suffice).

    Refuses (:class:`SceneError`) a fabric whose measured acceptance is below :data:`MIN_ACCEPTANCE`,
    after at least :data:`PILOT_DRAWS` draws, instead of drawing without end.
    """
    out, have, drawn = [], 0, 0
    while have < n:
        m = size(n - have)
        got = batch(m)
        out.append(got)
        have += got.shape[0]
        drawn += m
        if have < n and drawn >= PILOT_DRAWS and max(have, 3) / drawn < MIN_ACCEPTANCE:
            what = f"exclusion {fabric.exclusion:.6g} rad" if fabric is not None else "this fabric"
            raise SceneError(
                f"fabric {what}: the sampler kept {have:,d} of {drawn:,d} draws (acceptance below "
                f"{MIN_ACCEPTANCE:g}), {n:,d} grains would need more than {n / MIN_ACCEPTANCE:.3g} draws; "
                "an exclusion this close to pi/2 leaves four contacts no room: use a smaller one")
    return np.concatenate(out)[:n] if out else np.empty((0, 4))


# -- the registry ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class FabricKind:
    """Everything the package needs of one kind of fabric.

    Attributes
    ----------
    name, description : str
    draw : callable
        ``draw(fabric, n, rng) -> ndarray (n, 4)``: angles sorted counter-clockwise in [0, 2 pi).
    symmetry : callable
        ``symmetry(fabric, isotropic_stress) -> level``: the smallest model of P(F | theta) a scene
        with this fabric allows (a level of :data:`edwards_full.scene.SYMMETRY_LEVELS`).
    quartered : callable
        ``quartered(fabric) -> bool``: contact j stays in quadrant j (the paper protocol needs it).
    density : callable
        ``density(fabric, theta) -> ndarray``: density of one contact angle before exclusion
        (unnormalised; the output fabric's P_theta is checked against it).
    validate : callable
        ``validate(fabric)``: the kind's rules on the fields, raising SceneError.
    forced : mapping
        Field values the kind fixes whatever was passed.
    """

    name: str
    description: str
    draw: Callable[["Fabric", int, np.random.Generator], np.ndarray]
    symmetry: Callable[["Fabric", bool], str]
    quartered: Callable[["Fabric"], bool]
    density: Callable[["Fabric", np.ndarray], np.ndarray] = cos2_density
    validate: Callable[["Fabric"], None] = lambda fabric: None
    forced: Mapping[str, object] = None  # type: ignore[assignment]
    #: ``z_fabric(fabric) -> ZFabric``: the same law for grains of any z (a coordination mix);
    #: None for a four-contact construction (the quartered kinds)
    z_fabric: Callable[["Fabric"], object] | None = None


class FabricKinds(Mapping):
    """Kind name -> :class:`FabricKind`; iterates over the names."""

    def __init__(self, *kinds: FabricKind) -> None:
        self._kinds = {k.name: k for k in kinds}

    def register(self, kind: FabricKind) -> None:
        self._kinds[kind.name] = kind

    def unregister(self, name: str) -> None:
        del self._kinds[name]

    def __getitem__(self, name: str) -> FabricKind:
        return self._kinds[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._kinds)

    def __len__(self) -> int:
        return len(self._kinds)


def _no_cos2(fabric: "Fabric") -> None:
    if fabric.epsilon != 0.0 or fabric.phi != 0.0:
        raise SceneError(f"epsilon and phi apply only to an anisotropic fabric, not {fabric.kind!r}")


def _quartered_rules(fabric: "Fabric") -> None:
    _no_cos2(fabric)
    if not fabric.quartered:
        raise SceneError("a 'quartered' fabric cannot have quartered=False; use kind='isotropic'")


def _stress_splits(level_if_isotropic: str) -> Callable[["Fabric", bool], str]:
    """x and y equivalent only under isotropic stress; the reflections survive either way."""
    return lambda fabric, iso_stress: level_if_isotropic if iso_stress else "reflect"


def _anisotropic_symmetry(fabric: "Fabric", iso_stress: bool) -> str:
    if fabric.epsilon > 0:
        # 1 + eps cos 2(theta - phi) keeps both reflections only along the axes
        return "reflect" if math.isclose(math.sin(2 * fabric.phi), 0.0, abs_tol=1e-12) else "full"
    return "quarter-mirror" if iso_stress else "reflect"


def _z_fabric(kind: str, fabric: "Fabric"):
    """The z-contact law of a circle fabric (:class:`edwards_full.zfabric.ZFabric`)."""
    from .zfabric import ZFabric

    if kind == "isotropic":
        return ZFabric("isotropic", fabric.exclusion)
    return ZFabric("anisotropic", fabric.exclusion, fabric.epsilon, fabric.phi)


#: every fabric kind, by name: ``Fabric(kind=...)`` accepts exactly these
FABRIC_KINDS = FabricKinds(
    FabricKind("quartered", "contact j uniform in quadrant j, with steric exclusion (the paper's quartered isotropy)",
               draw=_draw_quartered, symmetry=_stress_splits("quarter-mirror"), quartered=lambda f: True,
               validate=_quartered_rules),
    FabricKind("isotropic", "four angles around the circle with the exclusion, rotated uniformly, not quartered",
               draw=_draw_circle, symmetry=_stress_splits("isotropic"), quartered=lambda f: False,
               validate=_no_cos2, forced={"quartered": False}, z_fabric=lambda f: _z_fabric("isotropic", f)),
    FabricKind("anisotropic", "density 1 + epsilon cos 2(theta - phi) per angle before exclusion, quartered "
               "unless quartered=False",
               draw=lambda f, n, rng: (_draw_quartered if f.quartered else _draw_circle)(f, n, rng),
               symmetry=_anisotropic_symmetry, quartered=lambda f: f.quartered,
               z_fabric=lambda f: _z_fabric("anisotropic", f)),
)


def angle_density(fabric: "Fabric", theta: np.ndarray) -> np.ndarray:
    """The fabric's density of one contact angle before exclusion (unnormalised), by its kind."""
    return FABRIC_KINDS[fabric.kind].density(fabric, theta)


def sample_fabric(fabric: "Fabric", n: int, rng: np.random.Generator) -> np.ndarray:
    """Draw ``n`` grains' contact angles from the scene's fabric.

    Parameters
    ----------
    fabric : Fabric
    n : int
        Number of grains (>= 0).
    rng : numpy.random.Generator

    Returns
    -------
    ndarray, shape (n, 4)
        Angles in [0, 2 pi), sorted counter-clockwise; for quartered fabrics
        column j lies in quadrant j.
    """
    if n < 0:
        raise ValueError(f"number of grains must be >= 0, got {n}")
    return FABRIC_KINDS[fabric.kind].draw(fabric, n, rng)
