"""Which board flies which seed mission, and to what specification: each requirement's
measured value beside the bound the estimator's own σ predicts (docs/sensors.md,
"Boards and missions").

    python benchmarks/boards.py [--boards ideal,pixhawk,...] [--airframes tricopter,...]
        [--missions hover,path,circle] [--seed 1]

Predicted bounds, from the log's ``sd_*`` columns (the EKF's covariance diagonal) over
the flight (5 s after the start to the touchdown or the end):

* hover altitude error: 3·σ_d (the median of ``sd_pos_d_m``);
* path cross-track and circle radius error: 3·max(σ_n, σ_e) (the median of the larger
  of ``sd_pos_n_m``, ``sd_pos_e_m``);
* touchdown speed: the land segment's final-approach speed + 3·σ_vd at the touchdown.

``truth`` (the ideal board) predicts 0. A board without GPS or height sensor (kk, kk2)
cannot fly a position mission (exit 2): its row says so.
"""

from __future__ import annotations

import argparse

import numpy as np

from copterlab.airframe import load_airframe
from copterlab.errors import InputError
from copterlab.missions import load_mission
from copterlab.sim.flights.flight import fly_mission

BOARDS = ("ideal", "pixhawk", "pixhawk-lidar", "pixhawk-rtk", "kk2", "kk")
SPECS = ("hover_altitude_error_max", "cross_track_error", "circle_radius_error",
         "touchdown_speed")


def predicted(f, mission) -> dict[str, float]:
    """The σ-predicted bound of each of :data:`SPECS` for flight ``f``."""
    c = f.result.columns()
    if "sd_pos_d_m" not in c:
        return dict.fromkeys(SPECS, 0.0)
    t = np.asarray(c["time_s"])
    t_end = f.events.get("touchdown_time_s") or t[-1]
    m = (t >= 5.0) & (t <= t_end)
    h = 3.0 * float(np.median(np.maximum(c["sd_pos_n_m"][m], c["sd_pos_e_m"][m])))
    out = {"hover_altitude_error_max": 3.0 * float(np.median(c["sd_pos_d_m"][m])),
           "cross_track_error": h, "circle_radius_error": h}
    land = [s for s in mission.segments if getattr(s, "kind", "") == "land"]
    if land and f.events.get("touchdown_time_s") is not None:
        i = min(int(np.searchsorted(t, t_end)), t.size - 1)
        out["touchdown_speed"] = float(land[-1].final_approach_m_s) \
            + 3.0 * float(c["sd_vel_d_m_s"][i])
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--boards", default=",".join(BOARDS))
    ap.add_argument("--airframes", default="tricopter,quad-x-f450")
    ap.add_argument("--missions", default="hover,path,circle")
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    print("| board | airframe | mission | exit | hover alt. error max (m): measured / "
          "3σ bound | cross-track (m) | circle radius error (m) | touchdown (m/s) | "
          "other requirements failed |")
    print("|---|---|---|---|---|---|---|---|---|")
    for b in a.boards.split(","):
        for af_name in a.airframes.split(","):
            af = load_airframe(af_name)
            for m_name in a.missions.split(","):
                m = load_mission(m_name)
                try:
                    f = fly_mission(af, m, sensors=None if b == "ideal" else b,
                                    sensor_seed=a.seed)
                except InputError as e:
                    print(f"| {b} | {af_name} | {m_name} | exit 2: {e} | | | | | |", flush=True)
                    continue
                r = {x.name: x for x in f.requirements}
                p = predicted(f, m)
                cells = []
                for s in SPECS:
                    if s not in r:
                        cells.append("—")
                        continue
                    v = r[s].value
                    cells.append(f"{'—' if v is None else f'{v:.3g}'} "
                                 f"{'✓' if r[s].passed else '✗'} / "
                                 f"{p.get(s, float('nan')):.2g}")
                other = [n for n, x in r.items() if not x.passed and n not in SPECS]
                print(f"| {b} | {af_name} | {m_name} | {f.exit_status} | "
                      f"{' | '.join(cells)} | {', '.join(other) or '—'} |", flush=True)


if __name__ == "__main__":
    main()
