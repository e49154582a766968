"""Bad input, failures and interrupts through the command line (issue 14).

Every case of :data:`studies.robustness_table.CASES` runs ``edwards-full ARGS`` in a child process
(forked from a fresh interpreter that imported the package once: the CLI exactly as
``python -m edwards_full`` runs it, without 3 s of imports per case) in a directory holding only its
inputs, and must be *handled*: exit status 2 (74 for a full disk), exactly one line on stderr naming
the problem, no traceback, every input unchanged (SHA-256 before and after), nothing written (no
output, no ``.part``).  The same list, run against a tree, gives data/robustness.md's table.

The interrupt tests signal such a child (SIGINT, SIGTERM, SIGKILL) in the middle of a solve or a
sample; the resume and seed tests compare whole files with ``xarray.testing.assert_identical``.
"""
from __future__ import annotations

import hashlib
import signal
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from edwards_full import Fabric, Scene, SolverConfig, solve
from studies.robustness_table import CASES, GOOD, Runner, run_all

ROOT = Path(__file__).resolve().parents[1]

#: what legitimately differs between two runs of the same scene, settings and seed: the time taken
#: (the history variable wall_time) and when / how it was run (attributes; the others are data)
WALL_CLOCK_VARIABLES = ("wall_time",)
# the attributes that legitimately differ between two runs: when and how it ran (provenance.PER_RUN: the
# command line, the time, the checkout's commit and the library versions) and the wall clock
from edwards_full.provenance import PER_RUN  # noqa: E402

WALL_CLOCK_ATTRS = tuple(dict.fromkeys(PER_RUN + ("wall_time", "executed_on")))


@pytest.fixture(scope="module")
def runner():
    """One zygote for the module: the cases and the interrupt tests fork from it."""
    r = Runner(ROOT, "fork")
    yield r
    r.close()


@pytest.fixture(scope="module")
def rows(tmp_path_factory, runner):
    """One row per case (the fixtures are made by the CLI itself first: a solution, a checkpoint)."""
    got = run_all(ROOT, "fork", CASES, root=tmp_path_factory.mktemp("robustness"), quiet=True, runner=runner)
    return {r["case"]: r for r in got}


@pytest.mark.parametrize("name", [c.name for c in CASES])
def test_case_is_handled(rows, name):
    r = rows[name]
    assert r["outcome"] in GOOD, f"{name}: {r['outcome']}: {r['detail']}\n{r['stderr']}"


def test_every_case_is_distinct():
    assert len({c.name for c in CASES}) == len(CASES)


# -- interrupts: a child of the zygote, signalled mid-run ------------------------------------------

def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def _wait_for(cond, timeout: float = 120.0) -> float:
    t0 = time.perf_counter()
    while not cond():
        if time.perf_counter() - t0 > timeout:
            raise AssertionError("the condition did not come in time")
        time.sleep(0.05)
    return time.perf_counter() - t0


SOLVE = ["solve", "--method", "msa-1", "--grains", "20000", "--seed", "2", "--max-iter", "60"]


@pytest.fixture(scope="module")
def good_file(tmp_path_factory):
    """A good existing output that an interrupted run must not replace."""
    p = tmp_path_factory.mktemp("good") / "x.nc"
    xr.Dataset({"v": ("i", np.arange(4.0))}, attrs={"what": "a good earlier file"}).to_netcdf(p)
    return p


@pytest.mark.parametrize("sig, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_interrupted_solve_exits_promptly_and_keeps_the_old_file(runner, tmp_path, good_file, sig, status):
    """Ctrl-C (exit 130) and SIGTERM (exit 143) at iteration >= 2: the iterations so far are written
    beside --out (x.partial.nc, converged = 0, fits skipped), the old x.nc is untouched, no .part."""
    out = tmp_path / "x.nc"
    out.write_bytes(good_file.read_bytes())
    before = _sha(out)
    err = tmp_path / "err.txt"
    pid = runner.start([*SOLVE, "--out", "x.nc"], tmp_path, err)
    _wait_for(lambda: err.exists() and "iter   2" in err.read_text())
    t0 = time.perf_counter()
    import os

    os.kill(pid, sig)
    rep = runner.wait(pid, timeout=60)
    exit_s = time.perf_counter() - t0
    text = err.read_text()
    assert rep["rc"] == status, text
    assert "Traceback" not in text
    assert exit_s < 20, f"took {exit_s:.1f} s to exit"  # the bound: the fits are skipped (was 37-40 s)
    assert _sha(out) == before
    part = tmp_path / "x.partial.nc"
    with xr.open_dataset(part) as ds:
        assert int(ds.attrs["converged"]) == 0 and ds.attrs["status"] == "interrupted"
        assert ds.sizes["iteration"] >= 3
    assert not list(tmp_path.glob("*.part"))


def test_killed_solve_leaves_the_old_file_and_resumes(runner, tmp_path, good_file):
    """kill -9 during a checkpointed solve: --out holds the previous good file, no stray .part; --resume
    goes on from the checkpoint and converges."""
    import os

    out = tmp_path / "x.nc"
    out.write_bytes(good_file.read_bytes())
    before = _sha(out)
    err = tmp_path / "err.txt"
    argv = [*SOLVE[:3], "--grains", "5000", "--seed", "2", "--checkpoint", "ck.nc", "--out", "x.nc"]
    pid = runner.start(argv, tmp_path, err)
    _wait_for(lambda: (tmp_path / "ck.nc").exists() and "iter   6" in err.read_text())
    os.kill(pid, signal.SIGKILL)
    rep = runner.wait(pid, timeout=30)
    assert rep["rc"] == -9
    assert _sha(out) == before and not list(tmp_path.glob("*.part"))
    err2 = tmp_path / "err2.txt"
    pid = runner.start([*argv[:-2], "--resume", "ck.nc", "--out", "x.nc"], tmp_path, err2)
    rep = runner.wait(pid, timeout=300)
    assert rep["rc"] == 0, err2.read_text()
    with xr.open_dataset(out) as ds:
        assert int(ds.attrs["converged"]) == 1 and ds.sizes["iteration"] > 5
    assert not list(tmp_path.glob("*.part"))


def test_killed_sample_leaves_the_old_file(runner, tmp_path, good_file, small_full_path):
    import os

    out = tmp_path / "x.nc"
    out.write_bytes(good_file.read_bytes())
    before = _sha(out)
    err = tmp_path / "err.txt"
    argv = ["sample", str(small_full_path), "--grains", "20000000", "--chunk", "20000", "--stat", "pst",
            "--threads", "1", "--out", "x.nc"]
    pid = runner.start(argv, tmp_path, err)
    _wait_for(lambda: err.exists() and "grains/s" in err.read_text())
    os.kill(pid, signal.SIGKILL)
    assert runner.wait(pid, timeout=30)["rc"] == -9
    assert _sha(out) == before and not list(tmp_path.glob("*.part"))
    # and Ctrl-C once chunks are running: the chunks done go beside --out, exit 130
    err2 = tmp_path / "err2.txt"
    pid = runner.start(argv, tmp_path, err2)
    _wait_for(lambda: err2.exists() and "grains/s" in err2.read_text())
    os.kill(pid, signal.SIGINT)
    rep = runner.wait(pid, timeout=60)
    assert rep["rc"] == 130, err2.read_text()
    assert _sha(out) == before
    with xr.open_dataset(tmp_path / "x.partial.nc") as ds:
        assert int(ds.attrs["partial"]) == 1 and 0 < ds.attrs["n_grains_done"] < 20_000_000


# -- resume and seeds: whole files --------------------------------------------------------------------
def _nan_as_text(v):
    # NaN != NaN: an attribute that is NaN in both files (e.g. contraction of a short run) is the same value
    return "nan" if isinstance(v, (float, np.floating)) and np.isnan(v) else v


def _comparable(ds: xr.Dataset) -> xr.Dataset:
    ds = ds.drop_vars([v for v in WALL_CLOCK_VARIABLES if v in ds.variables])
    ds.attrs = {k: _nan_as_text(v) for k, v in ds.attrs.items() if k not in WALL_CLOCK_ATTRS}
    return ds


class _StopAt:
    """A progress callback that interrupts the run after iteration ``it`` (as Ctrl-C would)."""

    def __init__(self, it: int) -> None:
        self.it = it

    def __call__(self, it, hist) -> None:
        if it == self.it:
            raise KeyboardInterrupt


@pytest.mark.parametrize("spec, stop", [("full", 11), ("msa-1", 6)])
def test_resume_is_the_uninterrupted_run(spec, stop, small_full, small_msa, tmp_path):
    """Interrupted after iteration ``stop`` (checkpoints every 5: the last before it), resumed: the whole
    solution file is identical to the uninterrupted run's (conftest's small_full / small_msa), wall
    time apart.  The checkpoint keeps the last laws P_f, the convergence streak, the burn-in phase and
    the generator, and iterations count from the run's start."""
    straight = {"full": small_full, "msa-1": small_msa}[spec]
    ck = tmp_path / "ck.nc"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cut = solve(straight.scene, straight.config, straight.seed, checkpoint=ck, progress=_StopAt(stop))
        assert cut.result.status == "interrupted"
        resumed = solve(straight.scene, straight.config, straight.seed, resume=ck)
    assert resumed.result.converged_at == straight.result.converged_at
    xr.testing.assert_identical(_comparable(resumed.dataset), _comparable(straight.dataset))


def test_the_same_seed_twice_gives_identical_files(small_msa):
    """Same scene, settings, seed: every data variable and attribute identical but the wall-clock ones
    (WALL_CLOCK_VARIABLES, WALL_CLOCK_ATTRS)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        again = solve(small_msa.scene, small_msa.config, small_msa.seed)
    xr.testing.assert_identical(_comparable(again.dataset), _comparable(small_msa.dataset))


# -- degenerate grains ----------------------------------------------------------------------------------
def test_isotropic_fabric_draws_no_half_plane_grain():
    """Issue 14: isotropic, not quartered, exclusion 0.8596 (< pi/3: a gap >= pi is possible), 100 000
    grains, seed 5 gave a singular load map (LinAlgError).  The sampler keeps only positively spanning
    angle sets (no gap >= pi); every grain solves, and is stable."""
    from edwards_full.fabric import positively_spanning, sample_fabric
    from edwards_full.statics import solve_grains

    theta = sample_fabric(Fabric(kind="isotropic", exclusion=0.8596, quartered=False), 100_000,
                          np.random.default_rng(5))
    assert positively_spanning(theta).all()
    gaps = np.diff(theta, axis=1, append=theta[:, :1] + 2 * np.pi)
    assert gaps.max() < np.pi and gaps.min() >= 0.8596
    st = solve_grains(theta)
    assert st.stable.all() and np.isfinite(st.c).all()


def test_a_singular_load_map_is_an_unstable_grain_not_a_crash():
    """Three contacts in one quadrant (possible below pi/4) or all in a half-plane: the hemisphere map is
    singular.  solve_grains marks such grains unstable (c = d = 0, empty interval); the others solve as
    before; the full solver refuses such a fabric in one line, naming why."""
    from edwards_full.errors import SceneError
    from edwards_full.full import FullSolver
    from edwards_full.statics import solve_grains

    good = np.array([0.3, 1.9, 3.5, 5.0])
    three_in_q1 = np.array([0.09, 0.489, 0.885, 3.539])
    half_plane = np.array([0.2, 0.9, 1.6, 2.4])
    st = solve_grains(np.array([good, three_in_q1, half_plane]))
    assert st.stable.tolist() == [True, False, False]
    assert np.all(st.c[1:] == 0) and np.isfinite(st.c).all()
    alone = solve_grains(good[None, :])
    assert np.array_equal(alone.c[0], st.c[0]) and alone.s_lo[0] == st.s_lo[0]
    cfg = SolverConfig(method="full", n_grains=5000, k=8)
    scene = Scene(fabric=Fabric(kind="isotropic", exclusion=0.2))
    with pytest.raises(SceneError, match="singular load map"):
        FullSolver.build(scene, cfg, np.random.default_rng(1))


def test_an_exclusion_near_pi_over_2_is_refused_not_drawn_forever():
    from edwards_full.errors import SceneError
    from edwards_full.fabric import sample_fabric

    t0 = time.perf_counter()
    with pytest.raises(SceneError, match="acceptance"):
        sample_fabric(Fabric(exclusion=1.5707), 100_000, np.random.default_rng(1))
    assert time.perf_counter() - t0 < 30
    assert sample_fabric(Fabric(exclusion=1.4), 100, np.random.default_rng(1)).shape == (100, 4)


def test_slow_marker_selects_tests():
    """``python -m pytest -m slow`` runs tests/test_slow.py's tests (the command line's -m wins over
    addopts' -m 'not slow')."""
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "pytest", "-m", "slow", "--collect-only", "-q",
                        str(ROOT / "tests" / "test_slow.py")],
                       capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert "test_slow.py::test_default_k_is_within_the_noise_of_k128" in r.stdout, r.stdout[-2000:]
