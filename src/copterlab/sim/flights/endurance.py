"""Endurance: hover on a full pack until the battery reserve, then land (layer 8)."""

from __future__ import annotations

import numpy as np

from copterlab.airframe.model import Airframe
from copterlab.control.cascade import REF_POS, REF_SIZE
from copterlab.integrate import DEFAULT_DT
from copterlab.missions.reference import hold_reference
from copterlab.sim.analyses.analysis import START_ALTITUDE_M
from copterlab.sim.loop.closed_loop import simulate_closed_loop


def endurance_flight(airframe: Airframe, *, policy: str = "land",
                     reserve_fraction: float | None = None, ramp_s: float = 10.0,
                     max_duration_s: float = 7200.0, dt: float = DEFAULT_DT,
                     log_every: int = 100):
    """Hover at 1 m from a full charge until the low-battery latch, then land (or, with
    ``policy="throttle_cut"``, cut the throttle as 001_b4259fa2d8dcf419.txt does).

    The flight starts at the hover trim at 1 m on a full pack (t = 0 is the
    take-off instant: the climb is not flown). Returns (SimResult, summary dict)
    with the flight time to the latch, the budget's flight time and the
    touchdown speed (the CoM's vertical speed at first gear contact).
    """
    from copterlab.budget import compute_budget
    from copterlab.sim.loop.closed_loop import battery_events

    budget = compute_budget(airframe, reserve_fraction=reserve_fraction)
    if not budget.can_hover:
        from copterlab.errors import CannotHoverError

        raise CannotHoverError(f"{airframe.name}: cannot hover (thrust-to-weight "
                               f"{budget.thrust_to_weight:.2f})")
    E = battery_events(airframe, policy=policy, reserve_fraction=reserve_fraction,
                       ramp_s=ramp_s)
    ref = np.zeros(REF_SIZE)
    ref[REF_POS + 2] = -START_ALTITUDE_M
    res = simulate_closed_loop(airframe, hold_reference(ref), max_duration_s, dt=dt,
                               log_every=log_every, events=E)
    ev = res.metadata["events"]
    t_latch = ev["latch_time_s"]
    summary = {
        "airframe": airframe.name,
        "policy": policy,
        "status": res.status,
        "flight_time_min": None if t_latch is None else t_latch / 60.0,
        "budget_flight_time_min": budget.flight_time_min,
        "difference_pct": None if t_latch is None else
        100.0 * (t_latch / 60.0 - budget.flight_time_min) / budget.flight_time_min,
        "reserve_fraction": budget.reserve_fraction,
        **ev,
    }
    if policy == "throttle_cut":
        summary["throttle_ramp_s"] = ramp_s
    return res, summary
