"""Propulsion models against their closed forms: BLDC motor, ESC, LiPo, propeller,
the hover trim in throttles, and the flight-time budget with its component checks
(published numbers of 001_b4259fa2d8dcf419.txt and 003's simple estimate)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from copterlab.airframe import load_airframe, validate_airframe
from copterlab.airframe.model import IDX_ROTOR
from copterlab.budget import compute_budget, motor_time_constant
from copterlab.dynamics import (
    P_ESC_BRAKE,
    P_ESC_ETA,
    P_ESC_ILIM,
    P_ESC_PWM,
    P_GLOBAL_SIZE,
    P_I0,
    P_I_AUX,
    P_KT,
    P_R_INT,
    P_RM,
    R_B,
    R_J,
    R_K,
    ROTOR_STRIDE,
    derivative,
    pack_params,
    supply_voltage,
)
from copterlab.errors import CannotHoverError, InputError
from copterlab.propulsion import (
    ESC_PWM_DIODE,
    ESC_PWM_SYNCHRONOUS,
    bus_voltage,
    cell_ocv,
    esc_currents,
    full_throttle_speed,
    motor_speed_rate,
    prop_coeffs,
    steady_throttle,
    torque_constant,
)
from copterlab.trim import hover_trim
from copterlab.units import G0, RHO_SEA_LEVEL, SPEED_OF_SOUND

PROPULSION_PRESETS = ("tricopter", "tricopter-as-published", "tricopter-mtu", "quad-x-f450",
                      "quad-plus-f450")


@pytest.fixture(scope="module")
def tri():
    return load_airframe("tricopter")


@pytest.fixture(scope="module")
def tri_P(tri):
    return pack_params(tri, contact=False, drag=False)


def _rotor(P, i):
    """(k, b, J) of rotor i from the packed parameters the kernels read."""
    o = P_GLOBAL_SIZE + i * ROTOR_STRIDE
    return P[o + R_K], P[o + R_B], P[o + R_J]


def with_battery(af, **changes):
    prop = af.propulsion
    return replace(af, propulsion=replace(prop, battery=replace(prop.battery, **changes)))


# ---------------------------------------------------------------------------
# 1. motor and ESC closed forms
def test_torque_constant_is_the_back_emf_constant():
    for kv in (980.0, 1300.0, 2300.0):
        kt = torque_constant(kv)
        assert kt == pytest.approx(60.0 / (2.0 * math.pi * kv), rel=1e-15)
        # K_e = K_t in SI: at the no-load speed Kv·V (rpm) the back-EMF equals V
        v = 16.8
        assert kt * (kv * v * 2.0 * math.pi / 60.0) == pytest.approx(v, rel=1e-12)


def motor_current(d, v, om, ke, rm, lim, pwm=ESC_PWM_SYNCHRONOUS, brake=False, eta=0.9):
    """The motor current of copterlab.propulsion.esc_currents."""
    return esc_currents(d, v, om, ke, rm, lim, eta, pwm, brake)[0]


def test_motor_current_is_ohms_law_clipped_at_the_esc_limit():
    ke, rm, lim = torque_constant(1300.0), 0.219, 30.0
    v, om = 16.0, 900.0
    for d in (0.45, 0.5, 0.6):
        expect = (d * v - ke * om) / rm
        assert abs(expect) < lim
        assert motor_current(d, v, om, ke, rm, lim) == pytest.approx(expect, rel=1e-14)
    # a negative current (the rotor spins faster than the command): braking
    assert motor_current(0.3, v, om, ke, rm, lim) == pytest.approx((0.3 * v - ke * om) / rm)
    assert motor_current(0.3, v, om, ke, rm, lim) < 0.0
    # clipped at +limit (stalled rotor, full throttle) and −limit (hard braking)
    assert motor_current(1.0, v, 0.0, ke, rm, lim) == lim
    assert (v - 0.0) / rm > lim
    assert motor_current(0.01, v, 1400.0, ke, rm, lim) == -lim
    # the throttle is clamped to [0, 1]
    assert motor_current(1.7, v, om, ke, rm, lim) == motor_current(1.0, v, om, ke, rm, lim)
    assert motor_current(-0.5, v, om, ke, rm, lim) == motor_current(0.0, v, om, ke, rm, lim)


def test_zero_throttle_freewheels_unless_brake_on_stop():
    """Stop / disarm: the bridge is off and the winding open (no current) while the
    back-EMF is below the bus; brake_on_stop shorts it (I = −K_e Ω / R_m, limited)."""
    ke, rm, lim = torque_constant(1300.0), 0.219, 30.0
    v = 16.0
    for om in (0.0, 300.0, 900.0, 1100.0):
        assert ke * om < v
        for pwm in (ESC_PWM_SYNCHRONOUS, ESC_PWM_DIODE):
            i_m, i_b = esc_currents(0.0, v, om, ke, rm, lim, 0.9, pwm, False)
            assert i_m == 0.0 and i_b == 0.0
            i_m, i_b = esc_currents(0.0, v, om, ke, rm, lim, 0.9, pwm, True)
            assert i_m == pytest.approx(max(-lim, -ke * om / rm), rel=1e-14)
            # a shorted winding returns nothing to the pack until the ESC limits the current
            assert i_b == 0.0 if ke * om / rm < lim else i_b < 0.0
    # back-EMF above the bus: the body diodes conduct into it, at duty 1
    om = 1.2 * v / ke
    i_m, i_b = esc_currents(0.0, v, om, ke, rm, lim, 0.9, ESC_PWM_SYNCHRONOUS, False)
    assert i_m == pytest.approx((v - ke * om) / rm, rel=1e-14)
    assert i_b == pytest.approx(0.9 * i_m, rel=1e-14)


def test_diode_pwm_blocks_the_negative_current():
    """Non-synchronous PWM: the freewheel diode carries only positive current, so a
    motor faster than its command coasts instead of braking; forward it is synchronous."""
    ke, rm, lim = torque_constant(1300.0), 0.219, 30.0
    v, om = 16.0, 900.0
    for d in (0.05, 0.3, 0.45, 0.6, 1.0):
        sync = motor_current(d, v, om, ke, rm, lim)
        diode = motor_current(d, v, om, ke, rm, lim, ESC_PWM_DIODE)
        assert diode >= 0.0
        assert diode == (sync if sync >= 0.0 else 0.0)
    assert motor_current(1.0, v, 0.0, ke, rm, lim, ESC_PWM_DIODE) == lim


def test_steady_throttle_holds_the_speed(tri_P):
    P = tri_P
    kt, rm, i0 = P[P_KT], P[P_RM], P[P_I0]
    _, b, J = _rotor(P, 0)
    v = 15.5
    for om in (300.0, 850.0, 1150.0):  # idle, hover, near full throttle on 15.5 V
        thr, i_m = steady_throttle(om, v, kt, rm, i0, b)
        assert 0.0 < thr < 1.0
        i_esc = motor_current(thr, v, om, kt, rm, 1e6)
        assert i_esc == pytest.approx(i_m, rel=1e-12)
        scale = kt * i_m / J  # the motor's own angular acceleration at that current
        assert abs(motor_speed_rate(i_esc, om, kt, i0, b, J)) < 1e-12 * scale
        # and the equilibrium is stable: more throttle accelerates, less decelerates
        up = motor_current(thr + 0.01, v, om, kt, rm, 1e6)
        down = motor_current(thr - 0.01, v, om, kt, rm, 1e6)
        assert motor_speed_rate(up, om, kt, i0, b, J) > 0.0
        assert motor_speed_rate(down, om, kt, i0, b, J) < 0.0


def test_no_load_current_is_friction_not_a_reverse_drive(tri_P):
    P = tri_P
    kt, i0 = P[P_KT], P[P_I0]
    _, b, J = _rotor(P, 0)
    # a stopped rotor with less than I_0 (or a negative current) stays stopped
    assert motor_speed_rate(0.0, 0.0, kt, i0, b, J) == 0.0
    assert motor_speed_rate(0.5 * i0, 0.0, kt, i0, b, J) == 0.0
    assert motor_speed_rate(-5.0, 0.0, kt, i0, b, J) == 0.0
    # above I_0 it starts with K_t (I − I_0)/J
    assert motor_speed_rate(2.0, 0.0, kt, i0, b, J) == pytest.approx(kt * (2.0 - i0) / J)
    # spinning, the loss I_0 brakes it even at zero current
    assert motor_speed_rate(0.0, 500.0, kt, i0, b, J) == pytest.approx(
        (-kt * i0 - b * 500.0**2) / J)


def test_full_throttle_speed_solves_the_torque_balance(tri_P):
    P = tri_P
    kt, rm, i0 = P[P_KT], P[P_RM], P[P_I0]
    _, b, _ = _rotor(P, 0)
    for v in (14.8, 16.8):
        om = full_throttle_speed(v, kt, rm, i0, b, 1e6)
        residual = kt * ((v - kt * om) / rm - i0) - b * om**2
        assert abs(residual) < 1e-9 * b * om**2
        assert 0.0 < om < v / kt  # below the no-load speed
    # current-limited: the ESC limit sets the torque, K_t (I_lim − I_0) = b Ω²
    lim = 10.0
    om = full_throttle_speed(16.8, kt, rm, i0, b, lim)
    assert kt * (lim - i0) == pytest.approx(b * om**2, rel=1e-12)
    assert om < full_throttle_speed(16.8, kt, rm, i0, b, 1e6)


# ---------------------------------------------------------------------------
# 2. battery
def test_cell_ocv_curve():
    s = np.linspace(0.0, 1.0, 1001)
    v = np.array([cell_ocv(x) for x in s])
    assert np.all(np.diff(v) > 0.0)  # strictly increasing with charge
    assert cell_ocv(1.0) == pytest.approx(4.20, abs=1e-12)
    assert cell_ocv(0.0) == pytest.approx(3.27, abs=1e-12)
    assert cell_ocv(0.2) == pytest.approx(3.73, abs=1e-12)
    assert cell_ocv(0.225) == pytest.approx(0.5 * (3.73 + 3.75), abs=1e-12)  # linear between
    # clamped outside [0, 1]
    assert cell_ocv(1.5) == cell_ocv(1.0)
    assert cell_ocv(-0.5) == cell_ocv(0.0)


# (throttles, speeds); the names say which ESCs are at ±limit or braking
BUS_CASES = {
    "all motoring": ([0.5, 0.5, 0.5], [900.0, 900.0, 900.0]),
    "one ESC at its limit": ([1.0, 0.5, 0.5], [300.0, 900.0, 900.0]),
    "all at the limit": ([1.0, 1.0, 1.0], [300.0, 300.0, 300.0]),
    # motor 1 would exceed the limit at the open-circuit voltage, not at the loaded one
    "two at the limit, one only unloaded": ([0.75, 1.0, 1.0], [560.0, 560.0, 560.0]),
    "one braking": ([0.2, 0.5, 0.5], [900.0, 900.0, 900.0]),
    "all braking": ([0.3, 0.3, 0.3], [1400.0, 1400.0, 1400.0]),
    "braking at -limit and one at +limit": ([0.05, 0.5, 0.9], [1400.0, 900.0, 200.0]),
}


def _solved_bus(P, thr, om, pwm=ESC_PWM_SYNCHRONOUS, brake=False):
    """The bus voltage of a full 4S pack at throttles ``thr`` and speeds ``om``, and every
    ESC's (motor, bus) current recomputed at it with the ESC's own function; checks the
    pack's sag balance V = E − R_i I_total."""
    kt, rm, lim, eta, ri, aux = (P[P_KT], P[P_RM], P[P_ESC_ILIM], P[P_ESC_ETA], P[P_R_INT],
                                 P[P_I_AUX])
    emf = 4 * cell_ocv(1.0)
    v = bus_voltage(thr, om, emf, ri, aux, kt, rm, lim, eta, pwm, brake)
    cur = np.array([esc_currents(d, v, w, kt, rm, lim, eta, pwm, brake)
                    for d, w in zip(thr, om, strict=True)])
    assert v == pytest.approx(emf - ri * (aux + cur[:, 1].sum()), abs=1e-12 * emf)
    return v, cur, emf


@pytest.mark.parametrize("case", BUS_CASES)
def test_bus_voltage_solves_the_sag_balance_exactly(tri_P, case):
    P = tri_P
    thr, om = (np.array(a) for a in BUS_CASES[case])
    kt, rm, lim = P[P_KT], P[P_RM], P[P_ESC_ILIM]
    v, cur, emf = _solved_bus(P, thr, om)
    i_m = cur[:, 0]
    # the cases exercise what their names say
    at_limit = np.isclose(np.abs(i_m), lim, rtol=0, atol=1e-12)
    if "limit" in case:
        assert at_limit.any()
    else:
        assert not at_limit.any()
    assert (i_m < 0).any() == ("braking" in case)
    if "unloaded" in case:
        assert (thr[0] * emf - kt * om[0]) / rm > lim > i_m[0]


# every ESC mode: off (freewheel), diode conduction, brake on stop, diode PWM
MODE_CASES = {
    "disarmed at hover speed": ([0.0, 0.0, 0.0], [900.0, 900.0, 900.0]),
    "one stopped, two motoring": ([0.0, 0.6, 0.6], [900.0, 900.0, 900.0]),
    "one coasting above its command": ([0.3, 0.6, 1.0], [1400.0, 900.0, 300.0]),
    "back-EMF above the bus": ([0.0, 0.5, 1.0], [2500.0, 2500.0, 300.0]),
}


@pytest.mark.parametrize("pwm", [ESC_PWM_SYNCHRONOUS, ESC_PWM_DIODE])
@pytest.mark.parametrize("brake", [False, True])
@pytest.mark.parametrize("case", MODE_CASES)
def test_bus_voltage_balances_in_every_esc_mode(tri_P, case, pwm, brake):
    thr, om = (np.array(a) for a in MODE_CASES[case])
    kt = tri_P[P_KT]
    v, cur, _ = _solved_bus(tri_P, thr, om, pwm, brake)
    stopped = thr == 0.0
    if not brake:
        # a stopped motor below the bus draws nothing; above it, the diodes conduct
        assert np.all(cur[stopped & (kt * om < v), 0] == 0.0)
        assert np.all(cur[stopped & (kt * om > v), 0] < 0.0)
    else:
        assert np.all(cur[stopped, 0] < 0.0)
    if pwm == ESC_PWM_DIODE:
        driven = ~stopped & (kt * om < v)
        assert np.all(cur[driven, 0] >= 0.0)


def test_esc_options_are_packed(tri):
    assert (tri.propulsion.esc.pwm, tri.propulsion.esc.brake_on_stop) == ("synchronous", False)
    P = pack_params(tri)
    assert (P[P_ESC_PWM], P[P_ESC_BRAKE]) == (ESC_PWM_SYNCHRONOUS, 0.0)
    prop = tri.propulsion
    af = replace(tri, propulsion=replace(prop, esc=replace(prop.esc, pwm="diode",
                                                           brake_on_stop=True)))
    P = pack_params(af)
    assert (P[P_ESC_PWM], P[P_ESC_BRAKE]) == (ESC_PWM_DIODE, 1.0)


# ---------------------------------------------------------------------------
# 3. propeller coefficients
@pytest.mark.parametrize("name", PROPULSION_PRESETS)
def test_rotor_coefficients_come_from_ct_cp(name):
    af = load_airframe(name)
    pr = af.propulsion.propeller
    rho, d = RHO_SEA_LEVEL, pr.diameter_m
    k_expect = pr.thrust_coeff_ct * rho * d**4 / (4.0 * math.pi**2)
    b_expect = pr.power_coeff_cp * rho * d**5 / (8.0 * math.pi**3)
    assert prop_coeffs(pr.thrust_coeff_ct, pr.power_coeff_cp, d, rho) == pytest.approx(
        (k_expect, b_expect), rel=1e-14)
    P = pack_params(af)
    om = 1000.0
    n = om / (2.0 * math.pi)  # rev/s
    for i, r in enumerate(af.rotors):
        assert r.thrust_coeff == pytest.approx(k_expect, rel=1e-14)
        assert r.torque_coeff == pytest.approx(b_expect, rel=1e-14)
        k, b, _ = _rotor(P, i)  # what the dynamics uses
        # T = C_T ρ n² D⁴ and Q = P/Ω with P = C_P ρ n³ D⁵
        assert k * om**2 == pytest.approx(pr.thrust_coeff_ct * rho * n**2 * d**4, rel=1e-12)
        assert b * om**2 == pytest.approx(pr.power_coeff_cp * rho * n**3 * d**5 / om, rel=1e-12)


def test_quad_hover_thrust_from_ct_carries_the_weight():
    af = load_airframe("quad-x-f450")
    pr = af.propulsion.propeller
    trim = hover_trim(af)
    n = np.array(trim.rotor_speeds_rad_s) / (2.0 * math.pi)
    thrust = pr.thrust_coeff_ct * RHO_SEA_LEVEL * n**2 * pr.diameter_m**4
    weight = af.mass_kg * G0
    assert abs(trim.roll_rad) < 1e-9 and abs(trim.pitch_rad) < 1e-9  # level: thrust is vertical
    assert thrust.sum() == pytest.approx(weight, rel=1e-9)
    # CoM within 2 µm of the centre: each rotor carries a quarter
    np.testing.assert_allclose(thrust, weight / 4.0, rtol=1e-4)


# ---------------------------------------------------------------------------
# 4. trim in throttles
@pytest.mark.parametrize("name", ["tricopter", "quad-x-f450"])
def test_trim_throttles_hold_the_hover_on_the_lipo(name):
    af = load_airframe(name)
    trim = hover_trim(af)
    P = pack_params(af, contact=False, drag=False)
    thr = np.array(trim.throttles)
    im = np.array(trim.motor_currents_a)
    speeds = np.array(trim.rotor_speeds_rad_s)
    assert np.all((thr > 0.0) & (thr < 1.0))
    # the battery supplies every ESC's δ I_m / η plus avionics and servo
    expect = np.sum(thr * im) / P[P_ESC_ETA] + af.propulsion.avionics_current_a \
        + af.propulsion.servo_current_a
    assert trim.battery_current_a == pytest.approx(expect, rel=1e-12)
    # the reported voltage is the loaded pack: E − R_i I
    e = af.propulsion.battery.cells * cell_ocv(1.0)
    assert trim.battery_voltage_v == pytest.approx(e - P[P_R_INT] * trim.battery_current_a,
                                                   rel=1e-12)
    # the dynamics' own sag solver and ESC model agree with the trim ...
    x, u = trim.state(altitude_m=5.0), trim.inputs
    assert supply_voltage(x, u, P) == pytest.approx(trim.battery_voltage_v, rel=1e-12)
    for i in range(af.n_rotors):
        assert motor_current(thr[i], trim.battery_voltage_v, speeds[i], P[P_KT], P[P_RM],
                             P[P_ESC_ILIM]) == pytest.approx(im[i], rel=1e-9)
    # ... so the rotors neither speed up nor slow down at the trim inputs
    xdot = derivative(0.0, x, u, P)
    _, _, J = _rotor(P, 0)
    scale = P[P_KT] * float(np.max(im)) / J
    assert np.max(np.abs(xdot[IDX_ROTOR : IDX_ROTOR + af.n_rotors])) < 1e-9 * scale


def test_trim_throttles_rise_as_the_pack_sags(tri):
    full = hover_trim(tri, state_of_charge=1.0)
    low = hover_trim(tri, state_of_charge=0.2)
    # the same speeds hold the weight; a lower voltage needs more throttle and current
    np.testing.assert_allclose(low.rotor_speeds_rad_s, full.rotor_speeds_rad_s, rtol=1e-12)
    assert np.all(np.array(low.throttles) > np.array(full.throttles) + 0.02)
    assert low.battery_voltage_v < full.battery_voltage_v
    assert low.battery_current_a > full.battery_current_a
    cells = tri.propulsion.battery.cells
    assert low.battery_voltage_v < cells * cell_ocv(0.2)  # sag below the resting voltage
    assert max(low.throttles) < 1.0  # still flyable at the reserve


# ---------------------------------------------------------------------------
# 5. budget and component checks
def test_simple_estimate_of_003_on_the_f450():
    b = compute_budget(load_airframe("quad-x-f450"))
    # 003's estimate: 6 Ah / (4 motors x 21 A) = 0.0714 h = 4.29 min
    assert b.simple_flight_time_min == pytest.approx(4.29, abs=0.01)
    assert b.simple_flight_time_min == pytest.approx(60.0 * 6.0 / (4 * 21.0), rel=1e-12)


def test_f450_overloads_its_motor_at_full_throttle():
    """003's F450 on the APC 10x4.7SF's measured C_P 0.0484 (issue 29; was the
    representative 0.045): at full throttle on a full pack the motor draws ~21.7 A,
    above its printed 21 A. The budget reports that one failed check and passes the
    rest; the preset keeps 003's printed parts (docs/presets.md)."""
    b = compute_budget(load_airframe("quad-x-f450"))
    failed = [c.name for c in b.checks if c.severity == "error" and not c.passed]
    assert failed == ["motor_current_rating"]
    assert not b.passed and b.can_hover
    assert 21.0 < b.motor_peak_current_a < 22.5


def test_tricopter_flight_time_is_far_below_the_papers_30_min(tri):
    b = compute_budget(tri)
    assert b.can_hover and b.passed
    assert all(c.passed for c in b.checks if c.severity == "error"), \
        [c for c in b.checks if not c.passed]
    assert 5.0 < b.flight_time_min < 15.0
    # 001 claims 30 min for its 1.5 kg tricopter. Physics: the pack holds ~46 Wh, 80 % of
    # it usable (20 % reserve), and hovering 1.5 kg on three 8 inch props takes ~316 W:
    # ideal induced power 3 x 38.5 W = 116 W, over the props' figure of merit 0.59 (the
    # measured APC SF 8-inch neighbours', issue 29) is 196 W at the shafts, over a motor
    # and ESC efficiency of ~0.62: 46 Wh x 0.8 / 316 W = 0.117 h = 7 min. 30 min would
    # need a mean power under 75 W.
    assert b.flight_time_min < 0.5 * 30.0
    assert b.battery_energy_wh == pytest.approx(46.3, abs=0.1)
    ideal_w = 3 * (b.mass_kg * 9.80665 / 3) ** 1.5 / math.sqrt(2 * 1.225 * math.pi * 0.1016**2)
    assert ideal_w / 0.59 / 0.75 < b.hover_power_w < ideal_w / 0.59 / 0.5
    usable_wh = b.battery_energy_wh * (1.0 - b.reserve_fraction)
    assert b.flight_time_min == pytest.approx(60.0 * usable_wh / b.hover_power_w, rel=0.05)


def test_tricopter_as_published_fails_exactly_the_expected_checks():
    b = compute_budget(load_airframe("tricopter-as-published"))
    failed = {c.name for c in b.checks if c.severity == "error" and not c.passed}
    assert failed == {"thrust_to_weight", "esc_rating", "motor_current_rating",
                      "battery_c_rating", "tip_mach"}
    assert not b.passed
    # 2300 KV x 16.8 V = 38 640 rpm on an 8 inch prop: the tip is supersonic unloaded
    assert b.no_load_speed_rpm == pytest.approx(38640.0, rel=1e-12)
    tip = 38640.0 * 2.0 * math.pi / 60.0 * (8 * 0.0254 / 2.0) / SPEED_OF_SOUND
    assert b.tip_mach_no_load == pytest.approx(tip, rel=1e-9)
    assert b.tip_mach_no_load == pytest.approx(1.21, abs=0.005)
    assert b.tip_mach_no_load > 1.0
    # unlimited, each motor would draw far more than its 30 A ESC
    assert b.motor_peak_current_a > 60.0
    assert b.motor_peak_current_a > 2.0 * load_airframe(
        "tricopter-as-published").propulsion.esc.max_current_a
    assert b.thrust_to_weight < 2.0


def test_a_one_cell_tricopter_cannot_hover(tri):
    one = with_battery(tri, cells=1)
    validate_airframe(one)  # a valid airframe, just an unflyable design
    with pytest.raises(CannotHoverError):
        hover_trim(one)
    b = compute_budget(one)
    assert not b.can_hover
    assert not b.passed
    assert b.thrust_to_weight < 1.0  # 4.2 V cannot spin the props up to the weight
    assert b.hover_throttle is None and b.flight_time_min is None
    assert not next(c for c in b.checks if c.name == "can_hover").passed
    assert motor_time_constant(one) is None


def test_budget_needs_propulsion_data():
    with pytest.raises(InputError, match="propulsion"):
        compute_budget(load_airframe("tricopter-yang2014"))
