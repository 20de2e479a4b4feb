"""Mission files, their validation and their compilation to a packed reference (layer 7).

The format is in docs/mission-format.md. A mission is an ordered list of
segments (takeoff, goto, hover, yaw, circle, land), requirement tolerances
and an optional wind description. :func:`load_mission` reads a built-in
mission (``src/copterlab/missions/builtin/NAME.toml``) or a file;
:func:`compile_mission` turns it into the ``REFK_SEGMENTS`` reference of
:mod:`copterlab.missions.reference` that the compiled closed loop evaluates.

Every broken rule raises :class:`MissionError` (an ``InputError``) whose
message is ``FILE: KEY: RULE`` on one line, the key dotted as written in the
file with segments numbered from 1 (``segments.3.speed_m_s``).
"""

from __future__ import annotations

import difflib
import math
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from copterlab.control.cascade import REF_POS, REF_SIZE, REF_YAW
from copterlab.errors import InputError, MissionError
from copterlab.missions.reference import (
    CI_CE,
    CI_CN,
    CI_DIR,
    CI_R,
    CI_RAMP,
    CI_THETA0,
    CI_V,
    DS_D_END,
    DS_D_SWITCH,
    DS_T_SWITCH,
    DS_V_FINAL,
    LN_P1,
    REFK_SEGMENTS,
    RP_BLOCKS,
    RP_KIND,
    RP_N_SEGMENTS,
    SB_P0,
    SB_SIZE,
    SB_T0,
    SB_T1,
    SB_TYPE,
    SB_YAW0,
    SEG_CIRCLE,
    SEG_DESCENT,
    SEG_HOLD,
    SEG_LINE,
    SEG_YAW,
    YW_YAW1,
    block_base,
    segment_eval,
)
from copterlab.tomltable import MISSING, TomlTable, read_named_or_path, type_name

BUILTIN_DIR = Path(__file__).resolve().parent / "builtin"

# landing profile: the final approach runs from LAND_H_SLOW_M above the resting
# altitude to LAND_BELOW_M below it (the ground stops the vehicle on the way)
LAND_H_SLOW_M = 0.05
LAND_BELOW_M = 0.05

# turbulence intensities (σ of the gust velocity, m/s): horizontal, vertical
TURBULENCE_SIGMA: dict[str, tuple[float, float]] = {
    "none": (0.0, 0.0),
    "light": (0.5, 0.25),
    "moderate": (1.5, 0.75),
}

# The envelope a mission must stay in (docs/mission-format.md): what a multirotor can
# fly, and what keeps every reference value finite (fuzzed in tests/fuzz).
MAX_SPEED_M_S = 100.0  # any speed, climb or descent rate, wind component
MAX_YAW_RATE_DEG_S = 3600.0
MAX_EXTENT_M = 1.0e5  # positions, distances, radii and altitudes: 100 km
MIN_SEGMENT_S = 1e-3  # a segment (and a circle's ramp) lasts at least one default step
MIN_RADIUS_M = 1e-3  # a circle's radius (its centripetal acceleration is v²/r)
MAX_MISSION_S = 4.0 * 3600.0  # the whole mission (an endurance hover is capped there too)

_DEG = math.pi / 180.0


# ---------------------------------------------------------------------------
# segments (SI inside: angles in rad; the file's *_deg keys are converted once)
@dataclass(frozen=True)
class Takeoff:
    """Climb vertically from the ground to ``altitude_m`` (CoM altitude, −pos_d) at an
    average ``climb_rate_m_s`` (minimum-jerk profile)."""

    kind: ClassVar[str] = "takeoff"
    altitude_m: float
    climb_rate_m_s: float = 0.5


@dataclass(frozen=True)
class Goto:
    """Fly a straight line at an average ``speed_m_s`` (minimum-jerk profile) to
    ``point_m`` = (n, e, altitude) about the mission origin (the start position), or
    ``distance_m`` along the current heading at the current altitude."""

    kind: ClassVar[str] = "goto"
    speed_m_s: float
    point_m: tuple[float, float, float] | None = None
    distance_m: float | None = None


@dataclass(frozen=True)
class Hover:
    """Hold the current point for ``duration_s``, or until the battery reserve
    (``until = "battery_reserve"``: the simulator's low-battery latch ends it)."""

    kind: ClassVar[str] = "hover"
    duration_s: float | None = None
    until: str | None = None


@dataclass(frozen=True)
class Yaw:
    """Turn on the spot by ``angle_rad`` (positive clockwise seen from above) or to the
    absolute ``heading_rad`` (the shorter way), at an average ``rate_rad_s``."""

    kind: ClassVar[str] = "yaw"
    rate_rad_s: float
    angle_rad: float | None = None
    heading_rad: float | None = None


@dataclass(frozen=True)
class Circle:
    """Fly a horizontal circle that starts where the vehicle is, yaw held.

    The centre is ``centre_m`` (n, e about the mission origin; the radius is then
    the distance to it) or, by default, ``radius_m`` to the right of the heading
    for ``direction = "cw"`` (clockwise seen from above) and to the left for
    ``"ccw"``, so the vehicle sets off straight ahead. The speed ramps 0 → v over
    ``ramp_s`` (minimum jerk), stays at v for ``duration_s`` or ``laps`` laps,
    and ramps back to 0 over ``ramp_s``.
    """

    kind: ClassVar[str] = "circle"
    speed_m_s: float
    radius_m: float | None = None
    centre_m: tuple[float, float] | None = None
    direction: str = "cw"
    duration_s: float | None = None
    laps: float | None = None
    altitude_m: float | None = None
    ramp_s: float = 4.0


@dataclass(frozen=True)
class Land:
    """Descend vertically: minimum jerk at an average ``descent_m_s`` to 5 cm above the
    resting altitude, arriving at ``final_approach_m_s``, then constant speed through
    the ground contact. ``max_touchdown_m_s`` is the touchdown-speed requirement."""

    kind: ClassVar[str] = "land"
    descent_m_s: float = 0.3
    final_approach_m_s: float = 0.008
    max_touchdown_m_s: float = 0.01


Segment = Takeoff | Goto | Hover | Yaw | Circle | Land
SEGMENT_KINDS: dict[str, type] = {c.kind: c for c in (Takeoff, Goto, Hover, Yaw, Circle, Land)}


@dataclass(frozen=True)
class Requirements:
    """Tolerances of the requirement checks (:mod:`copterlab.missions.requirements`).

    ``max_tilt_rad`` None: the limit passed to ``evaluate_requirements``. The
    touchdown-speed limit is the land segment's ``max_touchdown_m_s``.
    """

    hover_altitude_error_max_m: float = 0.05
    hover_altitude_error_rms_m: float = 0.02
    settle_s: float = 3.0  # hover checks start this long after the hover segment starts
    circle_radius_error_m: float = 0.10
    circle_speed_error_m_s: float = 0.05
    cross_track_error_m: float = 0.10
    yaw_error_rad: float = 2.0 * _DEG
    yaw_settle_s: float = 1.0  # yaw check starts this long after the yaw segment ends
    landing_drift_m: float = 0.05
    max_tilt_rad: float | None = None


@dataclass(frozen=True)
class WindSpec:
    """Wind for a run (the simulator's wind model reads it), NED, m/s.

    A constant wind, plus an optional gust of ``gust_amplitude_ned_m_s`` from
    ``gust_start_s`` lasting ``gust_duration_s``, plus turbulence of standard
    deviation ``sigma_horizontal_m_s`` / ``sigma_vertical_m_s`` ("light": 0.5 /
    0.25, "moderate": 1.5 / 0.75) drawn from ``seed``.
    """

    constant_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gust_amplitude_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gust_start_s: float = 0.0
    gust_duration_s: float = 0.0
    turbulence: str = "none"
    sigma_horizontal_m_s: float = 0.0
    sigma_vertical_m_s: float = 0.0
    seed: int = 0

    @property
    def is_calm(self) -> bool:
        return (self.constant_ned_m_s == (0.0, 0.0, 0.0) and self.gust_duration_s == 0.0
                and self.turbulence == "none")


@dataclass(frozen=True)
class Mission:
    """A validated mission. ``start`` is "ground" (resting on the gear; the first
    segment is a takeoff) or "air" (hovering at the start altitude)."""

    name: str
    segments: tuple[Segment, ...]
    requirements: Requirements = field(default_factory=Requirements)
    wind: WindSpec | None = None
    source: str = ""
    description: str = ""
    start: str = "ground"
    file: str | None = None

    @property
    def land(self) -> Land | None:
        last = self.segments[-1] if self.segments else None
        return last if isinstance(last, Land) else None

    @property
    def until_battery(self) -> bool:
        return any(isinstance(s, Hover) and s.until is not None for s in self.segments)


# ---------------------------------------------------------------------------
# public API
def list_missions() -> list[str]:
    """Names of the built-in missions, sorted."""
    return sorted(p.stem for p in BUILTIN_DIR.glob("*.toml"))


def builtin_path(name: str) -> Path:
    path = BUILTIN_DIR / f"{name}.toml"
    if not path.is_file():
        if name == "waypoints":
            raise MissionError("mission", "'waypoints' is not built in: it needs a file of "
                               "your points (see examples/waypoints.toml); pass its path")
        raise MissionError("mission", f"no built-in mission named {name!r} (built in: "
                           f"{', '.join(list_missions())}; a file path must end in .toml)")
    return path


def load_mission(name_or_path: str | Path) -> Mission:
    """Load a built-in mission by name (``"path"``) or a TOML file by path (a ``Path``,
    or a string ending in ``.toml`` or containing a ``/``). Raises MissionError."""
    text, file, stem = read_named_or_path(name_or_path, builtin_path, MissionError)
    return mission_from_toml(text, file=file, default_name=stem)


def mission_from_toml(text: str, *, file: str | None = None,
                      default_name: str = "mission") -> Mission:
    """Parse and validate a mission from TOML text (``file`` names it in errors)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise MissionError("toml", f"syntax error: {' '.join(str(e).split())}",
                           file=file) from None
    return mission_from_dict(data, file=file, default_name=default_name)


def mission_from_dict(d: Mapping[str, Any], *, file: str | None = None,
                      default_name: str = "mission") -> Mission:
    """Build and validate a Mission from a dict in the file's layout."""
    top = _Table(d, "", file, _TOP)
    name = top.string("name", default_name)
    start = top.choice("start", ("ground", "air"), "ground")
    raw = top.array_of_tables("segments")
    if not raw:
        top.fail("segments", "a mission needs at least one segment ([[segments]])")
    segs = [_segment(item, i, file) for i, item in enumerate(raw, 1)]
    _check_order(segs, start, file)
    req_t = top.table("requirements", _REQUIREMENTS)
    wind_t = top.table("wind", _WIND)
    return Mission(
        name=name, segments=tuple(segs),
        requirements=_requirements(req_t) if req_t is not None else Requirements(),
        wind=_wind(wind_t) if wind_t is not None else None,
        source=top.string("source", ""), description=top.string("description", ""),
        start=start, file=file)


# ---------------------------------------------------------------------------
# reading one table
class _Table(TomlTable):
    """A mission-file table (copterlab.tomltable) with the mission's range checks."""

    error = MissionError

    def positive(self, k: str, default: Any = MISSING) -> Any:
        v = self.number(k, default)
        if k in self.data and v <= 0.0:
            self.fail(k, f"must be > 0, got {v:g}")
        return v

    def nonnegative(self, k: str, default: Any = MISSING) -> Any:
        v = self.number(k, default)
        if k in self.data and v < 0.0:
            self.fail(k, f"must be >= 0, got {v:g}")
        return v

    def choice(self, k: str, options: tuple[str, ...], default: Any = MISSING) -> Any:
        v = self.string(k, default)
        if k in self.data and v not in options:
            self.fail(k, f"must be one of {', '.join(repr(o) for o in options)}, got {v!r}")
        return v

    def vector(self, k: str, n: int, what: str, default: Any = MISSING, *,
               limit: float = MAX_EXTENT_M, unit: str = "m") -> Any:
        v = self._get(k, default)
        if k not in self.data:
            return v
        if not isinstance(v, list) or len(v) != n:
            self.fail(k, f"expected {what} ({n} numbers)")
        out = tuple(_number(c, self.key(k), self.file) for c in v)
        if any(abs(c) > limit for c in out):
            self.fail(k, f"every value must be within ±{limit:g} {unit}")
        return out

    def bounded(self, k: str, limit: float, unit: str, default: Any = MISSING) -> Any:
        """A number > 0 and <= ``limit``."""
        v = self.positive(k, default)
        if k in self.data and v > limit:
            self.fail(k, f"must be <= {limit:g} {unit}, got {v:g}")
        return v

    def speed(self, k: str, default: Any = MISSING) -> Any:
        return self.bounded(k, MAX_SPEED_M_S, "m/s", default)

    def length(self, k: str, default: Any = MISSING) -> Any:
        return self.bounded(k, MAX_EXTENT_M, "m", default)

    def one_of(self, a: str, b: str) -> str:
        """Exactly one of the keys ``a`` and ``b``: which one."""
        if self.has(a) and self.has(b):
            self.fail(b, f"give {a} or {b}, not both")
        if not self.has(a) and not self.has(b):
            self.fail(a, f"missing required value (or give {b})")
        return a if self.has(a) else b



def _number(v: object, key: str, file: str | None) -> float:
    return _Table.check_number(v, key, file)


# ---------------------------------------------------------------------------
# building the mission
_TOP = ("name", "source", "description", "start", "segments", "requirements", "wind")
_SEG_KEYS: dict[str, tuple[str, ...]] = {
    "takeoff": ("kind", "altitude_m", "climb_rate_m_s"),
    "goto": ("kind", "point_m", "distance_m", "speed_m_s"),
    "hover": ("kind", "duration_s", "until"),
    "yaw": ("kind", "angle_deg", "heading_deg", "rate_deg_s"),
    "circle": ("kind", "radius_m", "centre_m", "direction", "speed_m_s", "duration_s", "laps",
               "altitude_m", "ramp_s"),
    "land": ("kind", "descent_m_s", "final_approach_m_s", "max_touchdown_m_s"),
}
_REQUIREMENTS = ("hover_altitude_error_max_m", "hover_altitude_error_rms_m", "settle_s",
                 "circle_radius_error_m", "circle_speed_error_m_s", "cross_track_error_m",
                 "yaw_error_deg", "yaw_settle_s", "landing_drift_m", "max_tilt_deg")
_WIND = ("constant_m_s", "gust", "turbulence", "seed")
_GUST = ("amplitude_m_s", "start_s", "duration_s")
UNTIL_OPTIONS = ("battery_reserve",)




def _segment(item: object, i: int, file: str | None) -> Segment:
    prefix = f"segments.{i}"
    if not isinstance(item, Mapping):
        raise MissionError(prefix, f"expected a table, got {type_name(item)}", file=file)
    if "kind" not in item:
        raise MissionError(f"{prefix}.kind", "missing required value (one of "
                           f"{', '.join(SEGMENT_KINDS)})", file=file)
    kind = item["kind"]
    if not isinstance(kind, str) or kind not in SEGMENT_KINDS:
        close = difflib.get_close_matches(str(kind), list(SEGMENT_KINDS), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise MissionError(f"{prefix}.kind", f"unknown segment kind {kind!r} (one of "
                           f"{', '.join(SEGMENT_KINDS)}{hint})", file=file)
    t = _Table(item, prefix, file, _SEG_KEYS[kind])
    if kind == "takeoff":
        return Takeoff(altitude_m=t.length("altitude_m"),
                       climb_rate_m_s=t.speed("climb_rate_m_s", 0.5))
    if kind == "goto":
        speed = t.speed("speed_m_s")
        if t.one_of("point_m", "distance_m") == "point_m":
            p = t.vector("point_m", 3, "[north, east, altitude] in m")
            if p[2] <= 0.0:
                t.fail("point_m", f"altitude (third value) must be > 0, got {p[2]:g}")
            return Goto(speed_m_s=speed, point_m=p)
        return Goto(speed_m_s=speed, distance_m=t.length("distance_m"))
    if kind == "hover":
        if t.one_of("duration_s", "until") == "duration_s":
            return Hover(duration_s=t.positive("duration_s"))
        return Hover(until=t.choice("until", UNTIL_OPTIONS))
    if kind == "yaw":
        rate = t.bounded("rate_deg_s", MAX_YAW_RATE_DEG_S, "deg/s", 30.0) * _DEG
        if not rate > 0.0:  # a subnormal number of deg/s is 0 rad/s
            t.fail("rate_deg_s", "too small: it is 0 in rad/s")
        if t.one_of("angle_deg", "heading_deg") == "angle_deg":
            a = t.number("angle_deg")
            if a == 0.0:
                t.fail("angle_deg", "must be nonzero")
            return Yaw(rate_rad_s=rate, angle_rad=a * _DEG)
        return Yaw(rate_rad_s=rate, heading_rad=t.number("heading_deg") * _DEG)
    if kind == "circle":
        speed = t.speed("speed_m_s")
        centre = t.vector("centre_m", 2, "[north, east] in m", None)
        radius = t.length("radius_m", None if centre is not None else MISSING)
        direction = t.choice("direction", ("cw", "ccw"), "cw")
        which = t.one_of("duration_s", "laps")
        duration = t.positive("duration_s") if which == "duration_s" else None
        laps = t.positive("laps") if which == "laps" else None
        alt = t.length("altitude_m", None)
        return Circle(speed_m_s=speed, radius_m=radius, centre_m=centre, direction=direction,
                      duration_s=duration, laps=laps, altitude_m=alt,
                      ramp_s=t.bounded("ramp_s", MAX_MISSION_S, "s", 4.0))
    # land
    vmax = t.speed("max_touchdown_m_s", 0.01)
    vfin = t.speed("final_approach_m_s", 0.8 * vmax)
    if vfin > vmax:
        t.fail("final_approach_m_s", f"must be <= max_touchdown_m_s ({vmax:g} m/s), "
               f"got {vfin:g}")
    vdesc = t.speed("descent_m_s", 0.3)
    if vdesc < vfin:
        t.fail("descent_m_s", f"must be >= final_approach_m_s ({vfin:g} m/s), got {vdesc:g}")
    return Land(descent_m_s=vdesc, final_approach_m_s=vfin, max_touchdown_m_s=vmax)


def _check_order(segs: list[Segment], start: str, file: str | None) -> None:
    for i, s in enumerate(segs, 1):
        key = f"segments.{i}.kind"
        if isinstance(s, Takeoff) and (i != 1 or start != "ground"):
            rule = ("takeoff must be the first segment" if start == "ground" else
                    "a mission with start = 'air' does not take off")
            raise MissionError(key, rule, file=file)
        if isinstance(s, Land) and i != len(segs):
            raise MissionError(key, f"land must be the last segment (it is segment {i} of "
                               f"{len(segs)})", file=file)
        if isinstance(s, Hover) and s.until is not None:
            nxt = segs[i] if i < len(segs) else None
            if not isinstance(nxt, Land):
                raise MissionError(f"segments.{i}.until", "a hover until the battery reserve "
                                   "must be followed by the land segment", file=file)
    if start == "ground" and not isinstance(segs[0], Takeoff):
        raise MissionError("segments.1.kind", f"a mission that starts on the ground must "
                           f"begin with a takeoff, not {segs[0].kind}", file=file)


def _requirements(t: _Table) -> Requirements:
    d = Requirements()
    tilt = t.positive("max_tilt_deg", None)
    return Requirements(
        hover_altitude_error_max_m=t.positive("hover_altitude_error_max_m",
                                              d.hover_altitude_error_max_m),
        hover_altitude_error_rms_m=t.positive("hover_altitude_error_rms_m",
                                              d.hover_altitude_error_rms_m),
        settle_s=t.nonnegative("settle_s", d.settle_s),
        circle_radius_error_m=t.positive("circle_radius_error_m", d.circle_radius_error_m),
        circle_speed_error_m_s=t.positive("circle_speed_error_m_s", d.circle_speed_error_m_s),
        cross_track_error_m=t.positive("cross_track_error_m", d.cross_track_error_m),
        yaw_error_rad=t.positive("yaw_error_deg", d.yaw_error_rad / _DEG) * _DEG,
        yaw_settle_s=t.nonnegative("yaw_settle_s", d.yaw_settle_s),
        landing_drift_m=t.positive("landing_drift_m", d.landing_drift_m),
        max_tilt_rad=None if tilt is None else tilt * _DEG,
    )


def _wind(t: _Table) -> WindSpec:
    const = t.vector("constant_m_s", 3, "[north, east, down] in m/s", (0.0, 0.0, 0.0),
                     limit=MAX_SPEED_M_S, unit="m/s")
    g = t.table("gust", _GUST)
    gust: dict[str, Any] = {}
    if g is not None:
        gust = {"gust_amplitude_ned_m_s": g.vector("amplitude_m_s", 3,
                                                   "[north, east, down] in m/s",
                                                   limit=MAX_SPEED_M_S, unit="m/s"),
                "gust_start_s": g.nonnegative("start_s"),
                "gust_duration_s": g.positive("duration_s")}
    turb = t.choice("turbulence", tuple(TURBULENCE_SIGMA), "none")
    seed = t.integer("seed", 0)
    if seed < 0:
        t.fail("seed", f"must be >= 0, got {seed}")
    sh, sv = TURBULENCE_SIGMA[turb]
    return WindSpec(constant_ned_m_s=const, turbulence=turb, sigma_horizontal_m_s=sh,
                    sigma_vertical_m_s=sv, seed=seed, **gust)


# ---------------------------------------------------------------------------
# the --wind option
_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_VEC = rf"({_NUM}),({_NUM}),({_NUM})"
_CONSTANT_RE = re.compile(rf"constant:{_VEC}")
_GUST_RE = re.compile(rf"gust:{_VEC}@({_NUM})\+({_NUM})")
_SEED_RE = re.compile(r"seed:(\d+)")
WIND_GRAMMAR = ("TERM[+TERM...] where TERM is none | light | moderate | constant:N,E,D | "
                "gust:N,E,D@START+DURATION | seed:INT (m/s NED, s; a '+' followed by a letter "
                "starts the next term; each term at most once; none stands alone)")


def parse_wind_spec(text: str) -> WindSpec:
    """Parse the CLI ``--wind`` option (grammar in :data:`WIND_GRAMMAR`), e.g. ``"none"``,
    ``"light"``, ``"constant:3,0,0"``, ``"gust:2,0,0@10+2"`` (2 m/s north from t = 10 s
    for 2 s), ``"constant:3,0,0+gust:0,2,0@10+2+moderate+seed:7"``."""

    def bad(rule: str) -> MissionError:
        return MissionError("--wind", f"{rule}; expected {WIND_GRAMMAR}")

    if not isinstance(text, str) or not text.strip():
        raise bad("empty wind spec")
    s = "".join(text.split())
    terms = re.split(r"\+(?=[A-Za-z])", s)
    seen: set[str] = set()
    kw: dict[str, Any] = {}
    for term in terms:
        head = term.split(":", 1)[0]
        name = "turbulence" if head in ("light", "moderate") else head
        if name in seen:
            raise bad(f"{term!r}: {name} given twice")
        seen.add(name)
        if term == "none":
            continue
        if term in ("light", "moderate"):
            kw["turbulence"] = term
            continue
        m = _CONSTANT_RE.fullmatch(term)
        if m:
            kw["constant_ned_m_s"] = tuple(float(x) for x in m.groups())
            continue
        m = _GUST_RE.fullmatch(term)
        if m:
            vals = [float(x) for x in m.groups()]
            if vals[3] < 0.0:
                raise bad(f"{term!r}: the gust start must be >= 0 s")
            if vals[4] <= 0.0:
                raise bad(f"{term!r}: the gust duration must be > 0 s")
            kw.update(gust_amplitude_ned_m_s=tuple(vals[:3]), gust_start_s=vals[3],
                      gust_duration_s=vals[4])
            continue
        m = _SEED_RE.fullmatch(term)
        if m:
            kw["seed"] = int(m.group(1))
            continue
        raise bad(f"cannot read {term!r}")
    if "none" in seen and len(seen) > 1:
        raise bad("'none' cannot be combined with other terms")
    for k in ("constant_ned_m_s", "gust_amplitude_ned_m_s"):
        if k in kw and not all(math.isfinite(v) for v in kw[k]):
            raise bad("every number must be finite")
        if k in kw and any(abs(v) > MAX_SPEED_M_S for v in kw[k]):
            raise bad(f"every wind speed must be within ±{MAX_SPEED_M_S:g} m/s")
    for k in ("gust_start_s", "gust_duration_s"):
        if k in kw and not math.isfinite(kw[k]):
            raise bad("every number must be finite")
    turb = kw.get("turbulence", "none")
    sh, sv = TURBULENCE_SIGMA[turb]
    return WindSpec(sigma_horizontal_m_s=sh, sigma_vertical_m_s=sv, **kw)


# ---------------------------------------------------------------------------
# compilation
@dataclass(frozen=True, eq=False)
class CompiledMission:
    """A mission compiled to a packed ``REFK_SEGMENTS`` reference.

    ``segments[i] = (kind, t_start_s, t_end_s)`` is mission segment i and block i
    of ``Rp``. ``duration_s`` is the time the reference reaches 5 cm below the
    resting altitude (``ground_altitude_m``, the CoM altitude on the gear), or the
    end of the last segment without a land segment. ``until_battery``: a hover lasts
    until the simulator's low-battery latch (its end, the land start and
    ``duration_s`` are +inf; ``land_start_s`` is None) and the simulator's
    landing_reference flies the landing with the ``land`` parameters.
    """

    mission: Mission
    Rp: np.ndarray
    duration_s: float
    segments: tuple[tuple[str, float, float], ...]
    land_start_s: float | None
    until_battery: bool
    ground_altitude_m: float
    start_altitude_m: float
    land: Land | None = None
    land_h_slow_m: float = LAND_H_SLOW_M

    def block(self, i: int) -> np.ndarray:
        """The packed block of segment ``i`` (0-based), a view of ``Rp``."""
        b = block_base(i)
        return self.Rp[b : b + SB_SIZE]


def _wrap(a: float) -> float:
    """Angle wrapped to (−π, π]."""
    w = math.remainder(a, 2.0 * math.pi)
    return math.pi if w == -math.pi else w


def compile_mission(mission: Mission, *, start_altitude_m: float, start_yaw_rad: float = 0.0,
                    start_pos_ne_m: tuple[float, float] = (0.0, 0.0),
                    ground_altitude_m: float | None = None) -> CompiledMission:
    """Compile ``mission`` to a packed reference for ``reference_at``.

    ``start_altitude_m``: CoM altitude at t = 0 (for a ground start, resting on the
    gear, which is also ``ground_altitude_m``); ``start_yaw_rad``: heading at t = 0;
    ``start_pos_ne_m``: the mission origin (``point_m`` and ``centre_m`` are about it).
    ``ground_altitude_m`` (default ``start_altitude_m``) must be given for an
    "air" start that lands. Raises MissionError where a segment cannot be flown
    from where the previous one ends.
    """
    file = mission.file or mission.name
    vals = (start_altitude_m, start_yaw_rad, *start_pos_ne_m)
    if not all(math.isfinite(float(v)) for v in vals):
        raise InputError("compile_mission: start_altitude_m, start_yaw_rad and "
                         "start_pos_ne_m must be finite")
    if ground_altitude_m is None:
        if mission.start == "air" and mission.land is not None:
            raise InputError(f"{file}: start: a mission that starts in the air and lands "
                             "needs compile_mission(ground_altitude_m=...)")
        ground_altitude_m = start_altitude_m
    n0, e0 = float(start_pos_ne_m[0]), float(start_pos_ne_m[1])
    n = len(mission.segments)
    Rp = np.zeros(RP_BLOCKS + n * SB_SIZE)
    Rp[RP_KIND] = REFK_SEGMENTS
    Rp[RP_N_SEGMENTS] = n
    p = np.array([n0, e0, -float(start_altitude_m)])
    yaw = float(start_yaw_rad)
    t = 0.0
    seg_times: list[tuple[str, float, float]] = []
    land_start: float | None = None
    ref = np.zeros(REF_SIZE)

    for i, seg in enumerate(mission.segments):
        key = f"segments.{i + 1}"

        def fail(k: str, rule: str, key: str = key) -> None:
            raise MissionError(f"{key}.{k}", rule, file=file)

        b = block_base(i)
        blk = Rp[b : b + SB_SIZE]
        blk[SB_P0 : SB_P0 + 3] = p
        blk[SB_YAW0] = yaw
        blk[SB_T0] = t
        if isinstance(seg, Takeoff):
            climb = seg.altitude_m - (-p[2])
            if climb <= 0.0:
                fail("altitude_m", f"must be above the start altitude {-p[2]:g} m, "
                     f"got {seg.altitude_m:g}")
            blk[SB_TYPE] = SEG_LINE
            blk[LN_P1 : LN_P1 + 3] = (p[0], p[1], -seg.altitude_m)
            T = climb / seg.climb_rate_m_s
        elif isinstance(seg, Goto):
            if seg.point_m is not None:
                p1 = np.array([n0 + seg.point_m[0], e0 + seg.point_m[1], -seg.point_m[2]])
            else:
                d = float(seg.distance_m)
                p1 = np.array([p[0] + d * math.cos(yaw), p[1] + d * math.sin(yaw), p[2]])
            if np.any(np.abs(p1 - (n0, e0, 0.0)) > MAX_EXTENT_M):
                fail("point_m" if seg.point_m is not None else "distance_m",
                     f"the goto ends more than {MAX_EXTENT_M:g} m from the mission origin")
            dist = float(np.linalg.norm(p1 - p))
            if dist < 1e-9:
                fail("point_m", "the point is where the vehicle already is")
            blk[SB_TYPE] = SEG_LINE
            blk[LN_P1 : LN_P1 + 3] = p1
            T = dist / seg.speed_m_s
        elif isinstance(seg, Hover):
            blk[SB_TYPE] = SEG_HOLD
            T = math.inf if seg.until is not None else float(seg.duration_s)
        elif isinstance(seg, Yaw):
            if seg.angle_rad is not None:
                dyaw = float(seg.angle_rad)
            else:
                dyaw = _wrap(float(seg.heading_rad) - yaw)
                if abs(dyaw) < 1e-12:
                    fail("heading_deg", "the vehicle already has this heading")
            blk[SB_TYPE] = SEG_YAW
            blk[YW_YAW1] = yaw + dyaw
            T = abs(dyaw) / seg.rate_rad_s
        elif isinstance(seg, Circle):
            if seg.altitude_m is not None and abs(seg.altitude_m + p[2]) > 1e-6:
                fail("altitude_m", f"the circle starts where the vehicle is, at "
                     f"{-p[2]:g} m; got {seg.altitude_m:g} (fly a goto to change altitude)")
            dirn = 1.0 if seg.direction == "cw" else -1.0
            if seg.centre_m is not None:
                cn, ce = n0 + seg.centre_m[0], e0 + seg.centre_m[1]
                r = math.hypot(p[0] - cn, p[1] - ce)
                if r < 1e-6:
                    fail("centre_m", "the centre is where the vehicle is (radius 0)")
                if seg.radius_m is not None and abs(seg.radius_m - r) > 1e-3:
                    fail("radius_m", f"the circle starts where the vehicle is, {r:g} m from "
                         f"centre_m; got {seg.radius_m:g}")
            else:
                r = float(seg.radius_m)
                # right of the heading (cw) or left (ccw): the vehicle sets off straight ahead
                cn = p[0] - dirn * r * math.sin(yaw)
                ce = p[1] + dirn * r * math.cos(yaw)
            if r < MIN_RADIUS_M:
                fail("radius_m" if seg.centre_m is None else "centre_m",
                     f"a radius of {r:g} m: a circle needs at least {MIN_RADIUS_M:g} m")
            if max(abs(cn - n0), abs(ce - e0)) + r > MAX_EXTENT_M:
                fail("radius_m", f"the circle reaches more than {MAX_EXTENT_M:g} m from the "
                     "mission origin")
            if seg.ramp_s < MIN_SEGMENT_S:
                fail("ramp_s", f"must be >= {MIN_SEGMENT_S:g} s, got {seg.ramp_s:g}")
            t_full = (float(seg.duration_s) if seg.duration_s is not None
                      else float(seg.laps) * 2.0 * math.pi * r / seg.speed_m_s)
            blk[SB_TYPE] = SEG_CIRCLE
            blk[CI_CN] = cn
            blk[CI_CE] = ce
            blk[CI_R] = r
            blk[CI_DIR] = dirn
            blk[CI_THETA0] = math.atan2(p[1] - ce, p[0] - cn)
            blk[CI_V] = seg.speed_m_s
            blk[CI_RAMP] = seg.ramp_s
            T = 2.0 * seg.ramp_s + t_full
        else:  # Land
            if mission.until_battery:
                # flown by the simulator's landing_reference from the latch on: a hold
                # that never starts
                blk[SB_TYPE] = SEG_HOLD
                blk[SB_T0] = math.inf
                blk[SB_T1] = math.inf
                seg_times.append((seg.kind, math.inf, math.inf))
                continue
            land_start = float(t)
            d_sw = -(ground_altitude_m + LAND_H_SLOW_M)
            d_end = -(ground_altitude_m - LAND_BELOW_M)
            if p[2] < d_sw:
                t_sw = t + (d_sw - p[2]) / seg.descent_m_s
            else:
                d_sw = p[2]
                t_sw = t
            if d_end <= d_sw:
                fail("kind", f"the vehicle at {-p[2]:g} m is already below the resting "
                     f"altitude {ground_altitude_m:g} m")
            blk[SB_TYPE] = SEG_DESCENT
            blk[DS_D_SWITCH] = d_sw
            blk[DS_D_END] = d_end
            blk[DS_V_FINAL] = seg.final_approach_m_s
            blk[DS_T_SWITCH] = t_sw
            T = (t_sw - t) + (d_end - d_sw) / seg.final_approach_m_s
        T = float(T)
        if not (isinstance(seg, Hover) and seg.until is not None):
            if not T >= MIN_SEGMENT_S:
                fail("kind", f"lasts {T:.3g} s: a segment must last at least "
                     f"{MIN_SEGMENT_S:g} s")
            if not t + T <= MAX_MISSION_S:
                fail("kind", f"ends at {t + T:.4g} s: a mission must end within "
                     f"{MAX_MISSION_S:g} s (4 h)")
        blk[SB_T1] = t + T
        seg_times.append((seg.kind, t, t + T))
        if math.isfinite(T):
            segment_eval(t + T, Rp, b, ref)
            p = ref[REF_POS : REF_POS + 3].copy()
            yaw = float(ref[REF_YAW])
            t = t + T
        else:
            t = math.inf

    return CompiledMission(
        mission=mission, Rp=Rp, duration_s=t, segments=tuple(seg_times),
        land_start_s=land_start, until_battery=mission.until_battery,
        ground_altitude_m=float(ground_altitude_m), start_altitude_m=float(start_altitude_m),
        land=mission.land)
