"""An outside command into the cascade's inner loops (layer 6): the controller kind
``CTRL_COMMAND``, which a caller flies by writing its command into the controller state
between calls of the closed loop (a learning agent in :mod:`copterlab.envs`, a script).

It packs like the cascade (:func:`copterlab.control.config.pack_cascade`: the same gains,
inertia estimate, allocation and motor inverse), with ``C_MODE`` one of:

* ``CMD_THROTTLES`` — the command is the actuator vector itself: one value a rotor (ESC
  throttle 0…1 with propulsion data, commanded speed in rad/s without), then one servo
  angle (rad) a servo; no allocation;
* ``CMD_RATES`` — collective thrust (N, along −z_b) and body rates p, q, r (rad/s,
  clipped to the gains' ``rate_max_rad_s``) → the cascade's rate loop
  (:func:`copterlab.control.cascade.rate_wrench`) → the cascade's allocation;
* ``CMD_ATTITUDE`` — collective thrust and roll, pitch, yaw (rad, ZYX) → the cascade's
  attitude loop (:func:`copterlab.control.cascade.attitude_wrench`, no yaw-rate
  feed-forward) → rate loop → allocation.

The command lives in the controller state after the cascade's own slots (``CMD_BLOCK``),
so the vehicle bundle carries it and a run flown in pieces holds it between them (a
zero-order hold at the caller's rate); the loop only reads it. Not in the controller
registry: it has no law of its own (flown from the CLI it would hold a zero command).
"""

from __future__ import annotations

import numpy as np

from copterlab.airframe.model import IDX_QUAT, Airframe
from copterlab.control.cascade import (
    C_KIND,
    C_MODE,
    C_RATE_MAX,
    CS_SIZE,
    attitude_wrench,
    cascade_dynamic_mask,
    rate_wrench,
)
from copterlab.control.registry import Controller
from copterlab.errors import InputError
from copterlab.frames import euler_to_quat_scalar, quat_to_rotmat_scalar
from copterlab.integrate import DEFAULT_DT
from copterlab.jit import kernel

CTRL_COMMAND = 3  # the packed kind, C[0] (control/registry.py)
CMD_THROTTLES = 0
CMD_RATES = 1
CMD_ATTITUDE = 2
COMMAND_MODES = {"throttles": CMD_THROTTLES, "rates": CMD_RATES, "attitude": CMD_ATTITUDE}

CMD_BLOCK = CS_SIZE  # the command block, after the cascade's state
CMD_THRUST = 0  # rates / attitude: collective thrust, N
CMD_AXES = 1  # 3: p, q, r (rad/s) or roll, pitch, yaw (rad)


def command_size(airframe: Airframe, mode: str) -> int:
    """Length of the command of ``mode`` for ``airframe``: its inputs for throttles,
    thrust and three axes otherwise."""
    return airframe.n_inputs if mode == "throttles" else 4


def command_state_size(airframe: Airframe) -> int:
    """Controller-state length of the command kind: the cascade's, then the command."""
    return CS_SIZE + max(4, airframe.n_inputs)


def build_command_controller(airframe: Airframe, mode: str, *, dt: float = DEFAULT_DT,
                             gains=None) -> Controller:
    """The command controller of ``mode`` (``"throttles"``, ``"rates"`` or
    ``"attitude"``) for ``airframe`` at physics step ``dt``; ``gains`` (a
    :class:`copterlab.control.config.CascadeGains`, default the shipped file) set its
    rate, delay and the inner loops. Its initial command is zero."""
    from copterlab.control.config import controller_dt, load_gains, pack_cascade

    if mode not in COMMAND_MODES:
        raise InputError(f"action: must be one of {', '.join(COMMAND_MODES)}, got {mode!r}")
    g = load_gains(airframe) if gains is None else gains
    _, every = controller_dt(g, dt)
    C = pack_cascade(airframe, g, physics_dt=dt, mode="position")
    C[C_KIND] = CTRL_COMMAND
    C[C_MODE] = COMMAND_MODES[mode]
    n_cs = command_state_size(airframe)
    mask = np.zeros(n_cs, dtype=bool)
    mask[:CS_SIZE] = cascade_dynamic_mask()  # the command slots are inputs, not states
    return Controller(f"command:{mode}", C, np.zeros(n_cs), every, g.delay_samples,
                      g.rate_hz, {"command": mode, "gains_source": g.source}, mask)


# ``@kernel`` functions allocate nothing, raise nothing and call only other kernels
# (copterlab/jit.py).


@kernel
def command_step(x: np.ndarray, C: np.ndarray, cs: np.ndarray, wrench: np.ndarray,
                 u_out: np.ndarray) -> int:
    """The controller stage of ``CTRL_COMMAND``: the held command in ``cs[CMD_BLOCK:]`` →
    the actuator commands ``u_out`` (throttles) or the wrench (rates, attitude). Returns
    the saturation flags known at this stage (none: 0)."""
    mode = int(C[C_MODE])
    if mode == CMD_THROTTLES:
        for a in range(u_out.shape[0]):
            u_out[a] = cs[CMD_BLOCK + a]
        return 0
    thrust = max(0.0, cs[CMD_BLOCK + CMD_THRUST])
    a0 = cs[CMD_BLOCK + CMD_AXES]
    a1 = cs[CMD_BLOCK + CMD_AXES + 1]
    a2 = cs[CMD_BLOCK + CMD_AXES + 2]
    if mode == CMD_RATES:
        p = min(max(a0, -C[C_RATE_MAX]), C[C_RATE_MAX])
        q = min(max(a1, -C[C_RATE_MAX + 1]), C[C_RATE_MAX + 1])
        r = min(max(a2, -C[C_RATE_MAX + 2]), C[C_RATE_MAX + 2])
        rate_wrench(x, p, q, r, thrust, C, cs, wrench)
        return 0
    qw, qx, qy, qz = x[IDX_QUAT], x[IDX_QUAT + 1], x[IDX_QUAT + 2], x[IDX_QUAT + 3]
    _, _, _, _, _, _, r20, r21, r22 = quat_to_rotmat_scalar(qw, qx, qy, qz)
    d0, d1, d2, d3 = euler_to_quat_scalar(a0, a1, a2)
    attitude_wrench(x, r20, r21, r22, d0, d1, d2, d3, 0.0, thrust, C, cs, wrench)
    return 0


@kernel
def command_kind_step(x: np.ndarray, ref: np.ndarray, C: np.ndarray, cs: np.ndarray,
                      v_bus: float, wrench: np.ndarray, u_out: np.ndarray) -> int:
    """:func:`command_step` in the registry's step signature
    (:mod:`copterlab.control.registry`)."""
    return command_step(x, C, cs, wrench, u_out)


@kernel
def command_wrench_out(C: np.ndarray) -> bool:
    """Whether the command kind's output is a wrench for the allocation stage (rates,
    attitude) rather than the actuator commands themselves (throttles)."""
    return int(C[C_MODE]) != CMD_THROTTLES
