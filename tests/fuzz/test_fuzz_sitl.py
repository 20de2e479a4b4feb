"""Property-based fuzzing of the SITL packet validator and the vehicle behind it
(copterlab.sitl): random and mutated datagrams never raise, every one the validator
rejects is counted under its fault and changes nothing — a vehicle fed the garbage too
stays bit for bit the twin fed only the valid packets, reply for reply."""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from copterlab.airframe import load_airframe
from copterlab.sitl import PacketError, SitlVehicle, encode_packet, parse_packet

pytestmark = pytest.mark.fuzz

# the issue asks for at least 10 000 packets: examples of 1-6 datagrams each
N = max(1, int(4000 * float(os.environ.get("COPTERLAB_FUZZ_SCALE", "1"))))
KINDS = {"size": "bad_size", "magic": "bad_magic", "frame_rate": "bad_frame_rate"}

_A = load_airframe("tricopter")
MAIN = SitlVehicle(_A)
TWIN = SitlVehicle(_A)
SENT = {"datagrams": 0}

PWM = st.one_of(st.integers(0, 65535), st.integers(900, 2100))
RATES = st.one_of(st.sampled_from([400, 1200, 50, 333, 1000]), st.integers(0, 65535))
VALID = st.builds(lambda r, c, p, ch: encode_packet(r, c, p, channels=ch), RATES,
                  st.one_of(st.integers(0, 40), st.integers(0, 2**32 - 1)),
                  st.lists(PWM, max_size=16), st.sampled_from([16, 32]))


@st.composite
def mutated(draw):
    data = bytearray(draw(VALID))
    for _ in range(draw(st.integers(0, 4))):
        op = draw(st.sampled_from(["flip", "cut", "grow", "set"]))
        if op == "flip" and data:
            i = draw(st.integers(0, len(data) - 1))
            data[i] ^= 1 << draw(st.integers(0, 7))
        elif op == "cut" and data:
            data = data[: draw(st.integers(0, len(data) - 1))]
        elif op == "grow":
            data += draw(st.binary(min_size=1, max_size=40))
        elif op == "set" and len(data) >= 2:
            i = draw(st.integers(0, len(data) - 2))
            data[i : i + 2] = draw(st.integers(0, 65535)).to_bytes(2, "little")
    return bytes(data)


DATAGRAM = st.one_of(VALID, mutated(), st.binary(max_size=120))


def _state(v):
    return [v.x, v.u, v.ss, v.y, v.S[:15]]


@settings(max_examples=N, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(datagrams=st.lists(DATAGRAM, min_size=1, max_size=6))
def test_garbage_changes_nothing(datagrams):
    for data in datagrams:
        SENT["datagrams"] += 1
        before = MAIN.counters()
        try:
            pk = parse_packet(data)
        except PacketError as e:
            assert MAIN.feed(data) is None
            after = MAIN.counters()
            assert after[KINDS[e.kind]] == before[KINDS[e.kind]] + 1
            assert {k: v for k, v in after.items() if k != KINDS[e.kind]} == \
                {k: v for k, v in before.items() if k != KINDS[e.kind]}
            continue
        r_main, r_twin = MAIN.feed(data), TWIN.feed(data)
        assert r_main == r_twin
        if r_main is not None:
            msg = json.loads(r_main)
            assert msg["timestamp"] == pytest.approx(MAIN.time_s) and \
                math.isfinite(msg["timestamp"])
            assert pk.frame_rate > 0
        for a, b in zip(_state(MAIN), _state(TWIN), strict=True):
            assert np.array_equal(a, b)
        assert np.all(np.isfinite(MAIN.x))


def test_at_least_ten_thousand_datagrams_were_fuzzed():
    if SENT["datagrams"] == 0:
        pytest.skip("run with the fuzz test above")
    scale = float(os.environ.get("COPTERLAB_FUZZ_SCALE", "1"))
    if scale >= 1:
        assert SENT["datagrams"] >= 10_000, SENT
