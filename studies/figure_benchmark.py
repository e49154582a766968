"""Time of the main job's figures: each figure of ``plot_solution`` and ``plot_overlay``, built and saved apart.

    python -m studies.figure_benchmark --solutions OUT/full.nc OUT/msa-1.nc --repeats 3
    python -m studies.figure_benchmark --solutions OUT/full.nc OUT/msa-1.nc --format pdf --keep /tmp/figs
    python -m studies.figure_benchmark --solutions OUT/msa-1.nc OUT/full.nc --job --repeats 3

The solutions are the files ``edwards-full main --out OUT`` writes.  Per
repeat, every single-solution figure of every solution is built (the
``plot_*`` function without a path) and then saved (``save_figure``), and the
four overlay figures of all solutions together likewise: the same work as the
main job's ``plot_solution`` calls and its ``plot_overlay``.  The table gives,
per figure, the first repeat (``cold``: what the main job pays, once per
process, font and mathtext caches empty) and the fastest of the repeats, build
and save apart; the totals below it sum them, and the CPU time of each repeat
follows (on a shared machine wall time counts others' work too).  Matplotlib's import is timed
on its own (the main job pays it once).  Speed is measured here, never
asserted in tests.  Files go to a temporary directory unless ``--keep``.

With ``--job`` the calls themselves are timed instead, as the main job makes
them (``plot_solution`` of each solution in the order given, then
``plot_overlay`` of all), so that what they do around the figures counts too;
the first repeat is again the cold one.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path


def _figures(plots):
    """(name, builder(datasets, styles) -> Figure, per_solution) in the order the main job writes them."""
    single = [(Path(name).stem, fn, True) for name, fn in plots._SOLUTION_FIGURES]
    overlay = [(f"overlay_{n}", fn, False) for n, fn in (("pf", plots._overlay_pf), ("px", plots._overlay_px),
                                                          ("pw", plots._overlay_pw), ("pst", plots._overlay_pst))]
    return single + overlay


def _load(paths: list[Path]):
    """(the plots module, seconds its import took, the solutions by method)."""
    t0 = time.perf_counter()
    from edwards_full import plots  # matplotlib with it
    import_s = time.perf_counter() - t0
    from edwards_full.io import read

    datasets = {}
    for p in paths:
        ds = read(p)
        datasets[str(ds.attrs.get("method", p.stem))] = ds
    return plots, import_s, datasets


def run(paths: list[Path], repeats: int, fmt: str, dpi: float | None, outdir: Path) -> dict:
    plots, import_s, datasets = _load(paths)
    sty = plots._styles(datasets)
    rows: dict[tuple[str, str], list[tuple[float, float, int]]] = {}
    cpu = []  # CPU seconds of each repeat: on a shared machine wall time also counts others' work
    for rep in range(repeats):
        c0 = time.process_time()
        for name, fn, per_solution in _figures(plots):
            targets = [(lab, {lab: ds}) for lab, ds in datasets.items()] if per_solution else [("overlay", datasets)]
            for lab, dsets in targets:
                out = outdir / f"r{rep}" / lab / f"{name}.{fmt}"
                t1 = time.perf_counter()
                fig = fn(next(iter(dsets.values()))) if per_solution else fn(dsets, sty)
                t2 = time.perf_counter()
                plots.save_figure(fig, out, dpi)
                t3 = time.perf_counter()
                rows.setdefault((lab, name), []).append((t2 - t1, t3 - t2, out.stat().st_size))
        cpu.append(time.process_time() - c0)
    table = []
    for (lab, name), reps in rows.items():
        cold_b, cold_s, size = reps[0]
        table.append({"solution": lab, "figure": name, "cold_build_s": cold_b, "cold_save_s": cold_s,
                      "best_build_s": min(r[0] for r in reps), "best_save_s": min(r[1] for r in reps),
                      "bytes": size})
    return {"import_s": import_s, "repeats": repeats, "format": fmt, "dpi": dpi or plots.DPI, "rows": table,
            "cpu_s": cpu}


def run_job(paths: list[Path], repeats: int, fmt: str, dpi: float | None, outdir: Path) -> dict:
    plots, import_s, datasets = _load(paths)
    calls = [(f"plot_solution({lab})", lambda d, lab=lab, ds=ds: plots.plot_solution(ds, d / f"figures_{lab}", fmt, dpi))
             for lab, ds in datasets.items()]
    calls.append(("plot_overlay", lambda d: plots.plot_overlay(datasets, d / "figures_overlay", fmt, dpi)))
    reps = []
    for rep in range(repeats):
        row = {}
        c0 = time.process_time()
        for name, call in calls:
            t1 = time.perf_counter()
            call(outdir / f"r{rep}")
            row[name] = time.perf_counter() - t1
        row["cpu_s"] = time.process_time() - c0
        reps.append(row)
    return {"import_s": import_s, "repeats": repeats, "format": fmt, "dpi": dpi or plots.DPI, "job": reps}


def report_job(res: dict) -> str:
    names = [k for k in res["job"][0] if k != "cpu_s"]
    lines = [f"import edwards_full.plots (matplotlib): {res['import_s']:.3f} s; format {res['format']}, "
             f"dpi {res['dpi']}; the main job's calls, {res['repeats']} repeats (first: cold)",
             f"{'call':24s} " + " ".join(f"{f'rep {i}':>8s}" for i in range(res["repeats"]))]
    for n in names:
        lines.append(f"{n:24s} " + " ".join(f"{r[n]:8.3f}" for r in res["job"]))
    lines.append(f"{'total':24s} " + " ".join(f"{sum(r[n] for n in names):8.3f}" for r in res["job"]))
    lines.append(f"{'CPU':24s} " + " ".join(f"{r['cpu_s']:8.3f}" for r in res["job"]))
    return "\n".join(lines)


def report(res: dict) -> str:
    lines = [f"import edwards_full.plots (matplotlib): {res['import_s']:.3f} s; format {res['format']}, "
             f"dpi {res['dpi']}, {res['repeats']} repeats",
             f"{'solution':10s} {'figure':14s} {'cold build':>10s} {'cold save':>10s} {'best build':>10s} "
             f"{'best save':>10s} {'kB':>7s}"]
    for r in res["rows"]:
        lines.append(f"{r['solution']:10s} {r['figure']:14s} {r['cold_build_s']:10.3f} {r['cold_save_s']:10.3f} "
                     f"{r['best_build_s']:10.3f} {r['best_save_s']:10.3f} {r['bytes'] / 1e3:7.1f}")
    tot = {k: sum(r[k] for r in res["rows"]) for k in ("cold_build_s", "cold_save_s", "best_build_s", "best_save_s")}
    lines.append(f"{'total':25s} {tot['cold_build_s']:10.3f} {tot['cold_save_s']:10.3f} "
                 f"{tot['best_build_s']:10.3f} {tot['best_save_s']:10.3f} "
                 f"{sum(r['bytes'] for r in res['rows']) / 1e3:7.1f}")
    lines.append(f"cold total (build + save, as the main job pays): {tot['cold_build_s'] + tot['cold_save_s']:.3f} s; "
                 f"best total: {tot['best_build_s'] + tot['best_save_s']:.3f} s")
    lines.append(f"CPU time of each repeat (all figures): {', '.join(f'{c:.3f}' for c in res['cpu_s'])} s")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m studies.figure_benchmark", description=__doc__.split("\n")[0])
    ap.add_argument("--solutions", nargs="+", type=Path, required=True, help="solution files (.nc)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--format", default="png", choices=("png", "pdf", "svg"))
    ap.add_argument("--dpi", type=float, default=None)
    ap.add_argument("--keep", type=Path, default=None, help="write the figures here (kept) instead of a temp dir")
    ap.add_argument("--json", type=Path, default=None, help="also write the rows as JSON here")
    ap.add_argument("--job", action="store_true", help="time the main job's plot_solution / plot_overlay calls")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error("--repeats must be >= 1")
    for p in args.solutions:
        if not p.exists():
            ap.error(f"no such solution file: {p}")
    with tempfile.TemporaryDirectory() as tmp:
        res = (run_job if args.job else run)(args.solutions, args.repeats, args.format, args.dpi,
                                             args.keep or Path(tmp))
    print(report_job(res) if args.job else report(res))
    if args.json:
        args.json.write_text(json.dumps(res, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
