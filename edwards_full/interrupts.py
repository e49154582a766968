"""Interrupts (Ctrl-C, a batch scheduler's SIGTERM) and the bounded cost of the fits.

The command line treats SIGTERM like Ctrl-C (:func:`terminate_as_interrupt`): the iteration stops at
once, what was computed is written *beside* the output (``OUT.partial.nc``, never over a good
``OUT``), and the exit status says which signal came (130 for SIGINT, 143 for SIGTERM).

While that partial result is written the fits are skipped (:func:`skipping_fits`): a fit of an
unconverged law can run for tens of seconds (the Bessel fit of an iteration-3 law: 37-40 s), which
invites the second Ctrl-C that loses everything.  :data:`optimize` is what :mod:`edwards_full.fits`
calls: scipy.optimize, except that ``curve_fit`` raises :class:`FitSkipped` at once while fits are
skipped (the fit reports itself failed, NaN, with the reason).
"""
from __future__ import annotations

import contextlib
import signal
import threading
from typing import Iterator

from scipy import optimize as _optimize

__all__ = ["Terminated", "terminate_as_interrupt", "skipping_fits", "fits_skipped", "FitSkipped", "optimize",
           "exit_status"]


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where Ctrl-C's KeyboardInterrupt would be (the same handling, its own exit status)."""


class FitSkipped(RuntimeError):
    """A fit was not run (the run was interrupted)."""


_SKIP = threading.local()


def fits_skipped() -> bool:
    return bool(getattr(_SKIP, "on", False))


@contextlib.contextmanager
def skipping_fits() -> Iterator[None]:
    """Within: every fit returns at once, failed with 'skipped: interrupted' (NaN parameters)."""
    old = fits_skipped()
    _SKIP.on = True
    try:
        yield
    finally:
        _SKIP.on = old


class _Optimize:
    """scipy.optimize, with ``curve_fit`` skipped while :func:`skipping_fits` is on."""

    def __getattr__(self, name: str):
        return getattr(_optimize, name)

    @staticmethod
    def curve_fit(*args, **kwargs):
        if fits_skipped():
            raise FitSkipped("skipped: the run was interrupted")
        return _optimize.curve_fit(*args, **kwargs)


#: what edwards_full.fits calls for scipy.optimize
optimize = _Optimize()


_RECEIVED: list[int] = []


def _raise_terminated(signum, frame):
    _RECEIVED.append(signum)
    raise Terminated()


def _raise_interrupt(signum, frame):
    _RECEIVED.append(signum)
    raise KeyboardInterrupt()


def terminate_as_interrupt() -> None:
    """From now on SIGTERM raises :class:`Terminated` (a KeyboardInterrupt) in the main thread, and both
    signals are remembered (:func:`exit_status`)."""
    _RECEIVED.clear()
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _raise_terminated)
        if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
            signal.signal(signal.SIGINT, _raise_interrupt)


def received() -> int | None:
    """The last signal that interrupted this process (SIGINT or SIGTERM), None if none did."""
    return _RECEIVED[-1] if _RECEIVED else None


def exit_status(err: BaseException | None = None) -> int:
    """130 after Ctrl-C (128 + SIGINT), 143 after SIGTERM (128 + SIGTERM)."""
    if isinstance(err, Terminated) or (err is None and received() == signal.SIGTERM):
        return 143
    return 130
