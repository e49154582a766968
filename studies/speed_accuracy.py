"""Speed against accuracy: error against a high-precision reference, per method, against wall seconds.

    python -m studies.speed_accuracy --out data/speed_accuracy.nc --figures data/figures_speed_accuracy [--quick]

References (one per method): msa-1 and msa-2 at ``--ref-grains`` grains, full
at the same grains with k = ``--ref-k`` (jackknife weights), each pooled
over ``--ref-seeds`` seeds; their own error is the standard error of the
seed mean (reported).  The sweep then solves each (method, k, grains,
density path, bandwidth factor) once and records wall seconds to
convergence and the errors against the reference of the same method
family: L1 distance of P_f, P_f(0), tail decay and the Chicago-fit
parameters.  Output: one NetCDF dataset and a Pareto chart (error against
seconds, log-log, one curve per method).
"""
from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path

import numpy as np
import xarray as xr

from edwards_full import Scene, SolverConfig, solve
from edwards_full.density import GridSpec
from edwards_full.fixedpoint import pf_histogram

EDGES = np.linspace(0.0, 8.0, 161)
METRICS = ("L1_Pf", "err_Pf0", "err_tail", "err_chicago_a", "err_chicago_b", "err_chicago_c", "err_chicago_d")


def _summary(sol) -> dict:
    ds = sol.dataset
    return {"pf": pf_histogram(sol.sample, EDGES), "Pf0": float(ds.P_f[0]), "tail": float(ds.fit_tail_decay),
            **{f"chicago_{p}": float(ds[f"fit_chicago_{p}"]) for p in "abcd"}}


def reference(method: str, n: int, seeds: list[int], k: int) -> dict:
    runs = []
    for seed in seeds:
        cfg = SolverConfig(method=method, n_grains=n, k=k)
        runs.append(_summary(solve(Scene(), cfg, seed=1000 + seed)))
    ref = {"pf": np.mean([r["pf"] for r in runs], axis=0)}
    for key in ("Pf0", "tail", "chicago_a", "chicago_b", "chicago_c", "chicago_d"):
        vals = np.array([r[key] for r in runs])
        ref[key] = float(vals.mean())
        ref[key + "_se"] = float(vals.std(ddof=1) / np.sqrt(len(vals))) if len(vals) > 1 else float("nan")
    ref["L1_se"] = float(np.mean([np.sum(np.abs(r["pf"] - ref["pf"]) * np.diff(EDGES)) for r in runs])
                         / np.sqrt(len(runs)))
    return ref


def errors(s: dict, ref: dict) -> dict:
    return {"L1_Pf": float(np.sum(np.abs(s["pf"] - ref["pf"]) * np.diff(EDGES))),
            "err_Pf0": abs(s["Pf0"] - ref["Pf0"]), "err_tail": abs(s["tail"] - ref["tail"]),
            **{f"err_chicago_{p}": abs(s[f"chicago_{p}"] - ref[f"chicago_{p}"]) for p in "abcd"}}


def sweep_points(quick: bool):
    if quick:
        grains = [1000, 3000]
        methods = [("msa-1", 0), ("msa-2", 0), ("full", 4), ("full", 8)]
        bws = [1.0]
    else:
        grains = [1000, 10_000, 100_000, 1_000_000]
        methods = [("msa-1", 0), ("msa-2", 0), ("full", 2), ("full", 4), ("full", 8), ("full", 16), ("full", 32)]
        bws = [0.5, 1.0, 2.0]
    bw_grains = 3000 if quick else 100_000
    for (method, k), n, bw in itertools.product(methods, grains, bws):
        if bw != 1.0 and n != bw_grains:
            continue  # the bandwidth rule is swept at one N only
        yield method, k, n, "binned", bw
    # the density path matters to the full solver only (the MSTE never estimates a density while it
    # iterates); the exact (scikit-learn) path is affordable on a coarse grid at a few hundred grains
    for path in ("binned", "exact"):
        yield "full", 4, 300, path + "-coarse", 1.0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="data/speed_accuracy.nc")
    ap.add_argument("--figures", default="data/figures_speed_accuracy")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--ref-grains", type=int, default=None)
    ap.add_argument("--ref-seeds", type=int, default=None)
    ap.add_argument("--ref-k", type=int, default=32)
    args = ap.parse_args(argv)
    t_start = time.perf_counter()
    ref_n = args.ref_grains or (10_000 if args.quick else 250_000)
    ref_seeds = list(range(args.ref_seeds or (2 if args.quick else 3)))
    ref_k = 16 if args.quick else args.ref_k
    refs = {m: reference(m, ref_n, ref_seeds, ref_k) for m in ("msa-1", "msa-2", "full")}
    rows = []
    for method, k, n, path, bw in sweep_points(args.quick):
        extra = {}
        if path.endswith("-coarse"):
            extra["grid"] = GridSpec(n_x=160, n_theta=8)
        cfg = SolverConfig(method=method, n_grains=n, k=max(k, 2), density_path=path.replace("-coarse", ""),
                           bandwidth_factor=bw, max_iter=60, **extra)
        t0 = time.perf_counter()
        try:
            sol = solve(Scene(), cfg, seed=7)
            ok = sol.converged
            h = sol.result.history
            it = sol.result.converged_at if sol.result.converged_at is not None else len(h["wall_time"]) - 1
            secs = float(h["wall_time"][it])
            err = errors(_summary(sol), refs[method])
        except Exception as e:  # a failing point is a data point: NaN errors, reason kept
            ok, secs, err = False, time.perf_counter() - t0, {m: float("nan") for m in METRICS}
            print(f"{method} k={k} n={n} {path} bw={bw}: failed: {e}", file=sys.stderr)
        rows.append(dict(method=method if method != "full" else f"full-k{k}", n_grains=n, path=path,
                         bandwidth_factor=bw, seconds=secs, converged=int(ok), **err))
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    ds = xr.Dataset(
        {name: (("point",), np.array([r[name] for r in rows]),
                {"long_name": name.replace("_", " "), "units": "s" if name == "seconds" else "1"})
         for name in ("seconds", "converged", "n_grains", "bandwidth_factor", *METRICS)},
        coords={"point": np.arange(len(rows)), "method": ("point", [r["method"] for r in rows]),
                "path": ("point", [r["path"] for r in rows])},
        attrs={"Conventions": "CF-1.8", "title": "speed against accuracy", "source": "studies/speed_accuracy.py",
               "reference": json.dumps({m: {k: v for k, v in r.items() if k != "pf"} for m, r in refs.items()}),
               "reference_grains": ref_n, "reference_seeds": len(ref_seeds), "reference_k": ref_k,
               "wall_seconds": time.perf_counter() - t_start})
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    ds.to_netcdf(args.out)
    pareto(ds, Path(args.figures))
    print(json.dumps(targets(ds), indent=1))
    return 0


def targets(ds: xr.Dataset) -> dict:
    """Per method: the least seconds at which L1(P_f) <= 0.05, 0.02, 0.01 was reached (binned path)."""
    out = {}
    for m in np.unique(ds.method.values):
        sel = (ds.method.values == m) & (ds.path.values == "binned") & (ds.converged.values == 1)
        out[str(m)] = {}
        for tol in (0.05, 0.02, 0.01):
            hit = sel & (ds.L1_Pf.values <= tol)
            out[str(m)][str(tol)] = float(ds.seconds.values[hit].min()) if hit.any() else None
    return out


def pareto(ds: xr.Dataset, outdir: Path) -> Path:
    from matplotlib.figure import Figure

    outdir.mkdir(parents=True, exist_ok=True)
    fig = Figure(figsize=(7, 5))
    ax = fig.add_subplot()
    for m in np.unique(ds.method.values):
        sel = (ds.method.values == m) & (ds.path.values == "binned") & (ds.bandwidth_factor.values == 1.0)
        order = np.argsort(ds.seconds.values[sel])
        ax.loglog(ds.seconds.values[sel][order], ds.L1_Pf.values[sel][order], "o-", label=str(m))
    for tol in (0.05, 0.02, 0.01):
        ax.axhline(tol, color="0.7", lw=0.8, ls=":")
    ax.set_xlabel("wall seconds to convergence")
    ax.set_ylabel("L1 distance of $P_f$ to the reference")
    ax.legend(fontsize=8)
    ax.set_title("speed against accuracy (paper's scene)")
    path = outdir / "pareto.png"
    fig.savefig(path, dpi=120)
    return path


if __name__ == "__main__":
    sys.exit(main())
