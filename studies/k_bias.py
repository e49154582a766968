"""Bias in k: the full solution against the number of candidates per grain, beside the seed spread.

    python -m studies.k_bias --grains 250000 --seeds 2 --out data/k_bias.nc [--markdown data/k_bias.md]

The points (k x seed) run as one sweep (:mod:`edwards_full.sweep`: ``--workers``, ``--resume``,
point files under ``--work``, default ``OUT.work/``).

Self-normalised weights over k candidates carry a ratio bias of order 1/k
(order 1/k^2 after the jackknife correction of the default weights), and the
fixed point amplifies it.  For k in ``--ks`` and each seed this solves the
paper's scene in full and records P_f(0), the tail decay, the mean per-grain
and the global ESS, and the L1 distance of P_f to the largest k of the same
seed; the seed-to-seed L1 distance at each k is the yardstick (``--seeds`` >= 2).
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np
import xarray as xr

from edwards_full.fixedpoint import l1_distance
from edwards_full.provenance import command_line

from . import sweeping
from .sweeping import EDGES


def _l1(p, q) -> float:
    return l1_distance(p, q, EDGES)


def sweep_spec(ks: list[int], n: int, seeds: list[int], weights: str = "jackknife", stratify: bool = False) -> dict:
    """The study's points: k x seed, the full solver on the paper's scene (seeds as given: a point of seed s
    is ``solve(Scene(), config, seed=s)``)."""
    return {"description": "bias in k of the full solver (studies/k_bias.py)", "scene": {},
            "config": {"method": "full", "n_grains": n, "weights": weights, "stratify": bool(stratify)},
            "seeds": "value", "axes": {"k": list(ks), "seed": list(seeds)},
            "outputs": ["P_f_pooled", "ess_last4", "ess_global_last4"]}


def summarise(sw: xr.Dataset) -> xr.Dataset:
    """The study's file from the sweep's combined Dataset (dims k, seed)."""
    ks, seeds = [int(k) for k in sw.k.values], [int(s) for s in sw.seed.values]
    spec = json.loads(sw.attrs["spec"])
    n, weights, stratify = spec["config"]["n_grains"], spec["config"]["weights"], spec["config"]["stratify"]
    pfs = sw.P_f_pooled.values
    out = {"P_f0": sw.P_f.values[..., 0], "tail_decay": sw.fit_tail_decay.values, "ess": sw.ess_last4.values,
           "ess_global": sw.ess_global_last4.values, "seconds": sw.wall_time.values,
           "iterations": sw.iterations.values.astype(float), "converged": sw.converged.values.astype(float)}
    out["L1_to_largest_k"] = np.array([[_l1(pfs[i, j], pfs[-1, j]) for j in range(len(seeds))]
                                       for i in range(len(ks))])
    seed_l1 = np.array([np.mean([_l1(pfs[i, a], pfs[i, b]) for a in range(len(seeds))
                                 for b in range(a + 1, len(seeds))]) for i in range(len(ks))])
    data = {name: (("k", "seed"), np.asarray(v, float)) for name, v in out.items()}
    data["P_f"] = (("k", "seed", "f"), pfs)
    data["L1_seed_to_seed"] = (("k",), seed_l1)
    # seed spread of a one-seed value: the sample SD over seeds (2 seeds: |a - b| / sqrt 2)
    data["P_f0_seed_sd"] = (("k",), np.std(out["P_f0"], axis=1, ddof=1))
    data["tail_decay_seed_sd"] = (("k",), np.std(out["tail_decay"], axis=1, ddof=1))
    ds = xr.Dataset(data, coords={"k": ks, "seed": seeds, "f": 0.5 * (EDGES[1:] + EDGES[:-1])})
    ds.attrs.update(n_grains=n, weights=weights, stratify=int(stratify),
                    pf_grid="histogram of f = F/<F>, bins of 0.05 on [0, 8]")
    return ds


def run(ks: list[int], n: int, seeds: list[int], weights: str = "jackknife", stratify: bool = False,
        args: argparse.Namespace | None = None) -> xr.Dataset:
    """Solve every (k, seed) as one sweep (``args``: the sweep's ``--work``, ``--workers``, ``--resume``)
    and summarise it."""
    if len(seeds) < 2:
        raise ValueError("need at least two seeds for the seed-to-seed spread")
    spec = sweep_spec(ks, n, seeds, weights, stratify)
    if args is not None:
        return summarise(sweeping.run(spec, "k_bias", args))
    import tempfile

    with tempfile.TemporaryDirectory(prefix="k_bias_") as tmp:  # no --work asked for: the point files go
        return summarise(sweeping.run(spec, "k_bias", argparse.Namespace(  # when the Dataset is made
            out=tmp, work=tmp, workers=None, resume=False, quiet=True)))


#: every name of the file: (long_name, units[, comment]) (studies.conventions)
DESCRIBE = {
    "k": ("candidate loads per grain of the full solver", "1"),
    "seed": ("root seed of the solve", "1"),
    "f": ("normalised contact force magnitude f = F/<F>", "1", "F/<F>, <F> the solution's mean_F"),
    "P_f0": ("P_f of the solution file at its first bin (f = 0.02)", "1"),
    "tail_decay": ("exponential tail decay of P_f (the solution's fit_tail_decay)", "1"),
    "ess": ("mean per-grain effective sample size fraction, last 4 iterations", "1"),
    "ess_global": ("Kish effective sample size fraction of all candidate weights, last 4 iterations", "1"),
    "seconds": ("wall time of the solve", "s"),
    "iterations": ("fixed-point iterations run", "1"),
    "converged": ("1 if the solve converged, else 0", "1"),
    "L1_to_largest_k": ("L1 distance of P_f to that of the largest k, same seed", "1"),
    "P_f": ("PDF of f: histogram of the pooled grains' contacts", "1"),
    "L1_seed_to_seed": ("mean L1 distance of P_f between seeds at this k", "1"),
    "P_f0_seed_sd": ("sample standard deviation of P_f0 over seeds", "1"),
    "tail_decay_seed_sd": ("sample standard deviation of tail_decay over seeds", "1"),
}


def conventions(ds: xr.Dataset, made_by: str) -> xr.Dataset:
    """The file with the solution files' conventions (CF attributes, bounds of f, provenance)."""
    from .conventions import finish

    return finish(ds, title="bias in k of the full solver (paper's scene)", made_by=made_by,
                  study="studies/k_bias.py", describe=DESCRIBE, bins={"f": EDGES})


def markdown(ds: xr.Dataset) -> str:
    lines = [f"Full solver, paper's scene, {ds.attrs['n_grains']} grains, {ds.sizes['seed']} seeds, "
             f"{ds.attrs['weights']} weights, s {'stratified' if ds.attrs['stratify'] else 'independent uniform'};"
             " mean over seeds (± seed SD).",
             "", "| k | P_f(0) | tail decay | L1 to largest k | L1 seed to seed | ESS per grain | ESS global | s |",
             "|---|---|---|---|---|---|---|---|"]
    for i, k in enumerate(ds.k.values):
        r = ds.isel(k=i)
        lines.append(f"| {k} | {float(r.P_f0.mean()):.4f} ± {float(r.P_f0_seed_sd):.4f} | "
                     f"{float(r.tail_decay.mean()):.4f} ± {float(r.tail_decay_seed_sd):.4f} | "
                     f"{float(r.L1_to_largest_k.mean()):.4f} | {float(r.L1_seed_to_seed):.4f} | "
                     f"{float(r.ess.mean()):.3f} | {float(r.ess_global.mean()):.3f} | {float(r.seconds.mean()):.0f} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--grains", type=int, default=250_000)
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--ks", default="4,8,16,32,64,128")
    ap.add_argument("--weights", default="jackknife", choices=("jackknife", "plain"))
    ap.add_argument("--stratify", action="store_true", help="stratified s (the default before 2026-12-14)")
    ap.add_argument("--out", default="data/k_bias.nc")
    ap.add_argument("--markdown", default=None)
    ap.add_argument("--quick", action="store_true", help="k = 4, 16 on 3000 grains, 2 seeds")
    sweeping.add_arguments(ap)
    args = ap.parse_args(argv)
    ks = [4, 16] if args.quick else [int(x) for x in args.ks.split(",")]
    n = 3000 if args.quick and args.grains == ap.get_default("grains") else args.grains
    t0 = time.perf_counter()
    ds = run(ks, n, list(range(1, max(args.seeds, 2) + 1)), args.weights, args.stratify, args)
    ds.attrs["wall_seconds"] = time.perf_counter() - t0
    ds = conventions(ds, command_line(sys.argv[1:] if argv is None else argv, prog="python -m studies.k_bias"))
    ds.to_netcdf(args.out)
    md = markdown(ds)
    if args.markdown:
        with open(args.markdown, "w") as fh:
            fh.write(md)
    print(md)
    print(json.dumps({"wall_seconds": ds.attrs["wall_seconds"]}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
