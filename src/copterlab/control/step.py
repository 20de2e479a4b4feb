"""Dispatch to the built-in compiled controllers by their integer kind (layer 6).

The closed loop calls two stages of a controller each sample: :func:`controller_step`
(reference and state → a wrench, or straight to actuator commands for a controller
that allocates inside its own law, like LQR) and :func:`allocation_step` (the wrench →
actuator commands). The kinds are those of :mod:`copterlab.control.registry`, and
``CTRL_COMMAND`` (:mod:`copterlab.control.command`: an outside command held in the
controller state, into the cascade's inner loops or straight to the actuators).
"""

from __future__ import annotations

import numpy as np

from copterlab.control.cascade import (
    C_MODE,
    CTRL_CASCADE,
    CTRL_COMMAND,
    CTRL_LQR,
    cascade_allocate,
    cascade_wrench,
)
from copterlab.control.command import CMD_THROTTLES, command_step
from copterlab.control.lqr import lqr_step
from copterlab.jit import kernel


@kernel
def controller_step(x: np.ndarray, ref: np.ndarray, C: np.ndarray, cs: np.ndarray,
                    v_bus: float, wrench: np.ndarray, u_out: np.ndarray) -> int:
    """The controller stage of the controller packed in ``C``: writes ``wrench``
    (cascade, command with rates or attitude) or the actuator commands ``u_out`` (LQR,
    command with throttles); returns saturation flags known at this stage (LQR's; 0
    for the others).

    A kernel: it raises nothing, so an unknown kind (never packed by
    copterlab.control.registry) commands NaN, which the closed loop reports as a
    non-finite state."""
    kind = int(C[0])
    if kind == CTRL_CASCADE:
        cascade_wrench(x, ref, C, cs, wrench)
        return 0
    if kind == CTRL_LQR:
        return lqr_step(x, ref, C, cs, v_bus, u_out)
    if kind == CTRL_COMMAND:
        return command_step(x, C, cs, wrench, u_out)
    for a in range(u_out.shape[0]):
        u_out[a] = np.nan
    return 0


@kernel
def allocation_step(wrench: np.ndarray, C: np.ndarray, cs: np.ndarray, v_bus: float,
                    u_out: np.ndarray, flags: int) -> int:
    """The allocation stage: the wrench → actuator commands in ``u_out`` (cascade,
    command with rates or attitude); a controller that commanded the actuators itself
    (LQR, command with throttles) passes its commands and ``flags`` through. Returns
    the saturation flags."""
    kind = int(C[0])
    if kind == CTRL_CASCADE or (kind == CTRL_COMMAND and int(C[C_MODE]) != CMD_THROTTLES):
        return cascade_allocate(wrench, C, cs, v_bus, u_out)
    return flags
