"""Motor, ESC, propeller and LiPo models (layer 2).

Scalar numba kernels shared by the dynamics (in the loop), trim and the
flight-time budget, so every number copterlab reports comes from one model.

* Brushless DC motor (004_d6d17c7b7e4a3324.txt eqs. 3-4, with the winding
  resistance kept): ``V_m = I·R_m + K_e·Ω``, shaft torque ``τ = K_t·(I − I_0)``,
  with ``K_t = K_e = 60 / (2π·Kv)`` (Kv in rpm/V, SI torque constant in N·m/A).
  The winding inductance is neglected (electrical time constant ~0.1 ms).
* ESC (docs/propulsion.md): the throttle δ ∈ (0, 1] sets the average motor voltage
  ``δ·V_bus``. With synchronous PWM (the default, what multirotor ESC firmware does
  in flight) a motor spinning faster than its command brakes with a negative
  current; with non-synchronous (diode) PWM the freewheel diode blocks it, I_m ≥ 0.
  At δ = 0 (stop, disarm) the bridge is off and the motor freewheels, unless
  ``brake_on_stop`` shorts the winding (δ = 0, synchronous). With the bridge off,
  current flows only through the body diodes, when the back-EMF exceeds the bus.
  The ESC limits the motor current to ± its rating by lowering its effective duty
  to ``d_e = (R_m·I_m + K_e·Ω)/V_bus``; the battery sees ``d_e·I_m / η`` motoring
  and ``d_e·I_m·η`` braking (power balance with efficiency η).
* Propeller: ``T = C_T ρ n² D⁴``, ``P = C_P ρ n³ D⁵`` (static coefficients,
  n in rev/s), i.e. ``T = k Ω²`` and ``Q = b Ω²`` with ``k = C_T ρ D⁴ / 4π²``
  and ``b = C_P ρ D⁵ / 8π³``.
* LiPo: open-circuit voltage per cell from a standard resting-voltage curve
  of state of charge, pack internal resistance ``R_i`` (sag ``V = E − R_i·I``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from copterlab.jit import kernel

# Resting (open-circuit) voltage of one LiPo cell against state of charge, the
# standard chart used by RC battery checkers and chargers (4.20 V full,
# ~3.73 V at 20 %, 3.27 V empty). Linear interpolation between points.
LIPO_SOC = np.array([0.0, 0.05, 0.10, 0.15, 0.20, 0.25, 0.30, 0.35, 0.40, 0.45, 0.50,
                     0.55, 0.60, 0.65, 0.70, 0.75, 0.80, 0.85, 0.90, 0.95, 1.0])
LIPO_OCV_V = np.array([3.27, 3.61, 3.69, 3.71, 3.73, 3.75, 3.77, 3.79, 3.80, 3.82, 3.84,
                       3.85, 3.87, 3.91, 3.95, 3.98, 4.02, 4.08, 4.11, 4.15, 4.20])
# each interval's slope, computed as np.interp computes it (a table: no division per call)
LIPO_SLOPE_V = np.diff(LIPO_OCV_V) / np.diff(LIPO_SOC)


def torque_constant(kv_rpm_per_v: float) -> float:
    """K_t = K_e in N·m/A (= V·s/rad) of a motor with ``kv_rpm_per_v``."""
    return 60.0 / (2.0 * math.pi * kv_rpm_per_v)


def prop_coeffs(ct: float, cp: float, diameter_m: float, rho: float) -> tuple[float, float]:
    """(k, b) of T = k Ω², Q = b Ω² from static C_T, C_P (n in rev/s)."""
    k = ct * rho * diameter_m**4 / (4.0 * math.pi**2)
    b = cp * rho * diameter_m**5 / (8.0 * math.pi**3)
    return k, b


# ``@kernel`` functions allocate nothing, raise nothing and call only other kernels
# (copterlab/jit.py).


@kernel(forceinline=True, python=True)
def cell_ocv(soc: float) -> float:
    """Open-circuit voltage (V) of one LiPo cell at state of charge ``soc`` (0..1, clamped).

    Linear interpolation with exactly the arithmetic of ``np.interp``, written
    out because numba's ``np.interp`` of a scalar allocates three arrays per call
    (this runs in every derivative evaluation).
    """
    s = min(1.0, max(0.0, soc))
    if s != s:
        return s
    n = LIPO_SOC.shape[0]
    if s >= LIPO_SOC[n - 1]:
        return LIPO_OCV_V[n - 1]
    # the grid is (nearly) uniform: guess the interval, then fix it so that
    # LIPO_SOC[j] <= s < LIPO_SOC[j + 1], the interval np.interp picks
    j = min(max(int(s * (n - 1)), 0), n - 2)
    while j > 0 and LIPO_SOC[j] > s:
        j -= 1
    while j < n - 2 and LIPO_SOC[j + 1] <= s:
        j += 1
    if LIPO_SOC[j] == s:
        return LIPO_OCV_V[j]
    return LIPO_SLOPE_V[j] * (s - LIPO_SOC[j]) + LIPO_OCV_V[j]


# ESC switching schemes (``pwm`` of the airframe file's [propulsion.esc])
ESC_PWM_SYNCHRONOUS = 0
ESC_PWM_DIODE = 1

# How an ESC runs its motor at a given bus voltage (codes fit 3 bits)
ESC_OFF = 0  # bridge off, back-EMF below the bus: no current (freewheel)
ESC_MOTORING = 1  # I_m = (d_e V − K_e Ω)/R_m >= 0
ESC_BRAKING = 2  # I_m = (d_e V − K_e Ω)/R_m < 0 (d_e = 1: through the body diodes)
ESC_LIMIT_MOTORING = 3  # I_m = +I_lim
ESC_LIMIT_BRAKING = 4  # I_m = −I_lim


@kernel(forceinline=True)
def esc_state(throttle: float, v_bus: float, emf_v: float, rm: float, i_limit: float,
              pwm: int, brake_on_stop: bool) -> tuple[int, float]:
    """(ESC_* class, duty d_e that sets the motor voltage d_e·V) of one ESC at ``v_bus``,
    for a motor with back-EMF ``emf_v``; d_e of the limited classes is computed by the
    caller from the limited current (it is (R_m·I_m + K_e·Ω)/V)."""
    d = min(1.0, max(0.0, throttle))
    # driven: the bridge carries current both ways (synchronous PWM, or the shorted winding
    # of brake-on-stop); otherwise only the positive current of the duty, or the diodes'
    driven = brake_on_stop if d <= 0.0 else pwm == ESC_PWM_SYNCHRONOUS
    drop = d * v_bus - emf_v  # R_m · I_m at duty d
    lim_drop = i_limit * rm
    if drop >= lim_drop:
        return ESC_LIMIT_MOTORING, d
    if drop >= 0.0:
        return ESC_MOTORING, d
    if driven:
        if drop <= -lim_drop:
            return ESC_LIMIT_BRAKING, d
        return ESC_BRAKING, d
    if emf_v > v_bus:
        # the body diodes rectify the back-EMF into the bus (not limited: passive)
        return ESC_BRAKING, 1.0
    return ESC_OFF, 0.0


@kernel
def esc_currents(throttle: float, v_bus: float, speed_rad_s: float, ke: float, rm: float,
                 i_limit: float, eta: float, pwm: int, brake_on_stop: bool
                 ) -> tuple[float, float]:
    """(motor phase current, current drawn from the bus) of one ESC, A.

    The bus current is d_e·I_m/η motoring and d_e·I_m·η braking, with d_e the duty
    that really sets the motor voltage d_e·V = R_m·I_m + K_e·Ω — below the commanded
    throttle when the ESC limits the current."""
    emf = ke * speed_rad_s
    cls, de = esc_state(throttle, v_bus, emf, rm, i_limit, pwm, brake_on_stop)
    if cls == ESC_OFF:
        return 0.0, 0.0
    if cls == ESC_LIMIT_MOTORING or cls == ESC_LIMIT_BRAKING:
        i_m = i_limit if cls == ESC_LIMIT_MOTORING else -i_limit
        p_m = (rm * i_m + emf) * i_m  # power into the motor's terminals
        return i_m, p_m * (1.0 / eta if i_m >= 0.0 else eta) * (1.0 / v_bus)
    i_m = (de * v_bus - emf) * (1.0 / rm)
    return i_m, de * i_m * (1.0 / eta if i_m >= 0.0 else eta)


@kernel(forceinline=True)
def _bus_pass(throttle: np.ndarray, speed_rad_s: np.ndarray, v: float, emf_v: float,
              r_int: float, i_aux: float, ke: float, rm: float, i_limit: float,
              eta: float, inv_eta: float, pwm: int, brake_on_stop: bool) -> tuple[float, int]:
    """One solve of the bus balance with each ESC classified at voltage ``v``; returns
    (the solved voltage, the classification's signature: three bits a rotor).

    Written in the motors' voltage drops R_m·I_m = d_e V − K_e Ω (no division by R_m
    per rotor). An unlimited ESC draws c d_e I_m (c = 1/η motoring, η braking), linear
    in V; a limited one the constant power c P_m over V (P_m = (R_m I_m + K_e Ω) I_m).
    With a = R_m + R_i Σ c d_e², b = R_m (E − R_i I_aux) + R_i Σ c d_e K_e Ω and
    p = Σ c P_m: a V² − b V + R_m R_i p = 0, the larger root. Without limited ESCs
    V = b / a; if the pack cannot deliver p at all (negative discriminant) the
    voltage of most power, b / 2a.
    """
    n = throttle.shape[0]
    a = rm
    rhs = 0.0  # R_i Σ c d_e K_e Ω over the unlimited ESCs
    p_lim = 0.0  # Σ c P_m over the limited ones
    sig = 0
    for i in range(n):
        emf_m = ke * speed_rad_s[i]
        cls, de = esc_state(throttle[i], v, emf_m, rm, i_limit, pwm, brake_on_stop)
        sig |= cls << (3 * min(i, 20))  # rotors past the 21st are never compared
        if cls == ESC_LIMIT_MOTORING:
            p_lim += inv_eta * (rm * i_limit + emf_m) * i_limit
        elif cls == ESC_LIMIT_BRAKING:
            p_lim -= eta * (emf_m - rm * i_limit) * i_limit
        elif cls != ESC_OFF:
            c = inv_eta if cls == ESC_MOTORING else eta
            a += r_int * c * de * de
            rhs += r_int * c * de * emf_m
    b = rm * (emf_v - r_int * i_aux) + rhs
    if p_lim == 0.0:
        return b / a, sig
    disc = b * b - 4.0 * a * rm * r_int * p_lim
    if disc < 0.0:
        return b / (2.0 * a), sig
    return (b + math.sqrt(disc)) / (2.0 * a), sig


@kernel(forceinline=True)
def _bus_signature(throttle: np.ndarray, speed_rad_s: np.ndarray, v: float, ke: float,
                   rm: float, i_limit: float, pwm: int, brake_on_stop: bool) -> int:
    """The classification :func:`_bus_pass` would make at voltage ``v`` (no solve)."""
    sig = 0
    for i in range(throttle.shape[0]):
        cls, _ = esc_state(throttle[i], v, ke * speed_rad_s[i], rm, i_limit, pwm,
                           brake_on_stop)
        sig |= cls << (3 * min(i, 20))
    return sig


@kernel(forceinline=True)
def bus_voltage(throttle: np.ndarray, speed_rad_s: np.ndarray, emf_v: float, r_int: float,
                i_aux: float, ke: float, rm: float, i_limit: float, eta: float, pwm: int,
                brake_on_stop: bool) -> float:
    """Loaded pack voltage V = E − R_i·I_total, solved with the ESCs' bus currents.

    The bus currents depend on V and V on their sum; with each ESC's class (off,
    motoring, braking, at ± its limit) fixed the balance is a quadratic solved
    exactly; the ESCs are then re-classified at the solved voltage and the balance
    re-solved (a few passes, exact at the end).

    A pass depends on V only through how it classifies each ESC, so when the solved
    voltage classifies them as the pass did, the next pass would return the same
    voltage bit for bit: that check replaces the confirming pass (same result, about
    half the work).
    """
    n = throttle.shape[0]
    inv_eta = 1.0 / eta
    v = emf_v
    for it in range(4):
        v_new, sig = _bus_pass(throttle, speed_rad_s, v, emf_v, r_int, i_aux, ke, rm, i_limit,
                               eta, inv_eta, pwm, brake_on_stop)
        if abs(v_new - v) < 1e-12 * max(1.0, abs(v)) or it == 3:
            return v_new
        # the signature holds 3 bits a rotor; beyond 21 rotors run the full passes
        if n <= 21 and _bus_signature(throttle, speed_rad_s, v_new, ke, rm, i_limit, pwm,
                                      brake_on_stop) == sig:
            return v_new
        v = v_new
    return v


@kernel
def shaft_acceleration(i_motor: float, speed_rad_s: float, kt: float, i0: float,
                       load_torque_nm: float, j_rotor: float) -> float:
    """dΩ/dt = (K_t (I − I_0) − Q) / J against the propeller's shaft torque Q; the no-load
    loss I_0 acts as friction, so a stopped rotor is not driven backwards."""
    om = max(0.0, speed_rad_s)
    loss = i0 if (om > 0.0 or i_motor > i0) else min(i_motor, i0)
    rate = (kt * (i_motor - loss) - load_torque_nm) * (1.0 / j_rotor)
    if speed_rad_s <= 0.0 and rate < 0.0:
        return 0.0
    return rate


@kernel
def motor_speed_rate(i_motor: float, speed_rad_s: float, kt: float, i0: float, b: float,
                     j_rotor: float) -> float:
    """dΩ/dt against the static propeller torque b Ω² (:func:`shaft_acceleration`)."""
    om = max(0.0, speed_rad_s)
    return shaft_acceleration(i_motor, speed_rad_s, kt, i0, b * om * om, j_rotor)


@njit(cache=True)
def steady_throttle(speed_rad_s: float, v_bus: float, kt: float, rm: float, i0: float,
                    b: float) -> tuple[float, float]:
    """(throttle, motor current) that hold ``speed_rad_s`` against the prop load at ``v_bus``."""
    i_m = b * speed_rad_s * speed_rad_s / kt + i0
    return (i_m * rm + kt * speed_rad_s) / v_bus, i_m


@njit(cache=True)
def full_throttle_speed(v_bus: float, kt: float, rm: float, i0: float, b: float,
                        i_limit: float) -> float:
    """Steady speed at throttle 1: K_t((V − K_t Ω)/R_m − I_0) = b Ω² (current limited)."""
    # b Ω² + (K_t²/R_m) Ω − K_t (V/R_m − I_0) = 0
    qa = b
    qb = kt * kt / rm
    qc = -kt * (v_bus / rm - i0)
    om = (-qb + math.sqrt(qb * qb - 4.0 * qa * qc)) / (2.0 * qa)
    i_m = (v_bus - kt * om) / rm
    if i_m > i_limit:
        om = math.sqrt(max(0.0, kt * (i_limit - i0) / b))
    return om
