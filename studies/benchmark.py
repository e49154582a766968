"""Wall time to convergence of the MSTE and the full solver on the paper's scene (one run, one machine).

    python -m studies.benchmark --grains 250000 --seed 1

With ``--plain`` the full solve is repeated without the Aitken acceleration
of the burn-in (``SolverConfig(accelerate=False)``), with ``--numpy`` on the
numpy path (no numba kernels; without numba installed every run is), with
``--no-burn-in`` with every iteration on all grains at k candidates (``burn_in_grains = 1``,
``burn_in_k = 0``).  The
kernels are compiled by a tiny warm-up solve first, so compilation is not
timed.  Reports, for each method: seconds from the call of ``solve`` to the iteration
where convergence was declared, seconds per iteration, and the final
residual and noise floor; and the full / msa-1 ratio measured in this run.
Speed is measured here, never asserted in tests.

And the seconds to build the solution's outputs (``Solution.dataset``: every variable its file holds).
Beside the wall seconds, the process's CPU seconds (every thread, numba's included): on a shared
machine wall time moves with the others' load, CPU time much less.  And the fixed point: each
solution held against ``--baseline`` (``data/fixed_point_baseline.json``, written by
``python -m studies.fixed_point``: 4 seeds at 250 000 grains of the code before the speed work,
issue 16) by :func:`studies.fixed_point.compare`: L1 of P_f to the baseline's mean beside the
baseline's seed-to-mean L1, and P_f(0), the tail decay, the power law, <F> and lambda in units of
their standard errors (``z_...``).  The time to an L1 <= 1e-3 against that mean (10^6 grains in
all) is the total time with pooling of a run whose L1 is below it.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
import warnings

import numpy as np

from edwards_full import Scene, SolverConfig, _kernels, solve

from . import fixed_point


def timed_solve(config: SolverConfig, seed: int):
    """The paper's scene solved: (solution, wall seconds, CPU seconds of this process)."""
    t0, c0 = time.perf_counter(), time.process_time()
    sol = solve(Scene(), config, seed=seed)
    return sol, time.perf_counter() - t0, time.process_time() - c0


def convergence_row(sol, total: float, cpu: float) -> dict:
    """What a benchmark row says of a solve: converged, iterations and seconds to convergence, the totals
    with the pooled iterations, the final residual and floor, and its fixed-point record."""
    h = sol.result.history
    it = sol.result.converged_at if sol.result.converged_at is not None else len(h["wall_time"]) - 1
    t0 = time.perf_counter()
    sol.dataset  # every output of the solution file (what `solve --out` writes), timed apart from the solve
    outputs = time.perf_counter() - t0
    return {"converged": bool(sol.converged), "iterations": int(it + 1), "seconds_outputs": outputs,
            "seconds_to_convergence": float(h["wall_time"][it]),
            "seconds_total_with_pooling": total, "cpu_seconds_total_with_pooling": cpu,
            "final_residual": float(h["residual"][it]), "noise_floor": float(h["noise_floor"][it]),
            "_record": fixed_point.record(sol, total)}


def warm_up(methods=("msa-1", "msa-2", "full")) -> None:
    """Compile (or load) the kernels of ``methods`` by tiny solves, outside any timing."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for method in methods:
            solve(Scene(), SolverConfig(method=method, n_grains=500, max_iter=2, min_iter=1), seed=0)


def append_jsonl(path: str | None, lines: list[str]) -> None:
    """Append the JSON ``lines`` to the log ``path`` (nothing without one)."""
    if path:
        with open(path, "a") as fh:
            fh.write("\n".join(lines) + "\n")


def bench(method: str, n: int, seed: int, kernels: bool = True, **kw) -> dict:
    before = _kernels.ENABLED
    _kernels.ENABLED = kernels and before  # EDWARDS_FULL_NUMBA=0 (or no numba) keeps them off
    try:
        sol, total, cpu = timed_solve(SolverConfig(method=method, n_grains=n, **kw), seed)
    finally:
        _kernels.ENABLED = before
    h = sol.result.history
    bench.histories[(method, kernels, tuple(sorted(kw.items())))] = h
    kw = {**kw, "kernels": bool(kernels and before)}
    wall = np.asarray(h["wall_time"])
    per_it = float(np.median(np.diff(wall))) if wall.size > 1 else float("nan")
    return {"method": method, "n_grains": n, **kw, **convergence_row(sol, total, cpu),
            "seconds_per_iteration": per_it}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--grains", type=int, default=250_000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--k", type=int, default=32)
    ap.add_argument("--plain", action="store_true", help="also time the full solver without acceleration")
    ap.add_argument("--numpy", action="store_true", help="also time the full solver without the numba kernels")
    ap.add_argument("--no-burn-in", action="store_true", dest="no_burn_in",
                    help="also time the full solver without the burn-in (burn_in_grains = 1, burn_in_k = 0)")
    ap.add_argument("--jsonl", default=None, help="append the rows to this file")
    ap.add_argument("--baseline", default="data/fixed_point_baseline.json",
                    help="the fixed point to hold the solutions against ('' for none)")
    ap.add_argument("--records", default=None,
                    help="write each solution's fixed-point record (P_f, scalars) here, as JSON, to compare later")
    args = ap.parse_args(argv)
    warm_up()  # every method's kernels compiled (or loaded) outside the timing
    rows = [bench("msa-1", args.grains, args.seed), bench("msa-2", args.grains, args.seed),
            bench("full", args.grains, args.seed, k=args.k)]
    if args.plain:  # the same full solve without the Aitken jumps of the burn-in
        rows.append(bench("full", args.grains, args.seed, k=args.k, accelerate=False))
    if args.numpy:  # the same full solve on the numpy path (no compiled kernels)
        rows.append(bench("full", args.grains, args.seed, kernels=False, k=args.k))
    if args.no_burn_in:  # every iteration at k candidates
        rows.append(bench("full", args.grains, args.seed, k=args.k, burn_in_k=0, burn_in_grains=1.0))
    ratio = rows[2]["seconds_to_convergence"] / rows[0]["seconds_to_convergence"]
    # at equal final residual: the full solver's residual (and lag residual) first at or below the
    # residual msa-1 converged with (its noise floor is higher: one candidate per grain)
    target = rows[0]["final_residual"]
    h = bench.histories[("full", True, (("k", args.k),))]
    r, rl, wall, cand = (np.asarray(h[k], float) for k in ("residual", "residual_lag", "wall_time", "candidates"))
    grains = np.asarray(h.get("grains", [args.grains] * r.size), float)
    # only iterations of the last stage count (all grains at the full k): a burn-in iteration's residual
    # says nothing of k's bias, and one on fewer grains compares laws of another noise
    hit = np.nonzero((r <= target) & (rl <= 1.5 * target) & (cand == args.k) & (grains == args.grains))[0]
    t_eq = float(wall[hit[0]]) if hit.size else float("nan")
    summary = {"full_over_msa1_time_ratio_to_own_convergence": ratio,
               "full_over_msa1_cpu_ratio_total": rows[2]["cpu_seconds_total_with_pooling"]
               / rows[0]["cpu_seconds_total_with_pooling"],
               "msa1_final_residual": target, "full_seconds_to_that_residual": t_eq,
               "full_over_msa1_time_ratio_at_equal_residual": t_eq / rows[0]["seconds_to_convergence"]}
    for extra in rows[3:]:  # the variants against the default full solve, same run
        tag = ("plain" if extra.get("accelerate") is False else
               "no_burn_in" if extra.get("burn_in_grains") == 1.0 else "numpy")
        summary[f"full_{tag}_over_default_time_ratio"] = (extra["seconds_to_convergence"]
                                                          / rows[2]["seconds_to_convergence"])
    try:
        base = fixed_point.load(args.baseline) if args.baseline else None
    except FileNotFoundError:
        print(f"no baseline {args.baseline}: the fixed point is not compared", file=sys.stderr)
        base = None
    checks, records = [], []
    for r in rows:
        rec = r.pop("_record")
        records.append({"method": r["method"],
                        **{k: r[k] for k in ("accelerate", "burn_in_k", "burn_in_grains", "kernels") if k in r},
                        **rec})
        if base is not None and r["method"] in base["methods"] and r["n_grains"] == base["n_grains"]:
            c = fixed_point.compare(rec, base, r["method"])
            c["variant"] = {k: r[k] for k in ("accelerate", "burn_in_k", "burn_in_grains", "kernels") if k in r}
            checks.append(c)
    full = next((c for c in checks if c["method"] == "full" and not c["variant"].get("burn_in_grains") == 1.0), None)
    if full is not None:
        ok = full["L1_to_baseline_mean"] <= 1e-3
        summary["full_L1_to_baseline_mean"] = full["L1_to_baseline_mean"]
        summary["full_seconds_to_L1_1e-3"] = rows[2]["seconds_total_with_pooling"] if ok else float("nan")
    if args.records:
        with open(args.records, "w") as fh:
            json.dump(records, fh)
    lines = [json.dumps(r) for r in rows + [summary] + [{"fixed_point_vs_baseline": c} for c in checks]]
    print("\n".join(lines))
    append_jsonl(args.jsonl, lines)
    return 0


bench.histories = {}

if __name__ == "__main__":
    sys.exit(main())
