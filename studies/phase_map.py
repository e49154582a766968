"""Phase map: where the full solver and the MSTE converge and reach their stress target, over the stress
ratio <w_x>/<w_y> (1 -> 2) and the fabric anisotropy epsilon (0 -> 0.9), and how far apart they are.

One sweep (:mod:`edwards_full.sweep`): ``stress.ratio`` x ``fabric.epsilon`` x ``method`` on the fabric
1 + epsilon cos 2 theta (not quartered; epsilon = 0 is the isotropic, unquartered fabric), 50 000
grains, sweep seed 0.  Parts (each writes its own rows of ``data/phase_map.json``)::

    python -m studies.phase_map map --workers 2          # the map (cold), figure and table
    python -m studies.phase_map warm                     # a corner cold and warm-started: what it saves
    python -m studies.phase_map seeds                    # the seed spread at a few points (2 seeds)
    python -m studies.phase_map throughput               # points/minute in process against 2 workers
    python -m studies.phase_map report                   # data/phase_map.md from data/phase_map.json

The map's figure: ``data/figures_phase_map/phase_map.png`` (status per method, annotated with the
<w_x>/<w_y> reached, and the L1 distance of P_f between the methods); the points' own files stay in
the work directory (``--work``), the combined sweeps (small) are copied to ``data/``.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from pathlib import Path

import numpy as np
import xarray as xr

from edwards_full.schema import GRIDS
from edwards_full.sweep import collect, parse_spec, points_dir, prepare, run_sweep

DATA = Path(__file__).resolve().parents[1] / "data"
RATIOS = [1.0, 1.2, 1.4, 1.6, 1.8, 2.0]
EPSILONS = [0.0, 0.18, 0.36, 0.54, 0.72, 0.9]
METHODS = ["full", "msa-1"]
#: the iteration cap of the map: the paper's scene converges in about 20 iterations at 50 000 grains;
#: a point that has not by 40 is marked not-converged (the default cap, 80, doubles the cost of those)
MAX_ITER = 40
#: the warm part: the same sweep cold and warm (same point seeds), a corner of the map where the full
#: solver reaches its targets (a warm start needs a converged predecessor: at epsilon = 0.9 ratio 1 is missed)
WARM = dict(ratios=[1.0, 1.2, 1.4], epsilons=[0.36])
#: points of the seed-spread part (ratio, epsilon)
SEED_POINTS = [(1.0, 0.0), (1.4, 0.9)]
#: the throughput part: four points of the map, both methods (8 points: 4 a worker on 2 workers)
THROUGHPUT = dict(ratios=[1.0, 1.2], epsilons=[0.0, 0.36])


def spec(grains: int, ratios=RATIOS, epsilons=EPSILONS, methods=METHODS, seed: int = 0, **more) -> dict:
    return {"description": "phase map: stress ratio x fabric anisotropy x method (studies/phase_map.py)",
            "scene": {"fabric": {"kind": "anisotropic", "quartered": False}},
            "config": {"n_grains": grains, "max_iter": MAX_ITER}, "seed": seed,
            "axes": {"stress.ratio": list(ratios), "fabric.epsilon": list(epsilons), **more,
                     "method": list(methods)}}


def l1_pf(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """L1 distance of P_f over the solution grid (f on [0, 8], bins of 0.04), along the last axis."""
    return np.sum(np.abs(a - b) * np.diff(GRIDS["f_edges"]), axis=-1)


def _reached(ds: xr.Dataset) -> np.ndarray:
    """Converged, and no runaway force tail (the MSTE meets a ratio through one: ForceTailWarning)."""
    tail = np.vectorize(lambda w: "ForceTailWarning" in str(w))(ds.warnings.values)
    return (ds.status.values == "converged") & ~tail


def summarise_map(ds: xr.Dataset) -> dict:
    full, msa = ds.sel({"method": "full"}), ds.sel({"method": "msa-1"})
    l1 = l1_pf(full.P_f.values, msa.P_f.values)
    rows = []
    for i, r in enumerate(ds.stress_ratio.values):
        for j, e in enumerate(ds.fabric_epsilon.values):
            row = {"ratio": float(r), "epsilon": float(e), "L1_full_msa": float(l1[i, j])}
            for m, d in (("full", full), ("msa-1", msa)):
                row[m] = {"status": str(d.status.values[i, j]), "load_ratio": float(d.load_ratio.values[i, j]),
                          "iterations": int(d.iterations.values[i, j]), "warnings": str(d.warnings.values[i, j]),
                          "wall_time": float(d.wall_time.values[i, j]),
                          "P_f0": float(d.P_f.values[i, j, 0]), "lambda_y": float(d.lambda_y.values[i, j])}
            rows.append(row)
    counts = {m: {s: int(n) for s, n in zip(*np.unique(ds.sel({"method": m}).status.values.astype(str),
                                                          return_counts=True))} for m in METHODS}
    return {"rows": rows, "status_counts": counts,
            "reached_without_runaway_tail": {m: int(_reached(ds.sel({"method": m})).sum()) for m in METHODS},
            "n_points": int(ds.attrs["n_points"])}


def plot_map(ds: xr.Dataset, path: Path) -> None:
    from matplotlib.colors import BoundaryNorm, ListedColormap

    from edwards_full.plots import new_figure, save_figure

    # 5: converged on target, but through a runaway force tail (a success only by the stress test)
    codes = {"converged": 0, "stress-target-missed": 1, "not-converged": 2, "failed": 3, "pending": 4}
    cmap = ListedColormap(["#4daf4a", "#ff7f00", "#e41a1c", "#000000", "#dddddd", "#a6d96a"])
    norm = BoundaryNorm(np.arange(-0.5, 6.5), cmap.N)
    eps, rat = ds.fabric_epsilon.values, ds.stress_ratio.values
    fig = new_figure((13.5, 4.4))
    axes = fig.subplots(1, 3)
    for ax, m in zip(axes[:2], METHODS):
        d = ds.sel({"method": m})
        c = np.vectorize(lambda s: codes.get(s, 3))(d.status.values.astype(str)).astype(float)
        tails = np.vectorize(lambda w: "ForceTailWarning" in str(w))(d.warnings.values)
        c[(c == 0) & tails] = 5
        ax.imshow(c, cmap=cmap, norm=norm, origin="lower", aspect="auto")
        for (i, j), v in np.ndenumerate(d.load_ratio.values):
            if not np.isfinite(v):
                continue
            tail = "ForceTailWarning" in str(d.warnings.values[i, j])
            ax.text(j, i, f"{v:.2f}" + ("\n(tail)" if tail else ""), ha="center", va="center", fontsize=6.5,
                    color="black" if c[i, j] == 5 else "white")
        ax.set_title(f"{m}: status, <w_x>/<w_y> reached", fontsize=9)
        pending = (d.status.values == "pending").sum()
        if pending:
            ax.set_title(f"{m}: status, <w_x>/<w_y> reached ({pending} points pending)", fontsize=9)
    l1 = l1_pf(ds.sel({"method": "full"}).P_f.values, ds.sel({"method": "msa-1"}).P_f.values)
    im = axes[2].imshow(l1, origin="lower", aspect="auto", cmap="magma_r")
    for (i, j), v in np.ndenumerate(l1):
        if np.isfinite(v):
            dark = v > np.nanmin(l1) + 0.55 * (np.nanmax(l1) - np.nanmin(l1))  # magma_r is dark at the top
            axes[2].text(j, i, f"{v:.3f}", ha="center", va="center", fontsize=6.5, color="white" if dark else "black")
    fig.colorbar(im, ax=axes[2], label="L1(P_f full, P_f msa-1)")
    axes[2].set_title("L1 distance of P_f, full against MSTE", fontsize=9)
    for ax in axes:
        ax.set_xticks(range(len(eps)), [f"{e:g}" for e in eps], fontsize=7)
        ax.set_yticks(range(len(rat)), [f"{r:g}" for r in rat], fontsize=7)
        ax.set_xlabel("fabric anisotropy epsilon")
        ax.set_ylabel("target <w_x>/<w_y>")
    fig.suptitle(f"{int(ds.attrs['n_points'])} points, {json.loads(ds.attrs['spec'])['config']['n_grains']} grains:"
                 " green converged and on target, light green on target through a runaway force tail "
                 "(ForceTailWarning), orange stress target missed, red not converged in "
                 f"{MAX_ITER} iterations", fontsize=8)
    save_figure(fig, path)


def report(got: dict) -> str:
    """data/phase_map.md: the map as tables (status and <w_x>/<w_y> reached per method, the L1), then the
    warm, seed and throughput parts where they were run."""
    out = ["# Phase map (studies/phase_map.py)", ""]
    for key in sorted(k for k in got if k.startswith("map")):
        m = got[key]
        out += [f"# {key}: the map ({m.get('grains', 50000):,} grains"
                + (f", {m['points_done']} of {m['n_points']} points solved)" if "points_done" in m else ")"), ""]
        rows = m["rows"]
        eps = sorted({r["epsilon"] for r in rows})
        rat = sorted({r["ratio"] for r in rows})
        cell = {(r["ratio"], r["epsilon"]): r for r in rows}
        short = {"converged": "ok", "stress-target-missed": "MISS", "not-converged": "nc", "failed": "FAIL"}
        out += [f"`{m['command']}` ({m['where']}).  Fabric "
                f"1 + ε cos 2θ, not quartered; {m.get('grains', 50000):,} grains; at most {MAX_ITER} iterations.  A cell: status (ok: "
                "converged on target; MISS: stress target missed, StressTargetWarning; nc: not converged), "
                "the <w_x>/<w_y> reached, and `T` where the force tail ran away (ForceTailWarning: the top "
                "0.1 % of contacts carry more than 3 % of the force).", ""]
        for meth in METHODS:
            out += [f"## {meth}: status, <w_x>/<w_y> reached", "",
                    "| ratio \\ ε | " + " | ".join(f"{e:g}" for e in eps) + " |",
                    "|---|" + "---|" * len(eps)]
            for r in rat:
                cells = []
                for e in eps:
                    c = cell[(r, e)][meth]
                    t = " T" if "ForceTailWarning" in c["warnings"] else ""
                    cells.append("-" if c["status"] == "pending" else
                                 f"{short.get(c['status'], c['status'])} {c['load_ratio']:.3f}{t}")
                out.append(f"| {r:g} | " + " | ".join(cells) + " |")
            out.append("")
        out += ["## L1(P_f full, P_f msa-1)", "", "| ratio \\ ε | " + " | ".join(f"{e:g}" for e in eps) + " |",
                "|---|" + "---|" * len(eps)]
        for r in rat:
            out.append(f"| {r:g} | " + " | ".join(f"{cell[(r, e)]['L1_full_msa']:.4f}".replace("nan", "-")
                                                   for e in eps) + " |")
        out += ["", f"Status counts: {json.dumps(m['status_counts'])}; converged without a runaway tail: "
                f"{json.dumps(m['reached_without_runaway_tail'])}.", ""]
    for key in sorted(k for k in got if k.startswith("warm")):
        w = got[key]
        out += [f"## Warm against cold ({w.get('grains', 50000):,} grains; spec {json.dumps(w.get('spec'))})", "", f"`{w['command']}` ({w['where']}): {w['n_warm_points']} points started "
                f"warm; median over them: iterations {w['iterations_cold_median']:.0f} cold, "
                f"{w['iterations_saved_median']:+.0f} saved; wall time {w['wall_time_cold_median_s']:.1f} s cold, "
                f"{w['wall_time_saved_median_s']:+.1f} s saved (median fraction "
                f"{w['wall_time_saved_fraction_median']:.2f}; wall time on a shared machine); CPU time "
                f"{w.get('cpu_time_cold_median_s', float('nan')):.2f} s cold, "
                f"{w.get('cpu_time_saved_median_s', float('nan')):+.2f} s saved.  L1 of P_f warm against cold (same point seeds, "
                f"both converged, {w['n_both_converged']} points): median full "
                f"{w['L1_warm_cold_median_full']:.4f}, msa-1 {w['L1_warm_cold_median_msa']:.4f}; statuses changed: "
                f"{w['status_changed']}.", ""]
    for key in sorted(k for k in got if k.startswith("seeds")):
        sd = got[key]
        out += [f"## Seed spread ({sd.get('grains', 50000):,} grains)", "", f"`{sd['command']}`: two more seeds at each point; L1 of P_f seed to seed, "
                "and of the map's point to each.", "", "| ratio | ε | method | status | L1 seed to seed | "
                "L1 map to seeds |", "|---|---|---|---|---|---|"]
        for r in sd["rows"]:
            out.append(f"| {r['ratio']:g} | {r['epsilon']:g} | {r['method']} | {', '.join(r['status'])} | "
                       f"{r['L1_seed_to_seed']:.4f} | {', '.join(f'{x:.4f}' for x in r.get('L1_map_to_seeds', []))} |")
        out.append("")
    tp = got.get("throughput")
    if tp:
        a, b = tp["in_process"], tp["workers_2"]
        out += ["## Throughput (one run each, 2-core machine)", "",
                f"`{tp['command']}`: {a['points']} points ({json.dumps(tp.get('spec', dict(ratios=[1], epsilons=[0])))}, "
                "both methods): in process "
                f"{a['points_per_minute']:.2f} points/min ({a['seconds']:.0f} s), 2 workers "
                f"{b['points_per_minute']:.2f} points/min ({b['seconds']:.0f} s): ratio "
                f"{tp['ratio_workers_to_in_process']:.2f}.  Peak memory: in process {a['peak_memory_MiB_max']:.0f} "
                f"MiB, per worker {b['peak_memory_MiB_max']:.0f} MiB (largest; median {b['peak_memory_MiB_median']:.0f}). "
                f"Numbers identical: {tp['identical_numbers']}.  CPU seconds (every thread of the processes that "
                f"ran the points): in process {a.get('cpu_seconds', float('nan')):.1f}, workers "
                f"{b.get('cpu_seconds', float('nan')):.1f} (the same points and iterations cost more CPU on two "
                "workers at once: two solves of a 1.6 GB working set share the two cores' caches and memory "
                "bandwidth).  Load average (1 min) before and after: in process "
                f"{', '.join(f'{x:.1f}' for x in a.get('load_average', []))}, 2 workers "
                f"{', '.join(f'{x:.1f}' for x in b.get('load_average', []))} (a load above 2: other jobs shared the "
                "two cores, and the wall times measure the share each process got).", ""]
    return "\n".join(out)


def _update(out: Path, key: str, value) -> None:
    got = json.loads(out.read_text()) if out.exists() else {}
    got[key] = value
    out.write_text(json.dumps(got, indent=1, sort_keys=True) + "\n")


def _run(spec_dict: dict, work: Path, name: str, **kw) -> tuple[xr.Dataset, float]:
    work.mkdir(parents=True, exist_ok=True)
    sp = parse_spec(spec_dict)
    t0 = time.perf_counter()
    ds = run_sweep(sp, work / f"{name}.nc", resume=(work / f"{name}.points").exists(), **kw)
    return ds, time.perf_counter() - t0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("part", choices=["map", "map-so-far", "warm", "seeds", "throughput", "report"])
    p.add_argument("--grains", type=int, default=50_000)
    p.add_argument("--workers", type=int, default=None)
    p.add_argument("--work", default="/tmp/phase_map", help="where the sweeps' point files go")
    p.add_argument("--out", default=str(DATA / "phase_map.json"))
    p.add_argument("--figures", default=str(DATA / "figures_phase_map"))
    p.add_argument("--quiet", action="store_true")
    p.add_argument("--whole", action="store_true", help="warm: the whole map (its cold points: the map part's)")
    a = p.parse_args(argv)
    work, out = Path(a.work), Path(a.out)
    kw = dict(workers=a.workers, progress=not a.quiet)
    where = f"{a.workers} dask workers" if a.workers else "in process"
    if a.part == "map":
        ds, secs = _run(spec(a.grains), work, "map", **kw)
        shutil.copy(work / "map.nc", DATA / "phase_map.nc")
        plot_map(ds, Path(a.figures) / "phase_map.png")
        _update(out, "map", {**summarise_map(ds), "seconds": secs, "where": where, "grains": a.grains,
                             "cpu_seconds": float(np.nansum(ds.cpu_time.values)),
                             "peak_memory_MiB_max": float(np.nanmax(ds.peak_memory.values)),
                             "command": f"python -m studies.phase_map map --grains {a.grains}"
                                        + (f" --workers {a.workers}" if a.workers else "")})
    elif a.part == "map-so-far":  # the points finished so far (the map's sweep still running or stopped)
        sp = parse_spec(spec(a.grains))
        ds = collect(sp, work / "map.nc")
        ds.to_netcdf(DATA / "phase_map.nc")
        plot_map(ds, Path(a.figures) / "phase_map.png")
        done = int(np.sum(ds.status.values != "pending"))
        _update(out, "map", {**summarise_map(ds), "points_done": done, "where": where, "grains": a.grains,
                             "seconds": float(np.nansum(ds.wall_time.values)) / (a.workers or 1),
                             "command": f"python -m studies.phase_map map --grains {a.grains} --workers 2 "
                                        f"(stopped after {done} points; --resume by running it again)"})
    elif a.part == "warm":
        # --whole: the whole map warm-started, against the map's own cold points (same spec, same point seeds)
        sd = spec(a.grains) if a.whole else spec(a.grains, **WARM)
        cold_name = "map" if a.whole else "warm_cold"
        cold, secs_cold = _run(sd, work, cold_name, **kw)
        # the chains' first points are cold solves with the same seeds in both sweeps, the same bits
        # (tests/test_sweep.py): copied, not solved again
        sp = parse_spec(sd)
        pdir = prepare(sp, work / "warm.nc", warm=True)
        for pt in sp.points():
            if sp.predecessor(pt) is None and not (pdir / f"{pt.index}.nc").exists():
                shutil.copy(points_dir(work / f"{cold_name}.nc") / f"{pt.index}.nc", pdir / f"{pt.index}.nc")
        ds, secs = _run(sd, work, "warm", warm=True, **kw)
        shutil.copy(work / "warm.nc", DATA / "phase_map_warm.nc")
        if not a.whole:
            shutil.copy(work / "warm_cold.nc", DATA / "phase_map_warm_cold.nc")
        warm_pts = ds.start_index.values >= 0
        if not warm_pts.any():
            raise SystemExit("no point started warm (no predecessor converged)")
        both = warm_pts & (ds.status.values == "converged") & (cold.status.values == "converged")
        d_it = (cold.iterations.values - ds.iterations.values)[warm_pts]
        d_t = (cold.wall_time.values - ds.wall_time.values)[warm_pts]
        l1 = l1_pf(ds.P_f.values, cold.P_f.values)
        _update(out, "warm", {
            "n_warm_points": int(warm_pts.sum()), "n_both_converged": int(both.sum()),
            "iterations_saved_median": float(np.median(d_it)), "iterations_cold_median": float(
                np.median(cold.iterations.values[warm_pts])),
            "wall_time_saved_median_s": float(np.median(d_t)),
            "wall_time_cold_median_s": float(np.median(cold.wall_time.values[warm_pts])),
            "wall_time_saved_fraction_median": float(np.median(d_t / cold.wall_time.values[warm_pts])),
            "cpu_time_saved_median_s": float(np.median((cold.cpu_time.values - ds.cpu_time.values)[warm_pts])),
            "cpu_time_cold_median_s": float(np.median(cold.cpu_time.values[warm_pts])),
            "per_point": [{"point": int(i), "start": str(ds.start.values.ravel()[i]),
                           "iterations_cold": int(cold.iterations.values.ravel()[i]),
                           "iterations_warm": int(ds.iterations.values.ravel()[i]),
                           "wall_cold": float(cold.wall_time.values.ravel()[i]),
                           "wall_warm": float(ds.wall_time.values.ravel()[i]),
                           "cpu_cold": float(cold.cpu_time.values.ravel()[i]),
                           "cpu_warm": float(ds.cpu_time.values.ravel()[i]),
                           "status_cold": str(cold.status.values.ravel()[i]),
                           "status_warm": str(ds.status.values.ravel()[i]),
                           "L1_warm_cold": float(l1.ravel()[i])} for i in np.flatnonzero(warm_pts.ravel())],
            "L1_warm_cold_median_full": float(np.median(l1[..., 0][both[..., 0]])) if both[..., 0].any() else None,
            "L1_warm_cold_median_msa": float(np.median(l1[..., 1][both[..., 1]])) if both[..., 1].any() else None,
            "L1_warm_cold": {f"{r:g},{e:g},{m}": float(l1[i, j, k])
                             for i, r in enumerate(ds.stress_ratio.values) for j, e in enumerate(ds.fabric_epsilon.values)
                             for k, m in enumerate(METHODS) if both[i, j, k]},
            "status_changed": int(np.sum(ds.status.values != cold.status.values)),
            "seconds": secs, "seconds_cold": secs_cold, "where": where, "grains": a.grains,
            "spec": "the whole map" if a.whole else WARM,
            "command": f"python -m studies.phase_map warm --grains {a.grains}" + (" --whole" if a.whole else "")
                       + (f" --workers {a.workers}" if a.workers else "")})
    elif a.part == "seeds":
        cold = xr.open_dataset(work / "map.nc").load() if (work / "map.nc").exists() else None
        pts = {"points": [{"stress.ratio": r, "fabric.epsilon": e, "method": m, "seed": s}
                          for r, e in SEED_POINTS for m in METHODS for s in (1, 2)]}
        sd = spec(a.grains)
        sd.pop("axes")
        sd.update(pts, seed=1)
        ds, secs = _run(sd, work, "seeds", **kw)
        shutil.copy(work / "seeds.nc", DATA / "phase_map_seeds.nc")
        rows = []
        for n, (r, e) in enumerate(SEED_POINTS):
            for k, m in enumerate(METHODS):
                i0 = 4 * n + 2 * k
                pf = ds.P_f.values[i0:i0 + 2]
                row = {"ratio": r, "epsilon": e, "method": m, "status": [str(x) for x in ds.status.values[i0:i0 + 2]],
                       "L1_seed_to_seed": float(l1_pf(pf[0], pf[1]))}
                if cold is not None:
                    c = cold.sel({"stress_ratio": r, "fabric_epsilon": e, "method": m})
                    row["L1_map_to_seeds"] = [float(l1_pf(c.P_f.values, x)) for x in pf]
                rows.append(row)
        _update(out, "seeds", {"rows": rows, "seconds": secs, "where": where, "grains": a.grains,
                               "command": f"python -m studies.phase_map seeds --grains {a.grains}"
                                          + (f" --workers {a.workers}" if a.workers else "")})
    elif a.part == "report":
        (DATA / "phase_map.md").write_text(report(json.loads(out.read_text())))
    else:
        sd = spec(a.grains, **THROUGHPUT)
        res = {}
        for label, w in (("in_process", None), ("workers_2", 2)):
            shutil.rmtree(work / f"tp_{label}.points", ignore_errors=True)
            load0 = os.getloadavg()[0]
            ds, secs = _run(sd, work, f"tp_{label}", workers=w, progress=not a.quiet)
            res[label] = {"seconds": secs, "load_average": [load0, os.getloadavg()[0]], "points": int(ds.attrs["n_points"]),
                          "points_per_minute": 60.0 * int(ds.attrs["n_points"]) / secs,
                          "peak_memory_MiB_max": float(ds.peak_memory.values.max()),
                          "peak_memory_MiB_median": float(np.median(ds.peak_memory.values)),
                          "cpu_seconds": float(ds.cpu_time.values.sum()),
                          "statuses": [str(s) for s in ds.status.values.ravel()]}
        a0 = xr.open_dataset(work / "tp_in_process.nc").load()
        a1 = xr.open_dataset(work / "tp_workers_2.nc").load()
        same = all(a0[v].values.tobytes() == a1[v].values.tobytes() for v in a0.variables
                   if v not in ("wall_time", "cpu_time", "peak_memory") and a0[v].dtype.kind != "O")
        res["ratio_workers_to_in_process"] = res["workers_2"]["points_per_minute"] / res["in_process"]["points_per_minute"]
        res["identical_numbers"] = bool(same)
        res["command"] = f"python -m studies.phase_map throughput --grains {a.grains}"
        res["spec"] = THROUGHPUT
        _update(out, "throughput", res)
    sys.stderr.write(f"[phase_map] {a.part} done; {out}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
