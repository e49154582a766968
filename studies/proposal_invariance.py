"""The full solution must not depend on the proposal: P_f under proposals with different tails in t.

    python -m studies.proposal_invariance --grains 250000 --seeds 2 --out data/proposal_invariance.json \\
        --markdown data/proposal_invariance.md

Proposals (paper's scene, default config otherwise): the default ``mixture`` (fitted Gamma in
u = t G plus a defensive Gamma(2) whose rate is ``tail_safety`` x kappa / 2, tail_safety 0.6); the
same with a heavier defensive tail (tail_safety 0.35); ``ray-gamma`` (one Gamma(2) law in u, rate
from the tail, no fitted component).  For each, per seed: P_f(0), the tail decay and the L1
distance of P_f to the default's at the same seed, against the default's seed-to-seed L1.  Then
``light-tail`` (a Gamma in t lighter than the target's tail), which must be detected: the row
records its warnings (``ProposalTailWarning``) and the slope of log w along the largest loads.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from edwards_full import Scene, SolverConfig, solve

PROPOSALS = {"mixture 0.6 (default)": dict(proposal="mixture", tail_safety=0.6),
             "mixture 0.35": dict(proposal="mixture", tail_safety=0.35),
             "ray-gamma": dict(proposal="ray-gamma")}


def run(grains: int, seed: int, **kw) -> tuple[dict, np.ndarray, np.ndarray]:
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sol = solve(Scene(), SolverConfig(method="full", n_grains=grains, **kw), seed=seed)
    ds, h = sol.dataset, sol.result.history
    row = {"seed": seed, **kw, "status": sol.result.status, "P_f0": float(ds.P_f.isel(f=0)),
           "tail_decay": float(ds.fit_tail_decay), "ess": float(h["ess"][-1]),
           "tail_log_weight_slope": float(h["tail_log_weight_slope"][-1]),
           "iterations": len(h["residual"]), "seconds": time.perf_counter() - t0,
           "warnings": sorted({type(w.message).__name__ for w in caught})}
    return row, ds.f.values, ds.P_f.values


def l1(f: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    return float(np.trapezoid(np.abs(a - b), f)) if hasattr(np, "trapezoid") else float(np.trapz(np.abs(a - b), f))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--grains", type=int, default=250_000)
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--out", default="data/proposal_invariance.json")
    ap.add_argument("--markdown", default=None)
    ap.add_argument("--k", type=int, default=None, help="candidates per grain (default: the solver's)")
    args = ap.parse_args(argv)
    if args.seeds < 2:
        ap.error("--seeds must be at least 2 (the seed-to-seed spread is the yardstick)")
    if args.k is not None and args.k < 2:
        ap.error("--k must be >= 2")
    seeds = list(range(1, args.seeds + 1))
    k = {} if args.k is None else {"k": args.k}
    rows, laws = [], {}
    for name, kw in PROPOSALS.items():
        for seed in seeds:
            row, f, pf = run(args.grains, seed, **kw, **k)
            laws[name, seed] = pf
            rows.append({"name": name, **row})
            print(json.dumps(rows[-1]), flush=True)
    ref = "mixture 0.6 (default)"
    for r in rows:
        r["L1_to_default_same_seed"] = l1(f, laws[r["name"], r["seed"]], laws[ref, r["seed"]])
    spread = [l1(f, laws[ref, a], laws[ref, b]) for i, a in enumerate(seeds) for b in seeds[i + 1:]]
    light, _, _ = run(args.grains, seeds[0], proposal="light-tail", **k)
    light["name"] = "light-tail"
    print(json.dumps(light), flush=True)
    out = {"grains": args.grains, "rows": rows, "seed_to_seed_L1_default": spread, "light_tail": light}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=1))
    lines = [f"Full solver, paper's scene, {args.grains} grains, seeds {seeds}.", "",
             "| proposal | seed | P_f(0) | tail decay | L1 to default (same seed) | ESS | slope of log w in the tail |",
             "|---|---|---|---|---|---|---|"]
    for r in rows + [light]:
        lines.append(f"| {r['name']} | {r['seed']} | {r['P_f0']:.4f} | {r['tail_decay']:.4f} | "
                     f"{r.get('L1_to_default_same_seed', float('nan')):.4f} | {r['ess']:.3f} | "
                     f"{r['tail_log_weight_slope']:.3f} |")
    lines += ["", f"- seed-to-seed L1 of the default: {', '.join(f'{x:.4f}' for x in spread)}",
              f"- light-tail: {light['status']}, warnings {light['warnings']}"]
    text = "\n".join(lines) + "\n"
    if args.markdown:
        Path(args.markdown).write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
