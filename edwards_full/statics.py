"""Statics of a frictionless, rigid, four-contact grain (shared by every solver).

For angles theta and loads (w_x, w_y) the four contact forces solve the 4x4
system of Eq. (wmapping): right-hemisphere sum of F cos(theta) = w_x, left
sum of -F cos(theta) = w_x, top sum of F sin(theta) = w_y, bottom sum of
-F sin(theta) = w_y.  It is linear in the loads::

    F = w_x a(theta) + w_y b(theta) = (t/2) (c + s d),   c = a + b,  d = a - b,

with s = (w_x - w_y)/(w_x + w_y), t = w_x + w_y (Eq. stmap).  Stability
(every F > 0) does not depend on t and holds on one interval
``s_lo <= s <= s_hi`` inside [-1, 1], found here in closed form.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["GrainStatics", "solve_grains", "hemisphere_matrix", "stable_interval",
           "psi_bar", "conditional_force_pdf"]


def hemisphere_matrix(theta: np.ndarray) -> np.ndarray:
    """Rows (right, left, top, bottom) of Eq. (wmapping) for each grain.

    Parameters
    ----------
    theta : ndarray, shape (n, 4)

    Returns
    -------
    ndarray, shape (n, 4, 4)
        ``A @ F == (w_x, w_x, w_y, w_y)`` for equilibrium with those loads.
    """
    cos, sin = np.cos(theta), np.sin(theta)
    right, top = cos > 0, sin > 0
    return np.stack([np.where(right, cos, 0.0), np.where(~right, -cos, 0.0),
                     np.where(top, sin, 0.0), np.where(~top, -sin, 0.0)], axis=1)


@dataclass(frozen=True)
class GrainStatics:
    """Load-to-force maps and stable intervals of ``n`` grains.

    Attributes
    ----------
    theta : ndarray, shape (n, 4)
    c, d : ndarray, shape (n, 4)
        ``F = (t/2) (c + s d)``.
    s_lo, s_hi : ndarray, shape (n,)
        Stable interval of s; empty where ``s_lo >= s_hi``.
    """

    theta: np.ndarray
    c: np.ndarray
    d: np.ndarray
    s_lo: np.ndarray
    s_hi: np.ndarray

    @property
    def n(self) -> int:
        return self.theta.shape[0]

    @property
    def stable(self) -> np.ndarray:
        """Grains with a non-empty stable interval, shape (n,)."""
        return self.s_hi > self.s_lo

    @property
    def width(self) -> np.ndarray:
        return np.clip(self.s_hi - self.s_lo, 0.0, None)

    def forces(self, s: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Contact forces for loads (s, t).

        Parameters
        ----------
        s, t : ndarray, shape (n,) or (n, k)

        Returns
        -------
        ndarray, shape (n, 4) or (n, k, 4)
        """
        s, t = np.asarray(s), np.asarray(t)
        if s.ndim == 1:
            return 0.5 * t[:, None] * (self.c + s[:, None] * self.d)
        return 0.5 * t[..., None] * (self.c[:, None, :] + s[..., None] * self.d[:, None, :])

    def ray(self, s: np.ndarray) -> np.ndarray:
        """Forces per unit t along the ray of fixed s, g = (c + s d)/2; shape like forces(s, 1)."""
        return self.forces(s, np.ones_like(s))

    def subset(self, index) -> "GrainStatics":
        return GrainStatics(self.theta[index], self.c[index], self.d[index], self.s_lo[index], self.s_hi[index])


def stable_interval(c: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form interval of s on which every c + s d > 0, inside [-1, 1].

    Parameters
    ----------
    c, d : ndarray, shape (n, 4)

    Returns
    -------
    s_lo, s_hi : ndarray, shape (n,)
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        root = -c / d
    lower = np.where(d > 0, root, -np.inf)
    upper = np.where(d < 0, root, np.inf)
    s_lo = np.maximum(lower.max(axis=1), -1.0)
    s_hi = np.minimum(upper.min(axis=1), 1.0)
    # d == 0 exactly: stable for all s if c > 0, never otherwise
    never = np.any((d == 0) & (c <= 0), axis=1)
    s_hi = np.where(never, s_lo, s_hi)
    return s_lo, s_hi


def solve_grains(theta: np.ndarray) -> GrainStatics:
    """Solve the statics of every grain once.

    Parameters
    ----------
    theta : ndarray, shape (n, 4)

    Returns
    -------
    GrainStatics
    """
    theta = np.asarray(theta, dtype=float)
    if theta.ndim != 2 or theta.shape[1] != 4:
        raise ValueError(f"theta must have shape (n, 4), got {theta.shape}")
    from . import kernels

    # A (F) = (w_x, w_x, w_y, w_y) for the loads (1, 0) and (0, 1) gives the columns a, b
    # (hemisphere_matrix, numpy's solve; compiled: a pivoted elimination per grain), then
    # c = a + b, d = a - b and the closed-form interval (stable_interval)
    return GrainStatics(*kernels.grain_statics(theta))


def psi_bar(statics: GrainStatics, s_grid: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Grain factor: the (weighted) fraction of fabric draws stable at each s (Eq. findpsi).

    Parameters
    ----------
    statics : GrainStatics
    s_grid : ndarray, shape (m,)
    weights : ndarray, shape (n,), optional
        Weights of the fabric draws (the paper protocol's attempted-angle weights).

    Returns
    -------
    ndarray, shape (m,)
    """
    w = np.ones(statics.n) if weights is None else np.asarray(weights, float)
    w = w / w.sum()
    lo_order = np.argsort(statics.s_lo)
    hi_order = np.argsort(statics.s_hi)
    ok = statics.stable
    # fraction with s_lo <= s minus fraction with s_hi < s (stable grains only)
    cum_lo = np.concatenate([[0.0], np.cumsum((w * ok)[lo_order])])
    cum_hi = np.concatenate([[0.0], np.cumsum((w * ok)[hi_order])])
    n_lo = np.searchsorted(statics.s_lo[lo_order], s_grid, side="right")
    n_hi = np.searchsorted(statics.s_hi[hi_order], s_grid, side="left")
    return cum_lo[n_lo] - cum_hi[n_hi]


def conditional_force_pdf(statics: GrainStatics, s_grid: np.ndarray, f_edges: np.ndarray,
                          weights: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """C_F(F | s, t = 1) of Eq. (findC): force law of grains stable at s, at t = 1.

    Parameters
    ----------
    statics : GrainStatics
    s_grid : ndarray, shape (m,)
    f_edges : ndarray, shape (k + 1,)
        Uniform bin edges in F (force units at t = 1).
    weights : ndarray, shape (n,), optional

    Returns
    -------
    pdf : ndarray, shape (m, k)
        Normalised histogram per s (rows of zeros where no grain is stable).
    mean_F : ndarray, shape (m,)
        <F> at t = 1 given s.
    """
    from .density import uniform_histogram

    w = np.ones(statics.n) if weights is None else np.asarray(weights, float)
    pdf = np.zeros((len(s_grid), len(f_edges) - 1))
    mean_F = np.full(len(s_grid), np.nan)
    for i, s in enumerate(s_grid):  # a few dozen s values; vectorised over grains
        ok = (statics.s_lo <= s) & (s <= statics.s_hi) & statics.stable
        if not ok.any():
            continue
        F = 0.5 * (statics.c[ok] + s * statics.d[ok])
        ww = np.repeat(w[ok], 4)
        hist = uniform_histogram(F, ww, f_edges)
        pdf[i] = hist / (hist.sum() * np.diff(f_edges))  # np.histogram's density=True
        mean_F[i] = np.average(F.ravel(), weights=ww)
    return pdf, mean_F
