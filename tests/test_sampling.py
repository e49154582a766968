"""Large-sample statistics (edwards_full.sampling): determinism, distribution, totals, refusals, CLI."""
from __future__ import annotations

import sys
import warnings

import numpy as np
import pytest
import xarray as xr

from edwards_full import Fabric, Scene, SolverConfig, Stress, solve
from edwards_full import sampling
from edwards_full.cli import main
from edwards_full.fixedpoint import StressTargetWarning
from edwards_full.io import read
from edwards_full.sampling import (STATS, SamplingError, add_partials, chunk_seed, compute_chunk,
                                   draw_chunk, law_from_dataset, register, sample)

ALL = ["pst", "pair", "upsilon"]
N, CHUNK, SEED = 2400, 600, 11


@pytest.fixture(scope="module")
def solution_path(small_full_path):
    return small_full_path  # tests/conftest.py: the paper's scene, full, 3000 grains, k = 8, seed 1


@pytest.fixture(scope="module")
def solution(solution_path):
    return read(solution_path)


@pytest.fixture(scope="module")
def reference(solution):
    """In-process result every other path must reproduce bit for bit."""
    return sample(solution, N, SEED, stats=ALL, chunk=CHUNK)


def assert_identical(a: xr.Dataset, b: xr.Dataset) -> None:
    assert set(a.data_vars) == set(b.data_vars)
    for v in a.data_vars:
        assert np.array_equal(a[v].values, b[v].values, equal_nan=True), v
    for k in ("n_grains_done", "n_grains_requested", "partial", "seed", "chunk", "method"):
        assert a.attrs[k] == b.attrs[k], k


def test_chunk_seed_is_the_spawned_child():
    kids = np.random.SeedSequence(123).spawn(7)
    for i in (0, 3, 6):
        assert np.array_equal(chunk_seed(123, i).generate_state(8), kids[i].generate_state(8))


def test_repeatable_and_independent_of_the_order_chunks_are_computed(solution, reference):
    again = sample(solution, N, SEED, stats=ALL, chunk=CHUNK)
    assert_identical(reference, again)
    # chunks computed in any order (as workers would), folded in chunk order: the same sums
    law = law_from_dataset(solution)
    n_chunks = N // CHUNK
    parts = {i: compute_chunk(law, i, CHUNK, SEED, ALL) for i in reversed(range(n_chunks))}
    acc = parts[0]
    for i in range(1, n_chunks):
        acc = add_partials(acc, parts[i])
    assert acc.n_grains == N
    assert np.array_equal(acc.arrays["pst/weight"].reshape(200, 200), reference.pst_weight.values)
    ordered = acc.arrays["pair/hist"].reshape(reference.pair_hist.shape)
    assert np.array_equal(0.5 * (ordered + np.swapaxes(ordered, 1, 2)), reference.pair_hist.values)
    assert np.array_equal(acc.arrays["upsilon/weight"].reshape(20, 24, 162)[..., 1:-1],
                          reference.upsilon_weight.values)
    # a different seed gives different grains
    other = sample(solution, N, SEED + 1, stats=["pst"], chunk=CHUNK)
    assert not np.array_equal(other.pst_weight.values, reference.pst_weight.values)


def test_fresh_grains_keep_the_solution_lambda_and_its_stress(tilted_full):
    """Grains drawn from an anisotropic solution use its own multipliers (no further iteration), and
    they carry its stress: <w_x>/<w_y> = 1.5 on the fabric 1 + 0.9 cos 2 theta (conftest.TILTED_FULL,
    10 000 grains).  Re-solving lambda per chunk would give back the target exactly and a lambda other
    than the law's."""
    sol, _ = tilted_full
    assert sol.scene.stress.w_x / sol.scene.stress.w_y == pytest.approx(1.5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        law = law_from_dataset(sol.dataset)
        g, diag = draw_chunk(law, 20_000, np.random.default_rng(chunk_seed(5, 0)))
    assert law.lam[0] == 0 and law.lam[1] > 0
    assert (diag["lambda_x"], diag["lambda_y"]) == tuple(law.lam)
    ratio = g.load_ratio()
    # per-chunk SD of the ratio 0.0022 at 10^5 grains (data/anisotropic_stress.json), 0.005 at
    # 2 x 10^4; lambda from 10 000 grains adds about 0.007 (the same SD scaled to 10^4): 0.05 > 5 SD
    assert abs(ratio / 1.5 - 1) < 0.05
    assert ratio != pytest.approx(1.5, abs=1e-9)  # out of sample: not forced
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        draw_chunk(law, 20_000, np.random.default_rng(chunk_seed(5, 1)))
    assert not [w for w in caught if issubclass(w.category, StressTargetWarning)]
    # the MSTE's 1.5 on the paper's fabric sits in x-axis forces far beyond its density grid (99.9 %
    # quantile of F 20 against 1.5 for the law; data/stress.md): what its stored law carries is erratic
    # at 3000 grains (fresh-grain ratios 1.29, 1.42 at seeds 2, 3 before the MSTE's counter-stream pool,
    # 1.50, 1.57 after, against the 2 % tolerance), so this takes a seed whose law misses (seed 3: 5 %)
    # and checks that it says so
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        msa = solve(Scene(stress=Stress(0.6, 0.4)), SolverConfig(method="msa-1", n_grains=3000, max_iter=30), seed=3)
        law = law_from_dataset(msa.dataset)
    with pytest.warns(StressTargetWarning, match="does not carry this solution"):
        draw_chunk(law, 20_000, np.random.default_rng(chunk_seed(5, 0)))


def test_mixture_proposal_is_fitted_once_by_a_fixed_pilot(solution):
    a, b = law_from_dataset(solution), law_from_dataset(solution)
    if a.config.proposal != "mixture":
        assert np.isnan(a.u_mean)
        return
    assert np.isfinite(a.u_mean) and a.u_var > 0
    assert (a.u_mean, a.u_var) == (b.u_mean, b.u_var)  # a function of the solution only
    assert a.u_mean == pytest.approx(4 * a.F_norm, rel=0.05)  # u = sum of the 4 forces


def test_totals_equal_the_number_of_grains(reference):
    r = reference
    assert r.attrs["n_grains_done"] == N and r.attrs["partial"] == 0 and r.attrs["method"] == "full"
    for total in (r.pst_weight.sum() + r.pst_outside,
                  r.pair_hist.sum() + r.pair_hist_outside,
                  r.pair_sum_w.sum(),
                  r.upsilon_weight.sum() + r.upsilon_below.sum() + r.upsilon_above.sum() + r.upsilon_outside):
        assert float(total) == pytest.approx(N, rel=1e-10)
    for v in r.data_vars:
        assert r[v].dtype == np.float64, v
        assert "long_name" in r[v].attrs and "units" in r[v].attrs, v
    # P_st integrates to the fraction of grains on the grid
    cell = float((r.pst_s[1] - r.pst_s[0]) * (r.pst_t[1] - r.pst_t[0]))
    assert float(r.P_st_fine.sum()) * cell == pytest.approx(1.0 - float(r.pst_outside) / N, rel=1e-10)


def test_pair_statistics_are_sane(reference):
    r = reference
    rho = r.pair_corr.values
    has = (r.pair_sum_w.values > 0) & (r.pair_var_f.values > 0)
    assert has.sum() >= 10
    assert np.all(np.isfinite(rho[has])) and np.all(np.isnan(rho[~has]))
    assert np.all((rho[has] >= -1.0) & (rho[has] <= 1.0))
    # the paper's fabric: steric exclusion pi/3, so no pair closer than that
    assert np.all(r.pair_sum_w.values[r.pair_sep.values < np.pi / 3 - 0.05] == 0)
    assert np.array_equal(r.pair_sum_wf1.values, r.pair_sum_wf2.values)  # symmetrised over the pair order
    h = r.pair_hist.values
    assert np.array_equal(h, np.swapaxes(h, 1, 2))
    # opposite contacts are positively correlated, near ones anti-correlated (First Shell discussion)
    assert rho[has][-1] > 0.3 and rho[has][0] < 0.05
    c = float(r.pair_crossover)
    assert 0.3 * np.pi < c < 0.6 * np.pi
    assert r.pair_crossover.attrs["in_units_of_pi"] == pytest.approx(c / np.pi)


def test_crossover_interpolates():
    c, allc = sampling.crossover_angle(np.array([1.0, 2.0, 3.0, 4.0]), np.array([np.nan, -0.2, 0.2, 0.4]))
    assert c == pytest.approx(2.5) and allc == [pytest.approx(2.5)]
    c, _ = sampling.crossover_angle(np.array([1.0, 2.0]), np.array([0.1, 0.2]))
    assert np.isnan(c)


def test_dask_local_cluster_is_bitwise_identical(solution, reference):
    pytest.importorskip("distributed", reason="dask.distributed is not installed (pip install 'dask[distributed]')")
    got = sample(solution, N, SEED, stats=ALL, chunk=CHUNK, workers=2)
    assert "LocalCluster" in got.attrs["executed_on"]
    assert_identical(reference, got)


def test_result_does_not_depend_on_the_number_of_workers(solution, reference):
    pytest.importorskip("distributed", reason="dask.distributed is not installed (pip install 'dask[distributed]')")
    one = sample(solution, N, SEED, stats=ALL, chunk=CHUNK, workers=1, max_in_flight=1)
    assert_identical(reference, one)  # == workers=2 by the test above


def test_threads_do_not_change_the_result(solution, reference):
    """Chunks on 1, 2 or 3 threads, folded in chunk order: the same bits (the reference runs on the
    default, the usable cores)."""
    for threads in (1, 2, 3):
        got = sample(solution, N, SEED, stats=ALL, chunk=CHUNK, threads=threads)
        assert_identical(reference, got)
    assert "threads" in sample(solution, N, SEED, stats=["pst"], chunk=CHUNK, threads=2).attrs["executed_on"]


def test_threaded_warnings_are_counted_per_chunk(solution):
    """The warnings module is process-global; the threaded driver must still file every chunk's
    solver warnings with that chunk (k = 4 raises KBiasWarning in each of the 4 chunks)."""
    kw = dict(stats=["pst"], chunk=CHUNK, candidates=4)
    one = sample(solution, N, SEED, threads=1, **kw)
    two = sample(solution, N, SEED, threads=2, **kw)
    assert f"KBiasWarning in {N // CHUNK} of {N // CHUNK} chunks" in one.attrs["solver_warnings"]
    assert one.attrs["solver_warnings"] == two.attrs["solver_warnings"]
    assert np.array_equal(one.pst_weight.values, two.pst_weight.values)


def test_candidates_set_the_draw_and_are_recorded(solution, reference):
    assert reference.attrs["candidates"] == sampling.SAMPLE_CANDIDATES
    more = sample(solution, N, SEED, stats=["pst"], chunk=CHUNK, candidates=16)
    assert more.attrs["candidates"] == 16
    assert not np.array_equal(more.pst_weight.values, reference.pst_weight.values)
    # the same grains (the fabric is drawn first), other candidates: the totals agree
    assert float(more.pst_weight.sum() + more.pst_outside) == pytest.approx(N, rel=1e-12)


def test_msa_solution_samples(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sol = solve(Scene(), SolverConfig(method="msa-1", n_grains=2000, max_iter=30), seed=2)
    p = tmp_path / "msa.nc"
    sol.to_netcdf(p)
    r = sample(str(p), 1500, 4, stats=ALL, chunk=500)
    assert r.attrs["method"] == "msa-1" and r.attrs["source_solution"] == str(p)
    assert float(r.pst_weight.sum() + r.pst_outside) == pytest.approx(1500, rel=1e-12)
    assert float(r.pair_sum_w.sum()) == pytest.approx(1500, rel=1e-12)
    assert np.isfinite(float(r.pair_crossover))
    assert_identical(r, sample(str(p), 1500, 4, stats=ALL, chunk=500))


def test_interrupt_keeps_the_chunks_done(solution, reference):
    calls = []

    def progress(done, total, elapsed):
        calls.append(done)
        if len(calls) == 2:
            raise KeyboardInterrupt

    got = sample(solution, N, SEED, stats=["pst", "pair"], chunk=CHUNK, progress=progress)
    assert got.attrs["partial"] == 1 and got.attrs["n_grains_done"] == 2 * CHUNK
    assert got.attrs["n_grains_requested"] == N
    assert float(got.pst_weight.sum() + got.pst_outside) == pytest.approx(2 * CHUNK, rel=1e-12)
    # the first two chunks of the full run
    law = law_from_dataset(solution)
    two = add_partials(compute_chunk(law, 0, CHUNK, SEED, ["pst"]), compute_chunk(law, 1, CHUNK, SEED, ["pst"]))
    assert np.array_equal(two.arrays["pst/weight"].reshape(200, 200), got.pst_weight.values)


def test_a_registered_statistic_is_sampled(solution):
    def mean_t(sums, n, law):
        return {"sum_wt": sampling.make_variable((), sums["sum_wt"][0], "sum of w t/<t>", "grains")}

    @register("test_mean_t", "sum of w t/<t>", mean_t)
    def _acc(b):
        return {"sum_wt": np.array([np.sum(b.W * b.tn)])}

    try:
        r = sample(solution, 1000, 1, stats=["test_mean_t"], chunk=400)
        # the map rescales <t> to the target per chunk
        assert float(r.sum_wt) / 1000 == pytest.approx(1.0, rel=1e-9)
    finally:
        STATS.pop("test_mean_t")


@pytest.mark.parametrize("name", ALL)
def test_compiled_statistics_match_numpy(name, solution, monkeypatch):
    """Each statistic's compiled pass gives its numpy path's sums: the same bins, the same weights,
    summed in another order (per grain block), so equal to rounding: n k terms of at most the
    largest sum, about 2 x 10^4 x 1e-16 relative; 1e-11 of the largest entry is the bound.  A bin
    off by one moves a whole weight (>= 1e-6 of the largest entry here) and fails."""
    from edwards_full import _kernels

    if not _kernels.AVAILABLE:
        pytest.skip("numba not installed")
    law = law_from_dataset(solution)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        grains, _ = draw_chunk(law, 3000, np.random.default_rng(chunk_seed(2, 0)))
    got = {}
    for enabled in (True, False):
        monkeypatch.setattr(_kernels, "ENABLED", enabled)
        got[enabled] = STATS[name].accumulate(sampling.Block(law, grains, slice(0, grains.n)))
    assert set(got[True]) == set(got[False])
    for key, ref in got[False].items():
        scale = max(float(np.max(np.abs(ref))), 1e-300)
        assert got[True][key].shape == ref.shape, key
        assert np.max(np.abs(got[True][key] - ref)) <= 1e-11 * scale, key


def test_statistics_run_with_blas_on_one_thread(solution):
    """A statistic that calls BLAS must not start OpenBLAS's spinning worker threads (they cost a
    third of the throughput, data/sampling.md): during sampling every BLAS library reports one thread, on 1
    and on 2 sampler threads, and the limit is lifted afterwards."""
    threadpoolctl = pytest.importorskip("threadpoolctl")
    seen = []

    def to_ds(sums, n, law):
        return {"blas_probe": sampling.make_variable((), sums["x"][0], "probe")}

    @register("test_blas_probe", "BLAS thread count probe", to_ds)
    def _probe(b):
        seen.extend(i["num_threads"] for i in threadpoolctl.threadpool_info() if i["user_api"] == "blas")
        return {"x": np.array([float(np.dot(b.W.ravel(), b.W.ravel()))])}

    before = [i["num_threads"] for i in threadpoolctl.threadpool_info() if i["user_api"] == "blas"]
    try:
        for threads in (1, 2):
            sample(solution, 1200, 1, stats=["test_blas_probe"], chunk=400, threads=threads)
    finally:
        STATS.pop("test_blas_probe")
    assert seen and set(seen) == {1}
    assert [i["num_threads"] for i in threadpoolctl.threadpool_info() if i["user_api"] == "blas"] == before


@pytest.mark.parametrize("kw, match", [
    (dict(n_grains=0), "number of grains must be >= 1"),
    (dict(n_grains=2.5), "number of grains must be an integer"),
    (dict(chunk=0), "chunk must be >= 1"),
    (dict(seed=-1), "seed must be >= 0"),
    (dict(stats=["pst", "nope", "bogus"]), "unknown statistic(s) 'nope', 'bogus'"),
    (dict(stats=[]), "no statistic requested"),
    (dict(workers=2, scheduler="tcp://127.0.0.1:1"), "at most one of"),
    (dict(workers=0), "workers must be >= 1"),
    (dict(candidates=1), "candidates must be >= 2"),
    (dict(threads=0), "threads must be >= 1"),
])
def test_bad_arguments_are_refused(solution, kw, match, monkeypatch):
    monkeypatch.setattr(sampling, "compute_chunk", lambda *a, **k: pytest.fail("computed before validating"))
    args = dict(n_grains=100, seed=0, stats=["pst"], chunk=10) | kw
    with pytest.raises(SamplingError) as err:
        sample(solution, **args)
    assert match in str(err.value)


def test_paper_protocol_and_non_solutions_are_refused(solution):
    paper = solution.copy()
    paper.attrs = dict(solution.attrs, scene=Scene(protocol="paper").to_json())
    with pytest.raises(SamplingError, match="only the exact protocol"):
        sample(paper, 10, 0, stats=["pst"])
    with pytest.raises(SamplingError, match="solution"):
        sample(xr.Dataset(), 10, 0, stats=["pst"])
    with pytest.raises(SamplingError, match="expected a solution"):
        sample(np.zeros(3), 10, 0, stats=["pst"])


def test_without_dask_the_flags_fail_clearly(solution, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    with pytest.raises(sampling.DaskUnavailableError, match="not installed"):
        sample(solution, 10, 0, stats=["pst"], workers=2)
    with pytest.raises(sampling.DaskUnavailableError, match="not installed"):
        sample(solution, 10, 0, stats=["pst"], scheduler="tcp://127.0.0.1:8786")
    r = sample(solution, 10, 0, stats=["pst"], chunk=5)  # the in-process path still runs
    assert r.attrs["n_grains_done"] == 10


def _cli(args, capsys):
    code = main(args)
    return code, capsys.readouterr().err


def test_cli_writes_a_file(solution_path, tmp_path, capsys):
    out = tmp_path / "stats.nc"
    code, err = _cli(["sample", str(solution_path), "--grains", "1200", "--seed", "3", "--stat", "pst",
                      "--stat", "pair", "--out", str(out), "--chunk", "500"], capsys)
    assert code == 0, err
    assert "grains/s" in err and "wrote" in err
    with xr.open_dataset(out, engine="netcdf4") as ds:
        ds.load()
    assert ds.attrs["partial"] == 0 and ds.attrs["n_grains_done"] == 1200 and ds.attrs["chunk"] == 500
    assert ds.attrs["method"] == "full" and ds.attrs["seed"] == 3 and ds.attrs["stats"] == "pst,pair"
    assert ds.pair_corr.attrs["long_name"]
    api = sample(read(solution_path), 1200, 3, stats=["pst", "pair"], chunk=500)
    assert np.array_equal(ds.pair_hist.values, api.pair_hist.values)


def test_cli_interrupt_writes_partial(solution_path, tmp_path, capsys, monkeypatch):
    real = sampling.compute_chunk

    def flaky(law, index, *a, **k):
        # chunk 2 by its index, not "the third call": on 2 threads the calls may start out of order
        if index == 2:
            raise KeyboardInterrupt
        return real(law, index, *a, **k)

    monkeypatch.setattr(sampling, "compute_chunk", flaky)
    out = tmp_path / "partial.nc"
    code, err = _cli(["sample", str(solution_path), "--grains", "2000", "--stat", "pst", "--out", str(out),
                      "--chunk", "400", "--quiet"], capsys)
    assert code == 130
    assert not out.exists()  # the chunks done go beside --out, never over it
    with xr.open_dataset(tmp_path / "partial.partial.nc", engine="netcdf4") as ds:
        assert ds.attrs["partial"] == 1 and ds.attrs["n_grains_done"] == 800
        assert float(ds.pst_weight.sum() + ds.pst_outside) == pytest.approx(800, rel=1e-12)


@pytest.mark.parametrize("extra, match", [
    (["--grains", "0"], "--grains must be >= 1"),
    (["--grains", "10", "--chunk", "0"], "--chunk must be >= 1"),
    (["--grains", "10", "--stat", "foo", "--stat", "bar"], "unknown statistic(s) 'foo', 'bar'"),
    (["--grains", "10", "--workers", "2", "--scheduler", "tcp://x:1"], "not both"),
    (["--grains", "10", "--candidates", "1"], "--candidates must be >= 2"),
])
def test_cli_bad_arguments_exit_2_with_one_line(solution_path, tmp_path, capsys, extra, match):
    out = tmp_path / "x.nc"
    args = ["sample", str(solution_path), "--out", str(out)] + extra
    if "--stat" not in extra:
        args += ["--stat", "pst"]
    code, err = _cli(args, capsys)
    lines = [ln for ln in err.strip().splitlines() if ln]
    assert code == 2 and len(lines) == 1 and match in lines[0], err
    assert not out.exists()


def test_cli_refuses_a_file_that_is_not_a_solution(tmp_path, capsys):
    bad = tmp_path / "bad.nc"
    bad.write_text("not netcdf")
    out = tmp_path / "x.nc"
    code, err = _cli(["sample", str(bad), "--grains", "10", "--stat", "pst", "--out", str(out)], capsys)
    lines = [ln for ln in err.strip().splitlines() if ln]
    assert code == 2 and len(lines) == 1 and "not a NetCDF file" in lines[0], err
    code, err = _cli(["sample", str(tmp_path / "missing.nc"), "--grains", "10", "--stat", "pst", "--out",
                      str(out)], capsys)
    assert code == 2 and "no such file" in err and not out.exists()


def test_sample_benchmark_runs(solution_path, capsys):
    """The throughput study's rows (speed is measured there, never asserted)."""
    import json

    from studies import sample_benchmark

    assert sample_benchmark.main([str(solution_path), "--grains", "3000"]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.strip().splitlines()]
    assert [r["stats"] for r in rows] == ["pst", "pst", "pst", "pst,pair,upsilon"]
    assert [r["candidates"] for r in rows] == [8, 8, 32, 8]
    assert all(r["grains_per_second"] > 0 and r["n_grains"] == 3000 for r in rows)
