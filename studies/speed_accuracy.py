"""Speed against accuracy: error against a high-precision reference, per method, against wall seconds.

    python -m studies.speed_accuracy --out data/speed_accuracy.nc --figures data/figures_speed_accuracy [--quick]

References (one per method): msa-1 and msa-2 at ``--ref-grains`` grains, full
at the same grains with k = ``--ref-k`` (jackknife weights), each pooled
over ``--ref-seeds`` seeds; their own error is the standard error of the
seed mean (reported).  The sweep then solves each (method, k, grains,
density path, bandwidth factor) once and records wall seconds to
convergence and the errors against the reference of the same method
family: L1 distance of P_f, P_f(0), tail decay and the Chicago-fit
parameters.  References and points run as two sweeps (:mod:`edwards_full.sweep`: ``--workers``,
``--resume``, point files under ``--work``, default ``OUT.work/``).  Output: one NetCDF dataset and a Pareto chart (error against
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

from edwards_full.density import GridSpec

from . import sweeping
from .sweeping import EDGES
METRICS = ("L1_Pf", "err_Pf0", "err_tail", "err_chicago_a", "err_chicago_b", "err_chicago_c", "err_chicago_d")


REF_SEED0 = 1000  # the references' seeds: 1000, 1001, ... (the sweep points' is 7)
SEED = 7


def _summary(sw: xr.Dataset, i) -> dict:
    """What the errors compare of point ``i`` (an index into the combined sweep's arrays)."""
    return {"pf": sw.P_f_pooled.values[i], "Pf0": float(sw.P_f.values[i][0]),
            "tail": float(sw.fit_tail_decay.values[i]),
            **{f"chicago_{p}": float(sw[f"fit_chicago_{p}"].values[i]) for p in "abcd"}}


def reference_spec(n: int, seeds: list[int], k: int, methods=("msa-1", "msa-2", "full")) -> dict:
    """The references: method x seed (seeds 1000 + s), ``n`` grains, ``k`` candidates."""
    return {"description": "speed against accuracy: the references (studies/speed_accuracy.py)",
            "config": {"n_grains": n, "k": k}, "seeds": "value", "outputs": ["P_f_pooled"],
            "axes": {"method": list(methods), "seed": [REF_SEED0 + s for s in seeds]}}


def reference(sw: xr.Dataset, method: str) -> dict:
    """One method's reference, pooled over the seeds; its own error the standard error of the seed mean."""
    m = list(sw.method.values).index(method)
    runs = [_summary(sw, (m, j)) for j in range(sw.sizes["seed"])]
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


def sweep_points(quick: bool, grains: list[int] | None = None, path_grains: int = 300):
    if quick:
        grains = grains or [1000, 3000]
        methods = [("msa-1", 0), ("msa-2", 0), ("full", 4), ("full", 8)]
        bws = [1.0]
    else:
        grains = grains or [1000, 10_000, 100_000, 1_000_000]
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
        yield "full", 4, path_grains, path + "-coarse", 1.0


def sweep_spec(points) -> dict:
    """The sweep proper: a list of (method, k, grains, density path, bandwidth factor), seed 7, each
    to convergence (at most 60 iterations); ``-coarse`` paths on a 160 x 8 grid."""
    default = GridSpec()
    rows = []
    for method, k, n, path, bw in points:
        coarse = path.endswith("-coarse")
        rows.append({"method": method, "k": max(k, 2), "n_grains": n, "density_path": path.replace("-coarse", ""),
                     "bandwidth_factor": bw, "grid.n_x": 160 if coarse else default.n_x,
                     "grid.n_theta": 8 if coarse else default.n_theta, "seed": SEED})
    return {"description": "speed against accuracy (studies/speed_accuracy.py)", "config": {"max_iter": 60},
            "seeds": "value", "outputs": ["P_f_pooled", "seconds_to_convergence"], "points": rows}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="data/speed_accuracy.nc")
    ap.add_argument("--figures", default="data/figures_speed_accuracy")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--grains", default=None, help="comma-separated grain counts of the sweep (default: by --quick)")
    ap.add_argument("--path-grains", type=int, default=300, dest="path_grains",
                    help="grains of the density-path points (the exact path costs grains x grid)")
    ap.add_argument("--ref-grains", type=int, default=None)
    ap.add_argument("--ref-seeds", type=int, default=None)
    ap.add_argument("--ref-k", type=int, default=32)
    sweeping.add_arguments(ap)
    args = ap.parse_args(argv)
    t_start = time.perf_counter()
    ref_n = args.ref_grains or (10_000 if args.quick else 250_000)
    ref_seeds = list(range(args.ref_seeds or (2 if args.quick else 3)))
    ref_k = 16 if args.quick else args.ref_k
    ref_sw = sweeping.run(reference_spec(ref_n, ref_seeds, ref_k), "references", args)
    refs = {m: reference(ref_sw, m) for m in ("msa-1", "msa-2", "full")}
    points = list(sweep_points(args.quick, [int(g) for g in args.grains.split(",")] if args.grains else None,
                               args.path_grains))
    sw = sweeping.run(sweep_spec(points), "points", args)
    bad = sweeping.failed(sw)
    rows = []
    for i, (method, k, n, path, bw) in enumerate(points):
        if bad[i]:  # a failing point is a data point: NaN errors, reason kept
            ok, secs, err = False, float(sw.wall_time.values[i]), {m: float("nan") for m in METRICS}
            print(f"{method} k={k} n={n} {path} bw={bw}: failed: {sw.message.values[i]}", file=sys.stderr)
        else:
            ok, secs = bool(sw.converged.values[i]), float(sw.seconds_to_convergence.values[i])
            err = errors(_summary(sw, i), refs[method])
        rows.append(dict(method=method if method != "full" else f"full-k{k}", n_grains=n, path=path,
                         bandwidth_factor=bw, seconds=secs, converged=int(ok), **err))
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
    from edwards_full.plots import new_figure, save_figure

    fig = new_figure((7, 5))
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
    save_figure(fig, path, dpi=120)
    return path


if __name__ == "__main__":
    sys.exit(main())
