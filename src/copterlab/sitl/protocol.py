"""ArduPilot's JSON SITL protocol: the servo packets and the JSON reply (layer 10).

ArduPilot's side (``libraries/SITL/SIM_JSON.cpp``, ``libraries/SITL/examples/JSON/
readme.md``) sends one UDP datagram a frame, little-endian::

    uint16 magic = 18458, uint16 frame_rate, uint32 frame_count, uint16 pwm[16]   (40 bytes)
    uint16 magic = 29569, uint16 frame_rate, uint32 frame_count, uint16 pwm[32]   (72 bytes)

(the second with ``SERVO_32_ENABLE = 1``) and reads back one JSON object framed by
newlines, ``"\\n{...}\\n"``. Its reader is not a JSON parser: it finds each key with
``strstr`` and reads the value right after ``"key":`` (vectors with ``sscanf("[%f, %f,
%f]")``), so the reply is written compact, without spaces after ``:``, and no key is a
substring of another key sent.

:func:`decode_header` is the one validator, compiled (the server calls it inside the
per-frame kernel); :func:`parse_packet` is it for Python callers. :func:`encode_packet`
builds a packet as ArduPilot does (tests, the benchmark client).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

import numpy as np

from copterlab.jit import kernel

MAGIC_16 = 18458
MAGIC_32 = 29569
HEADER_BYTES = 8  # magic, frame_rate, frame_count
SIZE_16 = HEADER_BYTES + 2 * 16
SIZE_32 = HEADER_BYTES + 2 * 32
MAX_PACKET = 2048  # receive buffer: anything longer is cut and then fails the size check

# decode_header's verdicts (> 0: a valid packet of that many channels)
BAD_SIZE = -1  # neither 40 nor 72 bytes
BAD_MAGIC = -2  # a known size but not its magic
BAD_RATE = -3  # frame_rate 0
BAD_NAMES = {BAD_SIZE: "size", BAD_MAGIC: "magic", BAD_RATE: "frame_rate"}

# the header's fields (decode_header's out array)
H_RATE = 0
H_COUNT = 1
H_SIZE = 2


@kernel
def _u16(buf: np.ndarray, i: int) -> int:
    return int(buf[i]) | (int(buf[i + 1]) << 8)


@kernel
def pwm_at(buf: np.ndarray, channel: int) -> int:
    """PWM (µs) of output ``channel`` (0-based) of a validated packet in ``buf``."""
    return _u16(buf, HEADER_BYTES + 2 * channel)


@kernel(python=True)
def decode_header(buf: np.ndarray, n: int, out: np.ndarray) -> int:
    """Validate the ``n`` bytes of ``buf`` (uint8) as an ArduPilot servo packet: returns
    the channel count (16 or 32) and writes frame_rate and frame_count into ``out``, or
    a negative verdict (``BAD_SIZE``, ``BAD_MAGIC``, ``BAD_RATE``) and leaves ``out``."""
    if n == SIZE_16:
        magic, channels = MAGIC_16, 16
    elif n == SIZE_32:
        magic, channels = MAGIC_32, 32
    else:
        return BAD_SIZE
    if _u16(buf, 0) != magic:
        return BAD_MAGIC
    rate = _u16(buf, 2)
    if rate == 0:
        return BAD_RATE
    out[H_RATE] = rate
    out[H_COUNT] = _u16(buf, 4) | (_u16(buf, 6) << 16)
    return channels


@dataclass(frozen=True)
class ServoPacket:
    """A valid servo packet: frame rate (Hz), frame count and the PWM of each output (µs)."""

    frame_rate: int
    frame_count: int
    pwm: tuple[int, ...]


class PacketError(ValueError):
    """A datagram that is not a servo packet; ``kind`` is "size", "magic" or "frame_rate"."""

    def __init__(self, kind: str, detail: str) -> None:
        self.kind = kind
        super().__init__(f"bad packet ({kind}): {detail}")


def parse_packet(data: bytes) -> ServoPacket:
    """``data`` as a :class:`ServoPacket` (:func:`decode_header`'s rules); PacketError
    when it is not one."""
    n = len(data)
    buf = np.zeros(max(n, HEADER_BYTES), dtype=np.uint8)
    buf[:n] = np.frombuffer(data, dtype=np.uint8)
    hdr = np.zeros(3)
    ch = decode_header(buf, n, hdr)
    if ch < 0:
        kind = BAD_NAMES[ch]
        detail = {BAD_SIZE: f"{n} bytes, expected {SIZE_16} or {SIZE_32}",
                  BAD_MAGIC: f"magic {int(buf[0]) | int(buf[1]) << 8} for {n} bytes, expected "
                             f"{MAGIC_16 if n == SIZE_16 else MAGIC_32}",
                  BAD_RATE: "frame_rate 0"}[ch]
        raise PacketError(kind, detail)
    pwm = struct.unpack_from(f"<{ch}H", data, HEADER_BYTES)
    return ServoPacket(int(hdr[H_RATE]), int(hdr[H_COUNT]), pwm)


def encode_packet(frame_rate: int, frame_count: int, pwm, *, channels: int | None = None
                  ) -> bytes:
    """A servo packet as ArduPilot sends it: 16 channels (magic 18458) or 32 (magic 29569;
    the default when ``pwm`` has more than 16 values); missing channels are 0."""
    pwm = [int(p) for p in pwm]
    channels = channels or (32 if len(pwm) > 16 else 16)
    if channels not in (16, 32) or len(pwm) > channels:
        raise ValueError(f"channels must be 16 or 32 and hold every pwm value, got "
                         f"{channels} for {len(pwm)}")
    pwm += [0] * (channels - len(pwm))
    magic = MAGIC_16 if channels == 16 else MAGIC_32
    return struct.pack(f"<HHI{channels}H", magic, frame_rate, frame_count, *pwm)


# --- the JSON reply ------------------------------------------------------------------------
# The reply's values, in the order the frame kernel writes them (copterlab.sitl.vehicle):
# timestamp (s); gyro (3, body FRD, rad/s); specific force (3, body FRD, m/s²); position
# (3, NED, m); velocity (3, NED, m/s); quaternion (4, body → world, scalar first); then
# as fitted: the rangefinder's slant range (m), each rotor's speed (rev/min), the
# battery's voltage (V) and current (A).
FLOAT_MARK = 1  # a value ArduPilot reads as a float: 9 significant digits
DOUBLE_MARK = 2  # a value it reads as a double (timestamp, position): 17 digits


def json_template(*, rangefinder: bool, n_rpm: int, battery: bool = False) -> bytes:
    """The reply with a mark byte where each output slot's value goes (``O_*`` order):
    ``FLOAT_MARK`` for what ArduPilot reads as a float (9 significant digits round-trip a
    float32), ``DOUBLE_MARK`` for timestamp and position, which it reads as doubles.
    :func:`write_reply` fills it in."""
    f, d = chr(FLOAT_MARK), chr(DOUBLE_MARK)
    v3 = f"[{f},{f},{f}]"
    parts = [f'"timestamp":{d}', f'"imu":{{"gyro":{v3},"accel_body":{v3}}}',
             f'"position":[{d},{d},{d}]', f'"velocity":{v3}', f'"quaternion":[{f},{f},{f},{f}]']
    if rangefinder:
        parts.append(f'"rng_1":{f}')
    if n_rpm:
        parts.append('"motor":{"rpm":[' + ",".join([f] * n_rpm) + "]}")
    if battery:
        parts.append(f'"battery":{{"voltage":{f},"current":{f}}}')
    return ("\n{" + ",".join(parts) + "}\n").encode("ascii")


@kernel
def _put_digits(m: int, nd: int, buf: np.ndarray, pos: int) -> int:
    div = 1
    for _ in range(nd - 1):
        div *= 10
    for _ in range(nd):
        q = m // div
        buf[pos] = 48 + q
        pos += 1
        m -= q * div
        div //= 10
    return pos


@kernel
def _scaled(v: float, digits: int, e: int) -> int:
    """round(v · 10^(digits − 1 − e)): v's leading ``digits`` digits as an integer."""
    if e < 290:
        return int(round(v * 10.0 ** (digits - 1 - e)))
    return int(round(v / 10.0 ** (e - digits + 1)))


@kernel
def put_number(v: float, digits: int, buf: np.ndarray, pos: int) -> int:
    """Write ``v`` rounded to ``digits`` significant digits into ``buf`` at ``pos`` as
    JSON and C's ``strtod`` read it (positional for exponents −5..15, ``1.5e-07``
    otherwise, trailing zeros dropped; ``nan``, ``inf`` for the non-finite); returns the
    position after it."""
    if v != v:
        buf[pos] = 110
        buf[pos + 1] = 97
        buf[pos + 2] = 110
        return pos + 3
    if v < 0.0:
        buf[pos] = 45
        pos += 1
        v = -v
    if v == np.inf:
        buf[pos] = 105
        buf[pos + 1] = 110
        buf[pos + 2] = 102
        return pos + 3
    if v < 1e-280:
        buf[pos] = 48
        return pos + 1
    e = int(math.floor(math.log10(v)))
    top = 1
    for _ in range(digits):
        top *= 10
    m = _scaled(v, digits, e)
    if m < top // 10:  # log10 a little high
        e -= 1
        m = _scaled(v, digits, e)
    if m >= top:  # rounded up to the next power of ten (or log10 a little low)
        m = (m + 5) // 10
        e += 1
    nd = digits
    while nd > 1 and m % 10 == 0:
        m //= 10
        nd -= 1
    if -5 <= e < 0:
        buf[pos] = 48
        buf[pos + 1] = 46
        pos += 2
        for _ in range(-e - 1):
            buf[pos] = 48
            pos += 1
        return _put_digits(m, nd, buf, pos)
    if 0 <= e <= 15:
        if nd <= e + 1:  # an integer
            pos = _put_digits(m, nd, buf, pos)
            for _ in range(e + 1 - nd):
                buf[pos] = 48
                pos += 1
            return pos
        div = 1
        for _ in range(nd - e - 1):
            div *= 10
        pos = _put_digits(m // div, e + 1, buf, pos)
        buf[pos] = 46
        return _put_digits(m % div, nd - e - 1, buf, pos + 1)
    # scientific: d.ddde±x
    div = 1
    for _ in range(nd - 1):
        div *= 10
    pos = _put_digits(m // div, 1, buf, pos)
    if nd > 1:
        buf[pos] = 46
        pos = _put_digits(m % div, nd - 1, buf, pos + 1)
    buf[pos] = 101
    pos += 1
    if e < 0:
        buf[pos] = 45
        pos += 1
        e = -e
    ne = 1 if e < 10 else (2 if e < 100 else 3)
    return _put_digits(e, ne, buf, pos)


@kernel
def write_reply(template: np.ndarray, values: np.ndarray, buf: np.ndarray) -> int:
    """The reply: ``template`` (:func:`json_template`, as uint8) with its marks replaced
    by ``values`` in order, written into ``buf``; returns its length in bytes."""
    pos = 0
    j = 0
    for i in range(template.shape[0]):
        c = template[i]
        if c == FLOAT_MARK:
            pos = put_number(values[j], 9, buf, pos)
            j += 1
        elif c == DOUBLE_MARK:
            pos = put_number(values[j], 17, buf, pos)
            j += 1
        else:
            buf[pos] = c
            pos += 1
    return pos


REPLY_MAX = 2048  # bytes: 3 + 12 motors' worth of numbers at 25 characters, and the keys
