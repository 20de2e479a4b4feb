"""Paper 000: Sai Khun Sai & Hla Myo Tun, "Modelling and Analysis of Tri-Copter (VTOL)
Aircraft" (seeds/000_4a5ef50e2d60146d.txt), against copterlab.

Claims: its force, moment and kinematic equations term by term against copterlab's
derivative at random states; its rotation matrix and where it applies it; its
inertia formulas against the component model; the control strategies of its Fig. 3
as open-loop responses from trim; and its "velocity model", evaluated as the paper
writes it (labelled as the paper's) beside the full 6-DOF model at the same rotor
speeds. Vehicle: ``tricopter-mtu`` (the paper's parts; docs/presets.md), with its
propulsion switched off where rotor *speeds* are commanded, as the paper does.

Conventions: the paper's body frame is FRD ("X_B straight ahead, Y_B to the right,
Z_B straight down"), as copterlab's; angles are ZYX (ψ, θ, φ), as copterlab's. Its
rotor 1 is the tail (copterlab's rotor 3); which front rotor is its 2 and which its
3 is not in the text (Fig. 3 is an image): we take 2 = front-left, 3 = front-right,
and say where that matters.
"""

from __future__ import annotations

import dataclasses
import math
from functools import lru_cache
from pathlib import Path

import numpy as np

from copterlab.airframe import Component, load_airframe, mass_properties
from copterlab.airframe.model import IDX_OMEGA, IDX_POS, IDX_QUAT, IDX_ROTOR, IDX_VEL
from copterlab.airframe.paper_inertia import sai_tun_tricopter_inertia
from copterlab.dynamics import derivative, gear_penetration, pack_params
from copterlab.frames import (
    axis_angle_rotmat,
    euler_to_quat,
    euler_to_rotmat,
    quat_normalize,
    quat_to_euler,
    quat_to_rotmat,
)
from copterlab.papers.claims import Claim
from copterlab.papers.figs import pyplot, save
from copterlab.papers.sources import PAPERS
from copterlab.sim import simulate_open_loop
from copterlab.sim.loop.start import ground_start_state
from copterlab.trim import hover_trim
from copterlab.units import G0

ID = "000"
TITLE, AUTHORS, SEED = PAPERS[ID].title, PAPERS[ID].authors, PAPERS[ID].seed
AIRFRAME = "tricopter-mtu"
N_RANDOM = 200
RNG_SEED = 0
SPEEDS = (50.0, 70.0, 100.0, 150.0, 200.0)  # "the angular velocity is 50 … 70 … 100 … 150
# … 200" (rad/s assumed: the paper gives no unit)
VM_DURATION_S = 10.0
STEP_FRACTION = 0.02  # Fig. 3 strategies: ±2 % rotor speed, +2° tail tilt (ours)
STEP_TILT_DEG = 2.0
STRATEGY_S = 0.5  # flown open loop for the figure
METRIC_S = 0.3  # response read here: ~5 motor time constants, before it tumbles
DOMINANCE = 2.0  # the named axis's body rate at least this times the others

SUMMARY = (
    "The paper models a Y tricopter with a tail servo: rigid-body force, moment and "
    "kinematic equations, a rotation matrix, the inertia of a rectangular fuselage with "
    "three cylindrical motors, the control strategies of Fig. 3, and a 'velocity model' "
    "that predicts the vehicle's position from its rotor speeds, plotted for rotor speeds "
    "of 50 to 200.",
    "Its moment and kinematic equations are right. Two of its three force equations are "
    "not (the v̇ and ẇ gravity terms and one coupling term have the wrong sign), three "
    "entries of its printed rotation matrix differ from the product of its own factors, "
    "and that matrix maps world vectors into the body while the paper applies it to body "
    "forces. Its inertia formulas drop most of the motors' own inertia (a small error "
    "here). Its velocity model divides force by the rotor speed, as if the rotors' "
    "angular velocity were the body's; at the rotor speeds it plots, the real vehicle "
    "(thrust 0.5–9 % of its weight) never leaves the ground.",
)

CAPTIONS = {
    "equations.png": "The paper's equations against copterlab's derivative at 200 random "
                     "states, term by term: largest difference relative to the term's size "
                     "(log scale; ~1e-10 is agreement, 1 or 2 a wrong sign).",
    "inertia.png": "Inertia of the paper's model (rectangular fuselage, three cylindrical "
                   "motors) by its formulas and by copterlab's component model, beside the "
                   "full tricopter-mtu component model.",
    "strategies.png": "Fig. 3's control strategies flown open loop from hover trim on "
                      "tricopter-mtu (rotor-speed commands ±2 %, tail tilt +2°): attitude "
                      "and altitude change over 0.5 s (claims read at 0.3 s, dotted).",
    "velocity_model.png": "The paper's own velocity model (labelled as the paper's, K'' = k l "
                          "/ m) against the full 6-DOF model at the same rotor speeds, from "
                          "rest on the ground.",
}


# ---------------------------------------------------------------------------
@lru_cache(maxsize=1)
def airframe():
    """The paper's vehicle, tricopter-mtu (loaded once)."""
    return load_airframe(AIRFRAME)


@lru_cache(maxsize=1)
def speed_airframe():
    """tricopter-mtu with rotor-speed inputs (propulsion off: first-order motor lag with
    the preset's time constant)."""
    return dataclasses.replace(airframe(), propulsion=None)


def _diag_airframe():
    a = speed_airframe()
    I = np.diag(np.diag(np.array(a.mass.inertia_kg_m2)))
    return dataclasses.replace(a, mass=dataclasses.replace(a.mass, inertia_kg_m2=tuple(
        tuple(float(v) for v in row) for row in I)))


def _random_states(a, rng, *, rotors: bool) -> list[np.ndarray]:
    out = []
    for _ in range(N_RANDOM):
        x = np.zeros(a.n_states)
        x[IDX_POS + 2] = -20.0
        x[IDX_VEL : IDX_VEL + 3] = rng.uniform(-5.0, 5.0, 3)
        x[IDX_QUAT : IDX_QUAT + 4] = euler_to_quat(rng.uniform(-math.pi, math.pi),
                                                   rng.uniform(-1.2, 1.2),
                                                   rng.uniform(-math.pi, math.pi))
        x[IDX_OMEGA : IDX_OMEGA + 3] = rng.uniform(-3.0, 3.0, 3)
        if rotors:
            x[IDX_ROTOR : IDX_ROTOR + a.n_rotors] = rng.uniform(300.0, 900.0, a.n_rotors)
            x[IDX_ROTOR + a.n_rotors] = rng.uniform(-0.5, 0.5)  # tail tilt
        out.append(x)
    return out


def body_acceleration(x: np.ndarray, P: np.ndarray, nu: int, h: float = 1e-6) -> np.ndarray:
    """d/dt (R_wbᵀ v_w), the body-axis acceleration (u̇, v̇, ẇ), from copterlab's
    derivative (its v̇_w and q̇; inputs zero) by central differences."""
    xd = derivative(0.0, x, np.zeros(nu), P)
    q, qd = x[IDX_QUAT : IDX_QUAT + 4], xd[IDX_QUAT : IDX_QUAT + 4]
    v, vd = x[IDX_VEL : IDX_VEL + 3], xd[IDX_VEL : IDX_VEL + 3]
    rp = quat_to_rotmat(quat_normalize(q + h * qd))
    rm = quat_to_rotmat(quat_normalize(q - h * qd))
    return (rp.T @ (v + h * vd) - rm.T @ (v - h * vd)) / (2 * h)


def euler_rates(x: np.ndarray, P: np.ndarray, nu: int, h: float = 1e-6) -> np.ndarray:
    """(φ̇, θ̇, ψ̇) from copterlab's quaternion derivative by central differences."""
    xd = derivative(0.0, x, np.zeros(nu), P)
    q, qd = x[IDX_QUAT : IDX_QUAT + 4], xd[IDX_QUAT : IDX_QUAT + 4]
    ep = quat_to_euler(quat_normalize(q + h * qd))
    em = quat_to_euler(quat_normalize(q - h * qd))
    d = ep - em
    d[2] = (d[2] + math.pi) % (2 * math.pi) - math.pi
    return d / (2 * h)


def rotor_force_body(a, x: np.ndarray) -> np.ndarray:
    """Σ k Ω² n_i (body), written out from the airframe (servo tilt applied)."""
    f = np.zeros(3)
    servo_of = {s.rotor - 1: j for j, s in enumerate(a.servos)}
    for i, r in enumerate(a.rotors):
        n = np.asarray(r.axis, float)
        if i in servo_of:
            s = a.servos[servo_of[i]]
            n = axis_angle_rotmat(np.asarray(s.tilt_axis, float),
                                  x[IDX_ROTOR + a.n_rotors + servo_of[i]]) @ n
        f += r.thrust_coeff * x[IDX_ROTOR + i] ** 2 * n
    return f


def paper_gravity(phi: float, theta: float) -> np.ndarray:
    """Force equations [1]–[3], gravity terms as printed."""
    return -G0 * np.array([math.sin(theta), math.sin(phi) * math.cos(theta),
                           math.cos(phi) * math.cos(theta)])


def paper_coupling(vb: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Force equations [1]–[3], velocity coupling terms as printed:
    (r v − q w, −r u − p w, q u − p v)."""
    u, v, ww = vb
    p, q, r = w
    return np.array([r * v - q * ww, -r * u - p * ww, q * u - p * v])


def _rel(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per component, max |a − b| over samples relative to the term's largest value over
    all samples and components (a component that is zero throughout compares to it)."""
    return np.max(np.abs(a - b), axis=0) / np.max(np.abs(b))


@lru_cache(maxsize=1)
def equation_checks() -> dict:
    """The paper's equations against copterlab's derivative at random states, term by term
    (each relative to the size of copterlab's term)."""
    rng = np.random.default_rng(RNG_SEED)
    a = speed_airframe()
    # gravity: at rest in the air, rotors stopped
    P = pack_params(a, contact=False, drag=False)
    grav_cl, grav_p = [], []
    for x in _random_states(a, rng, rotors=False):
        x[IDX_VEL : IDX_VEL + 3] = 0.0
        x[IDX_OMEGA : IDX_OMEGA + 3] = 0.0
        grav_cl.append(body_acceleration(x, P, a.n_inputs))
        e = quat_to_euler(x[IDX_QUAT : IDX_QUAT + 4])
        grav_p.append(paper_gravity(e[0], e[1]))
    # velocity coupling: no gravity, rotors stopped, moving and turning
    P0 = pack_params(a, contact=False, drag=False, gravity=0.0)
    cpl_cl, cpl_p, cpl_true = [], [], []
    for x in _random_states(a, rng, rotors=False):
        R = quat_to_rotmat(x[IDX_QUAT : IDX_QUAT + 4])
        vb = R.T @ x[IDX_VEL : IDX_VEL + 3]
        w = x[IDX_OMEGA : IDX_OMEGA + 3]
        cpl_cl.append(body_acceleration(x, P0, a.n_inputs))
        cpl_p.append(paper_coupling(vb, w))
        cpl_true.append(-np.cross(w, vb))
    # external force: no gravity, not moving, rotors spinning (tail tilted)
    frc_cl, frc_p = [], []
    for x in _random_states(a, rng, rotors=True):
        x[IDX_VEL : IDX_VEL + 3] = 0.0
        x[IDX_OMEGA : IDX_OMEGA + 3] = 0.0
        frc_cl.append(body_acceleration(x, P0, a.n_inputs))
        frc_p.append(rotor_force_body(a, x) / a.mass_kg)
    # moments: diagonal inertia, rotors stopped, torque-free, random rates
    ad = _diag_airframe()
    Pd = pack_params(ad, contact=False, drag=False)
    ixx, iyy, izz = np.diag(np.array(ad.mass.inertia_kg_m2))
    mom_cl, mom_p = [], []
    kin_cl, kin_p = [], []
    for x in _random_states(ad, rng, rotors=False):
        w = x[IDX_OMEGA : IDX_OMEGA + 3]
        xd = derivative(0.0, x, np.zeros(ad.n_inputs), Pd)
        mom_cl.append(xd[IDX_OMEGA : IDX_OMEGA + 3])
        p, q, r = w
        mom_p.append([(iyy - izz) * q * r / ixx, (izz - ixx) * p * r / iyy,
                      (ixx - iyy) * p * q / izz])
        phi, th, _ = quat_to_euler(x[IDX_QUAT : IDX_QUAT + 4])
        kin_cl.append(euler_rates(x, Pd, ad.n_inputs))
        kin_p.append([p + q * math.sin(phi) * math.tan(th) + r * math.cos(phi) * math.tan(th),
                      q * math.cos(phi) - r * math.sin(phi),
                      (q * math.sin(phi) + r * math.cos(phi)) / math.cos(th)])
    G, Gp = np.array(grav_cl), np.array(grav_p)
    C, Cp, Ct = np.array(cpl_cl), np.array(cpl_p), np.array(cpl_true)
    F, Fp = np.array(frc_cl), np.array(frc_p)
    M, Mp = np.array(mom_cl), np.array(mom_p)
    K, Kp = np.array(kin_cl), np.array(kin_p)
    return {"gravity": _rel(Gp, G), "coupling": _rel(Cp, C), "force": _rel(Fp, F),
            "coupling_vs_minus_omega_cross_v": _rel(Ct, C), "moment": _rel(Mp, M),
            "kinematic": _rel(Kp, K), "gravity_flipped": _rel(-Gp, G),
            "omega_dot_max": float(np.max(np.abs(M)))}


def printed_q(phi: float, theta: float, psi: float) -> np.ndarray:
    """The product matrix Q_xyz as printed."""
    cf, sf, ct, st, cp, sp = (math.cos(phi), math.sin(phi), math.cos(theta),
                              math.sin(theta), math.cos(psi), math.sin(psi))
    return np.array([
        [ct * cp, ct * sp, -st],
        [sf * st * cp - cf * sp, sp * st * sf - cf * cp, sf * ct],
        [cf * ct * cp + st * cp, sp * st * cf - cf * cp, cf * ct]])


def q_factors(phi: float, theta: float, psi: float) -> np.ndarray:
    """Q_φ^x Q_θ^y Q_ψ^z from the paper's three printed factors."""
    cf, sf, ct, st, cp, sp = (math.cos(phi), math.sin(phi), math.cos(theta),
                              math.sin(theta), math.cos(psi), math.sin(psi))
    qx = np.array([[1, 0, 0], [0, cf, sf], [0, -sf, cf]])
    qy = np.array([[ct, 0, -st], [0, 1, 0], [st, 0, ct]])
    qz = np.array([[cp, sp, 0], [-sp, cp, 0], [0, 0, 1]])
    return qx @ qy @ qz


@lru_cache(maxsize=1)
def rotation_checks() -> dict:
    """The paper's rotation matrix at N_RANDOM random attitudes: printed Q against the
    product of its own factors (entries that differ, largest difference), the product
    against R_wbᵀ, and the largest error of a unit body thrust mapped with Q instead of
    R_wb."""
    rng = np.random.default_rng(RNG_SEED + 1)
    ang = np.column_stack([rng.uniform(-math.pi, math.pi, N_RANDOM),
                           rng.uniform(-1.4, 1.4, N_RANDOM),
                           rng.uniform(-math.pi, math.pi, N_RANDOM)])
    printed_vs_product = np.max([np.abs(printed_q(*a) - q_factors(*a)) for a in ang], axis=0)
    product_vs_rwb_t = max(float(np.max(np.abs(q_factors(*a) - euler_to_rotmat(*a).T)))
                           for a in ang)
    # a body force (thrust up the body) mapped with Q, as the paper does, vs with R_wb
    f_b = np.array([0.0, 0.0, -1.0])
    force_err = max(float(np.linalg.norm(q_factors(*a) @ f_b - euler_to_rotmat(*a) @ f_b))
                    for a in ang)
    wrong = [[i + 1, j + 1] for i in range(3) for j in range(3)
             if printed_vs_product[i, j] > 1e-9]
    return {"wrong_entries": wrong, "printed_vs_product_max": float(printed_vs_product.max()),
            "product_vs_rwb_transpose": product_vs_rwb_t, "unit_force_error_max": force_err}


# ---------------------------------------------------------------------------
M_MOTOR = 0.056  # printed: 56 g, 28 mm diameter, 32 mm length
R_MOTOR = 0.014
H_MOTOR = 0.032


def inertia_model() -> dict:
    """The paper's model with tricopter-mtu's geometry (arm l and fuselage a × b: the
    preset's assumptions; the fuselage carries every mass but the motors)."""
    a = airframe()
    l = float(np.hypot(*a.rotors[0].position_m[:2]))
    l = round(l, 3)
    box = next(c for c in a.components if c.kind == "box")
    fa, fb = box.size_m[0], box.size_m[1]
    m_o = a.mass_kg - 3 * M_MOTOR
    parts = [Component("box", "fuselage", m_o, (0.0, 0.0, 0.0), size_m=(fa, fb, 0.0))]
    for az in (180.0, 60.0, -60.0):  # the paper's rotor 1 is the tail
        t = math.radians(az)
        parts.append(Component("cylinder", "motor", M_MOTOR, (l * math.cos(t),
                                                              l * math.sin(t), 0.0),
                               radius_m=R_MOTOR, length_m=H_MOTOR, axis=(0.0, 0.0, 1.0)))
    comp = np.diag(np.array(mass_properties(parts).inertia_kg_m2))
    paper = np.array(sai_tun_tricopter_inertia(M_MOTOR, l, m_o, fa, fb, R_MOTOR, H_MOTOR))
    return {"l": l, "a": fa, "b": fb, "m_o": m_o, "paper": paper, "component": comp,
            "preset": np.diag(np.array(a.mass.inertia_kg_m2)),
            "own_transverse": M_MOTOR * (3 * R_MOTOR**2 + H_MOTOR**2) / 12,
            "own_axial": M_MOTOR * R_MOTOR**2 / 2}


# ---------------------------------------------------------------------------
@lru_cache(maxsize=1)
def speed_trim():
    """Hover trim of :func:`speed_airframe` (rotor speeds in rad/s as the inputs)."""
    return hover_trim(speed_airframe())


def strategy_inputs() -> dict:
    """Rotor-speed and tilt commands of the Fig. 3 strategies, from trim (copterlab
    rotors: 1 front-right = paper 3, 2 front-left = paper 2, 3 tail = paper 1)."""
    t = speed_trim()
    u0 = np.asarray(t.inputs, dtype=float)
    w = u0[:3]
    d = STEP_FRACTION
    out = {}
    u = u0.copy()
    u[:3] = (1 + d) * np.mean(w)
    out["altitude"] = u
    u = u0.copy()
    u[1], u[0] = (1 - d) * w[1], (1 + d) * w[0]  # w2 < w1 < w3 (paper numbering)
    out["roll_ccw"] = u
    u = u0.copy()
    u[1], u[0] = (1 + d) * w[1], (1 - d) * w[0]  # w2 > w1 > w3
    out["roll_cw"] = u
    u = u0.copy()
    u[2] = (1 + d) * w[2]  # front pair equal (as trimmed), tail rotor (paper's 1) faster
    out["pitch"] = u
    u = u0.copy()
    u[3] = u0[3] + math.radians(STEP_TILT_DEG)
    out["yaw"] = u
    return out


@lru_cache(maxsize=1)
def strategies() -> dict:
    """Each Fig. 3 strategy flown open loop from trim at 5 m for STRATEGY_S: time (s), roll,
    pitch and yaw change (deg), altitude change (m), body rates (rad/s), inputs."""
    a = speed_airframe()
    t = speed_trim()
    x0 = t.state(altitude_m=5.0)
    out = {}
    for name, u in strategy_inputs().items():
        res = simulate_open_loop(a, x0, u, STRATEGY_S, log_every=10, contact=False)
        e = res.euler_rad
        d = np.degrees(e - e[0])
        d[:, 2] = np.degrees(np.unwrap(e[:, 2]) - e[0, 2])
        out[name] = {"time_s": res.time_s, "d_roll_deg": d[:, 0], "d_pitch_deg": d[:, 1],
                     "d_yaw_deg": d[:, 2], "d_alt_m": res.altitude_m - res.altitude_m[0],
                     "rates": res.states[:, IDX_OMEGA : IDX_OMEGA + 3], "u": u}
    return out


def _final(s: dict) -> dict:
    """The response at METRIC_S: angle changes (deg), body rates (rad/s), climb (m)."""
    k = int(np.argmin(np.abs(s["time_s"] - METRIC_S)))
    p, q, r = (float(v) for v in s["rates"][k])
    return {"d_roll_deg": float(s["d_roll_deg"][k]), "d_pitch_deg": float(s["d_pitch_deg"][k]),
            "d_yaw_deg": float(s["d_yaw_deg"][k]), "p_rad_s": p, "q_rad_s": q, "r_rad_s": r,
            "d_alt_m": float(s["d_alt_m"][k])}


# ---------------------------------------------------------------------------
def paper_k2() -> float:
    """K'' of the paper's v² = K''(w1² + w2² + w3²): its derivation V = F/(m w) with
    w = v/r gives v² = F r / m, so K'' = k r / m (rotor coefficient k, arm r = l)."""
    a = airframe()
    return a.rotors[0].thrust_coeff * inertia_model()["l"] / a.mass_kg


def paper_velocity_model(t: np.ndarray, *, speed: float | None = None,
                         accel: float | None = None) -> np.ndarray:
    """The paper's position (each of x, y, z: its V_x = V_y = V_z = sqrt(K''Σw²)) from
    rest at t = 0: case 1 constant rotor speed ``speed``; case 2 rotor speed ``accel``·t.
    THE PAPER'S MODEL, not physics."""
    k2 = paper_k2()
    if speed is not None:
        return math.sqrt(k2 * 3 * speed**2) * t
    return math.sqrt(3 * k2) * accel * t**2 / 2


def _ground_state(a, trim, speed: float) -> np.ndarray:
    x = ground_start_state(a, trim)
    x[IDX_ROTOR : IDX_ROTOR + a.n_rotors] = speed
    return x


@lru_cache(maxsize=1)
def six_dof_runs() -> dict:
    """The full model from rest on its landing gear: case 1 rotor speeds held at w;
    case 2 rotor-speed commands α t (capped at the rotors' maximum)."""
    a = speed_airframe()
    trim = speed_trim()
    P = pack_params(a)
    w_max = min(r.speed_max_rad_s for r in a.rotors)
    w_hover = math.sqrt(a.mass_kg * G0 / sum(r.thrust_coeff for r in a.rotors))
    tilt = float(trim.inputs[3])
    out = {"w_hover": w_hover, "case1": {}, "case2": {}}
    for w in SPEEDS:
        u = np.array([w, w, w, tilt])
        res = simulate_open_loop(a, _ground_state(a, trim, w), u, VM_DURATION_S, log_every=20)
        pen = np.array([gear_penetration(x, P) for x in res.states])
        out["case1"][w] = {"time_s": res.time_s, "alt_m": res.altitude_m - res.altitude_m[0],
                           "airborne": bool(np.any(pen < 0.0)),
                           "thrust_to_weight": 3 * a.rotors[0].thrust_coeff * w**2
                           / (a.mass_kg * G0)}
    dt = 1e-3
    for alpha in SPEEDS:
        n = int(round((w_hover / alpha + 1.0) / dt))
        dur = n * dt
        t = np.arange(n) * dt
        U = np.empty((n, 4))
        U[:, :3] = np.minimum(alpha * t, w_max)[:, None]
        U[:, 3] = tilt
        res = simulate_open_loop(a, _ground_state(a, trim, 0.0), U, dur, dt, log_every=10)
        pen = np.array([gear_penetration(x, P) for x in res.states])
        up = np.flatnonzero(pen < 0.0)
        out["case2"][alpha] = {"time_s": res.time_s,
                               "alt_m": res.altitude_m - res.altitude_m[0],
                               "liftoff_s": float(res.time_s[up[0]]) if up.size else None}
    return out


# ---------------------------------------------------------------------------
def claims() -> list[Claim]:
    """The paper's claims against copterlab: force, moment and kinematic equations, the
    rotation matrix, inertia formulas, the control strategies of Fig. 3 and the velocity
    model."""
    out: list[Claim] = []
    ec = equation_checks()
    tol = 1e-6
    printed = ("u̇ = r v − q w − g sin θ + F_x/m", "v̇ = −r u − p w − g sin φ cos θ + F_y/m",
               "ẇ = q u − p v − g cos φ cos θ + F_z/m")
    correct = ("u̇ = r v − q w − g sin θ + F_x/m", "v̇ = p w − r u + g sin φ cos θ + F_y/m",
               "ẇ = q u − p v + g cos φ cos θ + F_z/m")
    for k in range(3):
        terms = {"coupling": float(ec["coupling"][k]), "gravity": float(ec["gravity"][k]),
                 "force": float(ec["force"][k])}
        bad = [t for t, v in terms.items() if v > tol]
        out.append(Claim(
            f"force_eq{k + 1}", f"Force equation [{k + 1}]: {printed[k]} (body FRD axes).",
            printed[k], {**{f"{t}_rel_diff": v for t, v in terms.items()},
                         "correct": correct[k]}, "", not bad,
            f"copterlab's body-axis acceleration d/dt(R_wbᵀ v_w) from its derivative (v̇_w and "
            f"q̇, central differences) at {N_RANDOM} random states, one term at a time: "
            "gravity (at rest), velocity coupling (gravity off, moving and turning), and "
            "rotor force (gravity off, at rest, rotors spinning, tail tilted). Each value is "
            "the largest difference relative to the term's size: ~1e-10 agrees, 2 is a sign "
            "error. " + ("All three terms agree." if not bad else
                         f"Wrong: {', '.join(bad)} — with gravity along +z (down) in FRD the "
                         "body components are g(−sin θ, sin φ cos θ, cos φ cos θ), and the "
                         "coupling is −ω × v = (r v − q w, p w − r u, q u − p v). The first "
                         "equation is right, so the sign errors are not a z-up convention.")))
    out.append(Claim(
        "moment_equations", "Moment equations [1]–[3]: ṗ = (I_yy − I_zz) q r / I_xx + L/I_xx, "
        "q̇ = (I_zz − I_xx) p r / I_yy + M/I_yy, ṙ = (I_xx − I_yy) p q / I_zz + N/I_zz.",
        "as printed", {"rel_diff": ec["moment"].tolist()}, "",
        bool(np.all(ec["moment"] < tol)),
        "copterlab's derivative with tricopter-mtu's inertia made diagonal (as the equations "
        "assume), rotors stopped, torque-free, at random body rates: ω̇ equals the printed "
        "coupling terms on every axis. (copterlab also has products of inertia and rotor "
        "gyroscopic torques, which the paper leaves out.)"))
    out.append(Claim(
        "kinematic_equations", "Kinematic equations [1]–[3]: φ̇ = p + q sin φ tan θ + r cos φ "
        "tan θ, θ̇ = q cos φ − r sin φ, ψ̇ = (q sin φ + r cos φ) sec θ.", "as printed",
        {"rel_diff": ec["kinematic"].tolist()}, "", bool(np.all(ec["kinematic"] < tol)),
        "ZYX Euler-angle rates from copterlab's quaternion derivative q̇ = ½ q ⊗ (0, ω) "
        "(central differences of quat_to_euler) at random states: equal to the printed "
        "equations."))
    out.append(Claim(
        "rotational_tau_equals_i_wdot", "'Rotational': τ = I ẇ (Euler's equation for the "
        "rigid body in the body frame).", 0.0, ec["omega_dot_max"], "rad/s²", False,
        "With no torque τ = I ẇ gives ẇ = 0; copterlab's torque-free body at the same random "
        f"rates (|ω| ≤ 3 rad/s per axis) reaches |ω̇| = {ec['omega_dot_max']:.2f} rad/s²: "
        "the ω × I ω term, which the paper's own moment equations above do contain, is "
        "missing here."))

    rc = rotation_checks()
    out.append(Claim(
        "rotation_matrix_entries", "Q_xyz = Q_φ^x Q_θ^y Q_ψ^z, product written out.",
        "printed product", {"wrong_entries": rc["wrong_entries"],
                            "max_abs_diff": rc["printed_vs_product_max"]}, "",
        not rc["wrong_entries"],
        "The printed product against the product of the paper's own three printed factors "
        "at random angles. Entries (2,2), (3,1), (3,2) should read sφ sθ sψ + cφ cψ, "
        "cφ sθ cψ + sφ sψ and cφ sθ sψ − sφ cψ."))
    out.append(Claim(
        "rotation_matrix_use", "m V̇_G = Q_xyz (f_B)_ext + [0 0 −mg]: Q maps the body forces "
        "into the earth frame.", "Q (f_B)",
        {"Q_equals_R_wb_transpose_to": rc["product_vs_rwb_transpose"],
         "unit_body_force_error_max": rc["unit_force_error_max"]}, "N per N", False,
        "The product of its factors equals copterlab's R_wbᵀ (frames.euler_to_rotmat "
        f"transposed, to {rc['product_vs_rwb_transpose']:.0e}): it maps earth vectors into "
        "the body, so applied to a body force it must be transposed. A unit thrust along "
        "body −z comes out up to "
        f"{rc['unit_force_error_max']:.2f} N wrong at random attitudes. Its gravity "
        "[0 0 −mg] also points up in an earth frame whose z is down."))

    im = inertia_model()
    miss = im["component"] - im["paper"]
    expect = np.array([2 * im["own_transverse"], 3 * im["own_transverse"], 3 * im["own_axial"]])
    for k, (ax, text) in enumerate((("x", "3/2 m l² + 1/12 m_o b² + 1/12 m (3 r² + h²)"),
                                    ("y", "3/2 m l² + 1/12 m_o a²"),
                                    ("z", "1/12 m_o (a² + b²) + 3 m l²"))):
        out.append(Claim(
            f"inertia_{ax}{ax}", f"Moment of inertia: I_{ax}{ax} = {text} (rectangular "
            "fuselage, three cylindrical motors, arms neglected).", float(im["paper"][k]),
            float(im["component"][k]), "kg·m²",
            bool(abs(miss[k]) <= 1e-9 * im["component"][k]),
            f"Both with tricopter-mtu's geometry (l = {im['l']} m, fuselage {im['a']} × "
            f"{im['b']} m carrying all but the motors, m_o = {im['m_o']:.4f} kg; motors as "
            f"printed, 56 g, 28 × 32 mm): copterlab's component model is {miss[k]:.3e} "
            f"larger ({miss[k] / im['component'][k]:.2%}), exactly "
            + ("two motors' own transverse inertia" if k == 0 else
               "three motors' own transverse inertia" if k == 1 else
               "three motors' own axial inertia m r²/2")
            + f" ({expect[k]:.3e}), which the formula drops. Small here; the full component "
            f"model of the preset (arms, battery, ESCs) gives {im['preset'][k]:.5f}."))

    st = strategies()
    fin = {k: _final(v) for k, v in st.items()}
    u = strategy_inputs()
    w0 = np.asarray(speed_trim().inputs[:3])

    def dominant(f: dict, key: str) -> bool:
        others = [abs(f[k]) for k in ("p_rad_s", "q_rad_s", "r_rad_s") if k != key]
        return abs(f[key]) > DOMINANCE * max(others)

    fa = fin["altitude"]
    out.append(Claim(
        "strategy_altitude", "Fig. 3(a): with w1 = w2 = w3, increasing the speed of each "
        "rotor increases the altitude.", "climbs", fa, "deg, rad/s, m",
        fa["d_alt_m"] > 0 and max(abs(fa[k]) for k in ("d_roll_deg", "d_pitch_deg",
                                                        "d_yaw_deg")) < 2.0,
        f"All three rotor-speed commands set to {1 + STEP_FRACTION:g} × the trim mean "
        f"({u['altitude'][0]:.1f} rad/s) from hover trim at 5 m, open loop on tricopter-mtu "
        f"with rotor-speed inputs (motor lag 0.06 s), read at {METRIC_S:g} s: it climbs "
        f"{100 * fa['d_alt_m']:.1f} cm with under 2° of rotation. It does start to roll "
        f"({fa['p_rad_s']:+.2f} rad/s): a tricopter's trim speeds are not equal (here "
        f"{w0[0]:.1f}, {w0[1]:.1f}, {w0[2]:.1f} rad/s: the tail's tilt and side force), so "
        "w1 = w2 = w3 holds only approximately."))
    for name, label, sign in (("roll_ccw", "w2 < w1 < w3 (CCW roll)", -1.0),
                              ("roll_cw", "w2 > w1 > w3 (CW roll)", 1.0)):
        f = fin[name]
        ws = u[name][:3]
        order_ok = (ws[1] < ws[2] < ws[0]) if sign < 0 else (ws[1] > ws[2] > ws[0])
        out.append(Claim(
            f"strategy_{name}", f"Fig. 3(b): given the same rotor-1 (tail) speed, {label}.",
            "CCW roll" if sign < 0 else "CW roll", f, "deg, rad/s, m",
            order_ok and dominant(f, "p_rad_s") and f["p_rad_s"] * sign > 0,
            f"Front rotors at ∓{STEP_FRACTION:.0%} of trim (paper's w2 = front-left, w3 = "
            "front-right, our assumption), tail at trim: "
            f"{'w2 < w1 < w3' if sign < 0 else 'w2 > w1 > w3'} holds ({ws[1]:.1f}, {ws[2]:.1f}, "
            f"{ws[0]:.1f} rad/s). At {METRIC_S:g} s the roll rate ({f['p_rad_s']:+.2f} rad/s) "
            f"is at least {DOMINANCE:g} times the pitch and yaw rates and its sign is "
            f"{'negative (left side down)' if sign < 0 else 'positive (right side down)'}: "
            f"{'counter-clockwise' if sign < 0 else 'clockwise'} seen from behind, as labelled "
            "if the figure is seen from behind; with the other front rotor as w2, both labels "
            "swap."))
    fp = fin["pitch"]
    out.append(Claim(
        "strategy_pitch", "Fig. 3(c): given the same speed of the two front rotors, varying "
        "rotor 1 (the tail) gives pitch control.", "pitch", fp, "deg, rad/s, m",
        dominant(fp, "q_rad_s"),
        f"Tail rotor command +{STEP_FRACTION:.0%} of trim, front pair as trimmed "
        f"({w0[0]:.1f}, {w0[1]:.1f} rad/s: equal to 0.6 %): at {METRIC_S:g} s the nose pitches "
        f"{'down' if fp['q_rad_s'] < 0 else 'up'} ({fp['q_rad_s']:+.2f} rad/s, "
        f"{fp['d_pitch_deg']:+.1f}°), at least {DOMINANCE:g} times the other rates; the faster "
        "tail's larger side force and reaction also start a roll and a yaw, which the tilt "
        "and bank would trim."))
    fy = fin["yaw"]
    out.append(Claim(
        "strategy_yaw", "Fig. 3(d): the tail tilt angle (with the rotors' reaction torque) "
        "gives yaw control.", "yaw", fy, "deg, rad/s", dominant(fy, "r_rad_s"),
        f"Tail servo command +{STEP_TILT_DEG:g}° from its trim tilt, speeds as trimmed: at "
        f"{METRIC_S:g} s the yaw rate is {fy['r_rad_s']:+.2f} rad/s ({fy['d_yaw_deg']:+.1f}°). "
        f"Tilting the spinning tail rotor also pitches the body ({fy['q_rad_s']:+.2f} rad/s: "
        "the gyroscopic reaction J_r Ω α̇ of the tilt, in copterlab's model), and the tilt's "
        "side force rolls it; a controller (or the trim's bank) takes those out."))

    v6 = six_dof_runs()
    k2 = paper_k2()
    tt = np.array([VM_DURATION_S])
    case1 = {f"{w:g}": {"paper_position_at_10s_m": float(paper_velocity_model(tt, speed=w)[0]),
                        "thrust_to_weight": v6["case1"][w]["thrust_to_weight"],
                        "leaves_ground": v6["case1"][w]["airborne"],
                        "max_altitude_change_m": float(np.max(v6["case1"][w]["alt_m"]))}
             for w in SPEEDS}
    out.append(Claim(
        "velocity_model_case1", "Case 1 (Fig. 6): at constant rotor speed (50, 70, 100, 150, "
        "200) with zero acceleration the tricopter moves with v = sqrt(K'' Σ w²) along x, y "
        "and z (position ∝ t).", "moves at every speed", case1, "m, –",
        any(c["leaves_ground"] for c in case1.values()),
        f"THE PAPER'S MODEL, labelled as such: v² = K'' (w1² + w2² + w3²) with K'' = k l / m "
        f"= {k2:.3e} m²/rad² from its own derivation (the paper prints no value), each of "
        "V_x, V_y, V_z equal to v. Beside it the full 6-DOF model of tricopter-mtu from rest "
        f"on its landing gear with all rotors held at the same speeds for {VM_DURATION_S:g} s: "
        "thrust is 0.5–9 % of the weight, the gear never unloads, the vehicle does not leave "
        f"the ground (hover needs {v6['w_hover']:.0f} rad/s)."))
    case2 = {f"{a_:g}": {"paper_position_at_liftoff_m":
                         None if v6["case2"][a_]["liftoff_s"] is None else
                         float(paper_velocity_model(np.array([v6["case2"][a_]["liftoff_s"]]),
                                                    accel=a_)[0]),
                         "liftoff_s": v6["case2"][a_]["liftoff_s"],
                         "hover_speed_over_alpha_s": v6["w_hover"] / a_} for a_ in SPEEDS}
    out.append(Claim(
        "velocity_model_case2", "Case 2 (Fig. 7): with the motors at constant angular "
        "acceleration (50) the position grows with time from the start.",
        "moves from t = 0", case2, "s, m",
        all(c["liftoff_s"] is not None and c["liftoff_s"] < 0.05 for c in case2.values()),
        "The paper's model (as above, w = α t) moves from t = 0 as t². The 6-DOF model with "
        "rotor-speed commands α t (α = 50 as printed, and the case-1 values 70–200 as further "
        "rates) stays on its gear until the thrust exceeds the weight, at about w_hover / α "
        "(plus the motor lag); after lift-off, open loop, it also starts to tumble, which "
        "the paper's model cannot show."))
    xt = speed_trim().state(altitude_m=5.0)
    xd = derivative(0.0, xt, np.asarray(speed_trim().inputs, float),
                    pack_params(speed_airframe(), contact=False))
    hover_rate = float(np.linalg.norm(xt[IDX_OMEGA : IDX_OMEGA + 3])
                       + np.linalg.norm(xd[IDX_OMEGA : IDX_OMEGA + 3]))
    out.append(Claim(
        "velocity_model_derivation", "Velocity model: F = m a + m v w, so V = (F − m a)/(m w), "
        "and with a = 0, V = F/(m w), w the motors' angular velocity.", "V = F / (m w)",
        {"body_rate_at_hover_rad_s": hover_rate, "rotor_speed_at_hover_rad_s": v6["w_hover"],
         "direction_cosines_sum_of_squares": 3 * math.cos(math.radians(45.0)) ** 2}, "rad/s, –",
        False,
        "In the Newton–Euler equation the term is ω × m v with ω the BODY's angular "
        "velocity (a cross product, not a product). At hover copterlab's body rate (and its "
        f"rate of change, {hover_rate:.0e} together) is zero "
        f"while the rotors turn at {v6['w_hover']:.0f} rad/s: the term vanishes, and F = m a "
        "with F the sum of thrust and weight says nothing about the velocity. Dividing by "
        "the rotor speed has no physical basis. Its direction cosines a = b = c = 45° are "
        "not those of any direction either: cos² a + cos² b + cos² c = 1.5, not 1."))
    return out


# ---------------------------------------------------------------------------
def figures(out_dir: str | Path) -> list[Path]:
    """Draw the page's figures (the CAPTIONS) as PNG files into ``out_dir``; returns their paths."""
    out = Path(out_dir)
    plt = pyplot()
    paths = []

    ec = equation_checks()
    labels, vals = [], []
    for k, n in enumerate(("u̇", "v̇", "ẇ")):
        for term in ("coupling", "gravity", "force"):
            labels.append(f"{n} {term}")
            vals.append(float(ec[term][k]))
    for k, n in enumerate(("ṗ", "q̇", "ṙ")):
        labels.append(f"{n} coupling")
        vals.append(float(ec["moment"][k]))
    for k, n in enumerate(("φ̇", "θ̇", "ψ̇")):
        labels.append(f"{n} kinematics")
        vals.append(float(ec["kinematic"][k]))
    fig, ax = plt.subplots(figsize=(8, 5))
    colors = ["tab:red" if v > 1e-6 else "tab:green" for v in vals]
    ax.barh(labels, [max(v, 1e-16) for v in vals], color=colors)
    ax.set_xscale("log")
    ax.invert_yaxis()
    ax.set_xlabel("largest |paper − copterlab| / |copterlab term|")
    ax.grid(True, axis="x", alpha=0.3)
    paths.append(save(plt, fig, out / "equations.png"))

    im = inertia_model()
    fig, ax = plt.subplots(figsize=(7, 3.8))
    x = np.arange(3)
    for j, (lab, v) in enumerate((("paper's formulas", im["paper"]),
                                  ("component model, same parts", im["component"]),
                                  ("tricopter-mtu full component model", im["preset"]))):
        ax.bar(x + (j - 1) * 0.27, v, 0.27, label=lab)
    ax.set_xticks(x, ["Ixx", "Iyy", "Izz"])
    ax.set_ylabel("kg·m²")
    ax.legend(fontsize=8)
    ax.grid(True, axis="y", alpha=0.3)
    paths.append(save(plt, fig, out / "inertia.png"))

    st = strategies()
    fig, axes = plt.subplots(1, 5, figsize=(15, 3.4), sharey=False)
    for ax, (name, s) in zip(axes, st.items(), strict=True):
        for key, lab in (("d_roll_deg", "Δroll"), ("d_pitch_deg", "Δpitch"),
                         ("d_yaw_deg", "Δyaw")):
            ax.plot(s["time_s"], s[key], label=f"{lab} (deg)")
        ax.plot(s["time_s"], 10 * s["d_alt_m"], "k--", label="Δaltitude × 10 (m)")
        ax.axvline(METRIC_S, color="0.5", ls=":", lw=0.8)
        ax.set_title(name)
        ax.set_xlabel("time (s)")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7)
    paths.append(save(plt, fig, out / "strategies.png"))

    v6 = six_dof_runs()
    fig, axes = plt.subplots(1, 3, figsize=(14, 3.8))
    t = np.linspace(0.0, VM_DURATION_S, 200)
    for w in SPEEDS:
        axes[0].plot(t, paper_velocity_model(t, speed=w), label=f"w = {w:g}")
    axes[0].set_title("paper's model, case 1: x = y = z (m)")
    for a_ in SPEEDS:
        tc = v6["case2"][a_]["time_s"]
        axes[1].plot(tc, paper_velocity_model(tc, accel=a_), label=f"α = {a_:g}")
        axes[2].plot(tc, v6["case2"][a_]["alt_m"], label=f"α = {a_:g}")
    for w in SPEEDS:
        c = v6["case1"][w]
        axes[2].plot(c["time_s"], c["alt_m"], "k:", lw=0.8)
    axes[1].set_title("paper's model, case 2: x = y = z (m)")
    axes[2].set_title("6-DOF altitude (m): case 2, case 1 dotted")
    axes[2].set_ylim(-0.01, 0.5)
    for ax in axes:
        ax.set_xlabel("time (s)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    paths.append(save(plt, fig, out / "velocity_model.png"))
    return paths
