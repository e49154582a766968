"""Every exception and warning of edwards_full, in one place.

Each is also importable from the module that raises it (``edwards_full.scene.SceneError``,
``edwards_full.full.ProposalTailWarning``, ...); those names are re-exports of these classes.

Errors say, in one line, what is wrong and what to do; the command line turns the input errors
(:class:`SceneError`, :class:`ConfigError`, :class:`NotASolutionError`, :class:`SamplingError`,
:class:`UsageError`) into that line and exit status 2, before any computation.  Warnings carry
the diagnostics of a result that was kept (see the README's table "Warnings and errors").
"""
from __future__ import annotations

__all__ = [
    # bad input
    "SceneError", "ConfigError", "NotASolutionError", "SamplingError", "DaskUnavailableError", "UsageError",
    "CheckpointError", "ResourceError", "OutputError",
    "SweepError",
    # the numerics
    "SolverFailure", "StressControlError",
    # diagnostics of a result that was kept
    "NonConvergenceWarning", "StressTargetWarning", "ForceTailWarning", "SmallPopulationWarning",
    "ProposalTailWarning", "OversmoothingWarning", "KBiasWarning", "WeightDegeneracyWarning",
    "INPUT_ERRORS",
]


# -- bad input ------------------------------------------------------------------------------------
class SceneError(ValueError):
    """A scene value is out of range or inconsistent, or a method cannot solve this scene."""


class ConfigError(ValueError):
    """A solver setting is out of range."""


class NotASolutionError(ValueError):
    """A file is not an edwards_full solution."""


class SamplingError(ValueError):
    """A bad argument to :func:`edwards_full.sampling.sample` or a solution that cannot be sampled."""


class DaskUnavailableError(SamplingError):
    """``workers`` / ``scheduler`` was given but dask.distributed is not installed."""


class CheckpointError(ValueError):
    """A checkpoint cannot be resumed from: missing, not a checkpoint, damaged, or of another run."""


class ResourceError(ConfigError):
    """A solve or sample needs more memory than this machine has (refused before allocating)."""


class OutputError(OSError):
    """An output could not be written (a full disk, a file-size limit); nothing was replaced."""
class SweepError(ValueError):
    """A sweep specification that cannot run: unknown field, empty axis, a value a scene or the settings refuse."""


class UsageError(Exception):
    """A bad command-line argument: reported in one line, exit status 2."""


#: the errors a bad input raises: the command line reports them in one line with exit status 2
INPUT_ERRORS = (SceneError, ConfigError, NotASolutionError, SamplingError, CheckpointError)


# -- the numerics -------------------------------------------------------------------------------
class SolverFailure(RuntimeError):
    """The iteration broke (NaN, degenerate weights); ``partial`` holds what was computed.

    Attributes
    ----------
    partial : DriverResult or None
        The history and the last state.
    solution : Solution or None
        :func:`edwards_full.solve` sets it: what was computed, ready to write.
    """

    solution = None

    def __init__(self, message: str, partial=None) -> None:
        super().__init__(message)
        self.partial = partial


class StressControlError(RuntimeError):
    """The Lagrange multipliers could not be solved for."""


# -- diagnostics of a kept result ---------------------------------------------------------------
class NonConvergenceWarning(RuntimeWarning):
    """The fixed point was not reached within max_iter (the result is kept, marked converged = 0)."""


class StressTargetWarning(RuntimeWarning):
    """The converged loads miss the scene's target mean loads (the result is marked converged = 0)."""


class ForceTailWarning(RuntimeWarning):
    """A few contacts carry a large share of the force: the law's tail has run away."""


class SmallPopulationWarning(RuntimeWarning):
    """The Monte Carlo noise floor of P_f is large: too few grains for a resolved law."""


class ProposalTailWarning(RuntimeWarning):
    """The proposal's tail in t is lighter than the target's: weights of unbounded variance."""


class OversmoothingWarning(RuntimeWarning):
    """The force bandwidth is a sizeable fraction of the mean force: P(F) is smoothed out of shape."""


class KBiasWarning(RuntimeWarning):
    """Few candidates per grain: the ratio bias of self-normalised weights shifts the fixed point."""


class WeightDegeneracyWarning(RuntimeWarning):
    """The importance weights collapsed onto few candidates (mean per-grain ESS below 30 %)."""


# -- measured contact forces and packings (edwards_full.contacts, edwards_full.packings) -------------------
class ContactsError(ValueError):
    """A contact-force file that cannot be read as forces (missing column, negative force, ...): one line."""


class PackingError(RuntimeError):
    """The packing engine (LAMMPS) is missing, or a packing could not be made within the redraw budget."""


__all__ += ["ContactsError", "PackingError"]
