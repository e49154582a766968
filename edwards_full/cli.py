"""Command line: ``edwards-full`` and ``python -m edwards_full`` (the same CLI).

    edwards-full solve --method msa-1|msa-2|full --protocol exact|paper --grains N --seed S
                       --out FILE.nc [--scene SCENE.json] [--figures DIR] [--k K] [--start LAW|FILE.nc]
                       [--checkpoint FILE.nc] [--resume FILE.nc] [--max-iter N] [--format png|pdf|svg]
                       [--dpi DPI] [--quiet]
    edwards-full scene --default | SCENE.json
    edwards-full main [--out DIR] [--grains N] [--seed S] [--format png|pdf|svg] [--dpi DPI] [--serial]
    edwards-full --version
    edwards-full sample SOLUTION.nc --grains N --seed S --stat NAME [--stat NAME ...] --out STATS.nc
    edwards-full compare FORCES [FORCES ...] --solution SOL.nc [--solution SOL2.nc ...] --out CMP.nc
                         [--figures DIR] [--subset all|z4|z4-pairs]
    edwards-full packings --grains N --packings M --pressure P [--stress-ratio R] --seed S --out PACKINGS.nc
    edwards-full sweep SWEEP.json --out SWEEP.nc [--workers W | --scheduler ADDRESS] [--resume] [--warm]
                       [--figures DIR] [--quiet]

Bad arguments exit with status 2 and one line naming the problem, before any computation
(every method rule included: :meth:`edwards_full.solver.Solver.check`; the memory a run needs;
every output path, which may be none of the inputs).  Exit status: 0 done, 2 bad input, 3 the
numerics failed (what was computed is written beside the output, ``OUT.partial.nc``), 74 an output
could not be written (a full disk: nothing replaced), 130 Ctrl-C and 143 SIGTERM (what was computed
is written beside the output, ``OUT.partial.nc``; a good ``OUT`` is never replaced by a partial
one).  A new subcommand is one function here, registered with :func:`command` (its arguments beside it); all argparse lives in
this module.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from .errors import (INPUT_ERRORS, ConfigError, NonConvergenceWarning, OutputError, SamplingError, SceneError,
                     SolverFailure, UsageError)

#: exit status of a write that failed (a full disk): EX_IOERR of sysexits.h
EXIT_OUTPUT = 74

#: the main job: the MSTE beside the full solver, on the paper's scene
MAIN_METHODS = ("msa-1", "full")
#: the full solution's figures (plots.SOLUTION_FIGURE_NAMES) the main job's MSTE process draws with the
#: overlay, once its own are done and the full file is written; the main process draws the rest meanwhile
CHILD_FIGURES = ("px", "pst")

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


def _load_scene(path: str | None, protocol: str | None):
    """The scene of ``--scene`` (default: the paper's); ``--protocol``, where given, overrides the file's."""
    from .scene import Scene, SceneError

    if path is None:
        return Scene() if protocol is None else Scene(protocol=protocol)
    p = Path(path)
    if not p.exists():
        raise UsageError(f"scene file {p} does not exist")
    if not p.is_file():
        raise UsageError(f"scene file {p} is not a file")
    try:
        scene = Scene.from_json(p.read_bytes())
        return scene if protocol is None else scene.replace(protocol=protocol)
    except SceneError as err:
        raise UsageError(f"bad scene in {p}: {err}") from None
    except OSError as err:
        raise UsageError(f"cannot read scene file {p}: {err.strerror or err}") from None


def _seed(value, flag: str = "--seed") -> int:
    from .config import check_seed

    try:
        return check_seed(value, flag)
    except ConfigError as err:
        raise UsageError(str(err)) from None


def _config(args, method: str, scene):
    """The settings of ``args`` for ``method``, every rule of the method on ``scene`` checked (one line)."""
    from .config import SolverConfig
    from .solver import check_method

    kw = dict(method=method, n_grains=args.grains)
    if getattr(args, "k", None) is not None:
        kw["k"] = args.k
    if getattr(args, "max_iter", None) is not None:
        kw["max_iter"] = args.max_iter
        kw["min_iter"] = min(SolverConfig.min_iter, args.max_iter) if args.max_iter >= 1 else SolverConfig.min_iter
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


def partial_path(out: Path) -> Path:
    """Where an interrupted or failed run's result goes: beside ``out`` (``x.nc`` -> ``x.partial.nc``)."""
    out = Path(out)
    return out.with_name(out.stem + ".partial" + (out.suffix or ".nc"))


def _write_partial(sol, out: Path, why: str) -> None:
    """Write what was computed beside ``out`` (fits skipped: they may take long on an unconverged law)."""
    from .interrupts import skipping_fits

    if sol is None or not sol.result.pooled_parts():  # (without joining the pool: 800 MB at 250 000 grains)
        sys.stderr.write(f"edwards-full: {why}; nothing was computed to keep\n")
        return
    where = partial_path(out)
    try:
        with skipping_fits():
            sol.to_netcdf(where)
    except OutputError as err:
        sys.stderr.write(f"edwards-full: {why}; {err}\n")
        return
    kept = f"; {out} is unchanged" if out.exists() else ""
    sys.stderr.write(f"edwards-full: {why}; wrote what was computed to {where} (converged = "
                     f"{int(sol.result.converged)}, fits skipped){kept}\n")


def _run_solve(scene, cfg, seed: int, out: Path, figures: Path | None, quiet: bool, start=None,
               checkpoint=None, resume=None, label: str | None = None, figure_options: dict | None = None):
    """Solve, write the file, make figures; returns the Solution.

    Interrupted (Ctrl-C, SIGTERM) or failed: what was computed goes beside ``out``
    (:func:`partial_path`) and KeyboardInterrupt / SolverFailure is raised on.
    """
    from .api import solve
    from .interrupts import Terminated

    label = label or cfg.method
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", NonConvergenceWarning)
        try:
            sol = solve(scene, cfg, seed, start=start, progress=_progress_printer(label, quiet),
                        checkpoint=checkpoint, resume=resume)
        except INPUT_ERRORS as err:  # a rule only the drawn grains can break (before iterating)
            raise UsageError(str(err)) from None
        except SolverFailure as err:
            sys.stderr.write(f"edwards-full: {err}\n")
            _write_partial(err.solution, out, "the solve failed")
            raise
    for w in caught:
        if sol.result.status != "interrupted":
            sys.stderr.write(f"edwards-full: warning: {w.message}\n")
    if sol.result.status == "interrupted":
        from .interrupts import received

        import signal as _signal

        name = "SIGTERM" if received() == _signal.SIGTERM else "Ctrl-C"
        _write_partial(sol, out, f"interrupted ({name}) at iteration {len(sol.result.history['residual'])}")
        raise Terminated() if name == "SIGTERM" else KeyboardInterrupt()
    try:
        sol.to_netcdf(out)
    except KeyboardInterrupt:  # Ctrl-C or SIGTERM while the outputs were built: the finished solve is kept
        _write_partial(sol, out, "interrupted while its file was written")
        raise
    if not quiet:
        sys.stderr.write(f"[{label}] {sol.result.message}; wrote {out} ({time.perf_counter() - t0:.1f} s)\n")
    if figures is not None:
        from .plots import plot_solution

        plot_solution(sol.dataset, figures, **(figure_options or {}))
    return sol


def _check_paths(outputs: dict, inputs: dict | None = None, directories: dict | None = None) -> dict:
    from .io import check_outputs

    try:
        return check_outputs(outputs, inputs, directories)
    except OSError as err:
        raise UsageError(str(err)) from None


@command("solve", "solve one scene by one method, write a NetCDF solution",
         arg("--method", default="full", choices=_methods),
         arg("--protocol", default=None, choices=["exact", "paper"],
             help="fabric protocol (default: the scene file's, else exact)"),
         arg("--grains", type=int, default=250_000),
         arg("--seed", type=int, default=0),
         arg("--out", required=True),
         arg("--scene", default=None, help="JSON file with the scene's fields (see `scene --default`)"),
         arg("--figures", default=None, help="directory for the figures"),
         arg("--k", type=int, default=None, help="candidate loads per grain (full solver)"),
         arg("--max-iter", type=int, default=None, dest="max_iter",
             help="iterations of the whole run (a resumed run counts those before its checkpoint)"),
         arg("--start", default=None, help="start law (exponential, uniform, half-normal) or a solution .nc"),
         arg("--checkpoint", default=None, help="write a resumable checkpoint here every 5 iterations"),
         arg("--resume", default=None, help="resume from this checkpoint (the same scene, settings and seed)"),
         *FIGURE_ARGS,
         arg("--quiet", action="store_true"))
def _cmd_solve(args) -> int:
    from .io import check_checkpoint, open_checkpoint, read, read_law

    seed = _seed(args.seed)
    scene = _load_scene(args.scene, args.protocol)
    cfg = _config(args, args.method, scene)
    figure_options = _figure_options(args)
    start_file = args.start if args.start and str(args.start).endswith(".nc") else None
    _check_paths({"--out": args.out, "--checkpoint": args.checkpoint},
                 {"--scene": args.scene, "--start": start_file}, {"--figures": args.figures})
    if args.resume is not None:  # --checkpoint may be the --resume file (it goes on), --out may not
        _check_paths({"--out": args.out}, {"--resume": args.resume})
        try:
            check_checkpoint(open_checkpoint(args.resume), args.resume, scene, cfg, seed)
        except INPUT_ERRORS as err:
            raise UsageError(str(err)) from None
    start = None
    if start_file is not None:
        try:
            start = read(start_file)
            read_law(start)  # its force law, read here rather than after the grains are drawn
        except (ValueError, KeyError, TypeError) as err:
            raise UsageError(f"--start {start_file}: {err}") from None
    _run_solve(scene, cfg, seed, Path(args.out), Path(args.figures) if args.figures else None, args.quiet,
               start=start, checkpoint=args.checkpoint, resume=args.resume, figure_options=figure_options)
    return 0


@command("scene", "print a scene as JSON: the paper's (--default) or a file's, checked and completed",
         arg("file", nargs="?", default=None, help="a scene JSON file to check (every field printed)"),
         arg("--default", action="store_true", help="the paper's scene (every field at its default)"))
def _cmd_scene(args) -> int:
    from .scene import Scene

    if args.default and args.file:
        raise UsageError("give a scene file or --default, not both")
    if not args.default and not args.file:
        raise UsageError("give a scene file to check, or --default for the paper's scene")
    scene = Scene() if args.default else _load_scene(args.file, None)
    print(scene.to_json())
    return 0


def _main_child(scene, cfg, seed: int, out: Path, figures: Path, quiet: bool, figure_options: dict,
                invocation_text: str, jobs=None) -> None:
    """The MSTE of the main job in its own process (:func:`_child_context`): solve, file, figures; exits 0,
    3 or 130/143.

    Its own process, not a thread: warnings, signals and the kernels' thread pool are per process, and
    a Ctrl-C reaches both processes (each writes what it computed).  Then, given ``jobs`` (a queue),
    it waits for the full solver's file and draws the figures of it named there (``only``) and the
    overlay, while the main process draws the others.
    """
    from .interrupts import exit_status, terminate_as_interrupt
    from .provenance import invocation

    terminate_as_interrupt()
    try:
        with invocation(invocation_text):
            sol = _run_solve(scene, cfg, seed, out, figures, quiet, figure_options=figure_options)
            job = _next_job(jobs) if jobs is not None else None
            if job is not None:  # the full file is written: its share of the figures, and the overlay
                from .io import read
                from .plots import plot_overlay, plot_solution

                full_path, full_figures, overlay, only = job
                full = read(full_path)
                plot_solution(full, full_figures, only=only, **figure_options)
                datasets = {cfg.method: sol.dataset, "full": full}
                plot_overlay({m: datasets[m] for m in MAIN_METHODS}, overlay, **figure_options)
    except KeyboardInterrupt as err:
        sys.exit(exit_status(err))
    except SolverFailure:
        sys.exit(3)


def _next_job(jobs):
    """The next item of ``jobs``, or None once the process that started this one is gone (killed: no
    file will come, and this process must not wait for ever)."""
    import queue

    parent = os.getppid()
    while True:
        try:
            return jobs.get(timeout=1.0)
        except queue.Empty:
            if os.getppid() != parent:
                return None


def _child_context():
    """How the main job starts the MSTE's process: fork on Linux while this process has no other thread
    and has run no parallel kernel (the child starts with every module imported: measured 0.7-1.3 s of
    the job's 17-19 s, the child's 2.5 s of imports no longer beside the full solve), else spawn."""
    import multiprocessing
    import threading

    from . import _kernels

    if sys.platform.startswith("linux") and threading.active_count() == 1 and not _kernels.threads_started():
        return multiprocessing.get_context("fork")
    return multiprocessing.get_context("spawn")


@command("main", "the main job: full solve of the paper's scene with the MSTE beside it",
         arg("--out", default="out"),
         arg("--grains", type=int, default=250_000),
         arg("--seed", type=int, default=0),
         *FIGURE_ARGS,
         arg("--serial", action="store_true",
             help="solve the MSTE after the full solver in this process (default: beside it, in a second process)"),
         arg("--quiet", action="store_true"))
def _cmd_main(args) -> int:
    """The README's main job: the paper's scene by the full solver, with the MSTE beside it.

    The MSTE runs in a second process while the full solver runs here: the full solve keeps about 1.7
    of two cores busy on average (its serial parts: the density, the driver), so the MSTE's solve,
    file and figures fit beside it; when the full file is written, that process draws the overlay and
    :data:`CHILD_FIGURES` of the full solution while this one draws the rest.  Both write the files a
    serial run (``--serial``) writes, bit for bit (the kernels' sums do not depend on the threads they
    run on).
    """
    from .io import read
    from .plots import SOLUTION_FIGURE_NAMES, plot_overlay, plot_solution  # before the fork: the child has them
    from .provenance import current_invocation
    from .scene import Scene

    seed = _seed(args.seed)
    outdir = Path(args.out)
    scene = Scene()
    configs = {method: _config(args, method, scene) for method in MAIN_METHODS}  # every rule before any work
    figure_options = _figure_options(args)
    _check_paths({}, None, {"--out": outdir})
    try:
        outdir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise UsageError(f"cannot create --out {outdir}: {err.strerror or err}") from None
    _check_paths({f"{m}.nc": outdir / f"{m}.nc" for m in MAIN_METHODS}, None,
                 {f"figures_{m}": outdir / f"figures_{m}" for m in (*MAIN_METHODS, "overlay")})
    t0 = time.perf_counter()
    paths = {m: (outdir / f"{m}.nc", outdir / f"figures_{m}") for m in MAIN_METHODS}
    beside = [m for m in MAIN_METHODS if m != "full"] if not args.serial else []
    ctx = _child_context()
    jobs = ctx.Queue() if beside else None
    children = {m: ctx.Process(
        target=_main_child, args=(scene, configs[m], seed, *paths[m], args.quiet, figure_options,
                                  current_invocation() or "", jobs), name=f"edwards-full main {m}") for m in beside}
    if beside:
        # two processes share the cores: OpenMP's idle threads sleep at once instead of spinning through the
        # serial parts (read when the kernels' first parallel call loads libgomp, so before any; a user's
        # setting stands).  Measured: 15.3-16.1 s against 15.9-16.8 s wall, 1.8 s less CPU, 3 pairs; a lone
        # solve is 0.2-0.5 s slower so (the threads' wake-up), hence here only
        os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    sys.stdout.flush()
    sys.stderr.flush()  # a forked child must not write this process's buffered text again
    for child in children.values():
        child.start()
    datasets = {}
    try:
        for method in MAIN_METHODS:
            if method not in children:
                out, figures = paths[method]
                datasets[method] = _run_solve(scene, configs[method], seed, out, None if children else figures,
                                              args.quiet, figure_options=figure_options).dataset
        if children:  # the full file is written: the MSTE's process draws the overlay and a share of its figures
            jobs.put((*paths["full"], outdir / "figures_overlay", CHILD_FIGURES))
            jobs.close()
            plot_solution(datasets["full"], paths["full"][1],
                          only=[n for n in SOLUTION_FIGURE_NAMES if n not in CHILD_FIGURES], **figure_options)
        for method, child in children.items():
            child.join()
            if child.exitcode != 0:
                sys.stderr.write(f"edwards-full: the {method} solve ended with status {child.exitcode}\n")
                return child.exitcode if child.exitcode in (3, 130, 143) else 1
            datasets[method] = read(paths[method][0])
    except BaseException:  # Ctrl-C, SIGTERM, a failure: the MSTE's process stops too (and keeps its part)
        for child in children.values():
            if child.is_alive():
                child.terminate()
            child.join(60)
        raise
    datasets = {m: datasets[m] for m in MAIN_METHODS}  # the legend's order
    if not children:
        plot_overlay(datasets, outdir / "figures_overlay", **figure_options)
    if not args.quiet:
        for m, ds in datasets.items():
            f0 = float(ds.f[0])
            p0 = float(ds.fit_chicago_P0) if "fit_chicago_P0" in ds else float("nan")
            sys.stderr.write(f"[{m}] P_f(0) = {p0:.3f} (the chicago fit's, extrapolated to f = 0; first bin "
                             f"P_f({f0:.3g}) = {float(ds.P_f[0]):.3f}), tail decay {float(ds.fit_tail_decay):.3f}, "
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
    """``edwards-full sample``: validate everything, sample, write the statistics.

    Interrupted (Ctrl-C, SIGTERM): the chunks finished are written beside ``--out``
    (``OUT.partial.nc``), exit status 130 / 143.
    """
    from .interrupts import exit_status
    from .io import NotASolutionError, read, write
    from .resources import check_memory
    from .sampling import check_count, check_stats, law_from_dataset, need_dask, sample
    from .solver import solver_class

    try:
        n = check_count("--grains", args.grains, 1)
        chunk = check_count("--chunk", args.chunk, 1)
        cand = getattr(args, "candidates", None)
        if cand is not None:
            check_count("--candidates", cand, 2)
        threads = getattr(args, "threads", None)
        if threads is not None:
            check_count("--threads", threads, 1)
        seed = _seed(args.seed)
        names = check_stats(args.stat)
        if args.workers is not None and args.scheduler is not None:
            raise SamplingError("give --workers or --scheduler, not both")
        if args.workers is not None:
            check_count("--workers", args.workers, 1)
            need_dask()
        if args.scheduler is not None:
            need_dask()
            _check_address(args.scheduler)
    except SamplingError as err:
        raise usage_error(str(err)) from None
    try:
        from .io import check_outputs

        out = check_outputs({"--out": args.out}, {"solution": args.solution})["--out"]
    except OSError as err:
        raise usage_error(str(err)) from None
    try:
        ds = read(args.solution)
    except NotASolutionError as err:
        raise usage_error(str(err)) from None
    try:
        law = law_from_dataset(ds)
        cls = solver_class(law.method)
        k = cand if cand is not None else 8
        per_chunk = cls.memory_estimate(law.scene, law.config.replace(n_grains=min(chunk, n), n_avg=1, k=k))
        at_once = 1 if (args.workers or args.scheduler) else (threads or max(1, min(os.cpu_count() or 1, -(-n // chunk))))
        check_memory(per_chunk * at_once, f"sampling chunks of {min(chunk, n):,d} grains ({at_once} at once)",
                     "use a smaller --chunk")
    except (SamplingError, ConfigError) as err:
        raise usage_error(f"{args.solution}: {err}") from None
    quiet = bool(getattr(args, "quiet", False))
    if not int(law.source.get("converged", 1)) and not quiet:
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
    partial = bool(res.attrs["partial"])
    where = partial_path(out) if partial else out
    write(res, where)
    if partial:
        kept = f"; {out} is unchanged" if out.exists() else ""
        sys.stderr.write(f"edwards-full: interrupted: wrote the {res.attrs['n_grains_done']:,d} grains sampled to "
                         f"{where}{kept}\n")
    elif not quiet:
        sys.stderr.write(f"[sample] {res.attrs['n_grains_done']:,d} grains in {res.attrs['wall_time']:.1f} s "
                         f"({res.attrs['executed_on']}); wrote {out}\n")
    if res.attrs["solver_warnings"] and not quiet:
        sys.stderr.write(f"edwards-full: warning: {res.attrs['solver_warnings']}\n")
    return exit_status() if partial else 0


def _check_address(address: str) -> None:
    """A Dask scheduler address (``tcp://host:port``, ``host:port``), checked before any work."""
    import re

    if not re.fullmatch(r"([a-z][a-z0-9+.-]*://)?[A-Za-z0-9_.\-\[\]:]+:\d{1,5}", address.strip()):
        raise SamplingError(f"--scheduler {address!r} is not a scheduler address (tcp://HOST:PORT)")


# -- measured forces: compare (edwards_full.compare) ------------------------------------------------------
def _parse_columns(text: str | None) -> dict | None:
    if not text:
        return None
    out = {}
    for part in text.split(","):
        key, sep, val = part.partition("=")
        if not sep or key.strip() not in ("f", "fx", "fy", "theta", "i", "j", "packing"):
            raise UsageError(f"--columns wants KEY=COLUMN pairs with KEY in f, fx, fy, theta, i, j, packing; got {part!r}")
        out[key.strip()] = val.strip()
    return out


@command("compare", "hold measured contact forces against solutions (L1, KS, weak forces, tail; bootstrap)",
         arg("forces", nargs="+", help="contact files: CSV, LAMMPS local dump or the package's NetCDF"),
         arg("--solution", action="append", required=True, help="a solution file (repeat for several)"),
         arg("--label", action="append", default=None, help="a label per --solution (default: its method)"),
         arg("--out", required=True),
         arg("--figures", default=None, help="directory for the figures"),
         arg("--subset", default="all", choices=["all", "z4", "z4-pairs"]),
         arg("--columns", default=None, help="LAMMPS dump columns, e.g. f=c_2[2],i=c_1[1],j=c_1[2]"),
         arg("--boot", type=int, default=1000, help="bootstrap replicas"),
         arg("--seed", type=int, default=0),
         arg("--quiet", action="store_true"))
def _cmd_compare(args) -> int:
    from .compare import closest, compare, plot_comparison, solution_law
    from .contacts import ContactsError, read as read_contacts
    from .io import NotASolutionError, read, write

    if args.boot < 20:
        raise UsageError(f"--boot must be >= 20 for a 95 % interval, got {args.boot}")
    seed = _seed(args.seed)
    if args.label is not None and len(args.label) != len(args.solution):
        raise UsageError(f"{len(args.label)} --label for {len(args.solution)} --solution")
    # no output may be one of the inputs (a solution or a forces file) or another output (issue 14)
    inputs = {**{"FORCES" + (f" ({k + 1})" if k else ""): p for k, p in enumerate(args.forces)},
              **{"--solution" + (f" ({k + 1})" if k else ""): p for k, p in enumerate(args.solution)}}
    out = _check_paths({"--out": args.out}, inputs, {"--figures": args.figures})["--out"]
    try:
        if args.figures:
            Path(args.figures).mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise UsageError(str(err)) from None
    columns = _parse_columns(args.columns)
    try:
        data = [read_contacts(p, columns) for p in args.forces]
        for d in data:
            if args.subset != "all":
                d.coordination()  # the subsets need the grain ids: say so before any work
    except ContactsError as err:
        raise UsageError(str(err)) from None
    sols, sources = {}, {}
    for k, path in enumerate(args.solution):
        try:
            ds = read(path)
        except NotASolutionError as err:
            raise UsageError(str(err)) from None
        label = args.label[k] if args.label else ds.attrs["method"] + ("" if ds.attrs["method"] not in sols else f"-{k}")
        if label in sols:
            raise UsageError(f"two solutions labelled {label!r}: give --label")
        try:
            solution_law(ds, label)
        except ContactsError as err:
            raise UsageError(str(err)) from None
        sols[label], sources[label] = ds, str(path)
    try:
        res = compare(data, sols, subset=args.subset, n_boot=args.boot, seed=seed, sources=sources)
    except ContactsError as err:
        raise UsageError(str(err)) from None
    write(res, out)
    if args.figures:
        plot_comparison(res, args.figures)
    if not args.quiet:
        a = res.attrs
        sys.stderr.write(f"[compare] {a['n_contacts']:,d} contacts of {a['n_packings']} packings ({a['subset']}); "
                         f"P_f(f<0.1) = {float(res.P_small_data):.3f} [{float(res.P_small_data_lo):.3f}, "
                         f"{float(res.P_small_data_hi):.3f}], tail rate {float(res.tail_rate_data[0]):.3f}; "
                         f"L1 noise floor {float(res.L1_noise_floor):.4f}\n")
        for k, lab in enumerate(res.solution.values):
            sys.stderr.write(f"[compare] {lab}: L1 {float(res.L1[k]):.4f} [{float(res.L1_lo[k]):.4f}, "
                             f"{float(res.L1_hi[k]):.4f}] (excess {float(res.L1_excess[k]):+.4f}), KS "
                             f"{float(res.KS[k]):.4f}, P_f(f<0.1) {float(res.P_small_solution[k]):.3f}, tail "
                             f"{float(res.tail_rate_solution[k, 0]):.3f}\n")
        if len(sols) > 1:
            for stat in ("L1", "KS", "P_small", "tail"):
                best, margin = closest(res, stat)
                sys.stderr.write(f"[compare] closest by {stat}: {best} (by {margin:.1f} SE)\n")
        sys.stderr.write(f"[compare] wrote {out}\n")
    return 0


# -- jammed packings from LAMMPS (edwards_full.packings, extra [dem]) ---------------------------------------
@command("packings", "jammed packings from LAMMPS (O'Hern protocol), checked, as a contact file",
         arg("--grains", type=int, default=1000),
         arg("--packings", type=int, default=40),
         arg("--pressure", type=float, required=True, help="target pressure, units of the spring constant"),
         arg("--stress-ratio", type=float, default=1.0, dest="stress_ratio", help="target sigma_xx / sigma_yy"),
         arg("--seed", type=int, default=0),
         arg("--max-redraws", type=int, default=None, dest="max_redraws",
             help="packings allowed to fail before giving up (default: --packings)"),
         arg("--out", required=True),
         arg("--quiet", action="store_true"))
def _cmd_packings(args) -> int:
    from .errors import PackingError
    from .io import check_writable
    from .packings import PackingProtocol, load_lammps, make_packings

    _seed(args.seed)
    if args.packings < 1:
        raise UsageError(f"--packings must be >= 1, got {args.packings}")
    try:
        proto = PackingProtocol(n_grains=args.grains, pressure=args.pressure, stress_ratio=args.stress_ratio)
        out = check_writable(args.out)
        load_lammps()
    except (PackingError, OSError) as err:
        raise UsageError(str(err)) from None

    def show(seed, pk):
        if not args.quiet:
            tag = "kept" if pk.ok else f"REDRAWN ({pk.why})"
            sys.stderr.write(f"[packings] seed {seed}: p = {pk.pressure:.4g}, sxx/syy = {pk.stress[0] / pk.stress[1]:.3f}, "
                             f"Z = {pk.Z:.3f}, net force {pk.force_balance:.1e}, phi = {pk.packing_fraction:.4f}, "
                             f"{pk.n_minimisations} minimisations, {pk.seconds:.1f} s: {tag}\n")
            sys.stderr.flush()

    def keep(part):  # every packing kept is on disk at once (partial = 1 until the last)
        part.to_netcdf(out)

    try:
        contacts = make_packings(proto, args.packings, args.seed, max_redraws=args.max_redraws, progress=show,
                                 on_kept=keep)
    except PackingError as err:
        sys.stderr.write(f"edwards-full: {err}\n")
        return 3
    contacts.to_netcdf(out)
    if not args.quiet:
        m = contacts.meta
        sys.stderr.write(f"[packings] {contacts.n_packings} packings ({contacts.attrs['n_redrawn']} redrawn): Z "
                         f"{m['Z'].mean():.3f}, pressure error mean {m['pressure_error'].mean():.1e} worst "
                         f"{m['pressure_error'].max():.1e}, net force worst {m['force_balance'].max():.1e}, "
                         f"{m['packing_seconds'].mean():.1f} s a packing; wrote {out}\n")
    return 0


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
    from .interrupts import exit_status, terminate_as_interrupt
    from .provenance import command_line, invocation

    terminate_as_interrupt()  # SIGTERM (a batch scheduler's stop) is handled as Ctrl-C is
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        with invocation(command_line(argv)):  # every file written records this command line (history)
            return int(args.func(args) or 0)
    except UsageError as err:
        sys.stderr.write(f"edwards-full: error: {err}\n")
        return 2
    except INPUT_ERRORS as err:  # a rule met only once the inputs were read: still one line
        sys.stderr.write(f"edwards-full: error: {err}\n")
        return 2
    except OutputError as err:
        sys.stderr.write(f"edwards-full: error: {err}\n")
        return EXIT_OUTPUT
    except KeyboardInterrupt as err:
        sys.stderr.write("edwards-full: interrupted\n")
        return exit_status(err)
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
        _check_paths({"--out": args.out}, {"SWEEP.json": args.spec}, {"--figures": args.figures})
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
