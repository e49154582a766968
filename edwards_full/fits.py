"""The paper's fits and model laws, each fit returning a dict and never raising on bad data.

Laws: :func:`chicago_law` (Eq. chicagofit), :func:`bessel_x_law` (Eq. besselfit, normalised),
:func:`pw_law`, :func:`pst_law`.  Fits: :func:`fit_chicago`, :func:`fit_tail`,
:func:`fit_powerlaw_low`, :func:`fit_bessel_x`, :func:`fit_pw`, :func:`fit_pst`,
:func:`fit_psi_gaussian`; each returns the values, their standard errors, the covariance, ``ok``,
``message`` and a ``method`` string (how it was fitted: compare like with like).

Every fit also says how good it is: ``chi2_dof`` (chi^2 per degree of freedom against the stated
sigmas; NaN for the unweighted fits, whose errors come from the residual scatter) and ``quality``:

- ``good``: converged, every parameter determined, chi^2/dof <= 1 + 5 sqrt(2/dof) (consistent with
  the model within the stated errors: chi^2/dof of a true model is 1 +- sqrt(2/dof));
- ``misfit``: converged and determined, but chi^2/dof beyond that: the law does not describe the
  data within its Monte Carlo error (the values are a best compromise; the sigmas of a KDE-smoothed
  P_f or of correlated contacts are approximate, so read chi^2/dof as a scale, not a p-value);
- ``ok``: an unweighted fit that converged (no chi^2 to judge it by);
- ``failed``: no fit, not converged within its cost bound (:data:`MAX_EVALUATIONS`), non-finite,
  too few samples, or *degenerate* (two parameters correlated within :data:`DEGENERATE_CORRELATION`
  of +-1, so not separately determined: e.g. the Bessel fit running off to |a1|, |a2| ~ 1e9 (values
  set by rounding), where the a0 = 2 term no longer matters).  ``ok`` is False, ``message`` says why;
  the values are kept as the optimiser left them (NaN where no fit ran) and must not be used.
"""
from __future__ import annotations

from typing import Callable

import numpy as np
from scipy import integrate, special

from .interrupts import optimize  # scipy.optimize; its fits skipped while an interrupted run is written

__all__ = ["fit_chicago", "fit_tail", "fit_powerlaw_low", "fit_bessel_x", "fit_pw", "fit_pst", "fit_psi_gaussian",
           "chicago_law", "bessel_x_law", "pw_law", "pst_law", "bessel_moments"]


def chicago_law(f: np.ndarray, a: float, b: float, c: float, d: float) -> np.ndarray:
    """Eq. chicagofit: a (1 - b exp(-c f^2)) exp(-d f)."""
    f = np.asarray(f, float)
    return a * (1.0 - b * np.exp(-c * f * f)) * np.exp(-d * f)


def bessel_moments(beta: float) -> np.ndarray:
    """int_0^inf x^n K_n(beta x) dx = sqrt(pi) Gamma(n + 1/2) 2^(n-1) / beta^(n+1), n = 0, 1, 2."""
    n = np.arange(3)
    return np.sqrt(np.pi) * special.gamma(n + 0.5) * 2.0 ** (n - 1) / beta ** (n + 1)


def bessel_x_law(fx: np.ndarray, a1: float, a2: float, beta: float, a0: float = 2.0) -> np.ndarray:
    """Eq. besselfit, normalised: C1 sum_n a_n f^n K_n(beta f), C1 from the moments.

    Parameters
    ----------
    fx : ndarray, any shape
        Points > 0 (at 0 the K_0 term diverges: NaN there).
    a1, a2, beta, a0 : float

    Returns
    -------
    ndarray, the shape of ``fx``
    """
    fx = np.asarray(fx, float)
    a = np.array([a0, a1, a2])
    C1 = 1.0 / float(np.dot(a, bessel_moments(beta)))
    z = beta * fx
    # K_2 = K_0 + (2/z) K_1 (the recurrence, stable upwards for K) and the exponentially scaled K_0, K_1:
    # a quarter of the cost of k0, k1 and the generic kn(2, .) (the Bessel fit evaluates this ~500 times)
    k0, k1 = special.k0e(z), special.k1e(z)
    with np.errstate(divide="ignore", invalid="ignore"):
        return C1 * np.exp(-z) * (a0 * k0 + a1 * fx * k1 + a2 * fx * fx * (k0 + 2.0 / z * k1))


def pw_law(w: np.ndarray, A: float, alpha: float, beta: float) -> np.ndarray:
    """A w^alpha exp(-beta w)."""
    w = np.asarray(w, float)
    return A * np.power(np.clip(w, 0.0, None), alpha) * np.exp(-beta * w)


def pst_law(s: np.ndarray, t: np.ndarray, A: float, p: float, q: float, c: float) -> np.ndarray:
    """A cos(pi s / 2) t^p exp(-q t) exp(-c s^2), t in units of <t>; broadcasts s and t."""
    s, t = np.asarray(s, float), np.asarray(t, float)
    return A * np.cos(0.5 * np.pi * s) * np.power(np.clip(t, 0.0, None), p) * np.exp(-q * t - c * s * s)


# ----------------------------------------------------------------------------
# fits
# ----------------------------------------------------------------------------

_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(6)
#: the 2-D cell average of P_st: 3 x 3 nodes (cells of 0.05 x 0.05 on a smooth law: error ~ h^6, far below
#: the Monte Carlo error), a quarter of the cost of 6 x 6 per evaluation
_GL2_NODES, _GL2_WEIGHTS = np.polynomial.legendre.leggauss(3)

#: the most model evaluations one least-squares fit may make, its numerical Jacobian's included (each
#: refit counts anew): the bound on a fit's cost.  Measured on 20 000-grain solutions of the paper's scene
#: (full and msa-1): 10 to 390 evaluations a pass (the most: the Chicago fit's first pass).  The dearest
#: evaluation is now the Bessel law's (1 194 points, two scaled Bessel functions and an exponential each: about
#: 0.2 ms with the optimiser's share, 1 000 to 250 000-grain solutions), so a fit's two passes cost <= 0.4 s.
MAX_EVALUATIONS = 1000
#: two parameters whose correlation is within this of +-1 are not separately determined (degenerate fit)
DEGENERATE_CORRELATION = 1e-6
#: chi^2/dof above 1 + MISFIT_SIGMAS sqrt(2/dof) is a misfit
MISFIT_SIGMAS = 5.0
#: fewer effective samples than this per parameter: the histogram is mostly empty bins, the fit is refused
MIN_SAMPLES_PER_PARAMETER = 25


class _BudgetExceeded(Exception):
    pass


class _Counted:
    """``model`` that raises :class:`_BudgetExceeded` after ``budget`` evaluations (the fit's cost bound)."""

    def __init__(self, model: Callable[..., np.ndarray], budget: int | None = None) -> None:
        self.model, self.calls = model, 0
        self.budget = MAX_EVALUATIONS if budget is None else budget

    def __call__(self, *args):
        self.calls += 1
        if self.calls > self.budget:
            raise _BudgetExceeded(f"stopped after {self.budget} model evaluations (the fit's cost bound, "
                                  "fits.MAX_EVALUATIONS): not converged")
        return self.model(*args)


def _bin_average(model: Callable[..., np.ndarray], x: np.ndarray, params) -> np.ndarray:
    """Average of model(x, *params) over bins of width dx centred on the uniform x (6-point Gauss-Legendre)."""
    dx = x[1] - x[0] if x.size > 1 else 1.0
    pts = x[:, None] + 0.5 * dx * _GL_NODES[None, :]
    return (model(pts, *params) * (0.5 * _GL_WEIGHTS)[None, :]).sum(axis=1)


def _failed(names: tuple[str, ...], method: str, message: str) -> dict:
    k = len(names)
    out = {"ok": False, "quality": "failed", "message": message, "method": method, "names": names,
           "cov": np.full((k, k), np.nan), "chi2": np.nan, "dof": 0, "chi2_dof": np.nan}
    for nm in names:
        out[nm] = np.nan
        out[nm + "_err"] = np.nan
    return out


def _degeneracy(names: tuple[str, ...], cov: np.ndarray) -> str:
    """'' or why the covariance says the parameters are not separately determined."""
    var = np.diag(cov)
    if not np.all(var > 0):
        bad = [n for n, v in zip(names, var) if not v > 0]
        return f"degenerate: zero or negative variance of {', '.join(bad)}"
    corr = cov / np.sqrt(np.outer(var, var))
    k = len(names)
    for i in range(k):
        for j in range(i + 1, k):
            if 1.0 - abs(corr[i, j]) < DEGENERATE_CORRELATION:
                return (f"degenerate: {names[i]} and {names[j]} correlated at r = {corr[i, j]:+.9f}, "
                        "not separately determined (the data fix only a combination of them)")
    return ""


def _pack(names: tuple[str, ...], p: np.ndarray, cov: np.ndarray, method: str, chi2: float,
          dof: int, message: str = "", weighted: bool = True) -> dict:
    """The fit's dict, with its ``quality`` (module docstring) judged from ``cov`` and ``chi2``.

    ``weighted``: chi2 is against stated sigmas (else it is the residual sum of squares of an
    unweighted fit, whose errors come from the scatter: no chi^2/dof is reported).
    """
    p, cov = np.asarray(p, float), np.asarray(cov, float)
    err = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    chi2_dof = float(chi2) / dof if weighted and dof > 0 else np.nan
    why = ""
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(err)) and np.all(np.isfinite(cov))):
        why = message or "non-finite parameters or errors"
    elif dof <= 0:
        why = "no degrees of freedom"
    else:
        why = _degeneracy(names, cov)
    if why:
        quality = "failed"
    elif not weighted:
        quality = "ok"
    elif chi2_dof <= 1.0 + MISFIT_SIGMAS * np.sqrt(2.0 / dof):
        quality = "good"
    else:
        quality = "misfit"
        why = (f"chi2/dof = {chi2_dof:.3g} over {dof} dof: the law does not describe the data within "
               f"the stated errors (1 +- {np.sqrt(2.0 / dof):.2g} expected)")
    out = {"ok": quality != "failed", "quality": quality, "message": why or message, "method": method,
           "names": names, "cov": cov, "chi2": float(chi2), "dof": int(dof), "chi2_dof": chi2_dof}
    for nm, v, e in zip(names, p, err):
        out[nm] = float(v)
        out[nm + "_err"] = float(e)
    return out


def _poisson_sigma(P: np.ndarray, n_eff: float, cell: float) -> np.ndarray:
    """sigma of a density histogram: sqrt(count)/(n_eff cell), count floored at one."""
    floor = 1.0 / (n_eff * cell)
    return np.sqrt(np.maximum(P, floor) / (n_eff * cell))


def _curve_fit(model, x, y, sigma, p0, names, method, bounds=(-np.inf, np.inf),
               refit_sigma: Callable[[np.ndarray], np.ndarray] | None = None) -> dict:
    """Weighted LS; with ``refit_sigma`` the fit is repeated once with sigma from the fitted model.

    Sigma from the data (Neyman) biases a weighted LS towards downward
    fluctuations (measured: ~1-2 sigma on the chicago and Bessel laws at
    2e5 draws); re-evaluating sigma from the first fit's model (Pearson)
    removes that to well below the statistical error.
    """
    import warnings
    try:
        if not np.any(y > 0):
            return _failed(names, method, "no positive values to fit")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with np.errstate(all="ignore"):
                # each pass may make MAX_EVALUATIONS model evaluations (its Jacobian's included): bounded cost
                p, cov = optimize.curve_fit(_Counted(model), x, y, p0=p0, sigma=sigma, absolute_sigma=True,
                                            bounds=bounds, max_nfev=MAX_EVALUATIONS)  # (least_squares' own
                # max_nfev leaves out the Jacobian's evaluations: _Counted bounds them all)
                if refit_sigma is not None:
                    sigma = refit_sigma(model(x, *p))
                    p, cov = optimize.curve_fit(_Counted(model), x, y, p0=p, sigma=sigma, absolute_sigma=True,
                                                bounds=bounds, max_nfev=MAX_EVALUATIONS)
                resid = (y - model(x, *p)) / sigma
        chi2 = float(np.sum(resid ** 2))
        return _pack(names, p, cov, method, chi2, y.size - len(p0))
    except _BudgetExceeded as exc:
        return _failed(names, method, str(exc))
    except Exception as exc:  # noqa: BLE001 - a fit must never crash the caller
        return _failed(names, method, f"{type(exc).__name__}: {exc}")


def _too_few(n_eff: float, names: tuple[str, ...]) -> bool:
    return not (n_eff >= MIN_SAMPLES_PER_PARAMETER * len(names))


def _clean(*arrs):
    arrs = [np.asarray(a, float).ravel() for a in arrs]
    good = np.all([np.isfinite(a) for a in arrs], axis=0)
    return [a[good] for a in arrs]


def fit_chicago(f: np.ndarray, P_f: np.ndarray, n_eff: float,
                p0: tuple[float, float, float, float] = (3.28, 0.85, 1.56, 1.56)) -> dict:
    """Fit Eq. chicagofit P = a (1 - b e^{-c f^2}) e^{-d f} over the whole grid.

    Weighted least squares in linear space, the model averaged over each bin,
    sigma_i = sqrt(max(P_i, 1/(n_eff df)) / (n_eff df)) (Poisson on the
    histogram, counts floored at one).  The four parameters are strongly
    correlated: quote the covariance.  For a KDE-smoothed P_f or correlated
    contacts (four per grain) these sigmas are approximate.

    Parameters
    ----------
    f : ndarray, shape (b,)
        Uniform bin centres.
    P_f : ndarray, shape (b,)
    n_eff : float
        Effective number of samples behind the histogram.
    p0 : tuple
        Start (a, b, c, d).

    Returns
    -------
    dict
        ``a, b, c, d`` and ``*_err``, ``cov`` (4, 4), ``P0`` = a(1-b) and
        ``P0_err``, ``chi2``, ``dof``, ``ok``, ``message``, ``method``.
    """
    names = ("a", "b", "c", "d")
    method = ("chicago a(1-b exp(-c f^2))exp(-d f): weighted LS over the whole grid, linear space, "
              "bin-averaged model, Poisson sigma sqrt(max(P,1/(n df))/(n df)) from the data, then once from the fitted model")
    try:
        f, P = _clean(f, P_f)
        if f.size < 6 or _too_few(n_eff, names):
            return _failed(names, method, f"too few finite bins or samples (n_eff = {n_eff:g})")
        df = f[1] - f[0]
        sig = _poisson_sigma(P, n_eff, df)
        model = lambda x, a, b, c, d: _bin_average(chicago_law, x, (a, b, c, d))
        out = _curve_fit(model, f, P, sig, p0, names, method,
                         bounds=([0, -10, 1e-6, 1e-6], [np.inf, 10, np.inf, np.inf]),
                         refit_sigma=lambda m: _poisson_sigma(m, n_eff, df))
    except Exception as exc:  # noqa: BLE001
        out = _failed(names, method, f"{type(exc).__name__}: {exc}")
    if out["ok"]:
        g = np.array([1 - out["b"], -out["a"], 0.0, 0.0])
        out["P0"] = out["a"] * (1 - out["b"])
        out["P0_err"] = float(np.sqrt(g @ out["cov"] @ g))
    else:
        out["P0"] = out["P0_err"] = np.nan
    return out


def fit_tail(f: np.ndarray, P_f: np.ndarray, n_eff: float, window: tuple[float, float] = (1.5, 4.0)) -> dict:
    """Exponential decay rate kappa of P_f over ``window`` (log-linear, count-weighted).

    log P = log A - kappa f fitted by weighted LS with weights equal to the
    expected counts n_eff df P (var log P ~ 1/count): first with the data's
    counts, then once more with the fitted model's (removes the bias of
    weighting by the fluctuations).  Bins with P <= 0 are dropped.

    Parameters
    ----------
    f, P_f : ndarray, shape (b,)
        Uniform centres and density.
    n_eff : float
    window : (float, float)

    Returns
    -------
    dict
        ``kappa``, ``logA`` with ``*_err``, ``cov`` (2, 2), ``ok``, ``method``, ...
    """
    names = ("kappa", "logA")
    method = f"tail: count-weighted log-linear LS of P_f over {window[0]} < f < {window[1]} (weights n_eff df P_model)"
    try:
        f, P = _clean(f, P_f)
        sel = (f >= window[0]) & (f <= window[1]) & (P > 0)
        if sel.sum() < 3 or _too_few(n_eff, names):
            return _failed(names, method, f"fewer than 3 positive bins in the window or too few samples (n_eff = {n_eff:g})")
        df = f[1] - f[0]
        x, y = f[sel], np.log(P[sel])
        X = np.column_stack([-x, np.ones_like(x)])
        wts = n_eff * df * P[sel]
        for _ in range(2):
            Wm = X.T @ (X * wts[:, None])
            beta = np.linalg.solve(Wm, X.T @ (wts * y))
            wts = n_eff * df * np.exp(X @ beta)
        cov = np.linalg.inv(Wm)
        chi2 = float(np.sum(wts * (y - X @ beta) ** 2))
        return _pack(names, beta, cov, method, chi2, x.size - 2)
    except Exception as exc:  # noqa: BLE001
        return _failed(names, method, f"{type(exc).__name__}: {exc}")


def fit_powerlaw_low(f: np.ndarray, P_f: np.ndarray, window: tuple[float, float] = (0.2, 0.9),
                     n_eff: float | None = None) -> dict:
    """Exponent alpha of P_f ~ f^alpha over ``window`` (unweighted log-log LS).

    The standard error is from the residual scatter (no sample size needed).

    Parameters
    ----------
    f, P_f : ndarray, shape (b,)
    window : (float, float)
    n_eff : float, optional
        Effective samples behind P_f: with too few (a KDE of a handful of contacts is smooth
        anywhere) the fit is refused.

    Returns
    -------
    dict
        ``alpha``, ``logA`` with ``*_err``, ``cov`` (2, 2), ``ok``, ``method``, ...
    """
    names = ("alpha", "logA")
    method = f"power law: unweighted LS of log P_f on log f over {window[0]} < f < {window[1]}, residual-scatter errors"
    try:
        f, P = _clean(f, P_f)
        sel = (f >= window[0]) & (f <= window[1]) & (P > 0) & (f > 0)
        if sel.sum() < 4:
            return _failed(names, method, "fewer than 4 positive bins in the window")
        if n_eff is not None and _too_few(n_eff, names):
            return _failed(names, method, f"too few samples (n_eff = {n_eff:g})")
        X = np.column_stack([np.log(f[sel]), np.ones(sel.sum())])
        y = np.log(P[sel])
        beta, *_ = np.linalg.lstsq(X, y, rcond=None)
        res = y - X @ beta
        dof = y.size - 2
        s2 = float(res @ res) / dof
        cov = s2 * np.linalg.inv(X.T @ X)
        return _pack(names, beta, cov, method, float(res @ res), dof, weighted=False)
    except Exception as exc:  # noqa: BLE001
        return _failed(names, method, f"{type(exc).__name__}: {exc}")


def fit_bessel_x(fx: np.ndarray, P_fx: np.ndarray, n_eff: float,
                 p0: tuple[float, float, float] = (-2.0, 11.0, 0.5 * np.pi)) -> dict:
    """Fit Eq. besselfit P_x = C1 sum_{n=0}^2 a_n f^n K_n(beta f), a0 = 2, C1 by normalisation.

    Free a1, a2, beta; C1 = 1 / sum_n a_n sqrt(pi) Gamma(n+1/2) 2^(n-1) / beta^(n+1).
    Weighted LS with Poisson sigma, model averaged over each bin, the bin
    containing f = 0 (the K_0 singularity) excluded.  Paper: a1 = -2, a2 = 11,
    beta = pi/2.

    Parameters
    ----------
    fx, P_fx : ndarray, shape (b,)
        Uniform centres (the first bin starting at 0) and density.
    n_eff : float
    p0 : (a1, a2, beta)

    Returns
    -------
    dict
        ``a1, a2, beta`` with ``*_err``, ``cov`` (3, 3), ``C1`` and ``C1_err``
        (propagated), ``ok``, ``method``, ...
    """
    names = ("a1", "a2", "beta")
    method = ("bessel C1 sum a_n f^n K_n(beta f), a0=2, C1 by normalisation: weighted LS, Poisson sigma (data, then model), "
              "bin-averaged model, first (f=0) bin excluded")
    try:
        f, P = _clean(fx, P_fx)
        if f.size < 6 or _too_few(n_eff, names):
            return _failed(names, method, f"too few finite bins or samples (n_eff = {n_eff:g})")
        df = f[1] - f[0]
        keep = f - 0.5 * df > 0.5 * df * 1e-9  # drop the bin whose lower edge is 0
        x, y = f[keep], P[keep]
        sig = _poisson_sigma(y, n_eff, df)
        model = lambda z, a1, a2, beta: _bin_average(bessel_x_law, z, (a1, a2, beta))
        out = _curve_fit(model, x, y, sig, p0, names, method,
                         bounds=([-np.inf, -np.inf, 1e-3], [np.inf, np.inf, np.inf]),
                         refit_sigma=lambda m: _poisson_sigma(m, n_eff, df))
    except Exception as exc:  # noqa: BLE001
        out = _failed(names, method, f"{type(exc).__name__}: {exc}")
    out["C1"] = out["C1_err"] = np.nan
    if out["ok"]:
        c1 = lambda q: 1.0 / float(np.dot([2.0, q[0], q[1]], bessel_moments(q[2])))
        q = np.array([out["a1"], out["a2"], out["beta"]])
        step = 1e-6 * np.maximum(np.abs(q), 1.0)
        grad = np.array([(c1(q + e) - c1(q - e)) / (2 * e[i]) for i, e in enumerate(np.diag(step))])
        out["C1"] = c1(q)
        out["C1_err"] = float(np.sqrt(grad @ out["cov"] @ grad))
    return out


def fit_pw(w: np.ndarray, P_w0: np.ndarray, n_eff: float, p0: tuple[float, float, float] | None = None) -> dict:
    """Fit P_w = A x^alpha e^{-beta x} (x = w/<w>); paper alpha = 3, beta = 4.

    A mean-1 gamma law has beta = alpha + 1 (and A = beta^(alpha+1)/Gamma(alpha+1));
    all three are free here.  Weighted LS, Poisson sigma, bin-averaged model.

    Parameters
    ----------
    w, P_w0 : ndarray, shape (b,)
        Uniform centres and density (e.g. the phi = 0 row of :func:`pdf_w`).
    n_eff : float
    p0 : (A, alpha, beta), optional
        Default (4^4/Gamma(4), 3, 4).

    Returns
    -------
    dict
        ``A, alpha, beta`` with ``*_err``, ``cov`` (3, 3), ``ok``, ``method``, ...
    """
    names = ("A", "alpha", "beta")
    method = "P_w = A x^alpha exp(-beta x): weighted LS, Poisson sigma (data, then model), bin-averaged model, whole grid"
    p0 = (4.0 ** 4 / 6.0, 3.0, 4.0) if p0 is None else p0
    try:
        x, P = _clean(w, P_w0)
        if x.size < 5 or _too_few(n_eff, names):
            return _failed(names, method, f"too few finite bins or samples (n_eff = {n_eff:g})")
        dw = x[1] - x[0]
        sig = _poisson_sigma(P, n_eff, dw)
        model = lambda z, A, al, be: _bin_average(pw_law, z, (A, al, be))
        return _curve_fit(model, x, P, sig, p0, names, method,
                          bounds=([0.0, -0.99, 1e-6], [np.inf, np.inf, np.inf]),
                          refit_sigma=lambda m: _poisson_sigma(m, n_eff, dw))
    except Exception as exc:  # noqa: BLE001
        return _failed(names, method, f"{type(exc).__name__}: {exc}")


def fit_pst(s: np.ndarray, t: np.ndarray, P_st: np.ndarray, n_eff: float,
            p0: tuple[float, float, float, float] | None = None) -> dict:
    """Fit P_st = A cos(pi s/2) t^p e^{-q t} e^{-c s^2}, t in units of <t>.

    Paper: p = 4, q = 5, c = 7.9.  Weighted LS over the 2-D grid with Poisson
    sigma sqrt(max(P, 1/(n ds dt))/(n ds dt)) (from the data, then once from
    the fitted model), the model averaged over each cell.

    Parameters
    ----------
    s : ndarray, shape (n_s,)
        Uniform centres in s.
    t : ndarray, shape (n_t,)
        Uniform centres in t/<t>.
    P_st : ndarray, shape (n_s, n_t)
    n_eff : float
    p0 : (A, p, q, c), optional
        Default: the paper's p, q, c with A normalising them.

    Returns
    -------
    dict
        ``A, p, q, c`` with ``*_err``, ``cov`` (4, 4), ``ok``, ``method``, ...
    """
    names = ("A", "p", "q", "c")
    method = "P_st = A cos(pi s/2) t^p exp(-q t) exp(-c s^2): weighted LS on the 2-D grid, Poisson sigma (data, then model), cell-averaged model (3 x 3 Gauss-Legendre)"
    try:
        s = np.asarray(s, float).ravel()
        t = np.asarray(t, float).ravel()
        P = np.asarray(P_st, float)
        if P.shape != (s.size, t.size):
            return _failed(names, method, f"P_st shape {P.shape} != ({s.size}, {t.size})")
        if p0 is None:
            zs = integrate.quad(lambda u: np.cos(0.5 * np.pi * u) * np.exp(-7.9 * u * u), -1, 1)[0]
            p0 = (5.0 ** 5 / 24.0 / zs, 4.0, 5.0, 7.9)
        S, T = np.meshgrid(s, t, indexing="ij")
        good = (np.isfinite(S) & np.isfinite(T) & np.isfinite(P)).ravel()  # the cells fitted
        Sf, Tf, Pf = S.ravel()[good], T.ravel()[good], P.ravel()[good]
        if Pf.size < 8 or _too_few(n_eff, names):
            return _failed(names, method, f"too few finite cells or samples (n_eff = {n_eff:g})")
        cell = (s[1] - s[0]) * (t[1] - t[0])
        sig = _poisson_sigma(Pf, n_eff, cell)
        X = np.vstack([Sf, Tf])
        ds, dt = s[1] - s[0], t[1] - t[0]
        # the law is a product g(s) h(t) and the 3 x 3 Gauss-Legendre rule a product rule, so a cell's
        # average is (the s-row's average of g) (the t-column's average of h): 3 (n_s + n_t) evaluations
        # instead of 9 n_s n_t, on the cells fitted
        row, col = [a.ravel()[good] for a in np.indices(P.shape)]
        gs = s[:, None] + 0.5 * ds * _GL2_NODES[None, :]
        gt = t[:, None] + 0.5 * dt * _GL2_NODES[None, :]
        gw = 0.5 * _GL2_WEIGHTS

        def model(z, A, p, q, c):  # cell average; z only fixes the cells
            g = (pst_law(gs, 0.0, 1.0, 0.0, 0.0, c) * gw).sum(axis=1)
            h = (pst_law(0.0, gt, A, p, q, 0.0) * gw).sum(axis=1)
            return g[row] * h[col]
        return _curve_fit(model, X, Pf, sig, p0, names, method,
                          bounds=([0.0, -0.99, 1e-6, -np.inf], [np.inf, np.inf, np.inf, np.inf]),
                          refit_sigma=lambda m: _poisson_sigma(m, n_eff, cell))
    except Exception as exc:  # noqa: BLE001
        return _failed(names, method, f"{type(exc).__name__}: {exc}")


def fit_psi_gaussian(s: np.ndarray, psi: np.ndarray, c0: float = 7.9) -> dict:
    """Fit the grain factor, normalised to unit integral over [-1, 1], to sqrt(c/pi) e^{-c s^2}.

    Psi is normalised by its rectangle-rule integral on the (uniform) grid
    restricted to |s| <= 1; unweighted LS in linear space, error from the
    residual scatter.  Paper: c = 7.9.

    Parameters
    ----------
    s : ndarray, shape (m,)
        Uniform grid in [-1, 1].
    psi : ndarray, shape (m,)
    c0 : float
        Start.

    Returns
    -------
    dict
        ``c``, ``c_err``, ``cov`` (1, 1), ``ok``, ``method``, ...
    """
    names = ("c",)
    method = "Psi_bar/int_{-1}^{1} Psi_bar ds vs sqrt(c/pi) exp(-c s^2): unweighted LS, residual-scatter error"
    import warnings
    try:
        s, y = _clean(s, psi)
        sel = np.abs(s) <= 1.0
        s, y = s[sel], y[sel]
        if s.size < 4:
            return _failed(names, method, "fewer than 4 points in [-1, 1]")
        norm = float(np.sum(y) * (s[1] - s[0]))
        if not norm > 0:
            return _failed(names, method, "Psi has no positive mass")
        y = y / norm
        model = lambda z, c: np.sqrt(c / np.pi) * np.exp(-c * z * z)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            p, cov = optimize.curve_fit(_Counted(model), s, y, p0=(c0,), bounds=([1e-6], [np.inf]),
                                        max_nfev=MAX_EVALUATIONS)
        res = y - model(s, *p)
        return _pack(names, p, cov, method, float(res @ res), s.size - 1, weighted=False)
    except _BudgetExceeded as exc:
        return _failed(names, method, str(exc))
    except Exception as exc:  # noqa: BLE001
        return _failed(names, method, f"{type(exc).__name__}: {exc}")
