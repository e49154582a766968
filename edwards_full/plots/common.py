"""What the solution and overlay figures share: reading a solution Dataset, and drawing on an Axes.

Reading (tolerant of absent or all-NaN variables, which come back as None):
:func:`_var`, :func:`_scalar`, :func:`_params` (a fit's values, None where it
failed, :func:`_fit_failed`), :func:`_xy` (a 1-d curve), :func:`_pw_rows` (P_w
per rotation), :func:`_pst_arrays` and :func:`_pst_marginals` (the P_st grid
and its marginals).  Drawing: log-axis limits and ticks (:func:`_positive`,
:func:`_log_ylim`, :func:`_tidy_log`), titles naming the solution
(:func:`_title`), the note of a missing panel (:func:`_missing`) and the
+-2 sigma Monte Carlo band of P_f (:func:`_band`, :func:`_resolved_floor`).
"""
from __future__ import annotations

import math
import re
from fractions import Fraction
from typing import Sequence

import numpy as np
import xarray as xr
from matplotlib import ticker
from matplotlib.axes import Axes

from .figure import TITLE_PAD

# ----------------------------------------------------------------------------
# reading a solution Dataset
# ----------------------------------------------------------------------------

def _var(ds: xr.Dataset, name: str) -> xr.DataArray | None:
    """The variable ``name`` if present and not all-NaN, else None."""
    if name not in ds.variables:
        return None
    da = ds[name]
    try:
        if da.size == 0 or not np.isfinite(np.asarray(da.values, float)).any():
            return None
    except (TypeError, ValueError):
        return None
    return da


def _scalar(ds: xr.Dataset, name: str) -> float | None:
    """Scalar variable (or attribute) ``name`` as a finite float, else None."""
    val = None
    if name in ds.variables:
        val = ds[name].values
    elif name in ds.attrs:
        val = ds.attrs[name]
    if val is None:
        return None
    try:
        x = float(np.asarray(val, float).ravel()[0])
    except (TypeError, ValueError, IndexError):
        return None
    return x if math.isfinite(x) else None


def _fit_failed(ds: xr.Dataset, names: Sequence[str]) -> str:
    """'' or the message of a fit flagged failed (``ok`` = 0 on its values): its curve is not drawn."""
    for n in names:
        if n in ds.variables and str(ds[n].attrs.get("ok", 1)) in ("0", "False"):
            return str(ds[n].attrs.get("message", "failed"))
    return ""


def _params(ds: xr.Dataset, names: Sequence[str]) -> tuple[float, ...] | None:
    """All of the scalars ``names`` (see :func:`_scalar`), or None if any is missing or the fit failed."""
    if _fit_failed(ds, names):
        return None
    vals = [_scalar(ds, n) for n in names]
    return None if any(v is None for v in vals) else tuple(vals)  # type: ignore[arg-type]


def _xy(ds: xr.Dataset, name: str, dim: str | None = None) -> tuple[np.ndarray, np.ndarray] | None:
    """(coordinate, values) of a 1-d variable, or None if it is missing."""
    da = _var(ds, name)
    if da is None or da.ndim != 1:
        return None
    dim = dim or da.dims[0]
    x = np.asarray(da[dim].values if dim in da.coords else np.arange(da.size), float)
    return x, np.asarray(da.values, float)


def _widths(x: np.ndarray) -> np.ndarray:
    """Cell widths of a grid of centres (uniform or not)."""
    x = np.asarray(x, float)
    if x.size < 2:
        return np.ones_like(x)
    return np.abs(np.gradient(x))


def _pst_marginals(s: np.ndarray, t: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(P_s(s), P_t(t)) of a gridded joint density P(s, t) (rectangle rule)."""
    P = np.nan_to_num(np.asarray(P, float))
    return P @ _widths(t), _widths(s) @ P


def _pst_arrays(ds: xr.Dataset) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(s, t, P_st) of the solution, P_st of shape (s.size, t.size), or None if it is missing."""
    da = _var(ds, "P_st")
    if da is None or da.ndim != 2:
        return None
    sdim = "s_st" if "s_st" in da.dims else da.dims[0]
    tdim = "t" if "t" in da.dims else da.dims[1]
    da = da.transpose(sdim, tdim)
    return (np.asarray(da[sdim].values, float), np.asarray(da[tdim].values, float),
            np.asarray(da.values, float))


def _pw_rows(ds: xr.Dataset) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """(rotation, w, P_w) for every rotation of the solution."""
    da = _var(ds, "P_w")
    if da is None:
        return []
    if "rotation" not in da.dims:
        da = da.expand_dims(rotation=[0.0])
    da = da.transpose("rotation", ...)
    wdim = [d for d in da.dims if d != "rotation"][0]
    w = np.asarray(da[wdim].values, float)
    rot = np.asarray(da["rotation"].values, float) if "rotation" in da.coords else np.zeros(da.sizes["rotation"])
    return [(float(r), w, np.asarray(da.values[i], float)) for i, r in enumerate(rot)]


# ----------------------------------------------------------------------------
# drawing
# ----------------------------------------------------------------------------

def _positive(y: np.ndarray) -> np.ndarray:
    """Copy of y with non-positive / non-finite entries set to NaN (for log axes)."""
    y = np.array(y, float)
    y[~(np.isfinite(y) & (y > 0))] = np.nan
    return y


def _log_ylim(ax: Axes, *ys: np.ndarray, pad: float = 3.0) -> None:
    """Limit a log y axis to the positive range of the data ``ys`` (fits may run far below)."""
    vals = np.concatenate([np.asarray(y, float).ravel() for y in ys]) if ys else np.array([])
    vals = vals[np.isfinite(vals) & (vals > 0)]
    if vals.size:
        ax.set_ylim(vals.min() / pad, vals.max() * pad)


def _tidy_log(ax: Axes, axes: str = "y") -> None:
    """Plain 1-2-5 tick labels on a narrow log axis (no cluttered minor labels)."""
    for name in axes:
        axis = ax.xaxis if name == "x" else ax.yaxis
        axis.set_major_locator(ticker.LogLocator(base=10.0, subs=(1.0, 2.0, 5.0)))
        axis.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:g}"))
        axis.set_minor_formatter(ticker.NullFormatter())


def _label(ds: xr.Dataset) -> str:
    """Short description of a solution from its attrs (method, protocol, grains)."""
    parts = []
    for key, fmt in (("method", "{}"), ("fabric_protocol", "fabric {}"), ("n_grains", "N = {}")):
        if key in ds.attrs:
            parts.append(fmt.format(ds.attrs[key]))
    conv = ds.attrs.get("converged")
    if conv is not None:
        try:
            if not int(conv):
                parts.append("not converged")
        except (TypeError, ValueError):
            pass
    return ", ".join(parts)


#: inches per character of a 9 pt title (DejaVu Sans: digits 0.64 em, lower case ~0.55 em; the main job's
#: titles average 0.069), a little generous: it only decides whether a title goes on two lines
_TITLE_CHAR_IN = 0.072
_TITLE_LINE_IN = 9 * 1.2 / 72


def _title(ax: Axes, ds: xr.Dataset, text: str) -> None:
    """Title ``text  [method, fabric, N]``; the bracket on a line of its own where the title would
    run off the figure (fixed margins: nothing else makes room for it), the top margin grown to
    hold every line."""
    # y = 1.0 here and on every title of the plots: a title placed automatically is moved above
    # whatever of its axes (and insets, twins) reaches over the top, at the cost of their tight
    # boxes in every draw; nothing of these figures does.
    lab = _label(ds)
    title = f"{text}  [{lab}]" if lab else text
    fig = ax.get_figure()
    w, h = fig.get_size_inches()
    box = ax.get_position()
    centre = (box.x0 + box.x1) / 2
    room = 2 * w * min(centre, 1 - centre)  # inches: a centred title reaches both ways
    longest = max(len(re.sub(r"\\[a-zA-Z]+|[$\\{}^_]", "", line)) for line in title.split("\n"))
    if lab and longest * _TITLE_CHAR_IN > room:
        title = f"{text}\n[{lab}]"
    lines = title.count("\n") + 1
    if lines > 1:  # room above the axes for the extra lines
        top = fig.subplotpars.top - (lines - 1) * _TITLE_LINE_IN / h
        if top < fig.subplotpars.top:
            fig.subplots_adjust(top=top)
    ax.set_title(title, fontsize=9, y=1.0, pad=TITLE_PAD)


def _missing(ax: Axes, what: str) -> None:
    """Mark an axes whose data are absent from the solution."""
    ax.text(0.5, 0.5, f"{what}\nnot in this solution", ha="center", va="center",
            transform=ax.transAxes, color="0.4")
    ax.set_xticks([])
    ax.set_yticks([])


def _rotation_label(phi: float) -> str:
    """Angle in units of pi, e.g. ``0``, ``π/6``, ``π/4``."""
    fr = Fraction(phi / math.pi).limit_denominator(48)
    if abs(float(fr) * math.pi - phi) > 1e-6:
        return f"{phi:.3f}"
    if fr == 0:
        return "0"
    num = "" if fr.numerator == 1 else str(fr.numerator)
    return f"{num}π" if fr.denominator == 1 else f"{num}π/{fr.denominator}"


def _band(ax: Axes, ds: xr.Dataset, name: str, x: np.ndarray, y: np.ndarray, color: str,
          label: str | None = None) -> bool:
    """Shade y +- 2 sigma, sigma the variable ``name`` (on a log axis the band stops where it would cross 0)."""
    err = _xy(ds, name)
    if err is None or err[1].shape != y.shape:
        return False
    e = np.where(np.isfinite(err[1]), err[1], 0.0)
    lo, hi = y - 2 * e, y + 2 * e
    if ax.get_yscale() == "log":  # a band reaching 0 runs off the bottom of the axis (the limits are set apart)
        lo = np.where(lo > 0, lo, 1e-300)
    ax.fill_between(x, lo, hi, color=color, alpha=0.3, lw=0, label=label)
    return True


def _resolved_floor(ds: xr.Dataset, P: np.ndarray) -> np.ndarray:
    """P where it is resolved (its Monte Carlo error below a third of it: the part of a semilog axis
    worth its room), else P."""
    err = _xy(ds, "P_f_err")
    if err is None or err[1].shape != P.shape:
        return _positive(P)
    return _positive(np.where((err[1] > 0) & (3 * err[1] < P), P, np.nan))  # err = 0: no block saw that bin


PF_BAND_LABEL = r"$\pm 2\sigma$ Monte Carlo (batches of grains)"
