"""Outputs a sweep may request beyond the solution file's (``"outputs": [...]`` in the specification).

A point file is the point's solution file, and most of what a study wants of a point is in it (P_f, the
fits, the whole history).  What is not is what needs the Solution object itself (the pooled grains):
such an output is computed where the point is solved, on the worker, and travels in the point file as
the attribute ``sweep_output_<name>``; the combined file holds it as the variable ``<name>`` over the
sweep's axes (then its own dimensions), NaN where a point has no solution.  Each is named here once, with
its schema entry in :data:`edwards_full.schema.SWEEP` ("Requested outputs").
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

#: the pooled-grain histogram's bin edges: 160 bins of 0.05 on [0, 8] (the driver's residual grid,
#: :func:`edwards_full.fixedpoint.residual_grid`, and the grid the studies' L1 distances use)
POOLED_EDGES = np.linspace(0.0, 8.0, 161)


@dataclass(frozen=True)
class Output:
    """One requested output.

    Attributes
    ----------
    name : str
        Its variable in the combined file (an entry of :data:`edwards_full.schema.SWEEP`).
    compute : callable
        ``compute(solution) -> float or ndarray`` (a :class:`~edwards_full.api.Solution`).
    shape : tuple of int
        The shape of one point's value (``()`` for a scalar).
    measured : bool
        A measurement (a time), not a function of the specification: it joins ``timing_variables``.
    """

    name: str
    compute: Callable[[Any], Any]
    shape: tuple[int, ...] = ()
    measured: bool = False

    def value(self, solution) -> np.ndarray:
        v = np.asarray(self.compute(solution), dtype=float)
        if v.shape != self.shape:
            raise ValueError(f"output {self.name}: shape {v.shape}, expected {self.shape}")
        return v

    def fill(self) -> np.ndarray | float:
        return np.full(self.shape, np.nan) if self.shape else np.nan


def _pf_pooled(sol) -> np.ndarray:
    from ..fixedpoint import pf_histogram

    return pf_histogram(sol.result.pooled_parts(), POOLED_EDGES)  # per pooled iteration: no pool of them all


def _last4(key: str) -> Callable[[Any], float]:
    return lambda sol: float(np.mean(sol.result.history[key][-4:]))


def _ratio(mean_w_x: float, mean_w_y: float) -> float:
    """<w_x>/<w_y> of the pooled grains, from their per-iteration means (each grain's weights sum to 1, so
    this is GrainSample.load_ratio of the pool, to rounding, without making the pool)."""
    return float(mean_w_x / mean_w_y)


def _seconds_to_convergence(sol) -> float:
    """Wall seconds of the solve's history at its convergence (its last iteration if it did not converge)."""
    h = sol.result.history
    it = sol.result.converged_at if sol.result.converged_at is not None else len(h["wall_time"]) - 1
    return float(h["wall_time"][it])


#: every output a sweep may request, by name
OUTPUTS: dict[str, Output] = {o.name: o for o in (
    Output("P_f_pooled", _pf_pooled, (POOLED_EDGES.size - 1,)),
    Output("load_ratio_pooled", lambda sol: _ratio(*sol.result.pooled_mean_loads())),
    Output("ess_last4", _last4("ess")),
    Output("ess_global_last4", _last4("ess_global")),
    Output("seconds_to_convergence", _seconds_to_convergence, measured=True),
)}


def compute_outputs(names, solution) -> dict[str, Any]:
    """The point file's ``sweep_output_<name>`` attributes for the requested ``names``."""
    values = {n: OUTPUTS[n].value(solution) for n in names}
    return {f"sweep_output_{n}": v if v.shape else float(v) for n, v in values.items()}
