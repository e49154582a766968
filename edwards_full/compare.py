"""Measured contact forces against solutions: ``edwards-full compare``.

The data's forces are normalised by their mean (per packing, over the contacts of the subset:
f = F/<F>, as the theory's f), histogrammed on the solution files' grid of f (200 bins of 0.04
on [0, 8]) and held against each solution's P_f by four statistics:

- ``L1``: the L1 distance of P_f, sum_i |h_i - P_i| * 0.04, plus the data's mass beyond f = 8.
  Sampling noise alone makes it positive; ``L1_noise_floor`` is the L1 the bootstrap's resampling
  makes (the mean over replicas of L1(replica, data)), and ``L1_excess = L1 - L1_noise_floor``
  is what the law's shape adds (about 0 for forces drawn from the solution's own law);
- ``KS``: the Kolmogorov-Smirnov distance to the solution's CDF (``scipy.stats.kstest``; the
  solution's density is piecewise constant on its grid, so its CDF is piecewise linear);
- ``P_small``: P_f averaged over f < 0.1 (the weak forces: the fraction below 0.1, over 0.1);
- ``tail_rate``: the exponential tail rate on fixed windows of f (:data:`TAIL_WINDOWS`: [1.5, 4]
  and [1, 3]), fitted as the maximum-likelihood rate of an exponential truncated to the window,
  the same estimator for the data and for the solution's P_f (whose window mean it takes).

Intervals are 95 % bootstrap intervals over packings, or over contacts where there is one packing:
percentiles for the data's own statistics (P_f, P_small, the tail rate), the basic (reflected)
interval for the distances L1 and KS (their replicas are biased upwards by the resampling); standard
errors are the replicas' standard deviation.  Which solution is closer is
decided per statistic on the paired replicas (the same resampled data against both): ``z_*`` is
(distance to A - distance to B) over the standard error of that difference, where the distance
is the L1 or KS itself, or |data - solution| for P_small and the tail rate.  The solutions' own
Monte Carlo error is not in the intervals (at 250 000 grains it is a few times 1e-3 in L1).
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import xarray as xr

from .contacts import Contacts, ContactsError, SUBSETS

__all__ = ["compare", "TAIL_WINDOWS", "SMALL_F", "solution_law", "SolutionLaw1D", "plot_comparison",
           "draw_from_law", "tail_rate_mle", "merge_contacts"]

#: the windows of f on which the exponential tail rate is fitted (label -> (a, b))
TAIL_WINDOWS: dict[str, tuple[float, float]] = {"1.5-4": (1.5, 4.0), "1-3": (1.0, 3.0)}
#: the weak forces: P_f averaged over f < SMALL_F
SMALL_F = 0.1
_EDGES = np.linspace(0.0, 8.0, 201)
_DF = _EDGES[1] - _EDGES[0]
_THETA_BINS = 36


@dataclass(frozen=True)
class SolutionLaw1D:
    """A solution's P_f as a piecewise-constant density on the grid's bins (normalised on [0, 8]).

    Attributes
    ----------
    density : ndarray, shape (200,)
    label : str
    """

    density: np.ndarray
    label: str

    @property
    def edges(self) -> np.ndarray:
        return _EDGES

    def cdf(self, x: np.ndarray) -> np.ndarray:
        """CDF at ``x`` (piecewise linear between the grid's edges; 1 beyond f = 8)."""
        c = np.concatenate([[0.0], np.cumsum(self.density * _DF)])
        return np.interp(x, _EDGES, c, left=0.0, right=1.0)

    def p_small(self) -> float:
        return float(self.cdf(np.array([SMALL_F]))[0] / SMALL_F)

    def window_mean(self, a: float, b: float) -> float:
        """<f - a | a <= f < b> of the piecewise-constant density."""
        lo, hi = np.clip(_EDGES[:-1], a, b), np.clip(_EDGES[1:], a, b)
        mass = self.density * (hi - lo)
        moment = self.density * ((hi - a) ** 2 - (lo - a) ** 2) / 2.0
        return float(moment.sum() / mass.sum())


def solution_law(ds: xr.Dataset, label: str | None = None) -> SolutionLaw1D:
    """The P_f of a solution file, checked to lie on the standard grid of f.

    Raises
    ------
    ContactsError
        If the file's f grid is not the 200 bins of 0.04 on [0, 8], or P_f is not a density.
    """
    label = label or ds.attrs.get("method", "solution")
    f = ds["f"].values
    if f.shape != (200,) or not np.allclose(f, 0.5 * (_EDGES[1:] + _EDGES[:-1])):
        raise ContactsError(f"solution {label}: its f grid is not the 200 bins of 0.04 on [0, 8]")
    p = np.asarray(ds["P_f"].values, dtype=float)
    if not np.all(np.isfinite(p)) or np.any(p < 0) or p.sum() <= 0:
        raise ContactsError(f"solution {label}: P_f is not a density (negative, NaN or zero)")
    return SolutionLaw1D(p / (p.sum() * _DF), label)


def draw_from_law(law: SolutionLaw1D, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` forces from the piecewise-constant P_f (inverse CDF); for tests and null distributions."""
    cdf = np.concatenate([[0.0], np.cumsum(law.density * _DF)])
    return np.interp(rng.random(n), cdf, _EDGES)


def tail_rate_mle(mean: np.ndarray | float, length: float) -> np.ndarray:
    """The rate lambda of an exponential truncated to a window of ``length`` with mean excess ``mean``.

    Solves 1/lambda - L / (e^{lambda L} - 1) = mean (decreasing in lambda, from L/2 at lambda = 0)
    by bisection on log lambda, vectorised; NaN where the mean is not in (0, L/2) (no decay).
    """
    m = np.atleast_1d(np.asarray(mean, dtype=float))
    lo, hi = np.full(m.shape, -12.0), np.full(m.shape, 6.0)

    def g(loglam):
        lam = np.exp(loglam)
        x = lam * length
        return 1.0 / lam - length / np.expm1(np.minimum(x, 700.0)) - m

    for _ in range(80):
        mid = 0.5 * (lo + hi)
        pos = g(mid) > 0
        lo, hi = np.where(pos, mid, lo), np.where(pos, hi, mid)
    out = np.exp(0.5 * (lo + hi))
    out[~((m > 0) & (m < length / 2))] = np.nan
    return out if np.ndim(mean) else out[0]


def merge_contacts(sets: Sequence[Contacts]) -> Contacts:
    """Several contact files as one, their packings renumbered (file k's packings after file k-1's)."""
    if len(sets) == 1:
        return sets[0]
    parts, offset, meta = [], 0, {}
    for c in sets:
        ids, inv = np.unique(c.packing, return_inverse=True)
        parts.append((c, inv + offset))
        offset += ids.size
    common = set.intersection(*(set(c.meta) for c in sets))
    meta = {k: np.concatenate([c.meta[k] for c in sets]) for k in common}
    cat = (lambda name: np.concatenate([getattr(c, name) for c, _ in parts]))
    return Contacts(cat("force"), cat("theta"), cat("i"), cat("j"), np.concatenate([p for _, p in parts]),
                    meta=meta, attrs=dict(sets[0].attrs), source=", ".join(c.source for c in sets))


def _features(f: np.ndarray):
    """Per-contact features whose sums give every statistic (sparse, one row a contact).

    Columns: 200 histogram bins, the overflow (f >= 8), f < SMALL_F, then per tail window its count
    and its sum of f - a.
    """
    import scipy.sparse as sp

    n = f.size
    b = np.minimum(np.floor(f / _DF).astype(np.int64), 200)  # 200: the overflow column
    rows, cols, vals = [np.arange(n)], [b], [np.ones(n)]
    small = np.flatnonzero(f < SMALL_F)
    rows.append(small); cols.append(np.full(small.size, 201)); vals.append(np.ones(small.size))
    for w, (a, bb) in enumerate(TAIL_WINDOWS.values()):
        inw = np.flatnonzero((f >= a) & (f < bb))
        rows += [inw, inw]
        cols += [np.full(inw.size, 202 + 2 * w), np.full(inw.size, 203 + 2 * w)]
        vals += [np.ones(inw.size), f[inw] - a]
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(n, 202 + 2 * len(TAIL_WINDOWS)))


def _stats_from_sums(S: np.ndarray, n: np.ndarray, laws: Sequence[SolutionLaw1D]) -> dict[str, np.ndarray]:
    """Statistics of replicas from their feature sums ``S`` (r, n_features) and sizes ``n`` (r,)."""
    hist = S[:, :200] / (n[:, None] * _DF)
    out = {"hist": hist, "P_small": S[:, 201] / n / SMALL_F}
    for w, (label, (a, b)) in enumerate(TAIL_WINDOWS.items()):
        cnt, s = S[:, 202 + 2 * w], S[:, 203 + 2 * w]
        with np.errstate(invalid="ignore", divide="ignore"):
            out[f"tail_{label}"] = tail_rate_mle(s / cnt, b - a)
    over = S[:, 200] / n
    out["L1"] = np.stack([np.abs(hist - law.density[None, :]).sum(axis=1) * _DF + over for law in laws], axis=1) \
        if laws else np.zeros((S.shape[0], 0))
    return out


def _ks_weighted(f_sorted: np.ndarray, w: np.ndarray, cdfs: Sequence[np.ndarray]) -> np.ndarray:
    """KS distances of weighted samples (rows of ``w``, the weights of ``f_sorted``) to continuous CDFs.

    Returns
    -------
    ndarray, shape (rows of w, len(cdfs))
    """
    cw = np.cumsum(w, axis=1)
    tot = cw[:, -1:]
    upper = cw / tot
    lower = (cw - w) / tot
    drawn = w > 0  # a point not drawn is no jump of the replica's ECDF
    out = np.empty((w.shape[0], len(cdfs)))
    for k, c in enumerate(cdfs):
        d = np.maximum(np.abs(upper - c[None, :]), np.abs(lower - c[None, :]))
        out[:, k] = np.where(drawn, d, 0.0).max(axis=1)
    return out


def _basic(point: np.ndarray, qs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The basic (reflected) bootstrap interval [2 x - q97.5, 2 x - q2.5] of a distance.

    A distance's replicas lie above it (resampling adds noise to the noise the data already has), so
    their percentiles would bracket a biased value; reflected, the interval reaches down to 0 for data
    drawn from the law itself."""
    return 2 * point - qs[1], 2 * point - qs[0]


def compare(contacts: Contacts | Sequence[Contacts], solutions: Mapping[str, xr.Dataset], *, subset: str = "all",
            n_boot: int = 1000, seed: int = 0, sources: Mapping[str, str] | None = None) -> xr.Dataset:
    """Hold measured contact forces against solutions.

    Parameters
    ----------
    contacts : Contacts or sequence of Contacts
        The data (several files are merged; their packings stay apart for the bootstrap).
    solutions : mapping of label -> solution Dataset
    subset : {"all", "z4", "z4-pairs"}
    n_boot : int
        Bootstrap replicas.
    seed : int
        Seed of the bootstrap (one numpy Generator).
    sources : mapping of label -> path, optional
        Written as the solutions' sources.

    Returns
    -------
    xarray.Dataset
        The comparison file (names in docs/FORMAT.md, "The comparison file").
    """
    from scipy import stats as sps

    from . import provenance
    from .schema import variable

    if subset not in SUBSETS:
        raise ContactsError(f"unknown subset {subset!r}; choose {', '.join(SUBSETS)}")
    if n_boot < 20:
        raise ContactsError(f"n_boot must be >= 20 for a 95 % interval, got {n_boot}")
    data = merge_contacts(list(contacts)) if not isinstance(contacts, Contacts) else contacts
    labels = list(solutions)
    laws = [solution_law(solutions[k], k) for k in labels]
    f, theta, packing = data.normalised(subset)
    ids, unit = np.unique(packing, return_inverse=True)
    by_packing = ids.size >= 2
    if not by_packing:
        unit = np.arange(f.size)
    n_units = int(unit.max()) + 1
    rng = np.random.default_rng(seed)

    # the point estimates
    F = _features(f)
    S0 = np.asarray(F.sum(axis=0))
    point = _stats_from_sums(S0, np.array([float(f.size)]), laws)
    order = np.argsort(f)
    fs = f[order]
    cdfs = [law.cdf(fs) for law in laws]
    ks = np.array([sps.kstest(f, law.cdf).statistic for law in laws])

    # the replicas: unit weights (packings, or contacts), sums of features by a sparse product
    import scipy.sparse as sp

    U = sp.csr_matrix((np.ones(f.size), (unit, np.arange(f.size))), shape=(n_units, f.size)) @ F
    reps = {k: [] for k in point}
    ks_rep = []
    chunk = max(1, min(n_boot, int(4e6 // max(f.size, 1))))
    unit_sorted = unit[order]
    done = 0
    while done < n_boot:
        b = min(chunk, n_boot - done)
        W = rng.multinomial(n_units, np.full(n_units, 1.0 / n_units), size=b).astype(float)
        S = np.asarray((sp.csr_matrix(W) @ U).todense())
        n = W @ np.bincount(unit, minlength=n_units).astype(float)
        st = _stats_from_sums(S, n, laws)
        for k in st:
            reps[k].append(st[k])
        w = W[:, unit_sorted]
        ks_rep.append(_ks_weighted(fs, w, cdfs) if laws else np.zeros((b, 0)))
        done += b
    reps = {k: np.concatenate(v) for k, v in reps.items()}
    ks_rep = np.concatenate(ks_rep)
    floor = np.abs(reps["hist"] - point["hist"]).sum(axis=1) * _DF  # L1 that resampling alone makes
    L1_floor = float(floor.mean())

    q = (lambda a, axis=0: np.nanpercentile(a, [2.5, 97.5], axis=axis))
    P_lo, P_hi = q(reps["hist"])
    v = {}
    fgrid = 0.5 * (_EDGES[1:] + _EDGES[:-1])
    coords = {"f": variable("f", fgrid), "solution": variable("solution", np.array(labels, dtype=object)),
              "tail_window": variable("tail_window", np.array(list(TAIL_WINDOWS), dtype=object))}
    v["P_f_data"] = variable("P_f_data", point["hist"][0])
    v["P_f_data_lo"] = variable("P_f_data_lo", P_lo)
    v["P_f_data_hi"] = variable("P_f_data_hi", P_hi)
    v["P_f_solution"] = variable("P_f_solution", np.stack([law.density for law in laws]) if laws
                                 else np.zeros((0, 200)))
    L1 = point["L1"][0]
    L1_sd = reps["L1"].std(axis=0, ddof=1)
    v["L1"] = variable("L1", L1)
    lo, hi = _basic(L1, q(reps["L1"]))
    v["L1_lo"], v["L1_hi"] = variable("L1_lo", lo), variable("L1_hi", hi)
    v["L1_se"] = variable("L1_se", L1_sd)
    v["L1_noise_floor"] = variable("L1_noise_floor", L1_floor)
    v["L1_excess"] = variable("L1_excess", L1 - L1_floor)
    v["KS"] = variable("KS", ks)
    # the exact KS is the point; the replicas' binned-free weighted KS gives its spread
    ks_self = _ks_weighted(fs, np.ones((1, fs.size)), cdfs)[0] if laws else np.zeros(0)
    lo, hi = _basic(ks, q(ks_rep) + (ks - ks_self)[None, :])
    v["KS_lo"], v["KS_hi"] = variable("KS_lo", lo), variable("KS_hi", hi)
    v["KS_se"] = variable("KS_se", ks_rep.std(axis=0, ddof=1))
    ps = point["P_small"][0]
    v["P_small_data"] = variable("P_small_data", ps)
    lo, hi = q(reps["P_small"])
    v["P_small_data_lo"], v["P_small_data_hi"] = variable("P_small_data_lo", lo), variable("P_small_data_hi", hi)
    v["P_small_data_se"] = variable("P_small_data_se", reps["P_small"].std(ddof=1))
    v["P_small_solution"] = variable("P_small_solution", np.array([law.p_small() for law in laws]))
    tails = np.array([point[f"tail_{w}"][0] for w in TAIL_WINDOWS])
    tails_rep = np.stack([reps[f"tail_{w}"] for w in TAIL_WINDOWS], axis=1)
    v["tail_rate_data"] = variable("tail_rate_data", tails)
    lo, hi = q(tails_rep)
    v["tail_rate_data_lo"], v["tail_rate_data_hi"] = variable("tail_rate_data_lo", lo), variable("tail_rate_data_hi", hi)
    v["tail_rate_data_se"] = variable("tail_rate_data_se", np.nanstd(tails_rep, axis=0, ddof=1))
    sol_tails = np.array([[tail_rate_mle(law.window_mean(a, b), b - a) for (a, b) in TAIL_WINDOWS.values()]
                          for law in laws]).reshape(len(laws), len(TAIL_WINDOWS))
    v["tail_rate_solution"] = variable("tail_rate_solution", sol_tails)

    # paired: which solution is closer, in standard errors of the difference of distances
    dist = {"L1": (L1, reps["L1"]), "KS": (ks, ks_rep),
            "P_small": (np.abs(ps - v["P_small_solution"].values),
                        np.abs(reps["P_small"][:, None] - v["P_small_solution"].values[None, :])),
            "tail": (np.abs(tails[0] - sol_tails[:, 0]), np.abs(tails_rep[:, 0][:, None] - sol_tails[None, :, 0]))}
    for name, (d0, dr) in dist.items():
        z = np.zeros((len(labels), len(labels)))
        for a in range(len(labels)):
            for b in range(len(labels)):
                if a != b:
                    se = np.nanstd(dr[:, a] - dr[:, b], ddof=1)
                    z[a, b] = (d0[a] - d0[b]) / se if se > 0 else np.nan
        v[f"z_{name}"] = variable(f"z_{name}", z)
    coords["solution2"] = variable("solution2", np.array(labels, dtype=object))
    if np.isfinite(theta).all():
        edges = np.linspace(0, 2 * np.pi, _THETA_BINS + 1)
        h, _ = np.histogram(theta, edges, density=True)
        coords["theta_bin"] = variable("theta_bin", 0.5 * (edges[1:] + edges[:-1]))
        v["P_theta_data"] = variable("P_theta_data", h * 2 * np.pi)
        m = np.mean(np.exp(2j * theta))
        eps, phi = float(2 * abs(m)), float(0.5 * np.angle(m))
    else:
        eps = phi = float("nan")
    made = provenance.made_by(provenance.api_call("compare", f"<{data.n_packings} packings>", f"<{len(labels)} solutions>",
                                                  subset=subset,
                                                  n_boot=n_boot, seed=seed))
    attrs = {"Conventions": "CF-1.8", "title": f"edwards_full comparison of measured forces ({subset})",
             **provenance.attrs(made, compiled=False), "subset": subset, "n_contacts": int(f.size),
             "n_packings": int(ids.size), "bootstrap": "packings" if by_packing else "contacts",
             "n_boot": int(n_boot), "seed": int(seed), "data_sources": data.source,
             "solution_sources": ", ".join(f"{k}={(sources or {}).get(k, '')}" for k in labels),
             "solution_scenes": "; ".join(f"{k}: {solutions[k].attrs.get('scene', '')}" for k in labels),
             "tail_windows": ", ".join(f"[{a}, {b}]" for a, b in TAIL_WINDOWS.values()),
             "epsilon_data": eps, "phi_data": phi, "normalisation": "f = F/<F> per packing over the subset's contacts",
             "interval": "bootstrap percentiles 2.5-97.5 % over " + ("packings" if by_packing else "contacts")}
    return xr.Dataset(v, coords=coords, attrs=attrs)


def closest(ds: xr.Dataset, stat: str = "L1") -> tuple[str, float]:
    """The solution closest to the data by ``stat`` (L1, KS, P_small, tail) and its margin in standard
    errors over the runner-up (inf with one solution)."""
    z = ds[f"z_{stat}"].values
    labels = list(ds["solution"].values)
    if stat in ("L1", "KS"):
        d = ds[stat].values
    elif stat == "P_small":
        d = np.abs(ds["P_small_data"].values - ds["P_small_solution"].values)
    else:
        d = np.abs(ds["tail_rate_data"].values[0] - ds["tail_rate_solution"].values[:, 0])
    best = int(np.nanargmin(d))
    if len(labels) == 1:
        return labels[best], math.inf
    others = [k for k in range(len(labels)) if k != best]
    return labels[best], float(np.nanmin(-z[best, others]))


def plot_comparison(ds: xr.Dataset, outdir: str | os.PathLike) -> list[Path]:
    """P_f linear and semilog (the data's band, every solution's curve) and the data's P(theta).

    Returns the paths written.
    """
    from .plots import new_figure, save_figure

    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    f = ds["f"].values
    paths = []
    for scale in ("linear", "log"):
        fig = new_figure()
        ax = fig.add_subplot()
        ax.fill_between(f, ds["P_f_data_lo"].values, ds["P_f_data_hi"].values, color="0.75", step="mid",
                        label=f"data 95 % band ({ds.attrs['n_packings']} packings)")
        ax.step(f, ds["P_f_data"].values, where="mid", color="k", lw=0.8, label="data")
        for k, lab in enumerate(ds["solution"].values):
            ax.plot(f, ds["P_f_solution"].values[k], lw=1.2, label=str(lab))
        ax.set_xlabel("f = F/<F>")
        ax.set_ylabel("P_f")
        ax.set_title(f"P_f, subset {ds.attrs['subset']}")
        if scale == "log":
            ax.set_yscale("log")
            ax.set_ylim(1e-4, 3)
            ax.set_xlim(0, 6)
        else:
            ax.set_xlim(0, 4)
        ax.legend(fontsize=7)
        p = out / f"P_f_{scale}.png"
        save_figure(fig, p)
        paths.append(p)
    if "P_theta_data" in ds:
        fig = new_figure()
        ax = fig.add_subplot()
        th = ds["theta_bin"].values
        ax.step(th, ds["P_theta_data"].values, where="mid", color="k", label="data")
        eps, phi = ds.attrs["epsilon_data"], ds.attrs["phi_data"]
        x = np.linspace(0, 2 * np.pi, 400)
        ax.plot(x, 1 + eps * np.cos(2 * (x - phi)), label=f"1 + {eps:.3f} cos 2(theta - {phi:.2f})")
        ax.set_xlabel("contact angle theta (rad)")
        ax.set_ylabel("P(theta) * 2 pi")
        ax.legend(fontsize=7)
        p = out / "P_theta.png"
        save_figure(fig, p)
        paths.append(p)
    return paths
