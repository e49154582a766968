"""The figure machinery of the package: bare Agg figures with fixed margins, and their saving.

Any figure of the package is made here (the solution and overlay figures of
:mod:`edwards_full.plots`, and those of :mod:`edwards_full.compare`,
:mod:`edwards_full.sweep` and the studies): :func:`new_figure` builds a bare
:class:`~matplotlib.figure.Figure` on an Agg canvas, so nothing is ever shown
interactively and the caller's pyplot backend is left alone, laid out with
fixed margins (:class:`Margins`) rather than by a layout engine;
:func:`save_figure` writes it, drawn once, in the format of the path's suffix
(:data:`FORMATS`) at :data:`DPI`.  The plots' figures also pass through
:func:`_finish` (log tick labels in plain text, :class:`_PlainLogFormatter`;
no minor ticks on wide log axes), and their mathtext is parsed once for all
figures (:func:`_share_mathtext`).  Why each of these: data/figure_benchmark.md.
"""
from __future__ import annotations

import math
import re
from pathlib import Path
from typing import NamedTuple

import matplotlib
from matplotlib import ticker
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

#: dots per inch of a written figure (``--dpi``); vector formats keep it for their raster parts
DPI = 120
#: the formats figures are written in (``--format``)
FORMATS = ("png", "pdf", "svg")
PathLike = str | Path
#: zlib level of PNG files: 3 writes them in 40 % of the time of PIL's default 6, 6 % larger
#: (data/figure_benchmark.md)
PNG_COMPRESS_LEVEL = 3
#: points between an axes and its title: clear of a y tick label at the top of the axis
TITLE_PAD = 8.0


def new_figure(figsize: tuple[float, float] = (6.0, 4.5),
               margins: Margins | None = None) -> Figure:
    """A bare Figure attached to an Agg canvas (no pyplot, nothing shown).

    Without ``margins`` it is laid out by matplotlib's constrained layout when saved; with them
    (inches, see :class:`Margins`) its subplot grid has those fixed margins and gaps and no
    layout engine: the figures of :mod:`edwards_full.plots`, whose decorations are known in advance, are laid
    out so (constrained layout measures every axis twice per save).
    """
    fig = Figure(figsize=figsize, layout="constrained" if margins is None else None)
    FigureCanvasAgg(fig)
    if margins is not None:
        margins.apply(fig)
    return fig


class Margins(NamedTuple):
    """Fixed margins of a figure's subplot grid, in inches: the room of the tick labels, axis labels
    and titles around it, and the gaps between its ``ncols`` columns and ``nrows`` rows."""

    left: float = 0.75
    right: float = 0.25
    bottom: float = 0.55
    top: float = 0.3
    ncols: int = 1
    wgap: float = 0.0
    nrows: int = 1
    hgap: float = 0.0

    def apply(self, fig: Figure) -> None:
        w, h = fig.get_size_inches()
        cell_w = (w - self.left - self.right - (self.ncols - 1) * self.wgap) / self.ncols
        cell_h = (h - self.bottom - self.top - (self.nrows - 1) * self.hgap) / self.nrows
        fig.subplots_adjust(left=self.left / w, right=1 - self.right / w, bottom=self.bottom / h,
                            top=1 - self.top / h, wspace=self.wgap / cell_w, hspace=self.hgap / cell_h)


_MATHTEXT: dict[type, object] = {}


def _share_mathtext(renderer) -> None:
    """Let a renderer parse mathtext through the parser of the first renderer of its class.

    Each renderer makes its own parser, and parses are cached per parser: every figure would
    parse its labels afresh (pyparsing, several ms each: a sixth of the main job's figure time).
    The cache is keyed by text, font properties and dpi, so one parser serves every figure."""
    own = getattr(renderer, "mathtext_parser", None)
    if own is not None:
        renderer.mathtext_parser = _MATHTEXT.setdefault(type(renderer), own)


def save_figure(fig: Figure, path: PathLike | None, dpi: float | None = None) -> Figure:
    """Save ``fig`` if ``path`` is given, in its suffix's format (png without one), at ``dpi`` (default
    :data:`DPI`; vector formats keep it for their raster parts), then release it.

    The figure is drawn once: its layout engine (``new_figure``'s constrained layout) is run here,
    at the output dpi, and switched off for the draw that writes the file (``savefig`` with an
    engine draws the whole figure twice, once to lay it out); the engine is put back afterwards,
    so a later save lays the figure out afresh.  PNG is written at zlib level
    :data:`PNG_COMPRESS_LEVEL`.
    """
    if path is not None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        fmt = path.suffix.lstrip(".").lower() or "png"
        if fmt not in FORMATS:
            raise ValueError(f"figure format {fmt!r} of {path}: use one of {', '.join(FORMATS)}")
        dpi = DPI if dpi is None else dpi
        engine = fig.get_layout_engine()
        fig.set_dpi(dpi)  # lay out and draw with the text extents of the output (savefig sets this dpi)
        if fmt == "png" and isinstance(fig.canvas, FigureCanvasAgg):
            _share_mathtext(fig.canvas.get_renderer())  # the renderer savefig reuses: same size, dpi
        if engine is not None:
            engine.execute(fig)
            fig.set_layout_engine(None)
        try:
            # PDF fonts as TrueType (Type 42), not matplotlib's default Type 3, which journals' checks refuse
            # (its font subsetting costs about 0.3 s a PDF figure: 3.8 against 1.4 s for a solution's 8)
            with matplotlib.rc_context({"pdf.fonttype": 42}):
                fig.savefig(path, dpi=dpi, format=fmt,
                            **({"pil_kwargs": {"compress_level": PNG_COMPRESS_LEVEL}} if fmt == "png" else {}))
        finally:
            if engine is not None:
                fig.set_layout_engine(engine)
        # "closing": a bare Figure is not registered with pyplot, so there is no
        # window or global state to release; it is freed with its last reference.
    return fig


def _check_format(fmt: str, dpi: float | None) -> None:
    """Refuse, before any figure is drawn, a format not in :data:`FORMATS` or a dpi outside [10, 2400]."""
    if fmt not in FORMATS:
        raise ValueError(f"figure format {fmt!r}: use one of {', '.join(FORMATS)}")
    if dpi is not None and not (isinstance(dpi, (int, float)) and math.isfinite(dpi) and 10 <= dpi <= 2400):
        raise ValueError(f"dpi must be a number in [10, 2400], got {dpi!r}")


_SUPERSCRIPT = str.maketrans("-−0123456789", "⁻⁻⁰¹²³⁴⁵⁶⁷⁸⁹")
_MATH_POWER = re.compile(r"^\$\\mathdefault\{([^$]*)\}\$$")
#: log axes spanning more decades than this get no minor ticks: 8 a decade crowd them, and they were
#: most of the ticks of a semilog panel (56-72 of ~80), each tick five matplotlib artists
MINOR_TICK_DECADES = 4.0


class _PlainLogFormatter(ticker.LogFormatterSciNotation):
    """matplotlib's log tick labels (10^-3, 2x10^-3) as plain text with Unicode superscripts.

    The same labels at the same ticks; as mathtext each costs a pyparsing parse (several ms) in
    every figure: 0.4-0.8 s of the 5.5 s of one solution's figures and the overlays.
    """

    def __call__(self, x, pos=None):
        label = super().__call__(x, pos)
        m = _MATH_POWER.match(label)
        if m is None:
            return label
        text = m.group(1).replace(r"\times", "×")
        return re.sub(r"\^\{([^}]*)\}", lambda g: g.group(1).translate(_SUPERSCRIPT), text)


def _finish(fig: Figure) -> Figure:
    """Cheaper ticks on a figure of :mod:`edwards_full.plots`, before it is saved: log axes labelled in plain text
    (:class:`_PlainLogFormatter`) and without minor ticks beyond :data:`MINOR_TICK_DECADES`."""
    for ax in [a for top in fig.axes for a in (top, *top.child_axes)]:
        for axis, lim in ((ax.xaxis, ax.get_xlim), (ax.yaxis, ax.get_ylim)):
            if axis.get_scale() != "log":
                continue
            for fmt in (axis.get_major_formatter(), axis.get_minor_formatter()):
                if type(fmt) is ticker.LogFormatterSciNotation:  # the default: relabel it in place
                    fmt.__class__ = _PlainLogFormatter  # (a subclass without state of its own)
            lo, hi = sorted(lim())
            if lo > 0 and math.log10(hi / lo) > MINOR_TICK_DECADES:
                axis.set_minor_locator(ticker.NullLocator())
    return fig


def _done(fig: Figure, path: PathLike | None) -> Figure:
    """The last step of every ``plot_*``: :func:`_finish` the figure, then :func:`save_figure` it to ``path``."""
    return save_figure(_finish(fig), path)
