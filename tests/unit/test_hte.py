"""The hover-thrust estimator's filter (control/hte.py) on a point mass: it converges to
the hover thrust, its time constant is the one it was designed for, it holds on the
ground and rejects an acceleration its model cannot explain, and off it is the nominal
weight. Run through the kernels' Python functions (no compile)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from copterlab.control.hte import (
    HS_INIT,
    HS_P,
    HS_SIZE,
    HS_T,
    HoverThrustConfig,
    hte_from_dict,
    hte_set_thrust,
    hte_update,
    pack_hte,
)
from copterlab.errors import InputError
from copterlab.units import G0

update = hte_update.py_func
set_thrust = hte_set_thrust.py_func
DT = 0.002
W0 = 14.7  # N


def _fly(C, S, t_true, duration_s, *, noise=0.0, rng=None, p_d=-1.0, v_d=0.0,
         t_v_of=None):
    """A point mass held by thrust T_v = the estimate (or ``t_v_of(estimate)``), with the
    true hover thrust ``t_true``: a_d = g(1 − T_v/t_true) + noise. Returns the estimates."""
    if S[HS_INIT] == 0.0:
        update(C, 0, S, 0, v_d, 0.0, DT, False)  # first seen on the ground at p_d = 0
    out = []
    for _ in range(int(round(duration_s / DT))):
        th = update(C, 0, S, 0, v_d, p_d, DT, False)
        out.append(th)
        t_v = th if t_v_of is None else t_v_of(th)
        set_thrust(S, 0, t_v)
        a = G0 * (1.0 - t_v / t_true) + (noise * rng.standard_normal() if noise else 0.0)
        v_d += a * DT
    return np.array(out)


@pytest.mark.parametrize("mismatch", [0.9, 1.1])
def test_converges_to_the_hover_thrust_in_noise(mismatch):
    cfg = HoverThrustConfig(enabled=True)
    C = pack_hte(cfg, W0, DT, G0)
    S = np.zeros(HS_SIZE)
    est = _fly(C, S, mismatch * W0, 10.0, noise=1.0, rng=np.random.default_rng(3))
    # within 1 % of the true hover thrust 2 s in (one time constant; the initial variance,
    # (20 % of W0)², lets the first samples move it fast), and after 10 s
    assert abs(est[int(2.0 / DT)] / (mismatch * W0) - 1.0) < 0.01
    assert abs(est[-1] / (mismatch * W0) - 1.0) < 0.01


def test_time_constant_is_the_designed_one():
    """Settled, a step of the true hover thrust decays with the time constant asked for
    (q sized from it: K·H ≈ T_s/τ)."""
    cfg = HoverThrustConfig(enabled=True, time_constant_s=2.0)
    C = pack_hte(cfg, W0, DT, G0)
    S = np.zeros(HS_SIZE)
    _fly(C, S, W0, 60.0)  # the variance settles to its steady state
    est = _fly(C, S, 1.05 * W0, 2.0, t_v_of=lambda th: W0)  # thrust held: pure filter
    left = (1.05 * W0 - est[-1]) / (0.05 * W0)
    assert abs(left - math.exp(-1.0)) < 0.08


def test_holds_on_the_ground_and_gates():
    C = pack_hte(HoverThrustConfig(enabled=True), W0, DT, G0)
    S = np.zeros(HS_SIZE)
    # on the ground: thrust below the weight, no acceleration (contact), at the first
    # altitude seen
    for _ in range(1000):
        assert update(C, 0, S, 0, 0.0, 0.0, DT, False) == W0
        set_thrust(S, 0, 0.8 * W0)
    assert S[HS_INIT] == 1.0 and S[HS_T] == W0
    # in the air a 30 m/s² kick (a gust, a bump) is outside the 3σ gate: no update
    S2 = np.zeros(HS_SIZE)
    update(C, 0, S2, 0, 0.0, 0.0, DT, False)
    set_thrust(S2, 0, W0)
    p_before = S2[HS_P]
    th = update(C, 0, S2, 0, 30.0 * DT, -1.0, DT, False)
    assert th == W0 and S2[HS_T] == W0 and S2[HS_P] > p_before


def test_a_saturated_sample_is_not_used():
    """The previous sample's thrust clipped at the rotors' limits: the thrust that acted
    was not the stored one (a thrust-limited climb: the vehicle accelerates less than
    the command says, which reads as a heavier vehicle), so the estimate holds."""
    C = pack_hte(HoverThrustConfig(enabled=True), W0, DT, G0)
    S = np.zeros(HS_SIZE)
    update(C, 0, S, 0, 0.0, 0.0, DT, False)
    set_thrust(S, 0, 1.5 * W0)  # commanded; what acts is the limit, W0: no acceleration
    assert update(C, 0, S, 0, 0.0, -1.0, DT, True) == W0 and S[HS_T] == W0
    set_thrust(S, 0, 1.5 * W0)
    assert update(C, 0, S, 0, 0.0, -1.0, DT, False) > W0  # the same sample, used


def test_off_is_the_nominal_weight():
    C = pack_hte(HoverThrustConfig(enabled=False), W0, DT, G0)
    S = np.zeros(HS_SIZE)
    est = _fly(C, S, 1.1 * W0, 1.0)
    assert np.all(est == W0) and S[HS_T] == S[HS_P] == S[HS_INIT] == 0.0


def test_gains_table_is_checked():
    assert hte_from_dict({"enabled": True}, file="g.toml").enabled
    with pytest.raises(InputError, match=r"g.toml: hover_thrust.tau: unknown key"):
        hte_from_dict({"tau": 1.0}, file="g.toml")
    with pytest.raises(InputError, match=r"hover_thrust.enabled: must be true or false"):
        hte_from_dict({"enabled": 1}, file="g.toml")
    with pytest.raises(InputError, match=r"hover_thrust.time_constant_s: must be a finite"):
        hte_from_dict({"time_constant_s": 0}, file="g.toml")
