"""Anisotropic stress in the full solver: which tilt has a fixed point, and which fabric carries 1.5.

    python -m studies.anisotropic_stress --grains 50000 --seeds 4 --out data/anisotropic_stress.json \\
        --markdown data/anisotropic_stress.md --figure data/figures_anisotropic/tail_trace.png

Three parts, all with the full solver and its defaults (k = 32, jackknife weights):

1. ``natural``: the ratio <w_x>/<w_y> the fixed point takes with no tilt at all (a flat
   rescale of <t> only) on the fabric ``1 + epsilon cos 2 theta`` (not quartered) for each
   ``--epsilons``, and on the paper's quartered isotropic fabric.  In this ensemble the
   stress anisotropy at lambda = 0 is a property of the fabric.
2. ``target``: <w_x>/<w_y> = ``--ratio`` (1.5) on the anisotropic fabric ``--epsilon`` (0.9),
   one solve per seed, with the default semidefinite tilt; the same scene with the
   antisymmetric tilt (seed 1); and the semidefinite tilt on the paper's fabric, where it
   saturates; fresh grains drawn from the seed-1 solution at its own lambda (an
   out-of-sample check of the ratio); and a seed-1 solve at ``--k-check`` candidates
   (the 1/k bias of this strongly tilted scene).
3. ``trace``: on the paper's fabric at ratio ``--trace-ratio`` (1.1), ``--trace-iter``
   plain iterations (no burn-in, no convergence stop) per tilt form, with the exponential
   tail rate (times <F>) of the forces on contacts within pi/12 of the x axis and of the y
   axis, from the weighted mean excess above their 99 % quantile.  With the antisymmetric
   tilt lambda = (-l, l), a grain whose two opposite contacts lie on the x axis carries
   e^{+l F}: the x-axis tail rate falls by about l <F> per iteration once those grains
   dominate the tail, and the law has no fixed point; with the semidefinite tilt
   lambda = (0, l) nothing grows and both rates settle.

The solves of parts 1 and 2 run as one sweep (:mod:`edwards_full.sweep`, a list; ``--workers``,
``--resume``, point files under ``--work``, default ``OUT.work/``); the trace is plain iterations,
not solves, and stays a loop here.
"""
from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path

import numpy as np

import xarray as xr

from edwards_full import Fabric, Scene, SolverConfig, Stress
from edwards_full.api import solver_for
from edwards_full.sweep import points_dir

from . import sweeping

AXIS_HALF_WIDTH = np.pi / 12


def stress_of(ratio: float) -> Stress:
    """<t> = 1 split so that <w_x>/<w_y> = ratio."""
    return Stress(ratio / (1 + ratio), 1 / (1 + ratio))


def fabric_of(epsilon: float) -> Fabric:
    """The paper's quartered fabric at epsilon = 0, else ``1 + epsilon cos 2 theta``, not quartered."""
    return Fabric() if epsilon == 0 else Fabric(kind="anisotropic", epsilon=epsilon, quartered=False)


def reached_ratio(sample) -> float:
    return sample.load_ratio()


def fabric_fields(epsilon: float) -> dict:
    """:func:`fabric_of` as the sweep fields of a point."""
    f = fabric_of(epsilon)
    return {"fabric.kind": f.kind, "fabric.epsilon": f.epsilon, "fabric.quartered": f.quartered}


def point(epsilon: float, ratio: float, seed: int = 1, **config) -> dict:
    """A point of the study's sweep: the fabric :func:`fabric_of` (epsilon), <w_x>/<w_y> = ratio at <t> = 1
    (:func:`stress_of`), the full solver's defaults unless ``config`` says otherwise."""
    return {**fabric_fields(epsilon), "stress.ratio": float(ratio), "stress_control": "auto", "k": SolverConfig().k,
            "tilt_form": "semidefinite", **config, "seed": int(seed)}


def one_solve(sw, i: int, spec_point: dict) -> dict:
    """The numbers the note quotes of point ``i`` of the combined sweep; a failed solve is a row too, with
    its status."""
    warns = sorted(w for w in str(sw.warnings.values[i]).split(", ") if w)
    if sw.status.values[i] == "failed":
        return {"seed": spec_point["seed"], "status": f"failed: {sw.message.values[i]}",
                "seconds": float(sw.wall_time.values[i]), "warnings": warns}
    return {"seed": spec_point["seed"], "k": spec_point["k"], "status": str(sw.status.values[i]),
            "ratio": float(sw.load_ratio_pooled.values[i]),
            "lambda_x": float(sw.lambda_x.values[i]), "lambda_y": float(sw.lambda_y.values[i]),
            "ess": float(sw.ess_final.values[i]), "iterations": int(sw.iterations.values[i]),
            "P_f0": float(sw.P_f.values[i, 0]), "tail_decay": float(sw.fit_tail_decay.values[i]),
            "seconds": float(sw.wall_time.values[i]), "warnings": warns}


def fresh_ratio(dataset, chunks: int, size: int, seed: int = 7) -> dict:
    """<w_x>/<w_y> of fresh grains drawn from a solution's law (its file's dataset) at its own lambda (not
    re-solved)."""
    from edwards_full.sampling import chunk_seed, draw_chunk, law_from_dataset

    law = law_from_dataset(dataset)
    r = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for i in range(chunks):
            g, _ = draw_chunk(law, size, np.random.default_rng(chunk_seed(seed, i)))  # the law's own lambda
            r.append(reached_ratio(g))
    return {"chunks": chunks, "grains_per_chunk": size, "lambda": list(law.lam), "ratios": r,
            "mean": float(np.mean(r)), "se": float(np.std(r, ddof=1) / np.sqrt(chunks)) if chunks > 1 else float("nan")}


def axis_tail_rates(sample, q: float = 0.99) -> tuple[float, float]:
    """Exponential tail rate times <F> of the forces within pi/12 of the x and of the y axis.

    For an exponential tail above u, E[F - u | F > u] = 1 / rate; u is the weighted q-quantile.
    """
    F, theta, w = sample.contacts()
    mean_F = float(np.sum(w * F) / np.sum(w))
    d = np.mod(theta, np.pi)
    out = []
    for sel in ((d < AXIS_HALF_WIDTH) | (d > np.pi - AXIS_HALF_WIDTH), np.abs(d - np.pi / 2) < AXIS_HALF_WIDTH):
        f, ww = F[sel], w[sel]
        order = np.argsort(f)
        f, ww = f[order], ww[order]
        u = f[np.searchsorted(np.cumsum(ww) / ww.sum(), q)]
        top = f > u
        out.append(mean_F * float(np.sum(ww[top]) / np.sum(ww[top] * (f[top] - u))))
    return out[0], out[1]


def trace(form: str, ratio: float, grains: int, iterations: int, seed: int = 4) -> dict:
    """Plain iterations of the full solver (the driver's loop without its stopping rule)."""
    scene = Scene(stress=stress_of(ratio))
    config = SolverConfig(method="full", n_grains=grains, burn_in_k=0, tilt_form=form)
    ss_fabric, ss_run = np.random.SeedSequence(seed).spawn(2)  # as solve() does
    rng_fabric, rng = np.random.default_rng(ss_fabric), np.random.default_rng(ss_run)
    solver = solver_for(scene, config, rng_fabric)
    state = solver.initial_state(config.start, rng)
    rows: dict[str, list] = {k: [] for k in ("kappa_x", "kappa_y", "ess", "lambda_x", "lambda_y", "reached_ratio")}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the runaway warns every iteration; the numbers say it
        for _ in range(iterations):
            state, sample, diag = solver.step(state, rng)
            kx, ky = axis_tail_rates(sample)
            for key, v in zip(rows, (kx, ky, diag["ess"], diag["lambda_x"], diag["lambda_y"],
                                     reached_ratio(sample))):
                rows[key].append(float(v))
    return {"form": form, "ratio": ratio, "grains": grains, "seed": seed, **rows}


def summary(values: list[float]) -> str:
    v = np.asarray(values, dtype=float)
    return f"{v.mean():.4f} +- {v.std(ddof=1) / np.sqrt(v.size):.4f}" if v.size > 1 else f"{v[0]:.4f}"


def markdown(out: dict) -> str:
    lines = ["## natural ratio (no tilt; flat rescale of <t>)", "",
             "| fabric | <w_x>/<w_y> | P_f(0) | status (ratio 1 not imposed: a miss is expected) |", "|---|---|---|---|"]
    for r in out["natural"]:
        name = "paper (quartered, isotropic)" if r["epsilon"] == 0 else f"1 + {r['epsilon']} cos 2θ"
        lines.append(f"| {name} | {r['ratio']:.4f} | {r['P_f0']:.4f} | {r['status']} |")
    t = out["target"]
    ok = [r for r in t["semidefinite"] if "ratio" in r]
    lines += ["", f"## target <w_x>/<w_y> = {t['ratio']} on 1 + {t['epsilon']} cos 2θ, semidefinite tilt "
              f"({t['grains']} grains, {len(ok)} seeds, mean +- standard error)", "",
              f"- reached ratio {summary([r['ratio'] for r in ok])}",
              f"- lambda_y <t> {summary([r['lambda_y'] for r in ok])} (lambda_x = "
              f"{max(abs(r['lambda_x']) for r in ok):.3g})",
              f"- per-grain ESS {summary([r['ess'] for r in ok])}",
              f"- P_f(0) {summary([r['P_f0'] for r in ok])}, tail decay {summary([r['tail_decay'] for r in ok])}",
              f"- status {sorted({r['status'] for r in t['semidefinite']})}, "
              f"iterations {[r.get('iterations') for r in t['semidefinite']]}",
              *([f"- fresh grains at the seed-1 solution's own lambda (not re-solved): ratio "
                 f"{t['fresh']['mean']:.4f} +- {t['fresh']['se']:.4f} ({t['fresh']['chunks']} chunks of "
                 f"{t['fresh']['grains_per_chunk']})"] if t.get("fresh") else []),
              *([f"- k = {t['k_check']['k']} (seed 1) against k = {ok[0]['k']}: P_f(0) "
                 f"{t['k_check']['P_f0']:.4f} / {ok[0]['P_f0']:.4f}, tail decay {t['k_check']['tail_decay']:.4f} / "
                 f"{ok[0]['tail_decay']:.4f}, lambda_y <t> {t['k_check']['lambda_y']:.3f} / {ok[0]['lambda_y']:.3f}"]
                if t.get("k_check") and "P_f0" in t["k_check"] and ok and ok[0]["seed"] == 1 else []),
              f"- antisymmetric tilt, same scene: {t['antisymmetric']['status']}, ratio "
              f"{t['antisymmetric'].get('ratio', float('nan')):.4f}, ESS {t['antisymmetric'].get('ess', float('nan')):.3f}, "
              f"warnings {t['antisymmetric']['warnings']}",
              f"- semidefinite tilt on the paper's fabric: {t['paper_fabric']['status']}, ratio "
              f"{t['paper_fabric'].get('ratio', float('nan')):.4f}, lambda_y <t> "
              f"{t['paper_fabric'].get('lambda_y', float('nan')):.3g}",
              "", "## trace: tail rate x <F> of axis contacts, paper fabric, ratio "
              f"{out['trace'][0]['ratio']}", "", "| form | iteration | kappa_x | kappa_y | ESS | lambda_x |",
              "|---|---|---|---|---|---|"]
    for tr in out["trace"]:
        for i in range(0, len(tr["kappa_x"]), 3):
            lines.append(f"| {tr['form']} | {i} | {tr['kappa_x'][i]:.3f} | {tr['kappa_y'][i]:.3f} | "
                         f"{tr['ess'][i]:.3f} | {tr['lambda_x'][i]:.3f} |")
    return "\n".join(lines) + "\n"


def plot_trace(traces: list[dict], path: str) -> None:
    from edwards_full.plots import new_figure, save_figure

    fig = new_figure((6.5, 4.2))
    ax = fig.subplots()
    for tr, colour in zip(traces, ("C3", "C0")):
        it = np.arange(len(tr["kappa_x"]))
        ax.plot(it, tr["kappa_x"], "-o", ms=3, color=colour, label=f"{tr['form']}: x-axis contacts")
        ax.plot(it, tr["kappa_y"], "--", color=colour, label=f"{tr['form']}: y-axis contacts")
    ax.set_xlabel("iteration")
    ax.set_ylabel(r"tail rate $\kappa\,\langle F\rangle$ (within $\pi/12$ of the axis)")
    ax.set_title(rf"paper fabric, $\langle w_x\rangle/\langle w_y\rangle$ = {traces[0]['ratio']}")
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=8)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, path)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--grains", type=int, default=50_000)
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--ratio", type=float, default=1.5)
    ap.add_argument("--epsilon", type=float, default=0.9)
    ap.add_argument("--epsilons", type=float, nargs="*", default=[0.3, 0.6, 0.9])
    ap.add_argument("--trace-ratio", type=float, default=1.1, dest="trace_ratio")
    ap.add_argument("--trace-iter", type=int, default=30, dest="trace_iter")
    ap.add_argument("--trace-grains", type=int, default=20_000, dest="trace_grains")
    ap.add_argument("--max-iter", type=int, default=40, dest="max_iter")
    ap.add_argument("--fresh-chunks", type=int, default=10, dest="fresh_chunks")
    ap.add_argument("--fresh-grains", type=int, default=100_000, dest="fresh_grains")
    ap.add_argument("--k-check", type=int, default=128, dest="k_check",
                    help="candidates of a seed-1 solve against k = 32 (0: skip)")
    ap.add_argument("--out", default="data/anisotropic_stress.json")
    ap.add_argument("--markdown", default=None)
    ap.add_argument("--figure", default=None)
    sweeping.add_arguments(ap)
    args = ap.parse_args(argv)
    if not 0 < args.epsilon < 1 or args.ratio <= 0:
        ap.error("--epsilon must lie in (0, 1) and --ratio be positive")
    points = {f"natural {eps}": point(eps, 1.0, stress_control="rescale") for eps in [0.0] + list(args.epsilons)}
    for seed in range(1, args.seeds + 1):
        points[f"target {seed}"] = point(args.epsilon, args.ratio, seed)
    if args.k_check:
        points["k_check"] = point(args.epsilon, args.ratio, k=args.k_check)
    points["antisymmetric"] = point(args.epsilon, args.ratio, tilt_form="antisymmetric")
    points["paper_fabric"] = point(0.0, args.ratio)
    spec = {"description": "anisotropic stress in the full solver (studies/anisotropic_stress.py)",
            "config": {"method": "full", "n_grains": args.grains, "max_iter": args.max_iter}, "seeds": "value",
            "outputs": ["load_ratio_pooled"], "points": list(points.values())}
    sw = sweeping.run(spec, "anisotropic_stress", args)
    row = {name: one_solve(sw, i, p) for i, (name, p) in enumerate(points.items())}
    natural = [{"epsilon": eps, **row[f"natural {eps}"]} for eps in [0.0] + list(args.epsilons)]
    for r in natural:
        print(f"natural, epsilon {r['epsilon']}: ratio {r.get('ratio', float('nan')):.4f} ({r['status']})", flush=True)
    semi = [row[f"target {seed}"] for seed in range(1, args.seeds + 1)]
    for seed, r in enumerate(semi, 1):
        print(f"target {args.ratio}, seed {seed}: {r}", flush=True)
    fresh = None
    if args.fresh_chunks and "ratio" in semi[0]:  # the seed-1 solution's law, from its point file
        first = list(points).index("target 1")
        with xr.open_dataset(points_dir(sweeping.work_dir(args) / "anisotropic_stress.nc") / f"{first}.nc") as ds:
            fresh = fresh_ratio(ds.load(), args.fresh_chunks, args.fresh_grains)
    print(f"fresh grains: {fresh}", flush=True)
    k_check = row.get("k_check")
    print(f"k = {args.k_check}: {k_check}", flush=True)
    anti, paper = row["antisymmetric"], row["paper_fabric"]
    print(f"antisymmetric: {anti}", flush=True)
    print(f"paper fabric: {paper}", flush=True)
    traces = [trace(form, args.trace_ratio, args.trace_grains, args.trace_iter)
              for form in ("antisymmetric", "semidefinite")]
    out = {"grains": args.grains, "natural": natural,
           "target": {"ratio": args.ratio, "epsilon": args.epsilon, "grains": args.grains,
                      "semidefinite": semi, "fresh": fresh, "k_check": k_check,
                      "antisymmetric": anti, "paper_fabric": paper},
           "trace": traces}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=1))
    text = markdown(out)
    if args.markdown:
        Path(args.markdown).write_text(text)
    if args.figure:
        plot_trace(traces, args.figure)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
