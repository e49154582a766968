"""The studies that became sweeps write what their loops wrote: old against new on small cases.

    python -m studies.sweep_equivalence [--rev 299f135] [--only k_bias,stability,anisotropic_stress,speed_accuracy]

``--rev``: the commit whose ``studies/<study>.py`` is the loop (the last before the port, by default);
its file is loaded from git into a temporary module and run in this process beside the current study,
on the same small case.  The sweep runs BLAS on one thread (its bitwise guarantee across executors);
the old loop runs under ``threadpool_limits(1, "blas")`` too, so the two can agree bit for bit, and
``k_bias`` is also compared with the old loop on the default BLAS threads (what the published files were
made with).  Every variable is compared but the measured seconds.  Writes ``data/sweep_studies.json``.
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import xarray as xr

ROOT = Path(__file__).resolve().parents[1]
MEASURED = {"seconds", "wall_seconds"}


def _old(study: str, rev: str, tmp: Path):
    text = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:studies/{study}.py"], check=True,
                          capture_output=True, text=True).stdout
    text = text.replace("from .conventions", "from studies.conventions")
    path = tmp / f"old_{study}.py"
    path.write_text(text)
    spec = importlib.util.spec_from_file_location(f"old_{study}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _compare_ds(a: xr.Dataset, b: xr.Dataset) -> dict:
    out = {"same_names": sorted(a.variables) == sorted(b.variables)}
    for v in a.variables:
        if v in MEASURED or v not in b.variables:
            continue
        x, y = a[v].values, b[v].values
        if x.dtype.kind in "fiu":
            same = x.shape == y.shape and np.array_equal(x, y, equal_nan=True)
            out[v] = "identical" if same else float(np.nanmax(np.abs(x.astype(float) - y.astype(float))))
        else:
            out[v] = "identical" if list(x.ravel()) == list(y.ravel()) else "differs"
    return out


def _strip(x):
    if isinstance(x, dict):
        return {k: _strip(v) for k, v in x.items() if k not in MEASURED}
    if isinstance(x, list):
        return [_strip(v) for v in x]
    return x


def check_k_bias(old, tmp: Path) -> dict:
    from threadpoolctl import threadpool_limits

    from studies import k_bias

    ks, n, seeds = [4, 8], 1500, [1, 2]
    new = k_bias.run(ks, n, seeds, args=argparse.Namespace(out=str(tmp / "kb"), work=None, workers=None,
                                                           resume=False, quiet=True))
    o = old.run(ks, n, seeds, progress=lambda m: None)
    with threadpool_limits(limits=1, user_api="blas"):
        o1 = old.run(ks, n, seeds, progress=lambda m: None)
    return {"case": f"k {ks}, {n} grains, seeds {seeds}", "blas_1_thread": _compare_ds(o1, new),
            "blas_default_threads": _compare_ds(o, new)}


def _main_pair(old, new_mod, argv_old: list, argv_new: list) -> None:
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        assert old.main(argv_old) == 0
    assert new_mod.main(argv_new) == 0


def check_stability(old, tmp: Path) -> dict:
    from studies import stability

    a, b = tmp / "stab_old.nc", tmp / "stab_new.nc"
    _main_pair(old, stability, ["--quick", "--out", str(a), "--figures", str(tmp / "fo")],
               ["--quick", "--out", str(b), "--figures", str(tmp / "fn"), "--quiet"])
    da, db = xr.open_dataset(a).load(), xr.open_dataset(b).load()
    return {"case": "--quick", "blas_1_thread": {**_compare_ds(da, db),
                                                 "msa_vs_full": "identical" if da.attrs["msa_vs_full"] ==
                                                 db.attrs["msa_vs_full"] else "differs"},
            "msa_vs_full": json.loads(db.attrs["msa_vs_full"])}


def check_speed_accuracy(old, tmp: Path) -> dict:
    from studies import speed_accuracy

    a, b = tmp / "sa_old.nc", tmp / "sa_new.nc"
    args = ["--quick", "--ref-grains", "3000"]
    _main_pair(old, speed_accuracy, args + ["--out", str(a), "--figures", str(tmp / "fo")],
               args + ["--out", str(b), "--figures", str(tmp / "fn"), "--quiet"])
    da, db = xr.open_dataset(a).load(), xr.open_dataset(b).load()
    return {"case": " ".join(args), "blas_1_thread": {**_compare_ds(da, db),
                                                      "reference": "identical" if da.attrs["reference"] ==
                                                      db.attrs["reference"] else "differs"}}


def check_anisotropic_stress(old, tmp: Path) -> dict:
    from studies import anisotropic_stress

    args = ["--grains", "2000", "--seeds", "2", "--epsilons", "0.6", "--max-iter", "8", "--trace-iter", "2",
            "--trace-grains", "2000", "--fresh-chunks", "2", "--fresh-grains", "2000", "--k-check", "8"]
    a, b = tmp / "as_old.json", tmp / "as_new.json"
    _main_pair(old, anisotropic_stress, args + ["--out", str(a)], args + ["--out", str(b), "--quiet"])
    ja, jb = json.loads(a.read_text()), json.loads(b.read_text())
    return {"case": " ".join(args), "blas_1_thread": {"json_but_seconds": "identical" if _strip(ja) == _strip(jb)
                                                      else "differs"}}


CHECKS = {"k_bias": check_k_bias, "stability": check_stability, "anisotropic_stress": check_anisotropic_stress,
          "speed_accuracy": check_speed_accuracy}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rev", default="299f135")
    ap.add_argument("--only", default=",".join(CHECKS))
    ap.add_argument("--out", default=str(ROOT / "data" / "sweep_studies.json"))
    a = ap.parse_args(argv)
    got = {"rev": a.rev, "command": "python -m studies.sweep_equivalence " + " ".join(argv or sys.argv[1:])}
    tmp = Path(tempfile.mkdtemp(prefix="sweep_equivalence_"))
    try:
        for name in a.only.split(","):
            got[name] = CHECKS[name](_old(name, a.rev, tmp), tmp)
            sys.stderr.write(f"[sweep_equivalence] {name}: {json.dumps(got[name])[:400]}\n")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    Path(a.out).write_text(json.dumps(got, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
