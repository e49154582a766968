r"""The full transport solver for a mix of coordination numbers (method ``full-z``).

The physics is :mod:`edwards_full.cone`'s: a grain with z contacts at angles θ carries forces F in
its cone C(θ) = {F >= 0, A(θ) F = 0}, with the flat measure on the cone times the structure factor
Π_β P(F_β | θ_β)^{1/2} times e^{-λ·w(F)}; with F = u x, u = 1ᵀF and x on the slice polytope
S(θ) (dimension z - 3), the measure is u^{z-3} du dσ(x).  For z = 4 this is the paper's
dw_x dw_y = (t/2) ds dt (checked in :mod:`edwards_full.cone` and tests/test_cone.py).

The map.  Grains keep their z and angles (drawn once: the scene's fabric kind gives the z-contact
law, :attr:`edwards_full.fabric.FabricKind.z_fabric`; the counts per z are n P(z) by largest
remainder, :meth:`edwards_full.zfabric.Coordination.counts`).  Each iteration gives every grain
``k`` candidates F = u x on its own cone: x uniform on the slice (exact: a point for z = 3, the
segment for z = 4, box rejection on the polygon or polytope for z = 5, 6; :meth:`ConeGrains.sample_coords`)
and u from a proposal q_z(u | x) of known density, with the log weight

    (1/2) Σ_β log P(u x_β | θ_β) + (z - 3) log u - log q_z(u | x) - λ·w(u x)

normalised *within the grain* (θ-only factors, the slice's area among them, cancel) and
jackknife-corrected as in :mod:`edwards_full.full`.  All contacts are pooled into the next
P(F | θ), contact-weighted (a z-grain gives z contacts, each with its candidate's weight).  The
multipliers, the stress control (flat rescale of u, or the tilt of :class:`~edwards_full.full.FullSolver`),
the symmetry reduction of P(F | θ) (any level; an isotropic fabric under isotropic stress keeps the
1-D model for any mix), damping, the coarse burn-in and Aitken extrapolation are the full solver's.

Proposal.  In the exponential tail of P every ray's target decays like exp(-κ u / 2) whatever x
and z are (Σ_β x_β = 1), and at u -> 0 it grows like u^{z-3}.  q_z is a Gamma law fitted to the
last iteration's weighted u of the z-grains, mixed (15 %) with Gamma(max(z - 2, 1),
tail_safety κ / 2): its tail is heavier than the target's and its shape matches u^{z-3} at 0,
so the weights stay bounded at both ends (for z = 4 the full solver's ``mixture`` in u).  Without
a tilt (isotropic stress, or a flat rescale) every z-grain has the same q_z: u is drawn from its
tabulation (``proposals.tabulate_mixture``, the full solver's fused step: equal-probability
segments and an exponential tail of the heavy component's rate, whose density the weights use
exactly) and, with x, from per-candidate counter streams (:func:`edwards_full.kernels.z_fused_candidates`:
the compiled kernel and its numpy twin draw the same numbers).  Under a tilt both rates follow each
candidate's tilt rate λ·w/u, as in the ``mixture`` proposal, drawn by the generator (:meth:`propose_u`).

For z = 4 the candidates are drawn in (u, τ) on the segment instead of (s, t): the same law, other
random numbers, so a ``{"4": 1}`` scene solved by ``full-z`` agrees with ``full`` within the noise
floor, not bit for bit (measured in data/coordination_mix.md).
"""
from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy import special

from . import kernels
from .config import SolverConfig
from .density import ContactBinner
from .errors import ConfigError
from .full import PILOT_SEED, FullSolver, FullState, _mix, _tail_slope
from .population import GrainSample
from .scene import Scene
from .solver import Rule, StoredLaw, burn_in_grains
from .start import draw_start_forces
from .weights import Weights
from .zgrains import ZBlock, ZGrains, ZSample, _load_coefficients

__all__ = ["ZFullSolver", "ZFullState", "draw_mix_grains"]

#: weight of the defensive heavy-tailed Gamma component of q_z
DEFENSIVE = 0.15


def _log_gamma_pdf(x, a, b):
    return a * np.log(b) + (a - 1.0) * np.log(x) - b * x - special.gammaln(a)


@dataclass
class ZFullState(FullState):
    """:class:`FullState` plus the proposal's moments of u per z.

    Attributes
    ----------
    u_moments : dict of z -> (mean, variance)
        Weighted moments of u of the z-grains at the last iteration (empty before the first).
    """

    u_moments: dict = field(default_factory=dict)

    def to_checkpoint(self) -> tuple[dict, dict]:
        data, attrs = super().to_checkpoint()
        attrs["u_moments_z"] = json.dumps({str(z): list(m) for z, m in self.u_moments.items()})
        return data, attrs

    @classmethod
    def from_checkpoint(cls, ds, lam: np.ndarray) -> "ZFullState":
        base = FullState.from_checkpoint(ds, lam)
        moments = {int(z): tuple(m) for z, m in json.loads(ds.attrs.get("u_moments_z", "{}")).items()}
        return cls(base.density, base.lam, base.t_mean, base.t_var, base.u_mean, base.u_var, moments)


def draw_mix_grains(scene: Scene, n: int, rng: np.random.Generator) -> ZGrains:
    """The ``n`` grains of a mix: n P(z) of each z (largest remainder), angles from the fabric's z-law."""
    from .fabric import FABRIC_KINDS
    from .zfabric import sample_mix

    kind = FABRIC_KINDS[scene.fabric.kind]
    if kind.z_fabric is None or scene.fabric.is_quartered:
        raise ConfigError(f"the {scene.fabric.kind!r} fabric is a four-contact construction (contact j in "
                          "quadrant j); method 'full-z' needs a circle fabric: kind 'isotropic', or "
                          "'anisotropic' with quartered=False")
    return ZGrains.from_angles(sample_mix(kind.z_fabric(scene.fabric), scene.coordination_law, n, rng))


class ZFullSolver(FullSolver):
    """One iteration of the full transport recursion on grains of any coordination (3..6).

    Parameters
    ----------
    scene : Scene
        Exact protocol, a circle fabric (``isotropic``, or ``anisotropic`` not quartered), any
        coordination (``{"4": 1}`` included).
    config : SolverConfig
        ``method="full-z"``; ``proposal`` must be ``mixture`` (the u-law above).
    statics : ZGrains
        The grains, per z.

    Attributes
    ----------
    grains : ZGrains
    statics : GrainStatics
        The z = 4 grains only (the grain factor Psi_bar and C_F of a solution are theirs).
    """

    rules = FullSolver.rules + (
        Rule(lambda scene, cfg: cfg.proposal == "mixture",
             lambda scene, cfg: f"proposal {cfg.proposal!r} is a law of the four-contact solver's t; method "
                                "'full-z' draws u = sum F from its per-z mixture (proposal 'mixture')", ConfigError),
        Rule(lambda scene, cfg: cfg.density_path == "binned",
             lambda scene, cfg: "method 'full-z' bins its contacts (density_path 'binned')", ConfigError),
        Rule(lambda scene, cfg: not cfg.stratify,
             lambda scene, cfg: "method 'full-z' draws x uniform on each slice; stratify applies to 'full'",
             ConfigError),
        Rule(lambda scene, cfg: _has_z_fabric(scene),
             lambda scene, cfg: f"the {scene.fabric.kind!r} fabric is a four-contact construction (contact j "
                                "in quadrant j); method 'full-z' needs kind 'isotropic', or 'anisotropic' with "
                                "quartered=False"),
    )
    coordination_mix = True
    state_type = ZFullState
    #: without a tilt, draw u from the tabulated q_z and x from counter streams (kernels.z_fused_candidates);
    #: False: the generator's Gamma draws and rejection (:meth:`propose_u`, ``ConeGrains.sample_coords``)
    fused = True
    #: contacts per chunk (temporaries of (chunk, k, z) near 4 MB, as in the full solver)
    chunk_contacts = 1 << 19

    @classmethod
    def draw_grains(cls, scene: Scene, config: SolverConfig, rng: np.random.Generator) -> ZGrains:
        return draw_mix_grains(scene, config.n_grains, rng)

    def __init__(self, scene: Scene, config: SolverConfig, statics: ZGrains,
                 rng: np.random.Generator | None = None) -> None:
        self._setup(scene, config, statics.four_contact_statics())  # FullSolver's: checks, symmetry, control
        self.grains = statics
        sym = self.symmetry
        self._theta_red = [sym.reduce(b.theta) for b in statics.blocks]  # per block (n_z, z)
        self._load_coef = [_load_coefficients(b) for b in statics.blocks]  # w/u = c0 + y . c, (n_z, 2, 1 + d)
        self._rows: list[np.ndarray] | None = None
        self._prefix = None  # (n_active, grains, load coefficients, rows, reduced angles) of a burn-in stage
        self.slice_acceptance: dict[int, float] = {}

    @property
    def coarse_grains(self) -> int:
        """Grains of the burn-in's first stage (``burn_in_grains`` of them, as the full solver's): the first
        grains of every z in proportion (each block's grains are independent draws)."""
        n = self.grains.n
        return n if type(self).step is not ZFullSolver.step else burn_in_grains(n, self.config.burn_in_grains)

    def _active(self) -> tuple[ZGrains, list, list, list]:
        """The grains the next step takes (the first of each block, ``n_active`` in all, in proportion to
        the blocks' sizes by largest remainder) with their load coefficients, grid rows and reduced angles."""
        n, m = self.grains.n, min(int(getattr(self, "n_active", self.grains.n)), self.grains.n)
        if m >= n:
            return self.grains, self._load_coef, self._rows, self._theta_red
        if self._prefix is None or self._prefix[0] != m:
            sizes = np.array([b.n for b in self.grains.blocks])
            share = sizes * m / n
            take = np.floor(share).astype(int)
            take[np.argsort(take - share)[:m - int(take.sum())]] += 1  # largest remainders
            # every z keeps a grain (a rare z would otherwise have an empty block: NaN per-z ESS, moments / 0)
            while np.any((take == 0) & (sizes > 0)):  # m >= 4096 grains, at most four blocks
                take[np.argmax(take)] -= 1
                take[np.flatnonzero((take == 0) & (sizes > 0))[0]] += 1
            G = ZGrains(tuple(b.subset(slice(0, int(t))) for b, t in zip(self.grains.blocks, take)))
            self._prefix = (m, G, [c[:t] for c, t in zip(self._load_coef, take)],
                            [r[:t] for r, t in zip(self._rows, take)], [th[:t] for th, t in zip(self._theta_red, take)])
        return self._prefix[1:]

    def _chunk(self, z: int) -> int:
        return max(256, self.chunk_contacts // (z * self.k_active))

    # -- state -------------------------------------------------------------------------------------
    def _angles(self) -> np.ndarray:
        return self.grains.contact_angles()

    def initial_state(self, start, rng: np.random.Generator) -> ZFullState:
        """From a start law's name, the grains of a solve (ZSample or GrainSample), or a stored law."""
        t = float(self.target.sum())
        if isinstance(start, str):
            F = draw_start_forces(start, self.grains.n_contacts, 0.39 * t, rng)
            dens = self._estimate(F, self.symmetry.reduce(self._angles()), None)
            return ZFullState(dens, np.zeros(2), t, t * t / 4)
        if isinstance(start, (ZSample, GrainSample)):
            F, theta, w = start.contacts()
            dens = self._estimate(F, self.symmetry.reduce(theta), w)
            return ZFullState(dens, np.zeros(2), t, t * t / 4)
        return self._state_from_stored(start, rng)

    def _state_from_stored(self, law: StoredLaw, rng: np.random.Generator) -> ZFullState:
        dens, grid = law.density, self.config.grid
        if dens.symmetry.level != self.symmetry.level or dens.log_cond.shape[1] != grid.n_x \
                or (dens.n_theta != grid.n_theta and dens.symmetry.level != "isotropic"):
            theta = self._angles()
            dens = self._estimate(dens.sample_at(theta, rng), self.symmetry.reduce(theta), None)
        t = float(self.target.sum())
        return ZFullState(dens, np.array(law.lam, dtype=float), t, t * t / 4,
                          moments_from_law(law))

    def law_state(self, law: StoredLaw, rng: np.random.Generator) -> ZFullState:
        """The stored law at its own multipliers, with the per-z proposal moments it carries, or fitted
        by one pilot application of the map on these grains (a fixed generator: ``rng`` is not touched)."""
        state = ZFullState(law.density, np.array(law.lam, dtype=float), law.t_mean, law.t_var, law.u_mean,
                           law.u_var, moments_from_law(law))
        if not state.u_moments:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                _, pilot, _ = self.step(state, np.random.default_rng(PILOT_SEED), estimate=False, solve_lambda=False)
            state.u_moments = {b.z: _moments(b.weight, b.u) for b in pilot.blocks}
        return state

    @classmethod
    def prepare_law(cls, law):
        return law

    def solution_attrs(self, state: ZFullState) -> dict:
        out = super().solution_attrs(state)
        out["u_moments_z"] = json.dumps({str(z): list(m) for z, m in state.u_moments.items()})
        out["coordination"] = json.dumps({str(z): p for z, p in self.scene.coordination})
        return out

    # -- the proposal of u ------------------------------------------------------------------------
    def propose_u(self, state: ZFullState, z: int, tilt: np.ndarray | None, shape, rng: np.random.Generator):
        """u per candidate and log q_z(u), shapes ``shape`` (module docstring).

        ``tilt``: each candidate's tilt rate λ·w/u (None: no tilt).
        """
        dens = state.density
        kappa = dens.tail_slope / dens.scale
        a2, b2 = float(max(z - 2, 1)), self.config.tail_safety * 0.5 * kappa
        m, v = state.u_moments.get(z, (np.nan, np.nan))
        if tilt is not None:
            b2 = np.maximum(b2 + self.config.tail_safety * tilt, 0.25 * b2)
        if not (np.isfinite(m) and np.isfinite(v) and v > 0):  # first iteration: the defensive law alone
            u = rng.gamma(a2, 1.0, shape) / b2
            return u, _log_gamma_pdf(u, a2, b2)
        a1 = m * m / v
        b1 = a1 / m
        if tilt is not None:
            b1 = np.maximum(b1 + tilt - tilt.mean(), 0.25 * b1)
        heavy = rng.random(shape) < DEFENSIVE
        g = rng.gamma(a1, 1.0, shape)
        g[heavy] = rng.gamma(a2, 1.0, int(heavy.sum()))
        u = g / b1
        u[heavy] = g[heavy] / (b2[heavy] if np.ndim(b2) else b2)
        logq = np.logaddexp(np.log1p(-DEFENSIVE) + _log_gamma_pdf(u, a1, b1),
                            np.log(DEFENSIVE) + _log_gamma_pdf(u, a2, b2))
        return u, logq

    def u_power(self, z: int) -> float:
        """The exponent of u in the cone's measure u^{z-3} du dsigma(x) (module docstring)."""
        return float(z - 3)

    def u_params(self, state: ZFullState, z: int) -> tuple[float, float, float, float, float]:
        """(a1, b1, a2, b2, eps) of q_z without a tilt: (1 - eps) Gamma(a1, b1) + eps Gamma(a2, b2), the
        defensive Gamma(a2, b2) alone before the z-grains' first moments (:meth:`propose_u`)."""
        kappa = state.density.tail_slope / state.density.scale
        a2, b2 = float(max(z - 2, 1)), self.config.tail_safety * 0.5 * kappa
        m, v = state.u_moments.get(z, (np.nan, np.nan))
        if not (np.isfinite(m) and np.isfinite(v) and v > 0):
            return a2, b2, a2, b2, 0.5
        a1 = m * m / v
        return a1, a1 / m, a2, b2, DEFENSIVE

    def u_table(self, state: ZFullState, z: int) -> tuple:
        """The tabulation of :meth:`u_params` the fused draws take u from (``proposals.tabulate_mixture``)."""
        from .proposals import tabulate_mixture

        return tabulate_mixture(*self.u_params(state, z))

    # -- one iteration ------------------------------------------------------------------------------
    def step(self, state: ZFullState, rng: np.random.Generator, *, estimate: bool = True,
             solve_lambda: bool = True) -> tuple[ZFullState, ZSample, dict]:
        """One application of the map: candidates on every cone, weights, stress control, the next law."""
        cfg, k, dens = self.config, self.k_active, state.density
        if self._rows is None:  # the grid is fixed by config and symmetry; angles never change
            self._rows = [dens.theta_index(th) for th in self._theta_red]
        G, coefs, rows, thetas = self._active()
        lam = np.asarray(state.lam, float)
        tilted = self.control == "tilt" and np.any(lam != 0)
        n_all, off = G.n, G.offsets
        # the per-candidate arrays of all grains, each block writing its rows (no concatenation)
        logw, w_x, w_y, u_all = (np.empty((n_all, k)) for _ in range(4))
        Y, U, FF = [], [], []
        # pass 1: candidates and their log weights, block by block.  Without a tilt every grain of a z
        # draws u from one law: its tabulation and counter streams (kernels.z_fused_candidates, both
        # paths); under a tilt each candidate has its own rate: Gamma draws of the generator, chunk by chunk
        fused = self.fused and not tilted
        keys = rng.integers(0, 2 ** 63, size=(len(G.blocks), 2)) if fused else None  # (u, x) per z
        for b, cone in enumerate(G.blocks):
            z, n_b, o = cone.z, cone.n, off[b]
            gs = slice(o, o + n_b)
            if fused:
                y_b, u_b, logw[gs], w_x[gs], w_y[gs], F_b, props = kernels.z_fused_candidates(
                    cone, self.u_table(state, z), keys[b], k, coefs[b], rows[b], dens,
                    self.upsilon_power, self.u_power(z), self._chunk(z))
            else:
                y_b, u_b, lq_b = np.empty((n_b, k, cone.dim)), np.empty((n_b, k)), np.empty((n_b, k))
                props = 0
                for c0 in range(0, n_b, self._chunk(z)):
                    sl = slice(c0, min(c0 + self._chunk(z), n_b))
                    y, p = cone.sample_coords(k, rng, sl)
                    props += p
                    tilt = None
                    if tilted:  # the tilt rate lambda . w / u, w / u linear in y
                        c = coefs[b][sl]
                        lx = np.repeat(c[:, None, 0, 0], k, axis=1)
                        ly = np.repeat(c[:, None, 1, 0], k, axis=1)
                        for j in range(cone.dim):
                            lx += y[..., j] * c[:, None, 0, 1 + j]
                            ly += y[..., j] * c[:, None, 1, 1 + j]
                        tilt = lam[0] * lx + lam[1] * ly
                    y_b[sl] = y
                    u_b[sl], lq_b[sl] = self.propose_u(state, z, tilt, y.shape[:2], rng)
                logw[gs], w_x[gs], w_y[gs], F_b = kernels.z_log_weights(
                    cone, y_b, u_b, lq_b, coefs[b], rows[b], dens, self.upsilon_power,
                    self.u_power(z), self._chunk(z))
            self.slice_acceptance[z] = n_b * k / max(props, 1)
            u_all[gs] = u_b
            Y.append(y_b), FF.append(F_b), U.append(u_b)  # F_b: the numpy path's forces, kept for pass 2
        if not np.all(np.isfinite(logw)):
            raise FloatingPointError(f"{np.sum(~np.isfinite(logw))} non-finite log weights")
        if self.control == "tilt":
            if solve_lambda and not self.hybrid:
                lam = self._solve_lambda(lam, logw, w_x, w_y)
            elif solve_lambda:
                lam = self._solve_anisotropy(lam, logw, w_x, w_y)
            logw -= lam[0] * w_x + lam[1] * w_y
        weights = Weights.from_log(logw, jackknife=cfg.weights == "jackknife")
        W, ess = weights.w, weights.ess
        diag = dict(ess=float(ess.mean()), ess_min=float(ess.min()), ess_global=float(weights.ess_global),
                    tail_log_weight_slope=_tail_slope(logw, u_all) / (0.5 * dens.tail_slope / dens.scale),
                    tail_rate=float(dens.tail_slope), lambda_x=float(lam[0]), lambda_y=float(lam[1]),
                    tilt_reached=float(self.tilt_reached))
        if weights.jackknifed:
            diag["negative_weight_fraction"] = weights.negative_fraction
        for b, cone in enumerate(G.blocks):  # per z: a starved z is not hidden by the others
            diag[f"ess_z{cone.z}"] = float(ess[off[b]:off[b + 1]].mean())
            diag[f"slice_acceptance_z{cone.z}"] = float(self.slice_acceptance[cone.z])
        self._last_bandwidth = dens.bandwidth[0]
        self._check_weights(diag)
        n = G.n
        # sums over (n, k) arrays by einsum, without temporaries: at 250 000 grains each fresh (n, k)
        # array is 64 MB of page faults, which cost more than the arithmetic
        sum_wt = float(np.einsum("ij,ij->", W, w_x) + np.einsum("ij,ij->", W, w_y))
        sum_wtt = float(np.einsum("ij,ij,ij->", W, w_x, w_x) + 2.0 * np.einsum("ij,ij,ij->", W, w_x, w_y)
                        + np.einsum("ij,ij,ij->", W, w_y, w_y))
        growth = 1.0
        if self.control == "rescale" or self.hybrid:
            growth = sum_wt / (n * float(self.target.sum()))
            diag["growth"] = growth
            u_all /= growth
        off = G.offsets
        blocks = []
        for b, cone in enumerate(G.blocks):
            sl = slice(off[b], off[b + 1])
            blocks.append(ZBlock(cone, Y[b], u_all[sl], W[sl], ess[sl]))
        sample = ZSample(tuple(blocks))
        if not estimate:
            return state, sample, diag
        # pass 2: bin the weighted contacts of every candidate on the density grid, by grid row and
        # grain parity (the parity split is the driver's residual histogram: no second pass over forces)
        sum_wu = float(np.einsum("ij,ij->", W, u_all))
        mean_F = sum_wu / float(G.n_contacts)  # every grain's weights sum to 1
        binner = ContactBinner(self.symmetry, cfg.grid, mean_F)
        # a strided share of every chunk for the bandwidth (the binner's own cap would keep only
        # the first blocks, the lowest z)
        stride = max(1, int(np.ceil(G.n_contacts * k / ContactBinner.spread_cap)))
        binner.spread_cap = 1 << 62
        n_x = cfg.grid.n_x
        inv_x = 1.0 / (mean_F * binner.x_edges[1])
        counts = np.zeros(binner.n_th * 2 * (n_x + 1))
        w_sum = w2_sum = 0.0
        one_d = self.symmetry.level == "isotropic"
        for b, blk in enumerate(blocks):
            cone, ch = blk.cones, self._chunk(blk.z)
            group = np.zeros((blk.n, blk.z), np.intp) if one_d else 2 * rows[b]
            ws, w2s = kernels.z_bin(counts, cone, Y[b], U[b], blk.weight, FF[b], group, growth, inv_x, n_x, ch)
            w_sum += ws
            w2_sum += w2s
            FF[b] = None
            for c0 in range(0, blk.n, ch):  # a strided share of each chunk's contacts for the bandwidth
                sl = slice(c0, min(c0 + ch, blk.n))
                idx = np.arange(0, (sl.stop - sl.start) * k * blk.z, stride)
                gi, rest = np.divmod(idx, k * blk.z)
                cj, cb = np.divmod(rest, blk.z)
                gi += sl.start
                xs = cone.origin[gi, cb]
                for a in range(cone.dim):
                    xs = xs + Y[b][gi, cj, a] * cone.basis[gi, a, cb]
                Fs = np.maximum(xs, 0.0) * U[b][gi, cj]
                if growth != 1.0:
                    Fs /= growth
                th = None if one_d else thetas[b][gi, cb]
                binner.add_spread(Fs, blk.weight[gi, cj], th)
        if not np.isfinite(w_sum) or not np.all(np.isfinite(counts)):
            raise FloatingPointError("non-finite force or weight passed to the density estimate")
        counts = counts.reshape(binner.n_th, 2, n_x + 1)
        hist = counts.sum(axis=1).ravel()
        sample.cache_halves(counts.sum(axis=0), binner.x_edges[1])
        binner.add_counts(hist, w_sum, w2_sum)
        new_dens = binner.finish(cfg.bandwidth_factor)
        if cfg.damping < 1.0:
            new_dens = _mix(dens, new_dens, cfg.damping)
        # moments for the next proposal (weights sum to 1 per grain)
        tm = sum_wt / growth / n  # t = w_x + w_y after the rescale
        tv = sum_wtt / (growth * growth) / n - tm * tm
        moments = {blk.z: _moments(blk.weight, blk.u) for blk in blocks}
        um = sum_wu / n
        uv = float(np.einsum("ij,ij,ij->", W, u_all, u_all) / n - um * um)
        return ZFullState(new_dens, lam, tm, tv, um, uv, moments), sample, diag

    # -- what the files need --------------------------------------------------------------------------
    def per_z_outputs(self, sample: ZSample) -> dict:
        """P(z), P_f of the contacts on z-grains, mean force per z, ESS per z (the ``coordination`` group)."""
        return {"coordination": dict(self.scene.coordination), "mean_force": sample.mean_force_by_z(),
                "ess": sample.ess_by_z()}


def _moments(W: np.ndarray, u: np.ndarray) -> tuple[float, float]:
    """Weighted mean and variance of u over grains whose weights sum to 1 each."""
    n = W.shape[0]
    m1 = float(np.einsum("ij,ij->", W, u) / n)
    return m1, float(np.einsum("ij,ij,ij->", W, u, u) / n - m1 * m1)


def _has_z_fabric(scene: Scene) -> bool:
    from .fabric import FABRIC_KINDS

    return FABRIC_KINDS[scene.fabric.kind].z_fabric is not None and not scene.fabric.is_quartered


def moments_from_law(law) -> dict:
    """Per-z u moments a stored law carries (its ``u_moments_z`` attribute), else none."""
    raw = getattr(law, "u_moments_z", None)
    if not raw:
        return {}
    return {int(z): tuple(m) for z, m in json.loads(raw).items()}
