"""Every file the package writes keeps the CF conventions (tests/cf_check.py says which, with cf-xarray).

Solution files of both methods, a sample file of every built-in statistic, the identity references,
and the stored study files (``data/k_bias*.nc``, ``data/pair_correlation.nc``; the k_bias writer
itself is checked in tests/test_studies.py).  The checker must fail on a file that breaks them (last test).
"""
from __future__ import annotations

import warnings
from pathlib import Path

import pytest
import xarray as xr

from edwards_full.sampling import sample

from .cf_check import check_file

pytest.importorskip("cf_xarray")
pytest.importorskip("pint")

DATA = Path(__file__).resolve().parents[1] / "data"


def test_solution_files_keep_cf(small_full_path, small_msa, tmp_path):
    msa = tmp_path / "msa.nc"
    small_msa.to_netcdf(msa)
    for path in (small_full_path, msa):
        assert check_file(path) == [], path


def test_sample_files_keep_cf(small_full_path, tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = sample(small_full_path, 600, 1, stats=["pst", "pair", "upsilon"], chunk=600, threads=1)
    ds.to_netcdf(tmp_path / "s.nc")
    assert check_file(tmp_path / "s.nc") == []


@pytest.mark.parametrize("name", ["full.nc", "msa-1.nc", "sample.nc"])
def test_stored_reference_files_keep_cf(name):
    """The identity references (tests/reference: 20 000-grain solutions of both methods, a sample file)."""
    assert check_file(Path(__file__).resolve().parent / "reference" / name) == []


@pytest.mark.parametrize("name,bins", [("k_bias.nc", ["f"]), ("k_bias_stratified.nc", ["f"]),
                                       ("pair_correlation.nc", ["pair_sep"])])
def test_stored_study_files_keep_cf(name, bins):
    assert check_file(DATA / name, bins) == []


def test_the_check_fails_on_a_file_that_breaks_the_conventions(small_full_path, tmp_path):
    with xr.open_dataset(small_full_path) as ds:
        ds = ds.load()
    ds["mean_F_t1"].attrs["units"] = "force"
    ds["C_F"].attrs["units"] = "grains"
    ds = ds.drop_vars("f_bounds")
    ds["f"].attrs.pop("bounds")
    ds["t"].attrs["axis"] = "T"
    ds["w"].encoding["_FillValue"] = -1.0
    del ds.attrs["references"]
    ds.to_netcdf(tmp_path / "bad.nc")
    problems = "\n".join(check_file(tmp_path / "bad.nc"))
    for what in ("mean_F_t1: units 'force'", "C_F: units 'grains' read as [mass]", "f: no bounds",
                 "space or time axes", "w: a coordinate with _FillValue", "no global attribute references"):
        assert what in problems, (what, problems)
