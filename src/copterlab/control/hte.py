"""Hover-thrust estimation (layer 6), as PX4's hover thrust estimator (``MPC_USE_HTE``).

A one-state Kalman filter of the thrust the vehicle needs to hover, ``T_h`` (in the
controller's own thrust units: newtons of its nominal model), from the vertical
acceleration and the thrust command. With ``T_h`` the vehicle's weight as the
controller's thrust model sees it, the vertical acceleration (NED, down positive) is

    a_d = g · (1 − T_v / T_h),        T_v = the commanded thrust's vertical part,

so ``T_h`` absorbs a wrong mass, a wrong thrust coefficient, the ground effect, a
payload: every constant error between the thrust commanded and the thrust needed. The
state is a random walk; each controller sample

* predicts ``P⁻ = P + q``;
* measures ``a_d`` as the difference of two successive vertical velocities over the
  sample, against the model with the previous sample's ``T_v`` (the thrust that acted
  over the interval);
* linearizes ``H = ∂a_d/∂T_h = g·T_v/T_h²``, innovation ``y = a_d − g(1 − T_v/T_h)``,
  ``S = H²P⁻ + r``;
* rejects the sample when ``y² > γ²S`` (PX4's ``HTE_ACC_GATE``, γ = 3: a manoeuvre's or a
  gust's acceleration the model does not explain), else ``K = P⁻H/S``,
  ``T_h += K·y``, ``P = (1 − KH)P⁻``;
* keeps ``T_h`` within 0.5…1.5 of the nominal weight ``W₀`` (PX4 clamps its
  normalized hover thrust likewise).

**Sizes from the design, not by hand.** The filter's steady-state gain on a random walk
with small ``q`` is ``K·H ≈ √(q H²/r)`` per sample, an estimator time constant
``τ = T_s/(K·H)``. So ``q`` is not a free number: it is the one that gives the time
constant asked for at hover (``H = g/W₀`` there),

    q = r · (T_s/τ)² · (W₀/g)²,

with ``r = σ_a²`` the variance of the acceleration the model does not explain (gusts,
the motors' lag, vibration) and ``τ`` a decade slower than the vertical velocity loop
(docs/control.md, "Hover-thrust estimation"), so that it does not fight the loop it
feeds. The initial variance is (20 % of W₀)², a mass mismatch of ±10 % at 2σ.

**On the ground it does not run.** PX4 runs the estimator only while its land detector
says the vehicle flies; the land detector belongs to the boards issue, so here the
stand-in is the height: the filter updates only while the vehicle is more than
``air_height_m`` above where the controller first saw it. On the ground, thrust below the
weight and zero acceleration would otherwise pull the estimate down to the ground-idle
thrust.

Parameters and state live in flat float64 blocks (:data:`HP_SIZE`, :data:`HS_SIZE`) that
the controllers embed in their packed arrays, as the PID's do.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from copterlab.errors import InputError
from copterlab.jit import kernel

# parameter block
HP_ON = 0  # 1: the estimate drives the thrust model; 0: off (the nominal weight)
HP_Q = 1  # process variance per sample, N²
HP_R = 2  # acceleration variance, (m/s²)²
HP_GATE = 3  # innovation gate, σ
HP_H_AIR = 4  # m: runs only this far above the first altitude seen
HP_P0 = 5  # initial variance, N²
HP_W0 = 6  # the nominal weight (the controller's thrust model), N
HP_G = 7  # m/s²
HP_SIZE = 8

# state block
HS_T = 0  # the hover-thrust estimate, N
HS_P = 1  # its variance, N²
HS_VD = 2  # the previous sample's vertical velocity (NED), m/s
HS_TV = 3  # the previous sample's vertical thrust command, N
HS_Z0 = 4  # the first altitude seen (NED down position), m
HS_INIT = 5  # 0 until the first sample
HS_SIZE = 6

TH_MIN = 0.5  # the estimate's bounds, fractions of W₀
TH_MAX = 1.5


@dataclass(frozen=True)
class HoverThrustConfig:
    """The estimator's design: on or off, its time constant at hover (s), the
    acceleration noise it assumes (m/s², 1σ), the innovation gate (σ) and the height above
    the start below which it holds (m)."""

    enabled: bool = False
    time_constant_s: float = 2.0
    accel_noise_m_s2: float = 1.0
    gate_sigma: float = 3.0
    air_height_m: float = 0.1


_KEYS = {"enabled", "time_constant_s", "accel_noise_m_s2", "gate_sigma", "air_height_m"}


def hte_from_dict(d: dict, *, file: str) -> HoverThrustConfig:
    """The ``[hover_thrust]`` table of a gains file; a bad key raises one line."""
    if not isinstance(d, dict):
        raise InputError(f"{file}: hover_thrust: must be a table")
    bad = set(d) - _KEYS
    if bad:
        raise InputError(f"{file}: hover_thrust.{sorted(bad)[0]}: unknown key")
    en = d.get("enabled", False)
    if not isinstance(en, bool):
        raise InputError(f"{file}: hover_thrust.enabled: must be true or false")
    vals = {}
    for k in ("time_constant_s", "accel_noise_m_s2", "gate_sigma", "air_height_m"):
        v = d.get(k, getattr(HoverThrustConfig, k))
        if isinstance(v, bool) or not isinstance(v, int | float) or not 0 < v < math.inf:
            raise InputError(f"{file}: hover_thrust.{k}: must be a finite number > 0")
        vals[k] = float(v)
    return HoverThrustConfig(enabled=en, **vals)


def hte_to_toml(cfg: HoverThrustConfig) -> list[str]:
    """The ``[hover_thrust]`` table's lines (empty for the default, off)."""
    if cfg == HoverThrustConfig():
        return []
    return ["[hover_thrust]", f"enabled = {'true' if cfg.enabled else 'false'}",
            f"time_constant_s = {cfg.time_constant_s!r}",
            f"accel_noise_m_s2 = {cfg.accel_noise_m_s2!r}",
            f"gate_sigma = {cfg.gate_sigma!r}", f"air_height_m = {cfg.air_height_m!r}", ""]


def process_variance(cfg: HoverThrustConfig, weight_n: float, dt: float, g: float) -> float:
    """``q`` (N² per sample) that gives the time constant ``cfg.time_constant_s`` at hover
    (module docstring)."""
    r = cfg.accel_noise_m_s2 ** 2
    return r * (dt / cfg.time_constant_s) ** 2 * (weight_n / g) ** 2


def pack_hte(cfg: HoverThrustConfig | None, weight_n: float, dt: float, g: float
             ) -> np.ndarray:
    """The parameter block for nominal weight ``weight_n`` (N) at sample time ``dt``."""
    c = HoverThrustConfig() if cfg is None else cfg
    p = np.zeros(HP_SIZE)
    p[HP_ON] = 1.0 if c.enabled else 0.0
    p[HP_Q] = process_variance(c, weight_n, dt, g)
    p[HP_R] = c.accel_noise_m_s2 ** 2
    p[HP_GATE] = c.gate_sigma
    p[HP_H_AIR] = c.air_height_m
    p[HP_P0] = (0.2 * weight_n) ** 2
    p[HP_W0] = weight_n
    p[HP_G] = g
    return p


# ``@kernel`` functions allocate nothing, raise nothing and call only other kernels
# (copterlab/jit.py).


@kernel
def hte_update(C: np.ndarray, po: int, S: np.ndarray, so: int, v_d: float, p_d: float,
               dt: float, saturated: bool) -> float:
    """One sample of the estimator with parameters at ``C[po:]`` and state at ``S[so:]``:
    the vertical velocity ``v_d`` and down position ``p_d`` now (NED); ``saturated``: the
    previous sample's thrust was clipped at the rotors' limits, so the thrust that acted
    was not the one stored, and the sample is not used. Returns the hover thrust the
    controller should use (N): the estimate, or the nominal weight when off. The caller
    stores this sample's vertical thrust with :func:`hte_set_thrust`."""
    w0 = C[po + HP_W0]
    if C[po + HP_ON] == 0.0:
        return w0
    if S[so + HS_INIT] == 0.0:
        S[so + HS_T] = w0
        S[so + HS_P] = C[po + HP_P0]
        S[so + HS_VD] = v_d
        S[so + HS_TV] = 0.0
        S[so + HS_Z0] = p_d
        S[so + HS_INIT] = 1.0
        return w0
    th = S[so + HS_T]
    tv = S[so + HS_TV]
    a = (v_d - S[so + HS_VD]) / dt
    S[so + HS_VD] = v_d
    if p_d < S[so + HS_Z0] - C[po + HP_H_AIR] and tv > 0.0 and not saturated:
        g = C[po + HP_G]
        pm = S[so + HS_P] + C[po + HP_Q]
        h = g * tv / (th * th)
        y = a - g * (1.0 - tv / th)
        s = h * h * pm + C[po + HP_R]
        gate = C[po + HP_GATE]
        if y * y <= gate * gate * s:
            k = pm * h / s
            th += k * y
            pm = (1.0 - k * h) * pm
            th = min(max(th, TH_MIN * w0), TH_MAX * w0)
            S[so + HS_T] = th
        S[so + HS_P] = pm
    return th


@kernel
def hte_set_thrust(S: np.ndarray, so: int, t_v: float) -> None:
    """Store this sample's vertical thrust command (N), which the next sample's
    measurement is modelled with."""
    S[so + HS_TV] = t_v
