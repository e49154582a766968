"""The paper's table (docs/DESIGN.md, "What the paper reports"), row by row: the project's numbers (mean +- standard error over seeds) beside the paper's.

    python -m studies.paper_table --grains 250000 --seeds 4 --runs msa-1:exact msa-2:exact msa-1:paper \
        msa-2:paper --out data/paper_table.nc --markdown data/paper_table.md

Every run is a full solve through the package's API; the rows are read off
the solution datasets, so the table uses exactly the estimators the files do.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import xarray as xr

from edwards_full import Scene, SolverConfig, solve
from edwards_full.fixedpoint import l1_distance, pf_histogram

def _fit(ds, name: str) -> float:
    """A fitted value, NaN where the fit is flagged failed (``ok`` = 0: e.g. a degenerate Bessel fit)."""
    v = ds[name]
    return float("nan") if str(v.attrs.get("ok", 1)) in ("0", "False") else float(v)


def _ptheta_dev(ds) -> float:
    """max |P_theta - its protocol's target| (files before P_theta_target: against 1)."""
    target = ds.P_theta_target.values if "P_theta_target" in ds else 1.0
    return float(np.max(np.abs(ds.P_theta.values - target)))


# (row name, paper value or None, how to read it from a dataset); a failed fit reads NaN
ROWS = [
    ("Psi_bar Gaussian c", 7.9, lambda ds: _fit(ds, "fit_psi_c")),
    ("chicago a", 3.28, lambda ds: _fit(ds, "fit_chicago_a")),
    ("chicago b", 0.85, lambda ds: _fit(ds, "fit_chicago_b")),
    ("chicago c", 1.56, lambda ds: _fit(ds, "fit_chicago_c")),
    ("chicago d", 1.56, lambda ds: _fit(ds, "fit_chicago_d")),
    ("P_f(0) from the fit, a(1-b)", 0.49, lambda ds: _fit(ds, "fit_chicago_P0")),
    ("P_f(0) of the estimate", 0.49, lambda ds: float(ds.P_f[0])),
    ("peak of P_f (f)", 0.9, lambda ds: float(ds.f.values[int(np.argmax(ds.P_f.values))])),
    ("tail decay (count-weighted fit, 1.5<f<4)", 1.6, lambda ds: _fit(ds, "fit_tail_decay")),
    ("power law below f=1 (0.2<f<0.9)", 0.3, lambda ds: _fit(ds, "fit_powerlaw_alpha")),
    ("Bessel a1 (a0=2)", -2.0, lambda ds: _fit(ds, "fit_bessel_a1")),
    ("Bessel a2", 11.0, lambda ds: _fit(ds, "fit_bessel_a2")),
    ("Bessel beta_x", np.pi / 2, lambda ds: _fit(ds, "fit_bessel_beta")),
    ("P_w alpha (rotation 0)", 3.0, lambda ds: _fit(ds, "fit_pw_alpha")),
    ("P_w beta (rotation 0)", 4.0, lambda ds: _fit(ds, "fit_pw_beta")),
    ("<w_x>/<F_x>", 2.0, lambda ds: float(ds.ratio_wx_Fx)),
    ("P_w(0) rotation 0", 0.0, lambda ds: float(ds.P_w.sel(rotation=0.0, method="nearest")[0])),
    ("P_w(0) rotation pi/6", None, lambda ds: float(ds.P_w.sel(rotation=np.pi / 6, method="nearest")[0])),
    ("P_w(0) rotation pi/4", None, lambda ds: float(ds.P_w.sel(rotation=np.pi / 4, method="nearest")[0])),
    ("P_st t exponent p", 4.0, lambda ds: _fit(ds, "fit_pst_p")),
    ("P_st t decay q", 5.0, lambda ds: _fit(ds, "fit_pst_q")),
    ("P_st s Gaussian c", 7.9, lambda ds: _fit(ds, "fit_pst_c")),
    ("<F> at t=1", 0.39, lambda ds: float(ds.mean_F_t1)),
    ("flat-rescale growth per iteration", None, lambda ds: float(np.nanmean(ds.growth.values[-4:]))
     if "growth" in ds else float("nan")),
    ("max |P_theta - its protocol's target|", 0.0, _ptheta_dev),
    ("iterations to convergence", None, lambda ds: float(ds.attrs["converged_at"])),
    ("wall seconds to convergence", None,
     lambda ds: float(ds.wall_time.values[max(int(ds.attrs["converged_at"]), 0)])),
]


def run_table(runs: list[str], seeds: list[int], n_grains: int, k: int = 32, quiet: bool = False,
              extra: dict | None = None):
    """Solve every (method:protocol) at every seed.

    Returns
    -------
    table : xarray.Dataset
    pfs : dict
        P_f histogram per (run, seed).
    first : dict
        The first seed's solution dataset per run (for figures).
    """
    values = np.full((len(runs), len(seeds), len(ROWS)), np.nan)
    pfs, first = {}, {}
    for i, run in enumerate(runs):
        method, protocol = run.split(":")
        for j, seed in enumerate(seeds):
            t0 = time.perf_counter()
            cfg = SolverConfig(method=method, n_grains=n_grains, k=k, **(extra or {}))
            sol = solve(Scene(protocol=protocol), cfg, seed=seed)
            ds = sol.dataset
            for r, (_, _, get) in enumerate(ROWS):
                try:
                    values[i, j, r] = get(ds)
                except Exception:  # a fit that failed is NaN in the table
                    pass
            pfs[(run, seed)] = pf_histogram(sol.result.pooled_parts())
            if j == 0:
                first[run] = ds
            if not quiet:
                print(f"{run} seed {seed}: {sol.result.message} ({time.perf_counter() - t0:.1f} s)",
                      file=sys.stderr, flush=True)
    names = [r[0] for r in ROWS]
    paper = np.array([np.nan if r[1] is None else r[1] for r in ROWS])
    ds = xr.Dataset(
        {"value": (("run", "seed", "row"), values, {"long_name": "per-seed value", "units": "1"}),
         "mean": (("run", "row"), np.nanmean(values, axis=1), {"long_name": "mean over seeds", "units": "1"}),
         "stderr": (("run", "row"), np.nanstd(values, axis=1, ddof=1) / np.sqrt(values.shape[1]),
                    {"long_name": "standard error of the mean over seeds", "units": "1"}),
         "paper": (("row",), paper, {"long_name": "the paper's value (its MSA, paper protocol)", "units": "1"})},
        coords={"run": runs, "seed": seeds, "row": names},
        attrs={"Conventions": "CF-1.8", "title": "DESIGN.md section 8 reproduction", "n_grains": n_grains,
               "k": k, "source": "studies/paper_table.py"})
    return ds, pfs, first


def distances(pfs: dict, runs: list[str], seeds: list[int]) -> dict:
    """L1 and KS-like (max |CDF difference|) distances of P_f between runs and between seeds of one run."""
    edges = np.linspace(0.0, 8.0, 161)
    def cdf(p):
        return np.cumsum(p * np.diff(edges))
    out = {}
    for a in runs:
        for b in runs:
            if a > b:
                continue
            d_l1, d_ks = [], []
            for s1 in seeds:
                for s2 in seeds:
                    if (a == b and s1 >= s2) or (a != b and s1 != s2):
                        continue
                    p, q = pfs[(a, s1)], pfs[(b, s2)]
                    d_l1.append(l1_distance(p, q, edges))
                    d_ks.append(float(np.max(np.abs(cdf(p) - cdf(q)))))
            if d_l1:
                out[f"{a} vs {b}"] = {"L1": float(np.mean(d_l1)), "KS": float(np.mean(d_ks)), "pairs": len(d_l1)}
    return out


def _cell(values: np.ndarray, mean: float, se: float) -> str:
    """mean +- SE; a value no seed gave (a fit flagged failed) says so, as does a mean over fewer seeds."""
    ok = int(np.isfinite(values).sum())
    if ok == 0:
        return "failed (every seed)"
    text = f"{mean:.4g} ± {se:.2g}"
    return text if ok == values.size else f"{text} ({ok} of {values.size} seeds)"


def markdown(ds: xr.Dataset) -> str:
    runs = list(ds.run.values)
    head = "| quantity | paper | " + " | ".join(runs) + " |\n|---|---|" + "---|" * len(runs) + "\n"
    lines = []
    for r, name in enumerate(ds.row.values):
        p = ds.paper.values[r]
        cells = [_cell(ds.value.values[i, :, r], ds["mean"].values[i, r], ds.stderr.values[i, r])
                 for i in range(len(runs))]
        lines.append(f"| {name} | {'' if np.isnan(p) else f'{p:.4g}'} | " + " | ".join(cells) + " |")
    return head + "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--grains", type=int, default=250_000)
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--k", type=int, default=32)
    ap.add_argument("--runs", nargs="+", default=["msa-1:exact", "msa-2:exact", "msa-1:paper", "msa-2:paper"])
    ap.add_argument("--out", default="data/paper_table.nc")
    ap.add_argument("--markdown", default=None)
    args = ap.parse_args(argv)
    seeds = list(range(1, args.seeds + 1))
    ds, pfs, _ = run_table(args.runs, seeds, args.grains, args.k)
    dist = distances(pfs, args.runs, seeds)
    ds.attrs["distances"] = json.dumps(dist)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    ds.to_netcdf(args.out)
    text = markdown(ds) + "\nP_f distances (mean over pairs; same run = seed to seed):\n\n" + "\n".join(
        f"- {k}: L1 {v['L1']:.4f}, KS {v['KS']:.4f} ({v['pairs']} pairs)" for k, v in dist.items()) + "\n"
    if args.markdown:
        Path(args.markdown).write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
