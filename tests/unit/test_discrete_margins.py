"""Margins of a sampled loop against closed forms: a pure one-sample delay K/z, whose
phase −ωT reaches −180° exactly at the Nyquist frequency without passing it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from copterlab.control.linear import discrete_margins

TS = 0.002


def _delay_loop(k: float) -> dict:
    # z⁺ = v, y = −k z: G = −k/z, so the loop gain L = −G = k/z
    return discrete_margins(np.zeros((1, 1)), np.ones(1), np.array([-k]), 0.0, TS)


@pytest.mark.parametrize("k", [0.1, 0.5, 0.9])
def test_gain_margin_of_a_delay_is_read_at_nyquist(k):
    m = _delay_loop(k)
    # |L| = k < 1 everywhere: no gain crossover; L(−1) = −k: phase −180° at π/T
    assert m["phase_margin_deg"] is None
    assert m["gain_margin_db"] == pytest.approx(-20 * math.log10(k), rel=1e-12)
    assert m["phase_crossover_rad_s"] == pytest.approx(math.pi / TS)
    assert m["closed_loop_stable"]  # the closed-loop pole is −k


def test_beyond_the_margin_the_delay_loop_is_unstable():
    m = _delay_loop(1.05)  # 0.42 dB past a margin of 0 dB: the pole at −1.05
    assert not m["closed_loop_stable"]
    assert m["gain_margin_db"] is None  # |L| > 1 at the crossover: only a reduction margin
    assert m["gain_reduction_margin_db"] == pytest.approx(-20 * math.log10(1.05), rel=1e-12)
