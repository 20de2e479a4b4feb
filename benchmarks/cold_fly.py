"""A cold first ``copterlab fly``, two source trees side by side: each run a new process
with a fresh, empty numba cache folder, the two trees alternating (ABAB…) so that the
shared machine's drifting load falls on both alike.

    git worktree add --detach ../copterlab-base <commit>      # the "before", nothing installed
    python benchmarks/cold_fly.py --base-src ../copterlab-base/src [--rounds 5] [--no-plots]

Each tree runs as ``PYTHONPATH=<src> python -m copterlab fly <mission> --json --out …``
(default mission ``path``, figures and report included as a user's first run has them).
Printed per run: wall time and CPU time (user + system, the prewarm helper included) of
the process, the flight's own ``compile_s`` and
``flight_wall_s`` (its --json), and the load average; then the medians and the ratio
new/base. ``--json FILE`` keeps every run.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def cold_fly(src: Path, args: list[str]) -> dict:
    """One cold ``copterlab fly`` of the tree at ``src`` in a fresh cache folder."""
    with tempfile.TemporaryDirectory(prefix="copterlab-coldfly-") as tmp:
        env = dict(os.environ, PYTHONPATH=str(src), NUMBA_CACHE_DIR=str(Path(tmp) / "numba"))
        cmd = [sys.executable, "-m", "copterlab", "fly", *args, "--json", "--out",
               str(Path(tmp) / "run")]
        load0 = os.getloadavg()[0]
        ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        p = subprocess.run(cmd, env=env, cwd=tmp, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    # user + system CPU of the process and of the children it waited for (the prewarm
    # helper): what `/usr/bin/time -f '%U %S'` reports, less sensitive to the load
    cpu = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
    if p.returncode not in (0, 1):
        raise SystemExit(f"{src}: copterlab fly failed ({p.returncode}):\n{p.stderr[-2000:]}")
    s = json.loads(p.stdout)
    return {"wall_s": wall, "cpu_s": cpu, "compile_s": s.get("compile_s"),
            "flight_wall_s": s.get("flight_wall_s"), "load_before": round(load0, 2),
            "load_after": round(os.getloadavg()[0], 2)}


def main() -> int:
    """Command line (see the module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--base-src", type=Path, required=True, help="src/ of the 'before' tree")
    ap.add_argument("--new-src", type=Path, default=Path(__file__).resolve().parents[1] / "src",
                    help="src/ of the 'after' tree (default: this checkout)")
    ap.add_argument("--rounds", type=int, default=5, help="runs of each tree")
    ap.add_argument("--mission", default="path")
    ap.add_argument("--no-plots", action="store_true", help="skip figures and report")
    ap.add_argument("--json", type=Path, help="write every run to this file")
    ns = ap.parse_args()
    args = [ns.mission] + (["--no-plots"] if ns.no_plots else [])
    runs: dict[str, list[dict]] = {"base": [], "new": []}
    trees = {"base": ns.base_src.resolve(), "new": ns.new_src.resolve()}
    for i in range(ns.rounds):
        order = ("base", "new") if i % 2 == 0 else ("new", "base")
        for name in order:
            r = cold_fly(trees[name], args)
            runs[name].append(r)
            print(f"{name:4s} round {i + 1}: {r['wall_s']:6.1f} s wall, {r['cpu_s']:6.1f} s CPU, "
                  f"{r['compile_s']:6.1f} s compiling, {r['flight_wall_s']:5.2f} s flying "
                  f"(load {r['load_before']} → {r['load_after']})", flush=True)
    med = {n: {k: statistics.median(r[k] for r in rs) for k in ("wall_s", "cpu_s", "compile_s")}
           for n, rs in runs.items()}
    loads = [r[k] for rs in runs.values() for r in rs for k in ("load_before", "load_after")]
    print(f"medians of {ns.rounds}: base {med['base']['wall_s']:.1f} s wall "
          f"({med['base']['cpu_s']:.1f} s CPU, {med['base']['compile_s']:.1f} s compiling), "
          f"new {med['new']['wall_s']:.1f} s ({med['new']['cpu_s']:.1f} s CPU, "
          f"{med['new']['compile_s']:.1f} s); new/base: wall "
          f"{med['new']['wall_s'] / med['base']['wall_s']:.2f}, CPU "
          f"{med['new']['cpu_s'] / med['base']['cpu_s']:.2f}, compile "
          f"{med['new']['compile_s'] / med['base']['compile_s']:.2f}; load average "
          f"{min(loads)}–{max(loads)}")
    if ns.json:
        ns.json.write_text(json.dumps({"args": args, "trees": {k: str(v) for k, v in
                                                               trees.items()},
                                       "runs": runs, "medians": med}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
