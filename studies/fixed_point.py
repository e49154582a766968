"""The fixed point of the paper's scene, seed by seed: the yardstick every speed change is judged by.

    python -m studies.fixed_point --grains 250000 --seeds 1,2,3,4 --out data/fixed_point_baseline.json

For each method (full k = 32, msa-1, msa-2) and seed this solves the paper's scene and keeps P_f
(histogram of f = F/<F> on the residual's grid, bins of 0.05 on [0, 8]), P_f(0), the tail decay,
the power law below f = 1, <F>, the multipliers (0 under the paper's flat rescale), iterations
and time.  The summary per method: the mean over seeds with its seed SD and standard error
(SD / sqrt(seeds)), and the seed-to-mean L1 (mean over seeds of L1(P_f(seed), mean P_f)).

:func:`compare` holds a new run against a stored baseline: L1 of its P_f to the baseline's mean
P_f beside the baseline's seed-to-mean L1 (a solution of the same fixed point lies at about that
distance), and each scalar's difference in units of its combined standard error.
:mod:`studies.benchmark` prints it for the solutions it times.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from edwards_full import Scene, SolverConfig, solve
from edwards_full.fixedpoint import l1_distance, pf_histogram, residual_grid

SCALARS = ("P_f0", "tail_decay", "powerlaw_alpha", "mean_F", "lambda_x", "lambda_y")


def record(sol, seconds: float | None = None) -> dict:
    """The fixed point's numbers of one solution (P_f on the residual grid and the scalars)."""
    ds, h = sol.dataset, sol.result.history
    return {"seed": int(sol.seed), "P_f": pf_histogram(sol.result.pooled_parts(), residual_grid()).tolist(),
            "P_f0": float(ds.P_f[0]), "tail_decay": float(ds.fit_tail_decay),
            "powerlaw_alpha": float(ds.fit_powerlaw_alpha), "mean_F": float(ds.attrs["mean_F"]),
            "lambda_x": float(ds.attrs["lambda_x"]), "lambda_y": float(ds.attrs["lambda_y"]),
            "converged": bool(sol.converged), "iterations": len(h["residual"]),
            "seconds": float(seconds) if seconds is not None else float("nan")}


def summarise(rows: list[dict]) -> dict:
    """Mean, seed SD and standard error of each scalar; mean P_f and the seed-to-mean L1."""
    pf = np.array([r["P_f"] for r in rows])
    mean_pf = pf.mean(axis=0)
    out = {"seeds": [r["seed"] for r in rows], "P_f_mean": mean_pf.tolist(),
           "L1_seed_to_mean": float(np.mean([l1_distance(p, mean_pf) for p in pf]))}
    for key in SCALARS:
        v = np.array([r[key] for r in rows], float)
        sd = float(np.std(v, ddof=1)) if v.size > 1 else float("nan")
        out[key] = {"mean": float(v.mean()), "sd": sd, "se": sd / np.sqrt(v.size)}
    return out


def run(methods, n: int, seeds, k: int = 32, progress=print) -> dict:
    result = {"n_grains": n, "k": k, "scene": "paper's (Scene())", "source": "studies/fixed_point.py",
              "pf_grid": "histogram of f = F/<F>, bins of 0.05 on [0, 8]", "methods": {}}
    for method in methods:
        rows = []
        for seed in seeds:
            kw = {"k": k} if method == "full" else {}
            t0 = time.perf_counter()
            sol = solve(Scene(), SolverConfig(method=method, n_grains=n, **kw), seed=seed)
            rows.append(record(sol, time.perf_counter() - t0))
            r = rows[-1]
            progress(f"{method} seed {seed}: P_f(0) {r['P_f0']:.5f} tail {r['tail_decay']:.4f} "
                     f"({r['iterations']} it, {r['seconds']:.1f} s)")
        result["methods"][method] = {"runs": rows, "summary": summarise(rows)}
    return result


def compare(rec: dict | list[dict], baseline: dict, method: str) -> dict:
    """A new solution (one record, or several seeds) against the baseline's summary of ``method``.

    ``L1_to_baseline_mean``: L1 of the new P_f (mean over the given records) to the baseline's mean
    P_f; ``L1_seed_to_mean`` the baseline's own.  For one record the expectation, if nothing moved,
    is about sqrt(1 + 1/seeds) times the seed-to-mean L1.  ``z_<scalar>``: (new - baseline mean)
    / sqrt(se_new^2 + se_base^2), se_new the baseline's seed SD / sqrt(records).
    """
    recs = [rec] if isinstance(rec, dict) else list(rec)
    base = baseline["methods"][method]["summary"]
    pf = np.mean([r["P_f"] for r in recs], axis=0)
    out = {"method": method, "records": len(recs),
           "L1_to_baseline_mean": l1_distance(pf, np.asarray(base["P_f_mean"])),
           "baseline_L1_seed_to_mean": base["L1_seed_to_mean"]}
    for key in SCALARS:
        v = float(np.mean([r[key] for r in recs]))
        b = base[key]
        se = np.sqrt(b["sd"] ** 2 / len(recs) + b["se"] ** 2)
        out[key] = v
        out[f"baseline_{key}"] = b["mean"]
        out[f"z_{key}"] = float((v - b["mean"]) / se) if se > 0 else (0.0 if v == b["mean"] else float("inf"))
    return out


def load(path: str | Path = "data/fixed_point_baseline.json") -> dict:
    with open(path) as fh:
        return json.load(fh)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--grains", type=int, default=250_000)
    ap.add_argument("--seeds", default="1,2,3,4")
    ap.add_argument("--k", type=int, default=32)
    ap.add_argument("--methods", default="full,msa-1,msa-2")
    ap.add_argument("--out", default="data/fixed_point_baseline.json")
    ap.add_argument("--against", default=None, help="compare with this baseline instead of writing one")
    ap.add_argument("--records", default=None,
                    help="compare the records in this file (studies.benchmark --records) with --against; no solving")
    args = ap.parse_args(argv)
    if args.records:
        base = load(args.against or args.out)
        recs = json.loads(Path(args.records).read_text())
        for m in dict.fromkeys(r["method"] for r in recs):
            # not the no-burn-in variant (benchmark --no-burn-in: burn_in_grains 1, before issue 16 burn_in_k 0)
            mine = [r for r in recs if r["method"] == m and r.get("burn_in_grains") != 1.0
                    and not ("burn_in_grains" not in r and r.get("burn_in_k", 8) == 0)]
            if m in base["methods"] and mine:
                print(json.dumps(compare(mine, base, m)))
        return 0
    seeds = [int(s) for s in args.seeds.split(",")]
    res = run(args.methods.split(","), args.grains, seeds, args.k)
    import subprocess
    try:
        res["commit"] = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                                       text=True).stdout.strip()
    except OSError:  # pragma: no cover
        pass
    if args.against:
        base = load(args.against)
        for m, v in res["methods"].items():
            print(json.dumps({k: v2 for k, v2 in compare(v["runs"], base, m).items()}))
        return 0
    for m, v in res["methods"].items():
        s = v["summary"]
        print(f"{m}: P_f(0) {s['P_f0']['mean']:.5f} ± {s['P_f0']['se']:.5f} (SE), tail "
              f"{s['tail_decay']['mean']:.4f} ± {s['tail_decay']['se']:.4f}, seed-to-mean L1 {s['L1_seed_to_mean']:.5f}")
    Path(args.out).write_text(json.dumps(res, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
