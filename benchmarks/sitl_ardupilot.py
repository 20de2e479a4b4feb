"""ArduPilot's firmware on copterlab's model: achieved speedup, EKF3-vs-truth errors per
board, and ArduPilot's controller against copterlab's own on the same mission
(docs/sitl.md, "Speed, the EKF, and the two controllers").

    python benchmarks/sitl_ardupilot.py [--firmware ../shared/tools/ardupilot/arducopter]
        [--airframe tricopter] [--mission path] [--speedups 1,5,20] [--boards ideal,pixhawk]

Each case is one ``copterlab sitl --ardupilot BIN --mission NAME`` session, one at a time
(the firmware and the server share the machine's cores). Reported:

* per ``--speedup``: the simulated time over the wall time of the link (the session's
  ``sim_time_s / busy_s``, its whole run, boot included), the frames/s, and the frame
  counters (none missed);
* per board at the highest speedup: the EKF3 (``XKF1``, core 0) and ``ATT`` errors
  against copterlab's truth, RMS and max, over the armed flight;
* ``copterlab fly MISSION`` (copterlab's cascade, the same board) beside ArduPilot's
  flight of it: the requirement values, touchdown speed, and the energy and charge
  drawn from copterlab's pack from the takeoff to the touchdown (ArduPilot: to its
  disarm).

The load average is printed before and after: the machine is shared.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _load() -> str:
    return " ".join(Path("/proc/loadavg").read_text().split()[:3])


def _sitl(fw: str, airframe: str, mission: str, board: str, speedup: float,
          folder: Path, port: int) -> dict:
    run = folder / f"sitl-{board}-{speedup:g}"
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-m", "copterlab", "sitl", "--airframe", airframe,
                        "--sensors", board, "--ardupilot", fw, "--speedup", f"{speedup:g}",
                        "--mission", mission, "--port", str(port), "--out", str(run)],
                       capture_output=True, text=True, timeout=1800)
    wall = time.monotonic() - t0
    if r.returncode not in (0, 1):
        raise SystemExit(f"sitl ({board}, speedup {speedup:g}) exited {r.returncode}:\n"
                         f"{r.stderr[-2000:]}")
    s = json.loads((run / "summary.json").read_text())
    sess = s["session"]
    return {"board": board, "speedup": speedup, "wall_s": wall,
            "sim_time_s": sess["sim_time_s"], "busy_s": sess["busy_s"],
            "achieved": sess["sim_time_s"] / sess["busy_s"],
            "frames_per_s": sess["frames_per_s"], "counters": sess["counters"],
            "requirements": {q["name"]: q["value"] for q in s["requirements"]},
            "passed": {q["name"]: q["passed"] for q in s["requirements"]},
            "ekf": s["ekf_vs_truth"], "energy_j": s.get("energy_used_j"),
            "charge_mah": s.get("charge_used_mah"), "exit": r.returncode}


def _fly(airframe: str, mission: str, board: str, folder: Path) -> dict:
    run = folder / f"fly-{board}"
    args = [sys.executable, "-m", "copterlab", "fly", mission, "--airframe", airframe,
            "--no-plots", "--out", str(run)]
    if board != "ideal":
        args += ["--sensors", board]
    r = subprocess.run(args, capture_output=True, text=True, timeout=1800)
    if r.returncode not in (0, 1):
        raise SystemExit(f"fly exited {r.returncode}:\n{r.stderr[-2000:]}")
    s = json.loads((run / "summary.json").read_text())
    from copterlab.io import read_log

    log = read_log(run / "log.csv")
    t = log["time_s"]
    td = s["events"].get("touchdown_time_s") or t[-1]
    m = t <= td
    pw = log["battery_v"][m] * log["battery_a"][m]
    return {"requirements": {q["name"]: q["value"] for q in s["requirements"]},
            "passed": {q["name"]: q["passed"] for q in s["requirements"]},
            "energy_j": float(np.sum(0.5 * (pw[1:] + pw[:-1]) * np.diff(t[m]))),
            "charge_mah": float(log["battery_used_mah"][m][-1] - log["battery_used_mah"][0]),
            "exit": r.returncode}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--firmware", default=os.environ.get(
        "COPTERLAB_ARDUPILOT_SITL", "../shared/tools/ardupilot/arducopter"))
    ap.add_argument("--airframe", default="tricopter")
    ap.add_argument("--mission", default="path")
    ap.add_argument("--speedups", default="1,5,20")
    ap.add_argument("--boards", default="ideal,pixhawk")
    ap.add_argument("--out", type=Path, default=None, help="keep the run folders here")
    a = ap.parse_args()
    fw = str(Path(a.firmware).resolve())
    speedups = [float(x) for x in a.speedups.split(",")]
    boards = a.boards.split(",")
    folder = a.out or Path(tempfile.mkdtemp(prefix="sitl-bench-"))
    folder.mkdir(parents=True, exist_ok=True)
    print(f"load average before: {_load()}  ({os.cpu_count()} CPUs); runs in {folder}")
    rows = []
    for sp in speedups:  # the first board at each speedup
        rows.append(_sitl(fw, a.airframe, a.mission, boards[0], sp, folder, 9172))
        print(f"speedup {sp:g}: achieved {rows[-1]['achieved']:.2f}x "
              f"({rows[-1]['frames_per_s']:.0f} frames/s), load {_load()}", flush=True)
    top = max(speedups)
    by_board = {boards[0]: next(r for r in rows if r["speedup"] == top)}
    for b in boards[1:]:
        by_board[b] = _sitl(fw, a.airframe, a.mission, b, top, folder, 9172)
        print(f"board {b}: done, load {_load()}", flush=True)
    flies = {b: _fly(a.airframe, a.mission, b, folder) for b in boards}
    print(f"load average after: {_load()}\n")
    print("| --speedup | achieved (sim s per wall s) | frames/s | sim time (s) | wall (s) | "
          "missed, duplicate, out of order |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        c = r["counters"]
        print(f"| {r['speedup']:g} | {r['achieved']:.2f} | {r['frames_per_s']:.0f} | "
              f"{r['sim_time_s']:.1f} | {r['busy_s']:.1f} | {c['missed']}, "
              f"{c['duplicates']}, {c['out_of_order']} |")
    print("\n| board | EKF3 horizontal RMS (max), m | down RMS (max), m | roll RMS (deg) | "
          "pitch RMS (deg) | yaw RMS (max), deg | samples |")
    print("|---|---|---|---|---|---|---|")
    for b, r in by_board.items():
        e = r["ekf"]
        print(f"| `{b}` | {e['pos_horizontal_rms_m']:.3f} ({e['pos_horizontal_max_m']:.3f}) | "
              f"{e['pos_d_rms_m']:.3f} ({e['pos_d_max_m']:.3f}) | {e['roll_rms_deg']:.2f} | "
              f"{e['pitch_rms_deg']:.2f} | {e['yaw_rms_deg']:.2f} ({e['yaw_max_deg']:.2f}) | "
              f"{e['samples']} |")
    names = list(flies[boards[0]]["requirements"])
    print(f"\n| {a.mission} on {a.airframe} | "
          + " | ".join(f"{who} `{b}`" for b in boards for who in ("copterlab", "ArduPilot"))
          + " |")
    print("|---|" + "---|" * (2 * len(boards)))

    def cell(d, k):
        v = d["requirements"].get(k)
        return "—" if v is None else f"{v:.3g}{'' if d['passed'][k] else ' ✗'}"

    for k in names:
        print(f"| {k} | " + " | ".join(f"{cell(flies[b], k)} | {cell(by_board[b], k)}"
                                       for b in boards) + " |")
    print("| energy (J) | " + " | ".join(
        f"{flies[b]['energy_j']:.0f} | {by_board[b]['energy_j']:.0f}" for b in boards) + " |")
    print("| charge (mAh) | " + " | ".join(
        f"{flies[b]['charge_mah']:.1f} | {by_board[b]['charge_mah']:.1f}" for b in boards)
          + " |")
    (folder / "results.json").write_text(json.dumps(
        {"speedups": rows, "boards": by_board, "fly": flies}, indent=1, default=float))


if __name__ == "__main__":
    main()
