"""Measured contact forces: the readers on the fixture files in tests/fixtures/contacts, every bad-file
case one line, the contact file round trip, the coordination, the subsets and the angle-law fit."""
from __future__ import annotations

import math

import numpy as np
import pytest
import xarray as xr

from edwards_full.contacts import Contacts, ContactsError, read

from pathlib import Path

FIX = Path(__file__).resolve().parent / "fixtures" / "contacts"


def test_csv_forces_alone():
    c = read(FIX / "good_f.csv")
    assert np.allclose(c.force, [1.0, 0.5, 2.25, 0.0])
    assert not c.has_angles and not c.has_ids and c.n_packings == 1


def test_csv_components_give_magnitude_angle_and_ids():
    c = read(FIX / "good_fxfy_ids.csv")
    assert np.allclose(c.force, [1.0, 2.0, math.sqrt(2), 0.5, 0.5])
    # fx, fy is the force on i from j: (-1, 0) pushes i to -x, so j lies at +x: angle 0
    assert np.allclose(c.theta, [0.0, math.pi / 2, 5 * math.pi / 4, 0.0, 3 * math.pi / 2])
    assert list(c.packing_ids) == [0, 1]
    z_i, z_j = c.coordination()
    assert list(z_i) == [2, 2, 2, 1, 2] and list(z_j) == [2, 2, 2, 2, 1]


def test_csv_magnitude_and_angle():
    c = read(FIX / "good_ftheta.csv")
    assert np.allclose(c.theta[:4], [0.0, math.pi / 2, math.pi, 3 * math.pi / 2], atol=1e-6)
    z_i, _ = c.coordination()
    assert z_i[0] == 4
    ang = c.grain_angles(4)  # grain 0 has the four contacts, seen from itself
    assert ang.shape == (1, 4) and np.allclose(ang[0], [0, math.pi / 2, math.pi, 3 * math.pi / 2], atol=1e-6)
    f, theta, _ = c.subset("z4")  # the four contacts of grain 0; contact 1-2 touches no z = 4 grain
    assert f.size == 4
    assert c.subset("z4-pairs")[0].size == 0


def test_lammps_dump_snapshots_are_packings():
    c = read(FIX / "good.dump")
    assert c.n == 5 and list(c.packing_ids) == [0, 1]
    assert np.allclose(c.force, [0.01, 0.02, 0.01, 0.005, 0.005])
    assert np.allclose(c.theta[:2], [0.0, math.pi / 2])  # force on 1 from 2 along -x: 2 lies at +x
    f, _, p = c.normalised("all")
    for k in (0, 1):
        assert f[p == k].mean() == pytest.approx(1.0)


def test_lammps_dump_columns_by_mapping():
    c = read(FIX / "good_unnamed.dump", columns={"f": "c_2[2]", "i": "c_1[1]", "j": "c_1[2]"})
    assert np.allclose(c.force, [0.01, 0.02]) and list(c.i) == [1, 1]
    with pytest.raises(ContactsError, match="no force column"):
        read(FIX / "good_unnamed.dump")
    with pytest.raises(ContactsError, match="not in the header"):
        read(FIX / "good_unnamed.dump", columns={"f": "c_9[9]"})


@pytest.mark.parametrize("name, match", [
    ("bad_negative.csv", "negative force"),
    ("bad_nonfinite.csv", "non-finite force"),
    ("bad_inf.csv", "non-finite force"),
    ("bad_empty.csv", "empty file"),
    ("bad_header_only.csv", "no rows"),
    ("bad_missing_column.csv", "no force column"),
    ("bad_angle.csv", "out of range"),
    ("bad_not_number.csv", "not a number"),
    ("bad_unknown_column.csv", "unknown column"),
    ("bad_no_header.csv", "header"),
    ("bad_no_force.dump", "no force column"),
    ("bad_truncated.dump", "fewer than"),
    ("bad_attractive.dump", "attractive"),
    ("missing.csv", "no such file"),
])
def test_bad_files_are_one_line(name, match):
    with pytest.raises(ContactsError, match=match) as err:
        read(FIX / name)
    assert "\n" not in str(err.value)


def test_bad_files_exit_2_from_compare_and_write_nothing(tmp_path, capsys, small_full_path):
    from edwards_full.cli import main

    out = tmp_path / "cmp.nc"
    code = main(["compare", str(FIX / "bad_negative.csv"), "--solution", str(small_full_path), "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "negative force" in err[0]
    assert not out.exists()


def test_netcdf_round_trip_and_a_foreign_netcdf(tmp_path):
    rng = np.random.default_rng(3)
    c = Contacts(rng.exponential(size=50), rng.uniform(0, 2 * np.pi, 50), np.arange(50) % 7,
                 (np.arange(50) + 1) % 7, np.repeat([0, 1], 25),
                 meta={"pressure": np.array([1e-4, 1.01e-4]), "Z": np.array([4.0, 4.1])},
                 attrs={"engine": "test"})
    path = c.to_netcdf(tmp_path / "c.nc")
    back = read(path)
    assert np.allclose(back.force, c.force, rtol=1e-7) and np.allclose(back.theta, c.theta, rtol=1e-6)
    assert np.array_equal(back.i, c.i) and np.array_equal(back.packing, c.packing)
    assert np.allclose(back.meta["pressure"], [1e-4, 1.01e-4]) and back.attrs["engine"] == "test"
    xr.Dataset({"x": ("n", [1.0])}).to_netcdf(tmp_path / "other.nc")
    with pytest.raises(ContactsError, match="no variable force"):
        read(tmp_path / "other.nc")


def test_contact_file_holds_the_table_names(tmp_path):
    from tests.test_schema import _check_against_table

    c = Contacts(np.ones(4), np.zeros(4), [0, 0, 1, 2], [1, 2, 2, 0], None, meta={"Z": np.array([3.0])})
    _check_against_table(c.to_dataset(), "contacts")


def test_angle_fit_recovers_epsilon_and_phi():
    """Draws from 1 + eps cos 2(theta - phi) by rejection; the moment estimator's standard error is
    about sqrt(2 / n) = 0.0045 at n = 1e5 on epsilon: tolerance 5 SE."""
    rng = np.random.default_rng(11)
    eps, phi = 0.3, 0.4
    th = rng.uniform(0, 2 * np.pi, 300_000)
    th = th[rng.random(th.size) < (1 + eps * np.cos(2 * (th - phi))) / (1 + eps)][:100_000]
    c = Contacts(np.ones(th.size), th, None, None, None)
    e, p = c.angle_moments()
    assert abs(e - eps) < 5 * math.sqrt(2 / th.size) and abs(p - phi) < 0.05


# -- compare ------------------------------------------------------------------------------------------------
def _drawn(law, n_packings, per, rng, shift=0.0):
    from edwards_full.compare import draw_from_law

    f = draw_from_law(law, n_packings * per, rng) + shift
    ids = np.arange(f.size)
    return Contacts(f, None, 2 * ids, 2 * ids + 1, np.repeat(np.arange(n_packings), per))


@pytest.fixture(scope="module")
def own_and_shifted(small_full):
    """40 packings of 2000 forces from the solution's own P_f, and 40 from the law shifted by 0.1 (then
    normalised by the mean: fewer weak forces, a faster tail)."""
    from edwards_full.compare import compare, solution_law

    law = solution_law(small_full.dataset)
    rng = np.random.default_rng(20)
    own = compare(_drawn(law, 40, 2000, rng), {"full": small_full.dataset}, n_boot=400, seed=1)
    shifted = compare(_drawn(law, 40, 2000, rng, shift=0.1), {"full": small_full.dataset}, n_boot=400, seed=1)
    return own, shifted


def test_compare_own_law_is_within_noise_and_a_shifted_law_is_told_apart(own_and_shifted):
    """Forces drawn from the solution's own law: L1 - noise floor within 3 bootstrap SE of 0, the weak-force
    fraction and the tail rate inside their 95 % intervals (the statistics use the same estimator on both
    sides).  A shifted law: L1 excess > 5 SE and P_f(f < 0.1) outside its interval.  A comparison ignoring
    the data gives the two sets the same numbers and fails one of the two."""
    own, shifted = own_and_shifted
    se = float(own.L1_se[0])
    assert abs(float(own.L1_excess[0])) < 3 * se, (float(own.L1_excess[0]), se)
    assert float(own.P_small_data_lo) <= float(own.P_small_solution[0]) <= float(own.P_small_data_hi)
    assert float(own.tail_rate_data_lo[0]) <= float(own.tail_rate_solution[0, 0]) <= float(own.tail_rate_data_hi[0])
    # KS of n = 80 000 draws: below the 99 % Kolmogorov critical value 1.63 / sqrt(n)
    assert float(own.KS[0]) < 1.63 / math.sqrt(80_000)
    assert float(shifted.L1_excess[0]) > 5 * float(shifted.L1_se[0])
    assert float(shifted.P_small_data_hi) < float(shifted.P_small_solution[0])
    assert float(shifted.KS_lo[0]) > float(own.KS_hi[0])


def test_compare_tail_rate_estimator_is_exact_on_an_exponential():
    """The truncated-exponential MLE on [1.5, 4] recovers the rate of exponential draws: SE about
    rate / sqrt(n in window) = 2 / sqrt(4000); tolerance 4 SE."""
    from edwards_full.compare import tail_rate_mle

    rng = np.random.default_rng(5)
    x = rng.exponential(0.5, 2_000_000)
    w = x[(x >= 1.5) & (x < 4.0)] - 1.5
    assert abs(tail_rate_mle(w.mean(), 2.5) - 2.0) < 4 * 2.0 / math.sqrt(w.size)


def test_compare_command_writes_the_file_and_figures(tmp_path, capsys, small_full_path, small_msa):
    from edwards_full.cli import main
    from edwards_full.compare import draw_from_law, solution_law
    from tests.test_schema import _check_against_table

    rng = np.random.default_rng(2)
    law = solution_law(xr.open_dataset(small_full_path))
    th = rng.uniform(0, 2 * np.pi, 6000)
    c = Contacts(draw_from_law(law, 6000, rng), th, np.arange(6000), np.arange(6000) + 6000,
                 np.repeat(np.arange(3), 2000))
    c.to_netcdf(tmp_path / "forces.nc")
    small_msa.to_netcdf(tmp_path / "msa.nc")
    out = tmp_path / "cmp.nc"
    code = main(["compare", str(tmp_path / "forces.nc"), "--solution", str(small_full_path), "--solution",
                 str(tmp_path / "msa.nc"), "--out", str(out), "--figures", str(tmp_path / "fig"), "--boot", "100"])
    err = capsys.readouterr().err
    assert code == 0, err
    ds = xr.open_dataset(out)
    assert list(ds.solution.values) == ["full", "msa-1"] and "closest by L1" in err
    _check_against_table(ds, "comparison")
    assert {p.name for p in (tmp_path / "fig").iterdir()} == {"P_f_linear.png", "P_f_log.png", "P_theta.png"}
    code = main(["compare", str(FIX / "good_f.csv"), "--solution", str(small_full_path), "--out",
                 str(tmp_path / "x.nc"), "--subset", "z4"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "grain ids" in err[0] and not (tmp_path / "x.nc").exists()
