"""The pinned baseline and this tree, each installed as a new user installs it, side by side
(issue 33): a fresh virtual environment each (``python -m venv``), ``pip install <tree>``
(the README's ``pip install .``, from whatever package index pip is configured with), an
empty cache (numba's and matplotlib's), then the README's main command.

    python benchmarks/baseline_vs_main.py                      # baseline 15a572b, new HEAD
    python benchmarks/baseline_vs_main.py --new speed --warm-runs 5 --json out.json

Each tree is ``git archive``'d from this repository into a temporary folder (committed
files only: commit what you want measured) and installed into its own venv; the clock
starts after both installs. Timed, in this order, the two trees alternating so that the
shared machine's drifting load falls on both:

1. the **cold first** ``copterlab fly`` (exactly the README's command: the default
   mission, figures and report, the default run folder), in a fresh working folder, with
   ``XDG_CACHE_HOME`` (copterlab's numba cache folder lives under it) and
   ``MPLCONFIGDIR`` (matplotlib's font cache) pointing at empty folders: CPU (user +
   system, of the process and the children it waited for: what ``/usr/bin/time -f '%U
   %S'`` says) and wall seconds;
2. **warm** ``copterlab fly --out DIR`` and ``copterlab fly --no-plots --out DIR``,
   ``--warm-runs`` each (median CPU and wall);
3. **one vehicle**: ``copterlab bench --json --no-cli --no-studies --no-cold --threads 1
   --n-batch N`` (options both trees have; its ``single_steps_per_s``: the hover mission
   on the tricopter, aero on, ideal sensors, the PID cascade; the best of ``--repeat``),
   after a first call that compiles the batch kernel.

Printed: one line per run with the load average before and after, then a table of both
trees and new/baseline. Not a test: timings are this machine's, at its load
(docs/performance.md records them with the load average).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BASELINE = "15a572b"  # issue 33's pinned baseline


def _load() -> float:
    return round(os.getloadavg()[0], 2)


def export_tree(rev: str, dest: Path) -> str:
    """``git archive`` of ``rev`` into ``dest``; returns the full commit id."""
    commit = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--verify", f"{rev}^{{commit}}"],
                            capture_output=True, text=True, check=True).stdout.strip()
    dest.mkdir(parents=True)
    archive = subprocess.Popen(["git", "-C", str(REPO), "archive", commit],
                               stdout=subprocess.PIPE)
    subprocess.run(["tar", "-x", "-C", str(dest)], stdin=archive.stdout, check=True)
    if archive.wait() != 0:
        raise SystemExit(f"git archive {rev} failed")
    return commit


def install(tree: Path, venv: Path) -> float:
    """A fresh venv at ``venv`` with ``tree`` pip-installed into it; returns the seconds."""
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    py = venv / "bin" / "python"
    p = subprocess.run([str(py), "-m", "pip", "install", "--quiet", str(tree)],
                       capture_output=True, text=True)
    if p.returncode != 0:
        raise SystemExit(f"pip install {tree} failed:\n{p.stdout[-2000:]}{p.stderr[-3000:]}")
    return time.perf_counter() - t0


class Side:
    """One installed tree: its venv, its own empty caches and working folder."""

    def __init__(self, name: str, rev: str, root: Path) -> None:
        self.name, self.rev, self.root = name, rev, root
        self.tree, self.venv = root / "tree", root / "venv"
        self.cache, self.mpl, self.cwd = root / "cache", root / "mpl", root / "cwd"
        self.commit = ""
        self.install_s = 0.0
        self.runs: dict[str, list[dict]] = {}
        self._n = 0

    def env(self) -> dict[str, str]:
        env = {k: v for k, v in os.environ.items()
               if not (k.startswith("NUMBA_") or k.startswith("COPTERLAB_")
                       or k in ("PYTHONPATH", "VIRTUAL_ENV", "MPLBACKEND"))}
        env.update(XDG_CACHE_HOME=str(self.cache), MPLCONFIGDIR=str(self.mpl),
                   PATH=f"{self.venv / 'bin'}{os.pathsep}{os.environ.get('PATH', '')}")
        return env

    def setup(self) -> None:
        self.commit = export_tree(self.rev, self.tree)
        self.install_s = install(self.tree, self.venv)
        for d in (self.cache, self.mpl, self.cwd):
            d.mkdir()

    def run(self, kind: str, args: list[str]) -> dict:
        """``copterlab ARGS`` in this side's venv and working folder: CPU, wall, load."""
        exe = str(self.venv / "bin" / "copterlab")
        load0 = _load()
        ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        p = subprocess.run([exe, *args], env=self.env(), cwd=self.cwd, capture_output=True,
                           text=True)
        wall = time.perf_counter() - t0
        ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        if p.returncode not in (0, 1):
            raise SystemExit(f"{self.name}: copterlab {' '.join(args)} exited {p.returncode}:"
                             f"\n{p.stderr[-3000:]}")
        cpu = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
        rec = {"args": args, "exit": p.returncode, "cpu_s": cpu, "wall_s": wall,
               "load_before": load0, "load_after": _load(), "stdout": p.stdout}
        self.runs.setdefault(kind, []).append(rec)
        print(f"{self.name:8s} {kind:14s} {cpu:6.2f} s CPU {wall:6.2f} s wall "
              f"(load {load0} → {rec['load_after']})", flush=True)
        return rec

    def out(self) -> str:
        self._n += 1
        return str(self.cwd / f"warm-{self._n}")


def median(side: Side, kind: str, key: str) -> float:
    return statistics.median(r[key] for r in side.runs[kind])


def main() -> int:
    """Command line (see the module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--baseline", default=BASELINE, help=f"baseline commit (default {BASELINE})")
    ap.add_argument("--new", default="HEAD", help="the tree measured against it (default HEAD)")
    ap.add_argument("--warm-runs", type=int, default=3, help="warm runs of each command")
    ap.add_argument("--n-batch", type=int, default=200,
                    help="the bench's batch (timed too, not reported here)")
    ap.add_argument("--repeat", type=int, default=3, help="the bench's --repeat")
    ap.add_argument("--work", type=Path, help="work folder (default: a temporary one, removed)")
    ap.add_argument("--json", type=Path, help="write every run to this file")
    ns = ap.parse_args()
    if ns.warm_runs < 1 or ns.repeat < 1 or ns.n_batch < 1:
        raise SystemExit("baseline_vs_main.py: --warm-runs, --repeat and --n-batch must be >= 1")
    work = ns.work or Path(tempfile.mkdtemp(prefix="copterlab-baseline-"))
    work.mkdir(parents=True, exist_ok=True)
    sides = [Side("baseline", ns.baseline, work / "baseline"), Side("new", ns.new, work / "new")]
    try:
        for s in sides:
            s.setup()
            print(f"{s.name:8s} {s.commit[:10]} installed in {s.install_s:.0f} s", flush=True)

        def both(i: int) -> list[Side]:  # ABBA…: the order alternates run by run
            return sides if i % 2 == 0 else sides[::-1]

        for s in both(0):  # the README's command, exactly, on an empty cache
            s.run("cold fly", ["fly"])
        for i in range(ns.warm_runs):
            for s in both(i + 1):
                s.run("warm fly", ["fly", "--out", s.out()])
        for i in range(ns.warm_runs):
            for s in both(i):
                s.run("warm no-plots", ["fly", "--no-plots", "--out", s.out()])
        bench = ["bench", "--json", "--no-cli", "--no-studies", "--no-cold", "--threads", "1",
                 "--n-batch", str(ns.n_batch), "--repeat", str(ns.repeat)]
        for s in sides:  # compiles the batch kernel (not timed here)
            s.run("bench compile", bench)
        for i in range(2):
            for s in both(i):
                rec = s.run("bench", bench)
                rec["single_steps_per_s"] = json.loads(rec["stdout"])["single_steps_per_s"]
        b, n = sides
        rows = [("cold first `copterlab fly`: CPU s", "cold fly", "cpu_s"),
                ("cold first `copterlab fly`: wall s", "cold fly", "wall_s"),
                ("warm `copterlab fly`: CPU s (median)", "warm fly", "cpu_s"),
                ("warm `copterlab fly`: wall s (median)", "warm fly", "wall_s"),
                ("warm `fly --no-plots`: CPU s (median)", "warm no-plots", "cpu_s"),
                ("warm `fly --no-plots`: wall s (median)", "warm no-plots", "wall_s"),
                ("one vehicle: steps/s (median of 2)", "bench", "single_steps_per_s")]
        loads = [r[k] for s in sides for rs in s.runs.values() for r in rs
                 for k in ("load_before", "load_after")]
        print(f"\nbaseline {b.commit[:10]}, new {n.commit[:10]}; load average "
              f"{min(loads)}–{max(loads)}")
        print(f"| {'':40s} | {'baseline':>12s} | {'new':>12s} | new/baseline |")
        print(f"|{'-' * 42}|{'-' * 14}:|{'-' * 14}:|{'-' * 13}:|")
        for label, kind, key in rows:
            vb, vn = median(b, kind, key), median(n, kind, key)
            fmt = "{:12,.0f}" if key == "single_steps_per_s" else "{:12.2f}"
            print(f"| {label:40s} | {fmt.format(vb)} | {fmt.format(vn)} | {vn / vb:12.2f} |")
        if ns.json:
            ns.json.write_text(json.dumps({
                "load_average_range": [min(loads), max(loads)],
                "sides": {s.name: {"rev": s.rev, "commit": s.commit, "install_s": s.install_s,
                                   "runs": {k: [{kk: vv for kk, vv in r.items()
                                                 if kk != "stdout"} for r in rs]
                                            for k, rs in s.runs.items()}}
                          for s in sides}}, indent=1) + "\n")
    finally:
        if ns.work is None:
            shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
