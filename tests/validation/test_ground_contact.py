"""Ground contact beyond the landing gear (issue 13 item 4): a vehicle that tips over rests
on its rotor hubs and the outside of its body (copterlab.airframe.geometry), never inside the
ground, and the runtime guard reports the tip-over as a crash."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from copterlab.airframe import airframe_from_dict, airframe_to_dict, load_airframe
from copterlab.airframe.geometry import body_contact_points, derived_body_points
from copterlab.airframe.model import IDX_POS, IDX_QUAT, IDX_VEL
from copterlab.control.cascade import REF_SIZE
from copterlab.dynamics import P_N_BODY, body_penetration, gear_penetration, pack_params
from copterlab.errors import AirframeError
from copterlab.frames import quat_to_rotmat
from copterlab.sim import simulate_open_loop
from copterlab.sim.loop.layout import GR_SIZE, GuardLimits
from copterlab.sim.loop.stages import guard_stage
from copterlab.units import G0


@pytest.fixture(scope="module")
def quad():
    return load_airframe("quad-x-f450")


def test_derived_points_are_the_hubs_and_the_body_extremes(quad):
    pts = np.array(derived_body_points(quad))
    hubs = np.array([r.position_m for r in quad.rotors])
    for h in hubs:  # every rotor hub
        assert np.min(np.linalg.norm(pts - h, axis=1)) < 1e-12
    # the top: the GPS on its mast, 0.1 m above the frame centre (file frame)
    top = pts[np.argmin(pts[:, 2])]
    assert top[2] == pytest.approx(-0.1 - quad.mass.com_m[2], abs=1e-9)
    # sideways the motors' outsides (radius 14 mm beyond the hubs) are the extremes
    assert pts[:, 0].max() == pytest.approx(0.15909903 + 0.014 - quad.mass.com_m[0], abs=1e-7)
    # nothing at or below the feet: the gear is what it stands on
    feet_z = max(p[2] for p in quad.contact.points_m)
    assert np.all(pts[:, 2] < feet_z - 0.01)
    # the X frame's four-fold symmetry (the CoM is 2 µm off centre)
    turned = pts @ np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    for q in turned:
        assert np.min(np.linalg.norm(pts - q, axis=1)) < 1e-5


def test_given_points_replace_the_derived_ones(quad):
    d = airframe_to_dict(quad)
    d["contact"]["body_points_m"] = [[0.2, 0.0, -0.05], [-0.2, 0.0, -0.05], [0.0, 0.2, -0.05]]
    af = airframe_from_dict(d)
    com = np.array(af.mass.com_m)
    assert np.allclose(body_contact_points(af), np.array(d["contact"]["body_points_m"]) - com)
    assert airframe_from_dict(airframe_to_dict(af)).contact.body_points_m == \
        af.contact.body_points_m
    d["contact"]["body_points_m"] = []
    assert body_contact_points(airframe_from_dict(d)) == ()
    assert pack_params(airframe_from_dict(d))[P_N_BODY] == 0
    d["contact"]["body_points_m"] = [[0.2, 0.0, 0.2]]  # below the feet
    with pytest.raises(AirframeError, match="contact.body_points_m: point 1"):
        airframe_from_dict(d, file="q.toml")


def _drop(af, speed_m_s: float, height_m: float = 0.3, duration_s: float = 5.0):
    """Motors off, level, ``height_m`` up, sliding north at ``speed_m_s``."""
    x0 = np.zeros(af.n_states)
    x0[IDX_QUAT] = 1.0
    x0[IDX_POS + 2] = -height_m
    x0[IDX_VEL] = speed_m_s
    res = simulate_open_loop(af, x0, np.zeros(af.n_inputs), duration_s, 1e-3, log_every=10)
    assert res.status == "ok"
    return res


def _contact_heights(af, x) -> np.ndarray:
    """Height above the ground of every contact point (gear and body), m."""
    R = quat_to_rotmat(x[IDX_QUAT : IDX_QUAT + 4])
    pts = np.array([*af.contact.points_m, *body_contact_points(af)])
    return -(x[IDX_POS + 2] + pts @ R[2])


def test_a_quad_tipped_over_while_sliding_rests_on_its_side(quad):
    """Dropped from 0.3 m while sliding at 2 m/s, the feet's friction tips it over onto its
    motors: it comes to rest on two feet and the outsides of two motors, every contact point
    at or above the ground within the contact law's penetration (at most the whole weight
    on one point: m g / k) and the CoM well above the ground. Without body points (the old
    model) it sinks through and rests with its CoM 0.134 m below the ground, upside down."""
    res = _drop(quad, 2.0)
    x = res.states[-1]
    sink = quad.mass_kg * G0 / quad.contact.stiffness_n_m
    h = _contact_heights(quad, x)
    assert h.min() >= -sink
    assert -x[IDX_POS + 2] > 0.1  # the CoM: above the ground by most of its 0.13 m
    assert np.linalg.norm(x[IDX_VEL : IDX_VEL + 3]) < 1e-3  # at rest
    tilt = math.degrees(math.acos(1.0 - 2.0 * (x[IDX_QUAT + 1] ** 2 + x[IDX_QUAT + 2] ** 2)))
    assert 30.0 < tilt < 90.0  # on its side, not upside down
    loaded = h < 0.0
    assert loaded.sum() >= 3 and loaded[len(quad.contact.points_m):].any()
    # every logged sample kept the points out of the ground by more than the sink
    heights = np.array([_contact_heights(quad, xi).min() for xi in res.states])
    assert heights.min() > -0.03  # a 2 m/s impact compresses the contact a little
    # the old model: gear points only
    old = replace(quad, contact=replace(quad.contact, body_points_m=()))
    xo = _drop(old, 2.0).states[-1]
    assert -xo[IDX_POS + 2] == pytest.approx(-0.134, abs=0.002)


def test_a_gentle_slide_stays_on_its_feet(quad):
    """At 1 m/s the friction moment does not tip it: it stops on its gear, level, and no
    body point ever touches."""
    res = _drop(quad, 1.0)
    P = pack_params(quad)
    x = res.states[-1]
    assert gear_penetration(x, P) > 0.0
    assert max(body_penetration(xi, P) for xi in res.states) < 0.0
    assert 1.0 - 2.0 * (x[IDX_QUAT + 1] ** 2 + x[IDX_QUAT + 2] ** 2) > math.cos(1e-3)


def _guard(X, REF, T, P, limits):
    """The compiled guard stage over each logged state: (first row, record) or None."""
    G = limits.packed()
    for i, x in enumerate(X):
        ref = np.zeros(REF_SIZE)
        ref[:3] = REF[i]
        gr = np.zeros(GR_SIZE)
        if guard_stage(float(T[i]), np.ascontiguousarray(x), ref, P, G, gr):
            wmax = np.array([r.speed_max_rad_s for r in load_airframe("quad-x-f450").rotors])
            return i, limits.describe(gr, wmax)
    return None


def test_the_guard_reports_the_tip_over_as_a_crash(quad):
    """The tip-over ends on the side, below the flip guard's 90°: the crash guard reports
    it from the first sample a rotor hub or the body is in the ground (and an infinite
    crash speed switches it off, like the rest of the crash guard)."""
    res = _drop(quad, 2.0)
    P = pack_params(quad)
    X = res.states
    REF = X[:, IDX_POS : IDX_POS + 3].copy()  # a reference that follows: no fly-away
    row, info = _guard(X, REF, res.time_s, P, GuardLimits())
    assert info["guard"] == "crashed" and "tipped over" in info["detail"]
    assert body_penetration(X[row], P) > 0.0
    assert all(body_penetration(xi, P) <= 0.0 for xi in X[:row])
    assert _guard(X, REF, res.time_s, P, GuardLimits(crash_speed_m_s=math.inf)) is None
