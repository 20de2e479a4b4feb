"""copterlab's cascade as ArduPilot Copter 4.5 parameters, and back (layer 6).

The mixers modelled (linearised about the hover trim, inside their limits):

* ``AP_MotorsMatrix`` (FRAME_CLASS 1, quad): motor i's thrust command is
  ``comp · (thr + f_r,i·roll + f_p,i·pitch + f_y,i·yaw)``, the factors
  ``f_r = cos(θ+90°)``, ``f_p = cos θ`` (θ the motor's azimuth) and ``f_y`` = +1 for a
  counter-clockwise, −1 for a clockwise motor, each axis scaled to ±0.5
  (``normalise_rpy_factors``); FRAME_TYPE 0 (plus), 1 (X) and 3 (H: X with the spins
  reversed) are matched to the airframe's rotor azimuths and spins.
* ``AP_MotorsTri`` (FRAME_CLASS 7): right ``comp·(thr − roll/2 + pitch/2)``, left
  ``comp·(thr + roll/2 + pitch/2)``, rear ``comp·(thr − pitch/2)/cos p`` and the tail
  pivot ``p = asin(comp · yaw · sin MOT_YAW_SV_ANGLE)``, written to SERVO7 as
  ``TRIM + p/MOT_YAW_SV_ANGLE · (MAX − TRIM)`` (``TRIM − MIN`` below trim; sign flipped
  by SERVO7_REVERSED).
* Thrust → throttle (``Thrust_Linearization``): ``x = (e − 1 + √((1 − e)² + 4e·L·t))
  / (2e·r)``, ESC throttle ``MOT_SPIN_MIN + (MOT_SPIN_MAX − MOT_SPIN_MIN)·x``, with the
  voltage ratio ``r = V_rest/MOT_BAT_VOLT_MAX`` (clamped to the MIN..MAX band; 1 when
  compensation is off), ``L = r(1 − e) + e r²`` and ``comp = 1/L`` (air density
  compensation at sea level: 1). copterlab converts at a full pack.

copterlab's tail servo wiring (the airframe file has no PWM): SERVO7 1000..2000 µs
spans the servo's travel, 1500 µs is the untilted rotor, and PWM above 1500 µs tilts
the rear thrust to the left (−y), which yaws the vehicle clockwise seen from above
(positive NED yaw) — what ArduPilot's tricopter expects with SERVO7_REVERSED = 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from copterlab.airframe.model import Airframe
from copterlab.control.config import CascadeGains
from copterlab.control.params.catalog import ARDUPILOT, default
from copterlab.control.params.convert import (
    ExportResult,
    FrameMismatch,
    ImportReport,
    Reader,
    check_authority,
    check_export_ranges,
    hz_to_tau,
    tau_to_hz,
)
from copterlab.control.params.hover import (
    AXES,
    Authority,
    HoverPoint,
    authority,
    curve_slope,
    curve_value,
    fit_thrust_expo,
)
from copterlab.control.pid import PIDGains
from copterlab.errors import InputError

FRAME_QUAD = 1
FRAME_TRI = 7
FRAME_CLASS_NAMES = {0: "Undefined", 1: "Quad", 2: "Hexa", 3: "Octa", 4: "OctaQuad", 5: "Y6",
                     6: "Heli", 7: "Tri", 8: "SingleCopter", 9: "CoaxCopter", 10: "BiCopter",
                     11: "Heli_Dual", 12: "DodecaHexa", 13: "HeliQuad", 14: "Deca"}
# AP_MotorsMatrix::setup_quad_matrix: (azimuth deg, yaw factor: +1 CCW, -1 CW)
QUAD_FRAMES = {
    1: ("X", ((45, 1), (-135, 1), (-45, -1), (135, -1))),
    0: ("plus", ((90, 1), (-90, 1), (0, -1), (180, -1))),
    3: ("H", ((45, -1), (-135, -1), (-45, 1), (135, 1))),
}
TRI_SERVO_DEG = (5.0, 80.0)  # AP_MOTORS_TRI_SERVO_RANGE_DEG_MIN/MAX
SERVO7_MOTOR7 = 39  # SRV_Channel::k_motor7, the tricopter's yaw servo
_AX = ("RLL", "PIT", "YAW")


@dataclass(frozen=True)
class Settings:
    expo: float = default(ARDUPILOT, "MOT_THST_EXPO")
    spin_min: float = default(ARDUPILOT, "MOT_SPIN_MIN")
    spin_max: float = default(ARDUPILOT, "MOT_SPIN_MAX")
    volt_max: float = 0.0
    volt_min: float = 0.0
    yaw_sv_deg: float = default(ARDUPILOT, "MOT_YAW_SV_ANGLE")
    servo_min: float = 1000.0
    servo_max: float = 2000.0
    servo_trim: float = 1500.0
    servo_reversed: bool = False


def _azimuth_deg(p) -> float:
    return math.degrees(math.atan2(p[1], p[0]))


def quad_motor_numbers(airframe: Airframe, frame_type: int) -> list[int]:
    """ArduPilot's motor number (1-4, its output) of each of the airframe's rotors for
    ``frame_type``, matched by azimuth (within 15°) and spin; FrameMismatch when they do
    not fit."""
    name, motors = QUAD_FRAMES[frame_type]
    if airframe.n_rotors != 4 or airframe.n_servos:
        raise FrameMismatch(f"FRAME_CLASS 1 (Quad) but {airframe.name} has "
                            f"{airframe.n_rotors} rotors and {airframe.n_servos} servos")
    out: list[int] = []
    for i, r in enumerate(airframe.rotors):
        az = _azimuth_deg(r.position_m)
        dist = [abs((az - a + 180.0) % 360.0 - 180.0) for a, _ in motors]
        j = int(np.argmin(dist))
        if dist[j] > 15.0 or j + 1 in out:
            raise FrameMismatch(f"FRAME_TYPE {frame_type} ({name}): {airframe.name}'s rotor "
                                f"{i + 1} at azimuth {az:.0f}° has no ArduPilot motor there")
        if motors[j][1] != -r.spin:
            raise FrameMismatch(f"FRAME_TYPE {frame_type} ({name}): {airframe.name}'s rotor "
                                f"{i + 1} (azimuth {az:.0f}°) spins "
                                f"{'CW' if r.spin > 0 else 'CCW'}, ArduPilot's motor there "
                                f"{'CCW' if motors[j][1] > 0 else 'CW'}")
        out.append(j + 1)
    return out


def quad_factors(airframe: Airframe, frame_type: int) -> np.ndarray:
    """(n_rotors × 3) roll, pitch, yaw factors of ``frame_type`` matched to the airframe's
    rotors by azimuth and spin; FrameMismatch when they do not fit."""
    _, motors = QUAD_FRAMES[frame_type]
    numbers = quad_motor_numbers(airframe, frame_type)
    raw = np.array([[math.cos(math.radians(a + 90)), math.cos(math.radians(a)), y]
                    for a, y in motors])
    raw = 0.5 * raw / np.max(np.abs(raw), axis=0)
    return np.array([raw[m - 1] for m in numbers])


@dataclass(frozen=True)
class TriRoles:
    right: int
    left: int
    rear: int
    servo: int
    side: float  # +1 when a positive servo angle tilts the thrust to +y


def tri_roles(airframe: Airframe) -> TriRoles:
    """Which rotor is right, left and rear (on the tail servo); FrameMismatch otherwise."""
    what = (f"FRAME_CLASS 7 (Tri) needs three rotors, the rear one on a servo tilting it "
            f"about the body x axis; {airframe.name} has")
    if airframe.n_rotors != 3 or airframe.n_servos != 1:
        raise FrameMismatch(f"{what} {airframe.n_rotors} rotors and {airframe.n_servos} "
                            "servos")
    s = airframe.servos[0]
    rear = s.rotor - 1
    e = np.asarray(s.tilt_axis, dtype=float)
    e = e / np.linalg.norm(e)
    if abs(e[0]) < 0.99:
        raise FrameMismatch(f"{what} a servo tilting about {tuple(np.round(e, 3))}")
    front = [i for i in range(3) if i != rear]
    ys = [airframe.rotors[i].position_m[1] for i in front]
    xs = [airframe.rotors[i].position_m[0] for i in front]
    xr = airframe.rotors[rear].position_m[0]
    if not (min(xs) > xr and ys[0] * ys[1] < 0):
        raise FrameMismatch(f"{what} no right and left rotor ahead of the servo rotor")
    right, left = (front[0], front[1]) if ys[0] > 0 else (front[1], front[0])
    # thrust direction at a positive angle: e × n0 (n0 the rotor axis, up)
    n0 = np.asarray(airframe.rotors[rear].axis, dtype=float)
    side = float(np.sign(np.cross(e, n0 / np.linalg.norm(n0))[1]))
    return TriRoles(right, left, rear, 0, side)


def _volt_ratio(st: Settings, hp: HoverPoint) -> float:
    if hp.full_voltage_v is None or st.volt_max <= 0 or st.volt_min >= st.volt_max:
        return 1.0
    vmin = max(st.volt_min, 0.6 * st.volt_max)
    return min(max(hp.full_voltage_v, vmin), st.volt_max) / st.volt_max


@dataclass(frozen=True)
class Linearisation:
    authority: Authority
    thrust_cmd: np.ndarray  # per-motor normalised thrust at hover
    hover_throttle: float  # the collective command that hovers (MOT_THST_HOVER)
    pivot_rad: float | None


def linearise(airframe: Airframe, hp: HoverPoint, st: Settings, frame_type: int | None
              ) -> Linearisation:
    """The ArduPilot mixer and thrust curve with settings ``st`` about the hover trim."""
    e = max(-1.0, min(1.0, st.expo))
    r = _volt_ratio(st, hp)
    lift = r * (1.0 - e) + e * r * r
    comp = 1.0 / lift
    span = st.spin_max - st.spin_min
    nr = airframe.n_rotors
    x = (hp.throttle - st.spin_min) / span
    if np.any(x <= 0.0) or np.any(x > 1.0):
        raise InputError(f"MOT_SPIN_MIN..MOT_SPIN_MAX = {st.spin_min:g}..{st.spin_max:g} does "
                         f"not contain {airframe.name}'s hover throttles "
                         f"{np.round(hp.throttle, 3).tolist()}")
    t = np.array([curve_value(e, xi * r) for xi in x]) / lift
    # N of rotor thrust per unit of normalised thrust command
    g = hp.dthrust_dthrottle * span * lift / (r * np.array([curve_slope(e, xi * r) for xi in x]))
    dT = np.zeros((nr, 4))
    da = np.zeros((airframe.n_servos, 4))
    pivot = None
    if airframe.n_servos:
        roles = tri_roles(airframe)
        sv = airframe.servos[roles.servo]
        travel = 0.5 * (sv.angle_max_rad - sv.angle_min_rad)
        mid = 0.5 * (sv.angle_max_rad + sv.angle_min_rad)
        smax = math.radians(min(max(st.yaw_sv_deg, TRI_SERVO_DEG[0]), TRI_SERVO_DEG[1]))
        sgn = -1.0 if st.servo_reversed else 1.0
        # physical angle per µs (PWM above 1500 tilts the thrust to −y) and the µs offset
        # from trim that holds the hover angle
        rad_per_us = -roles.side * travel / 500.0
        d_us = 1500.0 + (hp.servo_rad[roles.servo] - mid) / rad_per_us - st.servo_trim
        side_us = (st.servo_max - st.servo_trim) if sgn * d_us >= 0 else \
            (st.servo_trim - st.servo_min)
        if side_us <= 0:
            raise InputError("SERVO7_MIN < SERVO7_TRIM < SERVO7_MAX is required")
        pivot = sgn * d_us / side_us * smax
        if abs(pivot) >= smax:
            raise InputError(f"the tail servo cannot reach {airframe.name}'s hover tilt "
                             f"{math.degrees(hp.servo_rad[0]):.2f}° within MOT_YAW_SV_ANGLE "
                             f"{math.degrees(smax):.0f}° and SERVO7_MIN..MAX")
        dangle_dpivot = rad_per_us * sgn * side_us / smax
        dpivot_dyaw = comp * math.sin(smax) / math.cos(pivot)
        c = math.cos(pivot)
        t_rear = t[roles.rear]
        dT[roles.right] = g[roles.right] * comp * np.array([1.0, -0.5, 0.5, 0.0])
        dT[roles.left] = g[roles.left] * comp * np.array([1.0, 0.5, 0.5, 0.0])
        dT[roles.rear] = g[roles.rear] * np.array(
            [comp / c, 0.0, -0.5 * comp / c, t_rear * math.tan(pivot) * dpivot_dyaw])
        da[roles.servo, 3] = dangle_dpivot * dpivot_dyaw
        hover = float(np.mean([t[roles.right], t[roles.left], t_rear * c]))
    else:
        f = quad_factors(airframe, frame_type)
        for i in range(nr):
            dT[i] = g[i] * comp * np.array([1.0, *f[i]])
        hover = float(np.mean(t))
    return Linearisation(authority(hp, dT, da), t, hover, pivot)


def ardupilot_frame(airframe: Airframe) -> tuple[int, int]:
    """(FRAME_CLASS, FRAME_TYPE) of ``airframe``; FrameMismatch when none fits."""
    return _frame_of(airframe)


def _frame_of(airframe: Airframe) -> tuple[int, int]:
    if airframe.n_servos:
        tri_roles(airframe)
        return FRAME_TRI, 0
    errors = []
    for ft in QUAD_FRAMES:
        try:
            quad_factors(airframe, ft)
            return FRAME_QUAD, ft
        except FrameMismatch as exc:
            errors.append(str(exc))
    raise FrameMismatch(f"no ArduPilot frame fits {airframe.name} (copterlab converts "
                        f"FRAME_CLASS 1 quads of FRAME_TYPE 0, 1, 3 and FRAME_CLASS 7 "
                        f"tricopters): {errors[0]}")


def export_ardupilot(airframe: Airframe, gains: CascadeGains, hp: HoverPoint) -> ExportResult:
    """ArduPilot parameters for ``gains`` on ``airframe`` (see the module docstring)."""
    fclass, ftype = _frame_of(airframe)
    prop = airframe.propulsion
    st = Settings(expo=round(fit_thrust_expo(hp, Settings.spin_min, Settings.spin_max,
                                             -1.0, 1.0), 3))
    if prop is not None:
        st = replace(st, volt_max=4.2 * prop.battery.cells, volt_min=3.3 * prop.battery.cells)
    if airframe.n_servos:
        sv = airframe.servos[0]
        st = replace(st, yaw_sv_deg=round(math.degrees(0.5 * (sv.angle_max_rad -
                                                              sv.angle_min_rad)), 3))
    lin = linearise(airframe, hp, st, ftype)
    a = lin.authority.per_unit
    check_authority(a, airframe)
    res = ExportResult(ARDUPILOT, airframe.name, {}, {}, authority=lin.authority.to_dict())
    put = res.put

    put("FRAME_CLASS", fclass, f"{airframe.name}: {FRAME_CLASS_NAMES[fclass]}")
    put("FRAME_TYPE", ftype, "tricopter: 0 (not read)" if fclass == FRAME_TRI
        else f"{QUAD_FRAMES[ftype][0]} layout of {airframe.name}")
    for k, (ax, g) in enumerate(zip(_AX, gains.rate, strict=True)):
        name = AXES[k]
        put(f"ATC_RAT_{ax}_P", g.kp / a[k], f"rate.{name}.kp / {a[k]:.5g} rad/s² per unit")
        put(f"ATC_RAT_{ax}_I", g.ki / a[k], f"rate.{name}.ki / {a[k]:.5g}")
        put(f"ATC_RAT_{ax}_D", g.kd / a[k], f"rate.{name}.kd / {a[k]:.5g}")
        put(f"ATC_RAT_{ax}_FLTD", tau_to_hz(g.derivative_filter_s) if g.kd > 0 else 0.0,
            f"rate.{name}.derivative_filter_s (0: no filter)")
        put(f"ATC_RAT_{ax}_FLTT", 0.0, "copterlab has no target filter (0 disables)")
        put(f"ATC_RAT_{ax}_FLTE", 0.0, "copterlab has no error filter (0 disables)")
        put(f"ATC_RAT_{ax}_IMAX", 1.0, "copterlab has no integrator clamp (the maximum)")
    for k, ax in enumerate(_AX):
        put(f"ATC_ANG_{ax}_P", gains.att_kp[k], f"attitude.kp[{k}]")
    for k, ax in enumerate("RPY"):
        put(f"ATC_RATE_{ax}_MAX", math.degrees(gains.rate_max_rad_s[k]),
            f"rate.rate_max_rad_s[{k}] in deg/s")
    for ax in "RPY":
        put(f"ATC_ACCEL_{ax}_MAX", 0.0, "0: pure P angle controller, as copterlab's")
    put("ATC_RATE_FF_ENAB", 0, "copterlab has no input shaping")
    put("ANGLE_MAX", 100.0 * math.degrees(gains.tilt_max_rad), "attitude.tilt_max_deg in cdeg")
    put("PSC_POSXY_P", gains.pos_kp[0], "position.kp[0] (north; east is the same in ArduPilot)")
    put("PSC_POSZ_P", gains.pos_kp[2], "position.kp[2]")
    for key, g, d in (("XY", gains.vel[0], "horizontal"), ("Z", gains.vel[2], "vertical")):
        put(f"PSC_VEL{key}_P", g.kp, f"velocity.{d}.kp (cm/s² per cm/s = 1/s)")
        put(f"PSC_VEL{key}_I", g.ki, f"velocity.{d}.ki")
        put(f"PSC_VEL{key}_D", g.kd, f"velocity.{d}.kd")
        put(f"PSC_VEL{key}_FLTD", tau_to_hz(g.derivative_filter_s) if g.kd > 0 else 0.0,
            f"velocity.{d}.derivative_filter_s (0: no filter)")
        put(f"PSC_VEL{key}_FLTE", 0.0, "copterlab has no error filter (0 disables)")
    put("PSC_VELXY_IMAX", min(4500.0, 100.0 * gains.vel[0].out_max),
        "velocity.horizontal.out_limit in cm/s² (ArduPilot clamps the integrator)")
    put("PSC_ACCZ_P", lin.hover_throttle, "no copterlab counterpart: MOT_THST_HOVER (wiki rule)")
    put("PSC_ACCZ_I", 2.0 * lin.hover_throttle,
        "no copterlab counterpart: 2 × MOT_THST_HOVER (wiki rule)")
    put("WPNAV_SPEED", 100.0 * gains.vel_max_xy_m_s, "position.vel_max_xy_m_s in cm/s")
    put("WPNAV_SPEED_UP", 100.0 * gains.vel_max_z_m_s, "position.vel_max_z_m_s in cm/s")
    put("WPNAV_SPEED_DN", 100.0 * gains.vel_max_z_m_s, "position.vel_max_z_m_s in cm/s")
    put("MOT_THST_EXPO", st.expo, f"fit of {airframe.name}'s steady thrust curve")
    put("MOT_SPIN_ARM", default(ARDUPILOT, "MOT_SPIN_ARM"), "ArduPilot default")
    put("MOT_SPIN_MIN", st.spin_min, "ArduPilot default")
    put("MOT_SPIN_MAX", st.spin_max, "ArduPilot default")
    put("MOT_THST_HOVER", lin.hover_throttle, "hover trim through the thrust curve")
    # off in the export whatever copterlab's own estimator (hover_thrust.enabled) does: the
    # SITL comparisons (docs/sitl.md) start ArduPilot from the trim's MOT_THST_HOVER
    put("MOT_HOVER_LEARN", 0, "ArduPilot's learning off: it starts from MOT_THST_HOVER")
    if prop is not None:
        cells = prop.battery.cells
        put("MOT_BAT_VOLT_MAX", st.volt_max, f"4.2 V × {cells} cells")
        put("MOT_BAT_VOLT_MIN", st.volt_min, f"3.3 V × {cells} cells")
        put("BATT_CAPACITY", prop.battery.capacity_mah, "propulsion.battery.capacity_mah")
        put("BATT_LOW_VOLT", prop.low_battery_cell_v * cells,
            f"propulsion.low_battery_cell_v × {cells}")
        put("BATT_LOW_MAH", prop.reserve_fraction * prop.battery.capacity_mah,
            "propulsion.reserve_fraction × capacity")
    if fclass == FRAME_TRI:
        put("MOT_YAW_SV_ANGLE", st.yaw_sv_deg, "half the tail servo's travel")
        put("SERVO7_FUNCTION", SERVO7_MOTOR7, "Motor7: the tricopter's yaw servo")
        put("SERVO7_MIN", st.servo_min, "copterlab's servo wiring: 1000 µs at one end")
        put("SERVO7_MAX", st.servo_max, "2000 µs at the other")
        put("SERVO7_TRIM", st.servo_trim, "1500 µs untilted")
        put("SERVO7_REVERSED", 0, "PWM above trim tilts the thrust left (positive yaw)")
    res.notes += _export_notes(gains)
    check_export_ranges(res)
    return res


def _export_notes(gains: CascadeGains) -> list[str]:
    notes = ["ArduPilot's PIDs differentiate the error, copterlab's the measurement "
             "(setpoint_weight_d = 0): the rate loops' margins are the same, the attitude "
             "loops' are not (docs/params.md)",
             "PSC_ACCZ_P/I: ArduPilot closes a vertical acceleration loop copterlab does not "
             "have; set by the wiki's rule (P = MOT_THST_HOVER, I = 2 P), not from copterlab",
             "SERVO7_* and FRAME_TYPE describe copterlab's wiring; check them on the vehicle"]
    if gains.vel[0].kp != gains.vel[1].kp or gains.pos_kp[0] != gains.pos_kp[1]:
        notes.append("north and east gains differ; ArduPilot has one horizontal set "
                     "(north's written)")
    notes.append("copterlab limits climb and descent alike; WPNAV_SPEED_UP and _DN get the "
                 "same value")
    return notes


def _frame_check(airframe: Airframe, rd: Reader, report: ImportReport) -> int | None:
    """The FRAME_TYPE to mix with (None for the tricopter); FrameMismatch on a mismatch."""
    fclass = int(rd.values.get("FRAME_CLASS", -1))
    want = FRAME_TRI if airframe.n_servos else FRAME_QUAD
    rd.used.update(("FRAME_CLASS", "FRAME_TYPE", "SERVO7_FUNCTION"))
    if fclass == -1:
        report.notes.append(f"FRAME_CLASS is not in the file: {airframe.name}'s frame "
                            f"({FRAME_CLASS_NAMES[want]}) is assumed")
        fclass = want
    if fclass != want or airframe.n_rotors not in (3, 4):
        raise FrameMismatch(f"FRAME_CLASS = {fclass} ({FRAME_CLASS_NAMES.get(fclass, '?')}) "
                            f"but {airframe.name} has {airframe.n_rotors} rotors and "
                            f"{airframe.n_servos} servos (FRAME_CLASS {want}, "
                            f"{FRAME_CLASS_NAMES[want]})")
    if fclass == FRAME_TRI:
        tri_roles(airframe)
        if rd.has("SERVO7_FUNCTION") and int(rd.values["SERVO7_FUNCTION"]) != SERVO7_MOTOR7:
            report.notes.append(f"SERVO7_FUNCTION = {rd.values['SERVO7_FUNCTION']:g}, not 39 "
                                "(Motor7): the yaw servo is taken as SERVO7 anyway")
        report.frame = {"FRAME_CLASS": 7, "name": "Tri"}
        return None
    ftype = int(rd.values.get("FRAME_TYPE", default(ARDUPILOT, "FRAME_TYPE")))
    if ftype not in QUAD_FRAMES:
        raise FrameMismatch(f"FRAME_TYPE = {ftype}: copterlab converts quads of FRAME_TYPE 0 "
                            "(plus), 1 (X) and 3 (H)")
    quad_factors(airframe, ftype)
    report.frame = {"FRAME_CLASS": 1, "FRAME_TYPE": ftype, "name": QUAD_FRAMES[ftype][0]}
    return ftype


def import_ardupilot(airframe: Airframe, values: dict[str, float], where: dict[str, str],
                     base: CascadeGains, hp: HoverPoint, *, strict_ranges: bool = False
                     ) -> tuple[CascadeGains, ImportReport]:
    """copterlab gains from ArduPilot parameters (missing ones: firmware defaults)."""
    report = ImportReport(ARDUPILOT)
    rd = Reader(ARDUPILOT, values, report, where, strict_ranges)
    ftype = _frame_check(airframe, rd, report)
    st = Settings(expo=rd.get("MOT_THST_EXPO"), spin_min=rd.get("MOT_SPIN_MIN"),
                  spin_max=rd.get("MOT_SPIN_MAX"), volt_max=rd.get("MOT_BAT_VOLT_MAX"),
                  volt_min=rd.get("MOT_BAT_VOLT_MIN"))
    if airframe.n_servos:
        st = replace(st, yaw_sv_deg=rd.get("MOT_YAW_SV_ANGLE"),
                     servo_min=rd.get("SERVO7_MIN"), servo_max=rd.get("SERVO7_MAX"),
                     servo_trim=rd.get("SERVO7_TRIM"),
                     servo_reversed=bool(rd.get("SERVO7_REVERSED")))
    lin = linearise(airframe, hp, st, ftype)
    a = lin.authority.per_unit
    if airframe.n_servos and a[2] <= 0:
        raise FrameMismatch("SERVO7_REVERSED = 1 turns copterlab's tail servo the wrong way "
                            "(PWM above trim tilts its thrust left, a positive yaw): the yaw "
                            "loop would have the wrong sign")
    check_authority(a, airframe)
    report.authority = lin.authority.to_dict()
    rate = []
    for k, ax in enumerate(_AX):
        name = AXES[k]
        raw = {c: rd.get(f"ATC_RAT_{ax}_{c}") for c in ("P", "I", "D", "FLTD")}
        kp, ki, kd = (raw[c] * a[k] for c in "PID")
        tf = hz_to_tau(raw["FLTD"])
        for c, val in (("P", kp), ("I", ki), ("D", kd), ("FLTD", tf)):
            to = f"rate.{name}." + ("derivative_filter_s" if c == "FLTD" else f"k{c.lower()}")
            report.mapped.append({"param": f"ATC_RAT_{ax}_{c}", "value": raw[c], "to": to,
                                  "copterlab": val})
        old = base.rate[k]
        rate.append(PIDGains(kp=kp, ki=ki, kd=kd, setpoint_weight_d=1.0, derivative_filter_s=tf,
                             out_min=old.out_min, out_max=old.out_max,
                             anti_windup=old.anti_windup, backcalc_gain=old.backcalc_gain))
    att = []
    for k, ax in enumerate(_AX):
        kp = rd.get(f"ATC_ANG_{ax}_P")
        rd.mapped(f"ATC_ANG_{ax}_P", f"attitude.kp[{k}]", kp)
        att.append(kp)
    rmax = []
    for k, ax in enumerate("RPY"):
        dps = rd.get(f"ATC_RATE_{ax}_MAX")
        if dps <= 0:
            dps = 1080.0
            report.notes.append(f"ATC_RATE_{ax}_MAX = 0 (no limit): rate.rate_max_rad_s[{k}] "
                                "set to 1080 deg/s, the top of its range")
        rmax.append(math.radians(dps))
        report.mapped.append({"param": f"ATC_RATE_{ax}_MAX", "value": rd.values.get(
            f"ATC_RATE_{ax}_MAX", 0.0), "to": f"rate.rate_max_rad_s[{k}]",
            "copterlab": rmax[-1]})
    psc_angle = rd.get("PSC_ANGLE_MAX")
    tilt_deg = psc_angle if psc_angle > 0 else rd.get("ANGLE_MAX") / 100.0
    report.mapped.append({"param": "PSC_ANGLE_MAX" if psc_angle > 0 else "ANGLE_MAX",
                          "value": psc_angle if psc_angle > 0 else tilt_deg * 100.0,
                          "to": "attitude.tilt_max_deg", "copterlab": tilt_deg})
    if not 0 < tilt_deg < 90:
        raise InputError(f"ANGLE_MAX: a tilt limit of {tilt_deg:g}° is not in (0, 90)")
    kxy = rd.get("PSC_POSXY_P")
    kz = rd.get("PSC_POSZ_P")
    rd.mapped("PSC_POSXY_P", "position.kp[0:2]", kxy)
    rd.mapped("PSC_POSZ_P", "position.kp[2]", kz)
    vel = []
    for key, k, d in (("XY", 0, "horizontal"), ("Z", 2, "vertical")):
        old = base.vel[k]
        g = PIDGains(kp=rd.get(f"PSC_VEL{key}_P"), ki=rd.get(f"PSC_VEL{key}_I"),
                     kd=rd.get(f"PSC_VEL{key}_D"), setpoint_weight_d=1.0,
                     derivative_filter_s=hz_to_tau(rd.get(f"PSC_VEL{key}_FLTD")),
                     out_min=old.out_min, out_max=old.out_max, anti_windup=old.anti_windup,
                     backcalc_gain=old.backcalc_gain)
        for c in ("P", "I", "D"):
            report.mapped.append({"param": f"PSC_VEL{key}_{c}",
                                  "value": getattr(g, f"k{c.lower()}"),
                                  "to": f"velocity.{d}.k{c.lower()}",
                                  "copterlab": getattr(g, f"k{c.lower()}")})
        vel.append(g)
    vxy = rd.get("WPNAV_SPEED") / 100.0
    vz = min(rd.get("WPNAV_SPEED_UP"), rd.get("WPNAV_SPEED_DN")) / 100.0
    report.mapped.append({"param": "WPNAV_SPEED", "value": vxy * 100.0,
                          "to": "position.vel_max_xy_m_s", "copterlab": vxy})
    report.mapped.append({"param": "WPNAV_SPEED_UP/_DN (the smaller)", "value": vz * 100.0,
                          "to": "position.vel_max_z_m_s", "copterlab": vz})
    thst = rd.get("MOT_THST_HOVER")
    if abs(thst - lin.hover_throttle) > 0.05 * lin.hover_throttle:
        report.notes.append(f"MOT_THST_HOVER = {thst:g}, but {airframe.name} hovers at "
                            f"{lin.hover_throttle:.3f} with these MOT_THST_EXPO and MOT_SPIN "
                            "settings (copterlab's controller uses its own mass; ArduPilot's "
                            "vertical loop would integrate the difference)")
    rd.finish()
    newer = [k for k in report.unknown if k.startswith(("PSC_NE_", "PSC_D_"))]
    if newer:
        report.notes.append(f"{', '.join(newer)}: position-controller names of ArduPilot "
                            "after 4.5 (copterlab reads 4.5's PSC_VELXY_*, PSC_POSZ_P, "
                            "PSC_ACCZ_*); not used")
    gains = replace(base, pos_kp=(kxy, kxy, kz), vel=(vel[0], vel[0], vel[1]),
                    att_kp=tuple(att), rate=tuple(rate), rate_max_rad_s=tuple(rmax),
                    vel_max_xy_m_s=vxy, vel_max_z_m_s=vz, tilt_max_rad=math.radians(tilt_deg))
    return gains, report
