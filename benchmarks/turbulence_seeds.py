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
         "ground_contact_before_landing": "gear clearance", "max_tilt": "max tilt"}
# (mission_completed and battery_reserve pass in every cell flown here: left out of the
# tables; the --json keeps them)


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
            calm: dict, gains_file: str | None = None) -> dict:
    """The gust analysis of the cell (its closed loop built once per airframe,
    controller and gains file)."""
    from copterlab.airframe import load_airframe
    from copterlab.control.config import load_gains
    from copterlab.sim.analyses.gust import gust_loop, gust_rejection, headroom

    af = load_airframe(airframe)
    g = load_gains(af) if gains is None else gains
    for c in dict.fromkeys(("pid", controller)):
        if (airframe, c, gains_file) not in _LOOPS:
            _LOOPS[airframe, c, gains_file] = gust_loop(af, controller=c, gains=g)
    if (airframe, "headroom", gains_file) not in _LOOPS:
        _LOOPS[airframe, "headroom", gains_file] = headroom(af, g)
    r = gust_rejection(af, mission, controller=controller, turbulence=wind, gains=g,
                       loop=_LOOPS[airframe, controller, gains_file], calm=calm,
                       pid_loop=_LOOPS[airframe, "pid", gains_file],
                       room=_LOOPS[airframe, "headroom", gains_file])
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


def prediction_table(cells: list[dict]) -> str:
    """One row a cell: the specification the gusts bind hardest (the failing one whose
    required bandwidth is the largest multiple of the achieved one; where none fails,
    the one least likely to pass), its axis, the achieved and required gust-rejection
    bandwidths, the gust σ, the predicted 95th percentile against the limit, the
    predicted pass fraction of all specifications (their product: independent), the
    measured one, and the limit that prevents a pass."""
    head = ["mission", "wind", "airframe", "controller", "binding spec (limit)", "axis",
            "ω_B rad/s", "ω_B required rad/s", "ceiling rad/s", "gust σ", "pred. p95",
            "pred. all pass", "measured all pass", "limited by"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for c in cells:
        ps = list(c["prediction"].values())
        if not ps:
            continue

        def ratio(p):
            r = p["required_bandwidth_rad_s"]
            b = p["bandwidth_rad_s"]
            return math.inf if r is None or b is None else r / b

        failing = [p for p in ps if p["limit"] is not None]
        b = max(failing, key=ratio) if failing else min(ps, key=lambda p: p["pass_probability"])
        p_all = float(np.prod([p["pass_probability"] for p in ps]))
        lines.append("| " + " | ".join([
            c["mission"], c["wind"], c["airframe"], c["controller"],
            f"{SHORT[b['spec']]} ({b['limit_value']:g})", b["axis"], _g(b["bandwidth_rad_s"]),
            _g(b["required_bandwidth_rad_s"]),
            f"{_g(b['ceiling_rad_s'])} ({b['ceiling_bound']})", _g(b["sigma"]),
            _g(b["predicted"]),
            f"{100 * p_all:.0f} %", f"{100 * c['summary']['success']:.0f} %",
            ", ".join(sorted({f"{p['limit']} ({SHORT[p['spec']]})" for p in failing}))
            or "— (passes)"]) + " |")
    return "\n".join(lines)


def header(run: dict) -> str:
    """The run's command and what it was flown with, as the doc shows them."""
    a = run.get("args")
    if a is None:  # a --json of before the args were stored: read them off the command
        words = run["command"].split()
        opt = {words[i][2:]: words[i + 1] for i in range(len(words) - 1)
               if words[i].startswith("--")}
        a = {"n": int(opt["n"]), "seed": int(opt["seed"]), "gains": opt.get("gains")}
        run["args"] = a
    la = run["load_average"]
    gains_label = "shipped gains" if a["gains"] is None else f"gains file {a['gains']}"
    return (f"    {run['command']}\n\n({a['n']} turbulence seeds from seed {a['seed']}, aero "
            f"on, ideal sensors, {gains_label}, commit {run['commit']}; {run['wall_s']:.0f} s "
            f"wall, load average {la[0][0]:.1f} → {la[1][0]:.1f} on {run.get('cores', 2)} cores. A "
            "cell is the pass % (95th percentile; pred. the predicted 95th percentile) for "
            "light, and median / 95th percentile (pass %; pred.; the limit) for moderate; ✗ "
            "below 95 %.)\n")


def fly_all(args) -> dict:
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
                    key = (mission, airframe, controller)
                    if key not in calms:
                        c0 = fly_cell(mission, airframe, controller, "none", 1, args.seed,
                                      gains)[0]
                        calms[key] = {k[len("metric."):]: v for k, v in c0.items()
                                      if k.startswith("metric.")}
                    cells.append({"mission": mission, "airframe": airframe,
                                  "controller": controller, "wind": wind,
                                  "summary": summarise(rows), "limits": _limits(m),
                                  "calm": calms[key],
                                  "prediction": predict(mission, airframe, controller, wind,
                                                        gains, calms[key], args.gains),
                                  "wall_s": time.perf_counter() - t0})
                    print(f"# {mission} {airframe} {controller} {wind}: "
                          f"{100 * cells[-1]['summary']['success']:.0f} % in "
                          f"{cells[-1]['wall_s']:.0f} s", flush=True)
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True, check=False).stdout.strip()
    except OSError:
        commit = "?"
    cmd = ("python benchmarks/turbulence_seeds.py " + " ".join(
        f"--{k} {v}" for k, v in (("n", args.n), ("seed", args.seed), ("winds", args.winds),
                                   ("missions", args.missions),
                                   ("airframes", args.airframes),
                                   ("controllers", args.controllers), ("gains", args.gains))
        if v is not None))
    return {"command": cmd, "commit": commit, "wall_s": time.perf_counter() - t_start,
            "load_average": [load0, os.getloadavg()], "cores": os.cpu_count(),
            "args": {"n": args.n, "seed": args.seed, "gains": args.gains}, "cells": cells}


def repredict(run: dict) -> None:
    """The run's predictions again, with this tree's gust analysis (the flights and
    their calm values as stored)."""
    from copterlab.airframe import load_airframe
    from copterlab.control.config import load_gains
    from copterlab.missions import load_mission

    for c in run["cells"]:
        g = run["args"]["gains"]
        gains = None if g is None else load_gains(load_airframe(c["airframe"]), g)
        c["limits"] = _limits(load_mission(c["mission"]))
        c["prediction"] = predict(c["mission"], c["airframe"], c["controller"], c["wind"],
                                  gains, c["calm"], g)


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
    ap.add_argument("--from-json", nargs="+", default=None, metavar="FILE",
                    help="fly nothing: print the tables of these --json files, the "
                    "predictions computed again by this tree")
    args = ap.parse_args()
    if args.from_json:
        runs = []
        for path in args.from_json:
            with open(path) as f:
                runs.append(json.load(f))
            header(runs[-1])  # (fills a stored run's args)
            repredict(runs[-1])
    else:
        runs = [fly_all(args)]
        if args.json:
            with open(args.json, "w") as f:
                json.dump(runs[0], f, indent=1, default=float)
    cells = [c for r in runs for c in r["cells"]]
    print("<!-- docs/missions.md, \"Seed missions in turbulence over seeds\" -->\n")
    for r in runs:
        print(header(r))
        for wind in dict.fromkeys(c["wind"] for c in r["cells"]):
            print(markdown(r["cells"], wind))
    print("<!-- docs/control.md, \"Disturbance rejection in turbulence\" -->\n")
    print("**The gust analysis beside the flights** (`copterlab gusts MISSION --airframe A "
          "--controller C --wind W`, with each cell's calm-air values as the base)\n")
    print(prediction_table(cells))
    return 0


def _limits(mission) -> dict[str, float]:
    """Each specification's limit, from the mission's requirements (the values the rows'
    pass.* were judged against)."""
    from copterlab.sim.analyses.gust import spec_limits

    return spec_limits(mission)


if __name__ == "__main__":
    raise SystemExit(main())
