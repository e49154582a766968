"""The full transport solver: the exact structure factor, no MSA.

From Eq. (transport), with the square root inside the delta-function integral,
a grain with fixed angles θ has the load law

    p(w | θ) ∝ Π_β P_Fθ(F_β(w, θ), θ_β)^{1/2} Ψ(w, θ) e^{-λ·w}

(θ-only factors such as 1/|det A(θ)| cancel under the exact protocol).  Each
iteration gives every grain ``k`` candidate loads: s uniform on the grain's
stable interval (independent draws, which the jackknife correction of the
weights assumes; ``stratify`` stratifies them) and t from a proposal with a
known density; the
weights

    Π_β P(F_β | θ_β)^{1/2} · (t/2) / q(t | s)     (Jacobian d w_x d w_y = (t/2) ds dt)

are normalised *within the grain*, so the fabric stays exactly the scene's.
The weighted contacts of all candidates give the next estimate of P(F | θ).

Proposal.  Along a ray of fixed s every force is proportional to t,
F_β = t g_β(s), so in the exponential tail of P the target in t decays like
exp(-κ t Σ_β g_β / 2), κ the current tail rate.  The default proposal is a
Gamma(2) law in t per candidate with rate ``tail_safety`` times that: shape 2
matches the target's t^1 behaviour at t -> 0 (P(0) is finite), and a
tail_safety < 1 makes the proposal's tail heavier than the target's, so the
weights stay bounded.  A proposal with a lighter tail is detected (the log
weights grow along the largest t) and reported.
"""
from __future__ import annotations

import importlib.util

import warnings
from dataclasses import dataclass, replace

import numpy as np
from scipy import special

from . import kernels
from .config import SolverConfig
from .density import ContactBinner, DensityEstimate, estimate_density
from .errors import (ConfigError, KBiasWarning, OversmoothingWarning, ProposalTailWarning, SceneError,
                     WeightDegeneracyWarning)
from .fixedpoint import residual_grid
from .population import GrainSample
from .proposals import proposal_for
from .scene import Scene, Symmetry
from .solver import (RESCALE_NEEDS_ISOTROPIC_STRESS, Rule, Solver, StoredLaw, burn_in_grains,
                     stress_control)
from .start import draw_start_forces
from .statics import GrainStatics
from .stress import solve_tilt
from .weights import Weights, normalise_log_weights, tilt_log_weights

__all__ = ["FullSolver", "FullState", "ProposalTailWarning", "WeightDegeneracyWarning", "OversmoothingWarning",
           "KBiasWarning", "PILOT_GRAINS", "PILOT_SEED"]

#: grains of the pilot application that fits a stored law's ``mixture`` proposal (:meth:`FullSolver.prepare_law`)
PILOT_GRAINS = 32_768
PILOT_SEED = 20041130


@dataclass
class FullState:
    """The law the next iteration weighs candidates with.

    Attributes
    ----------
    density : DensityEstimate
        Current P(F | θ_reduced).
    lam : ndarray, shape (2,)
        Lagrange multipliers (zeros under flat rescaling).
    t_mean, t_var : float
        Weighted mean and variance of t at the last iteration (for the ``gamma`` proposal).
    u_mean, u_var : float
        Weighted mean and variance of the ray load u = t sum_beta g_beta = sum_beta F_beta
        at the last iteration (for the ``mixture`` proposal; NaN before the first).
    """

    density: DensityEstimate
    lam: np.ndarray
    t_mean: float
    t_var: float
    u_mean: float = float("nan")
    u_var: float = float("nan")

    # -- codec (a checkpoint's part of the state; :func:`edwards_full.io.write_checkpoint`) --
    def to_checkpoint(self) -> tuple[dict, dict]:
        from .io import density_to_checkpoint

        data, attrs = density_to_checkpoint(self.density)
        attrs.update(t_mean=self.t_mean, t_var=self.t_var, u_mean=self.u_mean, u_var=self.u_var)
        return data, attrs

    @classmethod
    def from_checkpoint(cls, ds, lam: np.ndarray) -> "FullState":
        from .io import density_from_checkpoint

        a = ds.attrs
        return cls(density_from_checkpoint(ds), lam, float(a["t_mean"]), float(a["t_var"]),
                   float(a.get("u_mean", np.nan)), float(a.get("u_var", np.nan)))


def _model_symmetry(scene: Scene, config: SolverConfig) -> Symmetry:
    """The scene's symmetry, or ``config.model`` where one is named (at least as large: a rule)."""
    return scene.symmetry() if config.model == "auto" else Symmetry(config.model)


class FullSolver(Solver):
    """One iteration of the full transport recursion.

    Parameters
    ----------
    scene : Scene
        Exact protocol only.
    config : SolverConfig
    statics : GrainStatics
        The ``n_grains`` grains; each keeps its angles throughout.
    """

    rules = (
        Rule(lambda scene, cfg: cfg.k >= 2,
             lambda scene, cfg: f"k = {cfg.k}: with one candidate per grain the self-normalised weight is "
                                "identically 1, so the structure factor drops out and the result is the "
                                "proposal itself; use k >= 2 (default 32)"),
        Rule(lambda scene, cfg: scene.protocol == "exact",
             lambda scene, cfg: "the full solver keeps every grain's angles from the scene's fabric: use the "
                                "exact protocol (the paper protocol applies to the MSTE)"),
        Rule(lambda scene, cfg: cfg.model == "auto" or Symmetry(cfg.model).at_least(scene.symmetry().level),
             lambda scene, cfg: f"model {cfg.model!r} is smaller than this scene's symmetry allows "
                                f"({scene.symmetry().level!r}); it would impose a symmetry the scene lacks"),
        RESCALE_NEEDS_ISOTROPIC_STRESS,
        Rule(lambda scene, cfg: cfg.density_path != "exact" or importlib.util.find_spec("sklearn") is not None,
             lambda scene, cfg: "density_path='exact' (the reference KDE) needs scikit-learn, which is not "
                                "installed: pip install 'edwards_full[exact]' (the default 'binned' path needs "
                                "nothing more)", ConfigError),
    )
    candidate_loads = True
    supports_extrapolation = True
    state_type = FullState

    @classmethod
    def grain_bytes(cls, config: SolverConfig) -> float:
        """Per grain: s, t and the weight of k candidates (24 k bytes) for every iteration held (the current
        one, the n_avg pooled and their concatenation) and the contacts' forces, angles and weights
        (96 k) when the file is built; measured: 12 kB per grain at k = 32 (20 000 against 5 000 grains)."""
        return 24.0 * config.k * (2 * config.n_avg + 2) + 96.0 * config.k + 400.0

    #: exponent of P in the structure factor: the square root of Eq. (transport)
    upsilon_power = 0.5
    #: force bandwidth (units of <F>) above which the estimate is flagged as oversmoothed
    max_bandwidth = 0.25
    _last_bandwidth = None

    def _setup(self, scene: Scene, config: SolverConfig, statics) -> None:
        """What every full-recursion solver sets up (this one and ``full-z``, :mod:`edwards_full.zfull`):
        the checks, the k warning, the symmetry model, the stress control and the target loads."""
        self.check(scene, config)
        if config.k < 8:
            warnings.warn(KBiasWarning(
                f"k = {config.k} candidates per grain: the self-normalised weights' ratio bias moves the fixed "
                "point (measured on the paper's scene at 250 000 grains: L1(P_f) 0.008 from k = 128 at "
                "k = 4, 0.003 at k = 8, against a seed spread of 0.002); use k >= 16"), stacklevel=4)
        self.scene, self.config, self.statics = scene, config, statics
        #: candidates per grain of the next step: ``config.k``, or fewer during a coarse burn-in (the driver)
        self.k_active = config.k
        self.symmetry = sym = _model_symmetry(scene, config)
        self.control = stress_control(config, sym)
        #: whether the last multipliers met the target (the tilt's root or Newton's)
        self.tilt_reached = True
        self._warned_tail = self._warned_bw = self._warned_ess = False
        # x and y not equivalent: the ratio by a 1-D tilt, the scale by a flat rescale (see step)
        self.hybrid = self.control == "tilt" and sym.level not in ("isotropic", "quarter-mirror")
        self.target = np.array([scene.stress.w_x, scene.stress.w_y])

    def __init__(self, scene: Scene, config: SolverConfig, statics: GrainStatics,
                 rng: np.random.Generator | None = None) -> None:
        self._setup(scene, config, statics)
        ok = statics.stable
        if not ok.all():
            singular = int(np.sum(~ok & (np.abs(statics.c).sum(axis=1) == 0)))
            why = (f" ({singular} with a singular load map: three contacts in one quadrant, possible for an "
                   "exclusion below pi/4)" if singular else "")
            raise SceneError(f"{(~ok).sum()} of {ok.size} grains have no stable interval{why}; the full solver "
                             "needs every grain stable: use the MSTE (--method msa-1) or a larger exclusion")
        self._theta_red = self.symmetry.reduce(statics.theta)  # (n, 4)
        self._width = statics.width  # (n,): a property, computed once here
        self._grains: kernels.FixedGrains | None = None  # what the passes read (made on the first step)
        #: grains of the next step: all, or the first ones during a burn-in on fewer grains (the driver)
        self.n_active = statics.n
        self._prefix = None  # (n_active, statics, FixedGrains) of a prefix of the grains
        #: the proposal of the candidates' t (:mod:`edwards_full.proposals`)
        self.proposal = proposal_for(config)

    # -- state -------------------------------------------------------------------
    def _estimate(self, F, theta_red, w, previous: DensityEstimate | None = None, rows=None) -> DensityEstimate:
        cfg = self.config
        new = estimate_density(F, theta_red, w, self.symmetry, grid=cfg.grid,
                               bandwidth_factor=cfg.bandwidth_factor, path=cfg.density_path, rows=rows)
        if previous is None or cfg.damping >= 1.0:
            return new
        return _mix(previous, new, cfg.damping)

    def initial_state_from_contacts(self, F: np.ndarray, theta: np.ndarray, w: np.ndarray | None) -> FullState:
        """Start from given contacts (forces, angles, weights; flattened)."""
        dens = self._estimate(F, self.symmetry.reduce(theta), w)
        t = self.target.sum()
        return FullState(dens, np.zeros(2), t, t * t / 4)

    def initial_state(self, start: "str | GrainSample | StoredLaw", rng: np.random.Generator) -> FullState:
        """From a named start law (independent contacts at the grains' angles), a solution's grains,
        or a stored law (as it is on this solver's grid; else re-estimated from forces drawn from it)."""
        if not isinstance(start, (str, GrainSample)):
            return self._state_from_stored(start, rng)
        if isinstance(start, GrainSample):
            F, theta, w = start.contacts()
            dens = self._estimate(F, self.symmetry.reduce(theta), w)
            t, wt = start.t.ravel(), start.weight.ravel()
        else:
            n = self.statics.n
            mean_F = 0.39 * self.target.sum()  # the paper's <F> = 0.39 at t = 1
            F = draw_start_forces(start, 4 * n, mean_F, rng)
            dens = self._estimate(F, self._theta_red.ravel(), None)
            t, wt = np.full(n, self.target.sum()), np.ones(n)
        tm = float(np.average(t, weights=wt))
        tv = float(np.average((t - tm) ** 2, weights=wt)) or tm * tm / 4
        return FullState(dens, np.zeros(2), tm, tv)

    def _state_from_stored(self, law: StoredLaw, rng: np.random.Generator) -> FullState:
        dens, grid = law.density, self.config.grid
        if dens.symmetry.level != self.symmetry.level or dens.log_cond.shape[1] != grid.n_x \
                or (dens.n_theta != grid.n_theta and dens.symmetry.level != "isotropic"):
            # re-estimate on this solver's grid from forces drawn from the stored law
            theta = self.statics.theta
            return self.initial_state_from_contacts(dens.sample_at(theta, rng), theta.ravel(), None)
        t = law.t_mean if np.isfinite(law.t_mean) else float(self.target.sum())
        tv = law.t_var if np.isfinite(law.t_var) else t * t / 4
        return FullState(dens, np.array(law.lam, dtype=float), t, tv, law.u_mean, law.u_var)

    def law_state(self, law: StoredLaw, rng: np.random.Generator) -> FullState:
        """The stored law with its own multipliers and proposal moments (fresh grains of a fixed point)."""
        return FullState(law.density, np.array(law.lam, dtype=float), law.t_mean, law.t_var, law.u_mean, law.u_var)

    @classmethod
    def prepare_law(cls, law):
        """Fit the ``mixture`` proposal of a law whose file predates storing its moments.

        One pilot application of the map (:data:`PILOT_GRAINS` grains, a fixed generator): a
        function of the solution only, the same for every chunk and worker of a sampler.
        """
        from dataclasses import replace

        if law.config.proposal != "mixture":  # the ray load's moments mean nothing to another proposal
            return replace(law, u_mean=float("nan"), u_var=float("nan"))
        if np.isfinite(law.u_mean) and np.isfinite(law.u_var) and law.u_var > 0:  # stored by the solve
            return law
        rng = np.random.default_rng(np.random.SeedSequence(PILOT_SEED))
        cfg = law.config.replace(n_grains=PILOT_GRAINS)
        solver = cls(law.scene, cfg, cls.draw_grains(law.scene, cfg, rng))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            new, _, _ = solver.step(FullState(law.density, np.array(law.lam, float), law.t_mean, law.t_var), rng)
        if not (np.isfinite(new.u_mean) and np.isfinite(new.u_var) and new.u_var > 0):
            return law
        return replace(law, u_mean=float(new.u_mean), u_var=float(new.u_var))

    # -- the contract's questions ----------------------------------------------------------------------
    @property
    def coarse_candidates(self) -> int:
        return self.burn_in_k

    def set_candidates(self, k: int) -> None:
        self.k_active = int(k)

    @property
    def coarse_grains(self) -> int:
        """Grains of the burn-in's first stage: ``burn_in_grains`` of them, the first ones (a random subset:
        the grains are independent draws); all where there is none (or a subclass steps otherwise)."""
        n = self.statics.n
        return n if type(self).step is not FullSolver.step else burn_in_grains(n, self.config.burn_in_grains)

    def set_grains(self, n: int) -> None:
        self.n_active = int(n)

    def _view(self, dens: DensityEstimate | None) -> tuple[GrainStatics, "kernels.FixedGrains"]:
        """The statics and pass inputs of the active grains (the first :attr:`n_active`)."""
        if self._grains is None:  # the grid is fixed by config and symmetry; angles never change
            rows = dens.theta_index(self._theta_red)[:, None, :]  # (n, 1, 4)
            self._grains = kernels.FixedGrains(self.statics, self._width, self._theta_red, rows,
                                               np.ascontiguousarray(rows[:, 0, :]))
        n = self.n_active
        if n >= self.statics.n:
            return self.statics, self._grains
        if self._prefix is None or self._prefix[0] != n:  # views of the first n rows: contiguous
            g = self._grains
            st = self.statics.subset(slice(0, n))
            self._prefix = (n, st, kernels.FixedGrains(st, g.width[:n], g.theta_red[:n], g.rows[:n], g.rows2[:n]))
        return self._prefix[1], self._prefix[2]

    def density(self, state: FullState, sample: GrainSample) -> DensityEstimate:
        return state.density

    def solution_attrs(self, state: FullState) -> dict:
        """The proposal state a restart or a sampler needs, and k and the proposal."""
        return {"mean_t": float(state.t_mean), "var_t": float(state.t_var), "u_mean": float(state.u_mean),
                "u_var": float(state.u_var), "k": int(self.config.k), "proposal": self.config.proposal}

    # -- one iteration -----------------------------------------------------------------
    #: contacts per chunk: temporaries of (chunk, k, 4) stay near 4 MB, below the size at which
    #: every allocation is a fresh mapping (page faults cost more than the arithmetic here)
    chunk_contacts = 1 << 19

    @property
    def chunk(self) -> int:
        """Grains per chunk."""
        return max(1024, self.chunk_contacts // (4 * self.k_active))

    @property
    def burn_in_k(self) -> int:
        """Candidates per grain of the coarse burn-in (``config.k`` where there is none)."""
        kb = self.config.burn_in_k
        return kb if 2 <= kb < self.config.k else self.config.k

    def extrapolate(self, old: FullState, new: FullState, c: float) -> FullState:
        """Jump towards the fixed point along the last step: P* ~ P_new + c (P_new - P_old).

        With one slow mode contracting by mu per iteration, c = mu / (1 - mu) lands on
        the fixed point (Aitken's extrapolation); the driver measures mu and calls this.
        Only the law moves; proposal moments and multipliers stay those of ``new``.
        """
        return replace(new, density=_extrapolate_density(old.density, new.density, c))

    def step(self, state: FullState, rng: np.random.Generator, *,
             estimate: bool = True, solve_lambda: bool = True) -> tuple[FullState, GrainSample, dict]:
        """One application of the map.

        Parameters
        ----------
        state : FullState
        rng : numpy.random.Generator
        estimate : bool
            Estimate the next law from the weighted contacts (pass 2).  A sampler
            drawing grains from a converged law needs only the grains: False
            returns ``state`` unchanged as the next state.
        solve_lambda : bool
            Solve the multipliers on these grains (anisotropic stress); False keeps
            ``state.lam``, so fresh grains test whether the law's own lambda gives the
            scene's stress.
        """
        cfg = self.config
        k = self.k_active
        dens = state.density
        st, grains = self._view(dens)
        n = st.n
        own_rows = type(self).normalise is FullSolver.normalise  # a subclass may normalise otherwise (tests)
        params = self.proposal.fused_params(state) if self.control == "rescale" and own_rows else None
        if params is not None:  # the default: one fused pass, counter-based draws (kernels.fused_candidates)
            return self._fused_step(state, rng, params, estimate)
        # pass 1: candidates and their log weights (kernels.candidates_pass, draws by the proposal)
        s, t, G, logw = kernels.candidates_pass(grains, state, self.proposal, rng, k, self.chunk,
                                                cfg.stratify, self.upsilon_power)
        if not np.all(np.isfinite(logw)):
            raise FloatingPointError(f"{np.sum(~np.isfinite(logw))} non-finite log weights")
        lam = state.lam
        if self.control == "tilt":
            w_x, w_y = 0.5 * t * (1 + s), 0.5 * t * (1 - s)
            if solve_lambda and not self.hybrid:
                lam = self._solve_lambda(lam, logw, w_x, w_y)
            elif solve_lambda:
                # the ratio by a 1-D tilt, the scale by a flat rescale below: a 2-D tilt over
                # k candidates per grain would need |lambda| far beyond what k draws resolve
                lam = self._solve_anisotropy(lam, logw, w_x, w_y)
            tilt_log_weights(logw, lam, w_x, w_y)
        weights = Weights.from_log(logw, jackknife=cfg.weights == "jackknife",
                                   normaliser=None if own_rows else self.normalise)
        W, ess = weights.w, weights.ess
        diag = dict(ess=float(ess.mean()), ess_min=float(ess.min()), ess_global=float(weights.ess_global),
                    tail_log_weight_slope=_tail_slope(logw, t * G * (0.5 * dens.tail_slope / dens.scale)),
                    tail_rate=float(dens.tail_slope), lambda_x=float(lam[0]), lambda_y=float(lam[1]),
                    tilt_reached=float(self.tilt_reached))
        if weights.jackknifed:
            diag["negative_weight_fraction"] = weights.negative_fraction
        mom = kernels.weighted_moments(W, t, G)  # W t, W t^2, W u, W u^2 (u = t G), per grain
        sample, mom = self._checked_sample(diag, dens, st, s, t, W, mom, self.control == "rescale" or self.hybrid)
        if not estimate:
            return state, sample, diag
        # pass 2: bin the weighted contacts of every candidate
        mean_F = float(mom[2] / 4)
        binner = ContactBinner(self.symmetry, cfg.grid, mean_F)
        kernels.bin_candidates(binner, grains, s, t, W, self.chunk)
        return self._next_state(binner, s, t, W, mean_F, dens, lam, mom), sample, diag

    def _checked_sample(self, diag: dict, dens, st, s, t, W, mom, rescale: bool):
        """Pass 1's end, shared by both steps: the weights checked (warnings), the loads rescaled to the
        target where the stress control rescales (``t`` in place; ``diag["growth"]``), the grain sample."""
        self._last_bandwidth = dens.bandwidth[0]
        self._check_weights(diag)
        if rescale:
            growth = float(mom[0] / self.target.sum())
            t /= growth
            mom = mom / [growth, growth ** 2, growth, growth ** 2]
            diag["growth"] = growth
        return GrainSample(st, s, t, W), mom

    def _next_state(self, binner: ContactBinner, s, t, W, mean_F: float, dens, lam, mom) -> FullState:
        """The next state from the binned contacts: the density (damped), the proposal's moments.

        ``mom``: the weighted means of t, t^2, u, u^2 over the candidates (weights sum to 1 per grain).
        """
        cfg = self.config
        if cfg.density_path == "exact":  # reference path: scikit-learn on every contact (small n only)
            new_dens = self._exact_density(s, t, W, mean_F)
        else:
            new_dens = binner.finish(cfg.bandwidth_factor)
        if cfg.damping < 1.0:
            new_dens = _mix(dens, new_dens, cfg.damping)
        # moments of t and of the ray load u about the mean
        tm, um = float(mom[0]), float(mom[2])
        tv, uv = float(mom[1] - tm * tm), float(mom[3] - um * um)
        return FullState(new_dens, lam, tm, tv, um, uv)

    def _fused_step(self, state: FullState, rng: np.random.Generator, params: tuple,
                    estimate: bool) -> tuple[FullState, GrainSample, dict]:
        """:meth:`step` under a flat rescale with a proposal the fused pass covers.

        Pass 1 and the weights in one pass per grain (:func:`kernels.fused_candidates`), the
        candidates' random numbers from counter streams keyed by one draw of ``rng``, so they depend
        on the candidate's index only; pass 2 bins the next density and the driver's residual
        histogram and sums the mean loads in one pass (:func:`kernels.bin_step`).
        """
        cfg = self.config
        k = self.k_active
        dens = state.density
        st, grains = self._view(dens)
        n = st.n
        key = int(rng.integers(0, 2 ** 63))
        s, t, W, logw, ess, mom, bad = kernels.fused_candidates(
            grains, dens, params, key, k, self.chunk, cfg.stratify, self.upsilon_power,
            cfg.weights == "jackknife")
        if bad:
            raise FloatingPointError(f"{bad} non-finite log weights")
        # the tail diagnostic from about 16 000 evenly strided grains (its top 1 % of 5 x 10^5 candidates)
        sub = slice(0, None, max(1, n // 16_384))
        G_sub = 0.5 * (st.c[sub].sum(axis=1)[:, None] + s[sub] * st.d[sub].sum(axis=1)[:, None])
        diag = dict(ess=float(ess.mean()), ess_min=float(ess.min()), ess_global=float(n / np.sum(1.0 / ess)),
                    tail_log_weight_slope=_tail_slope(logw[sub], t[sub] * G_sub * (0.5 * dens.tail_slope
                                                                                   / dens.scale)),
                    tail_rate=float(dens.tail_slope), lambda_x=float(state.lam[0]), lambda_y=float(state.lam[1]),
                    tilt_reached=float(self.tilt_reached))
        if cfg.weights == "jackknife":
            diag["negative_weight_fraction"] = float(np.count_nonzero(W < 0) / W.size)
        sample, mom = self._checked_sample(diag, dens, st, s, t, W, mom, True)
        if not estimate:
            return state, sample, diag
        mean_F = float(mom[2] / 4)
        binner = ContactBinner(self.symmetry, cfg.grid, mean_F)
        edges = residual_grid()
        sample.pf_halves, wx, wy = kernels.bin_step(binner, grains, s, t, W, self.chunk, edges.size - 1,
                                                    1.0 / (edges[1] - edges[0]))
        sample.loads = (wx, wy)
        return self._next_state(binner, s, t, W, mean_F, dens, state.lam, mom), sample, diag

    def _exact_density(self, s, t, W, mean_F) -> DensityEstimate:
        """The reference path: scikit-learn on every contact (small n only)."""
        cfg = self.config
        st, grains = self._view(None)
        Fc = (t[..., None] * st.ray(s)).ravel()
        shape = (st.n, s.shape[1], 4)
        return estimate_density(Fc, np.broadcast_to(grains.theta_red[:, None, :], shape).ravel(),
                                np.broadcast_to(W[..., None], shape).ravel(), self.symmetry,
                                grid=cfg.grid, bandwidth_factor=cfg.bandwidth_factor, path="exact", scale=mean_F)

    @staticmethod
    def normalise(logw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Weights normalised within each grain (rows), and the per-grain ESS fraction."""
        return normalise_log_weights(logw)

    def _check_weights(self, diag: dict) -> None:
        if diag["tail_log_weight_slope"] > 0 and not self._warned_tail:
            self._warned_tail = True
            warnings.warn(ProposalTailWarning(
                f"proposal tail in t is lighter than the target's: the log weight grows along the largest "
                f"loads (slope {diag['tail_log_weight_slope']:.3f} > 0); the weights have unbounded variance "
                f"and the tail of P_f would come out too steep (proposal {self.config.proposal!r}, "
                f"tail_safety {self.config.tail_safety}); use a heavier proposal"), stacklevel=3)
        h = self._last_bandwidth
        if h is not None and h > self.max_bandwidth and not self._warned_bw:
            self._warned_bw = True
            warnings.warn(OversmoothingWarning(
                f"force bandwidth {h:.3f} <F> exceeds {self.max_bandwidth} <F>: P(F) is smoothed out of shape "
                f"(P(0) up, tail flattened); bandwidth factor {self.config.bandwidth_factor}"), stacklevel=3)
        if diag["ess"] < 0.3 and not self._warned_ess:
            self._warned_ess = True
            warnings.warn(WeightDegeneracyWarning(
                f"importance weights degenerate: mean per-grain ESS {diag['ess']:.3f}, min "
                f"{diag['ess_min']:.3g}, global {diag['ess_global']:.3g} (k = {self.config.k})"), stacklevel=3)

    def _solve_anisotropy(self, lam0, logw, w_x, w_y):
        """The multipliers that give mean(w_x) / mean(w_y) = target ratio (a 1-D monotone root in l).

        ``tilt_form='semidefinite'`` (default): lambda = (max(-l, 0), max(l, 0)), only the load that
        must shrink is penalised, so the tilt never grows along any load (an indefinite tilt grows
        as e^{l F} on a grain whose two opposite contacts lie on the major axis; such a grain's force
        tail is its contacts' tail, so the tail rate of P(F | theta) there can fall by up to l <F> an
        iteration: no fixed point).  ``'antisymmetric'``: lambda = (-l, l).
        """
        from scipy.optimize import brentq

        rho = self.target[0] / self.target[1]
        a = w_x - rho * w_y
        scale = float(np.mean(w_x + w_y))
        semi = self.config.tilt_form == "semidefinite"

        def lam_of(l):
            return np.array([max(-l, 0.0), max(l, 0.0)]) if semi else np.array([-l, l])

        jack = self.config.weights == "jackknife"

        def g(l):
            lx, ly = lam_of(l)
            W, _ = normalise_log_weights(logw - (lx * w_x + ly * w_y))
            if jack:  # the ratio of the weights the contacts get (the 1/k bias moves it by ~1 % at ESS 0.3)
                W = kernels.jackknife_rows(W)
            return -float(np.mean(np.sum(W * a, axis=1))) / scale

        l0 = (lam0[1] - lam0[0]) if semi else -lam0[0]
        # a semidefinite tilt only ever penalises, so it may be strong; an indefinite one is held back
        lim = (50.0 if semi else 10.0) / scale
        lo = hi = float(np.clip(l0, -lim, lim))
        g0 = g(lo)
        step = 0.1 / scale
        # g falls as l grows (the tilt moves weight from w_y to w_x); bracket the root
        while g0 * g(hi) > 0 and abs(hi) < lim:
            hi = float(np.clip(hi + (step if g0 > 0 else -step), -lim, lim))
            step *= 2
        if g0 * g(hi) > 0:
            self.tilt_reached = False
            return lam_of(hi)
        self.tilt_reached = True
        l = lo if g0 == 0 else brentq(g, min(lo, hi), max(lo, hi), xtol=1e-10 / scale)
        return lam_of(l)

    def _solve_lambda(self, lam0, logw, w_x, w_y):
        def moments(lam):
            lw = logw - (lam[0] * w_x + lam[1] * w_y)
            m = lw.max(axis=1, keepdims=True)
            D = float(np.mean(np.log(np.exp(lw - m).sum(axis=1)) + m[:, 0]))
            W, _ = normalise_log_weights(lw)
            mx, my = np.sum(W * w_x, axis=1), np.sum(W * w_y, axis=1)
            cxx = np.sum(W * w_x * w_x, axis=1) - mx * mx
            cxy = np.sum(W * w_x * w_y, axis=1) - mx * my
            cyy = np.sum(W * w_y * w_y, axis=1) - my * my
            return (D, np.array([mx.mean(), my.mean()]),
                    np.array([[cxx.mean(), cxy.mean()], [cxy.mean(), cyy.mean()]]))

        lam, self.tilt_reached = solve_tilt(moments, tuple(self.target), tuple(lam0))
        return lam


def _tail_slope(logw: np.ndarray, z: np.ndarray, q: float = 0.99) -> float:
    """Slope of the log weight against the scaled ray force z over the top 1 % of z.

    With a proposal heavier than the target, log w falls along the tail (slope < 0);
    with a lighter one it grows (slope > 0) and the weights' variance is unbounded.
    """
    z, lw = z.ravel(), logw.ravel()
    # the cut from about 20 000 evenly strided values: a diagnostic needs no exact quantile of 10^7
    cut = np.quantile(z[::max(1, z.size // 20_000)], q)
    sel = z >= cut
    if sel.sum() < 20:
        return float("nan")
    zz, ll = z[sel], lw[sel]
    zc = zz - zz.mean()
    # einsum, not np.dot: no BLAS call per chunk (OpenBLAS's spinning threads cost the sampler a third)
    return float(np.einsum("i,i->", zc, ll - ll.mean()) / np.einsum("i,i->", zc, zc))


def _log_pdf_on_grid(old: DensityEstimate, new: DensityEstimate) -> np.ndarray:
    """log P(F | theta) of ``old`` (inverse force units) at the bin centres of ``new``, shape of its grid."""
    x_new = new.x_centers * new.scale
    return np.stack([old.log_pdf(x_new, np.full_like(x_new, th)) for th in new.theta_centers])


def _extrapolate_density(old: DensityEstimate, new: DensityEstimate, c: float) -> DensityEstimate:
    """Geometric (log-space) extrapolation log p_new + c (log p_new - log p_old), on the new grid.

    Positive by construction; each theta row keeps the new estimate's mass on the grid.
    The tail rate is extrapolated likewise, kept within a factor 2 of the new one.
    """
    log_old = _log_pdf_on_grid(old, new)
    log_new = new.log_cond - np.log(new.scale)
    log_ext = log_new + c * (log_new - log_old)
    log_ext -= special.logsumexp(log_ext, axis=1, keepdims=True) - special.logsumexp(log_new, axis=1, keepdims=True)
    slope = float(np.clip(new.tail_slope + c * (new.tail_slope - old.tail_slope),
                          0.5 * new.tail_slope, 2.0 * new.tail_slope))
    joint = np.exp(log_ext + np.log(new.scale)) * (new.joint.sum(axis=1, keepdims=True) * new.dx)
    return replace(new, log_cond=log_ext + np.log(new.scale), joint=joint, tail_slope=slope)


def _mix(old: DensityEstimate, new: DensityEstimate, alpha: float) -> DensityEstimate:
    """Damped update (1 - alpha) old + alpha new of the conditional density, on the new grid."""
    p_old = np.exp(_log_pdf_on_grid(old, new))
    p_new = np.exp(new.log_cond) / new.scale
    mixed = (1 - alpha) * p_old + alpha * p_new
    log_cond = np.log(np.maximum(mixed * new.scale, 1e-300))
    return replace(new, log_cond=log_cond, tail_slope=(1 - alpha) * old.tail_slope + alpha * new.tail_slope)
