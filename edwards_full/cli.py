"""Command line: ``edwards-full`` and ``python -m edwards_full`` (the same CLI).

    edwards-full solve --method msa-1|msa-2|full --protocol exact|paper --grains N --seed S
                       --out FILE.nc [--scene SCENE.json] [--figures DIR] [--k K] [--start LAW|FILE.nc]
                       [--checkpoint FILE.nc] [--resume FILE.nc] [--format png|pdf|svg] [--dpi DPI] [--quiet]
    edwards-full scene --default
    edwards-full main [--out DIR] [--grains N] [--seed S] [--format png|pdf|svg] [--dpi DPI]
    edwards-full --version
    edwards-full sample SOLUTION.nc --grains N --seed S --stat NAME [--stat NAME ...] --out STATS.nc

Bad arguments exit with status 2 and one line naming the problem, before any computation
(every method rule included: :meth:`edwards_full.solver.Solver.check`).  A new subcommand is one
function here, registered with :func:`command` (its arguments beside it); all argparse lives in
this module.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from .errors import ConfigError, NonConvergenceWarning, SamplingError, SceneError, SolverFailure, UsageError

#: the main job: the MSTE beside the full solver, on the paper's scene
MAIN_METHODS = ("msa-1", "full")

__all__ = ["main", "build_parser", "sample_command", "COMMANDS", "command", "arg"]


@dataclass(frozen=True)
class Command:
    """One subcommand: its name, one-line help, its arguments (``arg(...)``) and the function that runs it."""

    name: str
    help: str
    arguments: tuple
    run: Callable[[argparse.Namespace], int]


#: every subcommand, by name, in the order ``--help`` lists them
COMMANDS: dict[str, Command] = {}


def arg(*flags: str, **kw) -> tuple:
    """One argument of a command, as for ``argparse.ArgumentParser.add_argument`` (``choices`` may be a
    callable, evaluated when the parser is built: e.g. the method registry)."""
    return flags, kw


def command(name: str, help: str, *arguments: tuple):
    """Decorator: register ``fn(args) -> exit status`` as subcommand ``name`` (a new command is one function)."""
    def deco(fn):
        COMMANDS[name] = Command(name, help, arguments, fn)
        return fn

    return deco


def _methods() -> list[str]:
    from .solver import METHODS

    return list(METHODS)


def _progress_printer(label: str, quiet: bool):
    if quiet:
        return None
    stream = sys.stderr

    def show(it: int, h: dict) -> None:
        r, fl = h["residual"][-1], h["noise_floor"][-1]
        lag = h["residual_lag"][-1]
        bits = [f"[{label}] iter {it:3d}", f"residual {r:7.4f}" if r == r else "residual     -  ",
                f"lag {lag:7.4f}" if lag == lag else "lag     -  ", f"floor {fl:6.4f}",
                f"ESS {h['ess'][-1]:5.3f}", f"{h['wall_time'][-1]:6.1f} s"]
        jump = h.get("extrapolation", [0.0])[-1]
        if jump > 0:
            bits.append(f"extrapolated x{jump:.2f}")
        stream.write("  ".join(bits) + "\n")
        stream.flush()

    return show


def _load_scene(path: str | None, protocol: str):
    from .scene import Scene, SceneError

    if path is None:
        return Scene(protocol=protocol)
    p = Path(path)
    if not p.exists():
        raise UsageError(f"scene file {p} does not exist")
    try:
        scene = Scene.from_json(p.read_text())
    except SceneError as err:
        raise UsageError(f"bad scene in {p}: {err}") from None
    return scene.replace(protocol=protocol)


def _config(args, method: str, scene):
    """The settings of ``args`` for ``method``, every rule of the method on ``scene`` checked (one line)."""
    from .config import SolverConfig
    from .solver import check_method

    kw = dict(method=method, n_grains=args.grains)
    if getattr(args, "k", None) is not None:
        kw["k"] = args.k
    if getattr(args, "max_iter", None) is not None:
        kw["max_iter"] = args.max_iter
    if getattr(args, "start", None) and not str(args.start).endswith(".nc"):
        kw["start"] = args.start
    try:
        config = SolverConfig(**kw)
        check_method(scene, config)
    except (ConfigError, SceneError) as err:
        raise UsageError(str(err)) from None
    return config


#: the figures' arguments (solve, main): format and resolution
FIGURE_ARGS = (arg("--format", default="png", choices=["png", "pdf", "svg"], dest="fig_format",
                   help="format of the figures (default png)"),
               arg("--dpi", type=float, default=None, help="resolution of the figures (default 120)"))


def _figure_options(args) -> dict:
    """``fmt`` and ``dpi`` of the figures, checked before any work (one line, exit 2)."""
    dpi = getattr(args, "dpi", None)
    if dpi is not None and not (math.isfinite(dpi) and 10 <= dpi <= 2400):
        raise UsageError(f"--dpi must be in [10, 2400], got {dpi:g}")
    return {"fmt": getattr(args, "fig_format", "png"), "dpi": dpi}


def _run_solve(scene, cfg, seed: int, out: Path, figures: Path | None, quiet: bool, start=None,
               checkpoint=None, resume=None, label: str | None = None, figure_options: dict | None = None):
    """Solve, write the file (also when interrupted or failed), make figures; returns the Solution."""
    from .api import solve

    label = label or cfg.method
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", NonConvergenceWarning)
        try:
            sol = solve(scene, cfg, seed, start=start, progress=_progress_printer(label, quiet),
                        checkpoint=checkpoint, resume=resume)
        except (ConfigError, SceneError) as err:  # a rule only the drawn grains can break (before iterating)
            raise UsageError(str(err)) from None
        except SolverFailure as err:
            sys.stderr.write(f"edwards-full: {err}\n")
            partial = err.solution
            if partial is not None and partial.result.pooled is not None:
                partial.to_netcdf(out)
                sys.stderr.write(f"edwards-full: wrote what was computed to {out} (converged = 0)\n")
            raise
    for w in caught:
        sys.stderr.write(f"edwards-full: warning: {w.message}\n")
    sol.to_netcdf(out)
    if not quiet:
        sys.stderr.write(f"[{label}] {sol.result.message}; wrote {out} ({time.perf_counter() - t0:.1f} s)\n")
    if figures is not None:
        from .plots import plot_solution

        plot_solution(sol.dataset, figures, **(figure_options or {}))
    return sol


@command("solve", "solve one scene by one method, write a NetCDF solution",
         arg("--method", default="full", choices=_methods),
         arg("--protocol", default="exact", choices=["exact", "paper"]),
         arg("--grains", type=int, default=250_000),
         arg("--seed", type=int, default=0),
         arg("--out", required=True),
         arg("--scene", default=None, help="JSON file with the scene's fields (see `scene --default`)"),
         arg("--figures", default=None, help="directory for the figures"),
         arg("--k", type=int, default=None, help="candidate loads per grain (full solver)"),
         arg("--max-iter", type=int, default=None, dest="max_iter"),
         arg("--start", default=None, help="start law (exponential, uniform, half-normal) or a solution .nc"),
         arg("--checkpoint", default=None, help="write a resumable checkpoint here every 5 iterations"),
         arg("--resume", default=None, help="resume from this checkpoint"),
         *FIGURE_ARGS,
         arg("--quiet", action="store_true"))
def _cmd_solve(args) -> int:
    from .io import check_writable, read

    scene = _load_scene(args.scene, args.protocol)
    cfg = _config(args, args.method, scene)
    figure_options = _figure_options(args)
    if args.seed < 0:
        raise UsageError(f"--seed must be >= 0, got {args.seed}")
    try:
        out = check_writable(args.out)
        if args.figures:
            Path(args.figures).mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise UsageError(str(err)) from None
    start = None
    if args.start and str(args.start).endswith(".nc"):
        try:
            start = read(args.start)
        except ValueError as err:
            raise UsageError(str(err)) from None
    _run_solve(scene, cfg, args.seed, out, Path(args.figures) if args.figures else None, args.quiet,
               start=start, checkpoint=args.checkpoint, resume=args.resume, figure_options=figure_options)
    return 0


@command("scene", "print a scene as JSON", arg("--default", action="store_true", help="the paper's scene"))
def _cmd_scene(args) -> int:
    from .scene import Scene

    print(Scene().to_json() if args.default else Scene().to_json())
    return 0


@command("main", "the main job: full solve of the paper's scene with the MSTE beside it",
         arg("--out", default="out"),
         arg("--grains", type=int, default=250_000),
         arg("--seed", type=int, default=0),
         *FIGURE_ARGS,
         arg("--quiet", action="store_true"))
def _cmd_main(args) -> int:
    """The README's main job: the paper's scene by the full solver, with the MSTE beside it."""
    from .io import check_writable
    from .plots import plot_overlay
    from .scene import Scene

    outdir = Path(args.out)
    try:
        outdir.mkdir(parents=True, exist_ok=True)
        check_writable(outdir / "full.nc")
    except OSError as err:
        raise UsageError(str(err)) from None
    scene = Scene()
    configs = {method: _config(args, method, scene) for method in MAIN_METHODS}  # every rule before any work
    figure_options = _figure_options(args)
    t0 = time.perf_counter()
    sols = {}
    for method, cfg in configs.items():
        sols[method] = _run_solve(scene, cfg, args.seed, outdir / f"{method}.nc", outdir / f"figures_{method}",
                                  args.quiet, figure_options=figure_options)
    plot_overlay({m: s.dataset for m, s in sols.items()}, outdir / "figures_overlay", **figure_options)
    if not args.quiet:
        for m, s in sols.items():
            ds = s.dataset
            sys.stderr.write(f"[{m}] P_f(0) = {float(ds.P_f[0]):.3f}, tail decay {float(ds.fit_tail_decay):.3f}, "
                             f"<F>(t=1) = {float(ds.mean_F_t1):.3f}, lambda_x = {ds.attrs['lambda_x']:.4f}\n")
        sys.stderr.write(f"main job done in {time.perf_counter() - t0:.1f} s; outputs in {outdir}\n")
    return 0


@command("sample", "stream grains from a converged solution into histograms",
         arg("solution"),
         arg("--grains", type=int, required=True),
         arg("--seed", type=int, default=0),
         arg("--stat", action="append", required=True),
         arg("--out", required=True),
         arg("--chunk", type=int, default=100_000),
         arg("--candidates", type=int, default=None,
             help="candidate loads per grain, full solutions (default 8; jackknifed weights)"),
         arg("--threads", type=int, default=None,
             help="in process: chunks at once (default: the usable cores; the result does not change)"),
         arg("--workers", type=int, default=None),
         arg("--scheduler", default=None),
         arg("--quiet", action="store_true"))
def _cmd_sample(args) -> int:
    return sample_command(args, UsageError)


def _sample_progress_printer(stream=None):
    stream = stream or sys.stderr
    tty = hasattr(stream, "isatty") and stream.isatty()
    every = 0.5 if tty else 10.0
    last = [-1e9]

    def show(done: int, total: int, elapsed: float) -> None:
        now = time.perf_counter()
        if done < total and now - last[0] < every:
            return
        last[0] = now
        rate = done / elapsed if elapsed > 0 else float("nan")
        left = (total - done) / rate if rate > 0 else float("nan")
        eta = f"{left:7.0f} s" if math.isfinite(left) else "      - "
        line = (f"[sample] {done:>13,d} / {total:,d} grains  {100.0 * done / total:5.1f} %  "
                f"{rate:12,.0f} grains/s  ETA {eta}  ({elapsed:.1f} s)")
        stream.write(("\r" + line) if tty else (line + "\n"))
        if tty and done >= total:
            stream.write("\n")
        stream.flush()

    return show


def sample_command(args, usage_error) -> int:
    """``edwards-full sample``: validate everything, sample, write the statistics (also after Ctrl-C)."""
    from .io import NotASolutionError, check_writable, read, write
    from .sampling import check_count, check_stats, law_from_dataset, need_dask, sample

    try:
        n = check_count("--grains", args.grains, 1)
        chunk = check_count("--chunk", args.chunk, 1)
        cand = getattr(args, "candidates", None)
        if cand is not None:
            check_count("--candidates", cand, 2)
        threads = getattr(args, "threads", None)
        if threads is not None:
            check_count("--threads", threads, 1)
        seed = check_count("--seed", args.seed, 0)
        names = check_stats(args.stat)
        if args.workers is not None and args.scheduler is not None:
            raise SamplingError("give --workers or --scheduler, not both")
        if args.workers is not None:
            check_count("--workers", args.workers, 1)
            need_dask()
        if args.scheduler is not None:
            need_dask()
    except SamplingError as err:
        raise usage_error(str(err)) from None
    try:
        out = check_writable(args.out)
    except OSError as err:
        raise usage_error(str(err)) from None
    try:
        ds = read(args.solution)
    except NotASolutionError as err:
        raise usage_error(str(err)) from None
    try:
        law_from_dataset(ds)
    except SamplingError as err:
        raise usage_error(f"{args.solution}: {err}") from None
    quiet = bool(getattr(args, "quiet", False))
    if not int(ds.attrs.get("converged", 1)) and not quiet:
        sys.stderr.write(f"edwards-full: warning: {args.solution} is marked converged = 0 (not a fixed point)\n")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        try:
            res = sample(ds, n, seed, stats=names, chunk=chunk, workers=args.workers, scheduler=args.scheduler,
                         progress=None if quiet else _sample_progress_printer(), candidates=cand,
                         threads=threads)
        except SamplingError as err:  # e.g. no scheduler at --scheduler ADDRESS
            raise usage_error(str(err)) from None
    res.attrs["source_solution"] = str(args.solution)
    write(res, out)
    if not quiet:
        tag = " (partial: interrupted)" if res.attrs["partial"] else ""
        sys.stderr.write(f"[sample] {res.attrs['n_grains_done']:,d} grains in {res.attrs['wall_time']:.1f} s "
                         f"({res.attrs['executed_on']}); wrote {out}{tag}\n")
        if res.attrs["solver_warnings"]:
            sys.stderr.write(f"edwards-full: warning: {res.attrs['solver_warnings']}\n")
    return 130 if res.attrs["partial"] else 0


class _Parser(argparse.ArgumentParser):
    """argparse, but a bad argument is one line (no usage dump) and exit status 2."""

    def error(self, message: str):  # type: ignore[override]
        raise UsageError(message)


def build_parser() -> argparse.ArgumentParser:
    """The parser of every command in :data:`COMMANDS`."""
    from . import __version__

    p = _Parser(prog="edwards-full", description=__doc__.split("\n\n")[0])
    p.add_argument("--version", action="version", version=f"edwards-full {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for cmd in COMMANDS.values():
        sp = sub.add_parser(cmd.name, help=cmd.help)
        for flags, kw in cmd.arguments:
            sp.add_argument(*flags, **({k: v() if k == "choices" and callable(v) else v for k, v in kw.items()}))
        sp.set_defaults(func=cmd.run)
    return p


def main(argv: list[str] | None = None) -> int:
    from .provenance import command_line, invocation

    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        with invocation(command_line(argv)):  # every file written records this command line (history)
            return int(args.func(args) or 0)
    except UsageError as err:
        sys.stderr.write(f"edwards-full: error: {err}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("edwards-full: interrupted\n")
        return 130
    except SolverFailure:  # the numerics reported their own diagnostics (and wrote what was computed)
        return 3


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())


# -- sweep (issue 15) ------------------------------------------------------------------------------------
@command("sweep", "solve many scenes (a product grid or a list), resumable, in process or on Dask",
         arg("spec", help="the sweep specification (JSON: scene, config, seed, axes or points)"),
         arg("--out", required=True, help="the combined NetCDF file (points go to OUT.points/)"),
         arg("--workers", type=int, default=None, help="a dask.distributed LocalCluster of W one-thread workers"),
         arg("--scheduler", default=None, help="the address of a running Dask scheduler"),
         arg("--resume", action="store_true", help="continue: solve only the points without a file"),
         arg("--warm", action="store_true", help="start each point from its predecessor along the first axis"),
         arg("--figures", default=None, help="directory for the status and P_f(0) maps"),
         arg("--quiet", action="store_true"))
def _cmd_sweep(args) -> int:
    """``edwards-full sweep``: every check (the specification, every point, the executor) before any solve."""
    import numpy as np

    from .errors import SweepError
    from .sweep import load_spec, plot_sweep, points_dir, run_sweep

    if args.workers is not None and args.scheduler is not None:
        raise UsageError("give --workers or --scheduler, not both")
    try:
        if args.workers is not None or args.scheduler is not None:
            from .sampling import need_dask

            need_dask()
        if args.workers is not None and args.workers < 1:
            raise UsageError(f"--workers must be >= 1, got {args.workers}")
        spec = load_spec(args.spec)
        if args.figures:
            Path(args.figures).mkdir(parents=True, exist_ok=True)
    except (SweepError, SamplingError, OSError) as err:
        raise UsageError(str(err)) from None
    t0 = time.perf_counter()
    try:
        ds = run_sweep(spec, args.out, workers=args.workers, scheduler=args.scheduler, resume=args.resume,
                       warm=args.warm, progress=not args.quiet)
    except SweepError as err:
        raise UsageError(str(err)) from None
    except KeyboardInterrupt:
        sys.stderr.write(f"edwards-full: sweep interrupted; the finished points are in {points_dir(args.out)} "
                         "(--resume continues)\n")
        return 130
    if args.figures:
        plot_sweep(ds, args.figures)
    if not args.quiet:
        st = ds["status"].values.ravel()
        counts = ", ".join(f"{n} {s}" for s, n in zip(*np.unique(st.astype(str), return_counts=True)))
        sys.stderr.write(f"[sweep] {spec.n_points} points ({counts}) in {time.perf_counter() - t0:.1f} s; "
                         f"wrote {args.out}\n")
    return 0
