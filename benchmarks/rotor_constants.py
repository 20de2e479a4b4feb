"""Every preset's blade-element constants: the derived solidity beside the geometric one,
and the per-rotor heave damping beside the closed form and the measured propeller.

    python benchmarks/rotor_constants.py        # the table of docs/dynamics.md

σ is derived from the rotor's static k, b at the aerodynamic pitch θ₇₅ − α₀
(copterlab.airframe.model.blade_element_constants); "α₀ = 0" is the derivation before
the zero-lift angle. Geometric σ = N c(0.75 R)/(π R) where the propeller's planform is
published. Heave damping per rotor: −dT/dV_c at the free-air hover speed, a central
difference of the model's rotor thrust (copterlab.aero.rotor_aero) and the closed form
ρA ΩR·2σaλ/(16λ + σa) (scaled as the model scales its static point); measured:
−(dC_T/dJ) ρ n D³ at the hover rpm.
"""

from __future__ import annotations

import math

from copterlab.aero import A_T0, rotor_aero
from copterlab.airframe import list_presets, load_airframe
from copterlab.airframe.model import blade_element_constants
from copterlab.dynamics import aero_base, pack_params
from copterlab.trim import hover_trim
from copterlab.units import RHO_SEA_LEVEL as RHO

# N c(0.75R) / (π R): APC 10x4.7SF, c/R = 0.197 at 0.75 R, 2 blades (UIUC
# apcsf_10x4.7_geom); the tricopters' 8x4.5 carries the APC SF 8-inch family's numbers,
# taken here with the same SF planform (an assumption: its geometry is not published);
# the 17-inch rotor of tricopter-yang2014 is assumed throughout
_SF = 2 * 0.197 / math.pi
_TRIS = ("tricopter", "tricopter-as-published", "tricopter-mtu")
GEOMETRIC_SIGMA = {"quad-x-f450": _SF, "quad-plus-f450": _SF} | dict.fromkeys(_TRIS, _SF)
# measured dC_T/dJ: the quads near J = 0.1-0.25 (UIUC apcsf_10x4.7_kt0836_4014,
# _kt0837_5018); the tricopters' measured neighbours at J = 0.17-0.26
# (apcsf_8x3.8_2778rd_4007 -0.138, apcsf_8x6_2784rd_4010 -0.112)
MEASURED_DCT_DJ = ({"quad-x-f450": (-0.17, -0.11), "quad-plus-f450": (-0.17, -0.11)}
                   | dict.fromkeys(_TRIS, (-0.138, -0.112)))


def heave_per_rotor(af, i: int = 0) -> tuple[float, float, float]:
    t = hover_trim(af)
    P = pack_params(af, contact=False, drag=False)
    ab = aero_base(P)
    r = af.rotors[i]
    om = t.rotor_speeds_rad_s[i]

    def thrust(vz: float) -> float:
        return rotor_aero(P, ab, i, r.thrust_coeff, r.torque_coeff, om, 0.0, 0.0, -1.0,
                          0.0, 0.0, vz, 1e3)[0]

    h = 1e-4
    fd = (thrust(h) - thrust(-h)) / (2 * h)  # hub moving down (descent) gains thrust
    a = af.aero
    R = a.rotor_radius_m
    A = math.pi * R * R
    sa = a.solidity * a.lift_slope_per_rad
    s = r.thrust_coeff / P[ab + A_T0]
    lam = math.sqrt(thrust(0.0) / s / (2 * RHO * A)) / (om * R)
    closed = s * RHO * A * om * R * 2 * sa * lam / (16 * lam + sa)
    return fd, closed, om


def main() -> None:
    print("| preset | propeller | θ₇₅ ° | α₀ ° | σ derived | σ derived, α₀ = 0 (before) "
          "| σ geometric | −dT/dV_c per rotor N·s/m | closed form | measured |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for name in list_presets():
        af = load_airframe(name)
        a = af.aero
        if a.model != "bem":
            continue
        r = af.rotors[0]
        before = blade_element_constants(r.thrust_coeff, r.torque_coeff, a.rotor_radius_m,
                                         a.pitch_75_rad, a.lift_slope_per_rad)["sigma"]
        fd, closed, om = heave_per_rotor(af)
        geo = GEOMETRIC_SIGMA.get(name)
        meas = MEASURED_DCT_DJ.get(name)
        n, d = om / (2 * math.pi), 2 * a.rotor_radius_m
        m = (f"{-meas[1] * RHO * n * d**3:.3f}–{-meas[0] * RHO * n * d**3:.3f}" if meas
             else "—")
        prop = af.propulsion.propeller.name if af.propulsion else f"{d / 0.0254:.0f} in (assumed)"
        print(f"| `{name}` | {prop} | {math.degrees(a.pitch_75_rad):.2f} | "
              f"{math.degrees(a.zero_lift_angle_rad):.1f} | {a.solidity:.3f} | {before:.3f} | "
              f"{'—' if geo is None else f'{geo:.3f}'} | {fd:.3f} | {closed:.3f} | {m} |")


if __name__ == "__main__":
    main()
