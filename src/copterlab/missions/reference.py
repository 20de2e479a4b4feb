"""Reference generators evaluated inside the compiled closed loop (layer 7).

A reference is a packed float64 array ``Rp = [kind, ...]`` read by
:func:`reference_at`, which writes the reference vector (the layout of
``copterlab.control.cascade.REF_*``: position NED, velocity and acceleration
feed-forward NED, yaw, yaw-rate feed-forward, roll, pitch) at time ``t``.

``REFK_HOLD``: ``[REFK_HOLD, ref(REF_SIZE)]`` holds a constant reference
vector, which is what step responses use.

``REFK_SEGMENTS``: ``[REFK_SEGMENTS, n_segments, block_1, …, block_n]`` with
fixed-size blocks of ``SB_SIZE`` slots, one per mission segment, in time order
(``copterlab.missions.compiled.compile_mission`` builds them). Every block
starts with::

    SB_TYPE   SEG_HOLD, SEG_LINE, SEG_YAW, SEG_CIRCLE or SEG_DESCENT
    SB_T0     start time (s)
    SB_T1     end time (s; may be +inf for a hold)
    SB_P0     3: NED position at the start (m)
    SB_YAW0   yaw at the start (rad, unwrapped: a 370° turn ends at 370°)

then the type's parameters from ``SB_X``:

* ``SEG_HOLD``: none — hold ``SB_P0`` and ``SB_YAW0``.
* ``SEG_LINE``: ``LN_P1`` (3) end point; minimum-jerk (quintic
  10τ³ − 15τ⁴ + 6τ⁵) motion along the straight line, velocity and
  acceleration feed-forward from its analytic derivatives (zero at both ends).
* ``SEG_YAW``: ``YW_YAW1`` end yaw; minimum-jerk yaw with yaw-rate feed-forward.
* ``SEG_CIRCLE``: ``CI_CN``, ``CI_CE`` centre (m), ``CI_R`` radius, ``CI_DIR``
  +1 clockwise / −1 counter-clockwise seen from above, ``CI_THETA0`` angle of
  the start point about the centre (from north towards east), ``CI_V`` speed,
  ``CI_RAMP`` ramp time (s). The speed rises 0 → v with a minimum-jerk profile
  over the ramp, stays at v, and falls back to 0 over the last ramp; the
  acceleration feed-forward holds the tangential and centripetal parts; the
  altitude and yaw are held.
* ``SEG_DESCENT``: ``DS_D_SWITCH`` pos_d where the final approach starts,
  ``DS_D_END`` pos_d where it ends, ``DS_V_FINAL`` final approach speed (m/s,
  down), ``DS_T_SWITCH`` time of the switch. From ``SB_T0`` to ``DS_T_SWITCH``
  a quintic from rest that arrives at ``DS_D_SWITCH`` moving down at
  ``DS_V_FINAL`` with zero acceleration (C² into the final approach), then
  constant speed until ``SB_T1`` (at ``DS_D_END``), then hold there.
  Horizontal position and yaw are held.

Before the first block's start the first block's start point is held; after
the last block's end its end point is held with zero feed-forward.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from copterlab.control.cascade import (
    REF_ACC,
    REF_PITCH,
    REF_POS,
    REF_ROLL,
    REF_SIZE,
    REF_VEL,
    REF_YAW,
    REF_YAW_RATE,
)
from copterlab.jit import kernel

REFK_HOLD = 0
REFK_SEGMENTS = 1
RP_KIND = 0
RP_VALUES = 1  # REF_SIZE values for REFK_HOLD
RP_N_SEGMENTS = 1  # REFK_SEGMENTS: number of blocks
RP_BLOCKS = 2  # REFK_SEGMENTS: first block

# segment types
SEG_HOLD = 0
SEG_LINE = 1
SEG_YAW = 2
SEG_CIRCLE = 3
SEG_DESCENT = 4

# block layout (offsets inside a block)
SB_TYPE = 0
SB_T0 = 1
SB_T1 = 2
SB_P0 = 3  # 3
SB_YAW0 = 6
SB_X = 7  # type-specific parameters from here
LN_P1 = SB_X  # 3
YW_YAW1 = SB_X
CI_CN = SB_X
CI_CE = SB_X + 1
CI_R = SB_X + 2
CI_DIR = SB_X + 3
CI_THETA0 = SB_X + 4
CI_V = SB_X + 5
CI_RAMP = SB_X + 6
DS_D_SWITCH = SB_X
DS_D_END = SB_X + 1
DS_V_FINAL = SB_X + 2
DS_T_SWITCH = SB_X + 3
SB_SIZE = SB_X + 7


def hold_reference(ref: np.ndarray) -> np.ndarray:
    """Packed reference that holds the vector ``ref`` (length REF_SIZE) for all time."""
    ref = np.asarray(ref, dtype=float)
    if ref.shape != (REF_SIZE,):
        raise ValueError(f"reference vector must have {REF_SIZE} entries")
    return np.concatenate([[REFK_HOLD], ref])


def block_base(i: int) -> int:
    """Index in ``Rp`` of block ``i`` (0-based) of a REFK_SEGMENTS reference."""
    return RP_BLOCKS + i * SB_SIZE


# ---------------------------------------------------------------------------
# minimum-jerk profiles on the unit interval
@kernel
def min_jerk(tau: float) -> tuple[float, float, float]:
    """s, ds/dτ, d²s/dτ² of s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ (τ clamped to [0, 1])."""
    if tau <= 0.0:
        return 0.0, 0.0, 0.0
    if tau >= 1.0:
        return 1.0, 0.0, 0.0
    t2 = tau * tau
    t3 = t2 * tau
    s = t3 * (10.0 + tau * (-15.0 + 6.0 * tau))
    ds = t2 * (30.0 + tau * (-60.0 + 30.0 * tau))
    dds = tau * (60.0 + tau * (-180.0 + 120.0 * tau))
    return s, ds, dds


@kernel
def _end_velocity_basis(tau: float) -> tuple[float, float, float]:
    """h, h', h'' of h(τ) = −4τ³ + 7τ⁴ − 3τ⁵: the quintic with h = h' = h'' = 0 at 0,
    h = h'' = 0 and h' = 1 at 1 (adds an end velocity to a minimum-jerk move)."""
    t2 = tau * tau
    t3 = t2 * tau
    h = t3 * (-4.0 + tau * (7.0 - 3.0 * tau))
    dh = t2 * (-12.0 + tau * (28.0 - 15.0 * tau))
    ddh = tau * (-24.0 + tau * (84.0 - 60.0 * tau))
    return h, dh, ddh


@kernel
def _ramp_arc(tau: float) -> tuple[float, float, float]:
    """∫₀^τ s, s, s' for the minimum-jerk speed ramp (τ in [0, 1])."""
    s, ds, _ = min_jerk(tau)
    t4 = tau * tau * tau * tau
    integ = t4 * (2.5 + tau * (-3.0 + tau))
    return integ, s, ds


# ---------------------------------------------------------------------------
@kernel
def _zero(ref: np.ndarray) -> None:
    for k in range(REF_SIZE):
        ref[k] = 0.0


@kernel
def _hold_start(Rp: np.ndarray, b: int, ref: np.ndarray) -> None:
    _zero(ref)
    for k in range(3):
        ref[REF_POS + k] = Rp[b + SB_P0 + k]
    ref[REF_YAW] = Rp[b + SB_YAW0]


@kernel(python=True)
def segment_eval(t: float, Rp: np.ndarray, b: int, ref: np.ndarray) -> None:
    """Write the reference of the block starting at ``Rp[b]`` at time ``t`` (clamped
    to the block's interval; after its end the end point, with zero feed-forward)."""
    kind = int(Rp[b + SB_TYPE])
    t0 = Rp[b + SB_T0]
    t1 = Rp[b + SB_T1]
    _hold_start(Rp, b, ref)
    if kind == SEG_HOLD:
        return
    if t < t0:
        t = t0
    after = t > t1
    if after:
        t = t1
    T = t1 - t0
    if kind == SEG_LINE:
        s, ds, dds = min_jerk((t - t0) / T)
        for k in range(3):
            d = Rp[b + LN_P1 + k] - Rp[b + SB_P0 + k]
            ref[REF_POS + k] = Rp[b + SB_P0 + k] + d * s
            ref[REF_VEL + k] = d * ds / T
            ref[REF_ACC + k] = d * dds / (T * T)
    elif kind == SEG_YAW:
        s, ds, _ = min_jerk((t - t0) / T)
        d = Rp[b + YW_YAW1] - Rp[b + SB_YAW0]
        ref[REF_YAW] = Rp[b + SB_YAW0] + d * s
        ref[REF_YAW_RATE] = d * ds / T
    elif kind == SEG_CIRCLE:
        r = Rp[b + CI_R]
        v = Rp[b + CI_V]
        tr = Rp[b + CI_RAMP]
        tc = T - 2.0 * tr  # time at full speed
        u = t - t0
        if u < tr:
            integ, s, ds = _ramp_arc(u / tr)
            arc = v * tr * integ
            spd = v * s
            acc_t = v * ds / tr
        elif u < tr + tc:
            arc = v * (0.5 * tr + (u - tr))
            spd = v
            acc_t = 0.0
        else:
            tau = min((u - tr - tc) / tr, 1.0)
            integ, s, ds = _ramp_arc(tau)
            arc = v * (0.5 * tr + tc + tr * (tau - integ))
            spd = v * (1.0 - s)
            acc_t = -v * ds / tr
        dirn = Rp[b + CI_DIR]
        th = Rp[b + CI_THETA0] + dirn * arc / r
        c = math.cos(th)
        sn = math.sin(th)
        ref[REF_POS] = Rp[b + CI_CN] + r * c
        ref[REF_POS + 1] = Rp[b + CI_CE] + r * sn
        ref[REF_VEL] = -dirn * spd * sn
        ref[REF_VEL + 1] = dirn * spd * c
        cen = spd * spd / r
        ref[REF_ACC] = -dirn * acc_t * sn - cen * c
        ref[REF_ACC + 1] = dirn * acc_t * c - cen * sn
    elif kind == SEG_DESCENT:
        d0 = Rp[b + SB_P0 + 2]
        dsw = Rp[b + DS_D_SWITCH]
        vf = Rp[b + DS_V_FINAL]
        tsw = Rp[b + DS_T_SWITCH]
        if t < tsw:
            T1 = tsw - t0
            s, ds, dds = min_jerk((t - t0) / T1)
            h, dh, ddh = _end_velocity_basis((t - t0) / T1)
            dd = dsw - d0
            ref[REF_POS + 2] = d0 + dd * s + vf * T1 * h
            ref[REF_VEL + 2] = (dd * ds + vf * T1 * dh) / T1
            ref[REF_ACC + 2] = (dd * dds + vf * T1 * ddh) / (T1 * T1)
        else:
            ref[REF_POS + 2] = dsw + vf * (t - tsw)
            ref[REF_VEL + 2] = vf
    if after:
        for k in range(3):
            ref[REF_VEL + k] = 0.0
            ref[REF_ACC + k] = 0.0
        ref[REF_YAW_RATE] = 0.0
    ref[REF_ROLL] = 0.0
    ref[REF_PITCH] = 0.0


@kernel(python=True)
def reference_at(t: float, Rp: np.ndarray, ref: np.ndarray) -> None:
    """Write the reference vector at time ``t`` into ``ref``."""
    kind = int(Rp[RP_KIND])
    if kind == REFK_HOLD:
        for k in range(REF_SIZE):
            ref[k] = Rp[RP_VALUES + k]
    elif kind == REFK_SEGMENTS:
        n = int(Rp[RP_N_SEGMENTS])
        # the active block: the last one that has started (blocks are in time order)
        b = RP_BLOCKS
        for i in range(1, n):
            bi = RP_BLOCKS + i * SB_SIZE
            if Rp[bi + SB_T0] <= t:
                b = bi
            else:
                break
        segment_eval(t, Rp, b, ref)
    else:  # never packed by this module; a kernel raises nothing (copterlab/jit.py)
        for k in range(REF_SIZE):
            ref[k] = np.nan


@njit(cache=True)
def reference_series(time_s: np.ndarray, Rp: np.ndarray) -> np.ndarray:
    """The reference at each time of ``time_s``: (n, REF_SIZE) (for plots and tests)."""
    out = np.empty((time_s.shape[0], REF_SIZE))
    ref = np.zeros(REF_SIZE)
    for i in range(time_s.shape[0]):
        reference_at(time_s[i], Rp, ref)
        for k in range(REF_SIZE):
            out[i, k] = ref[k]
    return out


@kernel
def landing_reference(tau: float, alt0: float, ground_alt: float, v_fast: float,
                      h_slow: float, v_final: float, ref: np.ndarray) -> None:
    """Vertical landing profile ``tau`` seconds after it began at altitude ``alt0``.

    Descends at ``v_fast`` (m/s) until ``h_slow`` above the resting altitude
    ``ground_alt`` (altitude of the CoM on its gear), then at ``v_final`` down
    to and through the ground (the contact stops it). Writes the vertical
    position and velocity feed-forward of ``ref`` (NED: down is positive).
    """
    h_switch = ground_alt + h_slow
    if alt0 > h_switch:
        t_fast = (alt0 - h_switch) / v_fast
        if tau < t_fast:
            alt = alt0 - v_fast * tau
            vd = v_fast
        else:
            alt = h_switch - v_final * (tau - t_fast)
            vd = v_final
    else:
        alt = alt0 - v_final * tau
        vd = v_final
    ref[REF_POS + 2] = -alt
    ref[REF_VEL + 2] = vd
