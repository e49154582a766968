"""A finished solve as an :class:`xarray.Dataset`: observables -> variables, group by group.

Each ``_group`` function below computes one group of :data:`edwards_full.schema.SOLUTION` and
returns its variables, built by :func:`edwards_full.schema.variable` (names, dims, long_names and
units come from the table, never from here).  What the groups share (the thinned grains, P_f and
its effective sample size, ...) is computed once, in :class:`_Observed`.

The observables use at most :data:`THIN` candidates per grain, resampled systematically with the
seed ``[seed, THIN]``: unbiased for every weighted mean, and a k = 32 solution's pooled grains
would otherwise mean 10^8 contacts to histogram.  The method-specific parts come from the solver
contract (:class:`edwards_full.solver.Solver`): the weights of the grain factor, the law, the
extra attributes.
"""
from __future__ import annotations

from functools import cached_property, lru_cache
from typing import TYPE_CHECKING, Any

import numpy as np
import xarray as xr

from . import observables as ob
from . import provenance
from .density import uniform_histogram
from .fabric import angle_density
from .scene import Symmetry
from .schema import FIT_FAMILIES, GRIDS, N_THETA_BINS, RESIDUAL_NORM, binned, entry, has_entry, variable
from .statics import conditional_force_pdf, psi_bar

if TYPE_CHECKING:  # pragma: no cover
    from .api import Solution
    from .population import GrainSample
    from .scene import Scene

__all__ = ["build_dataset", "theta_law", "theta_target", "theta_edges", "THIN"]

#: candidates per grain the observables are computed from
THIN = 8
#: blocks of grains behind the Monte Carlo error of P_f (batch means)
P_F_BATCHES = 10


def _centers(edges: np.ndarray) -> np.ndarray:
    return 0.5 * (edges[1:] + edges[:-1])


def theta_edges(scene: "Scene") -> np.ndarray:
    """Bin edges of the collapsed angle law P_theta on the scene's reduced domain, shape (N_THETA_BINS + 1,)."""
    sym = scene.symmetry()
    if sym.level == "isotropic":
        sym = Symmetry("reflect")
    return np.linspace(0.0, sym.period, N_THETA_BINS + 1)


def _theta_ratio(theta: np.ndarray, scene: "Scene", repeats: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(centres, histogram of the reduced angles over the fabric's one-angle density (mean 1), its standard
    error): contacts counted as independent (an approximation: a grain's four angles are not), each grain
    ``repeats`` times (the pooled iterations of one population repeat its grains)."""
    sym = scene.symmetry()
    if sym.level == "isotropic":
        sym = Symmetry("reflect")
    red = sym.reduce(theta).ravel()
    edges = theta_edges(scene)
    counts = uniform_histogram(red, None, edges)
    c = _centers(edges)
    target = angle_density(scene.fabric, c)
    ratio = (counts / counts.mean()) / (target / target.mean())
    with np.errstate(divide="ignore", invalid="ignore"):
        err = np.where(counts > 0, ratio / np.sqrt(counts / repeats), np.nan)
    return c, ratio, err


def theta_law(sample: "GrainSample", scene: "Scene") -> tuple[np.ndarray, np.ndarray]:
    """Collapsed angle law of the output grains on the reduced domain, relative to the fabric's one-angle
    density 1 + eps cos 2(theta - phi) (1 where the output follows it).

    Returns
    -------
    centres : ndarray, shape (N_THETA_BINS,)
    ratio : ndarray, shape (N_THETA_BINS,)
        On :func:`theta_edges`.
    """
    c, ratio, _ = _theta_ratio(sample.contact_angles(), scene)
    return c, ratio


#: the exact protocol's target for P_theta is drawn from the fabric: this many draws per solver grain,
#: at least THETA_TARGET_MIN and at most THETA_TARGET_MAX (100 000 draws: 1.2 s on a loaded 2-core box)
THETA_TARGET_PER_GRAIN, THETA_TARGET_MIN, THETA_TARGET_MAX = 4, 20_000, 200_000


def theta_target(scene: "Scene", n_grains: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """What P_theta should be under the scene's protocol, with its Monte Carlo standard error.

    Paper protocol: 1 (the attempted angles are tuned so that the stable grains' angles follow the
    fabric's one-angle density).  Exact protocol: the stable grains of the fabric *as drawn*: the
    steric exclusion between neighbouring contacts makes their one-angle law non-uniform (on the
    paper's quartered fabric 0.43 at a quadrant's edge to 1.40 at its middle), so an independent draw
    of the fabric (seed ``[seed, 11]``, apart from the solve's streams) is the target.

    Returns
    -------
    target, err : ndarray, shape (N_THETA_BINS,)
    """
    if scene.protocol == "paper":
        return np.ones(N_THETA_BINS), np.zeros(N_THETA_BINS)
    n = int(np.clip(THETA_TARGET_PER_GRAIN * n_grains, THETA_TARGET_MIN, THETA_TARGET_MAX))
    if scene.is_mixed:  # the mix's own fabric: every contact of an independent draw of its grains
        target, err = _mix_theta_target(scene, n, int(seed))
        return target.copy(), err.copy()
    target, err = _exact_theta_target(scene, n, int(seed))
    return target.copy(), err.copy()


@lru_cache(maxsize=8)
def _mix_theta_target(scene: "Scene", n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    # n P(z) grains of each z with the z-fabric's angles (every such grain stands: the z-fabric draws
    # only grains whose normals span the plane), all their contacts, as the mix's P_theta counts them
    from .fabric import FABRIC_KINDS
    from .zfabric import sample_mix

    z_fabric = FABRIC_KINDS[scene.fabric.kind].z_fabric(scene.fabric)
    angles = sample_mix(z_fabric, scene.coordination_law, n, np.random.default_rng(np.random.SeedSequence([seed, 11])))
    _, target, err = _theta_ratio(np.concatenate([a.ravel() for a in angles.values()]), scene)
    return target, err


@lru_cache(maxsize=8)
def _exact_theta_target(scene: "Scene", n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    # kept: every solve of one scene and seed at one size has the same target (a sweep, a test session)
    from .fabric import sample_fabric
    from .statics import solve_grains

    theta = sample_fabric(scene.fabric, n, np.random.default_rng(np.random.SeedSequence([seed, 11])))
    stable = solve_grains(theta).stable
    _, target, err = _theta_ratio(theta[stable], scene)
    return target, err


class _Observed:
    """The thinned grains of a solve and the quantities several groups share (each computed once)."""

    def __init__(self, sol: "Solution") -> None:
        self.sol, self.res, self.scene, self.config = sol, sol.result, sol.scene, sol.config
        rng = np.random.default_rng(np.random.SeedSequence([sol.seed, THIN]))
        # thinned iteration by iteration, then pooled: the rows and draws of pooled.thin, without the
        # pool of every candidate (rng draws one uniform a row, in row order)
        parts = [g.thin(THIN, rng) for g in (self.res.samples or [self.res.last])]
        self.sample = type(parts[0]).concatenate(parts) if len(parts) > 1 else parts[0]

    @cached_property
    def pdf_f(self):  # (P_f, <F>, n_eff of the contacts)
        return ob.pdf_f(self.sample, GRIDS["f_edges"])

    @cached_property
    def pdf_fx(self):  # (P_fx, <|F_x|>, n_eff)
        return ob.pdf_fx(self.sample, GRIDS["fx_edges"])

    @cached_property
    def pdf_w(self):  # (P_w per rotation, mean per rotation)
        return ob.pdf_w(self.sample, GRIDS["rotation"], GRIDS["w_edges"])

    @cached_property
    def pdf_st(self):
        return ob.pdf_st(self.sample, GRIDS["s_st_edges"], GRIDS["t_edges"])

    @cached_property
    def bank_weights(self):
        return self.sol.solver.grain_factor_weights(self.res.state)

    @cached_property
    def psi(self):
        return psi_bar(self.sol.solver.statics, GRIDS["s"], self.bank_weights)

    @property
    def n_grains_eff(self) -> float:
        """Effective number of grains behind a per-grain law (every grain counts once)."""
        return float(self.sample.n)


# -- the groups of schema.SOLUTION ------------------------------------------------------------------------
def _forces(o: _Observed) -> dict[str, xr.Variable]:
    P_f, _, _ = o.pdf_f
    P_fx, _, _ = o.pdf_fx
    P_f_err = ob.pdf_f_error(o.sample, GRIDS["f_edges"], o.config.n_grains, P_F_BATCHES, n_eff=o.pdf_f[2])
    return {**binned("f", GRIDS["f_edges"]), "P_f": variable("P_f", P_f), "P_f_err": variable("P_f_err", P_f_err),
            **binned("fx", GRIDS["fx_edges"]), "P_fx": variable("P_fx", P_fx),
            "mean_F_t1": variable("mean_F_t1", ob.contact_mean(o.sample, "F_over_t")),
            "ratio_wx_Fx": variable("ratio_wx_Fx", ob.ratio_wx_Fx(o.sample, o.pdf_fx[1]))}


def _loads(o: _Observed) -> dict[str, xr.Variable]:
    P_w, mean_w = o.pdf_w
    return {"rotation": variable("rotation", GRIDS["rotation"]), **binned("w", GRIDS["w_edges"]),
            "P_w": variable("P_w", P_w), "mean_w": variable("mean_w", mean_w),
            **binned("s_st", GRIDS["s_st_edges"]), **binned("t", GRIDS["t_edges"]),
            "P_st": variable("P_st", o.pdf_st)}


def _grain_factor(o: _Observed) -> dict[str, xr.Variable]:
    s, psi = GRIDS["s"], o.psi
    norm = np.trapezoid(psi, s)
    C_F, mean_F1 = conditional_force_pdf(o.sol.solver.statics, GRIDS["s_c"], GRIDS["F1_edges"], o.bank_weights)
    return {"s": variable("s", s), "Psi_bar": variable("Psi_bar", psi),
            "Psi_bar_density": variable("Psi_bar_density", psi / norm if norm > 0 else psi),
            "s_c": variable("s_c", GRIDS["s_c"]), **binned("F1", GRIDS["F1_edges"]),
            "C_F": variable("C_F", C_F), "mean_F_given_s": variable("mean_F_given_s", mean_F1)}


def _fabric(o: _Observed) -> dict[str, xr.Variable]:
    # exact protocol: the pooled iterations repeat the population's grains, so count each once (the paper
    # protocol draws its grains afresh from the bank of attempted angles every iteration)
    repeats = max(o.sample.n / o.config.n_grains, 1.0) if o.scene.protocol == "exact" else 1.0
    th_c, p_th, err = _theta_ratio(o.sample.contact_angles(), o.scene, repeats=repeats)
    target, target_err = theta_target(o.scene, o.config.n_grains, o.sol.seed)
    return {**binned("theta_red", theta_edges(o.scene), th_c), "P_theta": variable("P_theta", p_th),
            "P_theta_err": variable("P_theta_err", err), "P_theta_target": variable("P_theta_target", target),
            "P_theta_target_err": variable("P_theta_target_err", target_err)}


def _coordination(o: _Observed) -> dict[str, xr.Variable]:
    """Per-z outputs, where the solver has them (:meth:`edwards_full.solver.Solver.per_z_outputs`)."""
    if not hasattr(o.sample, "zs"):  # a four-contact sample: no coordination group
        return {}
    per = o.sol.solver.per_z_outputs(o.res.pooled)
    if per is None:
        return {}
    zs = list(per["mean_force"])
    edges = GRIDS["f_edges"]
    hist = o.sample.force_halves_by_z(edges.size - 1, 1.0 / (edges[1] - edges[0])).sum(axis=1)  # (n_z, nb + 1)
    P_f_z = hist[:, :-1] / (hist.sum(axis=1, keepdims=True) * np.diff(edges))
    counts = o.sol.solver.grains.counts
    return {"z": variable("z", np.array(zs, dtype=np.int64)),
            "P_z": variable("P_z", np.array([per["coordination"][z] for z in zs])),
            "n_grains_z": variable("n_grains_z", np.array([counts[z] for z in zs], dtype=np.int64)),
            "P_f_z": variable("P_f_z", P_f_z),
            "mean_F_ratio_z": variable("mean_F_ratio_z", np.array([per["mean_force"][z] for z in zs])),
            "ess_z": variable("ess_z", np.array([per["ess"][z] for z in zs]))}


def _law(o: _Observed) -> dict[str, xr.Variable]:
    from .io import density_variables  # the law's codec (solution vocabulary)

    return density_variables(o.sol.solver.density(o.res.state, o.sample))


def _judged(fit: dict) -> dict[str, Any]:
    """The attributes that say how a fit went: how, whether usable, its quality, chi^2/dof, why."""
    return {"method": fit.get("method", ""), "ok": int(bool(fit.get("ok", False))),
            "quality": fit.get("quality", "failed"), "chi2_dof": float(fit.get("chi2_dof", np.nan)),
            "message": fit.get("message", "")}


def _fit_vars(prefix: str, fit: dict) -> dict[str, xr.Variable]:
    out = {}
    for n in FIT_FAMILIES[prefix][0]:
        out[f"fit_{prefix}_{n}"] = variable(f"fit_{prefix}_{n}", fit.get(n, np.nan), **_judged(fit))
        out[f"fit_{prefix}_{n}_err"] = variable(f"fit_{prefix}_{n}_err", fit.get(f"{n}_err", np.nan))
    return out


def _fits(o: _Observed) -> dict[str, xr.Variable]:
    f, fx, w = _centers(GRIDS["f_edges"]), _centers(GRIDS["fx_edges"]), _centers(GRIDS["w_edges"])
    P_f, _, n_eff = o.pdf_f
    P_fx, _, n_eff_x = o.pdf_fx
    P_w, _ = o.pdf_w
    out: dict[str, xr.Variable] = {}
    fit = ob.fit_chicago(f, P_f, n_eff)
    out.update(_fit_vars("chicago", fit))
    cov = np.asarray(fit.get("cov", np.full((4, 4), np.nan)), float)
    if cov.shape != (4, 4):
        cov = np.full((4, 4), np.nan)
    out["chicago_param"] = variable("chicago_param", np.array(["a", "b", "c", "d"]))
    out["chicago_param2"] = variable("chicago_param2", np.array(["a", "b", "c", "d"]))
    out["chicago_cov"] = variable("chicago_cov", cov)
    tail = ob.fit_tail(f, P_f, n_eff)
    out["fit_tail_decay"] = variable("fit_tail_decay", tail.get("kappa", np.nan), **_judged(tail))
    out["fit_tail_decay_err"] = variable("fit_tail_decay_err", tail.get("kappa_err", np.nan))
    low = ob.fit_powerlaw_low(f, P_f, n_eff=n_eff)
    out["fit_powerlaw_alpha"] = variable("fit_powerlaw_alpha", low.get("alpha", np.nan), **_judged(low))
    out["fit_powerlaw_alpha_err"] = variable("fit_powerlaw_alpha_err", low.get("alpha_err", np.nan))
    out.update(_fit_vars("bessel", ob.fit_bessel_x(fx, P_fx, n_eff_x)))
    out.update(_fit_vars("pw", ob.fit_pw(w, P_w[0], o.n_grains_eff)))
    out.update(_fit_vars("pst", ob.fit_pst(_centers(GRIDS["s_st_edges"]), _centers(GRIDS["t_edges"]), o.pdf_st,
                                           o.n_grains_eff)))
    out.update(_fit_vars("psi", ob.fit_psi_gaussian(GRIDS["s"], o.psi)))
    return out


def _history(o: _Observed) -> dict[str, xr.Variable]:
    h = o.res.history
    n_it = len(h["residual"])
    out = {"iteration": variable("iteration", np.arange(n_it))}
    for key, values in h.items():
        if len(values) != n_it:
            continue
        data = np.asarray(values, float)
        if has_entry(key):
            out[key] = variable(key, data, fmt={"lag": o.config.lag})
        else:  # a diagnostic the table lacks: readable, and tests/test_schema.py fails until it is added
            out[key] = xr.Variable(("iteration",), data, attrs={"long_name": key.replace("_", " "), "units": "1"})
    return out


def _attrs(o: _Observed) -> dict[str, Any]:
    res, scene, cfg, sol = o.res, o.scene, o.config, o.sol
    h = res.history
    _, mean_F, n_eff = o.pdf_f
    _, mean_Fx, _ = o.pdf_fx
    attrs: dict[str, Any] = {
        "Conventions": "CF-1.8",
        "title": f"edwards_full solution ({cfg.method}, {scene.protocol} protocol)",
        **provenance.attrs(sol.call or provenance.api_call("solve", scene, cfg, seed=sol.seed)),
        "method": cfg.method, "fabric_protocol": scene.protocol, "scene": scene.to_json(),
        "config": cfg.to_json(), "n_grains": int(cfg.n_grains), "seed": int(sol.seed),
        "converged": int(res.converged), "status": res.status, "message": res.message,
        "converged_at": -1 if res.converged_at is None else int(res.converged_at),
        "contraction": float(res.contraction), "mean_F": float(mean_F), "mean_Fx": float(mean_Fx),
        "lambda_x": float(h["lambda_x"][-1]) if h["lambda_x"] else 0.0,
        "lambda_y": float(h["lambda_y"][-1]) if h["lambda_y"] else 0.0,
        "stress_control": sol.solver.control, "symmetry_model": sol.model_symmetry.level,
        "n_pooled_iterations": len(res.samples), "n_eff_contacts": float(n_eff),
        "residual_norm": RESIDUAL_NORM,
    }
    attrs.update(sol.solver.solution_attrs(res.state))  # e.g. the proposal state a restart or a sampler needs
    return attrs


#: the groups, in the order of schema.SOLUTION
GROUPS = (_forces, _loads, _grain_factor, _fabric, _coordination, _law, _fits, _history)


def build_dataset(sol: "Solution") -> xr.Dataset:
    """Every observable of a solve (the names of :data:`edwards_full.schema.SOLUTION`)."""
    o = _Observed(sol)
    variables: dict[str, xr.Variable] = {}
    for group in GROUPS:
        variables.update(group(o))
    coords = {k: v for k, v in variables.items() if has_entry(k) and entry(k).coord}
    data = {k: v for k, v in variables.items() if k not in coords}
    return xr.Dataset(data_vars=data, coords=coords, attrs=_attrs(o))
