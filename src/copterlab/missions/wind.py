"""Wind: constant, 1-cosine gust and Dryden turbulence, compiled (layer 7).

The simulator calls :func:`wind_step` once per physics step; the wind enters
the dynamics through the air-relative velocity of the body drag.

Dryden turbulence (MIL-F-8785C, low altitude) in the wind axes, taken here as
world north/east/down (a hovering vehicle has no mean wind direction):

* scale lengths ``L_w = h``, ``L_u = L_v = h / (0.177 + 0.000823 h)^1.2``
  (h in feet, at least 10 ft), intensities σ_u = σ_v = σ_horizontal,
  σ_w = σ_vertical (light: 0.5 and 0.25 m/s);
* ``H_u(s) = σ_u √(2τ_u/π) / (1 + τ_u s)``,
  ``H_v(s) = σ_v √(τ_v/π) (1 + √3 τ_v s) / (1 + τ_v s)²`` (and w alike),
  with ``τ = L / max(V, 1 m/s)``, V the vehicle's speed through the mean air mass
  (base, constant and gust wind; Taylor's frozen turbulence), not the turbulent wind
  itself: fed back through τ, the turbulence's own velocity shortens its time
  constants, the white noise's gain ∝ 1/τ² grows, and the filters run away (moderate
  turbulence reached 1e157 m/s in 16.5 s that way); the 1 m/s floor keeps hover
  well-posed;
* driven by white noise of intensity π (these forms then have variance σ²),
  integrated by Euler–Maruyama at the physics step (τ ≥ 1 s ≫ dt).

Noise comes from the counter-based generator of :mod:`copterlab.noise` (splitmix64 of
seed, step and channel, Box–Muller), so a run is reproducible whatever the chunking and a
step's noise does not depend on how many steps were drawn before.
"""

from __future__ import annotations

import math

import numpy as np

from copterlab.jit import kernel
from copterlab.noise import counter_normal

# packed wind parameters
W_CONST = 0  # 3, NED m/s
W_GUST_AMP = 3  # 3, NED m/s (peak of the 1-cosine gust)
W_GUST_START = 6
W_GUST_DUR = 7
W_SIGMA_H = 8  # turbulence intensity, horizontal, m/s (0: off)
W_SIGMA_V = 9  # vertical
W_SEED = 10
W_SIZE = 11
# wind state: Dryden filter states u (1), v (2), w (2), then the wind vector of the last
# step (3), the buffer the plant stage reads it from
WS_U = 0
WS_V = 1
WS_W = 3
WS_LAST = 5
WS_SIZE = 8

FT = 0.3048
SQRT3 = math.sqrt(3.0)


def pack_wind(spec=None) -> np.ndarray:
    """Packed wind parameters of a ``WindSpec`` (None: calm air)."""
    W = np.zeros(W_SIZE)
    if spec is None:
        return W
    W[W_CONST : W_CONST + 3] = spec.constant_ned_m_s
    W[W_GUST_AMP : W_GUST_AMP + 3] = spec.gust_amplitude_ned_m_s
    W[W_GUST_START] = spec.gust_start_s
    W[W_GUST_DUR] = spec.gust_duration_s
    if spec.turbulence != "none":
        W[W_SIGMA_H] = spec.sigma_horizontal_m_s
        W[W_SIGMA_V] = spec.sigma_vertical_m_s
    W[W_SEED] = float(spec.seed)
    return W


def wind_is_steady(W: np.ndarray) -> bool:
    """Whether :func:`wind_step` gives only the constant wind for the packed wind ``W``
    (one vehicle's, or a ``[slot, vehicle]`` array: for every vehicle): no gust (its
    duration not > 0) and no turbulence (both intensities ≤ 0) — the tests
    ``wind_step`` makes. The closed loop then leaves ``wind_step`` out of its compiled
    code (:func:`copterlab.sim.loop.stages.plant_stage`'s ``gusts``)."""
    W = np.asarray(W, dtype=float)
    return bool(np.all(~(W[W_GUST_DUR] > 0.0)) and np.all(W[W_SIGMA_H] <= 0.0)
                and np.all(W[W_SIGMA_V] <= 0.0))


@kernel
def dryden_scales(altitude_m: float) -> tuple[float, float]:
    """(L_horizontal, L_vertical) in m at ``altitude_m`` (MIL-F-8785C low altitude)."""
    h_ft = max(altitude_m / FT, 10.0)
    lh = h_ft / (0.177 + 0.000823 * h_ft) ** 1.2
    return lh * FT, h_ft * FT


# ``@kernel`` functions allocate nothing, raise nothing and call only other kernels
# (copterlab/jit.py).


@kernel
def wind_step(t: float, dt: float, step: int, W: np.ndarray, ws: np.ndarray,
              vn: float, ve: float, vd: float, altitude_m: float, out: np.ndarray) -> None:
    """Wind (NED, m/s) at time ``t`` into ``out``; advances the turbulence state ``ws``
    by one step of ``dt``. (vn, ve, vd) is the vehicle's velocity relative to any wind
    outside ``W`` (NED, m/s): the turbulence's time constants follow the speed through
    the mean air mass."""
    for k in range(3):
        out[k] = W[W_CONST + k]
    dur = W[W_GUST_DUR]
    if dur > 0.0 and W[W_GUST_START] <= t <= W[W_GUST_START] + dur:
        shape = 0.5 * (1.0 - math.cos(2.0 * math.pi * (t - W[W_GUST_START]) / dur))
        for k in range(3):
            out[k] += W[W_GUST_AMP + k] * shape
    sh = W[W_SIGMA_H]
    sv = W[W_SIGMA_V]
    if sh <= 0.0 and sv <= 0.0:
        return
    v = max(math.sqrt((vn - out[0]) ** 2 + (ve - out[1]) ** 2 + (vd - out[2]) ** 2), 1.0)
    lh, lv = dryden_scales(altitude_m)
    seed = int(W[W_SEED])
    # u (north): first order
    tau = lh / v
    ku = sh * math.sqrt(2.0 * tau / math.pi)
    wn = math.sqrt(math.pi / dt) * counter_normal(seed, step, 0)
    out[0] += ws[WS_U]
    ws[WS_U] += dt * (-ws[WS_U] + ku * wn) / tau
    # v (east) and w (down): second order, (1 + √3 τ s)/(1 + τ s)²
    for c in range(2):
        o = WS_V if c == 0 else WS_W
        sig = sh if c == 0 else sv
        tau = lh / v if c == 0 else lv / v
        kk = sig * math.sqrt(tau / math.pi)
        x1 = ws[o]
        x2 = ws[o + 1]
        out[1 + c] += kk * (x1 + SQRT3 * tau * x2)
        wn = math.sqrt(math.pi / dt) * counter_normal(seed, step, 1 + c)
        ws[o] = x1 + dt * x2
        ws[o + 1] = x2 + dt * (-x1 - 2.0 * tau * x2 + wn) / (tau * tau)
