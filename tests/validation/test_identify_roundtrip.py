"""copterlab's own flight, exported with its ULog writer (``copterlab export ulog``) and
identified back: a known answer for the whole chain (writer, reader, conventions, fit).

The jMAVSim airframe (examples/airframes) flies a short mission in the closed loop; its
log.ulg holds actuator_motors at the controller's 100 Hz, the IMU and the state. Fitted
from that log, every parameter the manoeuvres excite comes back within 1 % (drag within
5 %): what separates the log from the model is float32 rounding of the logged values and
the controller's zero-order hold against the grid's linear interpolation of commands, both
far under a percent of the forces. The same fit on PX4's jMAVSim SITL log, whose commands
are logged at 10 Hz, cannot see the moments (tests/unit/test_identify_ulog.py): here, at
100 Hz, it does.
"""

from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("pyulog")

from builders import short_mission  # noqa: E402
from copterlab.airframe import airframe_from_dict, airframe_to_dict, load_airframe  # noqa: E402
from copterlab.identify import identify  # noqa: E402
from copterlab.io.ulog_export import run_ulog  # noqa: E402
from copterlab.io.ulog_read import flight_data, log_info  # noqa: E402
from copterlab.missions import mission_from_toml  # noqa: E402
from copterlab.sim.flights.flight import fly_mission  # noqa: E402

JMAVSIM = Path(__file__).resolve().parents[2] / "examples" / "airframes" / "jmavsim-iris.toml"
MISSION = short_mission("identify-roundtrip")


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    af = load_airframe(str(JMAVSIM))
    f = fly_mission(af, mission_from_toml(MISSION, file="roundtrip.toml"))
    path = tmp_path_factory.mktemp("roundtrip") / "log.ulg"
    run_ulog(f.result.columns(), af, summary=f.summary()).write(path)
    return af, path


def test_the_exported_flight_identifies_back_its_airframe(exported):
    af, path = exported
    info = log_info(path)
    assert info["parameters"]["THR_MDL_FAC"] == 1.0  # Ω_cmd/Ω_max: thrust ∝ u²
    assert any(p["phase"] == "airborne, multirotor" for p in info["phases"])
    fl = flight_data(path, n_motors=4)
    keys = ["thrust_coeff", "torque_coeff", "inertia_xx", "inertia_yy", "inertia_zz",
            "drag_quadratic_xy"]
    # started from a wrong airframe: the fit has to find every value
    d = airframe_to_dict(af)
    for rot in d["rotors"]:
        rot["thrust_coeff"] *= 1.3
        rot["torque_coeff"] *= 2.0
    d["mass"]["inertia_kg_m2"] = [[0.003, 0, 0], [0, 0.0075, 0], [0, 0, 0.006]]
    d["drag"]["quadratic_n_s2_m2"] = [0.03, 0.03, 0.01]
    r = identify(fl, airframe_from_dict(d, file="wrong"), fit=keys)
    truth = {"thrust_coeff": 4.0e-6, "torque_coeff": 5.0e-8, "inertia_xx": 0.005,
             "inertia_yy": 0.005, "inertia_zz": 0.009, "drag_quadratic_xy": 0.01}
    for k in keys:
        e = r.estimate(k)
        tol = 0.05 if k.startswith("drag") else 0.01
        assert e.identifiable, k
        assert abs(e.value / truth[k] - 1.0) < tol, (k, e.value)
    # the hover command is Ω_hover/Ω_max = √(m g / 4k) / 1000
    assert r.hover_throttle == pytest.approx((0.8 * 9.80665 / 16e-6) ** 0.5 / 1000, rel=0.01)
