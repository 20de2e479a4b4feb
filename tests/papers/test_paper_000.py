"""Paper 000 (Sai & Tun, tricopter): each claim's computed value against the paper's
expression or the physics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from paper_helpers import by_id, check_well_formed, numbers_in, seed_text

from copterlab.frames import euler_to_rotmat
from copterlab.papers import p000
from copterlab.units import G0


@pytest.fixture(scope="module")
def claims():
    return by_id(p000.claims())


def test_well_formed(claims):
    check_well_formed(claims.values())


def test_printed_numbers_are_the_papers():
    nums = numbers_in(seed_text("000"))
    for v in (*p000.SPEEDS, 56, 28, 32, 45):
        assert v in nums, v


def test_force_equations_term_by_term(claims):
    u, v, w = (claims[f"force_eq{k}"].copterlab_value for k in (1, 2, 3))
    for d in (u, v, w):
        assert d["force_rel_diff"] < 1e-9  # F/m is right in all three
    assert u["coupling_rel_diff"] < 1e-8 and u["gravity_rel_diff"] < 1e-9
    assert claims["force_eq1"].agrees is True
    # v̇: −p w should be +p w, −g sin φ cos θ should be +; ẇ: −g cos φ cos θ should be +
    assert v["coupling_rel_diff"] > 0.5 and v["gravity_rel_diff"] == pytest.approx(2, rel=1e-6)
    assert w["coupling_rel_diff"] < 1e-8
    assert w["gravity_rel_diff"] == pytest.approx(2, rel=1e-3)
    assert claims["force_eq2"].agrees is False and claims["force_eq3"].agrees is False
    ec = p000.equation_checks()
    # copterlab's body-axis coupling is −ω × v exactly, and its gravity is −(paper's) in v, w
    assert np.all(ec["coupling_vs_minus_omega_cross_v"] < 1e-8)
    assert np.all(ec["gravity_flipped"][1:] < 1e-9)


def test_gravity_in_body_axes_closed_form():
    # independent of the derivative: R_wbᵀ (0, 0, g) for φ = 0.3, θ = 0.2
    phi, th = 0.3, 0.2
    g_b = euler_to_rotmat(phi, th, 1.0).T @ np.array([0.0, 0.0, G0])
    assert g_b == pytest.approx(G0 * np.array([-math.sin(th), math.sin(phi) * math.cos(th),
                                               math.cos(phi) * math.cos(th)]), abs=1e-12)
    assert p000.paper_gravity(phi, th)[1:] == pytest.approx(-g_b[1:], abs=1e-12)


def test_moment_kinematics_and_tau(claims):
    assert claims["moment_equations"].agrees is True
    assert max(claims["moment_equations"].copterlab_value["rel_diff"]) < 1e-9
    assert claims["kinematic_equations"].agrees is True
    c = claims["rotational_tau_equals_i_wdot"]
    assert c.agrees is False and c.copterlab_value > 1.0


def test_rotation_matrix(claims):
    c = claims["rotation_matrix_entries"]
    assert c.copterlab_value["wrong_entries"] == [[2, 2], [3, 1], [3, 2]]
    assert c.agrees is False
    use = claims["rotation_matrix_use"].copterlab_value
    assert use["Q_equals_R_wb_transpose_to"] < 1e-12
    a = (0.4, -0.3, 1.2)
    assert p000.q_factors(*a) == pytest.approx(euler_to_rotmat(*a).T, abs=1e-15)
    assert use["unit_body_force_error_max"] > 1.0
    assert claims["rotation_matrix_use"].agrees is False


@pytest.mark.parametrize(("axis", "k", "n_own", "kind"), [
    ("xx", 0, 2, "transverse"), ("yy", 1, 3, "transverse"), ("zz", 2, 3, "axial")])
def test_inertia_drops_motor_terms(claims, axis, k, n_own, kind):
    c = claims[f"inertia_{axis}"]
    m, r, h = 0.056, 0.014, 0.032
    own = m * (3 * r**2 + h**2) / 12 if kind == "transverse" else m * r**2 / 2
    assert c.copterlab_value - c.paper_value == pytest.approx(n_own * own, rel=1e-9)
    assert c.agrees is False
    # the printed point-mass terms alone: 3/2 m l² (x, y), 3 m l² (z)
    im = p000.inertia_model()
    pm = (1.5 if k < 2 else 3.0) * m * im["l"] ** 2
    box = im["m_o"] / 12 * (im["b"] ** 2, im["a"] ** 2, im["a"] ** 2 + im["b"] ** 2)[k]
    extra = own if k == 0 else 0.0  # the one motor's own term the paper keeps in Ixx
    assert c.paper_value == pytest.approx(pm + box + extra, rel=1e-12)


def test_strategies(claims):
    for name in ("altitude", "roll_ccw", "roll_cw", "pitch", "yaw"):
        assert claims[f"strategy_{name}"].agrees is True, name
    ccw = claims["strategy_roll_ccw"].copterlab_value
    cw = claims["strategy_roll_cw"].copterlab_value
    assert ccw["p_rad_s"] < 0 < cw["p_rad_s"]
    # symmetric commands, near-symmetric responses
    assert ccw["p_rad_s"] == pytest.approx(-cw["p_rad_s"], rel=0.05)
    assert claims["strategy_altitude"].copterlab_value["d_alt_m"] > 0
    assert claims["strategy_pitch"].copterlab_value["q_rad_s"] < 0  # faster tail: nose down


def test_velocity_model(claims):
    k2 = p000.paper_k2()
    a = p000.airframe()
    assert k2 == pytest.approx(a.rotors[0].thrust_coeff * 0.25 / a.mass_kg, rel=1e-9)
    c1 = claims["velocity_model_case1"].copterlab_value
    for w in p000.SPEEDS:
        d = c1[f"{w:g}"]
        assert d["paper_position_at_10s_m"] == pytest.approx(math.sqrt(3 * k2) * w * 10, rel=1e-12)
        assert d["thrust_to_weight"] == pytest.approx(3 * a.rotors[0].thrust_coeff * w**2
                                                      / (a.mass_kg * G0), rel=1e-12)
        assert d["thrust_to_weight"] < 0.15 and d["leaves_ground"] is False
        assert d["max_altitude_change_m"] < 1e-3  # only the gear unloading
    assert claims["velocity_model_case1"].agrees is False
    c2 = claims["velocity_model_case2"].copterlab_value
    for alpha in p000.SPEEDS:
        d = c2[f"{alpha:g}"]
        # lift-off when k Σ (α t)² = m g, delayed by the 0.06 s motor lag (< 0.2 s)
        assert 0 <= d["liftoff_s"] - d["hover_speed_over_alpha_s"] < 0.2
    assert claims["velocity_model_case2"].agrees is False
    der = claims["velocity_model_derivation"].copterlab_value
    assert der["direction_cosines_sum_of_squares"] == pytest.approx(1.5)
    assert der["body_rate_at_hover_rad_s"] < 1e-9
    assert der["rotor_speed_at_hover_rad_s"] == pytest.approx(
        math.sqrt(a.mass_kg * G0 / (3 * a.rotors[0].thrust_coeff)), rel=1e-9)
    assert claims["velocity_model_derivation"].agrees is False
