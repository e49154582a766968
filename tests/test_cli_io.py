"""The command line and solution files: contracts other tools rely on."""
from __future__ import annotations

import json
import subprocess
import sys
import warnings

import numpy as np
import pytest
import xarray as xr

from edwards_full import Scene, SolverConfig, solve
from edwards_full.cli import main
from edwards_full.io import REQUIRED_ATTRS, REQUIRED_VARS, NotASolutionError, density_from_dataset, read


def run_cli(args, capsys):
    code = main(args)
    err = capsys.readouterr().err
    return code, err


@pytest.mark.parametrize("args, match", [
    (["solve", "--method", "msa-3", "--out", "x.nc"], "method"),
    (["solve", "--grains", "0", "--out", "x.nc"], "number of grains"),
    (["solve", "--grains", "-3", "--out", "x.nc"], "number of grains"),
    (["solve", "--out", "/nonexistent/dir/x.nc"], "does not exist"),
    (["solve", "--method", "full", "--protocol", "paper", "--out", "x.nc"], "exact"),
    (["solve", "--k", "0", "--out", "x.nc"], "k must be"),
    (["solve", "--method", "full", "--k", "1", "--out", "x.nc"], "k = 1"),  # a method rule, checked before work
    (["main", "--grains", "0", "--out", "."], "number of grains"),
])
def test_bad_arguments_exit_with_one_line(args, match, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, err = run_cli(args, capsys)
    assert code == 2
    lines = [ln for ln in err.strip().splitlines() if ln]
    assert len(lines) == 1 and match in lines[0], err
    assert not (tmp_path / "x.nc").exists()


def test_bad_scene_file_is_named(capsys, tmp_path):
    bad = tmp_path / "scene.json"
    bad.write_text(json.dumps({"fabric": {"exclusion": 2.0}}))
    code, err = run_cli(["solve", "--scene", str(bad), "--out", str(tmp_path / "x.nc")], capsys)
    assert code == 2 and "impossible fabric" in err and len(err.strip().splitlines()) == 1


def test_a_method_rule_on_the_scene_is_one_line(capsys, tmp_path):
    """The MSTE pools contacts by the reflections; a fabric leaning at phi = 0.3 lacks them."""
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps({"fabric": {"kind": "anisotropic", "epsilon": 0.3, "phi": 0.3}}))
    out = tmp_path / "x.nc"
    code, err = run_cli(["solve", "--method", "msa-1", "--scene", str(scene), "--out", str(out)], capsys)
    lines = [ln for ln in err.strip().splitlines() if ln]
    assert code == 2 and len(lines) == 1 and "reflections" in lines[0], err
    assert not out.exists()


def test_scene_default_round_trips(capsys):
    assert main(["scene", "--default"]) == 0
    out = capsys.readouterr().out
    assert Scene.from_json(out) == Scene()


def test_solve_writes_a_solution_with_every_required_name(tmp_path, capsys):
    out = tmp_path / "sol.nc"
    figs = tmp_path / "figs"
    code = main(["solve", "--method", "msa-1", "--grains", "3000", "--seed", "5", "--out", str(out),
                 "--figures", str(figs)])
    assert code == 0
    err = capsys.readouterr().err
    assert "iter" in err  # the progress display
    ds = read(out)
    for name in REQUIRED_VARS:
        assert name in ds.variables
        assert "long_name" in ds[name].attrs and "units" in ds[name].attrs
    for name in REQUIRED_ATTRS:
        assert name in ds.attrs
    for name in ("Conventions", "title", "history", "source"):
        assert name in ds.attrs
    assert ds.attrs["method"] == "msa-1" and ds.attrs["seed"] == 5 and ds.attrs["n_grains"] == 3000
    assert Scene.from_json(ds.attrs["scene"]) == Scene()
    assert np.trapezoid(ds.P_f.values, ds.f.values) == pytest.approx(1.0, abs=0.02)
    assert len(list(figs.glob("*.png"))) == 8


@pytest.mark.parametrize("how", ["fork", "spawn"])
def test_main_job_solves_the_msa_beside_and_writes_what_a_solve_here_writes(tmp_path, how):
    """The main job solves the MSTE in a second process beside the full solver: its files are those of the
    same solves in this process, bit for bit but for the run's provenance and wall clock (a process that
    drew other numbers, or wrote before its solve ended, differs), with every figure.  A fresh command
    forks that process (no kernel has run yet); this test process, whose kernels' threads run, spawns it."""
    from edwards_full import _kernels
    from edwards_full.cli import _child_context
    from edwards_full.provenance import PER_RUN

    out = tmp_path / "main"
    argv = ["main", "--grains", "1500", "--seed", "2", "--out", str(out), "--quiet"]
    if how == "fork":
        if sys.platform.startswith("linux"):  # what a fresh command chooses
            probe = subprocess.run([sys.executable, "-c", "from edwards_full.cli import _child_context; "
                                    "print(_child_context().get_start_method())"], capture_output=True, text=True)
            assert probe.stdout.strip() == "fork", probe.stderr
        r = subprocess.run([sys.executable, "-m", "edwards_full", *argv], capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stderr
    else:
        with warnings.catch_warnings():  # a tiny solve that only starts the kernels' threads: its warnings are moot
            warnings.simplefilter("ignore")
            solve(Scene(), SolverConfig(method="full", n_grains=300, k=4, max_iter=2, min_iter=1), seed=1)
        if _kernels.enabled():
            assert _kernels.threads_started() and _child_context().get_start_method() == "spawn"
        assert main(argv) == 0
    for fig in ("figures_full", "figures_msa-1"):
        assert len(list((out / fig).glob("*.png"))) == 8
    assert len(list((out / "figures_overlay").glob("*.png"))) == 4
    for method in ("full", "msa-1"):
        solve(Scene(), SolverConfig(method=method, n_grains=1500), seed=2).to_netcdf(tmp_path / f"{method}.nc")
        a, b = (read(p).drop_vars("wall_time") for p in (out / f"{method}.nc", tmp_path / f"{method}.nc"))
        for ds in (a, b):
            for key in PER_RUN:
                ds.attrs.pop(key, None)
        xr.testing.assert_identical(a, b)


def test_read_refuses_what_is_not_a_solution(tmp_path):
    text = tmp_path / "notes.nc"
    text.write_text("hello")
    with pytest.raises(NotASolutionError, match="not a NetCDF"):
        read(text)
    other = tmp_path / "other.nc"
    xr.Dataset({"temperature": ("x", np.arange(3.0))}).to_netcdf(other)
    with pytest.raises(NotASolutionError, match="missing variable f, variable P_f"):
        read(other)
    with pytest.raises(NotASolutionError, match="no such file"):
        read(tmp_path / "absent.nc")
    code = main(["solve", "--start", str(other), "--grains", "100", "--out", str(tmp_path / "x.nc")])
    assert code == 2


def test_density_round_trips_through_the_file(small_full, small_full_path):
    dens = density_from_dataset(read(small_full_path))
    mine = small_full.result.state.density
    F = np.linspace(0.0, 3.0, 50)
    th = np.full_like(F, 0.3)
    assert np.allclose(dens.log_pdf(F, th), mine.log_pdf(F, th), atol=1e-6)


def test_checkpoint_resume_reproduces_the_run(tmp_path):
    """Five iterations, checkpoint, resume to ten (max_iter counts the whole run): the same as ten in one
    go, bit for bit, the first residuals after the checkpoint included (the checkpoint keeps the last
    laws; the whole file is compared in tests/test_robustness.py)."""
    import warnings

    from edwards_full import NonConvergenceWarning
    from edwards_full.errors import CheckpointError

    ck = tmp_path / "ck.nc"
    base = dict(method="full", n_grains=2000, k=4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        solve(Scene(), SolverConfig(**base, max_iter=5, min_iter=5), seed=3, checkpoint=ck, checkpoint_every=5)
        with pytest.raises(CheckpointError, match="already holds 5 iterations"):
            solve(Scene(), SolverConfig(**base, max_iter=5, min_iter=5), seed=3, resume=ck)
        resumed = solve(Scene(), SolverConfig(**base, max_iter=10, min_iter=10), seed=3, resume=ck)
        straight = solve(Scene(), SolverConfig(**base, max_iter=10, min_iter=10), seed=3)
    rb, rc = resumed.result.history, straight.result.history
    for key in ("residual", "residual_lag", "noise_floor", "ess", "lambda_x", "mean_w_x"):
        assert np.array_equal(rb[key], rc[key], equal_nan=True), key
    with pytest.raises(CheckpointError, match="k 4, not 8"):
        solve(Scene(), SolverConfig(**{**base, "k": 8}), seed=3, resume=ck)
    with pytest.raises(CheckpointError, match="seed 3, not 4"):
        solve(Scene(), SolverConfig(**base, max_iter=10), seed=4, resume=ck)


def test_an_interrupt_while_the_file_is_written_keeps_the_finished_solve(tmp_path, monkeypatch, capsys):
    """Ctrl-C (or SIGTERM) after the solve, while its outputs are built: the converged solve is written
    beside --out as a partial file (fits skipped, converged = 1), and the interrupt goes on."""
    from edwards_full import api
    from edwards_full.cli import _run_solve

    real, calls = api.Solution.to_netcdf, []

    def interrupted_once(self, path):
        calls.append(path)
        if len(calls) == 1:
            raise KeyboardInterrupt
        return real(self, path)

    monkeypatch.setattr(api.Solution, "to_netcdf", interrupted_once)
    out = tmp_path / "x.nc"
    with pytest.raises(KeyboardInterrupt):
        _run_solve(Scene(), SolverConfig(method="msa-1", n_grains=500, max_iter=12, min_iter=3, tol=3.0), 1, out,
                   None, True)
    assert not out.exists() and calls[1] == tmp_path / "x.partial.nc"
    assert read(calls[1]).attrs["converged"] == 1
    assert "interrupted while its file was written" in capsys.readouterr().err


def test_python_m_entry_point():
    r = subprocess.run([sys.executable, "-m", "edwards_full", "scene", "--default"], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0 and Scene.from_json(r.stdout) == Scene()


def test_resume_inside_and_after_the_burn_in_on_a_share_of_the_grains(tmp_path):
    """10 000 grains: the default burn-in steps 4096 of them first (smaller runs have no such stage).  Stopped
    (Ctrl-C) inside that stage and just after its switch to all the grains, then resumed from the last
    checkpoint: the history (residuals, floors, grains and k of every iteration), the iteration it converged
    at and the pooled grains are the uninterrupted run's, bit for bit (the checkpoint holds the stage)."""
    import warnings

    class Stop:
        def __init__(self, at):
            self.at = at

        def __call__(self, it, hist):
            if it == self.at:
                raise KeyboardInterrupt

    cfg = SolverConfig(method="full", n_grains=10_000, k=8, max_iter=30)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        straight = solve(Scene(), cfg, seed=3)
        grains = straight.result.history["grains"]
        first_all = grains.index(10_000.0)  # the first iteration on all the grains
        assert 0 < first_all and grains[0] == 4096.0
        for at in (2, first_all + 1):
            ck = tmp_path / f"ck{at}.nc"
            try:
                solve(Scene(), cfg, seed=3, checkpoint=ck, checkpoint_every=2, progress=Stop(at))
            except KeyboardInterrupt:
                pass
            res = solve(Scene(), cfg, seed=3, resume=ck)
            a, b = res.result.history, straight.result.history
            for key in ("residual", "residual_lag", "noise_floor", "grains", "candidates"):
                assert np.array_equal(a[key], b[key], equal_nan=True), (at, key)
            assert res.result.converged_at == straight.result.converged_at
            assert np.array_equal(res.sample.t, straight.sample.t)
