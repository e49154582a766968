"""Reading and writing files, one codec per stored object (no physics here).

- the solution file: :func:`write` (atomic), :func:`read` (refuses, naming the reason, a file that
  is not a solution); its names are :mod:`edwards_full.schema`'s, its contents
  :func:`edwards_full.dataset.build_dataset`'s;
- the law P(F | theta): :func:`density_variables` / :func:`density_from_dataset` in a solution
  file, :func:`density_to_checkpoint` / :func:`density_from_checkpoint` in a checkpoint, and
  :func:`read_law` (the law with its multipliers and proposal moments);
- the checkpoint: :func:`write_checkpoint` / :func:`read_checkpoint` (the solver's state by its
  own codec, ``state.to_checkpoint()`` / ``Solver.state_from_checkpoint``).
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import xarray as xr

from .density import DensityEstimate
from .errors import NotASolutionError
from .scene import Scene, Symmetry
from .schema import binned, required_attrs, required_variables, variable
from .solver import METHODS, SolutionLaw

__all__ = ["write", "read", "density_from_dataset", "NotASolutionError",
           "REQUIRED_VARS", "REQUIRED_ATTRS", "check_writable", "density_variables", "density_to_checkpoint",
           "density_from_checkpoint", "read_law", "write_checkpoint", "read_checkpoint"]

#: the names other tools rely on (edwards_full.schema marks them required)
REQUIRED_VARS = required_variables("solution")
REQUIRED_ATTRS = required_attrs("solution")


def __getattr__(name: str):
    if name == "build_dataset":  # moved to edwards_full.dataset (observables -> Dataset); io only reads and writes
        from .dataset import build_dataset

        return build_dataset
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def check_writable(path: str | os.PathLike) -> Path:
    """Fail early, naming the problem, if ``path`` cannot be written."""
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    if p.exists() and p.is_dir():
        raise OSError(f"output path {p} is a directory")
    if not parent.exists():
        raise OSError(f"output directory {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise OSError(f"output directory {parent} is not writable")
    if p.exists() and not os.access(p, os.W_OK):
        raise OSError(f"output file {p} is not writable")
    return p


def write(ds: xr.Dataset, path: str | os.PathLike) -> Path:
    """Write atomically (temporary file, then rename): a crash never leaves half a file."""
    p = check_writable(path)
    tmp = p.with_name(p.name + ".part")
    ds.to_netcdf(tmp, engine="netcdf4", format="NETCDF4")
    os.replace(tmp, p)
    return p


def read(path: str | os.PathLike) -> xr.Dataset:
    """Open a solution file, refusing (with the reason) anything that is not one.

    Raises
    ------
    NotASolutionError
        If the file is missing, unreadable, not NetCDF, or lacks a required name.
    """
    p = Path(path)
    if not p.exists():
        raise NotASolutionError(f"{p}: no such file")
    try:
        ds = xr.open_dataset(p, engine="netcdf4")
    except Exception as err:  # netCDF4 raises OSError, xarray ValueError, ...
        raise NotASolutionError(f"{p} is not a NetCDF file readable by xarray ({type(err).__name__}: {err})") from None
    ds.load()
    ds.close()
    missing_v = [n for n in REQUIRED_VARS if n not in ds.variables]
    missing_a = [n for n in REQUIRED_ATTRS if n not in ds.attrs]
    if missing_v or missing_a:
        raise NotASolutionError(f"{p} is not an edwards_full solution: missing "
                                + ", ".join([f"variable {n}" for n in missing_v] + [f"attribute {n}" for n in missing_a]))
    if ds.attrs["method"] not in METHODS:
        raise NotASolutionError(f"{p}: unknown method {ds.attrs['method']!r}")
    return ds


# -- codec: the law P(F | theta) -------------------------------------------------------------------
# Two vocabularies, one estimate: a solution file keeps the fields as attributes of the variable
# log_P_Ftheta (the joint law is not stored: exp(log_cond) stands in for it), a checkpoint as
# global attributes beside the variables log_cond and joint (a resumed run needs the joint too).
def density_variables(dens: DensityEstimate) -> dict[str, xr.Variable]:
    """The solution file's variables of a law: coordinates ``x_grid``, ``theta_grid`` and ``log_P_Ftheta``."""
    return {
        **binned("x_grid", dens.x_edges, dens.x_centers),
        **binned("theta_grid", dens.theta_edges, dens.theta_centers),
        "log_P_Ftheta": variable("log_P_Ftheta", dens.log_cond, symmetry=dens.symmetry.level,
                                 density_scale=dens.scale, x_tail=dens.x_tail, tail_slope=dens.tail_slope,
                                 bandwidth_x=dens.bandwidth[0], bandwidth_theta=dens.bandwidth[1], n_eff=dens.n_eff,
                                 x_max=float(dens.x_edges[-1]), period=float(dens.theta_edges[-1])),
    }


def density_from_dataset(ds: xr.Dataset) -> DensityEstimate:
    """Rebuild the solution's P(F | theta) (the law Upsilon is computed from)."""
    if "log_P_Ftheta" not in ds:
        raise NotASolutionError("solution has no log_P_Ftheta (written by an older version?)")
    v = ds["log_P_Ftheta"]
    a = v.attrs
    log_cond = np.asarray(v.values, float)
    return DensityEstimate.on_grid(Symmetry(str(a["symmetry"])), a["density_scale"], a["x_max"], a["period"],
                                   log_cond, np.exp(log_cond), a["x_tail"], a["tail_slope"],
                                   (a["bandwidth_x"], a["bandwidth_theta"]), a["n_eff"])


def density_to_checkpoint(dens: DensityEstimate) -> tuple[dict, dict]:
    """A checkpoint's variables (``log_cond``, ``joint``) and global attributes of a law."""
    data = {"log_cond": (("theta_grid", "x_grid"), dens.log_cond), "joint": (("theta_grid", "x_grid"), dens.joint)}
    attrs = dict(scale=dens.scale, x_tail=dens.x_tail, tail_slope=dens.tail_slope,
                 bw=json.dumps(list(dens.bandwidth)), n_eff=dens.n_eff, x_max=float(dens.x_edges[-1]),
                 period=float(dens.theta_edges[-1]), symmetry=dens.symmetry.level)
    return data, attrs


def density_from_checkpoint(ds: xr.Dataset) -> DensityEstimate:
    """The law of a checkpoint (:func:`density_to_checkpoint`)."""
    a = ds.attrs
    return DensityEstimate.on_grid(Symmetry(a["symmetry"]), a["scale"], a["x_max"], a["period"],
                                   ds["log_cond"].values, ds["joint"].values, a["x_tail"], a["tail_slope"],
                                   json.loads(a["bw"]), a["n_eff"])


def read_law(ds: xr.Dataset) -> SolutionLaw:
    """The stored law of a solution dataset: P(F | theta), multipliers, proposal moments (NaN if absent)."""
    a = ds.attrs
    return SolutionLaw(density_from_dataset(ds), (float(a.get("lambda_x", 0.0)), float(a.get("lambda_y", 0.0))),
                       float(a.get("mean_t", np.nan)), float(a.get("var_t", np.nan)),
                       float(a.get("u_mean", np.nan)), float(a.get("u_var", np.nan)))


# -- codec: checkpoints -------------------------------------------------------------------------------
def write_checkpoint(path, solver, scene: Scene, config, seed: int, state, history: dict,
                     rng: np.random.Generator) -> Path:
    """A resumable checkpoint: the history, the generator's state and the solver's state (its codec)."""
    n_it = len(history["residual"])
    data = {k: ("iteration", np.asarray(v, float)) for k, v in history.items() if len(v) == n_it}
    attrs = {"edwards_full_checkpoint": 1, "scene": scene.to_json(), "config": config.to_json(),
             "seed": int(seed), "method": config.method, "rng_state": json.dumps(rng.bit_generator.state),
             "lam": json.dumps(np.asarray(state.lam).tolist())}
    state_data, state_attrs = state.to_checkpoint()
    data.update(state_data)
    attrs.update(state_attrs)
    return write(xr.Dataset(data, attrs=attrs), path)


def read_checkpoint(path, solver, scene: Scene, config, seed: int):
    """``(state, history, rng_state)`` of a checkpoint; refuses one written for another scene, config or seed."""
    from .config import SolverConfig

    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"checkpoint {p} does not exist")
    with xr.open_dataset(p, engine="netcdf4") as ds:
        ds.load()
    a = ds.attrs
    if not a.get("edwards_full_checkpoint"):
        raise ValueError(f"{p} is not an edwards_full checkpoint")

    def physics(cfg_json: str) -> str:  # how long to run may change on resume; nothing else may
        return SolverConfig.from_json(cfg_json).replace(max_iter=1, min_iter=1).to_json()

    if a["scene"] != scene.to_json() or physics(a["config"]) != physics(config.to_json()) \
            or int(a["seed"]) != int(seed):
        raise ValueError(f"checkpoint {p} was written for another scene, config or seed")
    history = {k: [float(x) for x in ds[k].values] for k in ds.data_vars if ds[k].dims == ("iteration",)}
    state = solver.state_from_checkpoint(ds, np.asarray(json.loads(a["lam"]), float))
    return state, history, json.loads(a["rng_state"])
