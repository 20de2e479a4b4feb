"""Wind model: constant, 1-cosine gust (closed form), Dryden turbulence statistics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from copterlab.missions import parse_wind_spec
from copterlab.missions.wind import (
    W_SIGMA_H,
    W_SIGMA_V,
    W_SIZE,
    WS_SIZE,
    counter_normal,
    dryden_scales,
    pack_wind,
    wind_step,
)


def _series(W: np.ndarray, n: int, dt: float, vel_n: float, alt: float) -> np.ndarray:
    ws = np.zeros(WS_SIZE)
    out = np.zeros(3)
    rec = np.empty((n, 3))
    for k in range(n):
        wind_step(k * dt, dt, k, W, ws, vel_n, 0.0, 0.0, alt, out)
        rec[k] = out
    return rec


def test_constant_plus_gust_closed_form() -> None:
    W = pack_wind(parse_wind_spec("constant:1,2,0+gust:4,0,-2@10+2"))
    dt = 1e-3
    ws = np.zeros(WS_SIZE)
    out = np.zeros(3)
    for t, shape in ((9.0, 0.0), (10.5, 0.5), (11.0, 1.0), (11.5, 0.5), (12.5, 0.0)):
        wind_step(t, dt, 0, W, ws, 0.0, 0.0, 0.0, 1.0, out)
        np.testing.assert_allclose(out, [1 + 4 * shape, 2.0, -2 * shape], atol=1e-12)


def test_counter_noise_is_standard_normal_and_keyed() -> None:
    x = np.array([counter_normal(3, k, 0) for k in range(100_000)])
    assert abs(x.mean()) < 0.02 and abs(x.std() - 1.0) < 0.02
    assert counter_normal(3, 17, 1) == counter_normal(3, 17, 1)
    assert counter_normal(3, 17, 1) != counter_normal(4, 17, 1)
    assert counter_normal(3, 17, 1) != counter_normal(3, 17, 2)


def test_dryden_scale_lengths_low_altitude() -> None:
    lh, lv = dryden_scales(100 * 0.3048)  # 100 ft
    assert lv == pytest.approx(100 * 0.3048)
    assert lh == pytest.approx(100 / (0.177 + 0.000823 * 100) ** 1.2 * 0.3048)
    assert dryden_scales(0.5) == dryden_scales(10 * 0.3048)  # clamped at 10 ft


def test_dryden_intensities_match_sigma() -> None:
    """σ_u = σ_v = 0.5, σ_w = 0.25 m/s: the filters are normalised to these variances."""
    W = np.zeros(W_SIZE)
    W[W_SIGMA_H] = 0.5
    W[W_SIGMA_V] = 0.25
    dt = 1e-3
    # fast airspeed -> short correlation times, so 400 s holds hundreds of them
    rec = _series(W, 400_000, dt, 25.0, 3.0)[20_000:]
    lh, lv = dryden_scales(3.0)
    assert lh / 25.0 < 1.5  # correlation time of u, v
    std = rec.std(axis=0)
    np.testing.assert_allclose(std, [0.5, 0.5, 0.25], rtol=0.15)
    assert np.all(np.abs(rec.mean(axis=0)) < 0.1)


def test_turbulence_time_scale_follows_speed_through_the_mean_air() -> None:
    """Taylor's frozen turbulence: a vehicle at rest in a 25 m/s mean wind sees the
    turbulence a vehicle flying at 25 m/s through still air sees (the same filter, the
    same noise), plus the mean wind."""
    spec = parse_wind_spec("moderate+seed:4")
    W = pack_wind(spec)
    W_mean = pack_wind(parse_wind_spec("constant:25,0,0+moderate+seed:4"))
    still = _series(W, 20_000, 1e-3, -25.0, 10.0)
    at_rest = _series(W_mean, 20_000, 1e-3, 0.0, 10.0)
    np.testing.assert_allclose(at_rest - [25.0, 0.0, 0.0], still, rtol=0, atol=1e-12)


def test_moderate_turbulence_stays_bounded_at_hover() -> None:
    """At rest near the ground (τ_w = L_w / 1 m/s ≈ 3 s) moderate turbulence keeps its
    intensity over a long record. Before the time constants ignored the turbulence's own
    velocity, this record reached 1e157 m/s at 16.5 s (the default seed)."""
    W = pack_wind(parse_wind_spec("moderate"))
    rec = _series(W, 300_000, 1e-3, 0.0, 1.0)
    assert np.all(np.isfinite(rec))
    # σ_w = 0.75 m/s; 300 s hold ~100 correlation times of w: 25 % on its sample std
    assert abs(rec[:, 2].std() / 0.75 - 1.0) < 0.25
    assert np.abs(rec).max() < 8 * 1.5


def test_light_turbulence_spec_and_seed() -> None:
    w = parse_wind_spec("light+seed:5")
    W = pack_wind(w)
    assert W[W_SIGMA_H] == 0.5 and W[W_SIGMA_V] == 0.25
    a = _series(W, 2000, 1e-3, 1.0, 1.0)
    b = _series(W, 2000, 1e-3, 1.0, 1.0)
    np.testing.assert_array_equal(a, b)
    c = _series(pack_wind(parse_wind_spec("light+seed:6")), 2000, 1e-3, 1.0, 1.0)
    assert not np.array_equal(a, c)
    assert math.isfinite(float(np.sum(a)))
