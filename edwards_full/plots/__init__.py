"""Figures of a solution Dataset (Results and Discussion of Metzger, PRE 70, 051303, 2004).

Every ``plot_*`` function takes a solution :class:`xarray.Dataset` with the
names of ``docs/FORMAT.md`` (``f``, ``P_f``, ``fx``, ``P_fx``, ``rotation``,
``w``, ``P_w``, ``s``, ``Psi_bar``, ``Psi_bar_density``, ``s_st``, ``t``,
``P_st``, ``s_c``, ``F1``, ``C_F``, ``theta_red``, ``P_theta``, the
per-iteration diagnostics and the scalar ``fit_*`` variables), returns the
:class:`matplotlib.figure.Figure`, and, when ``path`` is given, writes it in the
format of the path's suffix (``.png``, ``.pdf``, ``.svg``) at :data:`DPI` (or
``dpi``) and closes the figure.  :func:`plot_solution` and :func:`plot_overlay`
take ``fmt`` and ``dpi`` (the command line's ``--format`` and ``--dpi``).

Error bands are the Monte Carlo standard errors the file carries: ``P_f_err``
(batch means over blocks of the solver's grains; the law's common error is not
in it) and ``P_theta_err`` / ``P_theta_target_err`` (counts per bin), drawn as
+-2 sigma.  A fit flagged failed (``ok`` = 0 on its values) is not drawn.

Figures are built as bare :class:`~matplotlib.figure.Figure` objects on an
Agg canvas, so nothing is ever shown interactively and the caller's pyplot
backend is left alone.  They are laid out with fixed margins (:class:`Margins`,
held by ``tests/test_plots.py``: no label off the figure or touching another)
rather than by a layout engine, and drawn once per file: the main job's twenty
figures take 0.34-0.47 of the time they took laid out by constrained layout
(``python -m studies.figure_benchmark``, data/figure_benchmark.md).  Missing
optional variables and missing or NaN fits are tolerated: the corresponding curve is skipped (a panel whose data are
absent says so in place of the plot).

Paper figures reproduced: ``plot_pf`` (Fig. vectorPDF), ``plot_px``
(Fig. CartesianPDF), ``plot_pw`` (Fig. weight), ``plot_psi``
(Fig. GrainFactor), ``plot_pst`` (Fig. StructureFactor, as marginals of
P_st), ``plot_cf`` (Fig. FMCondS1) and ``plot_overlay`` (Fig. compare).

Modules: :mod:`~edwards_full.plots.figure` (the machinery of any figure of the
package: :func:`new_figure`, :class:`Margins`, :func:`save_figure`, the log tick
labels), :mod:`~edwards_full.plots.common` (reading a solution Dataset and the
drawing helpers the two kinds of figure share), :mod:`~edwards_full.plots.solution`
(the figures of one solution, :func:`plot_solution`) and
:mod:`~edwards_full.plots.overlay` (:func:`plot_overlay`).  Everything is
imported from here.
"""
from __future__ import annotations

# the constants too, as edwards_full.plots.DPI etc.
from .figure import (DPI, FORMATS, MINOR_TICK_DECADES, PNG_COMPRESS_LEVEL, TITLE_PAD, Margins,  # noqa: F401
                     PathLike, new_figure, save_figure)
from .common import PF_BAND_LABEL  # noqa: F401
from .overlay import plot_overlay
from .solution import (SOLUTION_FIGURE_NAMES, plot_cf, plot_convergence, plot_pf, plot_ptheta, plot_pst,  # noqa: F401
                       plot_psi, plot_pw, plot_px, plot_solution)
# private, for tests/test_plots.py and studies/figure_benchmark.py (which draw figures one by one)
from .overlay import _overlay_pf, _overlay_pst, _overlay_pw, _overlay_px, _styles  # noqa: F401
from .solution import _SOLUTION_FIGURES  # noqa: F401

__all__ = [
    "plot_pf", "plot_px", "plot_pw", "plot_psi", "plot_pst", "plot_cf",
    "plot_convergence", "plot_ptheta", "plot_solution", "plot_overlay", "new_figure", "save_figure", "Margins",
]
