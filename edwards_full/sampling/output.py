"""The sums of a sample as a Dataset: every statistic's variables and the run's attributes."""
from __future__ import annotations

from typing import TYPE_CHECKING, Any

import xarray as xr

from .. import provenance
from ..schema import entry, has_entry
from ..solver import solver_class
from .chunks import Partial
from .statistics import STATS

if TYPE_CHECKING:  # pragma: no cover
    from .law import Law

__all__ = ["to_dataset"]


def to_dataset(acc: Partial, law: "Law", names, n_grains, chunk, seed, interrupted, wall, where,
                source_path, call: str = "") -> xr.Dataset:
    data: dict[str, xr.Variable] = {}
    for name in names:
        sums = {k.split("/", 1)[1]: v for k, v in acc.arrays.items() if k.startswith(name + "/")}
        data.update(STATS[name].to_dataset(sums, acc.n_grains, law))
    dims = {d for var in data.values() for d in var.dims}
    coords = {k: v for k, v in data.items() if k in dims or (has_entry(k) and entry(k).coord)}  # (and bounds)
    data = {k: v for k, v in data.items() if k not in coords}
    src = law.source
    candidates = solver_class(law.method).candidate_loads
    attrs: dict[str, Any] = {
        "Conventions": "CF-1.8",
        "title": f"edwards_full large-sample statistics ({law.method}, exact protocol)",
        **provenance.attrs(call or f"edwards_full.sampling.sample(<Dataset>, {n_grains}, seed={seed}, "
                                   f"stats={tuple(names)!r}, chunk={chunk})"),
        "method": law.method, "stats": ",".join(names), "seed": int(seed), "chunk": int(chunk),
        "n_grains_requested": int(n_grains), "n_grains_done": int(acc.n_grains),
        "n_chunks_done": int(acc.n_chunks), "n_chunks": int(-(-n_grains // chunk)),
        "partial": int(bool(interrupted or acc.n_grains < n_grains)),
        "t_norm": float(law.t_norm), "F_norm": float(law.F_norm),
        "normalisation": "t/<t> with <t> the scene's target w_x + w_y; f = F/<F> with <F> the solution's mean_F; "
                         "every grain carries weight 1 (its candidates' weights sum to 1)",
        "protocol": "per chunk: fresh fabric draw, statics, one application of the solver's map with the "
                    "solution's stored law P(F | theta) and Lagrange multipliers; chunk i uses "
                    "SeedSequence(seed).spawn(n_chunks)[i]; sums added in chunk order",
        "mean_ess": float(acc.ess_sum / acc.n_grains) if acc.n_grains else float("nan"),
        "proposal": str(law.config.proposal) if candidates else "",
        "candidates": int(law.config.k) if candidates else 0,
        "proposal_u_mean": float(law.u_mean), "proposal_u_var": float(law.u_var),
        "wall_time": float(wall), "executed_on": where,
        "solver_warnings": " | ".join(f"{cls} in {n} of {acc.n_chunks} chunks, first: {msg}"
                                      for cls, n, msg in acc.warnings),
        "source_seed": int(src.get("seed", -1)), "source_n_grains": int(src.get("n_grains", -1)),
        "source_converged": int(src.get("converged", -1)),
        "source_scene": str(src.get("scene", law.scene.to_json())),
        "source_config": str(src.get("config", law.config.to_json())),
    }
    if source_path is not None:
        attrs["source_solution"] = source_path
    return xr.Dataset(data_vars=data, coords=coords, attrs=attrs)
