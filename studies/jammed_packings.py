"""The theory held against jammed packings: LAMMPS packings against the full solution and the MSTE.

    python -m studies.jammed_packings                 # the committed packings and solutions: data/jammed_packings.md
    python -m studies.jammed_packings --resolve       # solve the 11 scenes again (250 000 grains each)
    python -m studies.jammed_packings --quick --out-dir /tmp/jq   # <= 2 min: 4 packings of 256 grains, small solves

The packings (``data/packings/p1e-3.nc``, ``p1e-4.nc``, ``p1e-5.nc``: 40 packings of 1000 grains each,
``edwards-full packings``, commands in data/jammed_packings.md) are compared, all contacts and the ``z4`` and
``z4-pairs`` subsets, with eleven solutions at 250 000 grains (``data/jammed_solutions/``): the full
solution and the MSTE (msa-1, msa-2) on three fabrics -- the paper's quartered fabric at the exclusion pi/3
(also by the paper protocol for the MSTE), the isotropic not-quartered fabric at pi/3, and the isotropic
fabric at the exclusion bidisperse 1:1.4 disks imply, 2 arcsin(0.5/1.2) = 0.8597 rad (the smallest angle
two contacts of a large disk with two small ones can make).  Nothing is fitted to the packings' forces: the
fabrics are fixed in advance (the exclusion by geometry), and the packings' own fabric (the gaps between
neighbouring contacts of z = 4 grains, P(z)) is measured beside them.

Which choice moves the prediction more, the structure factor (MSTE against full, same fabric) or the
fabric (same method, three fabrics)?  Answered by the L1 distances between the solutions' own P_f.

Anisotropic: packings at sigma_xx / sigma_yy = 1.5 (``data/packings/aniso_r1.5_p1e-4.nc`` when it could be
made); their contact-angle law fitted to 1 + epsilon cos 2(theta - phi) by moments, that fabric's scene
solved at ratio 1.5 (full and MSTE) and without a multiplier (the ratio the fabric alone gives).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import xarray as xr

from edwards_full import Fabric, Scene, SolverConfig, Stress, solve
from edwards_full.fabric import FABRIC_KINDS, FabricKind, sample_fabric

ROOT = Path(__file__).resolve().parents[1]
PRESSURES = ("1e-3", "1e-4", "1e-5")
SUBSETS = ("all", "z4", "z4-pairs")
#: the smallest angle between two contacts of a bidisperse 1:1.4 disk: a large disk touching two small ones
EXCLUSION_BIDISPERSE = 2.0 * math.asin(0.5 / 1.2)
SPANNING = "isotropic-spanning"


# -- the isotropic fabric, rejecting angle sets that do not span the plane ---------------------------------
def _gaps(theta: np.ndarray) -> np.ndarray:
    return np.diff(np.concatenate([theta, theta[:, :1] + 2 * np.pi], axis=1), axis=1)


def isotropic_spans_the_plane() -> bool:
    """Whether the package's isotropic fabric already rejects four angles within a half-plane (a gap >= pi:
    the loads are singular there).  At the exclusion pi/3 the largest gap is pi at most; at 0.86 it is not."""
    th = sample_fabric(Fabric(kind="isotropic", exclusion=EXCLUSION_BIDISPERSE), 20_000, np.random.default_rng(0))
    return bool(_gaps(th).max(axis=1).max() < np.pi)


def _draw_spanning(fabric, n, rng):
    out, have = [], 0
    base = FABRIC_KINDS["isotropic"].draw
    while have < n:
        th = base(fabric, int(1.1 * (n - have)) + 64, rng)
        th = th[_gaps(th).max(axis=1) < np.pi]
        out.append(th)
        have += th.shape[0]
    return np.concatenate(out)[:n]


def _register_spanning() -> None:
    """The workaround this study needs while fabric.py's isotropic kind draws gaps >= pi (told to the lead):
    the same fabric, conditioned on every gap < pi, as its own kind."""
    if SPANNING in FABRIC_KINDS:
        return
    iso = FABRIC_KINDS["isotropic"]
    FABRIC_KINDS.register(FabricKind(SPANNING, iso.description + "; every gap between neighbours < pi",
                                     draw=_draw_spanning, symmetry=iso.symmetry, quartered=iso.quartered,
                                     density=iso.density, validate=iso.validate, forced=iso.forced))


_register_spanning()


def fabrics() -> dict[str, Fabric]:
    """The three fabrics of the study, by tag."""
    iso_kind = "isotropic" if isotropic_spans_the_plane() else SPANNING
    return {"q60": Fabric(kind="quartered", exclusion=math.pi / 3),
            "i60": Fabric(kind="isotropic", exclusion=math.pi / 3),
            "i86": Fabric(kind=iso_kind, exclusion=EXCLUSION_BIDISPERSE)}


def solution_specs() -> dict[str, tuple[Scene, str]]:
    """label -> (scene, method): eleven solutions."""
    fab = fabrics()
    specs = {}
    for tag, f in fab.items():
        for m in ("full", "msa-1", "msa-2"):
            specs[f"{m} {tag}"] = (Scene(fabric=f), m)
            if tag == "q60" and m != "full":
                specs[f"{m} {tag} paper"] = (Scene(fabric=f, protocol="paper"), m)
    return specs


def solve_all(specs, grains: int, seed: int, outdir: Path | None, resolve: bool, log=print,
              max_iter: int | None = None) -> dict[str, xr.Dataset]:
    """Every solution, from ``outdir`` where a file with these grains exists (unless ``resolve``)."""
    from edwards_full.io import read, write

    sols = {}
    for label, (scene, method) in specs.items():
        path = outdir / (label.replace(" ", "_") + ".nc") if outdir else None
        if path is not None and path.exists() and not resolve:
            ds = read(path)
            if int(ds.attrs["n_grains"]) == grains:
                sols[label] = ds
                continue
        kw = dict(method=method, n_grains=grains)
        if max_iter:
            kw["max_iter"] = max_iter
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sol = solve(scene, SolverConfig(**kw), seed)
        ds = sol.dataset
        log(f"[solve] {label}: {sol.result.message} ({time.perf_counter() - t0:.1f} s)")
        if path is not None:
            outdir.mkdir(parents=True, exist_ok=True)
            write(ds, path, encoding={v: {"zlib": True, "complevel": 5} for v in ds.data_vars})
        sols[label] = ds
    return sols


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--grains", type=int, default=250_000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--solutions", default=str(ROOT / "data" / "jammed_solutions"))
    ap.add_argument("--resolve", action="store_true")
    ap.add_argument("--solve-only", action="store_true")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    solve_all(solution_specs(), args.grains, args.seed, Path(args.solutions), args.resolve)
    print(f"solved in {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
