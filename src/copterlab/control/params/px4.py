"""copterlab's cascade as PX4 v1.15 parameters, and back (layer 6).

PX4's rate controller outputs a normalised torque; the control allocator turns it
into actuator setpoints with the normalised pseudo-inverse of the effectiveness
matrix built from the ``CA_*`` geometry (``ControlAllocationPseudoInverse``):

* effectiveness, per rotor: moment ``CT·(p × a) − CT·KM·a``, force ``CT·a``; with a
  yaw tilt servo (``CA_AIRFRAME`` 8, "Multirotor with Tilt") the rotors' yaw row is
  zero and each tilt servo's column is a unit yaw torque whose sign comes from the
  rotor position and ``CA_SV_TLn_TD`` (``ActuatorEffectivenessTilts``);
* ``mix = pinv(B)``; roll and pitch columns divided by
  ``√(max(|mix₀|², |mix₁|²) / (n/2))``, yaw by its largest entry (when positive),
  thrust by the mean norm of the rows' thrust part; entries below 1e-3 set to 0;
* a motor's setpoint is a relative thrust ``u``; PX4 sends the signal ``x`` with
  ``u = THR_MDL_FAC·x² + (1 − THR_MDL_FAC)·x`` (``motor_params.c``), taken as the ESC
  throttle; a tilt servo's −1..1 spans ``CA_SV_TLn_MINA..MAXA``.

The rate loop: ``torque = K·(P·e + I·∫e − D·ω̇_filtered) + FF·ω_sp`` per axis
(``rate_control.cpp``), the derivative of the *measured* rate through a second-order
Butterworth at ``IMU_DGYRO_CUTOFF``; copterlab's first-order derivative filter gets
the same low-frequency delay, ``T_f = √2 / (2π f_c)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from copterlab.airframe.model import Airframe
from copterlab.control.config import CascadeGains
from copterlab.control.params.catalog import PX4, default, spec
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

AIRFRAME_MULTIROTOR = 0
AIRFRAME_MC_TILT = 8
MAV_QUADROTOR = 2
MAV_TRICOPTER = 15
BUTTERWORTH2 = math.sqrt(2.0)  # low-frequency delay of a 2nd-order Butterworth × ω_c
_RATE = ("ROLL", "PITCH", "YAW")


@dataclass(frozen=True)
class Rotor:
    position: tuple[float, float, float]
    axis: tuple[float, float, float]
    ct: float
    km: float
    tilt: int  # 0 none, n for tilt n-1


@dataclass(frozen=True)
class Tilt:
    control: int  # 0 none, 1 yaw, 2 pitch, 3 yaw and pitch
    min_deg: float
    max_deg: float
    direction_deg: float


@dataclass(frozen=True)
class Settings:
    airframe: int
    rotors: tuple[Rotor, ...]
    tilts: tuple[Tilt, ...]
    thr_mdl_fac: float = 0.0


def settings_of(airframe: Airframe, hp: HoverPoint, thr_mdl_fac: float) -> Settings:
    """The CA_* geometry copterlab writes for ``airframe``."""
    rotors = []
    servo_of = {s.rotor - 1: j for j, s in enumerate(airframe.servos)}
    for i, r in enumerate(airframe.rotors):
        ct = float(hp.steady_thrust(i, np.array([1.0]))[0])
        km = -r.spin * r.torque_coeff / r.thrust_coeff  # + for a CCW rotor
        rotors.append(Rotor(tuple(r.position_m), tuple(r.axis), ct, km,
                            servo_of.get(i, -1) + 1))
    tilts = []
    for j, s in enumerate(airframe.servos):
        e = np.asarray(s.tilt_axis, float) / np.linalg.norm(s.tilt_axis)
        r = airframe.rotors[s.rotor - 1]
        side = np.cross(e, np.asarray(r.axis, float) / np.linalg.norm(r.axis))
        if abs(side[1]) < 0.99:
            raise FrameMismatch(f"PX4 yaw tilt: {airframe.name}'s servo {j + 1} does not tilt "
                                "its rotor sideways")
        tilts.append(Tilt(1, math.degrees(s.angle_min_rad), math.degrees(s.angle_max_rad),
                          90.0 if side[1] > 0 else 270.0))
    kind = AIRFRAME_MC_TILT if tilts else AIRFRAME_MULTIROTOR
    return Settings(kind, tuple(rotors), tuple(tilts), thr_mdl_fac)


def normalised_mix(st: Settings) -> tuple[np.ndarray, np.ndarray]:
    """(normalised mix (n_actuators × 6), per-tilt yaw torque sign) as PX4 builds them."""
    nr, nt = len(st.rotors), len(st.tilts)
    yaw_tilt = any(t.control in (1, 3) for t in st.tilts)
    B = np.zeros((6, nr + nt))
    for i, r in enumerate(st.rotors):
        a = np.array((0.0, 0.0, -1.0) if st.airframe == AIRFRAME_MC_TILT else r.axis)
        a = a / np.linalg.norm(a)
        p = np.asarray(r.position, dtype=float)
        B[:3, i] = r.ct * np.cross(p, a) - r.ct * r.km * a
        B[3:, i] = r.ct * a
        if yaw_tilt:
            B[2, i] = 0.0
    signs = np.zeros(nt)
    for r in st.rotors:
        j = r.tilt - 1
        if j < 0 or j >= nt:
            continue
        t = st.tilts[j]
        if t.control in (1, 3):
            td = math.radians(t.direction_deg)
            y_rot = -math.sin(td) * r.position[0] + math.cos(td) * r.position[1]
            if y_rot < -0.01:
                signs[j] = 1.0
            elif y_rot > 0.01:
                signs[j] = -1.0
            B[2, nr + j] = signs[j]
        if t.control in (2, 3):
            forwards = t.direction_deg < 90 or t.direction_deg > 270
            B[1, nr + j] = -1.0 if forwards else 1.0
    mix = np.linalg.pinv(B)
    n = nr + nt
    scale = np.ones(6)
    scale[0] = scale[1] = math.sqrt(max(np.sum(mix[:, 0] ** 2), np.sum(mix[:, 1] ** 2))
                                    / (n / 2.0))
    scale[2] = np.max(mix[:, 2])
    norms = np.linalg.norm(mix[:, 3:], axis=1)
    nz = norms > np.finfo(np.float32).eps
    scale[3:] = np.mean(norms[nz]) if nz.any() else 1.0
    out = mix.copy()
    if scale[0] > np.finfo(np.float32).eps:
        out[:, :2] /= scale[:2]
    if scale[2] > np.finfo(np.float32).eps:
        out[:, 2] /= scale[2]
    if scale[3] > np.finfo(np.float32).eps:
        out[:, 3:] /= scale[3:]
    out[np.abs(out) < 1e-3] = 0.0
    return out, signs


@dataclass(frozen=True)
class Linearisation:
    authority: Authority
    hover_thrust: float  # MPC_THR_HOVER


def linearise(airframe: Airframe, hp: HoverPoint, st: Settings) -> Linearisation:
    """PX4's mixer and thrust model linearised at copterlab's hover point ``hp``: thrust
    and torques per unit of PX4's normalised commands."""
    f = st.thr_mdl_fac if 0.0 < st.thr_mdl_fac <= 1.0 else 0.0
    mix, _ = normalised_mix(st)
    nr = airframe.n_rotors
    u = np.array([curve_value(f, x) for x in hp.throttle])
    g = hp.dthrust_dthrottle / np.array([curve_slope(f, x) for x in hp.throttle])
    cols = (5, 0, 1, 2)  # [collective up = −Fz, roll, pitch, yaw]
    sign = (-1.0, 1.0, 1.0, 1.0)
    dT = np.column_stack([s * g * mix[:nr, c] for c, s in zip(cols, sign, strict=True)])
    da = np.zeros((airframe.n_servos, 4))
    servo_of = {s.rotor - 1: j for j, s in enumerate(airframe.servos)}
    for i, r in enumerate(st.rotors):
        j = r.tilt - 1
        if j < 0 or i not in servo_of:
            continue
        t = st.tilts[j]
        sv = airframe.servos[servo_of[i]]
        e = np.asarray(sv.tilt_axis, float) / np.linalg.norm(sv.tilt_axis)
        ra = np.asarray(airframe.rotors[i].axis, float)
        side = float(np.sign(np.cross(e, ra / np.linalg.norm(ra))[1]))
        towards = 1.0 if abs(t.direction_deg - 90.0) < 1.0 else -1.0  # +y or −y
        dalpha_ds = math.radians(t.max_deg - t.min_deg) / 2.0 * towards * side
        for k, (c, s) in enumerate(zip(cols, sign, strict=True)):
            da[servo_of[i], k] = s * mix[nr + j, c] * dalpha_ds
    m = -mix[:nr, 5]
    hover = float(np.dot(u, m) / np.dot(m, m))
    return Linearisation(authority(hp, dT, da), hover)


def _rate_k(kp: float, kd: float, p_hi: float, d_hi: float) -> float:
    """MC_*RATE_K that brings P and D inside their documented maxima (1 when they are)."""
    k = max(1.0, kp / p_hi, kd / d_hi if math.isfinite(d_hi) else 0.0)
    return min(5.0, math.ceil(k * 1000.0) / 1000.0)


def export_px4(airframe: Airframe, gains: CascadeGains, hp: HoverPoint) -> ExportResult:
    """PX4 parameters for ``gains`` on ``airframe`` (see the module docstring)."""
    if airframe.n_rotors not in (3, 4) or (airframe.n_rotors == 3) != bool(airframe.n_servos):
        raise FrameMismatch(f"no PX4 frame: copterlab converts quadcopters and tricopters, "
                            f"{airframe.name} has {airframe.n_rotors} rotors and "
                            f"{airframe.n_servos} servos")
    f = round(fit_thrust_expo(hp, 0.0, 1.0, 0.0, 1.0), 3)
    st = settings_of(airframe, hp, f)
    lin = linearise(airframe, hp, st)
    a = lin.authority.per_unit
    check_authority(a, airframe)
    res = ExportResult(PX4, airframe.name, {}, {}, authority=lin.authority.to_dict())
    put = res.put

    tri = st.airframe == AIRFRAME_MC_TILT
    put("MAV_TYPE", MAV_TRICOPTER if tri else MAV_QUADROTOR,
        "tricopter (15)" if tri else "quadrotor (2)")
    put("CA_AIRFRAME", st.airframe, "Multirotor with Tilt (8)" if tri else "Multirotor (0)")
    put("CA_ROTOR_COUNT", len(st.rotors), "rotors")
    for i, r in enumerate(st.rotors):
        for k, c in enumerate("XYZ"):
            put(f"CA_ROTOR{i}_P{c}", r.position[k], f"rotors[{i}].position_m[{k}] (about the CoM)")
        for k, c in enumerate("XYZ"):
            put(f"CA_ROTOR{i}_A{c}", r.axis[k], f"rotors[{i}] thrust axis")
        put(f"CA_ROTOR{i}_CT", r.ct, f"rotor {i + 1}'s steady thrust at full throttle, N")
        put(f"CA_ROTOR{i}_KM", r.km, f"torque/thrust b/k of rotor {i + 1} (+ CCW)")
        if tri:
            put(f"CA_ROTOR{i}_TILT", r.tilt, "tilt servo of the rotor (0 none)")
    if tri:
        put("CA_SV_TL_COUNT", len(st.tilts), "tail servo")
        for j, t in enumerate(st.tilts):
            put(f"CA_SV_TL{j}_CT", t.control, "yaw (1)")
            put(f"CA_SV_TL{j}_MINA", t.min_deg, f"servos[{j}].angle_min_rad in deg")
            put(f"CA_SV_TL{j}_MAXA", t.max_deg, f"servos[{j}].angle_max_rad in deg")
            put(f"CA_SV_TL{j}_TD", t.direction_deg, "tilt direction: towards +y (90) or −y (270)")
    put("THR_MDL_FAC", f, f"fit of {airframe.name}'s steady thrust curve")
    for k, (ax, g) in enumerate(zip(_RATE, gains.rate, strict=True)):
        s_p = spec(PX4, f"MC_{ax}RATE_P")
        s_d = spec(PX4, f"MC_{ax}RATE_D")
        kk = _rate_k(g.kp / a[k], g.kd / a[k], s_p.hi, s_d.hi)
        name = AXES[k]
        put(f"MC_{ax}RATE_K", kk, "global gain chosen to keep P and D in range")
        put(f"MC_{ax}RATE_P", g.kp / a[k] / kk, f"rate.{name}.kp / {a[k]:.5g} / K")
        put(f"MC_{ax}RATE_I", g.ki / a[k] / kk, f"rate.{name}.ki / {a[k]:.5g} / K")
        put(f"MC_{ax}RATE_D", g.kd / a[k] / kk, f"rate.{name}.kd / {a[k]:.5g} / K")
        put(f"MC_{ax}RATE_FF", 0.0, "copterlab has no rate feed-forward")
    dg = [g for g in gains.rate if g.kd > 0]
    put("IMU_DGYRO_CUTOFF", tau_to_hz(dg[0].derivative_filter_s, BUTTERWORTH2) if dg else
        default(PX4, "IMU_DGYRO_CUTOFF"), "rate derivative_filter_s as a 2nd-order cut-off")
    put("MC_YAW_TQ_CUTOFF", 0.0, "copterlab has no yaw torque filter (0 disables)")
    put("MC_ROLL_P", gains.att_kp[0], "attitude.kp[0]")
    put("MC_PITCH_P", gains.att_kp[1], "attitude.kp[1]")
    put("MC_YAW_P", gains.att_kp[2], "attitude.kp[2]")
    for k, ax in enumerate(_RATE):
        put(f"MC_{ax}RATE_MAX", math.degrees(gains.rate_max_rad_s[k]),
            f"rate.rate_max_rad_s[{k}] in deg/s")
    put("MPC_XY_P", gains.pos_kp[0], "position.kp[0] (north; east is the same in PX4)")
    put("MPC_Z_P", gains.pos_kp[2], "position.kp[2]")
    for key, g, d in (("XY", gains.vel[0], "horizontal"), ("Z", gains.vel[2], "vertical")):
        put(f"MPC_{key}_VEL_P_ACC", g.kp, f"velocity.{d}.kp")
        put(f"MPC_{key}_VEL_I_ACC", g.ki, f"velocity.{d}.ki")
        put(f"MPC_{key}_VEL_D_ACC", g.kd, f"velocity.{d}.kd")
    vd = [g for g in (gains.vel[0], gains.vel[2]) if g.kd > 0]
    put("MPC_VELD_LP", tau_to_hz(vd[0].derivative_filter_s) if vd else
        default(PX4, "MPC_VELD_LP"), "velocity derivative_filter_s as a cut-off")
    put("MPC_XY_VEL_MAX", gains.vel_max_xy_m_s, "position.vel_max_xy_m_s")
    put("MPC_Z_VEL_MAX_UP", gains.vel_max_z_m_s, "position.vel_max_z_m_s")
    put("MPC_Z_VEL_MAX_DN", gains.vel_max_z_m_s, "position.vel_max_z_m_s")
    put("MPC_TILTMAX_AIR", math.degrees(gains.tilt_max_rad), "attitude.tilt_max_deg")
    put("MPC_THR_HOVER", lin.hover_thrust, "hover trim through THR_MDL_FAC and the mix")
    put("MPC_USE_HTE", 1 if gains.hover_thrust.enabled else 0,
        "hover_thrust.enabled (control/hte.py: the same estimator)")
    prop = airframe.propulsion
    if prop is not None:
        put("BAT1_N_CELLS", prop.battery.cells, "propulsion.battery.cells")
        put("BAT1_CAPACITY", prop.battery.capacity_mah, "propulsion.battery.capacity_mah")
    res.notes += [
        "PX4 has one D-term filter (IMU_DGYRO_CUTOFF, second order) for all three axes",
        "MC_*_INT_LIM (integrator clamps) are left at PX4's defaults: copterlab has none",
        "IMU_GYRO_CUTOFF (gyro filter) is PX4's: copterlab's controller reads true rates",
    ]
    if len({g.derivative_filter_s for g in dg}) > 1:
        res.notes.append("the rate loops' derivative filters differ; PX4 gets the roll one")
    check_export_ranges(res)
    return res


def _geometry(airframe: Airframe, hp: HoverPoint, rd: Reader, report: ImportReport
              ) -> Settings:
    want = AIRFRAME_MC_TILT if airframe.n_servos else AIRFRAME_MULTIROTOR
    kind = int(rd.values.get("CA_AIRFRAME", want))
    rd.used.add("CA_AIRFRAME")
    if not rd.has("CA_AIRFRAME"):
        report.notes.append(f"CA_AIRFRAME is not in the file: {want} assumed")
    if kind != want:
        names = {0: "Multirotor", 8: "Multirotor with Tilt"}
        raise FrameMismatch(f"CA_AIRFRAME = {kind} ({names.get(kind, 'not a multirotor')}) but "
                            f"{airframe.name} needs {want} ({names[want]})")
    mav = int(rd.values.get("MAV_TYPE", -1))
    rd.used.add("MAV_TYPE")
    want_mav = MAV_TRICOPTER if airframe.n_servos else MAV_QUADROTOR
    if airframe.n_rotors not in (3, 4):
        raise FrameMismatch(f"{airframe.name} has {airframe.n_rotors} rotors: copterlab "
                            "converts quadcopters and tricopters")
    if mav == -1:
        report.notes.append(f"MAV_TYPE is not in the file: {want_mav} assumed")
    elif mav != want_mav:
        raise FrameMismatch(f"MAV_TYPE = {mav} but {airframe.name} is a "
                            f"{'tricopter (15)' if airframe.n_servos else 'quadrotor (2)'}")
    n = int(rd.get("CA_ROTOR_COUNT")) if rd.has("CA_ROTOR_COUNT") else airframe.n_rotors
    if n != airframe.n_rotors:
        raise FrameMismatch(f"CA_ROTOR_COUNT = {n} but {airframe.name} has "
                            f"{airframe.n_rotors} rotors")
    own = settings_of(airframe, hp, 0.0)
    if not rd.has("CA_ROTOR0_PX"):
        report.notes.append("no CA_ROTOR geometry in the file: the airframe's own is used for "
                            "PX4's normalisation")
        rotors = own.rotors
    else:
        rotors = []
        for i, mine in enumerate(own.rotors):
            p = tuple(rd.get(f"CA_ROTOR{i}_P{c}") for c in "XYZ")
            ax = tuple(rd.get(f"CA_ROTOR{i}_A{c}") for c in "XYZ")
            r = Rotor(p, ax, rd.get(f"CA_ROTOR{i}_CT"), rd.get(f"CA_ROTOR{i}_KM"),
                      int(rd.get(f"CA_ROTOR{i}_TILT")) if want == AIRFRAME_MC_TILT else 0)
            az_f = math.degrees(math.atan2(p[1], p[0]))
            az_m = math.degrees(math.atan2(mine.position[1], mine.position[0]))
            if abs((az_f - az_m + 180.0) % 360.0 - 180.0) > 15.0:
                raise FrameMismatch(f"CA_ROTOR{i} is at azimuth {az_f:.0f}°, {airframe.name}'s "
                                    f"rotor {i + 1} at {az_m:.0f}°")
            if want == AIRFRAME_MULTIROTOR and r.km * mine.km <= 0:
                raise FrameMismatch(f"CA_ROTOR{i}_KM = {r.km:g} spins rotor {i + 1} the other "
                                    f"way than {airframe.name}'s")
            d = math.dist(p[:2], mine.position[:2])
            if d > 0.02:
                report.notes.append(f"CA_ROTOR{i} is {d * 100:.1f} cm from {airframe.name}'s "
                                    f"rotor {i + 1} (PX4 normalises with the file's geometry)")
            rotors.append(r)
        rotors = tuple(rotors)
    tilts = ()
    if want == AIRFRAME_MC_TILT:
        if rd.has("CA_SV_TL_COUNT") and int(rd.get("CA_SV_TL_COUNT")) < 1:
            raise FrameMismatch(f"CA_SV_TL_COUNT = 0: {airframe.name}'s tail servo is missing")
        if not rd.has("CA_SV_TL_COUNT"):
            tilts = own.tilts
            report.notes.append("no CA_SV_TL* in the file: the airframe's tail servo is used")
        else:
            t = Tilt(int(rd.get("CA_SV_TL0_CT")), rd.get("CA_SV_TL0_MINA"),
                     rd.get("CA_SV_TL0_MAXA"), rd.get("CA_SV_TL0_TD"))
            if t.control not in (1, 3):
                raise FrameMismatch(f"CA_SV_TL0_CT = {t.control}: the tail servo does not "
                                    "control yaw")
            if min(abs(t.direction_deg - 90.0), abs(t.direction_deg - 270.0)) > 1.0:
                raise FrameMismatch(f"CA_SV_TL0_TD = {t.direction_deg:g}°: copterlab's tail "
                                    "tilts sideways (90 or 270)")
            if not t.min_deg < t.max_deg:
                raise FrameMismatch("CA_SV_TL0_MINA must be below CA_SV_TL0_MAXA")
            tilts = (t,)
        rear = airframe.servos[0].rotor - 1
        if rotors[rear].tilt != 1:
            raise FrameMismatch(f"CA_ROTOR{rear}_TILT = {rotors[rear].tilt}: "
                                f"{airframe.name}'s rotor {rear + 1} is on the tail servo "
                                "(Tilt 1)")
    report.frame = {"CA_AIRFRAME": kind, "MAV_TYPE": want_mav, "rotors": n}
    return Settings(kind, rotors, tilts, rd.get("THR_MDL_FAC"))


def import_px4(airframe: Airframe, values: dict[str, float], where: dict[str, str],
               base: CascadeGains, hp: HoverPoint, *, strict_ranges: bool = False
               ) -> tuple[CascadeGains, ImportReport]:
    """copterlab gains from PX4 parameters (missing ones: firmware defaults)."""
    report = ImportReport(PX4)
    rd = Reader(PX4, values, report, where, strict_ranges)
    st = _geometry(airframe, hp, rd, report)
    lin = linearise(airframe, hp, st)
    a = lin.authority.per_unit
    check_authority(a, airframe)
    report.authority = lin.authority.to_dict()
    tf_d = hz_to_tau(rd.get("IMU_DGYRO_CUTOFF"), BUTTERWORTH2)
    rate = []
    for k, ax in enumerate(_RATE):
        kk = rd.get(f"MC_{ax}RATE_K")
        raw = {c: rd.get(f"MC_{ax}RATE_{c}") for c in "PID"}
        old = base.rate[k]
        g = PIDGains(kp=kk * raw["P"] * a[k], ki=kk * raw["I"] * a[k], kd=kk * raw["D"] * a[k],
                     setpoint_weight_d=0.0, derivative_filter_s=tf_d, out_min=old.out_min,
                     out_max=old.out_max, anti_windup=old.anti_windup,
                     backcalc_gain=old.backcalc_gain)
        for c in "PID":
            report.mapped.append({"param": f"MC_{ax}RATE_{c}", "value": raw[c],
                                  "to": f"rate.{AXES[k]}.k{c.lower()} (× MC_{ax}RATE_K)",
                                  "copterlab": getattr(g, f"k{c.lower()}")})
        rate.append(g)
    report.mapped.append({"param": "IMU_DGYRO_CUTOFF", "value": rd.values.get(
        "IMU_DGYRO_CUTOFF", default(PX4, "IMU_DGYRO_CUTOFF")),
        "to": "rate.*.derivative_filter_s", "copterlab": tf_d})
    att = []
    for k, nm in enumerate(("MC_ROLL_P", "MC_PITCH_P", "MC_YAW_P")):
        att.append(rd.get(nm))
        rd.mapped(nm, f"attitude.kp[{k}]", att[-1])
    rmax = []
    for k, ax in enumerate(_RATE):
        dps = rd.get(f"MC_{ax}RATE_MAX")
        if dps <= 0:
            raise FrameMismatch(f"MC_{ax}RATE_MAX = 0 stops the {AXES[k]} axis")
        rmax.append(math.radians(dps))
        report.mapped.append({"param": f"MC_{ax}RATE_MAX", "value": dps,
                              "to": f"rate.rate_max_rad_s[{k}]", "copterlab": rmax[-1]})
    kxy, kz = rd.get("MPC_XY_P"), rd.get("MPC_Z_P")
    rd.mapped("MPC_XY_P", "position.kp[0:2]", kxy)
    rd.mapped("MPC_Z_P", "position.kp[2]", kz)
    tf_v = hz_to_tau(rd.get("MPC_VELD_LP"))
    vel = []
    for key, k, d in (("XY", 0, "horizontal"), ("Z", 2, "vertical")):
        old = base.vel[k]
        g = PIDGains(kp=rd.get(f"MPC_{key}_VEL_P_ACC"), ki=rd.get(f"MPC_{key}_VEL_I_ACC"),
                     kd=rd.get(f"MPC_{key}_VEL_D_ACC"), setpoint_weight_d=0.0,
                     derivative_filter_s=tf_v, out_min=old.out_min, out_max=old.out_max,
                     anti_windup=old.anti_windup, backcalc_gain=old.backcalc_gain)
        for c in "PID":
            report.mapped.append({"param": f"MPC_{key}_VEL_{c}_ACC",
                                  "value": getattr(g, f"k{c.lower()}"),
                                  "to": f"velocity.{d}.k{c.lower()}",
                                  "copterlab": getattr(g, f"k{c.lower()}")})
        vel.append(g)
    vxy = rd.get("MPC_XY_VEL_MAX")
    vz = min(rd.get("MPC_Z_VEL_MAX_UP"), rd.get("MPC_Z_VEL_MAX_DN"))
    tilt = rd.get("MPC_TILTMAX_AIR")
    for nm, to, val in (("MPC_XY_VEL_MAX", "position.vel_max_xy_m_s", vxy),
                        ("MPC_Z_VEL_MAX_UP/_DN (the smaller)", "position.vel_max_z_m_s", vz),
                        ("MPC_TILTMAX_AIR", "attitude.tilt_max_deg", tilt)):
        report.mapped.append({"param": nm, "value": val, "to": to, "copterlab": val})
    if vxy <= 0:
        raise FrameMismatch("MPC_XY_VEL_MAX = 0 allows no horizontal speed")
    hov = rd.get("MPC_THR_HOVER")
    if abs(hov - lin.hover_thrust) > 0.05 * lin.hover_thrust:
        report.notes.append(f"MPC_THR_HOVER = {hov:g}, but {airframe.name} hovers at "
                            f"{lin.hover_thrust:.3f} with this THR_MDL_FAC and mix "
                            "(copterlab's controller uses its own mass)")
    rd.finish()
    gains = replace(base, pos_kp=(kxy, kxy, kz), vel=(vel[0], vel[0], vel[1]),
                    att_kp=tuple(att), rate=tuple(rate), rate_max_rad_s=tuple(rmax),
                    vel_max_xy_m_s=vxy, vel_max_z_m_s=vz, tilt_max_rad=math.radians(tilt))
    return gains, report
