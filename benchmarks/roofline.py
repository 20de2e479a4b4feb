"""The machine's scalar float64 rates, and the closed-loop step's roofline from them.

    python benchmarks/roofline.py

Measures, in compiled loops (numba, no fastmath, like the kernels): independent
multiply-add chains (the scalar flop rate without FMA), independent divisions and
square roots (their throughput), and a sin+cos pair. The step's operation counts
are a hand count of the tricopter's full model (docs/performance.md): each
derivative evaluation ~470 flops, ~14 divisions (mostly reciprocals of parameters,
off the critical path), one sincos (the tail servo); RK4 combinations ~250 flops;
the cascade controller (every 2nd step) ~400 flops, ~33 divisions, 11 square roots,
tan, atan2 and a sincos.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import njit


@njit(cache=False)
def _muladd(n, a):
    s0 = s1 = s2 = s3 = s4 = s5 = s6 = s7 = 0.0
    b = 0.9999999
    for _ in range(n):
        s0 = s0 * b + a
        s1 = s1 * b + a
        s2 = s2 * b + a
        s3 = s3 * b + a
        s4 = s4 * b + a
        s5 = s5 * b + a
        s6 = s6 * b + a
        s7 = s7 * b + a
    return s0 + s1 + s2 + s3 + s4 + s5 + s6 + s7


@njit(cache=False)
def _div(n, a):
    s0 = s1 = s2 = s3 = s4 = s5 = s6 = s7 = 1.0
    for i in range(n):
        c = 1.0 + i * 1e-12
        s0 = a / (c + s0 * 1e-300)
        s1 = a / (c + s1 * 1e-300)
        s2 = a / (c + s2 * 1e-300)
        s3 = a / (c + s3 * 1e-300)
        s4 = a / (c + s4 * 1e-300)
        s5 = a / (c + s5 * 1e-300)
        s6 = a / (c + s6 * 1e-300)
        s7 = a / (c + s7 * 1e-300)
    return s0 + s1 + s2 + s3 + s4 + s5 + s6 + s7


@njit(cache=False)
def _sqrt(n, a):
    s = 0.0
    for i in range(n):
        c = a + i * 1e-9
        s += math.sqrt(c) + math.sqrt(c + 1.0) + math.sqrt(c + 2.0) + math.sqrt(c + 3.0)
    return s


@njit(cache=False)
def _sincos(n, a):
    s = 0.0
    for i in range(n):
        x = a + i * 1e-9
        s += math.sin(x) * math.cos(x)
    return s


def _rate(fn, n, per_iter):
    fn(10, 1.5)
    best = math.inf
    for _ in range(5):
        t0 = time.thread_time()
        fn(n, 1.5)
        best = min(best, time.thread_time() - t0)
    return n * per_iter / best


def main() -> None:
    flops = _rate(_muladd, 20_000_000, 16)
    divs = _rate(_div, 5_000_000, 8)
    sqrts = _rate(_sqrt, 5_000_000, 4)
    sincos = _rate(_sincos, 2_000_000, 1)
    print(f"scalar mul+add (8 chains): {flops / 1e9:6.2f} Gflop/s")
    print(f"division (8 chains):       {divs / 1e9:6.2f} G/s  ({1e9 / divs:.2f} ns each)")
    print(f"square root:               {sqrts / 1e9:6.2f} G/s  ({1e9 / sqrts:.2f} ns each)")
    print(f"sin + cos of one angle:    {1e9 / sincos:6.1f} ns")
    # the step's counts (hand count, docs/performance.md)
    n_flops = 4 * 470 + 250 + 400 / 2 + 30
    n_div = 4 * 14 + 1 + 33 / 2
    n_sqrt = 4 * 0 + 1 + 11 / 2
    t_trans = (4 * 1 + 1.5) / sincos  # 4 sincos, tan + atan2 + sincos every 2nd step
    t_flop = n_flops / flops
    t_div = n_div / divs + n_sqrt / sqrts
    bound = max(t_flop, t_div) + t_trans
    print(f"step: ~{n_flops:.0f} flops, ~{n_div:.0f} divisions, ~{n_sqrt:.0f} square roots, "
          f"~5.5 transcendental pairs")
    print(f"  flops alone {t_flop * 1e9:.0f} ns, divisions+roots alone {t_div * 1e9:.0f} ns, "
          f"transcendentals {t_trans * 1e9:.0f} ns")
    print(f"  roofline (perfect overlap of flops and divisions): {bound * 1e9:.0f} ns/step "
          f"= {1 / bound / 1e6:.2f} M steps/s")
    print(f"  without any overlap: {(t_flop + t_div + t_trans) * 1e9:.0f} ns/step "
          f"= {1 / (t_flop + t_div + t_trans) / 1e6:.2f} M steps/s")


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
