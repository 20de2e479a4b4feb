"""A Stable-Baselines3 ``VecEnv`` over the fleet (layer 9).

Stable-Baselines3 does not take a gymnasium ``VectorEnv``; its ``VecEnv`` resets an
environment in the step that ends its episode (same-step reset) and hands the final
observation back in that step's info (``terminal_observation``, with
``TimeLimit.truncated``). :class:`FleetVecEnv` implements that API over
:class:`copterlab.envs.fleet.Fleet` as a plain class — its semantics need no SB3 and
are tested without it: it equals SB3's ``DummyVecEnv`` over
:class:`copterlab.envs.single.CopterEnv` (seeds ``seed + i``), bit for bit.
:func:`sb3_vec_env` makes it a subclass of SB3's ``VecEnv`` when SB3 imports::

    from stable_baselines3 import PPO
    from copterlab.envs.sb3 import sb3_vec_env

    venv = sb3_vec_env("hover", num_envs=64, action="rates")
    PPO("MlpPolicy", venv).learn(100_000)
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from functools import cache
from typing import Any

import numpy as np

from copterlab.envs.fleet import Fleet
from copterlab.envs.single import scalar_infos, task_spaces
from copterlab.envs.task import check_actions, make_task
from copterlab.errors import InputError


class FleetVecEnv:
    """``num_envs`` vehicles of a copterlab task behind SB3's ``VecEnv`` API (same-step
    reset); keyword arguments as :class:`copterlab.envs.single.CopterEnv`.

    ``reset()`` returns the observations (n, n_obs); ``step_async(actions)`` then
    ``step_wait()`` return (observations, rewards float32, dones, infos: one dict a
    vehicle). A vehicle whose episode ended in this step is reset at once: its row of
    the observations is the new episode's first, and its info holds
    ``terminal_observation`` (the last one of the episode) and ``TimeLimit.truncated``.
    """

    def __init__(self, task: str = "hover", num_envs: int = 1, **kwargs: Any) -> None:
        self.task = make_task(task, **kwargs)
        self.fleet = Fleet(self.task, num_envs)
        self.num_envs = self.fleet.n
        self.observation_space, self.action_space = task_spaces(self.task)
        self.render_mode = None
        self.metadata: dict[str, Any] = {"render_modes": []}
        self.reset_infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        self._seeds: list[int | None] = [None] * self.num_envs
        self._options: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        self._actions: np.ndarray | None = None

    # --- seeding (SB3: seeds take effect at the next reset) --------------------------------
    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Vehicle i is reset with ``seed + i`` at the next :meth:`reset` (None: a random
        base seed, as SB3 does)."""
        if seed is None:
            seed = int(np.random.randint(0, np.iinfo(np.uint32).max, dtype=np.uint32))
        self._seeds = [int(seed) + i for i in range(self.num_envs)]
        return self._seeds

    def set_options(self, options: list[dict] | dict | None = None) -> None:
        """Options for the next reset (accepted for SB3's API; the tasks take none)."""
        opts = options or {}
        self._options = [dict(opts) for _ in range(self.num_envs)] if isinstance(opts, dict) \
            else [dict(o) for o in opts]

    # --- the VecEnv API ------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        """Reset every vehicle; returns the first observations (n, n_obs)."""
        for i in range(self.num_envs):
            self.fleet.reset_seeded(i, self._seeds[i])
        infos = self.fleet.infos()
        self.reset_infos = [scalar_infos(infos, i) for i in range(self.num_envs)]
        self._seeds = [None] * self.num_envs
        self._options = [{} for _ in range(self.num_envs)]
        return self.fleet.observations()

    def step_async(self, actions: np.ndarray) -> None:
        """Hold ``actions`` (n, n_act) for the next :meth:`step_wait`."""
        self._actions = actions

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        """One step of every vehicle, resetting those whose episode ended."""
        if self._actions is None:
            raise InputError("step_wait: call step_async(actions) first")
        a = check_actions(self._actions, self.num_envs, self.task.n_act)
        self._actions = None
        r, te, tr = self.fleet.step(a)
        obs = self.fleet.observations()
        fi = self.fleet.infos()
        dones = te | tr
        infos = []
        for i in range(self.num_envs):
            info = scalar_infos(fi, i)
            info["TimeLimit.truncated"] = bool(tr[i] and not te[i])
            infos.append(info)
        ended = np.flatnonzero(dones)
        for i in ended:
            infos[i]["terminal_observation"] = obs[i].copy()
            self.fleet.reset_seeded(int(i))
        if ended.size:
            fresh = self.fleet.observations()
            obs[ended] = fresh[ended]
            fi = self.fleet.infos()
            for i in ended:
                self.reset_infos[i] = scalar_infos(fi, int(i))
        return obs, r.astype(np.float32), dones, infos

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                 list[dict[str, Any]]]:
        """:meth:`step_async` then :meth:`step_wait`."""
        self.step_async(actions)
        return self.step_wait()

    def close(self) -> None:
        """Nothing to release (the fleet is arrays)."""

    def _indices(self, indices) -> Iterable[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int | np.integer):
            return [int(indices)]
        return indices

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        """The attribute of each vehicle's environment (one object for all: the adapter)."""
        return [getattr(self, attr_name) for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        """Set an attribute (shared by every vehicle)."""
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs
                   ) -> list[Any]:
        """Call a method of the adapter once a vehicle."""
        return [getattr(self, method_name)(*method_args, **method_kwargs)
                for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices=None) -> list[bool]:
        """No vehicle is a wrapped gymnasium environment."""
        return [False for _ in self._indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        """No rendering."""
        return [None for _ in range(self.num_envs)]

    def render(self, mode: str | None = None) -> None:
        """No rendering."""
        return None


@cache
def _sb3_class() -> type:
    try:
        from stable_baselines3.common.vec_env import VecEnv
    except ImportError:  # pragma: no cover - depends on the environment
        raise ModuleNotFoundError("sb3_vec_env needs Stable-Baselines3 (and torch): pip "
                                  "install stable-baselines3", name="stable_baselines3") from None
    return type("CopterSB3VecEnv", (FleetVecEnv, VecEnv), {"__module__": __name__,
                                                            "__doc__": FleetVecEnv.__doc__})


def sb3_vec_env(task: str = "hover", num_envs: int = 1, **kwargs: Any):
    """A :class:`FleetVecEnv` that is also a Stable-Baselines3 ``VecEnv`` (SB3 must be
    installed); arguments as :class:`FleetVecEnv`."""
    return _sb3_class()(task, num_envs, **kwargs)
