"""Batched closed-loop simulation (layer 8): one airframe and mission, many vehicles.

:func:`simulate_batch` flies ``n`` copies of one airframe on one mission, each
with its own values for some parameters (``overrides``: name → array of length
``n``), in parallel over the cores (numba ``prange``). Every vehicle runs the
same compiled stages as a single run (:func:`copterlab.sim.stages.run_steps`, which
``closed_loop_run`` also runs), on the base packed arrays patched with its
values, so vehicle ``i`` equals the single run of :func:`vehicle_arrays` (``i``)
bit for bit on the same machine. Summaries (``SM_*`` of :mod:`copterlab.sim.core`)
are folded in inside the loop; per-step histories are kept only when a decimated
log is asked for (``log_every``).

Override names (values are per vehicle; plant values change the simulated
vehicle, ``control.*`` the built-in cascade controller, whose model of the
vehicle otherwise stays the nominal one):

==================================  ==================================================
``mass_kg``                         vehicle mass (kg)
``inertia_kg_m2.0.0`` / ``1.1`` /   diagonal of the inertia about the CoM (kg·m²);
``2.2``                             off-diagonal terms kept, inverse recomputed
``thrust_coeff_scale``              factor on every rotor's thrust coefficient k
``torque_coeff_scale``              factor on every rotor's drag-torque coefficient b
``rotors.<i>.thrust_coeff``         rotor i's k (N·s², rotors from 1)
``propulsion.battery.capacity_mah`` usable pack capacity (mAh; propulsion airframes)
``control.mass_kg``                 the controller's mass estimate (kg)
``control.pos_kp.<0|1|2>``          position P gain, north / east / down (1/s)
``control.att_kp.<0|1|2>``          attitude P gain, roll / pitch / yaw (1/s)
``control.vel.<axis>.<kp|ki|kd>``   velocity PID, axis north / east / down
``control.rate.<axis>.<kp|ki|kd>``  body-rate PID, axis roll / pitch / yaw (a PID gain
                                    sets the gain for both signs of the error)
``x0_offset.pos_<n|e|d>_m``         added to the initial position (m, NED)
``x0_offset.vel_<n|e|d>_m_s``       added to the initial velocity (m/s, NED)
``wind.seed``                       turbulence seed (integer >= 0)
``wind.constant_ned_m_s.<0|1|2>``   constant wind, north / east / down (m/s)
``wind.sigma_horizontal_m_s``,      Dryden turbulence intensities (m/s; the mission's
``wind.sigma_vertical_m_s``         wind must have turbulence for them to act)
==================================  ==================================================

Names follow the dotted paths of :mod:`copterlab.sim.sweep` where the parameter is
the same; :func:`override_names` lists those valid for an airframe. As in a Monte
Carlo study without ``--retune``, the controller is the one designed on the nominal
airframe; every vehicle starts from the nominal airframe's rest state and hover trim
(``fly_mission`` of a varied airframe starts from that airframe's own).
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field

import numpy as np
from numba import njit, prange

from copterlab.airframe.model import IDX_POS, Airframe
from copterlab.control.cascade import (
    CTRL_COMMAND,
    CTRL_LQR,
    REF_SIZE,
)
from copterlab.control.registry import check_controller
from copterlab.dynamics import (
    P_INERTIA,
    P_INERTIA_INV,
)
from copterlab.errors import InputError
from copterlab.estimation.layout import EO_SIZE, XE_SIZE
from copterlab.integrate import DEFAULT_DT
from copterlab.logschema import CHARGE_USED
from copterlab.missions.wind import W_GUST_DUR, W_SIGMA_H, W_SIGMA_V
from copterlab.sensors.pack import SP_NR, Y_BASE_SIZE
from copterlab.sim.closed_loop import LoopSetup
from copterlab.sim.layout import (
    EV_LATCHED,
    EV_T_LATCH,
    EV_T_TOUCHDOWN,
    EV_TOUCHDOWN,
    EV_VZ_TOUCHDOWN,
    GR_KIND,
    GUARD_NAMES,
    L_EV,
    L_GR,
    L_SM,
    L_TOTAL,
    L_X,
    Q_DT,
    SM_LATCHED,
    SM_SIZE,
    SM_STATUS,
    SM_STEPS,
    SM_T_LATCH,
    SM_T_TOUCHDOWN,
    SM_TOUCHDOWN,
    SM_VZ_TOUCHDOWN,
    STATUS_GUARD,
    STATUS_NAMES,
    GuardLimits,
    bundle_layout,
    loop_config,
    no_events,
    sensing_sizes,
)
from copterlab.sim.paths import OP_SCALE, OP_SET, TGT_C, TGT_P, TGT_W, patch_table
from copterlab.sim.stages import init_bundle, init_sensing, loop_options, run_steps
from copterlab.units import coulomb_to_mah, mah_to_coulomb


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


@njit(cache=True)
def _fly_vehicle(i, L, Q, x0, u0, cs0, P, C, Rp, E, W, G, n_steps, log_every, ov_tgt, ov_idx,
                 ov_op, ov_col, ov_val, fix_inertia, B_all, X_log, T_log, REF_log, n_logged,
                 SP, EP, lqr, command, gusts, metrics):
    """Vehicle ``i`` of the batch: its own copies of every array (nothing written is shared
    between threads), patched, set up by the same init kernels as a single run and flown
    by the same stages (:func:`copterlab.sim.stages.run_steps`); its final bundle is
    column ``i`` of ``B_all``. ``SP``/``EP`` ([slot, vehicle]; None: no sensors): the
    sensor suites (a column each: per-vehicle seeds) and estimators. ``lqr``/``command``/
    ``gusts``/``metrics``: run_steps' compile-time options
    (:func:`copterlab.sim.stages.loop_options`)."""
    Pi = _col(P, i)
    Ci = _col(C, i)
    Wi = _col(W, i)
    x = _col(x0, i)
    patch_vehicle(i, Pi, Ci, Wi, x, ov_tgt, ov_idx, ov_op, ov_col, ov_val, fix_inertia)
    Qi = _col(Q, i)
    Ei = _col(E, i)
    Rpi = _col(Rp, i)
    ui = _col(u0, i)
    nx = x.shape[0]
    nu = ui.shape[0]
    B = np.empty(L[L_TOTAL])
    init_bundle(B, L, x, ui, cs0)
    Pw = Pi.copy()
    work = np.empty((5, nx))
    no_u = np.empty((0, nu))
    no_ref = np.empty((0, REF_SIZE))
    no_flags = np.empty(0, dtype=np.int64)
    if X_log.shape[0] > 0:
        X = X_log[i]
        T = T_log[i]
    else:
        X = np.empty((0, nx))
        T = np.empty(0)
    REF = REF_log[i] if REF_log.shape[0] > 0 else no_ref
    if SP is not None:
        SPi = _col(SP, i)
        EPi = _col(EP, i)
        init_sensing(B, L, SPi, EPi, Pi, 0.0)
        no_xel = np.empty((0, XE_SIZE + EO_SIZE))
        no_yl = np.empty((0, Y_BASE_SIZE + int(SPi[SP_NR])))
        j = run_steps(B, L, Qi, Pi, Pw, Ci, Rpi, Ei, Wi, G, 0, n_steps, log_every, work, X,
                      no_u, REF, no_flags, T, SPi, EPi, no_xel, no_yl, lqr=lqr,
                      command=command, gusts=gusts, metrics=metrics)
    else:
        j = run_steps(B, L, Qi, Pi, Pw, Ci, Rpi, Ei, Wi, G, 0, n_steps, log_every, work, X,
                      no_u, REF, no_flags, T, lqr=lqr, command=command, gusts=gusts,
                      metrics=metrics)
    s = L[L_SM]
    o_ev = L[L_EV]
    B[s + SM_TOUCHDOWN] = B[o_ev + EV_TOUCHDOWN]
    B[s + SM_T_TOUCHDOWN] = B[o_ev + EV_T_TOUCHDOWN]
    B[s + SM_VZ_TOUCHDOWN] = B[o_ev + EV_VZ_TOUCHDOWN]
    B[s + SM_LATCHED] = B[o_ev + EV_LATCHED]
    B[s + SM_T_LATCH] = B[o_ev + EV_T_LATCH]
    for k in range(B.shape[0]):
        B_all[k, i] = B[k]
    n_logged[i] = j


@njit(cache=True, parallel=True)
def batch_kernel(L, Q, x0, u0, cs0, P, C, Rp, E, W, G, n_steps, log_every, ov_tgt, ov_idx,
                 ov_op, ov_col, ov_val, fix_inertia, B_all, X_log, T_log, REF_log, n_logged,
                 SP=None, EP=None, lqr=None, command=None, gusts=None, metrics=None):
    """Every vehicle of the batch, in parallel over the cores (``lqr``/``command``/
    ``gusts``/``metrics``: :func:`plan_loop_options`)."""
    for i in prange(B_all.shape[1]):
        _fly_vehicle(i, L, Q, x0, u0, cs0, P, C, Rp, E, W, G, n_steps, log_every, ov_tgt,
                     ov_idx, ov_op, ov_col, ov_val, fix_inertia, B_all, X_log, T_log, REF_log,
                     n_logged, SP, EP, lqr, command, gusts, metrics)


# ---------------------------------------------------------------------------
@dataclass
class BatchPlan:
    """Everything a batch needs, validated, before anything is compiled or flown: the
    base packed arrays as ``[slot, vehicle]`` arrays (one column: shared by every
    vehicle; :mod:`copterlab.sim.layout`) and the override table (``ov_val`` is
    (n_columns, n))."""

    airframe: Airframe
    n: int
    names: tuple[str, ...]
    L: np.ndarray
    Q: np.ndarray
    x0: np.ndarray
    u0: np.ndarray
    cs0: np.ndarray
    P: np.ndarray
    C: np.ndarray
    Rp: np.ndarray
    E: np.ndarray
    W: np.ndarray
    G: np.ndarray
    n_steps: int
    log_every: int
    n_log: int
    ov_tgt: np.ndarray
    ov_idx: np.ndarray
    ov_op: np.ndarray
    ov_col: np.ndarray
    ov_val: np.ndarray
    fix_inertia: bool
    info: dict = field(default_factory=dict)
    SP: np.ndarray | None = None  # [slot, vehicle] sensor suites (None: ideal, the truth)
    EP: np.ndarray | None = None  # [slot, 1] the estimator

    @property
    def dt(self) -> float:
        """The physics step (s)."""
        return float(self.Q[Q_DT, 0])

    @property
    def nbytes(self) -> int:
        """Bytes held by the plan's arrays."""
        arrs = (self.x0, self.u0, self.P, self.C, self.cs0, self.Rp, self.E, self.W, self.G,
                self.Q, self.ov_tgt, self.ov_idx, self.ov_op, self.ov_col, self.ov_val)
        arrs += tuple(a for a in (self.SP, self.EP) if a is not None)
        return int(sum(a.nbytes for a in arrs))


def estimate_bytes(n: int, n_columns: int, n_bundle: int, n_states: int, n_log: int) -> int:
    """Memory a batch holds (bytes): override values (the caller's arrays, as floats,
    and the kernel's table), the final bundles (``n_bundle`` slots a vehicle: state,
    summary, events ...), rows logged, and the decimated logs (states and times) when
    asked for."""
    per = 8 * (2 * n_columns + n_bundle + 1) + 8 * n_log * (n_states + 1)
    return n * per


def available_memory_bytes() -> int:
    """Memory available to this process now (MemAvailable; physical memory if unknown)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - non-POSIX
        return 1 << 62


def _fmt_bytes(b: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB"):
        if b < 1000 or unit == "TB":
            return f"{b:.3g} {unit}"
        b /= 1000
    return f"{b:.3g} TB"  # pragma: no cover


def _check_values(name: str, v: np.ndarray, rule: str) -> None:
    if not np.all(np.isfinite(v)):
        raise InputError(f"overrides[{name!r}]: every value must be finite")
    if rule == "positive" and not np.all(v > 0):
        raise InputError(f"overrides[{name!r}]: every value must be > 0")
    if rule == "nonnegative" and not np.all(v >= 0):
        raise InputError(f"overrides[{name!r}]: every value must be >= 0")
    if rule == "seed" and not (np.all(v >= 0) and np.all(v == np.floor(v))
                               and np.all(v < 2.0**53)):
        raise InputError(f"overrides[{name!r}]: seeds must be whole numbers in [0, 2**53)")


def _validate(airframe: Airframe, n: object, overrides: dict | None, controller: str
              ) -> tuple[int, list[str], list[np.ndarray], dict]:
    """Check n and the overrides (names, shapes, values) before anything is compiled or
    allocated; returns n, the names, the value arrays and the entry table."""
    if isinstance(n, bool) or not isinstance(n, int | np.integer):
        raise InputError(f"n: must be a whole number of vehicles, got {n!r}")
    n = int(n)
    if n <= 0:
        raise InputError(f"n: must be >= 1 vehicle, got {n}")
    check_controller(controller, "controller")
    table = patch_table(airframe, controller)
    overrides = {} if overrides is None else overrides
    if not isinstance(overrides, dict):
        raise InputError("overrides: must be a dict of name -> array of length n")
    names, values = [], []
    for name, arr in overrides.items():
        if name not in table:
            import difflib

            close = difflib.get_close_matches(str(name), list(table), n=3, cutoff=0.5)
            hint = f" (did you mean {', '.join(close)}?)" if close else ""
            extra = (" (control.* overrides need the pid controller)"
                     if str(name).startswith("control.") and controller != "pid" else "")
            raise InputError(f"overrides: unknown name {name!r} for {airframe.name}{hint}"
                             f"{extra}; see copterlab.sim.batch.override_names")
        try:
            v = np.asarray(arr, dtype=float)
        except (TypeError, ValueError):
            raise InputError(f"overrides[{name!r}]: must be numbers") from None
        if v.ndim != 1 or v.shape[0] != n:
            raise InputError(f"overrides[{name!r}]: needs one value per vehicle (length {n}), "
                             f"got shape {v.shape}")
        _check_values(name, v, table[name][1])
        names.append(str(name))
        values.append(v)
    diag = [f"inertia_kg_m2.{k}.{k}" for k in range(3)]
    if any(d in names for d in diag):
        inertia = np.array(airframe.mass.inertia_kg_m2, dtype=float)
        I = np.broadcast_to(inertia, (n, 3, 3)).copy()
        for k, d in enumerate(diag):
            if d in names:
                I[:, k, k] = values[names.index(d)]
        m1 = I[:, 0, 0]
        m2 = m1 * I[:, 1, 1] - I[:, 0, 1] * I[:, 1, 0]
        m3 = np.linalg.det(I)
        bad = np.flatnonzero(~((m1 > 0) & (m2 > 0) & (m3 > 0)))
        if bad.size:
            raise InputError(f"overrides: the inertia of vehicle {int(bad[0])} is not positive "
                             "definite")
    return n, names, values, table


def plan_batch(airframe: Airframe, mission, *, n: int, overrides: dict | None = None,
               controller: str = "pid", dt: float = DEFAULT_DT, duration_s: float | None = None,
               wind=None, log_every: int | None = None,
               max_memory_bytes: int | None = None, sensing=None,
               sensor_seeds=None) -> BatchPlan:
    """Validate a batch and build its base arrays (the first half of :func:`simulate_batch`).

    ``mission``: a :class:`copterlab.missions.Mission` or a built-in mission name / TOML
    path, flown as :func:`copterlab.sim.flight.fly_mission` flies it (from rest on the
    gear, with its events and wind); or a packed reference array
    (:mod:`copterlab.missions.reference`, e.g. ``hold_reference``) flown from the hover
    trim at 1 m as :func:`copterlab.sim.closed_loop.simulate_closed_loop` does, for
    ``duration_s``. ``duration_s`` otherwise cuts a mission short.
    ``sensing`` (:func:`copterlab.sim.sensing.resolve_sensing`; None: the true state):
    every vehicle flies that board, vehicle ``i`` with the sensor noise of
    ``sensor_seeds[i]`` (default: ``i``).
    """
    n, names, values, table = _validate(airframe, n, overrides, controller)
    if sensing is not None:
        from copterlab.sim.sensing import check_mission_sensors

        if not isinstance(mission, np.ndarray):
            check_mission_sensors(sensing, getattr(mission, "name", str(mission)))
        seeds = np.arange(n) if sensor_seeds is None else np.asarray(sensor_seeds)
        if seeds.shape != (n,) or not np.all((seeds >= 0) & (seeds == np.floor(seeds))
                                             & (seeds < 2.0**53)):
            raise InputError(f"sensor_seeds: needs {n} whole numbers in [0, 2**53)")
    if log_every is not None and (isinstance(log_every, bool) or int(log_every) != log_every
                                  or log_every < 1):
        raise InputError(f"log_every: must be a whole number >= 1 or None, got {log_every!r}")
    if not (math.isfinite(dt) and 0 < dt <= 0.1):
        raise InputError(f"dt: must be in (0, 0.1] s, got {dt}")
    if duration_s is not None:
        if not (isinstance(duration_s, int | float) and math.isfinite(duration_s)
                and duration_s > 0):
            raise InputError(f"duration_s: must be a positive number of seconds, got "
                             f"{duration_s!r}")
        n_dur = int(round(duration_s / dt))
        if n_dur < 1 or abs(n_dur * dt - duration_s) > 1e-9 * max(1.0, duration_s):
            raise InputError(f"duration_s: {duration_s} s is not a whole number of dt = {dt} s "
                             "steps")
    is_reference = isinstance(mission, np.ndarray)
    if is_reference and duration_s is None:
        raise InputError("duration_s: needed to fly a packed reference")
    # memory: known before any setup work once the number of steps is
    nx = airframe.n_states
    cols = len(names)
    # the bundle's size is known before the controller is built
    n_sens = (0, 0)
    if sensing is not None:
        n_sens = sensing_sizes(sensing.pack(airframe, dt=dt)[0], nx)
    n_bundle = int(bundle_layout(nx, airframe.n_inputs,
                                 check_controller(controller).state_size(airframe),
                                 *n_sens)[L_TOTAL])
    limit = available_memory_bytes() if max_memory_bytes is None else int(max_memory_bytes)

    def n_log_of(n_steps: int) -> int:
        return 0 if log_every is None else (n_steps + log_every - 1) // log_every + 1

    def check_memory(n_steps: int) -> int:
        n_log = n_log_of(n_steps)
        need = estimate_bytes(n, cols, n_bundle, nx, n_log)
        if need > limit:
            what = (f" with logs every {log_every} steps ({n_log} rows a vehicle)"
                    if log_every is not None else "")
            raise InputError(f"simulate_batch: n = {n} vehicles{what} need about "
                             f"{_fmt_bytes(need)}, more than the {_fmt_bytes(limit)} available; "
                             "fly fewer vehicles" + (", log less often or not at all"
                                                     if log_every is not None else ""))
        return n_log

    if is_reference and duration_s is not None:
        check_memory(int(round(duration_s / dt)))
    elif log_every is None:
        check_memory(1)
    setup = _setup(airframe, mission, controller=controller, dt=dt, wind=wind,
                   duration_s=duration_s)
    n_log = check_memory(setup["n_steps"])
    tgt, idx, op, col = [], [], [], []
    for c, name in enumerate(names):
        for t, k, o in table[name][0]:
            tgt.append(t)
            idx.append(k)
            op.append(o)
            col.append(c)
    vals = np.empty((cols, n))
    for c, name in enumerate(names):
        v = values[c]
        vals[c] = mah_to_coulomb(v) if name == "propulsion.battery.capacity_mah" else v
    G = GuardLimits().packed()
    SP = EP = None
    if sensing is not None:
        SP, EP = sensing.pack_seeds(airframe, seeds, dt=dt,
                                    duration_s=setup["n_steps"] * dt)
    Q = loop_config(dt, setup["ctrl_every"], setup["delay"], summary=True,
                    sensors=0 if SP is None else 1,
                    estimator=0 if EP is None else int(EP[0, 0]))
    return BatchPlan(
        airframe=airframe, n=n, names=tuple(names),
        L=bundle_layout(nx, airframe.n_inputs, setup["cs0"].size, *n_sens), Q=_cols(Q),
        x0=_cols(setup["x0"]), u0=_cols(setup["u0"]), cs0=setup["cs0"], P=_cols(setup["P"]),
        C=_cols(setup["C"]), Rp=_cols(setup["Rp"]), E=_cols(setup["E"]),
        W=_cols(setup["W"]), G=G, n_steps=setup["n_steps"],
        log_every=1 if log_every is None else int(log_every),
        n_log=n_log, ov_tgt=np.array(tgt, dtype=np.int64), ov_idx=np.array(idx, dtype=np.int64),
        ov_op=np.array(op, dtype=np.int64), ov_col=np.array(col, dtype=np.int64), ov_val=vals,
        fix_inertia=any(nm.startswith("inertia_kg_m2.") for nm in names),
        info={k: v for k, v in setup.items() if k in ("mission", "controller", "wind")}
        | ({} if sensing is None else sensing.describe()), SP=SP, EP=EP)


def _cols(a: np.ndarray) -> np.ndarray:
    """A packed array as a one-column ``[slot, vehicle]`` array (shared by every vehicle)."""
    return np.ascontiguousarray(np.asarray(a, dtype=float).reshape(-1, 1))


def _setup(airframe: Airframe, mission, *, controller: str, dt: float, wind,
           duration_s: float | None) -> dict:
    """The base arrays of one vehicle: as fly_mission sets a mission up, or as
    simulate_closed_loop starts a packed reference."""
    from copterlab.dynamics import pack_params
    from copterlab.missions.wind import pack_wind
    from copterlab.trim import hover_trim

    trim = hover_trim(airframe)
    from copterlab.control.registry import build_controller

    ctrl = build_controller(airframe, controller, dt=dt, mode="position")
    P = pack_params(airframe)
    if isinstance(mission, np.ndarray):
        Rp = np.asarray(mission, dtype=float)
        x0 = trim.state(altitude_m=1.0)
        E = no_events()
        W = pack_wind(wind)
        n_steps = int(round(duration_s / dt))
        name = "reference"
    else:
        from copterlab.missions import compile_mission, load_mission
        from copterlab.sim.flight import ground_start_state, mission_events

        m = load_mission(mission) if isinstance(mission, str) else mission
        x0 = ground_start_state(airframe, trim)
        compiled = compile_mission(m, start_altitude_m=-x0[IDX_POS + 2], start_yaw_rad=0.0)
        Rp = compiled.Rp
        W = pack_wind(m.wind if wind is None else wind)
        E, duration = mission_events(airframe, m, compiled)
        n_steps = int(math.ceil(duration / dt))
        if duration_s is not None:
            n_steps = min(n_steps, int(round(duration_s / dt)))
        name = m.name
    return {"x0": np.ascontiguousarray(x0, dtype=float),
            "u0": np.ascontiguousarray(trim.inputs, dtype=float), "P": P,
            "C": np.ascontiguousarray(ctrl.params), "cs0": ctrl.state0.copy(),
            "Rp": np.ascontiguousarray(Rp), "E": E, "W": W, "n_steps": n_steps,
            "ctrl_every": ctrl.ctrl_every, "delay": ctrl.delay_samples, "mission": name,
            "controller": controller, "wind": None if wind is None else str(wind)}


def vehicle_arrays(plan: BatchPlan, i: int) -> LoopSetup:
    """Vehicle ``i``'s patched arrays as a single run's :class:`LoopSetup`:
    ``closed_loop_run(setup, new_bundle(setup), 0, plan.n_steps, log_every)`` ends in its
    batched final bundle."""
    def col(a):
        return _col(a, int(i))  # the kernel's own column rule

    P, C, W, x0 = col(plan.P), col(plan.C), col(plan.W), col(plan.x0)
    patch_vehicle(int(i), P, C, W, x0, plan.ov_tgt, plan.ov_idx, plan.ov_op, plan.ov_col,
                  plan.ov_val, plan.fix_inertia)
    return LoopSetup(x0=x0, u0=col(plan.u0), cs0=plan.cs0.copy(), P=P, C=C, Rp=col(plan.Rp),
                     E=col(plan.E), W=W, G=plan.G.copy(), Q=col(plan.Q), L=plan.L,
                     SP=None if plan.SP is None else col(plan.SP),
                     EP=None if plan.EP is None else col(plan.EP))


@dataclass
class BatchResult:
    """Per-vehicle results of :func:`simulate_batch` (arrays of length ``n``; SI units).

    ``summary`` holds the raw ``SM_*`` rows ((n, SM_SIZE)); the named arrays are views
    or conversions of it. Times of guard events are ``inf`` where they never happened.
    ``states`` ((n, n_log, n_states), NaN after a vehicle stopped) and ``log_time_s``
    exist only when a log was asked for.
    """

    n: int
    state_names: tuple[str, ...]
    overrides: dict[str, np.ndarray]
    summary: np.ndarray  # (n, SM_SIZE): a view of the bundles' summary rows
    x_end: np.ndarray  # (n, n_states): a view of the bundles' states
    n_logged: np.ndarray
    states: np.ndarray | None
    log_time_s: np.ndarray | None
    info: dict
    bundles: np.ndarray | None = None  # (bundle slots, n): every vehicle's final bundle
    layout: np.ndarray | None = None  # the bundle layout (L_* of copterlab.sim.layout)
    ref: np.ndarray | None = None  # (n, n_log, REF_SIZE) with run_plan(log_reference=True)

    def column(self, slot: int) -> np.ndarray:
        """Summary slot ``slot`` (an ``SM_*`` index of copterlab.sim.layout) of every
        vehicle, shape (n,): a view."""
        return self.summary[:, slot]

    @property
    def status(self) -> np.ndarray:
        """Per vehicle: "ok", "non-finite state", "landed", or the guard that stopped it
        ("flew away", "flipped", "crashed", "rotor over-speed")."""
        codes = self.summary[:, SM_STATUS].astype(np.int64)
        names = [STATUS_NAMES.get(int(c), "?") for c in codes]
        if self.bundles is not None:
            kinds = self.bundles[int(self.layout[L_GR]) + GR_KIND].astype(np.int64)
            names = [GUARD_NAMES[int(k)] if c == STATUS_GUARD else nm
                     for nm, c, k in zip(names, codes, kinds, strict=True)]
        return np.array(names)

    def metrics(self) -> dict[str, np.ndarray]:
        """Named per-vehicle metrics."""
        from copterlab.sim import layout as core

        S = self.summary
        steps = S[:, core.SM_STEPS]
        with np.errstate(invalid="ignore", divide="ignore"):
            rms = np.sqrt(S[:, core.SM_SUM_ALT_ERR2] / steps)
        out = {
            "steps": steps.astype(np.int64),
            "t_end_s": S[:, core.SM_T_END],
            "max_alt_error_m": S[:, core.SM_MAX_ALT_ERR],
            "rms_alt_error_m": rms,
            "max_pos_error_m": S[:, core.SM_MAX_POS_ERR],
            "final_pos_error_m": S[:, core.SM_FINAL_POS_ERR],
            "max_tilt_rad": np.arccos(np.clip(S[:, core.SM_MIN_COS_TILT], -1.0, 1.0)),
            "max_rotor_speed_ratio": S[:, core.SM_MAX_ROTOR_RATIO],
            "saturated_fraction": np.where(steps > 0, S[:, core.SM_SAT_STEPS]
                                           / np.maximum(steps, 1), 0.0),
            "t_flyaway_s": S[:, core.SM_T_FLYAWAY],
            "t_flip_s": S[:, core.SM_T_FLIP],
            "t_crash_s": S[:, core.SM_T_CRASH],
            "t_overspeed_s": S[:, core.SM_T_OVERSPEED],
            "touchdown": S[:, core.SM_TOUCHDOWN] > 0,
            "touchdown_time_s": np.where(S[:, core.SM_TOUCHDOWN] > 0,
                                         S[:, core.SM_T_TOUCHDOWN], np.nan),
            "touchdown_speed_m_s": np.where(S[:, core.SM_TOUCHDOWN] > 0,
                                            S[:, core.SM_VZ_TOUCHDOWN], np.nan),
            "low_battery_latched": S[:, core.SM_LATCHED] > 0,
        }
        if CHARGE_USED in self.state_names:
            out["battery_used_mah"] = coulomb_to_mah(
                self.x_end[:, self.state_names.index(CHARGE_USED)])
        return out

    def to_pandas(self):
        """One row per vehicle: its override values, then the metrics."""
        try:
            import pandas as pd
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise InputError("to_pandas needs pandas: pip install 'copterlab[pandas]'") from exc
        cols = {k: v for k, v in self.overrides.items()}
        cols["status"] = self.status
        cols.update(self.metrics())
        return pd.DataFrame(cols)

    @property
    def nbytes(self) -> int:
        """Bytes held by the result's arrays."""
        held = [self.bundles] if self.bundles is not None else [self.summary, self.x_end]
        arrs = [*held, self.n_logged, *self.overrides.values()]
        arrs += [a for a in (self.states, self.log_time_s, self.ref) if a is not None]
        return int(sum(a.nbytes for a in arrs))

    def aggregate(self) -> dict:
        """A JSON-ready overview: counts by status and guard, metric percentiles."""
        m = self.metrics()
        st = self.status
        out = {"n": self.n, "status": {s: int(np.sum(st == s)) for s in np.unique(st)},
               "guards": {g: int(np.sum(np.isfinite(m[f"t_{g}_s"])))
                          for g in ("flyaway", "flip", "crash", "overspeed")},
               **self.info}
        for k in ("max_alt_error_m", "rms_alt_error_m", "max_pos_error_m", "final_pos_error_m",
                  "max_tilt_rad", "touchdown_speed_m_s"):
            v = m[k][np.isfinite(m[k])]
            if v.size:
                out[k] = {"min": float(v.min()), "p50": float(np.median(v)),
                          "p95": float(np.percentile(v, 95)), "max": float(v.max())}
        return out


def simulate_batch(airframe: Airframe, mission, *, n: int,
                   overrides: dict[str, np.ndarray] | None = None, controller: str = "pid",
                   dt: float = DEFAULT_DT, duration_s: float | None = None, wind=None,
                   log_every: int | None = None, max_memory_bytes: int | None = None,
                   threads: int | None = None, sensing=None,
                   sensor_seeds=None) -> BatchResult:
    """Fly ``n`` vehicles — ``airframe`` with per-vehicle ``overrides`` (name → array of
    length ``n``; names in this module's docstring) — on ``mission``, in parallel.

    ``mission`` is a Mission, a built-in mission name or TOML path (flown from the
    ground like :func:`copterlab.sim.flight.fly_mission`; ``duration_s`` cuts it short),
    or a packed reference array flown from a 1 m hover for ``duration_s``. Returns
    per-vehicle summaries; ``log_every`` also keeps each vehicle's state every that many
    steps. Bad input — unknown names, arrays of the wrong length, ``n <= 0``, a request
    whose arrays would not fit in ``max_memory_bytes`` (default: the memory available)
    — raises :class:`copterlab.errors.InputError` before anything is compiled or
    allocated. ``threads`` caps the worker threads (default: numba's, one a core).
    ``sensing``/``sensor_seeds``: the flight board (:func:`plan_batch`).
    """
    import numba

    if threads is not None and (isinstance(threads, bool) or not isinstance(threads, int)
                                or not 1 <= threads <= numba.config.NUMBA_NUM_THREADS):
        raise InputError(f"threads: must be 1 … {numba.config.NUMBA_NUM_THREADS}, got "
                         f"{threads!r}")
    plan = plan_batch(airframe, mission, n=n, overrides=overrides, controller=controller,
                      dt=dt, duration_s=duration_s, wind=wind, log_every=log_every,
                      max_memory_bytes=max_memory_bytes, sensing=sensing,
                      sensor_seeds=sensor_seeds)
    return run_plan(plan, threads=threads,
                    overrides={k: np.asarray(v, dtype=float)
                               for k, v in (overrides or {}).items()})


def patched_loop_options(C: np.ndarray, W: np.ndarray, Q: np.ndarray, ov_tgt: np.ndarray,
                         ov_idx: np.ndarray) -> dict[str, bool | None]:
    """The compile-time loop options (:func:`copterlab.sim.stages.loop_options`) of
    vehicles flying the packed controllers ``C`` in the winds ``W``, configured by ``Q``
    (each one vehicle's, or ``[slot, vehicle]``) after the overrides ``ov_tgt``/``ov_idx``
    (:func:`patch_vehicle`'s): steady wind only when every wind is steady and no override
    sets a gust's duration or a turbulence intensity; every controller kind when an
    override sets the kind (no override name does)."""
    kinds = {float(k) for k in np.unique(np.atleast_1d(C[0]))}
    if np.any((ov_tgt == TGT_C) & (ov_idx == 0)):
        kinds |= {float(CTRL_LQR), float(CTRL_COMMAND)}
    if np.any((ov_tgt == TGT_W) & np.isin(ov_idx, (W_GUST_DUR, W_SIGMA_H, W_SIGMA_V))):
        W = np.array(W, dtype=float)
        W[W_SIGMA_H] = 1.0  # not steady: the loop keeps its gust and turbulence code
    return loop_options(sorted(kinds), W, Q)


def plan_loop_options(plan: BatchPlan) -> dict[str, bool | None]:
    """The batch's compile-time loop options (:func:`patched_loop_options`)."""
    return patched_loop_options(plan.C, plan.W, plan.Q, plan.ov_tgt, plan.ov_idx)


def run_plan(plan: BatchPlan, *, threads: int | None = None,
             overrides: dict[str, np.ndarray] | None = None,
             log_reference: bool = False) -> BatchResult:
    """Fly a validated :class:`BatchPlan` (the second half of :func:`simulate_batch`);
    with ``log_reference`` (and a log) the held reference is logged beside the states
    (``BatchResult.ref``, (n, n_log, REF_SIZE))."""
    import numba

    n, nx = plan.n, plan.x0.shape[0]
    B_all = np.empty((int(plan.L[L_TOTAL]), n))  # [slot, vehicle]
    n_logged = np.zeros(n, dtype=np.int64)
    if plan.n_log > 0:
        X_log = np.full((n, plan.n_log, nx), np.nan)
        T_log = np.full((n, plan.n_log), np.nan)
    else:
        X_log = np.empty((0, 0, nx))
        T_log = np.empty((0, 0))
    if plan.n_log > 0 and log_reference:
        REF_log = np.full((n, plan.n_log, REF_SIZE), np.nan)
    else:
        REF_log = np.empty((0, 0, REF_SIZE))
    old = numba.get_num_threads()
    if threads is not None:
        numba.set_num_threads(threads)
    try:
        t0 = time.perf_counter()
        batch_kernel(plan.L, plan.Q, plan.x0, plan.u0, plan.cs0, plan.P, plan.C, plan.Rp,
                     plan.E, plan.W, plan.G, plan.n_steps, plan.log_every, plan.ov_tgt,
                     plan.ov_idx, plan.ov_op, plan.ov_col, plan.ov_val, plan.fix_inertia,
                     B_all, X_log, T_log, REF_log, n_logged, plan.SP, plan.EP,
                     **plan_loop_options(plan))
        wall = time.perf_counter() - t0
        used = numba.get_num_threads()
    finally:
        numba.set_num_threads(old)
    o_sm, o_x = int(plan.L[L_SM]), int(plan.L[L_X])
    S = B_all[o_sm : o_sm + SM_SIZE].T
    steps = float(S[:, SM_STEPS].sum())
    info = {**plan.info, "airframe": plan.airframe.name, "dt_s": plan.dt,
            "n_steps": plan.n_steps, "threads": used, "wall_s": wall, "vehicle_steps": steps,
            "vehicle_steps_per_s": steps / wall if wall > 0 else math.inf}
    if overrides is None:
        overrides = {nm: plan.ov_val[c].copy() for c, nm in enumerate(plan.names)}
    return BatchResult(n=n, state_names=plan.airframe.state_names, overrides=overrides,
                       summary=S, x_end=B_all[o_x : o_x + nx].T, n_logged=n_logged,
                       states=X_log if plan.n_log > 0 else None,
                       log_time_s=T_log if plan.n_log > 0 else None, info=info,
                       bundles=B_all, layout=plan.L,
                       ref=REF_log if REF_log.shape[0] > 0 else None)
