"""The SITL server over real UDP sockets on loopback, the server in another process and
this test speaking ArduPilot's side byte for byte (SIM_JSON.cpp: the servo packet out,
the newline-framed JSON back, read the way its ``strstr``/``sscanf`` reader reads it).

Physics checked: the hover trim's PWM holds the vehicle within the response to the PWM
quantisation (±0.5 µs on every output, propagated through the model's derivative);
full throttle climbs, below the ideal-thrust bound; the tail servo above trim yaws
clockwise (the tail thrust tilted to −y behind the centre of mass); a frame count
back at 0 puts the vehicle back on the ground at time 0; garbage is counted and
ignored; the 32-channel packet flies the same."""

from __future__ import annotations

import json
import multiprocessing
import re
import socket
import struct
from pathlib import Path

import numpy as np
import pytest

from copterlab.airframe import load_airframe
from copterlab.sitl import encode_packet, pwm_for
from copterlab.sitl.mapping import default_map
from copterlab.units import G0

# spawn, not fork: the test process may hold threads (other tests' thread pools)
CTX = multiprocessing.get_context("spawn")
FIRST_REPLY_S = 300.0  # the server's first frame may load (or compile) its kernel
REPLY_S = 5.0


def _serve_child(port: int, airframe: str, start_alt: float | None, out: str, ready,
                 stop) -> None:
    from copterlab.sitl import SitlVehicle
    from copterlab.sitl.server import bind, serve, write_run

    a = load_airframe(airframe)
    start = None
    if start_alt is not None:
        from copterlab.trim import hover_trim

        start = hover_trim(a).state(altitude_m=start_alt)
    v = SitlVehicle(a, start=start)
    sock = bind(port)
    ready.set()
    session = serve(v, sock, stop=stop.is_set, poll_s=0.05)
    sock.close()
    write_run(v, session, Path(out))


class ArduPilotSide:
    """The autopilot's end of the link: sends servo packets, reads the JSON replies."""

    def __init__(self, port: int) -> None:
        self.addr = ("127.0.0.1", port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.count = 0
        self.first = True

    def send_raw(self, data: bytes) -> None:
        self.sock.sendto(data, self.addr)

    def recv(self, timeout: float | None = None) -> bytes | None:
        self.sock.settimeout(timeout if timeout is not None else
                             (FIRST_REPLY_S if self.first else REPLY_S))
        try:
            data, src = self.sock.recvfrom(65536)
        except TimeoutError:
            return None
        assert src == self.addr  # the reply comes from the port we sent to
        self.first = False
        return data

    def frame(self, pwm, *, count: int | None = None, rate: int = 400,
              channels: int | None = None) -> dict:
        """One frame: the packet out, its reply parsed as ArduPilot parses it."""
        self.count = self.count if count is None else count
        self.send_raw(encode_packet(rate, self.count, pwm, channels=channels))
        self.count += 1
        data = self.recv()
        assert data is not None, "no reply"
        return ardupilot_reads(data)

    def fly(self, pwm, seconds: float, rate: int = 400) -> dict:
        r = None
        for _ in range(round(seconds * rate)):
            r = self.frame(pwm, rate=rate)
        return r


_VEC = r"\[([^,\]]+),\s*([^,\]]+),\s*([^,\]]+)(?:,\s*([^,\]]+))?\]"


def ardupilot_reads(data: bytes) -> dict:
    """What SIM_JSON::recv_fdm gets from a datagram: the text between the last two
    newlines, each key found by ``strstr`` (inside its section for imu's), its value
    read right after ``"key":``. Cross-checked against a real JSON parser."""
    text = data.decode("ascii")
    assert text.startswith("\n{") and text.endswith("}\n") and text.count("\n") == 2
    line = text.strip("\n")

    def after(key: str, within: str = "") -> str:
        p = line.find(within) + len(within) if within else 0
        p = line.find(f'"{key}":', p)
        assert p >= 0, key
        return line[p + len(key) + 3:]

    def vec(key, within="", n=3):
        m = re.match(_VEC, after(key, within))
        assert m, key
        return [float(g) for g in m.groups()[:n]]

    got = {"timestamp": float(re.match(r"[-+0-9.eE]+", after("timestamp")).group()),
           "gyro": vec("gyro", '"imu"'), "accel_body": vec("accel_body", '"imu"'),
           "position": vec("position"), "velocity": vec("velocity"),
           "quaternion": vec("quaternion", n=4)}
    ref = json.loads(line)
    assert got["gyro"] == pytest.approx(ref["imu"]["gyro"], rel=1e-6, abs=1e-12)
    assert got["accel_body"] == pytest.approx(ref["imu"]["accel_body"], rel=1e-6, abs=1e-12)
    for k in ("timestamp", "position", "velocity", "quaternion"):
        assert got[k] == pytest.approx(ref[k], rel=1e-6, abs=1e-12)
    return got | {"raw": data, "json": ref}


class Server:
    def __init__(self, tmp_path: Path, airframe: str, start_alt: float | None) -> None:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        self.port = s.getsockname()[1]
        s.close()
        self.out = tmp_path / "run"
        self.ready, self.stop = CTX.Event(), CTX.Event()
        self.proc = CTX.Process(target=_serve_child, args=(
            self.port, airframe, start_alt, str(self.out), self.ready, self.stop))
        self.proc.start()
        assert self.ready.wait(600), "server did not start"
        self.client = ArduPilotSide(self.port)

    def finish(self) -> dict:
        """Stop the server; its run folder's summary."""
        self.stop.set()
        self.proc.join(120)
        assert self.proc.exitcode == 0
        return json.loads((self.out / "summary.json").read_text())


@pytest.fixture
def server(tmp_path, request):
    airframe, start_alt = request.param
    srv = Server(tmp_path, airframe, start_alt)
    yield srv
    if srv.proc.is_alive():
        srv.stop.set()
        srv.proc.join(60)
        if srv.proc.is_alive():
            srv.proc.kill()


def _outputs(airframe, inputs) -> list[int]:
    return pwm_for(default_map(airframe), airframe, inputs)


def _quantisation_response(a, trim, x) -> tuple[float, np.ndarray]:
    """|vertical acceleration| (m/s²) and |angular acceleration| per body axis (rad/s²)
    that half a microsecond on every output can cause at the trim: each output's
    steady effect (rotor speed at its new throttle, servo at its new angle) through the
    model's derivative, summed in absolute value."""
    from copterlab.control.params.hover import hover_point
    from copterlab.dynamics import derivative, pack_params

    P = pack_params(a)
    u = np.array(trim.inputs, dtype=float)
    hp = hover_point(a)
    nr = a.n_rotors
    base = derivative(0.0, x, u, P)
    acc, ang = 0.0, np.zeros(3)
    for i in range(nr + a.n_servos):
        x2, u2 = x.copy(), u.copy()
        if i < nr:
            u2[i] += 0.5e-3  # 0.5 µs of the 1000 µs ESC range
            x2[13 + i] += 0.5e-3 * hp.dthrust_dthrottle[i] / (
                2.0 * a.rotors[i].thrust_coeff * x[13 + i])  # steady speed: dT = 2kΩ dΩ
        else:
            s = a.servos[i - nr]
            da = 0.5 * 0.5 * (s.angle_max_rad - s.angle_min_rad) / 500.0  # 0.5 µs of travel
            u2[i] += da
            x2[13 + i] += da
        d = derivative(0.0, x2, u2, P) - base
        acc += abs(d[5])
        ang += np.abs(d[10:13])
    return acc, ang


HOVER_S = 0.5


def _hover(server, name):
    from copterlab.trim import hover_trim

    a = load_airframe(name)
    trim = hover_trim(a)
    x0 = trim.state(altitude_m=20.0)
    pwm = _outputs(a, trim.inputs)
    r = server.client.fly(pwm, HOVER_S)
    acc, ang = _quantisation_response(a, trim, x0)
    assert r["timestamp"] == pytest.approx(HOVER_S)
    assert abs(r["velocity"][2]) <= acc * HOVER_S
    assert np.all(np.abs(r["gyro"]) <= ang * HOVER_S)
    assert abs(-r["position"][2] - 20.0) <= 0.5 * acc * HOVER_S**2
    # the accelerometer reads the thrust: -g along body z within the same tolerance
    assert abs(r["accel_body"][2] + G0) <= acc + 1e-3
    return a, trim, pwm


@pytest.mark.parametrize("server", [("tricopter", 20.0)], indirect=True)
def test_tricopter_hovers_and_its_tail_servo_yaws_clockwise(server):
    a, trim, pwm = _hover(server, "tricopter")
    c = server.client
    # the tail's thrust tilted to -y behind the centre of mass: r x F = (-l)(-F_y) > 0,
    # clockwise seen from above (positive NED yaw), as AP_MotorsTri expects of PWM above
    # SERVO7_TRIM with SERVO7_REVERSED = 0; below trim the other way
    for d, sign in ((+100, 1.0), (-100, -1.0)):
        c.count = 0  # each from the airborne start (a frame-count reset)
        tilted = list(pwm)
        tilted[6] += d
        r = c.fly(tilted, 0.2)
        assert np.sign(r["gyro"][2]) == sign and abs(r["gyro"][2]) > 0.5, r["gyro"]


@pytest.mark.parametrize("server", [("quad-x-f450", 20.0)], indirect=True)
def test_quad_x_hovers_and_its_motor_order_is_arducopters(server):
    a, trim, pwm = _hover(server, "quad-x-f450")
    c = server.client
    # ArduPilot X (and H): motor 1 front-right, 2 rear-left, 3 front-left, 4 rear-right;
    # motors 1 and 2 spin one way (CCW on X; quad-x-f450 is the H: CW), their reaction
    # torque yaws the body the other way
    on1 = int(next(o.actuator for o in default_map(a).outputs if o.channel == 1).split()[1])
    yaw = -float(a.rotors[on1 - 1].spin)
    for outputs, axis, sign in (((0, 2), 1, 1.0),   # front pair up: nose up, q > 0
                                ((0, 3), 0, -1.0),  # right pair up: roll left, p < 0
                                ((0, 1), 2, yaw)):
        c.count = 0
        p2 = list(pwm)
        for o in outputs:
            p2[o] += 40
        r = c.fly(p2, 0.1)
        assert np.sign(r["gyro"][axis]) == sign and abs(r["gyro"][axis]) > 0.05, r["gyro"]


def _ideal_climb_bound(a, t: float) -> float:
    """Height after t at full thrust from rest with no drag, every rotor at full speed
    from t = 0: ½ (Σ k Ω_max² / m − g) t²."""
    T = sum(r.thrust_coeff * r.speed_max_rad_s**2 for r in a.rotors)
    return 0.5 * (T / a.mass_kg - G0) * t * t


@pytest.mark.parametrize("server", [("tricopter", None)], indirect=True)
def test_full_throttle_climbs_and_a_frame_count_reset_lands_it(server):
    a = load_airframe("tricopter")
    c = server.client
    full = [2000, 2000, 0, 2000, 0, 0, 1500]
    r0 = c.frame(full)
    h0 = -r0["position"][2]
    r = c.fly(full, 1.0)
    h = -r["position"][2] - h0
    # below the ideal bound (the motors spin up in ~0.1 s, the rotors lose thrust to the
    # climb's inflow, the body drags), and clearly up: 3.3 m in the model
    assert 1.0 < h < _ideal_climb_bound(a, 1.0), h
    assert r["velocity"][2] < -2.0  # climbing
    assert -r["accel_body"][2] > G0  # thrust above weight: specific force beyond 1 g
    # SITL restarted: frame count 0 again
    r = c.frame([1000, 1000, 0, 1000, 0, 0, 1500], count=0)
    assert r["timestamp"] == pytest.approx(0.0025)
    assert -r["position"][2] == pytest.approx(h0, abs=1e-3)
    assert np.allclose(r["velocity"], 0.0, atol=1e-2)
    s = server.finish()
    assert s["session"]["counters"]["resets"] == 1 and s["flights"] == 2
    first = json.loads((server.out / "reset-1" / "summary.json").read_text())
    assert first["final_altitude_m"] == pytest.approx(h + h0, abs=0.05)
    assert (server.out / "log.ulg").is_file() and (server.out / "reset-1" / "log.ulg").is_file()


@pytest.mark.parametrize("server", [("tricopter", None)], indirect=True)
def test_garbage_duplicates_late_frames_and_the_32_channel_form(server):
    c = server.client
    idle = [1000, 1000, 0, 1000, 0, 0, 1500]
    for _ in range(10):
        r = c.frame(idle)
    t = r["timestamp"]
    garbage = {
        "bad_size": [b"", b"\x1aH", encode_packet(400, 10, idle)[:-1],
                     encode_packet(400, 10, idle) + b"\0", b"\xff" * 300],
        "bad_magic": [struct.pack("<HHI16H", 18459, 400, 10, *([1500] * 16)),
                      struct.pack("<HHI32H", 18458, 400, 10, *([1500] * 32))],
        "bad_frame_rate": [encode_packet(0, 10, idle)],
    }
    for datagrams in garbage.values():
        for g in datagrams:
            c.send_raw(g)
            assert c.recv(timeout=0.3) is None
    r = c.frame(idle)  # the vehicle carries on as if nothing came
    assert r["timestamp"] == pytest.approx(t + 0.0025)
    # a duplicate (ArduPilot re-sends after a timeout): the same reply, nothing advanced
    c.send_raw(encode_packet(400, c.count - 1, idle))
    assert c.recv() == r["raw"]
    # a late frame: dropped without a reply
    c.send_raw(encode_packet(400, c.count - 3, idle))
    assert c.recv(timeout=0.3) is None
    # SERVO_32_ENABLE: magic 29569, 32 channels, the same vehicle
    r32 = c.frame(idle + [0] * 9 + [1234] * 16, channels=32)
    assert r32["timestamp"] == pytest.approx(t + 0.005)
    for _ in range(3):
        r32 = c.frame(idle, channels=32)
    assert r32["timestamp"] == pytest.approx(t + 0.0125)
    s = server.finish()
    counters = s["session"]["counters"]
    for kind, datagrams in garbage.items():
        assert counters[kind] == len(datagrams), (kind, counters)
    assert counters["duplicates"] == 1 and counters["out_of_order"] == 1
    assert counters["frames"] == 15 and counters["resets"] == 0
