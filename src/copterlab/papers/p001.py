"""Paper 001: "NOBLE tricopter" (JETIR vol. 8 issue 3, March 2021;
seeds/001_b4259fa2d8dcf419.txt), against copterlab.

Claims: its mass budget and flight time, its ESC and battery sizing rules, the
thrust-to-weight and tip speed of the design as published (``tricopter-as-published``),
the effect of the tail servo angle, flight-path angle and sideslip on forces and yaw
moment (with its winged-aircraft statements and its yaw-moment expression), its
low-battery throttle ramp against copterlab's controlled landing, and its
gain-scheduled PID (section 9) flying a mission.
"""

from __future__ import annotations

import dataclasses
import math
from functools import lru_cache
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

from copterlab.aero import inflow_regime
from copterlab.airframe import load_airframe
from copterlab.airframe.model import IDX_ROTOR, IDX_VEL
from copterlab.budget import (
    ESC_MARGIN_ABS_A,
    ESC_MARGIN_FACTOR,
    TIP_MACH_LIMIT,
    compute_budget,
    full_throttle_point,
)
from copterlab.control.config import load_gains
from copterlab.dynamics import (
    RA_CLIMB,
    RA_HOVER_INDUCED,
    net_wrench,
    pack_params,
    rotor_air_states,
)
from copterlab.missions import load_mission
from copterlab.papers.claims import Claim, within
from copterlab.papers.figs import pyplot, save
from copterlab.papers.sources import PAPERS
from copterlab.sim.endurance import endurance_flight
from copterlab.sim.flight import fly_mission
from copterlab.trim import hover_trim
from copterlab.units import G0, RPM_TO_RAD_S, SPEED_OF_SOUND

ID = "001"
TITLE, AUTHORS, SEED = PAPERS[ID].title, PAPERS[ID].authors, PAPERS[ID].seed
AIRFRAME = "tricopter-as-published"
FLYABLE = "tricopter"  # the re-specified design (1200 KV), for what needs a flying vehicle

# printed numbers
TOTAL_KG = 1.5
USEFUL_LOAD_KG = 0.5
FLIGHT_TIME_MIN = 30.0
PRINTED_PARTS_G = {"motor": (3, 30.0), "ESC": (3, 15.0), "flight controller": (1, 26.0),
                   "servo": (1, 55.0), "battery": (1, 292.0)}
TRANSMITTER_G = 392.0  # FLYSKY FS-i6 "eight: 392gm" (the hand-held transmitter)
MOTOR_THRUST_G = 1024.0
KV = 2300.0
PACK_V = 14.8
ESC_EXAMPLE_MOTOR_A, ESC_EXAMPLE_ESC_A = 30.0, 40.0
BATTERY_EXAMPLE_AH, BATTERY_EXAMPLE_C, BATTERY_EXAMPLE_A = 3.0, 50.0, 150.0
TILT_BREAK_DEG = 30.0
AIRSPEED_M_S = 5.0  # the airspeed the claims quote (ours)
AIRSPEEDS_M_S = (2.0, 5.0, 10.0)  # the angle-of-attack and sideslip sweeps (ours)
SCHEDULE_NEG = 0.7  # gain-scheduled PID: negative-error gains = 0.7 × positive (ours)
MISSION = "path"

SUMMARY = (
    "The paper designs a 1.5 kg Y tricopter from listed parts (RS2205 2300 KV motors, "
    "SimonK 30 A ESCs, 8-inch propellers, a 3000 mAh 14.8 V pack), states 30 min of "
    "flight, gives sizing rules for ESCs and batteries, discusses the tail servo angle, "
    "angle of attack and sideslip, and describes a gain-scheduled PID controller and a "
    "low-battery throttle ramp.",
    "Its sizing rules are sound as arithmetic, but the design breaks them: at full "
    "throttle the motors would draw 67 A each from 30 A ESCs, the propeller tips pass "
    "Mach 1, and the vehicle hovers for 8 minutes, not 30. Its listed parts do not reach "
    "its mass. The tail servo angle acts smoothly — nothing changes at 30° — and its "
    "angle-of-attack and neutral-point statements belong to winged aircraft; its yaw-moment "
    "expression is dimensionally inconsistent. Its throttle ramp drops the vehicle at "
    "1.6 m/s where a controlled landing touches down at 5 cm/s; a gain-scheduled PID of "
    "its structure flies copterlab's path mission.",
)

CAPTIONS = {
    "mass.png": "Mass: the paper's listed on-board parts, what copterlab's "
                "tricopter-as-published adds to reach the printed 1.5 kg, and the printed "
                "total.",
    "tail_tilt.png": "Forces and moments on tricopter-as-published at its hover rotor speeds "
                     "against the tail tilt, −90° to 90° (servo travel ±40° shaded, the "
                     "paper's 30° dotted).",
    "airflow_forces.png": "Aerodynamic force on tricopter-as-published (level, hover rotor "
                          "speeds) against angle of attack and sideslip at 2, 5 and 10 m/s: "
                          "rotor inflow, rotor drag and flapping at the hubs, body drag "
                          "(shaded: rotors in the vortex-ring region at 5 m/s).",
    "airflow_moments.png": "Rolling, pitching and yawing moments of the same sweeps, about the "
                           "centre of mass.",
    "servo_trim.png": "The tail servo angle that trims the yaw moment across the sweeps "
                      "(rotor speeds held; red: a rotor in the vortex-ring region).",
    "landing.png": "The end of an endurance hover on tricopter: the paper's throttle ramp "
                   "(10 s to zero) against copterlab's controlled landing, from the "
                   "low-battery latch.",
    "gain_scheduled.png": "The path mission on tricopter with the cascade's attitude-rate PIDs "
                          "gain-scheduled on the error sign (paper section 9), beside the "
                          "unscheduled gains.",
}


# ---------------------------------------------------------------------------
@lru_cache(maxsize=2)
def airframe(name: str = AIRFRAME):
    """A preset by name (loaded once): the design as published by default, FLYABLE where a
    flying vehicle is needed."""
    return load_airframe(name)


@lru_cache(maxsize=1)
def budget():
    """copterlab's power and flight-time budget of the design as published."""
    return compute_budget(airframe())


def mass_budget() -> dict:
    """Listed parts (paper), and the preset's mass model grouped (g)."""
    listed = sum(n * g for n, g in PRINTED_PARTS_G.values())
    a = airframe()
    groups = {"listed": 0.0, "useful load": 0.0, "shell": 0.0, "estimated": 0.0}
    for c in a.components:
        nm = c.name.lower()
        if nm.startswith(("motor", "esc", "flight controller", "tail servo", "lipo")):
            groups["listed"] += c.mass_kg * 1000
        elif "useful load" in nm:
            groups["useful load"] += c.mass_kg * 1000
        elif "shell" in nm:
            groups["shell"] += c.mass_kg * 1000
        else:
            groups["estimated"] += c.mass_kg * 1000
    return {"listed_g": listed, "with_transmitter_g": listed + TRANSMITTER_G,
            "preset_total_g": a.mass_kg * 1000, "preset_groups_g": groups}


def tip_mach(kv_rpm_per_v: float, volts: float, diameter_m: float) -> float:
    """Propeller tip Mach number at the no-load speed Kv·V (rpm/V × V), at the sea-level
    speed of sound."""
    return kv_rpm_per_v * volts * RPM_TO_RAD_S * diameter_m / 2 / SPEED_OF_SOUND


# ---------------------------------------------------------------------------
def _wide_servo(a):
    """The airframe with its tail servo free over ±90° (for sweeps beyond the travel)."""
    s = dataclasses.replace(a.servos[0], angle_min_rad=-math.pi / 2, angle_max_rad=math.pi / 2)
    return dataclasses.replace(a, servos=(s,))


@lru_cache(maxsize=1)
def tilt_sweep() -> dict:
    """Force (body, N) and moment (body, N·m) at the hover rotor speeds against the tail
    tilt, from copterlab's net_wrench (no drag, no ground, servo at rest)."""
    a = airframe()
    t = hover_trim(a)
    w = _wide_servo(a)
    P = pack_params(w, contact=False, drag=False)
    ang = np.radians(np.linspace(-90.0, 90.0, 181))
    x = t.state(altitude_m=5.0)
    x[6:10] = (1.0, 0.0, 0.0, 0.0)  # level: forces in body axes are the world ones
    u = np.asarray(t.inputs, float).copy()
    ks = IDX_ROTOR + a.n_rotors
    fb, mb = [], []
    for al in ang:
        x[ks] = al
        u[a.n_rotors] = al
        wr = net_wrench(x, u, P)
        fb.append(wr[:3] + np.array([0.0, 0.0, -a.mass_kg * G0]))  # rotor force only
        mb.append(wr[3:])
    fb, mb = np.array(fb), np.array(mb)
    tail = a.rotors[a.servos[0].rotor - 1]
    om = t.rotor_speeds_rad_s[a.servos[0].rotor - 1]
    T3, Q3 = tail.thrust_coeff * om**2, tail.torque_coeff * om**2
    lx = tail.position_m[0]
    # the closed form for a rotor tilted about body x: n = R_x(α)(0, 0, −1) =
    # (0, sin α, −cos α), so yaw = x_r T sin α − spin Q cos α, plus the front reactions
    front = sum(r.spin * -r.torque_coeff * s**2 for r, s in zip(a.rotors, t.rotor_speeds_rad_s,
                                                               strict=True) if r is not tail)
    closed = lx * T3 * np.sin(ang) - tail.spin * Q3 * np.cos(ang) + front
    return {"tilt_deg": np.degrees(ang), "force_b": fb, "moment_b": mb, "yaw_closed": closed,
            "trim_tilt_deg": math.degrees(t.servo_angles_rad[0]), "T3": T3, "Q3": Q3,
            "lever_m": abs(lx), "travel_deg": math.degrees(a.servos[0].angle_max_rad)}


def _air_state(t, V: float, key: str, ang: float) -> np.ndarray:
    """The level hover-trim state moving through the air at V: ``angle_of_attack`` α
    (body air velocity V (cos α, 0, sin α), α > 0 with the air coming from below, i.e.
    descending; the flight-path angle is γ = −α at level attitude) or ``sideslip`` β
    (V (cos β, sin β, 0), from the right for β > 0)."""
    x = t.state(altitude_m=20.0)
    x[6:10] = (1.0, 0.0, 0.0, 0.0)
    vel = ((math.cos(ang), 0.0, math.sin(ang)) if key == "angle_of_attack"
           else (math.cos(ang), math.sin(ang), 0.0))
    x[IDX_VEL : IDX_VEL + 3] = V * np.array(vel)
    return x


def _yaw_trim_servo(a, P, x: np.ndarray, u: np.ndarray) -> float:
    """The tail servo angle (rad) that zeroes the yaw moment at state x, rotor inputs held
    (the servo's travel; NaN when no angle within it trims)."""
    ks = IDX_ROTOR + a.n_rotors
    lim = a.servos[0].angle_max_rad

    def yaw(al: float) -> float:
        xx = x.copy()
        uu = u.copy()
        xx[ks] = al
        uu[a.n_rotors] = al
        return float(net_wrench(xx, uu, P)[5])

    lo, hi = yaw(-lim), yaw(lim)
    if not lo * hi < 0.0:
        return math.nan
    return float(brentq(yaw, -lim, lim, xtol=1e-12))


@lru_cache(maxsize=1)
def airflow_sweep() -> dict:
    """Aerodynamic force (body, N) and moment (body, N·m) against angle of attack and
    sideslip at AIRSPEEDS_M_S, level attitude, the hover trim's rotor speeds and servo
    angle held: net_wrench moving through the air minus at rest (copterlab.aero: rotor
    inflow, rotor drag and flapping at the hubs, body drag), whether a rotor is in the
    vortex-ring region, and the tail servo angle that trims the yaw moment there."""
    a = airframe()
    t = hover_trim(a)
    P = pack_params(a, contact=False)
    u = np.asarray(t.inputs, float)
    base = net_wrench(_air_state(t, 0.0, "sideslip", 0.0), u, P)
    ang = np.radians(np.arange(-90.0, 90.0 + 1e-9, 5.0))
    out: dict = {"angle_deg": np.degrees(ang), "airspeeds_m_s": AIRSPEEDS_M_S,
                 "hover_servo_deg": math.degrees(t.servo_angles_rad[0])}
    for key in ("angle_of_attack", "sideslip"):
        out[key] = {}
        for V in AIRSPEEDS_M_S:
            F, M, vrs, trim = [], [], [], []
            for g in ang:
                x = _air_state(t, V, key, float(g))
                d = net_wrench(x, u, P) - base
                F.append(d[:3])  # level attitude: world force = body force
                M.append(d[3:])
                ra = rotor_air_states(x, P)
                vrs.append(any(inflow_regime(r[RA_CLIMB], r[RA_HOVER_INDUCED]) != "normal"
                               for r in ra))
                trim.append(math.degrees(_yaw_trim_servo(a, P, x, u)))
            out[key][V] = {"force_b": np.array(F), "moment_b": np.array(M),
                           "vortex_ring": np.array(vrs), "servo_trim_deg": np.array(trim)}
    return out


@lru_cache(maxsize=1)
def aoa_stability() -> dict:
    """The pitching moment against angle of attack at AIRSPEED_M_S (hover rotor speeds):
    its value and slope dM/dα at a few angles, the slope's change with the tail tilted
    10° more, and the angle from which a rotor is in the vortex-ring region."""
    a = airframe()
    t = hover_trim(a)
    P = pack_params(a, contact=False)
    u = np.asarray(t.inputs, float)
    ks = IDX_ROTOR + a.n_rotors
    h = math.radians(0.5)

    def pitch(al: float, tilt: float = 0.0) -> float:
        x = _air_state(t, AIRSPEED_M_S, "angle_of_attack", al)
        uu = u.copy()
        x[ks] += tilt
        uu[a.n_rotors] += tilt
        return float(net_wrench(x, uu, P)[4])

    def slope(al: float, tilt: float = 0.0) -> float:
        return (pitch(al + h, tilt) - pitch(al - h, tilt)) / (2 * h)

    base = pitch(0.0) - float(net_wrench(_air_state(t, 0.0, "sideslip", 0.0), u, P)[4])
    d = airflow_sweep()["angle_of_attack"][AIRSPEED_M_S]
    flagged = airflow_sweep()["angle_deg"][d["vortex_ring"]]
    return {"pitch_moment_nm": {0.0: base},
            "slope_nm_per_rad": {deg: slope(math.radians(deg)) for deg in (-30.0, 0.0, 30.0,
                                                                           60.0)},
            "tilt_effect_nm_per_rad": slope(0.0, math.radians(10.0)) - slope(0.0),
            "vortex_ring_from_deg": float(flagged.min()) if flagged.size else math.nan}


# ---------------------------------------------------------------------------
@lru_cache(maxsize=1)
def landings() -> dict:
    """FLYABLE's endurance hover to the low-battery latch, ended by copterlab's controlled
    landing and by the paper's throttle cut: summary, time (s) and altitude (m) of each."""
    a = airframe(FLYABLE)
    out = {}
    for policy in ("land", "throttle_cut"):
        res, s = endurance_flight(a, policy=policy)
        out[policy] = {"summary": s, "time_s": res.time_s, "alt_m": res.altitude_m}
    return out


def scheduled_gains(gains, factor: float = SCHEDULE_NEG):
    """The cascade's gains with the roll and pitch rate PIDs gain-scheduled on the error
    sign: negative-error kp, ki, kd = ``factor`` × the positive-error ones."""
    rate = list(gains.rate)
    for k in (0, 1):
        g = rate[k]
        rate[k] = dataclasses.replace(g, kp_neg=factor * g.kp, ki_neg=factor * g.ki,
                                      kd_neg=factor * g.kd)
    return dataclasses.replace(gains, rate=tuple(rate))


@lru_cache(maxsize=1)
def scheduled_flights() -> dict:
    """MISSION flown by FLYABLE with its gains and with :func:`scheduled_gains`: the
    SimResult and requirement results of each."""
    a = airframe(FLYABLE)
    g = load_gains(a)
    out = {}
    for key, gains in (("unscheduled", g), ("scheduled", scheduled_gains(g))):
        f = fly_mission(a, load_mission(MISSION), gains=gains)
        out[key] = {"result": f.result, "requirements": f.requirements}
    return out


# ---------------------------------------------------------------------------
def claims() -> list[Claim]:
    """The paper's claims against copterlab: mass budget, flight time, ESC and battery
    rules, thrust-to-weight, tip speed, tilt and airflow effects, the low-battery ramp and
    the gain-scheduled PID."""
    out: list[Claim] = []
    mb = mass_budget()
    gr = mb["preset_groups_g"]
    out.append(Claim(
        "mass_budget", "Section 2 / 2.3: total weight 1.5 kg (0.5 kg useful load) with the "
        "listed components.", TOTAL_KG * 1000,
        {"listed_on_board_g": mb["listed_g"], "listed_with_transmitter_g":
         mb["with_transmitter_g"], "preset_estimates_g": gr["estimated"],
         "preset_shell_balance_g": gr["shell"], "preset_total_g": mb["preset_total_g"]}, "g",
        None,
        f"The table's on-board parts (3 motors × 30 g, 3 ESCs × 15 g, KK2.1.5 26 g, MG995 "
        f"55 g, LiPo 292 g) sum to {mb['listed_g']:.0f} g ({mb['with_transmitter_g']:.0f} g "
        "with the 392 g FS-i6, a hand-held transmitter); frame, arms, propellers, receiver, "
        "PDB and wiring are not weighed, so the 1.5 kg cannot be checked from the table. "
        f"copterlab's tricopter-as-published adds {gr['estimated']:.0f} g of estimated parts "
        f"and the {gr['useful load']:.0f} g useful load, and gives the remaining "
        f"{gr['shell']:.0f} g to the 'transparent body' and 'airfoil' it lists "
        f"(total {mb['preset_total_g']:.0f} g)."))
    b = budget()
    need_w = b.battery_energy_wh * (1 - b.reserve_fraction) / (FLIGHT_TIME_MIN / 60)
    out.append(Claim(
        "flight_time", "Section 2: flying time 30 min.", FLIGHT_TIME_MIN, b.flight_time_min,
        "min", within(FLIGHT_TIME_MIN, b.flight_time_min, rel=0.1),
        f"compute_budget('{AIRFRAME}'): hovering 1.5 kg on three 8-inch props takes "
        f"{b.hover_power_w:.0f} W ({b.hover_efficiency_g_per_w:.1f} g/W) from its "
        f"{b.battery_energy_wh:.1f} Wh pack; 80 % of it lasts {b.flight_time_min:.1f} min. "
        f"30 min would need {need_w:.0f} W, {1500 / need_w:.0f} g/W — beyond any propeller "
        "of this size."))
    out.append(Claim(
        "esc_rule_example", "Section 2.1.3: choose an ESC 30 % above the motor's maximum "
        "current, or at least 10 A more: a 30 A motor needs a 40 A ESC.",
        ESC_EXAMPLE_ESC_A, {"x1.3_a": ESC_MARGIN_FACTOR * ESC_EXAMPLE_MOTOR_A,
                            "plus_10_a": ESC_EXAMPLE_MOTOR_A + ESC_MARGIN_ABS_A}, "A",
        ESC_MARGIN_FACTOR * ESC_EXAMPLE_MOTOR_A <= ESC_EXAMPLE_ESC_A
        and ESC_EXAMPLE_MOTOR_A + ESC_MARGIN_ABS_A <= ESC_EXAMPLE_ESC_A,
        "copterlab's budget checks use the same rule (ESC_MARGIN_FACTOR, ESC_MARGIN_ABS_A): "
        "1.3 × 30 = 39 A and 30 + 10 = 40 A, both met by the 40 A example."))
    chk = {c.name: c for c in b.checks}
    out.append(Claim(
        "esc_rule_design", "Section 2.3: SimonK 30 A ESCs for the RS2205 2300 KV motors (the "
        "rule above applied to the design).", 30.0,
        {"motor_peak_current_a": b.motor_peak_current_a,
         "esc_needed_a": ESC_MARGIN_FACTOR * b.motor_peak_current_a,
         "check_passed": chk["esc_rating"].passed}, "A", chk["esc_rating"].passed,
        f"At full throttle on a full pack each motor would demand "
        f"{b.motor_peak_current_a:.1f} A (copterlab's motor model, without the ESC limit): "
        f"the paper's own rule asks for {ESC_MARGIN_FACTOR * b.motor_peak_current_a:.0f} A. "
        f"The motor's own 30 A rating is exceeded too ({chk['motor_current_rating'].detail})."))
    out.append(Claim(
        "battery_rule_example", "Section 2.1.4: maximum current = capacity × C rating: "
        "3 Ah × 50 C = 150 A.", BATTERY_EXAMPLE_A, BATTERY_EXAMPLE_AH * BATTERY_EXAMPLE_C, "A",
        within(BATTERY_EXAMPLE_A, BATTERY_EXAMPLE_AH * BATTERY_EXAMPLE_C, rel=1e-12),
        "The rule is copterlab's battery_c_rating check (C × capacity ≥ peak draw)."))
    prop = airframe().propulsion
    c_rating = prop.battery.c_rating
    cap_a = c_rating * prop.battery.capacity_mah / 1000
    demand_a = float(full_throttle_point(airframe(), pack_params(airframe()),
                                         esc_limit=False)[3])
    out.append(Claim(
        "battery_rule_design", "Section 2.3: a 3000 mAh 14.8 V LiPo (C rating not printed) for "
        "the design.", None, {"peak_demand_a": demand_a, "peak_draw_esc_limited_a":
                              b.max_current_a, "capacity_x_c_a": cap_a,
                              "preset_c_rating": c_rating}, "A", None,
        "The paper prints no C rating for its pack, so its sizing cannot be checked as "
        f"stated. With the {c_rating:g} C of its own example (the preset's assumption) the "
        f"pack gives {cap_a:.0f} A. That covers the {b.max_current_a:.0f} A the vehicle "
        "draws at full throttle with its 30 A ESCs limiting the motors, but not the "
        f"{demand_a:.0f} A the motors would demand, which copterlab's battery_c_rating "
        "check uses because the ESCs themselves are undersized (row esc_rule_design)."))
    tw_paper = 3 * MOTOR_THRUST_G / (TOTAL_KG * 1000)
    out.append(Claim(
        "thrust_to_weight", "Section 2.3: RS2205 2300 KV, 'Thrust: 1024 gm' per motor: "
        "3 × 1024 g for 1.5 kg.", tw_paper, b.thrust_to_weight, "",
        within(tw_paper, b.thrust_to_weight, rel=0.05),
        f"copterlab's full-throttle thrust of the as-published drive train is "
        f"{b.max_thrust_n:.1f} N ({b.max_thrust_n / 3 / G0 * 1000:.0f} g per rotor), "
        "limited by the 30 A ESCs: thrust-to-weight "
        f"{b.thrust_to_weight:.2f}, below the 2 a controllable multirotor needs. The 1024 g "
        "is the RS2205 datasheet figure with a 5-inch propeller."))
    mach_nom = tip_mach(KV, PACK_V, airframe().propulsion.propeller.diameter_m)
    out.append(Claim(
        "tip_speed", "Sections 2.1–2.3: the RS2205 2300 KV motor, 8 × 4.5 propeller and "
        "14.8 V pack form a compatible thrust system.", "compatible",
        {"tip_mach_no_load_14_8_v": mach_nom, "tip_mach_no_load_full_pack": b.tip_mach_no_load,
         "no_load_rpm_full_pack": b.no_load_speed_rpm}, "Mach",
        b.tip_mach_no_load < TIP_MACH_LIMIT,
        f"2300 KV × 14.8 V = {KV * PACK_V:.0f} rpm unloaded: the 8-inch tip reaches Mach "
        f"{mach_nom:.2f} ({b.tip_mach_no_load:.2f} on a full 16.8 V pack); propellers are "
        f"kept below Mach {TIP_MACH_LIMIT} (copterlab's tip_mach check). At the ESC-limited "
        f"full-throttle speed it is {b.tip_mach_full_throttle:.2f}."))

    ts = tilt_sweep()
    yaw = ts["moment_b"][:, 2]
    dev = float(np.max(np.abs(yaw - ts["yaw_closed"])) / np.max(np.abs(yaw)))
    ang = np.radians(ts["tilt_deg"])
    slope = np.gradient(yaw, ang)
    i0 = int(np.argmin(np.abs(ts["tilt_deg"])))
    i30 = int(np.argmin(np.abs(ts["tilt_deg"] - TILT_BREAK_DEG)))
    out.append(Claim(
        "tilt_beyond_30", "Section 1.1: 'When the tilt angle is greater than 30 degrees, the "
        "rotors' effect changes dramatically.'", "changes dramatically above 30°",
        {"yaw_moment_rel_dev_from_sinusoid": dev,
         "yaw_slope_at_30_over_slope_at_0": float(slope[i30] / slope[i0])}, "", False,
        f"copterlab's net_wrench on {AIRFRAME} at its hover rotor speeds, tail tilt −90° to "
        "90° (servo freed beyond its ±40° travel for the sweep): the yaw moment is x_r T sin α "
        "− spin Q cos α plus the front reactions to "
        f"{dev:.0e} — a sinusoid with no break anywhere; at 30° its slope is "
        f"{slope[i30] / slope[i0]:.2f} of the slope at 0° (the lever term falls as cos α, the "
        "reaction term adds spin Q sin α), and the vertical thrust falls as cos α. The "
        "statement comes from the tilt-rotor aircraft literature "
        "(rear rotor tilt for transition to wing-borne flight), where lift moves from rotor "
        "to wing; a wingless tricopter has nothing to change at 30°."))
    af = airflow_sweep()
    st = aoa_stability()
    out.append(Claim(
        "aoa_neutral_point", "Section 1.1: tilting the rear rotors improves stability at 0° "
        "angle of attack; as the angle of attack increases the neutral point moves forward, "
        "reducing stability.", "neutral point moves forward",
        {"pitch_moment_at_0_deg_nm": st["pitch_moment_nm"][0.0],
         "pitch_stiffness_nm_per_rad": {f"{k:g}": v for k, v in st["slope_nm_per_rad"].items()},
         "tail_tilt_changes_pitch_stiffness_nm_per_rad": st["tilt_effect_nm_per_rad"],
         "vortex_ring_from_aoa_deg": st["vortex_ring_from_deg"]}, "N·m, N·m/rad", None,
        "Neutral point and angle-of-attack stability are properties of lifting surfaces (a "
        "wing and tail); the tricopter has none. Its analogue is the slope of the pitching "
        "moment against angle of attack at a fixed airspeed, which copterlab's rotor "
        f"aerodynamics give (level, hover rotor speeds, {AIRSPEED_M_S:g} m/s; the rotor drag "
        "and the flapped-back thrust act at the hubs, "
        f"{-airframe().rotors[0].position_m[2] * 100:.1f} cm above the centre of mass, and "
        "the inflow changes each rotor's thrust): flying level the moment is "
        f"{st['pitch_moment_nm'][0.0]:+.3f} N·m (nose up, speed stability); its slope is "
        + ", ".join(f"{v:+.3f} at {k:g}°" for k, v in st["slope_nm_per_rad"].items())
        + " N·m/rad. So the tricopter gets stiffer in angle of attack as α grows (flow from "
        "below: descending), not less stable; from α = "
        f"{st['vortex_ring_from_deg']:g}° on its rotors are in the vortex-ring region "
        "(flagged, the thrust there uncertain). Tilting the tail (about body x) changes the "
        f"pitch stiffness at 0° by {st['tilt_effect_nm_per_rad']:+.1e} N·m/rad per 10°: "
        "the tail servo acts on yaw, not on pitch stability. The statement belongs to the "
        "winged (tandem-wing) VTOL the paper also describes; not testable as stated."))
    rng = {}
    for key in ("angle_of_attack", "sideslip"):
        for V in AIRSPEEDS_M_S:
            d = af[key][V]
            ok = ~d["vortex_ring"]
            rng[f"{key}_{V:g}_m_s"] = {
                "max_force_n": float(np.max(np.linalg.norm(d["force_b"], axis=1))),
                "max_roll_pitch_yaw_nm": [float(v) for v in np.max(np.abs(d["moment_b"]),
                                                                    axis=0)],
                "servo_trim_deg": [float(np.nanmin(d["servo_trim_deg"][ok])),
                                   float(np.nanmax(d["servo_trim_deg"][ok]))]}
    s5 = rng[f"sideslip_{AIRSPEED_M_S:g}_m_s"]
    a5 = rng[f"angle_of_attack_{AIRSPEED_M_S:g}_m_s"]
    s10 = rng["sideslip_10_m_s"]
    out.append(Claim(
        "flight_path_sideslip", "Abstract: 'The influence of the angle of attack, sideslip "
        "angle and the change of angle of servo motor was briefly investigated' (no results "
        "printed).", None, rng, "N, N·m, deg", None,
        "copterlab's rotor and body aerodynamics (copterlab.aero: inflow, rotor drag and "
        "flapping at each hub, translational lift, body drag) on the level vehicle at its "
        "hover rotor speeds, angle of attack and sideslip −90° to 90° at "
        f"{', '.join(f'{v:g}' for v in AIRSPEEDS_M_S)} m/s (figures airflow_forces, "
        f"airflow_moments). At {AIRSPEED_M_S:g} m/s the aerodynamic force reaches "
        f"{a5['max_force_n']:.1f} N over angle of attack (the rotors' thrust change with the "
        f"flow through them dominates) and {s5['max_force_n']:.1f} N over sideslip; the "
        "rolling and pitching moments from the hub forces reach "
        f"{max(s5['max_roll_pitch_yaw_nm'][:2]):.3f} N·m and the yaw moment "
        f"{s5['max_roll_pitch_yaw_nm'][2]:.4f} N·m. The tail servo angle that trims yaw "
        f"(figure servo_trim; hover {af['hover_servo_deg']:+.2f}°) moves to "
        f"{s5['servo_trim_deg'][0]:+.2f}°…{s5['servo_trim_deg'][1]:+.2f}° over sideslip and "
        f"{a5['servo_trim_deg'][0]:+.2f}°…{a5['servo_trim_deg'][1]:+.2f}° over angle of "
        f"attack outside the vortex-ring region ({s10['servo_trim_deg'][0]:+.2f}°…"
        f"{s10['servo_trim_deg'][1]:+.2f}° over sideslip at 10 m/s): the rotors' torque "
        "changes with the inflow, and the servo's ±40° travel covers every case. The paper "
        "gives no numbers to compare."))
    a = airframe()
    t = hover_trim(a)
    w = np.asarray(t.rotor_speeds_rad_s)
    bcoef = np.array([r.torque_coeff for r in a.rotors])
    arm = float(np.hypot(*a.rotors[0].position_m[:2]))
    paper_u = arm * bcoef[0] * (w[0] ** 2 + w[1] ** 2) - arm * bcoef[2] * w[2] ** 2
    reaction = float(sum(-r.spin * r.torque_coeff * s**2 for r, s in zip(a.rotors, w,
                                                                          strict=True)))
    out.append(Claim(
        "yaw_moment_units", "Section 6: U_ψ = l d1 (Ω1² + Ω2²) − l d2 Ω3² (d the drag "
        "factor).", "l d (Ω²): N·m² if d is a torque factor",
        {"paper_expression_value": float(paper_u), "reaction_yaw_moment_nm": reaction,
         "tail_tilt_yaw_nm_per_rad": float(ts["T3"] * ts["lever_m"])}, "N·m", False,
        "A drag factor d gives a torque d Ω² (N·m, copterlab's b); multiplying it by the arm "
        f"l makes N·m², so the expression cannot be a moment. Evaluated with d = b and l = "
        f"{arm:.3f} m at copterlab's hover it gives {paper_u:.2e} 'N·m²', against the rotors' "
        f"reaction yaw moment {reaction:+.3f} N·m (body z down). It also leaves out the tail "
        f"tilt, copterlab's yaw control: {ts['T3'] * ts['lever_m']:.2f} N·m per radian. Its "
        "assumption [5], a rear drag factor equal to the sum of the two front ones, does not "
        f"hold for identical rotors (b ratio {bcoef[2] / bcoef[0]:.2f})."))

    ld = landings()
    s_land, s_cut = ld["land"]["summary"], ld["throttle_cut"]["summary"]
    out.append(Claim(
        "low_battery_ramp", "Section 10: on low battery 'the user input throttle value is "
        "gradually reduced until it reaches zero … the result is a tricopter that is easy to "
        "lower.'", "easy to lower",
        {"touchdown_m_s_throttle_ramp": s_cut["touchdown_speed_m_s"],
         "touchdown_m_s_controlled_landing": s_land["touchdown_speed_m_s"],
         "ramp_s": s_cut.get("throttle_ramp_s")}, "m/s",
        s_cut["touchdown_speed_m_s"] is not None and s_cut["touchdown_speed_m_s"] < 0.5,
        f"endurance_flight on {FLYABLE} (the as-published design's drive train is unsafe; "
        "this is the same frame with a 1200 KV winding): hover at 1 m from a full pack to the "
        "low-battery latch, then either the paper's ramp (collective throttle to zero over "
        f"{s_cut.get('throttle_ramp_s'):g} s, stabilisation on top) or copterlab's landing "
        "(descent under altitude control). Thrust falls below the weight early in the ramp "
        f"and nothing arrests the descent: touchdown at {s_cut['touchdown_speed_m_s']:.2f} "
        f"m/s against {s_land['touchdown_speed_m_s']:.3f} m/s (docs/propulsion.md has other "
        "ramp lengths: none lands below 1 m/s)."))

    sf = scheduled_flights()
    sch, uns = sf["scheduled"], sf["unscheduled"]
    sch_ok = all(r.passed for r in sch["requirements"])
    vals = {r.name: r.value for r in sch["requirements"]}
    base = {r.name: r.value for r in uns["requirements"]}
    out.append(Claim(
        "gain_scheduled_pid", "Section 9: separate PID controllers for positive and negative "
        "pitch and roll errors (gain scheduling: two linear regions) control the tricopter.",
        "controls the tricopter",
        {"passed": sch_ok, "cross_track_error_m": vals.get("cross_track_error"),
         "unscheduled_cross_track_error_m": base.get("cross_track_error"),
         "touchdown_speed_m_s": vals.get("touchdown_speed"),
         "max_tilt_deg": vals.get("max_tilt")}, "m, m/s, deg", sch_ok,
        f"The paper gives no gains, so copterlab's cascade ({FLYABLE}, shipped gains) is "
        f"given the paper's structure: its roll and pitch rate PIDs use {SCHEDULE_NEG:g} × "
        "kp, ki, kd for negative errors (control.pid.PIDGains kp_neg, ki_neg, kd_neg), then "
        f"flies the '{MISSION}' mission (003's third requirement) on the full nonlinear model "
        f"with the same checks as copterlab fly: {sum(r.passed for r in sch['requirements'])} "
        f"of {len(sch['requirements'])} pass (copterlab fly with the scheduled gains). "
        f"Unscheduled, the cross-track error is {base.get('cross_track_error'):.4f} m; "
        f"scheduled, it is "
        f"{vals.get('cross_track_error'):.4f} m. The structure works; whether the paper's "
        "own (unpublished) gains would cannot be tested."))
    return out


# ---------------------------------------------------------------------------
def figures(out_dir: str | Path) -> list[Path]:
    """Draw the page's figures (the CAPTIONS) as PNG files into ``out_dir``; returns their paths."""
    out = Path(out_dir)
    plt = pyplot()
    paths = []

    mb = mass_budget()
    gr = mb["preset_groups_g"]
    fig, ax = plt.subplots(figsize=(7, 3.8))
    bottom = 0.0
    for label, v in (("listed on-board parts", gr["listed"]),
                     ("copterlab estimates (frame, props, receiver, wiring, legs)",
                      gr["estimated"]),
                     ("useful load 0.5 kg", gr["useful load"]),
                     ("balance: body shell and airfoil", gr["shell"])):
        ax.bar(["tricopter-as-published"], [v], bottom=[bottom], label=label)
        bottom += v
    ax.bar(["paper's list"], [mb["listed_g"]], color="tab:blue")
    ax.bar(["paper's list"], [TRANSMITTER_G], bottom=[mb["listed_g"]], color="0.8",
           label="FS-i6 transmitter (hand-held)")
    ax.axhline(TOTAL_KG * 1000, color="k", ls="--", lw=0.8, label="printed total 1.5 kg")
    ax.set_ylabel("g")
    ax.legend(fontsize=7)
    paths.append(save(plt, fig, out / "mass.png"))

    ts = tilt_sweep()
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    d = ts["tilt_deg"]
    for k, lab in ((1, "side force F_y"), (2, "vertical force F_z (down +)")):
        axes[0].plot(d, ts["force_b"][:, k], label=lab)
    axes[0].set_ylabel("N (body)")
    for k, lab in ((0, "roll L"), (1, "pitch M"), (2, "yaw N")):
        axes[1].plot(d, ts["moment_b"][:, k], label=lab)
    axes[1].plot(d, ts["yaw_closed"], "k:", lw=0.8, label="yaw closed form")
    axes[1].set_ylabel("N·m (body)")
    for ax in axes:
        ax.axvspan(-ts["travel_deg"], ts["travel_deg"], color="0.9", zorder=0)
        for s in (-TILT_BREAK_DEG, TILT_BREAK_DEG):
            ax.axvline(s, color="k", ls=":", lw=0.8)
        ax.set_xlabel("tail tilt (deg)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    paths.append(save(plt, fig, out / "tail_tilt.png"))

    af = airflow_sweep()
    styles = {2.0: ":", 5.0: "-", 10.0: "--"}
    for fname, what, comps in (
            ("airflow_forces.png", "force_b", (("F_x", 0), ("F_y", 1), ("F_z (down +)", 2))),
            ("airflow_moments.png", "moment_b", (("roll L", 0), ("pitch M", 1), ("yaw N", 2)))):
        fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
        for ax, key, lab in ((axes[0], "angle_of_attack", "angle of attack α (deg; > 0 "
                              "descending)"), (axes[1], "sideslip", "sideslip β (deg)")):
            for V in AIRSPEEDS_M_S:
                d = af[key][V]
                for (n, k), col in zip(comps, ("tab:blue", "tab:orange", "tab:green"),
                                       strict=True):
                    ax.plot(af["angle_deg"], d[what][:, k], color=col, ls=styles[V],
                            label=f"{n}, {V:g} m/s")
            vr = af[key][AIRSPEED_M_S]["vortex_ring"]
            if vr.any():
                ax.axvspan(af["angle_deg"][vr].min(), af["angle_deg"][vr].max(), color="0.9",
                           zorder=0, label=f"vortex ring at {AIRSPEED_M_S:g} m/s")
            ax.set_xlabel(lab)
            ax.grid(True, alpha=0.3)
        axes[0].set_ylabel("N (body)" if what == "force_b" else "N·m (body)")
        axes[1].legend(fontsize=6, ncol=3)
        paths.append(save(plt, fig, out / fname))
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), sharey=True)
    for ax, key, lab in ((axes[0], "angle_of_attack", "angle of attack α (deg)"),
                         (axes[1], "sideslip", "sideslip β (deg)")):
        for V in AIRSPEEDS_M_S:
            d = af[key][V]
            trim = np.where(d["vortex_ring"], np.nan, d["servo_trim_deg"])
            ax.plot(af["angle_deg"], trim, ls=styles[V], color="k", label=f"{V:g} m/s")
            ax.plot(af["angle_deg"], np.where(d["vortex_ring"], d["servo_trim_deg"], np.nan),
                    ls=styles[V], color="tab:red", lw=0.8)
        ax.axhline(af["hover_servo_deg"], color="0.5", lw=0.8, label="hover")
        ax.set_xlabel(lab)
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("tail servo angle trimming yaw (deg)")
    axes[1].legend(fontsize=8)
    paths.append(save(plt, fig, out / "servo_trim.png"))

    ld = landings()
    fig, ax = plt.subplots(figsize=(8, 3.8))
    for policy, lab in (("throttle_cut", "paper: throttle to zero over 10 s"),
                        ("land", "copterlab: controlled landing")):
        r = ld[policy]
        t0 = r["summary"]["latch_time_s"]
        ax.plot(r["time_s"] - t0, r["alt_m"], label=f"{lab} (touchdown "
                f"{r['summary']['touchdown_speed_m_s']:.2f} m/s)")
    ax.set_xlim(-2.0, 12.0)
    ax.set_xlabel("time since the low-battery latch (s)")
    ax.set_ylabel("altitude of the CoM (m)")
    ax.grid(True, alpha=0.3)
    ax.legend()
    paths.append(save(plt, fig, out / "landing.png"))

    sf = scheduled_flights()
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    for key in ("unscheduled", "scheduled"):
        c = sf[key]["result"].columns()
        axes[0].plot(c["pos_e_m"], c["pos_n_m"], label=key)
        axes[1].plot(c["time_s"], np.degrees(c["roll_rad"]), label=f"{key} roll")
    c = sf["scheduled"]["result"].columns()
    axes[0].plot(c["ref_pos_e_m"], c["ref_pos_n_m"], "k--", lw=0.8, label="reference")
    axes[0].set_xlabel("east (m)")
    axes[0].set_ylabel("north (m)")
    axes[0].set_aspect("equal", adjustable="datalim")
    axes[1].set_xlabel("time (s)")
    axes[1].set_ylabel("roll (deg)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    paths.append(save(plt, fig, out / "gain_scheduled.png"))
    return paths
