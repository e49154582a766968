"""Force-force correlation of two contacts of one grain against their angular separation, full vs MSA.

    python -m studies.pair_correlation FULL.nc MSA.nc --grains 1000000 --out data/pair_correlation.nc \
        --figure data/figures_sampling/pair_correlation.png

Streams ``--grains`` grains from each converged solution (``edwards_full.sampling.sample``, statistic
``pair``), and plots the correlation coefficient against the separation with each crossover angle
(the paper's First Shell discussion cites anti-correlation below about 0.4 pi, positive beyond).
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np
import xarray as xr

from edwards_full.provenance import command_line
from edwards_full.sampling import sample


def conventions(ds: xr.Dataset, made_by: str) -> xr.Dataset:
    """The file with the solution files' conventions (CF attributes, bounds of pair_sep, provenance)."""
    from edwards_full.sampling.statistics import PAIR_SEP

    from .conventions import finish

    describe = {"pair_sep": ("angular separation of two contacts of one grain, folded to [0, pi]", "radian")}
    for name in ds.data_vars:
        which = name[len("pair_corr_"):].replace("_", "-")
        describe[name] = (f"force-force correlation coefficient of two contacts of one grain, {which} solution",
                          "1")
    return finish(ds, title="force-force correlation against angular separation", made_by=made_by,
                  study="studies/pair_correlation.py", describe=describe, bins={"pair_sep": PAIR_SEP})


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("full")
    ap.add_argument("msa")
    ap.add_argument("--grains", type=int, default=1_000_000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default="data/pair_correlation.nc")
    ap.add_argument("--figure", default="data/figures_sampling/pair_correlation.png")
    args = ap.parse_args(argv)
    from edwards_full.plots import new_figure, save_figure

    t0 = time.perf_counter()
    runs = {}
    for label, path in (("full", args.full), ("msa-1", args.msa)):
        runs[label] = sample(path, args.grains, seed=args.seed, stats=("pair",))
    sep = runs["full"].pair_sep.values
    ds = xr.Dataset({f"pair_corr_{k.replace('-', '_')}": (("pair_sep",), v.pair_corr.values) for k, v in runs.items()},
                    coords={"pair_sep": ("pair_sep", sep)},
                    attrs={"n_grains": args.grains, "seed": args.seed,
                           "crossover_in_units_of_pi": json.dumps(
                               {k: float(v.pair_crossover) / np.pi for k, v in runs.items()}),
                           "wall_seconds": time.perf_counter() - t0})
    ds = conventions(ds, command_line(sys.argv[1:] if argv is None else argv,
                                      prog="python -m studies.pair_correlation"))
    ds.to_netcdf(args.out)
    fig = new_figure((6, 4))
    ax = fig.add_subplot()
    for (label, run), style in zip(runs.items(), ("-", "--")):
        x = float(run.pair_crossover) / np.pi
        ax.plot(sep / np.pi, run.pair_corr.values, style, label=f"{label} (crossover {x:.3f} π)")
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.axvline(0.4, color="0.7", lw=0.8, ls=":", label="paper: 0.4 π")
    ax.set_xlabel("angular separation / π")
    ax.set_ylabel("correlation of F_i, F_j (same grain)")
    ax.legend(frameon=False)
    save_figure(fig, args.figure, dpi=130)
    print(json.dumps({k: float(v.pair_crossover) / np.pi for k, v in runs.items()}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
