"""What the studies that loop over scenes share: their loop is a sweep (:mod:`edwards_full.sweep`).

A study writes its points as a sweep specification, runs it with :func:`run`, and summarises the
combined Dataset into its own output.  It thereby has the sweep's ``--workers`` (a Dask LocalCluster),
``--resume`` (a study killed half-way redoes only its unfinished points) and point files, in a work
directory beside its output (``--work``, default ``<out>.work/``; git ignores ``*.work/``).

The studies seed their points with ``"seeds": "value"``: a point of seed s is the very solve
``edwards-full solve --seed s`` (``solve(scene, config, seed=s)``), as before the sweeps, so their
published files are reproduced bit for bit (checked: data/sweep_studies.md).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import xarray as xr

from edwards_full.errors import SweepError
from edwards_full.sweep import parse_spec, run_sweep

#: the studies' pooled-grain histogram grid (160 bins of 0.05 on [0, 8]): the sweeps' P_f_pooled
EDGES = np.linspace(0.0, 8.0, 161)


def add_arguments(ap: argparse.ArgumentParser) -> None:
    """``--work``, ``--workers``, ``--resume`` (and ``--quiet``: no progress line)."""
    ap.add_argument("--work", default=None, help="where the sweep's combined file and point files go "
                    "(default: OUT.work/ beside the output)")
    ap.add_argument("--workers", type=int, default=None, help="run the points on a Dask LocalCluster of W workers")
    ap.add_argument("--resume", action="store_true", help="continue a stopped run: only unfinished points are solved")
    ap.add_argument("--quiet", action="store_true", help="no progress line")


def work_dir(args: argparse.Namespace) -> Path:
    return Path(args.work) if args.work else Path(str(args.out) + ".work")


def run(spec: dict, name: str, args: argparse.Namespace) -> xr.Dataset:
    """Run the sweep ``spec`` as ``<work>/<name>.nc`` with the study's ``--workers`` / ``--resume``.

    A bad specification or a work directory of another run is one line on stderr and exit 2
    (``SystemExit``), before any solve.
    """
    work = work_dir(args)
    out = work / f"{name}.nc"
    try:
        sp = parse_spec(spec, where=name)
        if args.workers is not None and args.workers < 1:
            raise SweepError(f"--workers must be >= 1, got {args.workers}")
        work.mkdir(parents=True, exist_ok=True)  # after the checks: a refused run leaves no directory
        return run_sweep(sp, out, workers=args.workers, resume=args.resume, progress=not args.quiet)
    except SweepError as err:
        sys.stderr.write(f"error: {err}\n")
        raise SystemExit(2) from None


def failed(sw: xr.Dataset) -> np.ndarray:
    """Where a point failed (an error, or refused): its numbers are not results."""
    return sw.status.values == "failed"


def error_outcome(sw: xr.Dataset) -> np.ndarray:
    """``error:<class>`` where a point failed, else its status (the stability study's ``outcome``)."""
    return np.where(failed(sw), np.char.add("error:", sw.error.values.astype(str)), sw.status.values.astype(str))
