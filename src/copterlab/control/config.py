"""Controller gain files (TOML) and packing of the cascade's parameters (layer 6).

Gains ship per preset in ``copterlab/control/gains/<preset>.toml``
(``default.toml`` otherwise); the format is in docs/control.md. The rate
loop's PID outputs angular acceleration (rad/s²) and the velocity loop's
outputs acceleration (m/s²), so the gains do not depend on mass or inertia;
the controller multiplies by its own mass and inertia estimates.
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path

import numpy as np

from copterlab.airframe.model import Airframe
from copterlab.allocation import pack_allocation
from copterlab.control.cascade import (
    C_ATT_I_ERR,
    C_ATT_KI,
    C_ATT_KP,
    C_BREAK,
    C_G,
    C_HTE,
    C_I0,
    C_INERTIA,
    C_KIND,
    C_KT,
    C_MASS,
    C_MODE,
    C_NR,
    C_NS,
    C_PID,
    C_POS_KP,
    C_RATE_MAX,
    C_RM,
    C_ROTOR_B,
    C_THROTTLE,
    C_TILT_MAX,
    C_VEL_MAX_XY,
    C_VEL_MAX_Z,
    CTRL_CASCADE,
    MODE_ATTITUDE,
    MODE_POSITION,
)
from copterlab.control.hte import (
    HP_SIZE,
    HoverThrustConfig,
    hte_from_dict,
    hte_to_toml,
    pack_hte,
)
from copterlab.control.pid import PID_SIZE, PIDGains, pack_pid
from copterlab.errors import InputError
from copterlab.propulsion import torque_constant
from copterlab.tomltable import read_named_or_path
from copterlab.units import G0


@dataclass(frozen=True)
class CascadeGains:
    """Gains and limits of the cascaded controller (SI units; loops run at ``rate_hz``)."""

    pos_kp: tuple[float, float, float]
    vel: tuple[PIDGains, PIDGains, PIDGains]  # north, east, down
    att_kp: tuple[float, float, float]  # roll, pitch, yaw
    rate: tuple[PIDGains, PIDGains, PIDGains]  # p, q, r
    att_ki: tuple[float, float, float] = (0.0, 0.0, 0.0)  # 1/s², roll, pitch, yaw
    att_i_error_rad: float = math.inf  # the attitude integrator fades out over this error
    vel_max_xy_m_s: float = 3.0
    vel_max_z_m_s: float = 2.0
    tilt_max_rad: float = math.radians(35.0)
    rate_max_rad_s: tuple[float, float, float] = (6.0, 6.0, 3.0)
    rate_hz: float = 500.0
    delay_samples: int = 0
    source: str = ""
    # the hover-thrust estimator (control/hte.py), both controllers
    hover_thrust: HoverThrustConfig = HoverThrustConfig()


_PID_KEYS = {"kp", "ki", "kd", "kp_neg", "ki_neg", "kd_neg", "setpoint_weight_p",
             "setpoint_weight_d", "derivative_filter_s", "out_limit", "anti_windup",
             "backcalc_gain"}


def _pid_from(tbl: dict, key: str, file: str) -> PIDGains:
    unknown = set(tbl) - _PID_KEYS
    if unknown:
        raise InputError(f"{file}: {key}.{sorted(unknown)[0]}: unknown key")
    if "kp" not in tbl:
        raise InputError(f"{file}: {key}.kp: missing required value")
    vals = {}
    for k, v in tbl.items():
        if k == "anti_windup":
            if v not in ("clamp", "backcalc"):
                raise InputError(f"{file}: {key}.anti_windup: must be 'clamp' or 'backcalc'")
            vals[k] = v
            continue
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise InputError(f"{file}: {key}.{k}: must be a finite number")
        if v < 0:
            raise InputError(f"{file}: {key}.{k}: must be >= 0")
        vals[k] = float(v)
    lim = vals.pop("out_limit", math.inf)
    return PIDGains(out_min=-lim, out_max=lim, **vals)


def _vec3(tbl: dict, key: str, file: str, default=None) -> tuple[float, float, float]:
    v = tbl.get(key.rsplit(".", 1)[-1], default)
    if v is None:
        raise InputError(f"{file}: {key}: missing required value")
    if isinstance(v, int | float):
        v = [v, v, v]
    if (not isinstance(v, list) or len(v) != 3
            or not all(isinstance(a, int | float) and math.isfinite(a) and a >= 0 for a in v)):
        raise InputError(f"{file}: {key}: must be three finite numbers >= 0")
    return (float(v[0]), float(v[1]), float(v[2]))


def gains_from_dict(d: dict, *, file: str = "<gains>") -> CascadeGains:
    """Cascade gains from a parsed gains TOML file (as :func:`load_gains` reads); defaults
    rate_hz 500 Hz, no delay, tilt_max 35°, velocity limits 3 m/s (xy) and 2 m/s (z). An
    unknown, missing or out-of-range key raises InputError naming ``file`` and the key."""
    top = {"source", "rate_hz", "delay_samples", "position", "velocity", "attitude", "rate",
           "hover_thrust"}
    unknown = set(d) - top
    if unknown:
        raise InputError(f"{file}: {sorted(unknown)[0]}: unknown key")
    for sect in ("position", "velocity", "attitude", "rate"):
        if sect not in d:
            raise InputError(f"{file}: {sect}: missing required table")
    pos = d["position"]
    vel = d["velocity"]
    att = d["attitude"]
    rate = d["rate"]
    for name, tbl, keys in (("position", pos, {"kp", "vel_max_xy_m_s", "vel_max_z_m_s"}),
                            ("velocity", vel, {"horizontal", "vertical"}),
                            ("attitude", att, {"kp", "ki", "i_error_deg", "tilt_max_deg"}),
                            ("rate", rate, {"roll", "pitch", "yaw", "rate_max_rad_s"})):
        bad = set(tbl) - keys
        if bad:
            raise InputError(f"{file}: {name}.{sorted(bad)[0]}: unknown key")
    for sect, tbl, keys in (("velocity", vel, ("horizontal", "vertical")),
                            ("rate", rate, ("roll", "pitch", "yaw"))):
        for k in keys:
            if k not in tbl:
                raise InputError(f"{file}: {sect}.{k}: missing required table")
    vh = _pid_from(vel["horizontal"], "velocity.horizontal", file)
    vv = _pid_from(vel["vertical"], "velocity.vertical", file)
    rate_hz = d.get("rate_hz", 500.0)
    if not isinstance(rate_hz, int | float) or not (0 < rate_hz <= 10000):
        raise InputError(f"{file}: rate_hz: must be in (0, 10000] Hz")
    delay = d.get("delay_samples", 0)
    if not isinstance(delay, int) or delay not in (0, 1):
        raise InputError(f"{file}: delay_samples: must be 0 or 1")
    tilt = att.get("tilt_max_deg", 35.0)
    if not isinstance(tilt, int | float) or not (0 < tilt < 90):
        raise InputError(f"{file}: attitude.tilt_max_deg: must be in (0, 90) degrees")
    i_err = att.get("i_error_deg", math.inf)
    if isinstance(i_err, bool) or not isinstance(i_err, int | float) or not i_err > 0:
        raise InputError(f"{file}: attitude.i_error_deg: must be a number > 0 (degrees)")
    vmax = {}
    for k, default in (("vel_max_xy_m_s", 3.0), ("vel_max_z_m_s", 2.0)):
        v = pos.get(k, default)
        if isinstance(v, bool) or not isinstance(v, int | float) or not 0 < v < math.inf:
            raise InputError(f"{file}: position.{k}: must be a finite number > 0")
        vmax[k] = float(v)
    return CascadeGains(
        pos_kp=_vec3(pos, "position.kp", file),
        vel=(vh, vh, vv),
        att_kp=_vec3(att, "attitude.kp", file),
        att_ki=_vec3(att, "attitude.ki", file, default=[0.0, 0.0, 0.0]),
        att_i_error_rad=math.radians(i_err),
        rate=tuple(_pid_from(rate[a], f"rate.{a}", file) for a in ("roll", "pitch", "yaw")),
        vel_max_xy_m_s=vmax["vel_max_xy_m_s"],
        vel_max_z_m_s=vmax["vel_max_z_m_s"],
        tilt_max_rad=math.radians(tilt),
        rate_max_rad_s=_vec3(rate, "rate.rate_max_rad_s", file, default=[6.0, 6.0, 3.0]),
        rate_hz=float(rate_hz),
        delay_samples=delay,
        source=str(d.get("source", "")),
        hover_thrust=hte_from_dict(d.get("hover_thrust", {}), file=file),
    )


def gains_preset(name: str) -> str:
    """The shipped gains file's stem for the preset ``name``: ``gains/aliases.toml`` maps a
    preset that flies another preset's gains (the same vehicle) to that preset's file;
    any other name is its own."""
    text = (resources.files("copterlab.control") / "gains" / "aliases.toml").read_text()
    alias = tomllib.loads(text).get(name, name)
    return alias if isinstance(alias, str) else name


def load_gains(airframe: Airframe | str, path: str | Path | None = None) -> CascadeGains:
    """Gains from ``path``, else the shipped file for the airframe's preset name (or the
    preset ``gains/aliases.toml`` maps it to), else ``default.toml``."""
    if path is not None:
        p = Path(path)
        if not p.is_file():  # (a folder, a FIFO or a device is not read either)
            rule = "not a regular file" if p.exists() else "no such file"
            raise InputError(f"--gains: {p}: {rule}")

        def error(key: str, rule: str, *, file: str) -> InputError:
            return InputError(f"--gains: {file}: {rule}")

        # the airframe and mission files' reader: not UTF-8, unreadable, a bad path
        text, file, _ = read_named_or_path(p, lambda name: Path(name), error)
    else:
        name = airframe if isinstance(airframe, str) else airframe.name
        pkg = resources.files("copterlab.control") / "gains"
        f = pkg / f"{gains_preset(name)}.toml"
        if not f.is_file():
            f = pkg / "default.toml"
        text, file = f.read_text(), f"gains/{f.name}"
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{file}: toml: {exc}") from None
    return gains_from_dict(d, file=file)


def _toml_str(s: str) -> str:
    # a JSON string is a TOML basic string (same escapes, \uXXXX for control characters)
    return json.dumps(s, ensure_ascii=False)


def _pid_toml(name: str, g: PIDGains) -> list[str]:
    out = [f"[{name}]", f"kp = {g.kp!r}"]
    for key, val, skip in (("ki", g.ki, 0.0), ("kd", g.kd, 0.0), ("kp_neg", g.kp_neg, None),
                           ("ki_neg", g.ki_neg, None), ("kd_neg", g.kd_neg, None),
                           ("setpoint_weight_p", g.setpoint_weight_p, 1.0),
                           ("setpoint_weight_d", g.setpoint_weight_d, 0.0),
                           ("derivative_filter_s", g.derivative_filter_s, 0.0),
                           ("backcalc_gain", g.backcalc_gain, 0.0)):
        if val is not None and val != skip:
            out.append(f"{key} = {float(val)!r}")
    if math.isfinite(g.out_max):
        if g.out_min != -g.out_max:
            raise InputError(f"{name}: out_min must be -out_max to be written (out_limit)")
        out.append(f"out_limit = {float(g.out_max)!r}")
    if g.anti_windup != "clamp":
        out.append(f'anti_windup = "{g.anti_windup}"')
    return out + [""]


def gains_to_toml(gains: CascadeGains, *, header: tuple[str, ...] = ()) -> str:
    """The text of a gains file (docs/control.md) that :func:`load_gains` reads back to
    ``gains``; ``header`` lines become ``#`` comments."""
    if gains.vel[0] != gains.vel[1]:
        raise InputError("velocity: north and east PIDs differ; a gains file has one "
                         "[velocity.horizontal] table")
    lines = [f"# {h}" for h in header]
    lines += [f"source = {_toml_str(gains.source)}", f"rate_hz = {gains.rate_hz!r}",
              f"delay_samples = {gains.delay_samples}", "",
              "[position]", f"kp = {[float(k) for k in gains.pos_kp]!r}",
              f"vel_max_xy_m_s = {gains.vel_max_xy_m_s!r}",
              f"vel_max_z_m_s = {gains.vel_max_z_m_s!r}", ""]
    lines += _pid_toml("velocity.horizontal", gains.vel[0])
    lines += _pid_toml("velocity.vertical", gains.vel[2])
    lines += ["[attitude]", f"kp = {[float(k) for k in gains.att_kp]!r}",
              *([f"ki = {[float(k) for k in gains.att_ki]!r}"] if any(gains.att_ki) else []),
              *([f"i_error_deg = {math.degrees(gains.att_i_error_rad)!r}"]
                if math.isfinite(gains.att_i_error_rad) else []),
              f"tilt_max_deg = {math.degrees(gains.tilt_max_rad)!r}", "",
              "[rate]", f"rate_max_rad_s = {[float(k) for k in gains.rate_max_rad_s]!r}", ""]
    for axis, g in zip(("roll", "pitch", "yaw"), gains.rate, strict=True):
        lines += _pid_toml(f"rate.{axis}", g)
    lines += hte_to_toml(gains.hover_thrust)
    return "\n".join(lines)


def controller_dt(gains: CascadeGains, physics_dt: float) -> tuple[float, int]:
    """(controller sample time, physics steps per controller sample); the controller
    rate must divide the physics rate."""
    ratio = 1.0 / (gains.rate_hz * physics_dt)
    n = int(round(ratio))
    if n < 1 or abs(ratio - n) > 1e-9:
        raise InputError(f"rate_hz: the controller rate {gains.rate_hz:g} Hz must divide the "
                         f"physics rate {1 / physics_dt:g} Hz")
    return n * physics_dt, n


def pack_cascade(airframe: Airframe, gains: CascadeGains, *, physics_dt: float,
                 mode: str = "position", mass_kg: float | None = None,
                 inertia_kg_m2: np.ndarray | None = None) -> np.ndarray:
    """Packed cascade parameters. ``mass_kg``/``inertia_kg_m2`` override the
    controller's model of the vehicle (default: the airframe's own)."""
    dt_c, _ = controller_dt(gains, physics_dt)
    A = pack_allocation(airframe)
    nr = airframe.n_rotors
    C = np.zeros(C_ROTOR_B + nr + A.size)
    C[C_KIND] = CTRL_CASCADE
    C[C_BREAK] = -1
    if mode not in ("position", "attitude"):
        raise InputError(f"mode: must be 'position' or 'attitude', got {mode!r}")
    C[C_MODE] = MODE_POSITION if mode == "position" else MODE_ATTITUDE
    C[C_MASS] = airframe.mass_kg if mass_kg is None else mass_kg
    C[C_G] = G0
    inertia = np.array(airframe.mass.inertia_kg_m2 if inertia_kg_m2 is None else inertia_kg_m2,
                       dtype=float)
    C[C_INERTIA : C_INERTIA + 9] = inertia.ravel()
    C[C_POS_KP : C_POS_KP + 3] = gains.pos_kp
    C[C_ATT_KP : C_ATT_KP + 3] = gains.att_kp
    # the attitude integrator flies in attitude mode only (the attitude held by the
    # reference, as a pilot's angle mode): in position mode the velocity loop's integrator
    # takes the slowly varying moment out, and the loop margins keep the P attitude loop's
    if mode == "attitude":
        C[C_ATT_KI : C_ATT_KI + 3] = gains.att_ki
    C[C_ATT_I_ERR] = gains.att_i_error_rad
    C[C_VEL_MAX_XY] = gains.vel_max_xy_m_s
    C[C_VEL_MAX_Z] = gains.vel_max_z_m_s
    C[C_TILT_MAX] = gains.tilt_max_rad
    C[C_RATE_MAX : C_RATE_MAX + 3] = gains.rate_max_rad_s
    C[C_NR] = nr
    C[C_NS] = airframe.n_servos
    prop = airframe.propulsion
    if prop is not None:
        C[C_THROTTLE] = 1.0
        C[C_KT] = torque_constant(prop.motor.kv_rpm_per_v)
        C[C_RM] = prop.motor.resistance_ohm
        C[C_I0] = prop.motor.no_load_current_a
    for k, g in enumerate((*gains.vel, *gains.rate)):
        C[C_PID + k * PID_SIZE : C_PID + (k + 1) * PID_SIZE] = pack_pid(g, dt_c)
    C[C_HTE : C_HTE + HP_SIZE] = pack_hte(gains.hover_thrust, C[C_MASS] * G0, dt_c, G0)
    C[C_ROTOR_B : C_ROTOR_B + nr] = [r.torque_coeff for r in airframe.rotors]
    C[C_ROTOR_B + nr :] = A
    return C


def with_rate_gain(gains: CascadeGains, axis: int, **changes) -> CascadeGains:
    """Copy of ``gains`` with fields of one rate-loop PID replaced (tuning)."""
    rate = list(gains.rate)
    rate[axis] = replace(rate[axis], **changes)
    return replace(gains, rate=tuple(rate))
