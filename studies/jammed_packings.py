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


# -- the packings' own fabric and their checks ------------------------------------------------------------
def packing_fabric(c) -> dict:
    """Gaps between neighbouring contacts of z = 4 grains, and P(z), of one contact set."""
    gaps = _gaps(c.grain_angles(4)).ravel()
    pz = c.coordination_distribution(z_max=10)
    hist, edges = np.histogram(gaps, bins=72, range=(0, np.pi), density=True)
    return {"n_z4_grains": int(gaps.size // 4), "gap_min": float(gaps.min()),
            "gap_q001": float(np.quantile(gaps, 0.001)),
            "frac_gap_below_pi3": float((gaps < np.pi / 3).mean()),
            "frac_gap_below_excl": float((gaps < EXCLUSION_BIDISPERSE).mean()),
            "P_z": {int(z): float(pz[z]) for z in range(pz.size) if pz[z] > 0},
            "gap_hist": hist.tolist(), "gap_edges": edges.tolist()}


def packing_checks(c) -> dict:
    """Z, pressure error, force balance, time, rattlers: mean and worst over the packings."""
    m = c.meta
    out = {"n_packings": c.n_packings, "n_contacts": c.n, "n_redrawn": int(c.attrs.get("n_redrawn", 0)),
           "engine": str(c.attrs.get("engine", ""))}
    for k in ("Z", "pressure_error", "force_balance", "packing_seconds", "rattler_fraction", "packing_fraction",
              "n_minimisations"):
        if k in m:
            a = np.asarray(m[k], dtype=float)
            out[k] = {"mean": float(a.mean()), "min": float(a.min()), "max": float(a.max()),
                      "se": float(a.std(ddof=1) / math.sqrt(a.size)) if a.size > 1 else float("nan")}
    return out


# -- structure factor against fabric: how far the solutions' own P_f lie apart --------------------------
def solution_distances(sols: dict[str, xr.Dataset]) -> dict[str, float]:
    from edwards_full.compare import solution_law

    laws = {k: solution_law(v, k).density for k, v in sols.items()}
    l1 = (lambda a, b: float(np.abs(laws[a] - laws[b]).sum() * 0.04))
    out = {}
    for tag in ("q60", "i60", "i86"):
        for m in ("msa-1", "msa-2"):
            if f"full {tag}" in laws and f"{m} {tag}" in laws:
                out[f"structure: full vs {m} on {tag}"] = l1(f"full {tag}", f"{m} {tag}")
    for m in ("full", "msa-1", "msa-2"):
        for a, b in (("q60", "i60"), ("i60", "i86"), ("q60", "i86")):
            if f"{m} {a}" in laws and f"{m} {b}" in laws:
                out[f"fabric: {m} {a} vs {b}"] = l1(f"{m} {a}", f"{m} {b}")
    for m in ("msa-1", "msa-2"):
        if f"{m} q60" in laws and f"{m} q60 paper" in laws:
            out[f"protocol: {m} q60 exact vs paper"] = l1(f"{m} q60", f"{m} q60 paper")
    return out


# -- the table ---------------------------------------------------------------------------------------------
def _iv(x, lo, hi, fmt="{:.4f}"):
    return f"{fmt.format(x)} [{fmt.format(lo)}, {fmt.format(hi)}]"


def table_markdown(cmp: dict) -> str:
    """One block per (pressure, subset): a row per solution, then which is closer by each statistic."""
    from edwards_full.compare import closest

    out = []
    for (p, sub), ds in cmp.items():
        a = ds.attrs
        out += [f"### p = {p}, subset {sub} ({a['n_contacts']:,d} contacts, {a['n_packings']} packings)", "",
                f"data: P_f(f<0.1) = {_iv(float(ds.P_small_data), float(ds.P_small_data_lo), float(ds.P_small_data_hi), '{:.3f}')}"
                f", tail rate [1.5, 4] = {_iv(float(ds.tail_rate_data[0]), float(ds.tail_rate_data_lo[0]), float(ds.tail_rate_data_hi[0]), '{:.3f}')}"
                f", [1, 3] = {_iv(float(ds.tail_rate_data[1]), float(ds.tail_rate_data_lo[1]), float(ds.tail_rate_data_hi[1]), '{:.3f}')}"
                f"; L1 noise floor {float(ds.L1_noise_floor):.4f}", "",
                "| solution | L1 [95 %] | L1 - floor | KS [95 %] | P_f(f<0.1) (data - sol)/SE | tail [1.5,4] (data - sol)/SE |",
                "|---|---|---|---|---|---|"]
        se_p, se_t = float(ds.P_small_data_se), float(ds.tail_rate_data_se[0])
        for k, lab in enumerate(ds.solution.values):
            ps, ts = float(ds.P_small_solution[k]), float(ds.tail_rate_solution[k, 0])
            out.append(f"| {lab} | {_iv(float(ds.L1[k]), float(ds.L1_lo[k]), float(ds.L1_hi[k]))} | "
                       f"{float(ds.L1_excess[k]):+.4f} | {_iv(float(ds.KS[k]), float(ds.KS_lo[k]), float(ds.KS_hi[k]))} | "
                       f"{ps:.3f} ({(float(ds.P_small_data) - ps) / se_p:+.1f}) | "
                       f"{ts:.3f} ({(float(ds.tail_rate_data[0]) - ts) / se_t:+.1f}) |")
        bits = []
        for stat in ("L1", "KS", "P_small", "tail"):
            best, margin = closest(ds, stat)
            bits.append(f"{stat}: **{best}** by {margin:.1f} SE")
        out += ["", "closest -- " + "; ".join(bits), ""]
    return "\n".join(out)


def figures(cmp: dict, fab: dict, outdir: Path, show=("full q60", "msa-2 q60", "full i60", "full i86",
                                                       "msa-2 i86")) -> list[str]:
    from edwards_full.compare import plot_comparison
    from edwards_full.plots import new_figure, save_figure

    paths = []
    for (p, sub), ds in cmp.items():
        keep = [k for k, lab in enumerate(ds.solution.values) if lab in show]
        sel = ds.isel(solution=keep, solution2=keep)
        paths += [str(x) for x in plot_comparison(sel, outdir / f"p{p}_{sub}")]
    fig = new_figure()
    ax = fig.add_subplot()
    for p, f in fab.items():
        e = np.asarray(f["gap_edges"])
        ax.step(0.5 * (e[1:] + e[:-1]), f["gap_hist"], where="mid", label=f"p = {p}")
    ax.axvline(np.pi / 3, color="k", ls="--", lw=0.8, label="pi/3 (the paper's exclusion)")
    ax.axvline(EXCLUSION_BIDISPERSE, color="r", ls=":", lw=0.8, label="2 arcsin(0.5/1.2)")
    ax.set_xlabel("angle between neighbouring contacts of a z = 4 grain (rad)")
    ax.set_ylabel("density")
    ax.legend(fontsize=7)
    save_figure(fig, outdir / "gaps.png")
    fig = new_figure()
    ax = fig.add_subplot()
    w = 0.8 / max(len(fab), 1)
    for k, (p, f) in enumerate(fab.items()):
        z = np.array(sorted(f["P_z"]))
        ax.bar(z + (k - (len(fab) - 1) / 2) * w, [f["P_z"][int(q)] for q in z], width=w, label=f"p = {p}")
    ax.set_xlabel("z (contacts of a non-rattler grain)")
    ax.set_ylabel("P(z)")
    ax.legend(fontsize=7)
    save_figure(fig, outdir / "coordination.png")
    return paths + [str(outdir / "gaps.png"), str(outdir / "coordination.png")]


def run_comparisons(packings: dict, sols: dict, n_boot: int, seed: int, log=print) -> dict:
    from edwards_full.compare import compare

    cmp = {}
    for p, c in packings.items():
        for sub in SUBSETS:
            t0 = time.perf_counter()
            cmp[(p, sub)] = compare(c, sols, subset=sub, n_boot=n_boot, seed=seed)
            log(f"[compare] p = {p}, {sub}: {time.perf_counter() - t0:.1f} s")
    return cmp


def write_comparisons(cmp: dict, path: Path) -> None:
    from edwards_full.io import write

    pressures = sorted({p for p, _ in cmp}, key=float)
    blocks = [xr.concat([cmp[(p, s)] for s in SUBSETS], dim=xr.DataArray(list(SUBSETS), dims="subset"),
                        combine_attrs="drop_conflicts") for p in pressures]
    ds = xr.concat(blocks, dim=xr.DataArray([float(p) for p in pressures], dims="pressure"),
                   combine_attrs="drop_conflicts")
    for name in ("solution", "solution2", "tail_window", "subset"):
        if name in ds.coords:
            ds = ds.assign_coords({name: ds[name].values.astype(str)})
    write(ds, path, encoding={v: {"zlib": True, "complevel": 5} for v in ds.data_vars})


def quick_packings(outdir: Path, n: int = 256, m: int = 4, pressure: float = 1e-3, seed: int = 0):
    from edwards_full.cli import main as cli

    path = outdir / "quick_packings.nc"
    if cli(["packings", "--grains", str(n), "--packings", str(m), "--pressure", f"{pressure:g}", "--seed",
            str(seed), "--out", str(path), "--quiet"]) != 0:
        raise RuntimeError("the quick packings failed")
    return path


# -- anisotropic packings ---------------------------------------------------------------------------------
def _direction_law(F, theta, w, part: str) -> np.ndarray:
    """Histogram density on the solutions' grid of f (200 bins on [0, 8]) of |F|, |F_x| or |F_y| over its
    weighted mean."""
    x = {"f": F, "fx": np.abs(F * np.cos(theta)), "fy": np.abs(F * np.sin(theta))}[part]
    x = x / (np.sum(w * x) / np.sum(w))
    h, _ = np.histogram(x, bins=200, range=(0, 8), weights=w)
    return h / (h.sum() * 0.04)


def _law_dataset(p: np.ndarray, label: str) -> xr.Dataset:
    f = np.linspace(0.02, 7.98, 200)
    return xr.Dataset({"P_f": ("f", p)}, coords={"f": f}, attrs={"method": label, "scene": ""})


def anisotropic(path: Path, grains: int, seed: int, n_boot: int, log=print) -> tuple[dict, list[str], dict]:
    """The anisotropic packings against that fabric's scene: epsilon fitted by moments, the scene solved at
    the packings' load ratio (full and msa-1) and without a multiplier (full, stress_control = rescale: the
    ratio the fabric alone gives); P(f_x), P(f_y) and P_f compared."""
    from edwards_full.compare import closest, compare
    from edwards_full.contacts import Contacts, read as read_contacts

    c = read_contacts(path)
    eps, phi = c.angle_moments()
    fx, fy = np.abs(c.force * np.cos(c.theta)), np.abs(c.force * np.sin(c.theta))
    load_ratio = float(fx.sum() / fy.sum())
    sig = c.meta["stress_xx"] / c.meta["stress_yy"]
    fabric = Fabric(kind="anisotropic", epsilon=round(eps, 4), phi=0.0, exclusion=math.pi / 3)
    target = Scene(fabric=fabric, stress=Stress(load_ratio / (1 + load_ratio), 1 / (1 + load_ratio)))
    runs = {"full (ratio imposed)": (target, dict(method="full")),
            "msa-1 (ratio imposed)": (target, dict(method="msa-1")),
            "full (fabric alone)": (Scene(fabric=fabric), dict(method="full", stress_control="rescale"))}
    laws, info = {part: {} for part in ("f", "fx", "fy")}, {}
    for label, (scene, kw) in runs.items():
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                sol = solve(scene, SolverConfig(n_grains=grains, **kw), seed)
            except Exception as err:  # a method that cannot solve this scene is a result, not a crash
                info[label] = {"error": f"{type(err).__name__}: {err}"}
                log(f"[aniso] {label}: {err}")
                continue
        F, th, w = sol.sample.contacts()
        for part in laws:
            laws[part][label] = _law_dataset(_direction_law(F, th, w, part), label)
        info[label] = {"status": sol.result.message, "load_ratio": sol.sample.load_ratio(),
                       "seconds": time.perf_counter() - t0, "converged": bool(sol.converged)}
        log(f"[aniso] {label}: {sol.result.message}, <w_x>/<w_y> = {sol.sample.load_ratio():.4f} "
            f"({time.perf_counter() - t0:.0f} s)")
    cmp = {}
    for part, sols in laws.items():
        if not sols:
            continue
        force = {"f": c.force, "fx": fx, "fy": fy}[part]
        data = Contacts(force, c.theta, c.i, c.j, c.packing, source=str(path))
        cmp[part] = compare(data, sols, n_boot=n_boot, seed=seed)
    summary = {"file": str(path), "n_packings": c.n_packings, "stress_ratio_target": float(c.attrs.get("stress_ratio", 0)),
               "sigma_ratio_mean": float(sig.mean()), "sigma_ratio_min": float(sig.min()),
               "sigma_ratio_max": float(sig.max()), "load_ratio_data": load_ratio, "epsilon": eps, "phi": phi,
               "runs": info, "n_grains": grains}
    lines = ["## Anisotropic packings", "",
             f"{c.n_packings} packings of {int(c.meta['n_grains'][0])} grains at sigma_xx/sigma_yy = "
             f"{sig.mean():.3f} [{sig.min():.3f}, {sig.max():.3f}] (target {summary['stress_ratio_target']:g}); "
             f"sum |F_x| / sum |F_y| = {load_ratio:.4f}; contact angles fitted to 1 + eps cos 2(theta - phi): "
             f"eps = {eps:.4f}, phi = {phi:.3f} rad.  Scene: anisotropic quartered fabric at pi/3 with that eps "
             f"(phi = 0), {grains:,d} grains.", ""]
    for label, r in info.items():
        lines.append(f"- {label}: " + (r["error"] if "error" in r else
                                       f"{r['status']}; <w_x>/<w_y> = {r['load_ratio']:.4f} ({r['seconds']:.0f} s)"))
    for part, ds in cmp.items():
        lines += ["", f"P({part}) (data P_f(<0.1) = {float(ds.P_small_data):.3f} [{float(ds.P_small_data_lo):.3f}, "
                  f"{float(ds.P_small_data_hi):.3f}], tail [1.5, 4] = {float(ds.tail_rate_data[0]):.3f} "
                  f"[{float(ds.tail_rate_data_lo[0]):.3f}, {float(ds.tail_rate_data_hi[0]):.3f}]):", "",
                  "| solution | L1 [95 %] | L1 - floor | KS [95 %] | P(<0.1) | tail |", "|---|---|---|---|---|---|"]
        for k, lab in enumerate(ds.solution.values):
            lines.append(f"| {lab} | {_iv(float(ds.L1[k]), float(ds.L1_lo[k]), float(ds.L1_hi[k]))} | "
                         f"{float(ds.L1_excess[k]):+.4f} | {_iv(float(ds.KS[k]), float(ds.KS_lo[k]), float(ds.KS_hi[k]))} | "
                         f"{float(ds.P_small_solution[k]):.3f} | {float(ds.tail_rate_solution[k, 0]):.3f} |")
        if ds.sizes["solution"] > 1:
            best, margin = closest(ds, "L1")
            lines.append(f"\nclosest by L1: **{best}** by {margin:.1f} SE")
    return summary, lines, cmp


def main(argv=None) -> int:
    from edwards_full.contacts import read as read_contacts

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--grains", type=int, default=250_000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--boot", type=int, default=1000)
    ap.add_argument("--packings", default=str(ROOT / "data" / "packings"))
    ap.add_argument("--solutions", default=str(ROOT / "data" / "jammed_solutions"))
    ap.add_argument("--out-dir", default=str(ROOT / "data"))
    ap.add_argument("--resolve", action="store_true", help="solve again even where a solution file exists")
    ap.add_argument("--solve-only", action="store_true")
    ap.add_argument("--quick", action="store_true", help="4 packings of 256 grains at p = 1e-3, small solves")
    ap.add_argument("--aniso", default=None, help="anisotropic packings (default: data/packings/aniso_*.nc, the first)")
    ap.add_argument("--aniso-grains", type=int, default=100_000)
    ap.add_argument("--aniso-only", action="store_true")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    specs = solution_specs()
    if args.quick:
        packings = {"1e-3": read_contacts(quick_packings(out))}
        keep = ("full q60", "msa-2 q60", "full i86")
        specs = {k: v for k, v in specs.items() if k in keep}
        sols = solve_all(specs, 3000, args.seed, None, True, max_iter=10)
        n_boot, name = 100, "jammed_packings_quick"
    else:
        sols = solve_all(specs, args.grains, args.seed, Path(args.solutions), args.resolve)
        if args.solve_only:
            print(f"solved in {time.perf_counter() - t0:.0f} s")
            return 0
        packings = {p: read_contacts(Path(args.packings) / f"p{p}.nc") for p in PRESSURES
                    if (Path(args.packings) / f"p{p}.nc").exists()}
        n_boot, name = args.boot, "jammed_packings"
        aniso = Path(args.aniso) if args.aniso else next(iter(sorted(Path(args.packings).glob("aniso_*.nc"))), None)
        if aniso is not None:
            a_sum, a_lines, a_cmp = anisotropic(aniso, args.aniso_grains, args.seed, n_boot)
            (out / "jammed_anisotropic.json").write_text(json.dumps(a_sum, indent=1))
            (out / "jammed_anisotropic.md").write_text("\n".join(a_lines) + "\n")
            for part, ds in a_cmp.items():
                from edwards_full.compare import plot_comparison

                plot_comparison(ds, out / f"figures_{name}" / f"aniso_{part}")
            print("\n".join(a_lines))
        if args.aniso_only:
            return 0
    fab = {p: packing_fabric(c) for p, c in packings.items()}
    checks = {p: packing_checks(c) for p, c in packings.items()}
    dist = solution_distances(sols)
    cmp = run_comparisons(packings, sols, n_boot, args.seed)
    write_comparisons(cmp, out / f"{name}.nc")
    figs = figures(cmp, fab, out / f"figures_{name}")
    summary = {"checks": checks, "fabric": {p: {k: v for k, v in f.items() if not k.startswith("gap_h") and
                                                k != "gap_edges"} for p, f in fab.items()},
               "solution_distances": dist, "figures": figs, "seconds": time.perf_counter() - t0,
               "n_boot": n_boot, "solutions": {k: {"method": v.attrs["method"], "scene": v.attrs["scene"],
                                                   "n_grains": int(v.attrs["n_grains"]),
                                                   "converged": int(v.attrs["converged"])} for k, v in sols.items()}}
    (out / f"{name}.json").write_text(json.dumps(summary, indent=1))
    text = [f"# {name}: LAMMPS packings against the theory", "",
            f"`python -m studies.jammed_packings{' --quick' if args.quick else ''}` ({summary['seconds']:.0f} s)", "",
            "## The packings", "", "| p | packings | redrawn | Z mean [min, max] | pressure error mean / worst | "
            "net force / mean force, mean / worst | rattlers | s a packing (mean, max) |", "|---|---|---|---|---|---|---|---|"]
    for p, ch in checks.items():
        text.append(f"| {p} | {ch['n_packings']} | {ch['n_redrawn']} | {ch['Z']['mean']:.3f} [{ch['Z']['min']:.3f}, "
                    f"{ch['Z']['max']:.3f}] | {ch['pressure_error']['mean']:.1e} / {ch['pressure_error']['max']:.1e} | "
                    f"{ch['force_balance']['mean']:.1e} / {ch['force_balance']['max']:.1e} | "
                    f"{ch['rattler_fraction']['mean']:.3f} | {ch['packing_seconds']['mean']:.1f}, "
                    f"{ch['packing_seconds']['max']:.1f} |")
    text += ["", "## Their fabric", "", "| p | z = 4 grains | min gap | fraction of gaps < pi/3 | < 0.8597 | P(z) |",
             "|---|---|---|---|---|---|"]
    for p, f in fab.items():
        pz = ", ".join(f"{z}: {v:.3f}" for z, v in f["P_z"].items())
        text.append(f"| {p} | {f['n_z4_grains']} | {f['gap_min']:.4f} | {f['frac_gap_below_pi3']:.3f} | "
                    f"{f['frac_gap_below_excl']:.4f} | {pz} |")
    text += ["", "## Structure factor or fabric: L1 between the solutions' own P_f", ""]
    text += [f"- {k}: {v:.4f}" for k, v in dist.items()]
    text += ["", "## Against the theory (bootstrap over packings, 95 % intervals; (data - sol)/SE in brackets)", "",
             table_markdown(cmp), "", "Figures: " + ", ".join(f"`{Path(x).relative_to(ROOT) if Path(x).is_relative_to(ROOT) else x}`" for x in figs)]
    (out / f"{name}.md").write_text("\n".join(text) + "\n")
    print("\n".join(text))
    return 0


if __name__ == "__main__":
    sys.exit(main())
