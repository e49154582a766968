"""Solver variants against the default, interleaved in one run: time, iterations and the fixed point.

    python -m studies.speed_ab --grains 250000 --seeds 7,8 --variants default,grains16,grains16+pool

For every seed, every variant is solved in turn (A/B interleaved, so a shared machine's load falls on
all alike), the paper's scene, the full solver (``--method``: or the MSTE).  Reported per solve: seconds to convergence, seconds
with the pooled iterations (the call of ``solve``), CPU seconds, iterations (and those of the
burn-in, on fewer grains or candidates), the final residual and noise floor; per seed the L1 of each
variant's P_f to the default's at the same seed (the same grains: what the algorithm moved) beside
the default's own noise floor; and each variant's P_f and scalars against ``--baseline``
(:func:`studies.fixed_point.compare`: the solutions before the speed work, issue 16).
"""
from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

from edwards_full import SolverConfig
from edwards_full.fixedpoint import l1_distance

from . import fixed_point
from .benchmark import append_jsonl, convergence_row, timed_solve, warm_up

#: the variants, as SolverConfig changes from the default
OLD = dict(burn_in_grains=1.0, burn_in_k=8, pool_streak=False)  # the schedule before issue 16's
VARIANTS = {
    "default": {},
    "old": OLD,
    "pool": {**OLD, "pool_streak": True},  # one change at a time against "old"
    "grains8": {**OLD, "burn_in_grains": 0.125, "burn_in_k": 0},
    "grains16": {**OLD, "burn_in_grains": 0.0625, "burn_in_k": 0},
    "grains16k8": {**OLD, "burn_in_grains": 0.0625},
    "grains16+pool": {**OLD, "burn_in_grains": 0.0625, "burn_in_k": 0, "pool_streak": True},
    "grains32+pool": {**OLD, "burn_in_grains": 0.03125, "burn_in_k": 0, "pool_streak": True},
}


def one(variant: str, n: int, seed: int, k: int, method: str = "full") -> dict:
    sol, total, cpu = timed_solve(SolverConfig(method=method, n_grains=n, k=k, **VARIANTS[variant]), seed)
    h = sol.result.history
    g, c = np.asarray(h["grains"]), np.asarray(h["candidates"])
    coarse = (g < n) | (c < k)
    return {"method": method, "variant": variant, "config": VARIANTS[variant], "seed": seed, "n_grains": n,
            **convergence_row(sol, total, cpu), "burn_in_iterations": int(coarse.sum()),
            "iterations_run": len(h["wall_time"])}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--grains", type=int, default=250_000)
    ap.add_argument("--seeds", default="7,8")
    ap.add_argument("--k", type=int, default=32)
    ap.add_argument("--variants", default="old,default")
    ap.add_argument("--method", default="full", help="full, msa-1 or msa-2")
    ap.add_argument("--baseline", default="data/fixed_point_baseline.json")
    ap.add_argument("--jsonl", default=None, help="append the rows to this file")
    args = ap.parse_args(argv)
    variants = args.variants.split(",")
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown:
        ap.error(f"unknown variant {unknown[0]!r}; choose from {', '.join(VARIANTS)}")
    base = fixed_point.load(args.baseline) if args.baseline else None
    warm_up((args.method,))  # the method's kernels compiled (or loaded) outside the timing
    rows, lines = [], []
    for seed in (int(s) for s in args.seeds.split(",")):
        first = None
        for v in variants:
            r = one(v, args.grains, seed, args.k, args.method)
            rec = r.pop("_record")
            r["load_average"] = os.getloadavg()[0]
            if first is None:
                first = (v, rec, r["noise_floor"])
            r[f"L1_to_{first[0]}_same_seed"] = l1_distance(np.asarray(rec["P_f"]), np.asarray(first[1]["P_f"]))
            r[f"{first[0]}_noise_floor"] = first[2]
            if base is not None:
                c = fixed_point.compare(rec, base, args.method)
                r["vs_baseline"] = {key: c[key] for key in ("L1_to_baseline_mean", "baseline_L1_seed_to_mean",
                                                           "P_f0", "z_P_f0", "tail_decay", "z_tail_decay",
                                                           "lambda_x", "z_lambda_x")}
            r["_rec"] = rec
            rows.append(r)
            line = json.dumps({k: v2 for k, v2 in r.items() if k != "_rec"})
            print(line, flush=True)
            lines.append(line)
    summary = {"summary": {}, "method": args.method}
    for v in variants:
        mine = [r for r in rows if r["variant"] == v]
        s = {key: float(np.mean([r[key] for r in mine])) for key in
             ("seconds_to_convergence", "seconds_total_with_pooling", "cpu_seconds_total_with_pooling",
              "iterations", "burn_in_iterations", "iterations_run")}
        ref = [r for r in rows if r["variant"] == variants[0]]
        s["ratio_total_to_first"] = float(np.mean([a["seconds_total_with_pooling"] / b["seconds_total_with_pooling"]
                                                   for a, b in zip(mine, ref)]))
        s["ratio_cpu_to_first"] = float(np.mean([a["cpu_seconds_total_with_pooling"]
                                                 / b["cpu_seconds_total_with_pooling"] for a, b in zip(mine, ref)]))
        if base is not None:
            c = fixed_point.compare([r["_rec"] for r in mine], base, args.method)
            s["vs_baseline_seeds_pooled"] = {key: c[key] for key in ("L1_to_baseline_mean", "z_P_f0",
                                                                     "z_tail_decay", "z_lambda_x")}
        summary["summary"][v] = s
    line = json.dumps(summary)
    print(line)
    lines.append(line)
    append_jsonl(args.jsonl, lines)
    return 0


if __name__ == "__main__":
    sys.exit(main())
