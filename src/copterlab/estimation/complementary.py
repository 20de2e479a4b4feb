"""Complementary filters: Mahony attitude with gyro-bias estimation, and a third-order
position/velocity filter per world axis (layer 4).

Attitude (Mahony, Hamel & Pflimlin 2008, explicit complementary filter): with the
measured down direction v_m = −f/|f| (the accelerometer, used while | |f| − g | is
within the gate) and the estimated one v̂ = R̂ᵀ e_d, the correction is e = v_m × v̂;
the heading error ψ_m − ψ̂ from the magnetometer (field levelled by R̂, less the
declination) adds e_ψ = (ψ_m − ψ̂)·R̂ᵀ e_d. Then ω̂ = ω_m − b̂ + k_P e + k_ψ e_ψ,
ḃ = −k_I (e + e_ψ), q ← q ⊗ Exp(ω̂ dt).

GPS-aided levelling: a multirotor's accelerometer sees the thrust's direction, not
gravity's, so levelling on f tilts the estimate toward the thrust whenever the vehicle
accelerates, the inertial velocity then follows the wrong tilt, and a position loop
closed on it accelerates the vehicle further (on `pixhawk` the filter crashed `hover`
and `path`). With a GPS the reference is the vehicle's measured acceleration instead:
over each interval between two GPS velocities (at their times of validity, so the
latency drops out), the estimated world specific force F̂ = Δ(∫R̂f dt)/Δt, read from a
ring of the last IMU samples, is compared with F = Δv_GPS/Δt − g e_d, and the world
error e_w = F̂/|F̂| × F/|F| (which is the Mahony e above, rotated to the world, when
the vehicle does not accelerate) is held until the next fix and applied as R̂ᵀ e_w
(the idea of ArduPilot's DCM and of PX4's attitude_estimator_q ATT_ACC_COMP, time-
aligned). It is used while the last GPS velocity is younger than EP_CF_GPS_AID; then
the filter levels on f again.

Position: per axis, p̂ and v̂ are predicted with a = R̂ f + g e_d − b̂_a and corrected
at each measurement of that axis (GPS north/east; down from the rangefinder while it is
valid, else the barometer) with gains 3ω, 3ω², ω³ (triple pole at −ω) times the time
since the axis' last correction; the horizontal velocity and accelerometer bias are also
corrected by the GPS velocity, gains 2ζω_v and ω_v² (ζ 0.7, EP_CF_W_V). A GPS fix is
compared with the estimate at its time of validity (a ring of the last CF_HIST_LEN IMU
samples' horizontal positions and velocities, as ArduPilot's AP_InertialNav kept for its
GPS lag) and the difference corrects the present estimate. While the rangefinder is
valid the baro's bias b̂ (its drift) is learnt as its height less the estimate's, low-
passed with time constant τ_b (EP_CF_TAU_B); when the range is lost the baro corrects
the height as z + b̂, so the switch makes no step of the drift's size (PX4's EKF2 learns
its baro offset alike). Without a sensor for an axis its position and velocity read 0.
"""

from __future__ import annotations

import math

import numpy as np

from copterlab.estimation.ekf import quat_step
from copterlab.estimation.layout import (
    CF_BA,
    CF_BARO_T,
    CF_BB,
    CF_BG,
    CF_E_W,
    CF_GPS_V,
    CF_GPS_VT,
    CF_HIST,
    CF_HIST_HEAD,
    CF_HIST_LEN,
    CF_HIST_N,
    CF_HIST_STRIDE,
    CF_LAST_T,
    CF_P,
    CF_Q,
    CF_RNG_OK,
    CF_S,
    CF_S_P,
    CF_SIZE,
    CF_V,
    EP_CF_ACC_GATE,
    EP_CF_GPS_AID,
    EP_CF_KI,
    EP_CF_KMAG,
    EP_CF_KP,
    EP_CF_TAU_B,
    EP_CF_W_H,
    EP_CF_W_V,
    EP_CF_W_XY,
    EP_DECL,
    EP_GRAVITY,
    EP_HAS_ACCEL,
    EP_HAS_BARO,
    EP_HAS_GPS,
    EP_HAS_MAG,
    EP_HAS_RANGE,
    EP_IMU_DT,
)
from copterlab.frames import quat_to_rotmat_scalar
from copterlab.jit import kernel
from copterlab.sensors.pack import (
    Y_ACCEL,
    Y_BARO_H,
    Y_BARO_NEW,
    Y_GPS_FIX,
    Y_GPS_NEW,
    Y_GPS_POS,
    Y_GPS_T,
    Y_GPS_VEL,
    Y_GYRO,
    Y_IMU_NEW,
    Y_MAG,
    Y_MAG_NEW,
    Y_RANGE,
    Y_RANGE_NEW,
    Y_RANGE_VALID,
)

# ``@kernel`` functions allocate nothing, raise nothing and call only other kernels
# (copterlab/jit.py).


@kernel
def cf_init(EP: np.ndarray, es: np.ndarray, x0: np.ndarray, t0: float) -> None:
    """Start from the guess ``x0`` (plant layout) at ``t0`` with zero biases."""
    for i in range(CF_SIZE):
        es[i] = 0.0
    for i in range(4):
        es[CF_Q + i] = x0[6 + i]
    for c in range(3):
        es[CF_P + c] = x0[c]
        es[CF_V + c] = x0[3 + c]
        es[CF_LAST_T + c] = t0


@kernel
def _correct_axis(EP: np.ndarray, es: np.ndarray, c: int, e: float, t: float,
                  w: float) -> None:
    """Correct axis ``c`` by the innovation ``e`` (measured less estimated position)."""
    dt = t - es[CF_LAST_T + c]
    es[CF_LAST_T + c] = t
    if dt <= 0.0:
        return
    if dt * w > 0.5:  # a long gap: a full step would overshoot
        dt = 0.5 / w
    es[CF_P + c] += 3.0 * w * dt * e
    es[CF_V + c] += 3.0 * w * w * dt * e
    es[CF_BA + c] -= w * w * w * dt * e


@kernel
def _history_push(es: np.ndarray, t: float) -> None:
    """Record the present horizontal position estimate and ∫R̂f dt at ``t`` in the ring."""
    head = (int(es[CF_HIST_HEAD]) + 1) % CF_HIST_LEN
    es[CF_HIST_HEAD] = head
    o = CF_HIST + CF_HIST_STRIDE * head
    es[o] = t
    es[o + 1] = es[CF_P]
    es[o + 2] = es[CF_P + 1]
    for c in range(3):
        es[o + 3 + c] = es[CF_S + c]
    es[o + 6] = es[CF_V]
    es[o + 7] = es[CF_V + 1]
    if es[CF_HIST_N] < CF_HIST_LEN:
        es[CF_HIST_N] += 1.0


@kernel
def _history_at(es: np.ndarray, t: float) -> int:
    """The slot of the newest recorded sample not after ``t`` (the oldest one if all are
    later), −1 if none is recorded: its position (p_n, p_e) at +1, +2, ∫R̂f dt at +3…+5,
    velocity (v_n, v_e) at +6, +7."""
    n = int(es[CF_HIST_N])
    if n == 0:
        return -1
    head = int(es[CF_HIST_HEAD])
    o = CF_HIST + CF_HIST_STRIDE * head
    for k in range(n):
        o = CF_HIST + CF_HIST_STRIDE * ((head - k) % CF_HIST_LEN)
        if es[o] <= t:
            break
    return o


@kernel
def _gps_level(EP: np.ndarray, es: np.ndarray, y: np.ndarray, o: int, t_v: float,
               g: float) -> None:
    """The GPS-aided levelling error over the interval since the last GPS velocity (module
    docstring), and this fix's velocity, time and ∫R̂f dt kept for the next one."""
    dtv = t_v - es[CF_GPS_VT]
    if o >= 0 and es[CF_GPS_VT] > 0.0 and dtv > 0.0:
        m0 = (es[o + 3] - es[CF_S_P]) / dtv  # F̂, world
        m1 = (es[o + 4] - es[CF_S_P + 1]) / dtv
        m2 = (es[o + 5] - es[CF_S_P + 2]) / dtv
        f0 = (y[Y_GPS_VEL] - es[CF_GPS_V]) / dtv  # F = Δv/Δt − g e_d
        f1 = (y[Y_GPS_VEL + 1] - es[CF_GPS_V + 1]) / dtv
        f2 = (y[Y_GPS_VEL + 2] - es[CF_GPS_V + 2]) / dtv - g
        nm = math.sqrt(m0 * m0 + m1 * m1 + m2 * m2)
        nf = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2)
        if nm > 0.0 and nf > 0.0 and abs(nf - g) < EP[EP_CF_ACC_GATE] * g:
            k = 1.0 / (nm * nf)
            es[CF_E_W] = (m1 * f2 - m2 * f1) * k
            es[CF_E_W + 1] = (m2 * f0 - m0 * f2) * k
            es[CF_E_W + 2] = (m0 * f1 - m1 * f0) * k
        else:
            es[CF_E_W] = 0.0
            es[CF_E_W + 1] = 0.0
            es[CF_E_W + 2] = 0.0
    for c in range(3):
        es[CF_GPS_V + c] = y[Y_GPS_VEL + c]
        es[CF_S_P + c] = es[o + 3 + c] if o >= 0 else es[CF_S + c]
    es[CF_GPS_VT] = t_v


@kernel
def cf_step(t: float, x: np.ndarray, y: np.ndarray, EP: np.ndarray, es: np.ndarray,
            xe: np.ndarray, eo: np.ndarray) -> None:
    """One physics step of the complementary filters; writes ``xe`` (the estimator
    registry's step; the true state ``x`` is not read)."""
    g = EP[EP_GRAVITY]
    if y[Y_IMU_NEW] > 0.0:
        dt = EP[EP_IMU_DT]
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = quat_to_rotmat_scalar(
            es[CF_Q], es[CF_Q + 1], es[CF_Q + 2], es[CF_Q + 3])
        ex = 0.0
        ey = 0.0
        ez = 0.0
        fx, fy, fz = y[Y_ACCEL], y[Y_ACCEL + 1], y[Y_ACCEL + 2]
        aided = (EP[EP_HAS_GPS] > 0.0 and es[CF_GPS_VT] > 0.0
                 and t - es[CF_GPS_VT] < EP[EP_CF_GPS_AID])
        if EP[EP_HAS_ACCEL] > 0.0 and aided:
            kp = EP[EP_CF_KP]
            ew0, ew1, ew2 = es[CF_E_W], es[CF_E_W + 1], es[CF_E_W + 2]
            ex = kp * (r00 * ew0 + r10 * ew1 + r20 * ew2)  # R̂ᵀ e_w
            ey = kp * (r01 * ew0 + r11 * ew1 + r21 * ew2)
            ez = kp * (r02 * ew0 + r12 * ew1 + r22 * ew2)
        elif EP[EP_HAS_ACCEL] > 0.0:
            fn = math.sqrt(fx * fx + fy * fy + fz * fz)
            if fn > 0.0 and abs(fn - g) < EP[EP_CF_ACC_GATE] * g:
                mx, my, mz = -fx / fn, -fy / fn, -fz / fn
                vx, vy, vz = r20, r21, r22  # R̂ᵀ e_d
                kp = EP[EP_CF_KP]
                ex = kp * (my * vz - mz * vy)
                ey = kp * (mz * vx - mx * vz)
                ez = kp * (mx * vy - my * vx)
        if EP[EP_HAS_MAG] > 0.0 and y[Y_MAG_NEW] > 0.0:
            mx, my, mz = y[Y_MAG], y[Y_MAG + 1], y[Y_MAG + 2]
            mn = r00 * mx + r01 * my + r02 * mz
            me = r10 * mx + r11 * my + r12 * mz
            nu = EP[EP_DECL] - math.atan2(me, mn)
            nu = math.atan2(math.sin(nu), math.cos(nu))
            k = EP[EP_CF_KMAG] * nu
            ex += k * r20
            ey += k * r21
            ez += k * r22
        ki = EP[EP_CF_KI] / max(EP[EP_CF_KP], 1e-12)
        es[CF_BG] -= ki * ex * dt
        es[CF_BG + 1] -= ki * ey * dt
        es[CF_BG + 2] -= ki * ez * dt
        wx = y[Y_GYRO] - es[CF_BG] + ex
        wy = y[Y_GYRO + 1] - es[CF_BG + 1] + ey
        wz = y[Y_GYRO + 2] - es[CF_BG + 2] + ez
        quat_step(es, CF_Q, wx * dt, wy * dt, wz * dt)
        if EP[EP_HAS_ACCEL] > 0.0:
            an = r00 * fx + r01 * fy + r02 * fz - es[CF_BA]
            ae = r10 * fx + r11 * fy + r12 * fz - es[CF_BA + 1]
            ad = r20 * fx + r21 * fy + r22 * fz + g - es[CF_BA + 2]
            for c in range(3):
                a = an if c == 0 else (ae if c == 1 else ad)
                es[CF_P + c] += (es[CF_V + c] + 0.5 * a * dt) * dt
                es[CF_V + c] += a * dt
        if EP[EP_HAS_GPS] > 0.0:
            es[CF_S] += (r00 * fx + r01 * fy + r02 * fz) * dt
            es[CF_S + 1] += (r10 * fx + r11 * fy + r12 * fz) * dt
            es[CF_S + 2] += (r20 * fx + r21 * fy + r22 * fz) * dt
            _history_push(es, t)
    if EP[EP_HAS_GPS] > 0.0 and y[Y_GPS_NEW] > 0.0 and y[Y_GPS_FIX] > 0.0:
        t_v = y[Y_GPS_T]
        o = _history_at(es, t_v)
        for c in range(2):
            e = y[Y_GPS_POS + c] - (es[o + 1 + c] if o >= 0 else es[CF_P + c])
            _correct_axis(EP, es, c, e, t, EP[EP_CF_W_XY])
        wv = EP[EP_CF_W_V]
        dtv = t_v - es[CF_GPS_VT]
        if wv > 0.0 and o >= 0 and es[CF_GPS_VT] > 0.0 and dtv > 0.0:
            h = min(dtv, 0.5 / wv)
            for c in range(2):
                ev = y[Y_GPS_VEL + c] - es[o + 6 + c]
                es[CF_V + c] += 1.4 * wv * h * ev
                es[CF_BA + c] -= wv * wv * h * ev
        _gps_level(EP, es, y, o, t_v, g)
    if EP[EP_HAS_RANGE] > 0.0 and y[Y_RANGE_NEW] > 0.0:
        es[CF_RNG_OK] = 1.0 if y[Y_RANGE_VALID] > 0.0 else 0.0
    rng = (EP[EP_HAS_RANGE] > 0.0 and y[Y_RANGE_NEW] > 0.0 and y[Y_RANGE_VALID] > 0.0)
    if rng:
        qx, qy = es[CF_Q + 1], es[CF_Q + 2]
        c22 = 1.0 - 2.0 * (qx * qx + qy * qy)
        _correct_axis(EP, es, 2, -y[Y_RANGE] * c22 - es[CF_P + 2], t, EP[EP_CF_W_H])
    if EP[EP_HAS_BARO] > 0.0 and y[Y_BARO_NEW] > 0.0:
        dtb = t - es[CF_BARO_T]
        es[CF_BARO_T] = t
        tau = EP[EP_CF_TAU_B]
        if es[CF_RNG_OK] > 0.0:
            if tau > 0.0 and dtb > 0.0:  # the baro's height less the range-held estimate
                es[CF_BB] += min(1.0, dtb / tau) * (y[Y_BARO_H] + es[CF_P + 2] - es[CF_BB])
        elif not rng:
            _correct_axis(EP, es, 2, -(y[Y_BARO_H] - es[CF_BB]) - es[CF_P + 2], t,
                          EP[EP_CF_W_H])
    for c in range(3):
        known = (EP[EP_HAS_GPS] > 0.0) if c < 2 else (EP[EP_HAS_BARO] > 0.0
                                                       or EP[EP_HAS_RANGE] > 0.0)
        xe[c] = es[CF_P + c] if known else 0.0
        xe[3 + c] = es[CF_V + c] if known else 0.0
        xe[10 + c] = y[Y_GYRO + c] - es[CF_BG + c]
    for i in range(4):
        xe[6 + i] = es[CF_Q + i]
