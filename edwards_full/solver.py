"""The solver contract and the registry of methods.

The model/algorithm split of the package: a *method* (the full transport solver, the MSTE)
says how one iteration maps a law to grains and the next law; the *algorithm*
(:class:`~edwards_full.fixedpoint.FixedPointDriver`), the API (:func:`~edwards_full.api.solve`),
the files (:mod:`edwards_full.dataset`, :mod:`edwards_full.io`) and the sampler
(:mod:`edwards_full.sampling`) only call the methods of :class:`Solver` below: they never ask a
solver what it is (no ``isinstance``, ``hasattr`` or method-name branches outside the solver
modules).

A method is one subclass of :class:`Solver` plus one entry in :data:`METHODS`::

    METHODS.register("msa-3", "edwards_full.msa3:MSA3Solver")   # or the class itself

Its rules (:attr:`Solver.rules`) are checked, in order, by :meth:`Solver.check` before any
work, so a scene or setting the method cannot solve ends in one line (exit status 2 at the
command line), never in a traceback from inside an iteration.

The state a solver iterates on is its own (``FullState``: the law P(F | theta) and the
proposal's moments; ``MSAState``: the contact population); the contract asks of a state only
``lam`` (the Lagrange multipliers), ``to_checkpoint()`` and ``from_checkpoint(ds, lam)``.
"""
from __future__ import annotations

import importlib
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, ClassVar, Iterator, Mapping, Protocol

import numpy as np

from .errors import ConfigError, SceneError
from .fabric import sample_fabric
from .scene import Scene, Symmetry
from .statics import GrainStatics, solve_grains

if TYPE_CHECKING:  # pragma: no cover
    from .config import SolverConfig
    from .density import DensityEstimate
    from .population import GrainSample

__all__ = ["Solver", "Rule", "METHODS", "MethodRegistry", "solver_class", "solver_for", "check_method",
           "make_statics", "StoredLaw", "SolutionLaw", "stress_control", "mix_refusal"]


# -- declarative method rules ----------------------------------------------------------------------
@dataclass(frozen=True)
class Rule:
    """One rule a method puts on (scene, config), checked before any work.

    Attributes
    ----------
    holds : callable
        ``holds(scene, config) -> bool``.
    message : callable
        ``message(scene, config) -> str``: what is wrong and what to do, in one line.
    error : type
        Raised when the rule fails (:class:`SceneError` for a scene the method cannot solve,
        :class:`ConfigError` for a setting).
    """

    holds: Callable[[Scene, "SolverConfig"], bool]
    message: Callable[[Scene, "SolverConfig"], str]
    error: type = SceneError

    def check(self, scene: Scene, config: "SolverConfig") -> None:
        if not self.holds(scene, config):
            raise self.error(self.message(scene, config))


def stress_control(config: "SolverConfig", symmetry: Symmetry) -> str:
    """``config.stress_control`` resolved: ``auto`` is a flat rescale where x and y are equivalent.

    The flat rescale keeps only <t>; that suffices only when the model's symmetry maps x onto y
    (the isotropic and quarter-mirror levels), otherwise the ratio needs a tilt.
    """
    control = config.stress_control
    if control == "auto":
        control = "rescale" if symmetry.level in ("isotropic", "quarter-mirror") else "tilt"
    return control


#: shared by every method: a flat rescale cannot impose a stress ratio
RESCALE_NEEDS_ISOTROPIC_STRESS = Rule(
    lambda scene, cfg: cfg.stress_control != "rescale" or scene.stress.isotropic,
    lambda scene, cfg: "flat rescaling keeps only the scale; anisotropic stress needs stress_control='tilt'",
    ConfigError)


def mix_refusal(scene: Scene, config: "SolverConfig", candidate_loads: bool) -> str:
    """Why a four-contact method refuses a coordination mix, and what to use instead (one line)."""
    mix = {str(z): p for z, p in scene.coordination}
    if candidate_loads:
        return (f"method {config.method!r} draws loads on four-contact grains; the coordination mix {mix} is "
                "solved by method 'full-z' (candidates on each grain's force cone)")
    return (f"method {config.method!r} (the MSTE) cannot solve the coordination mix {mix}: its attempted-load "
            "construction draws a grain's loads and reads its forces off them, which the loads fix only for "
            "z = 4 (for z = 5, 6 they leave z - 4 directions free, for z = 3 they are constrained to one ray); "
            "use method 'full-z'")


# -- the law stored in a solution file --------------------------------------------------------------
class StoredLaw(Protocol):
    """What a solver needs of a stored law (a solution file's, or the sampler's :class:`Law`)."""

    density: "DensityEstimate"
    lam: tuple[float, float]
    t_mean: float
    t_var: float
    u_mean: float
    u_var: float


@dataclass(frozen=True)
class SolutionLaw:
    """The law a solution file stores: P(F | theta), the multipliers and the proposal's moments.

    Read by :func:`edwards_full.io.read_law`.  ``t_mean``, ``t_var``, ``u_mean``, ``u_var`` are
    NaN where the file does not hold them (the MSTE's files).
    """

    density: "DensityEstimate"
    lam: tuple[float, float]
    t_mean: float = float("nan")
    t_var: float = float("nan")
    u_mean: float = float("nan")
    u_var: float = float("nan")


# -- the contract ----------------------------------------------------------------------------------
#: fewest grains of a burn-in stage on a fraction of them (``SolverConfig.burn_in_grains``): below it
#: the noise floor (about 0.13 / sqrt(grains / 1000) in L1 at k = 32) says nothing of the law
MIN_BURN_IN_GRAINS = 4096


def burn_in_grains(n: int, fraction: float) -> int:
    """Grains of a burn-in on ``fraction`` of ``n``: at least :data:`MIN_BURN_IN_GRAINS`, and ``n`` (no
    stage) where that would be more than half of them."""
    m = max(MIN_BURN_IN_GRAINS, int(round(fraction * n)))
    return n if not 0 < fraction < 1 or 2 * m > n else m


class Solver(ABC):
    """One iteration of a transport recursion, and what the rest of the package may ask of it.

    Parameters
    ----------
    scene : Scene
    config : SolverConfig
    statics : GrainStatics
        The grains the solver iterates on (:meth:`draw_grains`).

    Attributes
    ----------
    scene, config, statics
    symmetry : Symmetry
        The model's symmetry (the scene's, or ``config.model``).
    control : {"rescale", "tilt"}
        The stress control in use.
    """

    #: rules on (scene, config), checked in order by :meth:`check` before any work
    rules: ClassVar[tuple[Rule, ...]] = (RESCALE_NEEDS_ISOTROPIC_STRESS,)
    #: the method weighs ``config.k`` candidate loads per grain (``k``, ``proposal``, ``weights``
    #: apply; the sampler's ``candidates`` sets k)
    candidate_loads: ClassVar[bool] = False
    #: :meth:`extrapolate` is implemented (the driver's Aitken jumps during burn-in)
    supports_extrapolation: ClassVar[bool] = False
    #: the state class (with ``to_checkpoint`` and ``from_checkpoint``)
    state_type: ClassVar[type]
    #: the method solves grains of any coordination (a scene with a mix); the others refuse a mix
    coordination_mix: ClassVar[bool] = False

    scene: Scene
    config: "SolverConfig"
    statics: GrainStatics
    symmetry: Symmetry
    control: str

    # -- before any work ----------------------------------------------------------------------------
    @classmethod
    def check(cls, scene: Scene, config: "SolverConfig") -> None:
        """Raise the first rule that (scene, config) breaks, naming it (SceneError / ConfigError)."""
        if scene.is_mixed and not cls.coordination_mix:
            raise SceneError(mix_refusal(scene, config, cls.candidate_loads))
        for rule in cls.rules:
            rule.check(scene, config)

    #: bytes per grain of the population beside the grains' statics (an MSTE grain: its contacts and the
    #: pool of attempted loads; the full solver's depends on k, :meth:`memory_estimate`)
    bytes_per_grain: ClassVar[float] = 2048.0

    @classmethod
    def memory_estimate(cls, scene: Scene, config: "SolverConfig") -> float:
        """Bytes a solve of ``config.n_grains`` grains needs at its peak (an estimate, before allocating).

        The fabric's draws (oversampled by the quartered exclusion's acceptance, about 1 / 0.23, four
        angles, the batch and its kept copy) and the grains' statics (theta, c, d, the interval: 112
        bytes), for the bank of the paper protocol too, plus :attr:`bytes_per_grain` per grain.
        """
        from .resources import BASE_MEMORY

        n = float(config.n_grains)
        bank = n * (config.bank_factor if scene.protocol == "paper" else 1)
        return BASE_MEMORY + bank * (4.4 * 32 * 2 + 112) + n * cls.grain_bytes(config)

    @classmethod
    def grain_bytes(cls, config: "SolverConfig") -> float:
        """Bytes per grain beyond its statics (default :attr:`bytes_per_grain`)."""
        return cls.bytes_per_grain

    @classmethod
    def check_resources(cls, scene: Scene, config: "SolverConfig") -> None:
        """Refuse a solve that cannot fit in this machine's memory (ResourceError, one line), or whose
        population is too small for the convergence test (ConfigError).  Not a rule: the sampler's chunks
        are solvers of any size, one grain included."""
        from .resources import check_memory

        if config.n_grains < 2:
            raise ConfigError(f"number of grains must be >= 2 for a solve (the convergence test compares the "
                              f"even and the odd grains), got {config.n_grains}")

        check_memory(cls.memory_estimate(scene, config), f"a {config.method} solve of {config.n_grains:,d} grains"
                     + (f" with k = {config.k}" if cls.candidate_loads else ""),
                     "use fewer grains" + (" or candidates" if cls.candidate_loads else ""))

    @classmethod
    def draw_grains(cls, scene: Scene, config: "SolverConfig", rng: np.random.Generator) -> GrainStatics:
        """The grains of a solve (:func:`make_statics`)."""
        return make_statics(scene, config, rng)

    @classmethod
    def build(cls, scene: Scene, config: "SolverConfig", rng_fabric: np.random.Generator) -> "Solver":
        """Check the rules, draw the grains from ``rng_fabric``, construct."""
        cls.check(scene, config)
        return cls(scene, config, cls.draw_grains(scene, config, rng_fabric))

    @classmethod
    def prepare_law(cls, law):
        """A stored law made ready for fresh grains (the sampler calls it once); default: as it is."""
        return law

    @abstractmethod
    def __init__(self, scene: Scene, config: "SolverConfig", statics: GrainStatics) -> None: ...

    # -- the iteration -------------------------------------------------------------------------------
    @abstractmethod
    def initial_state(self, start: "str | GrainSample | StoredLaw", rng: np.random.Generator):
        """Where the iteration begins: a start law's name, the grains of a solve, or a stored law."""

    @abstractmethod
    def law_state(self, law: StoredLaw, rng: np.random.Generator):
        """The state that *is* a stored law at its own multipliers (fresh grains of a fixed point)."""

    @abstractmethod
    def step(self, state, rng: np.random.Generator, *, estimate: bool = True,
             solve_lambda: bool = True) -> "tuple[Any, GrainSample, dict]":
        """One application of the map: ``(next state, grains, diagnostics)``.

        ``estimate=False``: the grains only (the next state is ``state``); ``solve_lambda=False``
        keeps ``state.lam`` instead of solving the multipliers on these grains.
        """

    @property
    def coarse_candidates(self) -> int:
        """Candidates per grain during a coarse burn-in; ``config.k`` where there is none."""
        return self.config.k

    def set_candidates(self, k: int) -> None:
        """Candidates per grain of the next :meth:`step` (set by the driver; ignored by default)."""

    @property
    def coarse_grains(self) -> int:
        """Grains stepped during the burn-in's first stage; all (``config.n_grains``) where there is none."""
        return self.config.n_grains

    def set_grains(self, n: int) -> None:
        """Step only the first ``n`` grains (set by the driver during a burn-in; ignored by default)."""

    def extrapolate(self, old, new, c: float):
        """Jump along the last step by ``c`` (see :attr:`supports_extrapolation`)."""
        raise NotImplementedError(f"{type(self).__name__} does not extrapolate")

    # -- what the files need ---------------------------------------------------------------------------
    def grain_factor_weights(self, state) -> np.ndarray | None:
        """Weights of :attr:`statics` in the grain factor Psi_bar and C_F (None: equal)."""
        return None

    @abstractmethod
    def density(self, state, sample: "GrainSample") -> "DensityEstimate":
        """The law P(F | theta) of a finished solve (the file's ``log_P_Ftheta``)."""

    def solution_attrs(self, state) -> dict[str, Any]:
        """Method-specific global attributes of the solution file (restart and sampler state)."""
        return {}

    def solver_state(self) -> dict[str, Any]:
        """What the solver itself carries from one step to the next beyond the state (JSON-able; a
        checkpoint keeps it so a resumed run is the uninterrupted one); default: nothing."""
        return {}

    def restore_solver_state(self, saved: dict[str, Any]) -> None:
        """Take back what :meth:`solver_state` returned."""
    def per_z_outputs(self, sample) -> "dict | None":
        """Per coordination number: ``coordination`` (z -> P(z)), ``mean_force`` (z -> <F>_z / <F>),
        ``ess`` (z -> mean per-grain ESS fraction) of the pooled grains; None (the default) for a
        four-contact method (its files hold no ``Coordination`` group)."""
        return None

    def state_from_checkpoint(self, ds, lam: np.ndarray):
        """The state a checkpoint holds (the state class's codec)."""
        return self.state_type.from_checkpoint(ds, lam)


# -- the registry ------------------------------------------------------------------------------------
class MethodRegistry(Mapping):
    """Method name -> :class:`Solver` subclass, resolved on first use.

    Entries are classes or ``"module:Class"`` strings (imported when first asked for, so the
    registry can name every method without importing the solvers).  Iterates over the names.
    """

    def __init__(self, entries: dict[str, "type[Solver] | str"]) -> None:
        self._entries = dict(entries)

    def register(self, name: str, solver: "type[Solver] | str") -> None:
        """Add (or replace) method ``name``."""
        self._entries[name] = solver

    def unregister(self, name: str) -> None:
        del self._entries[name]

    def __getitem__(self, name: str) -> "type[Solver]":
        entry = self._entries[name]
        if isinstance(entry, str):
            module, _, attr = entry.partition(":")
            entry = getattr(importlib.import_module(module), attr)
            self._entries[name] = entry
        return entry

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def __repr__(self) -> str:
        return f"MethodRegistry({', '.join(self._entries)})"


#: every method, by name: ``SolverConfig(method=...)`` accepts exactly these
METHODS = MethodRegistry({
    "full": "edwards_full.full:FullSolver",
    "msa-1": "edwards_full.msa:MSASolver",
    "msa-2": "edwards_full.msa:MSASolver",
    "full-z": "edwards_full.zfull:ZFullSolver",
})


def solver_class(method: str) -> "type[Solver]":
    """The class of ``method``; ConfigError naming the choices for an unknown one."""
    if method not in METHODS:
        raise ConfigError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
    return METHODS[method]


def check_method(scene: Scene, config: "SolverConfig") -> None:
    """Every rule of ``config.method`` on this scene and config, and its memory (SceneError / ConfigError /
    ResourceError, one line)."""
    cls = solver_class(config.method)
    cls.check(scene, config)
    cls.check_resources(scene, config)


def solver_for(scene: Scene, config: "SolverConfig", rng_fabric: np.random.Generator) -> Solver:
    """Build the solver of ``config.method`` on freshly drawn grains (rules checked first)."""
    return solver_class(config.method).build(scene, config, rng_fabric)


def make_statics(scene: Scene, config: "SolverConfig", rng: np.random.Generator) -> GrainStatics:
    """The grains of an exact-protocol solve, or the attempted-angle bank of a paper-protocol one."""
    n = config.n_grains * (config.bank_factor if scene.protocol == "paper" else 1)
    return solve_grains(sample_fabric(scene.fabric, n, rng))
