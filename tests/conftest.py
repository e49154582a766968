"""Shared fixtures: one small full solution, solved once per test session.

``small_full`` is the paper's scene solved by the full solver at 3000 grains, k = 8, at most 20
iterations, seed 1 (about 2 s): small enough for every test that needs *a* solution (files,
sampling, the schema), not for statistical claims (those solve at their own sizes, with tolerances
from the Monte Carlo error).
"""
from __future__ import annotations

import warnings

import pytest

from edwards_full import Fabric, Scene, SolverConfig, Stress, solve

SMALL_FULL = dict(scene=Scene(), config=SolverConfig(method="full", n_grains=3000, k=8, max_iter=20), seed=1)
#: the full solver tilted to <w_x>/<w_y> = 1.5 on the fabric 1 + 0.9 cos 2 theta (test_solvers' tilt test,
#: test_sampling's fresh grains): 10 000 grains, the default k = 32, seed 4
TILTED_RATIO = 1.5
TILTED_FULL = dict(scene=Scene(fabric=Fabric(kind="anisotropic", epsilon=0.9, quartered=False),
                               stress=Stress(TILTED_RATIO / (1 + TILTED_RATIO), 1 / (1 + TILTED_RATIO))),
                   config=SolverConfig(method="full", n_grains=10_000, max_iter=40), seed=4)
SMALL_MSA = dict(scene=Scene(), config=SolverConfig(method="msa-1", n_grains=3000, max_iter=20), seed=1)


def _solve(spec):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a small population warns (noise floor); that is not under test
        return solve(spec["scene"], spec["config"], spec["seed"])


@pytest.fixture(scope="session")
def tilted_full():
    """``(solution, warnings)`` of :data:`TILTED_FULL`: every warning of the solve, recorded."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sol = solve(TILTED_FULL["scene"], TILTED_FULL["config"], TILTED_FULL["seed"])
    return sol, list(caught)


@pytest.fixture(scope="session")
def small_full():
    """:class:`edwards_full.Solution` of :data:`SMALL_FULL`."""
    return _solve(SMALL_FULL)


@pytest.fixture(scope="session")
def small_msa():
    """:class:`edwards_full.Solution` of :data:`SMALL_MSA` (the MSTE, method 1)."""
    return _solve(SMALL_MSA)


@pytest.fixture(scope="session")
def small_full_path(small_full, tmp_path_factory):
    """The solution file of ``small_full``."""
    path = tmp_path_factory.mktemp("small") / "full.nc"
    small_full.to_netcdf(path)
    return path


#: files whose tests go to whichever xdist worker is free, one by one: long study runs sharing no fixture
#: (every other file's tests run on one worker, so that its module fixtures are solved once)
SPREAD = {"test_studies.py"}


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Under pytest-xdist's ``--dist loadgroup`` (pyproject's addopts): one group per test file but SPREAD."""
    for item in items:
        if item.path.name not in SPREAD:
            item.add_marker(pytest.mark.xdist_group(item.path.stem))
