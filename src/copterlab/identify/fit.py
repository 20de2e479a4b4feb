"""Least-squares identification on the equation errors (copterlab.identify): the fit
keys, their patches of the packed model, the fit and the identified airframe."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from copterlab.aero import (
    A_BODY_CD,
    A_C,
    A_Q0,
    A_RADIUS,
    A_RHO_A,
    A_SIGMA_CD0,
    A_T0,
    A_THETA,
    bem_axial,
    bem_loads,
)
from copterlab.airframe.model import Airframe
from copterlab.airframe.validate import ZERO_LIFT_RANGE_DEG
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
    "solidity": "[aero] bem: the blade solidity σ (the thrust scale through the blade "
                "elements; k and b move with it)",
    "zero_lift_angle_deg": "[aero] bem: the blade sections' zero-lift angle α₀ (deg; the "
                           "aerodynamic pitch θ₇₅ − α₀; k and b move with it)",
    "lift_slope_per_rad": "[aero] bem: the sections' lift slope a (1/rad; enters as σa; "
                          "k and b move with it)",
    "profile_drag_coeff": "[aero] bem: the profile drag C_d0 (the torque scale through the "
                          "blade elements; b moves with it)",
}
# the [aero] bem keys: the blade-element model's loads, scaled per rotor to k and b as
# the airframe packs them (copterlab.aero.rotor_aero); a fit keeps those scales, so k
# and b follow the blade elements' static thrust and torque (the canonical model)
BLADE_KEYS = ("solidity", "zero_lift_angle_deg", "lift_slope_per_rad", "profile_drag_coeff")
BLADE_THRUST_KEYS = BLADE_KEYS[:3]
# two blade keys whose estimates correlate this strongly are not told apart by the log
MAX_BLADE_CORRELATION = 0.95
# α₀ sits near 0 (0 for a flat or symmetric section): its estimate counts when its
# standard error is under a tenth of the allowed range (1.5°: cambered −3° is told from
# flat 0° at two standard errors), not against its own value
ZERO_LIFT_MAX_SE_DEG = 0.1 * (ZERO_LIFT_RANGE_DEG[1] - ZERO_LIFT_RANGE_DEG[0])


DEFAULT_FIT = ("thrust_coeff",)


def default_fit(af: Airframe) -> tuple[str, ...]:
    """The keys fitted when none are given: the thrust scale (``thrust_coeff``; with the
    [aero] bem model, whose loads come from blade elements, ``solidity``)."""
    return ("solidity",) if af.aero.model == "bem" and af.aero.table is None else DEFAULT_FIT


def check_fit_keys(keys: Sequence[str], af: Airframe) -> None:
    """Raise InputError for fit keys ``af`` cannot take (unknown, twice, the same scale
    twice, a key its models do not have): before any log is read."""
    if not keys:
        raise InputError("--fit: give at least one key")
    _check_keys(keys, af)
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
    if key in BLADE_KEYS:
        a = m.af.aero
        return {"solidity": a.solidity, "lift_slope_per_rad": a.lift_slope_per_rad,
                "profile_drag_coeff": a.profile_drag_coeff,
                "zero_lift_angle_deg": math.degrees(a.zero_lift_angle_rad)}[key]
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
                             "from blade elements, not from k and b; fit "
                             + ("solidity or zero_lift_angle_deg" if k == "thrust_coeff"
                                else "profile_drag_coeff") + " instead")
        if k in BLADE_KEYS and af.aero.model != "bem":
            raise InputError(f"--fit {k}: the airframe's [aero] model is "
                             f"{af.aero.model!r}, which has no blade elements (only "
                             "model = 'bem' has aero." + k + ")")
        if k in BLADE_KEYS and af.aero.table is not None:
            raise InputError(f"--fit {k}: the airframe's [aero.propeller_table] gives the "
                             "axial thrust and torque (measured data take precedence over "
                             "the blade elements)")
    if "solidity" in keys and "lift_slope_per_rad" in keys:
        raise InputError("--fit: solidity and lift_slope_per_rad enter the thrust only as "
                         "their product σa; give one")
    if "hover_throttle" in keys and any(k in BLADE_THRUST_KEYS for k in keys):
        raise InputError("--fit: hover_throttle and the blade keys solidity, "
                         "zero_lift_angle_deg, lift_slope_per_rad are the same thrust "
                         "scale; give one")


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
    if any(k in BLADE_KEYS for k in keys):
        _patch_blades(P, m.af, {k: float(v) for k, v in zip(keys, theta, strict=True)
                                if k in BLADE_KEYS})
    if any(k.startswith("inertia_") for k in keys):
        inertia = P[P_INERTIA:P_INERTIA + 9].reshape(3, 3)
        P[P_INERTIA_INV:P_INERTIA_INV + 9] = np.linalg.inv(inertia).ravel()
    if "hover_throttle" in keys:  # the thrust scale that holds the weight at this command
        h = float(theta[list(keys).index("hover_throttle")])
        rel = f * h * h + (1.0 - f) * h
        k = P[_rotor_slots(P, R_K)]
        P[_rotor_slots(P, R_K)] = k * (P[P_MASS] * P[P_GRAVITY] / (rel * _hover_rel(P, m.af)))
    return P, f, delay


def _blade_values(af: Airframe, given: dict[str, float]) -> dict[str, float]:
    """σ, a, α₀ (deg) and C_d0: the airframe's, with ``given`` in place."""
    a = af.aero
    out = {"solidity": a.solidity, "lift_slope_per_rad": a.lift_slope_per_rad,
           "zero_lift_angle_deg": math.degrees(a.zero_lift_angle_rad),
           "profile_drag_coeff": a.profile_drag_coeff}
    out.update(given)
    return out


def _patch_blades(P: np.ndarray, af: Airframe, given: dict[str, float]) -> None:
    """Set the packed blade-element constants (c = σa/2, θ = θ₇₅ − α₀, σC_d0) from the
    airframe's keys with ``given`` in place, the model's static thrust and torque per Ω²
    with them, and every rotor's k and b so that its scale k/T₀, b/Q₀ stays the
    airframe's: the static loads then follow the blade elements."""
    v = _blade_values(af, given)
    ab = aero_base(P)
    sigma = v["solidity"]
    c = 0.5 * sigma * v["lift_slope_per_rad"]
    theta = af.aero.pitch_75_rad - math.radians(v["zero_lift_angle_deg"])
    scd0 = sigma * v["profile_drag_coeff"]
    r = P[ab + A_RADIUS]
    w0 = bem_axial(r, 0.0, 0.0, 1.0, c, theta)  # at Ω = 1 rad/s in free air, as packed
    t0, q0, _ = bem_loads(r, w0, 0.0, P[ab + A_RHO_A], r, c, theta, scd0)
    kk = _rotor_slots(P, R_K)
    bb = _rotor_slots(P, R_B)
    P[kk] *= t0 / P[ab + A_T0]
    P[bb] *= q0 / P[ab + A_Q0]
    P[ab + A_C] = c
    P[ab + A_THETA] = theta
    P[ab + A_SIGMA_CD0] = scd0
    P[ab + A_T0] = t0
    P[ab + A_Q0] = q0


def _bounds(key: str, v0: float, af: Airframe | None = None) -> tuple[float, float]:
    if key == "zero_lift_angle_deg":  # the loader's range, θ₇₅ − α₀ kept positive
        lo, hi = ZERO_LIFT_RANGE_DEG
        return lo, min(hi, math.degrees(af.aero.pitch_75_rad) - 0.5)
    if key == "solidity":
        return v0 * 1e-1, min(v0 * 1e1, 1.0)
    if key == "lift_slope_per_rad":
        return v0 * 1e-1, v0 * 1e1
    if key == "profile_drag_coeff":
        return 0.0, max(10.0 * v0, 0.5)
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
    # with blade keys: the static k and b of rotor 1 they imply, (value, standard error)
    derived: dict[str, tuple[float, float]] = field(default_factory=dict)
    # the condition number of the scaled information matrix JᵀJ (columns to unit norm)
    condition: float = math.nan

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
    force = any(k in FORCE_KEYS or k in BLADE_THRUST_KEYS or k.startswith(("drag_", "aero_"))
                for k in keys)
    moment = any(k in ("torque_coeff", "time_constant", "profile_drag_coeff")
                 or k.startswith("inertia_") for k in keys)
    return ([0, 1, 2] if force else []) + ([3, 4, 5] if moment else [])


MIN_EXPLAINED = 0.2  # an estimate counts only where the fit explains this much variance
_KEY_AXES = {"inertia_xx": ("alpha_x",), "inertia_yy": ("alpha_y",),
             "inertia_zz": ("alpha_z",), "torque_coeff": ("alpha_z",),
             "profile_drag_coeff": ("alpha_z",),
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
    check_fit_keys(keys, airframe)
    _require_samples(flight, minimum=max(20, 3 * len(keys)))
    m = _Model.build(airframe, flight, window_s)
    theta0 = np.array([_key_value(k, m) for k in keys])
    if not np.all(np.isfinite(theta0)):
        bad = [k for k, v in zip(keys, theta0, strict=True) if not math.isfinite(v)]
        raise InputError(f"--fit {bad[0]}: the airframe gives no finite starting value")
    lo, hi = zip(*(_bounds(k, v, airframe) for k, v in zip(keys, theta0, strict=True)),
                 strict=True)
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
    cond = _condition(J)
    at_bound = [bool(np.isclose(v, a, rtol=1e-6, atol=0) or np.isclose(v, b, rtol=1e-6,
                                                                           atol=0))
                for v, a, b in zip(sol.x, lo, hi, strict=True)]
    after_stats = residual_stats(after)
    explains = [_explained(k, after_stats) >= MIN_EXPLAINED for k in keys]
    tangled = _tangled_blades(keys, corr)
    ests = [Estimate(key=k, initial=float(v0), value=float(v), std_error=float(s),
                     identifiable=bool(math.isfinite(s) and _precise(k, v, s) and not ab
                                       and ex and k not in tangled))
            for k, v0, v, s, ab, ex in zip(keys, initial, sol.x, se, at_bound, explains,
                                           strict=True)]
    notes = [f"mass fixed at {airframe.mass.mass_kg:g} kg (the airframe's): a log measures "
             "accelerations, so thrust and mass enter only as their ratio, and every force "
             "estimate scales with the mass assumed"]
    notes += [f"{e.key}: not identifiable from this log ("
              + ("the fit ran to the bound of its range" if ab else
                 f"standard error {e.std_error:.3g} against the estimate {e.value:.3g}"
                 if not _precise(e.key, e.value, e.std_error) else
                 f"its estimate is tied to {tangled[e.key][0]}'s (correlation "
                 f"{tangled[e.key][1]:+.3f})" if e.key in tangled else
                 f"the fitted model explains under {MIN_EXPLAINED:.0%} of the variance of "
                 "the axes it acts on") + ")"
              for e, ab in zip(ests, at_bound, strict=True) if not e.identifiable]
    derived = _derived_static(m, keys, sol.x, cov * infl * infl)
    if tangled:
        a, (b, rho) = next(iter(tangled.items()))
        k_val, k_se = derived.get("thrust_coeff", (math.nan, math.nan))
        b_val, b_se = derived.get("torque_coeff", (math.nan, math.nan))
        why = ("both scale the rotors' static thrust, and the log's climb and edgewise "
               "speeds do not tell them apart" if a in BLADE_THRUST_KEYS and
               b in BLADE_THRUST_KEYS else
               "the log does not tell their effects on the thrust and the yaw torque apart")
        notes.append(
            f"{a} and {b}: not separately identifiable from this log (correlation of "
            f"their estimates {rho:+.3f}, condition number of the scaled information "
            f"matrix {cond:.3g}): {why}; what it fixes is their combination, seen in "
            f"rotor 1's static thrust coefficient k = {k_val:.6g} ± {k_se:.2g} N/(rad/s)² "
            f"and torque coefficient b = {b_val:.6g} ± {b_se:.2g} N·m/(rad/s)²: fit one "
            "of them, the other held at the airframe's value")
    hover = (hover_throttle_of(P, airframe, f) if not airframe.has_propulsion else math.nan)
    return Identification(estimates=ests, before=residual_stats(before),
                          after=after_stats, prediction_before=before,
                          prediction_after=after, P=P, thrust_curve=f, hover_throttle=hover,
                          correlation=corr, se_inflation=infl, n_samples=int(use.sum()),
                          mass_kg=airframe.mass.mass_kg, notes=tuple(notes),
                          derived=derived, condition=cond)


def _precise(key: str, value: float, se: float) -> bool:
    """Whether a standard error is small enough for the estimate to count: under half
    the estimate (α₀: under ``ZERO_LIFT_MAX_SE_DEG``)."""
    if key == "zero_lift_angle_deg":
        return se < ZERO_LIFT_MAX_SE_DEG
    return se < 0.5 * abs(value)


def _condition(J: np.ndarray) -> float:
    """Condition number of JᵀJ with J's columns scaled to unit norm (1: orthogonal
    parameters; large: some combination of them is not seen)."""
    n = np.linalg.norm(J, axis=0)
    if J.size == 0 or not np.all(n > 0):
        return math.inf
    s = np.linalg.svd(J / n, compute_uv=False)
    return float((s[0] / s[-1]) ** 2) if s[-1] > 0 else math.inf


def _tangled_blades(keys: Sequence[str], corr: np.ndarray) -> dict[str, tuple[str, float]]:
    """Blade keys whose estimates correlate with another fitted key's beyond
    ``MAX_BLADE_CORRELATION``: {key: (the other key, correlation)}."""
    out: dict[str, tuple[str, float]] = {}
    for i, a in enumerate(keys):
        for j, b in enumerate(keys):
            if j <= i or not (a in BLADE_KEYS or b in BLADE_KEYS):
                continue
            rho = float(corr[i, j])
            if math.isfinite(rho) and abs(rho) >= MAX_BLADE_CORRELATION:
                out.setdefault(a, (b, rho))
                out.setdefault(b, (a, rho))
    return out


def _derived_static(m: _Model, keys: Sequence[str], theta: np.ndarray, cov: np.ndarray
                    ) -> dict[str, tuple[float, float]]:
    """With blade keys: rotor 1's static k and b at the estimates, with standard errors
    from the estimates' covariance (``cov``, inflated) by the delta method."""
    if not any(k in BLADE_KEYS for k in keys):
        return {}
    slots = (int(_rotor_slots(m.P, R_K)[0]), int(_rotor_slots(m.P, R_B)[0]))

    def static(th: np.ndarray) -> np.ndarray:
        P, _, _ = _patched(m, keys, th)
        return P[list(slots)]

    y0 = static(theta)
    G = np.zeros((2, len(keys)))
    for j in range(len(keys)):
        h = 1e-6 * max(abs(theta[j]), 1e-3)
        tp = theta.copy()
        tm = theta.copy()
        tp[j] += h
        tm[j] -= h
        G[:, j] = (static(tp) - static(tm)) / (2.0 * h)
    var = np.einsum("ij,jk,ik->i", G, cov, G)
    se = np.sqrt(np.maximum(var, 0.0))
    return {"thrust_coeff": (float(y0[0]), float(se[0])),
            "torque_coeff": (float(y0[1]), float(se[1]))}


def identified_airframe(airframe: Airframe, result: Identification, *,
                        name: str | None = None) -> Airframe:
    """``airframe`` with the identification's estimates in place (with propulsion data,
    the propeller's C_T and C_P scaled as k and b were; with blade keys, the [aero]
    values, every one written out, so the file reads back to the fitted model)."""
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
        blades: dict = {}
        fitted = {e.key: e.value for e in result.estimates if e.key in BLADE_KEYS}
        if fitted:  # k and b above moved with them (their scales k/T₀, b/Q₀ kept)
            v = _blade_values(airframe, fitted)
            blades = {"solidity": v["solidity"], "lift_slope_per_rad": v["lift_slope_per_rad"],
                      "profile_drag_coeff": v["profile_drag_coeff"],
                      "zero_lift_angle_rad": math.radians(v["zero_lift_angle_deg"])}
        changes["aero"] = dataclasses.replace(
            airframe.aero, body_drag_n_s2_m2=tuple(float(v) for v in P[ab:ab + 3]), **blades)
    return dataclasses.replace(airframe, **changes)
