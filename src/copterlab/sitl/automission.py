"""A copterlab mission flown by ArduPilot's firmware in AUTO (layer 10): ``copterlab sitl
--ardupilot PATH --mission NAME`` (docs/sitl.md, "Missions in AUTO").

* :func:`plan` converts a mission (:mod:`copterlab.missions`) to ArduPilot mission items
  (``MISSION_ITEM_INT``, altitudes above home): a takeoff is ``NAV_TAKEOFF``, a hover
  ``NAV_LOITER_TIME`` where it is, a goto ``DO_CHANGE_SPEED`` then ``NAV_WAYPOINT``, a
  yaw turn ``CONDITION_YAW`` (absolute heading, the turn's rate and direction) with
  ``NAV_LOITER_TIME`` for the turn's time, a circle ``DO_CHANGE_SPEED`` then
  ``NAV_SPLINE_WAYPOINT`` every 15 degrees along its arc, a land ``NAV_LAND``; a mission
  that ends hovering gets a ``NAV_LAND`` after it, not judged. A segment starts with
  its first navigation item, so the firmware's "Mission: N" messages give the
  segments as flown. Refused: a mission flown until the battery reserve
  (this firmware's JSON interface has no battery), one that starts in the air.
* :class:`AutoFlight` drives the firmware over MAVLink (pymavlink) in a thread beside
  the server: streams, the parameter list, a 3D fix, home, the upload, GUIDED, arm,
  ``MISSION_START``, and waits until the firmware's landing detector disarms it.
* :func:`judge` evaluates the mission's requirements with the code ``fly`` uses
  (:func:`copterlab.missions.evaluate_requirements`) on copterlab's truth, the
  compiled mission re-timed to the segments as flown (from the ``CMD`` log).
"""

from __future__ import annotations

import dataclasses
import math
import re
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from copterlab.errors import InputError

# MAVLink command ids (common.xml)
NAV_WAYPOINT, NAV_LOITER_TURNS, NAV_LOITER_TIME, NAV_LAND, NAV_TAKEOFF = 16, 18, 19, 21, 22
NAV_SPLINE_WAYPOINT = 82
CIRCLE_STEP_RAD = math.pi / 12  # spline waypoints on a circle every 15 degrees
CONDITION_YAW, DO_CHANGE_SPEED = 115, 178
FRAME_REL_ALT = 6  # MAV_FRAME_GLOBAL_RELATIVE_ALT (the _INT variant in MISSION_ITEM_INT)
COPTER_AUTO, COPTER_GUIDED = 3, 4
EARTH_R_M = 6378137.0
LAND_SPEED_MIN_CM_S = 30  # ArduCopter's LAND_SPEED range: 30..200 cm/s
ARMED_FLAG = 128  # MAV_MODE_FLAG_SAFETY_ARMED


@dataclass(frozen=True)
class Item:
    """One mission item, its position north/east of the start (m) and altitude above
    home (m); ``segment`` the mission segment it flies (None: a do-command, the home
    item, or the landing after a mission that ends hovering)."""

    command: int
    params: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    n_m: float = 0.0
    e_m: float = 0.0
    alt_m: float = 0.0
    segment: int | None = None

    @property
    def nav(self) -> bool:
        """A navigation command (one the mission waits on), not a do-command."""
        return self.command < 100


@dataclass(frozen=True)
class Plan:
    """A mission converted: items (item 0 is home), the compiled mission (copterlab's
    timeline), ArduPilot parameters the flight needs, and the start's CoM altitude."""

    items: tuple[Item, ...]
    compiled: object
    params: dict[str, float]
    start_altitude_m: float
    judged_until_item: int | None  # a mission that ends hovering: judged up to this item


def check_mission(name: str):
    """The mission ``name`` (builtin or file) when ArduPilot can fly it, else an
    InputError (before any work)."""
    from copterlab.missions import load_mission

    m = load_mission(name)
    if m.until_battery:
        raise InputError(f"--mission {name}: flies until the battery reserve, and the "
                         "battery does not reach this firmware's JSON interface (ArduPilot "
                         "master 9070097's SIM_JSON has no battery keys): not flyable here")
    if m.start != "ground":
        raise InputError(f"--mission {name}: starts in the air; ArduPilot's SITL vehicle "
                         "starts on the ground")
    return m


def plan(mission, start_altitude_m: float) -> Plan:
    """ArduPilot's mission items for ``mission`` flown from rest with the CoM at
    ``start_altitude_m`` (module docstring)."""
    from copterlab.missions import compile_mission
    from copterlab.missions.mission import Circle, Goto, Hover, Land, Takeoff, Yaw
    from copterlab.missions.reference import (
        CI_CE,
        CI_CN,
        CI_DIR,
        CI_R,
        CI_RAMP,
        CI_THETA0,
        CI_V,
        SB_YAW0,
        YW_YAW1,
        reference_series,
    )

    c = compile_mission(mission, start_altitude_m=start_altitude_m, start_yaw_rad=0.0)
    items: list[Item] = [Item(NAV_WAYPOINT)]  # 0: home (ArduPilot writes its own)
    params: dict[str, float] = {"WP_YAW_BEHAVIOR": 0}  # yaw only where the mission turns
    ends = reference_series(np.array([s[2] for s in c.segments]), c.Rp)

    def where(i: int) -> tuple[float, float, float]:
        r = ends[i]
        return float(r[0]), float(r[1]), float(-r[2] - start_altitude_m)

    for i, seg in enumerate(mission.segments):
        t0, t1 = c.segments[i][1], c.segments[i][2]
        n, e, alt = where(i)
        if isinstance(seg, Takeoff):
            items.append(Item(NAV_TAKEOFF, n_m=n, e_m=e, alt_m=alt, segment=i))
        elif isinstance(seg, Hover):
            items.append(Item(NAV_LOITER_TIME, (t1 - t0, 0, 0, 0), n, e, alt, i))
        elif isinstance(seg, Goto):
            items.append(Item(DO_CHANGE_SPEED, (1, seg.speed_m_s, -1, 0)))
            items.append(Item(NAV_WAYPOINT, n_m=n, e_m=e, alt_m=alt, segment=i))
        elif isinstance(seg, Yaw):
            blk = c.block(i)
            turn = math.remainder(float(blk[YW_YAW1] - blk[SB_YAW0]), 2 * math.pi)
            heading = math.degrees(float(blk[YW_YAW1])) % 360.0
            # a do-command runs as the next navigation item starts: the turn with the loiter
            items.append(Item(CONDITION_YAW, (heading, math.degrees(abs(seg.rate_rad_s)),
                                              -1 if turn < 0 else 1, 0)))
            items.append(Item(NAV_LOITER_TIME, (t1 - t0, 0, 0, 0), n, e, alt, i))
        elif isinstance(seg, Circle):
            # spline waypoints on the circle at the circle's speed: this firmware's
            # NAV_LOITER_TURNS flew the 2 m circle at 0.70 m/s (20 deg/s, CIRCLE_RATE's
            # default) with CIRCLE_RATE 14.3 loaded (docs/sitl.md)
            blk = c.block(i)
            r, v, tr = float(blk[CI_R]), float(blk[CI_V]), float(blk[CI_RAMP])
            arc = v * (t1 - t0 - tr)  # the ramps' mean speed is v / 2
            step = CIRCLE_STEP_RAD * r
            k_n = max(2, math.ceil(arc / step - 1e-9))
            items.append(Item(DO_CHANGE_SPEED, (1, v, -1, 0)))
            for k in range(1, k_n + 1):
                th = float(blk[CI_THETA0]) + float(blk[CI_DIR]) * (arc * k / k_n) / r
                items.append(Item(NAV_SPLINE_WAYPOINT, n_m=float(blk[CI_CN]) + r * math.cos(th),
                                  e_m=float(blk[CI_CE]) + r * math.sin(th), alt_m=alt,
                                  segment=i))
        elif isinstance(seg, Land):
            params["LAND_SPEED"] = max(LAND_SPEED_MIN_CM_S,
                                       round(100 * seg.final_approach_m_s))
            items.append(Item(NAV_LAND, n_m=n, e_m=e, alt_m=0.0, segment=i))
        else:  # pragma: no cover - every segment kind is above
            raise InputError(f"--mission {mission.name}: segment {i + 1} ({type(seg).__name__})"
                             " has no ArduPilot mission item")
    until = None
    if mission.land is None:  # ends hovering: land after it (not judged)
        n, e, _ = where(len(mission.segments) - 1)
        until = len(items)
        items.append(Item(NAV_LAND, n_m=n, e_m=e))
        params.setdefault("LAND_SPEED", 50)
    return Plan(tuple(items), c, params, float(start_altitude_m), until)


def to_global(item: Item, lat0_deg: float, lon0_deg: float) -> tuple[int, int, float]:
    """(lat, lon in 1e-7 degrees, altitude m) of an item about home (flat earth: the
    missions span metres)."""
    lat = lat0_deg + math.degrees(item.n_m / EARTH_R_M)
    lon = lon0_deg + math.degrees(item.e_m / (EARTH_R_M * math.cos(math.radians(lat0_deg))))
    return round(lat * 1e7), round(lon * 1e7), float(item.alt_m)


class FlightFailed(Exception):
    """The firmware refused or failed a step (its own message quoted)."""


class AutoFlight(threading.Thread):
    """Fly ``plan`` in AUTO through MAVLink at ``address`` (a thread). ``clock()`` is the
    physics time (s): the timeouts are in simulated time. Afterwards: ``error`` (None, or
    the one-line reason), ``events`` (what happened, simulated times), ``params`` (the
    firmware's parameter list), ``text`` (its STATUSTEXTs)."""

    def __init__(self, address: str, the_plan: Plan, clock: Callable[[], float], *,
                 log: Callable[[str], None] | None = None, boot_s: float = 150.0,
                 arm_s: float = 60.0):
        super().__init__(name="copterlab-ardupilot-mission", daemon=True)
        self.address, self.plan, self.clock = address, the_plan, clock
        self.say = log or (lambda _m: None)
        self.boot_s, self.arm_s = boot_s, arm_s
        self.error: str | None = None
        self.events: dict[str, float | int | bool | None] = {"disarmed_by_firmware": False}
        self.params: dict[str, float] = {}
        self.text: list[str] = []
        self.done = threading.Event()
        self.stopping = threading.Event()
        self.m = None
        self.armed_seen = False

    # --- plumbing ---
    def run(self) -> None:
        """The thread: fly, keep the one-line reason of a failure, close the link."""
        try:
            self._fly()
        except FlightFailed as exc:
            self.error = str(exc)
        except Exception as exc:  # the link, pymavlink: one line, not a traceback
            if not self.stopping.is_set():
                self.error = f"the MAVLink session failed ({type(exc).__name__}: {exc})"
        finally:
            self.done.set()
            try:
                if self.m is not None:
                    self.m.close()
            except Exception:
                pass

    def _recv(self, types, timeout: float = 0.5):
        if self.stopping.is_set():
            raise FlightFailed("stopped")
        msg = self.m.recv_match(type=[*types, "STATUSTEXT", "HEARTBEAT"], blocking=True,
                                timeout=timeout)
        if msg is None:
            return None
        t = msg.get_type()
        if t == "STATUSTEXT":
            self.text.append(msg.text)
        elif t == "HEARTBEAT" and msg.get_srcComponent() == 1:
            armed = bool(msg.base_mode & ARMED_FLAG)
            if armed and not self.armed_seen:
                self.armed_seen = True
                self.events["armed_s"] = self.clock()
            if not armed and self.armed_seen and "disarmed_s" not in self.events:
                self.events["disarmed_s"] = self.clock()
            self.events["custom_mode"] = int(msg.custom_mode)
        return msg if t in types else None

    def _until(self, pred, limit_s: float, what: str):
        """Call ``pred`` until it returns something true, within ``limit_s`` of simulated
        time (and 10 minutes of wall time)."""
        t0, w0 = self.clock(), time.monotonic()
        while True:
            v = pred()
            if v:
                return v
            if self.clock() - t0 > limit_s or time.monotonic() - w0 > 600:
                last = self.text[-1] if self.text else "no message"
                raise FlightFailed(f"ArduPilot: no {what} within {limit_s:g} s of simulated "
                                   f"time; its last message: \"{last}\"")

    def _command(self, cmd: int, *p: float) -> None:
        m = self.m
        m.mav.command_long_send(m.target_system, m.target_component, cmd, 0,
                                *(list(p) + [0.0] * (7 - len(p))))

    # --- the flight ---
    def _fly(self) -> None:
        from pymavlink import mavutil

        mav = mavutil.mavlink
        w0 = time.monotonic()
        while self.m is None:
            try:
                self.m = mavutil.mavlink_connection(self.address, autoreconnect=False,
                                                    source_system=255)
            except OSError:
                if self.stopping.is_set() or time.monotonic() - w0 > 120:
                    raise FlightFailed(f"ArduPilot's MAVLink {self.address} never "
                                       "accepted a connection") from None
                time.sleep(0.3)
        m = self.m
        hb = self._until(lambda: self._recv(["HEARTBEAT"]) is not None or None, 60,
                         "heartbeat")
        del hb
        m.target_system, m.target_component = m.target_system or 1, 1
        m.mav.request_data_stream_send(m.target_system, m.target_component,
                                       mav.MAV_DATA_STREAM_ALL, 4, 1)
        self.params = self._parameters()
        self.say(f"ArduPilot: {len(self.params)} parameters read; waiting for a 3D fix and "
                 "home")

        def fix():
            g = self._recv(["GPS_RAW_INT"])
            return g is not None and g.fix_type >= 3

        self._until(fix, self.boot_s, "3D GPS fix")
        self.events["fix_s"] = self.clock()
        last = [-1e9]

        def home():
            if self.clock() - last[0] > 1.0:
                last[0] = self.clock()
                self._command(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_HOME_POSITION)
            return self._recv(["HOME_POSITION"])

        h = self._until(home, self.boot_s, "home position")
        lat0, lon0 = h.latitude * 1e-7, h.longitude * 1e-7
        self.events["home_s"] = self.clock()
        self._upload(lat0, lon0)
        self.say(f"ArduPilot: mission uploaded ({len(self.plan.items)} items about home "
                 f"{lat0:.7f}, {lon0:.7f}); arming in GUIDED")
        m.mav.set_mode_send(m.target_system, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                            COPTER_GUIDED)
        last = [-1e9]

        def armed():
            if self.clock() - last[0] > 1.0:
                last[0] = self.clock()
                self._command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            self._recv(["COMMAND_ACK"])
            return self.armed_seen

        try:
            self._until(armed, self.arm_s, "arming")
        except FlightFailed:
            pre = [t for t in self.text if t.startswith(("PreArm", "Arm"))]
            raise FlightFailed(f"ArduPilot refused to arm within {self.arm_s:g} s of "
                               f"simulated time: \"{pre[-1] if pre else self.text[-1:] or ''}\""
                               ) from None
        self._command(mav.MAV_CMD_MISSION_START, 0, 0)
        self.events["mission_start_s"] = self.clock()

        def auto():
            self._recv(["COMMAND_ACK"])
            return self.events.get("custom_mode") == COPTER_AUTO

        self._until(auto, 5.0, "switch to AUTO after MISSION_START")
        self.say("ArduPilot: flying the mission in AUTO")
        limit = 3.0 * self.plan.compiled.duration_s + 120.0
        self._until(lambda: self._recv(["SYSTEM_TIME"]) is None and "disarmed_s" in
                    self.events, limit, "landing and disarm")
        self.events["disarmed_by_firmware"] = True
        self.say(f"ArduPilot: landed and disarmed at t = {self.events['disarmed_s']:.1f} s")
        t_end = self.clock() + 2.0  # its log written past the disarm
        while self.clock() < t_end:
            self._recv(["SYSTEM_TIME"])

    def _parameters(self) -> dict[str, float]:
        """The firmware's whole parameter list (PARAM_REQUEST_LIST; the gaps re-read)."""
        m = self.m
        m.mav.param_request_list_send(m.target_system, m.target_component)
        got: dict[int, tuple[str, float]] = {}
        total = None
        t_last = time.monotonic()
        while time.monotonic() - t_last < 5.0 and (total is None or len(got) < total):
            msg = self._recv(["PARAM_VALUE"], timeout=1)
            if msg is not None:
                t_last, total = time.monotonic(), msg.param_count
                if msg.param_index < total:
                    got[msg.param_index] = (msg.param_id, msg.param_value)
        for _ in range(3):
            for i in sorted(set(range(total or 0)) - set(got)):
                m.mav.param_request_read_send(m.target_system, m.target_component, b"", i)
                msg = self._recv(["PARAM_VALUE"], timeout=2)
                if msg is not None and msg.param_index < total:
                    got[msg.param_index] = (msg.param_id, msg.param_value)
        if not total or len(got) != total:
            raise FlightFailed(f"ArduPilot: {len(got)} of {total} parameters read")
        return dict(got.values())

    def _upload(self, lat0: float, lon0: float) -> None:
        m = self.m
        items = self.plan.items
        m.mav.mission_count_send(m.target_system, m.target_component, len(items), 0)

        def step():
            msg = self._recv(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"])
            if msg is None:
                return None
            if msg.get_type() == "MISSION_ACK":
                if msg.type != 0:
                    raise FlightFailed(f"ArduPilot refused the mission (MISSION_ACK type "
                                       f"{msg.type}); its last message: "
                                       f"\"{self.text[-1] if self.text else ''}\"")
                return True
            it = items[msg.seq]
            x, y, z = to_global(it, lat0, lon0)
            if it.command == NAV_LAND:  # lat, lon 0: land where it is (a vertical landing)
                x = y = 0
            m.mav.mission_item_int_send(m.target_system, m.target_component, msg.seq,
                                        FRAME_REL_ALT, it.command, 0, 1, *it.params, x, y, z,
                                        0)
            return None

        self._until(step, 30.0, "mission upload acknowledgement")


MISSION_TEXT = re.compile(r"^Mission: (\d+) ")


def flown_timeline(the_plan: Plan, msg: dict, offset_s: float, start_s: float,
                   end_s: float) -> list[tuple[float, float]]:
    """Each mission segment's (start, end) in copterlab's time: a segment starts where
    the firmware's log says it started its item (its ``MSG`` "Mission: N ..." between
    ``start_s`` and ``end_s``, copterlab time) and ends where the next segment's
    started (the last at ``end_s``; a mission that ends hovering: where its landing
    started). An InputError when a segment's item never started."""
    started: dict[int, float] = {}
    for t, text in zip(msg.get("time_s", ()), msg.get("text", ()), strict=True):
        hit = MISSION_TEXT.match(text)
        tc = float(t) + offset_s
        if hit and start_s - 1e-6 <= tc <= end_s:
            started.setdefault(int(hit.group(1)), tc)
    seg_item: dict[int, int] = {}  # a segment's first navigation item
    for k, it in enumerate(the_plan.items):
        if it.segment is not None:
            seg_item.setdefault(it.segment, k)
    n = len(the_plan.compiled.segments)
    starts = []
    for i in range(n):
        k = seg_item[i]
        if k not in started:
            raise InputError(f"the firmware's log has no start of mission item {k} (segment "
                             f"{i + 1}, {the_plan.compiled.segments[i][0]}): the mission was "
                             "not flown to its end")
        starts.append(started[k])
    if the_plan.judged_until_item is not None:
        k = the_plan.judged_until_item
        if k not in started:
            raise InputError(f"the firmware's log has no start of mission item {k} (the "
                             "landing after the mission)")
        end_s = started[k]
    return [(a, b) for a, b in zip(starts, [*starts[1:], end_s], strict=True)]


def judge(the_plan: Plan, timeline: list[tuple[float, float]], airframe, time_s, states):
    """The mission's requirements on copterlab's truth (``time_s``, ``states`` of the
    flight), the compiled mission re-timed to ``timeline``: (results, passed, the
    re-timed segment table, the log's end judged)."""
    from copterlab.airframe.model import IDX_POS, IDX_QUAT, IDX_VEL
    from copterlab.dynamics import gear_penetration, pack_params, state_of_charge
    from copterlab.frames import quats_to_euler
    from copterlab.missions import evaluate_requirements
    from copterlab.missions.reference import reference_series

    c = the_plan.compiled
    mission = c.mission
    segs = tuple((k, a, b) for (k, _, _), (a, b) in zip(c.segments, timeline, strict=True))
    land_start = next((a for k, a, _ in segs if k == "land"), None)
    end = segs[-1][2]
    if mission.land is None:  # up to the landing's start: the first sample at or after it
        keep = np.arange(np.asarray(time_s).size) <= np.searchsorted(time_s, end)
    else:
        keep = np.ones(time_s.size, dtype=bool)
    t = np.asarray(time_s)[keep]
    x = np.asarray(states)[keep]
    flown_b = [segs[0][1]] + [b for _, _, b in segs]
    plan_b = [c.segments[0][1]] + [b for _, _, b in c.segments]
    if mission.land is not None:  # the landing's planned end is its touchdown: open
        flown_b, plan_b = flown_b[:-1], plan_b[:-1]
    tau = np.interp(t, flown_b, plan_b, left=plan_b[0])
    after = t > flown_b[-1]
    tau[after] = plan_b[-1] + (t[after] - flown_b[-1])
    ref = reference_series(tau, c.Rp)
    P = pack_params(airframe)
    pen = np.array([gear_penetration(xi, P) for xi in x])
    soc = reserve = None
    if airframe.has_propulsion:  # copterlab's pack, which the firmware does not see
        soc = np.array([state_of_charge(xi, P) for xi in x])
        reserve = airframe.propulsion.reserve_fraction
    retimed = dataclasses.replace(c, segments=segs, land_start_s=land_start,
                                  duration_s=end)
    reqs = evaluate_requirements(
        mission, retimed, time_s=t, pos_ned=x[:, IDX_POS:IDX_POS + 3],
        vel_ned=x[:, IDX_VEL:IDX_VEL + 3],
        euler_rad=quats_to_euler(np.ascontiguousarray(x[:, IDX_QUAT:IDX_QUAT + 4])),
        ref=ref, gear_penetration_m=pen, soc=soc, reserve_fraction=reserve)
    return reqs, all(r.passed for r in reqs), segs, float(t[-1]) if t.size else 0.0
