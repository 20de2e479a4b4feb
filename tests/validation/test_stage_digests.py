"""Recorded logs of a scenario set: the closed loop's logs stay what they were.

The loop was cut into named stages (sim/loop/stages.py) with identity sensors and estimator;
before and after, every log of this set was compared bit for bit (docs/architecture.md).
This test keeps that, to within what another machine can change: each scenario's log
columns are recorded by their row count, mean, RMS, largest magnitude and 33 evenly
spaced samples, and a run must reproduce each within 1e-8 of that largest magnitude plus
1e-9. Another CPU's or library build's last-bit differences (a different BLAS kernel in
the trim or the LQR design: at most 7e-13 of a column's scale, measured with
OPENBLAS_CORETYPE) pass; any change of the model, controller or loop moves them by far
more. (The first record was a hash of the columns rounded to 12 digits, which a single
last-bit difference anywhere in 2 million values flipped: it failed on an AVX-512 EPYC
with today's numpy/scipy with no change of code.)
A deliberate change of results re-records them with
``python tests/validation/test_stage_digests.py`` and says why in its commit.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

RECORD = Path(__file__).with_name("stage_record.json")
RTOL = 1e-8  # of a column's largest magnitude ...
ATOL = 1e-9  # ... plus this (SI units): columns that stay ~0 (p in a symmetric hover)
N_AT = 33  # samples a column

# (airframe, mission, controller, wind)
FLIGHTS = [
    ("tricopter", "path", "pid", None),
    ("tricopter", "path", "lqr", "light+seed:3"),
    ("quad-x-f450", "circle", "pid", "moderate+seed:5"),
    ("quad-plus-f450", "hover", "lqr", None),
    ("tricopter", "hover", "pid", "constant:2,1,0+gust:0,2,0@3+1"),
]


def _profile(a) -> dict:
    """A column's record: its length, mean, RMS, largest magnitude and N_AT samples."""
    a = np.asarray(a, dtype=float).ravel()
    idx = np.unique(np.linspace(0, a.size - 1, N_AT).round().astype(int)) if a.size else []
    return {"n": int(a.size), "mean": float(a.mean()) if a.size else 0.0,
            "rms": float(np.sqrt((a * a).mean())) if a.size else 0.0,
            "scale": float(np.abs(a).max()) if a.size else 0.0,
            "at": [float(a[i]) for i in idx]}


def _log_record(result) -> dict:
    cols = result.columns()
    return {k: _profile(cols[k]) for k in sorted(cols)}


def _differences(got: dict, want: dict) -> list[str]:
    """Columns of ``got`` that are not ``want`` to within RTOL of their scale."""
    out = []
    if sorted(got) != sorted(want):
        return [f"columns {sorted(set(got) ^ set(want))} added or missing"]
    for k, w in want.items():
        g = got[k]
        if g["n"] != w["n"]:
            out.append(f"{k}: {g['n']} values, recorded {w['n']}")
            continue
        tol = RTOL * w["scale"] + ATOL
        worst = max(abs(g[q] - w[q]) for q in ("mean", "rms", "scale"))
        worst = max([worst] + [abs(x - y) for x, y in zip(g["at"], w["at"], strict=True)])
        if worst > tol:
            out.append(f"{k}: off by {worst:.3g} (allowed {tol:.3g})")
    return out


def scenario_records() -> dict[str, dict]:
    """The record of every scenario: the fly logs, the endurance flight (low-battery latch
    and landing) and a turbulent batch's summaries."""
    from copterlab.airframe import load_airframe
    from copterlab.missions import load_mission, parse_wind_spec
    from copterlab.sim.flights.endurance import endurance_flight
    from copterlab.sim.flights.flight import fly_mission
    from copterlab.sim.loop.batch import simulate_batch

    out = {}
    for af, mission, ctrl, wind in FLIGHTS:
        f = fly_mission(load_airframe(af), load_mission(mission), controller=ctrl,
                        wind=None if wind is None else parse_wind_spec(wind))
        out[f"{af}/{mission}/{ctrl}/{wind}"] = _log_record(f.result)
    res, _ = endurance_flight(load_airframe("tricopter"))
    out["endurance/tricopter"] = _log_record(res)
    b = simulate_batch(load_airframe("tricopter"), "hover", n=8,
                       overrides={"mass_kg": np.linspace(1.3, 1.7, 8), "wind.seed": np.arange(8.0)},
                       wind=parse_wind_spec("light"), threads=1)
    out["batch/tricopter/hover"] = {"summary": _profile(b.summary), "x_end": _profile(b.x_end)}
    return out


@pytest.fixture(scope="module")
def records():
    return scenario_records()


def _recorded() -> dict[str, dict]:
    return json.loads(RECORD.read_text()) if RECORD.is_file() else {}


@pytest.mark.parametrize("name", list(_recorded()) or ["(no record)"])
def test_scenario_log_matches_its_record(records, name):
    assert RECORD.is_file(), f"{RECORD} is missing"
    bad = _differences(records[name], _recorded()[name])
    assert not bad, (
        f"{name}: the log changed ({'; '.join(bad[:5])}"
        f"{f'; and {len(bad) - 5} more' if len(bad) > 5 else ''}); if the change is "
        "meant, re-record with `python tests/validation/test_stage_digests.py`")


def test_the_comparison_sees_a_change_of_one_part_in_a_million():
    """The tolerance is far below what a model change does: a column moved by 1e-6 of its
    scale from some row on (a change in a closed loop carries on to the end) fails, by
    1e-10 passes, and so does a different length. (A change confined to a few rows
    between two samples would move only the mean and RMS, diluted by the row count.)"""
    want = {"x": _profile(np.linspace(-3.0, 5.0, 1000))}
    for delta, ok in ((1e-6, False), (1e-10, True)):
        a = np.linspace(-3.0, 5.0, 1000)
        a[700:] += delta * 5.0
        assert (not _differences({"x": _profile(a)}, want)) == ok
    assert _differences({"x": _profile(np.linspace(-3.0, 5.0, 999))}, want)


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
    RECORD.write_text(json.dumps(scenario_records(), indent=0, sort_keys=True) + "\n")
    print(f"{RECORD}: {RECORD.stat().st_size} bytes")
