"""The full transport solver for a coordination mix (method ``full-z``, edwards_full/zfull.py).

Noise yardstick: the noise floor of one P_f estimate is the L1 distance between the P_f of its
even and odd grains over sqrt 2, i.e. the expected L1 distance between two independent full-size
estimates (:mod:`edwards_full.fixedpoint`); two estimates a and b, each with its own floor, differ
by about hypot(f_a, f_b) / sqrt 2 when they estimate the same law.  Tolerances below are multiples
of that (3 for "the same law", and a wrong implementation must miss by more than 5).
"""
from __future__ import annotations

import dataclasses

import json
import math
import warnings

import numpy as np
import pytest

from edwards_full import Fabric, Scene, SolverConfig, solve
from edwards_full.errors import ConfigError, SceneError
from edwards_full.fixedpoint import _pf_and_halves, l1_distance, residual_grid
from edwards_full.full import FullSolver, FullState
from edwards_full.mix import MixConfig, MixSolver, MixState, _laws
from edwards_full.solver import check_method
from edwards_full.start import draw_start_forces
from edwards_full.statics import solve_grains
from edwards_full.zfabric import Coordination, ZFabric, sample_angles, sample_mix
from edwards_full.zfull import ZFullSolver, ZFullState
from edwards_full.zgrains import ZGrains, ZSample

SEED = 11
MIX = {"3": 0.14, "4": 0.62, "5": 0.20, "6": 0.04}
ISO = Fabric(kind="isotropic")
ISO86 = Fabric(kind="isotropic", exclusion=0.86)
E = residual_grid()


def floor_of(sample) -> tuple[np.ndarray, float]:
    pf, even, odd = _pf_and_halves(sample, E)
    return pf, l1_distance(even, odd, E) / math.sqrt(2)


def same_law_scale(fa: float, fb: float) -> float:
    return math.hypot(fa, fb) / math.sqrt(2)


class DuDsigmaSolver(ZFullSolver):
    """WRONG: drops the cone measure's u^{z-3} (z = 4: the Jacobian t/2 of dw_x dw_y)."""

    def u_power(self, z):
        return 0.0


# -- the scene ------------------------------------------------------------------------------------------
def test_four_contacts_is_todays_scene_and_a_mix_round_trips():
    assert Scene(coordination={"4": 1}) == Scene() and not Scene().is_mixed
    assert "coordination" not in Scene(fabric=ISO).to_json()  # four-contact files unchanged
    s = Scene(fabric=ISO86, coordination=MIX)
    assert json.loads(s.to_json())["coordination"] == MIX
    assert Scene.from_json(s.to_json()) == s and s.mean_z == pytest.approx(4.14)
    assert s.symmetry().level == "isotropic"  # an isotropic fabric under isotropic stress: 1-D for any mix


@pytest.mark.parametrize("kw, match", [
    (dict(fabric=ISO, coordination={"6": 1}), "degenerate fabric: 6 contacts"),
    (dict(fabric=ISO86, coordination={"3": 0.5, "4": 0.6}), "sum to 1.1"),
    (dict(fabric=ISO86, coordination={"7": 1}), "outside 3..6"),
    (dict(coordination={"5": 1}), "quadrant"),  # the quartered fabric stays z = 4 only
    (dict(fabric=Fabric(kind="anisotropic", epsilon=0.3), coordination={"5": 1}), "quadrant"),
])
def test_bad_coordination_is_refused_in_one_line(kw, match):
    with pytest.raises(SceneError, match=match) as err:
        Scene(**kw)
    assert "\n" not in str(err.value)


def test_four_contact_methods_refuse_a_mix_and_say_what_to_use():
    scene = Scene(fabric=ISO86, coordination=MIX)
    with pytest.raises(SceneError, match="full-z"):
        check_method(scene, SolverConfig(method="full"))
    with pytest.raises(SceneError, match="attempted-load construction"):
        check_method(scene, SolverConfig(method="msa-1"))
    with pytest.raises(SceneError, match="quadrant"):  # full-z on the paper's quartered fabric
        check_method(Scene(), SolverConfig(method="full-z"))
    with pytest.raises(ConfigError, match="mixture"):
        check_method(scene, SolverConfig(method="full-z", proposal="gamma"))


# -- the map ------------------------------------------------------------------------------------------------
def _one_step_z4(cls):
    """One map step of the full solver and of ``cls`` on the same z = 4 grains from the same law."""
    n = 12_000
    rng = np.random.default_rng(SEED)
    theta = sample_angles(ZFabric(), 4, n, rng)
    cfg = SolverConfig(n_grains=n, k=16)
    full = FullSolver(Scene(fabric=ISO), cfg, solve_grains(theta))
    state = full.initial_state_from_contacts(draw_start_forces("exponential", 4 * n, 0.39, rng), theta.ravel(), None)
    _, s_full, _ = full.step(state, np.random.default_rng(SEED + 1))
    z = cls(Scene(fabric=ISO), cfg.replace(method="full-z"), ZGrains.from_angles({4: theta}))
    _, s_z, _ = z.step(ZFullState(state.density, state.lam, state.t_mean, state.t_var), np.random.default_rng(SEED + 2))
    (pa, fa), (pb, fb) = floor_of(s_full), floor_of(s_z)
    return l1_distance(pa, pb, E), same_law_scale(fa, fb)


def test_z4_step_is_the_full_solvers_map_and_a_wrong_measure_is_detected():
    """Same grains, same law: (s, t) with weight (t/2)/q(t) and (u, tau) with weight u/q(u) are one
    measure (cone.py), so the next P_f agree within 3 noise floors; without u^{z-3} they miss by > 5."""
    d, scale = _one_step_z4(ZFullSolver)
    assert d < 3 * scale, (d, scale)
    d_wrong, scale = _one_step_z4(DuDsigmaSolver)
    assert d_wrong > 5 * scale, (d_wrong, scale)  # measured 0.9 and 6.0 floors


def test_mix_step_is_the_prototypes_map():
    """The package's map and the 1-D prototype (edwards_full/mix.py) from the same law on the same mix
    grains: the next P_f within 3 noise floors, the mean force per z within 3 standard errors."""
    n = 8_000
    rng = np.random.default_rng(SEED + 3)
    angles = sample_mix(ZFabric(exclusion=0.86), Coordination(MIX), n, rng)
    grains = ZGrains.from_angles(angles)
    scene = Scene(fabric=ISO86, coordination=MIX)
    solver = ZFullSolver(scene, SolverConfig(method="full-z", n_grains=n, k=16), grains)
    state = solver.initial_state("exponential", np.random.default_rng(SEED + 4))
    _, sample, _ = solver.step(state, np.random.default_rng(SEED + 5))
    proto = MixSolver(ZFabric(exclusion=0.86), Coordination(MIX), MixConfig(n_grains=n, k=16), None,
                      angles={z: b.theta for z, b in zip(grains.zs, grains.blocks)})
    _, st = proto.step(MixState(state.density), np.random.default_rng(SEED + 6))
    pf_p, e, o = _laws(st.hist)
    pf, f = floor_of(sample)
    assert l1_distance(pf, pf_p, E) < 3 * same_law_scale(f, l1_distance(e, o, E) / math.sqrt(2))
    mine = sample.mean_force_by_z()
    overall = st.force_sum.sum() / st.contacts.sum()
    for i, (z, blk) in enumerate(zip(proto.zs, sample.blocks)):
        # MC error of a per-z mean from the grains' own estimates (their spread holds the geometry's too,
        # common to both solvers: an upper bound), for the difference of two independent estimates
        per_grain = np.sum(blk.weight * blk.u, axis=1)
        rel = math.sqrt(2) * per_grain.std() / math.sqrt(blk.n) / per_grain.mean()
        assert mine[z] == pytest.approx(st.force_sum[i] / st.contacts[i] / overall, rel=3 * rel), z


# -- the fixed point ------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def mix_solutions():
    cfg = SolverConfig(method="full-z", n_grains=2_000, k=16, max_iter=40)
    scene = Scene(fabric=ISO86, coordination=MIX)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a small population warns (noise floor): not under test
        return {start: solve(scene, cfg.replace(start=start), seed=SEED) for start in ("exponential", "uniform")}


def test_mix_fixed_point_from_two_start_laws(mix_solutions):
    (pa, fa), (pb, fb) = (floor_of(s.sample) for s in mix_solutions.values())
    assert all(s.converged for s in mix_solutions.values())
    assert l1_distance(pa, pb, E) < 3 * same_law_scale(fa, fb)


def test_per_z_outputs_are_consistent(mix_solutions):
    """Exact identities: the contact-weighted mean of <F>_z/<F> is 1; <w_x>/<|F_x|> = <z>/2 by statics."""
    from tests.test_schema import _check_against_table

    sol = mix_solutions["exponential"]
    ds = sol.dataset
    _check_against_table(ds, "solution", fmt={"lag": sol.config.lag})  # every name in the table
    z, ratio = ds["z"].values, ds["mean_F_ratio_z"].values
    share = ds["n_grains_z"].values * z / float(np.sum(ds["n_grains_z"].values * z))
    assert list(z) == [3, 4, 5, 6] and np.allclose(ds["P_z"].values, [MIX[str(v)] for v in z])
    assert float(np.sum(share * ratio)) == pytest.approx(1.0, abs=1e-12)
    assert np.all(np.diff(ratio) > 0)  # more contacts, more force per contact (measured: 0.70 ... 1.22)
    assert float(ds["ratio_wx_Fx"]) == pytest.approx(4.14 / 2, rel=1e-9)
    dfz = np.diff(ds["f"].values)[0]
    assert np.allclose(ds["P_f_z"].sum("f").values * dfz, 1.0, atol=1e-3)  # mass beyond f = 8 only
    assert np.all((ds["ess_z"].values > 0.3) & (ds["ess_z"].values <= 1))


def test_per_z_diagnostics_per_iteration_and_the_angle_target(mix_solutions):
    """History: the ESS fraction of each z every iteration, whose grain-weighted mean is the overall one
    (an exact identity), and the slice sampler's acceptance (1 where no rejection is needed).  P_theta of
    a mix is held against an independent draw of the mix's own fabric (every contact of n P(z) grains),
    not NaN: every bin within 4 combined sigma."""
    from edwards_full.dataset import theta_target

    sol = mix_solutions["exponential"]
    ds = sol.dataset
    counts = dict(zip(ds["z"].values.tolist(), ds["n_grains_z"].values.tolist()))
    n = sum(counts.values())
    mixed = sum(counts[z] * ds[f"ess_z{z}"].values for z in counts) / n
    np.testing.assert_allclose(mixed, ds["ess"].values, rtol=1e-10)
    assert np.all((ds["ess_z6"].values > 0) & (ds["ess_z6"].values <= 1))
    assert np.all(ds["slice_acceptance_z4"].values == 1) and np.all(ds["slice_acceptance_z3"].values == 1)
    assert np.all((ds["slice_acceptance_z5"].values > 0.1) & (ds["slice_acceptance_z5"].values < 1))
    target, err = ds["P_theta_target"].values, ds["P_theta_target_err"].values
    assert np.all(np.isfinite(target)) and np.all(err > 0)
    sigma = np.hypot(ds["P_theta_err"].values, err)
    assert np.all(np.abs(ds["P_theta"].values - target) < 4 * sigma)
    assert np.all(np.abs(target - 1) < 4 * err)  # a rotated fabric: flat, whatever the mix
    assert np.array_equal(theta_target(sol.scene, 2_000, sol.seed)[0], target)


def test_isotropic_mix_needs_no_angle_model(mix_solutions):
    """The symmetry reduction changes nothing: the same mix modelled on the reflect domain (P(F | theta)
    on [0, pi/2]) gives the 1-D model's P_f within 3 noise floors."""
    ref = mix_solutions["exponential"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        big = solve(ref.scene, ref.config.replace(model="reflect"), seed=SEED)
    (pa, fa), (pb, fb) = floor_of(ref.sample), floor_of(big.sample)
    assert big.solver.symmetry.level == "reflect"
    assert l1_distance(pa, pb, E) < 3 * same_law_scale(fa, fb)


def test_checkpoint_resume_and_file(tmp_path, mix_solutions):
    from edwards_full import io

    sol = mix_solutions["exponential"]
    path = sol.to_netcdf(tmp_path / "mix.nc")
    ds = io.read(path)
    assert ds.attrs["method"] == "full-z" and Scene.from_json(ds.attrs["scene"]) == sol.scene
    ck = tmp_path / "ck.nc"
    cfg = SolverConfig(method="full-z", n_grains=800, k=8, max_iter=2, min_iter=2)
    longer = dataclasses.replace(cfg, max_iter=4)  # max_iter counts the whole run, the resumed part included
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        solve(sol.scene, cfg, seed=1, checkpoint=ck, checkpoint_every=2)
        again = solve(sol.scene, longer, seed=1, resume=ck)
        whole = solve(sol.scene, longer, seed=1)
    assert len(again.result.history["residual"]) == 4
    # a resumed mix is the uninterrupted run (the per-z proposal state travels in the checkpoint)
    np.testing.assert_array_equal(again.result.history["residual"], whole.result.history["residual"])
    assert set(again.result.state.u_moments) == {3, 4, 5, 6}


def test_anisotropic_mix_under_a_tilt_runs_and_reaches_the_stress():
    """An anisotropic (not quartered) fabric, anisotropic stress: the full model ('reflect') and the tilt."""
    from edwards_full.scene import Stress

    scene = Scene(fabric=Fabric(kind="anisotropic", epsilon=0.3, quartered=False, exclusion=0.86),
                  stress=Stress(0.55, 0.45), coordination={"3": 0.2, "4": 0.6, "5": 0.2})
    cfg = SolverConfig(method="full-z", n_grains=1_000, k=16, max_iter=6, min_iter=2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sol = solve(scene, cfg, seed=SEED)
    assert sol.solver.symmetry.level == "reflect" and sol.solver.control == "tilt"
    assert isinstance(sol.sample, ZSample)
    assert sol.sample.load_ratio() == pytest.approx(0.55 / 0.45, rel=0.02)


def test_sample_of_a_mix_solution(tmp_path, mix_solutions):
    """Fresh grains of a mix's law (``sample``): P_st integrates to 1 over its grid; the four-contact
    statistics are refused in one line."""
    from edwards_full.errors import SamplingError
    from edwards_full.sampling import sample

    path = mix_solutions["exponential"].to_netcdf(tmp_path / "mix.nc")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = sample(path, 1_000, 1, stats=["pst"], chunk=500, threads=1)
    ds_, dt = (float(np.diff(ds[c].values)[0]) for c in ("pst_s", "pst_t"))
    mass = float(ds["P_st_fine"].sum()) * ds_ * dt + float(ds["pst_outside"]) / 1_000
    assert mass == pytest.approx(1.0, abs=1e-9)
    with pytest.raises(SamplingError, match="four-contact"):
        sample(path, 1_000, 1, stats=["pair"], chunk=500, threads=1)


def test_empirical_fabric_of_isotropic_grains_gives_the_isotropic_solution(mix_solutions):
    """An empirical fabric whose bank is drawn from the isotropic fabric (then rotated at random, as a
    packing's grains would be) is that fabric: P_f within 3 noise floors of the isotropic scene's."""
    from edwards_full.fabric import FABRIC_KINDS
    from edwards_full.zfabric import EmpiricalZFabric, register_empirical_fabric

    rng = np.random.default_rng(SEED + 9)
    bank = EmpiricalZFabric(sample_mix(ZFabric(exclusion=0.86), Coordination(MIX), 20_000, rng), name="test-bank")
    assert bank.coordination().probabilities == pytest.approx({3: 0.14, 4: 0.62, 5: 0.20, 6: 0.04})
    name = register_empirical_fabric(bank)
    only4 = register_empirical_fabric(EmpiricalZFabric({4: bank.angles[4]}, name="test-bank-z4"))
    try:
        with pytest.raises(SceneError, match="no grains with z = 3"):
            Scene(fabric=Fabric(kind=only4), coordination={"3": 0.5, "4": 0.5})
        ref = mix_solutions["exponential"]
        scene = Scene(fabric=Fabric(kind=name), coordination=MIX)
        assert scene.symmetry().level == "isotropic"
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sol = solve(scene, ref.config, seed=SEED + 1)
        (pa, fa), (pb, fb) = floor_of(ref.sample), floor_of(sol.sample)
        assert l1_distance(pa, pb, E) < 3 * same_law_scale(fa, fb)
    finally:
        FABRIC_KINDS.unregister("test-bank")
        FABRIC_KINDS.unregister("test-bank-z4")


def test_burn_in_on_a_share_of_every_z_reaches_the_same_fixed_point():
    """The default burn-in steps the first grains of every z in proportion (4096 of 10 000 here), then all
    of them; the history says so, the final stage has every grain of every z (not only the four-contact
    ones), and the law is the one without the stage within 3 noise floors."""
    scene = Scene(fabric=ISO86, coordination=MIX)
    cfg = SolverConfig(method="full-z", n_grains=10_000, k=16, max_iter=40)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        staged = solve(scene, cfg, seed=SEED)
        plain = solve(scene, cfg.replace(burn_in_grains=1.0), seed=SEED)
    g = np.asarray(staged.result.history["grains"])
    assert g[0] == 4096 and g[-1] == 10_000 and np.all(np.asarray(plain.result.history["grains"]) == 10_000)
    assert staged.sample.n % 10_000 == 0 and {b.z: b.n for b in staged.sample.blocks} == \
        {z: n * staged.sample.n // 10_000 for z, n in staged.solver.grains.counts.items()}
    (pa, fa), (pb, fb) = floor_of(staged.sample), floor_of(plain.sample)
    assert staged.converged and plain.converged
    assert l1_distance(pa, pb, E) < 3 * same_law_scale(fa, fb)
