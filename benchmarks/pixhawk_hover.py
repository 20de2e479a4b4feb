"""`hover` on `pixhawk` + EKF: the altitude error measured beside the EKF's own σ.

    python benchmarks/pixhawk_hover.py [--seeds N] [--airframe NAME]

Flies the seed mission `hover` (take off to 1 m, hold 120 s) on sensor seeds 1 … N and
prints per seed: the requirement's hover altitude error (max and RMS over the hold,
judged on the truth), the RMS and largest |estimate − truth| of the height the
controller flew on, and the EKF's reported height σ (`sd_pos_d_m`) at the end. The
controller flies on the estimate relative to the boot-time origin (docs/sensors.md,
"The local origin"), so the error it cannot see is the baro drift's change since
boot: for a Gauss–Markov drift of σ and τ that change after t has σ·√(2(1 − e^(−t/τ))),
printed as the predicted σ at the hold's end beside the measured spread over seeds.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from copterlab.airframe import load_airframe
from copterlab.missions import load_mission
from copterlab.sensors import load_profile
from copterlab.sim.flights.flight import fly_mission


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--airframe", default="tricopter")
    a = ap.parse_args()
    af = load_airframe(a.airframe)
    mission = load_mission("hover")
    b = load_profile("pixhawk").baro
    ends, finals = [], []
    print("seed  alt_err_max  alt_err_rms  |est-true|_rms  |est-true|_max  sd_pos_d_end")
    for s in range(1, a.seeds + 1):
        f = fly_mission(af, mission, sensors="pixhawk", sensor_seed=s)
        c = f.result.columns()
        req = {r.name: r.value for r in f.requirements}
        t = c["time_s"]
        hold = t > t[-1] - 120.0
        e = (c["est_pos_d_m"] - c["pos_d_m"])[hold]
        sd = c["sd_pos_d_m"][hold]
        ends.append(t[-1])
        finals.append(e[-1])
        print(f"{s:4d}  {req.get('hover_altitude_error_max', math.nan):11.3f}  "
              f"{req.get('hover_altitude_error_rms', math.nan):11.3f}  "
              f"{np.sqrt(np.mean(e ** 2)):14.3f}  {np.abs(e).max():14.3f}  {sd[-1]:12.3f}")
    T = float(np.mean(ends))
    pred = b.drift_m * math.sqrt(2.0 * (1.0 - math.exp(-T / b.drift_tau_s)))
    print(f"estimate − truth at the end (t = {T:.0f} s): RMS over seeds "
          f"{np.sqrt(np.mean(np.square(finals))):.3f} m; predicted σ of the drift since "
          f"boot {pred:.3f} m")


if __name__ == "__main__":
    main()
