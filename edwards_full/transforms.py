"""The isotropic transforms between the magnitude law P_F and the Cartesian law P_X.

Eq. integral and the *corrected* Eq. inverse of the paper: :func:`px_from_pf`,
:func:`pf_from_px` (adaptive quadrature of any callable law) and their normalised-grid wrappers
:func:`px_from_pf_normalised`, :func:`pf_from_px_normalised` (the exact transforms of the gridded law's
linear interpolant, in closed form).

Notes on the paper's transform equations
----------------------------------------
Un-normalised, with isotropic angles, the Cartesian law of |F_x| is

    P_X(x) = (2/pi) int_0^{pi/2} P_F(x sec th) sec th dth
           = (2/pi) int_x^inf P_F(F) / sqrt(F^2 - x^2) dF,

an Abel transform in F^2.  Its exact inverse, after x = F sec th and an
integration by parts, is

    P_F(F) = int_0^{pi/2} csc^2 th [P_X(F) - P_X(F sec th)] dth.

The paper prints ``P_F(F) = (1/F) int P_X(F sec th) csc^2 th dth``: that
integral diverges like P_X(F)/th at th -> 0 and has the wrong dimension
(1/F^2 instead of 1/F); it is a typo (the subtraction of P_X(F) and the
1/F are the error).  The paper's normalised forms of both equations also
drop the ratio r = <F_x>/<F> from the argument: correctly
``P_x(f_x) = (2/pi) r int P_f(r f_x sec th) sec th dth`` (the printed
``(2/pi)(1/r) int P_f(f_x sec th) ...`` integrates to pi/2, not 1) and
``P_f(f) = (1/r) [inverse of P_x](f / r)``.  The tests demonstrate both.
"""
from __future__ import annotations

from typing import Callable

import numpy as np
from scipy import integrate

__all__ = ["px_from_pf", "pf_from_px", "px_from_pf_normalised", "pf_from_px_normalised"]


def px_from_pf(P_F: Callable[[np.ndarray], np.ndarray], Fx: np.ndarray, *,
               epsabs: float = 1e-13, epsrel: float = 1e-10) -> np.ndarray:
    """Cartesian law of |F_x| from the magnitude law, isotropic angles (Eq. integral).

    P_X(F_x) = (2/pi) int_0^{pi/2} P_F(F_x sec th) sec th dth
             = (2/pi) int_0^inf P_F(F_x cosh u) du      (sec th = cosh u),

    evaluated in the u form (smooth, no endpoint singularity) with
    :func:`scipy.integrate.quad_vec`, vectorised over ``Fx``.

    Parameters
    ----------
    P_F : callable
        Vectorised density of F >= 0 (any normalisation; the map is linear).
    Fx : ndarray, shape (m,)
        Points, > 0 (P_X diverges at 0 when P_F(0) > 0; 0 gives inf there).

    Returns
    -------
    ndarray, shape (m,)
    """
    x = np.atleast_1d(np.asarray(Fx, float))
    out = np.full(x.shape, np.nan)
    pos = x > 0
    if pos.any():
        xp = x[pos]

        def g(u):
            with np.errstate(over="ignore"):
                return np.asarray(P_F(xp * np.cosh(u)), float)

        val, _ = integrate.quad_vec(g, 0.0, np.inf, epsabs=epsabs, epsrel=epsrel, limit=4000)
        out[pos] = (2.0 / np.pi) * val
    zero = x == 0
    if zero.any():
        out[zero] = np.inf if float(np.asarray(P_F(np.array([0.0])))[0]) > 0 else np.nan
    return out.reshape(np.shape(Fx)) if np.ndim(Fx) else out


def pf_from_px(P_X: Callable[[np.ndarray], np.ndarray], F: np.ndarray, *,
               epsabs: float = 1e-13, epsrel: float = 1e-10) -> np.ndarray:
    """Magnitude law from the Cartesian law of |F_x|, isotropic angles (corrected Eq. inverse).

    The exact Abel inversion of P_X(x) = (2/pi) int_x^inf P_F(F)/sqrt(F^2-x^2) dF
    is P_F(F) = -F int_F^inf P_X'(x)/sqrt(x^2 - F^2) dx; with x = F sec th and
    an integration by parts,

        P_F(F) = int_0^{pi/2} csc^2 th [P_X(F) - P_X(F sec th)] dth,

    whose integrand is finite at th = 0 (-> -F P_X'(F)/2) and th = pi/2
    (-> P_X(F)).  Evaluated with :func:`scipy.integrate.quad_vec`.

    The paper prints P_F(F) = (1/F) int_0^{pi/2} P_X(F sec th) csc^2 th dth:
    that integral diverges at th -> 0 (like P_X(F)/th) and has dimension
    1/F^2; it is a typo.

    Parameters
    ----------
    P_X : callable
        Vectorised density of |F_x| >= 0 (any normalisation).
    F : ndarray, shape (m,)
        Points, > 0 (NaN returned at F <= 0; take the limit F -> 0+ numerically).

    Returns
    -------
    ndarray, shape (m,)
    """
    Fa = np.atleast_1d(np.asarray(F, float))
    out = np.full(Fa.shape, np.nan)
    pos = Fa > 0
    if pos.any():
        Fp = Fa[pos]
        base = np.asarray(P_X(Fp), float)

        def g(th):
            with np.errstate(over="ignore", divide="ignore"):
                sec = 1.0 / np.cos(th)
            return (base - np.asarray(P_X(Fp * sec), float)) / np.sin(th) ** 2

        val, _ = integrate.quad_vec(g, 0.0, 0.5 * np.pi, epsabs=epsabs, epsrel=epsrel, limit=4000)
        out[pos] = val
    return out.reshape(np.shape(F)) if np.ndim(F) else out


#: points of a transform evaluated at once: bounds its (points, knots) temporaries to about 8 MB each
_CHUNK_CELLS = 2 ** 20


def _pieces(x: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The linear interpolant of P on the uniform centres x as pieces a + b z on [knots[j], knots[j+1]].

    Flat (P[0]) below x[0], linear between centres, flat (P[-1]) to the last bin edge, zero beyond it.

    Returns
    -------
    knots : ndarray, shape (b + 2,)
        0, the centres, the last bin edge.
    a, slope : ndarray, shape (b + 1,)
    """
    top = x[-1] + 0.5 * (x[1] - x[0])
    knots = np.concatenate([[0.0], x, [top]])
    slope = np.concatenate([[0.0], np.diff(P) / np.diff(x), [0.0]])
    a = np.concatenate([[P[0]], P[:-1] - slope[1:-1] * x[:-1], [P[-1]]])
    return knots, a, slope


def _at_knots(c: np.ndarray) -> np.ndarray:
    """sum_j c_j [G(k_{j+1}) - G(k_j)] = sum_i G(k_i) (c_{i-1} - c_i): the coefficients (b + 2,) of G at
    the knots, for the coefficients ``c`` (b + 1,) of the pieces (zero outside them)."""
    return np.concatenate([[0.0], c]) - np.concatenate([c, [0.0]])


def _by_chunks(X: np.ndarray, knots: np.ndarray, fn) -> np.ndarray:
    """``fn(X_chunk[:, None], R)``, R = max(knots, X) / X (chunk, b + 2), over chunks of ``X`` (m,)."""
    out = np.empty(X.shape)
    step = max(1, _CHUNK_CELLS // knots.size)
    for lo in range(0, X.size, step):
        Xc = X[lo:lo + step, None]
        out[lo:lo + step] = fn(Xc, np.maximum(knots[None, :], Xc) / Xc)
    return out


def _px_of_pieces(x: np.ndarray, P: np.ndarray, X: np.ndarray) -> np.ndarray:
    """(2/pi) int_X^inf P(F) / sqrt(F^2 - X^2) dF of the interpolant :func:`_pieces`, exactly.

    On a piece a + b F the integral is a acosh(F/X) + b sqrt(F^2 - X^2) between its ends (clipped
    below at X), summed over the pieces as acosh and sqrt at each knot times the change of a and b
    there (:func:`_at_knots`): one acosh and one sqrt a knot.  ``X`` (m,) > 0; returns (m,).
    """
    knots, a, b = _pieces(x, P)
    ca, cb = _at_knots(a), _at_knots(b)
    return (2.0 / np.pi) * _by_chunks(X, knots, lambda Xc, R: np.arccosh(R) @ ca
                                      + Xc[:, 0] * (np.sqrt(R * R - 1.0) @ cb))


def _pf_of_pieces(x: np.ndarray, P: np.ndarray, F: np.ndarray) -> np.ndarray:
    """The corrected Eq. inverse int_F^inf [P(F) - P(X)] F X / (X^2 - F^2)^{3/2} dX of the interpolant, exactly.

    On a piece a + b X its antiderivative is F [(a + b X - P(F)) / sqrt(X^2 - F^2) - b acosh(X/F)];
    the first term cancels at every knot where the interpolant is continuous and vanishes at X = F
    and at infinity, leaving the jump at the last bin edge (top):
    P_F(F) = F [P[-1] / sqrt(top^2 - F^2) - sum_j b_j (acosh(hi_j/F) - acosh(lo_j/F))], the pieces
    clipped below at F.  It is zero at and beyond the top and grows like 1/sqrt(top - F) just below it
    (the jump of the truncated law).  ``F`` (m,) > 0; returns (m,).
    """
    knots, _, b = _pieces(x, P)
    cb = _at_knots(b)
    top = knots[-1]
    out = np.zeros(F.shape)
    inside = F < top
    Fi = F[inside]
    ramps = _by_chunks(Fi, knots, lambda Fc, R: np.arccosh(R) @ cb)
    out[inside] = Fi * (P[-1] / np.sqrt(top * top - Fi * Fi) - ramps)
    return out


def _moments(x: np.ndarray, P: np.ndarray) -> tuple[float, float]:
    dx = x[1] - x[0]
    Z = float(np.sum(P) * dx)
    return Z, float(np.sum(x * P) * dx / Z)


def px_from_pf_normalised(f: np.ndarray, P_f: np.ndarray, fx: np.ndarray | None = None
                          ) -> tuple[np.ndarray, float]:
    """P_x(f_x) of f_x = |F_x|/<|F_x|> from a gridded P_f(f), isotropic angles.

    P_x(f_x) = <F_x> P_X(f_x <F_x>), with P_X the Eq. integral (:func:`px_from_pf`) of the
    linearly interpolated, renormalised P_f (zero beyond the grid), integrated exactly piece by
    piece (closed form: no quadrature error, milliseconds where adaptive quadrature of the kinked
    interpolant took seconds), and <F_x> = (2/pi) <f> (<|cos th|> = 2/pi), <f> the input's grid
    mean (~1).

    Parameters
    ----------
    f : ndarray, shape (b,)
        Uniform bin centres.
    P_f : ndarray, shape (b,)
    fx : ndarray, shape (m,), optional
        Output points (default ``f``): 0 gives inf (the log divergence of P_x where P_f(0) > 0; NaN
        where P_f[0] = 0), negative and NaN points NaN, +inf 0.

    Returns
    -------
    P_x : ndarray, shape (m,)
        (shape (1,) for a scalar ``fx``, as :func:`px_from_pf`)
    r : float
        <F_x> / <F> used (2/pi).
    """
    f = np.asarray(f, float)
    fx = np.asarray(f if fx is None else fx, float)
    Z, m = _moments(f, P_f)
    P = np.asarray(P_f, float) / Z
    r = 2.0 / np.pi
    mx = r * m
    x = np.atleast_1d(fx * mx)
    out = np.full(x.shape, np.nan)
    pos = (x > 0) & np.isfinite(x)
    out[pos] = _px_of_pieces(f, P, x[pos])
    out[x == 0] = np.inf if P[0] > 0 else np.nan  # the log divergence of P_X at 0
    out[np.isposinf(x)] = 0.0
    return mx * (out.reshape(np.shape(fx)) if np.ndim(fx) else out), r


def pf_from_px_normalised(fx: np.ndarray, P_fx: np.ndarray, f: np.ndarray | None = None
                          ) -> tuple[np.ndarray, float]:
    """P_f(f) of f = F/<F> from a gridded P_x(f_x), isotropic angles.

    P_f(f) = <F> P_F(f <F>), P_F the corrected Eq. inverse (:func:`pf_from_px`) of the
    interpolated, renormalised P_x, integrated exactly piece by piece (closed form), and
    <F> = (pi/2) <f_x> (grid mean of the input, ~1).

    Parameters
    ----------
    fx : ndarray, shape (b,)
        Uniform bin centres.
    P_fx : ndarray, shape (b,)
    f : ndarray, shape (m,), optional
        Output points (> 0, NaN elsewhere; default ``fx``).  P_f is 0 where f <F> is at or beyond the
        input grid's last edge (P_x is zero there) and grows like 1/sqrt(edge - f <F>) just below it:
        the inverse of the law's truncation.

    Returns
    -------
    P_f : ndarray, shape (m,)
        (shape (1,) for a scalar ``f``, as :func:`pf_from_px`)
    r : float
        <F_x> / <F> used (2/pi).
    """
    fx = np.asarray(fx, float)
    f = np.asarray(fx if f is None else f, float)
    Z, mx = _moments(fx, P_fx)
    P = np.asarray(P_fx, float) / Z
    r = 2.0 / np.pi
    mF = mx / r
    F = np.atleast_1d(f * mF)
    out = np.full(F.shape, np.nan)
    pos = F > 0
    out[pos] = _pf_of_pieces(fx, P, F[pos])
    return mF * (out.reshape(np.shape(f)) if np.ndim(f) else out), r
