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


@kernel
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
# output slots the frame kernel fills (copterlab.sitl.vehicle), in this order
O_T = 0
O_GYRO = 1  # 3, body FRD, rad/s
O_ACCEL = 4  # 3, specific force, body FRD, m/s²
O_POS = 7  # 3, NED, m
O_VEL = 10  # 3, NED, m/s
O_QUAT = 13  # 4, body → world, scalar first
O_RANGE = 17  # rangefinder slant range, m
O_RPM = 18  # one per rotor, rev/min
O_BASE = O_RPM


def json_template(*, rangefinder: bool, n_rpm: int) -> str:
    """The %-format of the reply for the output slots (``O_*``): ArduPilot reads
    timestamp and position as doubles (``%r``: shortest round trip), the rest as floats
    (9 significant digits round-trip a float32)."""
    f = "%.9g"
    v3 = f"[{f},{f},{f}]"
    parts = ['"timestamp":%r', f'"imu":{{"gyro":{v3},"accel_body":{v3}}}',
             '"position":[%r,%r,%r]', f'"velocity":{v3}', f'"quaternion":[{f},{f},{f},{f}]']
    if rangefinder:
        parts.append(f'"rng_1":{f}')
    if n_rpm:
        parts.append('"motor":{"rpm":[' + ",".join([f] * n_rpm) + "]}")
    return "\n{" + ",".join(parts) + "}\n"


def reply_slots(*, rangefinder: bool, n_rpm: int) -> list[int]:
    """The output slots :func:`json_template` formats, in its order."""
    slots = list(range(O_RANGE))
    if rangefinder:
        slots.append(O_RANGE)
    return slots + list(range(O_RPM, O_RPM + n_rpm))
