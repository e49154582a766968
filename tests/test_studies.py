"""The studies' --quick modes run end to end and record what they must.

The four studies that loop over scenes (stability, speed_accuracy, k_bias, anisotropic_stress) are
sweeps (edwards_full.sweep); their tests run them on small populations (1000 grains, fewer points):
what they check is bookkeeping and the failure flags, which small populations raise as well (and
more readily), not the studies' numbers.  That the sweeps write the same files as the loops they
replaced is data/sweep_studies.md.
"""
from __future__ import annotations

import json

import numpy as np
import xarray as xr

from studies import speed_accuracy, stability


def test_stability_quick_records_every_failure_mode(tmp_path):
    out = tmp_path / "stab.nc"
    # the sweeps the checks below read (fabric_epsilon and damping raise no flag of their own)
    only = "grains,bandwidth,k,proposal-light-tail,stress_ratio"
    assert stability.main(["--quick", "--grains", "1000", "--max-iter", "15", "--only", only, "--out", str(out),
                           "--figures", str(tmp_path / "figs"), "--quiet"]) == 0
    ds = xr.open_dataset(out)
    sweep, outcome, warn = ds.sweep.values, ds.outcome.values, ds.warnings.values
    k1 = (sweep == "k") & (ds.value.values == 1)
    assert outcome[k1][0] == "error:SceneError"  # k = 1 refused before the solve
    light = (sweep == "proposal-light-tail") & (ds.value.values == 1)
    assert "ProposalTailWarning" in warn[light][0]
    hard = (sweep == "stress_ratio") & (ds.value.values == 2.0) & (ds.method.values == "full")
    flags = ("StressTargetWarning", "WeightDegeneracyWarning", "NonConvergenceWarning")
    assert all(any(f in w for f in flags) for w in warn[hard])  # flagged, never silently wrong
    few = (sweep == "grains") & (ds.value.values == 50)
    assert all("SmallPopulationWarning" in w for w in warn[few])
    big_bw = (sweep == "bandwidth") & (ds.value.values == 10.0)
    assert "OversmoothingWarning" in warn[big_bw][0]
    assert json.loads(ds.attrs["msa_vs_full"])
    assert len(ds.point) == sum(p[0] in only.split(",") for p in stability.sweeps(True))  # the refused one too
    assert (tmp_path / "figs" / "stability_map.png").exists()
    assert (tmp_path / "figs" / "pf_vs_anisotropy.png").exists()


def test_speed_accuracy_quick_writes_the_pareto_data(tmp_path):
    out = tmp_path / "sa.nc"
    # the exact density path (scikit-learn) costs grains x grid x iterations: 50 grains, not 300
    assert speed_accuracy.main(["--quick", "--ref-grains", "3000", "--grains", "300,1000", "--path-grains", "50",
                                "--out", str(out),
                                "--figures", str(tmp_path / "figs"), "--quiet"]) == 0
    ds = xr.open_dataset(out)
    assert np.all(ds.seconds.values > 0)
    conv = ds.converged.values == 1
    assert conv.sum() >= 0.8 * conv.size
    # more grains, smaller error, for the MSTE (noise-dominated)
    m = (ds.method.values == "msa-1") & (ds.path.values == "binned")
    n, e = ds.n_grains.values[m], ds.L1_Pf.values[m]
    assert e[np.argmax(n)] < e[np.argmin(n)]
    assert (tmp_path / "figs" / "pareto.png").exists()


def test_k_bias_quick_measures_against_the_largest_k(tmp_path):
    """The k sweep's bookkeeping: zero distance of the largest k to itself, a positive seed spread,
    every solve converged; run again with --resume (every point already has its file: nothing is
    solved), the same numbers."""
    from studies import k_bias

    out = tmp_path / "k.nc"
    argv = ["--quick", "--grains", "1000", "--out", str(out), "--quiet"]
    assert k_bias.main(argv) == 0
    with xr.open_dataset(out) as f:  # closed: the --resume run below writes the file again
        ds = f.load()
    assert list(ds.k.values) == [4, 16]
    assert np.all(ds.L1_to_largest_k.sel(k=16).values == 0)
    assert np.all(ds.L1_seed_to_seed.values > 0)
    assert np.all(ds.converged.values == 1)
    # the study's file keeps the solution files' conventions (CF, bounds, provenance: tests/cf_check.py)
    from .cf_check import check_file

    assert check_file(out, bins=["f"]) == []
    assert ds.attrs["history"].endswith("python -m studies.k_bias " + " ".join(argv))
    assert (tmp_path / "k.nc.work" / "k_bias.points").is_dir()  # the sweep's point files, beside the output
    assert k_bias.main(argv + ["--resume"]) == 0
    with xr.open_dataset(out) as f:
        again = f.load()
    for name in ds.data_vars:
        assert again[name].values.tobytes() == ds[name].values.tobytes(), name


def test_proposal_invariance_study_flags_the_light_tail(tmp_path):
    """The study's rows: the default against itself at L1 0, and the light-tailed proposal detected
    (ProposalTailWarning, log w growing along the largest loads) rather than trusted."""
    from studies import proposal_invariance

    out = tmp_path / "pi.json"
    # k = 8 (the default's 32 is for accuracy; the bookkeeping and the light tail's detection need none)
    assert proposal_invariance.main(["--grains", "2000", "--seeds", "2", "--k", "8", "--out", str(out)]) == 0
    got = json.loads(out.read_text())
    assert {r["name"] for r in got["rows"]} == set(proposal_invariance.PROPOSALS)
    assert all(r["L1_to_default_same_seed"] == 0 for r in got["rows"] if r["name"].endswith("(default)"))
    assert len(got["seed_to_seed_L1_default"]) == 1 and got["seed_to_seed_L1_default"][0] > 0
    light = got["light_tail"]
    assert "ProposalTailWarning" in light["warnings"] and light["tail_log_weight_slope"] > 0


def test_anisotropic_stress_study_runs(tmp_path):
    """The study writes its three parts; the semidefinite rows carry lambda_x = 0 (the form the
    solver uses), the antisymmetric row a nonzero lambda_x, and the trace one row per iteration."""
    from studies import anisotropic_stress

    out = tmp_path / "as.json"
    assert anisotropic_stress.main(["--grains", "2000", "--seeds", "1", "--epsilons", "--max-iter", "8",
                                    "--trace-iter", "2", "--trace-grains", "2000", "--fresh-chunks", "2",
                                    "--fresh-grains", "2000", "--k-check", "0", "--out", str(out),
                                    "--markdown", str(tmp_path / "as.md"),
                                    "--figure", str(tmp_path / "trace.png")]) == 0
    got = json.loads(out.read_text())
    assert [r["epsilon"] for r in got["natural"]] == [0.0]
    (semi,) = got["target"]["semidefinite"]
    assert semi["lambda_x"] == 0 and semi["lambda_y"] > 0
    assert got["target"]["antisymmetric"]["lambda_x"] < 0
    assert [len(tr["kappa_x"]) for tr in got["trace"]] == [2, 2]
    # fresh grains at the law's own lambda: per-chunk SD of the ratio 0.0022 at 10^5 grains
    # (data/anisotropic_stress.json), so about 0.011 for the mean of 2 chunks of 2000; 0.05 is 4.5 of those
    assert abs(got["target"]["fresh"]["mean"] / 1.5 - 1) < 0.05
    assert (tmp_path / "trace.png").stat().st_size > 0


def test_anisotropy_breakdown_records_the_history(tmp_path):
    """The study writes, per ratio, the per-iteration tail rate, ESS and multipliers data/stress.md quotes.
    At ratio 1.5 the solver must not pass for a solution: not converged, or flagged with warnings."""
    from studies import anisotropy_breakdown

    out = tmp_path / "ab.json"
    assert anisotropy_breakdown.main(["--ratios", "1.5", "--grains", "3000", "--max-iter", "10",
                                      "--out", str(out)]) == 0
    (row,) = json.loads(out.read_text())
    h = row["history"]
    assert row["ratio"] == 1.5 and len(h["tail_rate"]) == len(h["ess"]) >= 1
    assert all(np.isfinite(h["lambda_x"]))
    assert row["status"] != "converged" or row["warnings"]
