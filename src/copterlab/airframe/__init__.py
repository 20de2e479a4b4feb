"""Airframes: file format, validation, presets and mass properties (layer 1)."""

from copterlab.airframe.loader import (
    PRESETS_DIR,
    airframe_from_dict,
    airframe_to_dict,
    list_presets,
    load_airframe,
    preset_path,
)
from copterlab.airframe.mass import component_inertia, inertia_about, mass_properties
from copterlab.airframe.model import (
    Airframe,
    Battery,
    Component,
    Contact,
    Drag,
    Esc,
    MassProperties,
    Motor,
    Propeller,
    Propulsion,
    Rotor,
    Servo,
)
from copterlab.airframe.validate import check_inertia, validate_airframe
from copterlab.airframe.writer import airframe_to_toml

__all__ = [
    "PRESETS_DIR",
    "Airframe",
    "Battery",
    "Component",
    "Contact",
    "Drag",
    "Esc",
    "MassProperties",
    "Motor",
    "Propeller",
    "Propulsion",
    "Rotor",
    "Servo",
    "airframe_from_dict",
    "airframe_to_dict",
    "airframe_to_toml",
    "check_inertia",
    "component_inertia",
    "inertia_about",
    "list_presets",
    "load_airframe",
    "mass_properties",
    "preset_path",
    "validate_airframe",
]
