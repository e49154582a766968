"""Where chunks run: in this process (one thread or several) or on a Dask cluster.

Every executor computes chunks with the function it is given (``compute``; the sampler passes
:func:`~edwards_full.sampling.chunks.compute_chunk`) and adds the sums with
:func:`~edwards_full.sampling.chunks.add_partials` in chunk order, so the result does not depend
on the executor, the threads or the workers: in process and distributed sums are bitwise
identical.  In process the chunks run on ``threads`` threads at once (numpy's bulk draws and the
compiled kernels release the GIL).  Memory is bounded by the chunk size times the chunks in
flight (2 per thread, or per worker on a cluster).  A script that uses ``workers=`` needs the
usual ``if __name__ == "__main__":`` guard (the workers are new processes).
"""
from __future__ import annotations

import os
import time
import uuid
import warnings
from collections import deque
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import DaskUnavailableError, SamplingError
from .chunks import THREAD, Partial, add_partials, chunk_size

if TYPE_CHECKING:  # pragma: no cover
    from .law import Law

__all__ = ["run_local", "run_threads", "run_dask", "default_threads", "need_dask"]


def need_dask():
    """The ``distributed`` module, or DaskUnavailableError saying how to install it."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise DaskUnavailableError("--workers / --scheduler need dask.distributed, which is not installed: "
                                   "pip install 'edwards_full[dask]' (or 'dask[distributed]'), "
                                   "or leave both out to sample in process") from None
    return distributed


def default_threads() -> int:
    """Usable cores (1 where the compiled kernels may not run concurrently)."""
    from .. import kernels

    try:
        n = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        n = os.cpu_count() or 1
    return n if (n > 1 and kernels.concurrent_calls_safe()) else 1


def _empty_partial(compute, law: "Law", names) -> Partial:
    """Zero sums of the right shapes (what an interrupt before the first chunk leaves)."""
    p = compute(law, 0, 1, 0, names)
    return Partial({k: np.zeros_like(v) for k, v in p.arrays.items()}, 0, 0)


def run_local(compute, law, names, n_grains, chunk, seed, n_chunks, progress, t0, threads=1):
    """Chunks in this process, on ``threads`` threads (:func:`run_threads`) or one, folded in chunk order.

    ``compute(law, index, size, seed, names[, one_core])`` computes one chunk
    (:func:`~edwards_full.sampling.chunks.compute_chunk`).  Returns ``(sums, interrupted)``.
    """
    if threads > 1 and n_chunks > 1:
        return run_threads(compute, law, names, n_grains, chunk, seed, n_chunks, progress, t0, threads)
    acc: Partial | None = None
    try:
        for i in range(n_chunks):
            part = compute(law, i, chunk_size(i, n_grains, chunk), seed, names)
            acc = part if acc is None else add_partials(acc, part)
            if progress is not None:
                progress(acc.n_grains, n_grains, time.perf_counter() - t0)
    except KeyboardInterrupt:
        return (acc if acc is not None else _empty_partial(compute, law, names)), True
    return acc, False


class _Message:
    """What the router keeps of a warning (the ``message`` attribute, as ``catch_warnings`` records)."""

    def __init__(self, message) -> None:
        self.message = message


def run_threads(compute, law, names, n_grains, chunk, seed, n_chunks, progress, t0, threads):
    """Chunks on ``threads`` threads, summed in chunk order (the same bits as one thread).

    The heavy parts (numpy's bulk random draws, the compiled kernels) release the GIL.
    Each thread runs the kernels on one numba thread (a thread-local setting), so the
    threads share the cores instead of nesting parallel regions.  The warnings module's
    state is process-global: one router, installed here, files each warning in the
    sink of the thread that raised it.
    """
    from concurrent.futures import ThreadPoolExecutor

    from .. import kernels

    def work(i: int) -> Partial:
        THREAD.sink = []
        kernels.single_thread()
        try:
            return compute(law, i, chunk_size(i, n_grains, chunk), seed, names)
        finally:
            THREAD.sink = None

    def route(message, category, filename, lineno, file=None, line=None):
        sink = getattr(THREAD, "sink", None)
        if sink is not None:
            sink.append(_Message(message))
        else:
            shown(message, category, filename, lineno, file, line)

    acc: Partial | None = None
    pool = ThreadPoolExecutor(max_workers=threads, thread_name_prefix="edwards-sample")
    pending: deque = deque()
    interrupted = False
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        shown = warnings.showwarning
        warnings.showwarning = route
        try:
            nxt = 0
            while nxt < n_chunks or pending:
                while nxt < n_chunks and len(pending) < 2 * threads:  # a window: memory stays bounded
                    pending.append(pool.submit(work, nxt))
                    nxt += 1
                part = pending.popleft().result()
                acc = part if acc is None else add_partials(acc, part)
                if progress is not None:
                    progress(acc.n_grains, n_grains, time.perf_counter() - t0)
        except KeyboardInterrupt:
            interrupted = True
        finally:
            for fut in pending:
                fut.cancel()
            pool.shutdown(wait=True)  # at most one chunk per thread still finishing
    if interrupted:
        return (acc if acc is not None else _empty_partial(compute, law, names)), True
    return acc, False


def run_dask(compute, law, names, n_grains, chunk, seed, n_chunks, workers, scheduler, client, progress, t0,
             max_in_flight):
    """Chunks on a Dask cluster (a new LocalCluster, a scheduler's, or ``client``), folded in chunk order
    by a chain of additions on the cluster.  Returns ``(sums, interrupted, where)``."""
    distributed = need_dask()
    import logging

    own_cluster = own_client = None
    try:
        if client is None:
            if workers is not None:
                own_cluster = distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                                       dashboard_address=None, silence_logs=logging.ERROR)
                own_client = client = distributed.Client(own_cluster)
                where = f"dask LocalCluster, {workers} workers"
            else:
                try:
                    own_client = client = distributed.Client(scheduler, timeout="20s")
                except (OSError, TimeoutError, ValueError) as err:
                    raise SamplingError(f"cannot connect to the Dask scheduler at {scheduler}: {err}") from None
                where = f"dask scheduler {scheduler}"
        else:
            where = "dask client"
        n_workers = max(len(client.scheduler_info().get("workers", {})), 1)
        window = max_in_flight or (2 * n_workers + 2)
        token = uuid.uuid4().hex[:8]
        law_f = client.scatter(law, broadcast=True)
        acc_f = None
        pending: deque = deque()   # (chunks folded, accumulator future), oldest first
        done: tuple[int, Any] | None = None   # the newest accumulator known to be finished
        try:
            for i in range(n_chunks):
                part = client.submit(compute, law_f, i, chunk_size(i, n_grains, chunk), seed, names, True,
                                     key=f"edwards-chunk-{token}-{i}", pure=False)
                acc_f = part if acc_f is None else client.submit(add_partials, acc_f, part,
                                                                 key=f"edwards-sum-{token}-{i}", pure=False)
                del part
                pending.append((i + 1, acc_f))
                while len(pending) > window or (i == n_chunks - 1 and pending):
                    k, fut = pending.popleft()
                    distributed.wait(fut)
                    if fut.status == "error":
                        fut.result()  # raises the worker's exception here
                    done = (k, fut)
                    if progress is not None:
                        progress(min(k * chunk, n_grains), n_grains, time.perf_counter() - t0)
            result = acc_f.result()
            return result, False, where
        except KeyboardInterrupt:
            for k, fut in reversed(pending):
                if fut.status == "finished":
                    done = (k, fut)
                    break
            if done is None:
                return _empty_partial(compute, law, names), True, where
            return done[1].result(), True, where
    finally:
        if own_client is not None:
            own_client.close()
        if own_cluster is not None:
            own_cluster.close()
