"""Provenance: a file says what made it (command line or API call), when, with which code and libraries."""
from __future__ import annotations

import datetime as dt
import subprocess
import sys
from types import SimpleNamespace
from importlib import metadata

import numpy as np
import xarray as xr

import edwards_full
from edwards_full import Fabric, Scene, SolverConfig, Stress, cli, provenance
from edwards_full.config import GridSpec


def _check_common(attrs):
    created = dt.datetime.strptime(attrs["date_created"], "%Y-%m-%dT%H:%M:%SZ")
    age = dt.datetime.now(dt.timezone.utc).replace(tzinfo=None) - created
    assert dt.timedelta(0) <= age < dt.timedelta(hours=1)
    assert attrs["history"].startswith(attrs["date_created"] + ": ")
    assert provenance.DOI in attrs["references"] and attrs["references"].count("10.1103/PhysRevE.70.051303") == 1
    assert f"numpy {np.__version__}" in attrs["software"] and f"xarray {xr.__version__}" in attrs["software"]
    assert f"scipy {metadata.version('scipy')}" in attrs["software"]
    assert attrs["source"].startswith(f"edwards_full {edwards_full.__version__}")
    assert attrs["compiled_kernels"] == int(edwards_full._kernels.enabled())


def test_an_api_solve_records_the_call_that_rebuilds_its_inputs(small_msa):
    attrs = small_msa.dataset.attrs
    _check_common(attrs)
    call = attrs["history"].split(": ", 1)[1]
    assert call.startswith("edwards_full.solve(Scene(") and call.endswith("seed=1)")
    # the recorded call is Python that rebuilds the same scene and settings (their reprs are exact)
    ns = dict(Scene=Scene, Fabric=Fabric, Stress=Stress, SolverConfig=SolverConfig, GridSpec=GridSpec,
              edwards_full=SimpleNamespace(solve=lambda *a, **k: (a, k)))
    args, kw = eval(call, ns)  # noqa: S307
    assert args == (small_msa.scene, small_msa.config) and kw == {"seed": 1}


def test_the_cli_records_its_command_line(small_full_path, tmp_path):
    out = tmp_path / "s.nc"
    argv = ["sample", str(small_full_path), "--grains", "300", "--chunk", "300", "--seed", "2", "--stat", "pst",
            "--out", str(out), "--quiet"]
    assert cli.main(argv) == 0
    with xr.open_dataset(out, engine="netcdf4") as ds:
        attrs = dict(ds.attrs)
    _check_common(attrs)
    assert attrs["history"].split(": ", 1)[1] == "edwards-full " + " ".join(argv)
    # outside the command the API call is recorded again
    assert provenance.made_by("x") == "x"


def test_git_commit_names_the_checkout():
    commit = provenance.git_commit()
    head = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                          cwd=provenance.Path(provenance.__file__).parent).stdout.strip()
    if head:  # run from a checkout (CI clones one): the commit, possibly +dirty
        assert commit.split("+")[0] == head
    else:
        assert commit == ""


def test_two_runs_of_one_seed_differ_only_in_the_per_run_attributes(tmp_path):
    """Same seed twice: identical files once the run's provenance (provenance.PER_RUN) and wall time are
    dropped; the provenance itself is there in both."""
    import time
    import warnings

    from xarray.testing import assert_identical

    from edwards_full import solve

    cfg = SolverConfig(method="msa-1", n_grains=1500, max_iter=6, min_iter=6)
    paths = []
    for i in range(2):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            solve(Scene(), cfg, seed=4).to_netcdf(tmp_path / f"{i}.nc")
        paths.append(tmp_path / f"{i}.nc")
        time.sleep(1.1)  # a different second: date_created and history differ
    ds = []
    for p in paths:
        with xr.open_dataset(p, engine="netcdf4") as d:
            ds.append(d.load())
    assert ds[0].attrs["date_created"] != ds[1].attrs["date_created"]
    stripped = []
    for d in ds:
        d = d.drop_vars("wall_time")
        for a in provenance.PER_RUN:
            d.attrs.pop(a)
        stripped.append(d)
    assert_identical(stripped[0], stripped[1])
