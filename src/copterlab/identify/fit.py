"""Least-squares identification on the equation errors (copterlab.identify): the fit
keys, their patches of the packed model, the fit and the identified airframe."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from copterlab.aero import A_BODY_CD
from copterlab.airframe.model import Airframe
from copterlab.dynamics import (
    P_DRAG_LIN,
    P_DRAG_QUAD,
    P_GRAVITY,
    P_INERTIA,
    P_INERTIA_INV,
    P_MASS,
    R_B,
    R_K,
    R_TAU,
    aero_base,
)
from copterlab.errors import InputError
from copterlab.identify.replay import (
    CHANNELS,
    WINDOW_S,
    FlightData,
    Prediction,
    _hover_rel,
    _Model,
    _require_samples,
    _rotor_slots,
    hover_throttle_of,
    residual_stats,
)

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
