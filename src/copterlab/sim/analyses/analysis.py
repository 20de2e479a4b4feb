"""The hover operating point of the closed-loop analyses (layer 8), and the
closed-loop linearization they share.

Step responses (:mod:`copterlab.sim.analyses.step`), loop margins
(:mod:`copterlab.sim.analyses.margins`) and Ziegler–Nichols tuning
(:mod:`copterlab.sim.analyses.tuning`) start here.

A step starts from the hover trim at 1 m, the cascade's integrators preloaded
to their trim values (:func:`at_hover`), and moves one setpoint at t = 0:
altitude, north and east in metres; roll, pitch (attitude mode, altitude
held) and yaw in radians (the CLI takes degrees). The linear prediction is
python-control's step response of the *discrete closed-loop linearization*:
the Jacobian, by central differences, of one controller period of the same
compiled loop (plant RK4 steps + controller sample) with respect to the
plant state, the controller state and the reference.
"""

from __future__ import annotations

import math

import numpy as np

from copterlab.airframe.model import IDX_POS, IDX_QUAT, Airframe, idx_energy
from copterlab.control.cascade import REF_PITCH, REF_POS, REF_ROLL, REF_SIZE, REF_YAW
from copterlab.control.registry import Controller
from copterlab.dynamics import pack_params
from copterlab.errors import InputError
from copterlab.frames import quat_to_euler
from copterlab.integrate import DEFAULT_DT
from copterlab.missions.reference import hold_reference
from copterlab.sim.loop.closed_loop import closed_loop_run, loop_setup, new_bundle
from copterlab.trim import START_ALTITUDE_M  # the analyses start here

STEP_AXES = ("altitude", "roll", "pitch", "yaw", "north", "east")
DEFAULT_SIZE = {"altitude": 1.0, "north": 1.0, "east": 1.0, "roll": math.radians(10.0),
                "pitch": math.radians(10.0), "yaw": math.radians(90.0)}
LINEAR_AXES = ("altitude", "north", "east")  # stepped in m; the others in rad


def output_of(axis: str, x: np.ndarray) -> float:
    """The stepped quantity of ``axis`` from a state (m or rad)."""
    if axis == "altitude":
        return -x[IDX_POS + 2]
    if axis == "north":
        return x[IDX_POS]
    if axis == "east":
        return x[IDX_POS + 1]
    e = quat_to_euler(x[IDX_QUAT : IDX_QUAT + 4])
    return float(e[{"roll": 0, "pitch": 1, "yaw": 2}[axis]])


def check_axis(axis: str) -> None:
    """An unknown axis is bad input (AXIS names the command-line argument)."""
    if axis not in STEP_AXES:
        raise InputError(f"AXIS: unknown axis {axis!r} (one of {', '.join(STEP_AXES)})")


def step_reference(axis: str, size: float, trim) -> tuple[np.ndarray, str, float, float]:
    """(reference vector, controller mode, start value, target value) of a step."""
    check_axis(axis)
    ref = np.zeros(REF_SIZE)
    ref[REF_POS + 2] = -START_ALTITUDE_M
    mode = "position"
    x0 = trim.state(altitude_m=START_ALTITUDE_M)
    start = output_of(axis, x0)
    if axis == "altitude":
        ref[REF_POS + 2] -= size
    elif axis == "north":
        ref[REF_POS] = size
    elif axis == "east":
        ref[REF_POS + 1] = size
    elif axis == "yaw":
        ref[REF_YAW] = size
    else:
        mode = "attitude"
        ref[REF_ROLL] = trim.roll_rad
        ref[REF_PITCH] = trim.pitch_rad
        ref[REF_ROLL if axis == "roll" else REF_PITCH] += size
    return ref, mode, start, start + size


def ref_index(axis: str) -> int:
    """The reference slot a step of ``axis`` moves."""
    return {"altitude": REF_POS + 2, "north": REF_POS, "east": REF_POS + 1, "yaw": REF_YAW,
            "roll": REF_ROLL, "pitch": REF_PITCH}[axis]


def _run_chunk(x0: np.ndarray, u0: np.ndarray, P: np.ndarray, C: np.ndarray, cs: np.ndarray,
               ref: np.ndarray, dt: float, n_steps: int, ctrl_every: int) -> np.ndarray:
    """Closed loop in calm air for ``n_steps`` from (x0, u0) holding ``ref``; updates ``cs``
    in place and returns the final plant state and held input."""
    ctrl = Controller("?", C, cs, ctrl_every, 0, 1.0 / (ctrl_every * dt))
    setup = loop_setup(x0=x0, u0=u0, P=P, ctrl=ctrl, Rp=hold_reference(ref), dt=dt)
    bundle = new_bundle(setup)
    closed_loop_run(setup, bundle, 0, n_steps, n_steps)
    cs[:] = bundle.part("controller_state")
    return bundle.part("x").copy(), bundle.part("u").copy()


def _period_jacobian(airframe: Airframe, ctrl: Controller, ref: np.ndarray, x0: np.ndarray,
                     u0: np.ndarray, perturb, *, dt: float, settle_s: float = 0.05):
    """Jacobians of one controller period of the compiled closed loop at hover.

    ``perturb(C, r, v)`` returns the controller parameters and reference with
    the scalar input ``v`` applied. Returns (Φ, Γ, z0, keep, z1) with
    z = [plant state, controller state, held input]: Φ = ∂z⁺/∂z, Γ = ∂z⁺/∂v,
    ``keep`` the dynamic entries of z (controller flags excluded). The held
    input (the previous sample's command) is a state only with electric
    propulsion: the controller reads the loaded bus voltage, which depends on
    the throttles still applied when it samples; without propulsion nothing
    reads it before it is overwritten, and z has no such part. The controller
    first settles at hover for ``settle_s`` so its initialisation flags are set.
    """
    if ctrl.delay_samples:
        raise InputError("closed-loop linearization needs delay_samples = 0")
    P = pack_params(airframe)
    n = ctrl.ctrl_every
    base_ref = np.asarray(ref, dtype=float)
    n_settle = int(round(settle_s / dt / n)) * n
    nu_held = u0.size if airframe.has_propulsion else 0
    ncs = ctrl.state0.size
    cs0 = ctrl.state0.copy()
    x_set, u_set = _run_chunk(x0, u0, P, ctrl.params, cs0, base_ref, dt, n_settle, n)
    z0 = np.concatenate([x_set, cs0, u_set[:nu_held]])

    def period(z: np.ndarray, v: float) -> np.ndarray:
        C, r = perturb(ctrl.params.copy(), base_ref.copy(), v)
        u_held = z[x0.size + ncs :].copy() if nu_held else u0
        cs1 = z[x0.size : x0.size + ncs].copy()
        x1, u1 = _run_chunk(z[: x0.size], u_held, P, C, cs1, r, dt, n, n)
        return np.concatenate([x1, cs1, u1[:nu_held]])

    nz = z0.size
    Phi = np.zeros((nz, nz))
    for c in range(nz):
        h = 1e-6 * max(1.0, abs(z0[c]))
        zp = z0.copy()
        zm = z0.copy()
        zp[c] += h
        zm[c] -= h
        Phi[:, c] = (period(zp, 0.0) - period(zm, 0.0)) / (2 * h)
    hv = 1e-6
    Gamma = (period(z0, hv) - period(z0, -hv)) / (2 * hv)
    # controller bookkeeping slots (initialisation and saturation flags) are not
    # dynamic states: they would add spurious eigenvalues at 1. The battery charge
    # is left out as in the plant linearization: a slow integrator no input
    # controls (its weak voltage feedback is a mode with a time constant of hours).
    plant_keep = np.ones(x0.size, dtype=bool)
    if airframe.has_propulsion:
        plant_keep[idx_energy(airframe.n_rotors, airframe.n_servos)] = False
    keep = np.concatenate([plant_keep, ctrl.dynamic_state_mask, np.ones(nu_held, dtype=bool)])
    return Phi, Gamma, z0, keep, period(z0, 0.0)


def closed_loop_linearization(airframe: Airframe, ctrl: Controller, ref: np.ndarray,
                              x0: np.ndarray, u0: np.ndarray, axis: str, *,
                              dt: float = DEFAULT_DT):
    """Discrete closed-loop linearization about hover: (Φ, Γ, c, ts).

    z = [plant state, controller state, held input (electric propulsion)]; one
    controller period maps
    z → Φ z + Γ Δr where Δr is the stepped reference component; c is the
    output row of ``axis``.
    """
    ri = ref_index(axis)

    def perturb(C, r, v):
        r[ri] += v
        return C, r

    Phi, Gamma, z0, keep, _ = _period_jacobian(airframe, ctrl, ref, x0, u0, perturb, dt=dt)
    crow = np.zeros(z0.size)
    for c in range(x0.size):
        h = 1e-7
        xp = z0[: x0.size].copy()
        xm = xp.copy()
        xp[c] += h
        xm[c] -= h
        crow[c] = (output_of(axis, xp) - output_of(axis, xm)) / (2 * h)
    return Phi[np.ix_(keep, keep)], Gamma[keep], crow[keep], ctrl.ctrl_every * dt


def replace_controller(ctrl: Controller, break_index: int, bias: float) -> Controller:
    """The controller with one loop opened at ``break_index``, injecting ``bias``."""
    from dataclasses import replace as dc_replace

    from copterlab.control.cascade import C_BREAK, C_BREAK_VAL

    C = ctrl.params.copy()
    C[C_BREAK] = break_index
    C[C_BREAK_VAL] = bias
    return dc_replace(ctrl, params=C)


def at_hover(airframe: Airframe, ctrl: Controller, trim, mode: str) -> Controller:
    """The controller with its integrators preloaded to their values at the hover trim.

    The cascade's velocity integrators carry the acceleration command whose thrust
    vector, ``m·(a − g·e_d)``, points along the trim's body −z axis with the
    collective thrust the allocation needs there; the rate integrators carry the
    angular acceleration of the trim's torque request (zero where the allocation
    model balances the trim). Without this the cascade starts from zero
    integrators and wants a level attitude: on the tricopter, whose trim banks
    1.5° against the tail's side force, the loop then swings 1.3° in roll and
    wanders 6 cm east before the integrators find the bank, a transient that is no
    part of any step and moves the point the linearizations are taken at. The LQR
    is designed about the trim itself and needs no preload.
    """
    from dataclasses import replace as dc_replace

    from copterlab.allocation import effectiveness
    from copterlab.control.cascade import C_G, C_INERTIA, C_MASS, CS_PID
    from copterlab.control.pid import PS_I, PS_SIZE
    from copterlab.frames import quat_to_rotmat

    if ctrl.kind != "pid":
        return ctrl
    M, layout = effectiveness(airframe)
    v = np.zeros(M.shape[1])
    for i, (r, (col, j)) in enumerate(zip(airframe.rotors, layout, strict=True)):
        t = r.thrust_coeff * trim.rotor_speeds_rad_s[i] ** 2
        if j >= 0:
            a = trim.servo_angles_rad[j]
            v[col], v[col + 1] = t * math.cos(a), t * math.sin(a)
        else:
            v[col] = t
    w = M @ v  # the allocation's [thrust, torques] at the trim
    C = ctrl.params
    m, g = C[C_MASS], C[C_G]
    R = quat_to_rotmat(trim.state_template[IDX_QUAT : IDX_QUAT + 4])
    cs = ctrl.state0.copy()
    if mode == "position":
        acc = -w[0] * R[:, 2] / m + np.array([0.0, 0.0, g])
        for k in range(3):
            cs[CS_PID + k * PS_SIZE + PS_I] = acc[k]
    else:  # attitude mode: thrust = −f_d / R_dd holds the altitude
        cs[CS_PID + 2 * PS_SIZE + PS_I] = g - w[0] * R[2, 2] / m
    alpha = np.linalg.solve(C[C_INERTIA : C_INERTIA + 9].reshape(3, 3), w[1:])
    for k in range(3):
        cs[CS_PID + (3 + k) * PS_SIZE + PS_I] = alpha[k]
    return dc_replace(ctrl, state0=cs)
