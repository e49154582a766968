"""The one fixed-point driver both solvers use.

A solver (the contract of :class:`edwards_full.solver.Solver`) supplies ``initial_state(start, rng)``
and ``step(state, rng) -> (state, GrainSample, diagnostics)``; the driver runs the iteration, records
the history, judges convergence against the Monte Carlo noise floor, pools
the iterations after convergence, and never loses what it computed.

Convergence test.  The residual is the L1 distance between the force law
P_f of successive iterations (histogram, fixed grid).  Its noise floor is
measured in the same iteration: the L1 distance between the P_f of the even
and of the odd grains, divided by sqrt(2) (two half-size estimates differ by
twice the standard error of one full-size estimate; two successive full-size
estimates by sqrt(2) times it).  A step-to-step residual at the noise floor
does not prove convergence when each step moves the law by only a fraction of
its remaining distance (a slow drift hides under the noise), so the driver
also compares the law with the one ``lag`` iterations back; both must lie
within ``tol`` times the floor for ``n_stable`` iterations in a row.  The
contraction rate (median ratio of successive residual excesses over the floor
while the residual is above it) is reported.

Acceleration.  From the paper's MSA start the full solver's residual shrinks
by a steady factor mu of about 0.8 per iteration: one slow mode dominates.
During burn-in, when two successive clean contraction ratios agree and the
residual is far above the floor, the driver asks the solver to jump along its
last step by c = mu / (1 - mu) (Aitken's extrapolation, ``solver.extrapolate``;
``SolverConfig.accelerate``).  Jumps stop once the residual nears the floor, so
the iterations the convergence test passes, and those pooled, are plain ones:
the fixed point is unchanged, only reached sooner.

Pooling.  The ``n_avg`` iterations pooled are, with ``SolverConfig.pool_streak``, the convergence
streak's own ``n_stable`` (plain iterations of the last stage whose residuals passed the test) and
those after them; without it, ``n_avg`` iterations after the streak.
"""
from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Callable, Sequence

import numpy as np

from . import kernels
from .errors import (ForceTailWarning, NonConvergenceWarning, SmallPopulationWarning, SolverFailure,
                     StressTargetWarning)
from .population import GrainSample

__all__ = ["FixedPointDriver", "DriverResult", "NonConvergenceWarning", "SolverFailure", "StressTargetWarning",
           "ForceTailWarning", "SmallPopulationWarning",
           "residual_grid", "pf_histogram", "aitken_factor", "l1_distance"]

RESIDUAL_NORM = "L1 distance of P_f between iterations (histogram on f in [0, 8], bins of 0.05)"


def residual_grid() -> np.ndarray:
    return np.linspace(0.0, 8.0, 161)


def pf_histogram(sample: GrainSample | Sequence[GrainSample], edges: np.ndarray | None = None) -> np.ndarray:
    """Histogram density of f = F/<F> over all weighted contacts, on ``edges``.

    Parameters
    ----------
    sample : GrainSample, or a sequence of them
        A sequence is read as one sample, the parts joined (e.g. :meth:`DriverResult.pooled_parts`:
        a solve's pooled iterations, without the pool of all their candidates).
    edges : ndarray, shape (b + 1,), optional
        Default :func:`residual_grid`.  Uniform edges are binned by arithmetic, in blocks of contacts
        (:meth:`GrainSample.contact_chunks`, :func:`density.uniform_histogram`): no array of every
        contact, no sort (a 250 000-grain full solution's 1.3 x 10^8 pooled contacts: 12.7 s through the
        joined pool and ``np.histogram``, 1.7 s so).

    Returns
    -------
    ndarray, shape (b,)
        The density (contacts beyond the edges count in the normalisation, not in a bin).
    """
    from .density import uniform_histogram
    from .observables import contact_sums

    edges = residual_grid() if edges is None else np.asarray(edges, float)
    parts = list(sample) if isinstance(sample, (list, tuple)) else [sample]
    uniform = np.allclose(np.diff(edges), (edges[-1] - edges[0]) / (edges.size - 1))
    swf, sw = np.sum([contact_sums(g, "F") for g in parts], axis=0)  # <F> of the parts joined
    mean = swf / sw
    dens = np.zeros(edges.size - 1)
    for g in parts:
        for F, w in g.contact_chunks("F"):
            dens += (uniform_histogram(F, w, edges, mean) if uniform else
                     np.histogram(F / mean, bins=edges, weights=w)[0])
    return dens / (sw * np.diff(edges))


def _pf_and_halves(sample: GrainSample, edges: np.ndarray, chunk: int | None = None):
    """P_f of all grains and of the even and odd grains, in one chunked pass.

    All three use the mean force of the whole sample (the halves' own means
    differ from it only by noise).  Uniform ``edges`` from 0; bincount in chunks
    keeps the temporaries small (the full solver has 4 k contacts per grain).
    """
    n_bins = edges.size - 1
    if sample.pf_halves is not None and sample.pf_halves.shape == (2, n_bins + 1) \
            and np.array_equal(edges, residual_grid()):  # binned by the solver in its own pass
        return _halves_to_laws(sample.pf_halves, edges)
    if chunk is None:  # about 4 MB of temporaries, as in the full solver's step
        chunk = max(1024, (1 << 19) // (4 * sample.k))
    hist = sample.force_halves_histogram(n_bins, 1.0 / (edges[1] - edges[0]), chunk)  # a ZSample's own
    return _halves_to_laws(hist, edges)


def _halves_to_laws(hist: np.ndarray, edges: np.ndarray):
    """(P_f, P_f of the even grains, of the odd grains) from their histograms, shape (2, n_bins + 1)."""
    n_bins = edges.size - 1
    width = np.diff(edges)
    halves = hist[:, :n_bins] / (hist.sum(axis=1, keepdims=True) * width)
    full = hist.sum(axis=0)[:n_bins] / (hist.sum() * width)
    return full, halves[0], halves[1]


def l1_distance(p: np.ndarray, q: np.ndarray, edges: np.ndarray | None = None) -> float:
    """L1 distance of two densities on the bins ``edges`` (default :func:`residual_grid`): the residual's norm."""
    edges = residual_grid() if edges is None else edges
    return float(np.sum(np.abs(p - q) * np.diff(edges)))


_l1 = l1_distance


@dataclass
class DriverResult:
    """What a fixed-point run produced.

    Attributes
    ----------
    state : Any
        The solver's last state (its law).
    last : GrainSample
        The last iteration's grains.
    pooled : GrainSample
        Grains of the iterations after convergence (``samples``), pooled on first use (or the last
        iteration's, if the run stopped early); :meth:`pooled_subset` and :meth:`pooled_mean_loads`
        answer without pooling them.
    history : dict of list
        Per iteration: ``residual``, ``residual_lag``, ``noise_floor``, ``ess``,
        ``ess_global``, ``lambda_x``, ``lambda_y``, ``mean_w_x``, ``mean_w_y``,
        ``wall_time`` (cumulative seconds), plus solver diagnostics.
    converged : bool
    converged_at : int or None
    status : str
        ``converged``, ``not-converged``, ``interrupted`` or ``failed``.
    message : str
    contraction : float
        Estimated contraction rate per iteration (NaN if not measurable).
    """

    state: Any
    last: GrainSample | None
    history: dict[str, list]
    converged: bool
    converged_at: int | None
    status: str
    message: str
    contraction: float = float("nan")
    samples: list[GrainSample] = field(default_factory=list, repr=False)

    @cached_property
    def pooled(self) -> GrainSample | None:
        # made on first use: 4 x 250 000 x 32 candidates are 800 MB of fresh memory (0.6 s) that a
        # solution's outputs, thinned per iteration, never need
        return type(self.samples[0]).concatenate(self.samples) if self.samples else self.last

    def pooled_parts(self) -> list[GrainSample]:
        """The pooled iterations' samples, one per iteration (:attr:`pooled` is their join), or the last
        iteration's alone where none was pooled: for a pass over the pool without making it (always the
        parts, made or not, so a result does not depend on what was computed before it)."""
        return list(self.samples) if self.samples else ([self.last] if self.last is not None else [])

    def pooled_subset(self, step: int) -> GrainSample | None:
        """Rows 0, ``step``, 2 ``step``, ... of :attr:`pooled` (per iteration, then joined)."""
        if not self.samples or "pooled" in self.__dict__:
            return None if self.pooled is None else self.pooled.subset(slice(0, self.pooled.n, step))
        parts, offset = [], 0
        for g in self.samples:
            parts.append(g.subset(slice(-offset % step, g.n, step)))
            offset += g.n
        return type(parts[0]).concatenate(parts)

    def pooled_mean_loads(self) -> tuple[float, float]:
        """:meth:`GrainSample.mean_loads` of :attr:`pooled` (every grain counts once)."""
        if not self.samples or "pooled" in self.__dict__:
            return self.pooled.mean_loads()
        n = np.array([g.n for g in self.samples], float)
        loads = np.array([g.mean_loads() for g in self.samples])
        return float(n @ loads[:, 0] / n.sum()), float(n @ loads[:, 1] / n.sum())


class FixedPointDriver:
    """Run ``solver`` to its fixed point.

    Parameters
    ----------
    solver : Solver
        The contract of :class:`edwards_full.solver.Solver`: ``initial_state``, ``step``,
        ``coarse_candidates`` / ``set_candidates`` (a coarse burn-in), ``supports_extrapolation`` /
        ``extrapolate`` (Aitken jumps).
    config : SolverConfig
    progress : callable, optional
        ``progress(iteration, history)`` after every iteration (the CLI's display).
    checkpoint : callable, optional
        ``checkpoint(iteration, state, history, driver)``; called every ``checkpoint_every``
        iterations so a long run can resume.
    """

    def __init__(self, solver, config, progress: Callable | None = None,
                 checkpoint: Callable | None = None, checkpoint_every: int = 5) -> None:
        self.solver, self.config = solver, config
        self.progress, self.checkpoint, self.checkpoint_every = progress, checkpoint, checkpoint_every

    def run(self, start, rng: np.random.Generator, state=None, history: dict | None = None,
            resume: dict | None = None) -> DriverResult:
        """Iterate from ``start`` (or ``state``) to the fixed point.

        ``history`` and ``resume`` (the driver's own state, as passed to the checkpoint callback) continue
        a checkpointed run: the iterations are counted from the run's start (``max_iter`` and ``min_iter``
        are the whole run's), the residuals compare with the laws before the checkpoint, and the
        convergence streak and burn-in phase carry on, so a resumed run is the uninterrupted one.
        """
        cfg = self.config
        edges = residual_grid()
        hist: dict[str, list] = history if history is not None else {}
        keys = ("residual", "residual_lag", "noise_floor", "ess", "ess_global", "lambda_x", "lambda_y",
                "mean_w_x", "mean_w_y", "wall_time")
        for k in keys:
            hist.setdefault(k, [])
        hist.setdefault("extrapolation", [0.0] * len(hist["residual"]))  # histories from before it existed
        hist.setdefault("candidates", [float(cfg.k)] * len(hist["residual"]))
        # coarse burn-in (full solver): a stage on fewer grains or candidates until the residual nears its
        # noise floor, then all grains at config.k for good; only iterations of that last stage count
        # towards convergence and pooling
        coarse_k = int(self.solver.coarse_candidates)
        n_all = int(cfg.n_grains)  # every grain a step takes (a mix's too: its statics hold only its z = 4 grains)
        coarse_n = int(getattr(self.solver, "coarse_grains", n_all))
        hist.setdefault("grains", [float(n_all)] * len(hist["residual"]))
        # a burn-in on fewer grains (at the burn-in's k) takes the place of the one on all grains
        stages = [(coarse_n, coarse_k)] if coarse_n < n_all or coarse_k < cfg.k else []
        stages.append((n_all, cfg.k))
        final = stages[-1]
        done = [(int(n_), int(k_)) for n_, k_ in zip(hist["grains"], hist["candidates"])]
        stage = len(stages) - 1 if final in done else max([stages.index(d) for d in done if d in stages] or [0])
        t0 = time.perf_counter() - (hist["wall_time"][-1] if hist["wall_time"] else 0.0)
        if state is None:
            state = self.solver.initial_state(start, rng)
        laws: list[np.ndarray] = []
        samples: list[GrainSample] = []
        streak_samples: list[GrainSample] = []  # the current streak's samples (pool_streak)
        sample = None
        streak, converged_at, status, message = 0, None, "not-converged", ""
        if resume is not None:
            laws = [np.asarray(p, float) for p in resume.get("laws", [])]
            streak, converged_at = int(resume.get("streak", 0)), resume.get("converged_at")
            if "stage" in resume:
                stage = int(resume["stage"])
            elif "coarse" in resume:  # a checkpoint from before the stages: the k burn-in or not
                stage = 0 if resume["coarse"] else len(stages) - 1
        it0 = len(hist["residual"])
        try:
            for it in range(it0, cfg.max_iter + cfg.n_avg):
                previous = state
                n_now, k_now = stages[stage]
                coarse = stage < len(stages) - 1
                self.solver.set_candidates(k_now)
                if hasattr(self.solver, "set_grains"):
                    self.solver.set_grains(n_now)
                state, sample, diag = self.solver.step(state, rng)
                pf, pf_even, pf_odd = _pf_and_halves(sample, edges)
                floor = _l1(pf_even, pf_odd, edges) / np.sqrt(2)
                first = not laws  # no earlier law to compare with (the run's first iteration)
                r1 = _l1(pf, laws[-1], edges) if laws else float("nan")
                rlag = _l1(pf, laws[-cfg.lag], edges) if len(laws) >= cfg.lag else float("nan")
                laws.append(pf)
                del laws[:-cfg.lag]  # the residuals look back at most lag iterations
                jump = 0.0
                if converged_at is None and cfg.accelerate and self.solver.supports_extrapolation:
                    # a residual across the end of a burn-in stage holds the change of k or grains: not clean
                    cands = list(zip(hist["candidates"] + [float(k_now)], hist["grains"] + [float(n_now)]))
                    marks = [e if cands[i] == cands[i + 1] else 1.0 for i, e in enumerate(hist["extrapolation"])]
                    jump = aitken_factor(hist["residual"] + [r1], hist["noise_floor"] + [floor], marks)
                mean_w_x, mean_w_y = sample.mean_loads()
                row = dict(residual=r1, residual_lag=rlag, noise_floor=floor, mean_w_x=mean_w_x, mean_w_y=mean_w_y,
                           wall_time=time.perf_counter() - t0, extrapolation=jump, candidates=float(k_now),
                           grains=float(n_now), **diag)
                n_before = len(hist["residual"])
                for k, v in row.items():
                    hist.setdefault(k, [np.nan] * n_before).append(v)
                bad = [k for k in ("residual", "noise_floor", "mean_w_x", "mean_w_y") if not np.isfinite(row[k])
                       and not (k == "residual" and first)]
                if bad or not np.all(np.isfinite(pf)):
                    raise FloatingPointError(f"non-finite {', '.join(bad) or 'P_f'} at iteration {it}")
                if jump > 0:  # burn-in only: the convergence test below sees plain iterations again
                    state = self.solver.extrapolate(previous, state, jump)
                if self.progress is not None:
                    self.progress(it, hist)
                # iterations of this stage, this one included (the lag residual of a later stage must
                # not reach back into the one before: its laws hold another k or another noise)
                in_stage = _run_length(hist["grains"], hist["candidates"])
                switch = COARSE_SWITCH if k_now < cfg.k else GRAINS_SWITCH
                if coarse and ((np.isfinite(rlag) and (stage == 0 or in_stage > cfg.lag)
                                and r1 <= switch[0] * floor and rlag <= switch[1] * floor)
                               or it + 1 >= cfg.max_iter // 2):
                    stage = len(stages) - 1 if it + 1 >= cfg.max_iter // 2 else stage + 1  # from the next on
                stop = False
                if converged_at is None:
                    ok = (it + 1 >= cfg.min_iter and np.isfinite(rlag) and jump == 0
                          # r1 and rlag compare iterations of the last stage (all grains, config.k) only
                          and not coarse and in_stage > cfg.lag
                          and r1 <= cfg.tol * floor and rlag <= cfg.tol * floor)
                    streak = streak + 1 if ok else 0
                    if cfg.pool_streak:  # the streak's iterations passed the test: plain, at the fixed point
                        streak_samples = (streak_samples + [sample])[-cfg.n_avg:] if ok else []
                    if streak >= cfg.n_stable:
                        converged_at = it
                        samples.extend(streak_samples)  # pooled with those after them (pool_streak)
                        stop = len(samples) >= cfg.n_avg
                    elif it + 1 >= cfg.max_iter:
                        stop = True
                else:
                    samples.append(sample)
                    stop = len(samples) >= cfg.n_avg
                # a checkpoint holds everything the next iteration needs (not the pooled grains: none
                # is written while pooling), so that a run resumed from it is this one
                # (nor in a streak whose grains would be pooled: a resumed run could not pool them)
                if self.checkpoint is not None and (it + 1) % self.checkpoint_every == 0 and not samples \
                        and not streak_samples:
                    self.checkpoint(it, state, hist, dict(laws=laws, streak=streak, converged_at=converged_at,
                                                          stage=stage))
                if stop:
                    break
        except KeyboardInterrupt:
            status, message = "interrupted", "interrupted by the user; the result holds the iterations so far"
        except (FloatingPointError, ValueError, np.linalg.LinAlgError, RuntimeError) as err:
            partial = DriverResult(state, sample, hist, False, None, "failed", str(err), _contraction(hist))
            raise SolverFailure(f"solve failed at iteration {len(hist['residual']) - 1}: {err}", partial) from err
        if status != "interrupted":
            if converged_at is not None:
                status = "converged"
                message = f"converged at iteration {converged_at}; pooled {len(samples)} iterations"
            else:
                status = "not-converged"
                r, fl = hist["residual"][-1], hist["noise_floor"][-1]
                message = (f"not converged after {cfg.max_iter} iterations: last residual {r:.4g}, "
                           f"lag residual {hist['residual_lag'][-1]:.4g}, noise floor {fl:.4g} "
                           f"(need <= {cfg.tol} x floor)")
                warnings.warn(message, NonConvergenceWarning, stacklevel=2)
        return DriverResult(state, sample, hist, converged_at is not None and status == "converged",
                            converged_at, status, message, _contraction(hist), samples)


#: the coarse burn-in ends once the residual and the lag residual are at most these many noise floors
#: (the lag residual sees the slow mode, which a one-step residual near the floor does not)
COARSE_SWITCH = (2.0, 3.0)
#: the same for a burn-in on fewer grains at config.k: its fixed point is the last stage's, so it runs
#: until its own residuals pass the convergence test's bound (``tol`` = 1.5 floors, the default), each
#: of its iterations costing the fraction of grains it steps
GRAINS_SWITCH = (1.5, 1.5)

#: Aitken extrapolation: contraction rates accepted, their agreement, distance above the floor, largest jump
AITKEN_RATE = (0.5, 0.95)
AITKEN_AGREE = 0.1
AITKEN_ABOVE_FLOOR = 3.0
AITKEN_MAX_JUMP = 5.0


def _run_length(*columns) -> int:
    """How many of the last rows the history's ``columns`` hold the same values in (the current stage's)."""
    rows = list(zip(*columns))
    n = 0
    while n < len(rows) and rows[-1 - n] == rows[-1]:
        n += 1
    return n


def _clean(ext, i: int) -> bool:
    """Residual ``i`` compares two plain iterations (no extrapolation after iteration ``i - 1``)."""
    return i >= 1 and not (i - 1 < len(ext) and ext[i - 1] > 0)


def aitken_factor(residual, floor, ext) -> float:
    """Jump factor c = mu / (1 - mu) for the iteration just done, or 0 for none.

    ``residual`` and ``floor`` run to the current iteration i; ``ext`` (the jumps made)
    to i - 1.  The contraction rate mu is measured from the excess of the residual over
    the noise floor on the last three residuals, which must all compare plain
    iterations: two successive ratios in :data:`AITKEN_RATE` that agree to
    :data:`AITKEN_AGREE`, the residual :data:`AITKEN_ABOVE_FLOOR` times above the floor.
    Near the floor the ratio is noise, and a jump would amplify it: none is made.
    """
    i = len(residual) - 1
    if i < 3 or not all(_clean(ext, j) for j in (i, i - 1, i - 2)):
        return 0.0
    r = np.asarray(residual[i - 2:i + 1], float)
    f = np.asarray(floor[i - 2:i + 1], float)
    if not (np.all(np.isfinite(r)) and np.all(np.isfinite(f))) or r[-1] < AITKEN_ABOVE_FLOOR * f[-1]:
        return 0.0
    e = r - f
    if np.any(e <= 0):
        return 0.0
    rho1, rho2 = e[1] / e[0], e[2] / e[1]
    lo, hi = AITKEN_RATE
    if not (lo <= rho1 <= hi and lo <= rho2 <= hi and abs(rho1 - rho2) <= AITKEN_AGREE):
        return 0.0
    mu = float(np.sqrt(rho1 * rho2))
    return min(mu / (1.0 - mu), AITKEN_MAX_JUMP)


def _contraction(hist: dict) -> float:
    r = np.asarray(hist.get("residual", []), float)
    fl = np.asarray(hist.get("noise_floor", []), float)
    ext = hist.get("extrapolation", [])
    if r.size < 4:
        return float("nan")
    excess = r - fl
    ratios = [excess[i] / excess[i - 1] for i in range(2, r.size)
              if excess[i - 1] > 2 * fl[i - 1] and excess[i] > 0 and np.isfinite(excess[i - 1])
              and _clean(ext, i) and _clean(ext, i - 1)]
    return float(np.median(ratios)) if ratios else float("nan")
