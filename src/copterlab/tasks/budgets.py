"""Budget commands: budget, compare (airframes side by side) and endurance (flown)."""

from __future__ import annotations

from pathlib import Path

ENDURANCE_POLICIES = ("land", "throttle_cut")

# the quantities `copterlab compare` tabulates, with their formats
COMPARE_ROWS = (
    ("mass_kg", ".3f"), ("n_rotors", "d"), ("prop_diameter_m", ".4f"),
    ("battery_energy_wh", ".1f"), ("hover_throttle", ".3f"), ("hover_power_w", ".1f"),
    ("hover_efficiency_g_per_w", ".2f"), ("flight_time_min", ".2f"),
    ("thrust_to_weight", ".2f"), ("max_current_a", ".1f"),
    ("motor_time_constant_s", ".4f"), ("yaw_authority_nm", ".4f"),
    ("yaw_authority_rad_s2", ".2f"),
)


def budget(*, airframe: str, reserve: float | None = None):
    """Flight-time budget and component checks of ``airframe`` (a Budget); ``reserve``
    is the battery fraction kept (default: the airframe's)."""
    from copterlab.airframe import load_airframe
    from copterlab.budget import compute_budget

    if reserve is not None and not (0.0 <= reserve < 1.0):
        from copterlab.errors import InputError

        raise InputError(f"--reserve: must be in [0, 1), got {reserve}")
    return compute_budget(load_airframe(airframe), reserve_fraction=reserve)


def compare(*, airframes: list[str]) -> list:
    """The budgets of two or more airframes, in the order given."""
    from copterlab.airframe import load_airframe
    from copterlab.budget import compute_budget
    from copterlab.errors import InputError

    if len(airframes) < 2:
        raise InputError("AIRFRAMES: give at least two airframes to compare")
    return [compute_budget(load_airframe(a)) for a in airframes]


def endurance(*, airframe: str, policy: str = "land", reserve: float | None = None,
              ramp_s: float = 10.0, out: Path | None = None, force: bool = False) -> dict:
    """Hover on a full pack until the battery reserve, then land (or cut the throttle
    over ``ramp_s``); with ``out``, its log and summary. Returns the summary."""
    from copterlab.airframe import load_airframe
    from copterlab.errors import InputError
    from copterlab.io import check_writable_parent, prepare_out, save_result, stage
    from copterlab.sim.flights.endurance import endurance_flight

    if policy not in ENDURANCE_POLICIES:
        raise InputError(f"--policy: must be land or throttle_cut, got {policy!r}")
    if reserve is not None and not (0.0 < reserve < 1.0):
        raise InputError(f"--reserve: must be in (0, 1), got {reserve}")
    if not (ramp_s > 0):
        raise InputError(f"--ramp: must be > 0 s, got {ramp_s}")
    prepare_out(out, force)
    if out is not None:
        check_writable_parent(out, kind="folder")
    res, s = endurance_flight(load_airframe(airframe), policy=policy,
                              reserve_fraction=reserve, ramp_s=ramp_s)
    if out is not None:
        stage(lambda folder: save_result(res, folder), out)
        s["out"] = str(out)
    return s
