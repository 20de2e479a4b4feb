"""The seed missions flown on a flight board beside the ideal one, and the touchdown with
the barometer alone against the downward lidar (docs/sensors.md, docs/validation.md).

    python benchmarks/sensors_missions.py missions [--sensors pixhawk] [--seed 0]
    python benchmarks/sensors_missions.py touchdown [--seeds 5]
    python benchmarks/sensors_missions.py cost [--seconds 30]

``missions``: every built-in mission on tricopter, quad-x-f450 and quad-plus-f450, ideal
and the board, each requirement's value and pass/fail (markdown rows). ``touchdown``:
`path`'s touchdown speed (judged on the true state) with `pixhawk` and `pixhawk-lidar`
over sensor seeds. ``cost``: the closed loop's wall time a physics step on `hover`,
ideal against each board and estimator (best of 3, warm kernels).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from copterlab.airframe import load_airframe
from copterlab.missions import load_mission
from copterlab.sim.flights.flight import fly_mission

AIRFRAMES = ("tricopter", "quad-x-f450", "quad-plus-f450")
MISSIONS = ("hover", "circle", "path", "endurance")


def _fmt(r) -> str:
    v = "—" if r.value is None else f"{r.value:.3g}"
    return f"{v} {'✓' if r.passed else '✗'}"


def missions(board: str, seed: int) -> None:
    print("| airframe | mission | board | exit | " + "requirements (value, pass) |")
    print("|---|---|---|---|---|")
    for af_name in AIRFRAMES:
        af = load_airframe(af_name)
        for m_name in MISSIONS:
            m = load_mission(m_name)
            for b in ("ideal", board):
                f = fly_mission(af, m, sensors=None if b == "ideal" else b, sensor_seed=seed)
                reqs = "; ".join(f"{r.name} {_fmt(r)}" for r in f.requirements)
                print(f"| {af_name} | {m_name} | {b} | {f.exit_status} | {reqs} |", flush=True)


def touchdown(seeds: int) -> None:
    af = load_airframe("tricopter")
    m = load_mission("path")
    print("| board | seed | exit | touchdown speed (m/s) | landing drift (m) |")
    print("|---|---|---|---|---|")
    for b in ("ideal", "pixhawk", "pixhawk-lidar"):
        for s in range(seeds if b != "ideal" else 1):
            f = fly_mission(af, m, sensors=None if b == "ideal" else b, sensor_seed=s)
            r = {x.name: x for x in f.requirements}
            td, dr = r.get("touchdown_speed"), r.get("landing_drift")
            print(f"| {b} | {s} | {f.exit_status} | {_fmt(td) if td else '—'} | "
                  f"{_fmt(dr) if dr else '—'} |", flush=True)


def cost(seconds: float) -> None:
    from copterlab.sim.flights.flight import mission_run
    from copterlab.sim.loop.closed_loop import closed_loop_run, loop_setup, new_bundle
    from copterlab.sim.loop.sensing import resolve_sensing

    af = load_airframe("tricopter")
    run = mission_run(af, load_mission("hover"))  # the hover reference, flown by each board
    s0 = run.setup
    n = int(seconds / s0.dt)
    base = None
    print("| board | estimator | µs/step | over ideal (µs) |")
    print("|---|---|---|---|")
    for b, e in (("ideal", None), ("ideal", "ekf"),
                 ("pixhawk", "truth"), ("pixhawk", "complementary"), ("pixhawk", "ekf"),
                 ("pixhawk-lidar", "ekf")):
        sensing = resolve_sensing(b, e)
        SP, EP = (None, None) if sensing is None else sensing.pack(af, dt=s0.dt)
        setup = loop_setup(x0=s0.x0, u0=s0.u0, P=s0.P, ctrl=run.ctrl, Rp=s0.Rp, E=s0.E,
                           W=s0.W, dt=s0.dt, SP=SP, EP=EP)
        closed_loop_run(setup, new_bundle(setup), 0, 100, 1000)  # compiled
        best = np.inf
        for _ in range(3):
            bundle = new_bundle(setup)
            t0 = time.perf_counter()
            closed_loop_run(setup, bundle, 0, n, 1000)
            best = min(best, time.perf_counter() - t0)
        us = best / n * 1e6
        base = us if base is None else base
        print(f"| {b} | {sensing.estimator if sensing else 'truth'} | {us:.2f} | "
              f"{us - base:+.2f} |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("what", choices=("missions", "touchdown", "cost"))
    ap.add_argument("--sensors", default="pixhawk")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=30.0)
    a = ap.parse_args()
    if a.what == "missions":
        missions(a.sensors, a.seed)
    elif a.what == "touchdown":
        touchdown(a.seeds)
    else:
        cost(a.seconds)


if __name__ == "__main__":
    main()
