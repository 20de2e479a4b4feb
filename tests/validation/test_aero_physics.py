"""Rotor and body aerodynamics (copterlab.aero) against closed forms and independent
solutions: the static point, thrust against climb speed (blade-element momentum theory),
the vortex-ring region against Young's measured curve, heave damping and its momentum
bound, translational lift (Glauert), rotor drag and flapping, ground effect
(Cheeseman–Bennett, and the image sum for multirotors), body drag, the propeller table,
RotorPy's lumped formulas, the power balance with aerodynamics on, and model = "off"
against known answers of the model before aerodynamics."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

from copterlab.aero import (
    A_C,
    A_T0,
    A_THETA,
    bem_inflow_state,
    inflow_regime,
    rotor_aero,
)
from copterlab.airframe import load_airframe
from copterlab.airframe.model import IDX_OMEGA, IDX_POS, IDX_QUAT, IDX_ROTOR, IDX_VEL, Aero
from copterlab.dynamics import (
    P_DRAG_ANG,
    P_ESC_BRAKE,
    P_ESC_ETA,
    P_ESC_ILIM,
    P_ESC_PWM,
    P_I0,
    P_KT,
    P_RM,
    RA_CLIMB,
    RA_DEFICIT,
    RA_HOVER_INDUCED,
    RA_INFLOW,
    RA_THRUST,
    RA_TORQUE,
    RA_VRS,
    aero_base,
    derivative,
    pack_params,
    rotor_air_states,
    supply_voltage,
)
from copterlab.propulsion import esc_currents
from copterlab.trim import hover_trim
from copterlab.units import RHO_SEA_LEVEL as RHO

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="module")
def tri():
    return load_airframe("tricopter")


@pytest.fixture(scope="module")
def quad():
    return load_airframe("quad-x-f450")


def rotor(af):
    """Blade constants of an airframe's bem model in rotor-coefficient form."""
    a = af.aero
    R = a.rotor_radius_m
    return dict(R=R, A=math.pi * R * R, sa=a.solidity * a.lift_slope_per_rad,
                th=a.pitch_75_rad - a.zero_lift_angle_rad,  # the aerodynamic pitch
                scd0=a.solidity * a.profile_drag_coeff,
                flap=a.flapping_rad_per_advance_ratio, k=af.rotors[0].thrust_coeff,
                b=af.rotors[0].torque_coeff)


def loads(af, P, om, v_body, z=1e3, n=(0.0, 0.0, -1.0), i=0):
    """rotor_aero of rotor i at hub air velocity v (body)."""
    r = af.rotors[i]
    return rotor_aero(P, aero_base(P), i, r.thrust_coeff, r.torque_coeff, om, *n, *v_body, z)


# --- independent closed forms (rotor coefficients: λ = v/ΩR, C_T = T/ρA(ΩR)²) ---------
def ct_axial(c, lam_c, g=1.0):
    """Axial flight at fixed Ω: C_T = (σa/2)(θ/3 − λ/2), λ = λ_c + g λ_i,
    λ_i (λ_c + λ_i) = C_T/2 (normal working state), solved as a quadratic in λ_i."""
    half = c["sa"] / 2
    # 2 λ_i² + (2 λ_c + g σa/4) λ_i − (σa/2)(θ/3 − λ_c/2) = 0
    qa, qb, qc = 2.0, 2.0 * lam_c + g * half / 2, -half * (c["th"] / 3 - lam_c / 2)
    li = (-qb + math.sqrt(qb * qb - 4 * qa * qc)) / (2 * qa)
    return half * (c["th"] / 3 - (lam_c + g * li) / 2), li


def glauert(c, mu, lam_c=0.0):
    """Edgewise flight at fixed Ω: C_T = (σa/2)(θ (1/3 + μ²/2) − λ/2),
    λ_i = C_T / (2 √(μ² + λ²)), λ = λ_c + λ_i, solved with brentq."""
    half = c["sa"] / 2

    def ct(li):
        return half * (c["th"] * (1 / 3 + mu * mu / 2) - (lam_c + li) / 2)

    li = brentq(lambda li: 2 * li * math.hypot(mu, lam_c + li) - ct(li), 1e-9, 1.0,
                xtol=1e-16, rtol=1e-15)
    return ct(li), li


# ---------------------------------------------------------------------------
# the rotors when derivative_before_aero.npz was recorded, where a preset's propeller has
# changed since (issue 29: the quads' representative C_T 0.11, C_P 0.045 10x4.5 became the
# APC 10x4.7SF's numbers; the tricopter's 8x4.5 became the measured APC SF 8-inch
# neighbours' and its motor 1300 -> 1200 KV): k, b, the loader's speed_max and the
# first-order time constant, as that preset loaded
RECORDED_ROTORS = {"quad-x-f450": (1.4207049826994428e-05, 2.349511529345309e-07,
                                   920.4103212584374, None),
                   "tricopter": (5.819207609136916e-06, 7.698879379358705e-08,
                                 1432.9455246021507, 0.10)}


def test_model_off_is_the_model_before_aerodynamics():
    """Known answers of the derivative at commit 7cc635b (before copterlab.aero), airborne
    states with first-order motors and wind: model = "off" gives them bit for bit."""
    ref = np.load(DATA / "derivative_before_aero.npz")
    for name in ("tricopter", "quad-x-f450", "tricopter-yang2014"):
        a = dataclasses.replace(load_airframe(name), propulsion=None, aero=Aero())
        if name in RECORDED_ROTORS:  # its propeller numbers have changed since
            k, b, wmax, tau = RECORDED_ROTORS[name]
            a = dataclasses.replace(a, rotors=tuple(
                dataclasses.replace(r, thrust_coeff=k, torque_coeff=b, speed_max_rad_s=wmax,
                                    time_constant_s=r.time_constant_s if tau is None else tau)
                for r in a.rotors))
        for x, u, wind, xd in zip(ref[f"{name}/x"], ref[f"{name}/u"], ref[f"{name}/wind"],
                                  ref[f"{name}/xdot"], strict=True):
            got = derivative(0.0, x, u, pack_params(a, wind_ned_m_s=tuple(wind)))
            assert got.tobytes() == xd.tobytes(), name


@pytest.mark.parametrize("name", ["tricopter", "quad-x-f450", "tricopter-yang2014"])
def test_static_point_is_k_and_b(name):
    af = load_airframe(name)
    P = pack_params(af, contact=False)
    for om in (300.0, 900.0):
        T, Q, *extra = loads(af, P, om, (0.0, 0.0, 0.0))
        assert T == pytest.approx(af.rotors[0].thrust_coeff * om * om, rel=1e-14)
        assert Q == pytest.approx(af.rotors[0].torque_coeff * om * om, rel=1e-14)
        assert extra == [0.0] * 6


def test_thrust_against_climb_speed_is_the_blade_element_closed_form(tri):
    """Through the full derivative (level, high up, vertical velocity): every rotor's
    thrust is the closed form outside the vortex-ring model's region (the normal
    working state), lower inside it (the ring state's loss; tests/validation/
    test_aero_inflow.py checks the model), and the region is flagged."""
    c = rotor(tri)
    t = hover_trim(tri)
    P = pack_params(tri, contact=False)
    om = np.array(t.rotor_speeds_rad_s)
    scale = c["k"] / P[aero_base(P) + A_T0]
    assert scale == pytest.approx(1.0, rel=1e-14)
    v_h = math.sqrt(tri.rotors[0].thrust_coeff * om[0] ** 2 / (2 * RHO * c["A"]))
    regimes = set()
    for climb in np.linspace(-1.9 * v_h, 1.5 * v_h, 40):
        x = t.state(altitude_m=100.0)
        x[IDX_QUAT : IDX_QUAT + 4] = (1.0, 0.0, 0.0, 0.0)
        x[IDX_ROTOR + 3] = 0.0  # tail servo centred: every axis vertical
        x[IDX_VEL + 2] = -climb
        ra = rotor_air_states(x, P)
        for i in range(3):
            U = om[i] * c["R"]
            ct, _ = ct_axial(c, climb / U)
            assert ra[i, RA_CLIMB] == pytest.approx(climb, abs=1e-12)
            closed = scale * ct * RHO * c["A"] * U * U
            if ra[i, RA_VRS] == 0.0:
                assert ra[i, RA_THRUST] == pytest.approx(closed, rel=1e-11, abs=1e-12)
            elif ra[i, RA_CLIMB] > -1.5 * ra[i, RA_HOVER_INDUCED]:
                # the ring state proper: more induced velocity than the normal working
                # state at the same thrust, so less thrust at this Ω (below −1.55 v_h
                # Leishman's curve falls under that state's, towards the windmill brake)
                assert ra[i, RA_THRUST] < closed
        reg = inflow_regime(ra[0, RA_CLIMB], ra[0, RA_HOVER_INDUCED])
        regimes.add(reg)
        ratio = ra[0, RA_CLIMB] / ra[0, RA_HOVER_INDUCED]
        assert (reg == "vortex ring") == (-2.0 < ratio < -0.25)
        # axial flow: the model's region is exactly the flagged one
        assert (ra[0, RA_VRS] > 0.0) == (reg == "vortex ring")
    assert regimes == {"normal", "vortex ring"}
    # the thrust stays finite and continuous through it (test_aero_inflow.py)
    assert inflow_regime(-2.5, 1.0) == "windmill brake"


def test_vortex_ring_inflow_against_youngs_measured_curve(tri):
    """Descending at fixed Ω, the induced velocity over the hover value at the same
    thrust, w/v_h, against Young's fit to flight and wind-tunnel data (Leishman,
    Principles of Helicopter Aerodynamics, ch. 2; κ = 1, and the ε x/2 that makes it
    meet momentum theory at x = −2): momentum theory's normal working state above
    V_c = −0.25 v_h, the curve itself from −0.6 v_h down to −2 v_h, between the two in
    the blend. (It was the normal working state continued: 12 % from the curve.)"""
    c = rotor(tri)
    P = pack_params(tri, contact=False)
    ab = aero_base(P)
    om = 918.0
    U = om * c["R"]
    k1, k2, k3, k4 = -1.125, -1.372, -1.718, -0.655
    eps = k1 * -2 + k2 * 4 + k3 * -8 + k4 * 16
    n_curve = 0
    for climb in np.linspace(-20.0, 0.0, 41):
        T, *_ = loads(tri, P, om, (0.0, 0.0, -climb))
        w, v, lam = bem_inflow_state(U, climb, 0.0, 0.0, P[ab + A_C], P[ab + A_THETA])
        v_h = math.sqrt(T / (2 * RHO * c["A"]))
        x = climb / v_h
        y = w / v_h
        young = 1 + (k1 + eps / 2) * x + k2 * x**2 + k3 * x**3 + k4 * x**4
        if x >= -0.25:
            assert y == pytest.approx(-x / 2 + math.sqrt(x * x / 4 + 1), rel=1e-9)
        elif x <= -2.0:
            assert y == pytest.approx(-x / 2 - math.sqrt(x * x / 4 - 1), rel=1e-9)
        elif x <= -0.6:
            n_curve += 1
            assert lam == 1.0
            assert y == pytest.approx(young, rel=1e-6)
        else:
            assert -x / 2 + math.sqrt(x * x / 4 + 1) < y < young
    assert n_curve >= 5


def test_heave_damping_closed_form_and_momentum_bound(tri):
    """dT/dV_c at hover, fixed Ω: −ρA ΩR · 2σaλ_i/(16λ_i + σa); it tends to the momentum
    bound T/v_h as the solidity grows."""
    c = rotor(tri)
    om = 918.0
    P = pack_params(tri, contact=False)
    h = 1e-4
    dT = (loads(tri, P, om, (0, 0, -h))[0] - loads(tri, P, om, (0, 0, h))[0]) / (2 * h)
    lam = math.sqrt(ct_axial(c, 0.0)[0] / 2)
    closed = -RHO * c["A"] * om * c["R"] * 2 * c["sa"] * lam / (16 * lam + c["sa"])
    assert dT == pytest.approx(closed, rel=1e-7)
    ratios = []
    for f in (1.0, 10.0, 100.0, 1e4):
        a = dataclasses.replace(tri, aero=dataclasses.replace(tri.aero,
                                                              solidity=f * tri.aero.solidity))
        Pf = pack_params(a, contact=False)
        # the model's own thrust (the loads are scaled to the rotor's static k Ω²)
        s = tri.rotors[0].thrust_coeff / Pf[aero_base(Pf) + A_T0]
        T0 = loads(a, Pf, om, (0, 0, 0))[0] / s
        d = (loads(a, Pf, om, (0, 0, -h))[0] - loads(a, Pf, om, (0, 0, h))[0]) / (2 * h * s)
        v_h = math.sqrt(T0 / (2 * RHO * c["A"]))
        ratios.append(-d * v_h / T0)
    assert all(b > a for a, b in zip(ratios, ratios[1:], strict=False))
    assert ratios[0] < 0.5 and ratios[-1] == pytest.approx(1.0, rel=2e-3)


def test_translational_lift_is_glauerts(tri):
    """Edgewise flow at fixed Ω against an independent solution of the same equations;
    the thrust gain at 2 and 5 m/s is the issue's 1–1.3 % and 5.6–7.5 %."""
    c = rotor(tri)
    P = pack_params(tri, contact=False)
    om = 918.0
    U = om * c["R"]
    T0 = loads(tri, P, om, (0, 0, 0))[0]
    gain = {}
    for v in (0.5, 2.0, 5.0, 10.0):
        T = loads(tri, P, om, (v, 0.0, 0.0))[0]
        ct, _ = glauert(c, v / U)
        assert T == pytest.approx(ct * RHO * c["A"] * U * U, rel=1e-11)
        gain[v] = T / T0 - 1
    assert 0.056 <= gain[5.0] <= 0.075  # (the 2 m/s band: the xfail test below)
    # sideways is the same as forwards, and it combines with climb
    assert loads(tri, P, om, (0.0, 5.0, 0.0))[0] == pytest.approx(T0 * (1 + gain[5.0]),
                                                                  rel=1e-13)
    ct, _ = glauert(c, 3.0 / U, lam_c=1.0 / U)
    assert loads(tri, P, om, (3.0, 0.0, -1.0))[0] == pytest.approx(
        ct * RHO * c["A"] * U * U, rel=1e-11)


def test_rotor_drag_and_flapping_oppose_the_in_plane_air_velocity(tri):
    """The hub force: the blade-element H-force C_H = σC_d0 μ/4 + σaθλμ/4 plus the thrust
    tilted back by the flapping angle β = A_β μ, against the in-plane air velocity;
    no hub moment without a hub spring."""
    c = rotor(tri)
    P = pack_params(tri, contact=False)
    om = 918.0
    U = om * c["R"]
    for vx, vy in ((2.0, 0.0), (3.0, -4.0)):
        out = loads(tri, P, om, (vx, vy, 0.0))
        T = out[0]
        mu = math.hypot(vx, vy) / U
        ct, li = glauert(c, mu)
        ch = c["scd0"] * mu / 4 + c["sa"] * c["th"] * li * mu / 4
        h_force = ch * RHO * c["A"] * U * U
        tilt = T * c["flap"] * mu
        fx, fy, fz = out[2:5]
        assert math.hypot(fx, fy) == pytest.approx(h_force + tilt, rel=1e-10)
        assert fx * vx + fy * vy < 0 and fz == 0.0
        assert abs(fx * vy - fy * vx) < 1e-15
        assert out[5:] == (0.0, 0.0, 0.0)
    # a hub spring K_β gives the moment K_β β about v̂ × n (nose up flying forwards)
    a = dataclasses.replace(tri, aero=dataclasses.replace(tri.aero,
                                                          flap_stiffness_n_m_per_rad=2.0))
    Pk = pack_params(a, contact=False)
    out = loads(a, Pk, om, (4.0, 0.0, 0.0))
    assert out[6] == pytest.approx(2.0 * c["flap"] * 4.0 / U, rel=1e-13)
    assert out[5] == 0.0 and out[7] == 0.0


def test_ground_effect_at_constant_speed_is_the_closed_form(tri):
    """Cheeseman–Bennett inside the inflow: the disc sees (1 − (R/4z)²) of the induced
    velocity. At fixed Ω the thrust ratio is the closed form (about +2 % at the
    tricopter's touchdown height, z/R ≈ 1.5); at fixed thrust the induced power falls
    by exactly (1 − (R/4z)²), Cheeseman–Bennett's constant-power statement; the
    deficit is capped at 1 − 1/cap."""
    c = rotor(tri)
    P = pack_params(tri)  # contact on: ground effect on
    om = 918.0
    U = om * c["R"]
    T_free = loads(tri, P, om, (0, 0, 0), z=1e6)[0]
    for zr in (0.6, 1.0, 1.48, 3.0, 10.0):
        z = zr * c["R"]
        D = (1 / (4 * zr)) ** 2
        T = loads(tri, P, om, (0, 0, 0), z=z)[0]
        ct, _ = ct_axial(c, 0.0, g=1 - D)
        assert T == pytest.approx(ct * RHO * c["A"] * U * U, rel=1e-12)
    cap = tri.aero.ground_effect_cap
    x = np.zeros(tri.n_states)
    for zr in (0.44, 0.3, 0.1):
        x[IDX_POS + 2] = -zr * c["R"]  # level: the hubs 3 cm above the CoM
        x[IDX_QUAT] = 1.0
        x[IDX_ROTOR : IDX_ROTOR + 3] = om
        ra = rotor_air_states(x, P)
        zh = zr * c["R"] - tri.rotors[0].position_m[2]
        assert ra[0, RA_DEFICIT] == pytest.approx(min((c["R"] / (4 * zh)) ** 2, 1 - 1 / cap),
                                                  rel=1e-14)
    # fixed thrust: induced power T (1 − D) w with w the free-air momentum value
    T = T_free
    w = math.sqrt(T / (2 * RHO * c["A"]))
    D = (1 / (4 * 1.48)) ** 2
    g = 1 - D
    # the rotor speed that carries T in ground effect: (σa/2)(θ/3 − g w/(2U))U² ρA = T
    half = c["sa"] / 2
    U_ige = brentq(lambda u: RHO * c["A"] * half * (c["th"] * u * u / 3 - g * w * u / 2) - T,
                   10.0, 500.0, xtol=1e-14)
    out = loads(tri, P, U_ige / c["R"], (0, 0, 0), z=1.48 * c["R"])
    assert out[0] == pytest.approx(T, rel=1e-12)
    p_induced = out[1] * U_ige / c["R"] - RHO * c["A"] * c["scd0"] / 8 * U_ige**3
    assert p_induced == pytest.approx(g * T * w, rel=1e-10)


def test_multirotor_ground_effect_is_the_image_sum(quad):
    """ground_effect = "multirotor": for a quad (adjacent rotors d apart, diagonal √2 d,
    rotors b from the centre) the deficit is Sanchez-Cuevas et al.'s
    (R/4z)² + R² z/(d² + 4z²)^1.5 + (R²/2) z/(2d² + 4z²)^1.5 + 2 K_b R² z/(b² + 4z²)^1.5."""
    kb = 1.5
    arm = 0.225
    square = tuple(dataclasses.replace(r, position_m=(
        math.copysign(arm / math.sqrt(2), r.position_m[0]),
        math.copysign(arm / math.sqrt(2), r.position_m[1]), -0.04)) for r in quad.rotors)
    a = dataclasses.replace(quad, rotors=square, aero=dataclasses.replace(
        quad.aero, ground_effect="multirotor", ground_effect_body_coeff=kb))
    P = pack_params(a)
    R = a.aero.rotor_radius_m
    p = np.array([r.position_m for r in a.rotors])
    b = float(np.hypot(p[0, 0], p[0, 1]))
    d = b * math.sqrt(2)
    x = np.zeros(a.n_states)
    x[IDX_QUAT] = 1.0
    for z in (0.15, 0.3, 0.6, 1.5):
        x[IDX_POS + 2] = -(z + p[0, 2])  # hubs at height z
        ra = rotor_air_states(x, P)
        closed = ((R / (4 * z)) ** 2 + R * R * z / (d * d + 4 * z * z) ** 1.5
                  + R * R / 2 * z / (2 * d * d + 4 * z * z) ** 1.5
                  + 2 * kb * R * R * z / (b * b + 4 * z * z) ** 1.5)
        assert ra[:, RA_DEFICIT] == pytest.approx(
            np.full(4, min(closed, 1 - 1 / a.aero.ground_effect_cap)), rel=1e-9)


def test_body_drag_is_norm_times_per_axis(tri):
    """−|v| diag(c_D) v at the centre of mass, on velocity minus wind."""
    a = dataclasses.replace(tri, propulsion=None)
    P = pack_params(a, contact=False, wind_ned_m_s=(1.0, 2.0, -0.5))
    x = np.zeros(a.n_states)
    x[IDX_QUAT] = 1.0
    x[IDX_POS + 2] = -50.0
    x[IDX_VEL : IDX_VEL + 3] = (4.0, -1.0, 2.0)
    air = np.array([3.0, -3.0, 2.5])
    cd = np.array(a.aero.body_drag_n_s2_m2)
    xd = derivative(0.0, x, np.zeros(a.n_inputs), P)  # rotors stopped
    f = a.mass_kg * (xd[IDX_VEL : IDX_VEL + 3] - np.array([0, 0, 9.80665]))
    assert f == pytest.approx(-np.linalg.norm(air) * cd * air, rel=1e-13)
    assert np.all(xd[IDX_OMEGA : IDX_OMEGA + 3] == 0.0)


def test_propeller_table_gives_axial_climb(tri):
    """With C_T(J), C_P(J): in axial climb thrust = k Ω² C_T(J)/C_T(0), power likewise
    (J = V/(nD), interpolated); descent continues from the table's static point with
    the blade-element model's change."""
    from copterlab.airframe.model import PropellerTable

    j = (0.0, 0.2, 0.4, 0.6)
    ct = (0.11, 0.095, 0.07, 0.04)
    cp = (0.045, 0.044, 0.038, 0.028)
    a = dataclasses.replace(tri, aero=dataclasses.replace(
        tri.aero, table=PropellerTable(j, ct, cp, "test")))
    P = pack_params(a, contact=False)
    Pn = pack_params(tri, contact=False)
    om = 900.0
    n = om / (2 * math.pi)
    D = 2 * a.aero.rotor_radius_m
    k, b = tri.rotors[0].thrust_coeff, tri.rotors[0].torque_coeff
    for J in (0.05, 0.2, 0.33, 0.55):
        V = J * n * D
        T, Q, *_ = loads(a, P, om, (0, 0, -V))
        assert T == pytest.approx(k * om * om * np.interp(J, j, ct) / ct[0], rel=1e-12)
        assert Q == pytest.approx(b * om * om * np.interp(J, j, cp) / cp[0], rel=1e-12)
    for V in (-1.0, -3.0):  # descent: the blade-element change from the static point
        T, Q, *_ = loads(a, P, om, (0, 0, -V))
        Tn, Qn, *_ = loads(tri, Pn, om, (0, 0, -V))
        assert T == pytest.approx(Tn, rel=1e-12) and Q == pytest.approx(Qn, rel=1e-12)


def test_lumped_model_is_rotorpys_formulas(quad):
    """model = "lumped" against RotorPy's compute_body_wrench written out in its own FLU
    body frame (thrust along +z, k_d, k_z, k_h, k_flap, c_D), rotated to FRD."""
    kd, kz, kh, kf = 1.2e-5, 2.3e-5, 4e-3, 1e-6
    cdv = (0.01, 0.012, 0.03)
    a = dataclasses.replace(quad, propulsion=None, aero=Aero(
        model="lumped", rotor_drag_n_s2_per_rad_m=kd, inflow_drag_n_s2_per_rad_m=kz,
        translational_lift_n_s2_m2=kh, flap_moment_n_m_s2_per_rad_m=kf,
        body_drag_n_s2_m2=cdv),
        rotors=tuple(dataclasses.replace(r, inertia_kg_m2=0.0) for r in quad.rotors))
    P = pack_params(a, contact=False, drag=True)
    P[P_DRAG_ANG : P_DRAG_ANG + 3] = 0.0  # only the lumped terms
    rng = np.random.default_rng(3)
    S = np.diag([1.0, -1.0, -1.0])  # FRD <-> FLU
    for _ in range(5):
        x = np.zeros(a.n_states)
        x[IDX_POS + 2] = -30.0
        q = rng.normal(size=4)
        x[IDX_QUAT : IDX_QUAT + 4] = q / np.linalg.norm(q)
        x[IDX_VEL : IDX_VEL + 3] = rng.normal(size=3) * 5
        x[IDX_OMEGA : IDX_OMEGA + 3] = rng.normal(size=3)
        om = rng.uniform(300, 700, 4)
        x[IDX_ROTOR : IDX_ROTOR + 4] = om
        xd = derivative(0.0, x, om, P)
        # RotorPy, FLU body frame
        from copterlab.frames import quat_to_rotmat

        Rwb = quat_to_rotmat(x[IDX_QUAT : IDX_QUAT + 4])
        v_b = S @ (Rwb.T @ x[IDX_VEL : IDX_VEL + 3])
        w_b = S @ x[IDX_OMEGA : IDX_OMEGA + 3]
        F = -np.linalg.norm(v_b) * np.array(cdv) * v_b
        M = np.zeros(3)
        for i, r in enumerate(a.rotors):
            rr = S @ np.array(r.position_m)
            vl = v_b + np.cross(w_b, rr)
            T = np.array([0, 0, r.thrust_coeff * om[i] ** 2 + kh * (vl[0] ** 2 + vl[1] ** 2)])
            H = -om[i] * np.array([kd, kd, kz]) * vl
            M += np.cross(rr, T + H) + r.spin * np.array([0, 0, r.torque_coeff * om[i] ** 2])
            M += -kf * om[i] * np.cross(vl, [0, 0, 1])
            F += T + H
        f_ours = Rwb.T @ (a.mass_kg * (xd[IDX_VEL : IDX_VEL + 3] - np.array([0, 0, 9.80665])))
        I = np.array(a.mass.inertia_kg_m2)
        wv = x[IDX_OMEGA : IDX_OMEGA + 3]
        m_ours = I @ xd[IDX_OMEGA : IDX_OMEGA + 3] + np.cross(wv, I @ wv)
        assert f_ours == pytest.approx(S @ F, rel=1e-9, abs=1e-12)
        assert m_ours == pytest.approx(S @ M, rel=1e-9, abs=1e-12)


def test_power_balance_with_aerodynamics_on(tri):
    """Each motor's electrical power at its terminals (R_m I_m + K_e Ω) I_m = J Ω Ω̇ + Q Ω
    + I_m² R_m + K_t I_0 Ω, with Q the aero model's shaft torque (climbing, edgewise,
    rolling, in ground effect), to 1e-9: the aero enters through the shaft torque."""
    P = pack_params(tri)
    t = hover_trim(tri)
    rng = np.random.default_rng(7)
    aero_share = 0.0  # how far the aero model's shaft torque is from b Ω²
    for _ in range(6):
        x = t.state(altitude_m=float(rng.uniform(0.2, 3.0)))
        x[IDX_VEL : IDX_VEL + 3] = rng.normal(size=3) * 3
        x[IDX_OMEGA : IDX_OMEGA + 3] = rng.normal(size=3)
        x[IDX_ROTOR : IDX_ROTOR + 3] *= rng.uniform(0.9, 1.1, 3)
        u = t.inputs * rng.uniform(0.95, 1.15, t.inputs.size)
        xd = derivative(0.0, x, u, P)
        ra = rotor_air_states(x, P)
        v_bus = supply_voltage(x, u, P)
        kt, rm, i0 = P[P_KT], P[P_RM], P[P_I0]
        for i, r in enumerate(tri.rotors):
            om = x[IDX_ROTOR + i]
            i_m, _ = esc_currents(u[i], v_bus, om, kt, rm, P[P_ESC_ILIM], P[P_ESC_ETA],
                                  int(P[P_ESC_PWM]), P[P_ESC_BRAKE] > 0.0)
            assert i_m > i0
            p_in = (rm * i_m + kt * om) * i_m
            q = ra[i, RA_TORQUE]
            aero_share = max(aero_share, abs(q / (r.torque_coeff * om * om) - 1))
            out = (r.inertia_kg_m2 * om * xd[IDX_ROTOR + i] + q * om + i_m**2 * rm
                   + kt * i0 * om)
            assert out == pytest.approx(p_in, rel=1e-9)
        assert np.all(np.isfinite(ra[:, RA_INFLOW]))
    assert aero_share > 1e-2  # the states exercise the aero torque, not only b Ω²


# ---------------------------------------------------------------------------
# trim in ground effect and heave damping, through trim and linearize
def ige_trim_closed_form(c, T, z, s_t=1.0):
    """Rotor speed and shaft power that carry thrust T with the hub z above the ground:
    the disc sees v = (1 − D) w, w = √(T/2ρA); (σa/2)(θU²/3 − vU/2) ρA = T/s_t;
    power = T v + ρA σC_d0 U³/8 (the static torque scale is 1 for these presets)."""
    D = min((c["R"] / (4 * z)) ** 2, 1 - 1 / 1.5)
    w = math.sqrt(T / s_t / (2 * RHO * c["A"]))
    v = (1 - D) * w
    half = c["sa"] / 2
    qa, qb, qc = half * c["th"] / 3, -half * v / 2, -T / s_t / (RHO * c["A"])
    U = (-qb + math.sqrt(qb * qb - 4 * qa * qc)) / (2 * qa)
    return U / c["R"], T * v + RHO * c["A"] * c["scd0"] * U**3 / 8, D


def test_trim_in_ground_effect_is_the_closed_form(quad):
    """hover_trim(altitude_m=h): each rotor's speed and the shaft power against the
    closed form at its own thrust and hub height; at fixed thrust the induced power is
    Cheeseman–Bennett's (1 − (R/4z)²) of the free-air value."""
    from copterlab.trim import trim_power_w

    c = rotor(quad)
    free = hover_trim(quad)
    p_free = trim_power_w(quad, free)
    powers = []
    for h in (0.15, 0.2, 0.35, 0.6, 1.0, 3.0):
        t = hover_trim(quad, altitude_m=h)
        assert t.altitude_m == h and t.state()[IDX_POS + 2] == -h
        P = pack_params(quad, contact=False, drag=False, ground_effect=True)
        ra = rotor_air_states(t.state(), P)
        p_closed = 0.0
        for i, r in enumerate(quad.rotors):
            z = h - r.position_m[2]
            assert ra[i, 4] == pytest.approx(z, rel=1e-12)  # RA_HEIGHT (level trim)
            om, p, _ = ige_trim_closed_form(c, ra[i, RA_THRUST], z)
            assert t.rotor_speeds_rad_s[i] == pytest.approx(om, rel=1e-10)
            p_closed += p
        pw = trim_power_w(quad, t)
        assert pw == pytest.approx(p_closed, rel=1e-10)
        powers.append(pw)
    assert all(b > a for a, b in zip(powers, powers[1:], strict=False))
    assert powers[-1] == pytest.approx(p_free, rel=2e-4)


def closed_form_heave_damping(af, trim) -> tuple[float, float]:
    """Σ over rotors of the vertical force per unit sink rate at fixed Ω (N·s/m): the
    axial blade-element slope ρA ΩR 2σaλ_i/(16λ_i + σa) along each (tilted) axis, the
    H-force and flapping coefficient across it; and the momentum bound Σ T_i/v_h,i."""
    from copterlab.frames import quat_to_rotmat

    c = rotor(af)
    P = pack_params(af, contact=False)
    x = trim.state()
    ra = rotor_air_states(x, P)
    R = quat_to_rotmat(x[IDX_QUAT : IDX_QUAT + 4])
    z_w, bound = 0.0, 0.0
    for i, r in enumerate(af.rotors):
        om = trim.rotor_speeds_rad_s[i]
        from copterlab.dynamics import rotor_axis_body

        n = rotor_axis_body(P, x, i)
        nz = float((R @ n)[2])
        T = ra[i, RA_THRUST]
        s = r.thrust_coeff / P[aero_base(P) + A_T0]
        lam = math.sqrt(T / s / (2 * RHO * c["A"])) / (om * c["R"])
        axial = s * RHO * c["A"] * om * c["R"] * 2 * c["sa"] * lam / (16 * lam + c["sa"])
        U = om * c["R"]
        h = 0.25 * RHO * c["A"] * (c["scd0"] * U + c["sa"] * c["th"] * lam * U)
        z_w += axial * nz * nz + (h + T * c["flap"] / U) * (1 - nz * nz)
        bound += T / math.sqrt(T / (2 * RHO * c["A"]))
    return z_w, bound


# The tricopters' 8x4.5 has no measurement; its measured neighbours of the same family and
# diameter (UIUC vol. 1, ~4000 rpm) bound it: dC_T/dJ at J = 0.17-0.26 fitted to the three
# points of apcsf_8x6_2784rd_4010 (-0.112) and apcsf_8x3.8_2778rd_4007 (-0.138)
APC_SF_8IN_DCT_DJ = (-0.138, -0.112)


@pytest.mark.parametrize("name", ["tricopter", "tricopter-as-published", "tricopter-mtu"])
def test_tricopter_heave_damping_per_rotor_is_its_measured_neighbours(name):
    """Per rotor dT/dV_c at hover lies within 20 % of the band the two measured APC SF
    8-inch props give at this rotor's own hover rpm (0.155-0.191 N·s/m on `tricopter`;
    the model gives 0.193, 1 % above the 8x3.8SF's, as the quads' sit inside theirs)."""
    af = load_airframe(name)
    fd, closed, om = per_rotor_heave_damping(af)
    n = om / (2 * math.pi)
    d = 2 * af.aero.rotor_radius_m
    lo, hi = sorted(-s * RHO * n * d**3 for s in APC_SF_8IN_DCT_DJ)
    assert 0.8 * lo <= fd <= 1.2 * hi, (fd, lo, hi)


@pytest.mark.parametrize("name", ["tricopter", "tricopter-as-published", "tricopter-mtu",
                                  "tricopter-yang2014", "quad-x-f450", "quad-plus-f450"])
def test_heave_damping_from_the_linearization(name):
    """Z_w = −m ∂v̇_d/∂v_d from copterlab.linearize (rotor speeds are states: fixed Ω)
    against the closed form, below the momentum bound; the old model's was its linear
    body drag alone (its vertical coefficient, plus the horizontal ones' share at the
    trim's bank)."""
    from copterlab.linearize import linearize

    af = load_airframe(name)
    t = hover_trim(af)
    lm = linearize(af, trim=t, method="five-point")
    k = lm.state_names.index("vel_d_m_s")
    z_w = -af.mass_kg * lm.A[k, k]
    closed, bound = closed_form_heave_damping(af, t)
    assert z_w == pytest.approx(closed, rel=1e-6)
    assert af.drag.linear_n_s_m[2] < z_w < bound
    off = linearize(dataclasses.replace(af, aero=Aero()), method="five-point")
    assert -af.mass_kg * off.A[k, k] == pytest.approx(af.drag.linear_n_s_m[2], rel=2e-3)


# --- heave damping per rotor against the measured propeller (issue 29) ---------------
# APC 10x4.7SF, UIUC Propeller Data Site vol. 1 (Brandt & Selig): dC_T/dJ near
# J = 0.1-0.25 (apcsf_10x4.7_kt0836_4014, _kt0837_5018) is -0.11 to -0.17; per rotor
# dT/dV = -(dC_T/dJ) rho n D^3 at the hover rpm gives 0.15-0.22 N·s/m: with 20 % margin
QUAD_HEAVE_PER_ROTOR_N_S_M = (0.12, 0.26)
APC_10X47SF_DCT_DJ = (-0.17, -0.11)


def per_rotor_heave_damping(af, name_rotor=0):
    """(dT/dV_c by a central difference of the model's rotor thrust in the climb speed at
    the free-air hover rpm, the blade-element closed form ρA ΩR·2σaλ/(16λ + σa) scaled
    as the model scales, the hover speed in rad/s) for one rotor."""
    t = hover_trim(af)
    P = pack_params(af, contact=False, drag=False)
    i = name_rotor
    om = t.rotor_speeds_rad_s[i]
    h = 1e-4
    # v_body is the hub's velocity; the axis n is −z (body): V_c = v·n, climb is −z
    t_climb = loads(af, P, om, (0.0, 0.0, -h), i=i)[0]
    t_descent = loads(af, P, om, (0.0, 0.0, h), i=i)[0]
    fd = -(t_climb - t_descent) / (2 * h)  # the damping −dT/dV_c
    c = rotor(af)
    s = af.rotors[i].thrust_coeff / P[aero_base(P) + A_T0]
    T = loads(af, P, om, (0.0, 0.0, 0.0), i=i)[0]
    lam = math.sqrt(T / s / (2 * RHO * c["A"])) / (om * c["R"])
    closed = s * RHO * c["A"] * om * c["R"] * 2 * c["sa"] * lam / (16 * lam + c["sa"])
    return fd, closed, om


@pytest.mark.parametrize("name", ["quad-x-f450", "quad-plus-f450"])
def test_quad_heave_damping_per_rotor_is_the_measured_propellers(name):
    """Per rotor dT/dV_c at hover: the model (finite difference of its thrust) equals the
    closed form and lies in the APC 10x4.7SF's measured 0.15-0.22 N·s/m (20 % margin);
    before the zero-lift angle it was 0.326."""
    af = load_airframe(name)
    fd, closed, om = per_rotor_heave_damping(af)
    assert fd == pytest.approx(closed, rel=1e-6)
    lo, hi = QUAD_HEAVE_PER_ROTOR_N_S_M
    assert lo <= fd <= hi, fd
    # the measured band converted at this rotor's own hover rpm lies inside the margin
    n = om / (2 * math.pi)
    d = 2 * af.aero.rotor_radius_m
    measured = sorted(-s * RHO * n * d**3 for s in APC_10X47SF_DCT_DJ)
    assert lo <= measured[0] and measured[1] <= hi, measured


@pytest.mark.parametrize("name", ["tricopter", "tricopter-as-published", "tricopter-mtu",
                                  "tricopter-yang2014"])
def test_heave_damping_per_rotor_model_is_the_closed_form(name):
    fd, closed, _ = per_rotor_heave_damping(load_airframe(name))
    assert fd == pytest.approx(closed, rel=1e-6)
    assert fd > 0.0


def test_translational_lift_at_2_m_s_is_the_issues_band(tri):
    """The issue-16 band at the hover speed: 1.0–1.3 % more thrust at 2 m/s edgewise
    (1.12 % with the measured APC SF 8-inch constants, issue 29)."""
    P = pack_params(tri, contact=False)
    om = hover_trim(tri).rotor_speeds_rad_s[0]
    T0 = loads(tri, P, om, (0, 0, 0))[0]
    assert 0.010 <= loads(tri, P, om, (2.0, 0.0, 0.0))[0] / T0 - 1 <= 0.013


def _hover_flight(tri, wind_text):
    """5 s of the tricopter holding 20 m up (well out of ground effect) on
    the PID, closed loop, in the wind ``wind_text`` (None: calm)."""
    from copterlab.control.cascade import REF_POS, REF_SIZE
    from copterlab.missions import parse_wind_spec
    from copterlab.missions.reference import hold_reference
    from copterlab.sim.loop.closed_loop import simulate_closed_loop

    t = hover_trim(tri, altitude_m=20.0)
    ref = np.zeros(REF_SIZE)
    ref[REF_POS + 2] = -20.0
    return simulate_closed_loop(tri, hold_reference(ref), 5.0, x0=t.state(altitude_m=20.0),
                                u0=t.inputs, log_every=10,
                                wind=None if wind_text is None else parse_wind_spec(wind_text))


def test_vortex_ring_flag_is_taken_in_the_recorded_wind(tri):
    """rotor{n}_vrs is the ring weight in the air the rotors flew in: a hover through a
    5 m/s updraft gust (air rising past a vehicle holding its height: it descends through
    the air at up to 5 m/s ≈ 0.6 v_h, inside the ring region) is flagged, where the
    steady wind (here none) alone flags nothing; each row's flag is
    ``vortex_ring_weights`` at that logged state with that row's logged wind packed, and
    0 wherever the row's axial air speed is outside the documented region
    x = V_c/v_h ∈ (−2, −0.25). In calm air the wind columns are 0 and the flag is the
    steady-wind one."""
    from copterlab import logschema as ls
    from copterlab.dynamics import P_WIND, vortex_ring_weights
    from copterlab.sim.loop.core import vortex_ring_columns

    P = pack_params(tri)
    res = _hover_flight(tri, "gust:0,0,-5@1+3")
    cols = res.columns()
    wind = np.column_stack([cols[n] for n in ls.WIND_NED])
    assert np.min(wind[:, 2]) == pytest.approx(-5.0, abs=0.05)  # the gust's peak, logged
    assert np.all(wind[:, :2] == 0.0)
    vrs = np.column_stack([cols[ls.name(ls.VORTEX_RING, n=i + 1)] for i in range(3)])
    steady = vortex_ring_columns(tri, res.states, P)
    assert max(np.max(v) for v in steady.values()) == 0.0  # no wind: never in the ring
    assert np.max(vrs) > 0.9  # the gust: near the curve itself (λ = 1 from x = −0.6)
    flagged = res.time_s[np.any(vrs > 0.0, axis=1)]
    assert 1.0 < flagged.min() and flagged.max() < 4.0  # only while the gust blows
    for k in range(res.states.shape[0]):
        Pk = P.copy()
        Pk[P_WIND : P_WIND + 3] = wind[k]
        assert np.array_equal(vortex_ring_weights(res.states[k : k + 1], Pk)[0], vrs[k])
        ra = rotor_air_states(res.states[k], Pk)
        for i in range(3):
            x = ra[i, RA_CLIMB] / ra[i, RA_HOVER_INDUCED]
            if not -2.0 < x < -0.25:
                assert vrs[k, i] == 0.0
    calm = _hover_flight(tri, None)
    c = calm.columns()
    for n in ls.WIND_NED:
        assert np.all(c[n] == 0.0)
    for name, v in vortex_ring_columns(tri, calm.states, P).items():
        assert np.array_equal(c[name], v)


@pytest.mark.parametrize("name", ["tricopter", "tricopter-as-published", "tricopter-mtu",
                                  "tricopter-yang2014", "quad-x-f450", "quad-plus-f450"])
def test_linearize_names_the_stability_derivatives(name):
    """`linearize`'s stability derivatives (body axes, per unit mass or inertia): Z_w is
    the closed-form heave damping over the mass; Z_u is 0 at hover (translational lift
    grows with μ², no linear term); the rotors' H-force and flapping act at the hubs
    above the centre of mass, so forward speed pitches the nose up (M_u > 0) and
    rightward speed rolls left (L_v < 0), the rotorcraft's speed instability; on the
    symmetric quads (level at trim) the sway and surge derivatives are one: Y_v = X_u and
    L_v·I_xx = −M_u·I_yy, L_p·I_xx = M_q·I_yy."""
    from copterlab.linearize import STABILITY_DERIVATIVES, linearize

    af = load_airframe(name)
    t = hover_trim(af)
    d = {k: v["value"] for k, v in linearize(af, trim=t).stability_derivatives().items()}
    assert set(d) == {row[0] for row in STABILITY_DERIVATIVES}
    closed, _ = closed_form_heave_damping(af, t)
    # the closed form is the NED vertical's; a tricopter trims banked by its tail's tilt,
    # so its body w takes a sin²(bank) share of the sway damping (< 0.1 %)
    level = name.startswith("quad")
    assert d["Z_w"] == pytest.approx(-closed / af.mass_kg, rel=1e-6 if level else 1e-3)
    assert d["Z_u"] == 0.0 and d["X_w"] == 0.0
    assert d["M_u"] > 0.0 > d["L_v"]
    assert d["X_u"] < 0.0 and d["Y_v"] < 0.0
    assert d["L_p"] < 0.0 and d["M_q"] < 0.0 and d["N_r"] < 0.0
    if name.startswith("quad"):
        ixx, iyy = af.mass.inertia_kg_m2[0][0], af.mass.inertia_kg_m2[1][1]
        assert d["Y_v"] == pytest.approx(d["X_u"], rel=1e-6)
        assert d["L_v"] * ixx == pytest.approx(-d["M_u"] * iyy, rel=1e-5)  # Jacobian noise
        assert d["L_p"] * ixx == pytest.approx(d["M_q"] * iyy, rel=1e-5)
