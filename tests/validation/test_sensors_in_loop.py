"""The sensors and estimators in the closed loop: the controller flies on the estimate.

Physics and behaviour, not numbers recorded from a run: a hover on the pixhawk board
holds its true position within the GPS's own error; with only errors the EKF models,
the estimate stays inside its 3σ; a batched vehicle equals its single run and a chunked
run its whole one, with the sensor noise; a board without position sensors is refused
before anything is compiled.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from copterlab import logschema as ls
from copterlab.airframe import load_airframe
from copterlab.errors import InputError
from copterlab.missions import load_mission
from copterlab.sensors import profile_from_dict
from copterlab.sim.loop.sensing import resolve_sensing
from sensor_helpers import MODELLED  # only errors the EKF models


@pytest.fixture(scope="module")
def tricopter():
    return load_airframe("tricopter")


@pytest.fixture(scope="module")
def hover_pixhawk(tricopter):
    from copterlab.sim.flights.flight import fly_mission

    return fly_mission(tricopter, load_mission("hover"), sensors="pixhawk", sensor_seed=1)


def test_hover_on_pixhawk_holds_the_true_position_within_the_gps_error(hover_pixhawk):
    """The controller holds the *estimate* on the reference, so the true position is off
    by what the estimate is off: the GPS's error (white 0.7 m and a 2 m wander per
    horizontal axis, docs/sensors.md) — within 3σ of it, never a fly-away; and not
    exactly on the reference, as the ideal board is."""
    f = hover_pixhawk
    assert f.exit_status in ("completed", "failed requirements")
    c = f.result.columns()
    t = c[ls.TIME]
    late = t > 30.0
    sigma_h = math.hypot(0.7, 2.0)
    for k, ax in enumerate("ne"):
        err = c[ls.POS_NED[k]][late] - c[ls.REFERENCE[k]][late]
        assert np.max(np.abs(err)) < 3.0 * sigma_h, ax
    # the estimate is held on the reference far tighter than the truth is
    e_est = np.hypot(c[ls.EST_POS_NED[0]][late] - c[ls.REFERENCE[0]][late],
                     c[ls.EST_POS_NED[1]][late] - c[ls.REFERENCE[1]][late])
    e_true = np.hypot(c[ls.POS_NED[0]][late] - c[ls.REFERENCE[0]][late],
                      c[ls.POS_NED[1]][late] - c[ls.REFERENCE[1]][late])
    assert np.median(e_est) < np.median(e_true)
    assert np.median(e_true) > 0.05
    assert f.info["sensing"]["estimator"] == "ekf"


def test_the_log_keeps_truth_estimate_sigma_innovations_and_test_ratios(hover_pixhawk):
    c = hover_pixhawk.result.columns()
    for names in (ls.EST_POS_NED, ls.EST_EULER, ls.EST_SD, ls.INNOVATION, ls.TEST_RATIO):
        for n in names:
            assert n in c and c[n].shape == c[ls.TIME].shape, n
    late = c[ls.TIME] > 10.0
    # the GPS has fused: a position σ of the order of the assumed GPS σ (≥ PX4's 0.5 m
    # floor over the 15 s of fixes it averages), the test ratios below the gate
    assert 0.05 < np.median(c["sd_pos_n_m"][late]) < 2.2
    assert np.median(c["test_gps_pos"][late]) < 1.0
    assert np.any(c["innov_gps_pos_n_m"][late] != 0.0)


def test_estimate_stays_inside_its_3_sigma_with_only_modelled_errors(tricopter):
    from copterlab.sim.flights.flight import fly_mission

    p = profile_from_dict(MODELLED)
    f = fly_mission(tricopter, load_mission("path"), sensors=p, estimator="ekf",
                    sensor_seed=7, log_every=10)
    c = f.result.columns()
    late = c[ls.TIME] > 10.0
    for k in range(3):
        e = c[ls.EST_POS_NED[k]][late] - c[ls.POS_NED[k]][late]
        sd = c[ls.EST_SD[k]][late]
        assert np.mean(np.abs(e) <= 3.0 * sd) > 0.95, k
        ev = c[ls.EST_VEL_NED[k]][late] - c[ls.VEL_NED[k]][late]
        assert np.mean(np.abs(ev) <= 3.0 * c[ls.EST_SD[3 + k]][late] + 0.01) > 0.95, k


def _setup(tricopter, profile="pixhawk", seed=3):
    from copterlab.sim.flights.flight import mission_run

    return mission_run(tricopter, load_mission("path"), sensing=resolve_sensing(profile),
                       sensor_seed=seed).setup


def test_a_chunked_run_equals_the_whole_with_sensors(tricopter):
    from copterlab.sim.loop.closed_loop import closed_loop_run, new_bundle

    s = _setup(tricopter)
    whole = new_bundle(s)
    a = closed_loop_run(s, whole, 0, 3000, 10).valid()
    parts = new_bundle(s)
    b1 = closed_loop_run(s, parts, 0, 1234, 10).valid()
    b2 = closed_loop_run(s, parts, 1234, 3000 - 1234, 10).valid()
    assert np.array_equal(whole.data, parts.data)
    assert np.array_equal(a.states[-1], b2.states[-1])
    assert np.array_equal(a.estimate[-1], b2.estimate[-1])
    assert b1.status == 0


def test_a_batched_vehicle_equals_its_single_run_with_sensors(tricopter):
    from copterlab.sim.loop.batch import run_plan
    from copterlab.sim.loop.batch_plan import plan_batch, vehicle_arrays
    from copterlab.sim.loop.closed_loop import closed_loop_run, new_bundle

    plan = plan_batch(tricopter, "path", n=3, duration_s=4.0,
                      sensing=resolve_sensing("pixhawk"), sensor_seeds=[5, 6, 7])
    res = run_plan(plan, threads=1)
    for i in (0, 2):
        s = vehicle_arrays(plan, i)
        b = new_bundle(s)
        closed_loop_run(s, b, 0, plan.n_steps, 10)
        # the summary is folded in by the batch only; the rest of the bundle is the same
        o = int(plan.L[13])
        assert np.array_equal(b.data[:o], res.bundles[:o, i])
    # per-vehicle seeds: different noise, different flights
    assert not np.array_equal(res.x_end[0], res.x_end[1])


def test_a_board_without_position_sensors_cannot_fly_a_mission(tricopter):
    from copterlab.sim.flights.flight import mission_run

    for board, what in (("kk", "accelerometer"), ("kk2", "GPS")):
        with pytest.raises(InputError, match=what):
            mission_run(tricopter, load_mission("hover"), sensing=resolve_sensing(board))


def test_resolving_a_board():
    assert resolve_sensing(None) is None
    assert resolve_sensing("ideal") is None
    assert resolve_sensing("ideal", "ekf").estimator == "ekf"
    assert resolve_sensing("pixhawk").estimator == "ekf"
    assert resolve_sensing("kk2").estimator == "complementary"
    with pytest.raises(InputError, match="pixhawk"):
        resolve_sensing("pixhawq")
    with pytest.raises(InputError, match="one of"):
        resolve_sensing("pixhawk", "kalman")
    with pytest.raises(InputError, match="accelerometer"):
        resolve_sensing("kk", "ekf")


def _cli(*args: str, cwd=None):
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "copterlab", *args], capture_output=True,
                          text=True, timeout=600, cwd=cwd)


@pytest.mark.parametrize("args, words", [
    (("fly", "hover", "--sensors", "kk"), ("kk", "accelerometer", "GPS")),
    (("fly", "path", "--sensors", "kk2"), ("kk2", "GPS (position)")),
    (("fly", "hover", "--sensors", "nope"), ("ideal", "kk2", "pixhawk-lidar")),
    (("fly", "hover", "--sensors", "pixhawk", "--estimator", "kalman"), ("truth", "ekf")),
    (("fly", "hover", "--log-sensors"), ("--log-sensors",)),
    (("fly", "hover", "--sensors", "pixhawk", "--sensor-seed", "-1"), ("--sensor-seed",)),
    (("margins", "tricopter", "--estimator", "kalman"), ("truth", "ekf")),
    (("montecarlo", "path", "--n", "2", "--sensors", "kk2"), ("GPS",)),
])
def test_bad_sensor_options_are_one_line_and_exit_2(tmp_path, args, words):
    out = ("--out", str(tmp_path / "out")) if args[0] in ("fly", "montecarlo") else ()
    r = _cli(*args, *out, cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    for w in words:
        assert w in lines[0]
    assert not (tmp_path / "out").exists()


def test_margins_lose_the_phase_the_sensor_chain_adds_at_crossover(tricopter):
    """The board's IMU filter and sample hold in series with the loop: below the filter's
    cutoff its gain is ~1, so the crossover stays put and the phase margin falls by the
    element's own phase lag there (closed form of the filter's response)."""
    from copterlab.sim.analyses.margins import loop_margins
    from copterlab.sim.loop.sensing import chain_delay_s, sensor_chain

    loops = ("rate_roll", "attitude_roll")
    ideal = loop_margins(tricopter, loops=loops)
    s = resolve_sensing("pixhawk")
    board = loop_margins(tricopter, loops=loops, sensing=s)
    SP, _ = s.pack(tricopter, dt=1e-3)
    chain = sensor_chain(SP)
    # the 98 Hz second-order Butterworth's group delay at 0 Hz: √2/(2π·98 Hz) ≈ 2.3 ms
    # (the bilinear transform's prewarping moves it slightly)
    assert chain_delay_s(SP) == pytest.approx(math.sqrt(2) / (2 * math.pi * 98.0), rel=0.05)
    for a, b in zip(ideal, board, strict=True):
        w = a["gain_crossover_rad_s"]
        lag = -math.degrees(np.angle(chain(np.array([w]))[0]))
        assert 0.0 < lag < 10.0
        assert a["phase_margin_deg"] - b["phase_margin_deg"] == pytest.approx(lag, abs=0.3)
        assert b["gain_margin_db"] < a["gain_margin_db"]


def test_the_report_gets_an_estimation_page_only_with_sensors(tmp_path, hover_pixhawk):
    pytest.importorskip("plotly")
    from copterlab.io import save_result
    from copterlab.report import write_report
    from copterlab.sim.flights.flight import fly_mission

    ideal = fly_mission(load_airframe("tricopter"), load_mission("hover"))
    for name, f, has in (("board", hover_pixhawk, True), ("ideal", ideal, False)):
        d = tmp_path / name
        save_result(f.result, d, summary=f.summary())
        html = write_report(d).read_text()
        assert ('id="plot-estimation"' in html) is has
        assert ('id="plot-timeseries"' in html)


def test_monte_carlo_over_sensor_seeds_gives_the_same_rows_on_both_backends():
    """A study with a board: each sample's sensor seed comes from its own seed, the
    batch kernel's rows equal one fly_mission a sample, and two samples differ."""
    import json as _json
    from dataclasses import asdict

    from copterlab.sim.studies.run import evaluate_samples
    from copterlab.sim.studies.sweep import Study, sensor_seed_of

    study = Study(airframe="tricopter", mission="hover", n=2, seed=4, sensors="pixhawk")
    js = _json.dumps(asdict(study), sort_keys=True)
    batch = evaluate_samples(js, [0, 1], backend="batch")
    single = evaluate_samples(js, [0, 1], backend="per-sample")
    for a, b in zip(batch, single, strict=True):
        assert {k: v for k, v in a.items() if k != "backend"} == \
            {k: v for k, v in b.items() if k != "backend"}
    assert batch[0]["metric.hover_altitude_error_max"] != \
        batch[1]["metric.hover_altitude_error_max"]
    assert sensor_seed_of(batch[0]["wind_seed"]) != batch[0]["wind_seed"]


@pytest.mark.slow
@pytest.mark.parametrize("board", ["pixhawk", "pixhawk-lidar", "pixhawk-rtk"])
@pytest.mark.parametrize("mission", ["hover", "path", "circle"])
def test_the_complementary_filter_flies_every_seed_mission_a_gps_board_flies(
        tricopter, board, mission):
    """Both estimators fly (issue 32): each seed mission the EKF completes on a GPS board
    completes with ``--estimator complementary`` too: no guard stop, the tilt within the
    mission's limit, the attitude estimate within a degree and a half (rms) of the truth.
    Before the filter levelled on the GPS-measured acceleration, `hover` and `path`
    crashed on `pixhawk` (docs/sensors.md)."""
    from copterlab.sim.flights.flight import fly_mission

    f = fly_mission(tricopter, load_mission(mission), sensors=board,
                    estimator="complementary", sensor_seed=1)
    req = {r.name: r for r in f.requirements}
    assert f.result.status == "completed"
    assert req["max_tilt"].passed
    if "mission_completed" in req:
        assert req["mission_completed"].passed
    c = f.result.columns()
    k = c["time_s"] > 5.0
    for axis in ("roll_rad", "pitch_rad"):
        e = c["est_" + axis][k] - c[axis][k]
        assert math.degrees(float(np.sqrt(np.mean(e ** 2)))) < 1.5


def test_a_rangefinder_shorter_than_the_mission_is_one_line_and_exit_2(tmp_path):
    """A board whose rangefinder's maximum is below the mission's highest altitude (issue
    32's bad input): one line naming the profile's file and key, exit 2, before any
    flight and with nothing written; the same board with the range reaching flies."""
    from copterlab.missions import load_mission
    from copterlab.sim.flights.preflight import flight_refusal
    from copterlab.sim.loop.sensing import resolve_sensing

    top = load_mission("path").highest_altitude_m
    assert top > 0.5
    short = tmp_path / "short-lidar.toml"
    short.write_text('name = "short-lidar"\nextends = "pixhawk-lidar"\n'
                     '[rangefinder]\nmax_m = 0.5\n')
    r = _cli("fly", "path", "--sensors", str(short), "--out", str(tmp_path / "out"),
             cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert "short-lidar.toml" in lines[0] and "rangefinder.max_m" in lines[0]
    assert f"{top:g} m" in lines[0]
    assert not (tmp_path / "out").exists()
    tricopter = load_airframe("tricopter")
    assert flight_refusal(load_mission("path"), tricopter, resolve_sensing("pixhawk-lidar")) \
        is None
