"""Where a mission's flight starts, and its event array (layer 8, the loop).

What the loop needs from a mission before it flies: the start state on the landing gear
and the events array (touchdown arming, the low-battery latch, the stop after
touchdown) with the time to fly. Both :func:`copterlab.sim.flights.flight.mission_run`
and the batch plan (:func:`copterlab.sim.loop.batch_plan.plan_batch`) build them here, so
the loop does not import the flights above it.
"""

from __future__ import annotations

import numpy as np

from copterlab.airframe.model import IDX_POS, IDX_QUAT, Airframe
from copterlab.errors import InputError
from copterlab.frames import euler_to_quat
from copterlab.sim.loop.closed_loop import battery_events, resting_altitude
from copterlab.sim.loop.layout import E_RESERVE_SOC, E_STOP_AFTER_S, E_TOUCH_ARM_T, no_events

__all__ = ["ground_start_state", "mission_events"]


def ground_start_state(airframe: Airframe, trim, *, yaw_rad: float = 0.0) -> np.ndarray:
    """Level on the landing gear (static sink included), rotors at their hover speed."""
    x = trim.state(altitude_m=0.0)
    x[IDX_QUAT : IDX_QUAT + 4] = euler_to_quat(0.0, 0.0, yaw_rad)
    h = resting_altitude(airframe)
    if airframe.contact is not None:
        n = len(airframe.contact.points_m)
        h -= airframe.mass_kg * 9.80665 / (n * airframe.contact.stiffness_n_m)
    x[IDX_POS + 2] = -h
    return x


def mission_events(airframe: Airframe, mission, compiled) -> tuple[np.ndarray, float]:
    """The loop's event array for a compiled mission, and how long to fly (s).

    A mission that hovers until the battery reserve lands on the low-battery latch
    and is flown up to 4 h; any other mission arms touchdown detection when its
    land segment starts. Either stops 1 s after touchdown."""
    if compiled.until_battery:
        if not airframe.has_propulsion:
            raise InputError(f"{mission.name}: flying until the battery reserve needs an "
                             f"airframe with propulsion data ({airframe.name} has none)")
        land = compiled.land
        E = battery_events(airframe, policy="land", stop_after_s=1.0,
                           descent_m_s=land.descent_m_s, final_height_m=compiled.land_h_slow_m,
                           final_m_s=land.final_approach_m_s)
        E[E_RESERVE_SOC] = airframe.propulsion.reserve_fraction
        return E, 4.0 * 3600.0
    E = no_events()
    E[E_STOP_AFTER_S] = 1.0
    if compiled.land_start_s is not None:
        E[E_TOUCH_ARM_T] = compiled.land_start_s
    return E, compiled.duration_s
