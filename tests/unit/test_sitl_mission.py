"""``copterlab sitl --ardupilot --mission``: the mission converted to ArduPilot's items,
the timeline read from the firmware's DataFlash log, the flight judged re-timed, and
the EKF beside the truth — all without the firmware (a DataFlash file written here by
hand, in the format ArduPilot's logger writes: docs/sitl.md, "Missions in AUTO")."""

from __future__ import annotations

import math
import socket
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from copterlab.errors import InputError
from copterlab.missions import load_mission
from copterlab.sitl import automission as am
from copterlab.sitl import dataflash as dfl

H_REST = 0.095  # a CoM at rest, m


def test_path_becomes_takeoff_loiters_waypoints_and_land():
    p = am.plan(load_mission("path"), H_REST)
    cmds = [it.command for it in p.items]
    assert cmds == [am.NAV_WAYPOINT, am.NAV_TAKEOFF, am.NAV_LOITER_TIME, am.DO_CHANGE_SPEED,
                    am.NAV_WAYPOINT, am.NAV_LOITER_TIME, am.CONDITION_YAW, am.NAV_LOITER_TIME,
                    am.NAV_LOITER_TIME, am.DO_CHANGE_SPEED, am.NAV_WAYPOINT,
                    am.NAV_LOITER_TIME, am.NAV_LAND]
    nav = [it for it in p.items if it.segment is not None]
    assert [it.segment for it in nav] == list(range(9))  # one navigation item a segment
    wp = [it for it in p.items[1:] if it.command == am.NAV_WAYPOINT]
    assert (wp[0].n_m, wp[0].e_m) == pytest.approx((5.0, 0.0), abs=1e-9)
    assert (wp[1].n_m, wp[1].e_m) == pytest.approx((5.0, -5.0), abs=1e-9)  # 90 deg left
    for it in nav[:-1]:  # 1 m of CoM altitude is 1 - h_rest above home
        assert it.alt_m == pytest.approx(1.0 - H_REST, abs=1e-9)
    yaw = p.items[6]
    assert yaw.params[:3] == pytest.approx((270.0, 30.0, -1))  # heading west, ccw, 30 deg/s
    assert p.items[7].params[0] == pytest.approx(3.0)  # the turn's 90/30 s
    assert p.items[3].params[:2] == (1, 1.0)  # ground speed 1 m/s
    hovers = [it.params[0] for it in p.items if it.command == am.NAV_LOITER_TIME]
    assert hovers == pytest.approx([3.0, 5.0, 3.0, 3.0, 5.0])
    assert p.params == {"WP_YAW_BEHAVIOR": 0, "LAND_SPEED": 30}  # 0.8 cm/s -> its floor
    assert p.judged_until_item is None


def test_hover_lands_after_the_mission_and_circle_is_loiter_turns():
    p = am.plan(load_mission("hover"), H_REST)
    assert [it.command for it in p.items] == [am.NAV_WAYPOINT, am.NAV_TAKEOFF,
                                              am.NAV_LOITER_TIME, am.NAV_LAND]
    assert p.items[2].params[0] == pytest.approx(120.0)
    assert p.judged_until_item == 3 and p.items[3].segment is None  # not judged
    c = am.plan(load_mission("circle"), H_REST)
    assert c.items[2].command == am.DO_CHANGE_SPEED and c.items[2].params[1] == 0.5
    pts = [it for it in c.items if it.command == am.NAV_SPLINE_WAYPOINT]
    assert {it.segment for it in pts} == {1} and c.items[-1].command == am.NAV_LAND
    # on the 2 m circle about (0, 2) m (2 m right of north), clockwise seen from above,
    # every 15 degrees or less, 0.5 m/s x (60 s + one 4 s ramp) = 32 m of arc
    centre = np.array([0.0, 2.0])
    p = np.array([[it.n_m, it.e_m] for it in pts])
    assert np.hypot(*(p - centre).T) == pytest.approx(2.0, abs=1e-9)
    th = np.unwrap(np.arctan2(p[:, 1] - 2.0, p[:, 0]))
    step = np.diff(np.concatenate([[-np.pi / 2], th]))  # from the start, due west of the centre
    assert np.all(step > 0) and np.all(step <= math.pi / 12 + 1e-9)  # clockwise
    assert 2.0 * (th[-1] + np.pi / 2) == pytest.approx(0.5 * 64.0, rel=1e-9)


def test_endurance_is_refused_in_one_line():
    with pytest.raises(InputError, match="battery does not reach") as e:
        am.check_mission("endurance")
    assert "\n" not in str(e.value)


def test_item_positions_about_home():
    lat, lon, alt = am.to_global(am.Item(am.NAV_WAYPOINT, n_m=5.0, e_m=-5.0, alt_m=0.9),
                                 -35.0, 149.0)
    dn = math.radians((lat * 1e-7) + 35.0) * am.EARTH_R_M
    de = math.radians(lon * 1e-7 - 149.0) * am.EARTH_R_M * math.cos(math.radians(-35.0))
    assert (dn, de, alt) == pytest.approx((5.0, -5.0, 0.9), abs=0.01)  # 1e-7 deg ~ 1 cm


def _timeline_msgs(p, starts):
    """'Mission: N ...' texts at ``starts`` (one a navigation item), and the do-commands'
    at the same times as the next item's, as the firmware logs them."""
    t, text = [], []
    for it_k, it in enumerate(p.items):
        if it.segment is not None:
            t.append(starts[it.segment])
            text.append(f"Mission: {it_k} X")
    return {"time_s": np.array(t), "text": text}


def test_timeline_from_the_logged_mission_messages():
    p = am.plan(load_mission("path"), H_REST)
    starts = 50.0 + 2.0 * np.arange(9)
    msg = _timeline_msgs(p, starts)
    msg["time_s"] = np.concatenate([msg["time_s"], [99.0]])  # the restart after the disarm
    msg["text"].append("Mission: 1 Takeoff")
    tl = am.flown_timeline(p, msg, offset_s=0.5, start_s=40.0, end_s=80.0)
    assert tl[0] == pytest.approx((50.5, 52.5)) and tl[-1] == pytest.approx((66.5, 80.0))
    msg["text"][4] = "Reached command #4"
    with pytest.raises(InputError, match="no start of mission item 7 \\(segment 5, yaw\\)"):
        am.flown_timeline(p, msg, 0.0, 40.0, 80.0)


def _flight(p, timeline, airframe, shift_e=0.0):
    """A flight along the compiled reference re-timed to ``timeline`` (the truth of a
    perfect autopilot), moved ``shift_e`` east in the gotos."""
    from copterlab.airframe.model import IDX_POS, IDX_QUAT, IDX_VEL
    from copterlab.frames import euler_to_quat
    from copterlab.missions.reference import reference_series
    from copterlab.sitl.vehicle import ground_state

    c = p.compiled
    fb = [timeline[0][0]] + [b for _, b in timeline]
    pb = [c.segments[0][1]] + [b for _, _, b in c.segments]
    t = np.arange(0.0, fb[-1] + 3.0, 0.01)
    tau = np.interp(t, fb, pb)
    ref = reference_series(tau, c.Rp)
    x0 = ground_state(airframe, [0.0] * airframe.n_servos)
    X = np.tile(x0, (t.size, 1))
    X[:, IDX_POS:IDX_POS + 3] = ref[:, 0:3]
    X[:, IDX_VEL:IDX_VEL + 3] = ref[:, 3:6]
    X[:, IDX_POS + 2] = np.minimum(X[:, IDX_POS + 2], x0[IDX_POS + 2])
    for i, r in enumerate(ref):
        X[i, IDX_QUAT:IDX_QUAT + 4] = euler_to_quat(0.0, 0.0, r[9])
    gotos = [k for k, s in enumerate(c.segments) if s[0] == "goto"]
    for k in gotos:
        m = (t >= timeline[k][0]) & (t <= timeline[k][1])
        X[m, IDX_POS + 1] += shift_e
    return t, X


def test_judged_re_timed_like_fly():
    from copterlab.airframe import load_airframe

    a = load_airframe("tricopter")
    from copterlab.airframe.model import IDX_POS
    from copterlab.sitl.vehicle import ground_state

    h0 = -ground_state(a, [0.0])[IDX_POS + 2]
    p = am.plan(load_mission("path"), h0)
    c = p.compiled
    # flown slower than planned: every segment 1.5 times as long, from t = 40 s
    tl, t0 = [], 40.0
    for _, a0, a1 in c.segments:
        tl.append((t0, t0 + 1.5 * (a1 - a0)))
        t0 = tl[-1][1]
    t, X = _flight(p, tl, a)
    reqs, passed, segs, _ = am.judge(p, tl, a, t, X)
    got = {r.name: r for r in reqs}
    assert got["cross_track_error"].value == pytest.approx(0.0, abs=1e-6)
    assert got["hover_altitude_error_max"].value == pytest.approx(0.0, abs=1e-6)
    assert got["yaw_error"].passed
    assert [s[1] for s in segs] == pytest.approx([s for s, _ in tl])
    # 0.3 m east on the legs: the cross-track error is that, the rest unchanged
    t, X = _flight(p, tl, a, shift_e=0.3)
    reqs, passed, _, _ = am.judge(p, tl, a, t, X)
    got = {r.name: r for r in reqs}
    assert got["cross_track_error"].value == pytest.approx(0.3, abs=1e-6)
    assert not got["cross_track_error"].passed and not passed


# --- a DataFlash log written by hand (ArduPilot's binary format) ---
FMT_ID = 128


def _fmt(type_id: int, name: str, fmt: str, cols: str) -> bytes:
    length = 3 + struct.calcsize("<" + fmt.replace("Z", "64s"))
    return (b"\xa3\x95" + bytes([FMT_ID, type_id, length]) + name.encode().ljust(4, b"\0")
            + fmt.encode().ljust(16, b"\0") + cols.encode().ljust(64, b"\0"))


def _msg(type_id: int, fmt: str, *vals) -> bytes:
    vals = [v.encode().ljust(64, b"\0") if isinstance(v, str) else v for v in vals]
    return b"\xa3\x95" + bytes([type_id]) + struct.pack("<" + fmt.replace("Z", "64s"), *vals)


def write_bin(path: Path, lag_s: float = 0.02) -> None:
    """A SITL flight's log: truth n = sin t; the EKF 0.2 m north of it, ±0.1 m down;
    the attitude 1 deg of roll and 2 deg of yaw off; the firmware clock ``lag_s``
    behind copterlab's; armed from 2 to 18 s; two mission messages."""
    out = [_fmt(129, "XKF1", "QBfff", "TimeUS,C,PN,PE,PD"),
           _fmt(130, "ATT", "Qfff", "TimeUS,Roll,Pitch,Yaw"),
           _fmt(131, "SIM2", "Qddd", "TimeUS,PN,PE,PD"),
           _fmt(132, "ARM", "QB", "TimeUS,ArmState"),
           _fmt(133, "MSG", "QZ", "TimeUS,Message")]
    for k, tf in enumerate(np.arange(0.0, 20.0, 0.1)):
        tc = tf + lag_s  # copterlab's time of that firmware tick
        us = int(round(tf * 1e6))
        out.append(_msg(129, "QBfff", us, 0, math.sin(tc) + 0.2, 0.0,
                        -1.0 + (0.1 if k % 2 else -0.1)))
        out.append(_msg(129, "QBfff", us, 1, 99.0, 99.0, 99.0))  # core 1: not read
        out.append(_msg(130, "Qfff", us, 1.0, 0.0, (math.degrees(0.1) + 2.0) % 360))
        for j in range(10):  # SIM2 at 100 Hz: what the firmware received
            ts = tf + 0.01 * j
            out.append(_msg(131, "Qddd", int(round(ts * 1e6)), math.sin(ts + lag_s), 0.0,
                            -1.0))
        if abs(tf - 2.0) < 1e-9:
            out.append(_msg(132, "QB", us, 1))
            out.append(_msg(133, "QZ", us, "Mission: 1 Takeoff"))
        if abs(tf - 18.0) < 1e-9:
            out.append(_msg(132, "QB", us, 0))
    path.write_bytes(b"".join(out))


def test_ekf_beside_the_truth_from_a_dataflash_log(tmp_path):
    p = tmp_path / "00000001.BIN"
    write_bin(p)
    df = dfl.read_bin(p)
    assert set(df["XKF1"]["C"]) == {0.0}  # core 0 only
    t = np.arange(0.0, 20.5, 0.01)
    pos = np.column_stack([np.sin(t), np.zeros_like(t), -np.ones_like(t)])
    eul = np.column_stack([np.zeros_like(t), np.zeros_like(t), np.full_like(t, 0.1)])
    off = dfl.clock_offset(df["SIM2"], t, pos)
    assert off == pytest.approx(0.02, abs=1e-3)
    assert dfl.armed_span(df, off) == pytest.approx((2.02, 18.02), abs=1e-6)
    assert df["MSG"]["text"] == ["Mission: 1 Takeoff"]
    cols, s = dfl.ekf_vs_truth(df, t, pos, eul, offset_s=off, start_s=1.0, end_s=19.0)
    assert s["pos_n_rms_m"] == pytest.approx(0.2, abs=2e-3)
    assert s["pos_d_rms_m"] == pytest.approx(0.1, abs=1e-4)
    assert s["pos_d_max_m"] == pytest.approx(0.1, abs=1e-4)
    assert s["pos_e_max_m"] == pytest.approx(0.0, abs=1e-9)
    assert s["roll_rms_deg"] == pytest.approx(1.0, abs=1e-4)
    assert s["yaw_rms_deg"] == pytest.approx(2.0, abs=1e-3)
    assert s["samples"] == 180 and cols["time_s"][0] >= 1.0
    dfl.write_csv(cols, tmp_path / "e.csv")
    rows = (tmp_path / "e.csv").read_text().splitlines()
    assert rows[0].split(",") == list(dfl.ERROR_COLUMNS) and len(rows) == 181


@pytest.mark.parametrize("content", [b"", b"garbage, not a log", b"\xa3\x95\x80\x01",
                                     "truncated"])
def test_a_malformed_bin_is_one_line(tmp_path, content):
    p = tmp_path / "bad.BIN"
    if content == "truncated":  # a real log cut in the middle of its formats
        write_bin(tmp_path / "good.BIN")
        content = (tmp_path / "good.BIN").read_bytes()[:300]
    p.write_bytes(content)
    with pytest.raises(InputError) as e:
        dfl.read_bin(p)
    assert str(p) in str(e.value) and "\n" not in str(e.value)


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "copterlab", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def test_cli_refuses_a_bad_bin_and_a_mission_without_firmware(tmp_path):
    r = _cli("sitl", "--mission", "path", cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "needs --ardupilot" in r.stderr
    fake = tmp_path / "arducopter"
    fake.write_text("#!/bin/sh\nexit 0\n")
    fake.chmod(0o755)
    r = _cli("sitl", "--mission", "endurance", "--ardupilot", str(fake), cwd=tmp_path)
    assert r.returncode == 2 and "battery does not reach" in r.stderr, r.stderr
    assert not list(tmp_path.glob("runs"))  # refused before any work


@pytest.mark.slow  # starts copterlab sitl (its frame kernel) beside a stand-in firmware
def test_port_in_use_and_missing_firmware_are_one_line(tmp_path):
    r = _cli("sitl", "--ardupilot", str(tmp_path / "none"), "--mission", "path",
             cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "no such file" in r.stderr
    fake = tmp_path / "arducopter"
    fake.write_text("#!/bin/sh\nexit 0\n")
    fake.chmod(0o755)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 9102))
        r = _cli("sitl", "--ardupilot", str(fake), "--port", "9102", "--mission", "path",
                 "--out", "run", cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "--port 9102: UDP port already in use" in r.stderr
    assert not (tmp_path / "run").exists()


@pytest.mark.slow  # starts copterlab sitl beside a stand-in firmware that exits
def test_firmware_exiting_before_the_link_is_quoted(tmp_path):
    fake = tmp_path / "arducopter"
    fake.write_text("#!/bin/sh\necho 'Unknown model JSON'\nexit 3\n")
    fake.chmod(0o755)
    r = _cli("sitl", "--ardupilot", str(fake), "--port", "9112", "--mission", "path",
             "--out", "run", cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    last = r.stderr.strip().splitlines()[-1]
    assert "ArduPilot exited (status 3) before its first frame" in last
    assert '"Unknown model JSON"' in last and "run folder run kept" in last
    assert (tmp_path / "run" / "ardupilot" / "arducopter.log").is_file()
    assert "Traceback" not in r.stderr


def test_a_mission_that_ends_hovering_is_judged_to_its_landing_start():
    from copterlab.airframe import load_airframe
    from copterlab.airframe.model import IDX_POS
    from copterlab.sitl.vehicle import ground_state

    a = load_airframe("tricopter")
    p = am.plan(load_mission("hover"), -ground_state(a, [0.0])[IDX_POS + 2])
    tl = [(43.0887, 47.5362), (47.5362, 169.696444)]  # as flown; the end between samples
    t, X = _flight(p, tl, a)
    reqs, passed, segs, judged_to = am.judge(p, tl, a, t, X)
    got = {r.name: r for r in reqs}
    assert got["mission_completed"].passed, got["mission_completed"]
    assert judged_to == pytest.approx(169.70) and passed
    assert got["hover_altitude_error_max"].value == pytest.approx(0.0, abs=1e-6)


@pytest.mark.slow  # flies 0.05 s of simulate (its kernels compile on a cold cache)
def test_the_report_of_a_sitl_mission_run_has_the_ekf_section(tmp_path):
    import json

    from copterlab.report import write_report
    from copterlab.tasks.flights import simulate

    run = tmp_path / "run"
    simulate(airframe="tricopter", duration_s=0.05, out=run)
    s = json.loads((run / "summary.json").read_text())
    (run / "summary.json").write_text(json.dumps(s | {"ekf_vs_truth": {
        "pos_horizontal_rms_m": 0.0335, "yaw_rms_deg": 1.55, "file": "ekf_vs_truth.csv"}}))
    html = write_report(run).read_text()
    assert "The autopilot's estimate beside the truth" in html
    assert 'id="ekf-vs-truth"' in html and "pos_horizontal_rms_m" in html and "0.0335" in html
    (run / "summary.json").write_text(json.dumps(s))  # a run without it: no section
    assert 'id="ekf-vs-truth"' not in write_report(run).read_text()
