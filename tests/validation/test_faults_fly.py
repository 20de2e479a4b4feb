"""Each scripted sensor fault flown (issue 32, docs/estimation.md "Sensor faults"): a
seeded `hover` on the tricopter with one fault of each kind, through ``copterlab fly``,
completes or lands safely (touchdown at most 0.5 m/s, tilt at most 20° at the contact, no
guard stop); the run folder has everything a run writes, its log the fault column and
its summary the fault with its detection time; the covariance grows during a GPS
outage with every logged value finite."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from copterlab.cli import app

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "benchmarks"))
from faults import SCENARIOS  # noqa: E402  (the benchmark's magnitudes)

HOVER = (REPO / "src/copterlab/missions/builtin/hover.toml").read_text(encoding="utf-8")
SEED = 2
RUN_FILES = {"log.csv", "log.parquet", "summary.json", "log.ulg"}


def _fly(tmp_path: Path, kind: str, extra: str = "", entry: str | None = None
         ) -> tuple[dict, dict, Path]:
    board, default = SCENARIOS[kind]
    entry = default if entry is None else entry
    f = tmp_path / "m.toml"
    f.write_text(f"{HOVER}\n[[faults]]\n{entry}\n{extra}", encoding="utf-8")
    out = tmp_path / "run"
    r = CliRunner().invoke(app, ["fly", str(f), "--sensors", board, "--sensor-seed",
                                 str(SEED), "--out", str(out), "--no-plots"])
    assert r.exception is None or isinstance(r.exception, SystemExit), r.exception
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    import pyarrow.parquet as pq

    cols = {k: np.asarray(v) for k, v in pq.read_table(out / "log.parquet").to_pydict().items()}
    return summary, cols, out


def _judge(summary: dict, cols: dict) -> str:
    """'completed' or 'landed safely' (the assertion says why not)."""
    assert summary["guard"] is None, summary["guard"]
    ev = summary["events"]
    if ev["touchdown"]:
        assert ev["touchdown_speed_m_s"] <= 0.5, ev
        i = int(np.argmin(np.abs(cols["time_s"] - ev["touchdown_time_s"])))
        tilt = math.degrees(math.acos(math.cos(cols["roll_rad"][i])
                                      * math.cos(cols["pitch_rad"][i])))
        assert tilt <= 20.0, tilt
        return "landed safely"
    assert ev["failsafe"] is None
    planned = next(r for r in summary["requirements"] if r["name"] == "mission_completed")
    assert planned["passed"], planned
    return "completed"


# kind -> how it must end and what detects it on this seed (the benchmark's numbers over
# seeds: docs/estimation.md)
EXPECT = {
    "gps outage": ("landed safely", "position lost"),
    "baro step": ("landed safely", "test_baro"),
    "rangefinder dropout": ("completed", "rangefinder lost"),
    "mag disturbance": ("completed", "test_heading"),
    "imu bias step": ("completed", "test_gps"),
}


@pytest.mark.slow
@pytest.mark.parametrize("kind", list(SCENARIOS))
def test_each_fault_kind_is_survived_detected_and_logged(tmp_path, kind):
    summary, cols, out = _fly(tmp_path, kind)
    assert RUN_FILES <= {p.name for p in out.iterdir()}
    for name, v in cols.items():
        assert np.all(np.isfinite(v)), name
    outcome, by = EXPECT[kind]
    assert _judge(summary, cols) == outcome
    (fault,) = summary["faults"]
    start = fault["start_s"]
    assert fault["sensor"] == kind.split()[0]
    assert fault["detected_s"] is not None and fault["detected_s"] >= start
    assert by in fault["detected_by"], fault
    # the log's fault column: 1 inside the window (while the log runs), 0 outside
    t = cols["time_s"]
    end = fault["end_s"] if fault["end_s"] is not None else math.inf
    assert np.array_equal(cols["fault"], ((t >= start) & (t < end)).astype(float))
    # the detection is in the log too: a test ratio above 1, or the failsafe's trip
    row = t >= fault["detected_s"]
    if by.startswith("test_"):
        col = next(c for c in cols if c.startswith(by) and np.any(cols[c][row] > 1.0))
        assert col
    if by == "position lost":
        lost = summary["events"]["position_lost_time_s"]
        assert lost == pytest.approx(fault["detected_s"])
        assert np.array_equal(cols["position_lost"], (t >= lost).astype(float))
    if kind == "baro step":
        assert summary["failsafe"]["failed_sensors"]["baro"] > fault["detected_s"]
        assert summary["events"]["failsafe"].startswith("height lost")


@pytest.mark.slow
def test_the_covariance_grows_without_gps_and_stays_finite(tmp_path):
    # a 40 s outage and a 20 s hold on the remaining sensors (the default is 2 s)
    summary, cols, _ = _fly(tmp_path, "gps outage", "[failsafe]\nhold_s = 20.0\n",
                            'sensor = "gps"\nkind = "outage"\nstart_s = 30.0\n'
                            'duration_s = 40.0')
    assert _judge(summary, cols) == "landed safely"
    t = cols["time_s"]
    lost = summary["events"]["position_lost_time_s"]
    land = summary["events"]["failsafe_land_time_s"]
    assert land == pytest.approx(lost + 20.0)
    hold = (t >= lost) & (t <= land)
    sd = np.hypot(cols["sd_pos_n_m"], cols["sd_pos_e_m"])
    err = np.hypot(cols["est_pos_n_m"] - cols["pos_n_m"], cols["est_pos_e_m"] - cols["pos_e_m"])
    # unaided, the horizontal σ only grows (prediction only) and soon far beyond its
    # aided level; it stays an honest bound on the error the hold drifts by
    assert np.all(np.diff(sd[hold]) >= 0.0)
    assert sd[hold][-1] > 3.0 * sd[hold][0]
    assert np.all(err[hold] <= 3.0 * sd[hold])
    for c in cols:
        assert np.all(np.isfinite(cols[c])), c
