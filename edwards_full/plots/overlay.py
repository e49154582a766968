"""The comparison of several solutions on the same axes (Fig. compare and its relatives).

:func:`plot_overlay` writes one figure per quantity (P_f, P_x, P_w, P_st
marginals), each drawn by an ``_overlay_*`` function from the solutions by
legend label, every solution in its own line style and colour
(:func:`_styles`).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Iterable, Iterator, Mapping

import numpy as np
import xarray as xr
from matplotlib.figure import Figure

from .common import (PF_BAND_LABEL, _band, _log_ylim, _missing, _positive, _pst_arrays, _pst_marginals, _pw_rows,
                     _resolved_floor, _rotation_label, _tidy_log, _xy)
from .figure import TITLE_PAD, Margins, PathLike, _check_format, _finish, new_figure, save_figure

_OVERLAY_STYLES = ("-", "--", ":", "-.")


def _styles(labels: Iterable[str]) -> dict[str, tuple[str, str]]:
    """(line style, colour) of each solution's label, in order: styles repeat after four, colours after ten."""
    return {lab: (_OVERLAY_STYLES[i % len(_OVERLAY_STYLES)], f"C{i % 10}") for i, lab in enumerate(labels)}


def _curves(datasets: Mapping[str, xr.Dataset], sty: dict,
            name: str) -> Iterator[tuple[str, xr.Dataset, np.ndarray, np.ndarray, str, str]]:
    """(label, solution, x, y, line style, colour) of the 1-d variable ``name`` of each solution that has it."""
    for lab, ds in datasets.items():
        xy = _xy(ds, name)
        if xy is not None:
            yield (lab, ds, *xy, *sty[lab])


def plot_overlay(datasets: Mapping[str, xr.Dataset], outdir: PathLike, fmt: str = "png",
                 dpi: float | None = None) -> list[Path]:
    """Same-axes comparison of several solutions (Fig. compare and its relatives).

    Writes ``overlay_pf.png`` (P_f linear with a log-log inset below f = 1, and
    semilog: the tail, where full and MSA differ; +-2 sigma bands from ``P_f_err``),
    ``overlay_px.png`` (P_x semilog), ``overlay_pw.png`` (P_w semilog, one
    panel per rotation of the first solution) and ``overlay_pst.png`` (the t
    marginal of P_st, semilog, and the s marginal, linear).  A solution that
    lacks a variable is left out of that figure.

    Parameters
    ----------
    datasets : mapping of str to xarray.Dataset
        Legend label -> solution, e.g. ``{"full": ds1, "msa-1": ds2}``.
    outdir : str or Path
        Created if needed.
    fmt : {"png", "pdf", "svg"}
    dpi : float, optional

    Returns
    -------
    list of Path
    """
    _check_format(fmt, dpi)
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    sty = _styles(datasets)
    paths: list[Path] = []
    for name, figure in (("pf", _overlay_pf), ("px", _overlay_px), ("pw", _overlay_pw), ("pst", _overlay_pst)):
        paths.append(outdir / f"overlay_{name}.{fmt}")
        save_figure(_finish(figure(datasets, sty)), paths[-1], dpi)
    return paths


def _overlay_pf(datasets: Mapping[str, xr.Dataset], sty: dict) -> Figure:
    """P_f, linear with log-log inset, and semilog (the tail, where full and MSA differ), each with its
    +-2 sigma Monte Carlo band (a figure of :func:`plot_overlay`)."""
    fig = new_figure((11.0, 4.5), Margins(left=0.7, ncols=2, wgap=0.85))
    ax, ax_log = fig.subplots(1, 2)
    ax_log.set_yscale("log")
    ins = ax.inset_axes([0.52, 0.5, 0.45, 0.45])
    fmax, low, every = 0.0, [], []
    banded = False
    for lab, ds, f, P, ls, col in _curves(datasets, sty, "P_f"):
        for a in (ax, ax_log):
            banded |= _band(a, ds, "P_f_err", f, P, col)
        ax.plot(f, P, ls, color=col, lw=1.3, label=lab)
        ax_log.plot(f, _positive(P), ls, color=col, lw=1.3, label=lab)
        sel = (f > 0) & (f < 1)
        ins.loglog(f[sel], _positive(P[sel]), ls, color=col, lw=1)
        _tidy_log(ins, "xy")
        low.append(_positive(P[sel]))
        every.append(_resolved_floor(ds, P))
        fmax = max(fmax, float(f.max()))
    if fmax > 0:
        for a in (ax, ax_log):
            a.set_xlim(0, fmax)
        ax.set_ylim(bottom=0)
        _log_ylim(ins, *low, pad=1.5)
        _log_ylim(ax_log, *every)
        if banded:
            ax.fill_between([], [], [], color="0.6", alpha=0.3, lw=0, label=PF_BAND_LABEL)
        # under the inset, above the tail (as plot_pf's): at the lower left the tails ran through it
        ax.legend(fontsize=8, loc="lower right", bbox_to_anchor=(1.0, 0.1), frameon=False)
        ax_log.legend(fontsize=8, loc="upper right", frameon=False)
    ins.set_xlabel("$f$", fontsize=7, labelpad=1)
    ins.tick_params(labelsize=7)
    for a in (ax, ax_log):
        a.set_xlabel(r"$f = F/\langle F\rangle$")
        a.set_ylabel(r"$P_f(f)$")
    ax.set_title("Contact force magnitude: comparison", fontsize=9, y=1.0, pad=TITLE_PAD)
    ax_log.set_title("semilog: the tail", fontsize=9, y=1.0, pad=TITLE_PAD)
    return fig


def _overlay_px(datasets: Mapping[str, xr.Dataset], sty: dict) -> Figure:
    """P_x, semilog (a figure of :func:`plot_overlay`)."""
    fig = new_figure(margins=Margins())
    ax = fig.add_subplot()
    ys, xmax = [], 0.0
    for lab, _, fx, P, ls, col in _curves(datasets, sty, "P_fx"):
        ax.semilogy(fx, _positive(P), ls, color=col, lw=1.3, label=lab)
        ys.append(_positive(P))
        xmax = max(xmax, float(fx.max()))
    if ys:
        _log_ylim(ax, *ys)
        ax.set_xlim(0, xmax)
        ax.legend(fontsize=8, loc="upper right", frameon=False)
    ax.set_xlabel(r"$f_x = |F_x|/\langle |F_x|\rangle$")
    ax.set_ylabel(r"$P_x(f_x)$")
    ax.set_title("Cartesian force component: comparison", fontsize=9, y=1.0, pad=TITLE_PAD)
    return fig


def _overlay_pw(datasets: Mapping[str, xr.Dataset], sty: dict) -> Figure:
    """P_w, one panel per rotation (a figure of :func:`plot_overlay`)."""
    rows = {lab: _pw_rows(ds) for lab, ds in datasets.items()}
    ref = next((r for r in rows.values() if r), [])
    rotations = [phi for phi, _, _ in ref] or [0.0]
    fig = new_figure((4.0 * len(rotations), 4.0), Margins(ncols=len(rotations), wgap=0.55))
    axes = fig.subplots(1, len(rotations), squeeze=False)[0]
    for ax, phi in zip(axes, rotations):
        ys = []
        for lab, rr in rows.items():
            match = [(w, P) for p, w, P in rr if math.isclose(p, phi, abs_tol=1e-6)]
            if not match:
                continue
            w, P = match[0]
            ls, col = sty[lab]
            ax.semilogy(w, _positive(P), ls, color=col, lw=1.3, label=lab)
            ys.append(_positive(P))
        if ys:
            _log_ylim(ax, *ys)
            ax.set_xlim(left=0)
            ax.legend(fontsize=8, loc="lower left", frameon=False)
        else:
            _missing(ax, "P_w")
        ax.set_xlabel(r"$w/\langle w\rangle$")
        ax.set_title(f"rotation {_rotation_label(phi)}", fontsize=9, y=1.0, pad=TITLE_PAD)
    axes[0].set_ylabel(r"$P_w(w)$")
    return fig


def _overlay_pst(datasets: Mapping[str, xr.Dataset], sty: dict) -> Figure:
    """P_st marginals (a figure of :func:`plot_overlay`)."""
    fig = new_figure((10.0, 4.0), Margins(ncols=2, wgap=0.85))
    ax_t, ax_s = fig.subplots(1, 2)
    yts = []
    for lab, ds in datasets.items():
        arr = _pst_arrays(ds)
        if arr is None:
            continue
        s, t, P = arr
        Ps, Pt = _pst_marginals(s, t, P)
        ls, col = sty[lab]
        ax_t.semilogy(t, _positive(Pt), ls, color=col, lw=1.3, label=lab)
        ax_s.plot(s, Ps, ls, color=col, lw=1.3, label=lab)
        yts.append(_positive(Pt))
    if yts:
        _log_ylim(ax_t, *yts)
        ax_s.set_xlim(-1, 1)
        ax_s.set_ylim(bottom=0)
        for a in (ax_t, ax_s):
            a.legend(fontsize=8, frameon=False)
    ax_t.set_xlabel(r"$t/\langle t\rangle$")
    ax_t.set_ylabel(r"$\int P_{st}\,ds$")
    ax_s.set_xlabel("$s$")
    ax_s.set_ylabel(r"$\int P_{st}\,dt$")
    ax_t.set_title("(a) t marginal", fontsize=9, y=1.0, pad=TITLE_PAD)
    ax_s.set_title("(b) s marginal", fontsize=9, y=1.0, pad=TITLE_PAD)
    return fig
