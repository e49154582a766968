"""Combining the point files into one Dataset over the sweep's axes."""
from __future__ import annotations

import json
import os
from typing import Any

import numpy as np
import xarray as xr

from .outputs import OUTPUTS, POOLED_EDGES
from .point import _read_point
from .spec import TIMING_VARIABLES, SweepSpec, _dim_name, points_dir

def _scalar_names() -> tuple[str, ...]:
    """The solution's scalar variables (fits with errors, mean_F_t1, ratio_wx_Fx): one value per point."""
    from ..schema import SOLUTION

    return tuple(n.name for g in SOLUTION for n in g.names if n.dims == () and not n.coord)


#: (name, dtype, fill): a point's global attributes carried over as variables
_ATTR_VARS = (("converged", np.int8, 0), ("status", object, ""), ("message", object, ""),
              ("converged_at", np.int64, -1), ("contraction", float, np.nan), ("mean_F", float, np.nan),
              ("lambda_x", float, np.nan), ("lambda_y", float, np.nan), ("n_eff_contacts", float, np.nan),
              ("symmetry_model", object, ""))


def _point_values(ds: xr.Dataset, outputs: tuple[str, ...] = ()) -> dict[str, Any]:
    """What the combined file keeps of one point file (and the requested ``outputs``)."""
    a = ds.attrs
    out: dict[str, Any] = {}
    nan200 = np.full(200, np.nan)
    out["P_f"] = ds["P_f"].values if "P_f" in ds else nan200
    out["P_fx"] = ds["P_fx"].values if "P_fx" in ds else nan200
    for n in _scalar_names():
        out[n] = float(ds[n].values) if n in ds else np.nan
    for n, dtype, fill in _ATTR_VARS:
        v = a.get(n, fill)
        out[n] = str(v) if dtype is object else v
    if "iteration" in ds.coords:
        h = {k: ds[k].values for k in ("residual", "residual_lag", "noise_floor", "ess", "mean_w_x", "mean_w_y")
             if k in ds}
        out["iterations"] = int(ds.sizes["iteration"])
        out["residual_final"] = float(h["residual"][-1])
        out["residual_lag_final"] = float(h["residual_lag"][-1])
        out["noise_floor_final"] = float(h["noise_floor"][-1])
        out["ess_final"] = float(h["ess"][-1])
        out["load_ratio"] = float(h["mean_w_x"][-1] / h["mean_w_y"][-1])
    else:
        out.update(iterations=0, residual_final=np.nan, residual_lag_final=np.nan, noise_floor_final=np.nan,
                   ess_final=np.nan, load_ratio=np.nan)
    stress = json.loads(a["scene"])["stress"]
    out["target_ratio"] = float(stress["w_x"]) / float(stress["w_y"])
    out["point_seed"] = int(a["seed"])
    out["point_index"] = int(a["sweep_index"])
    out["start"] = str(a["sweep_start"])
    out["start_index"] = int(a["sweep_start_index"])
    out["warnings"] = str(a["sweep_warnings"])
    out["error"] = str(a.get("sweep_error", ""))
    out["wall_time"] = float(a["sweep_wall_time"])
    out["cpu_time"] = float(a.get("sweep_cpu_time", np.nan))
    out["peak_memory"] = float(a["sweep_peak_memory"])
    for n in outputs:
        v = a.get(f"sweep_output_{n}")
        out[n] = OUTPUTS[n].fill() if v is None else (np.asarray(v, float).reshape(OUTPUTS[n].shape)
                                                     if OUTPUTS[n].shape else float(np.asarray(v).reshape(())))
    return out


def timing_variables(spec: SweepSpec) -> tuple[str, ...]:
    """The combined file's measured variables: :data:`TIMING_VARIABLES` and the measured requested outputs."""
    return TIMING_VARIABLES + tuple(n for n in spec.outputs if OUTPUTS[n].measured)


def combine(spec: SweepSpec, datasets: list[xr.Dataset], warm: bool = False) -> xr.Dataset:
    """Stack the point datasets (by index) into one Dataset whose dimensions are the sweep axes.

    Every variable is named as in :data:`edwards_full.schema.SWEEP` (``P_f`` over the axes and ``f``,
    each fit and its error, ``converged``, ``status``, ``iterations``, ...).
    """
    from .. import __version__
    from ..schema import GRIDS, sweep_variable

    rows = [_point_values(ds, spec.outputs) for ds in datasets]
    shape, dims = spec.shape, spec.dims
    variables: dict[str, xr.Variable] = {}
    for name in rows[0]:
        col = [r[name] for r in rows]
        if isinstance(col[0], np.ndarray):
            data = np.stack(col).reshape(shape + col[0].shape)
        elif isinstance(col[0], str):
            data = np.array(col, dtype=object).reshape(shape)
        else:
            data = np.asarray(col).reshape(shape)
        variables[name] = sweep_variable(name, dims, data)
    centres = {k: 0.5 * (GRIDS[e][1:] + GRIDS[e][:-1]) for k, e in (("f", "f_edges"), ("fx", "fx_edges"))}
    if "P_f_pooled" in spec.outputs:
        centres["f_pooled"] = 0.5 * (POOLED_EDGES[1:] + POOLED_EDGES[:-1])
    coords: dict[str, Any] = {k: sweep_variable(k, (), v) for k, v in centres.items()}
    if spec.grid:
        for f, d, v in zip(spec.fields, dims, spec.values):
            coords[d] = xr.Variable((d,), np.asarray(v), attrs={"long_name": f"sweep axis {f}", "units": "1",
                                                                 "field": f})
    else:
        coords["point"] = xr.Variable(("point",), np.arange(spec.n_points),
                                      attrs={"long_name": "point of the sweep's list", "units": "1"})
        for a, f in enumerate(spec.fields):
            coords[_dim_name(f)] = xr.Variable(("point",), np.asarray([row[a] for row in spec.values]),
                                               attrs={"long_name": f"sweep field {f}", "units": "1", "field": f})
    status = variables["status"].values.ravel()
    attrs = {
        "Conventions": "CF-1.8", "title": "edwards_full sweep", "source": f"edwards_full {__version__}",
        "history": "edwards-full sweep", "description": spec.description, "spec": spec.to_json(),
        "sweep_seed": int(spec.seed), "fields": json.dumps(list(spec.fields)), "grid": int(spec.grid),
        "warm": int(bool(warm)), "n_points": int(spec.n_points),
        "n_converged": int(np.sum(status == "converged")), "n_failed": int(np.sum(status == "failed")),
        "timing_variables": " ".join(timing_variables(spec)),
    }
    return xr.Dataset(variables, coords=coords, attrs=attrs)


def collect(spec: SweepSpec, out: str | os.PathLike, warm: bool = False) -> xr.Dataset:
    """The combined dataset of the points finished so far (a running or interrupted sweep); the others
    have status ``pending`` and NaN values.  Writes nothing."""
    pdir = points_dir(out)
    dss = []
    for p in spec.points():
        f = pdir / f"{p.index}.nc"
        if f.exists():
            dss.append(_read_point(f))
        else:
            dss.append(xr.Dataset(attrs={"converged": 0, "status": "pending", "message": "not solved yet",
                                         "scene": spec.scene_json(p), "seed": spec.seed_of(p),
                                         "sweep_index": p.index, "sweep_start": "", "sweep_start_index": -1,
                                         "sweep_warnings": "", "sweep_wall_time": np.nan, "sweep_cpu_time": np.nan,
                                         "sweep_peak_memory": np.nan}))
    return combine(spec, dss, warm=warm)


