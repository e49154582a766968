"""Provenance: what a reader of a file needs years later to know how it was made.

Every file the package writes (a solution, a sample file, a study's file) carries, by
:func:`attrs`:

- ``history``: ``"<UTC time>Z: <the command line or the API call>"`` (CF: one line per step);
- ``date_created``: the UTC time of the write (ISO 8601);
- ``source``: ``"edwards_full <version>"`` and, run from a git checkout, the commit (``+dirty``
  when tracked files differ from it);
- ``software``: the versions of Python, numpy, scipy, numba, xarray and netCDF4;
- ``compiled_kernels``: 1 when the numba kernels ran, 0 for the numpy path (same law to 1e-12,
  different bits: tests/test_kernels.py);
- ``references``: the paper, with its DOI.

The command line is set by the CLI (:func:`invocation`, a context variable: threads and nested
calls see their own); without one the API call is recorded (:func:`api_call`).  These attributes
differ between two runs of the same seed (time, checkout, stack): tests/test_identity.py names them
in ``PER_RUN`` and drops them before comparing.
"""
from __future__ import annotations

import contextvars
import datetime as _dt
import shlex
import subprocess
import sys
from contextlib import contextmanager
from functools import lru_cache
from importlib import metadata
from pathlib import Path
from typing import Any, Iterator, Sequence

from . import __version__

__all__ = ["DOI", "REFERENCES", "PER_RUN", "attrs", "invocation", "command_line", "api_call", "made_by", "git_commit",
           "software_versions", "utc_now"]

#: Metzger, PRE 70, 051303 (2004): the theory the package solves
DOI = "10.1103/PhysRevE.70.051303"
REFERENCES = (f"P. T. Metzger, Phys. Rev. E 70, 051303 (2004), doi:{DOI} (the transport equation); "
              "edwards_full (the solver: see its CITATION.cff)")
#: attributes that legitimately differ between two runs of one seed (time, checkout, library stack)
PER_RUN = ("history", "date_created", "source", "software", "git_commit")
#: the libraries whose versions are recorded
LIBRARIES = ("numpy", "scipy", "numba", "xarray", "netCDF4")

_INVOCATION: contextvars.ContextVar[str | None] = contextvars.ContextVar("edwards_full_invocation", default=None)


def utc_now() -> str:
    """The current UTC time, ISO 8601 to the second (``2026-12-18T10:30:07Z``)."""
    return _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).strftime("%Y-%m-%dT%H:%M:%SZ")


def command_line(argv: Sequence[str] | None = None, prog: str = "edwards-full") -> str:
    """The command line as a shell would re-run it (``sys.argv[1:]`` when ``argv`` is None; ``prog`` as given)."""
    return " ".join([prog, shlex.join(sys.argv[1:] if argv is None else argv)]).rstrip()


@contextmanager
def invocation(text: str) -> Iterator[None]:
    """Record ``text`` (a command line) as what made every file written inside the block."""
    token = _INVOCATION.set(text)
    try:
        yield
    finally:
        _INVOCATION.reset(token)


def current_invocation() -> str | None:
    return _INVOCATION.get()


def api_call(func: str, *args: Any, **kwargs: Any) -> str:
    """``edwards_full.<func>(repr(arg), ..., key=repr(value))``: an API call as it could be re-typed.

    Scenes and settings are dataclasses whose repr rebuilds them; other objects (a grain sample,
    a dataset) are named by their type only.
    """
    def show(v: Any) -> str:
        if v is None or isinstance(v, (bool, int, float, str)) or hasattr(v, "__dataclass_fields__"):
            return repr(v)
        return f"<{type(v).__name__}>"

    parts = [show(a) for a in args] + [f"{k}={show(v)}" for k, v in kwargs.items() if v is not None]
    return f"edwards_full.{func}({', '.join(parts)})"


def git_commit() -> str:
    """The commit of the checkout the package runs from (``+dirty`` if tracked files changed), else ''.

    Empty for an installed package (no ``.git`` beside it) or when git is missing; never raises.
    Asked anew for every file (two git calls, milliseconds): a long session may span commits.
    """
    root = Path(__file__).resolve().parent.parent
    if not (root / ".git").exists():
        return ""
    try:
        run = lambda *a: subprocess.run(["git", "-C", str(root), *a], capture_output=True, text=True,  # noqa: E731
                                        timeout=10, check=True).stdout.strip()
        commit = run("rev-parse", "HEAD")
        dirty = run("status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.SubprocessError):
        return ""
    return commit + ("+dirty" if dirty else "")


@lru_cache(maxsize=1)
def software_versions() -> str:
    """``python 3.12.3, numpy 2.4.6, ...`` (``none`` for a library that is not installed)."""
    out = [f"python {sys.version.split()[0]}"]
    for name in LIBRARIES:
        try:
            out.append(f"{name} {metadata.version(name)}")
        except metadata.PackageNotFoundError:
            out.append(f"{name} none")
    return ", ".join(out)


def made_by(default_call: str) -> str:
    """The command line set by :func:`invocation`, else ``default_call`` (the API call, :func:`api_call`)."""
    return current_invocation() or default_call


def attrs(made: str, compiled: bool | None = None) -> dict[str, Any]:
    """The provenance attributes of a file written now.

    Parameters
    ----------
    made : str
        What made the file: the command line or the API call (:func:`made_by`).
    compiled : bool, optional
        Whether the compiled kernels ran; default: whether they are enabled in this process.
    """
    if compiled is None:
        from . import _kernels

        compiled = _kernels.enabled()
    now = utc_now()
    commit = git_commit()
    return {
        "history": f"{now}: {made}",
        "date_created": now,
        "source": f"edwards_full {__version__}" + (f" (git {commit})" if commit else ""),
        "git_commit": commit,
        "software": software_versions(),
        "compiled_kernels": int(bool(compiled)),
        "references": REFERENCES,
    }
