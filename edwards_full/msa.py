"""The Mean Structure Transport Equation (MSTE), Sec. II.F of the paper.

Under the MSA the structure factor is the density of *attempted* loads,
Ῡ ∝ P*_2w(w_x, w_y), that random contacts of the current population place on
a grain's hemispheres:

- method 1 (Eq. method1): w_x from two independent contacts' |F cos θ|, w_y
  from two other contacts' |F sin θ|, so P*_2w = P*_wx P*_wy;
- method 2 (Eq. method2): w_x and w_y share one contact (three contacts).

A pool of attempted loads is drawn each iteration.  Under the exact protocol
every grain keeps its angles and draws its load from the pool restricted to
its own stable interval of s, i.e. from p(w | θ) ∝ P*_2w(w) Ψ(w, θ): the pool is
sorted by s and each grain picks a uniform (or tilted) element between the
two ends of its interval, so no rejection loop is needed.  Under the paper
protocol attempted angles (weighted toward the quadrant edges, tuned each
iteration so that the stable grains' collapsed P_θ is flat) and attempted
loads are drawn together and unstable grains are discarded.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import kernels
from .config import SolverConfig
from .density import DensityEstimate, estimate_density
from .fabric import angle_density, sample_fabric
from .population import GrainSample
from .scene import Scene
from .solver import (RESCALE_NEEDS_ISOTROPIC_STRESS, Rule, Solver, StoredLaw, burn_in_grains, make_statics,
                     stress_control)
from .start import draw_start_forces
from .statics import GrainStatics
from .stress import solve_tilt

__all__ = ["MSASolver", "MSAState", "make_statics"]


@dataclass
class MSAState:
    """The contact population behind the next pool: folded Cartesian components.

    Attributes
    ----------
    X, Y : ndarray, shape (m,)
        |F cos θ| and |F sin θ| of every contact.
    lam : ndarray, shape (2,)
        Current Lagrange multipliers (zeros under flat rescaling).
    q_log : ndarray or None
        Paper protocol: log of the attempted-angle weight per reduced-angle bin.
    """

    X: np.ndarray
    Y: np.ndarray
    lam: np.ndarray
    q_log: np.ndarray | None = None

    @classmethod
    def from_contacts(cls, F: np.ndarray, theta: np.ndarray, lam: np.ndarray,
                      q_log: np.ndarray | None = None) -> "MSAState":
        """The population of contacts with forces ``F`` at angles ``theta`` (flat, same length)."""
        return cls(np.abs(F * np.cos(theta)), np.abs(F * np.sin(theta)), lam, q_log)

    # -- codec (a checkpoint's part of the state; :func:`edwards_full.io.write_checkpoint`) --
    def to_checkpoint(self) -> tuple[dict, dict]:
        data = {"X": ("contact", self.X), "Y": ("contact", self.Y)}
        if self.q_log is not None:
            data["q_log"] = ("q_bin", self.q_log)
        return data, {}

    @classmethod
    def from_checkpoint(cls, ds, lam: np.ndarray) -> "MSAState":
        return cls(ds["X"].values, ds["Y"].values, lam, ds["q_log"].values if "q_log" in ds else None)


class MSASolver(Solver):
    """One iteration of the MSTE, methods 1 and 2, exact or paper protocol.

    Parameters
    ----------
    scene : Scene
    config : SolverConfig
        ``config.method`` is ``"msa-1"`` or ``"msa-2"``.
    statics : GrainStatics
        The grains (exact protocol) or the bank of attempted angles (paper).
    """

    rules = (
        Rule(lambda scene, cfg: cfg.method in ("msa-1", "msa-2"),
             lambda scene, cfg: f"MSASolver needs method msa-1 or msa-2, got {cfg.method}"),
        Rule(lambda scene, cfg: scene.symmetry().reflection_symmetric,
             lambda scene, cfg: "the MSTE here pools contacts by the reflections x -> -x, y -> -y; this scene "
                                f"(symmetry {scene.symmetry().level!r}) lacks them. Use --method full."),
        RESCALE_NEEDS_ISOTROPIC_STRESS,
        Rule(lambda scene, cfg: scene.protocol != "paper" or stress_control(cfg, scene.symmetry()) == "rescale",
             lambda scene, cfg: "the paper protocol is implemented with flat rescaling (isotropic stress) only"),
    )
    state_type = MSAState

    n_q_bins = 32

    def __init__(self, scene: Scene, config: SolverConfig, statics: GrainStatics,
                 rng: np.random.Generator | None = None) -> None:
        self.check(scene, config)
        self.scene, self.config, self.statics = scene, config, statics
        #: grains of the next step: all, or the first ones during a burn-in on fewer (the driver)
        self.n_active = config.n_grains
        self.symmetry = scene.symmetry()
        self.shared_contact = config.method == "msa-2"
        self.control = stress_control(config, self.symmetry)
        self.target = np.array([scene.stress.w_x, scene.stress.w_y])
        self.paper = scene.protocol == "paper"
        #: whether the last multipliers met the target (Newton on the dual)
        self.tilt_reached = True
        self._acceptance = 0.3
        if self.paper:
            red = self.symmetry.reduce(statics.theta)  # (B, 4)
            period = self.symmetry.period
            self._bank_bins = np.clip((red / period * self.n_q_bins).astype(np.intp), 0, self.n_q_bins - 1)
            centers = (np.arange(self.n_q_bins) + 0.5) / self.n_q_bins * period
            self._target_theta = angle_density(scene.fabric, centers)
            self._target_theta /= self._target_theta.mean()

    def solver_state(self) -> dict:
        """The measured acceptance of the paper protocol's draws (it sizes the next batch of draws)."""
        return {"acceptance": float(self._acceptance)}

    def restore_solver_state(self, saved: dict) -> None:
        self._acceptance = float(saved.get("acceptance", self._acceptance))

    # -- state -------------------------------------------------------------
    def initial_state(self, start: "str | GrainSample | StoredLaw", rng: np.random.Generator) -> MSAState:
        """Start from a named force law (independent contacts), a previous population, or a stored
        law (forces drawn from it at the grains' angles; multipliers from zero)."""
        q_log = np.log(self._target_theta) if self.paper else None
        if isinstance(start, GrainSample):
            F, theta, w = start.contacts()
            if start.k > 1:  # weighted candidates: resample one per grain first
                F, theta, w = start.resample(rng).contacts()
            return MSAState.from_contacts(F, theta, np.zeros(2), q_log)
        if not isinstance(start, str):  # a stored law
            theta = self.statics.theta if not self.paper else self.statics.theta[:self.config.n_grains]
            return MSAState.from_contacts(start.density.sample_at(theta, rng), theta.ravel(), np.zeros(2), q_log)
        n = self.config.n_grains
        theta = sample_fabric(self.scene.fabric, n, rng).ravel()
        mean_F = 0.39 * self.target.sum()  # the paper's <F> = 0.39 at t = 1
        F = draw_start_forces(start, 4 * n, mean_F, rng)
        return MSAState.from_contacts(F, theta, np.zeros(2), q_log)

    def law_state(self, law: StoredLaw, rng: np.random.Generator) -> MSAState:
        """Contacts drawn from the stored law at the grains' angles, at the law's own multipliers."""
        theta = self.statics.theta
        return MSAState.from_contacts(law.density.sample_at(theta, rng), theta.ravel(), np.array(law.lam, float),
                                      np.log(self._target_theta) if self.paper else None)

    def grain_factor_weights(self, state: MSAState) -> np.ndarray | None:
        return self.bank_weights(state)

    def density(self, state: MSAState, sample: GrainSample) -> DensityEstimate:
        """The MSTE keeps contacts, not a law: P(F | theta) estimated from the solution's grains."""
        F, theta, w = sample.contacts()
        sym = self.symmetry
        return estimate_density(F, sym.reduce(theta), w, sym, grid=self.config.grid)

    # -- the pool of attempted loads ------------------------------------------
    def attempted_loads(self, state: MSAState, m: int,
                        rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Draw ``m`` attempted loads by method 1 or 2: (w_x, w_y, s, w_x + w_y), each (m,).

        The contacts come from counter streams keyed by one draw of ``rng``
        (:func:`edwards_full.kernels.msa_pool`: one parallel pass, the same numbers on the numpy path).
        """
        key = int(rng.integers(0, 2 ** 63))
        return kernels.msa_pool(state.X, state.Y, m, key, self.shared_contact)

    # -- one iteration -----------------------------------------------------------
    def step(self, state: MSAState, rng: np.random.Generator, *, estimate: bool = True,
             solve_lambda: bool = True) -> tuple[MSAState, GrainSample, dict]:
        """One iteration; ``solve_lambda=False`` keeps ``state.lam`` (fresh grains of a converged law).

        ``estimate`` is accepted for the contract: the next population costs no random numbers."""
        cfg = self.config
        n = self.n_active  # all grains, or the first ones in a burn-in on fewer (the driver)
        m = cfg.pool_factor * n
        w_x, w_y, s_pool, tsum = self.attempted_loads(state, m, rng)
        order = kernels.sort_order(s_pool, -1.0, 1.0)  # s = (w_x - w_y) / (w_x + w_y) lies in [-1, 1]
        s_pool, tsum = s_pool[order], tsum[order]
        if self.control == "tilt":  # only the tilt reads the loads themselves
            w_x, w_y = w_x[order], w_y[order]
        diag: dict = {}
        lam = state.lam
        q_log = None
        if self.paper:
            statics, j, q_log = self._paper_grains(state, s_pool, rng)
            diag["starved_fraction"] = 0.0
        else:
            statics = self.statics if n == self.statics.n else self._prefix(n)
            lo, hi = self._interval_bounds(s_pool, n)
            starved = hi <= lo
            diag["starved_fraction"] = float(starved.mean())
            # an interval narrower than the pool's spacing: take the nearest attempted load
            hi = np.where(starved, np.minimum(lo + 1, m), hi)
            lo = np.where(starved, np.maximum(hi - 1, 0), lo)
            if self.control == "tilt":
                if solve_lambda:
                    lam = self._solve_lambda(lam, w_x, w_y, lo, hi)
                logw = -(lam[0] * w_x + lam[1] * w_y)
                cw = np.concatenate([[0.0], np.cumsum(np.exp(logw - logw.max()))])
                u = cw[lo] + rng.random(n) * (cw[hi] - cw[lo])
                j = np.clip(np.searchsorted(cw, u, side="right") - 1, lo, hi - 1)
            else:
                j = lo + np.minimum((rng.random(n) * (hi - lo)).astype(np.intp), hi - lo - 1)
        # a starved grain took the nearest attempted load: pull its s onto its interval's edge
        s, t = np.clip(s_pool[j], statics.s_lo, statics.s_hi), tsum[j]
        if self.control == "rescale":
            growth = t.mean() / self.target.sum()
            t = t / growth
            diag["growth"] = float(growth)
        sample = GrainSample(statics, s[:, None], t[:, None], np.ones((n, 1)))
        if self.paper:
            F, theta, _ = sample.contacts()
            new = MSAState.from_contacts(F, theta, lam, q_log)
        else:  # the grains keep their angles: |cos|, |sin| once per solve (|F c| = |F| |c|: the same numbers)
            F = np.abs(statics.forces(s[:, None], t[:, None])[:, 0, :])
            ac, as_ = (a[:n] for a in self._abs_trig())
            new = MSAState((F * ac).ravel(), (F * as_).ravel(), lam, q_log)
        diag.update(lambda_x=float(lam[0]), lambda_y=float(lam[1]), ess=1.0, ess_global=1.0,
                    tilt_reached=float(self.tilt_reached))
        return new, sample, diag

    def _interval_bounds(self, s_pool: np.ndarray, n: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """searchsorted(s_pool, s_lo, 'left') and (s_pool, s_hi, 'right') of the first ``n`` grains (default
        all), shape (n,).

        The queries go in ascending order (the grains' orders, fixed for the solve): a sorted
        search stays in cache, 10 times faster than 250 000 random binary searches in 10^6, and
        compiled it is one merge pass of the two (:func:`edwards_full.kernels.sorted_search`).
        """
        n = self.statics.n if n is None else n
        st = self.statics if n == self.statics.n else self._prefix(n)
        orders = getattr(self, "_bound_orders", None)
        if orders is None or orders[0] != n:
            o_lo, o_hi = np.argsort(st.s_lo), np.argsort(st.s_hi)
            self._bound_orders = orders = (n, o_lo, st.s_lo[o_lo], o_hi, st.s_hi[o_hi])
        _, o_lo, lo_sorted, o_hi, hi_sorted = orders
        return (kernels.sorted_search(s_pool, lo_sorted, o_lo, "left"),
                kernels.sorted_search(s_pool, hi_sorted, o_hi, "right"))

    # -- a burn-in on the first grains (the driver's stage; exact protocol only) -------------------
    @property
    def coarse_grains(self) -> int:
        n = self.config.n_grains
        return n if self.paper else burn_in_grains(n, self.config.burn_in_grains)

    def set_grains(self, n: int) -> None:
        self.n_active = int(n)

    def _prefix(self, n: int) -> GrainStatics:
        """The first ``n`` grains (views; kept for the stage)."""
        if getattr(self, "_prefix_statics", None) is None or self._prefix_statics.n != n:
            self._prefix_statics = self.statics.subset(slice(0, n))
        return self._prefix_statics

    def _abs_trig(self) -> tuple[np.ndarray, np.ndarray]:
        """|cos theta|, |sin theta| of the grains' contacts, shape (n, 4) (exact protocol: fixed)."""
        if getattr(self, "_trig", None) is None:
            th = self.statics.theta
            self._trig = (np.abs(np.cos(th)), np.abs(np.sin(th)))
        return self._trig

    # -- exponential tilting ------------------------------------------------------
    def _solve_lambda(self, lam0, w_x, w_y, lo, hi):
        def moments(lam):
            logw = -(lam[0] * w_x + lam[1] * w_y)
            shift = logw.max()
            e = np.exp(logw - shift)
            cols = np.stack([e, e * w_x, e * w_y, e * w_x * w_x, e * w_x * w_y, e * w_y * w_y])
            c = np.concatenate([np.zeros((6, 1)), np.cumsum(cols, axis=1)], axis=1)
            seg = c[:, hi] - c[:, lo]  # (6, n)
            z = seg[0]
            mx, my = seg[1] / z, seg[2] / z
            cxx, cxy, cyy = seg[3] / z - mx * mx, seg[4] / z - mx * my, seg[5] / z - my * my
            mean = np.array([mx.mean(), my.mean()])
            cov = np.array([[cxx.mean(), cxy.mean()], [cxy.mean(), cyy.mean()]])
            with np.errstate(divide="ignore"):
                D = float(np.mean(np.log(z / (hi - lo)))) + shift
            return D, mean, cov

        lam, self.tilt_reached = solve_tilt(moments, tuple(self.target), tuple(lam0))
        return lam

    # -- paper protocol: angles and loads together, keep the stable ones -------------
    def _paper_grains(self, state: MSAState, s_pool: np.ndarray, rng: np.random.Generator):
        n = self.config.n_grains
        bank = self.statics
        q_log = state.q_log
        logq = q_log[self._bank_bins].sum(axis=1)
        cq = np.cumsum(np.exp(logq - logq.max()))
        cq /= cq[-1]
        chosen, loads, have = [], [], 0
        while have < n:
            m = int(1.5 * (n - have) / self._acceptance) + 256
            b = np.minimum(np.searchsorted(cq, rng.random(m)), bank.n - 1)
            j = rng.integers(0, s_pool.size, size=m)
            s_try = s_pool[j]
            ok = (bank.s_lo[b] <= s_try) & (s_try <= bank.s_hi[b])
            chosen.append(b[ok])
            loads.append(j[ok])
            have += int(ok.sum())
            self._acceptance = max(float(ok.mean()), 0.01)
        idx = np.concatenate(chosen)[:n]
        j = np.concatenate(loads)[:n]
        statics = bank.subset(idx)
        # tune the attempted-angle weights toward the target collapsed P_theta
        counts = np.bincount(self._bank_bins[idx].ravel(), minlength=self.n_q_bins).astype(float)
        p_theta = counts / counts.mean()
        q_new = q_log + 0.8 * (np.log(self._target_theta) - np.log(np.maximum(p_theta, 1e-3)))
        q_new -= q_new.mean()
        return statics, j, q_new

    def bank_weights(self, state: MSAState) -> np.ndarray | None:
        """Paper protocol: weight of each bank draw (attempted-angle law), shape (B,)."""
        if not self.paper:
            return None
        logq = state.q_log[self._bank_bins].sum(axis=1)
        return np.exp(logq - logq.max())

