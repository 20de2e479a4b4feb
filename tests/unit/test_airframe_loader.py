"""The TOML loader and the presets: every preset loads and can hover, layouts follow
the counts, the CoM shift, unit conversion at the edge, derived propulsion values."""

from __future__ import annotations

import copy
import math
import tomllib
from dataclasses import replace

import numpy as np
import pytest

from copterlab.airframe import (
    PRESETS_DIR,
    Airframe,
    airframe_from_dict,
    airframe_to_dict,
    list_presets,
    load_airframe,
    mass_properties,
)
from copterlab.errors import AirframeError
from copterlab.papers.sources import paper_of_source
from copterlab.units import G0, RHO_SEA_LEVEL, SPEED_OF_SOUND

PRESETS = ["quad-plus-f450", "quad-x-f450", "tricopter", "tricopter-as-published",
           "tricopter-mtu", "tricopter-yang2014"]


def base_dict() -> dict:
    """A small valid tricopter without propulsion data, CoM at the origin."""
    rotors = []
    for az, spin in ((60.0, "cw"), (-60.0, "ccw"), (180.0, "cw")):
        a = math.radians(az)
        rotors.append({"position_m": [0.2 * math.cos(a), 0.2 * math.sin(a), -0.03],
                       "spin": spin, "thrust_coeff": 1e-5, "torque_coeff": 2e-7,
                       "inertia_kg_m2": 3e-5, "speed_max_rad_s": 1200.0,
                       "time_constant_s": 0.04})
    return {
        "name": "t",
        "mass": {"mass_kg": 1.2, "inertia_kg_m2": [[0.01, 0, 0], [0, 0.012, 0], [0, 0, 0.02]]},
        "rotors": rotors,
        "servos": [{"name": "tail", "rotor": 3, "tilt_axis": [1, 0, 0], "angle_min_rad": -0.6,
                    "angle_max_rad": 0.6, "rate_max_rad_s": 5.0, "time_constant_s": 0.03}],
        "contact": {"points_m": [[0.1, 0, 0.1], [-0.05, 0.08, 0.1], [-0.05, -0.08, 0.1]]},
    }


def propulsion_dict() -> dict:
    d = base_dict()
    for r in d["rotors"]:
        del r["thrust_coeff"], r["torque_coeff"], r["speed_max_rad_s"], r["inertia_kg_m2"]
    d["propulsion"] = {
        "avionics_current_a": 0.3, "servo_current_a": 0.2,
        "motor": {"kv_rpm_per_v": 1000.0, "resistance_ohm": 0.12, "no_load_current_a": 0.5,
                  "max_current_a": 20.0, "mass_kg": 0.05},
        "esc": {"max_current_a": 25.0, "efficiency": 0.95},
        "propeller": {"diameter_in": 9.0, "pitch_in": 4.7, "thrust_coeff_ct": 0.11,
                      "power_coeff_cp": 0.045, "mass_kg": 0.010, "source": "test"},
        "battery": {"cells": 3, "capacity_mah": 3000.0, "c_rating": 25.0,
                    "internal_resistance_ohm": 0.02, "mass_kg": 0.25},
    }
    return d


# ---------------------------------------------------------------------------
def test_list_presets_returns_the_six():
    assert list_presets() == PRESETS


@pytest.mark.parametrize("name", PRESETS)
def test_preset_loads_and_follows_its_counts(name):
    a = load_airframe(name)
    assert isinstance(a, Airframe)
    assert a.name == name
    assert a.file == str(PRESETS_DIR / f"{name}.toml")
    assert paper_of_source(a.source) is not None  # "paper NNN: …", a paper by title
    n_energy = 1 if a.has_propulsion else 0
    assert len(a.state_names) == 13 + a.n_rotors + a.n_servos + n_energy
    assert len(set(a.state_names)) == len(a.state_names)
    assert len(a.input_names) == a.n_rotors + a.n_servos == a.n_inputs
    expected_rotors = 4 if name.startswith("quad") else 3
    assert a.n_rotors == expected_rotors
    assert a.n_servos == (0 if name.startswith("quad") else 1)
    for s in a.servos:
        assert f"servo_{s.name}_rad" in a.state_names


@pytest.mark.parametrize("name", PRESETS)
def test_preset_can_hover_with_margin(name):
    a = load_airframe(name)
    weight = a.mass_kg * G0
    t_max = sum(r.thrust_coeff * r.speed_max_rad_s**2 for r in a.rotors)
    # the as-published tricopter's 30 A ESCs cap its 2300 KV motors at 1060 rad/s on
    # the measured APC SF 8-inch constants (issue 29): thrust/weight 1.55, below the
    # budget's 2 (its failed check, docs/presets.md), yet it hovers with margin
    assert t_max / weight > (1.5 if name == "tricopter-as-published" else 1.8)
    hover = math.sqrt(weight / (a.n_rotors * a.rotors[0].thrust_coeff))
    assert all(r.speed_min_rad_s < hover < r.speed_max_rad_s for r in a.rotors)


@pytest.mark.parametrize("name", PRESETS)
def test_preset_gear_under_everything_and_standing(name):
    """Feet below every rotor and the CoM, the CoM over the support polygon, and a
    static sink of 1-2 mm per foot with near-critical damping."""
    a = load_airframe(name)
    c = a.contact
    assert c is not None and len(c.points_m) >= 3
    feet = np.array(c.points_m)
    assert np.all(feet[:, 2] > 0)
    assert np.all(feet[:, 2] > max(r.position_m[2] for r in a.rotors))
    # CoM (origin) inside the feet's convex hull seen from above (feet listed around it)
    xy = feet[:, :2]
    ang = np.sort(np.arctan2(xy[:, 1], xy[:, 0]))
    gaps = np.diff(np.concatenate([ang, ang[:1] + 2 * np.pi]))
    assert gaps.max() < np.pi
    n = len(c.points_m)
    sink = a.mass_kg * G0 / (n * c.stiffness_n_m)
    assert 1e-3 <= sink <= 2e-3
    critical = 2 * math.sqrt(c.stiffness_n_m * a.mass_kg / n)
    assert c.damping_n_s_m == pytest.approx(critical, rel=0.05)
    assert 0.5 <= c.friction_coeff <= 0.8


@pytest.mark.parametrize("name", [p for p in PRESETS if p != "tricopter-yang2014"])
def test_component_presets_have_com_at_origin_after_shift(name):
    """Positions are about the CoM: the components, shifted by -com_m, balance."""
    a = load_airframe(name)
    mp = mass_properties(a.components)
    assert mp.com_m == a.mass.com_m
    assert mp.inertia_kg_m2 == a.mass.inertia_kg_m2
    com = np.array(a.mass.com_m)
    assert np.linalg.norm(com) > 1e-3  # the battery below the arms: a real shift
    # rotor 1's hub in the file minus the CoM is what the airframe holds
    raw = tomllib.loads((PRESETS_DIR / f"{name}.toml").read_text())
    assert np.allclose(np.array(raw["rotors"][0]["position_m"]) - com, a.rotors[0].position_m,
                       rtol=0, atol=1e-15)


def test_tricopter_default_layout():
    a = load_airframe("tricopter")
    assert a.mass_kg == pytest.approx(1.5, rel=1e-12)
    pos = np.array([r.position_m for r in a.rotors])
    centroid = pos.mean(axis=0)
    arms = np.linalg.norm(pos[:, :2] - centroid[:2], axis=1)
    assert np.allclose(arms, 0.16, rtol=1e-6)
    az = np.degrees(np.arctan2(pos[:, 1] - centroid[1], pos[:, 0] - centroid[0]))
    assert np.allclose(az, [60.0, -60.0, 180.0], atol=1e-4)
    assert a.rotors[0].spin == -a.rotors[1].spin  # front pair opposite
    (tail,) = a.servos
    assert (tail.name, tail.rotor, tail.tilt_axis) == ("tail", 3, (1.0, 0.0, 0.0))
    # the CoM is on the rotor centroid in x and y (only below it)
    assert np.allclose(centroid[:2], 0.0, atol=1e-4)
    spacing = min(np.linalg.norm(pos[i] - pos[j]) for i in range(3) for j in range(i))
    assert spacing == pytest.approx(2 * 0.16 * math.sin(math.radians(60)), rel=1e-6)


def test_tricopter_fix_meets_its_design_checks():
    """The re-specified default: T/W >= 2, no-load tip Mach < 0.7 on a full pack,
    ESC >= 1.3 x peak motor current; the as-published file fails the last two."""
    for name, ok in (("tricopter", True), ("tricopter-as-published", False)):
        a = load_airframe(name)
        p = a.propulsion
        n = a.n_rotors
        w = a.rotors[0].speed_max_rad_s
        kt = 60 / (2 * math.pi * p.motor.kv_rpm_per_v)
        r_eff = p.motor.resistance_ohm + n * p.battery.internal_resistance_ohm / p.esc.efficiency
        e = p.battery.cells * 4.2 - p.battery.internal_resistance_ohm * (
            p.avionics_current_a + p.servo_current_a)
        i_peak = min((e - kt * w) / r_eff, p.esc.max_current_a)
        tw = n * a.rotors[0].thrust_coeff * w * w / (a.mass_kg * G0)
        no_load_rad_s = p.motor.kv_rpm_per_v * p.battery.cells * 4.2 * 2 * math.pi / 60
        mach = no_load_rad_s * p.propeller.diameter_m / 2 / SPEED_OF_SOUND
        checks = (tw >= 2.0, mach < 0.7, p.esc.max_current_a >= 1.3 * i_peak)
        assert all(checks) if ok else not (checks[1] or checks[2])


def test_as_published_keeps_the_printed_numbers():
    a = load_airframe("tricopter-as-published")
    p = a.propulsion
    assert (p.motor.kv_rpm_per_v, p.battery.cells, p.esc.max_current_a) == (2300.0, 4, 30.0)
    assert p.battery.capacity_mah == 3000.0
    assert p.propeller.diameter_m == pytest.approx(8 * 0.0254, rel=1e-12)
    assert a.mass_kg == pytest.approx(1.5, rel=1e-12)
    # the published prop does fit the arms: the loader rule holds without relaxing
    assert p.propeller.diameter_m < 2 * 0.16 * math.sin(math.radians(60))


def test_yang2014_numbers_as_printed():
    a = load_airframe("tricopter-yang2014")
    assert a.mass_kg == 5.4
    assert np.allclose(a.mass.inertia_kg_m2, np.diag([0.92, 0.92, 0.78]), rtol=0, atol=0)
    assert not a.has_propulsion
    arm = [math.hypot(r.position_m[0], r.position_m[1]) for r in a.rotors]
    assert np.allclose(arm, 1.0, rtol=1e-7)
    hover_fraction = a.mass_kg * G0 / sum(r.thrust_coeff * r.speed_max_rad_s**2
                                          for r in a.rotors)
    assert 0.5 <= hover_fraction <= 0.6


def test_quad_x_and_plus_share_parts_and_inertia():
    """Same parts turned 45 deg: the 4-fold rotor ring has the same inertia either way."""
    x, p = load_airframe("quad-x-f450"), load_airframe("quad-plus-f450")
    assert x.mass_kg == pytest.approx(p.mass_kg, rel=1e-12)
    assert np.allclose(x.mass.inertia_kg_m2, p.mass.inertia_kg_m2, rtol=1e-6, atol=1e-9)
    az_x = [math.degrees(math.atan2(r.position_m[1], r.position_m[0])) % 360 for r in x.rotors]
    az_p = [math.degrees(math.atan2(r.position_m[1], r.position_m[0])) % 360 for r in p.rotors]
    assert np.allclose(az_x, [45, 135, 225, 315], atol=1e-4)
    assert np.allclose(az_p, [0, 90, 180, 270], atol=1e-4)
    for a in (x, p):
        assert [r.spin for r in a.rotors] == [1, -1, 1, -1]  # diagonal pairs alike


@pytest.mark.parametrize("name", [p for p in PRESETS if p != "tricopter-yang2014"])
def test_derived_rotor_coefficients(name):
    """k = C_T ρ D⁴/(4π²), b = C_P ρ D⁵/(8π³) for every rotor of a propulsion preset."""
    a = load_airframe(name)
    pr = a.propulsion.propeller
    d = pr.diameter_m
    for r in a.rotors:
        assert r.thrust_coeff == pytest.approx(
            pr.thrust_coeff_ct * RHO_SEA_LEVEL * d**4 / (4 * math.pi**2), rel=1e-12)
        assert r.torque_coeff == pytest.approx(
            pr.power_coeff_cp * RHO_SEA_LEVEL * d**5 / (8 * math.pi**3), rel=1e-12)


def test_derived_thrust_coefficient_is_the_static_thrust_law():
    """T = C_T ρ n² D⁴ with n in rev/s equals k Ω²."""
    a = airframe_from_dict(propulsion_dict())
    pr = a.propulsion.propeller
    omega = 1000.0
    n = omega / (2 * math.pi)
    assert a.rotors[0].thrust_coeff * omega**2 == pytest.approx(
        pr.thrust_coeff_ct * RHO_SEA_LEVEL * n**2 * pr.diameter_m**4, rel=1e-12)
    # power P = C_P ρ n³ D⁵ = Q Ω
    assert a.rotors[0].torque_coeff * omega**3 == pytest.approx(
        pr.power_coeff_cp * RHO_SEA_LEVEL * n**3 * pr.diameter_m**5, rel=1e-12)


@pytest.mark.parametrize("name", ["tricopter", "tricopter-as-published", "quad-x-f450"])
def test_derived_speed_max_matches_the_propulsion_model(name):
    """speed_max_rad_s derived by the loader is the steady full-throttle speed of
    copterlab.propulsion at the loaded bus voltage (one model)."""
    from copterlab.propulsion import full_throttle_speed

    a = load_airframe(name)
    p, n = a.propulsion, a.n_rotors
    w = a.rotors[0].speed_max_rad_s
    kt = 60 / (2 * math.pi * p.motor.kv_rpm_per_v)
    ri, eta = p.battery.internal_resistance_ohm, p.esc.efficiency
    i_aux = p.avionics_current_a + p.servo_current_a
    e = p.battery.cells * p.battery.cell_full_v
    i_m = min((e - ri * i_aux - kt * w) / (p.motor.resistance_ohm + n * ri / eta),
              p.esc.max_current_a)
    v_bus = e - ri * (n * i_m / eta + i_aux)
    assert w == pytest.approx(full_throttle_speed(v_bus, kt, p.motor.resistance_ohm,
                                                  p.motor.no_load_current_a,
                                                  a.rotors[0].torque_coeff,
                                                  p.esc.max_current_a), rel=1e-9)


def test_as_published_speed_is_esc_current_limited():
    a = load_airframe("tricopter-as-published")
    p = a.propulsion
    kt = 60 / (2 * math.pi * p.motor.kv_rpm_per_v)
    limited = math.sqrt(kt * (p.esc.max_current_a - p.motor.no_load_current_a)
                        / a.rotors[0].torque_coeff)
    assert a.rotors[0].speed_max_rad_s == pytest.approx(limited, rel=1e-12)


def test_rotor_inertia_estimated_from_prop_mass():
    a = airframe_from_dict(propulsion_dict())
    pr = a.propulsion.propeller
    assert a.rotors[0].inertia_kg_m2 == pytest.approx(pr.mass_kg * pr.diameter_m**2 / 12,
                                                      rel=1e-12)
    d = propulsion_dict()
    d["rotors"][0]["inertia_kg_m2"] = 4e-5
    assert airframe_from_dict(d).rotors[0].inertia_kg_m2 == 4e-5


def test_explicit_speed_max_overrides_derived():
    d = propulsion_dict()
    for r in d["rotors"]:
        r["speed_max_rpm"] = 9000.0
    a = airframe_from_dict(d)
    assert a.rotors[2].speed_max_rad_s == pytest.approx(9000 * 2 * math.pi / 60, rel=1e-12)


def test_edge_units_converted_once():
    d = base_dict()
    r = d["rotors"][0]
    del r["speed_max_rad_s"]
    r["speed_max_rpm"] = 6000.0
    r["speed_min_rpm"] = 600.0
    s = d["servos"][0]
    for k in ("angle_min_rad", "angle_max_rad", "rate_max_rad_s"):
        del s[k]
    s.update(angle_min_deg=-40.0, angle_max_deg=30.0, rate_max_deg_s=300.0)
    a = airframe_from_dict(d)
    assert a.rotors[0].speed_max_rad_s == pytest.approx(200 * math.pi, rel=1e-12)
    assert a.rotors[0].speed_min_rad_s == pytest.approx(20 * math.pi, rel=1e-12)
    assert a.servos[0].angle_min_rad == pytest.approx(math.radians(-40), rel=1e-12)
    assert a.servos[0].angle_max_rad == pytest.approx(math.radians(30), rel=1e-12)
    assert a.servos[0].rate_max_rad_s == pytest.approx(math.radians(300), rel=1e-12)
    p = airframe_from_dict(propulsion_dict()).propulsion.propeller
    assert (p.diameter_m, p.pitch_m) == pytest.approx((9 * 0.0254, 4.7 * 0.0254), rel=1e-12)


def test_spin_and_axis_parsed_and_normalised():
    d = base_dict()
    d["rotors"][1]["axis"] = [0.0, 0.3, -0.4]
    d["servos"][0]["tilt_axis"] = [2.0, 0.0, 0.0]
    a = airframe_from_dict(d)
    assert [r.spin for r in a.rotors] == [1, -1, 1]
    assert a.rotors[0].axis == (0.0, 0.0, -1.0)  # default: up in FRD
    assert a.rotors[1].axis == pytest.approx((0.0, 0.6, -0.8), rel=1e-15)
    assert a.servos[0].tilt_axis == (1.0, 0.0, 0.0)


def test_com_shift_from_components():
    """Rotor hubs and feet are moved by -CoM; mass.com_m keeps the file-frame CoM."""
    d = base_dict()
    del d["mass"]
    d["components"] = [
        {"kind": "box", "name": "body", "mass_kg": 1.0, "position_m": [0.0, 0.0, 0.0],
         "size_m": [0.2, 0.2, 0.05]},
        {"kind": "point", "name": "battery", "mass_kg": 0.5, "position_m": [0.06, 0.0, 0.09]},
    ]
    a = airframe_from_dict(d)
    com = np.array([0.02, 0.0, 0.03])  # (0.5 * 0.06, 0, 0.5 * 0.09) / 1.5
    assert np.allclose(a.mass.com_m, com, rtol=1e-14, atol=1e-17)
    for raw, r in zip(d["rotors"], a.rotors, strict=True):
        assert np.allclose(np.array(raw["position_m"]) - com, r.position_m, atol=1e-15)
    for raw, p in zip(d["contact"]["points_m"], a.contact.points_m, strict=True):
        assert np.allclose(np.array(raw) - com, p, atol=1e-15)
    assert a.components[1].position_m == (0.06, 0.0, 0.09)  # components stay in file frame
    assert a.mass_kg == 1.5


def test_com_shift_from_given_com():
    d = base_dict()
    d["mass"]["com_m"] = [0.01, -0.02, 0.03]
    a = airframe_from_dict(d)
    want = np.array(d["rotors"][2]["position_m"]) - [0.01, -0.02, 0.03]
    assert np.allclose(a.rotors[2].position_m, want, atol=1e-15)
    assert a.mass.com_m == (0.01, -0.02, 0.03)


def test_contact_defaults_from_mass():
    a = airframe_from_dict(base_dict())
    c = a.contact
    assert a.mass_kg * G0 / (3 * c.stiffness_n_m) == pytest.approx(0.0015, rel=1e-12)
    assert c.damping_n_s_m == pytest.approx(2 * math.sqrt(c.stiffness_n_m * a.mass_kg / 3),
                                            rel=1e-12)
    assert c.friction_coeff == 0.6


def test_drag_defaults_to_zero_and_reads_values():
    assert airframe_from_dict(base_dict()).drag.linear_n_s_m == (0.0, 0.0, 0.0)
    d = base_dict()
    d["drag"] = {"quadratic_n_s2_m2": [0.01, 0.02, 0.03]}
    drag = airframe_from_dict(d).drag
    assert drag.quadratic_n_s2_m2 == (0.01, 0.02, 0.03) and drag.angular_n_m_s_rad == (0, 0, 0)


@pytest.mark.parametrize("name", PRESETS)
def test_round_trip_through_dict(name):
    a = load_airframe(name)
    d = airframe_to_dict(a)
    b = airframe_from_dict(copy.deepcopy(d), file=a.file)
    assert airframe_to_dict(b).keys() == d.keys()
    # positions go back to the file frame and are shifted again: equal to rounding
    for ra, rb in zip(a.rotors, b.rotors, strict=True):
        assert np.allclose(ra.position_m, rb.position_m, rtol=0, atol=1e-15)
        assert replace(ra, position_m=rb.position_m) == rb
    assert np.allclose(a.contact.points_m, b.contact.points_m, rtol=0, atol=1e-15)
    assert replace(b, rotors=a.rotors, contact=a.contact) == a


def test_dict_and_toml_file_give_the_same_airframe(tmp_path):
    path = PRESETS_DIR / "tricopter.toml"
    with path.open("rb") as f:
        data = tomllib.load(f)
    assert airframe_from_dict(data, file=str(path)) == load_airframe("tricopter")
    # a copy elsewhere, loaded by path, is the same airframe but for its file
    copy_path = tmp_path / "mine.toml"
    copy_path.write_bytes(path.read_bytes())
    assert load_airframe(copy_path) == replace(load_airframe("tricopter"), file=str(copy_path))
    assert load_airframe(str(copy_path)).file == str(copy_path)


def test_propulsion_airframe_layout_has_energy_state_and_throttles():
    a = airframe_from_dict(propulsion_dict())
    assert a.state_names[-1] == "battery_charge_used_c"
    assert a.input_names[:3] == ("rotor1_throttle", "rotor2_throttle", "rotor3_throttle")
    b = airframe_from_dict(base_dict())
    assert "battery_charge_used_c" not in b.state_names
    assert b.input_names == ("rotor1_cmd_rad_s", "rotor2_cmd_rad_s", "rotor3_cmd_rad_s",
                             "servo_tail_cmd_rad")


def test_replace_revalidates():
    a = load_airframe("tricopter")
    with pytest.raises(AirframeError) as ei:
        replace(a, mass=replace(a.mass, mass_kg=-1.0))
    assert ei.value.key == "mass.mass_kg" and ei.value.file == a.file
    ok = replace(a, drag=replace(a.drag, linear_n_s_m=(0.1, 0.1, 0.1)))
    assert ok.drag.linear_n_s_m == (0.1, 0.1, 0.1)


def test_documented_example_loads():
    """The complete example in docs/airframe-format.md is a valid file."""
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[2] / "docs" / "airframe-format.md").read_text()
    blocks = doc.split("```toml\n")
    assert len(blocks) == 2, "expected exactly one toml example"
    text = blocks[1].split("```")[0]
    a = airframe_from_dict(tomllib.loads(text), file="docs/airframe-format.md")
    assert (a.n_rotors, a.n_servos, a.has_propulsion) == (3, 1, True)
    assert a.aero.model == "bem" and a.aero.rotor_radius_m == pytest.approx(0.1016)
    assert a.servos[0].angle_max_rad == pytest.approx(math.radians(40), rel=1e-12)
    assert a.rotors[2].inertia_kg_m2 == 3.5e-5
    assert a.rotors[0].inertia_kg_m2 == pytest.approx(0.009 * 0.2032**2 / 12, rel=1e-12)
