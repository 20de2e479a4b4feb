"""The robustness study (sim layer, studies): over which range of mass and inertia does a
controller keep its mission's specifications on the gains designed for the nominal
airframe?

A full-factorial grid of scale factors — the mass ``mass_kg = s_m · m₀`` and the whole
inertia tensor ``inertia_scale = s_I`` — flown as a sweep (:mod:`copterlab.sim.studies.
run`, the batch kernel), every sample with the controller designed once on the nominal
airframe (as a flight controller tuned once would: ``Study.retune`` False), the mission's
requirements its specifications. The grid must hold the nominal point (1, 1). From the
pass map it reads, per controller:

* the **mass range**: the widest run of grid scales around s_m = 1, at s_I = 1, in which
  every sample passes; its ends, and the first failing scale beyond each end (the true
  limit lies between the two: the grid's resolution is the answer's);
* the **inertia range**: the same along s_I at s_m = 1;
* whether the whole box of the two ranges passes (mass and inertia off together).
"""

from __future__ import annotations

import math
from pathlib import Path

from copterlab.errors import InputError
from copterlab.sim.studies.sweep import Study, check_study_size


def check_scales(values: list[float], option: str) -> tuple[float, ...]:
    """Sorted, unique scale factors > 0 that include 1 (the nominal); one line otherwise."""
    if not values:
        raise InputError(f"{option}: give at least one scale factor")
    for v in values:
        if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
            raise InputError(f"{option}: {v!r}: a scale factor must be a finite number > 0")
    out = tuple(sorted(set(float(v) for v in values)))
    if not any(abs(v - 1.0) < 1e-12 for v in out):
        raise InputError(f"{option}: the scales must include 1 (the nominal airframe)")
    return out


def robustness_study(*, mission: str, airframe: str, controller: str,
                     mass_scales: tuple[float, ...], inertia_scales: tuple[float, ...],
                     nominal_mass_kg: float, wind: str | None = None,
                     seed: int = 0) -> Study:
    """The sweep of the grid (mass in kg: the scales times the nominal mass)."""
    check_study_size(len(mass_scales) * len(inertia_scales), "--mass-scale/--inertia-scale")
    grid = (("mass_kg", tuple(s * nominal_mass_kg for s in mass_scales)),
            ("inertia_scale", tuple(inertia_scales)))
    return Study(airframe=airframe, mission=mission, controller=controller, wind=wind,
                 seed=seed, grid=grid)


def _run_around(passed: list[bool], scales: tuple[float, ...]) -> dict:
    """The run of passes around the nominal index: its ends and the first failures."""
    i0 = min(range(len(scales)), key=lambda i: abs(scales[i] - 1.0))
    if not passed[i0]:
        return {"kept": False, "low": None, "high": None,
                "fails_below": None, "fails_above": None}
    a = i0
    while a > 0 and passed[a - 1]:
        a -= 1
    b = i0
    while b < len(scales) - 1 and passed[b + 1]:
        b += 1
    return {"kept": True, "low": scales[a], "high": scales[b],
            "fails_below": scales[a - 1] if a > 0 else None,
            "fails_above": scales[b + 1] if b < len(scales) - 1 else None}


def kept_ranges(rows: list[dict], mass_scales: tuple[float, ...],
                inertia_scales: tuple[float, ...]) -> dict:
    """The ranges of the module docstring from a sweep's result rows (sample order: mass
    outer, inertia inner, as :func:`copterlab.sim.studies.sweep.sample_values` draws)."""
    ni = len(inertia_scales)
    by = {r["sample"]: bool(r["passed"]) for r in rows}
    grid = [[by[i * ni + j] for j in range(ni)] for i in range(len(mass_scales))]
    jm = min(range(ni), key=lambda j: abs(inertia_scales[j] - 1.0))
    im = min(range(len(mass_scales)), key=lambda i: abs(mass_scales[i] - 1.0))
    mass = _run_around([grid[i][jm] for i in range(len(mass_scales))], mass_scales)
    inertia = _run_around(grid[im], inertia_scales)
    box = None
    if mass["kept"] and inertia["kept"]:
        box = all(grid[i][j] for i in range(len(mass_scales)) for j in range(ni)
                  if mass["low"] <= mass_scales[i] <= mass["high"]
                  and inertia["low"] <= inertia_scales[j] <= inertia["high"])
    return {"mass": mass, "inertia": inertia, "box_passes": box, "pass_map": grid}


def run_robustness(*, mission: str, airframe: str, controllers: tuple[str, ...],
                   mass_scales: tuple[float, ...], inertia_scales: tuple[float, ...],
                   wind: str | None, seed: int, out_dir: Path, chunk: int = 25,
                   scheduler: str | None = None, progress=None) -> dict:
    """Fly the grid for each controller into ``out_dir/<controller>`` and return
    ``{"mission", "airframe", "mass_scales", "inertia_scales", "controllers": {name:
    kept_ranges + success rate}}``."""
    from copterlab.airframe import load_airframe
    from copterlab.sim.studies.run import run_study
    from copterlab.sim.studies.sweep import check_study

    base = load_airframe(airframe)
    studies = {c: robustness_study(mission=mission, airframe=airframe, controller=c,
                                   mass_scales=mass_scales, inertia_scales=inertia_scales,
                                   nominal_mass_kg=base.mass_kg, wind=wind, seed=seed)
               for c in controllers}
    for s in studies.values():
        check_study(s)  # every study refused before any flies
    out = {"mission": mission, "airframe": airframe, "wind": wind, "seed": seed,
           "mass_scales": list(mass_scales), "inertia_scales": list(inertia_scales),
           "nominal_mass_kg": base.mass_kg, "controllers": {}}
    for c, s in studies.items():
        res = run_study(s, out_dir / c, chunk_size=chunk, scheduler=scheduler,
                        progress=progress)
        r = kept_ranges(res.rows, mass_scales, inertia_scales)
        r["success_rate"] = sum(1 for x in res.rows if x["passed"]) / len(res.rows)
        r["results"] = str(out_dir / c / "results.parquet")
        out["controllers"][c] = r
    return out
