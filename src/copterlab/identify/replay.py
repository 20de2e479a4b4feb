"""The replay behind the equation error (copterlab.identify): the flight's samples, the
model's prediction at them with the rotor states simulated over short windows, and the
residual statistics (see the package docstring)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from copterlab.airframe.model import IDX_OMEGA, IDX_QUAT, IDX_ROTOR, IDX_VEL, Airframe
from copterlab.dynamics import (
    MOTOR_ELECTRIC,
    P_GLOBAL_SIZE,
    P_GRAVITY,
    P_MASS,
    P_MOTOR_KIND,
    P_N_ROTORS,
    P_SUPPLY_IDEAL,
    P_V_IDEAL,
    R_K,
    R_TAU,
    R_WMAX,
    R_WMIN,
    ROTOR_STRIDE,
    derivative_into,
    pack_params,
)
from copterlab.errors import InputError

CHANNELS = ("f_x", "f_y", "f_z", "alpha_x", "alpha_y", "alpha_z")
CHANNEL_UNITS = ("m/s²", "m/s²", "m/s²", "rad/s²", "rad/s²", "rad/s²")
WINDOW_S = 1.0  # rotor states are reset to the command's steady state this often


@dataclass(frozen=True)
class FlightData:
    """A log's samples on one time grid (time first). ``use`` marks the samples the
    comparison and the fit read (airborne, in multirotor flight, every signal present).

    ``motor_cmd`` holds one column per motor in the airframe's rotor order, normalised
    to [0, 1]; ``voltage_v`` the battery voltage (NaN where none was logged);
    ``accel_b`` the measured specific force and ``alpha_b`` the measured angular
    acceleration, both body FRD."""

    t_s: np.ndarray
    quat_wb: np.ndarray  # (n, 4) body → world (NED), scalar first
    omega_b: np.ndarray  # (n, 3)
    vel_w: np.ndarray  # (n, 3)
    accel_b: np.ndarray  # (n, 3)
    alpha_b: np.ndarray  # (n, 3)
    motor_cmd: np.ndarray  # (n, n_motors)
    voltage_v: np.ndarray  # (n,)
    use: np.ndarray  # (n,) bool
    thrust_model_factor: float = 0.0  # the log's THR_MDL_FAC (the curve's starting f)
    source: str = ""
    notes: tuple[str, ...] = ()

    @property
    def n_used(self) -> int:
        """How many samples the comparison reads."""
        return int(np.count_nonzero(self.use))


@dataclass(frozen=True)
class Prediction:
    """The model's specific force and angular acceleration at each sample (NaN where
    unused), the measured ones, and the simulated rotor speeds (rad/s)."""

    t_s: np.ndarray
    predicted: np.ndarray  # (n, 6): CHANNELS
    measured: np.ndarray  # (n, 6)
    rotor_speed: np.ndarray  # (n, n_rotors)
    use: np.ndarray

    @property
    def residual(self) -> np.ndarray:
        """Predicted minus measured, (n, 6)."""
        return self.predicted - self.measured


# ---------------------------------------------------------------------------
# the replay kernel
# ---------------------------------------------------------------------------
@njit(cache=True)
def _lag_exact(om0: float, c0: float, c1: float, dt: float, tau: float) -> float:
    """Ω(dt) of τΩ̇ = c(t) − Ω with c linear from c0 to c1 over dt, Ω(0) = om0."""
    s = (c1 - c0) / dt
    return c1 - s * tau + (om0 - c0 + s * tau) * math.exp(-dt / tau)


@njit(cache=True)
def _replay(t, X, U, V, starts, P, h_max):
    """xdot at each sample from the logged body state X (rotor slots ignored) and the
    inputs U, rotor states simulated from each window start (``starts``); returns
    (xdot, rotor speeds)."""
    n, nx = X.shape
    nr = int(P[P_N_ROTORS])
    electric = int(P[P_MOTOR_KIND]) == MOTOR_ELECTRIC
    out = np.full((n, nx), np.nan)
    speeds = np.full((n, nr), np.nan)
    x = np.zeros(nx)
    xd = np.zeros(nx)
    k1 = np.zeros(nx)
    xt = np.zeros(nx)
    u = np.zeros(U.shape[1])
    Pw = P.copy()
    have = False
    for k in range(n):
        if not (starts[k] or have):
            continue
        if V[k] == V[k]:
            Pw[P_V_IDEAL] = V[k]
        for j in range(IDX_ROTOR):
            x[j] = X[k, j]
        if starts[k]:
            have = True
            for i in range(nr):
                o = P_GLOBAL_SIZE + i * ROTOR_STRIDE
                c = min(max(U[k, i], Pw[o + R_WMIN]), Pw[o + R_WMAX])
                x[IDX_ROTOR + i] = c if not electric else 0.5 * Pw[o + R_WMAX]
            if electric:  # spin up to the steady state of U[k]: 0.3 s of RK4
                steps = int(0.3 / h_max) + 1
                dt = 0.3 / steps
                for _ in range(steps):
                    _rotor_rk4(x, U[k], U[k], 0.0, 0.0, dt, Pw, xd, k1, xt, u)
        else:
            dtk = t[k] - t[k - 1]
            if electric:
                steps = int(dtk / h_max) + 1
                dt = dtk / steps
                for s in range(steps):
                    _rotor_rk4(x, U[k - 1], U[k], s / steps, 1.0 / steps, dt, Pw, xd, k1,
                               xt, u)
            else:
                for i in range(nr):
                    o = P_GLOBAL_SIZE + i * ROTOR_STRIDE
                    lo = Pw[o + R_WMIN]
                    hi = Pw[o + R_WMAX]
                    c0 = min(max(U[k - 1, i], lo), hi)
                    c1 = min(max(U[k, i], lo), hi)
                    x[IDX_ROTOR + i] = _lag_exact(x[IDX_ROTOR + i], c0, c1, dtk, Pw[o + R_TAU])
        derivative_into(t[k], x, U[k], Pw, xd)
        for j in range(nx):
            out[k, j] = xd[j]
        for i in range(nr):
            speeds[k, i] = x[IDX_ROTOR + i]
    return out, speeds


@njit(cache=True)
def _rotor_rk4(x, ua, ub, s0, ds, dt, P, xd, k1, xt, u):
    """One RK4 step (``dt``) of the rotor (and other non-body) states only, the input
    linear from ua to ub; the step spans ``s0`` to ``s0 + ds`` of the interval."""
    nx = x.shape[0]
    acc = np.zeros(nx)
    for stage in range(4):
        c = 0.0 if stage == 0 else (0.5 if stage < 3 else 1.0)
        for j in range(nx):
            xt[j] = x[j] if stage == 0 else x[j] + c * dt * k1[j]
        frac = min(1.0, s0 + c * ds)
        for j in range(u.shape[0]):
            u[j] = ua[j] + (ub[j] - ua[j]) * frac
        derivative_into(0.0, xt, u, P, xd)
        w = 1.0 if (stage == 0 or stage == 3) else 2.0
        for j in range(nx):
            k1[j] = xd[j]
            acc[j] += w * xd[j]
    for j in range(IDX_ROTOR, nx):
        x[j] += dt * acc[j] / 6.0
    return x


# ---------------------------------------------------------------------------
# commands, the packed model and its patches
# ---------------------------------------------------------------------------
def _check_airframe(af: Airframe, flight: FlightData) -> None:
    if af.n_servos:
        raise InputError(f"--airframe {af.name}: has servos; a log's servo outputs cannot "
                         "be mapped to them (multirotors without servos only)")
    if flight.motor_cmd.shape[1] != af.n_rotors:
        raise InputError(f"--airframe {af.name}: {af.n_rotors} rotors, but the log has "
                         f"{flight.motor_cmd.shape[1]} motor outputs")


def model_inputs(af: Airframe, cmd: np.ndarray, thrust_curve: float) -> np.ndarray:
    """The model's inputs for normalised motor commands ``cmd`` (n, n_rotors): the
    throttle itself with propulsion data, else the commanded speed
    ``Ω_max √(f u² + (1 − f) u)``."""
    u = np.clip(np.asarray(cmd, dtype=float), 0.0, 1.0)
    if af.has_propulsion:
        return u
    wmax = np.array([r.speed_max_rad_s for r in af.rotors])
    rel = thrust_curve * u * u + (1.0 - thrust_curve) * u
    return wmax * np.sqrt(np.maximum(rel, 0.0))


def _state_matrix(af: Airframe, flight: FlightData) -> np.ndarray:
    n = flight.t_s.size
    X = np.zeros((n, af.n_states))
    X[:, 2] = -100.0  # far above the ground plane (the model runs without contact)
    X[:, IDX_VEL:IDX_VEL + 3] = flight.vel_w
    X[:, IDX_QUAT:IDX_QUAT + 4] = flight.quat_wb
    X[:, IDX_OMEGA:IDX_OMEGA + 3] = flight.omega_b
    return X


def _window_starts(t: np.ndarray, use: np.ndarray, window_s: float) -> np.ndarray:
    starts = np.zeros(t.size, dtype=bool)
    t0 = -np.inf
    for k in range(t.size):
        if not use[k]:
            t0 = -np.inf
            continue
        if t[k] - t0 >= window_s or (k > 0 and not use[k - 1]):
            starts[k] = True
            t0 = t[k]
    return starts


@dataclass
class _Model:
    """One airframe packed for replays, with the slots the fit keys patch."""

    af: Airframe
    P: np.ndarray
    thrust_curve: float
    X: np.ndarray
    V: np.ndarray
    starts: np.ndarray
    flight: FlightData
    h_max: float = 1e-3

    @classmethod
    def build(cls, af: Airframe, flight: FlightData, window_s: float) -> _Model:
        _check_airframe(af, flight)
        P = pack_params(af, contact=False, ground_effect=False,
                        ideal_supply_v=12.0 if af.has_propulsion else None)
        V = np.asarray(flight.voltage_v, dtype=float)
        if af.has_propulsion:
            if not np.all(np.isfinite(V[flight.use])):
                raise InputError(f"{flight.source}: battery_status voltage is missing; an "
                                 "airframe with propulsion data needs the bus voltage")
            P[P_SUPPLY_IDEAL] = 1.0
        else:
            V = np.full(V.shape, np.nan)
        return cls(af=af, P=P, thrust_curve=float(flight.thrust_model_factor),
                   X=_state_matrix(af, flight), V=V,
                   starts=_window_starts(flight.t_s, flight.use, window_s), flight=flight)

    def predict(self, P: np.ndarray | None = None, thrust_curve: float | None = None,
                delay_s: float = 0.0) -> Prediction:
        P = self.P if P is None else P
        f = self.thrust_curve if thrust_curve is None else thrust_curve
        cmd = self.flight.motor_cmd
        if delay_s:
            t = self.flight.t_s
            cmd = np.column_stack([np.interp(t - delay_s, t, cmd[:, i])
                                   for i in range(cmd.shape[1])])
        U = model_inputs(self.af, cmd, f)
        xdot, speeds = _replay(self.flight.t_s, self.X, U, self.V, self.starts, P, self.h_max)
        fl = self.flight
        pred = np.full((fl.t_s.size, 6), np.nan)
        use = fl.use
        acc_w = xdot[use, IDX_VEL:IDX_VEL + 3] - np.array([0.0, 0.0, P[P_GRAVITY]])
        pred[use, :3] = world_to_body(fl.quat_wb[use], acc_w)
        pred[use, 3:] = xdot[use, IDX_OMEGA:IDX_OMEGA + 3]
        meas = np.hstack([fl.accel_b, fl.alpha_b])
        return Prediction(t_s=fl.t_s, predicted=pred, measured=meas, rotor_speed=speeds,
                          use=use.copy())


def world_to_body(q_wb: np.ndarray, v_w: np.ndarray) -> np.ndarray:
    """R_wbᵀ v for each row: world vectors ``v_w`` (n, 3) in body axes, attitudes ``q_wb``
    (n, 4, scalar first, body → world): v − 2w (u × v) + 2 u × (u × v)."""
    w = q_wb[:, :1]
    u = q_wb[:, 1:]
    c = np.cross(u, v_w)
    return v_w - 2.0 * w * c + 2.0 * np.cross(u, c)


def _rotor_slots(P: np.ndarray, slot: int) -> np.ndarray:
    nr = int(P[P_N_ROTORS])
    return P_GLOBAL_SIZE + np.arange(nr) * ROTOR_STRIDE + slot


def _hover_rel(P: np.ndarray, af: Airframe) -> float:
    """Σ k Ω_max² over the rotors, the thrust at full command."""
    k = P[_rotor_slots(P, R_K)]
    wmax = np.array([r.speed_max_rad_s for r in af.rotors])
    return float(np.sum(k * wmax * wmax))


def hover_throttle_of(P: np.ndarray, af: Airframe, thrust_curve: float) -> float:
    """The command u with f u² + (1 − f) u = m g / Σ kΩ_max² (airframes without
    propulsion data; NaN when the rotors cannot hold the weight)."""
    need = P[P_MASS] * P[P_GRAVITY] / _hover_rel(P, af)
    f = thrust_curve
    if need > 1.0 or need <= 0.0:
        return math.nan
    if abs(f) < 1e-12:
        return need
    return (-(1.0 - f) + math.sqrt((1.0 - f) ** 2 + 4.0 * f * need)) / (2.0 * f)


# ---------------------------------------------------------------------------
# statistics
# ---------------------------------------------------------------------------
def residual_stats(pred: Prediction) -> dict[str, dict[str, float]]:
    """Per channel (``CHANNELS``): the samples, the mean (bias), standard deviation and
    RMS of the residual, the RMS of the measurement, and the share of the measured
    variance the model explains (1 − var(e)/var(measured))."""
    out: dict[str, dict[str, float]] = {}
    e = pred.residual[pred.use]
    meas = pred.measured[pred.use]
    for c, name in enumerate(CHANNELS):
        ec = e[:, c]
        mc = meas[:, c]
        n = int(ec.size)
        if n == 0:
            out[name] = {"n": 0}
            continue
        var_m = float(np.var(mc))
        out[name] = {"n": n, "unit": CHANNEL_UNITS[c], "mean": float(np.mean(ec)),
                     "std": float(np.std(ec)), "rms": float(np.sqrt(np.mean(ec * ec))),
                     "measured_rms": float(np.sqrt(np.mean(mc * mc))),
                     "explained": (1.0 - float(np.var(ec)) / var_m) if var_m > 0 else None}
    return out


def _require_samples(flight: FlightData, minimum: int = 20) -> None:
    if flight.n_used < minimum:
        reasons = [n for n in flight.notes if not n.startswith(("grid:", "angular acc"))]
        why = "; ".join(reasons) if reasons else "too few airborne samples logged"
        raise InputError(f"{flight.source}: only {flight.n_used} samples to compare "
                         f"(at least {minimum} airborne multirotor samples needed): {why}")


@dataclass(frozen=True)
class Comparison:
    """:func:`compare`'s result: the prediction and its residual statistics."""

    prediction: Prediction
    stats: dict[str, dict[str, float]]
    airframe: str
    window_s: float


def compare(flight: FlightData, airframe: Airframe, *, window_s: float = WINDOW_S
            ) -> Comparison:
    """The equation error of ``airframe`` on the flight: the model's specific force and
    angular acceleration from the logged state and commands, against the logged IMU,
    rotor states reset every ``window_s`` seconds. Raises InputError without enough
    airborne samples."""
    _require_samples(flight)
    m = _Model.build(airframe, flight, window_s)
    pred = m.predict()
    return Comparison(prediction=pred, stats=residual_stats(pred), airframe=airframe.name,
                      window_s=window_s)
