"""The log schema: every column a real run writes is named by copterlab.logschema, and the
vehicle's layout comes back from the column names alone."""

from __future__ import annotations

import numpy as np
import pytest

from copterlab import logschema as ls
from copterlab.airframe import load_airframe
from copterlab.missions import load_mission
from copterlab.sim import simulate_open_loop
from copterlab.sim.flights.flight import fly_mission
from copterlab.trim import hover_trim


@pytest.fixture(scope="module")
def flight_columns():
    a = load_airframe("tricopter")
    return a, fly_mission(a, load_mission("hover")).result.columns()


def _open_loop_columns(name: str):
    a = load_airframe(name)
    t = hover_trim(a)
    return a, simulate_open_loop(a, t.state(altitude_m=1.0), t.inputs, 0.01).columns()


def test_every_flight_column_is_in_the_schema_in_schema_order(flight_columns):
    a, cols = flight_columns
    described = [ls.describe(c) for c in cols]
    assert all(d is not None for d in described), [c for c, d in zip(cols, described,
                                                                        strict=True) if d is None]
    order = [ls.SCHEMA.index(d.spec) for d in described]
    assert order == sorted(order)  # the log holds the schema's order
    assert {d.unit for d in described} >= {"s", "m", "m/s", "rad", "rad/s", "V", "A", "mAh"}


def test_layout_of_a_tricopter_flight(flight_columns):
    a, cols = flight_columns
    lay = ls.layout(cols)
    assert lay.n_rotors == a.n_rotors == 3
    assert lay.servos == lay.servo_commands == tuple(s.name for s in a.servos) == ("tail",)
    assert lay.throttles == 3 and lay.speed_commands == 0  # propulsion: throttle inputs
    assert lay.motor_currents == 3 and lay.battery and lay.reference
    assert lay.unknown == ()


@pytest.mark.parametrize("name", ["quad-x-f450", "tricopter", "tricopter-yang2014"])
def test_layout_of_open_loop_logs(name):
    a, cols = _open_loop_columns(name)
    lay = ls.layout(cols)
    assert lay.n_rotors == a.n_rotors
    assert lay.servos == tuple(s.name for s in a.servos)
    assert (lay.throttles, lay.speed_commands) == ((a.n_rotors, 0) if a.has_propulsion
                                                   else (0, a.n_rotors))
    assert not lay.reference and lay.unknown == ()
    assert list(cols)[0] == ls.TIME


def test_airframe_state_and_input_names_come_from_the_schema(flight_columns):
    a, _ = flight_columns
    assert a.state_names[13] == ls.name(ls.ROTOR_SPEED, n=1) == "rotor1_rad_s"
    assert a.state_names[16] == ls.name(ls.SERVO_ANGLE, servo="tail") == "servo_tail_rad"
    assert a.input_names[-1] == ls.name(ls.SERVO_CMD, servo="tail")
    assert all(ls.describe(n) is not None for n in (*a.state_names, *a.input_names))


def test_describe_prefers_the_most_specific_template():
    assert ls.describe("servo_tail_cmd_rad").spec.template == ls.SERVO_CMD
    assert ls.describe("servo_tail_cmd_rad").servo == "tail"
    assert ls.describe("servo_tail_rad").spec.template == ls.SERVO_ANGLE
    assert ls.describe("rotor12_cmd_rad_s").rotor == 12
    assert ls.describe("rotor0_rad_s") is None  # rotors are numbered from 1
    assert ls.describe("battery_used_mah").unit == "mAh"
    assert ls.describe("no_such_column") is None


def test_name_checks_its_arguments():
    with pytest.raises(ValueError):
        ls.name(ls.ROTOR_SPEED)
    with pytest.raises(ValueError):
        ls.name(ls.SERVO_ANGLE, servo="")
    with pytest.raises(KeyError):
        ls.name("rotor{n}_bogus")
    assert ls.name(ls.TIME) == "time_s"


def test_schema_names_are_unique_and_have_units():
    templates = [s.template for s in ls.SCHEMA]
    assert len(templates) == len(set(templates))
    assert all(s.unit and s.meaning for s in ls.SCHEMA)
    assert len(ls.REFERENCE) == 13 and all(ls.describe(r) for r in ls.REFERENCE)
    assert np.all([ls.describe(n).spec.per == "" for n in ls.POS_NED + ls.QUAT])
