"""A flight's inputs checked against each other before anything is flown.

Each input may be valid alone and the combination still unflyable: a mission that
hovers until the battery reserve on an airframe without propulsion data (no battery to
run down), or a position mission on a board without position and height sensors (the
KK boards: a pilot's stick would be the position loop). :func:`flight_refusal` says why
in one line, :func:`check_flight` raises it as an :class:`~copterlab.errors.InputError`
(exit 2); ``copterlab fly`` calls it before it touches the run folder or compiles a
kernel. :func:`copterlab.sim.flights.matrix.expected_exit` reads the same rule.
"""

from __future__ import annotations

from copterlab.errors import InputError


def flight_refusal(mission, airframe, sensing, *, argument: str = "--sensors") -> str | None:
    """Why ``mission`` (a :class:`~copterlab.missions.Mission`) cannot be flown on
    ``airframe`` with the board ``sensing`` (:func:`copterlab.sim.loop.sensing.resolve_sensing`;
    None: the true state), as the one line ``copterlab fly`` prints; None when it can.
    The board is checked first (``argument`` names its option)."""
    from copterlab.sim.loop.sensing import check_mission_sensors

    try:
        check_mission_sensors(sensing, mission.name, argument=argument)
    except InputError as exc:
        return str(exc)
    if mission.until_battery and not airframe.has_propulsion:
        return (f"{mission.name}: flying until the battery reserve needs an airframe with "
                f"propulsion data ({airframe.name} has none: no battery to run down)")
    return None


def check_flight(mission, airframe, sensing, *, argument: str = "--sensors") -> None:
    """InputError with :func:`flight_refusal`'s line when the flight cannot be flown."""
    why = flight_refusal(mission, airframe, sensing, argument=argument)
    if why is not None:
        raise InputError(why)
