"""Peak memory of a batch of 100 000 vehicles without a log (issue 33: ≤ 40 MiB of
resident-set growth summary-only; an earlier issue's ≤ 1 GB with the bundles).

    python benchmarks/batch_memory.py [--n 100000] [--duration 0.05]
    python benchmarks/batch_memory.py --summary-only [--chunk 4096]

Flies ``n`` tricopters (mass, thrust-coefficient scale, a rate gain and the wind
seed overridden per vehicle) for ``duration`` seconds of the hover mission with
light turbulence, and reports the process's peak resident set size before and
after (``resource.getrusage``, Linux: KiB), the batch's result arrays
(``nbytes``), and the time. The peak after minus before is what the batch added.
``--summary-only`` keeps only the summaries, the vehicles' bundles built a chunk
(``--chunk``) at a time (``run_plan(summary_only=True)``).
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np

import copterlab  # noqa: F401  (first: it points numba's cache at its own folder)


def _peak_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=100_000)
    ap.add_argument("--duration", type=float, default=0.05)
    ap.add_argument("--summary-only", action="store_true")
    ap.add_argument("--chunk", type=int, default=None)
    args = ap.parse_args()
    from copterlab.airframe import load_airframe
    from copterlab.missions import parse_wind_spec
    from copterlab.sim.loop.batch import simulate_batch

    a = load_airframe("tricopter")
    rng = np.random.default_rng(1)
    n = args.n
    ov = {"mass_kg": a.mass_kg * rng.uniform(0.95, 1.05, n),
          "thrust_coeff_scale": rng.uniform(0.98, 1.02, n),
          "control.rate.roll.kp": rng.uniform(20.0, 40.0, n),
          "wind.seed": np.arange(n, dtype=float)}
    # compile (or load) on a small batch first, so the peak below is the batch's own
    simulate_batch(a, "hover", n=4, overrides={k: v[:4] for k, v in ov.items()},
                   duration_s=0.01, wind=parse_wind_spec("light"))
    before = _peak_mib()
    t0 = time.perf_counter()
    r = simulate_batch(a, "hover", n=n, overrides=ov, duration_s=args.duration,
                       wind=parse_wind_spec("light"), summary_only=args.summary_only,
                       chunk=args.chunk)
    wall = time.perf_counter() - t0
    after = _peak_mib()
    held = sum(v.nbytes for v in vars(r).values() if isinstance(v, np.ndarray))
    held += sum(v.nbytes for v in ov.values())
    mode = (f"summary-only, chunks of {args.chunk or 'default'}" if args.summary_only
            else "bundles kept")
    print(f"n = {n}, {args.duration} s each, light turbulence, {mode}: {wall:.2f} s wall")
    print(f"peak RSS before the batch {before:.0f} MiB, after {after:.0f} MiB "
          f"(the batch added {after - before:.0f} MiB)")
    print(f"result and override arrays: {held / 2**20:.1f} MiB")


if __name__ == "__main__":
    main()
