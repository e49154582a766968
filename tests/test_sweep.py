"""Sweeps (edwards_full.sweep, ``edwards-full sweep``): checked before any solve, the same bits in process
and on two Dask workers, the same bits after a crash and ``--resume``, warm starts recorded.

The sweep is 2 x 2 points of the MSTE at 1000 grains (a second or two a point): the claims here are
bookkeeping (bits, files, labels), not statistics, so no tolerance is involved: the combined files
are compared byte for byte, every variable but the measured ones (``TIMING_VARIABLES``).
"""
from __future__ import annotations

import json

import numpy as np
import pytest
import xarray as xr

from edwards_full import cli
from edwards_full.errors import SolverFailure, SweepError
from edwards_full.sweep import TIMING_VARIABLES, parse_spec, point_seed, points_dir, run_sweep

SPEC = {"scene": {"fabric": {"kind": "anisotropic", "quartered": False}},
        "config": {"method": "msa-1", "n_grains": 1000, "max_iter": 12, "min_iter": 3, "tol": 3.0},
        "seed": 5, "axes": {"stress.ratio": [1.0, 1.3], "fabric.epsilon": [0.0, 0.5]},
        # requested outputs, computed on the worker from the Solution: in the bits compared below too
        "outputs": ["P_f_pooled", "load_ratio_pooled"]}


def _same_bits(a: xr.Dataset, b: xr.Dataset) -> None:
    assert set(a.variables) == set(b.variables)
    for name in a.variables:
        if name in TIMING_VARIABLES:
            continue
        x, y = a[name].values, b[name].values
        assert x.dtype == y.dtype and x.shape == y.shape, name
        assert x.tobytes() == y.tobytes() if x.dtype != object else list(x.ravel()) == list(y.ravel()), name
    assert a.attrs == b.attrs


@pytest.fixture(scope="module")
def spec():
    return parse_spec(json.loads(json.dumps(SPEC)))


@pytest.fixture(scope="module")
def in_process(spec, tmp_path_factory):
    d = tmp_path_factory.mktemp("sweep")
    return {warm: run_sweep(spec, d / f"warm{int(warm)}.nc", warm=warm, progress=False) for warm in (False, True)}


def test_dims_status_and_seeds(spec, in_process):
    ds = in_process[False]
    assert ds["P_f"].dims == ("stress_ratio", "fabric_epsilon", "f")
    assert list(ds.stress_ratio.values) == [1.0, 1.3] and ds.stress_ratio.attrs["field"] == "stress.ratio"
    np.testing.assert_allclose(ds.target_ratio.values, [[1.0, 1.0], [1.3, 1.3]])
    # each point's seed is the SeedSequence child keyed by its index, whatever finished first
    assert [int(s) for s in ds.point_seed.values.ravel()] == [point_seed(5, i) for i in range(4)]
    assert len(set(ds.point_seed.values.ravel())) == 4
    assert set(ds.status.values.ravel()) <= {"converged", "not-converged", "stress-target-missed", "failed"}
    assert np.all(ds.iterations.values > 0) and np.all(ds.wall_time.values > 0)
    assert np.all(ds.start.values == "cold") and np.all(ds.start_index.values == -1)


def test_warm_starts_are_a_fixed_chain_and_recorded(in_process):
    cold, warm = in_process[False], in_process[True]
    assert list(warm.start.values[0]) == ["cold", "cold"]  # the first axis' first row starts the chains
    # ratio 1.3 starts from ratio 1.0 at the same epsilon: index 2 <- 0, 3 <- 1 (where that converged)
    for j in range(2):
        pred_ok = cold.status.values[0, j] == "converged"  # the predecessor is the same solve in both sweeps
        assert warm.start_index.values[1, j] == (j if pred_ok else -1)
        assert warm.start.values[1, j] == (f"warm from point {j}" if pred_ok else
                                           f"cold (predecessor {j} {cold.status.values[0, j]})")
    assert (warm.start_index.values[1] >= 0).any(), "no warm start was exercised"
    # cold points of both sweeps are the same solves (same seeds): the same bits
    np.testing.assert_array_equal(warm.P_f.values[0], cold.P_f.values[0])
    assert warm.attrs["warm"] == 1 and cold.attrs["warm"] == 0


def test_two_dask_workers_give_the_same_bits(spec, in_process, tmp_path):
    """A warm sweep on two workers: the chains are Dask dependencies, the points land in any order."""
    distributed = pytest.importorskip("distributed")
    import logging

    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  silence_logs=logging.ERROR) as cluster, distributed.Client(cluster) as client:
        # warm: the chains are Dask dependencies; their first points are cold ones (the cold sweep's bits)
        got = run_sweep(spec, tmp_path / "dask.nc", client=client, warm=True, progress=False)
    _same_bits(got, in_process[True])


def test_kill_9_then_resume_gives_the_same_bits(spec, in_process, tmp_path):
    """The command killed by SIGKILL once it has written a point, then ``--resume``: the same bits as an
    uninterrupted run (point files are written atomically: a half-written one is a ``.part`` file)."""
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    out = tmp_path / "crash.nc"
    spec_file = _spec_file(tmp_path)
    root = Path(__file__).resolve().parents[1]
    env = {**os.environ, "PYTHONPATH": str(root) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.Popen([sys.executable, "-m", "edwards_full", "sweep", spec_file, "--out", str(out), "--warm",
                             "--quiet"], env=env, cwd=tmp_path)
    try:
        first = points_dir(out) / "0.nc"
        deadline = time.monotonic() + 120
        while not first.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert first.exists(), "the sweep wrote no point"
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    assert proc.returncode == -signal.SIGKILL and not out.exists()
    assert len(list(points_dir(out).glob("[0-9]*.nc"))) < 4
    with pytest.raises(SweepError, match="--resume"):  # never overwrites finished points silently
        run_sweep(spec, out, warm=True, progress=False)
    with pytest.raises(SweepError, match="another sweep"):  # nor resumes another sweep's
        run_sweep(spec, out, warm=False, resume=True, progress=False)
    assert cli.main(["sweep", spec_file, "--out", str(out), "--resume", "--warm", "--quiet"]) == 0
    _same_bits(xr.open_dataset(out).load(), in_process[True])


def test_a_failed_point_is_kept_with_its_status(spec, tmp_path, monkeypatch):
    from edwards_full import api

    real = api.solve

    def flaky(scene, config, seed, **kw):
        if seed == point_seed(5, 1):
            raise SolverFailure("simulated: NaN at iteration 3", None)
        return real(scene, config, seed, **kw)

    monkeypatch.setattr(api, "solve", flaky)
    small = parse_spec({**SPEC, "axes": {"stress.ratio": [1.0], "fabric.epsilon": [0.0, 0.5]}})
    ds = run_sweep(small, tmp_path / "f.nc", progress=False)
    assert ds.status.values[0, 1] == "failed" and ds.status.values[0, 0] != "failed"
    assert "simulated" in ds.message.values[0, 1] and np.all(np.isnan(ds.P_f.values[0, 1]))
    assert ds.attrs["n_failed"] == 1


def _spec_file(tmp_path, spec=SPEC) -> str:
    p = tmp_path / "spec.json"
    p.write_text(json.dumps(spec))
    return str(p)


@pytest.mark.parametrize("change, message", [
    ({"axes": {"fabric.epsilom": [0.1]}}, "unknown sweep field 'fabric.epsilom'"),
    ({"axes": {"stress.ratio": []}}, "axis 'stress.ratio' is empty"),
    ({"axes": {"fabric.epsilon": [0.2, 1.5]}}, "point 1 (fabric.epsilon = 1.5): fabric epsilon 1.5 must lie"),
    ({"axes": {"k": [1]}, "config": {"method": "full"}}, "point 0 (k = 1)"),
    ({"axes": {"method": ["msa-1", "nope"]}}, "unknown method 'nope'"),
    ({"axes": {"stress.ratio": [1.0, "x"]}}, "mixes types"),
    ({"colour": 1}, "unknown key(s) ['colour']"),
])
def test_a_bad_spec_is_one_line_and_exit_2_before_any_solve(tmp_path, capsys, change, message):
    bad = {**SPEC, **change}
    out = tmp_path / "bad.nc"
    assert cli.main(["sweep", _spec_file(tmp_path, bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not points_dir(out).exists()  # nothing was started


def test_bad_executor_arguments_exit_2(tmp_path, capsys):
    spec = _spec_file(tmp_path)
    assert cli.main(["sweep", spec, "--out", str(tmp_path / "x.nc"), "--workers", "2", "--scheduler", "a:1"]) == 2
    assert cli.main(["sweep", spec, "--out", str(tmp_path / "x.nc"), "--workers", "0"]) == 2
    assert cli.main(["sweep", spec, "--out", str(tmp_path / "x.nc"), "--scheduler", "nowhere"]) == 2
    assert cli.main(["sweep", str(tmp_path / "missing.json"), "--out", str(tmp_path / "x.nc")]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 4 and all(line.startswith("edwards-full: error:") for line in lines)


def test_the_names_are_the_schema_s(in_process):
    """Every name of a combined file has its entry in schema.SWEEP (or the solution's, for its scalars), with
    the entry's long_name and units, the sweep axes first; every global attribute is documented."""
    from edwards_full import schema

    ds = in_process[False]
    for name in ds.variables:
        if name in ds.dims and "field" in ds[name].attrs:  # an axis: named after its field
            continue
        e = schema.sweep_entry(name)
        v = ds[name]
        assert v.attrs["long_name"] == e.long_name and v.attrs["units"] == e.units, name
        axes = () if e.coord else ("stress_ratio", "fabric_epsilon")  # a solution scalar gains the axes too
        assert v.dims == axes + tuple(d for d in e.dims if d != "(axes)"), name
    documented = {a.name for g in schema.SWEEP for a in g.attrs}
    assert set(ds.attrs) <= documented, set(ds.attrs) - documented
    assert set(schema.required_variables("sweep")) <= set(ds.variables) | {"(axis)"}


def test_replica_seeds_are_common_across_the_other_fields():
    """``"seeds": "replica"``: one seed per value of the seed axis, shared by every other field (common random
    numbers); the default: every point its own."""
    grid = parse_spec({**SPEC, "axes": {"k": [4, 8], "seed": [0, 1]}, "config": {"method": "full"},
                       "seeds": "replica"})
    seeds = [grid.seed_of(p) for p in grid.points()]  # (k, seed) in C order
    assert seeds[0] == seeds[2] and seeds[1] == seeds[3] and seeds[0] != seeds[1]
    assert seeds[:2] == [point_seed(5, 0), point_seed(5, 1)]
    default = parse_spec({**SPEC, "axes": {"k": [4, 8], "seed": [0, 1]}, "config": {"method": "full"}})
    assert len({default.seed_of(p) for p in default.points()}) == 4
    with pytest.raises(SweepError, match="needs a seed axis"):
        parse_spec({**SPEC, "seeds": "replica"})


def test_points_start_coarse_to_fine_and_chains_in_order():
    """A stopped sweep has covered its whole range (ends first, then middles); a warm chain runs in order."""
    from edwards_full.sweep import _coarse_ranks, solve_order

    assert sorted(_coarse_ranks(6)) == list(range(6))
    r = _coarse_ranks(6)
    assert r[0] == 0 and r[5] == 1 and r[2] == 2  # both ends, then the middle
    sp = parse_spec({**SPEC, "axes": {"stress.ratio": [1.0, 1.2, 1.4, 1.6, 1.8, 2.0], "fabric.epsilon": [0.0, 0.5]}})
    first = [tuple(p.values.values()) for p in solve_order(sp, sp.points(), warm=False)[:4]]
    assert set(first) == {(1.0, 0.0), (1.0, 0.5), (2.0, 0.0), (2.0, 0.5)}
    for warm in (True,):
        order = [p.index for p in solve_order(sp, sp.points(), warm)]
        for p in sp.points():
            pred = sp.predecessor(p)
            assert pred is None or order.index(pred) < order.index(p.index)


def test_value_seeds_refused_points_and_outputs_are_the_solve_s(tmp_path):
    """``"seeds": "value"``: a point of seed s is ``solve(scene, config, seed=s)`` itself (its pooled-grain
    histogram, a requested output, the same bits as one computed from that solve); ``"refused": "keep"``:
    a point the method refuses (k = 1) is a failed point with its error class, the others run."""
    from edwards_full import Scene, SolverConfig, solve
    from edwards_full.fixedpoint import pf_histogram
    from edwards_full.sweep.outputs import POOLED_EDGES

    body = {"config": {"n_grains": 1000, "max_iter": 12, "min_iter": 3, "tol": 3.0}, "seeds": "value",
            "refused": "keep", "outputs": ["P_f_pooled", "load_ratio_pooled", "seconds_to_convergence"],
            "points": [{"method": "msa-1", "k": 32, "seed": 3}, {"method": "full", "k": 1, "seed": 3}]}
    sp = parse_spec(body)
    assert [sp.seed_of(p) for p in sp.points()] == [3, 3]
    ds = run_sweep(sp, tmp_path / "v.nc", progress=False)
    assert list(ds.status.values) == [str(ds.status.values[0]), "failed"] and ds.status.values[0] != "failed"
    assert list(ds.error.values) == ["", "SceneError"] and "k = 1" in ds.message.values[1]
    assert np.all(np.isnan(ds.P_f_pooled.values[1])) and np.isnan(ds.load_ratio_pooled.values[1])
    sol = solve(Scene(), SolverConfig(method="msa-1", n_grains=1000, max_iter=12, min_iter=3, tol=3.0), seed=3)
    assert ds.P_f_pooled.values[0].tobytes() == pf_histogram(sol.result.pooled_parts(), POOLED_EDGES).tobytes()
    wx, wy = sol.result.pooled_mean_loads()
    assert ds.load_ratio_pooled.values[0] == wx / wy
    assert ds.load_ratio_pooled.values[0] == pytest.approx(sol.sample.load_ratio(), rel=1e-12)  # the pool's, made
    assert "seconds_to_convergence" in ds.attrs["timing_variables"].split()
    with pytest.raises(SweepError, match="point 1 .*k = 1"):  # the default: the sweep is refused
        parse_spec({**body, "refused": "error"})
    with pytest.raises(SweepError, match="unknown or repeated output"):
        parse_spec({**body, "outputs": ["P_f_pooled", "nope"]})
    with pytest.raises(SweepError, match="integer seed values"):
        parse_spec({**body, "points": [{"method": "msa-1", "k": 32, "seed": 1.5}]})
