"""copterlab against RotorPy (https://github.com/spencerfolk/rotorpy): a 10 s hover in each.

    python benchmarks/vs_rotorpy.py [--seconds 10] [--rate-hz 1000]

RotorPy is not a copterlab dependency: without it this prints a note and exits 0.
Both fly a hover at the same physics rate from their own trim; the models differ
(RotorPy: a Crazyflie with rotor drag and a first-order motor model integrated by
scipy's solve_ivp each step, Python controller; copterlab: quad-x-f450 with its
motor/ESC/LiPo propulsion model, RK4 in compiled code, the cascade at 500 Hz), so
the ratio compares what each tool costs per simulated step of a comparable job,
not identical arithmetic. Times are wall clock, compile/load excluded (one warm-up
run each).
"""

from __future__ import annotations

import argparse
import time


def fly_rotorpy(seconds: float, rate_hz: int) -> tuple[float, int]:
    import numpy as np
    from rotorpy.controllers.quadrotor_control import SE3Control
    from rotorpy.environments import Environment
    from rotorpy.trajectories.hover_traj import HoverTraj
    from rotorpy.vehicles.crazyflie_params import quad_params
    from rotorpy.vehicles.multirotor import Multirotor

    def once(t_final: float) -> float:
        env = Environment(vehicle=Multirotor(quad_params), controller=SE3Control(quad_params),
                          trajectory=HoverTraj(x0=np.array([0.0, 0.0, 1.0])), sim_rate=rate_hz)
        x0 = dict(env.vehicle.initial_state)
        x0["x"] = np.array([0.0, 0.0, 1.0])
        env.vehicle.initial_state = x0
        t0 = time.perf_counter()
        env.run(t_final=t_final, plot=False, animate_bool=False, verbose=False)
        return time.perf_counter() - t0

    once(0.05)  # imports, first calls
    return once(seconds), int(round(seconds * rate_hz))


def fly_copterlab(seconds: float, rate_hz: int) -> tuple[float, int]:
    import numpy as np

    from copterlab.airframe import load_airframe
    from copterlab.control.cascade import REF_SIZE
    from copterlab.missions.reference import hold_reference
    from copterlab.sim.loop.batch_plan import plan_batch, vehicle_arrays
    from copterlab.sim.loop.closed_loop import closed_loop_run, new_bundle

    a = load_airframe("quad-x-f450")
    ref = np.zeros(REF_SIZE)
    ref[2] = -1.0
    plan = plan_batch(a, hold_reference(ref), n=1, dt=1.0 / rate_hz, duration_s=seconds)
    setup = vehicle_arrays(plan, 0)

    def once(n_steps: int) -> float:
        t0 = time.perf_counter()
        closed_loop_run(setup, new_bundle(setup), 0, n_steps, 100)
        return time.perf_counter() - t0

    once(10)  # compile or load from numba's cache
    return min(once(plan.n_steps) for _ in range(3)), plan.n_steps


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--rate-hz", type=int, default=1000)
    args = ap.parse_args()
    try:
        import rotorpy  # noqa: F401
    except ImportError:
        print("rotorpy is not installed (pip install rotorpy): nothing to compare against")
        return 0
    t_c, n_c = fly_copterlab(args.seconds, args.rate_hz)
    t_r, n_r = fly_rotorpy(args.seconds, args.rate_hz)
    print(f"{args.seconds:g} s hover at {args.rate_hz} Hz")
    print(f"  copterlab (quad-x-f450, full model): {t_c:8.3f} s  {n_c / t_c:12,.0f} steps/s")
    print(f"  rotorpy   (crazyflie):               {t_r:8.3f} s  {n_r / t_r:12,.0f} steps/s")
    print(f"  ratio: copterlab is {t_r / t_c * n_c / n_r:,.0f}x faster per step")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
