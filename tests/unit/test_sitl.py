"""copterlab.sitl in-process: the packet validator, the output tables against ArduPilot's
motor orders, the frame-count rules, the shipped parameter files, and the command's
one-line exit-2 errors. (Over real UDP sockets: tests/validation/test_sitl_udp.py.)"""

from __future__ import annotations

import json
import math
import socket
import struct
import subprocess
import sys

import numpy as np
import pytest

from copterlab.airframe import list_presets, load_airframe
from copterlab.errors import InputError
from copterlab.sitl import (
    PacketError,
    SitlVehicle,
    default_map,
    encode_packet,
    load_map,
    parse_packet,
    pwm_for,
)
from copterlab.sitl.mapping import MapError
from copterlab.sitl.params import SHIPPED_PROFILE, render_sitl_parameters, shipped_file
from copterlab.trim import hover_trim


@pytest.fixture(scope="module")
def tri():
    return load_airframe("tricopter")


def test_packets_as_arducopter_sends_them():
    p16 = struct.pack("<HHI16H", 18458, 400, 7, *range(1000, 1016))
    assert len(p16) == 40 and encode_packet(400, 7, range(1000, 1016)) == p16
    pk = parse_packet(p16)
    assert (pk.frame_rate, pk.frame_count, pk.pwm) == (400, 7, tuple(range(1000, 1016)))
    p32 = struct.pack("<HHI32H", 29569, 1200, 2**32 - 1, *range(32))
    assert len(p32) == 72 and parse_packet(p32).frame_count == 2**32 - 1
    assert parse_packet(p32).pwm == tuple(range(32))
    for data, kind in ((p16[:-1], "size"), (p32 + b"\0", "size"), (b"", "size"),
                       (struct.pack("<H", 29569) + p16[2:], "magic"),
                       (struct.pack("<H", 18458) + p32[2:], "magic"),
                       (p16[:2] + b"\0\0" + p16[4:], "frame_rate")):
        with pytest.raises(PacketError) as e:
            parse_packet(data)
        assert e.value.kind == kind


def test_tricopter_outputs_are_ardupilots_tri_order(tri):
    """AP_MotorsTri: motor 1 right, motor 2 left, motor 4 rear, the yaw servo on output 7."""
    rows = {r["actuator"]: r for r in default_map(tri).rows()}
    ys = {f"rotor {i + 1}": r.position_m[1] for i, r in enumerate(tri.rotors)}
    right = max((a for a in ys if a != "rotor 3"), key=ys.get)
    left = min((a for a in ys if a != "rotor 3"), key=ys.get)
    assert rows[right]["channel"] == 1 and rows[left]["channel"] == 2
    assert rows["rotor 3"]["channel"] == 4  # the tail rotor (on the servo)
    assert rows["servo tail"]["channel"] == 7 and rows["servo tail"]["pwm_trim"] == 1500


@pytest.mark.parametrize("name,azimuths", [
    # AP_MotorsMatrix::setup_quad_matrix: X motors 1..4 at 45, -135, -45, 135 deg;
    # plus at 90, -90, 0, 180 deg (azimuth from the nose, positive to the right)
    ("quad-x-f450", (45, -135, -45, 135)), ("quad-plus-f450", (90, -90, 0, 180))])
def test_quad_outputs_follow_ardupilots_motor_order(name, azimuths):
    a = load_airframe(name)
    for row in default_map(a).rows():
        i = int(row["actuator"].split()[1]) - 1
        az = math.degrees(math.atan2(a.rotors[i].position_m[1], a.rotors[i].position_m[0]))
        want = azimuths[row["channel"] - 1]
        assert abs((az - want + 180) % 360 - 180) < 1.0, (row, az)


def _write(tmp_path, text):
    p = tmp_path / "map.toml"
    p.write_text(text)
    return p


def test_map_file_reads_and_every_rule_is_one_line(tmp_path, tri):
    ok = "".join(f"[[output]]\nchannel = {c}\nrotor = {r}\n" for c, r in ((1, 1), (2, 2), (3, 3)))
    ok += "[[output]]\nchannel = 8\nservo = \"tail\"\npwm_trim = 1520\nreversed = true\n"
    m = load_map(_write(tmp_path, ok), tri)
    assert [o.channel for o in m.outputs] == [1, 2, 3, 8] and m.outputs[3].reversed
    bad = {
        ok.replace("rotor = 3", "rotor = 4"): "has no rotor 4",
        ok.replace('servo = "tail"', 'servo = "rudder"'): "has no servo 'rudder'",
        ok.replace("channel = 3", "channel = 2"): "output 2 already drives rotor 2",
        ok.replace("channel = 8", "channel = 33"): "must be an ArduPilot output 1..32",
        ok.replace("rotor = 3\n", "rotor = 1\n"): "rotor 1 is already on output 1",
        ok.replace("pwm_trim = 1520", "pwm_trim = 2500"): "must lie inside pwm_min..pwm_max",
        ok.replace("[[output]]\nchannel = 3\nrotor = 3\n", ""): "rotor 3 of tricopter on no output",
        ok.replace("reversed = true", "reverse = true"): "unknown key",
        "output = 3\n": "expected an array of tables",
    }
    for text, rule in bad.items():
        with pytest.raises(MapError) as e:
            load_map(_write(tmp_path, text), tri)
        assert rule in str(e.value) and "\n" not in str(e.value), str(e.value)
        assert str(e.value).startswith(str(tmp_path / "map.toml"))


def test_pwm_table_round_trips_the_hover_trim(tri):
    trim = hover_trim(tri)
    v = SitlVehicle(tri)
    pwm = pwm_for(v.output_map, tri, trim.inputs)
    v.feed(encode_packet(400, 0, pwm))
    # each input back within half a microsecond's worth of its range
    step = np.array([1e-3] * 3 + [0.5 * (tri.servos[0].angle_max_rad -
                                         tri.servos[0].angle_min_rad) / 500.0])
    assert np.all(np.abs(v.u - trim.inputs) <= 0.5 * step + 1e-12)
    # the tail servo: PWM above trim tilts the tail thrust to -y (module docstring)
    from copterlab.dynamics import rotor_axis_body

    for p, side in ((2000, -1.0), (1000, 1.0)):
        v.feed(encode_packet(400, 1 if p == 2000 else 2, [*pwm[:6], p]))
        x = v.x.copy()
        x[13 + 3] = v.u[3]  # the servo at its command
        n = rotor_axis_body(v.P, x, 2)
        assert np.sign(n[1]) == side and abs(v.u[3]) == pytest.approx(0.698)


def _snapshot(v):
    return [a.copy() for a in (v.x, v.u, v.ss, v.y, v.out)]


def test_frame_count_rules_in_process(tri):
    """Duplicate: the same reply again, nothing advanced; late frame: no reply, nothing
    changed; lost frames: counted, one frame flown; count 0: back on the ground at t=0."""
    v = SitlVehicle(tri)
    hover = [1600, 1600, 0, 1600, 0, 0, 1500]
    replies = [v.feed(encode_packet(400, k, hover)) for k in range(20)]
    t = [json.loads(r)["timestamp"] for r in replies]
    assert t == pytest.approx([0.0025 * (k + 1) for k in range(20)], abs=1e-12)
    before = _snapshot(v)
    assert v.feed(encode_packet(400, 19, hover)) == replies[-1]
    assert all(np.array_equal(a, b) for a, b in zip(before, _snapshot(v), strict=True))
    assert v.feed(encode_packet(400, 15, hover)) is None
    assert all(np.array_equal(a, b) for a, b in zip(before, _snapshot(v), strict=True))
    r = json.loads(v.feed(encode_packet(400, 25, hover)))
    assert r["timestamp"] == pytest.approx(0.0025 * 21)
    c = v.counters()
    assert (c["frames"], c["duplicates"], c["out_of_order"], c["missed"]) == (21, 1, 1, 5)
    r = json.loads(v.feed(encode_packet(400, 0, hover)))
    assert r["timestamp"] == pytest.approx(0.0025) and v.counters()["resets"] == 1
    assert r["position"][2] == pytest.approx(v.x0[2], abs=1e-4)
    assert len(v.flights()) == 2 and v.flights()[0].time_s[-1] == pytest.approx(0.0025 * 21)


def test_bad_datagrams_change_nothing(tri):
    v = SitlVehicle(tri)
    v.feed(encode_packet(400, 0, [1500] * 16))
    before = _snapshot(v)
    S = v.S.copy()
    for data in (b"", b"\x1a\x48", encode_packet(400, 1, [1500] * 16)[:-2],
                 b"\0" * 40, encode_packet(0, 1, [1500] * 16), bytes(range(72)),
                 b"x" * 5000):
        assert v.feed(data) is None
    assert all(np.array_equal(a, b) for a, b in zip(before, _snapshot(v), strict=True))
    c = v.counters()
    assert (c["bad_size"], c["bad_magic"], c["bad_frame_rate"]) == (4, 2, 1)
    changed = np.flatnonzero(v.S != S)
    from copterlab.sitl.vehicle import SV_BAD_MAGIC, SV_BAD_RATE, SV_BAD_SIZE

    assert set(changed) <= {SV_BAD_SIZE, SV_BAD_MAGIC, SV_BAD_RATE}


def test_sub_steps_are_equal_and_no_longer_than_the_physics_step(tri):
    from copterlab.sitl.vehicle import SV_DT, SV_NSUB

    v = SitlVehicle(tri)
    for rate, n in ((400, 3), (1200, 1), (1000, 1), (333, 4), (50, 20)):
        v.feed(encode_packet(rate, 0, [0] * 16))
        assert int(v.S[SV_NSUB]) == n and v.S[SV_DT] * n == pytest.approx(1.0 / rate)
        assert v.S[SV_DT] <= 1e-3 + 1e-15


def test_imu_reads_specific_force_at_rest(tri):
    v = SitlVehicle(tri)
    for k in range(400):
        r = json.loads(v.feed(encode_packet(400, k, [1000] * 16)))
    # standing on the gear: the accelerometer reads -g along body z, the gyro nothing
    assert r["imu"]["accel_body"] == pytest.approx([0.0, 0.0, -9.80665], abs=2e-3)
    assert r["imu"]["gyro"] == pytest.approx([0, 0, 0], abs=1e-4)
    assert r["quaternion"] == pytest.approx([1, 0, 0, 0], abs=1e-4)


def test_a_profile_without_accelerometer_is_refused(tri):
    with pytest.raises(InputError, match="--sensors kk: ArduPilot needs a gyroscope and an "
                                         "accelerometer"):
        SitlVehicle(tri, profile="kk")


@pytest.mark.parametrize("name", list_presets())
def test_shipped_parameter_files_are_what_the_exporter_writes(name):
    from copterlab.sensors import load_profile

    a = load_airframe(name)
    text = render_sitl_parameters(a, load_profile(SHIPPED_PROFILE))
    assert shipped_file(name).read_text() == text, \
        f"regenerate: copterlab sitl --airframe {name} --params {shipped_file(name)} --force"
    values = dict(line.split(",") for line in text.splitlines() if not line.startswith("#"))
    assert values["SIM_GYR1_RND"] == values["SIM_ACC1_RND"] == "0"
    assert float(values["SIM_BARO_RND"]) == 0.10 and float(values["SIM_MAG_RND"]) == 2.0
    assert values["FRAME_CLASS"] == ("7" if a.n_servos else "1")
    # ArduPilot 4.7-dev's names (its parameter list: tests/validation/test_sitl_ardupilot.py)
    # SIM_GPS1_NOISE: this firmware's sine on the GPS height, sqrt(2) x the vertical 1.4 m
    assert (values["SIM_GPS1_NOISE"], values["SIM_GPS1_HZ"], values["SIM_GPS1_LAG_MS"]) == \
        ("1.9799", "5", "110")
    assert not [k for k in values if k.startswith(("SIM_GPS_", "BATT_"))]
    assert "ArduPilot Copter 4.7-dev (master 9070097)" in text.splitlines()[0]
    funcs = {int(k[5:-9]): int(v) for k, v in values.items() if k.endswith("_FUNCTION")}
    if a.n_servos:
        assert {c: f for c, f in funcs.items() if f} == {1: 33, 2: 34, 4: 36, 7: 39}
    else:
        assert {c: f for c, f in funcs.items() if f} == {1: 33, 2: 34, 3: 35, 4: 36}


def test_a_board_with_a_rangefinder_gets_the_rangefinder_section(tri):
    from copterlab.sensors import load_profile

    text = render_sitl_parameters(tri, load_profile("ideal"))
    values = dict(line.split(",") for line in text.splitlines() if not line.startswith("#"))
    # the SITL driver (type 100) reads the reply's rng_1; limits in metres (4.7-dev names)
    assert (values["RNGFND1_TYPE"], values["RNGFND1_ORIENT"]) == ("100", "25")
    assert float(values["RNGFND1_MIN"]) == 0.0 and float(values["RNGFND1_MAX"]) == 7.0
    assert "RNGFND1_MIN_CM" not in values and "BATT_MONITOR" not in values
    pix = render_sitl_parameters(tri, load_profile("pixhawk"))
    assert "RNGFND1_" not in pix  # pixhawk has no rangefinder


def test_a_bad_firmware_is_one_line_before_any_work(tmp_path):
    out = tmp_path / "r"
    plain = _write(tmp_path, "#!/bin/sh\n")  # not executable
    for args, says in [(("--ardupilot", str(tmp_path / "none")), "no such file"),
                       (("--ardupilot", str(tmp_path)), "not a file"),
                       (("--ardupilot", str(plain)), "not executable"),
                       (("--ardupilot", sys.executable, "--port", "9005"),
                        "--port 9005: with --ardupilot it must be 9002 + 10 N"),
                       (("--ardupilot", sys.executable, "--port", "9012", "--speedup", "0"),
                        "--speedup: must be a positive number")]:
        line = _one_line(_cli(*args, "--out", str(out)))
        assert line.startswith("copterlab: ") and says in line, line
        assert not out.exists() and not (tmp_path / ".r.ardupilot").exists()


def test_a_firmware_that_exits_before_its_first_frame(tmp_path):
    fake = tmp_path / "arducopter"
    fake.write_text("#!/bin/sh\necho starting \"$@\"\necho 'JSON: bad model' >&2\nexit 3\n")
    fake.chmod(0o755)
    out = tmp_path / "r"
    r = _cli("--ardupilot", str(fake), "--port", "9182", "--out", str(out))
    assert r.returncode == 2 and "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    # progress (listening, the MAVLink address) and then the one line that ends it
    assert "MAVLink for a ground station: tcp:127.0.0.1:5940" in r.stderr
    assert [ln for ln in lines if "--ardupilot" in ln] == [lines[-1]]
    assert "ArduPilot exited (status 3) before its first frame: \"JSON: bad model\"" \
        in lines[-1]
    # the run folder is kept: no flight, the firmware's folder with its files and output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["flights"] == 0 and summary["ardupilot"]["exited_by_itself"] is True
    said = (out / "ardupilot" / "arducopter.log").read_text()
    assert "--model JSON:127.0.0.1 -I 18 --speedup 1 --defaults" in said
    from copterlab.sensors import load_profile

    assert (out / "ardupilot" / "tricopter.parm").read_text() == render_sitl_parameters(
        load_airframe("tricopter"), load_profile("ideal"))
    assert "FS_GCS_ENABLE,0" in (out / "ardupilot" / "bench.parm").read_text()


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "copterlab", "sitl", *args],
                          capture_output=True, text=True, timeout=600)


def _one_line(r):
    assert r.returncode == 2 and "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    return lines[0]


def test_bad_input_is_one_line_exit_2(tmp_path):
    assert "no preset named 'nope'" in _one_line(_cli("--airframe", "nope"))
    m = _write(tmp_path, "[[output]]\nchannel = 1\nrotor = 9\n")
    assert "has no rotor 9" in _one_line(_cli("--map", str(m), "--out", str(tmp_path / "r")))
    assert not (tmp_path / "r").exists()
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    try:
        port = s.getsockname()[1]
        line = _one_line(_cli("--port", str(port), "--out", str(tmp_path / "r2")))
        assert f"--port {port}: UDP port already in use" in line
        assert not (tmp_path / "r2").exists()
    finally:
        s.close()


def test_show_map_json():
    r = _cli("--airframe", "quad-plus-f450", "--show-map", "--json")
    assert r.returncode == 0, r.stderr
    rows = json.loads(r.stdout)
    assert sorted(x["channel"] for x in rows) == [1, 2, 3, 4]


def test_numbers_are_written_as_strtod_and_json_read_them():
    """The reply's numbers are formatted in the compiled frame call (protocol.put_number):
    9 significant digits for ArduPilot's floats, 17 for its doubles."""
    from copterlab.sitl.protocol import put_number

    rng = np.random.default_rng(1)
    values = [0.0, -0.0, 1.0, -1.0, 0.0025, 1e-7, 123456.789, 9.80665, 1e20, -3.14159e-12,
              0.99999999999, 9.9999999995, 99999.99999999, 1e-5, 1e-6, 1e15, 1e16, 2.5e300,
              5e-300, *(10.0 ** rng.uniform(-12, 12, 300) * rng.choice([-1, 1], 300))]
    buf = np.zeros(64, dtype=np.uint8)
    for digits, tol in ((9, 5.1e-9), (17, 4e-16)):
        for v in values:
            n = put_number(float(v), digits, buf, 0)
            text = buf[:n].tobytes().decode()
            back = json.loads(text)
            assert float(text) == back
            assert abs(back - v) <= tol * abs(v) + 1e-280, (v, text)
            assert len(text) <= digits + 8
    for v, want in ((0.0025, "0.0025"), (-9.80665, "-9.80665"), (1500.0, "1500"),
                    (1e-7, "1e-7"), (2.5e20, "2.5e20"), (0.0, "0")):
        n = put_number(v, 9, buf, 0)
        assert buf[:n].tobytes().decode() == want


def test_the_output_tables_of_docs_sitl_md_are_the_defaults():
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[2] / "docs" / "sitl.md").read_text()
    rows = [r for r in doc.splitlines() if r.startswith("| `") and "FRAME_CLASS" not in r
            and "/ " in r.split("|")[2]]
    assert len(rows) == 3
    seen = set()
    for r in rows:
        cells = [c.strip() for c in r.strip("|").split("|")]
        names = [n.strip("` ") for n in cells[0].split(",")]
        for name in names:
            a = load_airframe(name)
            got = {o.channel: o.actuator.replace("servo tail", "servo `tail`")
                   for o in default_map(a).outputs}
            want = {ch: c for ch, c in zip((1, 2, 3, 4, 7), cells[2:], strict=True)
                    if c != "—"}
            assert got == want, name
            seen.add(name)
    assert seen == set(list_presets())


def test_battery_reply_is_the_trims_pack_state(tri):
    """At the hover trim the reply's battery voltage and current are the trim's loaded
    pack voltage and current (copterlab.trim solves the same electric model)."""
    trim = hover_trim(tri)
    v = SitlVehicle(tri, start=trim.state(altitude_m=20.0))
    r = json.loads(v.feed(encode_packet(400, 0, pwm_for(v.output_map, tri, trim.inputs))))
    assert r["battery"]["voltage"] == pytest.approx(trim.battery_voltage_v, rel=1e-3)
    assert r["battery"]["current"] == pytest.approx(trim.battery_current_a, rel=1e-2)
    # standing with the motors off: the open-circuit voltage less the avionics' sag
    g = json.loads(SitlVehicle(tri).feed(encode_packet(400, 0, [1000] * 16)))
    prop = tri.propulsion
    assert g["battery"]["current"] == pytest.approx(prop.avionics_current_a
                                                    + prop.servo_current_a)
    assert g["battery"]["voltage"] == pytest.approx(
        4.2 * prop.battery.cells - g["battery"]["current"] * prop.battery.internal_resistance_ohm,
        abs=1e-6)


def test_the_map_example_of_docs_sitl_md_loads(tmp_path, tri):
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[2] / "docs" / "sitl.md").read_text()
    text = doc.split("```toml\n", 1)[1].split("```", 1)[0]
    assert text.startswith("# tri-map.toml")
    m = load_map(_write(tmp_path, text), tri)
    tail = m.outputs[3]
    assert (tail.channel, tail.actuator, tail.reversed) == (8, "servo tail", True)
    v = SitlVehicle(tri, output_map=m)
    v.feed(encode_packet(400, 0, [1000, 1000, 0, 1000, 0, 0, 0, 1600]))
    w = SitlVehicle(tri)
    w.feed(encode_packet(400, 0, [1000, 1000, 0, 1000, 0, 0, 1400]))
    assert v.u[3] == pytest.approx(w.u[3])  # reversed on 8: 1600 there is 1400 on 7
