"""Where the methods stop working: sweeps into the failure regimes, and what the solver says there.

    python -m studies.stability --out data/stability.nc --figures data/figures_stability [--quick]

Sweeps (each point one solve, its warnings and errors recorded by class):
too few grains; too small and too large bandwidths; k = 1; a deliberately
light-tailed proposal; no damping against damping; stress anisotropy
<w_x>/<w_y> from 1 to 4; fabric anisotropy epsilon from 0 to 0.8 (quartered,
phi = 0).  For the anisotropy sweeps both full and msa-1 run at two seeds, so
the MSA-full distance can be set against the seed-to-seed spread.

The points run as one sweep (:mod:`edwards_full.sweep`, a list; ``--workers``, ``--resume``, point
files under ``--work``, default ``OUT.work/``); a point the solver refuses (k = 1) is kept as a failure.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import xarray as xr

from edwards_full import SolverConfig
from edwards_full.fixedpoint import l1_distance

from . import sweeping
from .sweeping import EDGES


def l1(p, q) -> float:
    return l1_distance(p, q, EDGES)


#: every field a point sets (a list sweep's points all set the same fields): the defaults of the
#: settings and the paper's scene, which the sweeps below change one at a time
_DEFAULTS = {"method": "full", "k": 16, "bandwidth_factor": 1.0, "proposal": SolverConfig().proposal,
             "damping": 1.0, "stress_control": "auto", "stress.ratio": 1.0, "fabric.kind": "quartered",
             "fabric.epsilon": 0.0, "seed": 1}


def sweeps(quick: bool, grains: int | None = None) -> list[tuple[str, float, dict]]:
    """(sweep, value, the point's fields) of every point, in order (``grains``: the base population, by
    default 3000 quick, 20 000 otherwise)."""
    n = grains or (3000 if quick else 20_000)
    full = {**_DEFAULTS, "n_grains": n}
    msa = {**full, "method": "msa-1", "k": SolverConfig().k}  # the MSTE has no k: its default, unused
    pts = []
    for g in ([50, 300] if quick else [30, 100, 300, 1000]):
        pts.append(("grains", g, {**full, "n_grains": g}))
        pts.append(("grains", g, {**msa, "n_grains": g}))
    for bw in ([0.05, 10.0] if quick else [0.02, 0.1, 0.3, 1.0, 3.0, 10.0]):
        pts.append(("bandwidth", bw, {**full, "bandwidth_factor": bw}))
    pts.append(("k", 1, {**full, "k": 1}))
    pts.append(("k", 2, {**full, "k": 2}))
    pts.append(("proposal-light-tail", 1, {**full, "proposal": "light-tail"}))
    pts.append(("proposal-light-tail", 0, {**full, "proposal": "ray-gamma"}))
    for d in ([1.0, 0.5] if quick else [1.0, 0.7, 0.4]):
        pts.append(("damping", d, {**full, "damping": d}))
    for r in ([1.0, 2.0] if quick else [1.0, 1.25, 1.5, 2.0, 3.0, 4.0]):
        for seed in (1, 2):
            pts.append(("stress_ratio", r, {**full, "stress.ratio": r, "seed": seed}))
            pts.append(("stress_ratio", r, {**msa, "stress.ratio": r, "seed": seed}))
    for eps in ([0.0, 0.6] if quick else [0.0, 0.2, 0.4, 0.6, 0.8]):
        fab = {"fabric.kind": "quartered" if eps == 0 else "anisotropic", "fabric.epsilon": eps}
        for seed in (1, 2):
            pts.append(("fabric_epsilon", eps, {**full, **fab, "seed": seed}))
            pts.append(("fabric_epsilon", eps, {**msa, **fab, "seed": seed}))
    return pts


def sweep_spec(points: list[tuple[str, float, dict]], max_iter: int = 40) -> dict:
    """One sweep, a list of the points; a point the solver refuses (k = 1) is kept as a failure."""
    return {"description": "stability sweeps (studies/stability.py)", "config": {"max_iter": max_iter},
            "seeds": "value", "refused": "keep", "outputs": ["P_f_pooled", "load_ratio_pooled"],
            "points": [p for _, _, p in points]}


def records(points: list[tuple[str, float, dict]], sw: xr.Dataset) -> tuple[list[dict], list]:
    """One record per point (and its pooled-grain P_f, None where it failed) from the combined sweep."""
    recs, pfs = [], []
    outcome = sweeping.error_outcome(sw)
    bad = sweeping.failed(sw)
    for i, (sweep, value, fields) in enumerate(points):
        rec = dict(sweep=sweep, value=float(value), method=fields["method"], seed=fields["seed"], converged=0,
                   iterations=np.nan, P_f0=np.nan, tail=np.nan, ess=np.nan, ratio_wx_wy=np.nan,
                   seconds=float(sw.wall_time.values[i]), outcome=str(outcome[i]),
                   message=str(sw.message.values[i])[:300] if bad[i] else str(sw.message.values[i]))
        pf = None
        if not bad[i]:  # an error is the measurement: its numbers stay NaN
            rec.update(converged=int(sw.converged.values[i]), iterations=int(sw.iterations.values[i]),
                       P_f0=float(sw.P_f.values[i, 0]), tail=float(sw.fit_tail_decay.values[i]),
                       ess=float(sw.ess_final.values[i]), ratio_wx_wy=float(sw.load_ratio_pooled.values[i]))
            pf = sw.P_f_pooled.values[i]
        names = [w for w in str(sw.warnings.values[i]).split(", ") if "Warning" in w]
        rec["warnings"] = ",".join(n for n in names if n not in ("RuntimeWarning", "FutureWarning"))
        recs.append(rec)
        pfs.append(pf)
    return recs, pfs


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="data/stability.nc")
    ap.add_argument("--figures", default="data/figures_stability")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--grains", type=int, default=None, help="the base population (default 3000 quick, 20 000)")
    ap.add_argument("--max-iter", type=int, default=40, dest="max_iter")
    ap.add_argument("--only", default=None, help=f"comma-separated sweeps to run ({', '.join(SWEEP_LABELS)}; "
                    "default: all)")
    sweeping.add_arguments(ap)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    points = sweeps(args.quick, args.grains)
    if args.only:
        only = args.only.split(",")
        if set(only) - set(SWEEP_LABELS):
            ap.error(f"--only: unknown sweep(s) {sorted(set(only) - set(SWEEP_LABELS))}; choose from "
                     f"{', '.join(SWEEP_LABELS)}")
        points = [p for p in points if p[0] in only]
    recs, pf_list = records(points, sweeping.run(sweep_spec(points, args.max_iter), "stability", args))
    pfs = {(r["sweep"], r["value"], r["method"], r["seed"]): pf for r, pf in zip(recs, pf_list)}
    # MSA against full, against the seed-to-seed spread, per anisotropy value
    msa_full = []
    for sweep in ("stress_ratio", "fabric_epsilon"):
        for value in sorted({r["value"] for r in recs if r["sweep"] == sweep}):
            get = lambda m, s: pfs.get((sweep, value, m, s))
            f1, f2, m1, m2 = get("full", 1), get("full", 2), get("msa-1", 1), get("msa-1", 2)
            if any(p is None for p in (f1, f2, m1, m2)):
                continue
            spread = max(l1(f1, f2), l1(m1, m2))
            dist = 0.5 * (l1(f1, m1) + l1(f2, m2))
            msa_full.append(dict(sweep=sweep, value=value, L1_msa_full=dist, L1_seed_spread=spread,
                                 departs=int(dist > 3 * spread)))
    keys = [k for k in recs[0] if k not in ("sweep", "method", "outcome", "message", "warnings")]
    ds = xr.Dataset({k: (("point",), np.array([r[k] for r in recs], float), {"long_name": k, "units": "1"})
                     for k in keys},
                    coords={"point": np.arange(len(recs)), "sweep": ("point", [r["sweep"] for r in recs]),
                            "method": ("point", [r["method"] for r in recs]),
                            "outcome": ("point", [r["outcome"] for r in recs]),
                            "warnings": ("point", [r["warnings"] for r in recs]),
                            "message": ("point", [r["message"] for r in recs])},
                    attrs={"Conventions": "CF-1.8", "title": "stability sweeps", "source": "studies/stability.py",
                           "msa_vs_full": json.dumps(msa_full), "wall_seconds": time.perf_counter() - t0})
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    ds.to_netcdf(args.out)
    figures(ds, msa_full, Path(args.figures))
    print(json.dumps(msa_full, indent=1))
    return 0


#: what each sweep varies, for the axes
SWEEP_LABELS = {
    "grains": "grains", "bandwidth": "bandwidth factor", "k": "candidates k", "proposal-light-tail":
    "light-tail proposal (1) / ray-gamma (0)", "damping": "damping", "stress_ratio": "<w_x>/<w_y>",
    "fabric_epsilon": "fabric anisotropy epsilon",
}
#: how a point ended, drawn: (marker, colour, label); a failure is never drawn as a result
OUTCOME_STYLE = {
    "clean": ("o", "tab:green", "converged"),
    "warned": ("o", "tab:orange", "converged, with a warning"),
    "failed": ("X", "tab:red", "failed: not converged, target missed or refused"),
}


def outcome_class(converged: float, outcome: str, warnings_: str) -> str:
    """``clean``, ``warned`` or ``failed`` (not converged, an error, a missed stress target)."""
    if converged != 1 or str(outcome).startswith("error") or str(outcome) not in ("converged",):
        return "failed"
    return "warned" if warnings_ else "clean"


def figures(ds: xr.Dataset, msa_full: list, outdir: Path, fmt: str = "png", dpi: float = 120) -> None:
    """``stability_map`` (how every point ended, one panel per sweep) and ``pf_vs_anisotropy``
    (P_f(0) and the tail decay against the two anisotropies, failed points marked as failures)."""
    from edwards_full.plots import new_figure, save_figure

    outdir.mkdir(parents=True, exist_ok=True)
    cls = np.array([outcome_class(c, o, w) for c, o, w in zip(ds.converged.values, ds.outcome.values,
                                                              ds.warnings.values)])
    sweeps_ = list(dict.fromkeys(ds.sweep.values))
    fig = new_figure((10.0, 1.0 + 1.05 * len(sweeps_)))
    axes = fig.subplots(len(sweeps_), 1, squeeze=False)[:, 0]
    for ax, sw in zip(axes, sweeps_):
        on = ds.sweep.values == sw
        values = sorted(set(ds.value.values[on]))
        rows = [(m, sd) for m in ("full", "msa-1") for sd in sorted(set(ds.seed.values[on]))
                if np.any(on & (ds.method.values == m) & (ds.seed.values == sd))]
        for i, (m, sd) in enumerate(rows):
            sel = on & (ds.method.values == m) & (ds.seed.values == sd)
            for v, c in zip(ds.value.values[sel], cls[sel]):
                marker, colour, _ = OUTCOME_STYLE[c]
                ax.scatter([values.index(v)], [i], marker=marker, c=colour, s=70 if c == "failed" else 45, zorder=3)
        ax.set_yticks(range(len(rows)), [f"{m}" + (f", seed {int(sd)}" if len(rows) > 2 else "") for m, sd in rows],
                      fontsize=8)
        ax.set_ylim(-0.6, len(rows) - 0.4)
        ax.set_xticks(range(len(values)), [f"{v:g}" for v in values], fontsize=8)
        ax.set_xlim(-0.5, max(len(values), 2) - 0.5)
        ax.set_ylabel(SWEEP_LABELS.get(sw, sw), fontsize=8, rotation=0, ha="right", va="center")
        ax.grid(axis="x", color="0.9")
    for c, (marker, colour, label) in OUTCOME_STYLE.items():
        axes[0].scatter([], [], marker=marker, c=colour, label=label)
    axes[0].legend(fontsize=8, ncol=3, loc="lower center", bbox_to_anchor=(0.5, 1.0), frameon=False)
    axes[-1].set_xlabel("swept value (each panel its own)")
    save_figure(fig, outdir / f"stability_map.{fmt}", dpi)

    fig = new_figure((10.0, 6.5))
    grid = fig.subplots(2, 2, sharex="col")
    quantities = (("P_f0", r"$P_f$ at the first bin ($f$ = 0.02)"), ("tail", r"tail decay $\kappa$ of $P_f$"))
    for j, sw in enumerate(("stress_ratio", "fabric_epsilon")):
        for i, (q, ylabel) in enumerate(quantities):
            ax = grid[i, j]
            for m, style, colour in (("full", "o-", "C0"), ("msa-1", "s--", "C1")):  # failed: hollow, red
                sel = (ds.sweep.values == sw) & (ds.method.values == m)
                x, y, c = ds.value.values[sel], ds[q].values[sel], cls[sel]
                good = c != "failed"
                xs = sorted(set(x[good]))
                mean = [np.mean(y[good & (x == v)]) for v in xs]  # over the seeds that converged
                ax.plot(xs, mean, style, color=colour, ms=4, label=f"{m} (mean of converged seeds)")
                ax.plot(x[good], y[good], ".", color=colour, ms=3, alpha=0.6)
                if np.any(~good):
                    ax.plot(x[~good], y[~good], style[0], color="tab:red", mfc="none", ms=8, mew=1.3,
                            label=f"{m} failed (red, hollow: not a result)")
            ax.set_ylabel(ylabel)
            if i == 1:
                ax.set_xlabel(SWEEP_LABELS[sw])
            ax.grid(color="0.92")
            ax.legend(fontsize=7, frameon=False)
    grid[0, 0].set_title("against the stress anisotropy", fontsize=9)
    grid[0, 1].set_title("against the fabric anisotropy", fontsize=9)
    save_figure(fig, outdir / f"pf_vs_anisotropy.{fmt}", dpi)


if __name__ == "__main__":
    sys.exit(main())
