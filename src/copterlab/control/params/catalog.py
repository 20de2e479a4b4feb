"""The autopilot parameters copterlab reads and writes: units, documented ranges,
firmware defaults and the source file that defines each (layer 6).

Pinned releases: ArduPilot Copter 4.5.x and PX4 v1.15. The ranges are the
``@Range`` (ArduPilot) and ``@min``/``@max`` (PX4) metadata of the source files
named in :data:`SOURCES`; docs/params.md lists them and says where the stored
copy of a file could not be tied to the pinned tag. Neither firmware enforces
these ranges when a parameter is set, so copterlab does not either: a value outside
one is a warning, on export and on import alike (it flags typing and unit mistakes,
a centimetre-era value 100 times off, without refusing a file copterlab wrote
itself); ``params import --strict-ranges`` refuses it instead. What no firmware value
can be (:func:`copterlab.control.params.convert.invalid_reason`: a fraction of an
integer parameter, a negative value of a parameter documented from 0 up) is refused.

A filter cut-off marked ``zero_disables`` accepts 0 although its documented
range starts above 0: the firmware's filter passes the signal through for a
cut-off ≤ 0 (ArduPilot's ``calc_lowpass_alpha_dt``). A value equal to the
firmware's own default is accepted even where the default lies outside the
documented range (``PSC_VELZ_I`` defaults to 0 below its range 0.02..1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

ARDUPILOT = "ardupilot"
PX4 = "px4"
FORMATS = (ARDUPILOT, PX4)
VERSIONS = {ARDUPILOT: "ArduPilot Copter 4.5.x", PX4: "PX4 v1.15"}

SOURCES = {
    "AC_AttitudeControl": "ArduPilot libraries/AC_AttitudeControl/AC_AttitudeControl.cpp",
    "AC_AttitudeControl_Multi": "ArduPilot libraries/AC_AttitudeControl/"
                                "AC_AttitudeControl_Multi.cpp (.h for the defaults)",
    "AC_PID": "ArduPilot libraries/AC_PID/AC_PID.cpp",
    "AC_PosControl": "ArduPilot libraries/AC_AttitudeControl/AC_PosControl.cpp",
    "AP_MotorsMulticopter": "ArduPilot libraries/AP_Motors/AP_MotorsMulticopter.cpp and "
                            "AP_Motors_Thrust_Linearization.cpp",
    "AP_MotorsMatrix": "ArduPilot libraries/AP_Motors/AP_MotorsMatrix.cpp",
    "AP_MotorsTri": "ArduPilot libraries/AP_Motors/AP_MotorsTri.cpp",
    "SRV_Channel": "ArduPilot libraries/SRV_Channel/SRV_Channel.cpp",
    "Copter": "ArduPilot ArduCopter/Parameters.cpp",
    "AC_WPNav": "ArduPilot libraries/AC_WPNav/AC_WPNav.cpp",
    "AP_BattMonitor": "ArduPilot libraries/AP_BattMonitor/AP_BattMonitor_Params.cpp",
    "AP_InertialSensor": "ArduPilot libraries/AP_InertialSensor/AP_InertialSensor.cpp",
    "AP_Scheduler": "ArduPilot libraries/AP_Scheduler/AP_Scheduler.cpp",
    "mc_rate_control": "PX4 src/modules/mc_rate_control/mc_rate_control_params.c",
    "rate_control": "PX4 src/lib/rate_control/rate_control.cpp",
    "mc_att_control": "PX4 src/modules/mc_att_control/mc_att_control_params.c",
    "mc_pos_control_gain": "PX4 src/modules/mc_pos_control/"
                           "multicopter_position_control_gain_params.c",
    "mc_pos_control_limits": "PX4 src/modules/mc_pos_control/"
                             "multicopter_position_control_limits_params.c",
    "mc_pos_control": "PX4 src/modules/mc_pos_control/multicopter_position_control_params.c",
    "control_allocator": "PX4 src/modules/control_allocator/module.yaml",
    "ControlAllocationPseudoInverse": "PX4 src/modules/control_allocator/ControlAllocation/"
                                      "ControlAllocationPseudoInverse.cpp",
    "ActuatorEffectivenessTilts": "PX4 src/modules/control_allocator/"
                                  "VehicleActuatorEffectiveness/ActuatorEffectivenessTilts.cpp",
    "motor_params": "PX4 src/lib/mixer_module/motor_params.c",
    "imu_gyro": "PX4 src/modules/sensors/vehicle_angular_velocity/imu_gyro_parameters.c",
    "commander": "PX4 src/modules/commander/commander_params.c (MAV_TYPE)",
    "battery": "PX4 src/lib/battery/module.yaml",
}


@dataclass(frozen=True)
class ParamSpec:
    """One autopilot parameter: unit, documented range, firmware default, source."""

    name: str
    unit: str
    lo: float
    hi: float
    default: float | None
    source: str
    integer: bool = False
    zero_disables: bool = False
    role: str = "mapped"  # "mapped", "frame", "not_modelled" (with ``why``), "info"
    why: str = ""
    # a not-modelled parameter at this value changes nothing (a filter at 0, a
    # feed-forward at 0); None: it always matters
    neutral: float | None = 0.0

    def in_range(self, v: float) -> bool:
        """Whether ``v`` is inside the documented range (0 where it disables, and the
        default, always are), to 1e-9 of the range's size."""
        if self.zero_disables and v == 0.0:
            return True
        if self.default is not None and v == self.default:
            return True
        tol = 1e-9 * max(1.0, abs(self.lo), abs(self.hi) if math.isfinite(self.hi) else 1.0)
        return self.lo - tol <= v <= self.hi + tol

    def range_text(self) -> str:
        """The documented range as ``[lo, hi]`` text (∞ for an open end)."""
        def f(x: float) -> str:
            return "∞" if math.isinf(x) else f"{x:g}"

        return f"[{f(self.lo)}, {f(self.hi)}]"


INF = math.inf


def _add(table: dict, name: str, unit: str, lo: float, hi: float, default: float | None,
         source: str, **kw) -> None:
    table[name] = ParamSpec(name, unit, lo, hi, default, source, **kw)


def _ardupilot() -> dict[str, ParamSpec]:
    t: dict[str, ParamSpec] = {}
    m = "AC_AttitudeControl_Multi"
    # rate PIDs (AC_PID); defaults of AC_AttitudeControl_Multi.h
    for ax, p_rng, i_rng, d_rng, p0, i0, d0, flte0, fltt_rng, flte_rng, fltd_rng in (
            ("RLL", (0.01, 0.5), (0.01, 2.0), (0.0, 0.05), 0.135, 0.135, 0.0036, 0.0,
             (5, 100), (0, 100), (5, 100)),
            ("PIT", (0.01, 0.5), (0.01, 2.0), (0.0, 0.05), 0.135, 0.135, 0.0036, 0.0,
             (5, 100), (0, 100), (5, 100)),
            ("YAW", (0.10, 2.5), (0.01, 1.0), (0.0, 0.02), 0.180, 0.018, 0.0, 2.5,
             (1, 50), (0, 20), (5, 50))):
        pre = f"ATC_RAT_{ax}_"
        _add(t, pre + "P", "s/rad", *p_rng, p0, m)
        _add(t, pre + "I", "1/rad", *i_rng, i0, m)
        _add(t, pre + "D", "s²/rad", *d_rng, d0, m)
        _add(t, pre + "FLTD", "Hz", *fltd_rng, 20.0, m, zero_disables=True)
        _add(t, pre + "FLTT", "Hz", *fltt_rng, 20.0, m, zero_disables=True, role="not_modelled",
             why="low-pass filter on the rate target: copterlab's rate PID has none")
        _add(t, pre + "FLTE", "Hz", *flte_rng, flte0, m, zero_disables=True,
             role="not_modelled", why="low-pass filter on the rate error (P, I and D): "
             "copterlab's rate PID has none")
        _add(t, pre + "IMAX", "", 0.0, 1.0, 0.5, m, role="not_modelled",
             why="integrator clamp: copterlab limits the PID output, not the integrator",
             neutral=None)
        _add(t, pre + "FF", "s/rad", 0.0, 0.5, 0.0, m, role="not_modelled",
             why="rate feed-forward: copterlab's rate loop has none")
        _add(t, pre + "D_FF", "s²/rad", 0.0, 0.02, 0.0, m, role="not_modelled",
             why="derivative feed-forward of the target: copterlab's rate loop has none")
        _add(t, pre + "SMAX", "", 0.0, 200.0, 0.0, m, role="not_modelled",
             why="slew-rate limiter of P and D: copterlab has none")
        _add(t, pre + "PDMX", "", 0.0, 1.0, 0.0, m, role="not_modelled",
             why="limit on P + D: copterlab has none")
        for nf in ("NTF", "NEF"):
            _add(t, pre + nf, "", 0, 8, 0, m, integer=True, role="not_modelled",
                 why="notch filter index: copterlab has no notch filters")
    a = "AC_AttitudeControl"
    for ax in ("RLL", "PIT", "YAW"):
        _add(t, f"ATC_ANG_{ax}_P", "1/s", 3.0, 12.0, 4.5, a)
    for ax in ("R", "P", "Y"):
        _add(t, f"ATC_RATE_{ax}_MAX", "deg/s", 0.0, 1080.0, 0.0, a, zero_disables=True)
    _add(t, "ATC_ACCEL_R_MAX", "cdeg/s²", 0.0, 180000.0, 110000.0, a, role="not_modelled",
         why="input shaping and square-root angle controller: copterlab's attitude loop is a "
             "pure P (ArduPilot's too when this is 0)")
    _add(t, "ATC_ACCEL_P_MAX", "cdeg/s²", 0.0, 180000.0, 110000.0, a, role="not_modelled",
         why="as ATC_ACCEL_R_MAX")
    _add(t, "ATC_ACCEL_Y_MAX", "cdeg/s²", 0.0, 72000.0, 27000.0, a, role="not_modelled",
         why="as ATC_ACCEL_R_MAX")
    _add(t, "ATC_RATE_FF_ENAB", "", 0, 1, 1, a, integer=True, role="not_modelled",
         why="body-rate feed-forward of the shaped target: copterlab feeds only the yaw rate "
             "of the reference forward")
    _add(t, "ATC_INPUT_TC", "s", 0.0, 1.0, 0.15, a, role="info",
         why="pilot input time constant (used with ATC_RATE_FF_ENAB)")
    _add(t, "ATC_ANGLE_BOOST", "", 0, 1, 1, a, integer=True, role="info",
         why="throttle boost with tilt: copterlab's collective is the force along the thrust "
             "axis, which boosts the same way")
    _add(t, "ATC_SLEW_YAW", "cdeg/s", 500.0, 18000.0, 6000.0, a, role="info",
         why="yaw target slew in auto modes")
    _add(t, "ATC_THR_MIX_MAX", "", 0.5, 0.9, 0.5, m, role="info",
         why="throttle/attitude priority of the mixer: copterlab's allocator keeps thrust, "
             "roll and pitch and gives up yaw first")
    _add(t, "ATC_THR_MIX_MIN", "", 0.1, 0.25, 0.1, m, role="info",
         why="as ATC_THR_MIX_MAX")
    _add(t, "ATC_THR_MIX_MAN", "", 0.1, 0.9, 0.1, m, role="info",
         why="as ATC_THR_MIX_MAX")
    _add(t, "ANGLE_MAX", "cdeg", 1000.0, 8000.0, 3000.0, "Copter")
    p = "AC_PosControl"
    _add(t, "PSC_POSXY_P", "1/s", 0.5, 2.0, 1.0, p)
    _add(t, "PSC_POSZ_P", "1/s", 1.0, 3.0, 1.0, p)
    _add(t, "PSC_VELXY_P", "1/s", 0.1, 6.0, 2.0, p)
    _add(t, "PSC_VELXY_I", "1/s²", 0.02, 1.0, 1.0, p)
    _add(t, "PSC_VELXY_D", "", 0.0, 1.0, 0.5, p)
    _add(t, "PSC_VELXY_FLTD", "Hz", 0.0, 100.0, 5.0, p, zero_disables=True)
    _add(t, "PSC_VELXY_FLTE", "Hz", 0.0, 100.0, 5.0, p, zero_disables=True, role="not_modelled",
         why="low-pass filter on the velocity error: copterlab's velocity PID has none")
    _add(t, "PSC_VELXY_IMAX", "cm/s²", 0.0, 4500.0, 1000.0, p, role="not_modelled",
         why="integrator clamp: copterlab limits the PID output (velocity out_limit)",
         neutral=None)
    _add(t, "PSC_VELXY_FF", "", 0.0, 6.0, 0.0, p, role="not_modelled",
         why="velocity feed-forward gain: copterlab feeds the reference acceleration forward")
    _add(t, "PSC_VELZ_P", "1/s", 1.0, 8.0, 5.0, p)
    _add(t, "PSC_VELZ_I", "1/s²", 0.02, 1.0, 0.0, p)
    _add(t, "PSC_VELZ_D", "", 0.0, 1.0, 0.0, p)
    _add(t, "PSC_VELZ_FLTD", "Hz", 0.0, 100.0, 5.0, p, zero_disables=True)
    _add(t, "PSC_VELZ_FLTE", "Hz", 0.0, 100.0, 5.0, p, zero_disables=True, role="not_modelled",
         why="low-pass filter on the climb-rate error: copterlab's velocity PID has none")
    _add(t, "PSC_VELZ_IMAX", "cm/s²", 1.0, 8.0, 1000.0, p, role="not_modelled",
         why="integrator clamp (documented range 1..8 disagrees with the 1000 cm/s² default)",
         neutral=None)
    _add(t, "PSC_VELZ_FF", "", 0.0, 1.0, 0.0, p, role="not_modelled",
         why="climb-rate feed-forward gain")
    accz = ("vertical acceleration loop (accelerometer feedback to throttle): copterlab's "
            "cascade turns the acceleration command into thrust with its mass, m·(a − g), "
            "and has no such loop")
    for k, unit, lo, hi, d0 in (("P", "", 0.2, 1.5, 0.5), ("I", "", 0.0, 3.0, 1.0),
                                ("D", "", 0.0, 0.4, 0.0), ("IMAX", "d%", 0.0, 1000.0, 800.0),
                                ("FF", "", 0.0, 0.5, 0.0), ("FLTT", "Hz", 1, 50, 0.0),
                                ("FLTE", "Hz", 1, 100, 20.0), ("FLTD", "Hz", 1, 100, 0.0),
                                ("SMAX", "", 0.0, 200.0, 0.0)):
        _add(t, f"PSC_ACCZ_{k}", unit, lo, hi, d0, p, zero_disables=k.startswith("FLT"),
             role="not_modelled", why=accz, neutral=None if k in ("P", "I") else 0.0)
    _add(t, "PSC_ANGLE_MAX", "deg", 0.0, 45.0, 0.0, p, zero_disables=True)
    _add(t, "PSC_JERK_XY", "m/s³", 1.0, 20.0, 5.0, p, role="info",
         why="kinematic input shaping of the position target")
    _add(t, "PSC_JERK_Z", "m/s³", 5.0, 50.0, 5.0, p, role="info",
         why="kinematic input shaping of the altitude target")
    w = "AC_WPNav"
    _add(t, "WPNAV_SPEED", "cm/s", 10.0, 2000.0, 500.0, w)
    _add(t, "WPNAV_SPEED_UP", "cm/s", 10.0, 1000.0, 250.0, w)
    _add(t, "WPNAV_SPEED_DN", "cm/s", 10.0, 500.0, 150.0, w)
    mo = "AP_MotorsMulticopter"
    _add(t, "MOT_THST_EXPO", "", -1.0, 1.0, 0.65, mo)
    _add(t, "MOT_THST_HOVER", "", 0.125, 0.6875, 0.35, mo)
    _add(t, "MOT_SPIN_ARM", "", 0.0, 1.0, 0.10, mo, role="info",
         why="armed idle output (on the ground only)")
    _add(t, "MOT_SPIN_MIN", "", 0.0, 1.0, 0.15, mo)
    _add(t, "MOT_SPIN_MAX", "", 0.0, 1.0, 0.95, mo)
    _add(t, "MOT_BAT_VOLT_MAX", "V", 6.0, 53.0, 0.0, mo, zero_disables=True)
    _add(t, "MOT_BAT_VOLT_MIN", "V", 6.0, 42.0, 0.0, mo, zero_disables=True)
    _add(t, "MOT_HOVER_LEARN", "", 0, 2, 2, mo, integer=True, role="info",
         why="hover-throttle learning: exported off (the trim's MOT_THST_HOVER); copterlab's "
             "own estimator is hover_thrust.enabled (control/hte.py)")
    _add(t, "MOT_PWM_MIN", "PWM", 0.0, 2000.0, 0.0, mo, role="info",
         why="the ESC's 0..1 throttle is taken as MOT_PWM_MIN..MOT_PWM_MAX")
    _add(t, "MOT_PWM_MAX", "PWM", 0.0, 2000.0, 0.0, mo, role="info",
         why="as MOT_PWM_MIN")
    _add(t, "MOT_YAW_HEADROOM", "PWM", 0.0, 500.0, 200.0, mo, role="not_modelled",
         why="yaw headroom of the matrix mixer's saturation handling", neutral=None)
    _add(t, "MOT_YAW_SV_ANGLE", "deg", 5.0, 80.0, 30.0, mo)
    _add(t, "MOT_BAT_CURR_MAX", "A", 0.0, 200.0, 0.0, mo, role="not_modelled",
         why="current limiting of the maximum throttle")
    s = "SRV_Channel"
    _add(t, "SERVO7_MIN", "PWM", 500.0, 2200.0, 1100.0, s)
    _add(t, "SERVO7_MAX", "PWM", 800.0, 2200.0, 1900.0, s)
    _add(t, "SERVO7_TRIM", "PWM", 800.0, 2200.0, 1500.0, s)
    _add(t, "SERVO7_REVERSED", "", 0, 1, 0, s, integer=True)
    _add(t, "SERVO7_FUNCTION", "", -1, 200, 0, s, integer=True, role="frame")
    _add(t, "FRAME_CLASS", "", 0, 18, 0, "Copter", integer=True, role="frame")
    _add(t, "FRAME_TYPE", "", 0, 19, 1, "Copter", integer=True, role="frame")
    b = "AP_BattMonitor"
    _add(t, "BATT_CAPACITY", "mAh", 0.0, 1e6, 3300.0, b, role="info",
         why="battery capacity: copterlab's battery is the airframe's [propulsion.battery]")
    _add(t, "BATT_LOW_VOLT", "V", 0.0, 100.0, 10.5, b, role="info",
         why="low-battery failsafe voltage: copterlab's is low_battery_cell_v")
    _add(t, "BATT_LOW_MAH", "mAh", 0.0, 1e6, 0.0, b, role="info",
         why="low-battery failsafe capacity: copterlab's is reserve_fraction")
    _add(t, "INS_GYRO_FILTER", "Hz", 0.0, 256.0, 20.0, "AP_InertialSensor", role="not_modelled",
         why="gyro low-pass filter: copterlab's controller reads the true body rates")
    _add(t, "SCHED_LOOP_RATE", "Hz", 50, 2000, 400, "AP_Scheduler", integer=True, role="info",
         why="main loop rate: copterlab runs its loops at rate_hz (gains are continuous-time)")
    return t


def _px4() -> dict[str, ParamSpec]:
    t: dict[str, ParamSpec] = {}
    r = "mc_rate_control"
    for ax, lim, p_hi, d_hi, p0, i0, d0 in (("ROLL", "MC_RR_INT_LIM", 0.5, 0.01, 0.15, 0.2, 0.003),
                                            ("PITCH", "MC_PR_INT_LIM", 0.6, INF, 0.15, 0.2, 0.003),
                                            ("YAW", "MC_YR_INT_LIM", 0.6, INF, 0.2, 0.1, 0.0)):
        pre = f"MC_{ax}RATE_"
        _add(t, pre + "P", "1/(rad/s)", 0.01 if ax != "YAW" else 0.0, p_hi, p0, r)
        _add(t, pre + "I", "1/rad", 0.0, INF, i0, r)
        _add(t, pre + "D", "s/rad", 0.0, d_hi, d0, r)
        _add(t, pre + "K", "", 0.01, 5.0, 1.0, r)
        _add(t, pre + "FF", "1/(rad/s)", 0.0, INF, 0.0, r, role="not_modelled",
             why="rate feed-forward: copterlab's rate loop has none")
        _add(t, lim, "", 0.0, INF, 0.30, r, role="not_modelled",
             why="integrator clamp: copterlab limits the PID output, not the integrator",
             neutral=None)
    _add(t, "MC_YAW_TQ_CUTOFF", "Hz", 0.0, 10.0, 2.0, r, zero_disables=True,
         role="not_modelled", why="low-pass filter on the yaw torque setpoint: copterlab has "
         "none")
    _add(t, "MC_BAT_SCALE_EN", "", 0, 1, 0, r, integer=True, role="info",
         why="battery scaling of the outputs (no effect on a full pack, where the conversion "
             "is made)")
    a = "mc_att_control"
    _add(t, "MC_ROLL_P", "1/s", 0.0, 12.0, 6.5, a)
    _add(t, "MC_PITCH_P", "1/s", 0.0, 12.0, 6.5, a)
    _add(t, "MC_YAW_P", "1/s", 0.0, 5.0, 2.8, a)
    _add(t, "MC_YAW_WEIGHT", "", 0.0, 1.0, 0.4, a, role="info",
         why="yaw de-prioritisation of the attitude error; PX4 divides MC_YAW_P by it, so the "
             "small-error yaw gain is MC_YAW_P")
    _add(t, "MC_ROLLRATE_MAX", "deg/s", 0.0, 1800.0, 220.0, a)
    _add(t, "MC_PITCHRATE_MAX", "deg/s", 0.0, 1800.0, 220.0, a)
    _add(t, "MC_YAWRATE_MAX", "deg/s", 0.0, 1800.0, 200.0, a)
    g = "mc_pos_control_gain"
    _add(t, "MPC_XY_P", "1/s", 0.0, 2.0, 0.95, g)
    _add(t, "MPC_Z_P", "1/s", 0.1, 1.5, 1.0, g)
    _add(t, "MPC_XY_VEL_P_ACC", "1/s", 1.2, 5.0, 1.8, g)
    _add(t, "MPC_XY_VEL_I_ACC", "1/s²", 0.0, 60.0, 0.4, g)
    _add(t, "MPC_XY_VEL_D_ACC", "", 0.1, 2.0, 0.2, g)
    _add(t, "MPC_Z_VEL_P_ACC", "1/s", 2.0, 15.0, 4.0, g)
    _add(t, "MPC_Z_VEL_I_ACC", "1/s²", 0.2, 3.0, 2.0, g)
    _add(t, "MPC_Z_VEL_D_ACC", "", 0.0, 2.0, 0.0, g)
    lim = "mc_pos_control_limits"
    _add(t, "MPC_XY_VEL_MAX", "m/s", 0.0, 20.0, 12.0, lim)
    _add(t, "MPC_Z_VEL_MAX_UP", "m/s", 0.5, 8.0, 3.0, lim)
    _add(t, "MPC_Z_VEL_MAX_DN", "m/s", 0.5, 4.0, 1.5, lim)
    _add(t, "MPC_TILTMAX_AIR", "deg", 20.0, 89.0, 45.0, lim)
    _add(t, "MPC_THR_HOVER", "norm", 0.1, 0.8, 0.5, "mc_pos_control")
    _add(t, "MPC_USE_HTE", "", 0, 1, 1, "mc_pos_control", integer=True, role="info",
         why="hover-thrust estimator: copterlab's hover_thrust.enabled (control/hte.py)")
    _add(t, "MPC_VELD_LP", "Hz", 0.0, 50.0, 5.0, "mc_pos_control", zero_disables=True)
    _add(t, "IMU_DGYRO_CUTOFF", "Hz", 0.0, 1000.0, 30.0, "imu_gyro", zero_disables=True)
    _add(t, "IMU_GYRO_CUTOFF", "Hz", 0.0, 1000.0, 40.0, "imu_gyro", zero_disables=True,
         role="not_modelled", why="gyro low-pass filter: copterlab's controller reads the "
         "true body rates")
    _add(t, "IMU_GYRO_RATEMAX", "Hz", 100, 2000, 400, "imu_gyro", integer=True, role="info",
         why="rate-loop rate: copterlab runs its loops at rate_hz (gains are continuous-time)")
    _add(t, "THR_MDL_FAC", "", 0.0, 1.0, 0.0, "motor_params")
    c = "control_allocator"
    _add(t, "CA_AIRFRAME", "", 0, 12, 0, c, integer=True, role="frame")
    _add(t, "CA_METHOD", "", 0, 2, 2, c, integer=True, role="info",
         why="allocation method (pseudo-inverse with clipping or sequential desaturation): "
             "the same normalised matrix inside the limits")
    _add(t, "CA_ROTOR_COUNT", "", 0, 8, 0, c, integer=True, role="frame")
    for i in range(8):
        for k in ("PX", "PY", "PZ"):
            _add(t, f"CA_ROTOR{i}_{k}", "m", -100.0, 100.0, 0.0, c, role="frame")
        for k, d0 in (("AX", 0.0), ("AY", 0.0), ("AZ", -1.0)):
            _add(t, f"CA_ROTOR{i}_{k}", "", -100.0, 100.0, d0, c, role="frame")
        _add(t, f"CA_ROTOR{i}_CT", "N", 0.0, 100.0, 6.5, c, role="frame")
        _add(t, f"CA_ROTOR{i}_KM", "m", -1.0, 1.0, 0.05, c, role="frame")
        _add(t, f"CA_ROTOR{i}_TILT", "", 0, 4, 0, c, integer=True, role="frame")
        _add(t, f"CA_R{i}_SLEW", "s", 0.0, 10.0, 0.0, c, role="not_modelled",
             why="motor slew-rate limit")
    _add(t, "CA_SV_TL_COUNT", "", 0, 4, 0, c, integer=True, role="frame")
    _add(t, "CA_SV_CS_COUNT", "", 0, 8, 0, c, integer=True, role="frame")
    for i in range(4):
        _add(t, f"CA_SV_TL{i}_CT", "", 0, 3, 1, c, integer=True, role="frame")
        _add(t, f"CA_SV_TL{i}_MINA", "deg", -90.0, 90.0, 0.0, c, role="frame")
        _add(t, f"CA_SV_TL{i}_MAXA", "deg", -90.0, 90.0, 90.0, c, role="frame")
        _add(t, f"CA_SV_TL{i}_TD", "deg", 0, 359, 0, c, integer=True, role="frame")
    _add(t, "MAV_TYPE", "", 0, 100, 2, "commander", integer=True, role="frame")
    _add(t, "BAT1_N_CELLS", "", 1, 50, 0, "battery", integer=True, role="info",
         why="battery cell count: copterlab's battery is the airframe's [propulsion.battery]")
    _add(t, "BAT1_CAPACITY", "mAh", -1.0, 100000.0, -1.0, "battery", role="info",
         why="battery capacity: copterlab's battery is the airframe's [propulsion.battery]")
    return t


CATALOG: dict[str, dict[str, ParamSpec]] = {ARDUPILOT: _ardupilot(), PX4: _px4()}


def spec(fmt: str, name: str) -> ParamSpec:
    """The catalogue entry of parameter ``name`` of autopilot ``fmt``."""
    return CATALOG[fmt][name]


def default(fmt: str, name: str) -> float:
    """The firmware default of parameter ``name`` of ``fmt`` (KeyError when it has none)."""
    d = CATALOG[fmt][name].default
    if d is None:
        raise KeyError(name)
    return float(d)
