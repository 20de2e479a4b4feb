"""Simulation runs and their results (layer 8).

``simulate_open_loop`` integrates the full nonlinear model under given
inputs; every run returns a :class:`SimResult` with time-first arrays.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from copterlab import logschema as ls
from copterlab.airframe.model import IDX_OMEGA, IDX_POS, IDX_QUAT, IDX_ROTOR, IDX_VEL, Airframe
from copterlab.dynamics import (
    electrical_log,
    pack_params,
)
from copterlab.errors import InputError
from copterlab.frames import quats_to_euler
from copterlab.integrate import (
    DEFAULT_DT,
    STATUS_NONFINITE,
    rk4_run,
    rk4_run_callable,
)
from copterlab.units import G0, coulomb_to_mah

InputSpec = np.ndarray | Callable[[float, np.ndarray], np.ndarray]


@dataclass
class SimResult:
    """A simulation log. ``states`` (n_samples, n_states) follows ``state_names``.

    ``inputs`` (n_samples, n_inputs): open loop, the input held from each sample
    on; closed loop, the input the controller applied over the step that ended
    at the sample (row 0: the initial input), i.e. what the plant saw.
    """

    time_s: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    servo_names: tuple[str, ...]
    n_rotors: int
    status: str = "ok"  # "ok", or why the run stopped early
    metadata: dict = field(default_factory=dict)
    extra_columns: dict[str, np.ndarray] = field(default_factory=dict)  # derived log columns

    @property
    def euler_rad(self) -> np.ndarray:
        """(n_samples, 3) ZYX roll, pitch, yaw in rad."""
        return quats_to_euler(np.ascontiguousarray(self.states[:, IDX_QUAT : IDX_QUAT + 4]))

    @property
    def altitude_m(self) -> np.ndarray:
        """Altitude of the centre of mass above ground, −pos_d (m)."""
        return -self.states[:, IDX_POS + 2]

    def columns(self) -> dict[str, np.ndarray]:
        """The log's columns in order (names with units, :mod:`copterlab.logschema`), as
        ``copterlab.io.write_log`` writes them to ``log.csv``."""
        s = self.states
        eul = self.euler_rad
        cols: dict[str, np.ndarray] = {ls.TIME: self.time_s}
        for k, n in enumerate(ls.POS_NED):
            cols[n] = s[:, IDX_POS + k]
        for k, n in enumerate(ls.VEL_NED):
            cols[n] = s[:, IDX_VEL + k]
        for k, n in enumerate(ls.EULER):
            cols[n] = eul[:, k]
        for k, n in enumerate(ls.RATES_B):
            cols[n] = s[:, IDX_OMEGA + k]
        for i in range(self.n_rotors):
            cols[ls.name(ls.ROTOR_SPEED, n=i + 1)] = s[:, IDX_ROTOR + i]
        for j, name in enumerate(self.servo_names):
            cols[ls.name(ls.SERVO_ANGLE, servo=name)] = s[:, IDX_ROTOR + self.n_rotors + j]
        for k, n in enumerate(ls.QUAT):
            cols[n] = s[:, IDX_QUAT + k]
        cols[ls.ALTITUDE] = self.altitude_m
        for k, n in enumerate(self.input_names):
            cols[n] = self.inputs[:, k]
        for k in range(IDX_ROTOR + self.n_rotors + len(self.servo_names), s.shape[1]):
            cols[self.state_names[k]] = s[:, k]
        cols.update(self.extra_columns)
        return cols

    def to_pandas(self):
        """The log as a ``pandas.DataFrame`` (needs the optional pandas package)."""
        try:
            import pandas as pd
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise InputError("to_pandas needs pandas: pip install 'copterlab[pandas]'") from exc
        return pd.DataFrame(self.columns())

    def summary(self) -> dict:
        """Headline numbers of the run: status, duration (s), sample count, final altitude
        and its change (m), largest horizontal drift from the start (m), largest tilt (deg),
        then the metadata."""
        alt = self.altitude_m
        eul = self.euler_rad
        return {
            "status": self.status,
            "duration_s": float(self.time_s[-1]) if self.time_s.size else 0.0,
            "n_samples": int(self.time_s.size),
            "final_altitude_m": float(alt[-1]),
            "altitude_change_m": float(alt[-1] - alt[0]),
            "max_horizontal_drift_m": float(np.max(np.hypot(
                self.states[:, IDX_POS] - self.states[0, IDX_POS],
                self.states[:, IDX_POS + 1] - self.states[0, IDX_POS + 1]))),
            "max_tilt_deg": float(np.degrees(np.max(np.arccos(np.clip(
                np.cos(eul[:, 0]) * np.cos(eul[:, 1]), -1.0, 1.0))))),
            **self.metadata,
        }


MAX_STEPS = 1e9  # one run; a longer one is almost surely a unit mistake (about 1.5 h of CPU)


def check_run_args(duration: float, dt: float, log_every: int) -> int:
    """Number of ``dt`` steps in ``duration`` (s), after checking both (0 < dt ≤ 0.1 s, a
    whole number of steps, at most MAX_STEPS) and ``log_every`` ≥ 1; InputError
    otherwise."""
    if not (math.isfinite(duration) and duration > 0):
        raise InputError(f"duration: must be a positive finite number of seconds, got {duration}")
    if not (math.isfinite(dt) and 0 < dt <= 0.1):
        raise InputError(f"dt: must be in (0, 0.1] s, got {dt}")
    if log_every < 1:
        raise InputError(f"log_every: must be >= 1, got {log_every}")
    ratio = duration / dt
    if not math.isfinite(ratio) or ratio > MAX_STEPS:
        raise InputError(f"duration/dt: {duration} s at dt = {dt} s is more than "
                         f"{MAX_STEPS:.0e} steps")
    n = int(round(ratio))
    if abs(n * dt - duration) > 1e-9 * max(1.0, duration):
        raise InputError(f"duration: {duration} s is not a whole number of dt = {dt} s steps")
    return n


def simulate_open_loop(
    airframe: Airframe,
    x0: np.ndarray,
    inputs: InputSpec,
    duration: float,
    dt: float = DEFAULT_DT,
    *,
    log_every: int = 1,
    gravity: float = G0,
    wind_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0),
    contact: bool = True,
    drag: bool = True,
    ideal_supply_v: float | None = None,
) -> SimResult:
    """Integrate the nonlinear model open loop with fixed-step RK4.

    ``inputs`` is a constant vector (n_inputs,), an (n_steps, n_inputs) array
    (row k held over step k), or a callable ``u(t, x)`` sampled at the start
    of each step. Inputs follow ``airframe.input_names``. A run whose state
    stops being finite ends there with ``status == "non-finite state"``.
    ``ideal_supply_v`` flies a propulsion airframe on a constant-voltage
    supply instead of its LiPo.
    """
    n_steps = check_run_args(duration, dt, log_every)
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != (airframe.n_states,):
        raise InputError(f"x0: expected {airframe.n_states} states "
                         f"({', '.join(airframe.state_names)}), got shape {x0.shape}")
    P = pack_params(airframe, gravity=gravity, wind_ned_m_s=wind_ned_m_s, contact=contact,
                    drag=drag, ideal_supply_v=ideal_supply_v)
    nu = airframe.n_inputs
    status = "ok"
    if callable(inputs):
        X, U = rk4_run_callable(x0, inputs, P, dt, n_steps, log_every)
        bad = np.flatnonzero(~np.all(np.isfinite(X), axis=1))
        if bad.size:
            X, U = X[: bad[0] + 1], U[: bad[0] + 1]
            status = "non-finite state"
    else:
        arr = np.asarray(inputs, dtype=float)
        if arr.shape == (nu,):
            arr = np.broadcast_to(arr, (n_steps, nu))
        if arr.shape != (n_steps, nu):
            raise InputError(f"inputs: expected shape ({nu},) or ({n_steps}, {nu}) for "
                             f"{', '.join(airframe.input_names)}, got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise InputError("inputs: every value must be finite")
        arr = np.ascontiguousarray(arr)
        X, n_valid, code = rk4_run(x0, arr, P, dt, log_every)
        X = X[:n_valid]
        if code == STATUS_NONFINITE:
            status = "non-finite state"
        idx = np.minimum(np.arange(X.shape[0]) * log_every, n_steps - 1)
        U = arr[idx]
    t = np.arange(X.shape[0]) * dt * log_every
    extra = electrical_columns(airframe, X, U, P) if airframe.has_propulsion else {}
    extra.update(vortex_ring_columns(airframe, X, P))
    return SimResult(
        time_s=t, states=X, inputs=U, state_names=airframe.state_names,
        input_names=airframe.input_names, servo_names=tuple(s.name for s in airframe.servos),
        n_rotors=airframe.n_rotors, status=status,
        metadata={"airframe": airframe.name, "dt_s": dt, "log_every": log_every,
                  "integrator": "rk4"},
        extra_columns=extra,
    )


def vortex_ring_columns(airframe: Airframe, X: np.ndarray, P: np.ndarray,
                        wind: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """rotor{n}_vrs log columns: each rotor's vortex-ring model weight at the logged
    states (``bem`` aero only; empty otherwise). ``wind`` ((rows, 3), the closed loop's
    logged total wind NED, :func:`wind_columns`) is the air each row's rotors flew in,
    gusts and turbulence included; None: the steady wind packed in ``P`` (an open-loop
    run's only wind).

    The wind enters the rotors' air velocity only as ``v − wind``
    (:func:`copterlab.dynamics.rotor_air_states`), so the rows are evaluated at their
    velocity less their wind with ``P``'s wind zero: what
    ``vortex_ring_weights(X[k], P with the wind of row k)`` gives, in one call."""
    from copterlab.aero import A_MODEL, MODEL_BEM
    from copterlab.dynamics import P_WIND, aero_base, vortex_ring_weights

    if int(P[aero_base(P) + A_MODEL]) != MODEL_BEM:
        return {}
    X = np.array(X, dtype=np.float64, order="C")
    P = np.array(P, dtype=np.float64, order="C")
    if wind is not None:
        X[:, IDX_VEL : IDX_VEL + 3] -= wind
        P[P_WIND : P_WIND + 3] = 0.0
    lam = vortex_ring_weights(X, P)
    return {ls.name(ls.VORTEX_RING, n=i + 1): lam[:, i] for i in range(airframe.n_rotors)}


def wind_columns(wind: np.ndarray | None) -> dict[str, np.ndarray]:
    """wind_n_m_s, wind_e_m_s, wind_d_m_s log columns: the closed loop's logged total
    wind NED (constant, gust and turbulence; the steady wind packed in the parameters
    included) over the step that ended at each row; empty for None."""
    if wind is None:
        return {}
    return {name: np.ascontiguousarray(wind[:, c]) for c, name in enumerate(ls.WIND_NED)}


def electrical_columns(airframe: Airframe, X: np.ndarray, U: np.ndarray,
                       P: np.ndarray) -> dict[str, np.ndarray]:
    """battery_v, battery_a, battery_used_mah and motor{n}_current_a log columns."""
    e = electrical_log(np.ascontiguousarray(X), np.ascontiguousarray(U), P)
    cols = {ls.BATTERY_V: e[:, 0], ls.BATTERY_A: e[:, 1],
            ls.BATTERY_USED_MAH: coulomb_to_mah(X[:, airframe.n_states - 1])}
    for i in range(airframe.n_rotors):
        cols[ls.name(ls.MOTOR_CURRENT, n=i + 1)] = e[:, 2 + i]
    return cols


