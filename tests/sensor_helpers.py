"""Truth trajectories and error metrics for the sensor and estimator tests."""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.spatial.transform import Rotation

from copterlab.estimation import (
    estimator_init,
    estimator_replay,
    estimator_step,
    new_estimator_state,
)
from copterlab.estimation.layout import EO_HORIZON, EO_SIZE, EO_T_HORIZON, EP_DT, KS_P

# numba through copterlab.jit: importing copterlab first sets numba's cache folder
from copterlab.jit import njit
from copterlab.sensors import (
    load_profile,
    new_measurements,
    new_sensor_state,
    pack_sensors,
    sensors_replay,
)
from copterlab.sensors.kernels import imu_record


def _euler(t):
    """ZYX angles (roll, pitch, yaw) and their first derivatives of the test path."""
    roll = 0.1 * np.sin(0.4 * t)
    pitch = 0.1 * np.cos(0.2 * t)
    yaw = 0.3 * np.sin(0.1 * t) + 0.05 * t
    d = (0.04 * np.cos(0.4 * t), -0.02 * np.sin(0.2 * t), 0.03 * np.cos(0.1 * t) + 0.05)
    return roll, pitch, yaw, d


def _body_rates(t):
    phi, th, _, (dphi, dth, dpsi) = _euler(t)
    p = dphi - dpsi * np.sin(th)
    q = dth * np.cos(phi) + dpsi * np.sin(phi) * np.cos(th)
    r = -dth * np.sin(phi) + dpsi * np.cos(phi) * np.cos(th)
    return np.stack([p, q, r], axis=-1)


def path_truth(duration: float, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An analytic, `path`-like flight: a horizontal figure eight (≤ 2 m/s) with height
    and heading changes and rolling/pitching of ~6°. Returns (t, X, XD) with X the
    plant layout (13 states) and XD its derivative (v̇ and ω̇ set; the rest unused)."""
    t = np.arange(round(duration / dt)) * dt
    p = np.stack([10 * np.sin(0.2 * t), 5 * np.sin(0.4 * t), -5 - np.sin(0.3 * t)], -1)
    v = np.stack([2 * np.cos(0.2 * t), 2 * np.cos(0.4 * t), -0.3 * np.cos(0.3 * t)], -1)
    a = np.stack([-0.4 * np.sin(0.2 * t), -0.8 * np.sin(0.4 * t), 0.09 * np.sin(0.3 * t)],
                 -1)
    roll, pitch, yaw, _ = _euler(t)
    q = Rotation.from_euler("ZYX", np.stack([yaw, pitch, roll], -1)).as_quat()  # x y z w
    X = np.zeros((t.size, 13))
    X[:, 0:3] = p
    X[:, 3:6] = v
    X[:, 6] = q[:, 3]
    X[:, 7:10] = q[:, :3]
    X[:, 10:13] = _body_rates(t)
    XD = np.zeros_like(X)
    XD[:, 3:6] = a
    h = 1e-5
    XD[:, 10:13] = (_body_rates(t + h) - _body_rates(t - h)) / (2 * h)
    return t, X, XD


def rotation_of(qwxyz: np.ndarray) -> Rotation:
    q = np.asarray(qwxyz)
    return Rotation.from_quat(np.concatenate([q[..., 1:4], q[..., :1]], axis=-1))


def error_state(X: np.ndarray, B: np.ndarray, H: np.ndarray) -> np.ndarray:
    """The 15 error states truth − estimate (δp, δv, δθ body with R = R̂ Exp(δθ), δb_g,
    δb_a) of horizon states ``H`` (n, 16) against the truth ``X`` and true biases ``B``
    at the same times."""
    e = np.empty((H.shape[0], 15))
    e[:, 0:6] = X[:, 0:6] - H[:, 0:6]
    e[:, 6:9] = (rotation_of(H[:, 6:10]).inv() * rotation_of(X[:, 6:10])).as_rotvec()
    e[:, 9:15] = B - H[:, 10:16]
    return e


def run_estimator(SP, EP, X, XD, x0_guess):
    """Sensors then estimator over a truth; returns (Y, B, XE, EO)."""
    ss = new_sensor_state(SP)
    Y, B = sensors_replay(X, XD, SP, ss, new_measurements(SP), 0)
    es = new_estimator_state()
    estimator_init(EP, es, x0_guess, 0.0)
    XE, EO = estimator_replay(X, Y, EP, es, 0)
    return Y, B, XE, EO


def horizon_rows(EO: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Rows of ``EO`` just after each filter period, and the truth index of each one's
    horizon time."""
    th = EO[:, EO_T_HORIZON]
    rows = np.flatnonzero(np.diff(th, prepend=th[0]) > 0)
    return rows, np.rint(th[rows] / dt).astype(int)


@njit
def _replay_with_covariance(X, Y, EP, es, every):
    """estimator_replay that also keeps the EKF covariance after each filter period."""
    n = Y.shape[0]
    EO = np.zeros((n, EO_SIZE))
    xe = np.zeros(13)
    eo = np.zeros(EO_SIZE)
    PS = np.zeros((n // every + 2, 15, 15))
    rows = np.zeros(n // every + 2, dtype=np.int64)
    m = 0
    last = -1.0
    dt = EP[EP_DT]
    for j in range(n):
        estimator_step(j * dt, X[j], Y[j], EP, es, xe, eo)
        EO[j] = eo
        if eo[EO_T_HORIZON] != last and j > 0 and m < PS.shape[0]:
            last = eo[EO_T_HORIZON]
            for a in range(15):
                for b in range(15):
                    PS[m, a, b] = es[KS_P + a * 15 + b]
            rows[m] = j
            m += 1
    return EO, PS[:m], rows[:m]


def run_with_covariance(SP, EP, X, XD, x0_guess, every):
    """Sensors then EKF; returns (Y, B, EO, P per filter period, their EO rows)."""
    ss = new_sensor_state(SP)
    Y, B = sensors_replay(X, XD, SP, ss, new_measurements(SP), 0)
    es = new_estimator_state()
    estimator_init(EP, es, x0_guess, 0.0)
    EO, PS, rows = _replay_with_covariance(X, Y, EP, es, every)
    return Y, B, EO, PS, rows


def pixhawk_allan_record():
    """160 000 s of the pixhawk IMU at rest (sampled at 25 Hz, filter and quantisation
    off: both are checked separately) in 0.2 s bin means: (profile, (n, 6) record)."""
    p = load_profile("pixhawk")
    imu = dataclasses.replace(p.imu, rate_hz=25.0, lpf_hz=0.0,
                              gyro=dataclasses.replace(p.imu.gyro, resolution=0.0),
                              accel=dataclasses.replace(p.imu.accel, resolution=0.0))
    prof = dataclasses.replace(p, imu=imu, baro=None, gps=None, mag=None)
    SP = pack_sensors(prof, dt=0.04, seed=5)
    x = np.zeros(13)
    x[6] = 1.0
    return prof, imu_record(SP, new_sensor_state(SP), x, np.zeros(13), 4_000_000, 5)


__all__ = ["EO_HORIZON", "MODELLED", "error_state", "horizon_rows", "path_truth", "rotation_of",
           "pixhawk_allan_record", "run_estimator",
           "run_with_covariance"]


# Only errors the EKF models: white noise, bias random walk, turn-on bias; GPS white
# noise with latency; barometer white noise (no filter, quantisation, scale factor,
# misalignment, wander or drift).
MODELLED = {
    "name": "modelled",
    "imu": {"rate_hz": 1000,
            "gyro": {"noise_density_rad_s_rthz": 8.7e-5, "random_walk_rad_s_rts": 2e-5,
                     "turn_on_bias_rad_s": 2e-3},
            "accel": {"noise_density_m_s2_rthz": 3.9e-3, "random_walk_m_s2_rts": 2e-4,
                      "turn_on_bias_m_s2": 0.05}},
    "gps": {"rate_hz": 5, "latency_s": 0.1, "pos_noise_m": [0.5, 1.0],
            "vel_noise_m_s": [0.1, 0.2]},
    "baro": {"rate_hz": 50, "noise_m": 0.3},
}
