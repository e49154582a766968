"""Scale control shared by the solvers: flat rescaling and exponential tilting.

The recursion is scale covariant at lambda = 0, so for isotropic stress a flat
rescale of the loads each iteration is equivalent to a Lagrange multiplier
(Sec. III).  For anisotropic stress the ratio <w_x>/<w_y> needs
lambda_x != lambda_y: the weights are tilted by exp(-lambda_x w_x - lambda_y w_y)
and lambda is solved each iteration so that the weighted mean loads hit the
scene's targets.
"""
from __future__ import annotations

import numpy as np

__all__ = ["solve_tilt", "StressControlError"]


class StressControlError(RuntimeError):
    """The Lagrange multipliers could not be solved for."""


def solve_tilt(moments, target: tuple[float, float], lam0: tuple[float, float] = (0.0, 0.0),
               max_iter: int = 40, rtol: float = 1e-9) -> tuple[np.ndarray, int]:
    """Newton solve of the mean loads m(lambda) = target.

    Parameters
    ----------
    moments : callable
        ``moments(lam) -> (mean, cov)``: the tilted mean loads, shape (2,), and
        the mean within-grain covariance, shape (2, 2) (d mean / d lambda = -cov).
    target : (float, float)
        Target <w_x>, <w_y>.
    lam0 : (float, float)
        Starting multipliers (the previous iteration's).

    Returns
    -------
    lam : ndarray, shape (2,)
    n_iter : int
    """
    lam = np.asarray(lam0, dtype=float).copy()
    target = np.asarray(target, dtype=float)
    for it in range(1, max_iter + 1):
        mean, cov = moments(lam)
        err = mean - target
        if np.all(np.abs(err) <= rtol * target):
            return lam, it
        try:
            step = np.linalg.solve(cov, err)  # m(lam + dl) ~ m - cov dl
        except np.linalg.LinAlgError:
            raise StressControlError(f"singular load covariance {cov.tolist()} at lambda={lam.tolist()}") from None
        # keep the step modest: tilting too hard at once can empty the tail
        scale = np.max(np.abs(step) * target)
        if scale > 0.5:
            step *= 0.5 / scale
        lam += step
        if not np.all(np.isfinite(lam)):
            raise StressControlError("lambda became non-finite")
    mean, _ = moments(lam)
    if np.any(np.abs(mean - target) > 1e-4 * target):
        raise StressControlError(
            f"lambda solve did not converge: mean loads {mean.tolist()} vs target {target.tolist()} "
            f"at lambda={lam.tolist()}")
    return lam, max_iter
