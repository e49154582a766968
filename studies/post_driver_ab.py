"""The result's checks after the driver (``api._check_result``) of an older commit against this tree's.

    python -m studies.post_driver_ab --old 299f135 --grains 250000

Builds four full-solver steps' samples of ``--grains`` grains (k = 32, after three plain iterations),
then, twice each and interleaved, concatenates them into the pooled sample and runs the old and
the new checks on it, printing wall and CPU seconds.  The old ``api.py`` is read with ``git show``
and loaded beside the package; the old concatenation is this one without the carried loads.
"""
from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import tempfile
import time
import warnings


def main(argv=None) -> int:
    import numpy as np

    from edwards_full import Scene, SolverConfig, api
    from edwards_full.fixedpoint import FixedPointDriver
    from edwards_full.population import GrainSample
    from edwards_full.solver import METHODS

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--old", default="299f135")
    ap.add_argument("--grains", type=int, default=250_000)
    args = ap.parse_args(argv)
    src = subprocess.run(["git", "show", f"{args.old}:edwards_full/api.py"], capture_output=True, text=True,
                         check=True).stdout
    with tempfile.NamedTemporaryFile("w", suffix=".py", delete=False) as fh:
        fh.write(src)
    spec = importlib.util.spec_from_file_location("edwards_full._old_api", fh.name)
    old_api = importlib.util.module_from_spec(spec)
    old_api.__package__ = "edwards_full"
    sys.modules[spec.name] = old_api
    spec.loader.exec_module(old_api)
    warnings.simplefilter("ignore")
    cfg = SolverConfig(method="full", n_grains=args.grains, burn_in_grains=1.0, max_iter=3, min_iter=3, n_avg=1)
    rng = np.random.default_rng(1)
    solver = METHODS["full"].build(Scene(), cfg, rng)
    res = FixedPointDriver(solver, cfg).run(cfg.start, rng)
    state, samples = res.state, []
    for _ in range(4):
        state, s, _ = solver.step(state, rng)
        samples.append(s)

    def old_concatenate(parts):
        out = GrainSample.concatenate(parts)
        out.loads = None  # the old concatenation carried no loads
        return out

    for _ in range(2):
        for label, conc, check in (("old", old_concatenate, old_api._check_result),
                                   ("new", GrainSample.concatenate, api._check_result)):
            w0, c0 = time.perf_counter(), time.process_time()
            pooled = conc(samples)
            w1, c1 = time.perf_counter(), time.process_time()
            res.pooled, res.status = pooled, "converged"
            check(res, Scene(), solver)
            w2, c2 = time.perf_counter(), time.process_time()
            print(f"{label}: concatenate {w1 - w0:.2f} s (CPU {c1 - c0:.2f}), checks {w2 - w1:.2f} s "
                  f"(CPU {c2 - c1:.2f})", flush=True)
            del pooled
    return 0


if __name__ == "__main__":
    sys.exit(main())
