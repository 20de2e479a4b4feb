"""The compiled loop's arrays as typed bundles (layer 8): one builder, one type each.

The compiled entry points take their arrays as one namedtuple each, built by
:func:`build` (from Python) or :func:`loop_args` (from Python or compiled code):

* :class:`LoopArgs` — one vehicle's loop (:func:`copterlab.sim.loop.stages.run_steps`), the
  type every caller passes: a single run (:mod:`copterlab.sim.loop.closed_loop`), a batched
  vehicle (:mod:`copterlab.sim.loop.batch`) and a fleet's vehicle
  (:mod:`copterlab.envs.fleet`, the Gymnasium environments);
* :class:`BatchArgs` — a batch's ``[slot, vehicle]`` arrays
  (:func:`copterlab.sim.loop.batch.batch_kernel`);
* :class:`FleetArgs` — a fleet's ``[vehicle, slot]`` rows
  (:func:`copterlab.envs.fleet._fly_kernel`).

A call from Python with a bundle costs more to dispatch than one with its arrays as
arguments (numba types a tuple's members in Python on every call: 12.2 µs against 6.0 µs
for 16 arrays, measured here), and building one checks every field (~50 µs for a
fleet's 17): a caller that calls often builds its bundle once (a fleet: when it is made)
and a call flying many steps does not notice either. The SITL
frame (:func:`copterlab.sitl.vehicle.sitl_frame`, one call a datagram of ~5 µs) keeps
its arrays as arguments for that reason.

The builder guarantees every field is a C-contiguous, writable array of its field's
dtype (float64 or int64) and number of dimensions, so a
bundle's numba type depends on nothing but its fields: a view, a Fortran-ordered or a
read-only array cannot make a second compiled version.
Arrays the loop only reads are copied when they are not so already; one it writes (the
state bundle, the logs, the scratch) must already be right, or the builder raises, since
a copy would lose what the loop writes. The numba signature of a call is
``numba.typeof`` of a built instance (:func:`loop_args_type`), never a hand-written type
tuple.

What stays outside the bundles, as separate arguments: the scalars that change from one
call to the next (``k0``, ``n_steps``, ``log_every``, the batch's ``fix_inertia``), and
the arguments numba prunes on. A flight board's ``SP``/``EP`` (and its logs
``XEL``/``YL``) are None without a board, and the compile-time options ``ctrl``,
``gusts`` and ``metrics`` (:func:`copterlab.sim.loop.stages.loop_options`) are
True or None: numba removes a branch ``if SP is not None`` (and the stages under it)
only when the argument's *type* is None, which a field of a tuple cannot be without
making one bundle type per combination. Kept apart, one bundle type serves every
combination and each combination is one compiled version of the loop.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba.core import errors, types
from numba.extending import overload

F, I = np.float64, np.int64

# field name → (dtype, number of dimensions); "written": what the loop writes
LOOP_FIELDS = {
    "B": (F, 1), "L": (I, 1), "Q": (F, 1), "P": (F, 1), "Pw": (F, 1), "C": (F, 1),
    "Rp": (F, 1), "E": (F, 1), "W": (F, 1), "G": (F, 1), "work": (F, 2), "X": (F, 2),
    "U": (F, 2), "REF": (F, 2), "FLAGS": (I, 1), "T": (F, 1), "WIND": (F, 2),
}
LOOP_WRITTEN = frozenset({"B", "Pw", "work", "X", "U", "REF", "FLAGS", "T", "WIND"})

BATCH_FIELDS = {
    "L": (I, 1), "Q": (F, 2), "x0": (F, 2), "u0": (F, 2), "cs0": (F, 1), "P": (F, 2),
    "C": (F, 2), "Rp": (F, 2), "E": (F, 2), "W": (F, 2), "G": (F, 1), "ov_tgt": (I, 1),
    "ov_idx": (I, 1), "ov_op": (I, 1), "ov_col": (I, 1), "ov_val": (F, 2),
    "B_all": (F, 2), "X_log": (F, 3), "T_log": (F, 2), "REF_log": (F, 3),
    "n_logged": (I, 1),
}
BATCH_WRITTEN = frozenset({"B_all", "X_log", "T_log", "REF_log", "n_logged"})

FLEET_FIELDS = {
    "B": (F, 2), "L": (I, 1), "Q": (F, 1), "P": (F, 2), "Pw": (F, 2), "C": (F, 2),
    "Rp": (F, 1), "E": (F, 1), "W": (F, 2), "G": (F, 1), "k": (I, 1), "work": (F, 3),
    "X": (F, 2), "U": (F, 2), "REF": (F, 2), "FLAGS": (I, 1), "T": (F, 1),
}
FLEET_WRITTEN = frozenset({"B", "Pw", "k", "work", "X", "U", "REF", "FLAGS", "T"})

LoopArgs = namedtuple("LoopArgs", tuple(LOOP_FIELDS))
LoopArgs.__doc__ = ("One vehicle's arrays for :func:`copterlab.sim.loop.stages.run_steps`: its "
                    "bundle and layout, loop configuration, parameters and their wind copy, "
                    "controller, reference, events, wind, guards, RK4 scratch and logs.")
BatchArgs = namedtuple("BatchArgs", tuple(BATCH_FIELDS))
BatchArgs.__doc__ = "A batch's arrays for :func:`copterlab.sim.loop.batch.batch_kernel`."
FleetArgs = namedtuple("FleetArgs", tuple(FLEET_FIELDS))
FleetArgs.__doc__ = "A fleet's arrays for :func:`copterlab.envs.fleet._fly_kernel`."
_SPEC = {LoopArgs: (LOOP_FIELDS, LOOP_WRITTEN), BatchArgs: (BATCH_FIELDS, BATCH_WRITTEN),
         FleetArgs: (FLEET_FIELDS, FLEET_WRITTEN)}


def _field(cls, name: str, a) -> np.ndarray:
    fields, written = _SPEC[cls]
    dtype, ndim = fields[name]
    ok = (isinstance(a, np.ndarray) and a.dtype == dtype and a.ndim == ndim
          and a.flags.c_contiguous and a.flags.writeable)
    if ok:
        return a
    if name in written:
        what = (f"{a.dtype}, {a.ndim}-d, C-contiguous {a.flags.c_contiguous}, writable "
                f"{a.flags.writeable}" if isinstance(a, np.ndarray) else type(a).__name__)
        raise TypeError(f"{cls.__name__}.{name}: the loop writes it, so it must be a "
                        f"C-contiguous writable {np.dtype(dtype)} {ndim}-d array ({what})")
    out = np.array(a, dtype=dtype, order="C", copy=True)
    if out.ndim != ndim:
        raise TypeError(f"{cls.__name__}.{name}: needs {ndim} dimensions, got {out.ndim}")
    return out


def build(cls, **arrays) -> tuple:
    """The bundle ``cls`` (:class:`LoopArgs`, :class:`BatchArgs`, :class:`FleetArgs`) of
    ``arrays`` (every field by name): each field a C-contiguous writable array of its
    dtype (module doc)."""
    fields = _SPEC[cls][0]
    if set(arrays) != set(fields):
        raise TypeError(f"{cls.__name__}: needs exactly the fields {', '.join(fields)}")
    return cls(**{k: _field(cls, k, arrays[k]) for k in fields})


def loop_args(B, L, Q, P, Pw, C, Rp, E, W, G, work, X, U, REF, FLAGS, T, WIND):
    """One vehicle's :class:`LoopArgs`, from Python (:func:`build`) or compiled code (the
    same fields, checked when the caller is typed). ``WIND`` ((rows, 3)) logs the total
    wind NED beside ``T`` where it has rows."""
    return build(LoopArgs, B=B, L=L, Q=Q, P=P, Pw=Pw, C=C, Rp=Rp, E=E, W=W, G=G, work=work,
                 X=X, U=U, REF=REF, FLAGS=FLAGS, T=T, WIND=WIND)


def _nb_dtype(dtype):
    return {F: types.float64, I: types.int64}[dtype]


@overload(loop_args, jit_options={"cache": True})
def _loop_args_compiled(B, L, Q, P, Pw, C, Rp, E, W, G, work, X, U, REF, FLAGS, T, WIND):
    got = dict(zip(LOOP_FIELDS,
                   (B, L, Q, P, Pw, C, Rp, E, W, G, work, X, U, REF, FLAGS, T, WIND),
                   strict=True))
    for name, ty in got.items():
        dtype, ndim = LOOP_FIELDS[name]
        want = types.Array(_nb_dtype(dtype), ndim, "C")
        if ty != want:
            raise errors.TypingError(f"LoopArgs.{name}: must be {want}, got {ty}")

    def impl(B, L, Q, P, Pw, C, Rp, E, W, G, work, X, U, REF, FLAGS, T, WIND):
        return LoopArgs(B, L, Q, P, Pw, C, Rp, E, W, G, work, X, U, REF, FLAGS, T, WIND)

    return impl


def empty(cls) -> tuple:
    """A bundle ``cls`` of empty arrays (every dimension 0): its type is every bundle's."""
    return build(cls, **{k: np.empty((0,) * nd, dtype=dt)
                         for k, (dt, nd) in _SPEC[cls][0].items()})


def loop_args_type():
    """The numba type of every :class:`LoopArgs` (``numba.typeof`` of a built one)."""
    import numba

    return numba.typeof(empty(LoopArgs))
