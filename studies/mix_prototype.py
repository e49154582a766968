"""The mix prototype's numbers (issue 13) with their seed spread, and z = 4 against the full solver.

    python -m studies.mix_prototype --grains 100000 --seeds 0 1 2 --out data/mix_prototype.json

Rows (isotropic fabric, isotropic stress, 1-D model, k = 32, jackknife weights):

* ``z4-pi/3``: z = 4 alone at exclusion pi/3, beside the package's full solver on
  ``Scene(fabric=Fabric(kind="isotropic"))`` at the same grains and seeds;
* ``z4-0.86``: z = 4 alone at 0.86 rad;
* ``mix-0.86``: P(z) = {3: 0.14, 4: 0.62, 5: 0.20, 6: 0.04} (<z> = 4.14) at 0.86 rad;
* ``mix-0.86-z4.05`` and ``mix-0.86-isostatic``: {3: 0.25, 4: 0.50, 5: 0.20, 6: 0.05} and
  {3: 0.28, 4: 0.48, 5: 0.20, 6: 0.04} (<z> = 4.05, 4.00), to show how P(3) moves P_f(0).

Every finished run is written at once (a long study never loses finished work).
"""
from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from edwards_full.mix import F_EDGES, MixConfig, solve_mix
from edwards_full.zfabric import Coordination, ZFabric

ROWS = {
    "z4-pi/3": (math.pi / 3, {"4": 1.0}),
    "z4-0.86": (0.86, {"4": 1.0}),
    "mix-0.86": (0.86, {"3": 0.14, "4": 0.62, "5": 0.20, "6": 0.04}),
    "mix-0.86-z4.05": (0.86, {"3": 0.25, "4": 0.50, "5": 0.20, "6": 0.05}),
    "mix-0.86-isostatic": (0.86, {"3": 0.28, "4": 0.48, "5": 0.20, "6": 0.04}),
}


def l1(p, q) -> float:
    return float(np.sum(np.abs(np.asarray(p) - np.asarray(q)) * np.diff(F_EDGES)))


def run_mix(row: str, grains: int, k: int, seed: int) -> dict:
    exclusion, coord = ROWS[row]
    res = solve_mix(ZFabric(exclusion=exclusion), Coordination(coord), MixConfig(n_grains=grains, k=k), seed=seed)
    out = res.summary()
    out.update(row=row, seed=seed, grains=grains, k=k, message=res.message, pf=res.pf().tolist(),
               pf_z={str(z): res.pf(z).tolist() for z in res.zs},
               mean_force_ratio={str(z): v for z, v in res.mean_force_ratio().items()},
               ess={str(z): v for z, v in out["ess"].items()},
               slice_acceptance={str(z): v for z, v in out["slice acceptance"].items()},
               seconds_per_iteration=float(np.mean(np.diff([0.0] + res.history["wall_time"]))))
    del out["mean force ratio"], out["slice acceptance"]
    return out


def run_full(grains: int, k: int, seed: int) -> dict:
    from edwards_full import Fabric, Scene, SolverConfig, solve
    from edwards_full.fixedpoint import pf_histogram

    t0 = time.perf_counter()
    sol = solve(Scene(fabric=Fabric(kind="isotropic")), SolverConfig(n_grains=grains, k=k), seed=seed)
    pf = pf_histogram(sol.result.pooled_parts(), F_EDGES)
    d = sol.result.state.density
    return {"row": "full-solver-z4-pi/3", "seed": seed, "grains": grains, "k": k, "converged": sol.converged,
            "iterations": len(sol.result.history["residual"]), "P_f(0.05) hist [0, 0.1)": float(pf[:2].mean()),
            "P_f(0.05) smooth": float(np.exp(d.log_pdf(np.array([0.05 * d.scale]), np.zeros(1))[0]) * d.scale),
            "P_f(0) smooth": float(np.exp(d.log_pdf(np.zeros(1), np.zeros(1))[0]) * d.scale),
            "peak f": float(d.x_centers[int(np.argmax(d.log_cond[0]))]), "pf": pf.tolist(),
            "noise floor": float(sol.result.history["noise_floor"][-1]), "ess": {"4": sol.result.history["ess"][-1]},
            "seconds": time.perf_counter() - t0, "message": sol.result.message}


def summarise(runs: list[dict]) -> dict:
    """Mean, seed-to-seed standard deviation and L1 spread of every row."""
    out = {}
    for row, grains in sorted({(r["row"], r["grains"]) for r in runs}):
        rs = [r for r in runs if r["row"] == row and r["grains"] == grains]
        s = {"seeds": [r["seed"] for r in rs], "grains": rs[0]["grains"]}
        for key in ("P_f(0.05) hist [0, 0.1)", "P_f(0.05) smooth", "P_f(0) smooth", "peak f", "iterations",
                    "seconds"):
            v = np.array([r[key] for r in rs], float)
            s[key] = [float(v.mean()), float(v.std(ddof=1)) if len(v) > 1 else float("nan")]
        if "mean_force_ratio" in rs[0]:
            s["mean_force_ratio"] = {z: [float(np.mean([r["mean_force_ratio"][z] for r in rs])),
                                         float(np.std([r["mean_force_ratio"][z] for r in rs], ddof=1))
                                         if len(rs) > 1 else float("nan")] for z in rs[0]["mean_force_ratio"]}
            s["ess"] = {z: float(np.mean([r["ess"][z] for r in rs])) for z in rs[0]["ess"]}
            s["slice_acceptance"] = {z: float(np.mean([r["slice_acceptance"][z] for r in rs]))
                                     for z in rs[0]["slice_acceptance"]}
        pfs = [r["pf"] for r in rs]
        s["L1 between seeds"] = [l1(pfs[i], pfs[j]) for i in range(len(pfs)) for j in range(i + 1, len(pfs))]
        out[f"{row} ({grains} grains)"] = s
    for grains in sorted({r["grains"] for r in runs}):
        mix4 = [r for r in runs if r["row"] == "z4-pi/3" and r["grains"] == grains]
        full = [r for r in runs if r["row"] == "full-solver-z4-pi/3" and r["grains"] == grains]
        pairs = [(a, b) for a in mix4 for b in full if a["seed"] == b["seed"]]
        if not pairs:
            continue
        out[f"z4 cone prototype vs full solver ({grains} grains)"] = {
            "L1 at equal seeds": [l1(a["pf"], b["pf"]) for a, b in pairs],
            "L1 of the seed means": l1(np.mean([a["pf"] for a in mix4], axis=0),
                                       np.mean([b["pf"] for b in full], axis=0))}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grains", type=int, default=100_000)
    ap.add_argument("--k", type=int, default=32)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--rows", nargs="+", default=list(ROWS) + ["full"])
    ap.add_argument("--out", type=Path, default=Path("data/mix_prototype.json"))
    args = ap.parse_args(argv)
    unknown = set(args.rows) - set(ROWS) - {"full"}
    if unknown:
        ap.error(f"unknown rows {sorted(unknown)}; choose from {list(ROWS) + ['full']}")
    runs = json.loads(args.out.read_text())["runs"] if args.out.exists() else []
    done = {(r["row"], r["seed"], r["grains"], r["k"]) for r in runs}
    for row in args.rows:
        for seed in args.seeds:
            name = "full-solver-z4-pi/3" if row == "full" else row
            if (name, seed, args.grains, args.k) in done:
                continue
            r = run_full(args.grains, args.k, seed) if row == "full" else run_mix(row, args.grains, args.k, seed)
            runs.append(r)
            print(f"{name} seed {seed}: P_f(0.05) {r['P_f(0.05) hist [0, 0.1)']:.4f}, peak {r['peak f']:.3f}, "
                  f"{r.get('mean_force_ratio', '')} {r['seconds']:.0f} s", flush=True)
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(json.dumps({"runs": runs, "summary": summarise(runs)}, indent=1))
    print(json.dumps(summarise(runs), indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
