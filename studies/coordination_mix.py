"""The coordination mix solved by the package (issue 13, phase 2): method ``full-z`` against the full
solver at four contacts and against the 1-D prototype on a mix, how P_f and the mean force per z move
with the mix, the symmetry reduction, and the cost.

    nice -n 10 python -m studies.coordination_mix --grains 50000 --seeds 0 1 2 --out data/coordination_mix.json
    python -m studies.coordination_mix --report data/coordination_mix.json     # the tables, data/coordination_mix.md
    python -m studies.coordination_mix --figure data/coordination_mix.json     # data/figures_coordination_mix/
    python -m studies.coordination_mix --timing --grains 250000 --out data/coordination_mix_timing_250k.json
    python -m studies.coordination_mix --cpu-ab --grains 50000 --out data/coordination_mix_cpu_ab_50k.json
    python -m studies.coordination_mix --empirical data/packings/p1e-3.nc --grains 20000 --seeds 0 1 \
        --out data/coordination_mix_empirical.json                              # the theory against packings

Rows (isotropic stress, k = 32, jackknife weights, the package's defaults otherwise):

* ``z4-pi/3 full`` / ``z4-pi/3 full-z``: four contacts on the isotropic (circle) fabric at pi/3, by the
  full solver and by the cone solver: the same law within the seed spread (their L1 at equal seeds
  against the seed-to-seed L1 of each);
* ``mix-0.86 full-z`` / ``mix-0.86 prototype``: P(z) = {3: .14, 4: .62, 5: .20, 6: .04} at 0.86 rad, by
  the package and by the 1-D prototype (edwards_full/mix.py);
* ``p3-<p>``: {3: p, 4: 1 - 2p, 5: p} at 0.86 rad (<z> = 4 for every p; p = 0 is z = 4 alone);
* ``mix-0.86 reflect``: the mix modelled on the reflect domain (P(F | theta) on [0, pi/2]) instead of
  the 1-D model: the symmetry reduction changes nothing.

The empirical comparison (:func:`empirical_rows`): {z = 4 only, the packings' P(z)} x {uniform angles at
pi/3, at the packings' exclusion, the packings' own grains}, against the packings' forces, all contacts
and each z-subset.
Every finished run is written at once (a long study never loses finished work).
"""
from __future__ import annotations

import argparse
import json
import math
import time
import warnings
from pathlib import Path

import numpy as np

from edwards_full import Fabric, Scene, SolverConfig, solve
from edwards_full.fits import fit_tail
from edwards_full.fixedpoint import _pf_and_halves, l1_distance, residual_grid

EDGES = residual_grid()
CENTRES = 0.5 * (EDGES[1:] + EDGES[:-1])
MIX = {"3": 0.14, "4": 0.62, "5": 0.20, "6": 0.04}
P3 = (0.1, 0.2, 0.3, 0.4)


def _p3(p: float) -> dict:
    return {"3": p, "4": round(1 - 2 * p, 12), "5": p} if p > 0 else {"4": 1.0}


#: row -> (method, exclusion, coordination, model)
ROWS: dict[str, tuple[str, float, dict, str]] = {
    "z4-pi/3 full": ("full", math.pi / 3, {"4": 1.0}, "auto"),
    "z4-pi/3 full-z": ("full-z", math.pi / 3, {"4": 1.0}, "auto"),
    "mix-0.86 full-z": ("full-z", 0.86, MIX, "auto"),
    "mix-0.86 prototype": ("prototype", 0.86, MIX, "auto"),
    "p3-0.0": ("full-z", 0.86, _p3(0.0), "auto"),
    **{f"p3-{p}": ("full-z", 0.86, _p3(p), "auto") for p in P3},
    "mix-0.86 reflect": ("full-z", 0.86, MIX, "reflect"),
    # is a 1-D / reflect difference the mix's or the density estimate's? the same test without a mix
    "p3-0.0 reflect": ("full-z", 0.86, _p3(0.0), "reflect"),
    "z4-pi/3 full reflect": ("full", math.pi / 3, {"4": 1.0}, "reflect"),
}


def _summary(pf: np.ndarray, floor: float, n_eff: float) -> dict:
    tail = fit_tail(CENTRES, pf, n_eff)
    return {"pf": pf.tolist(), "noise floor": floor, "P_f(f<0.1)": float(pf[:2].sum() * (EDGES[1] - EDGES[0])),
            "P_f(0.05) hist [0, 0.1)": float(pf[:2].mean()), "peak f": float(CENTRES[int(np.argmax(pf))]),
            "tail rate": float(tail.get("kappa", np.nan)), "tail rate err": float(tail.get("kappa_err", np.nan))}


def run(row: str, grains: int, seed: int, k: int = 32) -> dict:
    method, exclusion, coord, model = ROWS[row]
    t0 = time.perf_counter()
    if method == "prototype":
        from edwards_full.mix import MixConfig, _laws, solve_mix
        from edwards_full.zfabric import Coordination, ZFabric

        res = solve_mix(ZFabric(exclusion=exclusion), Coordination(coord), MixConfig(n_grains=grains, k=k), seed=seed)
        pf, even, odd = _laws(res.pooled.hist)
        out = _summary(pf, l1_distance(even, odd, EDGES) / math.sqrt(2), 1e6)
        out.update(converged=res.converged, iterations=len(res.history["residual"]), message=res.message,
                   mean_force_ratio={str(z): v for z, v in res.mean_force_ratio().items()},
                   ess={str(z): float(res.pooled.ess[i]) for i, z in enumerate(res.zs)},
                   pf_z={str(z): res.pf(z).tolist() for z in res.zs})
    else:
        scene = Scene(fabric=Fabric(kind="isotropic", exclusion=exclusion), coordination=coord)
        cfg = SolverConfig(method=method, n_grains=grains, k=k, model=model)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            sol = solve(scene, cfg, seed=seed)
        pf, even, odd = _pf_and_halves(sol.sample, EDGES)
        F, _, w = sol.sample.thin(8, np.random.default_rng(seed)).contacts()
        out = _summary(pf, l1_distance(even, odd, EDGES) / math.sqrt(2), float(w.sum() ** 2 / np.sum(w * w)))
        out["bandwidth"] = [float(b) for b in sol.result.state.density.bandwidth]
        out.update(converged=sol.converged, iterations=len(sol.result.history["residual"]),
                   message=sol.result.message, warnings=sorted({type(c.message).__name__ for c in caught}))
        if method == "full-z":
            s = sol.sample
            out["mean_force_ratio"] = {str(z): v for z, v in s.mean_force_by_z().items()}
            out["ess"] = {str(z): v for z, v in s.ess_by_z().items()}
            hist = s.force_halves_by_z(EDGES.size - 1, 1.0 / (EDGES[1] - EDGES[0])).sum(axis=1)
            out["pf_z"] = {str(z): (h[:-1] / (h.sum() * np.diff(EDGES))).tolist() for z, h in zip(s.zs, hist)}
            out["slice_acceptance"] = {str(z): v for z, v in sol.solver.slice_acceptance.items()}
        else:
            out["ess"] = {"4": float(sol.result.history["ess"][-1])}
    out.update(row=row, seed=seed, grains=grains, k=k, seconds=time.perf_counter() - t0,
               method=method, exclusion=exclusion, coordination=coord, model=model)
    return out


def measured_by_z(contacts) -> dict[str, np.ndarray]:
    """A packing's f = F/<F> over all contacts and over the contacts of z-grains (z = 3..6).

    ``contacts``: an object with ``force`` and ``coordination()`` (the z of both grains of every
    contact), as ``edwards_full.contacts.Contacts`` (branch ``packings``).  A contact counts once per
    z-grain it touches (the theory's P_f is over the contacts of grains); f in units of the mean over
    all contacts, as the solutions' P_f_z.
    """
    F = np.asarray(contacts.force, float)
    zi, zj = contacts.coordination()
    f = F / F.mean()
    out = {"all": f}
    for z in range(3, 7):
        out[str(z)] = np.concatenate([f[zi == z], f[zj == z]])
    return out


def _against(f_measured: np.ndarray, pf_model: np.ndarray) -> dict:
    """L1 (histogram on the residual grid), KS (against the model's CDF on that grid), P(f < 0.1) and the
    tail rate of the measured forces (count-weighted log-linear fit over 1.5 < f < 4, as the model's)."""
    h, _ = np.histogram(f_measured, bins=EDGES)
    dens = h / (f_measured.size * np.diff(EDGES))
    cdf_model = np.concatenate([[0.0], np.cumsum(pf_model * np.diff(EDGES))])
    fs = np.sort(f_measured[f_measured < EDGES[-1]])
    ecdf = np.arange(1, fs.size + 1) / f_measured.size
    ks = float(np.max(np.abs(ecdf - np.interp(fs, EDGES, cdf_model)))) if fs.size else float("nan")
    tail = fit_tail(CENTRES, dens, float(f_measured.size))
    return {"L1": l1_distance(dens, pf_model, EDGES), "KS": ks, "n": int(f_measured.size),
            "measured P_f(f<0.1)": float(np.mean(f_measured < 0.1)),
            "measured tail rate": float(tail.get("kappa", np.nan)), "measured mean f": float(f_measured.mean())}


def empirical_rows(contacts, grains: int, seeds, exclusion: float = 0.86) -> list[dict]:
    """The theory against a packing: {z = 4 only, the packing's P(z)} x {uniform angles at pi/3, at the
    packing's exclusion, the packing's own grains (the empirical fabric)}, method full-z.

    Each row: the solution's P_f (all contacts) and P_f_z against the packing's (:func:`measured_by_z`):
    L1, KS, P_f(f < 0.1), tail rate, mean force per z (``contacts``: :class:`edwards_full.contacts.Contacts`,
    e.g. data/packings/p1e-3.nc; results in data/coordination_mix.md).
    """
    from edwards_full.zfabric import EmpiricalZFabric, register_empirical_fabric

    bank = EmpiricalZFabric.from_contacts(contacts, rotate=True, name="packing")
    register_empirical_fabric(bank)
    pz = {str(z): p for z, p in bank.coordination().probabilities.items()}
    measured = measured_by_z(contacts)
    rows = []
    for cname, coord in (("z4 only", {"4": 1.0}), ("packing P(z)", pz)):
        for fname, fabric in (("uniform pi/3", Fabric(kind="isotropic")),
                              (f"uniform {exclusion:.3g}", Fabric(kind="isotropic", exclusion=exclusion)),
                              ("empirical", Fabric(kind="packing"))):
            try:
                scene = Scene(fabric=fabric, coordination=coord)
            except Exception as err:  # e.g. z = 6 at pi/3: say so in the row
                rows.append({"coordination": cname, "fabric": fname, "refused": str(err)})
                continue
            for seed in seeds:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    sol = solve(scene, SolverConfig(method="full-z", n_grains=grains), seed=seed)
                pf, _, _ = _pf_and_halves(sol.sample, EDGES)
                s = sol.sample
                hist = s.force_halves_by_z(EDGES.size - 1, 1.0 / (EDGES[1] - EDGES[0])).sum(axis=1)
                row = {"coordination": cname, "fabric": fname, "seed": seed, "grains": grains,
                       "all": {**_against(measured["all"], pf), **_summary(pf, np.nan, 1e6)},
                       "mean_force_ratio": {str(z): v for z, v in s.mean_force_by_z().items()},
                       "measured mean force ratio": {z: float(measured[z].mean()) for z in "3456" if measured[z].size}}
                for z, h in zip(s.zs, hist):
                    if measured[str(z)].size:
                        row[f"z{z}"] = _against(measured[str(z)], h[:-1] / (h.sum() * np.diff(EDGES)))
                rows.append(row)
    return rows


# -- tables ------------------------------------------------------------------------------------------------
def _ms(values) -> str:
    v = np.asarray([x for x in values if x is not None and np.isfinite(x)], float)
    if v.size == 0:
        return ""
    return f"{v.mean():.4f} ± {v.std(ddof=1):.4f}" if v.size > 1 else f"{v[0]:.4f}"


def _pair_l1(ra: list[dict], rb: list[dict]) -> list[float]:
    by_seed = {r["seed"]: r for r in rb}
    return [l1_distance(np.array(a["pf"]), np.array(by_seed[a["seed"]]["pf"]), EDGES) for a in ra if a["seed"] in by_seed]


def _spread_l1(rs: list[dict]) -> list[float]:
    return [l1_distance(np.array(a["pf"]), np.array(b["pf"]), EDGES) for i, a in enumerate(rs) for b in rs[i + 1:]]


def report(runs: list[dict]) -> str:
    rows: dict[tuple[str, int], list[dict]] = {}
    for r in runs:
        rows.setdefault((r["row"], r["grains"]), []).append(r)
    out = ["| row | grains | seeds | P_f(f<0.1) | P_f(0.05) | tail rate | <F>_3/<F> | <F>_4/<F> | <F>_5/<F> | "
           "<F>_6/<F> | iterations | s / solve |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for (row, grains), rs in rows.items():
        mf = {z: _ms([r.get("mean_force_ratio", {}).get(z, np.nan) for r in rs]) for z in "3456"}
        out.append(f"| {row} | {grains} | {','.join(str(r['seed']) for r in rs)} | "
                   f"{_ms([r['P_f(f<0.1)'] for r in rs])} | {_ms([r['P_f(0.05) hist [0, 0.1)'] for r in rs])} | "
                   f"{_ms([r['tail rate'] for r in rs])} | {mf['3']} | {mf['4']} | {mf['5']} | {mf['6']} | "
                   f"{_ms([r['iterations'] for r in rs])} | {_ms([r['seconds'] for r in rs])} |")
    out += ["", "| comparison | grains | L1 at equal seeds | seed-to-seed L1 (first) | seed-to-seed L1 (second) |",
            "|---|---|---|---|---|"]
    for a, b in (("z4-pi/3 full", "z4-pi/3 full-z"), ("mix-0.86 full-z", "mix-0.86 prototype"),
                 ("mix-0.86 full-z", "mix-0.86 reflect"), ("p3-0.0", "p3-0.0 reflect"),
                 ("z4-pi/3 full", "z4-pi/3 full reflect")):
        for grains in sorted({g for (r, g) in rows if r == a}):
            if (b, grains) not in rows:
                continue
            ra, rb = rows[(a, grains)], rows[(b, grains)]
            fmt = lambda v: ", ".join(f"{x:.4f}" for x in v)  # noqa: E731
            out.append(f"| {a} vs {b} | {grains} | {fmt(_pair_l1(ra, rb))} | {fmt(_spread_l1(ra))} | "
                       f"{fmt(_spread_l1(rb))} |")
    return "\n".join(out) + "\n"


def figure(runs: list[dict], out_dir: Path) -> list[Path]:
    from edwards_full.plots import new_figure, save_figure

    out_dir.mkdir(parents=True, exist_ok=True)
    grains = max(r["grains"] for r in runs)
    fig = new_figure(figsize=(10, 4))
    ax1, ax2 = fig.subplots(1, 2)
    ps = [0.0, *P3]
    ratios = {z: [] for z in "345"}
    for p in ps:
        rs = [r for r in runs if r["row"] == f"p3-{p}" and r["grains"] == grains]
        if not rs:
            continue
        pf = np.mean([r["pf"] for r in rs], axis=0)
        ax1.plot(CENTRES, pf, label=f"P(3) = P(5) = {p}")
        for z in ratios:
            v = [r["mean_force_ratio"].get(z, np.nan) for r in rs]
            ratios[z].append((p, float(np.mean(v)), float(np.std(v, ddof=1)) if len(v) > 1 else 0.0))
    ax1.set(xlim=(0, 4), xlabel="f = F / <F>", ylabel="P_f", title=f"{{3: p, 4: 1 - 2p, 5: p}} at 0.86 rad, {grains} grains")
    ax1.legend(fontsize=8)
    for z, vals in ratios.items():
        if vals:
            p, m, s = np.array(vals).T
            ax2.errorbar(p, m, yerr=s, marker="o", label=f"z = {z}")
    ax2.axhline(1.0, color="0.6", lw=0.8)
    ax2.set(xlabel="P(3) = P(5)", ylabel="<F>_z / <F>", title="mean force per z (seed spread)")
    ax2.legend(fontsize=8)
    path = out_dir / "p3_sweep.png"
    save_figure(fig, path)
    return [path]


def timing(grains: int, steps: int = 3, seed: int = 0) -> dict:
    """Seconds per map step (k = 32) of `full` on four contacts (z4-pi/3) and of `full-z` on the mix
    (mix-0.86), interleaved A B A B ... in one process after one warm-up step each (a shared machine's
    load moves both alike), and their ratio."""
    from edwards_full.solver import solver_class

    rng = np.random.default_rng(seed)
    solvers = {}
    for row in ("z4-pi/3 full", "mix-0.86 full-z"):
        method, exclusion, coord, _ = ROWS[row]
        scene = Scene(fabric=Fabric(kind="isotropic", exclusion=exclusion), coordination=coord)
        cfg = SolverConfig(method=method, n_grains=grains)
        solver = solver_class(method).build(scene, cfg, rng)
        state, _, _ = solver.step(solver.initial_state("exponential", rng), rng)  # warm-up
        solvers[row] = [solver, state]
    times: dict[str, list[float]] = {row: [] for row in solvers}
    for _ in range(steps):
        for row, entry in solvers.items():
            t0 = time.perf_counter()
            entry[1], _, _ = entry[0].step(entry[1], rng)
            times[row].append(time.perf_counter() - t0)
    med = {row: float(np.median(v)) for row, v in times.items()}
    return {"grains": grains, "steps": steps, "seconds_per_step": times, "median": med,
            "ratio mix/z4": med["mix-0.86 full-z"] / med["z4-pi/3 full"]}


def cpu_ab(grains: int, steps: int = 3, seed: int = 0) -> dict:
    """CPU and wall seconds per map step of `full-z` on the mix (mix-0.86) on its compiled path and on its
    numpy path, and of `full` at four contacts (z4-pi/3, compiled), interleaved in one process after two
    warm-up steps each (the compiled switch, ``_kernels.ENABLED``, set before each step)."""
    import os

    from edwards_full import _kernels
    from edwards_full.solver import solver_class

    rng = np.random.default_rng(seed)
    rows = {"full-z mix compiled": ("mix-0.86 full-z", True), "full-z mix numpy": ("mix-0.86 full-z", False),
            "full z4 compiled": ("z4-pi/3 full", True)}
    before = _kernels.ENABLED
    solvers, states = {}, {}
    try:
        for name, (row, enabled) in rows.items():
            method, exclusion, coord, _ = ROWS[row]
            scene = Scene(fabric=Fabric(kind="isotropic", exclusion=exclusion), coordination=coord)
            _kernels.ENABLED = enabled
            solvers[name] = solver_class(method).build(scene, SolverConfig(method=method, n_grains=grains), rng)
            st = solvers[name].initial_state("exponential", rng)
            for _ in range(2):
                st, _, _ = solvers[name].step(st, rng)
            states[name] = st
        times = {name: [] for name in rows}
        for _ in range(steps):
            for name, (_, enabled) in rows.items():
                _kernels.ENABLED = enabled
                t0, c0 = time.perf_counter(), time.process_time()
                states[name], _, _ = solvers[name].step(states[name], rng)
                times[name].append((time.perf_counter() - t0, time.process_time() - c0))
    finally:
        _kernels.ENABLED = before
    med = {name: {"wall": float(np.median([w for w, _ in v])), "cpu": float(np.median([c for _, c in v]))}
           for name, v in times.items()}
    return {"grains": grains, "steps": steps, "load": list(os.getloadavg()), "seconds": times, "median": med,
            "cpu ratio mix/z4": med["full-z mix compiled"]["cpu"] / med["full z4 compiled"]["cpu"],
            "cpu ratio numpy/compiled": med["full-z mix numpy"]["cpu"] / med["full-z mix compiled"]["cpu"]}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grains", type=int, default=50_000)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--rows", nargs="+", default=list(ROWS), choices=list(ROWS))
    ap.add_argument("--out", default="data/coordination_mix.json")
    ap.add_argument("--report", help="write the tables of this JSON to data/coordination_mix.md (stdout)")
    ap.add_argument("--figure", help="the P(3) sweep figure of this JSON")
    ap.add_argument("--empirical", help="a packings' contact file (edwards_full.contacts.read): the theory against "
                    "it (empirical_rows at --grains, --seeds), written to --out")
    ap.add_argument("--timing", action="store_true", help="seconds per step, full (z = 4) and full-z (the mix), "
                    "interleaved, at --grains; written to --out")
    ap.add_argument("--cpu-ab", action="store_true", help="CPU and wall seconds per step: full-z compiled, full-z "
                    "numpy, full at z = 4, interleaved, at --grains; written to --out")
    args = ap.parse_args(argv)
    if args.cpu_ab:
        res = cpu_ab(args.grains)
        Path(args.out).write_text(json.dumps(res, indent=1))
        print(res["median"], res["cpu ratio mix/z4"], res["load"])
        return
    if args.report:
        print(report(json.loads(Path(args.report).read_text())["runs"]))
        return
    if args.figure:
        print(figure(json.loads(Path(args.figure).read_text())["runs"], Path("data/figures_coordination_mix")))
        return
    if args.empirical:
        from edwards_full import contacts as contacts_io

        c = contacts_io.read(args.empirical)
        rows = empirical_rows(c, args.grains, args.seeds)
        Path(args.out).write_text(json.dumps({"contacts": args.empirical, "n_contacts": int(c.n),
                                              "n_packings": int(c.n_packings),
                                              "P(z)": c.coordination_distribution(8).tolist(), "rows": rows}))
        for r in rows:
            print(r.get("coordination"), "|", r.get("fabric"), "|", r.get("refused") or
                  {k: round(v, 4) for k, v in r["all"].items() if k in ("L1", "KS", "P_f(f<0.1)", "tail rate",
                                                                       "measured P_f(f<0.1)", "measured tail rate")})
        return
    if args.timing:
        res = timing(args.grains)
        Path(args.out).write_text(json.dumps(res, indent=1))
        print(res)
        return
    out = Path(args.out)
    done = json.loads(out.read_text()) if out.exists() else {"runs": []}
    have = {(r["row"], r["seed"], r["grains"]) for r in done["runs"]}
    for row in args.rows:
        for seed in args.seeds:
            if (row, seed, args.grains) in have:
                continue
            r = run(row, args.grains, seed)
            done["runs"].append(r)
            out.write_text(json.dumps(done))
            print(f"{row} seed {seed}: P_f(f<0.1) {r['P_f(f<0.1)']:.4f}, tail {r['tail rate']:.3f}, "
                  f"<F>_z {r.get('mean_force_ratio')}, {r['iterations']} it, {r['seconds']:.0f} s", flush=True)


if __name__ == "__main__":
    main()
