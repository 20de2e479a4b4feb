"""Electric propulsion in flight: the rotor speed ODE against its linearised time
constant, charge and power conservation, the in-flight electrical log, and the
endurance flight (low-battery latch, landing, 001's throttle cut) against the budget."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import replace

import numpy as np
import pytest

from copterlab.airframe import load_airframe
from copterlab.airframe.model import IDX_ROTOR, Aero
from copterlab.budget import compute_budget, motor_time_constant
from copterlab.control.cascade import REF_POS, REF_SIZE
from copterlab.dynamics import (
    P_CELLS,
    P_ESC_ETA,
    P_ESC_ILIM,
    P_GLOBAL_SIZE,
    P_I0,
    P_I_AUX,
    P_KT,
    P_R_INT,
    P_RM,
    R_B,
    R_J,
    ROTOR_STRIDE,
    derivative,
    electrical_log,
    hover_electrical,
    pack_params,
    state_of_charge,
)
from copterlab.missions.reference import hold_reference
from copterlab.propulsion import cell_ocv, full_throttle_speed, steady_throttle
from copterlab.sim import simulate_closed_loop, simulate_open_loop
from copterlab.sim.flights.endurance import endurance_flight
from copterlab.sim.loop.closed_loop import resting_altitude
from copterlab.trim import hover_trim
from copterlab.units import G0


@pytest.fixture(scope="module")
def tri():
    return load_airframe("tricopter")


def _b_j(P, i):
    o = P_GLOBAL_SIZE + i * ROTOR_STRIDE
    return P[o + R_B], P[o + R_J]


# ---------------------------------------------------------------------------
# rotor speed ODE: a small throttle step relaxes with τ = J / (K_t²/R_m + 2 b Ω)
def test_rotor_speed_step_has_the_linearised_time_constant(tri):
    # static propeller torque (aero off): with rotor aerodynamics the climb the step
    # starts would unload the props (docs/dynamics.md), which is not what this checks
    tri = dataclasses.replace(tri, aero=Aero())
    v = 16.8  # ideal supply: the pack's sag would add R_i to the effective resistance
    trim = hover_trim(tri, ideal_supply_v=v)
    u = trim.inputs.copy()
    u[: tri.n_rotors] += 0.01
    # open loop in free air, 50 m up: the vehicle accelerates, but with static propeller
    # coefficients the rotor ODE does not depend on the body motion; only the rotor
    # states are used
    res = simulate_open_loop(tri, trim.state(altitude_m=50.0), u, 1.0, contact=False,
                             ideal_supply_v=v)
    assert res.status == "ok"
    P = pack_params(tri, ideal_supply_v=v)
    kt, rm, i0 = P[P_KT], P[P_RM], P[P_I0]
    t = res.time_s
    fitted = []
    for i in range(tri.n_rotors):
        b, J = _b_j(P, i)
        w0 = trim.rotor_speeds_rad_s[i]
        # steady speed at the new throttle: K_t((δV − K_t Ω)/R_m − I_0) = b Ω²
        w_f = full_throttle_speed(u[i] * v, kt, rm, i0, b, 1e9)
        assert steady_throttle(w_f, v, kt, rm, i0, b)[0] == pytest.approx(u[i], rel=1e-12)
        assert w_f > w0 + 10.0
        w = res.states[:, IDX_ROTOR + i]
        assert np.all(np.diff(w) > 0.0)  # first order: no overshoot
        assert abs(w[-1] - w_f) < 1e-3  # ~12 τ later it sits at the steady speed
        tau = J / (kt**2 / rm + 2.0 * b * w0)
        sel = t < 3.0 * tau
        slope = np.polyfit(t[sel], np.log(w_f - w[sel]), 1)[0]
        tau_fit = -1.0 / slope
        assert tau_fit == pytest.approx(tau, rel=0.02), (i, tau_fit, tau)
        fitted.append(tau_fit)
    # the budget's hover time constant is the same quantity, averaged over the rotors
    assert motor_time_constant(tri) == pytest.approx(float(np.mean(fitted)), rel=0.02)


# ---------------------------------------------------------------------------
# power balance at a steady hover point
@pytest.mark.parametrize("soc", [1.0, 0.3])
def test_hover_power_balance(tri, soc):
    P = pack_params(tri, contact=False, drag=False)
    speeds = np.array(hover_trim(tri).rotor_speeds_rad_s)
    nr = tri.n_rotors
    op = hover_electrical(speeds, soc, P)
    v, i_bat, thr, im = op[0], op[1], op[2 : 2 + nr], op[2 + nr :]
    kt, rm, i0 = P[P_KT], P[P_RM], P[P_I0]
    b = np.array([_b_j(P, i)[0] for i in range(nr)])
    p_elec = float(np.sum(thr * v * im))  # into the motors: V_m·I_m
    p_mech = float(np.sum(b * speeds**2 * speeds))  # prop torque x speed
    p_copper = float(np.sum(im**2 * rm))
    p_no_load = float(np.sum(kt * i0 * speeds))
    assert p_elec == pytest.approx(p_mech + p_copper + p_no_load, rel=1e-6)
    assert p_copper > 0.05 * p_elec  # the loss terms matter: the check is not vacuous
    # the bus side: the ESCs draw V_m I_m / η, and the pack sags by R_i I
    assert v * (i_bat - P[P_I_AUX]) * P[P_ESC_ETA] == pytest.approx(p_elec, rel=1e-9)
    assert v == pytest.approx(P[P_CELLS] * cell_ocv(soc) - P[P_R_INT] * i_bat, rel=1e-12)


# ---------------------------------------------------------------------------
# power balance of the ESC/motor model in every operating state (issue 13 item 2): the
# electrical power the ESCs take from the bus equals the shaft power (from the rotor
# ODE: J Ω̇ Ω + b Ω³), the copper loss R I², the no-load loss K_t I_0 Ω and the ESC's
# loss (1/η − 1) of what it delivers motoring, (1 − η) of what it returns braking
_SPEED_HOVER = None  # the trim's speeds
ESC_STATES = {
    # name: (throttle of every rotor, speed of every rotor (rad/s), ideal supply V or None)
    "motoring, free (hover)": (None, _SPEED_HOVER, None),
    "motoring, at the limit (spin-up at throttle 1)": (1.0, 100.0, None),
    "motoring, at the limit (throttle 0.9 at 300 rad/s)": (0.9, 300.0, None),
    "braking, free (throttle 0.3 at hover speed)": (0.3, _SPEED_HOVER, None),
    "braking, at the limit (throttle 0.05 at 1400 rad/s)": (0.05, 1400.0, None),
    "zero throttle at hover speed": (0.0, _SPEED_HOVER, None),
    "zero throttle at 1400 rad/s": (0.0, 1400.0, None),
    "back-EMF above the bus (8 V supply, 1400 rad/s)": (0.0, 1400.0, 8.0),
    "back-EMF above the bus, throttle 0.5": (0.5, 1400.0, 8.0),
}
ESC_MODES = {"synchronous, freewheel on stop": ("synchronous", False),
             "synchronous, brake on stop": ("synchronous", True),
             "diode PWM, freewheel on stop": ("diode", False)}


def _with_esc(af, pwm: str, brake: bool):
    prop = af.propulsion
    return replace(af, propulsion=replace(prop, esc=replace(prop.esc, pwm=pwm,
                                                               brake_on_stop=brake)))


@pytest.mark.parametrize("mode", ESC_MODES)
@pytest.mark.parametrize("state", ESC_STATES)
def test_esc_power_balance_in_every_state(tri, state, mode):
    af = _with_esc(tri, *ESC_MODES[mode])
    thr, speed, v_ideal = ESC_STATES[state]
    P = pack_params(af, contact=False, drag=False, ideal_supply_v=v_ideal)
    nr = af.n_rotors
    trim = hover_trim(tri)
    x = trim.state(altitude_m=10.0)
    u = trim.inputs.copy()
    if thr is not None:
        u[:nr] = thr
    if speed is not None:
        x[IDX_ROTOR : IDX_ROTOR + nr] = speed
    e = electrical_log(x[None, :], u[None, :], P)[0]
    v, i_bat, i_m = e[0], e[1], e[2:]
    w = x[IDX_ROTOR : IDX_ROTOR + nr]
    xdot = derivative(0.0, x, u, P)
    kt, rm, i0, eta, lim = P[P_KT], P[P_RM], P[P_I0], P[P_ESC_ETA], P[P_ESC_ILIM]
    b = np.array([_b_j(P, i)[0] for i in range(nr)])
    J = np.array([_b_j(P, i)[1] for i in range(nr)])
    shaft = (J * xdot[IDX_ROTOR : IDX_ROTOR + nr] + b * w**2) * w
    no_load = kt * i0 * w
    copper = rm * i_m**2
    p_motor = (rm * i_m + kt * w) * i_m  # at the motor's terminals
    esc = np.where(p_motor >= 0.0, (1.0 / eta - 1.0) * p_motor, -(1.0 - eta) * p_motor)
    p_in = v * (i_bat - P[P_I_AUX])
    terms = shaft + no_load + copper + esc
    scale = np.sum(np.abs(shaft) + no_load + copper + np.abs(esc))
    assert abs(p_in - terms.sum()) <= 1e-9 * scale, (p_in, terms.sum())
    # the charge state integrates the same battery current
    assert xdot[IDX_ROTOR + nr + af.n_servos] == pytest.approx(i_bat, rel=1e-12)
    # the states are what their names say
    at_limit = np.isclose(np.abs(i_m), lim, rtol=0.0, atol=1e-9)
    pwm, brake = ESC_MODES[mode]
    if "back-EMF above" in state:
        assert np.all(kt * w > v) and np.all(i_m < 0.0)
        assert not at_limit.any() or pwm == "synchronous"
    elif thr == 0.0:
        assert (np.all(i_m < 0.0) if brake else np.all(i_m == 0.0))
    elif "at the limit" in state and (pwm == "synchronous" or "motoring" in state):
        assert at_limit.all()
    elif "braking" in state:
        assert np.all(i_m < 0.0) if pwm == "synchronous" else np.all(i_m == 0.0)
    else:
        assert np.all(i_m > 0.0) and not at_limit.any()


# ---------------------------------------------------------------------------
# in flight: the electrical log and charge conservation
@pytest.fixture(scope="module")
def hover_20s(tri):
    ref = np.zeros(REF_SIZE)
    ref[REF_POS + 2] = -1.0
    res = simulate_closed_loop(tri, hold_reference(ref), 20.0)
    assert res.status == "ok"
    return res


def test_electrical_log_while_hovering(tri, hover_20s):
    cols = hover_20s.columns()
    nr = tri.n_rotors
    for name in ("battery_v", "battery_a", "battery_used_mah", "battery_charge_used_c",
                 *(f"motor{i + 1}_current_a" for i in range(nr))):
        assert name in cols, name
        assert cols[name].shape == hover_20s.time_s.shape
    used = cols["battery_used_mah"]
    assert np.all(np.diff(used) > 0.0)  # the pack only discharges while hovering
    np.testing.assert_allclose(used, cols["battery_charge_used_c"] / 3.6, rtol=1e-12)
    P = pack_params(tri)
    soc = np.array([state_of_charge(x, P) for x in hover_20s.states])
    ocv = tri.propulsion.battery.cells * np.array([cell_ocv(s) for s in soc])
    assert np.all(cols["battery_v"] < ocv - 0.2)  # sag under ~17 A
    np.testing.assert_allclose(cols["battery_v"], ocv - P[P_R_INT] * cols["battery_a"],
                               rtol=1e-12)
    # every sample: the battery supplies Σ δ I_m / η plus the auxiliaries
    im = np.column_stack([cols[f"motor{i + 1}_current_a"] for i in range(nr)])
    thr = hover_20s.inputs[:, :nr]
    assert np.all(im > 0.0)
    np.testing.assert_allclose(cols["battery_a"],
                               np.sum(thr * im, axis=1) / P[P_ESC_ETA] + P[P_I_AUX], rtol=1e-12)


def test_charge_used_is_the_integral_of_the_battery_current(tri, hover_20s):
    cols = hover_20s.columns()
    q = cols["battery_charge_used_c"]
    integral = np.trapezoid(cols["battery_a"], hover_20s.time_s)
    # RK4 integrates the charge state to ~1e-9; the logged current is sampled at the
    # control updates (500 Hz), where the throttle steps, which limits the trapezoid
    # of the log to ~1e-6 relative. A missing auxiliary load would be 3 %, η 5 %.
    assert integral == pytest.approx(q[-1] - q[0], rel=1e-5)
    # and the amount is the budget's hover current for 20 s
    b = compute_budget(tri)
    assert q[-1] - q[0] == pytest.approx(b.hover_current_a * 20.0, rel=0.01)


def test_charge_integral_with_constant_throttles(tri):
    # constant inputs: no input steps, so the trapezoid of the log must match to O(dt²)
    trim = hover_trim(tri)
    res = simulate_open_loop(tri, trim.state(altitude_m=20.0), trim.inputs, 2.0,
                             contact=False)
    cols = res.columns()
    q = cols["battery_charge_used_c"]
    assert q[-1] > 30.0
    assert np.trapezoid(cols["battery_a"], res.time_s) == pytest.approx(q[-1] - q[0],
                                                                        rel=1e-8)


# ---------------------------------------------------------------------------
# endurance: hover from full charge to the reserve, then land (or 001's throttle cut).
# On the full 3000 mAh pack: ~8 min of flight, a few seconds of compiled simulation.
@pytest.fixture(scope="module")
def endurance_land(tri):
    return endurance_flight(tri, policy="land")


@pytest.fixture(scope="module")
def endurance_cut(tri):
    return endurance_flight(tri, policy="throttle_cut")


def test_endurance_agrees_with_the_budget(tri, endurance_land):
    res, s = endurance_land
    budget = compute_budget(tri)
    assert s["low_battery_latched"]
    assert s["flight_time_min"] == pytest.approx(s["latch_time_s"] / 60.0, rel=1e-12)
    # the requirement: the simulated flight time is the budget's within 2 %
    assert s["flight_time_min"] == pytest.approx(budget.flight_time_min, rel=0.02)
    assert abs(s["difference_pct"]) < 2.0
    assert 5.0 < s["flight_time_min"] < 15.0
    # it latched on the state of charge (the 20 % reserve), at the hover altitude
    assert s["latch_state_of_charge"] == pytest.approx(tri.propulsion.reserve_fraction,
                                                       abs=1e-3)
    assert s["latch_altitude_m"] == pytest.approx(1.0, abs=0.02)
    assert res.status == "landed"


def test_controlled_landing_touches_down_softly(tri, endurance_land):
    res, s = endurance_land
    assert s["touchdown"]
    assert s["touchdown_time_s"] > s["latch_time_s"]
    assert 0.0 < s["touchdown_speed_m_s"] <= 0.1
    # disarmed after touchdown, resting on the gear
    assert np.all(res.inputs[-1, : tri.n_rotors] == 0.0)
    assert res.altitude_m[-1] == pytest.approx(resting_altitude(tri), abs=0.01)


def test_throttle_cut_of_001_drops_the_vehicle(tri, endurance_cut):
    _, s = endurance_cut
    assert s["low_battery_latched"] and s["touchdown"]
    v = s["touchdown_speed_m_s"]
    assert v > 1.0
    # but no faster than a free fall from the latch altitude to the gear
    drop = s["latch_altitude_m"] - resting_altitude(tri)
    assert v < math.sqrt(2.0 * G0 * drop)
