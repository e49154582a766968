"""The figures of one solution: ``plot_pf`` ... ``plot_ptheta``, and :func:`plot_solution`, which writes them all.

Each ``plot_*`` takes a solution :class:`xarray.Dataset`, draws one paper
figure (or a diagnostic: convergence, P_theta against its target) with the
fits the file carries, and writes it when given a path; see
:mod:`edwards_full.plots` for what each reproduces.  The helpers here serve
one figure each (the P_f inset, the tail line, the P_theta target).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np
import xarray as xr
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from .. import observables as ob
from .common import (PF_BAND_LABEL, _band, _fit_failed, _log_ylim, _missing, _params, _positive, _pst_arrays,
                     _pst_marginals, _pw_rows, _resolved_floor, _rotation_label, _scalar, _tidy_log, _title,
                     _var, _widths, _xy)
from .figure import TITLE_PAD, Margins, PathLike, _check_format, _done, new_figure, save_figure

_ROTATION_STYLES = ((0.0, "-"), (math.pi / 6, ":"), (math.pi / 4, "--"))


def _rotation_style(phi: float) -> str:
    """Line style of an axis rotation in :func:`plot_pw` (the paper's: 0 solid, pi/6 dotted, pi/4 dashed)."""
    for ref, ls in _ROTATION_STYLES:
        if math.isclose(phi, ref, abs_tol=1e-6):
            return ls
    return "-."


def _fmt(v: float) -> str:
    """A fitted value in a legend (three significant digits)."""
    return f"{v:.3g}"


def _powerlaw_amplitude(f: np.ndarray, P: np.ndarray, alpha: float,
                        window: tuple[float, float] = (0.2, 0.9)) -> float | None:
    """Prefactor A of A f^alpha matched to the data in log space over ``window``."""
    sel = (f >= window[0]) & (f <= window[1]) & np.isfinite(P) & (P > 0)
    if sel.sum() < 2:
        sel = (f > 0) & (f < 1) & np.isfinite(P) & (P > 0)
    if not sel.any():
        return None
    return float(np.exp(np.mean(np.log(P[sel]) - alpha * np.log(f[sel]))))


def _pf_inset(ax: Axes, f: np.ndarray, P: np.ndarray, ds: xr.Dataset | None = None,
              fit: tuple[float, ...] | None = None) -> Axes:
    """Log-log inset of P_f below f = 1 (with the f^alpha power law when fitted)."""
    ins = ax.inset_axes([0.52, 0.5, 0.45, 0.45])
    sel = (f > 0) & (f < 1)
    Pm = _positive(P)
    ins.loglog(f[sel], Pm[sel], "o", ms=2.5, color="k", mfc="none")
    if fit is not None:
        ff = np.geomspace(max(f[sel].min(), 1e-3) if sel.any() else 1e-2, 1.0, 200)
        ins.loglog(ff, _positive(ob.chicago_law(ff, *fit)), "-", color="C0", lw=1)
    alpha = _scalar(ds, "fit_powerlaw_alpha") if ds is not None else None
    if alpha is not None and sel.any():
        A = _powerlaw_amplitude(f, P, alpha)
        if A is not None:
            ff = np.geomspace(max(f[sel].min(), 1e-3), 1.0, 50)
            ins.loglog(ff, A * ff ** alpha, "--", color="C3", lw=1, label=rf"$f^{{{alpha:.2f}}}$")
            ins.legend(fontsize=7, loc="lower right", frameon=False)
    _log_ylim(ins, Pm[sel], pad=1.5)
    _tidy_log(ins, "xy")
    ins.set_xlabel("$f$", fontsize=7, labelpad=1)
    ins.tick_params(labelsize=7)
    return ins


def _tail_line(ds: xr.Dataset, f: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """A e^{-kappa f} over the tail fit's window 1.5 < f < 4, A matched to the data there (log space)."""
    kappa = _params(ds, ("fit_tail_decay",))
    if kappa is None:
        return None
    sel = (f >= 1.5) & (f <= 4.0) & np.isfinite(P) & (P > 0)
    if sel.sum() < 2:
        return None
    logA = float(np.mean(np.log(P[sel]) + kappa[0] * f[sel]))
    ff = np.linspace(1.0, f.max(), 100)
    return ff, np.exp(logA - kappa[0] * ff)


def plot_pf(ds: xr.Dataset, path: PathLike | None = None) -> Figure:
    """P_f(f), linear with the Chicago fit and a log-log inset below f = 1 (Fig. vectorPDF), and semilog.

    Left: linear axes, the Chicago fit, the log-log inset with the f^alpha power law.  Right: semilog
    (the tail, where the full solution and the MSTE differ) with the exponential tail fit.  Both
    shade +-2 sigma of the Monte Carlo error ``P_f_err`` (batch means over blocks of the solver's
    grains) where the file has it.

    Parameters
    ----------
    ds : xarray.Dataset
        Solution with ``f`` and ``P_f``; optional ``P_f_err``, ``fit_chicago_{a,b,c,d}``
        (smooth curve, Eq. chicagofit), ``fit_powerlaw_alpha`` (dashed f^alpha in the inset,
        its prefactor matched to the data over 0.2 < f < 0.9) and ``fit_tail_decay``.
    path : str or Path, optional
        Where to write the figure (its suffix gives the format).

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = new_figure((11.0, 4.5), Margins(left=0.7, ncols=2, wgap=0.85))
    ax, ax_log = fig.subplots(1, 2)
    data = _xy(ds, "P_f")
    if data is None:
        _missing(ax, "P_f")
        _missing(ax_log, "P_f")
        return _done(fig, path)
    f, P = data
    fit = _params(ds, ("fit_chicago_a", "fit_chicago_b", "fit_chicago_c", "fit_chicago_d"))
    ff = np.linspace(0.0, f.max(), 400)
    for a in (ax, ax_log):
        if a is ax_log:
            a.set_yscale("log")
        _band(a, ds, "P_f_err", f, P, "0.6", PF_BAND_LABEL if a is ax else None)
        a.plot(f, P if a is ax else _positive(P), "o", ms=2.5, color="k", mfc="none", label="transport solution")
        if fit is not None:
            fa, fb, fc, fd = fit
            a.plot(ff, ob.chicago_law(ff, *fit) if a is ax else _positive(ob.chicago_law(ff, *fit)), "-", color="C0",
                   label=rf"$a(1-be^{{-cf^2}})e^{{-df}}$: a={_fmt(fa)}, b={_fmt(fb)}, c={_fmt(fc)}, d={_fmt(fd)}"
                   if a is ax else "Chicago fit")
        a.set_xlabel(r"$f = F/\langle F\rangle$")
        a.set_ylabel(r"$P_f(f)$")
        a.set_xlim(0, f.max())
    why = _fit_failed(ds, ("fit_chicago_a",))
    if why:
        ax.plot([], [], " ", label=f"Chicago fit failed ({why.split(':')[0]}): not drawn")
    tail = _tail_line(ds, f, P)
    if tail is not None:
        kappa = _scalar(ds, "fit_tail_decay")
        ax_log.plot(*tail, "--", color="C3", lw=1.2, label=rf"$e^{{-\kappa f}}$, $\kappa$ = {_fmt(kappa)} (1.5 < f < 4)")
    ax.set_ylim(bottom=0)
    _log_ylim(ax_log, _resolved_floor(ds, P))
    ax.legend(fontsize=7, loc="lower right", bbox_to_anchor=(1.0, 0.1), frameon=False)
    ax_log.legend(fontsize=7, loc="upper right", frameon=False)
    _pf_inset(ax, f, P, ds, fit)
    _title(ax, ds, "Contact force magnitude")
    ax_log.set_title("semilog: the tail", fontsize=9, y=1.0, pad=TITLE_PAD)
    return _done(fig, path)


#: the inset of :func:`plot_px` (left, bottom, width, height in axes fraction), and the room its tick
#: and axis labels take left of and below it (axes fraction: 0.28 in of 5 in, 0.35 in of 3.65 in, rounded up)
_PX_INSET = (0.52, 0.6, 0.45, 0.37)
_PX_INSET_LABELS = (0.07, 0.11)


def plot_px(ds: xr.Dataset, path: PathLike | None = None) -> Figure:
    """Semilog P_x(f_x) with the Bessel fit and the isotropic transform of P_f (Fig. CartesianPDF).

    Curves: the data ``P_fx``; Eq. besselfit with ``fit_bessel_{a1,a2,beta}``
    (a0 = 2); Eq. integral applied to the solution's own ``P_f``
    (:func:`observables.px_from_pf_normalised`); and, when the Chicago fit is
    present, Eq. integral of that fit (the paper's smooth curve).  The inset
    (semilog) shows f_x < 1.

    Parameters
    ----------
    ds : xarray.Dataset
    path : str or Path, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = new_figure(margins=Margins())
    ax = fig.add_subplot()
    data = _xy(ds, "P_fx")
    if data is None:
        _missing(ax, "P_fx")
        return _done(fig, path)
    fx, P = data
    curves: list[tuple[np.ndarray, np.ndarray, str, str, str]] = []
    x0 = float(fx.min()) if fx.min() > 0 else 0.25 * float(np.min(_widths(fx)))
    xx = np.linspace(x0, fx.max(), 300)
    bes = _params(ds, ("fit_bessel_a1", "fit_bessel_a2", "fit_bessel_beta"))
    why = _fit_failed(ds, ("fit_bessel_a1",))
    if why:
        curves.append((xx[:0], xx[:0], " ", "C0", f"Bessel fit failed ({why.split(':')[0]}): not drawn"))
    if bes is not None:
        a1, a2, beta = bes
        curves.append((xx, ob.bessel_x_law(xx, a1, a2, beta), "-", "C0",
                       rf"$C_1\sum a_n f_x^n K_n(\beta f_x)$: $a_1$={_fmt(a1)}, $a_2$={_fmt(a2)}, "
                       rf"$\beta$={_fmt(beta)}"))
    pf = _xy(ds, "P_f")
    if pf is not None:
        f, Pf = pf
        try:
            good = np.isfinite(Pf)
            Px = ob.px_from_pf_normalised(f, np.where(good, Pf, 0.0), xx)[0]
            curves.append((xx, Px, "--", "C2", r"Eq. integral of $P_f$ (solution)"))
        except Exception:  # noqa: BLE001 - a failed transform only drops its curve
            pass
        chi = _params(ds, ("fit_chicago_a", "fit_chicago_b", "fit_chicago_c", "fit_chicago_d"))
        if chi is not None:
            try:
                top = max(8.0 * float(f.max()), 40.0)
                # uniform centres, tail kept; the transform is exact on the interpolant, whose error on 2000
                # nodes (3e-4 against 8000) a curve on a log axis cannot show: 8 ms against 47
                fg = (np.arange(2000) + 0.5) * (top / 2000)
                Px = ob.px_from_pf_normalised(fg, np.clip(ob.chicago_law(fg, *chi), 0.0, None), xx)[0]
                curves.append((xx, Px, ":", "C1", r"Eq. integral of the Chicago fit"))
            except Exception:  # noqa: BLE001
                pass
    for target, inset in ((ax, False), (ax.inset_axes(_PX_INSET), True)):
        sel = fx < 1.0 if inset else np.ones_like(fx, bool)
        target.semilogy(fx[sel], _positive(P[sel]), "o", ms=2.5, color="k", mfc="none",
                        label="transport solution")
        for x, y, ls, col, lab in curves:
            m = x < 1.0 if inset else np.ones_like(x, bool)
            target.semilogy(x[m], _positive(y[m]), ls, color=col, lw=1.2, label=lab)
        _log_ylim(target, _positive(P[sel]), pad=1.5 if inset else 3.0)
        if inset:
            _tidy_log(target, "y")
            target.set_xlim(0, 1)
            target.set_xlabel("$f_x$", fontsize=7, labelpad=1)
            target.tick_params(labelsize=7)
    ax.set_xlabel(r"$f_x = |F_x|/\langle |F_x|\rangle$")
    ax.set_ylabel(r"$P_x(f_x)$")
    # head-room: the inset sits above the curves, and they pass below its tick labels (a long tail's
    # lowest bins push the bottom down, and the curves up into the labels, with the fixed 0.35)
    lo, hi = ax.get_ylim()
    x0, y0 = (_PX_INSET[0] - _PX_INSET_LABELS[0]) * fx.max(), _PX_INSET[1] - _PX_INSET_LABELS[1]
    right = np.concatenate([_positive(y[x >= x0]) for x, y in [(fx, P), *[c[:2] for c in curves]]])
    peak = float(np.nanmax(right)) if np.isfinite(right).any() else hi
    ax.set_ylim(lo, max(hi * (hi / lo) ** 0.35, lo * (peak / lo) ** (1 / y0)))
    ax.set_xlim(0, fx.max())
    ax.legend(fontsize=7, loc="lower left", frameon=False)
    _title(ax, ds, "Cartesian force component")
    return _done(fig, path)


def plot_pw(ds: xr.Dataset, path: PathLike | None = None) -> Figure:
    """Semilog P_w(w) per axis rotation with the w^alpha e^{-beta w} fit at rotation 0 (Fig. weight).

    Rotation 0 solid, pi/6 dotted, pi/4 dashed (others dash-dot).  The fit
    ``fit_pw_A`` w^``fit_pw_alpha`` exp(-``fit_pw_beta`` w) is drawn in colour
    over the rotation-0 data.

    Parameters
    ----------
    ds : xarray.Dataset
    path : str or Path, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = new_figure(margins=Margins())
    ax = fig.add_subplot()
    rows = _pw_rows(ds)
    if not rows:
        _missing(ax, "P_w")
        return _done(fig, path)
    for phi, w, P in rows:
        ax.semilogy(w, _positive(P), _rotation_style(phi), color="k", lw=1.2,
                    label=f"rotation {_rotation_label(phi)}")
    fit = _params(ds, ("fit_pw_A", "fit_pw_alpha", "fit_pw_beta"))
    if fit is not None:
        A, alpha, beta = fit
        ww = np.linspace(0.0, rows[0][1].max(), 400)[1:]
        ax.semilogy(ww, _positive(ob.pw_law(ww, A, alpha, beta)), "-", color="C3", lw=3, alpha=0.5,
                    zorder=1,
                    label=rf"$A w^\alpha e^{{-\beta w}}$: $\alpha$={_fmt(alpha)}, $\beta$={_fmt(beta)}")
    _log_ylim(ax, *[_positive(P) for _, _, P in rows])
    ax.set_xlim(0, max(w.max() for _, w, _ in rows))
    ax.set_xlabel(r"$w = w_x/\langle w_x\rangle$")
    ax.set_ylabel(r"$P_w(w)$")
    ax.legend(fontsize=8, loc="lower left", frameon=False)
    _title(ax, ds, "Cartesian load per grain")
    return _done(fig, path)


def plot_psi(ds: xr.Dataset, path: PathLike | None = None) -> Figure:
    """Grain factor density with the Gaussian fit sqrt(c/pi) e^{-c s^2} (Fig. GrainFactor).

    Uses ``Psi_bar_density``; falls back to ``Psi_bar`` normalised to unit
    integral on its grid.  The fit uses ``fit_psi_c``.

    Parameters
    ----------
    ds : xarray.Dataset
    path : str or Path, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = new_figure(margins=Margins())
    ax = fig.add_subplot()
    data = _xy(ds, "Psi_bar_density")
    if data is None:
        raw = _xy(ds, "Psi_bar")
        if raw is not None:
            s, y = raw
            norm = float(np.nansum(y * _widths(s)))
            data = (s, y / norm) if norm > 0 else None
    if data is None:
        _missing(ax, "Psi_bar")
        return _done(fig, path)
    s, y = data
    ax.plot(s, y, "o", ms=3, color="k", mfc="none", label=r"$\overline{\Psi}_s(s)$, unit integral")
    c = _scalar(ds, "fit_psi_c")
    if c is not None and c > 0:
        ss = np.linspace(-1.0, 1.0, 401)
        ax.plot(ss, np.sqrt(c / np.pi) * np.exp(-c * ss * ss), "-", color="C0",
                label=rf"$\sqrt{{c/\pi}}\,e^{{-cs^2}}$, c = {_fmt(c)}")
    ax.set_xlim(-1, 1)
    ax.set_ylim(bottom=0)
    ax.set_xlabel("$s$")
    ax.set_ylabel(r"$\overline{\Psi}_s(s)$ (normalised)")
    ax.legend(fontsize=8, loc="upper right", frameon=False)
    _title(ax, ds, "Grain factor")
    return _done(fig, path)


def _pst_fit(ds: xr.Dataset) -> tuple[float, float, float, float] | None:
    """(A, p, q, c) of the P_st fit, or None where it is missing or failed."""
    return _params(ds, ("fit_pst_A", "fit_pst_p", "fit_pst_q", "fit_pst_c"))  # type: ignore[return-value]


def plot_pst(ds: xr.Dataset, path: PathLike | None = None) -> Figure:
    """Joint P_st(s, t) as an image and its marginals with the fitted law (Fig. StructureFactor).

    Left: P_st over (s, t/<t>), fit contours overlaid when fitted.  Right:
    the t marginal (semilog, top) and the s marginal (linear, bottom); the
    fit A cos(pi s/2) t^p e^{-q t} e^{-c s^2} (``fit_pst_{A,p,q,c}``) is
    marginalised numerically on the same grid.

    Parameters
    ----------
    ds : xarray.Dataset
    path : str or Path, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = new_figure((10.0, 4.5), Margins(left=0.7, ncols=2, wgap=1.0, nrows=2, hgap=0.6))
    arr = _pst_arrays(ds)
    if arr is None:
        _missing(fig.add_subplot(), "P_st")
        return _done(fig, path)
    s, t, P = arr
    gs = fig.add_gridspec(2, 2, width_ratios=(1.5, 1.0))
    ax_img = fig.add_subplot(gs[:, 0])
    ax_t = fig.add_subplot(gs[0, 1])
    ax_s = fig.add_subplot(gs[1, 1])
    # an image in PDF and SVG too: as vector quads, viewers anti-alias each cell edge apart and show a
    # light grid of seams between the cells (matplotlib rasterizes long colorbars for the same reason)
    mesh = ax_img.pcolormesh(s, t, P.T, shading="nearest", cmap="viridis", rasterized=True)
    fig.colorbar(mesh, ax=ax_img, label=r"$P_{st}(s,t)$")
    fit = _pst_fit(ds)
    model = None
    if fit is not None:
        model = ob.pst_law(s[:, None], t[None, :], *fit)
        if np.isfinite(model).all() and model.max() > 0:
            levels = model.max() * np.array([0.1, 0.3, 0.5, 0.7, 0.9])
            ax_img.contour(s, t, model.T, levels=levels, colors="w", linewidths=0.7, linestyles="--")
        else:
            model = None
    ax_img.set_xlabel("$s$")
    ax_img.set_ylabel(r"$t/\langle t\rangle$")
    _title(ax_img, ds, r"$P_{st}$" + (" (dashed: fit)" if model is not None else ""))

    Ps, Pt = _pst_marginals(s, t, P)
    ax_t.semilogy(t, _positive(Pt), "o", ms=2.5, color="k", mfc="none", label="solution")
    ax_s.plot(s, Ps, "o", ms=2.5, color="k", mfc="none", label="solution")
    if model is not None:
        A, p, q, c = fit  # type: ignore[misc]
        Ms, Mt = _pst_marginals(s, t, model)
        ax_t.semilogy(t, _positive(Mt), "-", color="C0",
                      label=rf"fit: $t^{{{p:.2f}}}e^{{-{q:.2f}t}}$")
        ax_s.plot(s, Ms, "-", color="C0", label=rf"fit: $\cos(\pi s/2)e^{{-{c:.2f}s^2}}$")
    _log_ylim(ax_t, _positive(Pt))
    ax_t.set_xlabel(r"$t/\langle t\rangle$")
    ax_t.set_ylabel(r"$\int P_{st}\,ds$")
    ax_s.set_xlabel("$s$")
    ax_s.set_ylabel(r"$\int P_{st}\,dt$")
    ax_s.set_ylim(bottom=0)
    for a in (ax_t, ax_s):
        a.legend(fontsize=7, frameon=False)
    return _done(fig, path)


def plot_cf(ds: xr.Dataset, path: PathLike | None = None) -> Figure:
    """Conditional force law C_F(F | s, t = 1) as a grey-scale image, white = high (Fig. FMCondS1).

    Parameters
    ----------
    ds : xarray.Dataset
        Needs ``C_F`` on (``s_c``, ``F1``).
    path : str or Path, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = new_figure((6.0, 4.8), Margins(left=0.65, right=0.72))
    ax = fig.add_subplot()
    da = _var(ds, "C_F")
    if da is None or da.ndim != 2:
        _missing(ax, "C_F")
        return _done(fig, path)
    sdim = "s_c" if "s_c" in da.dims else da.dims[0]
    fdim = "F1" if "F1" in da.dims else da.dims[1]
    da = da.transpose(sdim, fdim)
    s = np.asarray(da[sdim].values, float)
    F = np.asarray(da[fdim].values, float)
    C = np.ma.masked_invalid(np.asarray(da.values, float))
    mesh = ax.pcolormesh(s, F, C.T, shading="nearest", cmap="gray", rasterized=True)  # as in plot_pst
    fig.colorbar(mesh, ax=ax, label=r"$C_F(F\mid s, t=1)$")
    ax.set_xlabel("$s$")
    ax.set_ylabel("$F_1$")
    _title(ax, ds, r"Force on contact 1 given $s$, $t = 1$")
    return _done(fig, path)


def plot_convergence(ds: xr.Dataset, path: PathLike | None = None) -> Figure:
    """Residual, lag residual and noise floor vs iteration (log y), ESS on a twin axis.

    Parameters
    ----------
    ds : xarray.Dataset
        ``residual``, optional ``residual_lag``, ``noise_floor``, ``ess`` on
        ``iteration``.  ``wall_time`` (last value) is quoted in the title.
    path : str or Path, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    # left: room for labels 2x10^-2, 3x10^-2, ...: a history spanning fewer than two decade ticks
    # gets them at 2, 3, 4, 6 x 10^n too (matplotlib's LogFormatter), wider than the 10^n of 0.75 in
    fig = new_figure(margins=Margins(left=0.85, right=0.75))
    ax = fig.add_subplot()
    styles = (("residual", "-o", "C0", "residual"),
              ("residual_lag", "-s", "C1", "lag residual"),
              ("noise_floor", "--", "0.4", "noise floor"))
    drawn = []
    for name, ls, col, lab in styles:
        xy = _xy(ds, name)
        if xy is None:
            continue
        it, y = xy
        ax.semilogy(it, _positive(y), ls, color=col, ms=3, lw=1.2, label=lab)
        drawn.append(_positive(y))
    handles, labels = ax.get_legend_handles_labels()
    ess = _xy(ds, "ess")
    if ess is not None:
        tw = ax.twinx()
        tw.plot(ess[0], ess[1], ":^", color="C2", ms=3, lw=1, label="ESS fraction")
        tw.set_ylim(0, 1.35)  # ESS <= 1 in the lower 74 %: clear of the legend at the top right
        tw.set_yticks(np.linspace(0.0, 1.0, 6))
        tw.set_ylabel("ESS fraction", color="C2")
        tw.tick_params(axis="y", colors="C2")
        h2, l2 = tw.get_legend_handles_labels()
        handles, labels = handles + h2, labels + l2
    if not drawn and ess is None:
        _missing(ax, "convergence history")
        return _done(fig, path)
    if drawn:
        _log_ylim(ax, *drawn, pad=2.0)
    ax.set_xlabel("iteration")
    ax.set_ylabel("residual")
    ax.legend(handles, labels, fontsize=8, loc="upper right", frameon=False)
    text = "Convergence"
    wt = _xy(ds, "wall_time")
    if wt is not None and np.isfinite(wt[1]).any():
        text += f" ({np.nanmax(wt[1]):.3g} s)"
    _title(ax, ds, text)
    return _done(fig, path)


def _ptheta_target(ds: xr.Dataset, n: int) -> tuple[np.ndarray, np.ndarray, str] | None:
    """(target, its standard error, what it is) of P_theta under the file's protocol, or None if unknown."""
    protocol = str(ds.attrs.get("fabric_protocol", ""))
    tgt = _xy(ds, "P_theta_target")
    if tgt is not None and tgt[1].size == n:
        err = _xy(ds, "P_theta_target_err")
        e = err[1] if err is not None and err[1].size == n else np.zeros(n)
        what = ("paper protocol: flat (the attempted angles are tuned to it)" if protocol == "paper" else
                "exact protocol: the fabric's stable grains as drawn (independent draw)")
        return tgt[1], e, what
    if protocol == "paper":  # files written before P_theta_target: the paper protocol's target is flat
        return np.ones(n), np.zeros(n), "paper protocol: flat"
    return None


def plot_ptheta(ds: xr.Dataset, path: PathLike | None = None) -> Figure:
    """Collapsed contact-angle law of the output grains against its protocol's own target.

    The paper protocol tunes its attempted angles so that the output is flat (1); under the exact
    protocol the output is the fabric's stable grains, whose one-angle law is not flat (steric
    exclusion: on the paper's quartered fabric 0.43 at a quadrant's edge to 1.4 at its middle), and
    its target is an independent draw of that fabric (``P_theta_target``).  Top: P_theta with
    +-2 sigma error bars (``P_theta_err``) and the target with its +-2 sigma band; bottom: the
    deviation in units of the combined sigma, with chi^2/dof in the title.

    Parameters
    ----------
    ds : xarray.Dataset
        ``P_theta`` on ``theta_red``; optional ``P_theta_err``, ``P_theta_target``,
        ``P_theta_target_err``.
    path : str or Path, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = new_figure((6.0, 5.5), Margins(nrows=2, hgap=0.35))
    ax, ax_dev = fig.subplots(2, 1, sharex=True, height_ratios=(2.2, 1.0))
    data = _xy(ds, "P_theta")
    if data is None:
        _missing(ax, "P_theta")
        return _done(fig, path)
    th, y = data
    err = _xy(ds, "P_theta_err")
    e = err[1] if err is not None and err[1].size == y.size else None
    target = _ptheta_target(ds, y.size)
    text = "Output contact angles"
    if target is not None:
        t, te, what = target
        ax.fill_between(th, t - 2 * te, t + 2 * te, color="C0", alpha=0.25, lw=0)
        ax.plot(th, t, "-", color="C0", lw=1.2, label=f"target, {what}")
    ax.errorbar(th, y, yerr=None if e is None else 2 * e, fmt="o", ms=3, color="k", mfc="none", lw=0.8,
                capsize=1.5, label=r"$P_\theta$ of the output grains" + ("" if e is None else r" ($\pm 2\sigma$)"))
    if target is not None and e is not None:
        sig = np.sqrt(e ** 2 + te ** 2)
        z = (y - t) / np.where(sig > 0, sig, np.nan)
        ok = np.isfinite(z)
        ax_dev.axhspan(-2, 2, color="0.85", lw=0)
        ax_dev.axhline(0, color="C0", lw=0.8)
        ax_dev.plot(th[ok], z[ok], "o", ms=3, color="k", mfc="none")
        ax_dev.set_ylim(-max(4.0, 1.2 * np.nanmax(np.abs(z))), max(4.0, 1.2 * np.nanmax(np.abs(z))))
        chi2 = float(np.sum(z[ok] ** 2)) / max(int(ok.sum()), 1)
        ax_dev.set_title(rf"against the target: $\chi^2$/dof = {chi2:.2f} over {int(ok.sum())} bins",
                         fontsize=8, y=1.0, pad=TITLE_PAD)
    else:
        _missing(ax_dev, "the deviation (no target or error)")
        if target is None:  # on a line of its own: the title would run off the figure
            text += "\n(no target in this file for this protocol)"
    ax.set_xlim(th.min() - 0.5 * (th[1] - th[0]), th.max() + 0.5 * (th[1] - th[0]))
    ax.set_ylabel(r"$P_\theta(\theta)$ / fabric density")
    ax_dev.set_ylabel(r"(data $-$ target) / $\sigma$")
    ax_dev.set_xlabel(r"reduced contact angle $\theta$ (rad)")
    ax.legend(fontsize=7, loc="best", frameon=False)
    _title(ax, ds, text)
    return _done(fig, path)


_SOLUTION_FIGURES = (
    ("pf.png", plot_pf), ("px.png", plot_px), ("pw.png", plot_pw), ("psi.png", plot_psi),
    ("pst.png", plot_pst), ("cf.png", plot_cf), ("convergence.png", plot_convergence),
    ("ptheta.png", plot_ptheta),
)
#: the names of plot_solution's figures, in its order (its files are <name>.<fmt>)
SOLUTION_FIGURE_NAMES = tuple(Path(name).stem for name, _ in _SOLUTION_FIGURES)


def plot_solution(ds: xr.Dataset, outdir: PathLike, fmt: str = "png", dpi: float | None = None,
                  only: Sequence[str] | None = None) -> list[Path]:
    """Write every single-solution figure into ``outdir`` (created if needed).

    Parameters
    ----------
    ds : xarray.Dataset
    outdir : str or Path
    fmt : {"png", "pdf", "svg"}
    dpi : float, optional
        Default :data:`DPI`.
    only : sequence of str, optional
        Just these figures (names as below), e.g. to share a solution's figures between processes.

    Returns
    -------
    list of Path
        ``pf``, ``px``, ``pw``, ``psi``, ``pst``, ``cf``, ``convergence``,
        ``ptheta`` (``.png`` or ``fmt``) in ``outdir``, those of ``only`` if given.
    """
    _check_format(fmt, dpi)
    unknown = sorted(set(only or ()) - set(SOLUTION_FIGURE_NAMES))
    if unknown:
        raise ValueError(f"no figure {', '.join(unknown)}: the figures are {', '.join(SOLUTION_FIGURE_NAMES)}")
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, fn in _SOLUTION_FIGURES:
        if only is not None and Path(name).stem not in only:
            continue
        p = outdir / f"{Path(name).stem}.{fmt}"
        save_figure(fn(ds), p, dpi)
        paths.append(p)
    return paths
