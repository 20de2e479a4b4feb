"""Every step specification of docs/control.md on all six presets, PID and LQR, with the
rotor aerodynamics on (the presets' canonical model) and the shipped gains / the LQR's
Bryson design. The two-preset checks of test_control_design.py are the quick tier; this
sweep is the slow tier (60 nonlinear steps).

The tricopter's (and tricopter-as-published's, the same vehicle: gains/aliases.toml)
PID steps fly the loop-shaping tuner's gains/tricopter.toml; on default.toml its roll
and pitch steps settled in 4.2 s and 2.7 s against 0.62 s (docs/control.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from copterlab.airframe import load_airframe
from copterlab.budget import motor_time_constant
from copterlab.sim.analyses.step import step_response

pytestmark = pytest.mark.slow

PRESETS = ("tricopter", "quad-x-f450", "quad-plus-f450", "tricopter-mtu",
           "tricopter-yang2014", "tricopter-as-published")
KNOWN: set[tuple[str, str, str]] = set()
_XFAIL = pytest.mark.xfail(strict=True, reason="known failure: see the module docstring")


def _cases():
    for n in PRESETS:
        for c in ("pid", "lqr"):
            for a in ("altitude", "roll", "pitch", "yaw", "north"):
                yield pytest.param(n, c, a, marks=_XFAIL if (n, c, a) in KNOWN else (),
                                   id=f"{n}-{c}-{a}")


@pytest.fixture(scope="module")
def airframes():
    return {n: load_airframe(n) for n in PRESETS}


@pytest.mark.parametrize("name,controller,axis", list(_cases()))
def test_step_specification(airframes, name, controller, axis):
    """attitude 10°: settles within max(0.5 s, 8 motor time constants), overshoot < 15 %,
    holding error ≤ 0.2° from the settling time to 3 s after; altitude 1 m within 3 s,
    overshoot < 10 %; yaw 90° within 2 s, servo inside its travel; north 1 m within 4 s."""
    af = airframes[name]
    r = step_response(af, axis, controller=controller, linear=False)
    assert r.status == "ok"
    ts = r.metrics["settling_time_s"]
    assert ts is not None
    if axis in ("roll", "pitch"):
        assert ts < max(0.5, 8.0 * motor_time_constant(af))
        assert r.metrics["overshoot_pct"] < 15.0
        target = r.response[0] + r.size
        k = (r.time_s >= ts) & (r.time_s <= ts + 3.0)
        assert np.max(np.abs(target - r.response[k])) <= math.radians(0.2)
    elif axis == "altitude":
        assert ts < 3.0 and r.metrics["overshoot_pct"] < 10.0
    elif axis == "yaw":
        assert ts < 2.0 and r.servo_limits_ok
    else:
        assert ts < 4.0
