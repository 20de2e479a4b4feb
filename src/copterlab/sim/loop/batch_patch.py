"""Vehicle patching of a batch (layer 8): each vehicle's override values written into
its copies of the packed arrays (:func:`patch_vehicle`, compiled, called by the batch
kernel and by the fleets of :mod:`copterlab.envs.fleet`), the names a batch accepts
(:func:`override_names`, the table of :func:`copterlab.sim.loop.paths.patch_table`) and the
compile-time loop options the patched vehicles need (:func:`patched_loop_options`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from copterlab.airframe.model import Airframe
from copterlab.control.registry import CONTROLLERS, kind_code
from copterlab.dynamics import (
    P_INERTIA,
    P_INERTIA_INV,
)
from copterlab.missions.wind import W_GUST_DUR, W_SIGMA_H, W_SIGMA_V
from copterlab.sim.loop.paths import OP_SCALE, OP_SET, TGT_C, TGT_P, TGT_W, patch_table
from copterlab.sim.loop.stages import loop_options


def override_names(airframe: Airframe, controller: str = "pid") -> list[str]:
    """The override names :func:`simulate_batch` accepts for ``airframe``."""
    return list(patch_table(airframe, controller))


@njit(cache=True)
def patch_vehicle(i: int, P: np.ndarray, C: np.ndarray, W: np.ndarray, x0: np.ndarray,
                  ov_tgt: np.ndarray, ov_idx: np.ndarray, ov_op: np.ndarray,
                  ov_col: np.ndarray, ov_val: np.ndarray, fix_inertia: bool) -> None:
    """Apply vehicle ``i``'s override values (column ``ov_col[e]`` of ``ov_val``) to its
    copies of the packed arrays, in place; with ``fix_inertia`` recompute the inverse
    inertia from the (patched) inertia."""
    for e in range(ov_tgt.shape[0]):
        v = ov_val[ov_col[e], i]
        t = ov_tgt[e]
        if t == TGT_P:
            arr = P
        elif t == TGT_C:
            arr = C
        elif t == TGT_W:
            arr = W
        else:
            arr = x0
        k = ov_idx[e]
        op = ov_op[e]
        if op == OP_SET:
            arr[k] = v
        elif op == OP_SCALE:
            arr[k] = arr[k] * v
        else:
            arr[k] = arr[k] + v
    if fix_inertia:
        # inverse of the symmetric 3×3 inertia by cofactors
        a = P_INERTIA
        i00, i01, i02 = P[a], P[a + 1], P[a + 2]
        i10, i11, i12 = P[a + 3], P[a + 4], P[a + 5]
        i20, i21, i22 = P[a + 6], P[a + 7], P[a + 8]
        c00 = i11 * i22 - i12 * i21
        c01 = i12 * i20 - i10 * i22
        c02 = i10 * i21 - i11 * i20
        det = i00 * c00 + i01 * c01 + i02 * c02
        b = P_INERTIA_INV
        P[b] = c00 / det
        P[b + 1] = (i02 * i21 - i01 * i22) / det
        P[b + 2] = (i01 * i12 - i02 * i11) / det
        P[b + 3] = c01 / det
        P[b + 4] = (i00 * i22 - i02 * i20) / det
        P[b + 5] = (i02 * i10 - i00 * i12) / det
        P[b + 6] = c02 / det
        P[b + 7] = (i01 * i20 - i00 * i21) / det
        P[b + 8] = (i00 * i11 - i01 * i10) / det


@njit(cache=True)
def _col(a, i):
    """Vehicle ``i``'s column of a ``[slot, vehicle]`` array (one column: shared), copied."""
    c = np.int64(i) if a.shape[1] > 1 else np.int64(0)
    return a[:, c].copy()


def patched_loop_options(C: np.ndarray, W: np.ndarray, Q: np.ndarray, ov_tgt: np.ndarray,
                         ov_idx: np.ndarray) -> dict[str, bool | None]:
    """The compile-time loop options (:func:`copterlab.sim.loop.stages.loop_options`) of
    vehicles flying the packed controllers ``C`` in the winds ``W``, configured by ``Q``
    (each one vehicle's, or ``[slot, vehicle]``) after the overrides ``ov_tgt``/``ov_idx``
    (:func:`patch_vehicle`'s): steady wind only when every wind is steady and no override
    sets a gust's duration or a turbulence intensity; every controller kind when an
    override sets the kind (no override name does)."""
    kinds = {float(k) for k in np.unique(np.atleast_1d(C[0]))}
    if np.any((ov_tgt == TGT_C) & (ov_idx == 0)):
        kinds |= {float(kind_code(n)) for n in CONTROLLERS}
    if np.any((ov_tgt == TGT_W) & np.isin(ov_idx, (W_GUST_DUR, W_SIGMA_H, W_SIGMA_V))):
        W = np.array(W, dtype=float)
        W[W_SIGMA_H] = 1.0  # not steady: the loop keeps its gust and turbulence code
    return loop_options(sorted(kinds), W, Q)
