"""The MSTE and full solvers, the driver and the stress control, at fixed seeds.

Scale of the checks: N = 20 000 grains.  The Monte Carlo noise of P_f is
measured, not assumed: ``noise_floor`` is the L1 distance between the P_f of
the even and odd grains over sqrt 2, i.e. the expected L1 distance between
two independent full-size estimates.  Tolerances are stated in multiples of
it (4 for "the same law", and "wrong" solvers must differ by more than 8).
"""
from __future__ import annotations

import warnings

import numpy as np
import pytest

from edwards_full import Fabric, Scene, SolverConfig, Stress, solve
from edwards_full.config import ConfigError
from edwards_full.fixedpoint import (FixedPointDriver, ForceTailWarning, NonConvergenceWarning, SolverFailure,
                                     l1_distance, pf_histogram, residual_grid)
from edwards_full.full import FullSolver, ProposalTailWarning
from edwards_full.msa import make_statics
from edwards_full.population import jackknife_weights, normalise_log_weights
from edwards_full.scene import SceneError

N = 20_000
EDGES = residual_grid()


def l1(p, q):
    return l1_distance(p, q, EDGES)


@pytest.fixture(scope="module")
def msa1():
    return solve(Scene(), SolverConfig(method="msa-1", n_grains=N), seed=11)


@pytest.fixture(scope="module")
def full():
    return solve(Scene(), SolverConfig(method="full", n_grains=N, k=8), seed=11)


def floor(sol):
    return float(np.mean(sol.result.history["noise_floor"][-4:]))


def test_msa_converges_and_keeps_the_statics(msa1):
    assert msa1.converged
    sample = msa1.sample
    F = sample.forces()
    assert np.all(F >= -1e-12)
    ds = msa1.dataset
    assert ds.attrs["converged"] == 1
    assert float(ds.ratio_wx_Fx) == pytest.approx(2.0, abs=1e-9)  # <w_x> = 2 <F_x> by statics
    assert np.mean(sample.t) == pytest.approx(1.0, rel=1e-9)  # flat rescale to <t> = 1
    # the paper: <F> = 0.39 at t = 1; the exact protocol lands within a few per cent
    assert 0.35 < float(ds.mean_F_t1) < 0.42


def test_exact_protocol_keeps_the_fabric(msa1, full):
    """Every output grain is one of the solver's grains, each exactly once."""
    for sol in (msa1, full):
        assert sol.sample.n == sol.config.n_grains * sol.config.n_avg
        assert np.array_equal(sol.sample.theta[:N], sol.solver.statics.theta)


def test_msa_methods_agree_within_the_noise(msa1):
    """Method 1 vs method 2 (the paper: indistinguishable).  Measured here at N = 20 000."""
    m2 = solve(Scene(), SolverConfig(method="msa-2", n_grains=N), seed=12)
    other = solve(Scene(), SolverConfig(method="msa-1", n_grains=N), seed=13)
    p1, p2, p1b = (pf_histogram(s.sample) for s in (msa1, m2, other))
    seed_spread = l1(p1, p1b)
    # pooled over 4 iterations; the noise floor of a single iteration bounds the seed spread
    assert seed_spread < 4 * floor(msa1)
    # method 2 may differ from method 1 (that is the measurement), but not grossly
    assert l1(p1, p2) < 0.1


@pytest.mark.parametrize("start", ["uniform", "half-normal"])
def test_msa_start_laws_meet(msa1, start):
    other = solve(Scene(), SolverConfig(method="msa-1", n_grains=N, start=start), seed=11)
    assert other.converged
    assert l1(pf_histogram(other.sample), pf_histogram(msa1.sample)) < 4 * floor(msa1)


def test_paper_protocol_flattens_the_stable_angle_law():
    sol = solve(Scene(protocol="paper"), SolverConfig(method="msa-1", n_grains=50_000), seed=3)
    p = sol.dataset.P_theta.values
    # 32 bins of 4 * 200 000 angles: 0.6 % noise per bin; flat within 2 % everywhere
    assert np.max(np.abs(p - 1)) < 0.02
    ds = solve(Scene(), SolverConfig(method="msa-1", n_grains=50_000), seed=3).dataset
    exact = ds.P_theta.values
    assert np.max(np.abs(exact - 1)) > 0.05  # the exact fabric has its exclusion notches
    # ... and follows its own target, the fabric's stable grains as drawn (an independent draw): every bin
    # within 4 combined sigma (32 bins: a false alarm about 0.2 % of the time if the sigmas were exact)
    sigma = np.hypot(ds.P_theta_err.values, ds.P_theta_target_err.values)
    assert np.all(np.abs(exact - ds.P_theta_target.values) < 4 * sigma)
    assert np.max(np.abs(exact - 1) / sigma) > 10  # the flat line is no target for the exact protocol


def test_full_converges_with_healthy_weights(full):
    assert full.converged
    h = full.result.history
    assert 0.5 < h["ess"][-1] <= 1.0 and 0.5 < h["ess_global"][-1] <= 1.0
    assert h["tail_log_weight_slope"][-1] < 0  # proposal heavier than the target
    assert float(full.dataset.ratio_wx_Fx) == pytest.approx(2.0, abs=1e-6)


def test_full_is_a_fixed_point(full):
    """Fed back with a new seed, one more iteration moves P_f by no more than the noise."""
    solver = full.solver
    rng = np.random.default_rng(99)
    p_before = pf_histogram(full.sample)
    _, sample, _ = solver.step(full.result.state, rng)
    assert l1(pf_histogram(sample), p_before) < 4 * floor(full)


def test_full_from_the_msa_solution_meets_the_full_solution(full, msa1):
    cfg = SolverConfig(method="full", n_grains=N, k=8)
    other = solve(Scene(), cfg, seed=11, start=msa1.sample)
    assert other.converged
    assert l1(pf_histogram(other.sample), pf_histogram(full.sample)) < 4 * floor(full)


@pytest.mark.parametrize("start", ["uniform", "half-normal"])
def test_full_start_laws_meet(full, start):
    """The full solver from the uniform and half-normal start laws reaches the exponential start's
    fixed point (same seed, so the same fabric) within 4 x the noise floor, as above."""
    other = solve(Scene(), SolverConfig(method="full", n_grains=N, k=8, start=start), seed=11)
    assert other.converged
    assert l1(pf_histogram(other.sample), pf_histogram(full.sample)) < 4 * floor(full)


class NoSquareRoot(FullSolver):
    upsilon_power = 1.0


class GlobalNormalisation(FullSolver):
    @staticmethod
    def normalise(logw):
        w = np.exp(logw - logw.max())
        w *= w.shape[0] / w.sum()  # the whole population's weights sum to n: grains no longer count once
        ess = np.ones(w.shape[0])
        return w, ess


def _run_wrong(wrong):
    scene, cfg = Scene(), SolverConfig(method="full", n_grains=N, k=8, max_iter=25, weights="plain")
    rng_f = np.random.default_rng(np.random.SeedSequence(11).spawn(2)[0])
    solver = wrong(scene, cfg, make_statics(scene, cfg, rng_f))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NonConvergenceWarning)  # a wrong recursion may never settle
        return FixedPointDriver(solver, cfg).run("exponential", np.random.default_rng(5))


def test_global_normalisation_is_detected(full):
    """Normalising the weights over the population, not per grain, no longer keeps the fabric.

    Per grain, every grain's candidate weights sum to 1, so the weighted mean
    of any function of the angles equals its fabric mean exactly.  Globally
    normalised, grains with larger load integrals count more: the weighted
    mean stable-interval width moves by more than 8 standard errors
    (SE = sd(width) / sqrt(N)).
    """
    for solver_cls, must_move in ((FullSolver, False), (GlobalNormalisation, True)):
        res = _run_wrong(solver_cls)
        width = res.pooled.statics.width
        gw = res.pooled.weight.sum(axis=1)
        shift = abs(np.average(width, weights=gw) - width.mean())
        se = width.std() / np.sqrt(N)
        assert (shift > 8 * se) == must_move, (solver_cls.__name__, shift / se)


def test_dropping_the_square_root_is_detected(full):
    """Without the square root of Eq. (transport) P_f moves by far more than the noise (or breaks down)."""
    try:
        res = _run_wrong(NoSquareRoot)
    except SolverFailure:
        return  # detected: the wrong recursion breaks down (its weights degenerate)
    assert l1(pf_histogram(res.pooled), pf_histogram(full.sample)) > 8 * floor(full)


def test_light_tailed_proposal_is_detected():
    cfg = SolverConfig(method="full", n_grains=5000, k=8, proposal="light-tail", max_iter=6, min_iter=6)
    with pytest.warns(ProposalTailWarning, match="lighter than the target"):
        solve(Scene(), cfg, seed=2)


def test_k_one_is_refused():
    with pytest.raises(SceneError, match="k = 1"):
        solve(Scene(), SolverConfig(method="full", n_grains=1000, k=1), seed=0)


def test_method_rules_are_checked_before_any_work(monkeypatch):
    """A scene the method cannot solve is refused before a grain is drawn (the MSTE needs the
    reflections, which a fabric leaning at phi = 0.3 lacks)."""
    from edwards_full import Fabric, solver as solver_mod

    monkeypatch.setattr(solver_mod, "make_statics", lambda *a: pytest.fail("grains drawn before the rules"))
    scene = Scene(fabric=Fabric(kind="anisotropic", epsilon=0.3, phi=0.3))
    with pytest.raises(SceneError, match="reflections"):
        solve(scene, SolverConfig(method="msa-1", n_grains=1000), seed=0)
    with pytest.raises(SceneError, match="exact protocol"):
        solve(Scene(protocol="paper"), SolverConfig(method="full", n_grains=1000), seed=0)


def test_a_registered_method_is_solved_written_and_read(tmp_path):
    """A method is one class plus one registry entry: a copy of the full solver under another name
    gives the full solver's numbers, and its files carry its name."""
    from edwards_full.io import read
    from edwards_full.solver import METHODS

    METHODS.register("full-copy", FullSolver)
    try:
        cfg = dict(n_grains=2000, k=8, max_iter=6, min_iter=6)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            copy = solve(Scene(), SolverConfig(method="full-copy", **cfg), seed=3)
            orig = solve(Scene(), SolverConfig(method="full", **cfg), seed=3)
        assert np.array_equal(copy.dataset.P_f.values, orig.dataset.P_f.values)
        assert read(copy.to_netcdf(tmp_path / "copy.nc")).attrs["method"] == "full-copy"
    finally:
        METHODS.unregister("full-copy")
    with pytest.raises(ConfigError, match="unknown method 'full-copy'"):
        SolverConfig(method="full-copy")


def test_tilt_reaches_an_anisotropic_stress(tilted_full):
    """<w_x>/<w_y> within 1 % under exponential tilting: the MSTE at 1.5 (flagged by ForceTailWarning);
    the full solver at 1.1 and 1/1.1 on the paper's fabric and at 1.5 on the fabric 1 + 0.9 cos 2 theta
    (its untilted ratio is 1.32; the isotropic fabric saturates near 1.23).  The full solver's tilt is semidefinite: only
    the load that must shrink carries a multiplier (an antisymmetric one has no fixed point).

    Sizes: the full solver's tilt is solved on the final population, so its ratio is met to rounding at any
    size; the two mild ratios run at k = 8 (ESS 0.82 and 0.79 measured, against 0.78 and 0.74 at k = 32 and
    twice the grains).  The strong one keeps k = 32 and 10 000 grains (ESS 0.33): with fewer candidates its
    multiplier nears the clip (about 30 at k = 8 or 16, against 13 at k = 32; k = 8 missed 1.5 by 2 %)."""
    from .conftest import TILTED_FULL

    cases = (("msa-1", 1.5, Fabric(), 5_000, 0.5, None), ("full", 1.1, Fabric(), 5_000, 0.5, 8),
             ("full", 1 / 1.1, Fabric(), 2_500, 0.5, 8), ("full", 1.5, "conftest", 10_000, 0.25, 32))
    for method, ratio, fabric, n, ess_min, k in cases:
        if fabric == "conftest":  # the same solve, shared with test_sampling (conftest.TILTED_FULL)
            sol, caught = tilted_full
            assert sol.config.n_grains == n and sol.config.k == k and sol.scene == TILTED_FULL["scene"]
            assert sol.scene.stress.w_x / sol.scene.stress.w_y == pytest.approx(ratio)
        else:
            scene = Scene(fabric=fabric, stress=Stress(ratio / (1 + ratio), 1 / (1 + ratio)))
            kw = {} if k is None else dict(k=k)
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                sol = solve(scene, SolverConfig(method=method, n_grains=n, max_iter=40, **kw), seed=4)
        tail = [w for w in caught if issubclass(w.category, ForceTailWarning)]
        # the MSTE meets 1.5 on the paper's fabric through a runaway x-axis force tail (its multipliers
        # are indefinite): flagged; the full solver's semidefinite tilt keeps a healthy tail
        assert bool(tail) == (method == "msa-1"), (method, ratio, [str(w.message) for w in tail])
        s = sol.sample
        got = s.load_ratio()
        assert got == pytest.approx(ratio, rel=0.01), (method, ratio)
        assert sol.converged and sol.dataset.attrs["stress_control"] == "tilt"
        assert sol.result.history["ess"][-1] > ess_min
        lx, ly = sol.dataset.attrs["lambda_x"], sol.dataset.attrs["lambda_y"]
        assert abs(lx - ly) > 0
        if method == "full":  # the multiplier sits on the minor load only
            major, minor = (lx, ly) if ratio > 1 else (ly, lx)
            assert major == 0 and minor > 0, (ratio, lx, ly)


def test_full_solver_breakdown_under_strong_stress_anisotropy_is_flagged():
    """<w_x>/<w_y> = 1.5: the tilt the full recursion needs outgrows the force tail on rays near
    s = 1, the weights condense on the largest loads (ESS about 0.15 at k = 32; 0.40 at the k = 8
    here, measured) and the recursion does not converge.  That must be reported, not returned as a
    solution: the last assertion is the one a reachable ratio fails (1.22 converges with ESS 0.40),
    the degeneracy warning fires at both."""
    from edwards_full.full import WeightDegeneracyWarning

    scene = Scene(stress=Stress(0.6, 0.4))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        # k = 8: the same breakdown (measured: not converged, degeneracy and stress warnings, at k = 8 and 32)
        sol = solve(scene, SolverConfig(method="full", n_grains=10_000, max_iter=30, k=8), seed=4)
    kinds = {type(w.message) for w in caught}
    assert WeightDegeneracyWarning in kinds
    assert not sol.converged or sol.result.history["ess"][-1] < 0.3


def test_not_converging_warns_and_keeps_the_result():
    cfg = SolverConfig(method="msa-1", n_grains=2000, max_iter=2, min_iter=2)
    with pytest.warns(NonConvergenceWarning, match="not converged"):
        sol = solve(Scene(), cfg, seed=1)
    assert not sol.converged and sol.dataset.attrs["converged"] == 0
    assert sol.sample is not None and np.isfinite(sol.dataset.P_f.values).all()


def test_jackknife_removes_the_ratio_bias():
    """E[sum w h / sum w] for w ~ Gamma(4), h = w, k = 4: plain is biased, jackknife is not.

    Exact: E[w^2]/E[w] = 5.  Over 200 000 rows the standard error is about
    0.003; the plain estimate is biased by about -0.29 (order 1/k), the
    jackknife by about -0.1 (order 1/k^2, the part this law's heavy weights
    leave): each is held to its own band.
    """
    rng = np.random.default_rng(0)
    w = rng.gamma(4.0, 1.0, (200_000, 4))
    W, _ = normalise_log_weights(np.log(w))
    J = jackknife_weights(W)
    plain = np.mean(np.sum(W * w, axis=1))
    jack = np.mean(np.sum(J * w, axis=1))
    assert np.allclose(J.sum(axis=1), 1.0)
    assert abs(plain - 5.0) > 0.2
    assert abs(jack - 5.0) < 0.15
    assert abs(jack - 5.0) < 0.5 * abs(plain - 5.0)


@pytest.mark.parametrize("kw, match", [
    (dict(n_grains=0), "number of grains"), (dict(n_grains=-5), "number of grains"),
    (dict(method="msa-3"), "unknown method"), (dict(damping=0.0), "damping"),
    (dict(bandwidth_factor=-1.0), "bandwidth"), (dict(start="gaussian"), "start law"),
    (dict(tilt_form="symmetric"), "tilt form"),
])
def test_bad_config_is_refused(kw, match):
    with pytest.raises(ConfigError, match=match):
        SolverConfig(**kw)


def test_ctrl_c_keeps_what_was_computed(tmp_path):
    """An interrupt inside the iteration returns the result so far, marked converged = 0, and it writes."""
    def interrupt(it, hist):
        if it == 3:
            raise KeyboardInterrupt

    sol = solve(Scene(), SolverConfig(method="msa-1", n_grains=2000), seed=1, progress=interrupt)
    assert sol.result.status == "interrupted" and not sol.converged
    assert len(sol.result.history["residual"]) == 4
    path = sol.to_netcdf(tmp_path / "partial.nc")
    from edwards_full.io import read

    ds = read(path)
    assert ds.attrs["converged"] == 0 and ds.attrs["status"] == "interrupted"


# -- failure modes found by studies/stability.py, each pinned at a fixed seed ------------------
def test_unreachable_stress_anisotropy_is_flagged():
    """<w_x>/<w_y> = 3 on quartered isotropy: the full solver's loads miss it; the result says so."""
    from edwards_full import StressTargetWarning

    scene = Scene(stress=Stress(0.75, 0.25))
    with pytest.warns(StressTargetWarning, match="miss the scene's stress"):
        sol = solve(scene, SolverConfig(method="full", n_grains=3000, max_iter=20, k=8), seed=1)  # as at k = 32
    assert not sol.converged and sol.dataset.attrs["converged"] == 0
    assert sol.result.status == "stress-target-missed"


def test_anisotropic_fabric_keeps_isotropic_stress():
    """epsilon = 0.6 along x: a flat rescale alone would give <w_x>/<w_y> = 1.19; auto control tilts."""
    from edwards_full import Fabric

    scene = Scene(fabric=Fabric(kind="anisotropic", epsilon=0.6))
    for method in ("msa-1", "full"):
        k = {"k": 8} if method == "full" else {}  # the ratio is the tilt's target, met at any k (1 - 1e-14 at 8)
        sol = solve(scene, SolverConfig(method=method, n_grains=5000, max_iter=40, **k), seed=1)
        s = sol.sample
        assert sol.solver.control == "tilt"
        assert s.load_ratio() == pytest.approx(1.0, rel=0.01)


def test_too_few_grains_warns():
    from edwards_full import SmallPopulationWarning

    with pytest.warns(SmallPopulationWarning, match="noise floor"):
        solve(Scene(), SolverConfig(method="msa-1", n_grains=50), seed=1)


def test_oversmoothing_and_small_k_warn():
    from edwards_full.full import KBiasWarning, OversmoothingWarning

    with pytest.warns(OversmoothingWarning, match="smoothed out of shape"):
        solve(Scene(), SolverConfig(method="full", n_grains=3000, bandwidth_factor=10.0, max_iter=8), seed=1)
    with pytest.warns(KBiasWarning, match="ratio bias"):
        solve(Scene(), SolverConfig(method="full", n_grains=2000, k=2, max_iter=6), seed=1)


def test_thinning_keeps_every_weighted_mean():
    """Systematic resampling to 8 of 32 candidates: each grain still sums to 1, and the weighted
    mean of t moves by less than 4 standard errors (SE from the spread of t over 20 000 grains)."""
    from edwards_full.fabric import sample_fabric
    from edwards_full.population import GrainSample
    from edwards_full.scene import Fabric
    from edwards_full.statics import solve_grains

    rng = np.random.default_rng(0)
    st = solve_grains(sample_fabric(Fabric(), 20_000, rng))
    s = st.s_lo[:, None] + rng.random((20_000, 32)) * st.width[:, None]
    t = rng.gamma(4.0, 0.25, (20_000, 32))
    W, _ = normalise_log_weights(-3 * t)
    g = GrainSample(st, s, t, W)
    h = g.thin(8, rng)
    assert h.k == 8 and np.allclose(h.weight.sum(axis=1), 1.0)
    se = t.std() / np.sqrt(20_000 * 8)
    assert abs(np.sum(h.weight * h.t) - np.sum(W * t)) / 20_000 < 4 * se
    assert np.all((h.s >= st.s_lo[:, None]) & (h.s <= st.s_hi[:, None]))


# -- Aitken acceleration of the burn-in -----------------------------------------------------
def test_aitken_factor_on_a_geometric_residual():
    """Residuals floor + A mu^i: the factor is mu / (1 - mu) exactly; none near the floor,
    none when the rates disagree, none until three residuals after a jump are clean."""
    from edwards_full.fixedpoint import aitken_factor

    mu, fl = 0.8, 0.002
    r = [float("nan")] + [fl + 0.1 * mu ** i for i in range(1, 6)]
    f = [fl] * len(r)
    assert aitken_factor(r[:4], f[:4], [0.0] * 3) == pytest.approx(mu / (1 - mu))
    assert aitken_factor(r[:3], f[:3], [0.0] * 2) == 0.0  # only one ratio yet
    assert aitken_factor(r[:5], f[:5], [0.0, 0.0, 4.0, 0.0]) == 0.0  # jump after iteration 2
    near = [float("nan"), 3.0 * fl, 2.8 * fl, 2.6 * fl]
    assert aitken_factor(near, f[:4], [0.0] * 3) == 0.0  # below 3 x floor: noise, no jump
    zigzag = [float("nan"), 0.1, 0.08, 0.05]  # ratios 0.8, 0.62
    assert aitken_factor(zigzag, [1e-4] * 4, [0.0] * 3) == 0.0
    assert aitken_factor([float("nan"), 0.1, 0.099, 0.098], [1e-4] * 4, [0.0] * 3) == 0.0  # mu > 0.95


def test_extrapolated_density_on_exponentials():
    """log-space extrapolation of Exp(1.25) -> Exp(1.0) by c = 2 is Exp(0.5) in the interior
    (exact up to rounding: the log densities are linear), row mass kept, tail rate clipped."""
    from edwards_full.density import DensityEstimate
    from edwards_full.full import _extrapolate_density
    from edwards_full.scene import Symmetry

    x_edges = np.linspace(0.0, 10.0, 201)
    xc = 0.5 * (x_edges[1:] + x_edges[:-1])
    th = np.linspace(0.0, np.pi / 4, 3)

    def dens(rate):
        lc = np.tile(np.log(rate) - rate * xc, (2, 1))
        return DensityEstimate(Symmetry("quarter-mirror"), 1.0, x_edges, th, lc, np.exp(lc) / 2 / (np.pi / 4),
                               9.0, rate, (0.05, 0.1), 1e5)

    ext = _extrapolate_density(dens(1.25), dens(1.0), 2.0)
    slope = np.diff(ext.log_cond[:, 10:150], axis=1) / np.diff(xc[10:150])
    assert np.allclose(slope, -0.5, atol=1e-9)
    assert np.allclose(np.exp(ext.log_cond).sum(axis=1), np.exp(dens(1.0).log_cond).sum(axis=1))
    assert ext.tail_slope == pytest.approx(0.5)  # 1 + 2 (1 - 1.25) = 0.5, at the clip 0.5 x new


def test_acceleration_keeps_the_fixed_point():
    """Same seed, accelerate on and off (20 000 grains): the converged P_f agree within
    4 x the noise floor (as the fixed-point test above: the floor is the L1 noise of one
    iteration's P_f; the pooled laws are less noisy), and the accelerated run jumps at
    least once and needs no more iterations.  At k = 8 (the module's full solution's): measured
    a jump of 3.3, 13 against 19 iterations, L1 0.69 floors.  Without the default burn-in on 1/8 of
    the grains: at 20 000 grains that stage is 4096 grains, whose noise floor is too high for a jump
    (measured: no jump, 20 iterations either way), so the jumps are tested on all the grains."""
    base = dict(method="full", n_grains=20_000, max_iter=40, k=8, burn_in_grains=1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a = solve(Scene(), SolverConfig(**base, accelerate=True), seed=5)
        b = solve(Scene(), SolverConfig(**base, accelerate=False), seed=5)
    assert a.converged and b.converged
    assert max(a.result.history["extrapolation"]) > 0 and max(b.result.history["extrapolation"]) == 0
    assert a.result.converged_at <= b.result.converged_at
    assert l1(pf_histogram(a.sample), pf_histogram(b.sample)) < 4 * max(floor(a), floor(b))


def test_jackknife_needs_independent_candidates():
    """The jackknife removes the 1/k ratio bias only for independent candidates (the default):
    at 20 000 grains P_f(0) at k = 4 and k = 16 agree within 5 noise SDs, while stratified s at
    k = 4 (whose jackknife over-corrects) lies more than 10 SDs away.  The SD of P_f(0)
    (first 0.05-wide bin of the pooled histogram) is taken as the Poisson error
    sqrt(P_f(0) / (0.05 n_eff)), n_eff = 4 contacts x 4 pooled iterations x 20 000 grains x the
    ESS (0.9): about 0.0045, above the measured seed SD (0.0003 to 0.0007 at 250 000 grains,
    so 0.001 to 0.0025 at 20 000: data/k_bias.md).  Stratified k = 4 measured 0.085 away."""
    base = dict(method="full", n_grains=20_000)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        iid4 = solve(Scene(), SolverConfig(**base, k=4), seed=2)
        iid16 = solve(Scene(), SolverConfig(**base, k=16), seed=2)
        strat4 = solve(Scene(), SolverConfig(**base, k=4, stratify=True), seed=2)
    p = {name: float(pf_histogram(sol.sample)[0]) for name, sol in
         (("iid4", iid4), ("iid16", iid16), ("strat4", strat4))}
    sd = np.sqrt(p["iid16"] / (0.05 * 4 * 4 * 20_000 * 0.9))
    assert abs(p["iid4"] - p["iid16"]) < 5 * sd, (p, sd)
    assert abs(p["strat4"] - p["iid16"]) > 10 * sd, (p, sd)


def test_coarse_burn_in_keeps_the_fixed_point():
    """burn_in_k = 4 candidates until the residual and the lag residual near the floor, then k = 16:
    only iterations at k = 16 enter the convergence test and the pooled sample, and the fixed point
    is that of the run at k = 16 throughout (same seed, so the same fabric) within 4 x the noise
    floor, as for the start laws.  A driver that pooled or converged on coarse iterations would carry
    the k = 4 bias (L1 about 0.01 here, several floors) or a (n, 4) sample."""
    cfg = dict(method="full", n_grains=N, k=16)
    coarse = solve(Scene(), SolverConfig(**cfg, burn_in_k=4), seed=11)
    plain = solve(Scene(), SolverConfig(**cfg, burn_in_k=0), seed=11)
    assert coarse.converged and plain.converged
    cand = np.asarray(coarse.result.history["candidates"])
    assert cand[0] == 4 and cand[-1] == 16
    first_fine = int(np.argmax(cand == 16))
    assert np.all(cand[first_fine:] == 16) and np.all(cand[:first_fine] == 4)  # one switch, for good
    assert coarse.result.converged_at - first_fine >= SolverConfig().lag  # r and r_lag both at k = 16
    assert coarse.sample.weight.shape[1] == 16
    assert np.all(np.asarray(plain.result.history["candidates"]) == 16)
    assert l1(pf_histogram(coarse.sample), pf_histogram(plain.sample)) < 4 * floor(plain)


def test_tilt_newton_is_not_stalled_by_round_off_in_the_dual():
    """Multipliers of a synthetic ensemble (per-grain loads exponential with rates r_i + lambda, so
    m(lambda) and the covariance are analytic) whose dual carries round-off of 1e-10 (as a mean over
    10^5-10^6 grains does): Newton must reach the target in a few evaluations.  Armijo alone halves
    its step down to 1e-10 near the root (the decrease it asks for is below the round-off) and spent
    99 evaluations, 14 s, on one iteration's multipliers of the 250 000-grain MSTE."""
    from edwards_full.stress import solve_tilt

    rates = np.random.default_rng(3).uniform(1.5, 2.5, size=(1000, 2))
    calls = []

    def moments(lam):
        calls.append(lam)
        r = rates + lam
        D = float(np.mean(-np.log(r).sum(axis=1)))  # log Z of Exp(r) per load
        D += 1e-10 * np.sin(1e7 * (lam[0] + 2 * lam[1]))  # the round-off: irregular in lambda
        mean = (1 / r).mean(axis=0)
        cov = np.diag((1 / r ** 2).mean(axis=0))
        return D, mean, cov

    target = (0.6, 0.4)
    lam, reached = solve_tilt(moments, target)
    assert reached
    assert np.allclose((1 / (rates + lam)).mean(axis=0), target, rtol=1e-8)
    assert len(calls) < 15, len(calls)
