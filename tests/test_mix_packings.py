"""The statistics of studies/mix_packings.py (the issue-13 table) on synthetic packings of known law.

Forces of 20 "packings" of 200 four-contact grains drawn from an exponential law of mean 1: held against
that law (the model side given as 10 batches of expected counts) every interval covers the truth and the
L1 sits at the resampling floor; held against a wrong law (gamma of shape 1.3, mean 1 too: a solve's f = F/<F>
always has mean 1; measured: shape 1.3 is the nearest of 1.1, 1.15, 1.2, 1.3 whose L1 interval clears
the right law's, KS clears it from 1.1) the L1 and KS intervals lie above the right one's.  Seeds
fixed; the tolerances are the 95 % intervals themselves (one in 20 of such checks could miss by chance
for an unlucky seed; this seed is fixed).
"""
from __future__ import annotations

import math

import numpy as np

from edwards_full.contacts import Contacts
from studies.mix_packings import BATCHES, EDGES, Measured, compare_row, model_stats


def _packings(n_pack=20, n_grains=200, seed=3):
    rng = np.random.default_rng(seed)
    g = np.arange(n_grains)
    i = np.concatenate([g, g])  # grain g touches g + 1 and g + 2 (mod n): every grain has four contacts
    j = np.concatenate([(g + 1) % n_grains, (g + 2) % n_grains])
    m = i.size
    return Contacts(force=rng.exponential(1.0, m * n_pack), theta=rng.uniform(0, 2 * np.pi, m * n_pack),
                    i=np.tile(i, n_pack), j=np.tile(j, n_pack), packing=np.repeat(np.arange(n_pack), m))


def _model(shape: float = 1.0, n: float = 1e7) -> dict:
    """A solve's batch histograms of a gamma law of mean 1 (shape 1: the exponential; expected counts: no
    noise).  Mean 1 as every solve's f = F/<F> has: a wrong law differs in shape, not in scale."""
    from scipy import stats

    cdf = stats.gamma(shape, scale=1.0 / shape).cdf(EDGES)
    h = np.append(np.diff(cdf), 1 - cdf[-1]) * n / BATCHES
    sol = {"batches": {"4": {"hist": np.tile(h, (BATCHES, 1)).tolist(), "sum_F": [n / BATCHES] * BATCHES,
                             "contacts": [n / BATCHES] * BATCHES}}}
    return model_stats(sol)["all"]


def test_own_law_is_covered_and_a_wrong_law_is_not():
    meas = Measured(_packings(), n_boot=400, seed=0).stats("all")
    right, wrong = compare_row(_model(1.0), meas), compare_row(_model(1.3), meas)  # exponential, gamma(1.3)
    assert right["L1_lo"] <= right["L1_noise_floor"] <= right["L1_hi"]
    # the model's CDF is piecewise linear on bins of 0.05 (error f'' h^2 / 8 = 3e-4 for this law) and each
    # packing is normalised by its own mean: KS reaches down to about 1e-3, not 0
    assert right["KS_lo"] < 0.003 < right["KS_hi"] < 0.03
    p_true = 1 - math.exp(-0.1)
    assert right["P_small_data_lo"] <= p_true <= right["P_small_data_hi"]
    assert right["tail_data_lo"] <= 1.0 <= right["tail_data_hi"]
    assert abs(right["tail_model"] - 1.0) < 0.01 and abs(right["P_small_model"] - p_true) < 1e-3
    assert right["L1_model_se"] < 1e-12  # no batch noise in expected counts
    assert wrong["L1_lo"] > right["L1_hi"] and wrong["KS_lo"] > right["KS_hi"]
