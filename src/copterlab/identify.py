"""Equation-error comparison and parameter identification from flight data (layer 5).

A flight log gives, at each sample, the vehicle's state (attitude, body rates,
velocity), the commands its motors received and what its IMU measured: the specific
force ``f_b`` (accelerometer, body FRD, m/s²) and the angular acceleration ``α_b``
(rad/s², the derivative of the gyro). The *equation error* of the model at a sample is
what the model's derivative predicts from the logged state and commands minus what
was measured:

    e_f = R_wbᵀ (v̇_w − g e_down) − f_b,      e_α = ω̇_b − α_b,

with ``v̇_w`` and ``ω̇_b`` from :func:`copterlab.dynamics.derivative_into` at the logged
state. Only the rotor states (speeds, which no log holds) are simulated: over short
windows, reset at each window's start to the steady state of the command, driven by
the logged commands in between (exactly for a first-order motor; RK4 sub-steps for
the electric motor model). A long open-loop replay diverges within a second and
means nothing; the equation error does not accumulate.

:func:`compare` gives the residual statistics per axis; :func:`identify` fits chosen
parameters (``FIT_KEYS``) by least squares (``scipy.optimize.least_squares``) on the
weighted equation errors and returns estimates, standard errors (from the Jacobian and
the residual variance, inflated for the residuals' autocorrelation), the residuals
before and after, and the airframe with the estimates
(:func:`identified_airframe`). The mass is the given airframe's: the log measures
accelerations, so thrust and mass enter only as their ratio — a log cannot tell a
heavier vehicle with stronger rotors from the one assumed.

Commands: a motor command ``u`` in [0, 1] (PX4's ``actuator_motors``, or a PWM output
normalised by its range) maps to the model's input. For an airframe without
propulsion data, the commanded speed is ``Ω = Ω_max √(f u² + (1 − f) u)`` so that
the static thrust ``kΩ²`` is ``kΩ_max² (f u² + (1 − f) u)``: ``f`` is PX4's thrust
model factor ``THR_MDL_FAC`` (0: thrust linear in the command). With propulsion data,
``u`` is the ESC throttle and the bus is the logged battery voltage (an ideal supply
per sample).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from copterlab.aero import A_BODY_CD
from copterlab.airframe.model import IDX_OMEGA, IDX_QUAT, IDX_ROTOR, IDX_VEL, Airframe
from copterlab.dynamics import (
    MOTOR_ELECTRIC,
    P_DRAG_LIN,
    P_DRAG_QUAD,
    P_GLOBAL_SIZE,
    P_GRAVITY,
    P_INERTIA,
    P_INERTIA_INV,
    P_MASS,
    P_MOTOR_KIND,
    P_N_ROTORS,
    P_SUPPLY_IDEAL,
    P_V_IDEAL,
    R_B,
    R_K,
    R_TAU,
    R_WMAX,
    R_WMIN,
    ROTOR_STRIDE,
    aero_base,
    derivative_into,
    pack_params,
)
from copterlab.errors import InputError

CHANNELS = ("f_x", "f_y", "f_z", "alpha_x", "alpha_y", "alpha_z")
CHANNEL_UNITS = ("m/s²", "m/s²", "m/s²", "rad/s²", "rad/s²", "rad/s²")

FIT_KEYS: dict[str, str] = {
    "thrust_coeff": "k of every rotor, one scale (T = kΩ²; with propulsion data: the "
                    "propeller's C_T)",
    "hover_throttle": "the command that holds the airframe's weight (instead of "
                      "thrust_coeff: the same thrust scale, parametrised by hover)",
    "thrust_curve": "f of the command-to-thrust curve f u² + (1 − f) u (PX4's THR_MDL_FAC)",
    "torque_coeff": "b of every rotor, one scale (Q = bΩ²; with propulsion data: C_P)",
    "time_constant": "the first-order motor lag τ (airframes without propulsion data)",
    "inertia_xx": "I_xx (kg·m²)", "inertia_yy": "I_yy (kg·m²)", "inertia_zz": "I_zz (kg·m²)",
    "drag_linear_xy": "[drag] linear, x and y (N·s/m)",
    "drag_linear_z": "[drag] linear, z (N·s/m)",
    "drag_quadratic_xy": "[drag] quadratic, x and y (N·s²/m²)",
    "drag_quadratic_z": "[drag] quadratic, z (N·s²/m²)",
    "aero_body_drag_xy": "[aero] body drag ½ρC_D A, x and y (N·s²/m²; aero model on)",
    "aero_body_drag_z": "[aero] body drag ½ρC_D A, z (N·s²/m²; aero model on)",
    "delay": "the delay from a logged command to its effect (s: transport, ESC, the IMU's "
             "filters); reported, not written to the airframe",
}

DEFAULT_FIT = ("thrust_coeff",)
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


def _key_value(key: str, m: _Model) -> float:
    """The airframe's value of a fit key (the fit's starting point)."""
    P = m.P
    if key == "thrust_coeff":
        return float(P[_rotor_slots(P, R_K)][0])
    if key == "torque_coeff":
        return float(P[_rotor_slots(P, R_B)][0])
    if key == "time_constant":
        return float(P[_rotor_slots(P, R_TAU)][0])
    if key == "thrust_curve":
        return m.thrust_curve
    if key == "hover_throttle":
        return hover_throttle_of(P, m.af, m.thrust_curve)
    if key == "delay":
        return 0.0
    axis = {"x": 0, "y": 1, "z": 2}
    if key.startswith("inertia_"):
        i = axis[key[-1]]
        return float(P[P_INERTIA + 4 * i])
    if key.startswith("drag_"):
        base = P_DRAG_LIN if "linear" in key else P_DRAG_QUAD
        return float(P[base + (2 if key.endswith("_z") else 0)])
    if key.startswith("aero_body_drag"):
        return float(P[aero_base(P) + A_BODY_CD + (2 if key.endswith("_z") else 0)])
    raise InputError(f"--fit {key}: unknown key (one of {', '.join(FIT_KEYS)})")


def _check_keys(keys: Sequence[str], af: Airframe) -> None:
    for k in keys:
        if k not in FIT_KEYS:
            raise InputError(f"--fit {k}: unknown key (one of {', '.join(FIT_KEYS)})")
    if len(set(keys)) != len(keys):
        raise InputError("--fit: a key is given twice")
    if "thrust_coeff" in keys and "hover_throttle" in keys:
        raise InputError("--fit: thrust_coeff and hover_throttle are the same thrust scale; "
                         "give one")
    aero = af.aero.on
    for k in keys:
        if k in ("thrust_curve", "hover_throttle", "time_constant") and af.has_propulsion:
            raise InputError(f"--fit {k}: only for an airframe without [propulsion] (its "
                             "motor model maps throttle to speed itself)")
        if k.startswith("drag_") and aero:
            raise InputError(f"--fit {k}: the [aero] model replaces the [drag] table's "
                             "linear and quadratic terms; fit aero_body_drag_xy/_z")
        if k.startswith("aero_") and not aero:
            raise InputError(f"--fit {k}: the airframe has no [aero] model")
        if k in ("thrust_coeff", "torque_coeff") and af.aero.model == "bem":
            raise InputError(f"--fit {k}: the [aero] bem model derives the rotor loads "
                             "from blade elements, not from k and b")


def _patched(m: _Model, keys: Sequence[str], theta: np.ndarray
             ) -> tuple[np.ndarray, float, float]:
    """(P, thrust curve f, command delay) with the fit keys set to ``theta``."""
    P = m.P.copy()
    f = m.thrust_curve
    delay = 0.0
    for key, v in zip(keys, theta, strict=True):
        if key == "thrust_curve":
            f = float(v)
        elif key == "delay":
            delay = float(v)
    for key, v in zip(keys, theta, strict=True):
        if key == "thrust_coeff":
            P[_rotor_slots(P, R_K)] = v
        elif key == "torque_coeff":
            P[_rotor_slots(P, R_B)] = v
        elif key == "time_constant":
            P[_rotor_slots(P, R_TAU)] = v
        elif key.startswith("inertia_"):
            i = "xyz".index(key[-1])
            P[P_INERTIA + 4 * i] = v
        elif key.startswith("drag_"):
            base = P_DRAG_LIN if "linear" in key else P_DRAG_QUAD
            for i in ((2,) if key.endswith("_z") else (0, 1)):
                P[base + i] = v
        elif key.startswith("aero_body_drag"):
            ab = aero_base(P) + A_BODY_CD
            for i in ((2,) if key.endswith("_z") else (0, 1)):
                P[ab + i] = v
    if any(k.startswith("inertia_") for k in keys):
        inertia = P[P_INERTIA:P_INERTIA + 9].reshape(3, 3)
        P[P_INERTIA_INV:P_INERTIA_INV + 9] = np.linalg.inv(inertia).ravel()
    if "hover_throttle" in keys:  # the thrust scale that holds the weight at this command
        h = float(theta[list(keys).index("hover_throttle")])
        rel = f * h * h + (1.0 - f) * h
        k = P[_rotor_slots(P, R_K)]
        P[_rotor_slots(P, R_K)] = k * (P[P_MASS] * P[P_GRAVITY] / (rel * _hover_rel(P, m.af)))
    return P, f, delay


def _bounds(key: str, v0: float) -> tuple[float, float]:
    if key == "thrust_curve":
        return 0.0, 1.0
    if key == "hover_throttle":
        return 1e-3, 1.0
    if key == "delay":
        return 0.0, MAX_DELAY_S
    if key.startswith(("drag_", "aero_")):
        return 0.0, max(10.0 * v0, 1.0)
    return v0 * 1e-2, v0 * 1e2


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


# ---------------------------------------------------------------------------
# identification
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Estimate:
    """One fitted parameter: the airframe's value, the estimate and its standard error
    (``identifiable``: the standard error is below half the estimate)."""

    key: str
    initial: float
    value: float
    std_error: float
    identifiable: bool


@dataclass(frozen=True)
class Identification:
    """:func:`identify`'s result."""

    estimates: list[Estimate]
    before: dict[str, dict[str, float]]
    after: dict[str, dict[str, float]]
    prediction_before: Prediction
    prediction_after: Prediction
    P: np.ndarray
    thrust_curve: float
    hover_throttle: float
    correlation: np.ndarray
    se_inflation: float
    n_samples: int
    mass_kg: float
    notes: tuple[str, ...] = field(default_factory=tuple)

    def estimate(self, key: str) -> Estimate:
        """The estimate of ``key``."""
        for e in self.estimates:
            if e.key == key:
                return e
        raise KeyError(key)


FORCE_KEYS = ("thrust_coeff", "hover_throttle", "thrust_curve", "delay")
MAX_DELAY_S = 0.3


def _channels(keys: Sequence[str]) -> list[int]:
    """The residual channels a fit reads: specific force for the thrust and drag keys,
    angular acceleration for the moment keys (torque, inertia, motor lag), both for a
    mix."""
    force = any(k in FORCE_KEYS or k.startswith(("drag_", "aero_")) for k in keys)
    moment = any(k in ("torque_coeff", "time_constant") or k.startswith("inertia_")
                 for k in keys)
    return ([0, 1, 2] if force else []) + ([3, 4, 5] if moment else [])


MIN_EXPLAINED = 0.2  # an estimate counts only where the fit explains this much variance
_KEY_AXES = {"inertia_xx": ("alpha_x",), "inertia_yy": ("alpha_y",),
             "inertia_zz": ("alpha_z",), "torque_coeff": ("alpha_z",),
             "time_constant": CHANNELS}


def _explained(key: str, stats: dict) -> float:
    """The largest share of measured variance the fitted model explains on the axes
    ``key`` acts on (a parameter no axis responds to is not seen by the log)."""
    axes = _KEY_AXES.get(key, CHANNELS[:3])
    vals = [stats[a].get("explained") for a in axes]
    vals = [v for v in vals if v is not None]
    return max(vals) if vals else 0.0


def _weights(pred: Prediction) -> np.ndarray:
    """1/σ per channel from a robust spread of the residual (MAD), so each channel counts
    by its own noise."""
    e = pred.residual[pred.use]
    mad = np.median(np.abs(e - np.median(e, axis=0)), axis=0) * 1.4826
    floor = np.array([1e-3] * 3 + [1e-2] * 3)
    return 1.0 / np.maximum(mad, floor)


def _autocorr_inflation(r: np.ndarray) -> float:
    """√((1 + ρ)/(1 − ρ)) from the mean lag-1 autocorrelation ρ of the channels'
    residuals (coloured residuals make the plain standard errors too small)."""
    rho = []
    for c in range(r.shape[1]):
        x = r[:, c] - r[:, c].mean()
        d = float(x @ x)
        if d > 0 and x.size > 2:
            rho.append(float(x[1:] @ x[:-1]) / d)
    p = min(max(float(np.mean(rho)) if rho else 0.0, 0.0), 0.95)
    return math.sqrt((1.0 + p) / (1.0 - p))


def identify(flight: FlightData, airframe: Airframe, *, fit: Sequence[str] = DEFAULT_FIT,
             window_s: float = WINDOW_S) -> Identification:
    """Fit the parameters ``fit`` (keys of ``FIT_KEYS``) of ``airframe`` to the flight by
    least squares on the equation errors of every used sample (steady and manoeuvring
    alike), each channel weighted by the inverse of its residual spread (re-estimated
    once after a first fit). The mass stays the airframe's."""
    from scipy.optimize import least_squares

    keys = list(fit)
    if not keys:
        raise InputError("--fit: give at least one key")
    _check_keys(keys, airframe)
    _require_samples(flight, minimum=max(20, 3 * len(keys)))
    m = _Model.build(airframe, flight, window_s)
    theta0 = np.array([_key_value(k, m) for k in keys])
    if not np.all(np.isfinite(theta0)):
        bad = [k for k, v in zip(keys, theta0, strict=True) if not math.isfinite(v)]
        raise InputError(f"--fit {bad[0]}: the airframe gives no finite starting value")
    lo, hi = zip(*(_bounds(k, v) for k, v in zip(keys, theta0, strict=True)), strict=True)
    initial = theta0.copy()
    theta0 = np.clip(theta0, np.array(lo) + 1e-12, np.array(hi) - 1e-12)
    before = m.predict()
    use = before.use

    chans = _channels(keys)

    def residuals(theta: np.ndarray, w: np.ndarray) -> np.ndarray:
        P, f, d = _patched(m, keys, theta)
        pr = m.predict(P, f, d)
        r = (pr.residual[use][:, chans] * w[chans]).ravel()
        return np.where(np.isfinite(r), r, 1e3)

    w = _weights(before)
    sol = least_squares(residuals, theta0, args=(w,), bounds=(lo, hi), x_scale="jac",
                        method="trf")
    P1, f1, d1 = _patched(m, keys, sol.x)
    w = _weights(m.predict(P1, f1, d1))
    sol = least_squares(residuals, sol.x, args=(w,), bounds=(lo, hi), x_scale="jac",
                        method="trf")
    P, f, delay = _patched(m, keys, sol.x)
    after = m.predict(P, f, delay)
    r = sol.fun.reshape(-1, len(chans))
    dof = max(r.size - len(keys), 1)
    s2 = float(sol.fun @ sol.fun) / dof
    J = sol.jac
    try:
        cov = np.linalg.pinv(J.T @ J) * s2
    except np.linalg.LinAlgError:
        cov = np.full((len(keys), len(keys)), np.nan)
    infl = _autocorr_inflation(r)
    se = np.sqrt(np.maximum(np.diag(cov), 0.0)) * infl
    d = np.sqrt(np.maximum(np.diag(cov), 1e-300))
    corr = cov / np.outer(d, d)
    at_bound = [bool(np.isclose(v, a, rtol=1e-6, atol=0) or np.isclose(v, b, rtol=1e-6,
                                                                           atol=0))
                for v, a, b in zip(sol.x, lo, hi, strict=True)]
    after_stats = residual_stats(after)
    explains = [_explained(k, after_stats) >= MIN_EXPLAINED for k in keys]
    ests = [Estimate(key=k, initial=float(v0), value=float(v), std_error=float(s),
                     identifiable=bool(math.isfinite(s) and s < 0.5 * abs(v) and not ab
                                       and ex))
            for k, v0, v, s, ab, ex in zip(keys, initial, sol.x, se, at_bound, explains,
                                           strict=True)]
    notes = [f"mass fixed at {airframe.mass.mass_kg:g} kg (the airframe's): a log measures "
             "accelerations, so thrust and mass enter only as their ratio, and every force "
             "estimate scales with the mass assumed"]
    notes += [f"{e.key}: not identifiable from this log ("
              + ("the fit ran to the bound of its range" if ab else
                 f"standard error {e.std_error:.3g} against the estimate {e.value:.3g}"
                 if e.std_error >= 0.5 * abs(e.value) else
                 f"the fitted model explains under {MIN_EXPLAINED:.0%} of the variance of "
                 "the axes it acts on") + ")"
              for e, ab in zip(ests, at_bound, strict=True) if not e.identifiable]
    hover = (hover_throttle_of(P, airframe, f) if not airframe.has_propulsion else math.nan)
    return Identification(estimates=ests, before=residual_stats(before),
                          after=after_stats, prediction_before=before,
                          prediction_after=after, P=P, thrust_curve=f, hover_throttle=hover,
                          correlation=corr, se_inflation=infl, n_samples=int(use.sum()),
                          mass_kg=airframe.mass.mass_kg, notes=tuple(notes))


def identified_airframe(airframe: Airframe, result: Identification, *,
                        name: str | None = None) -> Airframe:
    """``airframe`` with the identification's estimates in place (with propulsion data,
    the propeller's C_T and C_P scaled as k and b were)."""
    P = result.P
    k = P[_rotor_slots(P, R_K)]
    b = P[_rotor_slots(P, R_B)]
    tau = P[_rotor_slots(P, R_TAU)]
    changes: dict = {"name": name or f"{airframe.name}-identified",
                     "source": f"identified from {result.n_samples} log "
                               f"samples by copterlab identify ({airframe.source})"}
    if airframe.has_propulsion:
        prop = airframe.propulsion
        k0 = airframe.rotors[0].thrust_coeff
        b0 = airframe.rotors[0].torque_coeff
        pp = dataclasses.replace(
            prop.propeller,
            thrust_coeff_ct=float(prop.propeller.thrust_coeff_ct * k[0] / k0),
            power_coeff_cp=float(prop.propeller.power_coeff_cp * b[0] / b0))
        changes["propulsion"] = dataclasses.replace(prop, propeller=pp)
        changes["rotors"] = tuple(dataclasses.replace(r, thrust_coeff=float(k[i]),
                                                      torque_coeff=float(b[i]))
                                  for i, r in enumerate(airframe.rotors))
    else:
        changes["rotors"] = tuple(dataclasses.replace(r, thrust_coeff=float(k[i]),
                                                      torque_coeff=float(b[i]),
                                                      time_constant_s=float(tau[i]))
                                  for i, r in enumerate(airframe.rotors))
    inertia = P[P_INERTIA:P_INERTIA + 9].reshape(3, 3)
    if not np.allclose(inertia, np.asarray(airframe.mass.inertia_kg_m2), rtol=0, atol=0):
        # the file then states the mass directly ([mass]): components would recompute it
        changes["mass"] = dataclasses.replace(
            airframe.mass, inertia_kg_m2=tuple(tuple(float(v) for v in row) for row in inertia))
        changes["components"] = ()
    if not airframe.aero.on:
        changes["drag"] = dataclasses.replace(
            airframe.drag,
            linear_n_s_m=tuple(float(v) for v in P[P_DRAG_LIN:P_DRAG_LIN + 3]),
            quadratic_n_s2_m2=tuple(float(v) for v in P[P_DRAG_QUAD:P_DRAG_QUAD + 3]))
    else:
        ab = aero_base(P) + A_BODY_CD
        changes["aero"] = dataclasses.replace(
            airframe.aero, body_drag_n_s2_m2=tuple(float(v) for v in P[ab:ab + 3]))
    return dataclasses.replace(airframe, **changes)


__all__ = [
    "CHANNELS", "DEFAULT_FIT", "FIT_KEYS", "Comparison", "Estimate", "FlightData",
    "Identification", "Prediction", "compare", "hover_throttle_of", "identified_airframe",
    "identify", "model_inputs", "residual_stats", "world_to_body",
]
