"""Which ArduPilot output drives which actuator, and how its PWM is read (layer 10).

The output table (:class:`OutputMap`) has one row per actuator of the airframe:

* a rotor: ArduPilot output ``channel`` (1-based, SERVOn), and the ESC's calibration
  range: throttle ``(pwm − pwm_min)/(pwm_max − pwm_min)`` clamped to 0..1 (a PWM of 0,
  an output ArduPilot does not drive, is 0). An airframe without propulsion data takes
  that fraction of the rotor's maximum speed as its speed command (thrust ∝ Ω²: the
  fraction δ of ``T = k Ω_max² δ²``, as ``copterlab params export`` linearises it);
* a servo: the channel, its PWM range and ``pwm_trim``: pwm_min..pwm_max spans the
  servo's travel, ``pwm_trim`` is the middle of the travel, and PWM above trim tilts the
  rotor's thrust towards −y (the left) — a positive, clockwise yaw on a tricopter, as
  ArduPilot's AP_MotorsTri expects with SERVO7_REVERSED = 0; ``reversed`` flips it.

:func:`default_map` derives ArduPilot's standard wiring from the airframe: a
tricopter's right, left and rear motors on outputs 1, 2 and 4 and the tail servo on 7
(AP_MotorsTri); a quad's motors in ArduPilot's order for the FRAME_TYPE that fits it
(X, plus or H, AP_MotorsMatrix), matched by azimuth and spin as the parameter exporter
does. :func:`load_map` reads a ``--map`` TOML file of ``[[output]]`` rows instead.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from copterlab.airframe.model import Airframe
from copterlab.errors import InputError
from copterlab.tomltable import TomlTable

PWM_MIN_US = 1000
PWM_MAX_US = 2000
PWM_TRIM_US = 1500
MAX_CHANNELS = 32

# packed row of the map (one per actuator input, in the airframe's input order)
PM_CHANNEL = 0  # 0-based output
PM_KIND = 1  # KIND_*
PM_PWM_MIN = 2
PM_PWM_MAX = 3
PM_PWM_TRIM = 4
PM_SCALE = 5  # motor: 1 (throttle) or the maximum speed (rad/s); servo: rad per unit above trim
PM_MID = 6  # servo: the angle at trim (rad)
PM_LO = 7  # servo: the angle limits (rad)
PM_HI = 8
PM_SIZE = 9
KIND_THROTTLE = 0
KIND_SPEED = 1
KIND_SERVO = 2


class MapError(InputError):
    """A ``--map`` file or row breaks a rule: ``FILE: KEY: RULE`` on one line."""

    def __init__(self, key: str, rule: str, *, file: str | None = None) -> None:
        where = f"{file}: " if file else ""
        super().__init__(f"{where}{key}: {rule}")


class _Table(TomlTable):
    error = MapError


@dataclass(frozen=True)
class Output:
    """One row of the table: ArduPilot output ``channel`` (1-based) drives ``actuator``
    ("rotor N" or "servo NAME")."""

    channel: int
    actuator: str
    pwm_min: int = PWM_MIN_US
    pwm_max: int = PWM_MAX_US
    pwm_trim: int | None = None  # servos only
    reversed: bool = False  # servos only


@dataclass(frozen=True)
class OutputMap:
    """The output table of an airframe, one row per actuator (rotors, then servos)."""

    airframe: str
    outputs: tuple[Output, ...]
    source: str = "default"

    def rows(self) -> list[dict]:
        """The table as dicts (for printing and JSON)."""
        return [{"channel": o.channel, "actuator": o.actuator, "pwm_min": o.pwm_min,
                 "pwm_max": o.pwm_max, "pwm_trim": o.pwm_trim, "reversed": o.reversed}
                for o in self.outputs]


def _servo_side(airframe: Airframe, j: int) -> float:
    """+1 when a positive angle of servo ``j`` tilts its rotor's thrust towards +y."""
    s = airframe.servos[j]
    e = np.asarray(s.tilt_axis, dtype=float)
    n0 = np.asarray(airframe.rotors[s.rotor - 1].axis, dtype=float)
    side = float(np.sign(np.cross(e / np.linalg.norm(e), n0 / np.linalg.norm(n0))[1]))
    return side if side != 0.0 else 1.0


def default_map(airframe: Airframe) -> OutputMap:
    """ArduPilot's standard outputs for ``airframe`` (see the module docstring); an
    InputError naming the airframe when no ArduPilot frame fits it."""
    from copterlab.control.params.ardupilot import (
        FrameMismatch,
        ardupilot_frame,
        quad_motor_numbers,
        tri_roles,
    )

    try:
        _, ftype = ardupilot_frame(airframe)
        if airframe.n_servos:
            r = tri_roles(airframe)
            rows = [Output(1, f"rotor {r.right + 1}"), Output(2, f"rotor {r.left + 1}"),
                    Output(4, f"rotor {r.rear + 1}"),
                    Output(7, f"servo {airframe.servos[r.servo].name}", pwm_trim=PWM_TRIM_US)]
        else:
            rows = [Output(m, f"rotor {i + 1}")
                    for i, m in enumerate(quad_motor_numbers(airframe, ftype))]
    except FrameMismatch as exc:
        raise InputError(f"--airframe {airframe.name}: {exc}; give the outputs with --map "
                         "FILE") from None
    return OutputMap(airframe.name, _in_input_order(airframe, rows), "default")


def _in_input_order(airframe: Airframe, rows: list[Output]) -> tuple[Output, ...]:
    order = {f"rotor {i + 1}": i for i in range(airframe.n_rotors)}
    order |= {f"servo {s.name}": airframe.n_rotors + j for j, s in enumerate(airframe.servos)}
    return tuple(sorted(rows, key=lambda o: order[o.actuator]))


_ROW = ("channel", "rotor", "servo", "pwm_min", "pwm_max", "pwm_trim", "reversed")


def load_map(path: str | Path, airframe: Airframe) -> OutputMap:
    """The ``[[output]]`` table of a ``--map`` TOML file for ``airframe``: every actuator
    on exactly one output, each output driving at most one; MapError otherwise."""
    p = Path(path)
    file = str(p)
    from copterlab.tomltable import MAX_TEXT_BYTES

    try:
        with p.open("rb") as fh:  # bounded: /dev/zero is one line
            raw = fh.read(MAX_TEXT_BYTES + 1)
        if len(raw) > MAX_TEXT_BYTES:
            raise MapError("file", f"larger than {MAX_TEXT_BYTES // 1_000_000} MB: not an "
                           "output table", file=file)
        data = tomllib.loads(raw.decode("utf-8"))
    except FileNotFoundError:
        raise MapError("file", "no such file", file=file) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise MapError("file", f"cannot read ({exc})", file=file) from None
    except tomllib.TOMLDecodeError as exc:
        raise MapError("toml", str(exc).splitlines()[0], file=file) from None
    top = _Table(data, "", file, ("output",))
    items = top.array_of_tables("output")
    if not items:
        top.fail("output", "missing: give one [[output]] row per actuator")
    rotors = {f"rotor {i + 1}" for i in range(airframe.n_rotors)}
    servos = {s.name for s in airframe.servos}
    rows: list[Output] = []
    channels: dict[int, str] = {}
    actuators: dict[str, str] = {}
    for n, item in enumerate(items):
        t = _Table(item, f"output[{n}]", file, _ROW)
        ch = t.integer("channel")
        if not 1 <= ch <= MAX_CHANNELS:
            t.fail("channel", f"must be an ArduPilot output 1..{MAX_CHANNELS}, got {ch}")
        if t.has("rotor") == t.has("servo"):
            t.fail("rotor", "give exactly one of rotor = N or servo = \"NAME\"")
        if t.has("rotor"):
            r = t.integer("rotor")
            act = f"rotor {r}"
            if act not in rotors:
                t.fail("rotor", f"{airframe.name} has no rotor {r} (rotors 1.."
                                f"{airframe.n_rotors})")
            for k in ("pwm_trim", "reversed"):
                if t.has(k):
                    t.fail(k, "only a servo has a trim and a direction")
        else:
            name = t.string("servo")
            act = f"servo {name}"
            if name not in servos:
                known = ", ".join(sorted(servos)) or "none"
                t.fail("servo", f"{airframe.name} has no servo {name!r} (servos: {known})")
        lo = t.integer("pwm_min", PWM_MIN_US)
        hi = t.integer("pwm_max", PWM_MAX_US)
        if not 0 < lo < hi <= 65535:
            t.fail("pwm_max", f"need 0 < pwm_min < pwm_max <= 65535 µs, got {lo}..{hi}")
        trim = None
        if act.startswith("servo"):
            trim = t.integer("pwm_trim", (lo + hi) // 2)
            if not lo < trim < hi:
                t.fail("pwm_trim", f"must lie inside pwm_min..pwm_max ({lo}..{hi}), got {trim}")
        if ch in channels:
            t.fail("channel", f"output {ch} already drives {channels[ch]}")
        if act in actuators:
            t.fail("rotor" if t.has("rotor") else "servo", f"{act} is already on "
                                                           f"{actuators[act]}")
        channels[ch] = act
        actuators[act] = f"output {ch}"
        rows.append(Output(ch, act, lo, hi, trim, bool(t.boolean("reversed", False))))
    missing = sorted((rotors | {f"servo {s}" for s in servos}) - set(actuators))
    if missing:
        raise MapError("output", f"{', '.join(missing)} of {airframe.name} on no output",
                       file=file)
    return OutputMap(airframe.name, _in_input_order(airframe, rows), file)


def pack_map(omap: OutputMap, airframe: Airframe) -> np.ndarray:
    """The table as the (n_inputs, PM_SIZE) array the frame kernel reads."""
    M = np.zeros((airframe.n_inputs, PM_SIZE))
    servo_index = {s.name: j for j, s in enumerate(airframe.servos)}
    for a, o in enumerate(omap.outputs):
        row = M[a]
        row[PM_CHANNEL] = o.channel - 1
        row[PM_PWM_MIN], row[PM_PWM_MAX] = o.pwm_min, o.pwm_max
        if o.actuator.startswith("rotor"):
            i = int(o.actuator.split()[1]) - 1
            if airframe.has_propulsion:
                row[PM_KIND], row[PM_SCALE] = KIND_THROTTLE, 1.0
            else:
                row[PM_KIND], row[PM_SCALE] = KIND_SPEED, airframe.rotors[i].speed_max_rad_s
        else:
            j = servo_index[o.actuator.split(" ", 1)[1]]
            s = airframe.servos[j]
            half = 0.5 * (s.angle_max_rad - s.angle_min_rad)
            sign = -_servo_side(airframe, j) * (-1.0 if o.reversed else 1.0)
            row[PM_KIND] = KIND_SERVO
            row[PM_PWM_TRIM] = o.pwm_trim
            row[PM_SCALE] = sign * half
            row[PM_MID] = 0.5 * (s.angle_max_rad + s.angle_min_rad)
            row[PM_LO], row[PM_HI] = s.angle_min_rad, s.angle_max_rad
    return M


def pwm_for(omap: OutputMap, airframe: Airframe, inputs) -> list[int]:
    """The PWM per output (index 0 = output 1, as many as the highest channel) that
    commands the airframe input vector ``inputs`` (throttles or speeds, servo angles),
    rounded to whole µs: the inverse of the table (tests, hover trims)."""
    M = pack_map(omap, airframe)
    pwm = [0] * max(o.channel for o in omap.outputs)
    for a, o in enumerate(omap.outputs):
        row = M[a]
        v = float(inputs[a])
        if row[PM_KIND] == KIND_SERVO:
            frac = (v - row[PM_MID]) / row[PM_SCALE]
            span = (row[PM_PWM_MAX] - row[PM_PWM_TRIM]) if frac >= 0 else \
                (row[PM_PWM_TRIM] - row[PM_PWM_MIN])
            p = row[PM_PWM_TRIM] + frac * span
        else:
            p = row[PM_PWM_MIN] + v / row[PM_SCALE] * (row[PM_PWM_MAX] - row[PM_PWM_MIN])
        pwm[o.channel - 1] = int(math.floor(p + 0.5))
    return pwm
