"""Full transport solution against the MSTE on the same scene, grains and seeds.

    python -m studies.full_vs_msa --grains 250000 --seeds 4 --out data/full_vs_msa.nc --figures data/figures_full_vs_msa \
        --markdown data/full_vs_msa.md

Writes one NetCDF dataset (the rows of docs/DESIGN.md, "What the paper reports", for both methods, per
seed, with means and standard errors, plus both first-seed P_f, P_fx, P_w and
P_st) and overlay figures of P_f, P_x, P_w (rotations 0, pi/6, pi/4) and P_st.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import xarray as xr

from edwards_full.plots import plot_overlay

from .paper_table import distances, markdown, run_table


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--grains", type=int, default=250_000)
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--k", type=int, default=32)
    ap.add_argument("--out", default="data/full_vs_msa.nc")
    ap.add_argument("--figures", default="data/figures_full_vs_msa")
    ap.add_argument("--markdown", default=None)
    args = ap.parse_args(argv)
    runs = ["full:exact", "msa-1:exact"]
    seeds = list(range(1, args.seeds + 1))
    table, pfs, first = run_table(runs, seeds, args.grains, args.k)
    dist = distances(pfs, runs, seeds)
    table.attrs["distances"] = json.dumps(dist)
    laws = {}
    for run, ds in first.items():
        tag = run.split(":")[0].replace("-", "_")
        for name in ("P_f", "P_fx", "P_w", "P_st"):
            laws[f"{name}_{tag}"] = ds[name]
    out = xr.merge([table, xr.Dataset(laws)], compat="override")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    out.to_netcdf(args.out)
    plot_overlay({run.split(":")[0]: ds for run, ds in first.items()}, args.figures)
    text = markdown(table) + "\n" + "\n".join(f"- {k}: L1 {v['L1']:.4f}, KS {v['KS']:.4f}" for k, v in dist.items())
    if args.markdown:
        Path(args.markdown).write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
