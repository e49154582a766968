"""Seconds to build each group of a solution's outputs (``edwards_full.dataset``), one solve.

    python -m studies.output_timing --method full --grains 250000 --seed 0

Solves the paper's scene once, builds the dataset once (imports and first calls), then times the
thinning of the pooled grains and each group of :data:`edwards_full.dataset.GROUPS` on a second
build: what ``Solution.dataset`` (every variable a solution file holds) costs apart from the solve.
Run it from two trees one after the other for an A/B (issue 16, ``data/benchmark.md``).
"""
from __future__ import annotations

import argparse
import json
import sys
import time

from edwards_full import Scene, SolverConfig, solve
from edwards_full import dataset as dsm


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--method", default="full")
    ap.add_argument("--grains", type=int, default=250_000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    sol = solve(Scene(), SolverConfig(method=args.method, n_grains=args.grains), seed=args.seed)
    warm = dsm._Observed(sol)
    for group in dsm.GROUPS:
        group(warm)
    t0 = time.perf_counter()
    o = dsm._Observed(sol)
    row = {"method": args.method, "n_grains": args.grains, "thinning": time.perf_counter() - t0}
    for group in dsm.GROUPS:
        t0 = time.perf_counter()
        group(o)
        row[group.__name__.lstrip("_")] = time.perf_counter() - t0
    row["total"] = sum(v for k, v in row.items() if isinstance(v, float))
    print(json.dumps(row))
    return 0


if __name__ == "__main__":
    sys.exit(main())
