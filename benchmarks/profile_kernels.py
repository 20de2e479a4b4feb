"""Per-kernel profile of the closed loop: each hot-path kernel timed alone in a
compiled loop, plus numba's allocation count per call.

    python benchmarks/profile_kernels.py [--airframe tricopter] [--n 200000]

Times are the fastest of 5 repeats after a warm-up call (ns per call), in this
thread's CPU time (``time.thread_time``): the machines are shared, and CPU time
does not count the time another process held the core. The
allocation count uses numba's NRT statistics (``NUMBA_NRT_STATS=1`` is set by
this script before numba is imported).
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("NUMBA_NRT_STATS", "1")

import copterlab  # noqa: E402,F401,I001  (before numba: it points numba's cache at its own
# source-keyed folder; imported after numba it did not, and the kernels were cached beside
# the sources, where a kernel whose callee changed in another file loads stale)
import numpy as np  # noqa: E402
from numba import njit  # noqa: E402
from numba.core.runtime import rtsys  # noqa: E402

from copterlab.control.cascade import REF_SIZE  # noqa: E402
from copterlab.control import registry  # noqa: E402
from copterlab.dynamics import derivative_into, supply_voltage  # noqa: E402
from copterlab.integrate import rk4_step  # noqa: E402
from copterlab.missions.reference import reference_at  # noqa: E402
from copterlab.missions.wind import wind_step  # noqa: E402


@njit
def loop_derivative(n, x, u, P, xdot):
    s = 0.0
    for k in range(n):
        x[0] = 1e-9 * k  # defeat loop-invariant hoisting
        derivative_into(0.0, x, u, P, xdot)
        s += xdot[3]
    return s


@njit
def loop_derivative_latency(n, x, u, P, xdot):
    """Each call waits for the previous one (x ← x0 + 0·ẋ), as the RK4 stages do."""
    v0 = x[3]
    s = 0.0
    for _ in range(n):
        derivative_into(0.0, x, u, P, xdot)
        x[3] = v0 + 0.0 * xdot[3]
        s += xdot[3]
    return s


@njit
def loop_rk4(n, x, u, P, dt, work):
    x0 = x.copy()
    for k in range(n):
        if k % 1000 == 0:
            x[:] = x0
        rk4_step(k * dt, x, u, P, dt, work)
    return x[0]


@njit
def loop_ctrl(n, x, ref, C, cs, v_bus, u):
    f = 0
    wrench = np.zeros(4)
    for k in range(n):
        x[0] = 1e-9 * k
        fl = registry.controller_step(x, ref, C, cs, v_bus, wrench, u)
        f += registry.allocation_step(wrench, C, cs, v_bus, u, fl)
    return f


@njit
def loop_wind(n, dt, W, ws, out):
    s = 0.0
    for k in range(n):
        wind_step(k * dt, dt, k, W, ws, 0.1, 0.0, 0.0, 1.0, out)
        s += out[0]
    return s


@njit
def loop_ref(n, dt, Rp, ref):
    s = 0.0
    for k in range(n):
        reference_at(k * dt, Rp, ref)
        s += ref[2]
    return s


@njit
def loop_vbus(n, x, u, P):
    s = 0.0
    for k in range(n):
        x[0] = 1e-9 * k
        s += supply_voltage(x, u, P)
    return s


def timed(fn, args, n, repeats=5):
    fn(10, *args)  # compile / warm
    a0 = rtsys.get_allocation_stats().alloc
    fn(1000, *args)
    allocs = (rtsys.get_allocation_stats().alloc - a0) / 1000
    ts = []
    for _ in range(repeats):
        t0 = time.thread_time()
        fn(n, *args)
        ts.append(time.thread_time() - t0)
    return min(ts) / n * 1e9, allocs


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--airframe", default="tricopter")
    ap.add_argument("--n", type=int, default=200_000)
    args = ap.parse_args()
    from copterlab.airframe import load_airframe
    from copterlab.dynamics import pack_params
    from copterlab.missions import parse_wind_spec
    from copterlab.missions.reference import hold_reference
    from copterlab.missions.wind import WS_SIZE, pack_wind
    from copterlab.sim import build_controller, closed_loop_run, loop_setup, new_bundle
    from copterlab.trim import hover_trim

    a = load_airframe(args.airframe)
    tr = hover_trim(a)
    x = tr.state(altitude_m=1.0)
    u = np.asarray(tr.inputs, dtype=float)
    P = pack_params(a)
    ctrl = build_controller(a, "pid")
    ref = np.zeros(REF_SIZE)
    ref[2] = -1.0
    Rp = hold_reference(ref)
    n = args.n
    rows = []
    # the rotor aerodynamics off (model = "off": the derivative before copterlab.aero), and
    # on at rest (axial inflow in closed form) and moving through the air (2 m/s forward,
    # 0.5 m/s sideways, 0.3 m/s up: the edgewise inflow's Newton iterations)
    import dataclasses

    from copterlab.airframe.model import Aero

    P_off = pack_params(dataclasses.replace(a, aero=Aero()))
    xm = x.copy()
    xm[3:6] = (2.0, 0.5, -0.3)
    for label, PP, xx in (("aero off", P_off, x), ("aero, at rest", P, x),
                          ("aero, moving", P, xm)):
        rows.append((f"derivative_into ({label})",
                     *timed(loop_derivative, (xx.copy(), u, PP, np.empty_like(x)), n)))
        rows.append((f"  latency ({label})",
                     *timed(loop_derivative_latency, (xx.copy(), u, PP, np.empty_like(x)), n)))
    rows.append(("rk4_step (aero off)", *timed(loop_rk4, (x.copy(), u, P_off, 1e-3,
                                                          np.empty((5, x.size))), n // 4)))
    rows.append(("rk4_step (aero, moving)", *timed(loop_rk4, (xm.copy(), u, P, 1e-3,
                                                              np.empty((5, x.size))), n // 4)))
    rows.append(("supply_voltage", *timed(loop_vbus, (x.copy(), u, P), n)))
    v_bus = supply_voltage(x, u, P)
    rows.append(("controller + allocation (cascade)",
                 *timed(loop_ctrl, (x.copy(), ref, ctrl.params, ctrl.state0.copy(), v_bus,
                                    u.copy()), n)))
    rows.append(("wind_step (calm)", *timed(loop_wind, (1e-3, pack_wind(None), np.zeros(WS_SIZE),
                                                       np.zeros(3)), n)))
    rows.append(("wind_step (turbulent)",
                 *timed(loop_wind, (1e-3, pack_wind(parse_wind_spec("light")), np.zeros(WS_SIZE),
                                    np.zeros(3)), n)))
    rows.append(("reference_at (hold)", *timed(loop_ref, (1e-3, Rp, np.zeros(REF_SIZE)), n)))

    # whole closed loop, hover, log_every = 100
    steps = 200_000
    rates = {}
    for label, PP in (("aero off", P_off), ("aero", P)):
        setup = loop_setup(x0=x, u0=u, P=PP, ctrl=ctrl, Rp=Rp, dt=1e-3)

        def cl(setup=setup):
            return closed_loop_run(setup, new_bundle(setup), 0, steps, 100)

        cl()
        a0 = rtsys.get_allocation_stats().alloc
        cl()
        allocs = (rtsys.get_allocation_stats().alloc - a0) / steps
        ts = []
        for _ in range(5):
            t0 = time.thread_time()
            cl()
            ts.append(time.thread_time() - t0)
        t = min(ts)
        rows.append((f"closed_loop_run per step ({label})", t / steps * 1e9, allocs))
        rates[label] = steps / t
    print(f"{'kernel':40s} {'ns/call':>10s} {'allocs/call':>12s}")
    for name, ns, al in rows:
        print(f"{name:40s} {ns:10.1f} {al:12.2f}")
    for label, r in rates.items():
        print(f"closed loop ({label}): {r:,.0f} steps/s")


if __name__ == "__main__":
    main()
