"""The seed missions in Dryden turbulence over turbulence seeds: each specification's pass
fraction (light) and measured distribution (moderate), with the linear prediction of
``copterlab gusts`` beside it (docs/missions.md, "Seed missions in turbulence over seeds").

    python benchmarks/turbulence_seeds.py [--n 50] [--seed 2026] [--winds light,moderate]
        [--missions hover,path,circle] [--airframes tricopter,quad-x-f450]
        [--controllers pid,lqr] [--gains FILE] [--json FILE]

Each cell (mission × airframe × controller × wind) is a Monte Carlo study with no varied
parameter (:class:`copterlab.sim.studies.sweep.Study`, ``vary=()``): ``--n`` flights that
differ only in their turbulence seed (drawn from ``--seed`` and the sample's index, the
same seeds in every cell), flown together on the batch kernel
(:func:`copterlab.sim.studies.study_batch.evaluate_samples_batched`), aero on, ideal
sensors, the shipped gains (``--gains FILE``: that gains file's, e.g. the hover-thrust
estimator on; the output says so). A cell equals

    copterlab montecarlo MISSION --airframe A --controller C --n 50 --seed 2026 --wind W

(no ``--vary``). The output is markdown to paste into docs/missions.md: the light table
(pass % of every specification, target ≥ 95 %), the moderate table (median / 95th
percentile, pass %), each with the predicted value of the gust analysis
(:func:`copterlab.sim.analyses.gust.gust_rejection`) and, for a failing specification,
the limit it names.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import time

import numpy as np

MISSIONS = ("hover", "path", "circle")
AIRFRAMES = ("tricopter", "quad-x-f450")
CONTROLLERS = ("pid", "lqr")
WINDS = ("light", "moderate")
TARGET = 0.95

SHORT = {"hover_altitude_error_max": "alt. err. max", "hover_altitude_error_rms": "alt. err. rms",
         "circle_radius_error": "radius err.", "circle_speed_error": "speed err.",
         "cross_track_error": "cross-track", "yaw_error": "yaw err.",
         "touchdown_speed": "touchdown", "landing_drift": "landing drift",
         "ground_contact_before_landing": "gear clearance", "max_tilt": "max tilt",
         "mission_completed": "completed", "battery_reserve": "battery"}


def fly_cell(mission: str, airframe: str, controller: str, wind: str, n: int, seed: int,
             gains) -> list[dict]:
    from copterlab.sim.studies.study_batch import evaluate_samples_batched
    from copterlab.sim.studies.sweep import Study, check_study

    study = Study(airframe=airframe, mission=mission, controller=controller, wind=wind,
                  seed=seed, n=n)
    check_study(study)
    return evaluate_samples_batched(study, list(range(n)), gains=gains)


def summarise(rows: list[dict]) -> dict:
    """Per specification: pass fraction, median, 95th percentile (NaN values dropped)."""
    names = sorted({k[len("metric."):] for r in rows for k in r if k.startswith("metric.")})
    out = {"n": len(rows), "success": float(np.mean([bool(r["passed"]) for r in rows])),
           "exit_status": sorted({r["exit_status"][:60] for r in rows}), "specs": {}}
    for name in names:
        vals = np.array([r.get(f"metric.{name}", math.nan) for r in rows], dtype=float)
        ok = vals[np.isfinite(vals)]
        out["specs"][name] = {
            "pass": float(np.mean([bool(r.get(f"pass.{name}", False)) for r in rows])),
            "median": float(np.median(ok)) if ok.size else math.nan,
            "p95": float(np.percentile(ok, 95)) if ok.size else math.nan,
            "max": float(np.max(ok)) if ok.size else math.nan}
    return out


_LOOPS: dict = {}


def predict(mission: str, airframe: str, controller: str, wind: str, gains,
            calm: dict) -> dict:
    """The gust analysis of the cell (its closed loop built once per airframe and
    controller)."""
    from copterlab.airframe import load_airframe
    from copterlab.sim.analyses.gust import gust_loop, gust_rejection

    af = load_airframe(airframe)
    if (airframe, controller) not in _LOOPS:
        _LOOPS[airframe, controller] = gust_loop(af, controller=controller, gains=gains)
    r = gust_rejection(af, mission, controller=controller, turbulence=wind, gains=gains,
                       loop=_LOOPS[airframe, controller], calm=calm)
    return {s["spec"]: s for s in r["specs"]}


def _g(v: float) -> str:
    return "—" if v is None or not math.isfinite(v) else f"{v:.3g}"


def markdown(cells: list[dict], wind: str) -> str:
    """The cells of ``wind`` as one markdown table a mission, a column a specification."""
    from copterlab.missions.requirements import sense_of

    lines = []
    for mission in dict.fromkeys(c["mission"] for c in cells if c["wind"] == wind):
        mc = [c for c in cells if c["wind"] == wind and c["mission"] == mission]
        specs = [s for s in SHORT if any(s in c["summary"]["specs"] for c in mc)]
        limits = {s: mc[0]["limits"].get(s) for s in specs}
        head = ["airframe", "controller", "all pass"] + [
            SHORT[s] if limits[s] is None else f"{SHORT[s]} ({sense_of(s)} {limits[s]:g})"
            for s in specs]
        lines += [f"**{mission}, {wind}**", "", "| " + " | ".join(head) + " |",
                  "|" + "---|" * len(head)]
        for c in mc:
            sm = c["summary"]
            row = [c["airframe"], c["controller"], f"{100 * sm['success']:.0f} %"]
            for s in specs:
                d = sm["specs"].get(s)
                if d is None:
                    row.append("—")
                    continue
                p = c["prediction"].get(s)
                pred = "" if p is None else f"; pred. {_g(p['predicted'])}"
                mark = "" if d["pass"] >= TARGET else " ✗"
                if wind == "light":
                    row.append(f"{100 * d['pass']:.0f} %{mark} ({_g(d['p95'])}{pred})")
                else:
                    lim = "" if d["pass"] >= TARGET or p is None or not p.get("limit") \
                        else f"; {p['limit']}"
                    row.append(f"{_g(d['median'])} / {_g(d['p95'])} "
                               f"({100 * d['pass']:.0f} %{mark}{pred}{lim})")
            lines.append("| " + " | ".join(row) + " |")
        lines.append("")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=50)
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--missions", default=",".join(MISSIONS))
    ap.add_argument("--airframes", default=",".join(AIRFRAMES))
    ap.add_argument("--controllers", default=",".join(CONTROLLERS))
    ap.add_argument("--winds", default=",".join(WINDS))
    ap.add_argument("--gains", default=None, help="a gains file for every cell (default: "
                    "the shipped gains)")
    ap.add_argument("--json", default=None, help="write every cell's summary here")
    args = ap.parse_args()
    from copterlab.airframe import load_airframe
    from copterlab.control.config import load_gains
    from copterlab.missions import load_mission

    t_start = time.perf_counter()
    load0 = os.getloadavg()
    cells = []
    calms: dict = {}  # each (mission, airframe, controller)'s calm-air values
    for wind in args.winds.split(","):
        for mission in args.missions.split(","):
            m = load_mission(mission)
            for airframe in args.airframes.split(","):
                gains = None if args.gains is None else load_gains(load_airframe(airframe),
                                                                   args.gains)
                for controller in args.controllers.split(","):
                    t0 = time.perf_counter()
                    rows = fly_cell(mission, airframe, controller, wind, args.n, args.seed,
                                    gains)
                    lim = _limits(m)
                    if (mission, airframe, controller) not in calms:
                        c0 = fly_cell(mission, airframe, controller, "none", 1, args.seed,
                                      gains)[0]
                        calms[mission, airframe, controller] = {
                            k[len("metric."):]: v for k, v in c0.items()
                            if k.startswith("metric.")}
                    cells.append({"mission": mission, "airframe": airframe,
                                  "controller": controller, "wind": wind,
                                  "summary": summarise(rows), "limits": lim,
                                  "calm": calms[mission, airframe, controller],
                                  "prediction": predict(mission, airframe, controller, wind,
                                                        gains,
                                                        calms[mission, airframe, controller]),
                                  "wall_s": time.perf_counter() - t0})
                    print(f"# {mission} {airframe} {controller} {wind}: "
                          f"{100 * cells[-1]['summary']['success']:.0f} % in "
                          f"{cells[-1]['wall_s']:.0f} s", flush=True)
    wall = time.perf_counter() - t_start
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True, check=False).stdout.strip()
    except OSError:
        commit = "?"
    gains_label = "shipped gains" if args.gains is None else f"gains file {args.gains}"
    cmd = ("python benchmarks/turbulence_seeds.py " + " ".join(
        f"--{k} {v}" for k, v in (("n", args.n), ("seed", args.seed), ("winds", args.winds),
                                   ("missions", args.missions),
                                   ("airframes", args.airframes),
                                   ("controllers", args.controllers), ("gains", args.gains))
        if v is not None))
    print()
    print(f"    {cmd}")
    print()
    print(f"({args.n} turbulence seeds from seed {args.seed}, aero on, ideal sensors, "
          f"{gains_label}, commit {commit}; {wall:.0f} s wall, load average "
          f"{load0[0]:.1f} → {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores. A cell "
          "is the pass % (95th percentile; pred. the linear prediction) for light, and "
          "median / 95th percentile (pass %; pred.; the limit) for moderate; ✗ below "
          "95 %.)")
    print()
    for wind in args.winds.split(","):
        print(markdown(cells, wind))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"command": cmd, "commit": commit, "wall_s": wall,
                       "load_average": [load0, os.getloadavg()], "cells": cells}, f,
                      indent=1, default=float)
    return 0


def _limits(mission) -> dict[str, float]:
    """Each specification's limit, from the mission's requirements (the values the rows'
    pass.* were judged against)."""
    from copterlab.sim.analyses.gust import spec_limits

    return spec_limits(mission)


if __name__ == "__main__":
    raise SystemExit(main())
