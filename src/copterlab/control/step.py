"""Dispatch to the built-in compiled controllers by their integer kind (layer 6).

The closed loop calls two stages of a controller each sample: :func:`controller_step`
(reference and state → a wrench, or straight to actuator commands for a controller
that allocates inside its own law, like LQR) and :func:`allocation_step` (the wrench →
actuator commands). The kinds are those of :mod:`copterlab.control.registry`, and
``CTRL_COMMAND`` (:mod:`copterlab.control.command`: an outside command held in the
controller state, into the cascade's inner loops or straight to the actuators).

Which controllers a compiled loop contains is chosen when it is compiled: the cascade
always, the LQR only when the stages are given ``lqr`` and the command controller only
when given ``command`` (any value but None: :func:`controller_options`). numba removes an
``if arg is None`` branch when the argument's type is None, so a ``pid`` flight's loop
compiles neither ``lqr_step`` nor ``command_step`` (docs/performance.md, "Cutting the
cold compile"); a kind left out commands NaN, as an unknown kind does.
"""

from __future__ import annotations

from collections.abc import Iterable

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


def controller_options(kinds: Iterable[float]) -> tuple[bool | None, bool | None]:
    """The ``(lqr, command)`` arguments of :func:`controller_step` and
    :func:`allocation_step` for a loop that flies controllers of these ``kinds`` (each
    packed controller's ``C[0]``; a batch's or a fleet's every vehicle): True where a
    vehicle flies that kind, None (left out of the compiled loop) where none does."""
    ks = {int(k) for k in kinds}
    return (True if CTRL_LQR in ks else None, True if CTRL_COMMAND in ks else None)


@kernel
def controller_step(x: np.ndarray, ref: np.ndarray, C: np.ndarray, cs: np.ndarray,
                    v_bus: float, wrench: np.ndarray, u_out: np.ndarray, lqr=None,
                    command=None) -> int:
    """The controller stage of the controller packed in ``C``: writes ``wrench``
    (cascade, command with rates or attitude) or the actuator commands ``u_out`` (LQR,
    command with throttles); returns saturation flags known at this stage (LQR's; 0
    for the others).

    ``lqr``/``command`` None (the default) leave the LQR and the command controller
    out of the compiled code (:func:`controller_options`).

    A kernel: it raises nothing, so an unknown kind (never packed by
    copterlab.control.registry), or one left out, commands NaN, which the closed loop
    reports as a non-finite state."""
    kind = int(C[0])
    if kind == CTRL_CASCADE:
        cascade_wrench(x, ref, C, cs, wrench)
        return 0
    if lqr is not None:
        if kind == CTRL_LQR:
            return lqr_step(x, ref, C, cs, v_bus, u_out)
    if command is not None:
        if kind == CTRL_COMMAND:
            return command_step(x, C, cs, wrench, u_out)
    for a in range(u_out.shape[0]):
        u_out[a] = np.nan
    return 0


@kernel
def allocation_step(wrench: np.ndarray, C: np.ndarray, cs: np.ndarray, v_bus: float,
                    u_out: np.ndarray, flags: int, command=None) -> int:
    """The allocation stage: the wrench → actuator commands in ``u_out`` (cascade,
    command with rates or attitude); a controller that commanded the actuators itself
    (LQR, command with throttles) passes its commands and ``flags`` through. Returns
    the saturation flags. ``command`` as for :func:`controller_step`."""
    kind = int(C[0])
    wrench_in = kind == CTRL_CASCADE
    if command is not None:
        if kind == CTRL_COMMAND and int(C[C_MODE]) != CMD_THROTTLES:
            wrench_in = True
    if wrench_in:
        return cascade_allocate(wrench, C, cs, v_bus, u_out)
    return flags
