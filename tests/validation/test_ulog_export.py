"""Every ``fly`` run folder's log.ulg, read back with pyulog: each PX4 topic and field with
its type, values equal to log.csv within float32 rounding, info and parameters, monotonic
timestamps; the frame conventions checked through pyulog's own quaternion → Euler
conversion (the one Flight Review uses) and closed forms; partial runs and bad input."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from importlib.metadata import version

import numpy as np
import pytest
import pyulog

from builders import short_mission
from copterlab.io import px4_msgs as px4
from copterlab.io import read_log
from copterlab.io.ulog_export import (
    HOME_ALT_M,
    HOME_LAT_DEG,
    HOME_LON_DEG,
    body_rates_of,
    export_ulog,
    reference_attitude,
    run_ulog,
)
from copterlab.units import G0

MISSION = short_mission("ulog-short")


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "copterlab", *args], capture_output=True,
                          text=True, timeout=900)


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    """`copterlab fly` of a short mission on the tricopter: the run folder it wrote."""
    d = tmp_path_factory.mktemp("ulog")
    (d / "short.toml").write_text(MISSION)
    r = _cli("fly", str(d / "short.toml"), "--airframe", "tricopter", "--out",
             str(d / "run"), "--no-plots", "--json")
    assert r.returncode in (0, 1), r.stderr
    return d / "run"


@pytest.fixture(scope="module")
def ulog(flown):
    return pyulog.ULog(str(flown / "log.ulg"))


def st_modes(ulog) -> list:
    return ulog.get_dataset("vehicle_status").list_value_changes("nav_state")


def _f32(a) -> np.ndarray:
    return np.asarray(a, dtype=np.float64).astype(np.float32)


def test_every_topic_and_field_is_there_with_its_px4_type(ulog):
    assert not ulog.file_corruption
    got = {d.name: d for d in ulog.data_list}
    # the tricopter preset has propulsion and a servo; and copterlab's own ring-state topic
    # (the estimator's and raw sensors' topics need a board: tests/validation/test_boards.py)
    assert set(got) == (set(px4.FORMATS) - set(px4.BOARD_TOPICS)) | {"copterlab_vortex_ring"}
    ulog_type = {"uint64_t", "uint32_t", "uint16_t", "uint8_t", "int32_t", "float", "double",
                 "bool"}
    for name, fmt in px4.FORMATS.items():
        if name in px4.BOARD_TOPICS:
            continue
        types = {f.field_name: f.type_str for f in got[name].field_data}
        want = {}
        for f in fmt.fields:
            if f.is_padding:
                continue
            assert f.type in ulog_type
            for k in range(f.count) if f.count else [None]:
                want[f.name if k is None else f"{f.name}[{k}]"] = f.type
        assert types == want, name


def test_timestamps_are_microseconds_monotonic_per_topic(ulog, flown):
    t_us = np.round(read_log(flown / "log.csv")["time_s"] * 1e6)
    assert ulog.start_timestamp == 0
    for d in ulog.data_list:
        ts = d.data["timestamp"].astype(np.int64)
        assert np.all(np.diff(ts) > 0), d.name
        np.testing.assert_array_equal(ts, t_us)


def test_values_equal_the_csv_log_within_float32(ulog, flown):
    c = read_log(flown / "log.csv")
    lp = ulog.get_dataset("vehicle_local_position").data
    for f, col in (("x", "pos_n_m"), ("y", "pos_e_m"), ("z", "pos_d_m"), ("vx", "vel_n_m_s"),
                   ("vy", "vel_e_m_s"), ("vz", "vel_d_m_s"), ("heading", "yaw_rad"),
                   ("dist_bottom", "altitude_m")):
        np.testing.assert_array_equal(lp[f], _f32(c[col]), err_msg=f)
    acc = np.gradient(c["vel_d_m_s"], c["time_s"])
    np.testing.assert_array_equal(lp["az"], _f32(acc))
    assert np.all(lp["xy_valid"] == 1) and np.all(lp["z_valid"] == 1)
    assert np.all(lp["ref_lat"] == HOME_LAT_DEG) and np.all(lp["ref_lon"] == HOME_LON_DEG)
    assert np.all(lp["ref_alt"] == np.float32(HOME_ALT_M))
    att = ulog.get_dataset("vehicle_attitude").data
    for k, col in enumerate(("q_w", "q_x", "q_y", "q_z")):
        np.testing.assert_array_equal(att[f"q[{k}]"], _f32(c[col]))
    av = ulog.get_dataset("vehicle_angular_velocity").data
    for k, col in enumerate(("p_rad_s", "q_rad_s", "r_rad_s")):
        np.testing.assert_array_equal(av[f"xyz[{k}]"], _f32(c[col]))
    tsp = ulog.get_dataset("trajectory_setpoint").data
    lsp = ulog.get_dataset("vehicle_local_position_setpoint").data
    for k, ax in enumerate("ned"):
        np.testing.assert_array_equal(tsp[f"position[{k}]"], _f32(c[f"ref_pos_{ax}_m"]))
        np.testing.assert_array_equal(tsp[f"velocity[{k}]"], _f32(c[f"ref_vel_{ax}_m_s"]))
        np.testing.assert_array_equal(tsp[f"acceleration[{k}]"], _f32(c[f"ref_acc_{ax}_m_s2"]))
        np.testing.assert_array_equal(lsp["xyz"[k]], _f32(c[f"ref_pos_{ax}_m"]))
        np.testing.assert_array_equal(lsp["v" + "xyz"[k]], _f32(c[f"ref_vel_{ax}_m_s"]))
    np.testing.assert_array_equal(tsp["yaw"], _f32(c["ref_yaw_rad"]))
    np.testing.assert_array_equal(tsp["yawspeed"], _f32(c["ref_yaw_rate_rad_s"]))
    assert np.all(np.isnan(tsp["jerk[0]"]))
    mot = ulog.get_dataset("actuator_motors").data
    for i in range(3):
        np.testing.assert_array_equal(mot[f"control[{i}]"], _f32(c[f"rotor{i + 1}_throttle"]))
    assert np.all(np.isnan(mot["control[3]"]))  # unused outputs: NaN (disarmed)
    sv = ulog.get_dataset("actuator_servos").data
    from copterlab.airframe import load_airframe

    s = load_airframe("tricopter").servos[0]
    lo, hi = s.angle_min_rad, s.angle_max_rad
    np.testing.assert_array_equal(
        sv["control[0]"], _f32((2 * c["servo_tail_cmd_rad"] - hi - lo) / (hi - lo)))
    assert np.all(np.abs(sv["control[0]"]) <= 1.0)
    bat = ulog.get_dataset("battery_status").data
    cap = load_airframe("tricopter").propulsion.battery.capacity_mah
    np.testing.assert_array_equal(bat["voltage_v"], _f32(c["battery_v"]))
    np.testing.assert_array_equal(bat["current_a"], _f32(c["battery_a"]))
    np.testing.assert_array_equal(bat["discharged_mah"], _f32(c["battery_used_mah"]))
    np.testing.assert_array_equal(bat["remaining"], _f32(1 - c["battery_used_mah"] / cap))


def test_flight_review_angles_from_q_match_the_log(ulog, flown):
    """pyulog's q → roll/pitch/yaw (what Flight Review plots) gives the log's ZYX angles:
    the quaternion is body FRD → world NED, scalar first, as PX4's."""
    from pyulog.px4 import PX4ULog

    c = read_log(flown / "log.csv")
    PX4ULog(ulog).add_roll_pitch_yaw()
    att = ulog.get_dataset("vehicle_attitude").data
    for f in ("roll", "pitch", "yaw"):
        np.testing.assert_allclose(att[f], c[f"{f}_rad"], atol=2e-6, err_msg=f)
    assert np.max(np.abs(c["yaw_rad"])) > math.radians(25)  # the mission yaws 30°


def test_setpoint_attitude_and_accelerometer_closed_forms(ulog, flown):
    c = read_log(flown / "log.csv")
    sp = ulog.get_dataset("vehicle_attitude_setpoint").data
    # no reference acceleration: the reference attitude is level at the reference heading
    still = np.all(np.c_[c["ref_acc_n_m_s2"], c["ref_acc_e_m_s2"], c["ref_acc_d_m_s2"]] == 0,
                   axis=1)
    assert still.sum() > 50
    psi = c["ref_yaw_rad"][still]
    np.testing.assert_allclose(sp["q_d[0]"][still], np.cos(psi / 2), atol=1e-7)
    np.testing.assert_allclose(sp["q_d[3]"][still], np.sin(psi / 2), atol=1e-7)
    np.testing.assert_allclose(sp["q_d[1]"][still], 0.0, atol=1e-7)
    # resting on the ground after touchdown (motors off): the accelerometer reads −g on
    # body z and the gyro nothing
    lp = ulog.get_dataset("vehicle_land_detected").data
    sc = ulog.get_dataset("sensor_combined").data
    rest = np.zeros(len(c["time_s"]), dtype=bool)
    rest[-30:] = True  # the run ends 1 s after touchdown: its last 0.3 s, settled
    assert np.all(lp["landed"][rest] == 1)
    np.testing.assert_allclose(sc["accelerometer_m_s2[2]"][rest], -G0, atol=2e-3)
    np.testing.assert_allclose(sc["accelerometer_m_s2[0]"][rest], 0.0, atol=2e-3)
    np.testing.assert_allclose(sc["gyro_rad[0]"][rest], 0.0, atol=1e-3)


def test_status_landing_info_and_parameters(ulog, flown):
    summary = json.loads((flown / "summary.json").read_text())
    info = ulog.msg_info_dict
    assert info["sys_name"] == "copterlab"
    assert info["ver_sw"] == version("copterlab")
    assert info["sys_uuid"] == info["vehicle_name"] == "tricopter"
    assert info["copterlab_mission"] == "ulog-short"
    assert info["copterlab_controller"] == "pid"
    assert info["copterlab_px4_msgs"] == "v1.15"
    assert len(ulog.msg_info_multiple_dict["copterlab_segment"]) == 5
    p = ulog.initial_parameters
    assert p["MAV_TYPE"] == 15
    from pyulog.px4 import PX4ULog

    assert PX4ULog(ulog).get_mav_type() == "Tricopter"
    from copterlab.airframe import load_airframe
    from copterlab.control.config import load_gains

    g = load_gains(load_airframe("tricopter"))
    assert p["MC_ROLL_P"] == np.float32(g.att_kp[0])
    assert p["MPC_XY_VEL_P_ACC"] == np.float32(g.vel[0].kp)
    assert p["COPTERLAB_YAWRATE_P"] == np.float32(g.rate[2].kp)
    assert p["BAT1_N_CELLS"] == 4 and isinstance(p["BAT1_N_CELLS"], int)
    st = ulog.get_dataset("vehicle_status").data
    assert np.all(st["vehicle_type"] == px4.VEHICLE_TYPE_ROTARY_WING)
    assert np.all(st["is_vtol"] == 0)
    land = ulog.get_dataset("vehicle_land_detected").data
    t = read_log(flown / "log.csv")["time_s"]
    td = summary["events"]["touchdown_time_s"]
    assert summary["events"]["touchdown"]
    assert land["landed"][0] == 1 and land["landed"][-1] == 1
    assert not np.any(land["landed"][(t > 0.5) & (t < td - 0.05)])
    assert np.all(st["arming_state"][t >= td] == px4.ARMING_STATE_DISARMED)
    assert np.all(st["arming_state"][t < td] == px4.ARMING_STATE_ARMED)
    # Flight Review's flight-mode changes: takeoff, mission, land
    modes = [m for _, m in st_modes(ulog)]
    assert modes == [px4.NAVIGATION_STATE_AUTO_TAKEOFF, px4.NAVIGATION_STATE_AUTO_MISSION,
                     px4.NAVIGATION_STATE_AUTO_LAND]
    msgs = [m.message for m in ulog.logged_messages]
    assert any(m.startswith("touchdown at") for m in msgs)
    assert msgs[-1].startswith("run ended")


def test_closed_forms_of_the_reference_attitude_and_rates():
    # accelerating north at a: the thrust tilts forward, pitch = −atan(a/g), nose down
    a = 2.0
    q = reference_attitude(np.array([[a, 0.0, 0.0]]), np.array([0.0]))[0]
    assert math.isclose(2 * math.atan2(q[2], q[0]), -math.atan(a / G0), abs_tol=1e-12)
    assert abs(q[1]) < 1e-15 and abs(q[3]) < 1e-15
    # the cascade's own thrust-vector → attitude kernel, on random references
    from copterlab.control.cascade import _thrust_vector_to_attitude

    rng = np.random.default_rng(3)
    acc = rng.normal(0.0, 4.0, (300, 3))
    psi = rng.uniform(-math.pi, math.pi, 300)
    mine = reference_attitude(acc, psi)
    theirs = np.array([_thrust_vector_to_attitude(a[0], a[1], min(a[2] - G0, -0.1 * G0), y)
                       for a, y in zip(acc, psi, strict=True)])
    np.testing.assert_allclose(mine, theirs, atol=1e-12)
    # a constant yaw rate r: body rates (0, 0, r)
    t = np.linspace(0.0, 2.0, 201)
    r = 0.7
    qs = np.c_[np.cos(r * t / 2), 0 * t, 0 * t, np.sin(r * t / 2)]
    np.testing.assert_allclose(body_rates_of(qs, t)[1:-1], [[0.0, 0.0, r]] * 199, atol=1e-5)


def test_quad_and_a_servo_less_airframe_without_propulsion(tmp_path):
    """quad-x-f450: MAV_TYPE 2, no servo topic; the builders' tricopter has no propulsion:
    motors are the commanded rotor speed over speed_max, and no battery topic."""
    from builders import make_tricopter
    from copterlab.airframe import load_airframe
    from copterlab.missions import mission_from_toml
    from copterlab.sim.flights.flight import fly_mission

    m = mission_from_toml(MISSION, file="short.toml")
    quad = load_airframe("quad-x-f450")
    f = fly_mission(quad, m)
    u = pyulog.ULog(str(run_ulog(f.result.columns(), quad, summary=f.summary()).write(
        tmp_path / "q.ulg")))
    assert u.initial_parameters["MAV_TYPE"] == 2
    names = {d.name for d in u.data_list}
    assert "actuator_servos" not in names and "battery_status" in names
    assert u.get_dataset("actuator_outputs").data["noutputs"][0] == 4
    tri = make_tricopter()
    f = fly_mission(tri, m)
    cols = f.result.columns()
    u = pyulog.ULog(str(run_ulog(cols, tri, summary=f.summary()).write(tmp_path / "t.ulg")))
    names = {d.name for d in u.data_list}
    assert "battery_status" not in names and "actuator_servos" in names
    mot = u.get_dataset("actuator_motors").data
    wmax = tri.rotors[0].speed_max_rad_s
    np.testing.assert_array_equal(mot["control[0]"], _f32(cols["rotor1_cmd_rad_s"] / wmax))
    assert "BAT1_N_CELLS" not in u.initial_parameters


def test_a_guard_stopped_run_exports_a_partial_ulog(tmp_path):
    from copterlab.airframe import load_airframe
    from copterlab.io import save_result
    from copterlab.missions import mission_from_toml
    from copterlab.sim.flights.flight import fly_mission

    a = load_airframe("tricopter")
    f = fly_mission(a, mission_from_toml(MISSION, file="short.toml"), flyaway_distance_m=0.02)
    assert f.exit_status == "flew away"
    run = tmp_path / "run"
    save_result(f.result, run, summary=f.summary())
    r = export_ulog(run)
    assert r.partial and r.exit_status == "flew away" and r.path == run / "log.ulg"
    u = pyulog.ULog(str(r.path))
    assert u.msg_info_dict["copterlab_exit_status"] == "flew away"
    lvl = {m.message.split(":")[0]: m.log_level_str() for m in u.logged_messages}
    assert lvl["partial run"] == "WARNING" and lvl["guard flew away"] == "ERROR"
    n = len(read_log(run / "log.csv")["time_s"])
    assert len(u.get_dataset("vehicle_local_position").data["x"]) == n
    # the CLI says so on one line and exits 0
    p = _cli("export", "ulog", str(run), "--out", str(tmp_path / "x.ulg"))
    assert p.returncode == 0, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "partial run: flew away" in lines[0]
    assert len(pyulog.ULog(str(tmp_path / "x.ulg")).get_dataset("vehicle_status").data[
        "timestamp"]) == n
    # a log cut short (a row cut mid-way, or rows missing against summary.json's
    # n_samples) is not a flight the run folder committed: one line naming the file, exit 2
    # (the folder's writers rename whole files into place, so only damage does this)
    text = (run / "log.csv").read_text()
    head, last = text.rstrip("\n").rsplit("\n", 1)
    for cut, why in ((head + "\n" + ",".join(last.split(",")[:5]), "last row is cut short"),
                     (head + "\n", f"{n - 1} rows where summary.json records {n}")):
        (run / "log.csv").write_text(cut)
        for cmd in (("export", "ulog", str(run), "--out", str(tmp_path / "y.ulg")),
                    ("replay", str(run))):
            p = _cli(*cmd)
            assert p.returncode == 2, (cmd, p.stderr)
            lines = p.stderr.strip().splitlines()
            assert len(lines) == 1 and "log.csv: truncated" in lines[0] and why in lines[0]
        assert not (tmp_path / "y.ulg").exists() and not (run / "report.html").exists()


FULL = ("time_s,pos_n_m,pos_e_m,pos_d_m,vel_n_m_s,vel_e_m_s,vel_d_m_s,q_w,q_x,q_y,q_z,"
        "p_rad_s,q_rad_s,r_rad_s\n0,0,0,0,0,0,0,1,0,0,0,0,0,0\n")


@pytest.mark.parametrize("setup, rule", [
    (lambda d: None, "log.csv: missing: not a run folder"),
    (lambda d: (d / "log.csv").write_text(FULL), "summary.json: missing: not a run folder"),
    (lambda d: ((d / "log.csv").write_text("time_s,pos_n_m\n0,0\n"),
                (d / "summary.json").write_text('{"airframe": "tricopter"}')),
     "column 'pos_e_m' missing"),
    (lambda d: ((d / "log.csv").write_text(FULL),
                (d / "summary.json").write_text('{"airframe": "no-such"}')),
     "airframe 'no-such'"),
    (lambda d: ((d / "log.csv").write_text("nope\n"), (d / "summary.json").write_text("{}")),
     "not a copterlab log"),
    (lambda d: ((d / "log.csv").write_text(FULL),
                (d / "summary.json").write_text('{"airframe": "tricopter"}')),
     "3 rotors, but the log has 0"),
])
def test_bad_run_folders_are_one_line_exit_2(tmp_path, setup, rule):
    d = tmp_path / "r"
    d.mkdir()
    setup(d)
    p = _cli("export", "ulog", str(d))
    assert p.returncode == 2
    assert "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1
    assert rule in p.stderr, p.stderr
    assert not (d / "log.ulg").exists()


def test_existing_file_needs_force(flown):
    p = _cli("export", "ulog", str(flown))
    assert p.returncode == 2 and "--force" in p.stderr
    p = _cli("export", "ulog", str(flown), "--force", "--json")
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert d["partial"] is False and d["path"].endswith("log.ulg")


def test_the_vortex_ring_flag_is_copterlabs_own_topic(flown, ulog):
    """rotor{n}_vrs of the log as copterlab_vortex_ring.weight[n - 1], NaN past the
    vehicle's rotors (docs/dynamics.md, "Vortex-ring and turbulent-wake states")."""
    cols = read_log(flown / "log.csv")
    d = ulog.get_dataset("copterlab_vortex_ring").data
    assert np.all(d["n_rotors"] == 3)
    for i in range(12):
        got = d[f"weight[{i}]"]
        if i < 3:
            np.testing.assert_array_equal(got, _f32(cols[f"rotor{i + 1}_vrs"]))
        else:
            assert np.all(np.isnan(got))
