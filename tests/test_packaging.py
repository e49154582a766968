"""Packaging: the version, licence, citation and changelog agree; scikit-learn is an extra."""
from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import edwards_full
from edwards_full import Scene, SolverConfig
from edwards_full.errors import ConfigError
from edwards_full.solver import check_method

ROOT = Path(__file__).resolve().parents[1]


def _pyproject() -> dict:
    tomllib = pytest.importorskip("tomllib")
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def test_version_flag():
    r = subprocess.run([sys.executable, "-m", "edwards_full", "--version"], capture_output=True, text=True,
                       env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert r.returncode == 0 and r.stdout.strip() == f"edwards-full {edwards_full.__version__}"


def test_version_licence_and_citation_agree():
    project = _pyproject()["project"]
    assert project["version"] == edwards_full.__version__
    assert project["license"]["text"] == "MIT" and (ROOT / "LICENSE").read_text().startswith("MIT License")
    cff = (ROOT / "CITATION.cff").read_text()
    assert re.search(rf'^version: "{re.escape(edwards_full.__version__)}"$', cff, re.M)
    assert "license: MIT" in cff and 'doi: "10.1103/PhysRevE.70.051303"' in cff
    assert (ROOT / "CHANGELOG.md").read_text().startswith("# Changelog")


def test_scikit_learn_is_an_extra_and_the_default_path_never_imports_it():
    project = _pyproject()["project"]
    assert not any(d.startswith("scikit-learn") for d in project["dependencies"])
    assert any(d.startswith("scikit-learn") for d in project["optional-dependencies"]["exact"])
    code = ("import sys, edwards_full.cli, edwards_full.full, edwards_full.msa, edwards_full.dataset, "
            "edwards_full.plots, edwards_full.sampling; print('sklearn' in sys.modules)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert r.returncode == 0 and r.stdout.strip() == "False", r.stderr


def test_the_exact_density_path_without_scikit_learn_is_refused_before_work(monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "sklearn" else real(name, *a))
    with pytest.raises(ConfigError, match=r"needs scikit-learn.*edwards_full\[exact\]"):
        check_method(Scene(), SolverConfig(method="full", n_grains=1000, density_path="exact"))
    check_method(Scene(), SolverConfig(method="full", n_grains=1000))  # the default path needs nothing more
