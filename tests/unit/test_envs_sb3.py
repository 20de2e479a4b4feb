"""The Stable-Baselines3 adapter. Its same-step-reset semantics are checked without SB3
against the loop SB3's DummyVecEnv runs over gymnasium environments (written out
here); with SB3 installed (an opt-in: it needs torch), SB3's own checks, DummyVecEnv
itself and a 2 000-step PPO smoke test."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from copterlab.envs.sb3 import FleetVecEnv
from copterlab.envs.single import CopterEnv
from copterlab.errors import CopterlabError

KW = dict(action="throttles", episode_s=0.3, randomize={"mass_kg": "±10%"})


class SameStepLoop:
    """What an SB3 VecEnv does over gymnasium environments: reset in the step that ends
    an episode, the last observation in ``terminal_observation``."""

    def __init__(self, envs):
        self.envs = envs
        self.seeds = [None] * len(envs)

    def seed(self, s):
        self.seeds = [s + i for i in range(len(self.envs))]

    def reset(self):
        obs = [e.reset(seed=s)[0] for e, s in zip(self.envs, self.seeds, strict=True)]
        self.seeds = [None] * len(self.envs)
        return np.stack(obs)

    def step(self, actions):
        obs, rews, dones, infos = [], [], [], []
        for e, a in zip(self.envs, actions, strict=True):
            o, r, te, tr, info = e.step(a)
            info["TimeLimit.truncated"] = tr and not te
            if te or tr:
                info["terminal_observation"] = o
                o, _ = e.reset()
            obs.append(o)
            rews.append(r)
            dones.append(te or tr)
            infos.append(info)
        return np.stack(obs), np.array(rews, dtype=np.float32), np.array(dones), infos


def assert_same_steps(a, b):
    for x, y in zip(a[:3], b[:3], strict=True):
        assert x.dtype == y.dtype and np.array_equal(x, y)
    for ia, ib in zip(a[3], b[3], strict=True):
        assert ia.keys() == ib.keys()
        for k in ia:
            assert np.array_equal(ia[k], ib[k]), k


def drive(a, b, n, n_act, steps=40, seed=3):
    a.seed(seed)
    b.seed(seed)
    assert np.array_equal(a.reset(), b.reset())
    rng = np.random.default_rng(seed)
    ended = 0
    for _ in range(steps):
        act = rng.uniform(-1, 1, (n, n_act)).astype(np.float32)
        sa, sb = a.step(act), b.step(act)
        assert_same_steps(sa, sb)
        ended += int(sa[2].sum())
        for i in np.flatnonzero(sa[2]):
            assert "terminal_observation" in sa[3][i]
            assert not np.array_equal(sa[3][i]["terminal_observation"], sa[0][i])
    return ended


def test_adapter_is_the_same_step_reset_loop_bit_for_bit():
    n = 3
    ended = drive(FleetVecEnv("land", n, **KW), SameStepLoop([CopterEnv("land", **KW)
                                                             for _ in range(n)]), n, 4)
    assert ended >= 2 * n


def test_adapter_reports_truncation_apart_from_termination():
    venv = FleetVecEnv("hover", 2, action="rates", episode_s=0.1)
    venv.seed(0)
    venv.reset()
    for _ in range(4):
        _, _, dones, infos = venv.step(np.zeros((2, 4)))
        assert not dones.any() and not any(i["TimeLimit.truncated"] for i in infos)
    _, rew, dones, infos = venv.step(np.zeros((2, 4)))
    assert dones.all() and all(i["TimeLimit.truncated"] for i in infos)
    assert rew.dtype == np.float32
    assert venv.reset_infos[0]["time_s"] == 0.0


def test_adapter_bad_input():
    with pytest.raises(CopterlabError, match=r"^num_envs: must be a whole number >= 1"):
        FleetVecEnv("hover", 0)
    venv = FleetVecEnv("hover", 2)
    venv.reset()
    with pytest.raises(CopterlabError, match=r"^step_wait: call step_async"):
        venv.step_wait()
    with pytest.raises(CopterlabError, match=r"^action: needs shape \(2, 4\)"):
        venv.step(np.zeros(3))


# --- with Stable-Baselines3 (opt-in: pip install stable-baselines3) -------------------------
def _sb3():
    return pytest.importorskip("stable_baselines3")


def test_sb3_adapter_is_a_vec_env_equal_to_dummy_vec_env():
    _sb3()
    from stable_baselines3.common.vec_env import DummyVecEnv, VecCheckNan, VecEnv

    from copterlab.envs.sb3 import sb3_vec_env

    n = 3
    venv = sb3_vec_env("land", n, **KW)
    assert isinstance(venv, VecEnv) and isinstance(venv, FleetVecEnv)
    dummy = DummyVecEnv([lambda: CopterEnv("land", **KW) for _ in range(n)])
    assert drive(venv, dummy, n, 4) >= 2 * n
    checked = VecCheckNan(sb3_vec_env("land", n, **KW), raise_exception=True)
    checked.reset()
    for _ in range(30):
        checked.step(np.random.default_rng(0).uniform(-1, 1, (n, 4)).astype(np.float32))


@pytest.mark.parametrize("action", ["throttles", "rates", "attitude"])
def test_sb3_check_env_passes_without_warnings(action):
    _sb3()
    from stable_baselines3.common.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(CopterEnv("hover", action=action), warn=True)


def test_ppo_runs_2000_steps_on_the_adapter():
    _sb3()
    from stable_baselines3 import PPO

    from copterlab.envs.sb3 import sb3_vec_env

    venv = sb3_vec_env("hover", 8, action="rates")
    model = PPO("MlpPolicy", venv, n_steps=128, batch_size=256, n_epochs=2, seed=0,
                device="cpu")
    model.learn(2000)
    assert model.num_timesteps >= 2000
    obs = venv.reset()
    act, _ = model.predict(obs, deterministic=True)
    assert act.shape == (8, 4) and np.all(np.isfinite(act))
