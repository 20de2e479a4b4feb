"""Batched closed loop (copterlab.sim.loop.batch): every vehicle of a batch equals its single
run bit for bit — final state, decimated log and every summary metric, recomputed
here from the single run's per-step log — and a summary-only batch of 100 000
vehicles holds well under 1 GB (arrays' nbytes; nothing is timed)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from copterlab.airframe import load_airframe
from copterlab.airframe.model import IDX_POS, IDX_QUAT, IDX_ROTOR, IDX_VEL
from copterlab.dynamics import (
    P_GLOBAL_SIZE,
    P_N_ROTORS,
    R_WMAX,
    ROTOR_STRIDE,
    body_penetration,
    gear_penetration,
)
from copterlab.missions import parse_wind_spec
from copterlab.missions.reference import hold_reference
from copterlab.sim.loop import layout as core
from copterlab.sim.loop.batch import run_plan, simulate_batch
from copterlab.sim.loop.batch_plan import estimate_bytes, plan_batch, vehicle_arrays
from copterlab.sim.loop.closed_loop import closed_loop_run, new_bundle


@pytest.fixture(scope="module")
def tri():
    return load_airframe("tricopter")


def _single(plan, i: int, log_every: int):
    v = vehicle_arrays(plan, i)
    out = closed_loop_run(v, new_bundle(v), 0, plan.n_steps, log_every)
    return (out.states, out.inputs, out.ref, out.flags, out.n_logged, out.status, out.x_end,
            out.time_s), {"P": v.P, "x0": v.x0, "C": v.C, "W": v.W}


def _summary_from_log(X, REF, T, P, G, n_valid):
    """The SM_* metrics recomputed from a per-step log (rows 1…: after each step), with
    the kernel's arithmetic (elementwise IEEE operations, sums in step order)."""
    X, REF, T = X[1:n_valid], REF[1:n_valid], T[1:n_valid]
    e_alt = REF[:, 2] - X[:, IDX_POS + 2]
    s2 = 0.0
    for e in e_alt:
        s2 += e * e
    dn = X[:, IDX_POS] - REF[:, 0]
    de = X[:, IDX_POS + 1] - REF[:, 1]
    dd = X[:, IDX_POS + 2] - REF[:, 2]
    d = np.sqrt(dn * dn + de * de + dd * dd)
    qx, qy = X[:, IDX_QUAT + 1], X[:, IDX_QUAT + 2]
    ct = 1.0 - 2.0 * (qx * qx + qy * qy)
    nr = int(P[P_N_ROTORS])
    wmax = np.array([P[P_GLOBAL_SIZE + i * ROTOR_STRIDE + R_WMAX] for i in range(nr)])
    om = X[:, IDX_ROTOR : IDX_ROTOR + nr]
    over = (om > G[core.G_OVERSPEED] * wmax).any(axis=1)
    crash = np.array([(x[IDX_VEL + 2] > G[core.G_CRASH_SPEED] and gear_penetration(x, P) > 0.0)
                      or (G[core.G_CRASH_SPEED] < np.inf and body_penetration(x, P) > 0.0)
                      for x in X])

    def first(mask):
        idx = np.flatnonzero(mask)
        return T[idx[0]] if idx.size else math.inf

    return {
        core.SM_STEPS: float(len(X)),
        core.SM_T_END: T[-1],
        core.SM_MAX_ALT_ERR: np.max(np.abs(e_alt)),
        core.SM_SUM_ALT_ERR2: s2,
        core.SM_MAX_POS_ERR: np.max(d),
        core.SM_FINAL_POS_ERR: d[-1],
        core.SM_MIN_COS_TILT: np.min(ct),
        core.SM_MAX_ROTOR_RATIO: np.max(om / wmax),
        core.SM_T_FLYAWAY: first(d > G[core.G_FLYAWAY_M]),
        core.SM_T_FLIP: first(ct < G[core.G_COS_TILT_MIN]),
        core.SM_T_OVERSPEED: first(over),
        core.SM_T_CRASH: first(crash),
    }


def test_batched_equals_single_runs_bit_for_bit(tri):
    n = 5
    m0 = tri.mass_kg
    izz = tri.mass.inertia_kg_m2[2][2]
    ov = {
        "mass_kg": m0 * np.array([1.0, 1.08, 0.93, 1.0, 1.02]),
        "inertia_kg_m2.2.2": izz * np.array([1.0, 1.0, 1.2, 0.85, 1.0]),
        "thrust_coeff_scale": np.array([1.0, 0.97, 1.03, 1.0, 1.01]),
        "control.rate.roll.kp": np.array([30.0, 24.0, 36.0, 30.0, 28.0]),
        "control.vel.north.kp": np.array([3.0, 3.0, 2.5, 3.5, 3.0]),
        "x0_offset.pos_n_m": np.array([0.0, 0.3, -0.2, 0.0, 0.1]),
        "x0_offset.vel_e_m_s": np.array([0.0, 0.0, 0.2, -0.3, 0.0]),
        "wind.seed": np.array([0, 1, 2, 3, 4]),
    }
    wind = parse_wind_spec("light")
    plan = plan_batch(tri, "path", n=n, overrides=ov, duration_s=1.5, wind=wind, log_every=50)
    res = run_plan(plan, threads=2)
    summ_only = simulate_batch(tri, "path", n=n, overrides=ov, duration_s=1.5, wind=wind)
    assert summ_only.states is None
    assert np.array_equal(summ_only.x_end, res.x_end)
    assert np.array_equal(summ_only.summary, res.summary, equal_nan=True)
    assert (res.status == "ok").all()
    # the overrides act: every vehicle ends somewhere else
    assert len({tuple(x) for x in res.x_end}) == n
    for i in range(n):
        out, v = _single(plan, i, 1)
        X, U, REF, FL, nv, code, x_end, T = out
        assert np.array_equal(x_end, res.x_end[i]), i
        assert int(res.summary[i, core.SM_STATUS]) == code
        want = _summary_from_log(X, REF, T, v["P"], plan.G, nv)
        for slot, value in want.items():
            assert res.summary[i, slot] == value, (i, slot, res.summary[i, slot], value)
        # the decimated log is the single run's, every 50th step
        dec, _ = _single(plan, i, 50)
        k = int(res.n_logged[i])
        assert k == dec[4]
        assert np.array_equal(res.states[i, :k], dec[0][:k])
        assert np.array_equal(res.log_time_s[i, :k], dec[7][:k])
    # the wind seeds differ, so do the turbulence states: vehicles 0 and 3 differ only there
    # and in their x0/inertia (checked above); metrics are finite and sensible
    m = res.metrics()
    assert np.all(m["max_tilt_rad"] < math.radians(30.0))
    assert np.all(np.isinf(m["t_flyaway_s"]))


def test_batch_flies_the_mission_as_fly_mission(tri):
    """No overrides: the batch's vehicle is fly_mission's flight (same start, reference,
    events, wind) — the whole path mission to touchdown, bit for bit."""
    from copterlab.missions import load_mission
    from copterlab.sim.flights.flight import fly_mission

    m = load_mission("path")
    f = fly_mission(tri, m)
    assert f.exit_status == "completed"
    r = simulate_batch(tri, m, n=2)
    assert np.array_equal(r.x_end[0], f.result.states[-1])
    assert np.array_equal(r.x_end[1], r.x_end[0])
    met = r.metrics()
    assert list(r.status) == ["landed", "landed"]
    assert met["touchdown"].all()
    assert met["touchdown_time_s"][0] == f.events["touchdown_time_s"]
    assert met["touchdown_speed_m_s"][0] == f.events["touchdown_speed_m_s"]
    assert met["t_end_s"][0] == f.result.time_s[-1]
    assert met["battery_used_mah"][0] == f.result.columns()["battery_used_mah"][-1]


def test_chunked_flight_in_turbulence_equals_one_batch_run(tri):
    """fly_mission integrates in 1 s chunks, the batch in one go: with Dryden turbulence
    (whose time constants follow the airspeed of the previous step, carried between
    chunks) the two still agree bit for bit."""
    from copterlab.sim.flights.flight import fly_mission

    wind = parse_wind_spec("moderate")
    f = fly_mission(tri, _path(), wind=wind)
    r = simulate_batch(tri, _path(), n=1, wind=wind)
    assert f.result.states.shape[0] > 100
    assert np.array_equal(r.x_end[0], f.result.states[-1])


def _path():
    from copterlab.missions import load_mission

    return load_mission("path")


def test_hold_reference_batch_equals_simulate_closed_loop(tri):
    from copterlab.control.cascade import REF_SIZE
    from copterlab.sim.loop.closed_loop import simulate_closed_loop

    ref = np.zeros(REF_SIZE)
    ref[0], ref[2], ref[9] = 0.5, -1.5, 0.3
    Rp = hold_reference(ref)
    single = simulate_closed_loop(tri, Rp, 1.0, log_every=100)
    r = simulate_batch(tri, Rp, n=3, duration_s=1.0)
    for i in range(3):
        assert np.array_equal(r.x_end[i], single.states[-1])


def test_a_varied_inertia_vehicle_equals_the_varied_airframe_flown_alone(tri):
    """A vehicle whose inertia the batch varies flies bit for bit as the airframe with
    that inertia flown alone (its plant packed by pack_params, the nominal controller and
    start, as a batch flies it): the batch's inverse inertia is pack_params' own
    (np.linalg.inv at plan time), not a second inversion in the kernel."""
    from copterlab.control.cascade import REF_SIZE
    from copterlab.control.config import load_gains
    from copterlab.control.registry import build_controller
    from copterlab.sim.loop.closed_loop import simulate_closed_loop
    from copterlab.sim.loop.layout import GuardLimits
    from copterlab.sim.loop.paths import apply_parameters
    from copterlab.trim import hover_trim

    inertia = tri.mass.inertia_kg_m2
    assert inertia[0][2] != 0.0  # off-diagonal terms: the inverse is a full 3×3
    # (each a physical tensor: the airframe flown alone passes the triangle inequality;
    # applied in this order, the whole tensor scaled, then two diagonal terms set)
    ov = {"inertia_scale": np.array([1.0, 1.2, 0.85]),
          "inertia_kg_m2.0.0": inertia[0][0] * np.array([0.9, 1.2, 1.0]),
          "inertia_kg_m2.2.2": inertia[2][2] * np.array([1.1, 1.0, 0.85])}
    ref = np.zeros(REF_SIZE)
    ref[0], ref[1], ref[2], ref[9] = 0.6, -0.4, -1.5, 0.5  # a move and a yaw: rotation
    Rp = hold_reference(ref)
    res = simulate_batch(tri, Rp, n=3, duration_s=1.0, overrides=ov)
    assert len({tuple(x) for x in res.x_end}) == 3  # the inertia acts
    ctrl = build_controller(tri, "pid")
    trim = hover_trim(tri)
    gains = load_gains(tri)
    for i in range(3):
        alone, _ = apply_parameters(tri, gains, {k: v[i] for k, v in ov.items()})
        single = simulate_closed_loop(alone, Rp, 1.0, controller=ctrl,
                                      x0=trim.state(altitude_m=1.0), u0=trim.inputs,
                                      guards=GuardLimits(), log_every=100)
        assert np.array_equal(res.x_end[i], single.states[-1]), i


def test_summary_only_batch_of_100k_fits_in_1gb(tri):
    n = 100_000
    rng = np.random.default_rng(1)
    ov = {"mass_kg": tri.mass_kg * rng.uniform(0.9, 1.1, n),
          "thrust_coeff_scale": rng.uniform(0.95, 1.05, n),
          "control.rate.roll.kp": rng.uniform(25.0, 35.0, n),
          "wind.seed": np.arange(n)}
    plan = plan_batch(tri, "hover", n=n, overrides=ov, duration_s=0.002)
    res = run_plan(plan)
    held = plan.nbytes + res.nbytes
    assert res.states is None and res.log_time_s is None  # no per-step history
    assert held < 1e9, held
    # the estimate the request was checked against covers it (base arrays aside: ~kB)
    assert held <= estimate_bytes(n, len(ov), int(plan.L[-1]), tri.n_states, 0) + 100_000
    assert (res.summary[:, core.SM_STEPS] == 2).all()
    assert np.isfinite(res.x_end).all()


def test_summary_only_chunks_give_the_same_bits_as_one_kernel_call(tri):
    """Vehicles flown a chunk at a time (the bundles built per chunk) and summary-only
    (no bundles kept) give every vehicle's summary, status and charge used bit for bit as
    one kernel call of the whole batch; a chunked full batch its bundles and final states
    too. The vehicles differ (mass, a rate gain, the turbulence seed) and fly turbulence,
    and 7 vehicles in chunks of 3 leave a last chunk of one."""
    n = 7
    rng = np.random.default_rng(4)
    ov = {"mass_kg": tri.mass_kg * rng.uniform(0.9, 1.1, n),
          "control.rate.roll.kp": rng.uniform(25.0, 35.0, n),
          "wind.seed": np.arange(n, dtype=float)}
    plan = plan_batch(tri, "hover", n=n, overrides=ov, duration_s=0.3,
                      wind=parse_wind_spec("light"))
    one = run_plan(plan)
    assert one.info["wall_s"] > 0 and len(set(one.summary[:, core.SM_MAX_ALT_ERR])) == n
    for chunk in (1, 3, 5):
        s = run_plan(plan, summary_only=True, chunk=chunk)
        assert s.bundles is None and s.x_end is None and s.states is None
        assert s.summary.tobytes() == one.summary.tobytes(), chunk
        assert s.status.tolist() == one.status.tolist()
        assert np.array_equal(s.n_logged, one.n_logged)
        assert (s.metrics()["battery_used_mah"].tobytes()
                == one.metrics()["battery_used_mah"].tobytes())
        full = run_plan(plan, chunk=chunk)
        assert full.bundles.tobytes() == one.bundles.tobytes(), chunk
        assert full.x_end.tobytes() == one.x_end.tobytes()
    assert run_plan(plan, summary_only=True).nbytes < one.nbytes / 3


@pytest.mark.parametrize("kw, rule", [
    ({"chunk": 0}, "chunk: must be an integer >= 1"),
    ({"chunk": 2.5}, "chunk: must be an integer >= 1"),
    ({"summary_only": True, "log_every": 10}, "summary_only: a summary-only batch keeps no log"),
])
def test_bad_chunking_is_refused(tri, kw, rule):
    from copterlab.errors import InputError

    with pytest.raises(InputError, match=rule):
        simulate_batch(tri, "hover", n=3, duration_s=0.002, **kw)


def test_plant_overrides_leave_the_controller_nominal(tri):
    """mass, inertia and rotor coefficients are plant values: the packed controller (its mass,
    inertia, rotor torque coefficients, allocation) stays the nominal airframe's, as in a Monte
    Carlo study (copterlab.sim.studies.sweep); only control.* overrides change it."""
    from copterlab.control.cascade import C_MASS
    from copterlab.dynamics import P_INERTIA, P_MASS

    ov = {"mass_kg": np.array([1.2, 1.8]), "inertia_kg_m2.0.0": np.array([0.02, 0.03]),
          "thrust_coeff_scale": np.array([0.9, 1.1]), "torque_coeff_scale": np.array([1.1, 0.9])}
    plan = plan_batch(tri, "hover", n=2, overrides=ov, duration_s=0.01)
    for i in range(2):
        v = vehicle_arrays(plan, i)
        assert v.P[P_MASS] == ov["mass_kg"][i]
        assert v.P[P_INERTIA] == ov["inertia_kg_m2.0.0"][i]
        assert np.array_equal(v.C, plan.C[:, 0])  # the controller is untouched
    assert plan.C[C_MASS, 0] == tri.mass_kg
    v = vehicle_arrays(plan_batch(tri, "hover", n=1, duration_s=0.01,
                                  overrides={"control.mass_kg": np.array([1.7])}), 0)
    assert v.C[C_MASS] == 1.7
