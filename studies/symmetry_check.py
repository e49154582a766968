"""Model no more than the scene needs: the reduced model beside the next larger one.

    python -m studies.symmetry_check --grains 100000 --seeds 2

On the paper's scene (quartered isotropy) the full solver models P(F | theta)
folded to [0, pi/4]; here it also runs with theta folded only by the
reflections ([0, pi/2], the next larger model) on the same grains and seeds.
Reported: the L1 distance of P_f between the two models at equal seed,
against the seed-to-seed distance within one model, and the wall times.
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from edwards_full import Scene, SolverConfig, solve
from edwards_full.fixedpoint import l1_distance, pf_histogram


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--grains", type=int, default=100_000)
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--k", type=int, default=32)
    args = ap.parse_args(argv)
    edges = np.linspace(0, 8, 161)
    l1 = lambda p, q: l1_distance(p, q, edges)
    pf, times, p0 = {}, {}, {}
    for model in ("quarter-mirror", "reflect"):
        for seed in range(1, args.seeds + 1):
            t0 = time.perf_counter()
            sol = solve(Scene(), SolverConfig(method="full", n_grains=args.grains, k=args.k, model=model), seed=seed)
            times[(model, seed)] = time.perf_counter() - t0
            pf[(model, seed)] = pf_histogram(sol.result.pooled_parts())
            p0[(model, seed)] = float(sol.dataset.P_f[0])
    seeds = range(1, args.seeds + 1)
    between = [l1(pf[("quarter-mirror", s)], pf[("reflect", s)]) for s in seeds]
    within = [l1(pf[(m, 1)], pf[(m, 2)]) for m in ("quarter-mirror", "reflect")] if args.seeds > 1 else []
    print(json.dumps({"L1_between_models_same_seed": between, "L1_seed_to_seed_within_model": within,
                      "P_f0": {f"{m}/{s}": v for (m, s), v in p0.items()},
                      "seconds": {f"{m}/{s}": v for (m, s), v in times.items()}}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
