"""How long an interrupted solve takes to exit, and what it leaves (issue 14: 37-40 s, exit 0, the good
output replaced).

    python -m studies.interrupt_timing --tree . --grains 50000 --out rows.json

For each signal (SIGINT, SIGTERM): a good ``x.nc`` is put in place, ``edwards-full solve --method full
--grains N --seed 0 --out x.nc`` starts (a child of :class:`studies.robustness_table.Runner`, fork mode),
the signal comes when the progress line of iteration ``--at`` appears, and the row records the
seconds from the signal to the exit, the exit status, whether ``x.nc`` changed, and what was written.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import signal
import sys
import tempfile
import time
from pathlib import Path

from studies.robustness_table import Runner


def one(runner: Runner, sig: int, grains: int, at: int, method: str) -> dict:
    d = Path(tempfile.mkdtemp(prefix="interrupt-"))
    out = d / "x.nc"
    out.write_bytes(b"CDF\x01 a good earlier file (stand-in)")
    before = hashlib.sha256(out.read_bytes()).hexdigest()
    err = d / "err.txt"
    pid = runner.start(["solve", "--method", method, "--grains", str(grains), "--seed", "0", "--out", "x.nc"], d, err)
    mark = f"iter {at:3d}"
    while not (err.exists() and mark in err.read_text()):
        time.sleep(0.05)
    t0 = time.perf_counter()
    os.kill(pid, sig)
    rep = runner.wait(pid, timeout=600)
    took = time.perf_counter() - t0
    return {"signal": signal.Signals(sig).name, "method": method, "grains": grains, "at_iteration": at,
            "exit_s": round(took, 2), "rc": rep["rc"],
            "out_unchanged": hashlib.sha256(out.read_bytes()).hexdigest() == before if out.exists() else False,
            "written": sorted(p.name for p in d.iterdir() if p.name not in ("err.txt",)),
            "last_lines": err.read_text().strip().splitlines()[-2:]}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--tree", default=".")
    p.add_argument("--grains", type=int, default=50_000)
    p.add_argument("--at", type=int, default=3)
    p.add_argument("--method", default="full")
    p.add_argument("--out", default=None)
    a = p.parse_args(argv)
    runner = Runner(a.tree, "fork", isolated_cache=True)
    try:
        rows = [one(runner, s, a.grains, a.at, a.method) for s in (signal.SIGINT, signal.SIGTERM)]
    finally:
        runner.close()
    for r in rows:
        print(json.dumps(r), file=sys.stderr)
    if a.out:
        Path(a.out).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
