"""Time per phase of one iteration of the full solver and of the MSTE (wall and CPU seconds).

    python -m studies.profile_iteration --grains 250000 --iterations 3

Runs the paper's scene to a fitted state (``--warm`` plain iterations at k = 32), then times
``--iterations`` more through the driver, with each phase's function wrapped by a timer: the
functions of :data:`PHASES` that exist in the code it runs (so the same script profiles an older
checkout: ``PYTHONPATH=old python -m studies.profile_iteration``).  CPU seconds count every thread
of the process (numba's included): on a shared machine they move less with the load than wall
seconds do.  What no wrapped function covers is reported as the rest of the step / of the driver.
"""
from __future__ import annotations

import argparse
import importlib
import json
import sys
import time
import warnings
from collections import defaultdict

import numpy as np

#: (module, attribute, phase): the functions timed, where they exist
PHASES = (
    ("edwards_full.kernels", "candidates_pass", "pass 1: draws, forces, log weights"),
    ("edwards_full.kernels", "fused_candidates", "pass 1 fused: draws, forces, log weights, weights, moments"),
    ("edwards_full.weights.Weights", "from_log", "weights: normalise, jackknife"),
    ("edwards_full.kernels", "weighted_moments", "moments of t, u"),
    ("edwards_full.full", "_tail_slope", "tail diagnostic"),
    ("edwards_full.kernels", "bin_candidates", "pass 2: bin contacts"),
    ("edwards_full.kernels", "bin_step", "pass 2 fused: bin contacts, residual histogram, loads"),
    ("edwards_full.density.ContactBinner", "finish", "density: smooth, tail, condition"),
    ("edwards_full.kernels", "force_halves_histogram", "driver: residual histogram"),
    ("edwards_full.population.GrainSample", "mean_loads", "driver: mean loads"),
    ("edwards_full.kernels", "sort_order", "MSTE: sort the pool"),
    ("edwards_full.msa.MSASolver", "attempted_loads", "MSTE: draw the pool"),
    ("edwards_full.msa.MSASolver", "_interval_bounds", "MSTE: interval bounds"),
)


def _resolve(path: str):
    parts = path.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for p in parts[i:]:
            obj = getattr(obj, p)
        return obj
    raise ImportError(path)


class Timers:
    def __init__(self):
        self.wall, self.cpu, self.calls = defaultdict(float), defaultdict(float), defaultdict(int)
        self._depth = 0

    def wrap(self, owner, name, label):
        fn = owner.__dict__.get(name)
        if fn is None:
            return None
        raw = fn.__func__ if isinstance(fn, (staticmethod, classmethod)) else fn
        kind = type(fn) if isinstance(fn, (staticmethod, classmethod)) else None
        timers = self

        def timed(*a, **kw):
            if timers._depth:  # nested in another timed phase: counted there
                return raw(*a, **kw)
            timers._depth += 1
            w0, c0 = time.perf_counter(), time.process_time()
            try:
                return raw(*a, **kw)
            finally:
                timers.wall[label] += time.perf_counter() - w0
                timers.cpu[label] += time.process_time() - c0
                timers.calls[label] += 1
                timers._depth -= 1

        setattr(owner, name, kind(timed) if kind else timed)
        return owner, name, fn


def profile(method: str, n: int, warm: int, iterations: int, seed: int = 1) -> dict:
    from edwards_full import Scene, SolverConfig
    from edwards_full.fixedpoint import FixedPointDriver
    from edwards_full.solver import METHODS

    kw = dict(burn_in_k=0, burn_in_grains=1.0) if method == "full" else {}  # every iteration on all grains at k
    cfg = SolverConfig(method=method, n_grains=n, max_iter=warm, min_iter=warm, n_avg=1, **kw)
    rng = np.random.default_rng(seed)
    solver_cls = METHODS[method]
    solver = solver_cls.build(Scene(), cfg, rng)
    state = FixedPointDriver(solver, cfg).run(cfg.start, rng).state
    timers = Timers()
    restore = []
    for mod, attr, label in PHASES:
        try:
            owner = _resolve(mod)
        except (ImportError, AttributeError):
            continue
        r = timers.wrap(owner, attr, label)
        if r is not None:
            restore.append(r)
    step = solver.step
    step_wall = step_cpu = 0.0

    def timed_step(*a, **kw):
        nonlocal step_wall, step_cpu
        w0, c0 = time.perf_counter(), time.process_time()
        try:
            return step(*a, **kw)
        finally:
            step_wall += time.perf_counter() - w0
            step_cpu += time.process_time() - c0

    solver.step = timed_step
    cfg2 = cfg.replace(max_iter=iterations, min_iter=iterations, n_avg=1)
    w0, c0 = time.perf_counter(), time.process_time()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        FixedPointDriver(solver, cfg2).run(cfg.start, rng, state=state)
    total_wall, total_cpu = time.perf_counter() - w0, time.process_time() - c0
    for owner, name, fn in restore:
        setattr(owner, name, fn)
    its = iterations + 1  # max_iter iterations and one pooled
    driver_labels = [lab for lab in timers.wall if lab.startswith("driver")]
    in_step = [lab for lab in timers.wall if lab not in driver_labels]
    rows = {lab: {"wall": timers.wall[lab] / its, "cpu": timers.cpu[lab] / its} for lab in timers.wall}
    rows["rest of the step"] = {"wall": (step_wall - sum(timers.wall[x] for x in in_step)) / its,
                                "cpu": (step_cpu - sum(timers.cpu[x] for x in in_step)) / its}
    rows["rest of the driver"] = {"wall": (total_wall - step_wall - sum(timers.wall[x] for x in driver_labels)) / its,
                                  "cpu": (total_cpu - step_cpu - sum(timers.cpu[x] for x in driver_labels)) / its}
    rows["iteration"] = {"wall": total_wall / its, "cpu": total_cpu / its}
    return {"method": method, "n_grains": n, "iterations_timed": its, "phases": rows}


def whole_solve(method: str, n: int, seed: int = 7, **changes) -> dict:
    """The whole ``solve`` at the default schedule: each stage's iterations and seconds, the pooled
    iterations, and what follows the driver (the pooled sample's concatenation and the result's checks)."""
    from edwards_full import Scene, SolverConfig, fixedpoint, solve

    run = fixedpoint.FixedPointDriver.run
    spans = {}

    def timed_run(self, *a, **kw):
        spans["start"], c0 = time.perf_counter(), time.process_time()
        try:
            return run(self, *a, **kw)
        finally:
            spans["end"], spans["driver_cpu"] = time.perf_counter(), time.process_time() - c0

    fixedpoint.FixedPointDriver.run = timed_run
    try:
        w0, c0 = time.perf_counter(), time.process_time()
        sol = solve(Scene(), SolverConfig(method=method, n_grains=n, **changes), seed=seed)
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    finally:
        fixedpoint.FixedPointDriver.run = run
    h = sol.result.history
    t = np.diff(np.r_[0.0, h["wall_time"]])
    g = np.asarray(h.get("grains", [n] * t.size), float)
    c = np.asarray(h["candidates"], float)
    conv = sol.result.converged_at
    stages = {}
    for key in dict.fromkeys(zip(g, c)):
        sel = (g == key[0]) & (c == key[1])
        stages[f"{int(key[0])} grains, k = {int(key[1])}"] = {"iterations": int(sel.sum()), "wall": float(t[sel].sum())}
    pooled = np.arange(t.size) > (conv if conv is not None else t.size)
    return {"method": method, "n_grains": n, "seed": seed, "changes": changes, "wall": wall, "cpu": cpu,
            "converged_at": conv, "stages": stages,
            "pooled": {"iterations": int(pooled.sum()), "wall": float(t[pooled].sum())},
            "before_driver (grains, statics)": spans["start"] - w0,
            "driver": {"wall": spans["end"] - spans["start"], "cpu": spans["driver_cpu"]},
            "after_driver (pooled sample, checks)": w0 + wall - spans["end"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--grains", type=int, default=250_000)
    ap.add_argument("--warm", type=int, default=3)
    ap.add_argument("--iterations", type=int, default=3)
    ap.add_argument("--methods", default="full,msa-1")
    ap.add_argument("--label", default="")
    ap.add_argument("--solve", action="store_true",
                    help="profile the whole solve at the default schedule instead: stages, pooling, after the driver")
    args = ap.parse_args(argv)
    from edwards_full import Scene, SolverConfig, solve
    with warnings.catch_warnings():  # compile the kernels outside the timing
        warnings.simplefilter("ignore")
        for m in args.methods.split(","):
            solve(Scene(), SolverConfig(method=m, n_grains=500, max_iter=3, min_iter=1), seed=0)
    for m in args.methods.split(","):
        res = whole_solve(m, args.grains) if args.solve else profile(m, args.grains, args.warm, args.iterations)
        res["label"] = args.label
        print(json.dumps(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
