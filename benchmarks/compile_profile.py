"""What a command compiles, from a fresh numba cache: each dispatcher, its signatures and
its compile seconds (numba's ``numba:compile`` events).

    python benchmarks/compile_profile.py                       # copterlab fly path --no-plots
    python benchmarks/compile_profile.py -- fly hover --no-plots
    python benchmarks/compile_profile.py --json out.json -- trim tricopter

The command runs in a child process whose ``NUMBA_CACHE_DIR`` is a new temporary folder
(so everything compiles), as ``copterlab <args>`` would. Each ``numba:compile`` event is a
compile of one dispatcher for one signature (a cache load sends none); events nest when a
kernel compiles the kernels it calls. "self s" is the event's time less the nested
compiles (what this dispatcher's own typing, inlining and LLVM cost), "total s" includes
them. A dispatcher listed with several signatures compiled its body once for each: one
canonical dtype/layout per argument compiles it once. Kernels inlined at numba's IR level
(``inline="always"``) send no event of their own: their cost is in each caller's "self s".
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

_CHILD_ENV = "_COPTERLAB_COMPILE_PROFILE_OUT"


def _child(argv: list[str], out_path: str) -> int:
    """Run ``copterlab argv`` in this process, listening to numba's compile events."""
    from numba.core import event

    records: list[dict] = []
    stack: list[list] = []  # [record, t0, nested seconds]

    class _Listener(event.Listener):
        def on_start(self, ev) -> None:
            d = ev.data.get("dispatcher")
            fn = getattr(d, "py_func", None)
            name = (f"{fn.__module__}.{fn.__qualname__}" if fn is not None else repr(d))
            args = ev.data.get("args") or ()
            rec = {"kernel": name, "signature": "(" + ", ".join(str(a) for a in args) + ")",
                   "depth": len(stack), "parent": stack[-1][0]["kernel"] if stack else None}
            stack.append([rec, time.perf_counter(), 0.0])

        def on_end(self, ev) -> None:
            rec, t0, nested = stack.pop()
            total = time.perf_counter() - t0
            rec["total_s"] = total
            rec["self_s"] = total - nested
            if stack:
                stack[-1][2] += total
            records.append(rec)

    t0 = time.perf_counter()
    rc = 0
    with event.install_listener("numba:compile", _Listener()):
        from copterlab.cli import app

        try:
            app(argv, standalone_mode=False)
        except SystemExit as e:
            rc = int(e.code or 0)
    wall = time.perf_counter() - t0
    with open(out_path, "w", encoding="utf-8") as fh:
        json.dump({"argv": argv, "wall_s": wall, "rc": rc, "events": records}, fh)
    return rc


def profile(argv: list[str]) -> dict:
    """Run ``copterlab argv`` in a child process with a fresh numba cache folder; returns
    its wall time and every compile event (kernel, signature, self and total seconds)."""
    with tempfile.TemporaryDirectory(prefix="copterlab-cprof-") as tmp:
        out = os.path.join(tmp, "events.json")
        env = dict(os.environ, NUMBA_CACHE_DIR=os.path.join(tmp, "numba"))
        env[_CHILD_ENV] = out
        t0 = time.perf_counter()
        p = subprocess.run([sys.executable, __file__, "--child", "--", *argv], env=env,
                           cwd=tmp, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if p.returncode not in (0, 1) or not os.path.exists(out):
            raise SystemExit(f"copterlab {' '.join(argv)} failed ({p.returncode}):\n"
                             f"{p.stderr[-3000:]}")
        with open(out, encoding="utf-8") as fh:
            data = json.load(fh)
    data["process_wall_s"] = wall
    data["load_average"] = [round(v, 2) for v in os.getloadavg()]
    return data


def summarize(data: dict) -> str:
    """The events as a table: dispatchers by self time, their signatures, and the ones
    compiled for several signatures."""
    by_kernel: dict[str, dict] = {}
    for e in data["events"]:
        k = by_kernel.setdefault(e["kernel"], {"self_s": 0.0, "top_s": 0.0, "sigs": []})
        k["self_s"] += e["self_s"]
        if e["depth"] == 0:
            k["top_s"] += e["total_s"]
        k["sigs"].append(e["signature"])
    top = sum(e["total_s"] for e in data["events"] if e["depth"] == 0)
    lines = [f"copterlab {' '.join(data['argv'])}: process {data['process_wall_s']:.1f} s, "
             f"compiling {top:.1f} s (outermost events), {len(data['events'])} compiles of "
             f"{len(by_kernel)} dispatchers; load average {data['load_average']}",
             f"{'self s':>8} {'top s':>8} {'n':>3}  kernel"]
    for name, k in sorted(by_kernel.items(), key=lambda kv: -kv[1]["self_s"]):
        lines.append(f"{k['self_s']:8.2f} {k['top_s']:8.2f} {len(k['sigs']):3d}  {name}")
    multi = {n: k for n, k in by_kernel.items() if len(k["sigs"]) > 1}
    if multi:
        lines.append("compiled for several signatures:")
        for name, k in multi.items():
            lines.append(f"  {name}")
            lines.extend(f"    {s}" for s in k["sigs"])
    else:
        lines.append("no dispatcher was compiled for more than one signature")
    return "\n".join(lines)


def main() -> int:
    """Command line (see the module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", help="also write the events to this file")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("args", nargs="*", help="copterlab's arguments (after --)")
    ns = ap.parse_args()
    argv = ns.args or ["fly", "path", "--no-plots", "--out", "run"]
    if ns.child:
        return _child(argv, os.environ[_CHILD_ENV])
    data = profile(argv)
    print(summarize(data))
    if ns.json:
        with open(ns.json, "w", encoding="utf-8") as fh:
            json.dump(data, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
