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
from .errors import CheckpointError, NotASolutionError, OutputError
from .scene import Scene, Symmetry
from .schema import binned, required_attrs, required_variables, variable
from .solver import METHODS, SolutionLaw

__all__ = ["write", "read", "density_from_dataset", "NotASolutionError",
           "REQUIRED_VARS", "REQUIRED_ATTRS", "check_writable", "check_directory", "check_outputs",
           "open_checkpoint", "check_checkpoint", "CheckpointError", "OutputError", "density_variables", "density_to_checkpoint",
           "density_from_checkpoint", "read_law", "write_checkpoint", "read_checkpoint"]

#: the names other tools rely on (edwards_full.schema marks them required)
REQUIRED_VARS = required_variables("solution")
REQUIRED_ATTRS = required_attrs("solution")


def __getattr__(name: str):
    if name == "build_dataset":  # moved to edwards_full.dataset (observables -> Dataset); io only reads and writes
        from .dataset import build_dataset

        return build_dataset
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def check_writable(path: str | os.PathLike, what: str = "output") -> Path:
    """Fail early, naming the problem, if ``path`` cannot be written (:class:`OSError`, one line)."""
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    if p.exists() and p.is_dir():
        raise OSError(f"{what} path {p} is a directory")
    if not parent.exists():
        above = next((a for a in parent.parents if a.exists()), None)
        if above is not None and not above.is_dir():
            raise OSError(f"{what} directory {parent} cannot exist: {above} is a file")
        raise OSError(f"{what} directory {parent} does not exist")
    if not parent.is_dir():
        raise OSError(f"{what} directory {parent} is not a directory (it is a file)")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OSError(f"{what} directory {parent} is not writable")
    if p.exists() and not os.access(p, os.W_OK):
        raise OSError(f"{what} file {p} is not writable")
    return p


def check_directory(path: str | os.PathLike, what: str = "figures") -> Path:
    """Fail early if ``path`` cannot be (created and) written as a directory; creates nothing."""
    p = Path(path)
    if p.exists():
        if not p.is_dir():
            raise OSError(f"{what} directory {p} is a file")
        if not os.access(p, os.W_OK | os.X_OK):
            raise OSError(f"{what} directory {p} is not writable")
        return p
    above = next((a for a in p.parents if a.exists()), Path("."))
    if not above.is_dir():
        raise OSError(f"{what} directory {p} cannot be created: {above} is a file")
    if not os.access(above, os.W_OK | os.X_OK):
        raise OSError(f"{what} directory {p} cannot be created: {above} is not writable")
    return p


def _same(a: Path, b: Path) -> bool:
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def check_outputs(outputs: dict, inputs: dict | None = None, directories: dict | None = None) -> dict[str, Path]:
    """Every output of a command checked before any work (:class:`OSError`, one line).

    Parameters
    ----------
    outputs : dict
        Flag -> file path (None: not given).  Each must be writable (:func:`check_writable`).
    inputs : dict, optional
        Flag -> a path the command reads.  No output may be one of them (resolved paths, hard links):
        writing would destroy the input.
    directories : dict, optional
        Flag -> an output directory (figures): creatable and writable (:func:`check_directory`);
        no file output may lie where a directory goes, nor be one of the inputs.

    Returns
    -------
    dict
        Flag -> Path of the outputs given.
    """
    outs = {k: Path(v) for k, v in outputs.items() if v is not None}
    ins = {k: Path(v) for k, v in (inputs or {}).items() if v is not None}
    dirs = {k: Path(v) for k, v in (directories or {}).items() if v is not None}
    for flag, p in outs.items():
        check_writable(p, flag)
    for flag, p in dirs.items():
        check_directory(p, flag)
    names = list(outs.items()) + list(dirs.items())
    for i, (fa, a) in enumerate(names):
        for fi, b in ins.items():
            if _same(a, b):
                raise OSError(f"{fa} {a} is the input {fi} {b}: writing it would destroy the input; "
                              "choose another path")
        for fb, b in names[i + 1:]:
            if _same(a, b):
                raise OSError(f"{fa} {a} and {fb} {b} are the same path: one would overwrite the other")
    return outs


#: errno values of a full disk, a file-size limit and an exceeded quota
_FULL = {28: "no space left on the device", 27: "the file-size limit was reached", 122: "the disk quota is exceeded"}


def _write_failure(p: Path, tmp: Path, err: BaseException) -> str:
    import errno as _errno
    import shutil

    code = getattr(err, "errno", None)
    why = _FULL.get(code) if code is not None else None
    try:
        free = shutil.disk_usage(p.parent if str(p.parent) else ".").free
        space = f"{free / 1e6:.1f} MB free there"
    except OSError:
        space = "free space unknown"
    if why is None:
        text = str(err)
        if "HDF error" in text or isinstance(err, RuntimeError) or code in (_errno.EIO,):
            why = "the disk is full or a file-size limit was reached (NetCDF: " + text.strip() + ")"
        else:
            why = f"{type(err).__name__}: {text}"
    kept = f"{p} keeps its previous contents" if p.exists() else f"{p} was not created"
    return f"could not write {p}: {why} ({space}); nothing was replaced: {kept}"


def write(ds: xr.Dataset, path: str | os.PathLike, encoding: dict | None = None) -> Path:
    """Write atomically (a temporary ``.part`` beside it, then rename): a crash never leaves half a file.

    A failed write (a full disk, a file-size limit, an interrupt) removes the ``.part`` and leaves
    ``path`` as it was; :class:`~edwards_full.errors.OutputError` says why and where.  ``encoding`` is
    xarray's per-variable encoding (e.g. compression), as for ``Dataset.to_netcdf``.
    """
    p = check_writable(path)
    tmp = p.with_name(p.name + ".part")
    try:
        ds.to_netcdf(tmp, engine="netcdf4", format="NETCDF4", encoding=encoding)
        os.replace(tmp, p)
    except BaseException as err:
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            pass
        if isinstance(err, (OSError, RuntimeError)) and not isinstance(err, OutputError):
            raise OutputError(_write_failure(p, tmp, err)) from None
        raise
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
                     rng: np.random.Generator, driver: dict | None = None) -> Path:
    """A resumable checkpoint: the history, the generator's state, the solver's state (its codec) and the
    driver's (the last laws P_f the residuals compare with, the convergence streak, the burn-in phase:
    :meth:`edwards_full.fixedpoint.FixedPointDriver.run`), so that a resumed run is the uninterrupted one."""
    n_it = len(history["residual"])
    data = {k: ("iteration", np.asarray(v, float)) for k, v in history.items() if len(v) == n_it}
    attrs = {"edwards_full_checkpoint": 1, "scene": scene.to_json(), "config": config.to_json(),
             "seed": int(seed), "method": config.method, "rng_state": json.dumps(rng.bit_generator.state),
             "lam": json.dumps(np.asarray(state.lam).tolist())}
    if driver is not None:
        laws = driver.get("laws", [])
        if laws:
            data["driver_laws"] = (("law", "residual_bin"), np.asarray(laws, float))
        attrs["driver_state"] = json.dumps({k: v for k, v in driver.items() if k != "laws"})
    attrs["solver_state"] = json.dumps(solver.solver_state())
    state_data, state_attrs = state.to_checkpoint()
    data.update(state_data)
    attrs.update(state_attrs)
    return write(xr.Dataset(data, attrs=attrs), path)


def open_checkpoint(path) -> xr.Dataset:
    """A checkpoint's contents, refusing (:class:`CheckpointError`, naming why) a file that is none."""
    p = Path(path)
    if not p.exists():
        raise CheckpointError(f"checkpoint {p} does not exist")
    if p.is_dir():
        raise CheckpointError(f"checkpoint {p} is a directory")
    try:
        with xr.open_dataset(p, engine="netcdf4") as ds:
            ds.load()
    except Exception as err:  # netCDF4 raises OSError, xarray ValueError, ... (truncated, not NetCDF)
        raise CheckpointError(f"checkpoint {p} is not a readable NetCDF file (truncated or damaged?): "
                              f"{type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}") from None
    a = ds.attrs
    if not a.get("edwards_full_checkpoint"):
        what = "a solution file" if "method" in a and "P_f" in ds else "not an edwards_full checkpoint"
        raise CheckpointError(f"{p} is {what}, not a checkpoint (write one with --checkpoint)")
    missing = [k for k in ("scene", "config", "seed", "rng_state", "lam") if k not in a]
    if missing or "residual" not in ds:
        raise CheckpointError(f"checkpoint {p} is damaged: missing {', '.join(missing or ['residual'])}")
    try:
        state = json.loads(a["rng_state"])
        bg = getattr(np.random, state["bit_generator"])()
        bg.state = state
        json.loads(a["lam"])
        json.loads(a.get("driver_state", "{}"))
        json.loads(a.get("solver_state", "{}"))
    except (ValueError, TypeError, KeyError, AttributeError) as err:
        raise CheckpointError(f"checkpoint {p} has a corrupt generator or solver state ({type(err).__name__}: "
                              f"{err})") from None
    return ds


def check_checkpoint(ds: xr.Dataset, path, scene: Scene, config, seed: int) -> None:
    """Refuse (:class:`CheckpointError`) a checkpoint written for another scene, method, config or seed,
    naming what differs.  How long to run (``max_iter``, ``min_iter``) may change on resume; nothing else."""
    from .config import SolverConfig

    a = ds.attrs
    try:
        theirs = SolverConfig.from_json(a["config"])
        their_scene = Scene.from_json(a["scene"])
        their_seed = int(a["seed"])
    except (ValueError, TypeError) as err:
        raise CheckpointError(f"checkpoint {path} is damaged: {err}") from None
    diff = []
    if their_seed != int(seed):
        diff.append(f"seed {their_seed}, not {seed}")
    if theirs.method != config.method:
        diff.append(f"method {theirs.method}, not {config.method}")
    if their_scene != scene:
        mine, other = scene.to_dict(), their_scene.to_dict()
        fields = [f"{k} {json.dumps(other[k])}" for k in mine if mine[k] != other[k]]
        diff.append("another scene (" + "; ".join(fields) + ")")
    a_cfg = theirs.replace(max_iter=1, min_iter=1, method=config.method)
    b_cfg = config.replace(max_iter=1, min_iter=1)
    if a_cfg != b_cfg:
        da, db = json.loads(a_cfg.to_json()), json.loads(b_cfg.to_json())
        diff.append("another config (" + ", ".join(f"{k} {da[k]!r}, not {db[k]!r}" for k in da if da[k] != db.get(k))
                    + ")")
    if diff:
        raise CheckpointError(f"checkpoint {path} was written for {'; '.join(diff)}: resume with the run's "
                              "own settings, or start afresh")


def read_checkpoint(path, solver, scene: Scene, config, seed: int, ds: xr.Dataset | None = None):
    """``(state, history, rng_state, driver, solver_state)`` of a checkpoint; refuses one of another run."""
    ds = open_checkpoint(path) if ds is None else ds
    check_checkpoint(ds, path, scene, config, seed)
    a = ds.attrs
    history = {k: [float(x) for x in ds[k].values] for k in ds.data_vars if ds[k].dims == ("iteration",)}
    try:
        state = solver.state_from_checkpoint(ds, np.asarray(json.loads(a["lam"]), float))
    except (KeyError, ValueError, TypeError) as err:
        raise CheckpointError(f"checkpoint {path} lacks the solver's state ({type(err).__name__}: {err})") from None
    driver = json.loads(a["driver_state"]) if "driver_state" in a else None
    if driver is not None:
        driver["laws"] = [np.asarray(r, float) for r in ds["driver_laws"].values] if "driver_laws" in ds else []
    return state, history, json.loads(a["rng_state"]), driver, json.loads(a.get("solver_state", "{}"))
