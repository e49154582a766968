"""The scene: everything that defines one ensemble, and nothing else.

A :class:`Scene` is small, frozen, validated on construction and serialisable
to JSON (it is written into every solution file).  Its :meth:`Scene.symmetry`
says how much of the contact-force law a solver must model.
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from typing import Any, Literal, Mapping

from .errors import SceneError
from .fabric import FABRIC_KINDS

__all__ = ["Fabric", "Stress", "Scene", "Symmetry", "SceneError", "SYMMETRY_LEVELS"]

Protocol = Literal["exact", "paper"]


#: the longest scene text read (a scene is a few hundred characters)
MAX_SCENE_CHARS = 1 << 20
#: the coordination of every scene before the mix: four contacts per grain
FOUR_CONTACTS: tuple[tuple[int, float], ...] = ((4, 1.0),)


def _coordination_pairs(value: Any) -> tuple[tuple[int, float], ...]:
    """A coordination distribution (mapping z -> p, ``Coordination`` or pairs) as sorted (z, p) pairs.

    Validated by :class:`edwards_full.zfabric.Coordination` (z in 3..6, p >= 0 summing to 1); a
    tuple keeps the frozen scene hashable.
    """
    from .zfabric import Coordination, FabricError

    if value == FOUR_CONTACTS:
        return FOUR_CONTACTS
    if isinstance(value, Coordination):
        value = value.probabilities
    elif isinstance(value, (tuple, list)):
        try:
            value = dict(value)
        except (TypeError, ValueError):
            raise SceneError(f"coordination must map z to a probability, got {value!r}") from None
    try:
        law = Coordination(value)
    except FabricError as err:
        raise SceneError(f"bad coordination: {err}") from None
    return tuple((int(z), float(p)) for z, p in law.probabilities.items())


def _check_mix(scene: "Scene") -> None:
    """A coordination mix needs a z-contact fabric kind, and every z possible at its exclusion."""
    from .zfabric import FabricError

    kind = FABRIC_KINDS[scene.fabric.kind] if isinstance(scene.fabric, Fabric) else None
    if kind is None or kind.z_fabric is None or scene.fabric.is_quartered:
        raise SceneError(f"coordination {dict(scene.coordination)}: a {scene.fabric.kind!r} fabric keeps contact j "
                         "in quadrant j, a four-contact construction; a mix needs kind 'isotropic' or 'anisotropic' "
                         "with quartered=False")
    zf = kind.z_fabric(scene.fabric)
    for z, _ in scene.coordination:
        try:
            zf.check(z)
        except FabricError as err:
            raise SceneError(f"coordination {dict(scene.coordination)}: {err}") from None


# Symmetry levels, from the smallest model to the largest.  Each level names
# the domain of the reduced contact angle on which P(F | theta) is modelled.
SYMMETRY_LEVELS = ("isotropic", "quarter-mirror", "reflect", "full")


def _choices(names) -> str:
    names = list(names)
    return ", ".join(names[:-1]) + " or " + names[-1] if len(names) > 1 else names[0]


@dataclass(frozen=True)
class Symmetry:
    """How much of P_Ftheta a scene needs.

    Attributes
    ----------
    level : str
        ``"isotropic"``: P(F | theta) = P(F), a 1-D law;
        ``"quarter-mirror"``: theta folded to one quadrant and mirrored at pi/4,
        reduced angle in [0, pi/4];
        ``"reflect"``: theta folded by the reflections x -> -x and y -> -y,
        reduced angle in [0, pi/2];
        ``"full"``: theta on the whole circle [0, 2 pi).
    """

    level: str

    def __post_init__(self) -> None:
        if self.level not in SYMMETRY_LEVELS:
            raise SceneError(f"unknown symmetry level {self.level!r}; choose one of {SYMMETRY_LEVELS}")

    @property
    def period(self) -> float:
        """Length of the reduced-angle domain (radians); 0 for the 1-D model."""
        return {"isotropic": 0.0, "quarter-mirror": math.pi / 4, "reflect": math.pi / 2,
                "full": 2 * math.pi}[self.level]

    @property
    def periodic(self) -> bool:
        """True where the reduced angle wraps (the full circle); else it reflects at both ends."""
        return self.level == "full"

    @property
    def reflection_symmetric(self) -> bool:
        """True if the scene is invariant under x -> -x and y -> -y."""
        return self.level != "full"

    def reduce(self, theta):
        """Map contact angles to the reduced angle of this level.

        Parameters
        ----------
        theta : array_like, any shape
            Contact angles in radians.

        Returns
        -------
        ndarray, same shape
            Reduced angle (zeros for the isotropic level).
        """
        import numpy as np

        theta = np.asarray(theta, dtype=float)
        if self.level == "isotropic":
            return np.zeros_like(theta)
        if self.level == "full":
            return np.mod(theta, 2 * np.pi)
        from . import kernels  # the fold to the angle to the x axis (and about pi/4), numpy or compiled

        return kernels.reduce_angles(theta, self.level)

    def at_least(self, other: str) -> bool:
        """True if this level models at least as much as ``other``."""
        return SYMMETRY_LEVELS.index(self.level) >= SYMMETRY_LEVELS.index(other)


@dataclass(frozen=True)
class Fabric:
    """The joint law P_4theta of a grain's four contact angles.

    Parameters
    ----------
    kind : str
        A name of :data:`edwards_full.fabric.FABRIC_KINDS` (which holds what each kind means):
        ``quartered``: contact j uniform in quadrant j (the paper's quartered
        isotropy); ``isotropic``: four angles around the circle, rotated
        uniformly, not quartered; ``anisotropic``: density
        ``1 + epsilon cos 2(theta - phi)`` per angle before exclusion,
        quartered unless ``quartered=False``.
    exclusion : float
        Steric exclusion: cyclically adjacent contacts at least this far apart
        (radians).  pi/3 for equal disks.  Must lie in [0, pi/2).
    epsilon, phi : float
        Anisotropy amplitude in [0, 1) and direction (radians); only for
        ``anisotropic``.
    quartered : bool
        Whether an anisotropic fabric keeps contact j in quadrant j.
    """

    kind: str = "quartered"
    exclusion: float = math.pi / 3
    epsilon: float = 0.0
    phi: float = 0.0
    quartered: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.kind, str):
            raise SceneError(f"fabric kind must be a string, got {self.kind!r}")
        if not isinstance(self.quartered, bool):  # "yes" or 1 is not a bool: say so rather than guess
            raise SceneError(f"fabric quartered must be true or false, got {self.quartered!r}")
        if self.kind not in FABRIC_KINDS:
            raise SceneError(f"fabric kind {self.kind!r} is unknown; choose {_choices(FABRIC_KINDS)}")
        for name in ("exclusion", "epsilon", "phi"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise SceneError(f"fabric {name} must be a finite number, got {value!r}")
        if not 0.0 <= self.exclusion < math.pi / 2:
            raise SceneError(
                f"impossible fabric: exclusion {self.exclusion:.4g} rad must lie in [0, pi/2); four contacts "
                "cannot all be that far apart")
        if not 0.0 <= self.epsilon < 1.0:
            raise SceneError(f"fabric epsilon {self.epsilon!r} must lie in [0, 1) (a density cannot go negative)")
        kind = FABRIC_KINDS[self.kind]
        kind.validate(self)
        for name, value in (kind.forced or {}).items():  # e.g. an isotropic fabric is never quartered
            object.__setattr__(self, name, value)

    @property
    def is_quartered(self) -> bool:
        """Contact j stays in quadrant j (the paper protocol weights attempted angles per quadrant)."""
        return FABRIC_KINDS[self.kind].quartered(self)


@dataclass(frozen=True)
class Stress:
    """Target mean Cartesian loads per grain, <w_x> and <w_y> (force units)."""

    w_x: float = 0.5
    w_y: float = 0.5

    def __post_init__(self) -> None:
        for name in ("w_x", "w_y"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                    or value <= 0:
                raise SceneError(f"stress {name} must be a positive finite number, got {value!r}")

    @property
    def isotropic(self) -> bool:
        return math.isclose(self.w_x, self.w_y, rel_tol=1e-12)

    @property
    def mean_t(self) -> float:
        """Target <t> = <w_x> + <w_y>."""
        return self.w_x + self.w_y


@dataclass(frozen=True)
class Scene:
    """One ensemble: fabric, stress and fabric protocol.

    Parameters
    ----------
    fabric : Fabric
    stress : Stress
    protocol : {"exact", "paper"}
        ``exact`` (default): the loads of every grain are drawn from p(w | theta)
        so the output fabric equals the scene's; ``paper``: angles and loads are
        drawn together, unstable grains discarded, and attempted angles weighted
        so that the collapsed P_theta of the stable grains is flat (Sec. II.G).
    coordination : mapping of z -> probability, optional
        The coordination distribution P(z), z in 3..6 (e.g. ``{"3": 0.2, "4": 0.6, "5": 0.2}``);
        default ``{"4": 1}``, the paper's four contacts per grain (and then omitted from the
        scene's JSON, so four-contact files are unchanged).  A mix needs a fabric kind with
        z-contact grains (``isotropic``, or ``anisotropic`` with ``quartered=False``), every z
        possible at its exclusion, and the method ``full-z``.

    Examples
    --------
    >>> scene = Scene()
    >>> scene.symmetry().level
    'quarter-mirror'
    >>> Scene.from_json(scene.to_json()) == scene
    True
    """

    fabric: Fabric = field(default_factory=Fabric)
    stress: Stress = field(default_factory=Stress)
    protocol: Protocol = "exact"
    coordination: Any = FOUR_CONTACTS

    def __post_init__(self) -> None:
        object.__setattr__(self, "coordination", _coordination_pairs(self.coordination))
        if not isinstance(self.fabric, Fabric):
            raise SceneError("scene fabric must be a Fabric")
        if not isinstance(self.stress, Stress):
            raise SceneError("scene stress must be a Stress")
        if not isinstance(self.protocol, str) or self.protocol not in ("exact", "paper"):
            raise SceneError(f"fabric protocol {self.protocol!r} is unknown; choose exact or paper")
        if self.protocol == "paper" and not self.fabric.is_quartered:
            raise SceneError("the paper protocol weights attempted angles per quadrant; it needs a quartered fabric")
        if self.is_mixed:
            _check_mix(self)

    # -- coordination -----------------------------------------------------
    @property
    def is_mixed(self) -> bool:
        """True unless every grain has four contacts (the paper's scene, and every file before the mix)."""
        return self.coordination != FOUR_CONTACTS

    @property
    def coordination_law(self):
        """The coordination distribution as a :class:`~edwards_full.zfabric.Coordination`."""
        from .zfabric import Coordination

        return Coordination(dict(self.coordination))

    @property
    def mean_z(self) -> float:
        return float(sum(z * p for z, p in self.coordination))

    # -- symmetry ---------------------------------------------------------
    def symmetry(self) -> Symmetry:
        """The smallest model of P(F | theta) that this scene allows (the fabric kind says which)."""
        return Symmetry(FABRIC_KINDS[self.fabric.kind].symmetry(self.fabric, self.stress.isotropic))

    # -- serialisation ----------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        out = {"fabric": asdict(self.fabric), "stress": asdict(self.stress), "protocol": self.protocol}
        if self.is_mixed:  # omitted at {"4": 1}: the files and identity references of four-contact scenes
            out["coordination"] = {str(z): p for z, p in self.coordination}
        return out

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "Scene":
        if not isinstance(data, dict):
            raise SceneError("a scene must be a JSON object with fabric, stress and protocol")
        unknown = set(data) - {"fabric", "stress", "protocol", "coordination"}
        if unknown:
            raise SceneError(f"unknown scene field(s): {sorted(unknown)}")
        for part in ("fabric", "stress"):
            if not isinstance(data.get(part, {}), dict):
                raise SceneError(f"scene {part} must be a JSON object of its fields, got {data[part]!r}")
        try:
            fabric = Fabric(**data.get("fabric", {}))
            stress = Stress(**data.get("stress", {}))
        except TypeError as err:  # unknown keyword
            raise SceneError(f"bad scene field: {err}") from None
        return cls(fabric=fabric, stress=stress, protocol=data.get("protocol", "exact"),
                   coordination=data.get("coordination", FOUR_CONTACTS))

    @classmethod
    def from_json(cls, text: str) -> "Scene":
        if isinstance(text, (bytes, bytearray)):
            try:
                text = bytes(text).decode("utf-8")
            except UnicodeDecodeError as err:
                raise SceneError(f"scene is not UTF-8 text (a binary file?): {err}") from None
        if len(text) > MAX_SCENE_CHARS:
            raise SceneError(f"scene text is {len(text):,d} characters; a scene is a few hundred "
                             f"(at most {MAX_SCENE_CHARS:,d})")
        try:
            data = json.loads(text)
        except json.JSONDecodeError as err:
            raise SceneError(f"scene is not valid JSON: {err}") from None
        except RecursionError:
            raise SceneError("scene JSON is nested too deeply (a scene is two levels deep)") from None
        return cls.from_dict(data)

    def replace(self, **changes: Any) -> "Scene":
        """A copy with fields replaced (``protocol=``, ``fabric=``, ``stress=``)."""
        from dataclasses import replace

        return replace(self, **changes)
