"""Property tests of the ULog exporter (hypothesis): whatever the segment table (empty,
open-ended, never reached, from before the segment contract), wherever the run is cut
and wherever its events fall (t = 0, the last row), the exported ULog reads back with
pyulog and every topic's timestamps are monotonic."""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

pyulog = pytest.importorskip("pyulog")

pytestmark = [pytest.mark.fuzz, pytest.mark.filterwarnings("ignore::RuntimeWarning")]

N_EXAMPLES = max(1, int(30 * float(os.environ.get("COPTERLAB_FUZZ_SCALE", "1"))))
KINDS = ("takeoff", "goto", "hover", "yaw", "circle", "land")


@pytest.fixture(scope="module")
def flight():
    """A short mission flown on the tricopter: (its log columns, summary, airframe)."""
    from tests.builders import short_mission

    from copterlab.airframe import load_airframe
    from copterlab.io.rundir import dumps_json
    from copterlab.missions import mission_from_toml
    from copterlab.sim.flights.flight import fly_mission

    a = load_airframe("tricopter")
    f = fly_mission(a, mission_from_toml(short_mission("fuzz"), file="fuzz.toml"))
    return f.result.columns(), json.loads(dumps_json(f.summary())), a


def _time(t_end: float):
    """A segment time: inside the run, at its ends, past it, or never reached."""
    return st.one_of(st.floats(0.0, t_end), st.sampled_from([0.0, t_end, t_end + 5.0]),
                     st.just(None), st.just(math.inf), st.floats(-1.0, 0.0))


@st.composite
def case(draw, t_end: float, n: int):
    cut = draw(st.integers(1, n))  # rows kept: the run cut at any row
    segs = []
    for _ in range(draw(st.integers(0, 6))):
        segs.append([draw(st.sampled_from(KINDS)), draw(_time(t_end)), draw(_time(t_end))])
    ev_t = draw(st.sampled_from(["zero", "last", "none", "inside"]))
    return cut, segs, ev_t


@settings(max_examples=N_EXAMPLES, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_every_export_reads_back_with_monotonic_timestamps(flight, tmp_path_factory, data):
    from copterlab.io.ulog_export import run_ulog

    cols, summary, a = flight
    t_all = cols["time_s"]
    cut, segs, ev_t = data.draw(case(float(t_all[-1]), len(t_all)))
    part = {k: v[:cut] for k, v in cols.items()}
    t = part["time_s"]
    s = dict(summary, segments=segs)
    ev = dict(summary["events"])
    at = {"zero": 0.0, "last": float(t[-1]), "inside": float(t[len(t) // 2]),
          "none": None}[ev_t]
    ev.update(touchdown=at is not None, touchdown_time_s=at,
              low_battery_latched=at is not None, latch_time_s=at,
              latch_state_of_charge=0.2, latch_altitude_m=1.0)
    s["events"] = ev
    if cut < len(t_all):
        s["exit_status"] = "interrupted"
    path = tmp_path_factory.mktemp("u") / "log.ulg"
    run_ulog(part, a, summary=s).write(path)
    u = pyulog.ULog(str(path))
    assert u.data_list, "no topic"
    for d in u.data_list:
        ts = np.asarray(d.data["timestamp"], dtype=np.int64)
        assert ts.size and np.all(np.diff(ts) >= 0), d.name
    st_data = u.get_dataset("vehicle_status").data
    assert len(st_data["timestamp"]) == cut
    # nav_state_timestamp: when the current state began, never after the sample
    assert np.all(st_data["nav_state_timestamp"] <= st_data["timestamp"] + 1)
