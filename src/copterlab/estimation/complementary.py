"""Complementary filters: Mahony attitude with gyro-bias estimation, and a third-order
position/velocity filter per world axis (layer 4).

Attitude (Mahony, Hamel & Pflimlin 2008, explicit complementary filter): with the
measured down direction v_m = −f/|f| (the accelerometer, used while | |f| − g | is
within the gate) and the estimated one v̂ = R̂ᵀ e_d, the correction is e = v_m × v̂;
the heading error ψ_m − ψ̂ from the magnetometer (field levelled by R̂, less the
declination) adds e_ψ = (ψ_m − ψ̂)·R̂ᵀ e_d. Then ω̂ = ω_m − b̂ + k_P e + k_ψ e_ψ,
ḃ = −k_I (e + e_ψ), q ← q ⊗ Exp(ω̂ dt).

Position: per axis, p̂ and v̂ are predicted with a = R̂ f + g e_d − b̂_a and corrected at
each measurement of that axis (GPS north/east; down from the rangefinder while it is
valid, else the barometer) with gains 3ω, 3ω², ω³ (triple pole at −ω) times the time
since the axis' last correction. While the rangefinder is valid the baro's bias b̂ (its
drift) is learnt as its height less the estimate's, low-passed with time constant
τ_b (EP_CF_TAU_B); when the range is lost the baro corrects the height as z + b̂, so the
switch makes no step of the drift's size (PX4's EKF2 learns its baro offset alike). The
GPS latency is not compensated here (the EKF does); without a sensor for an axis its
position and velocity read 0.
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
    CF_LAST_T,
    CF_P,
    CF_Q,
    CF_RNG_OK,
    CF_SIZE,
    CF_V,
    EP_CF_ACC_GATE,
    EP_CF_KI,
    EP_CF_KMAG,
    EP_CF_KP,
    EP_CF_TAU_B,
    EP_CF_W_H,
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
def _correct_axis(EP: np.ndarray, es: np.ndarray, c: int, z: float, t: float,
                  w: float) -> None:
    dt = t - es[CF_LAST_T + c]
    es[CF_LAST_T + c] = t
    if dt <= 0.0:
        return
    if dt * w > 0.5:  # a long gap: a full step would overshoot
        dt = 0.5 / w
    e = z - es[CF_P + c]
    es[CF_P + c] += 3.0 * w * dt * e
    es[CF_V + c] += 3.0 * w * w * dt * e
    es[CF_BA + c] -= w * w * w * dt * e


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
        if EP[EP_HAS_ACCEL] > 0.0:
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
    if EP[EP_HAS_GPS] > 0.0 and y[Y_GPS_NEW] > 0.0 and y[Y_GPS_FIX] > 0.0:
        for c in range(2):
            _correct_axis(EP, es, c, y[Y_GPS_POS + c], t, EP[EP_CF_W_XY])
    if EP[EP_HAS_RANGE] > 0.0 and y[Y_RANGE_NEW] > 0.0:
        es[CF_RNG_OK] = 1.0 if y[Y_RANGE_VALID] > 0.0 else 0.0
    rng = (EP[EP_HAS_RANGE] > 0.0 and y[Y_RANGE_NEW] > 0.0 and y[Y_RANGE_VALID] > 0.0)
    if rng:
        qx, qy = es[CF_Q + 1], es[CF_Q + 2]
        c22 = 1.0 - 2.0 * (qx * qx + qy * qy)
        _correct_axis(EP, es, 2, -y[Y_RANGE] * c22, t, EP[EP_CF_W_H])
    if EP[EP_HAS_BARO] > 0.0 and y[Y_BARO_NEW] > 0.0:
        dtb = t - es[CF_BARO_T]
        es[CF_BARO_T] = t
        tau = EP[EP_CF_TAU_B]
        if es[CF_RNG_OK] > 0.0:
            if tau > 0.0 and dtb > 0.0:  # the baro's height less the range-held estimate
                es[CF_BB] += min(1.0, dtb / tau) * (y[Y_BARO_H] + es[CF_P + 2] - es[CF_BB])
        elif not rng:
            _correct_axis(EP, es, 2, -(y[Y_BARO_H] - es[CF_BB]), t, EP[EP_CF_W_H])
    for c in range(3):
        known = (EP[EP_HAS_GPS] > 0.0) if c < 2 else (EP[EP_HAS_BARO] > 0.0
                                                       or EP[EP_HAS_RANGE] > 0.0)
        xe[c] = es[CF_P + c] if known else 0.0
        xe[3 + c] = es[CF_V + c] if known else 0.0
        xe[10 + c] = y[Y_GYRO + c] - es[CF_BG + c]
    for i in range(4):
        xe[6 + i] = es[CF_Q + i]
