"""The conventions of the solution files, for a study's own NetCDF file (CF-1.8 and provenance).

A study describes its variables (``long_name``, ``units``, an optional ``comment``) and gives the
bin edges of its binned coordinates; :func:`finish` writes them in, adds the CF ``bounds``
variables, drops fill values from coordinates and adds the provenance attributes of every file the
package writes (``history``, ``date_created``, ``source``, ``software``, ``references``, ...:
:mod:`edwards_full.provenance`).  A variable left undescribed is an error, so a new output cannot
ship without its units.

Files written before these conventions are brought to them in place, data unchanged (the history
keeps the command that made them)::

    python -m studies.conventions data/k_bias.nc data/k_bias_stratified.nc data/pair_correlation.nc
"""
from __future__ import annotations

import sys
from pathlib import Path
from typing import Mapping

import numpy as np
import xarray as xr

from edwards_full import provenance
from edwards_full.schema import BOUNDS_DIM

__all__ = ["finish", "Describe", "upgrade"]

#: name -> (long_name, units) or (long_name, units, comment)
Describe = Mapping[str, tuple]


def finish(ds: xr.Dataset, *, title: str, made_by: str, study: str, describe: Describe,
           bins: Mapping[str, np.ndarray] | None = None) -> xr.Dataset:
    """``ds`` with CF attributes, bounds and provenance (a new Dataset; the data are not copied).

    Parameters
    ----------
    title : str
    made_by : str
        The command line that made the file (``history``).
    study : str
        The study's module path (``studies/k_bias.py``), appended to ``source``.
    describe : mapping
        Every variable and coordinate: ``(long_name, units[, comment])``.
    bins : mapping, optional
        Binned coordinate -> its edges, shape (n + 1,): a ``<name>_bounds`` variable is added.
    """
    ds = ds.copy()
    for name, entry in (bins or {}).items():
        edges = np.asarray(entry, float)
        if edges.shape != (ds.sizes[name] + 1,):
            raise ValueError(f"{name}: {edges.size} edges for {ds.sizes[name]} bins")
        ds = ds.assign_coords({f"{name}_bounds": ((name, BOUNDS_DIM), np.column_stack([edges[:-1], edges[1:]]),
                                                  {"long_name": f"bin edges of {name} (lower, upper)"})})
        ds[name].attrs["bounds"] = f"{name}_bounds"
    for name in list(ds.variables):
        if name.endswith("_bounds") and name[:-len("_bounds")] in ds.coords:
            continue
        if name not in describe:
            raise ValueError(f"{study}: variable {name!r} has no long_name/units: describe it")
        long_name, units, *comment = describe[name]
        ds[name].attrs.update(long_name=long_name, units=units, **({"comment": comment[0]} if comment else {}))
    for name in ds.coords:
        ds[name].encoding["_FillValue"] = None  # CF: no fill value on a coordinate
    prov = provenance.attrs(made_by)
    prov["source"] = f"{prov['source']}, {study}"
    ds.attrs = {"Conventions": "CF-1.8", "title": title, **{k: v for k, v in ds.attrs.items()
                                                           if k not in ("command", "source", "title")}, **prov}
    return ds


def upgrade(path: str | Path) -> Path:
    """Bring a study file written before these conventions to them, in place (data unchanged)."""
    from . import k_bias, pair_correlation

    path = Path(path)
    with xr.open_dataset(path, engine="netcdf4") as ds:
        ds.load()
    before = ds.attrs.get("command") or f"(command unrecorded: {ds.attrs.get('source', '?')})"
    made_by = f"python -m studies.conventions {path} (metadata brought to CF-1.8; data unchanged)"
    if "L1_to_largest_k" in ds:
        out = k_bias.conventions(ds, made_by)
    elif any(v.startswith("pair_corr_") for v in ds.data_vars):
        out = pair_correlation.conventions(ds, made_by)
    else:
        raise ValueError(f"{path}: not a k_bias or pair_correlation study file")
    out.attrs["history"] = f"(date unrecorded): {before}\n{out.attrs['history']}"
    tmp = path.with_name(path.name + ".part")
    out.to_netcdf(tmp, engine="netcdf4")
    tmp.replace(path)
    return path


if __name__ == "__main__":
    for p in sys.argv[1:]:
        print(f"upgraded {upgrade(p)}")
