"""Command line: ``edwards-full`` and ``python -m edwards_full`` (the same CLI).

    edwards-full solve --method msa-1|msa-2|full --protocol exact|paper --grains N --seed S
                       --out FILE.nc [--scene SCENE.json] [--figures DIR] [--k K] [--start LAW|FILE.nc]
                       [--checkpoint FILE.nc] [--resume FILE.nc] [--max-iter N] [--quiet]
    edwards-full scene --default | SCENE.json
    edwards-full main [--out DIR] [--grains N] [--seed S]
    edwards-full sample SOLUTION.nc --grains N --seed S --stat NAME [--stat NAME ...] --out STATS.nc

Bad arguments exit with status 2 and one line naming the problem, before any computation
(every method rule included: :meth:`edwards_full.solver.Solver.check`; the memory a run needs;
every output path, which may be none of the inputs).  Exit status: 0 done, 2 bad input, 3 the
numerics failed (what was computed is written beside the output, ``OUT.partial.nc``), 74 an output
could not be written (a full disk: nothing replaced), 130 Ctrl-C and 143 SIGTERM (what was computed
is written beside the output, ``OUT.partial.nc``; a good ``OUT`` is never replaced by a partial one).  A new subcommand is one
function here, registered with :func:`command` (its arguments beside it); all argparse lives in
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


def partial_path(out: Path) -> Path:
    """Where an interrupted or failed run's result goes: beside ``out`` (``x.nc`` -> ``x.partial.nc``)."""
    out = Path(out)
    return out.with_name(out.stem + ".partial" + (out.suffix or ".nc"))


def _write_partial(sol, out: Path, why: str) -> None:
    """Write what was computed beside ``out`` (fits skipped: they may take long on an unconverged law)."""
    from .interrupts import skipping_fits

    if sol is None or sol.result.pooled is None:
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
    sys.stderr.write(f"edwards-full: {why}; wrote what was computed to {where} (converged = 0, fits skipped)"
                     f"{kept}\n")


def _run_solve(scene, cfg, seed: int, out: Path, figures: Path | None, quiet: bool, start=None,
               checkpoint=None, resume=None, label: str | None = None):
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
    sol.to_netcdf(out)
    if not quiet:
        sys.stderr.write(f"[{label}] {sol.result.message}; wrote {out} ({time.perf_counter() - t0:.1f} s)\n")
    if figures is not None:
        from .plots import plot_solution

        plot_solution(sol.dataset, figures)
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
         arg("--quiet", action="store_true"))
def _cmd_solve(args) -> int:
    from .io import check_checkpoint, open_checkpoint, read, read_law

    seed = _seed(args.seed)
    scene = _load_scene(args.scene, args.protocol)
    cfg = _config(args, args.method, scene)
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
               start=start, checkpoint=args.checkpoint, resume=args.resume)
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


@command("main", "the main job: full solve of the paper's scene with the MSTE beside it",
         arg("--out", default="out"),
         arg("--grains", type=int, default=250_000),
         arg("--seed", type=int, default=0),
         arg("--quiet", action="store_true"))
def _cmd_main(args) -> int:
    """The README's main job: the paper's scene by the full solver, with the MSTE beside it."""
    from .plots import plot_overlay
    from .scene import Scene

    seed = _seed(args.seed)
    outdir = Path(args.out)
    scene = Scene()
    configs = {method: _config(args, method, scene) for method in MAIN_METHODS}  # every rule before any work
    _check_paths({}, None, {"--out": outdir})
    try:
        outdir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise UsageError(f"cannot create --out {outdir}: {err.strerror or err}") from None
    _check_paths({f"{m}.nc": outdir / f"{m}.nc" for m in MAIN_METHODS}, None,
                 {f"figures_{m}": outdir / f"figures_{m}" for m in (*MAIN_METHODS, "overlay")})
    t0 = time.perf_counter()
    sols = {}
    for method, cfg in configs.items():
        sols[method] = _run_solve(scene, cfg, seed, outdir / f"{method}.nc", outdir / f"figures_{method}",
                                  args.quiet)
    plot_overlay({m: s.dataset for m, s in sols.items()}, outdir / "figures_overlay")
    if not args.quiet:
        for m, s in sols.items():
            ds = s.dataset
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


class _Parser(argparse.ArgumentParser):
    """argparse, but a bad argument is one line (no usage dump) and exit status 2."""

    def error(self, message: str):  # type: ignore[override]
        raise UsageError(message)


def build_parser() -> argparse.ArgumentParser:
    """The parser of every command in :data:`COMMANDS`."""
    p = _Parser(prog="edwards-full", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for cmd in COMMANDS.values():
        sp = sub.add_parser(cmd.name, help=cmd.help)
        for flags, kw in cmd.arguments:
            sp.add_argument(*flags, **({k: v() if k == "choices" and callable(v) else v for k, v in kw.items()}))
        sp.set_defaults(func=cmd.run)
    return p


def main(argv: list[str] | None = None) -> int:
    from .interrupts import exit_status, terminate_as_interrupt

    terminate_as_interrupt()  # SIGTERM (a batch scheduler's stop) is handled as Ctrl-C is
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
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
