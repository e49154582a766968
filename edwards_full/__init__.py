"""edwards_full: Metzger's Edwards-ensemble transport equation for 2D frictionless
four-contact grains, solved in full (exact structure factor) and in the Mean
Structure Approximation (MSTE, methods 1 and 2).

>>> from edwards_full import Scene, SolverConfig, solve
>>> sol = solve(Scene(), SolverConfig(method="msa-1", n_grains=2000, max_iter=30), seed=1)
>>> sol.dataset.attrs["method"]
'msa-1'
"""
__version__ = "0.1.0"

from .config import ConfigError, SolverConfig  # noqa: E402
from .scene import Fabric, Scene, SceneError, Stress, Symmetry  # noqa: E402
from .api import Solution, solve  # noqa: E402
from .fixedpoint import NonConvergenceWarning, SmallPopulationWarning, SolverFailure, StressTargetWarning  # noqa: E402,E501

__all__ = ["Scene", "Fabric", "Stress", "Symmetry", "SolverConfig", "solve", "Solution",
           "SceneError", "ConfigError", "NonConvergenceWarning", "SolverFailure", "StressTargetWarning",
           "SmallPopulationWarning", "__version__"]
