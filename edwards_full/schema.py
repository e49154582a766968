"""Every name the package writes, in one declarative table: the file format.

Three files: a *solution* (``solve``, ``Solution.to_netcdf``), a *checkpoint* (``solve
--checkpoint``) and a *sample* file of large-sample statistics (``sample``).  Each entry gives a
variable's dims, ``long_name``, ``units`` and fixed attributes, and for a coordinate its grid;
:func:`variable` builds the :class:`xarray.Variable` from it, so what a file holds and what this
table says cannot drift apart.  ``docs/FORMAT.md`` is generated from it::

    python docs/generate.py

(``tests/test_schema.py`` fails when the two disagree, or when a file holds a name this table
lacks).  A new output variable is one entry here plus its computation (:mod:`edwards_full.dataset`
for a solution, a statistic's ``to_dataset`` for a sample file).

The required names (``required=True``) are the contract with other tools and scripts: they never
change.  CF-style: every variable has ``long_name`` and ``units`` ("1" for dimensionless).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Mapping

import numpy as np
import xarray as xr

__all__ = ["Name", "Attr", "Group", "SOLUTION", "CHECKPOINT", "SAMPLE", "SWEEP", "FILES", "GRIDS", "entry", "has_entry",
           "variable", "sweep_entry", "sweep_variable", "binned", "BOUNDS_DIM", "IN_FORCE", "PER_FORCE", "IN_GRAINS",
           "FIT_ATTRS",
           "required_variables", "required_attrs", "format_markdown", "FIT_FAMILIES", "RESIDUAL_NORM"]


@dataclass(frozen=True)
class Name:
    """One variable or coordinate.

    Attributes
    ----------
    name, dims, long_name, units
        As written (``long_name`` may hold ``{placeholders}`` filled when written, e.g. ``{lag}``).
    attrs : mapping
        Fixed attributes written beside ``long_name`` and ``units``.
    extra : tuple of str
        Attributes whose values the computation adds (documented here, written per file).
    grid : str
        A coordinate's grid (how its values are made).
    coord : bool
        A coordinate (an index of other variables) rather than a data variable.
    required : bool
        A name other tools rely on: it never changes.
    note : str
        What the documentation adds to ``long_name`` (when it is written, how it is estimated).
    bounds : bool
        A coordinate of bin centres: its bin edges are written beside it as ``<name>_bounds``
        (dims ``(<name>, nv)``, CF cell boundaries), named by its ``bounds`` attribute.
    """

    name: str
    dims: tuple[str, ...]
    long_name: str
    units: str = "1"
    attrs: Mapping[str, Any] = field(default_factory=dict)
    extra: tuple[str, ...] = ()
    grid: str = ""
    coord: bool = False
    required: bool = False
    note: str = ""
    bounds: bool = False


@dataclass(frozen=True)
class Attr:
    """One global attribute: its name, what it holds, and whether other tools rely on it."""

    name: str
    meaning: str
    required: bool = False
    note: str = ""


@dataclass(frozen=True)
class Group:
    """Names written together (one computation), with a title and a sentence for the documentation."""

    title: str
    intro: str
    names: tuple[Name, ...] = ()
    attrs: tuple[Attr, ...] = ()


def _coord(name, long_name, units="1", grid="", required=False, bounds=False, **kw) -> Name:
    extra = tuple(kw.pop("extra", ())) + (("bounds",) if bounds else ())
    return Name(name, (name,), long_name, units, grid=grid, coord=True, required=required, bounds=bounds,
                extra=extra, **kw)


# -- units (CF / UDUNITS): everything the solver computes is dimensionless --------------------------------
# The solver has no physical force unit: the scene's stress sets the scale.  Neither 'force' nor 'grains'
# is a UDUNITS unit, so such quantities are "1" with a comment saying what they are measured in.
#: a force or load in the scene's units
IN_FORCE = {"units": "1", "attrs": {"comment": "a force in the scene's load units (Scene.stress sets <w_x> and "
                                               "<w_y>; the paper's scene has <w_x> + <w_y> = 1): dimensionless"}}
#: per unit force in the scene's units
PER_FORCE = {"units": "1", "attrs": {"comment": "per unit force in the scene's load units (Scene.stress sets "
                                                "the scale; see mean_F): dimensionless"}}
#: a sum of grain weights
IN_GRAINS = {"units": "1", "attrs": {"comment": "a sum of grain weights: every grain carries weight 1 (shared by "
                                                "its candidate loads), so this counts grains"}}


def _norm(text: str) -> dict:
    """A dimensionless quantity normalised as ``text`` says (its comment)."""
    return {"attrs": {"comment": text}}


# -- grids of a solution's observables (fixed: files from different runs compare bin by bin) ----------
GRIDS: dict[str, np.ndarray] = {
    "f_edges": np.linspace(0.0, 8.0, 201),
    "fx_edges": np.linspace(0.0, 8.0, 201),
    "w_edges": np.linspace(0.0, 5.0, 201),
    "s": np.linspace(-1.0, 1.0, 101),
    "s_st_edges": np.linspace(-1.0, 1.0, 41),
    "t_edges": np.linspace(0.0, 5.0, 101),
    "s_c": np.linspace(-0.9, 0.9, 37),
    "F1_edges": np.linspace(0.0, 2.0, 101),
    "rotation": np.array([0.0, np.pi / 6, np.pi / 4]),
}
#: bins of the collapsed angle law P_theta over the reduced domain
N_THETA_BINS = 32

#: the norm of the residual (also the ``residual_norm`` attribute)
RESIDUAL_NORM = "L1 distance of P_f between iterations (histogram on f in [0, 8], bins of 0.05)"

#: the paper's fits: prefix -> (parameters, what is fitted); each parameter p is written as
#: ``fit_<prefix>_<p>`` (attrs FIT_ATTRS) and ``fit_<prefix>_<p>_err``
FIT_FAMILIES: dict[str, tuple[tuple[str, ...], str]] = {
    "chicago": (("a", "b", "c", "d", "P0"), "Eq. chicagofit a(1 - b e^{-c f^2}) e^{-d f}"),
    "bessel": (("a1", "a2", "beta"), "Eq. besselfit with a0 = 2"),
    "pw": (("A", "alpha", "beta"), "P_w(w) = A w^alpha e^{-beta w} at rotation 0"),
    "pst": (("A", "p", "q", "c"), "P_st = A cos(pi s/2) t^p e^{-q t} e^{-c s^2}"),
    "psi": (("c",), "Psi_bar = sqrt(c/pi) e^{-c s^2}"),
}


#: how a fit went, on each fitted value: how it was fitted, usable (1/0), good/misfit/ok/failed, chi^2/dof, why
FIT_ATTRS = ("method", "ok", "quality", "chi2_dof", "message")


def _fit_names(prefix: str) -> tuple[Name, ...]:
    params, long = FIT_FAMILIES[prefix]
    out = []
    for p in params:
        out.append(Name(f"fit_{prefix}_{p}", (), f"{long}: parameter {p}", extra=FIT_ATTRS))
        out.append(Name(f"fit_{prefix}_{p}_err", (), f"{long}: standard error of {p}"))
    return tuple(out)


#: what made a file (edwards_full.provenance): per run, so two runs of one seed differ only here and in wall_time
_PROVENANCE = (
    Attr("history", "UTC_TIME: the command line (edwards-full ...) or the API call (edwards_full.solve(Scene(...), "
         "SolverConfig(...), seed=S)) that wrote the file"),
    Attr("date_created", "UTC time of writing, ISO 8601 (2026-12-18T10:30:07Z)"),
    Attr("source", "edwards_full VERSION, and (git COMMIT) when run from a checkout (+dirty: tracked files changed)"),
    Attr("git_commit", "the checkout's commit ('' for an installed package)"),
    Attr("software", "versions of python, numpy, scipy, numba, xarray, netCDF4"),
    Attr("compiled_kernels", "1: the compiled (numba) kernels ran; 0: the numpy path"),
    Attr("references", "the paper: P. T. Metzger, Phys. Rev. E 70, 051303 (2004), doi:10.1103/PhysRevE.70.051303"),
)

#: the dimension of a bounds variable's two edges (CF cell boundaries)
BOUNDS_DIM = "nv"


def _bounds_entry(n: Name) -> Name:
    # no units: CF bounds take their coordinate's (xarray drops them on writing, so a file and the Dataset
    # that wrote it would differ)
    return Name(f"{n.name}_bounds", (n.name, BOUNDS_DIM), f"bin edges of {n.name} (lower, upper)", "",
                coord=True, grid=f"the edges of the bins of {n.name} (CF bounds: in {n.name}'s units)")


def _with_bounds(groups: tuple[Group, ...]) -> tuple[Group, ...]:
    """Each binned coordinate followed by its ``<name>_bounds`` entry."""
    out = []
    for g in groups:
        names: list[Name] = []
        for n in g.names:
            names += [n, _bounds_entry(n)] if n.bounds else [n]
        out.append(replace(g, names=tuple(names)))
    return tuple(out)


# -- the solution file ----------------------------------------------------------------------------------
SOLUTION: tuple[Group, ...] = _with_bounds((
    Group("Forces", "The contact-force laws of the solution's pooled grains (at most 8 candidates per grain, "
          "resampled systematically with the seed [seed, 8]: unbiased).", (
        _coord("f", "normalised contact force magnitude f = F/<F>", grid="centres of 200 bins on [0, 8]",
               required=True, bounds=True, **_norm("F/<F>, <F> the global attribute mean_F")),
        Name("P_f", ("f",), "PDF of f", attrs={"estimator": "reflection KDE, Kish-Scott bandwidth"}, required=True,
             note="integrates to 1 over the grid"),
        Name("P_f_err", ("f",), "Monte Carlo standard error of P_f",
             attrs={"estimator": "batch means over 10 blocks of the solver's grains (a grain's pooled iterations "
                                 "in one block), KDE bandwidth held at the full sample's"},
             note="the noise of the grains and their loads; the error of the law all grains share is not in it"),
        _coord("fx", "normalised Cartesian force component f_x = |F_x|/<|F_x|>", grid="centres of 200 bins on [0, 8]",
               required=True, bounds=True, **_norm("|F_x|/<|F_x|>, <|F_x|> the global attribute mean_Fx")),
        Name("P_fx", ("fx",), "PDF of f_x", required=True),
        Name("mean_F_t1", (), "<F/t> over the solution's contacts: <F> at t = 1 (paper: 0.39)", **IN_FORCE),
        Name("ratio_wx_Fx", (), "<w_x>/<|F_x|> (paper: 2.0)", note="exactly 2 by statics (<z>/2 for a coordination mix)"),
    )),
    Group("Loads", "Loads per grain, on the axes and on rotated axes.", (
        _coord("rotation", "axis rotation", "radian", grid="0, pi/6, pi/4", required=True),
        _coord("w", "normalised Cartesian load w/<w>", grid="centres of 200 bins on [0, 5]", required=True,
               bounds=True, **_norm("w/<w> on each rotated axis, <w> the variable mean_w at that rotation")),
        Name("P_w", ("rotation", "w"), "PDF of the normalised load per grain, per rotation",
             attrs={"estimator": "weighted histogram of x' and y' loads pooled"}, required=True),
        Name("mean_w", ("rotation",), "mean load per grain on the rotated axes", **IN_FORCE),
        _coord("s_st", "load anisotropy s (bin centres of P_st)", grid="centres of 40 bins on [-1, 1]", bounds=True,
               **_norm("s = (w_x - w_y)/(w_x + w_y)")),
        _coord("t", "normalised load trace t/<t>", grid="centres of 100 bins on [0, 5]", bounds=True,
               **_norm("t/<t>, t = w_x + w_y the trace of a grain's load (not time), <t> the scene's")),
        Name("P_st", ("s_st", "t"), "joint PDF of s and t/<t>"),
    )),
    Group("Grain factor", "From the solver's grains (exact protocol) or its bank of attempted angles weighted "
          "by the attempted-angle law (paper protocol).", (
        _coord("s", "load anisotropy s = (w_x - w_y)/(w_x + w_y)", grid="101 points on [-1, 1]", required=True),
        Name("Psi_bar", ("s",), "grain factor: stable fraction of fabric draws at s", required=True),
        Name("Psi_bar_density", ("s",), "grain factor normalised to unit integral",
             note="the paper's Gaussian is fitted to this"),
        _coord("s_c", "load anisotropy s of C_F", grid="37 points on [-0.9, 0.9]"),
        _coord("F1", "contact force at t = 1", grid="centres of 100 bins on [0, 2]", bounds=True, **IN_FORCE),
        Name("C_F", ("s_c", "F1"), "conditional force PDF C_F(F | s, t = 1)", **PER_FORCE),
        Name("mean_F_given_s", ("s_c",), "<F | s, t = 1>", **IN_FORCE),
    )),
    Group("Fabric", "The output grains' angles against the scene's fabric.", (
        _coord("theta_red", "reduced contact angle", "radian", bounds=True,
               grid=f"centres of {N_THETA_BINS} bins on the scene's reduced domain ([0, pi/2] for an isotropic scene)"),
        Name("P_theta", ("theta_red",), "collapsed angle law of the output grains over the fabric's one-angle "
             "density 1 + eps cos 2(theta - phi)", note="mean 1; compare with P_theta_target, not with 1"),
        Name("P_theta_err", ("theta_red",), "Monte Carlo standard error of P_theta",
             note="P_theta / sqrt(distinct contacts in the bin): contacts counted as independent, the pooled "
                  "iterations' repeats of a grain once (exact protocol)"),
        Name("P_theta_target", ("theta_red",), "what P_theta should be under the scene's protocol",
             note="paper protocol: 1; exact protocol: the stable grains of an independent draw of the fabric "
                  "(4 per solver grain, 20 000 to 200 000; seed [seed, 11]): steric exclusion makes it non-uniform; "
                  "NaN for a coordination mix (not drawn yet)"),
        Name("P_theta_target_err", ("theta_red",), "Monte Carlo standard error of P_theta_target",
             note="0 for the paper protocol"),
    )),
    Group("Coordination", "Per coordination number z, written by the method `full-z` (a scene's coordination "
          "mix; absent from four-contact methods' files).  Forces in units of the overall <F>, so the P_f_z "
          "of every z share one axis and the mean of P_f_z is mean_F_ratio_z.", (
        _coord("z", "coordination number (contacts per grain)", grid="the scene's z with P(z) > 0, ascending"),
        Name("P_z", ("z",), "coordination distribution P(z) of the grains"),
        Name("n_grains_z", ("z",), "grains with z contacts in the population (a count)", "1",
             note="n P(z) rounded by largest remainder"),
        Name("P_f_z", ("z", "f"), "PDF of f = F/<F> over the contacts of z-grains",
             attrs={"estimator": "weighted histogram"}, note="f in units of the overall <F>"),
        Name("mean_F_ratio_z", ("z",), "<F> on the contacts of z-grains over <F> of all contacts",
             note="from every pooled candidate"),
        Name("ess_z", ("z",), "mean per-grain effective sample size fraction of the z-grains' weights",
             note="plain (not jackknifed) weights, pooled iterations"),
    )),
    Group("The law", "The solution's P(F | theta) itself, for tools that recompute Upsilon from it "
          "(`edwards_full.io.density_from_dataset` rebuilds it).", (
        _coord("x_grid", "x = F / density_scale", grid="bin centres of the solver's density grid (GridSpec)",
               bounds=True, **_norm("F/density_scale, density_scale an attribute of log_P_Ftheta")),
        _coord("theta_grid", "reduced contact angle of the density grid", "radian", bounds=True,
               grid="bin centres of the solver's density grid over its symmetry's period"),
        Name("log_P_Ftheta", ("theta_grid", "x_grid"),
             "log of the conditional density p(x | theta) of x = F/density_scale",
             extra=("symmetry", "density_scale", "x_tail", "tail_slope", "bandwidth_x", "bandwidth_theta", "n_eff",
                    "x_max", "period")),
    )),
    Group("Fits", "The paper's fits, each parameter with its standard error.  On each value: `method` (how it "
          "was fitted), `chi2_dof` (chi^2 per degree of freedom against the Monte Carlo sigmas; NaN for the "
          "unweighted power-law and Psi fits), `quality` (`good`: chi2/dof <= 1 + 5 sqrt(2/dof); `misfit`: "
          "beyond, the law does not describe the data within its errors; `ok`: an unweighted fit that "
          "converged; `failed`: not converged within its cost bound, too few samples, or degenerate, i.e. two "
          "parameters correlated within 1e-6 of +-1), `ok` (1 unless failed) and `message` (why).  A failed "
          "fit's values are as the optimiser left them (NaN where no fit ran): not to be used.", (
        *_fit_names("chicago"),
        _coord("chicago_param", "Chicago-fit parameter", grid="a, b, c, d"),
        _coord("chicago_param2", "Chicago-fit parameter", grid="a, b, c, d"),
        Name("chicago_cov", ("chicago_param", "chicago_param2"), "covariance of the Chicago-fit parameters"),
        Name("fit_tail_decay", (), "exponential tail decay of P_f", extra=FIT_ATTRS,
             note="count-weighted log-linear fit over 1.5 < f < 4"),
        Name("fit_tail_decay_err", (), "standard error of the tail decay"),
        Name("fit_powerlaw_alpha", (), "power law of P_f below f = 1", extra=FIT_ATTRS,
             note="log-log slope over 0.2 < f < 0.9"),
        Name("fit_powerlaw_alpha_err", (), "standard error of the power law"),
        *_fit_names("bessel"),
        *_fit_names("pw"),
        *_fit_names("pst"),
        *_fit_names("psi"),
    )),
    Group("History", "One value per fixed-point iteration.  Solvers add diagnostics of their own (each listed "
          "here; a name missing from this table fails tests/test_schema.py).", (
        _coord("iteration", "fixed-point iteration number", grid="0, 1, ... (int64)", required=True),
        Name("residual", ("iteration",), "L1 distance of P_f to the previous iteration",
             attrs={"norm": "L1 over f in [0, 8], bins of 0.05"}, required=True),
        Name("residual_lag", ("iteration",), "L1 distance of P_f to {lag} iterations back",
             note="{lag} is the config's lag"),
        Name("noise_floor", ("iteration",), "Monte Carlo noise floor of the residual (even/odd grain halves / sqrt 2)"),
        Name("ess", ("iteration",), "mean per-grain effective sample size fraction of the weights", required=True,
             note="1 where no weights are used (the MSTE)"),
        Name("ess_global", ("iteration",), "Kish effective sample size fraction of all candidate weights"),
        Name("lambda_x", ("iteration",), "Lagrange multiplier lambda_x", **PER_FORCE),
        Name("lambda_y", ("iteration",), "Lagrange multiplier lambda_y", **PER_FORCE),
        Name("mean_w_x", ("iteration",), "mean load w_x per grain", **IN_FORCE),
        Name("mean_w_y", ("iteration",), "mean load w_y per grain", **IN_FORCE),
        Name("wall_time", ("iteration",), "cumulative wall time", "s", required=True),
        Name("growth", ("iteration",), "flat rescale factor of the loads this iteration",
             note="under a flat rescale"),
        Name("extrapolation", ("iteration",), "extrapolation", note="Aitken jump factor (0: a plain iteration)"),
        Name("candidates", ("iteration",), "candidates", note="candidate loads per grain (config.k for the MSTE)"),
        Name("grains", ("iteration",), "grains",
             note="grains stepped: all, but the first burn_in_grains of them in a burn-in on fewer"),
        Name("tilt_reached", ("iteration",), "tilt reached", note="1 where the multipliers met the target"),
        Name("ess_min", ("iteration",), "ess min", note="full solver: smallest per-grain ESS fraction"),
        Name("tail_log_weight_slope", ("iteration",), "tail log weight slope",
             note="full solver: slope of log w along the largest loads (> 0: the proposal's tail is too light)"),
        Name("tail_rate", ("iteration",), "tail rate", note="full solver: tail rate of the law weighed with"),
        Name("negative_weight_fraction", ("iteration",), "negative weight fraction",
             note="full solver, jackknife weights: fraction below 0"),
        Name("starved_fraction", ("iteration",), "starved fraction",
             note="MSTE: grains whose stable interval held no attempted load"),
        *(Name(f"ess_z{z}", ("iteration",), f"mean per-grain effective sample size fraction of the {z}-contact "
               "grains' weights", note=f"full-z: plain (not jackknifed) weights of the grains with z = {z}, "
               "where the mix has them") for z in range(3, 7)),
        *(Name(f"slice_acceptance_z{z}", ("iteration",), f"slice acceptance of the {z}-contact grains",
               note=f"full-z, z = {z}: points accepted over box points drawn by the slice sampler's rejection "
               "(1 for z = 3, 4)") for z in range(3, 7)),
    )),
    Group("Global attributes", "", attrs=(
        Attr("Conventions", "CF-1.8"),
        Attr("title", "edwards_full solution (METHOD, PROTOCOL protocol)"),
        *_PROVENANCE,
        Attr("method", "the method (a name of edwards_full.solver.METHODS: full, msa-1, msa-2, full-z)", True),
        Attr("fabric_protocol", "exact or paper", True),
        Attr("scene", "the scene as a JSON string (Scene.from_json reads it)", True),
        Attr("config", "the solver settings as a JSON string (SolverConfig.from_json reads it)"),
        Attr("n_grains", "grains in the population (integer)", True),
        Attr("seed", "root seed (integer)", True),
        Attr("converged", "1 or 0", True),
        Attr("status", "converged, not-converged, interrupted, failed or stress-target-missed"),
        Attr("message", "what the driver and the checks said"),
        Attr("converged_at", "iteration of convergence, -1 if none"),
        Attr("contraction", "median contraction rate of the residual per iteration (NaN if not measurable)"),
        Attr("mean_F", "<F> in the solver's force units", True),
        Attr("mean_Fx", "<|F_x|> in the solver's force units"),
        Attr("lambda_x", "final Lagrange multiplier lambda_x (0 under a flat rescale)", True),
        Attr("lambda_y", "final Lagrange multiplier lambda_y (0 under a flat rescale)", True),
        Attr("stress_control", "rescale or tilt"),
        Attr("symmetry_model", "the symmetry level of the model of P(F | theta)"),
        Attr("n_pooled_iterations", "iterations pooled after convergence"),
        Attr("n_eff_contacts", "Kish effective number of contacts behind P_f"),
        Attr("residual_norm", RESIDUAL_NORM),
        Attr("mean_t", "full solver: weighted <t> of the last iteration (the proposal's state; a restart reads it)"),
        Attr("var_t", "full solver: weighted variance of t of the last iteration"),
        Attr("u_mean", "full solver: weighted mean of the ray load u = sum_beta F_beta (the mixture proposal's fit)"),
        Attr("u_var", "full solver: weighted variance of u"),
        Attr("k", "full solver: candidate loads per grain"),
        Attr("proposal", "full solver: the proposal of the candidates' t"),
        Attr("coordination", "full-z: the coordination distribution P(z) (JSON; the scene holds it too)"),
        Attr("u_moments_z", "full-z: per z, the weighted mean and variance of u of the last iteration (JSON)"),
    )),
))

# -- the checkpoint -------------------------------------------------------------------------------------
CHECKPOINT: tuple[Group, ...] = (
    Group("Checkpoint", "Written every `checkpoint_every` iterations by `solve(checkpoint=...)`; "
          "`solve(resume=...)` continues it bit for bit.  Variables carry no attributes.", (
        Name("(history)", ("iteration",), "every history variable of the solution file, by the same name"),
        Name("log_cond", ("theta_grid", "x_grid"), "full solver: log p(x | theta) of the law (as log_P_Ftheta)"),
        Name("joint", ("theta_grid", "x_grid"), "full solver: the joint p(x, theta) on the reduced domain"),
        Name("X", ("contact",), "MSTE: |F cos theta| of every contact of the population"),
        Name("Y", ("contact",), "MSTE: |F sin theta| of every contact"),
        Name("q_log", ("q_bin",), "MSTE, paper protocol: log attempted-angle weight per reduced-angle bin"),
        Name("driver_laws", ("law", "residual_bin"), "the last `lag` iterations' P_f on the residual grid (the "
             "residuals of the next iterations compare with them)"),
    ), attrs=(
        Attr("edwards_full_checkpoint", "1"),
        Attr("scene", "the scene (JSON)"), Attr("config", "the settings (JSON)"), Attr("seed", "root seed"),
        Attr("method", "the method"), Attr("rng_state", "the iteration generator's state (JSON)"),
        Attr("lam", "the multipliers (JSON list)"),
        Attr("scale, x_tail, tail_slope, bw, n_eff, x_max, period, symmetry",
             "full solver: the law's fields (bw: the two bandwidths, JSON)"),
        Attr("t_mean, t_var, u_mean, u_var", "full solver: the proposal's state"),
        Attr("driver_state", "the driver's: convergence streak, converged_at, burn-in phase (JSON)"),
        Attr("solver_state", "what the solver carries between steps, e.g. the MSTE's acceptance (JSON)"),
        Attr("u_moments_z", "full-z: the per-z proposal state (JSON)"),
    )),
)

# -- the sample file ------------------------------------------------------------------------------------
_PAIR_SUM = " per separation bin (symmetrised over the pair order)"
SAMPLE: tuple[Group, ...] = _with_bounds((
    Group("pst", "`--stat pst`: P_st on a fine grid.", (
        _coord("pst_s", "load anisotropy s (bin centres)", grid="centres of 200 bins on [-1, 1]", bounds=True),
        _coord("pst_t", "normalised load trace t/<t> (bin centres)", grid="centres of 200 bins on [0, 6]",
               bounds=True, **_norm("t/<t>, <t> the global attribute t_norm (not time)")),
        Name("pst_weight", ("pst_s", "pst_t"), "sum of candidate weights per (s, t/<t>) bin", **IN_GRAINS),
        Name("pst_outside", (), "weight beyond the P_st grid (t/<t> > 6)", **IN_GRAINS),
        Name("P_st_fine", ("pst_s", "pst_t"), "joint PDF of s and t/<t> (normalised over all grains)",
             extra=("t_norm",)),
    )),
    Group("pair", "`--stat pair`: the forces on two contacts of one grain against their angular separation.", (
        _coord("pair_sep", "angular separation of two contacts of one grain, folded to [0, pi]", "radian",
               grid="centres of 45 bins of 4 degrees on [0, pi]", bounds=True),
        _coord("pair_f1", "f = F/<F> of the first contact of the pair", grid="centres of 50 bins on [0, 5]",
               bounds=True, **_norm("F/<F>, <F> the global attribute F_norm")),
        _coord("pair_f2", "f = F/<F> of the second contact of the pair", grid="centres of 50 bins on [0, 5]",
               bounds=True, **_norm("F/<F>, <F> the global attribute F_norm")),
        Name("pair_hist", ("pair_sep", "pair_f1", "pair_f2"),
             "weight of contact pairs per (separation, f1, f2) bin, symmetrised over the pair order "
             "(each grain's 6 pairs carry its weight / 6)", **IN_GRAINS),
        Name("pair_hist_outside", (), "pair weight with f1 or f2 beyond the grid (f > 5)", **IN_GRAINS),
        Name("pair_sum_w", ("pair_sep",), "sum of pair weights w" + _PAIR_SUM, **IN_GRAINS),
        Name("pair_sum_wf1", ("pair_sep",), "sum of w f1" + _PAIR_SUM, **IN_GRAINS),
        Name("pair_sum_wf2", ("pair_sep",), "sum of w f2" + _PAIR_SUM, **IN_GRAINS),
        Name("pair_sum_wf1f1", ("pair_sep",), "sum of w f1^2" + _PAIR_SUM, **IN_GRAINS),
        Name("pair_sum_wf2f2", ("pair_sep",), "sum of w f2^2" + _PAIR_SUM, **IN_GRAINS),
        Name("pair_sum_wf1f2", ("pair_sep",), "sum of w f1 f2" + _PAIR_SUM, **IN_GRAINS),
        Name("pair_mean_f", ("pair_sep",), "<f> of contacts at this separation"),
        Name("pair_var_f", ("pair_sep",), "variance of f at this separation"),
        Name("pair_corr", ("pair_sep",), "force-force correlation coefficient of two contacts of one grain "
             "against their angular separation"),
        Name("pair_crossover", (), "separation where the force-force correlation turns from negative to positive "
             "(linear interpolation between bin centres)", "radian",
             attrs={"paper": "anti-correlation below about 0.4 pi, positive beyond (First Shell discussion)"},
             extra=("in_units_of_pi", "all_sign_changes")),
    )),
    Group("upsilon", "`--stat upsilon`: P(log Upsilon | s, t).", (
        _coord("ups_s", "load anisotropy s (bins of 0.1)", grid="centres of 20 bins on [-1, 1]", bounds=True),
        _coord("ups_t", "normalised load trace t/<t> (bins of 0.25)", grid="centres of 24 bins on [0, 6]",
               bounds=True, **_norm("t/<t>, <t> the global attribute t_norm (not time)")),
        _coord("log_upsilon", "log Upsilon = 0.5 sum_beta log P(F_beta | theta_beta) of a candidate load",
               attrs={"note": "P in inverse force units of the solution's law"},
               grid="centres of 160 bins on [-30, 2]", bounds=True),
        Name("upsilon_weight", ("ups_s", "ups_t", "log_upsilon"), "sum of candidate weights per bin", **IN_GRAINS),
        Name("upsilon_below", ("ups_s", "ups_t"), "weight with log Upsilon below the grid", **IN_GRAINS),
        Name("upsilon_above", ("ups_s", "ups_t"), "weight with log Upsilon above the grid", **IN_GRAINS),
        Name("upsilon_outside", (), "weight beyond the (s, t/<t>) grid (t/<t> > 6)", **IN_GRAINS),
        Name("P_log_upsilon", ("ups_s", "ups_t", "log_upsilon"),
             "conditional PDF P(log Upsilon | s, t/<t>) (NaN where a cell is empty)"),
        Name("mean_log_upsilon", ("ups_s", "ups_t"), "<log Upsilon | s, t/<t>>"),
    )),
    Group("Global attributes", "", attrs=(
        Attr("Conventions", "CF-1.8"), Attr("title", "edwards_full large-sample statistics (METHOD, exact protocol)"),
        *_PROVENANCE,
        Attr("method", "the source solution's method"), Attr("stats", "the statistics, comma-separated"),
        Attr("seed", "root seed (chunk i: SeedSequence(seed).spawn(n)[i])"), Attr("chunk", "grains per chunk"),
        Attr("n_grains_requested", "grains asked for"), Attr("n_grains_done", "grains summed"),
        Attr("n_chunks_done", "chunks summed"), Attr("n_chunks", "chunks asked for"),
        Attr("partial", "1 after an interrupt (the chunks done, in chunk order)"),
        Attr("t_norm", "<t> of t/<t> (the scene's target)"), Attr("F_norm", "<F> of f = F/<F> (the solution's mean_F)"),
        Attr("normalisation", "the normalisation, in words"), Attr("protocol", "how a chunk is drawn, in words"),
        Attr("mean_ess", "mean per-grain ESS fraction of the candidates' weights"),
        Attr("proposal", "full solutions: the proposal ('' otherwise)"),
        Attr("candidates", "full solutions: candidate loads per grain (0 otherwise)"),
        Attr("proposal_u_mean", "the mixture proposal's fitted <u> (NaN otherwise)"),
        Attr("proposal_u_var", "the mixture proposal's fitted var u (NaN otherwise)"),
        Attr("wall_time", "seconds"), Attr("executed_on", "in-process (threads) or the Dask cluster"),
        Attr("solver_warnings", "warning classes, the chunks that raised them and the first message"),
        Attr("source_seed", "the solution's seed"), Attr("source_n_grains", "the solution's grains"),
        Attr("source_converged", "the solution's converged"), Attr("source_scene", "the solution's scene (JSON)"),
        Attr("source_config", "the solution's settings (JSON)"),
        Attr("source_solution", "path of the solution file (the command line)"),
    )),
))

# -- the sweep file -------------------------------------------------------------------------------------
_AX = "(axes)"  # the sweep's dimensions: one per axis of a grid, or ``point`` for a list
SWEEP: tuple[Group, ...] = (
    Group("Axes", "One dimension per axis of a grid (the field's dotted path with `.` -> `_`, e.g. "
          "`stress_ratio`, `fabric_epsilon`, `method`), or one dimension `point` for a list, the fields as "
          "coordinates along it.  Every variable below has these dimensions first.", (
        Name("(axis)", ("(axis)",), "sweep axis FIELD", extra=("field",), coord=True,
             note="the values the specification gives"),
        Name("f", ("f",), "normalised contact force magnitude f = F/<F>", coord=True,
             grid="centres of 200 bins on [0, 8]"),
        Name("fx", ("fx",), "normalised Cartesian force component f_x = |F_x|/<|F_x|>", coord=True,
             grid="centres of 200 bins on [0, 8]"),
    )),
    Group("Forces and fits", "As in the solution file, one per point (NaN where a point has none).", (
        Name("P_f", (_AX, "f"), "PDF of f", required=True),
        Name("P_fx", (_AX, "fx"), "PDF of f_x", required=True),
        Name("(scalars)", (_AX,), "every scalar variable of the solution file, by its name, long_name and units",
             note="mean_F_t1, ratio_wx_Fx, fit_tail_decay, fit_powerlaw_alpha, every fit_<family>_<p> and its _err"),
    )),
    Group("Status and convergence", "What each point's solve said (its solution file's attributes and the last "
          "iteration of its history).  No point is dropped: a failed one has status `failed`, its message, and "
          "NaN values.", (
        Name("converged", (_AX,), "1 where the point converged (and met its stress target)", required=True),
        Name("status", (_AX,), "converged, not-converged, stress-target-missed, interrupted or failed",
             required=True),
        Name("message", (_AX,), "what the driver and the checks said"),
        Name("warnings", (_AX,), "the classes of the warnings the point raised, comma-separated"),
        Name("error", (_AX,), "the class of the error that failed the point (or refused it), empty if none"),
        Name("converged_at", (_AX,), "iteration of convergence, -1 if none"),
        Name("iterations", (_AX,), "fixed-point iterations run", required=True),
        Name("residual_final", (_AX,), "last L1 distance of P_f to the previous iteration"),
        Name("residual_lag_final", (_AX,), "last L1 distance of P_f to lag iterations back"),
        Name("noise_floor_final", (_AX,), "last Monte Carlo noise floor of the residual"),
        Name("ess_final", (_AX,), "last mean per-grain effective sample size fraction"),
        Name("contraction", (_AX,), "median contraction rate of the residual per iteration"),
        Name("lambda_x", (_AX,), "final Lagrange multiplier lambda_x", **PER_FORCE),
        Name("lambda_y", (_AX,), "final Lagrange multiplier lambda_y", **PER_FORCE),
        Name("load_ratio", (_AX,), "<w_x>/<w_y> of the last iteration's grains"),
        Name("target_ratio", (_AX,), "<w_x>/<w_y> of the point's scene (the stress target)"),
        Name("mean_F", (_AX,), "<F> in the solver's force units", **IN_FORCE),
        Name("n_eff_contacts", (_AX,), "Kish effective number of contacts behind P_f"),
        Name("symmetry_model", (_AX,), "the symmetry level of the point's model of P(F | theta)"),
        Name("point_index", (_AX,), "flat index of the point (C order over the axes): its file, its seed"),
        Name("point_seed", (_AX,), "the point's seed: SeedSequence(sweep_seed).spawn(n)[point_index], 63 bits",
             note="with seeds = replica: the child of the point's replica; with seeds = value: the seed field's value",
             required=True),
        Name("start", (_AX,), "the start used: cold, or warm from point N (the predecessor along the first axis)",
             required=True),
        Name("start_index", (_AX,), "the point whose law was the start, -1 for a cold start"),
    )),
    Group("Requested outputs", "Only where the specification's `outputs` names them "
          "(`edwards_full.sweep.outputs.OUTPUTS`): computed from each point's Solution where it is solved; NaN "
          "where a point has none.", (
        Name("f_pooled", ("f_pooled",), "normalised contact force magnitude f = F/<F>", coord=True,
             grid="centres of 160 bins of 0.05 on [0, 8]"),
        Name("P_f_pooled", (_AX, "f_pooled"), "PDF of f: histogram of the pooled grains' weighted contacts",
             note="bins of 0.05 on [0, 8], each point's own <F> (fixedpoint.pf_histogram)"),
        Name("load_ratio_pooled", (_AX,), "<w_x>/<w_y> of the pooled grains"),
        Name("ess_last4", (_AX,), "mean per-grain effective sample size fraction, last 4 iterations"),
        Name("ess_global_last4", (_AX,), "Kish effective sample size fraction of all candidate weights, last 4 "
             "iterations"),
        Name("seconds_to_convergence", (_AX,), "wall time of the solve at its convergence (its last iteration if "
             "none)", "s", note="measured: one of timing_variables"),
    )),
    Group("Measured", "The only names that differ between runs of one specification (`timing_variables`).", (
        Name("wall_time", (_AX,), "wall time of the point (solve and observables)", "s", required=True),
        Name("cpu_time", (_AX,), "CPU time of the process over the point (every thread)", "s",
             note="the cost of a point on a shared machine, where wall time is not"),
        Name("peak_memory", (_AX,), "peak resident memory of the process that ran the point so far", "MiB",
             note="on a Dask worker: that worker's peak (one point at a time)"),
    )),
    Group("Point files", "`SWEEP.points/<point_index>.nc`, written atomically as each point finishes: the "
          "point's solution file (a stub with the attributes only where nothing could be computed) with these "
          "attributes added; `SWEEP.points/sweep.json` records the specification a resume must match.", attrs=(
        Attr("sweep_index", "the point's flat index"), Attr("sweep_values", "the point's field values (JSON)"),
        Attr("sweep_start", "as `start`"), Attr("sweep_start_index", "as `start_index`"),
        Attr("sweep_warnings", "as `warnings`"), Attr("sweep_warning_messages", "the warnings' messages"),
        Attr("sweep_wall_time", "as `wall_time`"), Attr("sweep_cpu_time", "as `cpu_time`"), Attr("sweep_peak_memory", "as `peak_memory`"),
        Attr("sweep_error", "as `error`"), Attr("sweep_output_NAME", "the requested output NAME (a number or an array)"),
        Attr("sweep_output_error", "why the requested outputs are missing from a solved point"),
    )),
    Group("Global attributes", "", attrs=(
        Attr("Conventions", "CF-1.8"), Attr("title", "edwards_full sweep"), Attr("source", "edwards_full VERSION"),
        Attr("history", "edwards-full sweep"), Attr("description", "the specification's description"),
        Attr("spec", "the specification, canonical JSON", True), Attr("sweep_seed", "root seed", True),
        Attr("fields", "the fields varied (JSON list), in axis order"), Attr("grid", "1: a product grid, 0: a list"),
        Attr("warm", "1 for a warm-started sweep"), Attr("n_points", "points"),
        Attr("n_converged", "points converged"), Attr("n_failed", "points failed"),
        Attr("timing_variables", "the measured variables (space-separated)"),
    )),
)

# -- the contact file -------------------------------------------------------------------------------------
_PER_PACKING = " of each packing"
# a packing's units are the engine's: not UDUNITS units, so "1" with a comment saying which (as IN_FORCE)
_IN_KD = {"units": "1", "attrs": {"comment": "a force, in units of the spring constant times the small diameter"}}
_IN_K = {"units": "1", "attrs": {"comment": "a 2D stress (force per length), in units of the spring constant"}}
_IN_D = {"units": "1", "attrs": {"comment": "a length, in units of the small diameter"}}
CONTACTS: tuple[Group, ...] = (
    Group("Contacts", "One entry per contact of every packing (rattlers removed by `edwards-full packings`).", (
        Name("force", ("contact",), "contact force magnitude", required=True,
             attrs={"comment": "a force: for packings in units of the spring constant times the small diameter, "
                               "for other data in the data's own units"}, note="float32"),
        Name("theta", ("contact",), "contact angle: direction from grain_i to grain_j", "radian",
             note="[0, 2 pi); NaN where unknown"),
        Name("grain_i", ("contact",), "id of the first grain (-1 where unknown)", note="unique within a packing"),
        Name("grain_j", ("contact",), "id of the second grain (-1 where unknown)"),
        Name("packing_index", ("contact",), "packing id of the contact", note="a value of the coordinate packing"),
    )),
    Group("Packings", "One value per packing (written by `edwards-full packings`; a contact file from elsewhere "
          "may lack them).  Every packing was checked before it was kept.", (
        _coord("packing", "packing id", grid="0, 1, ... (int32)"),
        Name("pressure", ("packing",), "pressure (sigma_xx + sigma_yy)/2" + _PER_PACKING,
             **_IN_K, note="2D: force per length, contacts only"),
        Name("pressure_target", ("packing",), "target pressure" + _PER_PACKING, **_IN_K),
        Name("pressure_error", ("packing",), "largest relative error of the principal stresses against "
             "their targets" + _PER_PACKING, note="kept below 0.01"),
        Name("stress_xx", ("packing",), "stress sigma_xx" + _PER_PACKING, **_IN_K),
        Name("stress_yy", ("packing",), "stress sigma_yy" + _PER_PACKING, **_IN_K),
        Name("stress_xy", ("packing",), "stress sigma_xy" + _PER_PACKING, **_IN_K),
        Name("Z", ("packing",), "mean contact number of the non-rattler grains" + _PER_PACKING),
        Name("packing_fraction", ("packing",), "area fraction of all grains" + _PER_PACKING),
        Name("rattler_fraction", ("packing",), "fraction of grains removed as rattlers (fewer than 3 contacts, "
             "recursively)" + _PER_PACKING),
        Name("n_grains", ("packing",), "grains in the box" + _PER_PACKING),
        Name("n_contacts", ("packing",), "contacts between non-rattler grains" + _PER_PACKING),
        Name("force_balance", ("packing",), "largest net force on a non-rattler grain over the mean contact "
             "force" + _PER_PACKING, note="kept below 1e-6"),
        Name("seed", ("packing",), "seed of the random start" + _PER_PACKING),
        Name("box_x", ("packing",), "box length along x" + _PER_PACKING, **_IN_D),
        Name("box_y", ("packing",), "box length along y" + _PER_PACKING, **_IN_D),
        Name("n_minimisations", ("packing",), "energy minimisations the packing took" + _PER_PACKING),
        Name("packing_seconds", ("packing",), "seconds to make the packing" + _PER_PACKING, "s"),
    ), attrs=(
        Attr("Conventions", "CF-1.8"), Attr("title", "edwards_full contact forces"),
        *_PROVENANCE, Attr("edwards_full_contacts", "1", required=True),
        Attr("n_contacts", "contacts in the file"), Attr("n_packings", "packings in the file"),
        Attr("engine", "the engine and its version (e.g. LAMMPS 20250722)"),
        Attr("protocol", "how the packings were made, in words"),
        Attr("n_grains_per_packing, pressure_target, stress_ratio, diameter_ratio, spring_constant, minimiser, "
             "seed, n_redrawn, redrawn_seeds, force_tolerance, pressure_tolerance",
             "the protocol's parameters (packings)"),
        Attr("partial", "1 while `packings` runs (the file is rewritten after every packing kept), 0 when done"),
    )),
)

# -- the comparison file ----------------------------------------------------------------------------------
_BOOT = " (bootstrap percentile 2.5 %)", " (bootstrap percentile 97.5 %)", " (bootstrap standard error)"
_BASIC = (" (basic bootstrap interval, lower end: 2 x - percentile 97.5 %)",
          " (basic bootstrap interval, upper end: 2 x - percentile 2.5 %)")
COMPARISON: tuple[Group, ...] = (
    Group("Comparison", "`edwards-full compare`: the data's P_f (f = F/<F> per packing over the subset) against "
          "each solution's; intervals by the bootstrap over packings (over contacts with one packing).", (
        _coord("solution", "label of the solution (its method, or the label given)", grid="one per --solution"),
        _coord("solution2", "label of the solution (second index of the z_* matrices)"),
        _coord("tail_window", "window of f of the tail fit", grid="1.5-4, 1-3"),
        _coord("theta_bin", "contact angle (bin centres)", "radian", grid="centres of 36 bins on [0, 2 pi]"),
        Name("P_f_data", ("f",), "histogram density of the data's f on the solutions' grid", required=True),
        Name("P_f_data_lo", ("f",), "P_f_data" + _BOOT[0]),
        Name("P_f_data_hi", ("f",), "P_f_data" + _BOOT[1]),
        Name("P_f_solution", ("solution", "f"), "P_f of each solution (renormalised on [0, 8])", required=True),
        Name("L1", ("solution",), "L1 distance of P_f, data against solution (with the data's mass beyond f = 8)",
             required=True),
        Name("L1_lo", ("solution",), "L1" + _BASIC[0]),
        Name("L1_hi", ("solution",), "L1" + _BASIC[1]),
        Name("L1_se", ("solution",), "L1" + _BOOT[2]),
        Name("L1_noise_floor", (), "mean L1 of a bootstrap replica against the data: the L1 sampling noise makes"),
        Name("L1_excess", ("solution",), "L1 - L1_noise_floor: what the law's shape adds to the noise",
             note="about 0 (within L1_se) for forces drawn from the solution's own law"),
        Name("KS", ("solution",), "Kolmogorov-Smirnov distance to the solution's CDF (scipy.stats.kstest)",
             required=True),
        Name("KS_lo", ("solution",), "KS" + _BASIC[0]),
        Name("KS_hi", ("solution",), "KS" + _BASIC[1]),
        Name("KS_se", ("solution",), "KS" + _BOOT[2]),
        Name("P_small_data", (), "data's P_f averaged over f < 0.1", required=True),
        Name("P_small_data_lo", (), "P_small_data" + _BOOT[0]),
        Name("P_small_data_hi", (), "P_small_data" + _BOOT[1]),
        Name("P_small_data_se", (), "P_small_data" + _BOOT[2]),
        Name("P_small_solution", ("solution",), "solution's P_f averaged over f < 0.1"),
        Name("tail_rate_data", ("tail_window",), "data's exponential tail rate on the window",
             note="maximum likelihood of an exponential truncated to the window", required=True),
        Name("tail_rate_data_lo", ("tail_window",), "tail_rate_data" + _BOOT[0]),
        Name("tail_rate_data_hi", ("tail_window",), "tail_rate_data" + _BOOT[1]),
        Name("tail_rate_data_se", ("tail_window",), "tail_rate_data" + _BOOT[2]),
        Name("tail_rate_solution", ("solution", "tail_window"), "solution's exponential tail rate on the window",
             note="the same estimator on the solution's P_f"),
        Name("z_L1", ("solution", "solution2"), "(L1 of A - L1 of B) over its paired bootstrap standard error",
             note="negative: A closer"),
        Name("z_KS", ("solution", "solution2"), "(KS of A - KS of B) over its paired bootstrap standard error"),
        Name("z_P_small", ("solution", "solution2"), "(|P_small error| of A - of B) over its paired standard error"),
        Name("z_tail", ("solution", "solution2"), "(|tail rate error| of A - of B), window 1.5-4, over its paired "
             "standard error"),
        Name("P_theta_data", ("theta_bin",), "data's contact-angle density times 2 pi (1 = isotropic)",
             note="only where every angle is known"),
    ), attrs=(
        Attr("Conventions", "CF-1.8"), Attr("title", "edwards_full comparison of measured forces (SUBSET)"),
        *_PROVENANCE, Attr("subset", "all, z4 or z4-pairs", required=True),
        Attr("n_contacts, n_packings", "contacts and packings of the subset"),
        Attr("bootstrap, n_boot, seed, interval", "the bootstrap: units (packings or contacts), replicas, seed"),
        Attr("data_sources, solution_sources, solution_scenes", "where the data and the solutions came from"),
        Attr("tail_windows", "the windows of the tail fit"), Attr("normalisation", "f = F/<F>, in words"),
        Attr("epsilon_data, phi_data", "the data's angle law fitted to 1 + epsilon cos 2(theta - phi) (moments)"),
    )),
)

FILES: dict[str, tuple[Group, ...]] = {"solution": SOLUTION, "checkpoint": CHECKPOINT, "sample": SAMPLE,
                                     "contacts": CONTACTS, "comparison": COMPARISON, "sweep": SWEEP}
_ENTRIES: dict[str, Name] = {n.name: n for f in ("solution", "sample", "contacts", "comparison") for g in FILES[f] for n in g.names}


# -- building variables ---------------------------------------------------------------------------------
def entry(name: str) -> Name:
    """The table's entry for ``name`` (solution or sample file); KeyError names the missing entry."""
    try:
        return _ENTRIES[name]
    except KeyError:
        raise KeyError(f"{name!r} has no entry in edwards_full.schema: add one (a new output variable is "
                       "one entry there plus its computation)") from None


_SWEEP_ENTRIES: dict[str, Name] = {n.name: n for g in SWEEP for n in g.names}


def sweep_entry(name: str) -> Name:
    """The sweep file's entry for ``name``: its own, else the solution file's (its scalars, ``f``, ``fx``)."""
    return _SWEEP_ENTRIES.get(name) or entry(name)


def sweep_variable(name: str, axes: tuple[str, ...], data, **attrs) -> xr.Variable:
    """The sweep file's variable ``name`` over the sweep dimensions ``axes`` (then the entry's own dims)."""
    e = sweep_entry(name)
    own = tuple(d for d in e.dims if d != _AX)
    return xr.Variable(tuple(axes) + own, np.asarray(data),
                       attrs={"long_name": e.long_name, "units": e.units, **e.attrs, **attrs})


def has_entry(name: str) -> bool:
    return name in _ENTRIES


def variable(name: str, data, fmt: Mapping[str, Any] | None = None, **attrs) -> xr.Variable:
    """The variable ``name`` holding ``data``, with the table's dims, long_name, units and attributes.

    ``fmt`` fills the ``{placeholders}`` of the long_name; ``attrs`` are the computed ones (``extra``).
    """
    e = entry(name)
    long_name = e.long_name.format(**fmt) if fmt else e.long_name
    # CF: no fill value on a coordinate (xarray would give every float one)
    encoding = {"_FillValue": None} if e.coord else {}
    units = {"units": e.units} if e.units else {}  # (a bounds variable has its coordinate's)
    return xr.Variable(e.dims, np.asarray(data), attrs={"long_name": long_name, **units, **e.attrs, **attrs},
                       encoding=encoding)


def binned(name: str, edges, centres=None, **attrs) -> dict[str, xr.Variable]:
    """The coordinate ``name`` of bin centres and its CF bounds variable ``<name>_bounds`` (the edges).

    Parameters
    ----------
    edges : array_like, shape (n + 1,)
    centres : array_like, shape (n,), optional
        Default: the midpoints of ``edges``.
    """
    edges = np.asarray(edges, float)
    centres = 0.5 * (edges[1:] + edges[:-1]) if centres is None else np.asarray(centres, float)
    if not entry(name).bounds or centres.shape != (edges.size - 1,):
        raise ValueError(f"{name}: not a binned coordinate of the table, or {centres.size} centres for "
                         f"{edges.size} edges")
    return {name: variable(name, centres, bounds=f"{name}_bounds", **attrs),
            f"{name}_bounds": variable(f"{name}_bounds", np.column_stack([edges[:-1], edges[1:]]))}


def required_variables(file: str = "solution") -> tuple[str, ...]:
    return tuple(n.name for g in FILES[file] for n in g.names if n.required)


def required_attrs(file: str = "solution") -> tuple[str, ...]:
    return tuple(a.name for g in FILES[file] for a in g.attrs if a.required)


# -- the documentation -----------------------------------------------------------------------------------
_FILE_INTRO = {
    "solution": ("The solution file", "Written by `edwards-full solve` / `Solution.to_netcdf` (NetCDF-4, engine "
                 "netCDF4), read by `edwards_full.io.read`, which refuses a file lacking a **required** name."),
    "checkpoint": ("The checkpoint", "Written by `edwards-full solve --checkpoint`, read by `--resume`."),
    "sweep": ("The sweep file", "Written by `edwards-full sweep SWEEP.json --out SWEEP.nc` / "
              "`edwards_full.sweep.run_sweep`: every point of a sweep stacked over the sweep's axes."),
    "contacts": ("The contact file", "Measured contact forces (`edwards_full.contacts`): written by `edwards-full "
                 "packings`, read by `edwards_full.contacts.read` and `edwards-full compare`.  Forces and angles are "
                 "float32, every variable zlib-compressed."),
    "comparison": ("The comparison file", "Written by `edwards-full compare` / `edwards_full.compare.compare`."),
    "sample": ("The sample file", "Written by `edwards-full sample` / `edwards_full.sampling.sample`: fixed-bin "
               "sums over every chunk (float64), each statistic's names below."),
}


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def format_markdown() -> str:
    """``docs/FORMAT.md``: every file's names, from this table."""
    out = ["# File format", "",
           "<!-- generated by `python docs/generate.py` from edwards_full/schema.py: "
           "edit that table, not this file (tests/test_schema.py compares them) -->", "",
           "Every variable has `long_name` and `units` (\"1\" for dimensionless), CF-1.8.  **Bold** names are "
           "required: other tools read them, and they never change.  `{lag}` in a long_name is filled from "
           "the settings.", "",
           "Conventions: every quantity is dimensionless (`units = \"1\"`; angles `radian`, wall time `s`): the "
           "solver has no physical force unit, so a force is in the scene's load units and its `comment` says "
           "so, and a normalised quantity's `comment` names what it is divided by.  Every coordinate of bin "
           "centres has its bin edges in `<name>_bounds` (dims `(<name>, nv)`, named by its `bounds` "
           "attribute, CF cell boundaries).  Coordinates carry no `_FillValue`.  No coordinate is a space or "
           "time axis, so none has an `axis` or `standard_name` (CF reserves `axis` for X, Y, Z, T): `t` is "
           "the load trace, not time (its `comment` says so), and `ds.cf.axes` of cf-xarray is empty.  A "
           "name-guessing tool (cf-xarray's `guess_coord_axis`) would still take `t` for time: do not run "
           "one on these files.", ""]
    for file, groups in FILES.items():
        title, intro = _FILE_INTRO[file]
        out += [f"## {title}", "", intro, ""]
        for g in groups:
            out += [f"### {g.title}", ""]
            if g.intro:
                out += [g.intro, ""]
            if g.names:
                out += ["| name | dims | long_name | units | attributes | grid / note |", "|---|---|---|---|---|---|"]
                for n in g.names:
                    name = f"**`{n.name}`**" if n.required else f"`{n.name}`"
                    if n.coord:
                        name += " (coord)"
                    attrs = ", ".join([f"{k} = {v}" for k, v in n.attrs.items()] + list(n.extra))
                    note = "; ".join(x for x in (n.grid, n.note) if x)
                    out.append(f"| {name} | ({', '.join(n.dims)}) | {_cell(n.long_name)} | {n.units} | "
                               f"{_cell(attrs)} | {_cell(note)} |")
                out.append("")
            if g.attrs:
                out += ["| attribute | value |", "|---|---|"]
                for a in g.attrs:
                    name = f"**`{a.name}`**" if a.required else f"`{a.name}`"
                    out.append(f"| {name} | {_cell(a.meaning)} |")
                out.append("")
    return "\n".join(out).rstrip() + "\n"
