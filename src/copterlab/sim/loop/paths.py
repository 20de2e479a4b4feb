"""The parameter-path registry (layer 8): every parameter a study can vary, by its
dotted path, and how a batch patches it per vehicle.

:func:`parameter_paths` lists every numeric parameter of an airframe and its
controller gains under the user's spelling (``mass_kg``, ``rotors.3.thrust_coeff``,
``servos.tail.rate_max_rad_s``, ``control.rate.roll.kp``,
``propulsion.battery.capacity_mah`` ...); :func:`apply_parameters` sets them on the
(airframe, gains) pair, validated when the airframe is built. :func:`patch_table`
is derived from the same list: the paths a batch can patch in the packed arrays in
place, each at the slots its packer (:func:`copterlab.dynamics.pack_params`, the
cascade's) writes it to, plus the batch-only names (thrust/torque scales, the
controller's mass estimate, initial-state offsets, wind); one vocabulary, so a name
means one parameter in a study and in a batch (:mod:`copterlab.sim.loop.batch_patch`
applies it).
"""

from __future__ import annotations

import dataclasses
import difflib
from collections.abc import Callable, Iterable
from typing import NamedTuple

import numpy as np

from copterlab.airframe.model import IDX_POS, IDX_VEL, Airframe
from copterlab.control.cascade import C_ATT_KP, C_MASS, C_PID, C_POS_KP
from copterlab.control.pid import (
    PID_KD,
    PID_KD_NEG,
    PID_KI,
    PID_KI_NEG,
    PID_KP,
    PID_KP_NEG,
    PID_SIZE,
)
from copterlab.dynamics import (
    P_CAPACITY_C,
    P_GLOBAL_SIZE,
    P_INERTIA,
    P_MASS,
    R_B,
    R_K,
    ROTOR_STRIDE,
)
from copterlab.errors import InputError
from copterlab.missions.wind import W_CONST, W_SEED, W_SIGMA_H, W_SIGMA_V
from copterlab.units import mah_to_coulomb

_ALIASES = {"rate_rad_s": "rate_max_rad_s"}


def _numeric_leaves(obj, prefix: str) -> Iterable[tuple[str, float]]:
    if isinstance(obj, bool) or obj is None:
        return
    if isinstance(obj, int | float):
        yield prefix, float(obj)
    elif dataclasses.is_dataclass(obj):
        for f in dataclasses.fields(obj):
            if f.name in ("file", "source", "name", "description"):
                continue
            yield from _numeric_leaves(getattr(obj, f.name), f"{prefix}.{f.name}" if prefix
                                       else f.name)
    elif isinstance(obj, tuple):
        for i, v in enumerate(obj):
            yield from _numeric_leaves(v, f"{prefix}.{i}")


def _public_path(path: str, airframe) -> str:
    """Internal (0-based, dataclass) path → the user's spelling (rotors from 1, servos by
    name, inertia rows)."""
    parts = path.split(".")
    if parts[0] == "rotors" and len(parts) > 1:
        parts[1] = str(int(parts[1]) + 1)
    if parts[0] == "servos" and len(parts) > 1:
        parts[1] = airframe.servos[int(parts[1])].name
    if parts[0] == "mass" and len(parts) > 1:
        parts = parts[1:]
    return ".".join(parts)


def parameter_paths(airframe) -> dict[str, float]:
    """Every numeric parameter of the airframe and the controller gains, by dotted path."""
    from copterlab.control.config import load_gains

    # a whole-tensor scale keeps the inertia physical (independent ±20 % on the diagonal
    # can break the triangle inequality, which the airframe rules reject)
    out = {"inertia_scale": 1.0}
    for p, v in _numeric_leaves(airframe, ""):
        if p.startswith(("components", "contact.points_m")):
            continue
        out[_public_path(p, airframe)] = v
    for p, v in _numeric_leaves(load_gains(airframe), ""):
        out["control." + _gain_public(p)] = v
    return out


_GAIN_AXES = {"rate": ("roll", "pitch", "yaw"), "vel": ("north", "east", "down")}


def _gain_public(p: str) -> str:
    parts = p.split(".")
    if parts[0] in _GAIN_AXES and len(parts) > 1 and parts[1].isdigit():
        parts[1] = _GAIN_AXES[parts[0]][int(parts[1])]
    return ".".join(parts)


def _resolve(path: str, airframe) -> str:
    path = ".".join(_ALIASES.get(p, p) for p in path.split("."))
    valid = parameter_paths(airframe)
    if path not in valid:
        close = difflib.get_close_matches(path, list(valid), n=3, cutoff=0.5)
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        raise InputError(f"--vary: unknown parameter {path!r}{hint}")
    return path


def _set_dataclass(obj, parts: list[str], value: float):
    head, rest = parts[0], parts[1:]
    if isinstance(obj, tuple):
        i = int(head)
        new = value if not rest else _set_dataclass(obj[i], rest, value)
        return (*obj[:i], new, *obj[i + 1 :])
    cur = getattr(obj, head)
    new = (type(cur)(value) if isinstance(cur, int | float) and not rest
           else _set_dataclass(cur, rest, value))
    return dataclasses.replace(obj, **{head: new})


def apply_parameters(airframe, gains, values: dict[str, float]):
    """(airframe, gains) with the dotted-path ``values`` applied (validated on build)."""
    for path, v in values.items():
        if path == "inertia_scale":
            inertia = tuple(tuple(float(v) * x for x in row)
                            for row in airframe.mass.inertia_kg_m2)
            airframe = dataclasses.replace(
                airframe, mass=dataclasses.replace(airframe.mass, inertia_kg_m2=inertia))
            continue
        parts = path.split(".")
        if parts[0] == "control":
            internal = parts[1:]
            if internal[0] in _GAIN_AXES and len(internal) > 1 and not internal[1].isdigit():
                internal[1] = str(_GAIN_AXES[internal[0]].index(internal[1]))
            gains = _set_dataclass(gains, internal, v)
            continue
        if parts[0] == "rotors":
            parts[1] = str(int(parts[1]) - 1)
        elif parts[0] == "servos":
            parts[1] = str([s.name for s in airframe.servos].index(parts[1]))
        elif parts[0] in ("mass_kg", "inertia_kg_m2", "com_m"):
            parts = ["mass", *parts]
        if parts[:2] == ["mass", "inertia_kg_m2"]:
            # keep the inertia symmetric: set the mirrored entry too
            i, j = int(parts[2]), int(parts[3])
            airframe = _set_dataclass(airframe, parts, v)
            if i != j:
                airframe = _set_dataclass(airframe, ["mass", "inertia_kg_m2", str(j), str(i)], v)
            continue
        airframe = _set_dataclass(airframe, parts, v)
    return airframe, gains



# where an override entry writes, and how
TGT_P = 0  # plant parameters (copterlab.dynamics.pack_params)
TGT_C = 1  # controller parameters (copterlab.control.config.pack_cascade)
TGT_W = 2  # wind parameters (copterlab.missions.wind.pack_wind)
TGT_X0 = 3  # initial state
OP_SET = 0
OP_SCALE = 1
OP_ADD = 2


class Patch(NamedTuple):
    """How a batch patches one name per vehicle: the slots it writes (``entries``:
    ``(target, index, op)``), the rule its values obey (``positive``, ``nonnegative``,
    ``finite``, ``seed``) and the conversion from the user's unit to the slot's
    (``to_slot``, the packer's own; None: the same unit)."""

    entries: list[tuple[int, int, int]]
    rule: str
    to_slot: Callable[[np.ndarray], np.ndarray] | None = None


_PID_SLOTS = {"kp": (PID_KP, PID_KP_NEG), "ki": (PID_KI, PID_KI_NEG), "kd": (PID_KD, PID_KD_NEG)}
_PID_FIRST = {"vel": 0, "rate": 3}  # the cascade's PID blocks: velocity N/E/D, rate p/q/r
_X0 = {"pos_n_m": IDX_POS, "pos_e_m": IDX_POS + 1, "pos_d_m": IDX_POS + 2,
       "vel_n_m_s": IDX_VEL, "vel_e_m_s": IDX_VEL + 1, "vel_d_m_s": IDX_VEL + 2}


def _path_patch(path: str, controller: str) -> Patch | None:
    """The patch of the parameter path ``path`` (a key of :func:`parameter_paths`), in the
    slots :func:`copterlab.dynamics.pack_params` (or the cascade's packer) writes it to;
    None where the batch cannot patch it in place (a value that other slots derive from,
    other than the inverse inertia: copterlab.sim.loop.batch_patch)."""
    parts = path.split(".")
    if path == "mass_kg":
        return Patch([(TGT_P, P_MASS, OP_SET)], "positive")
    if path == "inertia_scale":  # apply_parameters' whole-tensor factor
        return Patch([(TGT_P, P_INERTIA + j, OP_SCALE) for j in range(9)], "positive")
    if parts[0] == "inertia_kg_m2" and parts[1] == parts[2]:
        return Patch([(TGT_P, P_INERTIA + 4 * int(parts[1]), OP_SET)], "positive")
    if parts[0] == "rotors" and parts[2:] == ["thrust_coeff"]:
        o = P_GLOBAL_SIZE + (int(parts[1]) - 1) * ROTOR_STRIDE
        return Patch([(TGT_P, o + R_K, OP_SET)], "positive")
    if path == "propulsion.battery.capacity_mah":
        return Patch([(TGT_P, P_CAPACITY_C, OP_SET)], "positive", mah_to_coulomb)
    if parts[0] != "control" or controller != "pid":
        return None
    if parts[1] in ("pos_kp", "att_kp") and len(parts) == 3:
        first = C_POS_KP if parts[1] == "pos_kp" else C_ATT_KP
        return Patch([(TGT_C, first + int(parts[2]), OP_SET)], "nonnegative")
    if parts[1] in _PID_FIRST and len(parts) == 4 and parts[3] in _PID_SLOTS:
        axis = _GAIN_AXES[parts[1]].index(parts[2])
        base = C_PID + (_PID_FIRST[parts[1]] + axis) * PID_SIZE
        return Patch([(TGT_C, base + s, OP_SET) for s in _PID_SLOTS[parts[3]]], "nonnegative")
    return None


def patch_table(airframe: Airframe, controller: str) -> dict[str, Patch]:
    """Every name a batch patches per vehicle → its :class:`Patch`.

    The parameter names are :func:`parameter_paths`' own (those a batch can patch in
    place, :func:`_path_patch`), so a name means one parameter in a study and in a
    batch; then the batch-only names: factors on every rotor's coefficients, the
    controller's mass estimate, initial-state offsets and the wind."""
    out = {path: p for path in parameter_paths(airframe)
           if (p := _path_patch(path, controller)) is not None}
    rot = [P_GLOBAL_SIZE + i * ROTOR_STRIDE for i in range(airframe.n_rotors)]
    out["thrust_coeff_scale"] = Patch([(TGT_P, o + R_K, OP_SCALE) for o in rot], "positive")
    out["torque_coeff_scale"] = Patch([(TGT_P, o + R_B, OP_SCALE) for o in rot], "positive")
    if controller == "pid":
        out["control.mass_kg"] = Patch([(TGT_C, C_MASS, OP_SET)], "positive")
    for name, idx in _X0.items():
        out[f"x0_offset.{name}"] = Patch([(TGT_X0, idx, OP_ADD)], "finite")
    out["wind.seed"] = Patch([(TGT_W, W_SEED, OP_SET)], "seed")
    for k in range(3):
        out[f"wind.constant_ned_m_s.{k}"] = Patch([(TGT_W, W_CONST + k, OP_SET)], "finite")
    out["wind.sigma_horizontal_m_s"] = Patch([(TGT_W, W_SIGMA_H, OP_SET)], "nonnegative")
    out["wind.sigma_vertical_m_s"] = Patch([(TGT_W, W_SIGMA_V, OP_SET)], "nonnegative")
    return out
