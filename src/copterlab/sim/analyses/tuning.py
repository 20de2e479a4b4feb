"""Ziegler–Nichols tuning on the nonlinear closed loop, inside out (layer 8).

Each loop's ultimate gain is searched for on the compiled closed loop (doubling,
then bisection, on the growth of its oscillation); the tuning rules themselves are
:mod:`copterlab.control.tuning`'s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from copterlab.airframe.model import IDX_QUAT, Airframe
from copterlab.control.cascade import REF_PITCH, REF_POS, REF_ROLL
from copterlab.control.tuning import zn_gains
from copterlab.errors import InputError
from copterlab.integrate import DEFAULT_DT
from copterlab.missions.reference import hold_reference
from copterlab.sim.analyses.analysis import (
    START_ALTITUDE_M,
    at_hover,
    check_axis,
    output_of,
    step_reference,
)
from copterlab.sim.loop.closed_loop import simulate_closed_loop
from copterlab.trim import hover_trim


@dataclass(frozen=True)
class _Loop:
    name: str
    mode: str
    signal: str  # state name measured
    perturb: str  # state perturbed at t = 0
    amount: float


def _oscillation(y: np.ndarray, t: np.ndarray) -> tuple[float, float, float]:
    """(envelope growth ratio last third / first third, mean period of the oscillation,
    the last third's amplitude)."""
    n = y.size // 3
    yc = y - np.mean(y[n:])
    first = np.max(np.abs(yc[:n])) + 1e-300
    last = np.max(np.abs(yc[2 * n :]))
    s = np.signbit(yc[n:])
    cross = np.flatnonzero(s[1:] != s[:-1])
    period = float(2 * np.mean(np.diff(t[n:][cross]))) if cross.size > 2 else math.nan
    return last / first, period, last


def _loop_run(airframe: Airframe, gains, loop: _Loop, trim, dt: float, duration: float):
    from copterlab.control.registry import build_controller

    ref, _, _, _ = step_reference("altitude", 1e-12, trim)
    ref[REF_POS + 2] = -START_ALTITUDE_M
    ref[REF_ROLL] = trim.roll_rad
    ref[REF_PITCH] = trim.pitch_rad
    ctrl = at_hover(airframe, build_controller(airframe, "pid", dt=dt, mode=loop.mode,
                                               gains=gains), trim, loop.mode)
    x0 = trim.state(altitude_m=START_ALTITUDE_M)
    names = airframe.state_names
    if loop.perturb == "roll":
        from copterlab.frames import euler_to_quat, quat_mul

        x0[IDX_QUAT : IDX_QUAT + 4] = quat_mul(x0[IDX_QUAT : IDX_QUAT + 4],
                                             euler_to_quat(loop.amount, 0.0, 0.0))
    elif loop.perturb == "pitch":
        from copterlab.frames import euler_to_quat, quat_mul

        x0[IDX_QUAT : IDX_QUAT + 4] = quat_mul(x0[IDX_QUAT : IDX_QUAT + 4],
                                             euler_to_quat(0.0, loop.amount, 0.0))
    else:
        x0[names.index(loop.perturb)] += loop.amount
    res = simulate_closed_loop(airframe, hold_reference(ref), duration, controller=ctrl, dt=dt,
                               x0=x0, u0=trim.inputs)
    if loop.signal in ("roll", "pitch"):
        y = np.array([output_of(loop.signal, x) for x in res.states])
    else:
        y = res.states[:, names.index(loop.signal)]
    return res.time_s, y, res.status


def ultimate_gain(airframe: Airframe, gains_for_k, loop: _Loop, trim, *, dt: float,
                  duration: float = 1.5, k_start: float = 0.5, rel_tol: float = 0.01
                  ) -> tuple[float, float]:
    """Smallest gain at which the loop stops decaying (growth ratio ≥ 1), by doubling
    then bisection on the nonlinear closed loop; and the period of its oscillation."""

    def unstable(k: float) -> tuple[bool, float]:
        t, y, status = _loop_run(airframe, gains_for_k(k), loop, trim, dt, duration)
        if status != "ok" or not np.all(np.isfinite(y)):
            return True, math.nan
        ratio, period, last = _oscillation(y, t)
        # growing, or sustained far above the kick: a gain so high that the actuators
        # saturate from the start makes a bounded oscillation that the rotors' rate
        # damping (aerodynamics on) can shrink slightly — still the unstable side
        return ratio >= 1.0 or last > 5.0 * abs(loop.amount), period

    lo, hi = 0.0, k_start
    period = math.nan
    for _ in range(24):
        bad, p = unstable(hi)
        if bad:
            period = p
            break
        lo, hi = hi, hi * 2.0
    else:
        raise InputError(f"{loop.name}: no ultimate gain found up to {hi:g}: the loop does not "
                         "oscillate under P control (Ziegler–Nichols does not apply)")
    while hi - lo > rel_tol * hi:
        mid = 0.5 * (lo + hi)
        bad, p = unstable(mid)
        if bad:
            hi = mid
            if math.isfinite(p):
                period = p
        else:
            lo = mid
    if not math.isfinite(period):
        _, p = unstable(hi * 1.02)
        period = p
    return hi, period


def tune_zn(airframe: Airframe, axis: str, *, dt: float = DEFAULT_DT, gains=None) -> dict:
    """Ziegler–Nichols tuning of ``axis``'s loops, inside out.

    roll/pitch/yaw: the body-rate loop first (P only, attitude loop open),
    where motor lag, servo lag and the sample delay give a finite ultimate
    gain; then the attitude loop (P) around the rate loop tuned with the PID
    rule. altitude/north/east: the velocity loop (P only, position loop open)
    then the position loop around the velocity loop tuned with the PI rule.
    Each loop reports Ku, Tu and the P/PI/PID gains.
    """
    from dataclasses import replace

    from copterlab.control.config import load_gains
    from copterlab.control.pid import PIDGains

    check_axis(axis)
    g0 = load_gains(airframe) if gains is None else gains
    trim = hover_trim(airframe, altitude_m=START_ALTITUDE_M)  # in ground effect, as flown
    loops = []
    if axis in ("roll", "pitch", "yaw"):
        a = ("roll", "pitch", "yaw").index(axis)
        rate_state = ("p_rad_s", "q_rad_s", "r_rad_s")[a]
        att_kp_open = list(g0.att_kp)
        att_kp_open[a] = 0.0
        # the attitude loop under P control: its integrator off while tuning (ZN's rules
        # are for the P loop's ultimate gain)
        att_ki_open = list(g0.att_ki)
        att_ki_open[a] = 0.0
        g0 = replace(g0, att_ki=tuple(att_ki_open))
        lim = g0.rate[a].out_max

        def rate_gains(k: float):
            rate = list(g0.rate)
            rate[a] = PIDGains(kp=k)  # unlimited: saturation would hide the instability
            return replace(g0, rate=tuple(rate), att_kp=tuple(att_kp_open))

        mode = "attitude"
        ku, tu = ultimate_gain(airframe, rate_gains,
                               _Loop(f"{axis} rate", mode, rate_state, rate_state, 0.02),
                               trim, dt=dt)
        zr = zn_gains(ku, tu)
        loops.append({"loop": f"{axis}_rate", "ultimate_gain": ku, "ultimate_period_s": tu,
                      "gains": zr})
        pid = zr["PID"]
        rate_t = list(g0.rate)
        rate_t[a] = PIDGains(kp=pid["kp"], ki=pid["ki"], kd=pid["kd"],
                             derivative_filter_s=g0.rate[a].derivative_filter_s,
                             out_min=-lim, out_max=lim)

        def att_gains(k: float):
            kp = list(g0.att_kp)
            kp[a] = k
            return replace(g0, rate=tuple(rate_t), att_kp=tuple(kp))

        if axis == "yaw":
            sig = _Loop("yaw attitude", "attitude", "r_rad_s", "r_rad_s", 0.3)
        else:
            sig = _Loop(f"{axis} attitude", "attitude", axis, axis, 0.05)
        ku2, tu2 = ultimate_gain(airframe, att_gains, sig, trim, dt=dt)
        loops.append({"loop": f"{axis}_attitude", "ultimate_gain": ku2, "ultimate_period_s": tu2,
                      "gains": zn_gains(ku2, tu2)})
    else:
        k_ax = {"north": 0, "east": 1, "altitude": 2}[axis]
        vstate = ("vel_n_m_s", "vel_e_m_s", "vel_d_m_s")[k_ax]
        pstate = ("pos_n_m", "pos_e_m", "pos_d_m")[k_ax]
        pos_open = list(g0.pos_kp)
        pos_open[k_ax] = 0.0
        vlim = g0.vel[k_ax].out_max

        def vel_gains(k: float):
            vel = list(g0.vel)
            vel[k_ax] = PIDGains(kp=k)
            return replace(g0, vel=tuple(vel), pos_kp=tuple(pos_open))

        ku, tu = ultimate_gain(airframe, vel_gains,
                               _Loop(f"{axis} velocity", "position", vstate, vstate, 0.3),
                               trim, dt=dt)
        zv = zn_gains(ku, tu)
        loops.append({"loop": f"{axis}_velocity", "ultimate_gain": ku, "ultimate_period_s": tu,
                      "gains": zv})
        pi = zv["PI"]
        vel_t = list(g0.vel)
        vel_t[k_ax] = PIDGains(kp=pi["kp"], ki=pi["ki"], out_min=-vlim, out_max=vlim)

        def pos_gains(k: float):
            kp = list(g0.pos_kp)
            kp[k_ax] = k
            return replace(g0, vel=tuple(vel_t), pos_kp=tuple(kp))

        ku2, tu2 = ultimate_gain(airframe, pos_gains,
                                 _Loop(f"{axis} position", "position", pstate, pstate, 0.1),
                                 trim, dt=dt)
        loops.append({"loop": f"{axis}_position", "ultimate_gain": ku2,
                      "ultimate_period_s": tu2, "gains": zn_gains(ku2, tu2)})
    return {"airframe": airframe.name, "axis": axis, "method": "zn", "loops": loops}
