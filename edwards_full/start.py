"""Start laws of the contact forces for the fixed-point iteration."""
from __future__ import annotations

import numpy as np

from .config import START_LAWS

__all__ = ["draw_start_forces", "START_LAWS"]


def draw_start_forces(name: str, n: int, mean: float, rng: np.random.Generator) -> np.ndarray:
    """Independent contact forces from a named start law with the given mean.

    Parameters
    ----------
    name : {"exponential", "uniform", "half-normal"}
        ``uniform`` is uniform on [0, 2 mean].
    n : int
    mean : float
    rng : numpy.random.Generator

    Returns
    -------
    ndarray, shape (n,)
    """
    if name == "exponential":
        return rng.exponential(mean, size=n)
    if name == "uniform":
        return rng.uniform(0.0, 2.0 * mean, size=n)
    if name == "half-normal":
        return np.abs(rng.normal(0.0, mean * np.sqrt(np.pi / 2), size=n))
    raise ValueError(f"unknown start law {name!r}; choose one of {', '.join(START_LAWS)}")
