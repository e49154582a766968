"""Identity against stored references: a refactor must not move a bit of the outputs.

The references in ``tests/reference/`` were written by ``python -m tests.reference.regenerate``
(its docstring says what each file is).  Each is recomputed here with the same seeds and compared
with :func:`xarray.testing.assert_identical`: every variable, coordinate, attribute and dtype.  Only
wall-clock quantities (``WALL_CLOCK``) and the run's provenance (``LEGITIMATELY_DIFFERING``: time,
command line, checkout, stack) are dropped: they are the legitimate differences between two runs.  A change meant to move these numbers regenerates the references and says so.

The numbers are those of the compiled kernels (numba), which CI installs; the numpy path agrees with
them to 1e-12 only (tests/test_kernels.py), so without numba this module is skipped.

Bits are a property of the library stack too: numpy, scipy and numba releases change the rounding of
logs and sums at 1e-15, which the least-squares fits amplify (measured: numpy 2.4.6 / numba 0.68.1
against the stack before, log P_Ftheta 1.5e-15, fit values <= 5e-10, fit errors <= 7e-9, the Chicago
covariance 4.6e-6, and the ill-conditioned Bessel fit 22 %, relative).  No tolerance covers that, so the
references record their stack (``versions.json``) and on another stack this module is skipped, saying
which; regenerate on the commit before a change to compare across a library upgrade.
"""
from __future__ import annotations

import pytest
import xarray as xr
from xarray.testing import assert_identical

from edwards_full import _kernels
from edwards_full.provenance import PER_RUN

from .reference import regenerate as ref

pytestmark = pytest.mark.skipif(not _kernels.enabled(), reason="the references hold the compiled kernels' bits")

#: wall-clock names, per file kind: variables or attributes holding seconds measured on the machine
WALL_CLOCK = ("wall_time",)
#: attributes that legitimately differ between two runs of one seed: the provenance of the run (its time,
#: command line, checkout and library stack: edwards_full.provenance.PER_RUN), and source_solution (a path)
LEGITIMATELY_DIFFERING = PER_RUN + ("source_solution",)
#: the references' stack against this run's: bits are compared only on the same one
STACK_NOW, STACK_REF = ref.stack(), ref.stored_stack()
if STACK_NOW != STACK_REF:
    pytestmark = [pytestmark, pytest.mark.skip(
        reason=f"references written on {STACK_REF}, this run has {STACK_NOW}: bit identity is a property "
               "of the stack; run `python -m tests.reference.regenerate` on the old commit to compare")]


def _strip(ds: xr.Dataset) -> xr.Dataset:
    ds = ds.drop_vars([v for v in WALL_CLOCK if v in ds.variables])
    for a in WALL_CLOCK + LEGITIMATELY_DIFFERING:
        ds.attrs.pop(a, None)
    return ds


def _stored(name: str) -> xr.Dataset:
    with xr.open_dataset(ref.HERE / name, engine="netcdf4") as ds:
        return _strip(ds.load())


def _written(path) -> xr.Dataset:
    with xr.open_dataset(path, engine="netcdf4") as ds:
        return _strip(ds.load())


@pytest.fixture(scope="module")
def main_files(tmp_path_factory):
    out = tmp_path_factory.mktemp("identity")
    for method in ("full", "msa-1"):
        ref.make_main(method).to_netcdf(out / f"{method}.nc")
    return out


@pytest.mark.parametrize("method", ["full", "msa-1"])
def test_main_solutions_are_identical_to_the_reference(main_files, method):
    assert_identical(_written(main_files / f"{method}.nc"), _stored(f"{method}.nc"))


def test_checkpoint_is_identical_to_the_reference(tmp_path):
    path = tmp_path / "ckpt.nc"
    ref.make_checkpoint(path)
    assert_identical(_written(path), _stored("checkpoint.nc"))


def test_sample_file_is_identical_to_the_reference(main_files, tmp_path):
    # drawn from this run's full solution, itself checked above: a sampler change alone shows here.
    # Compared as written (the file a user gets: the encoder drops the bounds' own units, per CF)
    from edwards_full.io import write

    write(ref.make_sample(main_files / "full.nc"), tmp_path / "sample.nc")
    assert_identical(_written(tmp_path / "sample.nc"), _stored("sample.nc"))
