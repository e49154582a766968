"""The file format: edwards_full/schema.py, docs/FORMAT.md and what the files hold agree.

A name written to a file without an entry in the table, an entry whose dims, long_name or units
differ from the file's, or a FORMAT.md not regenerated after a change of the table fails here.
Regenerate the documentation with ``python docs/generate.py``.
"""
from __future__ import annotations

import warnings
from pathlib import Path

import pytest

from edwards_full import schema
from edwards_full.sampling import sample

FORMAT_MD = Path(__file__).resolve().parents[1] / "docs" / "FORMAT.md"


def _attr_names(groups) -> set[str]:
    names = set()
    for g in groups:
        for a in g.attrs:
            names.update(x.strip() for x in a.name.split(","))
    return names


def _check_against_table(ds, file: str, fmt=None) -> None:
    for name in list(ds.coords) + list(ds.data_vars):
        e = schema.entry(name)  # KeyError names a variable the table lacks
        v = ds[name].variable
        assert v.dims == e.dims, name
        long_name = e.long_name.format(**fmt) if fmt and "{" in e.long_name and e.dims == ("iteration",) \
            else e.long_name
        assert v.attrs["long_name"] == long_name and v.attrs.get("units", "") == e.units, name  # bounds: none
        assert (name in ds.coords) == e.coord, name
        for k, val in e.attrs.items():
            assert v.attrs[k] == val, (name, k)
        assert set(v.attrs) <= {"long_name", "units", *e.attrs, *e.extra}, (name, set(v.attrs))
    assert set(ds.attrs) <= _attr_names(schema.FILES[file]), set(ds.attrs) - _attr_names(schema.FILES[file])
    assert set(schema.required_variables(file)) <= set(ds.variables)
    assert set(schema.required_attrs(file)) <= set(ds.attrs)


def test_format_md_is_generated_from_the_schema():
    assert FORMAT_MD.read_text() == schema.format_markdown(), \
        "docs/FORMAT.md is stale: python docs/generate.py"


@pytest.mark.parametrize("which", ["small_full", "small_msa"])
def test_solution_files_hold_the_table_names(which, request):
    sol = request.getfixturevalue(which)
    _check_against_table(sol.dataset, "solution", fmt={"lag": sol.config.lag})


def test_sample_files_hold_the_table_names(small_full_path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = sample(small_full_path, 1200, 1, stats=["pst", "pair", "upsilon"], chunk=600, threads=1)
    _check_against_table(ds, "sample")


def test_checkpoint_names_are_documented(tmp_path):
    import xarray as xr

    from edwards_full import Scene, SolverConfig, solve

    path = tmp_path / "ck.nc"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        solve(Scene(), SolverConfig(method="full", n_grains=1000, k=4, max_iter=2, min_iter=2), seed=1,
              checkpoint=path, checkpoint_every=2)
    with xr.open_dataset(path) as ds:
        names = {n.name for g in schema.CHECKPOINT for n in g.names}
        history = {n.name for n in schema.SOLUTION[-2].names if n.dims == ("iteration",)}
        assert set(ds.data_vars) <= names | history
        assert set(ds.attrs) <= _attr_names(schema.CHECKPOINT)


def test_an_unknown_name_is_refused():
    with pytest.raises(KeyError, match="no entry in edwards_full.schema"):
        schema.variable("not_a_name", 1.0)
