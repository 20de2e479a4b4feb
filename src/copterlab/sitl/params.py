"""ArduPilot parameter files for flying a copterlab airframe in SITL (layer 10).

:func:`sitl_parameters` is ``copterlab params export --format ardupilot`` (the frame,
the converted gains, the motor and battery settings: :mod:`copterlab.control.params`)
plus what the SITL session needs:

* the outputs of the table (``SERVOn_FUNCTION``: Motor n = 32 + n, the tricopter's tail
  servo Motor7 = 39; outputs the table does not use, 0), and the ESC calibration range
  (``MOT_PWM_MIN``/``MOT_PWM_MAX``) the table reads throttle with;
* ArduPilot builds its GPS, barometer and compass from the reply's truth, so the
  profile's noise goes to its simulator where it has a place: ``SIM_GPS1_NOISE`` (in
  this firmware the amplitude of a slow sine, period 12.6 s, on the GPS *height* only:
  √2 times the profile's vertical 1σ, the same RMS; its GPS has no horizontal noise
  parameter, so the horizontal noise does not reach it), ``SIM_GPS1_HZ``,
  ``SIM_GPS1_LAG_MS``, ``SIM_BARO_RND`` (m), ``SIM_MAG_RND`` (mGauss = 1e-7 T); the IMU
  noise is copterlab's (``--sensors``), so ``SIM_GYR*_RND`` and ``SIM_ACC*_RND`` are 0
  and it is not added twice;
* a profile with a rangefinder: ``RNGFND1_TYPE`` 100 (SITL: the reply's ``rng_1``),
  pointing down, with its range limits ``RNGFND1_MIN``/``RNGFND1_MAX`` (m);
* ``SIM_BATT_VOLTAGE`` a full pack, ``SIM_BATT_CAP_AH`` the capacity; the exporter's
  ``BATT_*`` monitor settings are left out: the JSON keytable of the firmware checked
  against has no battery, so copterlab's pack cannot reach it, ``BATT_MONITOR`` stays
  off, and without a monitor the firmware has no ``BATT_CAPACITY``/``BATT_LOW_*``.

Names are checked against the firmware's own parameter list, fetched over MAVLink
(``tests/validation/test_sitl_ardupilot.py``), of ArduPilot master 9070097 (4.7-dev,
``../shared/tools/ardupilot/BUILD.md``): Copter 4.5's ``SIM_GPS_*`` are ``SIM_GPS1_*``
there, and ``RNGFND1_MIN_CM``/``_MAX_CM`` are ``RNGFND1_MIN``/``_MAX`` in metres.
"""

from __future__ import annotations

import math
from pathlib import Path

from copterlab.airframe.model import Airframe
from copterlab.sensors.profile import SensorProfile

PARAMS_DIR = Path(__file__).resolve().parent / "params"
SHIPPED_PROFILE = "pixhawk"  # the sensor profile the shipped files are written for
MOTOR1_FUNCTION = 33  # SRV_Channel::k_motor1; Motor n = 32 + n
TESLA_PER_MGAUSS = 1e-7
# the firmware the names were checked against (docs/sitl.md, "Parameter names")
ARDUPILOT_CHECKED = "ArduPilot Copter 4.7-dev (master 9070097)"
# the exporter's battery-monitor names: no monitor in SITL here (module docstring)
NO_MONITOR = ("BATT_MONITOR", "BATT_CAPACITY", "BATT_LOW_VOLT", "BATT_LOW_MAH",
              "BATT_CRT_VOLT", "BATT_CRT_MAH", "BATT_FS_LOW_ACT", "BATT_FS_CRT_ACT",
              "BATT_ARM_VOLT", "BATT_ARM_MAH")


def sitl_parameters(airframe: Airframe, profile: SensorProfile, output_map=None
                    ) -> tuple[dict[str, float], set[str], list[str]]:
    """(values in file order, the integer ones, header lines) of the SITL parameter file
    for ``airframe`` flown with sensor ``profile`` and the output table ``output_map``
    (default: :func:`copterlab.sitl.mapping.default_map`)."""
    from copterlab.control.params import export_params
    from copterlab.control.params.catalog import VERSIONS
    from copterlab.sitl.mapping import default_map

    omap = output_map or default_map(airframe)
    res = export_params(airframe, fmt="ardupilot")
    values = {k: v for k, v in res.values.items() if k not in NO_MONITOR}
    ints = set(res.integers)

    def put(name: str, v: float, integer: bool = False) -> None:
        values[name] = float(v)
        if integer:
            ints.add(name)

    by_channel = {o.channel: o for o in omap.outputs}
    if airframe.n_servos:  # AP_MotorsTri: motors 1, 2, 4 and the yaw servo on output 7
        functions = {1: 33, 2: 34, 4: 36, 7: 39}
    else:
        functions = {m: MOTOR1_FUNCTION + m - 1 for m in range(1, 5)}
    for ch in range(1, max(8, max(by_channel)) + 1):
        put(f"SERVO{ch}_FUNCTION", functions.get(ch, 0) if ch in by_channel else 0, True)
    rotor_rows = [o for o in omap.outputs if o.actuator.startswith("rotor")]
    put("MOT_PWM_MIN", rotor_rows[0].pwm_min, True)
    put("MOT_PWM_MAX", rotor_rows[0].pwm_max, True)
    for o in omap.outputs:
        if o.actuator.startswith("servo"):
            put(f"SERVO{o.channel}_MIN", o.pwm_min, True)
            put(f"SERVO{o.channel}_MAX", o.pwm_max, True)
            put(f"SERVO{o.channel}_TRIM", o.pwm_trim, True)
            put(f"SERVO{o.channel}_REVERSED", 1 if o.reversed else 0, True)
    for name in ("SIM_GYR1_RND", "SIM_GYR2_RND", "SIM_ACC1_RND", "SIM_ACC2_RND"):
        put(name, 0.0)
    g, b, m, r = profile.gps, profile.baro, profile.mag, profile.rangefinder
    # SIM_GPS1_NOISE: a sine's amplitude on the height; sqrt(2) sigma has sigma's RMS
    put("SIM_GPS1_NOISE", round(math.sqrt(2.0) * g.pos_noise_m[1], 4) if g else 0.0)
    if g and g.rate_hz:
        put("SIM_GPS1_HZ", g.rate_hz, True)
    put("SIM_GPS1_LAG_MS", round(1000.0 * g.latency_s) if g else 0, True)
    put("SIM_BARO_RND", b.noise_m if b else 0.0)
    put("SIM_MAG_RND", m.noise_t / TESLA_PER_MGAUSS if m else 0.0)
    if r is not None:
        put("RNGFND1_TYPE", 100, True)
        put("RNGFND1_ORIENT", 25, True)
        put("RNGFND1_MIN", r.min_m)
        put("RNGFND1_MAX", min(r.max_m, 7.0))  # 7 m: ArduPilot's default, for max_m = inf
    prop = airframe.propulsion
    if prop is not None:
        put("SIM_BATT_VOLTAGE", 4.2 * prop.battery.cells)
        put("SIM_BATT_CAP_AH", prop.battery.capacity_mah / 1000.0)
    header = [f"{ARDUPILOT_CHECKED} SITL parameters for copterlab airframe {airframe.name}",
              f"names checked against that firmware's parameter list; gains and limits "
              f"converted as for {VERSIONS['ardupilot']}",
              f"sensor noise of profile {profile.name}; output table {omap.source}",
              "no BATT_MONITOR: this firmware's JSON interface has no battery keys, so "
              "copterlab's pack does not reach it (docs/sitl.md)",
              "written by copterlab sitl --params (docs/sitl.md); gains as copterlab params "
              "export writes them (docs/params.md)"]
    header += [f"note: {n}" for n in res.notes]
    return values, ints, header


def render_sitl_parameters(airframe: Airframe, profile: SensorProfile, output_map=None
                           ) -> str:
    """The text of the SITL parameter file (:func:`sitl_parameters`)."""
    from copterlab.control.params.catalog import ARDUPILOT
    from copterlab.control.params.files import render_param_file

    values, ints, header = sitl_parameters(airframe, profile, output_map)
    return render_param_file(values, ints, ARDUPILOT, header)


def shipped_file(name: str) -> Path:
    """The shipped SITL parameter file of preset ``name`` (``sitl/params/NAME.parm``)."""
    return PARAMS_DIR / f"{name}.parm"
