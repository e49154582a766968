"""Regenerate the stored identity references (tests/test_identity.py holds every change to them).

    python -m tests.reference.regenerate            # from the repository root

Writes, with fixed seeds and the compiled kernels on (the default when numba is installed):

- ``full.nc``, ``msa-1.nc``: the solutions of ``edwards-full main --grains 20000 --seed 0`` (the same
  two solves, without the figures);
- ``checkpoint.nc``: the checkpoint a 20 000-grain full solve writes after 5 iterations;
- ``sample.nc``: ``edwards-full sample full.nc --grains 20000 --seed 3 --chunk 5000 --stat pst
  --stat pair --stat upsilon``.

- ``versions.json``: the versions of the libraries that made them (``stack()``). Bit identity holds only
  on that stack: a newer numpy, scipy or numba moves the last bits of logs and sums (1e-15) and so of the
  fits that amplify them; tests/test_identity.py then checks the structure exactly and the values to a
  tolerance, and says so.

Regenerate only for a change that is meant to move these numbers or names, and say so in the commit.
"""
from __future__ import annotations

import json
import platform
import sys
import warnings
from pathlib import Path

HERE = Path(__file__).resolve().parent

#: the solves of ``edwards-full main --grains 20000`` (seed 0)
MAIN_GRAINS, MAIN_SEED = 20_000, 0
#: the checkpoint: a full solve stopped after CKPT_ITER iterations, its checkpoint written at iteration 5
CKPT_ITER = 5
#: the sample file
SAMPLE_GRAINS, SAMPLE_SEED, SAMPLE_CHUNK, SAMPLE_STATS = 20_000, 3, 5_000, ("pst", "pair", "upsilon")


#: the libraries whose versions decide the last bits of the references
STACK = ("numpy", "scipy", "numba", "llvmlite", "xarray", "netCDF4")


def stack() -> dict[str, str]:
    """Versions of Python and of the libraries in ``STACK`` (absent ones as ``"none"``)."""
    from importlib import metadata

    out = {"python": platform.python_version()}
    for name in STACK:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "none"
    return out


def stored_stack(where: Path = HERE) -> dict[str, str]:
    """The stack recorded beside the references (empty if none was recorded)."""
    try:
        return json.loads((where / "versions.json").read_text())
    except FileNotFoundError:
        return {}


def make_main(method: str):
    from edwards_full import Scene, SolverConfig, solve

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return solve(Scene(), SolverConfig(method=method, n_grains=MAIN_GRAINS), MAIN_SEED)


def make_checkpoint(path: Path) -> None:
    from edwards_full import Scene, SolverConfig, solve

    cfg = SolverConfig(method="full", n_grains=MAIN_GRAINS, max_iter=CKPT_ITER, min_iter=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        solve(Scene(), cfg, MAIN_SEED, checkpoint=path, checkpoint_every=CKPT_ITER)


def make_sample(solution: Path):
    from edwards_full.sampling import sample

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return sample(solution, SAMPLE_GRAINS, SAMPLE_SEED, stats=SAMPLE_STATS, chunk=SAMPLE_CHUNK, threads=1)


def main(out: Path = HERE) -> None:
    from edwards_full.io import write

    out.mkdir(parents=True, exist_ok=True)
    for method in ("full", "msa-1"):
        make_main(method).to_netcdf(out / f"{method}.nc")
    make_checkpoint(out / "checkpoint.nc")
    ds = make_sample(out / "full.nc")
    ds.attrs.pop("source_solution", None)  # a path: differs between checkouts
    write(ds, out / "sample.nc")
    (out / "versions.json").write_text(json.dumps(stack(), indent=1) + "\n")
    print(f"wrote the references in {out}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else HERE)
