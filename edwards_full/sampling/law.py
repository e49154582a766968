"""The law of a solution, and fresh grains of its ensemble (one application of the solver's map).

A solution file holds the fixed point of the transport map as its law P(F | theta)
(``log_P_Ftheta``) and its Lagrange multipliers.  :func:`law_from_dataset` reads it (with the
solution's scene and settings) into a picklable :class:`Law`, broadcast once to a cluster;
:func:`draw_chunk` draws fresh grains from it: a fabric draw, the statics, and one application of
the method's map at the law's own multipliers (:meth:`edwards_full.solver.Solver.law_state`,
``step(estimate=False)``), no further iteration.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np
import xarray as xr

from ..config import SolverConfig
from ..density import DensityEstimate
from ..errors import ConfigError, SamplingError, SceneError, StressTargetWarning
from ..population import GrainSample
from ..scene import Scene
from ..solver import METHODS, solver_class

__all__ = ["Law", "law_from_dataset", "draw_chunk"]


@dataclass(frozen=True)
class Law:
    """Everything a chunk needs from the solution (picklable; broadcast once to a cluster).

    Attributes
    ----------
    method : {"full", "msa-1", "msa-2"}
    scene : Scene
    config : SolverConfig
        The solution's configuration (``n_grains`` is replaced by the chunk size per chunk).
    density : DensityEstimate
        The stored P(F | theta) (the fixed point).
    lam : tuple of float
        Stored Lagrange multipliers (lambda_x, lambda_y).
    t_mean, t_var : float
        Proposal state of the full solver: the target <t> and <t>^2 / 4.
    t_norm : float
        <t> of t/<t> (the scene's target w_x + w_y).
    F_norm : float
        <F> of f = F/<F> (the solution's ``mean_F``).
    source : dict
        Attributes of the solution copied into the output (method, seed, n_grains, ...).
    u_mean, u_var : float
        Full solver with the ``mixture`` proposal: moments of the weighted ray load u = sum_beta F_beta
        that the proposal is fitted to: read from the file's attrs ``u_mean``, ``u_var``; for files
        written before those were stored, the method's :meth:`~edwards_full.solver.Solver.prepare_law`
        measures them once by a pilot application of the map (a fixed generator): a function of the
        solution only, the same for every chunk and worker.
        NaN (the proposal's ``ray-gamma`` fallback) for other proposals.
    """

    method: str
    scene: Scene
    config: SolverConfig
    density: DensityEstimate
    lam: tuple[float, float]
    t_mean: float
    t_var: float
    t_norm: float
    F_norm: float
    source: dict = field(default_factory=dict)
    u_mean: float = float("nan")
    u_var: float = float("nan")


def law_from_dataset(ds: xr.Dataset) -> Law:
    """The law of a solution dataset (as from :func:`edwards_full.io.read`).

    Raises
    ------
    SamplingError
        Not a solution, the paper protocol, or an unreadable scene / config / law.
    """
    from ..io import NotASolutionError, read_law

    if not isinstance(ds, xr.Dataset):
        raise SamplingError(f"expected a solution xarray.Dataset (edwards_full.io.read), got {type(ds).__name__}")
    missing = [a for a in ("method", "scene", "config", "mean_F", "lambda_x", "lambda_y") if a not in ds.attrs]
    if missing:
        raise SamplingError(f"not an edwards_full solution: missing attribute(s) {', '.join(missing)}")
    method = str(ds.attrs["method"])
    if method not in METHODS:
        raise SamplingError(f"unknown solution method {method!r}")
    try:
        scene = Scene.from_json(str(ds.attrs["scene"]))
        config = SolverConfig.from_json(str(ds.attrs["config"]))
    except (SceneError, ConfigError, ValueError, TypeError) as err:
        raise SamplingError(f"solution has an unreadable scene or config: {err}") from None
    if scene.protocol != "exact":
        raise SamplingError(
            f"the solution uses the {scene.protocol!r} fabric protocol, whose grains come from a bank of "
            "attempted angles re-weighted over the iterations (not stored in the file); sampling supports "
            "only the exact protocol: solve with --protocol exact")
    if config.method != method:
        raise SamplingError(f"solution attrs disagree: method {method!r} but config method {config.method!r}")
    try:
        stored = read_law(ds)
    except (NotASolutionError, KeyError, ValueError) as err:
        raise SamplingError(f"solution has no usable force law log_P_Ftheta: {err}") from None
    dens = stored.density
    if not np.all(np.isfinite(dens.log_cond)):
        raise SamplingError("solution's force law log_P_Ftheta has non-finite values")
    F_norm = float(ds.attrs["mean_F"])
    if not (math.isfinite(F_norm) and F_norm > 0):
        raise SamplingError(f"solution's mean_F = {F_norm!r} is not a positive number")
    t = float(scene.stress.mean_t)
    t_var = stored.t_var if math.isfinite(stored.t_var) else t * t / 4
    source = {k: ds.attrs[k] for k in ("method", "seed", "n_grains", "converged", "scene", "config", "k",
                                       "source", "status") if k in ds.attrs}
    for name in ("converged", "seed", "n_grains"):  # integers, as the solver wrote them
        v = source.get(name, 0)
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)) \
                or (name == "converged" and int(v) not in (0, 1)):
            raise SamplingError(f"solution attribute {name} must be an integer"
                                + (" 0 or 1" if name == "converged" else "") + f", got {v!r}")
        if name in source:
            source[name] = int(v)
    law = Law(method, scene, config, dens, stored.lam, t, t_var, t, F_norm, source, stored.u_mean, stored.u_var)
    return solver_class(method).prepare_law(law)


def draw_chunk(law: Law, size: int, rng: np.random.Generator,
               solve_lambda: bool = False) -> tuple[GrainSample, dict]:
    """Fresh grains of the law's ensemble: fabric, statics and one application of the solver's map.

    The multipliers are the law's own (the converged fixed point: no further
    adaptation, and the stress the fresh grains carry is an out-of-sample check; on
    <w_x>/<w_y> = 1.5, data/anisotropic_stress.md: 1.5013 +- 0.0007 from 10^6 grains);
    ``solve_lambda=True`` solves them on each chunk's grains instead, as an iteration does.
    """
    method = solver_class(law.method)
    cfg = law.config.replace(n_grains=int(size))
    solver = method(law.scene, cfg, method.draw_grains(law.scene, cfg, rng))
    state = solver.law_state(law, rng)
    _, grains, diag = solver.step(state, rng, estimate=False, solve_lambda=solve_lambda)
    stress = law.scene.stress
    if not stress.isotropic:
        _check_fresh_ratio(grains, stress.w_x / stress.w_y)
    return grains, diag


def _check_fresh_ratio(grains: GrainSample, target: float) -> None:
    """Warn when fresh grains at the law's own multipliers miss the scene's <w_x>/<w_y>.

    The tolerance is 5 chunk-to-chunk SDs of the relative ratio, 0.47 / sqrt(n) (0.0022 / 1.5 at
    10^5 grains, data/anisotropic_stress.json), and at least 2 %.  A miss means the stored law does
    not carry the solution: e.g. an MSTE solution whose contact forces run far beyond the density grid.
    """
    ratio = grains.load_ratio()
    tol = max(0.02, 2.4 / math.sqrt(grains.n))
    if not abs(ratio / target - 1) <= tol:
        warnings.warn(StressTargetWarning(
            f"fresh grains at the solution's own multipliers carry <w_x>/<w_y> = {ratio:.4f} against the "
            f"scene's {target:.4f} (tolerance {tol:.1%}): the stored law P(F | theta) does not carry this "
            "solution's stress, and its statistics do not describe it"), stacklevel=2)
