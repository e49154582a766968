"""The public entry point: :func:`solve` a scene with a method, get a :class:`Solution`."""
from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import xarray as xr

from .config import SolverConfig
from .errors import ForceTailWarning, SmallPopulationWarning, SolverFailure, StressTargetWarning
from .fixedpoint import DriverResult, FixedPointDriver
from .io import read_checkpoint as load_checkpoint
from .io import check_checkpoint, open_checkpoint, read_law, write_checkpoint
from .population import GrainSample
from .scene import Scene, Symmetry
from .solver import Solver, solver_class, solver_for

__all__ = ["solve", "Solution", "solver_for", "load_checkpoint"]


@dataclass
class Solution:
    """A finished (or stopped) solve.

    Attributes
    ----------
    scene : Scene
    config : SolverConfig
    seed : int
    solver : Solver
        The method's solver (:mod:`edwards_full.solver`).
    result : DriverResult
        State, pooled grains, history, convergence status.
    """

    scene: Scene
    config: SolverConfig
    seed: int
    solver: Solver
    result: DriverResult
    #: what made it: the command line (``edwards-full solve ...``) or the API call (the file's ``history``)
    call: str = ""
    _dataset: xr.Dataset | None = field(default=None, repr=False)

    @property
    def converged(self) -> bool:
        return self.result.converged

    @property
    def sample(self) -> GrainSample:
        """The pooled grains of the iterations after convergence."""
        return self.result.pooled

    @property
    def model_symmetry(self) -> Symmetry:
        return self.solver.symmetry

    @property
    def dataset(self) -> xr.Dataset:
        """Every observable, with the names of :mod:`edwards_full.schema` (computed once)."""
        if self._dataset is None:
            from .dataset import build_dataset

            self._dataset = build_dataset(self)
        return self._dataset

    def to_netcdf(self, path: str | os.PathLike) -> Path:
        from .io import write

        return write(self.dataset, path)


def solve(scene: Scene | None = None, config: SolverConfig | None = None, seed: int = 0, *,
          start: str | GrainSample | xr.Dataset | None = None,
          progress: Callable[[int, dict], None] | None = None,
          checkpoint: str | os.PathLike | None = None, checkpoint_every: int = 5,
          resume: str | os.PathLike | None = None) -> Solution:
    """Solve the transport equation of ``scene`` by ``config.method``.

    Parameters
    ----------
    scene : Scene, optional
        Default: the paper's scene (quartered isotropy, isotropic stress, exact protocol).
    config : SolverConfig, optional
    seed : int
        Root seed; ``SeedSequence(seed).spawn(2)`` gives the fabric's and the
        iteration's generators (no global state is touched).
    start : str, GrainSample or xarray.Dataset, optional
        A start law name, the grains of an earlier solve, or a solution file's
        dataset; default ``config.start``.
    progress : callable, optional
        ``progress(iteration, history)`` after every iteration.
    checkpoint : path, optional
        Write a resumable checkpoint (NetCDF) every ``checkpoint_every`` iterations.
    resume : path, optional
        Continue from a checkpoint written by a solve with the same scene, config and seed.

    Returns
    -------
    Solution

    Raises
    ------
    SolverFailure
        The iteration broke (NaN, degenerate weights); ``err.partial`` holds
        the history and the last state.
    """
    from .config import check_seed
    from .errors import CheckpointError, OutputError

    scene = Scene() if scene is None else scene
    config = SolverConfig() if config is None else config
    from . import provenance

    call = provenance.made_by(provenance.api_call("solve", scene, config, seed=seed, start=start, checkpoint=checkpoint,
                                                  checkpoint_every=checkpoint_every if checkpoint else None,
                                                  resume=resume))
    seed = check_seed(seed)  # ConfigError (a ValueError): [0, 2^63 - 1], as files store it
    ss_fabric, ss_run = np.random.SeedSequence(int(seed)).spawn(2)
    rng_fabric, rng = np.random.default_rng(ss_fabric), np.random.default_rng(ss_run)
    method = solver_class(config.method)
    method.check(scene, config)  # every rule of the method, before any work
    method.check_resources(scene, config)  # and its memory, before allocating
    if checkpoint is not None:
        from .io import check_writable

        check_writable(checkpoint, "checkpoint")
    ck = None
    if resume is not None:  # the checkpoint read and matched to this run before any grain is drawn
        ck = open_checkpoint(resume)
        check_checkpoint(ck, resume, scene, config, seed)
        done = int(ck.sizes.get("iteration", 0))
        driver_saved = "driver_state" in ck.attrs and json.loads(ck.attrs["driver_state"])
        if done >= config.max_iter and not (driver_saved and driver_saved.get("converged_at") is not None):
            raise CheckpointError(f"checkpoint {resume} already holds {done} iterations, max_iter is "
                                  f"{config.max_iter}: give a larger max_iter (--max-iter) to go on")
    solver = method.build(scene, config, rng_fabric)
    state, history, driver_state = None, None, None
    if ck is not None:
        state, history, rng_state, driver_state, solver_saved = load_checkpoint(resume, solver, scene, config,
                                                                               seed, ds=ck)
        rng.bit_generator.state = rng_state
        solver.restore_solver_state(solver_saved)
    elif isinstance(start, xr.Dataset):
        state = solver.initial_state(read_law(start), rng)
    start_law = config.start if start is None or isinstance(start, xr.Dataset) else start
    failed_checkpoint: list[str] = []

    def ckpt(it, st, hist, driver=None):
        if failed_checkpoint:
            return
        try:
            write_checkpoint(checkpoint, solver, scene, config, seed, st, hist, rng, driver)
        except OutputError as err:  # the solve goes on: losing the checkpoint must not lose the run
            failed_checkpoint.append(str(err))
            import warnings

            warnings.warn(f"checkpointing stopped: {err}", RuntimeWarning, stacklevel=2)

    driver = FixedPointDriver(solver, config, progress=progress, checkpoint=ckpt if checkpoint is not None else None,
                              checkpoint_every=checkpoint_every)
    try:
        result = driver.run(start_law, rng, state=state, history=history, resume=driver_state)
    except SolverFailure as err:  # keep what was computed: the caller may still write it
        err.solution = Solution(scene, config, int(seed), solver, err.partial, call) if err.partial else None
        raise
    _check_result(result, scene, solver)
    return Solution(scene, config, int(seed), solver, result, call)


#: ForceTailWarning above this share of the force on the top 0.1 % of contacts.  Measured (20 000
#: grains, seed 2): 0.44 % for an exponential-tailed law (the paper's scene, full or msa-1), 1.6 % msa-1
#: at <w_x>/<w_y> = 1.1, 1.1 % full at 1.5 on 1 + 0.9 cos 2 theta; runaways 5.1 %, 5.5 %, 8.7 % (msa-1
#: at 1.25, 1.5, 2 on the paper's fabric, contact forces up to 100-180 <F>), 5.3 % msa-1 at 1.5 on 0.9.
TAIL_SHARE_LIMIT = 0.03


def force_tail_share(sample, q: float = 0.001, max_contacts: int = 2_000_000) -> float:
    """Share of the total weighted force carried by the top ``q`` (by weight) of the contacts.

    On a strided subset of at most ``max_contacts`` contacts' grains (a diagnostic: the pooled
    sample of a full solve holds 10^8 contacts).
    """
    step = _tail_share_step(sample.n * sample.k * 4, max_contacts)
    sub = sample if step == 1 else sample.subset(slice(0, sample.n, step))
    F, _, w = sub.contacts()
    total_w, total = float(np.sum(w)), float(np.sum(w * F))
    # only the largest forces can be in the top q: sort a generous head (argpartition), and the
    # whole array only where that head's weight does not reach q (then the answer is the same)
    m = min(F.size, max(1024, int(20 * q * F.size)))
    head = np.argpartition(F, F.size - m)[F.size - m:] if m < F.size else np.arange(F.size)
    order = head[np.argsort(F[head], kind="stable")[::-1]]
    if m < F.size and float(np.sum(w[order])) <= q * total_w:
        order = np.argsort(F, kind="stable")[::-1]
    F, w = F[order], w[order]
    cw = np.cumsum(w)
    top = cw <= q * total_w
    return float(np.sum(w[top] * F[top]) / total) if total > 0 else 0.0


def _tail_share_step(n_contacts: int, max_contacts: int = 2_000_000) -> int:
    """The grain stride of :func:`force_tail_share`'s subset: at most ``max_contacts`` contacts."""
    return max(1, -(-n_contacts // max_contacts))


NOISE_FLOOR_LIMIT = 0.05  # L1 of P_f; above it the law is not resolved (about 1 500 grains on the paper's scene)


def _check_result(result: DriverResult, scene: Scene, solver) -> None:
    """Failure modes that a converged-looking run can hide: say so loudly, keep the result."""
    import warnings

    if result.last is None or result.status in ("failed", "interrupted"):  # stopped early: its status says so
        return
    mx, my = result.pooled_mean_loads()
    tx, ty = scene.stress.w_x, scene.stress.w_y
    off_ratio = abs((mx / my) / (tx / ty) - 1.0)
    off_scale = abs((mx + my) / (tx + ty) - 1.0)
    # a miss is more than 1 % and more than 4 standard errors of the grains' mean loads (n = the
    # solver's grains: the pooled iterations share them), so small populations are not flagged for noise
    # the grains' spread from at most 2^17 evenly strided grain rows (a tolerance needs no more)
    n_pooled = sum(g.n for g in result.samples) if result.samples else result.last.n
    sub = result.pooled_subset(max(1, n_pooled >> 17))
    gx = np.sum(sub.weight * sub.w_x, axis=1)
    gy = np.sum(sub.weight * sub.w_y, axis=1)
    n = solver.config.n_grains
    d_ratio = gx / mx - gy / my
    d_scale = (gx + gy) / (mx + my)
    tol_ratio = max(0.01, 4 * float(np.std(d_ratio)) / np.sqrt(n))
    tol_scale = max(0.01, 4 * float(np.std(d_scale)) / np.sqrt(n))
    if solver.control == "rescale":
        tol_scale = 0.01  # rescaled exactly
    if off_ratio > tol_ratio or off_scale > tol_scale:
        msg = (f"the loads miss the scene's stress: <w_x>/<w_y> = {mx / my:.4f} against {tx / ty:.4f}, "
               f"<t> = {mx + my:.4f} against {tx + ty:.4f} (stress control {solver.control!r}, last lambda "
               f"{result.history['lambda_x'][-1]:.3g}, {result.history['lambda_y'][-1]:.3g}); the anisotropy "
               "is beyond what this fabric's grains and the tilt reach (the full solver's semidefinite tilt "
               "saturates near 1.23 on the paper's isotropic fabric: an anisotropic fabric carries more, "
               "see studies/anisotropic_stress.py)")
        warnings.warn(StressTargetWarning(msg), stacklevel=3)
        result.converged = False
        result.status = "stress-target-missed"
        result.message = msg
    share = force_tail_share(result.pooled_subset(_tail_share_step(n_pooled * result.last.k * 4)))
    if share > TAIL_SHARE_LIMIT:
        msg = (f"the top 0.1 % of contacts carry {share:.1%} of the force (an exponential tail carries about "
               f"0.4 %, healthy solutions at most 1.6 %): the force tail has run away, so P_f may look converged "
               f"while the tail is not (last lambda {result.history['lambda_x'][-1]:.3g}, "
               f"{result.history['lambda_y'][-1]:.3g}; an indefinite tilt grows along opposite contacts)")
        warnings.warn(ForceTailWarning(msg), stacklevel=3)
        result.message = f"{result.message}; {msg}" if result.message else msg
    floor = result.history["noise_floor"][-1]
    if floor > NOISE_FLOOR_LIMIT:
        warnings.warn(SmallPopulationWarning(
            f"Monte Carlo noise floor of P_f is {floor:.3f} (L1) with {solver.config.n_grains} grains: "
            f"above {NOISE_FLOOR_LIMIT}, the law is not resolved; use more grains"), stacklevel=3)
