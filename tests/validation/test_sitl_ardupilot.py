"""Real ArduPilot SITL firmware flies copterlab's vehicles through the JSON interface:
on tricopter, quad-x-f450 and quad-plus-f450, ``copterlab sitl --ardupilot BIN --mission
path`` uploads the seed mission ``path`` over MAVLink (pymavlink), arms in GUIDED,
flies it in AUTO (take off to 1 m, 5 m north, turn 90 deg left, 5 m west, land) until
the firmware's own landing detector disarms it; copterlab's run folder — its truth, not
the autopilot's estimate — must show the climb, the legs with their measured
cross-track errors, the touchdown at ArduCopter's LAND_SPEED (30 cm/s: 003's 1 cm/s
fails by design), the EKF3 beside the truth, and every frame answered in order. The
firmware's own parameter list, fetched over MAVLink (``ardupilot/parameters.csv``),
must know every name of the parameter files it was given (and of every shipped file).

    COPTERLAB_ARDUPILOT_SITL=/path/to/arducopter python -m pytest -q \\
        tests/validation/test_sitl_ardupilot.py

.ci/run points COPTERLAB_ARDUPILOT_SITL at ``../shared/tools/ardupilot/arducopter``
(ArduPilot master 9070097, 4.7-dev: that folder's BUILD.md). Under CI (``CI=1``) a
missing firmware or pymavlink fails the test; elsewhere it is skipped with the reason.
Both sides are started by ``copterlab sitl --ardupilot BIN`` (the preset's parameter
file for the board, and only the failsafes a bench session without a radio or ground
station needs switched off). The tricopter flies the ``ideal`` board (its parameter
file written for it: a rangefinder the firmware reads from ``rng_1``), the quads the
shipped files with the ``pixhawk`` board they are written for."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from copterlab.sitl.ardupilot import LOG_NAME
from copterlab.sitl.params import PARAMS_DIR

BIN = os.environ.get("COPTERLAB_ARDUPILOT_SITL", "")
SPEEDUP = 20  # a cap: lock step, so as fast as the two shared cores allow (docs/sitl.md)
TARGET_M = 1.0  # path: the CoM 1 m above the ground
LEGS = (((0.0, 0.0), (5.0, 0.0)), ((5.0, 0.0), (5.0, -5.0)))  # north 5 m, then west 5 m
# (airframe, board, instance: ArduPilot's -I, its ports the defaults + 10 x instance)
FLIGHTS = [("tricopter", "ideal", 7), ("quad-x-f450", "pixhawk", 8),
           ("quad-plus-f450", "pixhawk", 9)]


def _in_ci() -> bool:
    return os.environ.get("CI", "").strip().lower() in ("1", "true", "yes", "on")


def _need(why: str | None) -> None:
    """Under CI a missing prerequisite fails the test; elsewhere it skips it."""
    if why is None:
        return
    if _in_ci():
        pytest.fail(why + "; CI is set, so this is an error, not a skip")
    pytest.skip(why)


def _missing_firmware(path: str) -> str | None:
    """Why ``path`` (COPTERLAB_ARDUPILOT_SITL) cannot be run, or None."""
    if not path:
        return ("set COPTERLAB_ARDUPILOT_SITL to an arducopter SITL binary to run it "
                "(.ci/run: ../shared/tools/ardupilot/arducopter)")
    if not (os.path.isfile(path) and os.access(path, os.X_OK)):
        return f"COPTERLAB_ARDUPILOT_SITL={path}: no executable file there"
    return None


@pytest.fixture(scope="module")
def mavutil():
    _need(_missing_firmware(BIN))
    try:
        from pymavlink import mavutil as mu
    except ImportError:
        mu = None
        _need("pymavlink is not installed (pip install -e '.[test]')")
    return mu


@pytest.mark.parametrize("ci", ["1", ""])
def test_a_missing_firmware_fails_under_ci_and_skips_elsewhere(monkeypatch, tmp_path, ci):
    monkeypatch.setenv("CI", ci)
    plain = tmp_path / "arducopter"
    plain.write_text("not a program\n")  # there, but not executable
    for path in ("", str(tmp_path / "none"), str(plain)):
        why = _missing_firmware(path)
        assert why and "COPTERLAB_ARDUPILOT_SITL" in why
        expected = pytest.fail.Exception if ci else pytest.skip.Exception
        with pytest.raises(expected, match="CI is set" if ci else "COPTERLAB_ARDUPILOT"):
            _need(why)
    assert _missing_firmware(sys.executable) is None


def _fly(folder: Path, airframe: str, board: str, instance: int):
    """``copterlab sitl --ardupilot BIN --mission path``: (exit status, its output,
    the run folder, wall time)."""
    run = folder / "run"
    t0 = time.monotonic()
    out = folder / "server.log"
    with open(out, "w") as f:  # a file: no pipe to fill
        r = subprocess.run(
            [sys.executable, "-m", "copterlab", "sitl", "--airframe", airframe, "--sensors",
             board, "--port", str(9002 + 10 * instance), "--out", str(run), "--ardupilot",
             BIN, "--speedup", str(SPEEDUP), "--mission", "path"],
            stdout=f, stderr=subprocess.STDOUT, timeout=600)
    return r.returncode, out.read_text(), run, time.monotonic() - t0


def _names(text: str) -> list[str]:
    return [ln.split(",")[0] for ln in text.splitlines() if ln and not ln.startswith("#")]


def _legs(run: Path, segments) -> dict[str, float]:
    """What copterlab's own state did on the legs: each goto's cross-track error (max)
    from its straight line, and where it stood in the hover after it."""
    from copterlab.io import read_log

    log = read_log(run / "log.csv")
    t, n, e = log["time_s"], log["pos_n_m"], log["pos_e_m"]
    alt = log["altitude_m"]
    gotos = [k for k, s in enumerate(segments) if s[0] == "goto"]
    out = {"max_altitude_m": float(alt.max()), "final_altitude_m": float(alt[-1]),
           "resting_altitude_m": float(alt[0]), "flown_s": float(t[-1])}
    for j, (k, ((n0, e0), (n1, e1))) in enumerate(zip(gotos, LEGS, strict=True)):
        a, b = segments[k][1], segments[k][2]
        m = (t >= a) & (t <= b)
        u = np.array([n1 - n0, e1 - e0]) / np.hypot(n1 - n0, e1 - e0)
        d = np.column_stack([n[m] - n0, e[m] - e0])
        out[f"leg{j + 1}_cross_track_max_m"] = float(np.max(np.abs(d[:, 0] * u[1]
                                                                   - d[:, 1] * u[0])))
        out[f"leg{j + 1}_samples"] = int(m.sum())
        h0, h1 = segments[k + 1][1], segments[k + 1][2]  # the hover after it
        mh = (t >= h0 + 2.0) & (t <= h1)
        out[f"leg{j + 1}_end_error_m"] = float(np.hypot(np.median(n[mh]) - n1,
                                                        np.median(e[mh]) - e1))
        out[f"leg{j + 1}_altitude_error_max_m"] = float(np.max(np.abs(alt[m] - TARGET_M)))
    return out


@pytest.mark.parametrize(("airframe", "board", "instance"), FLIGHTS)
def test_arducopter_flies_path_in_auto_and_lands(mavutil, tmp_path, airframe, board,
                                                 instance):
    from copterlab.airframe import load_airframe
    from copterlab.sensors import load_profile
    from copterlab.sitl.params import render_sitl_parameters, shipped_file

    a = load_airframe(airframe)
    parm = shipped_file(airframe) if board == "pixhawk" else None
    status, said, run, wall = _fly(tmp_path, airframe, board, instance)
    # flown to the end: only 003's 1 cm/s touchdown fails (ArduCopter lands at >= 30 cm/s)
    assert status == 1, said
    assert "mission path: failed requirements" in said and "Traceback" not in said, said
    summary = json.loads((run / "summary.json").read_text())
    reqs = {r["name"]: r for r in summary["requirements"]}
    failed = {k for k, r in reqs.items() if not r["passed"]}
    fw_dir = run / "ardupilot"
    # the firmware's own parameter list knows every name it was given, and the shipped
    # files' of this frame class; the loaded values are the files'
    known = dict(ln.split(",") for ln in (fw_dir / "parameters.csv").read_text()
                 .splitlines()[1:])
    assert len(known) > 1000 and summary["ardupilot_mission"]["unknown_parameters"] == []
    files = sorted(fw_dir.glob("*.parm")) + [p for p in sorted(PARAMS_DIR.glob("*.parm"))
                                              if ("tricopter" in p.stem) == bool(a.n_servos)]
    for f in files:
        unknown = [k for k in _names(f.read_text()) if k not in known]
        assert not unknown, f"{f.name}: the firmware has no parameter {unknown}"
    loaded_text = (fw_dir / f"{airframe}.parm").read_text()
    if parm is not None:
        assert loaded_text == parm.read_text()
    else:
        assert loaded_text == render_sitl_parameters(a, load_profile(board))
    loaded = dict(ln.split(",") for ln in loaded_text.splitlines()
                  if ln and not ln.startswith("#"))
    for k in ("SIM_GPS1_NOISE", "SIM_GPS1_LAG_MS", "SIM_BARO_RND", "FRAME_CLASS",
              "MOT_THST_HOVER"):
        assert float(known[k]) == pytest.approx(float(loaded[k]), rel=1e-6, abs=1e-7), k
    assert float(known["SIM_SPEEDUP"]) == SPEEDUP and float(known["FS_GCS_ENABLE"]) == 0
    assert float(known["LAND_SPEED"]) == 30 and float(known["WP_YAW_BEHAVIOR"]) == 0
    if board == "ideal":
        assert float(known["RNGFND1_TYPE"]) == 100 and "BATT_CAPACITY" not in known
    # the firmware disarmed it itself after landing (its landing detector), then the
    # session ended: both processes gone, its folder (files, log, .BIN) kept
    ev = summary["ardupilot_mission"]["events"]
    assert ev["disarmed_by_firmware"] is True and ev["disarmed_s"] > ev["armed_s"]
    assert summary["disarmed_s"] > summary["armed_s"] + 20.0
    assert summary["ardupilot"]["exited_by_itself"] is False
    assert list((fw_dir / "logs").glob("*.BIN")) and (fw_dir / LOG_NAME).is_file()
    c = summary["session"]["counters"]
    legs = _legs(run, summary["segments"])
    ekf = summary["ekf_vs_truth"]
    measured = {"wall_s": wall, **legs, **{k: r["value"] for k, r in reqs.items()},
                **{k: v for k, v in ekf.items() if isinstance(v, float)}, **c}
    (tmp_path / "measured.json").write_text(json.dumps(measured))
    print(f"\n{airframe} ({board}): {wall:.1f} s wall, {json.dumps(measured)}")
    # every frame the next count, answered once: none lost, re-sent, late or restarted
    assert c["frames"] > 1200 * 60, c
    assert c["missed"] == c["duplicates"] == c["out_of_order"] == c["resets"] == 0, c
    assert c["bad_size"] == c["bad_magic"] == c["bad_frame_rate"] == 0, c
    t = read_time(run)
    assert np.all(np.diff(t) > 0)
    # the touchdown: ArduCopter's LAND_SPEED floor of 30 cm/s, not 003's 1 cm/s
    td = reqs["touchdown_speed"]
    assert not td["passed"] and 0.1 < td["value"] < 0.45, td
    assert "fails by design" in summary["ardupilot_mission"]["touchdown_note"]
    # copterlab's own state climbed and flew the legs, not only the EKF's
    tol = 0.2 if board == "ideal" else 1.0  # pixhawk: the baro's and GPS height's noise
    assert legs["max_altitude_m"] >= 0.9 * TARGET_M, legs
    assert reqs["hover_altitude_error_max"]["value"] < (0.1 if board == "ideal" else 0.3)
    for j in (1, 2):
        assert legs[f"leg{j}_samples"] > 300, legs  # 5 m at 1 m/s, logged at 100 Hz
        assert legs[f"leg{j}_cross_track_max_m"] < tol, legs
        assert legs[f"leg{j}_end_error_m"] < tol, legs
        assert legs[f"leg{j}_altitude_error_max_m"] < 0.5 * tol + 0.1, legs
    # fly's cross-track error is 3-D (the line at 1 m): the horizontal one and the height
    h = max(legs["leg1_cross_track_max_m"], legs["leg2_cross_track_max_m"])
    v = max(legs["leg1_altitude_error_max_m"], legs["leg2_altitude_error_max_m"])
    assert h - 1e-9 <= reqs["cross_track_error"]["value"] <= np.hypot(h, v) + 1e-9
    assert reqs["yaw_error"]["passed"], reqs["yaw_error"]  # the turn 90 deg left
    assert reqs["ground_contact_before_landing"]["passed"] and reqs["max_tilt"]["passed"]
    assert abs(legs["final_altitude_m"] - legs["resting_altitude_m"]) < 0.05  # landed
    if board == "ideal":  # an error-free board: ArduPilot meets the rest of 003's limits
        assert failed == {"touchdown_speed"}, failed
    # the firmware's EKF3 beside the truth, from its own DataFlash log
    assert ekf["samples"] > 200 and (run / "ekf_vs_truth.csv").is_file()
    assert ekf["pos_horizontal_rms_m"] < tol and ekf["pos_d_rms_m"] < 0.5
    assert ekf["roll_rms_deg"] < 2.0 and ekf["pitch_rms_deg"] < 2.0
    assert ekf["yaw_rms_deg"] < 5.0
    assert abs(ekf["clock_offset_s"]) < 0.1
    assert Path(run / "log.ulg").is_file()


def read_time(run: Path) -> np.ndarray:
    from copterlab.io import read_log

    return read_log(run / "log.csv")["time_s"]


PREARM = """
import sys
from copterlab.sitl import automission as am
plan = am.plan
def with_bad_rc(*a, **k):  # a parameter the firmware's pre-arm checks refuse
    p = plan(*a, **k)
    p.params["RC3_MIN"] = 1600  # above RC3_TRIM (1500)
    return p
am.plan = with_bad_rc
from copterlab.cli import app
sys.argv = ["copterlab", *sys.argv[1:]]
app()
"""


def test_a_pre_arm_failure_is_one_line_quoting_arducopter(mavutil, tmp_path):
    run = tmp_path / "run"
    r = subprocess.run([sys.executable, "-c", PREARM, "sitl", "--ardupilot", BIN, "--port",
                        "9122", "--speedup", str(SPEEDUP), "--mission", "path", "--out",
                        str(run)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 2, r.stderr
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("copterlab: --mission path: ArduPilot refused to arm"), last
    assert "RC3_MIN is greater than RC3_TRIM" in last and "run folder" in last, last
    assert "Traceback" not in r.stderr
    # both processes ended, the run folder kept with the firmware's folder in it
    s = json.loads((run / "summary.json").read_text())
    assert s["exit_status"] == "error" and s["ardupilot"]["exited_by_itself"] is False
    assert (run / "ardupilot" / "parameters.csv").is_file() and (run / "log.csv").is_file()
    left = []  # no firmware left on its ports (Linux: every process's command line)
    for c in Path("/proc").glob("[0-9]*/cmdline"):
        try:
            argv = c.read_bytes().split(b"\0")
        except OSError:
            continue
        if argv and argv[0].endswith(b"arducopter") and b"12" in argv and b"-I" in argv:
            left.append(c.parent.name)
    assert not left, left
