"""Jammed packings from LAMMPS (the extra [dem]): one small packing (N = 64) made in the suite, its checks,
and its contacts read back.  Skipped, saying why, where LAMMPS is not importable."""
from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

from edwards_full.errors import PackingError

try:
    from edwards_full.packings import load_lammps

    load_lammps()
except PackingError as err:  # pragma: no cover - only without the extra
    pytest.skip(f"LAMMPS not importable: {err}", allow_module_level=True)

from edwards_full.contacts import read
from edwards_full.packings import PackingProtocol, contacts_of, make_packing, remove_rattlers


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    from edwards_full.cli import main

    path = tmp_path_factory.mktemp("pk") / "p64.nc"
    assert main(["packings", "--grains", "64", "--packings", "2", "--pressure", "1e-3", "--seed", "0",
                 "--out", str(path), "--quiet"]) == 0
    return path


def test_small_packing_passes_its_checks_and_reads_back(small):
    c = read(small)
    assert c.n_packings == 2 and c.attrs["engine"].startswith("LAMMPS") and c.attrs["partial"] == 0
    m = c.meta
    assert np.all(m["force_balance"] < 1e-6) and np.all(m["pressure_error"] < 0.01)
    assert np.all(np.abs(m["pressure"] / 1e-3 - 1) < 0.01)
    # isostatic counting for frictionless disks: Z >= 4 (1 - 1/N') after rattler removal; near jamming Z ~ 4
    assert np.all((m["Z"] > 3.9) & (m["Z"] < 4.6))
    z_i, z_j = c.coordination()
    assert z_i.min() >= 3 and z_j.min() >= 3  # rattlers removed
    assert c.has_angles and c.has_ids
    assert [int((c.packing == k).sum()) for k in range(2)] == list(m["n_contacts"])
    assert np.allclose(m["Z"], 2 * m["n_contacts"] / (m["n_grains"] * (1 - m["rattler_fraction"])))


def test_force_balance_is_measured_not_assumed():
    """A random (unminimised) configuration fails the force check: the check can fail."""
    rng = np.random.default_rng(0)
    d = np.where(np.arange(64) < 32, 1.0, 1.4)
    box = (8.0, 8.0)
    x = rng.random((64, 2)) * 8.0
    i, j, f, rij = contacts_of(x, d, box)
    n = rij / np.hypot(rij[:, 0], rij[:, 1])[:, None]
    from edwards_full.packings import _net_force

    assert _net_force(64, i, j, f, n).max() / f.mean() > 1e-2


def test_rattlers_are_removed_recursively():
    # grain 2 has three contacts (1, 3, 7), but 1 (two contacts) and 7 (one) are rattlers: once they go,
    # 2 has one and goes too; the core 3-4-5-6 (three contacts each) stays
    i = np.array([0, 1, 2, 2, 3, 3, 4, 3, 4, 5])
    j = np.array([1, 2, 3, 7, 4, 5, 5, 6, 6, 6])
    rat = remove_rattlers(8, i, j)
    assert list(np.flatnonzero(rat)) == [0, 1, 2, 7]


def test_bad_protocol_is_one_line(capsys, tmp_path):
    from edwards_full.cli import main

    code = main(["packings", "--grains", "63", "--pressure", "1e-3", "--out", str(tmp_path / "x.nc")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "even" in err[0] and not (tmp_path / "x.nc").exists()


def test_the_study_quick_runs_and_reports(tmp_path):
    """python -m studies.jammed_packings --quick: 4 packings of 256 grains at p = 1e-3 against three small
    solutions; the table, the packings' fabric and checks, the figures."""
    import json

    from studies.jammed_packings import main

    assert main(["--quick", "--out-dir", str(tmp_path)]) == 0
    text = (tmp_path / "jammed_packings_quick.md").read_text()
    assert "closest -- L1:" in text and "| full i86 |" in text
    summary = json.loads((tmp_path / "jammed_packings_quick.json").read_text())
    ch = summary["checks"]["1e-3"]
    assert ch["n_packings"] == 4 and ch["force_balance"]["max"] < 1e-6 and ch["pressure_error"]["max"] < 0.01
    fab = summary["fabric"]["1e-3"]
    assert 0.8 < fab["gap_min"] < 1.05  # bidisperse disks: below pi/3, near 2 arcsin(0.5/1.2)
    assert (tmp_path / "figures_jammed_packings_quick" / "gaps.png").exists()
    ds = xr.open_dataset(tmp_path / "jammed_packings_quick.nc")
    assert ds.L1.dims == ("pressure", "subset", "solution")
