"""Bad input and faults against the command line: one case list, run against a tree, one row per case.

    python -m studies.robustness_table --tree /work/main --mode subprocess --out before.json
    python -m studies.robustness_table --tree . --out after.json --markdown data/robustness.md --before before.json

Every case runs ``edwards-full ARGS`` in a fresh directory holding only its inputs, and is judged:

- ``handled``: exit status 2 (74 where an output cannot be written: a full disk), exactly one line on stderr (``edwards-full: error: ...``) that names the
  problem (one of the case's words), no traceback, every input unchanged (SHA-256 before and after),
  nothing new written in the directory (no output, no ``.part``);
- ``ok``: a case that must run (``expect="run"``) did, and its check passed;
- ``traceback``, ``destroyed input`` (an input changed or vanished), ``wrote output``, ``hang`` (past the
  case's time limit), ``wrong`` (a run case's check failed), ``exit N``: the ways a case fails.

Two ways to run a case (``--mode``): ``subprocess`` starts ``python -m edwards_full`` for every case
(about 3 s of imports each: the column of a tree as a user meets it); ``fork`` imports the package once
in a fresh interpreter (a *zygote* that never computes) and forks a child per case that calls
``edwards_full.cli.main`` exactly as ``python -m edwards_full`` does (an uncaught exception prints its
traceback and exits 1).  tests/test_robustness.py runs the cases by ``fork``; both modes give the same
rows (checked on this list, data/robustness.md).

Cases that need an unwritable path run as user ``nobody`` (root may write anywhere); in subprocess
mode that needs an interpreter user nobody can run (else the row says ``skipped``).  numba's cache
goes to a temporary directory (``--isolated-cache``, always in subprocess mode) where the tree
under test must not be written to.  Every case runs under an address-space limit (``MEMORY_LIMIT``) so that
a tree which tries to allocate a billion grains fails fast instead of exhausting the machine.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

#: address-space limit of every case (bytes): a tree that allocates for 10^9 grains meets it at once
MEMORY_LIMIT = 8 << 30
NOBODY = 65534
#: multiplies every case's time limit (a loaded machine: ``--timeout-scale``)
TIMEOUT_SCALE = 1.0


# -- the cases -------------------------------------------------------------------------------------------
@dataclass
class Case:
    """One bad input or fault.

    Attributes
    ----------
    name : str
        Short and unique (the table's first column).
    argv : list of str
        The command line after ``edwards-full``; paths are relative to the case's directory.
    match : tuple of str
        The error line must contain one of these (case-insensitive).
    needs : tuple of str
        Fixture files copied into the case's directory (:func:`make_fixtures`).
    setup : callable, optional
        ``setup(directory)``: writes the case's own inputs.
    expect : {"refuse", "run"}
        ``refuse``: judged as described in the module docstring; ``run``: exit 0 and ``check``.
    check : callable, optional
        ``check(directory, result) -> str``: "" if right, else what is wrong (``run`` cases).
    as_nobody : bool
        Run as user ``nobody`` (unwritable paths mean something only then).
    fsize : int, optional
        File-size limit in bytes (a full disk).
    timeout : float
    group : str
        The issue's heading.
    """

    name: str
    argv: list[str]
    match: tuple[str, ...] = ()
    needs: tuple[str, ...] = ()
    setup: Callable[[Path], None] | None = None
    expect: str = "refuse"
    check: Callable[[Path, "Result"], str] | None = None
    as_nobody: bool = False
    fsize: int | None = None
    timeout: float = 60.0
    group: str = "already handled"
    allowed_new: tuple[str, ...] = ()
    rc: int = 2
    last_line: bool = False


@dataclass
class Result:
    rc: int | None
    stdout: str
    stderr: str
    wall: float
    timed_out: bool = False


SMALL = ["--grains", "500", "--seed", "1", "--quiet"]
MSA = ["solve", "--method", "msa-1"]
#: a scene-file case: small, so a tree that accepts the bad scene finishes soon
SC = ["solve", "--method", "msa-1", "--grains", "500", "--max-iter", "6", "--quiet", "--scene", "s.json"]
#: the checkpoint fixture's run; the resume cases change one thing of it
CK_RUN = ["solve", "--method", "msa-1", "--grains", "1000", "--seed", "1", "--quiet"]


def _write(name: str, content: str | bytes) -> Callable[[Path], None]:
    def setup(d: Path) -> None:
        p = d / name
        p.parent.mkdir(parents=True, exist_ok=True)
        (p.write_bytes if isinstance(content, bytes) else p.write_text)(content)
    return setup


def _scene(name: str, obj) -> Callable[[Path], None]:
    return _write(name, json.dumps(obj) if not isinstance(obj, str) else obj)


def _all(*setups) -> Callable[[Path], None]:
    def setup(d: Path) -> None:
        for s in setups:
            s(d)
    return setup


def _unwritable_dir(name: str) -> Callable[[Path], None]:
    def setup(d: Path) -> None:
        (d / name).mkdir()
        os.chmod(d / name, 0o555)
    return setup


def _a_directory(name: str) -> Callable[[Path], None]:
    def setup(d: Path) -> None:
        (d / name).mkdir()
    return setup


def _attr(path: str, name: str) -> Callable[[Path, Result], str]:
    def get(d: Path):
        import xarray as xr

        with xr.open_dataset(d / path) as ds:
            return ds.attrs.get(name)
    return get


def _check_protocol(d: Path, r: Result) -> str:
    got = _attr("d1.nc", "fabric_protocol")(d)
    return "" if got == "paper" else f"fabric_protocol = {got!r}, the scene file says paper"


def _check_wrote(name: str) -> Callable[[Path, Result], str]:
    def check(d: Path, r: Result) -> str:
        return "" if (d / name).exists() else f"{name} not written"
    return check


def _check_scene_flags(d: Path, r: Result) -> str:
    return "" if r.stdout.strip() and r.stdout != r.stderr else "no output"


CASES: list[Case] = [
    # -- already handled on main (kept so they stay handled) ------------------------------------------
    Case("unknown method", ["solve", "--method", "msa-3", "--out", "x.nc"], ("method",)),
    Case("zero grains", ["solve", "--grains", "0", "--out", "x.nc"], ("grains",)),
    Case("negative grains", ["solve", "--grains", "-3", "--out", "x.nc"], ("grains",)),
    Case("non-integer grains", ["solve", "--grains", "1e3", "--out", "x.nc"], ("grains", "int")),
    Case("missing output directory", ["solve", "--out", "nodir/x.nc"], ("does not exist", "nodir")),
    Case("full solver, paper protocol", ["solve", "--method", "full", "--protocol", "paper", "--out", "x.nc"],
         ("exact",)),
    Case("k = 0", ["solve", "--k", "0", "--out", "x.nc"], ("k must",)),
    Case("k = 1 (method rule)", ["solve", "--method", "full", "--k", "1", "--out", "x.nc"], ("k = 1",)),
    Case("msa-1 on a leaning fabric (method rule)", [*SC, "--out", "x.nc"], ("reflections",),
         setup=_scene("s.json", {"fabric": {"kind": "anisotropic", "epsilon": 0.3, "phi": 0.3}})),
    Case("negative seed", ["solve", "--seed", "-1", "--out", "x.nc"], ("seed",)),
    Case("main, zero grains", ["main", "--grains", "0", "--out", "."], ("grains",)),
    Case("scene: impossible exclusion", [*SC, "--out", "x.nc"], ("exclusion",),
         setup=_scene("s.json", {"fabric": {"exclusion": 2.0}})),
    Case("scene: not JSON", [*SC, "--out", "x.nc"], ("json",), setup=_write("s.json", "{fab")),
    Case("scene: unknown field", [*SC, "--out", "x.nc"], ("unknown",),
         setup=_scene("s.json", {"colour": 1})),
    Case("scene: missing file", [*MSA, "--scene", "absent.json", "--out", "x.nc"], ("absent.json",)),
    Case("scene: a list", [*SC, "--out", "x.nc"], ("object",), setup=_scene("s.json", [1, 2])),
    Case("scene: negative stress", [*SC, "--out", "x.nc"], ("stress",),
         setup=_scene("s.json", {"stress": {"w_x": -1}})),
    Case("scene: NaN exclusion", [*SC, "--out", "x.nc"], ("exclusion",),
         setup=_write("s.json", '{"fabric": {"exclusion": NaN}}')),
    Case("unknown start law", ["solve", "--start", "gaussian", "--out", "x.nc"], ("start",)),
    Case("--start not NetCDF", [*MSA, "--start", "notes.nc", "--out", "x.nc"], ("netcdf",),
         setup=_write("notes.nc", "hello")),
    Case("unknown command", ["frobnicate"], ("invalid choice", "frobnicate")),
    Case("sample: missing file", ["sample", "absent.nc", "--grains", "10", "--stat", "pst", "--out", "x.nc"],
         ("absent.nc",)),
    Case("sample: unknown statistic", ["sample", "sol.nc", "--grains", "10", "--stat", "nope", "--out", "x.nc"],
         ("nope",), needs=("sol.nc",)),
    Case("sample: zero grains", ["sample", "sol.nc", "--grains", "0", "--stat", "pst", "--out", "x.nc"],
         ("grains",), needs=("sol.nc",)),
    Case("sample: zero workers", ["sample", "sol.nc", "--grains", "10", "--stat", "pst", "--workers", "0",
                                  "--out", "x.nc"], ("workers",), needs=("sol.nc",)),
    Case("sample: a paper-protocol solution", ["sample", "paper.nc", "--grains", "10", "--stat", "pst",
                                               "--out", "x.nc"], ("protocol",), needs=("paper.nc",)),
    Case("sample: not a solution", ["sample", "other.nc", "--grains", "10", "--stat", "pst", "--out", "x.nc"],
         ("missing", "not an edwards_full"), needs=("other.nc",)),

    # -- tracebacks (issue 14) ----------------------------------------------------------------------------
    Case("10^9 grains", ["solve", "--grains", "1000000000", "--out", "x.nc"], ("memory",), group="tracebacks"),
    Case("10^12 grains", ["solve", "--grains", "1000000000000", "--out", "x.nc"], ("memory",), group="tracebacks"),
    Case("2^63 grains", ["solve", "--grains", str(2 ** 63), "--out", "x.nc"], ("memory", "grains"),
         group="tracebacks"),
    Case("msa-1, 10^9 grains", [*MSA, "--grains", "1000000000", "--out", "x.nc"], ("memory",), group="tracebacks"),
    Case("full, k = 10^7", ["solve", "--method", "full", "--grains", "1000", "--k", "10000000", "--out", "x.nc"],
         ("memory",), group="tracebacks"),
    Case("sample, 10^9-grain chunk", ["sample", "sol.nc", "--grains", "1000000000", "--chunk", "1000000000",
                                      "--stat", "pst", "--out", "x.nc"], ("memory",), needs=("sol.nc",),
         group="tracebacks"),
    Case("seed 2^64", [*MSA, "--grains", "500", "--seed", str(2 ** 64), "--quiet", "--out", "x.nc"], ("seed",),
         group="tracebacks"),
    Case("sample, seed 2^64", ["sample", "sol.nc", "--grains", "10", "--stat", "pst", "--seed", str(2 ** 64),
                               "--out", "x.nc"], ("seed",), needs=("sol.nc",), group="tracebacks"),
    Case("--out under a file", [*MSA, *SMALL, "--out", "afile.txt/x.nc"], ("afile.txt",),
         setup=_write("afile.txt", "keep me"), group="tracebacks"),
    Case("--out in an unwritable directory", [*MSA, *SMALL, "--out", "ro/x.nc"], ("writable", "ro"),
         setup=_unwritable_dir("ro"), as_nobody=True, group="tracebacks"),
    Case("--out is a directory", [*MSA, *SMALL, "--out", "adir"], ("directory",), setup=_a_directory("adir"),
         group="tracebacks"),
    Case("--checkpoint in a missing directory", [*MSA, *SMALL, "--checkpoint", "nodir/c.nc", "--out", "x.nc"],
         ("nodir",), group="tracebacks"),
    Case("--checkpoint on a directory", [*MSA, *SMALL, "--checkpoint", "adir", "--out", "x.nc"], ("directory",),
         setup=_a_directory("adir"), group="tracebacks"),
    Case("--checkpoint unwritable", [*MSA, *SMALL, "--checkpoint", "ro/c.nc", "--out", "x.nc"], ("writable",),
         setup=_unwritable_dir("ro"), as_nobody=True, group="tracebacks"),
    Case("--figures unwritable", [*MSA, *SMALL, "--figures", "ro", "--out", "x.nc"], ("writable", "ro"),
         setup=_unwritable_dir("ro"), as_nobody=True, group="tracebacks"),
    Case("--figures under a file", [*MSA, *SMALL, "--figures", "afile.txt/figs", "--out", "x.nc"], ("afile.txt",),
         setup=_write("afile.txt", "keep me"), group="tracebacks"),
    Case("main --out under a file", ["main", "--grains", "500", "--out", "afile.txt/out"], ("afile.txt",),
         setup=_write("afile.txt", "keep me"), group="tracebacks"),
    Case("scene: 100 000 nested brackets", [*SC, "--out", "x.nc"], ("nest", "deep", "json"),
         setup=_write("s.json", "[" * 100_000 + "]" * 100_000), group="tracebacks"),
    Case("scene: binary file", [*SC, "--out", "x.nc"], ("text", "utf", "binary"),
         setup=_write("s.json", bytes(range(256)) * 4), group="tracebacks"),
    Case("resume: another seed", [*CK_RUN[:-3], "--seed", "2", "--quiet", "--resume", "ck.nc", "--out", "x.nc"],
         ("seed",), needs=("ck.nc",), group="tracebacks"),
    Case("resume: another grain count", ["solve", "--method", "msa-1", "--grains", "800", "--seed", "1", "--quiet",
                                         "--resume", "ck.nc", "--out", "x.nc"], ("grain", "config"),
         needs=("ck.nc",), group="tracebacks"),
    Case("resume: another method", ["solve", "--method", "msa-2", "--grains", "1000", "--seed", "1", "--quiet",
                                    "--resume", "ck.nc", "--out", "x.nc"], ("method",), needs=("ck.nc",),
         group="tracebacks"),
    Case("resume: another scene", [*CK_RUN, "--protocol", "paper", "--resume", "ck.nc", "--out", "x.nc"],
         ("scene",), needs=("ck.nc",), group="tracebacks"),
    Case("resume: missing file", [*CK_RUN, "--resume", "absent.nc", "--out", "x.nc"], ("absent.nc",),
         group="tracebacks"),
    Case("resume: a solution file", [*CK_RUN, "--resume", "sol.nc", "--out", "x.nc"], ("checkpoint",),
         needs=("sol.nc",), group="tracebacks"),
    Case("resume: truncated checkpoint", [*CK_RUN, "--resume", "trunc.nc", "--out", "x.nc"],
         ("netcdf", "checkpoint", "truncated"), needs=("trunc.nc",), group="tracebacks"),
    Case("resume: not NetCDF", [*CK_RUN, "--resume", "notes.nc", "--out", "x.nc"], ("netcdf", "checkpoint"),
         setup=_write("notes.nc", "hello"), group="tracebacks"),
    Case("resume: corrupt generator state", [*CK_RUN, "--resume", "badrng.nc", "--out", "x.nc"],
         ("generator", "rng", "corrupt"), needs=("badrng.nc",), group="tracebacks"),
    Case("--start lacks its force law", [*MSA, *SMALL, "--start", "nolaw.nc", "--out", "x.nc"],
         ("log_P_Ftheta", "force law"), needs=("nolaw.nc",), group="tracebacks"),
    Case("sample: converged attribute not an integer", ["sample", "badconv.nc", "--grains", "10", "--stat", "pst",
                                                        "--out", "x.nc"], ("converged",), needs=("badconv.nc",),
         group="tracebacks"),
    Case("sample: bad scheduler address", ["sample", "sol.nc", "--grains", "10", "--stat", "pst", "--scheduler",
                                           "not an address", "--out", "x.nc"], ("scheduler", "address"),
         needs=("sol.nc",), group="tracebacks"),
    Case("full disk while writing", [*MSA, *SMALL, "--max-iter", "6", "--out", "x.nc"],
         ("disk", "space", "full"), fsize=100 * 1024, rc=74, last_line=True, group="tracebacks"),
    Case("full disk, sample", ["sample", "sol.nc", "--grains", "2000", "--stat", "pst", "--stat", "pair", "--quiet",
                               "--out", "x.nc"], ("disk", "space", "full"), needs=("sol.nc",), fsize=20 * 1024, rc=74,
         group="tracebacks"),

    # -- inputs destroyed ---------------------------------------------------------------------------------
    Case("sample X --out X", ["sample", "sol.nc", "--grains", "10", "--stat", "pst", "--out", "sol.nc"],
         ("sol.nc",), needs=("sol.nc",), group="inputs destroyed"),
    Case("sample X --out ./X", ["sample", "sol.nc", "--grains", "10", "--stat", "pst", "--out", "./sub/../sol.nc"],
         ("sol.nc",), needs=("sol.nc",), setup=_a_directory("sub"), group="inputs destroyed"),
    Case("solve --start X --out X", [*MSA, *SMALL, "--start", "sol.nc", "--out", "sol.nc"], ("sol.nc",),
         needs=("sol.nc",), group="inputs destroyed"),
    Case("solve --scene S --out S", [*MSA, *SMALL, "--scene", "s.json", "--out", "s.json"], ("s.json",),
         setup=_scene("s.json", {"protocol": "exact"}), group="inputs destroyed"),
    Case("--checkpoint C --out C", [*MSA, *SMALL, "--checkpoint", "c.nc", "--out", "c.nc"], ("c.nc",),
         group="inputs destroyed"),
    Case("--resume C --out C", [*CK_RUN, "--resume", "ck.nc", "--out", "ck.nc"], ("ck.nc",), needs=("ck.nc",),
         group="inputs destroyed"),
    # the commands added beside issue 14 (compare, sweep) keep the same promise
    Case("compare --solution X --out X", ["compare", "f.csv", "--solution", "sol.nc", "--out", "sol.nc"],
         ("sol.nc",), needs=("sol.nc",), setup=_write("f.csv", "f\n1.0\n0.5\n2.0\n"), group="inputs destroyed"),
    Case("compare FORCES --out FORCES", ["compare", "f.csv", "--solution", "sol.nc", "--out", "f.csv"],
         ("f.csv",), needs=("sol.nc",), setup=_write("f.csv", "f\n1.0\n0.5\n2.0\n"), group="inputs destroyed"),
    Case("sweep S --out S", ["sweep", "s.json", "--out", "s.json"], ("s.json",),
         setup=_write("s.json", '{"axes": {"k": [8]}}'), group="inputs destroyed"),

    # -- accepted silently / wrong science --------------------------------------------------------------
    Case("scene: quartered \"yes\"", [*SC, "--out", "x.nc"], ("quartered",),
         setup=_scene("s.json", {"fabric": {"kind": "anisotropic", "epsilon": 0.2, "quartered": "yes"}}),
         group="accepted silently"),
    Case("scene: stress true", [*SC, "--out", "x.nc"], ("stress", "w_x"),
         setup=_scene("s.json", {"stress": {"w_x": True}}), group="accepted silently"),
    Case("scene: exclusion a string", [*SC, "--out", "x.nc"], ("exclusion",),
         setup=_scene("s.json", {"fabric": {"exclusion": "1.0"}}), group="accepted silently"),
    Case("scene: protocol a number", [*SC, "--out", "x.nc"], ("protocol",),
         setup=_scene("s.json", {"protocol": 1}), group="accepted silently"),
    Case("scene: fabric a list", [*SC, "--out", "x.nc"], ("fabric",),
         setup=_scene("s.json", {"fabric": [1]}), group="accepted silently"),
    Case("exclusion 1.5707 (no grain can be drawn)", [*SC, "--out", "x.nc"],
         ("exclusion", "acceptance"), setup=_scene("s.json", {"fabric": {"exclusion": 1.5707}}),
         timeout=30, group="accepted silently"),
    Case("scene file's protocol kept", [*MSA, "--grains", "500", "--max-iter", "6", "--seed", "1", "--quiet",
                                        "--scene", "paper.json", "--out", "d1.nc"], expect="run", check=_check_protocol,
         setup=_scene("paper.json", {"protocol": "paper"}), timeout=120, group="wrong science",
         allowed_new=("d1.nc",)),

    # -- hangs --------------------------------------------------------------------------------------------
    Case("one grain, msa-2, paper protocol", ["solve", "--grains", "1", "--method", "msa-2", "--protocol", "paper",
                                             "--quiet", "--out", "x.nc"], ("grains",), timeout=60, group="hangs"),
]

FIXTURE_NAMES = ("sol.nc", "paper.nc", "ck.nc", "other.nc", "nolaw.nc", "badconv.nc", "trunc.nc", "badrng.nc")


def make_fixtures(d: Path, runner: "Runner") -> dict[str, Path]:
    """The solution, checkpoint and damaged files the cases read, made by the tree under test."""
    import numpy as np
    import xarray as xr

    d.mkdir(parents=True, exist_ok=True)
    for argv in ([*CK_RUN, "--checkpoint", "ck.nc", "--out", "sol.nc"],
                 [*MSA, "--grains", "500", "--seed", "1", "--protocol", "paper", "--max-iter", "6", "--quiet",
                  "--out", "paper.nc"]):
        r = runner.run(argv, d, timeout=300)
        if r.rc not in (0, 3) or not (d / argv[-1]).exists():
            raise RuntimeError(f"fixture {argv[-1]} failed (exit {r.rc}): {r.stderr[-2000:]}")
    # the sampler's kernels compiled (and cached) before the cases: a case under a file-size limit must
    # not meet numba's cache write instead of the output's
    runner.run(["sample", "sol.nc", "--grains", "2000", "--stat", "pst", "--stat", "pair", "--quiet", "--out",
                "warm.nc"], d, timeout=600)
    # and the full solver's (a case's time limit must not go into compiling them)
    runner.run(["solve", "--method", "full", "--grains", "300", "--k", "4", "--max-iter", "2", "--quiet", "--out",
                "warm_full.nc"], d, timeout=600)
    xr.Dataset({"temperature": ("x", np.arange(3.0))}).to_netcdf(d / "other.nc")
    with xr.open_dataset(d / "sol.nc") as ds:
        ds = ds.load()
    ds.drop_vars("log_P_Ftheta").to_netcdf(d / "nolaw.nc")
    bad = ds.copy()
    bad.attrs["converged"] = "yes"
    bad.to_netcdf(d / "badconv.nc")
    raw = (d / "ck.nc").read_bytes()
    (d / "trunc.nc").write_bytes(raw[: len(raw) // 2])
    with xr.open_dataset(d / "ck.nc") as ck:
        ck = ck.load()
    ck.attrs["rng_state"] = '{"bit_generator": "PCG64", "state": {"state": 1'
    ck.to_netcdf(d / "badrng.nc")
    return {n: d / n for n in FIXTURE_NAMES}


# -- running a case ---------------------------------------------------------------------------------------
_ZYGOTE = r'''
import json, os, resource, signal, sys, time, traceback
sys.argv = ["edwards-full"]
import edwards_full.cli  # every import once; the zygote itself never computes
import xarray, scipy.optimize, scipy.ndimage, matplotlib  # noqa: F401  (what the cases reach)
try:
    import edwards_full.plots, edwards_full.api, edwards_full.sampling  # noqa: F401
except ImportError:
    pass
# what the children would otherwise import lazily, each again (measured: 4.8 s of a 1000-grain solve's
# 8.3 s under load): the solvers' modules, scipy.stats (the density's kernel), and the modules xarray
# probes when it writes a file (dask, pint, netCDF4); a tiny file written and read once here loads them
for _m in ("edwards_full.full", "edwards_full.msa", "edwards_full.dataset", "edwards_full.cone",
           "edwards_full.stress", "edwards_full.start", "edwards_full.proposals", "edwards_full.resources",
           "edwards_full.zfabric", "edwards_full.io", "scipy.stats", "netCDF4", "dask.array",
           "distributed", "pint"):
    try:
        __import__(_m)
    except ImportError:
        pass
try:
    import numpy as _np
    _probe = os.path.join(os.getcwd(), "zygote-probe.nc")
    xarray.Dataset({"v": ("i", _np.arange(3.0))}).to_netcdf(_probe)
    with xarray.open_dataset(_probe) as _ds:
        _ds.load()
    os.remove(_probe)
except Exception:
    pass
out = sys.stdout
out.write("ready\n"); out.flush()


def child(job):
    try:
        os.chdir(job["cwd"])
        os.environ.update(job["env"])
        resource.setrlimit(resource.RLIMIT_AS, (job["mem"], job["mem"]))
        if job["fsize"]:
            resource.setrlimit(resource.RLIMIT_FSIZE, (job["fsize"], job["fsize"]))
        if job["uid"] is not None:
            os.setgroups([]); os.setgid(job["uid"]); os.setuid(job["uid"])
        fo = os.open(job["stdout"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        fe = os.open(job["stderr"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        os.dup2(fo, 1); os.dup2(fe, 2)
        sys.stdout = open(1, "w", closefd=False); sys.stderr = open(2, "w", closefd=False)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        import warnings
        warnings.resetwarnings()
        sys.argv = ["edwards-full", *job["argv"]]
        rc = edwards_full.cli.main(job["argv"])
    except SystemExit as e:
        rc = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
    except BaseException:
        traceback.print_exc()
        rc = 1
    try:
        sys.stdout.flush(); sys.stderr.flush()
    finally:
        os._exit(rc if isinstance(rc, int) else 1)


def wait(pid, t0, timeout):
    timed_out = False
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            break
        if time.perf_counter() > t0 + timeout:
            os.kill(pid, signal.SIGKILL); os.waitpid(pid, 0); timed_out = True
            break
        time.sleep(0.01)
    rc = None if timed_out else os.waitstatus_to_exitcode(status)
    return {"rc": rc, "timed_out": timed_out, "wall": time.perf_counter() - t0}


started = {}
for line in sys.stdin:
    job = json.loads(line)
    if job.get("cmd") == "wait":  # a child started with cmd "start"
        rep = wait(job["pid"], started.pop(job["pid"]), job["timeout"])
    else:
        t0 = time.perf_counter()
        pid = os.fork()
        if pid == 0:
            child(job)
        if job.get("cmd") == "start":
            started[pid] = t0
            rep = {"pid": pid}
        else:
            rep = wait(pid, t0, job["timeout"])
    out.write(json.dumps(rep) + "\n")
    out.flush()
'''


class Runner:
    """Runs ``edwards-full ARGV`` of a tree: ``subprocess`` (a fresh interpreter each) or ``fork`` (a zygote)."""

    def __init__(self, tree: str | os.PathLike, mode: str = "fork", python: str = sys.executable,
                 isolated_cache: bool | None = None, cache_dir: str | None = None) -> None:
        self.tree, self.mode, self.python = str(Path(tree).resolve()), mode, python
        self.keep_cache = cache_dir is not None
        if cache_dir is not None:
            Path(cache_dir).mkdir(parents=True, exist_ok=True)
        self.cache = cache_dir or tempfile.mkdtemp(prefix="robust-numba-")
        os.chmod(self.cache, 0o777)
        # numba's cache in a directory of its own: nothing is written into the tree (a tree under
        # comparison, or a fresh interpreter as user nobody, who cannot write there); else the tree's
        # own cache, compiled once (the test suite)
        self.isolated = (mode == "subprocess") if isolated_cache is None else isolated_cache
        self._zygote = None

    def env(self) -> dict:
        env = {"PYTHONPATH": self.tree, "PYTHONWARNINGS": "default", "PYTHONDONTWRITEBYTECODE": "1"}
        if self.isolated:
            env.update(NUMBA_CACHE_DIR=self.cache, HOME=self.cache)
        return env

    def _start(self):
        env = {**os.environ, **self.env()}
        self._zygote = subprocess.Popen([self.python, "-c", _ZYGOTE], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                        text=True, env=env, cwd=self.cache)
        line = self._zygote.stdout.readline()
        if line.strip() != "ready":
            raise RuntimeError(f"the zygote did not start: {line!r}")

    def close(self) -> None:
        if self._zygote is not None:
            self._zygote.stdin.close()
            self._zygote.wait(timeout=30)
            self._zygote = None
        if not self.keep_cache:
            shutil.rmtree(self.cache, ignore_errors=True)

    def run(self, argv: Sequence[str], cwd: Path, timeout: float = 60.0, uid: int | None = None,
            fsize: int | None = None) -> Result:
        cwd = Path(cwd)
        out_f, err_f = Path(tempfile.mkstemp(prefix="o-")[1]), Path(tempfile.mkstemp(prefix="e-")[1])
        os.chmod(out_f, 0o666), os.chmod(err_f, 0o666)
        try:
            if self.mode == "fork":
                job = dict(argv=list(argv), cwd=str(cwd), env=self.env(), mem=MEMORY_LIMIT, fsize=fsize, uid=uid,
                           stdout=str(out_f), stderr=str(err_f), timeout=timeout)
                rep = self._ask(job)
                rc, timed_out, wall = rep["rc"], rep["timed_out"], rep["wall"]
            else:
                rc, timed_out, wall = self._subprocess(argv, cwd, timeout, uid, fsize, out_f, err_f)
            return Result(rc, out_f.read_text(errors="replace"), err_f.read_text(errors="replace"), wall, timed_out)
        finally:
            out_f.unlink(missing_ok=True)
            err_f.unlink(missing_ok=True)

    def _ask(self, job: dict) -> dict:
        if self._zygote is None:
            self._start()
        self._zygote.stdin.write(json.dumps(job) + "\n")
        self._zygote.stdin.flush()
        return json.loads(self._zygote.stdout.readline())

    def start(self, argv: Sequence[str], cwd: Path, stderr: Path, stdout: Path | None = None) -> int:
        """Fork a child running ``edwards-full ARGV`` and return its pid at once (fork mode; for signals)."""
        job = dict(cmd="start", argv=list(argv), cwd=str(cwd), env=self.env(), mem=MEMORY_LIMIT, fsize=None, uid=None,
                   stdout=str(stdout or os.devnull), stderr=str(stderr), timeout=0)
        return self._ask(job)["pid"]

    def wait(self, pid: int, timeout: float = 120.0) -> dict:
        """``{"rc", "timed_out", "wall"}`` of a child of :meth:`start` (killed after ``timeout``)."""
        return self._ask(dict(cmd="wait", pid=pid, timeout=timeout))

    def _subprocess(self, argv, cwd, timeout, uid, fsize, out_f, err_f):
        import resource

        if uid is not None and not os.access(self.python, os.X_OK, effective_ids=False):
            pass  # checked in the child: an interpreter user nobody cannot run fails there, reported below

        def limits():
            resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))
            if fsize:
                resource.setrlimit(resource.RLIMIT_FSIZE, (fsize, fsize))
            if uid is not None:
                os.setgroups([])
                os.setgid(uid)
                os.setuid(uid)

        env = {**os.environ, **self.env()}
        t0 = time.perf_counter()
        with open(out_f, "w") as fo, open(err_f, "w") as fe:
            try:
                p = subprocess.Popen([self.python, "-m", "edwards_full", *argv], cwd=cwd, env=env, stdout=fo,
                                     stderr=fe, preexec_fn=limits)
            except PermissionError as err:  # the interpreter lies where user nobody cannot reach: use fork mode
                fe.write(f"SKIPPED: cannot start the interpreter as user nobody ({err})\n")
                return None, False, 0.0
            try:
                rc = p.wait(timeout=timeout)
                return rc, False, time.perf_counter() - t0
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
                return None, True, time.perf_counter() - t0


def _tree_hashes(d: Path) -> dict[str, str]:
    out = {}
    for p in sorted(d.rglob("*")):
        if p.is_file():
            out[str(p.relative_to(d))] = hashlib.sha256(p.read_bytes()).hexdigest()
        elif p.is_dir():
            out[str(p.relative_to(d)) + "/"] = "dir"
    return out


def judge(case: Case, before: dict, after: dict, r: Result, d: Path) -> tuple[str, str]:
    """``(outcome, detail)`` of one case (the module docstring's words)."""
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    if r.stderr.startswith("SKIPPED"):
        return "skipped", r.stderr.strip()
    changed = [n for n, h in before.items() if after.get(n) != h]
    new = [n for n in after if n not in before and n not in case.allowed_new]
    first = lines[0][:160] if lines else ""
    if r.timed_out:
        return "hang", f"no exit within {case.timeout * TIMEOUT_SCALE:.0f} s"
    if changed:
        return "destroyed input", f"changed or removed: {', '.join(changed)}"
    if "Traceback" in r.stderr:
        last = [ln for ln in lines if not ln.startswith(" ")][-1:] or [""]
        return "traceback", last[0][:160]
    if case.expect == "run":
        if r.rc != 0:
            return f"exit {r.rc}", first
        what = case.check(d, r) if case.check else ""
        if new:
            what = (what + "; " if what else "") + f"also wrote {', '.join(new)}"
        return ("wrong", what) if what else ("ok", f"{r.wall:.1f} s")
    if new:
        return "wrote output", f"exit {r.rc}; wrote {', '.join(new)}"
    if r.rc != case.rc:
        return f"exit {r.rc}", first
    if case.last_line and lines:  # warnings of the run may come first; the error is the last line
        lines = lines[-1:]
        first = lines[0][:160]
    if len(lines) != 1:
        return "several lines", f"{len(lines)} lines: {first}"
    if not lines[0].startswith("edwards-full: error:"):
        return "unprefixed line", first
    if case.match and not any(m.lower() in lines[0].lower() for m in case.match):
        return "vague", first
    return "handled", first


def run_case(case: Case, runner: Runner, fixtures: dict[str, Path], root: Path) -> dict:
    d = Path(tempfile.mkdtemp(prefix="case-", dir=root))
    os.chmod(d, 0o777)
    for name in case.needs:
        shutil.copy(fixtures[name], d / name)
        os.chmod(d / name, 0o666)
    if case.setup is not None:
        case.setup(d)
    before = _tree_hashes(d)
    r = runner.run(case.argv, d, timeout=case.timeout * TIMEOUT_SCALE, uid=NOBODY if case.as_nobody else None, fsize=case.fsize)
    after = _tree_hashes(d)
    outcome, detail = judge(case, before, after, r, d)
    for p in d.rglob("*"):  # the unwritable directories, so the tree can be removed
        if p.is_dir():
            os.chmod(p, 0o777)
    return {"case": case.name, "group": case.group, "outcome": outcome, "detail": detail, "rc": r.rc,
            "wall": round(r.wall, 2), "stderr": r.stderr[-3000:]}


def run_all(tree, mode: str = "fork", cases: Sequence[Case] = CASES, root: Path | None = None,
            isolated_cache: bool | None = None, quiet: bool = False, cache_dir: str | None = None,
            runner: Runner | None = None) -> list[dict]:
    """Every case against ``tree``: one row each (:func:`run_case`).  A ``runner`` given is used (and left
    open: its zygote serves the caller's other runs); else one is made for these cases and closed."""
    root = Path(root or tempfile.mkdtemp(prefix="robustness-"))
    os.chmod(root, 0o777)
    own = runner is None
    if own:
        runner = Runner(tree, mode, isolated_cache=isolated_cache, cache_dir=cache_dir)
    try:
        fixtures = make_fixtures(root / "fixtures", runner)
        rows = []
        for case in cases:
            row = run_case(case, runner, fixtures, root)
            rows.append(row)
            if not quiet:
                print(f"{row['outcome']:>16s}  {case.name}: {row['detail']}", file=sys.stderr, flush=True)
        return rows
    finally:
        if own:
            runner.close()


GOOD = ("handled", "ok")
BAD = ("destroyed input", "wrong")


def summary(rows: list[dict]) -> str:
    good = sum(r["outcome"] in GOOD for r in rows)
    tb = sum(r["outcome"] == "traceback" for r in rows)
    bad = sum(r["outcome"] in BAD for r in rows)
    other = len(rows) - good - tb - bad
    return f"{good} handled well, {tb} traceback, {bad} destroying or silently wrong, {other} otherwise bad"


def markdown(after: list[dict], before: list[dict] | None, header: str = "") -> str:
    by = {r["case"]: r for r in (before or [])}
    out = [header] if header else []
    if before:
        out.append(f"Before: {summary(before)}.  \nAfter: {summary(after)}.\n")
    else:
        out.append(f"{summary(after)}.\n")
    out.append("| case | group | before | after | after: the line |")
    out.append("|---|---|---|---|---|")
    for r in after:
        b = by.get(r["case"])
        bcell = f"{b['outcome']}" + (f": {b['detail'][:70]}" if b and b["outcome"] not in GOOD else "") if b else "-"
        detail = r["detail"].replace("|", "\\|")
        out.append(f"| {r['case']} | {r['group']} | {bcell.replace('|', chr(92) + '|')} | {r['outcome']} "
                   f"| {detail[:140]} |")
    return "\n".join(out) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--tree", default=".", help="the repository root whose edwards_full runs the cases")
    p.add_argument("--mode", default="fork", choices=["fork", "subprocess"])
    p.add_argument("--out", default=None, help="rows as JSON")
    p.add_argument("--before", default=None, help="rows of an earlier run (JSON): the table's before column")
    p.add_argument("--markdown", default=None, help="write the before/after table here")
    p.add_argument("--only", default=None, help="run the cases whose name contains this")
    p.add_argument("--names", default=None, help="run the cases named in this JSON rows file whose outcome is hang")
    p.add_argument("--timeout-scale", type=float, default=1.0)
    p.add_argument("--isolated-cache", action="store_true", help="numba's cache in a temporary directory (fork mode)")
    p.add_argument("--cache-dir", default=None, help="numba's (isolated) cache here, kept between runs")
    p.add_argument("--cases", default=None, help="run these cases (names separated by ';')")
    p.add_argument("--merge", default=None, help="rows (JSON) to update with this run's rows, written to --out")
    a = p.parse_args(argv)
    global TIMEOUT_SCALE
    TIMEOUT_SCALE = a.timeout_scale
    cases = [c for c in CASES if a.only is None or a.only.lower() in c.name.lower()]
    if a.names:
        hung = {r["case"] for r in json.loads(Path(a.names).read_text()) if r["outcome"] == "hang"}
        cases = [c for c in cases if c.name in hung]
    if a.cases:
        wanted = set(a.cases.split(";"))
        cases = [c for c in cases if c.name in wanted]
    rows = run_all(a.tree, a.mode, cases, isolated_cache=True if (a.isolated_cache or a.cache_dir) else None,
                   cache_dir=a.cache_dir)
    if a.merge:  # the earlier rows, these cases' replaced (a re-run with longer limits)
        new = {r["case"]: r for r in rows}
        rows = [new.get(r["case"], r) for r in json.loads(Path(a.merge).read_text())]
    if a.out:
        Path(a.out).write_text(json.dumps(rows, indent=1))
    print(summary(rows), file=sys.stderr)
    if a.markdown:
        before = json.loads(Path(a.before).read_text()) if a.before else None
        Path(a.markdown).write_text(markdown(rows, before))
    return 0


if __name__ == "__main__":
    sys.exit(main())
