"""The coordination-mix theory against the jammed packings, with intervals (issue 13's table).

    nice -n 10 python -m studies.mix_packings --grains 250000            # the solves, one at a time
    python -m studies.mix_packings --report                             # the table: data/mix_packings.md

Rows: {z = 4 only, the packings' P(z)} x {uniform-angle isotropic fabric at exclusion pi/3, at the
packings' exclusion 0.86 rad (2 arcsin(0.5 / 1.2), the smallest gap between two contacts of 1:1.4
disks), the packings' own grains (the empirical fabric, ``zfabric.EmpiricalZFabric``, uniformly
rotated)}, method ``full-z`` (isotropic stress, k = 32, jackknife weights, the package's defaults),
against the packings at p = 1e-4 and 1e-5 (data/packings/p1e-4.nc, p1e-5.nc; the ``jammed_packings``
study).  The uniform-angle rows with z = 4 do not depend on the pressure and are solved once; the
packings' P(z) on uniform angles at pi/3 is refused by the package (z = 6 at pi/3 is one frozen hexagon).

Columns, for all contacts and for the contacts on 3-, 4-, 5- and 6-contact grains (a contact counts once
per z-grain it touches; f = F / <F>, <F> the mean over all contacts of the same packing, on the
measured side, and of the whole solution on the model side): L1 of the histogram densities (bins of 0.05
on [0, 8], the mass beyond 8 in the last), KS (the measured forces against the model's piecewise-linear
CDF on that grid), P(f < 0.1), the tail rate (``fits.fit_tail``: count-weighted log-linear fit over
1.5 < f < 4, the same on both sides) and the mean force of the subset over the mean of all contacts.

Intervals.  Measured side: a bootstrap over packings (400 replicas, the packings resampled with
replacement, as data/jammed_packings.md): percentile 95 % intervals for the packings' own statistics, the
basic (reflected) interval for L1 and KS (their replicas lie above the point).  Model side: the Monte Carlo
error of the final population, from 10 batches of grains (grain index mod 10 within each z; the grains
are independent): the standard error of a statistic is the batch values' standard deviation / sqrt(10),
and for L1 and KS the batch jackknife.  The seed-to-seed jitter of the fixed point is not in it (at 50 000
grains it was of the same size as the batch error, data/coordination_mix.md).

Every finished solve is written to data/mix_packings.json at once, with a checkpoint every 5 iterations
while it runs (data/mix_packings_checkpoints/, resumed on a restart): a stop loses nothing finished.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import time
import warnings
from pathlib import Path

import numpy as np

from edwards_full import Fabric, Scene, SolverConfig, solve
from edwards_full.fits import fit_tail
from edwards_full.fixedpoint import residual_grid

EDGES = residual_grid()
CENTRES = 0.5 * (EDGES[1:] + EDGES[:-1])
DX = float(EDGES[1] - EDGES[0])
N_BINS = EDGES.size - 1
BATCHES = 10
N_BOOT = 400
EXCLUSION = 0.86
PRESSURES = ("1e-4", "1e-5")
SUBSETS = ("all", "3", "4", "5", "6")
OUT = Path("data/mix_packings.json")
CKPT = Path("data/mix_packings_checkpoints")


def packings_path(p: str) -> Path:
    return Path(f"data/packings/p{p}.nc")


def _bank(p: str, contacts=None):
    """The packings' empirical fabric at pressure ``p``, registered as fabric kind ``packing-<p>``."""
    from edwards_full import contacts as contacts_io
    from edwards_full.zfabric import EmpiricalZFabric, register_empirical_fabric

    c = contacts if contacts is not None else contacts_io.read(packings_path(p))
    bank = EmpiricalZFabric.from_contacts(c, rotate=True, name=f"packing-{p}")
    register_empirical_fabric(bank)
    return bank


def solve_specs() -> list[dict]:
    """Every solve of the table, in the order they run (the closest rows of the 20 000-grain table first, so a
    stop keeps the most telling ones): label, coordination, fabric, the pressure it belongs to (None: all)."""
    specs = [{"label": "z4 | uniform pi/3", "coord": "z4", "fabric": "pi/3", "p": None}]
    for p in PRESSURES:
        specs += [{"label": f"z4 | empirical | p={p}", "coord": "z4", "fabric": "empirical", "p": p},
                  {"label": f"P(z) | empirical | p={p}", "coord": "pz", "fabric": "empirical", "p": p},
                  {"label": f"P(z) | uniform pi/3 | p={p}", "coord": "pz", "fabric": "pi/3", "p": p}]
    specs.append({"label": f"z4 | uniform {EXCLUSION}", "coord": "z4", "fabric": "excl", "p": None})
    specs += [{"label": f"P(z) | uniform {EXCLUSION} | p={p}", "coord": "pz", "fabric": "excl", "p": p}
              for p in PRESSURES]
    return specs


def scene_of(spec: dict) -> Scene:
    fabric = {"pi/3": Fabric(kind="isotropic"), "excl": Fabric(kind="isotropic", exclusion=EXCLUSION)}
    if spec["fabric"] == "empirical" or spec["coord"] == "pz":
        bank = _bank(spec["p"])
        fabric["empirical"] = Fabric(kind=bank.name)
        coord = {str(z): p for z, p in bank.coordination().probabilities.items()} if spec["coord"] == "pz" \
            else {"4": 1.0}
    else:
        coord = {"4": 1.0}
    return Scene(fabric=fabric[spec["fabric"]], coordination=coord)


# -- the model side: batch histograms of the final population ----------------------------------------------
def batch_histograms(sample, batches: int = BATCHES) -> dict:
    """Per z and per batch of grains (index mod ``batches`` within each z): the weighted histogram of
    f = F / <F> (<F> of the whole sample) on :data:`EDGES` plus the mass beyond, the weighted sum of forces
    and the weighted number of contacts.  Returns lists (JSON)."""
    sumF = sum(float(np.sum(b.weight * b.u)) for b in sample.blocks)
    n_c = sum(float(np.sum(b.weight)) * b.z for b in sample.blocks)
    mean = sumF / n_c
    out = {}
    for b in sample.blocks:
        hist = np.zeros((batches, N_BINS + 1))
        step = max(256, (1 << 19) // (b.z * sample.k))
        for c in range(0, b.n, step):
            sl = slice(c, min(c + step, b.n))
            F = b.forces(sl)
            ix = np.minimum(F * (1.0 / (mean * DX)), N_BINS).astype(np.intp)
            batch = (np.arange(sl.start, sl.stop) % batches)[:, None, None]
            w = np.broadcast_to(b.weight[sl][..., None], F.shape)
            hist += np.bincount((ix + batch * (N_BINS + 1)).ravel(), weights=w.ravel(),
                                minlength=batches * (N_BINS + 1)).reshape(batches, N_BINS + 1)
        g = np.arange(b.n) % batches
        wu = np.bincount(g, weights=np.sum(b.weight * b.u, axis=1), minlength=batches)
        wn = np.bincount(g, weights=np.sum(b.weight, axis=1), minlength=batches) * b.z
        out[str(b.z)] = {"hist": hist.tolist(), "sum_F": wu.tolist(), "contacts": wn.tolist()}
    return out


def run_solve(spec: dict, grains: int, seed: int, log=print) -> dict:
    t0 = time.perf_counter()
    try:
        scene = scene_of(spec)
    except Exception as err:  # z = 6 at pi/3: the package refuses; the row says why
        return {**spec, "refused": f"{type(err).__name__}: {err}"}
    cfg = SolverConfig(method="full-z", n_grains=grains)
    CKPT.mkdir(parents=True, exist_ok=True)
    ck = CKPT / (spec["label"].replace(" ", "").replace("|", "_").replace("/", "") + f"_{grains}_{seed}.nc")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sol = solve(scene, cfg, seed=seed, checkpoint=ck, resume=ck if ck.exists() else None,
                    progress=lambda it, h: log(f"  [{spec['label']}] iteration {it}: residual "
                                               f"{h['residual'][-1]:.4g}", flush=True))
    s = sol.sample
    hist = sol.result.history
    out = {**spec, "grains": grains, "seed": seed, "k": cfg.k, "seconds": time.perf_counter() - t0,
           "converged": bool(sol.converged), "iterations": len(hist["residual"]), "message": sol.result.message,
           "coordination": {str(z): p for z, p in scene.coordination}, "fabric_kind": scene.fabric.kind,
           "exclusion": scene.fabric.exclusion, "warnings": sorted({type(c.message).__name__ for c in caught}),
           "ess_by_z": {str(z): v for z, v in s.ess_by_z().items()},
           "mean_force_ratio": {str(z): v for z, v in s.mean_force_by_z().items()},
           "batches": batch_histograms(s), "resumed": ck.exists()}
    try:
        ck.unlink()
    except OSError:
        pass
    return out


def run_all(grains: int, seed: int, only=None, out: Path = OUT, log=print) -> dict:
    done = json.loads(out.read_text()) if out.exists() else {"solves": []}
    have = {(r["label"], r.get("grains"), r.get("seed")) for r in done["solves"]}
    have |= {(r["label"], None, None) for r in done["solves"] if "refused" in r}
    for spec in solve_specs():
        if only and spec["label"] not in only:
            continue
        if (spec["label"], grains, seed) in have or (spec["label"], None, None) in have:
            continue
        log(f"[mix_packings] {spec['label']} at {grains} grains, seed {seed}; load {os.getloadavg()[0]:.1f}",
            flush=True)
        r = run_solve(spec, grains, seed, log)
        r["load_before"] = os.getloadavg()[0]
        done["solves"].append(r)
        out.write_text(json.dumps(done))
        log(f"[mix_packings] {spec['label']}: {r.get('refused') or (str(r['iterations']) + ' iterations, ' + format(r['seconds'], '.0f') + ' s, converged ' + str(r['converged']))}",
            flush=True)
    return done


# -- statistics -------------------------------------------------------------------------------------------
def _density(h: np.ndarray) -> np.ndarray:
    """Histogram (..., N_BINS + 1, the last the mass beyond) -> density on EDGES (normalised over all mass)."""
    return h[..., :-1] / (h.sum(axis=-1, keepdims=True) * DX)


def _l1(p: np.ndarray, q: np.ndarray, hp: np.ndarray | None = None, hq: np.ndarray | None = None) -> np.ndarray:
    """L1 of two densities on EDGES plus the difference of the masses beyond 8."""
    d = np.abs(p - q).sum(axis=-1) * DX
    if hp is not None:
        d = d + np.abs(hp[..., -1] / hp.sum(axis=-1) - hq[..., -1] / hq.sum(axis=-1))
    return d


def _tail(dens: np.ndarray, n: float) -> float:
    return float(fit_tail(CENTRES, dens, n).get("kappa", np.nan))


def model_stats(sol: dict) -> dict:
    """Per subset: the density (all batches), P(f<0.1), tail rate, mean force ratio, each with its batch SE,
    and the batch densities (for the jackknife of L1 and KS)."""
    per_z = {z: {k: np.asarray(v, float) for k, v in d.items()} for z, d in sol["batches"].items()}
    h_all = sum(d["hist"] for d in per_z.values())
    F_all = sum(d["sum_F"] for d in per_z.values())
    n_all = sum(d["contacts"] for d in per_z.values())
    out = {}
    for sub in SUBSETS:
        if sub == "all":
            h, F, n = h_all, F_all, n_all
        elif sub in per_z:
            h, F, n = per_z[sub]["hist"], per_z[sub]["sum_F"], per_z[sub]["contacts"]
        else:
            continue
        B = h.shape[0]
        dens_b = _density(h)
        dens = _density(h.sum(axis=0))
        small = h[:, :2].sum(axis=1) / h.sum(axis=1)  # P(f < 0.1): the bins [0, 0.05), [0.05, 0.1)
        tails = np.array([_tail(d, 1e6) for d in dens_b])
        ratio_b = (F / n) / (F_all / n_all)
        se = lambda v: float(np.std(v, ddof=1) / math.sqrt(B))  # noqa: E731
        # the leave-one-batch-out densities, for the jackknife of the distances
        loo = _density(h.sum(axis=0)[None, :] - h)
        out[sub] = {"hist": h.sum(axis=0), "dens": dens, "loo": loo, "loo_hist": h.sum(axis=0)[None, :] - h,
                    "P_small": float(h[:, :2].sum() / h.sum()), "P_small_se": se(small),
                    "tail": _tail(dens, 1e6), "tail_se": se(tails),
                    "ratio": float(F.sum() / n.sum() / (F_all.sum() / n_all.sum())), "ratio_se": se(ratio_b)}
    return out


def _jack_se(values: np.ndarray) -> float:
    B = values.size
    return float(math.sqrt((B - 1) / B * np.sum((values - values.mean()) ** 2)))


class Measured:
    """A packings file's forces by subset, per packing normalised by its mean over all contacts, with the
    per-packing histograms a bootstrap over packings resamples."""

    FINE = 10  # the KS grid: bins of DX / FINE

    def __init__(self, contacts, n_boot: int = N_BOOT, seed: int = 0) -> None:
        F = np.asarray(contacts.force, float)
        pk = np.unique(contacts.packing, return_inverse=True)[1]
        self.n_pack = int(pk.max()) + 1
        mean_p = np.bincount(pk, weights=F) / np.bincount(pk)
        f = F / mean_p[pk]
        zi, zj = contacts.coordination()
        self.f, self.pack, self.n_boot = {}, {}, n_boot
        self.f["all"], self.pack["all"] = f, pk
        for z in SUBSETS[1:]:
            z = int(z)
            self.f[str(z)] = np.concatenate([f[zi == z], f[zj == z]])
            self.pack[str(z)] = np.concatenate([pk[zi == z], pk[zj == z]])
        rng = np.random.default_rng(seed)
        self.W = rng.multinomial(self.n_pack, np.full(self.n_pack, 1.0 / self.n_pack), size=n_boot).astype(float)
        self.n_contacts = contacts.n
        self.P_z = contacts.coordination_distribution(8).tolist()

    def per_packing(self, sub: str, fine: int = 1) -> np.ndarray:
        """Histogram per packing, shape (n_pack, fine N_BINS + 1), the last column the mass beyond 8."""
        nb = N_BINS * fine
        ix = np.minimum(self.f[sub] * (fine / DX), nb).astype(np.intp)
        return np.bincount(ix + self.pack[sub] * (nb + 1), minlength=self.n_pack * (nb + 1)).reshape(
            self.n_pack, nb + 1).astype(float)

    def stats(self, sub: str) -> dict:
        """The point and the bootstrap replicas of the measured statistics of subset ``sub``."""
        H = self.per_packing(sub)
        Hf = self.per_packing(sub, self.FINE)
        sums = np.bincount(self.pack[sub], weights=self.f[sub], minlength=self.n_pack)
        h0, hb = H.sum(axis=0), self.W @ H
        cnt0, cntb = float(h0.sum()), hb.sum(axis=1)
        return {"n": int(cnt0), "hist": h0, "hist_rep": hb, "fine": Hf.sum(axis=0), "fine_rep": self.W @ Hf,
                "P_small": float(h0[:2].sum() / cnt0), "P_small_rep": hb[:, :2].sum(axis=1) / cntb,
                "tail": _tail(_density(h0), cnt0),
                "tail_rep": np.array([_tail(d, c) for d, c in zip(_density(hb), cntb)]),
                "mean": float(sums.sum() / cnt0), "mean_rep": (self.W @ sums) / cntb,
                "sorted": np.sort(self.f[sub])}


def _ks_exact(fs: np.ndarray, dens: np.ndarray) -> float:
    cdf = np.concatenate([[0.0], np.cumsum(dens * DX)])
    ecdf_hi = np.arange(1, fs.size + 1) / fs.size
    ecdf_lo = np.arange(0, fs.size) / fs.size
    m = np.interp(fs, EDGES, cdf, right=cdf[-1])
    return float(max(np.max(np.abs(ecdf_hi - m)), np.max(np.abs(ecdf_lo - m))))


def _ks_binned(fine: np.ndarray, dens: np.ndarray) -> np.ndarray:
    """KS at the fine grid's edges of histogram(s) ``fine`` (..., FINE N_BINS + 1) against a density on EDGES."""
    cdf = np.concatenate([[0.0], np.cumsum(dens * DX)])
    x = np.linspace(0.0, EDGES[-1], fine.shape[-1])
    m = np.interp(x, EDGES, cdf)
    e = np.cumsum(fine, axis=-1)[..., :-1] / fine.sum(axis=-1, keepdims=True)
    e = np.concatenate([np.zeros(e.shape[:-1] + (1,)), e], axis=-1)
    return np.max(np.abs(e - m), axis=-1)


def compare_row(model: dict, meas: dict) -> dict:
    """Model (one subset of :func:`model_stats`) against measured (:meth:`Measured.stats`)."""
    q = lambda a: np.nanpercentile(a, [2.5, 97.5])  # noqa: E731
    dm, hm = model["dens"], model["hist"]
    dd = _density(meas["hist"])
    L1 = float(_l1(dd, dm, meas["hist"], hm))
    L1_rep = _l1(_density(meas["hist_rep"]), dm[None, :], meas["hist_rep"], np.broadcast_to(hm, meas["hist_rep"].shape))
    L1_floor = float(np.mean(_l1(_density(meas["hist_rep"]), dd[None, :], meas["hist_rep"],
                                 np.broadcast_to(meas["hist"], meas["hist_rep"].shape))))
    lo, hi = q(L1_rep)
    L1_model_se = _jack_se(_l1(dd[None, :], model["loo"], np.broadcast_to(meas["hist"], model["loo_hist"].shape),
                               model["loo_hist"]))
    ks = _ks_exact(meas["sorted"], dm)
    ks_self = float(_ks_binned(meas["fine"], dm))
    ks_rep = _ks_binned(meas["fine_rep"], dm[None, :]) + (ks - ks_self)
    klo, khi = q(ks_rep)
    ks_model_se = _jack_se(np.array([_ks_binned(meas["fine"], d) for d in model["loo"]]))
    plo, phi = q(meas["P_small_rep"])
    tlo, thi = q(meas["tail_rep"])
    mlo, mhi = q(meas["mean_rep"])
    return {"L1": L1, "L1_lo": float(2 * L1 - hi), "L1_hi": float(2 * L1 - lo), "L1_noise_floor": L1_floor,
            "L1_model_se": L1_model_se,
            "KS": ks, "KS_lo": float(2 * ks - khi), "KS_hi": float(2 * ks - klo), "KS_model_se": ks_model_se,
            "P_small_model": model["P_small"], "P_small_model_se": model["P_small_se"],
            "P_small_data": meas["P_small"], "P_small_data_lo": float(plo), "P_small_data_hi": float(phi),
            "tail_model": model["tail"], "tail_model_se": model["tail_se"],
            "tail_data": meas["tail"], "tail_data_lo": float(tlo), "tail_data_hi": float(thi),
            "ratio_model": model["ratio"], "ratio_model_se": model["ratio_se"],
            "ratio_data": meas["mean"], "ratio_data_lo": float(mlo), "ratio_data_hi": float(mhi),
            "n_data": meas["n"], "L1_rep": L1_rep}


def comparisons(done: dict, n_boot: int = N_BOOT, seed: int = 0) -> dict:
    """Every finished solve against the packings of its pressure (shared rows: against both)."""
    from edwards_full import contacts as contacts_io

    out = {}
    for p in PRESSURES:
        c = contacts_io.read(packings_path(p))
        meas = Measured(c, n_boot, seed)
        mstats = {sub: meas.stats(sub) for sub in SUBSETS}
        out[p] = {"n_contacts": meas.n_contacts, "n_packings": meas.n_pack, "P(z)": meas.P_z, "rows": {}}
        for sol in done["solves"]:
            if sol["p"] not in (None, p):
                continue
            label = sol["label"].replace(f" | p={p}", "")
            if "refused" in sol:
                out[p]["rows"][label] = {"refused": sol["refused"]}
                continue
            ms = model_stats(sol)
            row = {sub: compare_row(ms[sub], mstats[sub]) for sub in SUBSETS if sub in ms and mstats[sub]["n"] > 0}
            row["_solve"] = {k: sol[k] for k in ("grains", "seed", "iterations", "seconds", "converged",
                                                 "ess_by_z", "coordination", "exclusion", "fabric_kind")}
            out[p]["rows"][label] = row
    return out


# -- the table ---------------------------------------------------------------------------------------------
def _f(x, nd=3):
    return "" if x is None or not np.isfinite(x) else f"{x:.{nd}f}"


def report(cmp: dict) -> str:
    lines = []
    for p, block in cmp.items():
        lines += [f"### p = {p}: {block['n_packings']} packings, {block['n_contacts']} contacts, "
                  f"P(z = 3..6) = {', '.join(f'{x:.3f}' for x in block['P(z)'][3:7])}", "",
                  "| P(z) | fabric | subset | L1 [95 %] (floor; model SE) | KS [95 %] (model SE) | P(f<0.1) model | "
                  "P(f<0.1) packings [95 %] | tail model | tail packings [95 %] | <F>_z/<F> model | "
                  "<F>_z/<F> packings [95 %] |", "|---|---|---|---|---|---|---|---|---|---|---|"]
        for label, row in block["rows"].items():
            coord, fabric = label.split(" | ")[:2]
            if "refused" in row:
                lines.append(f"| {coord} | {fabric} | refused by the package: {row['refused'].split('}: ', 1)[-1]} |||||||||")
                continue
            for sub in SUBSETS:
                if sub not in row:
                    continue
                r = row[sub]
                lines.append(
                    f"| {coord} | {fabric} | {'all' if sub == 'all' else 'z' + sub} | "
                    f"{_f(r['L1'])} [{_f(r['L1_lo'])}, {_f(r['L1_hi'])}] ({_f(r['L1_noise_floor'])}; {_f(r['L1_model_se'], 4)}) | "
                    f"{_f(r['KS'])} [{_f(r['KS_lo'])}, {_f(r['KS_hi'])}] ({_f(r['KS_model_se'], 4)}) | "
                    f"{_f(r['P_small_model'], 4)} ± {_f(r['P_small_model_se'], 4)} | "
                    f"{_f(r['P_small_data'], 4)} [{_f(r['P_small_data_lo'], 4)}, {_f(r['P_small_data_hi'], 4)}] | "
                    f"{_f(r['tail_model'])} ± {_f(r['tail_model_se'])} | "
                    f"{_f(r['tail_data'])} [{_f(r['tail_data_lo'])}, {_f(r['tail_data_hi'])}] | "
                    + ("" if sub == "all" else f"{_f(r['ratio_model'])} ± {_f(r['ratio_model_se'])}") + " | "
                    + ("" if sub == "all" else f"{_f(r['ratio_data'])} [{_f(r['ratio_data_lo'])}, "
                                               f"{_f(r['ratio_data_hi'])}]") + " |")
        lines += ["", "Closest rows (all contacts, by L1; paired over the same bootstrap replicas: the L1 "
                  "difference to the runner-up and its 95 % interval):", ""]
        allrows = [(lab, r["all"]) for lab, r in block["rows"].items() if "all" in r]
        allrows.sort(key=lambda x: x[1]["L1"])
        for (lab, r), nxt in zip(allrows, allrows[1:] + [None]):
            extra = ""
            if nxt is not None:
                d = np.asarray(nxt[1]["L1_rep"]) - np.asarray(r["L1_rep"])
                lo, hi = np.percentile(d, [2.5, 97.5])
                extra = (f"; next ({nxt[0]}) further by {nxt[1]['L1'] - r['L1']:.3f} [{lo:.3f}, {hi:.3f}] "
                         f"(model SEs {r['L1_model_se']:.4f}, {nxt[1]['L1_model_se']:.4f})")
            lines.append(f"- {lab}: L1 {r['L1']:.3f}{extra}")
        lines.append("")
    return "\n".join(lines)


def _jsonable(cmp: dict) -> dict:
    def conv(x):
        if isinstance(x, dict):
            return {k: conv(v) for k, v in x.items() if k != "L1_rep"}
        if isinstance(x, np.ndarray):
            return x.tolist()
        if isinstance(x, (np.floating, np.integer)):
            return x.item()
        return x
    return conv(cmp)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grains", type=int, default=250_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--only", nargs="+", help="labels of the solves to run (default: all not yet done)")
    ap.add_argument("--out", default=str(OUT))
    ap.add_argument("--report", action="store_true", help="compare the finished solves with the packings; "
                    "write the table to data/mix_packings.md and the comparisons into --out")
    ap.add_argument("--n-boot", type=int, default=N_BOOT)
    args = ap.parse_args(argv)
    out = Path(args.out)
    if args.report:
        done = json.loads(out.read_text())
        cmp = comparisons(done, args.n_boot)
        text = report(cmp)
        done["comparisons"] = _jsonable(cmp)
        out.write_text(json.dumps(done))
        print(text)
        return
    run_all(args.grains, args.seed, args.only, out)


if __name__ == "__main__":
    main()
