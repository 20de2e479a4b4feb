"""The seed missions of 003_78ef56ffcb3db4cd.txt flown on the full model (issue: missions).

Every built-in mission must pass in calm air with the default gains on the
tricopter and both F450 layouts; the flight must end the way the mission
says (landed at <= 1 cm/s, or hovering for hover).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from copterlab.airframe import load_airframe
from copterlab.missions import load_mission, parse_wind_spec
from copterlab.sim.flights.flight import fly_mission

AIRFRAMES = ("tricopter", "quad-x-f450", "quad-plus-f450")


@pytest.mark.parametrize("airframe", AIRFRAMES)
@pytest.mark.parametrize("mission", ("hover", "circle", "path"))
def test_seed_missions_pass_in_calm_air(airframe: str, mission: str) -> None:
    f = fly_mission(load_airframe(airframe), load_mission(mission))
    failed = [(r.name, r.value, r.limit) for r in f.requirements if not r.passed]
    assert f.exit_status == "completed", (f.exit_status, failed)
    assert f.passed and not failed
    if mission != "hover":
        assert f.events["touchdown"]
        assert 0.0 < f.events["touchdown_speed_m_s"] <= 0.01


def test_path_geometry_follows_the_paper() -> None:
    """5 m north, yaw 90° left (to heading −90°, west), 5 m west, land at (5, −5)."""
    f = fly_mission(load_airframe("quad-x-f450"), load_mission("path"))
    s = f.result.states
    assert s[-1, 0] == pytest.approx(5.0, abs=0.03)
    assert s[-1, 1] == pytest.approx(-5.0, abs=0.03)
    yaw = f.result.euler_rad[-1, 2]
    assert yaw == pytest.approx(-np.pi / 2, abs=np.radians(2))


def test_wind_is_felt_and_reported() -> None:
    """A 3 m/s crosswind gust moves the vehicle measurably more than calm air."""
    af = load_airframe("tricopter")
    m = load_mission("path")
    calm = fly_mission(af, m)
    gust = fly_mission(af, m, wind=parse_wind_spec("gust:0,8,0@12+3"))
    dev = lambda f: np.max(np.abs(f.result.states[:, 1] - f.result.extra_columns["ref_pos_e_m"]))  # noqa: E731
    assert dev(gust) > dev(calm) + 1e-3
    assert {r.name for r in gust.requirements} == {r.name for r in calm.requirements}


def test_interrupt_keeps_the_partial_flight() -> None:
    calls = []

    def progress(done: float, total: float) -> None:
        calls.append(done)
        if done >= 3.0:
            raise KeyboardInterrupt

    f = fly_mission(load_airframe("tricopter"), load_mission("path"), progress=progress)
    assert f.exit_status == "interrupted" and f.exit_code == 130
    assert 2.9 <= f.result.time_s[-1] <= 3.1
    assert not f.passed


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    return subprocess.run([sys.executable, "-m", "copterlab", *args], capture_output=True,
                          text=True, cwd=cwd, env=env, timeout=600)


def test_fly_cli_writes_a_complete_run_folder(tmp_path: Path) -> None:
    out = tmp_path / "run"
    p = _cli("fly", "circle", "--airframe", "quad-x-f450", "--out", str(out), "--json",
             cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    for key in ("mission", "airframe", "controller", "passed", "requirements", "exit_status",
                "sim_time_s", "flight_time_s", "wall_time_s", "compile_s", "flight_wall_s",
                "run_dir"):
        assert key in s
    assert s["passed"] is True and s["mission"] == "circle"
    # the compiling is counted apart from the flight's own time, and both make the whole
    assert s["compile_s"] >= 0.0 and s["flight_wall_s"] > 0.0
    assert abs(s["compile_s"] + s["flight_wall_s"] - s["wall_time_s"]) < 1e-9
    saved = json.loads((out / "summary.json").read_text())
    assert saved["compile_s"] == s["compile_s"] and saved["flight_wall_s"] == s["flight_wall_s"]
    # the report names the run's final folder, not the staging folder it was written in,
    # and stays small (a partial plotly.js bundle, decimated traces)
    report = (out / "report.html").read_text(encoding="utf-8")
    assert f'<p class="meta" id="run-dir">{out.resolve()} · report written' in report
    assert f".{out.name}." not in report
    assert f"s simulated in {s['flight_wall_s']:.2f} s of wall time" in report
    assert (out / "report.html").stat().st_size <= 1_500_000
    for name in ("log.csv", "summary.json", "report.html", "trajectory_3d.png",
                 "position.png", "attitude.png", "actuators.png", "battery.png"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    header = (out / "log.csv").read_text().split("\n", 1)[0].split(",")
    for col in ("time_s", "pos_n_m", "ref_pos_n_m", "ref_pos_e_m", "ref_pos_d_m", "ref_yaw_rad",
                "rotor1_throttle", "battery_v", "battery_used_mah", "motor1_current_a"):
        assert col in header
    # the folder is never overwritten without --force, and nothing else is left behind
    p2 = _cli("fly", "circle", "--airframe", "quad-x-f450", "--out", str(out), cwd=tmp_path)
    assert p2.returncode == 2 and "--force" in p2.stderr
    assert sorted(x.name for x in tmp_path.iterdir()) == ["run"]


@pytest.mark.parametrize("args, needle", [
    (("fly", "nosuch"), "mission"),
    (("fly", "path", "--airframe", "nosuch"), "nosuch"),
    (("fly", "path", "--wind", "gale:3"), "--wind"),
    (("fly", "path", "--controller", "mpc"), "--controller"),
])
def test_fly_bad_input_is_one_line_exit_2(tmp_path: Path, args, needle: str) -> None:
    p = _cli(*args, cwd=tmp_path)
    assert p.returncode == 2
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in p.stderr
    assert not (tmp_path / "runs").exists()
