"""The single-vehicle gymnasium environment (layer 9): a fleet of one.

``gymnasium.make("copterlab/Hover-v0", action="rates")`` builds :class:`CopterEnv`
(after ``import copterlab.envs``, which registers the ids). Arguments, spaces, rewards
and termination: :mod:`copterlab.envs.task` and docs/rl.md.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from copterlab.envs.fleet import Fleet
from copterlab.envs.notice import EnvCompiles
from copterlab.envs.task import DEFAULT_DT_CONTROL, Task, check_actions, make_task


def task_spaces(task: Task) -> tuple[spaces.Box, spaces.Box]:
    """(observation space, action space) of one vehicle of ``task``: both
    ``Box(-1, 1, float32)``, exactly the ranges :mod:`copterlab.envs.task` produces."""
    obs = spaces.Box(-1.0, 1.0, shape=(task.n_obs,), dtype=np.float32)
    act = spaces.Box(-1.0, 1.0, shape=(task.n_act,), dtype=np.float32)
    return obs, act


def scalar_infos(infos: dict[str, np.ndarray], i: int) -> dict[str, Any]:
    """Vehicle ``i``'s infos as Python scalars (what a gymnasium env returns)."""
    return {k: v[i].item() for k, v in infos.items()}


class CopterEnv(gym.Env[np.ndarray, np.ndarray]):
    """One vehicle flying a copterlab task (``task``: ``"hover"``, ``"waypoints"`` or
    ``"land"``); keyword arguments as :func:`copterlab.envs.task.make_task`.

    ``reset(seed=s)`` then the same actions give a bit-identical episode. Terminated:
    a runtime guard tripped (fly-away, flip, crash, rotor over-speed), the state stopped
    being finite, or the vehicle landed (1 s after touchdown); truncated: ``episode_s``
    reached. Info: ``time_s``, ``status`` and ``guard`` (the loop's ``STATUS_*`` and
    ``GUARD_*`` codes of :mod:`copterlab.sim.loop.layout`) and ``touchdown_speed_m_s``.
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, task: str = "hover", *, airframe="tricopter", sensors: str = "ideal",
                 wind=None, dt_control: float = DEFAULT_DT_CONTROL,
                 episode_s: float | None = None, action: str = "rates",
                 randomize: dict | None = None, render_mode: str | None = None) -> None:
        self._compiles = EnvCompiles()  # says so when the kernels compile (a cold cache)
        with self._compiles():
            self.task = make_task(task, airframe=airframe, sensors=sensors, wind=wind,
                                  dt_control=dt_control, episode_s=episode_s,
                                  action=action, randomize=randomize)
            self.fleet = Fleet(self.task, 1)
        self.observation_space, self.action_space = task_spaces(self.task)
        self.render_mode = render_mode
        self._running = False

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode (``seed`` reseeds the environment's generator)."""
        super().reset(seed=seed)
        with self._compiles():
            self.fleet.reset_vehicle(0, self.np_random)
        self._running = True
        return self.fleet.observations()[0], scalar_infos(self.fleet.infos(), 0)

    def step(self, action) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Hold ``action`` for ``dt_control`` seconds (clipped to [-1, 1])."""
        if not self._running:
            raise gym.error.ResetNeeded("step: the episode has ended (or never started); "
                                        "call reset() first")
        a = check_actions(action, 1, self.task.n_act)
        if self._compiles.open:
            with self._compiles():
                r, te, tr = self.fleet.step(a)
            self._compiles.done()
        else:
            r, te, tr = self.fleet.step(a)
        self._running = not (te[0] or tr[0])
        return (self.fleet.observations()[0], float(r[0]), bool(te[0]), bool(tr[0]),
                scalar_infos(self.fleet.infos(), 0))

    def true_state(self) -> np.ndarray:
        """The vehicle's true state now (a copy; layout ``airframe.state_names``)."""
        return self.fleet.true_states()[0].copy()

    def reference(self) -> np.ndarray:
        """The reference the loop holds now (a copy; ``REF_*`` of the cascade)."""
        return self.fleet.references()[0].copy()
