"""Environment steps per second of copterlab.envs: the single env and the vector env.

    python benchmarks/rl_env_steps.py [--n 1,64,1024,16384] [--task hover] [--action rates]

One environment step is ``dt_control`` = 20 ms of flight: 20 physics steps (RK4 at
1 kHz, the full tricopter model: motors, ESC, LiPo, tail servo, gear, wind) and 10
samples of copterlab's inner loops, then the observation and the reward. Actions are
random in [-1, 1] (drawn before the clock starts), so vehicles crash and autoreset as
in early training; the next-step autoreset is part of the timed step. Each figure is
the median of ``--repeats`` timed blocks after a warm-up block (compilation excluded),
wall clock; the machine's load average is printed with it (docs/performance.md). Fleets
of at least ``PARALLEL_MIN_VEHICLES`` are timed on one thread and on numba's count
(smaller ones always run on one).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np


def single_rate(task: str, action: str, steps: int, repeats: int) -> float:
    """Env-steps/s of :class:`copterlab.envs.single.CopterEnv`."""
    from copterlab.envs.single import CopterEnv

    env = CopterEnv(task, action=action)
    acts = np.random.default_rng(0).uniform(-1, 1, (steps, env.task.n_act))
    env.reset(seed=0)

    def block() -> float:
        t0 = time.perf_counter()
        for a in acts:
            _, _, te, tr, _ = env.step(a)
            if te or tr:
                env.reset()
        return time.perf_counter() - t0

    block()
    return steps / statistics.median(block() for _ in range(repeats))


def vector_rate(task: str, action: str, n: int, steps: int, repeats: int) -> float:
    """Env-steps/s (vehicles × steps) of :class:`copterlab.envs.vector.CopterVectorEnv`."""
    from copterlab.envs.vector import CopterVectorEnv

    env = CopterVectorEnv(task, n, action=action)
    acts = np.random.default_rng(0).uniform(-1, 1, (steps, n, env.task.n_act))
    env.reset(seed=0)

    def block() -> float:
        t0 = time.perf_counter()
        for a in acts:
            env.step(a)
        return time.perf_counter() - t0

    block()
    return n * steps / statistics.median(block() for _ in range(repeats))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", default="1,64,1024,16384")
    ap.add_argument("--task", default="hover")
    ap.add_argument("--action", default="rates")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    import numba

    print(f"load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f}, "
          f"{os.cpu_count()} cores, numba threads {numba.get_num_threads()}")
    r = single_rate(args.task, args.action, 2000, args.repeats)
    print(f"single env                         {r:>12,.0f} env-steps/s  ({1e6 / r:.0f} µs a "
          "step)", flush=True)
    from copterlab.envs.fleet import PARALLEL_MIN_VEHICLES

    threads = numba.get_num_threads()
    for n in (int(v) for v in args.n.split(",")):
        steps = max(5, min(2000, 200_000 // n))
        for t in sorted({1, threads}) if n >= PARALLEL_MIN_VEHICLES else [1]:
            numba.set_num_threads(t)
            r = vector_rate(args.task, args.action, n, steps, args.repeats)
            print(f"vector env N = {n:>6}, {t} thread(s)  {r:>12,.0f} env-steps/s  "
                  f"({r * 20:,.0f} vehicle physics steps/s)", flush=True)
        numba.set_num_threads(threads)
    print(f"load average {os.getloadavg()[0]:.2f} after")


if __name__ == "__main__":
    main()
