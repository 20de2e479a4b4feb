"""The seed missions on every preset, with rotor aerodynamics on (the presets' [aero]
tables, canonical) and off (model = "off", the model before it), in calm air and in
light and moderate Dryden turbulence: the tables of docs/missions.md.

    python benchmarks/missions_aero.py [--json FILE] [--presets a,b] [--winds calm,light]

Each cell is one ``fly_mission`` with the default cascaded PID, as ``copterlab fly
MISSION --airframe NAME [--wind SPEC] --json`` flies it (aero off: the same with the
airframe's [aero] model replaced by "off").
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

from copterlab.airframe import list_presets, load_airframe
from copterlab.airframe.model import Aero
from copterlab.missions import load_mission, parse_wind_spec
from copterlab.sim.flights.flight import fly_mission

MISSIONS = ("hover", "circle", "path")
WINDS = ("calm", "light", "moderate")


def fly_all(presets, winds) -> list[dict]:
    rows = []
    for name in presets:
        base = load_airframe(name)
        for aero in ("on", "off"):
            af = base if aero == "on" else dataclasses.replace(base, aero=Aero())
            for mission in MISSIONS:
                for wind in winds:
                    t0 = time.perf_counter()
                    spec = None if wind == "calm" else parse_wind_spec(wind)
                    try:
                        f = fly_mission(af, load_mission(mission), wind=spec)
                    except Exception as e:  # a preset that cannot fly the mission at all
                        rows.append(dict(preset=name, aero=aero, mission=mission, wind=wind,
                                         error=f"{type(e).__name__}: {e}"))
                        continue
                    rows.append(dict(
                        preset=name, aero=aero, mission=mission, wind=wind, passed=f.passed,
                        exit_status=f.exit_status, wall_s=time.perf_counter() - t0,
                        requirements={r.name: {"value": r.value, "limit": r.limit,
                                               "passed": r.passed} for r in f.requirements}))
                    print(name, aero, mission, wind, f.passed, flush=True)
    return rows


def _fmt(v) -> str:
    if v is None:
        return "—"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def tables(rows: list[dict]) -> str:
    out = []
    presets = list(dict.fromkeys(r["preset"] for r in rows))
    for mission in MISSIONS:
        for wind in dict.fromkeys(r["wind"] for r in rows):
            sel = {(r["preset"], r["aero"]): r for r in rows
                   if r["mission"] == mission and r["wind"] == wind}
            names = []
            for r in sel.values():
                for k in r.get("requirements", {}):
                    if k not in names:
                        names.append(k)
            out.append(f"\n### `{mission}`, {wind}\n")
            out.append("| requirement | limit | " + " | ".join(
                f"{p} on / off" for p in presets) + " |")
            out.append("|---|---|" + "---|" * len(presets))
            for k in names:
                lim = next((r["requirements"][k]["limit"] for r in sel.values()
                            if k in r.get("requirements", {})), None)
                cells = []
                for p in presets:
                    parts = []
                    for a in ("on", "off"):
                        r = sel.get((p, a))
                        if r is None or "error" in r or k not in r["requirements"]:
                            parts.append("—")
                            continue
                        q = r["requirements"][k]
                        parts.append(f"{_fmt(q['value'])} {'✓' if q['passed'] else '✗'}")
                    cells.append(" / ".join(parts))
                out.append(f"| {k} | {_fmt(lim)} | " + " | ".join(cells) + " |")
            cells = []
            for p in presets:
                parts = []
                for a in ("on", "off"):
                    r = sel.get((p, a))
                    parts.append("error" if r is None or "error" in r else
                                 ("**pass**" if r["passed"] else f"**{r['exit_status']}**"))
                cells.append(" / ".join(parts))
            out.append("| **result** | | " + " | ".join(cells) + " |")
    return "\n".join(out)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--json")
    ap.add_argument("--presets", default=",".join(list_presets()))
    ap.add_argument("--winds", default=",".join(WINDS))
    ap.add_argument("--from-json", help="print the tables of an earlier --json run")
    a = ap.parse_args()
    if a.from_json:
        rows = json.load(open(a.from_json))
    else:
        rows = fly_all(a.presets.split(","), a.winds.split(","))
        if a.json:
            with open(a.json, "w") as fh:
                json.dump(rows, fh, indent=1)
    print(tables(rows))
