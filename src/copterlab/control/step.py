"""Dispatch to the built-in compiled controllers by their integer kind (layer 6)."""

from __future__ import annotations

import numpy as np

from copterlab.control.cascade import CTRL_CASCADE, CTRL_LQR, cascade_step
from copterlab.control.lqr import lqr_step
from copterlab.jit import kernel


@kernel
def controller_step(x: np.ndarray, ref: np.ndarray, C: np.ndarray, cs: np.ndarray,
                    v_bus: float, u_out: np.ndarray) -> int:
    """One sample of the controller packed in ``C``; returns saturation flags.

    A kernel: it raises nothing, so an unknown kind (never packed by
    copterlab.control.config) commands NaN, which the closed loop reports as a
    non-finite state."""
    kind = int(C[0])
    if kind == CTRL_CASCADE:
        return cascade_step(x, ref, C, cs, v_bus, u_out)
    if kind == CTRL_LQR:
        return lqr_step(x, ref, C, cs, v_bus, u_out)
    for a in range(u_out.shape[0]):
        u_out[a] = np.nan
    return 0
