"""Reading real PX4 ULog flight logs with pyulog (layer 9).

:func:`log_info` summarises a log (vehicle type, duration, topics with their rates,
flight phases, the parameters that matter to the model); :func:`flight_data` puts
the samples the model comparison needs on one time grid
(:class:`copterlab.identify.FlightData`). pyulog is an optional dependency (the
``ulog`` extra); without it both raise one line saying how to install it.

Conventions of the topics read (PX4 uORB, every one body FRD / world NED):

* ``vehicle_attitude.q`` — body → NED, scalar first (ours);
* ``vehicle_angular_velocity.xyz`` (its ``xyz_derivative`` where logged), else
  ``sensor_combined.gyro_rad``; ``vehicle_angular_acceleration.xyz`` where logged;
* ``vehicle_acceleration.xyz`` (bias-corrected specific force), else
  ``sensor_combined.accelerometer_m_s2``;
* ``vehicle_local_position`` ``vx, vy, vz`` and ``z``;
* ``actuator_motors.control`` (v1.14+, normalised [0, 1]), else ``actuator_outputs``
  multi-instance 0 (PWM µs, normalised by the PWM parameters, ``PWM_MAIN_FUNCn`` 101…
  naming the motor channels where present);
* ``battery_status.voltage_v``; ``vehicle_status.arming_state`` (2 = armed in every
  PX4 version); ``vehicle_land_detected.landed``; ``vtol_vehicle_status``.

The grid is the motor topic's own timestamps (the slowest signal the model needs);
the others are interpolated to it after smoothing over the grid step.
"""

from __future__ import annotations

import contextlib
import io
import math
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from copterlab.errors import InputError
from copterlab.identify import FlightData
from copterlab.io.ulog import MAGIC

MAV_TYPES = {0: "generic", 1: "fixed wing", 2: "quadrotor", 3: "coaxial helicopter",
             4: "helicopter", 13: "hexarotor", 14: "octorotor", 15: "tricopter",
             19: "VTOL tailsitter (duo)", 20: "VTOL tailsitter (quad)", 21: "VTOL tiltrotor",
             22: "VTOL (fixed rotors)", 23: "VTOL tailsitter"}
ARMED = 2  # vehicle_status.arming_state: ARMED in every PX4 version
# vtol_vehicle_status.vehicle_vtol_state (v1.14+): 1/2 transitions, 3 MC, 4 FW
VTOL_MC = 3
MODEL_PARAMS = ("MAV_TYPE", "SYS_AUTOSTART", "CA_AIRFRAME", "CA_ROTOR_COUNT", "MOT_ORDERING",
                "MPC_THR_HOVER", "MPC_THR_MIN", "MPC_THR_MAX", "MPC_THR_CURVE", "THR_MDL_FAC",
                "PWM_MIN", "PWM_MAX", "PWM_DISARMED", "PWM_MAIN_MIN", "PWM_MAIN_MAX",
                "PWM_MAIN_DISARM", "PWM_MAIN_RATE", "PWM_RATE", "BAT_N_CELLS", "BAT_V_CHARGED",
                "BAT_V_EMPTY", "BAT_R_INTERNAL", "BAT_CAPACITY", "MOT_SLEW_MAX",
                "IMU_GYRO_CUTOFF", "IMU_ACCEL_CUTOFF", "IMU_DGYRO_CUTOFF")
AIRBORNE_MARGIN_S = 0.5  # dropped after take-off and before touch-down (ground contact)
LIFTOFF_HEIGHT_M = 0.2  # airborne: this far above the height while armed on the ground


def _pyulog():
    try:
        from pyulog import ULog
    except ImportError:
        raise InputError("reading ULog files needs pyulog: pip install 'copterlab[ulog]'"
                         ) from None
    return ULog


def _truncated(path: Path) -> bool:
    """Whether the file's last message runs past its end (a log cut off while written)."""
    data = path.read_bytes()
    off = 16
    n = len(data)
    while off + 3 <= n:
        (size,) = struct.unpack_from("<H", data, off)
        off += 3 + size
    return off != n


@dataclass
class _Log:
    path: Path
    ulog: object
    t0: int  # µs
    truncated: bool
    corrupt: bool = False  # pyulog found damaged messages and skipped them

    def _datasets(self):
        # a record format without a timestamp is a damaged definition: not a topic
        return [d for d in self.ulog.data_list if "timestamp" in d.data]

    def topics(self) -> dict[str, list]:
        out: dict[str, list] = {}
        for d in self._datasets():
            out.setdefault(d.name, []).append(d)
        for v in out.values():
            v.sort(key=lambda d: d.multi_id)
        return out

    def get(self, name: str, multi_id: int = 0):
        for d in self._datasets():
            if d.name == name and d.multi_id == multi_id:
                return d
        return None

    def time(self, d) -> np.ndarray:
        """The records' times from the log's start, s."""
        ts = d.data["timestamp"].astype(np.int64)
        return (ts - self.t0) / 1e6

    @property
    def params(self) -> dict:
        return self.ulog.initial_parameters


def open_log(path: str | Path) -> _Log:
    """Parse a ULog file (InputError for a missing, non-ULog or header-only file)."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: no such file")
    with p.open("rb") as fh:
        head = fh.read(16)
    if len(head) < 16 or head[:7] != MAGIC:
        raise InputError(f"{p}: not a ULog file (no ULog header)")
    ULog = _pyulog()
    said = io.StringIO()
    try:
        with contextlib.redirect_stdout(said):  # pyulog prints its warnings on stdout
            u = ULog(str(p))
    except Exception as exc:  # pyulog raises its own and struct errors on broken files
        raise InputError(f"{p}: cannot be read as ULog ({' '.join(str(exc).split())})"
                         ) from None
    if not any("timestamp" in d.data for d in u.data_list):
        raise InputError(f"{p}: holds no logged data (truncated in its definitions?)")
    corrupt = bool(getattr(u, "file_corruption", False)) or "corrupt" in said.getvalue()
    return _Log(path=p, ulog=u, t0=int(u.start_timestamp), truncated=_truncated(p),
                corrupt=corrupt)


def _segments(t: np.ndarray, values: np.ndarray) -> list[tuple[float, float, object]]:
    """Runs of equal values: (start, end, value); the last runs to the end of t."""
    out = []
    if t.size == 0:
        return out
    start = 0
    for k in range(1, t.size + 1):
        if k == t.size or values[k] != values[start]:
            end = t[k] if k < t.size else t[-1]
            out.append((float(t[start]), float(end), values[start].item()))
            start = k
    return out


def _step_at(t_src: np.ndarray, v_src: np.ndarray, t: np.ndarray, before) -> np.ndarray:
    """The last value of a state topic at or before each time (``before`` earlier)."""
    if t_src.size == 0:
        return np.full(t.shape, before)
    i = np.searchsorted(t_src, t, side="right") - 1
    return np.where(i >= 0, v_src[np.clip(i, 0, None)], before)


def _valid_times(t: np.ndarray) -> np.ndarray:
    return (t >= 0) & (t < 1e7)  # drops records stamped before the log's start


def _state_series(log: _Log, topic: str, field: str):
    d = log.get(topic)
    if d is None or field not in d.data:
        return None
    t = log.time(d)
    ok = _valid_times(t)
    if not ok.any():
        return None
    return t[ok], d.data[field][ok]


def _vtol_fw(log: _Log):
    """(t, in forward flight or transition) from vtol_vehicle_status, or None."""
    d = log.get("vtol_vehicle_status")
    if d is None:
        return None
    t = log.time(d)
    ok = _valid_times(t)
    if "vehicle_vtol_state" in d.data:
        fw = d.data["vehicle_vtol_state"][ok] != VTOL_MC
    elif "vtol_in_rw_mode" in d.data:
        fw = (d.data["vtol_in_rw_mode"][ok] == 0)
        if "vtol_in_trans_mode" in d.data:
            fw |= d.data["vtol_in_trans_mode"][ok] != 0
    else:
        return None
    return t[ok], fw


def _phases(log: _Log, t_end: float) -> list[dict]:
    grid_parts = []
    armed = _state_series(log, "vehicle_status", "arming_state")
    landed = _state_series(log, "vehicle_land_detected", "landed")
    fw = _vtol_fw(log)
    for s in (armed, landed, fw):
        if s is not None:
            grid_parts.append(s[0])
    if not grid_parts:
        return []
    t = np.unique(np.concatenate([*grid_parts, [0.0]]))
    is_armed = (_step_at(armed[0], armed[1] == ARMED, t, False) if armed is not None
                else np.ones(t.size, bool))
    is_landed = (_step_at(landed[0], landed[1].astype(bool), t, True) if landed is not None
                 else ~is_armed)
    is_fw = _step_at(fw[0], fw[1], t, False) if fw is not None else np.zeros(t.size, bool)
    names = np.where(~is_armed, "disarmed",
                     np.where(is_landed, "armed, on the ground",
                              np.where(is_fw, "airborne, fixed-wing or transition",
                                       "airborne, multirotor")))
    segs = _segments(np.append(t, t_end), np.append(names, names[-1]))
    phases = [{"phase": v, "start_s": round(a, 3), "end_s": round(b, 3)}
              for a, b, v in segs if b > a]
    if landed is None:
        for p in phases:
            if p["phase"] != "disarmed":
                p["phase"] = "armed (no land detector logged: airborne not known)"
    return phases


def _model_params(params: dict) -> dict:
    out = {k: params[k] for k in MODEL_PARAMS if k in params}
    n = int(params.get("CA_ROTOR_COUNT", 0) or 0)
    for i in range(n):
        for s in ("PX", "PY", "PZ", "AX", "AY", "AZ", "CT", "KM"):
            k = f"CA_ROTOR{i}_{s}"
            if k in params:
                out[k] = params[k]
    for k, v in params.items():
        if k.startswith("PWM_MAIN_FUNC") and 101 <= int(v) <= 112:
            out[k] = v
            ch = k[len("PWM_MAIN_FUNC"):]
            for pre in ("PWM_MAIN_MIN", "PWM_MAIN_MAX", "PWM_MAIN_DIS"):
                if pre + ch in params:
                    out[pre + ch] = params[pre + ch]
    return out


def log_info(path: str | Path) -> dict:
    """A summary of the ULog at ``path``: ``file``, ``vehicle_type``, ``mav_type``,
    ``is_vtol``, ``sys_autostart``, ``hardware``, ``software``, ``px4_release``,
    ``duration_s`` (from the log's start to its last data record), ``header_duration_s``
    (pyulog's, from the last timestamp in the file), ``imu_span_s`` (what the IMU covers),
    ``truncated``, ``topics`` (name → instances, samples, mean rate), ``phases``
    (disarmed / on the ground / airborne, from vehicle_status, vehicle_land_detected and
    vtol_vehicle_status), ``airborne_s``, ``parameters`` (the model's: MAV_TYPE,
    SYS_AUTOSTART, MPC_THR_HOVER, thrust model, PWM range, CA_ROTOR geometry, battery),
    ``warnings``."""
    log = open_log(path)
    u = log.ulog
    topics: dict[str, dict] = {}
    t_first, t_last = np.inf, -np.inf
    for name, ds in sorted(log.topics().items()):
        n = 0
        span_rates = []
        for d in ds:
            t = log.time(d)
            t = t[_valid_times(t)]
            n += int(t.size)
            if t.size:
                t_first, t_last = min(t_first, t[0]), max(t_last, t[-1])
            if t.size > 1 and t[-1] > t[0]:
                span_rates.append((t.size - 1) / (t[-1] - t[0]))
        topics[name] = {"instances": len(ds), "samples": n,
                        "rate_hz": round(float(np.mean(span_rates)), 2) if span_rates else None}
    header_dur = (u.last_timestamp - u.start_timestamp) / 1e6
    duration = float(t_last) if np.isfinite(t_last) else 0.0
    imu = topics.get("sensor_combined") or topics.get("vehicle_angular_velocity")
    imu_span = None
    for name in ("sensor_combined", "vehicle_angular_velocity"):
        d = log.get(name)
        if d is not None:
            t = log.time(d)
            t = t[_valid_times(t)]
            imu_span = float(t[-1] - t[0]) if t.size > 1 else 0.0
            break
    params = log.params
    mav = _int_param(params, "MAV_TYPE")
    is_vtol = (mav is not None and 19 <= mav <= 25) or "vtol_vehicle_status" in topics
    phases = _phases(log, duration)
    warnings = []
    if log.truncated:
        warnings.append("the file is truncated (its last message is cut off): read up to "
                        f"{duration:.2f} s")
    if log.corrupt:
        warnings.append("damaged messages in the file were skipped (pyulog found "
                        "corruption)")
    if imu is None:
        warnings.append("no IMU topic (sensor_combined, vehicle_angular_velocity)")
    elif imu_span is not None and duration > 1.5 * max(imu_span, 1.0):
        warnings.append(f"the last timestamp in the file is at {duration:.1f} s but the "
                        f"IMU data span only {imu_span:.2f} s")
    airborne = sum(p["end_s"] - p["start_s"] for p in phases
                   if p["phase"].startswith("airborne"))
    if phases and all(p["phase"] == "disarmed" for p in phases):
        warnings.append("never armed: the motors did not run (nothing to compare or identify)")
    info = u.msg_info_dict
    return {
        "file": str(log.path),
        "vehicle_type": MAV_TYPES.get(mav, f"MAV_TYPE {mav}") if mav is not None else "unknown",
        "mav_type": mav, "is_vtol": bool(is_vtol),
        "sys_autostart": _int_param(params, "SYS_AUTOSTART"),
        "hardware": info.get("ver_hw", ""), "software": info.get("ver_sw", ""),
        "px4_release": _release(info.get("ver_sw_release")),
        "duration_s": round(duration, 3), "header_duration_s": round(header_dur, 3),
        "imu_span_s": None if imu_span is None else round(imu_span, 3),
        "truncated": log.truncated, "topics": topics, "phases": phases,
        "airborne_s": round(airborne, 3), "parameters": _model_params(params),
        "warnings": warnings,
    }


def _int_param(params: dict, key: str) -> int | None:
    v = params.get(key)
    if isinstance(v, int | float) and math.isfinite(v) and float(v).is_integer():
        return int(v)
    return None


def _release(v) -> str | None:
    """PX4's ver_sw_release (0xAABBCCTT) as 'vA.B.C' (with the type byte's name)."""
    try:
        v = int(v)
    except (TypeError, ValueError):
        return None
    kind = {0: " dev", 64: " alpha", 128: " beta", 192: " rc", 255: ""}.get(v & 0xFF, "")
    return f"v{(v >> 24) & 0xFF}.{(v >> 16) & 0xFF}.{(v >> 8) & 0xFF}{kind}"


# ---------------------------------------------------------------------------
# samples on one grid
# ---------------------------------------------------------------------------
def _vector(d, prefix: str, n: int = 3) -> np.ndarray | None:
    keys = [f"{prefix}[{i}]" for i in range(n)]
    if not all(k in d.data for k in keys):
        return None
    return np.column_stack([d.data[k].astype(float) for k in keys])


def _resample(t_src: np.ndarray, y: np.ndarray, t: np.ndarray, smooth_s: float) -> np.ndarray:
    """y (rows at t_src) at times t: a moving average over ``smooth_s`` where the source is
    faster than that, then linear interpolation; NaN outside the source's span."""
    ok = _valid_times(t_src)
    t_src, y = t_src[ok], y[ok]
    if t_src.size < 2:
        return np.full((t.size, y.shape[1]), np.nan)
    dt = float(np.median(np.diff(t_src)))
    w = int(round(smooth_s / dt)) if dt > 0 else 1
    if w > 1:
        from scipy.ndimage import uniform_filter1d

        y = uniform_filter1d(y, size=w, axis=0, mode="nearest")
    out = np.column_stack([np.interp(t, t_src, y[:, c]) for c in range(y.shape[1])])
    out[(t < t_src[0]) | (t > t_src[-1])] = np.nan
    return out


def _pwm_range(params: dict, channel: int) -> tuple[float, float]:
    for lo_k, hi_k in ((f"PWM_MAIN_MIN{channel + 1}", f"PWM_MAIN_MAX{channel + 1}"),
                       ("PWM_MAIN_MIN", "PWM_MAIN_MAX"), ("PWM_MIN", "PWM_MAX")):
        lo, hi = params.get(lo_k, -1), params.get(hi_k, -1)
        if lo is not None and hi is not None and lo >= 0 and hi > lo:
            return float(lo), float(hi)
    return 1000.0, 2000.0


def _motor_commands(log: _Log, n_motors: int) -> tuple[np.ndarray, np.ndarray, str]:
    """(t, commands in [0, 1] per motor, which topic)."""
    d = log.get("actuator_motors")
    if d is not None:
        u = _vector(d, "control", n_motors)
        if u is not None:
            return log.time(d), np.nan_to_num(u, nan=0.0), "actuator_motors"
    d = log.get("actuator_outputs", 0)
    if d is None:
        raise InputError(f"{log.path}: no actuator topic (actuator_motors or "
                         "actuator_outputs): the commands the motors got are not logged")
    params = log.params
    chans = sorted((int(v) - 101, int(k[len("PWM_MAIN_FUNC"):]) - 1) for k, v in params.items()
                   if k.startswith("PWM_MAIN_FUNC") and 101 <= int(v) <= 112)
    channels = [c for m, c in chans if m < n_motors] if chans else list(range(n_motors))
    if len(channels) < n_motors:
        raise InputError(f"{log.path}: PWM_MAIN_FUNC names {len(channels)} motor outputs, "
                         f"the airframe has {n_motors} rotors")
    pwm = _vector(d, "output", 16)
    if pwm is None:
        raise InputError(f"{log.path}: actuator_outputs has no output[] fields")
    cols = []
    for c in channels:
        lo, hi = _pwm_range(params, c)
        cols.append(np.clip((pwm[:, c] - lo) / (hi - lo), 0.0, 1.0))
    return log.time(d), np.column_stack(cols), "actuator_outputs (PWM)"


def _imu(log: _Log, t: np.ndarray, smooth: float, notes: list[str]):
    """(specific force, angular rate, angular acceleration) at times t, body FRD."""
    acc = None
    d = log.get("vehicle_acceleration")
    if d is not None and _vector(d, "xyz") is not None:
        acc = _resample(log.time(d), _vector(d, "xyz"), t, smooth)
    sc = log.get("sensor_combined")
    if acc is None and sc is not None and _vector(sc, "accelerometer_m_s2") is not None:
        acc = _resample(log.time(sc), _vector(sc, "accelerometer_m_s2"), t, smooth)
    if acc is None:
        raise InputError(f"{log.path}: no accelerometer (vehicle_acceleration or "
                         "sensor_combined): no IMU to compare with")
    gyro = alpha = None
    d = log.get("vehicle_angular_velocity")
    if d is not None and _vector(d, "xyz") is not None:
        gyro = _resample(log.time(d), _vector(d, "xyz"), t, smooth)
        if _vector(d, "xyz_derivative") is not None:
            alpha = _resample(log.time(d), _vector(d, "xyz_derivative"), t, smooth)
    if gyro is None and sc is not None and _vector(sc, "gyro_rad") is not None:
        gyro = _resample(log.time(sc), _vector(sc, "gyro_rad"), t, smooth)
    if gyro is None:
        raise InputError(f"{log.path}: no gyro (vehicle_angular_velocity or "
                         "sensor_combined): no IMU to compare with")
    if alpha is None:
        d = log.get("vehicle_angular_acceleration")
        if d is not None and _vector(d, "xyz") is not None:
            alpha = _resample(log.time(d), _vector(d, "xyz"), t, smooth)
    if alpha is None:  # differentiate the fastest gyro, smoothed over the grid step
        src = sc if sc is not None and _vector(sc, "gyro_rad") is not None else None
        dd, pre = (src, "gyro_rad") if src is not None else (log.get(
            "vehicle_angular_velocity"), "xyz")
        tg = log.time(dd)
        ok = _valid_times(tg)
        tg, g = tg[ok], _vector(dd, pre)[ok]
        from scipy.signal import savgol_filter

        dt = float(np.median(np.diff(tg)))
        win = max(5, int(round(smooth / dt)) | 1)
        der = savgol_filter(g, win, 2, deriv=1, delta=dt, axis=0) if g.shape[0] > win else (
            np.gradient(g, tg, axis=0))
        alpha = _resample(tg, der, t, 0.0)
        notes.append(f"angular acceleration: the derivative of {dd.name} (Savitzky-Golay, "
                     f"{win} samples)")
    return acc, gyro, alpha


def _off_the_ground(t: np.ndarray, air: np.ndarray, height: np.ndarray) -> np.ndarray:
    """The land detector lags take-off and touch-down: in each of its airborne runs, a
    sample is off the ground when it is ``LIFTOFF_HEIGHT_M`` above the ground height
    before the run (up to the run's highest sample) or after it (from there on); the
    estimator's height drifts, so each side has its own ground."""
    out = np.zeros(t.size, dtype=bool)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], air.astype(int), [0]])))
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        pre = (t >= t[a] - 3.0) & (t < t[a]) & ~air & np.isfinite(height)
        post = (t > t[b - 1]) & (t <= t[b - 1] + 3.0) & ~air & np.isfinite(height)
        # no ground logged on a side (the log starts or ends in the air): no test there
        h_pre = np.median(height[pre]) if pre.any() else -np.inf
        h_post = np.median(height[post]) if post.any() else -np.inf
        seg = np.arange(a, b)
        h = np.where(np.isfinite(height[seg]), height[seg], -np.inf)
        top = int(np.argmax(h))
        ref = np.where(np.arange(seg.size) <= top, h_pre, h_post)
        out[seg] = h > ref + LIFTOFF_HEIGHT_M
    return out


def flight_data(path: str | Path, *, n_motors: int) -> FlightData:
    """The samples of the ULog at ``path`` on the motor topic's time grid, for an airframe
    with ``n_motors`` rotors. ``use`` marks airborne multirotor samples with every signal
    present, ``AIRBORNE_MARGIN_S`` away from take-off and touch-down. Raises InputError
    naming what is missing (actuator topic, IMU, attitude); notes say what was excluded
    (fixed-wing flight, samples without a land detector)."""
    log = open_log(path)
    notes: list[str] = []
    if log.truncated:
        notes.append("the file is truncated: read up to its last whole message")
    t, cmd, which = _motor_commands(log, n_motors)
    ok = _valid_times(t)
    t, cmd = t[ok], cmd[ok]
    if t.size < 2:
        raise InputError(f"{log.path}: {which} holds fewer than 2 samples")
    order = np.argsort(t, kind="stable")
    t, cmd = t[order], cmd[order]
    keep = np.concatenate([[True], np.diff(t) > 0])
    t, cmd = t[keep], cmd[keep]
    if t.size < 2:
        raise InputError(f"{log.path}: {which} holds fewer than 2 samples")
    smooth = float(np.median(np.diff(t)))
    notes.append(f"grid: {which}, {1.0 / smooth:.1f} Hz")
    acc, gyro, alpha = _imu(log, t, smooth, notes)
    d = log.get("vehicle_attitude")
    if d is None:
        raise InputError(f"{log.path}: no vehicle_attitude: the attitude is not logged")
    q = _vector(d, "q", 4)
    tq = log.time(d)
    sign = np.sign(np.sum(q[1:] * q[:-1], axis=1))  # no sign flips for the interpolation
    q[1:] *= np.cumprod(np.where(sign == 0, 1.0, sign))[:, None]
    quat = _resample(tq, q, t, 0.0)
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    d = log.get("vehicle_local_position")
    height = None
    if d is not None and all(k in d.data for k in ("vx", "vy", "vz", "z")):
        vel = _resample(log.time(d), np.column_stack([d.data[k] for k in ("vx", "vy", "vz")]
                                                     ).astype(float), t, 0.0)
        height = -_resample(log.time(d), d.data["z"].astype(float)[:, None], t, 0.0)[:, 0]
    else:
        vel = np.zeros((t.size, 3))
        notes.append("no vehicle_local_position: velocity taken as zero (no drag)")
    volt = np.full(t.size, np.nan)
    d = log.get("battery_status")
    if d is not None and "voltage_v" in d.data:
        v = d.data["voltage_v"].astype(float)
        good = v > 0.5
        if np.count_nonzero(good) >= 2:
            volt = _resample(log.time(d)[good], v[good][:, None], t, 0.0)[:, 0]
    use = np.all(np.isfinite(np.hstack([acc, gyro, alpha, quat, vel])), axis=1)
    armed = _state_series(log, "vehicle_status", "arming_state")
    if armed is not None:
        use &= _step_at(armed[0], armed[1] == ARMED, t, False)
    landed = _state_series(log, "vehicle_land_detected", "landed")
    if landed is not None:
        air = ~_step_at(landed[0], landed[1].astype(bool), t, True)
        if height is not None:
            air &= _off_the_ground(t, air, height)
        # away from take-off and touch-down: the ground's contact force is not in the model
        edges = t[np.flatnonzero(np.diff(air.astype(int)) != 0) + 1]
        for e in edges:
            air &= np.abs(t - e) >= AIRBORNE_MARGIN_S
        use &= air
    else:
        notes.append("no vehicle_land_detected: every armed sample is taken as airborne")
    fw = _vtol_fw(log)
    if fw is not None:
        in_fw = _step_at(fw[0], fw[1], t, False)
        if np.any(in_fw & use):
            notes.append(f"VTOL: {np.count_nonzero(in_fw & use)} samples in fixed-wing "
                         "flight or transition left out (the model is a multirotor's)")
        use &= ~in_fw
    if not np.any(use):
        if armed is not None and not np.any(armed[1] == ARMED):
            notes.append("never armed")
        elif landed is not None and not np.any(~landed[1].astype(bool)):
            notes.append("never airborne")
    return FlightData(t_s=t, quat_wb=quat, omega_b=gyro, vel_w=vel, accel_b=acc,
                      alpha_b=alpha, motor_cmd=cmd, voltage_v=volt, use=use,
                      thrust_model_factor=float(log.params.get("THR_MDL_FAC", 0.0) or 0.0),
                      source=str(log.path), notes=tuple(notes))


__all__ = ["flight_data", "log_info", "open_log"]
