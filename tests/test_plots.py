"""Tests of edwards_full.plots on a synthetic solution Dataset built from the paper's analytic laws.

Checks that every figure function returns a Figure, writes a non-trivial PNG
(> 5 kB), survives missing / NaN fits and missing optional variables, and that
the overlay of two solutions writes its four files.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
import xarray as xr
from matplotlib.figure import Figure

from edwards_full import observables as ob
from edwards_full import plots

PAPER_CHICAGO = (3.28, 0.85, 1.56, 1.56)
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
MIN_BYTES = 5_000

FIT_NAMES = [
    "fit_chicago_a", "fit_chicago_b", "fit_chicago_c", "fit_chicago_d",
    "fit_chicago_a_err", "fit_chicago_b_err", "fit_chicago_c_err", "fit_chicago_d_err",
    "fit_tail_decay", "fit_powerlaw_alpha", "fit_bessel_a1", "fit_bessel_a2", "fit_bessel_beta",
    "fit_pw_alpha", "fit_pw_beta", "fit_pw_A", "fit_pst_A", "fit_pst_p", "fit_pst_q", "fit_pst_c",
    "fit_psi_c",
]

SINGLE = [plots.plot_pf, plots.plot_px, plots.plot_pw, plots.plot_psi, plots.plot_pst,
          plots.plot_cf, plots.plot_convergence, plots.plot_ptheta]


def _centres(lo: float, hi: float, n: int) -> np.ndarray:
    dx = (hi - lo) / n
    return lo + (np.arange(n) + 0.5) * dx


def synthetic_solution(method: str = "full", seed: int = 1, noise: float = 0.03) -> xr.Dataset:
    """A solution Dataset with every docs/FORMAT.md / plots name, from analytic laws plus mild noise."""
    rng = np.random.default_rng(seed)
    bump = lambda y: y * (1.0 + noise * rng.standard_normal(y.shape))  # noqa: E731

    f = _centres(0.0, 6.0, 120)
    a, b, c, d = PAPER_CHICAGO
    P_f = bump(ob.chicago_law(f, a, b, c, d))
    P_f /= P_f.sum() * (f[1] - f[0])

    fx = _centres(0.0, 6.0, 120)
    P_fx = bump(ob.bessel_x_law(fx, -2.0, 11.0, 0.5 * np.pi))

    rotation = np.array([0.0, np.pi / 6, np.pi / 4])
    w = _centres(0.0, 4.0, 80)
    gamma4 = ob.pw_law(w, 4.0 ** 4 / math.gamma(4), 3.0, 4.0)           # alpha 3, beta 4, mean 1
    expo = np.exp(-w)                                                    # finite at w = 0
    P_w = np.stack([bump((1 - m) * gamma4 + m * expo) for m in (0.0, 0.1, 0.2)])

    s = np.linspace(-1.0, 1.0, 101)
    psi = np.exp(-7.9 * s * s) * (1.0 + 0.02 * rng.standard_normal(s.size))
    psi_density = psi / (psi.sum() * (s[1] - s[0]))

    s_st = _centres(-1.0, 1.0, 40)
    t = _centres(0.0, 5.0, 50)
    P_st = ob.pst_law(s_st[:, None], t[None, :], 1.0, 4.0, 5.0, 7.9)
    P_st = bump(P_st / (P_st.sum() * (s_st[1] - s_st[0]) * (t[1] - t[0])))

    s_c = _centres(-1.0, 1.0, 30)
    F1 = _centres(0.0, 3.0, 40)
    mean_F1 = 0.5 + 0.3 * s_c[:, None]
    C_F = F1[None, :] / mean_F1 ** 2 * np.exp(-F1[None, :] / mean_F1)

    theta_red = _centres(0.0, 0.5 * np.pi, 36)
    P_theta = 1.0 + 0.01 * np.cos(4 * theta_red) + 0.003 * rng.standard_normal(theta_red.size)
    P_theta /= P_theta.mean()

    it = np.arange(1, 31)
    residual = 0.5 * 0.7 ** it + 1e-3 * rng.random(it.size)
    ds = xr.Dataset(
        {
            "P_f": ("f", P_f), "P_fx": ("fx", P_fx), "P_w": (("rotation", "w"), P_w),
            "Psi_bar": ("s", 0.6 * psi), "Psi_bar_density": ("s", psi_density),
            "P_st": (("s_st", "t"), P_st), "C_F": (("s_c", "F1"), C_F),
            "P_theta": ("theta_red", P_theta),
            "residual": ("iteration", residual),
            "residual_lag": ("iteration", 1.5 * residual),
            "noise_floor": ("iteration", np.full(it.size, 2e-3)),
            "ess": ("iteration", np.clip(0.9 - 0.01 * it, 0, 1)),
            "wall_time": ("iteration", np.cumsum(np.full(it.size, 0.8))),
        },
        coords={"f": f, "fx": fx, "rotation": rotation, "w": w, "s": s, "s_st": s_st, "t": t,
                "s_c": s_c, "F1": F1, "theta_red": theta_red, "iteration": it},
        attrs={"method": method, "fabric_protocol": "exact", "n_grains": 5500, "seed": seed,
               "converged": 1},
    )
    fits = {
        "fit_chicago_a": a, "fit_chicago_b": b, "fit_chicago_c": c, "fit_chicago_d": d,
        "fit_tail_decay": 1.56, "fit_powerlaw_alpha": 0.6,
        "fit_bessel_a1": -2.0, "fit_bessel_a2": 11.0, "fit_bessel_beta": 0.5 * np.pi,
        "fit_pw_alpha": 3.0, "fit_pw_beta": 4.0, "fit_pw_A": 4.0 ** 4 / math.gamma(4),
        "fit_pst_A": float(P_st.max() / ob.pst_law(0.0, 0.8, 1.0, 4.0, 5.0, 7.9)),
        "fit_pst_p": 4.0, "fit_pst_q": 5.0, "fit_pst_c": 7.9, "fit_psi_c": 7.9,
    }
    for k, v in fits.items():
        ds[k] = float(v)
        if k.startswith("fit_chicago_"):
            ds[k + "_err"] = 0.01
    return ds


@pytest.fixture(scope="module")
def solution() -> xr.Dataset:
    return synthetic_solution()


def _assert_png(path) -> None:
    assert path.exists(), path
    assert path.stat().st_size > MIN_BYTES, (path, path.stat().st_size)
    assert path.read_bytes()[:8] == PNG_MAGIC


def test_synthetic_has_all_names(solution):
    for name in ["P_f", "P_fx", "P_w", "Psi_bar", "Psi_bar_density", "P_st", "C_F", "P_theta",
                 "residual", "residual_lag", "noise_floor", "ess", "wall_time", *FIT_NAMES]:
        assert name in solution.variables, name
    assert solution.sizes["s"] == 101 and solution.sizes["s_st"] == 40
    np.testing.assert_allclose(solution["rotation"].values, [0, np.pi / 6, np.pi / 4])


@pytest.mark.parametrize("fn", SINGLE, ids=lambda fn: fn.__name__)
def test_single_figure_writes_png(solution, tmp_path, fn):
    out = tmp_path / f"{fn.__name__}.png"
    fig = fn(solution, out)
    assert isinstance(fig, Figure)
    _assert_png(out)


def test_no_path_returns_figure_without_writing(solution, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    fig = plots.plot_pf(solution)
    assert isinstance(fig, Figure)
    assert len(fig.axes[0].child_axes) == 1         # the log-log inset
    assert list(tmp_path.iterdir()) == []


def test_pf_curves_and_log_inset(solution):
    fig = plots.plot_pf(solution)
    main = fig.axes[0]
    inset = main.child_axes[0]
    assert inset.get_xscale() == "log" and inset.get_yscale() == "log"
    assert len(main.lines) >= 2                     # data and Chicago fit
    assert len(inset.lines) >= 3                    # data, Chicago fit, dashed power law
    assert any(ln.get_linestyle() == "--" for ln in inset.lines)


def test_px_and_pw_are_semilog(solution):
    ax = plots.plot_px(solution).axes[0]
    assert ax.get_yscale() == "log"
    assert len(ax.lines) >= 4                       # data, Bessel, transform of P_f, of the fit
    ax = plots.plot_pw(solution).axes[0]
    assert ax.get_yscale() == "log"
    assert [ln.get_linestyle() for ln in ax.lines[:3]] == ["-", ":", "--"]
    assert len(ax.lines) == 4                       # three rotations and the fit


def test_plot_solution_writes_all(solution, tmp_path):
    out = tmp_path / "figs" / "sub"
    paths = plots.plot_solution(solution, out)
    names = ["pf.png", "px.png", "pw.png", "psi.png", "pst.png", "cf.png", "convergence.png",
             "ptheta.png"]
    assert [p.name for p in paths] == names
    for p in paths:
        assert p.parent == out
        _assert_png(p)


@pytest.mark.parametrize("mode", ["missing", "nan"])
def test_fits_missing_or_nan(solution, tmp_path, mode):
    if mode == "missing":
        ds = solution.drop_vars([n for n in FIT_NAMES if n in solution.variables])
    else:
        ds = solution.copy()
        for n in FIT_NAMES:
            ds[n] = np.nan
    for fn in (plots.plot_pf, plots.plot_px, plots.plot_pw, plots.plot_psi, plots.plot_pst):
        out = tmp_path / f"{mode}_{fn.__name__}.png"
        fn(ds, out)
        _assert_png(out)
    assert len(plots.plot_pw(ds).axes[0].lines) == 3  # the fit curve is skipped


def test_missing_optional_variables(solution, tmp_path):
    ds = solution.drop_vars(["Psi_bar_density", "residual_lag", "noise_floor", "ess", "C_F",
                             "P_theta", "P_f"])
    ds.attrs = {}
    paths = plots.plot_solution(ds, tmp_path)
    assert len(paths) == 8
    for p in paths:
        assert p.exists() and p.stat().st_size > 1_000
    # Psi falls back to Psi_bar, normalised to unit integral
    line = plots.plot_psi(ds).axes[0].lines[0]
    y = line.get_ydata()
    assert abs(np.sum(y) * (ds["s"].values[1] - ds["s"].values[0]) - 1.0) < 1e-9


def test_overlay_two_solutions(solution, tmp_path):
    other = synthetic_solution("msa-1", seed=2)
    paths = plots.plot_overlay({"full": solution, "msa-1": other}, tmp_path / "ov")
    assert [p.name for p in paths] == ["overlay_pf.png", "overlay_px.png", "overlay_pw.png",
                                       "overlay_pst.png"]
    for p in paths:
        _assert_png(p)


def test_overlay_tolerates_a_partial_solution(solution, tmp_path):
    partial = solution.drop_vars(["P_st", "P_w"])
    paths = plots.plot_overlay({"full": solution, "partial": partial}, tmp_path)
    for p in paths:
        _assert_png(p)


# ----------------------------------------------------------------------------
# formats, error bands, targets, failed fits (issue 14)
# ----------------------------------------------------------------------------

@pytest.mark.parametrize("fmt,magic", [("pdf", b"%PDF"), ("svg", b"<?xml")])
def test_plot_solution_writes_other_formats(solution, tmp_path, fmt, magic):
    paths = plots.plot_solution(solution, tmp_path, fmt=fmt, dpi=60)
    assert [p.suffix for p in paths] == [f".{fmt}"] * 8
    assert all(p.read_bytes().startswith(magic) for p in paths)
    # the P_st and C_F images are raster images beside their colorbar's (matplotlib rasterizes those
    # itself): drawn as vector cells, viewers show a grid of seams between them; no other figure has one
    image = b"/Subtype /Image" if fmt == "pdf" else b"<image "
    assert {p.stem: p.read_bytes().count(image) for p in paths} == {
        "pf": 0, "px": 0, "pw": 0, "psi": 0, "pst": 2, "cf": 2, "convergence": 0, "ptheta": 0}
    if fmt == "pdf":  # fonts embedded as TrueType (Type 42): matplotlib's default Type 3 fails journals' checks
        assert all(b"/Type3" not in p.read_bytes() and b"/FontFile2" in p.read_bytes() for p in paths)
    with pytest.raises(ValueError, match="format"):
        plots.plot_solution(solution, tmp_path, fmt="jpg")


def test_plot_solution_draws_only_the_figures_named(solution, tmp_path):
    paths = plots.plot_solution(solution, tmp_path, dpi=40, only=("psi", "cf"))
    assert [p.name for p in paths] == ["psi.png", "cf.png"] and sorted(q.name for q in tmp_path.iterdir()) == [
        "cf.png", "psi.png"]
    assert plots.SOLUTION_FIGURE_NAMES[:2] == ("pf", "px") and len(plots.SOLUTION_FIGURE_NAMES) == 8
    with pytest.raises(ValueError, match="no figure pdf"):
        plots.plot_solution(solution, tmp_path, only=("pdf",))


def test_dpi_sets_the_raster_size(solution, tmp_path):
    from matplotlib.image import imread

    plots.save_figure(plots.plot_pw(solution), tmp_path / "a.png", dpi=50)
    plots.save_figure(plots.plot_pw(solution), tmp_path / "b.png", dpi=100)
    (ha, wa), (hb, wb) = imread(tmp_path / "a.png").shape[:2], imread(tmp_path / "b.png").shape[:2]
    assert abs(hb / ha - 2.0) < 0.05 and abs(wb / wa - 2.0) < 0.05


def test_pf_has_a_semilog_panel_and_the_error_band(solution):
    ds = solution.copy()
    ds["P_f_err"] = ("f", 0.05 * ds.P_f.values)
    ax, ax_log = plots.plot_pf(ds).axes[:2]
    assert ax.get_yscale() == "linear" and ax_log.get_yscale() == "log"
    for a in (ax, ax_log):  # the band: a filled +-2 sigma region around the data
        (band,) = [c for c in a.collections if c.get_paths() and len(c.get_paths()[0].vertices) > 10]
        top = band.get_paths()[0].vertices[:, 1].max()
        assert top == pytest.approx(np.nanmax(ds.P_f.values * 1.1), rel=1e-6)
    ov = plots._overlay_pf({"a": ds, "b": solution}, plots._styles(["a", "b"]))
    assert ov.axes[1].get_yscale() == "log"


def test_ptheta_is_held_against_its_protocols_target(solution):
    ds = solution.copy()
    n = ds.sizes["theta_red"]
    target = np.linspace(0.4, 1.4, n)
    ds["P_theta"] = ("theta_red", target + 0.01)
    ds["P_theta_err"] = ("theta_red", np.full(n, 0.01))
    ds["P_theta_target"] = ("theta_red", target)
    ds["P_theta_target_err"] = ("theta_red", np.zeros(n))
    ds.attrs["fabric_protocol"] = "exact"
    fig = plots.plot_ptheta(ds)
    line = [ln for ln in fig.axes[0].lines if ln.get_label().startswith("target")][0]
    np.testing.assert_allclose(line.get_ydata(), target)  # not the flat line of the paper protocol
    assert "chi^2" in fig.axes[1].get_title().replace("$\\chi^2$", "chi^2")
    assert "= 1.00 over" in fig.axes[1].get_title()  # deviations of exactly 1 sigma


def test_a_failed_fit_is_not_drawn(solution):
    ds = solution.copy()
    for n in ("fit_bessel_a1", "fit_bessel_a2", "fit_bessel_beta"):
        ds[n].attrs.update(ok=0, quality="failed", message="degenerate: a1 and a2 correlated")
    labels = [ln.get_label() for ln in plots.plot_px(ds).axes[0].lines]
    assert not any(lab.startswith("$C_1") for lab in labels)
    assert any("Bessel fit failed (degenerate)" in lab for lab in labels)


# ----------------------------------------------------------------------------
# layout: fixed margins must leave every label on the figure and apart (issue 16)
# ----------------------------------------------------------------------------

def _drawn_texts(fig, monkeypatch) -> list:
    """(Text, window extent) of every non-empty Text the draw of ``fig`` at plots.DPI renders."""
    import matplotlib.text as mtext

    boxes = []
    draw = mtext.Text.draw

    def recording(self, renderer):
        draw(self, renderer)
        if self.get_visible() and self.get_text().strip():
            boxes.append((self, self.get_window_extent(renderer)))

    with monkeypatch.context() as m:
        m.setattr(mtext.Text, "draw", recording)
        fig.set_dpi(plots.DPI)
        fig.canvas.draw()
    return boxes


def _layout_problems(fig, monkeypatch) -> list[str]:
    boxes = [(t.get_text(), b) for t, b in _drawn_texts(fig, monkeypatch)]
    w, h = fig.canvas.get_width_height()
    out = [f"off the figure: {t!r}" for t, b in boxes
           if b.x0 < -0.5 or b.y0 < -0.5 or b.x1 > w + 0.5 or b.y1 > h + 0.5]
    for i, (ta, a) in enumerate(boxes):  # at least 1 px apart: touching tick labels read as one
        for tb, b in boxes[i + 1:]:
            if min(a.x1, b.x1) - max(a.x0, b.x0) > -1 and min(a.y1, b.y1) - max(a.y0, b.y0) > -1:
                out.append(f"overlap: {ta!r} / {tb!r}")
    return out


def _short_history(ds):
    """``ds`` with a convergence history of one decade tick in view (an MSTE solve of a few iterations):
    matplotlib labels its residual axis at 2, 3, 4, 6 x 10^n too, the widest tick labels of any figure."""
    it = np.arange(1, 9)
    residual = 0.15 * 0.8 ** it
    return ds.drop_dims("iteration").assign(
        residual=("iteration", residual), residual_lag=("iteration", 1.3 * residual),
        noise_floor=("iteration", np.full(it.size, 0.04)), ess=("iteration", np.ones(it.size)),
        wall_time=("iteration", 0.01 * it)).assign_coords(iteration=it)


def test_no_label_is_clipped_or_overlaps(solution, monkeypatch):
    """Every figure, of a complete and of a partial solution (missing-data notes, no target), of
    one with the longest titles (a non-converged msa-2 of a million grains) and the convergence
    figure of a short history (the widest log tick labels): each title, axis and tick label and
    legend entry lies on the figure and clear of every other.  The check fails for the fixed margins
    made 0.1 in narrower (tick labels run off the edge), and for the convergence figure's left
    margin of before (0.75 in: the short history's axis label runs off)."""
    partial = solution.drop_vars(["P_theta_target", "P_theta_target_err", "C_F", "residual_lag", "ess"],
                                 errors="ignore")
    long = solution.copy()  # the longest titles: the bracket goes on a second line
    long.attrs.update(method="msa-2", fabric_protocol="paper", n_grains=1_000_000, converged=0)
    other = synthetic_solution("msa-1", seed=2)
    figures = [(f"{lab} {fn.__name__}", fn(ds)) for lab, ds in (("full", solution), ("partial", partial),
                                                                ("long", long)) for fn in SINGLE]
    figures.append(("short plot_convergence", plots.plot_convergence(_short_history(solution))))
    sty = plots._styles(["full", "msa-1"])
    figures += [(fn.__name__, fn({"full": solution, "msa-1": other}, sty))
                for fn in (plots._overlay_pf, plots._overlay_px, plots._overlay_pw, plots._overlay_pst)]
    problems = [f"{name}: {p}" for name, fig in figures for p in _layout_problems(fig, monkeypatch)]
    assert not problems, problems


def test_convergence_legend_clears_the_ess_line(solution):
    """The legend (top right, on the residual axes, under the ESS twin) lies above the highest ESS
    point, ESS = 1 included: the line ran through the legend's entries with the twin axis up to 1.05."""
    for ds in (solution, _short_history(solution)):
        fig = plots.plot_convergence(ds)
        fig.set_dpi(plots.DPI)
        fig.canvas.draw()
        ax, tw = fig.axes
        legend = ax.get_legend().get_window_extent(fig.canvas.get_renderer())
        line = tw.lines[0]
        top = line.get_transform().transform(line.get_xydata())[:, 1].max()
        assert top + line.get_markersize() * plots.DPI / 72 < legend.y0, (top, legend.y0)


def test_curves_pass_clear_of_every_label(monkeypatch):
    """No point of a curve, within its axes, lies on a drawn text (tick or axis label, legend entry,
    inset label) of any figure of the reference msa-1.nc or of its overlay with full.nc: their long
    P_x tails (bins down to 4e-7) put the P_x curves through the inset's "0.0" with the fixed
    head-room of before (full.nc's too, the same defect: left out, each figure costs ~0.4 s), and
    the P_f overlay's tails ran through its legend at the lower left.  The layout check above
    compares text with text only, on a synthetic solution without such tails."""
    from pathlib import Path

    ref = Path(__file__).parent / "reference"
    sets = {name: xr.load_dataset(ref / f"{name}.nc") for name in ("full", "msa-1")}
    sty = plots._styles(sets)
    figures = [(f"msa-1 {fn.__name__}", fn(sets["msa-1"])) for fn in SINGLE]
    figures += [(fn.__name__, fn(sets, sty))
                for fn in (plots._overlay_pf, plots._overlay_px, plots._overlay_pw, plots._overlay_pst)]
    hits = []
    for name, fig in figures:
        drawn = _drawn_texts(fig, monkeypatch)
        for ax in [a for top in fig.axes for a in (top, *top.child_axes)]:
            box = ax.bbox
            for line in ax.lines:
                xy = line.get_transform().transform(line.get_xydata())
                xy = xy[np.isfinite(xy).all(1) & (xy[:, 0] >= box.x0) & (xy[:, 0] <= box.x1)
                        & (xy[:, 1] >= box.y0) & (xy[:, 1] <= box.y1)]  # drawn: clipped to its axes
                hits += [f"{name}: {line.get_label()[:30]!r} on {t.get_text()[:30]!r}" for t, b in drawn
                         if ((xy[:, 0] >= b.x0) & (xy[:, 0] <= b.x1) & (xy[:, 1] >= b.y0) & (xy[:, 1] <= b.y1)).any()]
    assert not hits, hits
