"""The vehicle behind the SITL server: one compiled call a frame (layer 10).

:class:`SitlVehicle` holds the full nonlinear model of an airframe (``dynamics``,
integrated by ``integrate.rk4_step``), its sensor suite (``sensors.sensors_step``, the
profile of ``--sensors``) and the output table (:mod:`copterlab.sitl.mapping`).
:func:`sitl_frame` is the whole per-frame work, compiled: validate the datagram
(:func:`copterlab.sitl.protocol.decode_header`), sort out the frame count, map the PWM
to the actuator inputs, advance the model by 1/frame_rate in equal sub-steps no longer
than the physics step (400 Hz frames: three steps of 0.833 ms), sample the sensors after
each sub-step, and write the reply's values and a log row.

Frame counts (ArduPilot's readme: the count increments each frame and restarts with
SITL; its SIM_JSON re-sends a frame with the same count after about 1 s without a reply):

* the same count as the last frame: a duplicate, answered with the last reply again,
  the model not advanced;
* a count more than one ahead: frames lost, counted, the model advanced one frame (the
  autopilot's clock follows the reply's timestamp);
* a count of 0, or more than ``REORDER_WINDOW`` behind the last: SITL restarted — the
  vehicle is put back on the ground at physics time 0 and the frame flown;
* a count behind the last by at most ``REORDER_WINDOW`` (not 0): delivered out of
  order, counted and dropped without a reply (its successor was answered already).

Bad datagrams (wrong size, magic, a frame rate of 0) are counted and dropped; none
changes the vehicle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from copterlab.airframe.model import IDX_POS, IDX_QUAT, IDX_ROTOR, IDX_VEL, Airframe
from copterlab.dynamics import (
    MOTOR_ELECTRIC,
    P_ESC_BRAKE,
    P_ESC_ETA,
    P_ESC_ILIM,
    P_ESC_PWM,
    P_I_AUX,
    P_KT,
    P_MOTOR_KIND,
    P_RM,
    derivative_into,
    pack_params,
    supply_voltage,
)
from copterlab.errors import InputError
from copterlab.integrate import rk4_step
from copterlab.jit import kernel
from copterlab.propulsion import esc_currents
from copterlab.sensors import load_profile, new_measurements, new_sensor_state, pack_sensors
from copterlab.sensors.kernels import sensors_init, sensors_step
from copterlab.sensors.pack import (
    SN_RANGE,
    SP_ON,
    Y_ACCEL,
    Y_GYRO,
    Y_RANGE,
)
from copterlab.sim.loop.stages import is_finite
from copterlab.sitl.mapping import (
    KIND_SERVO,
    PM_CHANNEL,
    PM_HI,
    PM_KIND,
    PM_LO,
    PM_MID,
    PM_PWM_MAX,
    PM_PWM_MIN,
    PM_PWM_TRIM,
    PM_SCALE,
    OutputMap,
    default_map,
    pack_map,
)
from copterlab.sitl.protocol import (
    H_COUNT,
    H_RATE,
    MAX_PACKET,
    REPLY_MAX,
    decode_header,
    json_template,
    pwm_at,
    write_reply,
)
from copterlab.units import G0

DEFAULT_DT = 1e-3  # the longest physics sub-step (s)
REORDER_WINDOW = 16  # frames: a count this far behind the last is a late frame, not a restart

# --- the control array S: configuration, the frame bookkeeping and the counters ----------
SV_LAST = 0  # frame count of the last frame flown (-1: none yet)
SV_RATE = 1  # frame rate the sub-steps are set for (0: none yet)
SV_NSUB = 2
SV_DT = 3  # sub-step, s
SV_K = 4  # physics sub-steps since the reset (the sensors' step index)
SV_T0 = 5  # physics time and step at the last change of rate
SV_K0 = 6
SV_PRIMED = 7  # the sensors have sampled the start state
SV_RANGE_ON = 8
SV_NR = 9
SV_RPM = 10  # 1: report motor.rpm
SV_LOG_DT = 11
SV_LOG_NEXT = 12
SV_LOG_ROW = 13
SV_LOG_SPLIT = 14  # log row the flight after the last reset starts at
SV_HDR = 15  # 3: decode_header's scratch
# counters
SV_FRAMES = 18
SV_DUP = 19
SV_STALE = 20
SV_MISSED = 21
SV_RESETS = 22
SV_BAD_SIZE = 23
SV_BAD_MAGIC = 24
SV_BAD_RATE = 25
SV_REPLY_LEN = 26  # bytes of the reply in the transmit buffer
SV_BATT = 27  # 1: report the battery's voltage and current (electric propulsion)
SV_SIZE = 28
COUNTERS = {"frames": SV_FRAMES, "duplicates": SV_DUP, "out_of_order": SV_STALE,
            "missed": SV_MISSED, "resets": SV_RESETS, "bad_size": SV_BAD_SIZE,
            "bad_magic": SV_BAD_MAGIC, "bad_frame_rate": SV_BAD_RATE}

# sitl_frame's verdicts
F_STALE = 0  # no reply
F_REPLY = 1
F_DUPLICATE = 2  # reply again with the last reply
F_RESET = 3  # the vehicle restarted on the ground, then flew the frame: reply
F_NEED_RATE = 4  # a new frame rate: the caller sets it up (set_rate) and calls again
F_NONFINITE = 5  # the model left the finite numbers: reply withheld
# < 0: protocol.BAD_* (counted, dropped)


@kernel
def _advance(x: np.ndarray, u: np.ndarray, P: np.ndarray, SP: np.ndarray, ss: np.ndarray,
             y: np.ndarray, work: np.ndarray, xdot: np.ndarray, S: np.ndarray) -> None:
    """The physics of one frame: ``S[SV_NSUB]`` RK4 steps of ``S[SV_DT]`` with the inputs
    ``u`` held, the sensors sampling the state after each (the one place SITL steps the
    plant)."""
    dt = S[SV_DT]
    k0 = S[SV_K0]
    t0 = S[SV_T0]
    k = int(S[SV_K])
    for _ in range(int(S[SV_NSUB])):
        rk4_step(t0 + (k - k0) * dt, x, u, P, dt, work)
        k += 1
        t = t0 + (k - k0) * dt
        derivative_into(t, x, u, P, xdot)
        sensors_step(k, t, x, xdot, SP, ss, y)
    S[SV_K] = k


@kernel
def _restart(x: np.ndarray, x0: np.ndarray, SP: np.ndarray, ss: np.ndarray, y: np.ndarray,
             S: np.ndarray) -> None:
    for i in range(x.shape[0]):
        x[i] = x0[i]
    sensors_init(SP, ss)
    for i in range(y.shape[0]):
        y[i] = 0.0
    S[SV_K] = 0.0
    S[SV_K0] = 0.0
    S[SV_T0] = 0.0
    S[SV_PRIMED] = 0.0
    S[SV_LOG_NEXT] = 0.0
    S[SV_LOG_SPLIT] = S[SV_LOG_ROW]


@kernel
def _map_inputs(buf: np.ndarray, channels: int, M: np.ndarray, u: np.ndarray) -> None:
    """PWM → actuator inputs through the output table ``M`` (mapping.pack_map)."""
    for a in range(M.shape[0]):
        ch = int(M[a, PM_CHANNEL])
        p = float(pwm_at(buf, ch)) if ch < channels else 0.0
        if int(M[a, PM_KIND]) == KIND_SERVO:
            if p <= 0.0:  # not driven: hold the middle
                u[a] = M[a, PM_MID]
                continue
            trim = M[a, PM_PWM_TRIM]
            if p >= trim:
                frac = min((p - trim) / (M[a, PM_PWM_MAX] - trim), 1.0)
            else:
                frac = max((p - trim) / (trim - M[a, PM_PWM_MIN]), -1.0)
            u[a] = min(max(M[a, PM_MID] + frac * M[a, PM_SCALE], M[a, PM_LO]), M[a, PM_HI])
        else:
            lo = M[a, PM_PWM_MIN]
            d = (p - lo) / (M[a, PM_PWM_MAX] - lo)
            u[a] = min(max(d, 0.0), 1.0) * M[a, PM_SCALE]


@kernel
def _battery(x: np.ndarray, u: np.ndarray, P: np.ndarray, nr: int) -> tuple[float, float]:
    """The pack's loaded voltage (V) and current (A) as the derivative computes them."""
    v = supply_voltage(x, u, P)
    i = P[P_I_AUX]
    for r in range(nr):
        _, i_b = esc_currents(u[r], v, x[IDX_ROTOR + r], P[P_KT], P[P_RM], P[P_ESC_ILIM],
                              P[P_ESC_ETA], int(P[P_ESC_PWM]), P[P_ESC_BRAKE] > 0.0)
        i += i_b
    return v, i


@kernel
def _outputs(t: float, x: np.ndarray, u: np.ndarray, P: np.ndarray, y: np.ndarray,
             S: np.ndarray, out: np.ndarray) -> None:
    """The reply's values in protocol.json_template's order."""
    out[0] = t
    for c in range(3):
        out[1 + c] = y[Y_GYRO + c]
        out[4 + c] = y[Y_ACCEL + c]
        out[7 + c] = x[IDX_POS + c]
        out[10 + c] = x[IDX_VEL + c]
    for c in range(4):
        out[13 + c] = x[IDX_QUAT + c]
    j = 17
    nr = int(S[SV_NR])
    if S[SV_RANGE_ON] > 0.0:
        out[j] = y[Y_RANGE]
        j += 1
    if S[SV_RPM] > 0.0:
        for i in range(nr):
            out[j + i] = x[IDX_ROTOR + i] * (30.0 / math.pi)
        j += nr
    if S[SV_BATT] > 0.0:
        out[j], out[j + 1] = _battery(x, u, P, nr)


@kernel
def _log(t: float, x: np.ndarray, u: np.ndarray, S: np.ndarray, LOG: np.ndarray) -> None:
    row = int(S[SV_LOG_ROW])
    if t + 1e-12 < S[SV_LOG_NEXT] or row >= LOG.shape[0]:
        return
    LOG[row, 0] = t
    for i in range(x.shape[0]):
        LOG[row, 1 + i] = x[i]
    for a in range(u.shape[0]):
        LOG[row, 1 + x.shape[0] + a] = u[a]
    S[SV_LOG_ROW] = row + 1
    S[SV_LOG_NEXT] = t + S[SV_LOG_DT]


@kernel(python=True)
def sitl_frame(buf: np.ndarray, n: int, S: np.ndarray, x: np.ndarray, x0: np.ndarray,
               u: np.ndarray, P: np.ndarray, SP: np.ndarray, ss: np.ndarray, y: np.ndarray,
               work: np.ndarray, xdot: np.ndarray, M: np.ndarray, out: np.ndarray,
               LOG: np.ndarray, tpl: np.ndarray, tx: np.ndarray) -> int:
    """One datagram (``n`` bytes of ``buf``) through the vehicle: a verdict ``F_*`` (or a
    negative ``protocol.BAD_*``). After F_REPLY and F_RESET ``out`` holds the reply's
    values and ``tx`` the reply itself (``S[SV_REPLY_LEN]`` bytes: the template ``tpl``
    filled in). Nothing but the counters changes for a datagram that is not flown."""
    hdr = S[SV_HDR : SV_HDR + 3]
    ch = decode_header(buf, n, hdr)
    if ch < 0:
        if ch == -1:
            S[SV_BAD_SIZE] += 1.0
        elif ch == -2:
            S[SV_BAD_MAGIC] += 1.0
        else:
            S[SV_BAD_RATE] += 1.0
        return ch
    if hdr[H_RATE] != S[SV_RATE]:
        return F_NEED_RATE
    cnt = hdr[H_COUNT]
    last = S[SV_LAST]
    verdict = F_REPLY
    if last >= 0.0:
        if cnt == last:
            S[SV_DUP] += 1.0
            return F_DUPLICATE
        if cnt < last:
            if cnt != 0.0 and last - cnt <= REORDER_WINDOW:
                S[SV_STALE] += 1.0
                return F_STALE
            S[SV_LOG_NEXT] = -1.0  # the flight ends with its last state
            _log(S[SV_T0] + (S[SV_K] - S[SV_K0]) * S[SV_DT], x, u, S, LOG)
            _restart(x, x0, SP, ss, y, S)
            S[SV_RESETS] += 1.0
            verdict = F_RESET
        elif cnt > last + 1.0:
            S[SV_MISSED] += cnt - last - 1.0
    S[SV_LAST] = cnt
    S[SV_FRAMES] += 1.0
    _map_inputs(buf, ch, M, u)
    if S[SV_PRIMED] == 0.0:  # the sensors' first sample: the start state
        t_start = S[SV_T0] + (S[SV_K] - S[SV_K0]) * S[SV_DT]
        derivative_into(t_start, x, u, P, xdot)
        sensors_step(int(S[SV_K]), t_start, x, xdot, SP, ss, y)
        S[SV_PRIMED] = 1.0
        _log(t_start, x, u, S, LOG)
    _advance(x, u, P, SP, ss, y, work, xdot, S)
    t = S[SV_T0] + (S[SV_K] - S[SV_K0]) * S[SV_DT]
    if not is_finite(x):
        return F_NONFINITE
    _outputs(t, x, u, P, y, S, out)
    S[SV_REPLY_LEN] = write_reply(tpl, out, tx)
    _log(t, x, u, S, LOG)
    return verdict


@dataclass(frozen=True)
class Flight:
    """One flight's log (between resets): time (s), states and inputs, time first."""

    time_s: np.ndarray
    states: np.ndarray
    inputs: np.ndarray


def ground_state(airframe: Airframe, servo_angles) -> np.ndarray:
    """Level on the landing gear (static sink included), rotors stopped, the servos at
    ``servo_angles``, a full battery."""
    from copterlab.sim.loop.closed_loop import resting_altitude

    x = np.zeros(airframe.n_states)
    x[IDX_QUAT] = 1.0
    h = resting_altitude(airframe)
    if airframe.contact is not None:
        h -= airframe.mass_kg * G0 / (len(airframe.contact.points_m)
                                      * airframe.contact.stiffness_n_m)
    x[IDX_POS + 2] = -h
    x[IDX_ROTOR + airframe.n_rotors : IDX_ROTOR + airframe.n_rotors + airframe.n_servos] = \
        servo_angles
    return x


LOG_CHUNK = 8192


class SitlVehicle:
    """An airframe flown by ArduPilot's servo packets (see the module docstring).

    ``profile``: the sensor profile of the IMU (and rangefinder), a name or file
    (default ``ideal``); ``output_map`` the output table (default: ArduPilot's standard
    wiring, :func:`copterlab.sitl.mapping.default_map`); ``dt_max`` the longest physics
    sub-step; ``start``: the state a (re)start puts the vehicle in (default: on the
    ground, :func:`ground_state`); ``log_dt``: the log's sample interval (s); ``rpm``:
    report each rotor's speed (``motor.rpm``).
    """

    def __init__(self, airframe: Airframe, *, profile: str = "ideal",
                 output_map: OutputMap | None = None, dt_max: float = DEFAULT_DT,
                 seed: int = 0, start: np.ndarray | None = None, log_dt: float = 0.01,
                 rpm: bool = True) -> None:
        if not (dt_max > 0 and math.isfinite(dt_max)):
            raise InputError(f"--dt: must be a finite step > 0 s, got {dt_max!r}")
        if not (log_dt > 0 and math.isfinite(log_dt)):
            raise InputError(f"log_dt: must be > 0 s, got {log_dt!r}")
        self.airframe = airframe
        self.profile = load_profile(profile)
        imu = self.profile.imu
        if imu is None or imu.gyro is None or imu.accel is None:
            raise InputError(f"--sensors {self.profile.name}: ArduPilot needs a gyroscope and "
                             "an accelerometer, and this profile lacks "
                             f"{'an IMU' if imu is None else 'one of them'}")
        self.dt_max = float(dt_max)
        self.seed = int(seed)
        self.output_map = output_map if output_map is not None else default_map(airframe)
        self.M = pack_map(self.output_map, airframe)
        self.P = pack_params(airframe)
        nx, nu = airframe.n_states, airframe.n_inputs
        self._wmax = tuple(r.speed_max_rad_s for r in airframe.rotors)
        self.SP = self._pack(self.dt_max)  # validates the profile at the longest step
        self.rangefinder = bool(self.SP[SP_ON + SN_RANGE] > 0.0)
        mid = [self.M[a, PM_MID] for a in range(airframe.n_rotors, nu)]
        self.x0 = (ground_state(airframe, mid) if start is None
                   else np.array(start, dtype=float))
        if self.x0.shape != (nx,):
            raise InputError(f"start: expected {nx} states, got shape {self.x0.shape}")
        self.x = self.x0.copy()
        self.u = np.zeros(nu)
        self.ss = new_sensor_state(self.SP)
        self.y = new_measurements(self.SP)
        self.work = np.zeros((5, nx))
        self.xdot = np.zeros(nx)
        self.buf = np.zeros(MAX_PACKET, dtype=np.uint8)
        self.S = np.zeros(SV_SIZE)
        self.S[SV_LAST] = -1.0
        self.S[SV_RANGE_ON] = 1.0 if self.rangefinder else 0.0
        self.S[SV_NR] = airframe.n_rotors
        self.S[SV_RPM] = 1.0 if rpm else 0.0
        self.S[SV_LOG_DT] = log_dt
        n_rpm = airframe.n_rotors if rpm else 0
        battery = self.P[P_MOTOR_KIND] == MOTOR_ELECTRIC
        self.S[SV_BATT] = 1.0 if battery else 0.0
        self.template = np.frombuffer(json_template(
            rangefinder=self.rangefinder, n_rpm=n_rpm, battery=battery),
            dtype=np.uint8).copy()
        self.out = np.zeros(17 + int(self.rangefinder) + n_rpm + 2 * int(battery))
        self.tx = np.zeros(REPLY_MAX, dtype=np.uint8)
        self._chunks: list[np.ndarray] = []
        self.LOG = np.zeros((LOG_CHUNK, 1 + nx + nu))
        self._flights: list[Flight] = []

    def _pack(self, dt: float) -> np.ndarray:
        return pack_sensors(self.profile, dt=dt, seed=self.seed,
                            rotor_speed_max_rad_s=self._wmax)

    def set_rate(self, rate_hz: int) -> None:
        """Set the sub-steps up for frames of 1/``rate_hz`` s: the fewest equal steps no
        longer than ``dt_max``. The sensors are packed for that step and restarted."""
        frame = 1.0 / rate_hz
        n = max(1, math.ceil(frame / self.dt_max - 1e-9))
        dt = frame / n
        S = self.S
        S[SV_T0] = S[SV_T0] + (S[SV_K] - S[SV_K0]) * S[SV_DT]
        S[SV_K0] = S[SV_K]
        S[SV_NSUB], S[SV_DT], S[SV_RATE] = n, dt, rate_hz
        self.SP = self._pack(dt)
        sensors_init(self.SP, self.ss)
        S[SV_PRIMED] = 0.0

    @property
    def time_s(self) -> float:
        """Physics time since the last (re)start (s)."""
        S = self.S
        return float(S[SV_T0] + (S[SV_K] - S[SV_K0]) * S[SV_DT])

    def handle(self, n: int) -> int:
        """Fly the ``n``-byte datagram in :attr:`buf`; the verdict (``F_*`` or a negative
        ``protocol.BAD_*``). After F_REPLY and F_RESET :attr:`out` holds the reply's values."""
        code = sitl_frame(self.buf, n, self.S, self.x, self.x0, self.u, self.P, self.SP,
                          self.ss, self.y, self.work, self.xdot, self.M, self.out, self.LOG,
                          self.template, self.tx)
        if code == F_NEED_RATE:
            self.set_rate(int(self.S[SV_HDR]))
            code = sitl_frame(self.buf, n, self.S, self.x, self.x0, self.u, self.P, self.SP,
                              self.ss, self.y, self.work, self.xdot, self.M, self.out,
                              self.LOG, self.template, self.tx)
        if code == F_RESET:
            self._split()
        if self.S[SV_LOG_ROW] >= LOG_CHUNK - 2:  # a frame logs at most two rows
            moved = int(self.S[SV_LOG_ROW])
            self._chunks.append(self.LOG[:moved])
            self.LOG = np.zeros_like(self.LOG)
            self.S[SV_LOG_ROW] = 0.0
            self.S[SV_LOG_SPLIT] -= moved
        return code

    def reply(self, code: int) -> np.ndarray | None:
        """The datagram answering verdict ``code`` (a view of the transmit buffer): the JSON
        reply, the last one again for a duplicate, None for a frame not answered."""
        if code == F_REPLY or code == F_RESET or (code == F_DUPLICATE and self.S[SV_REPLY_LEN]):
            return self.tx[: int(self.S[SV_REPLY_LEN])]
        return None

    def feed(self, data: bytes) -> bytes | None:
        """One datagram in, its reply (or None) out — :meth:`handle` and :meth:`reply` for
        callers holding bytes (tests, the fuzzer)."""
        n = min(len(data), MAX_PACKET)
        self.buf[:n] = np.frombuffer(data[:n], dtype=np.uint8)
        r = self.reply(self.handle(len(data) if len(data) <= MAX_PACKET else MAX_PACKET + 1))
        return None if r is None else r.tobytes()

    def counters(self) -> dict[str, int]:
        """How many frames were flown, duplicated, out of order, missed, restarted, and
        how many datagrams were dropped for each fault."""
        return {k: int(self.S[i]) for k, i in COUNTERS.items()}

    def _rows(self) -> np.ndarray:
        return np.concatenate([*self._chunks, self.LOG[: int(self.S[SV_LOG_ROW])]])

    def _split(self) -> None:
        """At a reset: the rows before the new flight become a finished flight."""
        rows = self._rows()
        cut = len(rows) - (int(self.S[SV_LOG_ROW]) - int(self.S[SV_LOG_SPLIT]))
        if cut > 0:
            self._flights.append(self._flight(rows[:cut]))
        keep = rows[cut:]
        self._chunks = []
        self.LOG[: len(keep)] = keep
        self.S[SV_LOG_ROW] = len(keep)
        self.S[SV_LOG_SPLIT] = 0.0

    def _flight(self, rows: np.ndarray) -> Flight:
        nx = self.airframe.n_states
        return Flight(rows[:, 0].copy(), rows[:, 1 : 1 + nx].copy(), rows[:, 1 + nx :].copy())

    def flights(self) -> list[Flight]:
        """Every flight so far, in order (a reset ends one); the last is in progress."""
        rows = self._rows()
        if len(rows) and self.time_s > rows[-1, 0] + 1e-12:  # up to the state now
            rows = np.vstack([rows, np.concatenate([[self.time_s], self.x, self.u])])
        return [*self._flights, *([self._flight(rows)] if len(rows) else [])]
