"""The linearization as the flight board's estimate sees it (LinearModel.measured):
the plant sampled with a zero-order hold, each output through the IMU's filter and the
sample hold's fractional delay (a first-order Thiran all-pass). Checked against closed
forms: the ZOH's half-step delay, the filter's own discrete response, the exact delay."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from copterlab.airframe import load_airframe
from copterlab.linearize import imu_chain, linearize, sensor_chain_tf
from copterlab.sim.loop.sensing import chain_delay_s, resolve_sensing, sensor_chain
from copterlab.trim import hover_trim

DT = 1e-3


@pytest.fixture(scope="module")
def tricopter_model():
    a = load_airframe("tricopter")
    return a, linearize(a, trim=hover_trim(a), outputs=["roll", "p", "yaw"])


def _suite(a, name):
    return resolve_sensing(name).pack(a, dt=DT, duration_s=10.0)[0]


@pytest.mark.parametrize("board", ["pixhawk", "kk2", "kk"])
def test_measured_response_is_the_sampled_plant_times_the_sensor_chain(tricopter_model, board):
    """At ω·dt ≪ 1 the ZOH-sampled plant is G(jω)·e^{−jω dt/2} to O((ω dt)²); the measured
    model divides by that to the sensor chain, whose phase is the filter's plus the
    sample hold's delay ((f_phys/f_imu − 1)/2 steps: 0, 0.5 and 0.75 steps)."""
    a, lm = tricopter_model
    SP = _suite(a, board)
    M = lm.measured(SP)
    assert M.dt == DT and M.noutputs == 3 and M.ninputs == lm.B.shape[1]
    G = lm.to_statespace()
    exact = sensor_chain(SP)
    for w in (3.0, 10.0, 30.0):
        z = np.exp(1j * w * DT)
        ratio = M(z) / (G(1j * w) * np.exp(-0.5j * w * DT))
        want = exact(np.array([w]))[0]
        big = np.abs(G(1j * w)) > 1e-6 * np.abs(G(1j * w)).max()
        # the same chain on every nonzero channel, to the sampling's O((ω dt)²)
        assert np.allclose(ratio[big], want, rtol=(w * DT) ** 2, atol=0)


@pytest.mark.parametrize("board, steps", [("pixhawk", 0.0), ("kk2", 0.5), ("kk", 0.75)])
def test_the_thiran_allpass_carries_the_sample_hold_delay(tricopter_model, board, steps):
    a, _ = tricopter_model
    SP = _suite(a, board)
    b, den, tau, dt = imu_chain(SP)
    assert tau == pytest.approx(steps * dt, abs=1e-15)
    H = sensor_chain_tf(SP)
    w = 1e-2
    z = np.exp(1j * w * DT)
    filt = np.polyval(b[::-1], 1 / z) / np.polyval(den[::-1], 1 / z)
    delay = H(z) / filt
    assert abs(abs(delay) - 1.0) < 1e-12  # all-pass
    assert -np.angle(delay) / w == pytest.approx(tau, rel=1e-6, abs=1e-12)
    # the whole chain's low-frequency delay is what the margins use
    assert -np.angle(H(z)) / w == pytest.approx(chain_delay_s(SP), rel=1e-5)


def test_linearize_cli_reports_the_board_and_refuses_an_unknown_one():
    run = [sys.executable, "-m", "copterlab", "linearize", "tricopter", "--json"]
    out = subprocess.run([*run, "--sensors", "kk"], capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0, out.stderr
    s = json.loads(out.stdout)["sensors"]
    assert s["sensors"] == "kk" and s["dt_s"] == DT
    assert s["chain_delay_s"] == pytest.approx(3.9e-3, abs=0.1e-3)
    phases = list(s["chain_phase_deg"].values())
    assert all(p < 0 for p in phases) and phases == sorted(phases, reverse=True)
    bad = subprocess.run([*run, "--sensors", "nope"], capture_output=True, text=True,
                         timeout=600)
    assert bad.returncode == 2 and bad.stdout == ""
    assert bad.stderr.strip().count("\n") == 0 and "sensors" in bad.stderr
