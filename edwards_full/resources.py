"""What a run needs of the machine, checked before it allocates: memory.

A solve or a sample that cannot fit is refused in one line that gives the figure and what this
machine has (:class:`~edwards_full.errors.ResourceError`), instead of a ``MemoryError`` (or the
kernel's out-of-memory killer) minutes in.  The estimates are the solvers' own
(:meth:`edwards_full.solver.Solver.memory_estimate`), calibrated on measured peaks (data/robustness.md).
"""
from __future__ import annotations

import os
import resource

from .errors import ResourceError

__all__ = ["available_memory", "check_memory", "format_bytes", "BASE_MEMORY"]

#: the interpreter, numpy, scipy, xarray, numba and matplotlib loaded, before any grain (measured
#: peak of a 5 000-grain full solve minus its grains: about 300 MB)
BASE_MEMORY = 300e6


def format_bytes(n: float) -> str:
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n / 1e3:.3g} kB"


def available_memory() -> tuple[float | None, float | None]:
    """``(available, total)`` bytes on this machine (None where unknown); an address-space limit counts."""
    avail = total = None
    try:
        with open("/proc/meminfo") as fh:
            info = {line.split(":")[0]: float(line.split()[1]) * 1024 for line in fh if ":" in line}
        avail, total = info.get("MemAvailable"), info.get("MemTotal")
    except (OSError, ValueError, IndexError):
        try:
            total = float(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
        except (ValueError, OSError, AttributeError):
            pass
        avail = total
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft != resource.RLIM_INFINITY and soft > 0:
        avail = soft if avail is None else min(avail, float(soft))
    return avail, total


def check_memory(need: float, what: str, advice: str = "use fewer grains") -> None:
    """Refuse (:class:`ResourceError`) when ``need`` bytes exceed the memory available here."""
    avail, total = available_memory()
    if avail is not None and need > avail:
        has = f"{format_bytes(avail)} available" + (f" of {format_bytes(total)}" if total else "")
        raise ResourceError(f"{what} needs about {format_bytes(need)} of memory; this machine has {has}: {advice}")
