"""Throughput of ``edwards-full sample`` and the bias of its candidates per grain (one run, one machine).

    python -m studies.sample_benchmark SOLUTION.nc --grains 3000000 --dask --jsonl data/sample_benchmark.jsonl
    python -m studies.sample_benchmark SOLUTION.nc --bias --bias-grains 4000000

Throughput rows (grains per second, after a warm-up that compiles the kernels):
``pst`` on 1 thread and on all usable cores, with the default 8 and with 32
candidates, all three statistics, and with ``--dask`` on a 2-worker
``LocalCluster``.  With ``--bias``: the statistics at candidates 2, 4, 8, 32
against 128 (same seed, so the same fabric draws), and 32 at another seed for
the seed-to-seed spread: L1 distances of the marginals P(t/<t>) and P(s) of
``pst`` and the largest change of the force-force correlation of ``pair``.
Speed is measured here, never asserted in tests.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
import warnings

import numpy as np

from edwards_full.io import read
from edwards_full.sampling import default_threads, sample

from .benchmark import append_jsonl


def _rate(ds, n, stats, candidates, threads=None, workers=None, seed=1) -> dict:
    t0 = time.perf_counter()
    r = sample(ds, n, seed=seed, stats=stats, candidates=candidates, threads=threads, workers=workers)
    wall = time.perf_counter() - t0
    return {"stats": ",".join(stats), "candidates": candidates, "threads": threads, "workers": workers,
            "n_grains": n, "seconds": wall, "grains_per_second": n / wall, "executed_on": r.attrs["executed_on"],
            "mean_ess": r.attrs["mean_ess"]}


def _marginals(r):
    w = r.pst_weight.values
    return w.sum(axis=0) / w.sum(), w.sum(axis=1) / w.sum()


def bias_rows(ds, n: int) -> list[dict]:
    runs = {}
    for k, seed in ((128, 1), (32, 2), (32, 1), (8, 1), (4, 1), (2, 1)):
        t0 = time.perf_counter()
        runs[(k, seed)] = sample(ds, n, seed=seed, stats=["pst", "pair"], candidates=k)
        print(f"[bias] candidates {k} seed {seed}: {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)
    ref = runs[(128, 1)]
    pt0, ps0 = _marginals(ref)
    rows = []
    for (k, seed), r in runs.items():
        if (k, seed) == (128, 1):
            continue
        pt, ps = _marginals(r)
        rows.append({"bias_vs_candidates_128": True, "candidates": k, "seed": seed, "n_grains": n,
                     "note": "seed-to-seed spread" if seed != 1 else "same seed as the reference",
                     "L1_P_t": float(np.abs(pt - pt0).sum()), "L1_P_s": float(np.abs(ps - ps0).sum()),
                     "max_abs_delta_corr": float(np.nanmax(np.abs(r.pair_corr.values - ref.pair_corr.values))),
                     "crossover_over_pi": float(r.pair_crossover) / np.pi,
                     "reference_crossover_over_pi": float(ref.pair_crossover) / np.pi,
                     "mean_ess": r.attrs["mean_ess"]})
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("solution")
    ap.add_argument("--grains", type=int, default=3_000_000)
    ap.add_argument("--dask", action="store_true", help="also on a 2-worker dask LocalCluster")
    ap.add_argument("--bias", action="store_true", help="also the bias of 2 ... 32 candidates against 128")
    ap.add_argument("--bias-grains", type=int, default=4_000_000, dest="bias_grains")
    ap.add_argument("--jsonl", default=None, help="append the rows to this file")
    args = ap.parse_args(argv)
    ds = read(args.solution)
    cores = default_threads()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        n = args.grains
        sample(ds, min(n, 200_000), seed=0, stats=["pst", "pair", "upsilon"], threads=1)  # compile the kernels
        rows = [_rate(ds, n, ["pst"], 8, threads=1), _rate(ds, n, ["pst"], 8, threads=cores),
                _rate(ds, n, ["pst"], 32, threads=cores), _rate(ds, n, ["pst", "pair", "upsilon"], 8, threads=cores)]
        if args.dask:
            rows.append(_rate(ds, n, ["pst"], 8, workers=2))
        if args.bias:
            rows += bias_rows(ds, args.bias_grains)
    lines = [json.dumps(r) for r in rows]
    print("\n".join(lines))
    append_jsonl(args.jsonl, lines)
    return 0


if __name__ == "__main__":
    sys.exit(main())
