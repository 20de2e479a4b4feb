"""Opt-in: real ArduPilot SITL firmware flies copterlab's tricopter through the JSON
interface — armed in GUIDED and taken off to 5 m over MAVLink (pymavlink).

    COPTERLAB_ARDUPILOT_SITL=/path/to/ardupilot/build/sitl/bin/arducopter \
        python -m pytest -q tests/validation/test_sitl_ardupilot.py

Skipped without the environment variable (or without pymavlink: ``pip install
pymavlink``). The autopilot runs with the shipped tricopter parameter file
(copterlab.sitl.params) and only the failsafes a bench run without a radio or ground
station needs switched off; copterlab's run folder must show the climb too (its truth,
not the autopilot's estimate)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

BIN = os.environ.get("COPTERLAB_ARDUPILOT_SITL")
pytestmark = pytest.mark.skipif(not BIN, reason="set COPTERLAB_ARDUPILOT_SITL to an "
                                                "arducopter SITL binary to run it")
INSTANCE = 7  # ArduPilot's -I: its ports are the defaults + 10 × instance
JSON_PORT = 9002 + 10 * INSTANCE
MAVLINK = f"tcp:127.0.0.1:{5760 + 10 * INSTANCE}"
EXTRA = {  # a bench session: no radio, no ground station to lose
    "FS_THR_ENABLE": 0, "FS_GCS_ENABLE": 0, "SIM_SPEEDUP": 1, "DISARM_DELAY": 0,
}
TARGET_M = 5.0


def _wait(pred, timeout: float, what: str):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        v = pred()
        if v:
            return v
        time.sleep(0.2)
    raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")


def test_arducopter_arms_and_takes_off_in_guided(tmp_path):
    mavutil = pytest.importorskip("pymavlink.mavutil")
    from copterlab.sitl.params import shipped_file

    run = tmp_path / "run"
    server = subprocess.Popen(
        [sys.executable, "-m", "copterlab", "sitl", "--airframe", "tricopter", "--port",
         str(JSON_PORT), "--out", str(run)], stderr=subprocess.PIPE, text=True)
    extra = tmp_path / "bench.parm"
    extra.write_text("".join(f"{k},{v}\n" for k, v in EXTRA.items()))
    ap = None
    try:
        line = server.stderr.readline()
        assert "listening on" in line, line
        ap = subprocess.Popen(
            [BIN, "--model", "JSON:127.0.0.1", "-I", str(INSTANCE), "--speedup", "1",
             "--defaults", f"{shipped_file('tricopter')},{extra}", "--wipe"],
            cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        m = _wait(lambda: _connect(mavutil), 120, "ArduPilot's MAVLink port")
        m.wait_heartbeat(timeout=60)

        def gps_ok():
            msg = m.recv_match(type="GPS_RAW_INT", blocking=True, timeout=1)
            return msg is not None and msg.fix_type >= 3

        _wait(gps_ok, 180, "a 3D GPS fix")
        m.set_mode("GUIDED")

        def armed():
            m.arducopter_arm()
            m.recv_match(type="HEARTBEAT", blocking=True, timeout=2)
            return m.motors_armed()

        _wait(armed, 180, "arming in GUIDED (pre-arm checks: EKF, GPS)")
        m.mav.command_long_send(m.target_system, m.target_component,
                                mavutil.mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0,
                                TARGET_M)

        def up():
            msg = m.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=1)
            return msg is not None and msg.relative_alt >= 1000 * 0.8 * TARGET_M

        _wait(up, 90, f"the climb to {0.8 * TARGET_M:g} m")
        m.set_mode("LAND")
        time.sleep(2.0)
    finally:
        if ap is not None:
            ap.terminate()
            ap.wait(30)
        server.terminate()  # SIGTERM ends the session as Ctrl-C does: the run folder
        server.wait(120)
    summary = json.loads((run / "summary.json").read_text())
    assert summary["session"]["counters"]["frames"] > 1000
    from copterlab.io import read_log

    alt = read_log(run / "log.csv")["altitude_m"]
    assert alt.max() >= 0.8 * TARGET_M  # copterlab's own state climbed, not only the EKF's
    assert Path(run / "log.ulg").is_file()


def _connect(mavutil):
    try:
        return mavutil.mavlink_connection(MAVLINK, autoreconnect=False)
    except OSError:
        return None
