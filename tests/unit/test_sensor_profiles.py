"""Sensor profiles: the shipped files, their validation, and the rules a run checks."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from copterlab.errors import InputError, SensorError
from copterlab.estimation import pack_estimator
from copterlab.sensors import list_profiles, load_profile, pack_sensors, profile_from_dict
from copterlab.sensors.pack import SN_GPS, SN_IMU, SN_MAG, SP_IDEAL, SP_ON, SP_RATIO


def test_shipped_profiles_and_their_sensors():
    assert {"ideal", "pixhawk", "pixhawk-lidar", "kk2", "kk"} <= set(list_profiles())
    assert load_profile("kk").sensors == ("gyro",)  # no accelerometer: rate mode only
    assert load_profile("kk2").sensors == ("gyro", "accel")
    assert load_profile("pixhawk").sensors == ("gyro", "accel", "baro", "gps", "mag")
    assert "rangefinder" in load_profile("pixhawk-lidar").sensors
    ideal = load_profile("ideal")
    assert ideal.ideal and pack_sensors(ideal, dt=1e-3)[SP_IDEAL] == 1.0


def test_pixhawk_numbers_are_the_datasheets():
    p = load_profile("pixhawk")
    # MPU-6000: 0.005 °/s/√Hz and 400 µg/√Hz; M8N 2.5 m CEP split into wander and noise
    assert p.imu.gyro.noise_density == pytest.approx(math.radians(0.005), rel=1e-3)
    assert p.imu.accel.noise_density == pytest.approx(400e-6 * 9.80665, rel=1e-3)
    sigma_h = math.hypot(p.gps.pos_noise_m[0], p.gps.wander_m[0])
    assert sigma_h == pytest.approx(2.5 / 1.1774, rel=0.01)
    assert p.gps.latency_s == 0.11 and p.gps.rate_hz == 5


def test_extends_overrides_table_by_table(tmp_path):
    f = tmp_path / "mine.toml"
    f.write_text('extends = "pixhawk"\n[gps]\nrate_hz = 10\n')
    p = load_profile(f)
    assert p.gps.rate_hz == 10 and p.gps.latency_s == 0.11  # the rest of [gps] kept
    assert p.imu == load_profile("pixhawk").imu


@pytest.mark.parametrize(("data", "fragment"), [
    ({"imu": {"rate_hz": 100, "gyro": {"noise_density_rad_s_rthz": -1.0}}},
     "imu.gyro.noise_density_rad_s_rthz: must be >= 0"),
    ({"baro": {"rate_hz": 50, "noise_m": -0.1}}, "baro.noise_m: must be >= 0"),
    ({"gps": {"rate_hz": 5, "pos_noise_m": [1.0, -1.0]}}, "gps.pos_noise_m"),
    ({"gps": {"rate_hz": 5, "latency_s": 0.9}}, "gps.latency_s: must be shorter than 4"),
    ({"gps": {"rate_hz": 0}}, "gps.rate_hz: must be > 0"),
    ({"gps": {"latency_s": 0.1}}, "gps.rate_hz: missing required value"),
    ({"imu": {"rate_hz": 100, "gyro": {"noise_densty_rad_s_rthz": 1.0}}}, "did you mean"),
    ({"imu": {"rate_hz": 100}}, "needs a gyro or an accelerometer"),
    ({"rangefinder": {"rate_hz": 10, "min_m": 5, "max_m": 1}}, "rangefinder.max_m"),
    ({"mag": {"rate_hz": 10, "inclination_deg": 95}}, "mag.inclination_deg"),
    ({"gps": {"rate_hz": 5, "outages_s": [[3, 1]]}}, "gps.outages_s.1"),
    ({"ideal": True, "gps": {"rate_hz": 5}}, "an ideal profile lists no sensor tables"),
])
def test_bad_profiles_fail_on_one_line_naming_the_key(data, fragment):
    with pytest.raises(SensorError) as e:
        profile_from_dict({"name": "bad", **data}, file="bad.toml")
    msg = str(e.value)
    assert fragment in msg and msg.startswith("bad.toml: ") and "\n" not in msg
    assert isinstance(e.value, InputError)  # the CLI's exit status 2


def test_unknown_profile_lists_the_shipped_ones():
    with pytest.raises(SensorError) as e:
        load_profile("pixhawk4")
    assert "no sensor profile named 'pixhawk4'" in str(e.value)
    for name in list_profiles():
        assert name in str(e.value)


def test_rules_of_the_run():
    p = load_profile("pixhawk")
    with pytest.raises(SensorError, match=r"imu.rate_hz: 1000 Hz is faster than the physics"):
        pack_sensors(p, dt=0.002)
    with pytest.raises(SensorError, match=r"gps.latency_s: 0.11 s is not shorter than the run"):
        pack_sensors(p, dt=1e-3, duration_s=0.1)
    slow = dataclasses.replace(p, imu=dataclasses.replace(p.imu, rate_hz=100.0))
    with pytest.raises(SensorError, match=r"imu.lpf_hz: 98 Hz is not below the physics Nyquist"):
        pack_sensors(slow, dt=0.01)
    with pytest.raises(InputError, match="the EKF needs a gyro and an accelerometer"):
        kk = load_profile("kk")
        pack_estimator("ekf", pack_sensors(kk, dt=1e-3), kk)
    with pytest.raises(InputError, match="unknown estimator 'ukf'"):
        pack_estimator("ukf", pack_sensors(p, dt=1e-3), p)


def test_rates_that_do_not_divide_the_physics_rate_are_kept_on_average():
    SP = pack_sensors(load_profile("pixhawk"), dt=1e-3)
    assert SP[SP_RATIO + SN_MAG] == pytest.approx(1000 / 75)  # sampled with < 1 step jitter
    assert SP[SP_RATIO + SN_IMU] == 1.0 and SP[SP_RATIO + SN_GPS] == 200.0
    assert np.all(SP[SP_ON : SP_ON + 3] == 1.0)
