"""The gust analysis (copterlab.sim.analyses.gust): the Dryden spectra, the error
integral and its statistics against closed forms, the missions' windows, the command's
bad input; the flown loop against the plant linearization and a flight (slow tier)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad
from typer.testing import CliRunner

from copterlab.cli import app
from copterlab.missions import load_mission
from copterlab.missions.wind import dryden_scales
from copterlab.missions.windspec import TURBULENCE_SIGMA
from copterlab.sim.analyses.gust import (
    GustLoop,
    Window,
    _window_stats,
    dryden_psd,
    gust_spectrum,
    max_pass_probability,
    max_quantile,
    mission_windows,
    sensitivity_bandwidth,
)


@pytest.mark.parametrize("order", [1, 2])
def test_dryden_spectrum_integrates_to_the_variance(order):
    # the compiled filters driven by white noise of intensity π have variance σ²
    s, L, V = 1.5, 23.0, 2.0
    v, _ = quad(lambda w: float(dryden_psd(np.array([w]), s, L, V, order)[0]), 0, math.inf,
                limit=400)
    assert v == pytest.approx(s * s, rel=1e-6)


def test_dryden_time_constant_floors_the_speed_at_1_m_s():
    w = np.geomspace(1e-3, 10, 50)
    assert np.array_equal(dryden_psd(w, 1.0, 5.0, 0.0, 2), dryden_psd(w, 1.0, 5.0, 1.0, 2))
    assert not np.allclose(dryden_psd(w, 1.0, 5.0, 3.0, 2), dryden_psd(w, 1.0, 5.0, 1.0, 2))


def test_gust_spectrum_axes_and_levels():
    w = np.array([0.1])
    lh, lv = dryden_scales(1.0)
    sh, sv = TURBULENCE_SIGMA["moderate"]
    assert gust_spectrum("north", w, "moderate", altitude_m=1.0, speed_m_s=0.0)[0] == \
        pytest.approx(dryden_psd(w, sh, lh, 1.0, 1)[0])
    assert gust_spectrum("east", w, "moderate", altitude_m=1.0, speed_m_s=0.0)[0] == \
        pytest.approx(dryden_psd(w, sh, lh, 1.0, 2)[0])
    assert gust_spectrum("down", w, "moderate", altitude_m=1.0, speed_m_s=0.0)[0] == \
        pytest.approx(dryden_psd(w, sv, lv, 1.0, 2)[0])


def _first_order_loop(a: float, k: float, ts: float = 1e-3, n: int = 6000) -> GustLoop:
    """A synthetic loop: disturbance path a/(s(s+a)), sensitivity s/(s+k) — a first-order
    position loop of bandwidth k — on every axis."""
    w = np.geomspace(1e-4, math.pi / ts, n)
    s = 1j * w
    h = a / ((s + a) * (s + k))
    H = {ax: h for ax in ("north", "east", "down")}
    Hv = {ax: s * h for ax in ("north", "east", "down")}
    return GustLoop("synthetic", "pid", ts, w, H, Hv, {ax: a for ax in H}, 0.5)


def _closed_form_sigma2(sigma: float, tau: float, a: float, k: float) -> float:
    # σ² (2τ/π) a² / τ² ∫₀^∞ dω / ((ω²+b²)(ω²+a²)(ω²+k²)), b = 1/τ:
    # ∫ = π (a+b+k) / (2abk (a+b)(b+k)(k+a))
    b = 1.0 / tau
    integral = math.pi * (a + b + k) / (2 * a * b * k * (a + b) * (b + k) * (k + a))
    return sigma ** 2 * (2 * tau / math.pi) * a * a / tau ** 2 * integral


def test_error_integral_of_a_first_order_loop_has_its_closed_form():
    a, k = 0.4, 2.0
    loop = _first_order_loop(a, k)
    h = 10.0
    lh, _ = dryden_scales(h)
    sh = TURBULENCE_SIGMA["light"][0]
    win = Window("north", "pos", 60.0, 2.0, h)
    sigma, _ = _window_stats(loop, win, "light")
    assert sigma ** 2 == pytest.approx(_closed_form_sigma2(sh, lh / 2.0, a, k), rel=2e-3)
    # the sensitivity s/(s+k) reaches 1/√2 at ω = k
    assert loop.bandwidth("north") == pytest.approx(k, rel=1e-3)
    # the same loop κ = 3 times faster: the closed form with 3k
    sigma3, _ = _window_stats(loop, win, "light", kappa=3.0)
    assert sigma3 ** 2 == pytest.approx(_closed_form_sigma2(sh, lh / 2.0, a, 3 * k), rel=5e-3)
    assert sigma3 < sigma


def test_crossing_rate_of_a_known_spectrum():
    # velocity error of the first-order loop, e = s·a/((s+a)(s+k)) w: m₂/m₀ by quadrature
    a, k = 0.4, 2.0
    loop = _first_order_loop(a, k)
    win = Window("down", "vel", 10.0, 0.0, 1.0)
    sigma, n = _window_stats(loop, win, "moderate")
    _, lv = dryden_scales(1.0)
    sv = TURBULENCE_SIGMA["moderate"][1]

    def g2(w):
        return (a * w) ** 2 / ((w * w + a * a) * (w * w + k * k))

    def phi(w):
        return float(dryden_psd(np.array([w]), sv, lv, 1.0, 2)[0])

    m0 = quad(lambda w: g2(w) * phi(w), 0, math.inf, limit=400)[0]
    m2 = quad(lambda w: w * w * g2(w) * phi(w), 0, math.pi / loop.ts, limit=400)[0]
    assert sigma == pytest.approx(math.sqrt(m0), rel=2e-3)
    assert n == pytest.approx(2 * math.sqrt(m2 / m0) / (2 * math.pi) * 10.0, rel=5e-3)


def test_largest_error_quantile_is_the_poisson_crossing_closed_form():
    s, n, q = 0.01, 40.0, 0.95
    x = max_quantile([(s, n)], q)
    assert x == pytest.approx(s * math.sqrt(2 * math.log(n / -math.log(q))), rel=1e-9)
    assert max_pass_probability([(s, n)], x) == pytest.approx(q, rel=1e-9)
    # two equal windows: the quantile of 2n crossings
    assert max_quantile([(s, n), (s, n)], q) == pytest.approx(max_quantile([(s, 2 * n)], q))
    # a window too short to hold a crossing: the single instant's two-sided 95 %
    assert max_quantile([(s, 1e-6)], q) == pytest.approx(1.959963984540054 * s, rel=1e-9)


def test_sensitivity_bandwidth_interpolates_the_first_crossing():
    w = np.array([0.1, 1.0, 10.0, 100.0])
    s = np.array([0.1, 0.5, 0.9, 0.6])
    wb = sensitivity_bandwidth(w, s)
    assert 1.0 < wb < 10.0
    assert math.log(wb) == pytest.approx(math.log(1.0) + (math.sqrt(0.5) - 0.5) / 0.4
                                         * math.log(10.0))
    assert sensitivity_bandwidth(w, np.full(4, 0.1)) == math.inf


def test_mission_windows_follow_the_segments():
    path = mission_windows(load_mission("path"))
    # leg 1 flown north (error across it: east), the yaw −90°, leg 2 flown west (north)
    assert [w.axis for w in path["cross_track_error"]] == ["east", "north"]
    assert [w.duration_s for w in path["cross_track_error"]] == pytest.approx([5.0, 5.0])
    assert all(w.speed_m_s == 1.0 for w in path["cross_track_error"])
    # hovers of 3, 5, 3, 5 s less the 3 s settle
    assert [w.duration_s for w in path["hover_altitude_error_max"]] == \
        pytest.approx([0, 2, 0, 2])
    assert path["touchdown_speed"] == [Window("down", "vel", 0.0, 0.0, 0.0)]
    assert {w.axis for w in path["landing_drift"]} == {"north", "east"}
    circle = mission_windows(load_mission("circle"))
    assert sum(w.duration_s for w in circle["circle_radius_error"]) == pytest.approx(60.0)
    assert "hover_altitude_error_max" not in circle
    hover = mission_windows(load_mission("hover"))
    assert set(hover) == {"hover_altitude_error_max", "hover_altitude_error_rms"}
    assert hover["hover_altitude_error_max"][0].duration_s == pytest.approx(117.0)


@pytest.mark.parametrize("args, needle", [
    (["gusts", "hover", "--wind", "strong"], "--wind: 'strong' is not a turbulence level"),
    (["gusts", "hover", "--controller", "mpc"], "--controller"),
    (["gusts", "no-such-mission"], "no-such-mission"),
])
def test_gusts_bad_input_is_one_line_and_exit_2(args, needle):
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 2
    lines = [ln for ln in r.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("copterlab: ") and needle in lines[0]
    assert "Traceback" not in r.output


@pytest.mark.slow  # linearizes the compiled closed loop (compiles it cold) and flies
def test_flown_loop_rejects_gusts_as_the_plant_and_a_flight_say():
    from copterlab.airframe import load_airframe
    from copterlab.linearize import linearize
    from copterlab.missions import parse_wind_spec
    from copterlab.sim.analyses.gust import gust_loop, gust_rejection
    from copterlab.sim.flights.flight import fly_mission

    af = load_airframe("tricopter")
    loop = gust_loop(af, controller="pid")
    # the gust force per unit mass is the plant's own velocity damping (the wind enters
    # through the air-relative velocity): −∂v̇/∂v of the plant linearization
    lm = linearize(af)
    for k, axis in enumerate(("north", "east", "down")):
        i = lm.state_names.index(("vel_n_m_s", "vel_e_m_s", "vel_d_m_s")[k])
        assert loop.gust_accel_per_s[axis] == pytest.approx(-lm.A[i, i], rel=0.05)
        S = np.abs(loop.sensitivity(axis))
        assert S[0] < 1e-2  # the integrators reject a steady wind
        # a decade below Nyquist the loop no longer acts: e ≈ G_d w (nearer Nyquist the
        # hold's zero at z = −1 leaves the continuous G_d behind)
        j = int(np.searchsorted(loop.omega_rad_s, math.pi / loop.ts / 10.0))
        assert 0.8 < S[j] < 1.25
        assert 0.1 < loop.bandwidth(axis) < 20.0
    # a moderate-turbulence hover: the flown altitude rms within 35 % of the predicted σ
    r = gust_rejection(af, "hover", controller="pid", turbulence="moderate", loop=loop)
    sigma = next(s["sigma"] for s in r["specs"] if s["spec"] == "hover_altitude_error_rms")
    f = fly_mission(af, load_mission("hover"), wind=parse_wind_spec("moderate"))
    rms = next(q.value for q in f.requirements if q.name == "hover_altitude_error_rms")
    assert rms == pytest.approx(sigma, rel=0.35)
