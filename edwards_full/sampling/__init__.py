"""Large-sample statistics: stream grains from a converged solution into fixed-bin histograms.

A solution file holds the fixed point of the transport map as its law
P(F | theta) (``log_P_Ftheta``) and its Lagrange multipliers.  Grains of that
ensemble are drawn, in chunks of ``chunk`` grains, with no further iteration:

1. a fresh fabric draw of the chunk's grains from the solution's scene and
   their statics (:func:`~edwards_full.fabric.sample_fabric`,
   :func:`~edwards_full.statics.solve_grains`);
2. ONE application of the solver's map with the stored law
   (:meth:`FullSolver.step <edwards_full.full.FullSolver.step>` with the stored
   density; :meth:`MSASolver.step <edwards_full.msa.MSASolver.step>` with a
   contact population drawn from the stored density), which gives a
   :class:`~edwards_full.population.GrainSample` of weighted candidate loads
   (weights sum to 1 per grain);
3. every requested statistic adds the chunk's grains to fixed-bin float64
   histograms (and sufficient sums).

The map of a full solution is applied with ``candidates`` loads per grain (default
:data:`SAMPLE_CANDIDATES` = 8, jackknifed weights; the solve's own k is usually
32): the ratio bias of the self-normalised weights is then of order 1/k^2 in any
statistic; ``python -m studies.sample_benchmark --bias`` measures it against 128.

Chunk ``i`` always uses the generator of ``SeedSequence(seed).spawn(n)[i]``
(built directly as ``SeedSequence(seed, spawn_key=(i,))``, the same thing,
so the plan costs no memory), whoever computes it, and the chunks' sums are
added in chunk order (a left fold: in process, or on a Dask cluster as a
chain of additions), so the result does not depend on the number of workers
and the in-process and distributed sums are bitwise identical.  In process the
chunks run on ``threads`` threads at once (numpy's bulk draws and the compiled
kernels release the GIL), folded in the same order.  Memory is bounded by the
chunk size times the chunks in flight (2 per thread, or per worker on a cluster).

Adding a statistic is one function registered in :data:`STATS` with
:func:`register`: it receives a :class:`Block` of grains and returns a dict of
float64 arrays of fixed shapes to be summed; its ``to_dataset`` turns the sums
into variables.  (On a cluster the workers must import the module that
registers it: put it in an installed module, not in ``__main__``.)

The package, one concept a module: :mod:`~edwards_full.sampling.law` (the law of a
solution, fresh grains of it), :mod:`~edwards_full.sampling.chunks` (a chunk and the
one reduction of the sums), :mod:`~edwards_full.sampling.statistics` (the registry),
:mod:`~edwards_full.sampling.executors` (in process, threads, Dask) and
:mod:`~edwards_full.sampling.output` (the Dataset); :func:`sample` ties them together.
The command line (``edwards-full sample``) is :mod:`edwards_full.cli`'s.

The map is applied to each chunk on its own: the MSTE's pool of attempted
loads is built from the chunk's own contacts and the flat rescale of <t> is
per chunk, so keep chunks large (the default 10^5; below about 10^4 grains the
finite pool and rescale show).  A script that uses ``workers=`` needs the usual
``if __name__ == "__main__":`` guard (the workers are new processes).

Normalisation (fixed, so that chunks add): t/<t> uses the scene's target
<t> = w_x + w_y (the solver's map rescales or tilts the loads to it) and
f = F/<F> the solution's ``mean_F``.

    >>> from edwards_full.io import read                    # doctest: +SKIP
    >>> stats = sample(read("full.nc"), 10**7, seed=1, stats=["pair"], workers=2)  # doctest: +SKIP
    >>> float(stats.pair_crossover)                          # doctest: +SKIP
"""
from __future__ import annotations
from __future__ import annotations

import os
import time
import warnings
from typing import Any, Callable, Sequence

import numpy as np
import xarray as xr

from ..errors import DaskUnavailableError, SamplingError
from ..solver import solver_class
from .chunks import BLOCK, Partial, add_partials, blas_on_one_thread, chunk_seed, compute_chunk  # noqa: F401
from .executors import default_threads, need_dask, run_dask, run_local
from .law import Law, draw_chunk, law_from_dataset
from .output import to_dataset
from .statistics import HIST_BLOCKS, STATS, Block, Stat, _var, crossover_angle, make_variable, register  # noqa: F401

__all__ = ["sample", "sample_command", "STATS", "register", "Stat", "Block", "Law", "SamplingError",
           "law_from_dataset", "chunk_seed", "compute_chunk", "add_partials", "Partial",
           "DaskUnavailableError", "crossover_angle", "draw_chunk", "default_threads", "blas_on_one_thread",
           "make_variable", "SAMPLE_CANDIDATES", "check_count", "check_stats", "need_dask"]

#: candidate loads per grain when sampling a full solution (see ``candidates`` of :func:`sample`)
SAMPLE_CANDIDATES = 8


def check_count(name: str, v, lo: int) -> int:
    """``v`` as an int of at least ``lo``, or SamplingError naming ``name`` (validation before any work)."""
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
        if isinstance(v, float) and v.is_integer():
            v = int(v)
        else:
            raise SamplingError(f"{name} must be an integer, got {v!r}")
    if v < lo:
        raise SamplingError(f"{name} must be >= {lo}, got {v}")
    return int(v)


def check_stats(stats) -> tuple[str, ...]:
    """The requested statistics, unique and in order, or SamplingError naming the unknown ones."""
    if isinstance(stats, str):
        stats = [stats]
    if stats is None or len(stats) == 0:
        raise SamplingError(f"no statistic requested; choose one or more of {', '.join(sorted(STATS))}")
    unknown = [s for s in stats if s not in STATS]
    if unknown:
        raise SamplingError(f"unknown statistic(s) {', '.join(repr(s) for s in unknown)}; "
                            f"choose from {', '.join(sorted(STATS))}")
    return tuple(dict.fromkeys(stats))  # unique, in the order given


def sample(solution_ds: xr.Dataset | str | os.PathLike, n_grains: int, seed: int = 0,
           stats: Sequence[str] = ("pst",), chunk: int = 100_000, workers: int | None = None,
           scheduler: str | None = None, progress: Callable[[int, int, float], None] | None = None,
           *, candidates: int | None = None, threads: int | None = None, client: Any = None,
           max_in_flight: int | None = None) -> xr.Dataset:
    """Stream ``n_grains`` grains of a converged solution's ensemble into fixed-bin statistics.

    Parameters
    ----------
    solution_ds : xarray.Dataset or path
        A solution (:func:`edwards_full.io.read`); exact protocol only.
    n_grains : int
        Grains to draw (>= 1).
    seed : int
        Root seed (>= 0); chunk i uses ``SeedSequence(seed).spawn(n_chunks)[i]``.
    stats : sequence of str
        Names in :data:`STATS` (``pst``, ``pair``, ``upsilon``, ...).
    candidates : int, optional
        Full solutions: candidate loads per grain of the one application of the map
        (>= 2; default :data:`SAMPLE_CANDIDATES`).  The self-normalised, jackknifed
        weights carry a ratio bias of order 1/k^2 in any statistic; the solve's own k
        is in ``source_config``.  Ignored for MSTE solutions.
    threads : int, optional
        In process: chunks computed at once on this many threads (default: the usable
        cores; 1 under numba's ``workqueue`` threading layer, which allows no concurrent
        calls).  The result does not depend on it.
    chunk : int
        Grains per chunk (>= 1); memory is bounded by it.  The result depends on it
        (it decides the draws), not on where the chunks run.
    workers : int, optional
        Run on a new ``dask.distributed.LocalCluster(n_workers=workers, threads_per_worker=1)``.
    scheduler : str, optional
        Run on the Dask cluster at this address (its workers need edwards_full installed).
    progress : callable, optional
        ``progress(n_grains_done, n_grains, elapsed_seconds)`` after every chunk.
    client : distributed.Client, optional
        Run on this existing client (instead of ``workers`` / ``scheduler``).
    max_in_flight : int, optional
        Chunks submitted ahead of the reduction on a cluster (default 2 per worker + 2).

    Returns
    -------
    xarray.Dataset
        The statistics' variables; attrs ``method`` (of the source), ``seed``, ``chunk``,
        ``n_grains_requested``, ``n_grains_done``, ``partial`` (1 after Ctrl-C: the sums of
        the chunks finished, in chunk order).

    Raises
    ------
    SamplingError
        A bad argument or a solution that cannot be sampled (raised before any computation).
    """
    from .. import provenance

    call = provenance.made_by(provenance.api_call(
        "sampling.sample", str(solution_ds) if isinstance(solution_ds, os.PathLike) else solution_ds, n_grains, seed=seed,
        stats=tuple(stats), chunk=chunk, candidates=candidates, workers=workers, scheduler=scheduler))
    n_grains = check_count("number of grains", n_grains, 1)
    chunk = check_count("chunk", chunk, 1)
    candidates = check_count("candidates", SAMPLE_CANDIDATES if candidates is None else candidates, 2)
    if threads is not None:
        threads = check_count("threads", threads, 1)
    seed = check_count("seed", seed, 0)
    names = check_stats(stats)
    if sum(x is not None for x in (workers, scheduler, client)) > 1:
        raise SamplingError("give at most one of workers, scheduler and client")
    if workers is not None:
        workers = check_count("workers", workers, 1)
    if scheduler is not None and (not isinstance(scheduler, str) or not scheduler.strip()):
        raise SamplingError(f"scheduler must be an address string, got {scheduler!r}")
    if workers is not None or scheduler is not None:
        need_dask()
    source_path = None
    if isinstance(solution_ds, (str, os.PathLike)):
        from ..io import NotASolutionError, read

        source_path = str(solution_ds)
        try:
            solution_ds = read(solution_ds)
        except NotASolutionError as err:
            raise SamplingError(str(err)) from None
    law = law_from_dataset(solution_ds)
    four_contact = [s for s in names if s != "pst"]
    if law.scene.is_mixed and four_contact:  # their accumulators read (n, k, 4) forces and angles
        raise SamplingError(f"statistic(s) {', '.join(four_contact)} are defined on four-contact grains; a "
                            f"solution with a coordination mix {dict(law.scene.coordination)} supports 'pst'")
    if solver_class(law.method).candidate_loads:
        from dataclasses import replace

        law = replace(law, config=law.config.replace(k=candidates))
    if not int(law.source.get("converged", 1)):
        warnings.warn("the solution is marked converged = 0: its law is not a fixed point; the statistics "
                      "describe one application of the map to it", RuntimeWarning, stacklevel=2)
    n_chunks = -(-n_grains // chunk)

    t0 = time.perf_counter()
    where = "in-process"
    if client is not None or workers is not None or scheduler is not None:
        acc, interrupted, where = run_dask(compute_chunk, law, names, n_grains, chunk, seed, n_chunks, workers,
                                           scheduler, client, progress, t0, max_in_flight)
    else:
        threads = default_threads() if threads is None else threads  # only in process: it may run a kernel
        with blas_on_one_thread():
            acc, interrupted = run_local(compute_chunk, law, names, n_grains, chunk, seed, n_chunks, progress, t0,
                                         threads)
        if threads > 1 and n_chunks > 1:
            where = f"in-process, {threads} threads"
    wall = time.perf_counter() - t0
    return to_dataset(acc, law, names, n_grains, chunk, seed, interrupted, wall, where, source_path, call)


def sample_command(args, usage_error) -> int:
    """``edwards-full sample`` (kept here for old callers: the command line is :mod:`edwards_full.cli`'s)."""
    from ..cli import sample_command as command

    return command(args, usage_error)
