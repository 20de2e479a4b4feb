"""Determinism: the same run gives the same log bit for bit — rerun in this process and in
a fresh one, integrated in chunks of any size, or in one piece — and the compiled kernels
agree with their pure-Python execution (NUMBA_DISABLE_JIT=1) to 1e-12 on a closed loop.

Nothing is compiled with ``fastmath`` and the turbulence comes from a counter-based
generator keyed by (seed, step), so none of these may differ in a single bit.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numba
import numpy as np
import pytest

import copterlab.sim.flights.flight as flight
from copterlab.airframe import load_airframe
from copterlab.control.cascade import REF_POS, REF_SIZE, REF_YAW
from copterlab.missions import compile_mission, mission_from_toml, parse_wind_spec
from copterlab.missions.reference import hold_reference
from copterlab.missions.wind import pack_wind
from copterlab.sim import build_controller, closed_loop_run, simulate_closed_loop
from copterlab.sim.loop.closed_loop import loop_setup, new_bundle
from copterlab.trim import hover_trim

HERE = Path(__file__).resolve().parent
TESTS_DIR = HERE.parent

MISSION = """
name = "determinism"
[[segments]]
kind = "takeoff"
altitude_m = 1.0
climb_rate_m_s = 0.8
[[segments]]
kind = "goto"
point_m = [2.0, 1.0, 1.2]
speed_m_s = 1.0
[[segments]]
kind = "yaw"
angle_deg = 45.0
[[segments]]
kind = "land"
descent_m_s = 0.5
final_approach_m_s = 0.1
max_touchdown_m_s = 0.2
"""
WIND = "constant:1,-0.5,0+gust:0.5,1,0@2+1"  # constant wind and a gust
TURBULENT = WIND + "+light+seed:11"  # and Dryden turbulence


def fly(chunk_s: float | None = None, wind: str = WIND):
    old = flight.CHUNK_S
    if chunk_s is not None:
        flight.CHUNK_S = chunk_s
    try:
        return flight.fly_mission(load_airframe("tricopter"), mission_from_toml(MISSION),
                                  wind=parse_wind_spec(wind))
    finally:
        flight.CHUNK_S = old


def log_columns(f) -> dict[str, np.ndarray]:
    return f.result.columns()


def assert_bit_identical(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> None:
    assert list(a) == list(b)
    for k in a:
        assert a[k].shape == b[k].shape, k
        # the bytes themselves: equal floats, and the same NaN/−0.0 patterns had there been any
        assert a[k].tobytes() == b[k].tobytes(), (k, np.max(np.abs(a[k] - b[k])))


@pytest.fixture(scope="module")
def reference_flight():
    f = fly()
    # the scenario does what it is meant to exercise: a full flight to touchdown, in wind
    assert f.exit_status in ("completed", "failed requirements"), f.exit_status
    assert f.events["touchdown"] and f.sim_time_s > 5.0
    assert np.ptp(log_columns(f)["ref_yaw_rad"]) > 0.5
    return f


def test_rerun_is_bit_identical(reference_flight):
    assert_bit_identical(log_columns(reference_flight), log_columns(fly()))


def test_turbulent_rerun_is_bit_identical():
    a, b = fly(wind=TURBULENT), fly(wind=TURBULENT)
    assert a.exit_status in ("completed", "failed requirements")
    assert_bit_identical(log_columns(a), log_columns(b))


@pytest.mark.parametrize("chunk_s", [0.01, 0.37, 2.5, 1000.0])
def test_chunk_size_does_not_change_a_bit(reference_flight, chunk_s):
    """fly_mission integrates in CHUNK_S pieces (guards and progress between them);
    a chunk of 10 ms, of an odd 0.37 s, or the whole flight at once log the same bytes."""
    other = fly(chunk_s)
    assert other.exit_status == reference_flight.exit_status
    assert other.events == reference_flight.events
    assert_bit_identical(log_columns(reference_flight), log_columns(other))


def test_chunk_size_does_not_change_a_bit_in_turbulence():
    assert_bit_identical(log_columns(fly(wind=TURBULENT)), log_columns(fly(0.37, TURBULENT)))


CHILD = """
import sys
sys.path[:0] = [{tests!r}, {here!r}]
import numpy as np
from test_determinism import fly, log_columns
cols = log_columns(fly(wind={wind!r}))
np.savez({out!r}, **cols)
"""


def test_fresh_process_is_bit_identical(tmp_path):
    """A new interpreter (kernels loaded from numba's cache, new hash seeds, new
    allocations) logs the same bytes."""
    out = tmp_path / "cols.npz"
    code = CHILD.format(tests=str(TESTS_DIR), here=str(HERE), out=str(out), wind=TURBULENT)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=600, env={**os.environ, "PYTHONHASHSEED": "12345"})
    assert proc.returncode == 0, proc.stderr[-4000:]
    d = np.load(out)
    assert_bit_identical(log_columns(fly(wind=TURBULENT)), {k: d[k] for k in d.files})


# --- simulate_closed_loop in one piece against closed_loop_run in uneven chunks -------------
AIR_MISSION = """
start = "air"
[[segments]]
kind = "goto"
point_m = [1.5, -1.0, 1.3]
speed_m_s = 1.2
[[segments]]
kind = "yaw"
angle_deg = -40.0
rate_deg_s = 60.0
[[segments]]
kind = "hover"
duration_s = 0.5
"""


def _closed_loop_setup(wind: str = WIND, *, hold: bool = False):
    """The tricopter hovering at 1 m, and a reference: a step (``hold``) or a mission's
    segments (goto, yaw) from there."""
    af = load_airframe("tricopter")
    trim = hover_trim(af)
    if hold:
        ref = np.zeros(REF_SIZE)
        ref[REF_POS : REF_POS + 3] = (0.5, -0.3, -1.4)
        ref[REF_YAW] = 0.3
        Rp = hold_reference(ref)
    else:
        Rp = compile_mission(mission_from_toml(AIR_MISSION), start_altitude_m=1.0).Rp
    return af, trim, Rp, parse_wind_spec(wind)


REF_LOG_NOTE = (
    "a chunk that starts between two controller samples logs reference_at(k0·dt) on its "
    "first steps where the one-piece run logs the reference of the last controller sample "
    "(the controller itself sees the same values; fly_mission's chunks are aligned)")


@pytest.mark.parametrize("wind,sizes", [
    (WIND, [2, 8, 250, 1000]),  # chunks start on controller samples (500 Hz, 1 kHz physics)
    (WIND, [1, 7, 251, 999]),  # and between them
    (TURBULENT, [2, 8, 250, 1000])])
def test_simulate_closed_loop_equals_chunked_closed_loop_run(wind, sizes):
    """The loop's carry (held inputs, events, flags), controller state and wind state
    are updated in place, so integrating steps 0…N in uneven chunks and the rest gives
    simulate_closed_loop's single run exactly: states, inputs, times and saturation
    flags always, the reference log too where the chunks start on controller samples
    (see REF_LOG_NOTE)."""
    aligned = all(n % 2 == 0 for n in sizes)
    af, trim, Rp, wind = _closed_loop_setup(wind)
    duration, dt = 3.0, 1e-3
    one = simulate_closed_loop(af, Rp, duration, dt=dt, wind=wind)
    assert one.status == "ok"

    from copterlab.dynamics import pack_params

    ctrl = build_controller(af, "pid", dt=dt)
    setup = loop_setup(x0=trim.state(altitude_m=1.0), u0=trim.inputs, P=pack_params(af),
                       ctrl=ctrl, Rp=Rp, W=pack_wind(wind), dt=dt)
    bundle = new_bundle(setup)
    n_total = int(round(duration / dt))
    sizes = [*sizes, n_total - sum(sizes)]
    Xs, Us, REFs, Fs, Ts = [], [], [], [], []
    k = 0
    for i, n in enumerate(sizes):
        out = closed_loop_run(setup, bundle, k, n, 1)
        X, U, REF, FL, nv, code, T = (out.states, out.inputs, out.ref, out.flags, out.n_logged,
                                      out.status, out.time_s)
        assert code == 0 and nv == n + 1
        sl = slice(0 if i == 0 else 1, nv)  # each chunk's first row is the previous last
        Xs.append(X[sl])
        Us.append(U[sl])
        REFs.append(REF[sl])
        Fs.append(FL[sl])
        Ts.append(T[sl])
        k += n
    assert np.concatenate(Xs).tobytes() == one.states.tobytes()
    assert np.concatenate(Us).tobytes() == one.inputs.tobytes()
    assert np.concatenate(Ts).tobytes() == one.time_s.tobytes()
    assert np.concatenate(Fs).astype(float).tobytes() == \
        one.extra_columns["saturation_flags"].tobytes()
    from copterlab.control.cascade import REF_NAMES

    ref_one = np.column_stack([one.extra_columns[n] for n in REF_NAMES])
    same_ref = np.concatenate(REFs).tobytes() == ref_one.tobytes()
    assert same_ref == aligned, REF_LOG_NOTE
    ev = bundle.part("events")
    assert ev.size > 0 and not ev.any()  # no event fired (no battery latch, no touchdown)
    # and the flight moved: the segments and the gust were really flown
    assert np.ptp(one.states[:, 0]) > 1.0
    assert np.ptp(ref_one[:, REF_NAMES.index("ref_yaw_rad")]) > 0.6


# --- compiled against NUMBA_DISABLE_JIT=1 on the closed loop -----------------------------
NOJIT_CHILD = """
import sys
sys.path[:0] = [{tests!r}, {here!r}]
import numba
import numpy as np
import copterlab.sim.loop.stages as core
from test_determinism import closed_loop_scenario
X = closed_loop_scenario()
jit = not numba.config.DISABLE_JIT and hasattr(core.run_steps, "signatures")
np.savez({out!r}, states=X, jit=jit)
"""


def closed_loop_scenario() -> np.ndarray:
    """0.4 s of the cascade flying a step in turbulence: reference, controller, allocation,
    electric motors, LiPo, servo, wind and RK4, all in the compiled loop."""
    af, trim, Rp, wind = _closed_loop_setup(TURBULENT, hold=True)
    res = simulate_closed_loop(af, Rp, 0.4, wind=wind)
    assert res.status == "ok"
    return res.states


@pytest.mark.nojit
def test_closed_loop_compiled_and_pure_python_agree(tmp_path):
    import copterlab.sim.loop.stages as core

    here_jit = not numba.config.DISABLE_JIT and hasattr(core.run_steps, "signatures")
    X_here = closed_loop_scenario()
    out = tmp_path / "out.npz"
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1" if here_jit else "0"}
    code = NOJIT_CHILD.format(tests=str(TESTS_DIR), here=str(HERE), out=str(out))
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-4000:]
    d = np.load(out)
    assert bool(d["jit"]) != here_jit, "the subprocess ran in the same mode"
    X_other = d["states"]
    assert X_other.shape == X_here.shape
    from copterlab.airframe.model import IDX_ROTOR

    nr = 3
    rotors = slice(IDX_ROTOR, IDX_ROTOR + nr)
    others = np.r_[0:IDX_ROTOR, IDX_ROTOR + nr : X_here.shape[1]]
    abs_diff = float(np.max(np.abs(X_here[:, others] - X_other[:, others])))
    rel_rotor = float(np.max(np.abs(X_here[:, rotors] - X_other[:, rotors])
                             / np.abs(X_here[:, rotors])))
    print(f"\ncompiled vs NUMBA_DISABLE_JIT closed loop: max abs diff {abs_diff:.1e} "
          f"(rotor speeds relative {rel_rotor:.1e})")
    assert abs_diff <= 1e-12, abs_diff
    assert rel_rotor <= 1e-12, rel_rotor
