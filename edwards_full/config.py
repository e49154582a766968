"""Solver settings: one frozen, validated configuration per solve."""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, fields
from typing import Any, Callable

from .errors import ConfigError
from .scene import SYMMETRY_LEVELS

#: the registries whose names the settings take, by the module that holds them (imported when first
#: needed: the settings do not depend on the numerics)
_REGISTRIES = {"METHODS": ("solver", "METHODS"), "PROPOSALS": ("proposals", "PROPOSALS"),
               "START_LAWS": ("start", "START_LAWS")}


def __getattr__(name: str):
    if name in _REGISTRIES:  # config.METHODS, config.PROPOSALS, config.START_LAWS: the live registries
        import importlib

        module, attr = _REGISTRIES[name]
        return getattr(importlib.import_module(f"{__package__}.{module}"), attr)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

__all__ = ["SolverConfig", "GridSpec", "ConfigError", "METHODS", "START_LAWS", "PROPOSALS", "CONSTRAINTS", "Constraint",
           "check_seed", "MAX_SEED", "MAX_BANDWIDTH_FACTOR"]

#: the largest root seed: files store it as a signed 64-bit integer attribute (NetCDF has no larger
#: integer type), so a larger one is refused before any work rather than lost after it
MAX_SEED = 2 ** 63 - 1

#: the largest bandwidth factor: 100 times the Kish-Scott bandwidth already smooths any law on the grid
#: flat, and the smoothing's cost grows with the kernel's width
MAX_BANDWIDTH_FACTOR = 100.0


def check_seed(seed, name: str = "seed") -> int:
    """``seed`` as an int in [0, :data:`MAX_SEED`], or :class:`ConfigError` naming ``name``."""
    import numpy as np

    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ConfigError(f"{name} must be an integer, got {seed!r}")
    if not 0 <= int(seed) <= MAX_SEED:
        raise ConfigError(f"{name} must lie in [0, 2^63 - 1] (files store it as a 64-bit integer), got {seed}")
    return int(seed)



@dataclass(frozen=True)
class GridSpec:
    """Grid of the density estimate.

    Attributes
    ----------
    x_max : float
        Largest x = F / <F> on the grid; beyond it the tail continuation applies.
    n_x : int
        Bins in x.
    n_theta : int
        Bins of the reduced angle (ignored for the isotropic 1-D model).
    tail_count : float
        Effective number of samples that must lie beyond a point for the
        smoothed estimate to be trusted there; the tail starts where fewer do.
    boundary : {"linear", "reflect"}
        Treatment of F = 0.  ``reflect``: the reflection estimator, whose
        bias at the boundary is O(h) when P'(0) != 0 (P_f rises from P_f(0));
        ``linear`` (default): the local-linear boundary kernel within 4 h of
        0 (bias O(h^2)), reflection elsewhere.  The recursion amplifies a
        bias in P(0) several times, so this matters (docs/DESIGN.md).
    """

    x_max: float = 16.0
    n_x: int = 640
    n_theta: int = 32
    tail_count: float = 200.0
    boundary: str = "linear"

    def __post_init__(self) -> None:
        if self.x_max <= 0 or self.n_x < 8 or self.n_theta < 1 or self.tail_count <= 0:
            raise ValueError(f"bad density grid {self}")
        if self.boundary not in ("linear", "reflect"):
            raise ValueError(f"unknown boundary treatment {self.boundary!r}; choose linear or reflect")


# -- declarative constraints (scikit-learn's parameter constraints, here with their messages) --------
@dataclass(frozen=True)
class Constraint:
    """``holds(config)`` or :class:`ConfigError` with ``message(config)``."""

    holds: Callable[["SolverConfig"], bool]
    message: Callable[["SolverConfig"], str]

    def check(self, config: "SolverConfig") -> None:
        if not self.holds(config):
            raise ConfigError(self.message(config))


def one_of(name: str, registry: str, what: str | None = None) -> Constraint:
    """``name`` is one of the names of ``registry`` (a key of :data:`_REGISTRIES`, looked up when checked)."""
    what = what or name.replace("_", " ")

    def choices():
        return __getattr__(registry)

    return Constraint(lambda c: getattr(c, name) in choices(),
                      lambda c: f"unknown {what} {getattr(c, name)!r}; choose one of {', '.join(choices())}")


def integer(name: str) -> Constraint:
    return Constraint(lambda c: isinstance(getattr(c, name), int) and not isinstance(getattr(c, name), bool),
                      lambda c: f"{name} must be an integer, got {getattr(c, name)!r}")


def boolean(name: str) -> Constraint:
    return Constraint(lambda c: isinstance(getattr(c, name), bool),
                      lambda c: f"{name} must be True or False, got {getattr(c, name)!r}")


def rule(holds: Callable[["SolverConfig"], bool], message: Callable[["SolverConfig"], str] | str) -> Constraint:
    return Constraint(holds, message if callable(message) else (lambda c: message))


_INTEGERS = ("n_grains", "k", "pool_factor", "bank_factor", "max_iter", "min_iter", "lag", "n_stable", "n_avg",
             "burn_in_k")

#: every constraint on a :class:`SolverConfig`, checked in this order on construction.  Rules that
#: tie a setting to a method or a scene are the method's (:attr:`edwards_full.solver.Solver.rules`).
CONSTRAINTS: tuple[Constraint, ...] = (
    one_of("method", "METHODS"),
    *(integer(name) for name in _INTEGERS),
    rule(lambda c: c.n_grains >= 1, lambda c: f"number of grains must be >= 1, got {c.n_grains}"),
    rule(lambda c: c.k >= 1, lambda c: f"candidates per grain k must be >= 1, got {c.k}"),
    one_of("proposal", "PROPOSALS"),
    rule(lambda c: c.weights in ("jackknife", "plain"),
         lambda c: f"unknown weights {c.weights!r}; choose jackknife or plain"),
    rule(lambda c: 0 < c.tail_safety <= 1.5, lambda c: f"tail_safety must lie in (0, 1.5], got {c.tail_safety}"),
    rule(lambda c: c.pool_factor >= 1 and c.bank_factor >= 1, "pool_factor and bank_factor must be >= 1"),
    rule(lambda c: c.stress_control in ("auto", "rescale", "tilt"),
         lambda c: f"unknown stress control {c.stress_control!r}; choose auto, rescale or tilt"),
    rule(lambda c: c.tilt_form in ("semidefinite", "antisymmetric"),
         lambda c: f"unknown tilt form {c.tilt_form!r}; choose semidefinite or antisymmetric"),
    rule(lambda c: c.model == "auto" or c.model in SYMMETRY_LEVELS,
         lambda c: f"unknown model {c.model!r}; choose auto or one of {', '.join(SYMMETRY_LEVELS)}"),
    rule(lambda c: 0 < c.bandwidth_factor <= MAX_BANDWIDTH_FACTOR,
         lambda c: f"bandwidth factor must lie in (0, {MAX_BANDWIDTH_FACTOR:g}], got {c.bandwidth_factor}"),
    rule(lambda c: c.density_path in ("binned", "exact"), lambda c: f"unknown density path {c.density_path!r}"),
    rule(lambda c: 0 < c.damping <= 1, lambda c: f"damping must lie in (0, 1], got {c.damping}"),
    rule(lambda c: c.burn_in_k == 0 or c.burn_in_k >= 2,
         lambda c: f"burn_in_k must be 0 (off) or >= 2 candidates, got {c.burn_in_k}"),
    rule(lambda c: isinstance(c.burn_in_grains, (int, float)) and not isinstance(c.burn_in_grains, bool)
         and 0 < c.burn_in_grains <= 1,
         lambda c: f"burn_in_grains must be a fraction in (0, 1] of the grains, got {c.burn_in_grains!r}"),
    boolean("stratify"),
    boolean("accelerate"),
    boolean("pool_streak"),
    one_of("start", "START_LAWS", "start law"),
    rule(lambda c: c.max_iter >= 1 and c.min_iter >= 1 and c.max_iter >= c.min_iter, "need 1 <= min_iter <= max_iter"),
    rule(lambda c: c.tol > 0, "tol must be positive"),
    rule(lambda c: c.lag >= 1 and c.n_stable >= 1 and c.n_avg >= 1, "lag, n_stable, n_avg must be >= 1"),
)


@dataclass(frozen=True)
class SolverConfig:
    """Settings of one solve.

    Parameters
    ----------
    method : {"full", "msa-1", "msa-2", "full-z"}
        The full transport solver (exact structure factor), the MSTE with
        the paper's sampling method 1 or 2, or the full solver on each grain's
        force cone (any coordination mix, :mod:`edwards_full.zfull`).
    n_grains : int
        Grains in the population (>= 1).
    k : int
        Candidate loads per grain per iteration (full solver); 32 by default: with
        jackknife weights and independent s its P_f is within the seed spread of k = 128
        at 250 000 grains (L1 0.0008 against 0.0012; studies/k_bias.py, data/accuracy.md).
    proposal : {"ray-gamma", "mixture", "gamma", "light-tail"}
        Proposal of the candidates' t (s is uniform on the grain's stable interval).  ``ray-gamma``: Gamma(2) along each candidate's ray,
        rate set from the current force tail times ``tail_safety`` (< 1 gives
        a heavier tail than the target); ``mixture``: the ray load
        u = t sum g from a Gamma law fitted to the last iteration's weighted u,
        mixed (15 %) with the ``ray-gamma`` law as a defensive heavy tail; ``gamma``: one Gamma law in t fitted
        to the last iteration's loads, widened by ``tail_safety``;
        ``light-tail``: a deliberately too-light tail (for the diagnostics).
    tail_safety : float
        In (0, 1]: how much heavier than the target's the proposal tail is.

    weights : {"jackknife", "plain"}
        Full solver: ``plain`` self-normalised weights within each grain
        (biased at order 1/k), or their ``jackknife`` correction (bias order
        1/k^2; the weights still sum to 1 per grain).
    pool_factor : int
        Attempted loads in the MSA pool per grain.
    bank_factor : int
        Fabric draws per grain in the paper protocol's bank of attempted angles.
    stress_control : {"auto", "rescale", "tilt"}
        ``rescale``: flat rescale to the target <t> (isotropic stress only);
        ``tilt``: Lagrange multipliers by exponential tilting; ``auto``:
        rescale for isotropic stress, tilt otherwise.
    tilt_form : {"semidefinite", "antisymmetric"}
        Full solver, anisotropic stress (the ratio by a tilt, the scale by a flat rescale):
        ``semidefinite`` (default) penalises only the load that must shrink,
        lambda = (0, l) for <w_x>/<w_y> above the untilted one; ``antisymmetric`` uses
        lambda = (-l, l), which grows along pairs of opposite contacts on the major axis:
        the force tail there falls iteration after iteration and the law has no fixed point
        (studies/anisotropic_stress.py).
    model : str
        ``auto`` (the scene's symmetry) or a symmetry level at least as large.
    grid : GridSpec
        Density grid.
    bandwidth_factor : float
        Multiplies the Kish-Scott bandwidth.
    density_path : {"binned", "exact"}
    damping : float
        In (0, 1]: weight of the new density estimate (1 = no damping).
    stratify : bool
        Candidates' s stratified on the stable interval (one per k-th of it) rather than
        independent uniform draws.  Off by default: the jackknife correction assumes
        independent candidates, and with stratified s it over-corrects, leaving a bias
        of order 1/k (P_f(0) 0.279 against 0.288 at k = 32; data/k_bias_stratified.md).
    accelerate : bool
        Aitken extrapolation during burn-in (solvers that support it: ``full``): when the
        residual contracts at a steady rate mu well above the noise floor, jump along the
        last step by mu / (1 - mu) (see :class:`edwards_full.fixedpoint.FixedPointDriver`).
    burn_in_k : int
        Full solver: candidates per grain during the burn-in, while the residual is far
        above the noise floor (0 or >= k: always ``k``, the default).  Only iterations at ``k``
        count towards convergence and pooling (see :class:`edwards_full.fixedpoint.FixedPointDriver`),
        so the fixed point is that of ``k``; the burn-in iterations cost about k / burn_in_k
        times less, but the last stage must then walk from burn_in_k's fixed point (its 1/k bias)
        to k's: measured slower than the burn-in on fewer grains at ``k`` (data/benchmark.md, issue 16).
    burn_in_grains : float
        Full solver and MSTE (exact protocol): fraction of the grains the burn-in runs on
        (1: all; default 1/8).  Below 1 the burn-in's first stage steps only the first
        ``burn_in_grains * n_grains`` grains (at least 4096, and no stage below 8192 grains;
        a random subset, the grains being independent draws) until its residuals pass the
        convergence bound against its own, higher noise floor, then all of them; as for
        ``burn_in_k``, only iterations on all grains at ``k`` count towards convergence and
        pooling, so the fixed point is the same (measured: data/benchmark.md, issue 16).
    start : {"exponential", "uniform", "half-normal"}
        Start law of the forces (a previous solution may be passed instead).
    max_iter, min_iter : int
    tol : float
        Residuals must be at most ``tol`` times the Monte Carlo noise floor.
    lag : int
        Also compare with the law ``lag`` iterations back (detects slow drift).
    n_stable : int
        Consecutive iterations that must pass.
    n_avg : int
        Iterations pooled after convergence.
    pool_streak : bool
        The ``n_stable`` iterations of the convergence streak count among the ``n_avg``
        pooled ones (they passed the convergence test: plain iterations at the fixed point),
        so only ``n_avg - n_stable`` more are run; False: ``n_avg`` after the streak.
    """

    method: str = "full"
    n_grains: int = 100_000
    k: int = 32
    proposal: str = "mixture"
    tail_safety: float = 0.6
    weights: str = "jackknife"
    pool_factor: int = 4
    bank_factor: int = 4
    stress_control: str = "auto"
    tilt_form: str = "semidefinite"
    model: str = "auto"
    grid: GridSpec = field(default_factory=GridSpec)
    bandwidth_factor: float = 1.0
    density_path: str = "binned"
    damping: float = 1.0
    accelerate: bool = True
    stratify: bool = False
    burn_in_k: int = 0
    burn_in_grains: float = 0.125
    start: str = "exponential"
    max_iter: int = 80
    min_iter: int = 6
    tol: float = 1.5
    lag: int = 4
    n_stable: int = 2
    n_avg: int = 4
    pool_streak: bool = False

    def __post_init__(self) -> None:
        for constraint in CONSTRAINTS:  # in order: the first that fails names the problem
            constraint.check(self)

    def replace(self, **changes: Any) -> "SolverConfig":
        from dataclasses import replace

        return replace(self, **changes)

    def to_json(self) -> str:
        d = asdict(self)
        return json.dumps(d, sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> "SolverConfig":
        d = json.loads(text)
        d["grid"] = GridSpec(**d.get("grid", {}))
        known = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in known})
