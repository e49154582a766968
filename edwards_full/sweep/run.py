"""Running a sweep: in process or on Dask, each point written as it finishes, resumable."""
from __future__ import annotations

import json
import math
import os
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import xarray as xr

from ..errors import SweepError
from .collect import combine
from .point import _read_point, _write_point, solve_point
from .spec import Point, SweepSpec, points_dir

class _Progress:
    """``[sweep] done / total, running, failed, time left`` on stderr (a line every few seconds)."""

    def __init__(self, total: int, already: int, stream=None, every: float = 5.0) -> None:
        self.total, self.done, self.failed, self.running = total, already, 0, 0
        self.already, self.t0, self.last = already, time.perf_counter(), -1e9
        self.stream, self.every = stream or sys.stderr, every
        self.shown = -1  # the done count of the last line written

    def update(self, done: int | None = None, running: int | None = None, failed: int | None = None,
               force: bool = False) -> None:
        self.done = self.done if done is None else done
        self.running = self.running if running is None else running
        self.failed = self.failed if failed is None else failed
        now = time.perf_counter()
        if not force and now - self.last < self.every and self.done < self.total:
            return
        self.last, self.shown = now, self.done
        new = self.done - self.already
        el = now - self.t0
        left = (self.total - self.done) * el / new if new > 0 else math.nan
        eta = f"{left:6.0f} s" if math.isfinite(left) else "     - "
        self.stream.write(f"[sweep] {self.done}/{self.total} points done, {self.running} running, "
                          f"{self.failed} failed  time left {eta}  ({el:.0f} s)\n")
        self.stream.flush()


def check_scheduler(address: str, timeout: float = 10.0):
    """A client of the scheduler at ``address``, or SweepError naming why not (before any solve)."""
    from ..sampling import need_dask

    distributed = need_dask()
    if not isinstance(address, str) or ":" not in address:
        raise SweepError(f"--scheduler {address!r} is not an address (give e.g. tcp://host:8786)")
    try:
        return distributed.Client(address, timeout=f"{timeout}s")
    except (OSError, TimeoutError, ValueError) as err:
        raise SweepError(f"cannot connect to the Dask scheduler at {address}: {err}") from None


def _local_cluster(workers: int):
    import logging

    from ..sampling import need_dask

    distributed = need_dask()
    one = {k: "1" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")}
    # processes of one thread each (the points are GIL-bound Python between the kernels); the
    # environment is set before each worker starts (numba reads NUMBA_NUM_THREADS at import)
    with warnings.catch_warnings():  # the scheduler's HTTP server says when 8787 is taken: not our business
        warnings.filterwarnings("ignore", message="Port .* is already in use")
        cluster = distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                           dashboard_address=None, silence_logs=logging.CRITICAL, env=one)
    return cluster, distributed.Client(cluster)


def prepare(spec: SweepSpec, out: str | os.PathLike, warm: bool = False, resume: bool = True) -> Path:
    """The points directory of ``out`` for ``spec``, created with its record (``sweep.json``) if new.

    Raises
    ------
    SweepError
        It holds another sweep's points (another specification or warm flag), or, without ``resume``,
        finished points of this one.
    """
    pdir = points_dir(out)
    record = json.dumps({"spec": json.loads(spec.to_json()), "warm": bool(warm)}, sort_keys=True)
    marker = pdir / "sweep.json"
    if pdir.exists():
        if not marker.exists() or marker.read_text() != record:
            raise SweepError(f"{pdir} holds the points of another sweep (a different specification or --warm); "
                             "remove it or choose another --out")
        if not resume and any(pdir.glob("[0-9]*.nc")):
            raise SweepError(f"{pdir} already holds finished points of this sweep; pass --resume to continue, "
                             "or remove it")
    else:
        pdir.mkdir(parents=True)
        marker.write_text(record)
    return pdir


def _coarse_ranks(n: int) -> list[int]:
    """Rank of each position 0 .. n-1 of an axis in a coarse-to-fine order: both ends, the middle, then the
    middles of the halves, ... (so the first points solved span the axis)."""
    order, seen, queue = [], set(), [(0, n - 1)]
    for end in (0, n - 1):
        if end not in seen:
            seen.add(end)
            order.append(end)
    while queue:
        nxt = []
        for lo, hi in queue:
            if hi - lo < 2:
                continue
            mid = (lo + hi) // 2
            if mid not in seen:
                seen.add(mid)
                order.append(mid)
            nxt += [(lo, mid), (mid, hi)]
        queue = nxt
    rank = {p: r for r, p in enumerate(order)}
    return [rank[i] for i in range(n)]


def solve_order(spec: SweepSpec, points: list[Point], warm: bool) -> list[Point]:
    """The order points are started in: coarse to fine over every axis (a stopped sweep has covered its whole
    range), except along the first axis of a warm sweep, whose chains run in order.  The numbers do not
    depend on it (each point's seed is keyed by its index)."""
    if not spec.grid:
        return list(points)
    ranks = [_coarse_ranks(n) for n in spec.shape]

    def key(p: Point):
        r = [ranks[a][i] for a, i in enumerate(p.position)]
        if warm:
            r[0] = p.position[0]  # a chain in order (its predecessor first)
        return (max(r), sum(r), p.index)

    return sorted(points, key=key)


def run_sweep(spec: SweepSpec, out: str | os.PathLike, *, workers: int | None = None,
              scheduler: str | None = None, client=None, resume: bool = False, warm: bool = False,
              progress: bool = True, stop_after: int | None = None) -> xr.Dataset | None:
    """Run every unfinished point of ``spec``, write each as it finishes, then the combined file ``out``.

    Parameters
    ----------
    spec : SweepSpec
    out : path
        The combined NetCDF file; the point files go to :func:`points_dir` ``(out)``.
    workers : int, optional
        Run on a new dask.distributed LocalCluster of this many single-threaded worker processes.
    scheduler : str, optional
        Run on the Dask scheduler at this address (checked before any solve).
    client : distributed.Client, optional
        Run on this client's cluster.
    resume : bool
        Continue a sweep whose points directory exists: only the points without a file are solved.
    warm : bool
        Warm starts along the first axis (see the module docstring).
    progress : bool
        The progress line on stderr.
    stop_after : int, optional
        Stop after this many points were written in this call, without the combined file (what a crash
        leaves; for tests).

    Returns
    -------
    xarray.Dataset or None
        The combined dataset (None after ``stop_after``).

    Raises
    ------
    SweepError
        A points directory of another sweep, or an existing one without ``resume``; an unreachable scheduler.
    """
    from ..io import check_writable

    out = Path(out)
    try:
        check_writable(out)
    except OSError as err:
        raise SweepError(str(err)) from None
    if scheduler is not None and client is None:
        client = check_scheduler(scheduler)  # before anything is written
    pdir = prepare(spec, out, warm, resume)
    pts = spec.points()
    path_of = {p.index: pdir / f"{p.index}.nc" for p in pts}
    done = {i for i, p in path_of.items() if p.exists()}
    todo = solve_order(spec, [p for p in pts if p.index not in done], warm)
    payload = {p.index: _payload(spec, p) for p in todo}
    show = _Progress(len(pts), len(done)) if progress else None
    failed = 0
    written = 0

    def finished(ds: xr.Dataset) -> bool:
        nonlocal failed, written
        _write_point(ds, path_of[int(ds.attrs["sweep_index"])])
        written += 1
        failed += ds.attrs.get("status") == "failed"
        return stop_after is not None and written >= stop_after

    if todo and (workers is not None or client is not None):
        own_cluster = None
        if client is None:
            own_cluster, client = _local_cluster(workers)
        try:
            import distributed

            futures: dict[int, Any] = {}
            for p in todo:
                pred = spec.predecessor(p) if warm else None
                arg = None if pred is None else (_read_point(path_of[pred]) if pred in done else futures[pred])
                futures[p.index] = client.submit(solve_point, payload[p.index], arg,
                                                 key=f"edwards-sweep-{os.getpid()}-{id(futures)}-{p.index}",
                                                 pure=False)
            n_done = len(done)
            stop = False
            for fut in distributed.as_completed(list(futures.values())):
                ds = fut.result()
                n_done += 1
                stop = finished(ds)
                if show:
                    show.update(done=n_done, running=min(len(pts) - n_done, _n_workers(client)), failed=failed)
                if stop:
                    break
            for fut in futures.values():
                fut.release()
            if stop:
                return None
        finally:
            if own_cluster is not None:
                client.close()
                own_cluster.close()
    else:
        n_done = len(done)
        for p in todo:
            pred = spec.predecessor(p) if warm else None
            if show:
                show.update(done=n_done, running=1, failed=failed)
            ds = solve_point(payload[p.index], None if pred is None else _read_point(path_of[pred]),
                             one_thread=False)
            n_done += 1
            if finished(ds):
                return None
    if show and show.shown != len(pts):  # the last line says all are done (once)
        show.update(done=len(pts), running=0, failed=failed, force=True)
    combined = combine(spec, [_read_point(path_of[p.index]) for p in pts], warm=warm)
    from ..io import write

    write(combined, out)
    with xr.open_dataset(out, engine="netcdf4") as ds:  # what the file holds (strings come back as str)
        return ds.load()


def _payload(spec: SweepSpec, p: Point) -> dict:
    """What :func:`~edwards_full.sweep.point.solve_point` needs of point ``p`` (JSON-able: it travels to a worker)."""
    base = {"index": p.index, "seed": spec.seed_of(p), "values": json.dumps(p.values), "outputs": list(spec.outputs)}
    refusal = spec.refusal(p)
    if refusal is not None:
        return {**base, "scene": spec.scene_json(p), "refused": list(refusal)}
    s, c = spec.scene_config(p)
    return {**base, "scene": s.to_json(), "config": c.to_json()}


def _n_workers(client) -> int:
    try:
        return max(len(client.scheduler_info().get("workers", {})), 1)
    except Exception:  # noqa: BLE001 - only the progress line uses it
        return 1


