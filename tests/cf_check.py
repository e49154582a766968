"""The CF conventions a file of the package keeps, checked with cf-xarray and its UDUNITS registry (pint).

:func:`check_file` returns the list of problems of one NetCDF file (empty when it keeps them):

- ``Conventions`` is CF-1.x; ``history``, ``date_created``, ``references`` (the paper's DOI) present;
- every variable but a bounds variable has ``long_name`` and ``units``, the units parse in
  cf-xarray's UDUNITS registry and are dimensionless or a time (``s``): no "force" (undefined),
  no "grains" (which UDUNITS reads as a mass, 64.8 mg);
- every coordinate of bin centres (``bins``: the schema's binned coordinates, or any given) has a
  bounds variable that cf-xarray finds, of shape (n, 2), contiguous, holding its centre;
- no coordinate has a ``_FillValue`` (read with netCDF4 itself: xarray hides it);
- cf-xarray identifies no space or time axis or coordinate (``ds.cf.axes``, ``ds.cf.coordinates``)
  and xarray decodes no variable as a time.
"""
from __future__ import annotations

from pathlib import Path
from typing import Iterable

import netCDF4
import numpy as np
import xarray as xr

from edwards_full import provenance, schema


def _binned_in_schema() -> set[str]:
    return {n.name for f in ("solution", "sample") for g in schema.FILES[f] for n in g.names if n.bounds}


def check_file(path: str | Path, bins: Iterable[str] | None = None) -> list[str]:
    import cf_xarray  # noqa: F401 - registers the .cf accessor
    from cf_xarray.units import units as udunits
    from pint.errors import UndefinedUnitError

    problems: list[str] = []
    with xr.open_dataset(path, engine="netcdf4") as ds:
        ds.load()
    a = ds.attrs
    if not str(a.get("Conventions", "")).startswith("CF-1."):
        problems.append(f"Conventions = {a.get('Conventions')!r}")
    for k in ("history", "date_created", "references", "title", "source"):
        if not a.get(k):
            problems.append(f"no global attribute {k}")
    if provenance.DOI not in str(a.get("references", "")):
        problems.append("references lack the paper's DOI")
    bounds_vars = {b for v in ds.variables for b in [ds[v].attrs.get("bounds")] if b}
    for name in ds.variables:
        if name in bounds_vars:
            continue
        v = ds[name]
        if "long_name" not in v.attrs or "units" not in v.attrs:
            problems.append(f"{name}: no long_name or units")
            continue
        try:
            unit = udunits.Unit(str(v.attrs["units"]))
        except (UndefinedUnitError, ValueError, AttributeError) as err:
            problems.append(f"{name}: units {v.attrs['units']!r} not UDUNITS ({type(err).__name__})")
            continue
        if not (unit.dimensionless or unit.dimensionality == udunits.second.dimensionality):
            problems.append(f"{name}: units {v.attrs['units']!r} read as {unit.dimensionality}")
        if np.issubdtype(v.dtype, np.datetime64) or np.issubdtype(v.dtype, np.timedelta64):
            problems.append(f"{name}: decoded as a time")
    want = _binned_in_schema() if bins is None else set(bins)
    found = ds.cf.bounds
    for name in sorted(want & set(ds.coords)):
        if name not in found:
            problems.append(f"{name}: no bounds variable")
            continue
        b = np.asarray(ds[found[name][0]].values, float)
        c = np.asarray(ds[name].values, float)
        if b.shape != (c.size, 2) or not np.allclose(b[1:, 0], b[:-1, 1], rtol=0, atol=1e-12) \
                or not np.all((b[:, 0] <= c) & (c <= b[:, 1])):
            problems.append(f"{name}: bounds of shape {b.shape} are not contiguous edges around the centres")
    axes = {k: v for k, v in ds.cf.axes.items() if v}
    coords = {k: v for k, v in ds.cf.coordinates.items() if v}
    if axes or coords:
        problems.append(f"cf-xarray takes these for space or time axes: {axes} {coords}")
    with netCDF4.Dataset(path) as nc:
        for name in ds.coords:
            if name in nc.variables and "_FillValue" in nc.variables[name].ncattrs():
                problems.append(f"{name}: a coordinate with _FillValue")
    return problems
