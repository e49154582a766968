"""Make the committed packings (LAMMPS, the extra [dem]) and merge files made in parts.

    python -m studies.make_packings                       # data/packings/p1e-3.nc, p1e-4.nc, p1e-5.nc
    python -m studies.make_packings --merge OUT.nc A.nc B.nc   # one contact file from parts (seed ranges apart)

Each pressure is one ``edwards-full packings --grains 1000 --packings 40 --pressure P --seed S`` (seeds
10000, 20000, 30000 for p = 1e-3, 1e-4, 1e-5), the anisotropic set ``--pressure 1e-4 --stress-ratio R
--seed 40000``.  On a shared machine a set can be made in parts (two seed ranges at once) and merged:
the packings keep their own seeds, checks and times; the redrawn counts add up.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SETS = {"1e-3": 10000, "1e-4": 20000, "1e-5": 30000}


def merge(out: Path, parts: list[Path], partial_ok: bool = False) -> Path:
    """One contact file from several (packings renumbered in order; per-packing fields kept).

    ``partial_ok``: take the packings of a run that was stopped (each was checked before it was written;
    the run only made fewer than it was asked for), saying so in the history."""
    from edwards_full.compare import merge_contacts
    from edwards_full.contacts import read

    sets = [read(p) for p in parts]
    for c in sets:
        if int(c.attrs.get("partial", 0)) and not partial_ok:
            raise SystemExit(f"{c.source} is partial (its run did not finish): refusing to merge it silently")
    keys = ("n_grains_per_packing", "pressure_target", "stress_ratio")
    for k in keys:
        if len({float(c.attrs[k]) for c in sets}) != 1:
            raise SystemExit(f"the parts differ in {k}")
    seeds = np.concatenate([c.meta["seed"] for c in sets])
    if np.unique(seeds).size != seeds.size:
        raise SystemExit("the parts share seeds: their packings are not independent")
    m = merge_contacts(sets)
    m.attrs["n_redrawn"] = int(sum(int(c.attrs["n_redrawn"]) for c in sets))
    m.attrs["redrawn_seeds"] = ",".join(str(c.attrs["redrawn_seeds"]) for c in sets
                                        if str(c.attrs["redrawn_seeds"]) != "none") or "none"
    m.attrs["seed"] = ",".join(str(c.attrs["seed"]) for c in sets)
    m.attrs["history"] = "; ".join(str(c.attrs.get("history", "")) for c in sets) + \
        "; merged by python -m studies.make_packings --merge" + \
        ("".join(f" ({c.source}: stopped after {c.n_packings} packings)" for c in sets
                 if int(c.attrs.get("partial", 0))))
    m.attrs["partial"] = 0
    return m.to_netcdf(out)


def main(argv=None) -> int:
    from edwards_full.cli import main as cli

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--merge", nargs="+", default=None, metavar="FILE", help="OUT.nc PART.nc [PART.nc ...]")
    ap.add_argument("--partial-ok", action="store_true", help="merge the packings of stopped runs too")
    ap.add_argument("--grains", type=int, default=1000)
    ap.add_argument("--packings", type=int, default=40)
    ap.add_argument("--out-dir", default=str(ROOT / "data" / "packings"))
    args = ap.parse_args(argv)
    if args.merge:
        print(merge(Path(args.merge[0]), [Path(p) for p in args.merge[1:]], args.partial_ok))
        return 0
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    for p, seed in SETS.items():
        rc = cli(["packings", "--grains", str(args.grains), "--packings", str(args.packings), "--pressure", p,
                  "--seed", str(seed), "--out", str(out / f"p{p}.nc")])
        if rc:
            return rc
    return 0


if __name__ == "__main__":
    sys.exit(main())
