"""copterlab.envs: gymnasium's checker, determinism, the vector env against the single
env and SyncVectorEnv, next-step autoreset, terminations on real guard conditions, the
action modes' physics, domain randomisation, and bad input."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils import seeding
from gymnasium.utils.env_checker import check_env
from gymnasium.vector.utils import batch_space

import copterlab.envs
import copterlab.envs.fleet
import copterlab.envs.task
from copterlab.dynamics import P_MASS, P_WIND
from copterlab.envs.evaluate import attitude_pd_policy, evaluation_env, fly_policy
from copterlab.envs.single import CopterEnv
from copterlab.envs.task import GUARD_PENALTY, TOUCHDOWN_BONUS
from copterlab.envs.vector import CopterVectorEnv
from copterlab.errors import CopterlabError
from copterlab.frames import quat_to_euler
from copterlab.sim.loop.layout import (
    GUARD_CRASH,
    GUARD_FLIP,
    GUARD_FLYAWAY,
    STATUS_LANDED,
    STATUS_NONFINITE,
)
from copterlab.sim.studies.sweep import draw_spec, parse_spec
from copterlab.units import G0

IDS = list(copterlab.envs.ENV_IDS)
ACTIONS = ["throttles", "rates", "attitude"]
TURBULENT = "constant:1,0.5,0+light"
RANDOM = {"mass_kg": "±10%", "thrust_coeff_scale": "±5%", "wind.constant_ned_m_s.1":
          "uniform(-1,1)", "x0_offset.pos_n_m": "uniform(-0.2,0.2)"}


def roll_pitch(x):
    e = quat_to_euler(np.ascontiguousarray(x[6:10]))
    return float(e[0]), float(e[1])


def run(env, actions, seed):
    out = [env.reset(seed=seed)]
    for a in actions:
        step = env.step(a)
        out.append(step)
        if step[2] or step[3]:
            break
    return out


def assert_same(a, b):
    assert len(a) == len(b)
    for sa, sb in zip(a, b, strict=True):
        for va, vb in zip(sa, sb, strict=True):
            if isinstance(va, dict):
                assert va.keys() == vb.keys()
                for k in va:
                    assert np.array_equal(va[k], vb[k]), k
            else:
                assert np.array_equal(va, vb)


# --- gymnasium's own checks ----------------------------------------------------------------
@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("action", ACTIONS)
def test_gymnasium_check_env_passes_every_task_and_action(env_id, action):
    env = gym.make(env_id, action=action)
    check_env(env.unwrapped, skip_render_check=True)
    assert isinstance(env.unwrapped, CopterEnv)
    assert env.unwrapped.task.action == action


@pytest.mark.parametrize("action", ACTIONS)
def test_observations_stay_in_the_declared_space_through_a_crash(action):
    env = CopterEnv("land", action=action, episode_s=3.0)
    env.action_space.seed(4)
    obs, _ = env.reset(seed=1)
    assert obs.dtype == np.float32 and env.observation_space.contains(obs)
    done = False
    while not done:
        obs, r, te, tr, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs) and math.isfinite(r)
        done = te or tr
    assert env.observation_space == gym.spaces.Box(-1, 1, (env.task.n_obs,), np.float32)
    assert env.action_space == gym.spaces.Box(-1, 1, (env.task.n_act,), np.float32)


# --- determinism -------------------------------------------------------------------------------
def test_reset_seed_gives_bit_identical_episodes_with_randomisation_and_turbulence():
    kw = dict(action="rates", wind=TURBULENT, randomize=RANDOM, episode_s=2.0)
    acts = np.random.default_rng(0).uniform(-0.3, 0.3, (120, 4))
    a, b = CopterEnv("hover", **kw), CopterEnv("hover", **kw)
    first = run(a, acts, seed=7)
    assert_same(first, run(b, acts, seed=7))
    assert_same(first, run(a, acts, seed=7))  # the same env, reset again
    other = run(a, acts, seed=8)
    assert not np.array_equal(first[-1][0], other[-1][0])
    assert not np.array_equal(a.fleet.values, np.zeros_like(a.fleet.values))


# --- the vector env ----------------------------------------------------------------------
def test_make_vec_builds_the_vector_env_with_batched_spaces():
    envs = gym.make_vec("copterlab/Waypoints-v0", num_envs=5,
                        vectorization_mode="vector_entry_point", action="attitude")
    assert isinstance(envs, CopterVectorEnv) and envs.num_envs == 5
    single = CopterEnv("waypoints", action="attitude")
    assert envs.single_observation_space == single.observation_space
    assert envs.single_action_space == single.action_space
    assert envs.observation_space == batch_space(single.observation_space, 5)
    assert envs.action_space == batch_space(single.action_space, 5)
    assert envs.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP


@pytest.mark.parametrize("action", ["throttles", "rates"])
def test_vector_env_equals_sync_vector_env_bit_for_bit_through_autoresets(action):
    """Short episodes and random actions: some vehicles crash, the others are truncated,
    and every vehicle is reset by the next-step rule several times."""
    n = 4
    kw = dict(action=action, episode_s=0.3, randomize=RANDOM, wind=TURBULENT)
    vec = CopterVectorEnv("land", n, **kw)
    sync = gym.vector.SyncVectorEnv([lambda: CopterEnv("land", **kw) for _ in range(n)])
    assert sync.metadata["autoreset_mode"] == vec.metadata["autoreset_mode"]
    ov, iv = vec.reset(seed=11)
    os_, is_ = sync.reset(seed=11)
    assert np.array_equal(ov, os_)
    assert iv.keys() == is_.keys() and all(np.array_equal(iv[k], is_[k]) for k in iv)
    rng = np.random.default_rng(3)
    resets = 0
    for _ in range(40):
        a = rng.uniform(-1, 1, (n, vec.task.n_act)).astype(np.float32)
        sv, ss = vec.step(a), sync.step(a)
        for x, y in zip(sv[:4], ss[:4], strict=True):
            assert x.dtype == y.dtype and np.array_equal(x, y)
        assert sv[4].keys() == ss[4].keys()
        for k in sv[4]:
            assert sv[4][k].dtype == ss[4][k].dtype and np.array_equal(sv[4][k], ss[4][k]), k
        resets += int(np.sum(sv[2] | sv[3]))
    assert resets >= 2 * n


def test_vector_vehicle_i_equals_the_single_env_seeded_seed_plus_i():
    n, seed = 3, 20
    kw = dict(action="attitude", randomize=RANDOM, episode_s=1.0)
    acts = np.random.default_rng(5).uniform(-0.2, 0.2, (50, n, 4))
    vec = CopterVectorEnv("hover", n, **kw)
    obs_v = [vec.reset(seed=seed)[0]]
    rew_v = []
    for a in acts:
        o, r, te, tr, _ = vec.step(a)
        obs_v.append(o)
        rew_v.append(r)
    for i in range(n):
        single = CopterEnv("hover", **kw)
        out = run(single, acts[:, i], seed=seed + i)
        assert np.array_equal(out[0][0], obs_v[0][i])
        for j, step in enumerate(out[1:]):
            assert np.array_equal(step[0], obs_v[j + 1][i]) and step[1] == rew_v[j][i]


def test_on_a_board_the_agent_observes_the_estimate_and_vehicle_i_equals_the_single_env():
    """sensors="pixhawk": the observation is the EKF's state the inner loops fly on —
    near the truth (GPS and barometer errors since the start), never equal to it —,
    each vehicle's sensor noise is drawn per episode from its seed, and a vector
    vehicle equals the single env seeded seed + i bit for bit."""
    n, seed = 2, 7
    kw = dict(action="rates", sensors="pixhawk", episode_s=1.0)
    check_env(CopterEnv("hover", **kw).unwrapped, skip_render_check=True)
    acts = np.zeros((40, n, 4))
    vec = CopterVectorEnv("hover", n, **kw)
    obs_v = [vec.reset(seed=seed)[0]]
    for a in acts:
        o, rew, *_ = vec.step(a)
        obs_v.append(o)
    # paid for what the vehicle really did: the reward is the true state's
    want = copterlab.envs.task.reward(vec.fleet.true_states(), vec.fleet.references())
    assert np.array_equal(rew, want)
    for i in range(n):
        out = run(CopterEnv("hover", **kw), acts[:, i], seed=seed + i)
        for j, step in enumerate(out):
            assert np.array_equal(step[0], obs_v[j][i])
    fleet = vec.fleet
    est = copterlab.envs.fleet.observed_states(fleet)
    truth = fleet.true_states()
    assert fleet.sensor_seed[0] != fleet.sensor_seed[1]
    assert not np.array_equal(est[:, :13], truth[:, :13])
    # 0.4 s after an aligned start: within a metre and a few degrees of the truth
    assert np.all(np.abs(est[:, 0:3] - truth[:, 0:3]) < 1.0)
    for e, x in zip(est, truth, strict=True):
        assert np.allclose(roll_pitch(e), roll_pitch(x), atol=math.radians(3.0))
    assert not np.array_equal(obs_v[-1][0], obs_v[-1][1])  # different noise, different view


def test_next_step_autoreset_ignores_the_action_and_starts_a_fresh_episode():
    kw = dict(action="rates", episode_s=0.1)  # 5 steps, then truncation
    acts = np.zeros((2, 4))
    a, b = CopterVectorEnv("hover", 2, **kw), CopterVectorEnv("hover", 2, **kw)
    first, _ = a.reset(seed=1)
    b.reset(seed=1)
    for _ in range(5):
        oa, ra, tea, tra, ia = a.step(acts)
        b.step(acts)
    assert tra.all() and not tea.any() and np.allclose(ia["time_s"], 0.1)
    # the reset step: reward 0, both flags off, time 0, the action ignored
    oa, ra, tea, tra, ia = a.step(acts)
    ob, rb, teb, trb, ib = b.step(np.ones((2, 4)))
    assert np.array_equal(oa, ob) and np.array_equal(ra, [0.0, 0.0])
    assert not (tea | tra | teb | trb).any() and np.array_equal(ia["time_s"], [0.0, 0.0])
    # calm air, no randomisation: the new episode starts where the first one did
    assert np.array_equal(oa, first)
    # and it is flown again: the next step equals the episode's first step
    again = a.step(acts)
    c = CopterVectorEnv("hover", 2, **kw)
    c.reset(seed=1)
    assert np.array_equal(again[0], c.step(acts)[0])


# --- terminations on the loop's guards, truncation on time --------------------------------
def test_zero_throttle_from_altitude_crashes_at_free_fall_speed():
    env = CopterEnv("land", action="throttles")
    env.reset(seed=0)
    off = -np.ones(env.task.n_act)
    off[env.task.airframe.n_rotors:] = 0.0
    steps = 0
    while True:
        obs, r, te, tr, info = env.step(off)
        steps += 1
        if te or tr:
            break
    assert te and not tr and info["guard"] == GUARD_CRASH and r == GUARD_PENALTY
    x = env.true_state()
    h = 1.0 - env.task.ground_alt_m  # the gear's fall height
    assert x[5] > 1.0  # faster than the crash speed, down
    assert x[5] < math.sqrt(2 * G0 * h) + 0.05  # no faster than a free fall
    assert info["time_s"] >= math.sqrt(2 * h / G0) - env.task.dt_control


def test_full_roll_rate_flips_after_a_quarter_turn():
    env = CopterEnv("land", action="rates")
    env.reset(seed=0)
    a = np.array([0.0, 1.0, 0.0, 0.0])  # 6 rad/s roll
    tilt = []
    while True:
        obs, r, te, tr, info = env.step(a)
        roll, pitch = roll_pitch(env.true_state())
        tilt.append(math.degrees(math.acos(math.cos(roll) * math.cos(pitch))))
        if te or tr:
            break
    assert te and info["guard"] == GUARD_FLIP and r == GUARD_PENALTY
    assert tilt[-1] > 90.0 and max(tilt[:-1]) <= 90.0
    rate_max = env.task.cmd_hi[1]
    assert math.pi / 2 / rate_max <= info["time_s"] <= math.pi / 2 / rate_max + 0.3


def test_full_thrust_flies_away_from_the_reference():
    env = CopterEnv("land", action="attitude")
    env.reset(seed=0)
    done = False
    while not done:
        obs, r, te, tr, info = env.step(np.array([1.0, 0.0, 0.0, 0.0]))
        done = te or tr
    assert te and info["guard"] == GUARD_FLYAWAY
    assert np.linalg.norm(env.true_state()[:3] - env.reference()[:3]) > 20.0
    assert -env.true_state()[2] > 15.0  # it climbed


def test_a_non_finite_state_terminates_with_the_penalty_and_a_finite_observation():
    env = CopterEnv("land", action="rates")
    env.reset(seed=0)
    env.fleet.Pw[0, P_MASS] = 0.0  # massless (the plant reads Pw): infinite accelerations
    obs, r, te, tr, info = env.step(np.zeros(4))
    assert te and info["status"] == STATUS_NONFINITE and r == GUARD_PENALTY
    assert env.observation_space.contains(obs)


def test_truncation_on_time_only():
    env = CopterEnv("hover", action="attitude", episode_s=1.0)
    policy = attitude_pd_policy(env.task)
    obs, _ = env.reset(seed=0)
    for k in range(50):
        obs, r, te, tr, info = env.step(policy(obs))
        assert not te and tr == (k == 49)
    assert info["time_s"] == pytest.approx(1.0)


def test_the_pd_baseline_lands_softly_and_earns_the_touchdown_bonus():
    env = evaluation_env("land", action="attitude")
    f = fly_policy(env, attitude_pd_policy(env.task), seed=0)
    assert f.events["touchdown"] and f.events["touchdown_speed_m_s"] <= 0.01
    k = int(np.argmax(f.rewards > 1.0))  # the touchdown step
    assert f.rewards[k] >= TOUCHDOWN_BONUS
    assert int(env.fleet.infos()["status"][0]) == STATUS_LANDED
    req = {r.name: r for r in f.requirements}
    assert req["touchdown_speed"].passed


def test_the_pd_baseline_passes_the_hover_mission_and_zero_thrust_fails_it():
    env = evaluation_env("hover", action="attitude")
    assert env.task.episode_s == pytest.approx(env.task.run.duration, abs=0.02)
    f = fly_policy(env, attitude_pd_policy(env.task), seed=0)
    assert f.passed and f.exit_status == "completed", f.summary()
    stay = fly_policy(env, lambda o: np.array([-1.0, 0.0, 0.0, 0.0]), seed=0)
    assert not stay.passed and stay.exit_status == "failed requirements"
    assert not {r.name: r for r in stay.requirements}["hover_altitude_error_max"].passed


# --- the action modes' physics -----------------------------------------------------------
def test_attitude_action_reaches_the_commanded_roll():
    env = CopterEnv("land", action="attitude")
    env.reset(seed=0)
    want = math.radians(10.0)
    for _ in range(50):
        env.step(np.array([0.0, want / env.task.cmd_hi[1], 0.0, 0.0]))
    roll, pitch = roll_pitch(env.true_state())
    assert abs(roll - want) < math.radians(1.0) and abs(pitch) < math.radians(1.0)


def test_rates_action_tracks_the_commanded_yaw_rate():
    env = CopterEnv("land", action="rates")
    env.reset(seed=0)
    r_cmd = 1.0
    for _ in range(50):
        env.step(np.array([0.0, 0.0, 0.0, r_cmd / env.task.cmd_hi[3]]))
    omega = env.true_state()[10:13]
    assert abs(omega[2] - r_cmd) < 0.1 and np.all(np.abs(omega[:2]) < 0.1)


def test_zero_throttle_action_is_the_hover_trim():
    env = CopterEnv("land", action="throttles")
    env.reset(seed=0)
    np.testing.assert_allclose(env.task.physical_command(np.zeros((1, env.task.n_act)))[0],
                               env.task.run.setup.u0)
    z0 = env.true_state()[2]
    for _ in range(10):  # 0.2 s open loop
        env.step(np.zeros(env.task.n_act))
    assert abs(env.true_state()[2] - z0) < 0.02


# --- domain randomisation through the Monte Carlo SPECs -----------------------------------
def test_randomised_mass_is_drawn_as_a_spec_and_flown():
    env = CopterEnv("land", action="throttles", randomize={"mass_kg": "±20%"})
    m0 = env.task.airframe.mass_kg
    sinks = []
    for seed in range(6):
        env.reset(seed=seed)
        rng, _ = seeding.np_random(seed)
        want = draw_spec(parse_spec("±20%", "mass_kg"), m0, rng)
        m = env.fleet.P[0, P_MASS]
        assert m == want and 0.8 * m0 <= m <= 1.2 * m0
        for _ in range(10):
            env.step(np.zeros(env.task.n_act))  # the nominal vehicle's trim throttle
        sinks.append((m, env.true_state()[5]))
    heavy = [v for m, v in sinks if m > m0]
    light = [v for m, v in sinks if m < m0]
    assert heavy and light and min(heavy) > 0.0 > max(light)  # heavier sinks, lighter climbs


def test_randomised_inertia_and_capacity_are_the_packers_values():
    """An episode's randomised inertia term and pack capacity (mAh) leave the vehicle's
    packed plant as pack_params packs the airframe with the drawn values: the inverse
    inertia by pack_params' own np.linalg.inv, the capacity in coulombs (no reset is
    flown: nothing compiles)."""
    from copterlab.control.config import load_gains
    from copterlab.dynamics import pack_params
    from copterlab.sim.loop.paths import apply_parameters

    spec = {"inertia_kg_m2.0.0": "±20%", "propulsion.battery.capacity_mah": "±10%"}
    env = CopterEnv("hover", action="rates", randomize=spec)
    af = env.task.airframe
    for seed in range(3):
        env.reset(seed=seed)
        drawn = dict(zip(spec, env.fleet.values[0], strict=True))
        varied, _ = apply_parameters(af, load_gains(af), drawn)
        want = pack_params(varied, wind_ned_m_s=tuple(env.fleet.P[0, P_WIND:P_WIND + 3]))
        assert np.array_equal(env.fleet.P[0], want), seed


# --- bad input -----------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, match", [
    (dict(airframe="hexa-x"), r"^airframe: .*no preset named 'hexa-x'"),
    (dict(sensors="nope"), r"^sensors: no sensor profile named 'nope'"),
    (dict(sensors="kk2"), r"^sensors: kk2: mission 'hover' needs position and height"),
    (dict(dt_control=0.0105), r"^dt_control: 0.0105 s is not a whole number of physics steps"),
    (dict(dt_control=0.003), r"^dt_control: 0.003 s is not a whole number of controller"),
    (dict(dt_control=-1.0), r"^dt_control: must be a finite number > 0"),
    (dict(episode_s=0.0), r"^episode_s: must be a finite number > 0"),
    (dict(action="velocity"), r"^action: must be one of throttles, rates, attitude"),
    (dict(wind="breeze"), r"^wind: "),
    (dict(randomize={"mass": "±5%"}), r"^randomize: unknown parameter 'mass'.*mass_kg"),
    (dict(randomize={"mass_kg": "5%"}), r"^randomize 'mass_kg': cannot read '5%'"),
    (dict(randomize={"mass_kg": "normal(0,0.1)"}), r"^randomize\['mass_kg'\]: .*<= 0"),
    (dict(randomize={"wind.seed": "uniform(0,9)"}), r"^randomize: unknown parameter 'wind"),
])
def test_bad_arguments_are_one_line_naming_the_argument(kwargs, match):
    with pytest.raises(CopterlabError, match=match) as exc:
        CopterEnv("hover", **kwargs)
    assert "\n" not in str(exc.value)


def test_bad_task_and_num_envs():
    with pytest.raises(CopterlabError, match=r"^task: must be one of hover, waypoints, land"):
        CopterEnv("circle")
    with pytest.raises(CopterlabError, match=r"^num_envs: must be a whole number >= 1"):
        CopterVectorEnv("hover", 0)


def test_actions_outside_the_space_are_clipped_and_non_finite_ones_rejected():
    a, b = CopterEnv("hover", action="rates"), CopterEnv("hover", action="rates")
    a.reset(seed=0)
    b.reset(seed=0)
    wild = np.array([5.0, -7.0, 0.3, 2.0])
    assert np.array_equal(a.step(wild)[0], b.step(np.clip(wild, -1, 1))[0])
    with pytest.raises(CopterlabError, match=r"^action: every value must be finite"):
        a.step(np.array([np.nan, 0, 0, 0]))
    with pytest.raises(CopterlabError, match=r"^action: needs shape \(4,\), got \(3,\)"):
        a.step(np.zeros(3))
    vec = CopterVectorEnv("hover", 2, action="rates")
    vec.reset(seed=0)
    with pytest.raises(CopterlabError, match=r"^action: needs shape \(2, 4\)"):
        vec.step(np.zeros(4))


def test_step_before_reset_is_refused():
    with pytest.raises(gym.error.ResetNeeded):
        CopterEnv("hover").step(np.zeros(4))
    with pytest.raises(CopterlabError, match=r"^step: call reset\(\) before"):
        CopterVectorEnv("hover", 2).step(np.zeros((2, 4)))


def test_an_air_start_needs_an_air_mission_above_the_gear():
    from copterlab.airframe import load_airframe
    from copterlab.envs.task import task_mission
    from copterlab.missions import load_mission
    from copterlab.sim.flights.flight import mission_run

    af = load_airframe("tricopter")
    with pytest.raises(CopterlabError, match=r"^air_start_m: hover starts on the ground"):
        mission_run(af, load_mission("hover"), air_start_m=1.0)
    with pytest.raises(CopterlabError, match=r"^air_start_m: must be above the resting"):
        mission_run(af, task_mission("land"), air_start_m=0.01)
    run = mission_run(af, task_mission("land"), air_start_m=1.0)
    assert run.setup.x0[2] == -1.0 and run.compiled.land_start_s == 0.0


def test_without_gymnasium_the_import_names_the_extra():
    import subprocess
    import sys

    code = ("import sys; sys.modules['gymnasium'] = None\n"
            "try:\n    import copterlab.envs\nexcept ModuleNotFoundError as e:\n"
            "    print(e.name, '|', e)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == ("gymnasium | copterlab.envs needs gymnasium: pip install "
                                  "'copterlab[rl]'")
