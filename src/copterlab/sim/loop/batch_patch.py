"""Vehicle patching of a batch (layer 8): what a set of override names writes
(:func:`override_table`, read from :func:`copterlab.sim.loop.paths.patch_table`), each
vehicle's slot values (:meth:`OverrideTable.slot_values`, in Python, before anything
is flown), their writing into a vehicle's copies of the packed arrays
(:func:`patch_vehicle`, compiled, called by the batch kernel and by the fleets of
:mod:`copterlab.envs.fleet`), the names a batch accepts (:func:`override_names`) and the
compile-time loop options the patched vehicles need (:func:`patched_loop_options`).

One packer: a slot holds what :func:`copterlab.dynamics.pack_params` (or the cascade's
packer) would write there for the varied airframe. The overrides are the packer's own
inputs in its own slots, converted by its own conversions; the one slot a patch
derives, the inverse inertia, is computed here per vehicle at plan time with
``np.linalg.inv``, as ``pack_params`` computes it (a test holds the two equal bit for
bit), and handed to the kernel as nine more override rows: :func:`patch_vehicle` only
writes values, it computes nothing the packer computes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from copterlab.airframe.model import Airframe
from copterlab.control.registry import CONTROLLERS, kind_code
from copterlab.dynamics import P_INERTIA_INV
from copterlab.errors import InputError
from copterlab.missions.wind import W_GUST_DUR, W_SIGMA_H, W_SIGMA_V
from copterlab.sim.loop.paths import (
    OP_SCALE,
    OP_SET,
    TGT_C,
    TGT_P,
    TGT_W,
    Patch,
    patch_table,
)
from copterlab.sim.loop.stages import loop_options

INERTIA_DIAGONAL = tuple(f"inertia_kg_m2.{k}.{k}" for k in range(3))
INERTIA_NAMES = ("inertia_scale", *INERTIA_DIAGONAL)  # the names the inverse inertia follows


def override_names(airframe: Airframe, controller: str = "pid") -> list[str]:
    """The override names :func:`simulate_batch` accepts for ``airframe``."""
    return list(patch_table(airframe, controller))


@dataclass(frozen=True)
class OverrideTable:
    """What the override ``names`` write, one entry per slot: entry ``e`` writes row
    ``col[e]`` of the slot values into slot ``idx[e]`` of target ``tgt[e]`` (``TGT_*`` of
    :mod:`copterlab.sim.loop.paths`) by ``op[e]`` (``OP_*``). Rows ``0 … len(names) − 1``
    are the names' values in the slots' units; when a name sets an inertia term, nine
    more rows hold each vehicle's inverse inertia (``inertia``: the nominal tensor the
    terms replace entries of)."""

    names: tuple[str, ...]
    patches: tuple[Patch, ...]
    tgt: np.ndarray
    idx: np.ndarray
    op: np.ndarray
    col: np.ndarray
    inertia: np.ndarray | None = None

    @property
    def n_rows(self) -> int:
        """Rows of slot values a vehicle has (:meth:`slot_values`)."""
        return len(self.names) + (9 if self.inertia is not None else 0)

    def inertias(self, values: list[np.ndarray] | np.ndarray) -> np.ndarray | None:
        """Each vehicle's inertia tensor ((n, 3, 3)) with ``values`` (a row per name,
        the user's units) applied in the names' order, as the patch and
        :func:`copterlab.sim.loop.paths.apply_parameters` apply them (a diagonal term
        set, the whole tensor scaled); None when no name sets one."""
        if self.inertia is None:
            return None
        n = len(values[0])
        I = np.broadcast_to(self.inertia, (n, 3, 3)).copy()
        for c, name in enumerate(self.names):
            v = np.asarray(values[c], dtype=float)
            if name == "inertia_scale":
                I *= v[:, None, None]
            elif name in INERTIA_DIAGONAL:
                k = INERTIA_DIAGONAL.index(name)
                I[:, k, k] = v
        return I

    def slot_values(self, values: list[np.ndarray] | np.ndarray) -> np.ndarray:
        """The slot values ((n_rows, n)) of the vehicles whose override values are
        ``values`` (a row per name, length n, the user's units): each converted as the
        packer converts it, then the inverse inertia, ``np.linalg.inv`` of each
        vehicle's tensor (:func:`copterlab.dynamics.pack_params`' own inversion)."""
        n = len(values[0]) if len(values) else 0
        out = np.empty((self.n_rows, n))
        for c, p in enumerate(self.patches):
            v = np.asarray(values[c], dtype=float)
            out[c] = v if p.to_slot is None else p.to_slot(v)
        I = self.inertias(values)
        if I is not None:
            out[len(self.names):] = np.linalg.inv(I).reshape(n, 9).T
        return out


def override_table(airframe: Airframe, names, controller: str = "pid",
                   table: dict[str, Patch] | None = None) -> OverrideTable:
    """The :class:`OverrideTable` of the override ``names`` (keys of ``table``, default
    :func:`copterlab.sim.loop.paths.patch_table` of ``airframe`` and ``controller``)."""
    table = patch_table(airframe, controller) if table is None else table
    names = tuple(str(n) for n in names)
    tgt, idx, op, col = [], [], [], []
    for c, name in enumerate(names):
        if name not in table:
            raise InputError(f"overrides: unknown name {name!r} for {airframe.name}")
        for t, k, o in table[name].entries:
            tgt.append(t)
            idx.append(k)
            op.append(o)
            col.append(c)
    inertia = None
    if any(d in names for d in INERTIA_NAMES):
        inertia = np.array(airframe.mass.inertia_kg_m2, dtype=float)
        for j in range(9):
            tgt.append(TGT_P)
            idx.append(P_INERTIA_INV + j)
            op.append(OP_SET)
            col.append(len(names) + j)
    return OverrideTable(names=names, patches=tuple(table[n] for n in names),
                         tgt=np.array(tgt, dtype=np.int64), idx=np.array(idx, dtype=np.int64),
                         op=np.array(op, dtype=np.int64), col=np.array(col, dtype=np.int64),
                         inertia=inertia)


@njit(cache=True)
def patch_vehicle(i: int, P: np.ndarray, C: np.ndarray, W: np.ndarray, x0: np.ndarray,
                  ov_tgt: np.ndarray, ov_idx: np.ndarray, ov_op: np.ndarray,
                  ov_col: np.ndarray, ov_val: np.ndarray) -> None:
    """Write vehicle ``i``'s slot values (column ``i`` of ``ov_val``, row ``ov_col[e]`` for
    entry ``e``; :meth:`OverrideTable.slot_values`) into its copies of the packed
    arrays, in place. It computes nothing: every derived value (the inverse inertia)
    is a row of its own."""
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
