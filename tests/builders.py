"""Airframes built directly from the dataclasses of ``copterlab.airframe.model``.

The tests use these instead of the TOML presets so they do not depend on the
loader; every number here is SI and about the centre of mass (body FRD).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from copterlab.airframe.model import (
    IDX_QUAT,
    Airframe,
    Contact,
    Drag,
    MassProperties,
    Rotor,
    Servo,
)

# tricopter geometry
ARM_M = 0.16  # centre of mass to each rotor hub, horizontal
ROTOR_Z_M = -0.02  # rotor plane 2 cm above the centre of mass
K_THRUST = 1.5e-5  # N/(rad/s)^2
B_TORQUE = 2.5e-7  # N·m/(rad/s)^2
J_ROTOR = 2e-5  # kg·m^2
MASS_KG = 1.5
GEAR_Z_M = 0.08  # landing-gear points 8 cm below the centre of mass
GEAR_K = 3000.0  # N/m per gear point


def make_tricopter(name: str = "test-tricopter", *, drag: bool = True) -> Airframe:
    """A Y tricopter: front-right rotor 1 (CW), front-left rotor 2 (CCW), tail rotor 3
    (CW) tilted about +x by servo ``tail``. The spins do not cancel (+1 −1 +1)."""
    rotors = []
    for az_deg, spin in ((60.0, 1), (-60.0, -1), (180.0, 1)):
        a = math.radians(az_deg)
        rotors.append(Rotor(
            position_m=(ARM_M * math.cos(a), ARM_M * math.sin(a), ROTOR_Z_M),
            spin=spin, thrust_coeff=K_THRUST, torque_coeff=B_TORQUE, inertia_kg_m2=J_ROTOR,
            speed_min_rad_s=0.0, speed_max_rad_s=1500.0, time_constant_s=0.03))
    servo = Servo(name="tail", rotor=3, tilt_axis=(1.0, 0.0, 0.0), angle_min_rad=-0.7,
                  angle_max_rad=0.7, rate_max_rad_s=5.2, time_constant_s=0.03)
    mass = MassProperties(MASS_KG, ((0.02, 0.0, 0.0), (0.0, 0.022, 0.0), (0.0, 0.0, 0.035)))
    # Three gear points whose centroid is under the centre of mass: equal static loads.
    contact = Contact(
        points_m=((0.1, 0.0, GEAR_Z_M), (-0.05, 0.087, GEAR_Z_M), (-0.05, -0.087, GEAR_Z_M)),
        stiffness_n_m=GEAR_K, damping_n_s_m=2.0 * math.sqrt(GEAR_K * MASS_KG / 3.0),
        friction_coeff=0.6)
    body_drag = Drag(linear_n_s_m=(0.1, 0.1, 0.2), quadratic_n_s2_m2=(0.02, 0.02, 0.04),
                     angular_n_m_s_rad=(1e-3, 1e-3, 2e-3)) if drag else Drag()
    return Airframe(name=name, rotors=tuple(rotors), servos=(servo,), mass=mass,
                    contact=contact, drag=body_drag)


def make_asymmetric_body(inertia_diag: tuple[float, float, float] = (0.01, 0.02, 0.03),
                         *, rotor_inertia: float = J_ROTOR) -> Airframe:
    """A quad-X body with three distinct principal moments; its rotors are meant to be
    stopped (speed 0, no rotor angular momentum) in the rigid-body tests."""
    rotors = []
    for az_deg, spin in ((45.0, 1), (135.0, -1), (-135.0, 1), (-45.0, -1)):
        a = math.radians(az_deg)
        rotors.append(Rotor(
            position_m=(0.2 * math.cos(a), 0.2 * math.sin(a), 0.0), spin=spin,
            thrust_coeff=K_THRUST, torque_coeff=B_TORQUE, inertia_kg_m2=rotor_inertia,
            speed_min_rad_s=0.0, speed_max_rad_s=1500.0, time_constant_s=0.03))
    i1, i2, i3 = inertia_diag
    mass = MassProperties(1.0, ((i1, 0.0, 0.0), (0.0, i2, 0.0), (0.0, 0.0, i3)))
    return Airframe(name="asymmetric-body", rotors=tuple(rotors), mass=mass)


def make_single_rotor_body(*, spin: int = 1, inertia_diag=(0.01, 0.02, 0.03),
                           rotor_inertia: float = J_ROTOR, torque_coeff: float = B_TORQUE,
                           thrust_coeff: float = K_THRUST,
                           time_constant_s: float = 0.05) -> Airframe:
    """One untilted rotor at the centre of mass: its thrust has no moment, so every
    torque on the body is the rotor's reaction or gyroscopic torque."""
    rotor = Rotor(position_m=(0.0, 0.0, 0.0), spin=spin, thrust_coeff=thrust_coeff,
                  torque_coeff=torque_coeff, inertia_kg_m2=rotor_inertia,
                  speed_min_rad_s=0.0, speed_max_rad_s=2000.0,
                  time_constant_s=time_constant_s)
    i1, i2, i3 = inertia_diag
    mass = MassProperties(1.0, ((i1, 0.0, 0.0), (0.0, i2, 0.0), (0.0, 0.0, i3)))
    return Airframe(name="single-rotor", rotors=(rotor,), mass=mass)


def rest_state(airframe: Airframe, *, altitude_m: float = 100.0) -> np.ndarray:
    """Level, at rest, rotors stopped, servos at zero, ``altitude_m`` above ground."""
    x = np.zeros(airframe.n_states)
    x[2] = -altitude_m
    x[IDX_QUAT] = 1.0
    return x


def with_speed_max(airframe: Airframe, speed_max_rad_s: float) -> Airframe:
    return replace(airframe, rotors=tuple(replace(r, speed_max_rad_s=speed_max_rad_s)
                                          for r in airframe.rotors))


def short_mission(name: str) -> str:
    """A short mission file's text (take-off to 0.6 m, 1 m at 1 m/s, a 30° yaw, a 1 s
    hover, landing at 0.5 m/s): a flight with every phase a log reader looks for."""
    return f"""name = "{name}"
[[segments]]
kind = "takeoff"
altitude_m = 0.6
climb_rate_m_s = 0.6
[[segments]]
kind = "goto"
distance_m = 1.0
speed_m_s = 1.0
[[segments]]
kind = "yaw"
angle_deg = 30.0
rate_deg_s = 30.0
[[segments]]
kind = "hover"
duration_s = 1.0
[[segments]]
kind = "land"
descent_m_s = 0.5
"""
